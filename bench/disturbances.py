"""Which of the room's disturbances sets which hover figure: fly the room, the ideal world, and the room with
each disturbance switched off in turn (same seeds), and print the paper's error over phase (b) per axis.

    .venv/bin/python bench/disturbances.py [--scenario bidirectional] [--seeds 1-4] [--workers 2]

A disturbance "dominates" a figure when switching it off lowers that figure the most. Switching one off keeps
every other draw of the seed (sim/profiles.py draws all of them whatever their sigma). Under load the flights
take longer but their figures are the same (lockstep): this bench's figures do not depend on the machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sim.campaign import parse_seeds
from sim.plant_config import IDEAL_IMU
from sim.profiles import IDEAL, ROOM, Profile

AXES = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
OFF: dict[str, dict[str, Any]] = {
    "turbulence": {"turbulence_sigma_ned_m_s": (0.0, 0.0, 0.0)},
    "rotor drag": {"rotor_drag_s_per_m": 0.0},
    "CG offset": {"cg_offset_sigma_frd_m": (0.0, 0.0, 0.0)},
    "motor mismatch": {"thrust_mismatch_sigma": 0.0, "torque_mismatch_sigma": 0.0},
    "rotor 1/rev": {"rotor_imbalance_kg_m": 0.0, "rotor_lift_1p_fraction": 0.0},
    "battery sag": {"battery_sag_per_s": 0.0, "battery_load_sag": 0.0},
    "WiFi link": {"wifi": None},
    "IMU noise and bias": {"imu": IDEAL_IMU},
}


def variants() -> dict[str, Profile]:
    out = {"room (all)": ROOM, "ideal (none)": IDEAL}
    for name, changes in OFF.items():
        out[f"room without {name}"] = dataclasses.replace(ROOM, **changes)  # same name: same draws
    return out


def fly(profile: Profile, scenario: str, seed: int) -> dict[str, float]:
    from sim.report import COMPARED_PHASES, paper_rmse
    from sim.scenarios import SCENARIOS
    from sim.world import World

    sc = SCENARIOS[scenario]()
    with tempfile.TemporaryDirectory(prefix="spero-bench-") as tmp:
        world = World(sc, seed=seed, work_dir=Path(tmp), lift_feedforward=True, profile=profile, pin_cpus=False)
        rec = world.run(None)
    return paper_rmse(rec, COMPARED_PHASES)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--scenario", default="bidirectional")
    ap.add_argument("--seeds", default="1-4")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    vs = variants()
    jobs = [(name, seed) for name in vs for seed in seeds]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {job: pool.submit(fly, vs[job[0]], args.scenario, job[1]) for job in jobs}
        results = {job: f.result() for job, f in futures.items()}
    mean = {name: {k: sum(results[(name, s)][k] for s in seeds) / len(seeds) for k in AXES} for name in vs}
    print(f"phase (b) RMSE, mean over seeds {args.seeds} of `{args.scenario}` (mocap pose against the command)\n")
    print("| world | " + " | ".join(AXES) + " |")
    print("|---|" + "---|" * len(AXES))
    for name in vs:
        print(f"| {name} | " + " | ".join(f"{mean[name][k]:.4f}" for k in AXES) + " |")
    print()
    room = mean["room (all)"]
    ideal = mean["ideal (none)"]
    for k in AXES:
        drops = {n: room[k] - mean[f"room without {n}"][k] for n in OFF}
        top = max(drops, key=lambda n: drops[n])
        share = drops[top] / room[k] if room[k] > 0 else 0.0
        if room[k] <= 1.25 * ideal[k]:  # no higher than the ideal world's: the disturbances do not set it
            print(
                f"- {k}: not set by the disturbances: the ideal world's is {ideal[k]:.4f}, the room's {room[k]:.4f} "
                f"(the largest drop, {top} off, {drops[top]:.4f})"
            )
        else:
            print(
                f"- {k}: dominated by {top} (switching it off lowers it by {drops[top]:.4f}, {share:.0%} of the "
                f"room's; the ideal world's is {ideal[k]:.4f})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
