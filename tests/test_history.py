"""What a run records in user units: history.csv, best_gait.json, the progress bar, old runs."""

from __future__ import annotations

import csv
import io
import json
import shutil

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.errors import GaitbounceError
from gaitbounce.evolution.config import RunConfig
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES
from gaitbounce.evolution.runner import run_evolution
from gaitbounce.files import number_text
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.objectives import OBJECTIVE_COLUMNS, OBJECTIVE_UNITS, in_user_units
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import default_soils

UNIT_COLUMNS = [
    "discriminability_rad2",
    "distance_mm",
    "probe_mm2",
    "energy_j",
    "efficiency_mm_per_j",
]
EXTREMES = {
    "discriminability_rad2": "max",
    "distance_mm": "max",
    "probe_mm2": "min",
    "energy_j": "min",
    "efficiency_mm_per_j": "max",
}


def _history(out) -> list[dict[str, str]]:
    text = (out / "history.csv").read_text(encoding="utf-8")
    return list(csv.DictReader(io.StringIO(text)))


def _population(out) -> dict[str, np.ndarray]:
    """The last checkpoint's per-individual objective values (SI), keyed as the objectives."""
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    with np.load(out / "checkpoint" / state["npz"], allow_pickle=False) as data:
        return {k.removeprefix("info__"): data[k] for k in data.files if k.startswith("info__")}


@pytest.fixture(scope="module", params=["disc+distance", "pareto"])
def run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("history") / request.param.replace("+", "_")
    config = RunConfig.from_dict(
        {"objective": request.param, "population": 12, "generations": 3, "seed": 3}
    )
    run_evolution(config, out, progress=False, figures=False)
    return out


def test_user_units_are_named_the_same_in_every_file():
    assert [OBJECTIVE_COLUMNS[k] for k in OBJECTIVE_COLUMNS] == UNIT_COLUMNS
    values = {"discriminability": 3e-4, "distance": 0.0765, "probe": 0.0123, "energy": 2.5}
    values["efficiency"] = 0.0306
    assert in_user_units(values) == {
        "discriminability_rad2": 3e-4,
        "distance_mm": 0.0765 * 1e3,
        "probe_mm2": 0.0123 * 1e6,
        "energy_j": 2.5,
        "efficiency_mm_per_j": 0.0306 * 1e3,
    }
    with pytest.raises(GaitbounceError, match=r"not objectives: \['fitness'\]"):
        in_user_units({"fitness": 1.0})


def test_history_best_columns_hold_the_best_gait_and_extremes_are_named_apart(run):
    rows = _history(run)
    header = list(rows[0])
    for name in UNIT_COLUMNS:
        extreme = f"{name}_{EXTREMES[name]}"
        assert header.index(f"{name}_best") + 3 == header.index(extreme), header
    last = rows[-1]
    best = Gait.from_json(run / "best_gait.json")
    assert sorted(best.metadata["objectives"]) == sorted(UNIT_COLUMNS)
    for name, value in best.metadata["objectives"].items():
        assert float(last[f"{name}_best"]) == value, name
    population = {  # (12,) arrays in user units
        OBJECTIVE_COLUMNS[k]: v * OBJECTIVE_UNITS[k][1] for k, v in _population(run).items()
    }
    for name in UNIT_COLUMNS:
        v = np.asarray(population[name], dtype=float)
        extreme = np.max(v) if EXTREMES[name] == "max" else np.min(v)
        assert float(last[f"{name}_{EXTREMES[name]}"]) == float(extreme)
        assert float(last[f"{name}_mean"]) == float(np.mean(v))
        assert float(last[f"{name}_std"]) == float(np.std(v))
    # the best gait is not the best in every column: the two are different numbers
    assert any(last[f"{n}_best"] != last[f"{n}_{EXTREMES[n]}"] for n in UNIT_COLUMNS)


def test_best_gait_json_records_its_objectives_in_user_units(run):
    best = Gait.from_json(run / "best_gait.json")
    raw = Evaluator(Robot.default(), default_soils()).evaluate(best.genome).row(0)
    recorded = best.metadata["objectives"]
    assert recorded["distance_mm"] == raw["distance"] * 1e3
    assert recorded["probe_mm2"] == raw["probe"] * 1e6
    assert recorded["efficiency_mm_per_j"] == raw["efficiency"] * 1e3
    assert recorded["discriminability_rad2"] == raw["discriminability"]
    assert recorded["energy_j"] == raw["energy"]
    assert json.loads((run / "config.json").read_text())["run_format"] == 3


def test_the_progress_bar_shows_the_best_gaits_objectives_in_user_units(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["evolve", "--out", str(out), "--population", "12", "--generations", "3"]
    assert main([*argv, "--seed", "3", "--no-figures"]) == 0
    bar = capsys.readouterr().err.split("\r")
    last = [text for text in bar if "gen=3 " in text][-1]
    metadata = Gait.from_json(out / "best_gait.json").metadata
    best = metadata["objectives"]
    assert f"best: discriminability {best['discriminability_rad2']:.3e} rad^2, " in last
    assert f"distance {number_text('{:.1f}', best['distance_mm'])} mm per cycle" in last
    fitness = metadata["fitness"][0]  # minimised and scaled: internal, not shown
    assert "best=" not in last and f"{fitness:.4g}" not in last and f"{fitness:.3f}" not in last
    fisher = EVOLVE_OBJECTIVES["robust"].describe
    assert fisher is not None and fisher(np.array([-8.634])) == "Fisher ratio 8634"
    separation = EVOLVE_OBJECTIVES["classification"].describe  # the fitness is -D_min
    assert separation is not None
    assert separation(np.array([-2.345])) == "min Mahalanobis distance 2.345"


@pytest.mark.parametrize(
    ("run_format", "named"),
    [
        (None, "run format 1 (objective values in SI units"),  # before units were named
        (2, "run format 2 (user units"),  # before via moves and the wider start region
        ([3], "run format [3] (unknown to this gaitbounce)"),  # tampered: not a number
    ],
)
def test_a_run_of_an_old_file_format_is_refused_on_resume_and_kept(
    tmp_path, run, capsys, run_format, named
):
    old = tmp_path / "old"
    shutil.copytree(run, old)
    doc = json.loads((old / "config.json").read_text())
    if run_format is None:
        del doc["run_format"]
    else:
        doc["run_format"] = run_format
    (old / "config.json").write_text(json.dumps(doc))
    before = {p.name: p.read_bytes() for p in old.iterdir() if p.is_file()}
    assert main(["evolve", "--resume", str(old), "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: cannot resume {old}: ")
    assert named in err[0] and "writes run format 3 (" in err[0]
    assert "start a new run in another folder" in err[0]
    assert {p.name: p.read_bytes() for p in old.iterdir() if p.is_file()} == before


def test_the_spectra_figure_plots_f_in_rad_and_says_so(monkeypatch, tmp_path):
    import gaitbounce.plots as plots

    drawn = []
    monkeypatch.setattr(plots, "save_figure", lambda fig, path: drawn.append(fig) or path)
    evaluation = Evaluator(Robot.default(), default_soils()).evaluate_gait(Gait.preset("swimming"))
    plots.plot_spectra(evaluation, None, 0, tmp_path / "spectra.png")
    (ax,) = drawn[0].axes
    assert "(rad" in ax.get_ylabel() and "deg" not in ax.get_ylabel()
    lines = ax.get_lines()
    assert len(lines) == 6
    for line, spectrum in zip(lines, evaluation.spectra[:, 0, :32], strict=True):
        np.testing.assert_array_equal(line.get_ydata(), spectrum)
