"""Where the daemon's start goes: stamps of its start-up phases on CLOCK_MONOTONIC.

``mark(name)`` records the first time a phase ends: ``main`` (the command line's first line), ``imported``
(the daemon's modules), ``configured`` (config read, the core built with its stability check, the logs open),
``links open`` (both FC links and the mocap source open), ``in control`` (the settle over: READY=1). The
daemon logs them once it is in control; ``bench/bench_daemon.py`` reads that line and, knowing when it
exec'd the process, adds the interpreter's own start (exec -> ``main``).
"""

from __future__ import annotations

import time

PHASES = ("main", "imported", "configured", "links open", "in control")
STAMPS: dict[str, float] = {}


def mark(name: str) -> None:
    STAMPS.setdefault(name, time.monotonic())


def summary() -> str:
    """``"main 1234.567890 | imported +0.211 | ..."``: the first phase absolute (CLOCK_MONOTONIC s), the rest as
    time since the previous one."""
    parts = []
    prev: float | None = None
    for name in PHASES:
        t = STAMPS.get(name)
        if t is None:
            continue
        parts.append(f"{name} {t:.6f}" if prev is None else f"{name} +{t - prev:.3f}")
        prev = t
    return " | ".join(parts)
