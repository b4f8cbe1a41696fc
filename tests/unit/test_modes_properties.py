"""Property tests (hypothesis) over random input sequences through the whole FlightModeCore:
kill reaches KILL on the same tick from every state; the rotor is never driven to spin up outside
ROTOR_SPIN_UP, VTOL, DECELERATION_PREPARATION and ROTOR_ACCELERATION; no actuator value leaves [-1, 1]
(NaN only on the servos, where it means hold); every transition follows the paper's order; and while
the inputs stay the same no pair of states ping-pongs (A -> B -> A -> B) and no attempt is made twice
(an attempt: leaving a state the machine can rest in, or VTOL_INITIATION -> FORWARD_FLIGHT_INITIATION),
i.e. no abort/return pair oscillates and no abort is retried silently.

Derandomized (a fixed sequence of examples derived from the test, no example database) so CI is
reproducible; the strategies put extra weight on the boundary values where bugs were found (the homing
speed, hover, zero) and hold some inputs long enough for every state's timeout. Before a change to the
machine or the controllers, also run it randomized with many more examples:
``SPERO_HYPOTHESIS_EXAMPLES=20000 SPERO_HYPOTHESIS_RANDOM=1 pytest tests/unit/test_modes_properties.py``."""

from __future__ import annotations

import math
import os

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.core.messages import ModeInputs
from spero_onboard.core.params import PAPER
from spero_onboard.core.states import Command, FlightState
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.core import FlightModeCore
from spero_onboard.modes.machine import ALLOWED_SUCCESSORS

pytestmark = pytest.mark.unit

S = FlightState
SPIN_UP_ALLOWED = {S.ROTOR_SPIN_UP, S.VTOL, S.DECELERATION_PREPARATION, S.ROTOR_ACCELERATION}
KEPT_STOPPED = {S.FORWARD_FLIGHT_INITIATION, S.FORWARD_FLIGHT, S.VTOL_INITIATION}
CTRL = ControlConfig()

_H = CTRL.homing_speed_rad_s
# the boundaries: at / just below / above the homing speed (LOCK's PD once drove the rotor up there), hover
maybe_speed = st.one_of(
    st.none(),
    st.floats(-20.0, 120.0),
    st.sampled_from([0.0, _H, -_H, _H - 1e-6, -_H + 1e-6, _H + 1.0, -_H - 1.0, 79.0, 80.0, 81.0]),
)
inputs_st = st.builds(
    ModeInputs,
    kill=st.integers(0, 5).map(lambda n: n == 0),  # kill in about one segment of six
    arm=st.booleans(),
    command=st.sampled_from(list(Command)),
    yaw_rate_stick_rad_s=st.floats(-3.0, 3.0),
    forward_thrust_stick=st.floats(-1.0, 2.0),
    rotor_speed_rad_s=maybe_speed,
    cb_speed_left_rad_s=st.one_of(st.none(), st.sampled_from([0.0, 5.0, 800.0])),
    cb_speed_right_rad_s=st.one_of(st.none(), st.sampled_from([0.0, 5.0, 800.0])),
    rotor_angle_rad=st.one_of(st.none(), st.floats(-4.0, 4.0), st.sampled_from([0.0, math.pi, -math.pi, 4.0])),
    wing_flip_deg=st.one_of(st.none(), st.sampled_from([0.0, 90.0, 190.0])),
    yaw_rad=st.one_of(st.none(), st.floats(-4.0, 4.0)),
    yaw_rate_rad_s=st.one_of(st.none(), st.floats(-5.0, 5.0)),
    height_m=st.one_of(st.none(), st.floats(0.0, 5.0)),
    horizontal_speed_m_s=st.one_of(st.none(), st.floats(0.0, 30.0)),
    landed=st.booleans(),
    mocap_healthy=st.booleans(),
    fc1_link_up=st.booleans(),
    fc2_link_up=st.booleans(),
    rc_ok=st.booleans(),
    preflight_ok=st.booleans(),
    fc1_armed=st.booleans(),
    fc2_armed=st.booleans(),
    inside_geofence=st.booleans(),
)
# ticks an input is held: mostly short; about one in ten beyond DECELERATION_PREPARATION's 3 s timeout
ticks_st = st.integers(0, 9).flatmap(lambda n: st.just(350) if n == 0 else st.integers(1, 60))
# a sequence of (inputs, ticks held): held inputs let guards settle and states progress
sequence_st = st.lists(st.tuples(inputs_st, ticks_st), min_size=1, max_size=12)

EXAMPLES = int(os.environ.get("SPERO_HYPOTHESIS_EXAMPLES", "300"))
OSC_EXAMPLES = max(1, EXAMPLES // 4)
RANDOM = os.environ.get("SPERO_HYPOTHESIS_RANDOM", "") == "1"
PROFILE = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=not RANDOM,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
# the case hypothesis found (FORWARD_FLIGHT_INITIATION, rotor at exactly the homing speed, the lock half
# a turn ahead: the LOCK hold drove the rotor up), kept as an explicit example
_FOUND_LOCK = [(ModeInputs(rotor_speed_rad_s=_H, rotor_angle_rad=4.0), 1)]


# states the machine can rest in: leaving one of them is an attempt (the transitional states only finish
# or abort); VTOL_INITIATION -> FORWARD_FLIGHT_INITIATION reverses a back transition: an attempt too
RESTING = {S.DISARMED, S.ARMED, S.VTOL, S.FORWARD_FLIGHT, S.KILL}


def _is_attempt(step: tuple[FlightState, FlightState]) -> bool:
    return step[0] in RESTING or step == (S.VTOL_INITIATION, S.FORWARD_FLIGHT_INITIATION)


def _check_not_taken(
    taken: list[tuple[FlightState, FlightState]], step: tuple[FlightState, FlightState], inputs: ModeInputs
) -> None:
    """``taken``: the transitions since the inputs last changed. No ping-pong, no attempt made twice."""
    path = " -> ".join(f"{a.name}>{b.name}" for a, b in taken)
    a, b = step
    assert taken[-2:] != [(a, b), (b, a)], f"{a.name} <-> {b.name} ping-pong after [{path}], inputs {inputs}"
    assert not (_is_attempt(step) and step in taken), f"{a.name} -> {b.name} tried again after [{path}], {inputs}"
    taken.append(step)


def _check_actuators(out_state: FlightState, values: tuple[float, ...]) -> None:
    for idx, v in enumerate(values):
        if math.isnan(v):
            assert idx >= 3, f"set {idx + 1} is NaN in {out_state.name}: only servos may hold"
        else:
            assert -1.0 <= v <= 1.0, f"set {idx + 1} = {v} in {out_state.name}"


@PROFILE
@given(initial=st.sampled_from(list(FlightState)), seq=sequence_st)
@example(initial=S.FORWARD_FLIGHT_INITIATION, seq=_FOUND_LOCK)
@example(initial=S.VTOL_INITIATION, seq=[(ModeInputs(rotor_speed_rad_s=-_H, rotor_angle_rad=-4.0), 1)])
def test_random_sequences_keep_every_invariant(initial: FlightState, seq: list[tuple[ModeInputs, int]]) -> None:
    core = FlightModeCore(ModesConfig(), CTRL, ActuatorConfig(), PAPER, initial=initial, now_s=0.0)
    prev = initial
    t = 0.0
    prev_target: float | None = None
    last_inputs: ModeInputs | None = None
    taken: list[tuple[FlightState, FlightState]] = []  # transitions since the inputs last changed
    for inputs, ticks in seq:
        if inputs != last_inputs:
            taken = []
        last_inputs = inputs
        for _ in range(ticks):
            t += 0.01
            out = core.step(inputs, t)
            # no oscillation: with the same inputs no ping-pong and no attempt twice (A -> B -> A is an abort
            # back to where it came from; A -> B -> A -> B is a flip, VTOL -> 4 -> 9 -> VTOL -> 4 a retry)
            if out.state != prev:
                _check_not_taken(taken, (prev, out.state), inputs)
            # kill: same tick, from every state
            if inputs.kill:
                assert out.state == S.KILL
                assert out.actuators.rotor_esc == 0.0
                assert out.actuators.cb_throttle_left == -1.0
                assert out.actuators.cb_throttle_right == -1.0
                assert out.force_disarm == (inputs.fc1_armed or inputs.fc2_armed)
            # the paper's order
            if out.state != prev:
                assert out.state in ALLOWED_SUCCESSORS[prev], f"{prev.name} -> {out.state.name}"
            _check_actuators(out.state, out.actuators.as_params())
            # the rotor is only driven up in the four spinning states
            w = inputs.rotor_speed_rad_s
            tau = out.actuators.rotor_esc * PAPER.rotor_torque_limit_n_m
            if out.state not in SPIN_UP_ALLOWED and w is not None:
                # homing to the lock angle (at low speed, in the states that home) may push a little
                may_home = out.state in KEPT_STOPPED or out.state == S.ROTOR_DECELERATION
                allow = CTRL.homing_max_n_m if may_home and abs(w) < CTRL.homing_speed_rad_s else 0.0
                drag = PAPER.rotor_drag_torque_n_m(w)
                if w > 0:
                    assert tau <= drag + allow + 1e-12, (out.state.name, w, tau)
                elif w < 0:
                    assert tau >= drag - allow - 1e-12, (out.state.name, w, tau)
                else:
                    assert abs(tau) <= allow + 1e-12, (out.state.name, w, tau)
            if out.state in KEPT_STOPPED:
                assert abs(tau) <= CTRL.homing_max_n_m + 1e-12  # stopped: only the lock-angle hold
            target = out.telemetry.get("rotor_speed_target_rad_s")
            if out.state == S.ARMED and prev == S.ARMED and target is not None and prev_target is not None:
                assert abs(target) <= abs(prev_target) + 1e-9  # ARMED only ramps down
            prev_target = target
            prev = out.state


def _mostly(p_true_in_10: int) -> st.SearchStrategy[bool]:
    return st.integers(0, 9).map(lambda n: n < p_true_in_10)


# near-nominal inputs (each health flag fails now and then) held long enough for every timeout (10 s):
# the sequences that reach the transitional states and their aborts
nominal_st = st.builds(
    ModeInputs,
    kill=st.just(False),
    arm=_mostly(9),
    command=st.sampled_from([Command.VTOL, Command.FORWARD_FLIGHT, Command.FORWARD_FLIGHT, Command.NULL]),
    rotor_speed_rad_s=st.sampled_from([None, 0.0, 40.0, 80.0]),
    cb_speed_left_rad_s=st.sampled_from([0.0, 500.0]),
    cb_speed_right_rad_s=st.sampled_from([0.0, 500.0]),
    rotor_angle_rad=st.sampled_from([None, 0.0, 1.0]),
    wing_flip_deg=st.sampled_from([None, 0.0, 90.0, 190.0]),
    yaw_rad=st.just(0.0),
    yaw_rate_rad_s=st.just(0.0),
    height_m=st.sampled_from([1.5, 1.5, 0.5]),
    horizontal_speed_m_s=st.sampled_from([None, 1.0, 15.0]),
    landed=_mostly(3),
    mocap_healthy=_mostly(8),
    fc1_link_up=_mostly(9),
    fc2_link_up=_mostly(9),
    rc_ok=_mostly(9),
    preflight_ok=_mostly(9),
    inside_geofence=_mostly(9),
)
long_ticks_st = st.one_of(st.integers(1, 60), st.integers(1, 60), st.just(1100))


@settings(PROFILE, max_examples=OSC_EXAMPLES)
@given(
    initial=st.sampled_from(list(FlightState)),
    seq=st.lists(st.tuples(nominal_st, long_ticks_st), min_size=1, max_size=5),
)
def test_no_attempt_repeats_while_the_inputs_stay_the_same(
    initial: FlightState, seq: list[tuple[ModeInputs, int]]
) -> None:
    """With the inputs unchanged an abort is never followed by the same attempt again, neither tick by
    tick (the VTOL_INITIATION / FORWARD_FLIGHT_INITIATION flip with mocap lost) nor after a timeout
    (VTOL -> DECELERATION_PREPARATION -> ... -> VTOL -> DECELERATION_PREPARATION, a silent retry); the way
    back after an abort (ROTOR_ACCELERATION -> VTOL again) is fine."""
    core = FlightModeCore(ModesConfig(), CTRL, ActuatorConfig(), PAPER, initial=initial, now_s=0.0)
    t = 0.0
    state = initial
    for inputs, ticks in seq:
        taken: list[tuple[FlightState, FlightState]] = []
        for _ in range(ticks):
            t += 0.01
            out = core.step(inputs, t)
            if out.state != state:
                _check_not_taken(taken, (state, out.state), inputs)
                state = out.state
