"""Tests for `gaitbounce evolve` / `reproduce`: outputs, determinism, kill-and-resume, errors.

What "identical" means here: every file a run writes is compared byte for byte, except
`timings.csv` (wall-clock time per generation) and the `timings` entry of
`checkpoint/state.json`; `history.csv` holds no wall time, so it is compared in full.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.evolution.config import RunConfig, with_overrides
from gaitbounce.evolution.nsga2 import non_dominated_sort
from gaitbounce.evolution.reproduce import reproduce
from gaitbounce.model.gait import Gait

SMALL = ["--population", "12", "--generations", "6", "--no-progress"]
COMPARED = (
    "config.json",
    "history.csv",
    "best_gait.json",
    "convergence.png",
    "best_bounce.png",
    "best_spectra.png",
)


def _compare_runs(a: Path, b: Path, names=COMPARED) -> None:
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), f"{name} differs"
    sa = json.loads((a / "checkpoint" / "state.json").read_text())
    sb = json.loads((b / "checkpoint" / "state.json").read_text())
    sa.pop("timings")
    sb.pop("timings")
    assert sa == sb
    assert (a / "checkpoint" / sa["npz"]).read_bytes() == (
        b / "checkpoint" / sb["npz"]
    ).read_bytes()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run with checkpoints every generation (the kill test's reference)."""
    out = tmp_path_factory.mktemp("ref") / "run"
    args = ["evolve", "--out", str(out), "--seed", "3", "--checkpoint-every", "1"]
    assert main([*args, "--population", "12", "--generations", "10", "--no-progress"]) == 0
    return out


def test_same_seed_gives_byte_identical_outputs(tmp_path, reference):
    out = tmp_path / "again"
    args = ["evolve", "--out", str(out), "--seed", "3", "--checkpoint-every", "1"]
    assert main([*args, "--population", "12", "--generations", "10", "--no-progress"]) == 0
    _compare_runs(reference, out)
    other = tmp_path / "other-seed"
    argv = ["evolve", "--out", str(other), "--seed", "4", "--checkpoint-every", "1"]
    assert (
        main([*argv, "--population", "12", "--generations", "10", "--no-progress", "--no-figures"])
        == 0
    )
    assert (other / "best_gait.json").read_bytes() != (reference / "best_gait.json").read_bytes()


def test_outputs_are_complete_and_the_best_gait_is_loadable(reference, capsys):
    config = json.loads((reference / "config.json").read_text())
    assert config["settings"]["seed"] == 3 and config["settings"]["population"] == 12
    assert len(config["urdf_sha256"]) == 64 and "numpy" in config["versions"]
    assert len(config["soils"]) == 6
    rows = (reference / "history.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert header[:5] == [
        "generation",
        "evaluations",
        "fitness_best",
        "fitness_mean",
        "fitness_std",
    ]
    data = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    np.testing.assert_array_equal(data[:, 0], np.arange(11))
    np.testing.assert_array_equal(data[:, 1], 12 + 10 * np.arange(11))  # elite 2 kept each gen
    assert np.all(np.diff(data[:, 2]) <= 0)  # elitism: the best fitness never gets worse
    assert data[-1, 2] < data[0, 2]
    gait = Gait.from_json(reference / "best_gait.json")
    assert gait.metadata["objective"] == "disc+distance"
    # the recorded objectives are what `evaluate` computes for the saved genome
    assert main(["evaluate", str(reference / "best_gait.json")]) == 0
    text = capsys.readouterr().out
    expected = gait.metadata["objectives"]["discriminability"]
    assert f"{expected:.4e}" in text
    timings = (reference / "timings.csv").read_text().splitlines()
    assert timings[0] == "generation,wall_s,evaluations_per_s" and len(timings) == 12


def _wait_for_generation(out: Path, proc: subprocess.Popen, generation: int) -> int:
    state = out / "checkpoint" / "state.json"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if state.is_file():
            try:
                reached = json.loads(state.read_text())["ga"]["generation"]
            except (json.JSONDecodeError, KeyError):
                reached = -1
            if reached >= generation:
                return reached
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early with code {proc.returncode}")
        time.sleep(0.02)
    raise AssertionError("timed out waiting for a checkpoint")


def test_sigkill_twice_then_resume_matches_the_uninterrupted_run(tmp_path):
    # A 2 kHz sensor makes each generation ~40x slower than at 50 Hz, so the polling below
    # (every 20 ms) sees the run mid-way on any machine; the reference uses the same settings.
    config = tmp_path / "slow.toml"
    config.write_text("[evaluator]\nsample_rate_hz = 2000.0\n", encoding="utf-8")
    budget = ["--seed", "3", "--checkpoint-every", "1", "--population", "12"]
    budget += ["--generations", "10", "--config", str(config), "--no-progress", "--no-figures"]
    reference = tmp_path / "uninterrupted"
    assert main(["evolve", "--out", str(reference), *budget]) == 0
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "gaitbounce", "evolve"]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    first = subprocess.Popen(
        [*cmd, "--out", str(out), *budget],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    reached = []
    try:
        reached.append(_wait_for_generation(out, first, 3))
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        second = subprocess.Popen(
            [*cmd, "--resume", str(out), "--no-progress", "--no-figures"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        reached.append(_wait_for_generation(out, second, reached[0] + 2))
        second.send_signal(signal.SIGKILL)
        second.wait(10)
    finally:
        for proc in (first, locals().get("second")):
            if proc is not None and proc.poll() is None:
                proc.kill()
    assert first.returncode == -signal.SIGKILL and second.returncode == -signal.SIGKILL
    assert reached[0] < 10 and reached[1] < 10, "the kills must land mid-run"
    done = subprocess.run(
        [*cmd, "--resume", str(out), "--no-progress", "--no-figures"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "resuming" in done.stdout
    _compare_runs(reference, out, ("config.json", "history.csv", "best_gait.json"))


def test_resuming_a_finished_run_changes_nothing(tmp_path, reference):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(reference, out)
    assert main(["evolve", "--resume", str(out), "--no-progress"]) == 0
    _compare_runs(reference, out)


def test_pareto_mode_writes_a_non_dominated_front(tmp_path):
    out = tmp_path / "pareto"
    assert main(["evolve", "--objective", "pareto", "--out", str(out), *SMALL]) == 0
    doc = json.loads((out / "pareto.json").read_text())
    assert doc["columns"] == ["-discriminability/scale", "-distance/scale", "energy/scale"]
    fit = np.array([row["fitness"] for row in doc["front"]])
    assert len(fit) >= 2
    np.testing.assert_array_equal(non_dominated_sort(fit), 0)
    # independent check: no member is weakly better everywhere and strictly somewhere
    for i in range(len(fit)):
        for j in range(len(fit)):
            assert not (np.all(fit[j] <= fit[i]) and np.any(fit[j] < fit[i]))
    row = doc["front"][0]
    assert row["fitness"][0] == pytest.approx(-row["objectives"]["discriminability"] / 1e-3)
    assert (out / "pareto.png").is_file() and (out / "best_gait.json").is_file()


def test_config_file_and_flags_resolve_in_order(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'objective = "efficiency"\npopulation = 10\ngenerations = 2\nseed = 5\n'
        '[ga]\ncrossover = "uniform"\n[weights]\nenergy = 0.5\n'
    )
    out = tmp_path / "out"
    assert (
        main(
            [
                "evolve",
                "--config",
                str(cfg),
                "--generations",
                "3",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    s = json.loads((out / "config.json").read_text())["settings"]
    assert (s["objective"], s["population"], s["generations"], s["seed"]) == (
        "efficiency",
        10,
        3,
        5,
    )
    assert s["ga"]["crossover"] == "uniform" and s["weights"] == {"energy": 0.5}


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["--population", "many"], 2, "expected an integer"),
        (["--objective", "speed"], 2, "invalid choice"),
        (["--bogus"], 2, "unrecognized arguments"),
        (["--population", "2"], 1, "population"),
        (["--soils", "moon_dust,snow_us"], 1, "moon_dust"),
    ],
)
def test_bad_options_exit_non_zero_with_one_error_line(tmp_path, capsys, argv, code, message):
    with pytest.raises(SystemExit) if code == 2 else _no_raise() as _:
        result = main(["evolve", "--out", str(tmp_path / "o"), "--no-progress", *argv])
        assert result == code
    err = capsys.readouterr().err
    assert "error:" in err and message in err
    assert "Traceback" not in err


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_non_empty_out_needs_resume_or_force_and_resume_needs_a_run(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["evolve", "--out", str(out), *SMALL]) == 1
    assert "not empty" in capsys.readouterr().err
    assert main(["evolve", "--resume", str(tmp_path / "none"), "--no-progress"]) == 1
    assert "nothing to resume" in capsys.readouterr().err
    assert main(["evolve", "--resume", str(out), "--seed", "2", "--no-progress"]) == 1
    assert "--seed" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("populaton = 3\n")
    assert main(["evolve", "--config", str(bad), "--out", str(tmp_path / "x"), *SMALL]) == 1
    assert "unknown key" in capsys.readouterr().err
    assert main(["evolve", "--out", str(out), "--force", *SMALL]) == 0
    assert (out / "notes.txt").read_text() == "keep me" and (out / "best_gait.json").is_file()


# ------------------------------------------------------------------ the paper's claims
CLAIM_SEEDS = (0, 1, 2)
CLAIM_BUDGET = ["--population", "24", "--generations", "20", "--checkpoint-every", "100"]


@pytest.fixture(scope="module")
def claims(tmp_path_factory):
    """`gaitbounce reproduce` on a reduced budget (24 x 20 generations, 464 evaluations per gait
    kind) for seeds 0, 1, 2; rows per seed as in table.csv. Seed 0 also draws the figures."""
    rows = {}
    for seed in CLAIM_SEEDS:
        out = tmp_path_factory.mktemp(f"reproduce{seed}")
        if seed == 0:  # through the API: the comparison figures, not each run's
            base = with_overrides(
                RunConfig(seed=0, generations=20, checkpoint_every=100), population=24
            )
            reproduce(out, base, progress=False, run_figures=False)
            rows["dir"] = out
        else:
            argv = ["reproduce", "--out", str(out), "--seed", str(seed), *CLAIM_BUDGET]
            assert main([*argv, "--no-figures", "--no-progress"]) == 0
        rows[seed] = json.loads((out / "summary.json").read_text())["rows"]
    return rows


def _mean(claims, kind, key):
    return float(np.mean([claims[s][kind][key] for s in CLAIM_SEEDS]))


def test_reproduce_writes_the_figure_and_the_table(claims):
    out = claims["dir"]
    for name in ("fig6_spectra.png", "bounce_curves.png", "table.md", "table.csv"):
        assert (out / name).stat().st_size > 0
    table = (out / "table.md").read_text().splitlines()
    assert table[0].startswith("| gait | f_dB (rad^2) | distance (mm/cycle)")
    assert [line.split("|")[1].strip() for line in table[2:]] == [
        "efficiency",
        "disc+distance",
        "discriminability",
    ]
    for kind in ("efficiency", "disc+distance", "discriminability"):
        gait = Gait.from_json(out / "runs" / kind.replace("+", "_") / "best_gait.json")
        assert gait.metadata["objective"] == kind


def test_claim_discriminability_gaits_spread_the_soils_more_than_efficiency(claims):
    # Paper, Fig. 6: stars (discriminability) > triangles (disc + distance) > circles (efficiency).
    for seed in CLAIM_SEEDS:
        r = claims[seed]
        assert r["disc+distance"]["f_dB"] > 2.5 * r["efficiency"]["f_dB"]
        assert r["discriminability"]["f_dB"] > 2.5 * r["efficiency"]["f_dB"]
        assert r["disc+distance"]["mean_pair_rad"] > 1.3 * r["efficiency"]["mean_pair_rad"]
    # Averaged over the seeds, discriminability-only comes out ahead of disc + distance on both
    # measures (seed 1 alone reverses it: at this budget the two are close, see the docs).
    assert _mean(claims, "discriminability", "f_dB") > _mean(claims, "disc+distance", "f_dB")
    assert _mean(claims, "discriminability", "mean_pair_rad") > _mean(
        claims, "disc+distance", "mean_pair_rad"
    )


def test_claim_the_efficiency_gait_travels_forward_clearly(claims):
    # The paper reports ~130 cm per gait for its robot; here one cycle of this robot's gait.
    for seed in CLAIM_SEEDS:
        assert claims[seed]["efficiency"]["distance_mm"] > 100.0


def test_finding_the_discriminability_only_gait_does_not_probe_in_this_model(claims):
    # The paper's discriminability-only gait was a probing gait (no forward progress). Not
    # reproduced: in this model the load on a fingertip, and with it the soil-dependent sinkage
    # (Eq. 1, 2), grows as the planted tip is pulled back towards the back contact, so the most
    # discriminating gaits also stroke backwards in contact and travel > 10 cm per cycle.
    for seed in CLAIM_SEEDS:
        assert claims[seed]["discriminability"]["distance_mm"] > 100.0


def test_reproduce_resume_reuses_finished_runs_and_rejects_other_settings(claims, capsys):
    out = claims["dir"].parent / "again"
    argv = ["reproduce", "--out", str(out), "--seed", "1", *CLAIM_BUDGET, "--no-figures"]
    assert main([*argv, "--population", "12", "--generations", "1", "--no-progress"]) == 0
    table = (out / "table.csv").read_bytes()
    assert main([*argv, "--population", "12", "--generations", "1", "--no-progress"]) == 1
    assert "not empty" in capsys.readouterr().err
    resumed = [*argv, "--population", "12", "--generations", "1", "--resume", "--no-progress"]
    assert main(resumed) == 0
    assert (out / "table.csv").read_bytes() == table
    assert main([*resumed[:-2], "--seed", "2", "--resume", "--no-progress"]) == 1
    assert "settings differ" in capsys.readouterr().err
