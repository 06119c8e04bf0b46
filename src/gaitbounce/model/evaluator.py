"""The model layer: genomes -> objective values (and the intermediate arrays behind them).

One call runs the whole pipeline of docs/design.md on a population at once: decode -> cull (or clip
to the joint limits) -> constant-speed trajectory at the sensor rate -> kinematics -> contact and
load (Eq. 2) -> Bekker sinkage per soil (Eq. 1) -> bounce (Eq. 3, 4) -> 128-bin spectra ->
objectives (Eq. 5-8). The per-sample stages run in one compiled loop per gait
(`gaitbounce.model.kernel`), the spectra as one batched FFT per chunk of gaits; with
`keep_intermediates` the numpy stage functions also return every intermediate array.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from gaitbounce.errors import ConfigError, GaitError, choice_text
from gaitbounce.limits import (
    MAX_ENERGY_J_PER_RAD,
    MIN_SAMPLES_PER_RAD,
    check_population,
    check_soil_batch,
    check_soil_count,
)
from gaitbounce.model import objectives as obj
from gaitbounce.model.bounce import BOUNCE_MODELS, bounce, contact
from gaitbounce.model.gait import (
    N_VIAS,
    Gait,
    decode_genomes,
    encode_vias,
    joint_limits_deg,
    validate_genomes,
)
from gaitbounce.model.kernel import evaluate_vias
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import MAX_SINKAGE_FRACTION, Soil, eq1_coefficients, sinkage_table
from gaitbounce.model.spectrum import SPECTRUM_BINS, cycle_spectrum
from gaitbounce.model.trajectory import (
    CYCLES,
    Trajectory,
    check_trajectory_size,
    close_vias,
    sample_trajectory,
    segment_times,
    trajectory_sampling,
)
from gaitbounce.settings import from_mapping as table_to_settings

__all__ = [
    "CONTACTS",
    "MAX_JOINT_SPEED_RAD_S",
    "MAX_SAMPLE_RATE_HZ",
    "MODEL_VERSION",
    "ContactSamples",
    "Evaluation",
    "Evaluator",
    "EvaluatorSettings",
    "kernel_constants",
]

MODEL_VERSION = 7
"""Version of what a genome evaluates to (culling, trajectory, Eq. 1-8), recorded by every run.

Runs write it into config.json, best_gait.json, pareto.json and reproduce's summary.json, and
`--resume` refuses a run of another version (`gaitbounce.evolution.config.load_run_config`).
Bump it with every change that alters a genome's culled form or its numbers at the same
settings (the noise model behind the noisy-trial objectives included). 3: closed cycles
(04dccc5) with contact at the fingertip's shape (a1d1b27), the first version recorded; runs
written before carry none (open cycles, then closed cycles with the paper's point contact).
4: the noise model's stiffness soil variability and 3-cycle trials (objectives "robust" and
"classification"). 5: a new soil patch every cycle for a gait that walks a tip diameter per
cycle, and "classification" on trial-mean spectra (-D_min). 6: the classification objectives
rank gaits whose body leaves its back edge (Eq. 2 clipped at W/2) behind all others. 7: the
classification objectives computed by the compiled path (`gaitbounce.sensing.trial_kernel`),
equal to version 6 to about 1e-12 relative (the evolved gaits of seeds 0-4 are unchanged)."""

CONTACTS = ("tip_shape", "point")
"""Where the fingertip meets the ground (`EvaluatorSettings.contact`)."""

MAX_JOINT_SPEED_RAD_S = 10.0
"""Largest joint speed omega, rad/s (`EvaluatorSettings.joint_speed_rad_s` lies in (0, 10])."""

MAX_SAMPLE_RATE_HZ = 10000.0
"""Largest sensor rate f, Hz (`EvaluatorSettings.sample_rate_hz` lies in (0, 10000])."""

_CHUNK_GAITS = 64  # gaits per pass of the compiled loop, FFT and Eq. 5 (stays in cache)


@dataclass(frozen=True)
class EvaluatorSettings:
    """Settings of the limb/terrain model and the objectives (SI units).

    Attributes:
        joint_speed_rad_s: omega, speed of the fastest-moving joint on every segment, rad/s,
            in (0, 10]. Default 1.0: half the URDF velocity limit (2 rad/s), a margin for the
            PD controller that keeps the speed constant.
        sample_rate_hz: f, bounce sensor rate, Hz, in (0, 10000], with f / omega at least
            `MIN_SAMPLES_PER_RAD` (5 samples per rad). Default 50 Hz, a typical tiltmeter /
            inclinometer output rate (and a 25 fps video at two features per frame).
        bounce_model: "geometric" (default) or "paper", the reading of Eq. 4 (see
            `gaitbounce.model.bounce`).
        contact: "tip_shape" (default): the fingertip meets the ground at the lowest point of its
            collision cylinder (`Robot.contact_point`), which decides contact and enters Eq. 2,
            3 and 4 and Eq. 6-7; "point": at the fingertip frame, the paper's point.
        cycle: "closed" (default): the trajectory returns from the last via to the start pose,
            so the gait is a cycle the robot can repeat and the bounce, its spectrum and the
            objectives are those of one period; "open": the paper's literal via list, ending at
            the last via (see `gaitbounce.model.trajectory.sample_trajectory`).
        energy_noncontact_j_per_rad: e_n of Eq. 8, J/rad, in [0, 1000] (default 0.1).
        energy_contact_j_per_rad: e_c of Eq. 8, J/rad, in [0, 1000] (default 0.4).

    Raises:
        ConfigError: a value of the wrong type or outside its range (the message names it).

    """

    joint_speed_rad_s: float = 1.0
    sample_rate_hz: float = 50.0
    bounce_model: str = "geometric"
    contact: str = "tip_shape"
    cycle: str = "closed"
    energy_noncontact_j_per_rad: float = obj.DEFAULT_ENERGY_NONCONTACT_J_PER_RAD
    energy_contact_j_per_rad: float = obj.DEFAULT_ENERGY_CONTACT_J_PER_RAD

    def __post_init__(self) -> None:
        ranges = {
            "joint_speed_rad_s": (0.0, MAX_JOINT_SPEED_RAD_S, False, "rad/s"),
            "sample_rate_hz": (0.0, MAX_SAMPLE_RATE_HZ, False, "Hz"),
            "energy_noncontact_j_per_rad": (0.0, MAX_ENERGY_J_PER_RAD, True, "J/rad"),
            "energy_contact_j_per_rad": (0.0, MAX_ENERGY_J_PER_RAD, True, "J/rad"),
        }
        for field, (low, high, closed, unit) in ranges.items():
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"{field} must be a number in {unit}, got {value!r}")
            value = float(value)
            above = value >= low if closed else value > low
            if not (math.isfinite(value) and above and value <= high):
                bracket = "[" if closed else "("
                raise ConfigError(
                    f"{field} = {value!r} {unit} is out of range; allowed {bracket}{low:g}, "
                    f"{high:g}]"
                )
            object.__setattr__(self, field, value)
        per_rad = self.sample_rate_hz / self.joint_speed_rad_s
        if per_rad < MIN_SAMPLES_PER_RAD:
            raise ConfigError(
                f"sample_rate_hz / joint_speed_rad_s = {per_rad:.3g} samples per rad of joint "
                f"motion is too coarse to see the gait; at least {MIN_SAMPLES_PER_RAD:g} "
                "(gaitbounce.limits.MIN_SAMPLES_PER_RAD): raise the rate or lower the speed"
            )
        if self.bounce_model not in BOUNCE_MODELS:
            raise ConfigError(choice_text("bounce_model", self.bounce_model, BOUNCE_MODELS))
        if self.cycle not in CYCLES:
            raise ConfigError(choice_text("cycle", self.cycle, CYCLES))
        if self.contact not in CONTACTS:
            raise ConfigError(choice_text("contact", self.contact, CONTACTS))

    @property
    def closed(self) -> bool:
        """True when gaits are evaluated as closed cycles."""
        return self.cycle == "closed"

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]) -> EvaluatorSettings:
        """Build settings from a mapping (e.g. a TOML table), rejecting unknown keys.

        Raises:
            ConfigError: not a mapping, an unknown key (the valid ones are listed) or a bad value.

        """
        return table_to_settings(cls, values, "evaluator")


@dataclass(frozen=True)
class ContactSamples:
    """Per-sample contact data of P gaits from the compiled loop (`keep_samples=True`).

    What the noisy-trial objectives need, without the intermediates' padded kinematics.

    Attributes:
        tip_y_m, tip_z_m: (P, S) the contact point's y and z in the body frame, m.
        load_n: (P, S) fingertip load, N (Eq. 2), zero off contact.
        lengths: (P,) valid samples per gait (padding after them is zero).
        sample_interval_s: (P,) time between samples, s (`Trajectory.sample_interval_s`).
        closed: True for closed cycles (the last valid sample is the first again).

    """

    tip_y_m: np.ndarray
    tip_z_m: np.ndarray
    load_n: np.ndarray
    lengths: np.ndarray
    sample_interval_s: np.ndarray
    closed: bool

    @property
    def mask(self) -> np.ndarray:
        """(P, S) bool: the valid samples."""
        return np.arange(self.tip_y_m.shape[1]) < self.lengths[:, None]


@dataclass(frozen=True)
class Evaluation:
    """Result of `Evaluator.evaluate` for P gaits and T soils.

    Attributes:
        objectives: (P,) arrays keyed "discriminability" (rad^2), "distance" (m),
            "probe" (m^2), "energy" (J), "efficiency" (m/J).
        genomes: (P, 27) the genomes as evaluated (after culling and clipping).
        soil_names: names of the T soils, in order.
        invalid_samples: (T, P) int, samples of one cycle on which a soil's sinkage exceeds
            Eq. 1's range (s > D/2 on a contact sample); a pair of consecutive soils with any
            adds 0 to Eq. 5 (`objectives.discriminability`).
        vias: (P, 9, 3) rad, when intermediates were kept (else None); a closed cycle returns
            from the last one to via 0.
        trajectory: the sampled `Trajectory` (q (P, S, 3), mask, lengths, times); for a closed
            cycle the last valid sample is the start again.
        fingertip: (P, S, 3) m, the fingertip frame; contact_point: (P, S, 3) m, where it meets
            the ground (`EvaluatorSettings.contact`), whose y and z enter Eq. 2-4 and 6-7;
            center_of_mass: (P, S, 3) m (zeros on padding samples).
        contact: (P, S) bool alpha; load: (P, S) N per fingertip (Eq. 2), zero off contact.
        sinkage: (T, P, S) m (Eq. 1), zero off contact; bounce: (T, P, S) rad (Eq. 3, 4);
        spectra: (T, P, 128) rad.
        samples: the `ContactSamples`, when asked for (`keep_samples`).

    """

    objectives: dict[str, np.ndarray]
    genomes: np.ndarray
    soil_names: tuple[str, ...]
    invalid_samples: np.ndarray
    vias: np.ndarray | None = None
    trajectory: Trajectory | None = None
    fingertip: np.ndarray | None = None
    contact_point: np.ndarray | None = None
    center_of_mass: np.ndarray | None = None
    contact: np.ndarray | None = None
    load: np.ndarray | None = None
    sinkage: np.ndarray | None = None
    bounce: np.ndarray | None = None
    spectra: np.ndarray | None = None
    samples: ContactSamples | None = None

    def row(self, index: int) -> dict[str, float]:
        """Objective values of gait `index` as plain floats."""
        return {key: float(value[index]) for key, value in self.objectives.items()}

    def _single(self, what: str) -> int:
        if self.trajectory is None:
            raise GaitError(f"{what} needs an evaluation with intermediates (evaluate_gait)")
        if len(self.genomes) != 1:
            raise GaitError(
                f"{what} is defined for one gait; this evaluation holds {len(self.genomes)}"
            )
        return int(self.trajectory.lengths[0])

    @property
    def joint_trajectory_rad(self) -> np.ndarray:
        """(samples, 3) left-arm joint angles of the one gait evaluated, rad.

        One cycle at the sample times `trajectory.time_s[0]`; for a closed cycle the last row is
        the end of the cycle and equals the first (the sample after the last is the first).
        """
        n = self._single("joint_trajectory_rad")
        assert self.trajectory is not None
        return self.trajectory.q[0, :n]

    @property
    def bounce_rad(self) -> np.ndarray:
        """(soils, samples) gait bounce B of the one gait evaluated on each soil, rad (Eq. 4)."""
        n = self._single("bounce_rad")
        assert self.bounce is not None
        return self.bounce[:, 0, :n]


class Evaluator:
    """Maps genomes to objective values: robot + soils + settings, the GA's only model call.

    Args:
        robot: the robot.
        soils: T >= 2 soils, in the order Eq. 5 compares them (consecutive pairs).
        settings: `EvaluatorSettings`; default settings when None.
        cull: optional `genomes (P, 27) -> genomes (P, 27)` applied before fitness (e.g. the
            collision culling agents). Without it, absolute via angles beyond the joint limits
            are clipped to the limits (whole degrees, see `joint_limits_deg`) and the clipped
            genomes are the ones evaluated and returned; clipping is also applied after `cull`,
            as a safety net.

    Raises:
        ConfigError: fewer than two soils, more than `gaitbounce.limits.MAX_SOILS`, a non-Soil
            item, or settings of the wrong type.

    """

    def __init__(
        self,
        robot: Robot,
        soils: Sequence[Soil],
        settings: EvaluatorSettings | None = None,
        cull: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        soils = tuple(soils)
        if len(soils) < 2 or not all(isinstance(s, Soil) for s in soils):
            raise ConfigError(
                f"the evaluator needs at least two Soil objects (Eq. 5 compares consecutive "
                f"soils), got {len(soils)}"
            )
        check_soil_count(len(soils))
        settings = EvaluatorSettings() if settings is None else settings
        if not isinstance(settings, EvaluatorSettings):
            raise ConfigError(f"settings must be EvaluatorSettings, got {type(settings).__name__}")
        self.robot = robot
        self.soils = soils
        self.settings = settings
        self.cull = cull
        self._lower_deg, self._upper_deg = joint_limits_deg(robot)
        self._constants = kernel_constants(robot, soils, settings)

    def clip_to_limits(self, genomes: np.ndarray) -> np.ndarray:
        """Clip each absolute via angle to the joint limits and re-encode, (P, 27) int."""
        vias = np.cumsum(genomes.reshape(-1, N_VIAS + 1, 3), axis=1)
        return encode_vias(np.clip(vias, self._lower_deg, self._upper_deg))

    def evaluate(
        self, genomes: object, keep_intermediates: bool = False, keep_samples: bool = False
    ) -> Evaluation:
        """Evaluate a population of genomes on every soil.

        Args:
            genomes: (P, 27) or (27,) integers, degrees; a 1-D genome is a batch of one.
            keep_intermediates: also return vias, trajectory, kinematics, contact, load,
                sinkage, bounce and spectra (memory grows with T x P x S).
            keep_samples: also return the compiled loop's per-sample contact point and load
                (`ContactSamples`: 6 x P x S numbers while it is built, 3 x P x S kept; no
                second kinematic pass). The padded-batch limits apply as with intermediates.

        Returns:
            The `Evaluation`.

        Raises:
            GaitError: malformed or empty genomes, or a cull function that returns a wrong shape.
            ConfigError: the batch exceeds a limit of `gaitbounce.limits` (gaits per call,
                samples per gait, the (T, P, 128) spectra and, with `keep_intermediates`, the
                padded (P, S) and (T, P, S) arrays), checked before any array is allocated.

        """
        g = validate_genomes(genomes)
        if len(g) == 0:
            raise GaitError("genomes is empty: evaluate needs at least one gait, shape (P, 27)")
        check_population(len(g))
        if self.cull is not None:
            culled = validate_genomes(self.cull(g), "genomes returned by cull")
            if culled.shape != g.shape:
                raise GaitError(f"cull must return shape {g.shape}, got {culled.shape}")
            g = culled
        g = self.clip_to_limits(g)
        s = self.settings
        vias = decode_genomes(g)
        path = close_vias(vias) if s.closed else vias
        check_trajectory_size(
            path,
            s.joint_speed_rad_s,
            s.sample_rate_hz,
            len(self.soils),
            closed=s.closed,
            padded=keep_intermediates or keep_samples,
        )
        check_soil_batch(len(self.soils) * len(g) * SPECTRUM_BINS, "spectra (T x P x 128)")
        # The compiled loop (gaitbounce.model.kernel) in chunks that stay in cache: trajectory,
        # kinematics, Eq. 1-4 and 6-8 per sample, then each soil's cycle resampled and
        # transformed (Eq. 5's F).
        n_soils, n_pop = len(self.soils), len(g)
        samples = None
        if keep_samples:
            lengths, interval = trajectory_sampling(
                segment_times(path, s.joint_speed_rad_s)[2], s.sample_rate_hz, s.closed
            )
            per_sample = np.zeros((n_pop, int(lengths.max()), 3))
        spectra = np.empty((n_soils, n_pop, SPECTRUM_BINS))
        sums = np.empty((n_pop, 3))
        disc = np.empty(n_pop)
        invalid = np.empty((n_soils, n_pop), dtype=np.int64)
        for start in range(0, n_pop, _CHUNK_GAITS):
            part = slice(start, start + _CHUNK_GAITS)
            cycles, sums[part], invalid[:, part] = evaluate_vias(
                path[part], self._constants, per_sample[part] if keep_samples else None
            )
            spectra[:, part] = cycle_spectrum(cycles)
            valid = obj.valid_pairs(invalid[:, part])
            disc[part] = obj.discriminability(spectra[:, part], valid)
        values = {
            "discriminability": disc,
            "distance": sums[:, 0],
            "probe": sums[:, 1],
            "energy": sums[:, 2],
            "efficiency": obj.efficiency(sums[:, 0], sums[:, 2]),
        }
        names = tuple(soil.name for soil in self.soils)
        if keep_samples:
            samples = ContactSamples(
                tip_y_m=np.ascontiguousarray(per_sample[..., 0]),
                tip_z_m=np.ascontiguousarray(per_sample[..., 1]),
                load_n=np.ascontiguousarray(per_sample[..., 2]),
                lengths=lengths,
                sample_interval_s=interval,
                closed=s.closed,
            )
        if not keep_intermediates:
            return Evaluation(
                objectives=values,
                genomes=g,
                soil_names=names,
                invalid_samples=invalid,
                samples=samples,
            )
        full = self._with_intermediates(values, g, names, invalid, vias, spectra)
        return full if samples is None else replace(full, samples=samples)

    def _with_intermediates(
        self,
        values: dict[str, np.ndarray],
        g: np.ndarray,
        names: tuple[str, ...],
        invalid: np.ndarray,
        vias: np.ndarray,
        spectra: np.ndarray,
    ) -> Evaluation:
        """The Evaluation with the model's intermediate arrays, from the numpy stage functions.

        They are the documented model (robot, bounce, soils, objectives); the objective values
        and spectra stay those of the compiled loop (equal to ~1e-15, tests/test_kernel.py).
        """
        p = self.robot.params
        s = self.settings
        traj = sample_trajectory(vias, s.joint_speed_rad_s, s.sample_rate_hz, s.cycle)
        n_pop, n_samples = traj.mask.shape
        # Kinematics on valid samples only, soil terms on contact samples only (flat indices);
        # padding and off-contact samples keep zero load, sinkage and bounce.
        flat = np.flatnonzero(traj.mask)
        q_v = traj.q.reshape(-1, 3)[flat]
        frame_v, com_v = self.robot.tip_and_center_of_mass(q_v)
        tip_v = self.robot.contact_point(q_v, s.contact == "tip_shape")
        touch = contact(tip_v, p.body_radius_m)  # alpha on the valid samples
        in_contact = flat[touch]
        tip_c = tip_v[touch]
        load_c = self.robot.load_from_points(tip_c, com_v[touch])  # Eq. 2
        sink_c, _ = sinkage_table(load_c, p.tip_width_m, p.tip_diameter_m, self.soils)  # Eq. 1
        b_c = bounce(tip_c, sink_c, p.body_radius_m, p.body_length_m, s.bounce_model)
        n_soils = len(self.soils)
        b = np.zeros((n_soils, n_pop * n_samples))
        b[:, in_contact] = b_c  # Eq. 3, 4
        b = b.reshape(n_soils, n_pop, n_samples)
        alpha = np.zeros(n_pop * n_samples, dtype=bool)
        alpha[in_contact] = True
        alpha = alpha.reshape(n_pop, n_samples)

        def padded(
            values_v: np.ndarray, index: np.ndarray, lead: tuple[int, ...] = ()
        ) -> np.ndarray:
            full = np.zeros((*lead, n_pop * n_samples, *values_v.shape[len(lead) + 1 :]))
            full[(slice(None),) * len(lead) + (index,)] = values_v
            return full.reshape(*lead, n_pop, n_samples, *values_v.shape[len(lead) + 1 :])

        return Evaluation(
            objectives=values,
            genomes=g,
            soil_names=names,
            invalid_samples=invalid,
            vias=vias,
            trajectory=traj,
            fingertip=padded(frame_v, flat),
            contact_point=padded(tip_v, flat),
            center_of_mass=padded(com_v, flat),
            contact=alpha,
            load=padded(load_c, in_contact),
            sinkage=padded(sink_c, in_contact, (n_soils,)),
            bounce=b,
            spectra=spectra,
        )

    def evaluate_gait(self, gait: Gait) -> Evaluation:
        """Evaluate one gait, keeping the intermediate arrays (a batch of one)."""
        if not isinstance(gait, Gait):
            raise GaitError(f"evaluate_gait needs a Gait, got {type(gait).__name__}")
        return self.evaluate(gait.genome, keep_intermediates=True)


def kernel_constants(
    robot: Robot, soils: Sequence[Soil], settings: EvaluatorSettings
) -> dict[str, object]:
    """The constant arguments of the compiled loop (`kernel.evaluate_vias`), SI units.

    The robot's arm chain (`Robot.chain_constants`), body and fingertip sizes, half its weight
    (Eq. 2), each soil's Eq. 1 coefficients, and the settings of the trajectory, Eq. 4 and Eq. 8.
    """
    p = robot.params
    scale, exponent = eq1_coefficients(tuple(soils), p.tip_width_m, p.tip_diameter_m)
    chain = {k: v for k, v in robot.chain_constants().items() if k != "elbow_frame"}
    chain["contact_radius"] = robot.tip_radius_m
    chain["point_contact"] = settings.contact == "point"
    return {
        "speed": float(settings.joint_speed_rad_s),
        "rate": float(settings.sample_rate_hz),
        "closed": settings.closed,
        **chain,
        "body_radius": p.body_radius_m,
        "body_length": p.body_length_m,
        "max_sinkage": MAX_SINKAGE_FRACTION * p.tip_diameter_m,
        "half_weight": 0.5 * p.weight_n,
        "soil_scale": np.array(scale, dtype=np.float64),
        "soil_exponent": np.array(exponent, dtype=np.float64),
        "paper_model": settings.bounce_model == "paper",
        "e_noncontact": float(settings.energy_noncontact_j_per_rad),
        "e_contact": float(settings.energy_contact_j_per_rad),
        "arms": 2.0,
    }
