"""The classify-study experiment: classification accuracy against sensor noise, per gait.

For each gait (presets and gait files) and each sensor-noise level, the paper's classifier
(`gaitbounce.sensing.classify.classify_gait`) is trained and tested on noisy simulated trials,
with the soil variability and timing jitter of the noise model and also with sensor noise
alone; the robust objective's Fisher ratio is reported beside Eq. 5. `run_study` returns the
summary, `write_study` writes `classify_study.{png,csv,md,json}`.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce.files import json_text, write_or_raise
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.plots import pyplot, save_figure
from gaitbounce.sensing.classify import ROBUST_TRIALS, classify_gait, robust_discriminability
from gaitbounce.sensing.noise import NoiseSettings

__all__ = ["STUDY_FILES", "run_study", "write_study"]

STUDY_FILES = tuple(f"classify_study.{ext}" for ext in ("png", "csv", "md", "json"))


def run_study(
    evaluator: Evaluator,
    gaits: Sequence[tuple[str, Gait]],
    levels: Sequence[float],
    default_noise_deg: float,
    soil_variability: float,
    timing_jitter_s: float,
    trials: int,
    seed: int,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Accuracy of each gait at each sensor-noise level, with and without the other noise.

    Args:
        evaluator: the model layer (robot, soils, settings).
        gaits: (label, gait) pairs; a gait labelled "swimming" is the reference, else the first.
        levels: sensor noise sigmas, deg, sorted; `default_noise_deg` must be one of them.
        default_noise_deg: the level at which errors are compared with the reference.
        soil_variability: the noise model's soil variability, fraction.
        timing_jitter_s: the noise model's timing jitter sigma, s.
        trials: training and test trials per soil, each.
        seed: seed of the trials.
        log: where to print one line per gait (None: silent).

    Returns:
        The summary (what `classify_study.json` holds).

    Raises:
        ConfigError: a noise setting out of range.

    """
    noises = [
        NoiseSettings(
            sensor_noise_deg=level,
            soil_variability=soil_variability,
            timing_jitter_s=timing_jitter_s,
        )
        for level in levels
    ]
    sensor_only = [
        NoiseSettings(sensor_noise_deg=level, soil_variability=0.0, timing_jitter_s=0.0)
        for level in levels
    ]
    at = list(levels).index(default_noise_deg)
    genomes = np.stack([gait.genome for _, gait in gaits])
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    fisher = robust_discriminability(
        evaluator, genomes, noises[at], ROBUST_TRIALS, seed, evaluation
    )
    rows: list[dict[str, Any]] = []  # one JSON record per gait
    for index, (label, gait) in enumerate(gaits):
        accuracy = {
            name: [
                classify_gait(evaluator, gait.genome, noise, trials, seed).accuracy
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
        if log is not None:
            log(f"{label}: " + "  ".join(f"{a:.3f}" for a in accuracy["accuracy"]))
    reference = next((row for row in rows if row["gait"] == "swimming"), rows[0])
    for row in rows:
        error, ref_error = 1 - row["accuracy"][at], 1 - reference["accuracy"][at]
        row["error_at_default"] = error
        row["error_change_vs_reference"] = (error - ref_error) / ref_error if ref_error else None
    return {
        "noise_levels_deg": list(levels),
        "default_noise_deg": default_noise_deg,
        "soil_variability": soil_variability,
        "timing_jitter_s": timing_jitter_s,
        "trials": trials,
        "seed": seed,
        "soils": [soil.name for soil in evaluator.soils],
        "chance": 1.0 / len(evaluator.soils),
        "reference": reference["gait"],
        "robust_trials": ROBUST_TRIALS,
        "gaits": rows,
    }


def write_study(summary: dict[str, Any], out: str | Path) -> list[Path]:
    """Write classify_study.png, .csv, .md and .json into `out`; returns the paths.

    Raises:
        GaitbounceError: a file cannot be written.

    """
    out = Path(out)
    return [
        _plot_study(summary, out / "classify_study.png"),
        write_or_raise(out / "classify_study.csv", _study_csv(summary)),
        write_or_raise(out / "classify_study.md", _study_markdown(summary)),
        write_or_raise(out / "classify_study.json", json_text(summary)),
    ]


def _study_csv(summary: dict[str, Any]) -> str:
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


def _study_markdown(summary: dict[str, Any]) -> str:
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


def _plot_study(summary: dict[str, Any], path: Path) -> Path:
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
