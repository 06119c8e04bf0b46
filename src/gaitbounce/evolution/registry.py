"""The `--objective` registry: how an evolution scores an `Evaluation` for the GA.

Each `EvolveObjective` names the fitness columns (all MINIMISED; one column = the scalar GA, two
or more = NSGA-II) and the score function. Built in: the paper's scalarisations (Eq. 5-8,
`gaitbounce.model.objectives.OBJECTIVE_SETS`), "robust" (the Fisher ratio of noisy trials,
`gaitbounce.sensing.classify.robust_fitness`), "classification" (the expected error of telling
the soils apart on noisy trials, `gaitbounce.sensing.separability`), "classification-pareto"
and "pareto". `register_objective` adds one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial

import numpy as np

from gaitbounce.errors import ConfigError
from gaitbounce.model import objectives as obj
from gaitbounce.model.evaluator import Evaluation, Evaluator

__all__ = [
    "EVOLVE_OBJECTIVES",
    "OBJECTIVE_SENSES",
    "PARETO_REFERENCE",
    "EvolveObjective",
    "register_objective",
]

OBJECTIVE_SENSES = {
    "discriminability": "max",
    "distance": "max",
    "probe": "min",
    "energy": "min",
    "efficiency": "max",
}
"""Whether each raw objective of `Evaluation.objectives` is better large or small."""

PARETO_REFERENCE = (0.0, 0.0, 10.0)
"""Hypervolume reference of the built-in fronts, in their fitness columns: no separation (0),
no forward progress (0) and 10 J per cycle (twice the most a random gait spends, 4.8 J): the
front's gaits that discriminate, walk forward and spend less than 10 J count."""


# ------------------------------------------------------------------------------ registry
@dataclass(frozen=True)
class EvolveObjective:
    """One entry of the `--objective` registry: how to score an `Evaluation` for the GA.

    Attributes:
        name: the `--objective` value.
        help: one line for `--help` and the docs.
        columns: names of the fitness columns, all MINIMISED; one column = scalar GA, two or
            more = NSGA-II (Pareto mode).
        score: `(evaluation, weights, evaluator) -> (P,)` or `(P, M)` values to minimise
            (and `seed=` when `seeded`).
        keep_intermediates: the score needs spectra / bounce arrays (slower evaluation).
        keep_samples: the score needs the per-sample contact point and load
            (`ContactSamples`, from the compiled loop; cheaper than the intermediates).
        weight_keys: objective keys the `[weights]` table may name for this entry.
        seeded: the score also takes `seed=` (the run's seed): its noisy trials then differ
            from run to run as the search does.
        reference: Pareto mode: the reference point of the front's hypervolume, one value
            per column (`gaitbounce.evolution.hypervolume`; history.csv's `hypervolume`);
            None: none recorded.
        describe: optional `fitness row (M,) -> text` of the entry's own measure in user terms
            (e.g. "Fisher ratio 8634"), shown by the progress bar beside the best gait's
            objectives; None when the fitness is only a scaled form of those objectives.

    """

    name: str
    help: str
    columns: tuple[str, ...]
    score: Callable[..., np.ndarray]
    keep_intermediates: bool = False
    keep_samples: bool = False
    weight_keys: tuple[str, ...] = ()
    seeded: bool = False
    reference: tuple[float, ...] | None = None
    describe: Callable[[np.ndarray], str] | None = None

    @property
    def pareto(self) -> bool:
        """True when the entry has several fitness columns (NSGA-II)."""
        return len(self.columns) > 1

    def fitness(
        self,
        evaluation: Evaluation,
        weights: Mapping[str, float],
        evaluator: Evaluator,
        seed: int,
    ) -> np.ndarray:
        """What the GA minimises: `score`, with every gait that does not move ranked last.

        A genome without a defined via (none bred, or none left after culling) is a pose, not
        a cycle the robot repeats: its "cycle" lasts 0 s and its spectrum is bin 0 only, the
        resting pitch, which Eq. 5 would still count. Such gaits get +inf in every column,
        behind every gait that moves (`operators.clean_fitness`: the GA's worst value).

        Returns:
            (P,) or (P, M) float, as `score`.

        """
        extra = {"seed": seed} if self.seeded else {}
        fitness = np.array(self.score(evaluation, weights, evaluator, **extra), dtype=float)
        fitness[~np.any(evaluation.genomes[:, 3:] != 0, axis=1)] = np.inf
        return fitness


EVOLVE_OBJECTIVES: dict[str, EvolveObjective] = {}
"""name -> `EvolveObjective`; `gaitbounce evolve --objective` offers every entry."""


def register_objective(entry: EvolveObjective) -> EvolveObjective:
    """Add an entry to `EVOLVE_OBJECTIVES` (a new `--objective` choice).

    Raises:
        ConfigError: the name is taken or the entry has no fitness column.

    """
    if entry.name in EVOLVE_OBJECTIVES:
        raise ConfigError(f"objective {entry.name!r} is already registered")
    if not entry.columns:
        raise ConfigError(f"objective {entry.name!r} needs at least one fitness column")
    EVOLVE_OBJECTIVES[entry.name] = entry
    return entry


def _scalar_entry(name: str, text: str) -> EvolveObjective:
    def score(
        evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator
    ) -> np.ndarray:
        return obj.scalar_fitness(evaluation.objectives, name, weights)

    return EvolveObjective(
        name=name,
        help=text,
        columns=("fitness",),
        score=score,
        weight_keys=tuple(obj.OBJECTIVE_SETS[name]),
    )


def _pareto_score(
    evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator
) -> np.ndarray:
    o = evaluation.objectives
    s = obj.OBJECTIVE_SCALES
    return np.stack(
        [
            -np.asarray(o["discriminability"]) / s["discriminability"],
            -np.asarray(o["distance"]) / s["distance"],
            np.asarray(o["energy"]) / s["energy"],
        ],
        axis=1,
    )


for _name, _text in (
    ("discriminability", "maximise Eq. 5 only (the paper's stars)"),
    ("distance", "maximise forward progress per cycle (Eq. 6)"),
    ("probe", "minimise the squared contact travel (Eq. 7): a probing gait"),
    ("energy", "minimise the energy per cycle (Eq. 8)"),
    ("efficiency", "maximise distance per energy (Eq. 6 / Eq. 8; the paper's circles)"),
    ("disc+distance", "maximise Eq. 5 and distance (the paper's triangles)"),
):
    register_objective(_scalar_entry(_name, _text))


def _robust_score(
    evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator
) -> np.ndarray:
    from gaitbounce.sensing.classify import robust_fitness

    return robust_fitness(evaluator, evaluation)


def _describe_fisher(fitness: np.ndarray) -> str:
    from gaitbounce.sensing.classify import ROBUST_SCALE

    return f"Fisher ratio {-float(fitness[0]) * ROBUST_SCALE:.4g}"


def _describe_separation(fitness: np.ndarray) -> str:
    return f"min Mahalanobis distance {-float(fitness[0]):.4g}"


register_objective(
    EvolveObjective(
        name="robust",
        help=(
            "maximise the Fisher ratio of noisy trial spectra (noise-model defaults, 4 trials "
            "per soil, common random numbers)"
        ),
        columns=("-fisher/1000",),
        score=_robust_score,
        keep_intermediates=True,
        describe=_describe_fisher,
    )
)


def _classification_score(
    evaluation: Evaluation,
    weights: Mapping[str, float],
    evaluator: Evaluator,
    seed: int = 0,
    *,
    unit: str = "trial",
    soil_model: str = "stiffness",
) -> np.ndarray:
    """-D_min of `classification_fitness` (the variants below differ in `unit`, `soil_model`)."""
    from gaitbounce.sensing.noise import NoiseSettings
    from gaitbounce.sensing.separability import classification_fitness

    noise = NoiseSettings(soil_model=soil_model)
    return classification_fitness(evaluator, evaluation, noise, seed=seed, unit=unit)


def _classification_pareto_score(
    evaluation: Evaluation, weights: Mapping[str, float], evaluator: Evaluator, seed: int = 0
) -> np.ndarray:
    o = evaluation.objectives
    s = obj.OBJECTIVE_SCALES
    separation = _classification_score(evaluation, weights, evaluator, seed)
    return np.stack(
        [
            separation,
            -np.asarray(o["distance"]) / s["distance"],
            np.asarray(o["energy"]) / s["energy"],
        ],
        axis=1,
    )


register_objective(
    EvolveObjective(
        name="classification",
        help=(
            "maximise the separation of the two closest soils for the classifier on noisy trials "
            "(Mahalanobis between trial-mean spectra; noise-model defaults, 16 trials of 3 "
            "cycles per soil, common random numbers from the run's seed)"
        ),
        columns=("-min_mahalanobis",),
        score=_classification_score,
        keep_samples=True,
        seeded=True,
        describe=_describe_separation,
    )
)
register_objective(
    EvolveObjective(
        name="classification-cycle",
        help=(
            "as classification, on single cycle spectra instead of trial means (blind to the "
            "new soil patch a walking gait reaches every cycle)"
        ),
        columns=("-min_mahalanobis_cycle",),
        score=partial(_classification_score, unit="cycle"),
        keep_samples=True,
        seeded=True,
        describe=_describe_separation,
    )
)
register_objective(
    EvolveObjective(
        name="classification-independent",
        help="as classification, with the independent-n-and-k soil model of the noise",
        columns=("-min_mahalanobis",),
        score=partial(_classification_score, soil_model="independent"),
        keep_samples=True,
        seeded=True,
        describe=_describe_separation,
    )
)
register_objective(
    EvolveObjective(
        name="classification-pareto",
        help="NSGA-II front of the classification separation vs distance vs energy",
        columns=("-min_mahalanobis", "-distance/scale", "energy/scale"),
        score=_classification_pareto_score,
        keep_samples=True,
        reference=PARETO_REFERENCE,
        seeded=True,
        describe=_describe_separation,
    )
)
register_objective(
    EvolveObjective(
        name="pareto",
        help="NSGA-II front of discriminability vs distance vs energy",
        columns=("-discriminability/scale", "-distance/scale", "energy/scale"),
        score=_pareto_score,
        reference=PARETO_REFERENCE,
    )
)
