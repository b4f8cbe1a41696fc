"""The ground link's vehicle side without a zenoh session: what ``_on_sample`` does with each payload off
the tick (``handle_payload``), the hand-off to the tick (kills first, a bounded queue), the per-sender rate
limit, and the replay store across a restart (issue 14: "ground link flood", "ground replay")."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spero_onboard.ground.config import GroundConfig
from spero_onboard.ground.link import MAX_PENDING_COMMANDS, GroundLink
from spero_onboard.ground.protocol import GroundCommandKind, sign_command
from tests.flood import ground_junk

pytestmark = pytest.mark.unit

K = b"0123456789abcdef0123456789abcdef"
K2 = b"pilot key pilot key pilot key 32"
KEYS = {"ground": K, "pilot": K2}
T0 = 1_800_000_000_000_000_000
S = 10**9


class Clocks:
    def __init__(self) -> None:
        self.wall_ns = T0
        self.mono_s = 100.0


def link(tmp_path: Path | None = None, clocks: Clocks | None = None, **cfg: object) -> GroundLink:
    c = clocks or Clocks()
    g = GroundLink(GroundConfig(connect=(), listen=("tcp/127.0.0.1:7447",), **cfg), "spero1", KEYS,  # type: ignore[arg-type]
                   replay_file=str(tmp_path / "replay.json") if tmp_path else "",
                   wall_clock_ns=lambda: c.wall_ns, monotonic_s=lambda: c.mono_s)  # fmt: skip
    g._load_replay_store()  # what open() does before the session
    return g


def cmd(kind: GroundCommandKind, nonce: int, key_id: str = "ground", key_bytes: bytes = K) -> bytes:
    return sign_command(key_bytes, kind, key_id, nonce, f"{kind.value}-{nonce}")


def test_a_kill_after_3000_junk_payloads_is_delivered_first_at_the_next_poll() -> None:
    """Issue 14 "ground link flood": 3,000 junk payloads dropped a correctly signed KILL (64-slot inbox of
    raw payloads, parsed on the tick). Junk is now refused where it arrives and never queued."""
    g = link()
    g.handle_payload(cmd(GroundCommandKind.ARM, T0 + 1))  # an ordinary command, already waiting
    for p in ground_junk(3000):
        g.handle_payload(p)
    g.handle_payload(cmd(GroundCommandKind.KILL, T0 + 2))
    for p in ground_junk(1000, seed=2):
        g.handle_payload(p)
    got = g.poll_commands()
    assert [c.kind for c in got] == [GroundCommandKind.KILL, GroundCommandKind.ARM]  # the kill first
    assert g.counters.kill_wait_polls_max == 1  # handed over at the first poll after it arrived
    h = g.health()
    assert h["refused"] == 4000
    assert h["verifier"]["bad_mac"] > 0
    assert h["verifier"]["too_big"] > 0
    assert h["replies_suppressed"] > 3900  # refusals are not echoed back at the flood's rate
    events = g.drain_events()
    assert len(events) == 1  # one flood event, not 4,000
    assert "refused 1 command" in events[0].text


def test_the_queue_is_bounded_and_evicts_anything_but_a_kill() -> None:
    g = link(command_burst=100, command_rate_per_s=100.0)
    for i in range(MAX_PENDING_COMMANDS + 5):
        g.handle_payload(cmd(GroundCommandKind.VTOL, T0 + 10 + i))
    for i in range(3):
        g.handle_payload(cmd(GroundCommandKind.KILL, T0 + 100 + i))
    got = g.poll_commands()
    assert [c.kind for c in got[:3]] == [GroundCommandKind.KILL] * 3
    assert len(got) == 3 + MAX_PENDING_COMMANDS
    assert got[3].nonce_ns == T0 + 10 + 5  # the oldest five were evicted
    assert g.counters.dropped_queue_full == 5


def test_per_sender_rate_limit_never_limits_a_kill() -> None:
    clocks = Clocks()
    g = link(clocks=clocks, command_rate_per_s=2.0, command_burst=3)
    for i in range(10):
        g.handle_payload(cmd(GroundCommandKind.VTOL, T0 + 1 + i))
    g.handle_payload(cmd(GroundCommandKind.VTOL, T0 + 50, "pilot", K2))  # another sender: its own bucket
    for i in range(5):
        g.handle_payload(cmd(GroundCommandKind.KILL, T0 + 100 + i))
    got = g.poll_commands()
    assert [c.kind for c in got].count(GroundCommandKind.KILL) == 5
    vtols = [c.sender for c in got if c.kind is GroundCommandKind.VTOL]
    assert vtols == ["ground", "ground", "ground", "pilot"]
    assert g.counters.rate_limited == 7
    clocks.mono_s += 0.5  # one token back at 2/s
    g.handle_payload(cmd(GroundCommandKind.VTOL, T0 + 200))
    assert [c.nonce_ns for c in g.poll_commands()] == [T0 + 200]


def test_a_recorded_arm_is_refused_after_a_restart_even_with_the_clock_stepped_back(tmp_path: Path) -> None:
    """Issue 14 "ground replay": nonces were only in memory, so a recorded ARM was accepted again after a
    restart inside replay_window_s. The high-water mark now survives in the replay store; the clock of a
    Pi without RTC may restart behind, which the start-time floor alone would not catch."""
    clocks = Clocks()
    first = link(tmp_path, clocks)
    recorded = cmd(GroundCommandKind.ARM, T0 + 1 * S)
    clocks.wall_ns = T0 + 1 * S
    first.handle_payload(recorded)
    assert [c.kind for c in first.poll_commands()] == [GroundCommandKind.ARM]
    stored = json.loads((tmp_path / "replay.json").read_text())
    assert stored == {"schema": 1, "high_water_ns": {"ground": T0 + 1 * S}}
    # restart 3 s later, but with the wall clock stepped back by 5 s (inside the 10 s window of the nonce)
    clocks.wall_ns = T0 - 2 * S
    second = link(tmp_path, clocks)
    second.handle_payload(recorded)
    assert second.poll_commands() == []
    assert second.verifier.counters["replayed"] == 1
    # a new command from the same sender passes
    second.handle_payload(cmd(GroundCommandKind.ARM, T0 + 2 * S))
    assert [c.kind for c in second.poll_commands()] == [GroundCommandKind.ARM]


def test_a_corrupt_store_never_opens_the_door(tmp_path: Path) -> None:
    clocks = Clocks()
    recorded = cmd(GroundCommandKind.ARM, T0 - 1 * S)  # sent 1 s before this start
    (tmp_path / "replay.json").write_bytes(b'{"schema": 1, "high_water_ns": {"ground": "zzz"')
    g = link(tmp_path, clocks)
    events = g.drain_events()
    assert any("corrupt" in e.text and "refused" in e.text for e in events)
    assert g.health()["replay_store"]["ok"] is False
    g.handle_payload(recorded)
    assert g.poll_commands() == []
    assert g.verifier.counters["replayed"] == 1
    g.handle_payload(cmd(GroundCommandKind.ARM, T0 + 1))
    assert len(g.poll_commands()) == 1
    assert g.health()["replay_store"]["ok"] is True  # rewritten whole on the first accepted command


def test_an_unwritable_store_is_an_event_and_a_health_field_and_nothing_starts(tmp_path: Path) -> None:
    (tmp_path / "not-a-dir").write_text("a file where the store's directory should be")
    clocks = Clocks()
    g = GroundLink(GroundConfig(connect=(), listen=("tcp/127.0.0.1:7447",)), "spero1", KEYS,
                   replay_file=str(tmp_path / "not-a-dir" / "replay.json"), wall_clock_ns=lambda: clocks.wall_ns,
                   monotonic_s=lambda: clocks.mono_s)  # fmt: skip
    g._load_replay_store()
    g.handle_payload(cmd(GroundCommandKind.ARM, T0 + 1))
    g.handle_payload(cmd(GroundCommandKind.KILL, T0 + 2))
    g.handle_payload(cmd(GroundCommandKind.DISARM, T0 + 3))
    assert [c.kind for c in g.poll_commands()] == [GroundCommandKind.KILL, GroundCommandKind.DISARM]
    assert g.counters.refused_start_store_unwritable == 1
    h = g.health()["replay_store"]
    assert h["ok"] is False
    assert "cannot write the replay store" in h["error"]
    critical = [e for e in g.drain_events() if e.severity == "critical"]
    assert len(critical) == 1  # said once, not per command
    assert "arm and forward-flight refused" in critical[0].text
