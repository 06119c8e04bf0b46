"""A classification-aware objective: the expected error of telling each soil from its neighbours.

`classification_error_bound` estimates, from a few noisy trials per soil, the error of a linear
discriminant classifier on one cycle's spectrum, smoothly enough for a GA. With m_t the soils'
mean spectra, Sigma the pooled within-soil covariance of the cycle spectra (Ledoit-Wolf
shrinkage: 128 bins against a few dozen spectra per soil) and the Mahalanobis distances
D_ij^2 = (m_i - m_j)^T Sigma^-1 (m_i - m_j), two Gaussian soils with a common covariance are
confused with probability Phi(-D_ij / 2) by the optimal linear rule; the union bound over the
other soils gives the error of soil i,

    E = (1 / T) sum_i min(1 - 1/T, sum_(j != i) Phi(-D_ij / 2)),

clipped at chance (a gait whose soils look alike scores 1 - 1/T). Unlike Eq. 5 or the Fisher
ratio's trace, every pair counts by how close it is in the metric the classifier uses, so the
neighbouring soils that are actually confused dominate. The GA's trials come from the "ga" seed
space (`gaitbounce.sensing.noise.trial_seed`), fixed for a run (common random numbers).
"""

from __future__ import annotations

import math

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.sensing.classify import feature_map
from gaitbounce.sensing.noise import NoiseSettings, simulate_trials, trial_seed

__all__ = [
    "CLASSIFICATION_FEATURES",
    "CLASSIFICATION_SEED",
    "CLASSIFICATION_TRIALS",
    "classification_error_bound",
    "classification_fitness",
]

CLASSIFICATION_TRIALS = 8
"""Noisy trials per soil behind the objective (x 3 cycles: 24 cycle spectra per soil)."""

CLASSIFICATION_SEED = 0
"""Seed of the objective's trials in the "ga" space: one set of draws for a whole run."""

CLASSIFICATION_FEATURES = "spectrum"
"""Features the bound is computed on (`gaitbounce.sensing.classify.FEATURES`)."""


def classification_error_bound(spectra: np.ndarray, features: str = CLASSIFICATION_FEATURES):
    """Expected single-cycle error of each gait (module docstring), (P,) in [0, 1 - 1/T].

    Args:
        spectra: (N, T, P, K) cycle spectra, rad: N >= 2 cycles per soil, T >= 2 soils.
        features: `FEATURES` name.

    Raises:
        ConfigError: wrong shape.

    """
    from scipy.special import ndtr
    from sklearn.covariance import ledoit_wolf

    x = feature_map(np.asarray(spectra, dtype=float), features)
    if x.ndim != 4 or x.shape[0] < 2 or x.shape[1] < 2:
        raise ConfigError(f"spectra must be (N >= 2, T >= 2, P, K), got {x.shape}")
    n, n_soils, n_pop, k = x.shape
    chance = 1.0 - 1.0 / n_soils
    out = np.empty(n_pop)
    pairs = [(i, j) for i in range(n_soils) for j in range(n_soils) if i != j]
    for p in range(n_pop):
        means = x[:, :, p].mean(axis=0)  # (T, K)
        residuals = (x[:, :, p] - means).reshape(n * n_soils, k)
        scale = float(np.mean(residuals**2))
        if scale == 0.0:  # no scatter at all: distinct means are perfectly separated
            distinct = np.any(means[:, None] != means[None], axis=-1)
            out[p] = float(np.mean(np.minimum(chance, 0.5 * (~distinct).sum(axis=1) - 0.5)))
            continue
        cov, _ = ledoit_wolf(residuals, assume_centered=True)
        cov = cov + 1e-12 * scale * np.eye(k)
        diff = np.array([means[i] - means[j] for i, j in pairs])  # (T (T - 1), K)
        d2 = np.einsum("ak,ak->a", diff, np.linalg.solve(cov, diff.T).T)
        confusion = ndtr(-0.5 * np.sqrt(np.maximum(d2, 0.0))).reshape(n_soils, n_soils - 1)
        out[p] = float(np.mean(np.minimum(chance, confusion.sum(axis=1))))
    return out


def classification_fitness(
    evaluator: Evaluator,
    evaluation: Evaluation,
    noise: NoiseSettings | None = None,
    trials: int = CLASSIFICATION_TRIALS,
    seed: int = CLASSIFICATION_SEED,
) -> np.ndarray:
    """The objective as a GA fitness to MINIMISE: the error bound on noisy trials, (P,).

    Every genome is measured on the same `trials` trials per soil (common random numbers),
    drawn from seed `seed` of the "ga" space, never from the space `classify` tests on.

    Args:
        evaluator: the evaluator that made `evaluation`.
        evaluation: `evaluator.evaluate(genomes, keep_intermediates=True)` of the population.
        noise: the noise settings (default `NoiseSettings()`); some noise must be on.
        trials: trials per soil, >= 2.
        seed: int >= 0.

    Raises:
        ConfigError: no noise, too few trials, or an evaluation without intermediates.

    """
    noise = NoiseSettings() if noise is None else noise
    if noise.is_zero:
        raise ConfigError("the classification objective needs some noise")
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 2:
        raise ConfigError(f"trials must be an integer >= 2, got {trials!r}")
    if not isinstance(evaluation, Evaluation):
        raise ConfigError(f"evaluation must be an Evaluation, got {type(evaluation).__name__}")
    rng = np.random.default_rng(trial_seed("ga", seed))
    result = simulate_trials(evaluator, evaluation.genomes, noise, trials, rng, evaluation)
    return classification_error_bound(result.spectra)


def gaussian_pair_error(distance: float) -> float:
    """Phi(-D / 2): the error of the optimal linear rule between two Gaussians D apart."""
    return 0.5 * math.erfc(distance / (2.0 * math.sqrt(2.0)))
