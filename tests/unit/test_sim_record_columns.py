"""sim/record.py ``SimRecord.column``: each column taken from the rows once, and never a stale or shared one."""

from __future__ import annotations

import copy
import dataclasses

from hypothesis import given, settings
from hypothesis import strategies as st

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


def _flight_rows(states: list[float]) -> list[tuple[float, ...]]:
    """Rows of a flight with the daemon's ``states``, landed at both ends, the climb stick pushed at the start."""
    i_state, i_landed, i_climb = (COLUMNS.index(c) for c in ("state", "landed", "climb_stick"))
    rows = []
    n = len(states)
    for k, state in enumerate(states):
        r = list(_row(k * 0.2))
        r[0] = k * 0.2  # 5 Hz: the phases' 3 s settling fits a short list
        r[i_state] = state
        r[i_landed] = 1.0 if k < 3 or k >= n - 3 else 0.0
        r[i_climb] = 0.5 if k < n // 4 else 0.0
        rows.append(tuple(r))
    return rows


def _fresh_sequence(rec: SimRecord) -> list[tuple[object, float, float]]:
    """``SimRecord.state_sequence`` as it was before ``derived`` (kept verbatim: the reference)."""
    import math

    from spero_onboard.core.states import FlightState

    out: list[tuple[object, float, float]] = []
    ts = [r[0] for r in rec.rows]
    for t, s in zip(ts, [r[COLUMNS.index("state")] for r in rec.rows], strict=True):
        if s < 0:
            continue
        state = FlightState(int(s))
        if not out or out[-1][0] != state:
            if out:
                out[-1] = (out[-1][0], out[-1][1], t)
            out.append((state, t, math.nan))
    if out:
        out[-1] = (out[-1][0], out[-1][1], ts[-1])
    return out


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([-1.0, 0.0, 1.0, 2.0, 2.4, 3.0, 4.0, 7.0]), min_size=8, max_size=60))
def test_the_kept_state_sequence_is_the_one_computed_afresh(states: list[float]) -> None:
    """2.0 and 2.4 are the same state (``int``): one entry, as before."""
    rec = SimRecord(scenario="hover", seed=1)
    rec.rows = _flight_rows(states)
    want = _fresh_sequence(rec)
    got = rec.state_sequence()
    assert repr(got) == repr(want)  # repr: the NaN of an open stretch compares unequal to itself
    got.append((None, 0.0, 0.0))  # type: ignore[arg-type]  # a caller's copy
    assert repr(rec.state_sequence()) == repr(want)
    rec.rows.append((*rec.rows[-1][:1], 0.0, *rec.rows[-1][2:]))  # one more tick in DISARMED: seen
    assert repr(rec.state_sequence()) == repr(_fresh_sequence(rec))


def test_derived_values_follow_the_rows_and_stay_per_record() -> None:
    calls: list[int] = []

    def count() -> int:
        calls.append(1)
        return len(rec.rows)

    rec = SimRecord(scenario="hover", seed=1)
    rec.rows = [_row(0.0), _row(1.0)]
    assert rec.derived("n", count) == 2
    assert rec.derived("n", count) == 2
    assert len(calls) == 1  # kept
    rec.rows.append(_row(2.0))
    assert rec.derived("n", count) == 3  # the rows grew: made again
    rec.rows = [_row(5.0), _row(6.0), _row(7.0)]
    assert rec.derived("n", count) == 3
    assert len(calls) == 3  # replaced by a list of the same length: made again
    other = copy.copy(rec)
    other.rows = [_row(1.0)]
    assert other.derived("n", lambda: len(other.rows)) == 1
    assert rec.derived("n", count) == 3
    assert rec.column("t_s") == [r[0] for r in rec.rows]  # a derived key never shadows a column


def test_the_report_phases_are_the_ones_cut_afresh() -> None:
    from sim.report import _phase_of_ticks, phase_of_ticks

    rec = SimRecord(scenario="hover", seed=1)
    rec.rows = _flight_rows([0.0] * 3 + [1.0] * 3 + [2.0] * 4 + [3.0] * 40 + [1.0] * 3 + [0.0] * 3)
    want = _phase_of_ticks(rec)
    assert "a_takeoff" in want
    assert "b_vtol" in want
    got = phase_of_ticks(rec)
    assert got == want
    got[10] = "x"  # a caller's copy
    assert phase_of_ticks(rec) == want
    rec.rows = rec.rows[:-10]  # cut: cut again
    assert phase_of_ticks(rec) == _phase_of_ticks(rec)
