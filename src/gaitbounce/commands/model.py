"""`gaitbounce soils` and `gaitbounce evaluate`: the soil library and one gait's objectives."""

from __future__ import annotations

import argparse

from gaitbounce.commands import (
    Command,
    add_cycle_option,
    add_model_options,
    add_soils_option,
    add_urdf_option,
    evaluate_gait_args,
    evaluator_settings,
    gait_cycle,
    out_of_range_lines,
    pose_warning,
    return_warning,
)
from gaitbounce.files import number_text


# ------------------------------------------------------------------------------- soils
def _add_soils(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--file", metavar="PATH", default=None, help="extra soil file (TOML or CSV) to include"
    )


def _run_soils(args: argparse.Namespace) -> int:
    import math

    from gaitbounce.model.soils import DEFAULT_SOIL_KEYS, load_soils

    library = load_soils(args.file)
    header = ("key", "name", "n", "k_c kN/m^(n+1)", "k_phi kN/m^(n+2)", "c kPa", "phi deg", "")
    rows = [header]
    for key, soil in library.items():
        if soil.rigid:
            rows.append((key, soil.name, "-", "-", "-", "-", "-", "rigid"))
            continue
        rows.append(
            (
                key,
                soil.name,
                f"{soil.n:g}",
                f"{soil.k_c / 1000:g}",
                f"{soil.k_phi / 1000:g}",
                f"{soil.cohesion_pa / 1000:g}",
                f"{math.degrees(soil.friction_angle_rad):.1f}",
                "default" if key in DEFAULT_SOIL_KEYS else "",
            )
        )
    widths = [max(len(row[c]) for row in rows) for c in range(len(header))]
    for row in rows:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())
    return 0


# ------------------------------------------------------------------------------- evaluate
def _add_evaluate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gait", metavar="GAIT", help="gait JSON file or preset (swimming, probe)")
    add_soils_option(parser)
    add_cycle_option(parser)
    add_model_options(parser)
    parser.add_argument(
        "--plot", metavar="DIR", default=None, help="write bounce, spectrum and tip-path PNGs here"
    )
    add_urdf_option(parser, gait=True)
    parser.add_argument(
        "--json", action="store_true", help="print the result as one JSON object (user units)"
    )


def _run_evaluate(args: argparse.Namespace) -> int:
    robot, gait, soils, evaluation, kind = evaluate_gait_args(args)
    values = evaluation.row(0)
    traj = evaluation.trajectory
    assert traj is not None  # evaluate_gait keeps the intermediates
    if args.json:
        return _print_evaluation_json(args, robot, gait, soils, evaluation, kind)
    speed = evaluator_settings(args, "closed").joint_speed_rad_s
    rate = traj.sample_rate_hz
    print(
        f"gait: {gait.name}  ({kind}, {traj.duration_s[0]:.2f} s at {speed:g} rad/s, "
        f"{traj.lengths[0]} samples at {rate:g} Hz)"
    )
    print("soils: " + ", ".join(soil.name for soil in soils))
    print(f"discriminability (Eq. 5)  {values['discriminability']:.4e} rad^2")
    distance = number_text("{:.1f}", values["distance"] * 1000)
    print(f"distance (Eq. 6)          {distance} mm per cycle")
    print(f"probe (Eq. 7)             {values['probe'] * 1e6:.1f} mm^2")
    print(f"energy (Eq. 8)            {values['energy']:.3f} J")
    efficiency = number_text("{:.1f}", values["efficiency"] * 1000)
    print(f"efficiency                {efficiency} mm per J")
    for line in out_of_range_lines(evaluation, soils):
        print(line)
    for warning in (
        pose_warning(robot, gait),
        return_warning(robot, evaluation.genomes[0]) if traj.closed else None,
    ):
        if warning:
            print(warning)
    if args.plot:
        from gaitbounce.plots import plot_gait

        for path in plot_gait(evaluation, robot, soils, gait.name, args.plot):
            print(f"wrote {path}")
    return 0


def _print_evaluation_json(args, robot, gait, soils, evaluation, kind: str) -> int:
    """`evaluate --json`: the text output's numbers as one JSON object on stdout."""
    from gaitbounce.files import json_text
    from gaitbounce.model.objectives import in_user_units

    cycle, source = gait_cycle(args, [gait])  # what `kind` says, as two fields
    traj = evaluation.trajectory
    warnings = [
        w
        for w in (
            pose_warning(robot, gait),
            return_warning(robot, evaluation.genomes[0]) if traj.closed else None,
        )
        if w
    ]
    written = []
    if args.plot:
        from gaitbounce.plots import plot_gait

        written = [str(p) for p in plot_gait(evaluation, robot, soils, gait.name, args.plot)]
    doc = {
        "gait": gait.name,
        "cycle": cycle,
        "cycle_source": source,
        "duration_s": float(traj.duration_s[0]),
        "samples": int(traj.lengths[0]),
        "sample_rate_hz": float(traj.sample_rate_hz),
        "joint_speed_rad_s": evaluator_settings(args, cycle).joint_speed_rad_s,
        "soils": [soil.name for soil in soils],
        "objectives": in_user_units(evaluation.row(0)),
        "eq1_out_of_range_samples": {
            soil.name: int(n)
            for soil, n in zip(soils, evaluation.invalid_samples[:, 0], strict=True)
        },
        "warnings": warnings,
        "written": written,
    }
    print(json_text(doc), end="")
    return 0


COMMANDS: list[Command] = [
    ("soils", "print the soil library (Bekker parameters, units)", _add_soils, _run_soils),
    (
        "evaluate",
        "evaluate a gait (JSON file or preset) on soils: objectives and plots",
        _add_evaluate,
        _run_evaluate,
    ),
]
