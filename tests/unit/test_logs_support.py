"""Stand-ins for the logs tests (no tests here): a short synthetic flight recorded through ``FlightLogs``.

``record_session`` drives the real ``DaemonCore`` (real relay, real ``FlightModeCore``, real preflight)
with in-memory FC ports (tests/unit/test_links_support.py), a list-fed mocap source and a ManualClock.
The "boards" react to what the daemon sends: an arm/disarm command is acknowledged and shows in the
next heartbeats; the rotor speed follows the rotor ESC command. The pilot script: arm at 1 s, VTOL at
2 s, kill at 4 s, kill and arm off at 4.5 s. ``FakePort`` has no FrameLog hook, so the session feeds
the tlog itself, as ``MavlinkPort`` does: every frame in (before the tick) and out (after it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from spero_onboard.app.core import DaemonCore
from spero_onboard.app.preflight import Preflight
from spero_onboard.app.state_file import StateFile
from spero_onboard.config import config_hash, load_config
from spero_onboard.core.clock import ManualClock
from spero_onboard.links.session import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_ACTUATOR, FcSession
from spero_onboard.logs.files import LogLimits
from spero_onboard.logs.flight import FlightLogs, run_info
from spero_onboard.modes.core import FlightModeCore
from spero_onboard.relay.relay import MocapRelay
from tests.unit.standins import QueueMocap, vicon_datagram
from tests.unit.test_links_support import Board, FakePort

MS = 1_000_000
WALL0_NS = 1_765_000_000 * 1_000_000_000  # a fixed "wall clock" at the start (2025-12-06)
CONFIG_TOML = """\
vehicle = "spero-test"

[mocap]
source = "vicon"
body = "SPERO"
listen = "127.0.0.1:51001"
rate_hz = 50

[fc1]
url = "udpout:127.0.0.1:14561"
system_id = 1

[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2

[preflight]
require_params = false

[daemon]
settle_s = 0.5
state_file = "{state_file}"
log_dir = "{log_dir}"
"""


@dataclass
class Session:
    core: DaemonCore
    logs: FlightLogs
    clock: ManualClock
    states: list[str] = field(default_factory=list)  # per tick, as replay describes it

    @property
    def run_dir(self) -> Path:
        return self.logs.run_dir


def _unit(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(c * c for c in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def write_config(tmp: Path) -> Path:
    path = tmp / "daemon.toml"
    path.write_text(CONFIG_TOML.format(state_file=tmp / "state.json", log_dir=tmp / "logs"))
    return path


def _pilot(t_s: float) -> list[int]:
    rc = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1500]  # ch5 kill, ch6 arm, ch7 mode (1-based)
    if 1.0 <= t_s < 4.5:
        rc[5] = 2000  # arm
    if 2.0 <= t_s < 4.5:
        rc[6] = 1500  # VTOL (middle position)
    if 4.0 <= t_s < 4.5:
        rc[4] = 2000  # kill
    return rc


def record_session(
    tmp: Path,
    *,
    seconds: float = 6.0,
    limits: LogLimits | None = None,
    kill_at_s: float | None = None,
    on_tick: Callable[[Session, int], None] | None = None,
) -> Session:
    """Record ``seconds`` of the synthetic flight at 100 Hz and close the logs; ``kill_at_s`` stops it
    there instead, leaving the logs open and unflushed (what is on disk is what a kill -9 leaves)."""
    cfg_path = write_config(tmp)
    cfg = load_config(cfg_path)
    clock = ManualClock(5_000 * MS)
    p1, p2 = FakePort(1), FakePort(2)
    b1, b2 = Board(1), Board(2)
    mocap = QueueMocap()
    core = DaemonCore(
        cfg=cfg,
        mocap=mocap,
        relay=MocapRelay(cfg.mocap),
        fc1=FcSession("fc1", p1, 1, rpm_hz=cfg.daemon.rpm_hz),
        fc2=FcSession("fc2", p2, 2),
        modes=FlightModeCore(cfg.modes, cfg.control, cfg.actuators, cfg.physics),
        preflight=Preflight(cfg.preflight, [], []),
        start_ns=clock.monotonic_ns(),
        state_file=StateFile(cfg.daemon.state_file),
        version="test",
        config_hash=config_hash(cfg_path),
    )
    info = run_info(cfg, cfg_path, version="test", config_hash=core.config_hash, start_ns=core.start_ns,
                    dry_run=False)  # fmt: skip
    logs = FlightLogs(Path(cfg.daemon.log_dir), info, clock_now_ns=clock.monotonic_ns(), wall_now_ns=WALL0_NS,
                      limits=limits)  # fmt: skip
    core.recorder = logs
    s = Session(core, logs, clock)
    armed = [False, False]
    acks: list[list[object]] = [[], []]
    rotor_cmd = 0.0
    frame = 0
    ticks = round(seconds * 100)
    for k in range(ticks):
        clock.advance_s(0.01)
        t = clock.monotonic_ns()
        t_s = (t - core.start_ns) / 1e9
        if kill_at_s is not None and t_s >= kill_at_s:
            return s
        boot = (t - 4_000 * MS) // MS
        frame += 1
        wobble = 0.002 * math.sin(0.7 * k)  # a live body moves a little (a constant pose is a frozen frame)
        pos = (wobble, -wobble, 0.05 + wobble)
        # the frame's datagram arrived 5 ms before the tick: on_mocap, as the daemon's reader hands it over
        core.on_mocap(vicon_datagram(frame, pos, _unit((1.0, 0.0, 0.0, wobble))), t - 5 * MS)
        rotor_rad_s = max(0.0, rotor_cmd) * 900.0 if armed[0] else 0.0
        rpm = rotor_rad_s * 60 / (2 * math.pi)
        inbox1 = [b1.raw_rpm(0, rpm), b1.raw_rpm(1, 0.0), b1.raw_rpm(2, 0.0), *acks[0]]
        inbox2 = [b2.rc_channels(boot, _pilot(t_s)), *acks[1]]
        acks = [[], []]
        if k % 10 == 0:
            inbox1 += [b1.heartbeat(armed[0]), b1.battery(16.0)]
            inbox2 += [b2.heartbeat(armed[1]), b2.battery(16.0)]
            if k:  # FC2's VTOL state first arrives at 0.1 s: the core settles until then (replayed too)
                inbox2.append(b2.ext_state(3, 1))
        for port, inbox in ((p1, inbox1), (p2, inbox2)):
            port.inject(*inbox)
            for m in inbox:
                logs.tlog.record("in", "fc1" if port is p1 else "fc2", t, bytes(m.get_msgbuf()))
        n1, n2 = len(p1.sent), len(p2.sent)
        out = core.tick(t)
        s.states.append("SETTLING" if out is None else out.state.name)
        for i, (port, n, board) in enumerate(((p1, n1, b1), (p2, n2, b2))):
            for m in port.sent[n:]:
                logs.tlog.record("out", f"fc{i + 1}", t, bytes(m.get_msgbuf()))
                if m.get_type() != "COMMAND_LONG":
                    continue
                if m.command == MAV_CMD_COMPONENT_ARM_DISARM:
                    armed[i] = m.param1 > 0.5
                if m.command == MAV_CMD_DO_SET_ACTUATOR and i == 0 and m.param1 == m.param1:
                    rotor_cmd = m.param1
                acks[i].append(board.ack(m.command, 0))
        if on_tick is not None:
            on_tick(s, k)
    logs.close()
    return s


FLOWN_START = ("SETTLING", "DISARMED", "ARMED", "ROTOR_SPIN_UP")
FLOWN_END = ("KILL", "DISARMED")
"""How the synthetic flight's state changes begin and end (between them the slow fake rotor may make the
spin-up abort and retry, as the flight-mode core's timeouts decide)."""


def flew_the_synthetic_flight(changes: list[str]) -> bool:
    return tuple(changes[: len(FLOWN_START)]) == FLOWN_START and tuple(changes[-len(FLOWN_END) :]) == FLOWN_END
