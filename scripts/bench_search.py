"""Peer check: our GA vs random search vs pymoo's GA at an equal evaluation budget.

All three maximise discriminability (Eq. 5) on the six default soils with the same Evaluator
and the same exact (Coal) culling before fitness, start from the same kind of random genomes
(`random_genomes`, the paper's initialisation) and get the same number of fitness evaluations.

- ours: `gaitbounce.evolution.ga.GeneticAlgorithm` with its default settings (tournament, two-point
  via-boundary crossover, delta / via-toggle / start mutation, elitism 2);
- random: `budget` genomes from `random_genomes`, best kept;
- pymoo: `pymoo.algorithms.soo.nonconvex.GA` with pymoo's integer recipe (SBX and polynomial
  mutation followed by `RoundingRepair`, duplicates eliminated) on box bounds (start joints in
  their limits, deltas in [-30, 30] deg), initial population from `random_genomes`.

pymoo is a benchmark-only extra (`pip install gaitbounce[bench]`), not a runtime dependency.

Usage: python scripts/bench_search.py [--seeds 0 1 2] [--population 50] [--generations 30]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gaitbounce.collision.cull import make_culler
from gaitbounce.collision.exact import collides_exact
from gaitbounce.evolution.ga import GASettings, GeneticAlgorithm, Termination, minimize
from gaitbounce.evolution.operators import StartMutation
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import GENOME_LENGTH, joint_limits_deg, random_genomes
from gaitbounce.model.objectives import OBJECTIVE_SCALES
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import soils_for


def setup():
    robot = Robot.default()
    soils = soils_for(robot)
    evaluator = Evaluator(robot, soils)
    cull = make_culler(robot, "exact")

    def free(q):
        return ~collides_exact(robot, q)

    def disc(genomes):
        """Culled genomes and their discriminability, rad^2."""
        culled = cull(np.asarray(genomes, dtype=np.int64))
        ev = evaluator.evaluate(culled)
        return ev.genomes, ev.objectives["discriminability"]

    return robot, free, disc


def run_ours(robot, free, disc, seed, population, generations):
    rng = np.random.default_rng(seed)
    settings = GASettings(population=population)
    ga = GeneticAlgorithm(
        settings,
        rng,
        lambda n, r: random_genomes(robot, n, r, pose_is_free=free),
        StartMutation(robot, settings.start_step_deg, free),
    )

    def problem(genomes):
        evaluated, d = disc(genomes)
        return -d / OBJECTIVE_SCALES["discriminability"], evaluated, {"d": d}

    minimize(ga, problem, Termination(max_generations=generations))
    return float(ga.info["d"].max()), ga.evaluations


def run_random(robot, free, disc, seed, budget):
    rng = np.random.default_rng(seed)
    _, d = disc(random_genomes(robot, budget, rng, pose_is_free=free))
    return float(d.max()), budget


def run_pymoo(robot, free, disc, seed, population, budget, constrained=True):
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM
    from pymoo.operators.repair.rounding import RoundingRepair
    from pymoo.optimize import minimize as pymoo_minimize

    region = StartMutation(robot, 3, free)
    lower, upper = joint_limits_deg(robot)
    xl = np.concatenate([lower, np.full(GENOME_LENGTH - 3, -30)])
    xu = np.concatenate([upper, np.full(GENOME_LENGTH - 3, 30)])
    best = [0.0, None]
    count = [0]

    class Discriminability(Problem):
        def __init__(self):
            super().__init__(
                n_var=GENOME_LENGTH,
                n_obj=1,
                n_ieq_constr=int(constrained),
                xl=xl,
                xu=xu,
                vtype=int,
            )

        def _evaluate(self, x, out, *args, **kwargs):
            g, d = disc(np.rint(x).astype(np.int64))
            count[0] += len(d)
            ok = region.valid(g[:, :3])
            scored = np.where(ok, d, 0.0) if constrained else d
            if scored.max() > best[0]:
                best[0], best[1] = float(scored.max()), g[int(np.argmax(scored))]
            out["F"] = -d / OBJECTIVE_SCALES["discriminability"]
            if constrained:  # the start must stay in the contact region, as in ours
                out["G"] = np.where(ok, -1.0, 1.0)

    start = random_genomes(robot, population, np.random.default_rng(seed), pose_is_free=free)
    algorithm = GA(
        pop_size=population,
        sampling=start.astype(float),
        crossover=SBX(prob=0.9, eta=3.0, vtype=float, repair=RoundingRepair()),
        mutation=PM(eta=3.0, vtype=float, repair=RoundingRepair()),
        eliminate_duplicates=True,
    )
    pymoo_minimize(Discriminability(), algorithm, ("n_eval", budget), seed=seed, verbose=False)
    return best[0], count[0], best[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--population", type=int, default=50)
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--no-pymoo", action="store_true")
    args = parser.parse_args()
    elite = GASettings().elite
    budget = args.population + args.generations * (args.population - elite)
    robot, free, disc = setup()
    print(f"budget: {budget} evaluations per method and seed (max discriminability, rad^2)")
    print("pymoo: start constrained to the contact region (G <= 0); pymoo-free: unconstrained")
    names = ("ours", "random", "pymoo", "pymoo-free")
    results = {k: [] for k in names}
    for seed in args.seeds:
        cells = []
        for name in names:
            t = time.perf_counter()
            if name == "ours":
                value, n = run_ours(robot, free, disc, seed, args.population, args.generations)
            elif name == "random":
                value, n = run_random(robot, free, disc, seed, budget)
            elif args.no_pymoo:
                value, n = float("nan"), 0
            else:
                value, n, genome = run_pymoo(
                    robot, free, disc, seed, args.population, budget, name == "pymoo"
                )
                ok = StartMutation(robot, 3, free).valid(genome[:3])[0]
                tip = robot.fingertip_position(np.radians(genome[:3].astype(float))) * 1e3
                print(
                    f"    pymoo best start {genome[:3].tolist()} deg, fingertip "
                    f"{np.round(tip, 1).tolist()} mm, in the start region: {bool(ok)}"
                )
            results[name].append(value)
            cells.append(f"{value:10.3e}")
            print(
                f"    {name}: {value:.4e} rad^2, {n} evaluations, {time.perf_counter() - t:.1f} s"
            )
        print(
            f"seed {seed}: "
            + "  ".join(f"{k}={c.strip()}" for k, c in zip(names, cells, strict=True))
        )
    print("mean:   " + "  ".join(f"{k}={np.mean(results[k]):.3e}" for k in names))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
