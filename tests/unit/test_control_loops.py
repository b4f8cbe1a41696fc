"""Rotor speed control and the cascaded yaw loop, each against a small exact model."""

from __future__ import annotations

import itertools
import math

import pytest

from spero_onboard.control.config import ControlConfig
from spero_onboard.control.gains import DEFAULT_YAW_CASCADED, PAPER_YAW_CASCADED
from spero_onboard.control.rotor import RotorController, RotorMode
from spero_onboard.control.yaw import YawController, cb_torque_limits, resolve_yaw_gains
from spero_onboard.core.params import PAPER

pytestmark = pytest.mark.unit

DT = 0.01
CFG = ControlConfig()


def _rotor_sim(mode: RotorMode, w0: float, seconds: float, angle0: float = 0.0) -> list[tuple[float, float, float]]:
    """(speed, angle, torque) per tick, for an ideal rotor I·dw/dt = tau - drag (no motor lag)."""
    rc = RotorController(CFG, PAPER)
    rc.reset(w0)
    w, a = w0, angle0
    out = []
    for _ in range(round(seconds / DT)):
        cmd = rc.step(mode, w, math.remainder(a, 2 * math.pi), DT)
        for _ in range(10):
            w += (cmd.torque_n_m - PAPER.rotor_drag_torque_n_m(w)) / PAPER.i_rotor_z_kg_m2 * DT / 10
            a += w * DT / 10
        out.append((w, a, cmd.torque_n_m))
    return out


def test_spin_up_reaches_and_holds_hover_at_the_profile_rate() -> None:
    trace = _rotor_sim(RotorMode.SPIN_UP, 0.0, 3.0)
    assert trace[99][0] == pytest.approx(40.0, abs=1.5)  # 1 s at 40 rad/s^2
    assert trace[-1][0] == pytest.approx(80.0, abs=0.5)  # then the PI hold


def test_braked_deceleration_stops_at_the_lock_angle_with_braking_torque_only() -> None:
    trace = _rotor_sim(RotorMode.DECEL_HOME, 80.0, 5.0, angle0=1.0)
    w_end, a_end, _ = trace[-1]
    assert abs(w_end) < 0.3
    assert abs(math.remainder(a_end, 2 * math.pi)) < 0.05
    # while faster than the homing speed the torque only brakes (never above the drag)
    for w, _, tau in trace:
        if w > CFG.homing_speed_rad_s:
            assert tau <= PAPER.rotor_drag_torque_n_m(w) + 1e-12
    # and the deceleration is the profile's 40 rad/s^2, above the drag's own
    assert trace[49][0] == pytest.approx(60.0, abs=2.0)


def test_planned_stop_lands_on_the_lock_angle_without_a_homing_revolution() -> None:
    """With the angle measured the braked deceleration is planned to end at the lock angle: from any
    start angle the rotor is stopped and homed within the profile's time (80 / 40 s) plus the final homing
    curve's (5 rad/s at 10 rad/s^2) and 0.15 s, instead of cruising up to a turn at the homing speed."""
    bound = CFG.hover_speed_rad_s / CFG.rotor_decel_rad_s2 + CFG.homing_speed_rad_s / CFG.homing_decel_rad_s2 + 0.15
    for angle0 in [k * 0.5 - 3.0 for k in range(13)]:
        trace = _rotor_sim(RotorMode.DECEL_HOME, 80.0, 4.0, angle0=angle0)
        homed = [
            k * DT for k, (w, a, _) in enumerate(trace) if abs(w) < 0.5 and abs(math.remainder(a, 2 * math.pi)) < 0.05
        ]
        assert homed, angle0
        assert homed[0] <= bound, (angle0, homed[0])
        w_end, a_end, _ = trace[-1]
        assert abs(w_end) < 0.3
        assert abs(math.remainder(a_end, 2 * math.pi)) < 0.05
        for w, _, tau in trace:
            if w > CFG.homing_speed_rad_s:
                assert tau <= PAPER.rotor_drag_torque_n_m(w) + 1e-12, (angle0, w, tau)


def test_ramp_down_never_drives_the_rotor_up() -> None:
    trace = _rotor_sim(RotorMode.RAMP_DOWN, 50.0, 2.0)
    speeds = [abs(w) for w, _, _ in trace]
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(speeds))
    assert speeds[-1] < 1.5


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_lock_never_drives_a_rotor_turning_at_or_above_the_homing_speed(sign: float) -> None:
    """LOCK's PD hold pushes towards the lock angle only below the homing speed; faster it may only brake.

    Found by the property test: at 5 rad/s with the lock angle half a turn ahead, the P term (0.04 N m/rad
    times up to pi) beat the damping (0.016 times 5) and the hold accelerated the rotor."""
    rc = RotorController(CFG, PAPER)
    for w_abs in (CFG.homing_speed_rad_s, 6.0, 7.5, 20.0):
        w = sign * w_abs
        for angle in [k * 0.25 - 4.0 for k in range(33)]:
            tau = rc.step(RotorMode.LOCK, w, angle, DT).torque_n_m
            drag = PAPER.rotor_drag_torque_n_m(w)
            assert (tau <= drag + 1e-12) if w > 0 else (tau >= drag - 1e-12), (w, angle, tau)
    # below the homing speed the hold still pushes towards the lock angle
    assert rc.step(RotorMode.LOCK, 0.0, -1.0, DT).torque_n_m > 0.0
    assert rc.step(RotorMode.LOCK, 0.0, 1.0, DT).torque_n_m < 0.0


def test_modulation_lowers_the_rotor_torque_for_a_positive_yaw_demand() -> None:
    rc = RotorController(CFG, PAPER)
    rc.reset(80.0)
    plain = rc.step(RotorMode.MODULATE, 80.0, None, DT, 0.0).torque_n_m
    pushed = rc.step(RotorMode.MODULATE, 80.0, None, DT, 0.05).torque_n_m
    assert pushed == pytest.approx(plain - 0.05)
    capped = rc.step(RotorMode.MODULATE, 80.0, None, DT, 5.0).torque_n_m
    assert capped == pytest.approx(plain - CFG.yaw_modulation_max_n_m)


def _yaw_sim(
    ctrl: YawController, lo: float, hi: float, *, disturbance: float, ff: float, seconds: float
) -> list[tuple[float, float]]:
    """Body 1/(I s^2) with a constant disturbance torque, the counterbalances already at their
    steady thrust (the feedforward, when on); returns (yaw, torque) per tick."""
    yaw, rate = 0.0, 0.0
    tau_act = min(hi, max(lo, ff)) if ctrl.cfg.yaw_feedforward else 0.0
    out = []
    for _ in range(round(seconds / DT)):
        cmd = ctrl.step(yaw, rate, 0.0, dt_s=DT, lo_n_m=lo, hi_n_m=hi, feedforward_n_m=ff)
        for _ in range(10):  # first-order counterbalance lag
            tau_act += (cmd.torque_n_m - tau_act) * (DT / 10) / PAPER.motor_time_constant_s
            rate += (tau_act + disturbance) / PAPER.i_body_z_kg_m2 * DT / 10
            yaw += rate * DT / 10
        out.append((yaw, cmd.torque_n_m))
    return out


def test_one_sided_saturation_per_configuration() -> None:
    full = 2 * PAPER.cb_max_thrust_n * PAPER.cb_arm_m
    assert cb_torque_limits("-z opposite", PAPER) == (0.0, full)
    assert cb_torque_limits("+z opposite", PAPER) == (-full, 0.0)
    assert cb_torque_limits("forward", PAPER) == (0.0, 0.0)
    ctrl = YawController(DEFAULT_YAW_CASCADED, CFG)
    lo, hi = cb_torque_limits("-z opposite", PAPER)
    trace = _yaw_sim(ctrl, lo, hi, disturbance=+0.02, ff=0.0, seconds=1.0)  # needs negative torque
    assert all(t >= 0.0 for _, t in trace)


def test_feedforward_cancels_a_known_disturbance() -> None:
    lo, hi = cb_torque_limits("-z opposite", PAPER)
    with_ff = _yaw_sim(YawController(DEFAULT_YAW_CASCADED, CFG), lo, hi, disturbance=-0.075, ff=0.075, seconds=2.0)
    no_ff = YawController(DEFAULT_YAW_CASCADED, ControlConfig(yaw_feedforward=False))
    without = _yaw_sim(no_ff, lo, hi, disturbance=-0.075, ff=0.075, seconds=2.0)
    peak_ff = max(abs(y) for y, _ in with_ff)
    peak_no = max(abs(y) for y, _ in without)
    assert peak_ff < 1e-6
    assert peak_no > 10 * max(peak_ff, 1e-4)
    assert abs(without[-1][0]) < 0.01  # the integrators still take it out


def test_anti_windup_integrators_do_not_grow_while_saturated() -> None:
    ctrl = YawController(DEFAULT_YAW_CASCADED, CFG)
    lo, hi = cb_torque_limits("+z opposite", PAPER)
    _yaw_sim(ctrl, lo, hi, disturbance=-0.05, ff=0.0, seconds=2.0)  # needs positive torque: saturated at 0
    assert ctrl.i_inner <= 1e-12
    assert ctrl.i_outer <= 1e-12


def test_the_yaw_target_follows_the_vehicle_while_the_stick_turns_it_and_locks_where_it_stops() -> None:
    """PX4's StickYaw (SPEC section 5): the stick's rate through MPC_MAN_Y_TAU's filter is fed forward; while
    it is above FLT_EPSILON the heading is free (target = measured yaw, no angle error, the outer integrator
    still); once it has decayed the target locks to the measured yaw of that step and is held."""
    tau = CFG.yaw_stick_tau_s
    ctrl = YawController(DEFAULT_YAW_CASCADED, CFG)
    lo, hi = cb_torque_limits("-z opposite", PAPER)
    kw = {"dt_s": DT, "lo_n_m": lo, "hi_n_m": hi, "feedforward_n_m": 0.0}
    yaw, filt = 0.0, 0.0
    for _ in range(100):  # 1 s at 0.5 rad/s of stick, the vehicle following it
        cmd = ctrl.step(yaw, 0.5, 0.5, **kw)
        filt += DT / (tau + DT) * (0.5 - filt)
        assert cmd.target_rad == yaw
        assert cmd.error_rad == 0.0
        assert cmd.rate_sp_rad_s == pytest.approx(filt, abs=1e-12)  # the filtered stick, fed forward
        yaw += 0.5 * DT
    assert ctrl.i_outer == 0.0
    # released: the filtered rate decays; the heading stays free until it is below FLT_EPSILON
    locked_at = None
    for k in range(300):
        cmd = ctrl.step(yaw, 0.0, 0.0, **kw)
        filt += DT / (tau + DT) * (0.0 - filt)
        if locked_at is None and abs(filt) <= 1.1920929e-07:
            locked_at = (k, yaw)
        if locked_at is None:
            assert cmd.target_rad == yaw
        else:
            assert cmd.target_rad == locked_at[1]  # held where it locked
        yaw += 0.001  # the vehicle creeps on: once locked, that is an error
    assert locked_at is not None
    # about 1.1 s after the release at PX4's 0.08 s: ln(0.5 / FLT_EPSILON) time constants of the filter
    assert locked_at[0] * DT == pytest.approx(
        math.log(0.5 / 1.1920929e-07) * -DT / math.log(1 - DT / (tau + DT)), abs=0.02
    )
    assert cmd.error_rad == pytest.approx(locked_at[1] - (yaw - 0.001), abs=1e-12)


def test_gains_resolve_from_preset_or_explicit() -> None:
    assert resolve_yaw_gains(ControlConfig()) == DEFAULT_YAW_CASCADED
    assert resolve_yaw_gains(ControlConfig(yaw_gains="paper")) == PAPER_YAW_CASCADED
    g = resolve_yaw_gains(ControlConfig(yaw_gains_explicit=(1.0, 0.5, 0.2, 0.1, 0.001)))
    assert g.as_flat() == (1.0, 0.5, 0.2, 0.1, 0.001)
