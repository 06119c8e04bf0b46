"""The batched fast path (Evaluator + culling, parallel chunks) against the naive reference."""

import numpy as np
import pytest

from gaitbounce.collision.cull import RETURN_SUFFIX, cull_genomes, make_culler
from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.parallel import ParallelEvaluator
from gaitbounce.model.soils import default_soils
from gaitbounce.reference import NaiveEvaluator


@pytest.fixture(scope="module")
def setup(robot):
    soils = default_soils()
    # starts from the box of before run format 3, where these seeds' gaits exercise every cull
    box = ((-0.100, -0.060), (0.030, 0.080), (-0.047, -0.041))
    genomes = random_genomes(robot, 40, np.random.default_rng(11), region_m=box)
    # Large deltas (as in tests/test_collision.py): some returns to the start collide.
    genomes[:12, 3:] = np.random.default_rng(2).integers(-40, 41, size=(12, 24))
    genomes = np.vstack([genomes, Gait.preset("swimming", robot).genome])
    return soils, genomes


@pytest.mark.parametrize(
    ("cycle", "contact"), [("closed", "tip_shape"), ("open", "tip_shape"), ("closed", "point")]
)
def test_fast_path_matches_the_naive_pinocchio_loop_gait_by_gait(robot, setup, cycle, contact):
    soils, genomes = setup
    settings = EvaluatorSettings(cycle=cycle, contact=contact)
    closed = cycle == "closed"
    culler = make_culler(robot, closed=closed)
    fast = Evaluator(robot, soils, settings, cull=culler).evaluate(genomes)
    naive = NaiveEvaluator(robot, soils, settings)
    culled = np.array([naive.cull_genome(g) for g in genomes])
    assert np.array_equal(fast.genomes, culled)
    assert (culled != genomes).any()  # the batch does exercise culling
    reasons = cull_genomes(robot, genomes, closed=closed).culled_by
    assert (np.char.endswith(reasons, RETURN_SUFFIX).sum() > 0) == closed  # and the return
    for i, genome in enumerate(genomes):
        expected = naive.evaluate_one(genome)
        for key, value in expected.items():
            assert fast.objectives[key][i] == pytest.approx(value, rel=1e-9, abs=1e-15), (i, key)


def test_parallel_chunks_give_identical_values_in_population_order(robot, setup):
    soils, genomes = setup
    evaluator = Evaluator(robot, soils)
    whole = evaluator.evaluate(genomes)
    with ParallelEvaluator(evaluator, workers=2, min_chunk=4) as parallel:
        split = parallel.evaluate(genomes)
    assert np.array_equal(split.genomes, whole.genomes)
    for key, value in whole.objectives.items():
        assert np.array_equal(split.objectives[key], value), key  # bit for bit


def test_parallel_ik_and_random_starts_are_those_of_one_process(robot, setup):
    evaluator = Evaluator(robot, setup[0])
    targets = np.random.default_rng(3).uniform([-0.2, -0.1, -0.06], [0.0, 0.15, -0.03], (90, 3))
    whole = robot.inverse_kinematics_batch(targets)
    with ParallelEvaluator(evaluator, workers=2, min_chunk=4) as parallel:
        split = parallel.inverse_kinematics(targets)
        starts = random_genomes(
            robot, 60, np.random.default_rng(8), inverse_kinematics=parallel.inverse_kinematics
        )
    assert 0.1 < whole[1].mean() < 0.9  # targets in and out of reach
    for a, b in zip(whole, split, strict=True):
        assert np.array_equal(a, b)  # bit for bit
    assert np.array_equal(starts, random_genomes(robot, 60, np.random.default_rng(8)))


@pytest.mark.parametrize("workers", [0, -1, 2.5, True, 10_000])
def test_parallel_rejects_a_bad_worker_count(robot, setup, workers):
    with pytest.raises(ConfigError, match="workers"):
        ParallelEvaluator(Evaluator(robot, setup[0]), workers=workers)
