"""Plug-in objectives: `gaitbounce evolve --objective my_module:my_function`.

The function is imported from `my_module` (found on `sys.path`, then in the current folder, then,
on a resume, in the folder config.json records for it) and is called once per generation:

    def my_function(evaluation: gaitbounce.Evaluation, evaluator: gaitbounce.Evaluator)
        -> np.ndarray  # (P,) or (P, M) values to MINIMISE, finite

`evaluation.objectives` holds the five objectives of the P gaits in SI units (`distance` m per
cycle, ...), `evaluation.genomes` the genomes as evaluated; `evaluator.robot` and
`evaluator.soils` are the run's. Optional attributes of the function:

- `columns`: names of the M fitness columns (default `("fitness",)`); two or more = NSGA-II;
- `keep_intermediates = True`: the evaluation also holds spectra, bounce, sinkage, ...;
- `reference`: Pareto mode, the hypervolume reference point (M values) for history.csv.

Each gait's values must depend on that gait alone (as the built-in objectives'), so that
`--workers N` gives the same run. config.json records the module's file and its SHA-256
(`objective_source`): a resume imports it again, and refuses when it cannot or when the file
changed since the run started.
"""

from __future__ import annotations

import importlib
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES, EvolveObjective
from gaitbounce.files import file_sha256
from gaitbounce.model.evaluator import Evaluation, Evaluator

__all__ = ["is_plugin_name", "load_plugin", "plugin_source"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*$")


def is_plugin_name(name: object) -> bool:
    """True for a 'module:function' (or 'package.module:function') objective name."""
    return isinstance(name, str) and _NAME.match(name) is not None


def _missing(err: ModuleNotFoundError, module_name: str) -> bool:
    """The import failed because `module_name` itself (or a parent package) was not found."""
    return err.name is not None and (module_name + ".").startswith(err.name + ".")


def _import(module_name: str, name: str, folders: Sequence[Path]) -> Any:
    """Import `module_name` from sys.path, else from the current folder, else from `folders`."""
    searched = [None, Path.cwd(), *folders]  # as `python -m` finds the current folder's modules
    for folder in searched:
        if folder is not None:
            sys.path.insert(0, str(folder))
        try:
            return importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if not _missing(err, module_name):
                raise ConfigError(
                    f"objective {name!r}: importing {module_name!r} failed: {err}"
                ) from err
        except Exception as err:  # the module's own error: say which, in one line
            raise ConfigError(
                f"objective {name!r}: importing {module_name!r} failed: {type(err).__name__}: {err}"
            ) from err
        finally:
            if folder is not None:
                sys.path.remove(str(folder))
    places = ", ".join(str(f) for f in searched[1:])
    raise ConfigError(
        f"objective {name!r}: cannot import module {module_name!r} (not on PYTHONPATH nor in "
        f"{places}); run from the folder that holds it or add that folder to PYTHONPATH"
    )


def load_plugin(name: str, folders: Sequence[Path] = ()) -> EvolveObjective:
    """Import the function `name` = 'module:function' and register it as an objective.

    Args:
        name: 'module:function'.
        folders: more folders to import the module from (a resume: config.json's record).

    Raises:
        ConfigError: a malformed name, a module that cannot be imported (or fails to), no
            such function, or malformed `columns` / `reference` attributes.

    """
    if not is_plugin_name(name):
        raise ConfigError(f"objective {name!r} is neither built in nor 'module:function'")
    module_name, function_name = name.split(":")
    module = _import(module_name, name, folders)
    function = getattr(module, function_name, None)
    if not callable(function):
        raise ConfigError(
            f"objective {name!r}: module {module_name!r} has no function {function_name!r}"
        )
    columns = getattr(function, "columns", ("fitness",))
    if (
        isinstance(columns, str)
        or not isinstance(columns, Sequence)
        or not columns
        or not all(isinstance(c, str) and c for c in columns)
    ):
        raise ConfigError(f"objective {name!r}: columns must be a list of names, got {columns!r}")
    reference = getattr(function, "reference", None)
    if reference is not None:
        reference = tuple(float(v) for v in reference)
        if len(columns) not in (2, 3) or len(reference) != len(columns):
            raise ConfigError(
                f"objective {name!r}: reference must hold one value per column, 2 or 3 columns; "
                f"got {reference} for {len(columns)} columns"
            )
    width = len(columns)

    def score(evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator):
        values = np.asarray(function(evaluation, evaluator), dtype=float)
        count = len(evaluation.genomes)
        shape = (count,) if width == 1 else (count, width)
        if values.shape != shape and not (width == 1 and values.shape == (count, 1)):
            raise ConfigError(
                f"objective {name!r} returned shape {values.shape}; expected {shape} for "
                f"{count} gaits and columns {list(columns)}"
            )
        if not np.all(np.isfinite(values)):
            raise ConfigError(f"objective {name!r} returned a non-finite value")
        return values

    entry = EvolveObjective(
        name=name,
        help=f"plug-in {name}",
        columns=tuple(columns),
        score=score,
        keep_intermediates=bool(getattr(function, "keep_intermediates", False)),
        reference=reference,
    )
    EVOLVE_OBJECTIVES[name] = entry  # replaces an earlier import of the same name
    return entry


def plugin_source(name: str) -> dict[str, str] | None:
    """config.json's `objective_source` of a plug-in objective (None for a built-in one)."""
    if not is_plugin_name(name):
        return None
    module_name, function_name = name.split(":")
    module = sys.modules.get(module_name)
    path = getattr(module, "__file__", None)
    if path is None:
        return {"module": module_name, "function": function_name, "path": "", "sha256": ""}
    path = str(Path(path).resolve())
    return {
        "module": module_name,
        "function": function_name,
        "path": path,
        "sha256": file_sha256(path),
    }
