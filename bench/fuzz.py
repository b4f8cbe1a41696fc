"""The fuzz bench (docs/security.md): every parser of untrusted bytes, 100,000 seeded mutations each by default.

    .venv/bin/python bench/fuzz.py [--inputs 100000] [--seed 1] [--target NAME] [--seconds-per-target 600]

Prints one row per target (inputs, documented rejections, crashes, invalid values forwarded, slowest input)
and exits 1 when any target crashed or forwarded an invalid value. The targets are tests/fuzz/targets_*.py.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.fuzz.harness import all_targets, run_target


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--target", action="append", help="only this target (repeatable)")
    ap.add_argument("--seconds-per-target", type=float, default=600.0, help="time bound per target")
    args = ap.parse_args()
    targets = [t for t in all_targets() if not args.target or t.name in args.target]
    print(f"# fuzz bench: {args.inputs} inputs per target, seed {args.seed}; {platform.machine()}, "
          f"Python {platform.python_version()}")  # fmt: skip
    heads = ("inputs", "rejected", "crashes", "invalid", "slowest", "wall")
    print(f"{'target':28s} " + " ".join(f"{h:>8s}" for h in heads))
    bad = False
    for t in targets:
        r = run_target(t, args.inputs, seed=args.seed, time_budget_s=args.seconds_per_target)
        print(f"{t.name:28s} {r.inputs:8d} {r.rejected:9d} {len(r.crashes):8d} {len(r.invalid):8d} "
              f"{r.slowest_s * 1e3:7.2f}ms {r.wall_s:6.1f}s")  # fmt: skip
        for f in (r.crashes + r.invalid)[:3]:
            print(f"    #{f.index} {f.data[:60]!r}: {f.what}")
        bad = bad or not r.ok
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
