"""Emulated FC2: arming needs landed, land detector and EXTENDED_SYS_STATE, VTOL transitions, offboard,
RC_CHANNELS, kill switch, failsafe descend on position loss."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import pytest

from sim.px4.fc2 import Fc2Board
from spero_onboard.core.states import VtolMode
from tests.integration.test_px4_emulator_support import RC_IDLE, Kinematic, Rig, fc2_rig, mavlink

pytestmark = pytest.mark.integration

ARM, VTOL, SET_MODE = 400, 3000, 176
ACCEPTED, TEMP_REJECTED, DENIED = 0, 1, 2
ON_GROUND, IN_AIR = 1, 2


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = fc2_rig()
    r.board.set_rc(RC_IDLE)
    r.navigate()
    yield r
    r.close()


def _board(rig: Rig) -> Fc2Board:
    assert isinstance(rig.board, Fc2Board)
    return rig.board


def _fly(rig: Rig) -> Fc2Board:
    """Armed and in the air at z = -3 m, still (the land detector says IN_AIR). The truth is ``Kinematic``
    (``rig.truth_fn``) and the vision follows it: the test moves the vehicle by setting its velocity."""
    b = _board(rig)
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert b.armed
    k = Kinematic((0.0, 0.0, -1.0))  # where the rig's vision has been
    rig.truth_fn = k
    rig.vision_follows_truth = True
    rc = list(RC_IDLE)
    rc[2] = 1900  # throttle up: take off
    b.set_rc(rc)
    k.vel = (0.0, 0.0, -2.0)  # climbs 2 m in 1 s
    rig.tick(100)
    k.vel = (0.0, 0.0, 0.0)
    rc[2] = 1500
    b.set_rc(rc)
    rig.tick(50)
    assert b.landed_state == IN_AIR
    return b


def _kin(rig: Rig) -> Kinematic:
    assert isinstance(rig.truth_fn, Kinematic)
    return rig.truth_fn


def _move(rig: Rig, speed_m_s: float, *, accel_m_s2: float = 5.0, until: Callable[[], bool] | None = None) -> None:
    """Level, flying north (the body's x axis) through still air: from its speed to ``speed_m_s`` at
    ``accel_m_s2`` (ticking; stops early once ``until()`` holds), then at that speed."""
    k = _kin(rig)
    while abs(k.vel[0] - speed_m_s) > 1e-9 and not (until is not None and until()):
        step = accel_m_s2 * 0.01
        v = speed_m_s if abs(speed_m_s - k.vel[0]) <= step else k.vel[0] + math.copysign(step, speed_m_s - k.vel[0])
        k.vel = (v, 0.0, 0.0)
        k.airspeed_m_s = v
        rig.tick()


def test_disarmed_is_landed_whatever_the_vehicle_does(rig: Rig) -> None:
    """PX4's land detector: "When not armed, consider to be landed" (it cannot know better)."""
    k = Kinematic((0.0, 0.0, -1.0))
    rig.truth_fn = k
    rig.vision_follows_truth = True
    k.vel = (0.0, 0.0, -2.0)
    rig.tick(50)
    assert _board(rig).landed_state == ON_GROUND
    assert rig.gcs.of("EXTENDED_SYS_STATE")[-1].landed_state == ON_GROUND


def test_extended_sys_state_at_5hz_with_landed_and_vtol_state(rig: Rig) -> None:
    n0 = len(rig.gcs.of("EXTENDED_SYS_STATE"))
    rig.tick(100)
    ess = rig.gcs.of("EXTENDED_SYS_STATE")
    assert len(ess) - n0 == 5
    assert ess[-1].landed_state == ON_GROUND
    assert ess[-1].vtol_state == int(VtolMode.MC)
    _fly(rig)
    assert rig.gcs.of("EXTENDED_SYS_STATE")[-1].landed_state == IN_AIR


def test_takeoff_from_position_mode_when_throttle_goes_up(rig: Rig) -> None:
    b = _board(rig)
    rig.gcs.command(ARM, 1)
    rig.tick(50)
    assert b.landed_state == ON_GROUND
    assert b.outputs().quad_throttle == (0.05, 0.05, 0.05, 0.05)  # idle on the ground
    rc = list(RC_IDLE)
    rc[2] = 1900
    b.set_rc(rc)
    rig.tick()
    assert b.landed_state == 3  # TAKEOFF
    assert min(b.outputs().quad_throttle) > 0.5


def test_vtol_transition_to_fw_on_the_ground_switches_at_once_as_px4(rig: Rig) -> None:
    # PX4: DO_VTOL_TRANSITION is accepted while disarmed on the ground and can_transition_on_ground() completes it
    rig.gcs.command(VTOL, 4)
    rig.tick()
    assert rig.gcs.acks(VTOL) == [ACCEPTED]
    b = _board(rig)
    assert b.vtol_state == VtolMode.FW
    rig.tick(30)
    assert b.vtol_state == VtolMode.FW  # stays FW while disarmed: PX4 does not reset it
    assert rig.gcs.of("EXTENDED_SYS_STATE")[-1].vtol_state == int(VtolMode.FW)
    rig.gcs.command(VTOL, 3)
    rig.tick()
    assert b.vtol_state == VtolMode.MC  # and straight back on the ground


def _to_fw(rig: Rig, b: Fc2Board) -> None:
    rig.gcs.command(VTOL, 4)
    _move(rig, b.params.get("VT_ARSP_TRANS", 10.0) + 0.5)
    rig.tick(int(b.params.get("VT_TRANS_MIN_TM", 2.0) * 100) + 5)
    assert b.vtol_state == VtolMode.FW


def test_vtol_transition_waits_for_airspeed_then_quads_stop(rig: Rig) -> None:
    b = _fly(rig)
    rig.gcs.command(VTOL, 4)
    rig.tick(300)
    assert rig.gcs.acks(VTOL) == [ACCEPTED]  # "requested"
    assert b.vtol_state == VtolMode.TRANSITION_TO_FW  # no airspeed yet
    assert rig.gcs.of("EXTENDED_SYS_STATE")[-1].vtol_state == int(VtolMode.TRANSITION_TO_FW)
    assert max(b.outputs().quad_throttle) > 0.3  # quads still carry it
    carry = sum(b.outputs().quad_throttle)
    _move(rig, b.params.get("VT_ARSP_TRANS", 10.0) + 0.5)  # accelerates for 4 s
    assert b.vtol_state == VtolMode.FW
    assert b.outputs().quad_throttle == (0.0, 0.0, 0.0, 0.0)  # stock PX4 stops the lift motors in FW
    rig.gcs.command(VTOL, 3)
    rig.tick()
    assert b.vtol_state == VtolMode.TRANSITION_TO_MC
    # PX4 ramps the MC share (thrust included) in from 0 over VT_B_TRANS_RAMP: no step to hover thrust
    ramp_s = b.params.get("VT_B_TRANS_RAMP", 3.0)
    rig.tick(int(ramp_s * 10))  # a tenth of the ramp
    assert 0.0 < sum(b.outputs().quad_throttle) < 0.2 * carry
    rig.tick(int(ramp_s * 100))
    assert max(b.outputs().quad_throttle) > 0.3
    assert b.vtol_state == VtolMode.TRANSITION_TO_MC  # still faster than MPC_XY_CRUISE
    cruise = b.params.get("MPC_XY_CRUISE", 5.0)
    _move(rig, cruise - 1.0, until=lambda: b.vtol_state == VtolMode.MC)
    assert b.vtol_state == VtolMode.MC
    assert _kin(rig).vel[0] == pytest.approx(cruise, abs=0.3)  # over as the estimate passes MPC_XY_CRUISE


def test_the_setpoint_of_a_mode_entered_is_reported_from_the_tick_it_is_entered(rig: Rig) -> None:
    """The sim's report compares the true altitude with FC2's setpoint: at the tick a transition ends, the
    setpoint must be the new mode's (FW: the altitude there; MC: hold here), not the transition's."""
    b = _fly(rig)
    rig.gcs.command(VTOL, 4)
    rig.tick()
    assert b.vtol_state == VtolMode.TRANSITION_TO_FW
    _move(rig, b.params.get("VT_ARSP_TRANS", 10.0) + 0.5, until=lambda: b.vtol_state != VtolMode.TRANSITION_TO_FW)
    assert b.vtol_state == VtolMode.FW
    assert b.setpoint.mode == "fw"
    assert b.setpoint.pos_ned_m[2] == pytest.approx(b.ekf.pos_ned_m[2])
    rig.gcs.command(VTOL, 3)
    rig.tick()
    assert b.vtol_state == VtolMode.TRANSITION_TO_MC
    _move(rig, b.params.get("MPC_XY_CRUISE", 5.0) - 1.0, until=lambda: b.vtol_state != VtolMode.TRANSITION_TO_MC)
    assert b.vtol_state == VtolMode.MC
    assert b.setpoint.mode == "position"
    assert b.setpoint.pos_ned_m == pytest.approx(b.ekf.pos_ned_m)


@pytest.fixture
def ramp_rig() -> Iterator[Rig]:
    """FC2 with a 2 s back-transition ramp, no deceleration pitch (it would add torques) and a 6 s limit."""
    r = fc2_rig(VT_B_TRANS_RAMP=2.0, VT_B_DEC_I=0.0, VT_B_TRANS_DUR=6.0)
    r.board.set_rc(RC_IDLE)
    r.navigate()
    yield r
    r.close()


def test_back_transition_ramps_the_mc_thrust_in_linearly_then_ends_on_time(ramp_rig: Rig) -> None:
    rig = ramp_rig
    b = _fly(rig)
    _to_fw(rig, b)
    rig.gcs.command(VTOL, 3)
    thrust: list[float] = []
    for _ in range(6):
        rig.tick(50)
        assert b.vtol_state == VtolMode.TRANSITION_TO_MC  # faster than MPC_XY_CRUISE: runs on
        thrust.append(sum(b.outputs().quad_throttle))
    full = thrust[-1]
    assert full > 1.5  # about hover thrust once the ramp is over
    assert thrust[0] / full == pytest.approx(0.25, abs=0.03)  # 0.5 s of 2 s
    assert thrust[1] / full == pytest.approx(0.5, abs=0.03)
    assert thrust[2] / full == pytest.approx(0.75, abs=0.03)
    assert thrust[4] / full == pytest.approx(1.0, abs=0.02)
    assert b.outputs().fw_elevator == 0.0  # the FW share is gone with the ramp
    rig.tick(310)  # VT_B_TRANS_DUR = 6 s: over even at this speed
    assert b.vtol_state == VtolMode.MC
    assert any("Transition to multicopter complete" in t for t in rig.gcs.texts())


def test_transitions_control_vertical_velocity_only_and_report_the_start_altitude(rig: Rig) -> None:
    """PX4's FlightTaskTransition has no altitude setpoint: an altitude offset at zero vertical speed changes
    nothing in a transition, while position mode corrects it. The reported setpoint is the start altitude."""
    b = _fly(rig)
    rig.gcs.command(VTOL, 4)  # no airspeed: stays in TRANSITION_TO_FW
    rig.tick(100)
    assert b.setpoint.mode == "transition"
    z0 = b.setpoint.pos_ned_m[2]
    assert z0 == pytest.approx(-3.0, abs=0.05)
    at_start = sum(b.outputs().quad_throttle)
    # the pose says 1 m below the start altitude, not moving: a re-definition the relay announces (reset_counter),
    # so EKF2 takes the new position without a velocity
    rig.vision_follows_truth = False
    rig.vision_pos = (0.0, 0.0, -2.0)
    rig.reset_counter += 1
    rig.tick(100)
    assert b.ekf.pos_ned_m[2] == pytest.approx(-2.0, abs=0.05)
    # no altitude correction (position mode would add ~40 % for 1 m); what moves is the estimate's own noise
    assert sum(b.outputs().quad_throttle) == pytest.approx(at_start, rel=0.02)
    assert b.setpoint.pos_ned_m[2] == z0  # the excursion stays measurable
    rig.gcs.command(VTOL, 3)  # abort: straight back to MC, position mode from here
    rig.tick()
    assert b.vtol_state == VtolMode.MC
    here = sum(b.outputs().quad_throttle)
    rig.vision_pos = (0.0, 0.0, -1.0)  # 1 m below the new hold altitude
    rig.reset_counter += 1
    rig.tick(100)
    assert sum(b.outputs().quad_throttle) > here + 0.1  # position mode climbs back


def test_back_transition_pitches_up_to_track_vt_b_dec_mss(rig: Rig) -> None:
    b = _fly(rig)
    _to_fw(rig, b)
    dec = b.params.get("VT_B_DEC_MSS", 2.0)
    gain = b.params.get("VT_B_DEC_I", 0.1)
    # decelerating faster than VT_B_DEC_MSS (from before the command on): no pitch up
    speed = _kin(rig).vel[0]
    for i in range(60):
        if i == 10:
            rig.gcs.command(VTOL, 3)
        speed -= 2.0 * dec * 0.01
        _move(rig, speed)
    assert b.vtol_state == VtolMode.TRANSITION_TO_MC
    assert b.setpoint.pitch_rad == pytest.approx(0.0, abs=1e-6)
    # not decelerating: the pitch setpoint integrates VT_B_DEC_I x VT_B_DEC_MSS, up to 0.3 rad
    rig.tick(50)
    assert b.setpoint.pitch_rad == pytest.approx(gain * dec * 0.5, abs=0.02)
    rig.tick(400)
    assert b.setpoint.pitch_rad == pytest.approx(0.3, abs=1e-6)


def test_position_mode_after_the_back_transition_starts_from_the_current_velocity(rig: Rig) -> None:
    b = _fly(rig)
    _to_fw(rig, b)
    rig.gcs.command(VTOL, 3)
    rig.tick(20)
    _move(rig, b.params.get("MPC_XY_CRUISE", 5.0) - 0.5, until=lambda: b.vtol_state == VtolMode.MC)
    assert b.vtol_state == VtolMode.MC
    exit_speed = b.ekf.vel_ned_m_s[0]  # FC2's own velocity at the switch
    rig.tick()  # position mode's first control step
    assert b.setpoint.mode == "position"
    # the velocity setpoint ramps down from the speed at the switch (MPC_ACC_HOR), not a step to zero
    assert b.setpoint.vel_ned_m_s[0] == pytest.approx(exit_speed, abs=0.1)
    rig.tick(50)
    assert 0.0 < b.setpoint.vel_ned_m_s[0] < exit_speed - 1.0


def test_vtol_transition_times_out_back_to_mc(rig: Rig) -> None:
    b = _fly(rig)
    rig.gcs.command(VTOL, 4)
    rig.tick(int(b.params.get("VT_TRANS_TIMEOUT", 15.0) * 100) + 10)
    assert b.vtol_state == VtolMode.MC
    assert any("Transition timeout" in t for t in rig.gcs.texts())


def _target(rig: Rig, x: float, y: float, z: float, mask: int = 0b0000_1111_1111_1000) -> None:
    rig.gcs.send(
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, rig.gcs.target, 1, 1, mask, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        )
    )


def test_offboard_needs_a_setpoint_stream_and_falls_back_to_position(rig: Rig) -> None:
    b = _fly(rig)
    rig.gcs.command(SET_MODE, 1, 6)
    rig.tick()
    assert rig.gcs.acks(SET_MODE) == [TEMP_REJECTED]
    for _ in range(10):
        _target(rig, 1.0, 2.0, -4.0)
        rig.tick(10)  # 10 Hz
    rig.gcs.command(SET_MODE, 1, 6)
    rig.tick()
    assert rig.gcs.acks(SET_MODE)[-1] == ACCEPTED
    for _ in range(12):  # keep the stream alive
        _target(rig, 1.0, 2.0, -4.0)
        rig.tick(10)
    assert rig.gcs.of("HEARTBEAT")[-1].custom_mode == 6 << 16
    assert b.offboard
    assert b.setpoint.pos_ned_m == pytest.approx((1.0, 2.0, -4.0))
    assert b.setpoint.mode == "offboard"
    rig.tick(int(b.params.get("COM_OF_LOSS_T", 1.0) * 100) + 10)  # stream stops
    assert not b.offboard
    assert b.setpoint.mode == "position"


def test_rc_channels_mirror_the_pilot_at_20hz(rig: Rig) -> None:
    rc = [1100, 1200, 1300, 1400, 1000, 1600, 1700, 1800]
    _board(rig).set_rc(rc)
    n0 = len(rig.gcs.of("RC_CHANNELS"))
    rig.tick(100)
    msgs = rig.gcs.of("RC_CHANNELS")
    assert len(msgs) - n0 == 20
    m = msgs[-1]
    assert m.chancount == 8
    assert [m.chan1_raw, m.chan2_raw, m.chan8_raw, m.chan9_raw] == [1100, 1200, 1800, 65535]


def test_kill_switch_stops_the_motors_immediately(rig: Rig) -> None:
    b = _fly(rig)
    assert max(b.outputs().quad_throttle) > 0.3
    rc = list(RC_IDLE)
    rc[2] = 1500
    rc[4] = 2000
    b.set_rc(rc)
    rig.tick()
    assert b.outputs().quad_throttle == (0.0, 0.0, 0.0, 0.0)


def test_position_loss_in_air_triggers_failsafe_descend(rig: Rig) -> None:
    b = _fly(rig)
    rig.vision = False
    rig.tick(60)  # 0.6 s: fusion has stopped, but EKF2 dead-reckons: no failsafe yet
    assert not b.ekf.fusing
    assert b.ekf.navigating
    assert not b.failsafe
    rig.tick(500)  # past EKF2_NOAID_TOUT (5 s): local position invalid
    assert not b.ekf.navigating
    assert b.failsafe
    assert b.setpoint.mode == "failsafe_descend"
    assert any("Failsafe" in t for t in rig.gcs.texts())
    # no vertical velocity either: PX4's Descend flies level at a constant thrust, a little under hover
    assert not b.ekf.status().v_z_valid
    assert math.isnan(b.setpoint.vel_ned_m_s[2])
    thrust = sum(b.outputs().quad_throttle) / 4.0
    assert 0.95 * b.gains.hover_thrust < thrust < b.gains.hover_thrust


def test_lands_and_auto_disarms(rig: Rig) -> None:
    b = _fly(rig)
    rc = list(RC_IDLE)
    rc[2] = 1000  # full down
    b.set_rc(rc)
    _kin(rig).vel = (0.0, 0.0, 1.5)  # down to the floor in 2 s, where it stops
    rig.tick(300)  # the descent demand slews from the climb (acceleration limits), then contact confirms
    assert b.landed_state == ON_GROUND
    rig.tick(int(b.params.get("COM_DISARM_LAND", 2.0) * 100) + 10)
    assert not b.armed


def test_kill_switch_acts_before_the_next_step(rig: Rig) -> None:
    b = _fly(rig)
    rc = list(RC_IDLE)
    rc[2] = 1500
    rc[4] = 2000
    b.set_rc(rc)  # no tick
    assert b.outputs().quad_throttle == (0.0, 0.0, 0.0, 0.0)


def test_closed_loop_over_udp_takeoff_and_hover_with_the_quad_plant() -> None:
    from sim.px4.quad_plant import QuadPlant

    plant = QuadPlant()
    r = fc2_rig()
    try:
        b = _board(r)
        r.truth_fn = lambda t: plant.truth()
        centre = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
        b.set_rc(centre)

        def tick(n: int) -> None:
            for _ in range(n):
                tr = plant.truth()
                r.vision_pos = tr.pos_ned_m
                r.tick()
                plant.advance(r.t, b.outputs().quad_throttle)

        r.vision = True
        tick(30)  # EKF2 navigates ~0.25 s after the first sample
        r.gcs.origin()
        r.gcs.command(ARM, 1)
        tick(5)
        assert r.gcs.acks(ARM) == [ACCEPTED]
        b.set_rc([1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000])
        tick(150)
        b.set_rc(centre)
        tick(600)
        lpn = r.gcs.of("LOCAL_POSITION_NED")[-1]
        assert lpn.z < -1.0  # took off
        assert abs(lpn.z - plant.truth().pos_ned_m[2]) < 0.02  # the board's estimate tracks the relayed pose
        assert abs(plant.truth().vel_ned_m_s[2]) < 0.05  # hovering
        assert r.gcs.of("EXTENDED_SYS_STATE")[-1].landed_state == IN_AIR
    finally:
        r.close()
