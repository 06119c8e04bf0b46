"""`gaitbounce check` and `gaitbounce cull-stats`: the culling agents (section IV.C) on gaits."""

from __future__ import annotations

import argparse

from gaitbounce.commands import (
    Command,
    add_cycle_option,
    add_urdf_option,
    cycle_text,
    gait_cycle,
    int_at_least,
    load_gait,
    load_robot,
    number_in,
    return_warning,
)


# ------------------------------------------------------------------------------- check
def _add_check(parser: argparse.ArgumentParser) -> None:
    from gaitbounce.collision.cull import MAX_STEP_DEG

    parser.add_argument("gait", metavar="GAIT", help="gait JSON file or preset (swimming, probe)")
    parser.add_argument(
        "--step-deg",
        type=number_in(0.0, MAX_STEP_DEG, "deg", above=True),
        default=None,
        help="swept-check sampling step, deg (default: 1)",
    )
    add_cycle_option(parser)
    add_urdf_option(parser, gait=True)


def _run_check(args: argparse.Namespace) -> int:
    import numpy as np

    from gaitbounce.collision import agents, cull, exact
    from gaitbounce.model.gait import N_VIAS

    robot = load_robot(args)
    gait = load_gait(args, robot)
    step = exact.DEFAULT_STEP_DEG if args.step_deg is None else args.step_deg
    cycle, source = gait_cycle(args, [gait])
    closed = cycle == "closed"
    genome = gait.genome[None, :]
    vias = np.cumsum(genome.reshape(1, N_VIAS + 1, 3), axis=1)[0]
    q = np.radians(vias.astype(float))
    verdicts = {name: agents.AGENT_FUNCTIONS[name](robot, q) for name in agents.AGENTS}
    path = np.vstack([vias, vias[:1]]) if closed else vias  # a closed cycle's return included
    motion = _motion_verdicts(robot, path, step)
    print(f"gait: {gait.name}  ({cycle_text(cycle, source)})")
    print("poses as encoded, before culling; 'x' = the agent flags it")
    header = f"{'via':>3}  {'roll':>5} {'pitch':>5} {'elbow':>5}  " + "  ".join(
        f"{name:>14}" for name in agents.AGENTS
    )
    print(header + f"  {'exact swept':>11}")
    for k in range(N_VIAS + 1):
        cells = "  ".join(f"{'x' if verdicts[n][k] else '.':>14}" for n in agents.AGENTS)
        moving = "" if k == 0 else ("x" if motion[k - 1] else ".")
        print(f"{k:>3}  {vias[k, 0]:>5} {vias[k, 1]:>5} {vias[k, 2]:>5}  {cells}  {moving:>11}")
    if closed:
        blank = "  ".join(f"{'':>14}" for _ in agents.AGENTS)
        back = "x" if motion[-1] else "."
        print(f"ret  {'(back to via 0)':>17}  {blank}  {back:>11}")
    for label, names in (("exact", agents.DEFAULT_AGENTS), ("paper", agents.PAPER_AGENTS)):
        swept = label == "exact"
        res = cull.cull_genomes(robot, genome, names, swept=swept, step_deg=step, closed=closed)
        kept = N_VIAS - int(res.culled.sum())
        defined = int(genome[0, 3:].reshape(N_VIAS, 3).any(axis=1).sum())
        mode = "poses" if not swept else "poses + swept"
        mode += " + the return to the start" if swept and closed else ""
        print(
            f"culling with {label} agents ({mode}): "
            f"{int(res.culled.sum())} of {defined} defined vias culled"
        )
        for index in np.flatnonzero(res.culled[0]):
            print(f"  via {index + 1}: {res.culled_by[0, index]}")
        if kept and res.culled.any():
            print(f"  culled genome: {res.genomes[0].tolist()}")
    if verdicts["exact"][0]:
        print("warning: the start pose itself collides (starts are reported, never culled)")
    warning = return_warning(robot, genome, step) if closed else None
    if warning:
        print(warning)
    return 0


def _motion_verdicts(robot, vias, step: float):
    """Exact verdict on the motion via k-1 -> via k (interior samples), as encoded (no culling)."""
    import numpy as np

    from gaitbounce.collision import cull, exact

    poses, owner = cull.swept_poses(vias[:-1].astype(float), vias[1:].astype(float), step)
    hit = np.zeros(len(vias) - 1, dtype=bool)
    if len(poses):
        hit[np.unique(owner[exact.collides_exact(robot, np.radians(poses))])] = True
    return hit


# ------------------------------------------------------------------------------- cull-stats
def _add_stats(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--n", type=int_at_least(1), default=1024, help="random paper-initialised gaits"
    )
    parser.add_argument("--seed", type=int_at_least(0), default=0, help="random seed")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--plot", metavar="PNG", default=None, help="also write a bar chart here")
    add_urdf_option(parser)


def _run_stats(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from gaitbounce.collision import agents, cull
    from gaitbounce.model.gait import random_genomes
    from gaitbounce.plots import plot_cull_statistics

    robot = load_robot(args)
    genomes = random_genomes(robot, args.n, np.random.default_rng(args.seed))
    stats = cull.cull_statistics(robot, genomes)
    if args.plot:
        plot_cull_statistics(stats, agents.AGENTS, args.plot)
    if args.json:
        print(json.dumps(stats, indent=2))
        return 0
    print(
        f"{stats['gaits']} random paper-initialised gaits (seed {args.seed}), "
        f"{stats['defined_vias']} defined vias, {stats['start_collides_exact']} colliding starts"
    )
    print("share of defined vias flagged by each agent, on its own (poses as encoded):")
    for name in agents.AGENTS:
        print(f"  {name:<15} {100 * stats[f'pose_flagged_share[{name}]']:6.2f} %")
    print(f"  {'paper (any)':<15} {100 * stats['pose_flagged_share[paper]']:6.2f} %")
    print(
        f"  poses no paper agent flags but the exact agent does: "
        f"{stats['pose_paper_free_exact_collides']}"
    )
    print("culling (vias walked in order, culled deltas zeroed):")
    for label in ("paper", "exact"):
        parts = [
            f"{key.split('[')[1][:-1]} {100 * value:.2f} %"
            for key, value in stats.items()
            if key.startswith(f"{label}_culled_by[")
        ]
        mode = "poses" if label == "paper" else "poses + swept"
        print(
            f"  {label} agents ({mode}): {100 * stats[f'{label}_culled_share']:.2f} % culled"
            + (f"  ({', '.join(parts)})" if parts else "")
        )
    for name in agents.PAPER_AGENTS:
        count = stats[f"paper_culled_exact_free[{name}]"]
        if stats.get(f"paper_culled_by[{name}]", 0.0) > 0:
            share = 100 * stats[f"paper_culled_exact_free_share[{name}]"]
            print(
                f"  {name} culls {count} vias ({share:.2f} % of the defined vias) whose "
                "rejected pose the exact agent finds free"
            )
    kept = stats["paper_kept_vias"]
    defined = max(stats["defined_vias"], 1)
    pose, swept = stats["paper_free_exact_collides"], stats["paper_free_exact_collides_swept"]
    print(
        f"vias the paper's agents keep: {kept}; of these the exact agent finds {pose} colliding "
        f"({100 * stats['paper_free_exact_collides_share']:.2f} % of the kept vias, "
        f"{100 * pose / defined:.2f} % of all defined vias, as plotted) and {swept} more whose "
        "motion from a free pose to a free pose collides "
        f"({100 * stats['paper_free_exact_collides_swept_share']:.2f} % of the kept, "
        f"{100 * swept / defined:.2f} % of all; "
        f"{stats['paper_kept_motions_from_colliding_pose']} motions from a colliding pose left "
        "out)"
    )
    if args.plot:
        print(f"wrote {args.plot}")
    return 0


COMMANDS: list[Command] = [
    (
        "check",
        "check a gait's vias with every culling agent and show what culling leaves",
        _add_check,
        _run_check,
    ),
    (
        "cull-stats",
        "compare the paper's point agents with the exact agent on random gaits",
        _add_stats,
        _run_stats,
    ),
]
