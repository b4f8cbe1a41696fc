"""The paper's phases (a)–(f) cut from a state sequence (spero_onboard/analysis/phases.py), one function for
the sim's report and for `spero-onboard plot` on the daemon's logs."""

from __future__ import annotations

import pytest

from spero_onboard.analysis.phases import flight_phases
from spero_onboard.core.states import FlightState

pytestmark = pytest.mark.unit
S = FlightState


def _flight(script: list[tuple[float, FlightState, bool, bool]], dt: float = 0.1) -> tuple[list[float], ...]:
    """(duration, state, landed, climbing) segments -> sampled at dt."""
    t: list[float] = []
    st: list[int] = []
    landed: list[bool] = []
    climb: list[bool] = []
    now = 0.0
    for dur, state, on_ground, climbing in script:
        for _ in range(round(dur / dt)):
            t.append(round(now, 6))
            st.append(int(state))
            landed.append(on_ground)
            climb.append(climbing)
            now += dt
    return t, st, landed, climb  # type: ignore[return-value]


PAPER = [
    (2.0, S.DISARMED, True, False),
    (2.0, S.ARMED, True, False),
    (2.0, S.ROTOR_SPIN_UP, True, False),
    (1.0, S.VTOL, True, True),  # throttle up on the ground
    (4.0, S.VTOL, False, True),  # climb
    (10.0, S.VTOL, False, False),  # hover
    (0.6, S.DECELERATION_PREPARATION, False, False),
    (2.9, S.ROTOR_DECELERATION, False, False),
    (1.3, S.FORWARD_FLIGHT_INITIATION, False, False),
    (20.0, S.FORWARD_FLIGHT, False, False),
    (1.3, S.VTOL_INITIATION, False, False),
    (2.1, S.ROTOR_ACCELERATION, False, False),
    (5.0, S.VTOL, False, False),
    (4.0, S.VTOL, False, True),  # descend
    (3.0, S.VTOL, True, False),
    (3.0, S.ARMED, True, False),
]


def test_the_papers_flight_has_the_six_phases_in_order() -> None:
    t, st, landed, climb = _flight(PAPER)
    ph = flight_phases(t, st, landed, climb)
    assert [p.label for p in ph] == ["a", "b", "c", "d", "e", "f"]
    a, b, c, d, e, f = ph
    assert a.t_start_s == pytest.approx(7.0)  # lift-off
    assert b.t_start_s == pytest.approx(10.9 + 3.0)  # the climb stick centred for 3 s (last climb 10.9 s)
    assert c.t_start_s == pytest.approx(21.0)
    assert (c.t_end_s, d.t_start_s) == (pytest.approx(25.7), pytest.approx(25.8))
    assert e.t_start_s == pytest.approx(45.8)
    assert f.t_start_s == pytest.approx(49.2)  # all of the VTOL after the backward transition
    assert f.t_end_s == pytest.approx(58.1)  # to the touchdown
    assert all(not landed[i] for p in ph for i in range(p.start, p.stop))
    assert ph[0].title == "(a) takeoff"


def test_a_hover_flight_lands_from_the_last_descent_input() -> None:
    script = [*PAPER[:6], (5.0, S.VTOL, False, False), (4.0, S.VTOL, False, True), (2.0, S.VTOL, True, False)]
    t, st, landed, climb = _flight(script)
    ph = flight_phases(t, st, landed, climb)
    assert [p.label for p in ph] == ["a", "b", "f"]
    assert ph[2].t_start_s == pytest.approx(26.0)  # the descent input, not the whole hover


def test_an_aborted_forward_transition_and_a_bounce() -> None:
    script = [
        *PAPER[:6],
        (0.6, S.DECELERATION_PREPARATION, False, False),
        (1.0, S.ROTOR_DECELERATION, False, False),
        (2.0, S.ROTOR_ACCELERATION, False, False),  # the abort target
        (5.0, S.VTOL, False, False),
        (2.0, S.VTOL, False, True),
        (0.2, S.VTOL, True, False),  # touch
        (0.3, S.VTOL, False, False),  # bounce
        (2.0, S.VTOL, True, False),
    ]
    t, st, landed, climb = _flight(script)
    ph = flight_phases(t, st, landed, climb)
    assert [p.label for p in ph] == ["a", "b", "c", "e", "f"]  # the bounce stays in (f)
    assert ph[-1].t_end_s == pytest.approx(32.0)  # the last airborne sample of the bounce


def test_nothing_known_nothing_airborne_no_phase() -> None:
    t, st, landed, climb = _flight([(3.0, S.DISARMED, True, False)])
    assert flight_phases(t, [-1] * len(t), landed, climb) == []
    assert flight_phases(t, st, landed, climb) == []
    with pytest.raises(ValueError, match="same length"):
        flight_phases(t, st[:-1], landed, climb)
