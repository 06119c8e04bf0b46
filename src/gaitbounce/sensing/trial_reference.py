"""The classification objective the straightforward way: a loop over trial cycles and soils.

For tests and benchmarks (`scripts/bench_eval.py`): the same draws and the same numbers as
`gaitbounce.sensing.separability.classification_fitness`, computed one trial cycle and one soil
at a time through the public model and noise functions (`perturb_soils`, `sinkage_table`,
`bounce`, `bounce_spectrum`) and sklearn's Ledoit-Wolf covariance, vectorised only over the
population.
"""

from __future__ import annotations

import numpy as np

from gaitbounce.model.bounce import bounce
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.model.soils import sinkage_table
from gaitbounce.model.spectrum import bounce_spectrum
from gaitbounce.sensing.noise import (
    NoiseSettings,
    draw_noise,
    moves_to_new_soil,
    perturb_soils,
    trial_seed,
)
from gaitbounce.sensing.separability import (
    MAX_DISTANCE,
    min_mahalanobis,
    unsupported_fraction,
)

__all__ = ["classification_fitness_loop"]


def classification_fitness_loop(
    evaluator: Evaluator,
    evaluation: Evaluation,
    noise: NoiseSettings,
    trials: int,
    seed: int = 0,
    unit: str = "trial",
) -> np.ndarray:
    """`classification_fitness(evaluator, evaluation, noise, trials, seed, unit)`, by loops."""
    traj, tip, load = evaluation.trajectory, evaluation.contact_point, evaluation.load
    assert traj is not None and tip is not None and load is not None
    p = evaluator.robot.params
    soils = evaluator.soils
    n_pop, n_samples = traj.mask.shape
    rng = np.random.default_rng(trial_seed("ga", seed))
    draws = draw_noise(rng, trials, len(soils), n_samples, noise)
    patches = perturb_soils(soils, draws.soil_factors)
    still = ~moves_to_new_soil(evaluation, p.tip_diameter_m)
    lengths = traj.lengths
    last = (np.maximum(lengths, 1) - 1)[:, None]
    rate = (1.0 / traj.sample_interval_s)[:, None]
    gaits = np.arange(n_pop)
    rows = trials * noise.cycles
    spectra = np.empty((rows, len(soils), n_pop, 128))
    for row in range(rows):
        first = row - row % noise.cycles  # a gait that stays put keeps its trial's first patch
        for t in range(len(soils)):
            sink_row, _ = sinkage_table(load, p.tip_width_m, p.tip_diameter_m, [patches[row][t]])
            sink_first, _ = sinkage_table(
                load, p.tip_width_m, p.tip_diameter_m, [patches[first][t]]
            )
            sinkage = np.where(still[:, None], sink_first[0], sink_row[0])
            ideal = bounce(
                tip, sinkage, p.body_radius_m, p.body_length_m, evaluator.settings.bounce_model
            )
            ideal = np.where(traj.mask, ideal, 0.0)
            position = np.arange(n_samples) + draws.time_offsets_s[row, t] * rate
            if traj.closed:
                position = np.mod(position, np.maximum(last, 1))
            else:
                position = np.clip(position, 0.0, last)
            lower = np.minimum(np.floor(position).astype(np.intp), last)
            upper = np.minimum(lower + 1, last)
            weight = position - lower
            low = np.take_along_axis(ideal, lower, axis=1)
            high = np.take_along_axis(ideal, upper, axis=1)
            measured = low + weight * (high - low) + draws.sensor_noise_rad[row, t]
            if traj.closed:
                measured[gaits, lengths - 1] = measured[gaits, 0]
            spectra[row, t] = bounce_spectrum(np.where(traj.mask, measured, 0.0), lengths)
    if unit == "trial":
        spectra = spectra.reshape(trials, noise.cycles, *spectra.shape[1:]).mean(axis=1)
    fitness = -np.minimum(min_mahalanobis(spectra), MAX_DISTANCE)
    unsupported = unsupported_fraction(evaluator, evaluation)
    return np.where(unsupported > 0.0, unsupported, fitness)
