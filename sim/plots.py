"""The plots of a flight (``spero-onboard plot DIR``): trajectory, errors with phase boundaries, timeline.

Reads ``DIR/trace.json`` (written by ``spero-onboard sim --out DIR``) and writes PNGs beside it:
``trajectory.png`` (the paper's 3-D trajectory figure: commanded against measured), ``errors.png``
(the paper's error figure: position and attitude error traces with the phase boundaries) and
``timeline.png`` (rotor speed, counterbalance configuration, centre of pressure, wing state).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from sim.record import SimRecord
from spero_onboard.core.states import FlightState

_PHASE_COLOURS = {
    FlightState.VTOL: "#d8f0d8",
    FlightState.DECELERATION_PREPARATION: "#fde2c8",
    FlightState.ROTOR_DECELERATION: "#fbd0a8",
    FlightState.FORWARD_FLIGHT_INITIATION: "#f9bd88",
    FlightState.FORWARD_FLIGHT: "#fff3b0",
    FlightState.VTOL_INITIATION: "#cfe3f7",
    FlightState.ROTOR_ACCELERATION: "#b3d1f0",
}


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _shade_phases(ax: object, rec: SimRecord) -> None:
    for state, t0, t1 in rec.state_sequence():
        colour = _PHASE_COLOURS.get(state)
        if colour is not None:
            ax.axvspan(t0, t1, color=colour, lw=0)  # type: ignore[attr-defined]
        ax.axvline(t0, color="0.6", ls="--", lw=0.6)  # type: ignore[attr-defined]


def write_plots(rec: SimRecord, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = rec.column("t_s")
    paths: list[Path] = []

    # 1. trajectory: NED shown as x north, y east, height up
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(
        rec.column("sp_x_m"),
        rec.column("sp_y_m"),
        [-z for z in rec.column("sp_z_m")],
        "r-",
        lw=1.2,
        label="commanded (FC2 setpoint)",
    )
    ax.plot(rec.column("x_m"), rec.column("y_m"), [-z for z in rec.column("z_m")], "b-", lw=1.0, label="measured")
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y east (m)")
    ax.set_zlabel("height (m)")
    ax.set_title(f"{rec.scenario}: trajectory")
    ax.legend(loc="upper left")
    p = out_dir / "trajectory.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)

    # 2. errors with phase boundaries
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for name, label in (("x", "x"), ("y", "y"), ("z", "z")):
        e = [a - b for a, b in zip(rec.column(f"{name}_m"), rec.column(f"sp_{name}_m"), strict=True)]
        axes[0].plot(t, e, lw=0.9, label=label)
    axes[0].set_ylabel("position error (m)")
    for name in ("roll", "pitch", "yaw"):
        e = [_wrap(a - b) for a, b in zip(rec.column(f"{name}_rad"), rec.column(f"sp_{name}_rad"), strict=True)]
        axes[1].plot(t, e, lw=0.9, label=name)
    axes[1].set_ylabel("attitude error (rad)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        _shade_phases(ax, rec)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{rec.scenario}: error between commanded and measured (shaded: flight phases)")
    p = out_dir / "errors.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)

    # 3. timeline of the mechanisms
    fig, axes = plt.subplots(5, 1, figsize=(11, 10), sharex=True)
    axes[0].plot(t, rec.column("state"), drawstyle="steps-post", color="k", lw=1)
    axes[0].set_yticks([int(s) for s in FlightState], [s.name for s in FlightState], fontsize=6)
    axes[0].set_ylabel("state")
    axes[1].plot(t, rec.column("rotor_speed_rad_s"), lw=1)
    axes[1].set_ylabel("rotor (rad/s)")
    axes[2].plot(t, rec.column("cb_tilt_left_deg"), lw=1, label="tilt left")
    axes[2].plot(t, rec.column("cb_tilt_right_deg"), lw=1, ls="--", label="tilt right")
    axes[2].set_yticks([-90, 0, 90], ["+z opp", "forward", "-z opp"])
    axes[2].set_ylabel("counterbalances")
    axes[2].legend(fontsize=7, loc="upper right")
    ax2 = axes[2].twinx()
    ax2.plot(t, rec.column("cb_thrust_left_n"), lw=0.6, color="tab:red", alpha=0.6)
    ax2.plot(t, rec.column("cb_thrust_right_n"), lw=0.6, color="tab:purple", alpha=0.6)
    ax2.set_ylabel("thrust (N)", fontsize=7)
    axes[3].plot(t, [1000.0 * v for v in rec.column("cop_rail_m")], lw=1)
    axes[3].set_ylabel("CoP aft (mm)")
    axes[4].plot(t, rec.column("wing_flip_deg"), lw=1, label="flip angle")
    axes[4].plot(t, [190.0 * v for v in rec.column("wing_latched")], lw=0.8, ls=":", label="latched")
    axes[4].set_ylabel("wing (deg)")
    axes[4].set_xlabel("time (s)")
    axes[4].legend(fontsize=7, loc="upper right")
    for ax in axes[1:]:
        _shade_phases(ax, rec)
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{rec.scenario}: rotor, counterbalances, centre of pressure, wing")
    p = out_dir / "timeline.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)
    return paths


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path, help="a directory written by `spero-onboard sim --out DIR`")


def run(args: argparse.Namespace) -> int:
    trace = args.dir / "trace.json"
    if not trace.exists():
        print(f"spero-onboard plot: {trace} not found (run `spero-onboard sim --out {args.dir}` first)")
        return 2
    for p in write_plots(SimRecord.load_trace(trace), args.dir):
        print(p)
    return 0
