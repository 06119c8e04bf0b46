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

__all__ = [
    "EVALUATIONS_FILE",
    "GENE_COLUMNS",
    "evaluation_fields",
    "evaluation_lines",
    "evaluations_header",
    "evaluations_text",
    "read_evaluations",
]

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


def evaluation_fields(
    genomes: np.ndarray, objectives: Mapping[str, np.ndarray], fitness: np.ndarray
) -> np.ndarray:
    """Each gait's evaluations.csv fields after `generation,individual`, as one text.

    A gait's text depends on that gait alone, so `gaitbounce evolve --workers N` formats each
    chunk on its worker.

    Args:
        genomes: (n, 27) int, degrees, as evaluated.
        objectives: (n,) SI arrays keyed as `OBJECTIVE_KEYS`.
        fitness: (n,) or (n, M) values the GA minimised.

    Returns:
        (n,) object array of str: the genes, the objectives in user units and the fitness,
        comma-separated (shortest round-trip floats).

    """
    f = np.asarray(fitness, dtype=float).reshape(len(genomes), -1)
    values = np.stack(
        [
            np.asarray(objectives[k], dtype=float) * obj.OBJECTIVE_UNITS[k][1]
            for k in obj.OBJECTIVE_KEYS
        ],
        axis=1,
    )
    texts = [
        ",".join([*map(str, genome), *map(repr, v), *map(repr, fi)])
        for genome, v, fi in zip(
            np.asarray(genomes).tolist(), values.tolist(), f.tolist(), strict=True
        )
    ]
    out = np.empty(len(texts), dtype=object)
    out[:] = texts
    return out


def evaluation_lines(generation: int, fields: np.ndarray) -> list[str]:
    """evaluations.csv lines of one generation: `generation,individual,` + `evaluation_fields`."""
    return [f"{generation},{i},{text}\n" for i, text in enumerate(fields)]


def evaluations_text(entry: EvolveObjective, lines: list[str]) -> str:
    """The whole evaluations.csv: its header, then `lines` (as `evaluation_lines` returns)."""
    return ",".join(evaluations_header(entry)) + "\n" + "".join(lines)


def read_evaluations(
    out: Path, entry: EvolveObjective, generation: int, evaluations: int
) -> list[str]:
    """A resumed run's evaluations.csv lines up to its checkpoint's `generation`.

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
        width = len(header)
        for row in reader:
            line = ",".join(row)  # as written: numbers, no field ever quoted
            plain = line.count(",") == width - 1 and not any(c in line for c in '"\r\n')
            if not row or not row[0].isdigit() or not plain:
                raise ConfigError(f"cannot resume {out}: {EVALUATIONS_FILE} has a malformed row")
            if int(row[0]) <= generation:
                rows.append(line + "\n")
    if len(rows) != evaluations:
        raise ConfigError(
            f"cannot resume {out}: {EVALUATIONS_FILE} holds {len(rows)} rows up to generation "
            f"{generation}, the checkpoint counts {evaluations} evaluations"
        )
    return rows
