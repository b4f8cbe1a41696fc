"""Property tests (hypothesis) over random input sequences through the whole FlightModeCore:
kill reaches KILL on the same tick from every state; the rotor is never driven to spin up outside
ROTOR_SPIN_UP, VTOL, DECELERATION_PREPARATION and ROTOR_ACCELERATION; no actuator value leaves [-1, 1]
(NaN only on the servos, where it means hold); every transition follows the paper's order."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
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

maybe_speed = st.one_of(st.none(), st.floats(-20.0, 120.0))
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
    rotor_angle_rad=st.one_of(st.none(), st.floats(-4.0, 4.0)),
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
# a sequence of (inputs, ticks held): held inputs let guards settle and states progress
sequence_st = st.lists(st.tuples(inputs_st, st.integers(1, 60)), min_size=1, max_size=12)


def _check_actuators(out_state: FlightState, values: tuple[float, ...]) -> None:
    for idx, v in enumerate(values):
        if math.isnan(v):
            assert idx >= 3, f"set {idx + 1} is NaN in {out_state.name}: only servos may hold"
        else:
            assert -1.0 <= v <= 1.0, f"set {idx + 1} = {v} in {out_state.name}"


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(initial=st.sampled_from(list(FlightState)), seq=sequence_st)
def test_random_sequences_keep_every_invariant(initial: FlightState, seq: list[tuple[ModeInputs, int]]) -> None:
    core = FlightModeCore(ModesConfig(), CTRL, ActuatorConfig(), PAPER, initial=initial, now_s=0.0)
    prev = initial
    t = 0.0
    prev_target: float | None = None
    for inputs, ticks in seq:
        for _ in range(ticks):
            t += 0.01
            out = core.step(inputs, t)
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
