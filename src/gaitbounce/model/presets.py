"""Gait presets: "swimming" (the paper's Fig. 2) and "probe", drawn on the shipped robot and scaled.

Each preset is 9 fingertip waypoints (the contact point, m, left arm) turned into whole-degree
via angles by inverse kinematics. They are drawn on the shipped robot (`PRESETS`) and carried
to another robot: x and y about its left shoulder, z about its resting ground z = -r, all scaled
by its arm's reach (upper arm + forearm) over the shipped 130 mm; the swimming stroke's pull-back
is re-aimed at the robot's own back contact point (y = -l). On the shipped robot the scale is 1
and the presets are what they always were. A robot whose arm cannot reach a scaled waypoint
within its joint limits gets a `GaitError` naming the waypoint, its distance and the reach.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.errors import GaitError

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = ["PRESETS", "design_preset", "preset_waypoints"]


def design_preset(name: str, robot: Robot) -> np.ndarray:
    """(9, 3) whole-degree via angles of preset `name` designed for `robot` (left arm).

    IK starts from the shipped robot's preset angles, so that another arm takes the same
    posture branch (there they are a solution already and come back unchanged).

    Raises:
        GaitError: unknown name, or a waypoint out of reach of this robot's arm within its
            joint limits (names the waypoint, its distance and the arm's reach).

    """
    waypoints = preset_waypoints(name, robot)
    first = np.radians(np.asarray(_SHIPPED_PRESET_DEG[name], dtype=float))
    waypoints, target, q, ok, residual = _solve(robot, waypoints, first)
    if not np.all(ok):
        raise GaitError(_unreachable_text(name, robot, waypoints, target, residual, ok))
    return np.round(np.degrees(q)).astype(np.int64)


def _solve(robot: Robot, waypoints: np.ndarray, first: np.ndarray) -> tuple[np.ndarray, ...]:
    """IK of contact-point waypoints: (waypoints, fingertip targets, q rad, ok, residual m).

    The waypoints are for the point where the fingertip meets the ground (the lowest point of
    its cylinder); IK places the fingertip frame, offset from it by an amount that depends on
    the tip's orientation: iterate on that offset (it settles in a few steps).
    """
    target = waypoints
    q, ok, residual = robot.inverse_kinematics_batch(target, first)
    for _ in range(_PRESET_ITERATIONS):
        offset = robot.fingertip_position(q) - robot.contact_point(q)
        moved = float(np.max(np.abs(waypoints + offset - target)))
        target = waypoints + offset
        q, ok, residual = robot.inverse_kinematics_batch(target, q)
        if moved < 1e-9:
            break
    return waypoints, target, q, ok, residual


def _unreachable_text(
    name: str,
    robot: Robot,
    waypoints: np.ndarray,
    target: np.ndarray,
    residual: np.ndarray,
    ok: np.ndarray,
) -> str:
    """Why preset `name` cannot be drawn on `robot`: its first unreachable waypoint and the arm."""
    p = robot.params
    bad = int(np.flatnonzero(~ok)[0])
    reach = p.upper_arm_length_m + p.forearm_length_m
    distance = float(np.linalg.norm(target[bad] - np.asarray(p.shoulder_position_m)))
    where = ", ".join(f"{v * 1000:.1f}" for v in waypoints[bad])
    return (
        f"preset {name!r} does not fit this robot: waypoint {bad} ({_WAYPOINT_ROLES[name][bad]}, "
        f"({where}) mm; the fingertip {distance * 1000:.1f} mm from the shoulder, arm reach "
        f"{reach * 1000:.0f} mm, presets scaled x{reach / _REFERENCE_REACH_M:.3f}) is out of reach "
        f"within the joint limits ({residual[bad] * 1000:.1f} mm off); evolve a gait for this "
        f"robot instead (gaitbounce evolve --urdf)"
    )


_PRESET_ITERATIONS = 12


def _line(
    a: tuple[float, float, float], b: tuple[float, float, float], n: int
) -> list[tuple[float, float, float]]:
    """N points from a (excluded) to b (included) on a straight line."""
    (ax, ay, az), (bx, by, bz) = a, b
    return [
        (ax + (bx - ax) * k / n, ay + (by - ay) * k / n, az + (bz - az) * k / n)
        for k in range(1, n + 1)
    ]


# The presets are drawn on the shipped robot (`_REFERENCE`) and scaled to another: x and y about
# the left shoulder, z about the resting ground z = -r, all by the arm's reach (upper arm +
# forearm) over the shipped 130 mm; the pull-back of "swimming" is re-aimed at the robot's own
# back contact point. On the shipped robot the scale is 1 and the waypoints are those below.
# The waypoints are for the contact point (the fingertip cylinder's lowest point), which lies up
# to its radius below the fingertip frame, so the arm reaches higher for the same point than it
# did for the frame. On the shipped robot x = -85 mm keeps both arms clear of the mid-plane x = 0
# at every via, on the motions between them and on the return (the exact agent culls nothing;
# tests/test_gait.py): at -75 mm the raised arms overlapped at the air waypoints, at -60 mm the
# elbows did too. On an arm of other proportions (a forearm much longer than the upper arm) the
# raised elbow may fold across the mid-plane: `gaitbounce check` shows it, evaluate warns.


@dataclass(frozen=True)
class _Frame:
    """Where a robot's presets are drawn: shoulder (x, y), ground z, back contact y (m), scale."""

    shoulder_x: float
    shoulder_y: float
    ground_z: float
    back_y: float
    scale: float

    def place(self, point: tuple[float, float, float]) -> tuple[float, float, float]:
        """A waypoint drawn on the shipped robot, moved and scaled onto this robot (m)."""
        ref = _REFERENCE
        return (
            self.shoulder_x + self.scale * (point[0] - ref.shoulder_x),
            self.shoulder_y + self.scale * (point[1] - ref.shoulder_y),
            self.ground_z + self.scale * (point[2] - ref.ground_z),
        )


_REFERENCE_REACH_M = 0.130
"""The shipped robot's reach, upper arm (60 mm) + forearm (70 mm), m."""

_REFERENCE = _Frame(shoulder_x=-0.020, shoulder_y=-0.025, ground_z=-0.0375, back_y=-0.2032, scale=1)
"""The shipped robot's shoulder (x, y), ground z = -r and back contact y = -l, m."""

_SW_AIR_FRONT = (-0.085, 0.060, -0.025)
_SW_DOWN = (-0.085, 0.035, -0.095)
_SW_BACK_Y = -0.035
_SW_AIR_BACK = (-0.085, -0.020, -0.025)
_PR_TOP = (-0.085, 0.040, -0.025)
_PR_BOTTOM = (-0.085, 0.040, -0.090)


def _frame(robot: Robot) -> _Frame:
    p = robot.params
    return _Frame(
        shoulder_x=p.shoulder_position_m[0],
        shoulder_y=p.shoulder_position_m[1],
        ground_z=-p.body_radius_m,
        back_y=-p.body_length_m,
        scale=(p.upper_arm_length_m + p.forearm_length_m) / _REFERENCE_REACH_M,
    )


def _design(name: str, frame: _Frame) -> tuple[tuple[float, float, float], ...]:
    """The 9 fingertip contact-point waypoints (m, left arm) of preset `name` on `frame`."""
    if name == "swimming":
        # Fig. 2: (A) forward in the air, (B) rotate down to lift the body, (C) pull back, lift
        # off. The pull-back ends on the line through the back contact point (y = -l, z = -r)
        # and the bottom waypoint, so B_nc (Eq. 3) stays constant while the tip pulls back: the
        # flat top of the paper's Fig. 3.
        front, down, air_back = (frame.place(p) for p in (_SW_AIR_FRONT, _SW_DOWN, _SW_AIR_BACK))
        back_y = frame.place((0.0, _SW_BACK_Y, 0.0))[1]
        slope = (down[2] - frame.ground_z) / (down[1] - frame.back_y)
        back = (down[0], back_y, down[2] + slope * (back_y - down[1]))
        return (
            front,
            *_line(front, down, 2),
            *_line(down, back, 3),
            air_back,
            *_line(air_back, front, 2),
        )
    # "probe": straight down and back up the same path: contact with no net fingertip travel.
    top, bottom = frame.place(_PR_TOP), frame.place(_PR_BOTTOM)
    return (top, *_line(top, bottom, 4), *_line(bottom, top, 4))


_WAYPOINT_ROLES = {
    "swimming": (
        "forward in the air",
        "driving down",
        "driving down (bottom)",
        "pulling back",
        "pulling back",
        "pulling back (end)",
        "lifted behind",
        "returning",
        "back at the start",
    ),
    "probe": ("above the ground",) + ("going down",) * 3 + ("bottom",) + ("coming up",) * 4,
}

PRESETS: dict[str, tuple[tuple[float, float, float], ...]] = {
    name: _design(name, _REFERENCE) for name in ("swimming", "probe")
}
"""The presets' fingertip waypoints on the shipped robot (9 per preset, m, left arm); another
robot's are these scaled to its arm (`preset_waypoints`)."""


_SHIPPED_PRESET_DEG = {
    "swimming": (
        (77, 8, 77), (54, -6, 73), (39, -33, 49), (41, -29, 74), (43, -34, 88),
        (45, -45, 94), (77, -11, 129), (77, 12, 113), (77, 8, 77),
    ),
    "probe": (
        (77, 13, 97), (65, 6, 91), (55, -4, 82), (47, -15, 69), (41, -29, 51),
        (47, -15, 69), (55, -4, 82), (65, 6, 91), (77, 13, 97),
    ),
}  # fmt: skip
"""The presets' via angles on the shipped robot (deg, what `Gait.preset` designs there); IK
on another robot starts from them (tests/test_presets.py designs them afresh from one seed)."""


def preset_waypoints(name: str, robot: Robot) -> np.ndarray:
    """(9, 3) fingertip contact-point waypoints (m, left arm) of preset `name` on `robot`.

    The shipped robot's `PRESETS`, moved with the left shoulder (x, y) and the ground (z =
    -r) and scaled by the arm's reach (upper arm + forearm) over the shipped 130 mm; the
    swimming stroke's pull-back is re-aimed at the robot's back contact point (y = -l).

    Raises:
        GaitError: unknown name.

    """
    if name not in PRESETS:
        raise GaitError(f"unknown gait preset {name!r}; valid presets: {', '.join(PRESETS)}")
    return np.asarray(_design(name, _frame(robot)), dtype=float)
