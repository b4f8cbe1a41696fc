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


def test_a_garbage_flood_is_read_in_bounded_drains_and_a_genuine_frame_still_arrives() -> None:
    """Issue 16: a drain reads at most MAX_DATAGRAMS_PER_DRAIN datagrams and gives pymavlink's byte parser at
    most SLOW_BYTES_PER_DRAIN bytes (the rest of the garbage is dropped unparsed, counted); whole frames still
    come through, in a later drain. Counted drains, no clock."""
    import random

    from spero_onboard.links.mavlink_port import MAX_DATAGRAMS_PER_DRAIN, SLOW_BYTES_PER_DRAIN

    board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    board.bind(("127.0.0.1", free_udp_port()))
    rng = random.Random(16)
    garbage = [bytes([rng.randrange(256) & 0xF0]) + rng.randbytes(255) for _ in range(120)]  # never a 0xFD start
    try:
        with MavlinkPort("fc1", f"udpout:127.0.0.1:{board.getsockname()[1]}", 1) as p:
            p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 0), 0)
            _, addr = board.recvfrom(1024)
            for g in garbage:
                board.sendto(g, addr)
            board.sendto(_frames(1)[0], addr)  # the 121st datagram: genuine
            assert select.select([p.fileno()], [], [], 5.0)[0]
            first = p.drain(1)  # what pymavlink makes of garbage (BAD_DATA, unknown ids) but not the frame
            assert "NAMED_VALUE_FLOAT" not in [m.get_type() for m in first]
            parsed_slowly = SLOW_BYTES_PER_DRAIN // 256
            assert p.counters()["flood_dropped"] == MAX_DATAGRAMS_PER_DRAIN - parsed_slowly
            second = p.drain(2)  # datagrams 65..121
            assert [m.get_type() for m in second if m.get_type() == "NAMED_VALUE_FLOAT"] == ["NAMED_VALUE_FLOAT"]
            assert p.counters()["flood_dropped"] == 120 - 2 * parsed_slowly
    finally:
        board.close()
