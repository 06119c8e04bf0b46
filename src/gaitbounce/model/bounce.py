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
  body: B = atan(max(d - s, 0) / (l + y)).
- ``"paper"``: Eq. 4 as printed, B = max(B_nc - s / D_tip, 0), with D_tip the paper's symbol from
  Eq. 2: the distance along y from the back ground contact to the fingertip, l + y (the lever of
  Eq. 3, not the fingertip diameter D of Eq. 1). s / (l + y) is the small-angle pitch the body
  loses when the tip sinks s, so Eq. 4 is the first-order expansion of the geometric form:
  atan((d - s) / L) = atan(d / L) - s / (L (1 + (d/L)^2)) + O(s^2).

Both reduce to Eq. 3 on rigid ground and are dimensionally sound (an angle minus an angle). They
differ by the factor 1 / (1 + tan^2 B) on the sinkage term and by second-order terms: on the
swimming preset and the six default soils they agree within about 0.3 deg (tests/test_bounce.py).
The geometric form stays the default because it never overshoots (B = 0 exactly when the sinkage
takes up the whole depth) and the viewer's drawing follows it exactly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.errors import ConfigError, choice_text
from gaitbounce.model.kernel import MIN_LEVER_M

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = [
    "BOUNCE_MODELS",
    "base_poses",
    "bounce",
    "bounce_noncompliant",
    "contact",
    "depth_below_ground",
    "pitch_transform",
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
    model: str = "geometric",
) -> np.ndarray:
    """Gait bounce on soil for every soil at once (Eq. 4, read as set by `model`).

    Args:
        tip_m: (..., 3) fingertip positions, m (e.g. (P, S, 3)).
        sinkage_m: (T, ...) sinkage per soil, m (Eq. 1; e.g. (T, P, S)).
        body_radius_m: r, m.
        body_length_m: l, m.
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
        value = np.maximum(b_nc - sink / lever, 0.0)  # D_tip = l + y, the lever of Eq. 3
    else:
        raise ConfigError(choice_text("bounce_model", model, BOUNCE_MODELS))
    return np.where(in_contact, value, 0.0)


# ------------------------------------------------------------- the pitched body (Eq. 3's pivot)
def pitch_transform(
    bounce_rad: np.ndarray, body_radius_m: float, body_length_m: float
) -> np.ndarray:
    """Transforms (..., 4, 4) of the pitched body: rotation B about x through (0, -l, -r).

    T = Trans(p) Rx(B) Trans(-p), p = (0, -l, -r), the back contact point of Eq. 3. B > 0 lifts
    the front (the fingertip's side, y > -l).

    Args:
        bounce_rad: (...) gait bounce B, rad.
        body_radius_m: r, m.
        body_length_m: l, m.

    Returns:
        (..., 4, 4) transforms from the body frame to the world frame.

    """
    b = np.asarray(bounce_rad, dtype=float)
    c, s = np.cos(b), np.sin(b)
    out = np.zeros((*b.shape, 4, 4))
    out[..., 0, 0] = 1.0
    out[..., 1, 1] = c
    out[..., 1, 2] = -s
    out[..., 2, 1] = s
    out[..., 2, 2] = c
    out[..., 3, 3] = 1.0
    pivot = np.array([0.0, -body_length_m, -body_radius_m])
    # translation = p - R p
    out[..., :3, 3] = pivot - np.einsum("...ij,j->...i", out[..., :3, :3], pivot)
    return out


def base_poses(
    bounce_rad: ArrayLike,
    body_radius_m: float,
    body_length_m: float,
    offset_m: ArrayLike = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Free-flyer poses [x, y, z, qx, qy, qz, qw] of the pitched body, (..., 7).

    Args:
        bounce_rad: (...) gait bounce B, rad.
        body_radius_m: r, m.
        body_length_m: l, m.
        offset_m: (3,) world offset of the whole robot, m (gaits side by side).

    Returns:
        (..., 7) Pinocchio free-flyer configurations (position m, unit quaternion).

    """
    b = np.asarray(bounce_rad, dtype=float)
    transform = pitch_transform(b, body_radius_m, body_length_m)
    pose = np.zeros((*b.shape, 7))
    pose[..., :3] = transform[..., :3, 3] + np.asarray(offset_m, dtype=float)
    pose[..., 3] = np.sin(0.5 * b)
    pose[..., 6] = np.cos(0.5 * b)
    return pose
