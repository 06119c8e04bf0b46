"""The compiled classification objective (sensing/trial_kernel.py) against two independent forms.

1. `simulate_trials` + `min_mahalanobis`: the numpy model of every trial (all intermediate
   arrays, sklearn's Ledoit-Wolf on the 128 x 128 covariance).
2. `classification_fitness_loop`: a loop over trial cycles and soils through the public
   functions (the straightforward implementation `scripts/bench_eval.py` times it against).

Both must agree with it to 1e-9 relative on random gaits, both noise soil models, both units,
open and closed cycles and the paper's Eq. 4; and each gait's value must not depend on the
other gaits of its batch (bit for bit), which `--workers` relies on.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft

from gaitbounce.collision.cull import make_culler
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.kernel import resample_cycles
from gaitbounce.model.soils import default_soils
from gaitbounce.sensing.noise import NoiseSettings, simulate_trials, trial_seed
from gaitbounce.sensing.separability import (
    classification_fitness,
    min_mahalanobis,
    trial_separation,
)
from gaitbounce.sensing.trial_kernel import spectrum_matrix
from gaitbounce.sensing.trial_reference import classification_fitness_loop


@pytest.fixture(scope="module")
def population(robot):
    genomes = random_genomes(robot, 24, np.random.default_rng(11))
    presets = [Gait.preset(name, robot).genome for name in ("swimming", "probe")]
    return np.vstack([presets, genomes])


def test_the_spectrum_matrix_is_the_resampling_and_the_fft(robot):
    rng = np.random.default_rng(5)
    for length in (2, 17, 63, 300):
        signal = rng.normal(size=(3, length))
        bins = scipy.fft.rfft(resample_cycles(signal, np.full(3, length)), axis=-1)[:, :128]
        product = signal @ spectrum_matrix(length)
        np.testing.assert_allclose(product[:, :128], bins.real, atol=1e-13)
        np.testing.assert_allclose(product[:, 128:], bins.imag, atol=1e-13)


@pytest.mark.parametrize(
    ("soil_model", "unit", "cycle", "bounce_model"),
    [
        ("stiffness", "trial", "closed", "geometric"),
        ("stiffness", "cycle", "closed", "geometric"),
        ("independent", "trial", "closed", "geometric"),
        ("stiffness", "trial", "open", "paper"),
    ],
)
def test_the_compiled_separation_equals_the_numpy_model(
    robot, population, soil_model, unit, cycle, bounce_model
):
    settings = EvaluatorSettings(cycle=cycle, bounce_model=bounce_model)
    evaluator = Evaluator(robot, default_soils(), settings, cull=make_culler(robot))
    evaluation = evaluator.evaluate(population, keep_intermediates=True)
    noise = NoiseSettings(soil_model=soil_model)
    fast = trial_separation(
        evaluator, evaluation, noise, 6, np.random.default_rng(trial_seed("ga", 2)), unit
    )
    trials = simulate_trials(
        evaluator,
        evaluation.genomes,
        noise,
        6,
        np.random.default_rng(trial_seed("ga", 2)),
        evaluation,
    )
    spectra = trials.spectra
    if unit == "trial":
        spectra = spectra.reshape(6, noise.cycles, *spectra.shape[1:]).mean(axis=1)
    np.testing.assert_allclose(fast, min_mahalanobis(spectra), rtol=1e-9)


def test_the_compiled_fitness_equals_the_loop_over_trials(robot, population):
    evaluator = Evaluator(robot, default_soils(), cull=make_culler(robot))
    evaluation = evaluator.evaluate(population[:10], keep_intermediates=True)
    noise = NoiseSettings()
    fast = classification_fitness(evaluator, evaluation, noise, trials=16, seed=4)
    loop = classification_fitness_loop(evaluator, evaluation, noise, trials=16, seed=4)
    assert (fast < 0).sum() >= 3  # supported gaits with a real distance are among them
    np.testing.assert_allclose(fast, loop, rtol=1e-9)


def test_a_gaits_value_does_not_depend_on_its_batch(robot, population):
    evaluator = Evaluator(robot, default_soils(), cull=make_culler(robot))
    whole = evaluator.evaluate(population, keep_intermediates=True)
    together = classification_fitness(evaluator, whole, seed=1)
    for i in (0, 5, 17):
        alone = evaluator.evaluate(population[i], keep_intermediates=True)
        assert classification_fitness(evaluator, alone, seed=1)[0] == together[i]


def test_the_compiled_loops_samples_are_the_intermediates_contact_and_load(robot, population):
    evaluator = Evaluator(robot, default_soils(), cull=make_culler(robot))
    full = evaluator.evaluate(population, keep_intermediates=True)
    light = evaluator.evaluate(population, keep_samples=True)
    assert light.samples is not None and light.trajectory is None
    for key, value in evaluator.evaluate(population).objectives.items():
        np.testing.assert_array_equal(light.objectives[key], value)  # the same numbers
    assert full.trajectory is not None and full.contact_point is not None
    np.testing.assert_array_equal(light.samples.lengths, full.trajectory.lengths)
    np.testing.assert_array_equal(
        light.samples.sample_interval_s, full.trajectory.sample_interval_s
    )
    mask = full.trajectory.mask
    np.testing.assert_allclose(
        light.samples.tip_y_m[mask], full.contact_point[..., 1][mask], atol=1e-13
    )
    np.testing.assert_allclose(
        light.samples.tip_z_m[mask], full.contact_point[..., 2][mask], atol=1e-13
    )
    np.testing.assert_allclose(light.samples.load_n[mask], np.asarray(full.load)[mask], atol=1e-12)
    # ... so the objective is the same from either (the GA asks for the samples only).
    np.testing.assert_allclose(
        classification_fitness(evaluator, light, seed=5),
        classification_fitness(evaluator, full, seed=5),
        rtol=1e-9,
    )


@pytest.mark.parametrize(
    "noise",
    [
        NoiseSettings(soil_variability=0.0),
        NoiseSettings(sensor_noise_deg=0.0),
        NoiseSettings(timing_jitter_s=0.0, cycles=1),
        NoiseSettings(soil_model="independent", sensor_noise_deg=0.0),
    ],
    ids=["no-soil-variability", "no-sensor-noise", "no-jitter-one-cycle", "independent-only"],
)
def test_edge_cases_rigid_ground_a_motionless_gait_and_single_noise_sources(robot, noise):
    from gaitbounce.model.soils import load_soils

    library = load_soils()
    soils = [library["hard_floor"], *default_soils()[:3]]  # a rigid soil: no sinkage, ever
    evaluator = Evaluator(robot, soils, cull=make_culler(robot))
    genomes = random_genomes(robot, 6, np.random.default_rng(3))
    still = np.zeros((1, 27), dtype=np.int64)
    still[0, :3] = genomes[0, :3]  # no motion at all: a closed cycle of 2 samples
    evaluation = evaluator.evaluate(np.vstack([genomes, still]), keep_intermediates=True)
    assert evaluation.trajectory is not None and evaluation.trajectory.lengths[-1] == 2
    rng = np.random.default_rng(trial_seed("ga", 1))
    fast = trial_separation(evaluator, evaluation, noise, 4, rng)
    trials = simulate_trials(
        evaluator, evaluation.genomes, noise, 4, np.random.default_rng(trial_seed("ga", 1)),
        evaluation,
    )  # fmt: skip
    means = trials.spectra.reshape(4, noise.cycles, *trials.spectra.shape[1:]).mean(axis=1)
    np.testing.assert_allclose(fast, min_mahalanobis(means), rtol=1e-9)


def test_the_spectrum_matrix_grows_with_l_not_l_squared_and_is_cached():
    import tracemalloc

    from gaitbounce.sensing import trial_kernel

    tracemalloc.start()
    matrix = spectrum_matrix(20_000)  # a 5 kHz cycle: an L x L matrix would need 3.2 GB
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert matrix.shape == (20_000, 256) and peak < 20_000 * 256 * 8 * 6
    assert not matrix.flags.writeable and spectrum_matrix(20_000) is matrix
    assert trial_kernel.cached_matrix_bytes() <= trial_kernel.MATRIX_CACHE_BYTES
    single = spectrum_matrix(1)  # one sample: the constant's bin 0 only
    np.testing.assert_array_equal(single[0, 1:128], 0.0)
    assert single[0, 0] == 256.0


def test_without_soil_variability_the_nominal_soil_is_used_even_with_n_near_three(robot):
    from gaitbounce.model.soils import Soil

    near = Soil("near three", 2.9999995, 0.0, 1e20, 0.0, 0.0, "synthetic")  # capped when perturbed
    soils = [*default_soils()[:2], near]
    evaluator = Evaluator(robot, soils)
    genomes = np.stack([Gait.preset(name, robot).genome for name in ("swimming", "probe")])
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    noise = NoiseSettings(soil_variability=0.0)
    fast = trial_separation(evaluator, evaluation, noise, 4, np.random.default_rng(3))
    trials = simulate_trials(evaluator, genomes, noise, 4, np.random.default_rng(3), evaluation)
    means = trials.spectra.reshape(4, 3, *trials.spectra.shape[1:]).mean(axis=1)
    np.testing.assert_allclose(fast, min_mahalanobis(means), rtol=1e-9)


def test_d_min_with_almost_no_shrinkage_matches_the_direct_solve():
    from sklearn.covariance import ledoit_wolf

    from gaitbounce.sensing.trial_kernel import min_distances

    rng = np.random.default_rng(0)
    v = rng.normal(size=8)
    wobble = v + 1e-3 * rng.normal(size=8)  # residuals all +-v, nearly: shrinkage 4e-7
    spectra = np.stack(  # (G=1, N=2 observations, T=2 soils, K=8); soil means 0 and v / 2
        [np.stack([v, 0.5 * v + wobble]), np.stack([-v, 0.5 * v - wobble])]
    )[None]
    x = spectra[0]
    means = x.mean(axis=0)
    residuals = (x - means).reshape(-1, 8)
    cov, shrinkage = ledoit_wolf(residuals, assume_centered=True)
    cov += 1e-12 * np.mean(residuals**2) * np.eye(8)
    d = means[0] - means[1]
    expected = np.sqrt(d @ np.linalg.solve(cov, d))
    assert shrinkage < 1e-4  # the case the Woodbury form cannot take
    assert min_distances(spectra, 1e-12)[0] == pytest.approx(expected, rel=1e-9)
