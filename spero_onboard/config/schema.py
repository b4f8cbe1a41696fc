"""The daemon's whole configuration: one frozen dataclass per TOML table (SPEC section 9 plus every tunable).

Sections owned elsewhere are imported from their modules (``[mocap]`` from mocap/config.py, ``[ground]``
from ground/config.py, ``[modes]``/``[control]``/``[actuators]`` from the flight-mode core, ``[px4]`` from
px4/config.py, ``[physics]`` is core's ``VehicleParams``). The sections defined here belong to the daemon:
``[fc1]``/``[fc2]`` links, ``[rc]`` pilot inputs, ``[geofence]``, ``[preflight]``, ``[daemon]``, ``[sim]``.
The loader (loader.py) reads any of them generically; a field without a default is required.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.core.params import VehicleParams
from spero_onboard.core.ranges import Range, check_ranges
from spero_onboard.core.states import Command
from spero_onboard.errors import ConfigError
from spero_onboard.ground.config import GroundConfig
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.modes.config import ModesConfig
from spero_onboard.px4 import metadata as px4_metadata
from spero_onboard.px4.config import Px4Config
from spero_onboard.px4.params import load_params

_URL_PREFIXES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "/dev/", "COM")


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """One flight controller link ([fc1] stop-rotor board, [fc2] PX4 VTOL board)."""

    url: str  # pymavlink connection string: "/dev/ttyAMA0,921600", "udpout:127.0.0.1:14561", "tcp:..."
    system_id: int  # the FC's MAVLink system id; the daemon speaks on this link as that id, component 191
    target_component: int = 1  # the autopilot component commands are addressed to (never 0)
    baud: int = 921600  # serial only, when the url does not carry ",BAUD"
    heartbeat_timeout_s: float = 1.5  # the FC is "lost" after this long without its HEARTBEAT
    heartbeat_hz: float = 1.0  # companion HEARTBEAT rate on this link (SPEC: 1 Hz or more)
    signing_key_file: str = ""  # MAVLink 2 signing key (32 bytes raw or 64 hex characters); "" = unsigned
    command_retries: int = 5  # COMMAND_LONG resends before a command is reported failed
    command_timeout_s: float = 0.25  # wait for COMMAND_ACK before resending
    reconnect_s: float = 1.0  # wait before reopening a link that failed
    # udpin only: the board's (or its MAVLink router's) address, "HOST:PORT" or "HOST" (any port): datagrams
    # from anyone else are dropped unread (udpout's peer is its url; serial and tcp have one peer by nature)
    peer: str = ""

    def validate(self) -> list[str]:
        problems = []
        if not self.url.startswith(_URL_PREFIXES):
            problems.append(
                f"url: {self.url!r} is not a pymavlink connection string; use e.g. '/dev/ttyAMA0,921600', "
                "'udpout:127.0.0.1:14561', 'udpin:0.0.0.0:14550' or 'tcp:127.0.0.1:5760'"
            )
        else:
            problems += _url_problems(self.url)
        if self.url.startswith(("udpin:", "udp:")) and not self.peer:
            problems.append(
                f'peer: {self.url!r} listens for anyone; set peer = "HOST:PORT" (or "HOST") of the board or its '
                "MAVLink router: only its datagrams are read"
            )
        elif self.peer and not _valid_peer(self.peer):
            problems.append(f'peer: {self.peer!r} must be "HOST:PORT" or "HOST" (an IPv4 address or a name)')
        if not 1 <= self.system_id <= 255:
            problems.append(f"system_id: {self.system_id} must be 1..255 (0 would broadcast to both boards)")
        if not 1 <= self.target_component <= 255:
            problems.append(f"target_component: {self.target_component} must be 1..255 (0 is a broadcast)")
        if self.baud <= 0:
            problems.append(f"baud: {self.baud} must be > 0 (the boards use 921600)")
        if self.heartbeat_timeout_s <= 0:
            problems.append(f"heartbeat_timeout_s: {self.heartbeat_timeout_s} must be > 0 (SPEC: 1.5)")
        if self.heartbeat_hz < 1.0:
            problems.append(f"heartbeat_hz: {self.heartbeat_hz} must be >= 1 (PX4 expects 1 Hz or more)")
        if self.command_retries < 0:
            problems.append(f"command_retries: {self.command_retries} must be >= 0")
        if self.command_timeout_s <= 0:
            problems.append(f"command_timeout_s: {self.command_timeout_s} must be > 0")
        if self.reconnect_s <= 0:
            problems.append(f"reconnect_s: {self.reconnect_s} must be > 0")
        return problems + check_ranges(self, "", _LINK_RANGES, problems)


_LINK_RANGES = {
    "baud": Range(1200, 12_000_000, "baud", why="PX4's TELEM ports: 57600..3000000; the rig: 921600"),
    "heartbeat_timeout_s": Range(0.5, 10.0, "s", why="PX4 sends its HEARTBEAT at 1 Hz; SPEC: lost after 1.5 s"),
    "heartbeat_hz": Range(1.0, 50.0, "Hz"),
    "command_retries": Range(0, 20),
    "command_timeout_s": Range(0.01, 10.0, "s"),
    "reconnect_s": Range(0.05, 60.0, "s"),
}


def _valid_peer(text: str) -> bool:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, "1"
    return bool(host) and ":" not in host and port.isdigit() and 1 <= int(port) <= 65535


def _url_problems(url: str) -> list[str]:
    """A network url's host and port, a serial url's baud rate (what pymavlink would fail on at open)."""
    if url.startswith(("/dev/", "COM")):
        _, sep, baud = url.partition(",")
        if sep and not (baud.isdigit() and 1200 <= int(baud) <= 12_000_000):
            return [f"url: {url!r}: the baud rate after ',' must be 1200..12000000, e.g. '/dev/ttyAMA0,921600'"]
        return []
    _, _, address = url.partition(":")
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        return [f"url: {url!r} needs HOST:PORT with a port 1..65535 after the scheme, e.g. 'udpout:127.0.0.1:14561'"]
    return []


@dataclass(frozen=True, slots=True)
class RcConfig:
    """Pilot inputs from FC2's RC_CHANNELS: channel numbers are 1-based as in QGroundControl."""

    kill_channel: int = 5  # the same channel as PX4's RC_MAP_KILL_SW on both boards
    arm_channel: int = 6
    mode_channel: int = 7  # 3-position State Command switch
    yaw_channel: int = 4  # yaw-rate stick
    # counterbalance forward thrust in FORWARD_FLIGHT, 0..1 over [thrust_min_us, thrust_max_us]; a slider by
    # default, not the throttle stick (FC2's position mode uses that for climb rate)
    thrust_channel: int = 8
    thrust_min_us: int = 1000
    thrust_max_us: int = 2000
    kill_above_us: int = 1750  # kill engaged above this pulse width (PX4's convention)
    arm_above_us: int = 1750  # arm switch on above this
    mode_low_below_us: int = 1300  # below: the switch's low position
    mode_high_above_us: int = 1700  # above: the high position; between: the middle position
    mode_positions: tuple[Command, Command, Command] = (Command.NULL, Command.VTOL, Command.FORWARD_FLIGHT)
    yaw_center_us: int = 1500
    # the same stick as FC2's (SPEC section 5), shaped as PX4 main does (Sticks::getYawExpo): FC2's MAN_DEADZONE
    # 0.1 of the half range, then PX4's fixed 0.6 expo; checked against FC2's parameter file at start
    yaw_deadband_us: int = 50
    yaw_span_us: int = 500  # centre to full deflection
    yaw_expo: float = 0.6
    # full stick (+ = the rotor's spin direction, body +z): FC2's MPC_MAN_Y_MAX (90 deg/s), checked at start
    yaw_rate_max_rad_s: float = 1.5708
    yaw_reversed: bool = False
    valid_min_us: int = 800  # pulses outside [valid_min_us, valid_max_us] (or 0 / 65535: unused) = invalid
    valid_max_us: int = 2200
    loss_timeout_s: float = 0.5  # no valid RC_CHANNELS for this long = RC lost

    def validate(self) -> list[str]:
        problems = []
        for name in ("kill_channel", "arm_channel", "mode_channel", "yaw_channel", "thrust_channel"):
            ch = getattr(self, name)
            if not 1 <= ch <= 18:
                problems.append(f"rc.{name}: {ch} must be 1..18 (RC_CHANNELS carries 18 channels)")
        channels = [self.kill_channel, self.arm_channel, self.mode_channel, self.yaw_channel, self.thrust_channel]
        if len(set(channels)) != len(channels):
            problems.append(f"rc: kill, arm, mode, yaw and thrust channels must differ, got {channels}")
        if not self.thrust_min_us < self.thrust_max_us:
            problems.append("rc.thrust_min_us must be below rc.thrust_max_us")
        if not self.mode_low_below_us < self.mode_high_above_us:
            problems.append(
                f"rc.mode_low_below_us ({self.mode_low_below_us}) must be below rc.mode_high_above_us "
                f"({self.mode_high_above_us})"
            )
        if self.yaw_span_us <= self.yaw_deadband_us:
            problems.append("rc.yaw_span_us must exceed rc.yaw_deadband_us")
        if self.yaw_rate_max_rad_s <= 0:
            problems.append(f"rc.yaw_rate_max_rad_s: {self.yaw_rate_max_rad_s} must be > 0")
        if self.loss_timeout_s <= 0:
            problems.append(f"rc.loss_timeout_s: {self.loss_timeout_s} must be > 0")
        if not self.valid_min_us < self.valid_max_us:
            problems.append("rc.valid_min_us must be below rc.valid_max_us")
        lo, hi = self.valid_min_us, self.valid_max_us
        for name in ("kill_above_us", "arm_above_us", "mode_low_below_us", "mode_high_above_us", "yaw_center_us",
                     "thrust_min_us", "thrust_max_us"):  # fmt: skip
            v = getattr(self, name)
            if lo < hi and not lo < v < hi:
                problems.append(
                    f"rc.{name}: {v} must lie between rc.valid_min_us ({lo}) and rc.valid_max_us ({hi}): a threshold "
                    "outside the pulses the receiver sends never (or always) triggers"
                )
        return problems + check_ranges(self, "rc", _RC_RANGES, problems)


_PULSE = Range(500, 2500, "us", why="RC pulses are 1000..2000 us")
_RC_RANGES = {
    "thrust_min_us": _PULSE,
    "thrust_max_us": _PULSE,
    "kill_above_us": _PULSE,
    "arm_above_us": _PULSE,
    "mode_low_below_us": _PULSE,
    "mode_high_above_us": _PULSE,
    "yaw_center_us": _PULSE,
    "yaw_deadband_us": Range(0, 200, "us"),
    "yaw_span_us": Range(50, 1000, "us"),
    "yaw_expo": Range(0.0, 1.0, "", why="PX4's expo: 0 linear, 1 cubic"),
    "yaw_rate_max_rad_s": Range(0.0, 10.0, "rad/s", lo_open=True),
    "valid_min_us": Range(500, 1500, "us"),
    "valid_max_us": Range(1500, 2500, "us"),
    "loss_timeout_s": Range(0.0, 5.0, "s", lo_open=True, why="RC loss must be noticed within seconds"),
}


@dataclass(frozen=True, slots=True)
class GeofenceConfig:
    """The room's box in the mocap NED frame (x north = room x, y east = room -y, z down = room -z)."""

    enabled: bool = True
    min_ned_m: tuple[float, float, float] = (-4.0, -4.0, -3.0)
    max_ned_m: tuple[float, float, float] = (4.0, 4.0, 0.5)
    kill_margin_m: float = 1.0  # this far outside the box (any axis) is "far outside"
    far_outside_action: Literal["kill", "warn"] = "kill"

    def validate(self) -> list[str]:
        problems = []
        for axis, lo, hi in zip("xyz", self.min_ned_m, self.max_ned_m, strict=True):
            if math.isfinite(lo) and math.isfinite(hi) and not lo < hi:
                problems.append(f"geofence: min_ned_m {axis} ({lo}) must be below max_ned_m {axis} ({hi})")
        if self.kill_margin_m < 0:
            problems.append(f"geofence.kill_margin_m: {self.kill_margin_m} must be >= 0")
        return problems + check_ranges(self, "geofence", _GEOFENCE_RANGES, problems)


_ROOM = Range(-100.0, 100.0, "m", why="a box in the mocap room's NED frame")
_GEOFENCE_RANGES = {"min_ned_m": _ROOM, "max_ned_m": _ROOM, "kill_margin_m": Range(0.0, 20.0, "m")}


@dataclass(frozen=True, slots=True)
class PreflightConfig:
    """SPEC section 10's go/no-go limits."""

    fc1_min_battery_v: float = 14.0  # 4S at 3.5 V per cell
    fc2_min_battery_v: float = 14.0
    mocap_min_rate_hz: float = 40.0
    mocap_max_latency_s: float = 0.05  # capture to now, of the newest sample
    rpm_max_age_s: float = 0.5  # RAW_RPM older than this is stale (a no-go)
    # FC2's EXTENDED_SYS_STATE (landed, VTOL state) older than this is stale: a no-go, and "landed" unknown
    # (= airborne for every decision that could stop a rotor). PX4 streams it at 1 Hz (5 Hz in onboard mode)
    ext_state_max_age_s: float = 2.0
    max_overrun_fraction: float = 0.05  # share of recent ticks that overran
    require_params: bool = True  # essential PX4 parameters must match the shipped files
    param_timeout_s: float = 5.0  # reading the parameters over the link

    def validate(self) -> list[str]:
        problems = []
        if self.mocap_min_rate_hz <= 0:
            problems.append(f"preflight.mocap_min_rate_hz: {self.mocap_min_rate_hz} must be > 0")
        if self.mocap_max_latency_s <= 0:
            problems.append(f"preflight.mocap_max_latency_s: {self.mocap_max_latency_s} must be > 0")
        if self.rpm_max_age_s <= 0:
            problems.append(f"preflight.rpm_max_age_s: {self.rpm_max_age_s} must be > 0")
        if not 0 <= self.max_overrun_fraction <= 1:
            problems.append(f"preflight.max_overrun_fraction: {self.max_overrun_fraction} must be in [0, 1]")
        if self.param_timeout_s <= 0:
            problems.append(f"preflight.param_timeout_s: {self.param_timeout_s} must be > 0")
        return problems + check_ranges(self, "preflight", _PREFLIGHT_RANGES, problems)


_BATTERY = Range(0.0, 60.0, "V", why="a 12S pack is 50 V")
_PREFLIGHT_RANGES = {
    "fc1_min_battery_v": _BATTERY,
    "fc2_min_battery_v": _BATTERY,
    "mocap_min_rate_hz": Range(0.0, 1000.0, "Hz", lo_open=True),
    "mocap_max_latency_s": Range(0.0, 1.0, "s", lo_open=True),
    "rpm_max_age_s": Range(0.0, 5.0, "s", lo_open=True),
    "ext_state_max_age_s": Range(0.0, 10.0, "s", lo_open=True, why="PX4 sends EXTENDED_SYS_STATE at 1 Hz or more"),
    "max_overrun_fraction": Range(0.0, 1.0),
    "param_timeout_s": Range(0.0, 300.0, "s", lo_open=True),
}


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    """The process itself (the tick rate is control.loop_hz)."""

    dry_run: bool = False  # compute and log every actuator value, send none, never arm
    state_file: str = "/var/lib/spero-onboard/state.json"  # last flight state, for a restart
    log_dir: str = "/var/log/spero-onboard"
    props_off_confirmed: bool = False  # `actuators test` refuses unless the props are off on both boards
    # on start the core commands nothing until both boards' state is read (at once when it is); it waits at most
    # settle_s + 5 s for it (app/core.py SETTLE_MAX_WAIT_S), then resumes with what it knows
    settle_s: float = 0.5
    telemetry_hz: float = 10.0  # NAMED_VALUE_FLOAT and ground telemetry
    rpm_hz: float = 50.0  # RAW_RPM rate requested from FC1 with SET_MESSAGE_INTERVAL

    def validate(self) -> list[str]:
        problems = []
        if self.settle_s < 0:
            problems.append(f"daemon.settle_s: {self.settle_s} must be >= 0")
        if self.telemetry_hz <= 0:
            problems.append(f"daemon.telemetry_hz: {self.telemetry_hz} must be > 0")
        if not 0 < self.rpm_hz <= 500:
            problems.append(f"daemon.rpm_hz: {self.rpm_hz} must be in (0, 500]")
        return problems + check_ranges(self, "daemon", _DAEMON_RANGES, problems)


_DAEMON_RANGES = {
    "settle_s": Range(0.0, 10.0, "s", why="a restarted daemon listens this long before it commands"),
    "telemetry_hz": Range(0.0, 100.0, "Hz", lo_open=True),
    "rpm_hz": Range(0.0, 500.0, "Hz", lo_open=True),
}


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Only under the sim: ``lockstep = "127.0.0.1:PORT"`` takes the ticks from the sim (ARCHITECTURE.md)."""

    lockstep: str = ""

    def lockstep_address(self) -> tuple[str, int] | None:
        if not self.lockstep:
            return None
        host, _, port = self.lockstep.rpartition(":")
        return host, int(port)

    def validate(self) -> list[str]:
        if not self.lockstep:
            return []
        host, sep, port = self.lockstep.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            return [f"sim.lockstep: {self.lockstep!r} must be 'HOST:PORT', e.g. '127.0.0.1:45000'"]
        if not (host == "localhost" or host.startswith("127.")):
            return [
                f"sim.lockstep: {self.lockstep!r}: the daemon takes its clock from whoever sends to this port, so it "
                "listens on loopback only (e.g. '127.0.0.1:45000'); a rig's config has no [sim] table"
            ]
        return []


@dataclass(frozen=True, slots=True)
class Config:
    """The whole file. ``[mocap]``, ``[fc1]`` and ``[fc2]`` are required; ``[ground]``/``[sim]`` absent = off."""

    mocap: MocapConfig
    fc1: LinkConfig
    fc2: LinkConfig
    vehicle: str = "spero1"  # names the zenoh key space spero/<vehicle>/...
    ground: GroundConfig | None = None
    modes: ModesConfig = field(default_factory=ModesConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    actuators: ActuatorConfig = field(default_factory=ActuatorConfig)
    px4: Px4Config = field(default_factory=Px4Config)
    rc: RcConfig = field(default_factory=RcConfig)
    geofence: GeofenceConfig = field(default_factory=GeofenceConfig)
    preflight: PreflightConfig = field(default_factory=PreflightConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)
    physics: VehicleParams = field(default_factory=VehicleParams)
    sim: SimConfig | None = None

    def validate(self) -> list[str]:
        problems = []
        if not self.vehicle or not self.vehicle.replace("_", "").replace("-", "").isalnum():
            problems.append(f"vehicle: {self.vehicle!r} must be letters, digits, '-' or '_' (a zenoh key chunk)")
        if self.fc1.system_id == self.fc2.system_id:
            problems.append(
                f"fc1.system_id and fc2.system_id are both {self.fc1.system_id}: each board needs its own id "
                "(SPEC: FC1 = 1, FC2 = 2)"
            )
        if self.fc1.url == self.fc2.url:
            problems.append(f"fc1.url and fc2.url are both {self.fc1.url!r}: each board has its own link")
        loop_hz = self.control.loop_hz
        if 10.0 <= loop_hz <= 1000.0 and self.daemon.telemetry_hz > loop_hz:  # (a bad loop_hz is named already)
            problems.append(
                f"daemon.telemetry_hz: {self.daemon.telemetry_hz:g} is above control.loop_hz ({loop_hz:g}): telemetry "
                "goes out from the tick; set it at or below the loop rate"
            )
        rpm_period_s = 1.0 / self.daemon.rpm_hz if 0 < self.daemon.rpm_hz <= 500 else math.nan
        if self.preflight.rpm_max_age_s < 2.0 * rpm_period_s:
            problems.append(
                f"preflight.rpm_max_age_s: {self.preflight.rpm_max_age_s:g} s is shorter than two RAW_RPM periods "
                f"at daemon.rpm_hz {self.daemon.rpm_hz:g} ({2.0 * rpm_period_s:g} s): the rotor speed would read as "
                "stale; raise it or raise daemon.rpm_hz"
            )
        problems.extend(_yaw_stick_matches_fc2(self))
        p = self.physics
        try:
            drag_decel = p.rotor_drag_torque_n_m(self.control.hover_speed_rad_s) / p.i_rotor_z_kg_m2
        except (ArithmeticError, ValueError):  # values out of range: their own checks name them
            drag_decel = math.nan
        if math.isfinite(drag_decel) and self.control.rotor_decel_rad_s2 <= drag_decel:
            problems.append(
                f"control.rotor_decel_rad_s2: {self.control.rotor_decel_rad_s2:g} must exceed the rotor drag's own "
                f"deceleration at hover speed ({drag_decel:.2f} rad/s^2, SPEC section 1), or the braking torque has "
                "the wrong sign"
            )
        return problems

    def replace(self, **changes: object) -> Config:
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


#: how closely the daemon's full-stick yaw rate must equal FC2's MPC_MAN_Y_MAX (rad/s)
YAW_STICK_MATCH_TOL_RAD_S = 1e-3
#: ... its stick filter's time constant FC2's MPC_MAN_Y_TAU (s), and its dead zone FC2's MAN_DEADZONE (fraction)
YAW_STICK_TAU_TOL_S = 1e-3
YAW_DEADZONE_TOL = 2e-3  # one microsecond of the 500 us half range
#: PX4 main shapes the yaw stick with this fixed expo (Sticks::getYawExpo's default argument)
PX4_YAW_STICK_EXPO = 0.6


def _yaw_stick_matches_fc2(cfg: Config) -> list[str]:
    """The daemon's yaw target follows FC2's stick the way PX4's StickYaw does (SPEC section 5): the same shaped
    rate (MAN_DEADZONE, the expo, MPC_MAN_Y_MAX) through the same filter (MPC_MAN_Y_TAU), and the heading locked
    where the vehicle is once that rate has decayed. With a different shape the two rate feedforwards differ
    while the stick is deflected, with a different filter the two lock at different moments and then hold
    different headings, and the two yaw loops fight (the counterbalances saturate while the quads hold FC2's).
    FC2's values are its parameter file's (the preflight checks them on the board; a name the file does not set
    is PX4's default, from the metadata); an unreadable file is named by the preflight, not here."""
    try:
        specs = load_params(cfg.px4.param_file(2))
    except ConfigError:
        return []
    fc2 = {spec.name: spec.value for spec in specs}

    def board(name: str) -> float | None:
        if name in fc2:
            return fc2[name]
        meta = px4_metadata.lookup(name)
        return None if meta is None else meta.default

    problems: list[str] = []
    y_max = board("MPC_MAN_Y_MAX")
    if y_max is not None and math.isfinite(cfg.rc.yaw_rate_max_rad_s):
        want = math.radians(y_max)
        if abs(cfg.rc.yaw_rate_max_rad_s - want) > YAW_STICK_MATCH_TOL_RAD_S:
            problems.append(
                f"rc.yaw_rate_max_rad_s: {cfg.rc.yaw_rate_max_rad_s:g} rad/s, but FC2 runs MPC_MAN_Y_MAX {y_max:g} "
                f"deg/s ({want:.4f} rad/s): the daemon's yaw rate and FC2's would differ for the same stick and the "
                f"two yaw loops fight; set rc.yaw_rate_max_rad_s = {want:.4f} or change MPC_MAN_Y_MAX in the file "
                "and on the board"
            )
    tau = board("MPC_MAN_Y_TAU")
    if tau is not None and abs(cfg.control.yaw_stick_tau_s - tau) > YAW_STICK_TAU_TOL_S:
        problems.append(
            f"control.yaw_stick_tau_s: {cfg.control.yaw_stick_tau_s:g} s, but FC2 runs MPC_MAN_Y_TAU {tau:g} s: the "
            f"two would lock the heading at different moments and then hold different headings; set "
            f"control.yaw_stick_tau_s = {tau:g} or change MPC_MAN_Y_TAU in the file and on the board"
        )
    dz = board("MAN_DEADZONE")
    if dz is not None and cfg.rc.yaw_span_us > 0:
        ours = cfg.rc.yaw_deadband_us / cfg.rc.yaw_span_us
        if abs(ours - dz) > YAW_DEADZONE_TOL:
            problems.append(
                f"rc.yaw_deadband_us: {cfg.rc.yaw_deadband_us} us of rc.yaw_span_us {cfg.rc.yaw_span_us} us is "
                f"{ours:.3f} of the stick, but FC2 runs MAN_DEADZONE {dz:g}: a small stick would turn one and not "
                f"the other; set rc.yaw_deadband_us = {round(dz * cfg.rc.yaw_span_us)} or change MAN_DEADZONE"
            )
    # PX4 main has no parameter for it (a fixed 0.6); older PX4 had MPC_YAW_EXPO, which a file may still set
    expo = fc2.get("MPC_YAW_EXPO", PX4_YAW_STICK_EXPO)
    if abs(cfg.rc.yaw_expo - expo) > 1e-6:
        source = "MPC_YAW_EXPO in FC2's file" if "MPC_YAW_EXPO" in fc2 else "PX4's fixed yaw-stick expo"
        problems.append(
            f"rc.yaw_expo: {cfg.rc.yaw_expo:g}, but FC2 shapes the yaw stick with {source} {expo:g}: the two yaw "
            f"rates would differ for the same stick; set rc.yaw_expo = {expo:g}"
        )
    if cfg.control.yaw_rate_max_rad_s < cfg.rc.yaw_rate_max_rad_s - YAW_STICK_MATCH_TOL_RAD_S:
        problems.append(
            f"control.yaw_rate_max_rad_s: {cfg.control.yaw_rate_max_rad_s:g} rad/s clamps the stick below its full "
            f"deflection (rc.yaw_rate_max_rad_s {cfg.rc.yaw_rate_max_rad_s:g}): the yaw rate would lag FC2's; "
            f"raise it to at least {cfg.rc.yaw_rate_max_rad_s:g}"
        )
    return problems
