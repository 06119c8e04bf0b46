"""An evolution run: the model set up from a `RunConfig`, the GA loop, outputs and resume.

`run_evolution(config, out_dir)` wires the model layer (`Evaluator`), culling
(`gaitbounce.collision.cull.make_culler`) and the GA (`GeneticAlgorithm`) together and writes,
atomically,

- `config.json`: the model version (`MODEL_VERSION`; `--resume` refuses a run of another one),
  every setting after resolution, the seed, package versions, the URDF's SHA-256;
- `history.csv`: per generation the evaluations so far, best / mean / std of the fitness and of
  each objective of the population (deterministic: same seed, same bytes);
- `timings.csv`: wall time and evaluations per second per generation (kept out of
  `history.csv` so that history stays byte-identical between runs and across a resume);
- `best_gait.json` (loadable by `gaitbounce evaluate`, `check`, `view`; it records the robot,
  its URDF's name and SHA-256, as `pareto.json` does), `pareto.json` in the Pareto mode, and
  figures: `convergence.png`, `best_bounce.png`, `best_spectra.png`,
  `pareto.png`; the gaits written and drawn are the genomes as evaluated (culled and clipped,
  `evaluated_genomes`), also in Baldwinian runs, whose population keeps them as bred;
- the checkpoint (`gaitbounce.evolution.checkpoint`) every `checkpoint_every` generations and
  at the end. A kill mid-write can leave a hidden `.NAME.XXXXXXXX.tmp`; the next run or resume in
  the folder removes it.

`run_evolution(..., resume=True)` reloads `config.json` and the checkpoint and continues; since
every random draw comes from the one restored generator and evaluation is deterministic, the
resumed run's `history.csv` and `best_gait.json` equal the uninterrupted run's byte for byte.
The settings and their resolution are in `gaitbounce.evolution.config`, the `--objective`
choices in `gaitbounce.evolution.registry`.
"""

from __future__ import annotations

import json
import platform
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.checkpoint import (
    CHECKPOINT_DIR,
    NPZ_PATTERN,
    STATE_FILE,
    read_checkpoint,
    write_checkpoint,
)
from gaitbounce.evolution.config import RunConfig, load_run_config
from gaitbounce.evolution.ga import GeneticAlgorithm, Termination, minimize
from gaitbounce.evolution.operators import StartMutation
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES, OBJECTIVE_SENSES, EvolveObjective
from gaitbounce.files import csv_text, file_sha256, json_text
from gaitbounce.model import objectives as obj
from gaitbounce.model.evaluator import MODEL_VERSION, Evaluator
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.robot import robot_identity

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

__all__ = [
    "OUTPUT_FILES",
    "RunResult",
    "RunSetup",
    "config_document",
    "evaluated_genomes",
    "prepare_out_dir",
    "run_evolution",
    "setup_run",
    "stale_temp_files",
]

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


def _num(value: float) -> str:
    """Shortest round-trip text of a float (deterministic), 'nan' / 'inf' spelled out."""
    return repr(float(value))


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


@dataclass
class RunSetup:
    """What a run's settings build: the robot, its soils and evaluator, the GA's hooks.

    Attributes:
        robot: the robot of `config.urdf` (or the shipped one).
        soils: the soils in Eq. 5 order (`gaitbounce.model.soils.soils_for`).
        evaluator: the model layer on them, with `config.evaluator`.
        entry: the `--objective` registry entry.
        initialize: `(count, rng) -> genomes`, the paper's random starts (collision-free).
        mutate_start: the start move of the GA.
        cull: the culling function applied before fitness, or None (`cull = "none"`).
        urdf_path: the URDF file (hashed into config.json).

    """

    robot: Robot
    soils: list[Soil]
    evaluator: Evaluator
    entry: EvolveObjective
    initialize: Callable[[int, np.random.Generator], np.ndarray]
    mutate_start: StartMutation
    cull: Callable[[np.ndarray], np.ndarray] | None
    urdf_path: Path


def setup_run(config: RunConfig) -> RunSetup:
    """Build the robot, soils, evaluator, culling and GA hooks a run's settings describe.

    Raises:
        RobotModelError: the URDF cannot be loaded.
        SoilError: an unknown soil, or an unreadable soil file.

    """
    from gaitbounce.collision.cull import make_culler
    from gaitbounce.collision.exact import collides_exact
    from gaitbounce.model.robot import Robot, default_urdf_path
    from gaitbounce.model.soils import soils_for

    if config.urdf:
        robot = Robot.from_urdf(config.urdf, allow_outside_meshes=config.allow_outside_meshes)
    else:
        robot = Robot.default()
    urdf_path = Path(config.urdf) if config.urdf else default_urdf_path()
    soils = soils_for(robot, config.soils, config.soil_file)
    evaluator = Evaluator(robot, soils, config.evaluator)
    pose_is_free = None
    cull = None
    if config.cull != "none":

        def pose_is_free(q: np.ndarray) -> np.ndarray:
            return ~np.asarray(collides_exact(robot, q), dtype=bool)

        cull = make_culler(
            robot, config.cull, swept=config.cull_swept, closed=config.evaluator.closed
        )

    def initialize(count: int, rng: np.random.Generator) -> np.ndarray:
        return random_genomes(robot, count, rng, pose_is_free=pose_is_free)

    return RunSetup(
        robot=robot,
        soils=list(soils),
        evaluator=evaluator,
        entry=EVOLVE_OBJECTIVES[config.objective],
        initialize=initialize,
        mutate_start=StartMutation(robot, config.ga.start_step_deg, pose_is_free),
        cull=cull,
        urdf_path=urdf_path,
    )


def config_document(config: RunConfig, setup: RunSetup) -> dict[str, Any]:
    """The content of config.json: settings, soils with parameters, versions, URDF hash."""
    from dataclasses import asdict

    return {
        "model_version": MODEL_VERSION,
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
    setup = setup_run(config)
    doc = config_document(config, setup)
    if resume:
        recorded = json.loads((out / "config.json").read_text(encoding="utf-8"))
        if recorded.get("urdf_sha256") != doc["urdf_sha256"]:
            raise ConfigError(
                f"cannot resume {out}: the URDF changed since the run started (SHA-256 "
                f"{recorded.get('urdf_sha256')} recorded, {doc['urdf_sha256']} now)"
            )
        if recorded.get("soils") != json.loads(json_text(doc["soils"])):
            raise ConfigError(
                f"cannot resume {out}: the soils' parameters differ from those config.json "
                "records (a soil file changed since the run started)"
            )
    else:
        out.mkdir(parents=True, exist_ok=True)
        files.write_text(out / "config.json", json_text(doc))

    entry = setup.entry
    checkpoint = read_checkpoint(out) if resume else None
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
        extra = {"seed": config.seed} if entry.seeded else {}
        fitness = np.asarray(
            entry.score(evaluation, config.weights, setup.evaluator, **extra), dtype=float
        )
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
            write_checkpoint(out, g, history, timings)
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


def evaluated_genomes(setup: RunSetup, ga: GeneticAlgorithm, rows: np.ndarray) -> np.ndarray:
    """The population's genomes `rows` as they were evaluated (and scored in `ga.info`), (N, 27).

    Lamarckian runs keep them in the population; Baldwinian runs keep the genomes as bred, so
    they are culled with the run's agents (deterministic, as in `GeneticAlgorithm.ask`) and
    clipped to the joint limits again, as the evaluator did.
    """
    assert ga.population is not None
    genomes = ga.population[rows]
    if ga.settings.lamarckian:
        return genomes
    if setup.cull is not None:
        genomes = setup.cull(genomes)
    return setup.evaluator.clip_to_limits(genomes)


def _write_outputs(
    out: Path,
    config: RunConfig,
    setup: RunSetup,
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
    # The gait as evaluated (culled, so its cycle closes, and clipped), also when the GA keeps
    # the bred genomes (Baldwinian); the evaluation is deterministic, so it scores `values`.
    evaluation = setup.evaluator.evaluate(evaluated_genomes(setup, ga, np.array([best])))
    gait = Gait(
        evaluation.genomes[0],
        name=f"evolved-{config.objective}",
        robot=robot_identity(setup.robot),
        metadata={
            "objective": config.objective,
            "seed": config.seed,
            "generation": ga.generation,
            "evaluations": ga.evaluations,
            "cycle": config.evaluator.cycle,
            "model_version": MODEL_VERSION,
            "objectives": values,
            "fitness": [float(v) for v in ga.fitness[best]],
            "soils": [s.name for s in setup.soils],
            "eq1_out_of_range_samples": {
                s.name: int(n)
                for s, n in zip(setup.soils, evaluation.invalid_samples[:, 0], strict=True)
            },
        },
    )
    gait.to_json(out / "best_gait.json")
    files.write_text(out / "history.csv", csv_text(history_header(entry), history))
    files.write_text(out / "timings.csv", csv_text(TIMINGS_HEADER, timings))
    front_rows: list[dict[str, Any]] = []
    if entry.pareto:
        idx = ga.front()
        order = idx[np.lexsort((idx, -ga.info["discriminability"][idx]))]
        genomes = evaluated_genomes(setup, ga, order)
        seen: set[bytes] = set()
        for i, genome in zip(order, genomes, strict=True):
            key = genome.tobytes()
            if key in seen:
                continue
            seen.add(key)
            front_rows.append(
                {
                    "genome": [int(v) for v in genome],
                    "objectives": {k: float(ga.info[k][i]) for k in obj.OBJECTIVE_KEYS},
                    "fitness": [float(v) for v in ga.fitness[i]],
                }
            )
        files.write_text(
            out / "pareto.json",
            json_text(
                {
                    "model_version": MODEL_VERSION,
                    "robot": robot_identity(setup.robot),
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
    setup: RunSetup,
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
        d = ga.info["discriminability"] * 1e4
        dist = ga.info["distance"] * 1e3
        sc = ax.scatter(dist, d, c=ga.info["energy"], cmap="viridis", s=18)
        front = ga.front()
        ax.scatter(
            dist[front], d[front], facecolors="none", edgecolors="red", s=60, label="non-dominated"
        )
        fig.colorbar(sc, ax=ax, label="energy (J per cycle, Eq. 8)")
        ax.set_xlabel("distance (mm per cycle, Eq. 6)")
        ax.set_ylabel("discriminability (1e-4 rad^2, Eq. 5)")
        ax.set_title(f"Final population, generation {ga.generation}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        fig.tight_layout()
        save_figure(fig, out / "pareto.png")


def plot_convergence(history: list[list[str]], header: list[str], path: str | Path) -> Path:
    """Best and mean of each objective per generation (history.csv) as a 2 x 3 figure."""
    from gaitbounce.plots import pyplot, save_figure

    col = {name: i for i, name in enumerate(header)}
    rows = (
        np.array([[float(v) for v in r] for r in history])
        if history
        else np.zeros((0, len(header)))
    )
    gen = rows[:, col["generation"]] if len(rows) else np.zeros(0)
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for ax in axes.ravel()[len(obj.OBJECTIVE_KEYS) :]:
        ax.set_visible(False)
    for ax, key in zip(axes.ravel(), obj.OBJECTIVE_KEYS, strict=False):
        unit, scale = obj.OBJECTIVE_UNITS[key]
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
