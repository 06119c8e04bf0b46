"""A run's folder: the files a run writes, what `--force` removes, stale temporaries.

`OUTPUT_FILES` and the checkpoint (`gaitbounce.evolution.checkpoint`) are everything an
`evolve` run writes into its folder (with the folder lock, `gaitbounce.files.LOCK_FILE`).
`prepare_out_dir` runs once the lock is held: it removes the run's own stale temporaries (a
kill mid-write leaves `.NAME.XXXXXXXX.tmp`), refuses a non-empty folder unless resuming or
forcing, and with `--force` removes only the run's files, a symbolic link as a link, never its
target.
"""

from __future__ import annotations

import re
from pathlib import Path

from gaitbounce import files
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.checkpoint import CHECKPOINT_DIR, NPZ_PATTERN, STATE_FILE

__all__ = ["OUTPUT_FILES", "prepare_out_dir", "stale_temp_files"]

OUTPUT_FILES = (
    "config.json",
    "history.csv",
    "evaluations.csv",
    "timings.csv",
    "best_gait.json",
    "pareto.json",
    "convergence.png",
    "best_bounce.png",
    "best_spectra.png",
    "pareto.png",
)


def prepare_out_dir(out: Path, resume: bool, force: bool) -> None:
    """Refuse a non-empty output folder unless resuming or forcing.

    With `force` the files a run writes (and its checkpoint) are removed first; other files are
    left alone.

    Raises:
        ConfigError: the folder is not empty (and neither flag), or is not a folder.

    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    for stale in stale_temp_files(out):  # left by a kill mid-write; never read
        stale.unlink(missing_ok=True)
    if resume:
        return
    if not files.is_empty_folder(out):
        if not force:
            raise ConfigError(
                f"output folder {out} is not empty; use --resume {out} to continue the run in it "
                "or --force to overwrite it"
            )
        # Only what a run writes, never through a symbolic link (a link is removed, not its
        # target); everything is checked before anything is removed.
        ck = out / CHECKPOINT_DIR
        doomed = files.written_files(out, OUTPUT_FILES)
        if ck.is_symlink():
            doomed.append(ck)
        else:
            doomed += files.written_files(ck, (STATE_FILE,), NPZ_PATTERN)
        for path in doomed:
            path.unlink()
        if ck.is_dir() and not ck.is_symlink() and not any(ck.iterdir()):
            ck.rmdir()


def stale_temp_files(out: Path) -> list[Path]:
    """Temporary files that `gaitbounce.files` left in `out` when a run was killed mid-write.

    Only the hidden temporary names of the run's own files match (`.history.csv.XXXXXXXX.tmp`,
    `checkpoint/.state-000004.npz.XXXXXXXX.tmp`, ...); anything else in the folder is left alone.

    """
    pattern = re.compile(r"\.(?P<target>.+)\.[A-Za-z0-9_]{8}\.tmp")
    found = []
    for folder, names, npz in (
        (out, OUTPUT_FILES, False),
        (out / CHECKPOINT_DIR, (STATE_FILE,), True),
    ):
        if not folder.is_dir() or folder.is_symlink():
            continue
        for path in folder.iterdir():
            match = pattern.fullmatch(path.name)
            if match and (
                match["target"] in names or (npz and NPZ_PATTERN.fullmatch(match["target"]))
            ):
                found.append(path)
    return sorted(found)
