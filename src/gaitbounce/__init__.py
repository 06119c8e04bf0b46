"""gaitbounce: evolve gaits whose gait bounce tells soils apart (Larson et al., Eq. 1-8).

The model (robot, soils, gaits, evaluator, culling) is imported eagerly; the heavier layers
(GA runner, viewer, classifier) load on first use of one of their names (`_LAZY`).
"""

import importlib

from gaitbounce._version import __version__
from gaitbounce.collision.cull import cull_genomes, make_culler
from gaitbounce.collision.exact import collides_exact
from gaitbounce.errors import (
    ConfigError,
    GaitbounceError,
    GaitError,
    RobotModelError,
    SoilError,
    UnreachableTargetError,
)
from gaitbounce.model.evaluator import Evaluation, Evaluator, EvaluatorSettings
from gaitbounce.model.gait import Gait, decode_genomes, encode_vias, random_genomes
from gaitbounce.model.objectives import OBJECTIVE_KEYS, OBJECTIVE_SETS, scalar_fitness
from gaitbounce.model.robot import ArmKinematics, Robot, RobotParams
from gaitbounce.model.soils import Soil, bekker_sinkage, default_soils, get_soil, load_soils
from gaitbounce.model.spectrum import bounce_spectrum
from gaitbounce.model.trajectory import Trajectory

_LAZY = {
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


__all__ = [
    "OBJECTIVE_KEYS",
    "OBJECTIVE_SETS",
    "ArmKinematics",
    "ConfigError",
    "Evaluation",
    "Evaluator",
    "EvaluatorSettings",
    "Gait",
    "GaitError",
    "GaitbounceError",
    "Robot",
    "RobotModelError",
    "RobotParams",
    "Soil",
    "SoilError",
    "Trajectory",
    "UnreachableTargetError",
    "__version__",
    "bekker_sinkage",
    "bounce_spectrum",
    "decode_genomes",
    "default_soils",
    "encode_vias",
    "get_soil",
    "load_soils",
    "random_genomes",
    "scalar_fitness",
    "collides_exact",
    "cull_genomes",
    "make_culler",
    *_LAZY,
]
