"""One BLAS thread for the linear algebra whose bits decide a result.

OpenBLAS splits a matrix product among its threads differently for different thread counts,
so the last bits of a covariance, a solve or a discriminant change with OPENBLAS_NUM_THREADS
(found: the classification objective of one gait differed in its 16th digit between 1 and 2
threads, and a GA run's history.csv from its fifth generation on). Same seed, same inputs,
same bits needs one fixed count; one thread costs nothing measurable on the (N, 128) matrices
here. `one_blas_thread` pins it inside the block, restoring the count after.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import wraps
from typing import Any, TypeVar

__all__ = ["deterministic_blas", "one_blas_thread"]

F = TypeVar("F", bound=Callable[..., Any])


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with every BLAS library limited to one thread (threadpoolctl)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def deterministic_blas(function: F) -> F:
    """Decorator: `function` runs inside `one_blas_thread`."""

    @wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with one_blas_thread():
            return function(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
