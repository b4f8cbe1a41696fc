"""COMPONENT bench, not the daemon: the mocap relay's pieces in one loop over real loopback sockets
(ViconSource, MocapRelay, ODOMETRY), capture-to-send latency at 100 Hz and the highest input rate handled without
loss. It skips everything the daemon also does (the 100 Hz tick, the FC links, the logs, the event loop), so its
figures are NOT evidence of the daemon's timing: bench/bench_daemon.py measures ``spero-onboard run`` itself.

Run: .venv/bin/python bench/bench_relay.py [--seconds S] [--rates 100,500,...]

A sender process emits Vicon Tracker datagrams (three objects: SPERO, SPERO_rotor, SPERO_wing; padded
to 1024 bytes) to 127.0.0.1 at a fixed rate and writes its CLOCK_MONOTONIC send time into the padding
(the decoder ignores padding). This process runs the daemon's path: select on the socket, ViconSource.poll,
MocapRelay.ingest, odometry_message and pymavlink send to two UDP ports (one per FC). Latency = the time
just after the second FC's send minus the sender's timestamp of that frame, for every frame that was
sent (50 Hz of 100). "Without loss" = every datagram received and every vehicle sample accepted.
"""

from __future__ import annotations

import argparse
import os
import platform
import select
import socket
import statistics
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.vicon import ViconSource
from spero_onboard.relay import MocapRelay, odometry_message

STAMP = struct.Struct("<Q")


def datagram(k: int, send_ns: int) -> bytes:
    out = struct.pack("<IB", k, 3)
    jitter = 1e-3 * (k % 7)
    for name, z in (("SPERO", 1200.0), ("SPERO_rotor", 1300.0), ("SPERO_wing", 1250.0)):
        out += struct.pack("<BH", 0, 72) + name.encode().ljust(24, b"\0")
        out += struct.pack("<6d", 1500.0 + jitter, -250.0, z, 0.01, -0.02, 0.3 + 1e-6 * k)
    out += STAMP.pack(send_ns)
    return out.ljust(1024, b"\0")


def sender(port: int, rate_hz: float, count: int) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    period = 1e9 / rate_hz
    t0 = time.monotonic_ns() + 200_000_000  # let the receiver settle
    for k in range(count):
        due = t0 + round(k * period)
        while True:
            now = time.monotonic_ns()
            if now >= due:
                break
            if due - now > 2_000_000:
                time.sleep((due - now - 1_000_000) * 1e-9)
        sock.sendto(datagram(k, time.monotonic_ns()), ("127.0.0.1", port))
    sock.close()


def receive(rate_hz: float, seconds: float) -> dict[str, float]:
    count = round(rate_hz * seconds)
    vport = _free_port()
    cfg = MocapConfig(body="SPERO", listen=f"127.0.0.1:{vport}", rate_hz=50.0, max_speed_m_s=1e6, max_rate_rad_s=1e6)
    stamps: dict[int, int] = {}

    class StampingSocket(socket.socket):
        """Reads the sender's timestamp out of each datagram's padding as it is received."""

        def recvfrom(self, n: int, flags: int = 0) -> tuple[bytes, object]:  # type: ignore[override]
            data, addr = super().recvfrom(n, flags)
            self._stamp(data)
            return data, addr

        def recvmsg(self, n: int, anc: int = 0, flags: int = 0) -> tuple[bytes, list[Any], int, Any]:  # type: ignore[override]
            data, ancdata, msg_flags, addr = super().recvmsg(n, anc, flags)
            self._stamp(data)
            return data, ancdata, msg_flags, addr

        def _stamp(self, data: bytes) -> None:
            if len(data) >= 5 + 3 * 75 + 8:
                stamps[struct.unpack_from("<I", data)[0]] = STAMP.unpack_from(data, 5 + 3 * 75)[0]

    sock = StampingSocket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(("127.0.0.1", vport))
    source = ViconSource(cfg, sock=sock)
    relay = MocapRelay(cfg, source_rate_hz=max(100.0, rate_hz))
    fc_ports = [_free_port(), _free_port()]
    fcs = [
        mavutil.mavlink_connection(f"udpout:127.0.0.1:{p}", source_system=s, source_component=191)
        for p, s in zip(fc_ports, (1, 2), strict=True)
    ]
    sinks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in fc_ports]
    for s, p in zip(sinks, fc_ports, strict=True):
        s.bind(("127.0.0.1", p))
        s.setblocking(False)
    proc = subprocess.Popen([sys.executable, __file__, "--sender", str(vport), str(rate_hz), str(count)])
    latencies_us: list[float] = []
    deadline = time.monotonic() + seconds + 5.0
    fd = source.fileno()
    assert fd is not None
    while time.monotonic() < deadline and source.counters()["datagrams"] < count:
        r, _, _ = select.select([fd], [], [], 0.5)
        if not r:
            if proc.poll() is not None and source.counters()["datagrams"] < count:
                r2, _, _ = select.select([fd], [], [], 0.5)
                if not r2:
                    break
            continue
        now = time.monotonic_ns()
        out = relay.ingest(source.poll(now), now)
        for odo in out:
            for fc in fcs:
                fc.mav.send(odometry_message(fc.mav, odo))
            done = time.monotonic_ns()
            latencies_us.append((done - stamps[odo.frame_number]) * 1e-3)
        for s in sinks:  # keep the FC side drained
            try:
                while s.recv(4096):
                    pass
            except BlockingIOError:
                pass
    proc.wait()
    h = relay.health(time.monotonic_ns())
    received = source.counters()["datagrams"]
    accepted_vehicle = h.counters["accepted"] // 3
    source.close()
    for s in sinks:
        s.close()
    latencies_us.sort()
    return {
        "rate_hz": rate_hz,
        "sent": count,
        "received": received,
        "accepted": accepted_vehicle,
        "odometry": len(latencies_us),
        "p50_us": statistics.median(latencies_us) if latencies_us else float("nan"),
        "p99_us": latencies_us[min(len(latencies_us) - 1, int(0.99 * len(latencies_us)))]
        if latencies_us
        else float("nan"),
        "max_us": latencies_us[-1] if latencies_us else float("nan"),
    }


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    if len(sys.argv) == 5 and sys.argv[1] == "--sender":
        sender(int(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="duration of the 100 Hz latency run")
    ap.add_argument("--rates", default="200,500,1000,2000,5000,10000,20000", help="input rates for the loss search")
    ap.add_argument("--rate-seconds", type=float, default=3.0, help="duration of each loss-search run")
    args = ap.parse_args()
    print(f"machine: nproc {os.cpu_count()}, {cpu_model()}, Python {platform.python_version()}")
    r = receive(100.0, args.seconds)
    print(
        f"100 Hz for {args.seconds:g} s: sent {r['sent']}, received {r['received']}, accepted {r['accepted']}, "
        f"ODOMETRY {r['odometry']}; capture-to-send p50 {r['p50_us']:.0f} us, p99 {r['p99_us']:.0f} us, "
        f"max {r['max_us']:.0f} us"
    )
    best = 100.0 if r["received"] == r["sent"] == r["accepted"] else 0.0
    for rate in (float(x) for x in args.rates.split(",")):
        r = receive(rate, args.rate_seconds)
        lossless = r["received"] == r["sent"] == r["accepted"]
        print(
            f"{rate:>7.0f} Hz: sent {r['sent']}, received {r['received']}, accepted {r['accepted']}, "
            f"p50 {r['p50_us']:.0f} us, p99 {r['p99_us']:.0f} us -> {'no loss' if lossless else 'LOSS'}"
        )
        if not lossless:
            break
        best = rate
    print(f"highest input rate without loss: {best:.0f} Hz (of those tried)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
