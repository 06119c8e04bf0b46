"""Noise model, terrain classifier, Fisher-ratio objective and the classify CLI."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.errors import ConfigError
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import bekker_sinkage, default_soils, resolve_soils
from gaitbounce.sensing.classify import (
    ROBUST_SCALE,
    ROBUST_SEED,
    ROBUST_TRIALS,
    TerrainClassifier,
    classify_gait,
    feature_map,
    fisher_ratio,
    make_classifier,
    robust_discriminability,
    robust_fitness,
    vote,
)
from gaitbounce.sensing.noise import (
    NOISE_FREE,
    NoiseSettings,
    draw_noise,
    perturb_soils,
    simulate_trials,
)

THREE_SOILS = "snow_sweden,dry_sand_lll,grenville_loam"


@pytest.fixture(scope="module")
def evaluator(robot) -> Evaluator:
    return Evaluator(robot, default_soils())


@pytest.fixture(scope="module")
def small_evaluator(robot) -> Evaluator:
    return Evaluator(robot, resolve_soils(THREE_SOILS))


@pytest.fixture(scope="module")
def genomes(robot) -> np.ndarray:
    """Swimming and probe: two gaits of different lengths (samples)."""
    return np.stack([Gait.preset("swimming", robot).genome, Gait.preset("probe", robot).genome])


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# ------------------------------------------------------------------------------ noise model
def test_noise_free_trials_reproduce_the_evaluator_bounce_and_spectra(evaluator, genomes):
    clean = evaluator.evaluate(genomes, keep_intermediates=True)
    trials = simulate_trials(evaluator, genomes, NOISE_FREE, 3, _rng())
    assert trials.trials == 3 and trials.cycles == 3  # 3 trials of 3 cycles each
    assert trials.spectra.shape == (9, 6, 2, 128)
    for r in range(9):
        np.testing.assert_array_equal(trials.bounce[r], clean.bounce)
        # The FFT of a larger batch may differ in the last bit (SIMD paths depend on layout).
        np.testing.assert_allclose(trials.spectra[r], clean.spectra, rtol=1e-12, atol=1e-16)


def test_soil_variability_off_but_rounding_free_path_matches_too(evaluator, genomes):
    # Soil factors of exactly 1 through the perturbation path give the nominal sinkage.
    clean = evaluator.evaluate(genomes, keep_intermediates=True)
    soils = perturb_soils(evaluator.soils, np.ones((1, 6, 3)))[0]
    assert soils == list(evaluator.soils)
    p = evaluator.robot.params
    sink = bekker_sinkage(clean.load, p.tip_width_m, p.tip_diameter_m, soils[2])
    np.testing.assert_array_equal(sink, clean.sinkage[2])


def test_sensor_noise_has_the_configured_sigma_and_zero_mean(evaluator, genomes):
    sigma_deg = 1.5
    noise = NoiseSettings(sensor_noise_deg=sigma_deg, soil_variability=0.0, timing_jitter_s=0.0)
    clean = evaluator.evaluate(genomes, keep_intermediates=True)
    trials = simulate_trials(evaluator, genomes, noise, 20, _rng(1))
    added = trials.bounce - clean.bounce[None]
    mask = clean.trajectory.mask
    valid = added[:, :, mask]  # (R C, T, valid samples of both gaits)
    n = valid.size
    assert n == 20 * 3 * 6 * int(clean.trajectory.lengths.sum())  # 20 trials of 3 cycles
    assert clean.trajectory.lengths[0] != clean.trajectory.lengths[1]
    assert np.std(valid) == pytest.approx(math.radians(sigma_deg), rel=0.03)
    assert abs(np.mean(valid)) < 4 * math.radians(sigma_deg) / math.sqrt(n)
    assert np.all(added[:, :, ~mask] == 0.0)  # padding is never noised


def test_soil_factors_are_uniform_within_the_variability_in_the_independent_model(evaluator):
    v = 0.2
    draws = draw_noise(_rng(2), 400, 6, 10, NoiseSettings(0.0, v, 0.0, soil_model="independent"))
    f = draws.soil_factors
    assert f.shape == (400 * 3, 6, 3)  # a patch per cycle (3 per trial)
    assert f.min() >= 1 - v and f.max() <= 1 + v
    assert np.mean(f) == pytest.approx(1.0, abs=0.005)
    assert np.std(f) == pytest.approx(v / math.sqrt(3), rel=0.03)  # U(-v, v) has sd v / sqrt(3)


def test_the_stiffness_model_scales_both_moduli_by_one_log_normal_factor_and_keeps_n():
    v = 0.1
    draws = draw_noise(_rng(6), 2000, 6, 10, NoiseSettings(0.0, v, 0.0))
    f = draws.soil_factors
    assert f.shape == (2000 * 3, 6, 3)
    np.testing.assert_array_equal(f[..., 0], 1.0)  # n is the soil kind's
    np.testing.assert_array_equal(f[..., 1], f[..., 2])  # one stiffness factor
    assert np.std(np.log(f[..., 1])) == pytest.approx(v, rel=0.03)
    assert np.mean(np.log(f[..., 1])) == pytest.approx(0.0, abs=4 * v / math.sqrt(f[..., 1].size))
    # so the sinkage of every patch scales by f^(-2 / (2n + 1)) at every load (Eq. 1)
    sand = resolve_soils("dry_sand_lll")
    patch = perturb_soils(sand, f[:1, :1])[0][0]
    loads = np.array([0.5, 2.0, 3.5])
    ratio = bekker_sinkage(loads, 0.02, 0.025, patch) / bekker_sinkage(loads, 0.02, 0.025, sand[0])
    np.testing.assert_allclose(ratio, f[0, 0, 1] ** (-2 / (2 * sand[0].n + 1)), rtol=1e-12)


def test_perturbed_soils_scale_n_k_c_and_k_phi_and_keep_rigid_soils(evaluator):
    library = resolve_soils("dry_sand_lll,hard_floor")
    factors = np.array([[[1.1, 0.9, 1.05], [1.2, 1.2, 1.2]]])
    sand, floor = perturb_soils(library, factors)[0]
    assert sand.n == pytest.approx(1.1 * 1.1)
    assert sand.k_c == pytest.approx(0.9 * 990.0)
    assert sand.k_phi == pytest.approx(1.05 * 1528430.0)
    assert sand.cohesion_pa == library[0].cohesion_pa and sand.name == library[0].name
    assert floor is library[1]


def test_timing_jitter_reads_the_signal_at_the_jittered_times(evaluator, genomes):
    noise = NoiseSettings(sensor_noise_deg=0.0, soil_variability=0.0, timing_jitter_s=0.004)
    clean = evaluator.evaluate(genomes, keep_intermediates=True)
    trials = simulate_trials(evaluator, genomes, noise, 2, _rng(3))
    traj = clean.trajectory
    assert traj.closed
    offsets = trials.draws.time_offsets_s
    assert np.std(offsets) == pytest.approx(0.004, rel=0.1)
    _assert_read_at_jittered_times(clean, trials, 2)


def _assert_read_at_jittered_times(clean, trials, n_trials):
    """Each trial's sample k is the ideal bounce at t_k + delta_k: np.interp over one period
    (`period=T`) for a closed cycle, clipped to the ends for an open gait."""
    traj = clean.trajectory
    offsets = trials.draws.time_offsets_s
    for p, length in enumerate(traj.lengths):
        times = traj.time_s[p, :length]
        for r in range(n_trials * trials.cycles):
            for t in range(clean.bounce.shape[0]):
                when = times + offsets[r, t, :length]
                signal = clean.bounce[t, p, :length]
                if traj.closed:
                    period = traj.duration_s[p]
                    expected = np.interp(when, times[:-1], signal[:-1], period=period)
                    expected[-1] = expected[0]  # the end of the cycle is the next one's start
                else:
                    expected = np.interp(np.clip(when, times[0], times[-1]), times, signal)
                np.testing.assert_allclose(
                    trials.bounce[r, t, p, :length], expected, rtol=0, atol=1e-12
                )


@pytest.mark.parametrize("cycle", ["closed", "open"])
def test_jitter_wraps_around_a_closed_cycle_and_is_clipped_on_an_open_gait(robot, cycle):
    # Random gaits start (and end) in contact, where the bounce is not zero: reading sample 0
    # before the start must read the end of the previous cycle, not sample 0 again.
    from gaitbounce.model.evaluator import EvaluatorSettings
    from gaitbounce.model.gait import random_genomes

    evaluator = Evaluator(robot, default_soils()[2:5], EvaluatorSettings(cycle=cycle))
    genomes = random_genomes(robot, 60, np.random.default_rng(7))[[0, 8, 25]]
    noise = NoiseSettings(sensor_noise_deg=0.0, soil_variability=0.0, timing_jitter_s=0.01)
    clean = evaluator.evaluate(genomes, keep_intermediates=True)
    assert np.all(clean.contact[:, 0]) and np.all(clean.bounce[:, :, 0] != clean.bounce[:, :, 1])
    trials = simulate_trials(evaluator, genomes, noise, 3, _rng(4))
    assert (trials.draws.time_offsets_s[..., 0] < 0).any()
    _assert_read_at_jittered_times(clean, trials, 3)


def test_a_motionless_closed_gait_has_its_samples_one_sensor_period_apart(robot, evaluator):
    still = np.zeros(27, dtype=np.int64)
    still[:3] = (45, 0, 60)
    traj = evaluator.evaluate(still, keep_intermediates=True).trajectory
    assert traj.closed and traj.lengths[0] == 2
    np.testing.assert_array_equal(traj.time_s[0], [0.0, 1 / 50.0])
    assert traj.sample_interval_s[0] == 1 / 50.0 and traj.duration_s[0] == 0.0


def test_a_gait_that_stays_put_probes_one_patch_and_one_that_walks_a_new_one_each_cycle(
    evaluator, genomes
):
    from gaitbounce.sensing.noise import moves_to_new_soil

    clean = evaluator.evaluate(genomes, keep_intermediates=True)
    np.testing.assert_array_equal(moves_to_new_soil(clean, 0.025), [True, False])  # 78, 0 mm
    soil_only = NoiseSettings(0.0, 0.1, 0.0, cycles=4)
    trials = simulate_trials(evaluator, genomes, soil_only, 3, _rng(12))
    b = trials.bounce.reshape(3, 4, *trials.bounce.shape[1:])  # (trial, cycle, T, P, S)
    probe, swimming = b[:, :, :, 1], b[:, :, :, 0]
    np.testing.assert_array_equal(probe[:, 1:], np.broadcast_to(probe[:, :1], probe[:, 1:].shape))
    assert not np.allclose(swimming[:, 0], swimming[:, 1])  # walked onto another patch
    assert not np.allclose(probe[0, 0], probe[1, 0])  # another trial, another patch
    sensor = simulate_trials(
        evaluator, genomes, NoiseSettings(1.0, 0.1, 0.0, cycles=4), 3, _rng(12)
    )
    s = sensor.bounce.reshape(3, 4, *sensor.bounce.shape[1:])
    assert not np.allclose(s[0, 0, :, 1], s[0, 1, :, 1])  # each cycle its own sensor noise
    x, y, trial = trials.features(0)
    assert x.shape == (3 * 4 * 6, 128) and np.bincount(trial).tolist() == [4] * 18
    assert np.all(y == trial % 6)  # trial id r T + t


def test_votes_take_the_majority_and_break_ties_by_summed_scores():
    scores = np.array(
        [
            [3.0, 0.0, 0.0],  # trial 0: votes 0, 0, 1 -> 0
            [2.0, 1.0, 0.0],
            [0.0, 5.0, 0.0],
            [1.0, 0.0, 0.0],  # trial 1: votes 0, 2 -> tie; sums (1.0, 0.1, 1.2) -> 2
            [0.0, 0.1, 1.2],
        ]
    )
    ids, labels = vote(scores, np.array([0, 0, 0, 1, 1]))
    np.testing.assert_array_equal(ids, [0, 1])
    np.testing.assert_array_equal(labels, [0, 2])


@pytest.mark.parametrize("name", ["svm", "knn", "paper"])
@pytest.mark.parametrize("features", ["spectrum", "log", "psd"])
def test_every_classifier_and_feature_separates_well_spread_clusters(name, features):
    rng = _rng(10)
    centres = np.abs(rng.standard_normal((3, 16))) * 0.05 + 0.01
    y = np.repeat(np.arange(3), 60)
    x_train = centres[y] * (1 + 0.02 * rng.standard_normal((180, 16)))
    x_test = centres[y] * (1 + 0.02 * rng.standard_normal((180, 16)))
    model = make_classifier(name).fit(feature_map(x_train, features), y)
    assert np.mean(model.predict(feature_map(x_test, features)) == y) == 1.0
    assert model.scores(feature_map(x_test, features)).shape == (180, 3)
    with pytest.raises(ConfigError, match="classifier"):
        make_classifier("forest")
    with pytest.raises(ConfigError, match="features"):
        feature_map(x_test, "mfcc")


def test_same_seed_gives_identical_trials_and_another_seed_does_not(evaluator, genomes):
    a = simulate_trials(evaluator, genomes, NoiseSettings(), 3, _rng(7))
    b = simulate_trials(evaluator, genomes, NoiseSettings(), 3, _rng(7))
    c = simulate_trials(evaluator, genomes, NoiseSettings(), 3, _rng(8))
    np.testing.assert_array_equal(a.spectra, b.spectra)
    assert not np.allclose(a.spectra, c.spectra)


def test_a_gait_sees_the_same_noise_alone_or_next_to_a_longer_gait(evaluator, genomes):
    # Common random numbers: probe's draws do not depend on swimming's extra samples.
    together = simulate_trials(evaluator, genomes, NoiseSettings(), 3, _rng(5))
    alone = simulate_trials(evaluator, genomes[1], NoiseSettings(), 3, _rng(5))
    np.testing.assert_allclose(together.spectra[:, :, 1], alone.spectra[:, :, 0], rtol=1e-12)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sensor_noise_deg", -0.1),
        ("sensor_noise_deg", math.nan),
        ("soil_variability", 0.95),
        ("timing_jitter_s", 2.0),
        ("timing_jitter_s", True),
        ("soil_variability", "0.1"),
    ],
)
def test_bad_noise_settings_raise_config_error_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        NoiseSettings(**{field: value})


def test_noise_settings_from_mapping_rejects_unknown_keys():
    assert NoiseSettings.from_mapping({"sensor_noise_deg": 2}).sensor_noise_deg == 2.0
    with pytest.raises(ConfigError, match="sensor_noise"):
        NoiseSettings.from_mapping({"sensor_nosie_deg": 2})


# ------------------------------------------------------------------------------ classifier
def test_noise_free_distinct_soils_are_classified_perfectly(evaluator, genomes):
    result = classify_gait(evaluator, genomes[0], NOISE_FREE, 5, seed=0)
    assert result.accuracy == 1.0 and result.method == "centroid"
    np.testing.assert_array_equal(result.confusion, 5 * np.eye(6, dtype=int))


def test_slight_sensor_noise_still_classifies_perfectly_through_lda(evaluator, genomes):
    noise = NoiseSettings(sensor_noise_deg=0.05, soil_variability=0.0, timing_jitter_s=0.0)
    result = classify_gait(evaluator, genomes[0], noise, 20, seed=1)
    assert result.method == "lda"
    assert result.accuracy == 1.0


def test_overwhelming_noise_falls_to_chance_and_rows_sum_to_trials(small_evaluator, genomes):
    noise = NoiseSettings(sensor_noise_deg=5000.0)
    result = classify_gait(small_evaluator, genomes[0], noise, 200, seed=2, train_trials=50)
    assert result.accuracy == pytest.approx(1 / 3, abs=0.07)  # sd of the estimate is 0.019
    np.testing.assert_array_equal(result.confusion.sum(axis=1), [200, 200, 200])
    np.testing.assert_allclose(result.per_soil_recall, np.diag(result.confusion) / 200)
    assert result.accuracy == pytest.approx(np.trace(result.confusion) / 600)


def test_seeded_classification_runs_are_identical(evaluator, genomes):
    a = classify_gait(evaluator, genomes[1], NoiseSettings(), 20, seed=4)
    b = classify_gait(evaluator, genomes[1], NoiseSettings(), 20, seed=4)
    assert a.accuracy == b.accuracy
    np.testing.assert_array_equal(a.confusion, b.confusion)


def test_nearest_centroid_in_lda_space_separates_gaussian_clusters():
    rng = _rng(9)
    centres = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    # Large spread along the third axis, which carries no class information: LDA must ignore it.
    scale = np.array([0.05, 0.05, 10.0])
    y = np.repeat(np.arange(3), 100)
    x_train = centres[y] + rng.standard_normal((300, 3)) * scale
    x_test = centres[y] + rng.standard_normal((300, 3)) * scale
    classifier = TerrainClassifier().fit(x_train, y)
    assert classifier.centroids.shape == (3, 2)  # T - 1 discriminant axes
    assert np.mean(classifier.predict(x_test) == y) == 1.0


def test_classifier_rejects_a_missing_label():
    with pytest.raises(ConfigError, match="counts"):
        TerrainClassifier().fit(np.zeros((4, 2)), np.array([0, 0, 2, 2]))


# ------------------------------------------------------------------------------ Fisher ratio
def test_fisher_ratio_matches_a_hand_computed_example():
    # Soil 0 trials: (1, 0), (3, 0); soil 1 trials: (5, 2), (7, 2). Means (2, 0), (6, 2), grand
    # (4, 1). Between: R * sum |m_t - m|^2 / (T - 1) = 2 * (5 + 5) / 1 = 20. Within:
    # sum |x - m_t|^2 / (T (R - 1)) = (1 + 1 + 1 + 1) / 2 = 2. J = 10.
    spectra = np.array([[[[1.0, 0.0]], [[5.0, 2.0]]], [[[3.0, 0.0]], [[7.0, 2.0]]]])
    assert spectra.shape == (2, 2, 1, 2)
    np.testing.assert_allclose(fisher_ratio(spectra), [10.0])


def test_fisher_ratio_is_zero_when_soils_give_the_same_spectra():
    spectra = _rng(0).standard_normal((3, 1, 2, 4))
    spectra = np.concatenate([spectra, spectra], axis=1)  # two soils, identical trials
    np.testing.assert_array_equal(fisher_ratio(spectra), [0.0, 0.0])


def test_robust_objective_uses_common_random_numbers_over_the_population(evaluator, genomes):
    still_in_air = np.zeros(27, dtype=np.int64)
    still_in_air[:3] = Gait.preset("probe").genome[:3]  # probe's start, above the ground
    population = np.vstack([genomes, still_in_air])
    values = robust_discriminability(evaluator, population, NoiseSettings(), trials=4, seed=11)
    alone = robust_discriminability(evaluator, genomes[1], NoiseSettings(), trials=4, seed=11)
    assert values.shape == (3,)
    assert values[1] == pytest.approx(alone[0], rel=1e-12)
    assert values[0] > 10 and values[1] > 10  # soils differ far more than trials do
    # Never touches the ground: the soils differ only by their independent sensor noise, so
    # between- and within-soil scatter estimate the same variance and J is about 1.
    assert 0.3 < values[2] < 3.0
    again = robust_discriminability(evaluator, population, NoiseSettings(), trials=4, seed=11)
    np.testing.assert_array_equal(values, again)


def test_robust_objective_needs_noise_and_two_trials(evaluator, genomes):
    with pytest.raises(ConfigError, match="noise"):
        robust_discriminability(evaluator, genomes, NOISE_FREE)
    with pytest.raises(ConfigError, match="trials"):
        robust_discriminability(evaluator, genomes, NoiseSettings(), trials=1)


# ------------------------------------------------------------------------------ CLI
def test_classify_cli_prints_accuracy_and_writes_report_and_figure(tmp_path, capsys):
    args = ["classify", "swimming", "--soils", THREE_SOILS, "--trials", "10", "--seed", "3"]
    assert main([*args, "--noise-deg", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    report = json.loads((tmp_path / "report.json").read_text())
    assert {"accuracy", "per_soil_recall", "confusion", "noise_deg", "trials"} <= set(report)
    assert report["noise_deg"] == 1.0 and report["trials"] == 10
    assert [sum(row) for row in report["confusion"]] == [10, 10, 10]
    assert f"accuracy {report['accuracy']:.3f}" in out
    assert list(report["per_soil_recall"]) == [
        "Snow (Sweden)",
        "Dry sand (LLL)",
        "Grenville loam 24%",
    ]
    assert (tmp_path / "confusion.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_classify_cli_rejects_bad_noise_with_one_line_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["classify", "swimming", "--noise-deg", "-1"])
    assert info.value.code == 2
    assert capsys.readouterr().err.splitlines() == [
        "error: argument --noise-deg: expected a number in [0, 10000] deg, got -1; "
        "see `gaitbounce classify --help`"
    ]


def test_classify_study_writes_the_protocol_json_csv_markdown_and_plot(tmp_path, robot):
    (tmp_path / "seed-7").mkdir()
    evolved = tmp_path / "seed-7" / "best_gait.json"  # named as the preset: told apart
    Gait(Gait.preset("probe", robot).genome, name="probe").to_json(evolved)
    args = ["classify-study", "--out", str(tmp_path), "--soils", THREE_SOILS, "--trials", "5"]
    argv = [*args, "--noise-levels", "0,0.5,1,2,4", "--gaits", str(evolved), "--seeds", "0", "1"]
    assert main(argv) == 0
    summary = json.loads((tmp_path / "study.json").read_text())
    assert summary["seeds"] == [0, 1] and summary["seed_space"] == "test"
    assert list(summary["noise_models"]) == ["stiffness", "independent", "sensor_only"]
    assert set(summary["ceiling_accuracy"]) == set(summary["noise_models"])
    assert set(summary["ceiling_accuracy_walking"]) == set(summary["noise_models"])
    assert all(c["patches"] == 3 for c in summary["ceiling_accuracy_walking"].values())
    assert summary["reference"] == "swimming"
    swimming, probe, copy = summary["gaits"]
    assert [probe["gait"], copy["gait"]] == ["probe (preset)", "probe (seed-7)"]
    for name in summary["noise_models"]:
        for entry in copy["results"][name]:
            assert {"accuracy_mean", "accuracy_ci95", "p_value_vs_swimming"} <= set(entry)
            assert len(entry["accuracy_per_seed"]) == 2 and entry["test_trials"] == 2 * 5 * 3
            lo, hi = entry["accuracy_ci95"]
            assert lo <= entry["accuracy_mean"] <= hi
        assert swimming["results"][name][0]["p_value_vs_swimming"] is None  # the reference
        # The copied probe scores exactly as the probe preset: same genome, seeds and noise.
        assert copy["results"][name] == probe["results"][name]
    # Without any noise the three soils are told apart perfectly (nearest centroid).
    assert [g["results"]["sensor_only"][0]["accuracy_mean"] for g in summary["gaits"]] == [1.0] * 3
    rows = list(csv.DictReader((tmp_path / "study.csv").open()))
    assert len(rows) == 3 * 3 * 5  # gaits x models x levels
    walks = {row["gait"]: row["walks"] for row in summary["gaits"]}
    assert walks["swimming"] and not walks["probe (preset)"]  # 77.7 and 0 mm per cycle (D = 25 mm)
    assert "| swimming (walks) |" in (tmp_path / "study.md").read_text()
    assert (tmp_path / "study.png").stat().st_size > 1000


def test_simulate_trials_rejects_an_evaluation_of_another_population(evaluator, genomes):
    evaluation = evaluator.evaluate(genomes[:1], keep_intermediates=True)
    with pytest.raises(ConfigError, match="evaluation holds 1 gaits but 2"):
        simulate_trials(evaluator, genomes, NoiseSettings(), 2, _rng(), evaluation)


def test_robust_fitness_is_the_negated_scaled_fisher_ratio(evaluator, genomes):
    evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    fitness = robust_fitness(evaluator, evaluation)
    ratio = robust_discriminability(evaluator, genomes, NoiseSettings(), ROBUST_TRIALS, ROBUST_SEED)
    np.testing.assert_allclose(fitness, -ratio / ROBUST_SCALE, rtol=1e-12)
    with pytest.raises(ConfigError, match="keep_intermediates"):
        robust_fitness(evaluator, evaluator.evaluate(genomes))


def test_cli_outputs_get_the_usual_file_mode_not_mkstemps_0600(tmp_path):
    import os
    import stat

    args = ["classify", "probe", "--soils", THREE_SOILS, "--trials", "4", "--out", str(tmp_path)]
    assert main(args) == 0
    mask = os.umask(0)
    os.umask(mask)
    for name in ("report.json", "confusion.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~mask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["confusion.png", "report.json"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seeds", "0", "0"], "distinct"),
        (["--models", ","], "noise models"),
        (["--models", "stiffness,stiffness"], "noise models"),
        (["--seed", "1", "--seeds", "2"], "not both"),
    ],
)
def test_classify_study_refuses_repeated_seeds_and_empty_or_repeated_models(
    tmp_path, capsys, extra, message
):
    args = ["classify-study", "--out", str(tmp_path), "--soils", THREE_SOILS, "--trials", "3"]
    assert main([*args, "--noise-levels", "0,0.5,1,2,4", *extra]) == 1
    assert message in capsys.readouterr().err
    assert not (tmp_path / "study.json").exists()


def test_classify_study_seed_zero_alone_is_one_seed(tmp_path):
    args = ["classify-study", "--out", str(tmp_path), "--soils", THREE_SOILS, "--trials", "3"]
    argv = [*args, "--noise-levels", "0,0.5,1,2,4", "--seed", "0", "--models", "sensor_only"]
    assert main([*argv, "--presets", "probe"]) == 0
    summary = json.loads((tmp_path / "study.json").read_text())
    assert summary["seeds"] == [0] and list(summary["noise_models"]) == ["sensor_only"]
