"""Fuzzing (issue 9): hostile inputs end in a package error or a valid, finite result.

Bounded runs for the suite (910 cases in process and 80 in a child process, about 10 s);
`scripts/fuzz.py` runs the same targets for thousands of cases. The targets live in
tests/fuzz_targets.py.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
from hypothesis import HealthCheck, given, settings

from gaitbounce.model.soils import default_soils
from tests import fuzz_targets as ft

# A NaN born anywhere (0/0, inf - inf) warns before it reaches a result: make that a failure.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


def fast(max_examples: int) -> settings:
    """Bounded, reproducible runs that write no example database."""
    return settings(
        max_examples=max_examples,
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def soils(robot):
    return default_soils()


@pytest.fixture(scope="module")
def cli_files(tmp_path_factory):
    return ft.CliFiles(tmp_path_factory.mktemp("cli"))


def test_mutated_urdf_text_loads_or_raises_a_robot_error(folder):
    outcomes = []

    @fast(150)
    @given(ft.urdf_texts())
    def run(text):
        outcomes.append(ft.check_urdf_text(text, folder))

    run()
    # The mutations reach both outcomes: some mutated models still load, most are refused.
    assert any("robot" in o for o in outcomes) and any("error" in o for o in outcomes)


def test_gait_files_load_within_limits_or_raise_a_gait_error(folder, robot):
    outcomes = []

    @fast(150)
    @given(ft.gait_documents())
    def run(data):
        outcomes.append(ft.check_gait_document(data, folder, robot))

    run()
    assert "gg" in outcomes and "ee" in outcomes


def test_soil_files_load_valid_soils_or_raise_a_soil_error(folder):
    outcomes = []

    @fast(150)
    @given(ft.soil_files())
    def run(file):
        outcomes.append(ft.check_soil_file(*file, folder))

    run()
    assert {"soils", "error"} <= set(outcomes)


def test_settings_mappings_build_finite_settings_or_raise_a_config_error():
    outcomes = []

    @fast(200)
    @given(ft.settings_mappings)
    def run(values):
        outcomes.append(ft.check_settings(values))

    run()
    assert {"settings", "error"} <= set(outcomes)


def test_config_files_resolve_to_a_run_config_or_raise_a_config_error(folder):
    outcomes = []

    @fast(200)
    @given(ft.config_files())
    def run(data):
        outcomes.append(ft.check_config_file(data, folder))

    run()
    assert {"config", "error"} <= set(outcomes)


def test_evaluating_hostile_genomes_gives_finite_objectives_or_a_package_error(robot, soils):
    outcomes = []

    @fast(80)
    @given(ft.evaluation_inputs())
    def run(case):
        outcomes.append(ft.check_evaluation(*case, robot, soils))

    run()
    assert {"evaluation", "error"} <= set(outcomes)


def test_cli_arguments_exit_0_1_or_2_without_a_traceback(cli_files):
    codes = []

    @fast(100)
    @given(ft.cli_argvs(cli_files))
    def run(argv):
        codes.append(ft.check_cli(argv))

    run()
    assert {0, 1, 2} <= set(codes)


def test_pinocchio_sees_mutated_urdfs_only_in_a_subprocess_that_survives(tmp_path):
    """A C++ abort kills the process: load 80 seeded mutations in a child and check its exit."""
    script = textwrap.dedent(
        """
        import warnings
        from hypothesis import given, settings, HealthCheck
        from tests import fuzz_targets as ft
        warnings.simplefilter("error", RuntimeWarning)
        @settings(max_examples=80, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(ft.urdf_texts())
        def run(text):
            ft.check_urdf_text(text)
        run()
        print("cases", ft.COUNTS["urdf"])
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=ft.Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert done.stdout.split()[-1] == "80"


def test_the_long_fuzz_script_counts_its_cases_per_target():
    root = ft.Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, str(root / "scripts" / "fuzz.py"), "--cases", "15"]
        + ["--targets", "settings,gait"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]
    rows = {line.split()[0]: line.split()[1] for line in done.stdout.splitlines()[1:]}
    assert rows == {"settings": "15", "gait": "15", "total": "30"}
