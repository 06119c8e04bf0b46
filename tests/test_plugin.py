"""Plug-in objectives: `evolve --objective MODULE:FUNCTION`, recorded for `--resume`."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

from gaitbounce.files import file_sha256

WALK = '''
import numpy as np

def walk(evaluation, evaluator):
    """Minimise minus the distance per cycle, m: walk as far as possible."""
    return -np.asarray(evaluation.objectives["distance"])
'''

FRONT = """
import numpy as np

def walk_cheaply(evaluation, evaluator):
    o = evaluation.objectives
    return np.stack([-np.asarray(o["distance"]) / 0.05, np.asarray(o["energy"])], axis=1)

walk_cheaply.columns = ("-distance/0.05m", "energy_j")
walk_cheaply.reference = (0.0, 10.0)

def wrong_shape(evaluation, evaluator):
    return np.zeros(3)
"""

RUN = ["--seed", "4", "--population", "10", "--no-progress", "--no-figures"]


def _cli(cwd: Path, *argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gaitbounce", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _error_line(done: subprocess.CompletedProcess) -> str:
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    return lines[0]


def test_a_plug_in_objective_runs_is_recorded_and_survives_a_resume_from_elsewhere(tmp_path):
    code = tmp_path / "code"
    code.mkdir()
    (code / "my_objectives.py").write_text(WALK)
    short = tmp_path / "short"
    done = _cli(code, "evolve", "--objective", "my_objectives:walk", "--out", str(short), *RUN,
                "--generations", "3")  # fmt: skip
    assert done.returncode == 0, done.stderr
    config = json.loads((short / "config.json").read_text())
    assert config["settings"]["objective"] == "my_objectives:walk"
    assert config["objective_source"] == {
        "module": "my_objectives",
        "function": "walk",
        "path": str((code / "my_objectives.py").resolve()),
        "sha256": file_sha256(code / "my_objectives.py"),
    }
    rows = _rows(short / "evaluations.csv")
    for row in rows:  # the fitness is the function's value: minus the distance in m
        assert float(row["fitness"]) == -float(row["distance_mm"]) / 1e3
    best = json.loads((short / "best_gait.json").read_text())
    farthest = max(float(row["distance_mm"]) for row in rows)
    assert best["metadata"]["objectives"]["distance_mm"] == farthest > 0
    # extended from another folder: the module is found where config.json says it was
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    more = _cli(elsewhere, "evolve", "--resume", str(short), "--generations", "5", "--no-progress")
    assert more.returncode == 0, more.stderr
    assert "from generation 3" in more.stdout
    whole = tmp_path / "whole"
    done = _cli(code, "evolve", "--objective", "my_objectives:walk", "--out", str(whole), *RUN,
                "--generations", "5")  # fmt: skip
    assert done.returncode == 0, done.stderr
    for name in ("history.csv", "evaluations.csv", "best_gait.json", "config.json"):
        assert (short / name).read_bytes() == (whole / name).read_bytes(), name


def test_a_resume_refuses_a_changed_or_missing_module_and_keeps_the_run(tmp_path):
    code = tmp_path / "code"
    code.mkdir()
    module = code / "my_objectives.py"
    module.write_text(WALK)
    out = tmp_path / "run"
    done = _cli(code, "evolve", "--objective", "my_objectives:walk", "--out", str(out), *RUN,
                "--generations", "1")  # fmt: skip
    assert done.returncode == 0, done.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    module.write_text(WALK + "\n# edited\n")
    line = _error_line(_cli(code, "evolve", "--resume", str(out), "--generations", "2"))
    assert "objective 'my_objectives:walk' is not the one the run started with" in line
    module.unlink()
    line = _error_line(_cli(tmp_path, "evolve", "--resume", str(out), "--generations", "2"))
    assert "cannot import module 'my_objectives'" in line
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_a_pareto_plug_in_names_its_columns_and_bad_ones_are_one_line(tmp_path):
    (tmp_path / "front.py").write_text(FRONT)
    out = tmp_path / "front"
    done = _cli(tmp_path, "evolve", "--objective", "front:walk_cheaply", "--out", str(out), *RUN,
                "--generations", "2")  # fmt: skip
    assert done.returncode == 0, done.stderr
    config = json.loads((out / "config.json").read_text())
    assert config["objective_columns"] == ["-distance/0.05m", "energy_j"]
    assert config["hypervolume_reference"] == [0.0, 10.0]
    history = _rows(out / "history.csv")
    assert len(history) == 3 and all(float(r["hypervolume"]) >= 0 for r in history)
    assert (out / "pareto.json").is_file()
    cases = [
        ("front:nothing", "module 'front' has no function 'nothing'"),
        ("nowhere:f", "cannot import module 'nowhere'"),
        ("front:wrong_shape", "returned shape (3,); expected (10,) for 10 gaits"),
    ]
    for name, message in cases:
        done = _cli(tmp_path, "evolve", "--objective", name, "--out", str(tmp_path / name), *RUN)
        assert message in _error_line(done), name
    done = _cli(tmp_path, "evolve", "--objective", "not a name", "--out", str(tmp_path / "x"))
    assert done.returncode == 2 and "or give a plug-in MODULE:FUNCTION" in done.stderr
