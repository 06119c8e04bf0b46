"""The URDF as untrusted input: structure and number checks, then Pinocchio's models.

Every check runs on the text before Pinocchio sees it, so a malformed model ends in a
`RobotModelError`, never in a C++ abort: the XML must declare no DTD (no external entity, no
entity bomb) and nest at most `MAX_XML_DEPTH` deep; links and joints must form one tree rooted
at `body` with unique names, at most `MAX_URDF_LINKS` links and `MAX_URDF_TREE_DEPTH` joints
deep, with at most `MAX_URDF_COLLISION_SHAPES` collision and `MAX_URDF_VISUAL_SHAPES` visual
shapes (the work Pinocchio's parser and its collision pairs do is bounded, not only the bytes);
only the six arm joints may move (revolute) and every other joint is fixed; every number is
finite with |value| <= `MAX_URDF_NUMBER`; masses are at least `MIN_LINK_MASS_KG`, every
inertia has its six entries and is positive definite with principal moments that satisfy the
triangle inequality (a real body's do); geometry sizes are > 0; a mesh must resolve to an
existing file inside the URDF's folder unless allowed otherwise. The numbers are in
`gaitbounce.limits`.
`build_models` then builds the model (free-flyer root, so the body's mass counts in the centre of
mass), its collision geometry (SRDF pairs removed) and its visual geometry. The conventions the
rest of the package relies on (link and joint names, mirrored arms) are defined here.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NoReturn
from xml.parsers import expat

import numpy as np
import pinocchio as pin

from gaitbounce.errors import ConfigError, RobotModelError
from gaitbounce.limits import (
    MAX_FILE_BYTES,
    MAX_URDF_COLLISION_SHAPES,
    MAX_URDF_LINKS,
    MAX_URDF_NUMBER,
    MAX_URDF_TREE_DEPTH,
    MAX_URDF_VISUAL_SHAPES,
    MAX_XML_DEPTH,
    MIN_LINK_MASS_KG,
)

__all__ = [
    "ARM_JOINTS",
    "MIRROR",
    "ROOT_LINK",
    "SIDES",
    "build_models",
    "check_mirror_symmetry",
]

SIDES = ("left", "right")
ARM_JOINTS = ("shoulder_roll", "shoulder_pitch", "elbow_flex")
ROOT_LINK = "body"
MIRROR = np.array([-1.0, 1.0, 1.0])  # x -> -x: the left arm's points seen on the right arm
_SYMMETRY_TOL = 1e-9
_TRIANGLE_RTOL = 1e-5  # principal moments written to 6 digits may miss equality by ~1e-6
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def build_models(
    urdf_text: object,
    srdf_text: object | None = None,
    *,
    source: str = "<string>",
    base_dir: Path | None = None,
    allow_outside_meshes: bool = False,
) -> tuple[pin.Model, pin.GeometryModel, pin.GeometryModel]:
    """Check URDF (and SRDF) text, then build Pinocchio's model, collision and visual models.

    Args:
        urdf_text: the URDF (str, or UTF-8 bytes).
        srdf_text: optional SRDF whose disabled pairs are removed from the collision pairs.
        source: the file name, for messages.
        base_dir: the URDF's folder: meshes must lie inside it (see the module docstring).
        allow_outside_meshes: accept meshes outside `base_dir` (or any mesh without one).

    Returns:
        (model with a free-flyer root, collision model with every pair but the SRDF's,
        visual model).

    Raises:
        RobotModelError: the text breaks a rule of the module docstring, or Pinocchio rejects it.
        ConfigError: the text is larger than `MAX_FILE_BYTES`.

    """
    urdf = _as_xml_text(urdf_text, "URDF", source)
    srdf = None
    if srdf_text is not None:
        srdf = _as_xml_text(srdf_text, "SRDF", source)
        _safe_xml_root(srdf, f"{source} (SRDF)")
    root = _check_urdf_structure(urdf, source)
    _check_meshes(root, source, base_dir, allow_outside_meshes)
    try:
        model = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
        dirs = [str(base_dir)] if base_dir is not None else []
        collision = pin.buildGeomFromUrdfString(model, urdf, pin.COLLISION, None, dirs)
        visual = pin.buildGeomFromUrdfString(model, urdf, pin.VISUAL, None, dirs)
    except (ValueError, RuntimeError, TypeError) as err:
        raise RobotModelError(f"Pinocchio cannot build a model from {source}: {err}") from err
    collision.addAllCollisionPairs()
    if srdf is not None:
        try:
            pin.removeCollisionPairsFromXML(model, collision, srdf, False)
        except (ValueError, RuntimeError, TypeError) as err:
            raise RobotModelError(f"cannot apply SRDF to {source}: {err}") from err
    return model, collision, visual


def check_mirror_symmetry(model: pin.Model, source: str) -> None:
    """The right arm must mirror the left in x = 0 (same q -> mirrored pose): the paper's gaits."""
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = pin.neutral(model)
        angles = rng.uniform(-1.0, 1.0, 3)
        for side in SIDES:
            for k, name in enumerate(ARM_JOINTS):
                q[model.joints[model.getJointId(f"{side}_{name}")].idx_q] = angles[k]
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for frame in ("fingertip", "elbow"):
            left = data.oMf[model.getFrameId(f"left_{frame}")].translation
            right = data.oMf[model.getFrameId(f"right_{frame}")].translation
            if np.linalg.norm(left * MIRROR - right) > _SYMMETRY_TOL:
                raise RobotModelError(
                    f"{source}: the right arm must mirror the left in x = 0 (symmetric gaits); "
                    f"right_{frame} is {np.linalg.norm(left * MIRROR - right) * 1000:.3f} mm off"
                )
    for k, name in enumerate(ARM_JOINTS):
        left = model.inertias[model.getJointId(f"left_{name}")]
        right = model.inertias[model.getJointId(f"right_{name}")]
        if abs(left.mass - right.mass) > _SYMMETRY_TOL:
            raise RobotModelError(
                f"{source}: left and right {ARM_JOINTS[k]} masses differ "
                f"({left.mass} vs {right.mass} kg); the arms must be mirror images"
            )


_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NUMERIC_ATTRS: dict[str, dict[str, int]] = {
    "origin": {"xyz": 3, "rpy": 3},
    "axis": {"xyz": 3},
    "mass": {"value": 1},
    "inertia": {key: 1 for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    "limit": {key: 1 for key in ("lower", "upper", "effort", "velocity")},
    "cylinder": {"radius": 1, "length": 1},
    "capsule": {"radius": 1, "length": 1},
    "box": {"size": 3},
    "sphere": {"radius": 1},
    "mesh": {"scale": 3},
    "color": {"rgba": 4},
    "dynamics": {"damping": 1, "friction": 1},
    "calibration": {"rising": 1, "falling": 1},
    "mimic": {"multiplier": 1, "offset": 1},
    "safety_controller": {
        key: 1 for key in ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity")
    },
}
"""Numeric URDF attributes: tag -> {attribute: count of numbers}."""
_POSITIVE_ATTRS = {
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "box": ("size",),
    "sphere": ("radius",),
}
"""Geometry sizes that must be > 0 (a zero or negative size is no shape)."""


_SHAPES = ("box", "cylinder", "sphere", "mesh", "capsule")


class _RefusedXML(Exception):
    """Raised inside the expat pre-scan when the XML declares a DTD or an entity."""


class _TooDeep(Exception):
    """Raised inside the expat pre-scan when elements nest deeper than `MAX_XML_DEPTH`."""


def _as_xml_text(text: object, what: str, source: str) -> str:
    """URDF or SRDF text as a str that encodes to at most `MAX_FILE_BYTES` of UTF-8."""
    if isinstance(text, bytes | bytearray):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as err:
            raise RobotModelError(f"{source}: the {what} is not valid UTF-8: {err}") from err
    if not isinstance(text, str):
        raise RobotModelError(f"{source}: the {what} must be text, got {type(text).__name__}")
    try:
        size = len(text.encode("utf-8"))
    except UnicodeEncodeError as err:
        raise RobotModelError(f"{source}: the {what} is not valid Unicode text: {err}") from err
    if size > MAX_FILE_BYTES:
        raise ConfigError(
            f"{source}: the {what} is too large ({size} bytes); the limit is {MAX_FILE_BYTES} "
            f"bytes (gaitbounce.limits.MAX_FILE_BYTES)"
        )
    return text


def _safe_xml_root(text: str, source: str) -> ET.Element:
    """Parse XML that declares no DTD, so that no entity can be defined or expanded.

    A first pass with expat stops at the first `<!DOCTYPE`, entity declaration or external
    entity reference, before any entity is read or expanded: no external entity (XXE, e.g. a
    `SYSTEM "file:///etc/passwd"` entity) and no entity bomb (billion laughs) gets through.
    A URDF never needs a DTD. This is the rule of `defusedxml` (`forbid_dtd=True`), in the
    standard library.
    """

    def refuse(*_args: object) -> NoReturn:
        raise _RefusedXML

    depth = [0]

    def start(*_args: object) -> None:
        depth[0] += 1
        if depth[0] > MAX_XML_DEPTH:
            raise _TooDeep

    def end(*_args: object) -> None:
        depth[0] -= 1

    scanner = expat.ParserCreate()
    scanner.StartDoctypeDeclHandler = refuse
    scanner.EntityDeclHandler = refuse
    scanner.UnparsedEntityDeclHandler = refuse
    scanner.ExternalEntityRefHandler = refuse
    scanner.StartElementHandler = start
    scanner.EndElementHandler = end
    try:
        scanner.Parse(text, True)
    except _RefusedXML:
        raise RobotModelError(
            f"{source}: XML with a DTD (<!DOCTYPE ...>) or entity declarations is refused; "
            f"gaitbounce expands no entities (no external entities, no entity bombs)"
        ) from None
    except _TooDeep:
        raise RobotModelError(
            f"{source}: XML elements nest more than {MAX_XML_DEPTH} deep "
            "(gaitbounce.limits.MAX_XML_DEPTH)"
        ) from None
    except (expat.ExpatError, ValueError) as err:
        raise RobotModelError(f"malformed XML in {source}: {err}") from err
    try:
        return ET.fromstring(text)
    except ET.ParseError as err:
        raise RobotModelError(f"malformed XML in {source}: {err}") from err


def _check_urdf_structure(text: str, source: str) -> ET.Element:
    """Reject a URDF that Pinocchio would misread (or abort on), naming what is wrong.

    Returns:
        The parsed root element `<robot>`.

    """
    root = _safe_xml_root(text, source)
    if root.tag != "robot":
        raise RobotModelError(f"{source}: the root element must be <robot>, found <{root.tag}>")
    _check_work(root, source)
    _check_numbers(root, source)
    links = _named_elements(root, "link", source)
    joints = _named_elements(root, "joint", source)
    parent_of: dict[str, str] = {}
    for name, joint in joints.items():
        if joint.get("type") not in _JOINT_TYPES:
            raise RobotModelError(
                f"{source}: joint {name!r} has type {joint.get('type')!r}; "
                f"URDF joint types are {list(_JOINT_TYPES)}"
            )
        ends: list[str] = []
        for tag in ("parent", "child"):
            found = joint.findall(tag)
            end = found[0].get("link") if len(found) == 1 else None
            if end is None or end not in links:
                raise RobotModelError(
                    f"{source}: joint {name!r} needs exactly one <{tag} link=...> naming a "
                    f"defined link"
                )
            ends.append(end)
        parent, child = ends
        if child in parent_of:
            raise RobotModelError(f"{source}: link {child!r} is the child of two joints")
        parent_of[child] = parent
    shared = sorted(set(links) & set(joints))
    if shared:
        raise RobotModelError(
            f"{source}: {shared[0]!r} names both a link and a joint; Pinocchio makes a frame of "
            f"each, so names must be unique across links and joints"
        )
    roots = [name for name in links if name not in parent_of]
    if roots != [ROOT_LINK]:
        raise RobotModelError(f"{source}: the root link must be {ROOT_LINK!r}, found {roots}")
    _check_tree(links, parent_of, source)
    for side in SIDES:
        for name in ARM_JOINTS:
            _check_arm_joint(joints.get(f"{side}_{name}"), f"{side}_{name}", source)
        for frame in (f"{side}_elbow", f"{side}_fingertip", f"{side}_fingertip_link"):
            if frame not in links:
                raise RobotModelError(f"{source}: missing link/frame {frame!r}")
    arm = {f"{side}_{name}" for side in SIDES for name in ARM_JOINTS}
    for name, joint in joints.items():
        if name not in arm and joint.get("type") != "fixed":
            raise RobotModelError(
                f"{source}: only the six arm joints may move; joint {name!r} has type "
                f"{joint.get('type')!r} and must be 'fixed'"
            )
    for name, link in links.items():
        _check_inertial(link, f"{source}: link {name!r}")
    for name in (ROOT_LINK, "left_fingertip_link", "right_fingertip_link"):
        geom = links[name].find("collision/geometry/cylinder")
        if geom is None:
            raise RobotModelError(f"{source}: link {name!r} needs a <cylinder> collision geometry")
        for key in ("radius", "length"):
            if _finite_attr(geom, key, f"{source}: link {name!r} cylinder") <= 0.0:
                raise RobotModelError(f"{source}: link {name!r} cylinder {key} must be > 0")
    return root


def _named_elements(root: ET.Element, tag: str, source: str) -> dict[str, ET.Element]:
    """The <tag> children of the URDF root by name; each must have a name, used once."""
    found: dict[str, ET.Element] = {}
    for element in root.findall(tag):
        name = element.get("name")
        if not name:
            raise RobotModelError(f"{source}: a <{tag}> has no name")
        if name in found:
            raise RobotModelError(f"{source}: {tag} {name!r} is defined twice")
        found[name] = element
    return found


def _check_work(root: ET.Element, source: str) -> None:
    """Bound the work Pinocchio will do: links, joints, collision and visual shapes."""
    counts = (
        ("<link> elements", len(root.findall("link")), MAX_URDF_LINKS, "MAX_URDF_LINKS"),
        ("<joint> elements", len(root.findall("joint")), MAX_URDF_LINKS - 1, "MAX_URDF_LINKS"),
        (
            "<collision> shapes",
            sum(1 for _ in root.iter("collision")),
            MAX_URDF_COLLISION_SHAPES,
            "MAX_URDF_COLLISION_SHAPES",
        ),
        (
            "<visual> shapes",
            sum(1 for _ in root.iter("visual")),
            MAX_URDF_VISUAL_SHAPES,
            "MAX_URDF_VISUAL_SHAPES",
        ),
    )
    for what, count, limit, name in counts:
        if count > limit:
            raise RobotModelError(
                f"{source}: {count} {what} exceed the limit of {limit} (gaitbounce.limits.{name})"
            )


def _check_tree(links: dict[str, ET.Element], parent_of: dict[str, str], source: str) -> None:
    """Every link must reach the root through its parents: no cycle, bounded depth.

    At most `MAX_URDF_TREE_DEPTH` joints deep; linear time.
    """
    depth_of = {ROOT_LINK: 0}
    for name in links:
        path: list[str] = []
        on_path: set[str] = set()
        current = name
        while current not in depth_of:
            if current in on_path:
                raise RobotModelError(f"{source}: the joints form a cycle through link {name!r}")
            path.append(current)
            on_path.add(current)
            current = parent_of[current]
        depth = depth_of[current]
        for link in reversed(path):
            depth += 1
            depth_of[link] = depth
            if depth > MAX_URDF_TREE_DEPTH:
                raise RobotModelError(
                    f"{source}: link {link!r} lies more than {MAX_URDF_TREE_DEPTH} joints from "
                    f"{ROOT_LINK!r} (gaitbounce.limits.MAX_URDF_TREE_DEPTH)"
                )


def _check_inertial(link: ET.Element, where: str) -> None:
    """Check a link's optional `<inertial>`: mass and inertia of a real body.

    The mass must be at least `MIN_LINK_MASS_KG`, the inertia must have its six entries, be
    positive definite and satisfy the triangle inequality.
    """
    inertials = link.findall("inertial")
    if not inertials:
        return
    if len(inertials) > 1:
        raise RobotModelError(f"{where} has {len(inertials)} <inertial> elements; one at most")
    inertial = inertials[0]
    for tag in ("mass", "inertia"):
        found = inertial.findall(tag)
        if len(found) != 1:
            raise RobotModelError(
                f"{where}: an <inertial> needs exactly one <{tag}>, found {len(found)}"
            )
    mass = _finite_attr(inertial.find("mass"), "value", f"{where} mass")
    if mass <= 0.0:
        raise RobotModelError(f"{where} has non-positive mass {mass} kg")
    if mass < MIN_LINK_MASS_KG:
        raise RobotModelError(
            f"{where} has mass {mass:g} kg, below the floor of {MIN_LINK_MASS_KG:g} kg "
            "(gaitbounce.limits.MIN_LINK_MASS_KG); Pinocchio's centre of mass is wrong for "
            "such masses"
        )
    inertia = inertial.find("inertia")
    ixx, ixy, ixz, iyy, iyz, izz = (
        _finite_attr(inertia, key, f"{where} <inertia>") for key in _INERTIA_KEYS
    )
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.linalg.eigvalsh(matrix)
    text = ", ".join(f"{v:.4g}" for v in moments)
    if not moments[0] > 0.0:
        raise RobotModelError(
            f"{where}: the inertia is not positive definite (principal moments {text} kg m^2); "
            "every principal moment of a body must be > 0"
        )
    if moments[0] + moments[1] < moments[2] * (1.0 - _TRIANGLE_RTOL):
        raise RobotModelError(
            f"{where}: the principal moments of inertia ({text} kg m^2) break the triangle "
            "inequality (the two smaller must add up to at least the largest); no body has them"
        )


def _check_arm_joint(joint: ET.Element | None, name: str, source: str) -> None:
    if joint is None:
        raise RobotModelError(f"{source}: missing arm joint {name!r}")
    if joint.get("type") != "revolute":
        raise RobotModelError(
            f"{source}: joint {name!r} must be revolute, found {joint.get('type')!r}"
        )
    limit = joint.find("limit")
    if limit is None:
        raise RobotModelError(f"{source}: joint {name!r} has no <limit>")
    where = f"{source}: joint {name!r} limit"
    lower, upper, velocity = (
        _finite_attr(limit, key, where) for key in ("lower", "upper", "velocity")
    )
    if lower >= upper:
        raise RobotModelError(f"{source}: joint {name!r} has lower >= upper limit")
    if velocity <= 0.0:
        raise RobotModelError(f"{source}: joint {name!r} velocity limit must be > 0 rad/s")


def _check_numbers(root: ET.Element, source: str) -> None:
    """Every numeric attribute: the right count of finite decimals, |value| <= MAX_URDF_NUMBER."""
    for element in root.iter():
        spec = _NUMERIC_ATTRS.get(element.tag)
        if spec is None:
            continue
        for key, count in spec.items():
            text = element.get(key)
            if text is None:
                continue
            where = f"{source}: <{element.tag}> {key}={text!r}"
            parts = text.split()
            if len(parts) != count:
                raise RobotModelError(f"{where}: expected {count} number(s), found {len(parts)}")
            values = [_number(part, where) for part in parts]
            if key in _POSITIVE_ATTRS.get(element.tag, ()) and min(values) <= 0.0:
                raise RobotModelError(f"{where}: sizes must be > 0 m")
            if element.tag == "axis" and math.hypot(*values) < 1e-6:
                raise RobotModelError(f"{where}: a joint axis must not be zero (norm < 1e-6)")
            if element.tag == "mesh" and not all(values):
                raise RobotModelError(f"{where}: a mesh scale must not be zero")
    for axis in root.iter("axis"):
        if axis.get("xyz") is None:
            raise RobotModelError(f'{source}: an <axis> needs xyz (e.g. xyz="1 0 0")')
    for geometry in root.iter("geometry"):
        shapes = [child.tag for child in geometry]
        if len(shapes) != 1 or shapes[0] not in _SHAPES:
            raise RobotModelError(
                f"{source}: a <geometry> must hold exactly one of {list(_SHAPES)}, found {shapes}"
            )


def _number(text: str, where: str) -> float:
    """A plain decimal number (no nan, inf, hex or '_'), |value| <= MAX_URDF_NUMBER."""
    if not _NUMBER.fullmatch(text):
        raise RobotModelError(f"{where}: {text!r} is not finite: expected a plain decimal number")
    value = float(text)
    if not abs(value) <= MAX_URDF_NUMBER:
        raise RobotModelError(
            f"{where}: {text} is beyond the limit |value| <= {MAX_URDF_NUMBER:g} "
            f"(gaitbounce.limits.MAX_URDF_NUMBER)"
        )
    return value


def _finite_attr(element: ET.Element | None, key: str, where: str) -> float:
    value = None if element is None else element.get(key)
    if value is None:
        raise RobotModelError(f"{where}: missing attribute {key!r}")
    return _number(value.strip(), f"{where} {key}")


def _check_meshes(
    root: ET.Element, source: str, base_dir: Path | None, allow_outside: bool
) -> None:
    """Every `<mesh filename=...>` must name an existing file inside `base_dir`.

    `package://pkg/file` is looked up as `base_dir/pkg/file` (the package directory gaitbounce
    gives Pinocchio), `file:///abs` and absolute paths as they are, other paths relative to
    `base_dir`; the path is then resolved (`..` and symlinks) before the containment test.
    """
    for mesh in root.iter("mesh"):
        name = mesh.get("filename")
        if not name:
            raise RobotModelError(f"{source}: a <mesh> has no filename")
        if allow_outside:
            continue
        hint = "pass --allow-outside-meshes (allow_outside_meshes=True) to load it anyway"
        if base_dir is None:
            raise RobotModelError(
                f"{source}: mesh {name!r}: a URDF given as text has no folder to hold its "
                f"meshes; load it with Robot.from_urdf, give base_dir, or {hint}"
            )
        folder = Path(base_dir).resolve()
        if name.startswith("package://"):
            candidate = folder / name[len("package://") :]
        elif name.startswith("file://"):
            candidate = Path(name[len("file://") :])
        elif "://" in name:
            raise RobotModelError(f"{source}: mesh {name!r}: unsupported URI scheme")
        else:
            candidate = folder / name
        try:
            resolved = candidate.resolve(strict=True)
        except (OSError, RuntimeError, ValueError) as err:
            raise RobotModelError(
                f"{source}: mesh {name!r} is not an existing file inside the URDF's folder "
                f"{folder} ({err}); {hint}"
            ) from err
        if not resolved.is_relative_to(folder) or not resolved.is_file():
            raise RobotModelError(
                f"{source}: mesh {name!r} resolves to {resolved}, outside the URDF's folder "
                f"{folder}; {hint}"
            )
