"""``[control]``: loop rate, rotor speed profile and loops, yaw gains (SPEC section 5)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from spero_onboard.control.stability_target import StabilityTarget
from spero_onboard.core.ranges import Range, check_ranges

YAW_GAIN_PRESETS = ("default", "paper")


@dataclass(frozen=True, slots=True)
class ControlConfig:
    loop_hz: float = 100.0  # the daemon's tick; the controllers run once per tick
    actuator_hz: float = 50.0  # DO_SET_ACTUATOR rate (the daemon decimates; the core computes every tick)
    actuator_delay_ticks: int = 1  # delay from computing to the actuator acting (stability check)
    # --- main rotor --------------------------------------------------------------------------------
    hover_speed_rad_s: float = 80.0
    rotor_alpha_rad_s2: float = 40.0  # constant acceleration of spin-up / rotor acceleration
    rotor_decel_rad_s2: float = 40.0  # constant braked deceleration, must exceed the drag's own 6.9
    rotor_kp_n_m_per_rad_s: float = 0.016  # speed PI (output: ESC torque) around the feedforward
    rotor_ki_n_m_per_rad: float = 0.02
    rotor_i_limit_n_m: float = 0.05  # anti-windup clamp of the speed integrator
    homing_speed_rad_s: float = 5.0  # below this (after braking) the rotor is homed to its lock angle
    homing_decel_rad_s2: float = 10.0  # braking into the lock angle from the homing speed
    homing_kp_n_m_per_rad: float = 0.04  # PD on the lock angle
    homing_kd_n_m_per_rad_s: float = 0.016
    homing_max_n_m: float = 0.05
    # the planned stop (DECEL_HOME, angle measured): braking distance margin beyond the profile's, so the
    # planned deceleration sits just under rotor_decel_rad_s2 and the speed loop has headroom
    stop_plan_margin_rad: float = 0.5
    # --- yaw ---------------------------------------------------------------------------------------
    yaw_gains: str = "default"  # preset "default" | "paper" ...
    yaw_gains_explicit: tuple[float, ...] = ()  # ... or (kp1, ki1, kp2, ki2, kd2): overrides the preset
    yaw_rate_max_rad_s: float = 1.6  # clamp of the pilot's yaw-rate stick (at or above rc.yaw_rate_max_rad_s)
    yaw_leash_rad: float = 0.5  # the held yaw target stays within this of the measured yaw
    # the stick's rate filter: FC2's MPC_MAN_Y_TAU (PX4's StickYaw), so that the two lock the heading together
    yaw_stick_tau_s: float = 0.08
    yaw_rate_integrator_limit: float = 1.0  # anti-windup clamp of each integrator (in output units)
    yaw_modulation_max_n_m: float = 0.1  # yaw torque by rotor-speed modulation (DECELERATION_PREPARATION)
    yaw_modulation_band_rad_s: float = 10.0  # rotor speed may leave hover by at most this while modulating
    yaw_feedforward: bool = True  # d_yaw feedforward (off only for comparison runs)
    # the sampled stability check's margin, in continuous-time terms (the same at every loop rate;
    # control/stability.py): every mode of the closed loop decays at least this fast and is this well damped
    stability_min_decay_per_s: float = 2.0  # 1/s: the slowest mode settles (2 %) within ln(50)/2 = 2 s
    stability_min_damping: float = 0.1
    # --- forward flight: the counterbalances' forward thrust (the pilot's slider, 0..1 of 2 x cb max) ----
    # a speed governor caps it: at most drag(v) + m * gain * (limit - v), so at the limit only the drag is
    # carried and above it nothing. The room default (the paper flew ~1-2 m/s across a mocap room) keeps a
    # full slider from pushing 16 N; an open-air config (trimmed forward flight, ~20 m/s) raises the limit.
    forward_speed_limit_m_s: float = 3.0
    forward_speed_gain_per_s: float = 1.0
    # --- altitude -----------------------------------------------------------------------------------
    lift_feedforward: bool = False  # offboard lift-loss feedforward through FC2 (SPEC section 5, optional)

    @property
    def dt_s(self) -> float:
        return 1.0 / self.loop_hz

    def stability_target(self) -> StabilityTarget:
        """The sampled check's target (``control/stability.py``); call after ``validate()``."""
        return StabilityTarget(self.stability_min_decay_per_s, self.stability_min_damping)

    def validate(self) -> list[str]:
        problems: list[str] = []
        for name in (
            "loop_hz",
            "actuator_hz",
            "hover_speed_rad_s",
            "rotor_alpha_rad_s2",
            "rotor_decel_rad_s2",
            "homing_speed_rad_s",
            "yaw_rate_max_rad_s",
            "yaw_leash_rad",
            "homing_max_n_m",
            "homing_decel_rad_s2",
            "forward_speed_limit_m_s",
            "forward_speed_gain_per_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                problems.append(f"control.{name}: {v} must be > 0")
        for name in (
            "rotor_kp_n_m_per_rad_s",
            "rotor_ki_n_m_per_rad",
            "rotor_i_limit_n_m",
            "homing_kp_n_m_per_rad",
            "homing_kd_n_m_per_rad_s",
            "yaw_rate_integrator_limit",
            "yaw_modulation_max_n_m",
            "yaw_modulation_band_rad_s",
            "stop_plan_margin_rad",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                problems.append(f"control.{name}: {v} must be >= 0")
        if self.loop_hz > 0 and self.actuator_hz > self.loop_hz:
            problems.append(f"control.actuator_hz: {self.actuator_hz} must be <= loop_hz ({self.loop_hz})")
        if self.actuator_delay_ticks < 0:
            problems.append(f"control.actuator_delay_ticks: {self.actuator_delay_ticks} must be >= 0")
        if self.yaw_gains not in YAW_GAIN_PRESETS:
            problems.append(f"control.yaw_gains: {self.yaw_gains!r} must be one of {', '.join(YAW_GAIN_PRESETS)}")
        if self.yaw_gains_explicit and (
            len(self.yaw_gains_explicit) != 5 or not all(math.isfinite(g) and g >= 0 for g in self.yaw_gains_explicit)
        ):
            problems.append(
                f"control.yaw_gains_explicit: {list(self.yaw_gains_explicit)} must be 5 gains >= 0 "
                "[kp1, ki1, kp2, ki2, kd2] (or empty to use the preset)"
            )
        if self.hover_speed_rad_s > 0 and self.homing_speed_rad_s >= self.hover_speed_rad_s:
            problems.append("control.homing_speed_rad_s: must be below hover_speed_rad_s")
        return problems + check_ranges(self, "control", _RANGES, problems)


_GAIN = Range(0.0, 100.0, why="gains tune searches (0, 100]")
_TORQUE = Range(0.0, 2.0, "N m", why="the main rotor motor's limit is 0.2 N m")
_RANGES = {
    "loop_hz": Range(10.0, 1000.0, "Hz", why="the daemon ticks at 100 Hz; the stability check assumes one tick"),
    "actuator_hz": Range(0.0, 1000.0, "Hz", lo_open=True),
    "actuator_delay_ticks": Range(0, 10, "ticks"),
    "hover_speed_rad_s": Range(0.0, 200.0, "rad/s", lo_open=True, why="the paper hovers at 80 rad/s"),
    "rotor_alpha_rad_s2": Range(0.0, 200.0, "rad/s^2", lo_open=True),
    "rotor_decel_rad_s2": Range(0.0, 200.0, "rad/s^2", lo_open=True),
    "rotor_kp_n_m_per_rad_s": _GAIN,
    "rotor_ki_n_m_per_rad": _GAIN,
    "rotor_i_limit_n_m": _TORQUE,
    "homing_speed_rad_s": Range(0.0, 50.0, "rad/s", lo_open=True),
    "homing_decel_rad_s2": Range(0.0, 200.0, "rad/s^2", lo_open=True),
    "homing_kp_n_m_per_rad": _GAIN,
    "homing_kd_n_m_per_rad_s": _GAIN,
    "homing_max_n_m": _TORQUE,
    "stop_plan_margin_rad": Range(0.0, 2.0 * math.pi, "rad"),
    "yaw_gains_explicit": _GAIN,
    "yaw_rate_max_rad_s": Range(0.0, 10.0, "rad/s", lo_open=True),
    "yaw_leash_rad": Range(0.0, math.pi, "rad", lo_open=True),
    "yaw_stick_tau_s": Range(0.0, 5.0, "s"),  # MPC_MAN_Y_TAU's range
    "yaw_rate_integrator_limit": Range(0.0, 10.0),
    "yaw_modulation_max_n_m": _TORQUE,
    "yaw_modulation_band_rad_s": Range(0.0, 80.0, "rad/s"),
    "stability_min_decay_per_s": Range(0.0, 100.0, "1/s", why="2 /s: the slowest mode settles (2 %) within 2 s"),
    "stability_min_damping": Range(0.0, 1.0, hi_open=True),
    "forward_speed_limit_m_s": Range(0.0, 40.0, "m/s", lo_open=True),
    "forward_speed_gain_per_s": Range(0.0, 20.0, "1/s", lo_open=True),
}
