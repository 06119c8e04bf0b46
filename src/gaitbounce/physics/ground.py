"""Bekker soil under a fingertip in the simulator: pressure-sinkage over the tip's contact patch.

The soil is a grid of square cells (`cell_m`) fixed in the world; each remembers the deepest
sinkage it has seen, its rut depth z_r. Each step, for every cell under the fingertip (its URDF
collision cylinder, radius rho, half length h, any orientation) the lowest point of the
cylinder above the cell's centre is found exactly (the vertical line meets the side or a cap),
at depth z below the undisturbed surface z_s = -r. Where z > 0 the soil presses on it:

- **Loading** (z >= z_r): Bekker's pressure p = (k_c / b + k_phi) z^n (the law behind Eq. 1,
  b the fingertip width); the rut deepens to z (plastic: the soil keeps its compaction).
- **Unloading** (z < z_r, the tip has risen in its own rut): the soil springs back elastically
  over a small rebound e z_r (`rebound` e): p = k z_r^n (1 - (z_r - z) / (e z_r)) down to zero.
  This is the documented unloading rule. With it, a tip pulled through the soil carries load
  on its leading half only (the trailing half has left its rut): the rigid-wheel picture
  behind Bekker's sinkage formula (Eq. 1), which it reproduces as e -> 0.
- The pressure acts along the surface's inward normal on the patch whose horizontal
  projection is the cell (so its vertical part is p times the cell area, Bekker's W = b
  integral of p dx; its horizontal part is the compaction resistance), times (1 + beta v_n)
  with v_n the surface's speed into the soil (Hunt-Crossley damping `damping_s_m`, beta,
  which keeps the contact from ringing).
- **Shear**: Mohr-Coulomb's strength tau = c + p tan(phi) opposes the surface's sliding
  velocity v_t, fully developed once |v_t| exceeds `slip_speed_m_s` v0 (tau v_t /
  sqrt(|v_t|^2 + v0^2)): the soil library has no shear-deformation modulus, so none is
  modelled.

The cells are integrated by the midpoint rule: with 0.5 mm cells a 25 mm tip sunk 3 mm is
within 0.5 % of the exact integral (tests/test_physics.py). A rigid soil is not simulated here:
it is MuJoCo's rigid contact (`gaitbounce.physics.mjcf`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaitbounce.errors import SimulationError
from gaitbounce.jit import njit
from gaitbounce.model.soils import Soil

__all__ = ["BekkerGround", "TipForce", "lowest_surface_point"]


@dataclass(frozen=True)
class TipForce:
    """The soil's action on one fingertip in one step.

    Attributes:
        force_n: (3,) world force on the tip, N.
        torque_nm: (3,) world torque about the cylinder's centre, N m.
        patch_m2: horizontal area of the loaded patch, m^2 (0: out of contact).
        depth_m: deepest element below the undisturbed surface, m (<= 0: above it).

    """

    force_n: np.ndarray
    torque_nm: np.ndarray
    patch_m2: float
    depth_m: float


class BekkerGround:
    """Soil with ruts under one fingertip (see the module docstring).

    Args:
        soil: a compliant soil (Eq. 1's n, k_c, k_phi; c and phi for shear).
        width_m: the fingertip width b of k = k_c / b + k_phi, m.
        surface_z_m: the undisturbed surface z_s, m (-r).
        radius_m, half_length_m: the fingertip cylinder, m.
        x_range_m, y_range_m: the simulated patch of ground, m (world).
        cell_m: cell size, m.
        rebound: elastic rebound e as a fraction of the rut depth.
        damping_s_m: Hunt-Crossley beta, s/m.
        slip_speed_m_s: sliding speed at which shear is fully developed, m/s.

    Raises:
        SimulationError: a rigid soil, or a grid too large.

    """

    def __init__(
        self,
        soil: Soil,
        width_m: float,
        surface_z_m: float,
        radius_m: float,
        half_length_m: float,
        x_range_m: tuple[float, float],
        y_range_m: tuple[float, float],
        cell_m: float,
        rebound: float,
        damping_s_m: float,
        slip_speed_m_s: float,
    ) -> None:
        if soil.rigid:
            raise SimulationError(f"soil {soil.name!r} is rigid: it is MuJoCo's rigid contact")
        self.soil = soil
        self.modulus = soil.k_c / width_m + soil.k_phi  # k of p = k z^n, N/m^(n+2)
        self.surface_z_m = surface_z_m
        self.origin = np.array([x_range_m[0], y_range_m[0]])
        self.cell_m = cell_m
        shape = (
            math.ceil((x_range_m[1] - x_range_m[0]) / cell_m),
            math.ceil((y_range_m[1] - y_range_m[0]) / cell_m),
        )
        if shape[0] * shape[1] > 50_000_000:
            raise SimulationError(f"the soil grid of {shape} cells is too large; use larger cells")
        self.rut_m = np.zeros(shape)
        self.constants = np.array(
            [
                surface_z_m,
                self.modulus,
                soil.n,
                soil.cohesion_pa,
                math.tan(soil.friction_angle_rad),
                rebound,
                damping_s_m,
                slip_speed_m_s,
                self.origin[0],
                self.origin[1],
                cell_m,
                radius_m,
                half_length_m,
            ]
        )
        self._out = np.zeros(8)

    def force(
        self,
        centre_m: np.ndarray,
        rotation: np.ndarray,
        velocity_m_s: np.ndarray,
        angular_rad_s: np.ndarray,
        update: bool = True,
    ) -> TipForce:
        """The soil's force and torque on the tip at a pose, moving at (v, omega).

        The pose is the cylinder's centre and rotation (its axis is the third column); v is the
        velocity at the centre. `update` deepens the ruts where the tip loads the soil (once per
        simulation step).

        Raises:
            SimulationError: the tip left the simulated ground patch.

        """
        status = _soil_force(
            np.ascontiguousarray(rotation, dtype=np.float64).reshape(3, 3),
            np.ascontiguousarray(centre_m, dtype=np.float64),
            np.ascontiguousarray(velocity_m_s, dtype=np.float64),
            np.ascontiguousarray(angular_rad_s, dtype=np.float64),
            self.constants,
            self.rut_m,
            update,
            self._out,
        )
        if status < 0:
            raise SimulationError(
                f"a fingertip left the simulated patch of soil at (x, y) = "
                f"({centre_m[0]:.3f}, {centre_m[1]:.3f}) m; simulate fewer cycles"
            )
        out = self._out
        return TipForce(out[0:3].copy(), out[3:6].copy(), float(out[6]), float(out[7]))


@njit(cache=True, nogil=True, inline="always")
def _lowest(x, y, c0, c1, c2, a0, a1, a2, rho, half):  # pragma: no cover - compiled
    """Lowest point of a cylinder on the vertical line (x, y): (z - c_z, normal), or inf.

    With w = (x - c_x, y - c_y, 0) and t = z - c_z: the side |u + t v| = rho, u = w - (w.a) a,
    v = e_z - a_z a (a quadratic in t, kept where |w.a + t a_z| <= h); the caps
    w.a + t a_z = +-h (kept within rho of the axis). The lowest of these.
    """
    wa = (x - c0) * a0 + (y - c1) * a1
    best, n0, n1, n2 = math.inf, 0.0, 0.0, 0.0
    u0, u1, u2 = (x - c0) - wa * a0, (y - c1) - wa * a1, -wa * a2
    v0, v1, v2 = -a2 * a0, -a2 * a1, 1.0 - a2 * a2
    vv = 1.0 - a2 * a2
    if vv > 1e-12:
        uv = u0 * v0 + u1 * v1 + u2 * v2
        uu = u0 * u0 + u1 * u1 + u2 * u2
        disc = uv * uv - vv * (uu - rho * rho)
        if disc >= 0.0:
            t = (-uv - math.sqrt(disc)) / vv
            if abs(wa + t * a2) <= half:
                best = t
                n0, n1, n2 = (u0 + t * v0) / rho, (u1 + t * v1) / rho, (u2 + t * v2) / rho
    if abs(a2) > 1e-12:
        for side in (-1.0, 1.0):
            t = (side * half - wa) / a2
            q0, q1 = (x - c0) - side * half * a0, (y - c1) - side * half * a1
            q2 = t - side * half * a2
            if q0 * q0 + q1 * q1 + q2 * q2 <= rho * rho and t < best:
                best = t
                n0, n1, n2 = side * a0, side * a1, side * a2
    return best, n0, n1, n2


def lowest_surface_point(
    x: float, y: float, centre: np.ndarray, axis: np.ndarray, radius: float, half: float
) -> tuple[float, np.ndarray]:
    """Height of the lowest point of a cylinder above (x, y), m, and its outward normal.

    The height is inf where the vertical line misses the cylinder.
    """
    out = np.zeros(4)
    _lowest_into(float(x), float(y), np.asarray(centre, float), np.asarray(axis, float), radius,
                 half, out)  # fmt: skip
    return float(out[0] + centre[2]), out[1:].copy()


@njit(cache=True)
def _lowest_into(x, y, c, a, rho, half, out):  # pragma: no cover - compiled
    out[0], out[1], out[2], out[3] = _lowest(x, y, c[0], c[1], c[2], a[0], a[1], a[2], rho, half)


@njit(cache=True, nogil=True)
def _soil_force(rot, centre, vel, omega, k, rut, update, out):  # pragma: no cover - compiled
    """Sum the soil's pressure and shear over the cells under the tip (module docstring)."""
    surface, modulus, n, cohesion, tan_phi = k[0], k[1], k[2], k[3], k[4]
    rebound, damping, slip, x0, y0, cell = k[5], k[6], k[7], k[8], k[9], k[10]
    rho, half = k[11], k[12]
    for j in range(8):
        out[j] = 0.0
    a0, a1, a2 = rot[0, 2], rot[1, 2], rot[2, 2]
    c0, c1, c2 = centre[0], centre[1], centre[2]
    across = math.sqrt(max(1.0 - a2 * a2, 0.0))
    lowest = c2 - half * abs(a2) - rho * across
    out[7] = surface - lowest
    if lowest >= surface:
        return 0
    # The cylinder's horizontal shadow: half extents along x and y.
    ex = half * abs(a0) + rho * math.sqrt(max(1.0 - a0 * a0, 0.0))
    ey = half * abs(a1) + rho * math.sqrt(max(1.0 - a1 * a1, 0.0))
    i_lo = math.floor((c0 - ex - x0) / cell)
    i_hi = math.floor((c0 + ex - x0) / cell)
    j_lo = math.floor((c1 - ey - y0) / cell)
    j_hi = math.floor((c1 + ey - y0) / cell)
    if i_lo < 0 or j_lo < 0 or i_hi >= rut.shape[0] or j_hi >= rut.shape[1]:
        return -1
    area = cell * cell
    loaded = 0
    for i in range(i_lo, i_hi + 1):
        x = x0 + (i + 0.5) * cell
        for j in range(j_lo, j_hi + 1):
            y = y0 + (j + 0.5) * cell
            t, n0, n1, n2 = _lowest(x, y, c0, c1, c2, a0, a1, a2, rho, half)
            z = surface - (c2 + t)
            if z <= 0.0 or n2 >= 0.0:
                continue
            rut_depth = rut[i, j]
            if z >= rut_depth:
                p = modulus * z**n
                if update:
                    rut[i, j] = z
            else:
                elastic = rebound * rut_depth
                drop = rut_depth - z
                if drop >= elastic:
                    continue
                p = modulus * rut_depth**n * (1.0 - drop / elastic)
            rx, ry, rz = x - c0, y - c1, t
            vx = vel[0] + omega[1] * rz - omega[2] * ry
            vy = vel[1] + omega[2] * rx - omega[0] * rz
            vz = vel[2] + omega[0] * ry - omega[1] * rx
            into = vx * n0 + vy * n1 + vz * n2  # speed into the soil along the outward normal
            pressure = max(p * (1.0 + damping * into), 0.0)
            patch = area / -n2  # the surface whose shadow is this cell
            fx, fy, fz = -pressure * patch * n0, -pressure * patch * n1, -pressure * patch * n2
            tx, ty, tz = vx - into * n0, vy - into * n1, vz - into * n2
            sliding = math.sqrt(tx * tx + ty * ty + tz * tz + slip * slip)
            shear = (cohesion + p * tan_phi) * patch / sliding
            fx, fy, fz = fx - shear * tx, fy - shear * ty, fz - shear * tz
            out[0] += fx
            out[1] += fy
            out[2] += fz
            out[3] += ry * fz - rz * fy
            out[4] += rz * fx - rx * fz
            out[5] += rx * fy - ry * fx
            out[6] += area
            loaded += 1
    return loaded
