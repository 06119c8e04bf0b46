"""Settings ranges and the last traceback classes (issue 19, points 4 and 5).

Before: `[weights]` of 1e308 put inf in history.csv; a sample rate of 0.1 Hz made every
objective 0 (0 J for a moving gait) without a word; generations 1e12 were accepted; a gait
name with terminal escape sequences was printed raw, and one with a lone surrogate ended in a
UnicodeEncodeError traceback; a soil CSV cell `1_0` was read as 10; a TOML file with a
byte-order mark gave an unhelpful message.
"""

from __future__ import annotations

import json
import math

import pytest

from gaitbounce.cli import main
from gaitbounce.errors import ConfigError, SoilError
from gaitbounce.evolution.config import RunConfig
from gaitbounce.limits import (
    MAX_ENERGY_J_PER_RAD,
    MAX_GENERATIONS,
    MAX_OBJECTIVE_WEIGHT,
    MIN_SAMPLES_PER_RAD,
)
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait
from gaitbounce.model.robot import Robot, default_urdf_path
from gaitbounce.model.soils import load_soils


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------------------ ranges
def test_weights_are_bounded_and_the_bound_is_accepted():
    with pytest.raises(ConfigError, match="MAX_OBJECTIVE_WEIGHT"):
        RunConfig(objective="distance", weights={"distance": 1e308})
    config = RunConfig(objective="distance", weights={"distance": MAX_OBJECTIVE_WEIGHT})
    assert config.weights == {"distance": 1e6}


def test_a_weight_of_1e308_is_refused_by_evolve_in_one_line(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text('objective = "distance"\n[weights]\ndistance = 1e308\n')
    assert main(["evolve", "--out", str(tmp_path / "run"), "--config", str(path)]) == 1
    assert "MAX_OBJECTIVE_WEIGHT" in _one_error_line(capsys)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("settings", "words"),
    [
        ({"sample_rate_hz": 0.1}, "MIN_SAMPLES_PER_RAD"),
        ({"sample_rate_hz": 49.9, "joint_speed_rad_s": 10.0}, "MIN_SAMPLES_PER_RAD"),
        ({"energy_contact_j_per_rad": 1e308}, "energy_contact_j_per_rad"),
        ({"energy_noncontact_j_per_rad": MAX_ENERGY_J_PER_RAD * 1.001}, "out of range"),
    ],
)
def test_rates_and_energy_coefficients_outside_their_ranges_are_refused(settings, words):
    with pytest.raises(ConfigError, match=words):
        EvaluatorSettings(**settings)


def test_at_the_sampling_floor_the_objectives_still_see_the_gait():
    # 5 samples per rad (50 Hz at 10 rad/s) against 50 per rad: the swimming gait's energy
    # (Eq. 8, a sum over the samples) within 10 %, every objective of a moving gait non-zero
    robot = Robot.default()
    from gaitbounce.model.soils import soils_for

    soils = soils_for(robot, None, None)
    gait = Gait.preset("swimming")
    coarse = EvaluatorSettings(sample_rate_hz=50.0, joint_speed_rad_s=10.0)
    assert coarse.sample_rate_hz / coarse.joint_speed_rad_s == MIN_SAMPLES_PER_RAD
    fine = Evaluator(robot, soils).evaluate_gait(gait).objectives
    rough = Evaluator(robot, soils, coarse).evaluate_gait(gait).objectives
    for key in ("discriminability", "distance", "probe", "energy"):
        assert float(rough[key][0]) > 0.0, key
    assert float(rough["energy"][0]) == pytest.approx(float(fine["energy"][0]), rel=0.10)


@pytest.mark.parametrize("field", ["generations", "checkpoint_every", "stall_generations"])
def test_generation_counts_are_bounded(field):
    RunConfig(**{field: MAX_GENERATIONS})
    with pytest.raises(ConfigError, match="MAX_GENERATIONS"):
        RunConfig(**{field: 10**12})


def test_generations_1e12_is_refused_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", "--out", str(out), "--generations", "1000000000000"]) == 1
    assert "MAX_GENERATIONS" in _one_error_line(capsys)
    with pytest.raises(SystemExit) as stop:  # argparse: a usage error, exit status 2
        main(["evolve", "--out", str(out), "--generations", "1e12"])
    assert stop.value.code == 2
    assert "expected an integer, got '1e12'" in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------------------------------------ names
def _gait_file(tmp_path, name: str):
    doc = {"name": name, "genome": [int(v) for v in Gait.preset("swimming").genome]}
    path = tmp_path / "g.json"
    path.write_text(json.dumps(doc))  # ensure_ascii: a lone surrogate is written as \ud800
    return path


def test_a_name_with_terminal_escapes_is_printed_escaped(tmp_path, capsys):
    path = _gait_file(tmp_path, "evil\x1b[2J\x1b]0;title\x07\u202ename")
    assert main(["evaluate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out and "\u202e" not in out
    assert "gait: evil\\x1b[2J\\x1b]0;title\\x07\\u202ename" in out


def test_a_lone_surrogate_in_a_gait_name_is_refused_at_load(tmp_path, capsys):
    path = _gait_file(tmp_path, "bad\ud800name")
    assert "\\ud800" in path.read_text()
    assert main(["evaluate", str(path)]) == 1
    line = _one_error_line(capsys)
    assert "lone surrogate \\ud800" in line and str(path) in line


# ------------------------------------------------------------------------------ formats
HEADER = "key,name,n,k_c_kN,k_phi_kN,cohesion_kPa,friction_angle_deg\n"


@pytest.mark.parametrize("cell", ["1_0", "0x10", "nan", "inf", " 1 0", "1e", "١٠"])
def test_soil_csv_numbers_are_strict(tmp_path, cell):
    path = tmp_path / "s.csv"
    path.write_text(HEADER + f"my_soil,My soil,0.9,{cell},1500.0,4.0,28\n")
    with pytest.raises(SoilError, match="must be a number, got .* plain decimal"):
        load_soils(path)


def test_soil_csv_plain_numbers_are_read_exactly(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text(HEADER + "my_soil,My soil,0.9,1e1,1500.0,4.0,28\n")
    soil = load_soils(path)["my_soil"]
    assert soil.k_c == pytest.approx(10.0e3)  # 1e1 kN = 10 kN, stored in SI
    assert math.isfinite(soil.k_phi)


def test_a_toml_config_with_a_bom_gets_a_message_that_says_so(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_bytes(b"\xef\xbb\xbfgenerations = 2\n")
    assert main(["evolve", "--out", str(tmp_path / "run"), "--config", str(path)]) == 1
    assert "byte-order mark" in _one_error_line(capsys)


def test_a_urdf_with_a_bom_loads_as_xml_allows(tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_bytes(b"\xef\xbb\xbf" + default_urdf_path().read_bytes())
    robot = Robot.from_urdf(path)
    assert robot.params.total_mass_kg == Robot.default().params.total_mass_kg


# ------------------------------------------------------------------------------ classify
def test_classify_at_the_documented_minimum_of_trials_falls_back_to_the_centroid(capsys):
    # 2 training trials of 1 cycle per soil: 12 spectra in 128 bins; the Ledoit-Wolf shrunk
    # within-soil scatter was singular and LDA raised LinAlgError (a traceback)
    assert main(["classify", "swimming", "--trials", "2", "--cycles", "1"]) == 0
    out = capsys.readouterr().out
    line = next(row for row in out.splitlines() if row.startswith("accuracy"))
    assert "over 12 trials" in line and "centroid" in line
    # the swimming gait's six soils differ far beyond the noise: every test trial is right
    assert line.startswith("accuracy 1.000")
