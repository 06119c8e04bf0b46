"""The GA on the integer gait genome (the paper's section IV), ask/tell style, and its loop.

- **`GeneticAlgorithm`**: `ask()` returns genomes to evaluate (already culled, so culling runs
  before fitness), `tell(fitness)` takes their values to MINIMISE; elitism in the scalar mode,
  (mu + lambda) survival by rank and crowding in the Pareto mode (`gaitbounce.evolution.nsga2`).
  Its operators are those of `gaitbounce.evolution.operators`;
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

from gaitbounce.errors import ConfigError, GaitbounceError, choice_text
from gaitbounce.evolution.nsga2 import non_dominated_sort, nsga_positions
from gaitbounce.evolution.operators import (
    CROSSOVERS,
    SELECTIONS,
    clean_fitness,
    crossover,
    move_vias_in_place,
    mutate_deltas_in_place,
    proportional_select,
    rank_positions,
    tournament_select,
)
from gaitbounce.limits import MAX_POPULATION
from gaitbounce.model.gait import DELTA_RANGE_DEG, GENOME_LENGTH, validate_genomes
from gaitbounce.settings import from_mapping as table_to_settings

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = [
    "MIN_POPULATION",
    "GASettings",
    "GeneticAlgorithm",
    "Result",
    "Termination",
    "minimize",
]

MIN_POPULATION = 4
"""Fewest individuals per generation: two elites and a tournament of two still leave a child."""


@dataclass(frozen=True)
class GASettings:
    """Settings of the genetic algorithm.

    Attributes:
        population: individuals per generation, 4..100000.
        elite: best individuals copied unchanged into the next generation (scalar mode only;
            NSGA-II keeps the best by rank and crowding), 0..population-2.
        selection: parent selection, "tournament" or "proportional" (fitness-proportional,
            roulette wheel, as the paper describes; scalar mode only).
        tournament_size: contestants per tournament, 2..100 (drawn with replacement, so it
            may exceed the population).
        crossover: "one_point", "two_point" or "uniform", all at via boundaries.
        crossover_rate: probability that a pair of parents is recombined, [0, 1].
        gene_mutation_rate: probability per delta gene of a defined via of a small step, [0, 1].
        mutation_step_deg: largest small step, deg, 1..30 (a step is +-1..this, never 0).
        via_toggle_rate: probability per via of switching it on (a fresh delta uniform in
            [-15, 15] deg) or off (set to (0, 0, 0)), [0, 1].
        via_move_rate: probability per genome of moving one via pose while the later ones
            stay where they were (`gaitbounce.evolution.operators.move_vias`), [0, 1].
        via_move_step_deg: largest joint step of a via move, deg, 1..30.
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
    tournament_size: int = 5
    crossover: str = "two_point"
    crossover_rate: float = 0.9
    gene_mutation_rate: float = 0.15
    mutation_step_deg: int = 4
    via_toggle_rate: float = 0.04
    via_move_rate: float = 0.3
    via_move_step_deg: int = 8
    max_delta_deg: int = 30
    start_mutation_rate: float = 0.2
    start_step_deg: int = 3
    lamarckian: bool = True

    def __post_init__(self) -> None:
        ints = {
            "population": (MIN_POPULATION, MAX_POPULATION),
            "elite": (0, max(self.population - 2, 0) if isinstance(self.population, int) else 0),
            "tournament_size": (2, 100),
            "mutation_step_deg": (1, 30),
            "via_move_step_deg": (1, 30),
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
        rates = (
            "crossover_rate",
            "gene_mutation_rate",
            "via_toggle_rate",
            "via_move_rate",
            "start_mutation_rate",
        )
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
                raise ConfigError(choice_text(f"ga.{name}", getattr(self, name), allowed))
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

    def _fitness_2d(self, fitness: ArrayLike, count: int) -> np.ndarray:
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
            positions = self.survivor_positions()
            idx = tournament_select(positions, 2 * n_pairs, s.tournament_size, rng)
        elif s.selection == "tournament":
            idx = tournament_select(rank_positions(fit[:, 0]), 2 * n_pairs, s.tournament_size, rng)
        else:
            idx = proportional_select(fit[:, 0], 2 * n_pairs, rng)
        a, b = pop[idx[:n_pairs]], pop[idx[n_pairs:]]
        c1, c2 = crossover(a, b, s.crossover, s.crossover_rate, rng)
        children = np.concatenate([c1, c2])[:count]
        mutate_deltas_in_place(  # children: a fresh array of valid genomes
            children,
            rng,
            s.gene_mutation_rate,
            s.mutation_step_deg,
            s.via_toggle_rate,
            s.max_delta_deg,
            DELTA_RANGE_DEG,
        )
        move_vias_in_place(children, rng, s.via_move_rate, s.via_move_step_deg, s.max_delta_deg)
        if self.mutate_start is not None:
            moving = rng.random(count) < s.start_mutation_rate
            if moving.any():
                children[moving, :3] = self.mutate_start(children[moving, :3], rng)
        return children

    def survivor_positions(self) -> np.ndarray:
        """NSGA-II merit positions of the population, with the ranks `tell` found.

        The survivors are whole fronts plus part of the last one, so every dominator of a
        survivor survives: their ranks among themselves are those of the merged set. Crowding
        is recomputed: the last front lost members, and within any front the order of equal
        values (which one is a boundary) follows the survivors' new order.
        """
        assert self.fitness is not None
        return nsga_positions(self.fitness, self._rank)[0]  # no rank after `from_state`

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
        fitness: ArrayLike,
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
                order = np.argsort(clean_fitness(self.fitness[:, 0]), kind="stable")
                elite = order[: self.settings.elite]
                pop = np.concatenate([self.population[elite], batch])
                fit = np.concatenate([self.fitness[elite], f])
                kept = {k: np.concatenate([self.info[k][elite], extra[k]]) for k in extra}
        if self.pareto:
            positions, rank, _ = nsga_positions(fit)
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
        key = np.min(clean_fitness(self.fitness), axis=0)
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
        f = clean_fitness(self.fitness)
        if not self.pareto:
            return int(np.argmin(f[:, 0]))
        front = np.flatnonzero(non_dominated_sort(f) == 0)
        if np.isposinf(f[front]).all():  # every gait ranked last (+inf): all alike
            return int(front[0])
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
