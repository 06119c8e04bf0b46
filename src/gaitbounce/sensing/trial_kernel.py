"""Compiled noisy-trial spectra and Mahalanobis separation: the classification objective's loop.

`gaitbounce.sensing.noise.simulate_trials` and `gaitbounce.sensing.separability` state the model
with numpy (every intermediate array); this module computes the same numbers per gait in one
compiled pass that keeps nothing but the result (tests/test_trial_kernel.py holds the two to
1e-9, and both to a loop over the trial cycles through the public functions):

1. Per soil and trial cycle: the patch's sinkage (the nominal Eq. 1 sinkage times the cycle's
   factor under the stiffness model, Eq. 1 itself under the independent one), the ideal bounce
   (Eq. 3, 4) on the contact samples, its reading at the jittered sample times and the sensor
   noise, as in `simulate_trials`.
2. Spectrum F of every cycle as one matrix product: F is linear up to the magnitudes, so the
   resampling to 256 points and the real FFT of a gait with L samples are one (L, 256) matrix
   `spectrum_matrix(L)` (the transforms of the L unit signals, cached per L), and a gait's
   R x T cycles cost one BLAS product instead of R x T resamplings and FFTs.
3. D_min of the (trial-mean) spectra through the n x n Gram matrix of the n = trials x T
   residuals instead of the 128 x 128 covariance: Ledoit-Wolf's shrinkage is a function of the
   Gram matrix, and Woodbury's identity turns Sigma^-1 into an n x n solve.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from gaitbounce.jit import njit
from gaitbounce.model.kernel import MIN_LEVER_M, N_RESAMPLE, exp_or_inf

__all__ = [
    "MATRIX_CACHE_BYTES",
    "cached_matrix_bytes",
    "cycle_amplitudes",
    "min_distances",
    "spectrum_matrix",
]

SPECTRUM_BINS = 128

_WOODBURY_MIN_SHRINKAGE = 1e-4
"""Below this Ledoit-Wolf shrinkage the Woodbury form loses about 1e-16 / shrinkage of its
precision (the two terms of d.d - b u^T (.)^-1 u nearly cancel); D_min then comes from the
K x K covariance. Spectra of noisy trials give 0.016 and more."""

_SUMS = {"reassoc", "contract"}
"""Fast-math flags of the distance loops: sums may be reordered (vectorised) and fused, which
moves them by rounding only; no flag that changes inf, NaN or a division."""


MATRIX_CACHE_BYTES = 64 * 2**20
"""Bytes of `spectrum_matrix` results kept for reuse (one per sample count L, 2 kB x L each)."""

_MATRICES: OrderedDict[int, np.ndarray] = OrderedDict()


def cached_matrix_bytes() -> int:
    """Bytes the `spectrum_matrix` cache holds now (at most `MATRIX_CACHE_BYTES`, or one)."""
    return sum(m.nbytes for m in _MATRICES.values())


def spectrum_matrix(length: int) -> np.ndarray:
    """(L, 256) read-only: F before the magnitudes, as a matrix.

    Row k holds the complex bins 0..127 (real parts, then imaginary parts) of the cycle of L
    samples that is 1 at sample k and 0 elsewhere. Built from the resampling weights (two per
    point, as `resample_cycles` applies them): memory and time grow with L, not L^2. The most
    recently used matrices are kept, up to 64 MB (the last one always).
    """
    length = int(length)
    if length in _MATRICES:
        _MATRICES.move_to_end(length)
        return _MATRICES[length]
    weights = np.zeros((max(length, 1), N_RESAMPLE))
    if length > 0:
        last = length - 1
        position = last * (np.arange(N_RESAMPLE) / N_RESAMPLE)
        lower = np.floor(position).astype(np.intp)
        weight = position - lower
        points = np.arange(N_RESAMPLE)
        weights[lower, points] += 1.0 - weight  # (1 - w) y[low] + w y[high], as resampled
        weights[np.minimum(lower + 1, last), points] += weight
    bins = np.fft.rfft(weights[:length], axis=-1)[:, :SPECTRUM_BINS]  # as `model.spectrum`
    out = np.ascontiguousarray(np.concatenate([bins.real, bins.imag], axis=1))
    out.setflags(write=False)
    _MATRICES[length] = out
    while cached_matrix_bytes() > MATRIX_CACHE_BYTES and len(_MATRICES) > 1:
        _MATRICES.popitem(last=False)
    return out


_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17
_P = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_Q = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)


@njit(cache=True, nogil=True, inline="always")
def _atan(x):  # pragma: no cover - compiled
    """atan(x) for x >= 0 to 1 ulp of libm (Cephes' rational form), without a libm call."""
    big = x > _T3P8
    mid = x > 0.66
    y = math.pi / 2 if big else (math.pi / 4 if mid else 0.0)
    extra = _MOREBITS if big else (0.5 * _MOREBITS if mid else 0.0)
    r = -1.0 / x if big else ((x - 1.0) / (x + 1.0) if mid else x)
    z = r * r
    num = (((_P[0] * z + _P[1]) * z + _P[2]) * z + _P[3]) * z + _P[4]
    den = ((((z + _Q[0]) * z + _Q[1]) * z + _Q[2]) * z + _Q[3]) * z + _Q[4]
    return y + (r * (z * num / den) + r + extra)


@njit(cache=True, nogil=True)
def _cycle_amplitudes(
    tip_y,
    depth,
    contact,
    log_load,
    soil_exponent,
    soil_log_scale,
    rate,
    closed,
    still,
    cycles,
    factor,
    exponent,
    log_scale,
    same_exponent,
    offsets,
    noise,
    transform,
    body_length,
    paper_model,
    per_mean,
    out,
):  # pragma: no cover - compiled
    """Amplitude spectra of G gaits of one length L: out (G, R / per_mean, T, 128).

    Each is the mean of `per_mean` consecutive cycles (C: trial means; 1: the cycles).

    tip_y, depth, log_load (G, S); contact (G, S) bool; soil_exponent, soil_log_scale (T,)
    Eq. 1 of the nominal soils (s = exp(e (log W + log scale))); rate (G,)
    samples per s; still (G,) bool (the trial's first patch under every cycle); factor (R, T)
    sinkage factor of each cycle's patch (stiffness model) or exponent/log_scale (R, T) of
    Eq. 1 for the patch (independent model); offsets (R, T, S) s; noise (R, T, S) rad;
    transform (L, 256) = spectrum_matrix(L).
    """
    n_gaits = tip_y.shape[0]
    n_rows, n_soils = factor.shape
    length = transform.shape[0]
    last = max(length, 1) - 1
    period = float(max(last, 1))
    ideal = np.zeros((length, n_rows))  # sample-major: the loop over a sample's cycles is inner
    patch = np.empty(n_rows, dtype=np.int64)
    patch_factor = np.empty(n_rows)
    signal = np.empty((n_rows * n_soils, length))
    for g in range(n_gaits):
        for r in range(n_rows):
            patch[r] = r - r % cycles if still[g] else r
        for t in range(n_soils):
            for r in range(n_rows):
                patch_factor[r] = factor[patch[r], t]
            # Eq. 1, 3, 4 on the contact samples (0 elsewhere), for every cycle's patch.
            for k in range(length):
                if not contact[g, k]:
                    ideal[k, :] = 0.0
                    continue
                lever = max(body_length + tip_y[g, k], MIN_LEVER_M)
                d = depth[g, k]
                # Eq. 1 on the nominal soil, as the evaluator's compiled loop computes it
                nominal = exp_or_inf(soil_exponent[t] * (log_load[g, k] + soil_log_scale[t]))
                row = ideal[k]
                if same_exponent and not paper_model:  # the default: a loop that vectorises
                    for r in range(n_rows):
                        row[r] = max(_atan(max(d - nominal * patch_factor[r], 0.0) / lever), 0.0)
                    continue
                lifted = _atan(max(d, 0.0) / lever)
                for r in range(n_rows):
                    if same_exponent:
                        sink = nominal * patch_factor[r]
                    else:
                        sink = exp_or_inf(
                            exponent[patch[r], t] * (log_load[g, k] + log_scale[patch[r], t])
                        )
                    if paper_model:
                        value = lifted - sink / lever
                    else:
                        value = _atan(max(d - sink, 0.0) / lever)
                    row[r] = max(value, 0.0)
            # Reading at the jittered times (wrapped around a closed cycle, clipped to an open
            # one), plus sensor noise; a closed cycle's end is its first sample again.
            for r in range(n_rows):
                row = r * n_soils + t
                for k in range(length):
                    position = k + offsets[r, t, k] * rate[g]
                    if closed:  # position % period, without the library call when in reach
                        if position < 0.0:
                            position += period
                        elif position >= period:
                            position -= period
                        if not 0.0 <= position < period:
                            position = (k + offsets[r, t, k] * rate[g]) % period
                    else:
                        position = min(max(position, 0.0), float(last))
                    lower = min(int(position), last)  # position >= 0: int() is floor()
                    upper = min(lower + 1, last)
                    weight = position - lower
                    low = ideal[lower, r]
                    signal[row, k] = low + weight * (ideal[upper, r] - low) + noise[r, t, k]
                if closed:
                    signal[row, length - 1] = signal[row, 0]
        bins = np.dot(signal, transform)  # (R T, 256): F's complex bins, as one product
        scale = 2.0 / N_RESAMPLE
        out[g] = 0.0
        for r in range(n_rows):
            group = r // per_mean  # the cycle's trial (per_mean = C) or the cycle itself (1)
            for t in range(n_soils):
                real = bins[r * n_soils + t, :SPECTRUM_BINS]
                imag = bins[r * n_soils + t, SPECTRUM_BINS:]
                total = out[g, group, t]
                total[0] += math.sqrt(real[0] * real[0] + imag[0] * imag[0]) / N_RESAMPLE
                for m in range(1, SPECTRUM_BINS):
                    total[m] += scale * math.sqrt(real[m] * real[m] + imag[m] * imag[m])
        if per_mean > 1:
            for group in range(out.shape[1]):
                for t in range(n_soils):
                    for m in range(SPECTRUM_BINS):
                        out[g, group, t, m] /= per_mean


def cycle_amplitudes(
    arrays: dict[str, object], transform: np.ndarray, per_mean: int = 1
) -> np.ndarray:
    """Run `_cycle_amplitudes` on keyword arrays (see its docstring).

    Returns (G, R / per_mean, T, 128) rad: the spectra of the R cycles, or the means of each
    `per_mean` consecutive ones.
    """
    n_rows, n_soils = np.asarray(arrays["factor"]).shape
    gaits = len(np.asarray(arrays["tip_y"]))
    out = np.empty((gaits, n_rows // per_mean, n_soils, SPECTRUM_BINS))
    _cycle_amplitudes(transform=transform, per_mean=per_mean, out=out, **arrays)
    return out


@njit(cache=True, nogil=True, fastmath=_SUMS)
def _min_distances(spectra, ridge, out):  # pragma: no cover - compiled
    """D_min per gait of spectra (G, N, T, K): Ledoit-Wolf from the Gram matrix, Woodbury."""
    n_gaits, n_obs, n_soils, k = spectra.shape
    n = n_obs * n_soils
    residuals = np.empty((n, k))
    means = np.empty((n_soils, k))
    n_pairs = n_soils * (n_soils - 1) // 2
    diffs = np.empty((n_pairs, k))
    for g in range(n_gaits):
        for t in range(n_soils):
            for m in range(k):
                total = 0.0
                for i in range(n_obs):
                    total += spectra[g, i, t, m]
                means[t, m] = total / n_obs
        for i in range(n_obs):
            for t in range(n_soils):
                for m in range(k):
                    residuals[i * n_soils + t, m] = spectra[g, i, t, m] - means[t, m]
        pair = 0
        for a in range(n_soils):
            for b in range(a + 1, n_soils):
                for m in range(k):
                    diffs[pair, m] = means[a, m] - means[b, m]
                pair += 1
        gram = np.dot(residuals, residuals.T)  # (n, n)
        trace = 0.0
        beta_sum = 0.0
        for i in range(n):
            trace += gram[i, i]
            beta_sum += gram[i, i] * gram[i, i]
        frobenius = 0.0
        for i in range(n):
            for j in range(n):
                frobenius += gram[i, j] * gram[i, j]
        mu = trace / (n * k)  # = mean(residuals^2), the `scale` of separability
        best = math.inf
        if mu == 0.0:  # no scatter at all: distinct means are infinitely far apart
            for p in range(n_pairs):
                differ = False
                for m in range(k):
                    differ = differ or diffs[p, m] != 0.0
                best = min(best, math.inf if differ else 0.0)
            out[g] = best
            continue
        # sklearn.covariance.ledoit_wolf_shrinkage (assume_centered), in Gram terms
        delta_ = frobenius / (n * n)
        beta = (beta_sum / n - delta_) / (k * n)
        delta = (delta_ - 2.0 * mu * (trace / n) + k * mu * mu) / k
        beta = min(beta, delta)
        shrinkage = 0.0 if beta == 0 else beta / delta
        # Sigma = b X^T X + c I;  d^T Sigma^-1 d = (d.d - b u^T (c I + b K)^-1 u) / c, u = X d
        b = (1.0 - shrinkage) / n
        c = shrinkage * mu + ridge * mu
        if shrinkage < _WOODBURY_MIN_SHRINKAGE:  # Woodbury would cancel: Sigma itself, K x K
            sigma = b * np.dot(residuals.T, residuals)
            for m in range(k):
                sigma[m, m] += c
            _cholesky(sigma)
            for p in range(n_pairs):
                best = min(best, math.sqrt(_forward_norm2(sigma, diffs[p].copy())))
            out[g] = best
            continue
        system = b * gram
        for i in range(n):
            system[i, i] += c
        _cholesky(system)  # lower factor in place: c I + b K = L L^T
        u = np.dot(diffs, residuals.T)  # (pairs, n): u = X d per pair
        for p in range(n_pairs):
            dd = 0.0
            for m in range(k):
                dd += diffs[p, m] * diffs[p, m]
            uv = _forward_norm2(system, u[p])  # u^T (L L^T)^-1 u
            best = min(best, math.sqrt(max((dd - b * uv) / c, 0.0)))
        out[g] = best


@njit(cache=True, nogil=True, fastmath=_SUMS)
def _cholesky(a):  # pragma: no cover - compiled
    """In place: the lower triangle of a becomes L with L L^T = a (a symmetric positive)."""
    n = a.shape[0]
    for j in range(n):
        for i in range(j, n):
            total = a[i, j]
            for m in range(j):
                total -= a[i, m] * a[j, m]
            if i == j:
                a[j, j] = math.sqrt(max(total, 0.0))
            else:
                a[i, j] = total / a[j, j]


@njit(cache=True, nogil=True, fastmath=_SUMS)
def _forward_norm2(lower, u):  # pragma: no cover - compiled
    """|L^-1 u|^2 for the lower factor L of `_cholesky` (u is overwritten)."""
    total = 0.0
    for i in range(len(u)):
        value = u[i]
        for m in range(i):
            value -= lower[i, m] * u[m]
        value /= lower[i, i]
        u[i] = value
        total += value * value
    return total


def min_distances(spectra: np.ndarray, ridge: float) -> np.ndarray:
    """D_min (G,) of (G, N, T, K) spectra, N observations per soil.

    `ridge` is the covariance's ridge relative to the mean squared residual (`RIDGE`).
    """
    x = np.ascontiguousarray(spectra, dtype=np.float64)
    out = np.empty(len(x))
    _min_distances(x, float(ridge), out)
    return out
