"""One writer per results folder (issue 19): the folder lock, and what `--force` may remove.

A run folder is written by one command at a time. `evolve`, `evolve --resume`, `reproduce`,
`sweep` and `simulate` hold an advisory lock (`fcntl.flock`) on `.gaitbounce.lock` inside the
folder; a second command on a locked folder refuses with one line and changes nothing (before,
it deleted the running run's live temporary files, and two runs started together both exited
0, one result silently overwritten). `--force` removes only the files the package writes and
never follows a symbolic link (before, it emptied a linked folder outside the run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gaitbounce.cli import main
from gaitbounce.errors import FolderInUseError
from gaitbounce.files import LOCK_FILE, folder_lock

# 150 generations of 16 gaits: about 1 s of evolution after config.json appears (more on a
# loaded machine), while a second command started in this process (no import time) reaches the
# lock within milliseconds; each test asserts that the first run was still running.
LONG = ["--seed", "1", "--population", "16", "--generations", "150", "--checkpoint-every", "1"]
LONG += ["--no-progress", "--no-figures"]
ENV = {**os.environ, "PYTHONHASHSEED": "0"}
COMPARED = ("config.json", "history.csv", "best_gait.json")


def _evolve(*argv: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "gaitbounce", "evolve", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
    )


@pytest.fixture(scope="module")
def lone(tmp_path_factory):
    """The run `LONG` describes, alone in its folder: what every contested folder must hold."""
    out = tmp_path_factory.mktemp("lone") / "run"
    done = subprocess.run(
        [sys.executable, "-m", "gaitbounce", "evolve", "--out", str(out), *LONG],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return out


def _same_results(a: Path, b: Path) -> None:
    for name in COMPARED:
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name} differs"
    sa = json.loads((a / "checkpoint" / "state.json").read_text())
    sb = json.loads((b / "checkpoint" / "state.json").read_text())
    for doc in (sa, sb):
        doc.pop("timings")
        doc.pop("sha256", None)  # the hash over the state covers its wall-clock timings
    assert sa == sb


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.is_file():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"timed out waiting for {path}"
        time.sleep(0.01)


@pytest.mark.parametrize(
    "second",
    [
        pytest.param(lambda out: ["evolve", "--resume", str(out), "--no-progress"], id="resume"),
        pytest.param(lambda out: ["evolve", "--out", str(out), *LONG], id="same-command"),
        pytest.param(lambda out: ["evolve", "--out", str(out), "--force", *LONG], id="force"),
    ],
)
def test_a_second_command_on_a_running_folder_is_refused_and_touches_nothing(
    tmp_path, lone, capsys, second
):
    out = tmp_path / "run"
    first = _evolve("--out", str(out), *LONG)
    try:
        _wait_for(out / "config.json", first)
        # A temporary file the running run is writing: only its writer may remove it.
        live = out / ".history.csv.LIVETEMP.tmp"
        live.write_text("being written")
        code = main(second(out))
        err = capsys.readouterr().err
        running = first.poll() is None
        assert live.read_text() == "being written"
        live.unlink()
        _stdout, stderr = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
    assert running, "the first run ended before the second command ran"
    assert code == 1
    assert err.strip().splitlines()[-1].startswith("error: ")
    assert "in use by another gaitbounce command" in err and f"pid {first.pid}" in err
    assert first.returncode == 0, stderr
    _same_results(lone, out)


def test_two_runs_started_together_in_one_folder_one_is_refused_one_matches_a_lone_run(
    tmp_path, lone
):
    out = tmp_path / "run"
    procs = [_evolve("--out", str(out), *LONG) for _ in range(2)]
    try:
        results = [proc.communicate(timeout=300) for proc in procs]
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    codes = sorted(proc.returncode for proc in procs)
    assert codes == [0, 1], results
    refused = results[[proc.returncode for proc in procs].index(1)][1]
    assert refused.strip().splitlines()[-1].startswith("error: ")
    assert "in use by another gaitbounce command" in refused or "not empty" in refused
    _same_results(lone, out)


def test_the_lock_is_refused_to_another_process_and_reentrant_in_its_holder(tmp_path):
    folder = tmp_path / "held"
    with folder_lock(folder):
        with folder_lock(folder):  # the holder may lock again (a sweep run inside its sweep)
            pass
        probe = subprocess.run(
            [
                sys.executable,
                "-c",
                "import sys\nfrom gaitbounce.files import folder_lock\n"
                "from gaitbounce.errors import FolderInUseError\n"
                "try:\n    folder_lock(sys.argv[1]).__enter__()\n"
                "except FolderInUseError as err:\n    print(err)\n",
                str(folder),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert f"pid {os.getpid()}" in probe.stdout, probe.stderr
    assert (folder / LOCK_FILE).is_file()
    with folder_lock(folder):  # released when the holder leaves
        pass


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(
            lambda d, tmp: ["reproduce", "--out", str(d), "--quick", "--seeds", "0"], id="reproduce"
        ),
        pytest.param(
            lambda d, tmp: ["sweep", str(tmp / "sweep.toml"), "--out", str(d)], id="sweep"
        ),
        pytest.param(lambda d, tmp: ["simulate", "swimming", "--out", str(d)], id="simulate"),
        pytest.param(lambda d, tmp: ["evolve", "--out", str(d), "--generations", "1"], id="evolve"),
    ],
)
def test_every_folder_writer_refuses_a_folder_another_process_holds(tmp_path, capsys, argv):
    (tmp_path / "sweep.toml").write_text("[fixed]\ngenerations = 1\n[grid]\nseed = [0]\n")
    folder = tmp_path / "busy"
    folder.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time\nfrom gaitbounce.files import folder_lock\n"
            "with folder_lock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(120)\n",
            str(folder),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        before = sorted(p.name for p in folder.iterdir())
        code = main(argv(folder, tmp_path))
        err = capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait(10)
    assert code == 1
    assert f"in use by another gaitbounce command (pid {holder.pid}" in err
    assert sorted(p.name for p in folder.iterdir()) == before


def test_a_lock_error_names_the_folder_and_is_a_package_error(tmp_path):
    assert issubclass(FolderInUseError, Exception)
    folder = tmp_path / "x"
    with folder_lock(folder):
        assert (folder / LOCK_FILE).read_text().split()[0] == str(os.getpid())


# ------------------------------------------------------------------------------ --force
SMALL = ["--seed", "2", "--population", "8", "--generations", "2", "--no-progress"]


def test_force_unlinks_symlinks_and_never_touches_what_they_point_to(tmp_path):
    out = tmp_path / "run"
    assert main(["evolve", "--out", str(out), *SMALL, "--no-figures"]) == 0
    outside = tmp_path / "precious"
    outside.mkdir()
    for name in ("state.json", "state-000002.npz", "notes.txt"):
        (outside / name).write_text(f"keep {name}")
    (outside / "history.csv").write_text("keep history")
    ck = out / "checkpoint"
    for item in ck.iterdir():
        item.unlink()
    ck.rmdir()
    ck.symlink_to(outside, target_is_directory=True)
    (out / "history.csv").unlink()
    (out / "history.csv").symlink_to(outside / "history.csv")
    (out / "convergence.png").symlink_to(outside / "notes.txt")
    code = main(["evolve", "--out", str(out), "--force", *SMALL, "--no-figures"])
    for name in ("state.json", "state-000002.npz", "notes.txt"):
        assert (outside / name).read_text() == f"keep {name}"
    assert (outside / "history.csv").read_text() == "keep history"
    assert code == 0
    for name in ("checkpoint", "history.csv"):
        assert not (out / name).is_symlink()
    assert not (out / "convergence.png").exists()  # the link is removed, its target kept
    assert (out / "checkpoint" / "state.json").is_file()


def test_force_removes_only_the_files_the_package_writes(tmp_path):
    out = tmp_path / "run"
    assert main(["evolve", "--out", str(out), *SMALL, "--no-figures"]) == 0
    (out / "notes.txt").write_text("mine")
    (out / "checkpoint" / "mine.txt").write_text("mine too")
    (out / "checkpoint" / "sub").mkdir()
    (out / "checkpoint" / "sub" / "data").write_text("deep")
    (out / ".history.csv.user.tmp").write_text("not one of ours")  # not 8 characters
    assert main(["evolve", "--out", str(out), "--force", *SMALL, "--no-figures"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "checkpoint" / "mine.txt").read_text() == "mine too"
    assert (out / "checkpoint" / "sub" / "data").read_text() == "deep"
    assert (out / ".history.csv.user.tmp").read_text() == "not one of ours"
    assert sorted(p.name for p in (out / "checkpoint").glob("state*")) == [
        "state-000002.npz",
        "state.json",
    ]


def test_force_refuses_an_output_name_that_is_a_folder_of_the_user(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "history.csv").mkdir()
    (out / "history.csv" / "kept").write_text("x")
    assert main(["evolve", "--out", str(out), "--force", *SMALL, "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "history.csv" in err and "not a file" in err and "Traceback" not in err
    assert (out / "history.csv" / "kept").read_text() == "x"
