"""Both emulated boards: heartbeat, arming and its refusals, parameters, TIMESYNC, kill switch, reboot, link
loss, STATUSTEXT. Real UDP on 127.0.0.1, lockstep time."""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator

import pytest

from sim.interfaces import PlantTruth
from tests.integration.test_px4_emulator_support import RC_IDLE, Rig, fc1_rig, fc2_rig, mavlink

pytestmark = pytest.mark.integration

ARM = 400
REBOOT = 246
FORCE = 21196
ACCEPTED, DENIED = 0, 2

RIGS: dict[str, Callable[..., Rig]] = {"fc1": fc1_rig, "fc2": fc2_rig}


@pytest.fixture(params=["fc1", "fc2"])
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    r = RIGS[request.param]()
    yield r
    r.close()


def test_heartbeat_is_px4_at_1hz_with_type_and_armed_flag(rig: Rig) -> None:
    rig.tick(299)  # the rig's first tick was t = 0; now t = 2.99 s
    hbs = rig.gcs.of("HEARTBEAT")
    assert len(hbs) == 3  # t = 0, 1, 2 s
    hb = hbs[-1]
    assert hb.autopilot == 12  # MAV_AUTOPILOT_PX4
    assert hb.get_srcSystem() == rig.board.system_id
    assert hb.get_srcComponent() == 1
    assert hb.type == (0 if rig.board.system_id == 1 else 22)  # GENERIC / VTOL fixed-rotor (standard VTOL)
    assert hb.base_mode & 128 == 0
    rig.navigate()
    rig.gcs.command(ARM, 1)
    rig.tick(101)
    assert rig.gcs.acks(ARM) == [ACCEPTED]
    assert rig.gcs.of("HEARTBEAT")[-1].base_mode & 128


def test_arming_refused_without_origin_even_forced(rig: Rig) -> None:
    rig.navigate(with_origin=False)
    rig.gcs.command(ARM, 1, FORCE)
    rig.tick()
    assert rig.gcs.acks(ARM) == [DENIED]
    assert any("No valid home position" in t for t in rig.gcs.texts())
    assert not rig.board.armed
    rig.gcs.origin()
    rig.tick()
    assert rig.gcs.of("GPS_GLOBAL_ORIGIN")[-1].altitude == 10000
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM) == [DENIED, ACCEPTED]
    assert rig.board.armed


def test_arming_refused_without_vision(rig: Rig) -> None:
    rig.gcs.origin()
    rig.tick()
    rig.gcs.command(ARM, 1, FORCE)
    rig.tick()
    assert rig.gcs.acks(ARM) == [DENIED]
    assert any(t.startswith("Preflight Fail") and "navigating" in t for t in rig.gcs.texts())


def test_arming_refused_on_vision_only_local_frd_stream(rig: Rig) -> None:
    for _ in range(20):
        rig.gcs.odometry((0.0, 0.0, -1.0), frame=20)  # MAV_FRAME_LOCAL_FRD
        rig.tick(2)
    assert rig.board.ekf.navigating  # it fuses...
    rig.gcs.origin()
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM) == [DENIED]  # ...but refuses to arm
    assert any("heading estimate not stable" in t for t in rig.gcs.texts())


def test_arming_refused_with_kill_switch_engaged(rig: Rig) -> None:
    rig.navigate()
    rc = list(RC_IDLE)
    rc[4] = 2000  # RC_MAP_KILL_SW = 5 in both params files
    rig.board.set_rc(rc)
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM) == [DENIED]
    assert any("kill switch" in t.lower() for t in rig.gcs.texts())
    rc[4] = 1000
    rig.board.set_rc(rc)
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM)[-1] == ACCEPTED


def test_params_list_read_set_and_bytewise_ints(rig: Rig) -> None:
    n = len(rig.board.params)
    rig.gcs.send(mavlink.MAVLink_param_request_list_message(rig.gcs.target, 1))
    rig.tick()
    values = rig.gcs.of("PARAM_VALUE")
    assert len(values) == n
    assert {v.param_count for v in values} == {n}
    by = {v.param_id: v for v in values}
    kill = by["RC_MAP_KILL_SW"]
    assert kill.param_type == 6
    assert struct.unpack("<i", struct.pack("<f", kill.param_value))[0] == 5  # PX4 sends ints byte-wise
    rig.gcs.send(mavlink.MAVLink_param_request_read_message(rig.gcs.target, 1, b"EKF2_HGT_REF", -1))
    rig.gcs.send(mavlink.MAVLink_param_request_read_message(rig.gcs.target, 1, b"", 0))
    rig.tick()
    a, b = rig.gcs.of("PARAM_VALUE")[-2:]
    assert a.param_id == "EKF2_HGT_REF"
    assert struct.unpack("<i", struct.pack("<f", a.param_value))[0] == 3
    assert b.param_index == 0
    assert b.param_id == rig.board.params.by_index(0).name
    wrong = struct.unpack("<f", struct.pack("<i", 1))[0]
    rig.gcs.send(mavlink.MAVLink_param_set_message(rig.gcs.target, 1, b"EKF2_HGT_REF", wrong, 6))
    rig.tick()
    echo = rig.gcs.of("PARAM_VALUE")[-1]
    assert echo.param_id == "EKF2_HGT_REF"
    assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 1
    rig.board.reboot(rig.t, 0.5)
    rig.tick(60)
    assert rig.board.params.get("EKF2_HGT_REF", -1) == 1  # survives reboot


def test_constructor_override_changes_a_param() -> None:
    r = fc2_rig(EKF2_HGT_REF=1)
    try:
        assert r.board.params.get("EKF2_HGT_REF", -1) == 1
        assert r.board.params.entry("EKF2_HGT_REF").type_id == 6  # type: ignore[union-attr]
    finally:
        r.close()


def test_timesync_requests_and_convergence_needs_rtt_below_10ms(rig: Rig) -> None:
    rig.tick(99)  # t = 0 .. 0.99 s
    reqs = [m for m in rig.gcs.of("TIMESYNC") if m.tc1 == 0]
    assert len(reqs) == 10  # 10 Hz, ts1 = board time in ns
    assert reqs[3].ts1 == 300_000_000
    rig.tick(2)  # answer 20 ms late: RTT >= 10 ms never counts
    for m in reqs[-3:]:
        rig.gcs.send(mavlink.MAVLink_timesync_message(123_000_000_000, m.ts1))
    rig.gcs.send(mavlink.MAVLink_timesync_message(123_000_000_000, 42))  # not one of ours
    rig.tick()
    assert rig.board.timesync.good_replies == 0
    assert rig.board.timesync.rejected_replies == 4
    assert not rig.board.timesync_converged


def _answer_timesync(rig: Rig, remote_offset_ns: int, seen: list[int]) -> None:
    """Reply to every new request at the time it was sent (RTT 0 in board time) with the 'daemon' clock."""
    new = rig.gcs.msgs[seen[0] :]
    seen[0] = len(rig.gcs.msgs)
    for m in new:
        if m.get_type() == "TIMESYNC" and m.tc1 == 0:
            rig.gcs.send(mavlink.MAVLink_timesync_message(m.ts1 + remote_offset_ns, m.ts1))
    rig.board.receive(round(rig.t - 0.01, 9))


def test_timesync_converges_after_500_replies_then_time_usec_is_used() -> None:
    rig = fc2_rig()
    try:
        offset = 5_000_000_000  # the daemon's clock is 5 s ahead of the board's
        rig.vision = True
        n = 0
        seen = [0]
        while not rig.board.timesync_converged:
            rig.tick()
            _answer_timesync(rig, offset, seen)
            n += 1
            assert n < 6000
        assert rig.board.timesync.good_replies == 500
        assert abs(rig.board.timesync_offset_ns - offset) < 1e3
        # now time_usec is used (test_time_usec_ignored_before_convergence shows the other side):
        # two samples 5 ms apart by stamp but arriving 20 ms apart -> the second is "too fast"
        rig.vision = False
        drops = rig.board.ekf.drops["too_fast"]
        t_board_ns = round((rig.t - rig.board.boot_time_s) * 1e9)
        stamp_us = (t_board_ns + offset) // 1000
        rig.gcs.odometry((0.0, 0.0, -1.0), time_usec=stamp_us)
        rig.tick(2)
        rig.gcs.odometry((0.0, 0.0, -1.0), time_usec=stamp_us + 5000)
        rig.tick()
        assert rig.board.ekf.drops["too_fast"] == drops + 1
    finally:
        rig.close()


def test_time_usec_ignored_before_convergence(rig: Rig) -> None:
    for _ in range(20):  # the same stamp every time: would be "too fast" if the stamp were used
        rig.gcs.odometry((0.0, 0.0, -1.0), time_usec=1_000_000)
        rig.tick(2)
    assert rig.board.ekf.drops["too_fast"] == 0
    assert rig.board.ekf.navigating  # fused on their arrival times (EKF2 starts ~0.25 s after the first)


def test_board_answers_timesync_requests(rig: Rig) -> None:
    rig.gcs.send(mavlink.MAVLink_timesync_message(0, 777))
    rig.tick()
    replies = [m for m in rig.gcs.of("TIMESYNC") if m.ts1 == 777]
    assert len(replies) == 1
    assert replies[0].tc1 > 0


def test_reboot_command_gap_fresh_boot_params_kept_origin_lost(rig: Rig) -> None:
    rig.navigate()
    rig.tick(150)
    before = rig.gcs.of("ATTITUDE")[-1].time_boot_ms
    assert before > 1500
    rig.gcs.command(REBOOT, 1)
    rig.tick()
    assert rig.gcs.acks(REBOOT) == [ACCEPTED]
    n_hb = len(rig.gcs.of("HEARTBEAT"))
    rig.tick(290)  # reboot takes 3 s: silence
    assert len(rig.gcs.of("HEARTBEAT")) == n_hb
    rig.tick(20)
    assert len(rig.gcs.of("HEARTBEAT")) == n_hb + 1
    rig.tick(30)  # ATTITUDE again once the fresh EKF has aligned its tilt (0.19 s after boot)
    assert rig.gcs.of("ATTITUDE")[-1].time_boot_ms < 500
    assert not rig.board.ekf.origin_set
    assert not rig.board.armed
    rig.tick(20)  # vision still streaming: navigating again, but no origin
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM)[-1] == DENIED
    assert any("home" in t for t in rig.gcs.texts())


def test_reboot_denied_while_armed(rig: Rig) -> None:
    rig.navigate()
    rig.gcs.command(ARM, 1)
    rig.gcs.command(REBOOT, 1)
    rig.tick()
    assert rig.gcs.acks(REBOOT) == [DENIED]
    assert not rig.board.rebooting


def test_link_loss_drops_both_directions(rig: Rig) -> None:
    rig.navigate()
    rig.board.set_link_up(False)
    n = len(rig.gcs.msgs)
    rig.gcs.command(ARM, 1)
    rig.tick(200)
    assert len(rig.gcs.msgs) == n
    assert not rig.board.armed
    assert rig.board.rx_dropped_link_down > 0
    rig.board.set_link_up(True)
    rig.tick(100)
    assert len(rig.gcs.of("HEARTBEAT")) > 0
    assert len(rig.gcs.msgs) > n


def test_statustext_from_daemon_is_recorded(rig: Rig) -> None:
    rig.gcs.send(mavlink.MAVLink_statustext_message(6, b"flip wing"))
    rig.tick()
    assert rig.board.statustexts == ["flip wing"]


def test_att_pos_mocap_and_mocap_estimator_never_reach_the_ekf(rig: Rig) -> None:
    for _ in range(10):
        rig.gcs.send(mavlink.MAVLink_att_pos_mocap_message(0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, -1.0))
        rig.gcs.odometry((0.0, 0.0, -1.0), estimator=6)  # MAV_ESTIMATOR_TYPE_MOCAP
        rig.tick(2)
    assert rig.board.ekf.fused_count == 0
    assert not rig.board.ekf.navigating
    assert rig.board.ekf.drops["att_pos_mocap"] == 10
    assert rig.board.ekf.drops["mocap_estimator"] == 10
    # PX4 streams LOCAL_POSITION_NED valid or not (PX4-Autopilot#20389); ESTIMATOR_STATUS says it is not valid
    assert rig.gcs.of("LOCAL_POSITION_NED") != []
    assert rig.gcs.of("ESTIMATOR_STATUS")[-1].flags & XY_VALID == 0


XY_VALID = 8  # ESTIMATOR_POS_HORIZ_REL
VISION_FUSED = 32 | 256  # ESTIMATOR_POS_VERT_ABS | ESTIMATOR_PRED_POS_HORIZ_REL


def test_local_position_at_50hz_valid_or_not_and_estimator_status_says_which(rig: Rig) -> None:
    rig.tick(100)
    assert len(rig.gcs.of("LOCAL_POSITION_NED")) >= 50  # before any vision: sent, and not valid
    assert rig.gcs.of("ESTIMATOR_STATUS")[-1].flags & (XY_VALID | VISION_FUSED) == 0
    rig.navigate()
    n0 = len(rig.gcs.of("LOCAL_POSITION_NED"))
    rig.tick(100)
    n1 = len(rig.gcs.of("LOCAL_POSITION_NED"))
    assert n1 - n0 == 50
    # origin came after fusion: no offset (within the estimate's own error: IMU noise and bias, filter)
    assert abs(rig.gcs.of("LOCAL_POSITION_NED")[-1].z - (-1.0)) < 0.01
    statuses = rig.gcs.of("ESTIMATOR_STATUS")
    assert statuses[-1].flags & (XY_VALID | VISION_FUSED) == XY_VALID | VISION_FUSED
    assert statuses[-1].flags & 16  # POS_HORIZ_ABS: the origin is set
    rig.vision = False
    rig.tick(100)  # 1 s: fusion stopped after 400 ms, EKF2 dead-reckons and still publishes
    assert not rig.board.ekf.fusing
    assert rig.gcs.of("ESTIMATOR_STATUS")[-1].flags & (XY_VALID | VISION_FUSED) == XY_VALID  # valid, dead reckoning
    n2 = len(rig.gcs.of("LOCAL_POSITION_NED"))
    assert n2 - n1 == 50
    rig.tick(450)  # past EKF2_NOAID_TOUT (5 s after the last sample): the local position is invalid...
    rig.tick(100)
    assert len(rig.gcs.of("LOCAL_POSITION_NED")) - n2 == 275  # ...and still sent at 50 Hz
    assert rig.gcs.of("ESTIMATOR_STATUS")[-1].flags & XY_VALID == 0
    assert len(statuses) >= 2  # ESTIMATOR_STATUS at 1 Hz (PX4's onboard-mode rate)


def test_origin_before_fusion_offsets_local_z_by_altitude(rig: Rig) -> None:
    rig.gcs.origin()  # altitude 10 m, before any vision sample
    rig.tick()
    rig.navigate(with_origin=False)
    z = rig.gcs.of("LOCAL_POSITION_NED")[-1].z
    assert abs(z - (-1.0 + 10.0)) < 0.01  # believes it is 10 m lower: down position larger by 10


def test_disarm_refused_in_flight_unless_forced(rig: Rig) -> None:
    rig.navigate()
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.board.armed
    # in the air now: climbing at 1 m/s (the IMU feels the kick, the vision follows)
    from sim.px4.quad_plant import static_truth

    t0 = rig.t

    def climbing(t: float) -> PlantTruth:
        return static_truth(t, (0.0, 0.0, -1.0 - (t - t0)), landed=False, vel_ned_m_s=(0.0, 0.0, -1.0))

    rig.truth_fn = climbing
    if rig.board.system_id == 2:
        rig.board.landed_state = 2  # type: ignore[attr-defined]  # FC2's land detector: IN_AIR
        rig.board._took_off = True  # type: ignore[attr-defined]
    for _ in range(20):
        rig.vision_pos = climbing(rig.t).pos_ned_m
        rig.tick()
    rig.gcs.command(ARM, 0)
    rig.tick()
    assert rig.gcs.acks(ARM)[-1] == DENIED
    assert rig.board.armed
    assert any("not landed" in t for t in rig.gcs.texts())
    rig.gcs.command(ARM, 0, FORCE)
    rig.tick()
    assert rig.gcs.acks(ARM)[-1] == ACCEPTED
    assert not rig.board.armed


def test_kill_switch_disarms_after_com_kill_disarm(rig: Rig) -> None:
    rig.navigate()
    rig.board.set_rc(RC_IDLE)
    rig.gcs.command(ARM, 1)
    rig.tick()
    rc = list(RC_IDLE)
    rc[4] = 2000
    rig.board.set_rc(rc)
    rig.tick(100)
    assert rig.board.armed
    assert rig.board.kill_engaged
    assert any("Kill switch engaged" in t for t in rig.gcs.texts())
    rig.tick(450)
    assert not rig.board.armed


def test_vision_ignored_when_ekf2_ev_ctrl_has_no_position_bits() -> None:
    r = fc1_rig(EKF2_EV_CTRL=8)  # yaw only
    try:
        r.navigate()
        assert not r.board.ekf.navigating
        assert r.board.ekf.drops["ev_ctrl_off"] > 0
        r.board.params.set("EKF2_EV_CTRL", 11)  # as a PARAM_SET would
        r.tick(30)
        assert r.board.ekf.navigating
    finally:
        r.close()


def test_garbage_datagrams_are_counted_and_never_stop_the_board(rig: Rig) -> None:
    rig.gcs.sock.sendto(b"\xfd\x09garbage-not-mavlink" * 3, rig.gcs.dest)
    rig.gcs.sock.sendto(b"", rig.gcs.dest)
    rig.tick()
    assert rig.board.rx_bad > 0
    rig.gcs.send(mavlink.MAVLink_statustext_message(6, b"still alive"))
    rig.tick()
    assert rig.board.statustexts[-1] == "still alive"


def test_gps_global_origin_streams_at_1hz_once_set_and_stops_after_reboot(rig: Rig) -> None:
    rig.navigate(with_origin=False)
    rig.tick(200)
    assert rig.gcs.of("GPS_GLOBAL_ORIGIN") == []
    rig.gcs.origin()
    rig.tick(200)
    n = len(rig.gcs.of("GPS_GLOBAL_ORIGIN"))
    assert 2 <= n <= 4  # the echo plus 1 Hz
    assert rig.gcs.of("GPS_GLOBAL_ORIGIN")[-1].latitude == round(42.3601 * 1e7)
    rig.board.reboot(rig.t, 0.1)
    rig.tick(300)
    assert len(rig.gcs.of("GPS_GLOBAL_ORIGIN")) == n


def test_origin_z_offset_is_exposed_for_the_runner(rig: Rig) -> None:
    rig.gcs.origin((42.0, -71.0, 7.5))
    rig.tick()
    rig.navigate(with_origin=False)
    assert rig.board.ekf_origin_z_offset_m == 7.5
    assert rig.gcs.of("LOCAL_POSITION_NED")[-1].z == pytest.approx(-1.0 + 7.5, abs=0.01)


def test_failed_quality_samples_are_not_fused(rig: Rig) -> None:
    for _ in range(10):
        rig.gcs.odometry((0.0, 0.0, -1.0), quality=-1)
        rig.tick(2)
    assert rig.board.ekf.fused_count == 0
    assert rig.board.ekf.drops["low_quality"] == 10
    for _ in range(15):
        rig.gcs.odometry((0.0, 0.0, -1.0), quality=0)
        rig.tick(2)
    assert rig.board.ekf.fused_count > 0


def test_flight_termination_latches_until_reboot(rig: Rig) -> None:
    rig.navigate()
    rig.gcs.command(ARM, 1)
    rig.tick()
    rig.gcs.command(185, 1)  # MAV_CMD_DO_FLIGHTTERMINATION
    rig.tick()
    assert rig.gcs.acks(185) == [ACCEPTED]
    assert rig.board.terminated
    out = rig.board.outputs()  # type: ignore[attr-defined]
    if rig.board.system_id == 1:
        assert (out.rotor_esc, out.cb_throttle_left) == (0.0, -1.0)
    else:
        assert out.quad_throttle == (0.0, 0.0, 0.0, 0.0)
    rig.gcs.command(ARM, 0, FORCE)
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM)[-1] == DENIED  # still terminated
    rig.board.reboot(rig.t, 0.1)
    rig.tick(40)  # 0.1 s rebooting, then the EKF navigates again (~0.25 s)
    rig.gcs.origin()
    rig.tick()
    rig.gcs.command(ARM, 1)
    rig.tick()
    assert rig.gcs.acks(ARM)[-1] == ACCEPTED


def test_signing_drops_unsigned_frames_and_signs_replies() -> None:
    from sim.px4.fc2 import Fc2Board
    from tests.integration.test_px4_emulator_support import Gcs, store

    key = bytes(range(32))
    board = Fc2Board(port=0, params=store("fc2"), signing_key=key)
    gcs = Gcs(board.port, 2)
    try:
        gcs.heartbeat()  # unsigned: dropped, the board does not even learn where to answer
        board.receive(0.0)
        board.step(0.0, static_truth_now())
        assert gcs.poll() == []
        assert board.rx_bad_signature == 1
        gcs.mav.signing.secret_key = key
        gcs.mav.signing.sign_outgoing = True
        gcs.mav.signing.timestamp = 123_456_789
        gcs.heartbeat()
        board.receive(0.01)
        for k in range(1, 26):  # ATTITUDE (50 Hz) once the EKF has aligned its tilt, 0.19 s after boot
            board.step(k * 0.01, static_truth_now())
        got = gcs.poll()  # the Gcs parser checks every signature with the same key
        assert "ATTITUDE" in {m.get_type() for m in got}
        assert board.rx_bad_signature == 1
        assert gcs.mav.signing.goodsig_count >= len(got) > 0
        assert gcs.mav.signing.badsig_count == 0
    finally:
        gcs.close()
        board.close()


def static_truth_now() -> PlantTruth:
    from sim.px4.quad_plant import static_truth

    return static_truth(0.0)


def test_no_yaw_source_refuses_arming() -> None:
    r = fc2_rig(EKF2_EV_CTRL=3)  # positions only, magnetometer off (EKF2_MAG_TYPE 5)
    try:
        r.navigate()
        r.gcs.command(ARM, 1)
        r.tick()
        assert r.gcs.acks(ARM) == [DENIED]
        assert any("heading estimate not stable" in t for t in r.gcs.texts())
    finally:
        r.close()
