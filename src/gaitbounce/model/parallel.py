"""Evaluate a population in chunks on several processes (one `Evaluator` per worker).

The evaluator runs on one core; `ParallelEvaluator` splits a population into one contiguous
chunk per worker and joins the objective values in order. The result equals `Evaluator.evaluate`
on the whole population bit for bit (each genome's value is computed from that genome alone, by
the same operations whatever the batch), so runs do not depend on the `workers` setting.
Workers are forked once and keep their copy of the evaluator; only the integer genomes and the
objective arrays cross process boundaries (no pickle of user data from disk).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.model.gait import validate_genomes

__all__ = ["ParallelEvaluator"]

_WORKER_EVALUATOR: Evaluator | None = None


def _init_worker(evaluator: Evaluator) -> None:
    global _WORKER_EVALUATOR
    _WORKER_EVALUATOR = evaluator


def _evaluate_chunk(
    genomes: np.ndarray,
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    assert _WORKER_EVALUATOR is not None
    result = _WORKER_EVALUATOR.evaluate(genomes)
    return result.genomes, result.objectives, result.invalid_samples


class ParallelEvaluator:
    """`Evaluator.evaluate` over `workers` processes (this one and workers - 1 forked helpers).

    Args:
        evaluator: the evaluator to copy into each worker (its cull function included).
        workers: number of processes, >= 1 (1 evaluates in this process).
        min_chunk: populations smaller than `workers * min_chunk` are evaluated in-process.

    Use as a context manager, or call `close()`, to end the workers.

    Raises:
        ConfigError: workers < 1, or more than the machine's CPU count x 4.

    """

    def __init__(self, evaluator: Evaluator, workers: int = 2, min_chunk: int = 64) -> None:
        limit = 4 * (os.cpu_count() or 1)
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= limit:
            raise ConfigError(f"workers must be an integer in [1, {limit}], got {workers!r}")
        self.evaluator = evaluator
        self.workers = workers
        self.min_chunk = min_chunk
        self._pool: ProcessPoolExecutor | None = None
        if workers > 1:  # this process evaluates one chunk itself, workers - 1 forked helpers
            self._pool = ProcessPoolExecutor(
                max_workers=workers - 1,
                mp_context=multiprocessing.get_context("fork"),
                initializer=_init_worker,
                initargs=(evaluator,),
            )

    def evaluate(self, genomes: object) -> Evaluation:
        """Objective values of a population (P, 27), as `Evaluator.evaluate` would return."""
        g = validate_genomes(genomes)
        if self._pool is None or len(g) < self.workers * self.min_chunk:
            return self.evaluator.evaluate(g)
        chunks = np.array_split(g, self.workers)
        futures = [self._pool.submit(_evaluate_chunk, chunk) for chunk in chunks[1:]]
        own = self.evaluator.evaluate(chunks[0])
        parts = [(own.genomes, own.objectives, own.invalid_samples)]
        parts += [future.result() for future in futures]
        objectives = {key: np.concatenate([part[1][key] for part in parts]) for key in parts[0][1]}
        return Evaluation(
            objectives=objectives,
            genomes=np.concatenate([part[0] for part in parts]),
            soil_names=tuple(soil.name for soil in self.evaluator.soils),
            invalid_samples=np.concatenate([part[2] for part in parts], axis=1),
        )

    def close(self) -> None:
        """End the worker processes."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> ParallelEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
