"""CPU cost of the ground link's command check per payload (docs/security.md, "The ground link"): what zenoh's
thread spends on each payload of a flood, before anything reaches the tick.

    .venv/bin/python bench/bench_ground_verify.py [--n 12000]

Prints the CPU time (process time, best of 3) per payload for the flood's junk mix (tests/flood.py), for
well-formed commands with a wrong MAC (the expensive junk) and for genuine commands, with the machine's
load average, so a figure can be re-measured and compared."""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spero_onboard.ground.protocol import CommandVerifier, GroundCommandKind, sign_command
from tests.flood import ground_junk

KEYS = {"ground": b"0123456789abcdef0123456789abcdef"}
NOW = 10**18


def per_payload_us(payloads: list[bytes], reps: int = 3) -> float:
    best = float("inf")
    for _ in range(reps):
        v = CommandVerifier(KEYS, window_s=1e12)
        t0 = time.process_time()
        for p in payloads:
            v.verify(p, NOW)
        best = min(best, (time.process_time() - t0) / len(payloads))
    return best * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=12000)
    args = ap.parse_args()
    junk = list(ground_junk(args.n))
    wrong_mac = [p for i, p in enumerate(junk) if i % 6 in (2, 3)]
    genuine = [sign_command(KEYS["ground"], GroundCommandKind.ARM, "ground", NOW + i, f"id{i}") for i in range(2000)]
    load = os.getloadavg()[0]
    print(f"# ground command check, CPU us per payload; {platform.machine()}, Python {platform.python_version()}, "
          f"{os.cpu_count()} cores, load average {load:.1f}")  # fmt: skip
    for name, payloads in (("junk mix", junk), ("wrong-MAC commands", wrong_mac), ("genuine commands", genuine)):
        us = per_payload_us(payloads)
        print(f"{name:22s} {us:7.1f} us   ({1e6 / us:8.0f} payloads per CPU second)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
