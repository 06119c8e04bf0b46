"""`gaitbounce robot`: the robot's parameters derived from the URDF."""

from __future__ import annotations

import argparse

from gaitbounce.commands import Command, add_urdf_option, load_robot


# ------------------------------------------------------------------------------- robot
def _add_robot(parser: argparse.ArgumentParser) -> None:
    add_urdf_option(parser)


def _run_robot(args: argparse.Namespace) -> int:
    robot = load_robot(args)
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


COMMANDS: list[Command] = [
    ("robot", "print the robot's parameters derived from the URDF", _add_robot, _run_robot),
]
