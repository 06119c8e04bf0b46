"""Evaluate a population in chunks on several processes (one `Evaluator` per worker).

The evaluator runs on one core; `ParallelEvaluator` splits a population into one contiguous
chunk per worker and joins the objective values in order. The result equals `Evaluator.evaluate`
on the whole population bit for bit (each genome's value is computed from that genome alone, by
the same operations whatever the batch), so runs do not depend on the `workers` setting.
Workers are forked once and keep their copy of the evaluator; only the integer genomes and the
objective arrays cross process boundaries (no pickle of user data from disk). `run` applies any
per-gait task (e.g. evaluate and score, as `gaitbounce evolve --workers N` does) in the same way,
`cull` the culling and `inverse_kinematics` the IK of a batch of random starts.
Workers ignore Ctrl-C: the main process stops them.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.model.gait import validate_genomes

__all__ = ["ParallelEvaluator", "check_workers"]

Task = Callable[[Evaluator, np.ndarray], tuple[Any, ...]]
"""`(evaluator, genomes (n, 27)) -> tuple of (n, ...) arrays or dicts of them`, per gait."""

_WORKER_EVALUATOR: Evaluator | None = None
_WORKER_TASK: Task | None = None
_WORKER_CULL: Callable[[np.ndarray], np.ndarray] | None = None


def _init_worker(
    evaluator: Evaluator,
    task: Task | None = None,
    cull: Callable[[np.ndarray], np.ndarray] | None = None,
) -> None:
    global _WORKER_EVALUATOR, _WORKER_TASK, _WORKER_CULL
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the main process's to handle
    _WORKER_EVALUATOR, _WORKER_TASK, _WORKER_CULL = evaluator, task, cull


def _run_chunk(genomes: np.ndarray) -> tuple[Any, ...]:
    assert _WORKER_EVALUATOR is not None and _WORKER_TASK is not None
    return _WORKER_TASK(_WORKER_EVALUATOR, genomes)


def _cull_chunk(genomes: np.ndarray) -> np.ndarray:
    assert _WORKER_CULL is not None
    return np.asarray(_WORKER_CULL(genomes))


def _inverse_kinematics_chunk(targets_m: np.ndarray) -> tuple[np.ndarray, ...]:
    assert _WORKER_EVALUATOR is not None
    return _WORKER_EVALUATOR.robot.inverse_kinematics_batch(targets_m)


def check_workers(workers: object) -> None:
    """Raise ConfigError unless `workers` is an integer in [1, 4 x the CPU count]."""
    limit = 4 * (os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= limit:
        raise ConfigError(f"workers must be an integer in [1, {limit}], got {workers!r}")


def _join(parts: list[tuple[Any, ...]]) -> tuple[Any, ...]:
    """Concatenate chunk results field by field (arrays, or dicts of arrays, along axis 0)."""
    joined: list[Any] = []
    for field in zip(*parts, strict=True):
        if isinstance(field[0], dict):
            joined.append({k: np.concatenate([f[k] for f in field]) for k in field[0]})
        else:
            joined.append(np.concatenate([np.asarray(f) for f in field]))
    return tuple(joined)


def _parts_of(
    evaluator: Evaluator, genomes: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    result = evaluator.evaluate(genomes)
    return result.genomes, result.objectives, result.invalid_samples


def _evaluate_chunk(
    genomes: np.ndarray,
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    assert _WORKER_EVALUATOR is not None
    return _parts_of(_WORKER_EVALUATOR, genomes)


class ParallelEvaluator:
    """`Evaluator.evaluate` over `workers` processes (this one and workers - 1 forked helpers).

    Args:
        evaluator: the evaluator to copy into each worker (its cull function included).
        workers: number of processes, >= 1 (1 evaluates in this process).
        min_chunk: populations smaller than `workers * min_chunk` are evaluated in-process.
        task: what `run` applies to each chunk (a `Task`); its result for a gait must depend
            on that gait alone, so that chunking does not change it.
        cull: the culling function `cull` applies chunk by chunk (a genome's culled form
            depends on that genome alone), e.g. the GA's, which culls every batch it asks for.

    Use as a context manager, or call `close()`, to end the workers.

    Raises:
        ConfigError: workers < 1, or more than the machine's CPU count x 4.

    """

    def __init__(
        self,
        evaluator: Evaluator,
        workers: int = 2,
        min_chunk: int = 64,
        task: Task | None = None,
        cull: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        check_workers(workers)
        self.evaluator = evaluator
        self.workers = workers
        self.min_chunk = min_chunk
        self.task = task
        self._cull = cull
        self._pool: ProcessPoolExecutor | None = None
        if workers > 1:  # this process evaluates one chunk itself, workers - 1 forked helpers
            self._pool = ProcessPoolExecutor(
                max_workers=workers - 1,
                mp_context=multiprocessing.get_context("fork"),
                initializer=_init_worker,
                initargs=(evaluator, task, cull),
            )

    def evaluate(self, genomes: object) -> Evaluation:
        """Objective values of a population (P, 27), as `Evaluator.evaluate` would return."""
        g = validate_genomes(genomes)
        if self._pool is None or len(g) < self.workers * self.min_chunk:
            return self.evaluator.evaluate(g)
        parts = self._in_chunks(g, _evaluate_chunk, lambda chunk: _parts_of(self.evaluator, chunk))
        objectives = {key: np.concatenate([part[1][key] for part in parts]) for key in parts[0][1]}
        return Evaluation(
            objectives=objectives,
            genomes=np.concatenate([part[0] for part in parts]),
            soil_names=tuple(soil.name for soil in self.evaluator.soils),
            invalid_samples=np.concatenate([part[2] for part in parts], axis=1),
        )

    def run(self, genomes: np.ndarray) -> tuple[Any, ...]:
        """`task(evaluator, genomes)` on the whole population, computed chunk by chunk.

        Raises:
            ConfigError: no task was given.

        """
        if self.task is None:
            raise ConfigError("ParallelEvaluator.run needs the task given to the constructor")
        if self._pool is None or len(genomes) < self.workers * self.min_chunk:
            return self.task(self.evaluator, genomes)
        task = self.task
        return _join(self._in_chunks(genomes, _run_chunk, lambda c: task(self.evaluator, c)))

    def cull(self, genomes: np.ndarray) -> np.ndarray:
        """The culling function given to the constructor on the whole batch, chunk by chunk.

        Raises:
            ConfigError: no culling function was given.

        """
        if self._cull is None:
            raise ConfigError("ParallelEvaluator.cull needs the cull given to the constructor")
        if self._pool is None or len(genomes) < self.workers * self.min_chunk:
            return np.asarray(self._cull(genomes))
        cull = self._cull
        return np.concatenate(self._in_chunks(genomes, _cull_chunk, lambda c: np.asarray(cull(c))))

    def inverse_kinematics(self, targets_m: np.ndarray) -> tuple[np.ndarray, ...]:
        """The evaluator's `Robot.inverse_kinematics_batch` of (N, 3) targets, chunk by chunk.

        The same (q, ok, residual) bit for bit: each target is solved on its own (the damped
        least squares iterate per target, and stop per target).
        """
        solve = self.evaluator.robot.inverse_kinematics_batch
        targets = np.asarray(targets_m, dtype=float)
        if self._pool is None or targets.ndim != 2 or len(targets) < self.workers * self.min_chunk:
            return solve(targets)
        return _join(self._in_chunks(targets, _inverse_kinematics_chunk, solve))

    def _in_chunks(
        self, genomes: np.ndarray, remote: Callable[[np.ndarray], Any], local: Callable[[Any], Any]
    ) -> list[Any]:
        """The parts of one contiguous chunk per process, in order.

        The first chunk by `local` in this process, the others by `remote` on the workers at
        the same time.
        """
        assert self._pool is not None
        chunks = np.array_split(genomes, self.workers)
        futures = [self._pool.submit(remote, chunk) for chunk in chunks[1:]]
        return [local(chunks[0])] + [future.result() for future in futures]

    def close(self) -> None:
        """End the worker processes."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> ParallelEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
