"""What an FC tells the daemon, decoded into frozen dataclasses (pure: duck-typed pymavlink messages in).

``FcTelemetry.update(msg, now_ns)`` takes any decoded MAVLink message (pymavlink's objects, or anything
with ``get_type()`` and the same attribute names) and keeps the latest of each kind with its receipt time
on the daemon's clock. Nothing here reads a clock or touches a socket.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from spero_onboard.core.frozen import fast_init
from spero_onboard.core.states import VtolMode

MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_LANDED_STATE_ON_GROUND = 1
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
RAW_RPM_MSG_ID = 339
_ABSENT: Any = object()  # ``FcTelemetry.accepts``: no such method


@dataclass(frozen=True, slots=True)
class FcHeartbeat:
    armed: bool
    type: int
    autopilot: int
    custom_mode: int
    system_status: int
    t_ns: int


@fast_init
@dataclass(frozen=True, slots=True)
class RcChannels:
    channels_us: tuple[int, ...]  # 18 channels, 1-based channel n is index n-1; 0/65535 = unused
    chancount: int
    rssi: int
    t_ns: int


@fast_init
@dataclass(frozen=True, slots=True)
class ExtendedSysState:
    vtol_state: VtolMode
    landed_state: int  # MAV_LANDED_STATE: 0 undefined, 1 on ground, 2 in air, 3 takeoff, 4 landing
    t_ns: int

    @property
    def landed(self) -> bool:
        return self.landed_state == MAV_LANDED_STATE_ON_GROUND


@fast_init
@dataclass(frozen=True, slots=True)
class LocalPositionNed:
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    time_boot_ms: int
    t_ns: int


@fast_init
@dataclass(frozen=True, slots=True)
class Attitude:
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rate_frd_rad_s: tuple[float, float, float]  # roll, pitch, yaw rates (body FRD)
    t_ns: int


@fast_init
@dataclass(frozen=True, slots=True)
class Battery:
    voltage_v: float  # NaN when the board does not know
    remaining_pct: int  # -1 unknown
    t_ns: int


@fast_init
@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: int
    t_ns: int


@fast_init
@dataclass(frozen=True, slots=True)
class RpmSample:
    speed_rad_s: float
    t_ns: int


@dataclass(slots=True)
class FcTelemetry:
    """The latest state of one FC as its messages say. Mutable (it is the link's memory), fed by ``update``."""

    system_id: int
    component_id: int = 1  # the FC's autopilot component: only its messages count (RC, arm state, kill...)
    heartbeat: FcHeartbeat | None = None
    time_boot_ms: int | None = None
    reboots: int = 0  # time_boot_ms went backwards
    rc: RcChannels | None = None
    ext_state: ExtendedSysState | None = None
    local_position: LocalPositionNed | None = None
    attitude: Attitude | None = None
    battery: Battery | None = None
    rpm: dict[int, RpmSample] = field(default_factory=dict)  # RAW_RPM index -> latest
    params: dict[str, float] = field(default_factory=dict)  # PARAM_VALUE by name
    origin_echoes: int = 0  # GPS_GLOBAL_ORIGIN received
    last_origin_ns: int | None = None
    acks: list[CommandAck] = field(default_factory=list)  # unclaimed COMMAND_ACKs (the link consumes them)
    statustexts: list[str] = field(default_factory=list)  # recent text from the board (bounded)
    ignored_other_system: int = 0  # messages from a system id other than this FC's
    ignored_other_component: int = 0  # from this FC's system id but not its autopilot component
    messages: int = 0

    def accepts(self, msg: Any) -> bool:
        """From this FC's system and autopilot component (anything without those methods counts as its own)."""
        # ``getattr`` with a default is ``hasattr`` and the lookup in one (both catch AttributeError alone)
        get_src = getattr(msg, "get_srcSystem", _ABSENT)
        src = get_src() if get_src is not _ABSENT else self.system_id
        get_comp = getattr(msg, "get_srcComponent", _ABSENT)
        comp = get_comp() if get_comp is not _ABSENT else self.component_id
        return bool(src == self.system_id and comp == self.component_id)

    def update(self, msg: Any, now_ns: int) -> str:
        """Fold ``msg`` into the state; returns its type name. Messages from other systems or components are
        counted only."""
        kind = str(msg.get_type())
        if not self.accepts(msg):
            src = msg.get_srcSystem() if hasattr(msg, "get_srcSystem") else self.system_id
            if src != self.system_id:
                self.ignored_other_system += 1
            else:
                self.ignored_other_component += 1
            return kind
        self.messages += 1
        # one dict lookup for the kind (was a chain of up to 13 string compares: RAW_RPM, the most frequent, 8th)
        fold = _FOLDS.get(kind)
        if fold is not None:
            fold(self, msg, now_ns)
        return kind

    def _heartbeat(self, msg: Any, now_ns: int) -> None:
        if int(getattr(msg, "autopilot", 0)) == 8 and int(getattr(msg, "type", 0)) == 18:
            return  # another onboard controller speaking as this system: not the FC
        self.heartbeat = FcHeartbeat(
            armed=bool(int(msg.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED),
            type=int(msg.type),
            autopilot=int(msg.autopilot),
            custom_mode=int(msg.custom_mode),
            system_status=int(msg.system_status),
            t_ns=now_ns,
        )

    def _rc_channels(self, msg: Any, now_ns: int) -> None:
        # channel by channel: a malformed message's error is its first bad channel's (20 Hz: no fast path needed)
        chans = tuple(int(getattr(msg, f"chan{i}_raw")) for i in range(1, 19))
        self.rc = RcChannels(chans, int(msg.chancount), int(msg.rssi), now_ns)
        self._boot(int(msg.time_boot_ms))

    def _extended_sys_state(self, msg: Any, now_ns: int) -> None:
        try:
            vtol = VtolMode(int(msg.vtol_state))
        except ValueError:
            vtol = VtolMode.UNDEFINED
        self.ext_state = ExtendedSysState(vtol, int(msg.landed_state), now_ns)

    def _local_position_ned(self, msg: Any, now_ns: int) -> None:
        self.local_position = LocalPositionNed(
            (float(msg.x), float(msg.y), float(msg.z)),
            (float(msg.vx), float(msg.vy), float(msg.vz)),
            int(msg.time_boot_ms),
            now_ns,
        )
        self._boot(int(msg.time_boot_ms))

    def _attitude(self, msg: Any, now_ns: int) -> None:
        self.attitude = Attitude(
            float(msg.roll),
            float(msg.pitch),
            float(msg.yaw),
            (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)),
            now_ns,
        )
        self._boot(int(msg.time_boot_ms))

    def _battery_status(self, msg: Any, now_ns: int) -> None:
        cells = [int(v) for v in msg.voltages if int(v) != 65535]
        volts = sum(cells) / 1000.0 if cells else math.nan
        self.battery = Battery(volts, int(msg.battery_remaining), now_ns)

    def _sys_status(self, msg: Any, now_ns: int) -> None:
        mv = int(msg.voltage_battery)
        if self.battery is None or math.isnan(self.battery.voltage_v) or mv != 65535:
            volts = mv / 1000.0 if mv not in (0, 65535) else math.nan
            self.battery = Battery(volts, int(msg.battery_remaining), now_ns)

    def _raw_rpm(self, msg: Any, now_ns: int) -> None:
        self.rpm[int(msg.index)] = RpmSample(float(msg.frequency) * RPM_TO_RAD_S, now_ns)

    def _param_value(self, msg: Any, now_ns: int) -> None:
        name = msg.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        self.params[str(name).rstrip("\x00")] = float(msg.param_value)

    def _gps_global_origin(self, msg: Any, now_ns: int) -> None:
        self.origin_echoes += 1
        self.last_origin_ns = now_ns

    def _command_ack(self, msg: Any, now_ns: int) -> None:
        self.acks.append(CommandAck(int(msg.command), int(msg.result), now_ns))
        del self.acks[:-32]

    def _statustext(self, msg: Any, now_ns: int) -> None:
        text = msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else str(msg.text)
        self.statustexts.append(text.rstrip("\x00"))
        del self.statustexts[:-32]

    def _boot(self, time_boot_ms: int) -> None:
        if self.time_boot_ms is not None and time_boot_ms + 1000 < self.time_boot_ms:
            self.reboots += 1
        self.time_boot_ms = time_boot_ms

    # --- derived -------------------------------------------------------------------------------
    def link_up(self, now_ns: int, timeout_s: float) -> bool:
        """Heard the FC's HEARTBEAT within ``timeout_s`` (SPEC: "lost" after 1.5 s)."""
        return self.heartbeat is not None and (now_ns - self.heartbeat.t_ns) <= timeout_s * 1e9

    @property
    def armed(self) -> bool:
        return self.heartbeat is not None and self.heartbeat.armed

    def rpm_rad_s(self, index: int, now_ns: int, max_age_s: float) -> float | None:
        sample = self.rpm.get(index)
        if sample is None or (now_ns - sample.t_ns) > max_age_s * 1e9:
            return None
        return sample.speed_rad_s

    def landed(self, now_ns: int, max_age_s: float) -> bool | None:
        """EXTENDED_SYS_STATE's landed state, None when it never came or is older than ``max_age_s``."""
        ext = self.ext_state
        if ext is None or (now_ns - ext.t_ns) > max_age_s * 1e9:
            return None
        return ext.landed

    def take_acks(self) -> list[CommandAck]:
        acks, self.acks = self.acks, []
        return acks


#: ``FcTelemetry.update``'s fold of each message type it reads (the others are counted only)
_FOLDS: dict[str, Callable[[FcTelemetry, Any, int], None]] = {
    "HEARTBEAT": FcTelemetry._heartbeat,
    "RC_CHANNELS": FcTelemetry._rc_channels,
    "EXTENDED_SYS_STATE": FcTelemetry._extended_sys_state,
    "LOCAL_POSITION_NED": FcTelemetry._local_position_ned,
    "ATTITUDE": FcTelemetry._attitude,
    "BATTERY_STATUS": FcTelemetry._battery_status,
    "SYS_STATUS": FcTelemetry._sys_status,
    "RAW_RPM": FcTelemetry._raw_rpm,
    "PARAM_VALUE": FcTelemetry._param_value,
    "GPS_GLOBAL_ORIGIN": FcTelemetry._gps_global_origin,
    "COMMAND_ACK": FcTelemetry._command_ack,
    "STATUSTEXT": FcTelemetry._statustext,
}


@dataclass(frozen=True, slots=True)
class FcStatus:
    """A snapshot of one FC for the tick, telemetry and the preflight."""

    system_id: int
    link_up: bool
    armed: bool
    landed: bool
    vtol_state: VtolMode
    battery_v: float
    heartbeat_age_s: float | None
    reboots: int


def fc_status(t: FcTelemetry, now_ns: int, timeout_s: float) -> FcStatus:
    hb_age = None if t.heartbeat is None else (now_ns - t.heartbeat.t_ns) / 1e9
    return FcStatus(
        system_id=t.system_id,
        link_up=t.link_up(now_ns, timeout_s),
        armed=t.armed,
        landed=bool(t.landed(now_ns, timeout_s)),  # unknown or stale: airborne
        vtol_state=t.ext_state.vtol_state if t.ext_state is not None else VtolMode.UNDEFINED,
        battery_v=t.battery.voltage_v if t.battery is not None else math.nan,
        heartbeat_age_s=hb_age,
        reboots=t.reboots,
    )
