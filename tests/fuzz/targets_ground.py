"""Fuzz targets: the ground link's parsers of untrusted bytes (spero_onboard/ground/).

- ``ground-command``: the vehicle's ``CommandVerifier.verify`` (never raises). An accepted command must be
  exactly one of the seeds' signed commands: anything else accepted is a forged or altered command.
- ``ground-command-parse``: ``parse_command``, which may raise only ``CommandError`` and returns only fields
  in their documented form, exactly what its json path (``_parse_slowly``) returns for the same bytes.
- ``ground-reply`` / ``ground-telemetry``: the operator side's decoders (``CommandReply.from_json``,
  ``decode_telemetry``), which may raise only ValueError.
- ``ground-replay-store``: the replay store's file (``parse_store``, never raises), whose marks must be in
  range: a corrupt file never gives a mark that could open the door.
"""

from __future__ import annotations

import json

from spero_onboard.ground.protocol import (
    CMD_ID_RE,
    COMMAND_SCHEMA,
    KEY_ID_RE,
    CommandError,
    CommandRejected,
    CommandReply,
    CommandVerifier,
    GroundCommand,
    GroundCommandKind,
    SignedCommand,
    _parse_slowly,
    decode_telemetry,
    parse_command,
    sign_command,
    to_json,
)
from spero_onboard.ground.replay_store import Loaded, parse_store
from tests.fuzz.harness import FuzzTarget

KEYS = {"gcs-laptop": b"0123456789abcdef0123456789abcdef", "pilot_2": b"a second key: 16+ bytes long...."}
NOW = 1_800_000_000_000_000_000


def _signed() -> list[tuple[bytes, GroundCommand]]:
    out = []
    for i, kind in enumerate(GroundCommandKind):
        kid = "gcs-laptop" if i % 2 == 0 else "pilot_2"
        nonce = NOW + i * 1_000_003
        cmd_id = f"{i:02d}9f0c1e2d3c4b5a69788796a5b4c3d2e1"
        out.append((sign_command(KEYS[kid], kind, kid, nonce, cmd_id), GroundCommand(kind, kid, nonce, cmd_id)))
    return out


SIGNED = _signed()
GENUINE = dict(SIGNED)


def _command_seeds() -> list[bytes]:
    hostile = [
        json.dumps({"schema": 1, "cmd": "arm", "sender": "gcs", "nonce": NOW, "id": "x", "mac": "0" * 64}).encode(),
        b'{"cmd":"kill","id":"x","key":"gcs-laptop","mac":"' + b"f" * 64 + b'","nonce":' + b"9" * 40 + b',"schema":2}',
    ]
    return [p for p, _ in SIGNED] + hostile


def _verify(data: bytes) -> object:
    return CommandVerifier(KEYS, window_s=300.0).verify(data, NOW)


def _check_verify(data: bytes, result: object) -> str | None:
    if isinstance(result, CommandRejected):
        return None
    if not isinstance(result, GroundCommand):
        return f"verify answered {type(result).__name__}"
    if GENUINE.get(data) != result:
        return f"accepted a command that was never signed as such: {result}"
    return None


def _check_parse(_data: bytes, result: object) -> str | None:
    if not isinstance(result, SignedCommand):
        return f"parse_command answered {type(result).__name__}"
    ok = (
        KEY_ID_RE.fullmatch(result.key_id) and CMD_ID_RE.fullmatch(result.cmd_id) and 0 < result.nonce_ns < 2**63
        and len(result.mac) == 64 and isinstance(result.kind, str)
    )  # fmt: skip
    if not ok:
        return f"a field out of its documented form: {result}"
    try:  # differential: the fast path (one regular expression) and json must agree on every payload
        slow = _parse_slowly(_data)
    except CommandError as exc:
        return f"parsed by the fast path, refused by json: {exc}"
    return None if slow == result else f"fast path {result} != json {slow}"


def _reply_seeds() -> list[bytes]:
    return [
        CommandReply("9f0c1e2d", "arm", False, "contradicts the RC arm switch (DISARM)").to_json(),
        CommandReply("x", "kill", True, "kill").to_json(),
    ]


def _telemetry_seeds() -> list[bytes]:
    return [
        to_json({"t_s": 12.5, "state": "VTOL", "state_num": 3, "reason": "rotor at hover speed"}),
        to_json({"t_s": 1.0, "links": {"fc1": {"up": True, "armed": False}}, "loop": {"overruns": 0}, "x": [1.0]}),
    ]


def _store_seeds() -> list[bytes]:
    return [
        json.dumps({"schema": 1, "high_water_ns": {"gcs-laptop": NOW, "pilot_2": NOW + 5}}).encode(),
        json.dumps({"schema": 1, "high_water_ns": {}}).encode(),
    ]


def _check_store(_data: bytes, result: object) -> str | None:
    if not isinstance(result, Loaded):
        return f"parse_store answered {type(result).__name__}"
    for k, v in result.marks.items():
        if not KEY_ID_RE.fullmatch(k) or not 0 < v < 2**63:
            return f"mark {k!r}={v!r} out of range"
    if result.problem and result.marks:
        return "a corrupt store gave marks"
    return None


def _reply(data: bytes) -> object:
    return CommandReply.from_json(data)


assert COMMAND_SCHEMA == 2  # the seeds are schema-2 commands

TARGETS = [
    FuzzTarget("ground-command", _command_seeds, _verify, allowed=(), check=_check_verify, max_len=4096),
    FuzzTarget(
        "ground-command-parse", _command_seeds, parse_command, allowed=(CommandError,), check=_check_parse, max_len=4096
    ),
    FuzzTarget("ground-reply", _reply_seeds, _reply, allowed=(ValueError,), max_len=4096),
    FuzzTarget("ground-telemetry", _telemetry_seeds, decode_telemetry, allowed=(ValueError,), max_len=1 << 17),
    FuzzTarget("ground-replay-store", _store_seeds, parse_store, allowed=(), check=_check_store, max_len=1 << 17),
]
