"""`gaitbounce simulate`: play a gait in MuJoCo and compare it with the quasi-static model."""

from __future__ import annotations

import argparse
import sys

from gaitbounce.commands import (
    Command,
    add_one_soil_option,
    add_urdf_option,
    int_at_least,
    load_gait,
    load_robot,
    number_in,
    one_soil,
)
from gaitbounce.files import number_text

DEFAULT_SIMULATION_SOIL = "hard_floor"
SERVO_NOTE_DEG = 1.0  # a note is printed when the servos lag the gait by more than this


def _add_simulate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gait", metavar="GAIT", help="gait JSON file or preset (swimming, probe)")
    from gaitbounce.model.evaluator import MAX_JOINT_SPEED_RAD_S
    from gaitbounce.physics.simulate import MAX_CYCLES, MAX_FRICTION

    add_one_soil_option(
        parser,
        DEFAULT_SIMULATION_SOIL,
        "the ground: a rigid soil is MuJoCo's rigid ground, any other Bekker soil under the "
        "fingertips",
    )
    parser.add_argument(
        "--joint-speed",
        "--speed",
        dest="speed",
        type=number_in(0.0, MAX_JOINT_SPEED_RAD_S, "rad/s", above=True),
        default=1.0,
        metavar="RAD_S",
        help="joint speed omega of the gait, rad/s (default 1, as the model; --speed is the "
        "same flag)",
    )
    parser.add_argument(
        "--cycles",
        type=int_at_least(1, MAX_CYCLES),
        default=3,
        help="gait cycles to play (default 3)",
    )
    parser.add_argument(
        "--contact",
        choices=("tip_shape", "point"),
        default="tip_shape",
        help="the model's fingertip contact compared with (default tip_shape)",
    )
    parser.add_argument(
        "--friction",
        type=number_in(0.0, MAX_FRICTION),
        default=None,
        help="Coulomb friction of rigid contacts (default 0.6; see docs/physics.md)",
    )
    add_urdf_option(parser, gait=True)
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run_simulate(args: argparse.Namespace) -> int:
    from gaitbounce.files import folder_lock
    from gaitbounce.physics.report import prepare_folder

    # refuse a bad --out, or one another command writes, before minutes of simulation
    with folder_lock(prepare_folder(args.out)):
        return _simulate(args)


def _simulate(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from gaitbounce.physics.report import write_simulation
    from gaitbounce.physics.simulate import SimulationSettings, simulate

    robot = load_robot(args)
    gait = load_gait(args, robot)
    gait.check_limits(robot)
    soil = one_soil(args.soil)
    settings = SimulationSettings(
        joint_speed_rad_s=args.speed, cycles=args.cycles, contact=args.contact
    )
    if args.friction is not None:
        settings = replace(settings, friction=args.friction)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=100, desc="simulate", unit="%", file=sys.stderr, leave=False)

    def progress(fraction: float) -> None:
        if bar is not None:
            bar.n = round(100 * fraction)
            bar.refresh()

    try:
        sim = simulate(robot, gait, soil, settings, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    summary = write_simulation(sim, args.out, robot)
    s = summary["steady"]
    ground = "rigid ground" if soil.rigid else "Bekker soil"
    print(
        f"gait: {gait.name}  on {soil.name} ({ground}), {args.cycles} cycles of "
        f"{sim.period_s:.2f} s, MuJoCo {sim.mujoco_version}, {sim.wall_s:.1f} s"
    )
    cycles = ", ".join(str(k) for k in summary["steady_cycles"])
    lag = s["event_lag_max_ms"]
    rows = [
        ("", "simulation", "model", ""),
        (
            "pitch peak (deg)",
            f"{s['pitch_peak_deg']:.2f}",
            f"{s['model_pitch_peak_deg']:.2f}",
            f"RMS difference {s['pitch_rms_deg']:.3f} deg",
        ),
        (
            "tip in contact",
            f"{100 * s['contact_fraction']:.1f} %",
            f"{100 * s['model_contact_fraction']:.1f} %",
            f"{s['events_simulated']} / {s['events_model']} events, worst lag "
            + ("n/a" if lag is None else f"{lag:.0f} ms"),
        ),
        (
            "advance (mm/cycle)",
            number_text("{:.1f}", s["advance_mm"]),
            number_text("{:.1f}", s["eq6_distance_mm"]),
            "Eq. 6",
        ),
        (
            "tip force (N)",
            f"{s['tip_force_mean_n']:.2f}",
            f"{s['model_load_mean_n']:.2f}",
            "mean in contact; Eq. 2",
        ),
        (
            "tip depth (mm)",
            f"{s['tip_depth_max_mm']:.2f}",
            f"{s['model_sinkage_max_mm']:.2f}",
            "deepest; Eq. 1 sinkage",
        ),
    ]
    widths = [max(len(r[c]) for r in rows) for c in range(4)]
    print(f"steady cycles {cycles}:")
    for row in rows:
        print("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    if s["arms_below_fraction"] > 0:
        print(
            f"  note: an arm link other than a fingertip reaches below the ground surface in "
            f"{100 * s['arms_below_fraction']:.1f} % of the records (the model counts the "
            "fingertips only)"
        )
    if s["servo_error_max_deg"] > SERVO_NOTE_DEG:
        print(
            f"  note: the servos lag the gait by up to {s['servo_error_max_deg']:.1f} deg "
            "(a fast gait for kp = 300 N m/rad); the model assumes they follow it exactly"
        )
    print(f"wrote {', '.join(summary['files'])} to {args.out}")
    return 0


COMMANDS: list[Command] = [
    (
        "simulate",
        "play a gait in MuJoCo (rigid ground or Bekker soil) and compare with the model",
        _add_simulate,
        _run_simulate,
    ),
]
