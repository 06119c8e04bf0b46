"""The paper's Fig. 6 experiment: three gait kinds evolved on the six soils, compared.

`reproduce(out_dir)` evolves, with the same seed and budget, the paper's three kinds of gait:

- **efficiency** (circles): maximise distance (Eq. 6) and minimise energy (Eq. 8);
- **disc+distance** (triangles): maximise discriminability (Eq. 5) and distance;
- **discriminability** (stars): maximise Eq. 5 only;

each in `out_dir/runs/<kind>/` (a full `gaitbounce evolve` output, resumable), then evaluates the
three best gaits on every soil and writes

- `fig6_spectra.png`: the 18 bounce spectra (3 gaits x 6 soils, 128 bins each) projected on
  their first three principal components (PCA over the 18 vectors), marker per gait kind,
  colour per soil, as the paper's Fig. 6 plots three frequency bins;
- `bounce_curves.png`: bounce B(t) (Eq. 4) per gait (panel) and soil (line);
- `table.md` and `table.csv`: per gait f_dB (Eq. 5, rad^2), distance per cycle (mm), energy
  (J), and the mean and minimum Euclidean distance between the spectra of any two soils (rad),
  i.e. over all 15 pairs rather than Eq. 5's 5 consecutive ones.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.config import RunConfig, load_run_config, with_overrides
from gaitbounce.evolution.runner import prepare_out_dir, run_evolution, setup_run
from gaitbounce.files import csv_text
from gaitbounce.model.gait import Gait

__all__ = ["GAIT_KINDS", "ReproduceResult", "pairwise_spectral_distances", "reproduce"]

GAIT_KINDS = (
    ("efficiency", "efficiency", "o"),
    ("disc+distance", "disc+distance", "^"),
    ("discriminability", "discriminability", "*"),
)
"""(label, `--objective`, matplotlib marker) of the paper's three gait kinds (Fig. 6)."""

TABLE_HEADER = (
    "gait",
    "f_dB (rad^2)",
    "distance (mm/cycle)",
    "energy (J/cycle)",
    "mean pairwise spectral distance (rad)",
    "min pairwise spectral distance (rad)",
    "closest soils",
)
OUTPUTS = ("fig6_spectra.png", "bounce_curves.png", "table.md", "table.csv", "summary.json")


@dataclass(frozen=True)
class ReproduceResult:
    """The three evolved gaits and the table's numbers.

    Attributes:
        out_dir: the output folder.
        gaits: label -> best gait.
        rows: label -> {"f_dB", "distance_mm", "energy_j", "probe_mm2", "mean_pair_rad",
            "min_pair_rad", "closest"}.
        soil_names: the soils, in Eq. 5 order.
        spectra: (3, T, 128) rad, gait kinds in `GAIT_KINDS` order.

    """

    out_dir: Path
    gaits: dict[str, Gait]
    rows: dict[str, dict[str, Any]]
    soil_names: tuple[str, ...]
    spectra: np.ndarray


def pairwise_spectral_distances(spectra: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Euclidean distances between the spectra of every pair of soils.

    Args:
        spectra: (T, K) one gait's spectra per soil, rad.

    Returns:
        ((T (T-1) / 2,) distances in rad, the (i, j) pairs in the same order).

    """
    f = np.asarray(spectra, dtype=float)
    pairs = list(itertools.combinations(range(len(f)), 2))
    i, j = (np.array(x, dtype=int) for x in zip(*pairs, strict=True))
    return np.linalg.norm(f[i] - f[j], axis=1), pairs


def reproduce(
    out_dir: str | Path,
    base: RunConfig | None = None,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    run_figures: bool | None = None,
    log=None,
) -> ReproduceResult:
    """Evolve the three gait kinds and write the Fig. 6 analogue, bounce curves and table.

    Args:
        out_dir: output folder.
        base: settings shared by the three runs (objective is set per kind); default
            `RunConfig()`.
        resume: continue interrupted runs in `out_dir/runs/*`.
        force: overwrite a non-empty `out_dir`'s run files.
        progress: progress bars on stderr.
        figures: write the comparison's PNG figures (Fig. 6 analogue, bounce curves).
        run_figures: write each run's figures too; default: as `figures`.
        log: one-line message sink (e.g. print), or None.

    Returns:
        The `ReproduceResult`.

    Raises:
        ConfigError: bad settings or a non-empty folder without resume / force.

    """
    out = Path(out_dir)
    say = log or (lambda _m: None)
    base = RunConfig() if base is None else base
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (resume or force):
        raise ConfigError(
            f"output folder {out} is not empty; use --resume to continue or --force to overwrite"
        )
    gaits: dict[str, Gait] = {}
    for label, objective, _ in GAIT_KINDS:
        run_dir = out / "runs" / label.replace("+", "_")
        config = with_overrides(base, objective=objective)
        again = resume and (run_dir / "config.json").is_file()
        if again and load_run_config(run_dir) != config:
            raise ConfigError(f"cannot resume {run_dir}: its settings differ from this command's")
        if force and not again:
            prepare_out_dir(run_dir, resume=False, force=True)
        say(f"evolving the {label} gait ({objective}) in {run_dir}")
        result = run_evolution(
            None if again else config,
            run_dir,
            resume=again,
            force=force,
            progress=progress,
            figures=figures if run_figures is None else run_figures,
        )
        gaits[label] = result.best
    return _compare(out, base, gaits, figures)


def _compare(out: Path, base: RunConfig, gaits: dict[str, Gait], figures: bool) -> ReproduceResult:
    setup = setup_run(with_overrides(base, objective="discriminability"))
    soils = setup.soils
    names = tuple(s.name for s in soils)
    genomes = np.stack([gaits[label].genome for label, _, _ in GAIT_KINDS])
    evaluation = setup.evaluator.evaluate(genomes, keep_intermediates=True)
    assert evaluation.spectra is not None  # kept by keep_intermediates=True
    spectra = np.transpose(evaluation.spectra, (1, 0, 2))  # (3, T, 128)
    rows: dict[str, dict[str, Any]] = {}
    for k, (label, _, _) in enumerate(GAIT_KINDS):
        dist, pairs = pairwise_spectral_distances(spectra[k])
        closest = pairs[int(np.argmin(dist))]
        rows[label] = {
            "f_dB": float(evaluation.objectives["discriminability"][k]),
            "distance_mm": float(evaluation.objectives["distance"][k]) * 1e3,
            "energy_j": float(evaluation.objectives["energy"][k]),
            "probe_mm2": float(evaluation.objectives["probe"][k]) * 1e6,
            "mean_pair_rad": float(np.mean(dist)),
            "min_pair_rad": float(np.min(dist)),
            "closest": f"{names[closest[0]]} / {names[closest[1]]}",
        }
    _write_table(out, rows)
    files.write_text(
        out / "summary.json",
        json.dumps(
            {
                "soils": list(names),
                "settings": base.to_dict(),
                "gaits": {label: gaits[label].to_dict() for label in gaits},
                "rows": rows,
            },
            indent=2,
        )
        + "\n",
    )
    if figures:
        plot_fig6(spectra, names, out / "fig6_spectra.png")
        plot_bounce_curves(evaluation, names, out / "bounce_curves.png")
    return ReproduceResult(out, gaits, rows, names, spectra)


def _write_table(out: Path, rows: dict[str, dict[str, Any]]) -> None:
    cells = [
        [
            label,
            f"{r['f_dB']:.3e}",
            f"{r['distance_mm']:.1f}",
            f"{r['energy_j']:.2f}",
            f"{r['mean_pair_rad']:.4f}",
            f"{r['min_pair_rad']:.4f}",
            r["closest"],
        ]
        for label, r in rows.items()
    ]
    files.write_text(out / "table.csv", csv_text(TABLE_HEADER, cells))
    lines = [
        "| " + " | ".join(TABLE_HEADER) + " |",
        "|" + "|".join("---" for _ in TABLE_HEADER) + "|",
        *("| " + " | ".join(c) + " |" for c in cells),
    ]
    files.write_text(out / "table.md", "\n".join(lines) + "\n")


def pca_3(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, K) points on their first three principal components.

    Returns:
        ((N, 3) scores, (3,) share of the variance each component explains). The sign of each
        component is fixed so that its largest loading is positive (deterministic output).

    """
    x = np.asarray(points, dtype=float)
    centred = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    vt = vt[:3]
    sign = np.sign(vt[np.arange(len(vt)), np.argmax(np.abs(vt), axis=1)])
    vt = vt * sign[:, None]
    var = s**2
    share = var[:3] / var.sum() if var.sum() > 0 else np.zeros(3)
    scores = centred @ vt.T
    if scores.shape[1] < 3:
        scores = np.pad(scores, ((0, 0), (0, 3 - scores.shape[1])))
        share = np.pad(share, (0, 3 - len(share)))
    return scores, share


def plot_fig6(spectra: np.ndarray, soil_names: tuple[str, ...], path: str | Path) -> Path:
    """Fig. 6 analogue: spectra of each gait on each soil in a 3-D PCA projection.

    Args:
        spectra: (G, T, K) rad, gait kinds in `GAIT_KINDS` order.
        soil_names: T soil names.
        path: PNG to write.

    Returns:
        The written path.

    """
    from gaitbounce.plots import pyplot, save_figure

    g, t, k = spectra.shape
    scores, share = pca_3(spectra.reshape(g * t, k))
    scores = scores.reshape(g, t, 3)
    plt = pyplot()
    fig = plt.figure(figsize=(11, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    colours = plt.get_cmap("tab10")
    for gi, (_, _, marker) in enumerate(GAIT_KINDS[:g]):
        for ti in range(t):
            x, y, z = scores[gi, ti]
            size = 140 if marker == "*" else 60
            ax3.scatter([x], [y], [z], marker=marker, s=size, color=colours(ti))
            ax2.scatter([x], [y], marker=marker, s=size, color=colours(ti))
        ax2.plot(scores[gi, :, 0], scores[gi, :, 1], color="0.7", lw=0.8, zorder=0)
    for ti, name in enumerate(soil_names):
        ax2.scatter([], [], marker="s", color=colours(ti), label=name)
    for label, _, marker in GAIT_KINDS[:g]:
        ax2.scatter([], [], marker=marker, color="k", label=f"{label} gait")
    for ax in (ax3, ax2):
        ax.set_xlabel(f"PC1 ({share[0]:.0%})")
        ax.set_ylabel(f"PC2 ({share[1]:.0%})")
    ax3.set_zlabel(f"PC3 ({share[2]:.0%})")
    ax3.set_title("Bounce spectra, 3-D PCA (Fig. 6 analogue)")
    ax2.set_title("PC1 vs PC2 (grey line: soils in Eq. 5 order)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize="x-small", loc="best")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_bounce_curves(evaluation, soil_names: tuple[str, ...], path: str | Path) -> Path:
    """Bounce B(t) (Eq. 4), one panel per gait kind, one line per soil."""
    from gaitbounce.plots import pyplot, save_figure

    traj = evaluation.trajectory
    plt = pyplot()
    n = len(evaluation.genomes)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 3.8), sharey=True, squeeze=False)
    for gi, ax in enumerate(axes[0]):
        m = int(traj.lengths[gi])
        for ti, name in enumerate(soil_names):
            ax.plot(traj.time_s[:m], np.degrees(evaluation.bounce[ti, gi, :m]), label=name)
        ax.set_title(f"{GAIT_KINDS[gi][0]} gait")
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("gait bounce B (deg)")
    axes[0, -1].legend(fontsize="x-small")
    fig.tight_layout()
    return save_figure(fig, path)
