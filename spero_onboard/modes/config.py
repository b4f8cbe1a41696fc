"""``[modes]``: timers, thresholds and tolerances of the 11-state machine (SPEC section 4).

Every field has a default; the shared TOML loader maps keys 1:1 onto fields and sub-tables onto the
nested dataclasses (``[modes.rotor_spin_up]`` etc.).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from spero_onboard.core.ranges import Range, check_ranges


@dataclass(frozen=True, slots=True)
class StateTiming:
    """Minimum time, timeout and progress check of one transitional state.

    Progress check: over every window of ``progress_window_s`` the quantity the state drives must get
    at least ``progress_min`` closer to its target (rad/s for rotor states); 0 disables the check
    (states that wait for the pilot's wing flip rely on the timeout alone).
    """

    min_s: float = 0.2
    timeout_s: float = 10.0
    progress_window_s: float = 0.0
    progress_min: float = 0.0


# One subclass per transitional state, so a partial TOML sub-table (``[modes.rotor_spin_up]`` with only
# ``timeout_s``) keeps that state's other defaults.
@dataclass(frozen=True, slots=True)
class RotorSpinUpTiming(StateTiming):
    min_s: float = 0.5
    timeout_s: float = 6.0  # 2 s of profile from rest at 40 rad/s^2
    progress_window_s: float = 1.0
    progress_min: float = 5.0  # rad/s closer to hover speed per second


@dataclass(frozen=True, slots=True)
class DecelerationPreparationTiming(StateTiming):
    min_s: float = 0.3
    timeout_s: float = 3.0  # tilt 0.3 s + counterbalance spin-down


@dataclass(frozen=True, slots=True)
class RotorDecelerationTiming(StateTiming):
    min_s: float = 0.5
    timeout_s: float = 8.0  # 2 s braking + up to one homing revolution
    progress_window_s: float = 1.0
    progress_min: float = 5.0


@dataclass(frozen=True, slots=True)
class ForwardFlightInitiationTiming(StateTiming):
    min_s: float = 0.3
    timeout_s: float = 10.0  # the pilot flips the wing on the announcement


@dataclass(frozen=True, slots=True)
class VtolInitiationTiming(StateTiming):
    min_s: float = 0.3
    timeout_s: float = 10.0


@dataclass(frozen=True, slots=True)
class RotorAccelerationTiming(StateTiming):
    min_s: float = 0.5
    timeout_s: float = 6.0
    progress_window_s: float = 1.0
    progress_min: float = 5.0


@dataclass(frozen=True, slots=True)
class ModesConfig:
    # --- per transitional state ------------------------------------------------------------------
    rotor_spin_up: RotorSpinUpTiming = field(default_factory=RotorSpinUpTiming)
    deceleration_preparation: DecelerationPreparationTiming = field(default_factory=DecelerationPreparationTiming)
    rotor_deceleration: RotorDecelerationTiming = field(default_factory=RotorDecelerationTiming)
    forward_flight_initiation: ForwardFlightInitiationTiming = field(default_factory=ForwardFlightInitiationTiming)
    vtol_initiation: VtolInitiationTiming = field(default_factory=VtolInitiationTiming)
    rotor_acceleration: RotorAccelerationTiming = field(default_factory=RotorAccelerationTiming)
    # --- measured guards ---------------------------------------------------------------------------
    settle_s: float = 0.2  # a measured guard must hold this long (never a single sample)
    hover_speed_tol_rad_s: float = 2.0  # |rotor speed - hover| below this = "at hover speed"
    rotor_stopped_rad_s: float = 0.5  # |rotor speed| below this = "rotor stopped"
    cb_stopped_rad_s: float = 20.0  # counterbalance motor speed below this = "stopped"
    home_angle_tol_rad: float = 0.05  # |rotor angle - lock angle| below this = "homed"
    # the rotor-deceleration states abort when the body's yaw rate runs away from the pilot's yaw-rate command
    # by more than this for settle_s (the tilt servos are not measured: a stuck tilt shows up only as yaw)
    yaw_runaway_rad_s: float = 0.5
    yaw_runaway_settle_s: float = 0.05  # short: a runaway grows by tens of rad/s^2
    min_forward_height_m: float = 1.0  # above the floor, to start the forward transition (the sim's room)
    back_transition_speed_m_s: float = 10.0  # FORWARD_FLIGHT -> VTOL_INITIATION only below this
    fw_trim_speed_m_s: float = 20.0  # the wing carries the weight (FC2's VT_ARSP_TRANS: its quads stop above it)
    # FC2's FW request (TRANSITION_TO_FW, PX4 completes it at VT_ARSP_TRANS) from this speed: the paper's hybrid limit
    fw_request_speed_m_s: float = 10.0
    fw_trim_hysteresis_m_s: float = 2.0  # FC2 back to MC below fw_request_speed - hysteresis
    # --- geometry without sensors: servo model (actuator units per second) + margin ------------------
    tilt_slew_per_s: float = 2.0 / 0.3  # 180 deg (-1..+1) in 0.3 s
    rail_slew_per_s: float = 2.0 / 0.5  # 0.05 m (-1..+1) in 0.5 s
    servo_margin_s: float = 0.15  # after the model reaches the target, wait this long more
    servo_reached_tol: float = 0.02  # model position within this of the target = reached
    # --- wing flip (observed by mocap) -------------------------------------------------------------
    flip_same_deg: float = 190.0
    flip_opposite_deg: float = 0.0
    flip_tol_deg: float = 5.0  # latched = within this of the target for settle_s
    # --- health --------------------------------------------------------------------------------------
    refuse_outside_geofence: bool = True

    def timing(self, state_name: str) -> StateTiming:
        """The timing of a transitional state by its FlightState name (e.g. "ROTOR_SPIN_UP")."""
        t: StateTiming = getattr(self, state_name.lower())
        return t

    def validate(self) -> list[str]:
        problems: list[str] = []
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, StateTiming):
                key = f"modes.{f.name}"
                if not (math.isfinite(value.min_s) and value.min_s >= 0.0):
                    problems.append(f"{key}.min_s: {value.min_s} must be >= 0")
                if not (math.isfinite(value.timeout_s) and value.timeout_s > value.min_s):
                    problems.append(f"{key}.timeout_s: {value.timeout_s} must be > min_s ({value.min_s})")
                if not (math.isfinite(value.progress_window_s) and value.progress_window_s >= 0.0):
                    problems.append(f"{key}.progress_window_s: {value.progress_window_s} must be >= 0 (0 = off)")
                if not (math.isfinite(value.progress_min) and value.progress_min >= 0.0):
                    problems.append(f"{key}.progress_min: {value.progress_min} must be >= 0")
            elif isinstance(value, float) and not math.isfinite(value):
                problems.append(f"modes.{f.name}: {value} must be a finite number")
        positive = (
            "settle_s",
            "hover_speed_tol_rad_s",
            "rotor_stopped_rad_s",
            "cb_stopped_rad_s",
            "home_angle_tol_rad",
            "yaw_runaway_rad_s",
            "yaw_runaway_settle_s",
            "back_transition_speed_m_s",
            "fw_trim_speed_m_s",
            "fw_request_speed_m_s",
            "tilt_slew_per_s",
            "rail_slew_per_s",
            "servo_reached_tol",
            "flip_tol_deg",
        )
        for name in positive:
            v = getattr(self, name)
            if not v > 0.0:
                problems.append(f"modes.{name}: {v} must be > 0")
        for name in ("min_forward_height_m", "fw_trim_hysteresis_m_s", "servo_margin_s"):
            v = getattr(self, name)
            if not v >= 0.0:
                problems.append(f"modes.{name}: {v} must be >= 0")
        if self.fw_trim_hysteresis_m_s >= self.fw_trim_speed_m_s:
            problems.append(
                f"modes.fw_trim_hysteresis_m_s: {self.fw_trim_hysteresis_m_s} must be < fw_trim_speed_m_s "
                f"({self.fw_trim_speed_m_s})"
            )
        if self.fw_trim_hysteresis_m_s >= self.fw_request_speed_m_s:
            problems.append(
                f"modes.fw_trim_hysteresis_m_s: {self.fw_trim_hysteresis_m_s} must be < fw_request_speed_m_s "
                f"({self.fw_request_speed_m_s})"
            )
        if self.fw_request_speed_m_s > self.fw_trim_speed_m_s:
            problems.append(
                f"modes.fw_request_speed_m_s: {self.fw_request_speed_m_s} must be <= fw_trim_speed_m_s "
                f"({self.fw_trim_speed_m_s})"
            )
        if abs(self.flip_same_deg - self.flip_opposite_deg) <= 2.0 * self.flip_tol_deg:
            problems.append(
                "modes.flip_tol_deg: must be less than half the distance between flip_same_deg and flip_opposite_deg"
            )
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, StateTiming):
                problems += check_ranges(value, f"modes.{f.name}", _TIMING_RANGES, problems)
        return problems + check_ranges(self, "modes", _RANGES, problems)


_TIMING_RANGES = {
    "min_s": Range(0.0, 60.0, "s"),
    "timeout_s": Range(0.0, 600.0, "s", lo_open=True),
    "progress_window_s": Range(0.0, 60.0, "s", why="0 = off"),
    "progress_min": Range(0.0, 1000.0),
}
_SPEED = Range(0.0, 60.0, "m/s", lo_open=True)
_RANGES = {
    "settle_s": Range(0.0, 5.0, "s", lo_open=True),
    "hover_speed_tol_rad_s": Range(0.0, 50.0, "rad/s", lo_open=True),
    "rotor_stopped_rad_s": Range(0.0, 20.0, "rad/s", lo_open=True),
    "cb_stopped_rad_s": Range(0.0, 500.0, "rad/s", lo_open=True),
    "home_angle_tol_rad": Range(0.0, math.pi, "rad", lo_open=True),
    "yaw_runaway_rad_s": Range(0.0, 20.0, "rad/s", lo_open=True),
    "yaw_runaway_settle_s": Range(0.0, 5.0, "s", lo_open=True),
    "min_forward_height_m": Range(0.0, 100.0, "m"),
    "back_transition_speed_m_s": _SPEED,
    "fw_trim_speed_m_s": _SPEED,
    "fw_request_speed_m_s": _SPEED,
    "fw_trim_hysteresis_m_s": Range(0.0, 20.0, "m/s"),
    "tilt_slew_per_s": Range(0.0, 1000.0, "/s", lo_open=True),
    "rail_slew_per_s": Range(0.0, 1000.0, "/s", lo_open=True),
    "servo_margin_s": Range(0.0, 10.0, "s"),
    "servo_reached_tol": Range(0.0, 1.0, lo_open=True),
    "flip_same_deg": Range(-360.0, 360.0, "deg"),
    "flip_opposite_deg": Range(-360.0, 360.0, "deg"),
    "flip_tol_deg": Range(0.0, 90.0, "deg", lo_open=True),
}
