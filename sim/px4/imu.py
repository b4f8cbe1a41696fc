"""A board's IMU, pure and seeded: what the accelerometer and the gyroscope of one Pixhawk measure between two
board steps, as PX4's sensors module hands it to EKF2 (a delta angle and a delta velocity over the interval).

The true increments come from two consecutive plant truths, so they are exact integrals of what a real IMU
senses: the delta angle is the body's rotation from one attitude to the next (FRD), the delta velocity the
integral of the specific force, a - g, in FRD (at rest it reads 1 g upwards: -9.81 m/s^2 on body z). Only
the rotation within the interval is approximated (the NED velocity change is rotated into the body at the
interval's middle attitude). On top: white noise and a bias (turn-on residual plus random walk) per axis,
figures in ``sim.plant_config.ImuConfig``. Randomness from ``numpy.random.default_rng(seed)``, drawn in batches
(one batch of normals serves many samples: a Python ``random.gauss`` per axis cost more than the rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.interfaces import PlantTruth
from sim.plant_config import PIXHAWK_6X_IMU, ImuConfig
from spero_onboard.core.params import GRAVITY_M_S2

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One IMU interval ending at ``t_s`` (board time), FRD body axes."""

    t_s: float
    dt_s: float
    delta_angle_frd_rad: Vec3
    delta_velocity_frd_m_s: Vec3


# Both boards sit on the same airframe and step with the same truth objects: the exact increments are computed
# once per (previous truth, truth, dt). The cache keeps the two truths alive, so their ids cannot be reused.
_cache_key: tuple[int, int, float] | None = None
_cache_refs: tuple[PlantTruth, PlantTruth] | None = None
_cache_value: tuple[Vec3, Vec3] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def true_increments(prev: PlantTruth, cur: PlantTruth, dt_s: float) -> tuple[Vec3, Vec3]:
    """(delta angle rad, delta velocity m/s) in FRD from ``prev`` to ``cur`` over ``dt_s``: what a perfect IMU
    integrates. Gravity is in: the delta velocity is the NED velocity change minus g dt, rotated into the body."""
    global _cache_key, _cache_refs, _cache_value
    key = (id(prev), id(cur), dt_s)
    if key == _cache_key:
        return _cache_value
    w0, x0, y0, z0 = prev.q_frd_to_ned_wxyz
    w1, x1, y1, z1 = cur.q_frd_to_ned_wxyz
    # body rotation from prev to cur: conj(q0) * q1
    dw = w0 * w1 + x0 * x1 + y0 * y1 + z0 * z1
    dx = w0 * x1 - x0 * w1 - y0 * z1 + z0 * y1
    dy = w0 * y1 + x0 * z1 - y0 * w1 - z0 * x1
    dz = w0 * z1 - x0 * y1 + y0 * x1 - z0 * w1
    if dw < 0.0:
        dw, dx, dy, dz = -dw, -dx, -dy, -dz
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    k = 2.0 * math.atan2(n, dw) / n if n > 1e-12 else 2.0
    ax, ay, az = k * dx, k * dy, k * dz
    # specific-force integral in NED, into the body at prev's attitude (R0^T s) ...
    v0, v1 = prev.vel_ned_m_s, cur.vel_ned_m_s
    sn, se, sd = v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2] - GRAVITY_M_S2 * dt_s
    xx, yy, zz = x0 * x0, y0 * y0, z0 * z0
    xy, xz, yz = x0 * y0, x0 * z0, y0 * z0
    wx, wy, wz = w0 * x0, w0 * y0, w0 * z0
    ux = (1.0 - 2.0 * (yy + zz)) * sn + 2.0 * (xy + wz) * se + 2.0 * (xz - wy) * sd
    uy = 2.0 * (xy - wz) * sn + (1.0 - 2.0 * (xx + zz)) * se + 2.0 * (yz + wx) * sd
    uz = 2.0 * (xz + wy) * sn + 2.0 * (yz - wx) * se + (1.0 - 2.0 * (xx + yy)) * sd
    # ... then to the middle of the interval: turned back by half the rotation (u - h x u, h = angle / 2)
    hx, hy, hz = 0.5 * ax, 0.5 * ay, 0.5 * az
    value = (
        (ax, ay, az),
        (ux - (hy * uz - hz * uy), uy - (hz * ux - hx * uz), uz - (hx * uy - hy * ux)),
    )
    _cache_key, _cache_refs, _cache_value = key, (prev, cur), value
    return value


_BATCH = 6000  # normals drawn at a time: 500 samples' noise and bias walk


class Imu:
    """One board's IMU: ``sample(prev_truth, truth, t_s, dt_s)`` -> the measured increments."""

    def __init__(self, cfg: ImuConfig = PIXHAWK_6X_IMU, seed: int = 0) -> None:
        cfg.validate()
        self.cfg = cfg
        self._rng = np.random.default_rng(seed)
        g = self._rng.standard_normal(6).tolist()
        self.gyro_bias_rad_s = [cfg.gyro_bias_turn_on_std_rad_s * x for x in g[:3]]
        self.accel_bias_m_s2 = [cfg.accel_bias_turn_on_std_m_s2 * x for x in g[3:]]
        self._noisy = cfg.gyro_noise_density_rad_s_rt_hz > 0.0 or cfg.accel_noise_density_m_s2_rt_hz > 0.0
        self._walks = cfg.gyro_bias_walk_rad_s_rt_s > 0.0 or cfg.accel_bias_walk_m_s2_rt_s > 0.0
        self._normals: list[float] = []
        self._next = 0

    def _draw(self, n: int) -> int:
        """Index of ``n`` fresh standard normals in ``self._normals``."""
        i = self._next
        if i + n > len(self._normals):
            self._normals = self._rng.standard_normal(_BATCH).tolist()
            i = 0
        self._next = i + n
        return i

    def sample(self, prev: PlantTruth, cur: PlantTruth, t_s: float, dt_s: float) -> ImuSample:
        (ax, ay, az), (vx, vy, vz) = true_increments(prev, cur, dt_s)
        bg, ba = self.gyro_bias_rad_s, self.accel_bias_m_s2
        ax += bg[0] * dt_s
        ay += bg[1] * dt_s
        az += bg[2] * dt_s
        vx += ba[0] * dt_s
        vy += ba[1] * dt_s
        vz += ba[2] * dt_s
        if self._noisy:
            i = self._draw(6)
            n = self._normals
            rt = math.sqrt(dt_s)
            sg = self.cfg.gyro_noise_density_rad_s_rt_hz * rt
            sa = self.cfg.accel_noise_density_m_s2_rt_hz * rt
            ax += sg * n[i]
            ay += sg * n[i + 1]
            az += sg * n[i + 2]
            vx += sa * n[i + 3]
            vy += sa * n[i + 4]
            vz += sa * n[i + 5]
        if self._walks:
            i = self._draw(6)
            n = self._normals
            rt = math.sqrt(dt_s)
            wg = self.cfg.gyro_bias_walk_rad_s_rt_s * rt
            wa = self.cfg.accel_bias_walk_m_s2_rt_s * rt
            bg[0] += wg * n[i]
            bg[1] += wg * n[i + 1]
            bg[2] += wg * n[i + 2]
            ba[0] += wa * n[i + 3]
            ba[1] += wa * n[i + 4]
            ba[2] += wa * n[i + 5]
        return ImuSample(t_s, dt_s, (ax, ay, az), (vx, vy, vz))
