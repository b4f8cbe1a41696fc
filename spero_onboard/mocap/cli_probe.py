"""``spero-onboard mocap probe --config PATH [--count N]``: the live, transformed pose for checking the rig.

Opens the configured source, runs every sample through the same MocapRelay the daemon uses, and prints
a few times a second: the vehicle body's NED position, roll/pitch/yaw (deg, FRD body in NED), the accepted
rate, ``reset_counter`` and every non-zero rejection counter; then the other tracked bodies. See
docs/mocap.md for the 90-degree rotation check and the signs to expect.
"""

from __future__ import annotations

import argparse
import math
import select
import sys
import time
from collections.abc import Callable
from typing import TextIO

from spero_onboard.frames.rotations import quat_to_euler_rpy
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.source import MocapSource, open_source
from spero_onboard.relay.messages import BodyPose, MocapHealth
from spero_onboard.relay.relay import MocapRelay

EXIT_OK = 0
EXIT_CONFIG = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, help="daemon config (TOML); its [mocap] table is used")
    parser.add_argument("--count", type=int, default=0, help="print N lines, then exit (0 = until Ctrl-C)")
    parser.add_argument("--interval", type=float, default=0.2, help="seconds between lines (default 0.2)")
    parser.add_argument("--duration", type=float, default=0.0, help="give up after this many seconds (0 = never)")


def format_pose(p: BodyPose | None, name: str, now_ns: int) -> str:
    if p is None:
        return f"{name}: no valid pose yet"
    roll, pitch, yaw = (math.degrees(a) for a in quat_to_euler_rpy(p.q_frd_to_ned_wxyz))
    n, e, d = p.pos_ned_m
    age_ms = (now_ns - p.capture_ns) * 1e-6
    return (
        f"{name}: N {n:+7.3f} E {e:+7.3f} D {d:+7.3f} m | roll {roll:+7.1f} pitch {pitch:+7.1f} yaw {yaw:+7.1f} deg"
        f" | frame {p.frame_number} age {age_ms:.0f} ms"
    )


def format_health(h: MocapHealth) -> str:
    skip = {"accepted", "sent"}
    bad = ", ".join(f"{k} {v}" for k, v in sorted(h.counters.items()) if v and k not in skip)
    state = "healthy" if h.healthy else "LOST"
    return f"  {state}, {h.rate_hz:.0f} Hz accepted, reset_counter {h.reset_counter}; rejected: {bad or 'none'}"


def probe_loop(
    cfg: MocapConfig,
    source: MocapSource,
    relay: MocapRelay,
    now_ns: Callable[[], int],
    wait: Callable[[float], None],
    *,
    out: TextIO,
    count: int = 0,
    interval_s: float = 0.2,
    duration_s: float = 0.0,
) -> int:
    """Poll, relay and print until ``count`` lines (or ``duration_s``). Returns the number of lines printed."""
    start = now_ns()
    next_print = start
    lines = 0
    while True:
        wait(0.01)
        t = now_ns()
        samples = source.poll(t)
        relay.ingest(samples, t)
        if t >= next_print:
            next_print = t + round(interval_s * 1e9)
            out.write(format_pose(relay.vehicle(), cfg.body, t) + "\n")
            for other in (cfg.rotor_body, cfg.wing_body):
                if other and relay.body(other) is not None:
                    out.write("  " + format_pose(relay.body(other), other, t) + "\n")
            out.write(format_health(relay.health(t)) + "\n")
            for ev in relay.drain_events():
                out.write(f"  event: {ev.text}\n")
            out.flush()
            lines += 1
            if count and lines >= count:
                return lines
        if duration_s and t - start >= duration_s * 1e9:
            return lines


def _load(path: str) -> MocapConfig:
    from spero_onboard.config import load_config

    return load_config(path).mocap


def run(args: argparse.Namespace) -> int:
    from spero_onboard.errors import ConfigError

    try:
        cfg = _load(args.config)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return EXIT_CONFIG
    source = open_source(cfg)
    relay = MocapRelay(cfg)
    fds = list(source.filenos())

    def wait(timeout_s: float) -> None:
        if fds:
            select.select(fds, [], [], timeout_s)
        else:
            time.sleep(timeout_s)  # zenoh: its own thread fills the queue

    print(f"mocap probe: {cfg.source} on {cfg.listen}, body {cfg.body!r}, world {cfg.world}, euler {cfg.euler}")
    try:
        probe_loop(
            cfg,
            source,
            relay,
            time.monotonic_ns,
            wait,
            out=sys.stdout,
            count=args.count,
            interval_s=args.interval,
            duration_s=args.duration,
        )
    except KeyboardInterrupt:
        pass
    finally:
        source.close()
    return EXIT_OK
