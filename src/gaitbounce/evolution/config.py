"""The settings of an evolution run (`RunConfig`) and how they are resolved.

Configuration is resolved as defaults < `--config FILE.toml` < command-line flags. TOML keys
(all optional): objective, soils (list of keys or names, or a comma-separated string),
soil_file (a TOML or CSV soil file whose soils join the library, for `soils` to name),
population, generations, seed, max_evaluations, stall_generations, checkpoint_every, cull
("exact", "paper" or "none"), cull_swept, urdf, allow_outside_meshes, and the tables
[weights] (objective key -> weight of the chosen scalar set), [ga] (`GASettings` except
population) and [evaluator] (`EvaluatorSettings`). Relative paths in the file (urdf, soil_file)
are read from the file's folder, as in a sweep file; config.json records them absolute.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce.errors import (
    ConfigError,
    ModelVersionError,
    SoilError,
    choice_text,
    did_you_mean,
    unknown_text,
)
from gaitbounce.evolution.ga import GASettings
from gaitbounce.evolution.plugin import is_plugin_name, load_plugin, plugin_source
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES
from gaitbounce.limits import MAX_GENERATIONS, MAX_OBJECTIVE_WEIGHT, read_text
from gaitbounce.model.evaluator import MODEL_VERSION, EvaluatorSettings
from gaitbounce.model.soils import soil_names

__all__ = [
    "CULL_CHOICES",
    "INT_MINIMUMS",
    "RESUME_CHANGEABLE",
    "RUN_FORMAT",
    "RUN_FORMATS",
    "RunConfig",
    "check_model_version",
    "check_run_document",
    "load_run_config",
    "resolve_config",
    "resolve_paths",
    "resumed_config",
    "saved_run_config",
    "with_overrides",
]

CULL_CHOICES = ("exact", "paper", "none")
INT_MINIMUMS = {
    "generations": 0,
    "seed": 0,
    "checkpoint_every": 1,
    "max_evaluations": 1,
    "stall_generations": 1,
}
"""Smallest value of each integer setting (max_evaluations and stall_generations may be None)."""

RUN_FORMAT = 3
"""Version of a run's files and of what its settings breed, recorded as `run_format` in
config.json (and a sweep's done.json); `RUN_FORMATS` says what each one is. `--resume` refuses a
run of another format: its checkpoint holds history rows of an old layout, or its settings would
breed differently from the start under this GA."""

RUN_FORMATS = {
    1: "objective values in SI units under bare names (`distance`, m), history.csv's `*_best` "
    "the population's per-column extremes",
    2: "user units with the unit in every name (`distance_mm`, ...; "
    "`gaitbounce.model.objectives.OBJECTIVE_COLUMNS`) in history.csv, best_gait.json, "
    "pareto.json and done.json, history.csv's `*_best` the values of the generation's best gait",
    3: "the files of format 2, bred with the wider start region (`START_REGION_M`), via moves "
    "(`GASettings.via_move_rate`) and tournaments of 5",
}
"""Run format -> what distinguishes it (1 was not recorded: a config.json without
`run_format` is format 1)."""

RESUME_CHANGEABLE = ("generations", "max_evaluations", "stall_generations")
"""Settings a resume may change: when the run stops, not what it breeds. Every random draw comes
from the restored generator, so a run extended to N generations equals a run of N from the
start."""


# ------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class RunConfig:
    """Every setting of an evolution run (see the module docstring for the TOML form).

    Attributes:
        objective: a key of `EVOLVE_OBJECTIVES`, or a plug-in 'module:function'
            (`gaitbounce.evolution.plugin`).
        soils: soil keys or names in Eq. 5 order; None = the six default soils.
        soil_file: optional TOML or CSV soil file whose soils join the shipped library (needs
            `soils`, which names the ones compared).
        generations: generations bred after the initial population, >= 0.
        seed: seed of the run's one `numpy.random.Generator`, >= 0.
        max_evaluations: optional cap on fitness evaluations.
        stall_generations: optional stop after this many generations without improvement.
        checkpoint_every: a checkpoint every K generations (and always at the end), >= 1.
        cull: "exact" (Coal forearm agent), "paper" (the three point agents) or "none".
        cull_swept: also cull vias whose motion (not only pose) collides.
        urdf: robot URDF path; None = the shipped robot.
        allow_outside_meshes: let the URDF's mesh files lie outside its folder.
        weights: objective key -> weight of the chosen scalar set.
        ga: `GASettings` (its `population` is the run's population).
        evaluator: `EvaluatorSettings`.

    """

    objective: str = "disc+distance"
    soils: tuple[str, ...] | None = None
    soil_file: str | None = None
    generations: int = 60
    seed: int = 0
    max_evaluations: int | None = None
    stall_generations: int | None = None
    checkpoint_every: int = 5
    cull: str = "exact"
    cull_swept: bool = True
    urdf: str | None = None
    allow_outside_meshes: bool = False
    weights: Mapping[str, float] = field(default_factory=dict)
    ga: GASettings = field(default_factory=lambda: GASettings(population=48))
    evaluator: EvaluatorSettings = field(default_factory=EvaluatorSettings)

    def __post_init__(self) -> None:
        if is_plugin_name(self.objective) and self.objective not in EVOLVE_OBJECTIVES:
            load_plugin(self.objective)
        if not isinstance(self.objective, str) or self.objective not in EVOLVE_OBJECTIVES:
            builtin = [k for k in EVOLVE_OBJECTIVES if not is_plugin_name(k)]
            raise ConfigError(
                f"objective must be one of {', '.join(builtin)} or a plug-in 'module:function'; "
                f"got {self.objective!r}{did_you_mean(self.objective, builtin)}"
            )
        for name, low in INT_MINIMUMS.items():
            optional = name in ("max_evaluations", "stall_generations")
            if not (optional and getattr(self, name) is None):
                high = None if name in ("seed", "max_evaluations") else MAX_GENERATIONS
                _check_int(name, getattr(self, name), low, high)
        if self.cull not in CULL_CHOICES:
            raise ConfigError(choice_text("cull", self.cull, CULL_CHOICES))
        if not isinstance(self.cull_swept, bool):
            raise ConfigError(f"cull_swept must be true or false, got {self.cull_swept!r}")
        if self.soils is not None:
            if not isinstance(self.soils, str | list | tuple):
                raise ConfigError(f"soils must be a list of soil keys or names, got {self.soils!r}")
            try:
                object.__setattr__(self, "soils", soil_names(self.soils))
            except SoilError as err:
                raise ConfigError(str(err)) from err
        if self.soil_file is not None:
            if not isinstance(self.soil_file, str):
                raise ConfigError(f"soil_file must be a path string, got {self.soil_file!r}")
            if self.soils is None:
                raise ConfigError(
                    "soil_file adds soils to the library; name the ones to compare with soils "
                    "(--soils)"
                )
        if self.urdf is not None and not isinstance(self.urdf, str):
            raise ConfigError(f"urdf must be a path string, got {self.urdf!r}")
        if not isinstance(self.allow_outside_meshes, bool):
            raise ConfigError(
                f"allow_outside_meshes must be true or false, got {self.allow_outside_meshes!r}"
            )
        entry = EVOLVE_OBJECTIVES[self.objective]
        if not isinstance(self.weights, Mapping):
            raise ConfigError(f"weights must be a table, got {self.weights!r}")
        bad = [key for key in self.weights if key not in entry.weight_keys]
        if bad:
            raise ConfigError(
                f"weights for objective {self.objective!r}: "
                + unknown_text("weight", bad, entry.weight_keys)
            )
        for key, w in self.weights.items():
            if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w):
                raise ConfigError(f"weights.{key} must be a finite number >= 0, got {w!r}")
            if not 0 <= w <= MAX_OBJECTIVE_WEIGHT:
                raise ConfigError(
                    f"weights.{key} must be a number in [0, {MAX_OBJECTIVE_WEIGHT:g}] "
                    f"(gaitbounce.limits.MAX_OBJECTIVE_WEIGHT), got {w!r}"
                )
        object.__setattr__(self, "weights", {k: float(v) for k, v in sorted(self.weights.items())})
        if not isinstance(self.ga, GASettings) or not isinstance(self.evaluator, EvaluatorSettings):
            raise ConfigError("ga and evaluator must be GASettings and EvaluatorSettings")
        if entry.pareto and self.ga.selection != "tournament":
            raise ConfigError("objective 'pareto' (NSGA-II) needs ga.selection = 'tournament'")

    @property
    def population(self) -> int:
        """Individuals per generation."""
        return self.ga.population

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every setting (the `settings` part of config.json)."""
        return {
            "objective": self.objective,
            "soils": None if self.soils is None else list(self.soils),
            "soil_file": self.soil_file,
            "population": self.population,
            "generations": self.generations,
            "seed": self.seed,
            "max_evaluations": self.max_evaluations,
            "stall_generations": self.stall_generations,
            "checkpoint_every": self.checkpoint_every,
            "cull": self.cull,
            "cull_swept": self.cull_swept,
            "urdf": self.urdf,
            "allow_outside_meshes": self.allow_outside_meshes,
            "weights": dict(self.weights),
            "ga": {k: v for k, v in self.ga.to_dict().items() if k != "population"},
            "evaluator": {
                f.name: getattr(self.evaluator, f.name) for f in fields(EvaluatorSettings)
            },
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "config") -> RunConfig:
        """Build a config from a mapping (TOML table or config.json's settings).

        Raises:
            ConfigError: an unknown key (the valid ones are listed) or a bad value.

        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a table, got {type(data).__name__}")
        known = (
            "objective soils soil_file population generations seed max_evaluations "
            "stall_generations "
            "checkpoint_every cull cull_swept urdf allow_outside_meshes weights ga evaluator"
        ).split()
        unknown = [key for key in data if key not in known]
        if unknown:
            raise ConfigError(f"{where}: {unknown_text('key', unknown, known)}")
        values = {k: v for k, v in data.items() if k not in ("population", "ga", "evaluator")}
        for table in ("ga", "evaluator", "weights"):
            if table in data and not isinstance(data[table], Mapping):
                raise ConfigError(f"{where}: [{table}] must be a table, got {data[table]!r}")
        ga_table = dict(data.get("ga") or {})
        if "population" in ga_table:
            raise ConfigError(f"{where}: set population at the top level, not in [ga]")
        if "population" in data:
            ga_table["population"] = data["population"]
        else:
            ga_table.setdefault("population", cls().population)
        values["ga"] = GASettings.from_mapping(ga_table)
        values["evaluator"] = EvaluatorSettings.from_mapping(dict(data.get("evaluator") or {}))
        if values.get("soils") is not None and isinstance(values["soils"], list):
            values["soils"] = tuple(values["soils"])
        return cls(**values)


def _check_int(name: str, value: object, low: int, high: int | None = None) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r:.40}")
    if high is not None and value > high:
        raise ConfigError(
            f"{name} must be at most {high} (gaitbounce.limits.MAX_GENERATIONS), got {value}"
        )


def resolve_config(
    config_file: str | Path | None = None, overrides: Mapping[str, Any] | None = None
) -> RunConfig:
    """Defaults < the TOML file < `overrides` (command-line flags; None values are ignored).

    The file's relative paths (`urdf`, `soil_file`) are read from the file's folder, as in a
    sweep file (`resolve_paths`); those of `overrides` from the current folder. A table in
    `overrides` (e.g. `{"evaluator": {"sample_rate_hz": 100.0}}`) changes only the keys it names.

    Raises:
        ConfigError: unreadable or malformed TOML, unknown keys, or bad values.

    """
    data: dict[str, Any] = {}
    if config_file is not None:
        path = Path(config_file)
        text = read_text(path, "config file", ConfigError)
        try:
            data = tomllib.loads(text)
        except (tomllib.TOMLDecodeError, ValueError, RecursionError) as err:
            raise ConfigError(f"{path}: malformed TOML: {err}") from err
        data = resolve_paths(data, path.parent)
    for key, value in (overrides or {}).items():
        if isinstance(value, Mapping) and key in data:  # a table that is not one is refused below
            data[key] = {**data[key], **value} if isinstance(data[key], Mapping) else data[key]
        elif value is not None:
            data[key] = value
    return RunConfig.from_dict(data, where=str(config_file) if config_file else "config")


PATH_KEYS = ("urdf", "soil_file")
"""The settings that are file paths: relative ones are read from the settings file's folder."""


def resolve_paths(settings: Mapping[str, Any], base_dir: str | Path) -> dict[str, Any]:
    """A copy of `settings` whose relative `PATH_KEYS` paths are made absolute from `base_dir`.

    `~` is expanded; absolute paths and values that are not strings are kept (the latter for
    `RunConfig` to refuse).
    """
    out = dict(settings)
    for key in PATH_KEYS:
        if isinstance(out.get(key), str):
            path = Path(out[key]).expanduser()
            out[key] = str(path if path.is_absolute() else (Path(base_dir) / path).resolve())
    return out


def load_run_config(out: Path) -> RunConfig:
    """The `RunConfig` saved in out/config.json (for `--resume`).

    Raises:
        ConfigError: no or malformed config.json.
        ModelVersionError: the run was written by another model version (`check_model_version`).

    """
    path = out / "config.json"
    if not path.exists():
        raise ConfigError(f"nothing to resume in {out}: no config.json")
    text = read_text(path, "run config", ConfigError)  # a regular file, bounded
    try:
        doc = json.loads(text)
        dict(doc["settings"])  # a mapping, or the malformed-config error below
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, RecursionError) as err:
        raise ConfigError(f"{path}: malformed run config: {err}") from err
    check_run_document(doc, out)
    return saved_run_config(doc, out)


def check_run_document(doc: Mapping[str, Any], out: Path) -> None:
    """Refuse a config.json `doc` of another model version or run format.

    Raises:
        ModelVersionError: as `check_model_version`, or a run format other than `RUN_FORMAT`.

    """
    check_model_version(doc, out)
    found = doc.get("run_format", 1)
    if found != RUN_FORMAT or isinstance(found, bool):
        known = type(found) is int and found in RUN_FORMATS  # JSON may hold a list or a dict
        what = RUN_FORMATS[found] if known else "unknown to this gaitbounce"
        raise ModelVersionError(
            f"cannot resume {out}: it is in run format {found!r:.40} ({what}), and this gaitbounce "
            f"writes run format {RUN_FORMAT} ({RUN_FORMATS[RUN_FORMAT]}); start a new run in "
            "another folder (the old run's files are kept)"
        )


def saved_run_config(doc: Mapping[str, Any], out: Path) -> RunConfig:
    """The `RunConfig` of a config.json `doc` (its plug-in objective imported again).

    Raises:
        ConfigError: no settings table, invalid settings, or a plug-in that cannot be imported
            or changed since the run started.

    """
    settings = doc.get("settings")
    if not isinstance(settings, Mapping):
        raise ConfigError(f"{out / 'config.json'}: 'settings' must be a JSON object")
    settings = {k: v for k, v in settings.items() if v is not None}
    _load_recorded_plugin(doc, out)
    return RunConfig.from_dict(settings, where=str(out / "config.json"))


def _load_recorded_plugin(doc: Mapping[str, Any], out: Path) -> None:
    """Import a run's plug-in objective again (also from the folder config.json records).

    Raises:
        ConfigError: it cannot be imported, or its file is not the one the run started with.

    """
    name = doc["settings"].get("objective")
    source = doc.get("objective_source")
    if not is_plugin_name(name) or not isinstance(source, Mapping):
        return
    recorded = str(source.get("path") or "")
    load_plugin(name, [Path(recorded).parent] if recorded else [])
    now = plugin_source(name) or {}
    if now.get("sha256") != source.get("sha256"):
        raise ConfigError(
            f"cannot resume {out}: objective {name!r} is not the one the run started with "
            f"({recorded or '?'} SHA-256 {source.get('sha256')}, now {now.get('path')} "
            f"SHA-256 {now.get('sha256')})"
        )


def resumed_config(saved: RunConfig, wanted: RunConfig | None, out: Path) -> RunConfig:
    """The settings a resume of the run in `out` continues with.

    `saved` (config.json's) when `wanted` is None; else `wanted`, which may differ from `saved`
    only in `RESUME_CHANGEABLE` (to extend or shorten the run). A stall criterion may be raised
    or dropped, not added or lowered: the stall counts of past generations are not recorded, so
    the run could have stopped earlier under it. (Whether the run reached past a lower
    `generations` or `max_evaluations` is checked against its checkpoint, by the runner.)

    Raises:
        ConfigError: another setting differs (the message names it), or a stall criterion
            added or lowered.

    """
    if wanted is None:
        return saved
    kept = with_overrides(wanted, **{k: getattr(saved, k) for k in RESUME_CHANGEABLE})
    if kept != saved:
        a, b = saved.to_dict(), kept.to_dict()
        differ = ", ".join(f"{k} {a[k]!r} recorded, {b[k]!r} given" for k in a if a[k] != b[k])
        raise ConfigError(
            f"cannot resume {out}: its settings differ from this command's ({differ}); a resume "
            f"may change only {', '.join(RESUME_CHANGEABLE)}"
        )
    old, new = saved.stall_generations, wanted.stall_generations
    if new is not None and (old is None or new < old):
        raise ConfigError(
            f"cannot resume {out} with stall_generations {new}: the run "
            + ("had no stall criterion" if old is None else f"had {old}")
            + "; a resume may raise or drop it, not add or lower it"
        )
    return wanted


def check_model_version(doc: Mapping[str, Any], out: Path) -> None:
    """Refuse to continue the run in `out` unless its config.json `doc` is of `MODEL_VERSION`.

    A run of another model would go on breeding a population scored by other rules, and its
    files lack what this version writes, so it is refused; its files are left as they are.

    Raises:
        ModelVersionError: no `model_version` recorded (a run of gaitbounce before closed cycles
            and the fingertip-shape contact), or another one.

    """
    found = doc.get("model_version")
    if found == MODEL_VERSION and not isinstance(found, bool):
        return
    what = (
        "it records no model version (written before closed cycles and the fingertip-shape contact)"
        if found is None
        else f"it was written by model version {found!r}"
    )
    raise ModelVersionError(
        f"cannot resume {out}: {what}, and this gaitbounce evaluates gaits as model version "
        f"{MODEL_VERSION}; start a new run in another folder (the old run's files are kept)"
    )


def with_overrides(config: RunConfig, **changes: Any) -> RunConfig:
    """A copy of `config` with top-level fields changed (`population` goes into `ga`)."""
    if "population" in changes:
        changes["ga"] = replace(changes.pop("ga", config.ga), population=changes.pop("population"))
    return replace(config, **changes)
