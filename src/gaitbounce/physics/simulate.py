"""Play a gait on TerminatorBot in MuJoCo and record what rigid-body dynamics make of it.

The arms follow the gait's closed joint cycle (the model's trajectory: constant joint speed,
`gaitbounce.model.trajectory`) on position servos, the right arm mirroring the left as in the
robot layer; the body is free (a free joint) on the ground of `gaitbounce.physics.mjcf`, rigid
for a rigid soil, Bekker soil under the fingertips otherwise (`gaitbounce.physics.ground`). The
robot starts in the model's pose at t = 0 (the body pitched by the model's B(0)), holds it for
`settle_s`, then plays `cycles` cycles. Recorded at `record_rate_hz`: the body's pitch (rotation
about x, atan2(R_zy, R_yy)), its pose, the joint angles, each fingertip's contact, vertical
ground force and depth below the surface, and the back contact point (0, -l, -r) of the body,
whose travel along y is the body's advance. Beside each record the quasi-static model at the
same instant of the cycle (`model_at`): Eq. 3/4 pitch, contact alpha, Eq. 2 load, Eq. 1 sinkage.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from gaitbounce.errors import ConfigError, SimulationError, choice_text
from gaitbounce.model.bounce import BOUNCE_MODELS, base_poses, bounce, contact
from gaitbounce.model.evaluator import CONTACTS, Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import Soil, bekker_sinkage
from gaitbounce.model.trajectory import close_vias, segment_times
from gaitbounce.physics.ground import BekkerGround
from gaitbounce.physics.mjcf import MujocoRobot, build_mujoco, mujoco_qpos
from gaitbounce.settings import from_mapping as table_to_settings

__all__ = ["ModelCurves", "Simulation", "SimulationSettings", "model_at", "simulate"]

MAX_CYCLES = 50
MAX_FRICTION = 2.0
"""Largest Coulomb friction accepted: with more, MuJoCo's soft contacts let a loaded tip sink
millimetres into the rigid floor (2.9 mm at 5, 18 mm at 10) and the results mean nothing."""
FALLEN_M = 0.05
"""The run stops with an error when the body's origin sinks this far below its resting height."""
RIGID_TOUCH_M = 1e-4
"""On rigid ground a fingertip touches when its lowest point is within this of the surface, m.

MuJoCo's soft contacts let a loaded tip chatter on and off the plane at ~200 Hz within a few
micrometres; the tolerance reads that as one contact (the model's alpha)."""
MAX_SIMULATED_S = 600.0


@dataclass(frozen=True)
class SimulationSettings:
    """How a gait is simulated (units in the names; defaults are the documented referee).

    Attributes:
        joint_speed_rad_s: omega of the gait's trajectory, rad/s (as `EvaluatorSettings`).
        cycles: gait cycles played after settling, >= 1.
        settle_s: time the start pose is held first, s.
        timestep_s: MuJoCo step, s.
        record_rate_hz: rate of the recorded samples, Hz (<= 1 / timestep_s).
        servo_kp: position-servo stiffness, N m/rad.
        servo_kv: position-servo damping, N m s/rad.
        friction: Coulomb friction of the rigid contacts (the whole robot on rigid ground, the
            body on soil).
        contact_timeconst_s: time constant of MuJoCo's rigid contacts, s.
        contact: the model's fingertip contact compared with ("tip_shape" or "point",
            `EvaluatorSettings.contact`); the simulation always uses the real cylinder.
        bounce_model: the model's reading of Eq. 4 compared with.
        soil_cell_m: rut cell size of the simulated soil, m.
        soil_rebound: elastic rebound of the soil, a fraction of the rut depth.
        soil_damping_s_m: Hunt-Crossley damping of the soil pressure, s/m.
        soil_slip_speed_m_s: sliding speed at which soil shear is fully developed, m/s.

    """

    joint_speed_rad_s: float = 1.0
    cycles: int = 3
    settle_s: float = 0.5
    timestep_s: float = 2.5e-4
    record_rate_hz: float = 1000.0
    servo_kp: float = 300.0
    servo_kv: float = 1.0
    friction: float = 0.6
    contact_timeconst_s: float = 0.002
    contact: str = "tip_shape"
    bounce_model: str = "geometric"
    soil_cell_m: float = 5e-4
    soil_rebound: float = 0.01
    soil_damping_s_m: float = 1.0
    soil_slip_speed_m_s: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("contact", "bounce_model"):
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{f.name} must be a number, got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"{f.name} must be finite and >= 0, got {value!r}")
        if not isinstance(self.cycles, int) or not 1 <= self.cycles <= MAX_CYCLES:
            raise ConfigError(f"cycles must be an integer in 1..{MAX_CYCLES}, got {self.cycles!r}")
        for name in (
            "joint_speed_rad_s",
            "timestep_s",
            "record_rate_hz",
            "servo_kp",
            "soil_cell_m",
        ):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 1e-5 <= self.timestep_s <= 2e-3:
            raise ConfigError(f"timestep_s must be in [1e-5, 2e-3] s, got {self.timestep_s!r}")
        if self.record_rate_hz * self.timestep_s > 1.0 + 1e-12:
            raise ConfigError(
                f"record_rate_hz ({self.record_rate_hz}) exceeds the step rate 1 / timestep_s"
            )
        if self.contact_timeconst_s < 2.0 * self.timestep_s:
            raise ConfigError("contact_timeconst_s must be at least two time steps")
        if self.friction > MAX_FRICTION:
            raise ConfigError(f"friction must be in [0, {MAX_FRICTION:g}], got {self.friction!r}")
        if not 0.0 < self.soil_rebound <= 1.0:
            raise ConfigError(f"soil_rebound must be in (0, 1], got {self.soil_rebound!r}")
        if self.contact not in CONTACTS:
            raise ConfigError(choice_text("contact", self.contact, CONTACTS))
        if self.bounce_model not in BOUNCE_MODELS:
            raise ConfigError(choice_text("bounce_model", self.bounce_model, BOUNCE_MODELS))

    @classmethod
    def from_mapping(cls, values: object) -> SimulationSettings:
        """Settings from a mapping (a TOML table); unknown keys and wrong types are refused."""
        return table_to_settings(cls, values, "simulation")

    def evaluator_settings(self) -> EvaluatorSettings:
        """The model's settings for the comparison (same speed, contact and Eq. 4 reading)."""
        return EvaluatorSettings(
            joint_speed_rad_s=self.joint_speed_rad_s,
            contact=self.contact,
            bounce_model=self.bounce_model,
        )


@dataclass(frozen=True)
class ModelCurves:
    """The quasi-static model at given instants (arrays (R,); see `model_at`)."""

    pitch_rad: np.ndarray
    contact: np.ndarray
    load_n: np.ndarray
    sinkage_m: np.ndarray
    contact_point_m: np.ndarray


@dataclass(frozen=True)
class Simulation:
    """One simulated gait: records (R samples) beside the model, and what it was run with.

    Attributes:
        gait: the gait (as evaluated: clipped to the joint limits).
        soil: the soil.
        settings: the `SimulationSettings`.
        period_s: the gait cycle's duration T, s.
        time_s: (R,) time since the first cycle began, s (records of the settling phase are
            not kept).
        pitch_rad: (R,) body pitch, rad (> 0: front up).
        base_qpos: (R, 7) free joint [x y z qw qx qy qz], m and unit quaternion.
        joints_rad: (R, 6) arm joint angles (left roll, pitch, elbow, then right), rad.
        target_rad: (R, 3) the left arm's commanded angles, rad.
        tip_contact: (R, 2) bool, each fingertip (left, right) touches the ground.
        tip_force_n: (R, 2) vertical ground force on each fingertip, N.
        tip_depth_m: (R, 2) deepest point of each fingertip below the ground surface, m.
        arms_below: (R,) bool, an arm link other than a fingertip reaches below the surface.
        back_point_m: (R, 3) the body's back contact point (0, -l, -r) in the world, m.
        model: `ModelCurves` at the same instants of the cycle.
        model_distance_m: Eq. 6 distance of one cycle, m (the objective, at the evaluator's
            default 50 Hz).
        mujoco_version: the MuJoCo that ran it.
        wall_s: wall-clock time of the simulation, s.

    """

    gait: Gait
    soil: Soil
    settings: SimulationSettings
    period_s: float
    time_s: np.ndarray
    pitch_rad: np.ndarray
    base_qpos: np.ndarray
    joints_rad: np.ndarray
    target_rad: np.ndarray
    tip_contact: np.ndarray
    tip_force_n: np.ndarray
    tip_depth_m: np.ndarray
    arms_below: np.ndarray
    back_point_m: np.ndarray
    model: ModelCurves
    model_distance_m: float
    mujoco_version: str
    wall_s: float = field(compare=False, default=0.0)

    @property
    def cycle_index(self) -> np.ndarray:
        """(R,) the cycle each record belongs to (0 = the first)."""
        index = np.floor(self.time_s / self.period_s + 1e-9).astype(int)
        return np.minimum(index, self.settings.cycles - 1)


class _JointCycle:
    """The closed joint trajectory q(t) of one gait, repeating with period T."""

    def __init__(self, vias_rad: np.ndarray, joint_speed_rad_s: float) -> None:
        closed = close_vias(vias_rad[None])
        _, ends, total = segment_times(closed, joint_speed_rad_s)
        self.period_s = float(total[0])
        self.knots = np.concatenate([[0.0], ends[0]])
        self.vias = closed[0]

    def __call__(self, time_s: np.ndarray | float) -> np.ndarray:
        """Left-arm angles (..., 3), rad, at `time_s` (any shape; wrapped into one cycle)."""
        phase = np.mod(np.asarray(time_s, dtype=float), self.period_s)
        return np.stack([np.interp(phase, self.knots, self.vias[:, j]) for j in range(3)], -1)


def model_at(
    robot: Robot, soil: Soil, q_rad: np.ndarray, contact_kind: str, bounce_model: str
) -> ModelCurves:
    """The quasi-static model (Eq. 1-4) at left-arm poses q (R, 3) rad."""
    p = robot.params
    shape = contact_kind == "tip_shape"
    point = robot.contact_point(q_rad, shape)
    load = robot.fingertip_load(q_rad, shape)
    sinkage = np.asarray(bekker_sinkage(load, p.tip_width_m, p.tip_diameter_m, soil))
    pitch = bounce(point, sinkage[None], p.body_radius_m, p.body_length_m, bounce_model)[0]
    return ModelCurves(pitch, contact(point, p.body_radius_m), load, sinkage, point)


def simulate(
    robot: Robot,
    gait: Gait,
    soil: Soil,
    settings: SimulationSettings | None = None,
    progress: Callable[[float], None] | None = None,
) -> Simulation:
    """Simulate `gait` on `soil` (see the module docstring).

    Args:
        robot: the robot (built from a URDF: MuJoCo reads the same file).
        gait: the gait, played as given (clipped to the joint limits, not culled).
        soil: a library soil: rigid -> MuJoCo's rigid ground, else Bekker soil.
        settings: `SimulationSettings` (defaults when None).
        progress: called with the fraction done (0..1) now and then.

    Returns:
        The `Simulation`.

    Raises:
        SimulationError: the gait does not move, the run would be too long, the simulation
            diverged, or a fingertip left the simulated soil patch.
        RobotModelError: MuJoCo cannot read the robot's URDF.

    """
    import time

    import mujoco

    s = SimulationSettings() if settings is None else settings
    start_wall = time.perf_counter()
    evaluation = Evaluator(robot, [soil, soil], s.evaluator_settings()).evaluate(
        gait.genome, keep_intermediates=True
    )
    assert evaluation.vias is not None  # keep_intermediates
    cycle = _JointCycle(evaluation.vias[0], s.joint_speed_rad_s)
    if cycle.period_s <= 0.0:
        raise SimulationError(f"gait {gait.name!r} does not move: its cycle lasts 0 s")
    if s.settle_s + s.cycles * cycle.period_s > MAX_SIMULATED_S:
        raise SimulationError(
            f"{s.cycles} cycles of {cycle.period_s:.1f} s exceed {MAX_SIMULATED_S:.0f} s of "
            "simulated time; simulate fewer cycles"
        )
    mj = build_mujoco(
        robot,
        soft=not soil.rigid,
        timestep_s=s.timestep_s,
        friction=s.friction,
        contact_timeconst_s=s.contact_timeconst_s,
        servo_kp=s.servo_kp,
        servo_kv=s.servo_kv,
    )
    m = mj.model
    d = mujoco.MjData(m)
    p = robot.params
    q0 = cycle(0.0)
    start = model_at(robot, soil, q0[None], s.contact, s.bounce_model)
    base = base_poses(start.pitch_rad[0], p.body_radius_m, p.body_length_m)
    d.qpos[:] = mujoco_qpos(mj, robot.full_configuration(q0, base))
    grounds = _soil_patches(robot, soil, s, cycle) if mj.soft else None
    recorder = _Recorder(robot, mj, s, cycle)
    settle_steps = round(s.settle_s / s.timestep_s)
    play_steps = round(s.cycles * cycle.period_s / s.timestep_s)
    stride = max(round(1.0 / (s.record_rate_hz * s.timestep_s)), 1)
    velocity = np.zeros(6)
    for step in range(settle_steps + play_steps + 1):
        mujoco.mj_step1(m, d)
        t = (step - settle_steps) * s.timestep_s
        target = cycle(max(t, 0.0))
        d.ctrl[:] = _servo_targets(robot, mj, target)
        if grounds is not None:
            d.qfrc_applied[:] = 0.0
            for ground, geom in zip(grounds, mj.tip_geoms, strict=True):
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, geom, velocity, 0)
                tip = ground.force(d.geom_xpos[geom], d.geom_xmat[geom], velocity[3:], velocity[:3])
                mujoco.mj_applyFT(
                    m, d, tip.force_n, tip.torque_nm, d.geom_xpos[geom].copy(),
                    int(m.geom_bodyid[geom]), d.qfrc_applied,
                )  # fmt: skip
                recorder.soil_force(tip)
        record = t >= -1e-12 and (step - settle_steps) % stride == 0
        if record:
            recorder.record(d, t, target, grounds is not None)
        mujoco.mj_step2(m, d)
        if record and grounds is None:
            # The rigid contacts' forces are solved in mj_step2 (for the contacts of mj_step1).
            recorder.rigid_forces(d)
        if not np.all(np.isfinite(d.qpos)):
            raise SimulationError(f"the simulation diverged at t = {t:.4f} s")
        if d.qpos[2] < -FALLEN_M:
            raise SimulationError(
                f"the robot fell {-1000 * d.qpos[2]:.0f} mm through the ground at t = {t:.3f} s "
                "(contact settings too soft for its weight?)"
            )
        if progress is not None and step % 4000 == 0:
            progress(step / (settle_steps + play_steps))
    records = recorder.arrays()
    curves = model_at(robot, soil, cycle(records["time_s"]), s.contact, s.bounce_model)
    return Simulation(
        gait=gait,
        soil=soil,
        settings=s,
        period_s=cycle.period_s,
        time_s=records["time_s"],
        pitch_rad=records["pitch_rad"],
        base_qpos=records["base_qpos"],
        joints_rad=records["joints_rad"],
        target_rad=records["target_rad"],
        tip_contact=records["tip_contact"],
        tip_force_n=records["tip_force_n"],
        tip_depth_m=records["tip_depth_m"],
        arms_below=records["arms_below"],
        back_point_m=records["back_point_m"],
        model=curves,
        model_distance_m=float(evaluation.objectives["distance"][0]),
        mujoco_version=mujoco.__version__,
        wall_s=time.perf_counter() - start_wall,
    )


def _servo_targets(robot: Robot, mj: MujocoRobot, q_left: np.ndarray) -> np.ndarray:
    """Actuator targets (left arm, right arm) from the left arm's angles, mirrored by the robot."""
    full = robot.full_configuration(q_left)
    return np.array([full[idx_q] for idx_q, _ in mj.pin_to_qpos])


def _soil_patches(
    robot: Robot, soil: Soil, s: SimulationSettings, cycle: _JointCycle
) -> list[BekkerGround]:
    """One `BekkerGround` per fingertip, covering its contact path plus the body's travel."""
    p = robot.params
    q = cycle(np.linspace(0.0, cycle.period_s, 2001))
    path = robot.contact_point(q, True)
    reach = p.tip_diameter_m + p.tip_width_m + 0.02
    travel = 0.1 + 0.15 * s.cycles  # m the body may slide either way
    x_left = (float(path[:, 0].min()) - reach, float(path[:, 0].max()) + reach)
    y_range = (float(path[:, 1].min()) - reach - travel, float(path[:, 1].max()) + reach + travel)
    patches = []
    for x_range in (x_left, (-x_left[1], -x_left[0])):
        patches.append(
            BekkerGround(
                soil,
                p.tip_width_m,
                -p.body_radius_m,
                robot.tip_radius_m,
                0.5 * p.tip_width_m,
                (x_range[0] - 0.05, x_range[1] + 0.05),
                y_range,
                s.soil_cell_m,
                s.soil_rebound,
                s.soil_damping_s_m,
                s.soil_slip_speed_m_s,
            )
        )
    return patches


class _Recorder:
    """Collects the records of a run (see `Simulation`)."""

    def __init__(self, robot: Robot, mj: MujocoRobot, s: SimulationSettings, cycle: Any) -> None:
        self.robot, self.mj = robot, mj
        p = robot.params
        self.back = np.array([0.0, -p.body_length_m, -p.body_radius_m])
        self.rows: dict[str, list[Any]] = {name: [] for name in _RECORDED}
        self.soil_forces: list[Any] = []
        self.qpos_address = [address for _, address in mj.pin_to_qpos]

    def soil_force(self, tip: Any) -> None:
        self.soil_forces.append(tip)
        if len(self.soil_forces) > 2:
            del self.soil_forces[0]

    def record(self, d: Any, t: float, target: np.ndarray, soft: bool) -> None:
        mj, rows = self.mj, self.rows
        rotation = d.xmat[mj.body_id].reshape(3, 3)
        rows["time_s"].append(t)
        rows["pitch_rad"].append(math.atan2(rotation[2, 1], rotation[1, 1]))
        rows["base_qpos"].append(d.qpos[:7].copy())
        rows["joints_rad"].append(d.qpos[self.qpos_address].copy())
        rows["target_rad"].append(target.copy())
        rows["back_point_m"].append(d.xpos[mj.body_id] + rotation @ self.back)
        depth = [self._depth(d, g) for g in mj.tip_geoms]
        rows["tip_depth_m"].append(depth)
        rows["arms_below"].append(any(self._depth(d, g) > 0.0 for g in mj.arm_geoms))
        if soft:
            forces = [float(tip.force_n[2]) for tip in self.soil_forces]
            touching = [z > 0.0 for z in depth]  # in the soil (the model's alpha)
        else:
            forces = [math.nan, math.nan]  # set by `rigid_forces` once mj_step2 has solved them
            touching = [z > -RIGID_TOUCH_M for z in depth]
        rows["tip_force_n"].append(forces)
        rows["tip_contact"].append(touching)

    def rigid_forces(self, d: Any) -> None:
        """Set the last record's tip forces from the contact forces mj_step2 has just solved."""
        self.rows["tip_force_n"][-1] = self._rigid_forces(d)

    def _depth(self, d: Any, geom: int) -> float:
        """How far the lowest point of a cylinder geom reaches below the ground surface, m."""
        m = self.mj.model
        axis_z = d.geom_xmat[geom][8]  # z component of the cylinder's axis (its local z)
        radius, half = m.geom_size[geom][0], m.geom_size[geom][1]
        lowest = d.geom_xpos[geom][2] - half * abs(axis_z)
        lowest -= radius * math.sqrt(max(1.0 - axis_z * axis_z, 0.0))
        return self.mj.ground_z_m - lowest

    def _rigid_forces(self, d: Any) -> list[float]:
        """Vertical ground force on each fingertip from MuJoCo's contacts, N."""
        import mujoco

        forces = [0.0, 0.0]
        wrench = np.zeros(6)
        for i in range(d.ncon):
            geoms = tuple(d.contact.geom[i])
            for side, tip in enumerate(self.mj.tip_geoms):
                if tip in geoms:
                    mujoco.mj_contactForce(self.mj.model, d, i, wrench)
                    normal_z = d.contact.frame[i][2]  # the normal points from geom 0 to geom 1
                    sign = 1.0 if geoms[1] == tip else -1.0
                    forces[side] += sign * wrench[0] * normal_z
        return forces

    def arrays(self) -> dict[str, np.ndarray]:
        out = {name: np.asarray(values) for name, values in self.rows.items()}
        out["tip_contact"] = out["tip_contact"].astype(bool)
        out["arms_below"] = out["arms_below"].astype(bool)
        return out


_RECORDED = (
    "time_s",
    "pitch_rad",
    "base_qpos",
    "joints_rad",
    "target_rad",
    "tip_contact",
    "tip_force_n",
    "tip_depth_m",
    "arms_below",
    "back_point_m",
)


def settings_dict(settings: SimulationSettings) -> dict[str, Any]:
    """The settings as a JSON-ready mapping."""
    return asdict(settings)
