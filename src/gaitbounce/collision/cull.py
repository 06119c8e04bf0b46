"""Culling (paper section IV.C): the vias of a genome that collide or leave the joint limits.

`cull_genomes` walks the 8 vias of each genome in order, as the encoding of section IV.A
implies: a via whose pose collides, or whose straight joint-space motion from the last kept pose
collides at any sample (`swept`, every `step_deg`), is culled: its delta becomes (0, 0, 0) and the
next delta applies to the last kept pose. Whether the GA writes the culled genomes back
(Lamarckian) or keeps the originals is its choice (`CullResult.population`). `cull_statistics`
compares the paper's point agents with the exact agent.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gaitbounce.collision.agents import (
    AGENT_FUNCTIONS,
    AGENTS,
    DEFAULT_AGENTS,
    PAPER_AGENTS,
    resolve_agents,
)
from gaitbounce.collision.exact import (
    DEFAULT_STEP_DEG,
    ExactChecker,
    collides_exact,
    exact_checker,
    swept_step_count,
)
from gaitbounce.errors import ConfigError
from gaitbounce.model.gait import N_VIAS, joint_limits_deg, validate_genomes
from gaitbounce.model.robot import Robot

__all__ = [
    "LIMITS",
    "MAX_STEP_DEG",
    "RETURN_SUFFIX",
    "SWEPT_SUFFIX",
    "CullResult",
    "cull_genomes",
    "cull_statistics",
    "make_culler",
    "return_collides",
    "swept_poses",
    "via_poses",
]

LIMITS = "limits"
MAX_STEP_DEG = 15.0
"""Largest sampling step of the swept check, deg (`step_deg` lies in (0, 15])."""
SWEPT_SUFFIX = " (swept)"
RETURN_SUFFIX = " (return)"
"""Reason suffix of a via culled because the cycle could not return from it to the start."""


# --------------------------------------------------------------------------- culling
@dataclass(frozen=True)
class CullResult:
    """Outcome of culling a population of genomes (section IV.C).

    Attributes:
        genomes: (P, 27) int, the input with each culled via's delta set to (0, 0, 0).
        original: (P, 27) int, the genomes as given (the GA chooses which to keep: writing the
            culled genomes back into the population is the Lamarckian choice).
        culled: (P, 8) bool, True for a culled via.
        culled_by: (P, 8) str, what culled each via: "limits", an agent name, or an agent name
            followed by " (swept)" when only the motion to the via collides; "" where kept.
        start_collides: (P,) bool, the start pose leaves the joint limits or an agent flags it
            (reported, never culled).
        agents: the agents that culled, in the order they were asked.
        rejected_poses: (P, 8, 3) int deg, the pose tested when each culled via was rejected:
            the last kept pose at that moment plus the via's delta (walking out), or the via's
            pose whose return to the start collided (" (return)"); 0 where kept. It need not
            follow from the culled genome: vias dropped later from the end were kept when an
            earlier via was tested.

    """

    genomes: np.ndarray
    original: np.ndarray
    culled: np.ndarray
    culled_by: np.ndarray
    start_collides: np.ndarray
    agents: tuple[str, ...]
    rejected_poses: np.ndarray

    def population(self, lamarckian: bool) -> np.ndarray:
        """The genomes the GA keeps: the culled ones (Lamarckian) or the originals (Baldwinian).

        Either way the culled genomes are the ones evaluated; Lamarckian culling also writes them
        back, so culled vias are lost for good (the paper's "culling those vias").
        """
        return self.genomes if lamarckian else self.original

    def share_culled_by(self) -> dict[str, float]:
        """Share of the defined vias culled by each reason (keys as in `culled_by`)."""
        defined = self.original[:, 3:].reshape(-1, N_VIAS, 3).any(axis=-1)
        total = max(int(defined.sum()), 1)
        names, counts = np.unique(self.culled_by[self.culled], return_counts=True)
        return {str(n): int(c) / total for n, c in zip(names, counts, strict=True)}


def _first_flags(
    robot: Robot,
    agents: tuple[str, ...],
    q_deg: np.ndarray,
    checker: ExactChecker | None,
    chains: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Index of the first agent that flags each pose (N,) (-1: none), and the clearance.

    With a `checker`, the exact agent runs through `ExactChecker.verdicts`, and its clearance
    state (n_state, N) is returned (`ExactChecker.unknown_state` where the exact agent did not
    run: an earlier agent flagged the pose), so that no swept bound ever relies on it. With
    `chains`, a pose after its chain's first flagged pose may be flagged without a check (see
    `ExactChecker.verdicts`).
    """
    q = np.radians(np.asarray(q_deg, dtype=float))
    first = np.full(len(q), -1)
    clear = None
    todo = np.arange(len(q))
    for a, name in enumerate(agents):
        if len(todo) == 0:
            break
        if name == "exact" and checker is not None:
            hit, state = checker.verdicts(q[todo], None if chains is None else chains[todo])
            if len(todo) == len(q):
                clear = state
            else:
                clear = checker.unknown_state(len(q))
                clear[:, todo] = state
        else:
            hit = AGENT_FUNCTIONS[name](robot, q[todo])
        first[todo[hit]] = a
        todo = todo[~hit]
    if checker is not None and clear is None:  # every pose flagged before the exact agent
        clear = checker.unknown_state(len(q))
    return first, clear


def _swept_first_flags(
    robot: Robot,
    agents: tuple[str, ...],
    start_deg: np.ndarray,
    end_deg: np.ndarray,
    start_clear: np.ndarray | None,
    end_clear: np.ndarray | None,
    step_deg: float,
    checker: ExactChecker | None,
) -> np.ndarray:
    """(K,) index of the first agent that flags some sample of each motion (-1: none).

    The point agents check every sample of `swept_poses`; with a `checker` the exact agent uses
    `ExactChecker.swept_collides`, which gives the same verdict without checking the samples
    its swept bound proves free. The first agent flagging any sample is also the first agent
    of the sample flagged first, so the motion's reason matches a sample-by-sample walk.
    """
    first = np.full(len(start_deg), -1)
    todo = np.arange(len(start_deg))
    for a, name in enumerate(agents):
        if len(todo) == 0:
            break
        if name == "exact" and checker is not None:
            assert start_clear is not None and end_clear is not None  # given with the checker
            hit = checker.swept_collides(
                start_deg[todo], end_deg[todo], start_clear[:, todo], end_clear[:, todo], step_deg
            )
        else:
            poses, owner = swept_poses(start_deg[todo], end_deg[todo], step_deg)
            hit = np.zeros(len(todo), dtype=bool)
            if len(poses):
                hit[owner[AGENT_FUNCTIONS[name](robot, np.radians(poses))]] = True
        first[todo[hit]] = a
        todo = todo[~hit]
    return first


def swept_poses(
    start_deg: np.ndarray, end_deg: np.ndarray, step_deg: float = DEFAULT_STEP_DEG
) -> tuple[np.ndarray, np.ndarray]:
    """Intermediate poses of the straight joint-space motions start -> end (endpoints excluded).

    Each motion is sampled at n - 1 interior points, n = ceil(largest joint change / step_deg),
    so no joint moves more than `step_deg` between samples.

    Args:
        start_deg: (N, 3) joint angles where each motion starts, deg.
        end_deg: (N, 3) joint angles where it ends, deg.
        step_deg: largest joint change between samples, deg.

    Returns:
        (poses (M, 3) deg float, owner (M,) int index of the motion each pose belongs to).

    """
    delta = end_deg - start_deg
    n = swept_step_count(np.max(np.abs(delta), axis=1), step_deg)
    owner = np.repeat(np.arange(len(n)), n - 1)
    if len(owner) == 0:
        return np.zeros((0, 3)), owner
    offsets = np.concatenate([[0], np.cumsum(n - 1)[:-1]])
    k = np.arange(len(owner)) - offsets[owner] + 1
    frac = (k / n[owner])[:, None]
    return start_deg[owner] + frac * delta[owner], owner


def _within(poses: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(N,) True where poses (N, 3) lie within the joint limits (column by column: fast)."""
    inside = (poses[:, 0] >= lower[0]) & (poses[:, 0] <= upper[0])
    for k in (1, 2):
        inside &= (poses[:, k] >= lower[k]) & (poses[:, k] <= upper[k])
    return inside


def _after_failure(failed: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """(M,) True where an earlier entry of the same gait failed.

    Entries are grouped by gait, in order; `starts` / `counts` give each gait's first entry and
    its number of entries.
    """
    before = np.cumsum(failed) - failed  # failures before each entry, all gaits
    return before - np.repeat(before[starts], counts) > 0


def cull_genomes(
    robot: Robot,
    genomes: np.ndarray,
    agents: str | Sequence[str] = DEFAULT_AGENTS,
    swept: bool = True,
    step_deg: float = DEFAULT_STEP_DEG,
    closed: bool = True,
) -> CullResult:
    """Cull the vias that collide or leave the joint limits (section IV.C), batched over genomes.

    Vias are walked in order. Via k's pose is the last kept pose plus delta k; it is culled (its
    delta set to (0, 0, 0)) when the pose leaves the joint limits, when an agent flags it, or, with
    `swept`, when an agent flags a pose on the straight joint-space motion from the last kept pose
    (sampled so that no joint moves more than `step_deg` between samples). A culled via leaves the
    last kept pose unchanged, so the next delta applies to it, as the encoding (IV.A) implies. An
    undefined via (delta 0) is skipped. The start pose is checked and reported, never culled.

    With `closed` (and `swept`), the gait is a cycle: it returns from its last kept pose to the
    start. When that return motion collides, the last kept via is culled too (reason "AGENT
    (return)"), and so on from the end until the return is free, which it is at the latest once
    no via is left (the start alone does not move). So every culled genome closes.

    The walk runs in optimistic passes: every via still undecided is checked at once, as if the
    vias before it were kept, and a gait resumes after its first culled via in the next pass;
    the result is that of a walk via by via. The exact agent's swept check skips the samples its
    bound proves free (`ExactChecker.swept_collides`).

    Args:
        robot: the robot.
        genomes: (P, 27) or (27,) int: start (3 deg) + 8 x 3 deltas (deg).
        agents: agent names from `AGENTS`, or "paper" / "all".
        swept: also check the motion between consecutive kept poses.
        step_deg: sampling step of the swept check, deg (0 < step_deg <= 15).
        closed: also check the return from the last kept pose to the start (with `swept`).

    Returns:
        CullResult.

    Raises:
        GaitError: malformed genomes.
        ConfigError: unknown agent or bad step.

    """
    names = resolve_agents(agents)
    if not (0.0 < step_deg <= MAX_STEP_DEG):
        raise ConfigError(f"step_deg must lie in (0, {MAX_STEP_DEG:g}] deg, got {step_deg}")
    original = validate_genomes(genomes)
    out = original.copy()
    pop = len(out)
    deltas = out[:, 3:].reshape(pop, N_VIAS, 3)
    lower, upper = joint_limits_deg(robot)
    culled = np.zeros((pop, N_VIAS), dtype=bool)
    culled_by = np.full((pop, N_VIAS), "", dtype="<U32")
    rejected = np.zeros((pop, N_VIAS, 3), dtype=out.dtype)
    checker = exact_checker(robot) if "exact" in names else None
    # reason codes: 0 limits, 1 + a agent a on the pose, 1 + len(names) + a agent a on the motion
    labels = np.array([LIMITS, *names, *(n + SWEPT_SUFFIX for n in names)], dtype="<U32")

    last = out[:, :3].copy()
    state = None if checker is None else checker.unknown_state(pop)
    start_bad = ~_within(last, lower, upper)
    ok = np.flatnonzero(~start_bad)
    first, start_state = _first_flags(robot, names, last[ok], checker)
    start_bad[ok] = first >= 0
    if state is not None:
        state[:, ok] = start_state
    start = last.copy()
    start_clear = None if state is None else state.copy()

    # Optimistic passes: every via still to decide is checked at once, as if all were kept; the
    # first culled via of a gait makes the checks after it moot, and the next pass resumes
    # there. Each via is decided from the true last kept pose, as in a walk via by via.
    defined = (deltas[..., 0] != 0) | (deltas[..., 1] != 0) | (deltas[..., 2] != 0)
    next_via = np.zeros(pop, dtype=int)
    active = np.flatnonzero(defined.any(axis=1))
    via_index = np.arange(N_VIAS)
    while len(active):
        todo = defined[active] & (via_index >= next_via[active, None])
        steps = np.where(todo[..., None], deltas[active], 0)
        chain = last[active, None, :] + np.cumsum(steps, axis=1)
        row, via = np.nonzero(todo)  # row-major: each gait's vias in order
        poses = chain[row, via]
        code = np.full(len(row), -1)
        inside = _within(poses, lower, upper)
        code[~inside] = 0
        opens = np.ones(len(row), dtype=bool)  # the entry is its gait's first in this pass
        opens[1:] = row[1:] != row[:-1]
        starts = np.flatnonzero(opens)
        counts = np.diff(np.append(starts, len(row)))
        checked = np.flatnonzero(inside & ~_after_failure(code >= 0, starts, counts))
        first, pose_state = _first_flags(robot, names, poses[checked], checker, row[checked])
        code[checked[first >= 0]] = 1 + first[first >= 0]
        entry_state = None
        if checker is not None:
            entry_state = checker.unknown_state(len(row))
            entry_state[:, checked] = pose_state
        if swept:
            need = np.flatnonzero((code < 0) & ~_after_failure(code >= 0, starts, counts))
            prev = np.maximum(need - 1, 0)  # the motion starts at the entry before ...
            fresh = np.flatnonzero(opens[need])  # ... or, for a gait's first, at its last pose
            owner = active[row[need[fresh]]]
            start_pose = poses[prev]
            start_pose[fresh] = last[owner]
            start_state = end_state = None
            if checker is not None:
                assert state is not None and entry_state is not None  # made with the checker
                start_state = entry_state[:, prev]
                start_state[:, fresh] = state[:, owner]
                end_state = entry_state[:, need]
            moved = _swept_first_flags(
                robot, names, start_pose, poses[need], start_state, end_state, step_deg, checker
            )
            code[need[moved >= 0]] = 1 + len(names) + moved[moved >= 0]
        fails = np.flatnonzero(code >= 0)
        fail_rows, at = np.unique(row[fails], return_index=True)
        stop = np.full(len(active), len(row))
        stop[fail_rows] = fails[at]  # each gait's first failing entry
        ends = np.append(np.flatnonzero(opens)[1:], len(row))  # one past each gait's entries
        gait_rows = row[opens]
        bound_ = np.minimum(stop[gait_rows], ends)  # entries before it are kept
        last_kept = bound_ - 1
        has_kept = last_kept >= np.flatnonzero(opens)
        keep_rows = gait_rows[has_kept]
        last[active[keep_rows]] = poses[last_kept[has_kept]]
        if state is not None:
            assert entry_state is not None  # both exist exactly when checker does
            state[:, active[keep_rows]] = entry_state[:, last_kept[has_kept]]
        cut = stop[fail_rows]
        genomes_cut = active[fail_rows]
        culled[genomes_cut, via[cut]] = True
        culled_by[genomes_cut, via[cut]] = labels[code[cut]]
        rejected[genomes_cut, via[cut]] = poses[cut]
        deltas[genomes_cut, via[cut]] = 0
        next_via[genomes_cut] = via[cut] + 1
        remaining = defined[genomes_cut] & (via_index >= next_via[genomes_cut, None])
        active = genomes_cut[remaining.any(axis=1)]
    if closed and swept:
        # The return to the start: from the end, drop the last kept via while its return collides.
        kept = defined & ~culled
        todo = np.flatnonzero(kept.any(axis=1))
        while len(todo):
            clear_from = clear_to = None
            if checker is not None:
                assert state is not None and start_clear is not None  # made with the checker
                clear_from, clear_to = state[:, todo], start_clear[:, todo]
            hit = _swept_first_flags(
                robot, names, last[todo], start[todo], clear_from, clear_to, step_deg, checker
            )
            bad = todo[hit >= 0]
            if len(bad) == 0:
                break
            drop = N_VIAS - 1 - np.argmax(kept[bad, ::-1], axis=1)  # each gait's last kept via
            kept[bad, drop] = False
            culled[bad, drop] = True
            culled_by[bad, drop] = [names[a] + RETURN_SUFFIX for a in hit[hit >= 0]]
            rejected[bad, drop] = last[bad]  # the via's pose, from which the return collides
            deltas[bad, drop] = 0
            last[bad] = out[bad, :3] + deltas[bad].sum(axis=1)
            if checker is not None:
                assert state is not None
                state[:, bad] = _first_flags(robot, names, last[bad], checker)[1]
            todo = bad[kept[bad].any(axis=1)]
    return CullResult(out, original, culled, culled_by, start_bad, names, rejected)


def return_collides(
    robot: Robot, genomes: np.ndarray, step_deg: float = DEFAULT_STEP_DEG
) -> np.ndarray:
    """(P,) True where the exact agent flags the return of a closed cycle, as encoded.

    The return is the straight joint-space motion from the last via (the start plus every
    delta) back to the start, sampled as `swept_poses` samples it (its end points are the
    vias', checked as poses). A genome culled with `closed` and `swept` always returns free.

    Raises:
        GaitError: malformed genomes.
        ConfigError: a bad step.

    """
    if not (0.0 < step_deg <= MAX_STEP_DEG):
        raise ConfigError(f"step_deg must lie in (0, {MAX_STEP_DEG:g}] deg, got {step_deg}")
    poses, _ = via_poses(genomes)
    samples, owner = swept_poses(poses[:, -1].astype(float), poses[:, 0].astype(float), step_deg)
    hit = np.zeros(len(poses), dtype=bool)
    if len(samples):
        hit[np.unique(owner[collides_exact(robot, np.radians(samples))])] = True
    return hit


def make_culler(
    robot: Robot,
    agents: str | Sequence[str] = DEFAULT_AGENTS,
    *,
    swept: bool = True,
    step_deg: float = DEFAULT_STEP_DEG,
    closed: bool = True,
) -> Callable[[np.ndarray], np.ndarray]:
    """A `genomes -> culled genomes` function for the Evaluator's `cull=` argument.

    The Evaluator then scores the culled gaits. Whether the GA writes them back into its population
    (Lamarckian, the paper's reading of "culling those vias") or keeps the originals (Baldwinian)
    is the GA's setting; `cull_genomes` returns both. `closed` (default, as the Evaluator's
    default `cycle = "closed"`) also culls vias from the end until the return to the start is
    free (see `cull_genomes`); use `closed=False` with `cycle = "open"`.
    """
    names = resolve_agents(agents)
    if not (0.0 < step_deg <= MAX_STEP_DEG):
        raise ConfigError(f"step_deg must lie in (0, {MAX_STEP_DEG:g}] deg, got {step_deg}")

    def cull(genomes: np.ndarray) -> np.ndarray:
        return cull_genomes(robot, genomes, names, swept, step_deg, closed).genomes

    return cull


# --------------------------------------------------------------------------- statistics
def via_poses(genomes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses of the vias (P, 9, 3) int deg (start first) and which vias are defined (P, 8)."""
    g = validate_genomes(genomes)
    deltas = g[:, 3:].reshape(len(g), N_VIAS, 3)
    poses = np.concatenate([g[:, None, :3], g[:, None, :3] + np.cumsum(deltas, axis=1)], axis=1)
    return poses, np.asarray(deltas.any(axis=-1))


def cull_statistics(
    robot: Robot, genomes: np.ndarray, step_deg: float = DEFAULT_STEP_DEG
) -> dict[str, float | int]:
    """Compare the paper's point agents with the exact agent on a population.

    Culls once with the paper's agents (poses only, as in the paper) and once with the exact agent
    (poses and swept motions), then checks what the paper's agents keep with the exact agent.

    Returns:
        dict of counts and shares (of the defined vias): `pose_flagged_share[agent]`, each
        agent's verdict on its own on every defined via pose as encoded (no culling), and
        `pose_paper_free_exact_collides`, those poses no paper agent flags but the exact agent
        does; culled by limits and by each agent in each culling run;
        `paper_culled_exact_free[agent]` (and `..._share`, of the defined vias): vias a paper
        agent culls although the exact agent finds the pose it rejected free;
        `paper_free_exact_collides`: vias the paper's agents keep whose pose the exact agent
        finds colliding; and `paper_free_exact_collides_swept`: kept vias whose motion from
        the previous kept pose collides while both its poses are free
        (`paper_kept_motions_from_colliding_pose` counts the kept motions left out because
        they start at a colliding pose).

    """
    g = validate_genomes(genomes)
    defined = int(g[:, 3:].reshape(len(g), N_VIAS, 3).any(axis=-1).sum())
    paper = cull_genomes(robot, g, "paper", swept=False)
    exact = cull_genomes(robot, g, "exact", swept=True, step_deg=step_deg)
    stats: dict[str, float | int] = {"gaits": len(g), "defined_vias": defined}
    encoded, is_defined = via_poses(g)
    q_defined = np.radians(encoded[:, 1:][is_defined].astype(float))
    flags = {name: AGENT_FUNCTIONS[name](robot, q_defined) for name in AGENTS}
    for name, flag in flags.items():
        stats[f"pose_flagged_share[{name}]"] = float(flag.sum()) / max(defined, 1)
    paper_any = np.logical_or.reduce([flags[name] for name in PAPER_AGENTS])
    stats["pose_flagged_share[paper]"] = float(paper_any.sum()) / max(defined, 1)
    stats["pose_paper_free_exact_collides"] = int((~paper_any & flags["exact"]).sum())
    for label, res in (("paper", paper), ("exact", exact)):
        stats[f"{label}_culled_share"] = float(res.culled.sum()) / max(defined, 1)
        for name, share in res.share_culled_by().items():
            stats[f"{label}_culled_by[{name}]"] = share
    rows, vias = np.nonzero(paper.culled)
    free = ~np.asarray(
        collides_exact(robot, np.radians(paper.rejected_poses[rows, vias].astype(float))), bool
    )
    for name in paper.agents:
        count = int((free & (paper.culled_by[rows, vias] == name)).sum())
        stats[f"paper_culled_exact_free[{name}]"] = count
        stats[f"paper_culled_exact_free_share[{name}]"] = count / max(defined, 1)
    poses, kept = via_poses(paper.genomes)
    kept_rows, kept_vias = np.nonzero(kept)
    pose_hit = collides_exact(robot, np.radians(poses[kept_rows, kept_vias + 1]))
    # previous kept pose: the start or the latest kept via before it (kept genomes are cumulative)
    prev = poses[kept_rows, kept_vias]
    prev_hit = collides_exact(robot, np.radians(prev.astype(float)))
    moving = ~pose_hit & ~prev_hit  # a motion between two free poses
    samples, owner = swept_poses(prev[moving], poses[kept_rows, kept_vias + 1][moving], step_deg)
    swept_hit = np.zeros(int(moving.sum()), dtype=bool)
    if len(samples):
        swept_hit[np.unique(owner[collides_exact(robot, np.radians(samples))])] = True
    n_kept = max(len(kept_rows), 1)
    stats["paper_kept_vias"] = len(kept_rows)
    stats["paper_free_exact_collides"] = int(pose_hit.sum())
    stats["paper_free_exact_collides_share"] = float(pose_hit.sum()) / n_kept
    stats["paper_free_exact_collides_swept"] = int(swept_hit.sum())
    stats["paper_free_exact_collides_swept_share"] = float(swept_hit.sum()) / n_kept
    stats["paper_kept_motions_from_colliding_pose"] = int((~pose_hit & prev_hit).sum())
    stats["start_collides_exact"] = int(exact.start_collides.sum())
    return stats
