"""Table-driven: one case per row of the paper's table (SPEC section 4, first table) and one per cell of
the state x command / timeout / loss table (second table), each run through the pure transition function
at 100 Hz until the state changes or the time is up."""

from __future__ import annotations

from dataclasses import replace

import pytest

from spero_onboard.core.messages import ModeInputs
from spero_onboard.core.states import CbConfig, Command, FlightState
from spero_onboard.modes.config import (
    ModesConfig,
    RotorAccelerationTiming,
    RotorDecelerationTiming,
    RotorSpinUpTiming,
)
from spero_onboard.modes.machine import (
    ALLOWED_SUCCESSORS,
    FLIP_TO_OPPOSITE,
    FLIP_TO_SAME,
    GeometryStatus,
    ModeMemory,
    transition,
)

pytestmark = pytest.mark.unit

S = FlightState
C = Command
CFG = ModesConfig()
DT = 0.01

HEALTHY = ModeInputs(
    arm=True,
    command=C.NULL,
    rotor_speed_rad_s=0.0,
    cb_speed_left_rad_s=0.0,
    cb_speed_right_rad_s=0.0,
    rotor_angle_rad=0.0,
    wing_flip_deg=0.0,
    yaw_rad=0.0,
    yaw_rate_rad_s=0.0,
    height_m=1.5,
    horizontal_speed_m_s=0.0,
    landed=False,
    mocap_healthy=True,
    fc1_link_up=True,
    fc2_link_up=True,
    rc_ok=True,
    preflight_ok=True,
    preflight_reason="",
)

GEO_VTOL = GeometryStatus(tilt=CbConfig.Z_NEG_OPPOSITE, rail="forward")
GEO_DECEL = GeometryStatus(tilt=CbConfig.Z_POS_OPPOSITE, rail="forward")
GEO_FF = GeometryStatus(tilt=CbConfig.FORWARD, rail="aft")
GEO_NONE = GeometryStatus()


def drive(
    state: FlightState,
    inputs: ModeInputs,
    seconds: float = 1.0,
    geometry: GeometryStatus = GEO_VTOL,
    cfg: ModesConfig = CFG,
) -> tuple[FlightState, list[str]]:
    """Tick until the state changes (returns the new state) or ``seconds`` pass; all event texts."""
    mem = ModeMemory(state=state, entered_s=0.0, geometry=geometry)
    texts: list[str] = []
    for k in range(round(seconds / DT) + 1):
        tr = transition(mem, inputs, k * DT, cfg)
        texts += [e.text for e in tr.events]
        mem = tr.memory
        if tr.state != state:
            assert tr.state in ALLOWED_SUCCESSORS[state]
            return tr.state, texts
    return mem.state, texts


def _i(**kw: object) -> ModeInputs:
    return replace(HEALTHY, **kw)  # type: ignore[arg-type]


# --- the paper's rows -----------------------------------------------------------------------------
# (id, from, inputs, geometry, expected next state, text expected among the events or "")
PAPER_ROWS = [
    ("DISARMED-arm+NULL->ARMED", S.DISARMED, _i(landed=True), GEO_NONE, S.ARMED, "DISARMED -> ARMED"),
    ("ARMED-not_arm+rotor_stopped->DISARMED", S.ARMED, _i(arm=False, landed=True), GEO_VTOL, S.DISARMED, ""),
    (
        "ARMED-arm+VTOL+landed+preflight->ROTOR_SPIN_UP",
        S.ARMED,
        _i(command=C.VTOL, landed=True),
        GEO_VTOL,
        S.ROTOR_SPIN_UP,
        "",
    ),
    (
        "ROTOR_SPIN_UP-at_hover->VTOL",
        S.ROTOR_SPIN_UP,
        _i(command=C.VTOL, landed=True, rotor_speed_rad_s=79.5),
        GEO_VTOL,
        S.VTOL,
        "",
    ),
    (
        "VTOL-FF+airborne+height+healthy->DECELERATION_PREPARATION",
        S.VTOL,
        _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0),
        GEO_VTOL,
        S.DECELERATION_PREPARATION,
        "",
    ),
    (
        "DECELERATION_PREPARATION-cbs_stopped+tilted_+z->ROTOR_DECELERATION",
        S.DECELERATION_PREPARATION,
        _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0),
        GEO_DECEL,
        S.ROTOR_DECELERATION,
        "",
    ),
    (
        "ROTOR_DECELERATION-stopped+homed->FORWARD_FLIGHT_INITIATION",
        S.ROTOR_DECELERATION,
        _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=0.0, rotor_angle_rad=0.01),
        GEO_DECEL,
        S.FORWARD_FLIGHT_INITIATION,
        FLIP_TO_SAME,
    ),
    (
        "FORWARD_FLIGHT_INITIATION-wing_same+cbs_forward+cop_aft->FORWARD_FLIGHT",
        S.FORWARD_FLIGHT_INITIATION,
        _i(command=C.FORWARD_FLIGHT, wing_flip_deg=189.0),
        GEO_FF,
        S.FORWARD_FLIGHT,
        "",
    ),
    (
        "FORWARD_FLIGHT-VTOL+slow->VTOL_INITIATION",
        S.FORWARD_FLIGHT,
        _i(command=C.VTOL, wing_flip_deg=190.0, horizontal_speed_m_s=8.0),
        GEO_FF,
        S.VTOL_INITIATION,
        FLIP_TO_OPPOSITE,
    ),
    (
        "VTOL_INITIATION-cop_forward+cbs_-z+stopped+wing_opposite->ROTOR_ACCELERATION",
        S.VTOL_INITIATION,
        _i(command=C.VTOL, wing_flip_deg=1.0),
        GEO_VTOL,
        S.ROTOR_ACCELERATION,
        "",
    ),
    (
        "ROTOR_ACCELERATION-at_hover->VTOL",
        S.ROTOR_ACCELERATION,
        _i(command=C.VTOL, rotor_speed_rad_s=80.5),
        GEO_VTOL,
        S.VTOL,
        "",
    ),
    (
        "KILL-released+arm_off+NULL->DISARMED",
        S.KILL,
        _i(arm=False, kill=False),
        GEO_NONE,
        S.DISARMED,
        "",
    ),
]

# Each row's condition, one part broken: the row must NOT fire.
PAPER_ROWS_BROKEN = [
    ("DISARMED-arm+VTOL", S.DISARMED, _i(command=C.VTOL, landed=True), GEO_NONE),
    ("DISARMED-preflight_failed", S.DISARMED, _i(landed=True, preflight_ok=False), GEO_NONE),
    ("ARMED-not_arm+rotor_spinning", S.ARMED, _i(arm=False, landed=True, rotor_speed_rad_s=30.0), GEO_VTOL),
    ("ARMED-VTOL+airborne", S.ARMED, _i(command=C.VTOL, landed=False), GEO_VTOL),
    ("ARMED-VTOL+preflight_failed", S.ARMED, _i(command=C.VTOL, landed=True, preflight_ok=False), GEO_VTOL),
    ("ROTOR_SPIN_UP-below_hover", S.ROTOR_SPIN_UP, _i(command=C.VTOL, landed=True, rotor_speed_rad_s=70.0), GEO_VTOL),
    ("VTOL-FF+low", S.VTOL, _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0, height_m=0.6), GEO_VTOL),
    ("VTOL-FF+landed", S.VTOL, _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0, landed=True), GEO_VTOL),
    ("VTOL-FF+geofence", S.VTOL, _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0, inside_geofence=False), GEO_VTOL),
    (
        "DECELERATION_PREPARATION-cbs_spinning",
        S.DECELERATION_PREPARATION,
        _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0, cb_speed_left_rad_s=300.0),
        GEO_DECEL,
    ),
    (
        "DECELERATION_PREPARATION-not_tilted",
        S.DECELERATION_PREPARATION,
        _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0),
        GEO_NONE,
    ),
    (
        "ROTOR_DECELERATION-not_homed",
        S.ROTOR_DECELERATION,
        _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=0.0, rotor_angle_rad=0.5),
        GEO_DECEL,
    ),
    (
        "FORWARD_FLIGHT_INITIATION-wing_not_latched",
        S.FORWARD_FLIGHT_INITIATION,
        _i(command=C.FORWARD_FLIGHT, wing_flip_deg=175.0),
        GEO_FF,
    ),
    (
        "FORWARD_FLIGHT_INITIATION-cop_not_aft",
        S.FORWARD_FLIGHT_INITIATION,
        _i(command=C.FORWARD_FLIGHT, wing_flip_deg=190.0),
        GeometryStatus(tilt=CbConfig.FORWARD, rail=None),
    ),
    ("FORWARD_FLIGHT-VTOL+fast", S.FORWARD_FLIGHT, _i(command=C.VTOL, horizontal_speed_m_s=12.0), GEO_FF),
    (
        "VTOL_INITIATION-wing_same",
        S.VTOL_INITIATION,
        _i(command=C.VTOL, wing_flip_deg=190.0),
        GEO_VTOL,
    ),
    (
        "VTOL_INITIATION-cbs_spinning",
        S.VTOL_INITIATION,
        _i(command=C.VTOL, wing_flip_deg=0.0, cb_speed_right_rad_s=300.0),
        GEO_VTOL,
    ),
    ("ROTOR_ACCELERATION-below_hover", S.ROTOR_ACCELERATION, _i(command=C.VTOL, rotor_speed_rad_s=60.0), GEO_VTOL),
    ("KILL-arm_still_on", S.KILL, _i(arm=True), GEO_NONE),
    ("KILL-command_not_NULL", S.KILL, _i(arm=False, command=C.VTOL), GEO_NONE),
]


@pytest.mark.parametrize(
    ("start", "inputs", "geometry", "expected", "text"),
    [pytest.param(*row[1:], id=row[0]) for row in PAPER_ROWS],
)
def test_paper_row(
    start: FlightState, inputs: ModeInputs, geometry: GeometryStatus, expected: FlightState, text: str
) -> None:
    got, texts = drive(start, inputs, geometry=geometry)
    assert got == expected, texts
    if text:
        assert any(text in t for t in texts), texts


@pytest.mark.parametrize(
    ("start", "inputs", "geometry"),
    [pytest.param(*row[1:], id=row[0]) for row in PAPER_ROWS_BROKEN],
)
def test_paper_row_does_not_fire_when_its_condition_fails(
    start: FlightState, inputs: ModeInputs, geometry: GeometryStatus
) -> None:
    got, texts = drive(start, inputs, seconds=0.8, geometry=geometry)
    assert got == start, texts


@pytest.mark.parametrize("start", list(FlightState), ids=[s.name for s in FlightState])
def test_paper_row_any_kill_same_tick(start: FlightState) -> None:
    mem = ModeMemory(state=start, entered_s=0.0, geometry=GEO_VTOL)
    tr = transition(mem, _i(kill=True, command=C.FORWARD_FLIGHT), 0.0, CFG)
    assert tr.state == S.KILL


def test_guards_need_the_settle_time_not_one_sample() -> None:
    """ROTOR_SPIN_UP -> VTOL: one sample at hover speed does not fire; 0.2 s of them do."""
    mem = ModeMemory(state=S.ROTOR_SPIN_UP, entered_s=0.0, geometry=GEO_VTOL)
    at = _i(command=C.VTOL, landed=True, rotor_speed_rad_s=80.0)
    below = replace(at, rotor_speed_rad_s=60.0)
    t = 1.0
    tr = transition(mem, at, t, CFG)
    assert tr.state == S.ROTOR_SPIN_UP
    tr = transition(tr.memory, below, t + 0.01, CFG)  # the guard breaks: its timer restarts
    for k in range(1, 20):
        tr = transition(tr.memory, at, t + 0.01 + k * 0.01, CFG)
        assert tr.state == S.ROTOR_SPIN_UP
    tr = transition(tr.memory, at, t + 0.01 + 0.21, CFG)
    assert tr.state == S.VTOL


# --- state x command / timeout / loss ----------------------------------------------------------
NO_PROGRESS = replace(
    CFG,
    rotor_deceleration=RotorDecelerationTiming(progress_window_s=0.0),
    rotor_spin_up=RotorSpinUpTiming(progress_window_s=0.0),
    rotor_acceleration=RotorAccelerationTiming(progress_window_s=0.0),
)

MOCAP_LOST = {"mocap_healthy": False}
LINK_LOST = {"fc2_link_up": False}

# per state: the inputs that keep it "in progress" (its own guard not yet met)
BASE: dict[FlightState, ModeInputs] = {
    S.DISARMED: _i(landed=True),
    S.ARMED: _i(landed=True),
    S.ROTOR_SPIN_UP: _i(landed=True, rotor_speed_rad_s=40.0),
    S.VTOL: _i(rotor_speed_rad_s=80.0),
    S.DECELERATION_PREPARATION: _i(rotor_speed_rad_s=80.0, cb_speed_left_rad_s=500.0, cb_speed_right_rad_s=500.0),
    S.ROTOR_DECELERATION: _i(rotor_speed_rad_s=40.0),
    S.FORWARD_FLIGHT_INITIATION: _i(wing_flip_deg=90.0),
    S.FORWARD_FLIGHT: _i(wing_flip_deg=190.0, horizontal_speed_m_s=15.0),
    S.VTOL_INITIATION: _i(wing_flip_deg=90.0),
    S.ROTOR_ACCELERATION: _i(rotor_speed_rad_s=40.0),
    S.KILL: _i(arm=True),
}
GEO: dict[FlightState, GeometryStatus] = {
    S.DECELERATION_PREPARATION: GEO_NONE,
    S.ROTOR_DECELERATION: GEO_DECEL,
    S.FORWARD_FLIGHT_INITIATION: GEO_NONE,
    S.FORWARD_FLIGHT: GEO_FF,
    S.VTOL_INITIATION: GEO_NONE,
}


def cell(  # noqa: PLR0917 - a table row reads best positionally
    cid: str,
    state: FlightState,
    expected: FlightState,
    text: str = "",
    seconds: float = 0.9,
    cfg: ModesConfig = CFG,
    **changes: object,
) -> object:
    inputs = replace(BASE[state], **changes)  # type: ignore[arg-type]
    return pytest.param(state, inputs, expected, text, seconds, cfg, id=f"{state.name}|{cid}")


CELLS = [
    # DISARMED (arm switch on for the command cells)
    cell("NULL", S.DISARMED, S.ARMED),
    cell("VTOL", S.DISARMED, S.DISARMED, "mode switch to NULL first", command=C.VTOL),
    cell("FORWARD_FLIGHT", S.DISARMED, S.DISARMED, "refused", command=C.FORWARD_FLIGHT),
    cell("loss", S.DISARMED, S.DISARMED, "", arm=False, mocap_healthy=False, fc1_link_up=False),
    # ARMED
    cell("NULL", S.ARMED, S.ARMED, ""),
    cell("VTOL", S.ARMED, S.ROTOR_SPIN_UP, command=C.VTOL),
    cell("FORWARD_FLIGHT", S.ARMED, S.ARMED, "VTOL first", command=C.FORWARD_FLIGHT),
    cell("loss", S.ARMED, S.ARMED, "", mocap_healthy=False),
    # ROTOR_SPIN_UP
    cell("NULL", S.ROTOR_SPIN_UP, S.ARMED, command=C.NULL),
    cell("VTOL", S.ROTOR_SPIN_UP, S.ROTOR_SPIN_UP, command=C.VTOL),
    cell("FORWARD_FLIGHT", S.ROTOR_SPIN_UP, S.ROTOR_SPIN_UP, "finish spin-up", command=C.FORWARD_FLIGHT),
    cell("timeout", S.ROTOR_SPIN_UP, S.ARMED, "timeout", 6.5, NO_PROGRESS, command=C.VTOL),
    cell("no_progress", S.ROTOR_SPIN_UP, S.ARMED, "no progress", 3.0, command=C.VTOL),
    cell("mocap_lost", S.ROTOR_SPIN_UP, S.ARMED, "mocap lost", command=C.VTOL, **MOCAP_LOST),
    cell("link_lost", S.ROTOR_SPIN_UP, S.ARMED, "FC2 link lost", command=C.VTOL, **LINK_LOST),
    # VTOL
    cell("NULL_landed", S.VTOL, S.ARMED, landed=True),
    cell("NULL_airborne", S.VTOL, S.VTOL, "land first"),
    cell("VTOL", S.VTOL, S.VTOL, command=C.VTOL),
    cell("FORWARD_FLIGHT", S.VTOL, S.DECELERATION_PREPARATION, command=C.FORWARD_FLIGHT),
    cell("FORWARD_FLIGHT_precondition_fails", S.VTOL, S.VTOL, "height below", command=C.FORWARD_FLIGHT, height_m=0.5),
    cell("timeout", S.VTOL, S.VTOL, "", 12.0, command=C.VTOL),
    cell("mocap_lost", S.VTOL, S.VTOL, "WARNING mocap lost", command=C.VTOL, **MOCAP_LOST),
    cell("mocap_lost_then_FF", S.VTOL, S.VTOL, "refused", command=C.FORWARD_FLIGHT, **MOCAP_LOST),
    cell("link_lost", S.VTOL, S.VTOL, "WARNING FC2 link lost", command=C.VTOL, **LINK_LOST),
    # DECELERATION_PREPARATION
    cell("NULL", S.DECELERATION_PREPARATION, S.ROTOR_ACCELERATION, "aborted"),
    cell("VTOL", S.DECELERATION_PREPARATION, S.ROTOR_ACCELERATION, "aborted", command=C.VTOL),
    cell("FORWARD_FLIGHT", S.DECELERATION_PREPARATION, S.DECELERATION_PREPARATION, command=C.FORWARD_FLIGHT),
    cell("timeout", S.DECELERATION_PREPARATION, S.ROTOR_ACCELERATION, "timeout", 3.5, command=C.FORWARD_FLIGHT),
    cell(
        "mocap_lost",
        S.DECELERATION_PREPARATION,
        S.ROTOR_ACCELERATION,
        "mocap lost",
        command=C.FORWARD_FLIGHT,
        **MOCAP_LOST,
    ),
    cell(
        "link_lost",
        S.DECELERATION_PREPARATION,
        S.ROTOR_ACCELERATION,
        "FC2 link lost",
        command=C.FORWARD_FLIGHT,
        **LINK_LOST,
    ),
    # ROTOR_DECELERATION
    cell("NULL", S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, "aborted"),
    cell("VTOL", S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, "aborted", command=C.VTOL),
    cell(
        "FORWARD_FLIGHT",
        S.ROTOR_DECELERATION,
        S.ROTOR_DECELERATION,
        command=C.FORWARD_FLIGHT,
        rotor_speed_rad_s=0.0,
        rotor_angle_rad=1.0,
    ),
    cell("timeout", S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, "timeout", 8.5, NO_PROGRESS, command=C.FORWARD_FLIGHT),
    cell("no_progress", S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, "no progress", 3.0, command=C.FORWARD_FLIGHT),
    cell(
        "mocap_lost", S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, "mocap lost", command=C.FORWARD_FLIGHT, **MOCAP_LOST
    ),
    cell(
        "link_lost", S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, "FC2 link lost", command=C.FORWARD_FLIGHT, **LINK_LOST
    ),
    # FORWARD_FLIGHT_INITIATION
    cell("NULL", S.FORWARD_FLIGHT_INITIATION, S.VTOL_INITIATION, "aborted"),
    cell("VTOL", S.FORWARD_FLIGHT_INITIATION, S.VTOL_INITIATION, "aborted", command=C.VTOL),
    cell("FORWARD_FLIGHT", S.FORWARD_FLIGHT_INITIATION, S.FORWARD_FLIGHT_INITIATION, command=C.FORWARD_FLIGHT),
    cell("timeout", S.FORWARD_FLIGHT_INITIATION, S.VTOL_INITIATION, "timeout", 10.5, command=C.FORWARD_FLIGHT),
    cell(
        "mocap_lost",
        S.FORWARD_FLIGHT_INITIATION,
        S.VTOL_INITIATION,
        "mocap lost",
        command=C.FORWARD_FLIGHT,
        **MOCAP_LOST,
    ),
    cell(
        "link_lost",
        S.FORWARD_FLIGHT_INITIATION,
        S.VTOL_INITIATION,
        "FC2 link lost",
        command=C.FORWARD_FLIGHT,
        **LINK_LOST,
    ),
    # FORWARD_FLIGHT
    cell("NULL_fast", S.FORWARD_FLIGHT, S.FORWARD_FLIGHT, "slowing down", command=C.NULL),
    cell("NULL_slow", S.FORWARD_FLIGHT, S.VTOL_INITIATION, "", command=C.NULL, horizontal_speed_m_s=5.0),
    cell("VTOL_fast", S.FORWARD_FLIGHT, S.FORWARD_FLIGHT, "slowing down", command=C.VTOL),
    cell("VTOL_slow", S.FORWARD_FLIGHT, S.VTOL_INITIATION, "", command=C.VTOL, horizontal_speed_m_s=5.0),
    cell("FORWARD_FLIGHT", S.FORWARD_FLIGHT, S.FORWARD_FLIGHT, command=C.FORWARD_FLIGHT, horizontal_speed_m_s=5.0),
    cell("timeout", S.FORWARD_FLIGHT, S.FORWARD_FLIGHT, "", 12.0, command=C.FORWARD_FLIGHT),
    cell(
        "mocap_lost",
        S.FORWARD_FLIGHT,
        S.VTOL_INITIATION,
        "mocap lost",
        command=C.FORWARD_FLIGHT,
        horizontal_speed_m_s=5.0,
        **MOCAP_LOST,
    ),
    cell(
        "rc_lost",
        S.FORWARD_FLIGHT,
        S.VTOL_INITIATION,
        "RC lost",
        command=C.FORWARD_FLIGHT,
        horizontal_speed_m_s=5.0,
        rc_ok=False,
    ),
    cell(
        "link_lost",
        S.FORWARD_FLIGHT,
        S.VTOL_INITIATION,
        "FC2 link lost",
        command=C.FORWARD_FLIGHT,
        horizontal_speed_m_s=5.0,
        **LINK_LOST,
    ),
    # VTOL_INITIATION
    cell("NULL_landed", S.VTOL_INITIATION, S.ARMED, landed=True),
    cell("NULL_airborne", S.VTOL_INITIATION, S.VTOL_INITIATION),
    cell("VTOL", S.VTOL_INITIATION, S.VTOL_INITIATION, command=C.VTOL),
    cell("FORWARD_FLIGHT", S.VTOL_INITIATION, S.FORWARD_FLIGHT_INITIATION, command=C.FORWARD_FLIGHT),
    cell("timeout", S.VTOL_INITIATION, S.VTOL_INITIATION, "timeout: staying on the quads, land", 10.5, command=C.VTOL),
    cell(
        "mocap_lost", S.VTOL_INITIATION, S.VTOL_INITIATION, "staying on the quads, land", command=C.VTOL, **MOCAP_LOST
    ),
    cell("link_lost", S.VTOL_INITIATION, S.VTOL_INITIATION, "staying on the quads, land", command=C.VTOL, **LINK_LOST),
    cell("lost_landed_NULL", S.VTOL_INITIATION, S.ARMED, landed=True, **MOCAP_LOST),
    # ROTOR_ACCELERATION
    cell("NULL_landed", S.ROTOR_ACCELERATION, S.ARMED, landed=True),
    cell("VTOL", S.ROTOR_ACCELERATION, S.ROTOR_ACCELERATION, command=C.VTOL),
    cell(
        "FORWARD_FLIGHT",
        S.ROTOR_ACCELERATION,
        S.ROTOR_ACCELERATION,
        "finish the back transition",
        command=C.FORWARD_FLIGHT,
    ),
    cell(
        "timeout",
        S.ROTOR_ACCELERATION,
        S.ROTOR_ACCELERATION,
        "timeout: staying on the quads, land",
        6.5,
        NO_PROGRESS,
        command=C.VTOL,
    ),
    cell(
        "mocap_lost",
        S.ROTOR_ACCELERATION,
        S.ROTOR_ACCELERATION,
        "staying on the quads, land",
        command=C.VTOL,
        **MOCAP_LOST,
    ),
    cell(
        "link_lost",
        S.ROTOR_ACCELERATION,
        S.ROTOR_ACCELERATION,
        "staying on the quads, land",
        command=C.VTOL,
        **LINK_LOST,
    ),
    cell("lost_landed_NULL", S.ROTOR_ACCELERATION, S.ARMED, landed=True, **LINK_LOST),
    # KILL
    cell("NULL_released_arm_off", S.KILL, S.DISARMED, arm=False),
    cell("NULL_arm_on", S.KILL, S.KILL, "to leave KILL"),
    cell("VTOL", S.KILL, S.KILL, "", command=C.VTOL, arm=False),
    cell("FORWARD_FLIGHT", S.KILL, S.KILL, "", command=C.FORWARD_FLIGHT, arm=False),
    cell("loss", S.KILL, S.KILL, "", **MOCAP_LOST),
]


@pytest.mark.parametrize(("start", "inputs", "expected", "text", "seconds", "cfg"), CELLS)
def test_state_command_cell(  # noqa: PLR0917 - parametrized
    start: FlightState,
    inputs: ModeInputs,
    expected: FlightState,
    text: str,
    seconds: float,
    cfg: ModesConfig,
) -> None:
    got, texts = drive(start, inputs, seconds=seconds, geometry=GEO.get(start, GEO_VTOL), cfg=cfg)
    assert got == expected, texts
    if text:
        assert any(text in t for t in texts), texts
    elif expected == start:
        assert not any("refused" in t for t in texts), texts


@pytest.mark.parametrize(
    "start",
    [S.VTOL, S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION, S.FORWARD_FLIGHT_INITIATION, S.FORWARD_FLIGHT],
    ids=lambda s: s.name,
)
def test_disarm_in_the_air_only_through_kill(start: FlightState) -> None:
    inputs = replace(BASE[start], arm=False, command=C.FORWARD_FLIGHT if start != S.VTOL else C.VTOL)
    got, texts = drive(start, inputs, seconds=0.3, geometry=GEO.get(start, GEO_VTOL))
    assert got == start
    assert any("disarm in the air only through kill" in t for t in texts)


def test_refusal_is_said_once_per_distinct_reason() -> None:
    mem = ModeMemory(state=S.VTOL, entered_s=0.0, geometry=GEO_VTOL)
    low = _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0, height_m=0.5)
    said: list[str] = []
    for k in range(100):
        tr = transition(mem, low, k * DT, CFG)
        said += [e.text for e in tr.events]
        mem = tr.memory
    assert len(said) == 1
    assert "height below" in said[0]
    # a different reason is said; the first one again once it cleared and came back
    tr = transition(mem, replace(low, height_m=1.5, inside_geofence=False), 1.0, CFG)
    assert [e.text for e in tr.events] == ["VTOL: forward transition refused: outside the geofence"]
    tr = transition(tr.memory, replace(low, command=C.VTOL, height_m=1.5), 1.01, CFG)
    assert tr.events == ()
    tr = transition(tr.memory, low, 1.02, CFG)
    assert len(tr.events) == 1
    assert "height below" in tr.events[0].text


@pytest.mark.parametrize("state", [S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION])
def test_yaw_rate_runaway_aborts_the_deceleration_fast(state: FlightState) -> None:
    # a stuck tilt servo is not measured: it shows up only as the body spinning away from the pilot's command
    spinning = _i(command=C.FORWARD_FLIGHT, rotor_speed_rad_s=60.0, yaw_rate_rad_s=0.8)
    got, texts = drive(state, spinning, seconds=0.2, geometry=GEO_DECEL)
    assert got == S.ROTOR_ACCELERATION
    assert any("yaw rate runaway" in t for t in texts)
    # the same yaw rate asked for by the pilot is no runaway
    asked = replace(spinning, yaw_rate_stick_rad_s=0.8)
    got, _ = drive(state, asked, seconds=0.2, geometry=GEO_DECEL)
    assert got == state
    # a single sample is never enough: below the settle time nothing happens
    assert drive(state, spinning, seconds=CFG.yaw_runaway_settle_s / 2, geometry=GEO_DECEL)[0] == state
