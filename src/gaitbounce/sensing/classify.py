"""Terrain classification from gait-bounce spectra, and a noise-aware discriminability objective.

The classifier is the paper's (Sec. III, from its prior work): each trial's bounce is mapped to
its 128-bin spectrum F (the transform of Eq. 5); linear discriminant analysis finds the
frequency combinations that best separate the terrains; each terrain's characteristic vector is
the centroid of its training trials in that discriminant space; a new trial is assigned to the
terrain whose centroid is nearest (Euclidean distance in the discriminant space, which LDA has
whitened with respect to the within-terrain scatter). The discriminant step is scikit-learn's
`LinearDiscriminantAnalysis` with the eigen solver and Ledoit-Wolf shrinkage of the
within-terrain covariance (``shrinkage="auto"``): 128 bins against a few hundred training
trials make the plain estimate noisy (docs/classification.md measures shrinkage against the
unshrunk SVD solver on the swimming gait).

Other classifiers and features share the interface (`CLASSIFIERS`, `FEATURES`): scikit-learn's
RBF support-vector machine and k nearest neighbours on standardised features, and the spectrum
as amplitudes, log-amplitudes or power. A trial's cycles are classified one by one and vote
(ties go to the best summed score).

Training and test trials come from independent streams of one seed of the "test" seed space
(`gaitbounce.sensing.noise.trial_seed`), never from the GA's, so the classifier is always
scored on fresh trials the search never saw (`classify_gait`).

`robust_discriminability` is a discriminability objective that accounts for the noise model:
the Fisher ratio of between-soil to within-soil scatter of the spectra (`fisher_ratio`),
estimated on a few noisy trials per soil with common random numbers, for a whole population.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitbounce.errors import ConfigError, choice_text
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.sensing.blas import deterministic_blas
from gaitbounce.sensing.noise import NoiseSettings, NoisyTrials, simulate_trials, trial_seed

__all__ = [
    "CLASSIFIERS",
    "FEATURES",
    "ROBUST_SCALE",
    "ROBUST_SEED",
    "ROBUST_TRIALS",
    "ClassificationResult",
    "TerrainClassifier",
    "classify_gait",
    "classify_trials",
    "confusion_matrix",
    "feature_map",
    "fisher_ratio",
    "make_classifier",
    "robust_discriminability",
    "robust_fitness",
    "vote",
]

CLASSIFIERS = ("paper", "svm", "knn")
"""Classifiers by name: the paper's LDA + nearest centroid (default), an RBF SVM, k-NN."""

FEATURES = ("spectrum", "log", "psd")
"""Features of a cycle: the 128-bin spectrum F (rad), log10(F + LOG_FLOOR_RAD), F^2."""

LOG_FLOOR_RAD = 1e-5
"""Added to the amplitudes before the logarithm (well below any sensor's noise floor)."""

_DEGENERATE_RTOL = 1e-12

ROBUST_SCALE = 1000.0
"""Typical Fisher ratio of a good gait at the default noise (4 trials of 3 cycles per soil): the
swimming and probe presets score about 1100 and 900 at seed 0, the classification gaits of
docs/classification.md 1000-2000, 200 random genomes 36-2124 (median 353). Divide by it to
make the robust objective commensurate with the other scaled objectives."""

ROBUST_TRIALS = 4
"""Noisy trials per soil behind the robust objective ("a few": 24 spectra for 6 soils)."""

ROBUST_SEED = 0
"""Seed of the robust objective's noise draws in a GA run: fixed, so every genome of every
generation is scored on the same trials (common random numbers) and a resumed run repeats
bit for bit."""


class TerrainClassifier:
    """Spectra -> LDA space -> nearest terrain centroid (the paper's Sec. III method).

    When the training trials of every terrain are identical (no noise at all), the within-
    terrain scatter is zero and LDA is undefined; the classifier then assigns each trial to the
    nearest centroid in the raw spectral space (`method` = "centroid" instead of "lda"). So it
    does when even the Ledoit-Wolf shrunk scatter is singular (numerically), as with two
    training cycles per terrain (`classify --trials 2 --cycles 1`).

    Attributes:
        method: "lda" or "centroid" after `fit`.
        centroids: (T, d) characteristic vector of each terrain in the space trials are
            compared in (d = min(T - 1, 128) for "lda", 128 for "centroid").

    """

    def __init__(self) -> None:
        self.method: str | None = None
        self.centroids: np.ndarray | None = None
        self._lda = None

    def fit(self, x: np.ndarray, y: np.ndarray) -> TerrainClassifier:
        """Fit on training spectra.

        Args:
            x: (N, K) spectra, rad.
            y: (N,) int terrain labels in 0..T-1, every label present.

        Returns:
            self.

        Raises:
            ConfigError: shapes that do not match, a missing label, or fewer than two terrains.

        """
        x, y = _check_xy(x, y)
        n_classes = int(y.max()) + 1
        counts = np.bincount(y, minlength=n_classes)
        if n_classes < 2 or (counts == 0).any():
            raise ConfigError(
                f"training needs trials of at least two terrains labelled 0..T-1; counts {counts}"
            )
        means = np.stack([x[y == c].mean(axis=0) for c in range(n_classes)])
        within = float(np.sum((x - means[y]) ** 2))
        scale = float(np.sum(x**2)) or 1.0
        if within <= _DEGENERATE_RTOL * scale:
            self.method, self._lda, self.centroids = "centroid", None, means
            return self
        from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

        lda = LinearDiscriminantAnalysis(solver="eigen", shrinkage="auto")
        try:
            lda.fit(x, y)
        except np.linalg.LinAlgError:  # the shrunk scatter is still singular: too few cycles
            self.method, self._lda, self.centroids = "centroid", None, means
            return self
        z = lda.transform(x)
        self.method, self._lda = "lda", lda
        self.centroids = np.stack([z[y == c].mean(axis=0) for c in range(n_classes)])
        return self

    def transform(self, x: np.ndarray) -> np.ndarray:
        """Map (N, K) spectra into the comparison space, (N, d)."""
        if self.method is None:
            raise ConfigError("the classifier is not fitted; call fit first")
        x = np.asarray(x, dtype=float)
        return x if self._lda is None else self._lda.transform(x)

    def scores(self, x: np.ndarray) -> np.ndarray:
        """(N, T) score of each terrain for each trial, higher is closer: -squared distance."""
        z = self.transform(x)
        assert self.centroids is not None  # fit sets it with method, which transform checked
        return -np.sum((z[:, None, :] - self.centroids[None, :, :]) ** 2, axis=-1)

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Nearest-centroid terrain of each (N, K) spectrum, (N,) int."""
        return np.argmax(self.scores(x), axis=1)


class _SklearnClassifier:
    """A scikit-learn classifier on standardised features, with the paper classifier's API."""

    def __init__(self, name: str) -> None:
        from sklearn.neighbors import KNeighborsClassifier
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler
        from sklearn.svm import SVC

        model = (
            SVC(kernel="rbf", C=10.0, gamma="scale", decision_function_shape="ovr")
            if name == "svm"
            else KNeighborsClassifier(n_neighbors=KNN_NEIGHBOURS)
        )
        self.method = name
        self._pipeline = make_pipeline(StandardScaler(), model)

    def fit(self, x: np.ndarray, y: np.ndarray) -> _SklearnClassifier:
        x, y = _check_xy(x, y)
        self._pipeline.fit(x, y)
        return self

    def scores(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.method == "svm":
            return np.asarray(self._pipeline.decision_function(x), dtype=float)
        return np.asarray(self._pipeline.predict_proba(x), dtype=float)

    def predict(self, x: np.ndarray) -> np.ndarray:
        return np.argmax(self.scores(x), axis=1)


KNN_NEIGHBOURS = 5


def make_classifier(name: str = "paper") -> TerrainClassifier | _SklearnClassifier:
    """A fresh classifier by name (`CLASSIFIERS`), with fit(x, y), scores(x), predict(x).

    Raises:
        ConfigError: an unknown name.

    """
    if name not in CLASSIFIERS:
        raise ConfigError(choice_text("classifier", name, CLASSIFIERS))
    return TerrainClassifier() if name == "paper" else _SklearnClassifier(name)


def feature_map(spectra: np.ndarray, kind: str = "spectrum") -> np.ndarray:
    """Features of (..., 128) spectra, rad: "spectrum" (as is), "log" or "psd" (`FEATURES`).

    Raises:
        ConfigError: an unknown kind.

    """
    x = np.asarray(spectra, dtype=float)
    if kind == "spectrum":
        return x
    if kind == "log":
        return np.log10(x + LOG_FLOOR_RAD)
    if kind == "psd":
        return x * x
    raise ConfigError(choice_text("features", kind, FEATURES))


def vote(scores: np.ndarray, groups: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Majority vote of the cycles of each trial: (trial ids in order, their labels).

    Each cycle votes for its best-scoring class; a tie between classes goes to the one whose
    scores, summed over the trial's cycles, are highest.

    Args:
        scores: (N, T) per-cycle class scores (higher is better).
        groups: (N,) int trial id of each cycle.

    """
    scores = np.asarray(scores, dtype=float)
    ids, inverse = np.unique(groups, return_inverse=True)
    n_classes = scores.shape[1]
    votes = np.zeros((len(ids), n_classes))
    np.add.at(votes, (inverse, np.argmax(scores, axis=1)), 1.0)
    summed = np.zeros((len(ids), n_classes))
    np.add.at(summed, inverse, scores)
    best = votes == votes.max(axis=1, keepdims=True)
    return ids, np.argmax(np.where(best, summed, -np.inf), axis=1)


@dataclass(frozen=True)
class ClassificationResult:
    """Test-set scores of a classifier over T terrains.

    Attributes:
        accuracy: fraction of test trials assigned to their true terrain.
        per_soil_recall: (T,) fraction of each terrain's test trials recognised.
        confusion: (T, T) int counts; row = true terrain, column = predicted terrain.
        soil_names: the T terrain names.
        trials: test trials per terrain (each row of `confusion` sums to it).
        method: "lda" or "centroid" (the paper's classifier, `TerrainClassifier`), "svm" or
            "knn".
        cycle_accuracy: fraction of the test trials' single cycles classified right (before
            the vote).
        correct: (T R,) bool, each test trial right or not, in trial-id order (r T + t): the
            same trials for every gait scored with the same seed (a paired comparison).
        features: the features used (`FEATURES`).

    """

    accuracy: float
    per_soil_recall: np.ndarray
    confusion: np.ndarray
    soil_names: tuple[str, ...]
    trials: int
    method: str
    cycle_accuracy: float = float("nan")
    correct: np.ndarray | None = None
    features: str = "spectrum"

    @property
    def error(self) -> float:
        """1 - accuracy."""
        return 1.0 - self.accuracy

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (plain floats, ints and lists)."""
        return {
            "accuracy": float(self.accuracy),
            "per_soil_recall": {
                name: float(value)
                for name, value in zip(self.soil_names, self.per_soil_recall, strict=True)
            },
            "confusion": [[int(v) for v in row] for row in self.confusion],
            "soils": list(self.soil_names),
            "trials": int(self.trials),
            "chance": 1.0 / len(self.soil_names),
            "method": self.method,
            "features": self.features,
            "cycle_accuracy": float(self.cycle_accuracy),
        }


def confusion_matrix(y_true: np.ndarray, y_pred: np.ndarray, n_classes: int) -> np.ndarray:
    """(T, T) int counts, row = true class, column = predicted class (sklearn's convention)."""
    from sklearn.metrics import confusion_matrix as sk_confusion

    return sk_confusion(y_true, y_pred, labels=np.arange(n_classes)).astype(np.int64)


@deterministic_blas
def classify_trials(
    train: NoisyTrials,
    test: NoisyTrials,
    gait: int = 0,
    classifier: str = "paper",
    features: str = "spectrum",
) -> ClassificationResult:
    """Fit on `train` trials of one gait and score on `test` trials of the same gait and soils.

    The classifier learns single cycles; each test trial's cycles then vote (`vote`).

    Raises:
        ConfigError: the two sets have different soils, or an unknown classifier or features.

    """
    if train.soil_names != test.soil_names:
        raise ConfigError("training and test trials must use the same soils in the same order")
    x_train, y_train, _ = train.features(gait)
    x_test, y_test, groups = test.features(gait)
    model = make_classifier(classifier).fit(feature_map(x_train, features), y_train)
    assert model.method is not None  # set by fit
    scores = model.scores(feature_map(x_test, features))
    cycle_accuracy = float(np.mean(np.argmax(scores, axis=1) == y_test))
    ids, predicted = vote(scores, groups)
    truth = ids % len(test.soil_names)  # trial id r T + t
    n_soils = len(test.soil_names)
    confusion = confusion_matrix(truth, predicted, n_soils)
    recall = np.diag(confusion) / confusion.sum(axis=1)
    return ClassificationResult(
        accuracy=float(np.mean(predicted == truth)),
        per_soil_recall=recall,
        confusion=confusion,
        soil_names=test.soil_names,
        trials=test.trials,
        method=model.method,
        cycle_accuracy=cycle_accuracy,
        correct=predicted == truth,
        features=features,
    )


def classify_gait(
    evaluator: Evaluator,
    genome: object,
    noise: NoiseSettings,
    trials: int,
    seed: int,
    train_trials: int | None = None,
    classifier: str = "paper",
    features: str = "spectrum",
) -> ClassificationResult:
    """Train on simulated trials of one gait, test on fresh ones, report the scores.

    Seed `seed` of the "test" seed space (`trial_seed`) spawns two independent streams, one
    for the training trials and one for the test trials, so no test trial repeats a training
    trial's noise, and none repeats a trial of a GA run (those come from the "ga" space).

    Args:
        evaluator: robot, soils and settings.
        genome: one (27,) genome, degrees.
        noise: the noise settings (cycles per trial among them).
        trials: test trials per soil, >= 1.
        seed: the seed (int >= 0) in the "test" space.
        train_trials: training trials per soil, >= 2 (default: `trials`).
        classifier: `CLASSIFIERS` name (default the paper's).
        features: `FEATURES` name (default the spectrum).

    Returns:
        The `ClassificationResult` on the test trials.

    Raises:
        ConfigError: bad counts, seed, classifier or features.
        GaitError: a malformed genome.

    """
    train_trials = trials if train_trials is None else train_trials
    _check_count(trials, "trials", 1)
    _check_count(train_trials, "train_trials", 2)
    make_classifier(classifier)  # refuse a bad name before simulating
    feature_map(np.zeros(1), features)
    train_ss, test_ss = trial_seed("test", seed).spawn(2)
    evaluation = evaluator.evaluate(genome, keep_intermediates=True)
    if len(evaluation.genomes) != 1:
        raise ConfigError(f"classify_gait takes one genome, got {len(evaluation.genomes)}")
    train = simulate_trials(
        evaluator, genome, noise, train_trials, np.random.default_rng(train_ss), evaluation
    )
    test = simulate_trials(
        evaluator, genome, noise, trials, np.random.default_rng(test_ss), evaluation
    )
    return classify_trials(train, test, classifier=classifier, features=features)


@deterministic_blas
def fisher_ratio(spectra: np.ndarray) -> np.ndarray:
    """Fisher ratio of between-soil to within-soil scatter of trial spectra, per gait.

    With trial spectra x_rt (R trials, T soils), soil means m_t and grand mean m:

        J = [R sum_t |m_t - m|^2 / (T - 1)] / [sum_t sum_r |x_rt - m_t|^2 / (T (R - 1))],

    the trace form of the one-way (M)ANOVA F statistic: about 1 when the soils give the same
    spectra, large when soils differ by much more than trials of one soil do. Eq. 5 measures
    the numerator's spread alone (between consecutive soils, without noise). A gait whose
    within-soil scatter is zero scores inf when its soils differ and 0 when they do not.

    Args:
        spectra: (R, T, P, K) spectra, rad; R >= 2 trials, T >= 2 soils.

    Returns:
        (P,) dimensionless, larger is more discriminable.

    Raises:
        ConfigError: wrong shape or fewer than two trials or soils.

    """
    x = np.asarray(spectra, dtype=float)
    if x.ndim != 4 or x.shape[0] < 2 or x.shape[1] < 2:
        raise ConfigError(
            f"fisher_ratio needs spectra of shape (R >= 2, T >= 2, P, K), got {x.shape}"
        )
    n_trials, n_soils = x.shape[:2]
    means = x.mean(axis=0)  # (T, P, K)
    grand = means.mean(axis=0)  # (P, K)
    between = n_trials * np.sum((means - grand) ** 2, axis=(0, 2)) / (n_soils - 1)
    within = np.sum((x - means) ** 2, axis=(0, 1, 3)) / (n_soils * (n_trials - 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = between / within
    return np.where(between > 0, ratio, 0.0)


def robust_discriminability(
    evaluator: Evaluator,
    genomes: object,
    noise: NoiseSettings | None = None,
    trials: int = ROBUST_TRIALS,
    seed: int = ROBUST_SEED,
    evaluation: Evaluation | None = None,
) -> np.ndarray:
    """Noise-aware discriminability of a population: Fisher ratio on noisy trials (maximise).

    Every genome is measured on the same `trials` noisy trials per soil, drawn from `seed`
    (common random numbers: the same soil factors, jitter and sensor noise for every genome),
    so differences in score come from the gaits, not from the draws. Pass one seed per
    generation (or one for the whole run) to keep the GA's signal smooth.

    Args:
        evaluator: robot, soils (T >= 2) and settings.
        genomes: (P, 27) or (27,) integer genomes, degrees.
        noise: the noise settings (default `NoiseSettings()`); some noise must be on, or the
            within-soil scatter is zero and the ratio is inf.
        trials: R >= 2 noisy trials per soil.
        seed: int >= 0.
        evaluation: optional `evaluator.evaluate(genomes, keep_intermediates=True)` of these
            genomes, to avoid evaluating them twice.

    Returns:
        (P,) Fisher ratio (`fisher_ratio`), dimensionless, larger is better.

    Raises:
        ConfigError: all noise off, fewer than two trials, or a bad seed.
        GaitError: malformed genomes.

    """
    noise = NoiseSettings() if noise is None else noise
    if not isinstance(noise, NoiseSettings):
        raise ConfigError(f"noise must be NoiseSettings, got {type(noise).__name__}")
    if noise.is_zero:
        raise ConfigError(
            "robust_discriminability needs some noise (sensor, soil or timing); with none the "
            "within-soil scatter is zero"
        )
    _check_count(trials, "trials", 2)
    rng = np.random.default_rng(trial_seed("ga", seed))
    result = simulate_trials(evaluator, genomes, noise, trials, rng, evaluation)
    return fisher_ratio(result.spectra)


def robust_fitness(
    evaluator: Evaluator,
    evaluation: Evaluation,
    noise: NoiseSettings | None = None,
    trials: int = ROBUST_TRIALS,
    seed: int = ROBUST_SEED,
) -> np.ndarray:
    """The robust objective as a GA fitness to MINIMISE: -J / `ROBUST_SCALE`, (P,).

    Args:
        evaluator: the evaluator that made `evaluation`.
        evaluation: `evaluator.evaluate(genomes, keep_intermediates=True)` of the population.
        noise: the noise settings (default `NoiseSettings()`).
        trials: noisy trials per soil, >= 2.
        seed: seed of the noise draws (`ROBUST_SEED` keeps them fixed for a whole run).

    Returns:
        (P,) -J / ROBUST_SCALE, dimensionless; lower is better.

    Raises:
        ConfigError: an evaluation without intermediates, or the errors of
            `robust_discriminability`.

    """
    if not isinstance(evaluation, Evaluation):
        raise ConfigError(f"evaluation must be an Evaluation, got {type(evaluation).__name__}")
    ratio = robust_discriminability(evaluator, evaluation.genomes, noise, trials, seed, evaluation)
    return -ratio / ROBUST_SCALE


def _check_count(value: object, name: str, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")


def _check_xy(x: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    y = np.asarray(y)
    if x.ndim != 2 or y.ndim != 1 or len(x) != len(y) or not np.issubdtype(y.dtype, np.integer):
        raise ConfigError(
            f"x must be (N, K) spectra and y (N,) integer labels; got {x.shape} and {y.shape}"
        )
    if not np.isfinite(x).all():
        raise ConfigError("spectra must be finite")
    if len(y) and y.min() < 0:
        raise ConfigError("labels must be >= 0")
    return x, y.astype(np.intp)
