"""`gaitbounce view` (meshcat, live or a self-contained HTML file) and `gaitbounce plot`."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import TYPE_CHECKING

from gaitbounce.commands import (
    Command,
    add_cycle_option,
    add_soil_file_option,
    add_soils_option,
    add_urdf_option,
    cycle_text,
    evaluate_gait_args,
    finite_number,
    gait_cycle,
    load_robot,
)

if TYPE_CHECKING:
    from gaitbounce.viewer.motion import GaitMotion

DEFAULT_VIEW_SOIL = "north_gower_clayey_loam"
"""Soil shown by default: the stiffest of the six defaults, so the lift (Fig. 2/3) is largest."""


# ------------------------------------------------------------------------------- view
def _add_view(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gait", metavar="GAIT", help="gait JSON file or preset (swimming, probe)")
    parser.add_argument(
        "--soil",
        default=DEFAULT_VIEW_SOIL,
        help=f"soil key or name the bounce is computed on (default {DEFAULT_VIEW_SOIL})",
    )
    add_soil_file_option(parser, "--soil")
    add_cycle_option(parser)
    add_urdf_option(parser)
    parser.add_argument(
        "--speed", type=finite_number, default=1.0, help="playback speed, 1 = real time (default 1)"
    )
    parser.add_argument("--once", action="store_true", help="play one cycle, then exit")
    parser.add_argument(
        "--html",
        metavar="OUT.html",
        default=None,
        help="write a self-contained HTML animation instead of serving (no network needed)",
    )
    parser.add_argument(
        "--compare",
        metavar="GAIT",
        nargs="+",
        default=(),
        help="more gaits (JSON files or presets) shown side by side",
    )
    parser.add_argument(
        "--show-culling",
        nargs="?",
        const="exact",
        default=None,
        metavar="AGENTS",
        help="cull the gaits first and show each culled via's pose with its colliding links in "
        "red (agents: exact (default), paper, all or a comma list)",
    )


def _run_view(args: argparse.Namespace) -> int:
    from gaitbounce.model.evaluator import EvaluatorSettings
    from gaitbounce.model.gait import resolve_gait
    from gaitbounce.model.soils import get_soil, load_soils
    from gaitbounce.viewer.html import export_html
    from gaitbounce.viewer.motion import gait_motion
    from gaitbounce.viewer.scene import COMPARE_SPACING_M, GaitScene, check_speed
    from gaitbounce.viewer.server import serve_loopback

    check_speed(args.speed)
    robot = load_robot(args)
    soil = get_soil(args.soil, load_soils(args.soil_file))
    agents = None
    if args.show_culling is not None:
        agents = [a.strip() for a in args.show_culling.split(",") if a.strip()]
        agents = agents[0] if len(agents) == 1 else agents
    gaits = [resolve_gait(name, robot) for name in (args.gait, *args.compare)]
    for gait in gaits:
        if agents is None:
            gait.check_limits(robot)
    cycle, source = gait_cycle(args, gaits)
    print(f"cycle: {cycle_text(cycle, source)}")
    settings = EvaluatorSettings(cycle=cycle)
    motions = [
        gait_motion(
            robot,
            gait,
            soil,
            settings=settings,
            offset_m=(i * COMPARE_SPACING_M, 0.0, 0.0),
            cull_agents=agents,
        )
        for i, gait in enumerate(gaits)
    ]
    for motion in motions:
        _describe(motion)
    if args.html:
        path = export_html(robot, motions, args.html, speed=args.speed)
        print(
            f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB; open it in any browser, "
            "append #t=SECONDS to freeze a frame)"
        )
        return 0
    # Ctrl-C, kill and a closed terminal all end the loop through KeyboardInterrupt, so the
    # server is always terminated (SIGINT is set explicitly: a shell may start us ignoring it).
    stops = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {sig: signal.signal(sig, _raise_interrupt) for sig in stops}
    try:
        server = serve_loopback()
    except BaseException:
        _restore(previous)
        raise
    try:
        viewer = server.visualizer()
        scene = GaitScene(robot, motions, viewer)
        print(
            f"meshcat viewer: {server.web_url}  (server pid {server.pid}, bound to 127.0.0.1; "
            "Ctrl-C to stop)",
            flush=True,
        )
        frames = scene.play(speed=args.speed, once=args.once)
        print(f"played {frames} frames")
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        server.close()
        _restore(previous)
    return 0


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def _restore(handlers: dict) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def _describe(motion: GaitMotion) -> None:
    import numpy as np

    m = motion
    print(
        f"{m.gait.name} on {m.soil.name}: {m.cycle_s:.2f} s per cycle, {len(m.time_s)} frames, "
        f"peak bounce {np.degrees(m.bounce_rad.max()):.1f} deg, {m.contact_phases} contact "
        f"phase(s), {100 * m.contact.mean():.0f} % of the cycle in contact"
    )
    if m.cull is not None:
        reasons = m.cull.culled_by[0]
        culled = [f"via {k + 1} ({reasons[k]})" for k in np.flatnonzero(m.cull.culled[0])]
        print("  culled: " + (", ".join(culled) if culled else "none"))


# ------------------------------------------------------------------------------- plot
def _add_plot(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gait", metavar="GAIT", help="gait JSON file or preset (swimming, probe)")
    add_soils_option(parser)
    add_cycle_option(parser)
    add_urdf_option(parser)
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for the PNG figures")


def _run_plot(args: argparse.Namespace) -> int:
    from gaitbounce.plots import plot_gait

    robot, gait, soils, evaluation, kind = evaluate_gait_args(args)
    print(f"gait: {gait.name}  ({kind})")
    for path in plot_gait(evaluation, robot, soils, gait.name, args.out):
        print(f"wrote {path}")
    return 0


COMMANDS: list[Command] = [
    (
        "view",
        "show a gait in 3-D (meshcat on 127.0.0.1, or --html for a self-contained file)",
        _add_view,
        _run_view,
    ),
    ("plot", "write a gait's bounce, spectrum and tip-path figures (PNG)", _add_plot, _run_plot),
]
