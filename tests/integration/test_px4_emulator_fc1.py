"""Emulated FC1: DO_SET_ACTUATOR as PX4 applies it, outputs only while armed, PWM mapping, kill switch,
RAW_RPM at the rate SET_MESSAGE_INTERVAL asks, battery sag."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from sim.px4.fc1 import Fc1Board
from sim.px4.quad_plant import static_truth
from tests.integration.test_px4_emulator_support import RC_IDLE, Rig, fc1_rig, store

pytestmark = pytest.mark.integration

ARM, SET_ACTUATOR, SET_INTERVAL = 400, 187, 511
ACCEPTED, DENIED = 0, 2
NAN = math.nan


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = fc1_rig()
    r.navigate()
    yield r
    r.close()


def _disarmed_pwm(b: Fc1Board) -> tuple[int, ...]:
    return tuple(int(b.params.get(f"PWM_MAIN_DIS{i}", -1)) for i in range(1, 7))


def _arm(rig: Rig, value: float = 1.0, force: float = 0.0) -> None:
    rig.gcs.command(ARM, value, force)
    rig.tick()


def _set(rig: Rig, *values: float, group: float = 0.0) -> None:
    v = [*values, NAN, NAN, NAN, NAN, NAN, NAN][:6]
    rig.gcs.command(SET_ACTUATOR, *v, group)
    rig.tick()


def test_values_latch_nan_keeps_and_ack_accepted(rig: Rig) -> None:
    _arm(rig)
    _set(rig, 0.5, -0.2, 0.3, 0.1, -0.1, 1.0)
    _set(rig, NAN, 0.4)  # only set 2 changes
    rig.tick(500)  # 5 s: no timeout
    assert rig.gcs.acks(SET_ACTUATOR) == [ACCEPTED, ACCEPTED]
    b: Fc1Board = rig.board  # type: ignore[assignment]
    assert b.actuator_values == pytest.approx([0.5, 0.4, 0.3, 0.1, -0.1, 1.0])
    out = b.outputs()
    assert out.rotor_esc == pytest.approx(0.5)
    assert out.cb_throttle_left == pytest.approx(0.4)
    assert out.cop_rail == pytest.approx(1.0)


def test_linear_pwm_mapping_and_clamp(rig: Rig) -> None:
    _arm(rig)
    _set(rig, -1.0, 0.0, 1.0, 0.5, 3.0, -7.0)
    b: Fc1Board = rig.board  # type: ignore[assignment]
    assert b.pwm_outputs == (1000, 1500, 2000, 1750, 2000, 1000)  # out-of-range values are clamped (PX4)
    assert rig.gcs.acks(SET_ACTUATOR) == [ACCEPTED]


def test_pwm_limits_come_from_the_params_file() -> None:
    r = Rig(Fc1Board(port=0, params=store("fc1", PWM_MAIN_MIN2=1100, PWM_MAIN_MAX2=1900)))
    try:
        r.navigate()
        _arm(r)
        _set(r, NAN, 0.0)
        b: Fc1Board = r.board  # type: ignore[assignment]
        assert b.pwm_outputs[1] == 1500
        _set(r, NAN, -1.0)
        assert b.pwm_outputs[1] == 1100
    finally:
        r.close()


def test_other_set_group_denied(rig: Rig) -> None:
    _arm(rig)
    _set(rig, 0.5, group=1.0)
    assert rig.gcs.acks(SET_ACTUATOR) == [DENIED]
    b: Fc1Board = rig.board  # type: ignore[assignment]
    assert all(math.isnan(v) for v in b.actuator_values)


def test_outputs_only_while_armed_and_values_survive_disarm_rearm(rig: Rig) -> None:
    b: Fc1Board = rig.board  # type: ignore[assignment]
    _set(rig, 0.8, 0.6, 0.6, 0.2, 0.2, 0.9)  # disarmed: latched, not output
    assert rig.gcs.acks(SET_ACTUATOR) == [ACCEPTED]
    disarmed = b.outputs()
    assert (disarmed.rotor_esc, disarmed.cb_throttle_left, disarmed.cb_throttle_right) == (0.0, -1.0, -1.0)
    assert b.pwm_outputs == _disarmed_pwm(b)
    _arm(rig)
    assert b.outputs().rotor_esc == pytest.approx(0.8)
    assert b.outputs().cop_rail == pytest.approx(0.9)
    _arm(rig, 0.0)
    assert not b.armed
    assert b.outputs().rotor_esc == 0.0
    assert b.actuator_values[0] == pytest.approx(0.8)  # kept across disarm
    _arm(rig)
    assert b.outputs().rotor_esc == pytest.approx(0.8)  # and back on re-arm, no new command needed


def test_never_set_output_sits_at_disarmed_value_while_armed(rig: Rig) -> None:
    b: Fc1Board = rig.board  # type: ignore[assignment]
    _arm(rig)
    _set(rig, 0.3)
    assert b.pwm_outputs[1:] == _disarmed_pwm(b)[1:]
    assert b.pwm_outputs[0] == 1650
    assert b.outputs().cb_throttle_left == -1.0


def test_servos_without_disarmed_pulse_hold_position() -> None:
    r = Rig(Fc1Board(port=0, params=store("fc1", PWM_MAIN_DIS4=0, PWM_MAIN_DIS5=1500, PWM_MAIN_DIS6=0)))
    try:
        r.navigate()
        _arm(r)
        _set(r, NAN, NAN, NAN, 0.6, NAN, 0.7)
        _arm(r, 0.0)
        b: Fc1Board = r.board  # type: ignore[assignment]
        assert b.pwm_outputs[3] == 0
        assert b.outputs().cb_tilt_left == pytest.approx(0.6)  # held
        assert b.outputs().cop_rail == pytest.approx(0.7)
        assert b.outputs().cb_tilt_right == pytest.approx(0.0)  # centred by its 1500 us disarmed pulse
    finally:
        r.close()


def test_kill_switch_cuts_outputs_immediately_without_daemon(rig: Rig) -> None:
    b: Fc1Board = rig.board  # type: ignore[assignment]
    rig.board.set_rc(RC_IDLE)
    _arm(rig)
    _set(rig, 1.0, 1.0, 1.0, 0.5, 0.5, 1.0)
    assert b.pwm_outputs[0] == 2000
    rc = list(RC_IDLE)
    rc[4] = 1900  # > 1750 us: engaged
    b.set_rc(rc)
    assert b.pwm_outputs[:3] == (1500, 1000, 1000)  # no tick needed: immediate
    assert b.outputs().cb_throttle_right == -1.0
    rc[4] = 1700  # below the threshold: not engaged
    b.set_rc(rc)
    assert b.pwm_outputs[0] == 2000


def test_reboot_clears_latched_values(rig: Rig) -> None:
    b: Fc1Board = rig.board  # type: ignore[assignment]
    _set(rig, 0.5, 0.5)
    b.reboot(rig.t, 0.1)
    rig.tick(20)
    assert all(math.isnan(v) for v in b.actuator_values)


def _rpm_msgs(rig: Rig) -> list[tuple[int, float]]:
    return [(m.index, m.frequency) for m in rig.gcs.of("RAW_RPM")]


def test_raw_rpm_off_until_asked_then_at_the_asked_rate() -> None:
    truth = static_truth(0.0, rotor_speed_rad_s=80.0, cb_speeds_rad_s=(300.0, 310.0))
    r = Rig(Fc1Board(port=0, params=store("fc1")), truth=truth)
    try:
        r.tick(100)
        assert _rpm_msgs(r) == []
        r.gcs.command(SET_INTERVAL, 339, 20_000)  # 50 Hz
        r.tick(100)
        assert r.gcs.acks(SET_INTERVAL) == [ACCEPTED]
        got = _rpm_msgs(r)
        assert len(got) == 150  # 50 Hz x 3 indices
        assert [i for i, _ in got[:3]] == [0, 1, 2]
        assert got[0][1] == pytest.approx(80.0 * 60 / (2 * math.pi), rel=1e-6)
        assert got[1][1] == pytest.approx(300.0 * 60 / (2 * math.pi), rel=1e-6)
        r.gcs.command(SET_INTERVAL, 339, 0)  # default rate: PX4 onboard mode streams RAW_RPM at 5 Hz
        r.tick(100)
        assert len(_rpm_msgs(r)) - len(got) == 15
        n = len(_rpm_msgs(r))
        r.gcs.command(SET_INTERVAL, 339, -1)
        r.tick(100)
        assert len(_rpm_msgs(r)) == n
        r.gcs.command(SET_INTERVAL, 339, 100_000)
        r.board.reboot(r.t, 0.1)  # intervals do not survive a reboot
        r.tick(100)
        assert len(_rpm_msgs(r)) == n
    finally:
        r.close()


def test_battery_voltage_sags_slowly(rig: Rig) -> None:
    rig.tick(200)
    v0 = rig.gcs.of("SYS_STATUS")[-1].voltage_battery
    bat0 = rig.gcs.of("BATTERY_STATUS")[-1].voltages[0]
    rig.tick(6000)
    v1 = rig.gcs.of("SYS_STATUS")[-1].voltage_battery
    assert 20000 < v1 < v0 < 25300
    assert rig.gcs.of("BATTERY_STATUS")[-1].voltages[0] < bat0
