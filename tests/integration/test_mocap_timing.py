"""Issue 16, event-driven mocap, against ``spero-onboard run`` in lockstep over loopback (the sim's clock, so
nothing here depends on the machine's speed):

- a Vicon datagram that arrives between two ticks (the sim's ``SPAT`` mark) is relayed as ODOMETRY to both
  boards before the next tick, stamped with its own arrival time (not the tick's), and the daemon answers
  ``SPAK`` only once that ODOMETRY is in the boards' sockets;
- frames bunched by the link (arriving 0.2 ms apart) never break the 10 ms spacing on capture stamps, and a
  frame due but within 10 ms of the last send goes out with the next tick.
"""

from __future__ import annotations

import itertools
import os
import socket
import struct
import time
from pathlib import Path
from typing import Any

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink

from sim.vicon import ViconObject, encode_frame
from tests.conftest import free_udp_port
from tests.integration.test_daemon import start, stop

pytestmark = pytest.mark.integration

MS = 1_000_000


class Board:
    """A board's socket: what the daemon sends it (ODOMETRY and the rest), read without blocking."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def take(self, kind: str = "ODOMETRY") -> list[Any]:
        out = []
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                return out
            out += [m for m in self.parser.parse_buffer(data) or [] if m.get_type() == kind]


class Lockstep:
    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.seq = 0

    def ask(self, magic: bytes, t_ns: int) -> bool:
        """Send SPTK or SPAT for ``t_ns``; True when its answer (SPDN / SPAK) came (False: not yet up)."""
        self.seq += 1
        body = struct.pack("<QI", t_ns, self.seq)
        self.sock.sendto(magic + body, self.addr)
        want = (b"SPDN" if magic == b"SPTK" else b"SPAK") + body
        while True:
            try:
                data, _ = self.sock.recvfrom(64)
            except TimeoutError:
                return False
            if data == want:
                return True


def vicon(frame: int, x_m: float) -> bytes:
    (d,) = encode_frame(frame, [ViconObject("SPERO", (x_m * 1e3, 200.0, 1000.0), (0.0, 0.0, 0.1))], 256)
    return d


def _daemon(tmp_path: Path, boards: tuple[Board, Board], vicon_port: int, tick_port: int, rate_hz: int) -> Path:
    cfg = tmp_path / "timing.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{vicon_port}"
rate_hz = {rate_hz}
rotor_body = ""
wing_body = ""
[fc1]
url = "udpout:127.0.0.1:{boards[0].port}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{boards[1].port}"
system_id = 2
[daemon]
state_file = "{tmp_path}/state.json"
log_dir = "{tmp_path}/logs"
settle_s = 0.2
[sim]
lockstep = "127.0.0.1:{tick_port}"
"""
    )
    return cfg


def _up(ls: Lockstep, t_ns: int) -> None:
    deadline = time.monotonic() + 30.0
    while not ls.ask(b"SPTK", t_ns):
        assert time.monotonic() < deadline, "the daemon did not answer its first tick"


def test_a_datagram_between_two_ticks_is_relayed_at_its_own_arrival_time(tmp_path: Path) -> None:
    boards = (Board(), Board())
    vicon_port, tick_port = free_udp_port(), free_udp_port()
    proc = start(_daemon(tmp_path, boards, vicon_port, tick_port, rate_hz=100))
    ls = Lockstep(tick_port)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        t0 = 1_000 * MS
        _up(ls, t0)
        for b in boards:
            b.take()
        stamps = []
        for k in range(1, 6):
            t_tick = t0 + k * 10 * MS
            t_arrival = t_tick - 7 * MS  # 3 ms after the previous tick
            tx.sendto(vicon(k, 1.0 + 0.001 * k), ("127.0.0.1", vicon_port))
            assert ls.ask(b"SPAT", t_arrival)
            got = [b.take() for b in boards]  # before the next tick: relayed as it arrived
            assert [len(g) for g in got] == [1, 1], f"frame {k}: ODOMETRY on both boards before the next tick"
            assert got[0][0].time_usec == got[1][0].time_usec == t_arrival // 1000
            stamps.append(got[0][0].time_usec)
            assert ls.ask(b"SPTK", t_tick)
            assert [b.take() for b in boards] == [[], []]  # and nothing more at the tick
        assert stamps == [(t0 + k * 10 * MS - 7 * MS) // 1000 for k in range(1, 6)]
    finally:
        code, err = stop(proc, ())
        for s in (tx, ls.sock, boards[0].sock, boards[1].sock):
            s.close()
    assert code == 0, err


def test_bunched_frames_keep_10_ms_between_odometry_capture_stamps(tmp_path: Path) -> None:
    boards = (Board(), Board())
    vicon_port, tick_port = free_udp_port(), free_udp_port()
    proc = start(_daemon(tmp_path, boards, vicon_port, tick_port, rate_hz=100))
    ls = Lockstep(tick_port)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        t0 = 1_000 * MS
        _up(ls, t0)
        for b in boards:
            b.take()
        sent: list[int] = []
        frame = 0
        t = t0
        for k in range(1, 21):
            t_tick = t0 + k * 10 * MS
            # WiFi bunching: every other tick two frames arrive 0.2 ms apart (one of them 10 ms late)
            arrivals = [t_tick - 5 * MS] if k % 2 else [t_tick - 5 * MS, t_tick - 5 * MS + 200_000]
            for t in arrivals:
                frame += 1
                tx.sendto(vicon(frame, 1.0 + 0.001 * frame), ("127.0.0.1", vicon_port))
                assert ls.ask(b"SPAT", t)
                sent += [m.time_usec for m in boards[0].take()]
            assert ls.ask(b"SPTK", t_tick)
            sent += [m.time_usec for m in boards[0].take()]
        gaps = [b - a for a, b in itertools.pairwise(sent)]
        assert len(sent) >= 15
        assert min(gaps) >= 10_000, gaps  # capture stamps (us) never closer than PX4's 10 ms
    finally:
        code, err = stop(proc, ())
        for s in (tx, ls.sock, boards[0].sock, boards[1].sock):
            s.close()
    assert code == 0, err
