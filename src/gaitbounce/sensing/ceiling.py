"""The information ceiling: the best accuracy any gait could reach under a noise model.

A gait only sees a soil through the sinkage it causes at the loads it applies (Eq. 1, 2); the
gait bounce and its spectrum are functions of that sinkage. So no gait, and no classifier on
its bounce, can tell soils apart better than a classifier given the *exact* sinkage of each
trial's soil patch at every load the robot can apply, with a perfect sensor. `ceiling_accuracy`
measures that: `draws` patches per soil from the noise model's soil variability
(`gaitbounce.sensing.noise.draw_noise`), the log-sinkage of each at `CEILING_LOADS` loads
spread over the loads the robot can apply in contact (`contact_load_range`: from the least
load of any pose whose fingertip reaches below the ground to m g / 2, Eq. 2's clamp; 1.63 to
3.63 N for the shipped robot), a k-nearest-neighbour classifier on standardised
features (k = `CEILING_NEIGHBOURS`; with thousands of draws it approaches the Bayes rule
from below) trained on one set of draws and scored on another.

Under the independent model at v = 0.1, neighbouring default soils overlap even in this ideal
reading (a single load gives about 0.81, the whole load range about 0.91): the cap comes from
the noise model, not from gaits. Under the stiffness model the same soils separate (about 1.0).
The load range counts poses whatever their collisions, so it is the widest a gait could use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import Soil, sinkage_table
from gaitbounce.sensing.noise import NoiseSettings, draw_noise, perturb_soils, trial_seed

__all__ = [
    "CEILING_DRAWS",
    "CEILING_LOADS",
    "CEILING_NEIGHBOURS",
    "ceiling_accuracy",
    "contact_load_range",
    "wilson_interval",
]

CEILING_LOADS = 12
"""Loads at which the exact sinkage is read, evenly over (0, m g / 2]."""

CEILING_DRAWS = 2000
"""Soil patches per soil, for training and again for testing."""

CEILING_NEIGHBOURS = 25

_LOG_FLOOR_M = 1e-7  # a rigid soil's zero sinkage, for the logarithm


def ceiling_accuracy(
    robot: Robot,
    soils: Sequence[Soil],
    noise: NoiseSettings,
    draws: int = CEILING_DRAWS,
    seed: int = 0,
) -> dict[str, Any]:
    """The best accuracy any gait could reach on `soils` under `noise`'s soil variability.

    Args:
        robot: the robot (its fingertip width and diameter, and m g / 2).
        soils: T >= 2 soils.
        noise: the noise settings; only the soil model and variability matter (a perfect
            sensor, no jitter).
        draws: patches per soil, >= 50, in each of the training and the test set.
        seed: seed (int >= 0) of the draws, in the "test" seed space.

    Returns:
        {"accuracy", "ci95" ([lo, hi], Wilson), "loads_n", "draws", "neighbours"}.

    Raises:
        ConfigError: fewer than two soils or too few draws.

    """
    soils = list(soils)
    if len(soils) < 2:
        raise ConfigError("the ceiling needs at least two soils")
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 50:
        raise ConfigError(f"draws must be an integer >= 50, got {draws!r}")
    from sklearn.neighbors import KNeighborsClassifier
    from sklearn.preprocessing import StandardScaler

    p = robot.params
    least, top = contact_load_range(robot)
    loads = np.linspace(least, top, CEILING_LOADS)
    train_ss, test_ss = trial_seed("test", seed).spawn(2)
    sets = []
    for ss in (train_ss, test_ss):
        factors = draw_noise(np.random.default_rng(ss), draws, len(soils), 1, noise).soil_factors
        patches = [s for row in perturb_soils(soils, factors) for s in row]  # (R, T) flattened
        sinkage, _ = sinkage_table(loads, p.tip_width_m, p.tip_diameter_m, patches)
        x = np.log(sinkage + _LOG_FLOOR_M)  # (R T, loads)
        y = np.tile(np.arange(len(soils)), draws)
        sets.append((x, y))
    (x_train, y_train), (x_test, y_test) = sets
    scaler = StandardScaler().fit(x_train)
    model = KNeighborsClassifier(n_neighbors=CEILING_NEIGHBOURS)
    model.fit(scaler.transform(x_train), y_train)
    correct = int(np.sum(model.predict(scaler.transform(x_test)) == y_test))
    total = len(y_test)
    return {
        "accuracy": correct / total,
        "ci95": list(wilson_interval(correct, total)),
        "loads_n": [float(v) for v in loads],
        "draws": draws,
        "neighbours": CEILING_NEIGHBOURS,
    }


Z95 = 1.959963984540054  # the 97.5 % quantile of the standard normal


def contact_load_range(robot: Robot, steps: int = 41) -> tuple[float, float]:
    """(least, largest) Eq. 2 load of a fingertip in contact, N, over a joint-angle grid.

    The grid has `steps` values per joint between its limits; the largest load is m g / 2,
    Eq. 2's clamp (a tip at or behind the back contact point carries half the weight).
    """
    from gaitbounce.model.gait import joint_limits_deg

    p = robot.params
    low, high = joint_limits_deg(robot)
    axes = [np.linspace(low[k], high[k], steps) for k in range(3)]
    q = np.radians(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3))
    touching = robot.contact_point(q)[:, 2] < -p.body_radius_m
    load = robot.fingertip_load(q[touching])
    top = 0.5 * p.total_mass_kg * p.gravity_m_s2
    if not len(load):
        raise ConfigError("no pose of this robot reaches the ground: no load to read soils at")
    return float(load.min()), top


def wilson_interval(successes: int, total: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if total <= 0:
        raise ConfigError("the interval needs at least one trial")
    phat = successes / total
    denominator = 1.0 + z * z / total
    centre = (phat + z * z / (2 * total)) / denominator
    half = z * math.sqrt(phat * (1 - phat) / total + z * z / (4 * total * total)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)
