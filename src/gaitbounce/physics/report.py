"""What a simulation says about the model: the comparison, its files and its figure.

`compare` reduces a `Simulation` to the numbers of docs/physics.md (per cycle and over the
steady cycles, i.e. all but the first when there are two or more): RMS of simulated minus model
pitch, peaks, contact fractions, lift-off/touch-down timing, body advance against Eq. 6, tip
force against Eq. 2, tip depth against Eq. 1. `write_simulation` writes `simulation.csv` (one
row per record), `simulation.png` and `simulation.json` (robot, gait, settings, comparison),
each atomically and the JSON last, so that a folder with a JSON holds one complete run;
`read_simulation` reads a run back (for `gaitbounce view`), checking it as untrusted input.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from gaitbounce._version import __version__
from gaitbounce.errors import SimulationError
from gaitbounce.files import csv_text, json_text, non_finite_as_none, write_text
from gaitbounce.limits import read_text
from gaitbounce.model.evaluator import MODEL_VERSION
from gaitbounce.model.robot import Robot, robot_identity
from gaitbounce.physics.simulate import Simulation, settings_dict

__all__ = [
    "CSV_COLUMNS",
    "FILES",
    "compare",
    "contact_events",
    "plot_simulation",
    "prepare_folder",
    "read_simulation",
    "read_simulation_records",
    "write_simulation",
]

FILES = ("simulation.csv", "simulation.json", "simulation.png")
MAX_RECORD_ABS = 1e6  # the largest |value| read back in any column, in its unit
FORCE_WINDOW_S = 0.02  # tip forces are averaged over one 50 Hz sensor sample for Eq. 2
MAX_RECORD_BYTES = 256 * 1024 * 1024  # a simulation.csv of the longest run allowed (600 s)

CSV_COLUMNS = (
    "time_s",
    "cycle",
    "pitch_deg",
    "model_pitch_deg",
    "left_contact",
    "right_contact",
    "model_contact",
    "left_force_n",
    "right_force_n",
    "model_load_n",
    "left_depth_mm",
    "right_depth_mm",
    "model_sinkage_mm",
    "arms_below",
    "back_x_mm",
    "back_y_mm",
    "back_z_mm",
    "base_x_m",
    "base_y_m",
    "base_z_m",
    "base_qw",
    "base_qx",
    "base_qy",
    "base_qz",
    "left_roll_rad",
    "left_pitch_rad",
    "left_elbow_rad",
    "right_roll_rad",
    "right_pitch_rad",
    "right_elbow_rad",
    "target_roll_rad",
    "target_pitch_rad",
    "target_elbow_rad",
)


def contact_events(time_s: np.ndarray, contact: np.ndarray) -> list[tuple[float, bool]]:
    """(time, touch-down?) of each change of `contact`, at the first record after it."""
    change = np.flatnonzero(np.diff(contact.astype(int)))
    return [(float(time_s[k + 1]), bool(contact[k + 1])) for k in change]


def _event_lags(sim: Simulation, rows: np.ndarray) -> tuple[float, int, int]:
    """Largest |t_sim - t_model| over matched events in `rows`, s, and the two event counts."""
    t = sim.time_s[rows]
    model = contact_events(t, sim.model.contact[rows])
    simulated = contact_events(t, sim.tip_contact[rows, 0])
    lags = []
    for time, down in model:
        same = [ts for ts, d in simulated if d == down]
        if same:
            lags.append(min(abs(ts - time) for ts in same))
    worst = max(lags) if lags and len(model) == len(simulated) else math.inf
    return worst, len(model), len(simulated)


def _smoothed(values: np.ndarray, record_rate_hz: float) -> np.ndarray:
    """Moving average over `FORCE_WINDOW_S` (MuJoCo's rigid contacts chatter at ~200 Hz).

    Near the ends of the run the window holds fewer records and averages those only.
    """
    width = max(round(FORCE_WINDOW_S * record_rate_hz), 1)
    kernel = np.ones(width)
    counts = np.convolve(np.ones(len(values)), kernel, mode="same")
    return np.convolve(values, kernel, mode="same") / counts


def _advance(sim: Simulation, k: int) -> float:
    """Travel of the back contact point along y in cycle k, m."""
    y, t = sim.back_point_m[:, 1], sim.time_s
    return float(np.interp((k + 1) * sim.period_s, t, y) - np.interp(k * sim.period_s, t, y))


def _window(sim: Simulation, rows: np.ndarray) -> dict[str, Any]:
    """The comparison over the records `rows` (one cycle or the steady cycles)."""
    deg = math.degrees
    error = sim.pitch_rad[rows] - sim.model.pitch_rad[rows]
    force = _smoothed(sim.tip_force_n[:, 0], sim.settings.record_rate_hz)[rows]
    both = sim.model.contact[rows] & sim.tip_contact[rows, 0]
    lag, n_model, n_sim = _event_lags(sim, rows)
    load = sim.model.load_n[rows]
    return {
        "pitch_rms_deg": deg(float(np.sqrt(np.mean(error**2)))),
        "pitch_max_error_deg": deg(float(np.max(np.abs(error)))),
        "pitch_peak_deg": deg(float(sim.pitch_rad[rows].max())),
        "model_pitch_peak_deg": deg(float(sim.model.pitch_rad[rows].max())),
        "contact_fraction": float(sim.tip_contact[rows, 0].mean()),
        "model_contact_fraction": float(sim.model.contact[rows].mean()),
        "events_model": n_model,
        "events_simulated": n_sim,
        "event_lag_max_ms": 1000.0 * lag if math.isfinite(lag) else None,
        "tip_force_mean_n": float(force[both].mean()) if both.any() else 0.0,
        "model_load_mean_n": float(load[both].mean()) if both.any() else 0.0,
        "tip_depth_max_mm": 1000.0 * float(sim.tip_depth_m[rows, 0].max()),
        "model_sinkage_max_mm": 1000.0 * float(sim.model.sinkage_m[rows].max()),
        "arms_below_fraction": float(sim.arms_below[rows].mean()),
    }


def compare(sim: Simulation) -> dict[str, Any]:
    """The simulation against the model (see the module docstring); JSON-ready."""
    cycles = sim.settings.cycles
    index = sim.cycle_index
    per_cycle = []
    for k in range(cycles):
        rows = np.flatnonzero(index == k)
        window = _window(sim, rows)
        window["advance_mm"] = 1000.0 * _advance(sim, k)
        per_cycle.append({"cycle": k, **window})
    steady_cycles = list(range(1, cycles)) if cycles > 1 else [0]
    rows = np.flatnonzero(np.isin(index, steady_cycles))
    steady = _window(sim, rows)
    advance = float(np.mean([per_cycle[k]["advance_mm"] for k in steady_cycles]))
    steady["advance_mm"] = advance
    steady["eq6_distance_mm"] = 1000.0 * sim.model_distance_m
    ratio = advance / steady["eq6_distance_mm"] if abs(steady["eq6_distance_mm"]) > 1e-9 else None
    steady["advance_over_eq6"] = ratio
    x = sim.back_point_m[:, 0]
    steady["lateral_drift_mm"] = 1000.0 * float(x[-1] - x[0])
    steady["servo_error_max_deg"] = math.degrees(
        float(np.max(np.abs(sim.joints_rad[:, :3] - sim.target_rad)))
    )
    return {"steady_cycles": steady_cycles, "steady": steady, "per_cycle": per_cycle}


def _rows(sim: Simulation) -> list[list[str]]:
    """The CSV rows (fixed formats: same run, same bytes)."""
    out = []
    index = sim.cycle_index
    m = sim.model
    for r in range(len(sim.time_s)):
        values = [
            f"{sim.time_s[r]:.6f}",
            str(int(index[r])),
            f"{math.degrees(sim.pitch_rad[r]):.6f}",
            f"{math.degrees(m.pitch_rad[r]):.6f}",
            str(int(sim.tip_contact[r, 0])),
            str(int(sim.tip_contact[r, 1])),
            str(int(m.contact[r])),
            f"{sim.tip_force_n[r, 0]:.6f}",
            f"{sim.tip_force_n[r, 1]:.6f}",
            f"{m.load_n[r]:.6f}",
            f"{1000 * sim.tip_depth_m[r, 0]:.6f}",
            f"{1000 * sim.tip_depth_m[r, 1]:.6f}",
            f"{1000 * m.sinkage_m[r]:.6f}",
            str(int(sim.arms_below[r])),
            *(f"{1000 * v:.6f}" for v in sim.back_point_m[r]),
            *(f"{v:.9f}" for v in sim.base_qpos[r]),
            *(f"{v:.9f}" for v in sim.joints_rad[r]),
            *(f"{v:.9f}" for v in sim.target_rad[r]),
        ]
        out.append(values)
    return out


def prepare_folder(out_dir: str | Path) -> Path:
    """Create `out_dir` (or accept an existing folder) before a run; a file there is refused."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SimulationError(f"--out {out} exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise SimulationError(f"cannot create {out}: {err}") from err
    return out


def write_simulation(sim: Simulation, out_dir: str | Path, robot: Robot) -> dict[str, Any]:
    """Write `FILES` into `out_dir` (created); returns the JSON summary written.

    The summary is written last and an older one is removed first, so a folder whose
    `simulation.json` exists holds the CSV and figure of that same run.
    """
    out = prepare_folder(out_dir)
    (out / "simulation.json").unlink(missing_ok=True)
    summary = {
        "model_version": MODEL_VERSION,
        "gaitbounce": __version__,
        "robot": robot_identity(robot),
        "gait": {"name": sim.gait.name, "genome": [int(v) for v in sim.gait.genome]},
        "soil": {"name": sim.soil.name, "rigid": sim.soil.rigid},
        "ground": "MuJoCo rigid contact" if sim.soil.rigid else "Bekker soil (physics.ground)",
        "period_s": sim.period_s,
        "settings": settings_dict(sim.settings),
        "mujoco": sim.mujoco_version,
        "records": len(sim.time_s),
        "files": list(FILES),
        **compare(sim),
    }
    write_text(out / "simulation.csv", csv_text(CSV_COLUMNS, _rows(sim)))
    plot_simulation(sim, out / "simulation.png")
    write_text(out / "simulation.json", json_text(non_finite_as_none(summary)))
    return summary


def plot_simulation(sim: Simulation, path: str | Path) -> Path:
    """Pitch, fingertip force and body advance: simulation (solid) over the model (dashed)."""
    from gaitbounce.plots import pyplot, save_figure

    plt = pyplot()
    t = sim.time_s
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 8.0), sharex=True)
    ax = axes[0]
    ax.plot(t, np.degrees(sim.pitch_rad), color="C0", lw=1.2, label="MuJoCo")
    ax.plot(t, np.degrees(sim.model.pitch_rad), "--", color="C3", lw=1.0, label="model (Eq. 3/4)")
    ax.set_ylabel("body pitch B (deg)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{sim.gait.name} on {sim.soil.name}: simulation vs quasi-static model")
    ax = axes[1]
    force = _smoothed(sim.tip_force_n[:, 0], sim.settings.record_rate_hz)
    ax.plot(t, force, color="C0", lw=1.0, label="MuJoCo, left tip (20 ms mean)")
    ax.plot(t, sim.model.load_n, "--", color="C3", lw=1.0, label="Eq. 2 load")
    ax.set_ylabel("vertical tip force (N)")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[2]
    y = 1000.0 * (sim.back_point_m[:, 1] - sim.back_point_m[0, 1])
    ax.plot(t, y, color="C0", lw=1.2, label="MuJoCo: back contact point")
    ends = np.arange(sim.settings.cycles + 1) * sim.period_s
    ax.plot(ends, 1000.0 * sim.model_distance_m * np.arange(len(ends)), "o--", color="C3",
            lw=1.0, label="Eq. 6, per cycle")  # fmt: skip
    ax.set_ylabel("advance along y (mm)")
    ax.set_xlabel("time (s)")
    ax.legend(loc="upper left", fontsize=8)
    for a in axes:
        for end in ends[1:-1]:
            a.axvline(end, color="0.8", lw=0.8, zorder=0)
    fig.tight_layout()
    return save_figure(fig, path)


def read_simulation_records(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of a `simulation.csv`, checked (untrusted input) -> arrays by column name.

    Raises:
        SimulationError: a missing file, other columns, a non-numeric or non-finite cell, fewer
            than two rows, times that do not increase, a base quaternion not of unit length,
            or a value beyond `MAX_RECORD_ABS`.

    """
    import io

    path = Path(path)
    text = read_text(path, "simulation file", SimulationError, max_bytes=MAX_RECORD_BYTES)
    header, _, body = text.partition("\n")
    if tuple(header.strip().split(",")) != CSV_COLUMNS:
        raise SimulationError(f"{path}: not a gaitbounce simulation.csv (its header differs)")
    try:
        table = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=np.float64)
    except ValueError as err:
        raise SimulationError(f"{path}: malformed records ({err})") from err
    if table.shape[0] < 2:
        raise SimulationError(f"{path}: fewer than two records")
    if table.shape[1] != len(CSV_COLUMNS):
        raise SimulationError(f"{path}: {table.shape[1]} cells per row, expected 33")
    if not np.all(np.isfinite(table)):
        row = int(np.flatnonzero(~np.all(np.isfinite(table), axis=1))[0]) + 2
        raise SimulationError(f"{path}, line {row}: a value is not finite")
    if np.any(np.abs(table) > MAX_RECORD_ABS):
        raise SimulationError(f"{path}: a value beyond {MAX_RECORD_ABS:g}")
    if np.any(np.diff(table[:, 0]) <= 0):
        raise SimulationError(f"{path}: the times do not increase")
    quat = table[:, 20:24]
    if np.any(np.abs(np.linalg.norm(quat, axis=1) - 1.0) > 1e-6):
        raise SimulationError(f"{path}: a base quaternion is not of unit length")
    return {name: table[:, k] for k, name in enumerate(CSV_COLUMNS)}


def read_simulation(folder: str | Path) -> dict[str, Any]:
    """A `write_simulation` folder read back: {"gait", "soil", "summary", "records"}.

    The JSON names the gait (its genome, checked as any gait) and the soil (looked up in the
    shipped library); the CSV is checked by `read_simulation_records`.

    Raises:
        SimulationError: a missing or malformed file; GaitError / SoilError: a bad gait or an
            unknown soil.

    """
    import json

    from gaitbounce.model.gait import Gait
    from gaitbounce.model.soils import get_soil

    folder = Path(folder)
    path = folder / "simulation.json"
    text = read_text(path, "simulation summary", SimulationError)
    try:
        summary = json.loads(text, parse_constant=_refuse_constant)
        gait = Gait(summary["gait"]["genome"], name=str(summary["gait"]["name"]))
        soil = get_soil(str(summary["soil"]["name"]))
    except (ValueError, KeyError, TypeError, RecursionError) as err:
        raise SimulationError(f"{path}: not a gaitbounce simulation summary ({err!r})") from err
    records = read_simulation_records(folder / "simulation.csv")
    if summary.get("records") != len(records["time_s"]) or bool(summary["soil"].get("rigid")) != (
        soil.rigid
    ):
        raise SimulationError(
            f"{folder}: simulation.json and simulation.csv are not of the same run"
        )
    return {"gait": gait, "soil": soil, "summary": summary, "records": records}


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a valid JSON number")
