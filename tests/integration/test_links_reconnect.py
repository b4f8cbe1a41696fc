"""Reconnecting an FC link: a TCP link closed by the board raises LinkError in the tick's read; that link's
keeper task reopens it after ``reconnect_s`` (heartbeats again on the new connection) while the tick goes
on with the other link, and the daemon still stops cleanly on SIGTERM."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from spero_onboard.logs.files import run_dirs
from spero_onboard.logs.replay import load_run, replay_run
from tests.conftest import free_tcp_port
from tests.integration.test_daemon import Peer, _port, start, stop, write_config

pytestmark = pytest.mark.integration


def _accept(server: socket.socket, timeout_s: float, peer: Peer) -> socket.socket:
    server.settimeout(0.05)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        peer.heartbeat_if_due()
        peer.pump()
        try:
            conn, _ = server.accept()
            return conn
        except TimeoutError:
            continue
    raise AssertionError("the daemon did not connect")


def _read_some(conn: socket.socket, timeout_s: float, peer: Peer) -> bytes:
    conn.settimeout(0.05)
    deadline = time.monotonic() + timeout_s
    data = b""
    while time.monotonic() < deadline and len(data) < 20:
        peer.heartbeat_if_due()
        peer.pump()
        try:
            data += conn.recv(4096)
        except TimeoutError:
            continue
    return data


def _listen(port: int) -> socket.socket:
    """FC1 as a TCP board on 127.0.0.1:``port`` (reusable at once after it closes)."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", port))
    server.listen(4)
    return server


def _config_fc1_tcp(tmp_path: Path, fc1_port: int, p2: Peer, reconnect_s: float) -> Path:
    """The daemon's config with FC1 over TCP (reopened every ``reconnect_s``) and FC2 on ``p2``."""
    cfg = write_config(tmp_path, 1, _port(p2))
    text = cfg.read_text().replace('url = "udpout:127.0.0.1:1"', f'url = "tcp:127.0.0.1:{fc1_port}"')
    text = text.replace("system_id = 1\n", f"system_id = 1\nreconnect_s = {reconnect_s}\n", 1)
    cfg.write_text(text)
    return cfg


def test_tcp_link_closed_by_the_board_is_reopened(tmp_path: Path) -> None:
    server = _listen(free_tcp_port())
    p2 = Peer(0, 2)
    proc = start(_config_fc1_tcp(tmp_path, server.getsockname()[1], p2, 0.2))
    try:
        first = _accept(server, 20.0, p2)
        assert _read_some(first, 5.0, p2)[:1] == b"\xfd"  # MAVLink 2 from the daemon
        first.close()  # the board goes away
        second = _accept(server, 10.0, p2)  # ... and the daemon connects again
        assert _read_some(second, 5.0, p2)[:1] == b"\xfd"
        second.close()
    finally:
        code, err = stop(proc, (p2,))
        server.close()
        p2.close()
    assert code == 0, err
    assert "closed by the peer" in err


def test_one_dead_link_never_stops_the_other(tmp_path: Path) -> None:
    """FC1's TCP link dies and cannot be reopened for a while: the daemon keeps ticking on FC2 (its
    heartbeats go on, it says what failed), and reopens FC1 alone once the board is back."""
    server = _listen(free_tcp_port())
    port = server.getsockname()[1]
    p2 = Peer(0, 2)
    proc = start(_config_fc1_tcp(tmp_path, port, p2, 1.5))
    try:
        first = _accept(server, 20.0, p2)
        assert _read_some(first, 5.0, p2)[:1] == b"\xfd"
        first.close()
        server.close()  # the board is gone: every reopen is refused until it is back

        def said_fc1_failed(m: object) -> bool:
            return getattr(m, "get_type", lambda: "")() == "STATUSTEXT" and "fc1 link failed" in str(m.text)

        p2.wait(said_fc1_failed, 10.0)
        heartbeats = 0

        def third_heartbeat(m: object) -> bool:
            nonlocal heartbeats
            if getattr(m, "get_type", lambda: "")() == "HEARTBEAT" and m.get_srcComponent() == 191:  # type: ignore[attr-defined]
                heartbeats += 1
            return heartbeats >= 3

        p2.received.clear()
        p2.wait(third_heartbeat, 10.0)  # FC2 still hears the daemon while FC1 is down
        server = _listen(port)
        second = _accept(server, 10.0, p2)  # FC1 reopened
        assert _read_some(second, 5.0, p2)[:1] == b"\xfd"
        second.close()
    finally:
        code, err = stop(proc, (p2,))
        server.close()
        p2.close()
    assert code == 0, err
    assert "reopening fc1" in err
    # the recorded run, link failure and all, replays exactly: the tick with the failed read went on
    (run_dir,) = run_dirs(tmp_path / "logs")
    run = load_run(run_dir)
    report = replay_run(run)
    assert report.ok, report.summary()
    assert report.compared >= len(run.ticks) - 1 > 100  # seconds of ticks, across the failure
