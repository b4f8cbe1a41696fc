"""The report's estimator section (sim/report.py ``estimator_error``): FC2's estimate against the truth, per
state or per given phase, on made-up records."""

from __future__ import annotations

import math

import pytest

from sim.record import COLUMNS, SimRecord
from sim.report import estimator_error, format_estimator_error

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
