"""The evaluation protocol: information ceiling, intervals, paired test, seed spaces, objective."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.stats

from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import default_soils, get_soil
from gaitbounce.sensing.ceiling import ceiling_accuracy, wilson_interval
from gaitbounce.sensing.classify import classify_gait, classify_trials
from gaitbounce.sensing.noise import NoiseSettings, simulate_trials, trial_seed
from gaitbounce.sensing.separability import (
    CLASSIFICATION_SEED,
    CLASSIFICATION_TRIALS,
    classification_error_bound,
    classification_fitness,
)
from gaitbounce.sensing.study import mcnemar_exact, t_interval


# ------------------------------------------------------------------ the information ceiling
def test_the_ceiling_of_two_soils_a_stiffness_factor_apart_is_the_bayes_rate(robot):
    """Same n, k differing by e^0.2, log-normal stiffness sigma 0.1: the log-sinkage of the two
    soils' patches are Gaussians 0.2 / 0.1 = 2 standard deviations apart at every load, so the
    Bayes rule is right with probability Phi(1) = 0.8413."""
    sand = get_soil("dry_sand_lll")
    stiffer = replace(sand, name="stiffer sand", k_c=sand.k_c * math.exp(0.2),
                      k_phi=sand.k_phi * math.exp(0.2))  # fmt: skip
    noise = NoiseSettings(soil_model="stiffness", soil_variability=0.1)
    result = ceiling_accuracy(robot, [sand, stiffer], noise, draws=4000, seed=3)
    assert result["accuracy"] == pytest.approx(scipy.stats.norm.cdf(1.0), abs=0.015)
    assert result["ci95"][0] < result["accuracy"] < result["ci95"][1]
    assert len(result["loads_n"]) == 12
    assert result["loads_n"][-1] == pytest.approx(0.5 * 0.74 * 9.81, rel=1e-3)  # m g / 2
    assert 1.0 < result["loads_n"][0] < 2.0  # the least load of a fingertip in contact


def test_the_contact_load_range_holds_every_load_of_a_pose_in_contact(robot):
    from gaitbounce.model.gait import joint_limits_deg
    from gaitbounce.sensing.ceiling import contact_load_range

    least, top = contact_load_range(robot)
    low, high = joint_limits_deg(robot)
    q = np.radians(np.random.default_rng(4).uniform(low, high, (20000, 3)))
    touching = robot.contact_point(q)[:, 2] < -robot.params.body_radius_m
    load = robot.fingertip_load(q[touching])
    assert load.min() >= least - 0.02  # the grid's minimum, within its resolution
    assert load.max() <= top + 1e-12 and top == pytest.approx(0.5 * 0.74 * 9.81, rel=1e-3)
    assert 1.0 < least < 2.0  # Eq. 2: a tip far ahead of the centre of mass carries least


def test_the_ceiling_of_the_default_soils_under_each_soil_model(robot):
    soils = default_soils()
    independent = ceiling_accuracy(robot, soils, NoiseSettings(soil_model="independent"))
    stiffness = ceiling_accuracy(robot, soils, NoiseSettings(soil_model="stiffness"))
    assert 0.88 < independent["accuracy"] < 0.94  # neighbours overlap even when read exactly
    assert stiffness["accuracy"] > 0.995


# ------------------------------------------------------------------ statistics
def test_wilson_interval_matches_the_textbook_case():
    low, high = wilson_interval(8, 10)  # Newcombe (1998), 95 %: 0.490 to 0.943
    assert low == pytest.approx(0.4902, abs=1e-4) and high == pytest.approx(0.9433, abs=1e-4)


def test_exact_mcnemar_matches_the_binomial_sum_by_hand():
    # b = 10, c = 2: p = 2 * (C(12,0) + C(12,1) + C(12,2)) / 2^12 = 2 * 79 / 4096
    assert mcnemar_exact(10, 2) == pytest.approx(158 / 4096, rel=1e-12)
    assert mcnemar_exact(2, 10) == mcnemar_exact(10, 2)
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(5, 5) == pytest.approx(1.0)


def test_t_interval_matches_scipy():
    values = [0.90, 0.92, 0.95, 0.91, 0.93]
    low, high = t_interval(values)
    expected = scipy.stats.t.interval(
        0.95, 4, loc=np.mean(values), scale=np.std(values, ddof=1) / math.sqrt(5)
    )
    assert (low, high) == pytest.approx(expected, rel=1e-12)
    assert t_interval([0.5]) == (0.5, 0.5)


# ------------------------------------------------------------------ seed spaces
def test_ga_trials_and_test_trials_never_share_a_seed(robot):
    ga = {tuple(trial_seed("ga", s).generate_state(4)) for s in range(2000)}
    test = {tuple(trial_seed("test", s).generate_state(4)) for s in range(2000)}
    assert len(ga) == len(test) == 2000 and not ga & test
    # The GA's objective draws from the "ga" space ...
    evaluator = Evaluator(robot, default_soils())
    genome = Gait.preset("swimming", robot).genome
    evaluation = evaluator.evaluate(genome, keep_intermediates=True)
    rng = np.random.default_rng(trial_seed("ga", CLASSIFICATION_SEED))
    trials = simulate_trials(evaluator, genome, NoiseSettings(), CLASSIFICATION_TRIALS, rng)
    np.testing.assert_array_equal(
        classification_fitness(evaluator, evaluation), classification_error_bound(trials.spectra)
    )
    # ... and classify_gait (and so classify and classify-study) from the "test" space.
    noise = NoiseSettings()
    train_ss, test_ss = trial_seed("test", 4).spawn(2)
    train = simulate_trials(evaluator, genome, noise, 10, np.random.default_rng(train_ss))
    test = simulate_trials(evaluator, genome, noise, 10, np.random.default_rng(test_ss))
    expected = classify_trials(train, test)
    got = classify_gait(evaluator, genome, noise, 10, seed=4)
    np.testing.assert_array_equal(got.correct, expected.correct)


# ------------------------------------------------------------------ the objective
def test_the_error_bound_of_two_gaussian_soils_is_phi_of_half_their_distance():
    """One bin, two soils: values -a, +a around 0 and around d. The pooled (ML) variance is a^2,
    the Mahalanobis distance d / a, and each soil is mistaken with probability Phi(-d / 2a)."""
    a, d = 0.5, 1.3
    spectra = np.array([[[-a], [d - a]], [[a], [d + a]]])[:, :, None, :]  # (N=2, T=2, P=1, K=1)
    bound = classification_error_bound(spectra)
    assert bound == pytest.approx([scipy.stats.norm.cdf(-d / (2 * a))], rel=1e-9)


def test_the_error_bound_is_chance_for_alike_soils_and_zero_for_noise_free_distinct_ones():
    rng = np.random.default_rng(1)
    same = np.repeat(rng.standard_normal((6, 1, 1, 4)), 3, axis=1)  # 3 soils, the same trials
    assert classification_error_bound(same) == pytest.approx([2 / 3])  # clipped at chance
    distinct = np.broadcast_to(np.arange(3.0)[None, :, None, None], (4, 3, 1, 2))
    assert classification_error_bound(distinct) == pytest.approx([0.0])


def test_the_classification_objective_ranks_a_gait_in_the_air_last(robot):
    evaluator = Evaluator(robot, default_soils())
    still = np.zeros(27, dtype=np.int64)
    still[:3] = Gait.preset("probe", robot).genome[:3]  # probe's start, in the air
    genomes = np.stack([Gait.preset("swimming", robot).genome, still])
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    swimming, in_air = classification_fitness(evaluator, evaluation)
    assert in_air == pytest.approx(5 / 6, abs=0.02)  # its soils look alike: chance error
    assert swimming < 0.01


def test_an_evolved_classification_gait_scores_as_its_objective_says(tmp_path):
    import json

    from gaitbounce.cli import main

    out = tmp_path / "run"
    argv = ["evolve", "--objective", "classification", "--population", "8", "--generations", "1"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    gait = Gait.from_json(out / "best_gait.json")
    from gaitbounce.model.robot import Robot

    evaluator = Evaluator(Robot.default(), default_soils())
    evaluation = evaluator.evaluate(gait.genome, keep_intermediates=True)
    recorded = json.loads((out / "best_gait.json").read_text())["metadata"]["fitness"]
    assert recorded == pytest.approx(list(classification_fitness(evaluator, evaluation)), rel=1e-9)
