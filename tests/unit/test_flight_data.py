"""Reading a flight back from the daemon's logs: the tlog's frames without pymavlink's per-byte parser, and a
board's boot clock against the daemon's from its TIMESYNC requests (spero_onboard/logs/flight_data.py)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from spero_onboard.logs.flight_data import BoardClock, FlightLogError
from spero_onboard.logs.tlog import read_frames

pytestmark = pytest.mark.unit


def _frame(msg: mavlink.MAVLink_message, sysid: int, comp: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    return bytes(msg.pack(mav))


def test_read_frames_finds_each_frame_its_id_and_sender_and_stops_at_garbage(tmp_path: Path) -> None:
    a = _frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3), 1, 1)
    b = _frame(mavlink.MAVLink_timesync_message(0, 123_000), 2, 1)
    c = _frame(mavlink.MAVLink_named_value_float_message(5, b"rotor_w", 80.0), 1, 191)
    rec = b"".join(struct.pack(">Q", t) + f for t, f in ((10, a), (20, b), (30, c)))
    p = tmp_path / "flight-000.tlog"
    p.write_bytes(rec + struct.pack(">Q", 40) + a[:5])  # the writer killed inside the last record
    frames, problem = read_frames(p)
    assert problem == ""
    assert [(f.t_us, f.msg_id, f.src_system, f.src_component) for f in frames] == [
        (10, 0, 1, 1), (20, 111, 2, 1), (30, 251, 1, 191),
    ]  # fmt: skip
    assert mavlink.MAVLink(None).decode(bytearray(frames[1].raw)).ts1 == 123_000
    only, _ = read_frames(p, frozenset({111}))
    assert [f.msg_id for f in only] == [111]
    p.write_bytes(rec[:30] + b"\x00" * 40 + rec[30:])  # a stray run of bytes: named, the read stops there
    frames, problem = read_frames(p)
    assert len(frames) == 1
    assert "is not the start of a MAVLink frame" in problem


def test_board_clock_keeps_each_boot_and_follows_drift() -> None:
    # boot 1: board = daemon - 2 s; reboot at daemon 10 s; boot 2: board starts at 0 at daemon 13 s, drifting
    pairs = [(b, b + 2_000_000_000) for b in range(0, 8_000_000_000, 100_000_000)]
    pairs += [(b, b + 13_000_000_000 + b // 10_000) for b in range(0, 20_000_000_000, 100_000_000)]  # 100 ppm
    clock = BoardClock.from_requests(pairs)
    assert len(clock.boots) == 2
    assert clock.offset_ns(0) == 2_000_000_000
    assert clock.boot_for(1_000_000_000, 5_000_000_000) == 1  # covered by both: the later, longer overlap
    assert clock.boot_for(1_000_000_000, 5_000_000_000, offset_hint_ns=1_990_000_000) == 0  # the board's own
    got = clock.to_daemon_ns([0, 10_000_000_000], 1)
    assert got.tolist() == [13_000_000_000, 10_000_000_000 + 13_000_000_000 + 1_000_000]
    assert np.array_equal(clock.to_daemon_ns([5_000_000_000], 0), [7_000_000_000])
    with pytest.raises(FlightLogError, match="no TIMESYNC"):
        BoardClock.from_requests([]).boot_for(0, 1)
