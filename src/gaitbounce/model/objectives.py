"""Objective functions of the paper (Eq. 5-8) and the scalar fitnesses the GA minimises.

All functions are batched over the population (P) and read padded sample arrays with a validity
mask, as produced by `gaitbounce.model.gait.sample_trajectory`. The paper writes Eq. 6-8 as sums
over consecutive *via points*; here they are evaluated over consecutive *trajectory samples* at the
sensor rate, which follows the actual motion (a via-to-via segment can enter or leave contact
half-way) and converges as the rate grows. A step k-1 -> k counts as "in contact" when both samples
are (alpha_k alpha_{k-1} = 1), exactly the paper's product.

Objective values (`OBJECTIVE_KEYS`):

- "discriminability" (Eq. 5), rad^2, maximised: mean over consecutive soils of the squared
  Euclidean distance between their 128-bin bounce spectra.
- "distance" (Eq. 6), m per cycle, maximised for locomotion: -sum alpha_k alpha_{k-1} dy_k. A
  fingertip planted on the ground that moves back relative to the body pushes the body forward,
  so the sign is chosen to make that positive.
- "probe" (Eq. 7), m^2, minimised for a probing gait: sum over contact phases of (net dy of the
  phase)^2. The literal per-sample sum of dy_k^2 shrinks like 1/f as the sampling rate f grows
  (a 50 mm stroke in n samples gives n (50/n)^2), so it would reward fine sampling, not probing;
  the net displacement of each contact phase is sampling-independent.
- "energy" (Eq. 8), J per cycle: e_n |dtheta|_1 out of contact + e_c |dtheta|_1 in contact,
  summed over both arms.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gaitbounce.errors import ConfigError, GaitbounceError

__all__ = [
    "DEFAULT_ENERGY_CONTACT_J_PER_RAD",
    "DEFAULT_ENERGY_NONCONTACT_J_PER_RAD",
    "OBJECTIVE_KEYS",
    "OBJECTIVE_SCALES",
    "OBJECTIVE_SETS",
    "discriminability",
    "distance",
    "energy",
    "probe",
    "scalar_fitness",
]

OBJECTIVE_KEYS = ("discriminability", "distance", "probe", "energy")

DEFAULT_ENERGY_NONCONTACT_J_PER_RAD = 0.1
"""e_n, J/rad: moving an arm through the air. About 0.1 N m of gearmotor torque for a 95 g arm
(gravity torque ~ 0.095 kg x 9.81 m/s^2 x 0.05 m = 0.05 N m) through a lossy gearbox (~50 %)."""

DEFAULT_ENERGY_CONTACT_J_PER_RAD = 0.4
"""e_c, J/rad: moving an arm in ground contact, where it carries ~2 N at up to 0.13 m
(~0.25 N m) and drags the body, about four times the free-air torque."""

OBJECTIVE_SCALES: dict[str, float] = {
    "discriminability": 1e-3,
    "distance": 0.05,
    "probe": 2.5e-3,
    "energy": 1.0,
}
"""Typical magnitudes that make the terms of a scalar fitness commensurate (value / scale ~ 1).

Measured on the default robot, soils and settings: over 1,024 random initial genomes the 90th
percentiles are about 1.3e-3 rad^2 (discriminability), 0.04 m (distance), 1.6e-3 m^2 (probe) and
2 J (energy); the swimming preset scores 2.9e-3 rad^2, 0.075 m, 5.7e-3 m^2 and 3.8 J. Hence
discriminability 1e-3 rad^2, distance 0.05 m (a good stroke), probe 2.5e-3 m^2 = (50 mm)^2 (one
stroke's net travel, squared) and energy 1 J.
"""

OBJECTIVE_SETS: dict[str, dict[str, float]] = {
    "discriminability": {"discriminability": -1.0},
    "distance": {"distance": -1.0},
    "probe": {"probe": 1.0},
    "energy": {"energy": 1.0},
    "efficiency": {"distance": -1.0, "energy": 1.0},
    "disc+distance": {"discriminability": -1.0, "distance": -1.0},
}
"""Named scalarisations the paper evolves: objective key -> signed weight (minimised).

A negative weight maximises that objective. Each value is divided by `OBJECTIVE_SCALES` first.
"""


def discriminability(spectra: np.ndarray) -> np.ndarray:
    """Mean squared distance between consecutive soils' spectra (Eq. 5).

    Args:
        spectra: (T, P, K) bounce spectra, rad, soils in the configured order; T >= 2.

    Returns:
        (P,) rad^2, larger is more discriminable.

    Raises:
        GaitbounceError: fewer than two soils.

    """
    f = np.asarray(spectra, dtype=float)
    if f.ndim != 3 or f.shape[0] < 2:
        raise GaitbounceError(
            f"discriminability (Eq. 5) needs spectra of shape (T >= 2, P, K), got {f.shape}"
        )
    step = f[1:] - f[:-1]
    step *= step
    return step.sum(axis=2).mean(axis=0)


def _row_sum(values: np.ndarray) -> np.ndarray:
    """(P, K) -> (P,) sums taken in sample order, so trailing padding zeros never change them.

    `np.sum` sums pairwise in blocks that depend on the row length, so the same gait padded to a
    different length (another batch) would differ in the last bit; a running sum does not.
    """
    if values.shape[1] == 0:
        return np.zeros(values.shape[0])
    return np.cumsum(values, axis=1)[:, -1]


def _contact_steps(alpha: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(P, S-1) bool: step k-1 -> k lies in contact (alpha_k alpha_{k-1}) between valid samples."""
    a = np.asarray(alpha, dtype=bool) & np.asarray(mask, dtype=bool)
    return a[:, 1:] & a[:, :-1]


def distance(tip_y_m: np.ndarray, alpha: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Forward progress per cycle, m (Eq. 6): -sum of alpha_k alpha_{k-1} (y_k - y_{k-1}).

    Args:
        tip_y_m: (P, S) fingertip y in the body frame, m.
        alpha: (P, S) bool ground contact.
        mask: (P, S) bool valid samples.

    Returns:
        (P,) m; positive when planted tips are pulled back (the body moves forward).

    """
    dy = np.diff(np.asarray(tip_y_m, dtype=float), axis=1)
    return -_row_sum(np.where(_contact_steps(alpha, mask), dy, 0.0))


def probe(tip_y_m: np.ndarray, alpha: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Squared fingertip travel in contact, m^2 (Eq. 7, sampling-independent reading).

    Sum over contact phases (maximal runs of in-contact steps) of the squared net y displacement
    of the phase; see the module docstring for why not the per-sample sum of squares.

    Args:
        tip_y_m: (P, S) fingertip y, m.
        alpha: (P, S) bool ground contact.
        mask: (P, S) bool valid samples.

    Returns:
        (P,) m^2, zero for a gait whose planted tip does not slide along y.

    """
    dy = np.diff(np.asarray(tip_y_m, dtype=float), axis=1)
    steps = _contact_steps(alpha, mask)
    n_pop, n_steps = steps.shape
    if n_steps == 0:
        return np.zeros(n_pop)
    starts = steps & ~np.pad(steps, ((0, 0), (1, 0)))[:, :-1]
    phase = np.cumsum(starts, axis=1)  # phase number of each step (0 before the first phase)
    label = (np.arange(n_pop)[:, None] * (n_steps + 1) + phase).ravel()
    net = np.bincount(
        label, weights=np.where(steps, dy, 0.0).ravel(), minlength=n_pop * (n_steps + 1)
    )
    return np.sum(net.reshape(n_pop, n_steps + 1) ** 2, axis=1)


def energy(
    q_rad: np.ndarray,
    alpha: np.ndarray,
    mask: np.ndarray,
    noncontact_j_per_rad: float = DEFAULT_ENERGY_NONCONTACT_J_PER_RAD,
    contact_j_per_rad: float = DEFAULT_ENERGY_CONTACT_J_PER_RAD,
    arms: int = 2,
) -> np.ndarray:
    """Energy per cycle, J (Eq. 8): e_n |dtheta|_1 out of contact + e_c |dtheta|_1 in contact.

    Args:
        q_rad: (P, S, 3) joint angles of one arm, rad.
        alpha: (P, S) bool ground contact.
        mask: (P, S) bool valid samples.
        noncontact_j_per_rad: e_n, J/rad.
        contact_j_per_rad: e_c, J/rad.
        arms: number of (mirrored) arms that make the same rotation.

    Returns:
        (P,) J.

    """
    q = np.asarray(q_rad, dtype=float)
    valid = np.asarray(mask, dtype=bool)
    rotation = np.sum(np.abs(np.diff(q, axis=1)), axis=2)  # (P, S-1) rad, L1 over joints
    rotation = np.where(valid[:, 1:] & valid[:, :-1], rotation, 0.0)
    rate = np.where(_contact_steps(alpha, mask), contact_j_per_rad, noncontact_j_per_rad)
    return arms * _row_sum(rate * rotation)


def scalar_fitness(
    objectives: Mapping[str, np.ndarray],
    name: str,
    weights: Mapping[str, float] | None = None,
) -> np.ndarray:
    """Combine objective values into one value per gait to MINIMISE.

    fitness = sum over terms of sign * weight * value / scale, with the signs of `OBJECTIVE_SETS`
    (maximised objectives enter negatively), weights 1 by default and `OBJECTIVE_SCALES`.

    Args:
        objectives: (P,) arrays keyed as `OBJECTIVE_KEYS` (e.g. `Evaluation.objectives`).
        name: one of `OBJECTIVE_SETS`: "discriminability", "distance", "probe", "energy",
            "efficiency" (distance and energy), "disc+distance".
        weights: optional non-negative multipliers per objective key of that set.

    Returns:
        (P,) fitness, dimensionless, lower is better.

    Raises:
        ConfigError: unknown set name, weight key outside the set, a negative or non-finite
            weight, or a missing objective.

    """
    if name not in OBJECTIVE_SETS:
        raise ConfigError(f"unknown objective set {name!r}; valid: {', '.join(OBJECTIVE_SETS)}")
    terms = OBJECTIVE_SETS[name]
    weights = dict(weights or {})
    unknown = sorted(set(weights) - set(terms))
    if unknown:
        raise ConfigError(
            f"weights for objective set {name!r} may only name {sorted(terms)}, got {unknown}"
        )
    total = None
    for key, sign in terms.items():
        w = weights.get(key, 1.0)
        if isinstance(w, bool) or not isinstance(w, int | float) or not np.isfinite(w) or w < 0:
            raise ConfigError(f"weight {key!r} must be a finite number >= 0, got {w!r}")
        if key not in objectives:
            raise ConfigError(f"objective {key!r} is missing; have {sorted(objectives)}")
        term = sign * w * np.asarray(objectives[key], dtype=float) / OBJECTIVE_SCALES[key]
        total = term if total is None else total + term
    return np.asarray(total)
