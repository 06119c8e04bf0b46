"""Shared fixtures: the shipped robot, and URDF text built by scripts/make_urdf.py."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from gaitbounce.robot import Robot

ROOT = Path(__file__).resolve().parents[1]


def _load_script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
