"""MavlinkPort's UDP drain: several frames in one datagram come out in order, each logged once; a frame
with a bad CRC between good ones is counted and the good ones still come through."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import common

from spero_onboard.links.mavlink_port import MavlinkPort
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration


class Recorder:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None:
        self.frames.append(raw)


def _frames(n: int) -> list[bytes]:
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    return [mav.named_value_float_encode(i, b"v%d" % i, float(i)).pack(mav) for i in range(n)]


def test_frames_of_one_datagram_in_order_and_a_bad_crc_counted() -> None:
    board_port = free_udp_port()
    board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    board.bind(("127.0.0.1", board_port))
    rec = Recorder()
    with MavlinkPort("fc1", f"udpout:127.0.0.1:{board_port}", 1, frame_log=rec) as p:
        # the board learns the port's address from its first frame, as a PX4 on udpout would
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 0), 0)
        _, addr = board.recvfrom(1024)
        good = _frames(4)
        bad = bytearray(good[2])
        bad[-1] ^= 0xFF  # CRC broken
        board.sendto(good[0] + good[1] + bytes(bad) + good[3], addr)
        got: list[object] = []
        deadline = time.monotonic() + 3.0
        while len(got) < 3 and time.monotonic() < deadline:
            select.select([p.fileno()], [], [], 0.05)
            got += p.drain(1)
        names = [m.name for m in got]  # type: ignore[attr-defined]
        assert names == ["v0", "v1", "v3"]
        assert p.counters()["bad_crc"] == 1
        assert p.counters()["rx"] == 3
        assert rec.frames[1:] == [good[0], good[1], good[3]]  # logged once each, raw bytes (after the heartbeat out)
    board.close()
