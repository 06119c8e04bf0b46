"""The left arm's kinematic chain read off the Pinocchio model, for the batched kinematics.

`LeftArmChain` holds each joint's placement and axis, the fingertip and elbow frames and the
link inertias; `points` runs the compiled pass (`gaitbounce.model.kernel.arm_points`) that
pushes the fingertip, elbow and arm COM outward joint by joint. Frames and units as in
`gaitbounce.model.robot` (m, rad).
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin

from gaitbounce.errors import RobotModelError
from gaitbounce.model.kernel import arm_points
from gaitbounce.model.urdf import ARM_JOINTS, MIRROR

__all__ = ["LeftArmChain"]


class LeftArmChain:
    """Vectorised numpy forward kinematics of the left arm, read off the Pinocchio model."""

    def __init__(self, model: pin.Model) -> None:
        data = model.createData()
        q0 = pin.neutral(model)
        pin.forwardKinematics(model, data, q0)
        ids = [model.getJointId(f"left_{name}") for name in ARM_JOINTS]
        root = model.parents[ids[0]]
        self.root_rotation = data.oMi[root].rotation.copy()
        self.root_translation = data.oMi[root].translation.copy()
        self.placement_rotation = []
        self.placement_translation = []
        self.axes = []
        for k, jid in enumerate(ids):
            expected_parent = root if k == 0 else ids[k - 1]
            if model.parents[jid] != expected_parent:
                raise RobotModelError(
                    f"joint left_{ARM_JOINTS[k]} must be the child of "
                    f"{model.names[expected_parent]}, found {model.names[model.parents[jid]]}"
                )
            placement = model.jointPlacements[jid]
            self.placement_rotation.append(placement.rotation.copy())
            self.placement_translation.append(placement.translation.copy())
            self.axes.append(_revolute_axis(model, jid))
        last = ids[-1]
        self.elbow_frame = _frame_in_joint(model, "left_elbow", last)
        self.tip_frame = _frame_in_joint(model, "left_fingertip", last)
        # Inertia of each arm joint's subtree body (fixed links merged by Pinocchio).
        self.masses = np.array([model.inertias[j].mass for j in ids])
        self.levers = np.array([model.inertias[j].lever for j in ids])
        self.root_mass = model.inertias[root].mass
        root_lever = model.inertias[root].lever
        self.root_com = self.root_rotation @ root_lever + self.root_translation
        self.total_mass = self.root_mass + 2.0 * self.masses.sum()
        self.joint_ids = ids
        push = self._push_matrices()
        self.arrays = {  # what `gaitbounce.model.kernel.arm_points` reads
            "push_w": np.array([w for w, _ in push]),
            "push_t": np.array([t for _, t in push]),
            "tip_frame": self.tip_frame,
            "elbow_frame": self.elbow_frame,
            "levers": self.levers,
            "masses": self.masses,
        }

    def _push_matrices(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per joint k, (W_k (9, 3), t_k (3,)) that map points in joint k's frame to its parent.

        With a the joint axis, K = [a]x and the placement (P_k, t_k) of joint k in its parent
        (the root transform folded into joint 0), Rodrigues gives
        T_parent(x) = t_k + P_k (a a^T) x + cos(q) P_k (I - a a^T) x + sin(q) P_k K x: the
        rows of W_k are those three 3 x 3 blocks stacked.
        """
        push = []
        for k in range(3):
            rot, trans = self.placement_rotation[k], self.placement_translation[k]
            if k == 0:  # fold the root (body) placement in: world = R_root (t + P x) + t_root
                rot, trans = self.root_rotation @ rot, self.root_rotation @ trans
                trans = trans + self.root_translation
            a = self.axes[k]
            outer = np.outer(a, a)
            cross = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            w = np.vstack([rot @ outer, rot @ (np.eye(3) - outer), rot @ cross])
            push.append((w, trans))
        return push

    def _transforms(self, q: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """World rotations (N, 3, 3) and positions (N, 3) of the three left-arm joints."""
        n = len(q)
        rot = np.broadcast_to(self.root_rotation, (n, 3, 3))
        pos = np.broadcast_to(self.root_translation, (n, 3))
        rots, poss = [], []
        for k in range(3):
            pos = pos + rot @ self.placement_translation[k]
            rot = rot @ self.placement_rotation[k] @ _rotation(self.axes[k], q[:, k])
            rots.append(rot)
            poss.append(pos)
        return rots, poss

    def points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fingertip, elbow and mass-weighted arm COM sum for q (N, 3), each (N, 3).

        One compiled pass (`gaitbounce.model.kernel.arm_points`) pushes each point outward joint by
        joint with the Rodrigues matrices of `_push_matrices`; equal to Pinocchio's
        `forwardKinematics` / `centerOfMass` to ~1e-16 m.
        """
        tip, elbow, com = arm_points(q, self.arrays)
        return tip, elbow, self.masses.sum() * com

    def com_from_arm(self, arm_moment: np.ndarray) -> np.ndarray:
        """Whole-robot COM from the left arm's mass moment, using the right arm as its mirror."""
        both = arm_moment + arm_moment * MIRROR
        return (self.root_mass * self.root_com + both) / self.total_mass

    def reach_ball(self) -> tuple[np.ndarray, float]:
        """(centre (3,) m, radius m) of a ball holding every fingertip position.

        The centre is the first joint (it turns about an axis through itself); the radius the
        sum of the distances joint to joint to fingertip, which no joint angle changes (each
        joint turns what lies outboard of it rigidly).
        """
        _, poss = self._transforms(np.zeros((1, 3)))
        tip = self.points(np.zeros((1, 3)))[0][0]
        chain = [p[0] for p in poss] + [tip]
        radius = sum(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(chain))
        return chain[0], radius

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """(N, 3, 3) translational Jacobian of the fingertip."""
        rots, poss = self._transforms(q)
        tip = poss[2] + rots[2] @ self.tip_frame
        cols = [np.cross(rots[k] @ self.axes[k], tip - poss[k]) for k in range(3)]
        return np.stack(cols, axis=-1)


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation matrices (N, 3, 3) about a unit axis by angles (N,) rad."""
    c, s = np.cos(angle)[:, None, None], np.sin(angle)[:, None, None]
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _revolute_axis(model: pin.Model, jid: int) -> np.ndarray:
    """Unit rotation axis of revolute joint `jid` in its own frame (from its motion subspace)."""
    joint = model.joints[jid]
    if joint.nq != 1 or joint.nv != 1 or "Revolute" not in _joint_kind(joint):
        raise RobotModelError(
            f"joint {model.names[jid]} must be revolute, found {joint.shortname()}"
        )
    jdata = joint.createData()
    joint.calc(jdata, np.zeros(1))
    motion = np.asarray(jdata.S).reshape(6)
    if np.linalg.norm(motion[:3]) > 1e-12:
        raise RobotModelError(f"joint {model.names[jid]} must be revolute (it translates)")
    return motion[3:] / np.linalg.norm(motion[3:])


def _joint_kind(joint: pin.JointModel) -> str:
    name = joint.shortname()
    return "Revolute" if name in ("JointModelRX", "JointModelRY", "JointModelRZ") else name


def _frame_in_joint(model: pin.Model, name: str, jid: int) -> np.ndarray:
    """Position of frame `name` in the frame of joint `jid` (it must hang off that joint)."""
    if not model.existFrame(name):
        raise RobotModelError(f"URDF has no frame (link) named {name!r}")
    frame = model.frames[model.getFrameId(name)]
    if frame.parentJoint != jid:
        raise RobotModelError(
            f"frame {name!r} must be attached to joint {model.names[jid]}, "
            f"found {model.names[frame.parentJoint]}"
        )
    return frame.placement.translation.copy()
