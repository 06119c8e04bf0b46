"""The exact agent's clearance and reach bound: proving poses and motions free without Coal.

`ClearanceBound.clearance` gives, per pair of shapes, a lower bound on the distance between the
two shapes (each shape enclosed in the capsule on its axis segment; against the body, also the
gap to its end planes; a shape and its own mirror image, exactly twice the shape's distance from
the plane x = 0); a pose whose pairs all have more than `BOUND_MARGIN_M` of clearance is free.
Along a straight joint-space motion a pair's distance changes by at most `ClearanceBound.reach`
(joint changes times distances from the joint axes), so a stretch of a motion between two checked
samples is free when their clearances add up to more than its reach
(`gaitbounce.collision.exact.ExactChecker.swept_collides`).

Every coordinate the bound needs is one row of a constant sparse matrix times the 27
trigonometric products of a pose; both passes are compiled loops (numba) with the poses
innermost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np

from gaitbounce.jit import njit
from gaitbounce.model.robot import MIRROR

__all__ = [
    "BODY_PAIRS",
    "BOUND_MARGIN_M",
    "CROSS_PAIRS",
    "FORE",
    "SELF_PAIRS",
    "SHAPE_NAMES",
    "TIP",
    "UPPER",
    "ClearanceBound",
    "Shape",
    "rotation_to",
    "skew",
]

BOUND_MARGIN_M = 1e-5
"""The bound clears a pair only with this much room to spare, m."""

# Shapes of one (left) arm, in this order everywhere.
UPPER, FORE, TIP = 0, 1, 2
SHAPE_NAMES = ("upper_arm", "forearm", "fingertip")
# Unique pairs to check (left arm vs body, vs the mirrored right arm, vs itself). By symmetry
# (left A, right B) is the mirror image of (left B, right A), so 6 cross pairs cover all 9.
BODY_PAIRS = (FORE, TIP)
CROSS_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
SELF_PAIRS = ((UPPER, TIP),)


@dataclass(frozen=True)
class Shape:
    """A left-arm collision shape: Coal geometry, parent arm joint (0..2), placement in it."""

    name: str
    geometry: coal.CollisionGeometry
    joint: int
    rotation: np.ndarray
    translation: np.ndarray
    half_length: float
    radius: float


class ClearanceBound:
    """Clearance of every pair of shapes and its largest change along a motion, for one robot.

    Args:
        shapes: the left arm's upper arm, forearm and fingertip (`UPPER`, `FORE`, `TIP`).
        placements: the three arm joints' placements in their parents (Pinocchio SE3).
        axes: the three joints' unit axes in their own frames.
        body_radius: r, m.
        body_length: l, m.

    Attributes:
        n_pairs: rows of `clearance` (`BODY_PAIRS`, `CROSS_PAIRS`, `SELF_PAIRS`).
        n_state: rows of `state`: the clearances, then the measured axis distances of `reach`.
        static_reach: (n_pairs, 3) m/rad, the static part of `reach` per joint.

    """

    def __init__(
        self,
        shapes: list[Shape],
        placements: list,
        axes: list[np.ndarray],
        body_radius: float,
        body_length: float,
    ) -> None:
        self.shapes = shapes
        self._placements = placements
        self._axes = axes
        self.body_radius = body_radius
        self.body_length = body_length
        self._setup_clearance()

    def _setup_clearance(self) -> None:
        """Constants of `state` and `reach` (see their docstrings)."""
        shapes = self.shapes
        # Every point of the arm, in any joint's frame, is a fixed linear combination of the 27
        # products f = (1, cos q0, sin q0) x (1, cos q1, sin q1) x (1, cos q2, sin q2): pushing a
        # point x of joint k's frame into its parent gives t_k + P_k (a a^T) x +
        # cos q_k P_k (I - a a^T) x + sin q_k P_k [a]x x (Rodrigues). `_push_coefficients`
        # tracks those combinations; `state` gets every coordinate it needs from one product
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
        # Pairs by how their clearance is bounded (rows of `clearance`: body, cross, self pairs):
        # "segment": distance between the axis segments minus radii (Ericson's algorithm);
        # "sphere": distance between the centres minus the radii of enclosing spheres (pairs
        # that are far apart on every gait seen: the upper arm and the mirrored or own fingertip);
        # "mirror": a shape and its own mirror image.
        kinds: list[tuple[str, int, int | None]] = []  # (kind, i, j), one per clearance row
        # "segment" pairs: (a1, d1, a2, d2, i, j), j None for the body; "sphere": (dc, i, j)
        seg: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int | None]] = []
        sph: list[tuple[np.ndarray, int, int]] = []
        for i in BODY_PAIRS:
            kinds.append(("segment", i, None))
            seg.append((world[i, 0], delta[i], body_a, body_d, i, None))
        for i, j in CROSS_PAIRS:
            if i == j:
                kinds.append(("mirror", i, j))
            elif {i, j} == {UPPER, TIP}:
                kinds.append(("sphere", i, j))
                sph.append((centre[i] - mirror @ centre[j], i, j))
            else:
                a2, d2 = mirror @ world[j, 0], mirror @ delta[j]
                kinds.append(("segment", i, j))
                seg.append((world[i, 0], delta[i], a2, d2, i, j))
        for i, j in SELF_PAIRS:
            kinds.append(("sphere", i, j))
            sph.append((centre[i] - centre[j], i, j))
        self.n_pairs = len(kinds)
        self._pair_rows = {
            kind: np.array([n for n, k in enumerate(kinds) if k[0] == kind], dtype=int)
            for kind in ("segment", "sphere", "mirror")
        }
        # Dot products over xyz: left * right, xyz-major blocks so each is a slice of the product
        left, right = [], []
        for pairs in (
            [(d1, d2) for _, d1, _, d2, _, _ in seg],  # b = d1 . d2
            [(d1, a1 - a2) for a1, d1, a2, _, _, _ in seg],  # c = d1 . r
            [(d2, a1 - a2) for a1, _, a2, d2, _, _ in seg],  # f = d2 . r
            [(a1 - a2, a1 - a2) for a1, _, a2, _, _, _ in seg],  # |r|^2
            [(dc, dc) for dc, _, _ in sph],  # |centre difference|^2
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
        ext = [(0, k[1]) for k in kinds if k[0] == "mirror"] + [(1, i) for i in BODY_PAIRS]
        ext_c = np.array([centre[i][axis] for axis, i in ext]).reshape(-1, 27)
        ext_d = np.array([delta[i][axis] for axis, i in ext]).reshape(-1, 27)
        # Distances from joint axes (`reach`): the components of a point in joint k's frame
        # along two unit vectors across axis k.
        self._var = [(i, k) for k in (1, 0) for i in range(len(shapes)) if shapes[i].joint > k]
        across = [
            rotation_to(self._axes[k])[:, u] @ framed[i, e, k]
            for e in (0, 1)
            for u in (0, 1)
            for i, k in self._var
        ]
        blocks = [xyz_major(left), xyz_major(right), ext_c, ext_d, np.array(across).reshape(-1, 27)]
        sizes = np.cumsum([0] + [len(b) for b in blocks])
        self._slices = [slice(int(sizes[k]), int(sizes[k + 1])) for k in range(len(blocks))]
        linear = np.vstack(blocks)
        linear[np.abs(linear) < 1e-15 * max(1.0, np.abs(linear).max())] = 0.0
        self._linear = _csr(linear)
        self._n_dots = n_dots
        self._n_seg = len(seg)
        first = np.array([k[4] for k in seg], dtype=int)
        second = [k[5] for k in seg]
        self._seg_a = (length[first] ** 2)[:, None]
        self._seg_e = (
            np.array([self.body_length if j is None else length[j] for j in second])[:, None] ** 2
        )
        self._seg_radius = (
            radius[first] + np.array([self.body_radius if j is None else radius[j] for j in second])
        )[:, None]
        # enclosing spheres about the centres: capsule h + rho, cylinder sqrt(h^2 + rho^2)
        sphere = np.where(capsule, 0.5 * length + radius, np.hypot(0.5 * length, radius))
        self._sphere_radius = np.array([sphere[k[1]] + sphere[k[2]] for k in sph])[:, None]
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
        src: list[slice | int] = [slice(None)] * 4
        for f, w in enumerate((rot @ outer, rot @ (np.eye(3) - outer), rot @ skew(a))):
            dst: list[slice | int] = [slice(None)] * 4
            src[1 + k] = 0
            dst[1 + k] = f
            out[tuple(dst)] += np.einsum("ij,j...->i...", w, coef[tuple(src)])
        out[:, 0, 0, 0] += placement.translation
        return out

    def state(self, q: np.ndarray) -> np.ndarray:
        """(n_state, N): the `clearance` rows, then the measured axis distances of `reach`.

        Every coordinate needed (dot-product factors of the pairs, shape centres and extents,
        off-axis components in the joint frames) is one row of a constant sparse matrix times
        the 27 trigonometric products of the pose (`_pose_coordinates`); the rest is arithmetic
        per pair (`_clearance_state`). Both are compiled loops with the poses innermost.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        data, indices, indptr = self._linear
        y = np.zeros((len(indptr) - 1, len(q)))
        _pose_coordinates(q, data, indices, indptr, y)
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
            len(BODY_PAIRS),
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
        for i in BODY_PAIRS:
            reach[row] = rho[i]
            if roll_offset is not None and roll_offset < rho[i, 0]:
                reach[row, 0] = roll_offset
            for v, (vi, vk) in enumerate(self._var):
                use[row, v] = vi == i and not (vk == 0 and roll_offset is not None)
            row += 1
        for i, j in CROSS_PAIRS:
            reach[row] = rho[i] + rho[j]
            for v, (vi, _) in enumerate(self._var):
                use[row, v] = (vi == i) + (vi == j)
            row += 1
        for i, j in SELF_PAIRS:
            inner, outer = sorted((i, j), key=lambda n: shapes[n].joint)
            reach[row] = np.where(np.arange(3) > shapes[inner].joint, rho[outer], 0.0)
            row += 1
        self.static_reach = reach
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

        Rows in the order `BODY_PAIRS`, `CROSS_PAIRS`, `SELF_PAIRS`. Each shape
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
        return self.state(q)[: self.n_pairs]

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
            state_a: (n_state, K) `state` of the poses where they start.
            state_b: (n_state, K) `state` of the poses where they end.

        """
        dq = np.abs(dq)
        out = self.static_reach @ dq
        if len(self._var):
            p = self.n_pairs
            grow = self._var_growth @ dq
            measured = 0.5 * (state_a[p:] + state_b[p:] + grow)
            saving = np.maximum(self._var_static - measured, 0.0) * dq[self._var_joint]
            out -= self._var_use @ saving
        return out * (1.0 + 1e-9)


def _csr(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(data, column indices, row pointers) of a dense matrix's nonzeros, row by row (CSR)."""
    rows, columns = np.nonzero(matrix)
    indptr = np.zeros(len(matrix) + 1, dtype=np.int32)
    np.cumsum(np.count_nonzero(matrix, axis=1), out=indptr[1:])
    return matrix[rows, columns], columns.astype(np.int32), indptr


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
    """`ClearanceBound.state` from the coordinates y (rows, N) of N poses into out (n_state, N).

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


def skew(axis: np.ndarray) -> np.ndarray:
    """The cross-product matrix [a]x of a 3-vector (skew(a) @ v = a x v)."""
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_to(z_axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector `z_axis`."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = np.cross(helper, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    return np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])
