"""Model vs MuJoCo for a set of gaits and soils: the tables of docs/physics.md.

    python scripts/physics_table.py --gaits swimming probe results/fig6/runs/*/seed-*/best_gait.json
        [--soils hard_floor,dry_sand_lll] [--cycles 3] [--set soil_rebound=0.002] [--workers 2]

Each gait is simulated on each soil (`gaitbounce.physics.simulate`, defaults unless --set) and
compared with the quasi-static model over the steady cycles (all but the first). Prints one
markdown row per run, then for each soil and group of gaits (a run folder's kind, or the
preset) the mean over the group's gaits. Same inputs, same table.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

COLUMNS = (
    "gait",
    "soil",
    "pitch RMS (deg)",
    "peak sim / model (deg)",
    "contact sim / model (%)",
    "worst event lag (ms)",
    "advance sim / Eq. 6 (mm/cycle)",
    "tip force sim / Eq. 2 (N)",
    "tip depth sim / Eq. 1 (mm)",
    "arms below (%)",
)


def _label(item: str) -> str:
    path = Path(item)
    if path.suffix == ".json" and path.parent.name.startswith("seed-"):
        return f"{path.parent.parent.name} {path.parent.name}"
    return path.stem if path.suffix else item


def _run(job: tuple[str, str, int, dict]) -> dict:
    item, soil_key, cycles, overrides = job
    from gaitbounce.model.gait import resolve_gait
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import get_soil
    from gaitbounce.physics.report import compare
    from gaitbounce.physics.simulate import SimulationSettings, simulate

    robot = Robot.default()
    settings = SimulationSettings.from_mapping({"cycles": cycles, **overrides})
    sim = simulate(robot, resolve_gait(item, robot), get_soil(soil_key), settings)
    return {"label": _label(item), "soil": sim.soil.name, **compare(sim)["steady"]}


def _row(r: dict) -> list[str]:
    lag = r["event_lag_max_ms"]
    return [
        r["label"],
        r["soil"],
        f"{r['pitch_rms_deg']:.3f}",
        f"{r['pitch_peak_deg']:.2f} / {r['model_pitch_peak_deg']:.2f}",
        f"{100 * r['contact_fraction']:.1f} / {100 * r['model_contact_fraction']:.1f}",
        "n/a" if lag is None else f"{lag:.0f}",
        f"{r['advance_mm']:.1f} / {r['eq6_distance_mm']:.1f}",
        f"{r['tip_force_mean_n']:.2f} / {r['model_load_mean_n']:.2f}",
        f"{r['tip_depth_max_mm']:.2f} / {r['model_sinkage_max_mm']:.2f}",
        f"{100 * r['arms_below_fraction']:.0f}",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaits", nargs="+", required=True, help="presets or gait JSON files")
    parser.add_argument("--soils", default="hard_floor,dry_sand_lll")
    parser.add_argument("--cycles", type=int, default=3)
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    overrides: dict = {}
    for item in args.set:
        name, _, value = item.partition("=")
        overrides[name] = float(value)
    jobs = [(g, s, args.cycles, overrides) for s in args.soils.split(",") for g in args.gaits]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(_run, jobs))
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * len(COLUMNS))
    for r in results:
        print("| " + " | ".join(_row(r)) + " |")
    print()
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["label"].split(" seed-")[0], r["soil"]), []).append(r)
    print("| gait (mean over its runs) | soil | n | pitch RMS (deg) | advance / Eq. 6 | "
          "tip force / Eq. 2 | tip depth / Eq. 1 |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for (label, soil), rows in groups.items():

        def mean(key: str, rows: list[dict] = rows) -> float:
            return sum(r[key] for r in rows) / len(rows)

        ratio = [r["advance_mm"] / r["eq6_distance_mm"] for r in rows if r["eq6_distance_mm"] > 1]
        advance = f"{mean('advance_mm'):.1f} / {mean('eq6_distance_mm'):.1f} mm" + (
            f" ({sum(ratio) / len(ratio):.2f})" if ratio else ""
        )
        print(
            f"| {label} | {soil} | {len(rows)} | {mean('pitch_rms_deg'):.3f} | {advance} | "
            f"{mean('tip_force_mean_n'):.2f} / {mean('model_load_mean_n'):.2f} N | "
            f"{mean('tip_depth_max_mm'):.2f} / {mean('model_sinkage_max_mm'):.2f} mm |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
