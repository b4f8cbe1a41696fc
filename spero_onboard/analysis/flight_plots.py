"""The paper's flight figures and the per-phase RMSE table, from a ``Flight`` (the daemon's logs or a sim trace).

``write_figures(flight, out_dir)`` writes:

- ``trajectory.png`` — the 3-D trajectory (the paper's figure): measured, coloured by the daemon's state,
  and the commanded position (FC2's setpoint) dashed;
- ``errors.png`` — position and attitude error against the commanded values (the paper's error figure),
  with the phases (a)–(f) shaded and labelled and dashed grey lines at their boundaries;
- ``timeline.png`` — the state, rotor speed, counterbalances, centre of pressure, wing and FC2's VTOL
  state (whatever the source recorded: see ``Flight.panels``);
- ``transitions.png`` — one panel per forward / backward transition: the states it went through against
  time (the transition timeline) with the rotor speed;
- ``merged.png`` (``write_merged_figure``, with the boards' ULog files) — the daemon's states and commands over
  each board's own estimate, setpoints and actuator outputs, on one timeline (``spero_onboard.logs.ulog``);
- ``rmse.md`` and ``rmse.json`` — RMSE of each error per phase (a)–(f) and per state, airborne samples only,
  samples where nothing was commanded (NaN) left out.

The error is ``spero_onboard.analysis.paper_error.paper_errors`` (the measured pose against the pilot's
command: FC2's position and yaw setpoints, level roll and pitch while FC2 flies as a multicopter) and the
phases come from ``spero_onboard.analysis.phases.flight_phases``: the definition and the function the sim's
report uses (``sim.report.measured_errors``, ``phase_of_ticks``), so the two tables compute the same figures
from the data each has.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from spero_onboard.analysis.paper_error import AXES, paper_errors, rmse
from spero_onboard.analysis.phases import BACKWARD_TRANSITION, FORWARD_TRANSITION, Phase, flight_phases
from spero_onboard.core.states import FlightState
from spero_onboard.logs.flight_data import Flight, FloatArray
from spero_onboard.logs.ulog import BoardLog

S = FlightState
STATE_COLOURS = {
    S.DISARMED: "#9e9e9e",
    S.ARMED: "#757575",
    S.ROTOR_SPIN_UP: "#7cb342",
    S.VTOL: "#2e7d32",
    S.DECELERATION_PREPARATION: "#fb8c00",
    S.ROTOR_DECELERATION: "#ef6c00",
    S.FORWARD_FLIGHT_INITIATION: "#e65100",
    S.FORWARD_FLIGHT: "#f9a825",
    S.VTOL_INITIATION: "#1e88e5",
    S.ROTOR_ACCELERATION: "#1565c0",
    S.KILL: "#c62828",
}
PHASE_COLOURS = {"a": "#e8f5e9", "b": "#c8e6c9", "c": "#ffe0b2", "d": "#fff9c4", "e": "#bbdefb", "f": "#dcedc8"}


def phases_of(flight: Flight) -> list[Phase]:
    return flight_phases(list(flight.t_s), [int(s) for s in flight.state], list(flight.landed), list(flight.climbing))


def flight_errors(flight: Flight) -> dict[str, FloatArray]:
    """The paper's error of each sample (``spero_onboard.analysis.paper_error``: measured against commanded)."""
    return paper_errors(flight.pos_ned_m, flight.att_rad, flight.sp_pos_ned_m, flight.sp_att_rad, flight.vtol_state)


def rmse_table(flight: Flight) -> dict[str, Any]:
    """``{"phases": [...], "states": {name: {...}}}``: the RMSE of the paper's error (``flight_errors``), airborne
    samples only, per phase (a)-(f) and per state: the sim's report's ``rmse_by_phase`` and ``rmse`` (by state)."""
    errs = flight_errors(flight)
    airborne = ~flight.landed
    phases = []
    for ph in phases_of(flight):
        sel = np.zeros(len(flight.t_s), dtype=bool)
        sel[ph.start : ph.stop] = True
        sel &= airborne
        row: dict[str, Any] = {
            "phase": ph.label,
            "name": ph.name,
            "t_start_s": round(ph.t_start_s, 3),
            "t_end_s": round(ph.t_end_s, 3),
            "samples": int(np.count_nonzero(sel)),
        }
        for k in AXES:
            row[k] = rmse(errs[k][sel])
        phases.append(row)
    states: dict[str, dict[str, float | None]] = {}
    for st in FlightState:
        idx = (flight.state == int(st)) & airborne
        if not np.any(idx):
            continue
        states[st.name] = {k: rmse(errs[k][idx]) for k in AXES}
    return {"source": flight.source, "phases": phases, "states": states, "notes": list(flight.notes)}


def format_rmse_table(table: dict[str, Any]) -> str:
    """The table as Markdown (rmse.md)."""

    def f(v: float | None) -> str:
        return "—" if v is None else f"{v:.4f}"

    head = "| x (m) | y (m) | z (m) | roll (rad) | pitch (rad) | yaw (rad) |"
    rule = "|---|---|---|---|---|---|"
    lines = [f"# RMSE, measured against commanded ({table['source']})", ""]
    lines += ["| phase | from (s) | to (s) " + head, "|---|---|---" + rule]
    for r in table["phases"]:
        lines.append(
            f"| ({r['phase']}) {r['name']} | {r['t_start_s']:.2f} | {r['t_end_s']:.2f} | "
            + " | ".join(f(r[k]) for k in AXES)
            + " |"
        )
    lines += ["", "| state " + head, "|---" + rule]
    for name, r in table["states"].items():
        lines.append(f"| {name} | " + " | ".join(f(r[k]) for k in AXES) + " |")
    for note in table["notes"]:
        lines += ["", f"note: {note}"]
    return "\n".join(lines) + "\n"


def _shade(ax: Any, phases: list[Phase], label: bool) -> None:
    for ph in phases:
        ax.axvspan(ph.t_start_s, ph.t_end_s, color=PHASE_COLOURS[ph.label], lw=0, zorder=0)
        ax.axvline(ph.t_start_s, color="0.55", ls="--", lw=0.7, zorder=1)
        if label:
            ax.text(
                (ph.t_start_s + ph.t_end_s) / 2.0,
                1.01,
                f"({ph.label})",
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="bottom",
                fontsize=8,
            )


def write_figures(flight: Flight, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    t = flight.t_s
    phases = phases_of(flight)
    title = flight.title

    # 1. the 3-D trajectory coloured by state (NED shown as x north, y east, height up)
    fig = plt.figure(figsize=(8, 6.5))
    ax3 = fig.add_subplot(projection="3d")
    p = flight.pos_ned_m
    seen: list[FlightState] = []
    i = 0
    n = len(t)
    while i < n:
        j = i
        while j + 1 < n and flight.state[j + 1] == flight.state[i]:
            j += 1
        st = S(int(flight.state[i])) if flight.state[i] >= 0 else None
        colour = STATE_COLOURS.get(st, "#000000") if st is not None else "#bdbdbd"
        k = min(j + 2, n)  # overlap one sample so the segments join
        ax3.plot(p[i:k, 0], p[i:k, 1], -p[i:k, 2], color=colour, lw=1.4)
        if st is not None and st not in seen:
            seen.append(st)
        i = j + 1
    sp = flight.sp_pos_ned_m
    ax3.plot(sp[:, 0], sp[:, 1], -sp[:, 2], color="k", ls="--", lw=0.8)
    handles = [Line2D([], [], color=STATE_COLOURS[s], lw=2, label=s.name) for s in seen]
    handles.append(Line2D([], [], color="k", ls="--", lw=0.8, label="commanded (FC2 setpoint)"))
    ax3.legend(handles=handles, loc="upper left", fontsize=7)
    ax3.set_xlabel("x north (m)")
    ax3.set_ylabel("y east (m)")
    ax3.set_zlabel("height (m)")
    ax3.set_title(f"{title}: trajectory, coloured by state")
    paths.append(_save(fig, out_dir / "trajectory.png"))
    plt.close(fig)

    # 2. errors against the commanded values, per phase
    errs = flight_errors(flight)
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for key, lab in (("x_m", "x"), ("y_m", "y"), ("z_m", "z")):
        axes[0].plot(t, errs[key], lw=0.9, label=lab)
    for key, lab in (("roll_rad", "roll"), ("pitch_rad", "pitch"), ("yaw_rad", "yaw")):
        axes[1].plot(t, errs[key], lw=0.9, label=lab)
    axes[0].set_ylabel("position error (m)")
    axes[1].set_ylabel("attitude error (rad)")
    axes[1].set_xlabel("time (s)")
    for k, a in enumerate(axes):
        _shade(a, phases, label=k == 0)
        a.legend(loc="upper right", fontsize=8)
        a.grid(alpha=0.3)
    names = ", ".join(sorted({f"({ph.label}) {ph.name}" for ph in phases}))
    axes[0].set_title(f"{title}: measured - commanded\n{names}", fontsize=10, pad=14)
    paths.append(_save(fig, out_dir / "errors.png"))
    plt.close(fig)

    # 3. the timeline of the mechanisms
    panels = [(name, tracks) for name, tracks in flight.panels.items() if any(len(tr) for _l, tr in tracks)]
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(11, 1.9 * (len(panels) + 1)), sharex=True)
    ax0 = axes[0]
    ax0.plot(t, flight.state, drawstyle="steps-post", color="k", lw=1)
    ax0.set_yticks([int(s) for s in FlightState], [s.name for s in FlightState], fontsize=6)
    ax0.set_ylabel("state")
    for a, (name, tracks) in zip(axes[1:], panels, strict=True):
        for label, tr in tracks:
            if len(tr):
                a.plot(tr.t_s, tr.values, lw=0.9, label=label)
        a.set_ylabel(name, fontsize=8)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=6, loc="upper right")
        a.grid(alpha=0.3)
    for a in axes:
        _shade(a, phases, label=a is ax0)
    axes[-1].set_xlabel("time (s)")
    ax0.set_title(f"{title}: state, rotor, counterbalances, centre of pressure, wing", pad=14)
    paths.append(_save(fig, out_dir / "timeline.png"))
    plt.close(fig)

    # 4. the transition timelines
    trans = transitions_of(flight)
    if trans:
        fig, axes = plt.subplots(len(trans), 1, figsize=(10, 2.4 * len(trans)), squeeze=False)
        rotor = flight.panels.get("rotor (rad/s)", [])
        for a, (kind, spans) in zip(axes[:, 0], trans, strict=True):
            t_a, t_b = spans[0][1], spans[-1][2]
            for k, (st, a0, b0) in enumerate(spans):
                a.barh(0, b0 - a0, left=a0 - t_a, color=STATE_COLOURS.get(st, "0.5"), height=0.6)
                a.text(a0 - t_a + (b0 - a0) / 2, 0.42 + 0.22 * (k % 2), f"{st.name}\n{b0 - a0:.2f} s", ha="center",
                       va="bottom", fontsize=6)  # fmt: skip
            a.set_yticks([])
            a.set_ylim(-0.5, 1.2)
            a.set_xlabel(f"time since the {kind} transition started (s)")
            a.set_title(f"{kind} transition at {t_a:.1f} s: {t_b - t_a:.2f} s", fontsize=9)
            if rotor and len(rotor[0][1]):
                r = rotor[0][1]
                sel = (r.t_s >= t_a - 0.5) & (r.t_s <= t_b + 0.5)
                a2 = a.twinx()
                a2.plot(r.t_s[sel] - t_a, r.values[sel], color="k", lw=0.9)
                a2.set_ylabel("rotor (rad/s)", fontsize=7)
        fig.tight_layout()
        paths.append(_save(fig, out_dir / "transitions.png"))
        plt.close(fig)

    # 5. the RMSE table
    table = rmse_table(flight)
    (out_dir / "rmse.json").write_text(json.dumps(table, indent=2) + "\n")
    (out_dir / "rmse.md").write_text(format_rmse_table(table))
    paths += [out_dir / "rmse.json", out_dir / "rmse.md"]
    return paths


def transitions_of(flight: Flight) -> list[tuple[str, list[tuple[FlightState, float, float]]]]:
    """Each forward / backward transition: its states with entry and exit times (to the state after it)."""
    changes = flight.state_changes
    end = float(flight.t_s[-1]) if len(flight.t_s) else 0.0
    spans = [(st, t0, changes[k + 1][0] if k + 1 < len(changes) else end) for k, (t0, st, _r) in enumerate(changes)]
    out: list[tuple[str, list[tuple[FlightState, float, float]]]] = []
    cur: list[tuple[FlightState, float, float]] = []
    kind = ""
    for st, a, b in spans:
        k = "forward" if st in FORWARD_TRANSITION else "backward" if st in BACKWARD_TRANSITION else ""
        if k and (not cur or k == kind):
            cur.append((st, a, b))
            kind = k
            continue
        if cur:
            out.append((kind, cur))
            cur = []
        if k:
            cur, kind = [(st, a, b)], k
    if cur:
        out.append((kind, cur))
    return out


def write_merged_figure(flight: Flight, boards: list[BoardLog], out_dir: Path) -> Path:
    """``merged.png``: the daemon's states and commands over each board's own estimate, setpoints and outputs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phases = phases_of(flight)
    rows = 1 + 3 * len(boards)
    fig, axes = plt.subplots(rows, 1, figsize=(11, 2.0 * rows), sharex=True)
    ax0 = axes[0]
    ax0.plot(flight.t_s, flight.state, drawstyle="steps-post", color="k", lw=1, label="daemon state")
    ax0.set_ylabel("daemon state")
    cmd = flight.panels.get("counterbalances (command)", [])
    if cmd:
        a2 = ax0.twinx()
        for label, tr in cmd[:2]:
            a2.plot(tr.t_s, tr.values, lw=0.7, ls=":", label=f"daemon {label}")
        a2.set_ylabel("command", fontsize=7)
        a2.legend(fontsize=6, loc="lower right")
    k = 1
    for b in boards:
        pos = b.topics.get("vehicle_local_position", {})
        sp = b.topics.get("vehicle_local_position_setpoint", {})
        ax = axes[k]
        if "z" in pos:
            ax.plot(pos["t_s"], -pos["z"], lw=0.9, label=f"{b.name} estimate (height)")
        if "z" in sp:
            ax.plot(sp["t_s"], -sp["z"], lw=0.9, ls="--", label=f"{b.name} setpoint (height)")
        ax.plot(flight.t_s, -flight.pos_ned_m[:, 2], lw=0.7, color="k", alpha=0.5, label="daemon ODOMETRY (height)")
        ax.set_ylabel("height (m)", fontsize=8)
        ax.legend(fontsize=6, loc="upper right")
        ax = axes[k + 1]
        if "x" in pos:
            ax.plot(pos["t_s"], pos["x"], lw=0.9, label=f"{b.name} estimate x")
            ax.plot(pos["t_s"], pos["y"], lw=0.9, label=f"{b.name} estimate y")
        if "x" in sp:
            ax.plot(sp["t_s"], sp["x"], lw=0.8, ls="--", label=f"{b.name} setpoint x")
        ax.plot(flight.t_s, flight.pos_ned_m[:, 0], lw=0.7, color="k", alpha=0.5, label="daemon ODOMETRY x")
        ax.set_ylabel("x, y (m)", fontsize=8)
        ax.legend(fontsize=6, loc="upper right")
        ax = axes[k + 2]
        outs = b.topics.get("actuator_outputs", {})
        for i in range(8):
            key = f"output[{i}]"
            if key in outs and np.any(outs[key] != 0):
                ax.plot(outs["t_s"], outs[key], lw=0.8, label=f"{b.name} {key}")
        ax.set_ylabel(f"{b.name} outputs", fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, loc="upper right", ncol=2)
        else:
            ax.text(0.5, 0.5, "no actuator_outputs in this ulog", transform=ax.transAxes, ha="center", fontsize=8)
        ax.set_title(f"{b.name}: {b.path.name}, aligned on {b.offset_source}", fontsize=8)
        k += 3
    for i, a in enumerate(axes):
        _shade(a, phases, label=i == 0)
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("time since the daemon started (s)")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "merged.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path
