"""The exact culling agent: Coal on the URDF's shapes, the forearm as a capsule.

The paper's point checks (`gaitbounce.collision.agents`) look only at the fingertip and the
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
"self_collision" but is not part of the default agents.

Coal path: Pinocchio's `computeCollisionsInParallel` on a one-data `GeometryPool` (one thread,
stopping at a pose's first collision). Every collision request has `enable_contact = True`: with
the default requests Coal, warm-started by the previous pose of a batch, reports a few colliding
poses as free (about 0.17 % of uniformly random poses of this robot, among them deep forearm-body
penetrations; see the tests). An independent numpy oracle agrees with this path on 100,000
random poses outside a 1e-6 m band.

Speed: the bound of `gaitbounce.collision.bound` (numba, one pass over the poses) clears most
poses before Coal runs, and the swept check needs no sample that the bound proves free:
`ExactChecker.swept_collides` bisects the sample grid of a motion until every stretch is proved
free or a sample collides. The verdicts are those of checking every sample with Coal
(`scripts/bench_cull.py` compares with a naive per-pose loop).
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from gaitbounce.collision.bound import (
    BODY_PAIRS,
    BOUND_MARGIN_M,
    CROSS_PAIRS,
    SELF_PAIRS,
    ClearanceBound,
    Shape,
    rotation_to,
    skew,
)
from gaitbounce.errors import GaitError, RobotModelError
from gaitbounce.model.robot import ARM_JOINTS, MIRROR, Robot

__all__ = [
    "DEFAULT_STEP_DEG",
    "ExactChecker",
    "ExactStats",
    "capsule_geometry_model",
    "collides_exact",
    "exact_checker",
    "finite_joints",
    "forearm_capsule_placement",
    "swept_step_count",
]

DEFAULT_STEP_DEG = 1.0
"""Swept-check sampling step, deg: finer than the sensor samples at the default speed and rate
(1 rad/s at 50 Hz moves the fastest joint 1.15 deg per sample)."""

_STATE_CHUNK = 2048  # poses per bound call (larger batches fall out of cache)
_SWEPT_DENSE = 1024  # the swept bisection checks all samples left once there are this few


def swept_step_count(largest_deg: np.ndarray, step_deg: float) -> np.ndarray:
    """Steps of a swept check: n = ceil(largest joint change / step_deg), at least 1 (int).

    The motion is sampled at its n - 1 interior points, so no joint moves more than `step_deg`
    between samples.
    """
    return np.maximum(np.ceil(np.asarray(largest_deg) / step_deg - 1e-9), 1).astype(int)


def finite_joints(q: np.ndarray) -> np.ndarray:
    """Joint angles (..., 3) rad as a float array; raises `GaitError` on a bad shape or NaN."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise GaitError(f"joint angles must have shape (..., 3), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise GaitError("joint angles must be finite (found NaN or inf)")
    return q


def collides_exact(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Exact agent: any link of the arms touches the body or the other arm (Coal, forearm capsule).

    Args:
        robot: the robot.
        q: (..., 3) left-arm joint angles, rad (the right arm mirrors them).

    Returns:
        (...) bool, True where the pose collides.

    """
    q = finite_joints(q)
    return _checker(robot).collides(q.reshape(-1, 3)).reshape(q.shape[:-1])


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
            i: coal.ComputeCollision(shapes[i].geometry, body.geometry) for i in BODY_PAIRS
        }
        self._pair_fn = {
            (i, j): coal.ComputeCollision(shapes[i].geometry, shapes[j].geometry)
            for i, j in (*CROSS_PAIRS, *SELF_PAIRS)
        }
        self.stats = ExactStats()
        self.threads = 1
        self.geometry_model = capsule_geometry_model(robot)
        self.pool = pin.GeometryPool(model, self.geometry_model, self.threads)
        for data in self.pool.getGeometryDatas():
            for req in data.collisionRequests:
                req.enable_contact = True  # the trap above, on Pinocchio's requests
        self.clearance_bound = ClearanceBound(
            shapes, self._placements, self._axes, self.body_radius, self.body_length
        )
        self.n_pairs = self.clearance_bound.n_pairs
        self.n_state = self.clearance_bound.n_state
        self._neutral = pin.neutral(model)
        self._idx_q = [
            model.joints[model.getJointId(f"{side}_{name}")].idx_q
            for side in ("left", "right")
            for name in ARM_JOINTS
        ]

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """(n_pairs, N) m: lower bounds on each pair's distance (`ClearanceBound.clearance`)."""
        return self.clearance_bound.clearance(q)

    def reach(self, dq: np.ndarray, state_a: np.ndarray, state_b: np.ndarray) -> np.ndarray:
        """(n_pairs, K) m: largest change of each pair's distance (`ClearanceBound.reach`)."""
        return self.clearance_bound.reach(dq, state_a, state_b)

    def unknown_state(self, n: int) -> np.ndarray:
        """(n_state, n) state of poses not measured (`ClearanceBound.unknown_state`)."""
        return self.clearance_bound.unknown_state(n)

    @staticmethod
    def _shape(name: str, obj: pin.GeometryObject, ids: list[int]) -> Shape:
        if obj.parentJoint not in ids:
            raise RobotModelError(f"geometry {obj.name} must hang off a left arm joint")
        geom = obj.geometry
        if not isinstance(geom, coal.Cylinder):
            raise RobotModelError(f"geometry {obj.name} must be a cylinder")
        return Shape(
            name,
            geom,
            ids.index(obj.parentJoint),
            obj.placement.rotation.copy(),
            obj.placement.translation.copy(),
            float(geom.halfLength),
            float(geom.radius),
        )

    @staticmethod
    def _forearm_capsule(robot: Robot) -> Shape:
        """Capsule on the segment elbow -> fingertip (both frames hang off the elbow joint)."""
        rotation, translation, half = forearm_capsule_placement(robot, "left")
        radius = robot.params.forearm_radius_m
        return Shape(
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
            k_axis = skew(self._axes[k])
            s, c = np.sin(q[:, k])[:, None, None], np.cos(q[:, k])[:, None, None]
            rot = base + s * _times(base, k_axis) + (1.0 - c) * _times(base, k_axis @ k_axis)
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
            the order `BODY_PAIRS`, `CROSS_PAIRS`, `SELF_PAIRS`.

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
        m = BOUND_MARGIN_M
        cols = []
        body_a = np.array([0.0, -length, 0.0])
        body_b = np.zeros(3)
        for i in BODY_PAIRS:
            clear = (lo[:, i, 1] > m) | (hi[:, i, 1] < -length - m)
            clear |= (hi[:, i, 0] < -r - m) | (lo[:, i, 0] > r + m)
            clear |= (hi[:, i, 2] < -r - m) | (lo[:, i, 2] > r + m)
            _refine(clear, r + radius[i] + m, a[:, i], b[:, i], body_a, body_b)
            cols.append(~clear)
        left_only = hi[..., 0] < -m  # (N, 3): the shape lies wholly at x < 0
        for i, j in CROSS_PAIRS:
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
        for i, j in SELF_PAIRS:
            clear = _boxes_apart(lo[:, i], hi[:, i], lo[:, j], hi[:, j], m)
            _refine(clear, radius[i] + radius[j] + m, a[:, i], b[:, i], a[:, j], b[:, j])
            cols.append(~clear)
        return rot, pos, np.stack(cols, axis=1)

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
        bound = self.clearance_bound
        if len(q) <= _STATE_CHUNK:
            state = bound.state(q)
        else:  # chunks that stay in cache
            state = np.concatenate(
                [bound.state(q[k : k + _STATE_CHUNK]) for k in range(0, len(q), _STATE_CHUNK)],
                axis=1,
            )
        hit = np.zeros(len(q), dtype=bool)
        rows = np.flatnonzero((state[: self.n_pairs] <= BOUND_MARGIN_M).any(axis=0))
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
                self.threads, self.pool, self.full_configurations(q), True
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
        n = swept_step_count(largest, step_deg)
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
        limit = 2.0 * BOUND_MARGIN_M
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
        pairs: list[tuple[str, int, int | None]] = [("body", i, None) for i in BODY_PAIRS]
        pairs += [("cross", i, j) for i, j in CROSS_PAIRS]
        pairs += [("self", i, j) for i, j in SELF_PAIRS]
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
                    if j is None:  # kind == "body": the only pairs without a second shape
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
    return rotation_to(axis / length), 0.5 * (ends[0] + ends[1]), length / 2


def _joint_axis(model: pin.Model, jid: int) -> np.ndarray:
    joint = model.joints[jid]
    jdata = joint.createData()
    joint.calc(jdata, np.zeros(1))
    motion = np.asarray(jdata.S).reshape(6)
    return motion[3:] / np.linalg.norm(motion[3:])


def _times(batch: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(N, 3, 3) @ (3, 3) as one matrix product."""
    return (np.ascontiguousarray(batch).reshape(-1, 3) @ matrix).reshape(batch.shape)


def _apply(batch: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """(N, 3, 3) @ (3,) -> (N, 3)."""
    return (np.ascontiguousarray(batch).reshape(-1, 3) @ vector).reshape(batch.shape[:-1])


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
