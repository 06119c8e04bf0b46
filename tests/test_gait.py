"""Tests for the gait encoding, initialisation, presets, JSON files and trajectories."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gaitbounce.errors import GaitError
from gaitbounce.model.gait import (
    DELTA_RANGE_DEG,
    GENOME_LENGTH,
    N_VIAS,
    START_REGION_M,
    Gait,
    decode_genomes,
    encode_vias,
    joint_limits_deg,
    random_genomes,
    resolve_gait,
)
from gaitbounce.model.trajectory import (
    sample_trajectory,
)


def _genome(start=(0, 0, 0), deltas=()):
    g = np.zeros(GENOME_LENGTH, dtype=np.int64)
    g[:3] = start
    for i, d in enumerate(deltas):
        g[3 + 3 * i : 6 + 3 * i] = d
    return g


# ------------------------------------------------------------------ encoding
def test_decode_of_encode_returns_the_original_genomes():
    rng = np.random.default_rng(3)
    genomes = rng.integers(-40, 41, size=(50, GENOME_LENGTH))
    vias_deg = np.rint(np.degrees(decode_genomes(genomes))).astype(int)
    np.testing.assert_array_equal(encode_vias(vias_deg), genomes)


def test_decode_gives_the_start_then_cumulative_sums_in_radians():
    g = _genome((10, -20, 30), [(5, 0, -5), (0, 0, 0), (1, 2, 3)])
    vias = decode_genomes(g)
    assert vias.shape == (1, N_VIAS + 1, 3)
    expected_deg = [[10, -20, 30], [15, -20, 25], [15, -20, 25], [16, -18, 28]]
    np.testing.assert_allclose(vias[0, :4], np.radians(expected_deg))
    np.testing.assert_allclose(vias[0, -1], np.radians([16, -18, 28]))


@pytest.mark.parametrize(
    "bad",
    [np.zeros(26, int), np.zeros((2, 28), int), np.full(27, 0.5), np.zeros(27, bool)],
    ids=["short", "long-rows", "fractional", "booleans"],
)
def test_decode_rejects_malformed_genomes(bad):
    with pytest.raises(GaitError):
        decode_genomes(bad)


# ------------------------------------------------------------------ initialisation
@pytest.fixture(scope="module")
def population(robot):
    return random_genomes(robot, 2000, np.random.default_rng(2024))


def test_random_genomes_are_integer_rows_of_27(population):
    assert population.shape == (2000, GENOME_LENGTH)
    assert population.dtype == np.int64


def test_random_deltas_lie_within_plus_minus_15_degrees(population):
    deltas = population[:, 3:]
    assert deltas.min() >= -DELTA_RANGE_DEG and deltas.max() <= DELTA_RANGE_DEG
    assert deltas.min() == -15 and deltas.max() == 15  # both ends of the range are drawn


def test_random_genomes_leave_some_vias_undefined_with_a_spread_number_of_defined_vias(
    population,
):
    defined = np.any(population[:, 3:].reshape(-1, N_VIAS, 3) != 0, axis=2)
    assert (~defined).any()
    counts = np.bincount(defined.sum(axis=1), minlength=N_VIAS + 1)
    assert counts[0] == 0  # uniform on 1..8
    # Each of 1..8 expected 250 times out of 2000 (binomial sd ~ 15).
    assert np.all(np.abs(counts[1:] - 250) < 80), counts
    # Any via position may be the defined one: each is defined in ~ (4.5 / 8) of the gaits.
    per_position = defined.mean(axis=0)
    np.testing.assert_allclose(per_position, 4.5 / 8, atol=0.05)


def test_random_starts_touch_the_ground_outside_the_body_within_limits(robot, population):
    start_deg = population[:, :3]
    lower, upper = joint_limits_deg(robot)
    assert np.all((start_deg >= lower) & (start_deg <= upper))
    tip = robot.fingertip_position(np.radians(start_deg.astype(float)))
    assert np.all(tip[:, 2] < -robot.params.body_radius_m)
    assert np.all(tip[:, 0] < -robot.params.body_radius_m)  # left arm, beside the body
    (x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi) = START_REGION_M
    slack = 0.003  # whole-degree rounding moves the tip by at most ~2 mm
    assert np.all((tip[:, 0] > x_lo - slack) & (tip[:, 0] < x_hi + slack))
    assert np.all((tip[:, 1] > y_lo - slack) & (tip[:, 1] < y_hi + slack))
    assert np.all((tip[:, 2] > z_lo - slack) & (tip[:, 2] < z_hi + slack))


def test_the_same_seed_gives_the_same_random_genomes(robot):
    a = random_genomes(robot, 20, np.random.default_rng(7))
    b = random_genomes(robot, 20, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)


def test_random_starts_pass_the_pose_check_when_one_is_given(robot):
    def elbow_below_70(q):
        return q[:, 2] < math.radians(70)

    genomes = random_genomes(robot, 100, np.random.default_rng(1), pose_is_free=elbow_below_70)
    assert np.all(genomes[:, 2] < 70)


def test_random_genomes_fail_clearly_when_no_start_survives(robot):
    with pytest.raises(GaitError, match="region"):
        random_genomes(
            robot,
            5,
            np.random.default_rng(0),
            pose_is_free=lambda q: np.zeros(len(q), bool),
            max_rounds=2,
        )


# ------------------------------------------------------------------ Gait value type
def test_gait_genome_is_read_only():
    gait = Gait(_genome((1, 2, 3)), name="x")
    with pytest.raises(ValueError):
        gait.genome[0] = 5


def test_gait_json_round_trip_keeps_genome_name_and_metadata(tmp_path):
    gait = Gait(_genome((40, -10, 60), [(3, -4, 5)]), name="mine", metadata={"fitness": 1.5})
    path = tmp_path / "sub" / "g.json"
    gait.to_json(path)
    assert Gait.from_json(path) == gait
    assert [p.name for p in path.parent.iterdir()] == ["g.json"]  # no temporary file left


def _write(tmp_path, content):
    path = tmp_path / "gait.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


GOOD = [0] * GENOME_LENGTH


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"genome": [1, 2,', "malformed JSON"),
        ([1, 2, 3], "JSON object"),
        ({"name": "x"}, "missing key 'genome'"),
        ({"genome": GOOD, "speed": 1}, "unknown key"),
        ({"genome": GOOD[:-1]}, "27 integers"),
        ({"genome": "abc"}, "list"),
        ({"genome": [*GOOD[:-1], 1.5]}, r"genome\[26\]"),
        ({"genome": [*GOOD[:-1], 1.0]}, r"genome\[26\]"),
        ({"genome": [True, *GOOD[1:]]}, r"genome\[0\]"),
        ({"genome": GOOD, "name": 3}, "name"),
        ({"genome": GOOD, "metadata": []}, "metadata"),
    ],
    ids=[
        "syntax",
        "not-object",
        "missing-genome",
        "unknown-key",
        "wrong-length",
        "not-a-list",
        "float-gene",
        "integral-float-gene",
        "bool-gene",
        "name-not-string",
        "metadata-not-object",
    ],
)
def test_malformed_gait_files_raise_gait_error_naming_the_problem(tmp_path, content, message):
    with pytest.raises(GaitError, match=message):
        Gait.from_json(_write(tmp_path, content))


def test_gait_file_with_a_via_beyond_the_joint_limits_is_rejected_given_a_robot(robot, tmp_path):
    genome = [0] * GENOME_LENGTH
    genome[2] = 140
    genome[3 + 3 * 2 + 2] = 20  # via 3 elbow = 160 deg > 150 deg
    path = _write(tmp_path, {"genome": genome})
    Gait.from_json(path)  # fine without a robot
    with pytest.raises(GaitError, match="via 3 elbow_flex = 160 deg"):
        Gait.from_json(path, robot)


def test_missing_gait_file_raises_gait_error(tmp_path):
    with pytest.raises(GaitError, match="cannot read"):
        Gait.from_json(tmp_path / "nope.json")


def test_resolve_gait_accepts_a_preset_name_or_a_path(robot, tmp_path):
    assert resolve_gait("swimming", robot).name == "swimming"
    path = tmp_path / "g.json"
    Gait(_genome((1, 2, 3)), name="file").to_json(path)
    with pytest.warns(UserWarning, match="records no robot"):
        assert resolve_gait(str(path), robot).name == "file"
    with pytest.raises(GaitError, match="swimming, probe"):
        resolve_gait("nothing", robot)


def test_presets_are_within_the_joint_limits_and_unknown_presets_are_rejected(robot):
    for name in ("swimming", "probe"):
        Gait.preset(name, robot).check_limits(robot)
    with pytest.raises(GaitError, match="valid presets"):
        Gait.preset("moonwalk", robot)


@pytest.mark.parametrize("name", ["swimming", "probe"])
def test_the_presets_are_collision_free_poses_motions_and_return(robot, name):
    """The exact agent (Coal, with the swept check and the return to the start) culls nothing."""
    from gaitbounce.collision.cull import cull_genomes
    from gaitbounce.collision.exact import collides_exact

    gait = Gait.preset(name, robot)
    result = cull_genomes(robot, gait.genome, "exact", closed=True)
    assert not result.culled.any(), result.culled_by
    assert not collides_exact(robot, gait.vias_rad).any()  # the start and every via


def test_swimming_preset_reaches_forward_in_the_air_then_pulls_back_below_the_ground(robot):
    tip = robot.contact_point(Gait.preset("swimming", robot).vias_rad)
    ground = -robot.params.body_radius_m
    assert tip[0, 2] > ground and tip[-1, 2] > ground  # starts and ends in the air
    assert tip[0, 1] > 0.05  # ahead of the body's front face
    assert np.all(tip[2:6, 2] < ground - 0.035)  # stroke well below the ground
    assert tip[2, 1] - tip[5, 1] > 0.06  # pulled back by more than 60 mm


# ------------------------------------------------------------------ trajectory
def test_one_30_degree_segment_at_1_rad_s_and_50_hz_gives_27_samples():
    vias = decode_genomes(_genome((0, 0, 0), [(30, 0, 0)]))
    traj = sample_trajectory(vias, 1.0, 50.0)
    assert traj.duration_s[0] == pytest.approx(math.radians(30))  # 0.5236 s
    assert traj.lengths[0] == 27  # t = 0, 0.02, ..., 0.52 s
    assert traj.q.shape == (1, 27, 3)


def test_the_largest_moving_joint_sets_the_segment_time_and_zero_deltas_take_none():
    vias = decode_genomes(_genome((0, 0, 0), [(10, 20, -40), (0, 0, 0), (5, 0, 0)]))
    traj = sample_trajectory(vias, 2.0, 100.0)
    expected = np.radians([40, 0, 5]) / 2.0
    np.testing.assert_allclose(traj.segment_duration_s[0, :3], expected)
    assert traj.duration_s[0] == pytest.approx(expected.sum())
    assert traj.lengths[0] == math.floor(expected.sum() * 100.0) + 1


def test_trajectory_interpolates_linearly_in_joint_space_at_constant_speed():
    vias = decode_genomes(_genome((0, 0, 0), [(0, 0, 60), (0, -60, 60)]))
    omega = math.radians(60)  # each segment lasts exactly 1 s
    traj = sample_trajectory(vias, omega, 10.0)
    assert traj.lengths[0] == 21
    np.testing.assert_allclose(traj.q[0, 5], np.radians([0, 0, 30]), atol=1e-12)
    np.testing.assert_allclose(traj.q[0, 10], np.radians([0, 0, 60]), atol=1e-12)
    np.testing.assert_allclose(traj.q[0, 15], np.radians([0, -30, 90]), atol=1e-12)
    step = np.abs(np.diff(traj.q[0], axis=0)).max(axis=1)
    np.testing.assert_allclose(step, omega / 10.0, rtol=1e-9)  # fastest joint at omega


def test_trajectories_of_a_batch_are_padded_to_the_longest_with_a_mask():
    genomes = np.stack([_genome((0, 0, 0), [(30, 0, 0)]), _genome((5, 5, 5)), _genome()])
    traj = sample_trajectory(decode_genomes(genomes), 1.0, 50.0)
    np.testing.assert_array_equal(traj.lengths, [27, 1, 1])
    assert traj.q.shape == (3, 27, 3)
    np.testing.assert_array_equal(traj.mask.sum(axis=1), traj.lengths)
    np.testing.assert_allclose(traj.q[1], np.radians(5.0))  # padding repeats the final pose


def test_trajectory_rejects_a_non_positive_speed():
    with pytest.raises(GaitError, match="joint_speed_rad_s"):
        sample_trajectory(decode_genomes(_genome()), 0.0, 50.0)
