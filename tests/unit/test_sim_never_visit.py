"""A scenario's ``never_visit`` (sim/scenarios.py, judged in sim/report.py ``expectations``): a fault that must abort
the forward transition fails its flight if the vehicle reaches FORWARD_FLIGHT, even when the pilot's backward
transition later visits every state of the abort."""

from __future__ import annotations

import pytest

from sim.record import COLUMNS, SimRecord
from sim.report import expectations
from sim.scenarios import SCENARIOS
from spero_onboard.core.states import FlightState as S

pytestmark = pytest.mark.unit

#: the aborting faults: each must say that forward flight is not reached
ABORTING = ("rotor-fails-to-stop", "latch-fails", "flip-not-done", "cb-tilt-stuck")
STOPS = ("mocap-dropout", "fc1-link-loss", "fc2-link-loss")


def _record(states: list[S]) -> SimRecord:
    rec = SimRecord(scenario="latch-fails", seed=1)
    i_t, i_s = COLUMNS.index("t_s"), COLUMNS.index("state")
    for k, s in enumerate(states):
        row = [0.0] * len(COLUMNS)
        row[i_t], row[i_s] = float(k), float(int(s))
        rec.rows.append(tuple(row))
    return rec


def _verdicts(name: str, states: list[S]) -> dict[str, bool]:
    return {e.name: e.passed for e in expectations(_record(states), SCENARIOS[name](), {}, {}, [])}


ABORTED = [
    S.DISARMED, S.ARMED, S.ROTOR_SPIN_UP, S.VTOL, S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION,
    S.FORWARD_FLIGHT_INITIATION, S.VTOL_INITIATION, S.ROTOR_ACCELERATION, S.VTOL, S.ARMED, S.DISARMED,
]  # fmt: skip
#: the whole paper flight: every state of the abort is visited too, in order, by the backward transition
FLOWN_ON = [*ABORTED[:7], S.FORWARD_FLIGHT, *ABORTED[7:]]


@pytest.mark.parametrize("name", ABORTING + STOPS)
def test_every_aborting_fault_forbids_forward_flight(name: str) -> None:
    assert S.FORWARD_FLIGHT in SCENARIOS[name]().never_visit


def test_forward_flight_fails_the_latch_fault_that_the_abort_states_alone_pass() -> None:
    aborted = _verdicts("latch-fails", ABORTED)
    flown_on = _verdicts("latch-fails", FLOWN_ON)
    assert aborted["never enters FORWARD_FLIGHT"]
    assert not flown_on["never enters FORWARD_FLIGHT"]
    # what could not tell them apart
    assert aborted["states visited in order"]
    assert flown_on["states visited in order"]


def test_scenarios_that_fly_forward_do_not_forbid_it() -> None:
    for name in ("mocap-jump", "cop-rail-stall", "fc1-reboot", "daemon-crash"):
        assert "never enters FORWARD_FLIGHT" not in _verdicts(name, FLOWN_ON)
