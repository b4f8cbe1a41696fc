"""The ``.tlog``: every MAVLink frame in and out of both FC links, in the standard telemetry-log form.

Each record is an 8-byte big-endian uint64 timestamp (microseconds since the Unix epoch) followed by
exactly one MAVLink frame's bytes, as pymavlink's ``mavutil.mavlink_connection("x.tlog")``,
``mavlogdump.py`` and MAVExplorer read it. Timestamps: the ``FrameLog`` hook is called with the daemon
clock (monotonic ns, or the sim's clock under lockstep); the writer maps it to the epoch with a fixed
offset taken once when the run's logs open (``epoch_offset_ns`` = wall time - daemon clock at that
moment). On the SystemClock this is wall time at write; under lockstep it is the sim clock laid onto
the wall time the run started, so tlog times stay monotonic and spaced as the sim ticked.

Implements ``spero_onboard.links.port.FrameLog``. Direction and link are not part of the tlog format
(the frame's system/component ids tell who sent it); they are counted here.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from spero_onboard.logs.files import FlushTimer, SegmentedFile

_STAMP = struct.Struct(">Q")
MAVLINK1_MAGIC = 0xFE
MAVLINK2_MAGIC = 0xFD
_MAGICS = frozenset((MAVLINK1_MAGIC, MAVLINK2_MAGIC))
_KEYS: dict[tuple[str, str], str] = {}  # (link, direction) -> its ``frames`` key, made once


class TlogWriter:
    """``<run_dir>/flight-NNN.tlog``, rotated by size; flushed every ``flush_interval_ns`` of daemon time."""

    def __init__(
        self,
        run_dir: Path,
        *,
        epoch_offset_ns: int,
        max_file_bytes: int,
        flush_interval_ns: int,
        on_rotate: Callable[[], None] | None = None,
    ) -> None:
        self.epoch_offset_ns = epoch_offset_ns
        self.flush_interval_ns = flush_interval_ns
        self.file = SegmentedFile(run_dir, "flight", ".tlog", max_file_bytes, on_rotate=on_rotate)
        self.frames: dict[str, int] = {}
        self.rejected = 0
        self.last_error = ""
        self._timer = FlushTimer(flush_interval_ns)
        self.deferred = False  # True: frames are queued until write_deferred() (the daemon in lockstep)
        self._pending: list[tuple[str, str, int, bytes]] = []

    def record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None:
        """One frame (``FrameLog``). A frame that is not one whole MAVLink frame is counted and skipped."""
        if self.deferred:
            self._pending.append((direction, link, t_ns, raw))
            return
        self._record(direction, link, t_ns, raw)

    def write_deferred(self) -> None:
        """Write the frames queued while ``deferred``, in order: what ``_record`` does for each, in one loop
        (~10 frames a tick in lockstep; the per-frame calls and lookups were most of their cost), the flush
        timer's deadline held in a local and each frame tested against it, so the flushes fall on the same
        frames (tests/unit/test_perf_paths.py checks it against ``_record`` frame by frame)."""
        pending, self._pending = self._pending, []
        if not pending:
            return
        write = self.file.write
        pack = _STAMP.pack
        offset = self.epoch_offset_ns
        frames = self.frames
        keys = _KEYS
        magics = _MAGICS
        timer = self._timer
        interval = timer.interval_ns
        nxt = timer._next_ns  # FlushTimer.due, inlined: the same deadline, the same tests
        try:
            for direction, link, t_ns, raw in pending:
                if not raw or raw[0] not in magics:
                    self._record(direction, link, t_ns, raw)  # counted and skipped there
                    continue
                stamp_us = (t_ns + offset) // 1000
                write(pack(stamp_us if stamp_us > 0 else 0) + raw)
                key = keys.get((link, direction))
                if key is None:
                    key = keys[(link, direction)] = f"{link}_{direction}"
                frames[key] = frames.get(key, 0) + 1
                if nxt is None:
                    nxt = t_ns + interval
                elif t_ns >= nxt or t_ns < nxt - interval:
                    nxt = t_ns + interval
                    self.file.flush()
        finally:
            timer._next_ns = nxt

    def _record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None:
        if not raw or raw[0] not in _MAGICS:
            self.rejected += 1
            self.last_error = f"{link} {direction}: not a MAVLink frame ({raw[:4].hex()}...), not logged"
            return
        stamp_us = max(0, (t_ns + self.epoch_offset_ns) // 1000)
        self.file.write(_STAMP.pack(stamp_us) + raw)
        key = _KEYS.get((link, direction))
        if key is None:
            key = _KEYS[(link, direction)] = f"{link}_{direction}"
        frames = self.frames
        frames[key] = frames.get(key, 0) + 1
        if self._timer.due(t_ns):
            self.flush()

    def maybe_flush(self, t_ns: int) -> None:
        if self._timer.due(t_ns):
            self.flush()

    def flush(self) -> None:
        if self._pending:
            self.write_deferred()
        self.file.flush()

    def close(self) -> None:
        self.write_deferred()
        self.file.close()

    @property
    def path(self) -> Path:
        return self.file.path


# --- reader -------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TlogFrame:
    """One record of a tlog: the stamp (Unix us), the frame's message id, sender and its bytes."""

    t_us: int
    msg_id: int
    src_system: int
    src_component: int
    raw: bytes


def read_frames(path: Path, wanted: frozenset[int] | None = None) -> tuple[list[TlogFrame], str]:
    """Every record of a tlog (only message ids in ``wanted`` when given), without decoding: the frame's header
    is read for the id and sender, so a caller decodes only what it needs (pymavlink's ``decode``). Returns
    (frames, problem): a record that is not one whole MAVLink frame ends the read, named in ``problem``
    ("" = the file read to its end; a cut-off last record, the writer killed mid-write, is no problem)."""
    data = path.read_bytes()
    out: list[TlogFrame] = []
    off = 0
    n = len(data)
    while off + 8 < n:
        (t_us,) = _STAMP.unpack_from(data, off)
        p = off + 8
        magic = data[p]
        if magic == MAVLINK2_MAGIC and p + 10 <= n:
            size = 12 + data[p + 1] + (13 if data[p + 2] & 1 else 0)
            msg_id = data[p + 7] | (data[p + 8] << 8) | (data[p + 9] << 16)
            src_sys, src_comp = data[p + 5], data[p + 6]
        elif magic == MAVLINK1_MAGIC and p + 6 <= n:
            size = 8 + data[p + 1]
            msg_id, src_sys, src_comp = data[p + 5], data[p + 3], data[p + 4]
        else:
            if p + 10 > n:
                break  # cut off inside the last record
            return out, f"{path}: byte {p} is not the start of a MAVLink frame (0x{magic:02x}): read stops there"
        if p + size > n:
            break
        if wanted is None or msg_id in wanted:
            out.append(TlogFrame(int(t_us), msg_id, src_sys, src_comp, data[p : p + size]))
        off = p + size
    return out, ""
