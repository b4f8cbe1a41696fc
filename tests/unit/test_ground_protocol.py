"""Ground link protocol: parsing hostile bytes, authentication by key id, replay protection, the
per-sender rate limit and the RC/ground arbitration (pure)."""

from __future__ import annotations

import hashlib
import hmac
import json

import pytest

from spero_onboard.core.states import Command
from spero_onboard.ground.protocol import (
    COMMAND_SCHEMA,
    MAX_COMMAND_BYTES,
    SCHEMA_VERSION,
    CommandError,
    CommandRejected,
    CommandReply,
    CommandVerifier,
    GroundCommand,
    GroundCommandKind,
    RateLimiter,
    RcSwitches,
    arbitrate,
    decode_telemetry,
    key,
    parse_command,
    sign_command,
    to_json,
)

pytestmark = pytest.mark.unit

K = b"0123456789abcdef0123456789abcdef"
K2 = b"another key, 32 bytes long......"
KEYS = {"gcs": K, "other": K2}
NOW = 1_800_000_000_000_000_000


def _cmd(kind: GroundCommandKind, nonce: int = NOW, key_id: str = "gcs", key_bytes: bytes = K) -> bytes:
    return sign_command(key_bytes, kind, key_id, nonce, f"id-{nonce}")


def _resign(body: dict[str, object], key_bytes: bytes = K) -> bytes:
    """``body`` (without mac) signed and in canonical form, whatever it holds."""
    canon = json.dumps(body, sort_keys=True, separators=(",", ":")).encode()
    body = {**body, "mac": hmac.new(key_bytes, canon, hashlib.sha256).hexdigest()}
    return json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


def _raw(nonce: bytes, mac: bytes = b"0" * 64) -> bytes:
    """A command with the nonce and mac written as given (bytes, so anything can be put there)."""
    return b'{"cmd":"arm","id":"x1","key":"gcs","mac":"' + mac + b'","nonce":' + nonce + b',"schema":2}'


def _body(**over: object) -> dict[str, object]:
    return {"schema": COMMAND_SCHEMA, "cmd": "arm", "key": "gcs", "nonce": NOW, "id": "x1", **over}


def test_signed_command_verifies_and_the_sender_is_the_key_id() -> None:
    v = CommandVerifier(KEYS)
    got = v.verify(_cmd(GroundCommandKind.FORWARD_FLIGHT), NOW)
    assert got == GroundCommand(GroundCommandKind.FORWARD_FLIGHT, "gcs", NOW, f"id-{NOW}")
    assert v.counters["accepted"] == 1


def test_a_key_holder_cannot_claim_another_sender() -> None:
    """Issue 14 "ground replay": any key holder could claim any `sender` name. Now the key id names the key
    that must verify: signing as "other" with gcs's key fails, and a `sender` field is refused outright."""
    v = CommandVerifier(KEYS)
    forged = v.verify(_cmd(GroundCommandKind.ARM, key_id="other", key_bytes=K), NOW)
    assert isinstance(forged, CommandRejected)
    assert forged.counter == "bad_mac"
    old_style = v.verify(_resign({**_body(), "sender": "other"}), NOW)
    assert isinstance(old_style, CommandRejected)
    assert old_style.counter == "bad_schema"
    unknown = v.verify(_cmd(GroundCommandKind.ARM, key_id="nobody"), NOW)
    assert isinstance(unknown, CommandRejected)
    assert unknown.counter == "unknown_key"


def test_wrong_key_is_refused_and_counted() -> None:
    v = CommandVerifier(KEYS)
    got = v.verify(_cmd(GroundCommandKind.ARM, key_bytes=b"not the key, but 32 bytes long.."), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "bad_mac"
    assert got.cmd_id == f"id-{NOW}"
    assert v.counters["bad_mac"] == 1
    assert v.counters["accepted"] == 0


def test_tampered_field_breaks_the_mac() -> None:
    obj = json.loads(_cmd(GroundCommandKind.DISARM))
    obj["cmd"] = "arm"
    got = CommandVerifier(KEYS).verify(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode(), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "bad_mac"


def test_replayed_nonce_is_refused_but_a_newer_one_passes() -> None:
    v = CommandVerifier(KEYS)
    first = _cmd(GroundCommandKind.ARM, NOW)
    assert isinstance(v.verify(first, NOW), GroundCommand)
    again = v.verify(first, NOW + 1000)
    assert isinstance(again, CommandRejected)
    assert again.counter == "replayed"
    older = v.verify(_cmd(GroundCommandKind.ARM, NOW - 1), NOW)
    assert isinstance(older, CommandRejected)
    assert older.counter == "replayed"
    assert isinstance(v.verify(_cmd(GroundCommandKind.ARM, NOW + 1), NOW), GroundCommand)
    # nonces are per key
    assert isinstance(v.verify(_cmd(GroundCommandKind.ARM, NOW, key_id="other", key_bytes=K2), NOW), GroundCommand)
    assert v.counters["replayed"] == 2
    assert v.high_water_ns == {"gcs": NOW + 1, "other": NOW}


def test_floor_refuses_commands_sent_before_the_start_and_marks_carry_over() -> None:
    """A restarted verifier (floor = its start, marks loaded from the store) refuses a recorded command."""
    recorded = _cmd(GroundCommandKind.ARM, NOW)
    restarted = CommandVerifier(KEYS, floor_ns=NOW + 2 * 10**9)
    got = restarted.verify(recorded, NOW + 3 * 10**9)  # inside the 10 s window
    assert isinstance(got, CommandRejected)
    assert got.counter == "replayed"
    clock_behind = CommandVerifier(KEYS, floor_ns=NOW - 60 * 10**9, high_water_ns={"gcs": NOW})
    got = clock_behind.verify(recorded, NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "replayed"


def test_nonce_outside_the_window_is_stale_even_for_a_fresh_verifier() -> None:
    v = CommandVerifier(KEYS, window_s=10.0)
    got = v.verify(_cmd(GroundCommandKind.KILL, NOW - 11 * 10**9), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "stale"
    assert isinstance(v.verify(_cmd(GroundCommandKind.KILL, NOW - 9 * 10**9), NOW), GroundCommand)


HOSTILE = [
    (b"\xff\xfe", "bad_json"),
    (b"[1, 2]", "bad_json"),
    (b"", "bad_json"),
    (b"{" * 5000 + b"}" * 5000, "too_big"),
    (b"[" * 400 + b"]" * 400, "bad_json"),
    (b'{"a":' * 100 + b"1" + b"}" * 100, "bad_json"),  # deep nesting: refused before json.loads recurses
    (json.dumps({"schema": 99, "cmd": "arm"}).encode(), "bad_schema"),
    (json.dumps({"schema": 1, "cmd": "arm", "sender": "x", "nonce": 1, "mac": ""}).encode(), "bad_schema"),
    (_resign(_body(nonce="1")), "bad_schema"),
    (_resign(_body(nonce=1.5)), "bad_schema"),
    (_resign(_body(nonce=True)), "bad_schema"),
    (_resign(_body(nonce=-5)), "bad_schema"),
    (_raw(b"9" * 5000), "too_big"),
    (_raw(b"9" * 600), "bad_schema"),  # a 600-digit integer, under the size bound
    (_raw(b"NaN"), "bad_schema"),
    (_raw(b"1", mac="é".encode() * 32), "bad_json"),
    (_raw(b"1", mac=b"\\u00e9" + b"0" * 58), "bad_schema"),
    (_resign(_body(mac_extra=1)), "bad_schema"),
    (_resign(_body(key="")), "bad_schema"),
    (_resign(_body(key="a/b")), "bad_schema"),
    (_resign(_body(id=["x"])), "bad_json"),
    (_resign(_body(cmd={"a": 1})), "bad_json"),
    (_resign(_body(cmd=7)), "bad_schema"),
    (_resign(_body(id="x" * 65)), "bad_schema"),
    (_resign(_body()).replace(b",", b", ", 1), "bad_json"),  # not canonical
    (_resign(_body()).replace(b'"cmd":"arm"', b'"cmd":"arm","cmd":"arm"'), "bad_json"),  # a field twice
    (b" " * (MAX_COMMAND_BYTES + 1), "too_big"),
]


@pytest.mark.parametrize(("payload", "counter"), HOSTILE, ids=lambda x: repr(x)[:40] if isinstance(x, bytes) else x)
def test_hostile_payloads_are_refused_and_counted_by_cause(payload: bytes, counter: str) -> None:
    """Issue 14 "zenoh ground link, no key needed": 5,000-digit integers, deep nesting, non-ASCII in `mac`,
    wrong types raised ValueError / RecursionError / TypeError out of the parser. Now each is a counted
    refusal, and ``parse_command`` raises only ``CommandError``."""
    v = CommandVerifier(KEYS)
    got = v.verify(payload, NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == counter, got.reason
    assert v.counters[counter] == 1
    with pytest.raises(CommandError):
        parse_command(payload)


def test_non_ascii_mac_that_passes_the_old_checks_is_a_counted_refusal() -> None:
    """The exact crash of issue 14: ``hmac.compare_digest`` raises TypeError on a non-ASCII str."""
    body = _resign(_body())
    obj = json.loads(body)
    obj["mac"] = "é" * 64
    got = CommandVerifier(KEYS).verify(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode(), NOW)
    assert isinstance(got, CommandRejected)


def test_unknown_command_with_valid_mac() -> None:
    got = CommandVerifier(KEYS).verify(_resign(_body(cmd="self-destruct")), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "unknown_cmd"


def test_no_key_refuses_everything() -> None:
    got = CommandVerifier({}).verify(_cmd(GroundCommandKind.KILL), NOW)
    assert isinstance(got, CommandRejected)
    assert got.counter == "no_key"


def test_reply_and_telemetry_json() -> None:
    r = CommandReply("abc", "arm", False, "contradicts the RC arm switch (DISARM)")
    assert CommandReply.from_json(r.to_json()) == r
    body = json.loads(to_json({"x": float("nan"), "v": [1.0, float("inf")]}))
    assert body == {"schema": SCHEMA_VERSION, "x": None, "v": [1.0, None]}
    assert key("spero1", "cmd/reply") == "spero/spero1/cmd/reply"


@pytest.mark.parametrize(
    "payload",
    [b"[" * 100_000 + b"]" * 100_000, b"[" * 5000 + b"]" * 5000, b'{"id":' + b"9" * 5000 + b"}", b"\xff", b"[]",
     b'{"schema":1,"id":1,"cmd":"arm","accepted":true}', b'{"schema":1}'],
)  # fmt: skip
def test_operator_side_decoders_raise_only_value_error(payload: bytes) -> None:
    with pytest.raises(ValueError, match=r"."):
        CommandReply.from_json(payload)
    if not payload.startswith(b'{"schema'):
        with pytest.raises(ValueError, match=r"."):
            decode_telemetry(payload)


def test_rate_limiter_per_sender() -> None:
    r = RateLimiter(rate_per_s=2.0, burst=3)
    assert [r.allow("a", 0.0) for _ in range(4)] == [True, True, True, False]
    assert r.allow("b", 0.0)  # another sender has its own bucket
    assert not r.allow("a", 0.2)
    assert r.allow("a", 0.5)  # 2/s refills one token in 0.5 s
    assert [r.allow("a", 100.0) for _ in range(4)] == [True, True, True, False]  # refills to the burst only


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
