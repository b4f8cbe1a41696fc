"""Issue 4 end to end: Vicon datagrams over loopback UDP into ``spero-onboard run``, ODOMETRY read back
with pymavlink on two UDP ports (one per FC), the transform checked against an independent
rotation-matrix computation (numpy), a dropout stops all sends and the return raises reset_counter,
TIMESYNC answered. The datagrams are built here with struct from the documented layout (not with
the sim's encoder), so the daemon's decoder is checked independently."""

from __future__ import annotations

import math
import socket
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import free_udp_port
from tests.integration.test_daemon import Peer, _port, start, stop

pytestmark = pytest.mark.integration

ANGLES = (0.4, -0.3, 1.2)  # Vicon X-Y-Z intrinsic, rad
BLOCK = 1024


def vicon_datagram(
    frame: int, objects: list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]
) -> bytes:
    body = struct.pack("<IB", frame, len(objects))
    for name, pos_mm, rot in objects:
        body += struct.pack("<BH", 0, 72) + name.encode().ljust(24, b"\0") + struct.pack("<6d", *pos_mm, *rot)
    return body.ljust(BLOCK, b"\0")


def rx(a: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def ry(b: float) -> np.ndarray:
    return np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])


def rz(c: float) -> np.ndarray:
    return np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])


def quat_matrix(q: Any) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


FLIP = np.diag([1.0, -1.0, -1.0])  # room FLU -> NED world, body FLU -> FRD


def test_vicon_to_odometry_on_both_links_with_dropout_and_timesync(tmp_path: Path) -> None:
    p1, p2 = Peer(free_udp_port(), 1), Peer(free_udp_port(), 2)
    vicon_port = free_udp_port()
    cfg = tmp_path / "e2e.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{vicon_port}"
rate_hz = 50
timeout_s = 0.2
rotor_body = ""
wing_body = ""
[fc1]
url = "udpout:127.0.0.1:{_port(p1)}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{_port(p2)}"
system_id = 2
[daemon]
state_file = "{tmp_path}/state.json"
settle_s = 0.3
"""
    )
    proc = start(cfg)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    frame = 0
    sent_ned: list[np.ndarray] = []

    def send_frames(n: int, occluded: bool = False) -> None:
        """n frames at about 100 Hz (paced by reading both peers with a 10 ms bound)."""
        nonlocal frame
        for _ in range(n):
            frame += 1
            if occluded:
                objs = [("DECOY", (500.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ("SPERO", (0.0,) * 3, (0.0,) * 3)]
            else:
                pos_mm = (1234.5 + 0.2 * frame, -678.9, 1500.0 + 0.1 * math.sin(frame))
                sent_ned.append(np.array([pos_mm[0], -pos_mm[1], -pos_mm[2]]) / 1000.0)
                objs = [("DECOY", (500.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ("SPERO", pos_mm, ANGLES)]
            tx.sendto(vicon_datagram(frame, objs), ("127.0.0.1", vicon_port))
            deadline = time.monotonic() + 0.01
            while time.monotonic() < deadline:
                for p in (p1, p2):
                    p.heartbeat_if_due()
                msg = p1.conn.recv_match(blocking=True, timeout=0.005)
                if msg is not None:
                    p1.received.append(msg)
                p2.pump()

    def odometry(p: Peer) -> list[Any]:
        return [m for m in p.received if m.get_type() == "ODOMETRY"]

    try:
        deadline = time.monotonic() + 20.0  # the daemon starting: until ODOMETRY flows on both links
        while not (odometry(p1) and odometry(p2)) and time.monotonic() < deadline:
            send_frames(10)
        start1, start2 = len(odometry(p1)), len(odometry(p2))
        send_frames(100)  # 1 s
        o1, o2 = odometry(p1), odometry(p2)
        assert len(o1) - start1 >= 30, "ODOMETRY to FC1 at about 50 Hz"
        assert len(o2) - start2 >= 30, "ODOMETRY to FC2 at about 50 Hz"
        to_fc2 = {m.time_usec for m in o2}
        assert all(m.time_usec in to_fc2 for m in o1[start1:-3])  # the same poses to both (last ones in flight)
        expected_r = FLIP @ (rx(ANGLES[0]) @ ry(ANGLES[1]) @ rz(ANGLES[2])) @ FLIP
        for m in o1[-20:]:
            assert m.frame_id == 1  # MAV_FRAME_LOCAL_NED
            assert m.child_frame_id == 12  # MAV_FRAME_BODY_FRD
            assert m.estimator_type == 2  # MAV_ESTIMATOR_TYPE_VISION
            assert m.get_srcSystem() == 1
            assert m.get_srcComponent() == 191
            assert abs(1.0 - float(np.linalg.norm(m.q))) < 1e-5  # PX4 drops |1-|q|| > 1e-5
            np.testing.assert_allclose(quat_matrix(m.q), expected_r, atol=1e-6)
            pos = np.array([m.x, m.y, m.z])
            nearest = min(float(np.linalg.norm(pos - s)) for s in sent_ned)
            assert nearest < 1e-5  # exactly one of the sent poses, in NED
            assert all(math.isnan(v) for v in (m.vx, m.vy, m.vz))  # velocity not estimated
        times = [m.time_usec for m in o1]
        gaps = np.diff(times[-20:])
        assert (gaps >= 10_000).all()  # never closer than 10 ms
        assert 15_000 <= float(np.median(gaps)) <= 25_000  # decimated to ~50 Hz
        reset_before = o1[-1].reset_counter
        # TIMESYNC answered while the stream runs
        p1.conn.mav.timesync_send(0, 555)
        send_frames(5)
        assert [m for m in p1.received if m.get_type() == "TIMESYNC" and m.ts1 == 555 and m.tc1 > 0]
        # dropout: the body occluded (all zeros, as Vicon sends it) -> no more ODOMETRY on either link
        send_frames(5, occluded=True)  # 50 ms: a pose already due may still leave
        n1, n2 = len(odometry(p1)), len(odometry(p2))
        send_frames(50, occluded=True)  # 0.5 s, past the 0.2 s timeout
        assert len(odometry(p1)) == n1
        assert len(odometry(p2)) == n2
        # the return re-acquires with a higher reset_counter
        send_frames(60)
        back1, back2 = odometry(p1)[n1:], odometry(p2)[n2:]
        assert back1, "ODOMETRY resumed on FC1"
        assert back2, "ODOMETRY resumed on FC2"
        assert back1[-1].reset_counter > reset_before
        assert back2[-1].reset_counter == back1[-1].reset_counter
    finally:
        tx.close()
        code, err = stop(proc, (p1, p2))
        p1.close()
        p2.close()
    assert code == 0, err


def test_spoofed_1e42_mm_datagrams_are_rejected_and_the_daemon_flies_on(tmp_path: Path) -> None:
    """Issue 14: 20 spoofed datagrams at 1e42 mm (agreeing with each other, so the old relay took them for a
    jump and crashed packing them as float32) are rejected as outside the room; the daemon keeps relaying."""
    p1, p2 = Peer(free_udp_port(), 1), Peer(free_udp_port(), 2)
    vicon_port = free_udp_port()
    cfg = tmp_path / "spoof.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{vicon_port}"
rotor_body = ""
wing_body = ""
[fc1]
url = "udpout:127.0.0.1:{_port(p1)}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{_port(p2)}"
system_id = 2
[daemon]
state_file = "{tmp_path}/state.json"
settle_s = 0.3
"""
    )
    proc = start(cfg)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    frame = 0

    def send(n: int, pos_mm: tuple[float, float, float]) -> None:
        nonlocal frame
        for _ in range(n):
            frame += 1
            moving = (pos_mm[0] + 0.2 * frame, pos_mm[1], pos_mm[2])  # a live body moves (a still one is frozen)
            tx.sendto(vicon_datagram(frame, [("SPERO", moving, ANGLES)]), ("127.0.0.1", vicon_port))
            deadline = time.monotonic() + 0.01  # about 100 Hz, reading both peers meanwhile
            while time.monotonic() < deadline:
                for p in (p1, p2):
                    p.heartbeat_if_due()
                msg = p1.conn.recv_match(blocking=True, timeout=0.005)
                if msg is not None:
                    p1.received.append(msg)
                p2.pump()

    def odometry() -> list[Any]:
        return [m for m in p1.received if m.get_type() == "ODOMETRY"]

    try:
        deadline = time.monotonic() + 20.0
        while not odometry() and time.monotonic() < deadline:
            send(10, (1200.0, 300.0, 1000.0))
        assert odometry(), "the daemon relays the genuine stream"
        send(20, (1e42, 1e42, 1e42))  # the spoof
        before = len(odometry())
        send(60, (1200.0, 300.0, 1000.0))
        assert proc.poll() is None, "the daemon is still running"
        assert len(odometry()) > before, "and still relays the genuine stream"
        assert all(abs(v) < 100.0 for m in odometry() for v in (m.x, m.y, m.z))  # nothing impossible forwarded
    finally:
        tx.close()
        code, err = stop(proc, (p1, p2))
        p1.close()
        p2.close()
    assert code == 0, err
    assert "OverflowError" not in err
