"""The lockstep runner: the plant, the Vicon emulator, both emulated PX4 boards, the top rotor and the
scripted pilot around the daemon, which runs unchanged as its own process (``spero-onboard run``).

One synchronisation per daemon tick (docs/ARCHITECTURE.md, "Lockstep"): the runner sends every sensor
datagram for time t, then the tick ``SPTK(t)``; on ``SPDN(t)`` it collects the daemon's frames in a fixed
order (FC1, FC2). Mocap goes through a ``sim.mocap_link.MocapLink`` (the profile's: WiFi in ``room``, arrival at
capture time in ``ideal``) and each arrival is delivered at its own time between two ticks: the datagrams,
then the mark ``SPAT(t_arrival)``; on ``SPAK`` the runner collects the ODOMETRY the daemon relayed, and the
boards handle it at that arrival time (one more synchronisation per distinct arrival time). The first arrival
after a tick, when the runner already knows it as it sends that tick (WiFi latency: the frame left the Vicon PC
before), goes right after ``SPTK`` as ``SPAE``: the daemon handles it after the tick, while the runner steps,
and its answer ``SPAC`` counts the ODOMETRY it relayed, which the boards collect with the tick's frames and
stamp with the arrival time (``_send_early_arrival``): the same flight, one round trip fewer per tick.

Pipelined (the default, ``command_delay_ticks=1``): while the daemon computes tick t the
runner records the row for t, has the boards handle tick t - dt's commands, steps the plant to t + dt
(zero-order hold; RK4 steps of 2 ms near a surface, 5 ms in the air: ``Plant.advance``) and builds the
sensors of t + dt, so a command computed at t acts over [t + dt, t + 2 dt]: the one tick of delay the
sampled-stability check assumes. Sequential (``command_delay_ticks=0``): the runner waits for tick t's
commands before it steps; they act over
[t, t + dt]. The Vicon emulator's latency (0 frames by default) adds to either.

When the daemon is down (its process exited, or the sim stopped it: the daemon-crash and daemon-hang faults,
a crash of its own), simulated time goes on at real-time pace until the daemon's first actuator command
after it answers again (SPEC section 6), so a restart costs what it would cost in the air. A hung daemon is
killed and restarted after the unit's ``WatchdogSec``, as systemd would. A live daemon that is only slow (a
loaded machine that does not schedule it) is waited for, up to ``CHARGED_ANSWER_TIMEOUT_S`` of wall time: how
busy the machine is never decides a flight.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import json
import math
import os
import secrets
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Literal

from sim.interfaces import PlantTruth
from sim.mocap_link import MocapLink
from sim.pilot import PilotCommand, RcMap, ScriptedPilot
from sim.plant import Plant
from sim.plant_config import PLANT_FAULTS, ImuConfig
from sim.profiles import DEFAULT_PROFILE, Profile, Realisation, profile_named
from sim.progress import FlightProgress
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.inputs import merge_inputs
from sim.px4.params import ParamStore, load_params_file
from sim.record import SimRecord
from sim.scenarios import FaultSpec, Scenario
from sim.supervisor import UNIT_FILE, RestartBudget, Supervisor, UnitStates, read_unit
from sim.vicon import ViconEmulator, ViconEmulatorConfig, measured_pose_ned
from spero_onboard import __version__
from spero_onboard.app.lockstep import parse_counted_ack
from spero_onboard.config import Config, config_hash, load_config
from spero_onboard.control.config import ControlConfig
from spero_onboard.control.stability_cache import CachedStabilityCheck
from spero_onboard.core.states import FlightState
from spero_onboard.modes.core import FlightModeCore
from spero_onboard.px4.params import default_param_file

TICK = b"SPTK"
DONE = b"SPDN"
ARRIVAL = b"SPAT"
ACK = b"SPAK"
EARLY_ARRIVAL = b"SPAE"  # an arrival mark sent right after the tick before it (spero_onboard/app/lockstep.py)
COUNTED_ACK = b"SPAC"
EARLY_MARGIN_S = 1e-9  # an early arrival is strictly before the next tick (one at the tick goes the usual way)
SPIN_S = 0.005  # lockstep: poll for SPDN this long before blocking (the runner has its own core)
FLIP_RANGE_DEG = 190.0
# outage="charged": how long (wall) a live daemon may take to answer a tick before the runner treats it as hung;
# only a guard against a stuck run, never what decides the flight (a daemon the sim hung is known at once)
CHARGED_ANSWER_TIMEOUT_S = 30.0
FIRST_TICK_RETRY_S = 0.01  # a starting daemon's first tick is resent this often (wall) until it answers: a copy
# that waited in its socket is answered again, not ticked twice (spero_onboard/app/daemon.py)
LIVE_WAIT_SLICE_S = 0.2  # a live daemon's answer is awaited in slices of this (wall), its process checked between
Outage = Literal["paced", "charged"]
PR_SET_PDEATHSIG = 1  # linux/prctl.h
DAEMON_FAULTS = frozenset({"daemon-crash", "daemon-hang"})


@dataclass
class RunInfo:
    sim_time_s: float
    files: list[Path] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=dict)


def _free_udp_ports(names: tuple[str, ...]) -> dict[str, int]:
    """Free loopback UDP ports, one per name and all different: every socket is held until the last is bound
    (ports taken one at a time and released can come back twice: a board and the Vicon stand-in once drew the
    same port, EADDRINUSE)."""
    with contextlib.ExitStack() as stack:
        ports: dict[str, int] = {}
        for name in names:
            s = stack.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            s.bind(("127.0.0.1", 0))
            ports[name] = int(s.getsockname()[1])
        return ports


def _euler_zyx(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


DAEMON_TOML = """\
# Written by `spero-onboard sim` for this run: the daemon's config, everything on loopback.
vehicle = "spero1"

[mocap]
source = "vicon"
listen = "127.0.0.1:{vicon_port}"
body = "SPERO"
rate_hz = 50
world = "flu"
euler = "XYZ"
origin_lla = [42.3601, -71.0942, 10.0]
rotor_body = "SPERO_rotor"
wing_body = "SPERO_wing"
# the room's WiFi outages last up to 0.2 s (sim/wifi_link.py), plus up to 20 ms of latency: the default 0.2 s
# would call the mocap lost in the longest of them; PX4 fuses for 0.4 s without a sample
timeout_s = 0.3
room_min_m = {room_min}
room_max_m = {room_max}

[fc1]
url = "udpout:127.0.0.1:{fc1_port}"
system_id = 1

[fc2]
url = "udpout:127.0.0.1:{fc2_port}"
system_id = 2

[control]
loop_hz = 100
actuator_hz = 50
lift_feedforward = {lift_feedforward}
forward_speed_limit_m_s = {forward_limit}

[geofence]
enabled = {geofence}
min_ned_m = [-7.0, -7.0, -6.0]
max_ned_m = [7.0, 7.0, 0.5]

[daemon]
state_file = "{state_dir}/state.json"
log_dir = "{log_dir}"
settle_s = 0.2

[sim]
lockstep = "127.0.0.1:{lockstep_port}"
"""


def _cpus() -> list[int]:
    return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    """For the daemon child (Linux): SIGKILL when the runner dies, even by SIGKILL, so no daemon is left
    waiting for ticks. ``prctl(PR_SET_PDEATHSIG)`` fires when the thread that started the child exits: the
    runner starts it from the thread that runs the loop."""

    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up here, in the parent, before the fork

    def set_death_signal() -> None:
        prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent_pid:  # the runner died before prctl took effect
            os._exit(1)

    return set_death_signal


class NotifySocket:
    """The sim's ``$NOTIFY_SOCKET`` (sd_notify, spoken by spero_onboard/app/notify.py): an abstract AF_UNIX
    datagram socket (no path, so no path-length limit) that receives the sender's credentials, so only the
    main process's notifications count (``NotifyAccess=main``). Datagrams are untrusted: at most 4 KiB each,
    decoded leniently, lines without ``=`` ignored."""

    MAX_DATAGRAM = 4096

    def __init__(self) -> None:
        self.name = f"spero-sim-{os.getpid()}-{secrets.token_hex(6)}"
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_PASSCRED, 1)
        self.sock.bind("\0" + self.name)
        self.sock.setblocking(False)
        self._readable = select.poll()  # drain runs every tick and there is rarely anything: ask before reading
        self._readable.register(self.sock, select.POLLIN)
        self.rejected = 0  # notifications from a process other than the main one

    @property
    def env_value(self) -> str:
        return "@" + self.name  # notify.py's spelling of an abstract address

    def drain(self, main_pid: int | None) -> list[dict[str, str]]:
        out: list[dict[str, str]] = []
        if not self._readable.poll(0):
            return out
        cred_size = socket.CMSG_SPACE(struct.calcsize("iII"))
        while True:
            try:
                data, ancillary, _flags, _addr = self.sock.recvmsg(self.MAX_DATAGRAM, cred_size)
            except (BlockingIOError, InterruptedError):
                return out
            pid = None
            for level, kind, cdata in ancillary:
                if level == socket.SOL_SOCKET and kind == socket.SCM_CREDENTIALS and len(cdata) >= 12:
                    pid = struct.unpack_from("iII", cdata)[0]
            if main_pid is None or pid != main_pid:
                self.rejected += 1
                continue
            fields: dict[str, str] = {}
            for line in data.decode("utf-8", errors="replace").splitlines():
                key, sep, value = line.partition("=")
                if sep:
                    fields[key.strip()] = value.strip()
            out.append(fields)

    def close(self) -> None:
        self.sock.close()


class DaemonProcess:
    """``spero-onboard run`` as a child process; kill/restart/stop for the daemon faults."""

    def __init__(self, config_path: Path, log: IO[bytes] | None, env: Mapping[str, str] | None = None) -> None:
        self.config_path = config_path
        self.log = log
        self.env = dict(env or {})  # what systemd puts in the environment (NOTIFY_SOCKET, WATCHDOG_USEC)
        self.proc: subprocess.Popen[bytes] | None = None
        self.stopped = False  # the sim stopped it (SIGSTOP, the daemon-hang fault)
        self.starts = 0
        # In lockstep the daemon gets a core of its own and the sim keeps the others: the tick ping-pong
        # then never waits for the other process to be scheduled (on one core every wake-up preempts).
        self.cpu: int | None = None

    def start(self) -> None:
        env = dict(os.environ)
        for key in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
            env.pop(key, None)
        env.update(self.env)
        self.stopped = False
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "spero_onboard", "run", "--config", str(self.config_path)],
            stdin=subprocess.DEVNULL,
            stdout=self.log or subprocess.DEVNULL,
            stderr=subprocess.STDOUT if self.log else subprocess.DEVNULL,
            env=env,
            # preexec_fn only calls prctl (looked up before the fork); the runner starts no threads of its own
            preexec_fn=_die_with_parent(os.getpid()) if sys.platform == "linux" else None,  # noqa: PLW1509
        )
        self.starts += 1
        if self.cpu is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(self.proc.pid, {self.cpu})

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def exit_status(self) -> int | None:
        """The ended process's status (exit code, or -signal), None while it runs (or was never started)."""
        return None if self.proc is None else self.proc.poll()

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGCONT)
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.stopped = False

    def hang(self) -> None:
        if self.proc is not None:
            self.proc.send_signal(signal.SIGSTOP)
            self.stopped = True

    def stop(self) -> int | None:
        """SIGTERM (twice if it stays up: the daemon keeps control while armed) and wait."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)
            self.proc.terminate()
            try:
                return self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                try:
                    return self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    return self.proc.wait(timeout=5)
        return self.proc.returncode


class World:
    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int,
        work_dir: Path,
        lift_feedforward: bool,
        realtime: bool = False,
        command_delay_ticks: int = 1,
        imu: ImuConfig | None = None,
        profile: Profile | str | None = None,
        mocap_link: MocapLink | None = None,
        outage: Outage = "paced",
        restart_budget: RestartBudget | None = None,
        unit_file: Path = UNIT_FILE,
        daemon_overrides: Mapping[str, Mapping[str, object]] | None = None,
        board_params: Mapping[int, Mapping[str, float]] | None = None,
        transmitter: RcMap | None = None,
        pin_cpus: bool = True,
        cpus: tuple[int, int] | None = None,
        early_arrivals: bool = True,
    ) -> None:
        """``profile``: the world flown (sim/profiles.py; the mocap link is the profile's unless ``mocap_link``
        is given). ``outage``: while no daemon answers, "paced" runs simulated time at real-time pace (SPEC
        section 6, the default of ``spero-onboard sim``); "charged" charges each restart ``restart_budget`` in
        simulated time and waits for the new daemon without pacing (deterministic: the suite).
        ``daemon_overrides``: ``{section: {key: value}}`` over the daemon's config (broken systems in tests);
        ``board_params``: parameter overrides per board system id; ``transmitter``: the pilot's channel map
        (default: the daemon's own ``[rc]``). ``pin_cpus``: in lockstep on >= 2 cores, give the daemon a core of
        its own and poll for its answers (off when several flights share the machine: a campaign). ``cpus``:
        (the runner's core, the daemon's core) chosen by the caller (a campaign's worker with a pair of its own):
        the flight runs on those two as ``pin_cpus`` would, both processes polling for each other's answers.
        ``early_arrivals``: send the first mocap arrival after a tick with that tick (``SPAE``, see the module's
        docstring); off, every arrival has its own round trip before its tick (the same flight, slower)."""
        if command_delay_ticks not in (0, 1):
            raise ValueError(f"command_delay_ticks is 0 or 1, got {command_delay_ticks}")
        if outage not in ("paced", "charged"):
            raise ValueError(f"outage is 'paced' or 'charged', got {outage!r}")
        self.outage: Outage = outage
        self.pin_cpus = pin_cpus
        self.cpus = cpus
        self.restart_budget = restart_budget or RestartBudget()
        if profile is None:
            profile = scenario.profile or DEFAULT_PROFILE
        self.profile = profile_named(profile) if isinstance(profile, str) else profile
        self.realisation: Realisation = self.profile.realise(seed)
        if imu is None:
            imu = self.profile.imu
        self.scenario = scenario
        self.command_delay_ticks = command_delay_ticks
        self.seed = seed
        self.realtime = realtime
        self.work_dir = work_dir
        ports = _free_udp_ports(("vicon_port", "fc1_port", "fc2_port", "lockstep_port"))
        (work_dir / "logs").mkdir(parents=True, exist_ok=True)
        self.config_path = work_dir / "daemon.toml"
        text = DAEMON_TOML.format(
            **ports,
            lift_feedforward="true" if lift_feedforward else "false",
            geofence="false" if scenario.open_air else "true",
            # open air (trimmed forward flight) goes far beyond any room: the capture volume is the sky
            room_min="[-5000.0, -5000.0, -50.0]" if scenario.open_air else "[-20.0, -20.0, -2.0]",
            room_max="[5000.0, 5000.0, 1000.0]" if scenario.open_air else "[20.0, 20.0, 20.0]",
            forward_limit=25.0 if scenario.open_air else ControlConfig().forward_speed_limit_m_s,
            state_dir=work_dir,
            log_dir=work_dir / "logs",
        )
        self.config_path.write_text(_override_toml(text, daemon_overrides or {}))
        self.config = load_config(self.config_path)
        rc = self.config.rc
        self.rcmap = transmitter or RcMap(
            kill=rc.kill_channel, arm=rc.arm_channel, mode=rc.mode_channel, yaw=rc.yaw_channel, thrust=rc.thrust_channel
        )
        self.loop_hz = self.config.control.loop_hz
        self.dt_s = 1.0 / self.loop_hz
        real = self.realisation
        self.plant = Plant(self.config.physics, real.plant, seed=seed)
        vicon_cfg = real.vicon_config(ViconEmulatorConfig(rotor_name="SPERO_rotor", wing_name="SPERO_wing"))
        self.vicon = ViconEmulator(vicon_cfg, seed=seed + 1)
        self.mocap_link: MocapLink = mocap_link if mocap_link is not None else real.mocap_link()
        overrides = board_params or {}
        self.fc1 = Fc1Board(
            port=ports["fc1_port"],
            params=ParamStore(load_params_file(default_param_file(1)), overrides.get(1)),
            seed=seed + 2,
            imu=imu,  # each board's own IMU (seeded apart); IDEAL_IMU: no noise, no bias
            # keep_first_partner=False: the daemon's udpout link comes from a new ephemeral port after a restart,
            # and a real PX4 would keep answering the dead one; until the sim's daemon listens on the boards'
            # "-o" port (udpin, the same address every run), the sim's boards answer the last sender
            keep_first_partner=False,
        )
        self.fc2 = Fc2Board(
            port=ports["fc2_port"],
            params=ParamStore(load_params_file(default_param_file(2)), overrides.get(2)),
            vehicle=self.config.physics,
            seed=seed + 3,
            keep_first_partner=False,
            imu=imu,
        )
        self.pilot = ScriptedPilot(scenario.actions, obeys_flip=scenario.pilot_obeys_flip)
        self.vicon_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vicon_addr = ("127.0.0.1", ports["vicon_port"])
        self.tick_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tick_sock.bind(("127.0.0.1", 0))
        self.tick_addr = ("127.0.0.1", ports["lockstep_port"])
        self.daemon_log = (work_dir / "daemon.log").open("ab")
        # systemd, as the shipped unit configures it: its notify socket, its watchdog, its restarts
        self.unit = read_unit(unit_file)
        self.supervisor = Supervisor(self.unit)
        self.notify = NotifySocket()
        env = {"NOTIFY_SOCKET": self.notify.env_value}
        if self.unit.watchdog_s:
            env["WATCHDOG_USEC"] = str(round(self.unit.watchdog_s * 1e6))
        self.daemon = DaemonProcess(self.config_path, self.daemon_log, env)
        self.record = SimRecord(scenario=scenario.name, seed=seed, command_delay_ticks=command_delay_ticks)
        self.record.config_hash = config_hash(self.config_path)
        self._statustexts_seen = [0, 0]
        # the daemon's faults act between two of its ticks (after SPDN), the others where the sensors are built
        self._fault_events: list[tuple[float, FaultSpec, bool]] = []
        self._daemon_fault_events: list[tuple[float, FaultSpec, bool]] = []
        for f in scenario.faults:
            events = self._daemon_fault_events if f.name in DAEMON_FAULTS else self._fault_events
            events.append((f.t_s, f, True))
            if f.duration_s is not None:
                events.append((f.t_s + f.duration_s, f, False))
        self._fault_events.sort(key=lambda e: e[0])
        self._daemon_fault_events.sort(key=lambda e: e[0])
        self._outage_since: tuple[float, int] | None = None  # (t, FC1 actuator commands) when control was lost
        self._down = False  # no daemon to tick (outage="charged": dead, hung, restarting, or systemd gave up)
        self._resume_at: float | None = None  # outage="charged": when the restarted daemon's budget is spent
        self._spin = False  # set when the runner and the daemon have a core each (lockstep, >= 2 cores)
        self._mark_seq = 0  # SPAT sequence numbers
        self._held_arrivals: list[tuple[float, bytes]] = []  # taken from the link early, delivered the usual way
        self._answer = b""  # the last answer _wait_answer matched
        self.early_arrivals = early_arrivals
        self.early_sent = 0  # arrivals sent as SPAE
        self.early_split_errors = 0  # SPAC counts that did not match the boards' sockets (never expected)

    # ------------------------------------------------------------------ the loop
    def run(self, progress: IO[str] | FlightProgress | None = None) -> SimRecord:
        wall0 = time.perf_counter()
        cpus = _cpus()
        affinity = set(cpus) if cpus else None
        if not self.realtime and self.cpus is not None and set(self.cpus) <= set(cpus):
            self.daemon.cpu = self.cpus[1]
            os.sched_setaffinity(0, {self.cpus[0]})
            self._spin = True
        elif not self.realtime and len(cpus) >= 2 and self.pin_cpus:
            self.daemon.cpu = cpus[-1]
            os.sched_setaffinity(0, set(cpus[:-1]))
            self._spin = True
        self.supervisor.request_start(0.0)
        _warm_stability_cache(self.config)
        self.daemon.start()
        try:
            self._wait_first_answer()
            self._loop(progress, wall0)
        finally:
            self.record.wall_time_s = time.perf_counter() - wall0
            self.record.daemon_restarts = self.supervisor.restarts
            self.record.supervisor = self.supervisor.summary()
            self.record.supervisor["notifications_rejected"] = self.notify.rejected
            self.record.profile = self.realisation.summary()
            self.record.mocap_link = dict(self.mocap_link.counters())
            self.record.outage = self.outage
            self.record.restart_budget = self.restart_budget.phases() if self.outage == "charged" else {}
            self.daemon.stop()
            self.close()
            if affinity is not None:
                os.sched_setaffinity(0, affinity)
        return self.record

    def close(self) -> None:
        for s in (self.vicon_sock, self.tick_sock):
            s.close()
        self.fc1.close()
        self.fc2.close()
        self.notify.close()
        self.daemon_log.close()

    def _wait_first_answer(self) -> None:
        """The daemon needs a moment to start; tick 0 is retried on the wall clock until it answers."""
        deadline = time.monotonic() + 30.0
        # the sensors of t = 0 are sent once (they wait in the daemon's sockets); only the tick is retried,
        # so how long the daemon takes to start changes nothing in the flight
        self._first_sensors()
        while time.monotonic() < deadline:
            if not self.daemon.alive():
                raise RuntimeError(f"the daemon exited at start-up; see {self.work_dir / 'daemon.log'}")
            self._send_tick(0, 0)
            if self._wait_done(0, FIRST_TICK_RETRY_S):
                self.fc1.collect()
                self.fc2.collect()
                return
        raise RuntimeError(f"the daemon did not answer the lockstep tick in 30 s; see {self.work_dir / 'daemon.log'}")

    def _first_sensors(self) -> None:
        """The sensors of t = 0, sent once; the mocap arriving by then goes without a mark (the daemon is still
        starting: lost, as on the rig)."""
        self._build_sensors(0.0)
        self._send_sensors()
        for _t, dgram in self.mocap_link.arrivals_until(0.0):
            self.vicon_sock.sendto(dgram, self.vicon_addr)

    def _loop(self, progress: IO[str] | FlightProgress | None, wall0: float) -> None:
        """The lockstep: per tick, the sensors of t go out, then SPTK(t); the daemon answers SPDN when its
        commands are in the boards' sockets; the boards collect them at once (so the next tick's frames
        never mix in).

        ``command_delay_ticks`` 1 (the default, pipelined): while the daemon computes tick k, the runner
        handles tick k - 1's commands, steps the plant from t to t + dt and builds the sensors of t + dt,
        so both processes work at the same time; a command computed from the sensors of t acts over
        [t + dt, t + 2 dt], one tick of computation and transport delay as on the rig. 0 (sequential):
        the runner waits for tick k's commands before it steps, and they act over [t, t + dt].

        After each tick the supervisor (systemd, ``_supervise``) sees the daemon's notifications and exits
        and acts. While no daemon is in control, ``outage="paced"`` runs simulated time at real-time pace
        (the ticks still go out, a restarted daemon picks them up); ``outage="charged"`` sends nothing to a
        daemon that is dead, hung or still within its restart budget, and retries the restarted daemon's
        first tick on the wall clock without advancing simulated time."""
        n_ticks = round(self.scenario.duration_s * self.loop_hz)
        dt = self.dt_s
        pipelined = self.command_delay_ticks == 1
        paced_wall0: float | None = None
        paced_sim0 = 0.0
        last_progress = -1.0
        # tick 0 was answered in _wait_first_answer; its commands are collected in the boards
        if pipelined:
            self._advance_to(dt)  # with the boards' outputs of before tick 0's commands
        for k in range(1, n_ticks + 1):
            t = k * dt
            t_ns = k * round(dt * 1e9)
            if not pipelined:
                self._handle_commands((k - 1) * dt)
                self._advance_to(t)
            pacing = self.realtime or (self.outage == "paced" and self._outage_since is not None)
            ticking = not self._down
            first_after_restart = ticking and self._resume_at is not None
            recorded = mocap_lost = False
            if ticking:
                if first_after_restart:
                    self._discard_sensors(t)  # the new daemon's sockets may not be bound yet: nothing it might miss
                else:
                    self._send_sensors()
                    # the mocap arrivals up to t, each at its own time; the row for t while the daemon handles the
                    # first of them
                    recorded, mocap_lost = self._deliver_mocap(t, pacing, functools.partial(self._meanwhile, t))
                self._send_tick(t_ns, k)
            else:
                self._discard_sensors(t)
            early = None
            supervised = False  # systemd already saw this tick (in the early arrival's SPAC wait)
            if (
                self.early_arrivals
                and ticking
                and not first_after_restart
                and k < n_ticks
                and not pacing
                and self._steady(t + dt)
            ):
                early = self._send_early_arrival(t + dt)
            # while the daemon computes tick k: the row for t, then (pipelined) the step to t + dt
            if not recorded:
                self._record(t)
            if progress is not None and (t - last_progress >= 2.0 or k == n_ticks):
                last_progress = t
                self._progress(progress, t, wall0)
            if pipelined:
                self._handle_commands(t)
                if k < n_ticks:
                    self._advance_to(t + dt)
            if ticking:
                if first_after_restart:
                    answered = self._retry_tick(t_ns, k)
                    self._resume_at = None
                elif self.outage == "charged" and not self.realtime:
                    answered = self._wait_live(DONE, k)  # as long as the daemon lives
                else:
                    answered = self._wait_done(k, 0.0) if pacing or mocap_lost else self._wait_live(DONE, k)
                if (mocap_lost or not answered) and self._outage_since is None and not self.realtime:
                    # here, after the boards handled what it sent before it went silent
                    self._mark_down(t, f"daemon silent ({self._why_silent()})")
                if early is not None and answered:
                    supervised = self._collect_early(t, *early)
                elif answered or self.outage == "paced":
                    self.fc1.collect()
                    self.fc2.collect()
            self._apply_daemon_faults(t + dt)  # between two ticks, so a kill never lands mid-tick
            if not supervised:
                self._supervise(t)
            if self._outage_since is not None and self.fc1.actuator_commands > self._outage_since[1]:
                self.record.events.append((t, "sim", "daemon back in control" + (": lockstep resumed" * pacing)))
                self._outage_since = None
                paced_wall0 = None
            if pacing:
                if paced_wall0 is None:
                    paced_wall0, paced_sim0 = time.monotonic(), t
                delay = (t - paced_sim0) - (time.monotonic() - paced_wall0)
                if delay > 0:
                    time.sleep(delay)
                self.record.realtime_paced_s += dt
        if progress is not None and not hasattr(progress, "update"):
            progress.write("\n")

    def _meanwhile(self, t: float) -> None:
        """While the daemon handles the first mocap arrival before tick ``t``: the row for ``t``, and the decoding
        of the commands the boards collected after the last SPDN (otherwise done in the step after the tick)."""
        self._record(t)
        self.fc1.preparse()
        self.fc2.preparse()

    def _steady(self, t_next: float) -> bool:
        """Nothing but the daemon's own answers can change before ``t_next``: in control, no daemon fault due and
        systemd leaving the unit alone, so an arrival handed to the daemon early meets the daemon it would meet."""
        if self._outage_since is not None or self._down or self.realtime:
            return False
        events = self._daemon_fault_events
        if events and events[0][0] <= t_next + 1e-9:
            return False
        return self.supervisor.steady_until(t_next)

    def _send_early_arrival(self, t_next: float) -> tuple[float, int] | None:
        """After ``SPTK``: the first mocap arrival before ``t_next`` that the link already holds, sent with
        ``SPAE`` (the daemon handles it once the tick is answered); the later ones before ``t_next`` are kept
        for the usual delivery. Returns (arrival time, mark seq), or None when there is none."""
        arrivals = self.mocap_link.arrivals_until(t_next - EARLY_MARGIN_S)
        if not arrivals:
            return None
        t_a = arrivals[0][0]
        sock, addr = self.vicon_sock, self.vicon_addr
        i, n = 0, len(arrivals)
        while i < n and arrivals[i][0] == t_a:
            sock.sendto(arrivals[i][1], addr)
            i += 1
        self._held_arrivals = arrivals[i:]
        self._mark_seq += 1
        self.tick_sock.sendto(EARLY_ARRIVAL + struct.pack("<QI", round(t_a * 1e9), self._mark_seq), self.tick_addr)
        self.early_sent += 1
        return t_a, self._mark_seq

    def _collect_early(self, t: float, t_a: float, seq: int) -> bool:
        """After SPDN: wait for the early arrival's SPAC, then collect the tick's frames and the arrival's ODOMETRY
        (the last of each board's datagrams, as many as SPAC counts), stamped with the arrival time.

        While the daemon handles the arrival, the runner collects the tick's frames (all in the boards' sockets at
        SPDN; the arrival's ODOMETRY may follow them at any moment: ``collect_split`` tells them apart by position)
        and sends the boards' telemetry for the next tick, which the daemon reads only in that tick (an arrival
        reads the mocap socket alone): both off the path from SPAC to the next SPTK. Only here, where ``_steady``
        held, so nothing but a daemon that fails now (no SPAC, or an exit seen by ``_supervise``) would have had that
        telemetry discarded: it then sits unread in the dead or silent daemon's socket.

        systemd (``_supervise``) sees the tick here too, before the SPAC wait rather than after it: the daemon's
        notifications of the tick are all in before its SPDN (it sends none for an arrival), and ``_steady`` held,
        so nothing is due before the next tick. True when it did and the SPAC came; False (SPAC missing) and the
        loop supervises after it as usual, where the daemon's exit is seen."""
        self.fc1.collect()
        self.fc2.collect()
        self._send_sensors()
        self._supervise(t)
        counted = parse_counted_ack(self._answer) if self._wait_live(COUNTED_ACK, seq) else None
        if counted is None:
            self.fc1.collect()
            self.fc2.collect()
            self._mark_down(t, f"daemon silent after a mocap arrival ({self._why_silent()})")
            return False
        n1, n2 = counted[2]
        ok1 = self.fc1.collect_split(t_a, n1)
        ok2 = self.fc2.collect_split(t_a, n2)
        if not (ok1 and ok2):
            self.early_split_errors += 1
            self.record.events.append((t, "sim", f"lockstep: SPAC counts {n1}/{n2} do not match the boards' sockets"))
        return True

    def _mark_down(self, t: float, why: str) -> None:
        """No daemon in control from ``t``: charged, nothing more goes to it; paced, real-time pacing starts."""
        if self._outage_since is None:
            self._outage_since = (t, self.fc1.actuator_commands)
            self.record.events.append((t, "sim", why + ("" if self.outage == "charged" else ": real-time pacing")))
        if self.outage == "charged":
            self._down = True

    def _wait_live(self, magic: bytes, seq: int) -> bool:
        """Wait (wall clock) for ``magic`` with ``seq`` while the daemon's process runs: False at once when it has
        exited or the sim stopped it (SIGSTOP), else after CHARGED_ANSWER_TIMEOUT_S, a guard against a daemon
        stuck in its own code; never because the machine is slow to schedule it."""
        # the process is checked (a waitpid) only when the answer is not in within the spin: the common case
        # costs no system call for it, and a daemon that died is known SPIN_S later, with the same answers read
        first = min(SPIN_S, LIVE_WAIT_SLICE_S) if self._spin else 0.0
        if not self.daemon.stopped and self._wait_answer(magic, seq, first):
            return True
        deadline = time.monotonic() + CHARGED_ANSWER_TIMEOUT_S  # from here: the spin above is a few ms at most
        while True:
            if not self.daemon.alive() or self.daemon.stopped:
                return self._wait_answer(magic, seq, 0.0)  # what it sent before it went
            if self._wait_answer(magic, seq, LIVE_WAIT_SLICE_S):
                return True
            if time.monotonic() >= deadline:
                return False

    def _why_silent(self) -> str:
        if not self.daemon.alive():
            return "its process exited"
        if self.daemon.stopped:
            return "its process is stopped"
        return f"no answer within {CHARGED_ANSWER_TIMEOUT_S:g} s (wall) from a running process"

    def _retry_tick(self, t_ns: int, seq: int) -> bool:
        """The restarted daemon's first tick (outage="charged"): resent on the wall clock until it answers, as at
        start-up; simulated time waits. False if it exits first or stays silent CHARGED_ANSWER_TIMEOUT_S."""
        deadline = time.monotonic() + CHARGED_ANSWER_TIMEOUT_S
        while time.monotonic() < deadline:
            if self._wait_done(seq, FIRST_TICK_RETRY_S):
                return True
            if not self.daemon.alive():
                return False
            self._send_tick(t_ns, seq)
        return False

    def _discard_sensors(self, t: float) -> None:
        """No daemon to receive them: the mocap arriving by ``t`` and the boards' telemetry are lost."""
        self.mocap_link.arrivals_until(t)
        self._held_arrivals = []
        self.fc1.discard_queued()
        self.fc2.discard_queued()

    def _deliver_mocap(self, t: float, pacing: bool, meanwhile: Callable[[], None]) -> tuple[bool, bool]:
        """Every mocap datagram that reaches the daemon at or before ``t``, at its arrival time: per distinct
        arrival time the datagrams, then ``SPAT``; on ``SPAK`` the boards collect the ODOMETRY it relayed,
        stamped with that arrival time. ``meanwhile`` runs while the daemon handles the first arrival. Returns
        whether it ran, and whether an SPAK never came (the daemon is lost: the caller marks it down)."""
        arrivals = self.mocap_link.arrivals_until(t)
        if self._held_arrivals:
            arrivals = self._held_arrivals + arrivals
            self._held_arrivals = []
        ran = lost = False
        sock, addr = self.vicon_sock, self.vicon_addr
        i, n = 0, len(arrivals)
        while i < n:
            t_a = arrivals[i][0]
            while i < n and arrivals[i][0] == t_a:
                sock.sendto(arrivals[i][1], addr)
                i += 1
            self._mark_seq += 1
            self.tick_sock.sendto(ARRIVAL + struct.pack("<QI", round(t_a * 1e9), self._mark_seq), self.tick_addr)
            if not ran:
                meanwhile()
                ran = True
            answered = (
                self._wait_answer(ACK, self._mark_seq, 0.0) if pacing or lost else self._wait_live(ACK, self._mark_seq)
            )
            if not answered and not pacing:
                lost = True
            self.fc1.collect(t_a)
            self.fc2.collect(t_a)
        return ran, lost

    def _supervise(self, t: float) -> None:
        """systemd: the daemon's notifications (READY=1, WATCHDOG=1), its exit, then what the unit says to do
        (sim/supervisor.py). A watchdog timeout kills the daemon; a due restart starts a new one."""
        sup = self.supervisor
        daemon = self.daemon
        for fields in self.notify.drain(daemon.pid):
            sup.on_notify(t, fields)
        status = daemon.exit_status()
        if status is not None and sup.state in (UnitStates.STARTING, UnitStates.RUNNING):
            sup.on_exit(t, status)
            self._mark_down(t, f"daemon exited ({'signal ' + str(-status) if status < 0 else 'status ' + str(status)})")
        action = sup.due(t)
        if action in ("kill-watchdog", "kill-start-timeout"):
            daemon.kill()
            self.record.events.append((t, "sim", f"systemd: {sup.events[-1][1]}"))
            sup.on_exit(t, -int(signal.SIGABRT) if action == "kill-watchdog" else -int(signal.SIGTERM))
            self._mark_down(t, "daemon killed by systemd")
            action = sup.due(t)
        if action == "start":
            if sup.request_start(t):
                daemon.start()
                self.record.events.append((t, "sim", f"systemd restarts the daemon (restart {sup.restarts})"))
                if self._outage_since is not None:  # back in control = this daemon's first command reaching FC1
                    self._outage_since = (self._outage_since[0], self.fc1.actuator_commands)
                if self.outage == "charged":
                    self._resume_at = t + self.restart_budget.total_s
            else:
                self.record.events.append((t, "sim", f"systemd: {sup.gave_up}"))
        if self._down and self._resume_at is not None and t + 1e-9 >= self._resume_at:
            self._down = False  # the next tick is the new daemon's first (retried until it answers)

    def _handle_commands(self, t: float) -> None:
        """The boards handle the daemon's collected frames at ``t``."""
        self.fc1.handle_collected(t)
        self.fc2.handle_collected(t)
        self._read_statustexts(t)

    def _advance_to(self, t: float) -> None:
        """Step the plant from t - dt to ``t`` with the boards' outputs, apply the faults due, and build
        (queue, not send) the sensors of ``t``. The boards' outputs change only when they handle commands
        or step, so they are read once."""
        inputs = merge_inputs(self.fc1.outputs(), self.fc2.outputs(), self._flip_target_deg)
        self.plant.advance(inputs, self.dt_s)
        self._apply_faults(t)
        self._build_sensors(t)

    # ------------------------------------------------------------------ pieces
    @property
    def _flip_target_deg(self) -> float:
        # top rotor: receiver pulse 1000..2000 us -> RP2040 -> servo 500..2500 us -> 0..190 deg
        return FLIP_RANGE_DEG if self._pilot_cmd.flip_same else 0.0

    _pilot_cmd: PilotCommand = PilotCommand()
    _rc_for: PilotCommand | None = None  # the command the boards' RC channels were last set from
    _truth: PlantTruth | None = None  # the plant's truth at the last sensor time (read once per tick)

    def _build_sensors(self, t: float) -> None:
        """The pilot's RC, the boards' step and the Vicon frame at ``t``, queued for ``_send_sensors``."""
        cmd = self._pilot_cmd = self.pilot.command(t)
        if cmd is not self._rc_for:  # the pilot returns the same command while nothing changes: so do the pulses
            self._rc_for = cmd
            channels = self.rcmap.encode(cmd)
            self.fc1.set_rc(channels)
            self.fc2.set_rc(channels)
        # the plant stands still until the next step: read it once, without the diagnostics the row does not use
        truth = self._truth = self.plant.truth(diagnostics=False)
        self.fc1.step(t, truth, send=False)
        self.fc2.step(t, truth, send=False)
        # the frame leaves the Vicon PC at its capture time; the link says when it reaches the Pi
        self.mocap_link.send(t, self.vicon.frame(t, truth))

    def _send_sensors(self) -> None:
        """Send what ``_build_sensors`` queued of FC1's and FC2's telemetry (mocap: ``_deliver_mocap``)."""
        self.fc1.flush()
        self.fc2.flush()

    def _send_tick(self, t_ns: int, seq: int) -> None:
        self.tick_sock.sendto(TICK + struct.pack("<QI", t_ns, seq), self.tick_addr)

    def _wait_done(self, seq: int, timeout_s: float) -> bool:
        """Wait (wall clock) for SPDN(seq); older answers are discarded."""
        return self._wait_answer(DONE, seq, timeout_s)

    def _wait_answer(self, magic: bytes, seq: int, timeout_s: float) -> bool:
        """Wait (wall clock) for ``magic`` (SPDN or SPAK) with ``seq``; older answers and the other kind are
        discarded.

        In lockstep the runner has a core of its own: it polls the socket for up to ``SPIN_S`` before it
        blocks, so the answer is seen without a scheduler wake-up (the common case: a daemon tick takes
        well under a millisecond)."""
        deadline = time.monotonic() + timeout_s
        sock = self.tick_sock
        if self._spin and timeout_s > 0.0:
            sock.setblocking(False)
            spin_until = time.monotonic() + min(SPIN_S, timeout_s)
            while True:
                try:
                    data = sock.recv(64)
                except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                    if time.monotonic() >= spin_until:
                        break
                    os.sched_yield()  # a busy machine: whoever else is runnable on this core goes first
                    continue
                if len(data) >= 16 and data[:4] == magic:
                    _t_ns, got = struct.unpack_from("<QI", data, 4)
                    if got >= seq:
                        self._answer = data
                        return True
        while True:
            remaining = deadline - time.monotonic()
            sock.settimeout(max(remaining, 0.0) if remaining > 0 else 0.0)
            try:
                data = sock.recv(64)
            except (BlockingIOError, TimeoutError, InterruptedError):
                return False
            except ConnectionRefusedError:
                if remaining <= 0:
                    return False
                continue
            if len(data) >= 16 and data[:4] == magic:
                _t_ns, got = struct.unpack_from("<QI", data, 4)
                if got >= seq:
                    self._answer = data
                    return True

    def _apply_faults(self, t: float) -> None:
        self._apply_due(self._fault_events, t)

    def _apply_daemon_faults(self, t: float) -> None:
        self._apply_due(self._daemon_fault_events, t)

    def _apply_due(self, events: list[tuple[float, FaultSpec, bool]], t: float) -> None:
        while events and events[0][0] <= t + 1e-9:
            _t, spec, active = events.pop(0)
            self._set_fault(spec, active, t)

    def _set_fault(self, spec: FaultSpec, active: bool, t: float) -> None:
        name = spec.name
        self.record.events.append((t, "fault", f"{name} {'on' if active else 'off'}"))
        if name in PLANT_FAULTS:
            self.plant.set_fault(name, active)
        elif name == "mocap-dropout":
            self.vicon.set_dropout(active)
        elif name == "mocap-jump":
            self.vicon.set_jump((0.5, 0.0, 0.0) if active else None)
        elif name in ("fc1-link-loss", "fc2-link-loss"):
            (self.fc1 if name.startswith("fc1") else self.fc2).set_link_up(not active)
        elif name in ("fc1-reboot", "fc2-reboot"):
            if active:
                (self.fc1 if name.startswith("fc1") else self.fc2).reboot(t)
        elif name == "daemon-crash":
            if active:
                self.daemon.kill()
        elif name == "daemon-hang":
            if active:
                self.daemon.hang()
                if self.outage == "charged":  # the runner knows it stopped it: it waits for no answer
                    self._mark_down(t, "daemon hung (SIGSTOP)")
        else:
            raise ValueError(f"fault {name!r} has no handler in sim/world.py")
        if active:
            self.record.faults.append({"name": name, "t_s": round(t, 3), "outcome": "", "safe": False})

    def _read_statustexts(self, t: float) -> None:
        for i, board in enumerate((self.fc1, self.fc2)):
            texts = board.statustexts
            if len(texts) == self._statustexts_seen[i]:  # the common case, nothing new: no empty slice
                continue
            for text in texts[self._statustexts_seen[i] :]:
                if i == 1 or "flip" in text.lower():
                    self.record.events.append((t, f"fc{i + 1}", text))
                self.pilot.on_statustext(text, t)
            self._statustexts_seen[i] = len(texts)

    def _record(self, t: float) -> None:
        truth: PlantTruth = self._truth if self._truth is not None else self.plant.truth()
        roll, pitch, yaw = _euler_zyx(truth.q_frd_to_ned_wxyz)
        fc2 = self.fc2
        sp = fc2.setpoint
        # FC2's setpoint is in its EKF's local frame: take out an origin-before-fusion z offset if there is one
        x, y, z = truth.pos_ned_m
        spx, spy, spz = sp.pos_ned_m
        qt = truth.quad_thrust_n
        isfinite = math.isfinite
        mocap = measured_pose_ned(self.vicon.last_body)
        self.record.rows.append(
            (
                t,
                float(self.companion_state()),
                x,
                y,
                z,
                roll,
                pitch,
                yaw,
                spx if isfinite(spx) else x,
                spy if isfinite(spy) else y,
                (spz - fc2.ekf_origin_z_offset_m) if isfinite(spz) else z,
                sp.roll_rad,
                sp.pitch_rad,
                sp.yaw_rad,
                truth.rotor_speed_rad_s,
                truth.rotor_angle_rad,
                truth.cb_tilt_left_deg,
                truth.cb_tilt_right_deg,
                truth.cb_thrust_left_n,
                truth.cb_thrust_right_n,
                truth.cop_rail_m,
                truth.wing_flip_deg,
                1.0 if truth.wing_latched else 0.0,
                sum(qt),
                truth.airspeed_m_s,
                1.0 if truth.landed else 0.0,
                float(int(fc2.vtol_state)),
                self._pilot_cmd.climb_stick,
                *truth.vel_ned_m_s,
                *self._fc2_estimate(),
                *mocap,
                float(self.fc1.actuator_commands),
                1.0 if self._pilot_cmd.kill else 0.0,
                truth.extras.get("rotor_motor_torque_n_m", 0.0),
                truth.extras.get("quad_yaw_torque_n_m", 0.0),
                truth.extras.get("cb_yaw_torque_n_m", 0.0),
                self._fc2_yaw_cmd_n_m(),
            )
        )

    def _fc2_yaw_cmd_n_m(self) -> float:
        """The quads' yaw moment FC2 commands: its throttles (PX4 quad-x: motors 1, 2 +yaw, 3, 4 -yaw) on nominal
        motors, as its allocation assumes."""
        q0, q1, q2, q3 = self.fc2.quad_throttle()  # outputs().quad_throttle
        p = self.plant.params
        return p.quad_yaw_moment_m * p.quad_max_thrust_n * (q0 + q1 - q2 - q3)

    def _fc2_estimate(self) -> tuple[float, ...]:
        """FC2's estimate for the record: position (world frame), velocity, attitude, validity."""
        ekf = self.fc2.ekf
        x, y, z = ekf.pos_ned_m
        r, p, yw = ekf.euler_rad()
        return (x, y, z - ekf.local_z_offset_m, *ekf.vel_ned_m_s, r, p, yw, 1.0 if ekf.navigating else 0.0)

    def companion_state(self) -> int:
        """The daemon's state, from its companion HEARTBEAT's custom_mode as FC2 saw it (-1: none yet)."""
        mode = getattr(self.fc2, "companion_custom_mode", None)
        return -1 if mode is None else int(mode)

    def _progress(self, out: IO[str] | FlightProgress, t: float, wall0: float) -> None:
        state = self.companion_state()
        name = FlightState(state).name if 0 <= state <= 10 else "—"
        truth = self._truth if self._truth is not None else self.plant.truth()
        sp = self.fc2.setpoint
        ez = truth.pos_ned_m[2] - sp.pos_ned_m[2] if math.isfinite(sp.pos_ned_m[2]) else math.nan
        wall = time.perf_counter() - wall0
        status = (
            f"{name:26s} rotor {truth.rotor_speed_rad_s:5.1f} rad/s  height {-truth.pos_ned_m[2]:5.2f} m  "
            f"z err {ez:+.3f} m"
        )
        if hasattr(out, "update"):  # a progress bar (sim/progress.py)
            out.update(t, status)
            return
        out.write(f"\r t {t:6.1f} s  {status}  ({t / max(wall, 1e-9):4.1f}x)   ")
        out.flush()


def _warm_stability_cache(cfg: Config) -> None:
    """What systemd's StateDirectory holds on the rig after the first start: the daemon's start-up stability
    check passed for this config (spero_onboard/control/stability_cache.py), so the daemon answers it from the
    cache instead of importing numpy at every start (~0.1 s of its start-up; here ~10 ms, numpy being loaded).
    The same check, the same key, written where the daemon looks (beside ``[daemon] state_file``): a config
    that fails it writes nothing, and the daemon refuses it itself, as it would without this."""
    state = cfg.daemon.state_file  # the cache's place: spero_onboard/app/build.py stability_check
    if not state:
        return
    check = CachedStabilityCheck(Path(state).parent)
    with contextlib.suppress(Exception):  # whatever is wrong with the config is the daemon's to report
        FlightModeCore(cfg.modes, cfg.control, cfg.actuators, cfg.physics, stability_check=check)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"daemon config override: {v!r} is not a TOML scalar or list")


def _override_toml(text: str, overrides: Mapping[str, Mapping[str, object]]) -> str:
    """``text`` (the daemon's config as written above) with ``{section: {key: value}}`` set: a key already
    in its section is replaced, a new one added after the section's header, a new section appended."""
    lines = text.splitlines()
    for section, values in overrides.items():
        header = f"[{section}]"
        if header not in lines:
            lines += ["", header]
        start = lines.index(header) + 1
        end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
        for key, value in values.items():
            line = f"{key} = {_toml_value(value)}"
            at = next((i for i in range(start, end) if lines[i].split("=")[0].strip() == key), None)
            if at is None:
                lines.insert(start, line)
                end += 1
            else:
                lines[at] = line
    return "\n".join(lines) + "\n"


def run_scenario(
    scenario: Scenario,
    *,
    seed: int,
    realtime: bool,
    out_dir: Path | None,
    lift_feedforward: bool,
    progress: IO[str] | FlightProgress | None,
    command_delay_ticks: int = 1,
    **world_options: object,
) -> tuple[SimRecord, RunInfo]:
    """Fly one scenario; returns the record and what was written. ``world_options`` go to ``World`` (profile,
    outage, restart_budget, daemon_overrides, board_params, transmitter, mocap_link, unit_file)."""
    if out_dir is not None:
        work = out_dir / ("run" if lift_feedforward else "run-no-feedforward")
        if work.exists():
            shutil.rmtree(work)  # a previous flight's logs must not mix with this one's
        work.mkdir(parents=True)
        world = World(
            scenario,
            seed=seed,
            work_dir=work,
            lift_feedforward=lift_feedforward,
            realtime=realtime,
            command_delay_ticks=command_delay_ticks,
            **world_options,  # type: ignore[arg-type]
        )
        rec = world.run(progress)
        files = [world.config_path, work / "daemon.log"]
        if lift_feedforward:
            files.insert(0, _collect_tlog(work / "logs", out_dir / "flight.tlog"))
    else:
        with tempfile.TemporaryDirectory(prefix="spero-sim-") as tmp:
            world = World(
                scenario,
                seed=seed,
                work_dir=Path(tmp),
                lift_feedforward=lift_feedforward,
                realtime=realtime,
                command_delay_ticks=command_delay_ticks,
                **world_options,  # type: ignore[arg-type]
            )
            rec = world.run(progress)
            files = []
    judge_faults(rec)
    info = RunInfo(sim_time_s=scenario.duration_s, files=files, versions={"spero-onboard": __version__})
    return rec, info


def _collect_tlog(log_dir: Path, dest: Path) -> Path:
    """DIR/flight.tlog: the daemon's tlogs of this flight (one per daemon start, rotated parts in order)
    joined into one. A tlog is a plain sequence of (timestamp, frame) records, so joining keeps it valid."""
    parts = sorted(log_dir.glob("*/flight-*.tlog"))
    with dest.open("wb") as out:
        for part in parts:
            out.write(part.read_bytes())
    return dest


def judge_faults(rec: SimRecord) -> None:
    """Each fault's outcome: the states entered after it, and whether the flight ended safe."""
    seq = rec.state_sequence()
    for fault in rec.faults:
        t0 = float(fault["t_s"])  # type: ignore[arg-type]
        after = [s.name for s, a, _b in seq if a >= t0]
        last = seq[-1][0] if seq else None
        safe = last in (FlightState.DISARMED, FlightState.VTOL, FlightState.ARMED, FlightState.KILL) and all(
            abs(z) < 10 for z in rec.column("z_m")
        )
        fault["outcome"] = ("then " + " → ".join(after)) if after else "no state change after it"
        fault["safe"] = bool(safe)
