"""Shared fixtures: the shipped robot, URDF text built by scripts/make_urdf.py, and a warm-up.

The numba functions compile on their first call in a fresh clone (a few seconds in all) and are
cached on disk; `_compiled_once` calls each of them once before any test, so that command-line tests
with timeouts start from the cache instead of compiling.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.collision.cull import make_culler
from gaitbounce.evolution.nsga2 import nsga_positions
from gaitbounce.evolution.operators import mutate_deltas
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import random_genomes
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import default_soils

ROOT = Path(__file__).resolve().parents[1]


def _load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session", autouse=True)
def _compiled_once() -> None:
    robot = Robot.default()
    genomes = random_genomes(robot, 8, np.random.default_rng(0))
    Evaluator(robot, default_soils(), cull=make_culler(robot)).evaluate(genomes)
    for columns in (3, 4):
        values = np.random.default_rng(1).random((10, columns))
        nsga_positions(values)  # non-dominated sort, crowding, merit order
    mutate_deltas(genomes, np.random.default_rng(2), 0.5, 3, 0.5)


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.default()


@pytest.fixture(scope="session")
def urdf_maker():
    """The generator module behind urdf/terminatorbot.urdf (`urdf_text(dimensions)`)."""
    return _load_script("make_urdf")


@pytest.fixture(scope="session")
def shipped_urdf_text() -> str:
    return (ROOT / "urdf" / "terminatorbot.urdf").read_text()
