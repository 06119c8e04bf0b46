"""Exact hypervolume of a set of points to minimise, for 2 or 3 objectives.

The hypervolume of points F (n, M) with respect to a reference point r (M,) is the volume of the
region dominated by F and bounded by r: the union of the boxes [f, r] over the points with
f < r in every coordinate (the others add nothing). Larger is better; it grows as a front
advances and spreads (pymoo's `pymoo.indicators.hv.HV(ref_point=r)(F)` computes the same).
2-D: the staircase of the sorted non-dominated points; 3-D: the 2-D areas of slabs swept along
the third coordinate, O(n^2 log n). Deterministic (same points, same float).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gaitbounce.errors import ConfigError

__all__ = ["hypervolume"]


def _area(points: np.ndarray, reference: np.ndarray) -> float:
    """2-D hypervolume of points all strictly better than `reference`."""
    order = np.lexsort((points[:, 1], points[:, 0]))  # by f1, ties by f2
    area, best_f2 = 0.0, float(reference[1])
    for f1, f2 in points[order]:
        if f2 < best_f2:  # not dominated by a point of smaller f1
            area += (float(reference[0]) - float(f1)) * (best_f2 - float(f2))
            best_f2 = float(f2)
    return area


def hypervolume(points: object, reference: Sequence[float]) -> float:
    """Hypervolume of `points` (n, M), M = 2 or 3, all minimised, bounded by `reference` (M,).

    Returns 0.0 when no point is better than the reference in every coordinate.

    Raises:
        ConfigError: not (n, 2) or (n, 3) finite values, or a reference of another length.

    """
    f = np.asarray(points, dtype=float)
    r = np.asarray(reference, dtype=float)
    if f.ndim != 2 or f.shape[1] not in (2, 3) or r.shape != (f.shape[1],):
        raise ConfigError(
            f"hypervolume needs (n, 2) or (n, 3) points and a reference of the same length; got "
            f"{f.shape} and {r.shape}"
        )
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(r))):
        raise ConfigError("hypervolume needs finite points and reference")
    f = f[np.all(f < r, axis=1)]
    if len(f) == 0:
        return 0.0
    if f.shape[1] == 2:
        return _area(f, r)
    f = f[np.argsort(f[:, 2], kind="stable")]
    volume = 0.0
    for i in range(len(f)):  # slab from the i-th point's f3 to the next one's (or the reference)
        top = f[i + 1, 2] if i + 1 < len(f) else r[2]
        if top > f[i, 2]:
            volume += _area(f[: i + 1, :2], r[:2]) * float(top - f[i, 2])
    return volume
