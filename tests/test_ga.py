"""Tests for the GA operators, NSGA-II, ask/tell, termination and state round trips."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from gaitbounce.errors import ConfigError, GaitbounceError
from gaitbounce.evolution.ga import (
    GASettings,
    GeneticAlgorithm,
    Termination,
    minimize,
)
from gaitbounce.evolution.nsga2 import (
    crowding_distance,
    non_dominated_sort,
    nsga_positions,
)
from gaitbounce.evolution.operators import (
    BLOCKS,
    StartMutation,
    crossover,
    move_vias,
    mutate_deltas,
    one_point_crossover,
    proportional_select,
    rank_positions,
    tournament_select,
    two_point_crossover,
    uniform_crossover,
)
from gaitbounce.model.gait import GENOME_LENGTH, N_VIAS, random_genomes

TARGET = np.tile([3, -2, 5], BLOCKS)


def _parents(n=200):
    a = np.zeros((n, GENOME_LENGTH), dtype=np.int64)
    b = np.ones((n, GENOME_LENGTH), dtype=np.int64)
    return a, b


def _block_origin(child):
    """(N, 9) which parent (0 = a, 1 = b) each block of 3 genes came from; asserts whole blocks."""
    blocks = child.reshape(len(child), BLOCKS, 3)
    assert np.all(blocks == blocks[:, :, :1]), "a block mixes genes of both parents"
    return blocks[:, :, 0]


# ------------------------------------------------------------------ crossover
def test_one_point_crossover_cuts_once_at_a_via_boundary():
    a, b = _parents()
    c1, c2 = one_point_crossover(a, b, np.random.default_rng(1))
    origin = _block_origin(c1)
    assert np.all(origin[:, 0] == 0) and np.all(origin[:, -1] == 1)
    assert np.all(np.sum(np.diff(origin, axis=1) != 0, axis=1) == 1)
    np.testing.assert_array_equal(c1 + c2, 1)  # the second child is the complement
    # every one of the 8 interior boundaries is used
    cuts = np.argmax(origin == 1, axis=1)
    assert set(cuts.tolist()) == set(range(1, BLOCKS))


def test_two_point_crossover_exchanges_one_inner_run_of_blocks():
    a, b = _parents()
    c1, c2 = two_point_crossover(a, b, np.random.default_rng(2))
    origin = _block_origin(c1)
    assert np.all(np.sum(np.diff(origin, axis=1) != 0, axis=1) == 2)
    assert np.all(origin[:, 0] == 0) and np.all(origin[:, -1] == 0)
    np.testing.assert_array_equal(c1 + c2, 1)


def test_uniform_crossover_takes_whole_blocks_from_either_parent_evenly():
    a, b = _parents(2000)
    c1, c2 = uniform_crossover(a, b, np.random.default_rng(3))
    origin = _block_origin(c1)
    assert abs(origin.mean() - 0.5) < 0.02
    np.testing.assert_array_equal(c1 + c2, 1)


def test_crossover_rate_zero_copies_parents_and_rate_one_recombines_all():
    a, b = _parents()
    rng = np.random.default_rng(4)
    c1, c2 = crossover(a, b, "one_point", 0.0, rng)
    np.testing.assert_array_equal(c1, a)
    np.testing.assert_array_equal(c2, b)
    c1, _ = crossover(a, b, "one_point", 1.0, rng)
    assert np.all(c1.any(axis=1))  # every child got at least one block of b
    with pytest.raises(ConfigError, match="unknown crossover"):
        crossover(a, b, "three_point", 0.5, rng)


# ------------------------------------------------------------------ mutation
def _genomes_with_defined_vias():
    g = np.zeros((300, GENOME_LENGTH), dtype=np.int64)
    g[:, :3] = [40, -20, 60]
    deltas = g[:, 3:].reshape(300, N_VIAS, 3)
    deltas[:, ::2] = [10, -10, 28]  # vias 0, 2, 4, 6 defined; 1, 3, 5, 7 undefined
    return g


def test_delta_mutation_steps_defined_vias_within_bounds_and_leaves_the_start():
    g = _genomes_with_defined_vias()
    out = mutate_deltas(g, np.random.default_rng(5), 1.0, 3, 0.0, max_delta_deg=30)
    np.testing.assert_array_equal(out[:, :3], g[:, :3])
    d_in = g[:, 3:].reshape(-1, N_VIAS, 3)
    d_out = out[:, 3:].reshape(-1, N_VIAS, 3)
    np.testing.assert_array_equal(d_out[:, 1::2], 0)  # undefined vias stay undefined
    change = d_out[:, ::2] - d_in[:, ::2]
    unclipped = np.abs(d_in[:, ::2]) <= 27  # 28 + 3 would exceed the bound 30
    assert np.all((np.abs(change[unclipped]) >= 1) & (np.abs(change[unclipped]) <= 3))
    assert np.abs(d_out).max() <= 30
    assert set(np.unique(change[unclipped])) == {-3, -2, -1, 1, 2, 3}


def test_via_toggle_switches_defined_vias_off_and_undefined_ones_on():
    g = _genomes_with_defined_vias()
    out = mutate_deltas(g, np.random.default_rng(6), 0.0, 3, 1.0)
    d_out = out[:, 3:].reshape(-1, N_VIAS, 3)
    np.testing.assert_array_equal(d_out[:, ::2], 0)
    assert np.all(d_out[:, 1::2].any(axis=2))  # a fresh via always moves
    assert np.abs(d_out[:, 1::2]).max() <= 15


def test_zero_rates_leave_genomes_unchanged():
    g = _genomes_with_defined_vias()
    np.testing.assert_array_equal(mutate_deltas(g, np.random.default_rng(7), 0.0, 3, 0.0), g)


def test_via_move_moves_one_pose_and_leaves_the_later_ones_in_place():
    g = _genomes_with_defined_vias()
    g[:, 3:].reshape(-1, N_VIAS, 3)[:, ::2] = [5, -5, 10]  # far from the bound 30: no clipping
    out = move_vias(g, np.random.default_rng(11), 1.0, 3)
    np.testing.assert_array_equal(out[:, :3], g[:, :3])
    # Poses after each defined via (0, 2, 4, 6): the start plus the cumulative deltas.
    poses_in = np.cumsum(g[:, 3:].reshape(-1, N_VIAS, 3), axis=1)[:, ::2]
    poses_out = np.cumsum(out[:, 3:].reshape(-1, N_VIAS, 3), axis=1)[:, ::2]
    moved = np.any(poses_out != poses_in, axis=2)
    np.testing.assert_array_equal(moved.sum(axis=1), 1)  # exactly one pose per genome
    step = (poses_out - poses_in)[moved]
    assert np.abs(step).max() <= 3 and np.all(np.any(step != 0, axis=1))
    counts = moved.sum(axis=0)  # each of the four defined vias picked about a quarter of the time
    assert counts.min() > 40, counts
    d_out = out[:, 3:].reshape(-1, N_VIAS, 3)
    np.testing.assert_array_equal(d_out[:, 1::2], 0)  # undefined vias stay undefined
    last = moved[:, 3]  # the last via moved: nothing after it compensates, the deltas sum moves
    np.testing.assert_array_equal(
        d_out[last].sum(axis=1) - np.array([20, -20, 40]), step[last[moved.any(axis=1)]]
    )


def test_via_move_clips_to_the_delta_bound_and_skips_genomes_without_vias():
    g = _genomes_with_defined_vias()  # deltas (10, -10, 28): a step of up to 8 may pass 30
    g[:5, 3:] = 0
    out = move_vias(g, np.random.default_rng(12), 1.0, 8, max_delta_deg=30)
    np.testing.assert_array_equal(out[:5], g[:5])
    assert np.abs(out[:, 3:]).max() == 30
    np.testing.assert_array_equal(move_vias(g, np.random.default_rng(13), 0.0, 8), g)


def test_start_mutation_keeps_the_fingertip_in_the_contact_region(robot):
    rng = np.random.default_rng(8)
    starts = random_genomes(robot, 60, rng)[:, :3]
    mutate = StartMutation(robot, step_deg=3)
    assert mutate.valid(starts).mean() > 0.9
    moved = mutate(starts, rng)
    changed = np.any(moved != starts, axis=1)
    assert changed.mean() > 0.5
    assert np.abs(moved - starts).max() <= 3
    assert np.all(mutate.valid(moved[changed]))
    tip = robot.fingertip_position(np.radians(moved[changed].astype(float)))
    assert np.all(tip[:, 2] < -robot.params.body_radius_m)  # on the ground
    assert np.all(tip[:, 0] < -robot.params.body_radius_m)  # left of the body


def test_start_mutation_leaves_a_start_with_no_valid_neighbour_alone(robot):
    # All joints at zero: the arm points sideways in the air, no 3-degree move reaches the ground.
    starts = np.zeros((5, 3), dtype=np.int64)
    mutate = StartMutation(robot, step_deg=3)
    assert not mutate.valid(starts).any()
    np.testing.assert_array_equal(mutate(starts, np.random.default_rng(9)), starts)


# ------------------------------------------------------------------ selection
def test_tournament_picks_the_better_contestant():
    positions = np.array([1, 0])  # individual 1 is better
    idx = tournament_select(positions, 20000, 2, np.random.default_rng(10))
    # individual 0 wins only when both contestants are individual 0: probability 1/4
    assert abs(np.mean(idx == 0) - 0.25) < 0.015
    full = tournament_select(
        rank_positions(np.array([3.0, -1.0, 2.0, np.nan])), 500, 40, np.random.default_rng(11)
    )
    assert np.all(full == 1)  # with 40 contestants out of 4 the best is (almost surely) drawn


def test_fitness_proportional_selection_shares_follow_fmax_minus_f():
    idx = proportional_select(np.array([0.0, 1.0, 3.0]), 30000, np.random.default_rng(12))
    share = np.bincount(idx, minlength=3) / len(idx)
    np.testing.assert_allclose(share, [0.6, 0.4, 0.0], atol=0.01)
    flat = proportional_select(np.array([2.0, 2.0]), 1000, np.random.default_rng(13))
    assert 400 < np.sum(flat == 0) < 600


def test_rank_positions_treat_nan_as_worst_and_break_ties_by_index():
    np.testing.assert_array_equal(rank_positions(np.array([np.nan, 1.0, 0.0, 1.0])), [3, 1, 0, 2])


# ------------------------------------------------------------------ NSGA-II
POINTS = np.array([[1, 5], [2, 3], [4, 1], [3, 4], [5, 5], [2, 3]], dtype=float)


def test_non_dominated_sort_ranks_a_hand_made_set():
    # (3,4) is dominated by (2,3) only; (5,5) by everything but itself.
    np.testing.assert_array_equal(non_dominated_sort(POINTS), [0, 0, 0, 1, 2, 0])


def _textbook_ranks(f):
    """Deb's O(M N^2) fast non-dominated sort, an independent oracle (NaN as +inf)."""
    f = np.where(np.isnan(f), np.inf, f)
    n = len(f)
    dominates = [
        [bool(np.all(f[i] <= f[j]) and np.any(f[i] < f[j])) for j in range(n)] for i in range(n)
    ]
    count = [sum(dominates[i][j] for i in range(n)) for j in range(n)]
    rank = [-1] * n
    front = [j for j in range(n) if count[j] == 0]
    r = 0
    while front:
        nxt = []
        for i in front:
            rank[i] = r
            for j in range(n):
                if dominates[i][j]:
                    count[j] -= 1
                    if count[j] == 0:
                        nxt.append(j)
        front, r = nxt, r + 1
    return np.array(rank)


@pytest.mark.parametrize("seed", range(16))
def test_non_dominated_sort_equals_the_textbook_sort(seed):
    # m = 1..3 take the staircase path, m = 4 the sequential front search.
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(1, 160)), int(rng.integers(1, 5))
    f = rng.integers(0, 6, size=(n, m)).astype(float)  # coarse grid: ties and duplicates
    if seed % 2:
        f = rng.normal(size=(n, m))
    f[rng.random((n, m)) < 0.03] = np.nan
    f[rng.random((n, m)) < 0.03] = np.inf
    f[rng.random((n, m)) < 0.02] = -np.inf
    np.testing.assert_array_equal(non_dominated_sort(f), _textbook_ranks(f))


def _plain_crowding(f, rank):
    """Crowding distance front by front with numpy sorts, an independent oracle."""
    f = np.where(np.isnan(f), np.inf, f)
    f = np.where(np.isfinite(f), f, np.nanmax(np.where(np.isfinite(f), f, np.nan)) + 1.0)
    dist = np.zeros(len(f))
    for r in np.unique(rank):
        idx = np.flatnonzero(rank == r)
        if len(idx) <= 2:
            dist[idx] = np.inf
            continue
        for m in range(f.shape[1]):
            order = idx[np.argsort(f[idx, m], kind="stable")]
            values = f[order, m]
            span = values[-1] - values[0]
            dist[order[0]] = dist[order[-1]] = np.inf
            if span > 0:
                dist[order[1:-1]] += (values[2:] - values[:-2]) / span
    return dist


@pytest.mark.parametrize("seed", range(8))
def test_crowding_distance_equals_a_plain_implementation(seed):
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(1, 300)), int(rng.integers(1, 4))
    f = rng.integers(0, 7, size=(n, m)).astype(float)  # ties: boundary choice by index
    if seed % 2:
        f = rng.normal(size=(n, m))
    f[rng.random((n, m)) < 0.03] = np.inf
    rank = non_dominated_sort(f)
    np.testing.assert_array_equal(crowding_distance(f, rank), _plain_crowding(f, rank))


@pytest.mark.parametrize("ties", [False, True])
def test_nsga2_breeding_reuses_the_survivors_ranks_without_changing_them(ties):
    # The survivors' merit order from the ranks `tell` kept equals a full recomputation.
    rng = np.random.default_rng(21)
    ga = GeneticAlgorithm(
        GASettings(population=60, tournament_size=2),
        np.random.default_rng(3),
        lambda n, r: r.integers(-20, 21, size=(n, 27)),
        n_objectives=3,
    )
    for _ in range(5):
        batch = ga.ask()
        fit = rng.normal(size=(len(batch), 3))
        if ties:
            fit = np.round(fit)
            fit[::7, 1] = np.nan
        ga.tell(fit)
        full = nsga_positions(ga.fitness)[0]
        np.testing.assert_array_equal(ga.survivor_positions(), full)


def test_crowding_distance_of_a_hand_made_front():
    pts = POINTS[:3]
    d = crowding_distance(pts, np.zeros(3, dtype=int))
    # boundaries are infinite; (2,3): (4-1)/(4-1) + (5-1)/(5-1) = 2
    assert np.isinf(d[0]) and np.isinf(d[2])
    assert d[1] == pytest.approx(2.0)


def test_nsga2_keeps_a_non_dominated_spread_front_on_a_toy_problem():
    # Two conflicting objectives on the first gene: (x - 0)^2 and (x - 10)^2.
    def problem(g):
        x = g[:, 0].astype(float)
        return np.stack([x**2, (x - 10.0) ** 2], axis=1), None, {}

    ga = GeneticAlgorithm(
        GASettings(population=20, tournament_size=2),
        np.random.default_rng(14),
        lambda n, rng: np.concatenate(
            [rng.integers(-30, 31, (n, 3)), np.zeros((n, 24), np.int64)], axis=1
        ),
        mutate_start=lambda s, rng: s + rng.integers(-2, 3, s.shape),
        n_objectives=2,
    )
    minimize(ga, problem, Termination(max_generations=30))
    front = ga.front()
    x = ga.population[front, 0]
    assert np.all((x >= 0) & (x <= 10))  # the Pareto set is 0 <= x <= 10
    assert len(np.unique(x)) >= 6  # crowding keeps it spread


# ------------------------------------------------------------------ ask / tell
def _toy_ga(seed=0, **settings):
    """A GA on a model-free toy problem: fitness = L1 distance of the genome to TARGET."""
    s = GASettings(**{"population": 16, **settings})

    def init(n, rng):
        return rng.integers(-15, 16, size=(n, GENOME_LENGTH))

    def move_start(starts, rng):
        return starts + rng.integers(-2, 3, size=starts.shape)

    return GeneticAlgorithm(s, np.random.default_rng(seed), init, move_start)


def _toy_problem(g):
    return np.abs(g - TARGET).sum(axis=1).astype(float), None, {"raw": g[:, 0].copy()}


def test_ask_tell_protocol_and_elitism():
    ga = _toy_ga(elite=3)
    with pytest.raises(GaitbounceError, match="without a pending ask"):
        ga.tell(np.zeros(16))
    first = ga.ask()
    assert first.shape == (16, GENOME_LENGTH)
    with pytest.raises(GaitbounceError, match="twice"):
        ga.ask()
    with pytest.raises(GaitbounceError, match="shape"):
        ga.tell(np.zeros(5))
    f0 = _toy_problem(first)[0]
    ga.tell(f0)
    elite = first[np.argsort(f0, kind="stable")[:3]]
    children = ga.ask()
    assert children.shape == (13, GENOME_LENGTH)  # population - elite
    ga.tell(_toy_problem(children)[0])
    np.testing.assert_array_equal(ga.population[:3], elite)
    assert ga.fitness[:, 0].min() <= f0.min()
    assert ga.evaluations == 16 + 13 and ga.generation == 1


def test_toy_problem_improves_and_same_seed_gives_identical_runs():
    runs = []
    for seed in (21, 21, 22):
        ga = _toy_ga(seed)
        history = []
        minimize(
            ga,
            _toy_problem,
            Termination(max_generations=40),
            lambda g, h=history: h.append(float(g.fitness.min())),
        )
        runs.append((ga.population.copy(), history))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]
    assert not np.array_equal(runs[0][0], runs[2][0])
    assert runs[0][1][-1] < 0.5 * runs[0][1][0]  # the best fitness more than halves


def test_proportional_selection_and_uniform_crossover_also_improve():
    ga = _toy_ga(23, selection="proportional", crossover="uniform")
    history = []
    minimize(
        ga,
        _toy_problem,
        Termination(max_generations=40),
        lambda g: history.append(float(g.fitness.min())),
    )
    assert history[-1] < 0.75 * history[0]


def test_state_round_trip_continues_bit_identically():
    straight = _toy_ga(31)
    minimize(straight, _toy_problem, Termination(max_generations=12))

    half = _toy_ga(31)
    minimize(half, _toy_problem, Termination(max_generations=5))
    arrays, meta = half.state()
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as data:
        restored_arrays = {k: data[k] for k in data.files}
    meta = json.loads(json.dumps(meta))  # through JSON, as in a checkpoint
    restored = GeneticAlgorithm.from_state(
        restored_arrays, meta, half.initialize, half.mutate_start
    )
    minimize(restored, _toy_problem, Termination(max_generations=12))
    np.testing.assert_array_equal(restored.population, straight.population)
    np.testing.assert_array_equal(restored.fitness, straight.fitness)
    np.testing.assert_array_equal(restored.info["raw"], straight.info["raw"])
    assert restored.rng.bit_generator.state == straight.rng.bit_generator.state
    assert (restored.evaluations, restored.stall) == (straight.evaluations, straight.stall)


def test_termination_criteria_are_separate():
    ga = _toy_ga(41)
    assert minimize(ga, _toy_problem, Termination(max_evaluations=50)).reason == "evaluations"
    assert ga.evaluations == 16 + 14 + 14 + 14  # stops at the first generation >= 50
    no_variation = {
        "gene_mutation_rate": 0.0,
        "via_toggle_rate": 0.0,
        "via_move_rate": 0.0,
        "start_mutation_rate": 0.0,
        "crossover_rate": 0.0,
    }
    ga = _toy_ga(42, **no_variation)
    result = minimize(ga, _toy_problem, Termination(max_generations=100, stall_generations=3))
    assert result.reason == "stall" and ga.generation == 3  # clones never improve
    with pytest.raises(ConfigError):
        Termination()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("population", 2),
        ("elite", 40),
        ("crossover_rate", 1.5),
        ("selection", "roulette"),
        ("tournament_size", 1),
        ("mutation_step_deg", 0.5),
        ("lamarckian", "yes"),
    ],
)
def test_bad_settings_are_rejected_with_the_field_name(field, value):
    with pytest.raises(ConfigError, match=field):
        GASettings(**{field: value})


def test_unknown_setting_and_proportional_pareto_are_errors():
    with pytest.raises(ConfigError, match="unknown ga setting"):
        GASettings.from_mapping({"populaton": 10})
    with pytest.raises(ConfigError, match="tournament"):
        GeneticAlgorithm(
            GASettings(selection="proportional"),
            np.random.default_rng(0),
            lambda n, r: np.zeros((n, 27), int),
            n_objectives=2,
        )


def test_a_pareto_population_of_gaits_all_ranked_last_sorts_and_measures_zero_volume():
    # Every gait at +inf (none moves, `EvolveObjective.fitness`): one front of equals, no
    # NaN from the crowding distance, and a hypervolume of 0 rather than an error.
    import warnings

    from gaitbounce.evolution.history import leaders
    from gaitbounce.evolution.nsga2 import crowding_distance
    from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES

    ga = GeneticAlgorithm(
        GASettings(population=6),
        np.random.default_rng(0),
        lambda n, rng: rng.integers(-15, 16, size=(n, GENOME_LENGTH)),
        mutate_start=lambda s, rng: s,
        n_objectives=3,
    )
    ga.ask()
    ga.tell(np.full((6, 3), np.inf))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        distance = crowding_distance(ga.fitness, np.zeros(6, dtype=np.int64))
        best, front_size, volume = leaders(ga, EVOLVE_OBJECTIVES["pareto"])
    assert not np.isnan(distance).any()
    assert front_size == 6 and volume == 0.0 and best == 0
