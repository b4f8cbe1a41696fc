"""``spero-onboard plot DIR``: the paper's figures and the per-phase RMSE table of a flight, real or simulated.

DIR is any of:

- a run directory of the daemon's own logs (``[daemon] log_dir``/NNNN-..., copied from the Pi): read with
  ``spero_onboard.logs.flight_data.read_run`` — the measured pose the daemon relayed against FC2's setpoints;
- a log directory holding run directories: every run, each into its own directory;
- a directory written by ``spero-onboard sim --out DIR`` (``trace.json``): the pose the sim's mocap captured
  at every tick against FC2's setpoint, so its ``rmse.md`` is the report's ``rmse_by_phase`` and ``rmse``
  (the same error, ``spero_onboard.analysis.paper_error``, and the same phases). Its daemon's logs are in
  ``DIR/run/logs/`` and plot like a real flight's.

The figures (``spero_onboard.analysis.flight_plots``): ``trajectory.png``, ``errors.png``, ``timeline.png``,
``transitions.png``, ``rmse.md`` / ``rmse.json``; with ``--fc1-ulog`` / ``--fc2-ulog`` (the boards' PX4 ULog
files) also ``merged.png``: the boards' own estimate, setpoints and outputs on the daemon's timeline.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sim.record import SimRecord
from sim.report import CLIMB_STICK_DEADBAND
from spero_onboard.logs.flight_data import Flight, FlightLogError, Track, is_run_dir, read_run


def flight_from_sim(rec: SimRecord) -> Flight:
    """The sim's per-tick trace as a ``Flight``: the mocap's pose (what the paper measured; the report's
    ``measured_errors``) against FC2's setpoint, the plant's ground contact, the true mechanisms."""
    col = {name: np.asarray(rec.column(name), dtype=float) for name in _columns()}
    t = col["t_s"]
    flight = Flight(
        source=f"sim trace ({rec.scenario}, seed {rec.seed})",
        title=f"{rec.scenario} (sim, mocap)",
        t0_ns=0,
        t_s=t,
        state=col["state"].astype(np.int64),
        pos_ned_m=np.column_stack([col["mocap_x_m"], col["mocap_y_m"], col["mocap_z_m"]]),
        att_rad=np.column_stack([col["mocap_roll_rad"], col["mocap_pitch_rad"], col["mocap_yaw_rad"]]),
        sp_pos_ned_m=np.column_stack([col["sp_x_m"], col["sp_y_m"], col["sp_z_m"]]),
        sp_att_rad=np.column_stack([col["sp_roll_rad"], col["sp_pitch_rad"], col["sp_yaw_rad"]]),
        landed=col["landed"] >= 0.5,
        climbing=np.abs(col["climb_stick"]) > CLIMB_STICK_DEADBAND,
        vtol_state=col["vtol_state"].astype(np.int64),
        state_changes=[(a, s, "") for s, a, _b in rec.state_sequence()],
        events=[(ts, src, text) for ts, src, text in rec.events],
    )
    p = flight.panels
    p["rotor (rad/s)"] = [("rotor speed (truth)", Track(t, col["rotor_speed_rad_s"]))]
    p["counterbalance tilt (deg)"] = [
        ("tilt left", Track(t, col["cb_tilt_left_deg"])),
        ("tilt right", Track(t, col["cb_tilt_right_deg"])),
    ]
    p["counterbalance thrust (N)"] = [
        ("left", Track(t, col["cb_thrust_left_n"])),
        ("right", Track(t, col["cb_thrust_right_n"])),
    ]
    p["CoP rail aft (mm)"] = [("rail", Track(t, 1000.0 * col["cop_rail_m"]))]
    p["wing flip (deg)"] = [
        ("flip (0 opposite, 190 same)", Track(t, col["wing_flip_deg"])),
        ("latched (x 190)", Track(t, 190.0 * col["wing_latched"])),
    ]
    p["FC2 VTOL state"] = [("vtol_state", Track(t, col["vtol_state"]))]
    return flight


def _columns() -> tuple[str, ...]:
    from sim.record import COLUMNS

    return COLUMNS


def write_plots(rec: SimRecord, out_dir: Path) -> list[Path]:
    """The figures of a simulated flight (``spero-onboard sim --out`` calls this)."""
    from spero_onboard.analysis.flight_plots import write_figures

    return write_figures(flight_from_sim(rec), out_dir)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "dir", type=Path, help="a run directory of the daemon's logs, a log directory, or a `sim --out` directory"
    )
    parser.add_argument("--out", type=Path, help="where to write the figures (default: beside the data)")
    parser.add_argument("--fc1-ulog", type=Path, help="FC1's PX4 ULog (.ulg) of the same flight")
    parser.add_argument("--fc2-ulog", type=Path, help="FC2's PX4 ULog (.ulg) of the same flight")


def plot_run(run_dir: Path, out: Path, ulogs: dict[str, Path]) -> list[Path]:
    """The figures of one run of the daemon's logs (and, with the boards' ULogs, the merged timeline)."""
    from spero_onboard.analysis.flight_plots import write_figures, write_merged_figure
    from spero_onboard.logs.ulog import merge_ulog

    flight = read_run(run_dir)
    paths = write_figures(flight, out)
    if ulogs:
        boards = [merge_ulog(flight, name, path) for name, path in sorted(ulogs.items())]
        paths.append(write_merged_figure(flight, boards, out))
        for b in boards:
            print(f"{b.name}: {b.path} aligned on {b.offset_source}: offset {b.offset_ns / 1e6:+.3f} ms")
            for note in b.notes:
                print(f"WARNING {note}")
    for note in flight.notes:
        print(f"note: {note}")
    return paths


def run(args: argparse.Namespace) -> int:
    d: Path = args.dir
    ulogs = {k: v for k, v in (("fc1", args.fc1_ulog), ("fc2", args.fc2_ulog)) if v is not None}
    for path in ulogs.values():
        if not path.is_file():
            print(f"spero-onboard plot: {path} not found")
            return 2
    try:
        if (d / "trace.json").exists() and not ulogs:
            paths = write_plots(SimRecord.load_trace(d / "trace.json"), args.out or d)
        elif is_run_dir(d):
            paths = plot_run(d, args.out or d, ulogs)
        elif d.is_dir() and any(is_run_dir(r) for r in sorted(d.iterdir())):
            runs = [r for r in sorted(d.iterdir()) if is_run_dir(r)]
            if ulogs and len(runs) > 1:
                print(f"spero-onboard plot: {d} holds {len(runs)} runs: give the one the ULog files belong to")
                return 2
            paths = []
            for r in runs:
                paths += plot_run(r, (args.out / r.name) if args.out else r, ulogs)
        else:
            print(
                f"spero-onboard plot: {d} holds no flight: want a run directory of the daemon's logs "
                "(events-*.jsonl, flight-*.tlog, inputs-*.sprl), a log directory of those, or a "
                "`spero-onboard sim --out` directory (trace.json)"
            )
            return 2
    except FlightLogError as exc:
        print(f"spero-onboard plot: {exc}")
        return 2
    for p in paths:
        print(p)
    return 0
