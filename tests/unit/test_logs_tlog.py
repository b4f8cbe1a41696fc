"""The tlog: pymavlink reads every frame back (both boards' and the daemon's own), with the mapped epoch
timestamps; buffered writes flushed on the daemon clock; rotation by size under a total disk cap."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from spero_onboard.logs.files import LogLimits, SegmentedFile, enforce_cap, new_run_dir, run_dirs
from spero_onboard.logs.tlog import TlogWriter
from tests.unit.test_links_support import Board

pytestmark = pytest.mark.unit

MS = 1_000_000
EPOCH_OFFSET_NS = 1_765_000_000 * 1_000_000_000


class _Sink:
    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, buf: bytes) -> None:
        self.data += buf


def _daemon_encoder(system_id: int) -> tuple[Any, _Sink]:
    sink = _Sink()
    return mavlink.MAVLink(sink, srcSystem=system_id, srcComponent=191), sink


def _frames() -> list[tuple[str, str, bytes, tuple[int, int, str]]]:
    """(direction, link, raw, (sysid, compid, type)): FC1 and FC2 frames and the daemon's own."""
    out: list[tuple[str, str, bytes, tuple[int, int, str]]] = []
    b1, b2 = Board(1), Board(2)
    for board, link, sysid in ((b1, "fc1", 1), (b2, "fc2", 2)):
        for msg in (board.heartbeat(True), board.raw_rpm(0, 7000.0), board.ext_state(3, 1)):
            out.append(("in", link, bytes(msg.get_msgbuf()), (sysid, 1, msg.get_type())))
        mav, sink = _daemon_encoder(sysid)
        mav.send(mav.heartbeat_encode(18, 8, 0, 3, 4))
        out.append(("out", link, bytes(sink.data), (sysid, 191, "HEARTBEAT")))
        sink.data.clear()
        mav.send(mav.command_long_encode(sysid, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0))
        out.append(("out", link, bytes(sink.data), (sysid, 191, "COMMAND_LONG")))
    return out


def _read_tlog(path: Path) -> list[Any]:
    conn = mavutil.mavlink_connection(str(path), dialect="common")
    msgs = []
    while (m := conn.recv_match()) is not None:
        msgs.append(m)
    conn.close()
    return msgs


def test_pymavlink_reads_every_frame_back_with_its_timestamp(tmp_path: Path) -> None:
    w = TlogWriter(tmp_path, epoch_offset_ns=EPOCH_OFFSET_NS, max_file_bytes=1 << 20, flush_interval_ns=200 * MS)
    frames = _frames()
    for i, (direction, link, raw, _) in enumerate(frames):
        w.record(direction, link, 3_000 * MS + i * 10 * MS, raw)
    w.close()
    msgs = _read_tlog(w.path)
    got = [(m.get_srcSystem(), m.get_srcComponent(), m.get_type()) for m in msgs]
    assert got == [f[3] for f in frames]
    assert {m.get_srcSystem() for m in msgs} == {1, 2}
    stamps = [m._timestamp for m in msgs]
    expect = [(EPOCH_OFFSET_NS + 3_000 * MS + i * 10 * MS) / 1e9 for i in range(len(frames))]
    assert stamps == pytest.approx(expect, abs=2e-6)
    assert msgs[3].custom_mode == 3  # the daemon's heartbeat decoded field by field
    assert w.frames == {"fc1_in": 3, "fc1_out": 2, "fc2_in": 3, "fc2_out": 2}


def test_a_record_that_is_not_a_mavlink_frame_is_counted_not_logged(tmp_path: Path) -> None:
    w = TlogWriter(tmp_path, epoch_offset_ns=0, max_file_bytes=1 << 20, flush_interval_ns=200 * MS)
    w.record("in", "fc1", 1, b"\x00\x01garbage")
    w.record("in", "fc1", 2, b"")
    w.close()
    assert w.rejected == 2
    assert "fc1 in: not a MAVLink frame" in w.last_error
    assert w.path.stat().st_size == 0


def test_writes_are_buffered_and_reach_the_file_every_flush_interval(tmp_path: Path) -> None:
    w = TlogWriter(tmp_path, epoch_offset_ns=0, max_file_bytes=1 << 20, flush_interval_ns=200 * MS)
    raw = _frames()[0][2]
    record = 8 + len(raw)
    for k in range(10):  # 0..90 ms: inside the first interval
        w.record("in", "fc1", k * 10 * MS, raw)
    assert w.path.stat().st_size == 0  # buffered
    w.record("in", "fc1", 200 * MS, raw)  # the interval has passed: flushed
    assert w.path.stat().st_size == 11 * record
    w.record("in", "fc1", 210 * MS, raw)
    assert w.path.stat().st_size == 11 * record
    w.record("in", "fc1", 50 * MS, raw)  # the clock went back (a restarted sim clock): flush too
    assert w.path.stat().st_size == 13 * record
    w.close()


def test_rotation_by_size_keeps_frames_whole_and_the_cap_deletes_the_oldest_runs_first(tmp_path: Path) -> None:
    log_dir = tmp_path / "logs"
    old = new_run_dir(log_dir, "old")
    (old / "flight-000.tlog").write_bytes(b"\0" * 6000)
    (old / "inputs-000.sprl").write_bytes(b"\0" * 3000)
    run = new_run_dir(log_dir, "new")
    assert [p.name for p in run_dirs(log_dir)] == [old.name, run.name]
    limits = LogLimits(max_file_bytes=4096, max_total_bytes=4 * 4096)
    holder: dict[str, TlogWriter] = {}

    def cap() -> None:
        enforce_cap(log_dir, limits.max_total_bytes, [holder["w"].path], reserve_bytes=limits.max_file_bytes)

    w = TlogWriter(run, epoch_offset_ns=0, max_file_bytes=limits.max_file_bytes, flush_interval_ns=200 * MS,
                   on_rotate=cap)  # fmt: skip
    holder["w"] = w
    frames = _frames()
    n = 0
    for k in range(1000):
        direction, link, raw, _ = frames[k % len(frames)]
        w.record(direction, link, k * MS, raw)
        n += 1
    w.close()
    segs = sorted(run.glob("flight-*.tlog"))
    total = sum(p.stat().st_size for p in log_dir.rglob("*") if p.is_file())
    assert total <= limits.max_total_bytes
    assert not old.exists()  # the older run went first, then the oldest segments of this one
    assert all(p.stat().st_size <= limits.max_file_bytes for p in segs)
    assert segs[-1] == w.path
    assert w.file.segment >= 5  # it rotated
    assert not (run / "flight-000.tlog").exists()
    kept = [m for p in segs for m in _read_tlog(p)]
    # every remaining segment holds whole frames only: pymavlink reads each one completely
    assert sum(p.stat().st_size for p in segs) == sum(8 + len(m.get_msgbuf()) for m in kept)
    assert len(kept) < n


def test_cap_never_deletes_an_open_file(tmp_path: Path) -> None:
    run = new_run_dir(tmp_path, "x")
    f = SegmentedFile(run, "flight", ".tlog", 1 << 20)
    f.write(b"\1" * 10_000)
    f.flush()
    (run / "flight-000.old").write_bytes(b"\2" * 100)
    deleted = enforce_cap(tmp_path, 5_000, [f.path], reserve_bytes=10_000)
    assert [p.name for p in deleted] == ["flight-000.old"]  # the closed file goes, the open one stays
    assert f.path.exists()
    f.close()


def test_limits_refuse_a_cap_that_cannot_hold_two_segments() -> None:
    with pytest.raises(ValueError, match="max_total_bytes"):
        LogLimits(max_file_bytes=1 << 20, max_total_bytes=3 << 20)
