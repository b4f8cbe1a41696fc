"""The FC link logic against an in-memory port: heartbeat, TIMESYNC, commands with retry, STATUSTEXT,
RAW_RPM rate requests, telemetry decoding and link health."""

from __future__ import annotations

import math

import pytest

from spero_onboard.links.commands import MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS, CommandTracker
from spero_onboard.links.session import (
    FORCE_DISARM_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_ACTUATOR,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    FcSession,
)
from spero_onboard.links.statustext import chunks, mav_severity
from tests.unit.test_links_support import Board, FakePort

pytestmark = pytest.mark.unit

MS = 1_000_000
S = 1_000_000_000


def session(system_id: int = 1, rpm_hz: float = 0.0) -> tuple[FcSession, FakePort, Board]:
    port = FakePort(system_id)
    return FcSession("fc1", port, system_id, rpm_hz=rpm_hz), port, Board(system_id)


# --- commands ---------------------------------------------------------------------------------
def test_tracker_resends_with_rising_confirmation_then_gives_up() -> None:
    t = CommandTracker(retries=2, timeout_s=0.25)
    req = t.submit(400, (1.0, 0, 0, 0, 0, 0, 0), 0.0)
    assert req.confirmation == 0
    assert t.due(0.2) == ([], [])
    resend, failed = t.due(0.25)
    assert [r.confirmation for r in resend] == [1]
    assert failed == []
    resend, _ = t.due(0.5)
    assert [r.confirmation for r in resend] == [2]
    resend, failed = t.due(0.75)
    assert resend == []
    assert len(failed) == 1
    assert failed[0].result is None
    assert failed[0].attempts == 3
    assert not t.pending(400)


def test_tracker_ack_ends_and_in_progress_extends() -> None:
    t = CommandTracker(retries=5, timeout_s=0.25)
    t.submit(3000, (4.0, 0, 0, 0, 0, 0, 0), 0.0)
    assert t.on_ack(3000, MAV_RESULT_IN_PROGRESS, 0.2) is None
    assert t.due(0.3) == ([], [])  # the IN_PROGRESS restarted the timer
    outcome = t.on_ack(3000, MAV_RESULT_ACCEPTED, 0.3)
    assert outcome is not None
    assert outcome.accepted
    assert t.on_ack(3000, MAV_RESULT_ACCEPTED, 0.4) is None
    assert t.unexpected_acks == 1


# --- statustext -------------------------------------------------------------------------------
def test_statustext_single_and_chunked() -> None:
    assert [(c.text, c.id, c.chunk_seq) for c in chunks("hello", 7)] == [(b"hello", 0, 0)]
    text = "x" * 120
    parts = chunks(text, 7)
    assert [len(c.text) for c in parts] == [50, 50, 20]
    assert {c.id for c in parts} == {7}
    assert [c.chunk_seq for c in parts] == [0, 1, 2]
    exact = chunks("y" * 100, 8)
    assert [len(c.text) for c in exact] == [50, 50, 0]  # an empty chunk terminates a full last chunk
    uni = chunks("é" * 30, 9)  # 60 bytes: never split a character
    assert b"".join(c.text for c in uni).decode() == "é" * 30
    assert all(len(c.text) <= 50 for c in uni)


def test_severity_mapping() -> None:
    assert mav_severity("critical") == 2
    assert mav_severity("warning") == 4
    assert mav_severity("notice") == 5
    assert mav_severity("info") == 6
    assert mav_severity("bogus") == 4


# --- session ----------------------------------------------------------------------------------
def test_heartbeat_identity_and_rate() -> None:
    s, port, _ = session(system_id=2)
    for t in range(0, 3 * S + 1, 10 * MS):
        s.service(t, custom_mode=7, system_status=4)
    hbs = port.take("HEARTBEAT")
    assert len(hbs) == 4  # t = 0, 1, 2, 3 s
    hb = hbs[0]
    assert hb.type == 18  # MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == 8  # MAV_AUTOPILOT_INVALID
    assert hb.custom_mode == 7
    assert hb.system_status == 4
    assert hb.get_srcSystem() == 2
    assert hb.get_srcComponent() == 191


def test_timesync_request_answered_with_daemon_clock_and_answers_not_reanswered() -> None:
    s, port, board = session()
    port.inject(board.timesync_request(ts1=123_456_789))
    s.poll(5 * S + 17)
    replies = port.take("TIMESYNC")
    assert len(replies) == 1
    assert replies[0].tc1 == 5 * S + 17
    assert replies[0].ts1 == 123_456_789
    port.inject(board.make(board.mav.timesync_encode(99, 123)))
    s.poll(6 * S)
    assert port.take("TIMESYNC") == []


def test_command_addressed_to_one_target_and_retried_until_ack() -> None:
    s, port, board = session(system_id=2)
    s.command(3000, (4.0,), 0)
    first = port.commands(3000)
    assert len(first) == 1
    assert first[0].target_system == 2
    assert first[0].target_component == 1
    assert first[0].param1 == 4.0
    s.service(300 * MS, 0, 3)
    cmds = port.commands(3000)
    assert [c.confirmation for c in cmds] == [0, 1]
    port.inject(board.ack(3000, 0))
    s.poll(400 * MS)
    s.service(800 * MS, 0, 3)
    assert len(port.commands(3000)) == 2  # acknowledged: no more resends
    assert s.outcomes[-1].accepted


def test_system_id_zero_refused() -> None:
    with pytest.raises(ValueError, match="broadcast"):
        FcSession("fc1", FakePort(1), 0)


def test_arm_disarm_force_only_for_disarm() -> None:
    s, port, _ = session()
    s.arm(True, 0, force=True)
    s.arm(False, 1, force=True)
    arm, disarm = port.commands(MAV_CMD_COMPONENT_ARM_DISARM)
    assert (arm.param1, arm.param2) == (1.0, 0.0)  # force never applied to arming
    assert (disarm.param1, disarm.param2) == (0.0, FORCE_DISARM_MAGIC)


def test_set_actuators_param7_zero_and_nan_kept() -> None:
    s, port, _ = session()
    s.set_actuators((0.5, -1.0, -1.0, math.nan, math.nan, 0.2), 0)
    (cmd,) = port.commands(MAV_CMD_DO_SET_ACTUATOR)
    assert cmd.param1 == 0.5
    assert cmd.param2 == -1.0
    assert math.isnan(cmd.param4)
    assert math.isnan(cmd.param5)
    assert cmd.param6 == pytest.approx(0.2)
    assert cmd.param7 == 0.0


def test_rpm_interval_requested_when_link_up_and_again_after_reboot() -> None:
    s, port, board = session(rpm_hz=50.0)
    s.service(0, 0, 3)
    assert port.commands(MAV_CMD_SET_MESSAGE_INTERVAL) == []  # link not up yet
    port.inject(board.heartbeat(), board.local_position(60_000, (0, 0, 0), (0, 0, 0)))
    s.poll(10 * MS)
    s.service(10 * MS, 0, 3)
    (req,) = port.commands(MAV_CMD_SET_MESSAGE_INTERVAL)
    assert req.param1 == 339.0
    assert req.param2 == 20_000.0  # 50 Hz in microseconds
    port.inject(board.ack(MAV_CMD_SET_MESSAGE_INTERVAL, 0))
    s.poll(20 * MS)
    s.service(2 * S, 0, 3)
    assert len(port.commands(MAV_CMD_SET_MESSAGE_INTERVAL)) == 1
    # reboot: time_boot_ms goes backwards
    port.inject(board.heartbeat(), board.local_position(500, (0, 0, 0), (0, 0, 0)))
    s.poll(3 * S)
    s.service(3 * S, 0, 3)
    assert s.telemetry.reboots == 1
    assert len(port.commands(MAV_CMD_SET_MESSAGE_INTERVAL)) == 2


def test_telemetry_decoding_and_link_health() -> None:
    s, port, board = session()
    port.inject(board.heartbeat(armed=True), board.raw_rpm(0, 763.94), board.battery(15.25))
    s.poll(0)
    assert s.telemetry.armed
    assert s.telemetry.rpm_rad_s(0, 0, 0.5) == pytest.approx(80.0, rel=1e-4)
    assert s.telemetry.rpm_rad_s(0, 600 * MS, 0.5) is None  # stale
    assert s.telemetry.battery is not None
    assert s.telemetry.battery.voltage_v == pytest.approx(15.25)
    assert s.link_up(1500 * MS)
    assert not s.link_up(1501 * MS)  # "lost" after 1.5 s without the FC's heartbeat


def test_messages_from_another_system_and_companion_heartbeats_ignored() -> None:
    s, port, _ = session(system_id=1)
    other = Board(2)
    port.inject(other.heartbeat(armed=True))
    me_as_companion = Board(1)
    port.inject(me_as_companion.make(me_as_companion.mav.heartbeat_encode(18, 8, 128, 3, 4)))
    s.poll(0)
    assert s.telemetry.heartbeat is None
    assert s.telemetry.ignored_other_system == 1


class _FailingPort(FakePort):
    def drain(self, now_ns: int) -> list[object]:
        from spero_onboard.errors import LinkError

        raise LinkError("fc1: read from '/dev/ttyAMA0' failed: device gone")


def test_a_failed_read_drops_the_port_and_tells_the_owner_without_raising() -> None:
    from spero_onboard.links.port import ClosedPort

    port = _FailingPort(1)
    told: list[str] = []
    s = FcSession("fc1", port, 1)
    s.on_failure = lambda exc: told.append(str(exc))
    assert s.poll(1_000) == []  # the tick goes on
    assert isinstance(s.port, ClosedPort)
    assert port.closed
    assert s.counters.link_failures == 1
    assert told == ["fc1: read from '/dev/ttyAMA0' failed: device gone"]
    assert s.failure is not None
    assert s.poll(2_000) == []  # closed now: nothing in, no second failure
    assert s.counters.link_failures == 1
    s.heartbeat_hz = 1.0
    s.service(3_000_000_000, 0, 3)  # sends go nowhere, without an error
