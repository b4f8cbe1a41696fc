"""Main-rotor speed control through the bidirectional ESC (set 1 is a torque command, -1..+1 of the
motor's torque limit).

- Profiles: constant-acceleration ramps of the speed reference, starting from the CURRENT measured
  speed (``reset``), with the feedforward torque ``I_rotor·alpha_ref + drag(omega_ref)``;
- closed-loop PI hold on the measured speed (RAW_RPM);
- braked deceleration (the ESC brakes: |alpha| above the drag's own ~6.9 rad/s^2); with the rotor angle
  measured it is planned to end AT the lock angle: at the start the stop is put on the first lock angle
  beyond the braking distance (profile deceleration down to the homing speed, then the final homing's
  curve), and the rotor follows omega^2 = w_h^2 + 2·a·(s - s_h) (s = angle left, s_h = the homing
  curve's distance, a just under the profile's deceleration) until the final homing takes over;
- the final homing to the lock angle (0) from the rotor body's angle, from any state below the homing
  speed (the hand-over, a restart, a crossing too fast to stop): the lock-angle hold (PD) as soon as it can
  stop the rotor within its linear range of the lock (up to 1.25 rad past it: pulling back is a torque of
  the brake's sign), else the curve min(w_h, sqrt(2·a·d)) to the lock ahead, re-accelerating to it at a
  (a small drive, at most homing_max, that the quads hold) rather than creeping;
- "no spin-up" modes (ramp down, braked deceleration) clip the torque so |omega| can only fall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import Final

from spero_onboard.control.config import ControlConfig
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.params import VehicleParams


class RotorMode(Enum):
    NEUTRAL = "neutral"  # no torque (the allocation applies the kill value when killed/disarmed)
    RAMP_DOWN = "ramp_down"  # braked ramp to 0, never drives |omega| up (ARMED)
    SPIN_UP = "spin_up"  # constant acceleration to hover, then hold
    HOLD = "hold"  # PI hold at hover speed
    MODULATE = "modulate"  # hold the reference (P only) minus a yaw torque: yaw by rotor-speed modulation
    DECEL_HOME = "decel_home"  # braked constant deceleration to 0, then home to the lock angle
    LOCK = "lock"  # stopped: hold the lock angle (PD) if the angle is measured; at or above the homing speed brake only


class RotorModes:
    """``RotorMode``'s members as plain class attributes: on CPython 3.11 ``RotorMode.HOLD`` goes through the
    enum metaclass's ``__getattr__`` hook (~0.15 us; ``step`` compares the mode up to eight times a tick). The same
    objects (tests/unit/test_core_fast_paths.py)."""

    NEUTRAL: Final = RotorMode.NEUTRAL
    RAMP_DOWN: Final = RotorMode.RAMP_DOWN
    SPIN_UP: Final = RotorMode.SPIN_UP
    HOLD: Final = RotorMode.HOLD
    MODULATE: Final = RotorMode.MODULATE
    DECEL_HOME: Final = RotorMode.DECEL_HOME
    LOCK: Final = RotorMode.LOCK


@fast_init
@dataclass(frozen=True, slots=True)
class RotorCommand:
    esc: float  # set 1 value before calibration, in [-1, 1]
    torque_n_m: float  # the motor torque that represents
    speed_ref_rad_s: float
    alpha_ref_rad_s2: float
    homing: bool = False


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class RotorController:
    def __init__(self, cfg: ControlConfig, params: VehicleParams) -> None:
        self.cfg = cfg
        self.params = params
        self.ref_rad_s = 0.0
        self.integ_n_m = 0.0
        # the planned stop of DECEL_HOME: angle left to the chosen lock crossing, its deceleration, the
        # last angle seen (to count the turns), and whether the plan has handed over to the final homing
        self._stop_left_rad: float | None = None
        self._stop_decel_rad_s2 = 0.0
        self._stop_last_angle = 0.0
        self._stop_handed_over = False
        self._holding = False  # the final homing has handed the rotor to the lock-angle hold

    def reset(self, speed_rad_s: float | None) -> None:
        """Start the next profile from the current speed (0 when unknown); clear the integrator."""
        self.ref_rad_s = speed_rad_s if speed_rad_s is not None and math.isfinite(speed_rad_s) else 0.0
        self.integ_n_m = 0.0
        self._clear_stop_plan()

    def _clear_stop_plan(self) -> None:
        self._stop_left_rad = None
        self._stop_decel_rad_s2 = 0.0
        self._stop_handed_over = False
        self._holding = False

    def _planned_stop(self, omega: float, angle: float, dt_s: float) -> tuple[float, float] | None:
        """DECEL_HOME with the angle measured: (torque, alpha) along the planned stop, or None once the
        plan is done (below the homing speed: the final homing takes over) or cannot be made."""
        cfg, p = self.cfg, self.params
        two_pi = 2.0 * math.pi
        if self._stop_handed_over:
            return None
        w_h = cfg.homing_speed_rad_s
        s_h = w_h * w_h / (2.0 * cfg.homing_decel_rad_s2)  # the final homing's own distance
        if self._stop_left_rad is None:
            if omega <= w_h:
                return None
            # the first lock crossing at least the braking distance (profile deceleration to the homing
            # speed, then the final homing, plus a margin) ahead
            d0 = (-angle) % two_pi
            need = (omega * omega - w_h * w_h) / (2.0 * cfg.rotor_decel_rad_s2) + s_h + cfg.stop_plan_margin_rad
            turns = max(0, math.ceil((need - d0) / two_pi))
            self._stop_left_rad = d0 + two_pi * turns
            self._stop_decel_rad_s2 = (omega * omega - w_h * w_h) / (2.0 * (self._stop_left_rad - s_h))
        else:
            # count the turns from the angle's steps (|step| < pi per tick: 0.8 rad at 80 rad/s, 100 Hz),
            # then lock the phase to the measured angle so the stop lands on the lock angle exactly
            left = self._stop_left_rad - wrap_pi(angle - self._stop_last_angle)
            phase = (-angle) % two_pi
            self._stop_left_rad = phase + two_pi * round((left - phase) / two_pi)
        self._stop_last_angle = angle
        a = self._stop_decel_rad_s2
        if self._stop_left_rad <= s_h or omega <= 0.0:
            # the homing speed at the homing curve's start: the final homing (_stop_at_lock) takes over
            self._stop_handed_over = True
            self.ref_rad_s = w_h
            return None
        w_des = math.sqrt(w_h * w_h + 2.0 * a * (self._stop_left_rad - s_h))
        self.ref_rad_s = w_des
        tau = self._pi(omega, p.i_rotor_z_kg_m2 * -a + self._drag(w_des), dt_s)
        return self._no_spin_up(tau, omega), -a

    def _ramp(self, target: float, alpha: float, dt_s: float) -> float:
        d = target - self.ref_rad_s
        step = alpha * dt_s
        if abs(d) <= step:
            self.ref_rad_s = target
            return 0.0
        self.ref_rad_s += math.copysign(step, d)
        return math.copysign(alpha, d)

    def _drag(self, omega: float) -> float:
        return self.params.rotor_drag_torque_n_m(omega)

    def _pi(self, omega: float | None, ff: float, dt_s: float, integrate: bool = True) -> float:
        if omega is None:
            return ff
        err = self.ref_rad_s - omega
        limit = self.params.rotor_torque_limit_n_m
        unclamped = ff + self.cfg.rotor_kp_n_m_per_rad_s * err + self.integ_n_m
        saturated_same_way = (unclamped >= limit and err > 0) or (unclamped <= -limit and err < 0)
        if integrate and not saturated_same_way:
            lim = self.cfg.rotor_i_limit_n_m
            self.integ_n_m = min(lim, max(-lim, self.integ_n_m + self.cfg.rotor_ki_n_m_per_rad * err * dt_s))
        return ff + self.cfg.rotor_kp_n_m_per_rad_s * err + self.integ_n_m

    def _no_spin_up(self, tau: float, omega: float | None) -> float:
        """Clip so the torque cannot raise |omega| (it may only brake or let drag act)."""
        if omega is None:
            return min(tau, 0.0) if self.ref_rad_s >= 0 else max(tau, 0.0)
        if omega > 0.0:
            return min(tau, self._drag(omega))
        if omega < 0.0:
            return max(tau, self._drag(omega))
        return 0.0

    def _home(self, omega: float | None, angle: float | None) -> float:
        w = 0.0 if omega is None else omega
        if angle is None or not math.isfinite(angle):
            tau = -self.cfg.homing_kd_n_m_per_rad_s * w  # no angle: only damp the motion
        else:
            tau = -self.cfg.homing_kp_n_m_per_rad * wrap_pi(angle) - self.cfg.homing_kd_n_m_per_rad_s * w
        m = self.cfg.homing_max_n_m
        return min(m, max(-m, tau))

    def _loop_delay_s(self) -> float:
        """From computing a torque to the rotor feeling it: the delay ticks, the actuator decimation and the
        motor's lag (``motor_time_constant_s``, which the sim gives the main rotor's motor too)."""
        cfg = self.cfg
        return cfg.actuator_delay_ticks / cfg.loop_hz + 1.0 / cfg.actuator_hz + self.params.motor_time_constant_s

    def _hold_window(self) -> tuple[float, float]:
        """(short, reach) of the lock-angle hold (``_home``) in the final homing. Reach: its linear range, past
        which its P term alone saturates (homing_max / kp, 1.25 rad); it pulls a rotor back from there with at
        most homing_max, a torque of the brake's sign, which the +z opposite counterbalances balance. Short:
        where its pull towards the lock from rest is no more than the homing curve's own torque
        (I_rotor * homing_decel / kp, 0.4 rad), so that short of the lock the curve, not the hold, re-accelerates."""
        cfg = self.cfg
        kp = cfg.homing_kp_n_m_per_rad
        reach = min(math.pi, cfg.homing_max_n_m / kp) if kp > 0.0 else math.pi
        short = min(reach, self.params.i_rotor_z_kg_m2 * cfg.homing_decel_rad_s2 / kp) if kp > 0.0 else reach
        return short, reach

    def _stop_at_lock(self, omega: float, angle: float, dt_s: float) -> tuple[float, float]:
        """The final homing, from any state below the homing speed (the planned stop's hand-over, a restart, a
        crossing too fast to stop): the hold (``_home``) once it can stop the rotor within its reach of the
        lock; before that the homing curve omega_des = min(w_h, sqrt(2·a·d)) to the lock ahead (d the forward
        angle left), re-accelerating to it at a when behind it, never above the homing speed."""
        cfg, p = self.cfg, self.params
        err = wrap_pi(angle)
        short, reach = self._hold_window()
        if self._holding and abs(err) > reach:
            self._holding = False  # thrown out of the hold's range: the curve takes the rotor to the next lock
        if not self._holding:
            # where the hold, braking at its clamp after the loop's delay, would stop the rotor
            a_hold = cfg.homing_max_n_m / p.i_rotor_z_kg_m2
            stop_at = err + omega * self._loop_delay_s() + omega * abs(omega) / (2.0 * a_hold)
            self._holding = -short <= err <= reach and abs(stop_at) <= reach
        w_h = cfg.homing_speed_rad_s
        if self._holding:
            self.ref_rad_s = 0.0
            self.integ_n_m = 0.0
            tau = self._home(omega, angle)
            return (self._no_spin_up(tau, omega) if abs(omega) >= w_h else tau), 0.0  # as LOCK
        a = cfg.homing_decel_rad_s2
        w_stop = math.sqrt(2.0 * a * ((-angle) % (2.0 * math.pi)))
        # behind the curve (stopped short, slowed by a late brake, or thrown past the lock): re-accelerate at a,
        # up to a speed the loop's delay cannot carry past the homing speed (half of it at least, should a
        # config's delay eat more). Its reaction (I_rotor·a, 0.016 N m; the P term and all clamped at
        # homing_max, 0.05) is one the +z opposite counterbalances cannot balance: the quads hold it (they carry
        # the weight here, 6.7 of 10 N each: 4 x 0.016 m x 3.3 N = 0.21 N m of yaw headroom)
        w_up = min(w_stop, max(w_h - a * self._loop_delay_s(), 0.5 * w_h))
        if self.ref_rad_s < w_up:
            self.ref_rad_s = min(w_up, max(self.ref_rad_s, min(omega, w_up)) + a * dt_s)
            alpha = a if self.ref_rad_s < w_up else 0.0
        else:
            self.ref_rad_s = min(w_h, w_stop, self.ref_rad_s)
            alpha = -a if self.ref_rad_s == w_stop else 0.0
        drag = self._drag(omega)
        tau = p.i_rotor_z_kg_m2 * alpha + drag + cfg.rotor_kp_n_m_per_rad_s * (self.ref_rad_s - omega)
        # drive only below the curve and that ceiling (so never at or above the homing speed), at most homing_max
        return (min(tau, drag) if omega >= w_up else min(tau, drag + cfg.homing_max_n_m)), alpha

    def step(
        self,
        mode: RotorMode,
        omega_rad_s: float | None,
        angle_rad: float | None,
        dt_s: float,
        yaw_torque_n_m: float = 0.0,
    ) -> RotorCommand:
        """One tick. ``yaw_torque_n_m`` (MODULATE only): the body torque wanted from the rotor's reaction."""
        cfg, p = self.cfg, self.params
        omega = omega_rad_s if omega_rad_s is not None and math.isfinite(omega_rad_s) else None
        alpha = 0.0
        homing = False
        hover = cfg.hover_speed_rad_s
        if mode != RotorModes.DECEL_HOME:
            self._clear_stop_plan()
        planned: tuple[float, float] | None = None
        if mode == RotorModes.DECEL_HOME and omega is not None and angle_rad is not None and math.isfinite(angle_rad):
            planned = self._planned_stop(omega, angle_rad, dt_s)
        if planned is not None:
            tau, alpha = planned
        elif mode == RotorModes.NEUTRAL:
            self.reset(omega)
            tau = 0.0
        elif mode == RotorModes.RAMP_DOWN:
            alpha = self._ramp(0.0, cfg.rotor_decel_rad_s2, dt_s)
            if self.ref_rad_s == 0.0:  # at the end: P braking to rest (coasting on drag alone takes minutes)
                self.integ_n_m = 0.0
                tau = 0.0 if omega is None else -cfg.rotor_kp_n_m_per_rad_s * omega
            else:
                tau = self._pi(omega, p.i_rotor_z_kg_m2 * alpha + self._drag(self.ref_rad_s), dt_s)
            tau = self._no_spin_up(tau, omega)
        elif mode in (RotorModes.SPIN_UP, RotorModes.HOLD):
            if mode == RotorModes.SPIN_UP:
                alpha = self._ramp(hover, cfg.rotor_alpha_rad_s2, dt_s)
            else:
                alpha = self._ramp(hover, cfg.rotor_alpha_rad_s2, dt_s)  # a hold from off-speed ramps back first
            tau = self._pi(omega, p.i_rotor_z_kg_m2 * alpha + self._drag(self.ref_rad_s), dt_s)
        elif mode == RotorModes.MODULATE:
            ref = self.ref_rad_s  # hold the speed the profile left (hover in DECELERATION_PREPARATION)
            w = ref if omega is None else omega
            hold = self._drag(w) + cfg.rotor_kp_n_m_per_rad_s * (ref - w)
            m = cfg.yaw_modulation_max_n_m
            tau = hold - min(m, max(-m, yaw_torque_n_m))
            band = cfg.yaw_modulation_band_rad_s
            if w < ref - band:
                tau = max(tau, self._drag(w))
            elif w > ref + band:
                tau = min(tau, self._drag(w))
        elif mode == RotorModes.DECEL_HOME:
            # braked ramp down to the homing speed, then brake so the rotor stops AT the lock angle:
            # braking only (negative motor torque), which the +z opposite counterbalances can balance
            floor = cfg.homing_speed_rad_s if angle_rad is not None and math.isfinite(angle_rad) else 0.0
            if self.ref_rad_s > floor or omega is None:
                alpha = self._ramp(floor, cfg.rotor_decel_rad_s2, dt_s)
                tau = self._no_spin_up(
                    self._pi(omega, p.i_rotor_z_kg_m2 * alpha + self._drag(self.ref_rad_s), dt_s), omega
                )
            elif angle_rad is None or not math.isfinite(angle_rad):
                tau = self._no_spin_up(self._pi(omega, p.i_rotor_z_kg_m2 * alpha, dt_s), omega)
            else:
                homing = True
                tau, alpha = self._stop_at_lock(omega, angle_rad, dt_s)
        else:  # LOCK
            self.ref_rad_s = 0.0
            self.integ_n_m = 0.0
            homing = True
            tau = self._home(omega, angle_rad)
            if omega is not None and abs(omega) >= cfg.homing_speed_rad_s:
                # turning at the homing speed or faster: brake only. The PD's P term (up to kp·pi) can
                # beat its damping there and would drive the rotor up in a state that keeps it stopped.
                tau = self._no_spin_up(tau, omega)
        limit = p.rotor_torque_limit_n_m
        tau = min(limit, max(-limit, tau))
        # by position (esc, torque_n_m, speed_ref_rad_s, alpha_ref_rad_s2, homing): keywords cost ~0.1 us each
        return RotorCommand(tau / limit, tau, self.ref_rad_s, alpha, homing)
