"""What the figures say (`gaitbounce.plots`): the gait named in the titles, the spectrum bins
shown out of 128, the tip path's frame, and a cull-stats bar chart whose legend names each
colour and whose bars carry the percentages `cull-stats` prints (issue 18, item 9)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gaitbounce import plots
from gaitbounce.cli import main
from gaitbounce.collision import cull
from gaitbounce.model.gait import random_genomes


@pytest.fixture
def figures(monkeypatch) -> list:
    """Every figure a plot function saves, captured just before it is written and closed."""
    seen: list = []
    save = plots.save_figure

    def capture(fig, path):
        ax = fig.axes[0]
        legend = ax.get_legend()
        seen.append(
            {
                "path": str(path),
                "title": ax.get_title(),
                "xlabel": ax.get_xlabel(),
                "ylabel": ax.get_ylabel(),
                "legend": [t.get_text() for t in legend.get_texts()] if legend else [],
                "lines": [line.get_xdata() for line in ax.get_lines()],
                "bars": [(p.get_width(), p.get_facecolor()) for p in ax.patches],
                "texts": [t.get_text() for t in ax.texts],
            }
        )
        return save(fig, path)

    monkeypatch.setattr(plots, "save_figure", capture)
    return seen


def test_plot_titles_name_the_gait_the_bins_and_the_frame(figures, tmp_path, capsys):
    assert main(["plot", "probe", "--soils", "lete_sand,dry_sand_lll", "--out", str(tmp_path)]) == 0
    bounce, spectra, tip = figures
    assert bounce["title"] == "Gait bounce of probe per soil (Eq. 4)"
    assert bounce["legend"] == ["LETE sand", "Dry sand (LLL)"]
    assert spectra["title"] == "Bounce spectra of probe per soil (F of Eq. 5), bins 0-31 of 128"
    assert [list(x) for x in spectra["lines"]] == [list(range(32))] * 2  # what the title says
    assert tip["title"] == (
        "Path of the fingertip's contact point of probe (left arm)\n"
        "body frame: origin at the body's front centre, y forward, z up, unpitched"
    )
    assert tip["xlabel"] == "y, forward (mm, body frame)"
    assert tip["ylabel"] == "z, up (mm, body frame)"


def test_all_bins_are_said_so_and_no_name_leaves_the_title_plain(figures, tmp_path, robot):
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.soils import default_soils

    evaluation = Evaluator(robot, default_soils()).evaluate_gait(Gait.preset("swimming"))
    plots.plot_spectra(evaluation, None, 0, tmp_path / "s.png", bins=500)
    plots.plot_bounce(evaluation, None, 0, tmp_path / "b.png")
    assert figures[0]["title"] == "Bounce spectra per soil (F of Eq. 5), all 128 bins"
    assert len(figures[0]["lines"][0]) == 128
    assert figures[1]["title"] == "Gait bounce per soil (Eq. 4)"


def test_cull_stats_bars_agree_with_the_text_and_have_a_legend(figures, tmp_path, capsys, robot):
    png = tmp_path / "cull.png"
    assert main(["cull-stats", "--n", "64", "--seed", "3", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    stats = cull.cull_statistics(robot, random_genomes(robot, 64, np.random.default_rng(3)))
    (figure,) = figures
    assert figure["legend"] == [
        "one agent on its own",
        "the paper's agents together",
        "kept by the paper's agents, colliding (exact agent)",
    ]
    defined = stats["defined_vias"]
    assert figure["xlabel"] == f"share of all {defined} defined vias, %"
    # bars are drawn bottom-up: the last label first
    motion, pose = figure["bars"][0][0], figure["bars"][1][0]
    hits = stats["paper_free_exact_collides"]
    assert hits > 0  # the comparison below is between two non-zero numbers
    assert pose == pytest.approx(100 * hits / defined)
    assert motion == pytest.approx(100 * stats["paper_free_exact_collides_swept"] / defined)
    of_kept = 100 * hits / stats["paper_kept_vias"]
    label = f"{pose:.2f} % ({of_kept:.2f} % of the kept vias)"
    assert label in figure["texts"]
    printed = re.search(
        r"finds (\d+) colliding \(([\d.]+) % of the kept vias, ([\d.]+) % of all", out
    )
    assert printed is not None, out
    assert int(printed.group(1)) == hits
    assert printed.group(2) == f"{of_kept:.2f}" and printed.group(3) == f"{pose:.2f}"
    colours = {tuple(np.round(c, 3)) for _, c in figure["bars"][:2]}
    assert len(colours) == 1  # both "kept by paper" bars share the red of the legend
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
