"""The classify-study experiment: accuracy on held-out trials, with intervals and paired tests.

For each gait (presets and gait files), each noise model (the default "stiffness" soil model,
the "independent" variant, and sensor noise alone) and each sensor-noise level, the classifier
(`gaitbounce.sensing.classify.classify_gait`) is trained and tested on noisy trials of every
test seed (seeds of the "test" space, never the GA's). Reported per gait, model and level:

- `accuracy_mean` over the seeds and `accuracy_ci95`, the t interval of the per-seed
  accuracies (n seeds, n - 1 degrees of freedom: it includes the trial-to-trial spread of one
  seed and the spread between seeds), clipped to [0, 1];
- `p_value_vs_swimming`: an exact McNemar test against the reference gait ("swimming" when
  present) on the same trials: every gait scored with one seed sees the same soil patches,
  jitter and sensor noise (common random numbers), so trial i of one gait and of the reference
  are a pair; b and c count the pairs only one of the two gets right, and p is the two-sided
  binomial probability of a split at least as uneven as min(b, c) of b + c;
- `ceiling_accuracy` per noise model (`gaitbounce.sensing.ceiling`): what no gait that stays
  on one patch a trial can beat, and `ceiling_accuracy_walking`, the same for a gait that walks
  onto a new patch every cycle (`walks` per gait: Eq. 6 distance >= one tip diameter).

`run_study` returns the summary, `write_study` writes `study.{json,csv,md,png}`.
"""

from __future__ import annotations

import csv
import io
import math
import multiprocessing
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce.errors import ConfigError, unknown_text
from gaitbounce.files import json_text, non_finite_as_none, write_or_raise
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.parallel import check_workers
from gaitbounce.plots import pyplot, save_figure
from gaitbounce.sensing.ceiling import ceiling_accuracy
from gaitbounce.sensing.classify import ROBUST_TRIALS, classify_gait, fisher_ratio
from gaitbounce.sensing.noise import (
    NoiseSettings,
    moves_to_new_soil,
    simulate_trials,
    trial_seed,
)

__all__ = [
    "DEFAULT_SEEDS",
    "STUDY_FILES",
    "mcnemar_exact",
    "noise_models",
    "run_study",
    "t_interval",
    "write_study",
]

STUDY_FILES = tuple(f"study.{ext}" for ext in ("json", "csv", "md", "png"))

DEFAULT_SEEDS = (0, 1, 2, 3, 4)
"""Test seeds of the study: five, so that the t interval has four degrees of freedom."""


def noise_models(base: NoiseSettings) -> dict[str, NoiseSettings]:
    """The study's noise models at `base`'s settings: the two soil models and sensor only."""
    return {
        "stiffness": replace(base, soil_model="stiffness"),
        "independent": replace(base, soil_model="independent"),
        "sensor_only": replace(base, soil_variability=0.0, timing_jitter_s=0.0),
    }


def t_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """Two-sided t interval of the mean of `values` (one value: the value itself, twice)."""
    import scipy.stats

    v = np.asarray(values, dtype=float)
    mean = float(np.mean(v))
    if len(v) < 2:
        return mean, mean
    half = float(scipy.stats.t.ppf(0.5 + level / 2, len(v) - 1) * np.std(v, ddof=1))
    half /= math.sqrt(len(v))
    return mean - half, mean + half


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value of b and c discordant pairs (1.0 when there are none)."""
    import scipy.stats

    if b + c == 0:
        return 1.0
    return float(scipy.stats.binomtest(min(b, c), b + c, 0.5).pvalue)


def run_study(
    evaluator: Evaluator,
    gaits: Sequence[tuple[str, Gait]],
    levels: Sequence[float],
    default_noise_deg: float,
    base: NoiseSettings,
    trials: int,
    seeds: Sequence[int] = DEFAULT_SEEDS,
    classifier: str = "paper",
    features: str = "spectrum",
    models: Sequence[str] | None = None,
    log: Callable[[str], None] | None = None,
    workers: int = 1,
) -> dict[str, Any]:
    """Accuracy of each gait at each sensor-noise level under each noise model, on test seeds.

    Args:
        evaluator: the model layer (robot, soils, settings).
        gaits: (label, gait) pairs; a gait labelled "swimming" is the reference, else the first.
        levels: sensor noise sigmas, deg, sorted; `default_noise_deg` must be one of them.
        default_noise_deg: the level at which the gaits are compared with the reference.
        base: the other noise settings (soil variability, jitter, cycles per trial).
        trials: training and test trials per soil, each, per seed.
        seeds: test seeds (>= 1; >= 2 for an interval).
        classifier: `CLASSIFIERS` name (see `classify_gait`).
        features: `FEATURES` name.
        models: names of `noise_models` to run (default all three).
        log: where to print one line per gait and model (None: silent).
        workers: processes scoring the (gait, level, seed) cases; the summary does not depend
            on it (each case is computed from its own seed alone).

    Returns:
        The summary (what `study.json` holds).

    Raises:
        ConfigError: a level or model out of range, or no seeds.

    """
    if default_noise_deg not in levels:
        raise ConfigError(f"default noise {default_noise_deg:g} deg is not one of {list(levels)}")
    check_workers(workers)
    seeds = tuple(seeds)
    if not seeds:
        raise ConfigError("the study needs at least one test seed")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(
            f"test seeds must be distinct (a repeated seed repeats its trials): {seeds}"
        )
    every = noise_models(base)
    names = list(every) if models is None else list(models)
    unknown = [name for name in names if name not in every]
    if unknown:
        raise ConfigError(unknown_text("noise model", unknown, every))
    if not names or len(set(names)) != len(names):
        raise ConfigError(f"noise models must be distinct names, at least one; got {names}")
    at = list(levels).index(default_noise_deg)
    reference = next((k for k, (label, _) in enumerate(gaits) if label == "swimming"), 0)
    genomes = np.stack([gait.genome for _, gait in gaits])
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    at_default = replace(every["stiffness"], sensor_noise_deg=default_noise_deg)
    fisher_trials = simulate_trials(
        evaluator, genomes, at_default, ROBUST_TRIALS,
        np.random.default_rng(trial_seed("test", seeds[0]).spawn(4)[3]), evaluation,
    )  # fmt: skip  # on test trials, never the GA's
    fisher = fisher_ratio(fisher_trials.spectra)
    robot, soils = evaluator.robot, evaluator.soils
    ceilings = {name: ceiling_accuracy(robot, soils, every[name]) for name in names}
    walking_ceilings = {
        name: ceiling_accuracy(robot, soils, every[name], patches=every[name].cycles)
        for name in names
    }
    walks = moves_to_new_soil(evaluation, robot.params.tip_diameter_m)
    rows: list[dict[str, Any]] = [
        {
            "gait": label,
            "eq5_discriminability_rad2": float(evaluation.objectives["discriminability"][k]),
            "distance_m": float(evaluation.objectives["distance"][k]),
            "walks": bool(walks[k]),
            "fisher_ratio": float(fisher[k]),
            "results": {},
        }
        for k, (label, _) in enumerate(gaits)
    ]
    jobs = [
        (name, k, j, seed, gait.genome, replace(every[name], sensor_noise_deg=level))
        for name in names
        for k, (_, gait) in enumerate(gaits)
        for j, level in enumerate(levels)
        for seed in seeds
    ]
    scored = _classify_jobs(evaluator, jobs, trials, classifier, features, workers)
    for name in names:
        correct: dict[tuple[int, int], list[np.ndarray]] = {}
        per_seed: dict[tuple[int, int], list[float]] = {}
        for k in range(len(gaits)):
            for j in range(len(levels)):
                for _ in seeds:
                    accuracy, hits = next(scored)
                    per_seed.setdefault((k, j), []).append(accuracy)
                    correct.setdefault((k, j), []).append(hits)
        for k, row in enumerate(rows):
            entries = []
            for j, level in enumerate(levels):
                mine, ref = np.concatenate(correct[(k, j)]), np.concatenate(correct[(reference, j)])
                b, c = int(np.sum(ref & ~mine)), int(np.sum(~ref & mine))
                accuracies = per_seed[(k, j)]
                lo, hi = t_interval(accuracies)  # clipped to [0, 1] below: an accuracy
                entries.append(
                    {
                        "noise_deg": level,
                        "accuracy_mean": float(np.mean(accuracies)),
                        "accuracy_ci95": [max(0.0, lo), min(1.0, hi)],
                        "accuracy_per_seed": accuracies,
                        "errors": int(np.sum(~mine)),
                        "test_trials": int(mine.size),
                        "discordant_vs_reference": [b, c],
                        "p_value_vs_swimming": None if k == reference else mcnemar_exact(b, c),
                    }
                )
            row["results"][name] = entries
            if log is not None:
                values = "  ".join(f"{e['accuracy_mean']:.3f}" for e in entries)
                log(f"{row['gait']} ({name}): {values}")
    for row in rows:
        row["error_at_default"] = {}
        row["error_change_vs_reference"] = {}
        for name in names:
            error = 1.0 - row["results"][name][at]["accuracy_mean"]
            ref_error = 1.0 - rows[reference]["results"][name][at]["accuracy_mean"]
            row["error_at_default"][name] = error
            row["error_change_vs_reference"][name] = (
                (error - ref_error) / ref_error if ref_error > 0 else None
            )
    return {
        "noise_levels_deg": list(levels),
        "default_noise_deg": default_noise_deg,
        "noise_models": {name: asdict(every[name]) for name in names},
        "ceiling_accuracy": ceilings,
        "ceiling_accuracy_walking": walking_ceilings,
        "trials": trials,
        "seeds": list(seeds),
        "seed_space": "test",
        "classifier": classifier,
        "features": features,
        "soils": [soil.name for soil in evaluator.soils],
        "chance": 1.0 / len(evaluator.soils),
        "reference": rows[reference]["gait"],
        "robust_trials": ROBUST_TRIALS,
        "gaits": rows,
    }


_WORKER_EVALUATOR: Evaluator | None = None


def _init_worker(evaluator: Evaluator) -> None:
    global _WORKER_EVALUATOR
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the main process's to handle
    _WORKER_EVALUATOR = evaluator


def _classify_job(job: tuple[Any, ...]) -> tuple[float, np.ndarray]:
    assert _WORKER_EVALUATOR is not None
    return _classify_case(_WORKER_EVALUATOR, *job)


def _classify_case(
    evaluator: Evaluator,
    genome: np.ndarray,
    noise: NoiseSettings,
    trials: int,
    seed: int,
    classifier: str,
    features: str,
) -> tuple[float, np.ndarray]:
    """(accuracy, correct per test trial) of one gait at one noise setting and test seed."""
    result = classify_gait(
        evaluator, genome, noise, trials, seed, classifier=classifier, features=features
    )
    assert result.correct is not None
    return result.accuracy, result.correct


def _classify_jobs(
    evaluator: Evaluator,
    jobs: list[tuple[Any, ...]],
    trials: int,
    classifier: str,
    features: str,
    workers: int,
) -> Iterator[tuple[float, np.ndarray]]:
    """Every (model, gait, level, seed, genome, noise) case scored, in order, on `workers`.

    Yielded as they come, so that each model's lines print when it is done.
    """
    cases = [
        (genome, noise, trials, seed, classifier, features) for *_, seed, genome, noise in jobs
    ]
    if workers == 1 or len(cases) < 2:
        for case in cases:
            yield _classify_case(evaluator, *case)
        return
    context = multiprocessing.get_context("fork")  # workers start with the evaluator copied
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                             initargs=(evaluator,)) as pool:  # fmt: skip
        yield from pool.map(_classify_job, cases, chunksize=max(1, len(cases) // (8 * workers)))


def write_study(summary: dict[str, Any], out: str | Path) -> list[Path]:
    """Write study.json, .csv, .md and .png into `out`; returns the paths.

    Raises:
        GaitbounceError: a file cannot be written.

    """
    out = Path(out)
    return [
        write_or_raise(out / "study.json", json_text(non_finite_as_none(summary))),
        write_or_raise(out / "study.csv", _study_csv(summary)),
        write_or_raise(out / "study.md", _study_markdown(summary)),
        _plot_study(summary, out / "study.png"),
    ]


def _study_csv(summary: dict[str, Any]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(
        ["gait", "noise_model", "noise_deg", "accuracy_mean", "ci95_low", "ci95_high",
         "errors", "test_trials", "p_value_vs_reference", "eq5_discriminability_rad2",
         "fisher_ratio"]
    )  # fmt: skip
    for row in summary["gaits"]:
        for name, entries in row["results"].items():
            for e in entries:
                p = e["p_value_vs_swimming"]
                writer.writerow(
                    [
                        row["gait"], name, f"{e['noise_deg']:g}", f"{e['accuracy_mean']:.4f}",
                        f"{e['accuracy_ci95'][0]:.4f}", f"{e['accuracy_ci95'][1]:.4f}",
                        e["errors"], e["test_trials"], "" if p is None else f"{p:.3g}",
                        f"{row['eq5_discriminability_rad2']:.4e}", f"{row['fisher_ratio']:.2f}",
                    ]
                )  # fmt: skip
    return buffer.getvalue()


_TITLES = {
    "stiffness": "soil stiffness varies (default model)",
    "independent": "n, k_c, k_phi vary independently",
    "sensor_only": "sensor noise only",
}


def _study_markdown(summary: dict[str, Any]) -> str:
    levels = summary["noise_levels_deg"]
    d = summary["default_noise_deg"]
    at = levels.index(d)
    seeds = ", ".join(map(str, summary["seeds"]))
    lines = [
        f"Accuracy on held-out trials: mean over test seeds {seeds} ({summary['trials']} "
        f"training and {summary['trials']} test trials per soil and seed, classifier "
        f"{summary['classifier']}, features {summary['features']}); 95 % t intervals over the "
        "seeds in brackets.",
        "",
    ]
    for name, model in summary["noise_models"].items():
        ceiling = summary["ceiling_accuracy"][name]
        walking = summary["ceiling_accuracy_walking"][name]
        lo, hi = ceiling["ci95"]
        wlo, whi = walking["ci95"]
        lines += [
            f"**{_TITLES[name]}** (soil {model['soil_model']}, v = "
            f"{model['soil_variability']:g}, jitter {model['timing_jitter_s'] * 1000:g} ms, "
            f"{model['cycles']} cycles per trial): ceiling {ceiling['accuracy']:.3f} "
            f"[{lo:.3f}, {hi:.3f}] for a gait that stays on one patch, "
            f"{walking['accuracy']:.3f} [{wlo:.3f}, {whi:.3f}] for one that walks onto a new "
            "patch every cycle (marked *walks*)",
            "",
        ]
        head = ["gait", *[f"{level:g} deg" for level in levels]]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * len(levels)) + "|")
        for row in summary["gaits"]:
            cells = [row["gait"] + (" (walks)" if row.get("walks") else "")]
            for e in row["results"][name]:
                lo, hi = e["accuracy_ci95"]
                cells.append(f"{e['accuracy_mean']:.3f} [{lo:.3f}, {hi:.3f}]")
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", f"Error at {d:g} deg against {summary['reference']} (exact McNemar):", ""]
        for row in summary["gaits"]:
            e = row["results"][name][at]
            change = row["error_change_vs_reference"][name]
            p = e["p_value_vs_swimming"]
            if p is None:
                text = "reference"
            else:
                text = ("" if change is None else f"{change:+.0%}, ") + f"p = {p:.2g}"
            lines.append(
                f"- {row['gait']}: error {1 - e['accuracy_mean']:.4f} "
                f"({e['errors']} of {e['test_trials']} trials; {text})"
            )
        lines.append("")
    return "\n".join(lines)


def _plot_study(summary: dict[str, Any], path: Path) -> Path:
    plt = pyplot()
    names = list(summary["noise_models"])
    fig, axes = plt.subplots(
        1, len(names), figsize=(5.2 * len(names), 4.6), sharey=True, layout="constrained",
        squeeze=False,
    )  # fmt: skip
    levels = np.array(summary["noise_levels_deg"])
    for ax, name in zip(axes[0], names, strict=True):
        for k, row in enumerate(summary["gaits"]):
            entries = row["results"][name]
            mean = np.array([e["accuracy_mean"] for e in entries])
            lo = np.array([e["accuracy_ci95"][0] for e in entries])
            hi = np.array([e["accuracy_ci95"][1] for e in entries])
            shift = levels * (1 + 0.03 * (k - len(summary["gaits"]) / 2))  # keep bars apart
            ax.errorbar(shift, mean, yerr=[mean - lo, hi - mean], marker="o", ms=4, capsize=2,
                        label=row["gait"])  # fmt: skip
        ceiling = summary["ceiling_accuracy"][name]["accuracy"]
        walking = summary["ceiling_accuracy_walking"][name]["accuracy"]
        ax.axhline(ceiling, color="black", linestyle="-.", linewidth=1, label="information ceiling")
        text = (
            f"ceiling {ceiling:.3f}" if walking == ceiling else f"ceiling, one patch {ceiling:.3f}"
        )
        ax.annotate(text, (levels[0], ceiling), xytext=(2, -10), textcoords="offset points",
                    fontsize=8)  # fmt: skip
        if walking != ceiling:
            ax.axhline(walking, color="black", linestyle=":", linewidth=1)
            ax.annotate(f"ceiling, a new patch every cycle {walking:.3f}", (levels[-1], walking),
                        xytext=(-170, 4), textcoords="offset points", fontsize=8)  # fmt: skip
        ax.axhline(summary["chance"], color="grey", linestyle="--", label="chance")
        ax.axvline(summary["default_noise_deg"], color="grey", linestyle=":", linewidth=1)
        ax.set_xscale("symlog", linthresh=0.25)
        ax.set_xticks(levels, [f"{v:g}" for v in levels])
        ax.set_ylim(0.0, 1.02)
        ax.set_xlabel("sensor noise sigma on the pitch (deg)")
        ax.set_title(_TITLES[name], fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel(f"test accuracy ({len(summary['soils'])} soils), 95 % CI over seeds")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    return save_figure(fig, path)
