"""What the viewer shows of a gait, as plain arrays (pure numpy: testable without meshcat).

A gait is shown as the robot would crawl it on one soil: both arms follow the sampled joint
trajectory (constant joint speed, sensor rate; see `gaitbounce.model.trajectory.sample_trajectory`)
and the whole body pitches by the gait bounce B of Eq. 3/4 computed on that soil by the
`Evaluator`. The pitch is a rotation about the x axis through the back contact point (0, -l, -r),
the pivot of Eq. 3, so B > 0 lifts the front: a point at height z_rel and lever y_rel = y + l
about the pivot goes to z_rel' = y_rel sin B + z_rel cos B. With B = atan((d - s) / (l + y))
(the "geometric" reading of Eq. 4, d = -r - z the fingertip's depth below the resting ground and
s its Bekker sinkage, Eq. 1) the pitched fingertip ends exactly s cos B below the ground plane
z = -r: it rests sunk into the soil, which is what the viewer shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.model.bounce import base_poses, pitch_transform
from gaitbounce.model.robot import ARM_JOINTS, SIDES

if TYPE_CHECKING:
    from gaitbounce.collision.cull import CullResult
    from gaitbounce.model.evaluator import EvaluatorSettings
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

__all__ = [
    "GaitMotion",
    "apply_transform",
    "base_poses",
    "gait_motion",
    "pitch_transform",
    "recorded_motion",
]


def apply_transform(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply (..., 4, 4) transforms to (..., 3) points."""
    return np.einsum("...ij,...j->...i", transform[..., :3, :3], points) + transform[..., :3, 3]


# ------------------------------------------------------------------------- one gait's motion
@dataclass(frozen=True)
class GaitMotion:
    """One gait ready to show: samples, bounce on one soil, world paths of the fingertips' contact.

    Attributes:
        gait: the gait as given.
        soil: the soil the bounce is computed on.
        time_s: (N,) sample times, s: one cycle (for a closed cycle, without its end, which is
            the next cycle's first sample).
        q: (N, 3) left-arm joint angles, rad (as evaluated: after culling and clipping).
        bounce_rad: (N,) gait bounce B on the soil, rad (Eq. 3, 4).
        sinkage_m: (N,) fingertip sinkage on the soil, m (Eq. 1).
        contact: (N,) bool, fingertip in ground contact (alpha).
        tip_body_m: (N, 3) where the left fingertip meets the ground (`Evaluation.contact_point`:
            the lowest point of its cylinder, or the fingertip frame for contact "point") in the
            body frame, m.
        tip_world_m: (N, 3) that point in the world frame after the pitch and offset, m.
        configurations: (N, nq) Pinocchio configurations (free-flyer base pitched by B).
        offset_m: (3,) world offset of this robot, m.
        sample_rate_hz: rate of the samples, Hz (1 / `Trajectory.sample_interval_s`).
        cull: the `CullResult` when the gait was culled for display, else None.
        closed: the gait is shown as a closed cycle (the sample after the last is the first).
        cycle_s: length of one cycle, s (`Trajectory.duration_s`: for a closed cycle the time
            from the start back to it, which the last sample shown falls one interval short
            of).

    """

    gait: Gait
    soil: Soil
    time_s: np.ndarray
    q: np.ndarray
    bounce_rad: np.ndarray
    sinkage_m: np.ndarray
    contact: np.ndarray
    tip_body_m: np.ndarray
    tip_world_m: np.ndarray
    configurations: np.ndarray
    offset_m: np.ndarray
    sample_rate_hz: float
    cull: CullResult | None = None
    closed: bool = False
    cycle_s: float = 0.0

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s (the animation's length; see `cycle_s` for the cycle's)."""
        return float(self.time_s[-1])

    @property
    def contact_phases(self) -> int:
        """Contact phases in one cycle: runs of contact samples, read circularly when closed.

        In a closed cycle a phase that spans the end of the cycle and its start is one phase
        (contact through the whole cycle is one phase too).
        """
        c = np.asarray(self.contact, dtype=bool)
        if not c.any():
            return 0
        before = np.roll(c, 1) if self.closed else np.concatenate([[False], c[:-1]])
        return max(int(np.count_nonzero(c & ~before)), 1)

    @property
    def tip_world_right_m(self) -> np.ndarray:
        """(N, 3) right fingertip's contact point in the world, m: the left one mirrored in x."""
        right = self.tip_world_m.copy()
        right[:, 0] = 2.0 * self.offset_m[0] - right[:, 0]
        return right

    def frame_at(self, t_s: float) -> int:
        """Index of the sample shown at time `t_s` (s), the cycle repeating."""
        n = len(self.time_s)
        period = n / self.sample_rate_hz
        return min(math.floor((t_s % period) * self.sample_rate_hz + 1e-9), n - 1)


def gait_motion(
    robot: Robot,
    gait: Gait,
    soil: Soil,
    *,
    settings: EvaluatorSettings | None = None,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
    cull_agents: str | Sequence[str] | None = None,
) -> GaitMotion:
    """Evaluate `gait` on `soil` and turn it into what the viewer draws.

    Args:
        robot: the robot.
        gait: the gait.
        soil: the soil the bounce (Eq. 4) is computed on.
        settings: evaluator settings (joint speed, sample rate, bounce model); default settings.
        offset_m: (3,) world offset, m.
        cull_agents: culling agents (`gaitbounce.collision.agents.AGENTS`, "paper", "all")
            to cull the gait with before it is shown; None shows the gait as given (clipped to
            the limits).

    Returns:
        The `GaitMotion`.

    Raises:
        GaitbounceError: a bad gait, soil, setting or agent name.

    """
    from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings

    settings = EvaluatorSettings() if settings is None else settings
    cull = None
    genome = gait.genome
    if cull_agents is not None:
        from gaitbounce.collision.cull import cull_genomes

        cull = cull_genomes(robot, gait.genome, cull_agents, closed=settings.closed)
        genome = cull.genomes[0]  # the gait as culled: what the GA scores and the viewer plays

    # The Evaluator needs two soils (Eq. 5 compares pairs); one soil twice gives its bounce.
    evaluator = Evaluator(robot, [soil, soil], settings)
    evaluation = evaluator.evaluate(genome, keep_intermediates=True)
    traj, bounce, fingertip = evaluation.trajectory, evaluation.bounce, evaluation.contact_point
    sinkage, contact = evaluation.sinkage, evaluation.contact
    # evaluate_gait keeps the intermediates
    assert traj is not None and bounce is not None and fingertip is not None
    assert sinkage is not None and contact is not None
    # A closed cycle's last sample is its first again: the animation loops over the other n.
    n = int(traj.lengths[0]) - (1 if traj.closed else 0)
    p = robot.params
    bounce_rad = bounce[0, 0, :n]
    offset = np.asarray(offset_m, dtype=float)
    transform = pitch_transform(bounce_rad, p.body_radius_m, p.body_length_m)
    tip_body = fingertip[0, :n]
    tip_world = apply_transform(transform, tip_body) + offset
    base = base_poses(bounce_rad, p.body_radius_m, p.body_length_m, offset)
    q = traj.q[0, :n]
    configurations = _configurations(robot, q, base)
    return GaitMotion(
        gait=gait,
        soil=soil,
        time_s=traj.time_s[0, :n].copy(),
        q=q.copy(),
        bounce_rad=bounce_rad.copy(),
        sinkage_m=sinkage[0, 0, :n].copy(),
        contact=contact[0, :n].copy(),
        tip_body_m=tip_body.copy(),
        tip_world_m=tip_world,
        configurations=configurations,
        offset_m=offset,
        sample_rate_hz=float(1.0 / traj.sample_interval_s[0]),
        cull=cull,
        closed=bool(traj.closed),
        cycle_s=float(traj.duration_s[0]),
    )


def _configurations(robot: Robot, q: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Pinocchio configurations (N, nq) from left-arm angles (N, 3) rad and base poses (N, 7).

    The batched form of `Robot.full_configuration`: both arms get the same angles (the URDF's
    mirrored axes make the right arm the mirror image).
    """
    import pinocchio as pin

    model = robot.model
    out = np.tile(pin.neutral(model), (len(q), 1))
    out[:, :7] = base
    for side in SIDES:
        for k, name in enumerate(ARM_JOINTS):
            out[:, model.joints[model.getJointId(f"{side}_{name}")].idx_q] = q[:, k]
    return out


def recorded_motion(
    robot: Robot,
    gait: Gait,
    soil: Soil,
    time_s: np.ndarray,
    base_qpos: np.ndarray,
    joints_rad: np.ndarray,
    contact: np.ndarray,
    pitch_rad: np.ndarray,
    depth_m: np.ndarray,
) -> GaitMotion:
    """A recorded run (a MuJoCo simulation, `gaitbounce.physics`) as a motion to replay.

    The robot is drawn where the simulation put it: the body at its free-joint pose, each arm at
    its own recorded angles; the paths are the left fingertip's contact point (its cylinder's
    lowest point in the body frame, `Robot.contact_point`) carried by the body's pose. The whole
    run plays as one "cycle" (it does not repeat the model's).

    Args:
        robot: the robot.
        gait: the gait that was simulated.
        soil: its soil.
        time_s: (N,) evenly spaced record times, s.
        base_qpos: (N, 7) free-joint poses [x y z qw qx qy qz] (MuJoCo's order), m.
        joints_rad: (N, 6) arm angles: left roll, pitch, elbow, then the right arm's, rad.
        contact: (N,) bool, the left fingertip touches the ground.
        pitch_rad: (N,) the body's pitch, rad.
        depth_m: (N,) the left fingertip's depth below the ground surface, m.

    """
    import pinocchio as pin

    n = len(time_s)
    model = robot.model
    configurations = np.tile(pin.neutral(model), (n, 1))
    configurations[:, :3] = base_qpos[:, :3]
    configurations[:, 3:6] = base_qpos[:, 4:7]
    configurations[:, 6] = base_qpos[:, 3]
    for s, side in enumerate(SIDES):
        for k, name in enumerate(ARM_JOINTS):
            idx_q = model.joints[model.getJointId(f"{side}_{name}")].idx_q
            configurations[:, idx_q] = joints_rad[:, 3 * s + k]
    q = np.ascontiguousarray(joints_rad[:, :3])
    tip_body = robot.contact_point(q)
    world = _rotations(base_qpos[:, 3:7])
    tip_world = np.einsum("nij,nj->ni", world, tip_body) + base_qpos[:, :3]
    interval = float(np.mean(np.diff(time_s))) if n > 1 else 1.0
    return GaitMotion(
        gait=gait,
        soil=soil,
        time_s=np.asarray(time_s, dtype=float) - float(time_s[0]),
        q=q,
        bounce_rad=np.asarray(pitch_rad, dtype=float),
        sinkage_m=np.maximum(np.asarray(depth_m, dtype=float), 0.0),
        contact=np.asarray(contact, dtype=bool),
        tip_body_m=tip_body,
        tip_world_m=tip_world,
        configurations=configurations,
        offset_m=np.zeros(3),
        sample_rate_hz=1.0 / interval,
        closed=False,
        cycle_s=n * interval,
    )


def _rotations(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4) [w x y z]."""
    w, x, y, z = (quaternion_wxyz[:, k] for k in range(4))
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )
