"""The ground link's wire protocol and decisions (pure: no zenoh, no clocks read, no files; docs/ground.md).

Key space ``spero/<vehicle>/...``: ``state``, ``pose``, ``health``, ``events`` (vehicle -> ground),
``cmd`` (ground -> vehicle) and ``cmd/reply`` (vehicle -> ground). Telemetry payloads are UTF-8 JSON
objects with ``"schema": SCHEMA_VERSION``.

A command is one flat JSON object in canonical form (sorted keys, no spaces, ASCII), at most
``MAX_COMMAND_BYTES`` long, with exactly the fields ``schema`` (``COMMAND_SCHEMA``), ``cmd``, ``key`` (the
id of the sender's key), ``nonce`` (the sender's Unix time in integer ns), ``id`` and ``mac`` = hex
HMAC-SHA256, under the key named by ``key``, of the canonical JSON of the object without ``mac``. The
sender IS the key: a command names no other identity. ``parse_command`` checks the form and raises only
``CommandError``; ``CommandVerifier.verify`` never raises: it answers a ``GroundCommand`` or a counted
``CommandRejected``. A nonce is accepted only when it is within ``window_s`` of the receiver's clock,
newer than the receiver's ``floor_ns`` (the daemon's start) and strictly newer than the high-water mark
of that key (which the link persists, ground/replay_store.py), so a recorded command cannot be replayed,
not even after the daemon restarts.

``arbitrate`` is the rule between the pilot's RC switches and a ground command (SPEC section 2).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from spero_onboard.core.frozen import fast_init
from spero_onboard.core.states import Command

SCHEMA_VERSION = 1  # telemetry and replies
COMMAND_SCHEMA = 2  # commands: 2 = signed under a key id (1 named a self-declared sender, now refused)
KEY_PREFIX = "spero"
MAX_COMMAND_BYTES = 1024  # a canonical command is about 230 bytes; anything longer is refused unread
MAX_TELEMETRY_BYTES = 65536  # the operator side's bound on a telemetry or reply payload
KEY_ID_RE = re.compile(r"[A-Za-z0-9_\-]{1,32}")
CMD_ID_RE = re.compile(r"[A-Za-z0-9_\-]{1,64}")
_MAC_RE = re.compile(r"[0-9a-f]{64}")
_MAX_INT_DIGITS = 19  # nonces are < 2**63 ns (year 2262)
_FIELDS = frozenset({"schema", "cmd", "key", "nonce", "id", "mac"})
REJECTION_COUNTERS = (
    "too_big", "bad_json", "bad_schema", "no_key", "unknown_key", "bad_mac", "unknown_cmd", "stale", "replayed",
)  # fmt: skip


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
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("ascii")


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


def decode_telemetry(payload: bytes) -> dict[str, Any]:
    """A telemetry or reply payload as a JSON object (operator side). Raises only ValueError: too long
    (over ``MAX_TELEMETRY_BYTES``, refused unread), not UTF-8, not JSON, nested too deep, or not an object."""
    if len(payload) > MAX_TELEMETRY_BYTES:
        raise ValueError(f"payload of {len(payload)} bytes (limit {MAX_TELEMETRY_BYTES})")
    try:
        obj = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"not UTF-8 JSON: {type(exc).__name__}") from exc
    except ValueError as exc:  # JSONDecodeError, an integer over Python's digit limit
        raise ValueError(f"not UTF-8 JSON: {exc}") from exc
    if not isinstance(obj, dict):
        raise ValueError("not a JSON object")
    return obj


@dataclass(frozen=True, slots=True)
class GroundCommand:
    """An authenticated command, as accepted by ``CommandVerifier``. ``sender`` is the id of the key
    that signed it (whoever holds that key), never a name the payload claims."""

    kind: GroundCommandKind
    sender: str
    nonce_ns: int
    cmd_id: str


@dataclass(frozen=True, slots=True)
class CommandRejected:
    """A command that failed parsing or authentication. ``cmd_id`` is empty when unreadable."""

    reason: str
    counter: str  # which counter it raised: one of REJECTION_COUNTERS
    cmd_id: str = ""
    kind: str = ""


class CommandError(ValueError):
    """``parse_command``'s one error: the payload is not a well-formed command. ``counter`` names the
    cause (too_big, bad_json, bad_schema); ``cmd_id``/``kind`` are filled when they could be read."""

    def __init__(self, counter: str, reason: str, cmd_id: str = "", kind: str = "") -> None:
        super().__init__(reason)
        self.counter = counter
        self.reason = reason
        self.cmd_id = cmd_id
        self.kind = kind


@dataclass(frozen=True, slots=True)
class SignedCommand:
    """A well-formed command, not yet authenticated: what ``parse_command`` returns."""

    kind: str
    key_id: str
    nonce_ns: int
    cmd_id: str
    mac: str
    signed: bytes  # the canonical bytes the MAC covers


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
        """Raises only ValueError (operator side: the reply comes from the network)."""
        obj = decode_telemetry(payload)
        if obj.get("schema") != SCHEMA_VERSION:
            raise ValueError(f"reply is not a schema-{SCHEMA_VERSION} object: {payload[:80]!r}")
        cmd_id, kind, accepted, reason = obj.get("id"), obj.get("cmd"), obj.get("accepted"), obj.get("reason")
        if not (isinstance(cmd_id, str) and isinstance(kind, str) and isinstance(accepted, bool)):
            raise ValueError(f"reply needs string id and cmd and boolean accepted: {payload[:80]!r}")
        return CommandReply(cmd_id, kind, accepted, reason if isinstance(reason, str) else "")


def sign_command(key_bytes: bytes, kind: GroundCommandKind, key_id: str, nonce_ns: int, cmd_id: str) -> bytes:
    """The bytes ``ground send`` puts on ``spero/<vehicle>/cmd``: signed with the key whose id is ``key_id``."""
    body: dict[str, Any] = {
        "schema": COMMAND_SCHEMA,
        "cmd": kind.value,
        "key": key_id,
        "nonce": int(nonce_ns),
        "id": cmd_id,
    }
    body["mac"] = hmac.new(key_bytes, _canonical(body), hashlib.sha256).hexdigest()
    return _canonical(body)


# ---- parsing: bounded in size before decoding, in depth and number length while decoding ----------------


def _int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise CommandError("bad_schema", f"integer of {len(text)} digits (at most {_MAX_INT_DIGITS})")
    return int(text)


def _no_float(text: str) -> float:
    raise CommandError("bad_schema", f"a command has no fractional numbers, got {text[:24]}")


def _no_constant(text: str) -> float:
    raise CommandError("bad_schema", f"{text} is not a JSON number")


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise CommandError("bad_json", f"field {k[:32]!r} appears twice")
        out[k] = v
    return out


def _text(obj: dict[str, Any], name: str, pattern: re.Pattern[str]) -> str:
    v = obj.get(name)
    return v if isinstance(v, str) and pattern.fullmatch(v) else ""


_KIND_RE = re.compile("|".join(re.escape(k.value) for k in GroundCommandKind))


# The canonical form, whole: fields in sorted order, each in its documented form (no escapes can occur in
# these character sets, so the bytes are the values). A payload that matches is parsed without json; one
# that does not goes through json below, only to name what is wrong with it.
_CANONICAL_RE = re.compile(
    rb'\{"cmd":"(?P<cmd>[a-z\-]{1,16})","id":"(?P<id>[A-Za-z0-9_\-]{1,64})","key":"(?P<key>[A-Za-z0-9_\-]{1,32})",'
    rb'(?P<mac_field>"mac":"(?P<mac>[0-9a-f]{64})",)"nonce":(?P<nonce>[1-9][0-9]{0,18}),"schema":'
    + str(COMMAND_SCHEMA).encode()
    + rb"\}"
)


def parse_command(payload: bytes) -> SignedCommand:
    """The command in ``payload``, checked for form (not authenticated). Raises only ``CommandError``.

    Over ``MAX_COMMAND_BYTES`` is refused before anything is decoded. A command in its canonical form is
    matched whole by one regular expression (the common case, and the cheap one under a flood of
    well-formed forgeries); anything else is refused, after json has named the problem: a command is ASCII
    and one flat object (no arrays, no nested objects), so nesting cannot recurse; integers longer than 19
    digits, fractions, NaN/Infinity, duplicate fields, missing or extra fields, and a form other than the
    canonical one are refused."""
    if len(payload) > MAX_COMMAND_BYTES:
        raise CommandError("too_big", f"command of {len(payload)} bytes refused unread (limit {MAX_COMMAND_BYTES})")
    m = _CANONICAL_RE.fullmatch(payload)
    if m is not None:
        nonce = int(m["nonce"])
        if nonce < 2**63:
            a, b = m.span("mac_field")
            cmd_id, kind = m["id"].decode(), m["cmd"].decode()
            return SignedCommand(kind, m["key"].decode(), nonce, cmd_id, m["mac"].decode(), payload[:a] + payload[b:])
    return _parse_slowly(payload)


def _parse_slowly(payload: bytes) -> SignedCommand:
    """``parse_command`` for a payload that is not canonical: json names what is wrong (or, for a payload the
    expression refused that is canonical after all, parses it the same way)."""
    try:
        text = payload.decode("ascii")
    except UnicodeDecodeError as exc:
        raise CommandError("bad_json", f"command is not ASCII (byte {exc.start})") from exc
    if text.count("{") != 1 or "[" in text:
        raise CommandError("bad_json", "command is not one flat JSON object")
    try:
        obj = json.loads(text, parse_int=_int, parse_float=_no_float, parse_constant=_no_constant,
                         object_pairs_hook=_unique)  # fmt: skip
    except CommandError:
        raise
    except (ValueError, RecursionError) as exc:  # JSONDecodeError is a ValueError
        raise CommandError("bad_json", f"command is not JSON: {str(exc)[:80]}") from exc
    if not isinstance(obj, dict):
        raise CommandError("bad_json", "command is not a JSON object")
    cmd_id, kind = _text(obj, "id", CMD_ID_RE), _text(obj, "cmd", _KIND_RE)
    schema = obj.get("schema")
    if schema != COMMAND_SCHEMA or isinstance(schema, bool):
        why = f"schema {schema!r}, expected {COMMAND_SCHEMA}"
        if schema == 1:
            why += " (a schema-1 command names its own sender; update the sender's spero-onboard)"
        raise CommandError("bad_schema", why, cmd_id, kind)
    if set(obj) != _FIELDS:
        missing, extra = sorted(_FIELDS - set(obj)), sorted(set(obj) - _FIELDS)
        raise CommandError("bad_schema", f"fields: missing {missing}, unexpected {[e[:32] for e in extra]}",
                           cmd_id, kind)  # fmt: skip
    nonce = obj["nonce"]
    if not isinstance(obj["cmd"], str) or not isinstance(obj["key"], str) or not KEY_ID_RE.fullmatch(obj["key"]):
        raise CommandError("bad_schema", "cmd must be a string and key a key id ([A-Za-z0-9_-], 1..32)", cmd_id, kind)
    if not isinstance(nonce, int) or isinstance(nonce, bool) or not 0 < nonce < 2**63:
        raise CommandError("bad_schema", "nonce must be a positive integer (Unix time in ns)", cmd_id, kind)
    if not cmd_id or not isinstance(obj["mac"], str) or not _MAC_RE.fullmatch(obj["mac"]):
        raise CommandError("bad_schema", "id must be [A-Za-z0-9_-] (1..64) and mac 64 lowercase hex", cmd_id, kind)
    if _canonical(obj) != payload:
        raise CommandError("bad_json", "command is not in canonical form (sorted keys, no spaces)", cmd_id, kind)
    unsigned = {k: v for k, v in obj.items() if k != "mac"}
    return SignedCommand(obj["cmd"], obj["key"], nonce, cmd_id, obj["mac"], _canonical(unsigned))


@dataclass(slots=True)
class CommandVerifier:
    """Parses and authenticates command payloads; counts every rejection by cause. Never raises.

    ``keys``: key id -> key. Empty = no key configured: every command is refused (``no_key``).
    ``high_water_ns``: the newest nonce accepted per key id (the link loads and persists it);
    ``floor_ns``: nonces at or below it are refused (the link sets the daemon's start time)."""

    keys: Mapping[str, bytes]
    window_s: float = 10.0
    floor_ns: int = 0
    high_water_ns: dict[str, int] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys(("accepted", *REJECTION_COUNTERS), 0))

    def _reject(self, counter: str, reason: str, cmd_id: str = "", kind: str = "") -> CommandRejected:
        self.counters[counter] += 1
        return CommandRejected(reason, counter, cmd_id, kind)

    def verify(self, payload: bytes, now_unix_ns: int) -> GroundCommand | CommandRejected:
        try:
            sc = parse_command(payload)
        except CommandError as exc:
            return self._reject(exc.counter, exc.reason, exc.cmd_id, exc.kind)
        ids = (sc.cmd_id, sc.kind)
        if not self.keys:
            return self._reject("no_key", "ground commands disabled: no key configured", *ids)
        key_bytes = self.keys.get(sc.key_id)
        if key_bytes is None:
            return self._reject("unknown_key", f"no key {sc.key_id!r} on the vehicle", *ids)
        expected = hmac.new(key_bytes, sc.signed, hashlib.sha256).hexdigest()
        if not hmac.compare_digest(expected, sc.mac):
            return self._reject("bad_mac", "authentication failed (bad HMAC)", *ids)
        try:
            kind = GroundCommandKind(sc.kind)
        except ValueError:
            return self._reject("unknown_cmd", f"unknown command {sc.kind[:32]!r}", *ids)
        skew_s = abs(now_unix_ns - sc.nonce_ns) / 1e9
        if skew_s > self.window_s:
            why = f"nonce {skew_s:.1f} s from vehicle clock (window {self.window_s} s)"
            return self._reject("stale", why, *ids)
        if sc.nonce_ns <= self.floor_ns:
            return self._reject("replayed", "nonce older than the daemon's start (a command sent before it)", *ids)
        last = self.high_water_ns.get(sc.key_id)
        if last is not None and sc.nonce_ns <= last:
            return self._reject("replayed", "replayed or out-of-order nonce", *ids)
        self.high_water_ns[sc.key_id] = sc.nonce_ns
        self.counters["accepted"] += 1
        return GroundCommand(kind, sc.key_id, sc.nonce_ns, sc.cmd_id)


# ---- arbitration ----------------------------------------------------------------------------------


@fast_init
@dataclass(frozen=True, slots=True)
class RcSwitches:
    """The pilot's switches this tick. ``valid`` false = no fresh RC_CHANNELS (absent or lost)."""

    kill: bool
    arm: bool
    command: Command
    valid: bool = True


@fast_init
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


# ---- flood limits ---------------------------------------------------------------------------------


@dataclass(slots=True)
class RateLimiter:
    """Per-sender token buckets: ``rate_per_s`` commands a second, bursts of ``burst``. Time is passed in."""

    rate_per_s: float
    burst: int
    _tokens: dict[str, tuple[float, float]] = field(default_factory=dict)  # sender -> (tokens, at_s)

    def allow(self, sender: str, now_s: float) -> bool:
        tokens, at_s = self._tokens.get(sender, (float(self.burst), now_s))
        tokens = min(float(self.burst), tokens + max(0.0, now_s - at_s) * self.rate_per_s)
        ok = tokens >= 1.0
        self._tokens[sender] = (tokens - 1.0 if ok else tokens, now_s)
        return ok
