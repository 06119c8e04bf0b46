"""The `gaitbounce` command line.

The subcommands live in `gaitbounce.commands`, one module per concept; each module's `COMMANDS`
lists `(name, help, add_arguments, run)`. A command that
fails prints one line `error: ...` on stderr and exits non-zero; `--debug` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import traceback
from collections.abc import Sequence

from gaitbounce._version import __version__
from gaitbounce.commands import Command
from gaitbounce.errors import GaitbounceError

EXIT_ERROR = 1
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors follow the package's one-line `error:` convention."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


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


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every subcommand."""
    parser = _Parser(
        prog="gaitbounce",
        description="Evolve gaits whose gait bounce tells soils apart (Larson et al.).",
    )
    parser.add_argument("--version", action="version", version=f"gaitbounce {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    loudness = parser.add_mutually_exclusive_group()
    loudness.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="log what runs do on stderr (-v: checkpoints and stages, -vv: every generation)",
    )
    loudness.add_argument(
        "-q", "--quiet", action="store_true", help="no progress bars, log errors only"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text, add, _ in commands():
        add(sub.add_parser(name, help=help_text, description=help_text))
    return parser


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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gaitbounce` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    run = {name: run for name, _, _, run in commands()}[args.command]
    configure_logging(-1 if args.quiet else args.verbose)
    if args.quiet and hasattr(args, "no_progress"):
        args.no_progress = True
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
    except BrokenPipeError:
        # The reader went away (e.g. `gaitbounce soils | head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_ERROR
    except OSError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {err}", file=sys.stderr)
        return EXIT_ERROR
