"""Control outputs -> FC1's six actuator sets (SPEC section 3), with the per-set calibration.

- Motors (rotor ESC, counterbalance throttles): the logical value in [-1, 1] is reversed when
  configured, mapped linearly onto [min, max] of its calibration and clamped there.
- Tilt servos and the CoP rail: the configuration values are already calibrated (a configured pair per
  counterbalance configuration, the rail's two ends); they are clamped to [min, max]. ``None`` = hold
  (NaN: PX4 leaves the output unchanged).
- Kill: every set to its configured kill value (motors stopped, servos held).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spero_onboard.allocation.config import ActuatorCal, ActuatorConfig
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.messages import ActuatorSetpoint
from spero_onboard.core.params import VehicleParams
from spero_onboard.core.states import CbConfig, CbConfigs  # CbConfigs: the members, fast (core/states.py)

NAN = math.nan


@fast_init
@dataclass(frozen=True, slots=True)
class ActuatorDemand:
    """What the controllers want, in physical / logical terms."""

    rotor_torque_n_m: float = 0.0
    cb_thrust_left_n: float = 0.0
    cb_thrust_right_n: float = 0.0
    tilt: CbConfig | None = None  # None = hold
    cop: str | None = None  # "forward" | "aft" | None = hold


def _motor(value: float, cal: ActuatorCal) -> float:
    if not math.isfinite(value):
        return cal.kill if math.isfinite(cal.kill) else -1.0
    v = max(-1.0, min(1.0, value))
    if cal.reversed:
        v = -v
    out = cal.min + (v + 1.0) * 0.5 * (cal.max - cal.min)
    return max(cal.min, min(cal.max, out))


def _servo(value: float | None, cal: ActuatorCal) -> float:
    if value is None or not math.isfinite(value):
        return NAN
    return max(cal.min, min(cal.max, value))


def tilt_pair(cfg: ActuatorConfig, config: CbConfig) -> tuple[float, float]:
    if config == CbConfigs.Z_NEG_OPPOSITE:
        return cfg.z_neg_opposite
    if config == CbConfigs.Z_POS_OPPOSITE:
        return cfg.z_pos_opposite
    return cfg.forward


def cop_value(cfg: ActuatorConfig, where: str) -> float:
    return cfg.cop_aft if where == "aft" else cfg.cop_forward


def thrust_to_throttle(thrust_n: float, cfg: ActuatorConfig, params: VehicleParams) -> float:
    """Inverse of thrust = T_max·((throttle + 1)/2)^exponent; -1 = stopped."""
    frac = max(0.0, min(1.0, thrust_n / params.cb_max_thrust_n)) if math.isfinite(thrust_n) else 0.0
    return -1.0 + 2.0 * float(frac ** (1.0 / cfg.cb_thrust_exponent))


def yaw_to_thrusts(tau_u_n_m: float, config: CbConfig, params: VehicleParams) -> tuple[float, float]:
    """Counterbalance torque -> (left, right) thrust for a configuration: shared equally, never negative."""
    per = tau_u_n_m / (2.0 * params.cb_arm_m)
    if config == CbConfigs.Z_NEG_OPPOSITE:
        t = max(0.0, per)
    elif config == CbConfigs.Z_POS_OPPOSITE:
        t = max(0.0, -per)
    else:
        t = 0.0
    t = min(t, params.cb_max_thrust_n)
    return (t, t)


def allocate(demand: ActuatorDemand, cfg: ActuatorConfig, params: VehicleParams) -> ActuatorSetpoint:
    tilt = tilt_pair(cfg, demand.tilt) if demand.tilt is not None else (None, None)
    return ActuatorSetpoint(  # by position, in field order (keywords: ~0.1 us each)
        _motor(demand.rotor_torque_n_m / params.rotor_torque_limit_n_m, cfg.rotor_esc),  # rotor_esc
        _motor(thrust_to_throttle(demand.cb_thrust_left_n, cfg, params), cfg.cb_throttle_left),  # cb_throttle_left
        _motor(thrust_to_throttle(demand.cb_thrust_right_n, cfg, params), cfg.cb_throttle_right),  # cb_throttle_right
        _servo(tilt[0], cfg.cb_tilt_left),  # cb_tilt_left
        _servo(tilt[1], cfg.cb_tilt_right),  # cb_tilt_right
        _servo(cop_value(cfg, demand.cop) if demand.cop is not None else None, cfg.cop_rail),  # cop_rail
    )


def kill_setpoint(cfg: ActuatorConfig) -> ActuatorSetpoint:
    """Every set to its kill value (SPEC section 3: rotor 0, counterbalances -1, servos NaN = hold)."""
    return ActuatorSetpoint(
        rotor_esc=cfg.rotor_esc.kill,
        cb_throttle_left=cfg.cb_throttle_left.kill,
        cb_throttle_right=cfg.cb_throttle_right.kill,
        cb_tilt_left=cfg.cb_tilt_left.kill,
        cb_tilt_right=cfg.cb_tilt_right.kill,
        cop_rail=cfg.cop_rail.kill,
    )
