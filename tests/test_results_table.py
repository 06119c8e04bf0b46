"""evaluations.csv: one row per evaluated gait, in user units, the best gait among them."""

from __future__ import annotations

import csv
import json

import numpy as np

from gaitbounce.cli import main
from gaitbounce.evolution.evaluations import GENE_COLUMNS, evaluation_fields, evaluation_lines
from gaitbounce.model.objectives import OBJECTIVE_COLUMNS

RUN = ["--seed", "1", "--population", "12", "--generations", "4", "--no-progress", "--no-figures"]


def _table(path):
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _best_row(rows, best):
    genome = [str(v) for v in best["genome"]]
    return [r for r in rows if [r[c] for c in GENE_COLUMNS] == genome]


def test_one_row_per_evaluation_and_the_best_gait_is_its_row(tmp_path):
    out = tmp_path / "run"
    assert main(["evolve", "--out", str(out), *RUN]) == 0
    rows = _table(out / "evaluations.csv")
    history = _table(out / "history.csv")
    # 12 at generation 0, then the offspring of each generation: the counts history.csv gives
    counts = [int(h["evaluations"]) for h in history]
    per_generation = [sum(r["generation"] == str(g) for r in rows) for g in range(5)]
    assert per_generation == [counts[0]] + list(np.diff(counts))
    assert len(rows) == counts[-1] == 52
    assert [int(r["individual"]) for r in rows[:12]] == list(range(12))
    best = json.loads((out / "best_gait.json").read_text())
    found = _best_row(rows, best)
    assert found, "the best gait is not among the evaluated rows"
    for column, value in best["metadata"]["objectives"].items():
        assert float(found[0][column]) == value, column  # the same float, user units
    assert float(found[0]["fitness"]) == best["metadata"]["fitness"][0]
    # the best of the table (lowest fitness) is the best gait
    lowest = min(rows, key=lambda r: float(r["fitness"]))
    assert float(lowest["fitness"]) == best["metadata"]["fitness"][0]
    assert [lowest[c] for c in GENE_COLUMNS] == [str(v) for v in best["genome"]]


def test_a_pareto_run_names_each_fitness_column(tmp_path):
    out = tmp_path / "run"
    assert main(["evolve", "--out", str(out), "--objective", "pareto", *RUN]) == 0
    with (out / "evaluations.csv").open(encoding="utf-8") as handle:
        header = handle.readline().strip().split(",")
    assert header[-3:] == ["fitness_1", "fitness_2", "fitness_3"]
    assert header[2:29] == list(GENE_COLUMNS) and header[29:34] == list(OBJECTIVE_COLUMNS.values())
    front = json.loads((out / "pareto.json").read_text())["front"]
    rows = _table(out / "evaluations.csv")
    for gait in front:  # every front gait is an evaluated row with its fitness
        found = _best_row(rows, gait)
        assert found and [float(found[0][f"fitness_{i}"]) for i in (1, 2, 3)] == gait["fitness"]


def test_rows_are_in_user_units():
    genomes = np.zeros((1, 27), dtype=np.int64)
    genomes[0, :3] = (10, -20, 30)
    values = {"discriminability": [2e-4], "distance": [0.0125], "probe": [3e-6], "energy": [0.5]}
    values["efficiency"] = [0.025]
    fields = evaluation_fields(genomes, {k: np.array(v) for k, v in values.items()}, [1.5])
    (line,) = evaluation_lines(7, fields)
    assert line.endswith("\n") and line.count("\n") == 1
    row = line[:-1].split(",")
    assert row[:5] == ["7", "0", "10", "-20", "30"]
    # mm per cycle, mm^2, J per cycle, mm per J
    assert [float(v) for v in row[29:]] == [2e-4, 12.5, 3.0, 0.5, 25.0, 1.5]
