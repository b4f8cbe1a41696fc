"""The raw input log's records: exact round trips, CRC-checked, versioned; a bad item is counted, never raised."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from spero_onboard.app.preflight import LoopHealth
from spero_onboard.core.messages import ActuatorSetpoint, Event, ModeInputs, ModeOutput
from spero_onboard.core.states import FlightState
from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind
from spero_onboard.logs.rawlog import (
    FILE_HEAD,
    KIND_EVENT,
    KIND_FC1,
    KIND_GROUND,
    KIND_MOCAP,
    KIND_RESULT,
    KIND_TICK,
    RawLogError,
    RawLogWriter,
    TickResult,
    decode_ground,
    decode_loop,
    decode_mocap,
    decode_result,
    digest,
    encode_ground,
    encode_loop,
    encode_mocap,
    encode_result,
    read_segment,
)
from spero_onboard.mocap.types import MocapSample
from tests.unit.test_links_support import Board

pytestmark = pytest.mark.unit


def _writer(tmp: Path) -> RawLogWriter:
    return RawLogWriter(tmp, {"software_version": "t", "start_ns": 7}, max_file_bytes=1 << 20, flush_interval_ns=10**8)


@pytest.mark.parametrize(
    "sample",
    [
        MocapSample("vicon", "SPERO", 12, 123_456_789, (0.1, -2.5, 1e-9), (0.5, 0.5, -0.5, 0.5), 0.75, False),
        MocapSample("natnet", "SPERO_wing", 1 << 40, -5, (math.pi, 0.0, -0.0), (1.0, 0.0, 0.0, 0.0), None, True),
        MocapSample("zenoh", "körper", 0, 0, (math.nan, math.inf, 1.0), (0.0, 0.0, 0.0, 0.0), 0.0, True),
    ],
)
def test_mocap_samples_round_trip_exactly(sample: MocapSample) -> None:
    back = decode_mocap(encode_mocap(sample))
    assert repr(back) == repr(sample)  # exact floats (nan and -0.0 included), None quality, flags, names


def test_other_codecs_round_trip() -> None:
    cmd = GroundCommand(GroundCommandKind.FORWARD_FLIGHT, "gcs", 123_456_789_012, "id-1")
    assert decode_ground(encode_ground(cmd)) == cmd
    loop = LoopHealth(10, 2, 1, 0.015625)
    assert decode_loop(encode_loop(loop)) == loop
    settling = TickResult(None, "", bytes(8), bytes(8))
    for r in (settling, TickResult(FlightState.KILL, "kill →", b"12345678", b"abcdefgh")):
        assert decode_result(encode_result(r)) == r


def test_writer_records_a_tick_in_order_with_its_result(tmp_path: Path) -> None:
    w = _writer(tmp_path)
    frame = Board(1).heartbeat(True)
    inputs = ModeInputs(arm=True)
    out = ModeOutput(FlightState.ARMED, "arm", ActuatorSetpoint())
    w.record("tick", 100, LoopHealth(1, 0, 0, 0.0))
    w.record("mocap", 100, MocapSample("vicon", "SPERO", 1, 90, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    w.record("fc1", 100, frame)
    w.record("ground", 100, GroundCommand(GroundCommandKind.ARM, "gcs", 1, "a"))
    w.record("inputs", 100, inputs)
    w.record("output", 100, out)
    w.record("event", 100, Event("info", "hello"))
    w.record("tick", 110, LoopHealth(2, 0, 0, 0.0))
    w.close()
    scan = read_segment(w.path)
    assert scan.header["start_ns"] == 7
    assert scan.header["format"] == 1
    assert scan.header["segment"] == 0
    kinds = [r.kind for r in scan.records]
    assert kinds == [KIND_TICK, KIND_MOCAP, KIND_FC1, KIND_GROUND, KIND_EVENT, KIND_RESULT, KIND_TICK, KIND_RESULT]
    assert scan.records[2].payload == bytes(frame.get_msgbuf())
    res = decode_result(scan.records[5].payload)
    assert res == TickResult(FlightState.ARMED, "arm", digest(inputs), digest(out))
    assert decode_result(scan.records[7].payload).state is None  # a tick with no output: still settling


def test_a_bad_item_is_counted_and_named_never_raised(tmp_path: Path) -> None:
    w = _writer(tmp_path)
    w.record("mocap", 1, "not a sample")
    w.record("fc1", 1, object())
    w.record("made-up", 1, None)
    w.close()
    assert w.counters.bad_items == 2
    assert "cannot record 'fc1' item object" in w.last_error
    assert w.counters.unknown_kinds == 1


def test_wrong_magic_or_version_is_named(tmp_path: Path) -> None:
    p = tmp_path / "inputs-000.sprl"
    p.write_bytes(b"NOPE\x01\n")
    with pytest.raises(RawLogError, match="not a spero raw input log"):
        read_segment(p)
    p.write_bytes(FILE_HEAD[:4] + b"\x09\n")
    with pytest.raises(RawLogError, match="format version 9"):
        read_segment(p)


def test_a_huge_length_is_corruption_not_a_memory_bomb(tmp_path: Path) -> None:
    w = _writer(tmp_path)
    w.record("tick", 1, LoopHealth())
    w.close()
    off = read_segment(w.path).records[0].offset  # the tick record: kind u8, t_ns u64, length u32, ...
    data = bytearray(w.path.read_bytes())
    data[off + 9 : off + 13] = (1 << 30).to_bytes(4, "little")
    w.path.write_bytes(bytes(data))
    with pytest.raises(RawLogError, match="claims"):
        read_segment(w.path)
