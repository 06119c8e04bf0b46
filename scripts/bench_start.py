"""Time the start of `gaitbounce evaluate swimming`: the first run after an install, and later ones.

Usage: python scripts/bench_start.py [--repo PATH] [--runs N]

`measure_start(repo_root)` clones the repository (`git clone`, so its committed HEAD) into a
temporary folder and runs `python -m gaitbounce evaluate swimming` there with the current
interpreter, the clone's `src` first on PYTHONPATH and numba's cache in a fresh, empty folder
(NUMBA_CACHE_DIR), as a fresh install would: `cold_cli_s` is the wall time of that first run,
`warm_cli_s` the best of `runs` runs after it. Python
writes bytecode next to the clone's sources as it does after a normal install
(PYTHONDONTWRITEBYTECODE is unset for the runs). The command scores one gait, so its loops run
as Python (`gaitbounce.jit`); `cold_compiled_cli_s` / `warm_compiled_cli_s` time the same
command with `--rate-hz 1001`, a rate at which it keeps numba, right after (the numba cache
still empty: the compile a first `evolve` pays too) and once warm. `import_s` is the best wall
time of `import gaitbounce.cli`, `python_s` that of an empty interpreter; `*_cpu_s` are the
runs' CPU seconds (user + system), steadier than wall time on a shared machine. Prints one JSON
line.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMAND = ("evaluate", "swimming")
COMPILED = ("--rate-hz", "1001")  # past `cli.MAX_PYTHON_SAMPLES_PER_RAD`: it keeps numba


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float, bytes]:
    """(wall s, CPU s, stdout) of one child process; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {done.stderr.decode(errors='replace')}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


def _best(args: list[str], cwd: Path, env: dict[str, str], runs: int) -> tuple[float, float]:
    """Best wall and best CPU seconds of `runs` runs."""
    times = [_run(args, cwd, env)[:2] for _ in range(runs)]
    return min(t[0] for t in times), min(t[1] for t in times)


def measure_start(repo_root: str | Path, runs: int = 5) -> dict:
    """Cold and warm wall times of `gaitbounce evaluate swimming` from a fresh clone, s.

    Returns a dict with `cold_cli_s`, `warm_cli_s`, `cold_compiled_cli_s`,
    `warm_compiled_cli_s`, `import_s`, `python_s`, the first two's CPU
    seconds (`cold_cli_cpu_s`, `warm_cli_cpu_s`), the clone's commit and the SHA-256 of the
    command's output (the same for the cold and the warm runs, else RuntimeError).
    """
    root = Path(repo_root).resolve()
    with tempfile.TemporaryDirectory(prefix="gaitbounce-start-") as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(
            ["git", "clone", "--quiet", "--no-hardlinks", str(root), str(clone)], check=True
        )
        commit = subprocess.run(
            ["git", "-C", str(clone), "rev-parse", "--short", "HEAD"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        cache = Path(tmp) / "numba-cache"
        cache.mkdir()
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPATH"] = os.pathsep.join(
            [str(clone / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]
        )
        env["NUMBA_CACHE_DIR"] = str(cache)
        cli = [sys.executable, "-m", "gaitbounce", *COMMAND]
        cold, cold_cpu, output = _run(cli, clone, env)
        warm_runs = [_run(cli, clone, env) for _ in range(runs)]
        if any(out != output for _, _, out in warm_runs):
            raise RuntimeError("the warm runs printed something else than the cold run")
        compiled = [*cli, *COMPILED]
        cold_compiled = _run(compiled, clone, env)[0]
        warm_compiled = _best(compiled, clone, env, runs)[0]
        imported = _best([sys.executable, "-c", "import gaitbounce.cli"], clone, env, runs)
        bare = _best([sys.executable, "-c", "pass"], clone, env, runs)
    return {
        "command": "gaitbounce " + " ".join(COMMAND),
        "commit": commit,
        "cold_cli_s": round(cold, 3),
        "warm_cli_s": round(min(w for w, _, _ in warm_runs), 3),
        "cold_cli_cpu_s": round(cold_cpu, 3),
        "warm_cli_cpu_s": round(min(c for _, c, _ in warm_runs), 3),
        "cold_compiled_cli_s": round(cold_compiled, 3),
        "warm_compiled_cli_s": round(warm_compiled, 3),
        "import_s": round(imported[0], 3),
        "python_s": round(bare[0], 3),
        "runs": runs,
        "output_sha256": hashlib.sha256(output).hexdigest(),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--repo",
        default=str(Path(__file__).resolve().parents[1]),
        help="repository to clone (default: this one)",
    )
    parser.add_argument("--runs", type=int, default=5, help="warm runs (best is reported)")
    args = parser.parse_args()
    print(json.dumps(measure_start(args.repo, runs=args.runs)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
