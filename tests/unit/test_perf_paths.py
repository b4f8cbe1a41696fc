"""The fast paths added for lockstep speed keep their meaning: the raw log's value digest (and which
digest a log names), the FC-link telemetry subset, and the lockstep port's datagram handling."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import enum
import hashlib
import marshal
import math
import socket
import struct
from collections.abc import Iterator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.app.lockstep import (
    LockstepPort,
    encode_arrival,
    encode_counted_ack,
    encode_early_arrival,
    encode_tick,
    parse_counted_ack,
    parse_tick,
)
from spero_onboard.app.telemetry import LINK_KEYS, link_values, named_values
from spero_onboard.core.messages import ActuatorSetpoint, Event, ModeInputs, ModeOutput
from spero_onboard.core.states import Command, FlightState, VtolMode
from spero_onboard.logs import rawlog
from spero_onboard.logs.rawlog import (
    DIGEST_MARSHAL,
    DIGEST_REPR,
    RawLogError,
    digest,
    digest_for,
    repr_digest,
)
from spero_onboard.modes.machine import ModeMemory
from tests.conftest import free_udp_port

pytestmark = pytest.mark.unit


def _out(**tel: float) -> ModeOutput:
    return ModeOutput(
        FlightState.VTOL,
        "",
        ActuatorSetpoint(0.5, 0.1, 0.2, math.nan, 0.0, -0.25),
        VtolMode.MC,
        True,
        True,
        False,
        (Event("info", "x"),),
        dict(tel),
    )


def test_digest_equal_values_equal_digest_any_field_change_differs() -> None:
    a = ModeInputs(arm=True, command=Command.VTOL, rotor_speed_rad_s=80.0, yaw_rad=0.1)
    b = ModeInputs(arm=True, command=Command.VTOL, rotor_speed_rad_s=80.0, yaw_rad=0.1)
    assert digest(a) == digest(b)
    assert digest(a) != digest(ModeInputs(arm=True, command=Command.VTOL, rotor_speed_rad_s=80.0, yaw_rad=0.1000001))
    assert digest(a) != digest(ModeInputs(arm=True, command=Command.NULL, rotor_speed_rad_s=80.0, yaw_rad=0.1))
    assert digest(a) != digest(ModeInputs(arm=True, command=Command.VTOL, rotor_speed_rad_s=None, yaw_rad=0.1))
    assert digest(ModeInputs(yaw_rad=0.0)) != digest(ModeInputs(yaw_rad=-0.0))  # as repr tells them apart


def test_digest_of_outputs_covers_nested_values_and_telemetry_order() -> None:
    assert digest(_out(yaw_error_rad=0.1)) == digest(_out(yaw_error_rad=0.1))
    assert digest(_out(yaw_error_rad=0.1)) != digest(_out(yaw_error_rad=0.2))
    assert digest(_out(a=1.0, b=2.0)) != digest(_out(b=2.0, a=1.0))  # order counts, as in repr
    changed = ModeOutput(FlightState.VTOL, "", ActuatorSetpoint(0.5, 0.1, 0.2, math.nan, 0.0, -0.5))
    assert digest(changed) != digest(ModeOutput(FlightState.VTOL, "", ActuatorSetpoint(0.5, 0.1, 0.2, math.nan, 0.0)))


def test_digest_of_a_value_without_plain_form_falls_back_to_its_repr() -> None:
    class Odd:
        def __repr__(self) -> str:
            return "Odd()"

    assert digest(Odd()) == digest(Odd())
    assert len(digest(Odd())) == 8


def test_digest_for_names_the_recording_digest() -> None:
    assert digest_for({"digest": DIGEST_MARSHAL}) is digest
    assert digest_for({}) is repr_digest  # a log from before the header named it
    assert digest_for({"digest": DIGEST_REPR}) is repr_digest
    with pytest.raises(RawLogError, match="sha512"):
        digest_for({"digest": "sha512"})


def test_only_the_link_keys_go_over_the_fc_links() -> None:
    tel = {"yaw_error_rad": 0.1, "tilt_model_left": 3.0, "rotor_speed_rad_s": 80.0, "rail_model": 0.2}
    assert link_values(tel) == {"yaw_error_rad": 0.1, "rotor_speed_rad_s": 80.0}
    names = [n for n, _ in named_values(link_values(tel), extra={"state": 3.0})]
    assert names == ["rotor_w", "yaw_err", "state"]
    assert {"rotor_speed_rad_s", "rotor_speed_target_rad_s", "yaw_torque_cmd_n_m"} <= LINK_KEYS


@contextlib.contextmanager
def _lockstep_pair() -> Iterator[tuple[LockstepPort, int, socket.socket]]:
    """The daemon's lockstep port on a free loopback port, and the sim's socket talking to it."""
    port_no = free_udp_port()
    port = LockstepPort("127.0.0.1", port_no)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sim.bind(("127.0.0.1", 0))
        sim.settimeout(2.0)
        yield port, port_no, sim
    finally:
        sim.close()
        port.close()


def test_lockstep_port_reads_a_waiting_tick_skips_junk_and_answers_the_sender() -> None:
    with _lockstep_pair() as (port, port_no, sim):
        sim.sendto(b"junk", ("127.0.0.1", port_no))
        sim.sendto(encode_tick(10_000_000, 1), ("127.0.0.1", port_no))

        async def go() -> None:
            got = await port.next_tick(2.0)
            assert got is not None
            req, addr = got
            assert (req.t_ns, req.seq) == (10_000_000, 1)
            assert port.bad_datagrams == 1
            port.done(req, addr)

        asyncio.run(go())
        data = sim.recv(64)
        assert data[:4] == b"SPDN"


def test_an_arrival_mark_is_read_as_such_and_answered_spak() -> None:
    with _lockstep_pair() as (port, port_no, sim):
        sim.sendto(encode_arrival(3_000_000, 9), ("127.0.0.1", port_no))

        async def go() -> None:
            got = await port.next_tick(2.0)
            assert got is not None
            req, addr = got
            assert (req.t_ns, req.seq, req.arrival) == (3_000_000, 9, True)
            port.done(req, addr)

        asyncio.run(go())
        assert sim.recv(64) == b"SPAK" + struct.pack("<QI", 3_000_000, 9)


def test_an_early_arrival_mark_is_answered_spac_with_the_counts_and_waits_behind_its_tick() -> None:
    """``SPAE`` (the arrival the sim sends right after the tick before it): read as an arrival, answered ``SPAC``
    with the datagrams per FC link; ``pending`` sees it waiting while the tick is handled (the daemon's logs wait)."""
    with _lockstep_pair() as (port, port_no, sim):
        assert not port.pending()
        sim.sendto(encode_tick(10_000_000, 4), ("127.0.0.1", port_no))
        sim.sendto(encode_early_arrival(14_000_000, 9), ("127.0.0.1", port_no))

        async def go() -> None:
            got = await port.next_tick(2.0)
            assert got is not None
            tick, addr = got
            assert (tick.arrival, tick.counted) == (False, False)
            assert port.pending()  # the SPAE waits behind the tick, unread
            port.done(tick, addr, (5, 6))  # counts belong to SPAC only
            got = await port.next_tick(2.0)
            assert got is not None
            req, addr = got
            assert (req.t_ns, req.seq, req.arrival, req.counted) == (14_000_000, 9, True, True)
            assert not port.pending()
            port.done(req, addr, (2, 1))

        asyncio.run(go())
        assert sim.recv(64) == b"SPDN" + struct.pack("<QI", 10_000_000, 4)
        answer = sim.recv(64)
        assert answer == b"SPAC" + struct.pack("<QIII", 14_000_000, 9, 2, 1)
        assert parse_counted_ack(answer) == (14_000_000, 9, (2, 1))


def test_the_counted_answer_is_never_read_as_a_request_and_parses_only_itself() -> None:
    spac = encode_counted_ack(1, 2, (3, 4))
    assert parse_tick(spac) is None
    assert parse_counted_ack(spac[:-1]) is None
    assert parse_counted_ack(b"SPAK" + spac[4:]) is None
    assert parse_counted_ack(encode_early_arrival(1, 2)) is None


def test_lockstep_port_waits_on_the_loop_for_a_tick_sent_later_and_times_out_without_one() -> None:
    port_no = free_udp_port()
    port = LockstepPort("127.0.0.1", port_no)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:

        async def go() -> None:
            loop = asyncio.get_running_loop()
            # the tick is sent by a callback once the port is waiting (no sleep: the loop runs it)
            loop.call_soon(sim.sendto, encode_tick(20_000_000, 2), ("127.0.0.1", port_no))
            got = await port.next_tick(5.0)
            assert got is not None
            assert got[0].seq == 2
            assert await port.next_tick(0.01) is None  # nothing sent: the timeout says so

        asyncio.run(go())
    finally:
        sim.close()
        port.close()


def test_lockstep_port_lets_the_event_loop_run_while_ticks_keep_coming() -> None:
    """Ticks that are always already waiting must not starve the loop (signal handlers run on it)."""
    port_no = free_udp_port()
    port = LockstepPort("127.0.0.1", port_no)
    sim = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for seq in range(20):
            sim.sendto(encode_tick(seq * 10_000_000, seq), ("127.0.0.1", port_no))

        async def go() -> int | None:
            ran: list[int] = []
            asyncio.get_running_loop().call_soon(ran.append, 1)
            for seq in range(20):
                got = await port.next_tick(2.0)
                assert got is not None
                assert got[0].seq == seq
                if ran:
                    return seq
            return None

        seen_at = asyncio.run(go())
        assert seen_at is not None
        assert seen_at < 10
    finally:
        sim.close()
        port.close()


def _reference_plain(v: object) -> object:
    """The plain form as ``rawlog._plain`` documents it, walked field by field (the slow, obvious way)."""
    if type(v) in (float, int, bool, str, bytes, type(None)):
        return v
    if isinstance(v, enum.Enum):
        return (type(v).__name__, v.value)
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return (type(v).__name__, *[_reference_plain(getattr(v, f.name)) for f in dataclasses.fields(v)])
    if type(v) in (tuple, list):
        return tuple(_reference_plain(x) for x in v)  # type: ignore[attr-defined]
    if type(v) is dict:
        return {k: _reference_plain(x) for k, x in v.items()}  # type: ignore[attr-defined]
    raise ValueError(type(v).__name__)


_floats = st.none() | st.floats(allow_nan=True, allow_infinity=True) | st.integers(-5, 5)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_the_digest_fast_path_gives_the_plain_form_of_the_field_by_field_walk(data: st.DataObject) -> None:
    """``rawlog._plain`` (generated per-class converters, enum members' forms made once, the dict test in C)
    against the walk it replaces: the same marshal bytes, so the same RESULT digests as every recorded log."""
    inputs = ModeInputs(
        **{
            f.name: data.draw(
                st.sampled_from(list(Command)) if f.name == "command"
                else st.sampled_from(list(VtolMode)) if f.name == "vtol_state"
                else st.booleans() | _floats if f.type in ("bool",)
                else st.text(max_size=8) if f.type == "str"
                else _floats
            )
            for f in dataclasses.fields(ModeInputs)
        }
    )  # fmt: skip
    tel = data.draw(st.dictionaries(st.text(max_size=4), _floats | st.sampled_from(list(FlightState)), max_size=4))
    events = tuple(Event("info", t) for t in data.draw(st.lists(st.text(max_size=4), max_size=2)))
    out = ModeOutput(
        data.draw(st.sampled_from(list(FlightState))),
        data.draw(st.text(max_size=6)),
        ActuatorSetpoint(*[data.draw(_floats) for _ in range(6)]),  # type: ignore[arg-type]
        data.draw(st.none() | st.sampled_from(list(VtolMode))),
        data.draw(st.booleans()),
        data.draw(st.booleans()),
        data.draw(st.booleans()),
        events,
        tel,  # type: ignore[arg-type]
    )
    for value in (inputs, out, [inputs, (out,)]):
        assert marshal.dumps(rawlog._plain(value), 2) == marshal.dumps(_reference_plain(value), 2)  # type: ignore[arg-type]
        assert digest(value) == hashlib.blake2b(marshal.dumps(_reference_plain(value), 2), digest_size=8).digest()  # type: ignore[arg-type]


def test_the_mode_memory_is_built_field_by_field_in_two_places() -> None:
    """machine.transition and FlightModeCore.step build ModeMemory with every field written out (cheaper than
    ``dataclasses.replace``): a field added to ModeMemory must be added there too, then here."""
    assert [f.name for f in dataclasses.fields(ModeMemory)] == [
        "state", "entered_s", "timers", "progress_ref", "notices", "timed_out", "geometry", "retry_block",
    ]  # fmt: skip


# --- the deferred flight logs' batch loops (issue 18) --------------------------------------------------------
class _ReferenceRawLog(rawlog.RawLogWriter):
    """The raw log's writer as it was before its fast path: every item through the one dispatch, every record
    through ``encode_record`` (the straightforward version the inlined ``record`` / ``_write`` must equal)."""

    def _write(self, kind: int, t_ns: int, payload: bytes) -> None:
        self.file.write(rawlog.encode_record(kind, t_ns, payload))
        self.counters.records += 1

    def record(self, kind: str, t_ns: int, item: object) -> None:
        try:
            fc = rawlog._FC_KINDS.get(kind)
            if fc is not None:
                self._write(fc, t_ns, bytes(item.get_msgbuf()))  # type: ignore[attr-defined]
            else:
                self._record(kind, t_ns, item)
        except Exception as exc:
            self.counters.bad_items += 1
            self.last_error = f"raw log: cannot record {kind!r} item {type(item).__name__}: {exc}"


class _NoMsgbuf:
    """An FC item that is not a MAVLink message (a bad item: counted, never raised into the tick)."""


def _mav_frames() -> list[object]:
    from pymavlink.dialects.v20 import common as mav2

    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs: list[object] = [
        mav2.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3),
        mav2.MAVLink_raw_rpm_message(0, 7000.0),
        mav2.MAVLink_attitude_message(10, 0.1, -0.2, 0.3, 0.0, 0.01, -0.02),
    ]
    for m in msgs:
        m.pack(enc)  # type: ignore[attr-defined]
    return msgs


_MSGS = _mav_frames()
_STATES = [FlightState.ARMED, FlightState.VTOL, FlightState.KILL]
_ITEM_KINDS = ["fc1", "fc2", "fc1", "mocap_datagram", "event", "dry_run_actuators", "ground", "nonsense", "bad_fc"]


def _tick_items(
    data: st.DataObject, t_ns: int, n: int
) -> tuple[list[tuple[str, str, int, bytes]], list[tuple[str, int, object]]]:
    from spero_onboard.app.preflight import LoopHealth
    from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind

    frames: list[tuple[str, str, int, bytes]] = []
    for _ in range(data.draw(st.integers(0, 6))):
        raw = bytes(data.draw(st.sampled_from(_MSGS)).get_msgbuf())  # type: ignore[attr-defined]
        raw = data.draw(st.sampled_from([raw, raw, raw, b"", b"\x01" + raw[1:]]))  # some not MAVLink: rejected
        frames.append(
            (data.draw(st.sampled_from(["in", "out"])), data.draw(st.sampled_from(["fc1", "fc2"])), t_ns, raw)
        )
    items: list[tuple[str, int, object]] = [("tick", t_ns, LoopHealth(n, 0, 0, 0.0))]
    for _ in range(data.draw(st.integers(0, 5))):
        kind = data.draw(st.sampled_from(_ITEM_KINDS))
        item: object
        if kind in ("fc1", "fc2"):
            item = data.draw(st.sampled_from(_MSGS))
        elif kind == "bad_fc":
            kind, item = "fc2", _NoMsgbuf()
        elif kind == "mocap_datagram":
            item = data.draw(st.binary(max_size=40)) + bytes(data.draw(st.integers(0, 8)))
        elif kind == "event":
            item = Event(data.draw(st.sampled_from(["info", "warning", "critical"])), data.draw(st.text(max_size=6)))
        elif kind == "dry_run_actuators":
            item = (0.1, 0.2)
        elif kind == "ground":
            item = GroundCommand(GroundCommandKind.ARM, "k1", t_ns, "c")
        else:
            item = object()
        items.append((kind, t_ns, item))
    items.append(("inputs", t_ns, ModeInputs(yaw_rad=data.draw(_floats))))
    state = data.draw(st.sampled_from(_STATES))
    items.append(("output", t_ns, ModeOutput(state, data.draw(st.sampled_from(["", "r"])), ActuatorSetpoint(0.1))))
    return frames, items


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_the_deferred_logs_write_what_the_item_by_item_logs_write(data: st.DataObject) -> None:
    """``FlightLogs.write_deferred`` (its raw-only kinds straight to the raw log, the raw log's FC records and
    ``_write`` inlined, the tlog's frames in one loop with the flush timer's deadline in a local) against the
    straightforward logs (each item through ``FlightLogs._record``, each frame through ``TlogWriter._record``,
    ``_ReferenceRawLog``): the same files byte for byte, the same drains of each file's buffer (flush points and
    full buffers: which file, how many bytes and records), the same counters, and under a full disk (``/dev/full``
    put under one file's descriptor at the same tick in both) the same errors and lost records."""
    import os
    import tempfile
    from pathlib import Path
    from unittest import mock

    from spero_onboard.logs import flight
    from spero_onboard.logs.files import LogLimits, SegmentedFile
    from spero_onboard.logs.flight import FlightLogs, RunInfo

    info = RunInfo("v", "h", "cfg", "c.toml", "p1", "p2", None, 0, False, False)
    limits = LogLimits(
        max_file_bytes=4096,
        max_total_bytes=1 << 30,
        flush_interval_ns=data.draw(st.sampled_from([5, 20, 50])) * 1_000_000,
    )
    ticks = []
    t_ns = 10**12  # the daemon clock: never negative, however far the jumps back go
    for n in range(data.draw(st.integers(1, 60))):
        t_ns += data.draw(st.sampled_from([10_000_000] * 8 + [0, 1, 300_000_000, -200_000_000]))
        ticks.append(_tick_items(data, t_ns, n))
    full_at = data.draw(st.none() | st.tuples(st.integers(0, len(ticks)), st.sampled_from(["tlog", "raw", "events"])))
    drains: list[tuple[str, int, int, int]] = []
    original_drain = SegmentedFile._drain

    def logged_drain(self: SegmentedFile) -> None:
        drains.append((self.stem, self.segment, len(self._buf), self._buf_records))
        original_drain(self)

    def fill_disk(logs: FlightLogs, n: int) -> None:
        if full_at is not None and full_at[0] == n:
            f = getattr(logs, full_at[1]).file
            full = os.open("/dev/full", os.O_WRONLY)
            os.dup2(full, f._fd)
            os.close(full)

    def run(root: Path, deferred: bool) -> tuple[object, ...]:
        drains.clear()
        raw_cls = rawlog.RawLogWriter if deferred else _ReferenceRawLog
        with (
            mock.patch.object(SegmentedFile, "_drain", logged_drain),
            mock.patch.object(flight, "RawLogWriter", raw_cls),
        ):
            logs = FlightLogs(root, info, clock_now_ns=0, wall_now_ns=1_766_000_000 * 10**9, limits=limits)
            logs.deferred = deferred
            for n, (frames, items) in enumerate(ticks):
                fill_disk(logs, n)
                for d, link, t, raw in frames:
                    logs.tlog.record(d, link, t, raw)
                for kind, t, item in items:
                    logs.record(kind, t, item)
                if deferred:
                    logs.write_deferred()
            status = logs.storage_status()
            logs.close()
        files = {p.name: p.read_bytes() for p in sorted(logs.run_dir.iterdir())}
        return (
            files,
            list(drains),
            dataclasses.replace(status, last_error=status.last_error.replace(str(root), "ROOT")),
            dataclasses.astuple(logs.raw.counters),
            logs.raw.last_error,
            dict(logs.tlog.frames),
            logs.tlog.rejected,
            logs.tlog.last_error,
            [(w.file.lost_records, w.file.write_errors, w.file.bytes_written, w.file.segment) for w in logs._writers()],
        )

    with tempfile.TemporaryDirectory() as d:
        got = run(Path(d) / "fast", deferred=True)
        want = run(Path(d) / "reference", deferred=False)
    assert got == want
