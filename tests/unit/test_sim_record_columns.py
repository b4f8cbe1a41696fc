"""sim/record.py ``SimRecord.column``: each column taken from the rows once, and never a stale or shared one."""

from __future__ import annotations

import copy
import dataclasses

from sim.record import COLUMNS, SimRecord


def _row(t: float) -> tuple[float, ...]:
    return tuple(t * 10 + i for i in range(len(COLUMNS)))


def test_columns_follow_the_rows() -> None:
    rec = SimRecord(scenario="hover", seed=1)
    rec.rows = [_row(0.0), _row(1.0)]
    t = COLUMNS.index("t_s")
    assert rec.column("t_s") == [t, 10.0 + t]
    rec.rows.append(_row(2.0))  # the flight goes on: the column grows
    assert rec.column("t_s") == [t, 10.0 + t, 20.0 + t]
    rec.rows = [_row(5.0), _row(6.0), _row(7.0)]  # replaced by a list of the same length: taken again
    assert rec.column("t_s") == [50.0 + t, 60.0 + t, 70.0 + t]
    i = COLUMNS.index("state")
    assert rec.column("state") == [50.0 + i, 60.0 + i, 70.0 + i]


def test_a_caller_may_change_its_copy() -> None:
    rec = SimRecord(scenario="hover", seed=1)
    rec.rows = [_row(0.0), _row(1.0)]
    first = rec.column("x_m")
    first.append(99.0)
    first[0] = -1.0
    assert rec.column("x_m") == [r[COLUMNS.index("x_m")] for r in rec.rows]
    assert rec.column("x_m") is not rec.column("x_m")


def test_a_copy_keeps_its_own_columns() -> None:
    a = SimRecord(scenario="hover", seed=1)
    a.rows = [_row(0.0), _row(1.0), _row(2.0)]
    assert len(a.column("t_s")) == 3
    b = copy.copy(a)
    b.rows = [_row(5.0), _row(6.0), _row(7.0)]
    t = COLUMNS.index("t_s")
    assert b.column("t_s") == [50.0 + t, 60.0 + t, 70.0 + t]
    assert a.column("t_s") == [t, 10.0 + t, 20.0 + t]
    c = dataclasses.replace(a, rows=[_row(9.0)])
    assert c.column("t_s") == [90.0 + t]
    assert a.column("t_s") == [t, 10.0 + t, 20.0 + t]
