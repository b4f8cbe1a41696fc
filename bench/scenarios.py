"""Fly every scenario of `spero-onboard sim` and print two markdown tables of what each report says.

    .venv/bin/python bench/scenarios.py --out out/scenarios [--only NAME ...]

Each scenario runs as `spero-onboard sim --scenario NAME --out OUT/NAME` (the bidirectional one with its
second, no-feedforward run). The first table is each report's verdict (result, last states, failed
expectations, sim time, real-time factor); the second is the fault table of docs/sim-results.md ("Faults: the
bounds each must respect"), from each report.json's `fault_metrics` (sim/report.py `fault_table_row`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from sim.report import FAULT_TABLE_HEADER, fault_table_row
from sim.scenarios import SCENARIOS


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/scenarios"))
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    names = args.only or list(SCENARIOS)
    rows = []
    fault_rows = []
    for name in names:
        out = args.out / name
        cmd = [sys.executable, "-m", "spero_onboard", "sim", "--scenario", name, "--seed", str(args.seed),
               "--quiet", "--out", str(out)]  # fmt: skip
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        report_path = out / "report.json"
        if not report_path.exists():
            rows.append(f"| `{name}` | error | exit {proc.returncode} | {proc.stderr.strip()[-200:]} | | |")
            fault_rows.append(f"| `{name}` | error (exit {proc.returncode}) | | | | | |")
            continue
        r = json.loads(report_path.read_text())
        states = [s["state"] for s in r["states"]]
        failed = [f"{e['name']}: {e['detail']}" for e in r["expectations"] if not e["passed"]]
        speed = r["sim_time_s"] / max(r["wall_time_s"], 1e-9)
        rows.append(
            f"| `{name}` | {'PASSED' if r['passed'] else 'FAILED'} | {' → '.join(states[-4:])} | "
            f"{'; '.join(failed) or '—'} | {r['sim_time_s']:.0f} s | {speed:.1f}x |"
        )
        fault_rows.append(fault_table_row(r))
        print(rows[-1], flush=True)
    print()
    print("| scenario | result | last states | failed expectations | sim time | real-time factor |")
    print("|---|---|---|---|---|---|")
    for row in rows:
        print(row)
    print()
    print(FAULT_TABLE_HEADER)
    for row in fault_rows:
        print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
