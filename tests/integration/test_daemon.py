"""``spero-onboard run`` as a subprocess over loopback, with pymavlink peers standing in for the boards
(sim/px4's emulated boards can replace them): identity and heartbeat, TIMESYNC, SIGTERM, exit codes,
and the lockstep clock."""

from __future__ import annotations

import contextlib
import os
import re
import select

os.environ["MAVLINK20"] = "1"

import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def idle(peers: tuple[Peer, ...], timeout_s: float) -> None:
    """Wait until a datagram reaches one of ``peers`` or ``timeout_s`` passes (the next heartbeat is due):
    the real-time daemon's peers wake on its traffic, not on a fixed sleep."""
    fds = [p.conn.port.fileno() for p in peers]
    select.select(fds, [], [], timeout_s)


class Peer:
    """A board stand-in on ``udpin:127.0.0.1:PORT``: heartbeats as a PX4 autopilot with the FC's id."""

    def __init__(self, port: int, system_id: int) -> None:
        self.system_id = system_id
        self.conn: Any = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=system_id, source_component=1, dialect="common"
        )
        self._next_hb = 0.0
        self.received: list[Any] = []

    def heartbeat_if_due(self) -> None:
        now = time.monotonic()
        if now >= self._next_hb and self.conn.clients:
            self.conn.mav.heartbeat_send(22, 12, 0, 0, 3)  # MAV_TYPE_VTOL_..., MAV_AUTOPILOT_PX4, disarmed
            self._next_hb = now + 0.2

    def wait(self, pred: Callable[[Any], bool], timeout_s: float = 10.0, *peers: Peer) -> Any:
        """The first message (already received or arriving) satisfying ``pred``, heartbeating meanwhile;
        fails after the bound."""
        for msg in self.received:
            if pred(msg):
                return msg
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for p in (self, *peers):
                p.heartbeat_if_due()
            for p in peers:
                p.pump()
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            if pred(msg):
                return msg
        raise AssertionError(f"no matching message from the daemon within {timeout_s} s on fc{self.system_id}")

    def pump(self) -> None:
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                return
            self.received.append(msg)

    def close(self) -> None:
        self.conn.close()


def write_config(tmp: Path, fc1: int, fc2: int, extra: str = "") -> Path:
    path = tmp / "daemon.toml"
    path.write_text(
        f"""
[mocap]
body = "SPERO"
listen = "127.0.0.1:{free_udp_port()}"
[fc1]
url = "udpout:127.0.0.1:{fc1}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{fc2}"
system_id = 2
[daemon]
state_file = "{tmp}/state.json"
log_dir = "{tmp}/logs"
settle_s = 0.3
{extra}
"""
    )
    return path


def start(config: Path, *args: str) -> subprocess.Popen[str]:
    env = dict(os.environ)
    env.pop("NOTIFY_SOCKET", None)
    return subprocess.Popen(
        [sys.executable, "-m", "spero_onboard", "run", "--config", str(config), *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(proc: subprocess.Popen[str], peers: tuple[Peer, ...] = ()) -> tuple[int, str]:
    proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 15.0
    while proc.poll() is None and time.monotonic() < deadline:
        for p in peers:
            p.heartbeat_if_due()
            p.pump()
        if peers:
            idle(peers, 0.02)  # wakes on the daemon's traffic; heartbeats stay at their 0.2 s interval
        else:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
    if proc.poll() is None:
        proc.kill()
    _, err = proc.communicate(timeout=10)
    return int(proc.returncode), err


@pytest.fixture
def boards() -> Iterator[tuple[Peer, Peer]]:
    p1, p2 = Peer(free_udp_port(), 1), Peer(free_udp_port(), 2)
    yield p1, p2
    p1.close()
    p2.close()


def _port(p: Peer) -> int:
    return int(p.conn.port.getsockname()[1])


def test_identity_heartbeat_timesync_and_sigterm(tmp_path: Path, boards: tuple[Peer, Peer]) -> None:
    p1, p2 = boards
    proc = start(write_config(tmp_path, _port(p1), _port(p2)))
    try:
        for p, other in ((p1, p2), (p2, p1)):
            hb = p.wait(lambda m: m.get_type() == "HEARTBEAT", 20.0, other)
            assert hb.type == 18  # MAV_TYPE_ONBOARD_CONTROLLER
            assert hb.autopilot == 8  # MAV_AUTOPILOT_INVALID
            assert hb.get_srcSystem() == p.system_id  # the daemon speaks as that FC's system id ...
            assert hb.get_srcComponent() == 191  # ... component MAV_COMP_ID_ONBOARD_COMPUTER
            assert hb.custom_mode == 0  # DISARMED
        # TIMESYNC: a request is answered with the daemon's clock, our ts1 echoed
        p1.conn.mav.timesync_send(0, 987_654_321)
        reply = p1.wait(lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 987_654_321, 5.0, p2)
        assert reply.tc1 > 0
        # FC1 is asked for RAW_RPM at 50 Hz (SET_MESSAGE_INTERVAL 339, 20000 us), addressed to FC1 only
        req = p1.wait(lambda m: m.get_type() == "COMMAND_LONG" and m.command == 511, 5.0, p2)
        assert (req.param1, req.param2, req.target_system) == (339.0, 20_000.0, 1)
        # parameters are read over the daemon's own link (PARAM_REQUEST_READ, by name, to that board)
        pr = p2.wait(lambda m: m.get_type() == "PARAM_REQUEST_READ", 5.0, p1)
        assert pr.target_system == 2
        commands = [m for p in boards for m in p.received if m.get_type() == "COMMAND_LONG"]
        assert all(m.target_system in (1, 2) for m in commands)  # never a broadcast
        assert not [m for m in commands if m.command in (187, 400, 3000)]  # disarmed: no actuator/arm/VTOL
    finally:
        code, err = stop(proc, boards)
    assert code == 0, err
    assert "stopped cleanly" in err


def test_invalid_config_exits_2_naming_every_problem(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[mocap]\nbdy = "S"\n[fc1]\nurl = "udpout:127.0.0.1:1"\nsystem_id = "one"\n')
    done = subprocess.run(
        [sys.executable, "-m", "spero_onboard", "run", "--config", str(bad)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert "mocap.bdy: unknown key; did you mean 'body'?" in done.stderr
    assert "fc1.system_id: expected an integer, got 'one'" in done.stderr
    assert "fc2: required table missing" in done.stderr


def _lockstep_daemon(tmp_path: Path, boards: tuple[Peer, Peer]) -> tuple[subprocess.Popen[str], socket.socket, int]:
    """The daemon in lockstep on a free port, and the sim's end: a UDP socket with a 50 ms receive timeout."""
    p1, p2 = boards
    tick_port = free_udp_port()
    proc = start(write_config(tmp_path, _port(p1), _port(p2), f'[sim]\nlockstep = "127.0.0.1:{tick_port}"'))
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sim.bind(("127.0.0.1", 0))
    sim.settimeout(0.05)
    return proc, sim, tick_port


def test_lockstep_ticks_on_the_sims_clock(tmp_path: Path, boards: tuple[Peer, Peer]) -> None:
    p1, p2 = boards
    proc, sim, tick_port = _lockstep_daemon(tmp_path, boards)
    try:
        t_ns = 5_000_000_000
        seq = 0
        done: list[tuple[int, int]] = []
        deadline = time.monotonic() + 20.0
        # tick until the daemon answers, then 60 more ticks of 10 ms simulated time
        while len(done) < 60 and time.monotonic() < deadline:
            for p in boards:
                p.heartbeat_if_due()
                p.pump()
            sim.sendto(b"SPTK" + struct.pack("<QI", t_ns, seq), ("127.0.0.1", tick_port))
            try:
                data, _ = sim.recvfrom(64)
            except TimeoutError:
                continue
            assert data[:4] == b"SPDN"
            got = struct.unpack("<QI", data[4:])
            assert got == (t_ns, seq)
            done.append(got)
            t_ns += 10_000_000
            seq += 1
        assert len(done) == 60
        # the daemon's clock is the simulated one: TIMESYNC tc1 = the last tick's t_ns
        p1.conn.mav.timesync_send(0, 42)
        sim.sendto(b"SPTK" + struct.pack("<QI", t_ns, seq), ("127.0.0.1", tick_port))
        reply = p1.wait(lambda m: m.get_type() == "TIMESYNC" and m.ts1 == 42, 5.0, p2)
        assert reply.tc1 == t_ns
    finally:
        sim.close()
        code, err = stop(proc, boards)
    assert code == 0, err


def test_lockstep_answers_a_repeated_tick_without_running_it_again(tmp_path: Path, boards: tuple[Peer, Peer]) -> None:
    """The sim resends its first tick every few ms until the daemon answers (sim/world.py FIRST_TICK_RETRY_S), so
    copies can wait in the socket: each is answered SPDN again, none is a second tick at the same time (which would
    send that tick's commands twice); an older tick is still refused as going backwards."""
    proc, sim, tick_port = _lockstep_daemon(tmp_path, boards)

    def tick(t_ns: int, seq: int) -> bool:
        """Send SPTK(t_ns, seq); True once its SPDN is in (answers to earlier copies are skipped), False on the
        socket's timeout."""
        want = b"SPDN" + struct.pack("<QI", t_ns, seq)
        sim.sendto(b"SPTK" + struct.pack("<QI", t_ns, seq), ("127.0.0.1", tick_port))
        while True:
            try:
                data, _ = sim.recvfrom(64)
            except TimeoutError:
                return False
            assert data[:4] == b"SPDN"
            if data == want:
                return True

    try:
        deadline = time.monotonic() + 20.0
        # until the daemon is up: the copies it receives before it answers the first are repeats too
        while not tick(1_000_000_000, 0):
            assert time.monotonic() < deadline, "the daemon never answered"
            for p in boards:
                p.heartbeat_if_due()
                p.pump()
        sim.settimeout(30.0)  # up: every tick is answered (a bound on a stuck daemon, not a timing)
        for _ in range(3):  # the same tick again: answered each time
            assert tick(1_000_000_000, 0)
        assert tick(1_010_000_000, 1)
        assert tick(1_000_000_000, 0)  # now it is old: answered, counted as going backwards, not run
        assert tick(1_020_000_000, 2)
    finally:
        sim.close()
        code, err = stop(proc, boards)
    assert code == 0, err
    counts = re.search(r"lockstep: (\d+) ticks run, (\d+) repeated ticks answered again, (\d+) ticks backwards", err)
    assert counts is not None, err
    ran, repeats, backwards = map(int, counts.groups())
    assert ran == 3  # t = 1.00, 1.01, 1.02 s: each once, however many copies of the first came
    assert repeats >= 3
    assert backwards == 1
