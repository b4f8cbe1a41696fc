"""One FC as the daemon sees it: the telemetry it reports and what the daemon owes it (pure; time passed in).

``FcSession`` sits on an ``FcPort`` and does the protocol work of SPEC section 3 for that link:
- ``poll(now_ns)``: drain the port, fold every message into ``FcTelemetry``, answer TIMESYNC requests at
  once (tc1 = the daemon clock's monotonic ns, via the relay's ``timesync_reply``), settle COMMAND_ACKs;
- ``service(now_ns, custom_mode, system_status)``: the companion HEARTBEAT when due, command resends,
  the RAW_RPM interval request (again after an FC reboot);
- ``command(...)``: COMMAND_LONG addressed to this FC only (never system 0), tracked until acknowledged;
- ``statustext``, ``named_value_float``, ``send_odometry``, ``send_origin``, ``request_param``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from spero_onboard.errors import LinkError
from spero_onboard.links.commands import CommandOutcome, CommandTracker
from spero_onboard.links.port import ClosedPort, FcPort
from spero_onboard.links.statustext import chunks, mav_severity
from spero_onboard.links.telemetry import RAW_RPM_MSG_ID, FcTelemetry
from spero_onboard.relay.timesync import timesync_reply

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_BOOT = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_STATE_EMERGENCY = 6
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAVLINK_MSG_ID_HEARTBEAT = 0
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_ACTUATOR = 187
MAV_CMD_DO_VTOL_TRANSITION = 3000
FORCE_DISARM_MAGIC = 21196.0

Params7 = tuple[float, float, float, float, float, float, float]


@dataclass(slots=True)
class SessionCounters:
    timesync_answered: int = 0
    heartbeats_sent: int = 0
    statustexts_sent: int = 0
    commands_sent: int = 0
    command_failures: int = 0
    rpm_requests: int = 0
    odometry_sent: int = 0
    decode_errors: int = 0
    link_failures: int = 0  # reads that failed (LinkError): the port was dropped for a reconnect


@dataclass(slots=True)
class FcSession:
    name: str  # "fc1" | "fc2"
    port: FcPort
    system_id: int
    target_component: int = 1
    heartbeat_hz: float = 1.0
    heartbeat_timeout_s: float = 1.5
    command_retries: int = 5
    command_timeout_s: float = 0.25
    rpm_hz: float = 0.0  # > 0: ask this FC for RAW_RPM at this rate (FC1)
    telemetry: FcTelemetry = field(init=False)
    counters: SessionCounters = field(default_factory=SessionCounters)
    outcomes: list[CommandOutcome] = field(default_factory=list)  # finished commands, for the caller
    _tracker: CommandTracker = field(init=False)
    _next_heartbeat_ns: int = 0
    _last_announced: tuple[int, int] = (-1, -1)
    _rpm_requested_boots: int = -1
    _rpm_ok: bool = False
    _text_id: int = 0
    _was_up: bool = False
    # called (in the tick) when a read fails: the owner reopens the link; the session carries on closed
    on_failure: Callable[[LinkError], None] | None = None
    failure: LinkError | None = None  # the last read failure, until the link is reopened

    def __post_init__(self) -> None:
        if self.system_id == 0:
            raise ValueError(f"{self.name}: target system 0 would broadcast to both boards")
        self.telemetry = FcTelemetry(self.system_id, self.target_component)
        self._tracker = CommandTracker(self.command_retries, self.command_timeout_s)

    # --- in -------------------------------------------------------------------------------------
    def poll(self, now_ns: int) -> list[Any]:
        try:
            msgs = self.port.drain(now_ns)
        except LinkError as exc:
            # a dead link never stops the tick: drop the port (nothing in, sends dropped) and let the owner
            # reopen it; the heartbeat timeout then reports the link down to the flight-mode core
            self.failure = exc
            self.counters.link_failures += 1
            failed, self.port = self.port, ClosedPort(self.name)
            with contextlib.suppress(Exception):  # closing a failed link may fail again: it is gone either way
                failed.close()
            if self.on_failure is not None:
                self.on_failure(exc)
            return []
        for msg in msgs:
            try:
                kind = self.telemetry.update(msg, now_ns)
            except (AttributeError, TypeError, ValueError):
                self.counters.decode_errors += 1
                continue
            if kind == "TIMESYNC" and self.telemetry.accepts(msg):
                reply = timesync_reply(int(msg.tc1), int(msg.ts1), now_ns)
                if reply is not None:
                    self.port.send_fields("timesync", reply, now_ns)
                    self.counters.timesync_answered += 1
        for ack in self.telemetry.take_acks():
            outcome = self._tracker.on_ack(ack.command, ack.result, now_ns / 1e9)
            if outcome is not None:
                self.outcomes.append(outcome)
                if ack.command == MAV_CMD_SET_MESSAGE_INTERVAL and outcome.accepted:
                    self._rpm_ok = True
        return msgs

    def link_up(self, now_ns: int) -> bool:
        # ``self.telemetry.link_up(now_ns, self.heartbeat_timeout_s)`` written out (~8 calls a tick; the same
        # expression, so the same answers: tests/unit/test_links_session_fast.py checks it against that call)
        hb = self.telemetry.heartbeat
        return hb is not None and (now_ns - hb.t_ns) <= self.heartbeat_timeout_s * 1e9

    # --- out ------------------------------------------------------------------------------------
    def service(self, now_ns: int, custom_mode: int, system_status: int) -> None:
        """Heartbeat when due, command resends, and (FC1) the RAW_RPM rate request."""
        # due, or at once when the state or the status changes (the wire shows the state change on its tick)
        changed = (int(custom_mode), int(system_status)) != self._last_announced
        if now_ns >= self._next_heartbeat_ns or changed:
            self._last_announced = (int(custom_mode), int(system_status))
            msg = self.port.mav.heartbeat_encode(
                MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, int(custom_mode), int(system_status)
            )
            self.port.send(msg, now_ns)
            self.counters.heartbeats_sent += 1
            period_ns = round(1e9 / self.heartbeat_hz)
            self._next_heartbeat_ns = max(self._next_heartbeat_ns + period_ns, now_ns + period_ns // 2)
        up = self.link_up(now_ns)
        if self.rpm_hz > 0 and up:
            reboots = self.telemetry.reboots
            if (not self._was_up) or reboots != self._rpm_requested_boots:
                self._rpm_ok = False
            if not self._rpm_ok and not self._tracker.pending(MAV_CMD_SET_MESSAGE_INTERVAL):
                interval_us = round(1e6 / self.rpm_hz)
                self.command(MAV_CMD_SET_MESSAGE_INTERVAL, (float(RAW_RPM_MSG_ID), float(interval_us)), now_ns)
                self._rpm_requested_boots = reboots
                self.counters.rpm_requests += 1
        self._was_up = up
        resend, failed = self._tracker.due(now_ns / 1e9)
        for req in resend:
            self._send_command_long(req.command, req.params, req.confirmation, now_ns)
        for outcome in failed:
            self.counters.command_failures += 1
            self.outcomes.append(outcome)

    def command(self, command: int, params: tuple[float, ...], now_ns: int) -> None:
        """COMMAND_LONG to this FC (target system = its id, component = its autopilot), tracked and retried."""
        full = (*params, *([0.0] * (7 - len(params))))[:7]
        p7: Params7 = (full[0], full[1], full[2], full[3], full[4], full[5], full[6])
        req = self._tracker.submit(command, p7, now_ns / 1e9)
        self._send_command_long(req.command, req.params, req.confirmation, now_ns)

    def command_pending(self, command: int) -> bool:
        return self._tracker.pending(command)

    def _send_command_long(self, command: int, p: Params7, confirmation: int, now_ns: int) -> None:
        fields = (self.system_id, self.target_component, command, confirmation, *p)
        self.port.send_fields("command_long", fields, now_ns)
        self.counters.commands_sent += 1

    def set_actuators(self, values: tuple[float, float, float, float, float, float], now_ns: int) -> None:
        """MAV_CMD_DO_SET_ACTUATOR (sets 1..6, NaN = leave unchanged, param7 = 0), tracked like any command."""
        self.command(MAV_CMD_DO_SET_ACTUATOR, (*values, 0.0), now_ns)

    def arm(self, armed: bool, now_ns: int, force: bool = False) -> None:
        """Arm or disarm; ``force`` (21196) only for disarm: PX4 runs its preflight checks for arming."""
        magic = FORCE_DISARM_MAGIC if (force and not armed) else 0.0
        self.command(MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if armed else 0.0, magic), now_ns)

    def statustext(self, severity: str, text: str, now_ns: int) -> None:
        self._text_id = self._text_id % 65535 + 1
        for chunk in chunks(text, self._text_id):
            msg = self.port.mav.statustext_encode(mav_severity(severity), chunk.text, chunk.id, chunk.chunk_seq)
            self.port.send(msg, now_ns)
        self.counters.statustexts_sent += 1

    def named_value_float(self, name: str, value: float, now_ns: int, time_boot_ms: int) -> None:
        if not math.isfinite(value):
            return
        raw = name.encode("ascii", "replace")[:10]
        self.port.send_fields("named_value_float", (time_boot_ms & 0xFFFFFFFF, raw, value), now_ns)

    def send_message(self, msg: Any, now_ns: int) -> None:
        self.port.send(msg, now_ns)

    def send_fields(self, name: str, fields: tuple[Any, ...], now_ns: int) -> None:
        """``send_message(mav.<name>_encode(*fields))`` (links/port.py ``FcPort.send_fields``)."""
        self.port.send_fields(name, fields, now_ns)

    def request_message(self, msg_id: int, now_ns: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE: ask the FC for one ``msg_id`` now (a read; nothing is actuated)."""
        self.command(MAV_CMD_REQUEST_MESSAGE, (float(msg_id),), now_ns)

    def request_param(self, name: str, now_ns: int) -> None:
        msg = self.port.mav.param_request_read_encode(
            self.system_id, self.target_component, name.encode("ascii")[:16], -1
        )
        self.port.send(msg, now_ns)
