"""Gait files record their robot (URDF name and SHA-256); another robot's gait is refused."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from gaitbounce.cli import main
from gaitbounce.errors import GaitError
from gaitbounce.model.gait import Gait, check_robot, resolve_gait
from gaitbounce.model.robot import Robot, robot_identity

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_SHA = hashlib.sha256((ROOT / "urdf" / "terminatorbot.urdf").read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def long_forearm(urdf_maker, tmp_path_factory) -> Path:
    """A 90 mm forearm robot named `long_forearm_bot` (the shipped one is `terminatorbot`)."""
    dims = dict(urdf_maker.DIMENSIONS)
    dims["forearm_length"] = 0.090
    text = urdf_maker.urdf_text(dims).replace('name="terminatorbot"', 'name="long_forearm_bot"')
    path = tmp_path_factory.mktemp("robot") / "long_forearm.urdf"
    path.write_text(text)
    path.with_suffix(".srdf").write_text(urdf_maker.srdf_text())
    return path


@pytest.fixture(scope="module")
def run(long_forearm, tmp_path_factory) -> Path:
    """A tiny evolve run on the long-forearm robot."""
    out = tmp_path_factory.mktemp("run") / "run"
    argv = ["evolve", "--out", str(out), "--urdf", str(long_forearm), "--seed", "1"]
    argv += ["--population", "8", "--generations", "1", "--no-progress", "--no-figures"]
    assert main(argv) == 0
    return out


def test_a_run_records_its_robot_in_best_gait_json_and_pareto(run, long_forearm):
    data = json.loads((run / "best_gait.json").read_text())
    assert list(data) == ["name", "genome", "robot", "metadata"]
    sha = hashlib.sha256(long_forearm.read_bytes()).hexdigest()
    assert data["robot"] == {
        "name": "long_forearm_bot",
        "urdf": str(long_forearm),
        "urdf_sha256": sha,
    }
    assert json.loads((run / "config.json").read_text())["urdf_sha256"] == sha
    assert Gait.from_json(run / "best_gait.json").robot == data["robot"]


def test_a_preset_records_the_robot_it_was_designed_for(robot, long_forearm):
    assert dict(Gait.preset("swimming", robot).robot) == {
        "name": "terminatorbot",
        "urdf": None,
        "urdf_sha256": SHIPPED_SHA,
    }
    other = Robot.from_urdf(long_forearm)
    assert Gait.preset("probe", other).robot["urdf_sha256"] != SHIPPED_SHA


def test_the_robot_record_round_trips_and_enters_equality(robot, tmp_path):
    gait = Gait.preset("probe", robot)
    gait.to_json(tmp_path / "g.json")
    back = Gait.from_json(tmp_path / "g.json")
    assert back == gait and dict(back.robot) == robot_identity(robot)
    bare = Gait(gait.genome, name=gait.name, metadata=gait.metadata)
    assert bare != gait and "robot" not in bare.to_dict()


@pytest.mark.parametrize(
    ("record", "message"),
    [
        ({"name": "x", "urdf": None, "urdf_sha256": "ab" * 31}, "64 lowercase hex"),
        ({"name": "x", "urdf": None, "urdf_sha256": "AB" * 32}, "64 lowercase hex"),
        ({"name": 3, "urdf": None, "urdf_sha256": "ab" * 32}, "robot.name must be a string"),
        ({"name": "x", "urdf": 1, "urdf_sha256": "ab" * 32}, "robot.urdf must be a path"),
        (
            {"name": "x", "urdf_sha256": "ab" * 32, "mass": 1},
            "robot: unknown key 'mass'; allowed: name, urdf, urdf_sha256",
        ),
        (["x"], "robot must be an object"),
    ],
)
def test_a_malformed_robot_record_is_refused(tmp_path, record, message):
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"genome": [0] * 27, "robot": record}))
    with pytest.raises(GaitError, match=message):
        Gait.from_json(path)


def test_check_robot_accepts_the_same_urdf_refuses_another_and_warns_without_a_record(
    robot, long_forearm
):
    other = Robot.from_urdf(long_forearm)
    gait = Gait.preset("probe", other)
    assert check_robot(gait, other, "g.json") is None
    assert check_robot(gait, Robot.from_urdf(long_forearm), "g.json") is None  # same bytes
    with pytest.raises(GaitError) as err:
        check_robot(gait, robot, "g.json")
    text = str(err.value)
    assert text.startswith(f"g.json was made for robot 'long_forearm_bot' ({long_forearm}, SHA-256")
    assert f"not for 'terminatorbot' (the shipped URDF, SHA-256 {SHIPPED_SHA[:12]}...)" in text
    assert text.endswith("pass its URDF with --urdf, or --allow-other-robot to use it anyway")
    allowed = check_robot(gait, robot, "g.json", allow_other_robot=True)
    assert allowed is not None and allowed.endswith("used anyway (--allow-other-robot)")
    old = Gait(gait.genome, name="old")
    assert "records no robot" in check_robot(old, robot, "old.json")
    assert "cannot be checked" in check_robot(old, robot, "old.json")


def test_resolve_gait_refuses_another_robots_gait_before_its_joint_limits(robot, tmp_path):
    """A gait beyond the shipped limits but made for another robot names the robot, not a joint."""
    record = {"name": "big_bot", "urdf": "big.urdf", "urdf_sha256": "0" * 64}
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"genome": [0, 0, 170] + [0] * 24, "robot": record}))
    with pytest.raises(GaitError, match="made for robot 'big_bot' \\(big.urdf"):
        resolve_gait(path, robot)
    warnings: list[str] = []
    with pytest.raises(GaitError, match="elbow_flex = 170 deg is beyond"):
        resolve_gait(path, robot, allow_other_robot=True, warn=warnings.append)
    assert len(warnings) == 1 and "big_bot" in warnings[0]


def _cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gaitbounce", *argv], capture_output=True, text=True, timeout=120
    )


def test_cli_evaluate_refuses_another_robots_gait_and_allows_it_with_a_warning(
    run, long_forearm, tmp_path
):
    best = run / "best_gait.json"
    recorded = json.loads(best.read_text())["metadata"]["objectives"]["discriminability_rad2"]
    done = _cli("evaluate", str(best))
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.count("\n") == 1
    assert done.stderr.startswith(f"error: {best} was made for robot 'long_forearm_bot'")
    assert "not for 'terminatorbot' (the shipped URDF" in done.stderr
    done = _cli("evaluate", str(best), "--urdf", str(long_forearm))
    assert done.returncode == 0 and done.stderr == ""
    assert f"discriminability (Eq. 5)  {recorded:.4e} rad^2" in done.stdout
    done = _cli("evaluate", str(best), "--allow-other-robot")
    assert done.returncode == 0
    assert done.stderr.startswith(f"warning: {best} was made for robot 'long_forearm_bot'")
    assert f"{recorded:.4e}" not in done.stdout  # another robot scores the genome differently
    old = tmp_path / "old.json"
    data = json.loads(best.read_text())
    del data["robot"]
    old.write_text(json.dumps(data))
    done = _cli("evaluate", str(old), "--urdf", str(long_forearm))
    assert done.returncode == 0
    assert done.stderr.startswith(f"warning: {old} records no robot")
    assert f"{recorded:.4e}" in done.stdout


@pytest.mark.parametrize(
    "argv",
    [
        ["check", "{gait}"],
        ["plot", "{gait}", "--out", "{tmp}/plots"],
        ["view", "{gait}", "--html", "{tmp}/v.html"],
        ["view", "swimming", "--compare", "{gait}", "--html", "{tmp}/v.html"],
        ["simulate", "{gait}", "--out", "{tmp}/sim", "--no-progress"],
        ["classify", "{gait}"],
        ["classify-study", "--out", "{tmp}/study", "--gaits", "{gait}"],
    ],
)
def test_every_command_that_reads_a_gait_refuses_another_robots(run, tmp_path, capsys, argv):
    gait = str(run / "best_gait.json")
    args = [a.format(gait=gait, tmp=tmp_path) for a in argv]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: {gait} was made for robot 'long_forearm_bot'"), err
    assert not (tmp_path / "plots").exists() and not (tmp_path / "v.html").exists()
