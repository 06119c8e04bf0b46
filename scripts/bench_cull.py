"""Benchmark collision culling of paper-initialised gaits (section IV.A start + IV.C culling).

Culls `--n` random gaits (`gait.random_genomes`) with the exact agent, poses and swept motions,
on one core, and runs the naive reference (`gaitbounce.reference.NaiveEvaluator.cull_genome`) on
a smaller set in the same process: a Python loop over gaits and vias that sends every pose (via
and swept sample) through Pinocchio's per-pose `computeCollisions` on the same capsule geometry
model, without the numpy bound. Prints one JSON object: timings (CPU seconds of this process:
`time.process_time`), per-gait and per-pose figures, how many swept samples the swept bound
skipped, the ratio, and whether both paths gave the same culled genomes on the reference set.
Run it pinned to one core (`taskset -c 0 python scripts/bench_cull.py`).

Usage: python scripts/bench_cull.py [--n 1024] [--reference 128] [--seed 0] [--repeat 3]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from gaitbounce.collision import agents, cull, exact  # noqa: E402
from gaitbounce.model.gait import random_genomes  # noqa: E402
from gaitbounce.model.robot import Robot  # noqa: E402
from gaitbounce.model.soils import default_soils  # noqa: E402
from gaitbounce.reference import NaiveEvaluator  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024, help="gaits to cull")
    parser.add_argument("--reference", type=int, default=128, help="gaits for the naive loop")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3, help="timed runs; the best is reported")
    args = parser.parse_args()

    robot = Robot.default()
    rng = np.random.default_rng(args.seed)
    genomes = random_genomes(robot, args.n, rng)
    cull.cull_genomes(robot, genomes[:8])  # build the checker outside the timing

    checker = exact.exact_checker(robot)
    best = np.inf
    for _ in range(args.repeat):
        checker.stats = exact.ExactStats()
        start = time.process_time()
        result = cull.cull_genomes(robot, genomes, swept=True)
        best = min(best, time.process_time() - start)
    stats = dataclasses.replace(checker.stats)  # a snapshot: later calls keep counting

    ref = genomes[: args.reference]
    step = exact.DEFAULT_STEP_DEG
    fast = cull.cull_genomes(robot, ref, swept=True)
    fast_s = min(_timed(lambda: cull.cull_genomes(robot, ref, swept=True)) for _ in range(3))
    reference = NaiveEvaluator(robot, default_soils(), step_deg=step)
    start = time.process_time()
    naive = np.array([reference.cull_genome(g) for g in ref])
    naive_s = time.process_time() - start

    agent = _agent_timings(robot, reference, genomes, step)

    report = {
        "gaits": args.n,
        "seed": args.seed,
        "step_deg": exact.DEFAULT_STEP_DEG,
        "agents": list(agents.DEFAULT_AGENTS),
        "cull_seconds": round(best, 4),
        "us_per_gait": round(1e6 * best / args.n, 1),
        "target_seconds": 1.0,
        "poses_checked": stats.poses,
        "poses_cleared_by_bound": stats.poses_cleared_by_bound,
        "coal_pose_checks": stats.coal_pose_checks,
        "coal_seconds": round(stats.coal_seconds, 4),
        "us_per_pose": round(1e6 * best / max(stats.poses, 1), 2),
        "swept_motions": stats.swept_motions,
        "swept_samples": stats.swept_samples,
        "swept_samples_checked": stats.swept_samples_checked,
        "vias_culled_share": round(float(result.culled.sum()) / max(_defined(genomes), 1), 4),
        "reference_gaits": len(ref),
        "reference_fast_seconds": round(fast_s, 4),
        "reference_naive_seconds": round(naive_s, 4),
        "naive_seconds_per_1024_gaits": round(naive_s * 1024 / len(ref), 2),
        "speedup_vs_naive": round(naive_s / fast_s, 1),
        "reference_results_equal": bool(np.array_equal(fast.genomes, naive)),
        "exact_agent_alone": agent,
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(report, indent=2))
    return 0


def _agent_timings(
    robot: Robot, reference: NaiveEvaluator, genomes: np.ndarray, step: float
) -> dict[str, float]:
    """The exact agent alone on the via poses and swept samples of the gaits as encoded, us/pose:
    numpy bound + Pinocchio pool (the default), the pool without the bound, direct per-pair Coal
    calls after the bound, and a per-pose `computeCollisions` loop (on the first 10,000)."""
    poses, _ = cull.via_poses(genomes)
    start, end = poses[:, :-1].reshape(-1, 3), poses[:, 1:].reshape(-1, 3)
    samples, _ = cull.swept_poses(start.astype(float), end.astype(float), step)
    q = np.radians(np.concatenate([poses.reshape(-1, 3), samples]).astype(float))
    checker = exact.exact_checker(robot)
    head = checker.full_configurations(q[:10_000])
    model, data = robot.model, reference.data
    geom, gdata = reference.geometry, reference.geometry_data  # contacts enabled

    def loop() -> None:
        for k in range(head.shape[1]):
            pin.computeCollisions(model, data, geom, gdata, head[:, k], True)

    n = len(q)
    return {
        "poses": n,
        "bound_then_pool_us": round(1e6 * _timed(lambda: checker.collides(q)) / n, 2),
        "pool_without_bound_us": round(
            1e6 * _timed(lambda: checker.collides(q, use_bound=False)) / n, 2
        ),
        "bound_then_direct_coal_us": round(1e6 * _timed(lambda: checker.collides_direct(q)) / n, 2),
        "per_pose_loop_us": round(1e6 * _timed(loop) / head.shape[1], 2),
    }


def _timed(fn) -> float:
    start = time.process_time()
    fn()
    return time.process_time() - start


def _defined(genomes: np.ndarray) -> int:
    return int(genomes[:, 3:].reshape(len(genomes), -1, 3).any(axis=-1).sum())


if __name__ == "__main__":
    raise SystemExit(main())
