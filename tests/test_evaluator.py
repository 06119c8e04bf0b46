"""The Evaluator end to end: against a per-sample Pinocchio reference, batching, presets, CLI."""

import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from gaitbounce.cli import main
from gaitbounce.errors import ConfigError, GaitError
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.soils import bekker_sinkage, default_soils, get_soil


@pytest.fixture(scope="module")
def soils():
    return default_soils()


@pytest.fixture(scope="module")
def evaluator(robot, soils):
    return Evaluator(robot, soils)


def _reference(robot, soils, q_samples, shape=True):
    """Objectives of one gait, one sample at a time, from Pinocchio and the paper's formulas.

    The contact point: the fingertip frame, or (`shape`) the lowest point of the fingertip's
    collision cylinder placed by `pin.updateGeometryPlacements`: z = c_z - h |a_z| -
    rho sqrt(1 - a_z^2) (the cylinder's axis has no y component on this robot, so y = c_y).
    """
    p = robot.params
    model, data = robot.model, robot.data
    geom = robot.collision_model
    geom_data = geom.createData()
    cylinder = geom.getGeometryId("left_fingertip_link_0")
    half, rho = 0.5 * p.tip_width_m, 0.5 * p.tip_diameter_m
    tip_id = robot.frame_id("left_fingertip")
    tips, coms = [], []
    for q in q_samples:
        full = robot.full_configuration(q)
        pin.forwardKinematics(model, data, full)
        pin.updateFramePlacements(model, data)
        pin.updateGeometryPlacements(model, data, geom, geom_data)
        tip = data.oMf[tip_id].translation.copy()
        if shape:
            placed = geom_data.oMg[cylinder]
            a_z = placed.rotation[2, 2]
            tip = placed.translation.copy()
            tip[2] -= half * abs(a_z) + rho * math.sqrt(max(1.0 - a_z**2, 0.0))
        tips.append(tip)
        coms.append(pin.centerOfMass(model, data, full).copy())
    r, length, b_tip, d_tip = p.body_radius_m, p.body_length_m, p.tip_width_m, p.tip_diameter_m
    mg = p.total_mass_kg * p.gravity_m_s2
    alpha = [tip[2] < -r for tip in tips]
    bounces = []
    for soil in soils:
        curve = []
        for tip, com, a in zip(tips, coms, alpha, strict=True):
            if not a:
                curve.append(0.0)
                continue
            load = min(max(0.5 * mg * (com[1] + length) / (tip[1] + length), 0.0), mg / 2)
            s = float(bekker_sinkage(load, b_tip, d_tip, soil))
            curve.append(math.atan(max(-r - tip[2] - s, 0.0) / (length + tip[1])))
        bounces.append(curve)
    dist = 0.0
    rot = {True: 0.0, False: 0.0}
    for k in range(1, len(tips)):
        both = alpha[k] and alpha[k - 1]
        if both:
            dist -= tips[k][1] - tips[k - 1][1]
        rot[both] += float(np.sum(np.abs(q_samples[k] - q_samples[k - 1])))
    return {
        "bounce": np.array(bounces),
        "distance": dist,
        "energy": 2 * (0.1 * rot[False] + 0.4 * rot[True]),
    }


@pytest.mark.parametrize("contact", ["tip_shape", "point"])
def test_swimming_matches_a_per_sample_pinocchio_reference(robot, soils, contact):
    evaluator = Evaluator(robot, soils, EvaluatorSettings(contact=contact))
    ev = evaluator.evaluate_gait(Gait.preset("swimming", robot))
    n = int(ev.trajectory.lengths[0])
    ref = _reference(robot, soils, ev.trajectory.q[0, :n], contact == "tip_shape")
    np.testing.assert_allclose(ev.bounce[:, 0, :n], ref["bounce"], atol=1e-12)
    # a sum over ~100 samples of tip steps each equal to ~1e-15 m: rounding, not a model change
    assert ev.objectives["distance"][0] == pytest.approx(ref["distance"], rel=1e-10, abs=1e-12)
    assert ev.objectives["energy"][0] == pytest.approx(ref["energy"], abs=1e-12)


def test_the_swimming_gait_travels_forward(robot, evaluator):
    values = evaluator.evaluate_gait(Gait.preset("swimming", robot)).row(0)
    # Planted at y = +35 mm and pulled back to -35 mm: about 70 mm per cycle (the exact value
    # depends on where the tip meets the ground along the down-stroke).
    assert 0.050 < values["distance"] < 0.090
    # Eq. 5 leaves out the snow pair (snow sinks beyond Eq. 1's range): the five other soils.
    assert values["discriminability"] > 5e-5
    # Eq. 7: one contact phase, the tip travels the ~70 mm stroke along y: at least (60 mm)^2.
    assert values["probe"] > 0.060**2


def test_the_probing_gait_goes_nowhere(robot, evaluator):
    ev = evaluator.evaluate_gait(Gait.preset("probe", robot))
    values = ev.row(0)
    assert np.any(ev.contact[0])  # it does touch the ground ...
    assert abs(values["distance"]) < 0.002  # ... but moves the body by less than 2 mm
    # Eq. 7: straight down and up, the tip's path along y in contact is a few mm (joint-space
    # interpolation between whole-degree vias wobbles it): below (8 mm)^2.
    assert values["probe"] < 0.008**2


def test_a_batch_gives_the_same_values_as_single_evaluations(robot, evaluator):
    genomes = random_genomes(robot, 256, np.random.default_rng(7))
    batch = evaluator.evaluate(genomes)
    for i in range(len(genomes)):
        single = evaluator.evaluate(genomes[i])
        for key, value in batch.objectives.items():
            # Same value up to rounding: BLAS may order a product's sums by batch shape.
            assert single.objectives[key][0] == pytest.approx(value[i], rel=1e-12, abs=1e-18), key


def test_intermediates_have_the_documented_shapes(robot, soils, evaluator):
    genomes = random_genomes(robot, 5, np.random.default_rng(1))
    ev = evaluator.evaluate(genomes, keep_intermediates=True)
    s = ev.trajectory.q.shape[1]
    assert ev.vias.shape == (5, 9, 3)
    assert ev.fingertip.shape == (5, s, 3) and ev.contact.shape == (5, s)
    assert ev.sinkage.shape == (len(soils), 5, s) and ev.bounce.shape == (len(soils), 5, s)
    assert ev.spectra.shape == (len(soils), 5, 128)
    assert np.all(np.isfinite(ev.bounce)) and np.all(ev.bounce >= 0)
    assert ev.soil_names == tuple(soil.name for soil in soils)
    # Off-contact and padding samples carry no load and no bounce.
    assert np.all(ev.load[~ev.contact] == 0.0)
    assert np.all(ev.bounce[:, ~ev.trajectory.mask] == 0.0)


def test_the_cull_hook_runs_before_fitness(robot, evaluator, soils):
    swim = Gait.preset("swimming", robot).genome
    still = swim.copy()
    still[3:] = 0  # culling every via leaves the start pose: no motion, no energy
    culling = Evaluator(robot, soils, cull=lambda g: np.tile(still, (len(g), 1)))
    ev = culling.evaluate(swim)
    assert np.array_equal(ev.genomes[0], still)
    assert ev.objectives["energy"][0] == 0.0 and ev.objectives["distance"][0] == 0.0


def test_a_cull_hook_of_the_wrong_shape_is_an_error(robot, soils):
    bad = Evaluator(robot, soils, cull=lambda g: g[:, :3])
    with pytest.raises(GaitError):
        bad.evaluate(Gait.preset("swimming", robot).genome)


def test_vias_beyond_the_joint_limits_are_clipped(robot, evaluator):
    g = np.zeros(27, np.int64)
    g[:3] = (0, 120, 0)
    g[3:6] = (0, 15, 0)
    g[6:9] = (0, 15, 0)  # 150 deg > the 135 deg shoulder-pitch limit
    out = evaluator.evaluate(g).genomes[0]
    assert np.cumsum(out.reshape(9, 3), axis=0)[:, 1].max() == 135


def test_doubling_the_sample_rate_keeps_distance_and_bounce_peaks(robot, soils):
    swim = Gait.preset("swimming", robot)
    base = Evaluator(robot, soils).evaluate_gait(swim)
    fine = Evaluator(robot, soils, EvaluatorSettings(sample_rate_hz=100.0)).evaluate_gait(swim)
    assert fine.trajectory.lengths[0] == pytest.approx(2 * base.trajectory.lengths[0], abs=2)
    assert fine.row(0)["distance"] == pytest.approx(base.row(0)["distance"], abs=1e-3)
    np.testing.assert_allclose(fine.bounce.max(axis=2), base.bounce.max(axis=2), atol=2e-3)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"sample_rate_hz": 0}, "sample_rate_hz"),
        ({"joint_speed_rad_s": -1.0}, "joint_speed_rad_s"),
        ({"joint_speed_rad_s": "fast"}, "joint_speed_rad_s"),
        ({"bounce_model": "spring"}, "bounce_model"),
        ({"sample_rte_hz": 50}, "unknown evaluator setting"),
    ],
)
def test_bad_settings_name_the_field(values, message):
    with pytest.raises(ConfigError, match=message):
        EvaluatorSettings.from_mapping(values)


def test_one_soil_is_not_enough(robot):
    with pytest.raises(ConfigError, match="at least two"):
        Evaluator(robot, [get_soil("dry_sand_lll")])


def test_cli_evaluate_prints_the_four_objectives_and_writes_plots(tmp_path, capsys):
    assert main(["evaluate", "swimming", "--plot", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for label in ("Eq. 5", "Eq. 6", "Eq. 7", "Eq. 8"):
        assert label in out
    assert "Snow (Sweden)" in out and "North Gower" in out
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == ["swimming_bounce.png", "swimming_spectra.png", "swimming_tip_path.png"]
    assert all((tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for name in pngs)


def test_cli_evaluate_reports_a_bad_gait_file_in_one_line(tmp_path):
    bad = tmp_path / "gait.json"
    bad.write_text('{"genome": [1, 2, 3]}')
    run = subprocess.run(
        [sys.executable, "-m", "gaitbounce", "evaluate", str(bad)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 1
    assert run.stderr.startswith("error: ") and "Traceback" not in run.stderr


def test_one_gait_exposes_its_closed_joint_trajectory_and_bounce(robot, evaluator, soils):
    genome = random_genomes(robot, 1, np.random.default_rng(5))[0]
    ev = evaluator.evaluate_gait(Gait(genome))
    q, b = ev.joint_trajectory_rad, ev.bounce_rad
    n = int(ev.trajectory.lengths[0])
    assert q.shape == (n, 3) and b.shape == (len(soils), n)
    # one closed cycle: the end is the start (to the bit), so is every quantity derived from it
    np.testing.assert_array_equal(q[-1], q[0])
    np.testing.assert_array_equal(q[0], np.radians(genome[:3]))
    np.testing.assert_array_equal(b[:, -1], b[:, 0])
    with pytest.raises(GaitError, match="one gait"):
        _ = evaluator.evaluate(np.stack([genome, genome]), keep_intermediates=True).bounce_rad


def test_a_scrub_scores_at_least_its_contact_path_squared(robot, evaluator):
    # Planted (start in contact), swept 20 deg back in pitch and 20 deg forward again: the
    # return lies on the same path, the net travel is 0, the path along y twice the sweep.
    genome = np.zeros(27, dtype=np.int64)
    genome[:3] = Gait.preset("swimming", robot).vias_deg[2]  # the tip planted 57 mm deep
    genome[3:6] = (0, -20, 0)
    ev = evaluator.evaluate_gait(Gait(genome))
    contact = ev.contact[0, : ev.trajectory.lengths[0]]
    assert contact.all()  # in contact the whole cycle
    y = ev.contact_point[0, : ev.trajectory.lengths[0], 1]
    path = np.sum(np.abs(np.diff(y)))
    assert path > 0.040  # tens of mm of scrubbing ...
    values = ev.row(0)
    assert abs(values["distance"]) < 1e-12  # ... that moves the body nowhere
    assert values["probe"] >= path**2 * (1 - 1e-9)


def test_eq_5_leaves_out_the_pairs_beyond_eq_1s_range(robot, evaluator):
    ev = evaluator.evaluate_gait(Gait.preset("swimming", robot))
    counts = ev.invalid_samples[:, 0]
    assert counts[0] > 0 and np.all(counts[1:] == 0)  # snow only
    f = ev.spectra[:, 0]
    pairs = [np.sum((f[t + 1] - f[t]) ** 2) for t in range(1, len(f) - 1)]
    assert ev.row(0)["discriminability"] == pytest.approx(np.sum(pairs) / (len(f) - 1), rel=1e-12)


def test_the_open_form_keeps_the_paper_literal_via_list(robot, soils):
    # The swimming preset ends where it starts, so its open and closed forms differ only in the
    # sampling (k / f against k T / N): the same stroke within a fraction of a sample.
    gait = Gait.preset("swimming", robot)
    closed = Evaluator(robot, soils).evaluate_gait(gait)
    open_ = Evaluator(robot, soils, EvaluatorSettings(cycle="open")).evaluate_gait(gait)
    assert not open_.trajectory.closed and closed.trajectory.closed
    assert open_.row(0)["distance"] == pytest.approx(closed.row(0)["distance"], rel=0.01)
    # A gait that does not come back: open, it ends away from the start; closed, it returns.
    genome = gait.genome.copy()
    genome[-6:] = 0  # drop the last two vias: the stroke ends behind the start
    open_ = Evaluator(robot, soils, EvaluatorSettings(cycle="open")).evaluate_gait(Gait(genome))
    closed = Evaluator(robot, soils).evaluate_gait(Gait(genome))
    assert np.abs(open_.joint_trajectory_rad[-1] - open_.joint_trajectory_rad[0]).max() > 0.1
    np.testing.assert_array_equal(closed.joint_trajectory_rad[-1], closed.joint_trajectory_rad[0])


@pytest.mark.filterwarnings("ignore:zmq.eventloop.ioloop is deprecated")  # meshcat
def test_cli_commands_evaluate_a_gait_file_as_the_cycle_it_records(robot, soils, tmp_path, capsys):
    # A gait that does not end at its start: open and closed evaluations differ.
    genome = random_genomes(robot, 1, np.random.default_rng(5))[0]
    path = tmp_path / "best_gait.json"
    Gait(genome, name="evolved", metadata={"cycle": "open"}).to_json(path)
    values = {
        cycle: Evaluator(robot, soils, EvaluatorSettings(cycle=cycle)).evaluate(genome).row(0)
        for cycle in ("open", "closed")
    }
    assert (
        f"{values['open']['discriminability']:.4e}" != f"{values['closed']['discriminability']:.4e}"
    )

    def header_and_eq5(argv):
        assert main(argv) == 0
        lines = capsys.readouterr().out.splitlines()
        eq5 = next(line for line in lines if line.startswith("discriminability (Eq. 5)"))
        return lines[0], eq5.split()[-2]

    head, eq5 = header_and_eq5(["evaluate", str(path)])
    assert "(open via list, no return to the start (recorded in the gait file)," in head
    assert eq5 == f"{values['open']['discriminability']:.4e}"
    head, eq5 = header_and_eq5(["evaluate", str(path), "--cycle", "closed"])
    assert "(closed cycle (--cycle)," in head
    assert eq5 == f"{values['closed']['discriminability']:.4e}"
    head, _ = header_and_eq5(["evaluate", "swimming"])
    assert "(closed cycle (default)," in head
    # plot, check, classify and view say which cycle and use it
    assert main(["plot", str(path), "--out", str(tmp_path / "plots")]) == 0
    assert "(open via list" in capsys.readouterr().out.splitlines()[0]
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "recorded in the gait file" in out and "ret " not in out
    assert "poses + swept):" in out  # no return to the start culled
    assert main(["check", str(path), "--cycle", "closed"]) == 0
    assert "ret " in capsys.readouterr().out
    assert main(["classify", str(path), "--trials", "4"]) == 0
    assert "(open via list" in capsys.readouterr().out.splitlines()[0]
    assert main(["view", str(path), "--html", str(tmp_path / "v.html")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "cycle: open via list, no return to the start (recorded in the gait file)"
    frames = int(lines[1].split(" frames")[0].rsplit(" ", 1)[1])
    open_traj = Evaluator(robot, soils, EvaluatorSettings(cycle="open")).evaluate_gait(Gait(genome))
    assert frames == open_traj.trajectory.lengths[0]  # an open gait shows every sample


def test_cli_refuses_a_gait_file_recording_an_unknown_cycle(tmp_path, capsys):
    path = tmp_path / "gait.json"
    swim = Gait.preset("swimming")
    Gait(swim.genome, metadata={"cycle": "spiral"}, robot=swim.robot).to_json(path)
    assert main(["evaluate", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "records cycle 'spiral'" in err[0]
