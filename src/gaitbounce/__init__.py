"""gaitbounce: evolve gaits whose gait bounce tells soils apart (Larson et al., Eq. 1-8)."""

from gaitbounce._version import __version__
from gaitbounce.errors import (
    ConfigError,
    GaitbounceError,
    GaitError,
    RobotModelError,
    SoilError,
    UnreachableTargetError,
)
from gaitbounce.robot import ArmKinematics, Robot, RobotParams

__all__ = [
    "ArmKinematics",
    "ConfigError",
    "GaitError",
    "GaitbounceError",
    "Robot",
    "RobotModelError",
    "RobotParams",
    "SoilError",
    "UnreachableTargetError",
    "__version__",
]
