"""The evaluation protocol: information ceiling, intervals, paired test, seed spaces, objective."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.stats

from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import default_soils, get_soil
from gaitbounce.sensing.ceiling import ceiling_accuracy, wilson_interval
from gaitbounce.sensing.classify import classify_gait, classify_trials
from gaitbounce.sensing.noise import NoiseSettings, simulate_trials, trial_seed
from gaitbounce.sensing.separability import (
    CLASSIFICATION_TRIALS,
    classification_error_bound,
    classification_fitness,
    min_mahalanobis,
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
    result = ceiling_accuracy(robot, [sand, stiffer], noise, draws=20000, seed=3)
    assert result["accuracy"] == pytest.approx(scipy.stats.norm.cdf(1.0), abs=0.006)  # 3.5 sd
    assert result["ci95"][0] < result["accuracy"] < result["ci95"][1]


def test_the_independent_ceiling_of_two_soils_is_their_overlap_by_hand(robot):
    """Same k, n of 1.0 and 1.1, +-10 %: n alone decides (k's density is the same for both);
    n ~ U(0.9, 1.1) and U(0.99, 1.21) overlap on [0.99, 1.1], where the denser one (the first,
    1 / 0.2 against 1 / 0.22) wins: the second soil is lost there, a fraction 0.11 / 0.22 = 0.5
    of its patches, so the Bayes accuracy is (1 + 0.5) / 2 = 0.75."""
    sand = get_soil("dry_sand_lll")
    one, other = replace(sand, name="one", n=1.0), replace(sand, name="other", n=1.1)
    noise = NoiseSettings(soil_model="independent", soil_variability=0.1)
    result = ceiling_accuracy(robot, [one, other], noise, draws=20000, seed=1)
    assert result["accuracy"] == pytest.approx(0.75, abs=0.006)


def test_a_walking_trial_of_three_patches_is_wrong_only_when_all_three_overlap(robot):
    """The two soils above, three independent patches per trial: the first soil is always right
    (no patch of it is impossible for it and, in the overlap, it is the denser); the second is
    lost only when all three of its patches fall in the overlap, 0.5^3, so the Bayes accuracy
    on the product of the likelihoods is (1 + 1 - 0.125) / 2 = 0.9375."""
    sand = get_soil("dry_sand_lll")
    one, other = replace(sand, name="one", n=1.0), replace(sand, name="other", n=1.1)
    noise = NoiseSettings(soil_model="independent", soil_variability=0.1)
    result = ceiling_accuracy(robot, [one, other], noise, draws=20000, seed=1, patches=3)
    assert result["accuracy"] == pytest.approx(0.9375, abs=0.005)
    assert result["patches"] == 3
    with pytest.raises(ConfigError, match="patches"):
        ceiling_accuracy(robot, [one, other], noise, draws=100, patches=0)


def test_the_ceiling_of_the_default_soils_under_each_soil_model(robot):
    soils = default_soils()
    independent = ceiling_accuracy(robot, soils, NoiseSettings(soil_model="independent"))
    stiffness = ceiling_accuracy(robot, soils, NoiseSettings(soil_model="stiffness"))
    assert independent["accuracy"] == pytest.approx(0.925, abs=0.004)  # neighbours overlap
    assert stiffness["accuracy"] == 1.0  # the six soils' n all differ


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
    # and scipy's exact binomial test on the discordant pairs of fixed tables
    for b, c in ((10, 2), (16, 7), (3, 0), (450, 560), (0, 9)):
        expected = scipy.stats.binomtest(min(b, c), b + c, 0.5).pvalue
        assert mcnemar_exact(b, c) == pytest.approx(expected, rel=1e-9)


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
    rng = np.random.default_rng(trial_seed("ga", 3))  # the run's seed, 3 here
    trials = simulate_trials(evaluator, genome, NoiseSettings(), CLASSIFICATION_TRIALS, rng)
    np.testing.assert_allclose(  # the compiled path (tests/test_trial_kernel.py), to rounding
        classification_fitness(evaluator, evaluation, seed=3, unit="cycle"),
        -min_mahalanobis(trials.spectra),
        rtol=1e-9,
    )
    # The default unit is the trial: rows r C + c averaged over the C = 3 cycles of trial r.
    means = trials.spectra.reshape(CLASSIFICATION_TRIALS, 3, *trials.spectra.shape[1:]).mean(1)
    np.testing.assert_allclose(
        classification_fitness(evaluator, evaluation, seed=3), -min_mahalanobis(means), rtol=1e-9
    )
    with pytest.raises(ConfigError, match="unit"):
        classification_fitness(evaluator, evaluation, seed=3, unit="soil")
    # ... and classify_gait (and so classify and classify-study) from the "test" space.
    noise = NoiseSettings()
    train_ss, test_ss = trial_seed("test", 4).spawn(2)
    train = simulate_trials(evaluator, genome, noise, 10, np.random.default_rng(train_ss))
    test = simulate_trials(evaluator, genome, noise, 10, np.random.default_rng(test_ss))
    expected = classify_trials(train, test)
    got = classify_gait(evaluator, genome, noise, 10, seed=4)
    np.testing.assert_array_equal(got.correct, expected.correct)


# ------------------------------------------------------------------ the objective
def test_the_distance_and_error_bound_of_two_gaussian_soils_by_hand():
    """One bin, two soils: values -a, +a around 0 and around d. The pooled (ML) variance is a^2,
    the Mahalanobis distance d / a, and each soil is mistaken with probability Phi(-d / 2a)."""
    a, d = 0.5, 1.3
    spectra = np.array([[[-a], [d - a]], [[a], [d + a]]])[:, :, None, :]  # (N=2, T=2, P=1, K=1)
    assert min_mahalanobis(spectra) == pytest.approx([d / a], rel=1e-9)
    bound = classification_error_bound(spectra)
    assert bound == pytest.approx([scipy.stats.norm.cdf(-d / (2 * a))], rel=1e-9)


def test_the_closest_pair_decides_the_separation():
    # three soils on a line at 0, 1 and 5 (unit within-soil spread): D_min is the 0-1 pair's
    offsets = np.array([-1.0, 1.0])[:, None, None, None]
    spectra = offsets + np.array([0.0, 1.0, 5.0])[None, :, None, None]  # (2, 3, 1, 1)
    assert min_mahalanobis(spectra) == pytest.approx([1.0], rel=1e-9)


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
    # In the air the soils differ only by the trials' noise: about one spread apart at most.
    assert -in_air < 1.5
    assert -swimming > 5 * -in_air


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
    expected = classification_fitness(evaluator, evaluation, seed=0)  # the run's seed
    assert recorded == pytest.approx(list(expected), rel=1e-9)


# ------------------------------------------------------------------ reproducibility
def test_the_objective_and_the_classifier_do_not_depend_on_the_blas_thread_count(tmp_path):
    """OpenBLAS splits products by thread count; one pinned thread gives the same bits under
    OPENBLAS_NUM_THREADS=1 and 2 (the objective differed in its 16th digit before)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "bits.py"
    script.write_text(
        "import numpy as np\n"
        "from gaitbounce.model.robot import Robot\n"
        "from gaitbounce.model.gait import Gait\n"
        "from gaitbounce.model.evaluator import Evaluator\n"
        "from gaitbounce.model.soils import default_soils\n"
        "from gaitbounce.sensing.classify import classify_gait\n"
        "from gaitbounce.sensing.noise import NoiseSettings\n"
        "from gaitbounce.sensing.separability import classification_fitness\n"
        "robot = Robot.default()\n"
        "evaluator = Evaluator(robot, default_soils())\n"
        "genomes = np.stack([Gait.preset(p, robot).genome for p in ('swimming', 'probe')])\n"
        "evaluation = evaluator.evaluate(genomes, keep_intermediates=True)\n"
        "fitness = classification_fitness(evaluator, evaluation, trials=4, seed=0)\n"
        "result = classify_gait(evaluator, genomes[0], NoiseSettings(), 8, 0)\n"
        "print(fitness.tobytes().hex(), result.correct.tobytes().hex())\n"
    )
    outputs = set()
    for threads in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads}
        run = subprocess.run(
            [sys.executable, str(script)], env=env, capture_output=True, text=True, check=True
        )
        outputs.add(run.stdout)
    assert len(outputs) == 1


# ------------------------------------------------------------------ the support check
def test_the_unsupported_share_counts_contact_samples_clipped_at_half_the_weight(robot):
    from types import SimpleNamespace

    from gaitbounce.model.evaluator import ContactSamples
    from gaitbounce.sensing.separability import unsupported_fraction

    half = 0.5 * robot.params.weight_n
    evaluator = SimpleNamespace(robot=robot)
    below, above = -robot.params.body_radius_m - 0.001, 0.0  # contact: below the resting ground
    evaluation = SimpleNamespace(
        samples=ContactSamples(
            tip_y_m=np.zeros((2, 5)),
            tip_z_m=np.array([[below, below, below, above, below], [above] * 5]),
            load_n=np.array([[half, 0.5 * half, half, 0.0, half], [0.0] * 5]),
            lengths=np.array([4, 4]),  # sample 4 is padding: not counted
            sample_interval_s=np.array([0.02, 0.02]),
            closed=True,
        )
    )
    assert unsupported_fraction(evaluator, evaluation) == pytest.approx([2 / 3, 0.0])  # type: ignore[arg-type]
    # Eq. 2 reaches W/2 exactly when the tip's lever from the back edge equals the COM's
    com = np.array([0.0, -0.09, -0.007])
    assert robot.load_from_points(np.array([-0.1, -0.09, -0.04]), com) == pytest.approx(half)


def test_a_gait_whose_body_leaves_its_back_edge_ranks_behind_every_supported_gait(robot):
    """GA seed 2's best gait of the unconstrained objective (MODEL_VERSION 5) spends half its
    contact with the tip behind the centre of mass; MuJoCo pitched it 19.7 deg RMS off."""
    evaluator = Evaluator(robot, default_soils())
    unsupported = [61, -19, 71, 22, -16, 1, 7, -15, -1, -6, -15, -8, -19, -20, 16, -2, 0, -1,
                   -8, -18, -25, -9, -23, 11, 11, 8, 3]  # fmt: skip
    genomes = np.stack([Gait.preset("probe", robot).genome, np.array(unsupported)])
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    from gaitbounce.sensing.separability import unsupported_fraction

    share = unsupported_fraction(evaluator, evaluation)
    assert share[0] == 0.0 and 0.4 < share[1] < 0.6
    probe, other = classification_fitness(evaluator, evaluation, trials=4)
    assert probe < 0.0 and other == share[1]
