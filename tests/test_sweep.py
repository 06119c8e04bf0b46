"""Sweeps on Dask distributed: grid expansion, equality with lone runs, worker loss, resume."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from gaitbounce.cli import main
from gaitbounce.errors import ConfigError
from gaitbounce.evolution.config import resolve_config
from gaitbounce.evolution.runner import run_evolution
from gaitbounce.evolution.sweep import (
    MAX_RUNS,
    execute_run,
    finished,
    load_sweep,
    parse_sweep,
    run_sweep,
)
from gaitbounce.model.objectives import OBJECTIVE_COLUMNS, in_user_units

pytest.importorskip("distributed", reason="the sweep tests need the 'sweep' extra (Dask)")

REPO = Path(__file__).resolve().parents[1]
GOOD_SOILS = "dry_sand_lll,lete_sand,hard_floor"
COMPARED = ("best_gait.json", "history.csv", "config.json")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# ------------------------------------------------------------------------------ parsing
@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[grid]\nseed = [0]\n[extra]\nx = 1\n",
            "unknown top-level key 'extra'; valid: fixed, grid",
        ),
        ("[grid]\nseeds = [0]\n", "unknown grid key 'seeds' (did you mean 'seed'?)"),
        ("[fixed]\npopulation = 16\n", "needs a [grid] table"),
        ("[grid]\n", "needs a [grid] table"),
        ("[grid]\nseed = []\n", "grid.seed is empty"),
        ("[grid]\nseed = 3\n", "grid.seed must be a list of values"),
        ("[grid]\nspeed = [1, 2]\n", "unknown grid key 'speed'"),
        ("[grid]\nseed = [1, 1]\n", "grid.seed lists 1 more than once"),
        ("[grid.ga]\n", "[grid.ga] is empty"),
        ("[fixed]\nseed = 1\n[grid]\nseed = [1, 2]\n", "seed is set both in [fixed] and in [grid]"),
        (
            "[fixed.ga]\ncrossover = 'uniform'\n[grid.ga]\ncrossover = ['one_point']\n",
            "ga.crossover is set both",
        ),
        ("[grid]\npopulation = ['many']\n", "population"),
        ("[grid]\nobjective = ['fastest']\n", "objective must be one of"),
        ("[grid.ga]\nmutation_step_deg = [0, 4]\n", "ga.mutation_step_deg = 0 is out of range"),
        ("[fixed]\ngenerations = -1\n[grid]\nseed = [0]\n", "generations must be an integer >= 0"),
        (
            "[fixed]\nspeed = 2\n[grid]\nseed = [0]\n",
            "unknown key 'speed' (did you mean 'seed'?); valid: objective,",
        ),
        ("[grid]\nseed = [0\n", "malformed TOML"),
    ],
)
def test_bad_sweep_files_raise_config_errors_naming_the_problem(tmp_path, text, message):
    with pytest.raises(ConfigError) as info:
        load_sweep(_write(tmp_path, text))
    assert message in str(info.value)


def test_a_grid_larger_than_the_bound_is_refused_before_expansion():
    grid = {"seed": list(range(MAX_RUNS + 1))}
    with pytest.raises(ConfigError, match=f"{MAX_RUNS + 1} runs .* limit of {MAX_RUNS}"):
        parse_sweep({"grid": grid})
    assert len(parse_sweep({"grid": {"seed": list(range(MAX_RUNS))}}).runs) == MAX_RUNS


def test_grid_expands_to_the_product_with_readable_stable_ids(tmp_path):
    (tmp_path / "robots").mkdir()
    text = """
[fixed]
population = 16
generations = 2

[grid]
seed = [0, 1]
soils = [["dry_sand_lll", "lete_sand"], "snow_us, hard_floor"]
urdf = ["robots/a.urdf"]

[grid.ga]
crossover = ["uniform", "one_point"]
"""
    spec = load_sweep(_write(tmp_path, text))
    assert list(spec.axes) == ["soils", "urdf", "ga.crossover", "seed"]
    assert len(spec.runs) == 2 * 2 * 1 * 2
    first = spec.runs[0]
    assert first.id.startswith("soils=dry_sand_lll+lete_sand_urdf=a_ga.crossover=uniform_seed=0-")
    assert first.id.endswith(first.settings_sha256[:8])
    assert first.config.ga.crossover == "uniform"
    assert first.config.soils == ("dry_sand_lll", "lete_sand")
    assert spec.runs[4].config.soils == ("snow_us", "hard_floor")  # the string form is split
    assert first.config.urdf == str((tmp_path / "robots" / "a.urdf").resolve())
    assert first.group == "soils=dry_sand_lll+lete_sand urdf=robots/a.urdf ga.crossover=uniform"
    assert len({r.id for r in spec.runs}) == len(spec.runs)
    again = load_sweep(_write(tmp_path, text))
    assert [r.id for r in again.runs] == [r.id for r in spec.runs]
    changed = load_sweep(_write(tmp_path, text.replace("generations = 2", "generations = 3")))
    assert not {r.id for r in changed.runs} & {r.id for r in spec.runs}


def test_cli_reports_a_bad_sweep_file_as_one_error_line(tmp_path, capsys):
    path = _write(tmp_path, "[grid]\nseed = []\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {path}: grid.seed is empty; give at least one value"]
    good = _write(tmp_path, "[grid]\nseed = [0]\n")
    args = ["sweep", str(good), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"]
    assert main([*args, "--workers", "2"]) == 1
    assert "--workers sizes the local cluster" in capsys.readouterr().err


def test_a_run_folder_holding_other_settings_is_restarted_like_a_fresh_run(tmp_path):
    fixed = {"population": 16, "generations": 1, "urdf": "urdf/terminatorbot.urdf"}
    run = parse_sweep({"fixed": fixed, "grid": {"seed": [3]}}, base_dir=REPO).runs[0]
    assert run.config.urdf == str(REPO / "urdf" / "terminatorbot.urdf")
    folder = tmp_path / run.id
    stale = resolve_config(overrides={"population": 16, "generations": 1, "seed": 4})
    run_evolution(stale, folder, progress=False, figures=False)
    assert finished(run, folder) is None  # a finished run, but of other settings
    record = execute_run(run.id, run.settings, run.settings_sha256, str(folder))
    assert record["status"] == "done"
    assert record["restarted"] == "its config.json holds other settings"
    assert record["resumed_from"] is None
    assert finished(run, folder) == record
    alone = run_evolution(run.config, tmp_path / "alone", progress=False, figures=False)
    for name in COMPARED:
        assert (folder / name).read_bytes() == (alone.out_dir / name).read_bytes(), name
    assert record["objectives"] == in_user_units(alone.objectives)
    assert record["objectives"]["distance_mm"] == alone.objectives["distance"] * 1e3


# ------------------------------------------------------------------------------ clusters
def test_local_cluster_sweep_equals_one_by_one_runs_and_rerun_skips_them(tmp_path):
    text = """
[fixed]
population = 16
generations = 2

[grid]
objective = ["distance", "energy"]
seed = [1, 2]
"""
    spec = load_sweep(_write(tmp_path, text))
    out = tmp_path / "sweep"
    result = run_sweep(spec, out, workers=2, progress=False)
    assert [o.status for o in result.outcomes] == ["done"] * 4
    summary = {row["id"]: row for row in _read_csv(out / "summary.csv")}
    values: dict[str, list[float]] = {"distance": [], "energy": []}
    for run in spec.runs:
        objective, seed = run.point["objective"], run.point["seed"]
        config = resolve_config(
            overrides={"objective": objective, "seed": seed, "population": 16, "generations": 2}
        )
        assert run.config == config
        alone = run_evolution(config, tmp_path / "alone" / run.id, progress=False, figures=False)
        for name in COMPARED:
            swept = (out / "runs" / run.id / name).read_bytes()
            assert swept == (alone.out_dir / name).read_bytes(), f"{run.id}/{name}"
        row = summary[run.id]
        assert (row["objective"], row["seed"], row["status"]) == (objective, str(seed), "done")
        for key, value in in_user_units(alone.objectives).items():
            assert float(row[key]) == value  # user units, the unit in the column's name
        values[objective].append(in_user_units(alone.objectives)[OBJECTIVE_COLUMNS[objective]])
    by_config = {row["config"]: row for row in _read_csv(out / "summary_by_config.csv")}
    for objective, v in values.items():
        row = by_config[f"objective={objective}"]
        assert (row["runs"], row["done"]) == ("2", "2")
        column = OBJECTIVE_COLUMNS[objective]
        assert float(row[f"{column}_mean"]) == pytest.approx((v[0] + v[1]) / 2, rel=1e-12)
        spread = abs(v[0] - v[1]) / np.sqrt(2.0)  # sample std (ddof = 1) of two values
        assert float(row[f"{column}_std"]) == pytest.approx(spread, rel=1e-9)
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    before = _snapshot(out / "runs")
    # Every run is finished, so no cluster is needed: an unreachable scheduler is never asked.
    again = run_sweep(spec, out, scheduler="tcp://127.0.0.1:9", progress=False)
    assert again.skipped == 4 and again.count("done") == 4
    assert _snapshot(out / "runs") == before


def test_a_killed_worker_loses_no_finished_run_and_the_rerun_completes_the_rest(tmp_path):
    dask = pytest.importorskip("dask")
    from distributed import Client, LocalCluster

    text = f"""
[fixed]
population = 16
generations = 3
checkpoint_every = 1

[grid]
soils = ["{GOOD_SOILS}", "no_such_soil,lete_sand"]
seed = [0, 1, 2]
"""
    spec = load_sweep(_write(tmp_path, text))
    out = tmp_path / "sweep"
    marker = tmp_path / "kill-once"
    marker.write_text("x", encoding="utf-8")

    def kill_after_second_checkpoint(marker_path: str) -> None:
        import os

        import gaitbounce.evolution.runner as runner

        write = runner.write_checkpoint

        def write_then_die(out_dir, ga, history, timings):
            write(out_dir, ga, history, timings)
            if ga.generation >= 1:
                try:
                    os.unlink(marker_path)  # only the first worker to get here dies
                except FileNotFoundError:
                    return
                os._exit(1)

        runner.write_checkpoint = write_then_die

    settings = {
        "distributed.scheduler.allowed-failures": 0,  # a lost worker fails its task at once
        # One task per worker at a time (6 runs > 2 x 2 threads: queued on the scheduler), so
        # the killed worker takes only its own run down with it.
        "distributed.scheduler.worker-saturation": 1.0,
    }
    with (
        dask.config.set(settings),
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
        ) as cluster,
        Client(cluster) as client,
    ):
        client.run(kill_after_second_checkpoint, str(marker))
        first = run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False)
        assert not marker.exists()
        status = {o.run.id: o for o in first.outcomes}
        good = [r for r in spec.runs if r.point["soils"] == GOOD_SOILS.split(",")]
        bad = [r for r in spec.runs if r not in good]
        for run in bad:
            assert status[run.id].status == "failed"
            assert "unknown soil 'no_such_soil'" in status[run.id].error
            error = (out / "runs" / run.id / "error.txt").read_text(encoding="utf-8")
            assert error.startswith("unknown soil 'no_such_soil'")
        killed = [r for r in good if status[r.id].status == "failed"]
        kept = [r for r in good if status[r.id].status == "done"]
        assert len(killed) == 1 and len(kept) == 2
        assert "worker lost" in status[killed[0].id].error
        killed_dir = out / "runs" / killed[0].id
        assert (killed_dir / "checkpoint" / "state.json").is_file()
        assert not (killed_dir / "done.json").exists()
        rows = {r["id"]: r for r in _read_csv(out / "summary.csv")}
        assert rows[kept[0].id]["status"] == "done" and rows[killed[0].id]["status"] == "failed"
        kept_files = [_snapshot(out / "runs" / r.id) for r in kept]

        second = run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False)
    status = {o.run.id: o for o in second.outcomes}
    assert all(status[r.id].skipped for r in kept)
    assert [_snapshot(out / "runs" / r.id) for r in kept] == kept_files
    resumed = status[killed[0].id]
    assert resumed.status == "done" and not resumed.skipped
    assert resumed.record["resumed_from"] == 1
    assert not (killed_dir / "error.txt").exists()
    assert [status[r.id].status for r in bad] == ["failed"] * 3
    alone = run_evolution(killed[0].config, tmp_path / "alone", progress=False, figures=False)
    for name in ("best_gait.json", "history.csv"):
        assert (killed_dir / name).read_bytes() == (alone.out_dir / name).read_bytes(), name
    done = json.loads((killed_dir / "done.json").read_text(encoding="utf-8"))
    assert done["objectives"] == in_user_units(alone.objectives)
    rows = {r["id"]: r for r in _read_csv(out / "summary.csv")}
    assert [rows[r.id]["status"] for r in spec.runs] == [status[r.id].status for r in spec.runs]


def test_a_run_folder_of_another_model_version_is_kept_and_recorded_as_failed(tmp_path):
    fixed = {"population": 12, "generations": 1}
    run = parse_sweep({"fixed": fixed, "grid": {"seed": [3]}}, base_dir=REPO).runs[0]
    folder = tmp_path / run.id
    record = execute_run(run.id, run.settings, run.settings_sha256, str(folder))
    assert record["status"] == "done" and finished(run, folder) == record
    for name in ("config.json", "done.json"):  # as a run before model versions wrote them
        doc = json.loads((folder / name).read_text())
        doc.pop("model_version")
        (folder / name).write_text(json.dumps(doc))
    before = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    assert finished(run, folder) is None
    record = execute_run(run.id, run.settings, run.settings_sha256, str(folder))
    assert record["status"] == "failed"
    assert "records no model version" in record["error"]
    after = {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}
    assert {k: v for k, v in after.items() if k != "error.txt"} == before


@pytest.mark.parametrize("old_format", [None, 2])  # None: written before units were named
def test_a_finished_run_of_an_earlier_run_format_is_not_reused_and_is_kept(tmp_path, old_format):
    spec = parse_sweep({"fixed": {"population": 12, "generations": 1}, "grid": {"seed": [3, 4]}})
    out = tmp_path / "sweep"
    for run in spec.runs:
        record = execute_run(run.id, run.settings, run.settings_sha256, str(out / "runs" / run.id))
        assert record["run_format"] == 3
        assert sorted(record["objectives"]) == sorted(OBJECTIVE_COLUMNS.values())
    old = out / "runs" / spec.runs[0].id
    for name in ("done.json", "config.json"):  # run 0 as an earlier gaitbounce wrote it
        doc = json.loads((old / name).read_text())
        if old_format is None:
            del doc["run_format"]
        else:
            doc["run_format"] = old_format
        (old / name).write_text(json.dumps(doc))
    before = {p.name: p.read_bytes() for p in old.iterdir() if p.is_file()}
    result = run_sweep(spec, out, workers=1, progress=False)
    assert result.skipped == 1 and result.count("done") == 1 and result.count("failed") == 1
    failed = next(o for o in result.outcomes if o.status == "failed")
    assert failed.run.id == spec.runs[0].id and failed.error is not None
    assert f"run format {old_format or 1} (" in failed.error  # bred by another GA: not mixed in
    after = {p.name: p.read_bytes() for p in old.iterdir() if p.is_file()}
    assert {k: v for k, v in after.items() if k != "error.txt"} == before
