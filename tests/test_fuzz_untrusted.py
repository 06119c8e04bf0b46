"""Fuzzing the input classes of issue 19: URDF trees, tampered run folders, unicode names,
extreme finite numbers (bounded runs; `scripts/fuzz.py` runs thousands; targets in
tests/fuzz_untrusted.py)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings

from tests import fuzz_untrusted as fu

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")
ROOT = Path(__file__).resolve().parents[1]


def fast(max_examples: int) -> settings:
    return settings(
        max_examples=max_examples,
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz19")


def test_urdf_trees_of_every_shape_load_in_seconds_or_are_refused_in_a_child_process():
    """Pinocchio crashed (SIGSEGV) on long chains: run the trees in a child and check its exit."""
    script = textwrap.dedent(
        """
        import collections, warnings
        from hypothesis import given, settings, HealthCheck
        from tests import fuzz_untrusted as fu
        warnings.simplefilter("error", RuntimeWarning)
        seen = collections.Counter()
        @settings(max_examples=40, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(fu.urdf_trees())
        def run(text):
            seen[fu.check_urdf_tree(text)] += 1
        run()
        print(seen["loaded"], seen["refused"])
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    loaded, refused = map(int, done.stdout.split()[-2:])
    assert loaded + refused == 40 and loaded > 0 and refused > 0


def test_tampered_run_folders_resume_finitely_or_are_refused_unchanged(folder):
    base = fu.make_base_run(folder)
    outcomes = []

    @fast(40)
    @given(fu.tamperings(base))
    def run(recipe):
        outcomes.append(fu.check_tampering(recipe, base, folder))

    run()
    assert {"refused", "resumed"} <= set(outcomes)


def test_names_of_edge_case_characters_are_printed_as_printable_text(folder):
    outcomes = []

    @fast(60)
    @given(fu.unicode_names())
    def run(case):
        outcomes.append(fu.check_unicode_name(case, folder))

    run()
    assert {"exit 0", "exit 1"} <= set(outcomes)


def test_extreme_finite_numbers_give_finite_scores_or_a_package_error(folder, robot):
    outcomes = []

    @fast(60)
    @given(fu.extreme_inputs())
    def run(case):
        outcomes.append(fu.check_extreme(case, folder, robot))

    run()
    assert {"refused", "scored"} <= set(outcomes)
