"""`gaitbounce classify` and `gaitbounce classify-study`: terrain classification from gait bounce.

`classify` trains the paper's classifier (spectra -> LDA -> nearest terrain centroid) on noisy
simulated trials of one gait and scores it on fresh trials; `classify-study` measures accuracy
against sensor noise for several gaits (the swimming and probe presets plus gait files).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

from gaitbounce.commands import (
    Command,
    add_cycle_option,
    add_model_options,
    add_soils_option,
    add_urdf_option,
    add_workers_option,
    cycle_text,
    evaluator_settings,
    gait_cycle,
    int_at_least,
    load_gait,
    load_robot,
    load_soils_arg,
    number_in,
)
from gaitbounce.errors import ConfigError
from gaitbounce.files import write_or_raise

if TYPE_CHECKING:
    from gaitbounce.model.gait import Gait

DEFAULT_TRIALS = 100
DEFAULT_STUDY_NOISE_DEG = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
DEFAULT_STUDY_PRESETS = ("swimming", "probe")
MIN_TRIALS = 2
"""Fewest training (and test) trials per soil: the classifier needs a spread within each soil."""


# ------------------------------------------------------------------------------- helpers
def _add_noise_deg(parser: argparse.ArgumentParser, flag: str, help_text: str) -> None:
    """A sensor noise level flag, deg (the sensing modules load with the command's options)."""
    from gaitbounce.sensing.noise import DEFAULT_SENSOR_NOISE_DEG, MAX_SENSOR_NOISE_DEG

    parser.add_argument(
        flag,
        type=number_in(0.0, MAX_SENSOR_NOISE_DEG, "deg"),
        default=DEFAULT_SENSOR_NOISE_DEG,
        help=f"{help_text} (default {DEFAULT_SENSOR_NOISE_DEG})",
    )


def _add_noise_options(parser: argparse.ArgumentParser, sensor: bool = True) -> None:
    from gaitbounce.sensing import noise
    from gaitbounce.sensing.classify import CLASSIFIERS, FEATURES

    if sensor:
        _add_noise_deg(parser, "--noise-deg", "sensor noise sigma on the pitch, deg")
    parser.add_argument(
        "--soil-var",
        type=number_in(0.0, noise.MAX_SOIL_VARIABILITY),
        default=noise.DEFAULT_SOIL_VARIABILITY,
        help="per-trial soil variability v: the log-normal sigma of the soil's stiffness, or "
        f"(--soil-model independent) U(1-v, 1+v) on n, k_c, k_phi (default "
        f"{noise.DEFAULT_SOIL_VARIABILITY})",
    )
    parser.add_argument(
        "--soil-model",
        choices=noise.SOIL_MODELS,
        default=noise.SOIL_MODELS[0],
        help="how a trial's soil patch varies (default stiffness; docs/classification.md)",
    )
    parser.add_argument(
        "--cycles",
        type=int_at_least(1, noise.MAX_CYCLES),
        default=noise.DEFAULT_CYCLES,
        help=f"cycles per trial, which vote (default {noise.DEFAULT_CYCLES})",
    )
    parser.add_argument(
        "--classifier",
        choices=CLASSIFIERS,
        default="paper",
        help="the paper's LDA + nearest centroid (default), an RBF SVM or k-NN",
    )
    parser.add_argument(
        "--features",
        choices=FEATURES,
        default="spectrum",
        help="spectrum amplitudes (default), their log10, or power",
    )
    parser.add_argument(
        "--jitter-ms",
        type=number_in(0.0, noise.MAX_TIMING_JITTER_S * 1000, "ms"),
        default=noise.DEFAULT_TIMING_JITTER_S * 1000,
        help=f"sample-time jitter sigma, ms (default {noise.DEFAULT_TIMING_JITTER_S * 1000:g})",
    )
    parser.add_argument(
        "--trials",
        type=int_at_least(MIN_TRIALS),
        default=DEFAULT_TRIALS,
        help=f"training and test trials per soil, each (default {DEFAULT_TRIALS})",
    )
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="random seed (default 0)")
    add_soils_option(parser)
    add_cycle_option(parser)
    add_model_options(parser)
    add_urdf_option(parser, gait=True)


def _noise(args: argparse.Namespace, sensor_deg: float):
    from gaitbounce.sensing.noise import NoiseSettings

    return NoiseSettings(
        sensor_noise_deg=sensor_deg,
        soil_variability=args.soil_var,
        timing_jitter_s=args.jitter_ms / 1000.0,
        soil_model=args.soil_model,
        cycles=args.cycles,
    )


# ------------------------------------------------------------------------------- classify
def _add_classify(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gait", metavar="GAIT", help="gait JSON file or preset (swimming, probe)")
    _add_noise_options(parser)
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="write confusion.png and report.json here",
    )
    parser.add_argument(
        "--json", action="store_true", help="print the report as JSON (report.json's content)"
    )


def _run_classify(args: argparse.Namespace) -> int:
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.sensing.ceiling import wilson_interval
    from gaitbounce.sensing.classify import classify_gait

    noise = _noise(args, args.noise_deg)
    robot = load_robot(args)
    gait = load_gait(args, robot)
    gait.check_limits(robot)
    soils = load_soils_arg(args, robot)
    cycle, source = gait_cycle(args, [gait])
    settings = evaluator_settings(args, cycle)
    evaluator = Evaluator(robot, soils, settings)
    result = classify_gait(
        evaluator, gait.genome, noise, args.trials, args.seed,
        classifier=args.classifier, features=args.features,
    )  # fmt: skip
    total = args.trials * len(soils)
    low, high = wilson_interval(round(result.accuracy * total), total)
    report = {
        "gait": gait.name,
        "cycle": cycle,
        **result.to_dict(),
        "accuracy_ci95": [low, high],
        "noise_deg": noise.sensor_noise_deg,
        "soil_variability": noise.soil_variability,
        "soil_model": noise.soil_model,
        "timing_jitter_s": noise.timing_jitter_s,
        "cycles": noise.cycles,
        "sample_rate_hz": settings.sample_rate_hz,
        "joint_speed_rad_s": settings.joint_speed_rad_s,
        "train_trials": args.trials,
        "seed": args.seed,
        "seed_space": "test",
    }
    if args.json:  # the report alone on stdout (and the files written, with --out)
        written = _write_classify(args, gait.name, noise, result, report) if args.out else []
        print(json.dumps({**report, "written": [str(p) for p in written]}, indent=2))
        return 0
    print(f"gait: {gait.name}  ({cycle_text(cycle, source)})")
    print(
        f"noise: {noise.described()}; {args.trials} training + {args.trials} test trials per "
        f"soil (seed {args.seed} of the test seeds, never a GA's)"
    )
    print(
        f"accuracy {result.accuracy:.3f}  [{low:.3f}, {high:.3f}] 95 % Wilson over {total} "
        f"trials; single cycles {result.cycle_accuracy:.3f}  (chance {1 / len(soils):.3f}, "
        f"{result.method}, {result.features})"
    )
    width = max(len(name) for name in result.soil_names)
    print("per-soil recall:")
    for name, recall in zip(result.soil_names, result.per_soil_recall, strict=True):
        print(f"  {name.ljust(width)}  {recall:.3f}")
    if args.out:
        for path in _write_classify(args, gait.name, noise, result, report):
            print(f"wrote {path}")
    return 0


def _write_classify(args: argparse.Namespace, name: str, noise, result, report: dict) -> list:
    """confusion.png and report.json in --out; the paths written."""
    from gaitbounce.plots import plot_confusion

    out = Path(args.out)
    title = f"{name}, sensor noise {noise.sensor_noise_deg:g} deg"
    return [
        plot_confusion(result, title, out / "confusion.png"),
        write_or_raise(out / "report.json", json.dumps(report, indent=2) + "\n"),
    ]


# ------------------------------------------------------------------------------- study
def _add_study(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder")
    parser.add_argument(
        "--gaits",
        nargs="*",
        default=[],
        metavar="GAIT",
        help="gait JSON files (or presets) to compare, e.g. the evolved gaits of `reproduce`",
    )
    parser.add_argument(
        "--presets",
        default=",".join(DEFAULT_STUDY_PRESETS),
        help="comma-separated presets to include first (default: swimming,probe; '' for none)",
    )
    parser.add_argument(
        "--noise-levels",
        default=",".join(f"{v:g}" for v in DEFAULT_STUDY_NOISE_DEG),
        help="comma-separated sensor noise levels, deg (>= 5 of them)",
    )
    _add_noise_deg(
        parser,
        "--default-noise-deg",
        "noise level (one of --noise-levels) at which errors are compared",
    )
    parser.add_argument(
        "--seeds",
        type=int_at_least(0),
        nargs="+",
        default=None,
        metavar="S",
        help="test seeds (default 0 1 2 3 4; --seed S is one seed)",
    )
    parser.add_argument(
        "--models",
        default="stiffness,independent,sensor_only",
        help="comma-separated noise models to run (default all three)",
    )
    _add_noise_options(parser, sensor=False)
    add_workers_option(parser, "scoring the cases")
    parser.set_defaults(seed=None)  # none given: the default test seeds


def _parse_levels(text: str) -> list[float]:
    try:
        levels = [float(item) for item in text.split(",") if item.strip()]
    except ValueError as err:
        raise ConfigError(f"--noise-levels must be comma-separated numbers, got {text!r}") from err
    if len(levels) < 5 or len(set(levels)) != len(levels):
        raise ConfigError(f"--noise-levels needs at least 5 distinct levels, got {levels}")
    return sorted(levels)


def _study_gaits(args: argparse.Namespace, robot) -> list[tuple[str, Gait]]:
    items = [p.strip() for p in args.presets.split(",") if p.strip()] + list(args.gaits)
    if not items:
        raise ConfigError("no gaits to study: give --gaits or --presets")
    loaded = []
    for item in items:
        gait = load_gait(args, robot, item)
        gait.check_limits(robot)
        label = gait.name
        if Path(item).suffix == ".json" and label in ("", "gait"):
            label = Path(item).stem
        loaded.append((item, label, gait))
    # Gaits of one name (every run's best_gait.json is "evolved-<objective>") are told apart by
    # the folder they come from ("seed-3") or "preset", or by their whole path if need be.
    counts = Counter(label for _, label, _ in loaded)
    labelled: list[tuple[str, Gait]] = []
    for item, label, gait in loaded:
        if counts[label] > 1:
            origin = Path(item).parent.name if Path(item).suffix == ".json" else "preset"
            label = f"{label} ({origin or item})"
        if label in [name for name, _ in labelled]:
            label = f"{label} [{item}]"
        labelled.append((label, gait))
    return labelled


def _run_study(args: argparse.Namespace) -> int:
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.sensing.study import run_study, write_study

    levels = _parse_levels(args.noise_levels)
    if args.default_noise_deg not in levels:
        raise ConfigError(
            f"--default-noise-deg {args.default_noise_deg:g} must be one of --noise-levels {levels}"
        )
    for level in levels:  # every level is a valid noise setting
        _noise(args, level)
    robot = load_robot(args)
    gaits = _study_gaits(args, robot)
    cycle, source = gait_cycle(args, [gait for _, gait in gaits])
    print(f"cycle: {cycle_text(cycle, source)}")
    evaluator = Evaluator(robot, load_soils_arg(args, robot), evaluator_settings(args, cycle))
    from gaitbounce.sensing.study import DEFAULT_SEEDS

    if args.seeds is not None and args.seed is not None:
        raise ConfigError("give --seed S or --seeds S [S ...], not both")
    if args.seeds is not None:
        seeds = tuple(args.seeds)
    else:
        seeds = DEFAULT_SEEDS if args.seed is None else (args.seed,)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    summary = run_study(
        evaluator,
        gaits,
        levels,
        args.default_noise_deg,
        _noise(args, args.default_noise_deg),
        args.trials,
        seeds,
        classifier=args.classifier,
        features=args.features,
        models=models,
        log=print,
        workers=args.workers,
    )
    for path in write_study(summary, args.out):
        print(f"wrote {path}")
    return 0


COMMANDS: list[Command] = [
    (
        "classify",
        "train and test the terrain classifier on noisy simulated trials of a gait",
        _add_classify,
        _run_classify,
    ),
    (
        "classify-study",
        "classification accuracy against sensor noise for several gaits (plot and table)",
        _add_study,
        _run_study,
    ),
]
