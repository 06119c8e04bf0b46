"""Collision culling (gaitbounce.collision): corpus, independent oracle, Coal trap, culling."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from gaitbounce.collision import agents, bound, cull, exact
from gaitbounce.errors import ConfigError, GaitError
from gaitbounce.model.gait import N_VIAS, joint_limits_deg, random_genomes

CORPUS = json.loads((Path(__file__).parent / "data" / "collision_cases.json").read_text())
POSE_CASES = {case["name"]: case for case in CORPUS["pose_cases"]}
GENOME_CASES = {case["name"]: case for case in CORPUS["genome_cases"]}
BAND_M = 1e-6


# ------------------------------------------------------------------------ regression corpus
@pytest.mark.parametrize("name", sorted(POSE_CASES))
def test_corpus_pose_gets_the_expected_verdict_from_every_agent(robot, name):
    case = POSE_CASES[name]
    q = np.radians(np.array([case["q_deg"]], dtype=float))
    got = {agent: bool(agents.AGENT_FUNCTIONS[agent](robot, q)[0]) for agent in case["expect"]}
    assert got == case["expect"]


@pytest.mark.parametrize("name", sorted(POSE_CASES))
def test_corpus_positions_derived_by_hand_match_the_model(robot, name):
    case = POSE_CASES[name]
    kin = robot.kinematics(np.radians(np.array(case["q_deg"], dtype=float)))
    np.testing.assert_allclose(kin.elbow, case["elbow_m"], atol=1e-6)
    np.testing.assert_allclose(kin.fingertip, case["fingertip_m"], atol=1e-6)


@pytest.mark.parametrize("name", sorted(GENOME_CASES))
def test_corpus_genome_is_culled_as_expected(robot, name):
    case = GENOME_CASES[name]
    res = cull.cull_genomes(robot, np.array(case["genome"]), case["agents"], swept=case["swept"])
    assert res.culled[0].tolist() == case["expect_culled"]
    assert res.genomes[0].tolist() == case["expect_genome"]
    assert res.culled_by[0].tolist() == case["expect_culled_by"]
    assert res.original[0].tolist() == case["genome"]


def test_near_miss_pair_straddles_the_surface_by_one_millimetre(robot):
    # The hand formula of the corpus: the fingertip's bottom line at x = -10 mm.
    for name, gap_m in (("near_miss_plus_1mm", 1e-3), ("near_miss_minus_1mm", -1e-3)):
        tip = np.array(POSE_CASES[name]["fingertip_m"])
        r = robot.params.body_radius_m
        half_width = robot.params.tip_width_m / 2
        radius = robot.params.tip_diameter_m / 2
        nearest_x = abs(tip[0]) - half_width
        gap = np.hypot(nearest_x, tip[2] - radius) - r
        assert gap == pytest.approx(gap_m, abs=2e-6)


def test_points_pass_but_exact_agent_catches_forearm_and_tip_cases(robot):
    for name in ("points_pass_tip_grazes", "near_miss_minus_1mm"):
        q = np.radians(np.array([POSE_CASES[name]["q_deg"]], dtype=float))
        assert not any(agents.AGENT_FUNCTIONS[a](robot, q)[0] for a in agents.PAPER_AGENTS)
        assert exact.collides_exact(robot, q)[0]


# ------------------------------------------------------------------------ independent oracle
# Exact shapes from Pinocchio's own placement of the URDF collision cylinders (not from
# collision.py), the forearm as the capsule elbow frame -> fingertip frame. Capsule pairs: the
# distance from a point to a solid cylinder or capsule is closed form and convex along a segment,
# so a ternary search on the capsule's axis gives the exact distance. Cylinder pairs: alternating
# projections, certified by a separating plane (free by more than the band) or by a point inside
# both shapes shrunk by the band (penetrating by more than the band).
def _project(p, c, u, h, rho, capsule):
    t = np.einsum("ij,ij->i", p - c, u)
    axis_point = c + np.clip(t, -h, h)[:, None] * u
    w = p - axis_point
    w = np.where(capsule[:, None], w, w - np.einsum("ij,ij->i", w, u)[:, None] * u)
    norm = np.linalg.norm(w, axis=1)
    scale = np.where(norm > rho, rho / np.maximum(norm, 1e-300), 1.0)
    return axis_point + w * scale[:, None]


def _inside(p, c, u, h, rho, capsule):
    t = np.einsum("ij,ij->i", p - c, u)
    w = p - c - np.clip(t, -h, h)[:, None] * u
    w = np.where(capsule[:, None], w, w - np.einsum("ij,ij->i", w, u)[:, None] * u)
    return (np.einsum("ij,ij->i", w, w) <= rho**2) & (capsule | (np.abs(t) <= h))


def _support(n, c, u, h, rho, capsule):
    nu = np.einsum("ij,ij->i", n, u)
    nn = np.einsum("ij,ij->i", n, n)
    perp = np.where(capsule, np.sqrt(nn), np.sqrt(np.maximum(nn - nu**2, 0.0)))
    return np.einsum("ij,ij->i", n, c) + h * np.abs(nu) + rho * perp


def _take(shape, idx):
    return tuple(v[idx] for v in shape)


def _shrink(shape, e):
    return (shape[0], shape[1], shape[2] - e, shape[3] - e, shape[4])


def _classify_convex(a_shape, b_shape, iters=400):
    """1 penetrating by > band, 0 apart by > band, -1 undecided (the band)."""
    out = np.full(len(a_shape[0]), -1)
    todo = np.arange(len(out))
    x = a_shape[0].copy()
    for _ in range(iters):
        if len(todo) == 0:
            break
        a, b = _take(a_shape, todo), _take(b_shape, todo)
        y = _project(x[todo], *b)
        xn = _project(y, *a)
        x[todo] = xn
        d = y - xn
        nd = np.linalg.norm(d, axis=1)
        n = d / np.maximum(nd, 1e-300)[:, None]
        free = (nd > 0) & (-_support(-n, *b) - _support(n, *a) > BAND_M)
        out[todo[free]] = 0
        todo = todo[~free & ~(_inside(xn, *b) | (nd < 1e-12))]
    a_test, b_test = _shrink(a_shape, BAND_M), _shrink(b_shape, BAND_M)
    a_iter, b_iter = _shrink(a_shape, 1.01 * BAND_M), _shrink(b_shape, 1.01 * BAND_M)
    todo = np.flatnonzero(out != 0)
    x = a_iter[0].copy()
    for _ in range(iters):
        if len(todo) == 0:
            break
        a, b = _take(a_iter, todo), _take(b_iter, todo)
        xn = _project(_project(x[todo], *b), *a)
        y = _project(xn, *b)
        x[todo] = xn
        hit = _inside(xn, *_take(b_test, todo)) & _inside(xn, *_take(a_test, todo))
        out[todo[hit]] = 1
        d = y - xn
        nd = np.linalg.norm(d, axis=1)
        n = d / np.maximum(nd, 1e-300)[:, None]
        apart = (nd > 0) & (-_support(-n, *b) - _support(n, *a) > 0)
        todo = todo[~hit & ~apart]
    return out


def _point_distance(p, c, u, h, rho, capsule):
    t = np.einsum("ij,ij->i", p - c, u)
    w = p - c - np.clip(t, -h, h)[:, None] * u
    w = np.where(capsule[:, None], w, w - np.einsum("ij,ij->i", w, u)[:, None] * u)
    radial = np.maximum(np.linalg.norm(w, axis=1) - rho, 0.0)
    axial = np.where(capsule, 0.0, np.maximum(np.abs(t) - h, 0.0))
    return np.hypot(radial, axial)


def _classify_capsule(a_shape, b_shape, iters=64):
    """Golden-section search along the capsule's axis (the distance to b is convex there)."""
    c, u, h, rho, _ = a_shape
    start, end = c - h[:, None] * u, c + h[:, None] * u

    def f(s):
        return _point_distance(start + s[:, None] * (end - start), *b_shape)

    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    lo, hi = np.zeros(len(c)), np.ones(len(c))
    m1, m2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    f1, f2 = f(m1), f(m2)
    for _ in range(iters):
        left = f1 <= f2
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
        new = np.where(left, hi - ratio * (hi - lo), lo + ratio * (hi - lo))
        f_new = f(new)
        m1, m2, f1, f2 = (
            np.where(left, new, m2),
            np.where(left, m1, new),
            np.where(left, f_new, f2),
            np.where(left, f1, f_new),
        )
    # the bracket is 0.618^64 ~ 4e-14 of the axis wide: the minimum over it is exact to ~1e-15 m
    signed = np.minimum(np.minimum(f1, f2), np.minimum(f(lo), f(hi))) - rho
    return np.where(signed > BAND_M, 0, np.where(signed < -BAND_M, 1, -1))


def _oracle(robot, q):
    """(N,) int: 1 collides, 0 free, -1 within the band, for symmetric arm angles q (N, 3) rad."""
    model, geom = robot.model, robot.collision_model
    data, gdata = model.createData(), geom.createData()
    gids = [geom.getGeometryId(f"left_{n}_0") for n in ("upper_arm", "fingertip_link")]
    fids = [model.getFrameId(n) for n in ("left_elbow", "left_fingertip")]
    n = len(q)
    sh = np.zeros((n, 6, 3))
    idx = [
        model.joints[model.getJointId(f"{side}_{joint}")].idx_q
        for side in ("left", "right")
        for joint in ("shoulder_roll", "shoulder_pitch", "elbow_flex")
    ]
    full = pin.neutral(model)
    for k in range(n):
        full[idx] = np.concatenate([q[k], q[k]])
        pin.framesForwardKinematics(model, data, full)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        for g, gid in enumerate(gids):
            sh[k, 2 * g] = gdata.oMg[gid].translation
            sh[k, 2 * g + 1] = gdata.oMg[gid].rotation[:, 2]
        sh[k, 4] = data.oMf[fids[0]].translation
        sh[k, 5] = data.oMf[fids[1]].translation

    def full(v):
        return np.full(n, v)

    def cylinder(name):
        g = geom.geometryObjects[geom.getGeometryId(name)]
        return g.geometry.halfLength, g.geometry.radius, g.placement

    hb, rb, body_pose = cylinder("body_0")
    hu, ru, _ = cylinder("left_upper_arm_0")
    ht, rt, _ = cylinder("left_fingertip_link_0")
    elbow, tip = sh[:, 4], sh[:, 5]
    length = np.linalg.norm(tip - elbow, axis=1)
    shapes = {
        "body_0": (
            np.tile(body_pose.translation, (n, 1)),
            np.tile(body_pose.rotation[:, 2], (n, 1)),
            full(hb),
            full(rb),
            full(False),
        ),
        "left_upper_arm_0": (sh[:, 0], sh[:, 1], full(hu), full(ru), full(False)),
        "left_fingertip_link_0": (sh[:, 2], sh[:, 3], full(ht), full(rt), full(False)),
        "left_forearm_0": (
            0.5 * (elbow + tip),
            (tip - elbow) / length[:, None],
            length / 2,
            full(robot.params.forearm_radius_m),
            full(True),
        ),
    }
    mirror = np.array([-1.0, 1.0, 1.0])
    for part in ("upper_arm", "fingertip_link", "forearm"):
        c, u, h, r, cap = shapes[f"left_{part}_0"]
        shapes[f"right_{part}_0"] = (c * mirror, u * mirror, h, r, cap)
    verdict = np.zeros(n, dtype=int)
    for pair in geom.collisionPairs:
        a = shapes[geom.geometryObjects[pair.first].name]
        b = shapes[geom.geometryObjects[pair.second].name]
        if b[4][0] and not a[4][0]:
            a, b = b, a

        def reach(s):
            return np.where(s[4], s[2] + s[3], np.hypot(s[2], s[3]))

        gap = np.linalg.norm(a[0] - b[0], axis=1) - reach(a) - reach(b)
        near = np.flatnonzero((gap <= BAND_M) & (verdict != 1))
        if len(near) == 0:
            continue
        classify = _classify_capsule if a[4][0] else _classify_convex
        res = classify(_take(a, near), _take(b, near))
        verdict[near[res == 1]] = 1
        band = near[res == -1]
        verdict[band[verdict[band] == 0]] = -1
    return verdict


def test_exact_agent_agrees_with_an_independent_oracle_on_100k_random_poses(robot):
    rng = np.random.default_rng(20260413)
    lower, upper = np.array(robot.params.joint_lower_rad), np.array(robot.params.joint_upper_rad)
    q = rng.uniform(lower, upper, size=(100_000, 3))
    oracle = _oracle(robot, q)
    verdict = exact.collides_exact(robot, q)
    decided = oracle >= 0
    assert decided.sum() >= 99_900  # the band holds a few dozen poses
    disagree = np.flatnonzero(decided & (verdict != (oracle == 1)))
    assert len(disagree) == 0, np.degrees(q[disagree[:5]])
    assert 0.3 < verdict.mean() < 0.7  # both verdicts are well represented


def test_oracle_itself_reproduces_the_corpus(robot):
    q = np.radians(np.array([c["q_deg"] for c in POSE_CASES.values()], dtype=float))
    expected = [int(c["expect"]["exact"]) for c in POSE_CASES.values()]
    assert _oracle(robot, q).tolist() == expected


# ------------------------------------------------------------------------ the Coal trap
def test_every_collision_request_has_contacts_enabled(robot):
    checker = exact.exact_checker(robot)
    assert checker.request.enable_contact
    for data in checker.pool.getGeometryDatas():
        assert all(req.enable_contact for req in data.collisionRequests)


def test_default_requests_miss_collisions_in_a_batch_that_contacts_catch(robot):
    # Why enable_contact = True: with default requests, Coal (warm-started by the previous pose
    # of the batch) reports some colliding poses free, among them deep forearm-body ones. The
    # oracle confirms every pose that only the contact-enabled path reports.
    checker = exact.exact_checker(robot)
    rng = np.random.default_rng(1)
    lower, upper = np.array(robot.params.joint_lower_rad), np.array(robot.params.joint_upper_rad)
    q = rng.uniform(lower, upper, size=(20_000, 3))
    full = checker.full_configurations(q)
    default_pool = pin.GeometryPool(robot.model, checker.geometry_model, 1)
    default = np.asarray(pin.computeCollisionsInParallel(1, default_pool, full, True), dtype=bool)
    ours = np.asarray(pin.computeCollisionsInParallel(1, checker.pool, full, True), dtype=bool)
    missed = np.flatnonzero(ours & ~default)
    assert len(missed) > 10
    assert not np.any(default & ~ours)
    truth = _oracle(robot, q[missed])
    assert np.all(truth != 0)  # none is free outside the band
    assert np.sum(truth == 1) >= len(missed) - 2


def test_forearm_capsule_spans_the_whole_forearm(robot):
    geom = exact.capsule_geometry_model(robot)
    capsule = geom.geometryObjects[geom.getGeometryId("left_forearm_0")].geometry
    assert type(capsule).__name__ == "Capsule"
    assert 2 * capsule.halfLength == pytest.approx(robot.params.forearm_length_m, abs=1e-12)
    assert capsule.radius == robot.params.forearm_radius_m


# ------------------------------------------------------------------------ fast paths
def test_numpy_shape_poses_match_pinocchio_geometry_placements(robot):
    checker = exact.exact_checker(robot)
    q = np.random.default_rng(5).uniform(-3.0, 3.0, size=(40, 3))
    rot, pos = checker.shape_poses(q)
    geom = checker.geometry_model
    gdata, data = geom.createData(), robot.model.createData()
    names = ("left_upper_arm_0", "left_forearm_0", "left_fingertip_link_0")
    for k in range(len(q)):
        pin.framesForwardKinematics(robot.model, data, robot.full_configuration(q[k]))
        pin.updateGeometryPlacements(robot.model, data, geom, gdata)
        for i, name in enumerate(names):
            placement = gdata.oMg[geom.getGeometryId(name)]
            np.testing.assert_allclose(rot[k, i], placement.rotation, atol=1e-12)
            np.testing.assert_allclose(pos[k, i], placement.translation, atol=1e-12)


def test_numpy_bound_never_clears_a_colliding_pose(robot):
    rng = np.random.default_rng(7)
    lower, upper = np.array(robot.params.joint_lower_rad), np.array(robot.params.joint_upper_rad)
    q = rng.uniform(lower, upper, size=(20_000, 3))
    checker = exact.exact_checker(robot)
    with_bound = checker.collides(q)
    np.testing.assert_array_equal(with_bound, checker.collides(q, use_bound=False))
    np.testing.assert_array_equal(with_bound[:3000], checker.collides_direct(q[:3000]))


def test_agents_keep_the_batch_shape_and_reject_bad_angles(robot):
    q = np.zeros((2, 4, 3))
    for fn in agents.AGENT_FUNCTIONS.values():
        assert fn(robot, q).shape == (2, 4)
    with pytest.raises(GaitError, match="finite"):
        exact.collides_exact(robot, np.array([0.0, np.nan, 0.0]))
    with pytest.raises(GaitError, match="shape"):
        agents.arm_arm(robot, np.zeros(4))


# ------------------------------------------------------------------------ culling
def test_swept_poses_step_no_joint_more_than_the_step(robot):
    start = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    end = np.array([[5.0, -3.0, 1.0], [10.0, 0.0, 0.5]])
    poses, owner = cull.swept_poses(start, end, step_deg=2.0)
    # motion 0: 5 deg -> 3 segments, 2 interior poses; motion 1: 0.5 deg -> no interior pose
    np.testing.assert_allclose(poses, [[5 / 3, -1.0, 1 / 3], [10 / 3, -2.0, 2 / 3]])
    assert owner.tolist() == [0, 0]


def test_culled_genome_is_what_make_culler_returns_and_lamarckian_is_a_choice(robot):
    case = GENOME_CASES["culled_via_keeps_relative_encoding"]
    genome = np.array([case["genome"]])
    res = cull.cull_genomes(robot, genome)
    np.testing.assert_array_equal(cull.make_culler(robot)(genome), res.genomes)
    np.testing.assert_array_equal(res.population(lamarckian=True), res.genomes)
    np.testing.assert_array_equal(res.population(lamarckian=False), genome)


def test_culling_a_paper_population_is_deterministic_and_leaves_no_colliding_via(robot):
    genomes = random_genomes(robot, 64, np.random.default_rng(3))
    first = cull.cull_genomes(robot, genomes)
    np.testing.assert_array_equal(first.genomes, cull.cull_genomes(robot, genomes).genomes)
    poses, defined = cull.via_poses(first.genomes)
    kept = poses[:, 1:][defined]
    assert not exact.collides_exact(robot, np.radians(kept)).any()
    # every culled via's delta is zero, every kept one is untouched
    deltas = first.genomes[:, 3:].reshape(-1, N_VIAS, 3)
    assert not deltas[first.culled].any()
    orig = first.original[:, 3:].reshape(-1, N_VIAS, 3)
    np.testing.assert_array_equal(deltas[~first.culled], orig[~first.culled])


def test_cull_statistics_count_what_the_point_agents_miss(robot):
    # One gait: the swept_through_body motion. The paper agents keep via 1 (its pose is free);
    # the exact agent finds its pose free and its motion colliding.
    genome = np.array([GENOME_CASES["swept_through_body"]["genome"]])
    stats = cull.cull_statistics(robot, genome)
    assert stats["defined_vias"] == 1
    assert stats["paper_kept_vias"] == 1
    assert stats["paper_free_exact_collides"] == 0
    assert stats["paper_free_exact_collides_swept"] == 1
    assert stats["exact_culled_share"] == 1.0


def test_bad_settings_are_rejected_with_the_allowed_values(robot):
    genome = np.zeros(27, dtype=int)
    with pytest.raises(ConfigError, match="unknown culling agent 'nope'"):
        cull.cull_genomes(robot, genome, "nope")
    with pytest.raises(ConfigError, match="step_deg"):
        cull.make_culler(robot, step_deg=0.0)
    with pytest.raises(GaitError):
        cull.cull_genomes(robot, np.zeros(5, dtype=int))


# ------------------------------------------------------------------------ CLI
def test_check_command_prints_each_agents_verdict_per_via(tmp_path, capsys):
    from gaitbounce.cli import main

    path = tmp_path / "gait.json"
    case = GENOME_CASES["culled_via_keeps_relative_encoding"]
    path.write_text(json.dumps({"name": "corpus", "genome": case["genome"]}))
    assert main(["check", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line.split() for line in lines if line[:3].strip().isdigit()}
    # via 1 = (90, 70, 0): elbow_in_body -> arm_arm, in_body, exact flag it; self_collision not
    assert rows["1"][1:8] == ["90", "70", "0", "x", "x", ".", "x"]
    assert rows["0"][4:8] == [".", ".", ".", "."]
    assert "  via 1: exact" in lines
    assert f"  culled genome: {case['expect_genome']}" in lines


def test_cull_stats_command_reports_the_shares(capsys):
    from gaitbounce.cli import main

    assert main(["cull-stats", "--n", "16", "--seed", "1", "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["gaits"] == 16
    assert 16 <= stats["defined_vias"] <= 16 * N_VIAS
    assert stats["paper_free_exact_collides"] <= stats["paper_kept_vias"]
    with pytest.raises(SystemExit) as info:  # a usage error, stating the minimum
        main(["cull-stats", "--n", "0"])
    assert info.value.code == 2
    assert "argument --n: expected an integer >= 1, got 0" in capsys.readouterr().err


# ------------------------------------------------------------------------ clearance and swept bound
def _pair_rows(geom):
    """Clearance row of each collision pair of the capsule geometry model (mirror symmetry)."""
    shape = {"upper_arm_0": bound.UPPER, "forearm_0": bound.FORE, "fingertip_link_0": bound.TIP}

    def parse(name):
        if name == "body_0":
            return "body", None
        side, rest = name.split("_", 1)
        return side, shape[rest]

    rows = []
    n_body, n_cross = len(bound.BODY_PAIRS), len(bound.CROSS_PAIRS)
    for pair in geom.collisionPairs:
        (sa, ia), (sb, ib) = (
            parse(geom.geometryObjects[k].name) for k in (pair.first, pair.second)
        )
        if sa == "body":
            rows.append(bound.BODY_PAIRS.index(ib))
        elif sa == sb:
            rows.append(n_body + n_cross + bound.SELF_PAIRS.index(tuple(sorted((ia, ib)))))
        else:
            rows.append(n_body + bound.CROSS_PAIRS.index(tuple(sorted((ia, ib)))))
    return rows


def _true_distances(robot, q):
    """(n_pairs, N) Coal's distance (clamped at 0) of each clearance row's pair, per pose."""
    checker = exact.exact_checker(robot)
    geom = checker.geometry_model
    gdata, data = geom.createData(), robot.model.createData()
    rows = _pair_rows(geom)
    out = np.full((checker.n_pairs, len(q)), np.inf)
    for k in range(len(q)):
        pin.computeDistances(robot.model, data, geom, gdata, robot.full_configuration(q[k]))
        for p, row in enumerate(rows):
            d = max(gdata.distanceResults[p].min_distance, 0.0)
            out[row, k] = min(out[row, k], d)
    return out


def test_every_clearance_row_has_a_collision_pair_of_the_model(robot):
    rows = _pair_rows(exact.exact_checker(robot).geometry_model)
    assert sorted(set(rows)) == list(range(exact.exact_checker(robot).n_pairs))


def test_clearance_is_never_larger_than_the_true_distance(robot):
    # Coal's distances on random poses are the truth; the bound may only be lower. A shape and
    # its own mirror image are exactly 2 x its distance from the plane x = 0 apart: there the
    # bound meets Coal's distance to Coal's own precision (GJK, ~1e-6 m).
    rng = np.random.default_rng(31)
    lower, upper = np.array(robot.params.joint_lower_rad), np.array(robot.params.joint_upper_rad)
    q = rng.uniform(lower, upper, size=(2000, 3))
    clear = exact.exact_checker(robot).clearance(q)
    truth = _true_distances(robot, q)
    assert np.all(clear <= truth + 1e-9), np.max(clear - truth, axis=1)
    mirror_rows = [
        len(bound.BODY_PAIRS) + n for n, (i, j) in enumerate(bound.CROSS_PAIRS) if i == j
    ]
    apart = truth[mirror_rows] > 1e-3
    np.testing.assert_allclose(clear[mirror_rows][apart], truth[mirror_rows][apart], atol=5e-6)


def test_reach_bounds_the_change_of_every_pair_distance_along_a_motion(robot):
    # Straight joint-space motions of up to +-40 deg per joint, 16 steps each: between any two
    # samples, no pair's true distance changes by more than `reach` (from the states there).
    checker = exact.exact_checker(robot)
    rng = np.random.default_rng(32)
    lower, upper = np.array(robot.params.joint_lower_rad), np.array(robot.params.joint_upper_rad)
    start = rng.uniform(lower, upper, size=(150, 3))
    dq = rng.uniform(-0.7, 0.7, size=(150, 3))
    steps = 16
    t = np.arange(steps + 1) / steps
    q = (start[:, None, :] + t[None, :, None] * dq[:, None, :]).reshape(-1, 3)
    truth = _true_distances(robot, q).reshape(-1, len(start), steps + 1)
    _, state = checker.verdicts(q)
    state = state.reshape(checker.n_state, len(start), steps + 1)
    step_dq = np.repeat(dq.T / steps, steps, axis=1)  # (3, motions x steps)
    a = state[:, :, :-1].reshape(checker.n_state, -1)
    b = state[:, :, 1:].reshape(checker.n_state, -1)
    reach = checker.reach(step_dq, a, b)
    change = np.abs(np.diff(truth, axis=2)).reshape(checker.n_pairs, -1)
    assert np.all(change <= reach + 1e-9), np.max(change - reach, axis=1)
    whole = checker.reach(dq.T, state[:, :, 0], state[:, :, -1])
    spread = truth.max(axis=2) - truth.min(axis=2)
    assert np.all(spread <= whole + 1e-9)
    # the measured axis distances only ever tighten the static bound (link lengths)
    static = checker.clearance_bound.static_reach @ np.abs(dq.T)
    assert np.all(whole <= static * (1.0 + 1e-9))
    assert np.mean(whole) < 0.95 * np.mean(static)


def test_swept_bound_never_clears_a_motion_whose_samples_collide(robot):
    # Random motions (starts anywhere, colliding ones included, deltas up to 60 deg): the
    # bisection gives the verdict of checking every sample, and skips most samples.
    checker = exact.exact_checker(robot)
    rng = np.random.default_rng(33)
    lower, upper = joint_limits_deg(robot)
    start = rng.integers(lower, upper + 1, size=(3000, 3)).astype(float)
    end = np.clip(start + rng.integers(-60, 61, size=(3000, 3)), lower, upper)
    samples, owner = cull.swept_poses(start, end)
    brute = np.zeros(len(start), dtype=bool)
    brute[owner[exact.collides_exact(robot, np.radians(samples))]] = True
    _, s0 = checker.verdicts(np.radians(start))
    _, s1 = checker.verdicts(np.radians(end))
    checker.stats = exact.ExactStats()
    fast = checker.swept_collides(start, end, s0, s1)
    np.testing.assert_array_equal(fast, brute)
    assert 0.2 < brute.mean() < 0.9
    assert checker.stats.swept_samples == len(samples)
    unknown = checker.unknown_state(len(start))  # no clearance known: every sample is checked
    np.testing.assert_array_equal(checker.swept_collides(start, end, unknown, s1), brute)


def _walk(robot, genomes, names, closed=True):
    """Reference culling: one genome and one via at a time, every swept sample checked; then,
    for a closed cycle, the last kept via dropped while the return to the start collides.
    Also returns the pose tested when each via was rejected."""
    lower, upper = joint_limits_deg(robot)
    out = genomes.copy()
    culled_by = np.full((len(out), N_VIAS), "", dtype="<U32")
    rejected = np.zeros((len(out), N_VIAS, 3), dtype=out.dtype)
    start_bad = np.zeros(len(out), dtype=bool)

    def first_agent(q_deg):
        q = np.radians(np.atleast_2d(q_deg).astype(float))
        for name in names:
            if agents.AGENT_FUNCTIONS[name](robot, q).any():
                return name
        return ""

    def motion_agent(a, b):
        samples, _ = cull.swept_poses(a[None].astype(float), b[None].astype(float))
        return first_agent(samples) if len(samples) else ""

    for g, genome in enumerate(out):
        last = genome[:3].copy()
        kept = []
        inside = np.all((last >= lower) & (last <= upper))
        start_bad[g] = not inside or first_agent(last) != ""
        for k in range(N_VIAS):
            delta = genome[3 + 3 * k : 6 + 3 * k].copy()
            if not delta.any():
                continue
            cand = last + delta
            if not np.all((cand >= lower) & (cand <= upper)):
                reason = cull.LIMITS
            else:
                reason = first_agent(cand)
                if not reason:
                    hit = motion_agent(last, cand)
                    reason = hit + cull.SWEPT_SUFFIX if hit else ""
            if reason:
                genome[3 + 3 * k : 6 + 3 * k] = 0
                culled_by[g, k] = reason
                rejected[g, k] = cand
            else:
                last = cand
                kept.append(k)
        while closed and kept and (hit := motion_agent(last, genome[:3])):
            k = kept.pop()
            rejected[g, k] = last
            last = last - genome[3 + 3 * k : 6 + 3 * k]
            genome[3 + 3 * k : 6 + 3 * k] = 0
            culled_by[g, k] = hit + cull.RETURN_SUFFIX
    return out, culled_by, start_bad, rejected


@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize("names", [("exact",), ("arm_arm", "exact"), agents.AGENTS])
def test_optimistic_passes_match_a_walk_via_by_via(robot, names, closed):
    genomes = random_genomes(robot, 120, np.random.default_rng(34))
    genomes[:8, 3:] = np.random.default_rng(35).integers(-40, 41, size=(8, 24))  # big moves
    genomes[8:40, 3:] = np.random.default_rng(36).integers(-60, 61, size=(32, 24))  # bigger
    res = cull.cull_genomes(robot, genomes, names, closed=closed)
    returns = np.char.endswith(res.culled_by, cull.RETURN_SUFFIX).sum()
    assert (returns > 0) == closed  # the batch exercises the return to the start
    out, culled_by, start_bad, rejected = _walk(robot, genomes, names, closed)
    np.testing.assert_array_equal(res.genomes, out)
    np.testing.assert_array_equal(res.culled_by, culled_by)
    np.testing.assert_array_equal(res.start_collides, start_bad)
    np.testing.assert_array_equal(res.rejected_poses, rejected)
    assert res.culled.sum() >= 10  # the batch exercises culling


def test_rejected_poses_are_the_poses_tested_also_after_return_drops(robot):
    # Consecutive return drops, and vias culled walking out after a via later dropped at the
    # return: there the rejected pose does not follow from the culled genome (the ghosts of
    # `view --show-culling` were drawn from it).
    from gaitbounce.viewer.scene import culled_poses

    rng = np.random.default_rng(46)
    genomes = random_genomes(robot, 80, rng)
    genomes[:, 3:] = rng.integers(-60, 61, size=(80, 24))  # big moves: many return drops
    res = cull.cull_genomes(robot, genomes)
    _, _, _, rejected = _walk(robot, genomes, ("exact",))
    np.testing.assert_array_equal(res.rejected_poses, rejected)
    returns = np.char.endswith(res.culled_by, cull.RETURN_SUFFIX)
    consecutive = (returns.sum(axis=1) >= 2).sum()
    out_after = [
        g
        for g in np.flatnonzero(returns.any(axis=1))
        if (res.culled[g] & ~returns[g])[np.argmax(returns[g]) :].any()
    ]
    assert consecutive >= 1 and len(out_after) >= 1
    naive_wrong = 0
    for g in np.flatnonzero(returns.any(axis=1)):
        one = cull.cull_genomes(robot, genomes[g])
        kept_poses = np.cumsum(one.genomes[0].reshape(-1, 3), axis=0)
        deltas = genomes[g, 3:].reshape(-1, 3)
        for via, pose, _links in culled_poses(robot, one):
            np.testing.assert_array_equal(pose, rejected[g, via - 1])
            naive_wrong += not np.array_equal(kept_poses[via - 1] + deltas[via - 1], pose)
    assert naive_wrong >= 1


# A gait culled with poses only (cull_swept = false): its vias are free, its return collides.
RETURN_COLLIDES = [55, -9, 71, 0, 0, 0, -57, 52, -19, -14, -51, -58, -56, 26, 18, -49, 31, -20]
RETURN_COLLIDES += [-25, -57, -7, 0, 0, 0, 0, 0, 0]
RETURN_FREE = RETURN_COLLIDES[:18] + [0] * 9  # the same, culled with the return (default)


def _return_hits_densely(robot, genome) -> bool:
    """The return sampled every 0.25 deg, each pose checked with Coal."""
    vias = np.cumsum(np.reshape(genome, (9, 3)), axis=0).astype(float)
    n = int(np.ceil(np.max(np.abs(vias[0] - vias[-1])) / 0.25))
    frac = np.arange(1, n)[:, None] / n
    return bool(
        exact.collides_exact(robot, np.radians(vias[-1] + frac * (vias[0] - vias[-1]))).any()
    )


def test_evaluate_and_check_warn_when_the_return_to_the_start_collides(robot, tmp_path, capsys):
    from gaitbounce.cli import main

    assert _return_hits_densely(robot, RETURN_COLLIDES) and not _return_hits_densely(
        robot, RETURN_FREE
    )
    culled = cull.cull_genomes(robot, np.array(RETURN_COLLIDES))
    np.testing.assert_array_equal(culled.genomes[0], RETURN_FREE)
    assert not cull.cull_genomes(robot, np.array(RETURN_COLLIDES), swept=False).culled.any()
    np.testing.assert_array_equal(
        cull.return_collides(robot, np.array([RETURN_COLLIDES, RETURN_FREE])), [True, False]
    )
    warning = "warning: the return from the last via to the start collides (exact agent)"
    for genome, warned in ((RETURN_COLLIDES, True), (RETURN_FREE, False)):
        path = tmp_path / "gait.json"
        path.write_text(json.dumps({"genome": genome}))
        for command in (["evaluate", str(path)], ["check", str(path)]):
            assert main(command) == 0
            lines = capsys.readouterr().out.splitlines()
            assert any(line.startswith(warning) for line in lines) == warned, command
        assert main(["evaluate", str(path), "--cycle", "open"]) == 0  # no return: no warning
        assert warning not in capsys.readouterr().out


def test_cull_stats_count_motions_between_free_poses_and_free_poses_the_paper_culls(robot):
    genomes = random_genomes(robot, 300, np.random.default_rng(0))
    stats = cull.cull_statistics(robot, genomes)
    lower, upper = joint_limits_deg(robot)
    free_culled = dict.fromkeys(agents.PAPER_AGENTS, 0)
    swept_free = swept_from_colliding = 0

    def hits(q_deg):
        return bool(exact.collides_exact(robot, np.radians(np.atleast_2d(q_deg).astype(float)))[0])

    for genome in genomes:  # the paper's culling (poses only), one via at a time
        last = genome[:3].copy()
        for k in range(N_VIAS):
            delta = genome[3 + 3 * k : 6 + 3 * k]
            if not delta.any():
                continue
            cand = last + delta
            if not np.all((cand >= lower) & (cand <= upper)):
                continue
            q = np.radians(cand[None].astype(float))
            flagged = [n for n in agents.PAPER_AGENTS if agents.AGENT_FUNCTIONS[n](robot, q)[0]]
            if flagged:
                free_culled[flagged[0]] += not hits(cand)
                continue
            if not hits(cand):
                samples, _ = cull.swept_poses(last[None].astype(float), cand[None].astype(float))
                moved = bool(exact.collides_exact(robot, np.radians(samples)).any())
                if hits(last):
                    swept_from_colliding += moved
                else:
                    swept_free += moved
            last = cand
    assert swept_from_colliding >= 1  # such motions exist here and are left out
    assert stats["paper_free_exact_collides_swept"] == swept_free
    for name in agents.PAPER_AGENTS:
        assert stats[f"paper_culled_exact_free[{name}]"] == free_culled[name]
    assert free_culled["self_collision"] >= 10
    share = stats["paper_culled_exact_free_share[self_collision]"]
    assert share == free_culled["self_collision"] / stats["defined_vias"]
