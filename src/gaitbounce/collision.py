"""Culling agents (paper section IV.C): the paper's three point checks and an exact Coal agent.

The paper culls a via whose pose makes the arms meet ("arm-arm"), puts a point of the arm inside
the body ("in-body") or folds the elbow through full flexion ("self-collision"). Its point checks
look only at the fingertip and the elbow; the paper itself notes that "for true collision detection,
it must be verified the line segment from the elbow to the fingertip (i.e. the forearm) does not
penetrate the body". The exact agent does that and more, with Coal:

* the forearm is a capsule built here (segment elbow -> fingertip, radius `forearm_radius_m`;
  URDF has no `<capsule>`), the upper arm and the fingertip are their URDF cylinders;
* each left link is checked against the body cylinder, against every link of the mirrored right
  arm, and the upper arm against its own fingertip. Adjacent links and the body / upper-arm pair
  (the body is hollowed around the upper arm) are excluded, as in the SRDF.

Speed: a vectorised numpy bound clears most (pose, pair) checks before Coal runs. Each shape is
enclosed in a capsule; a pair is cleared when the capsules' axis segments are farther apart than
the radii (the body counts as a capsule of radius r around its axis, y in [-l, 0]), when a shape
lies wholly in front of or behind the body (the slab -l <= y <= 0), or, for the other arm, when
both shapes lie wholly at x < 0 (the mirror image then lies at x > 0). The bound never clears a
colliding pair; Coal decides the rest.

Culling (`cull_genomes`) walks the 8 vias of each genome in order, as the encoding of section IV.A
implies: a culled via's delta becomes (0, 0, 0) and the next delta applies to the last kept pose.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from gaitbounce.errors import ConfigError, GaitError, RobotModelError
from gaitbounce.gait import N_VIAS, joint_limits_deg, validate_genomes
from gaitbounce.robot import ARM_JOINTS, MIRROR, Robot

PAPER_AGENTS = ("arm_arm", "in_body", "self_collision")
AGENTS = (*PAPER_AGENTS, "exact")
LIMITS = "limits"
SWEPT_SUFFIX = " (swept)"
DEFAULT_STEP_DEG = 2.0
FULL_FLEXION_RAD = math.pi / 2

_BOUND_MARGIN_M = 1e-5  # the bound clears a pair only with this much room to spare

# Shapes of one (left) arm, in this order everywhere below.
_UPPER, _FORE, _TIP = 0, 1, 2
_SHAPE_NAMES = ("upper_arm", "forearm", "fingertip")
# Unique pairs to check (left arm vs body, vs the mirrored right arm, vs itself). By symmetry
# (left A, right B) is the mirror image of (left B, right A), so 6 cross pairs cover all 9.
_BODY_PAIRS = (_FORE, _TIP)
_CROSS_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_SELF_PAIRS = ((_UPPER, _TIP),)


# --------------------------------------------------------------------------- point agents
def _points(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kin = robot.kinematics(_finite_joints(q))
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
    q = _finite_joints(q)
    return q[..., 2] > FULL_FLEXION_RAD + 1e-9


def collides_exact(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Exact agent: any link of the arms touches the body or the other arm (Coal, forearm capsule).

    Args:
        robot: the robot.
        q: (..., 3) left-arm joint angles, rad (the right arm mirrors them).

    Returns:
        (...) bool, True where the pose collides.

    """
    q = _finite_joints(q)
    return _checker(robot).collides(q.reshape(-1, 3)).reshape(q.shape[:-1])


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
                raise ConfigError(
                    f"unknown culling agent {n!r}; choose from {', '.join(AGENTS)}, paper, all"
                )
            if n not in out:
                out.append(n)
    if not out:
        raise ConfigError("agents: give at least one culling agent")
    return tuple(out)


def _finite_joints(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise GaitError(f"joint angles must have shape (..., 3), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise GaitError("joint angles must be finite (found NaN or inf)")
    return q


# --------------------------------------------------------------------------- exact agent
@dataclass(frozen=True)
class _Shape:
    """A left-arm collision shape: Coal geometry, parent arm joint (0..2), placement in it."""

    name: str
    geometry: coal.CollisionGeometry
    joint: int
    rotation: np.ndarray
    translation: np.ndarray
    half_length: float
    radius: float


@dataclass
class ExactStats:
    """Counters of the exact agent (for benchmarks): poses seen, pair checks done by Coal."""

    poses: int = 0
    poses_cleared_by_bound: int = 0
    coal_pose_checks: int = 0
    coal_pair_checks: int = 0
    coal_seconds: float = 0.0


class ExactChecker:
    """The exact agent's geometry for one robot: numpy bound, then Coal on what it cannot clear.

    Build with `ExactChecker(robot)`; `collides_exact` keeps one per robot.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        p = robot.params
        self.body_radius = p.body_radius_m
        self.body_length = p.body_length_m
        model = robot.model
        ids = [model.getJointId(f"left_{name}") for name in ARM_JOINTS]
        if any(j >= model.njoints for j in ids):
            raise RobotModelError("the model lacks the left arm joints")
        self._placements = [model.jointPlacements[j] for j in ids]
        self._axes = [_joint_axis(model, j) for j in ids]
        geoms = {obj.name: obj for obj in robot.collision_model.geometryObjects}
        try:
            body = geoms["body_0"]
            upper = geoms["left_upper_arm_0"]
            tip = geoms["left_fingertip_link_0"]
        except KeyError as err:
            raise RobotModelError(f"collision model lacks geometry {err}") from err
        self.body_geometry = body.geometry
        self.body_transform = coal.Transform3s(body.placement.rotation, body.placement.translation)
        shapes = [
            self._shape("upper_arm", upper, ids),
            self._forearm_capsule(model, ids),
            self._shape("fingertip", tip, ids),
        ]
        self.shapes = shapes
        self.request = coal.CollisionRequest()
        # Known trap: without contacts Coal misses rare deep forearm-body penetrations.
        self.request.enable_contact = True
        self.request.num_max_contacts = 1
        self._body_fn = {
            i: coal.ComputeCollision(shapes[i].geometry, body.geometry) for i in _BODY_PAIRS
        }
        self._pair_fn = {
            (i, j): coal.ComputeCollision(shapes[i].geometry, shapes[j].geometry)
            for i, j in (*_CROSS_PAIRS, *_SELF_PAIRS)
        }
        self.stats = ExactStats()
        self.threads = 1
        self.geometry_model = capsule_geometry_model(robot)
        self._pool = pin.GeometryPool(model, self.geometry_model, self.threads)
        for data in self._pool.getGeometryDatas():
            for req in data.collisionRequests:
                req.enable_contact = True  # the trap above, on Pinocchio's requests
        self._neutral = pin.neutral(model)
        self._idx_q = [
            model.joints[model.getJointId(f"{side}_{name}")].idx_q
            for side in ("left", "right")
            for name in ARM_JOINTS
        ]

    @staticmethod
    def _shape(name: str, obj: pin.GeometryObject, ids: list[int]) -> _Shape:
        if obj.parentJoint not in ids:
            raise RobotModelError(f"geometry {obj.name} must hang off a left arm joint")
        geom = obj.geometry
        if not isinstance(geom, coal.Cylinder):
            raise RobotModelError(f"geometry {obj.name} must be a cylinder")
        return _Shape(
            name,
            geom,
            ids.index(obj.parentJoint),
            obj.placement.rotation.copy(),
            obj.placement.translation.copy(),
            float(geom.halfLength),
            float(geom.radius),
        )

    def _forearm_capsule(self, model: pin.Model, ids: list[int]) -> _Shape:
        """Capsule on the segment elbow -> fingertip (both frames hang off the elbow joint)."""
        rotation, translation, half = forearm_capsule_placement(self.robot, "left")
        radius = self.robot.params.forearm_radius_m
        return _Shape("forearm", coal.Capsule(radius, half), 2, rotation, translation, half, radius)

    # ---------------------------------------------------------------- placements and bound
    def joint_frames(self, q: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """World rotations (N, 3, 3) and origins (N, 3) of the three left arm joints."""
        n = len(q)
        rot = np.broadcast_to(np.eye(3), (n, 3, 3))
        pos = np.zeros((n, 3))
        rots, poss = [], []
        for k in range(3):
            placement = self._placements[k]
            pos = pos + rot @ placement.translation
            rot = rot @ placement.rotation @ _rodrigues(self._axes[k], q[:, k])
            rots.append(rot)
            poss.append(pos)
        return rots, poss

    def shape_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (N, 3 shapes, 3, 3) and centres (N, 3 shapes, 3) of the left shapes."""
        rots, poss = self.joint_frames(q)
        rot = np.stack([rots[s.joint] @ s.rotation for s in self.shapes], axis=1)
        pos = np.stack([poss[s.joint] + rots[s.joint] @ s.translation for s in self.shapes], 1)
        return rot, pos

    def bound(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which pairs the numpy bound cannot clear.

        Returns:
            (rot, pos, maybe): shape poses as in `shape_poses` and maybe (N, n_pairs) bool in
            the order `_BODY_PAIRS`, `_CROSS_PAIRS`, `_SELF_PAIRS`.

        """
        rot, pos = self.shape_poses(q)
        half = np.array([s.half_length for s in self.shapes])
        radius = np.array([s.radius for s in self.shapes])
        axis = rot[..., :, 2]  # Coal's cylinders and capsules lie along local z
        a = pos - half[:, None] * axis
        b = pos + half[:, None] * axis
        r, length = self.body_radius, self.body_length
        m = _BOUND_MARGIN_M
        cols = []
        body_a = np.array([0.0, -length, 0.0])
        body_b = np.zeros(3)
        for i in _BODY_PAIRS:
            d = _segment_distance(a[:, i], b[:, i], body_a, body_b)
            ymin = np.minimum(a[:, i, 1], b[:, i, 1]) - radius[i]
            ymax = np.maximum(a[:, i, 1], b[:, i, 1]) + radius[i]
            clear = (d > r + radius[i] + m) | (ymin > m) | (ymax < -length - m)
            cols.append(~clear)
        xmax = np.maximum(a[..., 0], b[..., 0]) + radius  # (N, 3)
        left_only = xmax < -m
        for i, j in _CROSS_PAIRS:
            d = _segment_distance(a[:, i], b[:, i], a[:, j] * MIRROR, b[:, j] * MIRROR)
            clear = (left_only[:, i] & left_only[:, j]) | (d > radius[i] + radius[j] + m)
            cols.append(~clear)
        for i, j in _SELF_PAIRS:
            d = _segment_distance(a[:, i], b[:, i], a[:, j], b[:, j])
            cols.append(~(d > radius[i] + radius[j] + m))
        return rot, pos, np.stack(cols, axis=1)

    # ---------------------------------------------------------------- verdicts
    @staticmethod
    def _transforms(
        rot: np.ndarray, pos: np.ndarray, maybe: np.ndarray, pairs: list, mirror: np.ndarray
    ) -> dict[tuple[int, bool], coal.Transform3s]:
        """Coal transforms of the left shapes (and mirrored ones) that the open pairs need."""
        need: set[tuple[int, bool]] = set()
        for c in np.flatnonzero(maybe):
            kind, i, j = pairs[c]
            need.add((i, False))
            if kind != "body":
                need.add((j, kind == "cross"))
        out = {}
        for k, mirrored in need:
            if mirrored:
                out[k, True] = coal.Transform3s(mirror @ rot[k] @ mirror, pos[k] * MIRROR)
            else:
                out[k, False] = coal.Transform3s(rot[k], pos[k])
        return out

    def full_configurations(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio configurations (nq, N) for symmetric arm angles q (N, 3) rad."""
        out = np.repeat(self._neutral[:, None], len(q), axis=1)
        out[self._idx_q] = np.concatenate([q.T, q.T])
        return out

    def collides(self, q: np.ndarray, use_bound: bool = True) -> np.ndarray:
        """(N,) bool exact verdicts for q (N, 3) rad.

        The numpy bound clears poses; Pinocchio's `computeCollisionsInParallel` (a one-data
        `GeometryPool` per thread, stopping at a pose's first collision) checks the rest on the
        capsule geometry model. `use_bound=False` sends every pose to Coal.
        """
        hit = np.zeros(len(q), dtype=bool)
        if use_bound:
            rows = np.flatnonzero(self.bound(q)[2].any(axis=1))
        else:
            rows = np.arange(len(q))
        self.stats.poses += len(q)
        self.stats.poses_cleared_by_bound += len(q) - len(rows)
        if len(rows) == 0:
            return hit
        start = time.perf_counter()
        try:
            found = pin.computeCollisionsInParallel(
                self.threads, self._pool, self.full_configurations(q[rows]), True
            )
        except RuntimeError as err:  # pragma: no cover - Coal reports a numerical failure
            raise GaitError(f"Coal failed on a batch of {len(rows)} poses: {err}") from err
        hit[rows] = np.asarray(found, dtype=bool)
        self.stats.coal_pose_checks += len(rows)
        self.stats.coal_seconds += time.perf_counter() - start
        return hit

    def collides_direct(self, q: np.ndarray, use_bound: bool = True) -> np.ndarray:
        """Like `collides`, calling `coal.ComputeCollision` on each pair the bound leaves open.

        Slower (Python overhead per pair); kept as a cross-check and for benchmarks.
        """
        rot, pos, maybe = self.bound(q)
        if not use_bound:
            maybe[:] = True
        hit = np.zeros(len(q), dtype=bool)
        rows = np.flatnonzero(maybe.any(axis=1))
        self.stats.poses += len(q)
        self.stats.poses_cleared_by_bound += len(q) - len(rows)
        if len(rows) == 0:
            return hit
        start = time.perf_counter()
        checks = 0
        pairs = [("body", i, None) for i in _BODY_PAIRS]
        pairs += [("cross", i, j) for i, j in _CROSS_PAIRS]
        pairs += [("self", i, j) for i, j in _SELF_PAIRS]
        mirror = np.diag(MIRROR)
        request = self.request
        n = rows[0]
        try:
            for n in rows:
                tfs = self._transforms(rot[n], pos[n], maybe[n], pairs, mirror)
                for c in np.flatnonzero(maybe[n]):
                    kind, i, j = pairs[c]
                    result = coal.CollisionResult()
                    checks += 1
                    if kind == "body":
                        fn, tf1, tf2 = self._body_fn[i], tfs[i, False], self.body_transform
                    else:
                        fn, tf1, tf2 = self._pair_fn[(i, j)], tfs[i, False], tfs[j, kind == "cross"]
                    if fn(tf1, tf2, request, result):
                        hit[n] = True
                        break
        except RuntimeError as err:  # pragma: no cover - Coal reports a numerical failure
            raise GaitError(
                f"Coal failed on joint angles {np.degrees(q[n]).round(3)} deg: {err}"
            ) from err
        self.stats.coal_pair_checks += checks
        self.stats.coal_seconds += time.perf_counter() - start
        return hit


_CHECKERS: weakref.WeakKeyDictionary[Robot, ExactChecker] = weakref.WeakKeyDictionary()


def _checker(robot: Robot) -> ExactChecker:
    checker = _CHECKERS.get(robot)
    if checker is None:
        checker = _CHECKERS[robot] = ExactChecker(robot)
    return checker


def exact_checker(robot: Robot) -> ExactChecker:
    """The exact agent's cached `ExactChecker` for `robot` (its `stats` count the work done)."""
    return _checker(robot)


def capsule_geometry_model(robot: Robot) -> pin.GeometryModel:
    """A copy of `robot.collision_model` whose forearm cylinders are the exact agent's capsules.

    The exact agent runs Pinocchio's collision checks on it; it also serves meshcat display.
    Collision pairs are those of the robot (SRDF applied).
    """
    geom = robot.collision_model.copy()
    for side in ("left", "right"):
        obj = geom.geometryObjects[geom.getGeometryId(f"{side}_forearm_0")]
        rotation, translation, half = forearm_capsule_placement(robot, side)
        obj.geometry = coal.Capsule(robot.params.forearm_radius_m, half)
        obj.placement = pin.SE3(rotation, translation)
    return geom


def forearm_capsule_placement(robot: Robot, side: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Placement (rotation, centre) in the elbow joint frame and half length (m) of a capsule.

    The capsule's axis (Coal's local z) runs from frame `{side}_elbow` to `{side}_fingertip`.

    Raises:
        RobotModelError: the frames are missing, not on the elbow joint, or coincide.

    """
    model = robot.model
    jid = model.getJointId(f"{side}_elbow_flex")
    ends = []
    for name in (f"{side}_elbow", f"{side}_fingertip"):
        if not model.existFrame(name):
            raise RobotModelError(f"the model has no frame {name!r}")
        frame = model.frames[model.getFrameId(name)]
        if frame.parentJoint != jid:
            raise RobotModelError(f"frame {name!r} must hang off joint {side}_elbow_flex")
        ends.append(frame.placement.translation.copy())
    axis = ends[1] - ends[0]
    length = float(np.linalg.norm(axis))
    if length <= 0.0:
        raise RobotModelError(f"the {side} forearm has zero length (elbow frame = fingertip frame)")
    return _rotation_to(axis / length), 0.5 * (ends[0] + ends[1]), length / 2


def _joint_axis(model: pin.Model, jid: int) -> np.ndarray:
    joint = model.joints[jid]
    jdata = joint.createData()
    joint.calc(jdata, np.zeros(1))
    motion = np.asarray(jdata.S).reshape(6)
    return motion[3:] / np.linalg.norm(motion[3:])


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _rotation_to(z_axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector `z_axis`."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = np.cross(helper, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    return np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])


def _segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Distance between segments [p1, q1] and [p2, q2], batched over leading axes (m).

    Ericson, Real-Time Collision Detection, 5.1.9; segments of zero length are handled.
    """
    d1, d2 = q1 - p1, q2 - p2
    r = p1 - p2
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    a_safe = np.where(a > 1e-18, a, 1.0)
    e_safe = np.where(e > 1e-18, e, 1.0)
    denom = a * e - b * b
    s = np.where(
        denom > 1e-18 * np.maximum(a * e, 1e-30),
        (b * f - c * e) / np.where(denom > 0, denom, 1.0),
        0.0,
    )
    s = np.clip(s, 0.0, 1.0)
    s = np.where(a > 1e-18, s, 0.0)
    t = np.where(e > 1e-18, (b * s + f) / e_safe, 0.0)
    s = np.where(
        t < 0.0,
        np.clip(-c / a_safe, 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s),
    )
    s = np.where(a > 1e-18, s, 0.0)
    t = np.clip(t, 0.0, 1.0)
    gap = p1 + d1 * s[..., None] - p2 - d2 * t[..., None]
    return np.linalg.norm(gap, axis=-1)


# --------------------------------------------------------------------------- culling
@dataclass(frozen=True)
class CullResult:
    """Outcome of culling a population of genomes (section IV.C).

    Attributes:
        genomes: (P, 27) int, the input with each culled via's delta set to (0, 0, 0).
        original: (P, 27) int, the genomes as given (the GA chooses which to keep: writing the
            culled genomes back into the population is the Lamarckian choice).
        culled: (P, 8) bool, True for a culled via.
        culled_by: (P, 8) str, what culled each via: "limits", an agent name, or an agent name
            followed by " (swept)" when only the motion to the via collides; "" where kept.
        start_collides: (P,) bool, the start pose leaves the joint limits or an agent flags it
            (reported, never culled).
        agents: the agents that culled, in the order they were asked.

    """

    genomes: np.ndarray
    original: np.ndarray
    culled: np.ndarray
    culled_by: np.ndarray
    start_collides: np.ndarray
    agents: tuple[str, ...]

    def share_culled_by(self) -> dict[str, float]:
        """Share of the defined vias culled by each reason (keys as in `culled_by`)."""
        defined = self.original[:, 3:].reshape(-1, N_VIAS, 3).any(axis=-1)
        total = max(int(defined.sum()), 1)
        names, counts = np.unique(self.culled_by[self.culled], return_counts=True)
        return {str(n): int(c) / total for n, c in zip(names, counts, strict=True)}


def _agent_hits(robot: Robot, agents: tuple[str, ...], q_deg: np.ndarray) -> np.ndarray:
    """(len(agents), N) bool verdicts; an agent checks only poses no earlier agent flagged."""
    q = np.radians(q_deg.astype(float))
    out = np.zeros((len(agents), len(q)), dtype=bool)
    todo = np.arange(len(q))
    for k, name in enumerate(agents):
        if len(todo) == 0:
            break
        hit = AGENT_FUNCTIONS[name](robot, q[todo])
        out[k, todo[hit]] = True
        todo = todo[~hit]
    return out


def swept_poses(
    start_deg: np.ndarray, end_deg: np.ndarray, step_deg: float = DEFAULT_STEP_DEG
) -> tuple[np.ndarray, np.ndarray]:
    """Intermediate poses of the straight joint-space motions start -> end (endpoints excluded).

    Each motion is sampled at n - 1 interior points, n = ceil(largest joint change / step_deg),
    so no joint moves more than `step_deg` between samples.

    Args:
        start_deg: (N, 3) joint angles where each motion starts, deg.
        end_deg: (N, 3) joint angles where it ends, deg.
        step_deg: largest joint change between samples, deg.

    Returns:
        (poses (M, 3) deg float, owner (M,) int index of the motion each pose belongs to).

    """
    delta = end_deg - start_deg
    n = np.maximum(np.ceil(np.max(np.abs(delta), axis=1) / step_deg - 1e-9), 1).astype(int)
    owner = np.repeat(np.arange(len(n)), n - 1)
    if len(owner) == 0:
        return np.zeros((0, 3)), owner
    offsets = np.concatenate([[0], np.cumsum(n - 1)[:-1]])
    k = np.arange(len(owner)) - offsets[owner] + 1
    frac = (k / n[owner])[:, None]
    return start_deg[owner] + frac * delta[owner], owner


def cull_genomes(
    robot: Robot,
    genomes: np.ndarray,
    agents: str | Sequence[str] = ("exact",),
    swept: bool = True,
    step_deg: float = DEFAULT_STEP_DEG,
) -> CullResult:
    """Cull the vias that collide or leave the joint limits (section IV.C), batched over genomes.

    Vias are walked in order. Via k's pose is the last kept pose plus delta k; it is culled (its
    delta set to (0, 0, 0)) when the pose leaves the joint limits, when an agent flags it, or, with
    `swept`, when an agent flags a pose on the straight joint-space motion from the last kept pose
    (sampled so that no joint moves more than `step_deg` between samples). A culled via leaves the
    last kept pose unchanged, so the next delta applies to it, as the encoding (IV.A) implies. An
    undefined via (delta 0) is skipped. The start pose is checked and reported, never culled.

    Args:
        robot: the robot.
        genomes: (P, 27) or (27,) int: start (3 deg) + 8 x 3 deltas (deg).
        agents: agent names from `AGENTS`, or "paper" / "all".
        swept: also check the motion between consecutive kept poses.
        step_deg: sampling step of the swept check, deg (0 < step_deg <= 15).

    Returns:
        CullResult.

    Raises:
        GaitError: malformed genomes.
        ConfigError: unknown agent or bad step.

    """
    names = resolve_agents(agents)
    if not (0.0 < step_deg <= 15.0):
        raise ConfigError(f"step_deg must lie in (0, 15] deg, got {step_deg}")
    original = validate_genomes(genomes)
    out = original.copy()
    pop = len(out)
    deltas = out[:, 3:].reshape(pop, N_VIAS, 3)
    lower, upper = joint_limits_deg(robot)
    culled = np.zeros((pop, N_VIAS), dtype=bool)
    culled_by = np.full((pop, N_VIAS), "", dtype="<U32")

    last = out[:, :3].copy()
    start_bad = ~np.all((last >= lower) & (last <= upper), axis=1)
    ok = np.flatnonzero(~start_bad)
    start_bad[ok] = _agent_hits(robot, names, last[ok]).any(axis=0)

    for k in range(N_VIAS):
        rows = np.flatnonzero(deltas[:, k].any(axis=1))
        if len(rows) == 0:
            continue
        cand = last[rows] + deltas[rows, k]
        reason = np.full(len(rows), "", dtype="<U32")
        inside = np.all((cand >= lower) & (cand <= upper), axis=1)
        reason[~inside] = LIMITS
        todo = np.flatnonzero(inside)
        hits = _agent_hits(robot, names, cand[todo])
        for a in range(len(names) - 1, -1, -1):
            reason[todo[hits[a]]] = names[a]
        if swept:
            todo = np.flatnonzero(reason == "")
            poses, owner = swept_poses(last[rows[todo]], cand[todo], step_deg)
            hits = _agent_hits(robot, names, poses)
            for a in range(len(names) - 1, -1, -1):
                motion = np.unique(owner[hits[a]])
                reason[todo[motion]] = names[a] + SWEPT_SUFFIX
        bad = reason != ""
        culled[rows[bad], k] = True
        culled_by[rows[bad], k] = reason[bad]
        deltas[rows[bad], k] = 0
        last[rows[~bad]] = cand[~bad]
    return CullResult(out, original, culled, culled_by, start_bad, names)


def make_culler(
    robot: Robot,
    agents: str | Sequence[str] = ("exact",),
    *,
    swept: bool = True,
    step_deg: float = DEFAULT_STEP_DEG,
) -> Callable[[np.ndarray], np.ndarray]:
    """A `genomes -> culled genomes` function for the Evaluator's `cull=` argument.

    The Evaluator then scores the culled gaits. Whether the GA writes them back into its population
    (Lamarckian, the paper's reading of "culling those vias") or keeps the originals (Baldwinian)
    is the GA's setting; `cull_genomes` returns both.
    """
    names = resolve_agents(agents)
    if not (0.0 < step_deg <= 15.0):
        raise ConfigError(f"step_deg must lie in (0, 15] deg, got {step_deg}")

    def cull(genomes: np.ndarray) -> np.ndarray:
        return cull_genomes(robot, genomes, names, swept=swept, step_deg=step_deg).genomes

    return cull


# --------------------------------------------------------------------------- statistics
def via_poses(genomes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses of the vias (P, 9, 3) int deg (start first) and which vias are defined (P, 8)."""
    g = validate_genomes(genomes)
    deltas = g[:, 3:].reshape(len(g), N_VIAS, 3)
    poses = np.concatenate([g[:, None, :3], g[:, None, :3] + np.cumsum(deltas, axis=1)], axis=1)
    return poses, deltas.any(axis=-1)


def cull_statistics(
    robot: Robot, genomes: np.ndarray, step_deg: float = DEFAULT_STEP_DEG
) -> dict[str, float | int]:
    """Compare the paper's point agents with the exact agent on a population.

    Culls once with the paper's agents (poses only, as in the paper) and once with the exact agent
    (poses and swept motions), then checks what the paper's agents keep with the exact agent.

    Returns:
        dict of counts and shares (of the defined vias): culled by limits and by each agent in
        each run, and `paper_free_exact_collides` / `..._swept`: vias the paper's agents keep whose
        pose (or motion from the previous kept via) the exact agent finds colliding.

    """
    g = validate_genomes(genomes)
    defined = int(g[:, 3:].reshape(len(g), N_VIAS, 3).any(axis=-1).sum())
    paper = cull_genomes(robot, g, "paper", swept=False)
    exact = cull_genomes(robot, g, "exact", swept=True, step_deg=step_deg)
    stats: dict[str, float | int] = {"gaits": len(g), "defined_vias": defined}
    for label, res in (("paper", paper), ("exact", exact)):
        stats[f"{label}_culled_share"] = float(res.culled.sum()) / max(defined, 1)
        for name, share in res.share_culled_by().items():
            stats[f"{label}_culled_by[{name}]"] = share
    poses, kept = via_poses(paper.genomes)
    kept_rows, kept_vias = np.nonzero(kept)
    pose_hit = collides_exact(robot, np.radians(poses[kept_rows, kept_vias + 1]))
    # previous kept pose: the start or the latest kept via before it (kept genomes are cumulative)
    prev = poses[kept_rows, kept_vias]
    moving = ~pose_hit
    samples, owner = swept_poses(prev[moving], poses[kept_rows, kept_vias + 1][moving], step_deg)
    swept_hit = np.zeros(int(moving.sum()), dtype=bool)
    if len(samples):
        swept_hit[np.unique(owner[collides_exact(robot, np.radians(samples))])] = True
    n_kept = max(len(kept_rows), 1)
    stats["paper_kept_vias"] = len(kept_rows)
    stats["paper_free_exact_collides"] = int(pose_hit.sum())
    stats["paper_free_exact_collides_share"] = float(pose_hit.sum()) / n_kept
    stats["paper_free_exact_collides_swept"] = int(swept_hit.sum())
    stats["paper_free_exact_collides_swept_share"] = float(swept_hit.sum()) / n_kept
    stats["start_collides_exact"] = int(exact.start_collides.sum())
    return stats
