"""Runs that extend and runs that stop on Ctrl-C: `--resume DIR --generations N`, SIGINT.

"Identical" as in tests/test_evolve.py: every file byte for byte, except `timings.csv` and the
`timings` entry of `checkpoint/state.json` (wall-clock time).
"""

from __future__ import annotations

import csv
import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gaitbounce.cli import main
from gaitbounce.files import LOCK_FILE
from gaitbounce.model.gait import Gait

RUN = ["--seed", "3", "--population", "12", "--checkpoint-every", "3", "--no-progress"]
COMPARED = (
    "config.json",
    "history.csv",
    "evaluations.csv",
    "best_gait.json",
    "convergence.png",
    "best_bounce.png",
    "best_spectra.png",
)

# A child process running the CLI that sends itself SIGINT (a real Ctrl-C, through Python's own
# handler) just before the N-th call of Evaluator.evaluate: call g + 1 evaluates generation g,
# so the signal lands while generation N - 1 is being evaluated.
SIGINT_CHILD = """
import os, signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # as a terminal's Ctrl-C finds it, also
# when the suite runs as a background job (whose children inherit SIGINT ignored)
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.cli import main
at, calls, evaluate = int(sys.argv[1]), [0], Evaluator.evaluate
def interrupted(self, *args, **kwargs):
    calls[0] += 1
    if calls[0] == at:
        os.kill(os.getpid(), signal.SIGINT)
    return evaluate(self, *args, **kwargs)
Evaluator.evaluate = interrupted
sys.exit(main(sys.argv[2:]))
"""


def _same_run(a: Path, b: Path, names=COMPARED) -> None:
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name} differs"
    sa = json.loads((a / "checkpoint" / "state.json").read_text())
    sb = json.loads((b / "checkpoint" / "state.json").read_text())
    for doc in (sa, sb):  # wall-clock timings, and the seal over them, differ
        doc.pop("timings")
        doc.pop("sha256")
    assert sa == sb
    npz = (a / "checkpoint" / sa["npz"]).read_bytes()
    assert npz == (b / "checkpoint" / sb["npz"]).read_bytes()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _run_printed(command: str) -> subprocess.CompletedProcess:
    """Run a command line printed as `gaitbounce ...` with this interpreter."""
    argv = shlex.split(command)
    assert argv[0] == "gaitbounce"
    return subprocess.run(
        [sys.executable, "-m", "gaitbounce", *argv[1:]], capture_output=True, text=True, timeout=300
    )


def _resume_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.startswith("resume with: ")]
    assert len(lines) == 1, stderr
    return lines[0].removeprefix("resume with: ")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of 10 generations (checkpoints at 3, 6, 9 and 10)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    assert main(["evolve", "--out", str(out), *RUN, "--generations", "10"]) == 0
    return out


# ------------------------------------------------------------------------------ extending
def test_more_generations_extend_a_finished_run_as_if_asked_for_from_the_start(
    tmp_path, reference, capsys
):
    out = tmp_path / "short"
    assert main(["evolve", "--out", str(out), *RUN, "--generations", "4"]) == 0
    assert json.loads((out / "config.json").read_text())["settings"]["generations"] == 4
    assert len(_rows(out / "history.csv")) == 5
    capsys.readouterr()
    # --out DIR --resume is the same as --resume DIR
    argv = ["evolve", "--out", str(out), "--resume", "--generations", "10", "--no-progress"]
    assert main(argv) == 0
    assert f"resuming {out} from generation 4 (52 evaluations)" in capsys.readouterr().out
    _same_run(out, reference)  # config.json now records 10 generations, as the reference's


def test_a_resume_refuses_an_end_the_run_has_passed_and_any_other_setting(
    tmp_path, reference, capsys
):
    out = tmp_path / "done"
    shutil.copytree(reference, out)
    before = _snapshot(out)
    cases = [
        (["--generations", "6"], "the run has reached generation 10 already; give at least 10"),
        # 102 evaluations by generation 9 (12 + 9 x 10): a run capped at 100 stops there
        (["--max-evaluations", "100"], "had done 102 evaluations by generation 9"),
        (["--stall", "2"], "the run had no stall criterion"),
        (["--population", "14"], "(only --generations, --max-evaluations and --stall may change)"),
        (["--out", str(tmp_path / "other")], "do not give another --out"),
    ]
    for flags, message in cases:
        assert main(["evolve", "--resume", str(out), *flags, "--no-progress"]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], (flags, err)
    assert _snapshot(out) == before
    # 103: a run capped so would also have reached generation 10 (and stopped there)
    assert main(["evolve", "--resume", str(out), "--max-evaluations", "103", "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["settings"]["max_evaluations"] == 103
    for name in COMPARED[1:]:
        assert (out / name).read_bytes() == before[name], name


# ------------------------------------------------------------------------------ Ctrl-C
def test_ctrl_c_writes_the_best_gait_so_far_and_the_printed_command_finishes_the_run(
    tmp_path, reference
):
    out = tmp_path / "run"
    argv = ["evolve", "--out", str(out), *RUN, "--generations", "10"]
    child = subprocess.run(
        [sys.executable, "-c", SIGINT_CHILD, "7", *argv],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == 130, child.stderr
    assert "Traceback" not in child.stderr
    assert "interrupted after generation 5: wrote best_gait.json (the best so far)" in child.stderr
    assert _resume_line(child.stderr) == f"gaitbounce evolve --resume {shlex.quote(str(out))}"
    # generation 5 is written, two generations past the last periodic checkpoint (3)
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["ga"]["generation"] == 5
    reference_rows = _rows(reference / "history.csv")
    assert _rows(out / "history.csv") == reference_rows[:6]
    best = Gait.from_json(out / "best_gait.json")
    assert best.metadata["generation"] == 5 and best.metadata["evaluations"] == 62
    # the best gait so far is the one the uninterrupted run had at generation 5
    row = reference_rows[5]
    assert best.metadata["objectives"] == {
        name: float(row[f"{name}_best"]) for name in best.metadata["objectives"]
    }
    for name in ("convergence.png", "best_bounce.png", "best_spectra.png", "timings.csv"):
        assert (out / name).stat().st_size > 0
    done = _run_printed(_resume_line(child.stderr))
    assert done.returncode == 0, done.stderr
    assert "resuming" in done.stdout and "from generation 5" in done.stdout
    _same_run(out, reference)


def test_ctrl_c_before_the_first_generation_keeps_nothing_but_says_how_to_go_on(
    tmp_path, reference, capsys, monkeypatch
):
    import gaitbounce.evolution.runner as runner
    from gaitbounce.model.evaluator import Evaluator

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    out = tmp_path / "run"
    argv = ["evolve", "--out", str(out), *RUN, "--generations", "10"]
    with monkeypatch.context() as patch:  # before config.json: nothing to resume
        patch.setattr(runner, "setup_run", interrupt)
        assert main(argv) == 130
    err = capsys.readouterr().err
    assert "interrupted before the run started: nothing written" in err
    again = f"gaitbounce evolve --out {out} --population 12 --generations 10 --seed 3"
    assert f"start it again with: {again} --checkpoint-every 3\n" in err
    assert not out.exists()
    with monkeypatch.context() as patch:  # in generation 0: config.json only
        patch.setattr(Evaluator, "evaluate", interrupt)
        assert main(argv) == 130
    err = capsys.readouterr().err
    assert "before a new generation of the run in" in err and "nothing new to keep" in err
    assert sorted(p.name for p in out.iterdir() if p.name != LOCK_FILE) == ["config.json"]
    assert main(shlex.split(_resume_line(err))[1:]) == 0
    _same_run(out, reference)
    finished = _snapshot(out)
    with monkeypatch.context() as patch:  # while a resume reads config.json: nothing changes
        patch.setattr(runner, "open_saved_run", interrupt)
        assert main(["evolve", "--resume", str(out), "--no-progress"]) == 130
    err = capsys.readouterr().err
    assert f"before a new generation of the run in {out} finished: nothing new to keep" in err
    assert _resume_line(err) == f"gaitbounce evolve --resume {shlex.quote(str(out))}"
    assert _snapshot(out) == finished


def test_ctrl_c_in_reproduce_keeps_finished_runs_and_the_printed_command_resumes(tmp_path):
    from gaitbounce.evolution.config import RunConfig
    from gaitbounce.evolution.reproduce import reproduce

    budget = ["--population", "12", "--generations", "2", "--checkpoint-every", "100"]
    out = tmp_path / "fig6"
    argv = ["reproduce", "--out", str(out), "--seeds", "0", *budget]
    argv += ["--no-figures", "--no-simulate", "--no-progress"]
    # run 1 evaluates 4 times (generations 0-2, then its best gait): call 6 is run 2's generation 1
    child = subprocess.run(
        [sys.executable, "-c", SIGINT_CHILD, "6", *argv],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == 130, child.stderr
    run2 = out / "runs" / "disc_distance" / "seed-0"
    assert "interrupted after generation 0: wrote best_gait.json (the best so far)" in child.stderr
    assert str(run2) in child.stderr
    assert Gait.from_json(run2 / "best_gait.json").metadata["generation"] == 0
    assert (out / "runs" / "efficiency" / "seed-0" / "best_gait.json").is_file()
    assert not (out / "runs" / "discriminability").exists() and not (out / "table.csv").exists()
    command = _resume_line(child.stderr)
    assert command == (
        f"gaitbounce reproduce --resume {out} --seeds 0 --population 12 --generations 2 "
        "--checkpoint-every 100 --no-simulate --no-figures"
    )
    done = _run_printed(command + " --no-progress")
    assert done.returncode == 0, done.stderr
    alone = tmp_path / "alone"
    config = RunConfig.from_dict({"population": 12, "generations": 2, "checkpoint_every": 100})
    reproduce(alone, config, seeds=(0,), progress=False, figures=False)
    for name in ("table.csv", "table.md", "summary.json"):
        assert (out / name).read_bytes() == (alone / name).read_bytes(), name


@pytest.mark.parametrize(
    "edit",
    [
        lambda line: line.replace(",", ',"5,1",', 1),  # a quoted field holding a comma
        lambda line: line.rsplit(",", 1)[0],  # a field short
        lambda line: line + ",7",  # a field more
    ],
)
def test_a_resume_refuses_an_evaluations_row_that_was_edited(tmp_path, capsys, edit):
    out = tmp_path / "run"
    assert main(["evolve", *RUN, "--generations", "2", "--out", str(out), "--no-figures"]) == 0
    path = out / "evaluations.csv"
    lines = path.read_text().splitlines()
    lines[3] = edit(lines[3])
    path.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    code = main(["evolve", "--resume", str(out), "--generations", "3", "--no-progress"])
    assert code == 1
    assert "evaluations.csv has a malformed row" in capsys.readouterr().err
