"""TerminatorBot in MuJoCo, read by MuJoCo's own URDF parser from the URDF the robot was built from.

MuJoCo reads the same URDF as Pinocchio (masses, inertias, joint placements and axes, collision
cylinders), so its mass and centre of mass are an independent check of the robot layer
(`tests/test_physics.py` holds them equal to 1e-12). The compiler options that make it the same
robot: ``fusestatic="false"`` (with MuJoCo's default the root link is merged into the world and
the model weighs 0.19 kg instead of 0.74), ``discardvisual="true"`` (collision shapes only),
``balanceinertia="false"`` and ``inertiafromgeom="false"`` (the URDF's inertias as written).

The root link gets a free joint; the ground is a plane at z = -r (the body resting on it, the
paper's frame). Robot geoms collide with the ground only, never with each other (contype 1,
conaffinity 0; the plane 0, 1): the culling agents keep gaits free of self-collision. On soil
(`soft=True`) only the body cylinder keeps MuJoCo's rigid contact with the plane (the model's
assumption that the body does not sink); the fingertips get the Bekker force of
`gaitbounce.physics.ground` and the other arm links pass through the ground (the simulation
reports when they reach below it). Each arm joint is driven by a position servo
(torque = kp (target - q) - kv dq/dt).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gaitbounce.errors import RobotModelError
from gaitbounce.model.urdf import ARM_JOINTS, ROOT_LINK, SIDES

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = ["COMPILER", "MujocoRobot", "build_mujoco", "mujoco_qpos"]

COMPILER = {
    "fusestatic": "false",
    "discardvisual": "true",
    "balanceinertia": "false",
    "inertiafromgeom": "false",
    "angle": "radian",
}
"""MuJoCo compiler options for the URDF (see the module docstring)."""

FREE_JOINT = "root"
GROUND = "ground"


@dataclass(frozen=True)
class MujocoRobot:
    """A compiled MuJoCo model of the robot and the indices the simulation needs.

    Attributes:
        model: the `mujoco.MjModel`.
        soft: the fingertips meet Bekker soil (True) or MuJoCo's rigid ground (False).
        ground_z_m: height of the ground plane, -r, m.
        body_id: the root link's body id.
        tip_geoms: (left, right) fingertip cylinder geom ids.
        arm_geoms: the other arm links' cylinder geom ids (upper arms, forearms).
        ground_geom: the plane's geom id.
        actuated_joints: joint names in actuator order (left arm, then right arm).
        pin_to_qpos: (Pinocchio idx_q, MuJoCo qpos address) of every arm joint.

    """

    model: Any
    soft: bool
    ground_z_m: float
    body_id: int
    tip_geoms: tuple[int, int]
    arm_geoms: tuple[int, ...]
    ground_geom: int
    actuated_joints: tuple[str, ...]
    pin_to_qpos: tuple[tuple[int, int], ...]


def urdf_for_mujoco(robot: Robot) -> str:
    """The robot's URDF with a `<mujoco><compiler .../></mujoco>` element carrying `COMPILER`."""
    text = robot.urdf_text
    if text is None:
        raise RobotModelError("the robot has no URDF text to build a MuJoCo model from")
    if isinstance(text, bytes):
        text = text.decode("utf-8")
    root = ET.fromstring(text)  # already checked by gaitbounce.model.urdf (no DTD, bounded)
    for old in root.findall("mujoco"):
        root.remove(old)
    options = dict(COMPILER)
    if robot.urdf_dir is not None:
        options["meshdir"] = str(robot.urdf_dir)
    element = ET.Element("mujoco")
    ET.SubElement(element, "compiler", options)
    root.insert(0, element)
    return ET.tostring(root, encoding="unicode")


def build_mujoco(
    robot: Robot,
    *,
    soft: bool,
    timestep_s: float,
    friction: float,
    contact_timeconst_s: float,
    servo_kp: float,
    servo_kv: float,
) -> MujocoRobot:
    """Compile the robot into MuJoCo on its ground (see the module docstring).

    Args:
        robot: the robot (its `urdf_text`).
        soft: Bekker soil under the fingertips instead of rigid ground.
        timestep_s: integration step, s (implicit-fast integrator).
        friction: Coulomb friction coefficient of every rigid contact (MuJoCo's tangential
            friction; torsional and rolling friction kept small).
        contact_timeconst_s: time constant of the rigid contacts, s (solref, damping ratio 1).
        servo_kp: servo stiffness, N m/rad.
        servo_kv: servo damping, N m s/rad.

    Raises:
        RobotModelError: MuJoCo cannot read the URDF or lacks a link or joint the robot has.

    """
    import mujoco

    try:
        spec = mujoco.MjSpec.from_string(urdf_for_mujoco(robot))
    except ValueError as err:
        raise RobotModelError(f"MuJoCo cannot read the URDF: {err}") from err
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -robot.params.gravity_m_s2]
    body = spec.body(ROOT_LINK)
    if body is None:
        raise RobotModelError(f"MuJoCo's model has no body {ROOT_LINK!r}")
    body.add_freejoint(name=FREE_JOINT)
    ground_z = -robot.params.body_radius_m
    solref = [contact_timeconst_s, 1.0]
    surface_friction = [friction, 0.005, 0.0001]
    plane = spec.worldbody.add_geom(
        name=GROUND, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.01], pos=[0, 0, ground_z]
    )
    plane.contype, plane.conaffinity = 0, 1
    plane.solref, plane.friction = solref, surface_friction
    tips = {f"{side}_fingertip_link" for side in SIDES}
    for geom in spec.geoms:
        if geom.name == GROUND:
            continue
        owner = geom.parent.name
        rigid = not soft or owner == ROOT_LINK
        # contype 2 never meets the plane's conaffinity 1; a geom with contype = conaffinity = 0
        # would count as visual and be discarded by the compiler (discardvisual).
        geom.contype, geom.conaffinity = (1 if rigid else 2), 0
        geom.solref, geom.friction = solref, surface_friction
        if owner in tips:
            geom.name = f"{owner}_cylinder"
    joints = tuple(f"{side}_{name}" for side in SIDES for name in ARM_JOINTS)
    for name in joints:
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=servo_kp, kv=servo_kv)
    try:
        model = spec.compile()
    except ValueError as err:
        raise RobotModelError(f"MuJoCo cannot compile the robot: {err}") from err
    return MujocoRobot(
        model=model,
        soft=soft,
        ground_z_m=ground_z,
        body_id=model.body(ROOT_LINK).id,
        tip_geoms=tuple(model.geom(f"{side}_fingertip_link_cylinder").id for side in SIDES),
        arm_geoms=_arm_geoms(model, tips),
        ground_geom=model.geom(GROUND).id,
        actuated_joints=joints,
        pin_to_qpos=_joint_map(robot, model),
    )


def _arm_geoms(model: Any, tips: set[str]) -> tuple[int, ...]:
    """Cylinder geoms of the arm links other than the fingertips."""
    import mujoco

    found = []
    for g in range(model.ngeom):
        owner = model.body(model.geom_bodyid[g]).name
        kind = model.geom_type[g]
        if owner not in tips and owner != ROOT_LINK and kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            found.append(g)
    return tuple(found)


def _joint_map(robot: Robot, model: Any) -> tuple[tuple[int, int], ...]:
    """(Pinocchio idx_q, MuJoCo qpos address) of each arm joint, matched by name."""
    pairs = []
    for side in SIDES:
        for name in ARM_JOINTS:
            joint = f"{side}_{name}"
            idx_q = robot.model.joints[robot.model.getJointId(joint)].idx_q
            try:
                address = int(model.jnt_qposadr[model.joint(joint).id])
            except KeyError as err:
                raise RobotModelError(f"MuJoCo's model has no joint {joint!r}") from err
            pairs.append((idx_q, address))
    return tuple(pairs)


def mujoco_qpos(mj: MujocoRobot, configuration: np.ndarray) -> np.ndarray:
    """MuJoCo qpos from a Pinocchio configuration (free flyer [x y z qx qy qz qw], then joints).

    MuJoCo's free joint is [x y z qw qx qy qz]; arm joints are matched by name.
    """
    q = np.asarray(configuration, dtype=float)
    qpos = np.zeros(mj.model.nq)
    qpos[:3] = q[:3]
    qpos[3] = q[6]
    qpos[4:7] = q[3:6]
    for idx_q, address in mj.pin_to_qpos:
        qpos[address] = q[idx_q]
    return qpos
