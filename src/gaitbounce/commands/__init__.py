"""Subcommands of the `gaitbounce` CLI, one module per concept, and their shared options.

Each module defines `COMMANDS`, a list of `(name, help, add_arguments, run)`:
`add_arguments(parser)` declares the options and `run(args)` does the work and returns the exit
code. `gaitbounce.cli` collects them in `MODULES` order.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from gaitbounce.model.evaluator import Evaluation, EvaluatorSettings
    from gaitbounce.model.gait import Gait
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import Soil

Command = tuple[str, str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]


def int_at_least(low: int | None, high: int | None = None) -> Callable[[str], int]:
    """An argparse `type` for an integer in `low..high` (no bound where None).

    The message of a value out of range states the range the setting itself accepts, e.g.
    "expected an integer in 4..100000, got -3" for `--population`.
    """
    if low is None:
        wanted = "an integer" if high is None else f"an integer <= {high}"
    else:
        wanted = f"an integer >= {low}" if high is None else f"an integer in {low}..{high}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {value}")
        return value

    return parse


def finite_number(text: str) -> float:
    """An argparse `type` for a finite decimal number (no nan, no inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def number_in(
    low: float, high: float, unit: str = "", *, above: bool = False
) -> Callable[[str], float]:
    """An argparse `type` for a finite number in [low, high] ((low, high] when `above`).

    The message names the range and unit, e.g. "expected a number in (0, 10] rad/s, got 0".
    """
    bracket = "(" if above else "["
    wanted = f"a number in {bracket}{low:g}, {high:g}]" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        value = finite_number(text)
        if value < low or (above and value == low) or value > high:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text}")
        return value

    return parse


def add_soils_option(parser: argparse.ArgumentParser) -> None:
    """Add `--soils KEYS` (comma-separated keys or names, in Eq. 5 order) and `--soil-file`."""
    parser.add_argument(
        "--soils",
        default=None,
        help="comma-separated soil keys or names, in Eq. 5 order (default: the six of the paper)",
    )
    add_soil_file_option(parser, "--soils")


def add_one_soil_option(parser: argparse.ArgumentParser, default: str, help_text: str) -> None:
    """Add `--soils SOIL` (also spelt `--soil`): the one soil of a command that shows one.

    The flag has the name it has on every command that takes soils; `one_soil` refuses a list.
    """
    parser.add_argument(
        "--soils",
        "--soil",
        dest="soil",
        metavar="SOIL",
        default=default,
        help=f"{help_text} (one soil key or name; default {default}; --soil is the same flag)",
    )


def one_soil(text: str, library: Mapping[str, Soil] | None = None) -> Soil:
    """The soil `--soils` names on a command that takes one soil.

    Raises:
        ConfigError: a comma-separated list of several soils.
        SoilError: an unknown soil.

    """
    from gaitbounce.errors import ConfigError, SoilError
    from gaitbounce.model.soils import get_soil, soil_names

    try:
        return get_soil(text, library)  # a name may hold a comma: "Snow (U.S., Harrison)"
    except SoilError:
        names = soil_names(text)
        if len(names) <= 1:
            raise
    raise ConfigError(
        f"this command shows one soil; --soils names {len(names)} ({', '.join(names)}): pick one"
    )


def add_soil_file_option(parser: argparse.ArgumentParser, chooser: str) -> None:
    """Add `--soil-file PATH`: a TOML or CSV soil file whose soils `chooser` may name."""
    parser.add_argument(
        "--soil-file",
        metavar="PATH",
        default=None,
        help=f"soil file (TOML or CSV, the format of `gaitbounce soils --file`) whose soils join "
        f"the library, to name with {chooser}",
    )


def load_soils_arg(args: argparse.Namespace, robot: Robot) -> list:
    """Soils named by `--soils` (from the library and `--soil-file`), or the six defaults.

    Raises:
        ConfigError: `--soil-file` without `--soils`.
        SoilError: an unreadable soil file, an unknown or repeated soil.

    """
    from gaitbounce.errors import ConfigError
    from gaitbounce.model.soils import soils_for

    names = getattr(args, "soils", None) or None
    soil_file = getattr(args, "soil_file", None)
    if soil_file and names is None:
        raise ConfigError(
            "--soil-file adds soils to the library; name the ones to compare with --soils"
        )
    return soils_for(robot, names, soil_file)


def add_urdf_option(parser: argparse.ArgumentParser, gait: bool = False) -> None:
    """Add `--urdf PATH` (default: the shipped TerminatorBot URDF) and `--allow-outside-meshes`.

    With `gait`, also `--allow-other-robot`, for the commands that read gait files (`load_gait`).
    """
    parser.add_argument(
        "--urdf", metavar="PATH", default=None, help="robot URDF (default: the shipped robot)"
    )
    parser.add_argument(
        "--allow-outside-meshes",
        action="store_true",
        help="let the URDF's <mesh> files lie outside its folder (refused by default)",
    )
    if gait:
        parser.add_argument(
            "--allow-other-robot",
            action="store_true",
            help="use a gait file made for another robot (its URDF's SHA-256 differs from "
            "--urdf's) with a warning instead of an error",
        )


def load_gait(args: argparse.Namespace, robot: Robot, arg: str | None = None) -> Gait:
    """The gait a GAIT argument names (`args.gait` unless `arg`), checked against `robot`.

    A gait file made for another robot is refused unless `--allow-other-robot`; that case and a
    file that records no robot print a one-line warning on stderr.

    Raises:
        GaitError: see `gaitbounce.model.gait.resolve_gait`.

    """
    from gaitbounce.model.gait import resolve_gait

    return resolve_gait(
        args.gait if arg is None else arg,
        robot,
        allow_other_robot=bool(getattr(args, "allow_other_robot", False)),
        warn=print_warning,
    )


def print_warning(message: str) -> None:
    """Print `warning: message` on stderr."""
    import sys

    print(f"warning: {message}", file=sys.stderr)


def load_robot(args: argparse.Namespace) -> Robot:
    """The robot named by `--urdf`, or the shipped one."""
    from gaitbounce.model.robot import Robot

    if not getattr(args, "urdf", None):
        return Robot.default()
    allow = bool(getattr(args, "allow_outside_meshes", False))
    return Robot.from_urdf(args.urdf, allow_outside_meshes=allow)


def add_workers_option(parser: argparse.ArgumentParser, what: str) -> None:
    """`--workers N` (default 1): processes doing `what`; results do not depend on N."""
    parser.add_argument(
        "--workers",
        type=int_at_least(1),
        default=1,
        metavar="N",
        help=f"processes {what} (1); the results do not depend on N",
    )


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """Add `--rate-hz HZ` (sensor rate f) and `--joint-speed RAD_S` (omega) of the model."""
    from gaitbounce.model.evaluator import (
        MAX_JOINT_SPEED_RAD_S,
        MAX_SAMPLE_RATE_HZ,
        EvaluatorSettings,
    )

    defaults = EvaluatorSettings()
    parser.add_argument(
        "--rate-hz",
        type=number_in(0.0, MAX_SAMPLE_RATE_HZ, "Hz", above=True),
        default=None,
        metavar="HZ",
        help=f"bounce sensor rate f, Hz (default {defaults.sample_rate_hz:g}; evaluator."
        "sample_rate_hz of a --config file)",
    )
    parser.add_argument(
        "--joint-speed",
        type=number_in(0.0, MAX_JOINT_SPEED_RAD_S, "rad/s", above=True),
        default=None,
        metavar="RAD_S",
        help=f"joint speed omega of the gait, rad/s (default {defaults.joint_speed_rad_s:g}; "
        "evaluator.joint_speed_rad_s)",
    )


def model_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The `EvaluatorSettings` fields `--rate-hz` and `--joint-speed` set (none when not given)."""
    given = {
        "sample_rate_hz": getattr(args, "rate_hz", None),
        "joint_speed_rad_s": getattr(args, "joint_speed", None),
    }
    return {key: value for key, value in given.items() if value is not None}


def evaluator_settings(args: argparse.Namespace, cycle: str) -> EvaluatorSettings:
    """The model's settings of a command: `cycle`, `--rate-hz` and `--joint-speed`."""
    from gaitbounce.model.evaluator import EvaluatorSettings

    return EvaluatorSettings(cycle=cycle, **model_overrides(args))


def add_cycle_option(parser: argparse.ArgumentParser) -> None:
    """Add `--cycle closed|open` (default: the cycle a gait file records, else closed)."""
    parser.add_argument(
        "--cycle",
        choices=("closed", "open"),
        default=None,
        help="evaluate as a closed cycle (back to the start) or the open via list (default: the "
        "cycle the gait file records, as a run's best_gait.json does; closed for presets)",
    )


def gait_cycle(args: argparse.Namespace, gaits: Sequence[Gait]) -> tuple[str, str]:
    """The cycle to evaluate gaits as, and where it comes from.

    `--cycle` when given, else the cycle the gait files record (`metadata["cycle"]`, as a run's
    best_gait.json does), else "closed" (presets and files that record none).

    Raises:
        GaitError: a gait file records a cycle other than "closed" / "open", or the gaits of
            one command record different cycles (then `--cycle` must choose).

    """
    from gaitbounce.errors import GaitError
    from gaitbounce.model.trajectory import CYCLES

    if getattr(args, "cycle", None):
        return args.cycle, "--cycle"
    recorded = {}
    for gait in gaits:
        cycle = gait.metadata.get("cycle")
        if cycle is None:
            continue
        if cycle not in CYCLES:
            raise GaitError(
                f"gait {gait.name!r} records cycle {cycle!r}; allowed: {', '.join(CYCLES)}"
            )
        recorded[gait.name] = cycle
    if len(set(recorded.values())) > 1:
        listed = ", ".join(f"{name}: {cycle}" for name, cycle in recorded.items())
        raise GaitError(f"the gaits record different cycles ({listed}); choose one with --cycle")
    if recorded:
        return next(iter(recorded.values())), "recorded in the gait file"
    return "closed", "default"


def cycle_text(cycle: str, source: str) -> str:
    """'closed cycle (default)', 'open via list, no return to the start (--cycle)', ..."""
    kind = "closed cycle" if cycle == "closed" else "open via list, no return to the start"
    return f"{kind} ({source})"


def evaluate_gait_args(args: argparse.Namespace) -> tuple:
    """(robot, gait, soils, evaluation, cycle text) of a command's GAIT and its options.

    The gait is evaluated on `--soils` as the cycle `gait_cycle` picks (`cycle_text` says which),
    at `--rate-hz` and `--joint-speed`.
    """
    from gaitbounce.model.evaluator import Evaluator

    robot = load_robot(args)
    gait = load_gait(args, robot)
    gait.check_limits(robot)
    soils = load_soils_arg(args, robot)
    cycle, source = gait_cycle(args, [gait])
    evaluator = Evaluator(robot, soils, evaluator_settings(args, cycle))
    return robot, gait, soils, evaluator.evaluate_gait(gait), cycle_text(cycle, source)


def out_of_range_lines(evaluation: Evaluation, soils: Sequence[Soil], index: int = 0) -> list[str]:
    """Lines naming the soils on which gait `index` sinks beyond Eq. 1's range (s > D/2).

    Such soils' pairs add nothing to Eq. 5 (`gaitbounce.model.objectives.discriminability`).
    """
    counts = evaluation.invalid_samples[:, index]
    lines = []
    for soil, count in zip(soils, counts, strict=True):
        if count:
            lines.append(
                f"  beyond Eq. 1's range (sinkage > D/2) on {soil.name}: {int(count)} samples; "
                f"its pairs add 0 to Eq. 5"
            )
    return lines


def pose_warning(robot: Robot, gait: Gait) -> str | None:
    """A warning line naming the vias whose poses collide (exact agent), else None.

    A preset drawn for another robot (its waypoints scaled to the arm) may fold an elbow across
    the mid-plane on an arm of other proportions; `evaluate` scores it as it is and says so.
    """
    import numpy as np

    from gaitbounce.collision.exact import collides_exact

    hit = np.flatnonzero(collides_exact(robot, gait.vias_rad))
    if not len(hit):
        return None
    listed = ", ".join(str(int(i)) for i in hit)
    return (
        f"warning: via pose(s) {listed} of {gait.name!r} collide in the exact geometry on this "
        "robot: the gait cannot be run as scored; `gaitbounce check GAIT` shows the agents"
    )


def return_warning(robot: Robot, genome: np.ndarray, step_deg: float | None = None) -> str | None:
    """A warning line when the return of a closed cycle collides (exact agent), else None.

    `evaluate` and `check` score and show a gait file as it is, without culling; a run's gaits
    are culled so that their return is free (`cull_swept = true`, `cull` not "none").
    """
    from gaitbounce.collision.cull import return_collides
    from gaitbounce.collision.exact import DEFAULT_STEP_DEG

    step = DEFAULT_STEP_DEG if step_deg is None else step_deg
    if not return_collides(robot, genome, step)[0]:
        return None
    return (
        "warning: the return from the last via to the start collides (exact agent): this "
        "closed cycle cannot be run as scored; `gaitbounce check GAIT` shows the motions, and "
        "culling (evolve's default) drops vias from the end until the return is free"
    )
