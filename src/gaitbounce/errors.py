"""The package's exception family: every error a user can cause derives from `GaitbounceError`.

`did_you_mean`, `unknown_text` and `choice_text` word the messages for a misspelt name (a key,
a setting, a soil, a choice) the same way everywhere: the name as given, the closest valid one
(`difflib.get_close_matches`), and the valid ones.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class GaitbounceError(Exception):
    """Root of every error gaitbounce raises on bad input or an impossible request."""


class RobotModelError(GaitbounceError):
    """The URDF (or SRDF) cannot be read, or does not describe the robot gaitbounce expects."""


class UnreachableTargetError(GaitbounceError):
    """Inverse kinematics found no joint angles within the limits that reach the target.

    Attributes:
        target_m: the requested fingertip position(s), m.
        residual_m: the smallest fingertip error reached, m.

    """

    def __init__(self, message: str, target_m: object = None, residual_m: object = None) -> None:
        super().__init__(message)
        self.target_m = target_m
        self.residual_m = residual_m


class SoilError(GaitbounceError):
    """A soil is unknown, or its parameters leave the range Bekker's equation (Eq. 1) allows."""


class GaitError(GaitbounceError):
    """A gait or genome is malformed: wrong shape, non-integer values, or angles beyond limits."""


class ConfigError(GaitbounceError):
    """A setting or configuration file has an unknown key or a value outside its allowed range."""


class ViewerError(GaitbounceError):
    """The viewer cannot start its server, or cannot write the HTML file."""


class ModelVersionError(ConfigError):
    """A run folder was written by another version of the model and cannot be continued."""


class SimulationError(GaitbounceError):
    """The physics simulation cannot be built, diverges, or leaves its simulated ground patch."""


def did_you_mean(word: object, choices: Iterable[object]) -> str:
    """`" (did you mean 'x'?)"` when a valid choice is close to `word` (difflib), else `""`."""
    if not isinstance(word, str):
        return ""
    names = {str(choice): str(choice) for choice in choices}
    close = difflib.get_close_matches(word, list(names), n=1, cutoff=0.6)
    if not close:  # "ga.Mutation_Step_Deg", "SNOW_US": the same name in another case
        lowered = {name.lower(): name for name in names}
        close = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=0.6)
        close = [lowered[c] for c in close]
    return f" (did you mean {close[0]!r}?)" if close else ""


def _named(word: object) -> str:
    return repr(word) if isinstance(word, str) else f"{word!r} ({type(word).__name__})"


def unknown_text(
    kind: str, unknown: Iterable[object], valid: Iterable[object], valid_label: str = "valid"
) -> str:
    """`"unknown ga setting 'mutaton_step_deg' (did you mean 'mutation_step_deg'?); valid: ..."`.

    Args:
        kind: what the names are, singular ("ga setting", "key", "soil"); an "s" is added for
            several.
        unknown: the names given that are not valid, in the order to report them.
        valid: every valid name, listed at the end.
        valid_label: the word before the list ("valid", "valid keys", "allowed").

    """
    listed = [str(v) for v in valid]
    names = [f"{_named(word)}{did_you_mean(word, listed)}" for word in unknown]
    plural = "s" if len(names) > 1 else ""
    return f"unknown {kind}{plural} {', '.join(names)}; {valid_label}: {', '.join(listed)}"


def choice_text(field: str, value: object, choices: Iterable[object]) -> str:
    """`"cull must be one of exact, paper, none; got 'exat' (did you mean 'exact'?)"`."""
    listed = [str(c) for c in choices]
    return f"{field} must be one of {', '.join(listed)}; got {value!r}{did_you_mean(value, listed)}"


class FolderInUseError(GaitbounceError):
    """Another process holds the results folder's lock: one writer per folder."""


class CheckpointError(GaitbounceError):
    """A run folder's config.json or checkpoint is malformed, inconsistent or was modified."""
