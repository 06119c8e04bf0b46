import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from gaitbounce.errors import GaitbounceError, RobotModelError, UnreachableTargetError
from gaitbounce.model.robot import Robot

from .conftest import ROOT

URDF = ROOT / "urdf" / "terminatorbot.urdf"
L = 0.2032
R = 0.0375
SHOULDER = np.array([-0.020, -0.025, 0.0])
UPPER, FORE = 0.060, 0.070
# (mass kg, distance of its centre along a straight arm from the shoulder, m) from the URDF
ARM_PARTS = [(0.010, 0.0), (0.040, UPPER / 2), (0.030, UPPER + FORE / 2), (0.015, UPPER + FORE)]
BODY_MASS = 0.55
G = 9.81


def random_q(robot, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.array(robot.params.joint_lower_rad), np.array(robot.params.joint_upper_rad)
    return rng.uniform(lo, hi, size=(n, 3))


def pin_points(robot, q):
    """Reference: Pinocchio's frames and centre of mass for one symmetric configuration."""
    model, data = robot.model, robot.model.createData()
    full = robot.full_configuration(q)
    pin.forwardKinematics(model, data, full)
    pin.updateFramePlacements(model, data)
    com = pin.centerOfMass(model, data, full).copy()
    frame = {
        name: data.oMf[model.getFrameId(name)].translation.copy()
        for name in ("left_fingertip", "left_elbow", "right_fingertip", "right_elbow")
    }
    return frame, com


# ---------------------------------------------------------------- model sanity
def test_model_has_a_free_root_and_six_revolute_arm_joints(robot):
    names = list(robot.model.names)
    assert names[1] == "root_joint"
    arm = [n for n in names if n.endswith(("shoulder_roll", "shoulder_pitch", "elbow_flex"))]
    assert len(arm) == 6
    assert robot.model.nq == 7 + 6


def test_total_mass_equals_the_sum_of_the_urdf_masses(robot):
    masses = [float(m.get("value")) for m in ET.parse(URDF).getroot().iter("mass")]
    assert robot.params.total_mass_kg == pytest.approx(sum(masses), abs=1e-12)
    assert robot.params.total_mass_kg == pytest.approx(0.74, abs=1e-12)
    assert robot.params.body_mass_kg == pytest.approx(BODY_MASS)
    # Pinocchio's own centre-of-mass mass counts the body too (free-flyer root).
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, pin.neutral(robot.model))
    assert data.mass[0] == pytest.approx(0.74, abs=1e-12)


def test_no_link_has_a_placeholder_inertia(robot):
    for inertia in robot.model.inertias[1:]:
        assert inertia.mass != pytest.approx(1.0)
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert np.all(eig > 0), "inertia must be positive definite"
        assert np.all(eig < 1e-2), "a 0.74 kg robot has no 1e-2 kg m^2 link"
        a, b, c = eig
        assert a + b >= c - 1e-15, "triangle inequality of principal moments"


def test_body_inertia_matches_a_solid_cylinder_along_y(robot):
    body = robot.model.inertias[1]
    axial = 0.5 * BODY_MASS * R**2
    transverse = BODY_MASS * (3 * R**2 + L**2) / 12
    np.testing.assert_allclose(np.diag(body.inertia), [transverse, axial, transverse], rtol=1e-6)
    np.testing.assert_allclose(body.lever, [0, -L / 2, 0], atol=1e-12)


def test_derived_parameters_come_from_the_urdf(robot):
    p = robot.params
    assert p.body_radius_m == pytest.approx(R)
    assert p.body_length_m == pytest.approx(L)
    assert p.tip_width_m == pytest.approx(0.020)
    assert p.tip_diameter_m == pytest.approx(0.025)
    assert p.upper_arm_length_m == pytest.approx(UPPER)
    assert p.forearm_length_m == pytest.approx(FORE)
    np.testing.assert_allclose(p.shoulder_position_m, SHOULDER, atol=1e-12)
    assert math.degrees(p.joint_upper_rad[2]) == pytest.approx(150.0, abs=1e-3)


def test_neutral_centre_of_mass_matches_the_hand_sum(robot):
    # q = 0: both arms point straight forward from the shoulders along +y.
    moment_y = BODY_MASS * (-L / 2) + 2 * sum(m * (SHOULDER[1] + d) for m, d in ARM_PARTS)
    expected = np.array([0.0, moment_y / 0.74, 0.0])
    np.testing.assert_allclose(robot.center_of_mass(np.zeros(3)), expected, atol=1e-12)
    np.testing.assert_allclose(robot.params.neutral_com_m, expected, atol=1e-12)
    assert expected[1] == pytest.approx(-0.0657162, abs=1e-7)


def test_neutral_fingertip_is_a_straight_arm_ahead_of_the_shoulder(robot):
    tip = robot.fingertip_position(np.zeros(3))
    np.testing.assert_allclose(tip, SHOULDER + [0, UPPER + FORE, 0], atol=1e-12)
    elbow = robot.elbow_position(np.zeros(3))
    np.testing.assert_allclose(elbow, SHOULDER + [0, UPPER, 0], atol=1e-12)


def test_joint_signs_lift_with_pitch_and_flex_the_forearm_down(robot):
    up = robot.fingertip_position(np.radians([0.0, 30.0, 0.0]))
    assert up[2] == pytest.approx((UPPER + FORE) * math.sin(math.radians(30)), abs=1e-12)
    flexed = robot.fingertip_position(np.radians([0.0, 0.0, 90.0]))
    np.testing.assert_allclose(flexed, SHOULDER + [0, UPPER, -FORE], atol=1e-12)
    # Roll about +y for the left arm turns a downward-pointing arm outward (x more negative).
    rolled = robot.fingertip_position(np.radians([30.0, -90.0, 0.0]))
    assert rolled[0] == pytest.approx(SHOULDER[0] - (UPPER + FORE) * 0.5, abs=1e-12)


# ---------------------------------------------------------------- Pinocchio agreement
def test_batched_kinematics_agree_with_pinocchio_on_random_configurations(robot):
    q = random_q(robot, 1000, seed=1)
    kin = robot.kinematics(q)
    worst = 0.0
    for i in range(len(q)):
        frame, com = pin_points(robot, q[i])
        worst = max(
            worst,
            np.abs(kin.fingertip[i] - frame["left_fingertip"]).max(),
            np.abs(kin.elbow[i] - frame["left_elbow"]).max(),
            np.abs(kin.center_of_mass[i] - com).max(),
        )
    assert worst < 1e-9


def test_right_arm_mirrors_the_left_in_pinocchio(robot):
    for q in random_q(robot, 50, seed=2):
        frame, com = pin_points(robot, q)
        mirrored = frame["left_fingertip"] * [-1, 1, 1]
        np.testing.assert_allclose(frame["right_fingertip"], mirrored, atol=1e-12)
        np.testing.assert_allclose(
            frame["right_elbow"], frame["left_elbow"] * [-1, 1, 1], atol=1e-12
        )
        assert com[0] == pytest.approx(0.0, abs=1e-12)


def test_batched_kinematics_keep_the_leading_shape(robot):
    q = random_q(robot, 24, seed=3).reshape(2, 3, 4, 3)
    kin = robot.kinematics(q)
    assert kin.fingertip.shape == (2, 3, 4, 3)
    np.testing.assert_allclose(
        kin.fingertip.reshape(-1, 3), robot.fingertip_position(q.reshape(-1, 3)), atol=0
    )


def test_fingertip_jacobian_matches_pinocchio_frame_jacobian(robot):
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId("left_fingertip")
    cols = [
        model.joints[model.getJointId(f"left_{n}")].idx_v
        for n in ("shoulder_roll", "shoulder_pitch", "elbow_flex")
    ]
    q = random_q(robot, 100, seed=4)
    ours = robot.fingertip_jacobian(q)
    for i in range(len(q)):
        full = robot.full_configuration(q[i])
        jac = pin.computeFrameJacobian(model, data, full, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(ours[i], jac[:3, cols], atol=1e-12)


def test_fingertip_jacobian_matches_central_differences(robot):
    q = random_q(robot, 200, seed=5)
    h = 1e-6
    jac = robot.fingertip_jacobian(q)
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = h
        fd = (robot.fingertip_position(q + dq) - robot.fingertip_position(q - dq)) / (2 * h)
        np.testing.assert_allclose(jac[..., k], fd, atol=1e-8)


def test_centre_of_mass_motion_matches_pinocchio_com_jacobian(robot):
    model, data = robot.model, robot.model.createData()
    cols = [
        model.joints[model.getJointId(f"{s}_{n}")].idx_v
        for s in ("left", "right")
        for n in ("shoulder_roll", "shoulder_pitch", "elbow_flex")
    ]
    h = 1e-6
    for q in random_q(robot, 30, seed=6):
        full = robot.full_configuration(q)
        jcom = pin.jacobianCenterOfMass(model, data, full)
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = h
            fd = (robot.center_of_mass(q + dq) - robot.center_of_mass(q - dq)) / (2 * h)
            # Symmetric motion moves left and right joint k together.
            np.testing.assert_allclose(fd, jcom[:, cols[k]] + jcom[:, cols[k + 3]], atol=1e-8)


# ---------------------------------------------------------------- independent cross-check
def test_yourdfpy_validates_and_agrees_on_the_fingertip_transform(robot):
    urdf = yourdfpy.URDF.load(str(URDF), build_scene_graph=True, load_meshes=False)
    assert urdf.validate()
    q = random_q(robot, 1000, seed=7)
    ours = robot.fingertip_position(q)
    names = ("shoulder_roll", "shoulder_pitch", "elbow_flex")
    worst = 0.0
    for i in range(len(q)):
        cfg = {f"{side}_{n}": q[i, k] for side in ("left", "right") for k, n in enumerate(names)}
        urdf.update_cfg(cfg)
        left = urdf.get_transform("left_fingertip", "body")[:3, 3]
        right = urdf.get_transform("right_fingertip", "body")[:3, 3]
        worst = max(worst, np.abs(left - ours[i]).max(), np.abs(right - ours[i] * [-1, 1, 1]).max())
    assert worst < 1e-9


# ---------------------------------------------------------------- URDF-driven
def test_a_scaled_urdf_changes_the_parameters_and_the_kinematics(urdf_maker, tmp_path):
    dims = dict(urdf_maker.DIMENSIONS)
    dims.update(body_radius=0.045, body_length=0.25, forearm_length=0.09, tip_diameter=0.030)
    path = tmp_path / "bigger.urdf"
    path.write_text(urdf_maker.urdf_text(dims))
    big = Robot.from_urdf(path)
    assert big.params.body_radius_m == pytest.approx(0.045)
    assert big.params.body_length_m == pytest.approx(0.25)
    assert big.params.tip_diameter_m == pytest.approx(0.030)
    assert big.params.forearm_length_m == pytest.approx(0.09)
    tip = big.fingertip_position(np.radians([0.0, 0.0, 90.0]))
    np.testing.assert_allclose(tip, SHOULDER + [0, UPPER, -0.09], atol=1e-12)
    frame, com = pin_points(big, np.array([0.3, -0.4, 0.5]))
    np.testing.assert_allclose(big.fingertip_position([0.3, -0.4, 0.5]), frame["left_fingertip"])
    np.testing.assert_allclose(big.center_of_mass([0.3, -0.4, 0.5]), com, atol=1e-12)


def test_the_shipped_urdf_is_what_the_generator_writes(urdf_maker, shipped_urdf_text):
    assert urdf_maker.urdf_text(urdf_maker.DIMENSIONS) == shipped_urdf_text


# ---------------------------------------------------------------- tip-shape contact
def test_contact_point_is_the_lowest_point_of_the_placed_fingertip_cylinder(robot):
    """Brute force: 200 x 64 points on each cap rim of the cylinder Pinocchio places."""
    geom = robot.collision_model
    geom_data, data = geom.createData(), robot.model.createData()
    cylinder = geom.getGeometryId("left_fingertip_link_0")
    shape = geom.geometryObjects[cylinder].geometry
    assert robot.tip_radius_m == shape.radius == 0.5 * robot.params.tip_diameter_m
    q = random_q(robot, 200, seed=21)
    found = robot.contact_point(q)
    angles = np.linspace(0.0, 2.0 * np.pi, 4096, endpoint=False)
    rim = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1) * shape.radius
    for k in range(len(q)):
        pin.forwardKinematics(robot.model, data, robot.full_configuration(q[k]))
        pin.updateGeometryPlacements(robot.model, data, geom, geom_data)
        placed = geom_data.oMg[cylinder]
        points = np.vstack([rim + [0, 0, side * shape.halfLength] for side in (-1, 1)])
        world = points @ placed.rotation.T + placed.translation
        lowest = world[np.argmin(world[:, 2])]
        assert found[k, 2] == pytest.approx(lowest[2], abs=1e-8)  # sampling error ~ rho dphi^2
        if abs(placed.rotation[2, 2]) < 0.99:  # a unique lowest point (not a disc face)
            np.testing.assert_allclose(found[k], lowest, atol=2e-5)
    # The point form is the fingertip frame.
    np.testing.assert_array_equal(robot.contact_point(q, shape=False), robot.fingertip_position(q))


# ---------------------------------------------------------------- Eq. 2 load
def test_fingertip_load_of_a_straight_arm_pressed_down_matches_the_moment_balance(robot):
    # Straight arm pitched down until the tip is 2.5 mm below the resting ground.
    depth = 0.0025
    theta = math.asin((R + depth) / (UPPER + FORE))
    q = np.array([0.0, -theta, 0.0])
    tip_y = SHOULDER[1] + (UPPER + FORE) * math.cos(theta)
    com_y = (
        BODY_MASS * (-L / 2)
        + 2 * sum(m * (SHOULDER[1] + d * math.cos(theta)) for m, d in ARM_PARTS)
    ) / 0.74
    expected = 0.5 * 0.74 * G * (com_y + L) / (tip_y + L)
    assert robot.fingertip_load(q, shape=False) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(1.6435, abs=1e-4)  # worked by hand: 3.6297 N * 0.1367 / 0.3019


def test_fingertip_load_is_zero_off_the_ground_and_at_most_half_the_weight(robot):
    assert robot.fingertip_load(np.zeros(3)) == 0.0  # tip at z = 0, above the ground
    q = random_q(robot, 5000, seed=8)
    load = robot.fingertip_load(q)
    assert np.all(load >= 0.0)
    assert np.all(load <= 0.5 * 0.74 * G + 1e-12)
    tips = robot.contact_point(q)  # the lowest point of the tip cylinder decides contact
    assert np.all(load[tips[:, 2] >= -R] == 0.0)
    assert np.all(load[tips[:, 2] < -R] > 0.0)


def test_a_tip_behind_the_back_contact_carries_half_the_weight(robot):
    tip = np.array([[-0.06, -L - 0.01, -0.04]])
    com = np.array([[0.0, -0.1, 0.0]])
    assert robot.load_from_points(tip, com)[0] == pytest.approx(0.5 * 0.74 * G)


# ---------------------------------------------------------------- inverse kinematics
def test_inverse_kinematics_reaches_ground_contact_targets(robot):
    rng = np.random.default_rng(9)
    targets = np.column_stack(
        [
            rng.uniform(-0.09, -0.04, 400),
            rng.uniform(0.0, 0.08, 400),
            rng.uniform(-0.045, -0.038, 400),
        ]
    )
    # keep targets inside the reach sphere (130 mm from the shoulder, 5 mm margin)
    targets = targets[np.linalg.norm(targets - SHOULDER, axis=1) < UPPER + FORE - 0.005][:200]
    assert len(targets) == 200
    q = robot.inverse_kinematics(targets)
    np.testing.assert_allclose(robot.fingertip_position(q), targets, atol=1e-6)
    assert np.all(robot.within_limits(q))
    for i in range(0, 200, 40):  # checked by Pinocchio too
        frame, _ = pin_points(robot, q[i])
        np.testing.assert_allclose(frame["left_fingertip"], targets[i], atol=1e-6)


def test_inverse_kinematics_recovers_poses_of_random_configurations(robot):
    q0 = random_q(robot, 500, seed=10) * 0.5
    targets = robot.fingertip_position(q0)
    _, ok, residual = robot.inverse_kinematics_batch(targets)
    assert ok.all()
    assert residual.max() < 1e-6


def test_inverse_kinematics_is_deterministic_and_honours_the_initial_guess(robot):
    target = np.array([-0.05, 0.05, -0.04])
    a = robot.inverse_kinematics(target)
    b = robot.inverse_kinematics(target)
    assert np.array_equal(a, b)
    guess = np.radians([20.0, 20.0, 70.0])
    c = robot.inverse_kinematics(target, q_init=guess)
    np.testing.assert_allclose(robot.fingertip_position(c), target, atol=1e-6)


def test_the_reach_ball_is_the_shoulder_and_the_arm_length_and_holds_every_tip(robot):
    centre, radius = robot.reach_ball()
    np.testing.assert_allclose(centre, SHOULDER, atol=1e-15)  # the URDF's shoulder
    assert radius == pytest.approx(UPPER + FORE, abs=1e-15)  # upper arm + forearm, 130 mm
    rng = np.random.default_rng(4)
    q = rng.uniform(-np.pi, np.pi, (20_000, 3))  # any angles, beyond the limits too
    tips = robot.fingertip_position(q)
    assert robot.within_reach(tips, tol_m=0.0).all()
    distance = np.linalg.norm(tips - SHOULDER, axis=1)
    assert distance.max() > 0.995 * radius  # a straight arm comes close: the bound is tight
    outward = (tips - SHOULDER) / distance[:, None]
    beyond = SHOULDER + outward * (radius + 2e-6)
    assert not robot.within_reach(beyond).any()  # 2 um past the ball, beyond IK's 1 um
    assert robot.within_reach(SHOULDER + outward[:5] * (radius + 0.5e-6)).all()


def test_targets_out_of_reach_never_come_out_of_ik_ok(robot):
    rng = np.random.default_rng(12)
    targets = rng.uniform([-0.25, -0.2, -0.1], [0.1, 0.25, 0.05], (600, 3))
    outside = ~robot.within_reach(targets)
    assert 100 < outside.sum() < 500
    _, ok, residual = robot.inverse_kinematics_batch(targets)
    assert not ok[outside].any()
    assert ok[~outside].any()
    # the closest approach is at least the distance past the ball
    past = np.linalg.norm(targets - SHOULDER, axis=1) - (UPPER + FORE)
    assert np.all(residual[outside] >= past[outside] - 1e-12)


def test_ik_solves_each_target_on_its_own(robot):
    """A subset's (q, ok, residual) are those of the whole batch, bit for bit (the reach
    check of `random_genomes` and the IK on workers rely on it)."""
    rng = np.random.default_rng(13)
    targets = rng.uniform([-0.16, -0.06, -0.047], [-0.06, 0.10, -0.041], (300, 3))
    whole = robot.inverse_kinematics_batch(targets)
    pick = rng.permutation(300)[:97]
    part = robot.inverse_kinematics_batch(targets[pick])
    for a, b in zip(whole, part, strict=True):
        assert np.array_equal(a[pick], b)
    assert 0.2 < whole[1].mean() < 1.0  # reachable and unreachable targets both


def test_an_out_of_reach_target_raises_with_the_closest_approach(robot):
    far = np.array(SHOULDER) + [0.0, 0.2, 0.0]  # 200 mm from the shoulder, arm is 130 mm
    with pytest.raises(UnreachableTargetError, match="out of reach") as info:
        robot.inverse_kinematics(far)
    assert float(np.min(info.value.residual_m)) == pytest.approx(0.2 - (UPPER + FORE), abs=1e-4)
    assert isinstance(info.value, GaitbounceError)


def test_a_non_finite_ik_target_raises_a_package_error(robot):
    with pytest.raises(UnreachableTargetError, match="finite"):
        robot.inverse_kinematics(np.array([np.nan, 0.0, 0.0]))


# ---------------------------------------------------------------- bad input
def _mutated(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def write(tmp_path, text, name="robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_missing_urdf_file_is_a_robot_model_error(tmp_path):
    with pytest.raises(RobotModelError, match="not found"):
        Robot.from_urdf(tmp_path / "nope.urdf")


def test_malformed_xml_is_a_robot_model_error(tmp_path, shipped_urdf_text):
    path = write(tmp_path, shipped_urdf_text[:-40])
    with pytest.raises(RobotModelError, match="malformed XML"):
        Robot.from_urdf(path)


def test_a_missing_arm_joint_is_named(tmp_path, shipped_urdf_text):
    text = shipped_urdf_text.replace('name="left_elbow_flex"', 'name="left_knee"')
    with pytest.raises(RobotModelError, match="left_elbow_flex"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_missing_fingertip_frame_is_named(tmp_path, shipped_urdf_text):
    text = shipped_urdf_text.replace('"right_fingertip"', '"right_finger"')
    with pytest.raises(RobotModelError, match="right_fingertip"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_wrong_joint_type_is_named(tmp_path, shipped_urdf_text):
    text = _mutated(
        shipped_urdf_text,
        '<joint name="left_shoulder_pitch" type="revolute">',
        '<joint name="left_shoulder_pitch" type="prismatic">',
    )
    with pytest.raises(RobotModelError, match="left_shoulder_pitch.*revolute"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_non_positive_mass_is_named(tmp_path, shipped_urdf_text):
    text = _mutated(shipped_urdf_text, '<mass value="0.03"/>', '<mass value="-0.03"/>')
    with pytest.raises(RobotModelError, match="non-positive mass"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_nan_mass_is_named(tmp_path, shipped_urdf_text):
    text = _mutated(shipped_urdf_text, '<mass value="0.55"/>', '<mass value="nan"/>')
    with pytest.raises(RobotModelError, match="not finite"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_wrong_root_link_is_named(tmp_path, shipped_urdf_text):
    text = shipped_urdf_text.replace('"body"', '"chassis"')
    with pytest.raises(RobotModelError, match="root link must be 'body'"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_body_not_along_y_is_rejected(tmp_path, urdf_maker, shipped_urdf_text):
    old = 'xyz="0 -0.1016 0" rpy="1.570796327 0 0"'
    assert shipped_urdf_text.count(old) == 2  # visual and collision
    text = shipped_urdf_text.replace(old, 'xyz="0 -0.1016 0" rpy="0 0 0"')
    with pytest.raises(RobotModelError, match="along y"):
        Robot.from_urdf(write(tmp_path, text))


def test_asymmetric_arms_are_rejected(tmp_path, shipped_urdf_text):
    text = _mutated(shipped_urdf_text, 'xyz="0.02 -0.025 0"', 'xyz="0.03 -0.025 0"')
    with pytest.raises(RobotModelError, match="mirror"):
        Robot.from_urdf(write(tmp_path, text))


def test_a_missing_srdf_is_named(tmp_path):
    with pytest.raises(RobotModelError, match="SRDF"):
        Robot.from_urdf(URDF, srdf_path=tmp_path / "none.srdf")


def test_srdf_removes_adjacent_and_hollow_body_pairs(robot):
    pairs = {
        tuple(
            sorted(
                (
                    robot.collision_model.geometryObjects[p.first].name,
                    robot.collision_model.geometryObjects[p.second].name,
                )
            )
        )
        for p in robot.collision_model.collisionPairs
    }
    assert ("body_0", "left_upper_arm_0") not in pairs
    assert ("left_forearm_0", "left_upper_arm_0") not in pairs
    assert ("body_0", "left_forearm_0") in pairs
    assert ("left_forearm_0", "right_forearm_0") in pairs
    assert len(pairs) == 15
