"""Ground link protocol: authentication, replay protection and the RC/ground arbitration (pure)."""

from __future__ import annotations

import json

import pytest

from spero_onboard.core.states import Command
from spero_onboard.ground.protocol import (
    SCHEMA_VERSION,
    CommandRejected,
    CommandReply,
    CommandVerifier,
    GroundCommand,
    GroundCommandKind,
    RcSwitches,
    arbitrate,
    key,
    sign_command,
    to_json,
)

pytestmark = pytest.mark.unit

K = b"0123456789abcdef0123456789abcdef"
NOW = 1_800_000_000_000_000_000


def _cmd(kind: GroundCommandKind, nonce: int = NOW, sender: str = "gcs", key_bytes: bytes = K) -> bytes:
    return sign_command(key_bytes, kind, sender, nonce, f"id-{nonce}")


def test_signed_command_verifies() -> None:
    v = CommandVerifier(K)
    got = v.verify(_cmd(GroundCommandKind.FORWARD_FLIGHT), NOW)
    assert got == GroundCommand(GroundCommandKind.FORWARD_FLIGHT, "gcs", NOW, f"id-{NOW}")
    assert v.counters["accepted"] == 1


def test_wrong_key_is_refused_and_counted() -> None:
    v = CommandVerifier(K)
    got = v.verify(_cmd(GroundCommandKind.ARM, key_bytes=b"another key, 32 bytes long......"), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "bad_mac"
    assert got.cmd_id == f"id-{NOW}"
    assert v.counters["bad_mac"] == 1
    assert v.counters["accepted"] == 0


def test_tampered_field_breaks_the_mac() -> None:
    obj = json.loads(_cmd(GroundCommandKind.DISARM))
    obj["cmd"] = "arm"
    got = CommandVerifier(K).verify(json.dumps(obj).encode(), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "bad_mac"


def test_replayed_nonce_is_refused_but_a_newer_one_passes() -> None:
    v = CommandVerifier(K)
    first = _cmd(GroundCommandKind.ARM, NOW)
    assert isinstance(v.verify(first, NOW), GroundCommand)
    again = v.verify(first, NOW + 1000)
    assert isinstance(again, CommandRejected)
    assert again.counter == "replayed"
    older = v.verify(_cmd(GroundCommandKind.ARM, NOW - 1), NOW)
    assert isinstance(older, CommandRejected)
    assert older.counter == "replayed"
    assert isinstance(v.verify(_cmd(GroundCommandKind.ARM, NOW + 1), NOW), GroundCommand)
    # nonces are per sender
    assert isinstance(v.verify(_cmd(GroundCommandKind.ARM, NOW, sender="other"), NOW), GroundCommand)
    assert v.counters["replayed"] == 2


def test_nonce_outside_the_window_is_stale_even_for_a_fresh_verifier() -> None:
    v = CommandVerifier(K, window_s=10.0)  # e.g. after a daemon restart
    got = v.verify(_cmd(GroundCommandKind.KILL, NOW - 11 * 10**9), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "stale"
    assert isinstance(v.verify(_cmd(GroundCommandKind.KILL, NOW - 9 * 10**9), NOW), GroundCommand)


@pytest.mark.parametrize(
    ("payload", "counter"),
    [
        (b"\xff\xfe", "bad_json"),
        (b"[1, 2]", "bad_json"),
        (json.dumps({"schema": 99, "cmd": "arm"}).encode(), "bad_schema"),
        (
            json.dumps({"schema": SCHEMA_VERSION, "cmd": "arm", "sender": "x", "nonce": "1", "mac": ""}).encode(),
            "bad_schema",
        ),
    ],
)
def test_malformed_payloads_are_counted_by_cause(payload: bytes, counter: str) -> None:
    v = CommandVerifier(K)
    got = v.verify(payload, NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == counter
    assert v.counters[counter] == 1


def test_unknown_command_with_valid_mac() -> None:
    body = {"schema": SCHEMA_VERSION, "cmd": "self-destruct", "sender": "g", "nonce": NOW, "id": "x"}
    import hashlib
    import hmac

    canon = json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    body["mac"] = hmac.new(K, canon, hashlib.sha256).hexdigest()
    got = CommandVerifier(K).verify(json.dumps(body).encode(), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "unknown_cmd"


def test_no_key_refuses_everything() -> None:
    got = CommandVerifier(None).verify(_cmd(GroundCommandKind.KILL), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "no_key"


def test_reply_and_telemetry_json() -> None:
    r = CommandReply("abc", "arm", False, "contradicts the RC arm switch (DISARM)")
    assert CommandReply.from_json(r.to_json()) == r
    body = json.loads(to_json({"x": float("nan"), "v": [1.0, float("inf")]}))
    assert body == {"schema": SCHEMA_VERSION, "x": None, "v": [1.0, None]}
    assert key("spero1", "cmd/reply") == "spero/spero1/cmd/reply"


# ---- arbitration: one case per rule --------------------------------------------------------------

RC_VTOL_ARMED = RcSwitches(kill=False, arm=True, command=Command.VTOL)
RC_DISARMED = RcSwitches(kill=False, arm=False, command=Command.NULL)
RC_KILL = RcSwitches(kill=True, arm=True, command=Command.VTOL)
RC_LOST = RcSwitches(kill=False, arm=True, command=Command.VTOL, valid=False)


def g(kind: GroundCommandKind) -> GroundCommand:
    return GroundCommand(kind, "gcs", NOW, "id")


def test_rule_no_ground_command_rc_inputs_pass_through() -> None:
    d = arbitrate(RC_VTOL_ARMED, None)
    assert (d.kill, d.arm, d.command, d.ground_accepted) == (False, True, Command.VTOL, None)


def test_rule_rc_kill_wins() -> None:
    d = arbitrate(RC_KILL, None)
    assert d.kill


def test_rule_ground_kill_wins_over_rc() -> None:
    d = arbitrate(RC_VTOL_ARMED, g(GroundCommandKind.KILL))
    assert d.kill
    assert d.ground_accepted is True


def test_rule_ground_kill_wins_without_rc() -> None:
    d = arbitrate(RC_LOST, g(GroundCommandKind.KILL))
    assert d.kill
    assert d.ground_accepted is True


def test_rule_rc_kill_refuses_other_ground_commands() -> None:
    d = arbitrate(RC_KILL, g(GroundCommandKind.ARM))
    assert d.kill
    assert d.ground_accepted is False
    assert "kill" in d.reason


def test_rule_ground_arm_contradicting_rc_is_refused() -> None:
    d = arbitrate(RC_DISARMED, g(GroundCommandKind.ARM))
    assert d.ground_accepted is False
    assert d.arm is False
    assert "arm switch" in d.reason


def test_rule_ground_disarm_contradicting_rc_is_refused() -> None:
    d = arbitrate(RC_VTOL_ARMED, g(GroundCommandKind.DISARM))
    assert d.ground_accepted is False
    assert d.arm is True


def test_rule_ground_mode_contradicting_rc_is_refused() -> None:
    d = arbitrate(RC_VTOL_ARMED, g(GroundCommandKind.FORWARD_FLIGHT))
    assert d.ground_accepted is False
    assert d.command is Command.VTOL
    assert "mode switch (VTOL)" in d.reason


def test_rule_ground_command_agreeing_with_rc_is_accepted() -> None:
    assert arbitrate(RC_VTOL_ARMED, g(GroundCommandKind.VTOL)).ground_accepted is True
    assert arbitrate(RC_VTOL_ARMED, g(GroundCommandKind.ARM)).ground_accepted is True
    assert arbitrate(RC_DISARMED, g(GroundCommandKind.DISARM)).ground_accepted is True


def test_rule_no_rc_safe_directions_accepted() -> None:
    d = arbitrate(RC_LOST, g(GroundCommandKind.DISARM))
    assert (d.ground_accepted, d.arm, d.command) == (True, False, None)
    d = arbitrate(RC_LOST, g(GroundCommandKind.VTOL))
    assert (d.ground_accepted, d.arm, d.command) == (True, None, Command.VTOL)


def test_rule_no_rc_nothing_starts() -> None:
    for kind in (GroundCommandKind.ARM, GroundCommandKind.FORWARD_FLIGHT):
        d = arbitrate(RC_LOST, g(kind))
        assert d.ground_accepted is False
        assert (d.arm, d.command) == (None, None)


def test_rule_no_rc_and_no_command_has_no_opinion() -> None:
    d = arbitrate(RC_LOST, None)
    assert (d.kill, d.arm, d.command) == (False, None, None)
