"""A classification-aware objective: how far apart the two closest soils are for a classifier.

With m_t the soils' mean cycle spectra over a few noisy trials, Sigma the pooled within-soil
covariance of the cycle spectra (Ledoit-Wolf shrinkage: 128 bins against a few dozen spectra
per soil) and the Mahalanobis distances D_ij^2 = (m_i - m_j)^T Sigma^-1 (m_i - m_j), the GA
maximises D_min = min over soil pairs of D_ij (`min_mahalanobis`): the separation, in the metric
the paper's LDA classifier uses, of the pair of soils that is hardest to tell apart. Unlike
Eq. 5 or the Fisher ratio's trace, the neighbouring soils that are actually confused decide it.

`classification_error_bound` turns the same distances into the error the optimal linear rule
would make on one cycle if the soils were Gaussian with a common covariance, the union bound

    E = (1 / T) sum_i min(1 - 1/T, sum_(j != i) Phi(-D_ij / 2)),

(clipped at chance). It is reported, not optimised: for good gaits it falls to 1e-10 and below,
where differences carry no information, and in-sample on the GA's own trials it is optimistic by
orders of magnitude (docs/classification.md), while D_min keeps ranking.

The GA's trials come from the "ga" seed space (`gaitbounce.sensing.noise.trial_seed`), from the
run's own seed, fixed for a run (common random numbers), never from the space gaits are tested on.
"""

from __future__ import annotations

import math

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.model.soils import eq1_coefficients
from gaitbounce.sensing.blas import deterministic_blas
from gaitbounce.sensing.classify import feature_map
from gaitbounce.sensing.noise import (
    NoiseSettings,
    draw_noise,
    moves_to_new_soil,
    patch_coefficients,
    trial_seed,
)
from gaitbounce.sensing.trial_kernel import cycle_amplitudes, min_distances, spectrum_matrix

__all__ = [
    "CLASSIFICATION_FEATURES",
    "CLASSIFICATION_TRIALS",
    "classification_error_bound",
    "classification_fitness",
    "mahalanobis_distances",
    "min_mahalanobis",
    "trial_separation",
    "unsupported_fraction",
]

CLASSIFICATION_TRIALS = 16
"""Noisy trials per soil behind the objective (x 3 cycles: 48 cycle spectra per soil)."""

CLASSIFICATION_FEATURES = "spectrum"
"""Features the bound is computed on (`gaitbounce.sensing.classify.FEATURES`)."""


@deterministic_blas
def mahalanobis_distances(
    spectra: np.ndarray, features: str = CLASSIFICATION_FEATURES
) -> np.ndarray:
    """Pairwise Mahalanobis distances of the soils' mean cycle spectra, (P, T, T).

    Args:
        spectra: (N, T, P, K) cycle spectra, rad: N >= 2 cycles per soil, T >= 2 soils.
        features: `FEATURES` name.

    Returns:
        D (P, T, T), symmetric, zero diagonal; inf between distinct soils of a gait whose
        cycles do not scatter at all, 0 between soils that look alike.

    Raises:
        ConfigError: wrong shape.

    """
    from sklearn.covariance import ledoit_wolf

    x = feature_map(np.asarray(spectra, dtype=float), features)
    if x.ndim != 4 or x.shape[0] < 2 or x.shape[1] < 2:
        raise ConfigError(f"spectra must be (N >= 2, T >= 2, P, K), got {x.shape}")
    n, n_soils, n_pop, k = x.shape
    out = np.zeros((n_pop, n_soils, n_soils))
    for p in range(n_pop):
        means = x[:, :, p].mean(axis=0)  # (T, K)
        diff = means[:, None, :] - means[None, :, :]  # (T, T, K)
        residuals = (x[:, :, p] - means).reshape(n * n_soils, k)
        scale = float(np.mean(residuals**2))
        if scale == 0.0:  # no scatter at all: distinct means are infinitely far apart
            out[p] = np.where(np.any(diff != 0, axis=-1), np.inf, 0.0)
            continue
        cov, _ = ledoit_wolf(residuals, assume_centered=True)
        cov = cov + 1e-12 * scale * np.eye(k)
        flat = diff.reshape(-1, k)
        d2 = np.einsum("ak,ak->a", flat, np.linalg.solve(cov, flat.T).T)
        out[p] = np.sqrt(np.maximum(d2, 0.0)).reshape(n_soils, n_soils)
    return out


def min_mahalanobis(spectra: np.ndarray, features: str = CLASSIFICATION_FEATURES) -> np.ndarray:
    """D_min per gait, (P,): the Mahalanobis distance of the closest pair of soils."""
    d = mahalanobis_distances(spectra, features)
    n_soils = d.shape[1]
    off = ~np.eye(n_soils, dtype=bool)
    return d[:, off].min(axis=1)


def classification_error_bound(
    spectra: np.ndarray, features: str = CLASSIFICATION_FEATURES
) -> np.ndarray:
    """Gaussian union-bound error of one cycle per gait (module docstring), (P,) in [0, 1 - 1/T].

    Args:
        spectra: (N, T, P, K) cycle spectra, rad: N >= 2 cycles per soil, T >= 2 soils.
        features: `FEATURES` name.

    Raises:
        ConfigError: wrong shape.

    """
    from scipy.special import ndtr

    d = mahalanobis_distances(spectra, features)
    n_soils = d.shape[1]
    off = ~np.eye(n_soils, dtype=bool)
    confusion = ndtr(-0.5 * d[:, off]).reshape(len(d), n_soils, n_soils - 1)
    return np.mean(np.minimum(1.0 - 1.0 / n_soils, confusion.sum(axis=2)), axis=1)


def classification_fitness(
    evaluator: Evaluator,
    evaluation: Evaluation,
    noise: NoiseSettings | None = None,
    trials: int = CLASSIFICATION_TRIALS,
    seed: int = 0,
    unit: str = "trial",
) -> np.ndarray:
    """The objective as a GA fitness to MINIMISE: -D_min on noisy trials, (P,).

    A gait whose body would leave its back edge (`unsupported_fraction` > 0) scores that
    fraction instead, behind every supported gait: the model's pitch does not hold there.

    `unit` "trial" (the default) measures D_min on each trial's mean cycle spectrum, the unit
    the classifier's vote decides: a gait whose cycles see independent soil patches (one that
    walks, `moves_to_new_soil`) is credited with the patch-to-patch scatter its trial averages
    away, one that probes a single patch is not. "cycle" measures it on the cycle spectra (the
    first version of the objective, which rewarded probing in place).

    Every genome is measured on the same `trials` trials per soil (common random numbers),
    drawn from seed `seed` (the run's seed) of the "ga" space, never from the space `classify`
    tests on.

    Args:
        evaluator: the evaluator that made `evaluation`.
        evaluation: `evaluator.evaluate(genomes, keep_samples=True)` of the population (or
            with `keep_intermediates=True`).
        noise: the noise settings (default `NoiseSettings()`); some noise must be on.
        trials: trials per soil, >= 2.
        seed: int >= 0.
        unit: "trial" or "cycle".

    Raises:
        ConfigError: no noise, too few trials, a bad unit, or an evaluation without samples
            or intermediates.

    """
    noise = NoiseSettings() if noise is None else noise
    if noise.is_zero:
        raise ConfigError("the classification objective needs some noise")
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 2:
        raise ConfigError(f"trials must be an integer >= 2, got {trials!r}")
    if not isinstance(evaluation, Evaluation):
        raise ConfigError(f"evaluation must be an Evaluation, got {type(evaluation).__name__}")
    if unit not in ("cycle", "trial"):
        raise ConfigError(f"unit must be 'cycle' or 'trial', got {unit!r}")
    rng = np.random.default_rng(trial_seed("ga", seed))
    distance = trial_separation(evaluator, evaluation, noise, trials, rng, unit)
    fitness = -np.minimum(distance, MAX_DISTANCE)
    unsupported = unsupported_fraction(evaluator, evaluation)
    return np.where(unsupported > 0.0, unsupported, fitness)


def unsupported_fraction(evaluator: Evaluator, evaluation: Evaluation) -> np.ndarray:
    """(P,) share of each gait's contact samples where the body is not on its back edge.

    Eq. 2 puts W/2 l_com / l_tip on each fingertip, levers from the back contact edge; with the
    tip at or behind the centre of mass (l_tip <= l_com) that is the whole weight or more, the
    load is clipped to W/2, the back edge carries nothing, and the real body tips forward over
    its fingertips: the quasi-static pitch (Eq. 3, 4: a pivot on the back edge) no longer holds
    (MuJoCo: 4-20 deg RMS off for gaits that spend 10-49 % of their contact there, against
    <= 0.12 deg for gaits that never do; docs/classification.md). The classification objectives
    rank such gaits behind every gait that stays supported: fitness = this share (> 0) instead
    of -D_min (< 0).

    Raises:
        ConfigError: an evaluation without samples or intermediates.

    """
    _, tip_z, load, lengths, _, _ = contact_data(evaluation)
    half_weight = 0.5 * evaluator.robot.params.weight_n
    mask = np.arange(tip_z.shape[1]) < lengths[:, None]
    contact = (tip_z < -evaluator.robot.params.body_radius_m) & mask
    at_cap = contact & (load >= half_weight * (1.0 - 1e-9))
    counts = contact.sum(axis=1)
    return np.where(counts > 0, at_cap.sum(axis=1) / np.maximum(counts, 1), 0.0)


_CHUNK_GAITS = 32
"""Gaits per compiled call (their R x T cycle spectra stay a few MB)."""

RIDGE = 1e-12
"""The covariance's ridge, relative to the mean squared residual (a gait whose cycles barely
scatter keeps a solvable system)."""


@deterministic_blas
def trial_separation(
    evaluator: Evaluator,
    evaluation: Evaluation,
    noise: NoiseSettings,
    trials: int,
    rng: np.random.Generator,
    unit: str = "trial",
) -> np.ndarray:
    """D_min (P,) of each gait's noisy trials, compiled (`gaitbounce.sensing.trial_kernel`).

    `min_mahalanobis` of `simulate_trials`' spectra (of their trial means for `unit` "trial"),
    computed without them.

    The same draws from `rng` as `simulate_trials(evaluator, genomes, noise, trials, rng,
    evaluation)`, the same numbers to rounding (tests/test_trial_kernel.py); the per-gait work
    does not depend on the other gaits of the batch.

    Args:
        evaluator: the evaluator that made `evaluation`.
        evaluation: with samples (`keep_samples`) or intermediates.
        noise: the noise settings.
        trials: R >= 2 trials per soil.
        rng: the generator the draws are spawned from.
        unit: "trial" (D_min of trial means) or "cycle" (of cycle spectra).

    """
    tip_y, tip_z, load, lengths, interval, closed = contact_data(evaluation)
    p = evaluator.robot.params
    soils = evaluator.soils
    n_pop, n_samples = tip_y.shape
    draws = draw_noise(rng, trials, len(soils), n_samples, noise)
    scale, exponent = eq1_coefficients(tuple(soils), p.tip_width_m, p.tip_diameter_m)
    row_scale, row_exponent = patch_coefficients(  # (R C, T)
        soils, draws.soil_factors, p.tip_width_m, p.tip_diameter_m
    )
    same_exponent = bool(
        np.array_equal(row_exponent, np.broadcast_to(exponent, row_exponent.shape))
    )
    if noise.soil_variability == 0:  # every patch is the nominal soil (its n not capped)
        factor = np.ones_like(row_scale)
    else:
        ratio = row_scale / np.where(scale > 0, scale, 1.0)
        factor = np.where(scale > 0, np.power(ratio, exponent), 1.0)  # rigid: no sinkage
    with np.errstate(divide="ignore"):  # scales and loads are >= 0: log 0 = -inf, exp -> 0
        log_scale = np.log(row_scale)
        soil_log_scale = np.log(scale)
        log_load = np.log(load)
    mask = np.arange(n_samples) < lengths[:, None]
    arrays = {
        "tip_y": tip_y,
        "depth": -p.body_radius_m - tip_z,
        "contact": (tip_z < -p.body_radius_m) & mask,
        "log_load": log_load,
        "rate": 1.0 / interval,
        "still": ~moves_to_new_soil(evaluation, p.tip_diameter_m),
    }
    constants = {
        "closed": closed,
        "cycles": noise.cycles,
        "factor": np.ascontiguousarray(factor),
        "exponent": np.ascontiguousarray(row_exponent),
        "log_scale": np.ascontiguousarray(log_scale),
        "same_exponent": same_exponent or noise.soil_variability == 0,
        "offsets": np.ascontiguousarray(draws.time_offsets_s),
        "noise": np.ascontiguousarray(draws.sensor_noise_rad),
        "soil_exponent": np.ascontiguousarray(exponent, dtype=float),
        "soil_log_scale": soil_log_scale,
        "body_length": float(p.body_length_m),
        "paper_model": evaluator.settings.bounce_model == "paper",
    }
    out = np.empty(n_pop)
    for length in np.unique(lengths):
        members = np.flatnonzero(lengths == length)
        transform = spectrum_matrix(int(length))
        for start in range(0, len(members), _CHUNK_GAITS):
            gaits = members[start : start + _CHUNK_GAITS]
            part = {
                key: np.ascontiguousarray(
                    value[gaits, :length] if value.ndim == 2 else value[gaits]
                )
                for key, value in arrays.items()
            }
            per_mean = noise.cycles if unit == "trial" else 1
            spectra = cycle_amplitudes({**part, **constants}, transform, per_mean)
            out[gaits] = min_distances(spectra, RIDGE)
    return out


def contact_data(
    evaluation: Evaluation,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """(tip_y, tip_z, load (P, S), lengths, interval (P,), closed) of an evaluation.

    From its `samples` (`keep_samples=True`, the compiled loop's) when present, else from its
    intermediates (`keep_intermediates=True`).

    Raises:
        ConfigError: an evaluation with neither.

    """
    if evaluation.samples is not None:
        c = evaluation.samples
        return c.tip_y_m, c.tip_z_m, c.load_n, c.lengths, c.sample_interval_s, c.closed
    traj, tip, load = evaluation.trajectory, evaluation.contact_point, evaluation.load
    if traj is None or tip is None or load is None:
        raise ConfigError(
            "the noisy-trial objectives need an evaluation with samples or intermediates"
        )
    return (
        np.ascontiguousarray(tip[..., 1]),
        np.ascontiguousarray(tip[..., 2]),
        np.asarray(load, dtype=float),
        np.asarray(traj.lengths),
        np.asarray(traj.sample_interval_s, dtype=float),
        bool(traj.closed),
    )


MAX_DISTANCE = 1e6
"""D_min is capped (a gait whose cycles do not scatter is infinitely separable)."""


def gaussian_pair_error(distance: float) -> float:
    """Phi(-D / 2): the error of the optimal linear rule between two Gaussians D apart."""
    return 0.5 * math.erfc(distance / (2.0 * math.sqrt(2.0)))
