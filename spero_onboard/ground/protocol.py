"""The ground link's wire protocol and decisions (pure: no zenoh, no clocks read; docs/ground.md).

Key space ``spero/<vehicle>/...``: ``state``, ``pose``, ``health``, ``events`` (vehicle -> ground),
``cmd`` (ground -> vehicle) and ``cmd/reply`` (vehicle -> ground). Payloads are UTF-8 JSON objects with
``"schema": SCHEMA_VERSION``.

Commands are authenticated: ``mac`` = hex HMAC-SHA256, under the shared key, of the canonical JSON
(sorted keys, no spaces) of the command object without ``mac``. ``nonce`` is the sender's wall-clock
time in integer ns: the vehicle accepts it only if it is strictly greater than the last nonce it
accepted from that ``sender`` and within ``window_s`` of its own clock (so a recorded command cannot
be replayed, not even after the daemon restarts).

``arbitrate`` is the rule between the pilot's RC switches and a ground command (SPEC section 2).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from spero_onboard.core.states import Command

SCHEMA_VERSION = 1
KEY_PREFIX = "spero"


class GroundCommandKind(Enum):
    ARM = "arm"
    DISARM = "disarm"
    KILL = "kill"
    VTOL = "vtol"
    FORWARD_FLIGHT = "forward-flight"


def key(vehicle: str, topic: str) -> str:
    """``spero/<vehicle>/<topic>``; topic one of state, pose, health, events, cmd, cmd/reply."""
    return f"{KEY_PREFIX}/{vehicle}/{topic}"


def _canonical(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")


def to_json(obj: dict[str, Any]) -> bytes:
    """A telemetry payload: adds the schema version; NaN becomes null (JSON has no NaN)."""
    body = {"schema": SCHEMA_VERSION, **obj}
    return json.dumps(_nan_to_none(body), separators=(",", ":"), allow_nan=False).encode("utf-8")


def _nan_to_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _nan_to_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_nan_to_none(v) for v in value]
    return value


@dataclass(frozen=True, slots=True)
class GroundCommand:
    """An authenticated command, as accepted by ``CommandVerifier``."""

    kind: GroundCommandKind
    sender: str
    nonce_ns: int
    cmd_id: str


@dataclass(frozen=True, slots=True)
class CommandRejected:
    """A command that failed parsing or authentication. ``cmd_id`` is empty when unreadable."""

    reason: str
    counter: str  # which counter it raised: bad_json, bad_schema, unknown_cmd, bad_mac, replayed, stale, no_key
    cmd_id: str = ""
    kind: str = ""


@dataclass(frozen=True, slots=True)
class CommandReply:
    cmd_id: str
    kind: str
    accepted: bool
    reason: str

    def to_json(self) -> bytes:
        return to_json({"id": self.cmd_id, "cmd": self.kind, "accepted": self.accepted, "reason": self.reason})

    @staticmethod
    def from_json(payload: bytes) -> CommandReply:
        obj = json.loads(payload.decode("utf-8"))
        if not isinstance(obj, dict) or obj.get("schema") != SCHEMA_VERSION:
            raise ValueError(f"reply is not a schema-{SCHEMA_VERSION} object: {payload[:80]!r}")
        return CommandReply(str(obj["id"]), str(obj["cmd"]), bool(obj["accepted"]), str(obj["reason"]))


def sign_command(key_bytes: bytes, kind: GroundCommandKind, sender: str, nonce_ns: int, cmd_id: str) -> bytes:
    """The bytes ``ground send`` puts on ``spero/<vehicle>/cmd``."""
    body: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "cmd": kind.value,
        "sender": sender,
        "nonce": int(nonce_ns),
        "id": cmd_id,
    }
    body["mac"] = hmac.new(key_bytes, _canonical(body), hashlib.sha256).hexdigest()
    return _canonical(body)


@dataclass(slots=True)
class CommandVerifier:
    """Parses and authenticates command payloads; counts every rejection by cause.

    ``key`` None = no key configured: every command is refused (``no_key``)."""

    key: bytes | None
    window_s: float = 10.0
    counters: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("accepted", "bad_json", "bad_schema", "unknown_cmd", "bad_mac", "replayed", "stale", "no_key"), 0
        )
    )
    _last_nonce: dict[str, int] = field(default_factory=dict)

    def _reject(self, counter: str, reason: str, cmd_id: str = "", kind: str = "") -> CommandRejected:
        self.counters[counter] += 1
        return CommandRejected(reason, counter, cmd_id, kind)

    def verify(self, payload: bytes, now_unix_ns: int) -> GroundCommand | CommandRejected:
        try:
            obj = json.loads(payload.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            return self._reject("bad_json", f"command is not UTF-8 JSON: {exc}")
        if not isinstance(obj, dict):
            return self._reject("bad_json", "command is not a JSON object")
        cmd_id = str(obj["id"]) if isinstance(obj.get("id"), str) else ""
        kind_s = str(obj["cmd"]) if isinstance(obj.get("cmd"), str) else ""
        if obj.get("schema") != SCHEMA_VERSION:
            why = f"schema {obj.get('schema')!r}, expected {SCHEMA_VERSION}"
            return self._reject("bad_schema", why, cmd_id, kind_s)
        sender, nonce, mac = obj.get("sender"), obj.get("nonce"), obj.get("mac")
        nonce_ok = isinstance(nonce, int) and not isinstance(nonce, bool)
        if not isinstance(sender, str) or not nonce_ok or not isinstance(mac, str):
            return self._reject("bad_schema", "command needs string sender, integer nonce, string mac", cmd_id, kind_s)
        assert isinstance(nonce, int)
        if self.key is None:
            return self._reject("no_key", "ground commands disabled: no key configured", cmd_id, kind_s)
        unsigned = {k: v for k, v in obj.items() if k != "mac"}
        try:
            expected = hmac.new(self.key, _canonical(unsigned), hashlib.sha256).hexdigest()
        except ValueError as exc:  # NaN/inf smuggled into the object
            return self._reject("bad_json", f"command is not canonical JSON: {exc}", cmd_id, kind_s)
        if not hmac.compare_digest(expected, mac):
            return self._reject("bad_mac", "authentication failed (bad HMAC)", cmd_id, kind_s)
        try:
            kind = GroundCommandKind(kind_s)
        except ValueError:
            return self._reject("unknown_cmd", f"unknown command {kind_s!r}", cmd_id, kind_s)
        if abs(now_unix_ns - nonce) > self.window_s * 1e9:
            return self._reject(
                "stale", f"nonce {abs(now_unix_ns - nonce) / 1e9:.1f} s from vehicle clock (window {self.window_s} s)",
                cmd_id, kind_s,
            )  # fmt: skip
        last = self._last_nonce.get(sender)
        if last is not None and nonce <= last:
            return self._reject("replayed", "replayed or out-of-order nonce", cmd_id, kind_s)
        self._last_nonce[sender] = nonce
        self.counters["accepted"] += 1
        return GroundCommand(kind, sender, nonce, cmd_id)


# ---- arbitration ----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RcSwitches:
    """The pilot's switches this tick. ``valid`` false = no fresh RC_CHANNELS (absent or lost)."""

    kill: bool
    arm: bool
    command: Command
    valid: bool = True


@dataclass(frozen=True, slots=True)
class Decision:
    """The inputs the state machine takes this tick, and the answer to the ground command.

    ``arm``/``command`` None = "no opinion this tick": the daemon keeps its own RC-loss handling (it
    never disarms in the air on RC loss). ``ground_accepted`` None = there was no ground command."""

    kill: bool
    arm: bool | None
    command: Command | None
    ground_accepted: bool | None = None
    reason: str = ""


_CMD_NAME = {Command.NULL: "NULL", Command.VTOL: "VTOL", Command.FORWARD_FLIGHT: "FORWARD_FLIGHT"}


def arbitrate(rc: RcSwitches, ground: GroundCommand | None) -> Decision:
    """Kill from any source wins; otherwise the RC switches are authoritative.

    1. RC kill or ground ``kill``: kill. Ground ``kill`` is always accepted.
    2. RC kill on: every other ground command is refused.
    3. RC valid: inputs are the RC's. A ground arm/disarm/vtol/forward-flight is accepted only when the
       RC already agrees, refused (naming the switch) when it contradicts.
    4. RC not valid: ground ``disarm`` and ``vtol`` (the safe directions) are accepted and override;
       ``arm`` and ``forward-flight`` are refused: nothing starts without a live pilot.
    """
    kind = ground.kind if ground is not None else None
    if kind is GroundCommandKind.KILL:
        return Decision(True, rc.arm if rc.valid else None, rc.command if rc.valid else None, True, "kill")
    if rc.valid and rc.kill:
        refusal = None if kind is None else "RC kill switch is on"
        return Decision(True, rc.arm, rc.command, None if kind is None else False, refusal or "")
    if rc.valid:
        if kind is None:
            return Decision(False, rc.arm, rc.command)
        if kind in (GroundCommandKind.ARM, GroundCommandKind.DISARM):
            want = kind is GroundCommandKind.ARM
            if rc.arm == want:
                return Decision(False, rc.arm, rc.command, True, "agrees with the RC arm switch")
            pos = "ARM" if rc.arm else "DISARM"
            return Decision(False, rc.arm, rc.command, False, f"contradicts the RC arm switch ({pos})")
        want_cmd = Command.VTOL if kind is GroundCommandKind.VTOL else Command.FORWARD_FLIGHT
        if rc.command == want_cmd:
            return Decision(False, rc.arm, rc.command, True, "agrees with the RC mode switch")
        return Decision(False, rc.arm, rc.command, False, f"contradicts the RC mode switch ({_CMD_NAME[rc.command]})")
    # RC not valid
    if kind is None:
        return Decision(False, None, None)
    if kind is GroundCommandKind.DISARM:
        return Decision(False, False, None, True, "no RC: disarm accepted")
    if kind is GroundCommandKind.VTOL:
        return Decision(False, None, Command.VTOL, True, "no RC: VTOL accepted")
    return Decision(False, None, None, False, f"no RC: {kind.value} needs the pilot's switches live")
