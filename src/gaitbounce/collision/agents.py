"""Culling agents (paper section IV.C): the paper's three point checks, and every agent by name.

The paper culls a via whose pose makes the arms meet ("arm-arm": the fingertip or the elbow
crosses the sagittal plane x = 0), puts a point of the arm inside the body ("in-body": the
fingertip or the elbow nearer the body's axis than r, within its length) or folds the elbow past
full flexion ("self-collision": q3 > +90 deg). Its point checks look only at the fingertip and the
elbow; the exact agent (`gaitbounce.collision.exact`) checks the arms' real shapes with Coal.

An agent is a function `(robot, q (..., 3) rad) -> (...) bool`, True where it culls the pose;
`AGENT_FUNCTIONS` names them all, `resolve_agents` expands the names a user gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from gaitbounce.collision.exact import collides_exact, finite_joints
from gaitbounce.errors import ConfigError, unknown_text
from gaitbounce.model.robot import Robot

__all__ = [
    "AGENTS",
    "AGENT_FUNCTIONS",
    "DEFAULT_AGENTS",
    "FULL_FLEXION_RAD",
    "PAPER_AGENTS",
    "AgentFunction",
    "arm_arm",
    "in_body",
    "resolve_agents",
    "self_collision",
]

PAPER_AGENTS = ("arm_arm", "in_body", "self_collision")
AGENTS = (*PAPER_AGENTS, "exact")
DEFAULT_AGENTS = ("exact",)
"""Agents a culler uses unless told otherwise: the exact (Coal) agent alone."""
FULL_FLEXION_RAD = math.pi / 2


def _points(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kin = robot.kinematics(finite_joints(q))
    return kin.fingertip, kin.elbow


def arm_arm(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Paper's arm-arm agent: fingertip or elbow at x >= 0 (the mirrored arms would meet).

    Args:
        robot: the robot.
        q: (..., 3) left-arm joint angles, rad.

    Returns:
        (...) bool, True where the agent culls.

    """
    tip, elbow = _points(robot, q)
    return (tip[..., 0] >= 0.0) | (elbow[..., 0] >= 0.0)


def in_body(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Paper's in-body agent: fingertip or elbow nearer the body axis than r, within -l <= y <= 0.

    Args:
        robot: the robot.
        q: (..., 3) left-arm joint angles, rad.

    Returns:
        (...) bool, True where the agent culls.

    """
    tip, elbow = _points(robot, q)
    r, length = robot.params.body_radius_m, robot.params.body_length_m

    def inside(p: np.ndarray) -> np.ndarray:
        radial = np.hypot(p[..., 0], p[..., 2])
        return (radial < r) & (p[..., 1] >= -length) & (p[..., 1] <= 0.0)

    return inside(tip) | inside(elbow)


def self_collision(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Paper's self-collision agent: the elbow flexes beyond full flexion (q3 > +90 deg).

    Args:
        robot: the robot (unused; kept so every agent has the same signature).
        q: (..., 3) left-arm joint angles, rad.

    Returns:
        (...) bool, True where the agent culls.

    """
    q = finite_joints(q)
    return q[..., 2] > FULL_FLEXION_RAD + 1e-9


AgentFunction = Callable[[Robot, np.ndarray], np.ndarray]
AGENT_FUNCTIONS: dict[str, AgentFunction] = {
    "arm_arm": arm_arm,
    "in_body": in_body,
    "self_collision": self_collision,
    "exact": collides_exact,
}


def resolve_agents(agents: str | Sequence[str]) -> tuple[str, ...]:
    """Expand agent names ("paper" = the three point agents, "all" = every agent), in order.

    Raises:
        ConfigError: an unknown agent name, or no agent at all.

    """
    if isinstance(agents, str):
        agents = (agents,)
    out: list[str] = []
    for name in agents:
        names = {"paper": PAPER_AGENTS, "all": AGENTS}.get(name, (name,))
        for n in names:
            if n not in AGENT_FUNCTIONS:
                choices = (*AGENTS, "paper", "all")
                raise ConfigError(unknown_text("culling agent", [n], choices, "choose from"))
            if n not in out:
                out.append(n)
    if not out:
        raise ConfigError("agents: give at least one culling agent")
    return tuple(out)
