"""Limb/terrain interaction model: ground contact and gait bounce (Eq. 3, 4; load: robot.py).

The gait bounce B is the body's pitch, rad, while the fingertips push it up off the ground.
Every function works on whole batches (population x samples, and soils in front for B).

Bounce models (`BOUNCE_MODELS`)
-------------------------------
The fingertip at (y, z) in the body frame reaches d = -r - z below the resting ground z = -r
(d > 0 in contact). On rigid ground it lifts the front of the body pivoting on the back contact
point y = -l, so the pitch is B_nc = atan(d / (l + y)) (Eq. 3). On soil the tip sinks by s
(Eq. 1, Bekker) under its load W (Eq. 2):

- ``"geometric"`` (default): the tip sinks s into the soil, so only the remaining depth lifts the
  body: B = atan(max(d - s, 0) / (l + y)). This keeps units consistent (a length minus a length)
  and reduces to Eq. 3 on rigid ground.
- ``"paper"``: the literal Eq. 4, B = max(B_nc - s / D, 0), which subtracts the length ratio s/D
  from an angle.

Why geometric is the default: with the shipped fingertip (D = 25 mm) and the six default soils at
about 2 N per tip, Eq. 1 gives s of about 39, 9.4, 4.2, 2.9, 1.5 and 0.84 mm, so s/D is 1.6, 0.38,
0.17, 0.12, 0.06 and 0.03 rad. Even the swimming preset's deep stroke (57.5 mm below the
ground, B_nc ~ 0.24 rad) leaves the paper's B at exactly zero on snow and dry sand, so two of the
six curves coincide. Checked numerically on the swimming preset (tests/test_bounce.py): "paper"
gives four distinct nonzero curves with snow and dry sand both identically 0; "geometric" gives
six distinct curves, peak 3.8 deg on snow up to 13.6 deg on clayey loam.
"""

from __future__ import annotations

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.kernel import MIN_LEVER_M

__all__ = [
    "BOUNCE_MODELS",
    "bounce",
    "bounce_noncompliant",
    "contact",
    "depth_below_ground",
]

BOUNCE_MODELS = ("geometric", "paper")
"""Valid readings of Eq. 4 (see the module docstring)."""


def contact(tip_m: np.ndarray, body_radius_m: float) -> np.ndarray:
    """Ground contact alpha: True where the fingertip is below the resting ground z = -r.

    Args:
        tip_m: (..., 3) fingertip positions, m.
        body_radius_m: r, m.

    Returns:
        (...) bool, the paper's alpha (Eq. 6-8).

    """
    return np.asarray(tip_m)[..., 2] < -body_radius_m


def depth_below_ground(tip_m: np.ndarray, body_radius_m: float) -> np.ndarray:
    """How far the fingertip reaches below the resting ground, -r - z, m (negative above it)."""
    return -body_radius_m - np.asarray(tip_m)[..., 2]


def bounce_noncompliant(
    tip_m: np.ndarray, body_radius_m: float, body_length_m: float
) -> np.ndarray:
    """Gait bounce on rigid smooth ground, B_nc = atan((-r - z) / (l + y)) in contact (Eq. 3).

    The body rests (B = 0) while the fingertip is above the ground. The lever l + y is kept at
    >= 1 mm so a tip at or behind the back contact point gives a finite angle (no real pose of
    TerminatorBot reaches that far back).

    Args:
        tip_m: (..., 3) fingertip positions, m.
        body_radius_m: r, m.
        body_length_m: l, m.

    Returns:
        (...) pitch, rad, >= 0.

    """
    tip = np.asarray(tip_m, dtype=float)
    depth = np.maximum(depth_below_ground(tip, body_radius_m), 0.0)
    lever = np.maximum(body_length_m + tip[..., 1], MIN_LEVER_M)
    return np.arctan(depth / lever)


def bounce(
    tip_m: np.ndarray,
    sinkage_m: np.ndarray,
    body_radius_m: float,
    body_length_m: float,
    tip_diameter_m: float,
    model: str = "geometric",
) -> np.ndarray:
    """Gait bounce on soil for every soil at once (Eq. 4, read as set by `model`).

    Args:
        tip_m: (..., 3) fingertip positions, m (e.g. (P, S, 3)).
        sinkage_m: (T, ...) sinkage per soil, m (Eq. 1; e.g. (T, P, S)).
        body_radius_m: r, m.
        body_length_m: l, m.
        tip_diameter_m: D, m (used by the "paper" model).
        model: "geometric" (default) or "paper" (see the module docstring).

    Returns:
        (T, ...) bounce B, rad, >= 0; zero wherever the tip is off the ground.

    Raises:
        ConfigError: unknown model.

    """
    tip = np.asarray(tip_m, dtype=float)
    sink = np.asarray(sinkage_m, dtype=float)
    in_contact = contact(tip, body_radius_m)
    lever = np.maximum(body_length_m + tip[..., 1], MIN_LEVER_M)
    if model == "geometric":
        depth = depth_below_ground(tip, body_radius_m)
        value = np.arctan(np.maximum(depth - sink, 0.0) / lever)
    elif model == "paper":
        b_nc = bounce_noncompliant(tip, body_radius_m, body_length_m)
        value = np.maximum(b_nc - sink / tip_diameter_m, 0.0)
    else:
        raise ConfigError(f"bounce_model must be one of {list(BOUNCE_MODELS)}, got {model!r}")
    return np.where(in_contact, value, 0.0)
