"""What both emulated PX4 boards share: the UDP MAVLink 2 edge, HEARTBEAT, arm/disarm with PX4's
preflight checks, the parameter protocol, TIMESYNC, the RC kill switch, reboot, link loss and the EKF
stand-in's telemetry. ``Fc1Board`` and ``Fc2Board`` add their own commands, outputs and streams.

Driving: per daemon tick the runner calls ``receive(now_s)`` (drain the socket, handle every message in
arrival order) and ``step(now_s, truth)`` (update state, send the telemetry due at ``now_s`` in as few
datagrams as possible, as PX4 bundles them). Time is always passed in; nothing here reads a clock.
"""

from __future__ import annotations

import errno
import math
import operator
import os
import socket
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sim.interfaces import PlantTruth
from sim.plant_config import PIXHAWK_6X_IMU, ImuConfig
from sim.px4.ekf import MAV_ESTIMATOR_TYPE_VISION, MAV_FRAME_LOCAL_NED, EkfParams, EkfStandIn
from sim.px4.imu import Imu, ImuSample
from sim.px4.params import ParamEntry, ParamStore, decode_bytewise, encode_bytewise
from spero_onboard.core.params import GRAVITY_M_S2
from spero_onboard.links.mav2_fast import FastMav2
from spero_onboard.links.mav2_pack import FastSend, frame_v2
from spero_onboard.px4.board import (
    PIXHAWK_6X_PRODUCT_ID,
    PIXHAWK_6X_VENDOR_ID,
    PX4_SITL_BOARD_VERSION,
    BoardKind,
)
from spero_onboard.px4.metadata import board_only

__all__ = ["BatteryModel", "Px4Board", "TimesyncFilter", "TxFrame", "fast_pack", "fast_parse_datagram", "mavlink"]

# --- MAVLink constants (common.xml; names kept short) --------------------------------------------------
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_GENERIC = 0
MAV_TYPE_VTOL_FIXEDROTOR = 22  # PX4's standard VTOL ("VTOL_RESERVED2" in older common.xml)
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_BOOT = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_INFO = 6
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_DO_FLIGHTTERMINATION = 185
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_DO_SET_MODE = 176
FORCE_MAGIC = 21196
PX4_CUSTOM_MAIN_MODE_MANUAL = 1
PX4_CUSTOM_MAIN_MODE_POSCTL = 3
PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
MSG_ID_AUTOPILOT_VERSION = 148
MSG_ID_ESTIMATOR_STATUS = 230
MAV_PARAM_ERROR_DOES_NOT_EXIST = 1
# ESTIMATOR_STATUS_FLAGS (common.xml), as EKF2's get_ekf_soln_status fills them
ESTIMATOR_ATTITUDE = 1
ESTIMATOR_VELOCITY_HORIZ = 2
ESTIMATOR_VELOCITY_VERT = 4
ESTIMATOR_POS_HORIZ_REL = 8
ESTIMATOR_POS_HORIZ_ABS = 16
ESTIMATOR_POS_VERT_ABS = 32
ESTIMATOR_CONST_POS_MODE = 128
ESTIMATOR_PRED_POS_HORIZ_REL = 256
# rcS: what "param reset_all" keeps when SYS_AUTOCONFIG is set (real boards) / the SITL airframe changed (posix rcS)
_RESET_KEEP_BOARD = ("SYS_AUTOSTART", "SYS_PARAM_VER", "RC", "CAL_", "COM_FLTMODE", "LND_FLIGHT", "TC_", "COM_FLIGHT")
_RESET_KEEP_SITL = ("SYS_AUTO", "RC", "COM_FLTMODE", "LND_FLIGHT", "TC_", "CAL_ACC", "CAL_GYRO", "COM_FLIGHT")
# MAV_PROTOCOL_CAPABILITY bits PX4 reports: MISSION_INT, COMMAND_INT, PARAM_ENCODE_BYTEWISE, SET_ATTITUDE_TARGET,
# SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT, FLIGHT_TERMINATION, MAVLINK2
CAPABILITIES = 4 | 8 | 16 | 64 | 128 | 256 | 2048 | 8192

KILL_SWITCH_ENGAGED_US = 1750  # RC_MAP_KILL_SW channel above this = kill (PX4 switch "on" position)
_DATAGRAM_MAX = 1200  # bytes per bundled UDP datagram
_RTT_MAX_NS = 10_000_000  # TIMESYNC: only replies with RTT below this count
_TIMESYNC_CONVERGE_SAMPLES = 500
IMU_MAX_DT_S = 0.05  # a longer gap between two steps (a paused board) restarts the IMU integration
# PX4's multicopter land detector (LNDMC_*): still means below these speeds, landed after LNDMC_TRIG_TIME
LNDMC_Z_VEL_MAX_M_S = 0.25
LNDMC_XY_VEL_MAX_M_S = 1.5
LNDMC_TRIG_TIME_S = 1.0


MAV_COMP_ID_ONBOARD_COMPUTER = 191


# --- a faster MAVLink 2 codec for the boards' per-tick traffic -----------------------------------------
# Byte-for-byte and object-for-object what pymavlink does, for the common case only: unsigned MAVLink 2
# frames of known messages with a good CRC, whole inside one datagram. Anything else (signing, MAVLink 1,
# a bad CRC, garbage, a cut frame, an unknown message, MAV_IGNORE_CRC) goes to pymavlink unchanged, so
# its error handling and counting stay exactly as they were. The parsing and the framing are the daemon's
# (spero_onboard/links); TxFrame, below, is the boards' own. Tests: tests/unit/test_px4_fast_codec.py.
_MAVLINK_V2 = 0xFD
_MCRF4XX: Callable[[bytes, int], int] | None = getattr(mavlink, "mcrf4xx", None)
_FAST_CODEC = _MCRF4XX is not None and not mavlink.MAVLINK_IGNORE_CRC


def _crc(data: bytes) -> int:
    assert _MCRF4XX is not None
    return _MCRF4XX(data, 0xFFFF)


# the daemon's fast codec (spero_onboard/links/mav2_fast.py, mav2_pack.py), on parsers of the boards' own
_FAST_RX = FastMav2(mavlink.MAVLink(None))
_RX_SCRATCH = mavlink.MAVLink(None)  # decode_prefix keeps a parser's counters: a scratch one, never read
_FAST_TX = FastSend(mavlink.MAVLink(None))


_UNPARSED: Any = object()  # Px4Board.handle_collected: an inbox entry ``preparse`` did not decode


def _is_odometry(data: bytes) -> bool:
    """One MAVLink 2 frame of ODOMETRY (id 331), as the daemon's relay sends it (unsigned or signed)."""
    msg_id = int.from_bytes(data[7:10], "little")
    return len(data) >= 10 and data[0] == 0xFD and msg_id == mavlink.MAVLINK_MSG_ID_ODOMETRY


# Messages both boards take and do nothing with: a datagram of one such frame is counted as pymavlink would decode
# it, without building the message (the daemon sends its NAMED_VALUE_FLOAT telemetry at ~75 Hz to each board: about
# half of what the boards receive). PX4's receiver publishes NAMED_VALUE_FLOAT as debug_key_value, which its
# onboard-mode NAMED_VALUE_FLOAT stream sends back at up to 10 Hz (mavlink_main.cpp); the boards have never
# emulated that echo (sim/px4/README.md). Tests: tests/unit/test_px4_fast_codec.py (against decoding and dispatching).
_IGNORED_IDS = frozenset({mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT})
# per ignored id: (its CRC_EXTRA byte, its payload size): a longer frame goes the usual way
_IGNORED_FRAMES = {
    i: (bytes((mavlink.mavlink_map[i].crc_extra,)), mavlink.mavlink_map[i].unpacker.size) for i in _IGNORED_IDS
}
_SKIP_IGNORED = True  # tests turn it off to compare with decoding and dispatching every frame
_IGNORED: Any = object()  # handle_collected: a message of _IGNORED_IDS, counted, not decoded nor dispatched
_IGNORED_ONE = (_IGNORED,)


def _ignored_frame(data: bytes) -> bool:
    """``data`` is exactly one whole unsigned MAVLink 2 frame with a good CRC of a message in ``_IGNORED_IDS``:
    what ``fast_parse_datagram`` returns as a single message of that type (so pymavlink too)."""
    n = len(data)
    if n < 12 or data[0] != _MAVLINK_V2 or data[2] != 0 or data[1] + 12 != n:
        return False
    known = _IGNORED_FRAMES.get(data[7] | data[8] << 8 | data[9] << 16)
    if known is None or data[1] > known[1]:
        return False
    return _crc(data[1 : n - 2] + known[0]) == data[n - 2] | data[n - 1] << 8


# --- the boards' most frequent messages, read without building pymavlink objects ------------------------
# A datagram of exactly one whole unsigned MAVLink 2 frame with a good CRC of one of these types (the daemon's
# per-tick ODOMETRY and DO_SET_ACTUATOR, its TIMESYNC) becomes a _WireView: the unpacked payload as a tuple
# (wire order) plus the sender's system and component id, its fields read by name through properties, arrays as
# tuples. It stands in for the message ``fast_parse_datagram`` would build (~3 times its cost): the same field
# values, ``get_msgId``, ``get_type``, ``get_srcSystem``, ``get_srcComponent``; nothing else of pymavlink's
# message, so only types whose handlers read nothing else are here (no char fields: pymavlink strips those).
# Tests: tests/unit/test_px4_fast_codec.py (against pymavlink's decoding and the boards' handling of its messages).
_VIEW_IDS = (
    mavlink.MAVLINK_MSG_ID_ODOMETRY,
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
    mavlink.MAVLINK_MSG_ID_TIMESYNC,
)
_USE_VIEWS = True  # tests turn it off to compare with the messages fast_parse_datagram builds


class _WireView(tuple):  # type: ignore[type-arg]
    """Base of the per-type views (``_view_class``): the payload's unpacked values, then sysid and compid."""

    __slots__ = ()
    _msg_id = 0
    _type = ""
    _sys_index = 0  # where the sender's system id sits (the component id follows)

    def get_msgId(self) -> int:  # noqa: N802 (pymavlink's name)
        return self._msg_id

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:  # noqa: N802
        return self[self._sys_index]  # type: ignore[no-any-return]

    def get_srcComponent(self) -> int:  # noqa: N802
        return self[self._sys_index + 1]  # type: ignore[no-any-return]


def _view_class(cls: type[mavlink.MAVLink_message]) -> type[_WireView]:
    """A _WireView subclass for ``cls``: one property per field, at its place in the unpacked payload."""
    if "char" in cls.fieldtypes:
        raise ValueError(f"{cls.msgname}: char fields are decoded by pymavlink (NULs stripped), not viewable")
    ns: dict[str, Any] = {"__slots__": (), "_msg_id": cls.id, "_type": cls.msgname}
    tip = 0
    for name, length in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
        if length == 0:
            ns[name] = property(operator.itemgetter(tip))
            tip += 1
        else:
            ns[name] = property(operator.itemgetter(slice(tip, tip + length)))
            tip += length
    ns["_sys_index"] = tip
    return type(f"_{cls.msgname.title().replace('_', '')}View", (_WireView,), ns)


# per viewed id: (its CRC_EXTRA byte, its payload size, the payload's unpack, its view class)
_VIEWS: dict[int, tuple[bytes, int, Callable[[bytes], tuple[Any, ...]], type[_WireView]]] = {
    i: (
        bytes((mavlink.mavlink_map[i].crc_extra,)),
        mavlink.mavlink_map[i].unpacker.size,
        mavlink.mavlink_map[i].unpacker.unpack,
        _view_class(mavlink.mavlink_map[i]),
    )
    for i in _VIEW_IDS
}


def _parse_for_board(data: bytes) -> Sequence[Any] | None:
    """``fast_parse_datagram``, but a datagram of one ignored frame is ``_IGNORED_ONE`` and one of one frame of
    ``_VIEWS`` is that frame's view (what pymavlink would decode: the checks ``decode_prefix`` makes)."""
    if not _FAST_CODEC:
        return fast_parse_datagram(data)
    n = len(data)
    if n >= 12 and data[0] == _MAVLINK_V2 and data[2] == 0 and data[1] + 12 == n:
        msg_id = data[7] | data[8] << 8 | data[9] << 16
        if _SKIP_IGNORED and msg_id in _IGNORED_FRAMES:
            if _ignored_frame(data):
                return _IGNORED_ONE
        elif _USE_VIEWS and msg_id in _VIEWS:
            crc_extra, size, unpack, view = _VIEWS[msg_id]
            mlen = data[1]
            if mlen <= size and _crc(data[1 : n - 2] + crc_extra) == data[n - 2] | data[n - 1] << 8:
                payload = data[10 : n - 2]
                if mlen < size:  # MAVLink 2 cuts the payload's trailing zeros
                    payload += bytes(size - mlen)
                return (view((*unpack(payload), data[5], data[6])),)
    return fast_parse_datagram(data)


def fast_parse_datagram(data: bytes) -> list[mavlink.MAVLink_message] | None:
    """The messages of one datagram, exactly as a fresh pymavlink parser's ``parse_buffer`` returns them,
    when the datagram is nothing but whole, unsigned MAVLink 2 frames of known messages with good CRCs;
    None otherwise (the caller then hands the datagram to pymavlink)."""
    if not _FAST_CODEC or not data:
        return None
    msgs, end = _FAST_RX.decode_prefix(_RX_SCRATCH, data)
    return msgs if end == len(data) else None


def fast_pack(msg: mavlink.MAVLink_message, mav: mavlink.MAVLink) -> bytes:
    """``msg.pack(mav)`` byte for byte (and with the same ``msg`` attributes afterwards) for an unsigned
    MAVLink 2 link; pymavlink's own pack when signing is on. The payload still comes from the message's
    generated ``pack`` (its field order and special cases), only the framing and CRC are done apart."""
    if not _FAST_CODEC or mav.signing.sign_outgoing:
        return bytes(msg.pack(mav))
    return _FAST_TX.pack(mav, msg)


class TxFrame:
    """One message type framed straight from its payload fields in wire order (the order the generated
    ``pack`` passes them: ``cls.ordered_fieldnames``), without building a pymavlink object: what ``msg.pack``
    returns on an unsigned MAVLink 2 link, byte for byte (tests/unit/test_px4_fast_codec.py). For the
    boards' most frequent telemetry; ``Px4Board._fast_tx`` says when it may be used."""

    __slots__ = ("crc_extra", "msg_id", "pack")

    def __init__(self, cls: type[mavlink.MAVLink_message]) -> None:
        self.pack: Callable[..., bytes] = cls.unpacker.pack
        self.crc_extra = bytes((cls.crc_extra,))
        self.msg_id: int = cls.id

    def frame(self, mav: mavlink.MAVLink, *wire_values: Any) -> bytes:
        return frame_v2(mav, self.pack(*wire_values), self.msg_id, self.crc_extra)


TX_ATTITUDE = TxFrame(mavlink.MAVLink_attitude_message)
TX_LOCAL_POSITION_NED = TxFrame(mavlink.MAVLink_local_position_ned_message)
TX_TIMESYNC = TxFrame(mavlink.MAVLink_timesync_message)
TX_COMMAND_ACK = TxFrame(mavlink.MAVLink_command_ack_message)
TX_SYS_STATUS = TxFrame(mavlink.MAVLink_sys_status_message)


class TimesyncFilter:
    """PX4's TIMESYNC request side: requests carry ``ts1`` = board time in ns; a reply (tc1 != 0, ts1 one of
    ours) with RTT < 10 ms updates the offset (remote minus board clock). Converged after 500 such replies;
    until then the board uses arrival time for external vision."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._pending: list[int] = []
        self.good_replies = 0
        self.rejected_replies = 0
        self.offset_ns = 0.0
        self.last_rtt_ns: int | None = None

    @property
    def converged(self) -> bool:
        return self.good_replies >= _TIMESYNC_CONVERGE_SAMPLES

    def request(self, board_ns: int) -> int:
        self._pending.append(board_ns)
        if len(self._pending) > 16:
            del self._pending[0]
        return board_ns

    def on_reply(self, tc1: int, ts1: int, board_ns: int) -> bool:
        if tc1 == 0 or ts1 not in self._pending:
            self.rejected_replies += 1
            return False
        self._pending.remove(ts1)
        rtt = board_ns - ts1
        self.last_rtt_ns = rtt
        if rtt < 0 or rtt >= _RTT_MAX_NS:
            self.rejected_replies += 1
            return False
        sample = tc1 - (ts1 + board_ns) / 2.0
        if self.good_replies == 0:
            self.offset_ns = sample
        else:
            alpha = 0.05 if self.good_replies > 20 else 0.3
            self.offset_ns += alpha * (sample - self.offset_ns)
        self.good_replies += 1
        return True

    def remote_us_to_board_ns(self, time_usec: int) -> float:
        return time_usec * 1000.0 - self.offset_ns


@dataclass(frozen=True, slots=True)
class BatteryModel:
    """A battery whose voltage sags slowly with time since boot and with load (0..1)."""

    cells: int = 6
    full_v_per_cell: float = 4.15
    sag_v_per_cell_per_s: float = 0.0004
    load_sag_v_per_cell: float = 0.15
    empty_v_per_cell: float = 3.5

    def voltage_v(self, since_boot_s: float, load: float) -> float:
        v = self.full_v_per_cell - self.sag_v_per_cell_per_s * since_boot_s - self.load_sag_v_per_cell * load
        return self.cells * max(self.empty_v_per_cell, v)

    def remaining_pct(self, voltage_v: float) -> int:
        per = voltage_v / self.cells
        frac = (per - self.empty_v_per_cell) / (4.2 - self.empty_v_per_cell)
        return max(0, min(100, round(100 * frac)))


@dataclass(slots=True)
class _Stream:
    default_interval_s: float | None  # what SET_MESSAGE_INTERVAL with 0 ("default rate") restores
    boot_interval_s: float | None  # the rate at boot (None: off until asked)
    interval_s: float | None
    next_due_s: float
    build: Callable[[float], mavlink.MAVLink_message | bytes | None]  # bytes: a TxFrame's frame


class Px4Board:
    """Base class of the emulated boards; see the module docstring."""

    mav_type: int = MAV_TYPE_GENERIC

    def __init__(
        self,
        *,
        system_id: int,
        port: int | None,
        params: ParamStore,
        now_s: float = 0.0,
        host: str = "127.0.0.1",
        remote: tuple[str, int] | None = None,
        ekf_noise_std_m: float = 0.0,
        seed: int = 0,
        battery: BatteryModel | None = None,
        reboot_duration_s: float = 3.0,
        signing_key: bytes | None = None,
        board_kind: BoardKind = BoardKind.PIXHAWK_6X,
        sitl_airframe: int = 10040,
        param_error: bool = True,
        keep_first_partner: bool = True,
        imu: ImuConfig = PIXHAWK_6X_IMU,
    ) -> None:
        self.system_id = system_id
        self.keep_first_partner = keep_first_partner  # False: answer the last sender (not PX4; see README)
        self.params = params
        # What the board is (AUTOPILOT_VERSION), and what follows: a SITL has none of the real boards' serial-port
        # and PWM-driver parameters, and runs the airframe it was started with (posix rcS: a different
        # SYS_AUTOSTART at boot resets every parameter and restores it).
        self.board_kind = board_kind
        self.sitl_airframe = sitl_airframe
        self.param_error = param_error  # PX4 main answers an unknown name with PARAM_ERROR; v1.15/v1.16: nothing
        self.console_log: list[str] = []  # what PX4 would print on its console (PX4_ERR), not sent over MAVLink
        if board_kind is BoardKind.SITL:
            params.drop([e.name for e in params.entries() if board_only(e.name)])
            if "SYS_AUTOSTART" in params:
                params.set("SYS_AUTOSTART", sitl_airframe)
                params.apply_at_boot()
        self._sock: socket.socket | None = None
        self.port = 0  # port None: no socket at all (pure tests drive the board's methods directly)
        if port is not None:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.setblocking(False)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._sock.bind((host, port))
            self.port = int(self._sock.getsockname()[1])
        # where to send before anyone spoke to us (PX4's "-o" port); then the first sender, for the whole run: PX4's
        # UDP link records its partner once (mavlink_receiver: only while get_client_source_initialized() is false)
        self._remote = remote
        self._partner: Any = None
        self.rx_from_others = 0  # datagrams handled from a sender that is not the partner (answers go to the partner)
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=MAV_COMP_ID_AUTOPILOT1)
        self._mav.robust_parsing = True
        if signing_key is not None:  # MAVLink 2 signing: sign everything, drop unsigned and badly signed frames
            if len(signing_key) != 32:
                raise ValueError(f"board {system_id}: a MAVLink signing key is 32 bytes, got {len(signing_key)}")
            self._mav.signing.secret_key = signing_key
            self._mav.signing.sign_outgoing = True
            self._mav.signing.allow_unsigned_callback = None
        self.rx_bad_signature = 0  # frames dropped for a missing or wrong signature (signing on)
        self._out: list[bytes] = []
        # collected datagrams (arrival time or None, bytes, sender), not yet handled
        self._inbox: list[tuple[float | None, bytes, Any]] = []
        # what ``preparse`` made of inbox entries (keyed by the entry's id: alive in the inbox until handled)
        self._preparsed: dict[int, Sequence[Any] | None] = {}
        # the board's own sensors and estimator: the IMU samples the plant's truth, the EKF sees only the IMU
        # and the relayed vision (sim/px4/imu.py, ekf.py)
        self.imu = Imu(imu, seed=seed)
        self.ekf = EkfStandIn(EkfParams.from_params(params), noise_std_m=ekf_noise_std_m, seed=seed)
        self._ekf_params_version = params.version
        self._prev_truth: PlantTruth | None = None
        self._prev_step_s: float | None = None
        self.last_imu: ImuSample | None = None
        self._still_since_s: float | None = None  # the land detector's hysteresis (FC1)
        self._land_detected = True
        self.timesync = TimesyncFilter()
        self.battery = battery or BatteryModel()
        self.reboot_duration_s = reboot_duration_s
        self.statustexts: list[str] = []  # STATUSTEXT received from the daemon (or anyone)
        self.companion_custom_mode: int | None = None  # last companion HEARTBEAT's custom_mode
        self.companion_heartbeats = 0
        self.sent_statustexts: list[str] = []  # what this board said
        self.link_up = True
        self.rx_count = 0
        self.rx_dropped_link_down = 0
        self.rx_bad = 0  # frames pymavlink could not parse (bad CRC, truncated, garbage)
        self.rx_errors = 0  # parsed messages whose handling failed (see last_rx_error)
        self.last_rx_error = ""
        self.send_errors = 0
        self.rc_channels_us: tuple[int, ...] = ()
        self._kill_ch = 0  # RC_MAP_KILL_SW, read again when the parameters change
        self._kill_ch_version = -1
        self._ev = (True, 0.0)  # (EKF2_EV_CTRL & 3 != 0, EKF2_EV_QMIN), read at _ev_version (_ev_params)
        self._ev_version = -1
        self._lndmc_version = -1  # the params version _lndmc was read at: LNDMC_Z_VEL_MAX, _XY_VEL_MAX, _TRIG_TIME
        self._lndmc = (0.0, 0.0, 0.0)
        self._boot_s = now_s
        self._reboot_until_s: float | None = None
        self.reboot_count = 0
        self.armed = False
        self.terminated = False  # MAV_CMD_DO_FLIGHTTERMINATION: outputs off until reboot
        self._kill_since_s: float | None = None
        self._now_s = now_s
        self._truth: PlantTruth | None = None
        self._streams: dict[int, _Stream] = {}
        # the earliest next_due_s of the streams that are on (-inf: look at every stream at the next step); whatever
        # changes a stream's interval or due time sets it back
        self._streams_due_s = -math.inf
        self.custom_main_mode = PX4_CUSTOM_MAIN_MODE_POSCTL
        self._add_stream(mavlink.MAVLINK_MSG_ID_HEARTBEAT, 1.0, self._msg_heartbeat)
        self._add_stream(mavlink.MAVLINK_MSG_ID_TIMESYNC, 0.1, self._msg_timesync)
        self._add_stream(mavlink.MAVLINK_MSG_ID_ATTITUDE, 0.02, self._msg_attitude)
        self._add_stream(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0.02, self._msg_local_position)
        self._add_stream(mavlink.MAVLINK_MSG_ID_SYS_STATUS, 0.2, self._msg_sys_status)
        self._add_stream(mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0, self._msg_battery)
        self._add_stream(mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 1.0, self._msg_origin)
        self._add_stream(MSG_ID_ESTIMATOR_STATUS, 1.0, self._msg_estimator_status)  # PX4 onboard mode: 1 Hz

    # ================================================================ public API
    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()

    @property
    def rebooting(self) -> bool:
        return self._reboot_until_s is not None

    @property
    def boot_time_s(self) -> float:
        return self._boot_s

    def time_boot_ms(self, now_s: float) -> int:
        return max(0, int((now_s - self._boot_s) * 1000.0))

    @property
    def ekf_origin_z_offset_m(self) -> float:
        """How much the board's local z sits below the truth (origin sent before vision fusion), m."""
        return self.ekf.local_z_offset_m

    @property
    def timesync_converged(self) -> bool:
        return self.timesync.converged

    @property
    def timesync_offset_ns(self) -> float:
        return self.timesync.offset_ns

    @property
    def kill_engaged(self) -> bool:
        if self._kill_ch_version != self.params.version:
            self._kill_ch = int(self.params.get("RC_MAP_KILL_SW", 0))
            self._kill_ch_version = self.params.version
        ch = self._kill_ch
        if ch <= 0 or ch > len(self.rc_channels_us):
            return False
        return self.rc_channels_us[ch - 1] > KILL_SWITCH_ENGAGED_US

    def set_rc(self, channels_us: Sequence[int]) -> None:
        """The receiver's SBUS: channel values in us (channel 1 first)."""
        self.rc_channels_us = tuple(map(int, channels_us))

    def set_link_up(self, up: bool) -> None:
        """Link-loss fault: while down, every datagram in both directions is dropped."""
        self.link_up = up

    def reboot(self, now_s: float, duration_s: float | None = None) -> None:
        """Reboot (fault injection or MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN): silent for ``duration_s``, then a
        fresh boot: parameters kept, origin lost, EKF and TIMESYNC reset, disarmed."""
        d = self.reboot_duration_s if duration_s is None else duration_s
        self._reboot_until_s = now_s + d
        self.reboot_count += 1
        self.armed = False
        self.terminated = False
        self._kill_since_s = None
        self.ekf.reset()
        self._prev_truth = None  # the IMU integration restarts with the boot
        self.timesync.reset()
        self._out.clear()
        for st in self._streams.values():  # message intervals are not persistent in PX4
            st.interval_s = st.boot_interval_s
        self._streams_due_s = -math.inf
        self._on_reboot()

    def receive(self, now_s: float) -> int:
        """Drain the socket and handle every message in arrival order; returns the number handled."""
        self.collect()
        return self.handle_collected(now_s)

    def collect(self, arrival_s: float | None = None) -> int:
        """Read every datagram waiting in the socket into the inbox, unparsed, as arriving at ``arrival_s``
        (None: at the time of the ``handle_collected`` that handles it); returns how many.

        The pipelined lockstep (sim/world.py) collects right after the daemon's SPDN, so the inbox holds
        exactly that tick's frames, and parses them later, while the daemon computes the next tick; after an
        SPAK it collects the ODOMETRY the daemon relayed for a mocap arrival, with that arrival time."""
        sock = self._sock
        if sock is None:
            return 0
        inbox = self._inbox
        n = 0
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except BlockingIOError:
                return n
            except OSError as exc:  # e.g. ICMP port unreachable surfaced on Linux
                if exc.errno in (errno.ECONNREFUSED, errno.EAGAIN):
                    continue
                raise
            inbox.append((arrival_s, data, addr))
            n += 1

    def collect_split(self, arrival_s: float, last_n: int) -> bool:
        """``collect()``, then the last ``last_n`` datagrams collected (and not yet handled) re-stamped as
        arriving at ``arrival_s``: after the daemon's SPAC, its tick's frames come first and the ODOMETRY it
        relayed for the mocap arrival last (sim/world.py, the early arrival). False, and nothing re-stamped, when
        those are not all ODOMETRY (the counts and the socket disagree: the caller says so)."""
        self.collect()
        if last_n <= 0:
            return last_n == 0
        inbox = self._inbox
        if last_n > len(inbox):
            return False
        tail = inbox[len(inbox) - last_n :]
        if not all(_is_odometry(entry[1]) for entry in tail):
            return False
        inbox[len(inbox) - last_n :] = [(arrival_s, data, addr) for _a, data, addr in tail]
        return True

    def preparse(self) -> None:
        """Decode the collected datagrams ahead of ``handle_collected`` (the fast codec's part only: a pure
        function of the bytes), so the lockstep runner can do it while it waits for the daemon's SPAK instead
        of in the step that follows; ``handle_collected`` uses the result exactly where it would have decoded
        the datagram itself (and ignores it where it would not: signing on)."""
        pre = self._preparsed
        for entry in self._inbox:
            key = id(entry)
            if key not in pre:
                pre[key] = _parse_for_board(entry[1])

    def handle_collected(self, now_s: float) -> int:
        """Handle the collected datagrams' messages, each at its arrival time (``now_s`` for those collected
        without one), in time order (arrival order for equal times); returns the number handled.

        A datagram collected while the link is down or the board reboots is dropped here."""
        self._now_s = now_s
        handled = 0
        inbox = self._inbox
        if not inbox:
            return 0
        self._inbox = []
        pre = self._preparsed
        if pre:
            self._preparsed = {}
        if len(inbox) > 1:
            inbox.sort(key=lambda e: now_s if e[0] is None else e[0])  # stable: arrival order within a time
        mav = self._mav
        for entry in inbox:
            arrival_s, data, addr = entry
            at_s = now_s if arrival_s is None else arrival_s
            if not self.link_up or self._reboot_until_s is not None:
                self.rx_dropped_link_down += 1
                continue
            if mav.signing.secret_key is not None:
                msgs = None
            else:
                msgs = pre.get(id(entry), _UNPARSED) if pre else _UNPARSED
                if msgs is _UNPARSED:
                    msgs = _parse_for_board(data)
            if msgs is not None:  # the common case, parsed as pymavlink would (no BAD_DATA); its counters too
                mav.total_bytes_received += len(data)
                mav.total_packets_received += len(msgs)
                self._learn_partner(addr)
                for msg in msgs:
                    self.rx_count += 1
                    handled += 1
                    if msg is not _IGNORED:
                        self._dispatch_safely(msg, at_s, addr)
                continue
            try:
                msgs = mav.parse_buffer(data)
            except mavlink.MAVError:
                self.rx_bad += 1
                continue
            if mav.buf_len() > 0:  # a frame cut off at the datagram's end never continues in the next one
                self.rx_bad += 1
                mav.buf = bytearray()
                mav.buf_index = 0
                mav.expected_length = 8  # HEADER_LEN_V1 + 2, the parser's initial state
            if not msgs:
                continue
            if any(m.get_type() != "BAD_DATA" for m in msgs):
                self._learn_partner(addr)  # the first sender of a valid (and, with signing, signed) frame
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    if "signature" in str(getattr(msg, "reason", "")).lower():
                        self.rx_bad_signature += 1
                    else:
                        self.rx_bad += 1
                    continue
                self.rx_count += 1
                handled += 1
                self._dispatch_safely(msg, at_s, addr)
        return handled

    def _learn_partner(self, addr: Any) -> None:
        if self._partner is None or (not self.keep_first_partner and addr != self._partner):
            self._partner = addr
            self._remote = addr
        elif addr != self._partner:
            self.rx_from_others += 1

    @property
    def partner(self) -> Any:
        """The address the board answers (the first sender), None before anyone spoke."""
        return self._partner

    def _dispatch_safely(self, msg: mavlink.MAVLink_message, now_s: float, addr: Any) -> None:
        try:
            self._dispatch(msg, now_s)
        except (ValueError, TypeError, ArithmeticError, KeyError, IndexError, struct.error) as exc:
            self.rx_errors += 1  # a malformed field must never stop the board's loop
            self.last_rx_error = f"{msg.get_type()} from {addr[0]}:{addr[1]}: {exc}"

    def step(self, now_s: float, truth: PlantTruth, *, send: bool = True) -> None:
        """Advance the board to ``now_s`` with the plant's truth and send what is due (``send=False``: queue
        it for the next ``flush``, as the pipelined lockstep does)."""
        self._now_s = now_s
        self._truth = truth
        if self._reboot_until_s is not None:
            if now_s < self._reboot_until_s:
                return
            self._boot_s = self._reboot_until_s
            self._reboot_until_s = None
            self._boot_params()
            for s in self._streams.values():
                s.next_due_s = now_s
            self._streams_due_s = -math.inf
        self._sense_and_estimate(now_s, truth)
        if self.kill_engaged:
            if self._kill_since_s is None:
                self._kill_since_s = now_s
                self._say(MAV_SEVERITY_CRITICAL, "Kill switch engaged")
            elif self.armed and now_s - self._kill_since_s >= self.params.get("COM_KILL_DISARM", 5.0):
                self._disarm_now("Disarmed by kill switch")
        else:
            self._kill_since_s = None
        self._step_board(now_s, truth)
        if now_s >= self._streams_due_s - 1e-9:  # else no stream is due (the earliest is later): nothing to look at
            due = math.inf
            for s in self._streams.values():
                if s.interval_s is not None:
                    if now_s >= s.next_due_s - 1e-9:
                        msg = s.build(now_s)
                        if msg is not None:
                            self._queue(msg)
                        nxt = s.next_due_s + s.interval_s
                        s.next_due_s = nxt if nxt > now_s else now_s + s.interval_s
                    if s.next_due_s < due:  # noqa: PLR1730 (a comparison, not a call to min, on the per-step path)
                        due = s.next_due_s
            self._streams_due_s = due
        if send:
            self.flush()

    def _sense_and_estimate(self, now_s: float, truth: PlantTruth) -> None:
        """The IMU integrates the truth since the last step; the EKF gets that sample and nothing else of the
        truth. EKF2 parameters changed by PARAM_SET take effect here."""
        if self._ekf_params_version != self.params.version:
            self.ekf.params = EkfParams.from_params(self.params)
            self._ekf_params_version = self.params.version
        prev, prev_s = self._prev_truth, self._prev_step_s
        self._prev_truth, self._prev_step_s = truth, now_s
        sample = None
        if prev is not None and prev_s is not None and 0.0 < now_s - prev_s <= IMU_MAX_DT_S:
            sample = self.imu.sample(prev, truth, now_s, now_s - prev_s)
        self.last_imu = sample
        self.ekf.at_rest = sample is not None and not self.armed and self.landed() and _imu_still(sample)
        self.ekf.step(now_s, sample)
        self._update_land_detector(now_s)

    def _lndmc_params(self) -> tuple[float, float, float]:
        """(LNDMC_Z_VEL_MAX, LNDMC_XY_VEL_MAX, LNDMC_TRIG_TIME), read again only when a parameter changed: the
        land detectors read them every step (FC2's ground contact too)."""
        p = self.params
        if self._lndmc_version != p.version:
            self._lndmc_version = p.version
            self._lndmc = (
                p.get("LNDMC_Z_VEL_MAX", LNDMC_Z_VEL_MAX_M_S),
                p.get("LNDMC_XY_VEL_MAX", LNDMC_XY_VEL_MAX_M_S),
                p.get("LNDMC_TRIG_TIME", LNDMC_TRIG_TIME_S),
            )
        return self._lndmc

    def _update_land_detector(self, now_s: float) -> None:
        """PX4's multicopter land detector as a board that commands no thrust of its own sees it (FC1: its
        outputs are actuator sets, so the detector's throttle is always low): landed while disarmed; armed,
        in the air as soon as its estimate moves (LNDMC_Z_VEL_MAX, LNDMC_XY_VEL_MAX), landed again once it has
        been still for LNDMC_TRIG_TIME. FC2 overrides ``landed`` with its own detector."""
        if not self.armed:
            self._land_detected = True
            self._still_since_s = None
            return
        v = self.ekf.vel_ned_m_s
        z_max, xy_max, trig_s = self._lndmc_params()
        still = abs(v[2]) <= z_max and math.hypot(v[0], v[1]) <= xy_max
        if not still:
            self._land_detected = False
            self._still_since_s = None
        elif self._still_since_s is None:
            self._still_since_s = now_s
        elif now_s - self._still_since_s >= trig_s:
            self._land_detected = True

    def discard_queued(self) -> None:
        """Drop what was queued for the next ``flush`` (the sim's daemon is down: nobody would read it)."""
        self._out.clear()

    def flush(self) -> None:
        """Send the queued messages, bundled into datagrams (dropped while the link is down)."""
        out = self._out
        if not out:
            return
        if not self.link_up or self._remote is None or self._reboot_until_s is not None or self._sock is None:
            out.clear()
            return
        chunk: list[bytes] = []
        size = 0
        for buf in out:
            if size + len(buf) > _DATAGRAM_MAX and chunk:
                self._sendto(b"".join(chunk))
                chunk, size = [], 0
            chunk.append(buf)
            size += len(buf)
        if chunk:
            self._sendto(b"".join(chunk))
        out.clear()

    def _boot_params(self) -> None:
        """What PX4's startup does with the parameters: rcS resets them (SYS_AUTOCONFIG set; on a SITL, a
        SYS_AUTOSTART other than its airframe), then every reboot-required value is in force."""
        p = self.params
        p.apply_at_boot()
        if (
            self.board_kind is BoardKind.SITL
            and "SYS_AUTOSTART" in p
            and int(p.get("SYS_AUTOSTART", 0)) != (self.sitl_airframe)
        ):
            self.console_log.append(f"SYS_AUTOSTART {int(p.get('SYS_AUTOSTART', 0))} is not this SITL's airframe:"
                                    " parameters reset")  # fmt: skip
            p.reset_to_defaults(lambda n: n.startswith(_RESET_KEEP_SITL))
            p.set("SYS_AUTOSTART", self.sitl_airframe)
            p.apply_at_boot()
        elif int(p.get("SYS_AUTOCONFIG", 0)) > 0:
            self.console_log.append("SYS_AUTOCONFIG: parameters reset")
            p.reset_to_defaults(lambda n: n.startswith(_RESET_KEEP_BOARD))
            p.set("SYS_AUTOCONFIG", 0)
            p.apply_at_boot()
        sysid = int(p.get("MAV_SYS_ID", self.system_id))
        if "MAV_SYS_ID" in p and 1 <= sysid <= 250 and sysid != self.system_id:
            self.system_id = sysid  # MAV_SYS_ID acts at boot
            self._mav.srcSystem = sysid

    # ================================================================ hooks for the boards
    def _step_board(self, now_s: float, truth: PlantTruth) -> None:
        """Board-specific update, before telemetry."""

    def _on_reboot(self) -> None:
        """Board-specific state to clear on reboot."""

    def _handle_board_message(self, msg: mavlink.MAVLink_message, now_s: float) -> bool:
        """Handle a message the base does not know; True when handled."""
        return False

    def _handle_board_command(self, msg: mavlink.MAVLink_command_long_message, now_s: float) -> int | None:
        """Handle a COMMAND_LONG the base does not know; returns the MAV_RESULT or None if unknown."""
        return None

    def landed(self) -> bool:
        """The board's land detector (base: ``_update_land_detector``'s, on the estimate)."""
        return True if not self.armed else self._land_detected  # PX4: "When not armed, consider to be landed"

    def _arming_checks(self) -> str | None:
        """The first failing preflight check, as PX4's STATUSTEXT, or None when arming may proceed."""
        if self.terminated:
            return "Preflight Fail: flight termination active"
        if self.kill_engaged:
            return "Preflight Fail: kill switch engaged"
        if not self.ekf.navigating:
            return "Preflight Fail: ekf2 not navigating, no position"
        p = self.params
        yaw_source = int(p.get("EKF2_EV_CTRL", 11)) & 8 or int(p.get("EKF2_MAG_TYPE", 5)) != 5
        if not self.ekf.heading_ok or not yaw_source:  # FRD world, or neither vision yaw nor a magnetometer
            return "Preflight Fail: heading estimate not stable"
        if not self.ekf.origin_set:
            return "Preflight Fail: No valid home position (geofence)"
        return None

    def _on_armed(self, now_s: float) -> None:
        """Called when arming succeeded."""

    def _load(self) -> float:
        """0..1 electrical load for the battery sag."""
        return 0.0

    # ================================================================ internals
    def _add_stream(
        self,
        msg_id: int,
        default_interval_s: float | None,
        build: Callable[[float], mavlink.MAVLink_message | bytes | None],
        *,
        on_at_boot: bool = True,
    ) -> None:
        boot = default_interval_s if on_at_boot else None
        self._streams[msg_id] = _Stream(default_interval_s, boot, boot, self._now_s, build)
        self._streams_due_s = -math.inf

    def _sendto(self, data: bytes) -> None:
        assert self._remote is not None
        assert self._sock is not None
        try:
            self._sock.sendto(data, self._remote)
        except OSError:
            self.send_errors += 1

    @property
    def _fast_tx(self) -> bool:
        """Telemetry may be framed by TxFrame (unsigned MAVLink 2; pymavlink frames it when signing is on)."""
        return _FAST_CODEC and not self._mav.signing.sign_outgoing

    def _queue(self, msg: mavlink.MAVLink_message | bytes) -> None:
        """Queue a message, or a frame a TxFrame built just now (at the current sequence number)."""
        mav = self._mav
        self._out.append(msg if isinstance(msg, bytes) else fast_pack(msg, mav))
        mav.seq = (mav.seq + 1) & 0xFF

    def _say(self, severity: int, text: str) -> None:
        self.sent_statustexts.append(text)
        self._queue(mavlink.MAVLink_statustext_message(severity, text[:50].encode()))

    def _ack(self, msg: mavlink.MAVLink_command_long_message, result: int) -> None:
        if self._fast_tx:
            self._queue(
                TX_COMMAND_ACK.frame(self._mav, msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
            )
            return
        self._queue(
            mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        )

    def _for_us(self, target_system: int) -> bool:
        return target_system in (0, self.system_id)

    def _dispatch(self, msg: mavlink.MAVLink_message, now_s: float) -> None:
        mid = msg.get_msgId()
        if mid == mavlink.MAVLINK_MSG_ID_ODOMETRY:
            self._on_odometry(msg, now_s)
        elif mid == mavlink.MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE:
            self._on_vpe(msg, now_s)
        elif mid == mavlink.MAVLINK_MSG_ID_ATT_POS_MOCAP:
            self.ekf.ignore_att_pos_mocap()
        elif mid == mavlink.MAVLINK_MSG_ID_TIMESYNC:
            self._on_timesync(msg, now_s)
        elif mid == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
            if self._for_us(msg.target_system):
                self._on_command(msg, now_s)
        elif mid == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if self._for_us(msg.target_system):
                n = len(self.params)
                for i, e in enumerate(self.params.entries()):
                    self._queue_param(e, i, n)
        elif mid == mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if self._for_us(msg.target_system):
                self._on_param_read(msg)
        elif mid == mavlink.MAVLINK_MSG_ID_PARAM_SET:
            if self._for_us(msg.target_system):
                self._on_param_set(msg)
        elif mid == mavlink.MAVLINK_MSG_ID_SET_GPS_GLOBAL_ORIGIN:
            if self._for_us(msg.target_system):
                self._on_origin(msg, now_s)
        elif mid == mavlink.MAVLINK_MSG_ID_STATUSTEXT:
            self.statustexts.append(msg.text)
        elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.get_srcComponent() == MAV_COMP_ID_ONBOARD_COMPUTER:
                # the companion's custom_mode is its flight state (SPEC section 3): the runner records it
                self.companion_custom_mode = int(msg.custom_mode)
                self.companion_heartbeats += 1
        else:
            self._handle_board_message(msg, now_s)

    # --- external vision ---
    def _sample_time_s(self, time_usec: int, now_s: float) -> float:
        if not self.timesync.converged or time_usec <= 0:
            return now_s
        board_ns = self.timesync.remote_us_to_board_ns(time_usec)
        t = self._boot_s + board_ns / 1e9
        return min(t, now_s)

    def _ev_params(self) -> tuple[bool, float]:
        """(EKF2_EV_CTRL has bit 0 or 1, EKF2_EV_QMIN), read again when the parameters change: the ODOMETRY
        path reads both per message (100 Hz), two ParamStore lookups each."""
        version = self.params.version
        if self._ev_version != version:
            self._ev = (bool(int(self.params.get("EKF2_EV_CTRL", 11)) & 3), self.params.get("EKF2_EV_QMIN", 0.0))
            self._ev_version = version
        return self._ev

    def _ev_enabled(self) -> bool:
        """EKF2_EV_CTRL bits 0/1 (horizontal/vertical position): without them EKF2 ignores vision."""
        if self._ev_params()[0]:
            return True
        self.ekf.counters.drops["ev_ctrl_off"] = self.ekf.counters.drops.get("ev_ctrl_off", 0) + 1
        return False

    def _on_odometry(self, msg: mavlink.MAVLink_odometry_message, now_s: float) -> None:
        if not self._ev_enabled():
            return
        if msg.quality < self._ev_params()[1]:  # EKF2_EV_QMIN; -1 ("failed") never passes the default 0
            d = self.ekf.counters.drops
            d["low_quality"] = d.get("low_quality", 0) + 1
            return
        q = msg.q
        cov = msg.pose_covariance  # upper triangle of x y z roll pitch yaw: 0, 6, 11 = x, y, z; 20 = yaw
        self.ekf.on_vision(
            now_s,
            self._sample_time_s(msg.time_usec, now_s),
            pos_ned_m=(msg.x, msg.y, msg.z),
            q_wxyz=(q[0], q[1], q[2], q[3]),
            frame_id=msg.frame_id,
            reset_counter=msg.reset_counter,
            estimator_type=msg.estimator_type,
            pos_var_m2=None if math.isnan(cov[0]) else (cov[0], cov[6], cov[11]),
            yaw_var_rad2=None if math.isnan(cov[0]) else cov[20],
        )

    def _on_vpe(self, msg: mavlink.MAVLink_vision_position_estimate_message, now_s: float) -> None:
        if not self._ev_enabled():
            return
        cov = msg.covariance
        self.ekf.on_vision(
            now_s,
            self._sample_time_s(msg.usec, now_s),
            pos_ned_m=(msg.x, msg.y, msg.z),
            q_wxyz=None,
            frame_id=MAV_FRAME_LOCAL_NED,
            reset_counter=msg.reset_counter,
            estimator_type=MAV_ESTIMATOR_TYPE_VISION,
            yaw_rad=msg.yaw,
            pos_var_m2=None if math.isnan(cov[0]) else (cov[0], cov[6], cov[11]),
            yaw_var_rad2=None if math.isnan(cov[0]) else cov[20],
        )

    def _on_origin(self, msg: mavlink.MAVLink_set_gps_global_origin_message, now_s: float) -> None:
        self.ekf.set_origin(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        self._queue(
            mavlink.MAVLink_gps_global_origin_message(
                msg.latitude, msg.longitude, msg.altitude, int((now_s - self._boot_s) * 1e6)
            )
        )

    # --- timesync ---
    def _on_timesync(self, msg: mavlink.MAVLink_timesync_message, now_s: float) -> None:
        board_ns = round((now_s - self._boot_s) * 1e9)
        if msg.tc1 == 0:  # a request from the other side: answer it like PX4 does
            self._queue(mavlink.MAVLink_timesync_message(board_ns, msg.ts1))
        else:
            self.timesync.on_reply(msg.tc1, msg.ts1, board_ns)

    # --- parameters ---
    def _queue_param(self, e: ParamEntry, index: int, count: int) -> None:
        self._queue(mavlink.MAVLink_param_value_message(e.name.encode(), encode_bytewise(e), e.type_id, count, index))

    def _on_param_read(self, msg: mavlink.MAVLink_param_request_read_message) -> None:
        name = _param_name(msg.param_id)
        if msg.param_index >= 0:
            e = self.params.by_index(msg.param_index)
        else:
            e = self.params.entry(name)
        if e is not None:
            self._queue_param(e, self.params.index_of(e.name), len(self.params))
        elif msg.param_index >= 0:
            self.console_log.append(f"ERROR [mavlink] Unknown param index: {msg.param_index}")
            self._param_error(msg, "", msg.param_index)
        else:
            self.console_log.append(f"ERROR [mavlink] Unknown param name: {name}")
            self._param_error(msg, name, -1)

    def _param_error(self, msg: mavlink.MAVLink_message, name: str, index: int) -> None:
        """PX4 main (PX4-Autopilot#25699): PARAM_ERROR DOES_NOT_EXIST to the asker; v1.15/v1.16: nothing."""
        if self.param_error:
            self._queue(
                mavlink.MAVLink_param_error_message(
                    msg.get_srcSystem(), msg.get_srcComponent(), name.encode(), index, MAV_PARAM_ERROR_DOES_NOT_EXIST
                )
            )

    def _on_param_set(self, msg: mavlink.MAVLink_param_set_message) -> None:
        name = _param_name(msg.param_id)
        old = self.params.entry(name)
        if old is None:
            self.console_log.append(f"ERROR [mavlink] unknown param: {name}")  # PX4_ERR: the console, not MAVLink
            self._param_error(msg, name, -1)
            return
        new = self.params.set(name, decode_bytewise(msg.param_value, old.type_id))
        if new is not None:
            self._queue_param(new, self.params.index_of(name), len(self.params))

    # --- commands ---
    def _on_command(self, msg: mavlink.MAVLink_command_long_message, now_s: float) -> None:
        cmd = msg.command
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            self._ack(msg, self._on_arm_disarm(msg.param1, msg.param2, now_s))
        elif cmd == MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if round(msg.param1) != 1:
                self._ack(msg, MAV_RESULT_UNSUPPORTED)
            elif self.armed:
                self._say(MAV_SEVERITY_CRITICAL, "Reboot denied: vehicle armed")
                self._ack(msg, MAV_RESULT_DENIED)
            else:
                self._ack(msg, MAV_RESULT_ACCEPTED)
                self.flush()
                self.reboot(now_s)
        elif cmd == MAV_CMD_DO_FLIGHTTERMINATION:
            if msg.param1 > 0.5:
                self.terminated = True  # latches until reboot, as on PX4
                self._say(MAV_SEVERITY_CRITICAL, "Flight termination active")
            self._ack(msg, MAV_RESULT_ACCEPTED)
        elif cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(msg, self._on_set_interval(int(msg.param1), msg.param2, now_s))
        elif cmd in (MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            if cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES or int(msg.param1) == MSG_ID_AUTOPILOT_VERSION:
                self._ack(msg, MAV_RESULT_ACCEPTED)
                self._queue(self._msg_autopilot_version())
            elif int(msg.param1) in self._streams:
                self._ack(msg, MAV_RESULT_ACCEPTED)
                one = self._streams[int(msg.param1)].build(now_s)
                if one is not None:
                    self._queue(one)
            else:
                self._ack(msg, MAV_RESULT_UNSUPPORTED)
        else:
            result = self._handle_board_command(msg, now_s)
            self._ack(msg, MAV_RESULT_UNSUPPORTED if result is None else result)

    def _on_set_interval(self, msg_id: int, interval_us: float, now_s: float) -> int:
        s = self._streams.get(msg_id)
        if s is None:
            return MAV_RESULT_UNSUPPORTED
        if interval_us == 0:
            s.interval_s = s.default_interval_s
        elif interval_us < 0:
            s.interval_s = None
        else:
            s.interval_s = max(interval_us / 1e6, 0.001)
        s.next_due_s = now_s
        self._streams_due_s = -math.inf
        return MAV_RESULT_ACCEPTED

    def _on_arm_disarm(self, param1: float, param2: float, now_s: float) -> int:
        forced = round(param2) == FORCE_MAGIC
        if param1 >= 0.5:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            reason = self._arming_checks()  # force-arm still runs them (SPEC section 3)
            if reason is not None:
                self._say(MAV_SEVERITY_CRITICAL, reason)
                return MAV_RESULT_DENIED
            self.armed = True
            self._on_armed(now_s)
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not forced and not self.landed():
            self._say(MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return MAV_RESULT_DENIED
        self._disarm_now("Disarmed by external command" if not forced else "Disarmed by force")
        return MAV_RESULT_ACCEPTED

    def _disarm_now(self, why: str) -> None:
        if self.armed:
            self.armed = False
            self._say(MAV_SEVERITY_INFO, why)

    # --- telemetry builders ---
    def _base_mode(self) -> int:
        m = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        return m | MAV_MODE_FLAG_SAFETY_ARMED if self.armed else m

    def _system_status(self) -> int:
        return MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY

    def _msg_heartbeat(self, now_s: float) -> mavlink.MAVLink_message:
        return mavlink.MAVLink_heartbeat_message(
            int(self.params.get("MAV_TYPE", self.mav_type)),
            MAV_AUTOPILOT_PX4,
            self._base_mode(),
            self.custom_main_mode << 16,
            self._system_status(),
            3,
        )

    def _msg_timesync(self, now_s: float) -> mavlink.MAVLink_message | bytes:
        board_ns = round((now_s - self._boot_s) * 1e9)
        ts1 = self.timesync.request(board_ns)
        if self._fast_tx:
            return TX_TIMESYNC.frame(self._mav, 0, ts1)
        return mavlink.MAVLink_timesync_message(0, ts1)

    def _msg_attitude(self, now_s: float) -> mavlink.MAVLink_message | bytes | None:
        if not self.ekf.attitude_valid:
            return None  # PX4 publishes an attitude once EKF2 has aligned its tilt
        r, p, y = self.ekf.euler_rad()
        w = self.ekf.rates_frd_rad_s
        if self._fast_tx:
            return TX_ATTITUDE.frame(self._mav, self.time_boot_ms(now_s), r, p, y, w[0], w[1], w[2])
        return mavlink.MAVLink_attitude_message(self.time_boot_ms(now_s), r, p, y, w[0], w[1], w[2])

    def _msg_local_position(self, now_s: float) -> mavlink.MAVLink_message | bytes | None:
        """Sent whenever the estimator runs, valid or not: PX4 streams LOCAL_POSITION_NED on every update since
        v1.14 (PX4-Autopilot#20389); the message has no validity field, ESTIMATOR_STATUS carries it."""
        ekf = self.ekf
        if self._truth is None:
            return None
        p = ekf.pos_ned_m
        v = ekf.vel_ned_m_s
        if self._fast_tx:
            return TX_LOCAL_POSITION_NED.frame(self._mav, self.time_boot_ms(now_s), p[0], p[1], p[2], v[0], v[1], v[2])
        return mavlink.MAVLink_local_position_ned_message(self.time_boot_ms(now_s), p[0], p[1], p[2], v[0], v[1], v[2])

    def _msg_estimator_status(self, now_s: float) -> mavlink.MAVLink_message | None:
        """EKF2's solution flags (Ekf::get_ekf_soln_status) from the estimator's ``status()``."""
        if self._truth is None:
            return None
        st = self.ekf.status()
        flags = ESTIMATOR_ATTITUDE if st.attitude_valid else 0
        if st.xy_valid:
            flags |= ESTIMATOR_VELOCITY_HORIZ | ESTIMATOR_POS_HORIZ_REL
            flags |= ESTIMATOR_POS_HORIZ_ABS if self.ekf.origin_set else 0
        else:
            flags |= ESTIMATOR_CONST_POS_MODE
        flags |= ESTIMATOR_VELOCITY_VERT if st.z_valid else 0
        flags |= ESTIMATOR_POS_VERT_ABS | ESTIMATOR_PRED_POS_HORIZ_REL if st.fusing_vision else 0
        return mavlink.MAVLink_estimator_status_message(
            int((now_s - self._boot_s) * 1e6), flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        )

    def battery_voltage_v(self, now_s: float) -> float:
        return self.battery.voltage_v(now_s - self._boot_s, self._load())

    def _msg_sys_status(self, now_s: float) -> mavlink.MAVLink_message | bytes:
        v = self.battery_voltage_v(now_s)
        if self._fast_tx:  # wire order: present, enabled, health, load, voltage, current, drop rate, the four
            # error counts, battery remaining, the three extended sensor sets (0, as the message's defaults)
            return TX_SYS_STATUS.frame(
                self._mav, 0, 0, 0, 100, round(v * 1000), -1, 0, 0, 0, 0, 0, 0, self.battery.remaining_pct(v), 0, 0, 0
            )
        return mavlink.MAVLink_sys_status_message(
            0, 0, 0, 100, round(v * 1000), -1, self.battery.remaining_pct(v), 0, 0, 0, 0, 0, 0
        )

    def _msg_battery(self, now_s: float) -> mavlink.MAVLink_message:
        v = self.battery_voltage_v(now_s)
        cells = [65535] * 10
        cells[0] = min(65534, round(v * 1000))
        return mavlink.MAVLink_battery_status_message(0, 0, 0, 32767, cells, -1, -1, -1, self.battery.remaining_pct(v))

    def _msg_origin(self, now_s: float) -> mavlink.MAVLink_message | None:
        lla = self.ekf.origin_lla
        if lla is None:
            return None  # PX4 streams GPS_GLOBAL_ORIGIN (1 Hz in onboard mode) only once it has one
        return mavlink.MAVLink_gps_global_origin_message(
            round(lla[0] * 1e7), round(lla[1] * 1e7), round(lla[2] * 1000), int((now_s - self._boot_s) * 1e6)
        )

    def _msg_autopilot_version(self) -> mavlink.MAVLink_message:
        if self.board_kind is BoardKind.SITL:
            board_version, vendor, product = PX4_SITL_BOARD_VERSION, 0, 0
        elif self.board_kind is BoardKind.PIXHAWK_6X:
            board_version, vendor, product = PIXHAWK_6X_PRODUCT_ID, PIXHAWK_6X_VENDOR_ID, PIXHAWK_6X_PRODUCT_ID
        else:
            board_version, vendor, product = 0x0011, 0x26AC, 0x0011  # a Pixhawk 1 (fmu-v2's USB ids)
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, (1 << 24) | (15 << 16), 0, 0, board_version, [0] * 8, [0] * 8, [0] * 8, vendor, product,
            self.system_id,
        )  # fmt: skip


def _imu_still(s: ImuSample) -> bool:
    """The IMU says the vehicle does not move: rates below 0.05 rad/s, specific force within 0.5 m/s^2 of g."""
    dt = s.dt_s
    a, v = s.delta_angle_frd_rad, s.delta_velocity_frd_m_s
    if a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > (0.05 * dt) ** 2:
        return False
    f = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) / dt
    return abs(f - GRAVITY_M_S2) < 0.5


def _param_name(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


def finite_or(value: float, fallback: float) -> float:
    return value if math.isfinite(value) else fallback
