"""``spero-onboard mocap probe`` as a process: Vicon datagrams over loopback in, the transformed pose out."""

from __future__ import annotations

import math
import select
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def datagram(frame: int) -> bytes:
    rot = (0.0, 0.0, math.radians(-90.0) + 1e-6 * frame)  # nose turned 90 deg right in the room
    body = struct.pack("<IB", frame, 1) + struct.pack("<BH", 0, 72) + b"SPERO".ljust(24, b"\0")
    body += struct.pack("<6d", 1500.0, -250.0, 1200.0, *rot)
    return body.ljust(1024, b"\0")


def test_probe_prints_transformed_pose_and_exits_0(tmp_path: Path) -> None:
    port = free_udp_port()
    cfg = tmp_path / "probe.toml"
    cfg.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{port}"
[fc1]
url = "udpout:127.0.0.1:{free_udp_port()}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{free_udp_port()}"
system_id = 2
"""
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "spero_onboard",
            "mocap",
            "probe",
            "--config",
            str(cfg),
            "--count",
            "40",
            "--interval",
            "0.05",
            "--duration",
            "30",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    out: list[str] = []
    frame = 0
    deadline = time.monotonic() + 60.0
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            frame += 1
            tx.sendto(datagram(frame), ("127.0.0.1", port))
            r, _, _ = select.select([proc.stdout], [], [], 0.01)  # paces the stream at about 100 Hz
            if r:
                out.append(proc.stdout.readline())
        rest, err = proc.communicate(timeout=30)
    finally:
        tx.close()
        if proc.poll() is None:
            proc.kill()
    text = "".join(out) + rest
    assert proc.returncode == 0, err
    assert "SPERO: N  +1.500 E  +0.250 D  -1.200 m" in text
    assert "yaw   +90.0 deg" in text  # turned right = positive NED yaw
    assert "healthy" in text
