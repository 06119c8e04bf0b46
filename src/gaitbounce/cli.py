"""The `gaitbounce` command line.

Each subcommand is a pair of functions: `_add_<name>(parser)` declares its arguments and
`_run_<name>(args)` does the work and returns the exit code. `COMMANDS` lists them. A command that
fails prints one line `error: ...` on stderr and exits non-zero; `--debug` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable, Sequence

from gaitbounce._version import __version__
from gaitbounce.errors import GaitbounceError

EXIT_ERROR = 1
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors follow the package's one-line `error:` convention."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _add_urdf_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--urdf", metavar="PATH", default=None, help="robot URDF (default: the shipped robot)"
    )


def _load_robot(args: argparse.Namespace):
    from gaitbounce.robot import Robot

    return Robot.from_urdf(args.urdf) if args.urdf else Robot.default()


# ------------------------------------------------------------------------------- robot
def _add_robot(parser: argparse.ArgumentParser) -> None:
    _add_urdf_option(parser)


def _run_robot(args: argparse.Namespace) -> int:
    robot = _load_robot(args)
    print(robot_summary(robot))
    return 0


def robot_summary(robot) -> str:
    """Human-readable table of the robot's derived parameters (lengths in mm, masses in kg)."""
    import math

    p = robot.params
    com = p.neutral_com_m
    lo = ", ".join(f"{math.degrees(v):.0f}" for v in p.joint_lower_rad)
    hi = ", ".join(f"{math.degrees(v):.0f}" for v in p.joint_upper_rad)
    source = robot.urdf_path or "shipped URDF"
    rows = [
        ("URDF", str(source)),
        ("body radius r", f"{p.body_radius_m * 1000:.1f} mm"),
        ("body length l", f"{p.body_length_m * 1000:.1f} mm"),
        ("fingertip width b", f"{p.tip_width_m * 1000:.1f} mm"),
        ("fingertip diameter D", f"{p.tip_diameter_m * 1000:.1f} mm"),
        ("upper arm length", f"{p.upper_arm_length_m * 1000:.1f} mm"),
        ("forearm length", f"{p.forearm_length_m * 1000:.1f} mm"),
        ("forearm radius", f"{p.forearm_radius_m * 1000:.1f} mm"),
        (
            "shoulder (left)",
            "(" + ", ".join(f"{v * 1000:.1f}" for v in p.shoulder_position_m) + ") mm",
        ),
        ("body mass", f"{p.body_mass_kg:.3f} kg"),
        ("arm mass (each)", f"{p.arm_mass_kg:.3f} kg"),
        ("total mass", f"{p.total_mass_kg:.3f} kg"),
        ("neutral-pose COM", "(" + ", ".join(f"{v * 1000:.2f}" for v in com) + ") mm"),
        ("joint lower limits", f"({lo}) deg"),
        ("joint upper limits", f"({hi}) deg"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


# ------------------------------------------------------------------------------- registry
Command = tuple[str, str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]

COMMANDS: list[Command] = [
    ("robot", "print the robot's parameters derived from the URDF", _add_robot, _run_robot),
]


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every subcommand."""
    parser = _Parser(
        prog="gaitbounce",
        description="Evolve gaits whose gait bounce tells soils apart (Larson et al.).",
    )
    parser.add_argument("--version", action="version", version=f"gaitbounce {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text, add, _ in COMMANDS:
        add(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gaitbounce` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    run = {name: run for name, _, _, run in COMMANDS}[args.command]
    try:
        return run(args)
    except GaitbounceError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {err}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except OSError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {err}", file=sys.stderr)
        return EXIT_ERROR
