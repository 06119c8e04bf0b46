"""The `gaitbounce` command line.

The subcommands live in `gaitbounce.commands`, one module per concept; each module's `COMMANDS`
lists `(name, help, add_arguments, run)`. A command that
fails prints one line `error: ...` on stderr and exits non-zero (2 for a usage error: the line
then ends with the `--help` to read, and a misspelt command, choice or option gets a "did you
mean"); `--debug`, before or after the command, shows the traceback, and `-v`/`-q` (before or
after it, counted together) set how much the `gaitbounce` loggers say on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import traceback
from collections.abc import Sequence
from typing import Any, TextIO

from gaitbounce import jit
from gaitbounce._version import __version__
from gaitbounce.commands import Command
from gaitbounce.errors import GaitbounceError, did_you_mean
from gaitbounce.files import printable

EXIT_ERROR = 1
EXIT_USAGE = 2
DEBUG_HELP = "show the traceback of an error"


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors follow the package's one-line `error:` convention.

    No usage block: one line naming the problem, a "did you mean" for a misspelt command or
    choice, and the `--help` that lists what is valid.
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"error: {message}; see `{self.prog} --help`", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """Parse `args`; an option this (sub)command does not know is a usage error.

        It is reported here, where the command's options are known, with the closest one.
        """
        parsed, extras = super().parse_known_args(args, namespace)
        if extras:
            # compared without the "--" all options share ('--bogus' is not '--verbose')
            names = [o[2:] for a in self._actions for o in a.option_strings if o.startswith("--")]
            word = extras[0].partition("=")[0]
            hint = did_you_mean(word[2:], names) if word.startswith("--") else ""
            hint = hint.replace("(did you mean '", "(did you mean '--", 1)
            self.error(f"unrecognized argument{'s' * (len(extras) > 1)} {' '.join(extras)}{hint}")
        return parsed, extras

    def _check_value(self, action: argparse.Action, value: object) -> None:
        if action.choices is None or value in action.choices:
            return
        choices = ", ".join(str(c) for c in action.choices)
        hint = did_you_mean(value, action.choices)
        if isinstance(action, argparse._SubParsersAction):
            raise argparse.ArgumentError(
                None, f"unknown command {value!r}{hint}; the commands are {choices}"
            )
        raise argparse.ArgumentError(
            action, f"invalid choice {value!r}{hint}; choose from {choices}"
        )


# Modules under gaitbounce.commands, in the order their commands appear in --help.
MODULES = (
    "robot",
    "model",
    "culling",
    "evolution",
    "physics",
    "viewing",
    "classification",
    "sweeping",
)


def commands() -> list[Command]:
    """Every subcommand, collected from the `gaitbounce.commands` modules that exist."""
    found: list[Command] = []
    for name in MODULES:
        try:
            module = importlib.import_module(f"gaitbounce.commands.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"gaitbounce.commands.{name}":
                raise
            continue
        found.extend(module.COMMANDS)
    return found


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """Return the top-level parser with every subcommand.

    With `only` (a command's name), the other commands get no options of their own: they are
    listed, but only `only` can be parsed (`main` builds just the command it runs).
    """
    parser = _Parser(
        prog="gaitbounce",
        description="Evolve gaits whose gait bounce tells soils apart (Larson et al.).",
    )
    parser.add_argument("--version", action="version", version=f"gaitbounce {__version__}")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    _add_loudness(parser, "verbose", "quiet", default=0)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text, add, _ in commands():
        command = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or name == only:
            add(command)
        # after the command too; SUPPRESS keeps a `--debug` given before it
        command.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP
        )
        _add_loudness(command, "verbose_after", "quiet_after", default=argparse.SUPPRESS)
    return parser


def _command_named(argv: Sequence[str]) -> str | None:
    """The command `argv` runs, or None (then every command is built)."""
    word = _first_word(argv)
    return word if word in {c[0] for c in commands()} else None


def _first_word(argv: Sequence[str]) -> str | None:
    """The first word of `argv` not starting with "-" (options before a command take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _add_loudness(
    parser: argparse.ArgumentParser, verbose: str, quiet: str, default: object
) -> None:
    """-v/--verbose (counted) and -q/--quiet, exclusive, stored in `verbose` and `quiet`."""
    loudness = parser.add_mutually_exclusive_group()
    loudness.add_argument(
        "-v",
        "--verbose",
        action="count",
        dest=verbose,
        default=default,
        help="log what runs do on stderr (-v: checkpoints and stages, -vv: every generation)",
    )
    loudness.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        dest=quiet,
        default=default if default is argparse.SUPPRESS else False,
        help="no progress bars, log errors only",
    )


def verbosity_of(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """-1 for -q, else the number of -v, before and after the command (-v CMD -v = -vv)."""
    verbose = args.verbose + vars(args).pop("verbose_after", 0)
    quiet = args.quiet or vars(args).pop("quiet_after", False)
    args.verbose, args.quiet = verbose, quiet
    if verbose and quiet:
        commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        commands.choices[args.command].error(
            "argument -q/--quiet: not allowed with argument -v/--verbose"
        )
    return -1 if quiet else verbose


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever `sys.stderr` is at each record (so capture works)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def configure_logging(verbosity: int) -> None:
    """Send the `gaitbounce` loggers to stderr: -1 errors, 0 warnings, 1 info, 2+ debug."""
    level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(verbosity, logging.DEBUG)
    logger = logging.getLogger("gaitbounce")
    logger.setLevel(level)
    if not any(getattr(h, "_gaitbounce", False) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        handler._gaitbounce = True  # type: ignore[attr-defined]  # added once per process
        logger.addHandler(handler)
        logger.propagate = False


INTERPRETED_COMMANDS = frozenset({"robot", "soils", "evaluate", "check", "plot", "view"})
"""Commands that score one gait (or a few): the console script runs their loops as Python
(`gaitbounce.jit.interpret`), faster than loading numba's machine code and the same numbers,
unless their options ask for dense sampling (`runs_as_python`)."""

DEFAULT_RATE_HZ, DEFAULT_JOINT_SPEED_RAD_S, DEFAULT_STEP_DEG = 50.0, 1.0, 1.0
"""`EvaluatorSettings`' and the swept check's defaults, which cannot be imported before the
choice (a test holds them equal)."""

MAX_PYTHON_SAMPLES_PER_RAD = 200.0
"""Above this sensor rate / joint speed (samples per radian of joint motion; 50 by default) a
one-gait command keeps numba: a long legal gait (50 s at 1 rad/s) at 200 Hz has 10,000 samples,
about 2 s as Python against 1.3 s compiled; at 1,000 Hz 8.4 s against 1.3 s (2026-12-23)."""

MIN_PYTHON_STEP_DEG = 0.5
"""Below this `--step-deg` (default 1) `check` keeps numba: the long gait's swept check at 0.1 deg
took 5.0 s as Python against 1.5 s compiled."""

_SAMPLING = {
    "--rate-hz": DEFAULT_RATE_HZ,
    "--joint-speed": DEFAULT_JOINT_SPEED_RAD_S,
    "--step-deg": DEFAULT_STEP_DEG,
}
"""The options `runs_as_python` reads, with the value each has when not given."""


def runs_as_python(argv: Sequence[str]) -> bool:
    """True when `argv` runs a command of `INTERPRETED_COMMANDS` without dense sampling.

    Dense: `--rate-hz` / `--joint-speed` above `MAX_PYTHON_SAMPLES_PER_RAD` or `--step-deg`
    below `MIN_PYTHON_STEP_DEG`, each also as the abbreviations argparse accepts (`--rate`). A
    value that is not a number is left to the command's parser to report.
    """
    if _first_word(argv) not in INTERPRETED_COMMANDS:
        return False
    given = dict(_SAMPLING)
    for i, word in enumerate(argv):
        option, has_value, value = word.partition("=")
        names = [n for n in _SAMPLING if len(option) > 2 and n.startswith(option)]
        if len(names) != 1:
            continue
        if not has_value:
            value = argv[i + 1] if i + 1 < len(argv) else ""
        try:
            given[names[0]] = float(value)
        except ValueError:
            continue
    sparse = given["--rate-hz"] <= MAX_PYTHON_SAMPLES_PER_RAD * given["--joint-speed"]
    return sparse and given["--step-deg"] >= MIN_PYTHON_STEP_DEG  # False for a NaN


def console() -> int:
    """Entry point of the `gaitbounce` console script (and `python -m gaitbounce`)."""
    argv = sys.argv[1:]
    if runs_as_python(argv):
        jit.interpret()
    return main(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line `argv` (default `sys.argv[1:]`); returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_named(argv))
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    run = {name: run for name, _, _, run in commands()}[args.command]
    configure_logging(verbosity_of(parser, args))
    if args.quiet and hasattr(args, "no_progress"):
        args.no_progress = True
    stdout = sys.stdout
    sys.stdout = _Printable(stdout)
    try:
        return run(args)
    except GaitbounceError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {printable(err)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `gaitbounce soils | head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_ERROR
    except OSError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {printable(err)}", file=sys.stderr)
        return EXIT_ERROR
    finally:
        sys.stdout = stdout


class _Printable:
    """A text stream that writes through `printable`: control characters escaped.

    Names read from files (a gait's, a soil's) reach the terminal escaped, never as escape
    sequences.
    """

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        self._stream.write(printable(text))
        return len(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)
