"""Vicon datagrams -> loopback UDP -> ViconSource + MocapRelay -> ODOMETRY through pymavlink to two UDP
ports (one per FC), read back with pymavlink and checked against independent rotation matrices."""

from __future__ import annotations

import math
import os
import select
import socket
import struct
from collections.abc import Iterator

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
import itertools

from pymavlink import mavutil

from spero_onboard.core.clock import ManualClock
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.vicon import ViconSource
from spero_onboard.relay import MocapRelay, odometry_message
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration

MS = 1_000_000


def vicon_datagram(frame: int, objects: list[tuple[str, tuple[float, ...], tuple[float, ...]]]) -> bytes:
    out = struct.pack("<IB", frame, len(objects))
    for name, pos_mm, rot in objects:
        out += struct.pack("<BH", 0, 72) + name.encode().ljust(24, b"\0") + struct.pack("<6d", *pos_mm, *rot)
    return out.ljust(1024, b"\0")


def rot_xyz(a: float, b: float, c: float) -> np.ndarray:
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz


def quat_to_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class Rig:
    def __init__(self) -> None:
        vport = free_udp_port()
        self.cfg = MocapConfig(body="SPERO", listen=f"127.0.0.1:{vport}", rate_hz=50.0)
        self.source = ViconSource(self.cfg)
        self.relay = MocapRelay(self.cfg)
        self.clock = ManualClock(1_000_000_000)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vicon_addr = ("127.0.0.1", vport)
        ports = [free_udp_port(), free_udp_port()]
        self.fc_rx = [
            mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=s)
            for p, s in zip(ports, (1, 2), strict=True)
        ]
        self.fc_tx = [
            mavutil.mavlink_connection(f"udpout:127.0.0.1:{p}", source_system=s, source_component=191)
            for p, s in zip(ports, (1, 2), strict=True)
        ]

    def tick(self, datagrams: list[bytes]) -> int:
        """Send datagrams, wait until all are read, run one relay tick at +10 ms; returns the sends."""
        self.clock.advance_s(0.01)
        target = self.source.counters()["datagrams"] + len(datagrams)
        for d in datagrams:
            self.tx.sendto(d, self.vicon_addr)
        samples = []
        while self.source.counters()["datagrams"] < target:
            r, _, _ = select.select([self.source.fileno()], [], [], 2.0)
            assert r, "datagram did not arrive on loopback"
            samples += self.source.poll(self.clock.monotonic_ns())
        out = self.relay.ingest(samples, self.clock.monotonic_ns())
        for odo in out:
            for tx in self.fc_tx:
                tx.mav.send(odometry_message(tx.mav, odo))
        return len(out)

    def close(self) -> None:
        self.source.close()
        self.tx.close()
        for c in (*self.fc_rx, *self.fc_tx):
            c.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    yield r
    r.close()


def recv_odometry(conn: object, n: int) -> list[object]:
    out = []
    for _ in range(n):
        m = conn.recv_match(type="ODOMETRY", blocking=True, timeout=2.0)  # type: ignore[attr-defined]
        assert m is not None, "ODOMETRY did not arrive"
        out.append(m)
    return out


def test_vicon_to_odometry_on_both_fcs(rig: Rig) -> None:
    angles = (0.3, -0.2, 1.1)
    pos_mm = (1500.0, -250.0, 1200.0)
    sent = 0
    for k in range(20):
        d = vicon_datagram(
            5000 + k,
            [("wand", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)), ("SPERO", (pos_mm[0] + k, pos_mm[1], pos_mm[2]), angles)],
        )
        sent += rig.tick([d])
    assert sent == 10  # 100 Hz in, 50 Hz out
    expected_r = np.diag([1.0, -1.0, -1.0]) @ rot_xyz(*angles) @ np.diag([1.0, -1.0, -1.0])
    for conn, sysid in zip(rig.fc_rx, (1, 2), strict=True):
        msgs = recv_odometry(conn, sent)
        for m in msgs:
            assert m.get_srcSystem() == sysid  # type: ignore[attr-defined]
            assert m.get_srcComponent() == 191  # type: ignore[attr-defined]
            assert m.frame_id == mavutil.mavlink.MAV_FRAME_LOCAL_NED  # type: ignore[attr-defined]
            assert m.child_frame_id == mavutil.mavlink.MAV_FRAME_BODY_FRD  # type: ignore[attr-defined]
            assert m.estimator_type == mavutil.mavlink.MAV_ESTIMATOR_TYPE_VISION  # type: ignore[attr-defined]
            q = m.q  # type: ignore[attr-defined]
            assert abs(1.0 - math.sqrt(sum(v * v for v in q))) < 1e-5  # float32 on the wire
            np.testing.assert_allclose(quat_to_matrix(*q), expected_r, atol=1e-6)
            assert m.y == pytest.approx(0.25, abs=1e-6)  # type: ignore[attr-defined]
            assert m.z == pytest.approx(-1.2, abs=1e-6)  # type: ignore[attr-defined]
            assert math.isnan(m.vx)
            assert math.isnan(m.pose_covariance[0])
            assert m.reset_counter == 0  # type: ignore[attr-defined]
        xs = [m.x for m in msgs]  # type: ignore[attr-defined]
        assert xs == pytest.approx([1.5 + 0.002 * i for i in range(sent)], abs=1e-6)
        stamps = [m.time_usec for m in msgs]  # type: ignore[attr-defined]
        assert all(b - a == 20_000 for a, b in itertools.pairwise(stamps))


def test_dropout_stops_sends_and_return_raises_reset_counter(rig: Rig) -> None:
    def dg(k: int) -> bytes:
        return vicon_datagram(k, [("SPERO", (1000.0, 0.0, 500.0), (0.0, 0.0, 0.001 * k))])

    before = 0
    for k in range(10):
        before += rig.tick([dg(k)])
    for _ in range(40):  # 0.4 s without datagrams
        assert rig.tick([]) == 0
    assert not rig.relay.health(rig.clock.monotonic_ns()).healthy
    after = 0
    for k in range(50, 60):
        after += rig.tick([dg(k)])
    for conn in rig.fc_rx:
        msgs = recv_odometry(conn, before + after)
        counters = [m.reset_counter for m in msgs]  # type: ignore[attr-defined]
        assert counters == [0] * before + [1] * after
        gaps = [(b.time_usec - a.time_usec) for a, b in itertools.pairwise(msgs)]  # type: ignore[attr-defined]
        assert max(gaps) >= 400_000  # the dropout is a gap, nothing re-sent in between
        assert conn.recv_match(type="ODOMETRY", blocking=False) is None  # type: ignore[attr-defined]


def test_garbage_datagram_is_counted_not_fatal(rig: Rig) -> None:
    rig.tx.sendto(b"\x01\x00\x00\x00\x05garbage", rig.vicon_addr)
    select.select([rig.source.fileno()], [], [], 2.0)
    assert rig.source.poll(0) == []
    assert rig.source.counters()["decode_error"] == 1


def test_timesync_requests_answered_on_the_relay_clock(rig: Rig) -> None:
    from spero_onboard.relay import timesync_reply

    fc, daemon = rig.fc_rx[0], rig.fc_tx[0]  # the FC listens (udpin); the daemon's link sends first
    daemon.mav.heartbeat_send(18, 8, 0, 0, 0)
    assert fc.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0) is not None
    fc.mav.timesync_send(0, 424242)  # the FC's request
    fc.mav.timesync_send(99, 7)  # an answer to someone: must not be answered again
    answered = 0
    for _ in range(2):
        m = daemon.recv_match(type="TIMESYNC", blocking=True, timeout=2.0)
        assert m is not None
        reply = timesync_reply(m.tc1, m.ts1, rig.clock.monotonic_ns())
        if reply is not None:
            daemon.mav.timesync_send(*reply)
            answered += 1
    assert answered == 1
    back = fc.recv_match(type="TIMESYNC", blocking=True, timeout=2.0)
    assert back is not None
    assert (back.tc1, back.ts1) == (rig.clock.monotonic_ns(), 424242)
    assert back.get_srcComponent() == 191
