"""Culling agents (paper section IV.C): the paper's three point checks and an exact Coal agent.

The paper culls a via whose pose makes the arms meet ("arm-arm": the fingertip or the elbow
crosses the sagittal plane x = 0), puts a point of the arm inside the body ("in-body": the
fingertip or the elbow nearer the body's axis than r, within its length) or folds the elbow past
full flexion ("self-collision": q3 > +90 deg). Its point checks look only at the fingertip and the
elbow; the paper itself notes that "for true collision detection, it must be verified the line
segment from the elbow to the fingertip (i.e. the forearm) does not penetrate the body". The
exact agent (`collides_exact`) does that and more, with Coal:

* the forearm is a capsule built here (segment elbow frame -> fingertip frame, radius
  `forearm_radius_m`; `<capsule>` is not valid URDF), the upper arm, the fingertip and the body
  are their URDF cylinders;
* each arm link is checked against the body cylinder, against every link of the mirrored arm,
  and the upper arm against its own fingertip. Adjacent links and the body / upper-arm pair (the
  body is hollowed around the upper arm) are excluded by the SRDF.

The exact agent has no elbow-angle rule: on the shipped URDF the elbow flexes to 150 deg and the
fingertip stays clear of its own upper arm, so the paper's 90 deg rule is available as the agent
"self_collision" but is not part of `DEFAULT_AGENTS`.

Coal path: Pinocchio's `computeCollisionsInParallel` on a one-data `GeometryPool` (one thread,
stopping at a pose's first collision). Every collision request has `enable_contact = True`: with
the default requests Coal, warm-started by the previous pose of a batch, reports a few colliding
poses as free (about 0.17 % of uniformly random poses of this robot, among them deep forearm-body
penetrations; see the tests). An independent numpy oracle agrees with this path on 100,000
random poses outside a 1e-6 m band.

Speed: a bound (numba, one pass over the poses) clears most poses before Coal runs.
`ExactChecker.clearance` gives, per pair, a lower bound on the distance between the two shapes
(each shape enclosed in the capsule on its axis segment; against the body, also the gap to its
end planes; a shape and its own mirror image, exactly twice the shape's distance from the plane
x = 0); a pose whose
pairs all have more than `_BOUND_MARGIN_M` of clearance is free, Coal decides the rest. The
swept check needs no sample that a bound proves free: along a straight joint-space motion a
pair's distance changes by at most `ExactChecker.reach` (joint changes times distances from the
joint axes), so a stretch of the motion between two checked samples is free when their
clearances add up to more than its reach; `ExactChecker.swept_collides` bisects the sample grid
until every stretch is proved free or a sample collides. The verdicts are those of checking
every sample with Coal (`scripts/bench_cull.py` compares with a naive per-pose loop).

Culling (`cull_genomes`) walks the 8 vias of each genome in order, as the encoding of section IV.A
implies: a via whose pose collides, or whose straight joint-space motion from the last kept pose
collides at any sample (`swept`, every `step_deg`), is culled: its delta becomes (0, 0, 0) and the
next delta applies to the last kept pose. Whether the GA writes the culled genomes back
(Lamarckian) or keeps the originals is its choice (`CullResult.population`).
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
import scipy.sparse
from numba import njit

from gaitbounce.errors import ConfigError, GaitError, RobotModelError
from gaitbounce.model.gait import N_VIAS, joint_limits_deg, validate_genomes
from gaitbounce.model.robot import ARM_JOINTS, MIRROR, Robot

PAPER_AGENTS = ("arm_arm", "in_body", "self_collision")
AGENTS = (*PAPER_AGENTS, "exact")
LIMITS = "limits"
SWEPT_SUFFIX = " (swept)"
DEFAULT_AGENTS = ("exact",)
"""Agents a culler uses unless told otherwise: the exact (Coal) agent alone."""
DEFAULT_STEP_DEG = 1.0
"""Swept-check sampling step, deg: finer than the sensor samples at the default speed and rate
(1 rad/s at 50 Hz moves the fastest joint 1.15 deg per sample)."""
FULL_FLEXION_RAD = math.pi / 2

_BOUND_MARGIN_M = 1e-5  # the bound clears a pair only with this much room to spare
_STATE_CHUNK = 2048  # poses per `_state` call (larger batches fall out of cache)
_SWEPT_DENSE = 1024  # the swept bisection checks all samples left once there are this few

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
    """Counters of the exact agent (for benchmarks): poses seen, pair checks done by Coal.

    `swept_samples` counts the interior samples of the swept motions checked with the swept
    bound, `swept_samples_checked` those it could not skip (they also count in `poses`).
    """

    poses: int = 0
    poses_cleared_by_bound: int = 0
    coal_pose_checks: int = 0
    coal_pair_checks: int = 0
    coal_seconds: float = 0.0
    swept_motions: int = 0
    swept_samples: int = 0
    swept_samples_checked: int = 0


class ExactChecker:
    """The exact agent's geometry for one robot: numpy bound, then Coal on what it cannot clear.

    Build with `ExactChecker(robot)`; `collides_exact` keeps one per robot.
    """

    def __init__(self, robot: Robot) -> None:
        # No reference to `robot` itself: the cache below is keyed weakly on it.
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
            self._forearm_capsule(robot),
            self._shape("fingertip", tip, ids),
        ]
        self.shapes = shapes
        self.request = coal.CollisionRequest()
        # Known trap: without contacts Coal (warm-started by the previous pose) misses rare
        # collisions, deep forearm-body penetrations among them.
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
        self._setup_clearance()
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

    @staticmethod
    def _forearm_capsule(robot: Robot) -> _Shape:
        """Capsule on the segment elbow -> fingertip (both frames hang off the elbow joint)."""
        rotation, translation, half = forearm_capsule_placement(robot, "left")
        radius = robot.params.forearm_radius_m
        return _Shape(
            "forearm", coal.Capsule(radius, 2.0 * half), 2, rotation, translation, half, radius
        )

    # ---------------------------------------------------------------- placements and bound
    def joint_frames(self, q: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """World rotations (N, 3, 3) and origins (N, 3) of the three left arm joints.

        R_k = R_(k-1) P_k (I + sin q_k K_k + (1 - cos q_k) K_k^2) (Rodrigues), written so that
        every product is a batch times a constant 3 x 3 matrix (one BLAS call each).
        """
        n = len(q)
        rot = np.broadcast_to(np.eye(3), (n, 3, 3))
        pos = np.zeros((n, 3))
        rots, poss = [], []
        for k in range(3):
            placement = self._placements[k]
            pos = pos + _apply(rot, placement.translation)
            base = _times(rot, placement.rotation)
            skew = _skew(self._axes[k])
            s, c = np.sin(q[:, k])[:, None, None], np.cos(q[:, k])[:, None, None]
            rot = base + s * _times(base, skew) + (1.0 - c) * _times(base, skew @ skew)
            rots.append(rot)
            poss.append(pos)
        return rots, poss

    def shape_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (N, 3 shapes, 3, 3) and centres (N, 3 shapes, 3) of the left shapes."""
        rots, poss = self.joint_frames(q)
        rot = np.stack([_times(rots[s.joint], s.rotation) for s in self.shapes], axis=1)
        pos = np.stack(
            [poss[s.joint] + _apply(rots[s.joint], s.translation) for s in self.shapes], axis=1
        )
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
        # Axis-aligned boxes of the capsules (N, 3 shapes, 3): cheap tests first, the segment
        # distance only where they cannot decide.
        lo = np.minimum(a, b) - radius[:, None]
        hi = np.maximum(a, b) + radius[:, None]
        r, length = self.body_radius, self.body_length
        m = _BOUND_MARGIN_M
        cols = []
        body_a = np.array([0.0, -length, 0.0])
        body_b = np.zeros(3)
        for i in _BODY_PAIRS:
            clear = (lo[:, i, 1] > m) | (hi[:, i, 1] < -length - m)
            clear |= (hi[:, i, 0] < -r - m) | (lo[:, i, 0] > r + m)
            clear |= (hi[:, i, 2] < -r - m) | (lo[:, i, 2] > r + m)
            _refine(clear, r + radius[i] + m, a[:, i], b[:, i], body_a, body_b)
            cols.append(~clear)
        left_only = hi[..., 0] < -m  # (N, 3): the shape lies wholly at x < 0
        for i, j in _CROSS_PAIRS:
            clear = left_only[:, i] & left_only[:, j]
            clear |= _boxes_apart(lo[:, i], hi[:, i], lo[:, j] * MIRROR, hi[:, j] * MIRROR, m)
            _refine(
                clear,
                radius[i] + radius[j] + m,
                a[:, i],
                b[:, i],
                a[:, j] * MIRROR,
                b[:, j] * MIRROR,
            )
            cols.append(~clear)
        for i, j in _SELF_PAIRS:
            clear = _boxes_apart(lo[:, i], hi[:, i], lo[:, j], hi[:, j], m)
            _refine(clear, radius[i] + radius[j] + m, a[:, i], b[:, i], a[:, j], b[:, j])
            cols.append(~clear)
        return rot, pos, np.stack(cols, axis=1)

    # ---------------------------------------------------------------- clearance and swept bound
    def _setup_clearance(self) -> None:
        """Constants of `_state` and `reach` (see their docstrings)."""
        shapes = self.shapes
        # Every point of the arm, in any joint's frame, is a fixed linear combination of the 27
        # products f = (1, cos q0, sin q0) x (1, cos q1, sin q1) x (1, cos q2, sin q2): pushing a
        # point x of joint k's frame into its parent gives t_k + P_k (a a^T) x +
        # cos q_k P_k (I - a a^T) x + sin q_k P_k [a]x x (Rodrigues). `_push_coefficients`
        # tracks those combinations; `_state` gets every coordinate it needs from one product
        # of a constant sparse (rows, 27) matrix with those 27 products (`_pose_coordinates`).
        ends = [
            (
                s.translation - s.half_length * s.rotation[:, 2],
                s.translation + s.half_length * s.rotation[:, 2],
            )
            for s in shapes
        ]
        world = {}  # (shape, end) -> (3, 27) coefficients in the world frame
        framed = {}  # (shape, end, k) -> coefficients in joint k's frame (k < shape's joint)
        for i, s in enumerate(shapes):
            for e in (0, 1):
                coef = np.zeros((3, 3, 3, 3))
                coef[:, 0, 0, 0] = ends[i][e]
                for k in range(s.joint, -1, -1):
                    if k < s.joint:
                        framed[i, e, k] = coef.reshape(3, 27).copy()
                    coef = self._push_coefficients(coef, k)
                world[i, e] = coef.reshape(3, 27)
        centre = {i: 0.5 * (world[i, 0] + world[i, 1]) for i in range(len(shapes))}
        delta = {i: world[i, 1] - world[i, 0] for i in range(len(shapes))}
        constant = np.zeros((3, 27))
        body_a, body_d = constant.copy(), constant.copy()
        body_a[1, 0], body_d[1, 0] = -self.body_length, self.body_length
        mirror = np.diag(MIRROR)
        # Pairs by how their clearance is bounded (rows of `bound`: body, cross, self pairs):
        # "segment": distance between the axis segments minus radii (Ericson's algorithm);
        # "sphere": distance between the centres minus the radii of enclosing spheres (pairs
        # that are far apart on every gait seen: the upper arm and the mirrored or own fingertip);
        # "mirror": a shape and its own mirror image.
        kinds = []
        for i in _BODY_PAIRS:
            kinds.append(("segment", world[i, 0], delta[i], body_a, body_d, i, None))
        for i, j in _CROSS_PAIRS:
            if i == j:
                kinds.append(("mirror", None, None, None, None, i, j))
            elif {i, j} == {_UPPER, _TIP}:
                kinds.append(("sphere", centre[i] - mirror @ centre[j], None, None, None, i, j))
            else:
                a2, d2 = mirror @ world[j, 0], mirror @ delta[j]
                kinds.append(("segment", world[i, 0], delta[i], a2, d2, i, j))
        for i, j in _SELF_PAIRS:
            kinds.append(("sphere", centre[i] - centre[j], None, None, None, i, j))
        seg = [k for k in kinds if k[0] == "segment"]
        sph = [k for k in kinds if k[0] == "sphere"]
        self.n_pairs = len(kinds)
        self._pair_rows = {
            kind: np.array([n for n, k in enumerate(kinds) if k[0] == kind], dtype=int)
            for kind in ("segment", "sphere", "mirror")
        }
        # Dot products over xyz: left * right, xyz-major blocks so each is a slice of the product
        left, right = [], []
        for pairs in (
            [(d1, d2) for _, _, d1, _, d2, _, _ in seg],  # b = d1 . d2
            [(d1, a1 - a2) for _, a1, d1, a2, _, _, _ in seg],  # c = d1 . r
            [(d2, a1 - a2) for _, a1, _, a2, d2, _, _ in seg],  # f = d2 . r
            [(a1 - a2, a1 - a2) for _, a1, _, a2, _, _, _ in seg],  # |r|^2
            [(dc, dc) for _, dc, _, _, _, _, _ in sph],  # |centre difference|^2
        ):
            left += [u for u, _ in pairs]
            right += [v for _, v in pairs]
        n_dots = len(left)

        def xyz_major(rows: list[np.ndarray]) -> np.ndarray:
            return np.stack(rows, axis=1).reshape(-1, 27) if rows else np.zeros((0, 27))

        radius = np.array([s.radius for s in shapes])
        length = np.array([2.0 * s.half_length for s in shapes])
        capsule = np.array([isinstance(s.geometry, coal.Capsule) for s in shapes])
        # Extents: the mirror pairs along x, the body pairs along y (centre and axis component)
        ext = [(0, k[5]) for k in kinds if k[0] == "mirror"] + [(1, i) for i in _BODY_PAIRS]
        ext_c = np.array([centre[i][axis] for axis, i in ext]).reshape(-1, 27)
        ext_d = np.array([delta[i][axis] for axis, i in ext]).reshape(-1, 27)
        # Distances from joint axes (`reach`): the components of a point in joint k's frame
        # along two unit vectors across axis k.
        self._var = [(i, k) for k in (1, 0) for i in range(len(shapes)) if shapes[i].joint > k]
        across = [
            _rotation_to(self._axes[k])[:, u] @ framed[i, e, k]
            for e in (0, 1)
            for u in (0, 1)
            for i, k in self._var
        ]
        blocks = [xyz_major(left), xyz_major(right), ext_c, ext_d, np.array(across).reshape(-1, 27)]
        sizes = np.cumsum([0] + [len(b) for b in blocks])
        self._slices = [slice(int(sizes[k]), int(sizes[k + 1])) for k in range(len(blocks))]
        linear = np.vstack(blocks)
        linear[np.abs(linear) < 1e-15 * max(1.0, np.abs(linear).max())] = 0.0
        self._linear = scipy.sparse.csr_array(linear)
        self._n_dots = n_dots
        self._n_seg = len(seg)
        first = np.array([k[5] for k in seg], dtype=int)
        second = [k[6] for k in seg]
        self._seg_a = (length[first] ** 2)[:, None]
        self._seg_e = (
            np.array([self.body_length if j is None else length[j] for j in second])[:, None] ** 2
        )
        self._seg_radius = (
            radius[first] + np.array([self.body_radius if j is None else radius[j] for j in second])
        )[:, None]
        # enclosing spheres about the centres: capsule h + rho, cylinder sqrt(h^2 + rho^2)
        sphere = np.where(capsule, 0.5 * length + radius, np.hypot(0.5 * length, radius))
        self._sphere_radius = np.array([sphere[k[5]] + sphere[k[6]] for k in sph])[:, None]
        ext_shapes = np.array([i for _, i in ext], dtype=int)
        self._ext_length = np.where(capsule[ext_shapes], np.inf, length[ext_shapes])[:, None]
        self._ext_radius = radius[ext_shapes][:, None]
        self._n_mirror = len(self._pair_rows["mirror"])
        self._var_radius = np.array([radius[i] for i, _ in self._var])[:, None]
        self._setup_reach()

    def _push_coefficients(self, coef: np.ndarray, k: int) -> np.ndarray:
        """Move (3, 3, 3, 3) coefficients of a point from joint k's frame into its parent's."""
        placement, a = self._placements[k], self._axes[k]
        outer, rot = np.outer(a, a), placement.rotation
        out = np.zeros_like(coef)
        src = [slice(None)] * 4
        for f, w in enumerate((rot @ outer, rot @ (np.eye(3) - outer), rot @ _skew(a))):
            dst = [slice(None)] * 4
            src[1 + k] = 0
            dst[1 + k] = f
            out[tuple(dst)] += np.einsum("ij,j...->i...", w, coef[tuple(src)])
        out[:, 0, 0, 0] += placement.translation
        return out

    def _state(self, q: np.ndarray) -> np.ndarray:
        """(n_state, N): the `clearance` rows, then the measured axis distances of `reach`.

        Every coordinate needed (dot-product factors of the pairs, shape centres and extents,
        off-axis components in the joint frames) is one row of a constant sparse matrix times
        the 27 trigonometric products of the pose (`_pose_coordinates`); the rest is arithmetic
        per pair (`_clearance_state`). Both are compiled loops with the poses innermost.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        y = np.zeros((len(self._linear.indptr) - 1, len(q)))
        _pose_coordinates(q, self._linear.data, self._linear.indices, self._linear.indptr, y)
        out = np.empty((self.n_state, len(q)))
        _clearance_state(y, *self._state_constants, out)
        return out

    def _pack_state_constants(self) -> None:
        """The constant arrays `_clearance_state` reads, in its argument order."""
        rows = self._pair_rows
        starts = np.array([sl.start for sl in self._slices], dtype=np.int64)
        self._state_constants = (
            starts,
            self._n_dots,
            self._seg_a[:, 0].copy(),
            self._seg_e[:, 0].copy(),
            self._seg_radius[:, 0].copy(),
            rows["segment"].astype(np.int64),
            rows["sphere"].astype(np.int64),
            rows["mirror"].astype(np.int64),
            self._sphere_radius[:, 0].copy(),
            self._ext_length[:, 0].copy(),
            self._ext_radius[:, 0].copy(),
            len(_BODY_PAIRS),
            0.5 * self.body_length,
            self._var_radius[:, 0].copy(),
            self.n_pairs,
        )

    def _setup_reach(self) -> None:
        """Constants of `reach` (see there); also the rows of the state after the clearance."""
        shapes = self.shapes
        lengths = [float(np.linalg.norm(p.translation)) for p in self._placements]
        rho = np.zeros((len(shapes), 3))  # static bounds on the distance from each joint's axis
        for i, s in enumerate(shapes):
            ends = np.array(
                [
                    s.translation - s.half_length * s.rotation[:, 2],
                    s.translation + s.half_length * s.rotation[:, 2],
                ]
            )
            far = float(np.max(np.linalg.norm(ends, axis=1))) + s.radius
            for k in range(s.joint + 1):
                if k == s.joint:
                    off_axis = np.cross(ends, self._axes[k])
                    rho[i, k] = float(np.max(np.linalg.norm(off_axis, axis=1))) + s.radius
                else:
                    rho[i, k] = sum(lengths[k + 1 : s.joint + 1]) + far
        # The first joint turns the arm about an axis parallel to the body's (y): a point's
        # distance from the body's axis then changes at most at |offset| per rad.
        axis0 = self._placements[0].rotation @ self._axes[0]
        t0 = self._placements[0].translation
        roll_offset = None
        if np.linalg.norm(np.cross(axis0, [0.0, 1.0, 0.0])) < 1e-12:
            roll_offset = float(np.linalg.norm(t0 - (t0 @ axis0) * axis0))
        n_var = len(self._var)
        reach = np.zeros((self.n_pairs, 3))
        use = np.zeros((self.n_pairs, n_var))
        row = 0
        for i in _BODY_PAIRS:
            reach[row] = rho[i]
            if roll_offset is not None and roll_offset < rho[i, 0]:
                reach[row, 0] = roll_offset
            for v, (vi, vk) in enumerate(self._var):
                use[row, v] = vi == i and not (vk == 0 and roll_offset is not None)
            row += 1
        for i, j in _CROSS_PAIRS:
            reach[row] = rho[i] + rho[j]
            for v, (vi, _) in enumerate(self._var):
                use[row, v] = (vi == i) + (vi == j)
            row += 1
        for i, j in _SELF_PAIRS:
            inner, outer = sorted((i, j), key=lambda n: shapes[n].joint)
            reach[row] = np.where(np.arange(3) > shapes[inner].joint, rho[outer], 0.0)
            row += 1
        self._reach = reach
        self._var_use = use
        self._var_static = np.array([rho[i, k] for i, k in self._var])[:, None]
        self._var_joint = np.array([k for _, k in self._var])
        growth = np.zeros((n_var, 3))
        for v, (i, k) in enumerate(self._var):
            growth[v, k + 1 : shapes[i].joint + 1] = rho[i, k + 1 : shapes[i].joint + 1]
        self._var_growth = growth
        self.n_state = self.n_pairs + n_var
        # A pose whose exact verdict is unknown: no clearance, no measured distance.
        self._unknown = np.concatenate([np.full(self.n_pairs, -np.inf), np.full(n_var, np.inf)])
        self._pack_state_constants()

    def unknown_state(self, n: int) -> np.ndarray:
        """(n_state, n) state of poses not measured: no swept bound ever relies on them."""
        return np.repeat(self._unknown[:, None], n, axis=1)

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """Lower bounds on the distance between the shapes of each pair, (n_pairs, N) m.

        Rows in the order of `bound` (`_BODY_PAIRS`, `_CROSS_PAIRS`, `_SELF_PAIRS`). Each shape
        is enclosed in the capsule on its axis segment, and a row is the distance between the
        two capsules (segment distance minus radii: negative where they overlap), except:
        against the body (a capsule of radius r on its axis), the larger of that and the gap to
        the body's end planes y = 0 and y = -l; a shape and its own mirror image, 2 x (the
        shape's distance from the plane x = 0), exact from its extent along x; the upper arm
        against the mirrored or its own fingertip (far apart on every gait seen), the distance
        between the centres minus the radii of enclosing spheres. Every true distance is at
        least its row (tested against Coal's distances), so a pose whose rows all exceed the
        margin is free.
        """
        return self._state(q)[: self.n_pairs]

    def reach(self, dq: np.ndarray, state_a: np.ndarray, state_b: np.ndarray) -> np.ndarray:
        """(n_pairs, K) m: how much each pair's distance can change along straight motions.

        A point p moved by the joint-space motion dq travels at most sum_k |dq_k| rho_k, rho_k
        its largest distance from joint k's axis on the way. For a shape on joint J, rho_J is
        fixed (the shape does not move in joint J's frame); for k < J a static bound is the sum
        of the link lengths from joint k to J plus the shape's reach from joint J, and the pose
        states tighten it: the distance from axis k, measured at both ends (d_a, d_b), changes
        on the way at most by g = sum_(j > k) |dq_j| rho_j, so rho_k <= (d_a + d_b + g) / 2.
        A pair's distance changes by at most both shapes' travel (the mirrored arm moves by the
        same dq; within one arm, only the joints between the two shapes count). Against the
        body, the first joint turns the arm about an axis parallel to the body's, which changes a
        point's distance from the body's axis by at most the axes' offset per rad.

        Args:
            dq: (3, K) joint changes of the motions, rad (signs ignored).
            state_a: (n_state, K) `_state` of the poses where they start.
            state_b: (n_state, K) `_state` of the poses where they end.

        """
        dq = np.abs(dq)
        out = self._reach @ dq
        if len(self._var):
            p = self.n_pairs
            grow = self._var_growth @ dq
            measured = 0.5 * (state_a[p:] + state_b[p:] + grow)
            saving = np.maximum(self._var_static - measured, 0.0) * dq[self._var_joint]
            out -= self._var_use @ saving
        return out * (1.0 + 1e-9)

    def verdicts(
        self, q: np.ndarray, chains: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(hit (N,) bool, state (n_state, N)) for q (N, 3) rad.

        The state holds the `clearance` rows and the measured axis distances (`reach`); Coal
        checks the poses where the clearance of some pair does not exceed the margin. With
        `chains` ((N,) non-negative, non-decreasing labels: each chain's poses in order), only
        a chain's poses up to its first collision matter: Coal first checks each chain's first
        open pose, then the open poses of the chains where that one is free; the poses after a
        chain's first collision are reported colliding without Coal.
        """
        if len(q) == 0:
            return np.zeros(0, dtype=bool), np.zeros((self.n_state, 0))
        if len(q) <= _STATE_CHUNK:
            state = self._state(q)
        else:  # chunks that stay in cache
            state = np.concatenate(
                [self._state(q[k : k + _STATE_CHUNK]) for k in range(0, len(q), _STATE_CHUNK)],
                axis=1,
            )
        hit = np.zeros(len(q), dtype=bool)
        rows = np.flatnonzero((state[: self.n_pairs] <= _BOUND_MARGIN_M).any(axis=0))
        self.stats.poses += len(q)
        self.stats.poses_cleared_by_bound += len(q) - len(rows)
        if len(rows) == 0:
            return hit, state
        if chains is None:
            hit[rows] = self._coal(q[rows])
            return hit, state
        label = chains[rows]  # non-decreasing: each chain's poses are in order
        first = np.ones(len(rows), dtype=bool)
        first[1:] = label[1:] != label[:-1]
        lead, rest = rows[first], rows[~first]
        hit[lead] = self._coal(q[lead])
        stopped = np.zeros(int(label[-1]) + 1, dtype=bool)
        stopped[label[first][hit[lead]]] = True
        moot = stopped[chains[rest]]
        hit[rest[moot]] = True  # after the chain's first collision: never used
        rest = rest[~moot]
        if len(rest):
            hit[rest] = self._coal(q[rest])
        return hit, state

    def _coal(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio's pooled Coal verdicts for q (N, 3) rad."""
        start = time.process_time()
        try:
            found = pin.computeCollisionsInParallel(
                self.threads, self._pool, self.full_configurations(q), True
            )
        except RuntimeError as err:  # pragma: no cover - Coal reports a numerical failure
            raise GaitError(f"Coal failed on a batch of {len(q)} poses: {err}") from err
        self.stats.coal_pose_checks += len(q)
        self.stats.coal_seconds += time.process_time() - start
        return np.asarray(found, dtype=bool)

    def swept_collides(
        self,
        start_deg: np.ndarray,
        end_deg: np.ndarray,
        start_state: np.ndarray,
        end_state: np.ndarray,
        step_deg: float = DEFAULT_STEP_DEG,
    ) -> np.ndarray:
        """(K,) bool: some interior sample of `swept_poses(start, end, step)` collides.

        The verdict of checking every sample, found by bisection on the sample grid: samples
        i0 < i1 of a motion with n steps lie dq (i1 - i0) / n apart in joint space, so between
        them each pair's distance stays above (c_i0 + c_i1 - reach) / 2 (c the clearances at
        the two samples, reach from `reach`). Where that exceeds the margin for every pair, the
        samples between them are free and skipped; otherwise the middle sample is checked
        (bound, then Coal) and both halves are examined in turn. A motion is reported as soon
        as a checked sample collides.

        Args:
            start_deg: (K, 3) poses the motions start from, deg.
            end_deg: (K, 3) poses they end at, deg.
            start_state: (n_state, K) `verdicts` state of the start poses.
            end_state: (n_state, K) state of the end poses.
            step_deg: sampling step, deg.

        """
        start = np.asarray(start_deg, dtype=float)
        delta = np.asarray(end_deg, dtype=float) - start
        size = np.abs(delta).T
        largest = np.maximum(np.maximum(size[0], size[1]), size[2])
        n = np.maximum(np.ceil(largest / step_deg - 1e-9), 1).astype(int)  # as `swept_poses`
        dq = np.radians(size) / n  # (3, K) per sample step
        hit = np.zeros(len(start), dtype=bool)
        self.stats.swept_motions += len(start)
        self.stats.swept_samples += int(np.sum(n - 1))
        m = np.arange(len(start))
        i0 = np.zeros(len(start), dtype=int)
        i1 = n.copy()
        s0 = np.asarray(start_state, dtype=float)
        s1 = np.asarray(end_state, dtype=float)
        p = self.n_pairs
        limit = 2.0 * _BOUND_MARGIN_M
        while len(m):
            width = i1 - i0
            reach = self.reach(dq[:, m] * width, s0, s1)
            open_ = np.any(s0[:p] + s1[:p] <= reach + limit, axis=0)
            open_ &= (width > 1) & ~hit[m]
            sel = np.flatnonzero(open_)
            if len(sel) == 0:
                break
            m, i0, i1, s0, s1 = m[sel], i0[sel], i1[sel], s0[:, sel], s1[:, sel]
            interior = width[sel] - 1
            if interior.sum() <= _SWEPT_DENSE:  # few samples left: check them all at once
                owner = np.repeat(np.arange(len(m)), interior)
                first = np.cumsum(interior) - interior
                k = i0[owner] + 1 + np.arange(len(owner)) - first[owner]
                q = start[m[owner]] + (k / n[m[owner]])[:, None] * delta[m[owner]]
                h, _ = self.verdicts(np.radians(q))
                self.stats.swept_samples_checked += len(owner)
                hit[m[owner[h]]] = True
                break
            mid = (i0 + i1) // 2
            q = start[m] + (mid / n[m])[:, None] * delta[m]
            h, sm = self.verdicts(np.radians(q))
            self.stats.swept_samples_checked += len(m)
            hit[m[h]] = True
            m = np.concatenate([m, m])
            i0, i1 = np.concatenate([i0, mid]), np.concatenate([mid, i1])
            s0, s1 = np.concatenate([s0, sm], axis=1), np.concatenate([sm, s1], axis=1)
        return hit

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

        The numpy `clearance` bound clears poses (`verdicts`); Pinocchio's
        `computeCollisionsInParallel` (a one-data `GeometryPool` per thread, stopping at a
        pose's first collision) checks the rest on the capsule geometry model.
        `use_bound=False` sends every pose to Coal.
        """
        if use_bound:
            return self.verdicts(q)[0]
        self.stats.poses += len(q)
        if len(q) == 0:
            return np.zeros(0, dtype=bool)
        return self._coal(q)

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
        start = time.process_time()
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
        self.stats.coal_seconds += time.process_time() - start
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
        obj.geometry = coal.Capsule(robot.params.forearm_radius_m, 2.0 * half)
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


@njit(cache=True, nogil=True)
def _pose_coordinates(q, data, indices, indptr, y):  # pragma: no cover - compiled
    """Add the CSR matrix (rows, 27) times the 27 products of each pose q (N, 3) to y (rows, N).

    The products are (1, cos q0, sin q0) x (1, cos q1, sin q1) x (1, cos q2, sin q2), in that
    order (index 9 a + 3 b + c); y must start at zero.
    """
    n = q.shape[0]
    products = np.empty((27, n))
    for k in range(n):
        c0, s0 = math.cos(q[k, 0]), math.sin(q[k, 0])
        c1, s1 = math.cos(q[k, 1]), math.sin(q[k, 1])
        c2, s2 = math.cos(q[k, 2]), math.sin(q[k, 2])
        for a in range(3):
            t0 = 1.0 if a == 0 else (c0 if a == 1 else s0)
            for b in range(3):
                t01 = t0 * (1.0 if b == 0 else (c1 if b == 1 else s1))
                products[9 * a + 3 * b, k] = t01
                products[9 * a + 3 * b + 1, k] = t01 * c2
                products[9 * a + 3 * b + 2, k] = t01 * s2
    for r in range(len(indptr) - 1):
        row = y[r]
        for i in range(indptr[r], indptr[r + 1]):
            weight, column = data[i], products[indices[i]]
            for k in range(n):
                row[k] += weight * column[k]


@njit(cache=True, nogil=True)
def _clearance_state(
    y,
    starts,
    n_dots,
    seg_a,
    seg_e,
    seg_radius,
    seg_rows,
    sphere_rows,
    mirror_rows,
    sphere_radius,
    ext_length,
    ext_radius,
    n_body,
    half_body,
    var_radius,
    n_pairs,
    out,
):  # pragma: no cover - compiled
    """`ExactChecker._state` from the coordinates y (rows, N) of N poses into out (n_state, N).

    Pair by pair, with the poses in the inner loop (contiguous rows, vectorised by LLVM).
    """
    n = y.shape[1]
    n_seg, n_sphere, n_mirror = seg_rows.shape[0], sphere_rows.shape[0], mirror_rows.shape[0]
    n_var = var_radius.shape[0]
    left, right, ext_c, ext_d, off = starts[0], starts[1], starts[2], starts[3], starts[4]
    dots = np.empty((n_dots, n))
    for i in range(n_dots):  # xyz-major factors: x block, y block, z block
        lx, ly, lz = y[left + i], y[left + n_dots + i], y[left + 2 * n_dots + i]
        rx, ry, rz = y[right + i], y[right + n_dots + i], y[right + 2 * n_dots + i]
        d = dots[i]
        for k in range(n):
            d[k] = lx[k] * rx[k] + ly[k] * ry[k] + lz[k] * rz[k]
    # Ericson, Real-Time Collision Detection, 5.1.9, on the segments a1 + s d1, a2 + t d2
    # (r = a1 - a2): s minimises the distance between the lines (clamped; any s if they are
    # parallel), then t the distance from that point (clamped), then s again for a clamped t;
    # |r + s d1 - t d2|^2 expanded in the dot products b = d1.d2, c = d1.r, f = d2.r.
    for i in range(n_seg):
        bb, cc, ff, rr = dots[i], dots[n_seg + i], dots[2 * n_seg + i], dots[3 * n_seg + i]
        aa, e, radius = seg_a[i], seg_e[i], seg_radius[i]
        target = out[seg_rows[i]]
        for k in range(n):
            b, c, f = bb[k], cc[k], ff[k]
            denom = max(aa * e - b * b, 1e-300)
            s = min(max((b * f - c * e) / denom, 0.0), 1.0)
            t = (b * s + f) / e
            tc = min(max(t, 0.0), 1.0)
            s2 = min(max((b * tc - c) / aa, 0.0), 1.0)
            s = s2 if t != tc else s
            dist2 = ((aa * s + 2.0 * (c - b * tc)) * s + rr[k]) + tc * (e * tc - 2.0 * f)
            target[k] = math.sqrt(max(dist2, 0.0)) - radius
    for i in range(n_sphere):
        d, target, radius = dots[4 * n_seg + i], out[sphere_rows[i]], sphere_radius[i]
        for k in range(n):
            target[k] = math.sqrt(d[k]) - radius
    # exact half-extents: capsule |d| / 2 + rho, cylinder |d| / 2 + rho sqrt(1 - (d/L)^2)
    for i in range(n_mirror + n_body):
        centre, along = y[ext_c + i], y[ext_d + i]
        inv_length, radius = 1.0 / ext_length[i], ext_radius[i]
        if i < n_mirror:
            target = out[mirror_rows[i]]
            for k in range(n):
                side = along[k] * inv_length
                extent = 0.5 * abs(along[k]) + radius * math.sqrt(max(1.0 - side * side, 0.0))
                target[k] = 2.0 * (abs(centre[k]) - extent)
        else:  # body pair i - n_mirror (the first rows): also the gap to the end planes
            target = out[i - n_mirror]
            for k in range(n):
                side = along[k] * inv_length
                extent = 0.5 * abs(along[k]) + radius * math.sqrt(max(1.0 - side * side, 0.0))
                gap = abs(centre[k] + half_body) - half_body - extent
                target[k] = max(target[k], gap)
    for v in range(n_var):  # largest distance from the joint axis over the two ends
        a0, a1 = y[off + v], y[off + n_var + v]
        b0, b1 = y[off + 2 * n_var + v], y[off + 3 * n_var + v]
        target, radius = out[n_pairs + v], var_radius[v]
        for k in range(n):
            best = max(a0[k] * a0[k] + a1[k] * a1[k], b0[k] * b0[k] + b1[k] * b1[k])
            target[k] = math.sqrt(best) + radius


def _joint_axis(model: pin.Model, jid: int) -> np.ndarray:
    joint = model.joints[jid]
    jdata = joint.createData()
    joint.calc(jdata, np.zeros(1))
    motion = np.asarray(jdata.S).reshape(6)
    return motion[3:] / np.linalg.norm(motion[3:])


def _skew(axis: np.ndarray) -> np.ndarray:
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _times(batch: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(N, 3, 3) @ (3, 3) as one matrix product."""
    return (np.ascontiguousarray(batch).reshape(-1, 3) @ matrix).reshape(batch.shape)


def _apply(batch: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """(N, 3, 3) @ (3,) -> (N, 3)."""
    return (np.ascontiguousarray(batch).reshape(-1, 3) @ vector).reshape(batch.shape[:-1])


def _rotation_to(z_axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector `z_axis`."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = np.cross(helper, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    return np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])


def _boxes_apart(
    lo1: np.ndarray, hi1: np.ndarray, lo2: np.ndarray, hi2: np.ndarray, margin: float
) -> np.ndarray:
    """(N,) True where two batches of axis-aligned boxes are apart by more than `margin` (m).

    Mirrored boxes (x -> -x) swap their x bounds; both orders are covered by testing the interval
    hulls.
    """
    lo2, hi2 = np.minimum(lo2, hi2), np.maximum(lo2, hi2)
    return np.any((lo1 > hi2 + margin) | (lo2 > hi1 + margin), axis=-1)


def _refine(
    clear: np.ndarray,
    limit: float,
    p1: np.ndarray,
    q1: np.ndarray,
    p2: np.ndarray,
    q2: np.ndarray,
) -> None:
    """Also clear (in place) the rows whose segments are farther apart than `limit` (m)."""
    open_rows = np.flatnonzero(~clear)
    if len(open_rows) == 0:
        return

    def rows(v: np.ndarray) -> np.ndarray:
        return v[open_rows] if v.ndim == 2 else v

    d = _segment_distance(rows(p1), rows(q1), rows(p2), rows(q2))
    clear[open_rows[d > limit]] = True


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

    def population(self, lamarckian: bool) -> np.ndarray:
        """The genomes the GA keeps: the culled ones (Lamarckian) or the originals (Baldwinian).

        Either way the culled genomes are the ones evaluated; Lamarckian culling also writes them
        back, so culled vias are lost for good (the paper's "culling those vias").
        """
        return self.genomes if lamarckian else self.original

    def share_culled_by(self) -> dict[str, float]:
        """Share of the defined vias culled by each reason (keys as in `culled_by`)."""
        defined = self.original[:, 3:].reshape(-1, N_VIAS, 3).any(axis=-1)
        total = max(int(defined.sum()), 1)
        names, counts = np.unique(self.culled_by[self.culled], return_counts=True)
        return {str(n): int(c) / total for n, c in zip(names, counts, strict=True)}


def _first_flags(
    robot: Robot,
    agents: tuple[str, ...],
    q_deg: np.ndarray,
    checker: ExactChecker | None,
    chains: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Index of the first agent that flags each pose (N,) (-1: none), and the clearance.

    With a `checker`, the exact agent runs through `ExactChecker.verdicts`, and its clearance
    state (n_state, N) is returned (`ExactChecker.unknown_state` where the exact agent did not
    run: an earlier agent flagged the pose), so that no swept bound ever relies on it. With
    `chains`, a pose after its chain's first flagged pose may be flagged without a check (see
    `ExactChecker.verdicts`).
    """
    q = np.radians(np.asarray(q_deg, dtype=float))
    first = np.full(len(q), -1)
    clear = None
    todo = np.arange(len(q))
    for a, name in enumerate(agents):
        if len(todo) == 0:
            break
        if name == "exact" and checker is not None:
            hit, state = checker.verdicts(q[todo], None if chains is None else chains[todo])
            if len(todo) == len(q):
                clear = state
            else:
                clear = checker.unknown_state(len(q))
                clear[:, todo] = state
        else:
            hit = AGENT_FUNCTIONS[name](robot, q[todo])
        first[todo[hit]] = a
        todo = todo[~hit]
    if checker is not None and clear is None:  # every pose flagged before the exact agent
        clear = checker.unknown_state(len(q))
    return first, clear


def _swept_first_flags(
    robot: Robot,
    agents: tuple[str, ...],
    start_deg: np.ndarray,
    end_deg: np.ndarray,
    start_clear: np.ndarray | None,
    end_clear: np.ndarray | None,
    step_deg: float,
    checker: ExactChecker | None,
) -> np.ndarray:
    """(K,) index of the first agent that flags some sample of each motion (-1: none).

    The point agents check every sample of `swept_poses`; with a `checker` the exact agent uses
    `ExactChecker.swept_collides`, which gives the same verdict without checking the samples
    its swept bound proves free. The first agent flagging any sample is also the first agent
    of the sample flagged first, so the motion's reason matches a sample-by-sample walk.
    """
    first = np.full(len(start_deg), -1)
    todo = np.arange(len(start_deg))
    for a, name in enumerate(agents):
        if len(todo) == 0:
            break
        if name == "exact" and checker is not None:
            hit = checker.swept_collides(
                start_deg[todo], end_deg[todo], start_clear[:, todo], end_clear[:, todo], step_deg
            )
        else:
            poses, owner = swept_poses(start_deg[todo], end_deg[todo], step_deg)
            hit = np.zeros(len(todo), dtype=bool)
            if len(poses):
                hit[owner[AGENT_FUNCTIONS[name](robot, np.radians(poses))]] = True
        first[todo[hit]] = a
        todo = todo[~hit]
    return first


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


def _within(poses: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(N,) True where poses (N, 3) lie within the joint limits (column by column: fast)."""
    inside = (poses[:, 0] >= lower[0]) & (poses[:, 0] <= upper[0])
    for k in (1, 2):
        inside &= (poses[:, k] >= lower[k]) & (poses[:, k] <= upper[k])
    return inside


def _after_failure(failed: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(M,) True where an earlier entry of the same gait failed.

    Entries are grouped by gait, in order; `starts` / `counts` give each gait's first entry and
    its number of entries.
    """
    before = np.cumsum(failed) - failed  # failures before each entry, all gaits
    return before - np.repeat(before[starts], counts) > 0


def cull_genomes(
    robot: Robot,
    genomes: np.ndarray,
    agents: str | Sequence[str] = DEFAULT_AGENTS,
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

    The walk runs in optimistic passes: every via still undecided is checked at once, as if the
    vias before it were kept, and a gait resumes after its first culled via in the next pass;
    the result is that of a walk via by via. The exact agent's swept check skips the samples its
    bound proves free (`ExactChecker.swept_collides`).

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
    checker = _checker(robot) if "exact" in names else None
    # reason codes: 0 limits, 1 + a agent a on the pose, 1 + len(names) + a agent a on the motion
    labels = np.array([LIMITS, *names, *(n + SWEPT_SUFFIX for n in names)], dtype="<U32")

    last = out[:, :3].copy()
    state = None if checker is None else checker.unknown_state(pop)
    start_bad = ~_within(last, lower, upper)
    ok = np.flatnonzero(~start_bad)
    first, start_state = _first_flags(robot, names, last[ok], checker)
    start_bad[ok] = first >= 0
    if state is not None:
        state[:, ok] = start_state

    # Optimistic passes: every via still to decide is checked at once, as if all were kept; the
    # first culled via of a gait makes the checks after it moot, and the next pass resumes
    # there. Each via is decided from the true last kept pose, as in a walk via by via.
    defined = (deltas[..., 0] != 0) | (deltas[..., 1] != 0) | (deltas[..., 2] != 0)
    next_via = np.zeros(pop, dtype=int)
    active = np.flatnonzero(defined.any(axis=1))
    via_index = np.arange(N_VIAS)
    while len(active):
        todo = defined[active] & (via_index >= next_via[active, None])
        steps = np.where(todo[..., None], deltas[active], 0)
        chain = last[active, None, :] + np.cumsum(steps, axis=1)
        row, via = np.nonzero(todo)  # row-major: each gait's vias in order
        poses = chain[row, via]
        code = np.full(len(row), -1)
        inside = _within(poses, lower, upper)
        code[~inside] = 0
        opens = np.ones(len(row), dtype=bool)  # the entry is its gait's first in this pass
        opens[1:] = row[1:] != row[:-1]
        starts = np.flatnonzero(opens)
        counts = np.diff(np.append(starts, len(row)))
        checked = np.flatnonzero(inside & ~_after_failure(code >= 0, starts, counts))
        first, pose_state = _first_flags(robot, names, poses[checked], checker, row[checked])
        code[checked[first >= 0]] = 1 + first[first >= 0]
        entry_state = None
        if checker is not None:
            entry_state = checker.unknown_state(len(row))
            entry_state[:, checked] = pose_state
        if swept:
            need = np.flatnonzero((code < 0) & ~_after_failure(code >= 0, starts, counts))
            prev = np.maximum(need - 1, 0)  # the motion starts at the entry before ...
            fresh = np.flatnonzero(opens[need])  # ... or, for a gait's first, at its last pose
            owner = active[row[need[fresh]]]
            start_pose = poses[prev]
            start_pose[fresh] = last[owner]
            start_state = end_state = None
            if checker is not None:
                start_state = entry_state[:, prev]
                start_state[:, fresh] = state[:, owner]
                end_state = entry_state[:, need]
            moved = _swept_first_flags(
                robot, names, start_pose, poses[need], start_state, end_state, step_deg, checker
            )
            code[need[moved >= 0]] = 1 + len(names) + moved[moved >= 0]
        fails = np.flatnonzero(code >= 0)
        fail_rows, at = np.unique(row[fails], return_index=True)
        stop = np.full(len(active), len(row))
        stop[fail_rows] = fails[at]  # each gait's first failing entry
        ends = np.append(np.flatnonzero(opens)[1:], len(row))  # one past each gait's entries
        gait_rows = row[opens]
        bound_ = np.minimum(stop[gait_rows], ends)  # entries before it are kept
        last_kept = bound_ - 1
        has_kept = last_kept >= np.flatnonzero(opens)
        keep_rows = gait_rows[has_kept]
        last[active[keep_rows]] = poses[last_kept[has_kept]]
        if state is not None:
            state[:, active[keep_rows]] = entry_state[:, last_kept[has_kept]]
        cut = stop[fail_rows]
        genomes_cut = active[fail_rows]
        culled[genomes_cut, via[cut]] = True
        culled_by[genomes_cut, via[cut]] = labels[code[cut]]
        deltas[genomes_cut, via[cut]] = 0
        next_via[genomes_cut] = via[cut] + 1
        remaining = defined[genomes_cut] & (via_index >= next_via[genomes_cut, None])
        active = genomes_cut[remaining.any(axis=1)]
    return CullResult(out, original, culled, culled_by, start_bad, names)


def make_culler(
    robot: Robot,
    agents: str | Sequence[str] = DEFAULT_AGENTS,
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
        dict of counts and shares (of the defined vias): `pose_flagged_share[agent]`, each
        agent's verdict on its own on every defined via pose as encoded (no culling), and
        `pose_paper_free_exact_collides`, those poses no paper agent flags but the exact agent
        does; culled by limits and by each agent in each culling run; and
        `paper_free_exact_collides` / `..._swept`: vias the paper's agents keep whose pose (or
        motion from the previous kept via) the exact agent finds colliding.

    """
    g = validate_genomes(genomes)
    defined = int(g[:, 3:].reshape(len(g), N_VIAS, 3).any(axis=-1).sum())
    paper = cull_genomes(robot, g, "paper", swept=False)
    exact = cull_genomes(robot, g, "exact", swept=True, step_deg=step_deg)
    stats: dict[str, float | int] = {"gaits": len(g), "defined_vias": defined}
    encoded, is_defined = via_poses(g)
    q_defined = np.radians(encoded[:, 1:][is_defined].astype(float))
    flags = {name: AGENT_FUNCTIONS[name](robot, q_defined) for name in AGENTS}
    for name, flag in flags.items():
        stats[f"pose_flagged_share[{name}]"] = float(flag.sum()) / max(defined, 1)
    paper_any = np.logical_or.reduce([flags[name] for name in PAPER_AGENTS])
    stats["pose_flagged_share[paper]"] = float(paper_any.sum()) / max(defined, 1)
    stats["pose_paper_free_exact_collides"] = int((~paper_any & flags["exact"]).sum())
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
