"""Flight states, pilot commands and vehicle configurations (SPEC section 4)."""

from __future__ import annotations

from enum import Enum, IntEnum
from typing import Final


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


# --- the members as plain class attributes, for the per-tick code ------------------------------------
# On CPython 3.11 every member read off an enum class (``FlightState.VTOL``) goes through the enum metaclass's
# ``__getattr__`` hook: ~0.15 us a lookup against ~0.02 us for a plain class attribute, and the flight-mode core,
# the state machine and the daemon's outputs do ~50 a tick. These hold the very same member objects
# (tests/unit/test_core_fast_paths.py checks every member of each enum is here, by identity).


class FlightStates:
    """``FlightState``'s members (``S.VTOL`` in modes/: the same object as ``FlightState.VTOL``)."""

    DISARMED: Final = FlightState.DISARMED
    ARMED: Final = FlightState.ARMED
    ROTOR_SPIN_UP: Final = FlightState.ROTOR_SPIN_UP
    VTOL: Final = FlightState.VTOL
    DECELERATION_PREPARATION: Final = FlightState.DECELERATION_PREPARATION
    ROTOR_DECELERATION: Final = FlightState.ROTOR_DECELERATION
    FORWARD_FLIGHT_INITIATION: Final = FlightState.FORWARD_FLIGHT_INITIATION
    FORWARD_FLIGHT: Final = FlightState.FORWARD_FLIGHT
    VTOL_INITIATION: Final = FlightState.VTOL_INITIATION
    ROTOR_ACCELERATION: Final = FlightState.ROTOR_ACCELERATION
    KILL: Final = FlightState.KILL


class Commands:
    """``Command``'s members."""

    NULL: Final = Command.NULL
    VTOL: Final = Command.VTOL
    FORWARD_FLIGHT: Final = Command.FORWARD_FLIGHT


class CbConfigs:
    """``CbConfig``'s members."""

    Z_NEG_OPPOSITE: Final = CbConfig.Z_NEG_OPPOSITE
    Z_POS_OPPOSITE: Final = CbConfig.Z_POS_OPPOSITE
    FORWARD: Final = CbConfig.FORWARD


class VtolModes:
    """``VtolMode``'s members."""

    UNDEFINED: Final = VtolMode.UNDEFINED
    TRANSITION_TO_FW: Final = VtolMode.TRANSITION_TO_FW
    TRANSITION_TO_MC: Final = VtolMode.TRANSITION_TO_MC
    MC: Final = VtolMode.MC
    FW: Final = VtolMode.FW
