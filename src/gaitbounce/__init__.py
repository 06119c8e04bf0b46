"""gaitbounce: evolve gaits whose gait bounce tells soils apart (Larson et al., Eq. 1-8).

Only the version and the exceptions are imported eagerly; every other public name loads its
module on first use (`_LAZY`), so that a command imports only what it needs.
"""

import importlib

from gaitbounce._version import __version__
from gaitbounce.errors import (
    ConfigError,
    GaitbounceError,
    GaitError,
    RobotModelError,
    SoilError,
    UnreachableTargetError,
)

_LAZY = {
    "OBJECTIVE_KEYS": "gaitbounce.model.objectives",
    "OBJECTIVE_SETS": "gaitbounce.model.objectives",
    "scalar_fitness": "gaitbounce.model.objectives",
    "ArmKinematics": "gaitbounce.model.robot",
    "Robot": "gaitbounce.model.robot",
    "RobotParams": "gaitbounce.model.robot",
    "Evaluation": "gaitbounce.model.evaluator",
    "Evaluator": "gaitbounce.model.evaluator",
    "EvaluatorSettings": "gaitbounce.model.evaluator",
    "Gait": "gaitbounce.model.gait",
    "decode_genomes": "gaitbounce.model.gait",
    "encode_vias": "gaitbounce.model.gait",
    "random_genomes": "gaitbounce.model.gait",
    "Soil": "gaitbounce.model.soils",
    "bekker_sinkage": "gaitbounce.model.soils",
    "default_soils": "gaitbounce.model.soils",
    "get_soil": "gaitbounce.model.soils",
    "load_soils": "gaitbounce.model.soils",
    "bounce_spectrum": "gaitbounce.model.spectrum",
    "Trajectory": "gaitbounce.model.trajectory",
    "collides_exact": "gaitbounce.collision.exact",
    "cull_genomes": "gaitbounce.collision.cull",
    "make_culler": "gaitbounce.collision.cull",
    "GASettings": "gaitbounce.evolution.ga",
    "GeneticAlgorithm": "gaitbounce.evolution.ga",
    "Termination": "gaitbounce.evolution.ga",
    "EVOLVE_OBJECTIVES": "gaitbounce.evolution.registry",
    "EvolveObjective": "gaitbounce.evolution.registry",
    "RunConfig": "gaitbounce.evolution.config",
    "register_objective": "gaitbounce.evolution.registry",
    "resolve_config": "gaitbounce.evolution.config",
    "run_evolution": "gaitbounce.evolution.runner",
    "reproduce": "gaitbounce.evolution.reproduce",
    "ParallelEvaluator": "gaitbounce.model.parallel",
    "NOISE_FREE": "gaitbounce.sensing.noise",
    "NoiseSettings": "gaitbounce.sensing.noise",
    "simulate_trials": "gaitbounce.sensing.noise",
    "ClassificationResult": "gaitbounce.sensing.classify",
    "TerrainClassifier": "gaitbounce.sensing.classify",
    "classify_gait": "gaitbounce.sensing.classify",
    "robust_discriminability": "gaitbounce.sensing.classify",
    "export_html": "gaitbounce.viewer.html",
    "gait_motion": "gaitbounce.viewer.motion",
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'gaitbounce' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


__all__ = [
    "ConfigError",
    "GaitError",
    "GaitbounceError",
    "RobotModelError",
    "SoilError",
    "UnreachableTargetError",
    "__version__",
    *_LAZY,
]
