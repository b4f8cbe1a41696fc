"""Messages between the daemon's edges and its flight-mode core: frozen dataclasses, units and frames in
the field names. The app (``spero_onboard.app``) fills ``ModeInputs`` each tick from the links, the relay
and the pilot; the flight-mode core (``spero_onboard.modes``) returns a ``ModeOutput``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from spero_onboard.core.frozen import fast_init
from spero_onboard.core.states import Command, FlightState, VtolMode

NAN = math.nan


@fast_init
@dataclass(frozen=True, slots=True)
class ModeInputs:
    """Everything the state machine and the controllers see in one tick. ``None`` = not measured / stale."""

    kill: bool = False
    arm: bool = False
    command: Command = Command.NULL
    yaw_rate_stick_rad_s: float = 0.0  # the pilot's yaw-rate command (RC), + = rotor spin direction
    forward_thrust_stick: float = 0.0  # 0..1: counterbalance forward thrust in FORWARD_FLIGHT (RC throttle)
    # FC1 RAW_RPM (index 0 rotor, 1/2 counterbalances), converted to rad/s; None when stale
    rotor_speed_rad_s: float | None = None
    cb_speed_left_rad_s: float | None = None
    cb_speed_right_rad_s: float | None = None
    # from mocap bodies: rotor relative to the vehicle (0 = lock angle), wing flip (0 opposite, 190 same)
    rotor_angle_rad: float | None = None
    wing_flip_deg: float | None = None
    # vehicle state: yaw from mocap (NED), body yaw rate from FC2 ATTITUDE (FRD z), height above the floor
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    height_m: float | None = None
    horizontal_speed_m_s: float | None = None
    # FC2 EXTENDED_SYS_STATE
    landed: bool = False  # unknown (no fresh EXTENDED_SYS_STATE) is airborne: never the value that stops a rotor
    vtol_state: VtolMode = VtolMode.UNDEFINED
    # health
    mocap_healthy: bool = False
    fc1_link_up: bool = False
    fc2_link_up: bool = False
    rc_ok: bool = False
    preflight_ok: bool = False
    preflight_reason: str = "preflight not run"
    fc1_armed: bool = False
    fc2_armed: bool = False
    inside_geofence: bool = True


@fast_init
@dataclass(frozen=True, slots=True)
class ActuatorSetpoint:
    """FC1's six actuator sets in [-1, 1] (SPEC section 3); NaN = leave unchanged (PX4 keeps the last)."""

    rotor_esc: float = NAN  # set 1
    cb_throttle_left: float = NAN  # set 2
    cb_throttle_right: float = NAN  # set 3
    cb_tilt_left: float = NAN  # set 4
    cb_tilt_right: float = NAN  # set 5
    cop_rail: float = NAN  # set 6

    def as_params(self) -> tuple[float, float, float, float, float, float]:
        """params 1..6 of MAV_CMD_DO_SET_ACTUATOR."""
        return (
            self.rotor_esc,
            self.cb_throttle_left,
            self.cb_throttle_right,
            self.cb_tilt_left,
            self.cb_tilt_right,
            self.cop_rail,
        )


@dataclass(frozen=True, slots=True)
class Event:
    """Something to say: logged, sent as STATUSTEXT and published on telemetry."""

    severity: str  # "info" | "notice" | "warning" | "critical"
    text: str


@fast_init
@dataclass(frozen=True, slots=True)
class ModeOutput:
    state: FlightState
    reason: str  # why the state is what it is (the transition's reason, or "" when unchanged)
    actuators: ActuatorSetpoint
    fc2_vtol_request: VtolMode | None = None  # MC or FW; None = no change wanted
    want_armed_fc1: bool = False
    want_armed_fc2: bool = False
    force_disarm: bool = False  # kill: force-disarm both boards, repeated until acknowledged
    events: tuple[Event, ...] = ()
    telemetry: dict[str, float] = field(default_factory=dict)  # rotor speed target, yaw error, ...
