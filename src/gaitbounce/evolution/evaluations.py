"""evaluations.csv: one row per gait a run evaluated, in user units (a results table for pandas).

Columns, in order:

- `generation` (0 for the initial population), `individual` (the gait's index among those that
  generation evaluated: the whole population at 0, the offspring after);
- the 27 genes as evaluated (culled and clipped), integer degrees: `start_roll_deg`,
  `start_pitch_deg`, `start_elbow_deg`, then `d1_roll_deg` ... `d8_elbow_deg`, the joint deltas
  to vias 1-8 (`gaitbounce.model.gait`);
- the five objectives under their names with units (`OBJECTIVE_COLUMNS`, e.g. `distance_mm`;
  distance and energy per cycle);
- what the GA minimised: `fitness` in the scalar mode, `fitness_1` ... `fitness_M` in the Pareto
  mode (the columns config.json's `objective_columns` names, in order).

The rows of a run number its `evaluations`. The file is rewritten (atomically) before each
checkpoint, so after a kill it holds at least the checkpoint's generations; a resume keeps the
rows up to the checkpoint's generation and checks they number its evaluations. Values are
shortest round-trip floats: same seed, same bytes. `pandas.read_csv("evaluations.csv")` reads it.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.evolution.registry import EvolveObjective
from gaitbounce.model import objectives as obj

__all__ = ["EVALUATIONS_FILE", "GENE_COLUMNS", "evaluation_rows", "evaluations_header"]

EVALUATIONS_FILE = "evaluations.csv"

_JOINTS = ("roll", "pitch", "elbow")
GENE_COLUMNS = tuple(f"start_{j}_deg" for j in _JOINTS) + tuple(
    f"d{v}_{j}_deg" for v in range(1, 9) for j in _JOINTS
)
"""Names of the 27 genes in evaluations.csv (degrees): the start, then the deltas to vias 1-8."""


def evaluations_header(entry: EvolveObjective) -> list[str]:
    """Columns of evaluations.csv for a run of `entry` (see the module docstring)."""
    fitness = (
        [f"fitness_{i + 1}" for i in range(len(entry.columns))] if entry.pareto else ["fitness"]
    )
    objectives = [obj.OBJECTIVE_COLUMNS[k] for k in obj.OBJECTIVE_KEYS]
    return ["generation", "individual", *GENE_COLUMNS, *objectives, *fitness]


def evaluation_rows(
    generation: int,
    genomes: np.ndarray,
    objectives: Mapping[str, np.ndarray],
    fitness: np.ndarray,
) -> list[list[str]]:
    """evaluations.csv rows of one generation's evaluated gaits.

    Args:
        generation: the generation that evaluated them.
        genomes: (n, 27) int, degrees, as evaluated.
        objectives: (n,) SI arrays keyed as `OBJECTIVE_KEYS`.
        fitness: (n,) or (n, M) values the GA minimised.

    """
    f = np.asarray(fitness, dtype=float).reshape(len(genomes), -1)
    values = np.stack(
        [
            np.asarray(objectives[k], dtype=float) * obj.OBJECTIVE_UNITS[k][1]
            for k in obj.OBJECTIVE_KEYS
        ],
        axis=1,
    )
    return [
        [
            str(generation),
            str(i),
            *map(str, genome.tolist()),
            *map(repr, v.tolist()),
            *map(repr, fi.tolist()),
        ]
        for i, (genome, v, fi) in enumerate(zip(np.asarray(genomes), values, f, strict=True))
    ]


def read_evaluations(
    out: Path, entry: EvolveObjective, generation: int, evaluations: int
) -> list[list[str]]:
    """A resumed run's evaluations.csv rows up to its checkpoint's `generation`.

    Raises:
        ConfigError: the file is missing, has other columns, or its rows up to `generation` do
            not number the checkpoint's `evaluations`.

    """
    path = out / EVALUATIONS_FILE
    if not path.is_file():
        raise ConfigError(f"cannot resume {out}: {EVALUATIONS_FILE} is missing")
    with path.open(encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header != evaluations_header(entry):
            raise ConfigError(f"cannot resume {out}: {EVALUATIONS_FILE} has other columns")
        rows = []
        for row in reader:
            if not row or not row[0].isdigit():
                raise ConfigError(f"cannot resume {out}: {EVALUATIONS_FILE} has a malformed row")
            if int(row[0]) <= generation:
                rows.append(row)
    if len(rows) != evaluations:
        raise ConfigError(
            f"cannot resume {out}: {EVALUATIONS_FILE} holds {len(rows)} rows up to generation "
            f"{generation}, the checkpoint counts {evaluations} evaluations"
        )
    return rows
