"""Restart without harm: a daemon started (or restarted after ``kill -9``) while the boards report the
vehicle armed, airborne, in MC with the rotor at hover speed resumes VTOL, commands nothing during its
settle window, then keeps the rotor driven (never a stop, never a disarm)."""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path
from typing import Any

import pytest

from tests.integration.test_daemon import Peer, _port, idle, start, stop, write_config

pytestmark = pytest.mark.integration

HOVER_RPM = 80.0 * 60.0 / (2.0 * math.pi)
RC_US = [1500, 1500, 1000, 1500, 1000, 2000, 1500, 1500]  # kill off, arm on, mode middle (VTOL)


class Boards:
    """Both stand-ins reporting a hovering vehicle (armed, in air, MC, rotor at 80 rad/s)."""

    def __init__(self) -> None:
        self.p1, self.p2 = Peer(0, 1), Peer(0, 2)
        self._next = 0.0
        self._boot = time.monotonic()

    def pump(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            now = time.monotonic()
            boot_ms = int((now - self._boot) * 1000)
            if now >= self._next:
                self._next = now + 0.02
                for p in (self.p1, self.p2):
                    if p.conn.clients:
                        p.conn.mav.heartbeat_send(22, 12, 129, 0, 4)  # armed
                if self.p1.conn.clients:
                    for i, rpm in ((0, HOVER_RPM), (1, 9000.0), (2, 9000.0)):
                        self.p1.conn.mav.raw_rpm_send(i, rpm)
                if self.p2.conn.clients:
                    self.p2.conn.mav.extended_sys_state_send(3, 2)  # MC, in air
                    self.p2.conn.mav.rc_channels_send(boot_ms, 8, *RC_US, *([65535] * 10), 255)
                    self.p2.conn.mav.local_position_ned_send(boot_ms, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0)
                    self.p2.conn.mav.attitude_send(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            for p in (self.p1, self.p2):
                p.pump()
            idle((self.p1, self.p2), max(0.0, min(self._next, end) - time.monotonic()))

    def take(self, p: Peer) -> list[Any]:
        got, p.received = p.received, []
        return got

    def close(self) -> None:
        self.p1.close()
        self.p2.close()


def _commands(msgs: list[Any], command: int) -> list[Any]:
    return [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == command]


def test_restart_mid_vtol_resumes_and_keeps_the_rotor_driven(tmp_path: Path) -> None:
    b = Boards()
    cfg = write_config(tmp_path, _port(b.p1), _port(b.p2))
    (tmp_path / "state.json").write_text(json.dumps({"state": "VTOL", "t_unix_s": 0.0, "version": "prev"}))
    try:
        for attempt in range(2):  # the first start, then a restart after kill -9
            proc = start(cfg)
            try:
                deadline = time.monotonic() + 20.0
                while time.monotonic() < deadline and not [
                    m
                    for m in b.p1.received
                    if m.get_type() == "HEARTBEAT" and m.custom_mode == 3 and m.system_status != 1
                ]:
                    b.pump(0.05)
                msgs1 = b.take(b.p1)
                msgs2 = b.take(b.p2)
                beats = [m for m in msgs1 if m.get_type() == "HEARTBEAT"]
                resumed = [m for m in beats if m.custom_mode == 3 and m.system_status != 1]  # 1 = MAV_STATE_BOOT
                assert all(m.custom_mode == 3 for m in beats)  # while settling: the persisted state, never DISARMED
                assert resumed, f"attempt {attempt}: the daemon resumed VTOL (custom_mode 3)"
                # before the first VTOL heartbeat: no actuator, arm/disarm or VTOL command on either link
                first = msgs1.index(resumed[0])
                assert _commands(msgs1[:first], 187) == []
                assert _commands(msgs1[:first] + msgs2, 400) == []
                hb2 = [m.custom_mode for m in msgs2 if m.get_type() == "HEARTBEAT"]
                msgs1, msgs2 = [], []
                deadline = time.monotonic() + 10.0  # in control: about 1 s of actuator commands (bounded)
                while len(_commands(msgs1, 187)) < 45 and time.monotonic() < deadline:
                    b.pump(0.05)
                    msgs1 += b.take(b.p1)
                    msgs2 += b.take(b.p2)
                act = _commands(msgs1, 187)
                assert len(act) >= 45, "DO_SET_ACTUATOR at 50 Hz while in control"
                assert all(m.param1 > 0.0 for m in act), "the rotor ESC stays driven"
                assert _commands(msgs1 + msgs2, 400) == [], "never disarms a hovering vehicle"
                hb2 += [m.custom_mode for m in msgs2 if m.get_type() == "HEARTBEAT"]
                assert hb2[-1] == 3  # FC2 hears the resumed state too
                assert 3 in hb2
            finally:
                if attempt == 0:
                    proc.send_signal(signal.SIGKILL)
                    proc.communicate(timeout=10)
                    # the dead daemon's last frames are all in the peers' sockets now (loopback delivers
                    # within the send): drop them, or its last VTOL heartbeat would pass for the new one's
                    for p in (b.p1, b.p2):
                        p.pump()
                        b.take(p)
                else:
                    # armed: the first SIGTERM keeps control, the second stops (after the safe values)
                    proc.send_signal(signal.SIGTERM)
                    b.pump(0.3)
                    assert proc.poll() is None
                    code, err = stop(proc, (b.p1, b.p2))
                    assert code == 0, err
        state = json.loads((tmp_path / "state.json").read_text())
        assert state["state"] == "VTOL"
    finally:
        b.close()


def test_dry_run_commands_no_actuator_and_never_arms(tmp_path: Path) -> None:
    b = Boards()
    cfg = write_config(tmp_path, _port(b.p1), _port(b.p2))
    (tmp_path / "state.json").write_text(json.dumps({"state": "VTOL", "t_unix_s": 0.0, "version": "prev"}))
    proc = start(cfg, "--dry-run")
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not [
            m for m in b.p1.received if m.get_type() == "HEARTBEAT" and m.custom_mode == 3
        ]:
            b.pump(0.05)
        b.pump(1.0)  # in control (computing) for a second
        msgs = b.take(b.p1) + b.take(b.p2)
        assert [m for m in msgs if m.get_type() == "HEARTBEAT" and m.custom_mode == 3]
        assert [m for m in msgs if m.get_type() == "STATUSTEXT" and b"DRY RUN" in bytes(m.text, "utf-8")]
        assert _commands(msgs, 187) == []
        assert [m for m in _commands(msgs, 400) if m.param1 == 1.0] == []
    finally:
        proc.send_signal(signal.SIGTERM)
        b.pump(0.2)
        code, err = stop(proc, (b.p1, b.p2))
        b.close()
    assert code == 0, err
    assert "(DRY RUN)" in err
