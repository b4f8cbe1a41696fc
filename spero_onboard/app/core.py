"""``DaemonCore.tick(now_ns)``: one tick of the daemon, with every edge behind a small port (pure-ish).

Mocap is not read by the tick: each datagram is handled when it arrives (``on_mocap``, called by the daemon's
reader between ticks, or at the sim's ``SPAT`` mark in lockstep): recorded raw, decoded, validated by the relay
and relayed as ODOMETRY to both FCs at once. The tick reads the latest accepted pose.

Fixed order each tick (SPEC section 2, ARCHITECTURE "Lockstep"):
1. the relay's held ODOMETRY (a pose due but within 10 ms of the last send) to BOTH FCs, mocap loss
   detection, the mocap edge's housekeeping (NatNet handshake sends);
2. FC1, then FC2 (TIMESYNC answered inside the link session; telemetry decoded);
3. ground commands;
4. ModeInputs: RC mapping + ``arbitrate`` with the ground command, RC loss, rotor angle and wing flip from
   the mocap bodies, height / horizontal speed / yaw from the relay and LOCAL_POSITION_NED, yaw rate from
   FC2 ATTITUDE, landed / vtol_state from EXTENDED_SYS_STATE, preflight, geofence;
5. the flight-mode core's ``step``;
6. outputs: DO_SET_ACTUATOR to FC1 when its values change (at most at ``actuator_hz``), at once on a state
   change, and unchanged every ``ACTUATOR_KEEPALIVE_S`` (PX4 latches the values: no timeout; the command
   is tracked and retried until acknowledged) and after FC1 reboots (not in dry run), arm / disarm (force 21196 only to
   disarm; never arm in dry run), kill = force-disarm both boards repeated until they report disarmed,
   DO_VTOL_TRANSITION to FC2 when EXTENDED_SYS_STATE differs from the request, STATUSTEXT for every event,
   heartbeats with custom_mode = the state, SET_GPS_GLOBAL_ORIGIN when the origin manager says so,
   NAMED_VALUE_FLOAT and ground telemetry.

Restart without harm: until both boards' state has been read (a heartbeat from each: link up and armed;
FC2's EXTENDED_SYS_STATE: VTOL state and landed; with a board armed, FC1's RAW_RPM; all asked for at the
first tick), at most ``[daemon] settle_s`` + ``SETTLE_MAX_WAIT_S``, the core only listens — heartbeats,
ODOMETRY, TIMESYNC replies, the RAW_RPM rate request and parameter reads go out, but no actuator, arm, VTOL or
origin command — then hands the boards' real state and the persisted last state to the flight-mode core's
``resume``. The settle ends as soon as that state is known, not after a fixed time. A kill (RC, ground,
geofence) ends the settle at once: resume with what is known, and the same tick enters KILL.

Geometry (the sim's Vicon convention, sim/vicon.py and H1: all in NED / body FRD):
``q_rotor = q_vehicle ⊗ Rz(rotor_angle)`` (about body FRD z, the spin direction), and
``q_wing = q_rotor ⊗ Rx(flip)`` (about the rotor body's x axis). So the rotor angle is the z-rotation
of ``conj(q_vehicle) ⊗ q_rotor`` and the flip is the x-rotation of ``conj(q_rotor) ⊗ q_wing``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar, cast

from spero_onboard.app.geofence import FenceStatus, check_geofence
from spero_onboard.app.inputs import RcInput, RcMapper
from spero_onboard.app.lift_ff import PX4_CUSTOM_MAIN_MODE_OFFBOARD, TYPE_MASK_POS_VEL_ACC_YAW, LiftFeedforward
from spero_onboard.app.ports import InputRecorder, ModeCorePort, NullRecorder, RelayPort, StorageHealth
from spero_onboard.app.preflight import LoopHealth, Preflight, PreflightResult
from spero_onboard.app.state_file import PersistedState, StateFile
from spero_onboard.app.telemetry import DRY_RUN_NAMES, hash_number, link_values, named_values, version_number
from spero_onboard.config.schema import Config
from spero_onboard.core.messages import Event, ModeInputs, ModeOutput
from spero_onboard.core.states import Command, FlightState, FlightStates, VtolMode, VtolModes  # *s: the members, fast
from spero_onboard.errors import ProtocolError
from spero_onboard.frames.rotations import yaw_rad
from spero_onboard.ground.protocol import Decision, GroundCommand, GroundCommandKind, RcSwitches, arbitrate
from spero_onboard.links.session import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_VTOL_TRANSITION,
    MAV_STATE_ACTIVE,
    MAV_STATE_BOOT,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
    MAV_STATE_STANDBY,
    MAVLINK_MSG_ID_HEARTBEAT,
    FcSession,
)
from spero_onboard.mocap.source import MocapDecoder, MocapSource, open_decoder
from spero_onboard.mocap.types import MocapSample
from spero_onboard.modes.core import ResumeObservation
from spero_onboard.px4.origin import OriginManager
from spero_onboard.relay.odometry import odometry_fields

if TYPE_CHECKING:
    from spero_onboard.ground.link import GroundPort  # the port only; zenoh is imported when a link is opened

_events_log = logging.getLogger("spero_onboard.events")
_mocap_log = logging.getLogger("spero_onboard.mocap")
_LOG_LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "notice": logging.INFO, "warning": logging.WARNING,
               "error": logging.ERROR, "critical": logging.CRITICAL, "alert": logging.CRITICAL,
               "emergency": logging.CRITICAL}  # fmt: skip

MAV_CMD_DO_SET_MODE = 176
SETTLE_MAX_WAIT_S = 5.0  # with settle_s: the longest the core waits for both boards' state before resuming
MAVLINK_MSG_ID_EXTENDED_SYS_STATE = 245
ARM_RETRY_S = 1.0  # an arm/disarm request that did not take is repeated this often
KILL_REPEAT_S = 0.2  # force-disarm on kill repeats this often until both boards report disarmed
VTOL_RETRY_S = 1.0
GROUND_KILL_HOLD_S = 1.0  # a ground kill is held this long (the KILL state then needs arm off, command NULL)
HORIZONTAL_SPEED_MAX_AGE_S = 0.3
STATE_RETRY_S = 1.0  # a state file write that failed is tried again this often
STORAGE_CHECK_S = 0.1  # how often the flight logs' write health is looked at
ACTUATOR_KEEPALIVE_S = 1.0  # PX4 latches DO_SET_ACTUATOR values (no timeout): unchanged values are resent this often
PREFLIGHT_PERIOD_S = 0.1  # the go/no-go is evaluated at 10 Hz (it gates arming and spin-up, not the loop)
REJECTION_CHECK_S = 1.0  # the edges' rejection counters are looked at this often (``_say_rejections``)
REJECTION_EVENT_S = 10.0  # after the first, at most one "rejected" event per source this often (a flood)
#: the edges' counters of inputs refused unread or unparsed: the FC links' (links/mavlink_port.py) and the mocap's
_LINK_REJECTIONS = ("foreign_sender", "bad_crc", "bad_signature", "unsigned", "bad_data", "flood_dropped")
_MOCAP_REJECTIONS = ("foreign", "kernel_dropped", "receive_errors", "oversize", "queue_full")
_SIX_DOUBLES = struct.Struct("<6d")  # actuator values compared bit for bit (NaN = leave unchanged)
_ORIGIN_TYPES = frozenset({"HEARTBEAT", "LOCAL_POSITION_NED", "GPS_GLOBAL_ORIGIN"})  # what _origin_on_message reads
_PREFLIGHT_TYPES = frozenset({"PARAM_VALUE", "PARAM_ERROR", "AUTOPILOT_VERSION"})  # what Preflight.on_message reads
#: what handling one bad input raises (a value out of range, a field of the wrong type, float32 overflow,
#: a short buffer): contained to that input. MemoryError, RecursionError, AssertionError and the like are not.
INPUT_ERRORS: tuple[type[Exception], ...] = (ProtocolError, ValueError, TypeError, ArithmeticError, LookupError,
                                             AttributeError, struct.error)  # fmt: skip
_T = TypeVar("_T")
_GROUNDED = frozenset({FlightState.DISARMED, FlightState.ARMED})  # the heartbeat's MAV_STATE_STANDBY
_IDLE = frozenset({FlightState.DISARMED, FlightState.KILL})  # never MAV_STATE_CRITICAL for a lost input


def rotor_angle_rad(q_vehicle: tuple[float, ...], q_rotor: tuple[float, ...]) -> float:
    """Rotor relative to the vehicle about body FRD z (0 = lock angle), wrapped to (-pi, pi]."""
    # the z twist of quat_mul(quat_conj(q_vehicle), q_rotor), with only the product's w and z taken, by the same
    # operations (every tick; tests/unit/test_core_fast_paths.py checks it against that product, bit for bit)
    aw, ax, ay, az = q_vehicle[0], -q_vehicle[1], -q_vehicle[2], -q_vehicle[3]
    bw, bx, by, bz = q_rotor[0], q_rotor[1], q_rotor[2], q_rotor[3]
    w = aw * bw - ax * bx - ay * by - az * bz
    z = aw * bz + ax * by - ay * bx + az * bw
    angle = 2.0 * math.atan2(z, w)
    return math.atan2(math.sin(angle), math.cos(angle))


def wing_flip_deg(q_rotor: tuple[float, ...], q_wing: tuple[float, ...]) -> float:
    """The wing's flip relative to the rotor body about its x axis, deg in [-10, 350) (0 opposite, 190 same)."""
    # quat_mul(quat_conj(q_rotor), q_wing)'s w and x only, by the same operations (as rotor_angle_rad)
    aw, ax, ay, az = q_rotor[0], -q_rotor[1], -q_rotor[2], -q_rotor[3]
    bw, bx, by, bz = q_wing[0], q_wing[1], q_wing[2], q_wing[3]
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    deg = math.degrees(2.0 * math.atan2(x, w)) % 360.0
    return deg - 360.0 if deg >= 350.0 else deg


@dataclass(slots=True)
class TickCounters:
    ticks: int = 0
    odometry_sent: int = 0
    mocap_datagrams: int = 0  # handled by on_mocap (after the edge's filters)
    mocap_decode_errors: int = 0
    actuator_commands: int = 0
    dry_run_actuator_values: int = 0
    arm_requests: int = 0
    force_disarms: int = 0
    vtol_requests: int = 0
    origins_sent: int = 0
    events: int = 0
    ground_commands: int = 0
    ground_refused: int = 0
    settle_ticks: int = 0
    input_errors: int = 0  # inputs dropped because handling them failed (``DaemonCore._contained``)


@dataclass(slots=True)
class DaemonCore:
    cfg: Config
    mocap: MocapSource
    relay: RelayPort
    fc1: FcSession
    fc2: FcSession
    modes: ModeCorePort
    preflight: Preflight
    start_ns: int
    ground: GroundPort | None = None
    dry_run: bool = False
    recorder: InputRecorder = field(default_factory=NullRecorder)
    state_file: StateFile | None = None
    version: str = ""
    config_hash: str = ""
    wall_clock_s: Any = None  # callable returning Unix seconds (state file stamps); None = 0.0
    decoder: MocapDecoder | None = None  # the mocap source's decoder (None: built from cfg.mocap)
    loop: LoopHealth = field(default_factory=LoopHealth)
    counters: TickCounters = field(default_factory=TickCounters)
    event_log: deque[tuple[int, Event]] = field(default_factory=lambda: deque(maxlen=1000))
    # --- state ---
    resumed: bool = False
    resumed_state: FlightState | None = None
    last_output: ModeOutput | None = None
    last_inputs: ModeInputs | None = None
    last_preflight: PreflightResult = field(default_factory=lambda: PreflightResult(False, "preflight not run"))
    fence: FenceStatus | None = None
    rc_mapper: RcMapper = field(init=False)
    lift_ff: LiftFeedforward | None = field(init=False, default=None)
    _jumps_seen: int = field(init=False, default=0)  # the relay's vehicle pose jumps the offboard hold has followed
    _actuator_state: FlightState | None = field(init=False, default=None)
    origin: dict[str, OriginManager] = field(init=False)
    _persisted: PersistedState | None = None
    _both_up_ns: int | None = None
    _first_tick_ns: int | None = None
    _asked_heartbeat: bool = False
    _next_actuator_ns: int = 0
    _last_actuators: tuple[bytes, int] | None = None  # values sent (bits) and FC1's reboot count then
    _last_actuators_ns: int = 0
    _next_preflight_ns: int = 0
    _next_telemetry_ns: int = 0
    _last_arm_ns: dict[str, int] = field(default_factory=dict)
    _last_vtol_ns: int = -(10**18)
    _ground_kill_until_ns: int = -(10**18)
    _ground_override_arm: bool | None = None
    _ground_override_cmd: Command | None = None
    _arbitrated: tuple[RcInput, RcSwitches, Decision] | None = field(init=False, default=None)  # _arbitrate's last
    _last_state: FlightState | None = None
    _last_fence_key: tuple[bool, bool, bool, bool] | None = None
    _pending_events: list[Event] = field(default_factory=list)
    _telemetry_cycles: int = 0
    _navigating: dict[str, bool] = field(default_factory=dict)  # per FC: the last "EKF navigating" said
    _vtol_disagreement: tuple[VtolMode, VtolMode] | None = None  # (FC2 reports, the state requires), said once
    _state_retry_ns: int = 0
    _next_storage_check_ns: int = 0
    _storage_ok: dict[str, bool] = field(default_factory=dict)
    _storage_recorder: tuple[object, bool] = field(init=False, default=(None, False))  # (recorder, has storage_status)
    input_errors: dict[str, int] = field(default_factory=dict)  # bad inputs dropped, by source
    _input_error_said_ns: dict[str, int] = field(default_factory=dict)
    _next_rejection_check_ns: int = 0
    _rejections_said: dict[str, tuple[dict[str, int], int]] = field(default_factory=dict)  # source: counts, when

    def __post_init__(self) -> None:
        if self.decoder is None:
            self.decoder = open_decoder(self.cfg.mocap)
        self.rc_mapper = RcMapper(self.cfg.rc)
        self.lift_ff = (
            LiftFeedforward(self.cfg.physics, self.cfg.control.hover_speed_rad_s)
            if self.cfg.control.lift_feedforward
            else None
        )
        px4 = self.cfg.px4
        self.origin = {
            s.name: OriginManager(
                s.system_id,
                self.cfg.mocap.origin_lla,
                track_tol_m=px4.origin_track_tol_m,
                track_hold_s=px4.origin_track_hold_s,
                resend_interval_s=px4.origin_resend_interval_s,
                max_sends=px4.origin_max_sends,
                heartbeat_loss_s=px4.heartbeat_loss_s,
            )
            for s in (self.fc1, self.fc2)
        }
        if self.state_file is not None:
            self._persisted = self.state_file.read()
            if self.state_file.read_error:
                self._event(self.start_ns, Event("warning", self.state_file.read_error))
        self._event(
            self.start_ns,
            Event("notice", f"spero-onboard {self.version} config {self.config_hash[:12]} starting"),
        )
        if self.dry_run:
            self._event(self.start_ns, Event("warning", "DRY RUN: no actuator commands, never arms"))

    # ------------------------------------------------------------------------------------------
    @property
    def state(self) -> FlightState:
        return self.modes.state if self.resumed else (self.resumed_state or FlightState.DISARMED)

    # --- mocap, as it arrives ---------------------------------------------------------------------
    def on_mocap(self, data: bytes, arrival_ns: int, sender: str = "") -> None:
        """One mocap datagram (zenoh: payload) at its arrival time, between ticks: recorded raw (replay feeds
        it back here), decoded (only the tracked bodies), validated by the relay, and any ODOMETRY it makes due
        sent to both FCs at once. A decode error is counted and logged with the sender, never raised; any other
        failure of this one input is contained (``_contained``: dropped, counted, said)."""
        self.counters.mocap_datagrams += 1
        samples = self._contained("mocap", arrival_ns, self._decode_mocap, data, arrival_ns, sender)
        if samples:
            self._relay(samples, arrival_ns)

    def _decode_mocap(self, data: bytes, arrival_ns: int, sender: str) -> list[MocapSample] | None:
        decoder = self.decoder
        assert decoder is not None
        try:
            samples = decoder.decode(data, arrival_ns)
        except ProtocolError as exc:
            self.recorder.record("mocap_datagram", arrival_ns, data)
            n = self.counters.mocap_decode_errors = self.counters.mocap_decode_errors + 1
            if n <= 10 or n % 1000 == 0:
                _mocap_log.warning("mocap: bad datagram from %s (%d so far): %s", sender or "?", n, exc)
            return None
        except Exception:
            self.recorder.record("mocap_datagram", arrival_ns, data)  # replay meets the same failure
            raise
        self.recorder.record("mocap_datagram", arrival_ns, decoder.recorded(data))  # what replays it exactly
        return samples

    def relay_samples(self, samples: list[MocapSample], now_ns: int) -> None:
        """Decoded samples into the relay (replay of raw logs from before mocap datagrams were recorded)."""
        for sample in samples:
            self.recorder.record("mocap", now_ns, sample)
        self._relay(samples, now_ns)

    def _relay(self, samples: list[MocapSample], now_ns: int) -> None:
        """Samples into the relay; what it makes due to both FCs. A bad input is dropped, counted and said
        (``_contained``); what goes wrong outside an input's own handling is a bug: app/daemon.py stops safely."""
        for odo in self._contained("mocap", now_ns, self.relay.ingest, samples, now_ns) or []:
            # one message's fields, framed by each link (its id and seq)
            fields = self._contained("odometry", now_ns, odometry_fields, odo)
            if fields is None:
                continue
            for s in (self.fc1, self.fc2):
                try:  # _contained("odometry", ...) written out
                    s.send_fields("odometry", fields, now_ns)
                except INPUT_ERRORS as exc:
                    self._input_error("odometry", now_ns, exc)
            self.counters.odometry_sent += 1

    # --- the tick ---------------------------------------------------------------------------------
    def tick(self, now_ns: int) -> ModeOutput | None:
        """One tick at ``now_ns`` (the daemon clock). Returns the core's output (None while settling)."""
        now_s = now_ns / 1e9
        self.counters.ticks += 1
        self.recorder.record("tick", now_ns, self.loop)  # raw log: tick start + the loop health it sees
        # 1. held ODOMETRY to both FCs, loss detection (the datagrams themselves arrived in on_mocap)
        self._relay([], now_ns)
        self._contained("mocap", now_ns, self.mocap.service, now_ns)
        vehicle = self.relay.vehicle()
        # 2. FC1, FC2
        for s in (self.fc1, self.fc2):
            for msg in s.poll(now_ns):
                self.recorder.record(s.name, now_ns, msg)
                if s.telemetry.accepts(msg):  # another system or component: recorded, never acted on
                    try:  # _contained(s.name, ...) written out: ~5 messages a tick
                        self._on_fc_message(s, msg, now_s)
                    except INPUT_ERRORS as exc:
                        self._input_error(s.name, now_ns, exc)
        # 3. ground
        ground = self.ground
        # kills first, parsed off the tick (ground/link.py)
        commands = (self._contained("ground", now_ns, ground.poll_commands) or []) if ground is not None else []
        for cmd in commands:
            self.recorder.record("ground", now_ns, cmd)
        for ev in self.ground.drain_events() if self.ground is not None else []:  # the link's own (replay store, flood)
            self._event(now_ns, ev)
        # housekeeping that is safe while settling: heartbeats, param reads, RPM rate
        for s in (self.fc1, self.fc2):
            self.preflight.service(s, now_ns)
        if vehicle is not None:
            for mgr in self.origin.values():
                mgr.on_relayed_pose(vehicle.pos_ned_m, now_s)
        for ev in self.relay.drain_events():
            self._event(now_ns, ev)
        for ev in self.preflight.drain_events():
            self._event(now_ns, ev)
        # 4. inputs
        mocap_health = self.relay.health(now_ns, with_counters=False)  # its counters are read by nothing here
        if now_ns >= self._next_preflight_ns:  # at its own rate (10 Hz)
            self._next_preflight_ns = now_ns + round(PREFLIGHT_PERIOD_S * 1e9)
            self.last_preflight = self.preflight.evaluate(
                now_ns, fc1=self.fc1, fc2=self.fc2, mocap=mocap_health, loop=self.loop
            )
        rc = self.rc_mapper.map(self.fc2.telemetry.rc, now_ns)
        # while settling, ground commands are refused below and must not act (an override), but a kill acts
        # in any phase of a restart: the RC's or a ground kill ends the settle at once
        settling = not self.resumed and not self._settled(now_ns)
        heard = [c for c in commands if c.kind is GroundCommandKind.KILL] if settling else commands
        kill, arm, command, replies = self._arbitrate(rc, heard, now_ns)
        inputs = self._build_inputs(now_ns, rc, (kill, arm, command), mocap_health.healthy)
        if settling and inputs.kill:
            settling = False
            self._event(now_ns, Event("critical", "kill while starting: acting on it before the boards' state settled"))
            for cmd in commands:
                if not any(cmd is h for h in heard):
                    self._refuse(cmd, "daemon starting: reading the boards' state", now_ns)
        self.last_inputs = inputs
        if not self.resumed:
            if not self._asked_heartbeat:
                # a restart: ask both boards for their HEARTBEAT (armed state) and FC2 for EXTENDED_SYS_STATE
                # (VTOL state) now instead of waiting for their streams
                self._asked_heartbeat = True
                for s in (self.fc1, self.fc2):
                    s.request_message(MAVLINK_MSG_ID_HEARTBEAT, now_ns)
                self.fc2.request_message(MAVLINK_MSG_ID_EXTENDED_SYS_STATE, now_ns)
            if settling:
                self.counters.settle_ticks += 1
                for cmd in commands:
                    self._refuse(cmd, "daemon starting: reading the boards' state", now_ns)
                # still starting: MAV_STATE_BOOT, and the state the previous daemon left (it is not ours yet)
                last = self._persisted.state if self._persisted is not None else FlightState.DISARMED
                self._send_heartbeats(now_ns, last, booting=True)
                self._flush_events(now_ns)
                return None
            self._resume(now_ns, inputs)
        for cmd, accepted, reason in replies:
            self._reply(cmd, accepted, reason)
        self.recorder.record("inputs", now_ns, inputs)
        # 5. the flight-mode core
        out = self.modes.step(inputs, now_s)
        self.recorder.record("output", now_ns, out)
        self.last_output = out
        # 6. outputs (the heartbeat first: a new state is announced before its commands)
        self._send_heartbeats(now_ns, out.state)
        self._send_outputs(now_ns, inputs, out)
        if self.lift_ff is not None:
            self._lift_feedforward(now_ns, inputs, out)
        for ev in out.events:
            self._event(now_ns, ev)
        self._send_origins(now_ns)
        self._telemetry(now_ns, out, mocap_health.healthy)
        self._flush_events(now_ns)
        sf = self.state_file
        if out.state != self._last_state or (sf is not None and sf.failing and now_ns >= self._state_retry_ns):
            changed, self._last_state = out.state != self._last_state, out.state
            if sf is not None:  # after a failed write: again every STATE_RETRY_S until the disk takes it
                wall = float(self.wall_clock_s()) if self.wall_clock_s is not None else 0.0
                if not sf.write(out.state, wall, self.version):
                    self._state_retry_ns = now_ns + round(STATE_RETRY_S * 1e9)
            if changed and self.ground is not None:
                self.ground.publish_state(out.state, out.reason, now_s)
        said = self._storage_changed(now_ns)
        if self._say_rejections(now_ns) or said:
            self._flush_events(now_ns)
        return out

    # --- storage (a full disk is said, never silent) --------------------------------------------------
    def storage(self) -> dict[str, dict[str, object]]:
        """The state file's and the flight logs' write health (the health record's ``storage``)."""
        out: dict[str, dict[str, object]] = {}
        sf = self.state_file
        if sf is not None and sf.path is not None:
            out["state_file"] = {"ok": not sf.failing, "write_errors": sf.write_errors, "last_error": sf.last_error}
        recorder = self.recorder
        if recorder is not self._storage_recorder[0]:  # a runtime Protocol check costs ~10 us: once per recorder
            self._storage_recorder = (recorder, isinstance(recorder, StorageHealth))
        if self._storage_recorder[1]:
            st = cast(StorageHealth, recorder).storage_status()
            out["logs"] = {"ok": st.ok, "write_errors": st.write_errors, "lost_records": st.lost_records,
                           "last_error": st.last_error}  # fmt: skip
        return out

    def _storage_changed(self, now_ns: int) -> bool:
        """An event when writing the state file or the logs starts failing, and when it works again (looked
        at every ``STORAGE_CHECK_S``, and at once after a state file write)."""
        sf = self.state_file
        sf_changed = sf is not None and sf.failing == self._storage_ok.get("state_file", True)
        if now_ns < self._next_storage_check_ns and not sf_changed:
            return False
        self._next_storage_check_ns = now_ns + round(STORAGE_CHECK_S * 1e9)
        said = False
        for name, st in self.storage().items():
            ok = bool(st["ok"])
            if ok == self._storage_ok.get(name, True):
                continue
            self._storage_ok[name] = ok
            what = "state file" if name == "state_file" else "flight logs"
            if ok:
                self._event(now_ns, Event("notice", f"{what} written again"))
            elif name == "state_file":
                text = f"state file NOT written ({st['last_error']}): a restart would not know the state; disk full?"
                self._event(now_ns, Event("critical", text))
            else:
                self._event(now_ns, Event("critical", f"flight logs NOT written ({st['last_error']}); disk full?"))
            said = True
        return said

    # --- inputs that go wrong -------------------------------------------------------------------------
    def _contained(self, source: str, now_ns: int, fn: Callable[..., _T], *args: Any) -> _T | None:
        """``fn(*args)``, one input's handling: an error of the input's kind (``INPUT_ERRORS``) drops that
        input, is counted by source and said (the first, then at most once a second with the count); the
        tick goes on. Anything else is not the input's fault and propagates (a bug: app/daemon.py drives the
        actuators to their safe values and stops)."""
        try:
            return fn(*args)
        except INPUT_ERRORS as exc:
            self._input_error(source, now_ns, exc)
            return None

    def _input_error(self, source: str, now_ns: int, exc: Exception) -> None:
        """One input of ``source`` dropped for ``exc`` (``_contained``, and the loops that write it out)."""
        n = self.input_errors[source] = self.input_errors.get(source, 0) + 1
        self.counters.input_errors += 1
        if now_ns >= self._input_error_said_ns.get(source, -(10**18)) + 1_000_000_000:
            self._input_error_said_ns[source] = now_ns
            text = f"{source}: bad input dropped ({type(exc).__name__}: {str(exc)[:80]}); {n} so far"
            self._event(now_ns, Event("warning", text))

    def rejected_inputs(self) -> dict[str, dict[str, int]]:
        """Inputs the edges refused, by source and cause, since the start (the health record's ``rejected``):
        per FC link the datagrams from a foreign sender, bad frames and what a flood left unparsed, and the
        messages of another system or component; for the mocap the foreign, dropped and undecodable datagrams.
        The ground link counts its own (``health.ground``)."""
        out: dict[str, dict[str, int]] = {}
        for s in (self.fc1, self.fc2):
            c = s.port.counters()
            causes = {k: int(c.get(k, 0)) for k in _LINK_REJECTIONS}
            causes["other_system"] = s.telemetry.ignored_other_system
            causes["other_component"] = s.telemetry.ignored_other_component
            out[s.name] = causes
        m = self.mocap.counters()
        out["mocap"] = {k: int(m.get(k, 0)) for k in _MOCAP_REJECTIONS}
        out["mocap"]["decode_error"] = self.counters.mocap_decode_errors
        return out

    def _say_rejections(self, now_ns: int) -> bool:
        """An event per source whose rejected inputs grew (looked at every ``REJECTION_CHECK_S``): the first
        at once, then at most every ``REJECTION_EVENT_S`` with the count since the last, by cause. True when
        something was said."""
        if now_ns < self._next_rejection_check_ns:
            return False
        self._next_rejection_check_ns = now_ns + round(REJECTION_CHECK_S * 1e9)
        said = False
        for source, causes in self.rejected_inputs().items():
            prior, when = self._rejections_said.get(source, ({}, 0))
            new = {k: v - prior.get(k, 0) for k, v in causes.items() if v > prior.get(k, 0)}
            if not new or (prior and now_ns < when + round(REJECTION_EVENT_S * 1e9)):
                continue
            n = sum(new.values())
            span = f" in the last {(now_ns - when) / 1e9:.0f} s" if prior else ""
            parts = ", ".join(f"{k} {v}" for k, v in new.items())
            text = f"{source}: rejected {n} input{'s' if n != 1 else ''}{span} ({parts})"
            self._event(now_ns, Event("warning", text))
            self._rejections_said[source] = (causes, now_ns)
            said = True
        return said

    def _on_fc_message(self, s: FcSession, msg: Any, now_s: float) -> None:
        kind = msg.get_type()
        if kind in _PREFLIGHT_TYPES:
            self.preflight.on_message(s.name, msg)
        elif kind in _ORIGIN_TYPES:
            self._origin_on_message(s, msg, now_s)

    # --- settle / resume ----------------------------------------------------------------------
    def _settled(self, now_ns: int) -> bool:
        """True once both boards' state has been read since this daemon started: a heartbeat from each (link
        up, armed), FC2's EXTENDED_SYS_STATE (VTOL state, landed) and, with a board armed, FC1's rotor speed
        (RAW_RPM); at once, no fixed wait (issue 16). After ``settle_s`` + SETTLE_MAX_WAIT_S the core resumes
        with what it knows."""
        if self._first_tick_ns is None:
            self._first_tick_ns = now_ns  # the settle window starts with the first tick (lockstep: sim time)
        elapsed_s = (now_ns - self._first_tick_ns) / 1e9
        if elapsed_s >= self.cfg.daemon.settle_s + SETTLE_MAX_WAIT_S:
            return True  # resume with what is known (links down: the boards are taken as disarmed)
        t1, t2 = self.fc1.telemetry, self.fc2.telemetry
        if not (self.fc1.link_up(now_ns) and self.fc2.link_up(now_ns)) or t2.ext_state is None:
            return False
        if self._both_up_ns is None:
            self._both_up_ns = now_ns
        # an armed vehicle: wait (bounded) for the rotor speed too before resuming
        return not (t1.armed or t2.armed) or t1.rpm_rad_s(0, now_ns, self.cfg.preflight.rpm_max_age_s) is not None

    def _resume(self, now_ns: int, inputs: ModeInputs) -> None:
        obs = ResumeObservation(
            fc1_armed=inputs.fc1_armed,
            fc2_armed=inputs.fc2_armed,
            vtol_state=inputs.vtol_state,
            landed=inputs.landed,
            rotor_speed_rad_s=inputs.rotor_speed_rad_s,
            cb_speed_left_rad_s=inputs.cb_speed_left_rad_s,
            cb_speed_right_rad_s=inputs.cb_speed_right_rad_s,
            last_state=self._persisted.state if self._persisted is not None else None,
            wing_flip_deg=inputs.wing_flip_deg,
            command=inputs.command,
        )
        state = self.modes.resume(obs, now_ns / 1e9)
        self.resumed = True
        self.resumed_state = state
        self._last_state = None
        rotor = "unknown" if obs.rotor_speed_rad_s is None else f"{obs.rotor_speed_rad_s:.0f} rad/s"
        last = obs.last_state.name if obs.last_state is not None else "none"
        self._event(
            now_ns,
            Event(
                "notice",
                f"resumed {state.name}: fc1 armed {obs.fc1_armed}, fc2 armed {obs.fc2_armed}, "
                f"vtol {obs.vtol_state.name}, rotor {rotor}, last {last}",
            ),
        )

    # --- inputs -------------------------------------------------------------------------------
    def _arbitrate(
        self, rc: RcInput, commands: list[GroundCommand], now_ns: int
    ) -> tuple[bool, bool, Command, list[tuple[GroundCommand, bool, str]]]:
        last = self._arbitrated
        if last is not None and last[0] is rc:  # the same RC mapping (RcMapper.map repeats it): the same answer
            switches, decision = last[1], last[2]
        else:
            switches = RcSwitches(kill=rc.kill, arm=rc.arm, command=rc.command, valid=rc.valid)
            decision = arbitrate(switches, None)  # pure: a function of the (frozen) switches alone
            self._arbitrated = (rc, switches, decision)
        replies: list[tuple[GroundCommand, bool, str]] = []
        if rc.valid:
            self._ground_override_arm = None
            self._ground_override_cmd = None
        for cmd in commands:
            self.counters.ground_commands += 1
            decision = arbitrate(switches, cmd)
            accepted = bool(decision.ground_accepted)
            if cmd.kind is GroundCommandKind.ARM and self.dry_run:
                accepted, decision = False, arbitrate(switches, None)
                replies.append((cmd, False, "dry run: the daemon never arms"))
            else:
                replies.append((cmd, accepted, decision.reason))
            if not accepted:
                self._note_refusal(cmd, replies[-1][2], now_ns)  # answered with the other replies
                continue
            if cmd.kind is GroundCommandKind.KILL:
                self._ground_kill_until_ns = now_ns + round(GROUND_KILL_HOLD_S * 1e9)
            if not rc.valid:
                if decision.arm is not None:
                    self._ground_override_arm = decision.arm
                if decision.command is not None:
                    self._ground_override_cmd = decision.command
        kill = decision.kill or rc.kill or now_ns < self._ground_kill_until_ns
        arm = rc.arm if self._ground_override_arm is None else self._ground_override_arm
        command = rc.command if self._ground_override_cmd is None else self._ground_override_cmd
        if not rc.valid and not rc.arm and self._ground_override_arm is None:
            arm = rc.arm
        return kill, arm, command, replies

    def _any_armed(self) -> bool:
        return self.fc1.telemetry.armed or self.fc2.telemetry.armed

    def _build_inputs(
        self, now_ns: int, rc: RcInput, switches: tuple[bool, bool, Command], mocap_healthy: bool
    ) -> ModeInputs:
        kill, arm, command = switches
        cfg = self.cfg
        t1, t2 = self.fc1.telemetry, self.fc2.telemetry
        rpm_age = cfg.preflight.rpm_max_age_s
        vehicle = self.relay.vehicle()
        rotor = self.relay.body(cfg.mocap.rotor_body) if cfg.mocap.rotor_body else None
        wing = self.relay.body(cfg.mocap.wing_body) if cfg.mocap.wing_body else None
        fresh_ns = round(cfg.mocap.timeout_s * 1e9)
        vehicle_fresh = vehicle is not None and now_ns - vehicle.capture_ns <= fresh_ns
        rotor_fresh = rotor is not None and now_ns - rotor.capture_ns <= fresh_ns
        wing_fresh = wing is not None and now_ns - wing.capture_ns <= fresh_ns
        rotor_angle = None
        if vehicle_fresh and rotor_fresh:
            assert vehicle is not None
            assert rotor is not None
            rotor_angle = rotor_angle_rad(vehicle.q_frd_to_ned_wxyz, rotor.q_frd_to_ned_wxyz)
        flip = None
        if rotor_fresh and wing_fresh:
            assert rotor is not None
            assert wing is not None
            flip = wing_flip_deg(rotor.q_frd_to_ned_wxyz, wing.q_frd_to_ned_wxyz)
        lp = t2.local_position
        lp_fresh = lp is not None and (now_ns - lp.t_ns) <= HORIZONTAL_SPEED_MAX_AGE_S * 1e9
        yaw = height = hspeed = None
        pos = None
        if vehicle_fresh:
            assert vehicle is not None
            pos = vehicle.pos_ned_m
            yaw = yaw_rad(vehicle.q_frd_to_ned_wxyz)
            height = -vehicle.pos_ned_m[2]
            if vehicle.vel_ned_m_s is not None:
                hspeed = math.hypot(vehicle.vel_ned_m_s[0], vehicle.vel_ned_m_s[1])
        if lp_fresh:
            assert lp is not None
            hspeed = math.hypot(lp.vel_ned_m_s[0], lp.vel_ned_m_s[1])
            if height is None:
                height = -lp.pos_ned_m[2]
        att = t2.attitude
        yaw_rate = None
        if att is not None and (now_ns - att.t_ns) <= HORIZONTAL_SPEED_MAX_AGE_S * 1e9:
            yaw_rate = att.rate_frd_rad_s[2]
        self.fence = check_geofence(pos, cfg.geofence)
        # said once per change of status (inside / outside / far outside), not every tick as the distance grows
        fence_key = (self.fence.inside, self.fence.far_outside, self.fence.kill, self.fence.known)
        if fence_key != self._last_fence_key:
            self._last_fence_key = fence_key
            if not self.fence.inside:
                self._event(now_ns, Event("critical" if self.fence.kill else "warning", self.fence.reason))
        fence_kill = self.fence.kill and self._any_armed()
        ext = t2.ext_state
        landed = t2.landed(now_ns, cfg.preflight.ext_state_max_age_s)  # None: unknown (never came, or stale)
        return ModeInputs(  # by position, in field order: keywords cost ~0.1 us each (25 a tick)
            kill or fence_kill,  # kill
            arm,  # arm
            command,  # command
            rc.yaw_rate_stick_rad_s,  # yaw_rate_stick_rad_s
            rc.forward_thrust,  # forward_thrust_stick
            t1.rpm_rad_s(0, now_ns, rpm_age),  # rotor_speed_rad_s
            t1.rpm_rad_s(1, now_ns, rpm_age),  # cb_speed_left_rad_s
            t1.rpm_rad_s(2, now_ns, rpm_age),  # cb_speed_right_rad_s
            rotor_angle,  # rotor_angle_rad
            flip,  # wing_flip_deg
            yaw,  # yaw_rad
            yaw_rate,  # yaw_rate_rad_s
            height,  # height_m
            hspeed,  # horizontal_speed_m_s
            bool(landed),  # landed: unknown is airborne for every decision that could stop a rotor
            ext.vtol_state if ext is not None else VtolMode.UNDEFINED,  # vtol_state
            mocap_healthy,  # mocap_healthy
            self.fc1.link_up(now_ns),  # fc1_link_up
            self.fc2.link_up(now_ns),  # fc2_link_up
            rc.valid,  # rc_ok
            self.last_preflight.ok,  # preflight_ok
            self.last_preflight.reason,  # preflight_reason
            t1.armed,  # fc1_armed
            t2.armed,  # fc2_armed
            self.fence.inside,  # inside_geofence
        )

    # --- outputs ------------------------------------------------------------------------------
    def _send_outputs(self, now_ns: int, inputs: ModeInputs, out: ModeOutput) -> None:
        killing = out.force_disarm or out.state is FlightStates.KILL
        # at most at actuator_hz, and at once on a state change (the kill values go out on the tick KILL is
        # entered); sent when they changed, after FC1 rebooted, or unchanged every ACTUATOR_KEEPALIVE_S
        changed_state = out.state != self._actuator_state
        if now_ns >= self._next_actuator_ns or changed_state:
            self._actuator_state = out.state
            period = round(1e9 / self.cfg.control.actuator_hz)
            self._next_actuator_ns = max(self._next_actuator_ns + period, now_ns + period // 2)
            values = out.actuators.as_params()
            if not all(math.isnan(v) for v in values):
                key = (_SIX_DOUBLES.pack(*values), self.fc1.telemetry.reboots)
                due = (
                    changed_state
                    or key != self._last_actuators
                    or now_ns - self._last_actuators_ns >= ACTUATOR_KEEPALIVE_S * 1e9
                )
                if self.dry_run:
                    if due:  # what would have gone out, logged (events log, NAMED_VALUE_FLOAT dry_*)
                        self._dry_run_actuators(now_ns, values)
                        self._last_actuators, self._last_actuators_ns = key, now_ns
                elif not self.fc1.link_up(now_ns):
                    self._last_actuators = None  # sent again as soon as the link is back
                elif due:
                    self.fc1.set_actuators(values, now_ns)
                    self._last_actuators, self._last_actuators_ns = key, now_ns
                    self.counters.actuator_commands += 1
        for s, want, armed in (
            (self.fc1, out.want_armed_fc1, inputs.fc1_armed),
            (self.fc2, out.want_armed_fc2, inputs.fc2_armed),
        ):
            if not s.link_up(now_ns):
                continue
            last = self._last_arm_ns.get(s.name, -(10**18))
            if out.force_disarm:
                if armed and now_ns - last >= KILL_REPEAT_S * 1e9:
                    s.arm(False, now_ns, force=True)
                    self._last_arm_ns[s.name] = now_ns
                    self.counters.force_disarms += 1
                continue
            if want == armed or s.command_pending(MAV_CMD_COMPONENT_ARM_DISARM):
                continue
            if now_ns - last < ARM_RETRY_S * 1e9:
                continue
            if want and self.dry_run:
                continue  # dry run never arms
            s.arm(want, now_ns)
            self._last_arm_ns[s.name] = now_ns
            self.counters.arm_requests += 1
        req = out.fc2_vtol_request
        if req is None and out.state is FlightStates.DISARMED:
            req = VtolModes.MC  # on the ground FC2 must be MC (PX4 accepts FW there and switches at once)
        self._vtol_check(now_ns, req, inputs.vtol_state, out.state)
        if req is not None and not killing and self.fc2.link_up(now_ns) and not self.dry_run:
            current = inputs.vtol_state
            done = current == req or (req is VtolModes.FW and current is VtolModes.TRANSITION_TO_FW)
            done = done or (req is VtolModes.MC and current is VtolModes.TRANSITION_TO_MC)
            if req is VtolModes.FW and not inputs.inside_geofence:
                done = True  # outside the fence: no transitions
            if (
                not done
                and req in (VtolModes.MC, VtolModes.FW)
                and not self.fc2.command_pending(MAV_CMD_DO_VTOL_TRANSITION)
                and now_ns - self._last_vtol_ns >= VTOL_RETRY_S * 1e9
            ):
                self.fc2.command(MAV_CMD_DO_VTOL_TRANSITION, (float(int(req)),), now_ns)
                self._last_vtol_ns = now_ns
                self.counters.vtol_requests += 1

    def _vtol_check(self, now_ns: int, required: VtolMode | None, reported: VtolMode, state: FlightState) -> None:
        """FC2's EXTENDED_SYS_STATE against what the state needs: a disagreement is an event (once, and its end);
        the command that corrects it goes out in the same tick (_send_outputs, right after)."""
        settled = (VtolModes.MC, VtolModes.TRANSITION_TO_MC) if required is VtolModes.MC else (VtolModes.FW,)
        transient = required is VtolModes.FW and reported is VtolModes.TRANSITION_TO_FW
        wrong = required is not None and reported is not VtolModes.UNDEFINED and reported not in settled
        key = (reported, required) if wrong and not transient and required is not None else None
        if key == self._vtol_disagreement:
            return
        if key is not None:
            self._event(now_ns, Event("warning", (
                f"fc2 reports VTOL {reported.name} but {state.name} requires {key[1].name}: commanding {key[1].name}"
            )))  # fmt: skip
        elif self._vtol_disagreement is not None:
            self._event(now_ns, Event("info", f"fc2 VTOL {reported.name}: agrees with {state.name} again"))
        self._vtol_disagreement = key

    def _lift_feedforward(self, now_ns: int, inputs: ModeInputs, out: ModeOutput) -> None:
        """[control] lift_feedforward: FC2 in offboard through the transitions (spero_onboard/app/lift_ff.py)."""
        assert self.lift_ff is not None
        relay = self.relay
        if relay.vehicle_jumps != self._jumps_seen:
            self._jumps_seen = relay.vehicle_jumps
            self.lift_ff.shift_hold(relay.vehicle_jump_ned_m)
        fc2 = self.fc2
        if self.dry_run or out.state is FlightStates.KILL or not fc2.link_up(now_ns):
            return
        lp = fc2.telemetry.local_position
        hb = fc2.telemetry.heartbeat
        offboard = hb is not None and (hb.custom_mode >> 16) & 0xFF == PX4_CUSTOM_MAIN_MODE_OFFBOARD
        pos = None if lp is None else lp.pos_ned_m
        act = self.lift_ff.update(
            out.state, inputs.rotor_speed_rad_s, pos, inputs.yaw_rad, fc2_offboard=offboard, now_ns=now_ns
        )
        if act.setpoint is not None:
            sp = act.setpoint
            boot_ms = fc2.telemetry.time_boot_ms or 0
            msg = fc2.port.mav.set_position_target_local_ned_encode(
                int(boot_ms) & 0xFFFFFFFF, fc2.system_id, fc2.target_component, 1, TYPE_MASK_POS_VEL_ACC_YAW,
                *sp.pos_ned_m, 0.0, 0.0, 0.0, *sp.acc_ned_m_s2, sp.yaw_rad, 0.0,
            )  # fmt: skip
            fc2.port.send(msg, now_ns)
        if act.mode is not None and not fc2.command_pending(MAV_CMD_DO_SET_MODE):
            fc2.command(MAV_CMD_DO_SET_MODE, (1.0, float(act.mode)), now_ns)

    def _send_heartbeats(self, now_ns: int, state: FlightState, booting: bool = False) -> None:
        status = MAV_STATE_STANDBY
        if booting:
            status = MAV_STATE_BOOT
        elif state is FlightStates.KILL:
            status = MAV_STATE_EMERGENCY
        elif state not in _GROUNDED:
            status = MAV_STATE_ACTIVE
        inputs = self.last_inputs
        healthy = inputs is not None and inputs.mocap_healthy and inputs.fc1_link_up and inputs.fc2_link_up
        if not booting and inputs is not None and state not in _IDLE and not healthy:
            status = MAV_STATE_CRITICAL
        for s in (self.fc1, self.fc2):
            s.service(now_ns, int(state), status)

    def _origin_on_message(self, s: FcSession, msg: Any, now_s: float) -> None:
        mgr = self.origin[s.name]
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcSystem() == s.system_id and int(msg.autopilot) != 8:
            mgr.on_heartbeat(s.telemetry.time_boot_ms, now_s)
        elif kind == "LOCAL_POSITION_NED" and s.telemetry.local_position is not None:
            mgr.on_local_position(s.telemetry.local_position.pos_ned_m, now_s)
        elif kind == "GPS_GLOBAL_ORIGIN":
            mgr.on_origin_echo(now_s)

    def _send_origins(self, now_ns: int) -> None:
        now_s = now_ns / 1e9
        for s in (self.fc1, self.fc2):
            mgr = self.origin[s.name]
            navigating = mgr.navigating(now_s)
            if navigating != self._navigating.get(s.name, False):  # an event either way, with its figures
                self._navigating[s.name] = navigating
                what = "EKF navigating on the mocap" if navigating else "EKF no longer tracks the relayed poses"
                self._event(
                    now_ns, Event("info" if navigating else "warning", f"{s.name} {what}: {mgr.figures(now_s)}")
                )
            if s.link_up(now_ns) and mgr.due(now_s):
                m = mgr.message()
                msg = s.port.mav.set_gps_global_origin_encode(
                    m.target_system, m.latitude_deg_e7, m.longitude_deg_e7, m.altitude_mm, now_ns // 1000
                )
                s.send_message(msg, now_ns)
                mgr.mark_sent(now_s)
                self.counters.origins_sent += 1
                self._event(now_ns, Event("info", (
                    f"{s.name} SET_GPS_GLOBAL_ORIGIN sent (send {mgr.total_sends}): lat {m.latitude_deg_e7 / 1e7:.7f} "
                    f"lon {m.longitude_deg_e7 / 1e7:.7f} alt {m.altitude_mm / 1000:.3f} m, {mgr.figures(now_s)}"
                )))  # fmt: skip

    def _dry_run_actuators(self, now_ns: int, values: tuple[float, ...]) -> None:
        """--dry-run: what would have gone to FC1, to the events log (``recorder``) and, as NAMED_VALUE_FLOAT
        ``DRY_RUN_NAMES`` to FC1 (so in the tlog and FC1's ulog, MAVExplorer: ``NAMED_VALUE_FLOAT[dry_rotor]``)."""
        self.counters.dry_run_actuator_values += 1
        self.recorder.record("dry_run_actuators", now_ns, values)
        if self.fc1.link_up(now_ns):
            boot_ms = (now_ns - self.start_ns) // 1_000_000
            for name, v in zip(DRY_RUN_NAMES, values, strict=True):
                self.fc1.named_value_float(name, v, now_ns, boot_ms)  # NaN (leave unchanged) is not sent

    def _telemetry(self, now_ns: int, out: ModeOutput, mocap_healthy: bool) -> None:
        if now_ns < self._next_telemetry_ns:
            return
        period = round(1e9 / self.cfg.daemon.telemetry_hz)
        self._next_telemetry_ns = max(self._next_telemetry_ns + period, now_ns + period // 2)
        boot_ms = (now_ns - self.start_ns) // 1_000_000
        self._telemetry_cycles += 1
        extra = {
            "state": float(int(out.state)),
            "overruns": float(self.loop.overruns),
            "late_ticks": float(self.loop.late_ticks),
        }
        if self._telemetry_cycles % max(1, round(self.cfg.daemon.telemetry_hz)) == 1:
            extra.update(sw_ver=version_number(self.version), cfg_hash=hash_number(self.config_hash))
        for name, value in named_values(link_values(out.telemetry), extra=extra):
            for s in (self.fc1, self.fc2):
                s.named_value_float(name, value, now_ns, boot_ms)
        if self.ground is None:
            return
        now_s = now_ns / 1e9
        vehicle = self.relay.vehicle()
        if vehicle is not None:
            self.ground.publish_pose(vehicle.pos_ned_m, vehicle.q_frd_to_ned_wxyz, now_s, vehicle.vel_ned_m_s)
        self.ground.publish_state(out.state, out.reason, now_s)
        health = self.health(now_ns, mocap_healthy)
        health["telemetry"] = {k: float(v) for k, v in out.telemetry.items()}  # every value, not just the link's few
        m = self.relay.health(now_ns)  # rate and rejections for `ground watch`
        health["mocap"] = {"healthy": m.healthy, "rate_hz": m.rate_hz, "age_s": m.age_s, "counters": dict(m.counters)}
        self.ground.publish_health(health, now_s)

    def health(self, now_ns: int, mocap_healthy: bool) -> dict[str, object]:
        """The health record (ground telemetry, logs)."""
        pre = self.last_preflight
        return {
            "state": self.state.name,
            "dry_run": self.dry_run,
            "software_version": self.version,
            "config_hash": self.config_hash,
            "links": {
                s.name: {
                    "up": s.link_up(now_ns),
                    "armed": s.telemetry.armed,
                    "reboots": s.telemetry.reboots,
                    "port": dict(s.port.counters()),
                    "timesync_answered": s.counters.timesync_answered,
                    "command_failures": s.counters.command_failures,
                }
                for s in (self.fc1, self.fc2)
            },
            "mocap_healthy": mocap_healthy,
            "mocap": dict(self.mocap.counters()),  # the edge's drops and filters, its decoder's counts
            "rc_ok": bool(self.last_inputs.rc_ok) if self.last_inputs is not None else False,
            "preflight": {"ok": pre.ok, "failures": list(pre.failures)},
            "geofence": {"inside": self.fence.inside if self.fence else True},
            "loop": {
                "ticks": self.loop.ticks,
                "overruns": self.loop.overruns,
                "late_ticks": self.loop.late_ticks,
                "recent_overrun_fraction": self.loop.recent_overrun_fraction,
            },
            "counters": dataclasses.asdict(self.counters),
            "input_errors": dict(self.input_errors),
            "rejected": self.rejected_inputs(),
            "storage": self.storage(),
        }

    # --- events ---------------------------------------------------------------------------------
    def _event(self, now_ns: int, ev: Event) -> None:
        self.event_log.append((now_ns, ev))
        _events_log.log(_LOG_LEVELS.get(ev.severity, logging.WARNING), "[%.3f] %s", now_ns / 1e9, ev.text)
        self.recorder.record("event", now_ns, ev)
        self._pending_events.append(ev)

    def announce(self, now_ns: int, ev: Event) -> None:
        """Say ``ev`` now: STATUSTEXT on both links, the ground link's events, the event log."""
        self._event(now_ns, ev)
        self._flush_events(now_ns)

    def _flush_events(self, now_ns: int) -> None:
        events, self._pending_events = self._pending_events, []
        for ev in events:
            self.counters.events += 1
            for s in (self.fc1, self.fc2):
                s.statustext(ev.severity, ev.text, now_ns)
            if self.ground is not None:
                self.ground.publish_event(ev.severity, ev.text, now_ns / 1e9)

    def _refuse(self, cmd: GroundCommand, reason: str, now_ns: int) -> None:
        """Answer a ground command "refused", count it and say so in the events."""
        self._note_refusal(cmd, reason, now_ns)
        self._reply(cmd, False, reason)

    def _note_refusal(self, cmd: GroundCommand, reason: str, now_ns: int) -> None:
        self.counters.ground_refused += 1
        self._event(now_ns, Event("warning", f"ground {cmd.kind.value} from {cmd.sender} refused: {reason}"))

    def _reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None:
        if self.ground is not None:
            self.ground.reply(cmd, accepted, reason)

    # --- shutdown ---------------------------------------------------------------------------------
    def safe_stop(self, now_ns: int) -> None:
        """Drive the actuators to their kill/disarm values (not in dry run) and say so: the last thing sent."""
        out = self.last_output
        if out is not None and not self.dry_run and self.fc1.link_up(now_ns):
            safe = self.cfg.actuators
            values = (
                safe.rotor_esc.kill,
                safe.cb_throttle_left.kill,
                safe.cb_throttle_right.kill,
                safe.cb_tilt_left.kill,
                safe.cb_tilt_right.kill,
                safe.cop_rail.kill,
            )
            self.fc1.set_actuators(values, now_ns)
            self.counters.actuator_commands += 1
        # say what was done, not what was meant (each text fits one 50-character STATUSTEXT)
        severity, text = "notice", "stopping: actuators driven to safe values"
        if self.dry_run:
            text = "stopping (DRY RUN): no actuator command was sent"
        elif out is None:
            text = "stopping: no actuator command sent (not resumed)"
        elif not self.fc1.link_up(now_ns):
            severity, text = "warning", "stopping: FC1 link down, safe values NOT sent"
        self._event(now_ns, Event(severity, text))
        self._flush_events(now_ns)
