"""The compiled hot path (gaitbounce.model.kernel) against the numpy stage functions it fuses."""

import numpy as np
import pytest
import scipy.fft

from gaitbounce.model import objectives as obj
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait, random_genomes
from gaitbounce.model.kernel import N_RESAMPLE, amplitudes, resample_cycles
from gaitbounce.model.soils import MAX_SINKAGE_FRACTION, Soil, default_soils
from gaitbounce.model.spectrum import bounce_spectrum

RIGID = Soil("rigid", 1.0, 0.0, 0.0, 0.0, 0.0, "test", rigid=True)


def _genomes(robot, count, seed):
    genomes = random_genomes(robot, count, np.random.default_rng(seed))
    swimming = Gait.preset("swimming", robot).genome
    probe = Gait.preset("probe", robot).genome
    still = swimming.copy()
    still[3:] = 0  # motionless: one sample
    repeated = swimming.copy()
    repeated[9:15] = 0  # zero-length segments in the middle
    return np.vstack([genomes, swimming, probe, still, repeated])


def _numpy_invalid(evaluation, robot):
    """(T, P) contact samples of one cycle whose sinkage exceeds D/2, from the numpy sinkage."""
    traj = evaluation.trajectory
    one_cycle = traj.mask.copy()
    if traj.closed:  # the end of a closed cycle is its first sample again
        one_cycle[np.arange(len(one_cycle)), traj.lengths - 1] = False
    beyond = evaluation.sinkage > MAX_SINKAGE_FRACTION * robot.params.tip_diameter_m
    return (beyond & one_cycle).sum(axis=2)


def _numpy_values(evaluation, settings, robot):
    """Eq. 5-8 and the spectra from the numpy stage functions' intermediate arrays."""
    traj = evaluation.trajectory
    tip_y = evaluation.contact_point[..., 1]
    spectra = bounce_spectrum(evaluation.bounce, traj.lengths)
    pairs = obj.valid_pairs(_numpy_invalid(evaluation, robot))
    return spectra, {
        "discriminability": obj.discriminability(spectra, pairs),
        "distance": obj.distance(tip_y, evaluation.contact, traj.mask),
        "probe": obj.probe(tip_y, evaluation.contact, traj.mask, traj.closed),
        "energy": obj.energy(
            traj.q,
            evaluation.contact,
            traj.mask,
            settings.energy_noncontact_j_per_rad,
            settings.energy_contact_j_per_rad,
        ),
    }


@pytest.mark.parametrize(
    ("settings", "with_rigid"),
    [
        (EvaluatorSettings(), False),
        (EvaluatorSettings(sample_rate_hz=400.0), True),
        (EvaluatorSettings(joint_speed_rad_s=10.0), False),  # steps of 0.2 rad > 0.05
        (EvaluatorSettings(sample_rate_hz=2000.0, joint_speed_rad_s=0.3), False),  # recurrence
        (EvaluatorSettings(bounce_model="paper", energy_contact_j_per_rad=1.3), True),
        (EvaluatorSettings(cycle="open"), False),
        (EvaluatorSettings(cycle="open", sample_rate_hz=400.0, bounce_model="paper"), True),
    ],
)
def test_kernel_equals_the_numpy_stage_functions(robot, settings, with_rigid):
    soils = [*default_soils(), RIGID] if with_rigid else default_soils()
    count = 6 if settings.sample_rate_hz > 1000 else 60
    evaluation = Evaluator(robot, soils, settings).evaluate(
        _genomes(robot, count, 3), keep_intermediates=True
    )
    assert evaluation.trajectory.closed == settings.closed
    np.testing.assert_array_equal(evaluation.invalid_samples, _numpy_invalid(evaluation, robot))
    assert (evaluation.invalid_samples[0] > 0).mean() >= 0.8  # snow: beyond Eq. 1 in contact
    spectra, values = _numpy_values(evaluation, settings, robot)
    assert values["probe"].max() > 0 and values["energy"].max() > 0  # non-trivial gaits
    np.testing.assert_allclose(evaluation.spectra, spectra, rtol=0, atol=1e-13)
    for key, value in values.items():
        scale = np.abs(value).max()
        np.testing.assert_allclose(
            evaluation.objectives[key], value, rtol=1e-11, atol=1e-13 * scale
        )


def test_fast_and_intermediate_evaluations_give_the_same_objectives(robot):
    genomes = _genomes(robot, 100, 8)
    evaluator = Evaluator(robot, default_soils())
    fast = evaluator.evaluate(genomes)
    full = evaluator.evaluate(genomes, keep_intermediates=True)
    for key in fast.objectives:
        assert np.array_equal(fast.objectives[key], full.objectives[key])
    # a gait's value does not depend on its batch (no padding, per-gait loop)
    single = evaluator.evaluate(genomes[7])
    for key in fast.objectives:
        assert single.objectives[key][0] == fast.objectives[key][7]


def test_resampling_is_linear_interpolation_over_one_cycle():
    rng = np.random.default_rng(4)
    signals = rng.normal(size=(5, 40))
    lengths = np.array([40, 17, 2, 1, 0])
    cycles = resample_cycles(signals, lengths)
    for row, length in enumerate(lengths):
        if length == 0:
            assert np.all(cycles[row] == 0.0)
            continue
        t = np.arange(N_RESAMPLE) / N_RESAMPLE * (length - 1)
        expected = np.interp(t, np.arange(length), signals[row, :length])
        np.testing.assert_allclose(cycles[row], expected, rtol=0, atol=1e-15)


def test_amplitudes_read_a_sinusoid_at_its_bin():
    j = np.arange(N_RESAMPLE)
    cycles = np.stack([0.25 + 0.1 * np.sin(2 * np.pi * 5 * j / N_RESAMPLE), np.zeros(N_RESAMPLE)])
    spectrum = amplitudes(scipy.fft.rfft(cycles, axis=-1), 128)
    assert spectrum.shape == (2, 128)
    assert spectrum[0, 0] == pytest.approx(0.25, rel=1e-14)
    assert spectrum[0, 5] == pytest.approx(0.1, rel=1e-13)
    assert np.delete(spectrum[0], [0, 5]).max() < 1e-15
    assert np.all(spectrum[1] == 0.0)
