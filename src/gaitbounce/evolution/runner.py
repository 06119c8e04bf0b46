"""An evolution run: configuration, the objective registry, outputs, checkpoints and resume.

`run_evolution(config, out_dir)` wires the model layer (`Evaluator`), culling
(`collision.make_culler`) and the GA (`ga.GeneticAlgorithm`) together and writes, atomically,

- `config.json`: every setting after resolution, the seed, package versions, the URDF's SHA-256;
- `history.csv`: per generation the evaluations so far, best / mean / std of the fitness and of
  each objective of the population (deterministic: same seed, same bytes);
- `timings.csv`: wall time and evaluations per second per generation (kept out of
  `history.csv` so that history stays byte-identical between runs and across a resume);
- `best_gait.json` (loadable by `gaitbounce evaluate`, `check`, `view`), `pareto.json` in the
  Pareto mode, and figures: `convergence.png`, `best_bounce.png`, `best_spectra.png`,
  `pareto.png`;
- `checkpoint/state.json` + `checkpoint/state-GGGGGG.npz` every `checkpoint_every` generations
  and at the end: the GA population, fitness and the generator's `bit_generator.state`.
  `state.json` is written last and names the npz (and its SHA-256) it belongs to, so a kill at
  any instant leaves either the previous or the new checkpoint, never a mix. A kill mid-write
  can leave a hidden `.NAME.XXXXXXXX.tmp`; the next run or resume in the folder removes it.

`run_evolution(..., resume=True)` reloads `config.json` and the checkpoint and continues; since
every random draw comes from the one restored generator and evaluation is deterministic, the
resumed run's `history.csv` and `best_gait.json` equal the uninterrupted run's byte for byte.

Configuration is resolved as defaults < `--config FILE.toml` < command-line flags. TOML keys
(all optional): objective, soils (list of keys or names, or a comma-separated string),
population, generations, seed, max_evaluations, stall_generations, checkpoint_every, cull
("exact", "paper" or "none"), cull_swept, urdf, allow_outside_meshes, and the tables
[weights] (objective key -> weight of the chosen scalar set), [ga] (`ga.GASettings` except
population) and [evaluator] (`EvaluatorSettings`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import platform
import re
import sys
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import ConfigError, GaitbounceError, SoilError
from gaitbounce.evolution.ga import (
    GASettings,
    GeneticAlgorithm,
    StartMutation,
    Termination,
    minimize,
)
from gaitbounce.limits import read_text
from gaitbounce.model import objectives as obj
from gaitbounce.model.evaluator import Evaluation, Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.soils import soil_names

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

__all__ = [
    "EVOLVE_OBJECTIVES",
    "OBJECTIVE_SENSES",
    "EvolveObjective",
    "RunConfig",
    "RunResult",
    "register_objective",
    "resolve_config",
    "run_evolution",
]

CULL_CHOICES = ("exact", "paper", "none")
OBJECTIVE_SENSES = {"discriminability": "max", "distance": "max", "probe": "min", "energy": "min"}
"""Whether each raw objective of `Evaluation.objectives` is better large or small."""

CHECKPOINT_DIR = "checkpoint"
STATE_FILE = "state.json"
NPZ_PATTERN = re.compile(r"state-\d{6}\.npz")
OUTPUT_FILES = (
    "config.json",
    "history.csv",
    "timings.csv",
    "best_gait.json",
    "pareto.json",
    "convergence.png",
    "best_bounce.png",
    "best_spectra.png",
    "pareto.png",
)


# ------------------------------------------------------------------------------ registry
@dataclass(frozen=True)
class EvolveObjective:
    """One entry of the `--objective` registry: how to score an `Evaluation` for the GA.

    Attributes:
        name: the `--objective` value.
        help: one line for `--help` and the docs.
        columns: names of the fitness columns, all MINIMISED; one column = scalar GA, two or
            more = NSGA-II (Pareto mode).
        score: `(evaluation, weights, evaluator) -> (P,)` or `(P, M)` values to minimise.
        keep_intermediates: the score needs spectra / bounce arrays (slower evaluation).
        weight_keys: objective keys the `[weights]` table may name for this entry.

    """

    name: str
    help: str
    columns: tuple[str, ...]
    score: Callable[[Evaluation, Mapping[str, float], Evaluator], np.ndarray]
    keep_intermediates: bool = False
    weight_keys: tuple[str, ...] = ()

    @property
    def pareto(self) -> bool:
        """True when the entry has several fitness columns (NSGA-II)."""
        return len(self.columns) > 1


EVOLVE_OBJECTIVES: dict[str, EvolveObjective] = {}
"""name -> `EvolveObjective`; `gaitbounce evolve --objective` offers every entry."""


def register_objective(entry: EvolveObjective) -> EvolveObjective:
    """Add an entry to `EVOLVE_OBJECTIVES` (a new `--objective` choice).

    Raises:
        ConfigError: the name is taken or the entry has no fitness column.

    """
    if entry.name in EVOLVE_OBJECTIVES:
        raise ConfigError(f"objective {entry.name!r} is already registered")
    if not entry.columns:
        raise ConfigError(f"objective {entry.name!r} needs at least one fitness column")
    EVOLVE_OBJECTIVES[entry.name] = entry
    return entry


def _scalar_entry(name: str, text: str) -> EvolveObjective:
    def score(
        evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator
    ) -> np.ndarray:
        return obj.scalar_fitness(evaluation.objectives, name, weights)

    return EvolveObjective(
        name=name,
        help=text,
        columns=("fitness",),
        score=score,
        weight_keys=tuple(obj.OBJECTIVE_SETS[name]),
    )


def _pareto_score(
    evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator
) -> np.ndarray:
    o = evaluation.objectives
    s = obj.OBJECTIVE_SCALES
    return np.stack(
        [
            -np.asarray(o["discriminability"]) / s["discriminability"],
            -np.asarray(o["distance"]) / s["distance"],
            np.asarray(o["energy"]) / s["energy"],
        ],
        axis=1,
    )


for _name, _text in (
    ("discriminability", "maximise Eq. 5 only (the paper's stars)"),
    ("distance", "maximise forward progress per cycle (Eq. 6)"),
    ("probe", "minimise the squared contact travel (Eq. 7): a probing gait"),
    ("energy", "minimise the energy per cycle (Eq. 8)"),
    ("efficiency", "maximise distance and minimise energy (Eq. 6, 8; the paper's circles)"),
    ("disc+distance", "maximise Eq. 5 and distance (the paper's triangles)"),
):
    register_objective(_scalar_entry(_name, _text))


def _robust_score(
    evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator
) -> np.ndarray:
    from gaitbounce.sensing.classify import robust_fitness

    return robust_fitness(evaluator, evaluation)


register_objective(
    EvolveObjective(
        name="robust",
        help=(
            "maximise the Fisher ratio of noisy trial spectra (noise-model defaults, 4 trials "
            "per soil, common random numbers)"
        ),
        columns=("-fisher/100",),
        score=_robust_score,
        keep_intermediates=True,
    )
)
register_objective(
    EvolveObjective(
        name="pareto",
        help="NSGA-II front of discriminability vs distance vs energy",
        columns=("-discriminability/scale", "-distance/scale", "energy/scale"),
        score=_pareto_score,
    )
)


# ------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class RunConfig:
    """Every setting of an evolution run (see the module docstring for the TOML form).

    Attributes:
        objective: a key of `EVOLVE_OBJECTIVES`.
        soils: soil keys or names in Eq. 5 order; None = the six default soils.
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
        if not isinstance(self.objective, str) or self.objective not in EVOLVE_OBJECTIVES:
            raise ConfigError(
                f"objective must be one of {', '.join(EVOLVE_OBJECTIVES)}, got {self.objective!r}"
            )
        for name, low in (("generations", 0), ("seed", 0), ("checkpoint_every", 1)):
            _check_int(name, getattr(self, name), low)
        for name in ("max_evaluations", "stall_generations"):
            if getattr(self, name) is not None:
                _check_int(name, getattr(self, name), 1)
        if self.cull not in CULL_CHOICES:
            raise ConfigError(f"cull must be one of {list(CULL_CHOICES)}, got {self.cull!r}")
        if not isinstance(self.cull_swept, bool):
            raise ConfigError(f"cull_swept must be true or false, got {self.cull_swept!r}")
        if self.soils is not None:
            if not isinstance(self.soils, str | list | tuple):
                raise ConfigError(f"soils must be a list of soil keys or names, got {self.soils!r}")
            try:
                object.__setattr__(self, "soils", soil_names(self.soils))
            except SoilError as err:
                raise ConfigError(str(err)) from err
        if self.urdf is not None and not isinstance(self.urdf, str):
            raise ConfigError(f"urdf must be a path string, got {self.urdf!r}")
        if not isinstance(self.allow_outside_meshes, bool):
            raise ConfigError(
                f"allow_outside_meshes must be true or false, got {self.allow_outside_meshes!r}"
            )
        entry = EVOLVE_OBJECTIVES[self.objective]
        if not isinstance(self.weights, Mapping):
            raise ConfigError(f"weights must be a table, got {self.weights!r}")
        bad = sorted(set(self.weights) - set(entry.weight_keys))
        if bad:
            raise ConfigError(
                f"weights for objective {self.objective!r} may only name "
                f"{list(entry.weight_keys)}, got {bad}"
            )
        for key, w in self.weights.items():
            if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w):
                raise ConfigError(f"weights.{key} must be a finite number >= 0, got {w!r}")
            if w < 0:
                raise ConfigError(f"weights.{key} must be a finite number >= 0, got {w!r}")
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
            "objective soils population generations seed max_evaluations stall_generations "
            "checkpoint_every cull cull_swept urdf allow_outside_meshes weights ga evaluator"
        ).split()
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; valid: {known}")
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


def _check_int(name: str, value: object, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")


def resolve_config(
    config_file: str | Path | None = None, overrides: Mapping[str, Any] | None = None
) -> RunConfig:
    """Defaults < the TOML file < `overrides` (command-line flags; None values are ignored).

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
    for key, value in (overrides or {}).items():
        if value is not None:
            data[key] = value
    return RunConfig.from_dict(data, where=str(config_file) if config_file else "config")


# ------------------------------------------------------------------------------ files
def json_text(data: object) -> str:
    return json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n"


def csv_text(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def _num(value: float) -> str:
    """Shortest round-trip text of a float (deterministic), 'nan' / 'inf' spelled out."""
    return repr(float(value))


def file_sha256(path: str | Path) -> str:
    """SHA-256 hex digest of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def package_versions() -> dict[str, str]:
    """Versions of gaitbounce and the packages that shape its numbers."""
    from importlib import metadata

    from gaitbounce._version import __version__

    out = {"gaitbounce": __version__, "python": platform.python_version()}
    for dist in ("numpy", "scipy", "pin", "coal", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


# ------------------------------------------------------------------------------ the model
@dataclass
class _Setup:
    robot: Robot
    soils: list[Soil]
    evaluator: Evaluator
    entry: EvolveObjective
    initialize: Callable[[int, np.random.Generator], np.ndarray]
    mutate_start: StartMutation
    cull: Callable[[np.ndarray], np.ndarray] | None
    urdf_path: Path


def _setup(config: RunConfig) -> _Setup:
    from gaitbounce.collision.cull import make_culler
    from gaitbounce.collision.exact import collides_exact
    from gaitbounce.model.robot import Robot, default_urdf_path
    from gaitbounce.model.soils import soils_for

    if config.urdf:
        robot = Robot.from_urdf(config.urdf, allow_outside_meshes=config.allow_outside_meshes)
    else:
        robot = Robot.default()
    urdf_path = Path(config.urdf) if config.urdf else default_urdf_path()
    soils = soils_for(robot, config.soils)
    evaluator = Evaluator(robot, soils, config.evaluator)
    pose_is_free = None
    cull = None
    if config.cull != "none":

        def pose_is_free(q: np.ndarray) -> np.ndarray:
            return ~np.asarray(collides_exact(robot, q), dtype=bool)

        cull = make_culler(robot, config.cull, swept=config.cull_swept)

    def initialize(count: int, rng: np.random.Generator) -> np.ndarray:
        return random_genomes(robot, count, rng, pose_is_free=pose_is_free)

    return _Setup(
        robot=robot,
        soils=list(soils),
        evaluator=evaluator,
        entry=EVOLVE_OBJECTIVES[config.objective],
        initialize=initialize,
        mutate_start=StartMutation(robot, config.ga.start_step_deg, pose_is_free),
        cull=cull,
        urdf_path=urdf_path,
    )


def config_document(config: RunConfig, setup: _Setup) -> dict[str, Any]:
    """The content of config.json: settings, soils with parameters, versions, URDF hash."""
    from dataclasses import asdict

    return {
        "settings": config.to_dict(),
        "objective_columns": list(setup.entry.columns),
        "soils": [asdict(s) for s in setup.soils],
        "urdf_sha256": file_sha256(setup.urdf_path),
        "versions": package_versions(),
    }


# ------------------------------------------------------------------------------ history
def history_header(entry: EvolveObjective) -> list[str]:
    """Columns of history.csv."""
    head = ["generation", "evaluations"]
    if entry.pareto:
        head.append("front_size")
    else:
        head += ["fitness_best", "fitness_mean", "fitness_std"]
    for key in obj.OBJECTIVE_KEYS:
        head += [f"{key}_best", f"{key}_mean", f"{key}_std"]
    return head


def history_row(ga: GeneticAlgorithm, entry: EvolveObjective) -> list[str]:
    """One history.csv row for the GA's current population."""
    assert ga.fitness is not None
    row = [str(ga.generation), str(ga.evaluations)]
    if entry.pareto:
        row.append(str(len(ga.front())))
    else:
        f = ga.fitness[:, 0]
        row += [_num(np.min(f)), _num(np.mean(f)), _num(np.std(f))]
    for key in obj.OBJECTIVE_KEYS:
        v = np.asarray(ga.info[key], dtype=float)
        best = np.max(v) if OBJECTIVE_SENSES[key] == "max" else np.min(v)
        row += [_num(best), _num(np.mean(v)), _num(np.std(v))]
    return row


TIMINGS_HEADER = ["generation", "wall_s", "evaluations_per_s"]


# ------------------------------------------------------------------------------ checkpoints
def _write_checkpoint(
    out: Path, ga: GeneticAlgorithm, history: list[list[str]], timings: list[list[str]]
) -> None:
    arrays, meta = ga.state()
    ck = out / CHECKPOINT_DIR
    ck.mkdir(parents=True, exist_ok=True)
    name = f"state-{ga.generation:06d}.npz"
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    payload = buf.getvalue()
    files.write_bytes(ck / name, payload)
    doc = {
        "npz": name,
        "npz_sha256": hashlib.sha256(payload).hexdigest(),
        "ga": meta,
        "history": history,
        "timings": timings,
    }
    files.write_text(ck / STATE_FILE, json_text(doc))
    for old in ck.glob("state-*.npz"):
        if old.name != name:
            old.unlink(missing_ok=True)


def _read_checkpoint(out: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
    state = out / CHECKPOINT_DIR / STATE_FILE
    if not state.is_file():
        return None
    try:
        doc = json.loads(state.read_text(encoding="utf-8"))
        payload = (out / CHECKPOINT_DIR / doc["npz"]).read_bytes()
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise GaitbounceError(
            f"cannot read the checkpoint in {out / CHECKPOINT_DIR}: {err}"
        ) from err
    if hashlib.sha256(payload).hexdigest() != doc.get("npz_sha256"):
        raise GaitbounceError(f"checkpoint {doc['npz']} does not match its SHA-256 in {state}")
    with np.load(io.BytesIO(payload), allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, doc


# ------------------------------------------------------------------------------ the run
@dataclass(frozen=True)
class RunResult:
    """What `run_evolution` produced.

    Attributes:
        out_dir: the output folder.
        best: the best gait (also in best_gait.json).
        objectives: its raw objective values (discriminability rad^2, distance m, probe m^2,
            energy J).
        generation: last generation index.
        evaluations: fitness evaluations done.
        reason: termination criterion ("generations", "evaluations", "stall").
        resumed_from: generation the run resumed from, or None for a fresh run.
        front: in the Pareto mode, the non-dominated gaits' objective rows (else empty).

    """

    out_dir: Path
    best: Gait
    objectives: dict[str, float]
    generation: int
    evaluations: int
    reason: str
    resumed_from: int | None = None
    front: tuple[dict[str, Any], ...] = ()


def prepare_out_dir(out: Path, resume: bool, force: bool) -> None:
    """Refuse a non-empty output folder unless resuming or forcing.

    With `force` the files a run writes (and its checkpoint) are removed first; other files are
    left alone.

    Raises:
        ConfigError: the folder is not empty (and neither flag), or is not a folder.

    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    for stale in stale_temp_files(out):  # left by a kill mid-write; never read
        stale.unlink(missing_ok=True)
    if resume:
        return
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ConfigError(
                f"output folder {out} is not empty; use --resume {out} to continue the run in it "
                "or --force to overwrite it"
            )
        for name in OUTPUT_FILES:
            (out / name).unlink(missing_ok=True)
        ck = out / CHECKPOINT_DIR
        if ck.is_dir():
            for item in ck.iterdir():
                item.unlink()
            ck.rmdir()


def stale_temp_files(out: Path) -> list[Path]:
    """Temporary files that `gaitbounce.files` left in `out` when a run was killed mid-write.

    Only the hidden temporary names of the run's own files match (`.history.csv.XXXXXXXX.tmp`,
    `checkpoint/.state-000004.npz.XXXXXXXX.tmp`, ...); anything else in the folder is left alone.

    """
    pattern = re.compile(r"\.(?P<target>.+)\.[A-Za-z0-9_]{8}\.tmp")
    found = []
    for folder, names, npz in (
        (out, OUTPUT_FILES, False),
        (out / CHECKPOINT_DIR, (STATE_FILE,), True),
    ):
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            match = pattern.fullmatch(path.name)
            if match and (
                match["target"] in names or (npz and NPZ_PATTERN.fullmatch(match["target"]))
            ):
                found.append(path)
    return sorted(found)


def load_run_config(out: Path) -> RunConfig:
    """The `RunConfig` saved in out/config.json (for `--resume`).

    Raises:
        ConfigError: no or malformed config.json.

    """
    path = out / "config.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        settings = dict(doc["settings"])
    except FileNotFoundError as err:
        raise ConfigError(f"nothing to resume in {out}: no config.json") from err
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise ConfigError(f"{path}: malformed run config: {err}") from err
    settings = {k: v for k, v in settings.items() if v is not None}
    return RunConfig.from_dict(settings, where=str(path))


def run_evolution(
    config: RunConfig | None,
    out_dir: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    log: Callable[[str], None] | None = None,
) -> RunResult:
    """Run (or resume) an evolution and write every output file atomically.

    Args:
        config: the run's settings; ignored (may be None) with `resume`, which reads
            out_dir/config.json.
        out_dir: output folder (created).
        resume: continue the run in `out_dir` from its last checkpoint (or from the start when
            it was killed before the first one).
        force: overwrite the run files in a non-empty `out_dir`.
        progress: show a tqdm progress bar on stderr.
        figures: write the PNG figures.
        log: where to print one-line messages (None: silent).

    Returns:
        The `RunResult`.

    Raises:
        ConfigError: bad settings, a non-empty folder without resume/force, or a resume whose
            URDF no longer matches the recorded hash.

    """
    out = Path(out_dir)
    say = log or (lambda _msg: None)
    prepare_out_dir(out, resume, force)
    if resume:
        config = load_run_config(out)
    if config is None:
        raise ConfigError("a config is required unless resuming")
    setup = _setup(config)
    doc = config_document(config, setup)
    if resume:
        recorded = json.loads((out / "config.json").read_text(encoding="utf-8"))
        if recorded.get("urdf_sha256") != doc["urdf_sha256"]:
            raise ConfigError(
                f"cannot resume {out}: the URDF changed since the run started (SHA-256 "
                f"{recorded.get('urdf_sha256')} recorded, {doc['urdf_sha256']} now)"
            )
    else:
        out.mkdir(parents=True, exist_ok=True)
        files.write_text(out / "config.json", json_text(doc))

    entry = setup.entry
    checkpoint = _read_checkpoint(out) if resume else None
    history: list[list[str]] = []
    timings: list[list[str]] = []
    resumed_from = None
    if checkpoint is not None:
        arrays, state_doc = checkpoint
        ga = GeneticAlgorithm.from_state(
            arrays, state_doc["ga"], setup.initialize, setup.mutate_start, setup.cull
        )
        history = [list(map(str, r)) for r in state_doc["history"]]
        timings = [list(map(str, r)) for r in state_doc["timings"]]
        resumed_from = ga.generation
        say(f"resuming {out} from generation {ga.generation} ({ga.evaluations} evaluations)")
    else:
        ga = GeneticAlgorithm(
            config.ga,
            np.random.default_rng(config.seed),
            setup.initialize,
            setup.mutate_start,
            setup.cull,
            n_objectives=len(entry.columns),
        )
    termination = Termination(
        max_generations=config.generations,
        max_evaluations=config.max_evaluations,
        stall_generations=config.stall_generations,
    )

    def problem(genomes: np.ndarray):
        evaluation = setup.evaluator.evaluate(genomes, keep_intermediates=entry.keep_intermediates)
        fitness = np.asarray(entry.score(evaluation, config.weights, setup.evaluator), dtype=float)
        return fitness, evaluation.genomes, evaluation.objectives

    wall0 = float(timings[-1][1]) if timings else 0.0
    clock0 = time.perf_counter()
    last = [clock0, ga.evaluations]
    bar = _progress_bar(config.generations, max(ga.generation, 0), progress)

    def callback(g: GeneticAlgorithm) -> None:
        now = time.perf_counter()
        rate = (g.evaluations - last[1]) / max(now - last[0], 1e-9)
        last[0], last[1] = now, g.evaluations
        history.append(history_row(g, entry))
        timings.append([str(g.generation), f"{wall0 + now - clock0:.3f}", f"{rate:.1f}"])
        if g.generation % config.checkpoint_every == 0 or termination.reason(g) is not None:
            _write_checkpoint(out, g, history, timings)
            files.write_text(out / "history.csv", csv_text(history_header(entry), history))
        if bar is not None:
            bar.n = g.generation
            bar.set_postfix_str(_postfix(g, entry, rate), refresh=False)
            bar.refresh()

    try:
        result = minimize(ga, problem, termination, callback)
    finally:
        if bar is not None:
            bar.close()
    return _write_outputs(
        out, config, setup, ga, result.reason, history, timings, resumed_from, figures
    )


def _progress_bar(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc="evolve",
        unit="gen",
        file=sys.stderr,
        dynamic_ncols=True,
        leave=True,
    )


def _postfix(ga: GeneticAlgorithm, entry: EvolveObjective, rate: float) -> str:
    d = float(np.max(ga.info["discriminability"]))
    if entry.pareto:
        best = f"front={len(ga.front())} disc={d:.3e}"
    else:
        best = f"best={float(np.min(ga.fitness[:, 0])):.4g}"  # type: ignore[index]
    return f"gen={ga.generation} evals/s={rate:.0f} {best}"


def _write_outputs(
    out: Path,
    config: RunConfig,
    setup: _Setup,
    ga: GeneticAlgorithm,
    reason: str,
    history: list[list[str]],
    timings: list[list[str]],
    resumed_from: int | None,
    figures: bool,
) -> RunResult:
    entry = setup.entry
    assert ga.population is not None and ga.fitness is not None
    best = ga.best_index()
    values = {k: float(ga.info[k][best]) for k in obj.OBJECTIVE_KEYS}
    gait = Gait(
        ga.population[best],
        name=f"evolved-{config.objective}",
        metadata={
            "objective": config.objective,
            "seed": config.seed,
            "generation": ga.generation,
            "evaluations": ga.evaluations,
            "objectives": values,
            "fitness": [float(v) for v in ga.fitness[best]],
            "soils": [s.name for s in setup.soils],
        },
    )
    gait.to_json(out / "best_gait.json")
    files.write_text(out / "history.csv", csv_text(history_header(entry), history))
    files.write_text(out / "timings.csv", csv_text(TIMINGS_HEADER, timings))
    front_rows: list[dict[str, Any]] = []
    if entry.pareto:
        idx = ga.front()
        order = idx[np.lexsort((idx, -ga.info["discriminability"][idx]))]
        seen: set[bytes] = set()
        for i in order:
            key = ga.population[i].tobytes()
            if key in seen:
                continue
            seen.add(key)
            front_rows.append(
                {
                    "genome": [int(v) for v in ga.population[i]],
                    "objectives": {k: float(ga.info[k][i]) for k in obj.OBJECTIVE_KEYS},
                    "fitness": [float(v) for v in ga.fitness[i]],
                }
            )
        files.write_text(
            out / "pareto.json",
            json_text(
                {
                    "columns": list(entry.columns),
                    "generation": ga.generation,
                    "front": front_rows,
                }
            ),
        )
    if figures:
        _figures(out, setup, gait, history, entry, ga)
    return RunResult(
        out_dir=out,
        best=gait,
        objectives=values,
        generation=ga.generation,
        evaluations=ga.evaluations,
        reason=reason,
        resumed_from=resumed_from,
        front=tuple(front_rows),
    )


def _figures(
    out: Path,
    setup: _Setup,
    gait: Gait,
    history: list[list[str]],
    entry: EvolveObjective,
    ga: GeneticAlgorithm,
) -> None:
    from gaitbounce.plots import plot_bounce, plot_spectra, pyplot, save_figure

    evaluation = setup.evaluator.evaluate_gait(gait)
    plot_bounce(evaluation, setup.soils, 0, out / "best_bounce.png")
    plot_spectra(evaluation, setup.soils, 0, out / "best_spectra.png")
    plot_convergence(history, history_header(entry), out / "convergence.png")
    if entry.pareto:
        plt = pyplot()
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        d = ga.info["discriminability"] * 1e3
        dist = ga.info["distance"] * 1e3
        sc = ax.scatter(dist, d, c=ga.info["energy"], cmap="viridis", s=18)
        front = ga.front()
        ax.scatter(
            dist[front], d[front], facecolors="none", edgecolors="red", s=60, label="non-dominated"
        )
        fig.colorbar(sc, ax=ax, label="energy (J per cycle, Eq. 8)")
        ax.set_xlabel("distance (mm per cycle, Eq. 6)")
        ax.set_ylabel("discriminability (1e-3 rad^2, Eq. 5)")
        ax.set_title(f"Final population, generation {ga.generation}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        save_figure(fig, out / "pareto.png")


def plot_convergence(history: list[list[str]], header: list[str], path: str | Path) -> Path:
    """Best and mean of each objective per generation (history.csv) as a 2 x 2 figure."""
    from gaitbounce.plots import pyplot, save_figure

    col = {name: i for i, name in enumerate(header)}
    rows = (
        np.array([[float(v) for v in r] for r in history])
        if history
        else np.zeros((0, len(header)))
    )
    gen = rows[:, col["generation"]] if len(rows) else np.zeros(0)
    units = {
        "discriminability": ("rad^2", 1.0),
        "distance": ("mm", 1e3),
        "probe": ("mm^2", 1e6),
        "energy": ("J", 1.0),
    }
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    for ax, key in zip(axes.ravel(), obj.OBJECTIVE_KEYS, strict=True):
        unit, scale = units[key]
        if len(rows):
            ax.plot(gen, rows[:, col[f"{key}_best"]] * scale, label="best")
            mean = rows[:, col[f"{key}_mean"]] * scale
            std = rows[:, col[f"{key}_std"]] * scale
            ax.plot(gen, mean, label="mean")
            ax.fill_between(gen, mean - std, mean + std, alpha=0.2)
        ax.set_title(f"{key} ({unit}, {OBJECTIVE_SENSES[key]})")
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("generation")
    axes[0, 0].legend(fontsize="small")
    fig.suptitle("Population best and mean (band: +-1 std) of each objective per generation")
    fig.tight_layout()
    return save_figure(fig, path)


def with_overrides(config: RunConfig, **changes: Any) -> RunConfig:
    """A copy of `config` with top-level fields changed (`population` goes into `ga`)."""
    if "population" in changes:
        changes["ga"] = replace(changes.pop("ga", config.ga), population=changes.pop("population"))
    return replace(config, **changes)
