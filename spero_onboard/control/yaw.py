"""The paper's cascaded yaw loop: outer PI on the yaw angle -> rate setpoint, inner PID on the rate ->
torque, plus the feedforward d_yaw (SPEC section 5), saturated one-sidedly by the counterbalance
configuration, with anti-windup (conditional integration and clamped integrators).

The discrete form is exactly the one :mod:`spero_onboard.control.stability` checks: backward-Euler
integrals including the current error, the derivative as a backward difference of the rate error. The
yaw target follows the pilot's yaw-rate stick as FC2's does (PX4's StickYaw, SPEC section 5): the stick's rate
through a first-order filter (``yaw_stick_tau_s`` = MPC_MAN_Y_TAU) is fed forward into the rate setpoint; while
that rate is above FLT_EPSILON the heading is free (the target is the measured yaw: no angle error), and once it
has decayed the target locks to the measured yaw of that moment (PX4 locks to its estimate at the same moment),
kept within a leash of the measured yaw. The feedforward has no effect on the characteristic polynomial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spero_onboard.control.config import ControlConfig
from spero_onboard.control.gains import PRESETS, CascadedGains
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.params import VehicleParams


def resolve_yaw_gains(cfg: ControlConfig) -> CascadedGains:
    """The explicit gains when given, else the named preset."""
    if cfg.yaw_gains_explicit:
        kp1, ki1, kp2, ki2, kd2 = cfg.yaw_gains_explicit
        return CascadedGains.from_flat(kp1, ki1, kp2, ki2, kd2)
    return PRESETS[cfg.yaw_gains]


def cb_torque_limits(config_name: str, params: VehicleParams) -> tuple[float, float]:
    """One-sided range of the counterbalance yaw torque: the motors cannot reverse (SPEC section 1)."""
    full = 2.0 * params.cb_max_thrust_n * params.cb_arm_m
    if config_name == "-z opposite":
        return (0.0, full)
    if config_name == "+z opposite":
        return (-full, 0.0)
    return (0.0, 0.0)


FLT_EPSILON = 1.1920929e-07  # C's FLT_EPSILON: PX4's StickYaw locks the heading once its rate is below it


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@fast_init
@dataclass(frozen=True, slots=True)
class YawCommand:
    torque_n_m: float  # tau_u after saturation
    unsaturated_n_m: float
    feedforward_n_m: float
    error_rad: float
    rate_sp_rad_s: float
    target_rad: float


class YawController:
    def __init__(self, gains: CascadedGains, cfg: ControlConfig) -> None:
        self.gains = gains
        self.cfg = cfg
        self.target_rad: float | None = None
        self.stick_rate_rad_s = 0.0  # the stick's filtered rate (PX4's StickYaw filter)
        self._locked = True  # the heading is held (False while the stick's filtered rate is not zero)
        self.i_outer = 0.0
        self.i_inner = 0.0
        self.e2_prev: float | None = None
        self._yaw_prev: float | None = None

    def reset(self, yaw_rad: float | None) -> None:
        """Target = the measured yaw, integrators cleared (landed, or yaw handed to the quads)."""
        self.target_rad = yaw_rad
        self.stick_rate_rad_s = 0.0
        self._locked = True
        self.i_outer = 0.0
        self.i_inner = 0.0
        self.e2_prev = None

    def step(
        self,
        yaw_rad: float | None,
        yaw_rate_rad_s: float | None,
        stick_rate_rad_s: float,
        *,
        dt_s: float,
        lo_n_m: float,
        hi_n_m: float,
        feedforward_n_m: float,
        integrate: bool = True,
    ) -> YawCommand:
        cfg, g = self.cfg, self.gains
        ff = feedforward_n_m if cfg.yaw_feedforward else 0.0
        if yaw_rad is None or not math.isfinite(yaw_rad):
            u = min(hi_n_m, max(lo_n_m, ff))
            return YawCommand(u, ff, ff, math.nan, math.nan, math.nan if self.target_rad is None else self.target_rad)
        rate = yaw_rate_rad_s
        if rate is None or not math.isfinite(rate):
            rate = 0.0 if self._yaw_prev is None else _wrap(yaw_rad - self._yaw_prev) / dt_s
        self._yaw_prev = yaw_rad
        raw = max(-cfg.yaw_rate_max_rad_s, min(cfg.yaw_rate_max_rad_s, stick_rate_rad_s))
        tau = cfg.yaw_stick_tau_s
        stick = self.stick_rate_rad_s + (dt_s / (tau + dt_s)) * (raw - self.stick_rate_rad_s)
        self.stick_rate_rad_s = stick
        rotating = abs(stick) > FLT_EPSILON
        if rotating or not self._locked or self.target_rad is None:
            self.target_rad = yaw_rad  # rotating: the heading is free; the first step after, it locks here
        self._locked = not rotating
        e1 = _wrap(self.target_rad - yaw_rad)
        if abs(e1) > cfg.yaw_leash_rad:
            e1 = math.copysign(cfg.yaw_leash_rad, e1)
            self.target_rad = _wrap(yaw_rad + e1)
        ilim = cfg.yaw_rate_integrator_limit
        # outer PI (candidate integral includes the current error)
        i1 = self.i_outer + g.outer.ki * dt_s * e1
        rate_sp = g.outer.kp * e1 + i1 + stick
        e2 = rate_sp - rate
        i2 = self.i_inner + g.inner.ki * dt_s * e2
        d = 0.0 if self.e2_prev is None else g.inner.kd * (e2 - self.e2_prev) / dt_s
        u_raw = ff + g.inner.kp * e2 + i2 + d
        u = min(hi_n_m, max(lo_n_m, u_raw))
        # anti-windup: integrate only when not pushing further into the saturation
        high = u_raw > hi_n_m
        low = u_raw < lo_n_m
        if integrate:
            if not ((high and e2 > 0.0) or (low and e2 < 0.0)):
                self.i_inner = max(-ilim, min(ilim, i2))
            if not ((high and e1 > 0.0) or (low and e1 < 0.0)):
                self.i_outer = max(-ilim, min(ilim, i1))
        self.e2_prev = e2
        return YawCommand(u, u_raw, ff, e1, rate_sp, self.target_rad)
