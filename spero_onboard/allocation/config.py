"""``[actuators]``: calibration of FC1's six actuator sets (SPEC section 3's table as defaults).

Servo convention (the sim's, and the default calibration): tilt -1..+1 is -90..+90 deg, 0 = thrust
forward, +1 = thrust producing +yaw torque (rotor spin direction). CoP rail: -1 forward end, +1 aft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

NAN = math.nan


@dataclass(frozen=True, slots=True)
class ActuatorCal:
    """One actuator set: ``kill`` value (NaN = hold), travel limits, direction."""

    kill: float = NAN
    min: float = -1.0
    max: float = 1.0
    reversed: bool = False


# Subclasses carry each kind's kill default, so a partial sub-table ([actuators.rotor_esc] with only
# ``max``) keeps the right kill value.
@dataclass(frozen=True, slots=True)
class RotorEscCal(ActuatorCal):
    kill: float = 0.0  # neutral: no torque


@dataclass(frozen=True, slots=True)
class CbThrottleCal(ActuatorCal):
    kill: float = -1.0  # stopped


@dataclass(frozen=True, slots=True)
class ServoCal(ActuatorCal):
    kill: float = NAN  # hold


@dataclass(frozen=True, slots=True)
class ActuatorConfig:
    rotor_esc: RotorEscCal = field(default_factory=RotorEscCal)  # set 1
    cb_throttle_left: CbThrottleCal = field(default_factory=CbThrottleCal)  # set 2
    cb_throttle_right: CbThrottleCal = field(default_factory=CbThrottleCal)  # set 3
    cb_tilt_left: ServoCal = field(default_factory=ServoCal)  # set 4, hold
    cb_tilt_right: ServoCal = field(default_factory=ServoCal)  # set 5, hold
    cop_rail: ServoCal = field(default_factory=ServoCal)  # set 6, hold
    # counterbalance configurations, as calibrated (tilt_left, tilt_right) pairs
    z_neg_opposite: tuple[float, float] = (1.0, 1.0)
    z_pos_opposite: tuple[float, float] = (-1.0, -1.0)
    forward: tuple[float, float] = (0.0, 0.0)
    cop_forward: float = -1.0
    cop_aft: float = 1.0
    # counterbalance thrust <-> throttle: thrust = cb_max_thrust * ((throttle + 1) / 2) ** cb_thrust_exponent
    cb_thrust_exponent: float = 1.0

    def validate(self) -> list[str]:
        problems: list[str] = []
        for f in fields(self):
            value = getattr(self, f.name)
            key = f"actuators.{f.name}"
            if isinstance(value, ActuatorCal):
                if not (-1.0 <= value.min < value.max <= 1.0):
                    problems.append(f"{key}: min {value.min} / max {value.max} must satisfy -1 <= min < max <= 1")
                if not math.isnan(value.kill) and not (-1.0 <= value.kill <= 1.0):
                    problems.append(f"{key}.kill: {value.kill} must be in [-1, 1] or nan (hold)")
            elif isinstance(value, tuple) and (
                len(value) != 2 or not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in value)
            ):
                problems.append(f"{key}: {list(value)} must be [tilt_left, tilt_right], each in [-1, 1]")
        for name in ("cop_forward", "cop_aft"):
            v = getattr(self, name)
            if not (math.isfinite(v) and -1.0 <= v <= 1.0):
                problems.append(f"actuators.{name}: {v} must be in [-1, 1]")
        for name in ("rotor_esc", "cb_throttle_left", "cb_throttle_right"):
            if math.isnan(getattr(self, name).kill):
                problems.append(
                    f"actuators.{name}.kill: a motor's kill value must be a number (motor stopped), not nan"
                )
        if not (math.isfinite(self.cb_thrust_exponent) and 0.5 <= self.cb_thrust_exponent <= 3.0):
            problems.append(f"actuators.cb_thrust_exponent: {self.cb_thrust_exponent} must be in [0.5, 3]")
        return problems
