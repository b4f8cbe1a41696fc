"""The UDP drain's inline fast path (``MavlinkPort._drain_udp``: a datagram the fast path takes whole is accepted
without the generic per-frame loop) against the same drain with the fast path off, where every byte goes through
pymavlink's own ``parse_char``: over random datagrams on real loopback sockets (whole frames of every message type,
broken CRCs, flipped bytes, cuts, signed and unknown flags, MAVLink 1, garbage before a frame, several frames in
one datagram) both give the same messages, link counters, frame log and parser state."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import socket
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common

from spero_onboard.links.mavlink_port import MavlinkPort
from tests.conftest import free_udp_port
from tests.unit.test_links_mav2_fast import _describe, _state, frames

pytestmark = pytest.mark.integration

_SENTINEL = bytes(common.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(common.MAVLink(None, 42, 42)))


class _Log:
    def __init__(self) -> None:
        self.frames: list[tuple[str, str, int, bytes]] = []

    def record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None:
        self.frames.append((direction, link, t_ns, bytes(raw)))


def _drain_all(port: MavlinkPort) -> list[Any]:
    """Drain until the sentinel heartbeat (the last datagram sent) is in: every datagram before it was read."""
    got: list[Any] = []
    for _ in range(200):
        got += port.drain(7)
        if got and got[-1].get_srcSystem() == 42:
            return got[:-1]
        sock = port._conn.port
        sock.settimeout(0.05)
        try:
            sock.recv(1, socket.MSG_PEEK)
        except TimeoutError:
            pass
        finally:
            sock.setblocking(False)
    raise AssertionError("the sentinel never arrived")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(frames(), min_size=1, max_size=4).map(b"".join), min_size=1, max_size=4))
def test_the_inline_fast_drain_gives_what_pymavlink_gives(datagrams: list[bytes]) -> None:
    # the reference parses every byte with pymavlink, against the drain's budget for that parser
    assume(sum(len(d) for d in datagrams) < 3500)
    results = []
    for fast in (True, False):
        log = _Log()
        port_no = free_udp_port()
        with MavlinkPort("fc1", f"udpin:127.0.0.1:{port_no}", 1, frame_log=log, peer="127.0.0.1") as port:
            if not fast:
                port._fast = None
            tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                for d in [*datagrams, _SENTINEL]:
                    tx.sendto(d, ("127.0.0.1", port_no))
                msgs = _drain_all(port)
            finally:
                tx.close()
            counters = dict(port.counters())
            counters["rx"] -= 1  # the sentinel
            results.append(([_describe((m, 0)) for m in msgs], counters, log.frames[:-1], _state(port._conn.mav)))
    assert results[0] == results[1]
