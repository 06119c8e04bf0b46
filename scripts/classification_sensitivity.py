"""How much the classification results rest on the soil variability v: the table of
docs/classification.md.

    python scripts/classification_sensitivity.py \
        --gaits swimming results/classification/seed-0/best_gait.json \
        [--values 0.05,0.1,0.2] [--seeds 0 1 2 3 4] [--trials 100]

For each soil model ("stiffness", "independent") and each v, prints one markdown row: the
ceilings for a gait that stays on one patch and for one that walks onto a new patch every cycle
(`gaitbounce.sensing.ceiling`), then each gait's test accuracy (the paper's classifier at the
default sensor noise and jitter, mean over the test seeds, `trials` training and test trials per
soil and seed). Same inputs, same table.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np


def main(argv: list[str] | None = None) -> int:
    from gaitbounce.model.evaluator import Evaluator
    from gaitbounce.model.gait import resolve_gait
    from gaitbounce.model.robot import Robot
    from gaitbounce.model.soils import default_soils
    from gaitbounce.sensing.ceiling import ceiling_accuracy
    from gaitbounce.sensing.classify import classify_gait
    from gaitbounce.sensing.noise import NoiseSettings

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaits", nargs="+", required=True, help="presets or gait JSON files")
    parser.add_argument("--values", default="0.05,0.1,0.2", help="soil variabilities v")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--trials", type=int, default=100)
    args = parser.parse_args(argv)
    robot = Robot.default()
    evaluator = Evaluator(robot, default_soils())
    gaits = [resolve_gait(item, robot) for item in args.gaits]
    values = [float(v) for v in args.values.split(",")]
    names = " | ".join(args.gaits)
    print(f"| soil model | v | ceiling, one patch | ceiling, walking | {names} |")
    print("|---|---:|---:|---:|" + "---:|" * len(gaits))
    for model in ("stiffness", "independent"):
        for v in values:
            noise = replace(NoiseSettings(), soil_model=model, soil_variability=v)
            one = ceiling_accuracy(robot, evaluator.soils, noise)["accuracy"]
            walking = ceiling_accuracy(robot, evaluator.soils, noise, patches=noise.cycles)
            cells = []
            for gait in gaits:
                accuracy = [
                    classify_gait(evaluator, gait.genome, noise, args.trials, seed).accuracy
                    for seed in args.seeds
                ]
                cells.append(f"{np.mean(accuracy):.3f}")
            print(
                f"| {model} | {v:g} | {one:.3f} | {walking['accuracy']:.3f} | "
                + " | ".join(cells)
                + " |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
