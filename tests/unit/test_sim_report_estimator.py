"""The report's estimator section (sim/report.py ``estimator_error``, ``estimator_error_by_phase``): FC2's
estimate against the truth, per state, per phase (a)-(f) of the paper's error figure, or per given span, on
made-up records."""

from __future__ import annotations

import math

import pytest

from sim.record import COLUMNS, SimRecord
from sim.report import (
    PHASES,
    build_report,
    estimator_error,
    estimator_error_by_phase,
    format_estimator_error,
    format_table,
    phase_of_ticks,
    rmse_by_phase,
)
from sim.scenarios import SCENARIOS
from spero_onboard.core.states import FlightState
from tests.unit.test_paper_error import _record as _paper_flight

pytestmark = pytest.mark.unit
DT = 0.01


def _record(n: int, **per_row: float) -> SimRecord:
    rec = SimRecord(scenario="made-up", seed=0)
    for k in range(n):
        row = dict.fromkeys(COLUMNS, 0.0)
        row.update(t_s=k * DT, state=3.0 if k >= n // 2 else 1.0, landed=0.0 if k >= n // 2 else 1.0, est_xy_valid=1.0)
        row.update(per_row)
        rec.rows.append(tuple(row[c] for c in COLUMNS))
    return rec


def test_errors_per_state_and_airborne() -> None:
    rec = _record(200, x_m=1.0, est_x_m=1.03, vz_m_s=0.5, est_vz_m_s=0.4, yaw_rad=math.pi - 0.01, est_yaw_rad=-math.pi)
    est = estimator_error(rec)
    assert set(est) == {"ARMED", "VTOL", "airborne"}
    for phase in est.values():
        assert phase["rmse"]["x_m"] == pytest.approx(0.03)
        assert phase["max_abs"]["vz_m_s"] == pytest.approx(0.1)
        assert phase["rmse"]["yaw_rad"] == pytest.approx(0.01)  # wrapped across +-pi
        assert phase["rmse"]["y_m"] == 0.0
        assert phase["valid_fraction"] == 1.0
    assert est["airborne"]["duration_s"] == pytest.approx(1.0)
    lines = format_estimator_error(est)
    assert any(line.strip().startswith("VTOL") and "0.0300" in line for line in lines)


def test_rows_before_the_first_valid_estimate_are_left_out_and_phases_can_be_given() -> None:
    rec = _record(100, x_m=0.0, est_x_m=0.2)
    rows = [list(r) for r in rec.rows]
    i_valid, i_x = COLUMNS.index("est_xy_valid"), COLUMNS.index("est_x_m")
    for r in rows[:10]:
        r[i_valid] = 0.0
        r[i_x] = 5.0  # no estimate yet: must not count
    rec.rows = [tuple(r) for r in rows]
    est = estimator_error(rec, phases={"(b) VTOL": list(range(100))})
    assert list(est) == ["(b) VTOL"]
    assert est["(b) VTOL"]["max_abs"]["x_m"] == pytest.approx(0.2)
    assert est["(b) VTOL"]["duration_s"] == pytest.approx(0.9)


def _phased_record() -> SimRecord:
    """tests/unit/test_paper_error.py's flight (lift-off, hover, forward and back, landing), FC2's estimate of x
    1 cm off the truth, 5 cm in FORWARD_FLIGHT: the per-phase table must put the 5 cm in (d) and only there."""
    rec = _paper_flight()
    i_state, i_x, i_valid = COLUMNS.index("state"), COLUMNS.index("est_x_m"), COLUMNS.index("est_xy_valid")
    rows = []
    for r in rec.rows:
        row = list(r)
        row[i_valid] = 1.0
        row[i_x] = r[COLUMNS.index("x_m")] + (0.05 if r[i_state] == float(FlightState.FORWARD_FLIGHT) else 0.01)
        rows.append(tuple(row))
    rec.rows = rows
    return rec


def test_errors_per_phase_of_the_paper_figure_in_the_report_and_its_table() -> None:
    rec = _phased_record()
    est = estimator_error_by_phase(rec)
    assert list(est) == list(PHASES)  # each phase flown, in the error table's order and keys
    assert list(est) == list(rmse_by_phase(rec))
    for name, e in est.items():
        assert e["rmse"]["x_m"] == pytest.approx(0.05 if name == "d_forward_flight" else 0.01), name
    ticks = phase_of_ticks(rec)
    assert est["b_vtol"]["duration_s"] == pytest.approx(ticks.count("b_vtol") * 0.1)
    report = build_report(rec, SCENARIOS["hover"](), sim_time_s=25.0, no_ff=None, versions={})
    assert report["estimator_error_by_phase"] == est
    assert "VTOL" in report["estimator_error"]  # the per-state table stays
    table = format_table(report).splitlines()
    section = table[table.index("estimator error (FC2's estimate - truth) per phase, RMSE") :]
    assert section[2].split()[:4] == ["(a)", "takeoff", "0.0100", "0.0000"]
    assert next(line for line in section if "(d) forward flight" in line).split()[3] == "0.0500"
    assert "estimator error (FC2's estimate - truth) per state, RMSE" in table
