"""Measurement noise model: noisy gait-bounce trials of gaits on soils, batched.

A *trial* is `cycles` consecutive cycles of a gait (default 3) on one soil, measured by the
bounce sensor, as a robot would crawl; its cycles are classified one by one and vote
(`gaitbounce.sensing.classify`). A gait that advances at least a fingertip diameter per cycle
(Eq. 6, `moves_to_new_soil`) sets its tip on a new patch of the soil every cycle; one that stays
put probes the same patch for the whole trial. The model layer (`Evaluator`) gives the ideal
bounce (Eq. 3, 4); a real trial differs from it in three ways, drawn from a seeded
`numpy.random.Generator` (a patch per cycle, and timing and sensor noise per cycle):

1. **Soil variability** (`soil_variability`, v; `soil_model`): no two patches of a soil are the
   same. Each trial draws its own patch:
   - ``"stiffness"`` (default): k_c and k_phi scaled by one common factor exp(v eps),
     eps ~ N(0, 1) (log-normal, coefficient of variation about v), n kept. The argument: a
     soil's exponent n is a property of its kind, fitted jointly with k from plate tests whose
     fits trade n against k along the measured range; what varies from patch to patch of one
     soil is how stiff it is. Perturbing n and k independently moves the pressure-sinkage
     curve outside the band such fits allow. Under this model the sinkage at every load scales
     by exp(-2 v eps / (2n + 1)) (Eq. 1), so a patch stays on its soil's curve shape.
   - ``"independent"``: the earlier model, n, k_c and k_phi each scaled by an independent
     Uniform(1 - v, 1 + v) factor (n capped just below 3). Eq. 1 is steep in n: +10 % on n of
     dry sand (n = 1.1) raises the sinkage under a 2 N fingertip by about a third, so at v = 0.1
     neighbouring soils overlap even with a perfect sensor (`gaitbounce.sensing.ceiling`).
   Default v = 0.10 in both: Wong's tables quote one value per soil; no within-site scatter of
   plate tests was at hand to fix v from data, so both are assumptions of the same size and the
   classify-study reports each. Rigid soils are never perturbed.
2. **Timing jitter** (`timing_jitter_s`, sigma_t in s): sample k is labelled at its nominal
   time t_k (`Trajectory.time_s`: k / f for an open gait, k T / N for a closed cycle of N
   intervals) but taken at t_k + delta_k, delta_k ~ N(0, sigma_t^2): clipped to the ends of an
   open gait, wrapped around a closed cycle (the cycle repeats, so a sample taken before the
   start reads the end of the previous cycle). The spectrum F
   (`gaitbounce.model.spectrum`) assumes uniform samples, so jitter distorts it. The bounce at the
   jittered time is read off the ideal per-trial signal by linear interpolation between its
   samples, the same piecewise-linear reading that F itself uses to resample a cycle.
   Default 2 ms: a tenth of the 20 ms sensor period at 50 Hz, typical of a sensor polled from a
   non-real-time loop.
3. **Sensor noise** (`sensor_noise_deg`, sigma in deg): white Gaussian noise added to every
   valid pitch sample (tiltmeter or visual estimate). Default 0.5 deg: a MEMS inclinometer is
   good to about 0.1-0.5 deg, a pitch estimated from video to about 1 deg; the default soils'
   bounce peaks are 4.0 to 13.6 deg on the swimming gait.

Common random numbers: the draws do not depend on the gaits. Every gait of a population sees
the same soil factors, jitter and sensor noise (broadcast over the population axis), and a
gait's draws do not depend on how many samples the other gaits of its batch have (each noise
kind has its own child stream, drawn with the sample axis first). So one seed gives every
genome of a generation the same noise, and a difference in score is a difference in gait.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from gaitbounce.errors import ConfigError, GaitbounceError, choice_text
from gaitbounce.model.bounce import bounce
from gaitbounce.model.evaluator import Evaluation, Evaluator
from gaitbounce.model.gait import validate_genomes
from gaitbounce.model.soils import Soil, eq1_arrays
from gaitbounce.model.spectrum import bounce_spectrum
from gaitbounce.settings import from_mapping as table_to_settings

__all__ = [
    "DEFAULT_CYCLES",
    "DEFAULT_SENSOR_NOISE_DEG",
    "DEFAULT_SOIL_VARIABILITY",
    "DEFAULT_TIMING_JITTER_S",
    "MAX_CYCLES",
    "MAX_SENSOR_NOISE_DEG",
    "MAX_SOIL_VARIABILITY",
    "MAX_TIMING_JITTER_S",
    "NOISE_FREE",
    "SEED_SPACES",
    "SOIL_MODELS",
    "NoiseDraws",
    "NoiseSettings",
    "NoisyTrials",
    "draw_noise",
    "moves_to_new_soil",
    "patch_coefficients",
    "perturb_soils",
    "perturbed_parameters",
    "simulate_trials",
    "trial_seed",
]

DEFAULT_SENSOR_NOISE_DEG = 0.5
"""sigma of the pitch sensor, deg (module docstring, item 3)."""

DEFAULT_SOIL_VARIABILITY = 0.10
"""v of the soil variability (item 1): the log-normal sigma of the common stiffness factor
("stiffness"), or the half-width of the uniform factors on n, k_c, k_phi ("independent")."""

DEFAULT_TIMING_JITTER_S = 0.002
"""sigma_t of the sample-time jitter, s (item 2)."""

SOIL_MODELS = ("stiffness", "independent")
"""How a trial's soil patch varies (module docstring, item 1); the first is the default."""

DEFAULT_CYCLES = 3
"""Cycles per trial (a robot crawls several cycles over one patch)."""

MAX_CYCLES = 100
MAX_SENSOR_NOISE_DEG = 1e4
"""Largest sensor noise sigma, deg."""
MAX_SOIL_VARIABILITY = 0.9
"""Largest soil variability v (a U(1 - v, 1 + v) factor stays positive)."""
MAX_TIMING_JITTER_S = 1.0
"""Largest sample-time jitter sigma, s."""

_MAX_N = 3.0 - 1e-6  # Eq. 1 has (3 - n): a perturbed exponent stays just below 3

SEED_SPACES = {"ga": 0x6A17_0B1E, "test": 0x7E57_5EED}
"""Entropy of the two seed spaces: the GA's noisy trials (objectives "robust" and
"classification") draw from "ga", every trial a gait is scored on afterwards (`classify`,
`classify-study`) from "test", so no test trial repeats a trial the search saw."""


def trial_seed(space: str, seed: int) -> np.random.SeedSequence:
    """The `SeedSequence` of seed `seed` (int >= 0) in seed space `space` ("ga" or "test").

    Raises:
        ConfigError: an unknown space or a bad seed.

    """
    if space not in SEED_SPACES:
        raise ConfigError(choice_text("seed space", space, SEED_SPACES))
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    return np.random.SeedSequence(entropy=SEED_SPACES[space], spawn_key=(int(seed),))


@dataclass(frozen=True)
class NoiseSettings:
    """How far a measured trial departs from the model (see the module docstring).

    Attributes:
        sensor_noise_deg: sigma of the white Gaussian noise on each pitch sample, deg, in
            [0, 1e4] (default 0.5).
        soil_variability: v, dimensionless, in [0, 0.9] (default 0.10): the log-normal sigma
            of the common k factor ("stiffness"), or the half-width of the independent uniform
            factors on n, k_c, k_phi ("independent").
        timing_jitter_s: sigma_t of the Gaussian jitter of each sample time, s, in [0, 1]
            (default 0.002).
        soil_model: "stiffness" (default) or "independent" (module docstring, item 1).
        cycles: cycles per trial, in 1..100 (default 3).

    Raises:
        ConfigError: a value that is not a number or lies outside its range (the message
            names the field and the range).

    """

    sensor_noise_deg: float = DEFAULT_SENSOR_NOISE_DEG
    soil_variability: float = DEFAULT_SOIL_VARIABILITY
    timing_jitter_s: float = DEFAULT_TIMING_JITTER_S
    soil_model: str = SOIL_MODELS[0]
    cycles: int = DEFAULT_CYCLES

    def __post_init__(self) -> None:
        if self.soil_model not in SOIL_MODELS:
            raise ConfigError(choice_text("soil_model", self.soil_model, SOIL_MODELS))
        c = self.cycles
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or not 1 <= c <= MAX_CYCLES:
            raise ConfigError(f"cycles must be an integer in 1..{MAX_CYCLES}, got {c!r}")
        object.__setattr__(self, "cycles", int(c))
        ranges = {
            "sensor_noise_deg": (MAX_SENSOR_NOISE_DEG, "deg"),
            "soil_variability": (MAX_SOIL_VARIABILITY, "(a fraction)"),
            "timing_jitter_s": (MAX_TIMING_JITTER_S, "s"),
        }
        for field, (high, unit) in ranges.items():
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ConfigError(f"{field} must be a number {unit}, got {value!r}")
            value = float(value)
            if not (math.isfinite(value) and 0.0 <= value <= high):
                raise ConfigError(
                    f"{field} = {value!r} {unit} is out of range; allowed [0, {high:g}]"
                )
            object.__setattr__(self, field, value)

    @property
    def sensor_noise_rad(self) -> float:
        """Sensor noise sigma on the pitch, rad."""
        return math.radians(self.sensor_noise_deg)

    def described(self) -> str:
        """One line naming every setting, for reports."""
        kind = "common log-normal k" if self.soil_model == "stiffness" else "independent n, k"
        return (
            f"sensor {self.sensor_noise_deg:g} deg, soil {self.soil_model} "
            f"({kind}, v = {self.soil_variability:g}), jitter {self.timing_jitter_s * 1000:g} ms, "
            f"{self.cycles} cycle(s) per trial"
        )

    @property
    def is_zero(self) -> bool:
        """True when every noise source is off (trials then equal the model exactly)."""
        return (
            self.sensor_noise_deg == 0 and self.soil_variability == 0 and self.timing_jitter_s == 0
        )

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]) -> NoiseSettings:
        """Build settings from a mapping (e.g. a TOML table), rejecting unknown keys.

        Raises:
            ConfigError: not a mapping, an unknown key (the valid ones are listed) or a bad value.

        """
        return table_to_settings(cls, values, "noise")


NOISE_FREE = NoiseSettings(sensor_noise_deg=0.0, soil_variability=0.0, timing_jitter_s=0.0)
"""Every noise source off: each trial reproduces the `Evaluator`'s bounce (and spectra)."""


@dataclass(frozen=True)
class NoiseDraws:
    """The random numbers of R trials on T soils with S samples (shared by every gait).

    Attributes:
        soil_factors: (R C, T, 3) multipliers of (n, k_c, k_phi) of the patch under each cycle
            (row r C + c); a gait that stays put uses its trial's first row for every cycle.
        time_offsets_s: (R * C, T, S) delta_k, s, added to each sample time of each cycle
            (cycle c of trial r is row r C + c).
        sensor_noise_rad: (R * C, T, S) noise added to each pitch sample, rad.

    """

    soil_factors: np.ndarray
    time_offsets_s: np.ndarray
    sensor_noise_rad: np.ndarray


def draw_noise(
    rng: np.random.Generator, trials: int, n_soils: int, n_samples: int, noise: NoiseSettings
) -> NoiseDraws:
    """Draw the noise of `trials` x `n_soils` trials of `noise.cycles` cycles each.

    Each noise kind has its own child stream (`rng.spawn(3)`), and the per-sample draws are
    made with the sample axis first, so the first S samples' draws are the same whatever S is:
    a gait's noise does not depend on the length of the other gaits in its batch.

    Args:
        rng: the run's generator (three child generators are spawned from it).
        trials: R >= 1.
        n_soils: T >= 1.
        n_samples: S >= 1.
        noise: the settings.

    Returns:
        The `NoiseDraws`.

    Raises:
        ConfigError: bad counts, a non-Generator rng or settings of the wrong type.

    """
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(noise, NoiseSettings):
        raise ConfigError(f"noise must be NoiseSettings, got {type(noise).__name__}")
    for value, name in ((trials, "trials"), (n_soils, "n_soils"), (n_samples, "n_samples")):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
    soil_rng, time_rng, sensor_rng = rng.spawn(3)
    v = noise.soil_variability
    rows = trials * noise.cycles
    if noise.soil_model == "stiffness":
        common = np.exp(v * soil_rng.standard_normal((rows, n_soils)))
        factors = np.stack([np.ones_like(common), common, common], axis=-1)
    else:
        factors = 1.0 + soil_rng.uniform(-v, v, size=(rows, n_soils, 3))
    offsets = time_rng.standard_normal((n_samples, rows, n_soils)) * noise.timing_jitter_s
    sensor = sensor_rng.standard_normal((n_samples, rows, n_soils)) * noise.sensor_noise_rad
    return NoiseDraws(
        soil_factors=factors,
        time_offsets_s=np.moveaxis(offsets, 0, -1),
        sensor_noise_rad=np.moveaxis(sensor, 0, -1),
    )


def perturbed_parameters(
    soils: Sequence[Soil], factors: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """n, k_c, k_phi (each (R, T)) of the patches of `perturb_soils`, and rigid (T,) bool.

    The arrays behind `perturb_soils` without building R x T `Soil` objects (rigid soils keep
    their nominal values; n is capped just below 3).

    Raises:
        ConfigError: factors of the wrong shape or not positive.

    """
    soils = list(soils)
    f = np.asarray(factors, dtype=float)
    if f.ndim != 3 or f.shape[1:] != (len(soils), 3):
        raise ConfigError(f"factors must have shape (R, {len(soils)}, 3), got {f.shape}")
    if not (np.isfinite(f).all() and (f > 0).all()):
        raise ConfigError("soil factors must be finite and > 0")
    rigid = np.array([s.rigid for s in soils])
    nominal = np.array([[s.n, s.k_c, s.k_phi] for s in soils])  # (T, 3)
    n = np.minimum(nominal[:, 0] * f[..., 0], _MAX_N)
    k_c = nominal[:, 1] * f[..., 1]
    k_phi = nominal[:, 2] * f[..., 2]
    n, k_c, k_phi = (np.where(rigid, nominal[:, i], x) for i, x in enumerate((n, k_c, k_phi)))
    return n, k_c, k_phi, rigid


def perturb_soils(soils: Sequence[Soil], factors: np.ndarray) -> list[list[Soil]]:
    """Scale n, k_c and k_phi of each soil by per-trial factors (rigid soils stay as they are).

    Args:
        soils: T nominal soils.
        factors: (R, T, 3) multipliers of (n, k_c, k_phi), > 0.

    Returns:
        R lists of T perturbed soils (same names); n is capped just below 3 (Eq. 1's domain).

    Raises:
        ConfigError: factors of the wrong shape or not positive.

    """
    soils = list(soils)
    n, k_c, k_phi, _ = perturbed_parameters(soils, factors)
    return [
        [
            soil
            if soil.rigid
            else replace(soil, n=float(n[r, t]), k_c=float(k_c[r, t]), k_phi=float(k_phi[r, t]))
            for t, soil in enumerate(soils)
        ]
        for r in range(n.shape[0])
    ]


def patch_coefficients(
    soils: Sequence[Soil], factors: np.ndarray, width_m: float, diameter_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1's (scale, exponent), each (R, T), of the patches of `perturb_soils`.

    The numbers `eq1_coefficients` gives for the soils `perturb_soils(soils, factors)` builds.
    """
    n, k_c, k_phi, rigid = perturbed_parameters(soils, factors)
    return eq1_arrays(n, k_c, k_phi, np.broadcast_to(rigid, n.shape), width_m, diameter_m)


@dataclass(frozen=True)
class NoisyTrials:
    """R measured trials of C cycles each, of P gaits on each of T soils.

    Attributes:
        bounce: (R C, T, P, S) measured pitch of each cycle, rad (zero on padding samples);
            cycle c of trial r is row r C + c.
        spectra: (R C, T, P, 128) each cycle's spectrum F, rad.
        lengths: (P,) valid samples per gait.
        soil_names: the T soil names, in order.
        noise: the settings used.
        draws: the random numbers used (shared by all P gaits).
        evaluation: the noise-free `Evaluation` (with intermediates) the trials start from.

    """

    bounce: np.ndarray
    spectra: np.ndarray
    lengths: np.ndarray
    soil_names: tuple[str, ...]
    noise: NoiseSettings
    draws: NoiseDraws
    evaluation: Evaluation

    @property
    def cycles(self) -> int:
        """C, cycles per trial."""
        return self.noise.cycles

    @property
    def trials(self) -> int:
        """R, trials per soil."""
        return int(self.spectra.shape[0]) // self.cycles

    def features(self, gait: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cycle spectra of one gait as a sample matrix for a classifier.

        Args:
            gait: index of the gait in the batch.

        Returns:
            (X, y, trial): X (R C T, 128) spectra, rad, cycle-major; y (R C T,) int soil
            index; trial (R C T,) int id of the trial (soil patch) each cycle belongs to,
            r T + t, so that a trial's cycles can vote.

        """
        x = self.spectra[:, :, gait, :]
        n_rows, n_soils = x.shape[:2]
        labels = np.tile(np.arange(n_soils), n_rows)
        trial = (np.arange(n_rows) // self.cycles)[:, None] * n_soils + np.arange(n_soils)
        return x.reshape(n_rows * n_soils, -1), labels, trial.ravel()


def simulate_trials(
    evaluator: Evaluator,
    genomes: object,
    noise: NoiseSettings,
    trials: int,
    rng: np.random.Generator,
    evaluation: Evaluation | None = None,
) -> NoisyTrials:
    """Simulate R noisy trials of every gait on every soil of the evaluator, in one batch.

    Pipeline (no loop over samples or gaits): the noise-free evaluation gives fingertip
    positions and loads (Eq. 2); the soils are perturbed per trial and Eq. 1 gives the sinkage
    of all R x T trial soils at once (`patch_coefficients`: the coefficients `sinkage_table`
    would use for each perturbed soil); Eq. 3, 4 (`bounce.bounce`) give the
    per-trial bounce; it is read at the jittered sample times, sensor noise is added to the
    valid samples, and `bounce_spectrum` gives F. With `NOISE_FREE` every trial's bounce is
    exactly the evaluator's (its spectra agree to the last bit of the transform).

    Args:
        evaluator: robot, soils (T) and settings.
        genomes: (P, 27) or (27,) integer genomes, degrees.
        noise: the noise settings.
        trials: R >= 1, trials per soil.
        rng: the run's generator; the draws come from child streams spawned from it.
        evaluation: optional `evaluator.evaluate(genomes, keep_intermediates=True)` already
            computed for these genomes (saves recomputing it).

    Returns:
        The `NoisyTrials`.

    Raises:
        ConfigError: bad settings, counts, or an evaluation without intermediates or of another
            population size.
        GaitError: malformed genomes.

    """
    if not isinstance(evaluator, Evaluator):
        raise ConfigError(f"evaluator must be an Evaluator, got {type(evaluator).__name__}")
    if evaluation is None:
        evaluation = evaluator.evaluate(genomes, keep_intermediates=True)
    elif evaluation.trajectory is None or evaluation.contact_point is None:
        raise ConfigError("evaluation must be made with keep_intermediates=True")
    elif len(evaluation.genomes) != len(validate_genomes(genomes)):
        raise ConfigError(
            f"evaluation holds {len(evaluation.genomes)} gaits but {len(validate_genomes(genomes))}"
            " genomes were given; pass the evaluation of these genomes"
        )
    traj, tip, load = evaluation.trajectory, evaluation.contact_point, evaluation.load
    assert traj is not None and tip is not None  # kept (keep_intermediates=True) or checked above
    mask, lengths = traj.mask, traj.lengths
    n_pop, n_samples = mask.shape
    soils = evaluator.soils
    n_soils = len(soils)
    draws = draw_noise(rng, trials, n_soils, n_samples, noise)
    p = evaluator.robot.params
    rows = trials * noise.cycles

    if noise.soil_variability > 0:
        scale, exponent = patch_coefficients(
            soils, draws.soil_factors, p.tip_width_m, p.tip_diameter_m
        )  # Eq. 1 per patch, as sinkage_table computes it for each perturbed soil
        sinkage = np.power(np.asarray(load) * scale[..., None, None], exponent[..., None, None])
        if not np.isfinite(sinkage).all():
            raise GaitbounceError("Eq. 1 overflowed: the load is far too large for these soils")
        still = ~moves_to_new_soil(evaluation, p.tip_diameter_m)
        if noise.cycles > 1 and still.any():  # it probes one patch: its trial's first
            first = np.repeat(np.arange(0, rows, noise.cycles), noise.cycles)
            sinkage[:, :, still] = sinkage[first][:, :, still]
    else:
        sinkage = np.broadcast_to(  # np.asarray gives the kept array itself, typed as an array
            np.asarray(evaluation.sinkage), (rows, n_soils, n_pop, n_samples)
        )
    model = evaluator.settings.bounce_model
    ideal = bounce(tip, sinkage, p.body_radius_m, p.body_length_m, model)
    ideal = np.where(mask, ideal, 0.0)  # (R C, T, P, S)

    measured = ideal
    if noise.timing_jitter_s > 0:
        measured = _read_at_jittered_times(
            ideal, lengths, draws.time_offsets_s, traj.sample_interval_s, traj.closed
        )
    if noise.sensor_noise_deg > 0:
        measured = measured + draws.sensor_noise_rad[:, :, None, :]
    if traj.closed:  # the end of a closed cycle is the next cycle's first sample, read once
        gaits = np.arange(n_pop)
        measured = np.array(np.broadcast_to(measured, (rows, n_soils, n_pop, n_samples)))
        measured[..., gaits, lengths - 1] = measured[..., gaits, 0]
    measured = np.where(mask, measured, 0.0)
    measured = np.ascontiguousarray(np.broadcast_to(measured, (rows, n_soils, n_pop, n_samples)))
    spectra = bounce_spectrum(measured, lengths)
    return NoisyTrials(
        bounce=measured,
        spectra=spectra,
        lengths=lengths,
        soil_names=evaluation.soil_names,
        noise=noise,
        draws=draws,
        evaluation=evaluation,
    )


def moves_to_new_soil(evaluation: Evaluation, tip_diameter_m: float) -> np.ndarray:
    """(P,) bool: the gait advances at least one fingertip diameter per cycle (Eq. 6).

    Such a gait sets its tip on fresh soil every cycle, so each cycle of a trial gets its own
    patch; a gait that stays put probes one patch for the whole trial.
    """
    distance = np.abs(np.asarray(evaluation.objectives["distance"], dtype=float))
    return distance >= tip_diameter_m


def _read_at_jittered_times(
    signal: np.ndarray,
    lengths: np.ndarray,
    offsets_s: np.ndarray,
    interval_s: np.ndarray,
    closed: bool,
) -> np.ndarray:
    """Linear reading of (R, T, P, S) signals at sample k + delta_k / dt.

    `interval_s` (P,) is each gait's time between samples, dt (`Trajectory.sample_interval_s`).
    An open gait's readings are clipped to its first and last samples; a closed cycle's wrap
    around its N = lengths - 1 intervals (sample N is sample 0 of the next cycle).
    """
    n_samples = signal.shape[-1]
    last = (np.maximum(lengths, 1) - 1)[None, None, :, None]  # (1, 1, P, 1)
    rate = (1.0 / np.asarray(interval_s))[None, None, :, None]
    position = np.arange(n_samples) + offsets_s[:, :, None, :] * rate  # (R, T, P, S)
    if closed:
        position = np.mod(position, np.maximum(last, 1))  # in [0, N): periodic
    else:
        position = np.clip(position, 0.0, last)
    lower = np.minimum(np.floor(position).astype(np.intp), last)
    upper = np.minimum(lower + 1, last)
    weight = position - lower
    y_lower = np.take_along_axis(signal, lower, axis=-1)
    y_upper = np.take_along_axis(signal, upper, axis=-1)
    return y_lower + weight * (y_upper - y_lower)
