"""The report's control checks (sim/report.py) on made-up records: the 0.5 m altitude bound everywhere the
vehicle holds an altitude setpoint, and PX4's own VTOL transitions (vertical speed held, not altitude)
checked by their drift and vertical speed instead."""

from __future__ import annotations

import pytest

from sim.record import COLUMNS, SimRecord
from sim.report import (
    ALTITUDE_CONTROL_BOUND_M,
    PX4_TRANSITION_DRIFT_BOUND_M,
    control_bounds,
    px4_transition_bounds,
    px4_transitions,
    px4_vertical_limits_m_s,
)

pytestmark = pytest.mark.unit
DT = 0.01
MC, TO_FW, FW, TO_MC = 3.0, 1.0, 4.0, 2.0


def _record(zs: list[float], sp_zs: list[float], vtol: list[float]) -> SimRecord:
    rec = SimRecord(scenario="made-up", seed=0)
    for k, (z, sp, v) in enumerate(zip(zs, sp_zs, vtol, strict=True)):
        row = dict.fromkeys(COLUMNS, 0.0)
        row.update(t_s=k * DT, state=2.0, z_m=z, sp_z_m=sp, vtol_state=v, landed=0.0)
        rec.rows.append(tuple(row[c] for c in COLUMNS))
    return rec


def _drifting_transition(drift_m: float, seconds: float, kind: float) -> SimRecord:
    """1 s of MC at 10 m, a transition that climbs ``drift_m`` at a constant rate, 1 s in the next mode."""
    n = round(seconds / DT)
    z = [-10.0] * 100 + [-10.0 - drift_m * (k + 1) / n for k in range(n)] + [-10.0 - drift_m] * 100
    sp = [-10.0] * 100 + [-10.0] * n + [-10.0 - drift_m] * 100  # PX4: the start altitude, then hold there
    vtol = [MC] * 100 + [kind] * n + [FW if kind == TO_FW else MC] * 100
    return _record(z, sp, vtol)


def test_a_transition_is_measured_drift_rates_and_duration() -> None:
    (tr,) = px4_transitions(_drifting_transition(1.8, 6.0, TO_FW))
    assert tr["kind"] == "TRANSITION_TO_FW"
    assert tr["t_start_s"] == pytest.approx(1.0)
    assert tr["duration_s"] == pytest.approx(6.0)
    assert tr["max_altitude_drift_m"] == pytest.approx(1.8)
    assert tr["max_climb_m_s"] == pytest.approx(0.3, rel=1e-6)
    assert tr["max_sink_m_s"] == 0.0


def test_transition_drift_is_left_to_its_own_check_not_the_half_metre_bound() -> None:
    rec = _drifting_transition(1.8, 6.0, TO_MC)
    assert control_bounds(rec).passed
    assert px4_transition_bounds(px4_transitions(rec)).passed
    # the same drift outside a transition is a loss of altitude control
    rec_mc = _drifting_transition(1.8, 6.0, MC)
    assert px4_transitions(rec_mc) == []
    assert not control_bounds(rec_mc).passed


def test_half_metre_bound_outside_transitions() -> None:
    just_under = ALTITUDE_CONTROL_BOUND_M - 0.01
    assert control_bounds(_record([-10.0 - just_under] * 10, [-10.0] * 10, [FW] * 10)).passed
    assert not control_bounds(_record([-10.0 - 2 * just_under] * 10, [-10.0] * 10, [FW] * 10)).passed


def test_transition_fails_on_drift_or_on_a_sink_faster_than_px4s_limit() -> None:
    over = PX4_TRANSITION_DRIFT_BOUND_M + 0.2
    # drift over the bound, slowly
    assert not px4_transition_bounds(px4_transitions(_drifting_transition(over, 10.0, TO_MC))).passed
    # little drift, but sinking faster than MPC_Z_VEL_MAX_DN
    _up, dn = px4_vertical_limits_m_s()
    fast_sink = _drifting_transition(-(dn * 1.5) * 1.0, 1.0, TO_MC)
    (tr,) = px4_transitions(fast_sink)
    assert tr["max_sink_m_s"] == pytest.approx(dn * 1.5, rel=1e-6)
    assert tr["max_altitude_drift_m"] < PX4_TRANSITION_DRIFT_BOUND_M
    assert not px4_transition_bounds([tr]).passed


def test_vertical_limits_come_from_fc2s_parameter_file() -> None:
    up, dn = px4_vertical_limits_m_s()
    assert (up, dn) == (3.0, 1.5)  # fc2.params: MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN (the paper's saturation)
