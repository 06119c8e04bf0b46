"""The sweep file: the grid of evolution runs a sweep expands to (`gaitbounce.evolution.sweep`).

A sweep file (TOML) has two tables:

- `[fixed]`: settings shared by every run, in the TOML form of `gaitbounce evolve --config`
  (`RunConfig`: objective, soils, population, generations, seed, max_evaluations,
  stall_generations, checkpoint_every, cull, cull_swept, urdf, soil_file and the tables [ga],
  [evaluator], [weights]);
- `[grid]`: the axes, each a non-empty list of values for one of those keys, or of a key of a
  sub-table (`[grid.ga] crossover = ["one_point", "uniform"]`).

The runs are the Cartesian product of the axes, at most `MAX_RUNS`. Relative paths are taken
from the sweep file's folder. Each run gets a stable, readable id, e.g.
`objective=distance_seed=1-3fa2b1c0`: the grid values (sanitised, seed last) and the first 8 hex
digits of the SHA-256 of the run's settings, so that changing any setting makes a new run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gaitbounce.errors import ConfigError, unknown_text
from gaitbounce.evolution.config import RunConfig, resolve_paths

__all__ = ["MAX_RUNS", "SweepRun", "SweepSpec", "load_sweep", "parse_sweep", "value_text"]

MAX_RUNS = 1000
"""Most runs one sweep file may expand to; split larger studies into several sweeps."""

TOP_KEYS = (
    "objective",
    "soils",
    "soil_file",
    "urdf",
    "population",
    "generations",
    "max_evaluations",
    "stall_generations",
    "checkpoint_every",
    "cull",
    "cull_swept",
    "seed",
)
"""Scalar `RunConfig` keys a grid axis may vary, in the order they appear in run ids."""
TABLE_KEYS = ("ga", "evaluator", "weights")
"""`RunConfig` sub-tables whose keys a grid axis may vary (`[grid.ga]`, ...)."""
ID_TEXT_MAX = 96


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep.

    Attributes:
        id: the run's folder name under `DIR/runs/`.
        point: grid key (dotted for sub-tables, e.g. "ga.crossover") -> value, axis order.
        settings: the run's full settings in TOML form (fixed merged with the point, URDF
            paths made absolute); `RunConfig.from_dict(settings)` rebuilds `config`.
        settings_sha256: SHA-256 of the settings as written in the sweep file.
        config: the validated `RunConfig`.

    """

    id: str
    point: dict[str, Any]
    settings: dict[str, Any]
    settings_sha256: str
    config: RunConfig

    @property
    def group(self) -> str:
        """Label of the run's configuration: its grid point without the seed ("all" if none)."""
        parts = [f"{k}={value_text(v)}" for k, v in self.point.items() if k != "seed"]
        return " ".join(parts) or "all"


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file.

    Attributes:
        source: the file (or "sweep" for an in-memory table).
        fixed: the `[fixed]` table.
        axes: grid key -> list of values, in id order (seed last).
        runs: the expanded runs, in grid order (the last axis varies fastest).

    """

    source: str
    fixed: dict[str, Any]
    axes: dict[str, list[Any]]
    runs: tuple[SweepRun, ...]


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (see the module docstring for its form).

    Raises:
        ConfigError: unreadable or malformed TOML, or any problem `parse_sweep` reports.

    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"cannot read sweep file {path}: {err}") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: malformed TOML: {err}") from err
    return parse_sweep(data, base_dir=path.parent, source=str(path))


def parse_sweep(
    data: Mapping[str, Any], base_dir: str | Path = ".", source: str = "sweep"
) -> SweepSpec:
    """Expand a sweep table into validated runs.

    Args:
        data: the TOML document: `[fixed]` (optional) and `[grid]` (required).
        base_dir: folder relative URDF paths are taken from (the sweep file's).
        source: name used in error messages.

    Returns:
        The `SweepSpec`.

    Raises:
        ConfigError: unknown keys, a grid axis that is not a non-empty list (or repeats a
            value), a key set both in `[fixed]` and `[grid]`, more than `MAX_RUNS` runs, or a
            run whose settings `RunConfig` rejects (the message names the run).

    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a table, got {type(data).__name__}")
    unknown = [key for key in data if key not in ("fixed", "grid")]
    if unknown:
        raise ConfigError(f"{source}: {unknown_text('top-level key', unknown, ('fixed', 'grid'))}")
    fixed = data.get("fixed", {})
    if not isinstance(fixed, Mapping):
        raise ConfigError(f"{source}: [fixed] must be a table, got {fixed!r}")
    fixed = _normalise(dict(fixed))
    grid = data.get("grid")
    if not isinstance(grid, Mapping) or not grid:
        raise ConfigError(
            f"{source}: needs a [grid] table with at least one axis, e.g. seed = [0, 1, 2]"
        )
    axes = _axes(grid, source)
    for key in axes:
        table, _, sub = key.partition(".")
        inner = fixed.get(table) if sub else None
        if (not sub and key in fixed) or (isinstance(inner, Mapping) and sub in inner):
            raise ConfigError(f"{source}: {key} is set both in [fixed] and in [grid]; keep one")
    count = math.prod(len(v) for v in axes.values())
    if count > MAX_RUNS:
        sizes = " x ".join(f"{len(v)} {k}" for k, v in axes.items())
        raise ConfigError(
            f"{source}: the grid expands to {count} runs ({sizes}), more than the limit of "
            f"{MAX_RUNS}; split the sweep into several files"
        )
    base = Path(base_dir)
    runs = []
    for values in itertools.product(*axes.values()):
        point = dict(zip(axes, values, strict=True))
        written = _merge(fixed, point)
        sha = hashlib.sha256(_canonical(written).encode("utf-8")).hexdigest()
        run_id = _run_id(point, sha)
        settings = resolve_paths(written, base)  # paths relative to the sweep file
        try:
            config = RunConfig.from_dict(settings, where=f"{source}: run {run_id}")
        except ConfigError as err:
            raise ConfigError(f"{err} (grid point {_point_text(point)})") from None
        runs.append(SweepRun(run_id, point, settings, sha, config))
    return SweepSpec(source=source, fixed=fixed, axes=axes, runs=tuple(runs))


def _axes(grid: Mapping[str, Any], source: str) -> dict[str, list[Any]]:
    found: dict[str, list[Any]] = {}
    valid = [*TOP_KEYS, *(f"[grid.{t}]" for t in TABLE_KEYS)]
    for key, value in grid.items():
        if key in TABLE_KEYS and isinstance(value, Mapping):
            if not value:
                raise ConfigError(f"{source}: [grid.{key}] is empty; give at least one axis")
            for sub, inner in value.items():
                found[f"{key}.{sub}"] = _axis(f"{key}.{sub}", inner, source)
        elif key in TOP_KEYS:
            found[key] = _axis(key, value, source)
        else:
            raise ConfigError(f"{source}: {unknown_text('grid key', [key], valid)}")
    order = {k: i for i, k in enumerate(TOP_KEYS)}
    # Readable ids: the top-level keys in TOP_KEYS order, then sub-table keys, the seed last.
    ranked = sorted(
        found,
        key=lambda k: (k == "seed", order.get(k, len(order)), k),
    )
    return {k: found[k] for k in ranked}


def _axis(key: str, value: object, source: str) -> list[Any]:
    if not isinstance(value, list):
        raise ConfigError(
            f"{source}: grid.{key} must be a list of values (e.g. {key} = [a, b]), got {value!r}"
        )
    if not value:
        raise ConfigError(f"{source}: grid.{key} is empty; give at least one value")
    values = [_normalise_value(key, v) for v in value]
    for v in values:
        if isinstance(v, Mapping):
            raise ConfigError(f"{source}: grid.{key} values must not be tables, got {v!r}")
    texts = [_canonical(v) for v in values]
    repeated = sorted({t for t in texts if texts.count(t) > 1})
    if repeated:
        raise ConfigError(f"{source}: grid.{key} lists {', '.join(repeated)} more than once")
    return values


def _normalise_value(key: str, value: Any) -> Any:
    """A soil set as a list of names (a comma-separated string is split), others unchanged."""
    if key == "soils" and isinstance(value, str):
        return [s.strip() for s in value.split(",") if s.strip()]
    return value


def _normalise(table: dict[str, Any]) -> dict[str, Any]:
    if "soils" in table:
        table["soils"] = _normalise_value("soils", table["soils"])
    return table


def _merge(fixed: Mapping[str, Any], point: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in fixed.items()}
    for key, value in point.items():
        table, _, sub = key.partition(".")
        if sub:
            inner = out.setdefault(table, {})
            if not isinstance(inner, dict):
                raise ConfigError(f"[fixed] {table} must be a table, got {inner!r}")
            inner[sub] = value
        else:
            out[key] = value
    return out


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def value_text(value: Any, sep: str = "+") -> str:
    """A grid value as text for run ids and summary tables (lists joined by `sep`)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return sep.join(value_text(v, sep) for v in value)
    return str(value)


def _point_text(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={value_text(v, ',')}" for k, v in point.items())


def _run_id(point: Mapping[str, Any], sha: str) -> str:
    parts = []
    for key, value in point.items():
        text = Path(value).stem if key == "urdf" and isinstance(value, str) else value
        parts.append(f"{key}={value_text(text)}")
    readable = re.sub(r"[^A-Za-z0-9.+=_-]+", "-", "_".join(parts))[:ID_TEXT_MAX].strip("-_.")
    return f"{readable}-{sha[:8]}" if readable else sha[:8]
