"""Peer check: our GA vs random search vs pymoo's GA at an equal evaluation budget.

Every method scores gaits exactly as `gaitbounce evolve --objective OBJECTIVE` does: the pieces
come from the product's own `gaitbounce.evolution.runner.setup_run` (the Evaluator, the exact
Coal culling with swept motions before fitness, the registry's fitness with the run's seed,
`EvolveObjective.fitness`, which ranks a gait that does not move last, `random_genomes` for the
initial gaits), and every method gets the same number of fitness
evaluations (`population + generations * (population - elite)`; pymoo's evaluations beyond it
are not counted).

- ours: `gaitbounce.evolution.ga.GeneticAlgorithm` with its default settings (`--ga KEY=VALUE`
  overrides one), run as `evolve` runs it;
- random: `budget` genomes from `random_genomes`, best kept;
- pymoo: `pymoo.algorithms.soo.nonconvex.GA` with pymoo's integer recipe (SBX and polynomial
  mutation followed by `RoundingRepair`, duplicates eliminated) on box bounds (start joints in
  their limits, deltas in [-30, 30] deg), initial population from `random_genomes`, the start
  constrained to our start region (an inequality constraint; only such gaits count);
- pymoo-free: the same without the constraint (any start within the joint limits counts).

Objectives: "discriminability" (Eq. 5, best in rad^2) and "classification" (the separation of
the two closest soils on noisy trials, best D_min; `gaitbounce.sensing.separability`).

Per seed, the best value each method reached; then mean, sample sd and a 95 % t interval of the
mean, and ours paired with each other method seed by seed (mean difference, its 95 % t interval,
paired t-test, wins), and the same as JSON lines at the end.

pymoo is a benchmark-only extra (`pip install pymoo`, or `pip install -e '.[bench]'`), not a
runtime dependency; without it the script says so and exits 2 (or pass `--methods ours random`).

Usage: python scripts/bench_search.py [--objective discriminability|classification]
       [--seeds 0 1 2 3 4] [--population 50] [--generations 30] [--methods ours random pymoo
       pymoo-free] [--ga KEY=VALUE ...] [--start-box X0 X1 Y0 Y1 Z0 Z1]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from gaitbounce.evolution.config import RunConfig
from gaitbounce.evolution.ga import GASettings, GeneticAlgorithm, Termination, minimize
from gaitbounce.evolution.operators import StartMutation
from gaitbounce.evolution.runner import RunSetup, setup_run
from gaitbounce.model.gait import GENOME_LENGTH, START_REGION_M, joint_limits_deg, random_genomes

OBJECTIVES = {
    # name: (what "best" is, its unit)
    "discriminability": ("Eq. 5 discriminability", "rad^2"),
    "classification": ("D_min, smallest Mahalanobis distance of two soils", ""),
}
METHODS = ("ours", "random", "pymoo", "pymoo-free")
INSTALL = (
    "bench_search.py: pymoo is not installed; install it with `pip install pymoo` (or "
    "`pip install -e '.[bench]'`), or leave it out with --methods ours random"
)


@dataclass
class Kit:
    """The product's pieces for one objective, and a score that counts evaluations."""

    objective: str
    config: RunConfig
    setup: RunSetup

    def score(
        self, genomes: np.ndarray, seed: int, cull: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(culled genomes, fitness to minimise, value to maximise) of genomes (N, 27).

        `cull=False`: the genomes are culled already (our GA's `ask` culls, as in `evolve`).
        """
        s, entry = self.setup, self.setup.entry
        culled = s.cull(np.asarray(genomes, dtype=np.int64)) if cull and s.cull else genomes
        evaluation = s.evaluator.evaluate(
            culled, keep_intermediates=entry.keep_intermediates, keep_samples=entry.keep_samples
        )
        fitness = entry.fitness(evaluation, self.config.weights, s.evaluator, seed)
        if self.objective == "discriminability":
            value = np.asarray(evaluation.objectives["discriminability"], dtype=float)
            value = np.where(np.isposinf(fitness), -np.inf, value)  # a pose is not a gait
        else:
            value = -fitness  # D_min (an unsupported gait: minus its unsupported share)
        return evaluation.genomes, fitness, value


def make_kit(
    objective: str, population: int, ga: dict[str, Any], box_mm: list[float] | None = None
) -> Kit:
    """The product's setup for `objective`; `box_mm` (x0 x1 y0 y1 z0 z1, mm) replaces the start
    box (`START_REGION_M`) of the initial gaits, of our start moves and of pymoo's constraint."""
    settings = GASettings.from_mapping({**ga, "population": population})
    config = RunConfig(objective=objective, ga=settings)
    setup = setup_run(config)
    if box_mm is not None:
        robot = setup.robot
        box = tuple((box_mm[i] / 1e3, box_mm[i + 1] / 1e3) for i in (0, 2, 4))
        free = setup.mutate_start.pose_is_free

        def initialize(count: int, rng: np.random.Generator) -> np.ndarray:
            return random_genomes(robot, count, rng, pose_is_free=free, region_m=box)

        setup.initialize = initialize
        setup.mutate_start = StartMutation(robot, settings.start_step_deg, free, region_m=box)
    return Kit(objective, config, setup)


def run_ours(kit: Kit, seed: int, generations: int) -> tuple[float, int, np.ndarray]:
    s = kit.setup
    ga = GeneticAlgorithm(
        kit.config.ga, np.random.default_rng(seed), s.initialize, s.mutate_start, s.cull
    )  # as `evolve` builds it: `ask` returns culled genomes
    best: list[Any] = [-np.inf, None]

    def problem(genomes):
        evaluated, fitness, value = kit.score(genomes, seed, cull=False)
        i = int(np.argmax(value))
        if value[i] > best[0]:
            best[:] = [float(value[i]), evaluated[i].copy()]
        return fitness, evaluated, {}

    minimize(ga, problem, Termination(max_generations=generations))
    return best[0], ga.evaluations, best[1]


def run_random(kit: Kit, seed: int, budget: int) -> tuple[float, int, np.ndarray]:
    genomes = kit.setup.initialize(budget, np.random.default_rng(seed))
    evaluated, _, value = kit.score(genomes, seed)
    i = int(np.argmax(value))
    return float(value[i]), budget, evaluated[i]


def run_pymoo(
    kit: Kit, seed: int, population: int, budget: int, constrained: bool
) -> tuple[float, int, np.ndarray]:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.repair.rounding import RoundingRepair
    from pymoo.optimize import minimize as pymoo_minimize

    region = kit.setup.mutate_start
    lower, upper = joint_limits_deg(kit.setup.robot)
    xl = np.concatenate([lower, np.full(GENOME_LENGTH - 3, -30)])
    xu = np.concatenate([upper, np.full(GENOME_LENGTH - 3, 30)])
    best: list[Any] = [-np.inf, None]
    count = [0]

    class Search(Problem):
        def __init__(self):
            super().__init__(
                n_var=GENOME_LENGTH, n_obj=1, n_ieq_constr=int(constrained), xl=xl, xu=xu,
                vtype=int,
            )  # fmt: skip

        def _evaluate(self, x, out, *args, **kwargs):
            g, fitness, value = kit.score(np.rint(x).astype(np.int64), seed)
            ok = region.valid(g[:, :3]) if constrained else np.ones(len(g), dtype=bool)
            counted = np.arange(len(g)) < budget - count[0]  # the budget's evaluations only
            count[0] += len(g)
            scored = np.where(ok & counted, value, -np.inf)
            i = int(np.argmax(scored))
            if scored[i] > best[0]:
                best[:] = [float(scored[i]), g[i].copy()]
            out["F"] = fitness
            if constrained:  # the start must stay in the contact region, as in ours
                out["G"] = np.where(ok, -1.0, 1.0)

    start = kit.setup.initialize(population, np.random.default_rng(seed))
    algorithm = GA(
        pop_size=population,
        sampling=start.astype(float),
        crossover=SBX(prob=0.9, eta=3.0, vtype=float, repair=RoundingRepair()),
        mutation=PM(eta=3.0, vtype=float, repair=RoundingRepair()),
        eliminate_duplicates=True,
    )
    pymoo_minimize(Search(), algorithm, ("n_eval", budget), seed=seed, verbose=False)
    return best[0], min(count[0], budget), best[1]


def summary(values: list[float]) -> dict[str, Any]:
    """Mean, sample sd and the 95 % t interval of the mean."""
    v = np.asarray(values, dtype=float)
    n = len(v)
    mean = float(v.mean())
    sd = float(v.std(ddof=1)) if n > 1 else float("nan")
    half = float(stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)) if n > 1 else float("nan")
    return {"mean": mean, "sd": sd, "ci95": [mean - half, mean + half]}


def paired(ours: list[float], other: list[float]) -> dict[str, Any]:
    """Ours minus other, seed by seed: mean difference, its 95 % interval, paired t-test, wins."""
    d = np.asarray(ours, dtype=float) - np.asarray(other, dtype=float)
    out = summary(list(d))
    p = float(stats.ttest_rel(ours, other).pvalue) if len(d) > 1 and np.ptp(d) > 0 else None
    return {
        "differences": d.tolist(),
        "mean_difference": out["mean"],
        "ci95": out["ci95"],
        "relative": out["mean"] / float(np.mean(other)),
        "p_paired_t": p,
        "wins": int((d > 0).sum()),
        "n": len(d),
    }


def parse_ga(items: list[str]) -> dict[str, Any]:
    """`KEY=VALUE` items as a [ga] table: VALUE read as JSON (3, 0.2, true), else as text."""
    values: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep:
            raise SystemExit(f"bench_search.py: --ga expects KEY=VALUE, got {item!r}")
        try:
            values[key] = json.loads(text)
        except ValueError:
            values[key] = text
    return values


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objective", choices=tuple(OBJECTIVES), default="discriminability")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--population", type=int, default=50)
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument(
        "--ga", nargs="*", default=[], metavar="KEY=VALUE", help="override our GA's settings"
    )
    parser.add_argument(
        "--start-box",
        type=float,
        nargs=6,
        metavar=("X0", "X1", "Y0", "Y1", "Z0", "Z1"),
        help="another start box, mm (the one before run format 3: -100 -60 30 80 -47 -41)",
    )
    args = parser.parse_args()
    methods = [m for m in METHODS if m in args.methods]
    if any(m.startswith("pymoo") for m in methods):
        try:
            import pymoo  # noqa: F401
        except ImportError:
            print(INSTALL, file=sys.stderr)
            return 2
    kit = make_kit(args.objective, args.population, parse_ga(args.ga), args.start_box)
    elite = kit.config.ga.elite
    budget = args.population + args.generations * (args.population - elite)
    what, unit = OBJECTIVES[args.objective]
    print(
        f"objective {args.objective}: best {what}{f' ({unit})' if unit else ''}; {budget} "
        f"evaluations per method and seed; seeds {' '.join(map(str, args.seeds))}"
    )
    box = args.start_box or [v * 1e3 for pair in START_REGION_M for v in pair]
    print(f"start box (x, y, z ranges, mm): {box}")
    print(f"ours: {kit.config.ga.to_dict()}")
    results: dict[str, list[float]] = {m: [] for m in methods}
    counts: dict[str, list[int]] = {m: [] for m in methods}
    for seed in args.seeds:
        cells = []
        for name in methods:
            t = time.perf_counter()
            if name == "ours":
                value, n, genome = run_ours(kit, seed, args.generations)
            elif name == "random":
                value, n, genome = run_random(kit, seed, budget)
            else:
                value, n, genome = run_pymoo(
                    kit, seed, args.population, budget, constrained=name == "pymoo"
                )
            results[name].append(value)
            counts[name].append(n)
            cells.append(f"{name}={value:.4e}")
            tip = kit.setup.robot.fingertip_position(np.radians(genome[:3].astype(float))) * 1e3
            inside = bool(kit.setup.mutate_start.valid(genome[:3])[0])
            print(
                f"    {name}: {value:.4e}, {n} evaluations, {time.perf_counter() - t:.1f} s; "
                f"best start {genome[:3].tolist()} deg, fingertip "
                f"{np.round(tip, 1).tolist()} mm{'' if inside else ' (outside the start region)'}"
            )
        print(f"seed {seed}: " + "  ".join(cells), flush=True)
    print()
    print(f"{'method':<11} {'mean':>11} {'sd':>10}   95 % interval of the mean")
    lines: list[dict[str, Any]] = []
    for name in methods:
        s = summary(results[name])
        print(
            f"{name:<11} {s['mean']:11.4e} {s['sd']:10.2e}   [{s['ci95'][0]:.4e}, "
            f"{s['ci95'][1]:.4e}]"
        )
        lines.append({
            "objective": args.objective, "method": name, "seeds": args.seeds,
            "best": results[name], "evaluations": counts[name], "start_box_mm": box, **s,
            **({"ga": kit.config.ga.to_dict()} if name == "ours" else {}),
        })  # fmt: skip
    if "ours" in methods:
        for name in methods:
            if name == "ours":
                continue
            c = paired(results["ours"], results[name])
            p = "n/a" if c["p_paired_t"] is None else f"{c['p_paired_t']:.2g}"
            print(
                f"ours - {name}: {c['mean_difference']:+.4e} ({100 * c['relative']:+.1f} %), "
                f"95 % [{c['ci95'][0]:+.3e}, {c['ci95'][1]:+.3e}], ahead on {c['wins']} of "
                f"{c['n']} seeds, paired t-test p = {p}"
            )
            lines.append({"objective": args.objective, "comparison": f"ours-{name}", **c})
    print()
    for line in lines:
        print(json.dumps(line))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
