"""`gaitbounce sweep`: a grid of evolution runs on Dask (see `gaitbounce.evolution.sweep`)."""

from __future__ import annotations

import argparse

from gaitbounce.commands import Command, int_at_least


def _add_sweep(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sweep_file", metavar="SWEEP.toml", help="the sweep: [fixed] and [grid]")
    parser.add_argument(
        "--out", metavar="DIR", required=True, help="sweep folder (re-run to resume)"
    )
    parser.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        default=None,
        help="use this running Dask scheduler (default: start a local cluster on 127.0.0.1)",
    )
    parser.add_argument(
        "--workers",
        type=int_at_least(1),
        metavar="N",
        default=None,
        help="worker processes of the local cluster (default: min(CPUs, runs to do))",
    )
    parser.add_argument("--figures", action="store_true", help="write each run's PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run_sweep(args: argparse.Namespace) -> int:
    from gaitbounce.errors import GaitbounceError
    from gaitbounce.evolution.sweep import load_sweep, run_sweep

    spec = load_sweep(args.sweep_file)
    print(f"{len(spec.runs)} run(s) in {args.sweep_file}: " + _axes_text(spec.axes))
    result = run_sweep(
        spec,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        figures=args.figures,
        progress=not args.no_progress,
        log=print,
    )
    done, failed = result.count("done"), result.count("failed")
    print(
        f"{done} done ({result.skipped} already finished), {failed} failed, "
        f"{result.count('pending')} pending"
    )
    out = result.out_dir
    print(f"wrote {out / 'summary.csv'}, summary_by_config.csv, summary.png")
    for o in result.outcomes:
        if o.status == "failed":
            print(f"  failed {o.run.id}: {o.error}")
    if failed:
        raise GaitbounceError(
            f"{failed} of {len(result.outcomes)} runs failed (errors in {out}/runs/<id>/error.txt);"
            " run the same command again to retry them"
        )
    return 0


def _axes_text(axes: dict) -> str:
    return " x ".join(f"{len(v)} {k}" for k, v in axes.items())


COMMANDS: list[Command] = [
    (
        "sweep",
        "run a grid of evolutions (seeds x objectives x soils x robots) on Dask",
        _add_sweep,
        _run_sweep,
    ),
]
