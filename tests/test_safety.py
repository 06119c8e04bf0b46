"""Safe loading and resource bounds (issue 9): XML entities, mesh paths, pickle, limits.

The regression cases at the end are what the fuzzers found: the `*_CRASHES`, gait, soil and
settings cases ended in a traceback (UnicodeEncodeError, Pinocchio's ValueError, json's and
tomllib's ValueError, RecursionError, OverflowError, TypeError) before issue 9; now each is a
package error with a message.
"""

from __future__ import annotations

import ast
import json
import math
import os
import resource
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from gaitbounce import cli, limits
from gaitbounce.errors import ConfigError, GaitError, RobotModelError, SoilError
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import GENOME_LENGTH, Gait, validate_genomes
from gaitbounce.model.robot import Robot, default_urdf_path
from gaitbounce.model.soils import Soil, default_soils, load_soils

ROOT = Path(__file__).resolve().parents[1]
XML = ROOT / "tests" / "data" / "xml"
SHIPPED = default_urdf_path().read_text(encoding="utf-8")
SHOULDER_VISUAL = '<geometry><cylinder radius="0.008" length="0.016"/></geometry>'
STL = """solid t
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.01 0 0
vertex 0 0.01 0
endloop
endfacet
endsolid t
"""


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@pytest.fixture(scope="module")
def soils():
    return default_soils()


@pytest.fixture
def no_pinocchio(monkeypatch):
    """Fail if the text reaches Pinocchio: the checks must refuse it first."""

    def refuse(*_args, **_kwargs):
        raise AssertionError("Pinocchio saw text that the URDF checks should have refused")

    monkeypatch.setattr(pin, "buildModelFromXML", refuse)


# ------------------------------------------------------------------------------ XML entities
@pytest.mark.parametrize(
    "name", ["xxe_local_file.urdf", "xxe_parameter_entity.urdf", "billion_laughs.urdf"]
)
def test_a_urdf_with_entities_is_refused_quickly_without_expanding_them(name, no_pinocchio):
    rss = peak_rss_mb()
    start = time.perf_counter()
    with pytest.raises(RobotModelError, match=r"DTD \(<!DOCTYPE \.\.\.>\) or entity") as info:
        Robot.from_urdf(XML / name)
    assert time.perf_counter() - start < 1.0
    assert peak_rss_mb() - rss < 50.0  # 10^9 laughs would be ~3 GB
    assert "root:" not in str(info.value)  # nothing of /etc/passwd leaks into the message


def test_an_external_entity_never_reads_the_local_file(tmp_path, no_pinocchio):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-42")
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(
        f'<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY s SYSTEM "{secret.as_uri()}">]>'
        '<robot name="r"><link name="body">&s;</link></robot>'
    )
    before = os.stat(secret).st_atime_ns
    with pytest.raises(RobotModelError) as info:
        Robot.from_urdf(urdf)
    assert "TOP-SECRET" not in str(info.value)
    assert os.stat(secret).st_atime_ns == before  # not even opened


def test_an_srdf_with_a_dtd_is_refused(tmp_path):
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(SHIPPED)
    (tmp_path / "robot.srdf").write_text((XML / "billion_laughs.urdf").read_text())
    with pytest.raises(RobotModelError, match="SRDF.*DTD"):
        Robot.from_urdf(urdf)


def test_the_cli_reports_an_entity_bomb_in_one_line(capsys):
    code = cli.main(["robot", "--urdf", str(XML / "billion_laughs.urdf")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith("error: ") and "DTD" in err and len(err.splitlines()) == 1


# ------------------------------------------------------------------------------ meshes
def with_mesh(filename: str) -> str:
    return SHIPPED.replace(SHOULDER_VISUAL, f'<geometry><mesh filename="{filename}"/></geometry>')


@pytest.fixture
def tree(tmp_path):
    """robot/ holds the URDF and meshes/; outside.stl lies next to robot/, not in it."""
    folder = tmp_path / "robot"
    (folder / "meshes").mkdir(parents=True)
    (folder / "pkg" / "meshes").mkdir(parents=True)
    (folder / "meshes" / "tri.stl").write_text(STL)
    (folder / "pkg" / "meshes" / "tri.stl").write_text(STL)
    (tmp_path / "outside.stl").write_text(STL)
    (folder / "meshes" / "link.stl").symlink_to(tmp_path / "outside.stl")
    return folder


def write_urdf(folder: Path, filename: str) -> Path:
    path = folder / "robot.urdf"
    path.write_text(with_mesh(filename))
    return path


@pytest.mark.parametrize("filename", ["meshes/tri.stl", "package://pkg/meshes/tri.stl"])
def test_a_mesh_inside_the_urdf_folder_loads(tree, filename):
    robot = Robot.from_urdf(write_urdf(tree, filename))
    paths = [obj.meshPath for obj in robot.visual_model.geometryObjects]
    assert str(tree.resolve() / filename.replace("package://", "")) in paths


@pytest.mark.parametrize(
    "filename",
    [
        "../outside.stl",
        "meshes/../../outside.stl",
        "meshes/link.stl",  # a symlink inside that points outside
        "package://../outside.stl",
        "{outside}",  # absolute
        "file://{outside}",
        "meshes/missing.stl",  # Pinocchio would go on to search ROS_PACKAGE_PATH
    ],
)
def test_a_mesh_outside_the_urdf_folder_is_refused(tree, filename, no_pinocchio):
    outside = tree.parent / "outside.stl"
    urdf = write_urdf(tree, filename.format(outside=outside))
    with pytest.raises(RobotModelError, match="allow-outside-meshes"):
        Robot.from_urdf(urdf)


def test_allow_outside_meshes_loads_an_absolute_mesh_elsewhere(tree):
    outside = tree.parent / "outside.stl"
    robot = Robot.from_urdf(write_urdf(tree, str(outside)), allow_outside_meshes=True)
    assert str(outside) in [obj.meshPath for obj in robot.visual_model.geometryObjects]


def test_a_urdf_string_with_a_mesh_needs_a_folder_or_permission(tree):
    text = with_mesh("meshes/tri.stl")
    with pytest.raises(RobotModelError, match="no folder"):
        Robot.from_urdf_string(text)
    robot = Robot.from_urdf_string(text, base_dir=tree)
    assert robot.params.total_mass_kg == pytest.approx(Robot.default().params.total_mass_kg)


def test_the_cli_flag_allow_outside_meshes(tree, capsys):
    urdf = write_urdf(tree, str(tree.parent / "outside.stl"))
    assert cli.main(["robot", "--urdf", str(urdf)]) == 1
    assert "outside the URDF's folder" in capsys.readouterr().err
    assert cli.main(["robot", "--urdf", str(urdf), "--allow-outside-meshes"]) == 0
    assert "total mass" in capsys.readouterr().out


# ------------------------------------------------------------------------------ pickle
def test_no_module_unpickles_and_every_numpy_load_forbids_pickle():
    offenders = []
    for path in sorted((ROOT / "src" / "gaitbounce").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if any(n.split(".")[0] in ("pickle", "cPickle", "dill", "joblib") for n in names):
                    offenders.append(f"{path.name}:{node.lineno} imports pickle")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                if node.func.attr == "load" and getattr(node.func.value, "id", "") in (
                    "np",
                    "numpy",
                ):
                    keywords = {k.arg: k.value for k in node.keywords}
                    flag = keywords.get("allow_pickle")
                    if not (isinstance(flag, ast.Constant) and flag.value is False):
                        offenders.append(f"{path.name}:{node.lineno} np.load without pickle off")
    assert offenders == []


# ------------------------------------------------------------------------------ limits
@pytest.mark.parametrize(
    "load",
    [
        lambda p: Robot.from_urdf(p),
        lambda p: Gait.from_json(p),
        lambda p: load_soils(p),
    ],
    ids=["urdf", "gait", "soils"],
)
def test_files_beyond_the_size_limit_are_refused_unread(tmp_path, load):
    path = tmp_path / "big.toml"
    with open(path, "wb") as handle:  # sparse: 10 MiB + 1 byte of size, no disk used
        handle.truncate(limits.MAX_FILE_BYTES + 1)
    with pytest.raises(ConfigError, match="MAX_FILE_BYTES"):
        load(path)


@pytest.mark.parametrize("special", ["/dev/zero", "fifo"])
def test_devices_and_fifos_are_not_read(tmp_path, special):
    if special == "fifo":
        special = tmp_path / "pipe.json"
        os.mkfifo(special)
    with pytest.raises(GaitError, match="not a regular file"):
        Gait.from_json(special)  # /dev/zero never ends; an unopened FIFO would block


def test_a_urdf_string_beyond_the_size_limit_is_refused(no_pinocchio):
    text = SHIPPED.replace("</robot>", "<!--" + "x" * limits.MAX_FILE_BYTES + "--></robot>")
    with pytest.raises(ConfigError, match="MAX_FILE_BYTES"):
        Robot.from_urdf_string(text)


def test_urdf_numbers_are_bounded():
    effort = 'effort="1.0"'
    assert Robot.from_urdf_string(SHIPPED.replace(effort, 'effort="1000000"'))
    with pytest.raises(RobotModelError, match="MAX_URDF_NUMBER"):
        Robot.from_urdf_string(SHIPPED.replace(effort, 'effort="1000001"', 1))


def test_the_population_limit_is_checked_before_any_work(robot, soils):
    genomes = np.zeros((limits.MAX_POPULATION + 1, GENOME_LENGTH), dtype=np.int64)
    start = time.perf_counter()
    with pytest.raises(ConfigError, match="MAX_POPULATION"):
        Evaluator(robot, soils).evaluate(genomes)
    assert time.perf_counter() - start < 2.0


def one_delta_genome(delta_deg: int) -> np.ndarray:
    """Start (0, 0, 0) deg and one delta on the shoulder pitch: a cycle of one segment."""
    genome = np.zeros(GENOME_LENGTH, dtype=np.int64)
    genome[4] = delta_deg
    return genome


@pytest.mark.parametrize(("cycle", "delta_deg"), [("open", 30), ("closed", 15)])
def test_samples_per_gait_are_limited_exactly_at_the_documented_count(
    robot, soils, cycle, delta_deg
):
    # 30 deg of motion (open: one 30 deg segment; closed: 15 deg there and 15 deg back) at
    # omega and f = 10 kHz: T f + 1 samples; omega picks T f = 99,998 and 100,000.
    rate = 10000.0
    ok_speed = math.radians(30) * rate / 99_998
    bad_speed = math.radians(30) * rate / 100_000
    settings = EvaluatorSettings(joint_speed_rad_s=ok_speed, sample_rate_hz=rate, cycle=cycle)
    evaluation = Evaluator(robot, soils, settings).evaluate(one_delta_genome(delta_deg), True)
    assert 99_998 <= evaluation.trajectory.lengths[0] <= 99_999
    settings = EvaluatorSettings(joint_speed_rad_s=bad_speed, sample_rate_hz=rate, cycle=cycle)
    with pytest.raises(ConfigError, match="MAX_SAMPLES_PER_GAIT"):
        Evaluator(robot, soils, settings).evaluate(one_delta_genome(delta_deg))


@pytest.mark.parametrize(
    ("population", "limit"),
    [(1001, "MAX_BATCH_SAMPLES"), (800, "MAX_SOIL_BATCH_SAMPLES")],
)
def test_batch_sample_limits_refuse_before_allocating(robot, soils, population, limit):
    # 15 deg there and back (a closed cycle of 30 deg) at 10 kHz -> 50,001 samples per gait.
    rate = 10000.0
    speed = math.radians(30) * rate / 50_000
    settings = EvaluatorSettings(joint_speed_rad_s=speed, sample_rate_hz=rate)
    genomes = np.tile(one_delta_genome(15), (population, 1))
    rss = peak_rss_mb()
    with pytest.raises(ConfigError, match=limit):
        Evaluator(robot, soils, settings).evaluate(genomes, keep_intermediates=True)
    assert peak_rss_mb() - rss < 100.0  # the padded arrays would take several GB


def test_batch_limits_apply_only_to_the_padded_arrays_of_the_intermediates(robot, soils):
    # One gait of 41,889 samples (8 x 30 deg out and back at 5 kHz) and 799 motionless ones:
    # 6 soils x 800 x 41,889 padded samples exceed MAX_SOIL_BATCH_SAMPLES, but without the
    # intermediates nothing of that size is allocated (the loop works gait by gait), so a GA's
    # batch is evaluated, each gait as when alone.
    long_gait = np.zeros(27, dtype=np.int64)
    long_gait[:3] = (0, -130, -80)
    long_gait[3:] = np.tile([30, 30, 30], 8)
    genomes = np.zeros((800, 27), dtype=np.int64)
    genomes[:, :3] = (45, 0, 60)
    genomes[400] = long_gait
    evaluator = Evaluator(robot, soils, EvaluatorSettings(sample_rate_hz=5000.0))
    assert evaluator.evaluate_gait(Gait(long_gait)).trajectory.lengths[0] == 41_889
    assert 6 * 800 * 41_889 > limits.MAX_SOIL_BATCH_SAMPLES
    batch = evaluator.evaluate(genomes)
    alone = evaluator.evaluate(long_gait)
    assert batch.row(400) == alone.row(0)
    assert alone.row(0)["energy"] > 0 and batch.row(0)["energy"] == 0.0
    with pytest.raises(ConfigError, match="MAX_SOIL_BATCH_SAMPLES"):
        evaluator.evaluate(genomes, keep_intermediates=True)


def test_the_spectra_of_a_batch_are_bounded_before_allocating(robot):
    # (T, P, 128) spectra are allocated for every batch: 16 soils x 100,000 gaits x 128 bins.
    base = default_soils()[1]
    many = [
        Soil(f"s{i}", base.n, base.k_c * (1 + i), base.k_phi, base.cohesion_pa, 0.1, "test")
        for i in range(16)
    ]
    genomes = np.zeros((limits.MAX_POPULATION, 27), dtype=np.int64)
    genomes[:, :3] = (45, 0, 60)
    rss = peak_rss_mb()
    with pytest.raises(ConfigError, match=r"spectra .*MAX_SOIL_BATCH_SAMPLES"):
        Evaluator(robot, many).evaluate(genomes)
    assert peak_rss_mb() - rss < 500.0  # the spectra would take 1.6 GB


def test_the_soil_count_is_limited(robot, tmp_path):
    base = default_soils()[0]
    many = [
        Soil(f"s{i}", base.n, base.k_c, base.k_phi, base.cohesion_pa, 0.1, "test")
        for i in range(limits.MAX_SOILS + 1)
    ]
    with pytest.raises(ConfigError, match="MAX_SOILS"):
        Evaluator(robot, many)
    assert len(Evaluator(robot, many[: limits.MAX_SOILS]).soils) == limits.MAX_SOILS
    rows = [f"s{i},Soil {i},0.9,20,1500,4,28" for i in range(limits.MAX_SOILS + 1)]
    path = tmp_path / "many.csv"
    path.write_text(
        "key,name,n,k_c_kN,k_phi_kN,cohesion_kPa,friction_angle_deg\n" + "\n".join(rows)
    )
    with pytest.raises(ConfigError, match="MAX_SOILS"):
        load_soils(path)


def test_genes_are_bounded():
    genome = np.zeros(GENOME_LENGTH, dtype=np.int64)
    genome[5] = limits.MAX_GENE_ABS_DEG
    assert validate_genomes(genome)[0, 5] == limits.MAX_GENE_ABS_DEG
    genome[5] = -limits.MAX_GENE_ABS_DEG - 1
    with pytest.raises(GaitError, match="MAX_GENE_ABS_DEG"):
        validate_genomes(genome)
    with pytest.raises(GaitError, match="MAX_GENE_ABS_DEG"):
        Gait.from_dict({"genome": [3601] + [0] * 26})


# ------------------------------------------------------------------------------ regressions
def _urdf(old: str, new: str) -> str:
    assert old in SHIPPED
    return SHIPPED.replace(old, new, 1)


URDF_CRASHES = {
    "lone surrogate": (SHIPPED.replace("terminatorbot", "\udc80", 1), "Unicode"),
    "joint named like a frame": (  # Pinocchio: "Several frames match the filter"
        _urdf('<joint name="left_fingertip_frame"', '<joint name="left_fingertip"'),
        "names both a link and a joint",
    ),
}
URDF_REFUSED = {  # before issue 9: NaN warnings and a misleading message, or accepted
    "zero axis": (_urdf('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), "axis must not be zero"),
    "underscore number": (_urdf('<mass value="0.55"/>', '<mass value="0_55"/>'), "not finite"),
    "floating fixed joint": (
        _urdf(
            '<joint name="left_fingertip_mount" type="fixed">',
            '<joint name="left_fingertip_mount" type="floating">',
        ),
        "only the six arm joints may move",
    ),
    "negative box": (
        _urdf(SHOULDER_VISUAL, '<geometry><box size="1 -1 1"/></geometry>'),
        "sizes must be > 0",
    ),
    "empty geometry": (_urdf(SHOULDER_VISUAL, "<geometry></geometry>"), "exactly one of"),
    "non-UTF-8 bytes": (
        SHIPPED.encode().replace(b"terminatorbot", b"\xff\xfe", 1),
        "not valid UTF-8",
    ),
    "duplicate link": (_urdf('<link name="left_elbow"/>', '<link name="body"/>'), "twice"),
    "joint without child": (_urdf('<child link="left_elbow"/>', ""), "exactly one <child"),
    "three numbers for one": (
        _urdf('<mass value="0.55"/>', '<mass value="0.55 1 2"/>'),
        "expected 1 number",
    ),
    "cycle": (
        _urdf(
            '<parent link="left_forearm"/>\n    <child link="left_elbow"/>',
            '<parent link="left_elbow"/>\n    <child link="left_elbow"/>',
        ),
        "child of two joints|cycle",
    ),
}


@pytest.mark.parametrize(
    ("text", "message"),
    [*URDF_CRASHES.values(), *URDF_REFUSED.values()],
    ids=[*URDF_CRASHES, *URDF_REFUSED],
)
def test_malformed_urdfs_are_refused_before_pinocchio_sees_them(text, message, no_pinocchio):
    with pytest.raises(RobotModelError, match=message):
        Robot.from_urdf_string(text)


def test_an_srdf_that_is_not_utf8_is_a_robot_error(tmp_path):
    (tmp_path / "r.urdf").write_text(SHIPPED)
    (tmp_path / "r.srdf").write_bytes(b"<robot name='\xff'/>")
    with pytest.raises(RobotModelError, match="UTF-8"):
        Robot.from_urdf(tmp_path / "r.urdf")


GAIT_REGRESSIONS = {
    "5000-digit integer": b'{"genome": [' + b"9" * 5000 + b"]}",
    "deep nesting": b"[" * 100_000,
    "NaN gene": b'{"genome": [NaN]}',
    "NaN in metadata": b'{"genome": '
    + json.dumps([0] * 27).encode()
    + b', "metadata": {"x": NaN}}',
    "int64 overflow": json.dumps({"genome": [2**63] + [0] * 26}).encode(),
}


@pytest.mark.parametrize("data", GAIT_REGRESSIONS.values(), ids=GAIT_REGRESSIONS.keys())
def test_gait_files_that_once_crashed_are_gait_errors(tmp_path, data):
    path = tmp_path / "g.json"
    path.write_bytes(data)
    with pytest.raises(GaitError):
        Gait.from_json(path)


def test_a_gait_with_nan_metadata_writes_no_file(tmp_path):
    gait = Gait(np.zeros(GENOME_LENGTH, dtype=np.int64), metadata={"score": float("nan")})
    with pytest.raises(GaitError, match="JSON"):
        gait.to_json(tmp_path / "g.json")
    assert list(tmp_path.iterdir()) == []


SOIL_REGRESSIONS = {
    "5000-digit integer": "[[soil]]\nkey = 'a'\nname = 'A'\nn = " + "9" * 5000 + "\n",
    "integer too large for a float": "[[soil]]\nkey = 'a'\nname = 'A'\nn = 0.9\nk_c_kN = "
    + str(10**400)
    + "\nk_phi_kN = 1\ncohesion_kPa = 1\nfriction_angle_deg = 1\n",
}


@pytest.mark.parametrize("text", SOIL_REGRESSIONS.values(), ids=SOIL_REGRESSIONS.keys())
def test_soil_files_that_once_crashed_are_soil_errors(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(SoilError):
        load_soils(path)


def test_a_soil_with_a_huge_integer_modulus_is_a_soil_error():
    with pytest.raises(SoilError, match="finite"):
        Soil("x", 0.9, 10**400, 1.0, 0.0, 0.0, "test")


def test_settings_with_non_string_keys_are_a_config_error():
    with pytest.raises(ConfigError, match="unknown evaluator setting"):
        EvaluatorSettings.from_mapping({1: 2, "x": 3})


def test_an_empty_population_is_a_gait_error(robot, soils):
    with pytest.raises(GaitError, match="empty"):
        Evaluator(robot, soils).evaluate(np.zeros((0, GENOME_LENGTH), dtype=np.int64))


def test_a_crawling_joint_speed_is_a_limit_error_not_a_memory_error(robot, soils):
    settings = EvaluatorSettings(joint_speed_rad_s=1e-9)
    with pytest.raises(ConfigError, match="MAX_SAMPLES_PER_GAIT"):
        Evaluator(robot, soils, settings).evaluate(Gait.preset("swimming").genome)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("objective = []", "objective must be one of"),  # was TypeError: unhashable list
        ("ga = 1", r"\[ga\] must be a table"),  # was TypeError: int is not iterable
        ("evaluator = 'fast'", r"\[evaluator\] must be a table"),
        ("weights = [1, 2]", r"\[weights\] must be a table"),
    ],
)
def test_evolve_config_values_of_the_wrong_type_raise_config_errors(tmp_path, text, message):
    from gaitbounce.evolution.config import resolve_config

    path = tmp_path / "config.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        resolve_config(path)
