"""Abort / return pairs of SPEC section 4's second table: an abort is never followed by a silent retry.

Each pair that can lead back to the state just left (VTOL_INITIATION -> FORWARD_FLIGHT_INITIATION,
ROTOR_ACCELERATION -> VTOL -> DECELERATION_PREPARATION, ARMED -> ROTOR_SPIN_UP, FORWARD_FLIGHT ->
VTOL_INITIATION -> FORWARD_FLIGHT_INITIATION) is driven with the inputs that caused the abort held
constant: the machine must stay in the abort target, say why once, and go back only after the pilot moves
the mode switch out of the command and back (with the preconditions met).
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from spero_onboard.core.messages import ModeInputs
from spero_onboard.core.states import CbConfig, Command, FlightState
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.machine import ALLOWED_SUCCESSORS, GeometryStatus, ModeMemory, transition

pytestmark = pytest.mark.unit

S = FlightState
C = Command
CFG = ModesConfig()
DT = 0.01

HEALTHY = ModeInputs(
    arm=True,
    command=C.FORWARD_FLIGHT,
    rotor_speed_rad_s=0.0,
    cb_speed_left_rad_s=0.0,
    cb_speed_right_rad_s=0.0,
    rotor_angle_rad=0.0,
    wing_flip_deg=90.0,
    yaw_rad=0.0,
    yaw_rate_rad_s=0.0,
    height_m=1.5,
    horizontal_speed_m_s=1.0,
    landed=False,
    mocap_healthy=True,
    fc1_link_up=True,
    fc2_link_up=True,
    rc_ok=True,
    preflight_ok=True,
)
GEO_VTOL = GeometryStatus(tilt=CbConfig.Z_NEG_OPPOSITE, rail="forward")
GEO_NONE = GeometryStatus()


class Run:
    """Ticks the pure transition function at 100 Hz, keeping every state entered and every event text."""

    def __init__(self, state: FlightState, geometry: GeometryStatus = GEO_NONE) -> None:
        self.mem = ModeMemory(state=state, entered_s=0.0, geometry=geometry)
        self.t = 0.0
        self.states: list[FlightState] = [state]
        self.texts: list[str] = []

    def hold(self, inputs: ModeInputs, seconds: float) -> Run:
        for _ in range(round(seconds / DT)):
            self.t += DT
            tr = transition(self.mem, inputs, self.t, CFG)
            if tr.state != self.mem.state:
                assert tr.state in ALLOWED_SUCCESSORS[self.mem.state]
                self.states.append(tr.state)
            self.texts += [e.text for e in tr.events]
            self.mem = tr.memory
        return self

    @property
    def state(self) -> FlightState:
        return self.mem.state

    def said(self, *parts: str) -> int:
        """How many event texts contain every one of ``parts``."""
        return sum(all(p in t for p in parts) for t in self.texts)


def _i(**kw: object) -> ModeInputs:
    return replace(HEALTHY, **kw)  # type: ignore[arg-type]


def test_vtol_initiation_with_mocap_lost_refuses_forward_once_instead_of_flipping_every_tick() -> None:
    """The sim's mocap-dropout case: VTOL_INITIATION, mocap lost, the pilot still on FORWARD_FLIGHT."""
    run = Run(S.VTOL_INITIATION).hold(_i(mocap_healthy=False), 2.0)
    assert run.states == [S.VTOL_INITIATION], run.texts[:6]
    assert run.said("refused") == 1
    assert run.said("refused", "mocap lost") == 1
    assert len(run.texts) <= 2, run.texts  # the refusal and the state's own "staying on the quads" warning


@pytest.mark.parametrize(
    ("lost", "name"),
    [
        ({"fc1_link_up": False}, "FC1 link lost"),
        ({"rc_ok": False}, "RC lost"),
        ({"inside_geofence": False}, "geofence"),
    ],
)
def test_vtol_initiation_back_to_forward_needs_the_forward_preconditions(lost: dict[str, object], name: str) -> None:
    run = Run(S.VTOL_INITIATION).hold(_i(**lost), 1.0)
    assert run.states == [S.VTOL_INITIATION]
    assert run.said("refused", name) == 1
    # healthy again: the pilot's FORWARD_FLIGHT command (never released, nothing aborted) is taken up
    run.hold(_i(), 0.05)
    assert run.state == S.FORWARD_FLIGHT_INITIATION


def test_forward_initiation_timeout_is_not_retried_until_the_switch_moves() -> None:
    run = Run(S.FORWARD_FLIGHT_INITIATION).hold(_i(), 12.0)  # the wing never flips: timeout at 10 s
    assert run.states == [S.FORWARD_FLIGHT_INITIATION, S.VTOL_INITIATION]
    assert run.said("move the mode switch out of FORWARD_FLIGHT") == 1
    run.hold(_i(command=C.VTOL), 0.05).hold(_i(), 0.05)
    assert run.state == S.FORWARD_FLIGHT_INITIATION


def test_forward_flight_health_loss_goes_back_and_stays_back_when_health_returns() -> None:
    run = Run(S.FORWARD_FLIGHT, GeometryStatus(tilt=CbConfig.FORWARD, rail="aft"))
    run.hold(_i(wing_flip_deg=190.0, mocap_healthy=False), 0.5)
    assert run.state == S.VTOL_INITIATION
    run.hold(_i(wing_flip_deg=190.0), 2.0)  # mocap back, the pilot never moved the switch
    assert run.states == [S.FORWARD_FLIGHT, S.VTOL_INITIATION]
    assert run.said("move the mode switch out of FORWARD_FLIGHT") == 1
    run.hold(_i(wing_flip_deg=190.0, command=C.VTOL), 0.05).hold(_i(wing_flip_deg=190.0), 0.05)
    assert run.state == S.FORWARD_FLIGHT_INITIATION


def test_deceleration_preparation_timeout_back_in_vtol_does_not_start_again() -> None:
    """DECELERATION_PREPARATION times out (the tilt never arrives) -> ROTOR_ACCELERATION -> VTOL; the
    pilot still commands FORWARD_FLIGHT: VTOL must not start another forward transition by itself."""
    hover = _i(rotor_speed_rad_s=80.0, cb_speed_left_rad_s=500.0, cb_speed_right_rad_s=500.0)
    run = Run(S.DECELERATION_PREPARATION, GEO_VTOL).hold(hover, 8.0)
    assert run.states == [S.DECELERATION_PREPARATION, S.ROTOR_ACCELERATION, S.VTOL], run.texts
    assert run.said("move the mode switch out of FORWARD_FLIGHT") == 1
    run.hold(replace(hover, command=C.VTOL), 0.05).hold(hover, 0.05)
    assert run.state == S.DECELERATION_PREPARATION


def test_rotor_deceleration_link_loss_then_recovery_does_not_start_again() -> None:
    run = Run(S.ROTOR_DECELERATION, GEO_VTOL).hold(_i(rotor_speed_rad_s=40.0, fc2_link_up=False), 0.1)
    assert run.state == S.ROTOR_ACCELERATION
    run.hold(_i(rotor_speed_rad_s=80.0), 3.0)  # link back, rotor back at hover, switch never moved
    assert run.states == [S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, S.VTOL]
    assert run.said("forward transition refused") == 1


def test_spin_up_is_refused_while_a_link_is_lost_instead_of_aborting_every_tick() -> None:
    run = Run(S.ARMED, GEO_VTOL).hold(_i(command=C.VTOL, landed=True, mocap_healthy=False), 1.0)
    assert run.states == [S.ARMED], run.texts[:6]
    assert run.said("spin-up refused: mocap lost") == 1
    run.hold(_i(command=C.VTOL, landed=True), 0.05)  # healthy: the command (never aborted) is taken up
    assert run.state == S.ROTOR_SPIN_UP


def test_spin_up_timeout_is_not_retried_until_the_switch_moves() -> None:
    stuck = _i(command=C.VTOL, landed=True, rotor_speed_rad_s=0.0)
    run = Run(S.ROTOR_SPIN_UP, GEO_VTOL).hold(stuck, 10.0)  # the rotor never turns: no progress
    assert run.states == [S.ROTOR_SPIN_UP, S.ARMED], run.texts
    assert run.said("move the mode switch out of VTOL") == 1
    run.hold(_i(command=C.NULL, landed=True), 0.05).hold(stuck, 0.05)
    assert run.state == S.ROTOR_SPIN_UP
