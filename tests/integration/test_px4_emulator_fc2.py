"""Emulated FC2: arming needs landed, land detector and EXTENDED_SYS_STATE, VTOL transitions, offboard,
RC_CHANNELS, kill switch, failsafe descend on position loss."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from sim.px4.fc2 import Fc2Board
from sim.px4.quad_plant import static_truth
from spero_onboard.core.states import VtolMode
from tests.integration.test_px4_emulator_support import RC_IDLE, Rig, fc2_rig, mavlink

pytestmark = pytest.mark.integration

ARM, VTOL, SET_MODE = 400, 3000, 176
ACCEPTED, TEMP_REJECTED, DENIED = 0, 1, 2
ON_GROUND, IN_AIR = 1, 2

FLYING = static_truth(0.0, (0.0, 0.0, -3.0), landed=False)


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
    """Armed and in the air (the land detector says IN_AIR)."""
    b = _board(rig)
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert b.armed
    rig.truth_fn = lambda t: FLYING
    rig.vision_pos = (0.0, 0.0, -3.0)
    rc = list(RC_IDLE)
    rc[2] = 1900  # throttle up: take off
    b.set_rc(rc)
    rig.tick(100)
    rc[2] = 1500
    b.set_rc(rc)
    rig.tick(10)
    assert b.landed_state == IN_AIR
    return b


def test_arming_requires_landed(rig: Rig) -> None:
    rig.truth_fn = lambda t: FLYING
    rig.tick()
    assert _board(rig).landed_state == IN_AIR
    rig.gcs.command(ARM, 1, 21196)
    rig.tick()
    assert rig.gcs.acks(ARM) == [DENIED]
    assert any("not landed" in t for t in rig.gcs.texts())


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


def test_vtol_transition_fw_denied_on_ground(rig: Rig) -> None:
    rig.gcs.command(VTOL, 4)
    rig.tick()
    assert rig.gcs.acks(VTOL) == [TEMP_REJECTED]
    assert _board(rig).vtol_state == VtolMode.MC


def test_vtol_transition_waits_for_airspeed_then_quads_stop(rig: Rig) -> None:
    b = _fly(rig)
    rig.gcs.command(VTOL, 4)
    rig.tick(300)
    assert rig.gcs.acks(VTOL) == [ACCEPTED]  # "requested"
    assert b.vtol_state == VtolMode.TRANSITION_TO_FW  # no airspeed yet
    assert rig.gcs.of("EXTENDED_SYS_STATE")[-1].vtol_state == int(VtolMode.TRANSITION_TO_FW)
    assert max(b.outputs().quad_throttle) > 0.3  # quads still carry it
    fast = static_truth(0.0, (0.0, 0.0, -3.0), landed=False, airspeed_m_s=b.params.get("VT_ARSP_TRANS", 10.0) + 0.5)
    rig.truth_fn = lambda t: fast
    rig.tick(30)
    assert b.vtol_state == VtolMode.FW
    assert b.outputs().quad_throttle == (0.0, 0.0, 0.0, 0.0)  # stock PX4 stops the lift motors in FW
    rig.gcs.command(VTOL, 3)
    rig.tick()
    assert b.vtol_state == VtolMode.TRANSITION_TO_MC
    assert max(b.outputs().quad_throttle) > 0.3
    rig.tick(int(b.params.get("VT_B_TRANS_DUR", 4.0) * 100) + 5)
    assert b.vtol_state == VtolMode.MC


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
    assert b.setpoint.vel_ned_m_s[2] == pytest.approx(b.gains.land_speed_m_s)
    assert any("Failsafe" in t for t in rig.gcs.texts())


def test_lands_and_auto_disarms(rig: Rig) -> None:
    b = _fly(rig)
    rc = list(RC_IDLE)
    rc[2] = 1000  # full down
    b.set_rc(rc)
    rig.truth_fn = lambda t: static_truth(t, (0.0, 0.0, 0.0), landed=True)
    rig.vision_pos = (0.0, 0.0, 0.0)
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
        tick(20)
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
