"""The package's exception family: every error a user can cause derives from `GaitbounceError`."""

from __future__ import annotations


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
