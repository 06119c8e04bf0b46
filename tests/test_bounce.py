"""Contact, Eq. 3 and Eq. 4 at hand-computed tip positions, and the bounce shapes of the presets."""

import math

import numpy as np
import pytest

from gaitbounce.errors import ConfigError
from gaitbounce.model.bounce import bounce, bounce_noncompliant, contact
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.soils import default_soils, get_soil

R = 0.0375  # body radius r, m
L = 0.2032  # body length l, m


def test_contact_is_strictly_below_the_resting_ground():
    tips = np.array([[0, 0.05, -0.0374], [0, 0.05, -0.0375], [0, 0.05, -0.0376]])
    assert contact(tips, R).tolist() == [False, False, True]


def test_noncompliant_bounce_matches_eq_3_by_hand():
    # Tip 20 mm below the ground, 50 mm ahead of the front: atan(0.020 / (0.2032 + 0.050)).
    tip = np.array([0.0, 0.050, -0.0575])
    assert bounce_noncompliant(tip, R, L) == pytest.approx(math.atan(0.020 / 0.2532), abs=1e-15)
    # 10 mm below, 30 mm behind the front: atan(0.010 / 0.1732) = atan(0.057737)
    # = 0.057737 - 0.057737^3 / 3 + ... = 0.0576727 rad.
    tip = np.array([0.0, -0.030, -0.0475])
    assert bounce_noncompliant(tip, R, L) == pytest.approx(0.0576727, abs=1e-7)


def test_noncompliant_bounce_is_zero_above_the_ground():
    tip = np.array([[0.0, 0.05, -0.030], [0.0, 0.05, 0.02]])
    assert bounce_noncompliant(tip, R, L).tolist() == [0.0, 0.0]


def test_geometric_bounce_subtracts_the_sinkage_from_the_depth():
    tip = np.array([[0.0, 0.050, -0.0575]])  # 20 mm deep
    sink = np.array([[0.005], [0.030]])  # 5 mm, then deeper than the stroke
    b = bounce(tip, sink, R, L, "geometric")
    assert b.shape == (2, 1)
    assert b[0, 0] == pytest.approx(math.atan(0.015 / 0.2532), abs=1e-15)
    assert b[1, 0] == 0.0


def test_paper_bounce_subtracts_s_over_the_lever_from_the_angle_and_stops_at_zero():
    # Eq. 4 as printed, D_tip = l + y = 0.2032 + 0.050 = 0.2532 m (the lever of Eq. 3).
    tip = np.array([[0.0, 0.050, -0.0575]])  # 20 mm deep: B_nc = atan(0.020 / 0.2532)
    sink = np.array([[0.005], [0.030]])  # 5 mm: s / D_tip = 0.0197472 rad; then 30 mm
    b = bounce(tip, sink, R, L, "paper")
    # atan(0.0789889) = 0.0788253 rad (by its series), minus 0.005 / 0.2532 = 0.0197472 rad
    assert b[0, 0] == pytest.approx(0.0788253 - 0.0197472, abs=1e-7)
    assert b[0, 0] == pytest.approx(math.atan(0.020 / 0.2532) - 0.005 / 0.2532, abs=1e-15)
    assert b[1, 0] == 0.0  # 0.0788 - 0.1185 < 0: the tip sank more than its depth


def test_the_paper_form_is_the_first_order_expansion_of_the_geometric_form():
    # atan((d - s) / L) = atan(d / L) - s / (L (1 + (d / L)^2)) + O(s^2): for a small s the two
    # differ by (d / L)^2 of the sinkage term.
    tip = np.array([[0.0, 0.050, -0.0575]])
    small = np.array([[1e-5]])
    paper = bounce(tip, small, R, L, "paper")[0, 0]
    geometric = bounce(tip, small, R, L, "geometric")[0, 0]
    lever, depth = 0.2532, 0.020
    expected = 1e-5 / lever * (1 - 1 / (1 + (depth / lever) ** 2))
    assert geometric - paper == pytest.approx(expected, rel=1e-3)


def test_both_models_reduce_to_eq_3_on_rigid_ground():
    tips = np.array([[0.0, y, z] for y in (-0.05, 0.0, 0.06) for z in (-0.09, -0.05, -0.02)])
    zero = np.zeros((1, len(tips)))
    expected = bounce_noncompliant(tips, R, L)
    for model in ("geometric", "paper"):
        assert np.array_equal(bounce(tips, zero, R, L, model)[0], expected)


def test_bounce_is_zero_off_the_ground_whatever_the_sinkage():
    tip = np.array([[0.0, 0.05, -0.02]])
    assert bounce(tip, np.array([[-0.01]]), R, L)[0, 0] == 0.0


def test_unknown_bounce_model_is_rejected():
    with pytest.raises(ConfigError, match="bounce_model"):
        bounce(np.zeros((1, 3)), np.zeros((1, 1)), R, L, "linear")


def _bounce_of(robot, gait, soils, **settings):
    from gaitbounce.model.evaluator import EvaluatorSettings

    ev = Evaluator(robot, soils, EvaluatorSettings(**settings)).evaluate_gait(gait)
    n = ev.trajectory.lengths[0]
    return ev.bounce[:, 0, :n], ev


def test_swimming_bounce_on_the_hard_floor_is_a_flattened_bell(robot):
    """Fig. 3: zero at both ends, a rise, a plateau in the middle, a fall; a closed cycle."""
    floor = get_soil("hard_floor")
    b, ev = _bounce_of(robot, Gait.preset("swimming", robot), [floor, get_soil("dry_sand_lll")])
    curve = b[0]
    assert curve[0] == 0.0 and curve[-1] == 0.0
    np.testing.assert_array_equal(ev.joint_trajectory_rad[-1], ev.joint_trajectory_rad[0])
    on = np.flatnonzero(curve > 0)
    assert len(on) > 20  # one contact phase ...
    assert np.all(np.diff(on) == 1)  # ... without gaps
    peak = curve.max()
    plateau = np.flatnonzero(curve > 0.9 * peak)
    # The plateau holds a sizeable share of the contact phase, in its middle.
    assert len(plateau) > 0.3 * len(on)
    assert on[0] < plateau[0] and plateau[-1] < on[-1]
    # The tip pulls back along a line through the back contact point, so B stays near constant.
    assert np.ptp(curve[plateau]) < 0.1 * peak
    # The peak equals Eq. 3 at the deepest tip, computed independently from the tip positions.
    tip = ev.contact_point[0, : ev.trajectory.lengths[0]]  # the tip cylinder's lowest point
    depth = -R - tip[:, 2]
    assert peak == pytest.approx(np.max(np.arctan(np.maximum(depth, 0) / (L + tip[:, 1]))))


def test_swimming_gives_six_distinct_bounce_curves_ordered_by_sinkage(robot):
    soils = default_soils()
    b, _ = _bounce_of(robot, Gait.preset("swimming", robot), soils)
    peaks = b.max(axis=1)
    # Soils are ordered by decreasing sinkage, so the bounce peak grows along the list.
    assert np.all(np.diff(peaks) > 0)
    for i in range(len(soils)):
        for j in range(i):
            assert np.max(np.abs(b[i] - b[j])) > 1e-3  # rad, visibly different curves


def test_paper_and_geometric_bounce_agree_within_0_3_deg_on_the_swimming_gait(robot):
    """Eq. 4 read with D_tip = l + y: no soil is flattened, six distinct curves."""
    soils = default_soils()
    gait = Gait.preset("swimming", robot)
    paper, _ = _bounce_of(robot, gait, soils, bounce_model="paper")
    geometric, _ = _bounce_of(robot, gait, soils)
    assert np.degrees(np.max(np.abs(paper - geometric))) < 0.3
    assert np.all(paper.max(axis=1) > np.radians(2.0))  # every soil lifts the body
    assert np.all(np.diff(paper.max(axis=1)) > 0)
