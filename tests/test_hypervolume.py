"""Hypervolume: hand-computed cases and an independent count of unit cells."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gaitbounce.errors import ConfigError
from gaitbounce.evolution.hypervolume import hypervolume


def test_two_objectives_by_hand():
    # staircase under (4, 4): (4-1)(4-3) + (4-2)(3-2) + (4-3)(2-1) = 3 + 2 + 1
    front = [[1, 3], [2, 2], [3, 1]]
    assert hypervolume(front, (4, 4)) == 6.0
    # a dominated point, a point beyond the reference and a duplicate change nothing
    assert hypervolume([*front, [3, 3], [5, 0], [2, 2]], (4, 4)) == 6.0
    assert hypervolume([[4, 0], [0, 4]], (4, 4)) == 0.0  # on the reference's bounds: no volume


def test_three_objectives_by_hand():
    assert hypervolume([[1, 1, 1]], (2, 3, 4)) == 6.0  # one box, 1 x 2 x 3
    # boxes of 2 x 2 x 1 = 4 and 1 x 1 x 2 = 2 overlapping in [1, 2]^3 = 1
    assert hypervolume([[0, 0, 1], [1, 1, 0]], (2, 2, 2)) == 5.0
    assert hypervolume(np.empty((0, 3)), (1, 1, 1)) == 0.0


def _cells(points: np.ndarray, reference: tuple[int, ...]) -> int:
    """Unit cells of the integer grid below `reference` dominated by some point (brute force)."""
    ranges = [range(int(np.min(points[:, k])), reference[k]) for k in range(points.shape[1])]
    return sum(
        bool(np.any(np.all(points <= np.array(cell), axis=1)))
        for cell in itertools.product(*ranges)
    )


@pytest.mark.parametrize("dims", [2, 3])
def test_random_integer_fronts_match_a_count_of_unit_cells(dims):
    rng = np.random.default_rng(dims)
    reference = (9,) * dims
    for _ in range(20):
        points = rng.integers(0, 11, size=(int(rng.integers(1, 12)), dims))
        assert hypervolume(points, reference) == _cells(points, reference)


@pytest.mark.parametrize(
    ("points", "reference"),
    [
        ([[1.0]], (2.0,)),
        ([[1, 2, 3, 4]], (5, 5, 5, 5)),
        ([[1, 2]], (3, 3, 3)),
        ([[np.nan, 1]], (2, 2)),
    ],
)
def test_bad_shapes_and_values_are_refused(points, reference):
    with pytest.raises(ConfigError, match="hypervolume needs"):
        hypervolume(points, reference)


def test_a_pareto_run_records_its_front_hypervolume_per_generation(tmp_path):
    import csv
    import json

    from gaitbounce.cli import main

    out = tmp_path / "front"
    argv = ["evolve", "--out", str(out), "--objective", "pareto", "--seed", "1"]
    argv += ["--population", "12", "--generations", "4", "--no-progress", "--no-figures"]
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["hypervolume_reference"] == [0.0, 0.0, 10.0]
    with (out / "history.csv").open(encoding="utf-8", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 5 and all(float(r["hypervolume"]) >= 0 for r in rows)
    front = json.loads((out / "pareto.json").read_text())["front"]
    points = [gait["fitness"] for gait in front]
    assert float(rows[-1]["hypervolume"]) == hypervolume(points, (0.0, 0.0, 10.0)) > 0
    # each front gait better than the reference holds its own box [f, r] inside the volume
    inside = [f for f in points if all(v < r for v, r in zip(f, (0.0, 0.0, 10.0), strict=True))]
    assert inside
    for f in inside:
        box = (0.0 - f[0]) * (0.0 - f[1]) * (10.0 - f[2])
        assert 0 < box <= float(rows[-1]["hypervolume"])
