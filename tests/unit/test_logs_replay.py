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
    KIND_HEADER,
    KIND_MOCAP_DATAGRAM,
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


def test_a_corrupted_byte_is_reported_with_its_offset_and_exit_1(
    flown: Session, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run_dir = _copy_run(flown.run_dir, tmp_path / "0001-corrupt")
    seg = segments(run_dir)[0]
    data = bytearray(seg.read_bytes())
    data[len(data) // 2] ^= 0x10
    seg.write_bytes(bytes(data))
    with pytest.raises(RawLogError, match="fails its CRC"):
        load_run(run_dir)
    assert main(["replay", str(run_dir)]) == 1
    assert "cannot replay" in capsys.readouterr().out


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
