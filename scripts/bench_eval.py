"""Benchmark the batched evaluation (issue 7) against a naive per-sample Pinocchio loop.

Usage: python scripts/bench_eval.py [--quick] [--repeats N]

Runs on one core (sched_setaffinity to the first allowed CPU, BLAS/OpenMP threads 1) and times
CPU seconds, except for the two-worker measurement, which compares wall times of one and two
workers on both cores (run it on an otherwise idle machine) and, as the machine's ceiling, two
pinned processes evaluating one half each with no data exchanged. GA bookkeeping is the CPU time
of ask + tell against the evaluation, over six generations after the first two. Prints one JSON
line per measurement and, last, one JSON object with gaits_per_s (population 1,024, defaults),
samples_per_s, ratio_vs_naive and peak_mem_mb_4096.
Evaluation = the default Evaluator (6 soils, 128-bin spectra) with exact via + swept culling.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import struct  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

import gaitbounce as gb  # noqa: E402
from gaitbounce.collision.cull import make_culler  # noqa: E402
from gaitbounce.collision.exact import collides_exact  # noqa: E402
from gaitbounce.evolution.ga import GASettings, GeneticAlgorithm  # noqa: E402
from gaitbounce.evolution.operators import StartMutation  # noqa: E402
from gaitbounce.model.evaluator import EvaluatorSettings  # noqa: E402
from gaitbounce.model.objectives import OBJECTIVE_SCALES  # noqa: E402
from gaitbounce.model.parallel import ParallelEvaluator  # noqa: E402
from gaitbounce.reference import NaiveEvaluator  # noqa: E402
from gaitbounce.sensing.noise import NoiseSettings  # noqa: E402
from gaitbounce.sensing.separability import (  # noqa: E402
    CLASSIFICATION_TRIALS,
    classification_fitness,
)
from gaitbounce.sensing.trial_reference import classification_fitness_loop  # noqa: E402


def emit(**fields):
    print(json.dumps(fields), flush=True)
    return fields


def best_time(fn, repeats, clock=time.process_time):
    """Best of `repeats` runs. CPU time by default: this process runs on one core, so its CPU
    time is the per-core cost and is not inflated by other programs sharing the machine."""
    best = float("inf")
    for _ in range(repeats):
        start = clock()
        fn()
        best = min(best, clock() - start)
    return best


class _PinnedWorkers:
    """One forked process per core, each evaluating its own part when told (wall seconds back)."""

    def __init__(self, evaluator, parts, cpus):
        self.links = []
        for cpu, part in zip(cpus, parts, strict=False):
            go_r, go_w = os.pipe()
            done_r, done_w = os.pipe()
            if os.fork() == 0:  # child: pin, warm up, then evaluate on every "g"
                os.sched_setaffinity(0, {cpu})
                evaluator.evaluate(part)
                while os.read(go_r, 1) == b"g":
                    start = time.perf_counter()
                    evaluator.evaluate(part)
                    os.write(done_w, struct.pack("d", time.perf_counter() - start))
                os._exit(0)
            self.links.append((go_w, done_r))

    def run(self, which):
        """Start the workers `which` at once; their wall times, s."""
        for k in which:
            os.write(self.links[k][0], b"g")
        return [struct.unpack("d", os.read(self.links[k][1], 8))[0] for k in which]

    def close(self):
        for go_w, _ in self.links:
            os.write(go_w, b"q")
        while True:
            try:
                os.wait()
            except ChildProcessError:
                break


def best_wall(fn, repeats):
    return best_time(fn, repeats, time.perf_counter)


def peak_mb(fn):
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})

    robot = gb.Robot.default()
    soils = gb.default_soils()
    cull = make_culler(robot)
    evaluator = gb.Evaluator(robot, soils, cull=cull)
    rng = np.random.default_rng(2026)
    sizes = (64, 1024, 4096) if args.quick else (64, 256, 1024, 2048, 4096)
    population = {n: gb.random_genomes(robot, n, rng) for n in sizes}
    evaluator.evaluate(population[sizes[0]])  # warm caches (checker, transform matrices)

    # Naive reference on a small population: same values, and its cost per gait.
    naive = NaiveEvaluator(robot, soils)
    small = population[64][:32]
    start = time.process_time()
    reference = [naive.evaluate_one(g) for g in small]
    naive_s = (time.process_time() - start) / len(small)
    fast = evaluator.evaluate(small).objectives
    # relative difference, against the objective's typical magnitude where the value is zero
    # up to rounding (a closed cycle whose tip never lifts off travels y_N - y_0 = 0)
    worst = max(
        abs(fast[key][i] - reference[i][key]) / max(abs(reference[i][key]), OBJECTIVE_SCALES[key])
        for i in range(len(small))
        for key in fast
    )
    assert worst < 1e-9, f"fast path disagrees with the naive reference (relative {worst:.2e})"
    emit(kind="naive", gaits=len(small), us_per_gait=naive_s * 1e6, max_relative_diff=worst)

    samples = evaluator.evaluate(population[1024], keep_intermediates=True).trajectory.lengths
    emit(kind="samples", mean_samples_per_gait=float(samples.mean()), max=int(samples.max()))

    results = {}
    for n in sizes:
        genomes = population[n]
        seconds = best_time(lambda g=genomes: evaluator.evaluate(g), args.repeats)
        cull_s = best_time(lambda g=genomes: cull(g), args.repeats)
        memory = peak_mb(lambda g=genomes: evaluator.evaluate(g))
        results[n] = emit(
            kind="size",
            population=n,
            gaits_per_s=n / seconds,
            us_per_gait=seconds / n * 1e6,
            cull_share=cull_s / seconds,
            ratio_vs_naive=naive_s / (seconds / n),
            peak_mem_mb=memory,
        )

    # Linear cost: twice the soils, twice the sampling rate (population 1,024).
    genomes = population[1024]
    base = results[1024]["us_per_gait"]
    library = gb.load_soils()
    twelve = [s for key, s in library.items() if not s.rigid][:12]
    for label, ev in (
        ("12 soils", gb.Evaluator(robot, twelve, cull=cull)),
        ("100 Hz", gb.Evaluator(robot, soils, EvaluatorSettings(sample_rate_hz=100.0), cull=cull)),
    ):
        ev.evaluate(genomes[:64])
        seconds = best_time(lambda e=ev: e.evaluate(genomes), args.repeats)
        emit(
            kind="scaling",
            change=label,
            us_per_gait=seconds / 1024 * 1e6,
            vs_default=seconds / 1024 * 1e6 / base,
        )

    # Samples per second through the whole pipeline at a high rate (cost per sample, not per gait).
    dense = gb.Evaluator(robot, soils, EvaluatorSettings(sample_rate_hz=400.0), cull=cull)
    dense_samples = dense.evaluate(genomes, keep_intermediates=True).trajectory.lengths.sum()
    seconds = best_time(lambda: dense.evaluate(genomes), args.repeats)
    default_sps = results[1024]["gaits_per_s"] * float(samples.mean())
    emit(kind="samples_per_s", default_rate=default_sps, at_400_hz=float(dense_samples / seconds))

    # GA bookkeeping (selection, crossover, mutation incl. start moves, survival) against the
    # evaluation (with culling) of a generation, population 1,024, scalar and NSGA-II modes.
    checks = [0.0]  # CPU seconds in the start moves' collision checks (a model call)

    def free(q):
        start = time.process_time()
        ok = ~np.asarray(collides_exact(robot, q), dtype=bool)
        checks[0] += time.process_time() - start
        return ok

    objective = gb.scalar_fitness
    for label, columns in (("scalar", 1), ("nsga2", 3)):
        ga = GeneticAlgorithm(
            GASettings(population=1024),
            np.random.default_rng(5),
            lambda count, r: population[1024][:count],
            StartMutation(robot, 3, free),
            None,
            n_objectives=columns,
        )
        book = ev_s = 0.0
        # Six generations counted after two that are not: the initial population, and the first
        # breeding, whose first calls load the compiled operators from numba's cache.
        for generation in range(8):
            if generation == 2:
                checks[0] = 0.0
            t0 = time.process_time()
            batch = ga.ask()
            t1 = time.process_time()
            evaluation = evaluator.evaluate(batch)
            t2 = time.process_time()
            fitness = objective(evaluation.objectives, "disc+distance")
            if columns > 1:
                fitness = np.stack(
                    [fitness, -evaluation.objectives["distance"], evaluation.objectives["energy"]],
                    axis=1,
                )
            ga.tell(fitness, evaluation.genomes)
            t3 = time.process_time()
            if generation >= 2:
                book += (t1 - t0) + (t3 - t2)
                ev_s += t2 - t1
        emit(
            kind="ga_bookkeeping",
            mode=label,
            share_of_generation=book / (book + ev_s),
            start_move_collision_checks_share=checks[0] / (book + ev_s),
        )

    # Two workers (both cores) on the largest population.
    os.sched_setaffinity(0, set(cpus))
    two = None
    if len(cpus) >= 2:
        big = population[sizes[-1]]
        with ParallelEvaluator(evaluator, workers=2) as parallel:
            parallel.evaluate(big)
            same = np.array_equal(
                parallel.evaluate(big).objectives["discriminability"],
                evaluator.evaluate(big).objectives["discriminability"],
            )
            two_s = best_time(lambda: parallel.evaluate(big), args.repeats, time.perf_counter)
        one_s = best_time(lambda: evaluator.evaluate(big), args.repeats, time.perf_counter)
        # What the machine allows: two pinned processes evaluating one half each at once, with
        # no data exchanged (same processes every time, no fork in the timing), against one
        # process evaluating the whole population. On this VM two busy cores slow each other
        # down (each half takes longer than alone), which no division of the work avoids.
        workers = _PinnedWorkers(evaluator, np.array_split(big, 2), cpus)
        alone = min(workers.run([0])[0] for _ in range(args.repeats))
        together = min(max(workers.run([0, 1])) for _ in range(args.repeats))
        workers.close()
        two = emit(
            kind="two_workers",
            population=len(big),
            speedup=one_s / two_s,
            identical=same,
            independent_processes_speedup=one_s / together,
            half_alone_vs_together=alone / together,
        )

    classify = _classification_fitness(robot, soils, cull, population[1024], args.quick)
    closed = _closed_cycles(robot, soils, cull, population[1024], results[1024], args.repeats)
    evolve = _evolve_workers(cpus, args.quick) if len(cpus) >= 2 else {}
    study = _classify_study(cpus[0])
    start = _start_times()

    emit(
        classify_fitness_gaits_per_s=classify["gaits_per_s"],
        classify_fitness_ratio_vs_loop=classify["ratio_vs_loop"],
        closed_gaits_per_s=closed["gaits_per_s"],
        workers2_speedup=evolve.get("speedup"),
        classify_study_s=study["wall_s"],
        warm_cli_s=start.get("warm_cli_s"),
        cold_cli_s=start.get("cold_cli_s"),
        gaits_per_s=results[1024]["gaits_per_s"],
        samples_per_s=max(default_sps, float(dense_samples / seconds)),
        ratio_vs_naive=results[1024]["ratio_vs_naive"],
        peak_mem_mb_4096=results[sizes[-1]]["peak_mem_mb"],
        two_worker_speedup=None if two is None else two["speedup"],
        mean_samples_per_gait=float(samples.mean()),
    )


def _classification_fitness(robot, soils, cull, genomes, quick):
    """The classification objective (16 trials x 3 cycles per soil, default noise) on one core.

    Its whole cost per gait (the evaluation with the per-sample contact data, as evolve asks for
    it, and the fitness), the fitness alone, and the straightforward loop over trial cycles (on
    the evaluation with intermediates it needs) on the same population, with the same values.
    """
    evaluator = gb.Evaluator(robot, soils, cull=cull)
    noise = NoiseSettings()
    evaluation = evaluator.evaluate(genomes[:64], keep_samples=True)
    classification_fitness(evaluator, evaluation, noise, seed=0)  # compiled code from the cache

    def whole():  # what `evolve --objective classification` computes per generation
        ev = evaluator.evaluate(genomes, keep_samples=True)
        return ev, classification_fitness(evaluator, ev, noise, seed=0)

    repeats = 1 if quick else 3
    seconds = best_time(whole, repeats)
    evaluation, fast = whole()
    fitness_s = best_time(lambda: classification_fitness(evaluator, evaluation, noise), repeats)
    samples_s = best_time(lambda: evaluator.evaluate(genomes, keep_samples=True), repeats)
    eval_s = best_time(lambda: evaluator.evaluate(genomes, keep_intermediates=True), repeats)
    looped = genomes[:256] if quick else genomes
    loop_evaluation = evaluator.evaluate(looped, keep_intermediates=True)
    start = time.process_time()
    loop = classification_fitness_loop(evaluator, loop_evaluation, noise, CLASSIFICATION_TRIALS)
    loop_s = time.process_time() - start + eval_s * len(looped) / len(genomes)
    worst = float(np.max(np.abs(fast[: len(looped)] - loop) / np.maximum(np.abs(loop), 1e-300)))
    assert worst < 1e-9, f"the compiled objective disagrees with the loop ({worst:.2e})"
    per_gait = seconds / len(genomes)
    ceiling = _spectrum_product_ceiling(evaluation, noise, repeats)
    return emit(
        kind="classification_fitness",
        population=len(genomes),
        trials_per_soil=CLASSIFICATION_TRIALS,
        cycles_per_trial=noise.cycles,
        gaits_per_s=1.0 / per_gait,
        us_per_gait=per_gait * 1e6,
        fitness_only_us_per_gait=fitness_s / len(genomes) * 1e6,
        evaluation_with_samples_us_per_gait=samples_s / len(genomes) * 1e6,
        evaluation_with_intermediates_us_per_gait=eval_s / len(genomes) * 1e6,
        loop_us_per_gait=loop_s / len(looped) * 1e6,
        ratio_vs_loop=loop_s / len(looped) / per_gait,
        max_relative_diff_vs_loop=worst,
        target_gaits_per_s=5000,
        **ceiling,
    )


def _spectrum_product_ceiling(evaluation, noise, repeats):
    """The objective's one unavoidable product, alone: F of every trial cycle of a gait (rows:
    trials x cycles x soils; columns: the cycle's samples; 256 real outputs) as one BLAS matrix
    product at the population's mean sample count, and the gaits/s it alone allows on one core
    (an upper bound on the whole objective's speed, whatever else is made faster)."""
    rows = CLASSIFICATION_TRIALS * noise.cycles * len(evaluation.soil_names)
    length = round(float(evaluation.samples.lengths.mean()))
    rng = np.random.default_rng(0)
    signal, transform = rng.random((rows, length)), rng.random((length, 256))
    out = np.empty((rows, 256))
    count = 200

    def products():
        for _ in range(count):
            np.dot(signal, transform, out=out)  # into one buffer, as the compiled loop reuses

    seconds = best_time(products, repeats) / count
    return dict(
        spectrum_product_rows=rows,
        spectrum_product_samples=length,
        spectrum_product_us_per_gait=seconds * 1e6,
        spectrum_product_gmac_per_s=rows * length * 256 / seconds / 1e9,
        spectrum_product_ceiling_gaits_per_s=1.0 / seconds,
    )


def _closed_cycles(robot, soils, cull, genomes, default, repeats):
    """Closed cycles (the default: return segment, tip-shape contact, exact culling) against
    open ones: gaits/s and samples per gait."""
    closed = gb.Evaluator(robot, soils, cull=cull)
    opened = gb.Evaluator(robot, soils, EvaluatorSettings(cycle="open"), cull=cull)
    opened.evaluate(genomes[:64])
    open_s = best_time(lambda: opened.evaluate(genomes), repeats)
    samples = {
        name: float(ev.evaluate(genomes, keep_intermediates=True).trajectory.lengths.mean())
        for name, ev in (("closed", closed), ("open", opened))
    }
    return emit(
        kind="closed_cycles",
        population=len(genomes),
        gaits_per_s=default["gaits_per_s"],
        open_gaits_per_s=len(genomes) / open_s,
        samples_per_gait_closed=samples["closed"],
        samples_per_gait_open=samples["open"],
        us_per_sample_closed=default["us_per_gait"] / samples["closed"],
        us_per_sample_open=open_s / len(genomes) * 1e6 / samples["open"],
        target_gaits_per_s=30000,
    )


def _evolve_workers(cpus, quick, runs=3):
    """`gaitbounce evolve --workers 1` and `2` at population 1,024, wall time on both cores:
    the whole command and its generations (timings.csv), each the best of `runs` runs (this
    shared VM's two cores vary from run to run), with identical output files."""
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    os.sched_setaffinity(0, set(cpus))
    found = {}
    for objective, generations in (("discriminability", 8), ("classification", 3)):
        walls = {}
        with tempfile.TemporaryDirectory() as tmp:
            for workers in (1, 2):
                out = Path(tmp) / f"w{workers}"
                argv = [sys.executable, "-m", "gaitbounce", "evolve", "--objective", objective,
                        "--population", "1024", "--generations", str(generations), "--seed", "1",
                        "--out", str(out), "--no-progress", "--no-figures", "--force",
                        "--workers", str(workers)]  # fmt: skip
                times = []
                for _ in range(1 if quick else runs):
                    start = time.perf_counter()
                    subprocess.run(argv, check=True, capture_output=True)
                    wall = time.perf_counter() - start
                    rows = (out / "timings.csv").read_text().split()[1:]
                    loop = float(rows[-1].split(",")[1]) - float(rows[0].split(",")[1])
                    times.append((wall, loop))
                walls[workers] = (min(t[0] for t in times), min(t[1] for t in times))
            same = all(
                (Path(tmp) / "w1" / name).read_bytes() == (Path(tmp) / "w2" / name).read_bytes()
                for name in ("history.csv", "evaluations.csv", "best_gait.json")
            )
        found[objective] = emit(
            kind="evolve_workers",
            objective=objective,
            population=1024,
            generations=generations,
            wall_s_1=walls[1][0],
            wall_s_2=walls[2][0],
            speedup=walls[1][0] / walls[2][0],
            generations_speedup=walls[1][1] / walls[2][1],
            identical=same,
            target=1.7,
        )
        if quick:
            break
    return found["discriminability"]


def _classify_study(cpu):
    """`gaitbounce classify-study` at its defaults (swimming and probe, 5 test seeds, 7 noise
    levels, 3 noise models, 100 + 100 trials per soil) on one core, wall time."""
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "gaitbounce", "classify-study", "--out", tmp],
            check=True,
            capture_output=True,
            preexec_fn=lambda: os.sched_setaffinity(0, {cpu}),
        )
        wall = time.perf_counter() - start
    return emit(kind="classify_study", defaults=True, cores=1, wall_s=wall, target_s=30)


def _start_times():
    """warm and cold `gaitbounce evaluate swimming` (scripts/bench_start.py)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).with_name("bench_start.py")
    if not path.exists():
        return {}
    spec = importlib.util.spec_from_file_location("bench_start", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return emit(kind="start", **module.measure_start(path.resolve().parents[1]))


if __name__ == "__main__":
    main()
