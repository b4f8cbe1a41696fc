"""Fuzz target: the raw input log reader (spero_onboard/logs/rawlog.py ``scan_segment`` and replay.py's
``run_from_scans``, what ``spero-onboard replay`` reads a segment with): bytes in, only ``RawLogError`` out.

The check is that the reader never lies: a log it reads without a note consists of whole CRC-valid
records only, and a "cut-off tail" it reports is one (no whole record starts anywhere after it, and the
tail is not a whole record with a damaged length field), found here by brute force, independently of the
reader's own scan. Seeds: a small log written by the daemon's own ``RawLogWriter`` (header, ticks with
mocap samples, FC frames, a ground command, events and results) and its cut-off copies."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import struct
import tempfile
import zlib
from functools import cache
from pathlib import Path

from pymavlink.dialects.v20 import common

from spero_onboard.app.preflight import LoopHealth
from spero_onboard.core.messages import Event, ModeInputs
from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind
from spero_onboard.logs.rawlog import FILE_HEAD, RawLogError, RawLogWriter, SegmentScan, scan_segment
from spero_onboard.logs.replay import RecordedRun, run_from_scans
from spero_onboard.mocap.types import MocapSample
from tests.fuzz.harness import FuzzTarget

_HEAD = struct.Struct("<BQI")


@cache
def _log() -> bytes:
    class _Msg:
        def __init__(self, raw: bytes) -> None:
            self.raw = raw

        def get_msgbuf(self) -> bytes:
            return self.raw

    tx = common.MAVLink(None, srcSystem=2, srcComponent=1)
    frames = [
        bytes(tx.heartbeat_encode(22, 12, 0x81, 0, 4).pack(tx)),
        bytes(tx.rc_channels_encode(5, 18, *[1500] * 18, 200).pack(tx)),
        bytes(tx.extended_sys_state_encode(3, 1).pack(tx)),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        head = {"config_text": "x", "start_ns": 0}
        w = RawLogWriter(Path(tmp), head, max_file_bytes=1 << 20, flush_interval_ns=10**9)
        for i in range(6):
            t = (i + 1) * 10_000_000
            w.record("tick", t, LoopHealth(i, 0, 0, 0.0))
            w.record("mocap", t, MocapSample("vicon", "SPERO", i, t - 5, (0.1 * i, 2.0, 0.5), (1.0, 0.0, 0.0, 0.0)))
            w.record("fc2", t, _Msg(frames[i % 3]))
            if i == 3:
                w.record("ground", t, GroundCommand(GroundCommandKind.KILL, "op", t, "k1"))
                w.record("event", t, Event("critical", "kill"))
            w.record("inputs", t, ModeInputs(arm=i > 2))
        w.close()
        return w.path.read_bytes()


def _seeds() -> list[bytes]:
    log = _log()
    return [log, log[: len(log) - 7], log[: len(log) // 2], log[: len(FILE_HEAD) + 40]]


def _parse(data: bytes) -> tuple[RecordedRun, SegmentScan]:
    scan = scan_segment(data, "fuzz.sprl")
    run = run_from_scans(Path("fuzz"), [(Path("fuzz.sprl"), scan)], 1)
    return run, scan


def _whole_at(data: bytes, p: int) -> bool:
    if p + 17 > len(data):
        return False
    _kind, _t, n = _HEAD.unpack_from(data, p)
    end = p + 13 + n + 4
    return end <= len(data) and zlib.crc32(data[p : p + 13 + n]) == struct.unpack_from("<I", data, end - 4)[0]


def _check(data: bytes, result: object) -> str | None:
    assert isinstance(result, tuple)
    _run, scan = result
    if scan.truncated_at < 0:
        return None  # every byte was in a whole, CRC-valid record
    for p in range(scan.truncated_at + 1, len(data) - 16):
        if _whole_at(data, p):
            return f"'cut-off tail' at byte {scan.truncated_at}, but a whole record starts at byte {p}"
    off, rest = scan.truncated_at, len(data) - scan.truncated_at - 17
    if rest >= 0:
        head = bytearray(data[off : off + 13])
        head[9:13] = struct.pack("<I", rest)
        if zlib.crc32(bytes(head) + data[off + 13 : len(data) - 4]) == struct.unpack_from("<I", data, len(data) - 4)[0]:
            return f"'cut-off tail' at byte {off} is a whole record with a damaged length"
    return None


TARGETS = [FuzzTarget("raw-log", _seeds, _parse, allowed=(RawLogError,), check=_check, max_len=1 << 14)]
