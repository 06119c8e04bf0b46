"""Compiled loops of the model (numba): arm kinematics and one fused loop per gait.

`arm_points` is the batched forward kinematics behind `Robot.kinematics` (fingertip, elbow and
arm centre of mass pushed outward joint by joint with Rodrigues matrices read off the Pinocchio
model). `evaluate_vias`, the evaluator's hot path, runs, for every gait and every trajectory
sample, the same stages as the numpy model functions (`trajectory.sample_trajectory`, the kinematics
of `arm_points`, `bounce.contact`, `Robot.load_from_points` (Eq. 2),
`soils.sinkage_table` (Eq. 1), `bounce.bounce` (Eq. 3, 4) and `objectives.distance` / `probe` /
`energy` (Eq. 6-8)), without padding and without temporary arrays, and resamples each soil's
bounce signal to the 256 points of one cycle that `spectrum.cycle_spectrum` transforms (the
resampling of `spectrum`'s step 2, `resample_cycles`). The numpy functions stay the documented
model (and give the intermediate arrays); tests hold the two to ~1e-13 (tests/test_kernel.py)
and the whole pipeline to a per-sample Pinocchio reference.

`cache=True`: the first call in a fresh install compiles (about a second per function) and
stores the machine code in `__pycache__` next to this file; later processes load it. Numba's own
inlining (`inline="always"`) copies a callee into every call site before typing, so it is kept
for the helpers called once or twice per loop and left off `_push`, which LLVM inlines anyway.
"""

from __future__ import annotations

import math

import numpy as np

from gaitbounce.jit import njit

__all__ = [
    "LOAD_LEVER_M",
    "LOG_MAX",
    "MIN_LEVER_M",
    "N_RESAMPLE",
    "amplitudes",
    "arm_points",
    "contact_points",
    "evaluate_vias",
    "exp_or_inf",
    "period_count",
    "resample_cycles",
    "sample_count",
]

N_RESAMPLE = 256
"""Points per gait cycle handed to the FFT (see `gaitbounce.model.spectrum`)."""

MIN_LEVER_M = 1e-3
"""Smallest lever l + y of the bounce angle (Eq. 3, 4), m: a tip at or behind the back contact
point gives a finite angle (no real pose of TerminatorBot reaches that far back)."""

LOAD_LEVER_M = 1e-9
"""Levers l + y_tip at or below this carry the whole half weight in Eq. 2, m (no division by 0)."""

LOG_MAX = 709.782712893384
"""log of the largest double: exp of more overflows to inf (numba's libm call; Python raises)."""
_SAMPLE_TOLERANCE = 1e-9  # a cycle of T f = 26.9999999999 samples has 27, not 26, whole periods
_SMALL_STEP_RAD = 0.05  # joint steps up to this use the rotation recurrence for cos / sin
_TRIG_REFRESH = 32  # samples between direct cos / sin evaluations (bounds the drift)


@njit(cache=True, nogil=True)
def _sample_count(duration_s, rate_hz):  # pragma: no cover - compiled
    return math.floor(duration_s * rate_hz + _SAMPLE_TOLERANCE) + 1


@njit(cache=True, nogil=True)
def _period_count(duration_s, rate_hz):  # pragma: no cover - compiled
    return max(math.floor(duration_s * rate_hz + 0.5), 1)


def sample_count(duration_s: object, rate_hz: float) -> np.ndarray:
    """Samples of a cycle lasting `duration_s` s at `rate_hz` Hz: floor(T f) + 1 (t_k = k / f).

    The first sample is the start pose (t = 0); a tail shorter than one sensor period is not
    sampled. Any shape of finite, non-negative durations -> int64 of that shape; the compiled
    loop applies the same rule (`_sample_count`, run here as plain Python).
    """
    return np.vectorize(_python(_sample_count), otypes=[np.int64])(duration_s, rate_hz)


def period_count(duration_s: object, rate_hz: float) -> np.ndarray:
    """Sample intervals N of a closed cycle lasting `duration_s` s at about `rate_hz` Hz.

    N = round(T f), at least 1: the cycle is sampled at t_k = k T / N, k = 0..N, so that it
    holds a whole number of intervals (the sensor rate adjusted by at most half an interval per
    cycle) and sample N, the end of the cycle, is sample 0 of the next one. Any shape -> int64,
    by the rule of the compiled loop (`_period_count`).
    """
    return np.vectorize(_python(_period_count), otypes=[np.int64])(duration_s, rate_hz)


def _python(function):
    """The Python function of a compiled one (the function itself under NUMBA_DISABLE_JIT)."""
    return getattr(function, "py_func", function)


@njit(cache=True, nogil=True, inline="always")
def exp_or_inf(x):  # pragma: no cover - compiled
    """exp(x), and inf past `LOG_MAX` as numba's libm call gives it (Python's math raises)."""
    return math.inf if x > LOG_MAX else math.exp(x)


@njit(cache=True, nogil=True, inline="always")
def _resample_weights(length, lower, weight):  # pragma: no cover - compiled
    """For t_j = j / 256 of a cycle of `length` samples: the sample below it and its weight."""
    last = length - 1
    for j in range(N_RESAMPLE):
        position = last * (j / N_RESAMPLE)
        lower[j] = math.floor(position)
        weight[j] = position - lower[j]


@njit(cache=True, nogil=True, inline="always")
def _interpolate(signal, length, lower, weight, out):  # pragma: no cover - compiled
    """Linear interpolation of signal[:length] (one cycle) at the 256 points of the weights."""
    last = length - 1
    for j in range(N_RESAMPLE):
        low = lower[j]
        high = min(low + 1, last)
        out[j] = (1.0 - weight[j]) * signal[low] + weight[j] * signal[high]


@njit(cache=True, nogil=True)
def _resample_rows(signals, lengths, out):  # pragma: no cover - compiled
    lower = np.empty(N_RESAMPLE, dtype=np.int64)
    weight = np.empty(N_RESAMPLE)
    for row in range(signals.shape[0]):
        if lengths[row] == 0:
            out[row, :] = 0.0
        else:
            _resample_weights(lengths[row], lower, weight)
            _interpolate(signals[row], lengths[row], lower, weight, out[row])


@njit(cache=True, nogil=True)
def _amplitudes(bins, n_bins, out):  # pragma: no cover - compiled
    scale = 2.0 / N_RESAMPLE
    for row in range(bins.shape[0]):
        value = bins[row, 0]
        out[row, 0] = math.sqrt(value.real * value.real + value.imag * value.imag) / N_RESAMPLE
        for k in range(1, n_bins):
            value = bins[row, k]
            out[row, k] = scale * math.sqrt(value.real * value.real + value.imag * value.imag)


def amplitudes(bins: np.ndarray, n_bins: int) -> np.ndarray:
    """(N, >= n_bins) complex rfft bins of 256-point cycles -> (N, n_bins) amplitudes.

    |X_0| / 256 for bin 0 and 2 |X_k| / 256 for the others: a sinusoid of amplitude A at k
    cycles per gait reads A (see `gaitbounce.model.spectrum`).
    """
    x = np.ascontiguousarray(bins, dtype=np.complex128)
    out = np.empty((x.shape[0], n_bins))
    _amplitudes(x, n_bins, out)
    return out


def resample_cycles(signals: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(N, S) float signals with (N,) valid lengths -> (N, 256) points of one cycle each.

    A row with no valid sample gives zeros; one with a single sample, that constant.
    """
    x = np.ascontiguousarray(signals, dtype=np.float64)
    count = np.ascontiguousarray(lengths, dtype=np.int64)
    out = np.empty((x.shape[0], N_RESAMPLE))
    _resample_rows(x, count, out)
    return out


@njit(cache=True, nogil=True)  # not numba-inlined: LLVM inlines it (compile 2.5x faster)
def _push(w, t, x0, x1, x2, c, s):  # pragma: no cover - compiled
    """Move x one joint outward: t + W0 x + cos W1 x + sin W2 x (see robot._push_matrices)."""
    y0 = t[0] + (w[0, 0] + c * w[3, 0] + s * w[6, 0]) * x0
    y0 += (w[0, 1] + c * w[3, 1] + s * w[6, 1]) * x1 + (w[0, 2] + c * w[3, 2] + s * w[6, 2]) * x2
    y1 = t[1] + (w[1, 0] + c * w[4, 0] + s * w[7, 0]) * x0
    y1 += (w[1, 1] + c * w[4, 1] + s * w[7, 1]) * x1 + (w[1, 2] + c * w[4, 2] + s * w[7, 2]) * x2
    y2 = t[2] + (w[2, 0] + c * w[5, 0] + s * w[8, 0]) * x0
    y2 += (w[2, 1] + c * w[5, 1] + s * w[8, 1]) * x1 + (w[2, 2] + c * w[5, 2] + s * w[8, 2]) * x2
    return y0, y1, y2


@njit(cache=True, nogil=True, inline="always")
def _rotate(c, s, d):  # pragma: no cover - compiled
    """(cos, sin) of q + d from those of q, for |d| <= _SMALL_STEP_RAD."""
    d2 = d * d
    cos_d = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0 - d2 / 40320.0)))
    sin_d = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0 - d2 / 362880.0))))
    return c * cos_d - s * sin_d, s * cos_d + c * sin_d


@njit(cache=True, nogil=True, inline="always")
def _chain_point(push_w, push_t, x, c0, s0, c1, s1, c2, s2):  # pragma: no cover - compiled
    """A point x (3,) of the elbow joint's frame in the model frame (joints 2, 1, 0 outward)."""
    y0, y1, y2 = _push(push_w[2], push_t[2], x[0], x[1], x[2], c2, s2)
    y0, y1, y2 = _push(push_w[1], push_t[1], y0, y1, y2, c1, s1)
    return _push(push_w[0], push_t[0], y0, y1, y2, c0, s0)


@njit(cache=True, nogil=True, inline="always")
def _arm_com(push_w, push_t, levers, masses, c0, s0, c1, s1, c2, s2):  # pragma: no cover
    """Left-arm centre of mass in the model frame.

    After each joint the next link's centre of mass (in that joint's frame) merges into the
    mass-weighted mean of the links beyond it (an affine map preserves mass-weighted means).
    """
    m1 = masses[1] + masses[2]
    m0 = masses[0] + m1
    g0, g1, g2 = _push(push_w[2], push_t[2], levers[2, 0], levers[2, 1], levers[2, 2], c2, s2)
    g0 = (masses[2] * g0 + masses[1] * levers[1, 0]) / m1
    g1 = (masses[2] * g1 + masses[1] * levers[1, 1]) / m1
    g2 = (masses[2] * g2 + masses[1] * levers[1, 2]) / m1
    g0, g1, g2 = _push(push_w[1], push_t[1], g0, g1, g2, c1, s1)
    g0 = (m1 * g0 + masses[0] * levers[0, 0]) / m0
    g1 = (m1 * g1 + masses[0] * levers[0, 1]) / m0
    g2 = (m1 * g2 + masses[0] * levers[0, 2]) / m0
    return _push(push_w[0], push_t[0], g0, g1, g2, c0, s0)


@njit(cache=True, nogil=True)
def _arm_points(q, push_w, push_t, tip_frame, elbow_frame, levers, masses, tip, elbow, com):
    """`arm_points` into tip, elbow, com (N, 3)."""  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        c0, s0 = math.cos(q[n, 0]), math.sin(q[n, 0])
        c1, s1 = math.cos(q[n, 1]), math.sin(q[n, 1])
        c2, s2 = math.cos(q[n, 2]), math.sin(q[n, 2])
        tip[n, 0], tip[n, 1], tip[n, 2] = _chain_point(
            push_w, push_t, tip_frame, c0, s0, c1, s1, c2, s2
        )
        elbow[n, 0], elbow[n, 1], elbow[n, 2] = _chain_point(
            push_w, push_t, elbow_frame, c0, s0, c1, s1, c2, s2
        )
        com[n, 0], com[n, 1], com[n, 2] = _arm_com(
            push_w, push_t, levers, masses, c0, s0, c1, s1, c2, s2
        )


@njit(cache=True, nogil=True, inline="always")
def _lowest_point(a0, a1, a2, b0, b1, b2, radius):  # pragma: no cover - compiled
    """(x, y, z) of the lowest point of a cylinder with cap centres a, b and radius rho, m.

    With c the centre, h the half length and a the unit axis: the lower cap's centre is
    c - sign(a_z) h a, and the lowest point of its rim lies rho along -e_z's part normal to a,
    (a_z a - e_z) / sqrt(1 - a_z^2): z = c_z - h |a_z| - rho sqrt(1 - a_z^2). A horizontal axis
    (a_z = 0) leaves a line of lowest points (its middle is taken), a vertical one a disc (its
    centre).
    """
    hx, hy, hz = 0.5 * (b0 - a0), 0.5 * (b1 - a1), 0.5 * (b2 - a2)
    half = math.sqrt(hx * hx + hy * hy + hz * hz)
    x, y, z = 0.5 * (a0 + b0), 0.5 * (a1 + b1), 0.5 * (a2 + b2)
    if half == 0.0:
        return x, y, z - radius
    ax, ay, az = hx / half, hy / half, hz / half
    if hz > 0.0:
        x, y, z = x - hx, y - hy, z - hz
    elif hz < 0.0:
        x, y, z = x + hx, y + hy, z + hz
    across = math.sqrt(max(1.0 - az * az, 0.0))
    if across > 1e-12:
        x += radius * az * ax / across
        y += radius * az * ay / across
    return x, y, z - radius * across


@njit(cache=True, nogil=True)
def _contact_points(q, push_w, push_t, ends, radius, out):  # pragma: no cover - compiled
    """Lowest points of the tip cylinder (cap centres `ends` (2, 3) in the elbow joint's frame)."""
    for n in range(q.shape[0]):
        c0, s0 = math.cos(q[n, 0]), math.sin(q[n, 0])
        c1, s1 = math.cos(q[n, 1]), math.sin(q[n, 1])
        c2, s2 = math.cos(q[n, 2]), math.sin(q[n, 2])
        a0, a1, a2 = _chain_point(push_w, push_t, ends[0], c0, s0, c1, s1, c2, s2)
        b0, b1, b2 = _chain_point(push_w, push_t, ends[1], c0, s0, c1, s1, c2, s2)
        out[n, 0], out[n, 1], out[n, 2] = _lowest_point(a0, a1, a2, b0, b1, b2, radius)


def contact_points(q: np.ndarray, chain: dict[str, np.ndarray], radius_m: float) -> np.ndarray:
    """Lowest point of the left fingertip's cylinder, (N, 3) m, for q (N, 3) rad.

    `chain` holds `Robot.chain_constants()`; its `contact_ends` (2, 3) are the cylinder's cap
    centres in the elbow joint's frame (`_lowest_point` says which point).
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    out = np.empty((len(q), 3))
    _contact_points(q, chain["push_w"], chain["push_t"], chain["contact_ends"], radius_m, out)
    return out


def arm_points(q: np.ndarray, chain: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    """Left fingertip, elbow and arm centre of mass, each (N, 3) m, for q (N, 3) rad.

    `chain` holds the arrays of `Robot.chain_constants()` (push_w, push_t, tip_frame,
    elbow_frame, levers, masses: Rodrigues pushes and points read off the Pinocchio model).
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    tip, elbow, com = (np.empty((len(q), 3)) for _ in range(3))
    _arm_points(
        q,
        chain["push_w"],
        chain["push_t"],
        chain["tip_frame"],
        chain["elbow_frame"],
        chain["levers"],
        chain["masses"],
        tip,
        elbow,
        com,
    )
    return tip, elbow, com


@njit(cache=True, nogil=True, inline="always")
def _segments(vias, p, speed, seg, ends):  # pragma: no cover - compiled
    """Durations seg and end times ends of gait p's segments, s; returns the cycle's duration.

    A segment lasts (largest joint change) / speed, as in `trajectory.sample_trajectory`.
    """
    end = 0.0
    for i in range(vias.shape[1] - 1):
        largest = 0.0
        for j in range(3):
            largest = max(largest, abs(vias[p, i + 1, j] - vias[p, i, j]))
        seg[i] = largest / speed
        end += seg[i]
        ends[i] = end
    return end


@njit(cache=True, nogil=True, inline="always")
def _cycle_length(total, rate, closed):  # pragma: no cover - compiled
    """Samples of a gait: N + 1 for a closed cycle (`period_count`), else `sample_count`."""
    if closed:
        return _period_count(total, rate) + 1
    return _sample_count(total, rate)


@njit(cache=True, nogil=True)
def _kernel(
    vias,
    speed,
    rate,
    closed,
    push_w,
    push_t,
    tip_frame,
    contact_ends,
    contact_radius,
    point_contact,
    levers,
    masses,
    com_offset_y,
    com_arm_gain_y,
    body_radius,
    body_length,
    max_sinkage,
    half_weight,
    soil_scale,
    soil_exponent,
    paper_model,
    e_noncontact,
    e_contact,
    arms,
    cycles,
    objectives,
    invalid,
    samples,
):  # pragma: no cover - compiled
    n_pop, n_vias = vias.shape[0], vias.shape[1]
    keep = samples.shape[1] > 0  # per sample: contact point y, z (m) and load (N, 0 off contact)
    n_seg = n_vias - 1
    n_soils = soil_scale.shape[0]
    seg = np.empty(max(n_seg, 1))
    ends = np.empty(max(n_seg, 1))
    # Longest gait of the batch sizes the per-gait buffers.
    longest = 1
    for p in range(n_pop):
        total = _segments(vias, p, speed, seg, ends)
        longest = max(longest, _cycle_length(total, rate, closed))
    bounce = np.zeros((longest, n_soils))
    log_scale = np.empty(n_soils)  # -inf for rigid soils: exp(-inf) = 0 sinkage
    for soil in range(n_soils):
        log_scale[soil] = math.log(soil_scale[soil]) if soil_scale[soil] > 0 else -math.inf
    lower = np.empty(N_RESAMPLE, dtype=np.int64)
    weight = np.empty(N_RESAMPLE)
    for p in range(n_pop):
        total = _segments(vias, p, speed, seg, ends)
        length = _cycle_length(total, rate, closed)
        periods = length - 1  # closed: sample `periods` is the end of the cycle, = sample 0
        for soil in range(n_soils):
            invalid[soil, p] = 0
        distance_sum = 0.0
        phase_path = 0.0  # fingertip travel |dy| of the current contact phase (Eq. 7)
        first_open = False  # the phase that began with the first step has not ended yet
        first_path = 0.0  # closed cycles: that phase's travel, waiting for the last phase ...
        first_pending = False  # ... which continues it when the cycle repeats
        probe_sum = 0.0
        energy_sum = 0.0
        in_phase = False
        was_contact = False
        y_prev = 0.0
        qp0 = qp1 = qp2 = 0.0
        index = 0
        trig_segment = -1
        trig_age = 0
        c0 = s0 = c1 = s1 = c2 = s2 = 0.0
        for k in range(length):
            end_of_cycle = closed and k == periods and k > 0
            # Constant-speed trajectory (trajectory.sample_trajectory): segment = number of segment
            # ends at or before t (ends never decrease), the last one for t at the very end.
            if n_seg == 0 or end_of_cycle:
                # The end of a closed cycle is its start pose exactly (the last via is the start).
                q0, q1, q2 = vias[p, 0, 0], vias[p, 0, 1], vias[p, 0, 2]
                trig_segment = -1  # direct cos / sin: the very values of sample 0
            else:
                t = total * (k / periods) if closed else k / rate
                while index < n_seg - 1 and ends[index] <= t:
                    index += 1
                dur = seg[index]
                frac = 1.0
                if dur > 0:
                    frac = min(max((t - (ends[index] - dur)) / dur, 0.0), 1.0)
                a, b = vias[p, index], vias[p, index + 1]
                q0 = a[0] + frac * (b[0] - a[0])
                q1 = a[1] + frac * (b[1] - a[1])
                q2 = a[2] + frac * (b[2] - a[2])
            # cos and sin of the joint angles: directly at a segment's first sample and every
            # `_TRIG_REFRESH` samples, else rotated on from the previous sample by the small
            # step d (Taylor series of cos d and sin d, error < 1e-19 for |d| <= _SMALL_STEP).
            d0, d1, d2 = q0 - qp0, q1 - qp1, q2 - qp2
            small = max(abs(d0), abs(d1), abs(d2)) <= _SMALL_STEP_RAD
            if index != trig_segment or trig_age >= _TRIG_REFRESH or not small:
                c0, s0 = math.cos(q0), math.sin(q0)
                c1, s1 = math.cos(q1), math.sin(q1)
                c2, s2 = math.cos(q2), math.sin(q2)
                trig_segment = index
                trig_age = 0
            else:
                c0, s0 = _rotate(c0, s0, d0)
                c1, s1 = _rotate(c1, s1, d1)
                c2, s2 = _rotate(c2, s2, d2)
                trig_age += 1
            # The point where the fingertip meets the ground: the fingertip frame (the paper's
            # point), or the lowest point of the fingertip's cylinder; and, in contact, the arm's
            # centre of mass, in the model frame.
            if point_contact:
                _, tip_y, tip_z = _chain_point(push_w, push_t, tip_frame, c0, s0, c1, s1, c2, s2)
            else:
                e0, e1, e2 = _chain_point(push_w, push_t, contact_ends[0], c0, s0, c1, s1, c2, s2)
                f0, f1, f2 = _chain_point(push_w, push_t, contact_ends[1], c0, s0, c1, s1, c2, s2)
                _, tip_y, tip_z = _lowest_point(e0, e1, e2, f0, f1, f2, contact_radius)
            contact = tip_z < -body_radius
            if keep:
                samples[p, k, 0] = tip_y
                samples[p, k, 1] = tip_z
                samples[p, k, 2] = 0.0
            # Load (Eq. 2), sinkage (Eq. 1) and bounce (Eq. 3, 4) per soil.
            if contact:
                _, com_y, _ = _arm_com(push_w, push_t, levers, masses, c0, s0, c1, s1, c2, s2)
                com_y = com_offset_y + com_arm_gain_y * com_y
                lever_tip = tip_y + body_length
                load = half_weight
                if lever_tip > LOAD_LEVER_M:
                    load = half_weight * (com_y + body_length) / lever_tip
                load = min(max(load, 0.0), half_weight)
                if keep:
                    samples[p, k, 2] = load
                # log(0) = -inf and exp(> 709.78...) = inf, as numba's libm calls give them
                # (Python's math raises instead: the loops also run as Python, gaitbounce.jit)
                log_load = math.log(load) if load > 0.0 else -math.inf
                depth = -body_radius - tip_z
                lever = max(body_length + tip_y, MIN_LEVER_M)
                for soil in range(n_soils):
                    sink = exp_or_inf(soil_exponent[soil] * (log_load + log_scale[soil]))
                    if sink > max_sinkage and not end_of_cycle:
                        invalid[soil, p] += 1
                    if paper_model:
                        value = math.atan(max(depth, 0.0) / lever) - sink / lever
                    else:
                        value = math.atan(max(depth - sink, 0.0) / lever)
                    bounce[k, soil] = max(value, 0.0)
            else:
                for soil in range(n_soils):
                    bounce[k, soil] = 0.0
            # Distance, probe and energy over the step k-1 -> k (Eq. 6-8).
            if k > 0:
                step_contact = contact and was_contact
                rotation = abs(q0 - qp0) + abs(q1 - qp1) + abs(q2 - qp2)
                energy_sum += (e_contact if step_contact else e_noncontact) * rotation
                if step_contact:
                    dy = tip_y - y_prev
                    distance_sum += dy
                    phase_path = phase_path + abs(dy) if in_phase else abs(dy)
                    first_open = first_open or k == 1
                    in_phase = True
                elif in_phase:
                    if first_open and closed:
                        first_path = phase_path
                        first_pending = True
                    else:
                        probe_sum += phase_path * phase_path
                    first_open = False
                    in_phase = False
            was_contact = contact
            y_prev = tip_y
            qp0, qp1, qp2 = q0, q1, q2
        if in_phase and first_pending:  # the last phase runs on into the first one
            phase_path += first_path
            first_pending = False
        if in_phase:
            probe_sum += phase_path * phase_path
        if first_pending:
            probe_sum += first_path * first_path
        objectives[p, 0] = -distance_sum
        objectives[p, 1] = probe_sum
        objectives[p, 2] = arms * energy_sum
        # Resampling to 256 points of the cycle (spectrum step 2), weights shared by all soils.
        _resample_weights(length, lower, weight)
        for soil in range(n_soils):
            _interpolate(bounce[:, soil], length, lower, weight, cycles[soil, p])


def evaluate_vias(
    vias_rad: np.ndarray,
    constants: dict[str, object],
    samples: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the fused loop on (P, V, 3) absolute vias, rad.

    Args:
        vias_rad: (P, V, 3) float, finite, validated by the caller; for a closed cycle the last
            via is the start (`gaitbounce.model.gait.close_vias`).
        constants: from `gaitbounce.model.evaluator.kernel_constants`.
        samples: optional (P, S, 3) output, S >= every gait's sample count (see Returns).

    Returns:
        (cycles (T, P, 256) rad: each soil's bounce resampled over one cycle; objectives (P, 3):
        distance m (Eq. 6), probe m^2 (Eq. 7), energy J (Eq. 8); invalid (T, P) int: samples of
        one cycle whose sinkage exceeds Eq. 1's range, `max_sinkage`). With `samples`, a
        (P, S, 3) float array with S >= every gait's sample count, each sample's contact point
        y, z (m) and fingertip load (N, Eq. 2; 0 off contact) are written into it.

    """
    vias = np.ascontiguousarray(vias_rad, dtype=np.float64)
    n_soils = len(constants["soil_scale"])  # type: ignore[arg-type]
    cycles = np.empty((n_soils, len(vias), N_RESAMPLE))
    objectives = np.empty((len(vias), 3))
    invalid = np.empty((n_soils, len(vias)), dtype=np.int64)
    if samples is None:
        samples = np.empty((len(vias), 0, 3))
    _kernel(
        vias, cycles=cycles, objectives=objectives, invalid=invalid, samples=samples, **constants
    )
    return cycles, objectives, invalid
