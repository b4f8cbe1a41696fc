"""The systemd watchdog, played by the test: `spero-onboard run` as a process with NOTIFY_SOCKET pointing at a
datagram socket the test owns. READY arrives once the daemon is in control, WATCHDOG=1 while its loop ticks,
none while the process is stopped (a hung daemon: what systemd's WatchdogSec catches), and again after.

The watchdog is a wall-clock mechanism by definition, so this test waits on its own socket with bounded
timeouts (never a bare sleep): the windows are multiples of the interval the test asks for (WATCHDOG_USEC).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import free_udp_port
from tests.integration.test_daemon import ROOT, write_config

pytestmark = pytest.mark.integration
WATCHDOG_S = 0.4


def _collect(sock: socket.socket, window_s: float) -> list[str]:
    """Every notification that arrives within ``window_s`` (bounded wait on the test's own socket)."""
    out: list[str] = []
    deadline = time.monotonic() + window_s
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            out.append(sock.recv(4096).decode())
        except TimeoutError:
            break
    return out


def _wait_for(sock: socket.socket, needle: str, timeout_s: float) -> list[str]:
    seen: list[str] = []
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            msg = sock.recv(4096).decode()
        except TimeoutError:
            break
        seen.append(msg)
        if needle in msg:
            return seen
    raise AssertionError(f"no {needle!r} from the daemon within {timeout_s} s; got {seen}")


def test_watchdog_fed_while_ticking_and_silent_while_hung(tmp_path: Path) -> None:
    sock_path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(sock_path)
    config = write_config(tmp_path, free_udp_port(), free_udp_port())
    env = dict(os.environ, NOTIFY_SOCKET=sock_path, WATCHDOG_USEC=str(int(WATCHDOG_S * 1e6)))
    env.pop("WATCHDOG_PID", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "spero_onboard", "run", "--config", str(config)],
        cwd=ROOT, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        # no boards answer: the daemon still takes control after its settle window and says READY
        seen = _wait_for(sock, "READY=1", timeout_s=30.0)
        assert any("STATUS=" in m for m in seen)
        fed = [m for m in _collect(sock, 4 * WATCHDOG_S) if "WATCHDOG=1" in m]
        assert len(fed) >= 4  # fed at half the interval while the loop ticks
        proc.send_signal(signal.SIGSTOP)  # process alive, loop stopped
        _collect(sock, 0.05)  # what was already in flight
        hung = [m for m in _collect(sock, 3 * WATCHDOG_S) if "WATCHDOG=1" in m]
        assert hung == []  # systemd would now kill and restart it
        proc.send_signal(signal.SIGCONT)
        _wait_for(sock, "WATCHDOG=1", timeout_s=5.0)
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        sock.close()
    assert proc.returncode == 0  # SIGTERM while disarmed: a clean stop
