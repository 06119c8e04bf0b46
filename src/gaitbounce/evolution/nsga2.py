"""NSGA-II survival for the Pareto mode: non-dominated sorting, crowding distance, merit order.

All objectives are MINIMISED; NaN counts as +inf (`operators.clean_fitness`). The sort is the
efficient non-dominated sort (ENS; Zhang et al., IEEE TEVC 2015), compiled with numba; its ranks
are those of the textbook O(M N^2) sort (tests/test_ga.py compares the two).
"""

from __future__ import annotations

import numpy as np

from gaitbounce.errors import GaitbounceError
from gaitbounce.evolution.operators import clean_fitness
from gaitbounce.jit import njit

__all__ = ["crowding_distance", "non_dominated_sort", "nsga_positions"]


def non_dominated_sort(objectives: np.ndarray) -> np.ndarray:
    """Pareto rank of each point (0 = non-dominated front), all objectives MINIMISED (NSGA-II).

    a dominates b when a <= b in every objective and a < b in at least one. NaN counts as +inf.
    Efficient non-dominated sort (ENS; Zhang et al., IEEE TEVC 2015): in lexicographic order a
    point can only be dominated by points before it, so each point joins the first front that
    holds none of its dominators. Up to three objectives each front is a staircase searched in
    O(log N) (`_staircase_ranks`); more objectives search the fronts in turn (`_ens_ranks`).
    The ranks are those of the textbook O(M N^2) sort (tests/test_ga.py compares the two).

    Args:
        objectives: (N, M) values to minimise.

    Returns:
        (N,) int front index.

    """
    f = clean_fitness(objectives)
    if f.ndim != 2:
        raise GaitbounceError(f"objectives must be (N, M), got shape {f.shape}")
    if len(f) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(f[:, 0]).astype(np.int64)
    _sort_ties(np.ascontiguousarray(f), order)  # now lexicographic: ties by the next objectives
    if f.shape[1] <= 3:
        padded = np.zeros((len(f), 3))
        padded[:, : f.shape[1]] = f
        return _staircase_ranks(padded, order)
    return _ens_ranks(np.ascontiguousarray(f), order)


@njit(cache=True, nogil=True)
def _sort_ties(f, order):  # pragma: no cover - compiled
    """Make `order` (rows of f (N, M) sorted by column 0) lexicographic, in place.

    Insertion sort of each run of equal first values by the next columns: with `np.argsort`
    on the first column, `np.lexsort(f.T[::-1])` at the cost of one sort instead of M.
    """
    n, m = f.shape
    start = 0
    while start < n:
        stop = start + 1
        while stop < n and f[order[stop], 0] == f[order[start], 0]:
            stop += 1
        for i in range(start + 1, stop):
            moving = order[i]
            j = i
            while j > start:
                other = order[j - 1]
                later = False
                for col in range(1, m):
                    if f[other, col] != f[moving, col]:
                        later = f[other, col] > f[moving, col]
                        break
                if not later:
                    break
                order[j] = other
                j -= 1
            order[j] = moving
        start = stop


@njit(cache=True, nogil=True)
def _staircase_ranks(f, order):  # pragma: no cover - compiled
    """ENS-BS for M <= 3 objectives (f (N, 3), unused columns zero) in O(N log^2 N).

    A point p = (a, b, c) visited in lexicographic order is dominated by a front member q
    (q before p, so q_1 <= a) exactly when q_2 <= b, q_3 <= c and q != p. Each front therefore
    keeps only its staircase: the members minimal in (f_2, f_3), sorted by f_2 (f_3 strictly
    falling), each with the smallest f_1 among the members with its (f_2, f_3). The last step
    with f_2 <= b has the smallest f_3 of all members with f_2 <= b, which decides.
    """
    n = f.shape[0]
    rank = np.empty(n, dtype=np.int64)
    start = np.zeros(n, dtype=np.int64)  # front k's steps: pool[start[k] : start[k] + size[k]]
    size = np.zeros(n, dtype=np.int64)
    capacity = np.zeros(n, dtype=np.int64)
    pool = np.empty((3, max(4 * n, 64)))  # rows f_2, f_3, smallest f_1 of each step
    used = 0
    n_fronts = 0
    for i in range(n):
        p = order[i]
        a, b, c = f[p, 0], f[p, 1], f[p, 2]
        low, high = 0, n_fronts  # "dominated by front k" holds exactly for k < rank (see ENS-BS)
        while low < high:
            k = (low + high) // 2
            step = _last_step_at_or_below(pool[0], start[k], size[k], b)
            dominated = False
            if step >= 0:
                s2, s3 = pool[0, step], pool[1, step]
                dominated = s3 < c or (s3 == c and (s2 < b or pool[2, step] < a))
            if dominated:
                low = k + 1
            else:
                high = k
        k = low
        rank[p] = k
        if k == n_fronts:
            n_fronts += 1
        if size[k] == capacity[k]:  # move the front to a new block twice as large
            grown = max(8, 2 * capacity[k])
            if used + grown > pool.shape[1]:
                bigger = np.empty((3, max(2 * pool.shape[1], used + grown)))
                _move(pool, 0, bigger, 0, used)
                pool = bigger
            _move(pool, start[k], pool, used, size[k])
            start[k], capacity[k] = used, grown
            used += grown
        size[k] = _add_step(pool, start[k], size[k], a, b, c)
    return rank


@njit(cache=True, nogil=True)
def _move(source, first, target, at, count):  # pragma: no cover - compiled
    """target[:, at : at + count] = source[:, first : first + count] (overlap-safe), 3 rows."""
    for row in range(3):
        src, dst = source[row], target[row]
        if at <= first:
            for i in range(count):
                dst[at + i] = src[first + i]
        else:
            for i in range(count - 1, -1, -1):
                dst[at + i] = src[first + i]


@njit(cache=True, nogil=True)
def _last_step_at_or_below(f2, first, count, b):  # pragma: no cover - compiled
    """Index of the last step with f_2 <= b among f2[first : first + count], else -1."""
    low, high = first, first + count
    while low < high:
        mid = (low + high) // 2
        if f2[mid] <= b:
            low = mid + 1
        else:
            high = mid
    return low - 1 if low > first else -1


@njit(cache=True, nogil=True)
def _add_step(pool, first, count, a, b, c):  # pragma: no cover - compiled
    """Put (a, b, c), not dominated by the front, into its staircase; returns its new size.

    The new step goes where f_2 = b belongs; the steps from there on with f_3 >= c (a step with
    the same f_2 and a larger f_3 included) are dominated in (f_2, f_3) and dropped.
    """
    end = first + count
    step = _last_step_at_or_below(pool[0], first, count, b)
    if step >= 0 and pool[0, step] == b:
        if pool[1, step] == c:
            return count  # same (f_2, f_3) as a step with f_1 <= a: nothing changes
        at = step
    else:
        at = step + 1 if step >= 0 else first
    dropped = at
    while dropped < end and pool[1, dropped] >= c:
        dropped += 1
    _move(pool, dropped, pool, at + 1, end - dropped)  # the steps kept after the new one
    pool[0, at], pool[1, at], pool[2, at] = b, c, a
    return count + 1 - (dropped - at)


@njit(cache=True, nogil=True)
def _ens_ranks(f, order):  # pragma: no cover - compiled
    """Front of every point of f (N, M), visited in lexicographic `order` (ENS-SS)."""
    n, m = f.shape
    rank = np.empty(n, dtype=np.int64)
    last = np.full(n, -1, dtype=np.int64)  # last point added to front k
    before = np.full(n, -1, dtype=np.int64)  # the point added to the same front before it
    n_fronts = 0
    for i in range(n):
        p = order[i]
        k = 0
        while k < n_fronts:
            dominated = False
            q = last[k]
            while q >= 0 and not dominated:  # newest members first: the likeliest dominators
                no_worse = True
                better = False
                for j in range(m):
                    if f[q, j] > f[p, j]:
                        no_worse = False
                        break
                    if f[q, j] < f[p, j]:
                        better = True
                dominated = no_worse and better
                q = before[q]
            if not dominated:
                break
            k += 1
        if k == n_fronts:
            n_fronts += 1
        rank[p] = k
        before[p] = last[k]
        last[k] = p
    return rank


def crowding_distance(objectives: np.ndarray, rank: np.ndarray) -> np.ndarray:
    """NSGA-II crowding distance within each front (boundary points get +inf).

    For each objective, a point's distance grows by (f_next - f_prev) / (f_max - f_min) of its
    neighbours in the front sorted by that objective. Fronts of <= 2 points are all boundary.

    Args:
        objectives: (N, M) values to minimise.
        rank: (N,) front index from `non_dominated_sort`.

    Returns:
        (N,) float, larger is less crowded.

    """
    f = clean_fitness(objectives)
    finite = np.isfinite(f)
    worst = f[finite].max() + 1.0 if finite.any() else 0.0  # every value +inf: all alike
    f = np.where(finite, f, worst)
    rank = np.asarray(rank, dtype=np.int64)
    if len(rank) and rank.min() < 0:  # any integer labels: renumber them 0, 1, ...
        rank = np.unique(rank, return_inverse=True)[1].astype(np.int64)
    by_value = np.empty((f.shape[1], len(f)), dtype=np.int64)
    for j, column in enumerate(f.T):
        by_value[j] = _stable_argsort(column)
    return _crowding(np.ascontiguousarray(f), rank, by_value)


def _stable_argsort(values: np.ndarray) -> np.ndarray:
    """`np.argsort(values, kind="stable")` for NaN-free values: quicksort, then ties by index."""
    order = np.argsort(values).astype(np.int64)
    keyed = np.empty((len(values), 2))
    keyed[:, 0] = values
    keyed[:, 1] = np.arange(len(values))
    _sort_ties(keyed, order)
    return order


@njit(cache=True, nogil=True)
def _crowding(f, rank, by_value):  # pragma: no cover - compiled
    """`crowding_distance` of the finite f (N, M); by_value[j] sorts f[:, j] stably.

    Taking the points of each front in the order of by_value[j] sorts the front by objective j,
    ties by index, without a sort per front.
    """
    n, m = f.shape
    dist = np.zeros(n)
    grouped, bounds = _fronts(rank)
    for front in range(len(bounds) - 1):
        if bounds[front + 1] - bounds[front] <= 2:
            for i in range(bounds[front], bounds[front + 1]):
                dist[grouped[i]] = np.inf
    for j in range(m):
        order = _bucket_by_front(by_value[j], rank, bounds)
        for front in range(len(bounds) - 1):
            first, last = bounds[front], bounds[front + 1] - 1
            if last - first < 2:
                continue
            span = f[order[last], j] - f[order[first], j]
            dist[order[first]] = np.inf
            dist[order[last]] = np.inf
            if span > 0:
                for i in range(first + 1, last):
                    dist[order[i]] += (f[order[i + 1], j] - f[order[i - 1], j]) / span
    return dist


@njit(cache=True, nogil=True)
def _bucket_by_front(order, rank, bounds):  # pragma: no cover - compiled
    """The points of `order` grouped by front (front k at [bounds[k], bounds[k+1])), in order."""
    fill = bounds[:-1].copy()
    out = np.empty(len(order), dtype=np.int64)
    for i in order:
        out[fill[rank[i]]] = i
        fill[rank[i]] += 1
    return out


@njit(cache=True, nogil=True)
def _fronts(rank):  # pragma: no cover - compiled
    """(indices grouped by front, each front in index order; front k = [bounds[k], bounds[k+1]))."""
    n_fronts = rank.max() + 1 if len(rank) else 0
    bounds = np.zeros(n_fronts + 1, dtype=np.int64)
    for r in rank:
        bounds[r + 1] += 1
    for k in range(n_fronts):
        bounds[k + 1] += bounds[k]
    return _bucket_by_front(np.arange(len(rank)), rank, bounds), bounds


@njit(cache=True, nogil=True)
def _merit_positions(rank, by_crowding):  # pragma: no cover - compiled
    """Position of each point ordered by rank, then crowding (by_crowding: larger first)."""
    _, bounds = _fronts(rank)
    order = _bucket_by_front(by_crowding, rank, bounds)
    positions = np.empty(len(rank), dtype=np.int64)
    for i in range(len(order)):
        positions[order[i]] = i
    return positions


def nsga_positions(
    objectives: np.ndarray, rank: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """NSGA-II merit order of points (N, M) to minimise: by rank, then by crowding (larger first).

    Args:
        objectives: (N, M) values to minimise.
        rank: the points' `non_dominated_sort` ranks when already known.

    Returns:
        (merit positions (N,) int, 0 = best; rank (N,); crowding distance (N,)).

    """
    rank = non_dominated_sort(objectives) if rank is None else rank
    crowd = crowding_distance(objectives, rank)
    by_crowding = _stable_argsort(-crowd)  # ties by index
    return _merit_positions(np.asarray(rank, dtype=np.int64), by_crowding), rank, crowd
