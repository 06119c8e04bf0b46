"""`evaluate --json`, `classify --json` and the `-v` / `-q` logging levels (CLI subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys

from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import resolve_gait
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import soils_for


def _cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gaitbounce", *argv], capture_output=True, text=True, timeout=300
    )


def test_evaluate_json_holds_the_objectives_in_user_units():
    done = _cli("evaluate", "swimming", "--json")
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)  # nothing but the JSON object on stdout
    robot = Robot.default()
    soils = soils_for(robot, None, None)  # the defaults, sized for the robot, as the CLI does
    evaluation = Evaluator(robot, soils).evaluate_gait(resolve_gait("swimming", robot))
    row = evaluation.row(0)
    assert doc["gait"] == "swimming" and doc["cycle"] == "closed"
    assert doc["soils"] == [soil.name for soil in soils]
    assert doc["objectives"]["distance_mm"] == row["distance"] * 1e3
    assert doc["objectives"]["probe_mm2"] == row["probe"] * 1e6
    assert doc["objectives"]["discriminability_rad2"] == row["discriminability"]
    assert doc["samples"] == int(evaluation.trajectory.lengths[0])
    counts = evaluation.invalid_samples[:, 0]
    assert list(doc["eq1_out_of_range_samples"].values()) == [int(n) for n in counts]
    text = _cli("evaluate", "swimming").stdout  # the text output rounds the same numbers
    assert f"{row['distance'] * 1e3:.1f} mm per cycle" in text and doc["warnings"] == []


def test_classify_json_is_the_report_it_writes(tmp_path):
    out = tmp_path / "cls"
    done = _cli("classify", "swimming", "--trials", "4", "--json", "--out", str(out))
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    written = doc.pop("written")
    assert written == [str(out / "confusion.png"), str(out / "report.json")]
    assert doc == json.loads((out / "report.json").read_text())
    confusion = doc["confusion"]  # 4 test trials per soil, accuracy = the diagonal's share
    assert all(sum(row) == 4 for row in confusion)
    diagonal = sum(confusion[i][i] for i in range(len(confusion)))
    assert doc["accuracy"] == diagonal / (4 * len(confusion))


def test_verbosity_levels_log_on_stderr_and_quiet_keeps_only_the_result(tmp_path):
    run = ["--population", "8", "--generations", "3", "--checkpoint-every", "2", "--no-figures"]
    loud = _cli("-vv", "evolve", "--out", str(tmp_path / "loud"), *run, "--no-progress")
    assert loud.returncode == 0, loud.stderr
    lines = loud.stderr.splitlines()
    assert "INFO gaitbounce.evolution.runner: run in " in lines[0]
    checkpoints = [line for line in lines if "checkpoint of generation" in line]
    assert [c.split("generation ")[1].split(" ")[0] for c in checkpoints] == ["0", "2", "3"]
    generations = [line for line in lines if line.startswith("DEBUG")]
    assert [g.split(": ")[1].split(" ")[1] for g in generations] == ["0", "1", "2", "3"]
    info = _cli("-v", "evolve", "--out", str(tmp_path / "info"), *run, "--no-progress")
    assert "checkpoint of generation 2" in info.stderr and "DEBUG" not in info.stderr
    plain = _cli("evolve", "--out", str(tmp_path / "plain"), *run, "--no-progress")
    assert plain.returncode == 0 and plain.stderr == ""
    quiet = _cli("-q", "evolve", "--out", str(tmp_path / "quiet"), *run)  # no bar either
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert "best gait: discriminability" in quiet.stdout
    both = _cli("-q", "-v", "evolve", "--out", str(tmp_path / "both"), *run)
    assert both.returncode == 2 and "not allowed with argument" in both.stderr
