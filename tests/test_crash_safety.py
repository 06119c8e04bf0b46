"""Crash safety of `gaitbounce evolve`: SIGKILL at seeded random moments, then `--resume`.

One uninterrupted run (a child process, timed) is the reference. Then runs with the same seed are
started as child processes and SIGKILLed after delays drawn from a seeded numpy Generator,
uniform over the reference run's measured duration (stratified: each batch of 12 delays puts one
in each twelfth of it, in a random order), so the kills land anywhere: while Python
imports, before `config.json`, before the first checkpoint, between generations, while a
checkpoint or a figure is being written, and on a `--resume` of a finished run (which rewrites
its outputs). After every kill every file in the output folder (and in `checkpoint/`) must be
absent or complete and valid; the next process resumes the folder (or starts it afresh when the
kill came before `config.json`), and is killed again, until a run ends by itself. Its outputs
must then equal the reference's byte for byte.

Complete and valid means:

- `config.json`, `best_gait.json` and the PNG figures are written once, so when present they
  equal the reference's bytes; JSON must parse, a PNG must start with the PNG signature and
  decode with `matplotlib.image.imread`, `best_gait.json` must load with `Gait.from_json`;
- `history.csv` parses with the reference's header, every row has as many columns, and its rows
  are a prefix of the reference's rows (the run is deterministic);
- `evaluations.csv` is a prefix of the reference's rows, and holds at least the evaluations of
  the checkpoint (it is written before it);
- `timings.csv` has its header, 3 finite columns and generations 0, 1, 2, ... in order;
- `checkpoint/state.json` parses, names an npz that exists and matches its SHA-256, and its
  history is a prefix of the reference's; every `state-GGGGGG.npz` loads with
  `allow_pickle=False`;
- no other file, except hidden temporary files `.NAME.XXXXXXXX.tmp` (the names
  `gaitbounce.files` writes into before `os.replace`). A SIGKILL between creating one and
  renaming it leaves it behind; gaitbounce never reads such a name, it is never taken for an
  output, and the next run or `--resume` in the folder deletes it, so a run that ends by itself
  leaves none. Anything else (a half-written file under a real name) fails the test.

"Identical" is meant as in tests/test_evolve.py: every compared file byte for byte, except
`timings.csv` (wall-clock seconds) and the `timings` entry of `checkpoint/state.json`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.runner import (
    OUTPUT_FILES,
    TIMINGS_HEADER,
    prepare_out_dir,
    stale_temp_files,
)
from gaitbounce.files import LOCK_FILE
from gaitbounce.model.gait import Gait

GENERATIONS = 12
BUDGET = [
    "--seed",
    "5",
    "--population",
    "16",
    "--generations",
    str(GENERATIONS),
    "--checkpoint-every",
    "2",
    "--no-progress",
]
KILLS = 12
"""SIGKILLs that must land on a running process (a process that finished first is not one)."""
KILL_SEED = 9
MAX_PROCESSES = 45

WRITTEN_ONCE = ("config.json", "best_gait.json", "convergence.png", "best_bounce.png")
WRITTEN_ONCE += ("best_spectra.png",)
FINAL = (*WRITTEN_ONCE, "history.csv", "evaluations.csv", "timings.csv")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TEMP_NAME = re.compile(r"^\.(?P<target>.+)\.[A-Za-z0-9_]{8}\.tmp$")
NPZ_NAME = re.compile(r"^state-\d{6}\.npz$")
EVOLVE = [sys.executable, "-m", "gaitbounce", "evolve"]


def _csv_rows(path: Path) -> list[list[str]]:
    return list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run as a child process: (folder, wall-clock seconds)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    t0 = time.monotonic()
    done = subprocess.run(
        [*EVOLVE, "--out", str(out), *BUDGET], capture_output=True, text=True, timeout=180
    )
    duration = time.monotonic() - t0
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(["checkpoint", LOCK_FILE, *FINAL])
    return out, duration


def _is_temp(name: str, targets) -> bool:
    match = TEMP_NAME.match(name)
    return match is not None and (
        match["target"] in targets or NPZ_NAME.match(match["target"]) is not None
    )


def _check_png(path: Path, ref: Path) -> None:
    from matplotlib.image import imread

    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE), f"{path.name}: not a PNG"
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[2] in (3, 4)
    assert data == (ref / path.name).read_bytes(), f"{path.name} differs from the reference"


def check_folder(out: Path, ref: Path) -> dict:
    """Assert that every file in `out` is absent or complete and valid; describe what is there.

    Returns:
        {"files": names present, "temps": hidden temporary files, "generation": the checkpoint's
        generation or None}.

    """
    info = {"files": set(), "temps": 0, "generation": None}
    if not out.exists():
        return info
    ref_history = _csv_rows(ref / "history.csv")
    ref_table = _csv_rows(ref / "evaluations.csv")
    for path in out.iterdir():
        name = path.name
        if _is_temp(name, OUTPUT_FILES):
            info["temps"] += 1
            continue
        if name == LOCK_FILE:  # the folder lock's file stays (gaitbounce.files.folder_lock)
            continue
        assert name in (*FINAL, "checkpoint"), f"unexpected file {name} in {out}"
        info["files"].add(name)
        if name in ("config.json", "best_gait.json"):
            json.loads(path.read_text(encoding="utf-8"))
            assert path.read_bytes() == (ref / name).read_bytes(), f"{name} differs"
            if name == "best_gait.json":
                Gait.from_json(path)
        elif name.endswith(".png"):
            _check_png(path, ref)
        elif name == "history.csv":
            rows = _csv_rows(path)
            assert rows[0] == ref_history[0] and len(rows) >= 2
            assert all(len(r) == len(rows[0]) for r in rows)
            assert rows == ref_history[: len(rows)], "history.csv is not the reference's prefix"
        elif name == "evaluations.csv":
            rows = _csv_rows(path)
            assert rows == ref_table[: len(rows)], "evaluations.csv is not the reference's prefix"
        elif name == "timings.csv":
            rows = _csv_rows(path)
            assert rows[0] == TIMINGS_HEADER and len(rows) >= 2
            assert all(len(r) == 3 for r in rows)
            assert [int(r[0]) for r in rows[1:]] == list(range(len(rows) - 1))
            assert all(math.isfinite(float(v)) and float(v) >= 0 for r in rows[1:] for v in r[1:])
    ck = out / "checkpoint"
    if ck.is_dir():
        for path in ck.iterdir():
            if _is_temp(path.name, ("state.json",)):
                info["temps"] += 1
                continue
            assert path.name == "state.json" or NPZ_NAME.match(path.name), path.name
            if path.suffix == ".npz":
                with np.load(path, allow_pickle=False) as data:
                    assert {"population", "fitness", "best_key"} <= set(data.files)
                    assert all(np.all(np.isfinite(data[k])) for k in data.files)
        state = ck / "state.json"
        if state.exists():
            doc = json.loads(state.read_text(encoding="utf-8"))
            payload = (ck / doc["npz"]).read_bytes()
            assert hashlib.sha256(payload).hexdigest() == doc["npz_sha256"]
            generation = doc["ga"]["generation"]
            assert generation % 2 == 0 or generation == GENERATIONS
            assert doc["history"] == ref_history[1 : generation + 2]
            assert [int(r[0]) for r in doc["timings"]] == list(range(generation + 1))
            info["generation"] = generation
            if "history.csv" in info["files"]:  # written after the checkpoint it belongs to
                assert len(_csv_rows(out / "history.csv")) - 1 <= generation + 1
            # written before the checkpoint: it holds the checkpoint's evaluations at least
            table = _csv_rows(out / "evaluations.csv")
            assert len(table) - 1 >= int(doc["history"][-1][1])
    return info


def compare_with_reference(out: Path, ref: Path) -> None:
    """The finished run in `out` equals the reference (all but wall-clock times)."""
    for name in (*WRITTEN_ONCE, "history.csv", "evaluations.csv"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), f"{name} differs"
    timings = _csv_rows(out / "timings.csv")
    assert [int(r[0]) for r in timings[1:]] == list(range(GENERATIONS + 1))
    sa = json.loads((out / "checkpoint" / "state.json").read_text())
    sb = json.loads((ref / "checkpoint" / "state.json").read_text())
    for doc in (sa, sb):  # wall-clock timings, and the seal over them, differ
        doc.pop("timings")
        doc.pop("sha256")
    assert sa == sb
    npz = out / "checkpoint" / sa["npz"]
    assert npz.read_bytes() == (ref / "checkpoint" / sb["npz"]).read_bytes()
    assert sorted(p.name for p in (out / "checkpoint").glob("state-*.npz")) == [sa["npz"]]


def _snapshot(out: Path) -> dict[str, tuple[int, int]]:
    if not out.exists():
        return {}
    return {
        str(p.relative_to(out)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in out.rglob("*")
        if p.is_file() and not TEMP_NAME.match(p.name)
    }


def _phase(info: dict, changed: bool) -> str:
    """Where the killed process was, from what it left (`changed`: it wrote or removed a file
    under a real name; deleting stale temporary files does not count)."""
    files, generation = info["files"], info["generation"]
    if not changed:
        return "starting (imports, robot, culler): nothing written yet"
    if "config.json" not in files:
        return "before config.json"
    if generation is None:
        return "before the first checkpoint"
    if generation < GENERATIONS:
        return "between checkpoints"
    if not set(FINAL) <= files:
        return "writing the final outputs"
    return "rewriting the outputs of a finished run"


def _command(out: Path, capsys) -> tuple[list[str], str]:
    """The next command for `out`: resume it, or start it afresh when there is nothing to resume."""
    if (out / "config.json").is_file():
        return [*EVOLVE, "--resume", str(out), "--no-progress"], "resume"
    if out.exists():
        # a kill before config.json: resume refuses clearly; the run is started again
        assert main(["evolve", "--resume", str(out), "--no-progress"]) == 1
        assert "nothing to resume" in capsys.readouterr().err
    # no --force: a folder holding only the run's stale temporary files counts as empty
    return [*EVOLVE, "--out", str(out), *BUDGET], "fresh run"


def test_sigkill_at_random_moments_then_resume_gives_the_uninterrupted_results(
    tmp_path, reference, capsys
):
    ref, duration = reference
    rng = np.random.default_rng(KILL_SEED)
    landed: list[tuple[str, str, float]] = []  # (command kind, phase after the kill, delay s)
    finished = []  # (folder, processes it took)
    temps = 0
    chain, processes, in_chain = 0, 0, 0
    out = tmp_path / "run0"
    strata: list[int] = []
    noop_pending = False  # the next kill goes to a --resume of a finished run
    stderr_path = tmp_path / "stderr.txt"
    while len(landed) < KILLS:
        assert processes < MAX_PROCESSES, f"too many processes; landed: {landed}"
        argv, kind = _command(out, capsys)
        if noop_pending:
            kind = "resume of a finished run"
        if not strata:  # stratified: each batch of KILLS delays covers [0, duration] evenly
            strata = list(rng.permutation(KILLS))
        delay = duration * (strata.pop() + float(rng.uniform())) / KILLS
        before = _snapshot(out)
        with stderr_path.open("wb") as err:
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err)
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=60)
        processes += 1
        in_chain += 1
        info = check_folder(out, ref)
        temps += info["temps"]
        if proc.returncode == -signal.SIGKILL:
            landed.append((kind, _phase(info, _snapshot(out) != before), delay))
        else:
            assert proc.returncode == 0, stderr_path.read_text()
            assert info["temps"] == 0  # the stale temporary files of earlier kills are gone
            compare_with_reference(out, ref)  # ended by itself: the uninterrupted results
        if noop_pending:  # killed or not, the finished run's outputs are still the reference's
            compare_with_reference(out, ref)
            noop_pending = False
            finished.append((out, in_chain))
            chain, in_chain = chain + 1, 0
            out = tmp_path / f"run{chain}"
        elif proc.returncode == 0:
            noop_pending = True
    # the last folder: resume (or start) it to the end without a kill
    argv, kind = _command(out, capsys)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert check_folder(out, ref)["temps"] == 0
    compare_with_reference(out, ref)
    finished.append((out, in_chain + 1))

    phases = Counter(phase for _, phase, _ in landed)
    print(
        f"\nreference run {duration:.2f} s; {len(landed)} SIGKILLs landed in {processes} "
        f"processes over {len(finished)} folders; hidden temporary files left: {temps}"
    )
    for phase, count in phases.most_common():
        print(f"  {count:3d} x {phase}")
    for kind, phase, delay in landed:
        print(f"  {delay:5.2f} s into a {kind}: {phase}")
    assert len(phases) >= 2, "the kills should not all land in the same phase"


def test_resume_after_a_kill_before_the_first_checkpoint_starts_afresh(tmp_path, reference, capsys):
    """Deterministic: the folder is cut back to what a kill between config.json and the first
    checkpoint leaves (plus a torn temporary file); the resume starts at generation 0."""
    ref, _ = reference
    out = tmp_path / "early"
    out.mkdir()
    (out / "config.json").write_bytes((ref / "config.json").read_bytes())
    torn = out / ".history.csv.abcd1234.tmp"
    torn.write_text("generation,evaluat")
    assert main(["evolve", "--resume", str(out), "--no-progress"]) == 0
    assert "resuming" not in capsys.readouterr().out  # no checkpoint: from generation 0 on
    compare_with_reference(out, ref)
    assert not torn.exists() and check_folder(out, ref)["temps"] == 0


def test_after_a_kill_before_config_json_the_same_command_starts_again(tmp_path, reference, capsys):
    """Regression: a SIGKILL while config.json was being written left only its temporary file;
    `--resume` must refuse clearly and the original command must start the run (it used to
    refuse the folder as not empty)."""
    ref, _ = reference
    out = tmp_path / "torn"
    out.mkdir()
    torn = out / ".config.json.q1w2e3r4.tmp"
    torn.write_text('{\n  "settings": {\n    "objec')
    assert main(["evolve", "--resume", str(out), "--no-progress"]) == 1
    assert "nothing to resume" in capsys.readouterr().err
    assert main(["evolve", "--out", str(out), *BUDGET]) == 0
    compare_with_reference(out, ref)
    assert not torn.exists() and check_folder(out, ref)["temps"] == 0


def test_stale_temporary_files_are_removed_and_nothing_else(tmp_path):
    """`stale_temp_files` names only the atomic temporaries of the run's own files."""
    out = tmp_path / "run"
    (out / "checkpoint").mkdir(parents=True)
    stale = [
        out / ".config.json.k3j_x9qa.tmp",
        out / ".best_bounce.png.00000000.tmp",
        out / "checkpoint" / ".state.json.abcdefgh.tmp",
        out / "checkpoint" / ".state-000004.npz.ABCDEFGH.tmp",
    ]
    kept = [
        out / ".notes.txt.abcdefgh.tmp",  # not a run file
        out / ".config.json.tmp",  # not an atomic temporary name
        out / ".state.json.abcdefgh.tmp",  # checkpoint names count only in checkpoint/
        out / "checkpoint" / ".history.csv.abcdefgh.tmp",
    ]
    for path in stale + kept:
        path.write_bytes(b"torn")
    assert stale_temp_files(out) == sorted(stale)
    prepare_out_dir(out, resume=True, force=False)  # what --resume does first
    assert sorted(p for p in out.rglob("*") if p.is_file()) == sorted(kept)
    for path in kept:
        path.unlink()
    (out / "checkpoint").rmdir()
    for path in stale[:2]:
        path.write_bytes(b"torn")
    prepare_out_dir(out, resume=False, force=False)  # only stale temporaries: accepted
    assert list(out.iterdir()) == []
    (out / "notes.txt").write_text("mine")
    (out / ".history.csv.abcd1234.tmp").write_text("torn")
    with pytest.raises(ConfigError, match="not empty"):
        prepare_out_dir(out, resume=False, force=False)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
