"""The systemd unit is accepted by systemd-analyze, and the notify protocol is spoken correctly on a
socket the test owns (READY, STATUS, WATCHDOG at half the interval, only while healthy)."""

from __future__ import annotations

import shutil
import socket
import subprocess
from pathlib import Path

import pytest

from spero_onboard.app.notify import Notifier

pytestmark = pytest.mark.unit
UNIT = Path(__file__).resolve().parents[2] / "systemd" / "spero-onboard.service"


def _recv_all(sock: socket.socket) -> list[str]:
    out = []
    sock.setblocking(False)
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except BlockingIOError:
            return out


@pytest.fixture
def notify_socket(tmp_path: Path) -> tuple[socket.socket, str]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    yield sock, path
    sock.close()


def test_ready_status_and_watchdog_on_our_socket(notify_socket: tuple[socket.socket, str]) -> None:
    sock, path = notify_socket
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.enabled
    assert n.watchdog_interval_s == 2.0
    assert n.ready("state DISARMED")
    assert n.status("state VTOL")
    # the watchdog is fed at half the interval: at 0 s and at 1 s, not in between
    pings = [n.tick_healthy(t) for t in (0.0, 0.3, 0.9, 1.0, 1.5, 2.0)]
    assert pings == [True, False, False, True, False, True]
    msgs = _recv_all(sock)
    assert msgs[0] == "READY=1\nSTATUS=state DISARMED"
    assert msgs[1] == "STATUS=state VTOL"
    assert msgs[2:] == ["WATCHDOG=1"] * 3
    n.close()


def test_no_watchdog_when_the_loop_stops_calling(notify_socket: tuple[socket.socket, str]) -> None:
    sock, path = notify_socket
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000"})
    n.tick_healthy(0.0)
    # a hung loop makes no calls; nothing more arrives however long systemd waits
    assert _recv_all(sock) == ["WATCHDOG=1"]
    n.close()


def test_watchdog_for_another_pid_is_ignored(notify_socket: tuple[socket.socket, str]) -> None:
    _sock, path = notify_socket
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"})
    assert n.watchdog_interval_s is None
    assert not n.tick_healthy(0.0)


def test_without_notify_socket_everything_is_a_no_op() -> None:
    n = Notifier({})
    assert not n.enabled
    assert not n.ready("x")
    assert not n.tick_healthy(0.0)


def test_a_vanished_systemd_never_raises(tmp_path: Path) -> None:
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert not n.ready("x")
    assert n.errors == 1
    n.close()


def test_systemd_analyze_verifies_the_unit(tmp_path: Path) -> None:
    exe = shutil.which("systemd-analyze")
    assert exe is not None, "systemd-analyze is missing: .ci/run installs Debian's systemd package"
    # verify resolves ExecStart: point it at an executable that exists here, keep everything else
    unit = tmp_path / "spero-onboard.service"
    text = UNIT.read_text()
    assert "ExecStart=/opt/spero-onboard/venv/bin/spero-onboard run --config" in text
    unit.write_text(text.replace("/opt/spero-onboard/venv/bin/spero-onboard", shutil.which("true") or "/bin/true"))
    proc = subprocess.run([exe, "verify", str(unit)], capture_output=True, text=True, check=False)
    # warnings (unknown keys, bad values) name the unit even when the exit status is 0
    problems = [line for line in (proc.stdout + proc.stderr).splitlines() if unit.name in line]
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert problems == [], problems


def test_unit_has_the_required_options() -> None:
    text = UNIT.read_text()
    for needle in (
        "Type=notify",
        "WatchdogSec=",
        "Restart=always",
        "User=spero",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
    ):
        assert needle in text, needle
