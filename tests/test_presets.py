"""Tests for the presets on the shipped robot (unchanged) and on modified robots (scaled)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.errors import GaitError
from gaitbounce.model.gait import Gait
from gaitbounce.model.presets import PRESETS, preset_waypoints
from gaitbounce.model.robot import Robot

# The genomes `Gait.preset` designed before the presets were scaled to the robot (commit 5547036):
# the shipped robot's presets must stay exactly these.
SHIPPED = {
    "swimming": [77, 8, 77, -23, -14, -4, -15, -27, -24, 2, 4, 25, 2, -5, 14, 2, -11, 6, 32, 34]
    + [35, 0, 23, -16, 0, -4, -36],
    "probe": [77, 13, 97, -12, -7, -6, -10, -10, -9, -8, -11, -13, -6, -14, -18, 6, 14, 18, 8]
    + [11, 13, 10, 10, 9, 12, 7, 6],
}

# Modified robots written by scripts/make_urdf.py: (dimension changes, arm reach m).
VARIANTS = {
    "long_forearm": ({"forearm_length": 0.090}, 0.150),
    "short_forearm": ({"forearm_length": 0.050}, 0.110),
    "long_upper_arm": ({"upper_arm_length": 0.080}, 0.150),
    "wide_body": ({"body_radius": 0.045, "body_length": 0.25}, 0.130),
}


def _write_robot(urdf_maker, folder: Path, name: str, changes: dict) -> Path:
    dims = dict(urdf_maker.DIMENSIONS)
    dims.update(changes)
    path = folder / f"{name}.urdf"
    path.write_text(urdf_maker.urdf_text(dims))
    path.with_suffix(".srdf").write_text(urdf_maker.srdf_text())
    return path


@pytest.fixture(scope="module")
def variant_robots(urdf_maker, tmp_path_factory):
    folder = tmp_path_factory.mktemp("robots")
    return {
        name: (Robot.from_urdf(_write_robot(urdf_maker, folder, name, changes)), reach)
        for name, (changes, reach) in VARIANTS.items()
    }


@pytest.mark.parametrize("name", ["swimming", "probe"])
def test_the_shipped_robots_presets_are_the_genomes_designed_before_scaling(robot, name):
    assert Gait.preset(name, robot).genome.tolist() == SHIPPED[name]
    np.testing.assert_array_equal(preset_waypoints(name, robot), np.asarray(PRESETS[name]))


@pytest.mark.parametrize("name", ["swimming", "probe"])
def test_ik_from_the_old_fixed_seed_designs_the_same_shipped_presets(robot, name):
    """The IK of `PRESETS` as it was run before (one seed, 50, -40, 60 deg) gives the same vias."""
    waypoints = np.asarray(PRESETS[name])
    target = waypoints
    q, ok, _ = robot.inverse_kinematics_batch(target, np.radians([50.0, -40.0, 60.0]))
    for _ in range(12):
        target = waypoints + robot.fingertip_position(q) - robot.contact_point(q)
        q, ok, _ = robot.inverse_kinematics_batch(target, q)
    assert ok.all()
    expected = np.round(np.degrees(q)).astype(int)
    np.testing.assert_array_equal(Gait.preset(name, robot).vias_deg, expected)


def test_the_reference_frame_is_the_shipped_robot(robot):
    """On the shipped robot the waypoints are the drawn ones: shoulder, ground, back, reach."""
    p = robot.params
    swim = np.asarray(PRESETS["swimming"])
    assert swim[0].tolist() == pytest.approx([-0.085, 0.060, -0.025])  # forward in the air
    assert swim[2].tolist() == pytest.approx([-0.085, 0.035, -0.095])  # bottom
    assert p.upper_arm_length_m + p.forearm_length_m == pytest.approx(0.130)
    # The pull-back ends on the line through the back contact point and the bottom waypoint:
    # z = -0.095 + (-0.035 - 0.035) * (-0.095 + 0.0375) / (0.035 + 0.2032) = -0.078102 m.
    assert swim[5].tolist() == pytest.approx([-0.085, -0.035, -0.0781024], abs=1e-7)
    assert (p.body_radius_m, p.body_length_m) == (0.0375, 0.2032)
    assert p.shoulder_position_m[:2] == (-0.020, -0.025)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_swimming_scales_to_a_modified_robot(variant_robots, variant):
    """Air heights, depth and stroke scale by the reach ratio; the tip lands where drawn."""
    robot, reach = variant_robots[variant]
    s = reach / 0.130
    p = robot.params
    ground = -p.body_radius_m
    sx, sy, _ = p.shoulder_position_m
    gait = Gait.preset("swimming", robot)
    gait.check_limits(robot)
    tip = robot.contact_point(gait.vias_rad)
    # Whole-degree rounding moves the tip by at most ~1 deg x reach = 2.6 mm.
    tol = np.radians(1.0) * reach
    expected_front = [sx + s * (-0.085 + 0.020), sy + s * (0.060 + 0.025), ground + s * 0.0125]
    np.testing.assert_allclose(tip[0], expected_front, atol=tol)
    assert tip[2, 2] == pytest.approx(ground - s * 0.0575, abs=tol)  # 57.5 mm x s deep
    assert tip[2, 1] - tip[5, 1] == pytest.approx(s * 0.070, abs=2 * tol)  # pulled back 70 mm x s
    # The end of the pull-back on the line through the back contact point (y = -l, z = -r).
    slope = (tip[2, 2] - ground) / (tip[2, 1] + p.body_length_m)
    assert tip[5, 2] == pytest.approx(tip[2, 2] + slope * (tip[5, 1] - tip[2, 1]), abs=2 * tol)
    assert tip[0, 2] > ground and tip[6, 2] > ground  # in the air ahead and behind


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_probe_goes_straight_down_a_scaled_depth_on_a_modified_robot(variant_robots, variant):
    robot, reach = variant_robots[variant]
    s = reach / 0.130
    ground = -robot.params.body_radius_m
    tip = robot.contact_point(Gait.preset("probe", robot).vias_rad)
    tol = np.radians(1.0) * reach
    assert tip[0, 2] == pytest.approx(ground + s * 0.0125, abs=tol)
    assert tip[4, 2] == pytest.approx(ground - s * 0.0525, abs=tol)
    np.testing.assert_allclose(tip[1:4], tip[7:4:-1], atol=1e-12)  # back up the same path
    np.testing.assert_allclose(tip[0], tip[8], atol=1e-12)
    assert np.ptp(tip[:, 1]) < tol  # straight down: y stays put


def test_a_robot_whose_arm_cannot_reach_gets_a_message_naming_the_waypoint(tmp_path):
    """An elbow limited to 1 rad cannot fold to the 129 deg the swimming stroke's end needs."""
    text = (Path(__file__).resolve().parents[1] / "urdf" / "terminatorbot.urdf").read_text()
    assert text.count('upper="2.617994"') == 2  # both elbows
    path = tmp_path / "stiff_elbow.urdf"
    path.write_text(text.replace('upper="2.617994"', 'upper="1.000000"'))
    stiff = Robot.from_urdf(path)
    with pytest.raises(GaitError) as err:
        Gait.preset("swimming", stiff)
    message = str(err.value)
    assert "preset 'swimming' does not fit this robot: waypoint 5 (pulling back (end)" in message
    assert "arm reach 130 mm, presets scaled x1.000" in message
    assert "\n" not in message


def _cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gaitbounce", *argv], capture_output=True, text=True, timeout=120
    )


def test_cli_evaluates_swimming_on_a_long_forearm_and_explains_a_stiff_elbow(urdf_maker, tmp_path):
    long_forearm = _write_robot(urdf_maker, tmp_path, "long_forearm", {"forearm_length": 0.09})
    done = _cli("evaluate", "swimming", "--urdf", str(long_forearm))
    assert done.returncode == 0, done.stderr
    line = next(x for x in done.stdout.splitlines() if x.startswith("distance (Eq. 6)"))
    # 77.7 mm on the shipped robot; the stroke scaled by 150/130 moves the body further.
    assert 80.0 < float(line.split()[3]) < 100.0
    text = (Path(__file__).resolve().parents[1] / "urdf" / "terminatorbot.urdf").read_text()
    stiff = tmp_path / "stiff.urdf"
    stiff.write_text(text.replace('upper="2.617994"', 'upper="1.000000"'))
    done = _cli("evaluate", "probe", "--urdf", str(stiff))
    assert done.returncode == 1
    assert done.stderr.startswith("error: preset 'probe' does not fit this robot: waypoint 0")
    assert done.stderr.count("\n") == 1


def test_evaluate_warns_when_a_scaled_preset_folds_an_elbow_across_the_mid_plane(
    robot, variant_robots
):
    """Long forearm: the raised probe's elbow crosses x = 0, so the two arms meet there."""
    from gaitbounce.commands import pose_warning

    long_forearm, _ = variant_robots["long_forearm"]
    gait = Gait.preset("probe", long_forearm)
    elbow_x = long_forearm.elbow_position(gait.vias_rad)[:, 0]
    assert elbow_x[0] > -0.006  # within the upper arm's 6 mm radius of the mid-plane
    warning = pose_warning(long_forearm, gait)
    assert warning is not None and warning.startswith("warning: via pose(s) 0, 1, 7, 8 of 'probe'")
    assert pose_warning(robot, Gait.preset("probe", robot)) is None
    assert pose_warning(robot, Gait.preset("swimming", robot)) is None
