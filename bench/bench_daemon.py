"""The daemon against its floor (issue 16's table): every row measured against ``spero-onboard run`` as a process
over loopback, with a minimal floor measured in the same run, and the ratio between them.

    .venv/bin/python bench/bench_daemon.py            # every row, about 6 minutes
    .venv/bin/python bench/bench_daemon.py --quick    # shorter windows, about 2 minutes
    .venv/bin/python bench/bench_daemon.py --row latency --row restart

Rows (issue 16's goal in brackets):

- ``latency``: Vicon datagram sent -> ODOMETRY received on both boards' sockets, 100 Hz, 3 bodies, p50 / p99
  (the daemon at its default ``rate_hz`` 50 relays every other frame; the floor every frame)
  [p99 <= 1 ms on a quiet machine and <= 3x the floor];
- ``rate``: the highest mocap rate handled without loss (3 bodies; every datagram handled, counted from the raw
  log's MOCAP_DATAGRAM records), and how many of the window's 100 Hz ticks ran (its TICK records)
  [>= 5 kHz; no rate stops the tick];
- ``jitter``: tick period jitter p99 (|period - 10 ms|) at 100 Hz under a 5 kHz mocap load, from the raw log's
  TICK stamps [<= 1.5x the bare asyncio loop];
- ``cpu``: CPU of the process at nominal: 100 Hz mocap, both boards' telemetry (the sim's emulated PX4 boards
  in real time), logs on, disarmed [<= 1.5x the floor];
- ``restart``: exec -> in control (systemd's READY=1) after ``kill -9`` mid-hover (boards armed, in the air,
  the state file saying VTOL), and from a cold exec (no cached stability check), with the daemon's start-up
  phases (interpreter, imports, config, links open, settle) [<= 0.5 s here];
- ``bodies``: CPU per extra (untracked) body in a Vicon datagram at 1 kHz: 3 tracked and 0 or 50 untracked,
  and whether the tick still ran [flat].

Floors, in the same run: a plain socket loop that decodes the same Vicon datagram and sends ODOMETRY to both
ports with pymavlink (fastcrc) (``latency``, ``rate``, ``cpu``, ``bodies``); a bare asyncio loop ticking at
100 Hz with a reader callback draining the same load (``jitter``); a bare interpreter that sends READY=1
(``restart``). Everything is on 127.0.0.1. The figures depend on the machine and its load: the header prints
``nproc`` and the load average, docs/performance.md records them.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import itertools
import json
import math
import os
import platform
import re
import select
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ["MAVLINK20"] = "1"

CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
X0_MM = 1500.0  # the vehicle's x in the room; frame k sits at X0 + STEP * (k % 100000), which ODOMETRY carries back
STEP_MM = 0.01
TRACKED = (b"SPERO", b"SPERO_rotor", b"SPERO_wing")
ROWS = ("latency", "rate", "jitter", "cpu", "restart", "bodies")


# ================================================================ the processes the bench starts
def vicon_datagram(k: int, extra: int, stamp_ns: int) -> bytes:
    """Frame ``k``: the three tracked bodies, ``extra`` untracked ones, the send stamp in the padding."""
    x = X0_MM + STEP_MM * (k % 100_000)
    items = [(TRACKED[0], (x, -250.0, 1200.0), (0.01, -0.02, 0.3))]
    items += [(TRACKED[1], (x, -250.0, 1300.0), (0.0, 0.0, 0.001 * k)), (TRACKED[2], (x, -250.0, 1250.0), (3.1, 0, 0))]
    items += [(b"decoy%02d" % i, (100.0 * i + 0.1 * k, 10.0, 5.0), (0.0, 0.0, 0.1)) for i in range(extra)]
    body = struct.pack("<IB", k & 0xFFFFFFFF, len(items))
    body += b"".join(struct.pack("<BH", 0, 72) + n.ljust(24, b"\0") + struct.pack("<6d", *p, *r) for n, p, r in items)
    block = 512 if len(body) + 8 <= 512 else 4096
    return body.ljust(block - 8, b"\0") + struct.pack("<Q", stamp_ns)


def role_sender(port: int, rate_hz: float, count: int, extra: int, out: str) -> None:
    """Send ``count`` frames at ``rate_hz`` to 127.0.0.1:``port``; write every send time (ns) to ``out``."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    sent = [0] * count
    t0 = time.monotonic_ns() + 50_000_000
    period = 1e9 / rate_hz
    for k in range(count):
        due = t0 + round(k * period)
        while True:
            now = time.monotonic_ns()
            if now >= due:
                break
            if due - now > 1_500_000:
                time.sleep((due - now - 1_000_000) / 1e9)
        now = time.monotonic_ns()
        with contextlib.suppress(OSError):
            sock.sendto(vicon_datagram(k, extra, now), addr)
        sent[k] = now
    Path(out).write_text(json.dumps(sent))


def role_floor_relay(port: int, fc1: int, fc2: int, out: str) -> None:
    """The floor: receive, decode the same Vicon datagram (struct), ODOMETRY with pymavlink to both ports."""
    from pymavlink.dialects.v20 import common as mavlink

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(("127.0.0.1", port))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mavs = [mavlink.MAVLink(None, srcSystem=n, srcComponent=191) for n in (1, 2)]
    dests = [("127.0.0.1", fc1), ("127.0.0.1", fc2)]
    item = struct.Struct("<BH24s6d")
    nan21 = [math.nan] * 21
    arrivals: list[int] = []
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    while not stop:
        if not select.select([sock], [], [], 0.2)[0]:
            continue
        data = sock.recv(65535)
        arrivals.append(time.monotonic_ns())
        if len(data) < 5:
            continue
        _frame, count = struct.unpack_from("<IB", data, 0)
        off = 5
        for _ in range(count):
            if off + 75 > len(data):
                break
            _id, _size, name, px, py, pz, a, b, c = item.unpack_from(data, off)
            off += 75
            if name.rstrip(b"\0") != TRACKED[0]:
                continue
            ca, sa, cb, sb, cc, sc = (
                math.cos(a / 2),
                math.sin(a / 2),
                math.cos(b / 2),
                math.sin(b / 2),
                math.cos(c / 2),
                math.sin(c / 2),
            )
            w = ca * cb * cc - sa * sb * sc  # intrinsic X-Y-Z
            x = sa * cb * cc + ca * sb * sc
            y = ca * sb * cc - sa * cb * sc
            z = ca * cb * sc + sa * sb * cc
            q = [w, x, -y, -z]  # room FLU -> NED / FRD
            for mav, dest in zip(mavs, dests, strict=True):
                msg = mav.odometry_encode(
                    time.monotonic_ns() // 1000,
                    1,
                    12,
                    px / 1e3,
                    -py / 1e3,
                    -pz / 1e3,
                    q,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    math.nan,
                    nan21,
                    nan21,
                    0,
                    2,
                    0,
                )
                tx.sendto(msg.pack(mav), dest)
                mav.seq = (mav.seq + 1) & 0xFF
            break
    Path(out).write_text(json.dumps(arrivals))


def role_floor_loop(port: int, out: str) -> None:
    """The jitter floor: a bare asyncio loop ticking at 100 Hz as the daemon does, a reader draining ``port``."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    ticks: list[int] = []

    def readable() -> None:
        for _ in range(32):
            try:
                sock.recv(65535)
            except BlockingIOError:
                return

    async def main() -> None:
        loop = asyncio.get_running_loop()
        loop.add_reader(sock.fileno(), readable)
        stop = asyncio.Event()
        loop.add_signal_handler(signal.SIGTERM, stop.set)
        period = 10_000_000
        next_ns = time.monotonic_ns()
        while not stop.is_set():
            start = time.monotonic_ns()
            if start - next_ns > period:
                next_ns = start
            ticks.append(start)
            next_ns += period
            await asyncio.sleep(max(0.0, (next_ns - time.monotonic_ns()) / 1e9))

    asyncio.run(main())
    Path(out).write_text(json.dumps(ticks))


def role_boards(fc1: int, fc2: int, airborne: bool) -> None:
    """The sim's two emulated PX4 boards in real time (10 ms steps): disarmed on the ground, or armed in a hover."""
    from sim.px4.fc1 import Fc1Board
    from sim.px4.fc2 import MAV_LANDED_STATE_IN_AIR, Fc2Board
    from sim.px4.params import ParamStore, default_params_path, load_params_file
    from sim.px4.quad_plant import static_truth

    b1 = Fc1Board(port=fc1, params=ParamStore(load_params_file(default_params_path("fc1"))))
    b2 = Fc2Board(port=fc2, params=ParamStore(load_params_file(default_params_path("fc2")), {"COM_DISARM_PRFLT": -1}))
    rc = [1500, 1500, 1500, 1500, 1000, 2000 if airborne else 1000, 1500 if airborne else 1000, 1000]
    truth = static_truth(
        0.0,
        (0.0, 0.0, -1.2 if airborne else 0.0),
        landed=not airborne,
        rotor_speed_rad_s=80.0 if airborne else 0.0,
        cb_speeds_rad_s=(300.0, 300.0) if airborne else (0.0, 0.0),
    )
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    t0 = time.monotonic()
    k = 0
    while not stop:
        now = time.monotonic()
        t = now - t0
        for b in (b1, b2):
            b.set_rc(rc)
            if airborne:
                b.armed = True
            b.receive(t)
        if airborne:
            b2.landed_state = MAV_LANDED_STATE_IN_AIR
        b1.step(t, truth)
        b2.step(t, truth)
        k += 1
        time.sleep(max(0.0, t0 + k * 0.01 - time.monotonic()))
    b1.close()
    b2.close()


# ================================================================ helpers
def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _p(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    s = sorted(values)
    return s[min(len(s) - 1, round(q / 100 * (len(s) - 1)))]


def _self(*args: str) -> list[str]:
    return [sys.executable, str(Path(__file__).resolve()), *args]


@contextlib.contextmanager
def _process(cmd: list[str], **kw: Any) -> Iterator[subprocess.Popen[bytes]]:
    proc = subprocess.Popen(cmd, cwd=ROOT, **kw)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _send(port: int, rate_hz: float, count: int, extra: int, tmp: Path) -> list[int]:
    out = tmp / f"sent-{port}-{rate_hz:g}-{extra}.json"
    subprocess.run(_self("--role", "sender", str(port), str(rate_hz), str(count), str(extra), str(out)), check=True)
    return list(json.loads(out.read_text()))


class Boards:
    """Two sockets standing in for the boards (latency, rate): every datagram's arrival time, parsed later."""

    def __init__(self) -> None:
        self.socks = []
        for _ in range(2):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            s.bind(("127.0.0.1", 0))
            self.socks.append(s)
        self.got: list[list[tuple[int, bytes]]] = [[], []]
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def ports(self) -> tuple[int, int]:
        return int(self.socks[0].getsockname()[1]), int(self.socks[1].getsockname()[1])

    def _run(self) -> None:
        while not self._stop:
            ready, _, _ = select.select(self.socks, [], [], 0.1)
            now = time.monotonic_ns()
            for s in ready:
                self.got[self.socks.index(s)].append((now, s.recv(65535)))

    def odometry_times(self, since_ns: int) -> dict[int, int]:
        """Frame index -> when its ODOMETRY had reached both boards (ns)."""
        from pymavlink.dialects.v20 import common as mavlink

        per_board: list[dict[int, int]] = [{}, {}]
        for i in (0, 1):
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            for t, data in self.got[i]:
                if t < since_ns:
                    continue
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() == "ODOMETRY":
                        k = round((m.x * 1e3 - X0_MM) / STEP_MM)
                        per_board[i].setdefault(k, t)
        return {k: max(t, per_board[1][k]) for k, t in per_board[0].items() if k in per_board[1]}

    def close(self) -> None:
        self._stop = True
        self._thread.join()
        for s in self.socks:
            s.close()


DAEMON_TOML = """
[mocap]
body = "SPERO"
listen = "127.0.0.1:{vicon}"
block_size = 4096
[fc1]
url = "udpout:127.0.0.1:{fc1}"
system_id = 1
[fc2]
url = "udpout:127.0.0.1:{fc2}"
system_id = 2
[daemon]
state_file = "{tmp}/state/state.json"
log_dir = "{tmp}/logs"
"""


@dataclass
class Daemon:
    tmp: Path
    fc1: int
    fc2: int
    vicon: int = field(default_factory=_free_udp_port)
    env: dict[str, str] = field(default_factory=dict)
    proc: subprocess.Popen[bytes] | None = None
    exec_ns: int = 0

    def __post_init__(self) -> None:
        self.tmp.mkdir(parents=True, exist_ok=True)

    def config(self) -> Path:
        (self.tmp / "state").mkdir(parents=True, exist_ok=True)
        path = self.tmp / "daemon.toml"
        path.write_text(DAEMON_TOML.format(vicon=self.vicon, fc1=self.fc1, fc2=self.fc2, tmp=self.tmp))
        return path

    def start(self) -> subprocess.Popen[bytes]:
        env = dict(os.environ)
        env.pop("NOTIFY_SOCKET", None)
        env.update(self.env)
        cfg = self.config()
        err = (self.tmp / "daemon.err").open("ab")
        self.exec_ns = time.monotonic_ns()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "spero_onboard", "run", "--config", str(cfg)],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        err.close()
        return self.proc

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def records(self) -> dict[int, list[int]]:
        """The raw logs' record times by kind (every run of this daemon dir), after it stopped."""
        from spero_onboard.logs.rawlog import read_segment, segments

        out: dict[int, list[int]] = {}
        for run in sorted((self.tmp / "logs").iterdir()):
            for seg in segments(run):
                for rec in read_segment(seg).records:
                    out.setdefault(rec.kind, []).append(rec.t_ns)
        return out


def _between(times: list[int], a: int, b: int) -> list[int]:
    return [t for t in times if a <= t <= b]


# ================================================================ the rows
def row_latency(tmp: Path, seconds: float) -> dict[str, Any]:
    n = round(seconds * 100)
    warm = 100
    out: dict[str, Any] = {}
    for who in ("floor", "daemon"):
        boards = Boards()
        d = Daemon(tmp / f"latency-{who}", *boards.ports)
        try:
            if who == "daemon":
                d.start()
                _send(d.vicon, 100, warm, 0, d.tmp)  # start-up: until it relays
                ctx: Any = contextlib.nullcontext()
            else:
                ctx = _process(
                    _self("--role", "floor-relay", str(d.vicon), *map(str, boards.ports), str(tmp / "fl.json"))
                )
            with ctx:
                time.sleep(0.5 if who == "floor" else 0.0)
                since = time.monotonic_ns()
                sent = _send(d.vicon, 100, warm + n, 0, d.tmp)[warm:]
                time.sleep(0.2)
        finally:
            d.stop()
            boards.close()
        got = boards.odometry_times(since)
        lat = [(got[k] - sent[k - warm]) / 1e6 for k in range(warm, warm + n) if k in got]
        out[who] = {"p50_ms": _p(lat, 50), "p99_ms": _p(lat, 99), "forwarded": len(lat), "sent": n}
    return out


def row_rate(tmp: Path, seconds: float, rates: list[float]) -> dict[str, Any]:
    out: dict[str, Any] = {"daemon": {}, "floor": {}}
    boards = Boards()
    d = Daemon(tmp / "rate", *boards.ports)
    windows = []
    try:
        d.start()
        _send(d.vicon, 100, 100, 0, d.tmp)
        for r in rates:
            a = time.monotonic_ns()
            sent = _send(d.vicon, r, round(r * seconds), 0, d.tmp)
            time.sleep(0.3)
            windows.append((r, a, time.monotonic_ns(), sent))
    finally:
        d.stop()
        boards.close()
    rec = d.records()
    for r, _a, b, sent in windows:
        handled = len(_between(rec.get(8, []), sent[0], b))
        ticks = _between(rec.get(1, []), sent[0], sent[-1])
        span = (sent[-1] - sent[0]) / 1e9
        out["daemon"][str(int(r))] = {
            "lost_pct": 100.0 * (1 - handled / len(sent)),
            "ticks_ran": len(ticks),
            "ticks_due": round(span * 100),
        }
    boards = Boards()
    port = _free_udp_port()
    fl = tmp / "rate-floor.json"
    with _process(_self("--role", "floor-relay", str(port), *map(str, boards.ports), str(fl))):
        time.sleep(0.5)
        sends = [(r, _send(port, r, round(r * seconds), 0, tmp)) for r in rates]
        time.sleep(0.3)
    boards.close()
    arrivals = json.loads(fl.read_text())
    for i, (r, sent) in enumerate(sends):
        end = sends[i + 1][1][0] if i + 1 < len(sends) else sent[-1] + 300_000_000
        got = len(_between(arrivals, sent[0], end - 1))
        out["floor"][str(int(r))] = {"lost_pct": 100.0 * (1 - got / len(sent))}
    return out


def _jitter(ticks: list[int]) -> dict[str, float]:
    dev = [abs((b - a) / 1e6 - 10.0) for a, b in itertools.pairwise(ticks)]
    return {"p99_ms": _p(dev, 99), "max_ms": max(dev) if dev else math.nan, "ticks": len(ticks)}


def row_jitter(tmp: Path, seconds: float, rate_hz: float = 5000.0) -> dict[str, Any]:
    boards = Boards()
    d = Daemon(tmp / "jitter", *boards.ports)
    try:
        d.start()
        _send(d.vicon, 100, 100, 0, d.tmp)
        sent = _send(d.vicon, rate_hz, round(rate_hz * seconds), 0, d.tmp)
    finally:
        d.stop()
        boards.close()
    daemon = _jitter(_between(d.records().get(1, []), sent[0], sent[-1]))
    port = _free_udp_port()
    fl = tmp / "jitter-floor.json"
    with _process(_self("--role", "floor-loop", str(port), str(fl))):
        time.sleep(0.3)
        sent = _send(port, rate_hz, round(rate_hz * seconds), 0, tmp)
    floor = _jitter(_between(json.loads(fl.read_text()), sent[0], sent[-1]))
    return {"daemon": daemon, "floor": floor, "load_hz": rate_hz}


def _cpu_pct(pid: int, seconds: float, load: Any) -> float:
    c0, t0 = _cpu_s(pid), time.monotonic()
    load()
    return 100.0 * (_cpu_s(pid) - c0) / (time.monotonic() - t0)


def row_cpu(tmp: Path, seconds: float) -> dict[str, Any]:
    fc1, fc2 = _free_udp_port(), _free_udp_port()
    d = Daemon(tmp / "cpu", fc1, fc2)
    n = round(seconds * 100)
    with _process(_self("--role", "boards", str(fc1), str(fc2), "ground")):
        try:
            proc = d.start()
            _send(d.vicon, 100, 200, 0, d.tmp)  # start-up and settle
            daemon = _cpu_pct(proc.pid, seconds, lambda: _send(d.vicon, 100, n, 0, d.tmp))
        finally:
            d.stop()
    boards = Boards()
    port = _free_udp_port()
    with _process(_self("--role", "floor-relay", str(port), *map(str, boards.ports), str(tmp / "cpu-floor.json"))) as p:
        time.sleep(0.5)
        floor = _cpu_pct(p.pid, seconds, lambda: _send(port, 100, n, 0, tmp))
    boards.close()
    return {"daemon_pct": daemon, "floor_pct": floor}


PHASE_RE = re.compile(r"start-up phases \(CLOCK_MONOTONIC s\): (.*)")


def _phases(err: Path, exec_ns: int, seen: int) -> tuple[dict[str, float], int]:
    """The daemon's start-up line number ``seen + 1`` (waited for: it is logged just after READY=1) as seconds
    per phase: interpreter (exec -> main), imports, config, links open, settle."""
    deadline = time.monotonic() + 10
    while True:
        lines = [m.group(1) for m in map(PHASE_RE.search, err.read_text(errors="replace").splitlines()) if m]
        if len(lines) > seen or time.monotonic() > deadline:
            break
        time.sleep(0.01)
    if len(lines) <= seen:
        return {}, seen
    parts = [p.strip() for p in lines[seen].split("|")]
    _main, t0 = parts[0].rsplit(" ", 1)
    out = {"interpreter": float(t0) - exec_ns / 1e9}
    names = {"imported": "imports", "configured": "config", "links open": "links open", "in control": "settle"}
    for p in parts[1:]:
        name, dt = p.rsplit(" +", 1)
        out[names.get(name, name)] = float(dt)
    return out, seen + 1


def row_restart(tmp: Path, repeats: int) -> dict[str, Any]:
    fc1, fc2 = _free_udp_port(), _free_udp_port()
    notify_path = tmp / "notify.sock"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(notify_path))
    d = Daemon(tmp / "restart", fc1, fc2, env={"NOTIFY_SOCKET": str(notify_path)})
    (d.tmp / "state").mkdir(parents=True, exist_ok=True)
    from spero_onboard.app.state_file import StateFile
    from spero_onboard.core.states import FlightState

    StateFile(str(d.tmp / "state" / "state.json")).write(FlightState.VTOL, time.time(), "bench")

    def ready_after_exec(start: Any) -> float:
        while select.select([notify], [], [], 0)[0]:
            notify.recv(4096)  # anything left from the last process
        exec_ns = start()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if select.select([notify], [], [], 0.5)[0] and b"READY=1" in notify.recv(4096):
                return (time.monotonic_ns() - exec_ns) / 1e9
        raise RuntimeError(f"no READY=1 within 30 s; see {d.tmp / 'daemon.err'}")

    def start_daemon() -> int:
        d.start()
        return d.exec_ns

    warm: list[float] = []
    phases: list[dict[str, float]] = []
    with _process(_self("--role", "boards", str(fc1), str(fc2), "airborne")):
        time.sleep(0.5)
        cold = ready_after_exec(start_daemon)
        cold_phases, seen = _phases(d.tmp / "daemon.err", d.exec_ns, 0)
        for _ in range(repeats):
            time.sleep(0.3)  # mid-hover: in control for a moment
            assert d.proc is not None
            d.proc.kill()  # kill -9
            d.proc.wait()
            warm.append(ready_after_exec(start_daemon))
            got, seen = _phases(d.tmp / "daemon.err", d.exec_ns, seen)
            phases.append(got)
        d.stop()

    def start_floor() -> int:
        t = time.monotonic_ns()
        code = (
            f"import socket; socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM).sendto(b'READY=1', {str(notify_path)!r})"
        )
        subprocess.run([sys.executable, "-c", code], check=True)
        return t

    floor = [ready_after_exec(start_floor) for _ in range(repeats)]
    notify.close()
    keys = list(phases[0]) if phases else []
    return {
        "daemon_s": statistics.median(warm),
        "daemon_all_s": warm,
        "cold_s": cold,
        "floor_s": statistics.median(floor),
        "phases_s": {k: statistics.median(p.get(k, math.nan) for p in phases) for k in keys},
        "cold_phases_s": cold_phases,
    }


def row_bodies(tmp: Path, seconds: float, extra: int = 50, rate_hz: float = 1000.0, rounds: int = 3) -> dict[str, Any]:
    """CPU per datagram with 0 and ``extra`` untracked bodies, in alternating windows (the median of each), so
    the tick's own CPU, which varies from window to window, cancels out of the difference."""
    n = round(rate_hz * seconds / rounds)
    out: dict[str, Any] = {}

    def measure(port: int, pid: int, tmp_dir: Path) -> tuple[dict[int, float], list[tuple[int, int]]]:
        cpu: dict[int, list[float]] = {0: [], extra: []}
        windows = []
        for _ in range(rounds):
            for e in (0, extra):
                c0 = _cpu_s(pid)
                sent = _send(port, rate_hz, n, e, tmp_dir)
                cpu[e].append((_cpu_s(pid) - c0) / n * 1e6)
                if e:
                    windows.append((sent[0], sent[-1]))
        return {e: statistics.median(v) for e, v in cpu.items()}, windows

    boards = Boards()
    d = Daemon(tmp / "bodies", *boards.ports)
    try:
        proc = d.start()
        _send(d.vicon, 100, 100, 0, d.tmp)
        cpu, windows = measure(d.vicon, proc.pid, d.tmp)
    finally:
        d.stop()
        boards.close()
    ticks = d.records().get(1, [])
    out["daemon"] = {
        "us_per_extra_body": (cpu[extra] - cpu[0]) / extra,
        "us_per_datagram_3_bodies": cpu[0],
        "ticks_ran_with_50": sum(len(_between(ticks, a, b)) for a, b in windows),
        "ticks_due": round(sum(b - a for a, b in windows) / 1e7),
    }
    boards = Boards()
    port = _free_udp_port()
    with _process(_self("--role", "floor-relay", str(port), *map(str, boards.ports), str(tmp / "bf.json"))) as p:
        time.sleep(0.5)
        fcpu, _ = measure(port, p.pid, tmp)
    boards.close()
    out["floor"] = {"us_per_extra_body": (fcpu[extra] - fcpu[0]) / extra}
    return out


# ================================================================ the table
def _ratio(a: float, b: float) -> str:
    return f"{a / b:.1f}x" if b and math.isfinite(a) and math.isfinite(b) else "-"


def table(res: dict[str, Any]) -> list[str]:
    lines = ["| row | floor | spero-onboard run | ratio | goal |", "|---|---|---|---|---|"]
    if "latency" in res:
        f, d = res["latency"]["floor"], res["latency"]["daemon"]
        lines.append(
            f"| Vicon in -> ODOMETRY at both boards, 100 Hz, p50 / p99 | {f['p50_ms']:.2f} / {f['p99_ms']:.2f} ms "
            f"| {d['p50_ms']:.2f} / {d['p99_ms']:.2f} ms ({d['forwarded']} of {d['sent']} frames relayed) "
            f"| p99 {_ratio(d['p99_ms'], f['p99_ms'])} | p99 <= 1 ms quiet, <= 3x floor |"
        )
    if "rate" in res:
        r = res["rate"]

        def best(part: dict[str, Any]) -> str:
            ok = [int(k) for k, v in part.items() if v["lost_pct"] == 0.0]
            return f"{max(ok)} Hz" if ok else "none"

        detail = ", ".join(
            f"{k} Hz: {v['lost_pct']:.1f} % lost, {v['ticks_ran']}/{v['ticks_due']} ticks"
            for k, v in r["daemon"].items()
        )
        floor_detail = ", ".join(f"{k}: {v['lost_pct']:.1f} %" for k, v in r["floor"].items())
        lines.append(
            f"| highest mocap rate without loss (3 bodies) | {best(r['floor'])} ({floor_detail}) | "
            f"{best(r['daemon'])} ({detail}) | | >= 5 kHz, the tick never stops |"
        )
    if "jitter" in res:
        j = res["jitter"]
        lines.append(
            f"| tick period jitter p99 at 100 Hz under {j['load_hz']:g} Hz mocap | {j['floor']['p99_ms']:.2f} ms "
            f"(bare asyncio loop) | {j['daemon']['p99_ms']:.2f} ms (max {j['daemon']['max_ms']:.1f}, "
            f"{j['daemon']['ticks']} ticks) | {_ratio(j['daemon']['p99_ms'], j['floor']['p99_ms'])} "
            f"| <= 1.5x the bare loop |"
        )
    if "cpu" in res:
        c = res["cpu"]
        lines.append(
            f"| CPU at nominal (100 Hz mocap, both boards' telemetry, logs on, disarmed) | {c['floor_pct']:.1f} % "
            f"| {c['daemon_pct']:.1f} % | {_ratio(c['daemon_pct'], c['floor_pct'])} | <= 1.5x floor |"
        )
    if "restart" in res:
        s = res["restart"]
        ph = ", ".join(f"{k} {v:.3f}" for k, v in s["phases_s"].items())
        lines.append(
            f"| exec -> in control after kill -9 mid-hover | {s['floor_s']:.3f} s (bare interpreter) "
            f"| {s['daemon_s']:.3f} s ({s['cold_s']:.3f} s from a cold exec); phases s: {ph} "
            f"| {_ratio(s['daemon_s'], s['floor_s'])} | <= 0.5 s here |"
        )
    if "bodies" in res:
        b = res["bodies"]
        lines.append(
            f"| cost per extra (untracked) body, 1 kHz | {b['floor']['us_per_extra_body']:.2f} us "
            f"| {b['daemon']['us_per_extra_body']:.2f} us ({b['daemon']['us_per_datagram_3_bodies']:.0f} us "
            f"a datagram; {b['daemon']['ticks_ran_with_50']}/{b['daemon']['ticks_due']} ticks with 50) "
            f"| | flat |"
        )
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter windows (about 2 minutes)")
    ap.add_argument("--row", action="append", choices=ROWS, help="only this row (repeatable)")
    ap.add_argument("--json", help="also write the results here")
    ap.add_argument("--role", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role:
        role, *rest = args.role
        if role == "sender":
            role_sender(int(rest[0]), float(rest[1]), int(rest[2]), int(rest[3]), rest[4])
        elif role == "floor-relay":
            role_floor_relay(int(rest[0]), int(rest[1]), int(rest[2]), rest[3])
        elif role == "floor-loop":
            role_floor_loop(int(rest[0]), rest[1])
        elif role == "boards":
            role_boards(int(rest[0]), int(rest[1]), rest[2] == "airborne")
        return 0
    q = args.quick
    rows = args.row or list(ROWS)
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    machine = (
        f"nproc {os.cpu_count()}, {platform.processor() or platform.machine()}, Python {platform.python_version()}"
    )
    print(f"# bench_daemon{' --quick' if q else ''}: {machine}, load average {load}")
    res: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="spero-bench-daemon-") as tmpdir:
        tmp = Path(tmpdir)
        for row in rows:
            t0 = time.monotonic()
            sub = tmp / row
            sub.mkdir()
            if row == "latency":
                res[row] = row_latency(sub, 5.0 if q else 20.0)
            elif row == "rate":
                res[row] = row_rate(
                    sub, 0.5 if q else 1.0, [1000, 5000, 20000] if q else [1000, 2000, 5000, 10000, 20000]
                )
            elif row == "jitter":
                res[row] = row_jitter(sub, 3.0 if q else 10.0)
            elif row == "cpu":
                res[row] = row_cpu(sub, 5.0 if q else 20.0)
            elif row == "restart":
                res[row] = row_restart(sub, 3 if q else 5)
            elif row == "bodies":
                res[row] = row_bodies(sub, 2.0 if q else 5.0)
            print(f"#   {row}: {time.monotonic() - t0:.0f} s", flush=True)
    print(f"# load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for line in table(res):
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
