"""Allocation to FC1's six actuator sets: calibration, clamping, NaN only for held servos, kill values,
one-sided counterbalance thrust, and the config checks."""

from __future__ import annotations

import math

import pytest

from spero_onboard.allocation.allocate import ActuatorDemand, allocate, kill_setpoint, yaw_to_thrusts
from spero_onboard.allocation.config import ActuatorConfig, CbThrottleCal, RotorEscCal, ServoCal
from spero_onboard.core.params import PAPER
from spero_onboard.core.states import CbConfig
from spero_onboard.modes.geometry import GeometryEstimate

pytestmark = pytest.mark.unit


def test_kill_values_follow_spec_section_3() -> None:
    k = kill_setpoint(ActuatorConfig())
    assert (k.rotor_esc, k.cb_throttle_left, k.cb_throttle_right) == (0.0, -1.0, -1.0)
    assert all(math.isnan(v) for v in (k.cb_tilt_left, k.cb_tilt_right, k.cop_rail))


def test_configurations_map_to_the_calibrated_pairs_and_hold_is_nan() -> None:
    cfg = ActuatorConfig()
    for config, pair in (
        (CbConfig.Z_NEG_OPPOSITE, (1.0, 1.0)),
        (CbConfig.Z_POS_OPPOSITE, (-1.0, -1.0)),
        (CbConfig.FORWARD, (0.0, 0.0)),
    ):
        sp = allocate(ActuatorDemand(tilt=config, cop="aft"), cfg, PAPER)
        assert (sp.cb_tilt_left, sp.cb_tilt_right) == pair
        assert sp.cop_rail == 1.0
    held = allocate(ActuatorDemand(), cfg, PAPER)
    assert math.isnan(held.cb_tilt_left)
    assert math.isnan(held.cop_rail)
    assert not math.isnan(held.rotor_esc)


def test_calibration_reverses_limits_and_clamps() -> None:
    cfg = ActuatorConfig(
        rotor_esc=RotorEscCal(min=-0.8, max=0.8, reversed=True),
        cb_throttle_left=CbThrottleCal(max=0.5),
        cb_tilt_left=ServoCal(min=-0.5, max=0.9),
        z_neg_opposite=(1.0, 0.95),
    )
    sp = allocate(
        ActuatorDemand(rotor_torque_n_m=10.0, cb_thrust_left_n=100.0, tilt=CbConfig.Z_NEG_OPPOSITE), cfg, PAPER
    )
    assert sp.rotor_esc == pytest.approx(-0.8)  # full drive, reversed, limited
    assert sp.cb_throttle_left == pytest.approx(0.5)
    assert sp.cb_tilt_left == pytest.approx(0.9)
    assert sp.cb_tilt_right == pytest.approx(0.95)
    bad = allocate(ActuatorDemand(rotor_torque_n_m=math.nan, cb_thrust_left_n=math.inf), cfg, PAPER)
    assert bad.rotor_esc == 0.0  # a non-finite demand becomes the motor's kill value, never NaN
    assert -1.0 <= bad.cb_throttle_left <= 1.0


def test_thrust_is_one_sided_per_configuration() -> None:
    assert yaw_to_thrusts(0.6, CbConfig.Z_NEG_OPPOSITE, PAPER) == pytest.approx((1.0, 1.0))
    assert yaw_to_thrusts(-0.6, CbConfig.Z_NEG_OPPOSITE, PAPER) == (0.0, 0.0)
    assert yaw_to_thrusts(-0.6, CbConfig.Z_POS_OPPOSITE, PAPER) == pytest.approx((1.0, 1.0))
    assert yaw_to_thrusts(0.6, CbConfig.Z_POS_OPPOSITE, PAPER) == (0.0, 0.0)
    assert yaw_to_thrusts(0.6, CbConfig.FORWARD, PAPER) == (0.0, 0.0)


def test_config_validation_names_the_key() -> None:
    problems = ActuatorConfig(rotor_esc=RotorEscCal(kill=math.nan), z_pos_opposite=(2.0, -1.0), cop_aft=1.5).validate()
    text = "\n".join(problems)
    assert "actuators.rotor_esc.kill" in text
    assert "actuators.z_pos_opposite" in text
    assert "actuators.cop_aft" in text
    assert ActuatorConfig().validate() == []


def test_servo_model_takes_the_slew_time_and_starts_at_the_worst_case() -> None:
    g = GeometryEstimate()
    steps = 0
    while not g.tilt_at((1.0, 1.0), 0.02):
        g = g.step(1.0, 1.0, math.nan, dt_s=0.01, tilt_slew_per_s=2.0 / 0.3, rail_slew_per_s=4.0)
        steps += 1
    assert steps == 30  # unknown start = the far end: the full 0.3 s
    assert math.isnan(g.rail)  # held (never commanded): still unknown


def test_partial_toml_sub_tables_keep_each_kind_of_default() -> None:
    import tomllib

    from spero_onboard.config.loader import parse_into
    from spero_onboard.modes.config import ModesConfig

    doc = tomllib.loads(
        "[actuators.rotor_esc]\nmax = 0.9\n[actuators.cop_rail]\nreversed = true\n"
        "[modes.rotor_spin_up]\ntimeout_s = 7.0\n"
    )
    problems: list[str] = []
    act = parse_into(ActuatorConfig, doc["actuators"], "actuators", problems)
    modes = parse_into(ModesConfig, doc["modes"], "modes", problems)
    assert problems == []
    assert act is not None
    assert modes is not None
    assert act.rotor_esc.kill == 0.0
    assert math.isnan(act.cop_rail.kill)
    assert modes.rotor_spin_up.timeout_s == 7.0
    assert modes.rotor_spin_up.progress_window_s == ModesConfig().rotor_spin_up.progress_window_s
