"""The loops run as Python (`gaitbounce.jit.interpret`) give the compiled loops' bits.

The console script runs the one-gait commands that way (no numba import, no compile); these
tests hold a batch of random gaits, culled and evaluated in a child process that interprets, to
the same bits in this (compiled) process, and the command's output to the compiled command's.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gaitbounce import cli, jit
from gaitbounce.cli import main, runs_as_python

ROOT = Path(__file__).resolve().parents[1]

# Culls and evaluates 48 random gaits as closed and as open cycles; saves every array.
_BATCH = """
import sys
import numpy as np
from gaitbounce import jit
interpret = sys.argv[2] == "python"
if interpret:
    assert jit.interpret()
from gaitbounce.collision.cull import cull_genomes, make_culler
from gaitbounce.model.evaluator import Evaluator, EvaluatorSettings
from gaitbounce.model.gait import random_genomes
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import default_soils

robot = Robot.default()
genomes = random_genomes(robot, 48, np.random.default_rng(11))
arrays = {"drawn": genomes, "culled": cull_genomes(robot, genomes).genomes}
for cycle in ("closed", "open"):
    settings = EvaluatorSettings(cycle=cycle)
    culler = make_culler(robot, closed=settings.closed)
    evaluation = Evaluator(robot, default_soils(), settings, cull=culler).evaluate(
        genomes, keep_samples=True
    )
    arrays[f"{cycle}_genomes"] = evaluation.genomes
    arrays[f"{cycle}_invalid"] = evaluation.invalid_samples
    for key, value in evaluation.objectives.items():
        arrays[f"{cycle}_{key}"] = value
    for key, value in vars(evaluation.samples).items():
        if isinstance(value, np.ndarray):
            arrays[f"{cycle}_samples_{key}"] = value
kinematics = robot.kinematics(np.radians(genomes[:, :3]).astype(float))
arrays.update(tip=kinematics.fingertip, elbow=kinematics.elbow, com=kinematics.center_of_mass)
assert jit.interpreted() == interpret
assert ("numba" in sys.modules) != interpret, "numba imported while interpreting"
np.savez(sys.argv[1], **arrays)
"""


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    return env


def _batch(tmp_path: Path, mode: str) -> dict[str, np.ndarray]:
    out = tmp_path / f"{mode}.npz"
    script = tmp_path / "batch.py"
    script.write_text(_BATCH)
    subprocess.run(
        [sys.executable, str(script), str(out), mode], check=True, env=_child_env(), timeout=300
    )
    with np.load(out) as data:
        return {key: data[key] for key in data.files}


def test_interpreted_loops_give_the_compiled_bits(tmp_path):
    python = _batch(tmp_path, "python")
    compiled = _batch(tmp_path, "compiled")
    assert sorted(python) == sorted(compiled)
    assert len(python) > 20  # objectives, samples and kinematics of both cycles
    differ = [key for key in python if not np.array_equal(python[key], compiled[key])]
    assert differ == []
    # the batch is not trivial: culling removed vias and the gaits move on every soil
    assert np.any(python["culled"] != python["drawn"])
    assert np.all(np.isfinite(python["closed_discriminability"]))
    assert np.ptp(python["closed_distance"]) > 1e-3


def test_interpret_after_a_compiled_loop_keeps_numba():
    import gaitbounce.model.kernel  # noqa: F401  (its loops are compiled, as the conftest's)

    assert "numba" in sys.modules
    assert hasattr(jit.njit(lambda x: x + 1), "py_func")  # numba's dispatcher, not the function
    assert jit.interpret() is False
    assert jit.interpreted() is False


@pytest.mark.parametrize(
    ("argv", "python"),
    [
        (["evaluate", "swimming"], True),
        (["-v", "evaluate", "swimming", "--rate-hz", "200"], True),
        (["evaluate", "swimming", "--rate-hz", "201"], False),
        (["evaluate", "swimming", "--rate-hz=1000"], False),
        (["evaluate", "swimming", "--rate", "1000"], False),  # argparse's abbreviations
        (["evaluate", "swimming", "--rate-h=1000", "--json"], False),
        (["evaluate", "swimming", "--rate-hz", "400", "--joint-speed", "2"], True),  # 200/rad
        (["plot", "probe", "--joint-speed", "0.2"], False),  # 250 samples per rad
        (["plot", "probe", "--joint", "0.2"], False),
        (["check", "swimming", "--step-deg", "0.1"], False),
        (["check", "swimming", "--step", "0.1"], False),
        (["check", "swimming", "--step-deg", "0.5"], True),
        (["view", "swimming", "--speed", "0.1"], True),  # playback speed, not the joints'
        (["evaluate", "swimming", "--rate-hz", "nan"], False),
        (["evaluate", "swimming", "--rate-hz", "fast"], True),  # the parser reports it
        (["evolve", "--generations", "1"], False),
        (["classify", "swimming"], False),
        ([], False),
    ],
)
def test_runs_as_python(argv, python):
    assert runs_as_python(argv) is python


def test_the_console_assumes_the_model_defaults():
    from gaitbounce.collision.exact import DEFAULT_STEP_DEG
    from gaitbounce.model.evaluator import EvaluatorSettings

    defaults = EvaluatorSettings()
    assert cli.DEFAULT_RATE_HZ == defaults.sample_rate_hz
    assert cli.DEFAULT_JOINT_SPEED_RAD_S == defaults.joint_speed_rad_s
    assert cli.DEFAULT_STEP_DEG == DEFAULT_STEP_DEG


def _console(argv: list[str]) -> subprocess.CompletedProcess:
    """`argv` through the console script's entry point in a child; its last stderr line says
    whether numba was imported."""
    child = textwrap.dedent(
        f"""
        import sys
        sys.argv = ["gaitbounce", *{argv!r}]
        from gaitbounce.cli import console
        code = console()
        print("numba" in sys.modules, file=sys.stderr)
        sys.exit(code)
        """
    )
    return subprocess.run(
        [sys.executable, "-c", child], capture_output=True, text=True, env=_child_env(), timeout=120
    )


def _compiled(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_console_evaluate_prints_what_the_compiled_command_prints():
    argv = ["evaluate", "swimming", "--json"]
    done = _console(argv)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "False"  # numba never imported
    code, printed, _ = _compiled(argv)
    assert code == 0 and done.stdout == printed
    assert json.loads(done.stdout)["objectives"]  # a real result, not an empty line


def test_zero_load_and_overflowing_sinkage_end_as_the_compiled_loops_end(
    tmp_path, shipped_urdf_text
):
    """log(0) = -inf and exp overflow to inf in numba; Python's math raises (found in review)."""
    body = '<origin xyz="0 -0.1016 0" rpy="0 0 0"/>'
    assert body in shipped_urdf_text
    back = tmp_path / "back_com.urdf"  # the centre of mass behind the back edge: Eq. 2 gives 0
    back.write_text(shipped_urdf_text.replace(body, '<origin xyz="0 -0.40 0" rpy="0 0 0"/>', 1))
    soil = tmp_path / "mush.toml"  # Eq. 1 overflows: s = (W / (b (k_c / b + k_phi)))^(1/n)
    soil.write_text(
        '[[soil]]\nkey = "mush"\nname = "Mush"\nn = 0.1\nk_c_kN = 0.0\nk_phi_kN = 1e-290\n'
        "cohesion_kPa = 1.0\nfriction_angle_deg = 10.0\n"
    )
    cases = [
        ["evaluate", "swimming", "--json", "--urdf", str(back)],
        ["evaluate", "swimming", "--soil-file", str(soil), "--soils", "mush,dry_sand_lll"],
    ]
    for argv in cases:
        done = _console(argv)
        code, printed, errors = _compiled(argv)
        assert done.stderr.strip().splitlines()[-1] == "False"
        assert (done.returncode, done.stdout) == (code, printed), done.stderr
        assert done.stderr.strip().splitlines()[:-1] == errors.strip().splitlines()  # no warning
    assert json.loads(_compiled(cases[0])[1])["objectives"]["discriminability_rad2"] == 0.0
    assert "Eq. 1 overflowed" in _compiled(cases[1])[2]


def test_exp_or_inf_is_libm_exp_with_its_overflow_as_python_and_compiled():
    import math

    from gaitbounce.model.kernel import LOG_MAX, exp_or_inf

    for function in (exp_or_inf, exp_or_inf.py_func):  # numba's, then the plain Python one
        assert function(LOG_MAX) == math.exp(LOG_MAX) < math.inf
        assert function(math.nextafter(LOG_MAX, 1e3)) == math.inf
        assert function(1e300) == math.inf
        assert function(-math.inf) == 0.0
        assert math.isnan(function(math.nan))
        assert function(0.5) == math.exp(0.5)
    with pytest.raises(OverflowError):
        math.exp(math.nextafter(LOG_MAX, 1e3))  # why the guard: Python raises where libm gives inf
