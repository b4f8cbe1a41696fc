"""Size-rotated log segments with a total disk cap shared by every log of every run (bounded disk use).

A run writes into its own directory under the log directory (``NNNN-YYYYmmddTHHMMSSZ``). Each log kind
is a sequence of segments ``<stem>-000<suffix>``, ``<stem>-001<suffix>``, ... A segment is closed and
the next one opened when it would grow past ``max_file_bytes``; after every rotation (and when a run
opens) :func:`enforce_cap` deletes the oldest closed files under the log directory until they, plus a
full segment for each open file, fit ``max_total_bytes``: the total never exceeds the cap, and an open
file is never deleted. Writes are buffered; ``flush`` hands them to the OS
(so they survive the process being killed), ``close`` also fsyncs (so they survive a power cut). A write
the disk cannot take (full) never leaves part of a record in a file: ``SegmentedFile``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

RUN_DIR_RE = re.compile(r"^(\d{4,})-\S+$")
BUFFER_BYTES = 1 << 16


@dataclass(frozen=True, slots=True)
class LogLimits:
    """Disk bounds and flush cadence of the flight logs (see docs/logs.md)."""

    max_file_bytes: int = 64 * 1024 * 1024  # one segment
    max_total_bytes: int = 2 * 1024 * 1024 * 1024  # everything under the log directory, all runs
    flush_interval_ns: int = 200_000_000  # buffered data reaches the OS at least this often (daemon clock)

    def __post_init__(self) -> None:
        if self.max_file_bytes < 4096:
            raise ValueError(f"logs: max_file_bytes must be at least 4096, got {self.max_file_bytes}")
        if self.max_total_bytes < 4 * self.max_file_bytes:
            raise ValueError(
                f"logs: max_total_bytes ({self.max_total_bytes}) must be at least 4 x max_file_bytes "
                f"({self.max_file_bytes}): one open segment per log kind and room for closed ones"
            )
        if self.flush_interval_ns <= 0:
            raise ValueError(f"logs: flush_interval_ns must be positive, got {self.flush_interval_ns}")


def run_dirs(log_dir: Path) -> list[Path]:
    """The run directories under ``log_dir``, oldest first (by their sequence number)."""
    if not log_dir.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in log_dir.iterdir() if p.is_dir() and (m := RUN_DIR_RE.match(p.name))]
    return [p for _, p in sorted(found)]


def new_run_dir(log_dir: Path, stamp: str) -> Path:
    """Create the next run directory ``NNNN-<stamp>`` (sequence = last + 1)."""
    log_dir.mkdir(parents=True, exist_ok=True)
    seq = 1
    existing = run_dirs(log_dir)
    if existing and (m := RUN_DIR_RE.match(existing[-1].name)):
        seq = int(m.group(1)) + 1
    while True:
        path = log_dir / f"{seq:04d}-{stamp}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            seq += 1


def _segment_key(path: Path) -> tuple[int, str]:
    m = re.search(r"-(\d+)\.[^/]*$", path.name)
    return (int(m.group(1)) if m else 0, path.name)


def enforce_cap(log_dir: Path, max_total_bytes: int, keep: Iterable[Path], reserve_bytes: int = 0) -> list[Path]:
    """Delete the oldest closed log files under ``log_dir`` until they and ``reserve_bytes`` fit the cap.

    ``keep`` are the open files (never deleted, not counted: the caller reserves room for them, one full
    segment each, so the total never exceeds the cap). Oldest = earliest run first, then lowest segment
    number. Empty run directories left behind are removed. Returns the deleted files.
    """
    kept = {p.resolve() for p in keep}
    files: list[tuple[Path, int]] = []
    for run in run_dirs(log_dir):
        for f in sorted((p for p in run.iterdir() if p.is_file()), key=_segment_key):
            if f.resolve() in kept:
                continue
            with contextlib.suppress(OSError):
                files.append((f, f.stat().st_size))
    total = sum(size for _, size in files) + reserve_bytes
    deleted: list[Path] = []
    for f, size in files:
        if total <= max_total_bytes:
            break
        with contextlib.suppress(OSError):
            f.unlink()
            deleted.append(f)
            total -= size
    for run in run_dirs(log_dir):
        with contextlib.suppress(OSError):
            if not any(run.iterdir()):
                run.rmdir()
    return deleted


class SegmentedFile:
    """One log kind of one run: ``<run_dir>/<stem>-NNN<suffix>``, rotated by size.

    ``head(segment)`` is written at the start of every segment (each segment describes itself); ``on_rotate``
    is called after each new segment opens (the disk cap). Write errors are counted, never raised.

    A file never holds part of a record: records are buffered whole (``BUFFER_BYTES``) and handed to the OS
    with ``os.write``; when a write fails part-way (disk full, a file size limit), the file is cut back to the
    end of the last whole record the OS took, the records that did not fit are dropped and counted
    (``lost_records``), and ``failing``/``last_error`` say so until a later write succeeds.
    """

    def __init__(
        self,
        run_dir: Path,
        stem: str,
        suffix: str,
        max_file_bytes: int,
        *,
        head: Callable[[int], bytes] = lambda segment: b"",
        on_rotate: Callable[[], None] | None = None,
    ) -> None:
        self.run_dir = run_dir
        self.stem = stem
        self.suffix = suffix
        self.max_file_bytes = max_file_bytes
        self._head = head
        self._on_rotate = on_rotate
        self.segment = -1
        self.size = 0
        self.bytes_written = 0
        self.write_errors = 0
        self.lost_records = 0
        self.failing = False  # the last write to the OS failed (cleared by the next one that succeeds)
        self.last_error = ""
        self.closed = False
        self._head_len = 0
        self._fd: int | None = None
        self._buf = bytearray()
        self._buf_records = 0
        self._committed = 0  # file offset of the end of the last whole record the OS took
        self._open_next()

    @property
    def path(self) -> Path:
        return self.run_dir / f"{self.stem}-{self.segment:03d}{self.suffix}"

    def _open_next(self) -> None:
        self._close_fh(sync=False)
        self.segment += 1
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            self._failed(exc)
            self._fd = None
        self.size = 0
        self._committed = 0
        head = self._head(self.segment)
        self._head_len = len(head)
        if head:
            self._raw_write(head)
        if self._on_rotate is not None and self.segment > 0:
            self._on_rotate()

    def _failed(self, exc: OSError | str) -> None:
        self.write_errors += 1
        self.failing = True
        self.last_error = f"{self.path}: {exc.strerror or exc}" if isinstance(exc, OSError) else f"{self.path}: {exc}"

    def _raw_write(self, data: bytes) -> None:
        if self._fd is None:
            self.lost_records += 1
            self._failed("not open")
            return
        self._buf += data
        self._buf_records += 1
        self.size += len(data)
        self.bytes_written += len(data)
        if len(self._buf) >= BUFFER_BYTES:
            self._drain()

    def _drain(self) -> None:
        """Hand the buffer to the OS; on a failure cut the file back to the last whole record."""
        fd = self._fd
        if fd is None or not self._buf:
            return
        view = memoryview(self._buf)
        done = 0
        try:
            while done < len(view):
                n = os.write(fd, view[done:])
                if n <= 0:
                    raise OSError(errno.ENOSPC, "no space left on device (short write)")
                done += n
        except OSError as exc:
            view.release()
            self._failed(exc)
            self.lost_records += self._buf_records
            self.size = self._committed
            self._buf.clear()
            self._buf_records = 0
            try:  # never leave part of a record: the next record starts where the last whole one ended
                os.ftruncate(fd, self._committed)
                os.lseek(fd, self._committed, os.SEEK_SET)
            except OSError as again:
                self._failed(again)
            return
        view.release()
        self._committed += len(self._buf)
        self._buf.clear()
        self._buf_records = 0
        self.failing = False

    def write(self, data: bytes) -> None:
        """Append one record (never split across segments, never half written)."""
        if self.closed:
            self.write_errors += 1
            return
        n = len(data)
        if self.size + n > self.max_file_bytes and self.size > self._head_len:
            self._open_next()
        if self._fd is None:
            self._raw_write(data)  # counted as lost there
            return
        # _raw_write inlined: the logs write ~17 records per 10 ms tick
        buf = self._buf
        buf += data
        self._buf_records += 1
        self.size += n
        self.bytes_written += n
        if len(buf) >= BUFFER_BYTES:
            self._drain()

    def flush(self) -> None:
        self._drain()

    def _close_fh(self, sync: bool) -> None:
        fd = self._fd
        if fd is None:
            return
        self._drain()
        try:
            if sync:
                os.fsync(fd)
        except OSError as exc:
            self._failed(exc)
        finally:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fd = None

    def close(self) -> None:
        if not self.closed:
            self._close_fh(sync=True)
            self.closed = True


class FlushTimer:
    """Says when buffered logs are due to be flushed, on the daemon clock (time passed in).

    Due every ``interval_ns``; a clock that jumps backwards (a restarted sim clock) also makes it due."""

    def __init__(self, interval_ns: int) -> None:
        self.interval_ns = interval_ns
        self._next_ns: int | None = None

    def due(self, t_ns: int) -> bool:
        nxt = self._next_ns
        if nxt is None:
            self._next_ns = t_ns + self.interval_ns
            return False
        if t_ns >= nxt or t_ns < nxt - self.interval_ns:
            self._next_ns = t_ns + self.interval_ns
            return True
        return False
