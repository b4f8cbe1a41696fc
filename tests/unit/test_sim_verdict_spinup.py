"""``fault_to_rotor_spinup_s`` (sim/verdicts.py): from the fault to the main rotor's true speed rising
``SPINUP_RISE_RAD_S`` above its lowest since the fault, on small records whose rotor speed is known."""

from __future__ import annotations

import math

import pytest

from sim.record import COLUMNS, SimRecord
from sim.verdicts import SPINUP_RISE_RAD_S, fault_to_rotor_spinup, metrics

pytestmark = pytest.mark.unit
DT = 0.01


def _record(speeds: list[float], fault_t_s: float | None = 1.0) -> SimRecord:
    rec = SimRecord(scenario="fc2-link-loss", seed=1)
    i_t, i_w = COLUMNS.index("t_s"), COLUMNS.index("rotor_speed_rad_s")
    for k, w in enumerate(speeds):
        row = [0.0] * len(COLUMNS)
        row[i_t], row[i_w] = k * DT, w
        rec.rows.append(tuple(row))
    if fault_t_s is not None:
        rec.faults.append({"name": "fc2-link-loss", "t_s": fault_t_s})
    return rec


def _ramp(a: float, b: float, n: int) -> list[float]:
    return [a + (b - a) * k / (n - 1) for k in range(n)]


def test_the_abort_is_seen_where_the_rotor_rises_past_its_lowest() -> None:
    # 80 rad/s until 1 s, braked to 20 rad/s at 1.49 s, held to 1.59 s, then driven up at 100 rad/s^2
    speeds = [80.0] * 100 + _ramp(80.0, 20.0, 51)[1:] + [20.0] * 10 + [20.0 + 100.0 * k * DT for k in range(1, 80)]
    rec = _record(speeds)
    # 10 rad/s above the lowest (20) at 1.59 s + 0.10 s
    assert fault_to_rotor_spinup(rec, 1.0, 100) == pytest.approx(0.69, abs=1e-9)
    assert metrics(rec)["fault_to_rotor_spinup_s"] == pytest.approx(0.69, abs=1e-9)


def test_a_rotor_stopped_blind_never_counts_as_driven_up() -> None:
    # braked to rest and left there with a ripple and a creep of a few rad/s: never an abort
    stop = _ramp(80.0, 0.0, 200)
    rest = [3.0 * math.sin(k * 0.7) + (2.0 if 300 <= k < 320 else 0.0) for k in range(600)]
    assert max(rest) - min(rest) < SPINUP_RISE_RAD_S
    rec = _record([80.0] * 100 + stop + rest)
    assert math.isnan(metrics(rec)["fault_to_rotor_spinup_s"])


def test_only_what_follows_the_fault_counts() -> None:
    # a spin-up before the fault (takeoff) is not the abort; the lowest is taken from the fault on
    speeds = _ramp(0.0, 80.0, 100) + _ramp(80.0, 40.0, 100) + _ramp(40.0, 60.0, 21)
    rec = _record(speeds, fault_t_s=1.0)
    # lowest 40 at 1.99 s (and 2.00 s), 50 reached at 2.10 s
    assert metrics(rec)["fault_to_rotor_spinup_s"] == pytest.approx(1.1, abs=1e-9)
    assert math.isnan(metrics(_record(_ramp(0.0, 80.0, 100) + [80.0] * 50, fault_t_s=1.0))["fault_to_rotor_spinup_s"])
