"""The bounds a scenario's fault must respect, and the metrics they are judged on (issue 18, item 6).

A scenario states ``Bound``s (sim/scenarios.py); the report measures each metric from the flight's record and
checks it, so a defect can fail the verdict: a slower restart, a kill that does not act, a loop that lets the
vehicle wander. Every metric is measured from the fault's time on (the scenario's first fault; the whole flight
without one). Truth is used here (the report's side of the sim): "control" is physical, not what a sensor says.

Metrics:

- ``uncontrolled_s``: the longest airborne span without an actuator update reaching FC1 (``DO_SET_ACTUATOR``
  applied): the daemon's control of the rotor and counterbalances interrupted.
- ``uncontrolled_excursion_m`` / ``uncontrolled_yaw_excursion_rad``: how far the vehicle's position error
  (3-D) and yaw error against FC2's setpoint moved from what they were when that span began, during it (what
  the pilot commanded meanwhile, and FC2 flew on its own, is no excursion).
- ``restarts``: the daemon's restarts by the supervisor; ``supervisor_gave_up``: 1 when systemd gave up.
- ``max_altitude_error_m`` / ``max_yaw_error_rad`` / ``max_position_error_m``: the true pose against FC2's
  setpoint, airborne (position: horizontal).
- ``fault_excursion_m``: how far the vehicle's true position moved (3-D) from where it was at the fault, over the
  ``FAULT_EXCURSION_WINDOW_S`` after it (a fault in the measurement, not the vehicle, must not move it).
- ``kill_to_motors_off_s``: from the pilot's kill switch to every motor's thrust below 2 % of its maximum and
  the rotor motor's torque below 2 % of its limit (NaN: never).
- ``ends_safe``: 1 when the flight ends disarmed on the ground or with the daemon back in control (a state
  other than DISARMED or KILL, FC1's actuators updated in the last 0.5 s), else 0.
- ``fault_to_state_s``: from the fault to the first entry of the bound's ``state`` (NaN: never).
- ``fault_to_rotor_spinup_s``: from the fault to the first tick at which the main rotor's true speed is
  ``SPINUP_RISE_RAD_S`` above its lowest since the fault (NaN: never): a stop's abort acting on the rotor, seen on
  the rotor itself (the record's state is the daemon's heartbeat as FC2 hears it, which lags while FC2's link is
  down).
- ``hover_quad_yaw_n_m``: the quads' mean |yaw moment| over phase (b) (hover): in VTOL the counterbalances
  carry yaw (the paper: "yaw is controlled by the counterbalances"), the quads' small yaw moment is the assist;
  quads that carry the rotor's drag reaction themselves mean the daemon's yaw loop is not doing its work.
- ``hover_fc2_yaw_cmd_n_m`` / ``hover_cb_yaw_n_m``: over phase (b), the mean |yaw moment| FC2 commands from the
  quads (its throttles on nominal motors: the room's motor mismatch left out) and the counterbalances' mean
  |yaw torque|. Reported, not bounded: the paper's "minor adjustments" gives no figure; the `yaw-load`
  scenario (the paper's Fig. 4d load) is what separates a good daemon from one without yaw feedback
  (tests/sim/test_sim_broken_systems.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sim.record import SimRecord
from spero_onboard.core.params import PAPER
from spero_onboard.core.states import FlightState

MOTOR_OFF_FRACTION = 0.02
FAULT_EXCURSION_WINDOW_S = 5.0
BACK_IN_CONTROL_WINDOW_S = 0.5
#: a rise the rotor's speed makes only when it is driven up: stopped and latched under `room`, its speed stayed
#: within 0.27 rad/s of its lowest for 30 s (fc2-link-loss's deaf-daemon flight, seed 1, 2026-12-18)
SPINUP_RISE_RAD_S = 10.0


@dataclass(frozen=True, slots=True)
class Bound:
    metric: str
    limit: float
    why: str
    at_least: bool = False  # False: the metric must be <= limit; True: >= limit
    state: str = ""  # for fault_to_state_s: the state's name

    def holds(self, value: float) -> bool:
        if math.isnan(value):
            return False
        return value >= self.limit if self.at_least else value <= self.limit


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _fault_index(rec: SimRecord) -> tuple[float, int]:
    t = rec.column("t_s")
    t0 = min((float(f["t_s"]) for f in rec.faults), default=t[0] if t else 0.0)  # type: ignore[arg-type]
    start = next((i for i, ti in enumerate(t) if ti >= t0 - 1e-9), len(t))
    return t0, start


def uncontrolled(rec: SimRecord, start: int) -> dict[str, float]:
    """The longest airborne span without an FC1 actuator update, from tick ``start`` on, and the vehicle's
    excursion (3-D, m) and turn (rad) from where it was at the span's start."""
    t = rec.column("t_s")
    updates = rec.column("fc1_actuator_updates")
    landed = rec.column("landed")
    # errors against FC2's setpoint: what the pilot commands meanwhile (FC2 flies it on its own) is no excursion
    ex = [a - b for a, b in zip(rec.column("x_m"), rec.column("sp_x_m"), strict=True)]
    ey = [a - b for a, b in zip(rec.column("y_m"), rec.column("sp_y_m"), strict=True)]
    ez = [a - b for a, b in zip(rec.column("z_m"), rec.column("sp_z_m"), strict=True)]
    eyaw = [_wrap(a - b) for a, b in zip(rec.column("yaw_rad"), rec.column("sp_yaw_rad"), strict=True)]
    best = (0.0, start, start)  # (length, first tick, last tick)
    last_i = start
    for i in range(start, len(t)):
        if i > 0 and updates[i] != updates[i - 1]:
            last_i = i
        elif landed[i] < 0.5 and t[i] - t[last_i] > best[0]:
            best = (t[i] - t[last_i], last_i, i)
    length, a, b = best
    exc = turn = 0.0
    for i in range(a, b + 1):
        exc = max(exc, math.dist((ex[i], ey[i], ez[i]), (ex[a], ey[a], ez[a])))
        turn = max(turn, abs(_wrap(eyaw[i] - eyaw[a])))
    return {
        "uncontrolled_s": round(length, 3),
        "uncontrolled_from_s": round(t[a], 3) if t else 0.0,
        "uncontrolled_excursion_m": round(exc, 4),
        "uncontrolled_yaw_excursion_rad": round(turn, 4),
    }


def fault_excursion(rec: SimRecord, start: int, window_s: float = FAULT_EXCURSION_WINDOW_S) -> float:
    """The true position's largest distance (3-D, m) from where it was at tick ``start``, over ``window_s``."""
    t = rec.column("t_s")
    if start >= len(t):
        return math.nan
    x, y, z = rec.column("x_m"), rec.column("y_m"), rec.column("z_m")
    p0 = (x[start], y[start], z[start])
    end = t[start] + window_s
    return round(max(math.dist((x[i], y[i], z[i]), p0) for i in range(start, len(t)) if t[i] <= end), 4)


def kill_to_motors_off(rec: SimRecord, start: int) -> float:
    t = rec.column("t_s")
    kill = rec.column("kill_switch")
    k = next((i for i in range(start, len(t)) if kill[i] >= 0.5), None)
    if k is None:
        return math.nan
    quads = rec.column("quad_thrust_total_n")
    cbl, cbr = rec.column("cb_thrust_left_n"), rec.column("cb_thrust_right_n")
    rotor = rec.column("rotor_torque_n_m")
    q_off = MOTOR_OFF_FRACTION * 4.0 * PAPER.quad_max_thrust_n
    cb_off = MOTOR_OFF_FRACTION * PAPER.cb_max_thrust_n
    r_off = MOTOR_OFF_FRACTION * PAPER.rotor_torque_limit_n_m
    for i in range(k, len(t)):
        if quads[i] < q_off and cbl[i] < cb_off and cbr[i] < cb_off and abs(rotor[i]) < r_off:
            return round(t[i] - t[k], 3)
    return math.nan


def ends_safe(rec: SimRecord) -> float:
    if not rec.rows:
        return 0.0
    t = rec.column("t_s")
    state = rec.column("state")
    landed = rec.column("landed")
    updates = rec.column("fc1_actuator_updates")
    last = int(state[-1])
    if landed[-1] >= 0.5 and last in (int(FlightState.DISARMED), int(FlightState.KILL)):
        return 1.0
    window = [i for i in range(len(t)) if t[i] >= t[-1] - BACK_IN_CONTROL_WINDOW_S]
    recent_updates = bool(window) and updates[window[-1]] > updates[window[0]]
    in_control = last not in (-1, int(FlightState.DISARMED), int(FlightState.KILL))
    return 1.0 if in_control and recent_updates else 0.0


def metrics(rec: SimRecord) -> dict[str, Any]:
    """Every metric (see the module docstring), from the scenario's first fault on."""
    t0, start = _fault_index(rec)
    t = rec.column("t_s")
    landed = rec.column("landed")
    x, y, z = rec.column("x_m"), rec.column("y_m"), rec.column("z_m")
    sx, sy, sz = rec.column("sp_x_m"), rec.column("sp_y_m"), rec.column("sp_z_m")
    yaw, syaw = rec.column("yaw_rad"), rec.column("sp_yaw_rad")
    air = [i for i in range(start, len(t)) if landed[i] < 0.5]
    sup = rec.supervisor
    out: dict[str, Any] = {"from_s": round(t0, 3)}
    out.update(uncontrolled(rec, start))
    out["restarts"] = float(rec.daemon_restarts)
    out["supervisor_gave_up"] = 1.0 if sup.get("gave_up") else 0.0
    out["max_altitude_error_m"] = round(max((abs(z[i] - sz[i]) for i in air), default=0.0), 4)
    out["max_yaw_error_rad"] = round(max((abs(_wrap(yaw[i] - syaw[i])) for i in air), default=0.0), 4)
    out["max_position_error_m"] = round(max((math.hypot(x[i] - sx[i], y[i] - sy[i]) for i in air), default=0.0), 4)
    out["fault_excursion_m"] = fault_excursion(rec, start)
    out["kill_to_motors_off_s"] = kill_to_motors_off(rec, start)
    out["ends_safe"] = ends_safe(rec)
    out["fault_to_rotor_spinup_s"] = fault_to_rotor_spinup(rec, t0, start)
    out["hover_quad_yaw_n_m"] = hover_quad_yaw(rec)
    out["hover_fc2_yaw_cmd_n_m"] = hover_quad_yaw(rec, "quad_yaw_cmd_n_m")
    out["hover_cb_yaw_n_m"] = hover_quad_yaw(rec, "cb_yaw_torque_n_m")
    return out


def hover_quad_yaw(rec: SimRecord, column: str = "quad_yaw_torque_n_m") -> float:
    """The mean |``column``| over phase (b) (NaN without a hover)."""
    from sim.report import hover_indices

    idx = hover_indices(rec)
    qy = rec.column(column)
    return round(sum(abs(qy[i]) for i in idx) / len(idx), 5) if idx else math.nan


def fault_to_rotor_spinup(rec: SimRecord, t0: float, start: int) -> float:
    """From the fault (``t0``, first at tick ``start``) to the rotor's speed rising ``SPINUP_RISE_RAD_S`` above
    its lowest since then (NaN: never)."""
    t = rec.column("t_s")
    speed = rec.column("rotor_speed_rad_s")
    lowest = math.inf
    for i in range(start, len(t)):
        w = speed[i]
        if w < lowest:
            lowest = w
        elif w >= lowest + SPINUP_RISE_RAD_S:
            return round(t[i] - t0, 3)
    return math.nan


def fault_to_state(rec: SimRecord, state: str) -> float:
    t0, _start = _fault_index(rec)
    for s, a, _b in rec.state_sequence():
        if a >= t0 and s.name == state:
            return round(a - t0, 3)
    return math.nan


def judge(rec: SimRecord, bounds: tuple[Bound, ...]) -> list[tuple[Bound, float]]:
    """Each bound with the value it was judged on."""
    m = metrics(rec)
    out: list[tuple[Bound, float]] = []
    for b in bounds:
        value = fault_to_state(rec, b.state) if b.metric == "fault_to_state_s" else float(m[b.metric])
        out.append((b, value))
    return out
