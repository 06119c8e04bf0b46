"""What an evolution run records as it goes, in user units: history.csv, the progress line, figures.

history.csv has one row per generation:

- `generation`, `evaluations` (so far);
- scalar mode: `fitness_best`, `fitness_mean`, `fitness_std` of the fitness the GA minimises
  (the chosen objective set divided by `OBJECTIVE_SCALES`, dimensionless; mean and std over the
  gaits of finite fitness, leaving out those ranked last at +inf, which do not move); Pareto mode:
  `front_size`, the non-dominated gaits, and `hypervolume`, the front's hypervolume in the
  fitness columns (dimensionless) bounded by the objective's reference point
  (`EvolveObjective.reference`, recorded in config.json; none for an objective without one);
- per objective, under its name with its unit (`OBJECTIVE_COLUMNS`, e.g. `distance_mm`):
  `<name>_best`, the value of the generation's best gait (the one best_gait.json would hold:
  the lowest fitness, or in the Pareto mode the front's compromise gait,
  `GeneticAlgorithm.best_index`), `<name>_mean` and `<name>_std` over the population, and the
  population's extreme in the objective's better direction, `<name>_max` (discriminability,
  distance, efficiency) or `<name>_min` (probe, energy).

Values are shortest round-trip floats, so the same seed gives the same bytes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.evolution.ga import GeneticAlgorithm
from gaitbounce.evolution.hypervolume import hypervolume
from gaitbounce.evolution.registry import OBJECTIVE_SENSES, EvolveObjective
from gaitbounce.files import number_text
from gaitbounce.model import objectives as obj

if TYPE_CHECKING:
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.soils import Soil

__all__ = [
    "TIMINGS_HEADER",
    "Leaders",
    "extreme_column",
    "history_header",
    "history_row",
    "leaders",
    "objectives_text",
    "plot_convergence",
    "progress_text",
    "write_figures",
]

TIMINGS_HEADER = ["generation", "wall_s", "evaluations_per_s"]

SHOWN_BY_DEFAULT = ("discriminability", "distance", "energy")
"""Objectives the progress line shows for an entry that names none (`weight_keys`)."""


def _num(value: float | np.floating) -> str:
    """Shortest round-trip text of a float (deterministic), 'nan' / 'inf' spelled out."""
    return repr(float(value))


def extreme_column(key: str) -> str:
    """history.csv's column of the population's best value of objective `key` (max or min)."""
    return f"{obj.OBJECTIVE_COLUMNS[key]}_{OBJECTIVE_SENSES[key]}"


def history_header(entry: EvolveObjective) -> list[str]:
    """Columns of history.csv (see the module docstring)."""
    head = ["generation", "evaluations"]
    if entry.pareto:
        head += ["front_size"] + ["hypervolume"] * (entry.reference is not None)
    else:
        head += ["fitness_best", "fitness_mean", "fitness_std"]
    for key in obj.OBJECTIVE_KEYS:
        name = obj.OBJECTIVE_COLUMNS[key]
        head += [f"{name}_best", f"{name}_mean", f"{name}_std", extreme_column(key)]
    return head


Leaders = tuple[int, int, float | None]


def leaders(ga: GeneticAlgorithm, entry: EvolveObjective) -> Leaders:
    """(index of the best gait, front size, front hypervolume) of the population.

    Front size 0 and hypervolume None in the scalar mode (hypervolume None also without a
    reference point). One non-dominated sort each, shared by `history_row` and `progress_text`.
    """
    if not entry.pareto:
        return ga.best_index(), 0, None
    assert ga.fitness is not None
    front = ga.front()
    volume = None
    if entry.reference is not None:  # gaits ranked last (+inf) add nothing to the volume
        points = ga.fitness[front]
        points = points[np.all(np.isfinite(points), axis=1)]
        volume = hypervolume(points, entry.reference) if len(points) else 0.0
    return ga.best_index(), len(front), volume


def history_row(
    ga: GeneticAlgorithm, entry: EvolveObjective, lead: Leaders | None = None
) -> list[str]:
    """One history.csv row for the GA's current population (`lead`: its `leaders`)."""
    assert ga.fitness is not None
    best, front_size, volume = leaders(ga, entry) if lead is None else lead
    row = [str(ga.generation), str(ga.evaluations)]
    if entry.pareto:
        row.append(str(front_size))
        if volume is not None:
            row.append(_num(volume))
    else:
        f = ga.fitness[:, 0]
        ranked = f[np.isfinite(f)]  # not the gaits ranked last (+inf: they do not move)
        spread = (np.mean(ranked), np.std(ranked)) if len(ranked) else (np.inf, 0.0)
        row += [_num(f[best]), _num(spread[0]), _num(spread[1])]
    for key in obj.OBJECTIVE_KEYS:
        v = np.asarray(ga.info[key], dtype=float) * obj.OBJECTIVE_UNITS[key][1]
        extreme = np.max(v) if OBJECTIVE_SENSES[key] == "max" else np.min(v)
        row += [_num(v[best]), _num(np.mean(v)), _num(np.std(v)), _num(extreme)]
    return row


def objectives_text(values: Mapping[str, float], keys: Sequence[str] = obj.OBJECTIVE_KEYS) -> str:
    """'discriminability 3.288e-04 rad^2, distance 0.0 mm per cycle, ...' of SI values."""
    parts = []
    for key in keys:
        unit, factor = obj.OBJECTIVE_UNITS[key]
        value = float(values[key]) * factor
        text = number_text("{:.3e}" if key == "discriminability" else "{:.1f}", value)
        parts.append(f"{key} {text} {unit}")
    return ", ".join(parts)


def progress_text(
    ga: GeneticAlgorithm, entry: EvolveObjective, rate: float, lead: Leaders | None = None
) -> str:
    """The progress bar's line: generation, speed and the best gait's numbers in user units.

    The best gait is the one best_gait.json would hold (`GeneticAlgorithm.best_index`); shown are
    the objectives its entry weighs (`weight_keys`), else discriminability, distance and energy,
    and the entry's own measure when it has one (`EvolveObjective.describe`, e.g. the Fisher
    ratio). The GA's minimised fitness is not shown: its sign and scale are internal. `lead`:
    the population's `leaders`, when known.
    """
    assert ga.fitness is not None
    best, front_size, volume = leaders(ga, entry) if lead is None else lead
    values = {k: float(ga.info[k][best]) for k in obj.OBJECTIVE_KEYS}
    head = f"gen={ga.generation} evals/s={rate:.0f}"
    if entry.pareto:
        head += f" front={front_size}" + (f" hv={volume:.4g}" if volume is not None else "")
    own = f" {entry.describe(ga.fitness[best])}," if entry.describe is not None else ""
    return f"{head} best:{own} {objectives_text(values, entry.weight_keys or SHOWN_BY_DEFAULT)}"


# ------------------------------------------------------------------------------ figures
def write_figures(
    out: Path,
    evaluator: Evaluator,
    soils: Sequence[Soil],
    gait: Gait,
    history: list[list[str]],
    entry: EvolveObjective,
    ga: GeneticAlgorithm,
) -> None:
    """convergence.png, best_bounce.png, best_spectra.png and, in the Pareto mode, pareto.png."""
    from gaitbounce.plots import plot_bounce, plot_spectra, pyplot, save_figure

    evaluation = evaluator.evaluate_gait(gait)
    plot_bounce(evaluation, soils, 0, out / "best_bounce.png", name=gait.name)
    plot_spectra(evaluation, soils, 0, out / "best_spectra.png", name=gait.name)
    plot_convergence(history, history_header(entry), out / "convergence.png")
    if entry.pareto:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        d = ga.info["discriminability"] * 1e4
        dist = ga.info["distance"] * 1e3
        sc = ax.scatter(dist, d, c=ga.info["energy"], cmap="viridis", s=18)
        front = ga.front()
        ax.scatter(
            dist[front], d[front], facecolors="none", edgecolors="red", s=60, label="non-dominated"
        )
        fig.colorbar(sc, ax=ax, label="energy (J per cycle, Eq. 8)")
        ax.set_xlabel("distance (mm per cycle, Eq. 6)")
        ax.set_ylabel("discriminability (1e-4 rad^2, Eq. 5)")
        ax.set_title(f"Final population, generation {ga.generation}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        save_figure(fig, out / "pareto.png")


def plot_convergence(history: list[list[str]], header: list[str], path: str | Path) -> Path:
    """The best gait's value and the population mean of each objective per generation, 2 x 3.

    Reads history.csv's rows (user units, `history_header`); the band is mean +- one std.
    """
    from gaitbounce.plots import pyplot, save_figure

    col = {name: i for i, name in enumerate(header)}
    rows = (
        np.array([[float(v) for v in r] for r in history])
        if history
        else np.zeros((0, len(header)))
    )
    gen = rows[:, col["generation"]] if len(rows) else np.zeros(0)
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for ax in axes.ravel()[len(obj.OBJECTIVE_KEYS) :]:
        ax.set_visible(False)
    for ax, key in zip(axes.ravel(), obj.OBJECTIVE_KEYS, strict=False):
        unit, _ = obj.OBJECTIVE_UNITS[key]
        name = obj.OBJECTIVE_COLUMNS[key]
        if len(rows):
            ax.plot(gen, rows[:, col[f"{name}_best"]], label="best gait")
            mean = rows[:, col[f"{name}_mean"]]
            std = rows[:, col[f"{name}_std"]]
            ax.plot(gen, mean, label="population mean")
            ax.fill_between(gen, mean - std, mean + std, alpha=0.2)
        ax.set_title(f"{key} ({OBJECTIVE_SENSES[key]})")
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("generation")
    axes[0, 0].legend(fontsize="small")
    fig.suptitle("Objectives of the best gait and population mean (band: +-1 std) per generation")
    fig.tight_layout()
    return save_figure(fig, path)
