"""Figures of one evaluated gait: bounce per soil (the paper's Fig. 4), spectra and tip path.

Every function reads an `Evaluation` made with intermediates (`keep_intermediates=True`, as
`Evaluator.evaluate_gait` does), draws with matplotlib's Agg backend (no display needed) and
writes a PNG atomically (temporary file + `os.replace`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.errors import GaitbounceError
from gaitbounce.files import write_or_raise

if TYPE_CHECKING:
    from gaitbounce.model.evaluator import Evaluation
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil
    from gaitbounce.sensing.classify import ClassificationResult

__all__ = ["SPECTRUM_BINS_SHOWN", "TIP_PATH_FRAME", "plot_bounce", "plot_spectra", "plot_tip_path"]

SPECTRUM_BINS_SHOWN = 32
"""Leading bins of the 128-bin spectrum F that `plot_spectra` draws by default."""

TIP_PATH_FRAME = "body frame: origin at the body's front centre, y forward, z up, unpitched"
"""The frame the tip-path figure is drawn in, as its axes note says (docs/design.md)."""


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (figures are only written)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _needs(evaluation: Evaluation, index: int, *names: str) -> int:
    for name in names:
        if getattr(evaluation, name) is None:
            raise GaitbounceError(
                f"the evaluation has no {name!r}; evaluate with keep_intermediates=True"
            )
    count = len(evaluation.genomes)
    if not isinstance(index, int | np.integer) or not 0 <= index < count:
        raise GaitbounceError(f"index must be an integer in [0, {count - 1}], got {index!r}")
    return int(index)


def _finish(fig, ax, path: str | Path) -> Path:
    """The house style of a one-axes figure (grid, small legend, tight layout), saved."""
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    return save_figure(fig, path)


def save_figure(fig, path: str | Path) -> Path:
    """Write `fig` as a PNG (120 dpi) atomically and close it; returns the path.

    Raises:
        GaitbounceError: the file cannot be written.

    """
    try:
        return write_or_raise(path, lambda handle: fig.savefig(handle, format="png", dpi=120))
    finally:
        pyplot().close(fig)


def _titled(what: str, name: str | None) -> str:
    """`what`, of the gait `name` when one is given: "Gait bounce of swimming per soil"."""
    return what.format(of=f" of {name}" if name else "")


def _labels(evaluation: Evaluation, soils: Sequence[Soil] | None) -> list[str]:
    if soils is None:
        return list(evaluation.soil_names)
    return [soil.name for soil in soils]


def plot_bounce(
    evaluation: Evaluation,
    soils: Sequence[Soil] | None,
    index: int,
    path: str | Path,
    name: str | None = None,
) -> Path:
    """Bounce B (Eq. 3, 4) per soil against time over one gait cycle, in degrees.

    Args:
        evaluation: an evaluation with intermediates.
        soils: the soils evaluated, for the legend (None: the evaluation's soil names).
        index: which gait of the batch.
        path: PNG file to write.
        name: the gait's name, for the title (None: no name).

    Returns:
        The written path.

    Raises:
        GaitbounceError: intermediates missing, index out of range, or the file not writable.

    """
    i = _needs(evaluation, index, "bounce", "trajectory")
    traj, bounce = evaluation.trajectory, evaluation.bounce
    assert traj is not None and bounce is not None  # checked by _needs
    n = int(traj.lengths[i])
    t = traj.time_s[i, :n]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, b in zip(_labels(evaluation, soils), bounce[:, i, :n], strict=True):
        ax.plot(t, np.degrees(b), label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("gait bounce B (deg)")
    ax.set_title(_titled("Gait bounce{of} per soil (Eq. 4)", name))
    return _finish(fig, ax, path)


def plot_spectra(
    evaluation: Evaluation,
    soils: Sequence[Soil] | None,
    index: int,
    path: str | Path,
    bins: int = SPECTRUM_BINS_SHOWN,
    name: str | None = None,
) -> Path:
    """Bounce spectrum F (the 128-bin vector of Eq. 5) per soil, in rad; the first `bins` bins.

    The title names the gait and says which bins of how many are shown ("bins 0-31 of 128").

    Args:
        evaluation: an evaluation with intermediates.
        soils: the soils, for the legend (None: the evaluation's soil names).
        index: which gait of the batch.
        path: PNG file to write.
        bins: number of leading bins to draw (cycles per gait), 1..128.
        name: the gait's name, for the title (None: no name).

    Returns:
        The written path.

    Raises:
        GaitbounceError: intermediates missing, index out of range, or the file not writable.

    """
    i = _needs(evaluation, index, "spectra")
    assert evaluation.spectra is not None  # checked by _needs
    spectra = evaluation.spectra[:, i, :]
    bins = int(np.clip(bins, 1, spectra.shape[-1]))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    k = np.arange(bins)
    for label, f in zip(_labels(evaluation, soils), spectra, strict=True):
        ax.plot(k, f[:bins], marker=".", label=label)
    ax.set_xlabel("frequency (cycles per gait)")
    ax.set_ylabel("amplitude |F| (rad)")
    total = spectra.shape[-1]
    shown = f"bins 0-{bins - 1} of {total}" if bins < total else f"all {total} bins"
    ax.set_title(_titled("Bounce spectra{of} per soil (F of Eq. 5), " + shown, name))
    return _finish(fig, ax, path)


def plot_tip_path(
    evaluation: Evaluation,
    robot: Robot,
    index: int,
    path: str | Path,
    name: str | None = None,
) -> Path:
    """Left fingertip path in the y-z plane (mm), contact samples marked, ground line z = -r.

    Drawn in the body frame (`TIP_PATH_FRAME`), which the figure states under its title.

    Args:
        evaluation: an evaluation with intermediates.
        robot: the robot (for r and l).
        index: which gait of the batch.
        path: PNG file to write.
        name: the gait's name, for the title (None: no name).

    Returns:
        The written path.

    Raises:
        GaitbounceError: intermediates missing, index out of range, or the file not writable.

    """
    i = _needs(evaluation, index, "contact_point", "contact", "trajectory")
    traj, point, contact = evaluation.trajectory, evaluation.contact_point, evaluation.contact
    assert traj is not None and point is not None and contact is not None  # checked by _needs
    n = int(traj.lengths[i])
    tip = point[i, :n] * 1000.0
    alpha = contact[i, :n]
    r = robot.params.body_radius_m * 1000.0
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(tip[:, 1], tip[:, 2], color="0.6", lw=1, label="contact point path")
    ax.scatter(tip[alpha, 1], tip[alpha, 2], s=8, color="tab:red", label="in contact")
    ax.scatter(tip[~alpha, 1], tip[~alpha, 2], s=8, color="tab:blue", label="in the air")
    ax.plot(tip[0, 1], tip[0, 2], "k^", label="start")
    ax.axhline(-r, color="k", lw=1, ls="--", label="ground z = -r")
    ax.set_xlabel("y, forward (mm, body frame)")
    ax.set_ylabel("z, up (mm, body frame)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(
        _titled("Path of the fingertip's contact point{of} (left arm)", name)
        + f"\n{TIP_PATH_FRAME}",
        fontsize=10,
    )
    return _finish(fig, ax, path)


def plot_gait(
    evaluation: Evaluation,
    robot: Robot,
    soils: Sequence[Soil] | None,
    name: str,
    out_dir: str | Path,
) -> list[Path]:
    """Write gait `0` of `evaluation`'s bounce, spectra and tip-path figures into `out_dir`.

    The files are NAME_bounce.png, NAME_spectra.png and NAME_tip_path.png, with `name` reduced
    to letters, digits, '-' and '_'.
    """
    out = Path(out_dir)
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "gait"
    return [
        plot_bounce(evaluation, soils, 0, out / f"{stem}_bounce.png", name=name),
        plot_spectra(evaluation, soils, 0, out / f"{stem}_spectra.png", name=name),
        plot_tip_path(evaluation, robot, 0, out / f"{stem}_tip_path.png", name=name),
    ]


def plot_confusion(result: ClassificationResult, title: str, path: str | Path) -> Path:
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


CULL_COLOURS = {
    "one agent on its own": "#4c72b0",
    "the paper's agents together": "#dd8452",
    "kept by the paper's agents, colliding (exact agent)": "#c44e52",
}
"""Legend of the cull-stats bar chart: colour of each kind of bar."""


def plot_cull_statistics(
    stats: Mapping[str, float | int], agents: Sequence[str], path: str | Path
) -> Path:
    """Bar chart: each agent's share of flagged via poses, and what the point agents miss.

    Every bar is a share of all defined vias (the axis says so, with their number); the two red
    bars also state their share of the vias the paper's agents keep, the figure `gaitbounce
    cull-stats` prints, so that text and bar agree. A legend names the three kinds of bar.

    Args:
        stats: `gaitbounce.collision.cull.cull_statistics` output.
        agents: the agent names, in display order (`gaitbounce.collision.agents.AGENTS`).
        path: the PNG to write.

    """
    from matplotlib.patches import Patch

    plt = pyplot()
    defined = max(int(stats["defined_vias"]), 1)
    labels = [
        *agents,
        "paper (any)",
        "kept by paper,\nexact: pose",
        "kept by paper,\nexact: motion",
    ]
    values = [100 * stats[f"pose_flagged_share[{name}]"] for name in (*agents, "paper")]
    values += [
        100 * stats["paper_free_exact_collides"] / defined,
        100 * stats["paper_free_exact_collides_swept"] / defined,
    ]
    texts = [f"{value:.2f} %" for value in values]
    for k, key in enumerate(
        ("paper_free_exact_collides_share", "paper_free_exact_collides_swept_share")
    ):
        texts[len(agents) + 1 + k] += f" ({100 * stats[key]:.2f} % of the kept vias)"
    blue, orange, red = CULL_COLOURS.values()
    colours = [blue] * len(agents) + [orange, red, red]
    fig, ax = plt.subplots(figsize=(8.0, 4.2))
    bars = ax.barh(labels[::-1], values[::-1], color=colours[::-1])
    ax.bar_label(bars, labels=texts[::-1], padding=3, fontsize=8)
    ax.set_xlabel(f"share of all {stats['defined_vias']} defined vias, %")
    ax.set_title(
        f"Culling agents on {stats['gaits']} random paper-initialised gaits\n"
        f"{stats['defined_vias']} defined vias, {stats['paper_kept_vias']} kept by the paper's "
        "agents",
        fontsize=10,
    )
    ax.set_xlim(0, max(values) * 1.6 + 0.5)
    handles = [Patch(color=colour, label=label) for label, colour in CULL_COLOURS.items()]
    ax.legend(handles=handles, fontsize="small", loc="upper right")
    fig.tight_layout()
    return save_figure(fig, path)
