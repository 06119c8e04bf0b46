"""Eq. 5-8 on small hand-made arrays, and the named scalar fitnesses."""

import numpy as np
import pytest

from gaitbounce.errors import ConfigError, GaitbounceError
from gaitbounce.model.objectives import (
    OBJECTIVE_KEYS,
    OBJECTIVE_SCALES,
    discriminability,
    distance,
    efficiency,
    energy,
    probe,
    scalar_fitness,
    valid_pairs,
)


def test_discriminability_is_the_mean_squared_distance_of_consecutive_soils():
    # Three soils, one gait, 2-bin spectra: |a-b|^2 = 1 + 4 = 5, |b-c|^2 = 9 + 0 = 9 -> mean 7.
    spectra = np.array([[[0.0, 0.0]], [[1.0, 2.0]], [[4.0, 2.0]]])
    assert discriminability(spectra).tolist() == [7.0]


def test_discriminability_compares_only_neighbours_in_the_given_order():
    a, b, c = [0.0], [1.0], [3.0]
    abc = discriminability(np.array([[a], [b], [c]]))[0]  # (1 + 4) / 2
    acb = discriminability(np.array([[a], [c], [b]]))[0]  # (9 + 4) / 2
    assert (abc, acb) == (2.5, 6.5)


def test_discriminability_is_batched_over_gaits():
    spectra = np.zeros((2, 3, 4))
    spectra[1, 1] = 1.0  # only gait 1 differs between the two soils: 4 bins x 1^2
    assert discriminability(spectra).tolist() == [0.0, 4.0, 0.0]


def test_discriminability_needs_two_soils():
    with pytest.raises(GaitbounceError, match="T >= 2"):
        discriminability(np.zeros((1, 2, 128)))


# One gait, 6 samples: in the air, planted at y = 40 mm, pulled back to -10 mm, lifted, moved.
TIP_Y = np.array([[0.050, 0.040, 0.020, 0.000, -0.010, 0.030]])
ALPHA = np.array([[False, True, True, True, True, False]])
MASK = np.ones((1, 6), bool)


def test_distance_counts_only_steps_with_both_samples_in_contact():
    # Contact steps: 40->20, 20->0, 0->-10: sum dy = -50 mm, so the body moves +50 mm.
    assert distance(TIP_Y, ALPHA, MASK)[0] == pytest.approx(0.050, abs=1e-15)


def test_distance_is_negative_when_the_planted_tip_pushes_forward():
    assert distance(TIP_Y[:, ::-1], ALPHA[:, ::-1], MASK)[0] == pytest.approx(-0.050, abs=1e-15)


def test_distance_ignores_padding_samples():
    mask = MASK.copy()
    mask[0, 4:] = False  # samples 0-3 stay valid: contact steps 40 -> 20 -> 0 mm
    assert distance(TIP_Y, ALPHA, mask)[0] == pytest.approx(0.040, abs=1e-15)


def test_probe_squares_the_travel_of_each_contact_phase():
    # Two phases: +30 mm then -10 mm (back and forth would cancel in Eq. 6 but not here).
    tip_y = np.array([[0.0, 0.0, 0.010, 0.030, 0.030, 0.030, 0.020]])
    alpha = np.array([[False, True, True, True, False, True, True]])
    mask = np.ones((1, 7), bool)
    assert probe(tip_y, alpha, mask)[0] == pytest.approx(0.030**2 + 0.010**2, rel=1e-12)
    assert distance(tip_y, alpha, mask)[0] == pytest.approx(-0.030 + 0.010, abs=1e-15)


def test_a_scrub_back_and_forth_is_not_a_probe():
    # Planted, scrubbed 50 mm back and 50 mm forward in one contact phase: the net travel is 0,
    # the path is 100 mm, so Eq. 7 (the absolute distance traveled) is (100 mm)^2.
    back = np.linspace(0.040, -0.010, 26)
    tip_y = np.concatenate([back, back[::-1][1:]])[None]
    contact = np.ones_like(tip_y, bool)
    path = np.sum(np.abs(np.diff(tip_y)))
    assert path == pytest.approx(0.100, abs=1e-12)
    assert probe(tip_y, contact, contact)[0] >= path**2 - 1e-15
    assert probe(tip_y, contact, contact)[0] == pytest.approx(0.100**2, rel=1e-12)
    assert distance(tip_y, contact, contact)[0] == pytest.approx(0.0, abs=1e-15)


def test_a_pure_down_and_up_probe_scores_zero():
    # The tip goes straight down (z) and up at y = 40 mm: no travel along y while planted.
    tip_y = np.full((1, 9), 0.040)
    alpha = np.array([[False, False, True, True, True, True, True, False, False]])
    mask = np.ones((1, 9), bool)
    assert probe(tip_y, alpha, mask)[0] == 0.0


def test_a_closed_cycle_joins_the_contact_phase_across_its_end():
    # Planted at the start and at the end of a closed cycle (the last sample is the first):
    # the phase 0 -> 10 mm at the end continues into 10 -> 30 mm at the start, one phase of 30 mm
    # (in an open gait, two phases: 20^2 + 10^2 mm^2).
    tip_y = np.array([[0.010, 0.020, 0.030, 0.030, 0.0, 0.0, 0.010]])
    alpha = np.array([[True, True, True, False, False, True, True]])
    mask = np.ones((1, 7), bool)
    assert probe(tip_y, alpha, mask, closed=True)[0] == pytest.approx(0.030**2, rel=1e-12)
    assert probe(tip_y, alpha, mask)[0] == pytest.approx(0.020**2 + 0.010**2, rel=1e-12)
    # all in contact: one phase either way
    planted = np.ones((1, 7), bool)
    y = np.array([[0.0, 0.010, 0.0, -0.010, 0.0, 0.005, 0.0]])
    assert probe(y, planted, mask, closed=True)[0] == pytest.approx(0.050**2, rel=1e-12)
    assert probe(y, planted, mask)[0] == pytest.approx(0.050**2, rel=1e-12)


def test_a_pair_of_soils_beyond_eq_1s_range_adds_nothing_to_eq_5():
    # Three soils, |a-b|^2 = 5, |b-c|^2 = 9; soil a sinks beyond D/2 on 3 samples: (0 + 9) / 2.
    spectra = np.array([[[0.0, 0.0]], [[1.0, 2.0]], [[4.0, 2.0]]])
    invalid = np.array([[3], [0], [0]])
    pairs = valid_pairs(invalid)
    assert pairs.tolist() == [[False], [True]]
    assert discriminability(spectra, pairs).tolist() == [4.5]  # never more than all pairs' 7


def test_efficiency_is_distance_per_energy_and_zero_without_energy():
    values = efficiency(np.array([0.05, 0.05, -0.02, 0.0]), np.array([1.0, 2.5, 0.5, 0.0]))
    np.testing.assert_allclose(values, [0.05, 0.02, -0.04, 0.0])


def test_probe_is_zero_for_a_planted_tip_that_does_not_slide():
    tip_y = np.full((1, 5), 0.04)
    assert probe(tip_y, np.ones((1, 5), bool), np.ones((1, 5), bool))[0] == 0.0


def test_probe_does_not_depend_on_the_sampling_rate():
    coarse = np.linspace(0.04, -0.01, 5)[None]
    fine = np.linspace(0.04, -0.01, 500)[None]
    pc = probe(coarse, np.ones_like(coarse, bool), np.ones_like(coarse, bool))[0]
    pf = probe(fine, np.ones_like(fine, bool), np.ones_like(fine, bool))[0]
    assert pc == pytest.approx(0.050**2) and pf == pytest.approx(0.050**2)


def test_energy_charges_contact_and_air_rotation_at_their_own_rates():
    # Joint 1 turns 0.1 rad per step: steps 0-1 and 3-4 in the air (alpha products 0),
    # steps 1-2 and 2-3 in contact. One arm: 2 x 0.1 x e_n + 2 x 0.1 x e_c.
    q = np.zeros((1, 5, 3))
    q[0, :, 0] = [0.0, 0.1, 0.2, 0.3, 0.4]
    alpha = np.array([[False, True, True, True, False]])
    mask = np.ones((1, 5), bool)
    e = energy(q, alpha, mask, noncontact_j_per_rad=0.1, contact_j_per_rad=0.4, arms=1)
    assert e[0] == pytest.approx(0.2 * 0.1 + 0.2 * 0.4, abs=1e-15)
    assert energy(q, alpha, mask, 0.1, 0.4, arms=2)[0] == pytest.approx(0.2, abs=1e-15)


def test_energy_sums_absolute_rotation_over_the_joints():
    q = np.zeros((1, 3, 3))
    q[0, 1] = [0.1, -0.2, 0.3]  # |.|_1 = 0.6, then back: 0.6 again
    e = energy(q, np.zeros((1, 3), bool), np.ones((1, 3), bool), 1.0, 5.0, arms=1)
    assert e[0] == pytest.approx(1.2, abs=1e-15)


def test_scalar_fitness_signs_and_scales():
    values = {
        "discriminability": np.array([2e-3]),
        "distance": np.array([0.10]),
        "probe": np.array([0.0]),
        "energy": np.array([3.0]),
        "efficiency": np.array([0.10 / 3.0]),
    }
    d_scale, y_scale, e_scale, c_scale = (
        OBJECTIVE_SCALES[k] for k in ("discriminability", "distance", "energy", "efficiency")
    )
    assert scalar_fitness(values, "discriminability")[0] == pytest.approx(-2e-3 / d_scale)
    assert scalar_fitness(values, "efficiency")[0] == pytest.approx(-(0.10 / 3.0) / c_scale)
    assert scalar_fitness(values, "energy")[0] == pytest.approx(3.0 / e_scale)
    weighted = scalar_fitness(values, "disc+distance", {"distance": 0.5})[0]
    assert weighted == pytest.approx(-2e-3 / d_scale - 0.5 * 0.10 / y_scale)


@pytest.mark.parametrize(
    ("name", "weights", "message"),
    [
        ("speed", None, "unknown objective set"),
        ("efficiency", {"probe": 1.0}, "unknown weight 'probe'; valid: efficiency"),
        ("disc+distance", {"distanse": 1.0}, r"'distanse' \(did you mean 'distance'\?\)"),
        ("disc+distance", {"distance": -1.0}, ">= 0"),
        ("disc+distance", {"distance": float("nan")}, ">= 0"),
    ],
)
def test_scalar_fitness_rejects_bad_sets_and_weights(name, weights, message):
    values = {k: np.zeros(1) for k in OBJECTIVE_KEYS}
    with pytest.raises(ConfigError, match=message):
        scalar_fitness(values, name, weights)
