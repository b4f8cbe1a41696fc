"""Record a synthetic flight through the real DaemonCore (stand-in ports, ManualClock), replay it through a
rebuilt core: reproduced exactly; an altered, corrupted, cut-off or incomplete log says where and how."""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from sim.vicon import ViconObject, encode_frame
from spero_onboard.cli import main
from spero_onboard.logs.files import LogLimits
from spero_onboard.logs.rawlog import (
    FILE_HEAD,
    KIND_FC2,
    KIND_GROUND,
    KIND_HEADER,
    KIND_MOCAP_DATAGRAM,
    KIND_RESULT,
    KIND_TICK,
    RawLogError,
    RawRecord,
    decode_mocap_datagram,
    encode_mocap_datagram,
    encode_record,
    read_segment,
    segments,
)
from spero_onboard.logs.replay import load_run, replay_run
from spero_onboard.mocap.vicon import decode_datagram
from tests.unit.test_links_support import Board
from tests.unit.test_logs_support import Session, flew_the_synthetic_flight, record_session

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Session:
    return record_session(tmp_path_factory.mktemp("flight"))


def _changes(states: list[str]) -> list[str]:
    return [k for k, _ in itertools.groupby(states)]


def _rewrite(seg: Path, edit: Callable[[RawRecord], bytes | None]) -> None:
    """Rewrite a segment with ``edit(record) -> payload | None`` applied (records re-encoded, CRCs valid)."""
    scan = read_segment(seg)
    out = bytearray(FILE_HEAD)
    out += encode_record(KIND_HEADER, 0, json.dumps(scan.header, sort_keys=True).encode())
    for rec in scan.records:
        payload = edit(rec)
        out += encode_record(rec.kind, rec.t_ns, rec.payload if payload is None else payload)
    seg.write_bytes(bytes(out))


def _copy_run(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def test_the_recorded_flight_replays_exactly_through_daemon_core(
    flown: Session, capsys: pytest.CaptureFixture[str]
) -> None:
    assert flew_the_synthetic_flight(_changes(flown.states))  # the session flew something worth replaying
    run = load_run(flown.run_dir)
    assert len(run.ticks) == len(flown.states) == 600
    assert [t.result.state_name() if t.result else None for t in run.ticks] == flown.states
    assert run.header["software_version"] == "test"
    assert run.header["config_text"].startswith('vehicle = "spero-test"')
    report = replay_run(run)
    assert report.ok, report.summary()
    assert report.compared == 600
    assert [s.split(" ")[0] for _, _, s in report.sequence] == _changes(flown.states)
    assert main(["replay", str(flown.run_dir)]) == 0
    out = capsys.readouterr().out
    assert "reproduced exactly (600 ticks)" in out
    assert "KILL (kill)" in out


def test_replay_of_a_log_directory_replays_each_run(flown: Session, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", "--quiet", str(flown.run_dir.parent)]) == 0
    assert capsys.readouterr().out.strip() == f"{flown.run_dir.name}: reproduced exactly (600 ticks)"


def test_an_altered_rc_frame_makes_replay_diverge_at_that_tick(
    flown: Session, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-altered")
    board = Board(2)
    t0 = flown.core.start_ns + 1_500_000_000  # 1.5 s in: the pilot holds the arm switch on
    altered: list[int] = []

    def edit(rec: RawRecord) -> bytes | None:
        if rec.kind != KIND_FC2 or not t0 <= rec.t_ns < t0 + 1_000_000_000:
            return None
        raw = rec.payload
        if int.from_bytes(raw[7:10], "little") != 65:  # MAVLink 2 message id: RC_CHANNELS is 65
            return None
        altered.append(rec.t_ns)
        rc = [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1500]  # the arm switch off
        return bytes(board.rc_channels(0, rc).get_msgbuf())

    _rewrite(segments(run_dir)[0], edit)
    assert altered
    report = replay_run(load_run(run_dir))
    first, d = report.divergence, report.state_divergence
    assert first is not None
    assert first.what == "inputs"  # the arm switch the core saw differs at once...
    assert first.t_ns == altered[0]
    assert d is not None  # ...and the state follows
    assert d.what == "state"
    assert d.t_ns >= altered[0]
    assert d.expected.startswith("ARMED")
    assert not d.got.startswith("ARMED")
    assert main(["replay", str(run_dir)]) == 1
    out = capsys.readouterr().out
    assert f"diverged at tick {d.tick} " in out
    assert "expected state ARMED" in out


def test_a_changed_mocap_datagram_shows_as_different_inputs_in_the_next_tick(flown: Session, tmp_path: Path) -> None:
    """The raw log holds each mocap datagram as it arrived (5 ms before its tick here); replay decodes it again:
    a datagram moved 10 mm up changes the height the next tick sees."""
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-mocap")
    target = flown.core.start_ns + 3_000_000_000
    edited = []

    def edit(rec: RawRecord) -> bytes | None:
        if rec.kind != KIND_MOCAP_DATAGRAM or rec.t_ns != target - 5_000_000:
            return None
        data = decode_mocap_datagram(rec.payload)
        dg = decode_datagram(data)
        (obj,) = dg.objects
        x, y, z = obj.pos_mm
        edited.append(obj)
        moved = ViconObject(obj.name, (x, y, z + 10.0), obj.rot_rad)
        return encode_mocap_datagram(encode_frame(dg.frame_number, [moved], block_size=len(data))[0])

    _rewrite(segments(run_dir)[0], edit)
    assert len(edited) == 1
    report = replay_run(load_run(run_dir))
    d = report.divergence
    assert d is not None
    assert d.t_ns == target
    assert d.what == "inputs"  # same state, but the height the core saw differs
    assert "inputs differ" in report.summary()


FIELDS = {"kind": 0, "t_ns": 3, "length": 9, "length_high": 12, "payload": 14, "crc": -2}  # byte in each field


def _record_bytes(seg: Path, index: int) -> tuple[int, int]:
    """(offset, length) of the ``index``-th record after the header, found by reading (not by file size)."""
    scan = read_segment(seg)
    rec = scan.records[index]
    return rec.offset, 13 + len(rec.payload) + 4


@pytest.mark.parametrize("field", list(FIELDS))
@pytest.mark.parametrize("where", ["first", "middle", "last"])
def test_a_corrupted_byte_anywhere_is_reported_with_its_offset_and_exit_1(
    flown: Session, tmp_path: Path, capsys: pytest.CaptureFixture[str], field: str, where: str
) -> None:
    """One flipped byte in any field of a record, wherever the record is in the file, is corruption named
    with the record's byte offset, never a cut-off tail (before: a flipped length byte in the middle made
    `replay` print "reproduced exactly" for half the flight). The record is chosen by reading the log, so
    the test does not depend on how long the temp path in the recorded config is."""
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-corrupt")
    seg = segments(run_dir)[0]
    n = len(read_segment(seg).records)
    index = {"first": 0, "middle": n // 2, "last": n - 1}[where]
    off, size = _record_bytes(seg, index)
    pos = off + (FIELDS[field] if FIELDS[field] >= 0 else size + FIELDS[field])
    data = bytearray(seg.read_bytes())
    data[pos] ^= 0x10 if field != "length_high" else 0x01
    seg.write_bytes(bytes(data))
    with pytest.raises(RawLogError, match=f"record at byte {off}\\b") as info:
        load_run(run_dir)
    assert "ends inside" not in str(info.value)
    assert main(["replay", str(run_dir)]) == 1
    out = capsys.readouterr().out
    assert "cannot replay" in out
    assert f"byte {off}" in out
    assert "reproduced exactly" not in out


def test_a_flipped_length_byte_mid_file_is_corruption_not_a_cut_tail(flown: Session, tmp_path: Path) -> None:
    """The issue's row, exactly: a length byte raised so the record seems to run past the end of the file."""
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-length")
    seg = segments(run_dir)[0]
    off, _ = _record_bytes(seg, len(read_segment(seg).records) // 2)
    data = bytearray(seg.read_bytes())
    data[off + 11] = 0xFF  # length now ~16.7 MB: more than the file holds, under MAX_PAYLOAD
    seg.write_bytes(bytes(data))
    with pytest.raises(RawLogError, match="length is corrupt"):
        load_run(run_dir)


@pytest.mark.parametrize(
    ("kind", "payload"),
    [
        (KIND_MOCAP_DATAGRAM, b"\x01"),  # shorter than its length field
        (KIND_GROUND, b"{not json"),
        (KIND_GROUND, b'{"kind": "explode", "sender": "x", "nonce_ns": 1, "id": "a"}'),
        (KIND_RESULT, bytes([99]) + bytes(16)),
        (KIND_TICK, b"short"),
    ],
)
def test_a_crc_valid_bad_payload_is_an_error_not_a_traceback(
    flown: Session, tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: int, payload: bytes
) -> None:
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-payload")
    seg = segments(run_dir)[0]
    scan = read_segment(seg)
    out = bytearray(FILE_HEAD) + encode_record(KIND_HEADER, 0, json.dumps(scan.header, sort_keys=True).encode())
    ticks, bad = 0, 0
    for rec in scan.records:
        ticks += rec.kind == KIND_TICK
        if ticks >= 10 and not bad and rec.kind == kind:  # that kind's record in the tenth tick: bad, CRC valid
            out += encode_record(rec.kind, rec.t_ns, payload)
            bad += 1
            continue
        out += encode_record(rec.kind, rec.t_ns, rec.payload)
        if ticks == 10 and not bad and rec.kind == KIND_TICK and kind == KIND_GROUND:  # no ground in the flight
            out += encode_record(KIND_GROUND, rec.t_ns, payload)
            bad += 1
    seg.write_bytes(bytes(out))
    assert bad == 1
    with pytest.raises(RawLogError, match="bad payload"):
        load_run(run_dir)
    assert main(["replay", str(run_dir)]) == 1
    captured = capsys.readouterr()
    assert "cannot replay" in captured.out
    assert "Traceback" not in captured.out + captured.err


def test_a_header_that_is_not_an_object_or_names_no_segment_is_an_error(
    flown: Session, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, header in (("list", b"[1, 2]"), ("segment", b'{"segment": "zero"}'), ("empty", b"{}")):
        run_dir = _copy_run(flown.run_dir, tmp_path / f"0001-{name}")
        seg = segments(run_dir)[0]
        scan = read_segment(seg)
        out = bytearray(FILE_HEAD) + encode_record(KIND_HEADER, 0, header)
        for rec in scan.records:
            out += encode_record(rec.kind, rec.t_ns, rec.payload)
        seg.write_bytes(bytes(out))
        assert main(["replay", str(run_dir)]) == 1, name
        captured = capsys.readouterr()
        assert "cannot replay" in captured.out, name
        assert "Traceback" not in captured.out + captured.err


def test_a_cut_off_tail_is_replayed_up_to_the_last_whole_record(flown: Session, tmp_path: Path) -> None:
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-cut")
    seg = segments(run_dir)[0]
    data = seg.read_bytes()
    seg.write_bytes(data[: len(data) - 7])  # killed in the middle of writing the last record
    run = load_run(run_dir)
    assert any("ends inside" in n for n in run.notes)
    report = replay_run(run)
    assert report.ok, report.summary()
    assert report.compared == 599  # the last tick's result was the cut record


def test_a_killed_run_replays_what_was_flushed(tmp_path: Path) -> None:
    s = record_session(tmp_path, kill_at_s=4.2)  # stopped at 4.2 s: logs neither flushed nor closed
    on_disk = _copy_run(s.run_dir, tmp_path / "0001-killed")  # what a kill -9 would leave
    s.logs.close()
    run = load_run(on_disk)
    assert len(s.states) == 419  # ticks at 0.01 .. 4.19 s
    assert 399 <= len(run.ticks) <= 419  # the periodic flush (every 200 ms of daemon time) bounds the loss
    report = replay_run(run)
    assert report.ok, report.summary()
    assert "KILL" in [x.split(" ")[0] for _, _, x in report.sequence]
    events = [json.loads(x) for x in (on_disk / "events-000.jsonl").read_text().splitlines()]
    assert [e["state"] for e in events if e["kind"] == "state"][-1] == "KILL"  # flushed when KILL began


def test_rotated_segments_replay_as_one_run(tmp_path: Path) -> None:
    s = record_session(tmp_path, limits=LogLimits(max_file_bytes=16_384, max_total_bytes=1 << 30))
    segs = segments(s.run_dir)
    assert len(segs) > 3
    assert [read_segment(p).header["segment"] for p in segs] == list(range(len(segs)))
    report = replay_run(load_run(s.run_dir))
    assert report.ok, report.summary()
    assert report.compared == 600
    segs[0].unlink()  # the disk cap took the run's start: replay refuses, naming why
    with pytest.raises(RawLogError, match="first segments were deleted"):
        load_run(s.run_dir)


def test_no_log_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(tmp_path)]) == 2
    assert "no raw input log" in capsys.readouterr().err


def test_events_log_head_and_state_changes(flown: Session) -> None:
    lines = [json.loads(x) for x in (flown.run_dir / "events-000.jsonl").read_text().splitlines()]
    head = lines[0]
    assert head["kind"] == "head"
    assert head["software_version"] == "test"
    assert head["config_hash"] == flown.core.config_hash
    states = [e for e in lines if e["kind"] == "state"]
    assert ["SETTLING"] + [e["state"] for e in states] == _changes(flown.states)
    kill = next(e for e in states if e["state"] == "KILL")
    assert kill["severity"] == "critical"
    assert kill["t"] == pytest.approx(1_765_000_000.0 + (kill["t_ns"] - flown.core.start_ns + 10_000_000) / 1e9)
    refusals = [e for e in lines if e["kind"] == "event" and "refused" in e["text"]]
    assert all({"t", "severity", "text", "state"} <= e.keys() for e in refusals)
