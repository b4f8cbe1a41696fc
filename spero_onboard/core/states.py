"""Flight states, pilot commands and vehicle configurations (SPEC section 4)."""

from __future__ import annotations

from enum import Enum, IntEnum


class FlightState(IntEnum):
    """The paper's 11 states; the value is the companion heartbeat's ``custom_mode``."""

    DISARMED = 0
    ARMED = 1
    ROTOR_SPIN_UP = 2
    VTOL = 3
    DECELERATION_PREPARATION = 4
    ROTOR_DECELERATION = 5
    FORWARD_FLIGHT_INITIATION = 6
    FORWARD_FLIGHT = 7
    VTOL_INITIATION = 8
    ROTOR_ACCELERATION = 9
    KILL = 10


class Command(IntEnum):
    """The State Command of the pilot's 3-position switch or the ground link."""

    NULL = 0
    VTOL = 1
    FORWARD_FLIGHT = 2


class CbConfig(Enum):
    """Counterbalance configurations (SPEC section 1). Signs: rotor spin direction positive."""

    Z_NEG_OPPOSITE = "-z opposite"  # tau_u > 0: VTOL, spin-up, rotor acceleration
    Z_POS_OPPOSITE = "+z opposite"  # tau_u < 0: rotor deceleration (braked)
    FORWARD = "forward"  # both thrust forward: forward flight


class WingConfig(Enum):
    """Leading edges of the two rotor wings."""

    OPPOSITE = "opposite"  # VTOL: the rotor
    SAME = "same"  # forward flight: the fixed wing


class VtolMode(IntEnum):
    """FC2's VTOL state, as MAVLink MAV_VTOL_STATE."""

    UNDEFINED = 0
    TRANSITION_TO_FW = 1
    TRANSITION_TO_MC = 2
    MC = 3
    FW = 4
