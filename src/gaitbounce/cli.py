"""The `gaitbounce` command line.

The subcommands live in `gaitbounce.commands`, one module per concept; each module's `COMMANDS`
lists `(name, help, add_arguments, run)`. A command that
fails prints one line `error: ...` on stderr and exits non-zero; `--debug` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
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
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text, add, _ in commands():
        add(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `gaitbounce` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    run = {name: run for name, _, _, run in commands()}[args.command]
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
