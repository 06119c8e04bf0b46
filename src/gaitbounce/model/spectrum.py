"""The frequency transform F of Eq. 5: a bounce signal of any length to a 1 x 128 vector.

Convention (exact, so that spectra of different gaits are comparable):

1. A signal's valid samples cover one gait cycle; the first and the last sample are its start
   and its end. For a closed cycle (the default, `EvaluatorSettings.cycle`) the end is the start
   again, so the last sample equals the first and the signal is one period of a periodic one:
   F has no end-point step. An open gait (the paper's literal via list) usually ends elsewhere
   and its F carries the step between its end and its start.
2. The samples are resampled by linear interpolation to `N_RESAMPLE` = 256 points spread
   uniformly over the cycle, t_j = j / 256 of the cycle for j = 0..255 (the end point is left
   out because it repeats the start).
3. `numpy.fft.rfft` of those 256 points (numpy's C++ pocketfft, bit for bit `scipy.fft.rfft`),
   without a window (one period of a periodic signal needs none); bins 0..127 are kept and the
   Nyquist bin 128 is dropped.
4. Magnitudes are scaled so that bin k reads "amplitude at k cycles per gait": a sinusoid of
   amplitude A completing k cycles over the gait gives A at bin k (1 <= k <= 127). Bin k is the
   k-th harmonic of the gait cycle, k / T Hz for a cycle of T s (`bin_frequencies_hz`).
5. Bin 0 is the absolute value of the mean: the mean pitch over the cycle (>= 0 for a bounce).
   It enters Eq. 5 like every other bin: two soils whose bounce differs by a constant offset c
   are c^2 apart, as two whose bounce differs by a sinusoid of amplitude c. It is kept because
   the bounce is measured from the resting pose (B = 0 on the ground), so its mean is the
   average lift of the body, which the soil's sinkage lowers; with closed cycles it no longer
   carries the step of an open gait.

A signal with one valid sample is a constant; one with none gives zeros.
"""

from __future__ import annotations

import numpy as np

from gaitbounce.errors import GaitbounceError
from gaitbounce.model.kernel import N_RESAMPLE, amplitudes, resample_cycles

__all__ = [
    "N_RESAMPLE",
    "SPECTRUM_BINS",
    "bin_frequencies_hz",
    "bounce_spectrum",
    "cycle_spectrum",
]

SPECTRUM_BINS = 128
"""Length of the frequency vector F (the paper's 1 x 128)."""


def bounce_spectrum(signals: object, lengths: object = None) -> np.ndarray:
    """Map gait-bounce signals to their 128-bin amplitude spectra, the F of Eq. 5.

    Args:
        signals: bounce B, rad, shape (..., S); each row holds one gait cycle, padded after
            its valid samples (the padding is never read).
        lengths: number of valid samples per row, int in [0, S], shape (...) or broadcastable
            to it; None means all S samples are valid.

    Returns:
        Amplitude spectra, rad, shape (..., 128): bin k is the amplitude at k cycles per gait
        (bin 0 the absolute mean), as set out in the module docstring.

    Raises:
        GaitbounceError: signals are not an array of numbers with a sample axis, a valid sample
            is NaN or inf, or lengths are not integers in [0, S] matching the batch shape.

    """
    try:
        x = np.asarray(signals, dtype=float)
    except (TypeError, ValueError) as err:
        raise GaitbounceError("signals must be an array of numbers (rad)") from err
    if x.ndim == 0:
        raise GaitbounceError("signals need a sample axis: shape (..., S)")
    batch, n_samples = x.shape[:-1], x.shape[-1]
    count = _valid_counts(lengths, batch, n_samples)
    if n_samples == 0:
        return np.zeros((*batch, SPECTRUM_BINS))
    padding = np.arange(n_samples) >= count[..., None]
    if not (np.isfinite(x) | padding).all():
        raise GaitbounceError("signals contain NaN or inf among their valid samples")

    cycles = resample_cycles(x.reshape(-1, n_samples), count.reshape(-1))
    return cycle_spectrum(cycles).reshape(*batch, SPECTRUM_BINS)


def cycle_spectrum(cycles: np.ndarray) -> np.ndarray:
    """Steps 3-4 on signals already resampled to one cycle: (..., 256) rad -> (..., 128) rad.

    The evaluator's hot path (`gaitbounce.model.kernel`) hands its resampled bounce here directly.
    """
    x = np.asarray(cycles, dtype=float)
    if x.shape[-1] != N_RESAMPLE:
        raise GaitbounceError(f"cycles must have {N_RESAMPLE} points per row, got {x.shape}")
    bins = np.fft.rfft(x.reshape(-1, N_RESAMPLE), axis=-1)
    return amplitudes(bins, SPECTRUM_BINS).reshape(*x.shape[:-1], SPECTRUM_BINS)


def bin_frequencies_hz(duration_s: object) -> np.ndarray:
    """Frequencies of the 128 bins, Hz: bin k is the k-th harmonic of a cycle lasting T s.

    Args:
        duration_s: cycle durations T, s, any shape (e.g. `Trajectory.duration_s`).

    Returns:
        (..., 128) k / T Hz (NaN for a cycle of zero duration, whose spectrum is bin 0 only).

    """
    t = np.asarray(duration_s, dtype=float)[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(t > 0, np.arange(SPECTRUM_BINS) / np.where(t > 0, t, 1.0), np.nan)


def _valid_counts(lengths: object, batch: tuple[int, ...], n_samples: int) -> np.ndarray:
    if lengths is None:
        return np.full(batch, n_samples, dtype=np.intp)
    count = np.asarray(lengths)
    if count.dtype == bool or not (
        np.issubdtype(count.dtype, np.integer)
        or (np.issubdtype(count.dtype, np.floating) and np.all(count == np.round(count)))
    ):
        raise GaitbounceError(f"lengths must be integers (samples), got dtype {count.dtype}")
    if count.size and (count.min() < 0 or count.max() > n_samples):
        raise GaitbounceError(
            f"lengths must lie in [0, {n_samples}] (the signals' sample count), "
            f"got {count.min()}..{count.max()}"
        )
    try:
        return np.broadcast_to(count.astype(np.intp), batch)
    except ValueError as err:
        raise GaitbounceError(
            f"lengths of shape {count.shape} do not match the signals' batch shape {batch}"
        ) from err
