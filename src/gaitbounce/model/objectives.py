"""Objective functions of the paper (Eq. 5-8) and the scalar fitnesses the GA minimises.

All functions are batched over the population (P) and read padded sample arrays with a validity
mask, as produced by `gaitbounce.model.trajectory.sample_trajectory`. The paper writes Eq. 6-8 as
sums over consecutive *via points*; here they are evaluated over consecutive *trajectory samples*
(of one closed cycle, the return to the start included, by default) at the sensor rate, which
follows the actual motion (a via-to-via segment can enter or leave contact half-way) and converges
as the rate grows. A step k-1 -> k counts as "in contact" when both samples are (alpha_k
alpha_{k-1} = 1), exactly the paper's product.

Objective values (`OBJECTIVE_KEYS`):

- "discriminability" (Eq. 5), rad^2, maximised: mean over consecutive soils of the squared
  Euclidean distance between their 128-bin bounce spectra. A pair of soils of which one sinks
  beyond Eq. 1's range (s > D/2, `soils.MAX_SINKAGE_FRACTION`) on some contact sample of the
  gait adds 0: the objective does not rest on sinkage the model cannot give.
- "distance" (Eq. 6), m per cycle, maximised for locomotion: -sum alpha_k alpha_{k-1} dy_k. A
  fingertip planted on the ground that moves back relative to the body pushes the body forward,
  so the sign is chosen to make that positive.
- "probe" (Eq. 7), m^2, minimised for a probing gait ("minimization of the absolute distance
  traveled"): sum over contact phases of (the fingertip's path length along y in the phase)^2.
  The literal per-sample sum of dy_k^2 shrinks like 1/f as the sampling rate f grows (a 50 mm
  stroke in n samples gives n (50/n)^2), so it would reward fine sampling, not probing; a
  phase's path length sum |dy_k| is sampling-independent. Unlike a phase's net displacement, it
  counts a scrub back and forth: only a tip that stays put along y while planted probes.
- "energy" (Eq. 8), J per cycle: e_n |dtheta|_1 out of contact + e_c |dtheta|_1 in contact,
  summed over both arms.
- "efficiency", m/J, maximised: distance per energy, the paper's "locomotion efficiency
  (measured either as distance traveled per time or distance per energy)" (section III); 0 for a
  gait that uses no energy. Distance per energy uses the model's energy (Eq. 8), and a ratio
  needs no exchange rate between the two (a difference such as distance/scale - energy/scale
  ranks gaits by the scales chosen).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gaitbounce.errors import ConfigError, GaitbounceError, unknown_text

__all__ = [
    "DEFAULT_ENERGY_CONTACT_J_PER_RAD",
    "DEFAULT_ENERGY_NONCONTACT_J_PER_RAD",
    "OBJECTIVE_COLUMNS",
    "OBJECTIVE_KEYS",
    "OBJECTIVE_SCALES",
    "OBJECTIVE_SETS",
    "OBJECTIVE_UNITS",
    "discriminability",
    "distance",
    "efficiency",
    "energy",
    "in_user_units",
    "probe",
    "scalar_fitness",
    "valid_pairs",
]

OBJECTIVE_KEYS = ("discriminability", "distance", "probe", "energy", "efficiency")

OBJECTIVE_UNITS: dict[str, tuple[str, float]] = {
    "discriminability": ("rad^2", 1.0),
    "distance": ("mm per cycle", 1e3),
    "probe": ("mm^2", 1e6),
    "energy": ("J per cycle", 1.0),
    "efficiency": ("mm per J", 1e3),
}
"""How each objective is shown to a user: (unit, factor from its SI value)."""

OBJECTIVE_COLUMNS: dict[str, str] = {
    "discriminability": "discriminability_rad2",
    "distance": "distance_mm",
    "probe": "probe_mm2",
    "energy": "energy_j",
    "efficiency": "efficiency_mm_per_j",
}
"""The name of each objective in files, unit included, for its value in `OBJECTIVE_UNITS`' unit
(history.csv, best_gait.json, pareto.json, a sweep's summary.csv; distance and energy are per
cycle)."""


def in_user_units(values: Mapping[str, float]) -> dict[str, float]:
    """Objective values (SI, keyed as `OBJECTIVE_KEYS`) in user units, keyed as `OBJECTIVE_COLUMNS`.

    Keys other than the five objectives are refused, so that a value never leaves without its
    unit.

    Raises:
        GaitbounceError: a key that is not an objective.

    """
    unknown = sorted(set(values) - set(OBJECTIVE_KEYS))
    if unknown:
        raise GaitbounceError(f"not objectives: {unknown}; known: {list(OBJECTIVE_KEYS)}")
    return {
        OBJECTIVE_COLUMNS[key]: float(values[key]) * OBJECTIVE_UNITS[key][1]
        for key in OBJECTIVE_KEYS
        if key in values
    }


DEFAULT_ENERGY_NONCONTACT_J_PER_RAD = 0.1
"""e_n, J/rad: moving an arm through the air. About 0.1 N m of gearmotor torque for a 95 g arm
(gravity torque ~ 0.095 kg x 9.81 m/s^2 x 0.05 m = 0.05 N m) through a lossy gearbox (~50 %)."""

DEFAULT_ENERGY_CONTACT_J_PER_RAD = 0.4
"""e_c, J/rad: moving an arm in ground contact, where it carries ~2 N at up to 0.13 m
(~0.25 N m) and drags the body, about four times the free-air torque."""

OBJECTIVE_SCALES: dict[str, float] = {
    "discriminability": 1e-4,
    "distance": 0.05,
    "probe": 1e-2,
    "energy": 1.0,
    "efficiency": 0.02,
}
"""Typical magnitudes that make the terms of a scalar fitness commensurate (value / scale ~ 1).

Measured on the default robot, soils and settings (closed cycles, exact culling): over 1,024
random initial genomes (seed 0) the 90th percentiles are 1.2e-4 rad^2 (discriminability, the
five soil pairs within Eq. 1's range), 8.8 mm (distance; 32 % of them move forward at all),
1.1e-2 m^2 (probe) and 2.6 J (energy); the swimming preset scores 1.3e-4 rad^2, 78 mm,
1.0e-2 m^2 and 4.1 J (19 mm/J). Hence discriminability 1e-4 rad^2, distance 0.05 m (a good
stroke), probe 1e-2 m^2 = (100 mm)^2 (a stroke's contact travel, squared), energy 1 J and
efficiency 0.02 m/J (the swimming gait's).
"""

OBJECTIVE_SETS: dict[str, dict[str, float]] = {
    "discriminability": {"discriminability": -1.0},
    "distance": {"distance": -1.0},
    "probe": {"probe": 1.0},
    "energy": {"energy": 1.0},
    "efficiency": {"efficiency": -1.0},
    "disc+distance": {"discriminability": -1.0, "distance": -1.0},
}
"""Named scalarisations the paper evolves: objective key -> signed weight (minimised).

A negative weight maximises that objective. Each value is divided by `OBJECTIVE_SCALES` first.
"""


def discriminability(spectra: np.ndarray, pair_valid: np.ndarray | None = None) -> np.ndarray:
    """Mean squared distance between consecutive soils' spectra (Eq. 5).

    Args:
        spectra: (T, P, K) bounce spectra, rad, soils in the configured order; T >= 2.
        pair_valid: optional (T-1, P) bool: False where the pair (soil i, soil i+1) rests on
            sinkage outside Eq. 1's range for that gait (`valid_pairs`). Such a pair adds 0 and
            still counts in the mean over the T-1 pairs, so leaving Eq. 1's range never raises
            a gait's score.

    Returns:
        (P,) rad^2, larger is more discriminable.

    Raises:
        GaitbounceError: fewer than two soils, or `pair_valid` of the wrong shape.

    """
    f = np.asarray(spectra, dtype=float)
    if f.ndim != 3 or f.shape[0] < 2:
        raise GaitbounceError(
            f"discriminability (Eq. 5) needs spectra of shape (T >= 2, P, K), got {f.shape}"
        )
    step = f[1:] - f[:-1]
    step *= step
    pairs = step.sum(axis=2)
    if pair_valid is not None:
        valid = np.asarray(pair_valid, dtype=bool)
        if valid.shape != pairs.shape:
            raise GaitbounceError(f"pair_valid must have shape {pairs.shape}, got {valid.shape}")
        pairs = np.where(valid, pairs, 0.0)
    return pairs.mean(axis=0)


def valid_pairs(invalid_samples: np.ndarray) -> np.ndarray:
    """(T, P) counts of samples beyond Eq. 1's range -> (T-1, P) bool: both soils in range."""
    ok = np.asarray(invalid_samples) == 0
    return ok[1:] & ok[:-1]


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


def probe(
    tip_y_m: np.ndarray, alpha: np.ndarray, mask: np.ndarray, closed: bool = False
) -> np.ndarray:
    """Squared fingertip travel along y in contact, m^2 (Eq. 7, "absolute distance traveled").

    Sum over contact phases (maximal runs of in-contact steps) of the squared length of the
    fingertip's path along y in the phase, sum |y_k - y_{k-1}|: a planted tip scrubbed 50 mm
    back and 50 mm forward travels 100 mm and scores (100 mm)^2; a tip that goes straight down
    and up scores 0. The path length converges as the sensor rate grows (the per-sample sum of
    squares would shrink as 1/f). In a closed cycle the last phase continues into the first one
    when the tip is in contact across the end of the cycle.

    Args:
        tip_y_m: (P, S) fingertip y, m.
        alpha: (P, S) bool ground contact.
        mask: (P, S) bool valid samples (a prefix of each row).
        closed: the rows are closed cycles (their last valid sample is the first one again).

    Returns:
        (P,) m^2, zero for a gait whose planted tip does not slide along y.

    """
    travel = np.abs(np.diff(np.asarray(tip_y_m, dtype=float), axis=1))
    steps = _contact_steps(alpha, mask)
    n_pop, n_steps = steps.shape
    if n_steps == 0:
        return np.zeros(n_pop)
    starts = steps & ~np.pad(steps, ((0, 0), (1, 0)))[:, :-1]
    phase = np.cumsum(starts, axis=1)  # phase number of each step (0 before the first phase)
    if closed:
        # The last step of row p is step lengths[p] - 2; when it and the first step are both in
        # contact, the last phase is the first one, continued: relabel it 1.
        last = np.maximum(mask.sum(axis=1) - 2, 0)
        rows = np.arange(n_pop)
        wraps = steps[:, 0] & steps[rows, last] & (phase[rows, last] > 1)
        phase = np.where(wraps[:, None] & (phase == phase[rows, last][:, None]), 1, phase)
    label = (np.arange(n_pop)[:, None] * (n_steps + 1) + phase).ravel()
    path = np.bincount(
        label, weights=np.where(steps, travel, 0.0).ravel(), minlength=n_pop * (n_steps + 1)
    ).reshape(n_pop, n_steps + 1)
    return np.sum(path**2, axis=1)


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


def efficiency(distance_m: np.ndarray, energy_j: np.ndarray) -> np.ndarray:
    """Distance per energy, m/J: `distance / energy` where energy > 0, else 0.

    Args:
        distance_m: (P,) forward progress per cycle (Eq. 6), m.
        energy_j: (P,) energy per cycle (Eq. 8), J, >= 0.

    Returns:
        (P,) m/J, negative for a gait that moves backwards.

    """
    d = np.asarray(distance_m, dtype=float)
    e = np.asarray(energy_j, dtype=float)
    return np.where(e > 0, d / np.where(e > 0, e, 1.0), 0.0)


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
            "efficiency" (distance per energy), "disc+distance".
        weights: optional non-negative multipliers per objective key of that set.

    Returns:
        (P,) fitness, dimensionless, lower is better.

    Raises:
        ConfigError: unknown set name, weight key outside the set, a negative or non-finite
            weight, or a missing objective.

    """
    if name not in OBJECTIVE_SETS:
        raise ConfigError(unknown_text("objective set", [name], OBJECTIVE_SETS))
    terms = OBJECTIVE_SETS[name]
    weights = dict(weights or {})
    unknown = [key for key in weights if key not in terms]
    if unknown:
        raise ConfigError(
            f"weights for objective set {name!r}: {unknown_text('weight', unknown, terms)}"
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
