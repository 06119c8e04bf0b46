"""Tests for the frequency transform F (Eq. 5)."""

from __future__ import annotations

import numpy as np
import pytest

from gaitbounce.errors import GaitbounceError
from gaitbounce.model.spectrum import (
    N_RESAMPLE,
    SPECTRUM_BINS,
    bin_frequencies_hz,
    bounce_spectrum,
)


def sinusoid(n_samples: int, amplitude: float, cycles: int, mean: float = 0.0) -> np.ndarray:
    """One gait cycle sampled with both its ends, as the sampler produces it."""
    t = np.linspace(0.0, 1.0, n_samples)
    return mean + amplitude * np.sin(2 * np.pi * cycles * t)


def test_spectrum_has_the_papers_128_bins():
    assert SPECTRUM_BINS == 128
    assert N_RESAMPLE == 256
    assert bounce_spectrum(np.zeros((2, 3, 50))).shape == (2, 3, 128)


@pytest.mark.parametrize(
    ("n_samples", "cycles"), [(300, 1), (300, 2), (300, 3), (173, 1), (173, 2)]
)
def test_sinusoid_peaks_at_its_cycle_count_with_its_amplitude(n_samples, cycles):
    spectrum = bounce_spectrum(sinusoid(n_samples, 0.2, cycles))
    assert int(np.argmax(spectrum)) == cycles
    assert spectrum[cycles] == pytest.approx(0.2, rel=1e-3)
    others = np.delete(spectrum, cycles)
    assert others.max() < 1e-3 * 0.2


def test_spectrum_equals_the_dft_formula_when_no_interpolation_is_needed():
    # 257 samples span the cycle in 256 steps, so the resampling points are the samples 0..255.
    rng = np.random.default_rng(1)
    signal = rng.normal(size=257)
    j = np.arange(256)
    k = np.arange(128)[:, None]
    dft = (signal[:256] * np.exp(-2j * np.pi * k * j / 256)).sum(axis=1)
    expected = np.abs(dft) / 256 * np.where(k[:, 0] == 0, 1.0, 2.0)
    assert np.allclose(bounce_spectrum(signal), expected, rtol=1e-10, atol=1e-12)


def test_constant_lands_in_bin_zero():
    spectrum = bounce_spectrum(np.full(90, 0.3))
    assert spectrum[0] == pytest.approx(0.3, rel=1e-12)
    assert np.all(np.abs(spectrum[1:]) < 1e-12)


def test_mean_and_oscillation_separate():
    spectrum = bounce_spectrum(sinusoid(300, 0.1, 4, mean=0.25))
    assert spectrum[0] == pytest.approx(0.25, rel=1e-3)
    assert spectrum[4] == pytest.approx(0.1, rel=2e-3)


def test_spectrum_does_not_depend_on_how_densely_the_gait_is_sampled():
    sparse = bounce_spectrum(sinusoid(150, 0.2, 2))
    dense = bounce_spectrum(sinusoid(400, 0.2, 2))
    assert np.allclose(sparse, dense, atol=1e-3 * 0.2)


def test_padded_rows_give_the_same_spectrum_as_unpadded_rows():
    rows = [sinusoid(300, 0.2, 3), sinusoid(173, 0.1, 1, mean=0.05), np.array([0.4]), np.array([])]
    padded = np.full((len(rows), 300), np.nan)  # padding is never read, even NaN
    for i, row in enumerate(rows):
        padded[i, : row.size] = row
    lengths = np.array([row.size for row in rows])
    batch = bounce_spectrum(padded, lengths)
    for i, row in enumerate(rows):
        alone = bounce_spectrum(row) if row.size else np.zeros(128)
        assert np.array_equal(batch[i], alone)


def test_batch_equals_per_row():
    rng = np.random.default_rng(7)
    signals = rng.uniform(0.0, 0.5, (3, 4, 60))
    lengths = rng.integers(0, 61, (3, 4))
    batch = bounce_spectrum(signals, lengths)
    assert batch.shape == (3, 4, 128)
    for index in np.ndindex(3, 4):
        row = signals[index][: lengths[index]]
        expected = bounce_spectrum(row) if row.size else np.zeros(128)
        assert np.allclose(batch[index], expected, rtol=1e-14, atol=1e-15)


def test_single_sample_row_is_a_constant():
    spectrum = bounce_spectrum(np.array([[0.7, 9.0, 9.0]]), lengths=[1])
    assert spectrum[0, 0] == pytest.approx(0.7, rel=1e-12)
    assert np.all(np.abs(spectrum[0, 1:]) < 1e-12)


def test_empty_row_gives_zeros():
    assert np.array_equal(bounce_spectrum(np.ones((2, 5)), lengths=[0, 0]), np.zeros((2, 128)))
    assert np.array_equal(bounce_spectrum(np.ones((2, 0))), np.zeros((2, 128)))


def test_nan_in_a_valid_sample_is_rejected():
    with pytest.raises(GaitbounceError, match="NaN or inf"):
        bounce_spectrum(np.array([0.0, np.nan, 0.0]))


@pytest.mark.parametrize("lengths", [[4], [-1], [2.5]])
def test_lengths_outside_the_samples_are_rejected(lengths):
    with pytest.raises(GaitbounceError, match="lengths"):
        bounce_spectrum(np.zeros((1, 3)), lengths=lengths)


def test_lengths_of_the_wrong_shape_are_rejected():
    with pytest.raises(GaitbounceError, match="batch shape"):
        bounce_spectrum(np.zeros((2, 3)), lengths=[1, 2, 3])


def test_a_scalar_signal_is_rejected():
    with pytest.raises(GaitbounceError, match="sample axis"):
        bounce_spectrum(1.0)


def test_a_closed_periodic_bounce_gives_its_harmonics_and_no_end_point_step():
    # One closed cycle sampled at N + 1 = 257 points (the last = the first): the resampling to
    # 256 points is then exact, and F reads mean 0.1 rad at bin 0, 0.05 rad at the 1st harmonic
    # and 0.02 rad at the 3rd, nothing elsewhere.
    k = np.arange(257)
    phase = 2 * np.pi * k / 256
    signal = 0.1 + 0.05 * np.sin(phase) + 0.02 * np.cos(3 * phase)
    assert signal[-1] == pytest.approx(signal[0], abs=1e-15)
    f = bounce_spectrum(signal)
    expected = np.zeros(SPECTRUM_BINS)
    expected[[0, 1, 3]] = [0.1, 0.05, 0.02]
    np.testing.assert_allclose(f, expected, atol=1e-15)
    # An open stroke that rises without coming back (the old end-point step) spreads over every
    # harmonic instead: its 1st harmonic alone is ~1/pi of the rise.
    ramp = bounce_spectrum(np.linspace(0.0, 0.3, 257))
    assert ramp[1] == pytest.approx(0.3 / np.pi, rel=0.01)
    assert np.all(ramp[1:20] > 0.3 / (np.pi * 21))


def test_bins_are_harmonics_of_the_cycle_in_hz():
    freq = bin_frequencies_hz(np.array([2.0, 0.5]))
    assert freq.shape == (2, SPECTRUM_BINS)
    np.testing.assert_allclose(freq[0, :4], [0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(freq[1, :4], [0.0, 2.0, 4.0, 6.0])
    assert np.isnan(bin_frequencies_hz(0.0)).all()  # a motionless gait has no cycle


def test_the_mean_pitch_enters_eq_5_as_any_bin_does():
    # Two soils whose bounce differs by a constant offset c are c^2 apart in Eq. 5, as two
    # whose bounce differs by a sinusoid of amplitude c at one harmonic.
    from gaitbounce.model.objectives import discriminability

    phase = 2 * np.pi * np.arange(257) / 256
    base = 0.1 + 0.05 * np.sin(phase)
    c = 0.01
    offset = bounce_spectrum(np.stack([base, base + c]))[:, None, :]
    wave = bounce_spectrum(np.stack([base, base + c * np.sin(2 * phase)]))[:, None, :]
    assert discriminability(offset)[0] == pytest.approx(c**2, rel=1e-12)
    assert discriminability(wave)[0] == pytest.approx(c**2, rel=1e-12)


def test_numpy_rfft_is_scipys_bit_for_bit():
    # The spectrum uses numpy.fft (scipy.fft costs ~0.1 s to import); numpy >= 2 and scipy both
    # wrap the C++ pocketfft, and the pinned results rely on the two agreeing exactly.
    import scipy.fft

    rng = np.random.default_rng(7)
    for scale in (1e-6, 1e-2, 1.0, 1e3):
        x = scale * rng.standard_normal((300, N_RESAMPLE))
        x[::3] = np.abs(x[::3]) * (rng.random((100, N_RESAMPLE)) < 0.3)
        for rows in (x, x[:1], x[:7]):
            expected = scipy.fft.rfft(rows, axis=-1)
            assert np.array_equal(
                np.fft.rfft(rows, axis=-1).view(np.uint64), expected.view(np.uint64)
            )
