"""Who the FC links listen to (issue 14, "RC_CHANNELS on UDP links" and "MAVLink signing"), on real loopback
sockets: a datagram is read only from the configured peer (udpout: the board the url names; udpin: the
``peer`` given, or the first sender); RC, arm state and kill only from the FC's system and autopilot
component; with signing, one forged frame with a future timestamp cannot lock the genuine stream out
(pymavlink's own parser can, reproduced here)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import select
import socket
import time
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common

from spero_onboard.app.inputs import RcMapper
from spero_onboard.config.schema import RcConfig
from spero_onboard.links.mavlink_port import MavlinkPort
from spero_onboard.links.session import FcSession
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration

KEY = bytes(range(32))
KILL_ON = [1500, 1500, 1000, 1500, 2000, 1000, 1000, 1000]  # channel 5 (kill) high: PX4's "on"
KILL_OFF = [1500, 1500, 1000, 1500, 1000, 2000, 1000, 1000]  # kill low, arm high


def _frame(system_id: int, component: int, build: Any, key: bytes | None = None, timestamp: int | None = None) -> bytes:
    mav = common.MAVLink(None, srcSystem=system_id, srcComponent=component)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = timestamp if timestamp is not None else int(time.time() * 1e5) - 1_420_070_400 * 100_000
    return bytes(build(mav).pack(mav))


def _rc(us: list[int]) -> Any:
    chans = [*us, *([65535] * (18 - len(us)))]
    return lambda m: m.rc_channels_encode(1000, 18, *chans, 200)


def _heartbeat(status: int) -> Any:
    return lambda m: m.heartbeat_encode(22, 12, 0, 0, status)


def _drain_for(p: MavlinkPort, seconds: float, until: Any = None) -> list[Any]:
    got: list[Any] = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        got += p.drain(time.monotonic_ns())
        if until is not None and until(got, p.counters()):
            return got
        fd = p.fileno()
        if fd is not None:
            select.select([fd], [], [], 0.02)
    if until is not None:
        raise AssertionError(f"condition not met: {[m.get_type() for m in got]}, {dict(p.counters())}")
    return got


def _udp(bind_port: int = 0) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", bind_port))
    return s


def test_udpout_reads_only_the_board_it_sends_to() -> None:
    """A forger on another loopback port speaks as FC2 (system 2, component 1): dropped unread, counted."""
    board = _udp()
    forger = _udp()
    with MavlinkPort("fc2", f"udpout:127.0.0.1:{board.getsockname()[1]}", 2) as p:
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 3), 0)  # the board learns the daemon's address
        _, daemon_addr = board.recvfrom(1024)
        forger.sendto(_frame(2, 1, _heartbeat(7)), daemon_addr)
        board.sendto(_frame(2, 1, _heartbeat(4)), daemon_addr)
        got = _drain_for(p, 3.0, lambda g, c: len(g) >= 1 and c["foreign_sender"] >= 1)
        assert [m.system_status for m in got] == [4]
        assert p.counters()["foreign_sender"] == 1
    board.close()
    forger.close()


def test_udpin_reads_only_the_configured_peer() -> None:
    listen = free_udp_port()
    board, forger = _udp(), _udp()
    peer = f"127.0.0.1:{board.getsockname()[1]}"
    with MavlinkPort("fc1", f"udpin:127.0.0.1:{listen}", 1, peer=peer) as p:
        forger.sendto(_frame(1, 1, _heartbeat(7)), ("127.0.0.1", listen))
        board.sendto(_frame(1, 1, _heartbeat(4)), ("127.0.0.1", listen))
        got = _drain_for(p, 3.0, lambda g, c: len(g) >= 1 and c["foreign_sender"] >= 1)
        assert [m.system_status for m in got] == [4]
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 3), 0)  # our frames go to the peer alone
        board.settimeout(2.0)
        assert board.recvfrom(1024)[0][0] == 0xFD
        forger.setblocking(False)
        with pytest.raises(BlockingIOError):
            forger.recvfrom(1024)
    board.close()
    forger.close()


def test_udpin_without_a_peer_keeps_the_first_sender() -> None:
    listen = free_udp_port()
    board, forger = _udp(), _udp()
    with MavlinkPort("fc1", f"udpin:127.0.0.1:{listen}", 1) as p:
        board.sendto(_frame(1, 1, _heartbeat(4)), ("127.0.0.1", listen))
        _drain_for(p, 3.0, lambda g, _c: len(g) >= 1)
        forger.sendto(_frame(1, 1, _heartbeat(7)), ("127.0.0.1", listen))
        _drain_for(p, 3.0, lambda _g, c: c["foreign_sender"] >= 1)
    board.close()
    forger.close()


def _session(port: MavlinkPort, system_id: int) -> FcSession:
    return FcSession(name=port.name, port=port, system_id=system_id)


def test_a_forged_kill_off_stream_from_another_sender_does_not_hide_the_kill() -> None:
    """The issue's row: FC2 reports the kill switch on while a local forger streams "kill off" as FC2. The
    daemon's RC input shows the kill on every time (before: the forger's newer frame won)."""
    board, forger = _udp(), _udp()
    mapper = RcMapper(RcConfig())
    with MavlinkPort("fc2", f"udpout:127.0.0.1:{board.getsockname()[1]}", 2) as p:
        s = _session(p, 2)
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 3), 0)
        _, daemon_addr = board.recvfrom(1024)
        kills = []
        for _ in range(20):
            board.sendto(_frame(2, 1, _rc(KILL_ON)), daemon_addr)
            for _ in range(5):  # the forger outpaces the board and always speaks last
                forger.sendto(_frame(2, 1, _rc(KILL_OFF)), daemon_addr)
            deadline = time.monotonic() + 2.0
            heard = 6 * (len(kills) + 1)  # the board's frame and the forger's five: read or dropped
            while s.telemetry.messages + p.counters().get("foreign_sender", 0) < heard and time.monotonic() < deadline:
                s.poll(time.monotonic_ns())
                select.select([p.fileno()], [], [], 0.01)
            rc = mapper.map(s.telemetry.rc, time.monotonic_ns())
            kills.append(rc.kill)
        assert all(kills), kills
        assert p.counters()["foreign_sender"] == 100
    board.close()
    forger.close()


def test_rc_and_arm_state_only_from_the_fcs_system_and_autopilot_component() -> None:
    """From the board's own address, frames of another component (a forged "kill off" as component 190)
    or another system never reach the RC input or the armed flag."""
    board = _udp()
    mapper = RcMapper(RcConfig())
    with MavlinkPort("fc2", f"udpout:127.0.0.1:{board.getsockname()[1]}", 2) as p:
        s = _session(p, 2)
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 3), 0)
        _, daemon_addr = board.recvfrom(1024)
        board.sendto(_frame(2, 1, _rc(KILL_ON)), daemon_addr)
        board.sendto(_frame(2, 190, _rc(KILL_OFF)), daemon_addr)
        board.sendto(_frame(7, 1, _rc(KILL_OFF)), daemon_addr)
        board.sendto(_frame(2, 1, lambda m: m.heartbeat_encode(2, 12, 0, 0, 4)), daemon_addr)
        board.sendto(_frame(2, 190, lambda m: m.heartbeat_encode(2, 12, 128, 0, 4)), daemon_addr)  # "armed"
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and s.telemetry.messages + s.telemetry.ignored_other_component < 4:
            s.poll(time.monotonic_ns())
            select.select([p.fileno()], [], [], 0.01)
        assert mapper.map(s.telemetry.rc, time.monotonic_ns()).kill
        assert not s.telemetry.armed
        assert s.telemetry.ignored_other_component == 2
        assert s.telemetry.ignored_other_system == 1
    board.close()


# --- signing --------------------------------------------------------------------------------------------
def _future_forgery() -> bytes:
    """A frame of FC1's stream signed with the wrong key and a timestamp a year ahead."""
    year = 365 * 24 * 3600 * 100_000  # MAVLink signing timestamps count 10 us
    now = int(time.time() * 1e5) - 1_420_070_400 * 100_000
    return _frame(1, 1, _heartbeat(7), key=bytes(32), timestamp=now + year)


def test_pymavlink_alone_is_locked_out_by_one_forged_future_timestamp() -> None:
    """The defect the edge works around, in pymavlink itself: its check records the timestamp first."""
    rx = common.MAVLink(None, srcSystem=255, srcComponent=0)
    rx.signing.secret_key = KEY
    rx.signing.timestamp = int(time.time() * 1e5) - 1_420_070_400 * 100_000
    rx.robust_parsing = True
    genuine = _frame(1, 1, _heartbeat(4), key=KEY)
    assert [m.get_type() for m in rx.parse_buffer(genuine) or []] == ["HEARTBEAT"]
    rx.parse_buffer(_future_forgery())
    later = _frame(1, 1, _heartbeat(5), key=KEY)
    assert [m.get_type() for m in rx.parse_buffer(later) or []] == ["BAD_DATA"]  # the genuine frame rejected


@pytest.mark.parametrize("transport", ["udpin", "udpout"])
def test_signed_link_is_not_locked_out_by_a_forged_future_timestamp(transport: str) -> None:
    board = _udp()
    listen = free_udp_port()
    url = f"udpin:127.0.0.1:{listen}" if transport == "udpin" else f"udpout:127.0.0.1:{board.getsockname()[1]}"
    with MavlinkPort("fc1", url, 1, signing_key=KEY) as p:  # the board is the only sender here
        if transport == "udpout":
            p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 3), 0)
            _, addr = board.recvfrom(1024)
        else:
            addr = ("127.0.0.1", listen)
        board.sendto(_frame(1, 1, _heartbeat(4), key=KEY), addr)
        board.sendto(_future_forgery(), addr)
        for status in (5, 6):
            board.sendto(_frame(1, 1, _heartbeat(status), key=KEY), addr)
        got = _drain_for(p, 3.0, lambda g, _c: len(g) >= 3)
        assert [m.system_status for m in got] == [4, 5, 6]
        assert p.counters()["bad_signature"] == 1
        replayed = _frame(1, 1, _heartbeat(6), key=KEY, timestamp=1)  # an old timestamp: still refused
        board.sendto(replayed, addr)
        _drain_for(p, 3.0, lambda _g, c: c["bad_signature"] >= 2)
    board.close()


def test_signed_link_over_pymavlink_udpout_client() -> None:
    """A pymavlink-signed board (mavutil's own setup_signing) is heard through the verify-first check."""
    listen = free_udp_port()
    with MavlinkPort("fc1", f"udpin:127.0.0.1:{listen}", 1, signing_key=KEY, peer="127.0.0.1") as p:
        signed = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=1, source_component=1)
        signed.setup_signing(KEY, sign_outgoing=True)
        for _ in range(3):
            signed.mav.heartbeat_send(22, 12, 0, 0, 4)
        got = _drain_for(p, 3.0, lambda g, _c: len(g) >= 3)
        assert all(m.system_status == 4 for m in got)
        signed.close()


def test_a_foreign_flood_does_not_use_up_the_boards_drain() -> None:
    """A forger's 1,000 datagrams queued ahead of the board's one: a single drain still reads the board's frame
    (foreign datagrams are dropped unread on a budget of their own; before, 64 of them ended the drain)."""
    from spero_onboard.links.mavlink_port import MAX_DATAGRAMS_PER_DRAIN, MAX_FOREIGN_DATAGRAMS_PER_DRAIN

    n = 1000
    assert MAX_DATAGRAMS_PER_DRAIN < n < MAX_FOREIGN_DATAGRAMS_PER_DRAIN
    board, forger = _udp(), _udp()
    forger.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    with MavlinkPort("fc2", f"udpout:127.0.0.1:{board.getsockname()[1]}", 2) as p:
        sock = p._conn.port
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)  # room for the whole flood, queued
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 3), 0)
        _, daemon_addr = board.recvfrom(1024)
        forged = _frame(2, 1, _heartbeat(7))
        for _ in range(n):
            forger.sendto(forged, daemon_addr)
        board.sendto(_frame(2, 1, _heartbeat(4)), daemon_addr)
        queued = n + 1
        select.select([p.fileno()], [], [], 2.0)
        got = p.drain(time.monotonic_ns())  # one drain, as one tick
        later: list[Any] = []
        while select.select([p.fileno()], [], [], 0)[0]:
            later += p.drain(time.monotonic_ns())
        assert p.counters()["foreign_sender"] + len(got) + len(later) == queued, "the kernel dropped some"
        assert [m.system_status for m in got] == [4]  # before: [] (the board's frame waited behind 64 forged)
        assert p.counters()["foreign_sender"] == n
    board.close()
    forger.close()
