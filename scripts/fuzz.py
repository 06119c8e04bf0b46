"""Long fuzz run of every target (tests/fuzz_targets.py, issue 9; tests/fuzz_untrusted.py, 19).

Usage: python scripts/fuzz.py [--cases N] [--targets urdf,gait,...] [--seed S]

Each target runs in its own child process, so that a C++ abort (SIGABRT from Pinocchio or
Coal), a segfault or a hang is seen as a failed target with its signal, not as a dead fuzzer.
Prints one line per target: cases tried, outcome counts, seconds; exits 1 if any target fails.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ("urdf", "gait", "soils", "settings", "config", "evaluate", "cli")
TARGETS += ("tree", "tamper", "unicode", "extreme")  # issue 19: tests/fuzz_untrusted.py


def run_target(name: str, cases: int, seed: int) -> dict[str, object]:
    """Run `cases` examples of one target in this process; return counts of the outcomes."""
    sys.path.insert(0, str(ROOT))
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hseed
    from tests import fuzz_targets as ft
    from tests import fuzz_untrusted as fu

    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import default_soils

    warnings.simplefilter("error", RuntimeWarning)  # a NaN born anywhere fails the case
    outcomes: Counter[str] = Counter()
    with ft.scratch_folder() as folder:
        robot = Robot.default()
        soils = default_soils()
        strategies = {
            "urdf": (ft.urdf_texts(), lambda x: ft.check_urdf_text(x, folder)),
            "gait": (ft.gait_documents(), lambda x: ft.check_gait_document(x, folder, robot)),
            "soils": (ft.soil_files(), lambda x: ft.check_soil_file(*x, folder)),
            "settings": (ft.settings_mappings, ft.check_settings),
            "config": (ft.config_files(), lambda x: ft.check_config_file(x, folder)),
            "evaluate": (
                ft.evaluation_inputs(),
                lambda x: ft.check_evaluation(*x, robot, soils),
            ),
        }
        strategies["tree"] = (fu.urdf_trees(), fu.check_urdf_tree)
        strategies["unicode"] = (fu.unicode_names(), lambda x: fu.check_unicode_name(x, folder))
        strategies["extreme"] = (fu.extreme_inputs(), lambda x: fu.check_extreme(x, folder, robot))
        if name == "tamper":
            base = fu.make_base_run(folder)
            strategies["tamper"] = (
                fu.tamperings(base),
                lambda x: fu.check_tampering(x, base, folder),
            )
        if name == "cli":
            files = ft.CliFiles(folder)
            strategy, check = ft.cli_argvs(files), ft.check_cli
        else:
            strategy, check = strategies[name]

        @hseed(seed)
        @settings(
            max_examples=cases,
            deadline=None,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        @given(strategy)
        def run(value):
            outcomes[str(check(value))] += 1

        run()
    return {"target": name, "cases": ft.COUNTS[name], "outcomes": dict(outcomes)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=2000, help="examples per target")
    parser.add_argument("--targets", default=",".join(TARGETS))
    parser.add_argument("--seed", type=int, default=9)
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(run_target(args.worker, args.cases, args.seed)))
        return 0
    failed = 0
    total = 0
    print(f"{'target':<10} {'cases':>7} {'seconds':>8}  outcomes")
    for name in args.targets.split(","):
        start = time.perf_counter()
        child = subprocess.run(
            [sys.executable, __file__, "--worker", name, "--cases", str(args.cases)]
            + ["--seed", str(args.seed)],
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        seconds = time.perf_counter() - start
        if child.returncode != 0:
            failed += 1
            how = f"signal {-child.returncode}" if child.returncode < 0 else "a failing case"
            print(f"{name:<10} FAILED with {how} after {seconds:.0f} s")
            noise = ("Error:   ", "         at line")  # urdfdom's console messages
            lines = [line for line in child.stderr.splitlines() if not line.startswith(noise)]
            print("\n".join(line[:400] for line in lines)[-6000:])
            continue
        report = json.loads(child.stdout.strip().splitlines()[-1])
        total += report["cases"]
        outcomes = ", ".join(f"{k}: {v}" for k, v in sorted(report["outcomes"].items()))
        print(f"{name:<10} {report['cases']:>7} {seconds:>8.1f}  {outcomes}")
    print(f"{'total':<10} {total:>7}  ({failed} target(s) failed)")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
