"""The frequency transform F of Eq. 5: a bounce signal of any length to a 1 x 128 vector.

Convention (exact, so that spectra of different gaits are comparable):

1. A signal's valid samples cover one gait cycle; the first and the last sample are its start
   and its end (the same phase: the bounce is zero at both ends, the paper's Fig. 3).
2. The samples are resampled by linear interpolation to `N_RESAMPLE` = 256 points spread
   uniformly over the cycle, t_j = j / 256 of the cycle for j = 0..255 (the end point is left
   out because it repeats the start).
3. `np.fft.rfft` of those 256 points, without a window (one cycle of a signal that starts and
   ends at zero is periodic); bins 0..127 are kept and the Nyquist bin 128 is dropped.
4. Magnitudes are scaled so that bin k reads "amplitude at k cycles per gait": a sinusoid of
   amplitude A completing k cycles over the gait gives A at bin k (1 <= k <= 127), and bin 0
   is the absolute value of the mean.

A signal with one valid sample is a constant; one with none gives zeros.
"""

from __future__ import annotations

import functools

import numpy as np

from gaitbounce.errors import GaitbounceError

__all__ = ["N_RESAMPLE", "SPECTRUM_BINS", "bounce_spectrum"]

SPECTRUM_BINS = 128
"""Length of the frequency vector F (the paper's 1 x 128)."""

N_RESAMPLE = 256
"""Points per gait cycle before the FFT; 2 * SPECTRUM_BINS, so bins 0..127 lie below Nyquist."""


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

    # Resampling and the DFT are both linear, so for a signal of L valid samples F is one
    # (L, 256) real matrix (`_transform`: real and imaginary parts of bins 0..127); signals are
    # grouped by L and each group is one matrix product.
    flat_x = x.reshape(-1, n_samples)
    flat_count = count.reshape(-1)
    real_imag = np.zeros((flat_x.shape[0], 2 * SPECTRUM_BINS))
    for length in np.unique(flat_count):
        if length == 0:
            continue
        rows = np.flatnonzero(flat_count == length)
        real_imag[rows] = flat_x[rows, :length] @ _transform(int(length))
    real_imag *= real_imag
    spectrum = np.sqrt(real_imag[:, :SPECTRUM_BINS] + real_imag[:, SPECTRUM_BINS:])
    return spectrum.reshape(*batch, SPECTRUM_BINS)


@functools.lru_cache(maxsize=1024)
def _transform(length: int) -> np.ndarray:
    """(length, 256) matrix: valid samples -> [Re | Im] of the scaled bins 0..127 (steps 2-4).

    Column block k holds the linear-interpolation weights of the 256 resampling points t_j =
    j / 256 of the cycle spanned by samples 0..length-1, transformed by `np.fft.rfft` and scaled
    by 1/256 (bin 0) or 2/256 (bins 1..127).
    """
    last = length - 1
    position = last * (np.arange(N_RESAMPLE) / N_RESAMPLE)
    lower = np.floor(position).astype(np.intp)
    upper = np.minimum(lower + 1, last)
    weight = position - lower
    interpolate = np.zeros((N_RESAMPLE, length))
    np.add.at(interpolate, (np.arange(N_RESAMPLE), lower), 1.0 - weight)
    np.add.at(interpolate, (np.arange(N_RESAMPLE), upper), weight)
    bins = np.fft.rfft(interpolate, axis=0)[:SPECTRUM_BINS] / N_RESAMPLE  # (128, length)
    bins[1:] *= 2.0
    matrix = np.concatenate([bins.real, bins.imag], axis=0).T.copy()
    matrix.setflags(write=False)
    return matrix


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
