"""MavlinkPort's UDP drain with several datagrams queued: one drain reads them all, in order (the drain
asks poll(0) between datagrams instead of ending on EAGAIN), and an empty socket ends it at once."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import select
import socket

import pytest
from pymavlink.dialects.v20 import common

from spero_onboard.links.mavlink_port import MavlinkPort
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration


def test_one_drain_reads_every_queued_datagram_in_order() -> None:
    board_port = free_udp_port()
    board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    board.bind(("127.0.0.1", board_port))
    tx = common.MAVLink(None, srcSystem=1, srcComponent=1)
    with MavlinkPort("fc1", f"udpout:127.0.0.1:{board_port}", 1) as p:
        p.send(p.mav.heartbeat_encode(18, 8, 0, 0, 0), 0)  # the board learns the port's address
        _, addr = board.recvfrom(1024)
        assert p.drain(1) == []  # nothing queued
        frames = [tx.named_value_float_encode(i, b"v%d" % i, float(i)).pack(tx) for i in range(5)]
        for d in (frames[0], frames[1] + frames[2], frames[3], frames[4]):
            board.sendto(d, addr)
        fd = p.fileno()
        assert fd is not None
        assert select.select([fd], [], [], 2.0)[0]  # loopback: all four are queued by now
        got = p.drain(2)
        assert [m.name for m in got] == ["v0", "v1", "v2", "v3", "v4"]
        assert p.counters()["rx"] == 5
        assert p.drain(3) == []
    board.close()
