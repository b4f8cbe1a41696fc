"""The pymavlink edge over real loopback UDP: identity, FrameLog hook both ways, MAVLink 2 signing
(unsigned and badly signed frames dropped and counted), bad CRC counted, never raising."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import socket
import time
from typing import Any

import pytest
from pymavlink import mavutil

from spero_onboard.links.mavlink_port import MavlinkPort, load_signing_key
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration

KEY = bytes(range(32))


class Recorder:
    def __init__(self) -> None:
        self.frames: list[tuple[str, str, int, bytes]] = []

    def record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None:
        self.frames.append((direction, link, t_ns, raw))


def _board(port: int) -> Any:
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)


def _drain_until(p: MavlinkPort, pred: Any, timeout_s: float = 3.0) -> list[Any]:
    got: list[Any] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got += p.drain(time.monotonic_ns())
        if pred(got, p.counters()):
            return got
        select_wait(p)
    raise AssertionError(f"condition not met; got {[m.get_type() for m in got]}, counters {dict(p.counters())}")


def select_wait(p: MavlinkPort) -> None:
    import select

    fd = p.fileno()
    if fd is not None:
        select.select([fd], [], [], 0.02)


def _board_receive(board: Any, kind: str, timeout_s: float = 3.0) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = board.recv_match(type=kind, blocking=True, timeout=0.05)
        if m is not None:
            return m
    raise AssertionError(f"board got no {kind}")


def test_identity_and_frame_log_both_ways() -> None:
    port = free_udp_port()
    board = _board(port)
    log = Recorder()
    with MavlinkPort("fc1", f"udpout:127.0.0.1:{port}", 1, frame_log=log) as p:
        p.send(p.mav.heartbeat_encode(18, 8, 0, 3, 4), 111)
        hb = _board_receive(board, "HEARTBEAT")
        assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.type) == (1, 191, 18)
        assert hb.get_header().mlen > 0
        board.mav.heartbeat_send(22, 12, 0, 0, 3)
        (msg,) = _drain_until(p, lambda got, _: len(got) >= 1)
        assert msg.get_type() == "HEARTBEAT"
    assert [f[0] for f in log.frames] == ["out", "in"]
    assert log.frames[0][2] == 111
    assert log.frames[0][3][0] == 0xFD  # MAVLink 2 magic
    assert log.frames[1][3] == bytes(msg.get_msgbuf())
    board.close()


def test_bad_crc_counted_and_dropped() -> None:
    port = free_udp_port()
    with MavlinkPort("fc1", f"udpin:127.0.0.1:{port}", 1, peer="127.0.0.1") as p:  # any port of that host
        sender = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        good = sender.mav.heartbeat_encode(22, 12, 0, 0, 3).pack(sender.mav)
        bad = bytearray(good)
        bad[-1] ^= 0xFF
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.sendto(bytes(bad), ("127.0.0.1", port))
        raw.sendto(good, ("127.0.0.1", port))
        got = _drain_until(p, lambda g, c: len(g) >= 1 and c["bad_crc"] >= 1)
        assert [m.get_type() for m in got] == ["HEARTBEAT"]
        raw.close()
        sender.close()


def test_signing_drops_and_counts_unsigned_and_badly_signed() -> None:
    port = free_udp_port()
    log = Recorder()
    with MavlinkPort("fc1", f"udpin:127.0.0.1:{port}", 1, signing_key=KEY, frame_log=log, peer="127.0.0.1") as p:
        unsigned = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        unsigned.mav.heartbeat_send(22, 12, 0, 0, 3)
        wrong = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        wrong.setup_signing(bytes(32), sign_outgoing=True)
        wrong.mav.heartbeat_send(22, 12, 0, 0, 3)
        signed = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        signed.setup_signing(KEY, sign_outgoing=True)
        signed.mav.heartbeat_send(22, 12, 0, 0, 4)
        got = _drain_until(p, lambda g, c: len(g) >= 1 and c["unsigned"] >= 1 and c["bad_signature"] >= 1)
        assert [m.system_status for m in got] == [4]  # only the correctly signed one
        # and what we send is signed (incompat flag 0x01 set)
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 4), 0)
        out = [f[3] for f in log.frames if f[0] == "out"][-1]
        assert out[0] == 0xFD
        assert out[2] & 0x01  # MAVLINK_IFLAG_SIGNED
        assert len(out) == 10 + 9 + 2 + 13  # header, HEARTBEAT payload, CRC, signature
        for c in (unsigned, wrong, signed):
            c.close()


def test_signing_key_file_forms(tmp_path: Any) -> None:
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexed = tmp_path / "hex.key"
    hexed.write_text(KEY.hex() + "\n")
    assert load_signing_key(str(raw)) == KEY
    assert load_signing_key(str(hexed)) == KEY
    short = tmp_path / "short.key"
    short.write_bytes(b"abc")
    with pytest.raises(Exception, match="32 raw bytes or 64 hex"):
        load_signing_key(str(short))
