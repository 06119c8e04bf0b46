"""Closed and open trajectories (gaitbounce.model.trajectory) against hand computations."""

import math

import numpy as np
import pytest

from gaitbounce.errors import GaitError
from gaitbounce.model.gait import decode_genomes
from gaitbounce.model.trajectory import close_vias, sample_trajectory, trajectory_sampling


def _one_delta(delta_deg):
    """A genome's vias: start (40, -10, 60) deg, one delta on the shoulder pitch."""
    genome = np.zeros(27, dtype=np.int64)
    genome[:3] = (40, -10, 60)
    genome[4] = delta_deg
    return decode_genomes(genome)


def test_an_open_gait_ends_at_its_last_via_sampled_at_k_over_f():
    # 30 deg at 1 rad/s: T = 0.5236 s; at 50 Hz floor(26.18) + 1 = 27 samples, 1/50 s apart.
    traj = sample_trajectory(_one_delta(30), 1.0, 50.0, "open")
    assert traj.lengths.tolist() == [27] and not traj.closed
    assert traj.duration_s[0] == pytest.approx(math.radians(30))
    np.testing.assert_allclose(traj.time_s[0, :27], np.arange(27) / 50.0)
    assert traj.sample_interval_s[0] == 1 / 50.0
    # the tail shorter than one period is not sampled: the last sample is 0.18 periods short
    assert traj.q[0, 26, 1] == pytest.approx(math.radians(-10 + 26 / 50.0 / math.radians(1)))


def test_a_closed_cycle_returns_to_the_start_in_a_whole_number_of_intervals():
    # 15 deg there and 15 deg back at 1 rad/s: T = 2 x 0.2618 = 0.5236 s; at 50 Hz
    # N = round(26.18) = 26 intervals of T / 26 = 20.14 ms, 27 samples, the last = the first.
    vias = _one_delta(15)
    traj = sample_trajectory(vias, 1.0, 50.0, "closed")
    assert traj.closed and traj.lengths.tolist() == [27]
    assert traj.duration_s[0] == pytest.approx(2 * math.radians(15))
    assert traj.sample_interval_s[0] == pytest.approx(2 * math.radians(15) / 26)
    np.testing.assert_allclose(traj.time_s[0, :27], np.arange(27) * 2 * math.radians(15) / 26)
    np.testing.assert_array_equal(traj.q[0, 26], traj.q[0, 0])  # exactly the start pose
    np.testing.assert_array_equal(traj.q[0, 0], vias[0, 0])
    # half way (sample 13 at t = T / 2) the arm is at the far via, 15 deg up the pitch
    assert traj.q[0, 13, 1] == pytest.approx(math.radians(5), abs=1e-12)
    # the way back mirrors the way out
    np.testing.assert_allclose(traj.q[0, 13 + 6], traj.q[0, 13 - 6], atol=1e-12)


def test_the_closed_cycle_rounds_to_the_nearest_whole_number_of_intervals():
    lengths, interval = trajectory_sampling(np.array([0.5, 0.51, 0.0]), 3.0, closed=True)
    # T f = 1.5 -> 2 intervals; 1.53 -> 2; a motionless cycle: 1 interval of 1/f (two samples)
    assert lengths.tolist() == [3, 3, 2]
    np.testing.assert_allclose(interval, [0.25, 0.255, 1 / 3.0])
    lengths, interval = trajectory_sampling(np.array([0.5, 0.0]), 3.0, closed=False)
    assert lengths.tolist() == [2, 1]  # floor(1.5) + 1, floor(0) + 1


def test_close_vias_appends_each_start():
    vias = decode_genomes(np.arange(54).reshape(2, 27) % 7)
    closed = close_vias(vias)
    assert closed.shape == (2, 10, 3)
    np.testing.assert_array_equal(closed[:, -1], vias[:, 0])
    np.testing.assert_array_equal(closed[:, :-1], vias)


def test_an_unknown_cycle_is_refused():
    with pytest.raises(GaitError, match="cycle"):
        sample_trajectory(_one_delta(15), 1.0, 50.0, "periodic")
