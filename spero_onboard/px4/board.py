"""What a PX4 board is, from what PX4 itself reports (pure).

AUTOPILOT_VERSION (#148, on MAV_CMD_REQUEST_MESSAGE) carries PX4's ``px4_board_version()`` and the USB ids
(src/modules/mavlink/mavlink_main.cpp ``send_autopilot_capabilities``, src/lib/version/version.c):

- SITL (any posix build): ``board_version`` 1 (version.c returns 1 off NuttX), ``vendor_id`` 0 and
  ``product_id`` 0 (no CONFIG_CDCACM_* on posix);
- Pixhawk 6X (px4_fmu-v6x): ``board_version`` = ``product_id`` = 0x0035 (CONFIG_CDCACM_PRODUCTID),
  ``vendor_id`` 0x3185 (CONFIG_CDCACM_VENDORID), boards/px4/fmu-v6x/nuttx-config/nsh/defconfig;
- any other NuttX board: its own USB ids, never all three as SITL's.

HEARTBEAT does not tell them apart (both MAV_AUTOPILOT_PX4, the type is the MAV_TYPE parameter), so the
board is UNKNOWN until AUTOPILOT_VERSION arrives, and an unknown board is treated as a real one: its
board-only parameters (serial ports, PWM ranges) must exist. ``SYS_AUTOSTART`` then says which airframe a
SITL runs: PX4's SITL airframes for a standard VTOL are not the real boards' 13000.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

PX4_SITL_BOARD_VERSION = 1
PIXHAWK_6X_VENDOR_ID = 0x3185
PIXHAWK_6X_PRODUCT_ID = 0x0035

# Real boards' "Generic Standard VTOL" (ROMFS/px4fmu_common/init.d/airframes/13000_generic_vtol_standard) and
# SITL's standard-VTOL airframes (init.d-posix/airframes): sihsim_standard_vtol, gz_standard_vtol,
# gazebo-classic_standard_vtol. A SITL cannot run 13000: its rcS resets every parameter at boot when
# SYS_AUTOSTART differs from the airframe it was started with.
STANDARD_VTOL_AIRFRAME = 13000
SITL_STANDARD_VTOL_AIRFRAMES = frozenset({10043, 4004, 1040})


class BoardKind(Enum):
    UNKNOWN = "unknown (no AUTOPILOT_VERSION)"
    SITL = "PX4 SITL"
    PIXHAWK_6X = "Pixhawk 6X"
    OTHER_HARDWARE = "PX4 hardware"

    @property
    def has_board_only_params(self) -> bool:
        """Whether the board has the real boards' serial-port and PWM-driver parameters (unknown: assumed)."""
        return self is not BoardKind.SITL


@dataclass(frozen=True, slots=True)
class BoardIdentity:
    """AUTOPILOT_VERSION's identifying fields."""

    board_version: int
    vendor_id: int
    product_id: int
    flight_sw_version: int = 0

    @property
    def kind(self) -> BoardKind:
        if self.board_version == PX4_SITL_BOARD_VERSION and self.vendor_id == 0 and self.product_id == 0:
            return BoardKind.SITL
        if self.vendor_id == PIXHAWK_6X_VENDOR_ID and self.product_id == PIXHAWK_6X_PRODUCT_ID:
            return BoardKind.PIXHAWK_6X
        return BoardKind.OTHER_HARDWARE

    def describe(self) -> str:
        v = self.flight_sw_version
        ver = f"PX4 {v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}" if v else "PX4 (version not reported)"
        return (
            f"{self.kind.value}, {ver} (board_version {self.board_version:#x}, "
            f"USB {self.vendor_id:04x}:{self.product_id:04x})"
        )


def identity_from(msg: object) -> BoardIdentity:
    """From a pymavlink AUTOPILOT_VERSION message."""
    return BoardIdentity(
        int(getattr(msg, "board_version", 0)),
        int(getattr(msg, "vendor_id", 0)),
        int(getattr(msg, "product_id", 0)),
        int(getattr(msg, "flight_sw_version", 0)),
    )


def kind_of(identity: BoardIdentity | None) -> BoardKind:
    return BoardKind.UNKNOWN if identity is None else identity.kind


def airframe_matches(expected: float, actual: float, kind: BoardKind) -> bool:
    """``SYS_AUTOSTART``: the file's airframe, or on SITL its SITL counterpart (a standard VTOL)."""
    if int(actual) == int(expected):
        return True
    return (
        kind is BoardKind.SITL
        and int(expected) == STANDARD_VTOL_AIRFRAME
        and int(actual) in SITL_STANDARD_VTOL_AIRFRAMES
    )
