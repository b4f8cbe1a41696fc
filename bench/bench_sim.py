"""Lockstep speed of `spero-onboard sim`: the whole runner (plant, emulated boards, Vicon) against the daemon
as its own process, one UDP tick ping-pong per 10 ms tick and one per mocap arrival (SPAT/SPAK; the ideal link:
one per tick), but for the first arrival after a tick that the link already holds, which goes with that tick
(SPAE/SPAC: the room link's usual case) (docs/ARCHITECTURE.md, "Lockstep").

Prints, per scenario: simulated seconds, wall seconds of the tick loop (the daemon's start-up excluded),
the real-time factor, and the per-tick cost of each side:

- sim side: the runner's own work per tick (wall time of the loop minus the time spent waiting for SPDN),
  and its CPU time per tick (which includes polling for SPDN);
- daemon side: the round trip per tick, from the runner sending SPTK to it seeing SPDN, and the daemon
  process's CPU time per tick (user + system, from /proc; includes its polling for the next tick). With
  the default pipelined runner (``--command-delay-ticks 1``) the runner does its own work for the next
  tick inside that window, so the round trip is the longer of the two sides plus the hops; with
  ``--command-delay-ticks 0`` (sequential) it is the daemon's tick plus the two datagram hops (the runner
  records its row meanwhile);
- wait: the runner's wall time per tick spent waiting for SPDN after its own work, for SPAK (the mocap
  arrival's round trip, during which the runner records its row) and for SPAC (an early arrival's answer,
  after SPDN); in brackets the part spent waiting for SPDN. (From 0895792, where the runner began to wait for
  SPDN through ``World._wait_live``, to fe837ef, those waits were counted as the runner's own work and the round
  trip printed 0.000: figures of that time overstate the sim side by the SPDN wait.)

Run: ``.venv/bin/python bench/bench_sim.py`` (hover and a 60 s slice of bidirectional), or
``--scenario hover``; ``--repeats N`` keeps the best run; ``--profile room|ideal`` (default room, what
``spero-onboard sim`` flies). ``--whole`` flies the whole scenario and also prints the real-time factor of the
whole run, the daemon's start-up included, as report.json's ``wall_time_s`` counts it (issue 18's target:
>= 20x on bidirectional under room). ``--campaign N`` flies a campaign of N seeds of the first scenario in
local worker processes (``spero-onboard sim --seeds 1-N``) and prints its wall time against N flights / cores
at 20x. ``--startup N`` times N start-ups alone (``World.run`` to the daemon's first tick answered: the part of
``wall_time_s`` before the tick loop). The targets (issues 3, 7 and 18) are a real-time factor of at least
20x; compare figures only on an idle machine (``uptime``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from sim import native
from sim.scenarios import SCENARIOS
from sim.world import World

DEFAULT = ("hover", "bidirectional")
SLICE_S = 60.0
CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc), NaN elsewhere."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


class TimedWorld(World):
    """The runner, unchanged, with clocks around the loop and around each wait for an answer (SPDN, SPAK, SPAC:
    every wait goes through ``_wait_answer``, ``_wait_live``'s slices included)."""

    wait_s = 0.0
    done_wait_s = 0.0  # of wait_s, for SPDN (the tick's answer)
    rtt_s = 0.0
    _sent_at = 0.0
    loop_wall_s = 0.0
    daemon_cpu_s = 0.0
    sim_cpu_s = 0.0
    ticks = 0
    spak_waits = 0  # arrivals with a round trip of their own (SPAT/SPAK)

    def _send_tick(self, t_ns: int, seq: int) -> None:
        super()._send_tick(t_ns, seq)
        self._sent_at = time.perf_counter()

    def _wait_answer(self, magic: bytes, seq: int, timeout_s: float) -> bool:
        self.spak_waits += magic == b"SPAK"
        t0 = time.perf_counter()
        ok = False
        try:
            ok = super()._wait_answer(magic, seq, timeout_s)
            return ok
        finally:
            t1 = time.perf_counter()
            self.wait_s += t1 - t0
            if magic == b"SPDN":
                self.done_wait_s += t1 - t0
                if ok:
                    self.rtt_s += t1 - self._sent_at

    def _loop(self, progress: object, wall0: float) -> None:
        assert self.daemon.proc is not None
        pid = self.daemon.proc.pid
        self.wait_s = self.done_wait_s = self.rtt_s = 0.0
        d0, s0, w0 = proc_cpu_s(pid), time.process_time(), time.perf_counter()
        try:
            super()._loop(None, wall0)
        finally:
            self.loop_wall_s = time.perf_counter() - w0
            self.sim_cpu_s = time.process_time() - s0
            self.daemon_cpu_s = proc_cpu_s(pid) - d0
            self.ticks = round(self.scenario.duration_s * self.loop_hz)


class StartupWorld(World):
    """The runner up to the daemon's first answer, timed; no tick loop."""

    startup_s = 0.0

    def _loop(self, progress: object, wall0: float) -> None:
        self.startup_s = time.perf_counter() - wall0


def startup(name: str, n: int, seed: int, profile: str) -> int:
    scenario = dataclasses.replace(SCENARIOS[name](), duration_s=0.1)
    times = []
    for _ in range(n):
        with tempfile.TemporaryDirectory(prefix="spero-bench-") as tmp:
            world = StartupWorld(scenario, seed=seed, work_dir=Path(tmp), lift_feedforward=True, profile=profile)
            world.run(None)
            times.append(world.startup_s)
    print(f"start-up to the first tick answered ({name}, {profile}), s: " + " ".join(f"{x:.3f}" for x in times))
    return 0


def run_once(name: str, seed: int, delay: int = 1, profile: str = "room", whole: bool = False) -> dict[str, float]:
    scenario = SCENARIOS[name]()
    if scenario.duration_s > SLICE_S and not whole:
        scenario = dataclasses.replace(scenario, duration_s=SLICE_S)
    with tempfile.TemporaryDirectory(prefix="spero-bench-") as tmp:
        world = TimedWorld(
            scenario, seed=seed, work_dir=Path(tmp), lift_feedforward=True, command_delay_ticks=delay, profile=profile
        )
        rec = world.run(None)
    n = max(world.ticks, 1)
    return {
        "sim_s": scenario.duration_s,
        "wall_s": world.loop_wall_s,
        "total_wall_s": rec.wall_time_s,
        "rtf": scenario.duration_s / world.loop_wall_s,
        "whole_rtf": scenario.duration_s / rec.wall_time_s,
        "sim_ms": (world.loop_wall_s - world.wait_s) / n * 1e3,
        "sim_cpu_ms": world.sim_cpu_s / n * 1e3,
        "wait_ms": world.wait_s / n * 1e3,
        "done_wait_ms": world.done_wait_s / n * 1e3,
        "rtt_ms": world.rtt_s / n * 1e3,
        "daemon_ms": world.daemon_cpu_s / n * 1e3,
        "restarts": float(rec.daemon_restarts),
        "spat_per_tick": world.spak_waits / n,
        "spae_per_tick": world.early_sent / n,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--scenario", action="append", choices=sorted(SCENARIOS), help="repeatable; default both")
    ap.add_argument("--repeats", type=int, default=1, help="runs per scenario; the fastest is printed")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--command-delay-ticks", type=int, choices=(0, 1), default=1, help="1: pipelined (default); 0: sequential"
    )
    ap.add_argument("--profile", default="room", choices=("room", "ideal"))
    ap.add_argument("--whole", action="store_true", help="the whole scenario; also the whole run's real-time factor")
    ap.add_argument("--campaign", type=int, default=0, metavar="N", help="a campaign of N seeds (local processes)")
    ap.add_argument("--workers", type=int, default=None, help="campaign: local workers (default: the CPU count)")
    ap.add_argument("--startup", type=int, default=0, metavar="N", help="time N start-ups alone")
    args = ap.parse_args(argv)
    names = args.scenario or list(DEFAULT)
    if args.startup:
        return startup(names[0], args.startup, args.seed, args.profile)
    if args.campaign:
        return campaign(names[0], args.campaign, args.profile, args.workers)
    print(
        f"machine: nproc {os.cpu_count()}, {cpu_model()}, Python {platform.python_version()}, "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}, "
        f"command delay {args.command_delay_ticks} tick ({'pipelined' if args.command_delay_ticks else 'sequential'}), "
        f"profile {args.profile}"
    )
    print(f"sim modules: {native.status()}")  # compiled or the Python sources (sim/native.py)
    header = (
        f"{'scenario':14s} {'sim s':>6s} {'wall s':>7s} {'RTF':>6s} {'sim ms/tick':>12s} "
        f"{'(cpu)':>6s} {'daemon ms/tick':>15s} {'(cpu)':>6s} {'wait ms/tick':>13s}"
    )
    print(header)
    for name in names:
        runs = [
            run_once(name, args.seed, args.command_delay_ticks, args.profile, args.whole)
            for _ in range(max(1, args.repeats))
        ]
        r = min(runs, key=lambda x: x["wall_s"])
        print(
            f"{name:14s} {r['sim_s']:6.1f} {r['wall_s']:7.2f} {r['rtf']:5.1f}x {r['sim_ms']:12.3f} "
            f"{r['sim_cpu_ms']:6.3f} {r['rtt_ms']:15.3f} {r['daemon_ms']:6.3f} {r['wait_ms']:13.3f}"
            + f" (SPDN {r['done_wait_ms']:.3f})"
            + (f"  ({int(r['restarts'])} daemon restarts!)" if r["restarts"] else "")
            + (f"  whole run {r['total_wall_s']:.2f} s: {r['whole_rtf']:.1f}x" if args.whole else "")
            + f"  arrivals per tick: {r['spat_per_tick']:.2f} SPAT, {r['spae_per_tick']:.2f} SPAE"
        )
        sys.stdout.flush()
    return 0


def campaign(name: str, n: int, profile: str, workers: int | None) -> int:
    from sim.campaign import FlightSpec, run_campaign

    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory(prefix="spero-bench-campaign-") as tmp:
        summary = run_campaign(
            FlightSpec(scenario=name, out_dir=tmp, profile=profile),
            list(range(1, n + 1)),
            workers=workers,
            progress=None,
        )
    target = n * SCENARIOS[name]().duration_s / 20.0 / cores
    print(
        f"campaign {name} x{n} under {profile}: {summary.wall_time_s:.1f} s wall on {summary.workers} "
        f"(target: {n} flights / {cores} cores at 20x = {target:.1f} s); {len(summary.passed)}/{n} passed"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
