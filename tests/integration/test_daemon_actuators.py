"""``spero-onboard actuators test`` against pymavlink board stand-ins: refused without the props-off
confirmation or with FC2 armed; otherwise one DO_SET_ACTUATOR to FC1 with only that set, ACKed, then the set
put back (tests/integration/test_actuators_restore.py has the read-back against the emulated boards), exit 0.
And SIGTERM while a board is armed: the daemon keeps control, says so, and stops on the second SIGTERM
after driving the actuators to their safe values."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.test_daemon import ROOT, Peer, _port, idle, start, write_config

pytestmark = pytest.mark.integration


def _config(tmp: Path, p1: Peer, p2: Peer, confirmed: bool) -> Path:
    extra = f"props_off_confirmed = {'true' if confirmed else 'false'}"
    return write_config(tmp, _port(p1), _port(p2), extra)


def _run_cli(config: Path, *args: str, peers: tuple[Peer, Peer], fc2_armed: bool = False) -> tuple[int, str, str]:
    p1, p2 = peers
    proc = subprocess.Popen(
        [sys.executable, "-m", "spero_onboard", "actuators", "test", "--config", str(config), *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30.0
    acked: set[int] = set()
    while proc.poll() is None and time.monotonic() < deadline:
        for p, armed in ((p1, False), (p2, fc2_armed)):
            if p.conn.clients and time.monotonic() >= getattr(p, "_next", 0.0):
                p.conn.mav.heartbeat_send(22, 12, 129 if armed else 1, 0, 3)
                p._next = time.monotonic() + 0.2  # type: ignore[attr-defined]
            p.pump()
        for m in p1.received:
            if m.get_type() == "COMMAND_LONG" and id(m) not in acked:
                acked.add(id(m))
                p1.conn.mav.command_ack_send(m.command, 0)
        idle((p1, p2), 0.005)
    out, err = proc.communicate(timeout=10)
    return int(proc.returncode), out, err


def test_refused_without_props_off_confirmation(tmp_path: Path) -> None:
    p1, p2 = Peer(0, 1), Peer(0, 2)
    try:
        code, _, err = _run_cli(_config(tmp_path, p1, p2, False), "rotor_esc", "0.1", peers=(p1, p2))
    finally:
        p1.close()
        p2.close()
    assert code == 1
    assert "props_off_confirmed" in err
    assert not [m for m in p1.received if m.get_type() == "COMMAND_LONG"]


def test_refused_while_fc2_armed(tmp_path: Path) -> None:
    p1, p2 = Peer(0, 1), Peer(0, 2)
    try:
        code, _, err = _run_cli(_config(tmp_path, p1, p2, True), "2", "0.1", peers=(p1, p2), fc2_armed=True)
    finally:
        p1.close()
        p2.close()
    assert code == 1, err
    assert "fc2 (quads) is armed" in err
    assert not [m for m in p1.received if m.get_type() == "COMMAND_LONG" and m.command == 187]


def test_one_set_sent_and_acknowledged(tmp_path: Path) -> None:
    p1, p2 = Peer(0, 1), Peer(0, 2)
    try:
        code, out, err = _run_cli(
            _config(tmp_path, p1, p2, True), "cb_tilt_left", "0.25", "--hold", "0.1", peers=(p1, p2)
        )
    finally:
        p1.close()
        p2.close()
    assert code == 0, err
    assert "set 4 (cb_tilt_left) = +0.250 accepted" in out
    cmd, back = [m for m in p1.received if m.get_type() == "COMMAND_LONG" and m.command == 187]
    for c in (cmd, back):
        assert c.target_system == 1
        assert all(math.isnan(v) for v in (c.param1, c.param2, c.param3, c.param5, c.param6))
        assert c.param7 == 0.0
    assert cmd.param4 == pytest.approx(0.25)
    # the stand-in reports FC1 disarmed and no outputs: put back to the ARMED configuration (-z opposite)
    assert back.param4 == pytest.approx(1.0)
    assert "restored to +1.000" in out
    assert not [m for m in p2.received if m.get_type() == "COMMAND_LONG" and m.command == 187]


def test_sigterm_while_armed_keeps_control_until_the_second(tmp_path: Path) -> None:
    p1, p2 = Peer(0, 1), Peer(0, 2)
    proc = start(write_config(tmp_path, _port(p1), _port(p2)))

    def pump(until: float, armed: bool = True) -> None:
        while time.monotonic() < until:
            for p in (p1, p2):
                if p.conn.clients and time.monotonic() >= getattr(p, "_next", 0.0):
                    p.conn.mav.heartbeat_send(22, 12, 129 if armed else 1, 0, 3)
                    if p is p1:
                        p.conn.mav.raw_rpm_send(0, 0.0)  # the rotor is still: the resume needs its speed
                    else:
                        p.conn.mav.extended_sys_state_send(3, 1)  # MC, on the ground
                    p._next = time.monotonic() + 0.1  # type: ignore[attr-defined]
                p.pump()
            idle((p1, p2), 0.005)

    try:
        p1.wait(lambda m: m.get_type() == "HEARTBEAT", 20.0, p2)
        pump(time.monotonic() + 1.5)  # both boards armed, the daemon resumes and runs
        proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            pump(time.monotonic() + 0.05)
            if [m for m in p1.received if m.get_type() == "STATUSTEXT" and b"SIGTERM while ARMED" in _text(m)]:
                break
        assert proc.poll() is None, "armed: the first SIGTERM must not stop the daemon"
        assert [m for m in p2.received if m.get_type() == "STATUSTEXT" and b"SIGTERM while ARMED" in _text(m)]
        before = len(p1.received)
        proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 10.0
        while proc.poll() is None and time.monotonic() < deadline:
            pump(time.monotonic() + 0.05)
        assert proc.poll() == 0
        pump(time.monotonic() + 0.1)
        last = [m for m in p1.received[before:] if m.get_type() == "COMMAND_LONG" and m.command == 187]
        assert last, "actuators driven to safe values on the way out"
        assert (last[-1].param1, last[-1].param2, last[-1].param3) == (0.0, -1.0, -1.0)  # rotor 0, cbs stopped
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
        p1.close()
        p2.close()


def _text(m: object) -> bytes:
    t = getattr(m, "text", b"")
    return t if isinstance(t, bytes) else str(t).encode()
