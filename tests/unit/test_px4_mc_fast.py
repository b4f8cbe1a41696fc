"""FC2's multicopter controller written out axis by axis (sim/px4/mc_control.py ``McController.update`` and
``attitude``) against its loops as first written (``_LoopController`` below, copied from it before): the same
outputs and the same integrator and derivative state to the bit over random sequences of setpoints and estimates,
NaN position axes (velocity control), saturation of the tilt, the velocity and the thrust, both flags."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.px4.mc_control import (
    McController,
    McGains,
    McOutput,
    McSetpoint,
    QuadXMixer,
    Quat,
    Vec3,
    _clamp,
    body_z_to_quat,
    quat_mul,
)
from sim.px4.params import ParamStore, default_params_path, load_params_file
from spero_onboard.core.params import GRAVITY_M_S2, PAPER, VehicleParams

pytestmark = pytest.mark.unit


class _LoopController:
    """The controller's update and attitude as they were, per-axis loops (the reference; plain Python, not a
    subclass: sim/px4/mc_control.py may be compiled, sim/native.py)."""

    RATE_BANDWIDTH_RAD_S = (25.0, 25.0, 8.0)  # McController's, copied with the rest
    RATE_I = (10.0, 10.0, 2.0)

    def __init__(self, gains: McGains, vehicle: VehicleParams = PAPER) -> None:
        self.gains = gains
        self.mixer = QuadXMixer(vehicle)
        self._inertia = (vehicle.i_xx_kg_m2, vehicle.i_yy_kg_m2, vehicle.i_body_z_kg_m2)
        self._full_thrust_n = 4.0 * vehicle.quad_max_thrust_n
        self._vel_int = [0.0, 0.0, 0.0]
        self._rate_int = [0.0, 0.0, 0.0]
        self._last_vel: Vec3 | None = None
        self._vel_dot = [0.0, 0.0, 0.0]

    def update(
        self, dt_s: float, sp: McSetpoint, *, pos: Vec3, vel: Vec3, q: Quat, rates: Vec3, thrust_scale: float = 1.0
    ) -> McOutput:
        g = self.gains
        # --- position P -> velocity setpoint (PX4: P + feedforward, constrained) ---
        vsp = [0.0, 0.0, 0.0]
        for i in range(3):
            ff = sp.vel_ff_ned_m_s[i]
            p = sp.pos_ned_m[i]
            kp = g.z_p if i == 2 else g.xy_p
            vsp[i] = ff + (kp * (p - pos[i]) if math.isfinite(p) else 0.0)
        hn = math.hypot(vsp[0], vsp[1])
        if hn > g.xy_vel_max_m_s:
            vsp[0] *= g.xy_vel_max_m_s / hn
            vsp[1] *= g.xy_vel_max_m_s / hn
        vsp[2] = _clamp(vsp[2], -g.vel_max_up_m_s, g.vel_max_dn_m_s)
        # --- velocity PID -> acceleration (m/s^2) ---
        if self._last_vel is not None and dt_s > 0.0:
            a = min(1.0, dt_s / 0.02)  # light low-pass on the velocity derivative
            for i in range(3):
                self._vel_dot[i] += a * ((vel[i] - self._last_vel[i]) / dt_s - self._vel_dot[i])
        self._last_vel = vel
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            if i == 2:
                kp, ki, kd = g.z_vel_p, g.z_vel_i, g.z_vel_d
            else:
                kp, ki, kd = g.xy_vel_p, g.xy_vel_i, g.xy_vel_d
            err = vsp[i] - vel[i]
            acc[i] = sp.acc_ff_ned_m_s2[i] + kp * err + self._vel_int[i] - kd * self._vel_dot[i]
            if i < 2:
                self._vel_int[i] = _clamp(self._vel_int[i] + ki * err * dt_s, -GRAVITY_M_S2 * 0.5, GRAVITY_M_S2 * 0.5)
        if sp.level_xy:
            acc[0], acc[1] = sp.acc_ff_ned_m_s2[0], sp.acc_ff_ned_m_s2[1]
            self._vel_int[0] = self._vel_int[1] = 0.0
        # --- acceleration -> tilt + collective thrust (PX4's _accelerationControl) ---
        bz = [-acc[0], -acc[1], GRAVITY_M_S2]
        n = math.sqrt(bz[0] ** 2 + bz[1] ** 2 + bz[2] ** 2)
        bz = [bz[0] / n, bz[1] / n, bz[2] / n]
        tilt = math.acos(_clamp(bz[2], -1.0, 1.0))
        if tilt > g.tilt_max_rad:
            s = math.sin(g.tilt_max_rad) / max(1e-9, math.hypot(bz[0], bz[1]))
            bz = [bz[0] * s, bz[1] * s, math.cos(g.tilt_max_rad)]
        if sp.accel_z:
            acc[2] = sp.acc_ff_ned_m_s2[2]
        hover = g.hover_thrust
        coll = (acc[2] * (hover / GRAVITY_M_S2) - hover) / max(0.1, bz[2])
        # PX4's vertical anti-windup: no integration while the thrust is saturated in the error's direction;
        # the integral is limited to g (PositionControl::_velocityControl)
        ez = vsp[2] - vel[2]
        if sp.accel_z:
            pass
        elif not ((coll >= -g.thr_min and ez >= 0.0) or (coll <= -g.thr_max and ez <= 0.0)):
            self._vel_int[2] = _clamp(self._vel_int[2] + g.z_vel_i * ez * dt_s, -GRAVITY_M_S2, GRAVITY_M_S2)
        coll = _clamp(coll, -g.thr_max, -g.thr_min)  # negative: up in NED
        thrust_norm = -coll
        q_sp = body_z_to_quat((bz[0], bz[1], bz[2]), sp.yaw_rad)
        tau = self.attitude(dt_s, q, q_sp, rates, sp.yaw_rate_ff_rad_s)
        thr = self.mixer.mix(thrust_norm * self._full_thrust_n * thrust_scale, tau)
        return McOutput(thr, q_sp, thrust_norm, (acc[0], acc[1], acc[2]))

    def attitude(self, dt_s: float, q: Quat, q_sp: Quat, rates: Vec3, yaw_rate_ff: float) -> Vec3:
        """Quaternion-error P -> body rate setpoint -> rate P+I -> torque (N m)."""
        qi = (q[0], -q[1], -q[2], -q[3])
        qe = quat_mul(qi, q_sp)
        sgn = 1.0 if qe[0] >= 0.0 else -1.0
        kp = self.gains.att_p
        rate_sp = [2.0 * sgn * qe[1] * kp[0], 2.0 * sgn * qe[2] * kp[1], 2.0 * sgn * qe[3] * kp[2] + yaw_rate_ff]
        tau = [0.0, 0.0, 0.0]
        for i in range(3):
            err = rate_sp[i] - rates[i]
            self._rate_int[i] = _clamp(self._rate_int[i] + self.RATE_I[i] * err * dt_s, -5.0, 5.0)
            tau[i] = self._inertia[i] * (self.RATE_BANDWIDTH_RAD_S[i] * err + self._rate_int[i])
        return (tau[0], tau[1], tau[2])


def _gains() -> McGains:
    return McGains.from_params(ParamStore(load_params_file(default_params_path("fc2"))))


def bits(x: object) -> object:
    if isinstance(x, float):
        return x.hex()
    if isinstance(x, (tuple, list)):
        return [bits(v) for v in x]
    return x


def state(c: McController | _LoopController) -> object:
    return bits([c._vel_int, c._vel_dot, c._rate_int, c._last_vel])


f = st.floats(-30.0, 30.0, allow_nan=False)
pos_axis = st.one_of(st.just(math.nan), f)
setpoints = st.builds(
    McSetpoint,
    st.tuples(pos_axis, pos_axis, pos_axis),
    st.tuples(f, f, f),
    st.tuples(f, f, f),
    st.floats(-4.0, 4.0),
    st.floats(-3.0, 3.0),
    st.booleans(),
    st.booleans(),
)
vec = st.tuples(f, f, f)
quat = st.tuples(*(st.floats(-1.0, 1.0),) * 4).filter(lambda q: sum(c * c for c in q) > 0.01)


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.sampled_from([0.0, 0.004, 0.01, 0.05]), setpoints, vec, vec, quat, vec, st.floats(0.5, 1.5)),
        min_size=1,
        max_size=12,
    )
)
def test_the_written_out_controller_is_the_loops_to_the_bit(steps: list[tuple[Any, ...]]) -> None:
    fast, ref = McController(_gains()), _LoopController(_gains())
    for dt, sp, pos, vel, q, rates, scale in steps:
        n = math.sqrt(sum(c * c for c in q))
        q = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
        a = fast.update(dt, sp, pos=pos, vel=vel, q=q, rates=rates, thrust_scale=scale)
        b = ref.update(dt, sp, pos=pos, vel=vel, q=q, rates=rates, thrust_scale=scale)
        assert bits([a.quad_throttle, a.q_sp, a.thrust_norm, a.acc_sp_ned_m_s2]) == bits(
            [b.quad_throttle, b.q_sp, b.thrust_norm, b.acc_sp_ned_m_s2]
        )
        assert state(fast) == state(ref)
