"""Tests for `gaitbounce evolve` / `reproduce`: outputs, determinism, kill-and-resume, errors.

What "identical" means here: every file a run writes is compared byte for byte, except
`timings.csv` (wall-clock time per generation) and the `timings` entry of
`checkpoint/state.json`; `history.csv` holds no wall time, so it is compared in full.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.collision.cull import swept_poses
from gaitbounce.collision.exact import collides_exact
from gaitbounce.evolution.nsga2 import non_dominated_sort
from gaitbounce.evolution.reproduce import reproduce
from gaitbounce.model.evaluator import Evaluator
from gaitbounce.model.gait import Gait
from gaitbounce.model.objectives import OBJECTIVE_SCALES, in_user_units, valid_pairs
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import default_soils

SMALL = ["--population", "12", "--generations", "6", "--no-progress"]
COMPARED = (
    "config.json",
    "history.csv",
    "evaluations.csv",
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
    for doc in (sa, sb):  # wall-clock timings, and the seal over them, differ
        doc.pop("timings")
        doc.pop("sha256")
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
    expected = gait.metadata["objectives"]["discriminability_rad2"]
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
    _compare_runs(
        reference, out, ("config.json", "history.csv", "evaluations.csv", "best_gait.json")
    )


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
    scale = OBJECTIVE_SCALES["discriminability"]
    assert row["fitness"][0] == pytest.approx(-row["objectives"]["discriminability_rad2"] / scale)
    assert (out / "pareto.png").is_file() and (out / "best_gait.json").is_file()


def test_config_file_and_flags_resolve_in_order(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'objective = "disc+distance"\npopulation = 10\ngenerations = 2\nseed = 5\n'
        '[ga]\ncrossover = "uniform"\n[weights]\ndistance = 0.5\n'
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
        "disc+distance",
        10,
        3,
        5,
    )
    assert s["ga"]["crossover"] == "uniform" and s["weights"] == {"distance": 0.5}


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["--population", "many"], 2, "expected an integer"),
        (["--objective", "speed"], 2, "invalid choice"),
        (["--bogus"], 2, "unrecognized argument --bogus"),
        (["--population", "2"], 2, "--population: expected an integer in 4..100000, got 2"),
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
QUICK = ["--population", "12", "--generations", "1", "--checkpoint-every", "100"]


@pytest.fixture(scope="module")
def claims(tmp_path_factory):
    """`gaitbounce reproduce` at its default budget and seeds (0-4, population 48, 60
    generations, 2,808 evaluations per run): the README's Fig. 6 table. Through the API, with
    the comparison figures but not each run's, and the best gaits played in MuJoCo."""
    out = tmp_path_factory.mktemp("reproduce") / "fig6"
    result = reproduce(out, progress=False, run_figures=False, simulate=True)
    summary = json.loads((out / "summary.json").read_text())
    return result, summary, out


def _claim(summary, start):
    found = [c for c in summary["claims"] if c["claim"].startswith(start)]
    assert len(found) == 1, start
    return found[0]


def test_reproduce_writes_the_figures_the_table_and_a_closed_gait_per_kind_and_seed(claims):
    result, summary, out = claims
    assert result.seeds == (0, 1, 2, 3, 4) and summary["seeds"] == [0, 1, 2, 3, 4]
    for name in ("fig6_spectra.png", "bounce_curves.png", "table.md", "table.csv"):
        assert (out / name).stat().st_size > 0
    table = (out / "table.md").read_text().splitlines()
    assert table[0].startswith("Mean +- sample sd over 5 seeds (0, 1, 2, 3, 4)")
    assert [line.split("|")[1].strip() for line in table[4:7]] == [
        "efficiency",
        "disc+distance",
        "discriminability",
    ]
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert len(rows) == 15
    assert list(rows[0]) == [  # the unit in every column's name, as summary.json's keys
        "gait",
        "seed",
        "discriminability_rad2",
        "distance_mm",
        "energy_j",
        "efficiency_mm_per_j",
        "probe_mm2",
        "mean_pair_rad",
        "min_pair_rad",
        "mujoco_advance_mm",
        "closest_soils",
    ]
    for row in rows:
        numbers = summary["rows"][row["seed"]][row["gait"]]
        assert row["distance_mm"] == f"{numbers['distance_mm']:.1f}"
        assert row["discriminability_rad2"] == f"{numbers['discriminability_rad2']:.3e}"
    evaluator = Evaluator(Robot.default(), default_soils())
    for kind in ("efficiency", "disc+distance", "discriminability"):
        for seed in range(5):
            path = out / "runs" / kind.replace("+", "_") / f"seed-{seed}" / "best_gait.json"
            _assert_closed(evaluator, Gait.from_json(path), kind)


def _assert_closed(evaluator, gait, objective):
    """The gait a run writes repeats: its cycle ends at its start and its return is free."""
    assert gait.metadata["objective"] == objective and gait.metadata["cycle"] == "closed"
    ev = evaluator.evaluate_gait(gait)
    q = ev.joint_trajectory_rad
    np.testing.assert_allclose(q[-1], q[0], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ev.bounce_rad[:, -1], ev.bounce_rad[:, 0])
    np.testing.assert_array_equal(ev.genomes[0], gait.genome)  # culling leaves it as written
    vias = gait.vias_deg.astype(float)
    kept = vias[np.r_[True, gait.genome[3:].reshape(8, 3).any(axis=1)]]
    samples, _ = swept_poses(kept[-1:], kept[:1])
    assert not collides_exact(evaluator.robot, np.radians(samples)).any()


def test_claim_discriminability_gaits_spread_the_soils_more_than_efficiency(claims):
    # Paper, Fig. 6: stars (discriminability) and triangles (disc + distance) > circles
    # (efficiency), on every seed and with a paired t-test p < 0.001.
    _, summary, _ = claims
    for start in ("the discriminability-only gait (stars)", "the disc+distance gait (triangles)"):
        claim = _claim(summary, start)
        assert claim["holds"], claim
        assert claim["test"]["seeds_in_order"] == 5 and claim["test"]["p_value"] < 1e-3


def test_finding_stars_and_triangles_spread_the_soils_alike(claims):
    # The paper's stars > triangles does not hold: adding distance changes nothing, because no
    # gait that spreads the soils walks: both runs of a seed end on the same gait, on every seed.
    _, summary, _ = claims
    claim = _claim(summary, "the discriminability-only gait spreads them more")
    assert not claim["holds"] and claim["test"]["seeds_tied"] == 5
    assert claim["test"]["p_value"] is None  # no paired t-test on five zero differences


def test_finding_the_discriminability_only_gait_makes_no_forward_progress(claims):
    # The paper's probing gait, reproduced on repeatable gaits: no forward progress on any seed
    # (before closed cycles, the open stroke travelled > 10 cm "per cycle")...
    _, summary, _ = claims
    claim = _claim(summary, "the discriminability-only gait is a probing gait")
    assert claim["holds"] and np.all(np.abs(claim["distance_mm"]) <= 1.0)
    # ... and it hardly moves at all: on three seeds its tip travels under 2 mm per cycle
    # (sqrt Eq. 7), so Eq. 7's claim fails only on the two seeds that twitch 13 and 31 mm.
    claim = _claim(summary, "the discriminability-only gait probes in Eq. 7's sense")
    travel = np.sqrt(claim["probe_mm2"])
    assert not claim["holds"] and np.sum(travel < 2.0) >= 3 and travel.max() < 100.0


def test_finding_eq5_of_the_discriminability_gaits_is_their_resting_pitch(claims):
    # Why: bin 0 of F is the mean pitch, which a pose pressed into the soil already sets.
    # Over the pairs of soils within Eq. 1's range (the others add 0), bin 0 carries >= 99 % of the
    # discriminability gaits' Eq. 5 and under half of the efficiency gaits'.
    _, _, out = claims
    evaluator = Evaluator(Robot.default(), default_soils())
    for kind, low, high in (("discriminability", 0.99, 1.0), ("efficiency", 0.0, 0.5)):
        for seed in range(5):
            path = out / "runs" / kind / f"seed-{seed}" / "best_gait.json"
            ev = evaluator.evaluate_gait(Gait.from_json(path))
            valid = valid_pairs(ev.invalid_samples)[:, 0]  # the pairs Eq. 5 counts
            step = np.diff(ev.spectra[:, 0, :], axis=0)[valid] ** 2
            assert valid.sum() >= 3
            assert low <= step[:, 0].sum() / step.sum() <= high, (kind, seed)


def test_claim_the_efficiency_gait_locomotes_and_the_disc_distance_gait_does_not(claims):
    _, summary, _ = claims
    claim = _claim(summary, "the gait evolved for efficiency locomotes")
    assert claim["holds"] and min(claim["distance_mm"]) > 30.0
    claim = _claim(summary, "the disc+distance gait locomotes")
    assert not claim["holds"] and max(np.abs(claim["distance_mm"])) <= 1.0


def test_finding_in_mujoco_the_efficiency_gait_slips_and_the_probing_gait_stays_put(claims):
    """docs/physics.md: on the hard floor MuJoCo follows Eq. 3 on every best gait, the
    efficiency gaits advance but less than Eq. 6 says (the body slides), and the planted
    discriminability gaits, which Eq. 6 scores 0, stay put but for one that creeps."""
    _, summary, out = claims
    for seed in map(str, range(5)):
        for kind in ("efficiency", "disc+distance", "discriminability"):
            assert summary["rows"][seed][kind]["mujoco_pitch_rms_deg"] <= 0.2
        row = summary["rows"][seed]["efficiency"]
        assert 20.0 < row["mujoco_advance_mm"] < row["distance_mm"]
    claim = _claim(summary, "in MuJoCo too (hard floor) the discriminability-only gait stays put")
    advance = np.sort(np.abs(claim["mujoco_advance_mm"]))
    assert not claim["holds"] and advance[3] < 1.0 < advance[4]  # four stay, one creeps 8 mm
    claim = _claim(summary, "in MuJoCo too (hard floor) the efficiency gait locomotes")
    assert claim["test"]["seeds"] == 5 and claim["test"]["seeds_in_order"] >= 4
    assert summary["simulation"]["soil"] == "hard_floor" and summary["simulation"]["cycles"] == 2
    assert "MuJoCo advance, hard floor (mm/cycle)" in (out / "table.md").read_text()


def test_reproduce_resume_reuses_finished_runs_and_rejects_other_settings(tmp_path, capsys):
    out = tmp_path / "again"
    argv = ["reproduce", "--out", str(out), "--seeds", "1", "2", *QUICK, "--no-figures"]
    argv.append("--no-simulate")
    assert main([*argv, "--no-progress"]) == 0
    assert sorted(p.name for p in (out / "runs" / "efficiency").iterdir()) == ["seed-1", "seed-2"]
    table = (out / "table.csv").read_bytes()
    assert main([*argv, "--no-progress"]) == 1
    assert "not empty" in capsys.readouterr().err
    assert main([*argv, "--resume", "--no-progress"]) == 0
    assert (out / "table.csv").read_bytes() == table
    assert main([*argv, "--population", "14", "--resume", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "its settings differ from this command's (population 12 recorded, 14 given)" in err
    assert (out / "table.csv").read_bytes() == table
    assert main([*argv, "--seed", "1", "--no-progress"]) == 1
    assert "not both" in capsys.readouterr().err


def test_reproduce_resume_with_more_generations_extends_every_run(tmp_path, capsys):
    short, direct = tmp_path / "short", tmp_path / "direct"
    argv = ["--seeds", "0", "--population", "12", "--no-figures", "--no-simulate", "--no-progress"]
    assert main(["reproduce", "--out", str(short), *argv, "--generations", "1"]) == 0
    assert main(["reproduce", "--resume", str(short), *argv, "--generations", "3"]) == 0
    assert main(["reproduce", "--out", str(direct), *argv, "--generations", "3"]) == 0
    for name in ("table.csv", "table.md", "summary.json"):
        assert (short / name).read_bytes() == (direct / name).read_bytes(), name
    for kind in ("efficiency", "disc_distance", "discriminability"):
        for name in ("config.json", "history.csv", "best_gait.json"):
            path = Path("runs") / kind / "seed-0" / name
            assert (short / path).read_bytes() == (direct / path).read_bytes(), path
    assert (
        Gait.from_json(short / "runs" / "efficiency" / "seed-0" / "best_gait.json").metadata[
            "generation"
        ]
        == 3
    )
    capsys.readouterr()
    assert main(["reproduce", *argv]) == 1
    assert capsys.readouterr().err == "error: --out DIR is required (or --resume DIR)\n"


# ------------------------------------------------------------------ Baldwinian outputs
def test_baldwinian_runs_write_the_culled_gaits_they_scored(tmp_path, monkeypatch):
    # Every initial genome needs culling, so the bred genomes the Baldwinian GA keeps differ
    # from the ones it evaluated: what the run writes must be the evaluated (culled) ones.
    import gaitbounce.evolution.runner as runner
    from gaitbounce.collision.cull import cull_genomes
    from gaitbounce.evolution.config import RunConfig
    from gaitbounce.model.gait import random_genomes

    robot = Robot.default()
    pool = random_genomes(robot, 600, np.random.default_rng(0))
    needs = pool[(cull_genomes(robot, pool).genomes != pool).any(axis=1)]
    assert len(needs) >= 16
    monkeypatch.setattr(runner, "random_genomes", lambda robot, count, rng, **hooks: needs[:count])
    config = RunConfig.from_dict(
        {"objective": "pareto", "population": 16, "generations": 0, "ga": {"lamarckian": False}}
    )
    runner.run_evolution(config, tmp_path / "run", progress=False, figures=False)
    evaluator = Evaluator(robot, default_soils())
    best = Gait.from_json(tmp_path / "run" / "best_gait.json")
    assert any((best.genome == g).all() for g in cull_genomes(robot, needs[:16]).genomes)
    _assert_closed(evaluator, best, "pareto")
    values = evaluator.evaluate(best.genome)
    assert best.metadata["objectives"] == in_user_units(values.row(0))
    names = [s.name for s in default_soils()]
    recorded = best.metadata["eq1_out_of_range_samples"]
    assert recorded == dict(zip(names, values.invalid_samples[:, 0].tolist(), strict=True))
    front = json.loads((tmp_path / "run" / "pareto.json").read_text())["front"]
    genomes = np.array([row["genome"] for row in front])
    np.testing.assert_array_equal(cull_genomes(robot, genomes).genomes, genomes)
    evaluation = evaluator.evaluate(genomes)
    for k, row in enumerate(front):
        assert row["objectives"] == in_user_units(evaluation.row(k))


# ------------------------------------------------------------------ model versions
def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _set_model_version(run: Path, version) -> None:
    doc = json.loads((run / "config.json").read_text())
    if version is None:
        doc.pop("model_version")
    else:
        doc["model_version"] = version
    (run / "config.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("version", [None, 2])
def test_resume_refuses_a_run_of_another_model_version_and_keeps_its_files(
    tmp_path, capsys, reference, version
):
    import shutil

    from gaitbounce.model.evaluator import MODEL_VERSION

    assert json.loads((reference / "config.json").read_text())["model_version"] == MODEL_VERSION
    assert Gait.from_json(reference / "best_gait.json").metadata["model_version"] == MODEL_VERSION
    finished = tmp_path / "finished"
    shutil.copytree(reference, finished)
    _set_model_version(finished, version)
    unfinished = tmp_path / "unfinished"  # its checkpoint at generation 4 of 10
    args = ["evolve", "--out", str(unfinished), "--seed", "3", *SMALL[:2]]
    assert main([*args, "--generations", "4", "--no-progress", "--no-figures"]) == 0
    doc = json.loads((unfinished / "config.json").read_text())
    doc["settings"]["generations"] = 10
    (unfinished / "config.json").write_text(json.dumps(doc))
    _set_model_version(unfinished, version)
    for run in (finished, unfinished):
        before = _snapshot(run)
        assert main(["evolve", "--resume", str(run), "--no-progress"]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: cannot resume {run}: ")
        what = "records no model version" if version is None else "model version 2"
        assert what in err[0] and "start a new run in another folder" in err[0]
        assert _snapshot(run) == before


def test_reproduce_resume_refuses_runs_of_another_model_version(tmp_path, capsys):
    out = tmp_path / "fig6"
    argv = ["reproduce", "--out", str(out), "--seeds", "0", *QUICK, "--no-figures", "--no-simulate"]
    assert main([*argv, "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    from gaitbounce.model.evaluator import MODEL_VERSION

    assert summary["model_version"] == MODEL_VERSION
    _set_model_version(out / "runs" / "disc_distance" / "seed-0", None)
    before = _snapshot(out)
    assert main([*argv, "--resume", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "records no model version" in err[0], err
    assert str(out / "runs" / "disc_distance" / "seed-0") in err[0]
    assert _snapshot(out) == before


# ------------------------------------------------------------------ claim statistics
def _rows(values):
    """rows[seed][kind] from {kind: [(discriminability_rad2, distance_mm) per seed]}."""
    seeds = range(len(next(iter(values.values()))))
    return {
        s: {
            kind: {"discriminability_rad2": v[s][0], "distance_mm": v[s][1], "probe_mm2": 25.0}
            for kind, v in values.items()
        }
        for s in seeds
    }


def test_claims_tie_values_within_the_tolerance_and_test_with_scipy_otherwise():
    import scipy.stats

    from gaitbounce.evolution.reproduce import paired_comparison, paper_claims

    # disc+distance and discriminability: f_dB 1e-14 apart, distances +-1e-14 mm (rounding
    # noise of two planted gaits); efficiency: clearly lower f_dB, walks 50-70 mm.
    rows = _rows(
        {
            "efficiency": [(1e-5, 50.0), (2e-5, 60.0), (1.5e-5, 70.0)],
            "disc+distance": [(3e-4, 1e-14), (3.1e-4, -1e-14), (2.9e-4, 1e-14)],
            "discriminability": [(3e-4 + 1e-14, 0.0), (3.1e-4 + 1e-14, 0.0), (2.9e-4 - 1e-14, 0.0)],
        }
    )
    seeds = (0, 1, 2)
    disc = "discriminability_rad2"
    test = paired_comparison(rows, seeds, disc, "discriminability", "disc+distance")
    assert (test["seeds_in_order"], test["seeds_tied"], test["mean_difference"]) == (0, 3, 0.0)
    assert math.isnan(test["p_value"])
    test = paired_comparison(rows, seeds, "distance_mm", "disc+distance", "discriminability")
    assert (test["seeds_in_order"], test["seeds_tied"]) == (0, 3)
    test = paired_comparison(rows, seeds, disc, "discriminability", "efficiency")
    a = [rows[s]["discriminability"][disc] for s in seeds]
    b = [rows[s]["efficiency"][disc] for s in seeds]
    assert (test["seeds_in_order"], test["seeds_tied"]) == (3, 0)
    assert test["p_value"] == pytest.approx(scipy.stats.ttest_rel(a, b).pvalue, rel=1e-12)
    # stars - circles: 2.9e-4, 2.9e-4, 2.75e-4 rad^2 (t = 57, p = 3e-4); efficiency - stars
    # distance: 50, 60, 70 mm (t = 10.4, p = 0.009)
    assert test["p_value"] == pytest.approx(3.1e-4, rel=0.05)
    claims = paper_claims(rows, seeds)
    assert claims[5]["test"]["p_value"] == pytest.approx(0.00913, rel=0.01)
    assert [c["status"] for c in claims] == [
        "holds",  # stars > circles
        "holds",  # triangles > circles
        "does not hold",  # stars > triangles: every seed ties
        "holds",  # no forward progress
        "holds",  # sqrt(Eq. 7) = 5 mm <= 10 mm
        "holds",  # the efficiency gait locomotes
        "does not hold",  # the disc+distance gait does not move (its +-1e-14 mm are ties)
    ]


def test_with_one_seed_a_claim_resting_on_a_paired_test_is_untested(tmp_path):
    from gaitbounce.evolution.config import RunConfig
    from gaitbounce.evolution.reproduce import UNTESTED, paper_claims

    rows = _rows(
        {
            "efficiency": [(1e-5, 50.0)],
            "disc+distance": [(3e-4, 0.0)],
            "discriminability": [(3.2e-4, 0.0)],
        }
    )
    claims = paper_claims(rows, (0,))
    assert [(c["holds"], c["status"]) for c in claims] == [
        (None, UNTESTED),
        (None, UNTESTED),
        (None, UNTESTED),
        (True, "holds"),
        (True, "holds"),
        (None, UNTESTED),  # it moves on its one seed; the ordering is not tested
        (False, "does not hold"),  # it does not move: no test can change that
    ]
    base = RunConfig.from_dict({"population": 12, "generations": 1})
    reproduce(tmp_path / "one", base, seeds=(0,), progress=False, figures=False)
    table = (tmp_path / "one" / "table.md").read_text()
    assert table.count(f"- {UNTESTED}: ") >= 3
    assert "p = n/a" not in table and "no paired t-test (it needs two or more seeds)" in table


def test_a_gait_that_does_not_move_is_ranked_behind_every_gait_that_does(robot):
    from gaitbounce.evolution.registry import EVOLVE_OBJECTIVES
    from gaitbounce.model.gait import random_genomes

    moving = random_genomes(robot, 1, np.random.default_rng(5))[0]  # the tip starts in contact
    pose = moving.copy()
    pose[3:] = 0  # the start alone: a "cycle" of 0 s
    evaluator = Evaluator(robot, default_soils())
    evaluation = evaluator.evaluate(np.stack([moving, pose]), keep_intermediates=True)
    # what the rule is for: the resting pitch differs by soil, so Eq. 5 counts a pose
    dc, rest = evaluation.spectra[:, 1, 0], evaluation.spectra[:, 1, 1:]
    assert np.all(rest < 1e-15) and np.all(dc[1:] > 0.04)  # bin 0 only; > 2 deg beyond the snow
    assert evaluation.objectives["discriminability"][1] > 0.0
    for name in ("discriminability", "disc+distance", "pareto", "classification"):
        entry = EVOLVE_OBJECTIVES[name]
        raw = np.asarray(
            entry.score(evaluation, {}, evaluator, **({"seed": 3} if entry.seeded else {}))
        )
        fitness = entry.fitness(evaluation, {}, evaluator, 3)
        assert np.all(np.isfinite(raw)), name  # the entry itself would rank the pose
        assert np.array_equal(fitness[0], raw[0]), name  # a moving gait keeps its score
        assert np.all(fitness[1] == np.inf), name


def test_a_run_with_gaits_ranked_last_records_finite_statistics_and_resumes_identically(
    tmp_path,
):
    # Every via switched on or off: a child of a gait with all 8 vias has none, ranked last.
    config = tmp_path / "poses.toml"
    config.write_text("[ga]\nvia_toggle_rate = 1.0\n")  # 8 vias defined -> none
    common = ["--config", str(config), "--population", "12", "--seed", "1", "--no-progress"]
    short, direct = tmp_path / "short", tmp_path / "direct"
    assert main(["evolve", "--out", str(short), *common, "--generations", "1"]) == 0
    state = json.loads((short / "checkpoint" / "state.json").read_text())
    fitness = np.load(short / "checkpoint" / state["npz"])["fitness"]
    assert np.isposinf(fitness).any() and np.isfinite(fitness).any()  # the case under test
    rows = list(csv.DictReader((short / "history.csv").open()))
    assert all(math.isfinite(float(r[k])) for r in rows for k in ("fitness_mean", "fitness_std"))
    assert main(["evolve", "--resume", str(short), "--generations", "4", "--no-progress"]) == 0
    assert main(["evolve", "--out", str(direct), *common, "--generations", "4"]) == 0
    _compare_runs(short, direct, names=("history.csv", "evaluations.csv", "best_gait.json"))
