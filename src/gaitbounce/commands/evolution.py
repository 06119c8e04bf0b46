"""`gaitbounce evolve` (one GA run) and `gaitbounce reproduce` (the paper's Fig. 6 experiment)."""

from __future__ import annotations

import argparse

from gaitbounce.commands import (
    Command,
    add_model_options,
    add_soils_option,
    add_urdf_option,
    add_workers_option,
    int_at_least,
    model_overrides,
)
from gaitbounce.files import number_text


def _add_budget(parser: argparse.ArgumentParser) -> None:
    from gaitbounce.evolution.config import INT_MINIMUMS
    from gaitbounce.evolution.ga import MIN_POPULATION
    from gaitbounce.limits import MAX_POPULATION

    low = INT_MINIMUMS
    parser.add_argument(
        "--population",
        type=int_at_least(MIN_POPULATION, MAX_POPULATION),
        default=None,
        help="individuals per generation (48)",
    )
    parser.add_argument(
        "--generations",
        type=int_at_least(low["generations"]),
        default=None,
        help="generations after the first (60)",
    )
    parser.add_argument(
        "--seed", type=int_at_least(low["seed"]), default=None, help="random seed (0)"
    )
    parser.add_argument(
        "--max-evaluations",
        type=int_at_least(low["max_evaluations"]),
        default=None,
        help="stop after N evaluations",
    )
    parser.add_argument(
        "--stall",
        type=int_at_least(low["stall_generations"]),
        default=None,
        help="stop after N generations without gain",
    )
    parser.add_argument(
        "--checkpoint-every",
        type=int_at_least(low["checkpoint_every"]),
        default=None,
        help="checkpoint every K gens (5)",
    )
    parser.add_argument(
        "--config",
        metavar="FILE.toml",
        default=None,
        help="settings file (see docs/evolution.md; its relative paths are read from its folder)",
    )
    add_soils_option(parser)
    add_model_options(parser)
    add_urdf_option(parser)
    parser.add_argument("--force", action="store_true", help="overwrite a non-empty --out")
    add_workers_option(parser, "evaluating each generation")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


FLAGS = {
    "objective": "--objective",
    "soils": "--soils",
    "soil_file": "--soil-file",
    "population": "--population",
    "generations": "--generations",
    "seed": "--seed",
    "max_evaluations": "--max-evaluations",
    "stall_generations": "--stall",
    "checkpoint_every": "--checkpoint-every",
    "urdf": "--urdf",
    "allow_outside_meshes": "--allow-outside-meshes",
}
"""The command-line flag of each `RunConfig` setting `_overrides` reads."""

EVALUATOR_FLAGS = {"sample_rate_hz": "--rate-hz", "joint_speed_rad_s": "--joint-speed"}
"""The flag of each `evaluator` setting `_overrides` reads (`model_overrides`)."""


def _flag_names(key: str, value: object) -> list[str]:
    """The flags that set `key` (`evaluator`: those of its keys in `value`)."""
    if key == "evaluator" and isinstance(value, dict):
        return [EVALUATOR_FLAGS[k] for k in value]
    return [FLAGS[key]]


def _flag_argv(key: str, value: object) -> list[str]:
    """Setting `key` = `value` as the flags that give it (`evaluator`: its own flags)."""
    if key == "evaluator" and isinstance(value, dict):
        return [text for k, v in value.items() for text in (EVALUATOR_FLAGS[k], str(v))]
    return [FLAGS[key]] if value is True else [FLAGS[key], str(value)]


def _add_resume(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--resume",
        metavar="DIR",
        nargs="?",
        const="",
        default=None,
        help=f"continue the {what} in DIR (--resume DIR, or --out DIR --resume: the same on "
        "evolve and reproduce); --generations, --max-evaluations or --stall may extend it",
    )


def _out_and_resume(args: argparse.Namespace) -> tuple[str, bool]:
    """(output folder, resuming) from `--out DIR` and `--resume [DIR]`.

    Raises:
        ConfigError: no folder, or `--resume DIR` with another `--out`.

    """
    from pathlib import Path

    from gaitbounce.errors import ConfigError

    if args.resume:
        if args.out and Path(args.out).resolve() != Path(args.resume).resolve():
            raise ConfigError("--resume DIR continues the run in DIR; do not give another --out")
        return args.resume, True
    if not args.out:
        raise ConfigError("--out DIR is required (or --resume DIR)")
    return args.out, args.resume is not None


def _flags(args: argparse.Namespace, keys=None) -> list[str]:
    """The setting flags given on the command line (all, or those of `keys`), as argv."""
    argv = []
    for key, value in _overrides(args).items():
        if value is None or (keys is not None and key not in keys):
            continue
        argv += _flag_argv(key, value)
    if keys is None and args.config:
        argv += ["--config", args.config]
    return argv


def _report_interrupt(
    stop: BaseException, resumable: bool, again: list[str], resume: list[str]
) -> int:
    """Say what a Ctrl-C kept and the exact command that goes on; the exit code (130).

    `resumable`: whether `resume` works when `stop` does not say (a Ctrl-C outside a run).
    """
    import shlex
    import sys

    from gaitbounce.evolution.runner import RunInterrupted

    run = stop if isinstance(stop, RunInterrupted) else None
    if run is not None and run.generation is not None:
        kept = ", ".join(run.written).replace("best_gait.json", "best_gait.json (the best so far)")
        print(
            f"interrupted after generation {run.generation}: wrote {kept} in {run.out_dir}",
            file=sys.stderr,
        )
    elif not (run.resumable if run is not None else resumable):
        print("interrupted before the run started: nothing written", file=sys.stderr)
        print(f"start it again with: {shlex.join(again)}", file=sys.stderr)
        return 130
    elif run is not None:
        print(
            f"interrupted before a new generation of the run in {run.out_dir} finished: "
            "nothing new to keep",
            file=sys.stderr,
        )
    else:
        print("interrupted: every finished run is kept", file=sys.stderr)
    print(f"resume with: {shlex.join(resume)}", file=sys.stderr)
    return 130


def _overrides(args: argparse.Namespace) -> dict:
    return {
        "objective": getattr(args, "objective", None),
        "soils": args.soils,
        "soil_file": args.soil_file,
        "population": args.population,
        "generations": args.generations,
        "seed": args.seed,
        "max_evaluations": args.max_evaluations,
        "stall_generations": args.stall,
        "checkpoint_every": args.checkpoint_every,
        "urdf": args.urdf,
        "allow_outside_meshes": True if getattr(args, "allow_outside_meshes", False) else None,
        "evaluator": model_overrides(args) or None,  # merged into the file's [evaluator]
    }


# ------------------------------------------------------------------------------- evolve
def _add_evolve(parser: argparse.ArgumentParser) -> None:
    from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES

    def objective(text: str) -> str:
        """A built-in objective's name or a plug-in's MODULE:FUNCTION; else "did you mean"."""
        from gaitbounce.errors import did_you_mean
        from gaitbounce.evolution.plugin import is_plugin_name

        if text in EVOLVE_OBJECTIVES or is_plugin_name(text):
            return text
        builtin = [name for name in EVOLVE_OBJECTIVES if not is_plugin_name(name)]
        raise argparse.ArgumentTypeError(
            f"invalid choice {text!r}{did_you_mean(text, builtin)}; choose from "
            f"{', '.join(builtin)}, or give a plug-in MODULE:FUNCTION"
        )

    parser.add_argument(
        "--objective",
        type=objective,
        default=None,
        metavar="NAME",
        help="what to evolve for (default disc+distance): "
        + "; ".join(f"{k}: {v.help}" for k, v in EVOLVE_OBJECTIVES.items())
        + "; or MODULE:FUNCTION, a plug-in (docs/evolution.md)",
    )
    parser.add_argument(
        "--out", metavar="DIR", default=None, help="output folder (or: --resume DIR)"
    )
    _add_resume(parser, "run")
    parser.add_argument(
        "--accept-modified",
        action="store_true",
        help="with --resume: continue although config.json or the checkpoint was edited "
        "(recorded in config.json; the content is still validated)",
    )
    _add_budget(parser)


def _run_evolve(args: argparse.Namespace) -> int:
    import os
    from pathlib import Path

    from gaitbounce.errors import ConfigError
    from gaitbounce.evolution.config import (
        RESUME_CHANGEABLE,
        load_run_config,
        resolve_config,
        with_overrides,
    )
    from gaitbounce.evolution.runner import run_evolution

    folder, resuming = _out_and_resume(args)
    out = Path(folder)
    overrides = _overrides(args)
    ends = {k: v for k, v in overrides.items() if k in RESUME_CHANGEABLE and v is not None}
    if resuming:
        given = [
            flag
            for k, v in overrides.items()
            if v is not None and k not in ends
            for flag in _flag_names(k, v)
        ]
        given += ["--config"] * bool(args.config) + ["--force"] * bool(args.force)
        if given:
            raise ConfigError(
                f"--resume continues with the run's saved settings (only --generations, "
                f"--max-evaluations and --stall may change); drop {', '.join(given)}"
            )
        if not os.path.lexists(out / "config.json"):
            raise ConfigError(f"nothing to resume in {out}: no config.json")
        config = with_overrides(load_run_config(out), **ends) if ends else None
    else:
        config = resolve_config(args.config, overrides)
        if args.accept_modified:
            raise ConfigError("--accept-modified continues an edited run: use it with --resume")
    tail = ["--no-figures"] * args.no_figures + ["--workers", str(args.workers)] * (
        args.workers > 1
    )
    ends_now = _flags(args, ends) if resuming else []  # a new run's config.json has them
    resume = ["gaitbounce", "evolve", "--resume", folder, *ends_now, *tail]
    again = ["gaitbounce", "evolve", "--out", folder, *_flags(args), *tail]
    try:
        result = run_evolution(
            config,
            out,
            resume=resuming,
            force=args.force,
            progress=not args.no_progress,
            figures=not args.no_figures,
            log=print,
            workers=args.workers,
            accept_modified=args.accept_modified,
        )
    except KeyboardInterrupt as stop:
        return _report_interrupt(stop, (out / "config.json").is_file(), again, resume)
    o = result.objectives
    print(
        f"{result.reason} reached: generation {result.generation}, {result.evaluations} evaluations"
    )
    print(
        f"best gait: discriminability {o['discriminability']:.4e} rad^2, "
        f"distance {number_text('{:.1f}', o['distance'] * 1e3)} mm/cycle, "
        f"probe {o['probe'] * 1e6:.1f} mm^2, energy {o['energy']:.3f} J, "
        f"efficiency {number_text('{:.1f}', o['efficiency'] * 1e3)} mm/J"
    )
    beyond = result.best.metadata.get("eq1_out_of_range_samples", {})
    for soil, count in beyond.items():
        if count:
            print(f"  beyond Eq. 1's range on {soil}: {count} samples; its pairs add 0 to Eq. 5")
    if result.front:
        print(f"Pareto front: {len(result.front)} gaits in {out / 'pareto.json'}")
    print(f"wrote {out / 'best_gait.json'}, history.csv, config.json and figures in {out}")
    return 0


# ------------------------------------------------------------------------------- reproduce
def _add_reproduce(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out", metavar="DIR", default=None, help="output folder (or: --resume DIR)"
    )
    _add_resume(parser, "experiment (its unfinished runs; missing ones start)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a small budget (population 16, 8 generations) for smoke tests",
    )
    parser.add_argument(
        "--seeds",
        type=int_at_least(0),
        nargs="+",
        default=None,
        metavar="S",
        help="seeds of the experiment, each run for the three gait kinds (default 0 1 2 3 4; "
        "--seed S is the same as --seeds S)",
    )
    parser.add_argument(
        "--no-simulate",
        action="store_true",
        help="skip playing the best gaits in MuJoCo (the table's 'MuJoCo advance' column)",
    )
    _add_budget(parser)


def _run_reproduce(args: argparse.Namespace) -> int:
    from gaitbounce.errors import ConfigError
    from gaitbounce.evolution.config import resolve_config
    from gaitbounce.evolution.reproduce import DEFAULT_SEEDS, reproduce

    overrides = _overrides(args)
    if args.quick:
        overrides["population"] = overrides["population"] or 16
        overrides["generations"] = overrides["generations"] or 8
    if args.seed is not None and args.seeds is not None:
        raise ConfigError("give --seed S or --seeds S [S ...], not both")
    seeds = (
        DEFAULT_SEEDS if args.seed is None and args.seeds is None else (args.seeds or [args.seed])
    )
    folder, resuming = _out_and_resume(args)
    base = resolve_config(args.config, overrides)
    options = ["--seeds", *map(str, args.seeds)] if args.seeds else []
    options += _flags(args) + ["--quick"] * args.quick + ["--no-simulate"] * args.no_simulate
    options += ["--no-figures"] * args.no_figures + ["--workers", str(args.workers)] * (
        args.workers > 1
    )
    try:
        result = reproduce(
            folder,
            base,
            seeds=tuple(seeds),
            resume=resuming,
            force=args.force,
            progress=not args.no_progress,
            figures=not args.no_figures,
            log=print,
            simulate=not args.no_simulate,
            workers=args.workers,
        )
    except KeyboardInterrupt as stop:
        resume = ["gaitbounce", "reproduce", "--resume", folder, *options]
        return _report_interrupt(stop, True, resume, resume)  # missing runs start afresh
    print((result.out_dir / "table.md").read_text(encoding="utf-8"), end="")
    figs = "" if args.no_figures else "fig6_spectra.png, bounce_curves.png, "
    print(f"wrote {figs}table.md, table.csv, summary.json in {result.out_dir}")
    return 0


COMMANDS: list[Command] = [
    (
        "evolve",
        "evolve a gait with the genetic algorithm (checkpoints, --resume)",
        _add_evolve,
        _run_evolve,
    ),
    (
        "reproduce",
        "the paper's Fig. 6 experiment: evolve three gait kinds, compare their spectra",
        _add_reproduce,
        _run_reproduce,
    ),
]
