"""The daemon never dies of an input (issue 14): a failure while handling one input (a mocap sample the
ODOMETRY cannot pack, a source whose parser raised, a ground payload that broke its parser, a malformed FC
message) drops that input, is counted by source and said, and the tick goes on; an exception that is not
an input's (a bug) drives every actuator to its safe value while the links are still open, then ends the
process (``spero-onboard run`` exits 1 and systemd restarts it)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest

from spero_onboard.app.daemon import Daemon
from spero_onboard.config import parse_config
from spero_onboard.core.messages import ActuatorSetpoint, ModeOutput
from spero_onboard.core.states import FlightState
from spero_onboard.errors import ProtocolError
from spero_onboard.links.session import MAV_CMD_DO_SET_ACTUATOR
from spero_onboard.mocap.types import MocapSample
from tests.unit.standins import vicon_datagram
from tests.unit.test_inputs_daemon_core import Rig, idle, rig, settled
from tests.unit.test_links_support import Board, FakePort

pytestmark = pytest.mark.unit

MS = 1_000_000


def _heartbeats(r: Rig, p: FakePort) -> int:
    return len([m for m in p.sent if m.get_type() == "HEARTBEAT"])


def test_mocap_poses_at_1e42_are_never_sent_and_the_tick_goes_on() -> None:
    """The issue's Vicon row: 20 spoofed datagrams at 1e42 mm were accepted as a jump and raised OverflowError
    out of ODOMETRY's float32 packing. Now none is sent (the relay rejects them), and the tick goes on."""
    r = settled(rig(idle()))
    for i in range(40):
        t = r.clock.monotonic_ns() + 10 * MS
        where = (1.0, 2.0, 0.5) if i < 10 else (1e39, 1e39, 1e39)  # m: 1e42 mm
        r.core.on_mocap(vicon_datagram(i + 1, where), t)
        r.tick()
    assert r.core.counters.ticks == 100  # 60 to settle, then 40 with the poses
    odometry = [m for m in r.p1.sent if m.get_type() == "ODOMETRY"]
    assert odometry  # the good poses went out
    assert all(math.isfinite(m.x) and abs(m.x) < 1e3 for m in odometry)
    assert r.modes.inputs[-1] is not None  # the core is stepped on every tick
    rejected = r.core.relay.health(r.clock.monotonic_ns()).counters
    assert sum(v for k, v in rejected.items() if k not in ("accepted", "sent", "jumps_accepted", "reacquired")) >= 30


def test_odometry_that_cannot_be_packed_is_dropped_counted_and_said() -> None:
    """Whatever the relay lets through, one ODOMETRY that pymavlink cannot pack (float32 overflow) is that
    input's failure: dropped, counted under "odometry", said; the next pose goes out and the tick goes on."""
    r = settled(rig(idle()))
    real = r.core.relay.ingest

    def ingest(samples: list[MocapSample], now_ns: int) -> list[Any]:
        out = real(samples, now_ns)
        return [dataclasses.replace(o, pos_ned_m=(1e42, 0.0, 0.0)) for o in out] if samples[:1] and \
            samples[0].frame_number == 5 else out  # fmt: skip

    r.core.relay.ingest = ingest  # type: ignore[method-assign]
    for i in range(12):
        r.core.on_mocap(vicon_datagram(i + 1, (1.0, 2.0, 0.5)), r.clock.monotonic_ns() + 10 * MS)
        r.tick(2)
    assert r.core.input_errors.get("odometry", 0) >= 1
    assert any("odometry: bad input dropped" in ev.text for _, ev in r.core.event_log)
    assert len([m for m in r.p1.sent if m.get_type() == "ODOMETRY"]) >= 5
    assert r.core.counters.ticks == 60 + 24


class _BrokenDecoder:
    """A mocap decoder that raises on every datagram (a stand-in for a Vicon or NatNet parser with a bug that
    lets an exception other than its documented one out)."""

    def __init__(self, exc: Exception) -> None:
        self.exc = exc
        self.calls = 0

    def decode(self, data: bytes, arrival_ns: int) -> list[MocapSample]:
        self.calls += 1
        raise self.exc

    def recorded(self, data: bytes) -> bytes:
        return data


SOURCE_ERRORS = [
    ProtocolError("vicon: bad datagram"),
    ValueError("float too large"),
    OverflowError("int too large"),
    UnicodeDecodeError("utf-8", b"\xff", 0, 1, "x"),
]


@pytest.mark.parametrize("exc", SOURCE_ERRORS, ids=lambda e: type(e).__name__)
def test_a_decoder_that_raises_is_contained_to_its_input(exc: Exception) -> None:
    r = settled(rig(idle()))
    dec = _BrokenDecoder(exc)
    r.core.decoder = dec  # type: ignore[assignment]
    before = _heartbeats(r, r.p1)
    for _ in range(200):  # 2 s, one datagram between two ticks
        r.core.on_mocap(b"\x01\x02", r.clock.monotonic_ns() + 5 * MS)
        r.tick()
    assert dec.calls == 200
    assert _heartbeats(r, r.p1) > before  # the tick went on: heartbeats, the core stepped
    if isinstance(exc, ProtocolError):  # the parser's documented error: a decode error, counted
        assert r.core.counters.mocap_decode_errors == 200
        assert "mocap" not in r.core.input_errors
        return
    assert r.core.input_errors["mocap"] == 200
    assert r.core.counters.input_errors == 200
    said = [ev for _, ev in r.core.event_log if ev.text.startswith("mocap: bad input dropped")]
    assert 2 <= len(said) <= 3  # the first, then at most once a second
    assert "so far" in said[-1].text
    assert r.core.health(r.clock.monotonic_ns(), False)["input_errors"] == {"mocap": 200}


def test_a_ground_payload_that_breaks_the_parser_is_contained() -> None:
    """The issue's ground row: a payload raising ValueError / TypeError out of the protocol parser."""
    r = settled(rig(idle()))
    calls = {"n": 0}

    def poll() -> list[Any]:
        calls["n"] += 1
        raise ValueError("Exceeds the limit (4300 digits) for integer string conversion")

    r.ground.poll_commands = poll  # type: ignore[method-assign]
    r.tick(10)
    assert calls["n"] == 10
    assert r.core.input_errors["ground"] == 10


def test_a_malformed_fc_message_is_contained() -> None:
    """A PARAM_VALUE whose fields are not what the preflight reads (duck-typed, as a parser bug would make)."""
    r = settled(rig(idle()))

    class _Weird:
        def get_type(self) -> str:
            return "PARAM_VALUE"

        def get_srcSystem(self) -> int:  # noqa: N802 - pymavlink's name
            return 1

        def get_srcComponent(self) -> int:  # noqa: N802 - pymavlink's name
            return 1

        def get_msgbuf(self) -> bytes:
            return b""

        param_id = b"EKF2_EV_CTRL"
        param_value = "eleven"  # not a number
        param_type = 9

    r.p1.inject(_Weird())
    r.tick(3)
    assert r.core.input_errors["fc1"] == 1


def test_a_bug_is_not_an_input_error() -> None:
    """An error of another kind (here AssertionError, MemoryError) is not swallowed: it leaves the tick."""
    r = settled(rig(idle()))
    for exc in (AssertionError("invariant"), MemoryError()):
        r.core.decoder = _BrokenDecoder(exc)  # type: ignore[assignment]
        with pytest.raises(type(exc)):
            r.core.on_mocap(b"\x01", r.clock.monotonic_ns())
        r.ground.poll_commands = lambda e=exc: (_ for _ in ()).throw(e)  # type: ignore[method-assign]
        with pytest.raises(type(exc)):
            r.tick()


# --- the daemon process: a bug ends it after the safe values -------------------------------------------
def _daemon(tmp_path: Path) -> Daemon:
    cfg = parse_config(
        {
            "mocap": {"body": "SPERO", "listen": "127.0.0.1:51001"},
            "fc1": {"url": "udpout:127.0.0.1:14561", "system_id": 1},
            "fc2": {"url": "udpout:127.0.0.1:14562", "system_id": 2},
            "daemon": {"settle_s": 0.0, "state_file": str(tmp_path / "state.json")},
            "sim": {"lockstep": "127.0.0.1:45999"},  # a ManualClock: the test passes time in
        },
        "test",
    )
    return Daemon(cfg)


def test_an_unexpected_exception_drives_every_actuator_to_its_safe_value_then_ends_the_tick(tmp_path: Path) -> None:
    from tests.unit.test_links_support import Board

    d = _daemon(tmp_path)
    core = d.core
    p1, p2 = FakePort(1), FakePort(2)
    core.fc1.port, core.fc2.port = p1, p2
    b1, b2 = Board(1), Board(2)
    flying = ModeOutput(FlightState.VTOL, "", ActuatorSetpoint(0.4, 0.3, 0.2, 1.0, 1.0, -1.0))
    steps = {"n": 0}

    def step(inputs: Any, now_s: float) -> ModeOutput:
        steps["n"] += 1
        if steps["n"] > 20:
            raise RuntimeError("a bug in the flight-mode core")
        return flying

    core.modes.step = step  # type: ignore[method-assign]
    t = 1_000 * MS

    def tick() -> None:
        nonlocal t
        t += 10 * MS
        p1.inject(b1.heartbeat(True), b1.raw_rpm(0, 764.0))
        p2.inject(b2.heartbeat(True), b2.ext_state(3, 2))
        d._one_tick(t)

    for _ in range(20):  # settles (settle_s 0), resumes, steps: the flying values go out
        tick()
    with pytest.raises(RuntimeError, match="a bug"):
        tick()
    actuators = p1.commands(MAV_CMD_DO_SET_ACTUATOR)
    last = actuators[-1]
    safe = core.cfg.actuators
    assert (last.param1, last.param2, last.param3) == (safe.rotor_esc.kill, safe.cb_throttle_left.kill,
                                                       safe.cb_throttle_right.kill)  # fmt: skip
    assert all(math.isnan(v) for v in (last.param4, last.param5, last.param6))  # servos: hold
    assert (actuators[-2].param1, actuators[-2].param2) == pytest.approx((0.4, 0.3))  # before: the flying values
    texts = [m.text for m in p1.sent if m.get_type() == "STATUSTEXT"]
    assert any("internal error RuntimeError" in t for t in texts)


def test_rejected_inputs_are_counted_by_source_and_cause_and_said_at_most_every_10_s() -> None:
    """What the edges refuse (a foreign sender's datagrams, frames of another system or component, undecodable
    mocap) is counted per source and cause in ``health.rejected`` and named in an event: the first at once, then
    at most one per source every 10 s with the count since the last (a flood is one line, not one per frame)."""
    r = settled(rig(idle()))
    link = {"foreign_sender": 0}
    r.p1.counters = lambda: {"tx": len(r.p1.sent), **link}  # type: ignore[method-assign]
    forger = Board(7)

    def flood(ticks: int) -> None:
        for _ in range(ticks):
            link["foreign_sender"] += 5
            r.p1.inject(forger.heartbeat(False))  # another system's, through the board's own link
            r.core.on_mocap(b"\x00\x01junk", r.clock.monotonic_ns() + 3 * MS)
            r.tick()

    flood(150)  # 1.5 s
    said = [ev.text for _, ev in r.core.event_log if "rejected" in ev.text]
    assert any(t.startswith("fc1: rejected ") and "foreign_sender" in t and "other_system" in t for t in said), said
    assert any(t.startswith("mocap: rejected ") and "decode_error" in t for t in said), said
    assert not any(t.startswith("fc2:") for t in said)  # nothing refused there
    assert len(said) == 2  # once per source, not once a second
    health = r.core.health(r.clock.monotonic_ns(), True)
    rejected: Any = health["rejected"]
    assert rejected["fc1"]["foreign_sender"] == 750
    assert rejected["fc1"]["other_system"] == 150
    assert rejected["mocap"]["decode_error"] == 150
    assert sum(rejected["fc2"].values()) == 0
    flood(900)  # to 10.5 s: one more per source, with the count since the first
    said = [ev.text for _, ev in r.core.event_log if "rejected" in ev.text]
    assert len(said) == 4, said
    assert any(t.startswith("fc1: rejected ") and " in the last 10 s " in t for t in said[2:]), said
    assert r.core.counters.ticks == 60 + 1050  # ticking throughout
