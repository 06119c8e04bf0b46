"""Variation and selection operators of the GA on the integer gait genome (paper section IV).

Pure functions of arrays and one `numpy.random.Generator`, vectorised and free of global state
(the DEAP / pymoo split of operators from the loop): tournament and fitness-proportional parent
selection, crossover that cuts only at via boundaries (one-point, two-point, uniform over the 9
blocks start + 8 deltas), integer mutation of the deltas (small steps, and a via switched on or
off: "effectively increasing or decreasing the number of vias"), `move_vias`, which moves one via
pose and leaves the others where they were, and `StartMutation`, which moves the start fingertip
inside the contact region.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.errors import ConfigError, unknown_text
from gaitbounce.jit import njit
from gaitbounce.model.gait import (
    DELTA_RANGE_DEG,
    N_VIAS,
    START_REGION_M,
    joint_limits_deg,
    validate_genomes,
)

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot

__all__ = [
    "BLOCKS",
    "CROSSOVERS",
    "SELECTIONS",
    "StartMutation",
    "clean_fitness",
    "crossover",
    "move_vias",
    "move_vias_in_place",
    "mutate_deltas",
    "mutate_deltas_in_place",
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


def clean_fitness(fitness: np.ndarray) -> np.ndarray:
    """Fitness as float with NaN (and -inf from a broken model) treated as the worst value."""
    f = np.asarray(fitness, dtype=float)
    return np.where(np.isnan(f), np.inf, f)


def rank_positions(fitness: np.ndarray) -> np.ndarray:
    """Position of each individual when sorted by fitness (0 = best = lowest); ties by index."""
    order = np.argsort(clean_fitness(fitness), kind="stable")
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
    f = clean_fitness(fitness)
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
        raise ConfigError(unknown_text("crossover", [kind], _CROSSOVER_FUNCTIONS))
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
    mutate_deltas_in_place(g, rng, gene_rate, step_deg, toggle_rate, max_delta_deg, new_range_deg)
    return g


def mutate_deltas_in_place(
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


def move_vias(
    genomes: np.ndarray,
    rng: np.random.Generator,
    rate: float,
    step_deg: int,
    max_delta_deg: int = 30,
) -> np.ndarray:
    """Move one via pose of a genome, with probability `rate`, and keep the later vias in place.

    A delta step moves its via and every via after it (the poses are cumulative sums of the
    deltas). This operator picks one defined via k uniformly, adds an integer step uniform in
    +-[0, step_deg] deg per joint (not all zero) to delta k and subtracts it from the next defined
    via's delta, so only pose k moves; with k the last defined via, the closing return segment
    absorbs the step (on an open cycle the end pose moves). Both deltas are clipped to
    +-max_delta_deg (a clipped step moves the later poses by what was clipped). A genome without
    a defined via is left alone. A delta that the step makes (0, 0, 0) leaves its via undefined:
    one via fewer, as a toggle does.

    Args:
        genomes: (N, 27) int genomes, deg.
        rng: the run's generator.
        rate: per-genome probability of a move, [0, 1].
        step_deg: largest joint step, deg, >= 1.
        max_delta_deg: bound of a moved delta, deg.

    Returns:
        (N, 27) int64 copy with the moves applied.

    """
    g = validate_genomes(genomes).copy()
    move_vias_in_place(g, rng, rate, step_deg, max_delta_deg)
    return g


def move_vias_in_place(
    g: np.ndarray, rng: np.random.Generator, rate: float, step_deg: int, max_delta_deg: int
) -> None:
    """`move_vias` on a valid, C-contiguous (N, 27) int64 array that it may overwrite."""
    n = len(g)
    moving = rng.random(n) < rate
    pick = rng.random(n)  # which defined via, as a fraction of their count
    step = rng.integers(-step_deg, step_deg + 1, size=(n, 3))
    zero = ~_any_joint(step)
    step[zero, rng.integers(0, 3, size=int(zero.sum()))] = 1
    _apply_via_moves(g, moving, pick, step, max_delta_deg)


@njit(cache=True, nogil=True)
def _apply_via_moves(g, moving, pick, step, max_delta):  # pragma: no cover - compiled
    """`move_vias` in place on g (N, 27) from its random draws."""
    defined = _defined_vias(g)
    for i in range(g.shape[0]):
        count = 0
        for v in range(N_VIAS):
            count += defined[i, v]
        if not moving[i] or count == 0:
            continue
        target = min(int(pick[i] * count), count - 1)
        k = -1
        nxt = -1
        seen = 0
        for v in range(N_VIAS):
            if defined[i, v]:
                if seen == target:
                    k = v
                elif seen == target + 1:
                    nxt = v
                seen += 1
        for j in range(3):
            a = 3 + 3 * k + j
            g[i, a] = min(max(g[i, a] + step[i, j], -max_delta), max_delta)
            if nxt >= 0:
                b = 3 + 3 * nxt + j
                g[i, b] = min(max(g[i, b] - step[i, j], -max_delta), max_delta)


class StartMutation:
    """Move the start pose by small joint steps, keeping the fingertip in the contact region.

    Each start gets `tries` candidates: every joint moves by an integer step uniform in
    +-[0, step_deg] deg (not all zero). A candidate is valid under the checks `random_genomes`
    applies to a start: joint angles within the limits, fingertip on the ground (z < -r) and
    inside the start box `gaitbounce.model.gait.START_REGION_M` (widened by `margin_m` for the
    whole-degree rounding, which moves the tip by up to ~2 mm), and `pose_is_free`. The first valid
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
