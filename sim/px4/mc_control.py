"""PX4-like multicopter control for FC2, pure: position P -> velocity PID -> acceleration -> tilt + collective
thrust (PX4's PositionControl), attitude P on the quaternion error -> rate P+I -> torques, quad-x mixer.

Gains come from the params file in PX4 names (``McGains.from_params``), falling back to the paper's values
(names listed in ``missing``). The attitude/rate loops are a fast stand-in tuned for the plant's inertia,
not PX4's normalised MC_*RATE_* gains: SPEC asks for "fast first-order attitude".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sim.px4.params import ParamStore
from spero_onboard.core.params import GRAVITY_M_S2, PAPER, VehicleParams

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# name -> fallback (the paper's MC table; PX4 defaults where the paper is silent)
PAPER_MC_GAINS: dict[str, float] = {
    "MPC_XY_P": 0.95,
    "MPC_XY_VEL_P_ACC": 1.8,
    "MPC_XY_VEL_I_ACC": 0.4,
    "MPC_XY_VEL_D_ACC": 0.2,
    "MPC_Z_P": 1.0,
    "MPC_Z_VEL_P_ACC": 4.0,
    "MPC_Z_VEL_I_ACC": 2.0,
    "MPC_Z_VEL_D_ACC": 0.0,
    "MPC_Z_VEL_MAX_UP": 3.0,
    "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_XY_VEL_MAX": 12.0,
    "MPC_VEL_MANUAL": 10.0,
    "MPC_ACC_HOR": 3.0,
    "MPC_ACC_UP_MAX": 4.0,
    "MPC_ACC_DOWN_MAX": 3.0,
    "MPC_TILTMAX_AIR": 45.0,
    "MPC_THR_MIN": 0.05,
    "MPC_THR_MAX": 1.0,
    "MPC_MAN_Y_MAX": 150.0,
    "MPC_HOLD_DZ": 0.1,
    "MAN_DEADZONE": 0.1,
    "MPC_MAN_Y_TAU": 0.08,
    "MPC_LAND_SPEED": 0.7,
    "MC_ROLL_P": 6.5,
    "MC_PITCH_P": 6.5,
    "MC_YAW_P": 2.8,
}


FLT_EPSILON = 1.1920929e-07  # C's FLT_EPSILON: StickYaw's "no yaw rate commanded" threshold
STICK_YAW_EXPO = 0.6  # PX4 main: Sticks::getYawExpo()'s default expo (no parameter)


def expo_deadzone(value: float, expo: float, deadzone: float) -> float:
    """PX4's math::expo_deadzone: the dead zone cut out and the rest rescaled to -1..1, then the cubic expo
    (1 - e) x + e x^3 (both inputs constrained as PX4 does)."""
    e = min(1.0, max(0.0, expo))
    dz = min(0.99, max(0.0, deadzone))
    v = min(1.0, max(-1.0, value))
    x = (v - math.copysign(dz, v)) / (1.0 - dz) if abs(v) > dz else 0.0
    return (1.0 - e) * x + e * x * x * x


@dataclass(frozen=True, slots=True)
class McGains:
    xy_p: float
    xy_vel_p: float
    xy_vel_i: float
    xy_vel_d: float
    z_p: float
    z_vel_p: float
    z_vel_i: float
    z_vel_d: float
    vel_max_up_m_s: float
    vel_max_dn_m_s: float
    xy_vel_max_m_s: float
    vel_manual_m_s: float
    acc_hor_m_s2: float
    acc_up_m_s2: float
    acc_down_m_s2: float
    tilt_max_rad: float
    thr_min: float
    thr_max: float
    hover_thrust: float
    man_yaw_max_rad_s: float
    hold_dz: float
    yaw_deadzone: float  # MAN_DEADZONE: PX4 main's yaw stick (Sticks::getYawExpo) has its own
    yaw_tau_s: float  # MPC_MAN_Y_TAU: StickYaw's yaw-rate filter
    land_speed_m_s: float
    att_p: Vec3
    missing: tuple[str, ...] = field(default=())

    @classmethod
    def from_params(cls, params: ParamStore, vehicle: VehicleParams = PAPER) -> McGains:
        missing: list[str] = []

        def g(name: str) -> float:
            if name not in params:
                missing.append(name)
            return params.get(name, PAPER_MC_GAINS[name])

        hover_default = vehicle.weight_n / (4.0 * vehicle.quad_max_thrust_n)
        if "MPC_THR_HOVER" not in params:
            missing.append("MPC_THR_HOVER")
        return cls(
            xy_p=g("MPC_XY_P"),
            xy_vel_p=g("MPC_XY_VEL_P_ACC"),
            xy_vel_i=g("MPC_XY_VEL_I_ACC"),
            xy_vel_d=g("MPC_XY_VEL_D_ACC"),
            z_p=g("MPC_Z_P"),
            z_vel_p=g("MPC_Z_VEL_P_ACC"),
            z_vel_i=g("MPC_Z_VEL_I_ACC"),
            z_vel_d=g("MPC_Z_VEL_D_ACC"),
            vel_max_up_m_s=g("MPC_Z_VEL_MAX_UP"),
            vel_max_dn_m_s=g("MPC_Z_VEL_MAX_DN"),
            xy_vel_max_m_s=g("MPC_XY_VEL_MAX"),
            vel_manual_m_s=g("MPC_VEL_MANUAL"),
            acc_hor_m_s2=g("MPC_ACC_HOR"),
            acc_up_m_s2=g("MPC_ACC_UP_MAX"),
            acc_down_m_s2=g("MPC_ACC_DOWN_MAX"),
            tilt_max_rad=math.radians(g("MPC_TILTMAX_AIR")),
            thr_min=g("MPC_THR_MIN"),
            thr_max=g("MPC_THR_MAX"),
            hover_thrust=params.get("MPC_THR_HOVER", hover_default),
            man_yaw_max_rad_s=math.radians(g("MPC_MAN_Y_MAX")),
            hold_dz=g("MPC_HOLD_DZ"),
            yaw_deadzone=g("MAN_DEADZONE"),
            yaw_tau_s=g("MPC_MAN_Y_TAU"),
            land_speed_m_s=g("MPC_LAND_SPEED"),
            att_p=(g("MC_ROLL_P"), g("MC_PITCH_P"), g("MC_YAW_P")),
            missing=tuple(missing),
        )


@dataclass(frozen=True, slots=True)
class McSetpoint:
    """What the position controller is asked for; NaN position components = velocity control on that axis."""

    pos_ned_m: Vec3
    vel_ff_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    acc_ff_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_ff_rad_s: float = 0.0
    # xy by acceleration only: no position or velocity loop in xy, the tilt follows ``acc_ff_ned_m_s2``'s xy
    # (PX4's FlightTaskTransition: level, or a pitch expressed as a horizontal acceleration)
    level_xy: bool = False
    # z by acceleration only (``acc_ff_ned_m_s2``'s z): no velocity loop, a constant thrust (PX4's
    # FlightTaskDescend when the vertical velocity estimate is invalid)
    accel_z: bool = False


@dataclass(frozen=True, slots=True)
class McOutput:
    quad_throttle: tuple[float, float, float, float]
    q_sp: Quat
    thrust_norm: float
    acc_sp_ned_m_s2: Vec3


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


def quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def body_z_to_quat(bz: Vec3, yaw: float) -> Quat:
    """PX4's bodyzToAttitude: the attitude whose FRD z axis is ``bz`` (unit) with heading ``yaw``."""
    yc = (-math.sin(yaw), math.cos(yaw), 0.0)
    bx = (yc[1] * bz[2] - yc[2] * bz[1], yc[2] * bz[0] - yc[0] * bz[2], yc[0] * bz[1] - yc[1] * bz[0])
    n = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2) or 1.0
    bx = (bx[0] / n, bx[1] / n, bx[2] / n)
    by = (bz[1] * bx[2] - bz[2] * bx[1], bz[2] * bx[0] - bz[0] * bx[2], bz[0] * bx[1] - bz[1] * bx[0])
    # rotation matrix columns bx, by, bz -> quaternion
    m00, m01, m02 = bx[0], by[0], bz[0]
    m10, m11, m12 = bx[1], by[1], bz[1]
    m20, m21, m22 = bx[2], by[2], bz[2]
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        return (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    if m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2.0
        return ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    if m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2.0
        return ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    s = math.sqrt(1.0 + m22 - m00 - m11) * 2.0
    return ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)


class QuadXMixer:
    """Torques and total thrust -> four motor thrusts (PX4 quad-x order: FR, RL, FL, RR; motors 1 and 2 give
    +yaw moment, 3 and 4 -yaw) -> throttle 0..1 (thrust / max thrust). On saturation yaw is given up first."""

    def __init__(self, vehicle: VehicleParams = PAPER) -> None:
        self._d = vehicle.quad_arm_m / math.sqrt(2.0)
        self._k = vehicle.quad_yaw_moment_m
        self._fmax = vehicle.quad_max_thrust_n

    def mix(self, thrust_n: float, tau: Vec3) -> tuple[float, float, float, float]:
        d4 = 4.0 * self._d
        t4 = thrust_n / 4.0
        rx, ry = tau[0] / d4, tau[1] / d4
        base = (t4 - rx + ry, t4 + rx - ry, t4 + rx + ry, t4 - rx - ry)
        yz = tau[2] / (4.0 * self._k)
        f = [base[0] + yz, base[1] + yz, base[2] - yz, base[3] - yz]
        fmax = self._fmax
        if max(f) > fmax or min(f) < 0.0:
            # room left for yaw given the roll/pitch/thrust solution
            room_up = min(fmax - base[0], fmax - base[1], base[2], base[3])
            room_dn = min(base[0], base[1], fmax - base[2], fmax - base[3])
            yz = _clamp(yz, -max(0.0, room_dn), max(0.0, room_up))
            f = [base[0] + yz, base[1] + yz, base[2] - yz, base[3] - yz]
        return (
            _clamp(f[0] / fmax, 0.0, 1.0),
            _clamp(f[1] / fmax, 0.0, 1.0),
            _clamp(f[2] / fmax, 0.0, 1.0),
            _clamp(f[3] / fmax, 0.0, 1.0),
        )


class McController:
    """One call per control step; integrators reset with :meth:`reset` (on ground, disarmed)."""

    RATE_BANDWIDTH_RAD_S = (25.0, 25.0, 8.0)  # rate loop P, as angular-acceleration per rad/s of error
    RATE_I = (10.0, 10.0, 2.0)

    def __init__(self, gains: McGains, vehicle: VehicleParams = PAPER) -> None:
        self.gains = gains
        self.vehicle = vehicle
        self.mixer = QuadXMixer(vehicle)
        self._inertia = (vehicle.i_xx_kg_m2, vehicle.i_yy_kg_m2, vehicle.i_body_z_kg_m2)
        self._full_thrust_n = 4.0 * vehicle.quad_max_thrust_n
        self.reset()

    def reset(self) -> None:
        self._vel_int = [0.0, 0.0, 0.0]
        self.reset_rate_loop()

    def reset_rate_loop(self) -> None:
        """What PX4 resets while a VTOL flies FW: the MC rate controller's integrators (mc_rate_control resets
        them whenever the vehicle type is not rotary wing) and the velocity-derivative memory. The position
        controller's velocity integrators are kept: PX4 does not reset them when MC position control is
        enabled again in the air, so a back transition starts from the integrator the last MC flight left."""
        self._rate_int = [0.0, 0.0, 0.0]
        self._last_vel: Vec3 | None = None
        self._vel_dot = [0.0, 0.0, 0.0]

    @property
    def vel_integral_z_m_s2(self) -> float:
        return self._vel_int[2]

    def update(
        self, dt_s: float, sp: McSetpoint, *, pos: Vec3, vel: Vec3, q: Quat, rates: Vec3, thrust_scale: float = 1.0
    ) -> McOutput:
        # each axis written out (the loops of tests/unit/test_px4_mc_fast.py's reference, the same operations in the
        # same order: the same doubles)
        g = self.gains
        isfinite = math.isfinite
        # --- position P -> velocity setpoint (PX4: P + feedforward, constrained) ---
        ff = sp.vel_ff_ned_m_s
        p0, p1, p2 = sp.pos_ned_m
        kp = g.xy_p
        v0 = ff[0] + (kp * (p0 - pos[0]) if isfinite(p0) else 0.0)
        v1 = ff[1] + (kp * (p1 - pos[1]) if isfinite(p1) else 0.0)
        v2 = ff[2] + (g.z_p * (p2 - pos[2]) if isfinite(p2) else 0.0)
        hn = math.hypot(v0, v1)
        if hn > g.xy_vel_max_m_s:
            v0 *= g.xy_vel_max_m_s / hn
            v1 *= g.xy_vel_max_m_s / hn
        lo, hi = -g.vel_max_up_m_s, g.vel_max_dn_m_s
        v2 = lo if v2 < lo else (hi if v2 > hi else v2)
        # --- velocity PID -> acceleration (m/s^2) ---
        vd = self._vel_dot
        last = self._last_vel
        if last is not None and dt_s > 0.0:
            a = min(1.0, dt_s / 0.02)  # light low-pass on the velocity derivative
            vd[0] += a * ((vel[0] - last[0]) / dt_s - vd[0])
            vd[1] += a * ((vel[1] - last[1]) / dt_s - vd[1])
            vd[2] += a * ((vel[2] - last[2]) / dt_s - vd[2])
        self._last_vel = vel
        vi = self._vel_int
        aff = sp.acc_ff_ned_m_s2
        kp, ki, kd = g.xy_vel_p, g.xy_vel_i, g.xy_vel_d
        lim = GRAVITY_M_S2 * 0.5
        err = v0 - vel[0]
        acc0 = aff[0] + kp * err + vi[0] - kd * vd[0]
        w = vi[0] + ki * err * dt_s
        vi[0] = -lim if w < -lim else (lim if w > lim else w)
        err = v1 - vel[1]
        acc1 = aff[1] + kp * err + vi[1] - kd * vd[1]
        w = vi[1] + ki * err * dt_s
        vi[1] = -lim if w < -lim else (lim if w > lim else w)
        acc2 = aff[2] + g.z_vel_p * (v2 - vel[2]) + vi[2] - g.z_vel_d * vd[2]
        if sp.level_xy:
            acc0, acc1 = aff[0], aff[1]
            vi[0] = vi[1] = 0.0
        # --- acceleration -> tilt + collective thrust (PX4's _accelerationControl) ---
        b0, b1, b2 = -acc0, -acc1, GRAVITY_M_S2
        n = math.sqrt(b0**2 + b1**2 + b2**2)
        b0, b1, b2 = b0 / n, b1 / n, b2 / n
        tilt = math.acos(-1.0 if b2 < -1.0 else (1.0 if b2 > 1.0 else b2))
        if tilt > g.tilt_max_rad:
            s = math.sin(g.tilt_max_rad) / max(1e-9, math.hypot(b0, b1))
            b0, b1, b2 = b0 * s, b1 * s, math.cos(g.tilt_max_rad)
        if sp.accel_z:
            acc2 = aff[2]
        hover = g.hover_thrust
        coll = (acc2 * (hover / GRAVITY_M_S2) - hover) / max(0.1, b2)
        # PX4's vertical anti-windup: no integration while the thrust is saturated in the error's direction;
        # the integral is limited to g (PositionControl::_velocityControl)
        ez = v2 - vel[2]
        if sp.accel_z:
            pass
        elif not ((coll >= -g.thr_min and ez >= 0.0) or (coll <= -g.thr_max and ez <= 0.0)):
            vi[2] = _clamp(vi[2] + g.z_vel_i * ez * dt_s, -GRAVITY_M_S2, GRAVITY_M_S2)
        coll = _clamp(coll, -g.thr_max, -g.thr_min)  # negative: up in NED
        thrust_norm = -coll
        q_sp = body_z_to_quat((b0, b1, b2), sp.yaw_rad)
        tau = self.attitude(dt_s, q, q_sp, rates, sp.yaw_rate_ff_rad_s)
        thr = self.mixer.mix(thrust_norm * self._full_thrust_n * thrust_scale, tau)
        return McOutput(thr, q_sp, thrust_norm, (acc0, acc1, acc2))

    def attitude(self, dt_s: float, q: Quat, q_sp: Quat, rates: Vec3, yaw_rate_ff: float) -> Vec3:
        """Quaternion-error P -> body rate setpoint -> rate P+I -> torque (N m)."""
        qe = quat_mul((q[0], -q[1], -q[2], -q[3]), q_sp)
        sgn = 1.0 if qe[0] >= 0.0 else -1.0
        kp = self.gains.att_p
        ri, bw, ki, inertia = self._rate_int, self.RATE_BANDWIDTH_RAD_S, self.RATE_I, self._inertia
        err = 2.0 * sgn * qe[1] * kp[0] - rates[0]
        w = ri[0] + ki[0] * err * dt_s
        i0 = ri[0] = -5.0 if w < -5.0 else (5.0 if w > 5.0 else w)
        t0 = inertia[0] * (bw[0] * err + i0)
        err = 2.0 * sgn * qe[2] * kp[1] - rates[1]
        w = ri[1] + ki[1] * err * dt_s
        i1 = ri[1] = -5.0 if w < -5.0 else (5.0 if w > 5.0 else w)
        t1 = inertia[1] * (bw[1] * err + i1)
        err = 2.0 * sgn * qe[3] * kp[2] + yaw_rate_ff - rates[2]
        w = ri[2] + ki[2] * err * dt_s
        i2 = ri[2] = -5.0 if w < -5.0 else (5.0 if w > 5.0 else w)
        t2 = inertia[2] * (bw[2] * err + i2)
        return (t0, t1, t2)
