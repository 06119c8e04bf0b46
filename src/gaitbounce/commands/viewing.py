"""`gaitbounce view` (meshcat, live or a self-contained HTML file) and `gaitbounce plot`."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gaitbounce.commands import (
    Command,
    add_cycle_option,
    add_model_options,
    add_one_soil_option,
    add_soil_file_option,
    add_soils_option,
    add_urdf_option,
    cycle_text,
    evaluate_gait_args,
    evaluator_settings,
    gait_cycle,
    load_gait,
    load_robot,
    number_in,
    one_soil,
    print_warning,
)

if TYPE_CHECKING:
    from gaitbounce.model.robot import Robot
    from gaitbounce.viewer.motion import GaitMotion
    from gaitbounce.viewer.server import ViewerServer

BASE_COLUMNS = ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")
JOINT_COLUMNS = tuple((side, j) for side in ("left", "right") for j in ("roll", "pitch", "elbow"))
BASE_COLUMNS = ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")
JOINT_COLUMNS = tuple((side, j) for side in ("left", "right") for j in ("roll", "pitch", "elbow"))
REPLAY_FRAME_S = 0.02
"""Frame interval of a replayed simulation, s (the records are 1 ms apart)."""

DEFAULT_ONCE_WAIT_S = 60.0
"""How long `view --once` waits for a browser by default, s (`--wait` changes it)."""
MAX_WAIT_S = 86400.0

DEFAULT_VIEW_SOIL = "north_gower_clayey_loam"
"""Soil shown by default: the stiffest of the six defaults, so the lift (Fig. 2/3) is largest."""


# ------------------------------------------------------------------------------- view
def _add_view(parser: argparse.ArgumentParser) -> None:
    from gaitbounce.viewer.scene import MAX_PLAYBACK_SPEED

    parser.add_argument(
        "gait",
        metavar="GAIT",
        help="gait JSON file or preset (swimming, probe), or a `gaitbounce simulate` output "
        "folder to replay the simulated run",
    )
    add_one_soil_option(parser, DEFAULT_VIEW_SOIL, "soil the bounce is computed on")
    add_soil_file_option(parser, "--soils")
    add_cycle_option(parser)
    add_model_options(parser)
    add_urdf_option(parser, gait=True)
    parser.add_argument(
        "--speed",
        type=number_in(0.0, MAX_PLAYBACK_SPEED, above=True),
        default=1.0,
        help="playback speed, 1 = real time (default 1; the gait's own speed is --joint-speed)",
    )
    parser.add_argument(
        "--once",
        action="store_true",
        help=f"play one cycle, then exit; it starts once a browser has the page open (waiting "
        f"up to --wait, default {DEFAULT_ONCE_WAIT_S:g} s)",
    )
    parser.add_argument(
        "--wait",
        type=number_in(0.0, MAX_WAIT_S, "s"),
        default=None,
        metavar="SECONDS",
        help=f"before playing, wait up to SECONDS for a browser to open the page, an error if "
        f"none does (default {DEFAULT_ONCE_WAIT_S:g} with --once, else 0: the loop replays for a "
        "browser that comes later; 0 never waits)",
    )
    parser.add_argument(
        "--html",
        metavar="OUT.html",
        default=None,
        help="write a self-contained HTML animation instead of serving (no network needed)",
    )
    parser.add_argument(
        "--gif",
        metavar="OUT.gif",
        default=None,
        help="write an animated GIF of one cycle instead (side view with the overlay: gait, "
        "soil, time, bounce angle; for slides and papers); may go with --html",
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
    from gaitbounce.model.soils import load_soils
    from gaitbounce.viewer.motion import gait_motion
    from gaitbounce.viewer.scene import COMPARE_SPACING_M, check_speed

    check_speed(args.speed)
    robot = load_robot(args)
    if Path(args.gait).is_dir():
        motions = [_replay(robot, args)]
        return _show(robot, motions, args)
    soil = one_soil(args.soil, load_soils(args.soil_file))
    agents = None
    if args.show_culling is not None:
        agents = [a.strip() for a in args.show_culling.split(",") if a.strip()]
        agents = agents[0] if len(agents) == 1 else agents
    gaits = [load_gait(args, robot, name) for name in (args.gait, *args.compare)]
    for gait in gaits:
        if agents is None:
            gait.check_limits(robot)
    cycle, source = gait_cycle(args, gaits)
    print(f"cycle: {cycle_text(cycle, source)}")
    settings = evaluator_settings(args, cycle)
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
    return _show(robot, motions, args)


def _replay(robot: Robot, args: argparse.Namespace) -> GaitMotion:
    """The run of a `gaitbounce simulate` folder as a motion, at about 50 frames per second."""
    from gaitbounce.errors import ConfigError
    from gaitbounce.model.robot import robot_identity
    from gaitbounce.physics.report import read_simulation
    from gaitbounce.viewer.motion import recorded_motion

    if args.compare or args.show_culling is not None:
        raise ConfigError("a simulated run is replayed alone (no --compare, no --show-culling)")
    run = read_simulation(args.gait)
    identity = run["summary"].get("robot", {})
    here = robot_identity(robot)
    if identity.get("urdf_sha256") != here["urdf_sha256"]:
        used = identity.get("urdf") or "the shipped URDF"
        now = here["urdf"] or "the shipped URDF"
        text = (
            f"{args.gait} was simulated with another robot ({used}, SHA-256 "
            f"{str(identity.get('urdf_sha256'))[:12]}...), not {now} (SHA-256 "
            f"{str(here['urdf_sha256'])[:12]}...)"
        )
        if not getattr(args, "allow_other_robot", False):
            raise ConfigError(f"{text}; pass that URDF with --urdf, or --allow-other-robot")
        print_warning(f"{text}; replayed anyway (--allow-other-robot)")
    run["gait"].check_limits(robot)
    r = run["records"]
    interval = float(np.median(np.diff(r["time_s"])))
    every = max(round(REPLAY_FRAME_S / interval), 1)
    rows = slice(None, None, every)
    motion = recorded_motion(
        robot,
        run["gait"],
        run["soil"],
        r["time_s"][rows],
        np.stack([r[f"base_{k}"] for k in BASE_COLUMNS], 1)[rows],
        np.stack([r[f"{side}_{joint}_rad"] for side, joint in JOINT_COLUMNS], 1)[rows],
        r["left_contact"][rows] > 0.5,
        np.radians(r["pitch_deg"][rows]),
        r["left_depth_mm"][rows] / 1000.0,
    )
    advance = r["back_y_mm"][-1] - r["back_y_mm"][0]
    name = "".join(c if c.isprintable() else "?" for c in motion.gait.name)
    print(
        f"replaying the MuJoCo run of {name} on {motion.soil.name}: "
        f"{motion.cycle_s:.2f} s, {len(motion.time_s)} frames, peak pitch "
        f"{np.degrees(motion.bounce_rad.max()):.1f} deg, body advanced {advance:.1f} mm"
    )
    return motion


def _show(robot: Robot, motions: list[GaitMotion], args: argparse.Namespace) -> int:
    """Write the HTML file (`--html`) or serve the motions on a loopback meshcat server."""
    from gaitbounce.viewer.html import export_html
    from gaitbounce.viewer.scene import GaitScene
    from gaitbounce.viewer.server import serve_loopback

    if args.html or args.gif:
        if args.html:
            path = export_html(robot, motions, args.html, speed=args.speed)
            print(
                f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB; open it in any browser, "
                "append #t=SECONDS to freeze a frame)"
            )
        if args.gif:
            from gaitbounce.viewer.gif import export_gif, gif_frame_plan

            times, delay_ms = gif_frame_plan(motions, args.speed)
            path = export_gif(robot, motions, args.gif, speed=args.speed)
            print(
                f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB; {len(times)} frames, "
                f"{delay_ms} ms apart, looping)"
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
        wait = args.wait if args.wait is not None else DEFAULT_ONCE_WAIT_S * args.once
        if wait > 0:
            _wait_for_browser(server, wait)
        frames = scene.play(speed=args.speed, once=args.once)
        print(f"played {frames} frames")
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        server.close()
        _restore(previous)
    return 0


def _wait_for_browser(server: ViewerServer, wait_s: float) -> None:
    """Block until a browser has the viewer page open.

    Raises:
        ViewerError: none has after `wait_s` seconds.

    """
    from gaitbounce.errors import ViewerError

    print(f"waiting up to {wait_s:g} s for a browser to open {server.web_url}", flush=True)
    if not server.wait_for_client(wait_s):
        raise ViewerError(
            f"no browser opened {server.web_url} within {wait_s:g} s; open it sooner, wait "
            "longer with --wait SECONDS, or play without waiting with --wait 0"
        )
    print("browser connected", flush=True)


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def _restore(handlers: dict) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


def _describe(motion: GaitMotion) -> None:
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
    add_model_options(parser)
    add_urdf_option(parser, gait=True)
    parser.add_argument("--out", metavar="DIR", required=True, help="folder for the PNG figures")


def _run_plot(args: argparse.Namespace) -> int:
    from gaitbounce.plots import plot_gait

    robot, gait, soils, evaluation, kind = evaluate_gait_args(args)
    traj = evaluation.trajectory
    assert traj is not None  # evaluate_gait keeps the intermediates
    print(f"gait: {gait.name}  ({kind}, {traj.lengths[0]} samples at {traj.sample_rate_hz:g} Hz)")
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
