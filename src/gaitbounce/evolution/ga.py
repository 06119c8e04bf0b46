"""A numpy genetic algorithm on the integer gait genome (the paper's section IV), ask/tell style.

The pieces are separate, as in pymoo and DEAP, but vectorised and free of global state:

- **operators** (pure functions of arrays and one `numpy.random.Generator`): tournament and
  fitness-proportional parent selection, crossover that cuts only at via boundaries (one-point,
  two-point, uniform over the 9 blocks start + 8 deltas), integer mutation of the deltas (small
  steps, and a via switched on or off: "effectively increasing or decreasing the number of
  vias"), and `StartMutation`, which moves the start fingertip inside the contact region;
- **NSGA-II** survival (`non_dominated_sort`, `crowding_distance`) for the Pareto mode;
- **`GeneticAlgorithm`**: `ask()` returns genomes to evaluate (already culled, so culling runs
  before fitness), `tell(fitness)` takes their values to MINIMISE; elitism in the scalar mode,
  (mu + lambda) survival by rank and crowding in the Pareto mode;
- **`Termination`** (generations, evaluations, stall) and **`minimize`**, the loop with a
  per-generation callback hook.

All randomness comes from the one Generator handed in; `GeneticAlgorithm.state()` returns plain
arrays and JSON data (including `bit_generator.state`), so a checkpoint restored with
`GeneticAlgorithm.from_state` continues bit-identically. No pickle anywhere.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from gaitbounce.errors import ConfigError, GaitbounceError
from gaitbounce.model.gait import (
    DELTA_RANGE_DEG,
    GENOME_LENGTH,
    N_VIAS,
    START_REGION_M,
    joint_limits_deg,
    validate_genomes,
)
from gaitbounce.settings import from_mapping as table_to_settings

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = [
    "BLOCKS",
    "CROSSOVERS",
    "SELECTIONS",
    "GASettings",
    "GeneticAlgorithm",
    "Result",
    "StartMutation",
    "Termination",
    "crossover",
    "crowding_distance",
    "minimize",
    "mutate_deltas",
    "non_dominated_sort",
    "one_point_crossover",
    "proportional_select",
    "rank_positions",
    "tournament_select",
    "two_point_crossover",
    "uniform_crossover",
]

BLOCKS = N_VIAS + 1
"""Blocks of 3 genes: the start, then the 8 deltas. Crossover cuts only between blocks."""

SELECTIONS = ("tournament", "proportional")
CROSSOVERS = ("one_point", "two_point", "uniform")


# ------------------------------------------------------------------------------ settings
@dataclass(frozen=True)
class GASettings:
    """Settings of the genetic algorithm.

    Attributes:
        population: individuals per generation, 4..100000.
        elite: best individuals copied unchanged into the next generation (scalar mode only;
            NSGA-II keeps the best by rank and crowding), 0..population-2.
        selection: parent selection, "tournament" or "proportional" (fitness-proportional,
            roulette wheel, as the paper describes; scalar mode only).
        tournament_size: contestants per tournament, 2..population.
        crossover: "one_point", "two_point" or "uniform", all at via boundaries.
        crossover_rate: probability that a pair of parents is recombined, [0, 1].
        gene_mutation_rate: probability per delta gene of a defined via of a small step, [0, 1].
        mutation_step_deg: largest small step, deg, 1..30 (a step is +-1..this, never 0).
        via_toggle_rate: probability per via of switching it on (a fresh delta uniform in
            [-15, 15] deg) or off (set to (0, 0, 0)), [0, 1].
        max_delta_deg: mutated deltas are clipped to [-max, max] deg, 1..180.
        start_mutation_rate: probability per genome of moving its start, [0, 1].
        start_step_deg: largest joint step of a start move, deg, 1..30 (see `StartMutation`).
        lamarckian: write the culled (and clipped) genomes back into the population (the
            paper's "culling those vias"); False keeps the genomes as bred (Baldwinian).

    Raises:
        ConfigError: a value of the wrong type or outside its range (the message names it).

    """

    population: int = 40
    elite: int = 2
    selection: str = "tournament"
    tournament_size: int = 3
    crossover: str = "two_point"
    crossover_rate: float = 0.9
    gene_mutation_rate: float = 0.15
    mutation_step_deg: int = 4
    via_toggle_rate: float = 0.04
    max_delta_deg: int = 30
    start_mutation_rate: float = 0.2
    start_step_deg: int = 3
    lamarckian: bool = True

    def __post_init__(self) -> None:
        ints = {
            "population": (4, 100000),
            "elite": (0, max(self.population - 2, 0) if isinstance(self.population, int) else 0),
            "tournament_size": (2, self.population if isinstance(self.population, int) else 2),
            "mutation_step_deg": (1, 30),
            "max_delta_deg": (1, 180),
            "start_step_deg": (1, 30),
        }
        for name, (low, high) in ints.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ConfigError(f"ga.{name} must be an integer, got {value!r}")
            if not low <= value <= high:
                raise ConfigError(f"ga.{name} = {value} is out of range; allowed [{low}, {high}]")
            object.__setattr__(self, name, int(value))
        rates = ("crossover_rate", "gene_mutation_rate", "via_toggle_rate", "start_mutation_rate")
        for name in rates:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"ga.{name} must be a number, got {value!r}")
            value = float(value)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"ga.{name} = {value!r} is out of range; allowed [0, 1]")
            object.__setattr__(self, name, value)
        for name, allowed in (("selection", SELECTIONS), ("crossover", CROSSOVERS)):
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"ga.{name} must be one of {list(allowed)}, got {getattr(self, name)!r}"
                )
        if not isinstance(self.lamarckian, bool):
            raise ConfigError(f"ga.lamarckian must be true or false, got {self.lamarckian!r}")

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]) -> GASettings:
        """Build settings from a mapping (e.g. a TOML table), rejecting unknown keys.

        Raises:
            ConfigError: not a mapping, an unknown key (the valid ones are listed) or a bad value.

        """
        return table_to_settings(cls, values, "ga")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every setting (JSON-ready)."""
        return asdict(self)


# ------------------------------------------------------------------------------ selection
def _clean(fitness: np.ndarray) -> np.ndarray:
    """Fitness as float with NaN (and -inf from a broken model) treated as the worst value."""
    f = np.asarray(fitness, dtype=float)
    return np.where(np.isnan(f), np.inf, f)


def rank_positions(fitness: np.ndarray) -> np.ndarray:
    """Position of each individual when sorted by fitness (0 = best = lowest); ties by index."""
    order = np.argsort(_clean(fitness), kind="stable")
    pos = np.empty(len(order), dtype=np.int64)
    pos[order] = np.arange(len(order))
    return pos


def tournament_select(
    positions: np.ndarray, count: int, size: int, rng: np.random.Generator
) -> np.ndarray:
    """Tournament selection: each winner is the best of `size` contestants drawn with replacement.

    Args:
        positions: (P,) int merit positions, lower is better (e.g. `rank_positions(fitness)`,
            or NSGA-II's order by rank then crowding).
        count: number of parents to pick.
        size: contestants per tournament, >= 1.
        rng: the run's generator.

    Returns:
        (count,) indices into the population.

    """
    pos = np.asarray(positions)
    contestants = rng.integers(0, len(pos), size=(count, size))
    best = np.argmin(pos[contestants], axis=1)
    return contestants[np.arange(count), best]


def proportional_select(fitness: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Fitness-proportional (roulette-wheel) selection for a fitness to MINIMISE.

    Each individual's wheel share is w_i = f_max - f_i (the worst gets none); when all
    fitnesses are equal (or none is finite) the wheel is uniform.

    Args:
        fitness: (P,) values to minimise; NaN and +inf count as the worst.
        count: number of parents to pick.
        rng: the run's generator.

    Returns:
        (count,) indices into the population.

    """
    f = _clean(fitness)
    finite = np.isfinite(f)
    weights = np.zeros(len(f))
    if finite.any():
        weights[finite] = f[finite].max() - f[finite]
    total = weights.sum()
    p = weights / total if total > 0 else np.full(len(f), 1.0 / len(f))
    return rng.choice(len(f), size=count, p=p)


def _any_joint(values: np.ndarray) -> np.ndarray:
    """(..., 3) -> (...) bool: some of the three joint values is non-zero.

    Column by column: numpy reduces a short last axis several times slower.
    """
    return (values[..., 0] != 0) | (values[..., 1] != 0) | (values[..., 2] != 0)


def _all_joints(mask: np.ndarray) -> np.ndarray:
    """(..., 3) bool -> (...) bool: all three are True (column by column, as `_any_joint`)."""
    return mask[..., 0] & mask[..., 1] & mask[..., 2]


# ------------------------------------------------------------------------------ crossover
def _swap(a: np.ndarray, b: np.ndarray, take_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Children of parents a, b (N, 27): child 1 takes b's blocks where take_b (N, 9), else a's."""
    a = np.ascontiguousarray(a, dtype=np.int64)
    b = np.ascontiguousarray(b, dtype=np.int64)
    c1, c2 = np.empty_like(a), np.empty_like(b)
    _swap_blocks(a, b, np.ascontiguousarray(take_b, dtype=np.bool_), c1, c2)
    return c1, c2


@njit(cache=True, nogil=True)
def _swap_blocks(a, b, take_b, c1, c2):  # pragma: no cover - compiled
    for i in range(a.shape[0]):
        for block in range(take_b.shape[1]):
            swap = take_b[i, block]
            for k in range(3 * block, 3 * block + 3):
                c1[i, k] = b[i, k] if swap else a[i, k]
                c2[i, k] = a[i, k] if swap else b[i, k]


def one_point_crossover(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One cut at a via boundary: child 1 = a's blocks [0, k) + b's blocks [k, 9), k in 1..8.

    Args:
        a: (N, 27) first parents' genomes.
        b: (N, 27) second parents' genomes.
        rng: the run's generator.

    Returns:
        Two (N, 27) children (the second is the complement).

    """
    cut = rng.integers(1, BLOCKS, size=len(a))
    return _swap(a, b, np.arange(BLOCKS)[None, :] >= cut[:, None])


def two_point_crossover(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Two distinct cuts k1 < k2 at via boundaries (1..8); the blocks [k1, k2) are exchanged.

    Args:
        a: (N, 27) first parents' genomes.
        b: (N, 27) second parents' genomes.
        rng: the run's generator.

    Returns:
        Two (N, 27) children.

    """
    n = len(a)
    first = rng.integers(1, BLOCKS, size=n)
    # A second, different cut: offset by 1..7 modulo the 8 interior boundaries.
    second = (first - 1 + rng.integers(1, BLOCKS - 1, size=n)) % (BLOCKS - 1) + 1
    lo, hi = np.minimum(first, second), np.maximum(first, second)
    k = np.arange(BLOCKS)[None, :]
    return _swap(a, b, (k >= lo[:, None]) & (k < hi[:, None]))


def uniform_crossover(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Each of the 9 blocks (start, 8 deltas) comes from either parent with probability 1/2.

    Args:
        a: (N, 27) first parents' genomes.
        b: (N, 27) second parents' genomes.
        rng: the run's generator.

    Returns:
        Two (N, 27) complementary children.

    """
    return _swap(a, b, rng.random((len(a), BLOCKS)) < 0.5)


_CROSSOVER_FUNCTIONS = {
    "one_point": one_point_crossover,
    "two_point": two_point_crossover,
    "uniform": uniform_crossover,
}


def crossover(
    a: np.ndarray, b: np.ndarray, kind: str, rate: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Recombine each pair (a_i, b_i) with probability `rate`; other pairs are copied.

    Raises:
        ConfigError: unknown kind.

    """
    if kind not in _CROSSOVER_FUNCTIONS:
        raise ConfigError(f"unknown crossover {kind!r}; valid: {list(_CROSSOVER_FUNCTIONS)}")
    c1, c2 = _CROSSOVER_FUNCTIONS[kind](a, b, rng)
    keep = (rng.random(len(a)) >= rate)[:, None]
    return np.where(keep, a, c1), np.where(keep, b, c2)


# ------------------------------------------------------------------------------ mutation
def mutate_deltas(
    genomes: np.ndarray,
    rng: np.random.Generator,
    gene_rate: float,
    step_deg: int,
    toggle_rate: float,
    max_delta_deg: int = 30,
    new_range_deg: int = DELTA_RANGE_DEG,
) -> np.ndarray:
    """Integer mutation of the 8 deltas: small steps on defined vias, vias switched on or off.

    1. Each delta gene of a defined (non-zero) via moves, with probability `gene_rate`, by an
       integer step uniform in +-[1, step_deg] deg; the result is clipped to +-max_delta_deg.
    2. Each via is toggled with probability `toggle_rate`: a defined via becomes (0, 0, 0) (one
       via fewer), an undefined one gets a fresh delta uniform in [-new_range_deg, new_range_deg]
       per joint, redrawn until non-zero (one via more), as at initialisation.

    The start (genes 0..2) is left alone (see `StartMutation`).

    Args:
        genomes: (N, 27) int genomes, deg.
        rng: the run's generator.
        gene_rate: per-gene step probability, [0, 1].
        step_deg: largest step, deg, >= 1.
        toggle_rate: per-via toggle probability, [0, 1].
        max_delta_deg: bound of a stepped delta, deg.
        new_range_deg: range of a newly defined via's deltas, deg.

    Returns:
        (N, 27) int64 mutated copy.

    """
    g = validate_genomes(genomes).copy()
    _mutate_in_place(g, rng, gene_rate, step_deg, toggle_rate, max_delta_deg, new_range_deg)
    return g


def _mutate_in_place(
    g: np.ndarray,
    rng: np.random.Generator,
    gene_rate: float,
    step_deg: int,
    toggle_rate: float,
    max_delta_deg: int,
    new_range_deg: int,
) -> None:
    """`mutate_deltas` on a valid, C-contiguous (N, 27) int64 array that it may overwrite."""
    n = len(g)
    shape = (n, N_VIAS, 3)
    defined = _defined_vias(g)
    magnitude = rng.integers(1, step_deg + 1, size=shape)
    sign = rng.integers(0, 2, size=shape)
    u_gene = rng.random(shape)
    toggle = rng.random((n, N_VIAS)) < toggle_rate
    fresh = rng.integers(-new_range_deg, new_range_deg + 1, size=shape)
    switch_on = toggle & ~defined
    still_zero = switch_on & ~_any_joint(fresh)
    while still_zero.any():
        fresh[still_zero] = rng.integers(
            -new_range_deg, new_range_deg + 1, size=(int(still_zero.sum()), 3)
        )
        still_zero = switch_on & ~_any_joint(fresh)
    _apply_mutation(g, defined, magnitude, sign, u_gene, gene_rate, toggle, fresh, max_delta_deg)


@njit(cache=True, nogil=True)
def _defined_vias(g):  # pragma: no cover - compiled
    """(N, 8) bool: via k's delta (genes 3 + 3k .. 5 + 3k) is not (0, 0, 0)."""
    n = g.shape[0]
    out = np.empty((n, N_VIAS), dtype=np.bool_)
    for i in range(n):
        for v in range(N_VIAS):
            k = 3 + 3 * v
            out[i, v] = g[i, k] != 0 or g[i, k + 1] != 0 or g[i, k + 2] != 0
    return out


@njit(cache=True, nogil=True)
def _apply_mutation(
    g, defined, magnitude, sign, u_gene, gene_rate, toggle, fresh, max_delta
):  # pragma: no cover - compiled
    """`mutate_deltas` in place on the deltas of g (N, 27) from its random draws (N, 8, 3)."""
    for i in range(g.shape[0]):
        for v in range(N_VIAS):
            for j in range(3):
                value = g[i, 3 + 3 * v + j]
                if defined[i, v] and u_gene[i, v, j] < gene_rate:
                    value += magnitude[i, v, j] * (2 * sign[i, v, j] - 1)
                value = min(max(value, -max_delta), max_delta)
                if toggle[i, v]:
                    value = fresh[i, v, j] if not defined[i, v] else 0
                g[i, 3 + 3 * v + j] = value


class StartMutation:
    """Move the start pose by small joint steps, keeping the fingertip in the contact region.

    Each start gets `tries` candidates: every joint moves by an integer step uniform in
    +-[0, step_deg] deg (not all zero). A candidate is valid under the checks `random_genomes`
    applies to a start: joint angles within the limits, fingertip on the ground (z < -r) and
    inside the start box `gaitbounce.model.gait.START_REGION_M` (widened by `margin_m` for the whole-
    degree rounding, which moves the tip by up to ~2 mm), and `pose_is_free`. The first valid
    candidate replaces the start; with none valid the start is unchanged. Forward kinematics
    only (no IK), so the move is cheap and exactly reproducible.

    Args:
        robot: the robot (kinematics, ground height, joint limits).
        step_deg: largest joint step, deg, >= 1.
        pose_is_free: optional `q (N, 3) rad -> (N,) bool`, True where collision-free.
        region_m: the start box ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)), m.
        margin_m: widening of the box, m.
        tries: candidates per start.

    """

    def __init__(
        self,
        robot: Robot,
        step_deg: int = 3,
        pose_is_free: Callable[[np.ndarray], np.ndarray] | None = None,
        region_m: tuple[tuple[float, float], ...] = START_REGION_M,
        margin_m: float = 0.0025,
        tries: int = 4,
    ) -> None:
        self.robot = robot
        self.step_deg = int(step_deg)
        self.pose_is_free = pose_is_free
        box = np.asarray(region_m, dtype=float)
        self.box_lo, self.box_hi = box[:, 0] - margin_m, box[:, 1] + margin_m
        self.tries = int(tries)
        self.lower, self.upper = joint_limits_deg(robot)

    def valid(self, starts_deg: np.ndarray) -> np.ndarray:
        """(N,) bool: the start poses (N, 3) int deg pass the contact-region checks."""
        q = np.asarray(starts_deg, dtype=np.int64).reshape(-1, 3)
        ok = _all_joints((q >= self.lower) & (q <= self.upper))
        q_rad = np.radians(q.astype(float))
        tip = self.robot.fingertip_position(q_rad)
        ok &= self.robot.in_contact(tip)
        ok &= _all_joints((tip >= self.box_lo) & (tip <= self.box_hi))
        if self.pose_is_free is not None and ok.any():
            idx = np.flatnonzero(ok)
            ok[idx[~np.asarray(self.pose_is_free(q_rad[idx]), dtype=bool)]] = False
        return ok

    def __call__(self, starts_deg: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return moved starts, (N, 3) int deg (unchanged rows where no candidate was valid)."""
        old = np.asarray(starts_deg, dtype=np.int64).reshape(-1, 3)
        n = len(old)
        step = rng.integers(-self.step_deg, self.step_deg + 1, size=(self.tries, n, 3))
        zero = ~_any_joint(step)
        step[zero, rng.integers(0, 3, size=int(zero.sum()))] = 1
        cand = old[None] + step
        # The first candidates of all starts, then the others of the starts still open (few:
        # most first candidates are valid), each batch checked at once.
        out = old.copy()
        first = self.valid(cand[0])
        out[first] = cand[0, first]
        rest = np.flatnonzero(~first)
        if self.tries > 1 and len(rest):
            later = cand[1:, rest]  # (tries - 1, R, 3)
            ok = self.valid(later.reshape(-1, 3)).reshape(len(later), len(rest))
            found = ok.any(axis=0)
            pick = np.argmax(ok, axis=0)
            out[rest[found]] = later[pick[found], np.flatnonzero(found)]
        return out


# ------------------------------------------------------------------------------ NSGA-II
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
    f = _clean(objectives)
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
    f = _clean(objectives)
    f = np.where(np.isfinite(f), f, np.nanmax(np.where(np.isfinite(f), f, np.nan)) + 1.0)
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


def _nsga_positions(
    objectives: np.ndarray, rank: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(merit positions by rank then -crowding, rank, crowding); `rank` when already known."""
    rank = non_dominated_sort(objectives) if rank is None else rank
    crowd = crowding_distance(objectives, rank)
    by_crowding = _stable_argsort(-crowd)  # ties by index
    return _merit_positions(np.asarray(rank, dtype=np.int64), by_crowding), rank, crowd


# ------------------------------------------------------------------------------ algorithm
class GeneticAlgorithm:
    """The ask/tell GA: scalar (elitist generational) or Pareto (NSGA-II) on (P, 27) genomes.

    Scalar mode (`n_objectives == 1`): each generation breeds population - elite children
    (selection, via-boundary crossover, delta and start mutation) and keeps the `elite` best of
    the previous generation unchanged. Pareto mode (`n_objectives >= 2`): population children
    from tournaments (`tournament_size` contestants) on (rank, crowding); parents and children
    compete and the best `population` by non-dominated rank, then crowding distance, survive.

    Args:
        settings: `GASettings`.
        rng: the run's one generator (all randomness is drawn from it).
        initialize: `(count, rng) -> (count, 27)` initial genomes (e.g. `random_genomes`).
        mutate_start: optional `(starts (N, 3) deg, rng) -> (N, 3)` (e.g. `StartMutation`).
        cull: optional `genomes -> genomes` applied to every batch `ask` returns, so culling
            runs before fitness (e.g. `gaitbounce.collision.cull.make_culler`).
        n_objectives: 1 for a scalar fitness, >= 2 for NSGA-II.

    Raises:
        ConfigError: bad settings, or proportional selection in the Pareto mode.

    """

    def __init__(
        self,
        settings: GASettings,
        rng: np.random.Generator,
        initialize: Callable[[int, np.random.Generator], np.ndarray],
        mutate_start: Callable[[np.ndarray, np.random.Generator], np.ndarray] | None = None,
        cull: Callable[[np.ndarray], np.ndarray] | None = None,
        n_objectives: int = 1,
    ) -> None:
        if not isinstance(settings, GASettings):
            raise ConfigError(f"settings must be GASettings, got {type(settings).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("rng must be a numpy.random.Generator")
        if not isinstance(n_objectives, int) or n_objectives < 1:
            raise ConfigError(f"n_objectives must be an integer >= 1, got {n_objectives!r}")
        if n_objectives > 1 and settings.selection != "tournament":
            raise ConfigError("the Pareto mode (NSGA-II) needs ga.selection = 'tournament'")
        self.settings = settings
        self.rng = rng
        self.initialize = initialize
        self.mutate_start = mutate_start
        self.cull = cull
        self.n_objectives = n_objectives
        self.population: np.ndarray | None = None
        self.fitness: np.ndarray | None = None
        self.info: dict[str, np.ndarray] = {}
        self.generation = -1
        self.evaluations = 0
        self.stall = 0
        self._best_key: np.ndarray | None = None
        self._pending: np.ndarray | None = None
        self._rank: np.ndarray | None = None  # Pareto ranks of `fitness` from the last `tell`

    # ------------------------------------------------------------ properties
    @property
    def pareto(self) -> bool:
        """True in the NSGA-II (multi-objective) mode."""
        return self.n_objectives > 1

    def _fitness_2d(self, fitness: object, count: int) -> np.ndarray:
        f = np.asarray(fitness, dtype=float)
        if f.ndim == 1 and self.n_objectives == 1:
            f = f[:, None]
        if f.shape != (count, self.n_objectives):
            raise GaitbounceError(
                f"tell expects fitness of shape ({count},"
                f"{'' if self.n_objectives == 1 else f' {self.n_objectives}'}) for the "
                f"{count} genomes of the last ask, got {np.shape(fitness)}"
            )
        return f

    # ------------------------------------------------------------ breeding
    def _breed(self, count: int) -> np.ndarray:
        s = self.settings
        rng = self.rng
        pop, fit = self.population, self.fitness
        assert pop is not None and fit is not None
        n_pairs = (count + 1) // 2
        if self.pareto:
            positions = self._survivor_positions()
            idx = tournament_select(positions, 2 * n_pairs, s.tournament_size, rng)
        elif s.selection == "tournament":
            idx = tournament_select(rank_positions(fit[:, 0]), 2 * n_pairs, s.tournament_size, rng)
        else:
            idx = proportional_select(fit[:, 0], 2 * n_pairs, rng)
        a, b = pop[idx[:n_pairs]], pop[idx[n_pairs:]]
        c1, c2 = crossover(a, b, s.crossover, s.crossover_rate, rng)
        children = np.concatenate([c1, c2])[:count]
        _mutate_in_place(  # children: a fresh array of valid genomes
            children,
            rng,
            s.gene_mutation_rate,
            s.mutation_step_deg,
            s.via_toggle_rate,
            s.max_delta_deg,
            DELTA_RANGE_DEG,
        )
        if self.mutate_start is not None:
            moving = rng.random(count) < s.start_mutation_rate
            if moving.any():
                children[moving, :3] = self.mutate_start(children[moving, :3], rng)
        return children

    def _survivor_positions(self) -> np.ndarray:
        """NSGA-II merit positions of the population, with the ranks `tell` found.

        The survivors are whole fronts plus part of the last one, so every dominator of a
        survivor survives: their ranks among themselves are those of the merged set. Crowding
        is recomputed: the last front lost members, and within any front the order of equal
        values (which one is a boundary) follows the survivors' new order.
        """
        assert self.fitness is not None
        return _nsga_positions(self.fitness, self._rank)[0]  # no rank after `from_state`

    def ask(self) -> np.ndarray:
        """Genomes to evaluate next, (N, 27) int: the initial population, then the children.

        Culling (when configured) has already been applied. Call `tell` with their fitness
        before asking again.

        Raises:
            GaitbounceError: the previous batch has not been told.

        """
        if self._pending is not None:
            raise GaitbounceError("ask() called twice without tell(); tell the last batch first")
        s = self.settings
        if self.population is None:
            batch = validate_genomes(self.initialize(s.population, self.rng))
            if batch.shape != (s.population, GENOME_LENGTH):
                raise GaitbounceError(
                    f"initialize must return ({s.population}, {GENOME_LENGTH}) genomes, "
                    f"got {batch.shape}"
                )
        else:
            count = s.population if self.pareto else s.population - s.elite
            batch = self._breed(count)
        evaluate = batch
        if self.cull is not None:
            evaluate = validate_genomes(self.cull(batch), "genomes returned by cull")
            if evaluate.shape != batch.shape:
                raise GaitbounceError(f"cull must return shape {batch.shape}, got {evaluate.shape}")
        # Lamarckian: the culled genomes enter the population; Baldwinian: the bred ones do.
        self._pending = evaluate if self.settings.lamarckian else batch
        return evaluate.copy()

    def tell(
        self,
        fitness: object,
        genomes: np.ndarray | None = None,
        info: Mapping[str, np.ndarray] | None = None,
    ) -> None:
        """Take the values (to MINIMISE) of the last `ask` batch and form the next generation.

        Args:
            fitness: (N,) in the scalar mode, (N, M) in the Pareto mode; NaN counts as worst.
            genomes: optional (N, 27) genomes as actually evaluated (e.g. `Evaluation.genomes`
                after clipping); stored in place of the asked ones when `lamarckian`.
            info: optional per-individual arrays (first axis N, e.g. raw objective values)
                carried along with the individuals through survival (`self.info`).

        Raises:
            GaitbounceError: no pending batch, or shapes that do not match it.

        """
        if self._pending is None:
            raise GaitbounceError("tell() called without a pending ask()")
        batch = self._pending
        n = len(batch)
        f = self._fitness_2d(fitness, n)
        if genomes is not None and self.settings.lamarckian:
            g = validate_genomes(genomes, "told genomes")
            if g.shape != batch.shape:
                raise GaitbounceError(f"told genomes must have shape {batch.shape}, got {g.shape}")
            batch = g
        extra = {k: np.asarray(v) for k, v in (info or {}).items()}
        for key, value in extra.items():
            if value.shape[:1] != (n,):
                raise GaitbounceError(f"info[{key!r}] must have first dimension {n}")
        if self.population is None:
            pop, fit, kept = batch, f, extra
        else:
            if set(extra) != set(self.info):
                raise GaitbounceError(
                    f"info keys {sorted(extra)} differ from earlier ones {sorted(self.info)}"
                )
            assert self.fitness is not None
            if self.pareto:
                pop = np.concatenate([self.population, batch])
                fit = np.concatenate([self.fitness, f])
                kept = {k: np.concatenate([self.info[k], extra[k]]) for k in extra}
            else:
                elite = np.argsort(_clean(self.fitness[:, 0]), kind="stable")[: self.settings.elite]
                pop = np.concatenate([self.population[elite], batch])
                fit = np.concatenate([self.fitness[elite], f])
                kept = {k: np.concatenate([self.info[k][elite], extra[k]]) for k in extra}
        if self.pareto:
            positions, rank, _ = _nsga_positions(fit)
            by_merit = np.empty_like(positions)  # positions are a permutation: invert it
            by_merit[positions] = np.arange(len(positions))
            keep = by_merit[: self.settings.population]
            pop, fit = pop[keep], fit[keep]
            kept = {k: v[keep] for k, v in kept.items()}
            self._rank = rank[keep]
        self.population, self.fitness, self.info = pop, fit, kept
        self.evaluations += n
        self.generation += 1
        self._pending = None
        self._update_stall()

    def _update_stall(self) -> None:
        assert self.fitness is not None
        key = np.min(_clean(self.fitness), axis=0)
        if self._best_key is None or np.any(key < self._best_key):
            self.stall = 0
            self._best_key = key if self._best_key is None else np.minimum(key, self._best_key)
        else:
            self.stall += 1

    # ------------------------------------------------------------ results
    def best_index(self, weights: np.ndarray | None = None) -> int:
        """Index of the best individual (the one written to best_gait.json).

        Scalar mode: the lowest fitness. Pareto mode: the front member with the lowest weighted
        sum of min-max normalised objectives (equal weights by default), a compromise gait.
        """
        if self.fitness is None:
            raise GaitbounceError("no population yet: ask() and tell() first")
        f = _clean(self.fitness)
        if not self.pareto:
            return int(np.argmin(f[:, 0]))
        front = np.flatnonzero(non_dominated_sort(f) == 0)
        lo, hi = f[front].min(axis=0), f[front].max(axis=0)
        norm = (f[front] - lo) / np.where(hi > lo, hi - lo, 1.0)
        w = np.ones(f.shape[1]) if weights is None else np.asarray(weights, dtype=float)
        return int(front[np.argmin(norm @ w)])

    def front(self) -> np.ndarray:
        """Indices of the non-dominated individuals (scalar mode: those with the best fitness)."""
        if self.fitness is None:
            raise GaitbounceError("no population yet: ask() and tell() first")
        return np.flatnonzero(non_dominated_sort(self.fitness) == 0)

    # ------------------------------------------------------------ state
    def state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The full state as (arrays for `np.savez`, JSON-ready dict), for checkpoints.

        Only valid between generations (no pending ask). The JSON part holds the generator's
        `bit_generator.state`, so `from_state` continues with exactly the same random stream.

        Raises:
            GaitbounceError: an ask is pending, or there is no population yet.

        """
        if self._pending is not None:
            raise GaitbounceError("cannot save the state while an ask() is pending")
        if self.population is None or self.fitness is None or self._best_key is None:
            raise GaitbounceError("no population yet: nothing to save")
        arrays = {
            "population": self.population,
            "fitness": self.fitness,
            "best_key": self._best_key,
        }
        arrays.update({f"info__{k}": v for k, v in self.info.items()})
        meta = {
            "generation": self.generation,
            "evaluations": self.evaluations,
            "stall": self.stall,
            "n_objectives": self.n_objectives,
            "settings": self.settings.to_dict(),
            "rng": _jsonable(self.rng.bit_generator.state),
        }
        return arrays, meta

    @classmethod
    def from_state(
        cls,
        arrays: Mapping[str, np.ndarray],
        meta: Mapping[str, Any],
        initialize: Callable[[int, np.random.Generator], np.ndarray],
        mutate_start: Callable[[np.ndarray, np.random.Generator], np.ndarray] | None = None,
        cull: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> GeneticAlgorithm:
        """Rebuild a GA saved by `state` (same settings, population and random stream).

        Raises:
            GaitbounceError: missing fields or an unknown bit generator.

        """
        try:
            rng_state = dict(meta["rng"])
            name = rng_state["bit_generator"]
            bit_gen = getattr(np.random, name)()
            bit_gen.state = rng_state
            ga = cls(
                GASettings.from_mapping(meta["settings"]),
                np.random.Generator(bit_gen),
                initialize,
                mutate_start,
                cull,
                int(meta["n_objectives"]),
            )
            ga.population = np.asarray(arrays["population"], dtype=np.int64).copy()
            ga.fitness = np.asarray(arrays["fitness"], dtype=float).copy()
            ga._best_key = np.asarray(arrays["best_key"], dtype=float).copy()
            ga.info = {
                k[len("info__") :]: np.asarray(v).copy()
                for k, v in arrays.items()
                if k.startswith("info__")
            }
            ga.generation = int(meta["generation"])
            ga.evaluations = int(meta["evaluations"])
            ga.stall = int(meta["stall"])
        except (KeyError, AttributeError, TypeError, ValueError) as err:
            raise GaitbounceError(f"invalid GA state: {err!r}") from err
        return ga


def _jsonable(value: Any) -> Any:
    """Bit-generator state as plain JSON types (numpy ints/arrays -> int/list)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.integer):
        return int(value)
    return value


# ------------------------------------------------------------------------------ termination
@dataclass(frozen=True)
class Termination:
    """When to stop: any criterion that is set and met ends the run.

    Attributes:
        max_generations: generations bred after the initial one (generation 0), or None.
        max_evaluations: total fitness evaluations, or None (checked between generations, so a
            run may exceed it by at most one generation's batch).
        stall_generations: stop after this many generations without improving the best value
            of any objective, or None.

    """

    max_generations: int | None = None
    max_evaluations: int | None = None
    stall_generations: int | None = None

    def __post_init__(self) -> None:
        for name in ("max_generations", "max_evaluations", "stall_generations"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ConfigError(f"{name} must be an integer >= 0 or unset, got {value!r}")
        if self.max_generations is None and self.max_evaluations is None:
            if self.stall_generations is None:
                raise ConfigError("set at least one of max_generations, max_evaluations, stall")

    def reason(self, ga: GeneticAlgorithm) -> str | None:
        """Why the run should stop now ("generations", "evaluations", "stall"), or None."""
        if ga.population is None:
            return None
        if self.max_generations is not None and ga.generation >= self.max_generations:
            return "generations"
        if self.max_evaluations is not None and ga.evaluations >= self.max_evaluations:
            return "evaluations"
        if self.stall_generations is not None and ga.stall >= self.stall_generations:
            return "stall"
        return None


# ------------------------------------------------------------------------------ loop
@dataclass(frozen=True)
class Result:
    """Outcome of `minimize`.

    Attributes:
        genome: (27,) best genome (see `GeneticAlgorithm.best_index`).
        fitness: (M,) its values (minimised).
        generation: last generation index.
        evaluations: fitness evaluations done.
        reason: the termination criterion that stopped the run.

    """

    genome: np.ndarray
    fitness: np.ndarray
    generation: int
    evaluations: int
    reason: str


Problem = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None, Mapping[str, np.ndarray]]]
"""`genomes (N, 27) -> (fitness (N,) or (N, M), evaluated genomes or None, info arrays)`."""


def minimize(
    ga: GeneticAlgorithm,
    problem: Problem,
    termination: Termination,
    callback: Callable[[GeneticAlgorithm], None] | None = None,
) -> Result:
    """Run ask -> evaluate -> tell until `termination` says stop; call `callback` each generation.

    A GA restored from a checkpoint continues from its generation: the loop is the same.

    Args:
        ga: the algorithm (fresh or restored).
        problem: the evaluation, see `Problem`.
        termination: the stopping rule.
        callback: called with the GA after every generation (history, checkpoints, progress).

    Returns:
        The `Result`.

    """
    while (reason := termination.reason(ga)) is None:
        genomes = ga.ask()
        fitness, evaluated, info = problem(genomes)
        ga.tell(fitness, evaluated, info)
        if callback is not None:
            callback(ga)
    best = ga.best_index()
    assert ga.population is not None and ga.fitness is not None
    return Result(
        genome=ga.population[best].copy(),
        fitness=ga.fitness[best].copy(),
        generation=ga.generation,
        evaluations=ga.evaluations,
        reason=reason,
    )
