"""`evolve --workers N`: generations evaluated and scored on N processes give the same run."""

from __future__ import annotations

import subprocess
import sys

import pytest

from gaitbounce.cli import main

RUN = ["--seed", "2", "--population", "12", "--generations", "3", "--no-progress", "--no-figures"]
SAME = ("config.json", "history.csv", "evaluations.csv", "best_gait.json")


def _evolve(*argv: str) -> None:
    done = subprocess.run(  # a fresh process each, as a user runs them: the workers are forked
        [sys.executable, "-m", "gaitbounce", "evolve", *argv],  # from the CLI itself
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("objective", ["disc+distance", "robust", "classification", "pareto"])
def test_two_workers_give_the_one_process_run_bit_for_bit(tmp_path, objective):
    one, two = tmp_path / "one", tmp_path / "two"
    _evolve("--out", str(one), "--objective", objective, *RUN)
    _evolve("--out", str(two), "--objective", objective, *RUN, "--workers", "2")
    names = SAME + ("pareto.json",) * (objective == "pareto")
    for name in names:
        assert (two / name).read_bytes() == (one / name).read_bytes(), name
    npz = sorted((one / "checkpoint").glob("*.npz"))
    assert npz and [p.read_bytes() for p in npz] == [
        (two / "checkpoint" / p.name).read_bytes() for p in npz
    ]


def test_a_bad_worker_count_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["evolve", "--out", str(out), *RUN, "--workers", "100000"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "workers must be an integer in [1, " in err[0]
    assert not out.exists()


def test_classify_study_on_two_workers_writes_the_one_process_files_bit_for_bit(tmp_path):
    soils = "snow_sweden,dry_sand_lll,grenville_loam"
    args = ["--soils", soils, "--trials", "4", "--noise-levels", "0,0.5,1,2,4", "--seeds", "0", "1"]
    outputs = []
    for workers in ("1", "2"):
        out = tmp_path / workers
        done = subprocess.run(
            [sys.executable, "-m", "gaitbounce", "classify-study", "--out", str(out), *args,
             "--workers", workers],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        outputs.append(out)
    for name in ("study.json", "study.csv", "study.md"):
        assert (outputs[1] / name).read_bytes() == (outputs[0] / name).read_bytes(), name
