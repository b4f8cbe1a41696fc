"""The optional lift-loss feedforward: offboard only through the transitions, -ΔL/m against the lift at the
transition's start, hand-back to position mode after."""

from __future__ import annotations

import pytest

from spero_onboard.app.lift_ff import (
    PX4_CUSTOM_MAIN_MODE_OFFBOARD,
    PX4_CUSTOM_MAIN_MODE_POSCTL,
    LiftFeedforward,
)
from spero_onboard.core.params import PAPER
from spero_onboard.core.states import FlightState as S

pytestmark = pytest.mark.unit
MS = 1_000_000
POS = (1.0, 2.0, -1.5)


def test_nothing_outside_the_transitions() -> None:
    ff = LiftFeedforward(PAPER, 80.0)
    for state in (S.VTOL, S.FORWARD_FLIGHT, S.ARMED):
        act = ff.update(state, 80.0, POS, 0.3, fc2_offboard=False, now_ns=0)
        assert act.setpoint is None
        assert act.mode is None


def test_forward_transition_pushes_up_by_the_lift_lost() -> None:
    ff = LiftFeedforward(PAPER, 80.0)
    first = ff.update(S.DECELERATION_PREPARATION, 80.0, POS, 0.3, fc2_offboard=False, now_ns=0)
    assert first.setpoint is not None
    assert first.setpoint.pos_ned_m == POS  # hold where the transition began
    assert first.setpoint.yaw_rad == 0.3
    assert first.setpoint.acc_ned_m_s2 == (0.0, 0.0, 0.0)  # nothing lost yet
    # the stream runs: now offboard is asked for
    second = ff.update(S.DECELERATION_PREPARATION, 80.0, (9.0, 9.0, 9.0), 1.0, fc2_offboard=False, now_ns=10 * MS)
    assert second.mode == PX4_CUSTOM_MAIN_MODE_OFFBOARD
    # half-way through the deceleration: -(L(80) - L(40)) / m, upwards (negative down)
    act = ff.update(S.ROTOR_DECELERATION, 40.0, (9.0, 9.0, 9.0), 1.0, fc2_offboard=True, now_ns=100 * MS)
    assert act.setpoint is not None
    assert act.setpoint.pos_ned_m == POS  # still the hold captured at the start
    lost = PAPER.rotor_lift_n(80.0) - PAPER.rotor_lift_n(40.0)
    assert act.setpoint.acc_ned_m_s2[2] == pytest.approx(-lost / PAPER.mass_kg)
    assert act.mode is None  # already offboard


def test_backward_transition_pushes_down_as_the_lift_returns() -> None:
    ff = LiftFeedforward(PAPER, 80.0)
    ff.update(S.VTOL_INITIATION, 0.0, POS, 0.0, fc2_offboard=False, now_ns=0)
    act = ff.update(S.ROTOR_ACCELERATION, 80.0, POS, 0.0, fc2_offboard=True, now_ns=100 * MS)
    assert act.setpoint is not None
    assert act.setpoint.acc_ned_m_s2[2] == pytest.approx(PAPER.rotor_lift_n(80.0) / PAPER.mass_kg)


def test_hand_back_to_position_mode_after_the_transition() -> None:
    ff = LiftFeedforward(PAPER, 80.0)
    ff.update(S.ROTOR_ACCELERATION, 60.0, POS, 0.0, fc2_offboard=True, now_ns=0)
    back = ff.update(S.VTOL, 80.0, POS, 0.0, fc2_offboard=True, now_ns=10 * MS)
    assert back.mode == PX4_CUSTOM_MAIN_MODE_POSCTL
    assert back.setpoint is None
    # retried only every 0.5 s while FC2 still says offboard, and not at all once it is back
    assert ff.update(S.VTOL, 80.0, POS, 0.0, fc2_offboard=True, now_ns=20 * MS).mode is None
    assert ff.update(S.VTOL, 80.0, POS, 0.0, fc2_offboard=True, now_ns=600 * MS).mode == PX4_CUSTOM_MAIN_MODE_POSCTL
    assert ff.update(S.VTOL, 80.0, POS, 0.0, fc2_offboard=False, now_ns=2000 * MS).mode is None


def test_setpoints_stream_at_the_configured_rate() -> None:
    ff = LiftFeedforward(PAPER, 80.0, rate_hz=20.0)
    sent = [
        ff.update(S.ROTOR_DECELERATION, 50.0, POS, 0.0, fc2_offboard=True, now_ns=k * 10 * MS).setpoint is not None
        for k in range(100)
    ]
    assert sum(sent) == 20  # 1 s at 100 Hz ticks -> 20 setpoints


def test_a_mocap_jump_moves_the_hold_with_the_frame() -> None:
    """The relay accepted a re-definition of the body (FC2's EKF resets to it): the hold moves by the jump, so
    FC2 holds the same place in the room; without a hold (outside the transitions) nothing happens."""
    ff = LiftFeedforward(PAPER, 80.0)
    ff.shift_hold((0.5, 0.0, 0.0))
    assert ff.hold_ned_m is None
    ff.update(S.DECELERATION_PREPARATION, 80.0, POS, 0.3, fc2_offboard=True, now_ns=0)
    ff.shift_hold((0.5, -0.25, 0.0))
    act = ff.update(S.ROTOR_DECELERATION, 80.0, POS, 0.3, fc2_offboard=True, now_ns=100 * MS)
    assert act.setpoint is not None
    assert act.setpoint.pos_ned_m == pytest.approx((1.5, 1.75, -1.5))
