"""The model's loops compiled by numba, or run as plain Python when a command scores one gait.

Every loop of the package (`model.kernel`, `collision.bound`, `sensing.trial_kernel`, ...) is
written for numba's nopython mode and decorated with `njit` from here. By default that is
numba's `njit` (`cache=True`: the first call in a fresh install compiles and stores the machine
code, later processes load it). A command that scores a single gait spends longer importing
numba and loading its machine code (about 0.5 s warm, seconds on the first run) than the loops
take as Python, so the console script calls `interpret()` for those commands before anything is
imported: `njit` then returns each function unchanged and numba is never imported.

Both ways compute the same numbers with the same IEEE operations in the same order (numba adds
no fast-math flag except on `sensing.trial_kernel`'s distance sums, which only the
classification objective uses, and which no one-gait command runs); tests/test_jit.py holds a
batch of gaits evaluated both ways, and the commands' output, to identical bits. Two things make
that hold: Python's `math` raises where numba's libm calls return -inf or inf (log(0), exp
overflow), so the loops guard those cases themselves (`model.kernel.exp_or_inf`); and numba
must not vectorise `math` functions with Intel's SVML (it does when the `icc_rt` package is
installed, which this package does not ask for): that would change the compiled loops' last
bits, and the test would say so.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["interpret", "interpreted", "njit"]

_state = {"interpret": False, "compiled": False}


def njit(*args: Any, **options: Any) -> Any:
    """`numba.njit`, or (after `interpret()`) a decorator returning the function itself.

    Used as `@njit` or `@njit(cache=True, ...)`, as numba's.
    """
    if _state["interpret"]:
        if len(args) == 1 and callable(args[0]) and not options:
            return args[0]
        return _identity
    _state["compiled"] = True
    from numba import njit as numba_njit

    return numba_njit(*args, **options)


def _identity(function: Callable[..., Any]) -> Callable[..., Any]:
    return function


def interpret() -> bool:
    """Run every loop defined from now on as Python; True if it takes effect.

    It does not when a loop was already compiled in this process (the modules are imported
    once): the process keeps numba, which computes the same values.
    """
    if not _state["compiled"]:
        _state["interpret"] = True
    return _state["interpret"]


def interpreted() -> bool:
    """True when the loops run as Python (`interpret()` took effect)."""
    return _state["interpret"]
