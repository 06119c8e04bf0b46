"""TerminatorBot from its URDF: Pinocchio model, batched kinematics, centre of mass, Eq. 2 load, IK.

Frame (the paper's): origin at the front centre of the body, y forward along the body, z up,
x lateral (+x is the robot's right). The resting ground plane is z = -r; the back contact point is
at y = -l. A joint vector `q` is the left arm's (shoulder roll, shoulder pitch, elbow flexion) in
rad with shape (..., 3); the right arm mirrors the left in the plane x = 0, which is how the paper
treats gaits ("considered only symmetric gaits").

Pinocchio is the kinematic reference. The batched functions here run a compiled copy
(`gaitbounce.model.kernel.arm_points`) of Pinocchio's joint placements and axes for the left arm
(tests hold it to Pinocchio within 1e-9 m; measured ~1e-16 m) so that a population of gaits needs
no per-sample Python loop. The URDF's checks and Pinocchio's model building live in
`gaitbounce.model.urdf`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from dataclasses import astuple, dataclass
from functools import cache, cached_property
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from gaitbounce.errors import RobotModelError, UnreachableTargetError
from gaitbounce.limits import read_text
from gaitbounce.model.arm_chain import LeftArmChain
from gaitbounce.model.kernel import LOAD_LEVER_M, contact_points
from gaitbounce.model.urdf import (
    ARM_JOINTS,
    MIRROR,
    ROOT_LINK,
    SIDES,
    build_models,
    check_mirror_symmetry,
)

__all__ = [
    "ARM_JOINTS",
    "IK_TOLERANCE_M",
    "MIRROR",
    "SIDES",
    "ArmKinematics",
    "Robot",
    "RobotParams",
    "default_urdf_path",
    "robot_identity",
]


IK_TOLERANCE_M = 1e-6
"""Fingertip error below which IK counts as reached, m (`Robot.inverse_kinematics`)."""


@dataclass(frozen=True)
class RobotParams:
    """Robot parameters derived from the URDF (SI units).

    Attributes:
        body_radius_m: r, radius of the body cylinder; the resting ground is at z = -r.
        body_length_m: l, length of the body; the back contact point is at y = -l.
        tip_width_m: b, width of the fingertip cylinder (Bekker's wheel width, Eq. 1).
        tip_diameter_m: D, diameter of the fingertip cylinder (Eq. 1 and Eq. 4).
        total_mass_kg: mass of body and both arms.
        body_mass_kg: mass of the root link `body`.
        arm_mass_kg: mass of one arm (shoulder to fingertip).
        upper_arm_length_m: shoulder pitch axis to elbow.
        forearm_length_m: elbow to fingertip contact frame.
        upper_arm_radius_m: radius of the upper-arm collision cylinder.
        forearm_radius_m: radius of the forearm collision cylinder.
        shoulder_position_m: left shoulder roll joint position in the model frame.
        joint_lower_rad: lower limits of (roll, pitch, elbow).
        joint_upper_rad: upper limits of (roll, pitch, elbow).
        joint_velocity_limit_rad_s: URDF velocity limits of (roll, pitch, elbow).
        gravity_m_s2: magnitude of gravity used for loads.
        neutral_com_m: centre of mass with q = 0.

    """

    body_radius_m: float
    body_length_m: float
    tip_width_m: float
    tip_diameter_m: float
    total_mass_kg: float
    body_mass_kg: float
    arm_mass_kg: float
    upper_arm_length_m: float
    forearm_length_m: float
    upper_arm_radius_m: float
    forearm_radius_m: float
    shoulder_position_m: tuple[float, float, float]
    joint_lower_rad: tuple[float, float, float]
    joint_upper_rad: tuple[float, float, float]
    joint_velocity_limit_rad_s: tuple[float, float, float]
    gravity_m_s2: float
    neutral_com_m: tuple[float, float, float]

    @property
    def weight_n(self) -> float:
        """Weight of the whole robot, N."""
        return self.total_mass_kg * self.gravity_m_s2


@dataclass(frozen=True)
class ArmKinematics:
    """Left-arm points and the whole-robot centre of mass for a batch of configurations (m)."""

    fingertip: np.ndarray
    elbow: np.ndarray
    center_of_mass: np.ndarray


def default_urdf_path() -> Path:
    """Return the path of the shipped TerminatorBot URDF."""
    return Path(str(resources.files("gaitbounce") / "data" / "terminatorbot.urdf"))


def robot_identity(robot: Robot) -> dict[str, str | None]:
    """The robot a file was made for: {"name", "urdf", "urdf_sha256"}.

    "name" is the URDF's `<robot name>`, "urdf" the path it was read from (None: the shipped
    URDF, or URDF given as text), "urdf_sha256" the SHA-256 of the URDF text the robot was
    built from (UTF-8; for a file, that of its bytes). Gait files (`Gait.to_json`), run
    outputs and simulations record it; a reader compares "urdf_sha256"
    (`gaitbounce.model.gait.check_robot`).
    """
    text = robot.urdf_text if robot.urdf_text is not None else ""
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)  # text or bytes given
    path = robot.urdf_path
    return {
        "name": str(robot.model.name),
        "urdf": None if path is None or path == default_urdf_path() else str(path),
        "urdf_sha256": hashlib.sha256(data).hexdigest(),
    }


class Robot:
    """TerminatorBot: Pinocchio model, collision geometry and batched symmetric-arm kinematics.

    Build with `Robot.from_urdf(path)` or `Robot.default()`. Attributes `model`, `data`,
    `collision_model` (SRDF pairs removed) and `visual_model` are the Pinocchio objects; `params`
    holds the derived parameters; `urdf_text` and `urdf_dir` the URDF it was built from (for
    `gaitbounce.physics`).
    """

    def __init__(
        self,
        model: pin.Model,
        collision_model: pin.GeometryModel,
        visual_model: pin.GeometryModel,
        params: RobotParams,
        urdf_path: Path | None = None,
        urdf_text: str | None = None,
        urdf_dir: Path | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.params = params
        self.urdf_path = urdf_path
        self.urdf_text = urdf_text  # the checked URDF (the physics simulator reads it again)
        self.urdf_dir = urdf_dir  # its folder, where its meshes are (None for text)
        self._chain = LeftArmChain(model)
        ends, radius = _tip_cylinder(model, collision_model)
        self._chain.arrays["contact_ends"] = ends
        self.tip_radius_m = radius
        self._lower = np.array(params.joint_lower_rad)
        self._upper = np.array(params.joint_upper_rad)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        srdf_path: str | Path | None = None,
        *,
        allow_outside_meshes: bool = False,
    ) -> Robot:
        """Load the robot from a URDF file.

        The file is read safely: at most `gaitbounce.limits.MAX_FILE_BYTES`, no DTD (so no
        external entity and no entity bomb), every number finite and bounded, and every mesh
        inside the URDF's folder (see `from_urdf_string`).

        Args:
            path: the URDF file.
            srdf_path: SRDF listing link pairs that must not count as collisions; by default the
                file of the same name with suffix `.srdf` next to the URDF, when it exists.
            allow_outside_meshes: accept `<mesh filename=...>` paths that resolve outside the
                URDF's folder (absolute paths, `..`, symlinks out, or missing files that
                Pinocchio would look for on ROS_PACKAGE_PATH).

        Raises:
            RobotModelError: the file is missing or malformed, declares a DTD, lacks the
                expected links, joints, frames or geometry, has a wrong joint type, a
                non-finite or huge number, a non-positive mass or size, or a mesh outside its
                folder.
            ConfigError: the URDF or SRDF is larger than `MAX_FILE_BYTES`.

        """
        path = Path(path)
        text = read_text(path, "URDF file", RobotModelError, strip_bom=True)
        if srdf_path is None:
            candidate = path.with_suffix(".srdf")
            srdf_path = candidate if candidate.is_file() else None
        srdf_text = None
        if srdf_path is not None:
            srdf_text = read_text(srdf_path, "SRDF file", RobotModelError, strip_bom=True)
        return cls.from_urdf_string(
            text,
            srdf_text,
            source=str(path),
            base_dir=path.parent,
            allow_outside_meshes=allow_outside_meshes,
        )

    @classmethod
    def from_urdf_string(
        cls,
        urdf_text: str,
        srdf_text: str | None = None,
        *,
        source: str = "<string>",
        base_dir: Path | None = None,
        allow_outside_meshes: bool = False,
    ) -> Robot:
        """Load the robot from URDF text (and optional SRDF text); see `from_urdf`.

        The text is checked as untrusted input before Pinocchio sees it (no DTD, one tree of
        uniquely named links and joints rooted at `body`, only the six arm joints revolute,
        finite bounded numbers, positive masses and sizes, meshes inside `base_dir` unless
        `allow_outside_meshes`; see `gaitbounce.model.urdf`), so a malformed model ends in a
        `RobotModelError`, never in a C++ abort. A URDF given as text without `base_dir` has
        no folder, so any mesh needs `allow_outside_meshes=True`.

        Raises:
            RobotModelError: see `from_urdf`; also text that is not a string.
            ConfigError: the text is larger than `MAX_FILE_BYTES`.

        """
        model, collision, visual = build_models(
            urdf_text,
            srdf_text,
            source=source,
            base_dir=base_dir,
            allow_outside_meshes=allow_outside_meshes,
        )
        try:
            params = _derive_params(model, collision, source)
        except (ValueError, RuntimeError) as err:  # Pinocchio's lookups (frames, joints)
            raise RobotModelError(f"{source}: the model does not fit gaitbounce: {err}") from err
        _check_params_finite(params, source)
        path = Path(source) if source != "<string>" else None
        return cls(
            model,
            collision,
            visual,
            params,
            urdf_path=path,
            urdf_text=urdf_text,
            urdf_dir=base_dir,
        )

    @classmethod
    def default(cls) -> Robot:
        """Return the shipped TerminatorBot (a fresh object: its own Pinocchio data)."""
        return _default_robot()

    # ----------------------------------------------------------------- batched kinematics
    def kinematics(self, q: np.ndarray) -> ArmKinematics:
        """Left fingertip and elbow positions and the robot's centre of mass in one pass.

        Args:
            q: (..., 3) left-arm joint angles, rad (the right arm mirrors them).

        Returns:
            ArmKinematics with arrays of shape (..., 3), m, in the model frame.

        """
        q = _as_joint_array(q)
        tip, elbow, arm_com = self._chain.points(q.reshape(-1, 3))
        com = self._chain.com_from_arm(arm_com)
        shape = q.shape
        return ArmKinematics(tip.reshape(shape), elbow.reshape(shape), com.reshape(shape))

    def tip_and_center_of_mass(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertip position and whole-robot centre of mass, (..., 3) m each (no elbow)."""
        q = _as_joint_array(q)
        tip, _, arm_com = self._chain.points(q.reshape(-1, 3))
        com = self._chain.com_from_arm(arm_com)
        return tip.reshape(q.shape), com.reshape(q.shape)

    def chain_constants(self) -> dict[str, np.ndarray | float]:
        """Constant arrays of the left-arm chain for `gaitbounce.model.kernel` (SI units).

        push_w (3, 9, 3) and push_t (3, 3): per joint k, the Rodrigues push t + W0 x +
        cos(q_k) W1 x + sin(q_k) W2 x of a point x from joint k's frame to its parent's (the
        root placement folded into joint 0); tip_frame and elbow_frame (3,) m, the fingertip and
        the elbow in the elbow joint's frame; contact_ends (2, 3) m, the cap centres of the
        fingertip's collision cylinder in that frame; levers (3, 3) m, each arm joint's link
        centre of mass in that joint's frame; masses (3,) kg; and the whole-robot COM
        y = com_offset_y + com_arm_gain_y * (left-arm COM y), m.
        """
        chain = self._chain
        gain = chain.masses.sum() * (1.0 + MIRROR[1]) / chain.total_mass
        return {
            **{key: value.copy() for key, value in chain.arrays.items()},
            "com_offset_y": float(chain.root_mass * chain.root_com[1] / chain.total_mass),
            "com_arm_gain_y": float(gain),
        }

    def fingertip_position(self, q: np.ndarray) -> np.ndarray:
        """Left fingertip frame `left_fingertip` (the paper's contact point), (..., 3) m."""
        return self.kinematics(q).fingertip

    def contact_point(self, q: np.ndarray, shape: bool = True) -> np.ndarray:
        """Where the left fingertip meets the ground, (..., 3) m.

        With `shape` (the default, `EvaluatorSettings.contact = "tip_shape"`), the lowest point
        of the fingertip's collision cylinder (axis a, centre c, half length h, radius rho):
        z = c_z - h |a_z| - rho sqrt(1 - a_z^2), on the rim of the lower cap (x and y too:
        `gaitbounce.model.kernel._lowest_point`). Without, the fingertip frame (the paper's
        point, "point").
        """
        q = _as_joint_array(q)
        if not shape:
            return self.fingertip_position(q)
        flat = contact_points(q.reshape(-1, 3), self._chain.arrays, self.tip_radius_m)
        return flat.reshape(q.shape)

    def elbow_position(self, q: np.ndarray) -> np.ndarray:
        """Left elbow (frame `left_elbow`), (..., 3) m."""
        return self.kinematics(q).elbow

    def center_of_mass(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass of the whole robot (body and both mirrored arms), (..., 3) m."""
        return self.kinematics(q).center_of_mass

    @cached_property
    def _reach_ball(self) -> tuple[np.ndarray, float]:
        return self._chain.reach_ball()  # on first use: most commands never ask

    def reach_ball(self) -> tuple[np.ndarray, float]:
        """(centre (3,) m, radius m): the ball every left fingertip position lies in.

        `LeftArmChain.reach_ball`: the first joint, and the arm's length.
        """
        centre, radius = self._reach_ball
        return centre.copy(), radius

    def within_reach(self, target_m: np.ndarray, tol_m: float = IK_TOLERANCE_M) -> np.ndarray:
        """False where no pose puts the left fingertip within `tol_m` of `target_m` (..., 3) m.

        A bound, not IK: the fingertip stays in a ball about the first joint
        (`LeftArmChain.reach_ball`), so a target farther than its radius + `tol_m` is out of
        reach; True does not promise that IK reaches the target (joint limits).
        """
        centre, radius = self._reach_ball
        distance = np.linalg.norm(np.asarray(target_m, dtype=float) - centre, axis=-1)
        return distance <= radius + tol_m

    def in_contact(self, tip_position_m: np.ndarray) -> np.ndarray:
        """True where the fingertip is below the resting ground plane z = -r (the paper's alpha)."""
        return np.asarray(tip_position_m)[..., 2] < -self.params.body_radius_m

    def fingertip_load(self, q: np.ndarray, shape: bool = True) -> np.ndarray:
        """Static load on each fingertip, N (Eq. 2, read as a moment balance).

        The body rests on its back contact point (y = -l) and on the two fingertips. Moments about
        the back contact give the tips together m g (y_com + l) / (y_tip + l); each carries half,
        clamped to [0, m g / 2] (a tip at or behind the back contact carries the whole half).
        A tip above the ground (z >= -r) carries nothing. y_tip and z are those of the contact
        point (`contact_point`: the tip cylinder's lowest point, or with `shape=False` the frame).

        Args:
            q: (..., 3) left-arm joint angles, rad.
            shape: contact at the tip's shape (default) or at the fingertip frame.

        Returns:
            (...) load per fingertip, N.

        """
        return self.load_from_points(self.contact_point(q, shape), self.center_of_mass(q))

    def load_from_points(self, tip_m: np.ndarray, com_m: np.ndarray) -> np.ndarray:
        """Eq. 2 from already computed fingertip and centre-of-mass positions (..., 3) m -> N."""
        p = self.params
        half_weight = 0.5 * p.weight_n
        lever_tip = tip_m[..., 1] + p.body_length_m
        lever_com = com_m[..., 1] + p.body_length_m
        long_enough = lever_tip > LOAD_LEVER_M
        safe = np.where(long_enough, lever_tip, 1.0)
        load = np.where(long_enough, half_weight * lever_com / safe, half_weight)
        load = np.clip(load, 0.0, half_weight)
        return np.where(self.in_contact(tip_m), load, 0.0)

    def fingertip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Translational Jacobian of the left fingertip in the model frame, (..., 3, 3) m/rad.

        Column k is d(fingertip)/d(q_k); equal to the linear rows of Pinocchio's frame Jacobian
        in LOCAL_WORLD_ALIGNED.
        """
        q = _as_joint_array(q)
        jac = self._chain.tip_jacobian(q.reshape(-1, 3))
        return jac.reshape((*q.shape, 3))

    def within_limits(self, q: np.ndarray) -> np.ndarray:
        """True where every joint angle lies within its URDF limits, (...,) bool."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self._lower - 1e-12) & (q <= self._upper + 1e-12), axis=-1)

    # ----------------------------------------------------------------- inverse kinematics
    def inverse_kinematics(
        self, target_m: np.ndarray, q_init: np.ndarray | None = None, tol_m: float = IK_TOLERANCE_M
    ) -> np.ndarray:
        """Joint angles that put the left fingertip at `target_m`.

        Damped least squares on the fingertip Jacobian within the joint limits, from `q_init`
        (if given) and then a fixed list of seeds; the first seed that converges wins, so the
        answer is deterministic. The result is checked by forward kinematics.

        Args:
            target_m: (3,) or (..., 3) fingertip target in the model frame, m.
            q_init: optional (3,) or (..., 3) first guess, rad.
            tol_m: accepted fingertip error, m.

        Returns:
            Joint angles, same shape as `target_m`, rad.

        Raises:
            UnreachableTargetError: no solution within the joint limits reaches a target.

        """
        q, ok, residual = self.inverse_kinematics_batch(target_m, q_init, tol_m)
        if not np.all(ok):
            target = np.asarray(target_m, dtype=float)
            bad = np.argwhere(~np.atleast_1d(ok))
            first = tuple(bad[0]) if target.ndim > 1 else ()
            t = target[first] if target.ndim > 1 else target
            res = np.atleast_1d(residual)[tuple(bad[0])]
            raise UnreachableTargetError(
                f"fingertip target ({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m is out of reach within "
                f"the joint limits (closest approach {res * 1000:.1f} mm; "
                f"{len(bad)} of {np.size(ok)} targets unreachable)",
                target_m=target,
                residual_m=residual,
            )
        return q

    def inverse_kinematics_batch(
        self, target_m: np.ndarray, q_init: np.ndarray | None = None, tol_m: float = IK_TOLERANCE_M
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched IK that reports failures instead of raising.

        Returns:
            (q, ok, residual): q (..., 3) rad (best attempt where not ok), ok (...) bool,
            residual (...) fingertip error in m.

        """
        target = np.asarray(target_m, dtype=float)
        if target.shape[-1:] != (3,) or not np.all(np.isfinite(target)):
            raise UnreachableTargetError(
                f"IK target must be finite with shape (..., 3), got shape {target.shape}",
                target_m=target,
            )
        flat = target.reshape(-1, 3)
        seeds = [np.radians(s) for s in _IK_SEEDS]
        if q_init is not None:
            init = np.broadcast_to(np.asarray(q_init, dtype=float), target.shape).reshape(-1, 3)
            seeds.insert(0, init)
        best_q = np.zeros_like(flat)
        best_res = np.full(len(flat), np.inf)
        todo = np.arange(len(flat))
        for seed in seeds:
            if len(todo) == 0:
                break
            start = np.broadcast_to(seed, flat.shape)[todo]
            q, res = self._dls(flat[todo], np.clip(start, self._lower, self._upper))
            better = res < best_res[todo]
            best_q[todo[better]] = q[better]
            best_res[todo[better]] = res[better]
            todo = todo[best_res[todo] > tol_m]
        ok = best_res <= tol_m
        shape = target.shape[:-1]
        return best_q.reshape(target.shape), ok.reshape(shape), best_res.reshape(shape)

    def _dls(self, target: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Damped least squares iterations with joint-limit clipping; returns (q, residual m)."""
        q = q.copy()
        active = np.arange(len(q))
        for _ in range(_IK_ITERATIONS):
            tip, _, _ = self._chain.points(q[active])
            err = target[active] - tip
            moving = np.linalg.norm(err, axis=1) > 1e-10
            active, err = active[moving], err[moving]
            if len(active) == 0:
                break
            jac = self._chain.tip_jacobian(q[active])
            # Damping shrinks with the error (Levenberg): bounded steps near singular poses far
            # from the target, quadratic convergence close to it.
            damping2 = 1e-2 * np.sum(err**2, axis=1)[:, None, None] + 1e-14
            jjt = jac @ np.swapaxes(jac, 1, 2) + damping2 * np.eye(3)
            step = np.einsum("nji,nj->ni", jac, np.linalg.solve(jjt, err[..., None])[..., 0])
            norm = np.linalg.norm(step, axis=1, keepdims=True)
            step *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-12))
            q[active] = np.clip(q[active] + step, self._lower, self._upper)
        tip, _, _ = self._chain.points(q)
        return q, np.linalg.norm(target - tip, axis=1)

    # ----------------------------------------------------------------- Pinocchio helpers
    def full_configuration(self, q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio configuration (nq,) for symmetric arm angles q (3,) rad.

        Args:
            q: left-arm joint angles, rad; the right arm gets the same values (mirrored axes).
            base: optional free-flyer pose [x, y, z, qx, qy, qz, qw]; identity by default.

        """
        full = pin.neutral(self.model)
        if base is not None:
            full[:7] = base
        for side in SIDES:
            for k, name in enumerate(ARM_JOINTS):
                idx = self.model.joints[self.model.getJointId(f"{side}_{name}")].idx_q
                full[idx] = q[k]
        return full

    def frame_id(self, name: str) -> int:
        """Pinocchio frame id of `name`."""
        return self.model.getFrameId(name)


_IK_ITERATIONS = 100

# Seeds (deg) for IK: first the stance the paper's gaits start from (tip on the ground ahead).
_IK_SEEDS = (
    (20.0, 20.0, 70.0),
    (0.0, 0.0, 45.0),
    (45.0, -20.0, 60.0),
    (-30.0, 30.0, 60.0),
    (60.0, 40.0, 120.0),
    (90.0, -60.0, 30.0),
    (0.0, -90.0, 30.0),
    (-90.0, 60.0, 100.0),
    (150.0, 0.0, 60.0),
    (0.0, 90.0, -60.0),
)


def _as_joint_array(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise RobotModelError(f"joint array must have shape (..., 3), got {q.shape}")
    return q


def _check_params_finite(params: RobotParams, source: str) -> None:
    """Derived parameters must be finite (a last guard against NaN in every result)."""
    values = np.array([v for item in astuple(params) for v in np.ravel(item)], dtype=float)
    if not np.all(np.isfinite(values)):
        raise RobotModelError(f"{source}: the model gives non-finite parameters: {params}")


def _tip_cylinder(model: pin.Model, collision: pin.GeometryModel) -> tuple[np.ndarray, float]:
    """The left fingertip's collision cylinder: cap centres (2, 3) and radius, m.

    The centres are in the elbow joint's frame; the cylinder is the shape of the tip-shape
    contact (`EvaluatorSettings.contact`).
    """
    for obj in collision.geometryObjects:
        if obj.name.startswith("left_fingertip_link_") and hasattr(obj.geometry, "halfLength"):
            if obj.parentJoint != model.getJointId("left_elbow_flex"):
                raise RobotModelError(
                    "the left fingertip's collision cylinder must move with left_elbow_flex"
                )
            axis = obj.placement.rotation[:, 2]  # Coal's cylinders lie along their local z
            centre = obj.placement.translation
            half = obj.geometry.halfLength
            return np.array([centre - half * axis, centre + half * axis]), float(
                obj.geometry.radius
            )
    raise RobotModelError("link 'left_fingertip_link' has no cylinder collision geometry")


def _cylinder(collision: pin.GeometryModel, link: str, source: str) -> tuple[float, float, pin.SE3]:
    """(radius, length, placement) of the first cylinder collision geometry of `link`."""
    for obj in collision.geometryObjects:
        if obj.name.startswith(f"{link}_") and hasattr(obj.geometry, "halfLength"):
            return obj.geometry.radius, 2.0 * obj.geometry.halfLength, obj.placement
    raise RobotModelError(f"{source}: link {link!r} has no cylinder collision geometry")


def _xyz(values: Iterable[float]) -> tuple[float, float, float]:
    """The three floats of a 3-vector (a position, or one value per joint of ARM_JOINTS)."""
    x, y, z = (float(v) for v in values)
    return x, y, z


def _derive_params(model: pin.Model, collision: pin.GeometryModel, source: str) -> RobotParams:
    """Read r, l, b, D, masses, link lengths and limits off the built model."""
    chain = LeftArmChain(model)
    check_mirror_symmetry(model, source)
    radius, length, body_pose = _cylinder(collision, ROOT_LINK, source)
    axis = body_pose.rotation[:, 2]
    centre = body_pose.translation
    if (
        abs(abs(axis[1]) - 1.0) > 1e-6
        or abs(centre[1] + length / 2) > 1e-6
        or (abs(centre[0]) > 1e-6 or abs(centre[2]) > 1e-6)
    ):
        raise RobotModelError(
            f"{source}: the body cylinder must lie along y with its front face at the origin "
            f"(centre (0, -l/2, 0)); found centre {np.round(centre, 6).tolist()}"
        )
    tip_radius, tip_width, _ = _cylinder(collision, "left_fingertip_link", source)
    upper_radius = _cylinder(collision, "left_upper_arm", source)[0]
    fore_radius = _cylinder(collision, "left_forearm", source)[0]
    ids = chain.joint_ids
    upper_len = float(np.linalg.norm(chain.placement_translation[2]))
    fore_len = float(np.linalg.norm(chain.tip_frame))
    shoulder = chain.root_rotation @ chain.placement_translation[0] + chain.root_translation
    lower = _xyz(model.lowerPositionLimit[model.joints[j].idx_q] for j in ids)
    upper = _xyz(model.upperPositionLimit[model.joints[j].idx_q] for j in ids)
    velocity = _xyz(model.velocityLimit[model.joints[j].idx_v] for j in ids)
    _, _, arm_moment = chain.points(np.zeros((1, 3)))
    neutral_com = chain.com_from_arm(arm_moment)[0]
    return RobotParams(
        body_radius_m=float(radius),
        body_length_m=float(length),
        tip_width_m=float(tip_width),
        tip_diameter_m=float(2.0 * tip_radius),
        total_mass_kg=float(chain.total_mass),
        body_mass_kg=float(chain.root_mass),
        arm_mass_kg=float(chain.masses.sum()),
        upper_arm_length_m=upper_len,
        forearm_length_m=fore_len,
        upper_arm_radius_m=float(upper_radius),
        forearm_radius_m=float(fore_radius),
        shoulder_position_m=_xyz(shoulder),
        joint_lower_rad=lower,
        joint_upper_rad=upper,
        joint_velocity_limit_rad_s=velocity,
        gravity_m_s2=float(np.linalg.norm(model.gravity.linear)),
        neutral_com_m=_xyz(neutral_com),
    )


@cache
def _default_robot_parts() -> tuple[str, str | None]:
    path = default_urdf_path()
    srdf = path.with_suffix(".srdf")
    # Bytes decoded as they are (no newline translation): the URDF's hash is its file's.
    text = path.read_bytes().decode("utf-8")
    return text, srdf.read_text() if srdf.is_file() else None


def _default_robot() -> Robot:
    urdf, srdf = _default_robot_parts()
    robot = Robot.from_urdf_string(urdf, srdf, source=str(default_urdf_path()))
    return robot
