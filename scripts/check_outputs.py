"""Check that a change leaves the package's results byte for byte as they were.

Runs the three reference jobs of the regrouping issue with the gaitbounce importable here:

- `gaitbounce reproduce --out X` (table.csv, summary.json and every run's best_gait.json,
  history.csv and evaluations.csv),
- `gaitbounce evolve --seed 3 --generations 10 --out Y` (best_gait.json, history.csv,
  evaluations.csv),
- `gaitbounce classify swimming --out Z` (report.json),

then compares those files with the same jobs run by another revision of the package: a git
revision (its `src/` is exported to a temporary folder and put first on PYTHONPATH, so it runs
with the same installed dependencies) or a folder of outputs written earlier. Prints one line per
file and exits 1 if any differs.

Usage:
    python scripts/check_outputs.py --against ef077f3
    python scripts/check_outputs.py --against-dir OLD_OUTPUTS [--keep DIR]
"""

from __future__ import annotations

import argparse
import filecmp
import os
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

JOBS = {
    "reproduce": ["reproduce", "--no-progress"],
    "evolve": ["evolve", "--seed", "3", "--generations", "10", "--no-progress"],
    "classify": ["classify", "swimming"],
}
KINDS = ("efficiency", "disc_distance", "discriminability")
SEEDS = range(5)  # reproduce's default seeds
FILES = (
    "reproduce/table.csv",
    "reproduce/summary.json",
    *(
        f"reproduce/runs/{kind}/seed-{seed}/{name}"
        for kind in KINDS
        for seed in SEEDS
        for name in ("best_gait.json", "history.csv", "evaluations.csv")
    ),
    "evolve/best_gait.json",
    "evolve/history.csv",
    "evolve/evaluations.csv",
    "classify/report.json",
)


def run_jobs(out: Path, pythonpath: Path | None = None) -> None:
    """Run the three jobs into out/<job> with `python -m gaitbounce` (optionally another src)."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    for name, args in JOBS.items():
        cmd = [sys.executable, "-m", "gaitbounce", *args, "--out", str(out / name)]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")


def export_revision(revision: str, folder: Path) -> Path:
    """`src/` and `urdf/` of a git revision, extracted into `folder`; returns its `src` folder."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", revision, "src", "urdf"],
        capture_output=True,
        check=True,
    ).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder / "src"


def compare(new: Path, old: Path) -> bool:
    """Print a line per file; True when every file is byte-identical."""
    same = True
    for rel in FILES:
        a, b = new / rel, old / rel
        if not a.is_file() or not b.is_file():
            print(f"MISSING    {rel} (new: {a.is_file()}, reference: {b.is_file()})")
            same = False
        elif filecmp.cmp(a, b, shallow=False):
            print(f"identical  {rel}")
        else:
            print(f"DIFFERENT  {rel}")
            same = False
    return same


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--against", metavar="REV", help="git revision to compare with")
    group.add_argument("--against-dir", metavar="DIR", help="outputs written earlier")
    parser.add_argument("--keep", metavar="DIR", help="write this version's outputs here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="gaitbounce-check-") as tmp:
        new = Path(args.keep) if args.keep else Path(tmp) / "new"
        run_jobs(new)
        if args.against:
            old = Path(tmp) / "old"
            run_jobs(old, export_revision(args.against, Path(tmp) / "rev"))
        else:
            old = Path(args.against_dir)
        ok = compare(new, old)
    print("all identical" if ok else "outputs differ")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
