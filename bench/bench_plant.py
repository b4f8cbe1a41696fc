"""How fast the SIL plant steps: microseconds per ``Plant.step`` and the real-time factor at 500 Hz.

Run: .venv/bin/python bench/bench_plant.py [--seconds SIM_S] [--repeats N]

Three cases: the bare plant step in hover (rotor at 80 rad/s, quads, counterbalances working); the
same in forward flight (the wing model on); and the step plus what the runner adds per step at most
(truth() every step, one Vicon frame every 5th step). Each in the ideal world and in the room profile's
(sim/profiles.py: turbulence, rotor drag, CG offset, mismatch, 1/rev ripple, battery sag). The best of N
repeats is reported, as the machine may be shared.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.interfaces import PlantInputs
from sim.plant import Plant
from sim.plant_config import PlantConfig
from sim.profiles import ROOM
from sim.vicon import ViconEmulator, ViconEmulatorConfig
from spero_onboard.core.params import GRAVITY_M_S2, PAPER

DT = 0.002  # the runner's 500 Hz


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


CFG = {"ideal": PlantConfig(), "room": ROOM.realise(1).plant}
WORLD = ["ideal"]


def hover_plant() -> tuple[Plant, PlantInputs]:
    plant = Plant(cfg=CFG[WORLD[0]], seed=1)
    plant.reset_pose((0.0, 0.0, -2.0), rotor_speed_rad_s=80.0)
    thr = (PAPER.weight_n - PAPER.rotor_lift_n(80.0)) / 4.0 / PAPER.quad_max_thrust_n
    u = PlantInputs(
        rotor_esc=0.06,
        cb_throttle_left=-0.9,
        cb_throttle_right=-0.9,
        cb_tilt_left=1.0,
        cb_tilt_right=1.0,
        quad_throttle=(thr, thr, thr, thr),
    )
    return plant, u


def ff_plant() -> tuple[Plant, PlantInputs]:
    plant = Plant(cfg=CFG[WORLD[0]], seed=1)
    plant.reset_pose((0.0, 0.0, -20.0), vel_ned_m_s=(15.0, 0.0, 0.0), wing_flip_deg=190.0, wing_latched=True)
    plant.set_fault("gust", True)
    thr = 0.5 * PAPER.mass_kg * GRAVITY_M_S2 / 4.0 / PAPER.quad_max_thrust_n
    u = PlantInputs(cb_throttle_left=0.0, cb_throttle_right=0.0, wing_flip_target_deg=190.0, quad_throttle=(thr,) * 4)
    return plant, u


def time_steps(plant: Plant, u: PlantInputs, n: int, with_sensors: bool) -> float:
    vicon = ViconEmulator(ViconEmulatorConfig(rotor_name="SPERO_rotor"), seed=1)
    step = plant.step
    t0 = time.perf_counter()
    if with_sensors:
        for i in range(n):
            step(u, DT)
            truth = plant.truth()
            if i % 5 == 0:
                vicon.frame(i * DT, truth)
    else:
        for _ in range(n):
            step(u, DT)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per repeat (default 20)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    n = round(args.seconds / DT)
    print(f"python {platform.python_version()}, nproc {os.cpu_count()}, CPU {cpu_model()}")
    print(f"{n} steps of {DT * 1e3:.0f} ms per repeat, best of {args.repeats}")
    for world in ("ideal", "room"):
        WORLD[0] = world
        for label, make, sensors in (
            ("hover step", hover_plant, False),
            ("forward-flight step (gust on)", ff_plant, False),
            ("hover step + truth() + Vicon 100 Hz", hover_plant, True),
        ):
            best = min(time_steps(*make(), n, sensors) for _ in range(args.repeats))
            us = best / n * 1e6
            print(f"{world:5s} {label:40s} {us:7.1f} us/step   real-time factor at 500 Hz: {DT * 1e6 / us:6.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
