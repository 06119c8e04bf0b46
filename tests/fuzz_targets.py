"""Fuzz targets shared by tests/test_fuzz.py (short runs) and scripts/fuzz.py (long runs).

Each target is a hypothesis strategy that draws one input and a `check_*` function that feeds it
to the package and asserts the contract of issue 9: the call either returns a valid result
(finite numbers, the documented types) or raises a `GaitbounceError` subclass with a message.
Any other exception (a numpy or Pinocchio traceback, a KeyError, an OverflowError...) propagates
and fails the run. `COUNTS` counts the cases each target has checked.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import astuple, fields
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from gaitbounce import cli
from gaitbounce.errors import GaitbounceError
from gaitbounce.evolution.config import resolve_config
from gaitbounce.evolution.ga import GASettings
from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import GENOME_LENGTH, Gait, resolve_gait
from gaitbounce.model.objectives import OBJECTIVE_KEYS
from gaitbounce.model.robot import Robot, default_urdf_path
from gaitbounce.model.soils import Soil, load_soils, sinkage_table

COUNTS: Counter[str] = Counter()
SHIPPED_URDF = default_urdf_path().read_text(encoding="utf-8")
SWIMMING = [int(v) for v in Gait.preset("swimming").genome]


def expect_package_error(err: BaseException) -> None:
    """A rejected input must end in a package error that says something."""
    assert isinstance(err, GaitbounceError), f"{type(err).__name__}: {err}"
    assert str(err).strip(), f"{type(err).__name__} without a message"


def assert_finite(values: object, what: str) -> None:
    arr = np.asarray(values, dtype=float)
    assert np.all(np.isfinite(arr)), f"{what} holds NaN or inf: {values}"


# ------------------------------------------------------------------------------ URDF
BAD_NUMBERS = (
    "nan", "NaN", "inf", "-inf", "-1", "0", "-0.05", "1e308", "1e400", "-1e400", "1e-320",
    "1e7", "", "abc", "1 2", "0x10", "1_0", "+.5", "5.", "1e", "\u0661",
)  # fmt: skip
JOINT_TYPES = (
    "revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical", "",
    "REVOLUTE",
)  # fmt: skip
_ELEMENT_COUNT = len(list(ET.fromstring(SHIPPED_URDF).iter()))


@st.composite
def urdf_texts(draw: st.DrawFn) -> str | bytes:
    """The shipped URDF with 1-3 mutations: tags removed, duplicated or added, joint types
    changed, numbers replaced by NaN/inf/negative/huge/garbage, names changed; or the text
    damaged at the byte level (truncated, random bytes, non-UTF-8)."""
    root = ET.fromstring(SHIPPED_URDF)
    text_level = draw(st.integers(0, 9)) == 0
    for _ in range(draw(st.integers(1, 3))):
        elements = list(root.iter())
        kind = draw(st.sampled_from(("remove", "dup", "add", "type", "number", "name", "attr")))
        target = elements[draw(st.integers(0, len(elements) - 1))]
        parents = {child: parent for parent in root.iter() for child in parent}
        if kind == "remove" and target in parents:
            parents[target].remove(target)
        elif kind == "dup" and target in parents:
            parents[target].append(ET.fromstring(ET.tostring(target)))
        elif kind == "add":
            tag = draw(st.sampled_from(("link", "joint", "mesh", "origin", "foo", "inertial")))
            extra = ET.SubElement(target, tag)
            if draw(st.booleans()):
                extra.set("name", draw(st.sampled_from(("body", "left_elbow", "x", ""))))
        elif kind == "type":
            joints = root.findall("joint")
            joint = joints[draw(st.integers(0, len(joints) - 1))]
            joint.set("type", draw(st.sampled_from(JOINT_TYPES)))
        elif kind == "number":
            numeric = [(e, k) for e in elements for k in e.attrib if k not in ("name", "link")]
            element, key = numeric[draw(st.integers(0, len(numeric) - 1))]
            words = element.get(key).split()
            if words and draw(st.booleans()):
                words[draw(st.integers(0, len(words) - 1))] = draw(st.sampled_from(BAD_NUMBERS))
                element.set(key, " ".join(words))
            else:
                element.set(key, draw(st.sampled_from(BAD_NUMBERS)))
        elif kind == "name":
            named = [e for e in elements if "name" in e.attrib or "link" in e.attrib]
            element = named[draw(st.integers(0, len(named) - 1))]
            key = "name" if "name" in element.attrib else "link"
            element.set(key, draw(st.sampled_from(("body", "left_fingertip", "", "x y", "é"))))
        elif kind == "attr" and target.attrib:
            key = draw(st.sampled_from(sorted(target.attrib)))
            del target.attrib[key]
    text = ET.tostring(root, encoding="unicode")
    if not text_level:
        return text
    raw = text.encode("utf-8")
    cut = draw(st.integers(0, len(raw)))
    action = draw(st.sampled_from(("truncate", "insert", "replace", "prefix")))
    junk = draw(st.binary(min_size=1, max_size=8))
    if action == "truncate":
        raw = raw[:cut]
    elif action == "insert":
        raw = raw[:cut] + junk + raw[cut:]
    elif action == "replace":
        raw = raw[:cut] + junk + raw[cut + len(junk) :]
    else:
        raw = junk + raw
    return raw if draw(st.booleans()) else raw.decode("utf-8", errors="surrogateescape")


def check_urdf_text(text: str | bytes, folder: Path | None = None) -> str:
    """Load URDF text (and, with `folder`, the same bytes as a file); return the outcome."""
    COUNTS["urdf"] += 1
    outcomes = []
    loaders = [lambda: Robot.from_urdf_string(text)]
    if folder is not None:
        path = folder / "fuzz.urdf"
        data = text if isinstance(text, bytes) else text.encode("utf-8", "surrogateescape")
        path.write_bytes(data)
        loaders.append(lambda: Robot.from_urdf(path))
    for load in loaders:
        try:
            robot = load()
        except Exception as err:
            expect_package_error(err)
            outcomes.append("error")
            continue
        assert_finite([v for item in astuple(robot.params) for v in np.ravel(item)], "params")
        q = np.radians([[0.0, 0.0, 0.0], [20.0, -30.0, 45.0]])
        kin = robot.kinematics(q)
        assert_finite([kin.fingertip, kin.elbow, kin.center_of_mass], "kinematics")
        assert_finite(robot.fingertip_load(q), "fingertip load")
        outcomes.append("robot")
    return "/".join(outcomes)


# ------------------------------------------------------------------------------ gait JSON
_genes = st.one_of(
    st.sampled_from((2**63, -(2**63) - 1, 2**70, 10**20, 3601, -3601, 3600, 181, -500, 1.0)),
    st.integers(-20, 20),
    st.integers(-200, 200),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.text(max_size=3),
    st.lists(st.integers(-5, 5), max_size=2),
)
_json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner),
    max_leaves=8,
)


@st.composite
def gait_documents(draw: st.DrawFn) -> bytes:
    """Gait JSON files: near-valid objects with wrong shapes, floats, out-of-limit angles,
    missing or extra keys and huge arrays; arbitrary JSON; and non-JSON bytes."""
    kind = draw(st.integers(0, 9))
    if kind <= 5:
        genome: list[object] = list(SWIMMING)
        how = draw(st.sampled_from(("gene", "length", "scale", "huge", "keep")))
        if how == "gene":
            for _ in range(draw(st.integers(1, 4))):
                genome[draw(st.integers(0, GENOME_LENGTH - 1))] = draw(_genes)
        elif how == "length":
            genome = draw(st.lists(st.integers(-30, 30), max_size=60))
        elif how == "scale":
            factor = draw(st.sampled_from((-1, 2, 5, 10, 100)))
            genome = [int(g) * factor for g in genome]
        elif how == "huge":
            genome = genome * draw(st.integers(2, 2000))
        doc: dict[str, object] = {"name": "fuzz", "genome": genome, "metadata": {"k": 1}}
        for key in draw(st.lists(st.sampled_from(("name", "genome", "metadata")), max_size=2)):
            doc.pop(key, None)
        if draw(st.integers(0, 4)) == 0:
            doc[draw(st.sampled_from(("name", "metadata", "extra", "genome")))] = draw(_json_values)
        text = json.dumps(doc)
        if draw(st.integers(0, 5)) == 0:
            text = text.replace("1", "1.0", 1)
        return text.encode("utf-8")
    if kind <= 7:
        return json.dumps(draw(_json_values)).encode("utf-8")
    special = (
        b"[" * 100_000,
        b'{"genome": [' + b"9" * 5000 + b"]}",
        b'{"genome": [NaN], "name": "x"}',
        b'{"name": "x", "genome": ' + json.dumps(SWIMMING).encode() + b', "metadata": {"v": NaN}}',
        b"\xff\xfe{}",
        b"",
    )
    return draw(st.sampled_from(special) | st.binary(max_size=64))


def check_gait_document(data: bytes, folder: Path, robot: Robot) -> str:
    COUNTS["gait"] += 1
    path = folder / "fuzz_gait.json"
    path.write_bytes(data)
    outcome = ""
    warnings: list[str] = []  # a file without a robot record loads with a warning

    def resolved() -> Gait:
        return resolve_gait(str(path), robot, warn=warnings.append)

    for load in (lambda: Gait.from_json(path, robot), resolved):
        try:
            gait = load()
        except Exception as err:
            expect_package_error(err)
            outcome += "e"
            continue
        assert gait.genome.shape == (GENOME_LENGTH,)
        gait.check_limits(robot)  # a gait loaded against a robot lies within its limits
        out = folder / "roundtrip.json"
        try:
            gait.to_json(out)
        except Exception as err:
            expect_package_error(err)
        else:
            text = out.read_text()
            assert "NaN" not in text and "Infinity" not in text
            assert Gait.from_json(out, robot) == gait
        outcome += "g"
    return outcome


# ------------------------------------------------------------------------------ soils
_FIELDS = ("key", "name", "n", "k_c_kN", "k_phi_kN", "cohesion_kPa", "friction_angle_deg")
VALID_SOIL = {
    "key": "fuzz_soil",
    "name": "Fuzz soil",
    "n": 0.9,
    "k_c_kN": 20.0,
    "k_phi_kN": 1500.0,
    "cohesion_kPa": 4.0,
    "friction_angle_deg": 28.0,
}
_soil_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from((0, 0.0, -1.0, 3.0, 3, 2.999, 1e-300, 1e300, 10**30, 10**400, 90.0, True)),
    st.text(max_size=6),
    st.integers(-(2**63), 2**63 - 1),
)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    return json.dumps(str(value))


@st.composite
def soil_files(draw: st.DrawFn) -> tuple[str, bytes]:
    """(suffix, bytes) of a soil file: TOML or CSV records with n >= 3, zero or negative
    moduli, non-finite or huge numbers, unknown fields (units such as k_c_MN), missing fields,
    duplicate keys; or garbage."""
    suffix = draw(st.sampled_from((".toml", ".csv", ".toml", ".csv", ".txt")))
    if draw(st.integers(0, 7)) == 0:
        special = (
            b"[[soil]]\n",
            b"a,b\n1",
            b"[[soil]]\nn = " + b"9" * 5000 + b"\n",
            b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n",
            b"key,name\n\x00,\x00\n",
        )
        return suffix, draw(st.binary(max_size=80) | st.sampled_from(special))
    records = []
    for i in range(draw(st.integers(0, 3))):
        record = dict(VALID_SOIL, key=f"fuzz_{i}", name=f"Fuzz {i}")
        for _ in range(draw(st.integers(0, 3))):
            field = draw(st.sampled_from((*_FIELDS, "k_c_MN", "rigid", "source", "colour")))
            if draw(st.integers(0, 3)) == 0:
                record.pop(field, None)
            else:
                record[field] = draw(_soil_values | st.booleans())
        records.append(record)
    if suffix == ".csv":
        header = sorted({k for r in records for k in r}) or list(_FIELDS)
        lines = [",".join(header)]
        for record in records:
            lines.append(",".join(str(record.get(k, "")) for k in header))
        return suffix, ("\n".join(lines) + "\n").encode("utf-8", "surrogateescape")
    chunks = []
    for record in records:
        body = "".join(f"{k} = {_toml_value(v)}\n" for k, v in record.items())
        chunks.append("[[soil]]\n" + body)
    return suffix, "\n".join(chunks).encode("utf-8", "surrogateescape")


def check_soil_file(suffix: str, data: bytes, folder: Path) -> str:
    COUNTS["soils"] += 1
    path = folder / f"fuzz_soils{suffix}"
    path.write_bytes(data)
    try:
        library = load_soils(path)
    except Exception as err:
        expect_package_error(err)
        return "error"
    for soil in library.values():
        assert isinstance(soil, Soil)
        assert_finite([soil.n, soil.k_c, soil.k_phi, soil.cohesion_pa], soil.name)
        assert 0.0 < soil.n < 3.0 and soil.k_c >= 0.0
        assert soil.k_phi > 0.0 or soil.rigid
    try:
        sinkage, _ = sinkage_table([0.0, 1.8], 0.02, 0.025, list(library.values()))
    except Exception as err:
        expect_package_error(err)  # Eq. 1 overflow on an absurdly soft soil is an error
    else:
        assert_finite(sinkage, "sinkage")
    return "soils"


# ------------------------------------------------------------------------------ settings
_KNOWN = [f.name for f in fields(EvaluatorSettings)]
_setting_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(1e-3, 20.0),
    st.integers(-(2**65), 2**65),
    st.booleans(),
    st.none(),
    st.text(max_size=10),
    st.sampled_from(("geometric", "paper", "GEOMETRIC", "closed", "open", "Closed")),
    st.lists(st.integers(), max_size=2),
)
settings_mappings = st.one_of(
    st.dictionaries(st.sampled_from(_KNOWN), _setting_values, max_size=5),
    st.dictionaries(st.sampled_from(_KNOWN) | st.text(max_size=8) | st.integers(), _setting_values),
    _json_values,
)


def check_settings(values: object) -> str:
    COUNTS["settings"] += 1
    try:
        settings = EvaluatorSettings.from_mapping(values)  # type: ignore[arg-type]
    except Exception as err:
        expect_package_error(err)
        return "error"
    words = ("bounce_model", "cycle", "contact")
    numbers = [getattr(settings, name) for name in _KNOWN if name not in words]
    assert all(isinstance(v, float) for v in numbers)
    assert_finite(numbers, "settings")
    return "settings"


# ------------------------------------------------------------------------------ run config
_CONFIG_KEYS = (
    "objective",
    "soils",
    "population",
    "generations",
    "seed",
    "max_evaluations",
    "stall_generations",
    "checkpoint_every",
    "cull",
    "cull_swept",
)
_GA_KEYS = [f.name for f in fields(GASettings)]
_config_values = st.one_of(
    st.integers(-(2**65), 2**65),
    st.integers(0, 200),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(("disc+distance", "pareto", "robust", "exact", "none", "paper", "uniform")),
)


def _toml_item(value: object) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_toml_item(v) for v in value) + "]"
    return _toml_value(value)


@st.composite
def config_files(draw: st.DrawFn) -> bytes:
    """An `evolve --config` TOML file: known and unknown keys with hostile values, the [ga],
    [evaluator] and [weights] tables, soil lists, truncated text or raw bytes."""
    kind = draw(st.integers(0, 9))
    if kind == 0:
        return draw(st.binary(max_size=300))
    lines = []
    keys = st.sampled_from(_CONFIG_KEYS) | st.text("abcdefgh_", min_size=1, max_size=8)
    for key in draw(st.lists(keys, max_size=6, unique=True)):
        value = draw(
            _config_values | st.lists(st.sampled_from(("snow_sweden", "dry_sand_lll", "mud")))
        )
        lines.append(f"{key} = {_toml_item(value)}")
    for table, known in (("ga", _GA_KEYS), ("evaluator", _KNOWN), ("weights", OBJECTIVE_KEYS)):
        if draw(st.booleans()):
            lines.append(f"[{table}]")
            names = st.sampled_from(list(known)) | st.text("xyz_", min_size=1, max_size=5)
            for key in draw(st.lists(names, max_size=4, unique=True)):
                lines.append(f"{key} = {_toml_item(draw(_config_values))}")
    text = "\n".join(lines)
    if kind == 1:
        text = text[: draw(st.integers(0, len(text)))]
    return text.encode("utf-8", "surrogatepass")


def check_config_file(data: bytes, folder: Path) -> str:
    """`resolve_config` on the file: a `RunConfig` with sane values, or a package error."""
    COUNTS["config"] += 1
    path = folder / "config.toml"
    path.write_bytes(data)
    try:
        config = resolve_config(path)
    except Exception as err:
        expect_package_error(err)
        return "error"
    assert config.objective in EVOLVE_OBJECTIVES
    assert config.generations >= 0 and config.ga.population >= 4
    assert_finite([v for v in astuple(config.evaluator) if isinstance(v, float)], "evaluator")
    assert_finite(list(config.weights.values()), "weights")
    return "config"


# ------------------------------------------------------------------------------ evaluation
@st.composite
def evaluation_inputs(draw: st.DrawFn) -> tuple[object, dict[str, object]]:
    """Genome batches (valid, out of limits, wrong shape or dtype, huge genes) with settings
    (slow joints, fast sensors) for `Evaluator.evaluate`; results must be finite."""
    pop = draw(st.integers(0, 3))
    base = np.array([SWIMMING] * max(pop, 1), dtype=np.int64)[:pop]
    kind = draw(st.sampled_from(("noise", "shape", "dtype", "huge", "limits")))
    genomes: object = base
    if kind == "noise" and pop:
        noise = draw(st.lists(st.integers(-40, 40), min_size=GENOME_LENGTH, max_size=27))
        genomes = base + np.array(noise)
    elif kind == "shape":
        shape = draw(st.sampled_from(((26,), (2, 28), (1, 3, 9), (0,), (27, 1))))
        genomes = np.zeros(shape, dtype=np.int64)
    elif kind == "dtype":
        genomes = draw(
            st.sampled_from(
                (
                    base.astype(float) + 0.5,
                    base.astype(float),
                    base.astype(bool),
                    base.astype(str),
                    [SWIMMING, SWIMMING[:3]],
                    np.full(27, np.nan),
                    base.astype(np.uint8),
                )
            )
        )
    elif kind == "huge" and pop:
        genomes = base.copy()
        genomes[0, draw(st.integers(0, 26))] = draw(st.sampled_from((3601, -(2**62), 2**62)))
    elif kind == "limits" and pop:
        genomes = base * draw(st.sampled_from((3, 10, -7)))
    settings = {
        "joint_speed_rad_s": draw(st.sampled_from((1.0, 0.5, 2.0, 10.0, 1e-3, 1e-9))),
        "sample_rate_hz": draw(st.sampled_from((50.0, 10.0, 1000.0, 10000.0, 1e-3))),
        "bounce_model": draw(st.sampled_from(("geometric", "paper"))),
    }
    return genomes, settings


def check_evaluation(genomes: object, settings: dict[str, object], robot: Robot, soils) -> str:
    COUNTS["evaluate"] += 1
    try:
        evaluator = Evaluator(robot, soils, EvaluatorSettings.from_mapping(settings))
        evaluation = evaluator.evaluate(genomes)
    except Exception as err:
        expect_package_error(err)
        return "error"
    for key, value in evaluation.objectives.items():
        assert value.shape == (len(evaluation.genomes),)
        assert_finite(value, key)
    return "evaluation"


# ------------------------------------------------------------------------------ CLI
class CliFiles:
    """Files that CLI arguments point at, written once into a folder."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        good_gait = folder / "good_gait.json"
        Gait.preset("probe").to_json(good_gait)
        (folder / "bad_gait.json").write_bytes(b'{"genome": [1, 2.5]}')
        (folder / "binary.bin").write_bytes(b"\xff\xfe\x00\x01")
        (folder / "good_soils.toml").write_text(
            "[[soil]]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in VALID_SOIL.items())
        )
        (folder / "bad_soils.toml").write_text("[[soil]]\nkey = 'x'\nn = 4\n")
        (folder / "bad_soils.csv").write_text("key,name,n\nx,X,nan\n")
        (folder / "bad.urdf").write_text(SHIPPED_URDF.replace('type="revolute"', 'type="x"'))
        (folder / "xxe.urdf").write_text(
            '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/hostname">]>'
            '<robot name="&x;"/>'
        )
        (folder / "good.urdf").write_text(SHIPPED_URDF)
        self.paths = sorted(str(p) for p in folder.iterdir()) + [
            str(folder / "missing.json"),
            str(folder),
            "",
            "-",
        ]


@st.composite
def cli_argvs(draw: st.DrawFn, files: CliFiles) -> list[str]:
    """Argument lists for `gaitbounce robot | soils | evaluate` (and typos)."""
    path = st.sampled_from(files.paths)
    word = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=8)
    command = draw(st.sampled_from(("robot", "soils", "evaluate", "evaluate", "evolvee", "")))
    argv = [command] if command else []
    if command == "evaluate":
        argv.append(draw(st.sampled_from(("swimming", "probe", "walk")) | path))
    for _ in range(draw(st.integers(0, 3))):
        option = draw(
            st.sampled_from(
                ("--urdf", "--soils", "--file", "--allow-outside-meshes", "--help", "-x", "word")
            )
        )
        if option == "--urdf":
            argv += [option, draw(path)]
        elif option == "--soils":
            keys = st.sampled_from(("snow_us", "dry_sand_lll", "lete_sand", "nope", ",", ""))
            argv += [option, ",".join(draw(st.lists(keys, max_size=3)))]
        elif option == "--file":
            argv += [option, draw(path)]
        elif option == "word":
            argv.append(draw(word))
        else:
            argv.append(option)
    return argv


def check_cli(argv: list[str]) -> int:
    COUNTS["cli"] += 1
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 1
    stderr = err.getvalue()
    assert code in (0, 1, 2), (argv, code, stderr)
    assert "Traceback" not in stderr, (argv, stderr)
    if code == 1:
        assert stderr.strip().splitlines()[-1].startswith("error: "), (argv, stderr)
    if code == 0:
        assert "nan" not in out.getvalue().lower().split(), (argv, out.getvalue())
    return code


@contextlib.contextmanager
def scratch_folder():
    """A temporary folder for fuzz files (hypothesis cannot use pytest's tmp_path)."""
    with tempfile.TemporaryDirectory(prefix="gaitbounce-fuzz-") as name:
        old = os.getcwd()
        try:
            yield Path(name)
        finally:
            os.chdir(old)
