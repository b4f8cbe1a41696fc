"""From a flight's record to ``report.json`` and the table a person reads (SPEC section 9, issue 7)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.record import COLUMNS, SimRecord
from sim.scenarios import Scenario
from sim.verdicts import judge, metrics
from spero_onboard.analysis.paper_error import FloatArray, paper_errors, rmse
from spero_onboard.analysis.phases import flight_phases
from spero_onboard.core.states import FlightState
from spero_onboard.provenance import provenance

S = FlightState

#: The paper's measured figures (section V): transition times and VTOL hover RMSE.
PAPER_FORWARD_S = 4.2
PAPER_BACKWARD_S = 3.8
PAPER_RMSE = {"x_m": 0.074, "y_m": 0.064, "z_m": 0.008, "roll_rad": 0.017, "pitch_rad": 0.027, "yaw_rad": 0.040}
TRANSITION_TOLERANCE = 0.25
#: "No loss of yaw or altitude control": the bounds the report checks while airborne, in every phase.
YAW_CONTROL_BOUND_RAD = 0.5
ALTITUDE_CONTROL_BOUND_M = 0.5
#: FC2's own VTOL transitions (PX4 TRANSITION_TO_FW / TRANSITION_TO_MC, only in open air): PX4's transition
#: task has no altitude setpoint, it drives the vertical velocity to zero (FlightTaskTransition), so the wing's
#: changing lift makes it drift by metres (docs/px4-setup.md). There the report checks that the vertical speed
#: stays within PX4's own limits (MPC_Z_VEL_MAX_UP / _DN, read from FC2's parameter file) and that the drift
#: from the altitude at the transition's start stays under this bound.
PX4_TRANSITION_DRIFT_BOUND_M = 3.0
PX4_TRANSITION_STATES = {1: "TRANSITION_TO_FW", 2: "TRANSITION_TO_MC"}  # MAV_VTOL_STATE

FORWARD_STATES = (S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION, S.FORWARD_FLIGHT_INITIATION)
BACKWARD_STATES = (S.VTOL_INITIATION, S.ROTOR_ACCELERATION)


@dataclass(frozen=True, slots=True)
class Expectation:
    name: str
    passed: bool
    detail: str


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _errors(rec: SimRecord) -> dict[str, list[float]]:
    """True pose against FC2's setpoint, per tick: what "loss of control" and the transitions' maxima judge."""
    col = {n: rec.column(n) for n in COLUMNS}
    return {
        "x_m": [a - b for a, b in zip(col["x_m"], col["sp_x_m"], strict=True)],
        "y_m": [a - b for a, b in zip(col["y_m"], col["sp_y_m"], strict=True)],
        "z_m": [a - b for a, b in zip(col["z_m"], col["sp_z_m"], strict=True)],
        "roll_rad": [_wrap(a - b) for a, b in zip(col["roll_rad"], col["sp_roll_rad"], strict=True)],
        "pitch_rad": [_wrap(a - b) for a, b in zip(col["pitch_rad"], col["sp_pitch_rad"], strict=True)],
        "yaw_rad": [_wrap(a - b) for a, b in zip(col["yaw_rad"], col["sp_yaw_rad"], strict=True)],
    }


def measured_errors(rec: SimRecord) -> dict[str, FloatArray]:
    """The paper's error, per tick (``spero_onboard.analysis.paper_error``, the definition ``spero-onboard plot``
    uses on the daemon's logs): the pose the mocap captured (the trace's ``mocap_*`` columns) against what the
    pilot commanded — FC2's position setpoint, level roll and pitch while FC2 flies as a multicopter (its
    attitude setpoint in PX4's FW and its transitions), FC2's yaw setpoint. NaN where the mocap saw nothing."""

    def xyz(*names: str) -> FloatArray:
        return np.asarray([rec.column(n) for n in names], dtype=float).reshape(3, -1).T

    return paper_errors(
        xyz("mocap_x_m", "mocap_y_m", "mocap_z_m"),
        xyz("mocap_roll_rad", "mocap_pitch_rad", "mocap_yaw_rad"),
        xyz("sp_x_m", "sp_y_m", "sp_z_m"),
        xyz("sp_roll_rad", "sp_pitch_rad", "sp_yaw_rad"),
        rec.column("vtol_state"),
    )


#: The paper's error figure's phases, (a) to (f).
PHASES: tuple[str, ...] = (
    "a_takeoff",
    "b_vtol",
    "c_forward_transition",
    "d_forward_flight",
    "e_backward_transition",
    "f_landing",
)
#: What the paper's RMSE figures average over, by its text: "the largest deviations occurred during takeoff (a)
#: and VTOL mode (b), with RMSE of 0.074 m in x, 0.064 m in y, and 0.008 m in z"; the roll/pitch/yaw figures
#: follow in the next sentence without naming phases. The report shows all six over (a) and (b) together.
PAPER_PHASES: tuple[str, ...] = ("a_takeoff", "b_vtol")
#: What the verdict compares with the paper: (b) alone. The emulated FC2 flies the takeoff as position control
#: from the table (sim/px4/fc2.py: no takeoff ramp, MPC_TKO_RAMP_T), so phase (a)'s error measures that
#: stand-in's lift-off (a 6 cm overshoot even in the ideal world: 64 mm RMSE in z over (a)), not the daemon;
#: over (b) the figures are the hover's own, which is what the disturbances and the daemon set. Both spans
#: are in the report and the table.
COMPARED_PHASES: tuple[str, ...] = ("b_vtol",)


#: The pilot's climb stick off centre by more than this: a climb or descent input (phases (a) and (f)).
CLIMB_STICK_DEADBAND = 1e-6
_PHASE_KEY = {name[0]: name for name in PHASES}


def phase_of_ticks(rec: SimRecord) -> list[str | None]:
    """Each tick's phase of the paper's error figure, cut by ``spero_onboard.analysis.phases.flight_phases``
    (the function ``spero-onboard plot`` cuts the daemon's logs with) from the daemon's state, the plant's
    ground contact and the pilot's climb stick; None on the ground or in no phase. A new list each call, the
    phases cut once while the rows are the same (``SimRecord.derived``: the report asks a dozen times)."""
    return list(rec.derived("phase_of_ticks", lambda: _phase_of_ticks(rec)))


def _phase_of_ticks(rec: SimRecord) -> list[str | None]:
    states = [int(s) for s in rec.column("state")]
    landed = [v >= 0.5 for v in rec.column("landed")]
    climbing = [abs(v) > CLIMB_STICK_DEADBAND for v in rec.column("climb_stick")]
    out: list[str | None] = [None] * len(states)
    for ph in flight_phases(rec.column("t_s"), states, landed, climbing):
        for i in range(ph.start, ph.stop):
            if not landed[i]:  # a bounce's landed ticks belong to no phase's statistics
                out[i] = _PHASE_KEY[ph.label]
    return out


def _rmse_of(values: FloatArray) -> float:
    """``paper_error.rmse``, NaN when there is nothing to average (the report's figures are numbers)."""
    got = rmse(values)
    return math.nan if got is None else got


def _tick_s(rec: SimRecord) -> float:
    return rec.rows[1][0] - rec.rows[0][0] if len(rec.rows) > 1 else 0.0


def rmse_by_phase(rec: SimRecord) -> dict[str, dict[str, float]]:
    """The paper's error (``measured_errors``) as RMSE per phase (a)-(f), each with its duration."""
    errs = measured_errors(rec)
    phases = np.asarray(phase_of_ticks(rec), dtype=object)
    out: dict[str, dict[str, float]] = {}
    for name in PHASES:
        sel = phases == name
        if np.any(sel):
            out[name] = {k: _rmse_of(v[sel]) for k, v in errs.items()}
            out[name]["duration_s"] = round(int(np.count_nonzero(sel)) * _tick_s(rec), 2)
    return out


def paper_rmse(rec: SimRecord, phases: Sequence[str] = PAPER_PHASES) -> dict[str, float]:
    """The paper's error as RMSE over ``phases`` together (default: (a) takeoff and (b) VTOL)."""
    errs = measured_errors(rec)
    sel = np.asarray([ph in phases for ph in phase_of_ticks(rec)], dtype=bool)
    out = {k: _rmse_of(v[sel]) for k, v in errs.items()}
    out["duration_s"] = round(int(np.count_nonzero(sel)) * _tick_s(rec), 2)
    return out


def transitions(rec: SimRecord) -> dict[str, Any]:
    seq = rec.state_sequence()
    forward: list[float] = []
    backward: list[float] = []
    aborts: list[dict[str, Any]] = []
    start_fwd: float | None = None
    start_bwd: float | None = None
    for i, (state, t_enter, _t_exit) in enumerate(seq):
        prev = seq[i - 1][0] if i > 0 else None
        if state == S.DECELERATION_PREPARATION:
            start_fwd = t_enter
        elif state == S.FORWARD_FLIGHT and start_fwd is not None and prev == S.FORWARD_FLIGHT_INITIATION:
            forward.append(round(t_enter - start_fwd, 3))
            start_fwd = None
        elif state == S.VTOL_INITIATION and prev == S.FORWARD_FLIGHT:
            start_bwd = t_enter
        elif state == S.VTOL and start_bwd is not None and prev == S.ROTOR_ACCELERATION:
            backward.append(round(t_enter - start_bwd, 3))
            start_bwd = None
        # an abort: a transitional state left for its abort target instead of its successor
        if prev in FORWARD_STATES and state in (S.ROTOR_ACCELERATION, S.VTOL_INITIATION):
            aborts.append({"t_s": round(t_enter, 3), "from": prev.name, "to": state.name})
            start_fwd = None
        if prev == S.VTOL_INITIATION and state == S.FORWARD_FLIGHT_INITIATION:
            aborts.append({"t_s": round(t_enter, 3), "from": prev.name, "to": state.name})
    return {
        "forward_s": forward[0] if forward else None,
        "backward_s": backward[0] if backward else None,
        "forward_all_s": forward,
        "backward_all_s": backward,
        "aborts": aborts,
    }


def _rmse(values: Sequence[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else math.nan


def rmse_by_state(rec: SimRecord) -> dict[str, dict[str, float]]:
    """The paper's error (``measured_errors``) as RMSE per daemon state, airborne."""
    errs = measured_errors(rec)
    states = np.asarray(rec.column("state"), dtype=float)
    airborne = np.asarray(rec.column("landed"), dtype=float) < 0.5
    out: dict[str, dict[str, float]] = {}
    for state in FlightState:
        sel = (states == int(state)) & airborne
        if np.any(sel):
            out[state.name] = {k: _rmse_of(v[sel]) for k, v in errs.items()}
    return out


def hover_indices(rec: SimRecord) -> list[int]:
    """Hover: the ticks of the paper's phase (b) "VTOL" (``phase_of_ticks``), airborne in VTOL after the
    takeoff (the climb stick centred for ``phases.HOVER_SETTLE_S``) and before the landing phase (f)."""
    return [i for i, ph in enumerate(phase_of_ticks(rec)) if ph == "b_vtol"]


def hover_rmse(rec: SimRecord) -> dict[str, float]:
    """The paper's error over phase (b) alone (hover)."""
    return paper_rmse(rec, ("b_vtol",))


def _phase_indices(rec: SimRecord, phase: tuple[FlightState, ...]) -> list[list[int]]:
    """Index runs of contiguous ticks spent in any of ``phase``'s states."""
    runs: list[list[int]] = []
    current: list[int] = []
    for i, s in enumerate(rec.column("state")):
        if s >= 0 and FlightState(int(s)) in phase:
            current.append(i)
        elif current:
            runs.append(current)
            current = []
    if current:
        runs.append(current)
    return runs


def max_errors(rec: SimRecord) -> tuple[dict[str, float | None], dict[str, float | None]]:
    errs = _errors(rec)
    alt: dict[str, float | None] = {}
    yaw: dict[str, float | None] = {}
    for key, phase in (("forward_transition", FORWARD_STATES), ("backward_transition", BACKWARD_STATES)):
        idx = [i for run in _phase_indices(rec, phase) for i in run]
        alt[key] = round(max(abs(errs["z_m"][i]) for i in idx), 4) if idx else None
        yaw[key] = round(max(abs(errs["yaw_rad"][i]) for i in idx), 4) if idx else None
    return alt, yaw


def control_bounds(rec: SimRecord) -> Expectation:
    """No loss of yaw or altitude control in any phase, while airborne (FC2's own VTOL transitions: the
    altitude part is ``px4_transitions``)."""
    errs = _errors(rec)
    landed = rec.column("landed")
    vtol = rec.column("vtol_state")
    t = rec.column("t_s")
    worst_yaw = (0.0, 0.0)
    worst_alt = (0.0, 0.0)
    for i in range(len(t)):
        if landed[i] >= 0.5:
            continue
        if abs(errs["yaw_rad"][i]) > worst_yaw[0]:
            worst_yaw = (abs(errs["yaw_rad"][i]), t[i])
        if int(vtol[i]) not in PX4_TRANSITION_STATES and abs(errs["z_m"][i]) > worst_alt[0]:
            worst_alt = (abs(errs["z_m"][i]), t[i])
    ok = worst_yaw[0] < YAW_CONTROL_BOUND_RAD and worst_alt[0] < ALTITUDE_CONTROL_BOUND_M
    outside = " outside FC2's VTOL transitions" if any(int(v) in PX4_TRANSITION_STATES for v in vtol) else ""
    return Expectation(
        "no loss of yaw or altitude control",
        ok,
        f"airborne, every phase: max |yaw error| {worst_yaw[0]:.3f} rad at {worst_yaw[1]:.1f} s "
        f"(bound {YAW_CONTROL_BOUND_RAD} rad), max |altitude error|{outside} {worst_alt[0]:.3f} m at "
        f"{worst_alt[1]:.1f} s (bound {ALTITUDE_CONTROL_BOUND_M} m)",
    )


def px4_vertical_limits_m_s() -> tuple[float, float]:
    """(climb, sink) speed limits of FC2's parameter file: MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN."""
    from sim.px4.params import load_params_file
    from spero_onboard.px4.params import default_param_file

    values = {e.name: e.value for e in load_params_file(default_param_file(2))}
    return float(values.get("MPC_Z_VEL_MAX_UP", 3.0)), float(values.get("MPC_Z_VEL_MAX_DN", 1.5))


def px4_transitions(rec: SimRecord) -> list[dict[str, Any]]:
    """Each of FC2's own VTOL transitions: kind, start, duration, the altitude drift from its start and the
    fastest climb and sink (from the true z, one tick apart)."""
    vtol = rec.column("vtol_state")
    t = rec.column("t_s")
    z = rec.column("z_m")
    out: list[dict[str, Any]] = []
    i = 0
    n = len(t)
    while i < n:
        kind = int(vtol[i])
        if kind not in PX4_TRANSITION_STATES:
            i += 1
            continue
        j = i
        while j + 1 < n and int(vtol[j + 1]) == kind:
            j += 1
        z0 = z[i - 1] if i > 0 else z[i]
        drift = max(abs(z[k] - z0) for k in range(i, j + 1))
        rates = [-(z[k] - z[k - 1]) / (t[k] - t[k - 1]) for k in range(max(i, 1), j + 1) if t[k] > t[k - 1]]
        out.append(
            {
                "kind": PX4_TRANSITION_STATES[kind],
                "t_start_s": round(t[i], 3),
                "duration_s": round(t[j] - t[i] + (t[1] - t[0] if n > 1 else 0.0), 3),
                "max_altitude_drift_m": round(drift, 4),
                "max_climb_m_s": round(max([0.0, *rates]), 3),
                "max_sink_m_s": round(max([0.0, *(-r for r in rates)]), 3),
            }
        )
        i = j + 1
    return out


def px4_transition_bounds(trans: Sequence[dict[str, Any]]) -> Expectation:
    """FC2's own VTOL transitions: vertical speed within PX4's limits, drift under the bound."""
    up, dn = px4_vertical_limits_m_s()
    ok = all(
        tr["max_altitude_drift_m"] < PX4_TRANSITION_DRIFT_BOUND_M
        and tr["max_climb_m_s"] <= up
        and tr["max_sink_m_s"] <= dn
        for tr in trans
    )
    parts = [
        f"{tr['kind']} at {tr['t_start_s']:.1f} s: drift {tr['max_altitude_drift_m']:.2f} m, "
        f"climb {tr['max_climb_m_s']:.2f} / sink {tr['max_sink_m_s']:.2f} m/s"
        for tr in trans
    ]
    return Expectation(
        "vertical speed held through FC2's VTOL transitions",
        ok,
        "; ".join(parts) + f" (bounds: drift {PX4_TRANSITION_DRIFT_BOUND_M} m, climb {up} / sink {dn} m/s, PX4's "
        "MPC_Z_VEL_MAX_UP/_DN: PX4 holds vertical speed there, not altitude)",
    )


def trimmed_flight(rec: SimRecord, need_s: float) -> Expectation:
    """Trimmed forward flight: FC2 in FW (vtol_state 4) with the quads off, for at least ``need_s``."""
    vtol = rec.column("vtol_state")
    quads = rec.column("quad_thrust_total_n")
    speed = rec.column("airspeed_m_s")
    dt = rec.rows[1][0] - rec.rows[0][0] if len(rec.rows) > 1 else 0.0
    fw = [i for i in range(len(vtol)) if int(vtol[i]) == 4 and quads[i] < 0.5]
    got = len(fw) * dt
    top = max(speed) if speed else 0.0
    return Expectation(
        f"trimmed forward flight: FC2 in FW with the quads off for {need_s:.0f} s",
        got >= need_s,
        f"{got:.1f} s in FW with the quads off; top airspeed {top:.1f} m/s",
    )


def _is_subsequence(needle: Sequence[FlightState], hay: Sequence[FlightState]) -> bool:
    it = iter(hay)
    return all(any(h == n for h in it) for n in needle)


def expectations(
    rec: SimRecord,
    scenario: Scenario,
    trans: dict[str, Any],
    rmse: dict[str, dict[str, float]],
    fc2_transitions: Sequence[dict[str, Any]],
) -> list[Expectation]:
    seq = [s for s, _a, _b in rec.state_sequence()]
    names = " → ".join(s.name for s in seq) or "(none)"
    out: list[Expectation] = []
    if scenario.expected_states is not None:
        ok = tuple(seq) == scenario.expected_states
        out.append(Expectation("states in the expected order", ok, names))
    if scenario.must_visit:
        ok = _is_subsequence(scenario.must_visit, seq)
        want = " … ".join(s.name for s in scenario.must_visit)
        out.append(Expectation("states visited in order", ok, f"want {want}; got {names}"))
    for state in scenario.never_visit:
        ok = state not in seq
        out.append(Expectation(f"never enters {state.name}", ok, f"got {names}"))
    if scenario.final_state is not None:
        last = seq[-1] if seq else None
        out.append(
            Expectation(
                f"ends {scenario.final_state.name}",
                last == scenario.final_state,
                f"last state {last.name if last is not None else None}",
            )
        )
    if scenario.name == "bidirectional":
        for key, paper in (("forward_s", PAPER_FORWARD_S), ("backward_s", PAPER_BACKWARD_S)):
            got = trans[key]
            ok = got is not None and abs(got - paper) <= TRANSITION_TOLERANCE * paper
            out.append(
                Expectation(
                    f"{key} within 25 % of the paper's {paper} s", ok, f"measured {got} s; {_breakdown(rec, key)}"
                )
            )
        vtol = paper_rmse(rec, COMPARED_PHASES)
        both = paper_rmse(rec, PAPER_PHASES)
        for k, paper in PAPER_RMSE.items():
            got = vtol.get(k, math.nan)
            out.append(
                Expectation(
                    f"VTOL hover RMSE {k} no worse than the paper's",
                    got <= paper,
                    f"{got:.4f} vs paper {paper} (mocap pose against the pilot's command over phase (b), "
                    f"{vtol['duration_s']:.1f} s; over (a) + (b) {both[k]:.4f})",
                )
            )
    if scenario.require_fw_s > 0.0:
        out.append(trimmed_flight(rec, scenario.require_fw_s))
    out.append(control_bounds(rec))
    if fc2_transitions:
        out.append(px4_transition_bounds(fc2_transitions))
    for fault in rec.faults:
        out.append(Expectation(f"fault {fault['name']} ends safe", bool(fault.get("safe")), str(fault.get("outcome"))))
    out.extend(supervision(rec, scenario))
    for bound, value in judge(rec, scenario.bounds):
        what = f"{bound.metric}({bound.state})" if bound.state else bound.metric
        out.append(
            Expectation(
                f"bound: {what} {'>=' if bound.at_least else '<='} {bound.limit:g}",
                bound.holds(value),
                f"measured {value:g}; {bound.why}",
            )
        )
    return out


def supervision(rec: SimRecord, scenario: Scenario) -> list[Expectation]:
    """systemd's view: it must not give up on the unit, and restarts no more often than the fault explains
    (a restart storm fails every scenario)."""
    sup = rec.supervisor
    gave_up = sup.get("gave_up")
    restarts = int(rec.daemon_restarts)
    return [
        Expectation("systemd keeps the unit", not gave_up, str(gave_up) if gave_up else f"state {sup.get('state')}"),
        Expectation(
            f"daemon restarts at most {scenario.max_restarts}",
            restarts <= scenario.max_restarts,
            f"{restarts} restart(s), {sup.get('watchdog_kills', 0)} by the watchdog",
        ),
    ]


def _breakdown(rec: SimRecord, key: str) -> str:
    phase = FORWARD_STATES if key == "forward_s" else BACKWARD_STATES
    seq = rec.state_sequence()
    parts = [f"{s.name} {b - a:.2f} s" for s, a, b in seq if s in phase]
    return "time per state: " + (", ".join(parts) if parts else "none")


#: FC2's estimate against the truth, per state of the estimate (sim/px4/ekf.py): what FC2's controllers act on.
ESTIMATOR_ERROR_KEYS: tuple[tuple[str, str, str], ...] = (
    ("x_m", "est_x_m", "x_m"),
    ("y_m", "est_y_m", "y_m"),
    ("z_m", "est_z_m", "z_m"),
    ("vx_m_s", "est_vx_m_s", "vx_m_s"),
    ("vy_m_s", "est_vy_m_s", "vy_m_s"),
    ("vz_m_s", "est_vz_m_s", "vz_m_s"),
    ("roll_rad", "est_roll_rad", "roll_rad"),
    ("pitch_rad", "est_pitch_rad", "pitch_rad"),
    ("yaw_rad", "est_yaw_rad", "yaw_rad"),
)


def estimator_errors(rec: SimRecord) -> dict[str, list[float]]:
    """Per tick, FC2's estimate minus the truth (angles wrapped), per key of ``ESTIMATOR_ERROR_KEYS``."""
    out: dict[str, list[float]] = {}
    for key, est, true in ESTIMATOR_ERROR_KEYS:
        pairs = zip(rec.column(est), rec.column(true), strict=True)
        out[key] = [_wrap(a - b) for a, b in pairs] if key.endswith("_rad") else [a - b for a, b in pairs]
    return out


def estimator_error(rec: SimRecord, phases: Mapping[str, Sequence[int]] | None = None) -> dict[str, dict[str, Any]]:
    """The estimator's error per phase: RMSE and largest |error| of each estimated state, the share of ticks with
    a valid local position, the phase's duration. ``phases`` maps a name to row indices; by default each flight
    state the daemon entered, plus "airborne" (every tick off the ground). Rows before FC2 first navigated are
    left out (there is no estimate to judge yet)."""
    errs = rec.derived("estimator_errors", lambda: estimator_errors(rec))  # read only here
    valid = rec.column("est_xy_valid")
    started = next((i for i, v in enumerate(valid) if v >= 0.5), len(valid))
    if phases is None:
        states = rec.column("state")
        landed = rec.column("landed")
        by: dict[str, list[int]] = {}
        for i in range(started, len(states)):
            if states[i] >= 0:
                by.setdefault(FlightState(int(states[i])).name, []).append(i)
        by["airborne"] = [i for i in range(started, len(landed)) if landed[i] < 0.5]
        phases = by
    dt = rec.rows[1][0] - rec.rows[0][0] if len(rec.rows) > 1 else 0.0
    out: dict[str, dict[str, Any]] = {}
    for name, idx in phases.items():
        idx = [i for i in idx if i >= started]
        if not idx:
            continue
        out[name] = {
            "rmse": {k: round(_rmse([v[i] for i in idx]), 5) for k, v in errs.items()},
            "max_abs": {k: round(max(abs(v[i]) for i in idx), 5) for k, v in errs.items()},
            "valid_fraction": round(sum(1 for i in idx if valid[i] >= 0.5) / len(idx), 4),
            "duration_s": round(len(idx) * dt, 2),
        }
    return out


def estimator_error_by_phase(rec: SimRecord) -> dict[str, dict[str, Any]]:
    """``estimator_error`` per phase (a)-(f) of the paper's error figure (``phase_of_ticks``, the phases of
    ``rmse_by_phase``), keyed as there; a phase the flight did not fly is left out."""
    by: dict[str, list[int]] = {}
    for i, ph in enumerate(phase_of_ticks(rec)):
        if ph is not None:
            by.setdefault(ph, []).append(i)
    return estimator_error(rec, {name: by[name] for name in PHASES if name in by})


def _phase_label(name: str) -> str:
    """ "b_vtol" -> "(b) vtol" (the error table's labels); any other name as it is."""
    return f"({name[0]}) {name[2:].replace('_', ' ')}" if name in PHASES else name


def format_estimator_error(est: Mapping[str, Mapping[str, Any]], per: str = "state") -> list[str]:
    """The report table's section on the estimator: RMSE per state or per phase (``per``: the column's head) of
    position, velocity, tilt and yaw."""
    lines = ["", f"estimator error (FC2's estimate - truth) per {per}, RMSE"]
    head = f"{'xy m':>8s} {'z m':>8s} {'v m/s':>8s} {'tilt rad':>9s} {'yaw rad':>8s} {'valid':>6s}"
    lines.append(f"{'  ' + per:28s} {head}")
    for name, e in est.items():
        r = e["rmse"]
        xy = math.hypot(r["x_m"], r["y_m"])
        v = math.sqrt(r["vx_m_s"] ** 2 + r["vy_m_s"] ** 2 + r["vz_m_s"] ** 2)
        tilt = math.hypot(r["roll_rad"], r["pitch_rad"])
        lines.append(
            f"{'  ' + _phase_label(name):28s} {xy:>8.4f} {r['z_m']:>8.4f} {v:>8.4f} {tilt:>9.4f} {r['yaw_rad']:>8.4f} "
            f"{e['valid_fraction']:>6.0%}"
        )
    return lines


#: The fault table of docs/sim-results.md ("Faults: the bounds each must respect"), one row per report
#: (``fault_table_row``): what bench/scenarios.py prints.
FAULT_TABLE_HEADER = (
    "| scenario | result | time without control (s) | excursion (m) / turn (rad) while uncontrolled | restarts | "
    "max yaw / altitude error (rad / m) | kill to motors off (s) |\n|---|---|---|---|---|---|---|"
)


def fault_table_row(report: Mapping[str, Any]) -> str:
    """One scenario's row of ``FAULT_TABLE_HEADER``, from its report's ``fault_metrics`` (sim/verdicts.py
    ``metrics``); the world is named after the scenario when it is not the default profile's."""
    from sim.profiles import DEFAULT_PROFILE

    m = report["fault_metrics"]

    def num(key: str, digits: int) -> str:
        v = m.get(key)
        return "—" if v is None or not math.isfinite(float(v)) else f"{float(v):.{digits}f}"

    profile = (report.get("profile") or {}).get("name")
    world = f" ({profile})" if profile and profile != DEFAULT_PROFILE else ""
    restarts = m.get("restarts")
    return (
        f"| `{report['scenario']}`{world} | {'PASSED' if report['passed'] else 'FAILED'} | "
        f"{num('uncontrolled_s', 2)} | {num('uncontrolled_excursion_m', 4)} / "
        f"{num('uncontrolled_yaw_excursion_rad', 4)} | {'—' if restarts is None else int(restarts)} | "
        f"{num('max_yaw_error_rad', 4)} / {num('max_altitude_error_m', 4)} | {num('kill_to_motors_off_s', 2)} |"
    )


def build_report(
    rec: SimRecord, scenario: Scenario, *, sim_time_s: float, no_ff: SimRecord | None, versions: dict[str, str]
) -> dict[str, Any]:
    trans = transitions(rec)
    rmse = rmse_by_state(rec)
    alt, yaw = max_errors(rec)
    if no_ff is not None:
        alt_noff, _ = max_errors(no_ff)
        alt["forward_transition_no_feedforward"] = alt_noff["forward_transition"]
        alt["backward_transition_no_feedforward"] = alt_noff["backward_transition"]
    fc2_transitions = px4_transitions(rec)
    exps = expectations(rec, scenario, trans, rmse, fc2_transitions)
    return {
        "scenario": scenario.name,
        "seed": rec.seed,
        "command_delay_ticks": rec.command_delay_ticks,
        "passed": all(e.passed for e in exps),
        "expectations": [{"name": e.name, "passed": e.passed, "detail": e.detail} for e in exps],
        "states": [
            {"state": s.name, "t_enter_s": round(a, 3), "t_exit_s": round(b, 3)} for s, a, b in rec.state_sequence()
        ],
        "transitions": trans,
        "rmse": rmse,
        "rmse_by_phase": rmse_by_phase(rec),
        "paper_rmse": {"phases": list(PAPER_PHASES), **paper_rmse(rec, PAPER_PHASES)},
        "compared_rmse": {"phases": list(COMPARED_PHASES), **paper_rmse(rec, COMPARED_PHASES)},
        "hover_rmse": hover_rmse(rec),
        "max_altitude_error_m": alt,
        "max_yaw_error_rad": yaw,
        "fc2_vtol_transitions": fc2_transitions,
        "estimator_error": estimator_error(rec),
        "estimator_error_by_phase": estimator_error_by_phase(rec),
        "faults": rec.faults,
        "fault_metrics": metrics(rec),
        "sim_time_s": round(sim_time_s, 3),
        "wall_time_s": round(rec.wall_time_s, 3),
        "daemon_restarts": rec.daemon_restarts,
        "versions": versions,
        "provenance": provenance(rec.config_hash or None),
        "profile": rec.profile,
        "supervisor": rec.supervisor,
        "mocap_link": rec.mocap_link,
        "outage": {
            "mode": rec.outage,
            "restart_budget_s": rec.restart_budget,
            "realtime_paced_s": round(rec.realtime_paced_s, 3),
        },
    }


def format_table(report: dict[str, Any]) -> str:
    """The end-of-run table: measured against the paper."""
    lines = [
        f"scenario {report['scenario']}  seed {report['seed']}  profile {report.get('profile', {}).get('name', '?')}  "
        f"sim {report['sim_time_s']:.1f} s in {report['wall_time_s']:.1f} s wall "
        f"({report['sim_time_s'] / max(report['wall_time_s'], 1e-9):.1f}x real time)  "
        f"command delay {report.get('command_delay_ticks', 1)} tick",
        "",
    ]
    tr = report["transitions"]

    def fmt(v: object, unit: str = "") -> str:
        return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}{unit}"

    vtol = report["compared_rmse"]
    both = report["paper_rmse"]
    lines.append(f"{'figure':34s} {'measured':>10s} {'paper':>8s} {'(a)+(b)':>9s}")
    lines.append(f"{'forward transition (s)':34s} {fmt(tr['forward_s']):>10s} {PAPER_FORWARD_S:>8.1f}")
    lines.append(f"{'backward transition (s)':34s} {fmt(tr['backward_s']):>10s} {PAPER_BACKWARD_S:>8.1f}")
    for k, paper in PAPER_RMSE.items():
        lines.append(f"{'VTOL hover RMSE ' + k:34s} {fmt(vtol.get(k)):>10s} {paper:>8.3f} {fmt(both.get(k)):>9s}")
    lines.append(
        "  (the mocap pose against the pilot's command; hover = the paper's phase (b), "
        f"{vtol.get('duration_s', 0.0):.1f} s; (a)+(b) = takeoff and VTOL together as the paper's text names them, "
        f"{both.get('duration_s', 0.0):.1f} s)"
    )
    lines.append("")
    keys = list(PAPER_RMSE)
    lines.append(f"{'RMSE per phase':24s} " + " ".join(f"{k:>9s}" for k in keys) + f" {'s':>6s}")
    for name, row in report.get("rmse_by_phase", {}).items():
        lines.append(
            f"{'  ' + _phase_label(name):24s} "
            + " ".join(f"{fmt(row.get(k)):>9s}" for k in keys)
            + f" {row.get('duration_s', 0.0):>6.1f}"
        )
    alt = report["max_altitude_error_m"]
    lines.append("")
    lines.append(f"{'max altitude error (m)':34s} {'with ff':>10s} {'no ff':>8s}")
    for phase in ("forward_transition", "backward_transition"):
        lines.append(f"{'  ' + phase:34s} {fmt(alt.get(phase)):>10s} {fmt(alt.get(phase + '_no_feedforward')):>8s}")
    fc2 = report.get("fc2_vtol_transitions") or []
    if fc2:
        lines.append("")
        lines.append(f"{'FC2 (PX4) VTOL transitions':34s} {'drift m':>10s} {'climb/sink m/s':>16s} {'s':>6s}")
        for tr in fc2:
            rates = f"{tr['max_climb_m_s']:.2f}/{tr['max_sink_m_s']:.2f}"
            lines.append(
                f"{'  ' + tr['kind'] + ' at ' + format(tr['t_start_s'], '.1f') + ' s':34s} "
                f"{tr['max_altitude_drift_m']:>10.3f} {rates:>16s} {tr['duration_s']:>6.1f}"
            )
    if report.get("estimator_error_by_phase"):
        lines.extend(format_estimator_error(report["estimator_error_by_phase"], per="phase"))
    if report.get("estimator_error"):
        lines.extend(format_estimator_error(report["estimator_error"]))
    lines.append("")
    for e in report["expectations"]:
        lines.append(f"  [{'ok' if e['passed'] else 'FAIL'}] {e['name']}: {e['detail']}")
    lines.append("")
    lines.append("PASSED" if report["passed"] else "FAILED")
    return "\n".join(lines)
