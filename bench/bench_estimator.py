"""Cost of one board's own sensing and estimation per 10 ms step (sim/px4/imu.py + ekf.py): the IMU's sample
from two plant truths plus the EKF's step, with a vision sample every other step, on a recorded hover of the
SPERO plant. Run: ``.venv/bin/python bench/bench_estimator.py``. Reports CPU time per step (this process's
clock: a loaded machine inflates it far less than the wall clock) and, as a calibration of the machine's state,
the CPU time of a fixed pure-Python loop measured the same way."""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

from sim.interfaces import PlantInputs, PlantTruth
from sim.plant import Plant
from sim.plant_config import PIXHAWK_6X_IMU
from sim.px4.ekf import EkfStandIn
from sim.px4.imu import Imu


def _truths(n: int) -> list[PlantTruth]:
    """The plant hovering on its quads (a little motion: the truths change every step, as in a flight)."""
    plant = Plant()
    plant.reset_pose((0.0, 0.0, -1.5))
    out = []
    for i in range(n):
        hover = 0.665 + 0.01 * math.sin(i * 0.05)
        u = PlantInputs(quad_throttle=(hover, hover + 0.002, hover, hover - 0.002))
        for _ in range(5):
            plant.step(u, 0.002)
        out.append(plant.truth())
    return out


def run(truths: list[PlantTruth]) -> float:
    """CPU seconds per step for two boards' IMU + EKF (both step on the same truths, as in the runner)."""
    boards = [(Imu(PIXHAWK_6X_IMU, seed=s), EkfStandIn()) for s in (1, 2)]
    prev = truths[0]
    t0 = time.process_time()
    for k in range(1, len(truths)):
        tr = truths[k]
        t = k * 0.01
        for imu, ekf in boards:
            if k % 2 == 0:
                ekf.on_vision(t, t, pos_ned_m=tr.pos_ned_m, q_wxyz=tr.q_frd_to_ned_wxyz, frame_id=1, reset_counter=0)
            ekf.step(t, imu.sample(prev, tr, t, 0.01))
        prev = tr
    return (time.process_time() - t0) / (len(truths) - 1)


def calibration(n: int = 200_000) -> float:
    """CPU seconds per iteration of a fixed float loop (to compare machines and loads)."""
    t0 = time.process_time()
    x = 0.0
    for i in range(n):
        x += math.sqrt(i) * 1e-9
    return (time.process_time() - t0) / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    truths = _truths(round(args.seconds * 100))
    best = min(run(truths) for _ in range(args.repeats))
    cal = min(calibration() for _ in range(3))
    print(
        f"machine: nproc {os.cpu_count()}, {platform.machine()}, Python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"IMU + EKF, both boards: {best * 1e6:.1f} us CPU per 10 ms step ({best * 1e6 / 2:.1f} us per board), "
        f"best of {args.repeats} x {args.seconds:.0f} s"
    )
    print(f"calibration loop: {cal * 1e9:.0f} ns CPU per iteration")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
