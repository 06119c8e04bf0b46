"""Sweeps of evolution runs (seeds x objectives x soil sets x robots x GA settings) on Dask.

A sweep file (TOML) has two tables:

- `[fixed]`: settings shared by every run, in the TOML form of `gaitbounce evolve --config`
  (`runner.RunConfig`: objective, soils, population, generations, seed, max_evaluations,
  stall_generations, checkpoint_every, cull, cull_swept, urdf, soil_file and the tables [ga],
  [evaluator], [weights]);
- `[grid]`: the axes, each a non-empty list of values for one of those keys (`seed = [0, 1]`,
  `objective = ["distance", "energy"]`, `soils = [["snow_us", "lete_sand"], "dry_sand_lll,
  hard_floor"]` (each element is one soil set), `urdf = [...]`), or of a key of a sub-table
  (`[grid.ga] crossover = ["one_point", "uniform"]`).

The file is parsed by `gaitbounce.evolution.sweep_spec`. The runs are the Cartesian product of
the axes, at most `MAX_RUNS`. Relative URDF paths are
taken from the sweep file's folder. Each run gets a stable, readable id, e.g.
`objective=distance_seed=1-3fa2b1c0`: the grid values (sanitised, seed last) and the first 8 hex
digits of the SHA-256 of the run's settings, so that changing any setting makes a new run
rather than reusing an old result. Each run is a full `run_evolution` output in
`DIR/runs/<id>/`, executed as one Dask task.

Resume works at run granularity and is safe at any instant:

- a run is finished when `runs/<id>/done.json` (written atomically after every other file,
  naming the settings' SHA-256) and `best_gait.json` exist; re-running the sweep skips it;
- a run with a `config.json` of the same settings but no `done.json` (its worker died, or the
  sweep was interrupted) is continued with `run_evolution(resume=True)` from its last
  checkpoint; its history and best gait equal an uninterrupted run's byte for byte. A run whose
  folder holds other settings is restarted (`force=True`); one whose resume fails (say, an
  unreadable checkpoint) or that another model version wrote (`MODEL_VERSION`, recorded in
  config.json and done.json) is recorded as failed and its folder kept, to be fixed or deleted;
- a failed run writes `runs/<id>/error.txt` (message and traceback) and is retried by the next
  sweep. Dask itself retries a task whose worker died (`distributed.scheduler.allowed-failures`,
  3 by default), and the retry resumes from the checkpoint.

Outputs, written atomically: `sweep.json` (the expanded runs), `summary.csv` (per run: id, grid
values, status, the best gait's objectives in user units, the error), `summary_by_config.csv` (per
configuration, i.e. grid point without the seed: runs, finished runs, mean and sample standard
deviation of each objective across seeds) and `summary.png` (those means +- one standard
deviation, every seed as a dot). The output folder must be visible at the same path to every
worker (a shared file system when the cluster spans machines).
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib.util import find_spec as _find_spec
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce import files
from gaitbounce.errors import ConfigError, GaitbounceError, ModelVersionError
from gaitbounce.evolution.config import RUN_FORMAT, RunConfig, load_run_config
from gaitbounce.evolution.registry import OBJECTIVE_SENSES
from gaitbounce.evolution.runner import run_evolution
from gaitbounce.evolution.sweep_spec import (
    MAX_RUNS,
    SweepRun,
    SweepSpec,
    load_sweep,
    parse_sweep,
    value_text,
)
from gaitbounce.files import csv_text, json_text
from gaitbounce.model import objectives as obj
from gaitbounce.model.evaluator import MODEL_VERSION

__all__ = [
    "MAX_RUNS",
    "RunOutcome",
    "SweepResult",
    "SweepRun",
    "SweepSpec",
    "execute_run",
    "load_sweep",
    "parse_sweep",
    "run_sweep",
    "write_summary",
]

RUNS_DIR = "runs"
DONE_FILE = "done.json"
ERROR_FILE = "error.txt"


# ------------------------------------------------------------------------------ one run
def execute_run(
    run_id: str,
    settings: Mapping[str, Any],
    settings_sha256: str,
    run_dir: str,
    figures: bool = False,
) -> dict[str, Any]:
    """Run (or continue) one sweep run in `run_dir`: the Dask task, also callable directly.

    Never raises for a failing run: the error is written to `run_dir/error.txt` and returned.

    Args:
        run_id: the run's id.
        settings: its settings in TOML form (`SweepRun.settings`).
        settings_sha256: `SweepRun.settings_sha256`, recorded in done.json.
        run_dir: the run's folder (created).
        figures: write the run's PNG figures.

    Returns:
        A JSON-ready dict: id, status ("done" or "failed"), model_version, run_format,
        objectives (the best gait's, in user units: `OBJECTIVE_COLUMNS`), generation,
        evaluations, reason, resumed_from, restarted (why a folder holding other settings was
        started afresh, or None), wall_s (s), error.

    """
    out = Path(run_dir)
    start = time.perf_counter()
    restarted = None
    try:
        config = RunConfig.from_dict(settings, where=f"run {run_id}")
        resume = False
        if (out / "config.json").is_file():
            try:
                resume = load_run_config(out) == config
            except ModelVersionError:
                raise  # a run of another model is kept as it is, never overwritten
            except ConfigError as err:
                restarted = f"unreadable config.json: {err}"
            if not resume and restarted is None:
                restarted = "its config.json holds other settings"
        (out / ERROR_FILE).unlink(missing_ok=True)
        (out / DONE_FILE).unlink(missing_ok=True)
        try:
            result = run_evolution(
                config, out, resume=resume, force=not resume, progress=False, figures=figures
            )
        except GaitbounceError as err:
            if not resume:
                raise
            # Keep the checkpoint: the cause (say, a URDF that moved) may be fixable.
            raise GaitbounceError(
                f"cannot resume {out}: {err}; fix the cause, or delete the folder to restart it"
            ) from err
        doc = {
            "id": run_id,
            "status": "done",
            "model_version": MODEL_VERSION,
            "run_format": RUN_FORMAT,
            "settings_sha256": settings_sha256,
            "objectives": obj.in_user_units(result.objectives),
            "generation": result.generation,
            "evaluations": result.evaluations,
            "reason": result.reason,
            "resumed_from": result.resumed_from,
            "restarted": restarted,
            "wall_s": round(time.perf_counter() - start, 3),
            "error": None,
        }
        files.write_text(out / DONE_FILE, json_text(doc))
        return doc
    except Exception as err:  # a failing run is recorded; the sweep goes on
        message = _error_text(err)
        _write_error(out, message, traceback.format_exc())
        return _failed(run_id, message, time.perf_counter() - start)


def _error_text(err: BaseException) -> str:
    text = " ".join(str(err).split()) or repr(err)
    return text if isinstance(err, GaitbounceError) else f"{type(err).__name__}: {text}"


def _write_error(out: Path, message: str, details: str = "") -> None:
    try:
        files.write_text(out / ERROR_FILE, message + "\n" + (f"\n{details}" if details else ""))
    except OSError:
        pass  # the message still reaches the summary


def _failed(run_id: str, message: str, wall_s: float = 0.0) -> dict[str, Any]:
    return {
        "id": run_id,
        "status": "failed",
        "objectives": {},
        "generation": None,
        "evaluations": None,
        "reason": None,
        "resumed_from": None,
        "restarted": None,
        "wall_s": round(wall_s, 3),
        "error": message,
    }


def finished(run: SweepRun, run_dir: Path) -> dict[str, Any] | None:
    """The done.json of a finished run of these settings, or None (then it must run)."""
    try:
        doc = json.loads((run_dir / DONE_FILE).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("settings_sha256") != run.settings_sha256:
        return None
    if doc.get("status") != "done" or not (run_dir / "best_gait.json").is_file():
        return None
    if doc.get("model_version") != MODEL_VERSION or doc.get("run_format", 1) != RUN_FORMAT:
        return None  # a run of another model or run format (another GA) is not reused
    return doc


# ------------------------------------------------------------------------------ the sweep
@dataclass(frozen=True)
class RunOutcome:
    """What became of one run in a sweep.

    Attributes:
        run: the run.
        status: "done", "failed" or "pending" (not finished when the sweep stopped).
        skipped: it was already finished before this sweep.
        record: done.json content, or the failure record (`execute_run`'s return value).

    """

    run: SweepRun
    status: str
    skipped: bool = False
    record: dict[str, Any] = field(default_factory=dict)

    @property
    def objectives(self) -> dict[str, float]:
        """The run's best gait's objectives in user units, keyed as `OBJECTIVE_COLUMNS`.

        Empty unless done (a done.json of an earlier run format is never reused: `finished`).
        """
        return dict(self.record.get("objectives") or {})

    @property
    def error(self) -> str | None:
        """The failure message, or None."""
        return self.record.get("error")


@dataclass(frozen=True)
class SweepResult:
    """A sweep's outcome.

    Attributes:
        out_dir: the sweep folder.
        outcomes: one per run, in `SweepSpec.runs` order.
        dashboard: the Dask dashboard address, or None.

    """

    out_dir: Path
    outcomes: tuple[RunOutcome, ...]
    dashboard: str | None = None

    def count(self, status: str) -> int:
        """Runs with this status."""
        return sum(o.status == status for o in self.outcomes)

    @property
    def skipped(self) -> int:
        """Runs already finished before this sweep."""
        return sum(o.skipped for o in self.outcomes)


@files.holds_folder_lock("out_dir")
def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    figures: bool = False,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run every unfinished run of `spec` on Dask and write the summaries.

    Args:
        spec: the parsed sweep (`load_sweep`).
        out_dir: the sweep folder (created); runs go to `out_dir/runs/<id>/`.
        scheduler: address of a running Dask scheduler (`tcp://HOST:PORT`); None starts a
            `LocalCluster` on 127.0.0.1 with `workers` single-threaded worker processes.
        workers: worker processes of the local cluster; default min(CPUs, runs to do).
        figures: write each run's PNG figures.
        progress: a tqdm bar over runs on stderr.
        log: one-line message sink (e.g. print), or None.

    Returns:
        The `SweepResult` (failed runs included; the caller decides the exit status).

    Raises:
        ConfigError: Dask distributed is missing, `workers` is given with `scheduler` or is
            < 1, the scheduler cannot be reached, or `out_dir` is not a folder.

    """
    say = log or (lambda _m: None)
    out = Path(out_dir).resolve()
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    if scheduler is not None and workers is not None:
        raise ConfigError("--workers sizes the local cluster; it cannot be used with --scheduler")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise ConfigError(f"--workers must be an integer >= 1, got {workers!r}")
    if _find_spec("distributed") is None:
        raise ConfigError(
            "gaitbounce sweep needs Dask distributed: pip install 'gaitbounce[sweep]'"
        )
    out.mkdir(parents=True, exist_ok=True)
    files.write_text(out / "sweep.json", json_text(_spec_document(spec)))
    outcomes: dict[str, RunOutcome] = {}
    todo: list[SweepRun] = []
    for run in spec.runs:
        doc = finished(run, out / RUNS_DIR / run.id)
        if doc is None:
            todo.append(run)
            outcomes[run.id] = RunOutcome(run, "pending")
        else:
            outcomes[run.id] = RunOutcome(run, "done", skipped=True, record=doc)
    if len(todo) < len(spec.runs):
        say(f"skipping {len(spec.runs) - len(todo)} finished run(s) in {out / RUNS_DIR}")
    dashboard = None
    try:
        if todo:
            dashboard = _compute(todo, out, outcomes, scheduler, workers, figures, progress, say)
    finally:
        result = SweepResult(out, tuple(outcomes[r.id] for r in spec.runs), dashboard)
        write_summary(spec, result)
    return result


def _compute(
    todo: Sequence[SweepRun],
    out: Path,
    outcomes: dict[str, RunOutcome],
    scheduler: str | None,
    workers: int | None,
    figures: bool,
    progress: bool,
    say: Callable[[str], None],
) -> str | None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler is None:
            n = workers or max(1, min(os.cpu_count() or 1, len(todo)))
            try:
                # Every server (scheduler, workers, the HTTP/dashboard one) on loopback only.
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0",
                    # Failures reach the summary and error.txt; Dask's own log lines (a
                    # heartbeat racing the shutdown on a loaded machine) would only be noise.
                    silence_logs=logging.CRITICAL,
                )
            except (OSError, RuntimeError, TimeoutError) as err:
                raise GaitbounceError(f"cannot start the local Dask cluster: {err}") from err
            client = Client(cluster)
            say(f"local Dask cluster: {n} worker process(es) at {cluster.scheduler_address}")
        else:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as err:
                raise ConfigError(
                    f"cannot connect to the Dask scheduler at {scheduler}: {err}"
                ) from err
            n = len(client.scheduler_info().get("workers", {}))
            say(f"Dask scheduler {scheduler}: {n} worker(s)")
        dashboard = _dashboard(client)
        if dashboard:
            say(f"dashboard: {dashboard}")
        else:
            say("dashboard: not available (pip install 'bokeh>=3.1' for the Dask dashboard)")
        try:
            _gather(client, as_completed, todo, out, outcomes, figures, progress)
        finally:
            client.close()
        return dashboard
    finally:
        if cluster is not None:
            cluster.close()


def _gather(client, as_completed, todo, out, outcomes, figures, progress) -> None:
    # One graph for all runs (not one submit each): the scheduler then sees a group of
    # independent tasks and queues them, handing each worker one run at a time, so a worker
    # that dies takes only its own run with it.
    keys = [f"gaitbounce-run-{run.id}" for run in todo]
    futures = client.map(
        execute_run,
        [run.id for run in todo],
        [run.settings for run in todo],
        [run.settings_sha256 for run in todo],
        [str(out / RUNS_DIR / run.id) for run in todo],
        [figures] * len(todo),
        key=keys,
    )
    runs = dict(zip(keys, todo, strict=True))
    bar = None
    if progress:
        from tqdm import tqdm

        total = len(outcomes)
        bar = tqdm(
            total=total,
            initial=total - len(todo),
            desc="sweep",
            unit="run",
            file=sys.stderr,
            dynamic_ncols=True,
        )
    failed = 0
    try:
        for future in as_completed(futures):
            run = runs[future.key]
            if future.status == "finished":
                record = future.result()
            else:
                # The worker died (KilledWorker) or the task could not run: record it here.
                err = future.exception() if future.status == "error" else None
                if err is None:
                    message = f"task {future.status} before it finished"
                elif type(err).__name__ == "KilledWorker":
                    message = f"worker lost: {_error_text(err)}"
                else:
                    message = f"task failed on the worker: {_error_text(err)}"
                _write_error(out / RUNS_DIR / run.id, message)
                record = _failed(run.id, message)
            outcomes[run.id] = RunOutcome(run, record["status"], record=record)
            failed += record["status"] != "done"
            future.release()
            if bar is not None:
                bar.set_postfix_str(f"failed={failed} last={run.id}", refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()


def _dashboard(client) -> str | None:
    """The dashboard link, when the scheduler has bokeh (which renders the dashboard)."""
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        # A lambda travels by value: the scheduler need not have gaitbounce installed.
        if not client.run_on_scheduler(lambda: _find_spec("bokeh") is not None):
            return None
        link = client.dashboard_link
    except Exception:  # no dashboard on this scheduler
        return None
    return link or None


def _spec_document(spec: SweepSpec) -> dict[str, Any]:
    return {
        "source": spec.source,
        "fixed": spec.fixed,
        "axes": spec.axes,
        "runs": [
            {
                "id": r.id,
                "point": r.point,
                "settings": r.settings,
                "settings_sha256": r.settings_sha256,
            }
            for r in spec.runs
        ],
    }


# ------------------------------------------------------------------------------ summary
def write_summary(spec: SweepSpec, result: SweepResult) -> None:
    """Write summary.csv, summary_by_config.csv and summary.png into the sweep folder.

    summary.csv has one row per run: id, configuration, the grid values, status, generation,
    evaluations, termination reason, the best gait's objectives in user units, the unit in each
    column's name (`OBJECTIVE_COLUMNS`: discriminability_rad2 (Eq. 5), distance_mm per cycle
    (Eq. 6), probe_mm2 (Eq. 7), energy_j per cycle (Eq. 8), efficiency_mm_per_j) and the error.
    summary_by_config.csv has per configuration (grid point without the seed) the number of
    runs and finished runs and, per objective, `<column>_mean` and `<column>_std`, the sample
    standard deviation (ddof = 1; empty for fewer than two finished runs) across seeds. Values
    are written as shortest round-trip floats, so the files are deterministic.
    """
    out = result.out_dir
    keys = list(spec.axes)
    header = ["id", "config", *keys, "status", "generation", "evaluations", "reason"]
    columns = [obj.OBJECTIVE_COLUMNS[k] for k in obj.OBJECTIVE_KEYS]
    header += [*columns, "error"]
    rows = []
    for o in result.outcomes:
        rec = o.record
        values = o.objectives
        rows.append(
            [
                o.run.id,
                o.run.group,
                *(value_text(o.run.point[k], ",") for k in keys),
                o.status,
                _blank(rec.get("generation")),
                _blank(rec.get("evaluations")),
                _blank(rec.get("reason")),
                *(repr(float(values[k])) if k in values else "" for k in columns),
                o.error or "",
            ]
        )
    files.write_text(out / "summary.csv", csv_text(header, rows))
    groups = _groups(result)
    group_keys = [k for k in keys if k != "seed"]
    head = ["config", *group_keys, "runs", "done"]
    for k in columns:
        head += [f"{k}_mean", f"{k}_std"]
    rows = []
    for label, members in groups.items():
        first = members[0].run
        row = [label, *(value_text(first.point[k], ",") for k in group_keys)]
        done = [m for m in members if m.status == "done"]
        row += [str(len(members)), str(len(done))]
        for k in columns:
            mean, std = _mean_std([m.objectives[k] for m in done])
            row += [mean, std]
        rows.append(row)
    files.write_text(out / "summary_by_config.csv", csv_text(head, rows))
    plot_summary(groups, out / "summary.png")


def _blank(value: object) -> str:
    return "" if value is None else str(value)


def _groups(result: SweepResult) -> dict[str, list[RunOutcome]]:
    groups: dict[str, list[RunOutcome]] = {}
    for o in result.outcomes:
        groups.setdefault(o.run.group, []).append(o)
    return groups


def _mean_std(values: Sequence[float]) -> tuple[str, str]:
    if not values:
        return "", ""
    v = np.asarray(values, dtype=float)
    std = repr(float(np.std(v, ddof=1))) if len(v) > 1 else ""
    return repr(float(np.mean(v))), std


def plot_summary(groups: Mapping[str, Sequence[RunOutcome]], path: str | Path) -> Path:
    """Per configuration, the mean +- one sample standard deviation of each objective.

    One panel per raw objective (Eq. 5-8, in display units), one column per configuration;
    every finished run is a dot, the error bar spans mean +- std across its seeds.

    Args:
        groups: configuration label -> its runs' outcomes.
        path: the PNG to write (atomically).

    Returns:
        The path written.

    """
    from gaitbounce.plots import pyplot, save_figure

    plt = pyplot()
    labels = list(groups)
    width = min(18.0, max(10.0, 3.0 + 1.4 * len(labels)))
    fig, axes = plt.subplots(2, 3, figsize=(width, 7.5), sharex=True)
    x = np.arange(len(labels))
    for ax in axes.ravel()[len(obj.OBJECTIVE_KEYS) :]:
        ax.set_visible(False)
    for ax, key in zip(axes.ravel(), obj.OBJECTIVE_KEYS, strict=False):
        unit, _ = obj.OBJECTIVE_UNITS[key]
        column = obj.OBJECTIVE_COLUMNS[key]
        for i, label in enumerate(labels):
            v = np.array(
                [o.objectives[column] for o in groups[label] if o.status == "done"], dtype=float
            )
            if len(v) == 0:
                continue
            ax.scatter(np.full(len(v), i), v, s=14, color="0.45", zorder=3)
            std = float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
            ax.errorbar(
                i, float(np.mean(v)), yerr=std, fmt="o", color="C0", ms=7, capsize=5, zorder=4
            )
        better = "higher" if OBJECTIVE_SENSES[key] == "max" else "lower"
        ax.set_title(f"{key} ({unit}), {better} is better", fontsize="medium")
        ax.set_xlim(-0.5, len(labels) - 0.5)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xticks(x)
        ax.set_xticklabels([_wrap(s) for s in labels], rotation=30, ha="right", fontsize="small")
    fig.suptitle(
        f"Sweep of {sum(len(g) for g in groups.values())} runs: best gait per run (dots), "
        "mean ± sample std across seeds per configuration"
    )
    fig.tight_layout()
    return save_figure(fig, path)


def _wrap(label: str, width: int = 28) -> str:
    return "\n".join(label[i : i + width] for i in range(0, len(label), width))
