"""Constant-joint-speed trajectories of gaits, sampled at the bounce sensor's rate.

Trajectories interpolate linearly in joint space at constant joint speed, as the robot's PD
controller does ("the trajectory was interpolated to simulate the sampling frequency of the gait
bounce sensor assuming a constant joint velocity", section IV-A): each segment lasts
max_j |delta_j| / omega, so the joint that moves most runs at omega and the others
proportionally slower. A gait is a cycle the robot repeats: by default (`cycle = "closed"`) the
trajectory returns from the last via to the start, so the joint angles, the fingertip, the
contact and the bounce are periodic; `"open"` keeps the paper's literal via list.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaitbounce.errors import ConfigError, GaitError, choice_text
from gaitbounce.limits import MAX_BATCH_SAMPLES, MAX_SAMPLES_PER_GAIT, MAX_SOIL_BATCH_SAMPLES
from gaitbounce.model.kernel import period_count, sample_count

__all__ = [
    "CYCLES",
    "Trajectory",
    "check_trajectory_size",
    "close_vias",
    "sample_trajectory",
    "segment_times",
    "trajectory_sampling",
]


CYCLES = ("closed", "open")
"""How a gait's trajectory ends (`EvaluatorSettings.cycle`): "closed", back at the start pose (a
cycle the robot repeats), or "open", at the last via (the paper's literal via list)."""


@dataclass(frozen=True)
class Trajectory:
    """Joint trajectories of a population, sampled at the sensor rate and padded to one length.

    Attributes:
        q: (P, S, 3) left-arm joint angles, rad; padding repeats the final sample.
        mask: (P, S) bool, True on valid samples (the first lengths[p] of each row).
        lengths: (P,) int, valid samples per gait (>= 1).
        duration_s: (P,) cycle duration T, s (sum of segment durations).
        segment_duration_s: (P, V-1) duration of each via-to-via segment, s (for a closed cycle
            the last one is the return to the start).
        time_s: (P, S) sample times, s (padding continues the grid); always k x
            `sample_interval_s` up to rounding (a motionless closed gait: 0 and 1/f).
        sample_interval_s: (P,) time between samples, s: 1/f for an open gait, T/N for a closed
            cycle of N intervals.
        sample_rate_hz: the sensor rate f asked for, Hz.
        joint_speed_rad_s: joint speed omega, rad/s.
        closed: True for closed cycles: sample lengths[p] - 1 is the end of the cycle, equal to
            sample 0 (the pose, hence every quantity derived from it).

    """

    q: np.ndarray
    mask: np.ndarray
    lengths: np.ndarray
    duration_s: np.ndarray
    segment_duration_s: np.ndarray
    time_s: np.ndarray
    sample_interval_s: np.ndarray
    sample_rate_hz: float
    joint_speed_rad_s: float
    closed: bool = False


def close_vias(vias_rad: np.ndarray) -> np.ndarray:
    """Append each gait's start pose as its last via: (P, V, 3) -> (P, V + 1, 3).

    The trajectory then returns from the last (kept) via to the start at constant joint speed,
    like every other segment, and the cycle can repeat.
    """
    vias = np.asarray(vias_rad, dtype=float)
    return np.concatenate([vias, vias[:, :1]], axis=1)


def sample_trajectory(
    vias_rad: np.ndarray,
    joint_speed_rad_s: float,
    sample_rate_hz: float,
    cycle: str = "open",
) -> Trajectory:
    """Interpolate via points linearly in joint space at constant joint speed and sample them.

    Segment i (via i-1 -> via i) lasts max_j |delta_ij| / omega; a zero delta takes no time. The
    cycle lasts T = sum of segments.

    - "open" (the paper's literal via list): samples at t_k = k / f for k = 0 .. floor(T f), so
      a gait has floor(T f) + 1 samples (a motionless gait has one) and the first sample is the
      start pose. A tail shorter than one sensor period is not sampled, as a sensor running at f
      would not sample it either. Example: one 30 deg segment at 1 rad/s and 50 Hz lasts
      0.5236 s and gives floor(26.18) + 1 = 27 samples.
    - "closed": the start pose is appended as the last via (`close_vias`), so the trajectory
      returns to the start; the cycle is cut into N = round(T f) >= 1 equal intervals
      (`kernel.period_count`) and sampled at t_k = k T / N for k = 0 .. N: N + 1 samples, the
      last being the start pose exactly (the first sample of the next cycle). The sampling
      interval T / N differs from 1 / f by at most half an interval per cycle.

    Args:
        vias_rad: (P, V, 3) absolute via joint angles, rad (see `decode_genomes`).
        joint_speed_rad_s: omega, speed of the fastest joint on every segment, rad/s, > 0.
        sample_rate_hz: f, the bounce sensor's sampling rate, Hz, > 0.
        cycle: "open" or "closed" (`CYCLES`).

    Returns:
        The padded `Trajectory`; S = max over gaits of the sample count.

    Raises:
        GaitError: wrong shape, non-finite angles, non-positive speed or rate, unknown cycle.

    """
    vias = np.asarray(vias_rad, dtype=float)
    if vias.ndim != 3 or vias.shape[1] < 1 or vias.shape[2] != 3:
        raise GaitError(f"vias_rad must have shape (P, V, 3), got {vias.shape}")
    if not np.all(np.isfinite(vias)):
        raise GaitError("vias_rad must be finite (rad)")
    for value, name, unit in (
        (joint_speed_rad_s, "joint_speed_rad_s", "rad/s"),
        (sample_rate_hz, "sample_rate_hz", "Hz"),
    ):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise GaitError(f"{name} must be a finite number > 0 {unit}, got {value!r}")
    if cycle not in CYCLES:
        raise GaitError(choice_text("cycle", cycle, CYCLES))
    closed = cycle == "closed"
    if closed:
        vias = close_vias(vias)
    n_pop = vias.shape[0]
    delta = np.diff(vias, axis=1)  # (P, V-1, 3)
    seg, ends, total = segment_times(vias, joint_speed_rad_s)
    lengths, interval = trajectory_sampling(total, float(sample_rate_hz), closed)
    n_samples = int(lengths.max()) if n_pop else 1
    k = np.arange(n_samples)
    if closed:
        periods = (lengths - 1)[:, None]
        time = total[:, None] * (k[None, :] / periods)  # (P, S), as the compiled loop
        # a motionless gait: its two samples one sensor period apart, as `sample_interval_s`
        time = np.where((total > 0)[:, None], time, k[None, :] / sample_rate_hz)
    else:
        time = np.broadcast_to(k / sample_rate_hz, (n_pop, n_samples))
    if delta.shape[1] == 0:
        q = np.broadcast_to(vias[:, :1], (n_pop, n_samples, 3)).copy()
    else:
        # Segment of each sample: how many segment ends lie at or before t (broadcast, no loop).
        index = np.sum(time[:, :, None] >= ends[:, None, :], axis=2)
        index = np.minimum(index, delta.shape[1] - 1)  # (P, S); t >= T stays on the last one
        # Flat row indices into the (P * (V-1)) segments: plain fancy indexing is cheaper than
        # take_along_axis, with the same values.
        flat = np.arange(n_pop)[:, None] * delta.shape[1] + index
        t0 = (ends - seg).ravel()[flat]
        dur = seg.ravel()[flat]
        frac = np.clip((time - t0) / np.where(dur > 0, dur, 1.0), 0.0, 1.0)
        frac = np.where(dur > 0, frac, 1.0)
        base = vias[:, :-1].reshape(-1, 3)[flat]
        step = delta.reshape(-1, 3)[flat]
        q = base + frac[..., None] * step
    if closed:  # the end of the cycle and its padding: the start pose exactly
        q = np.where((k[None, :] >= lengths[:, None] - 1)[..., None], vias[:, :1], q)
    mask = k[None, :] < lengths[:, None]
    return Trajectory(
        q=q,
        mask=mask,
        lengths=lengths,
        duration_s=total,
        segment_duration_s=seg,
        time_s=np.ascontiguousarray(time),
        sample_interval_s=interval,
        sample_rate_hz=float(sample_rate_hz),
        joint_speed_rad_s=float(joint_speed_rad_s),
        closed=closed,
    )


def trajectory_sampling(
    duration_s: np.ndarray, sample_rate_hz: float, closed: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Samples per gait and the time between them, for cycles lasting `duration_s` (P,) s.

    Open gaits: floor(T f) + 1 samples (`kernel.sample_count`), 1/f apart. Closed cycles:
    N + 1 samples with N = round(T f) >= 1 (`kernel.period_count`), T/N apart (a motionless
    gait: 2 samples, 1/f apart).

    Returns:
        (lengths (P,) int64, interval (P,) s).

    """
    total = np.asarray(duration_s, dtype=float)
    if not closed:
        lengths = sample_count(total, sample_rate_hz).astype(np.int64)
        return lengths, np.full(total.shape, 1.0 / sample_rate_hz)
    periods = period_count(total, sample_rate_hz).astype(np.int64)
    interval = np.where(total > 0, total / periods, 1.0 / sample_rate_hz)
    return periods + 1, interval


def segment_times(
    vias_rad: np.ndarray, joint_speed_rad_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Durations and end times of the via-to-via segments at constant joint speed, s.

    Segment i lasts max_j |delta_ij| / omega (the fastest joint runs at omega).

    Args:
        vias_rad: (P, V, 3) absolute via joint angles, rad.
        joint_speed_rad_s: omega, rad/s.

    Returns:
        (durations (P, V-1), end times (P, V-1), cycle durations (P,)).

    """
    seg = np.max(np.abs(np.diff(vias_rad, axis=1)), axis=2, initial=0.0) / joint_speed_rad_s
    ends = np.cumsum(seg, axis=1)
    total = ends[:, -1] if ends.shape[1] else np.zeros(len(vias_rad))
    return seg, ends, total


def check_trajectory_size(
    vias_rad: np.ndarray,
    joint_speed_rad_s: float,
    sample_rate_hz: float,
    n_soils: int,
    closed: bool = False,
    padded: bool = True,
) -> None:
    """Check the samples a population of gaits would need before any array is allocated.

    Uses the sample count of `sample_trajectory` (`trajectory_sampling`). The padded (P, S)
    and (T, P, S) arrays exist only when the intermediates are kept (`padded`); the compiled
    loop alone works gait by gait in buffers of one gait's (S, T) samples, which the per-gait
    limit bounds (at most `MAX_SAMPLES_PER_GAIT` x `MAX_SOILS`).

    Args:
        vias_rad: (P, V, 3) absolute via joint angles, rad (for a closed cycle, with the start
            appended: `close_vias`).
        joint_speed_rad_s: omega, rad/s, > 0.
        sample_rate_hz: f, Hz, > 0.
        n_soils: T, the number of soils.
        closed: the gaits are closed cycles.
        padded: the padded batch arrays will be allocated (`keep_intermediates`).

    Raises:
        ConfigError: a gait's samples exceed `gaitbounce.limits.MAX_SAMPLES_PER_GAIT`, or, with
            `padded`, the padded batch exceeds `MAX_BATCH_SAMPLES` (P x S) or
            `MAX_SOIL_BATCH_SAMPLES` (T x P x S).

    """
    vias = np.asarray(vias_rad, dtype=float)
    n_pop = vias.shape[0]
    if n_pop == 0 or vias.shape[1] < 2:
        return
    with np.errstate(over="ignore", invalid="ignore"):
        totals = segment_times(vias, joint_speed_rad_s)[2]
        periods = totals * sample_rate_hz
    worst = int(np.argmax(np.where(np.isfinite(periods), periods, np.inf)))
    if not (math.isfinite(periods[worst]) and periods[worst] < MAX_SAMPLES_PER_GAIT):
        raise ConfigError(
            f"gait {worst} needs {periods[worst] + 1:.3g} samples per cycle ({sample_rate_hz:g} "
            f"Hz x {periods[worst] / sample_rate_hz:.3g} s at {joint_speed_rad_s:g} rad/s); the "
            f"limit is {MAX_SAMPLES_PER_GAIT} (gaitbounce.limits.MAX_SAMPLES_PER_GAIT): raise "
            f"the joint speed or lower the sample rate"
        )
    if not padded:
        return
    longest = int(np.max(trajectory_sampling(totals, float(sample_rate_hz), closed)[0]))
    batch = n_pop * longest
    if batch > MAX_BATCH_SAMPLES:
        raise ConfigError(
            f"{n_pop} gaits x {longest} samples = {batch} samples exceed the limit "
            f"of {MAX_BATCH_SAMPLES} (gaitbounce.limits.MAX_BATCH_SAMPLES); evaluate smaller "
            f"batches"
        )
    if batch * n_soils > MAX_SOIL_BATCH_SAMPLES:
        raise ConfigError(
            f"{n_soils} soils x {batch} samples = {batch * n_soils} exceed the limit of "
            f"{MAX_SOIL_BATCH_SAMPLES} (gaitbounce.limits.MAX_SOIL_BATCH_SAMPLES); evaluate "
            f"smaller batches or fewer soils"
        )
