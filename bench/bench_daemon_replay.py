"""The daemon core's own CPU per tick, without sockets, the sim or the machine's other processes in the figure:
one recorded flight (a run directory of ``spero-onboard sim --out DIR``, ``DIR/run/logs/<run>``) is replayed
through a rebuilt ``DaemonCore`` (``spero_onboard.logs.replay.replay_run``, exactly what ``spero-onboard
replay`` does: the tick, every mocap arrival through ``on_mocap``, the relay, the ODOMETRY and NAMED_VALUE_FLOAT
encoding, the RESULT digests), several times, and its CPU time (``time.process_time``) per tick printed: the
best and the median of the repeats. Each replay must reproduce the recording exactly (else the figure is not
of the same flight and the script says so and exits 1).

Not in the figure: the FC links' socket reads and pymavlink's frame parse of the live daemon (replay decodes
the recorded frames with pymavlink's own parser instead), the sends' syscalls and the log writers. For those,
``bench_sim.py`` (the daemon process's CPU per tick). Use it for A/B of core changes: two trees, the same
recording, back to back (``PYTHONPATH=TREE``, run from a directory that holds neither tree).

``--links`` also replays the FC links' side: each tick's recorded frames of both boards, one datagram each as the
boards send them, from a board socket to the daemon's own ``MavlinkPort`` (udpout, its peer checks on) on
loopback, and times ``FcSession.poll`` (the drain, the fast decode, the telemetry, the TIMESYNC answers) per tick,
CPU time of that call alone (best of the repeats): the "FC links' drain and decode" of the live profile.

    .venv/bin/python bench/bench_daemon_replay.py --run OUT/run/logs/0001-... --repeats 5
    .venv/bin/python bench/bench_daemon_replay.py --record bidirectional --keep /tmp/rec   # fly once, keep it
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

from spero_onboard.links.mavlink_port import MavlinkPort
from spero_onboard.links.session import FcSession
from spero_onboard.logs.replay import RecordedRun, load_run, replay_run


def _record(scenario: str, seed: int, out: Path) -> Path:
    if not out.exists():
        cmd = [sys.executable, "-m", "spero_onboard", "sim", "--scenario", scenario, "--seed", str(seed)]
        cmd += ["--out", str(out)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    runs = sorted((out / "run" / "logs").iterdir())
    return runs[-1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", type=Path, help="a recorded run directory (inputs-*.sprl)")
    src.add_argument("--record", metavar="SCENARIO", help="fly this scenario once (into --keep) and replay it")
    ap.add_argument("--keep", type=Path, default=Path("/tmp/bench_daemon_replay"), help="where --record flies")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--links", action="store_true", help="also the FC links' poll on the recorded frames")
    ap.add_argument("--ticks", type=int, default=0, help="replay only the first N ticks (0: all)")
    args = ap.parse_args()
    run_dir = args.run if args.run is not None else _record(args.record, args.seed, args.keep / args.record)
    run = load_run(run_dir)
    if args.ticks:  # the first N ticks only (e.g. under valgrind --tool=callgrind: instruction counts, load-free)
        run.ticks = run.ticks[: args.ticks]
    ticks = len(run.ticks)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"machine: nproc {os.cpu_count()}, Python {platform.python_version()}, load average {load}")
    print(f"run: {run_dir} ({ticks} ticks)")
    cpu_us: list[float] = []
    for _ in range(args.repeats):
        t0 = time.process_time()
        report = replay_run(run)
        cpu_us.append((time.process_time() - t0) / ticks * 1e6)
        if not report.ok:
            print(f"replay DIFFERS from the recording: {report.summary()}")
            return 1
    print(f"core CPU per tick (replayed, reproduced exactly): best {min(cpu_us):.1f} us, median "
          f"{statistics.median(cpu_us):.1f} us over {args.repeats} replays")  # fmt: skip
    if args.links:
        links_us = [_links_once(run) for _ in range(args.repeats)]
        print(f"FC links' poll CPU per tick (recorded frames over loopback): best {min(links_us):.1f} us, median "
              f"{statistics.median(links_us):.1f} us")  # fmt: skip
    return 0


def _links_once(run: RecordedRun) -> float:
    """CPU microseconds per tick of both links' ``FcSession.poll`` on the run's recorded frames."""
    total = 0.0
    ports: list[tuple[socket.socket, tuple[str, int], FcSession]] = []
    try:
        for name, sysid in (("fc1", 1), ("fc2", 2)):
            board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            board.bind(("127.0.0.1", 0))
            board.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            port = MavlinkPort(name, f"udpout:127.0.0.1:{board.getsockname()[1]}", sysid)
            session = FcSession(name, port, sysid)
            session.port.send(port.mav.heartbeat_encode(18, 8, 0, 0, 0), 0)  # the board learns the daemon's address
            _, addr = board.recvfrom(512)
            ports.append((board, addr, session))
        clock = time.thread_time
        for tick in run.ticks:
            for (board, addr, session), frames in zip(ports, (tick.fc1, tick.fc2), strict=True):
                for frame in frames:
                    board.sendto(frame, addr)
                t0 = clock()
                session.poll(tick.t_ns)
                total += clock() - t0
    finally:
        for board, _, session in ports:
            board.close()
            session.port.close()
    return total / len(run.ticks) * 1e6


if __name__ == "__main__":
    sys.exit(main())
