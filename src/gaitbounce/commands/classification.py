"""`gaitbounce classify` and `gaitbounce classify-study`: terrain classification from gait bounce.

`classify` trains the paper's classifier (spectra -> LDA -> nearest terrain centroid) on noisy
simulated trials of one gait and scores it on fresh trials; `classify-study` measures accuracy
against sensor noise for several gaits (the swimming and probe presets plus gait files).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path

from gaitbounce import files
from gaitbounce.commands import (
    Command,
    add_soils_option,
    add_urdf_option,
    load_robot,
    load_soils_arg,
)
from gaitbounce.errors import ConfigError, GaitbounceError
from gaitbounce.plots import pyplot, save_figure
from gaitbounce.sensing.noise import (
    DEFAULT_SENSOR_NOISE_DEG,
    DEFAULT_SOIL_VARIABILITY,
    DEFAULT_TIMING_JITTER_S,
)

DEFAULT_TRIALS = 100
DEFAULT_STUDY_NOISE_DEG = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
DEFAULT_STUDY_PRESETS = ("swimming", "probe")


# ------------------------------------------------------------------------------- helpers
def _add_noise_options(parser: argparse.ArgumentParser, sensor: bool = True) -> None:
    if sensor:
        parser.add_argument(
            "--noise-deg",
            type=float,
            default=DEFAULT_SENSOR_NOISE_DEG,
            help=f"sensor noise sigma on the pitch, deg (default {DEFAULT_SENSOR_NOISE_DEG})",
        )
    parser.add_argument(
        "--soil-var",
        type=float,
        default=DEFAULT_SOIL_VARIABILITY,
        help="per-trial soil variability: n, k_c, k_phi scaled by U(1-v, 1+v) "
        f"(default {DEFAULT_SOIL_VARIABILITY})",
    )
    parser.add_argument(
        "--jitter-ms",
        type=float,
        default=DEFAULT_TIMING_JITTER_S * 1000,
        help=f"sample-time jitter sigma, ms (default {DEFAULT_TIMING_JITTER_S * 1000:g})",
    )
    parser.add_argument(
        "--trials",
        type=int,
        default=DEFAULT_TRIALS,
        help=f"training and test trials per soil, each (default {DEFAULT_TRIALS})",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    add_soils_option(parser)
    add_urdf_option(parser)


def _noise(args: argparse.Namespace, sensor_deg: float):
    from gaitbounce.sensing.noise import NoiseSettings

    return NoiseSettings(
        sensor_noise_deg=sensor_deg,
        soil_variability=args.soil_var,
        timing_jitter_s=args.jitter_ms / 1000.0,
    )


def _check_trials(value: int) -> None:
    if value < 2:
        raise ConfigError(f"--trials must be >= 2 (trials per soil), got {value}")


def _write_text(path: Path, text: str) -> Path:
    """Write a report file atomically (`gaitbounce.files`)."""
    try:
        return files.write_text(path, text)
    except OSError as err:
        raise GaitbounceError(f"cannot write {path}: {err}") from err


def plot_confusion(result, title: str, path: Path) -> Path:
    """Confusion matrix (counts; row = true soil, column = predicted soil) as a PNG."""
    plt = pyplot()
    n = len(result.soil_names)
    fig, ax = plt.subplots(figsize=(1.3 * n + 3.0, 1.1 * n + 2.2), layout="constrained")
    image = ax.imshow(result.confusion, cmap="Blues", vmin=0, vmax=result.trials)
    for i in range(n):
        for j in range(n):
            value = int(result.confusion[i, j])
            colour = "white" if value > 0.6 * result.trials else "black"
            ax.text(j, i, str(value), ha="center", va="center", color=colour, fontsize=9)
    ax.set_xticks(range(n), result.soil_names, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(n), result.soil_names, fontsize=8)
    ax.set_xlabel("predicted soil")
    ax.set_ylabel("true soil")
    ax.set_title(f"{title}\naccuracy {result.accuracy:.3f} (chance {1 / n:.3f})", fontsize=10)
    fig.colorbar(image, ax=ax, label="test trials")
    return save_figure(fig, path)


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


def _run_classify(args: argparse.Namespace) -> int:
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.model.gait import resolve_gait
    from gaitbounce.sensing.classify import classify_gait

    _check_trials(args.trials)
    noise = _noise(args, args.noise_deg)
    robot = load_robot(args)
    gait = resolve_gait(args.gait, robot)
    gait.check_limits(robot)
    soils = load_soils_arg(args, robot)
    evaluator = Evaluator(robot, soils)
    result = classify_gait(evaluator, gait.genome, noise, args.trials, args.seed)
    print(f"gait: {gait.name}")
    print(
        f"noise: sensor {noise.sensor_noise_deg:g} deg, soil +-{noise.soil_variability:.0%}, "
        f"jitter {noise.timing_jitter_s * 1000:g} ms; {args.trials} training + {args.trials} "
        f"test trials per soil (seed {args.seed})"
    )
    print(f"accuracy {result.accuracy:.3f}  (chance {1 / len(soils):.3f}, {result.method})")
    width = max(len(name) for name in result.soil_names)
    print("per-soil recall:")
    for name, recall in zip(result.soil_names, result.per_soil_recall, strict=True):
        print(f"  {name.ljust(width)}  {recall:.3f}")
    if args.out:
        out = Path(args.out)
        report = {
            "gait": gait.name,
            **result.to_dict(),
            "noise_deg": noise.sensor_noise_deg,
            "soil_variability": noise.soil_variability,
            "timing_jitter_s": noise.timing_jitter_s,
            "train_trials": args.trials,
            "seed": args.seed,
        }
        written = [
            plot_confusion(
                result,
                f"{gait.name}, sensor noise {noise.sensor_noise_deg:g} deg",
                out / "confusion.png",
            ),
            _write_text(out / "report.json", json.dumps(report, indent=2) + "\n"),
        ]
        for path in written:
            print(f"wrote {path}")
    return 0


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
    parser.add_argument(
        "--default-noise-deg",
        type=float,
        default=DEFAULT_SENSOR_NOISE_DEG,
        help="noise level (one of --noise-levels) at which errors are compared "
        f"(default {DEFAULT_SENSOR_NOISE_DEG})",
    )
    _add_noise_options(parser, sensor=False)


def _parse_levels(text: str) -> list[float]:
    try:
        levels = [float(item) for item in text.split(",") if item.strip()]
    except ValueError as err:
        raise ConfigError(f"--noise-levels must be comma-separated numbers, got {text!r}") from err
    if len(levels) < 5 or len(set(levels)) != len(levels):
        raise ConfigError(f"--noise-levels needs at least 5 distinct levels, got {levels}")
    return sorted(levels)


def _study_gaits(args: argparse.Namespace, robot) -> list[tuple[str, object]]:
    from gaitbounce.model.gait import resolve_gait

    items = [p.strip() for p in args.presets.split(",") if p.strip()] + list(args.gaits)
    if not items:
        raise ConfigError("no gaits to study: give --gaits or --presets")
    labelled: list[tuple[str, object]] = []
    for item in items:
        gait = resolve_gait(item, robot)
        gait.check_limits(robot)
        label = gait.name
        if Path(item).suffix == ".json" and label in ("", "gait"):
            label = Path(item).stem
        if label in [name for name, _ in labelled]:
            label = f"{label} ({Path(item).stem})"
        labelled.append((label, gait))
    return labelled


def _run_study(args: argparse.Namespace) -> int:
    import numpy as np

    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.sensing.classify import ROBUST_TRIALS, classify_gait, robust_discriminability
    from gaitbounce.sensing.noise import NoiseSettings

    _check_trials(args.trials)
    levels = _parse_levels(args.noise_levels)
    if args.default_noise_deg not in levels:
        raise ConfigError(
            f"--default-noise-deg {args.default_noise_deg:g} must be one of --noise-levels {levels}"
        )
    noises = [_noise(args, level) for level in levels]  # validates every level
    robot = load_robot(args)
    soils = load_soils_arg(args, robot)
    evaluator = Evaluator(robot, soils)
    gaits = _study_gaits(args, robot)
    genomes = np.stack([gait.genome for _, gait in gaits])
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    default_noise = _noise(args, args.default_noise_deg)
    fisher = robust_discriminability(
        evaluator, genomes, default_noise, ROBUST_TRIALS, args.seed, evaluation
    )
    sensor_only = [
        NoiseSettings(sensor_noise_deg=level, soil_variability=0.0, timing_jitter_s=0.0)
        for level in levels
    ]
    rows = []
    for index, (label, gait) in enumerate(gaits):
        accuracy = {
            name: [
                classify_gait(evaluator, gait.genome, noise, args.trials, args.seed).accuracy
                for noise in condition
            ]
            for name, condition in (("accuracy", noises), ("accuracy_sensor_only", sensor_only))
        }
        rows.append(
            {
                "gait": label,
                "eq5_discriminability_rad2": float(
                    evaluation.objectives["discriminability"][index]
                ),
                "distance_m": float(evaluation.objectives["distance"][index]),
                "fisher_ratio": float(fisher[index]),
                **accuracy,
            }
        )
        print(f"{label}: " + "  ".join(f"{a:.3f}" for a in accuracy["accuracy"]))
    at = levels.index(args.default_noise_deg)
    reference = next((row for row in rows if row["gait"] == "swimming"), rows[0])
    for row in rows:
        error, ref_error = 1 - row["accuracy"][at], 1 - reference["accuracy"][at]
        row["error_at_default"] = error
        row["error_change_vs_reference"] = (error - ref_error) / ref_error if ref_error else None
    summary = {
        "noise_levels_deg": levels,
        "default_noise_deg": args.default_noise_deg,
        "soil_variability": args.soil_var,
        "timing_jitter_s": args.jitter_ms / 1000.0,
        "trials": args.trials,
        "seed": args.seed,
        "soils": [soil.name for soil in soils],
        "chance": 1.0 / len(soils),
        "reference": reference["gait"],
        "robust_trials": ROBUST_TRIALS,
        "gaits": rows,
    }
    out = Path(args.out)
    written = [
        _plot_study(summary, out / "classify_study.png"),
        _write_text(out / "classify_study.csv", _study_csv(summary)),
        _write_text(out / "classify_study.md", _study_markdown(summary)),
        _write_text(out / "classify_study.json", json.dumps(summary, indent=2) + "\n"),
    ]
    for path in written:
        print(f"wrote {path}")
    return 0


def _study_csv(summary: dict) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    levels = summary["noise_levels_deg"]
    writer.writerow(
        ["gait", "eq5_discriminability_rad2", "distance_m", "fisher_ratio"]
        + [f"accuracy_{level:g}deg" for level in levels]
        + [f"sensor_only_accuracy_{level:g}deg" for level in levels]
    )
    for row in summary["gaits"]:
        writer.writerow(
            [
                row["gait"],
                f"{row['eq5_discriminability_rad2']:.4e}",
                f"{row['distance_m']:.4f}",
                f"{row['fisher_ratio']:.2f}",
            ]
            + [f"{a:.3f}" for a in row["accuracy"]]
            + [f"{a:.3f}" for a in row["accuracy_sensor_only"]]
        )
    return buffer.getvalue()


def _study_markdown(summary: dict) -> str:
    levels = summary["noise_levels_deg"]
    d = summary["default_noise_deg"]
    head = ["gait", "Eq. 5 (rad^2)", "Fisher J", *[f"{level:g} deg" for level in levels]]
    lines = []
    for key, title in (
        (
            "accuracy",
            f"Accuracy against sensor noise, soil variability +-{summary['soil_variability']:.0%}"
            f" and timing jitter {summary['timing_jitter_s'] * 1000:g} ms:",
        ),
        (
            "accuracy_sensor_only",
            "Accuracy against sensor noise alone (no soil variability, no jitter):",
        ),
    ):
        lines += [title, "", "| " + " | ".join(head) + " |"]
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|")
        for row in summary["gaits"]:
            cells = [
                row["gait"],
                f"{row['eq5_discriminability_rad2']:.2e}",
                f"{row['fisher_ratio']:.0f}",
                *[f"{a:.3f}" for a in row[key]],
            ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(
        f"{summary['trials']} training and {summary['trials']} fresh test trials per soil "
        f"(chance {summary['chance']:.3f}), seed {summary['seed']}; Fisher J (the robust "
        f"objective) at {d:g} deg with the default soil variability and jitter, "
        f"{summary['robust_trials']} trials per soil."
    )
    lines.append("")
    lines.append(f"Classification error at {d:g} deg (first table) against {summary['reference']}:")
    lines.append("")
    for row in summary["gaits"]:
        change = row["error_change_vs_reference"]
        text = "n/a" if change is None else f"{change:+.0%}"
        lines.append(f"- {row['gait']}: error {row['error_at_default']:.3f} ({text})")
    return "\n".join(lines) + "\n"


def _plot_study(summary: dict, path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.5), sharey=True, layout="constrained")
    levels = summary["noise_levels_deg"]
    titles = (
        f"soil variability \u00b1{summary['soil_variability']:.0%}, timing jitter "
        f"{summary['timing_jitter_s'] * 1000:g} ms",
        "sensor noise only",
    )
    for ax, key, title in zip(axes, ("accuracy", "accuracy_sensor_only"), titles, strict=True):
        for row in summary["gaits"]:
            ax.plot(levels, row[key], marker="o", label=row["gait"])
        ax.axhline(summary["chance"], color="grey", linestyle="--", label="chance")
        ax.axvline(summary["default_noise_deg"], color="grey", linestyle=":", linewidth=1)
        ax.set_xscale("symlog", linthresh=0.25)
        ax.set_xticks(levels, [f"{v:g}" for v in levels])
        ax.set_xlim(min(levels), max(levels) * 1.15)
        ax.set_ylim(0.0, 1.02)
        ax.set_xlabel("sensor noise sigma on the pitch (deg)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"test accuracy ({len(summary['soils'])} soils)")
    axes[1].legend(fontsize=8, loc="lower left")
    return save_figure(fig, path)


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
