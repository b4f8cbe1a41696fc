"""The daemon's deferred flight logs' CPU per tick (``FlightLogs.write_deferred``: the raw log with its two RESULT
digests, the tlog, the events), fed one recorded flight's own items, without the sim, the core or sockets.

The items are what the live daemon gave its logs: a recorded run (``spero-onboard sim --out DIR``,
``DIR/run/logs/<run>``) is replayed once through a rebuilt ``DaemonCore`` (``logs/replay.py``) whose recorder keeps
each tick's ``(kind, t_ns, item)`` (the ModeInputs, the ModeOutput, the FC frames as the links' message objects, the
mocap datagrams, the events), and the run's tlog gives each tick's frames in and out (its own stamps). Then, per
repeat, a fresh ``FlightLogs`` (``deferred = True``, as in lockstep) is fed tick by tick and ``write_deferred()``
timed: CPU time (``time.process_time``) per tick, the timer's own cost taken off, the best and the median of the
repeats, and the bytes written (the same in every repeat, or the script says so and exits 1). Use it for A/B of log
changes: two trees, the same recording, back to back (``PYTHONPATH=TREE``, run from a directory that holds neither
tree); ``--digest-out`` writes the files' sha256 so two trees can be compared byte for byte.

    cd /tmp && PYTHONPATH=TREE TREE/.venv/bin/python TREE/bench/bench_flight_logs.py --run RUN --repeats 5
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

from spero_onboard.logs.files import LogLimits
from spero_onboard.logs.flight import FlightLogs, RunInfo
from spero_onboard.logs.replay import build_replay_core, load_run
from spero_onboard.logs.tlog import read_frames

Tick = tuple[list[tuple[str, int, object]], list[tuple[str, str, int, bytes]]]


class _Capture:
    def __init__(self) -> None:
        self.items: list[tuple[str, int, object]] = []

    def record(self, kind: str, t_ns: int, item: object) -> None:
        self.items.append((kind, t_ns, item))


def capture(run_dir: Path, max_ticks: int) -> tuple[list[Tick], RunInfo]:
    run = load_run(run_dir)
    end_ns = run.ticks[max_ticks].t_ns if 0 < max_ticks < len(run.ticks) else None  # frames after: not fed
    ticks: list[Tick] = []
    cap = _Capture()
    logging.getLogger("spero_onboard.events").disabled = True
    with tempfile.TemporaryDirectory(prefix="bench-logs-") as scratch:
        core, feed, _ = build_replay_core(run.header, Path(scratch))
        core.recorder = cap
        for t_ns, dgram in run.before:
            core.on_mocap(dgram, t_ns)
        for tick in run.ticks[: max_ticks or None]:
            feed.tick = tick
            core.loop = tick.loop
            core.tick(tick.t_ns)
            for t_ns, dgram in tick.after:
                core.on_mocap(dgram, t_ns)
            ticks.append((cap.items, []))
            cap.items = []
    h = run.header
    start_ns = int(h["start_ns"])
    # the tlog's frames, by their stamps, into the tick they were logged in (stamp = daemon clock + epoch offset)
    frames, _ = read_frames(next(run_dir.glob("flight-*.tlog")))
    t0_us = frames[0].t_us if frames else 0
    first_tick_ns = ticks[0][0][0][1] if ticks and ticks[0][0] else start_ns
    offset_ns = t0_us * 1000 - first_tick_ns
    tick_times = [items[0][1] if items else 0 for items, _ in ticks]
    i = 0
    for f in frames:
        t_ns = f.t_us * 1000 - offset_ns
        if end_ns is not None and t_ns >= end_ns:
            break
        while i + 1 < len(ticks) and tick_times[i + 1] <= t_ns:
            i += 1
        direction = "in" if f.src_system != 245 else "out"
        ticks[i][1].append((direction, "fc1", t_ns, f.raw))
    info = RunInfo(
        software_version=str(h.get("software_version", "")),
        config_hash=str(h.get("config_hash", "")),
        config_text=str(h["config_text"]),
        config_path=str(h.get("config_path", "")),
        fc1_params_text=str(h["fc1_params_text"]),
        fc2_params_text=str(h["fc2_params_text"]),
        state_file_text=h.get("state_file_text"),
        start_ns=start_ns,
        dry_run=bool(h.get("dry_run", False)),
        ground=bool(h.get("ground", False)),
        git_commit=h.get("git_commit"),
    )
    return ticks, info


def timer_cost() -> float:
    """CPU seconds one ``process_time()`` pair itself adds to a timed interval (about 1.6 us here: taken off)."""
    best = 1.0
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(2000):
            t = time.process_time()
            _ = time.process_time() - t
        best = min(best, (time.process_time() - t0) / 2000 / 2)  # the pair's cost, half of it inside the interval
    return best


def once(ticks: list[Tick], info: RunInfo, out: Path, limits: LogLimits) -> tuple[float, dict[str, str]]:
    first = ticks[0][0][0][1]
    logs = FlightLogs(out, info, clock_now_ns=first, wall_now_ns=1_766_000_000_000_000_000, limits=limits)
    logs.deferred = True
    spent = 0.0
    for items, frames in ticks:
        for d, link, t_ns, raw in frames:
            logs.tlog.record(d, link, t_ns, raw)
        for kind, t_ns, item in items:
            logs.record(kind, t_ns, item)
        t = time.process_time()
        logs.write_deferred()
        spent += time.process_time() - t
    logs.close()
    sums = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(logs.run_dir.iterdir())}
    return spent, sums


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--run", type=Path, required=True, help="a recorded run directory (inputs-*.sprl, flight-*.tlog)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ticks", type=int, default=0, help="only the first N ticks (0: all)")
    ap.add_argument("--max-file-bytes", type=int, default=LogLimits().max_file_bytes, help="segment size")
    ap.add_argument("--digest-out", type=Path, help="write the files' sha256 here")
    args = ap.parse_args()
    ticks, info = capture(args.run, args.ticks)
    limits = LogLimits(max_file_bytes=args.max_file_bytes, max_total_bytes=1 << 40)
    n_items = sum(len(i) for i, _ in ticks)
    n_frames = sum(len(f) for _, f in ticks)
    print(
        f"{len(ticks)} ticks, {n_items / len(ticks):.1f} core items and {n_frames / len(ticks):.1f} tlog frames a tick"
    )
    per_tick: list[float] = []
    overhead = timer_cost()
    sums0: dict[str, str] | None = None
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="bench-logs-") as d:
            spent, sums = once(ticks, info, Path(d), limits)
        if sums0 is None:
            sums0 = sums
        elif sums != sums0:
            print("the files differ between repeats: not the same work", file=sys.stderr)
            return 1
        per_tick.append((spent / len(ticks) - overhead) * 1e6)
    print(
        f"write_deferred CPU per tick: best {min(per_tick):.1f} us, median {statistics.median(per_tick):.1f} us "
        f"({', '.join(f'{x:.1f}' for x in per_tick)})"
    )
    print(f"(the timer's own {overhead * 1e6:.2f} us per tick taken off)")
    print(f"files: {len(sums0 or {})}; load average {os.getloadavg()[0]:.2f}; {platform.python_version()}")
    if args.digest_out is not None:
        args.digest_out.write_text("".join(f"{v}  {k}\n" for k, v in (sums0 or {}).items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
