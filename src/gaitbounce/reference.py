"""A slow, plain reference of the evaluation: one gait, one sample, one Pinocchio call at a time.

This is the yardstick for the batched fast path (`Evaluator` with `collision.make_culler`): tests
hold the two to the same objective values on seeded batches, and `scripts/bench_eval.py` times
both in one process. Nothing here is vectorised over gaits or samples; every pose goes through
`pin.forwardKinematics` / `pin.centerOfMass`, and culling calls `pin.computeCollisions` on the
exact agent's geometry (forearm capsules, SRDF pairs, `enable_contact = True`) per pose.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from gaitbounce.model.evaluator import EvaluatorSettings
from gaitbounce.model.gait import N_VIAS, joint_limits_deg
from gaitbounce.model.robot import Robot
from gaitbounce.model.soils import Soil, bekker_sinkage
from gaitbounce.model.spectrum import N_RESAMPLE, SPECTRUM_BINS

__all__ = ["NaiveEvaluator"]


class NaiveEvaluator:
    """Per-gait, per-sample evaluation with Pinocchio calls (the same maths as `Evaluator`).

    Args:
        robot: the robot.
        soils: the soils, in Eq. 5 order.
        settings: evaluator settings (default when None); the "geometric" bounce model only.
        cull: run the exact agent with the swept check (`collision.cull_genomes` semantics).
        step_deg: largest joint change between swept-check poses, deg (default: the fast path's
            `collision.DEFAULT_STEP_DEG`).

    """

    def __init__(
        self,
        robot: Robot,
        soils: Sequence[Soil],
        settings: EvaluatorSettings | None = None,
        cull: bool = True,
        step_deg: float | None = None,
    ) -> None:
        from gaitbounce.collision.exact import DEFAULT_STEP_DEG, capsule_geometry_model

        self.robot = robot
        self.soils = tuple(soils)
        self.settings = settings or EvaluatorSettings()
        if self.settings.bounce_model != "geometric":
            raise NotImplementedError("the reference implements the geometric bounce model only")
        self.cull = cull
        self.step_deg = DEFAULT_STEP_DEG if step_deg is None else step_deg
        self.geometry = capsule_geometry_model(robot)
        self.geometry_data = pin.GeometryData(self.geometry)
        for request in self.geometry_data.collisionRequests:
            request.enable_contact = True
        self.data = robot.model.createData()
        self.tip_id = robot.frame_id("left_fingertip")
        self.tip_geometry = robot.collision_model
        self.tip_geometry_data = self.tip_geometry.createData()
        self.tip_cylinder = self.tip_geometry.getGeometryId("left_fingertip_link_0")
        self.lower, self.upper = joint_limits_deg(robot)

    # ------------------------------------------------------------------ culling
    def collides(self, q_deg: Sequence[float]) -> bool:
        """Exact verdict for one pose (deg) by `pin.computeCollisions`."""
        full = self.robot.full_configuration(np.radians(np.asarray(q_deg, dtype=float)))
        return bool(
            pin.computeCollisions(
                self.robot.model, self.data, self.geometry, self.geometry_data, full, True
            )
        )

    def motion_collides(self, start_deg: np.ndarray, end_deg: np.ndarray) -> bool:
        """Whether an interior sample of the straight motion start -> end (deg) collides."""
        delta = end_deg - start_deg
        n = max(math.ceil(np.max(np.abs(delta)) / self.step_deg - 1e-9), 1)
        return any(self.collides(start_deg + delta * (i / n)) for i in range(1, n))

    def cull_genome(self, genome: Sequence[int]) -> np.ndarray:
        """Walk the vias in order; zero each delta whose pose or motion collides (IV.C).

        For a closed cycle, then zero the last kept delta while the return to the start collides.
        """
        out = np.array(genome, dtype=np.int64)
        start = out[:3].astype(float)
        last = start.copy()
        kept = []
        for k in range(N_VIAS):
            delta = out[3 + 3 * k : 6 + 3 * k].astype(float)
            if not delta.any():
                continue
            target = last + delta
            bad = bool(np.any(target < self.lower) or np.any(target > self.upper))
            bad = bad or self.collides(target) or self.motion_collides(last, target)
            if bad:
                out[3 + 3 * k : 6 + 3 * k] = 0
            else:
                last = target
                kept.append(k)
        while self.settings.closed and kept and self.motion_collides(last, start):
            k = kept.pop()
            last = last - out[3 + 3 * k : 6 + 3 * k]
            out[3 + 3 * k : 6 + 3 * k] = 0
        return out

    # ------------------------------------------------------------------ evaluation
    def samples(self, genome: np.ndarray) -> list[np.ndarray]:
        """Joint angles (rad) at each sensor sample of one cycle at constant joint speed.

        Open: t_i = i / f for i = 0..floor(T f). Closed: back to the start, t_i = i T / N for
        i = 0..N with N = round(T f) (at least 1), the last sample being the start.
        """
        s = self.settings
        vias = np.radians(np.cumsum(np.asarray(genome, float).reshape(N_VIAS + 1, 3), axis=0))
        if s.closed:
            vias = np.vstack([vias, vias[:1]])
        durations = [
            float(np.max(np.abs(vias[k + 1] - vias[k]))) / s.joint_speed_rad_s
            for k in range(len(vias) - 1)
        ]
        total = sum(durations)
        if s.closed:
            periods = max(math.floor(total * s.sample_rate_hz + 0.5), 1)
            times = [total * (i / periods) for i in range(periods + 1)]
        else:
            times = [
                i / s.sample_rate_hz for i in range(math.floor(total * s.sample_rate_hz + 1e-9) + 1)
            ]
        out = []
        for i, t in enumerate(times):
            start = 0.0
            q = vias[-1]
            for k, dur in enumerate(durations):
                if dur > 0 and t < start + dur:
                    q = vias[k] + (t - start) / dur * (vias[k + 1] - vias[k])
                    break
                start += dur
            out.append(vias[0] if s.closed and i == len(times) - 1 else q)
        return out

    def contact_point(self) -> np.ndarray:
        """Where the left fingertip meets the ground, m, after `pin.forwardKinematics`.

        "point": the fingertip frame. "tip_shape": the lowest point of the fingertip's collision
        cylinder placed by `pin.updateGeometryPlacements`: centre c, unit axis a, half length h,
        radius rho; the lower cap's centre c - sign(a_z) h a, then rho along the downward
        direction perpendicular to a.
        """
        model, data = self.robot.model, self.data
        pin.updateFramePlacements(model, data)
        if self.settings.contact == "point":
            return data.oMf[self.tip_id].translation.copy()
        pin.updateGeometryPlacements(model, data, self.tip_geometry, self.tip_geometry_data)
        placed = self.tip_geometry_data.oMg[self.tip_cylinder]
        cylinder = self.tip_geometry.geometryObjects[self.tip_cylinder].geometry
        axis, point = placed.rotation[:, 2], placed.translation.copy()
        point -= np.sign(axis[2]) * cylinder.halfLength * axis
        down = np.array([0.0, 0.0, -1.0]) + axis[2] * axis  # -e_z without its part along a
        if np.linalg.norm(down) > 1e-12:
            point += cylinder.radius * down / np.linalg.norm(down)
        return point

    def evaluate_one(self, genome: Sequence[int]) -> dict[str, float]:
        """Objective values of one genome (culled first when `cull`), as plain floats."""
        g = self.cull_genome(genome) if self.cull else np.asarray(genome, np.int64)
        g = np.cumsum(g.reshape(N_VIAS + 1, 3), axis=0)
        g = np.clip(g, self.lower, self.upper)
        g = np.concatenate([g[:1], np.diff(g, axis=0)]).ravel()
        p = self.robot.params
        r, length = p.body_radius_m, p.body_length_m
        mg = p.total_mass_kg * p.gravity_m_s2
        model, data = self.robot.model, self.data
        qs = self.samples(g)
        tips, alpha = [], []
        bounce: list[list[float]] = [[] for _ in self.soils]
        beyond = [0 for _ in self.soils]  # samples of one cycle beyond Eq. 1's range (s > D/2)
        one_cycle = len(qs) - 1 if self.settings.closed else len(qs)
        for index, q in enumerate(qs):
            full = self.robot.full_configuration(q)
            pin.forwardKinematics(model, data, full)
            tip = self.contact_point()
            com = pin.centerOfMass(model, data, full)
            touch = bool(tip[2] < -r)
            tips.append(tip)
            alpha.append(touch)
            load = min(max(0.5 * mg * (com[1] + length) / (tip[1] + length), 0.0), mg / 2)
            for t, soil in enumerate(self.soils):
                if not touch:
                    bounce[t].append(0.0)
                    continue
                sink = float(bekker_sinkage(load, p.tip_width_m, p.tip_diameter_m, soil))
                if sink > 0.5 * p.tip_diameter_m and index < one_cycle:
                    beyond[t] += 1
                lever = max(length + tip[1], 1e-3)
                bounce[t].append(math.atan(max(-r - tip[2] - sink, 0.0) / lever))
        spectra = [_spectrum(curve) for curve in bounce]
        pairs = [
            float(np.sum((spectra[t + 1] - spectra[t]) ** 2))
            if beyond[t] == beyond[t + 1] == 0
            else 0.0
            for t in range(len(spectra) - 1)
        ]
        disc = float(np.mean(pairs))
        dist = 0.0
        phases: list[float] = []  # fingertip travel |dy| of each contact phase (Eq. 7)
        in_phase = False
        rotation = {True: 0.0, False: 0.0}
        for k in range(1, len(qs)):
            both = alpha[k] and alpha[k - 1]
            dy = tips[k][1] - tips[k - 1][1]
            if both:
                dist -= dy
                if not in_phase:
                    phases.append(0.0)
                phases[-1] += abs(dy)
            in_phase = both
            rotation[both] += float(np.sum(np.abs(qs[k] - qs[k - 1])))
        steps = [alpha[k] and alpha[k - 1] for k in range(1, len(qs))]
        if self.settings.closed and len(phases) > 1 and steps[0] and steps[-1]:
            phases[0] += phases.pop()  # the last phase runs on into the first one
        probe = sum(path**2 for path in phases)
        s = self.settings
        energy = 2 * (
            s.energy_noncontact_j_per_rad * rotation[False]
            + s.energy_contact_j_per_rad * rotation[True]
        )
        efficiency = dist / energy if energy > 0 else 0.0
        return {
            "discriminability": disc,
            "distance": dist,
            "probe": probe,
            "energy": energy,
            "efficiency": efficiency,
        }


def _spectrum(curve: list[float]) -> np.ndarray:
    """F of Eq. 5 by `np.interp` and `np.fft.rfft` (see `gaitbounce.model.spectrum`)."""
    n = len(curve)
    points = np.interp(np.arange(N_RESAMPLE) / N_RESAMPLE * (n - 1), np.arange(n), curve)
    spectrum = np.abs(np.fft.rfft(points)[:SPECTRUM_BINS]) / N_RESAMPLE
    spectrum[1:] *= 2.0
    return spectrum
