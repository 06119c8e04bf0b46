"""Structure bombs and physical validation of a URDF (issue 19), checked before Pinocchio.

Before: a ~430 kB URDF of fixed links in one chain crashed the process inside Pinocchio's
parser (SIGSEGV, exit 139, no message); ~1 MB of collision links took minutes; an `<inertia/>`
without attributes printed C++ lines and a misleading message; negative or non-positive-definite
inertias loaded, and link masses of 1e-20 kg gave a silently wrong centre of mass. Now the
counts, the tree depth and the XML nesting are bounded (numbers in `gaitbounce.limits`) and a
URDF at every bound at once loads in 0.1 s (this machine); every inertia must be a real body's.
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest

from gaitbounce.errors import RobotModelError
from gaitbounce.limits import (
    MAX_URDF_COLLISION_SHAPES,
    MAX_URDF_LINKS,
    MAX_URDF_TREE_DEPTH,
    MAX_URDF_VISUAL_SHAPES,
    MAX_XML_DEPTH,
    MIN_LINK_MASS_KG,
)
from gaitbounce.model.robot import Robot, default_urdf_path


@pytest.fixture
def no_pinocchio(monkeypatch):
    """Fail if the text reaches Pinocchio: the checks must refuse it first."""

    def refuse(*_args, **_kwargs):
        raise AssertionError("Pinocchio saw text that the URDF checks should have refused")

    monkeypatch.setattr(pin, "buildModelFromXML", refuse)


SHIPPED = default_urdf_path().read_text(encoding="utf-8")
# The shipped robot, counted by hand from urdf/terminatorbot.urdf.
SHIPPED_LINKS, SHIPPED_COLLISIONS, SHIPPED_VISUALS, SHIPPED_DEPTH = 13, 7, 9, 5
BOX = '<geometry><box size="0.001 0.001 0.001"/></geometry>'
INERTIAL = (
    '<inertial><mass value="0.001"/>'
    '<inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>'
)


def _link(name: str, parent: str, visuals: int = 0, collision: bool = False) -> str:
    body = INERTIAL + f"<visual>{BOX}</visual>" * visuals
    body += f"<collision>{BOX}</collision>" if collision else ""
    return (
        f'<link name="{name}">{body}</link>'
        f'<joint name="j_{name}" type="fixed"><parent link="{parent}"/>'
        f'<child link="{name}"/><origin xyz="0 0 0.001"/></joint>\n'
    )


def _with(extra: str) -> str:
    return SHIPPED.replace("</robot>", extra + "</robot>")


def _at_every_bound() -> str:
    """The shipped robot plus links up to every bound at once: links, depth, shapes."""
    extra_links = MAX_URDF_LINKS - SHIPPED_LINKS
    chain = MAX_URDF_TREE_DEPTH  # from `body` (depth 0) down to depth MAX_URDF_TREE_DEPTH
    collisions = MAX_URDF_COLLISION_SHAPES - SHIPPED_COLLISIONS
    visuals = MAX_URDF_VISUAL_SHAPES - SHIPPED_VISUALS
    parts = []
    for i in range(extra_links):
        parent = ("body" if i == 0 else f"c{i - 1}") if i < chain else "body"
        count = 1 + (i < visuals - extra_links)
        parts.append(_link(f"c{i}", parent, visuals=count, collision=i < collisions))
    return _with("".join(parts))


def test_the_shipped_robot_is_well_inside_every_bound():
    assert SHIPPED.count("<link ") == SHIPPED_LINKS
    assert SHIPPED.count("<collision>") == SHIPPED_COLLISIONS
    assert SHIPPED.count("<visual>") == SHIPPED_VISUALS
    assert SHIPPED_LINKS * 10 < MAX_URDF_LINKS and SHIPPED_DEPTH * 6 < MAX_URDF_TREE_DEPTH


def test_a_urdf_at_every_bound_at_once_loads_in_seconds():
    text = _at_every_bound()
    assert text.count("<link ") == MAX_URDF_LINKS
    assert text.count("<collision>") == MAX_URDF_COLLISION_SHAPES
    assert text.count("<visual>") == MAX_URDF_VISUAL_SHAPES
    start = time.perf_counter()
    robot = Robot.from_urdf_string(text)
    elapsed = time.perf_counter() - start
    assert elapsed < 10.0, f"{elapsed:.1f} s"
    # the extra links weigh 243 g in all, hanging from the body: the mass is the hand sum
    shipped = Robot.default()
    extra = (MAX_URDF_LINKS - SHIPPED_LINKS) * 0.001
    assert robot.params.total_mass_kg == pytest.approx(
        shipped.params.total_mass_kg + extra, rel=1e-12
    )


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        pytest.param(
            "".join(_link(f"c{i}", "body") for i in range(MAX_URDF_LINKS - SHIPPED_LINKS + 1)),
            "MAX_URDF_LINKS",
            id="links",
        ),
        pytest.param(
            "".join(
                _link(f"c{i}", "body" if i == 0 else f"c{i - 1}")
                for i in range(MAX_URDF_TREE_DEPTH + 1)
            ),
            "MAX_URDF_TREE_DEPTH",
            id="depth",
        ),
        pytest.param(
            "".join(
                _link(f"c{i}", "body", collision=True)
                for i in range(MAX_URDF_COLLISION_SHAPES - SHIPPED_COLLISIONS + 1)
            ),
            "MAX_URDF_COLLISION_SHAPES",
            id="collisions",
        ),
        pytest.param(
            _link("c0", "body", visuals=MAX_URDF_VISUAL_SHAPES - SHIPPED_VISUALS + 1),
            "MAX_URDF_VISUAL_SHAPES",
            id="visuals",
        ),
        pytest.param(
            "<extra>" * MAX_XML_DEPTH + "</extra>" * MAX_XML_DEPTH,
            "MAX_XML_DEPTH",
            id="xml-depth",
        ),
    ],
)
def test_one_beyond_each_bound_is_refused_naming_the_limit(extra, words, no_pinocchio):
    with pytest.raises(RobotModelError, match=words):
        Robot.from_urdf_string(_with(extra))


def test_the_fixed_link_chain_that_crashed_pinocchio_is_a_clear_error(tmp_path):
    # 5,000 bare fixed links in one chain, 529 kB: exit 139 (SIGSEGV) in Pinocchio before
    path = tmp_path / "chain.urdf"
    chain = "".join(
        f'<link name="c{i}"/><joint name="j{i}" type="fixed"><parent link="'
        f'{"body" if i == 0 else f"c{i - 1}"}"/><child link="c{i}"/></joint>\n'
        for i in range(5000)
    )
    path.write_text(_with(chain))
    assert 500_000 < path.stat().st_size < 560_000
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "gaitbounce", "robot", "--urdf", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1, (done.returncode, done.stderr[-500:])
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("error: ")
    assert "MAX_URDF_LINKS" in done.stderr
    assert time.perf_counter() - start < 60


def test_thousands_of_collision_links_are_refused_at_once(no_pinocchio):
    links = "".join(_link(f"c{i}", "body", collision=True) for i in range(4000))
    start = time.perf_counter()
    with pytest.raises(RobotModelError, match="MAX_URDF_LINKS"):
        Robot.from_urdf_string(_with(links))
    assert time.perf_counter() - start < 5.0


# ------------------------------------------------------------------------------ physics
BODY_INERTIA = 'ixx="2.085829e-03" ixy="0" ixz="0" iyy="3.867188e-04" iyz="0" izz="2.085829e-03"'


def _body_inertia(new: str) -> str:
    assert SHIPPED.count(BODY_INERTIA) == 1
    return SHIPPED.replace(BODY_INERTIA, new)


@pytest.mark.parametrize(
    ("attrs", "words"),
    [
        pytest.param("", "ixx", id="no-attributes"),
        pytest.param('ixx="1e-3" iyy="1e-3" izz="1e-3"', "ixy", id="missing-products"),
        pytest.param(
            'ixx="-1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"',
            "positive definite",
            id="neg",
        ),
        # eigenvalues 1e-3 +- 2e-3: one negative, though every diagonal entry is positive
        pytest.param(
            'ixx="1e-3" ixy="2e-3" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"',
            "positive definite",
            id="not-pd",
        ),
        # principal moments 1, 1, 3 (x 1e-3): 1 + 1 < 3, no body has them
        pytest.param(
            'ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="3e-3"', "triangle", id="triangle"
        ),
    ],
)
def test_inertias_that_no_body_has_are_refused_before_pinocchio(attrs, words, no_pinocchio, capfd):
    with pytest.raises(RobotModelError, match=words):
        Robot.from_urdf_string(_body_inertia(attrs))
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # no C++ lines


def test_the_triangle_inequality_holds_with_equality_for_a_thin_rod():
    # a thin rod along y: Iyy -> 0 and Ixx = Izz, the limit case 0 + I >= I is accepted
    attrs = 'ixx="2e-3" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="2e-3"'
    robot = Robot.from_urdf_string(_body_inertia(attrs))
    assert robot.params.total_mass_kg == pytest.approx(
        Robot.default().params.total_mass_kg, rel=1e-12
    )


def test_a_mass_below_the_floor_is_refused_and_the_floor_loads():
    old = '<mass value="0.01"/>'
    assert old in SHIPPED
    with pytest.raises(RobotModelError, match="MIN_LINK_MASS_KG"):
        Robot.from_urdf_string(SHIPPED.replace(old, '<mass value="1e-20"/>'))
    robot = Robot.from_urdf_string(SHIPPED.replace(old, f'<mass value="{MIN_LINK_MASS_KG}"/>'))
    shipped = Robot.default()
    # two 10 g shoulder links replaced by 1 mg ones: the mass drops by 2 x (0.01 - 1e-6) kg
    assert robot.params.total_mass_kg == pytest.approx(
        shipped.params.total_mass_kg - 2 * (0.01 - MIN_LINK_MASS_KG), rel=1e-12
    )
    assert np.isfinite(robot.params.total_mass_kg)
