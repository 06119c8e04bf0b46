"""An evolution run: the model set up from a `RunConfig`, the GA loop, outputs and resume.

`run_evolution(config, out_dir)` wires the model layer (`Evaluator`), culling
(`gaitbounce.collision.cull.make_culler`) and the GA (`GeneticAlgorithm`) together and writes,
atomically,

- `config.json`: the model version (`MODEL_VERSION`) and the run format (`RUN_FORMAT`;
  `--resume` refuses a run of another of either), every setting after resolution, the seed,
  package versions, the URDF's SHA-256;
- `history.csv`: per generation the evaluations so far, the fitness, and each objective in user
  units for the best gait and over the population (`gaitbounce.evolution.history`;
  deterministic: same seed, same bytes);
- `evaluations.csv`: one row per evaluated gait (generation, individual, genes, objectives in
  user units, fitness; `gaitbounce.evolution.evaluations`), written before each checkpoint;
- `timings.csv`: wall time and evaluations per second per generation (kept out of
  `history.csv` so that history stays byte-identical between runs and across a resume);
- `best_gait.json` (loadable by `gaitbounce evaluate`, `check`, `view`; it records the robot,
  its URDF's name and SHA-256, as `pareto.json` does), `pareto.json` in the Pareto mode, and
  figures: `convergence.png`, `best_bounce.png`, `best_spectra.png`,
  `pareto.png`; the gaits written and drawn are the genomes as evaluated (culled and clipped,
  `evaluated_genomes`), also in Baldwinian runs, whose population keeps them as bred;
- the checkpoint (`gaitbounce.evolution.checkpoint`) every `checkpoint_every` generations and
  at the end. A kill mid-write can leave a hidden `.NAME.XXXXXXXX.tmp`; the next run or resume in
  the folder removes it, once it holds the folder's lock (`gaitbounce.files.folder_lock`: one
  writer per folder, a second command is refused before it changes anything). `--force`
  removes only the files a run writes, and a symbolic link as a link, never its target
  (`gaitbounce.evolution.folder`).

`run_evolution(..., resume=True)` reloads `config.json` and the checkpoint and continues; since
every random draw comes from the one restored generator and evaluation is deterministic, the
resumed run's `history.csv` and `best_gait.json` equal the uninterrupted run's byte for byte. A
resume may change when the run stops (`RESUME_CHANGEABLE`: more generations extend a finished
run, and the extended run equals one that had asked for them from the start). Ctrl-C (SIGINT)
stops a run after writing the last finished generation: its checkpoint, `best_gait.json` (the
best gait so far), history, timings, `pareto.json` and figures; it then raises `RunInterrupted`.
The settings and their resolution are in `gaitbounce.evolution.config`, the `--objective`
choices in `gaitbounce.evolution.registry`.
"""

from __future__ import annotations

import json
import logging
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.checkpoint import (
    SavedRun,
    check_scores,
    config_json_text,
    open_saved_run,
    restore_ga,
    with_accepted,
    write_checkpoint,
)
from gaitbounce.evolution.config import RUN_FORMAT, RunConfig, resumed_config
from gaitbounce.evolution.evaluations import (
    EVALUATIONS_FILE,
    evaluation_fields,
    evaluation_lines,
    evaluations_text,
    read_evaluations,
)
from gaitbounce.evolution.folder import OUTPUT_FILES, prepare_out_dir, stale_temp_files
from gaitbounce.evolution.ga import GeneticAlgorithm, Termination, minimize
from gaitbounce.evolution.history import (
    TIMINGS_HEADER,
    history_header,
    history_row,
    leaders,
    progress_text,
    write_figures,
)
from gaitbounce.evolution.operators import StartMutation
from gaitbounce.evolution.plugin import plugin_source
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES, EvolveObjective
from gaitbounce.files import csv_text, file_sha256, json_text
from gaitbounce.model import objectives as obj
from gaitbounce.model.evaluator import MODEL_VERSION, Evaluator
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.parallel import ParallelEvaluator, check_workers
from gaitbounce.model.robot import robot_identity

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

__all__ = [
    "OUTPUT_FILES",
    "TIMINGS_HEADER",
    "RunInterrupted",
    "RunResult",
    "RunSetup",
    "config_document",
    "evaluated_genomes",
    "prepare_out_dir",
    "run_evolution",
    "setup_run",
    "stale_temp_files",
]

LOG = logging.getLogger(__name__)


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
        initialize: `(count, rng[, inverse_kinematics]) -> genomes`, the paper's random starts
            (collision-free; `random_genomes`, its IK optionally on the workers).
        mutate_start: the start move of the GA.
        cull: the culling function applied before fitness, or None (`cull = "none"`).
        urdf_path: the URDF file (hashed into config.json).

    """

    robot: Robot
    soils: list[Soil]
    evaluator: Evaluator
    entry: EvolveObjective
    initialize: Callable[..., np.ndarray]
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

    def initialize(
        count: int,
        rng: np.random.Generator,
        inverse_kinematics: Callable[[np.ndarray], tuple[np.ndarray, ...]] | None = None,
    ) -> np.ndarray:
        return random_genomes(
            robot, count, rng, pose_is_free=pose_is_free, inverse_kinematics=inverse_kinematics
        )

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
        "run_format": RUN_FORMAT,
        "settings": config.to_dict(),
        "objective_columns": list(setup.entry.columns),
        "objective_source": plugin_source(config.objective),
        "hypervolume_reference": (
            None if setup.entry.reference is None else list(setup.entry.reference)
        ),
        "soils": [asdict(s) for s in setup.soils],
        "urdf_sha256": file_sha256(setup.urdf_path),
        "versions": package_versions(),
    }


# ------------------------------------------------------------------------------ the run
@dataclass(frozen=True)
class RunResult:
    """What `run_evolution` produced.

    Attributes:
        out_dir: the output folder.
        best: the best gait (also in best_gait.json).
        objectives: its raw objective values in SI (discriminability rad^2, distance m, probe
            m^2, energy J, efficiency m/J; best_gait.json holds them in user units).
        generation: last generation index.
        evaluations: fitness evaluations done.
        reason: termination criterion ("generations", "evaluations", "stall").
        resumed_from: generation the run resumed from, or None for a fresh run.
        front: in the Pareto mode, the non-dominated gaits as in pareto.json (genome,
            objectives in user units, fitness; else empty).

    """

    out_dir: Path
    best: Gait
    objectives: dict[str, float]
    generation: int
    evaluations: int
    reason: str
    resumed_from: int | None = None
    front: tuple[dict[str, Any], ...] = ()


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) stopped `run_evolution`; what the run had finished is written.

    A `KeyboardInterrupt`, so that code that does not know it still stops as on any Ctrl-C.

    Attributes:
        out_dir: the run's folder.
        generation: the last finished generation, whose checkpoint, best_gait.json, history.csv,
            timings.csv (and pareto.json, figures) were written; None when the interrupt came
            before the first generation finished (nothing but config.json, if that, is written).
        resumable: out_dir holds a config.json, so `--resume` continues the run (from the
            checkpoint, or from the start when there is none).
        written: the files written after the interrupt, in order.

    """

    def __init__(
        self, out_dir: Path, generation: int | None, resumable: bool, written: tuple[str, ...]
    ) -> None:
        where = "before the first generation" if generation is None else f"at {generation}"
        super().__init__(f"run in {out_dir} interrupted {where}")
        self.out_dir = out_dir
        self.generation = generation
        self.resumable = resumable
        self.written = written


class _Finished:
    """The state of the last finished generation, to write when Ctrl-C interrupts the next one.

    `last` is replaced by one assignment per generation, so an interrupt at any instant finds
    either the previous generation's complete state or the new one's, never a mix (the GA's own
    arrays are replaced, not changed in place, from one generation to the next).
    """

    def __init__(self) -> None:
        self.setup: RunSetup | None = None
        self.last: tuple[tuple[dict[str, np.ndarray], dict[str, Any]], int, int, int] | None
        self.last = None  # (GA state, rows of history, timings, evaluations)
        self.evaluations: list[str] = []  # evaluations.csv lines
        self.resumed_from: int | None = None


@files.holds_folder_lock("out_dir")
def run_evolution(
    config: RunConfig | None,
    out_dir: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
    log: Callable[[str], None] | None = None,
    workers: int = 1,
    accept_modified: bool = False,
) -> RunResult:
    """Run (or resume) an evolution and write every output file atomically.

    Args:
        config: the run's settings. With `resume`: None continues with out_dir/config.json's;
            a config may differ from those only in `RESUME_CHANGEABLE` (e.g. more generations
            extend the run; config.json is then rewritten with them).
        out_dir: output folder (created).
        resume: continue the run in `out_dir` from its last checkpoint (or from the start when
            it was killed before the first one).
        force: overwrite the run files in a non-empty `out_dir`.
        progress: show a tqdm progress bar on stderr.
        figures: write the PNG figures.
        log: where to print one-line messages (None: silent).
        workers: processes that evaluate and score each generation (`ParallelEvaluator`);
            the results are the same bit for bit whatever the number (the scores are per gait).
        accept_modified: resume although config.json or the checkpoint was edited since it
            was written (recorded in config.json); the content is validated all the same.

    Returns:
        The `RunResult`.

    Raises:
        ConfigError: bad settings or workers, a non-empty folder without resume/force, a resume
            whose URDF or soils no longer match config.json, whose settings differ in more than
            when to stop, or whose run is already past the new `generations` /
            `max_evaluations`.
        ModelVersionError: a resume of a run of another model version or run format.
        RunInterrupted: Ctrl-C; the last finished generation's outputs are written first.

    """
    out = Path(out_dir)
    say = log or (lambda _msg: None)
    check_workers(workers)
    finished = _Finished()
    history: list[list[str]] = []
    timings: list[list[str]] = []
    try:
        prepare_out_dir(out, resume, force)
        saved = None
        if resume:  # config.json and the checkpoint as untrusted input (checkpoint.py)
            saved = open_saved_run(out, accept_modified)
            config = resumed_config(saved.settings, config, out)
        if config is None:
            raise ConfigError("a config is required unless resuming")
        return _run(
            out, config, saved, history, timings, finished, progress=progress,
            figures=figures, say=say, workers=workers,
        )  # fmt: skip
    except RunInterrupted:
        raise
    except KeyboardInterrupt as err:
        raise _interrupted(out, config, finished, history, timings, figures) from err


def _run(
    out: Path,
    config: RunConfig,
    saved: SavedRun | None,
    history: list[list[str]],
    timings: list[list[str]],
    finished: _Finished,
    *,
    progress: bool,
    figures: bool,
    say: Callable[[str], None],
    workers: int,
) -> RunResult:
    setup = setup_run(config)
    doc = config_document(config, setup)
    if saved is not None:
        recorded = saved.config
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
        files.write_text(out / "config.json", config_json_text(doc))

    entry = setup.entry
    checkpoint = saved if saved is not None and saved.state is not None else None
    if checkpoint is not None:
        ga, history[:], timings[:] = restore_ga(
            checkpoint,
            entry.columns,
            history_header(entry),
            setup.initialize,
            setup.mutate_start,
            setup.cull,
        )
        _check_not_past(out, config, ga, history)
        table = finished.evaluations
        table[:] = read_evaluations(out, entry, ga.generation, ga.evaluations)
        finished.resumed_from = ga.generation
        finished.last = (ga.state(), len(history), len(timings), len(table))
    else:
        ga = GeneticAlgorithm(
            config.ga,
            np.random.default_rng(config.seed),
            setup.initialize,
            setup.mutate_start,
            setup.cull,
            n_objectives=len(entry.columns),
        )
    finished.setup = setup
    if checkpoint is not None:
        say(f"resuming {out} from generation {ga.generation} ({ga.evaluations} evaluations)")
    LOG.info(
        "run in %s: objective %s, population %d, up to generation %d, %d worker(s)",
        out, config.objective, config.ga.population, config.generations, workers,
    )  # fmt: skip
    termination = Termination(
        max_generations=config.generations,
        max_evaluations=config.max_evaluations,
        stall_generations=config.stall_generations,
    )

    def task(evaluator: Evaluator, genomes: np.ndarray):
        evaluation = evaluator.evaluate(
            genomes, keep_intermediates=entry.keep_intermediates, keep_samples=entry.keep_samples
        )
        fitness = entry.fitness(evaluation, config.weights, evaluator, config.seed)
        fields = evaluation_fields(evaluation.genomes, evaluation.objectives, fitness)
        return fitness, evaluation.genomes, evaluation.objectives, fields

    parallel = ParallelEvaluator(setup.evaluator, workers, min_chunk=1, task=task, cull=setup.cull)
    if workers > 1 and ga.cull is not None:  # the GA culls each batch it asks for: on N workers
        ga.cull = parallel.cull
    if workers > 1:  # the random starts' IK too (the same starts, see `inverse_kinematics`)
        ga.initialize = lambda count, rng: setup.initialize(count, rng, parallel.inverse_kinematics)
    evaluated: list[Any] = []  # evaluations.csv fields of this generation's gaits, until told

    def problem(genomes: np.ndarray):
        fitness, genes, values, fields = parallel.run(genomes)
        evaluated[:] = [fields]
        return fitness, genes, values

    if checkpoint is not None:  # the stored scores must be this run's: re-score the population
        assert ga.population is not None
        rescored = task(
            setup.evaluator, evaluated_genomes(setup, ga, np.arange(len(ga.population)))
        )
        lamarckian = rescored[1] if ga.settings.lamarckian else None
        check_scores(
            checkpoint, ga, rescored[0], lamarckian, rescored[2], history[-1],
            lambda: history_row(ga, entry),
        )  # fmt: skip
    if saved is not None and (config != saved.settings or saved.modified):
        # a new end (config.json as a run asking for it from the start) or an accepted edit:
        # config.json rewritten, and the checkpoint sealed again with it
        recorded = dict(recorded, settings=config.to_dict())
        if saved.modified:
            recorded = with_accepted(recorded, saved.modified, finished.resumed_from)
            say(f"accepted the modified {', '.join(saved.modified)} (recorded in config.json)")
        files.write_text(out / "config.json", config_json_text(recorded))
        if checkpoint is not None:
            write_checkpoint(out, ga, history, timings)

    wall0 = float(timings[-1][1]) if timings else 0.0
    clock0 = time.perf_counter()
    last = [clock0, ga.evaluations]
    bar = _progress_bar(config.generations, max(ga.generation, 0), progress)

    def callback(g: GeneticAlgorithm) -> None:
        now = time.perf_counter()
        rate = (g.evaluations - last[1]) / max(now - last[0], 1e-9)
        last[0], last[1] = now, g.evaluations
        lead = leaders(g, entry)  # one sort each for the row and the progress line
        history.append(history_row(g, entry, lead))
        timings.append([str(g.generation), f"{wall0 + now - clock0:.3f}", f"{rate:.1f}"])
        finished.evaluations += evaluation_lines(g.generation, *evaluated)
        finished.last = (g.state(), len(history), len(timings), len(finished.evaluations))
        if g.generation % config.checkpoint_every == 0 or termination.reason(g) is not None:
            # before the checkpoint: a resume finds at least the checkpoint's rows
            files.write_text(out / EVALUATIONS_FILE, evaluations_text(entry, finished.evaluations))
            write_checkpoint(out, g, history, timings)
            LOG.info("checkpoint of generation %d (%d evaluations) in %s", g.generation,
                     g.evaluations, out)  # fmt: skip
            files.write_text(out / "history.csv", csv_text(history_header(entry), history))
        LOG.debug("generation %d: %s", g.generation, progress_text(g, entry, rate, lead))
        if bar is not None:
            bar.n = g.generation
            bar.set_postfix_str(progress_text(g, entry, rate, lead), refresh=False)
            bar.refresh()

    try:
        result = minimize(ga, problem, termination, callback)
    finally:
        parallel.close()
        if bar is not None:
            bar.close()
    run = _write_outputs(out, config, setup, ga, result.reason, history, timings)
    if figures:
        write_figures(out, setup.evaluator, setup.soils, run.best, history, entry, ga)
    return replace(run, resumed_from=finished.resumed_from)


def _check_not_past(
    out: Path, config: RunConfig, ga: GeneticAlgorithm, history: list[list[str]]
) -> None:
    """Refuse a resume whose new end the run passed already (it would have stopped earlier)."""
    if config.generations is not None and ga.generation > config.generations:
        raise ConfigError(
            f"cannot resume {out} with generations {config.generations}: the run has reached "
            f"generation {ga.generation} already; give at least {ga.generation}"
        )
    before = int(history[-2][1]) if len(history) >= 2 else 0  # evaluations one generation back
    if config.max_evaluations is not None and config.max_evaluations <= before:
        raise ConfigError(
            f"cannot resume {out} with max_evaluations {config.max_evaluations}: the run had "
            f"done {before} evaluations by generation {ga.generation - 1} and went on; give more "
            f"than {before}"
        )


def _interrupted(
    out: Path,
    config: RunConfig | None,
    finished: _Finished,
    history: list[list[str]],
    timings: list[list[str]],
    figures: bool,
) -> RunInterrupted:
    """Write the last finished generation's checkpoint and outputs after a Ctrl-C.

    A second Ctrl-C while the figures are drawn skips them; one before stops the writing (every
    file is written atomically, so each is complete or absent).
    """
    resumable = (out / "config.json").is_file()
    setup = finished.setup
    if finished.last is None or setup is None or config is None:
        return RunInterrupted(out, None, resumable, ())
    (arrays, meta), rows, steps, count = finished.last
    ga = GeneticAlgorithm.from_state(arrays, meta, setup.initialize, setup.mutate_start, setup.cull)
    kept, times = history[:rows], timings[:steps]
    table = evaluations_text(setup.entry, finished.evaluations[:count])
    files.write_text(out / EVALUATIONS_FILE, table)
    write_checkpoint(out, ga, kept, times)
    run = _write_outputs(out, config, setup, ga, "interrupted", kept, times)
    written = ["best_gait.json", "history.csv", "evaluations.csv", "timings.csv", "the checkpoint"]
    written += ["pareto.json"] * setup.entry.pareto
    if figures:
        try:
            write_figures(out, setup.evaluator, setup.soils, run.best, kept, setup.entry, ga)
            written.append("figures")
        except KeyboardInterrupt:
            pass
    return RunInterrupted(out, ga.generation, resumable, tuple(written))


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
) -> RunResult:
    """best_gait.json, history.csv, timings.csv and, in the Pareto mode, pareto.json."""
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
            "objectives": obj.in_user_units(values),
            "fitness": _fitness_json(ga.fitness[best]),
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
                    "objectives": obj.in_user_units(
                        {k: float(ga.info[k][i]) for k in obj.OBJECTIVE_KEYS}
                    ),
                    "fitness": _fitness_json(ga.fitness[i]),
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
    return RunResult(
        out_dir=out,
        best=gait,
        objectives=values,
        generation=ga.generation,
        evaluations=ga.evaluations,
        reason=reason,
        front=tuple(front_rows),
    )


def _fitness_json(values: np.ndarray) -> list[float | None]:
    """A fitness row for JSON, null where a value is not finite (JSON cannot hold it).

    +inf is a gait ranked last (`EvolveObjective.fitness`); NaN or -inf, a broken plug-in score.
    """
    return [float(v) if np.isfinite(v) else None for v in values]
