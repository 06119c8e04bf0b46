"""The information ceiling: the best accuracy any gait could reach under a noise model.

A gait only sees a soil through the sinkage it causes at the loads it applies (Eq. 1, 2); the
gait bounce and its spectrum are functions of that sinkage. Eq. 1 has two parameters a patch
of soil can change: its exponent n and its modulus M = k_c + b k_phi (b the fingertip width),
and the sinkage at any two loads fixes both. So no gait, and no classifier on its bounce, can
tell soils apart better than the Bayes rule that knows each trial patch's exact (n, M), with a
perfect sensor. `ceiling_accuracy` computes that rule from the noise model's exact densities of
(n, M) per soil and scores it on `draws` patches per soil drawn as the trials draw them:

- "stiffness": n is the soil's own and M = M_soil exp(v eps): a patch's n names its soil among
  soils of different n, and soils sharing an n are told apart by the log-normal densities of M;
- "independent": n ~ n_soil Uniform(1 - v, 1 + v) and M = k_c U1 + b k_phi U2, whose density is
  the convolution of two uniforms (a trapezoid).

The estimate is a Monte Carlo average of an exact rule (its Wilson interval is given), so it is
the ceiling itself, not a bound from one side. Rigid soils (no sinkage at any load) are told
from every compliant soil. Under the independent model at v = 0.1 the default six soils give
about 0.93 for one patch: neighbouring soils overlap even for a perfect reading; a walking gait
whose 3-cycle trial sees 3 patches is capped at about 0.98 instead. Under the stiffness model
their n differ and the ceiling is 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import Soil
from gaitbounce.sensing.noise import NoiseSettings, draw_noise, perturbed_parameters, trial_seed

__all__ = ["CEILING_DRAWS", "Z95", "ceiling_accuracy", "wilson_interval"]

CEILING_DRAWS = 20000
"""Soil patches per soil the Bayes rule is scored on."""

Z95 = 1.959963984540054  # the 97.5 % quantile of the standard normal
_N_TOL = 1e-9  # relative: a patch's n equals its soil's under the stiffness model


def ceiling_accuracy(
    robot: Robot,
    soils: Sequence[Soil],
    noise: NoiseSettings,
    draws: int = CEILING_DRAWS,
    seed: int = 0,
    patches: int = 1,
) -> dict[str, Any]:
    """The best accuracy any gait could reach on `soils` under `noise`'s soil variability.

    A trial that stays on one patch (`patches=1`, a gait that does not advance a tip diameter
    per cycle) is capped by one patch's (n, M); a walking gait's trial of C cycles sees C
    independent patches (`patches=C`), and the Bayes rule on all of them (the product of their
    likelihoods) can do better than any single patch allows.

    Args:
        robot: the robot (its fingertip width b of M = k_c + b k_phi).
        soils: T >= 2 soils (n (1 + v) < 3 for every compliant one under the independent
            model, where Eq. 1's cap of n would make the density of n not uniform).
        noise: the noise settings; only the soil model and variability matter (a perfect
            sensor, no jitter).
        draws: trials per soil, >= 50.
        seed: seed (int >= 0) of the draws, in the "test" seed space (streams of their own,
            apart from the trials a gait is scored on with the same seed).
        patches: independent patches per trial, >= 1.

    Returns:
        {"accuracy", "ci95" ([lo, hi], Wilson), "draws", "patches", "method"}.

    Raises:
        ConfigError: fewer than two soils, too few draws, or a soil outside the rule's domain.

    """
    soils = list(soils)
    if len(soils) < 2:
        raise ConfigError("the ceiling needs at least two soils")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 50:
        raise ConfigError(f"draws must be an integer >= 50, got {draws!r}")
    if isinstance(patches, bool) or not isinstance(patches, int) or patches < 1:
        raise ConfigError(f"patches must be an integer >= 1, got {patches!r}")
    v = noise.soil_variability
    if noise.soil_model == "independent" and any(
        not s.rigid and s.n * (1 + v) >= 3.0 for s in soils
    ):
        raise ConfigError("the ceiling's exact rule needs n (1 + v) < 3 for every soil")
    b = robot.params.tip_width_m
    rng = np.random.default_rng(trial_seed("test", seed).spawn(4)[2])  # [0:2] are classify's
    factors = draw_noise(rng, draws, len(soils), 1, replace(noise, cycles=patches)).soil_factors
    n, k_c, k_phi, rigid = perturbed_parameters(soils, factors)  # (draws x patches, T)
    m = np.where(rigid, math.nan, k_c + b * k_phi)
    n = np.where(rigid, math.nan, n)
    likelihood = np.zeros((*n.shape, len(soils)))  # (patch, true soil, candidate soil)
    for c, soil in enumerate(soils):
        if soil.rigid:
            likelihood[..., c] = np.isnan(n).astype(float)
            continue
        with np.errstate(invalid="ignore"):
            likelihood[..., c] = _density(n, m, soil, b, noise)
    with np.errstate(divide="ignore"):
        log_likelihood = np.log(likelihood).reshape(draws, patches, len(soils), len(soils))
    correct = np.argmax(log_likelihood.sum(axis=1), axis=-1) == np.arange(len(soils))
    correct[:, rigid] = True  # zero sinkage at every load: no compliant soil gives that
    total = correct.size
    hits = int(correct.sum())
    return {
        "accuracy": hits / total,
        "ci95": list(wilson_interval(hits, total)),
        "draws": draws,
        "patches": patches,
        "method": f"Bayes rule on the exact (n, k) of {patches} patch(es) per trial, "
        f"{noise.soil_model} model",
    }


def _density(n: np.ndarray, m: np.ndarray, soil: Soil, b: float, noise: NoiseSettings):
    """Density of the patches' (n, M) under candidate `soil` (zero where it cannot be)."""
    v = noise.soil_variability
    nominal = soil.k_c + b * soil.k_phi
    if noise.soil_model == "stiffness":
        same_n = np.abs(n - soil.n) <= _N_TOL * soil.n
        if v == 0:
            return (same_n & (np.abs(m - nominal) <= 1e-9 * nominal)).astype(float)
        z = (np.log(m) - math.log(nominal)) / v
        return np.where(same_n, np.exp(-0.5 * z * z) / (v * m), 0.0)
    if v == 0:
        return (np.abs(n - soil.n) <= _N_TOL * soil.n) & (np.abs(m - nominal) <= 1e-9 * nominal)
    inside = (n >= soil.n * (1 - v)) & (n <= soil.n * (1 + v))
    return np.where(inside, 1.0 / (2 * v * soil.n), 0.0) * _uniform_sum_pdf(
        m, soil.k_c, b * soil.k_phi, v
    )


def _uniform_sum_pdf(x: np.ndarray, a: float, c: float, v: float) -> np.ndarray:
    """Density of a U1 + c U2, U1, U2 ~ Uniform(1 - v, 1 + v) independent (a trapezoid)."""
    lo1, hi1, lo2, hi2 = a * (1 - v), a * (1 + v), c * (1 - v), c * (1 + v)
    overlap = np.clip(np.minimum(hi1, x - lo2) - np.maximum(lo1, x - hi2), 0.0, None)
    if hi1 - lo1 <= 0:  # a = 0 (no cohesive modulus): M = c U2 alone
        return np.where((x >= lo2) & (x <= hi2), 1.0 / (hi2 - lo2), 0.0)
    return overlap / ((hi1 - lo1) * (hi2 - lo2))


def wilson_interval(successes: int, total: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if total <= 0:
        raise ConfigError("the interval needs at least one trial")
    phat = successes / total
    denominator = 1.0 + z * z / total
    centre = (phat + z * z / (2 * total)) / denominator
    half = z * math.sqrt(phat * (1 - phat) / total + z * z / (4 * total * total)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)
