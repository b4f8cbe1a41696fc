"""The lockstep runner's own work per tick, without the daemon's noise: one live run records every datagram
the boards collect from the daemon, then the runner's loop (sim/world.py ``World._loop``, unchanged) is
replayed against that recording with no daemon at all, several times, and timed per tick.

Prints, per scenario: the runner's work per tick as the sum over ticks of each tick's fastest time across
the replays (filters out preemption by other processes), the best wall and CPU per tick, and whether the
replayed record is the live one (it must be: same seed, same commands). Use it to compare runner changes;
bench_sim.py measures the whole sim.

    .venv/bin/python bench/bench_runner.py                      # hover and a 60 s slice of bidirectional
    .venv/bin/python bench/bench_runner.py --scenario hover --repeats 8
    .venv/bin/python bench/bench_runner.py --scenario bidirectional --keep /tmp/rec --cprofile /tmp/runner.prof

``--keep DIR`` keeps each scenario's live recording (and its record's hash) in DIR and replays it on the next
run instead of flying live again: A/B comparisons of runner changes against one recording, without the
daemon's start-up and noise (a change that alters the flight shows as "DIFFERS from live"). ``--cprofile
FILE`` writes a cProfile of one more replay (per scenario: FILE.<scenario>) after the timed ones.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import hashlib
import os
import pickle
import platform
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sim import native
from sim.px4.common import Px4Board
from sim.record import SimRecord
from sim.scenarios import SCENARIOS, Scenario
from sim.world import World

SLICE_S = 60.0
# board system id -> per collect, its datagrams (arrival time or None, bytes, sender)
Collected = dict[int, list[list[tuple[float | None, bytes, Any]]]]


def _rows_hash(rec: SimRecord) -> str:
    return hashlib.blake2b(repr(rec.rows).encode(), digest_size=12).hexdigest()


class RecordingWorld(World):
    """The live run: every board's collect is kept."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.collected: Collected = {}
        for board in (self.fc1, self.fc2):  # from the first collect on (tick 0's answer)
            self._wrap(board)

    def _wrap(self, board: Px4Board) -> None:
        log = self.collected.setdefault(board.system_id, [])
        collect = board.collect

        def recording(arrival_s: float | None = None) -> int:
            before = len(board._inbox)  # the bench reads what the board collected (only this collect's)
            n = collect(arrival_s)
            log.append(board._inbox[before:])
            return n

        board.collect = recording  # type: ignore[method-assign]


class ReplayWorld(World):
    """The runner's loop against a recording: no daemon, no tick datagrams, a clock around each tick."""

    marks: list[float]

    def replay(self, collected: Collected) -> float:
        self.marks = []
        for board in (self.fc1, self.fc2):
            feed: Iterator[list[tuple[float | None, bytes, Any]]] = iter(collected[board.system_id])

            def replayed(
                arrival_s: float | None = None,
                board: Px4Board = board,
                feed: Iterator[list[tuple[float | None, bytes, Any]]] = feed,
            ) -> int:
                got = next(feed)
                board._inbox.extend(got)
                return len(got)

            board.collect = replayed  # type: ignore[method-assign]
        self._first_sensors()  # what _wait_first_answer does, without a daemon
        self.fc1.collect()
        self.fc2.collect()
        t0 = time.perf_counter()
        self._loop(None, t0)
        return time.perf_counter() - t0

    def _send_tick(self, t_ns: int, seq: int) -> None:
        pass

    def _wait_done(self, seq: int, timeout_s: float) -> bool:
        self.marks.append(time.perf_counter())
        return True

    def _wait_answer(self, magic: bytes, seq: int, timeout_s: float) -> bool:
        return self._wait_done(seq, timeout_s) if magic == b"SPDN" else True  # SPAK: nobody to wait for


def _scenario(name: str) -> Scenario:
    sc = SCENARIOS[name]()
    return dataclasses.replace(sc, duration_s=min(sc.duration_s, SLICE_S))


def _live(sc: Scenario, seed: int, keep: Path | None) -> tuple[Collected, str, int]:
    """The live run's collects, its record's hash and its loop rate (from ``keep`` if it holds this run)."""
    saved = None if keep is None else keep / f"{sc.name}-seed{seed}.pickle"
    if saved is not None and saved.exists():
        with saved.open("rb") as f:
            collected, digest, loop_hz = pickle.load(f)
        return collected, digest, loop_hz
    with tempfile.TemporaryDirectory(prefix="spero-bench-") as tmp:
        # the usual SPAT round trip for every arrival: a replay has no daemon to count an early arrival's ODOMETRY
        live = RecordingWorld(sc, seed=seed, work_dir=Path(tmp), lift_feedforward=True, early_arrivals=False)
        live_rec = live.run(None)
    out = (live.collected, _rows_hash(live_rec), live.loop_hz)
    if saved is not None:
        saved.parent.mkdir(parents=True, exist_ok=True)
        with saved.open("wb") as f:
            pickle.dump(out, f)
    return out


def run(name: str, repeats: int, seed: int, keep: Path | None = None, cprofile: Path | None = None) -> dict[str, Any]:
    sc = _scenario(name)
    collected, live_hash, loop_hz = _live(sc, seed, keep)
    per_tick: list[float] | None = None
    best_wall = best_cpu = float("inf")
    same = True
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="spero-bench-") as tmp:
            w = ReplayWorld(sc, seed=seed, work_dir=Path(tmp), lift_feedforward=True, early_arrivals=False)
            c0 = time.process_time()
            wall = w.replay(collected)
            cpu = time.process_time() - c0
            w.close()
        same = same and _rows_hash(w.record) == live_hash
        d = [b - a for a, b in zip(w.marks, w.marks[1:], strict=False)]
        per_tick = d if per_tick is None else [min(x, y) for x, y in zip(per_tick, d, strict=False)]
        best_wall, best_cpu = min(best_wall, wall), min(best_cpu, cpu)
    if cprofile is not None:
        with tempfile.TemporaryDirectory(prefix="spero-bench-") as tmp:
            w = ReplayWorld(sc, seed=seed, work_dir=Path(tmp), lift_feedforward=True, early_arrivals=False)
            prof = cProfile.Profile()
            prof.runcall(w.replay, collected)
            w.close()
        prof.dump_stats(f"{cprofile}.{name}")
    n = round(sc.duration_s * loop_hz)
    assert per_tick is not None
    return {
        "sim_s": sc.duration_s,
        "per_tick_us": sum(per_tick) / len(per_tick) * 1e6,
        "wall_us": best_wall / n * 1e6,
        "cpu_us": best_cpu / n * 1e6,
        "same": same,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--scenario", action="append", choices=sorted(SCENARIOS), help="repeatable; default both")
    ap.add_argument("--repeats", type=int, default=5, help="replays per scenario (default 5)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keep", type=Path, help="keep the live recordings here and replay them on later runs")
    ap.add_argument("--cprofile", type=Path, help="write a cProfile of one replay to FILE.<scenario>")
    args = ap.parse_args(argv)
    print(
        f"machine: nproc {os.cpu_count()}, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    print(f"sim modules: {native.status()}")  # compiled or the Python sources (sim/native.py)
    print(f"{'scenario':14s} {'sim s':>6s} {'runner us/tick':>15s} {'wall us/tick':>13s} {'cpu us/tick':>12s}  record")
    for name in args.scenario or ["hover", "bidirectional"]:
        r = run(name, max(1, args.repeats), args.seed, args.keep, args.cprofile)
        print(
            f"{name:14s} {r['sim_s']:6.1f} {r['per_tick_us']:15.1f} {r['wall_us']:13.1f} {r['cpu_us']:12.1f}  "
            + ("same as live" if r["same"] else "DIFFERS from live")
        )
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
