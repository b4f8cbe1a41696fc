"""Fail-safe defaults of the daemon core (issue 14's rows "FC2 without EXTENDED_SYS_STATE", "restart" and
"disk full"), through the real ``DaemonCore`` and the real flight-mode core with stand-in FC ports and a
ManualClock: an unknown ``landed`` is airborne and a stale EXTENDED_SYS_STATE a preflight no-go; a kill acts
while a restarted daemon is still settling; a state file or flight log the disk cannot take is an event
and a health field, and no log is ever cut mid-record (a real ``/dev/full`` and a real file size limit)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from spero_onboard.app.build import build_core
from spero_onboard.app.core import DaemonCore
from spero_onboard.app.ports import NullRecorder
from spero_onboard.app.state_file import StateFile
from spero_onboard.config import parse_config
from spero_onboard.core.clock import ManualClock
from spero_onboard.core.states import FlightState
from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind
from spero_onboard.links.session import FORCE_DISARM_MAGIC, MAV_CMD_COMPONENT_ARM_DISARM
from spero_onboard.logs.flight import FlightLogs, RunInfo
from tests.unit.standins import QueueMocap
from tests.unit.test_inputs_daemon_core import FakeGround
from tests.unit.test_links_support import Board, FakePort

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
MS = 1_000_000
STATE_RETRY_S = 1.0  # app/core.py: a failed state file write is tried again this often
HOVER_RPM = 80.0 * 60.0 / (2.0 * 3.141592653589793)  # 80 rad/s
ARM_ON = [1500, 1500, 1000, 1500, 1000, 2000, 1500, 1500]  # arm high, mode middle (VTOL)
ARM_OFF = [1500, 1500, 1000, 1500, 1000, 1000, 1500, 1500]
KILL_ON = [1500, 1500, 1000, 1500, 2000, 2000, 1500, 1500]


@dataclass
class Vehicle:
    core: DaemonCore
    clock: ManualClock
    p1: FakePort
    p2: FakePort
    ground: FakeGround
    b1: Board = field(default_factory=lambda: Board(1))
    b2: Board = field(default_factory=lambda: Board(2))
    armed: bool = True
    rc: list[int] = field(default_factory=lambda: list(ARM_ON))
    ext_state: tuple[int, int] | None = None  # (vtol_state, landed_state) sent every tick, None = never
    states: list[FlightState | None] = field(default_factory=list)

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            self.clock.advance_s(0.01)
            t = self.clock.monotonic_ns()
            self.p1.inject(self.b1.heartbeat(self.armed), self.b1.raw_rpm(0, HOVER_RPM))
            msgs = [self.b2.heartbeat(self.armed), self.b2.rc_channels(t // MS, self.rc)]
            if self.ext_state is not None:
                msgs.append(self.b2.ext_state(*self.ext_state))
            self.p2.inject(*msgs)
            out = self.core.tick(t)
            self.states.append(None if out is None else out.state)


def vehicle(tmp_path: Path, last_state: FlightState | None = FlightState.VTOL, **daemon: object) -> Vehicle:
    state_path = tmp_path / "state.json"
    if last_state is not None:
        StateFile(str(state_path)).write(last_state, 1.0, "test")
    cfg = parse_config(
        {
            "mocap": {"body": "SPERO", "listen": "127.0.0.1:51001"},
            "fc1": {"url": "udpout:127.0.0.1:14561", "system_id": 1},
            "fc2": {"url": "udpout:127.0.0.1:14562", "system_id": 2},
            "daemon": {"settle_s": 0.5, "state_file": str(state_path), **daemon},
        },
        "test",
    )
    clock = ManualClock(1_000 * MS)
    p1, p2, ground = FakePort(1), FakePort(2), FakeGround()
    core = build_core(  # the daemon's own assembly, with the real flight-mode core
        cfg,
        mocap=QueueMocap(),
        fc1_port=p1,
        fc2_port=p2,
        fc1_params=[],
        fc2_params=[],
        start_ns=clock.monotonic_ns(),
        recorder=NullRecorder(),
        state_file=StateFile(str(state_path)),
        dry_run=False,
        version="test",
        config_hash="abc",
        ground=ground,
    )
    return Vehicle(core, clock, p1, p2, ground)


def _texts(v: Vehicle) -> list[str]:
    return [ev.text for _, ev in v.core.event_log]


# --- FC2 without EXTENDED_SYS_STATE ------------------------------------------------------------------------
@pytest.mark.parametrize("ext", ["never", "stale"])
def test_arm_switch_off_in_vtol_without_extended_sys_state_keeps_the_rotor(tmp_path: Path, ext: str) -> None:
    """The issue's row: before, ``landed`` defaulted to True and never aged out, so the arm switch off in
    VTOL led to ARMED, the rotor stopping, then DISARMED. Unknown landed is airborne: the rotor keeps turning."""
    v = vehicle(tmp_path)
    if ext == "stale":
        v.ext_state = (3, 1)  # MC, "on ground" once (before take-off), then FC2 stops sending it
        v.tick()
        v.ext_state = None
    v.tick(600)  # settle (armed: waits for EXTENDED_SYS_STATE at most 5 s more), then resume
    assert v.core.resumed
    assert v.core.state is FlightState.VTOL
    assert not v.core.last_inputs or not v.core.last_inputs.landed
    v.rc = list(ARM_OFF)
    v.tick(300)
    assert v.core.state is FlightState.VTOL, [s.name for s in v.states if s is not None][-5:]
    assert FlightState.ARMED not in v.states
    assert any("disarm" in t.lower() and "air" in t.lower() for t in _texts(v)), _texts(v)[-5:]


def test_a_fresh_landed_report_still_lets_the_rotor_ramp_down(tmp_path: Path) -> None:
    """The check that can fail the other way: with FC2 reporting on-ground, the arm switch off does ramp down."""
    v = vehicle(tmp_path)
    v.ext_state = (3, 1)
    v.tick(100)
    assert v.core.state is FlightState.VTOL
    v.rc = list(ARM_OFF)
    v.tick(5)
    assert v.core.state is FlightState.ARMED


def test_stale_extended_sys_state_is_a_preflight_no_go(tmp_path: Path) -> None:
    v = vehicle(tmp_path, last_state=None)
    v.armed = False
    v.ext_state = (3, 1)
    v.tick(100)
    assert "EXTENDED_SYS_STATE" not in v.core.last_preflight.reason
    v.ext_state = None
    v.tick(150)  # 1.5 s: still fresh enough (2 s)
    assert "EXTENDED_SYS_STATE" not in v.core.last_preflight.reason
    v.tick(100)
    assert not v.core.last_preflight.ok
    assert "EXTENDED_SYS_STATE from fc2 stale" in v.core.last_preflight.reason


# --- restart: a kill while settling ----------------------------------------------------------------------
def _force_disarms(p: FakePort) -> list[object]:
    return [m for m in p.commands(MAV_CMD_COMPONENT_ARM_DISARM) if m.param2 == FORCE_DISARM_MAGIC]


def test_rc_kill_while_the_restarted_daemon_settles_acts_at_once(tmp_path: Path) -> None:
    v = vehicle(tmp_path)
    v.ext_state = None  # FC2's EXTENDED_SYS_STATE not read yet: the restarted daemon still settles
    v.tick(10)
    assert not v.core.resumed
    v.rc = list(KILL_ON)
    v.tick()
    assert v.core.resumed, "the kill ended the settle"
    assert v.states[-1] is FlightState.KILL
    assert _force_disarms(v.p1)
    assert _force_disarms(v.p2)
    assert any("kill while starting" in t for t in _texts(v))


def test_ground_kill_while_settling_acts_and_other_commands_are_refused(tmp_path: Path) -> None:
    v = vehicle(tmp_path)
    v.ext_state = None  # still settling: FC2's state not read yet
    v.tick(5)
    assert not v.core.resumed
    v.ground.commands += [
        GroundCommand(GroundCommandKind.VTOL, "op", 1, "v1"),
        GroundCommand(GroundCommandKind.KILL, "op", 2, "k1"),
    ]
    v.tick()
    assert v.states[-1] is FlightState.KILL
    assert ("kill", True, v.ground.replies[-1][2]) in v.ground.replies
    assert ("vtol", False, "daemon starting: reading the boards' state") in v.ground.replies
    assert _force_disarms(v.p1)


def test_without_a_kill_nothing_is_commanded_while_settling(tmp_path: Path) -> None:
    v = vehicle(tmp_path)
    v.ext_state = None  # FC2's state not read: the settle lasts until it is (at most settle_s + 5 s)
    v.tick(40)
    assert not v.core.resumed
    assert not _force_disarms(v.p1)


# --- disk full ---------------------------------------------------------------------------------------------
def test_a_state_file_the_disk_cannot_take_is_an_event_and_a_health_field(tmp_path: Path) -> None:
    """The state file's temporary is a real full device: the write fails as on a full disk. Before, the
    file silently stayed at its old state (DISARMED) while the daemon was in KILL."""
    v = vehicle(tmp_path, last_state=FlightState.DISARMED)
    v.armed = False
    v.ext_state = (3, 1)
    v.tick(60)
    assert v.core.resumed
    state = tmp_path / "state.json"
    (tmp_path / "state.json.tmp").symlink_to("/dev/full")
    v.rc = list(KILL_ON)
    v.tick()
    assert v.states[-1] is FlightState.KILL
    health = v.core.health(v.clock.monotonic_ns(), False)
    sf = health["storage"]["state_file"]  # type: ignore[index]
    assert sf["ok"] is False
    assert "No space left on device" in sf["last_error"]
    texts = _texts(v)
    assert any(t.startswith("state file NOT written") for t in texts), texts[-3:]
    assert not state.exists(), "the stale DISARMED is removed: a restart must not believe it"
    statustexts = [m.text for m in v.p1.sent if m.get_type() == "STATUSTEXT"]
    assert any("state file NOT" in t for t in statustexts)
    (tmp_path / "state.json.tmp").symlink_to("/dev/full")  # (the half-written temporary was removed) still full
    v.tick(round(STATE_RETRY_S * 100) + 1)
    assert v.core.state_file is not None
    assert v.core.state_file.write_errors == 2  # tried again, said once
    assert sum(t.startswith("state file NOT written") for t in _texts(v)) == 1
    assert not (tmp_path / "state.json.tmp").is_symlink()  # removed again: now the disk has room
    v.tick(round(STATE_RETRY_S * 100) + 1)
    assert json.loads(state.read_text())["state"] == "KILL"
    assert v.core.health(v.clock.monotonic_ns(), False)["storage"]["state_file"]["ok"] is True  # type: ignore[index]
    assert any(t == "state file written again" for t in _texts(v))


def _flight_logs(tmp_path: Path) -> FlightLogs:
    info = RunInfo("test", "abc", "", "c.toml", "", "", None, 0, False, False)
    return FlightLogs(tmp_path / "logs", info, clock_now_ns=0, wall_now_ns=1_765_000_000 * 10**9)


def test_flight_logs_the_disk_cannot_take_are_an_event_and_a_health_field(tmp_path: Path) -> None:
    v = vehicle(tmp_path, last_state=None)
    v.armed = False
    v.ext_state = (3, 1)
    logs = _flight_logs(tmp_path)
    v.core.recorder = logs
    v.tick(30)
    events = logs.events.file
    full = os.open("/dev/full", os.O_WRONLY)
    events.flush()
    os.close(events._fd)  # type: ignore[arg-type]
    events._fd = full  # the events log now sits on a full device
    v.rc = list(KILL_ON)
    v.tick(30)
    logs.flush()
    v.tick()
    st = v.core.health(v.clock.monotonic_ns(), False)["storage"]["logs"]  # type: ignore[index]
    assert st["ok"] is False
    assert st["lost_records"] >= 1
    assert any(t.startswith("flight logs NOT written") for t in _texts(v))
    logs.close()


_CUT = r"""
import json, resource, signal, sys
from pathlib import Path
from spero_onboard.logs.events import EventLogWriter
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG) instead of killing us
run = Path(sys.argv[1])
w = EventLogWriter(run, {"software_version": "t"}, epoch_offset_ns=0, max_file_bytes=1 << 20,
                   flush_interval_ns=10**9)
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[2]), resource.RLIM_INFINITY))
for i in range(200):
    w.event(i * 10**7, "critical", f"event {i} " + "x" * (i % 37), "VTOL")  # critical: flushed at once
w.close()
print(json.dumps({"errors": w.file.write_errors, "lost": getattr(w.file, "lost_records", None)}))
"""


@pytest.mark.parametrize("limit", [4096, 7777])
def test_the_events_log_is_never_cut_mid_record(tmp_path: Path, limit: int) -> None:
    """A real file size limit (RLIMIT_FSIZE, in a child process) cuts the writes part-way, as a full disk
    does: the file still ends at a whole JSON line. Before, the last line was cut."""
    run = tmp_path / "run"
    run.mkdir()
    done = subprocess.run(
        [sys.executable, "-c", _CUT, str(run), str(limit)],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    data = (run / "events-000.jsonl").read_bytes()
    assert 0 < len(data) <= limit
    assert data.endswith(b"\n"), data[-60:]
    lines = [json.loads(x) for x in data.splitlines()]
    assert lines[0]["kind"] == "head"
    texts = [x["text"] for x in lines[1:]]
    assert texts == [f"event {i} " + "x" * (i % 37) for i in range(len(texts))]  # whole, in order
    counts = json.loads(done.stdout)
    assert counts["errors"] > 0
    assert counts["lost"] == 200 - len(texts)  # every record is in the file or counted lost
