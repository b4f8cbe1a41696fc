"""The raw input log: everything ``DaemonCore.tick`` consumed, per tick, so ``replay`` can run it again.

Format (version 1), one file per segment ``inputs-NNN.sprl``::

    magic  b"SPRL" + version (u8) + b"\\n"
    record struct "<BQI" (kind, t_ns, payload length) + payload + "<I" crc32 of the 13 header bytes
           and the payload (a flipped bit, a cut-off tail or a stray byte is detected, never misread)

Every segment starts with a HEADER record (JSON): format version, software version, config sha256 and
the config file's text, both PX4 parameter files' text, the persisted last state file's text, the
core's ``start_ns``, dry run, whether the ground link is configured, and the segment number. Then, per
tick, in the order the core consumed them:

- TICK    the tick time (``t_ns``) and the ``LoopHealth`` the daemon gave the core ("<qqqd");
- MOCAP_DATAGRAM  each mocap datagram (zenoh: payload) the core handled, at its arrival time (``t_ns``),
          between ticks: "<I" its length, then its bytes without their trailing NUL padding (a Vicon datagram
          is padded to the block size; the decoder sees exactly the original bytes again). Replay feeds it back
          through ``DaemonCore.on_mocap``, the same decoder and relay, after the tick it follows;
- MOCAP   (logs from before MOCAP_DATAGRAM) each decoded ``MocapSample`` (binary, floats as IEEE doubles);
- FC1/FC2 each MAVLink frame the link returned (its raw bytes, signature included);
- GROUND  each ground command (JSON);
- EVENT   each event the core said (JSON; not an input, kept for reading);
- RESULT  written when the next tick starts (or at close): the state after the tick (-1 = still
          settling), its reason, and 8-byte blake2b digests of the ``ModeInputs`` and ``ModeOutput``
          values, which replay compares. The header's ``"digest"`` names how they are computed
          (``digest``: marshal of the plain values; logs from before the key: ``repr_digest``).

Unknown record kinds are skipped by the reader (counted), so a later version can add kinds.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import logging
import marshal
import math
import operator
import struct
import zlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from spero_onboard.app.preflight import LoopHealth
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.messages import Event, ModeInputs, ModeOutput
from spero_onboard.core.states import FlightState
from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind
from spero_onboard.logs.files import FlushTimer, SegmentedFile
from spero_onboard.mocap.types import MocapSample

log = logging.getLogger("spero_onboard.logs")

MAGIC = b"SPRL"
VERSION = 1
FILE_HEAD = MAGIC + bytes([VERSION]) + b"\n"
STEM, SUFFIX = "inputs", ".sprl"

KIND_HEADER = 0
KIND_TICK = 1
KIND_MOCAP = 2
KIND_FC1 = 3
KIND_FC2 = 4
KIND_GROUND = 5
KIND_EVENT = 6
KIND_RESULT = 7
KIND_MOCAP_DATAGRAM = 8
_FC_KINDS = {"fc1": KIND_FC1, "fc2": KIND_FC2}

_REC = struct.Struct("<BQI")
_CRC = struct.Struct("<I")
_LOOP = struct.Struct("<qqqd")
_MOCAP = struct.Struct("<qq8dB")
_RESULT = struct.Struct("<b8s8s")
_DGRAM_LEN = struct.Struct("<I")
SETTLING = -1
MAX_PAYLOAD = 1 << 24


#: how RESULT digests are computed, named in each segment's header (``"digest"``); a header without the
#: key is from before it existed and used ``repr_digest``
DIGEST_MARSHAL = "marshal2-blake2b8"
DIGEST_REPR = "repr-blake2b8"
_PLAIN_TYPES = frozenset({float, int, bool, str, bytes, type(None)})
_CONVERTERS: dict[type, Callable[[Any], object]] = {}


def repr_digest(obj: object) -> bytes:
    """8-byte digest of an object's repr (dataclass reprs are deterministic, floats exact)."""
    return hashlib.blake2b(repr(obj).encode(), digest_size=8).digest()


def _plain(v: object) -> object:
    """``v`` as plain values marshal takes: a dataclass as (class name, *fields), an enum as (class name,
    value), tuples and lists as tuples, dicts kept in order. Anything else raises ValueError. One converter
    per type, built on first use (a dataclass's fields read with one ``attrgetter``): the same values as the
    field-by-field walk, at a fraction of its cost (the raw log digests two of them every tick)."""
    t = type(v)
    if t in _PLAIN_TYPES:
        return v
    conv = _CONVERTERS.get(t)
    if conv is None:
        conv = _CONVERTERS[t] = _converter(t)
    return conv(v)


def _converter(t: type) -> Callable[[Any], object]:
    plain = _PLAIN_TYPES
    if issubclass(t, enum.Enum):
        enum_name = t.__name__
        members = {m: (enum_name, m.value) for m in t}  # each member's plain form, made once (``.value`` is slow)

        def from_member(v: Any) -> object:
            got = members.get(v)
            return got if got is not None else (enum_name, v.value)  # a Flag's combination: not a listed member

        return from_member
    names = tuple(f.name for f in dataclasses.fields(t)) if dataclasses.is_dataclass(t) else ()
    if names:
        return _fields_converter(t.__name__, names)
    if t is tuple or t is list:
        return lambda v: tuple([x if type(x) in plain else _plain(x) for x in v])
    if t is dict:

        def from_dict(d: Any) -> object:
            if plain.issuperset(map(type, d.values())):
                return d
            return {k: _plain(x) for k, x in d.items()}

        return from_dict

    def refuse(_v: Any) -> object:
        raise ValueError(f"no plain form for {t.__name__}")

    return refuse


def _fields_converter(name: str, names: tuple[str, ...]) -> Callable[[Any], object]:
    """``(name, *plain fields)`` for a dataclass: its fields read with one ``attrgetter`` and each field's test
    written out (no loop, no list: the raw log digests ModeInputs' 27 fields every tick). The field names go
    into the generated code only as ``f0, f1, ...`` positions, never as text."""
    get = operator.attrgetter(*names)
    if len(names) == 1:
        return lambda v: (name, _plain(get(v)))
    args = [f"f{i}" for i in range(len(names))]
    items = ", ".join(f"{a} if type({a}) in plain else _plain({a})" for a in args)
    src = f"def from_fields(v):\n    {', '.join(args)} = get(v)\n    return (name, {items})\n"
    scope: dict[str, Any] = {"get": get, "name": name, "plain": _PLAIN_TYPES, "_plain": _plain}
    exec(compile(src, f"<rawlog plain form of {name}>", "exec"), scope)
    return cast(Callable[[Any], object], scope["from_fields"])


def digest(obj: object) -> bytes:
    """8-byte digest of an object's value (``DIGEST_MARSHAL``): its plain form (``_plain``) in marshal
    format 2 (no back-references, so equal values give equal bytes; floats as their IEEE bits). About
    half the cost of ``repr_digest``: no float-to-text conversions. Something without a plain form
    falls back to its repr."""
    try:
        data = marshal.dumps(cast(Any, _plain(obj)), 2)
    except ValueError:
        data = b"repr:" + repr(obj).encode()
    return hashlib.blake2b(data, digest_size=8).digest()


DIGESTS: dict[str, Callable[[object], bytes]] = {DIGEST_MARSHAL: digest, DIGEST_REPR: repr_digest}


def digest_for(header: Mapping[str, Any]) -> Callable[[object], bytes]:
    """The digest function a segment's header names (``repr_digest`` for a header without one)."""
    name = str(header.get("digest", DIGEST_REPR))
    if name not in DIGESTS:
        raise RawLogError(f"raw log header names digest {name!r}; this reader knows {', '.join(sorted(DIGESTS))}")
    return DIGESTS[name]


# --- codecs (pure) -------------------------------------------------------------------------------
def encode_record(kind: int, t_ns: int, payload: bytes) -> bytes:
    record = _REC.pack(kind, t_ns, len(payload)) + payload
    return record + _CRC.pack(zlib.crc32(record))


def encode_mocap(s: MocapSample) -> bytes:
    quality = math.nan if s.quality is None else float(s.quality)
    flags = (1 if s.occluded else 0) | (2 if s.quality is None else 0)
    src, body = s.source.encode(), s.body.encode()
    return (
        _MOCAP.pack(s.frame_number, s.capture_ns, *s.pos_m, *s.q_wxyz, quality, flags)
        + bytes([len(src)])
        + src
        + bytes([len(body)])
        + body
    )


def decode_mocap(p: bytes) -> MocapSample:
    vals = _MOCAP.unpack_from(p, 0)
    frame, capture = int(vals[0]), int(vals[1])
    x, y, z, qw, qx, qy, qz, quality = (float(v) for v in vals[2:10])
    flags = int(vals[10])
    off = _MOCAP.size
    n = p[off]
    src = p[off + 1 : off + 1 + n].decode()
    off += 1 + n
    n = p[off]
    body = p[off + 1 : off + 1 + n].decode()
    if off + 1 + n != len(p):
        raise ValueError(f"mocap record: {len(p) - off - 1 - n} trailing bytes")
    return MocapSample(
        src, body, frame, capture, (x, y, z), (qw, qx, qy, qz), None if flags & 2 else quality, bool(flags & 1)
    )


def encode_mocap_datagram(data: bytes) -> bytes:
    """A mocap datagram as recorded: its length, then its bytes without the trailing NULs (padding)."""
    return _DGRAM_LEN.pack(len(data)) + data.rstrip(b"\0")


def decode_mocap_datagram(p: bytes) -> bytes:
    """The recorded datagram, byte for byte (the NULs put back). Raises ValueError on a bad record."""
    if len(p) < _DGRAM_LEN.size:
        raise ValueError(f"mocap datagram record of {len(p)} bytes has no length")
    (n,) = _DGRAM_LEN.unpack_from(p, 0)
    body = p[_DGRAM_LEN.size :]
    if len(body) > n or n > MAX_PAYLOAD:
        raise ValueError(f"mocap datagram record: {len(body)} bytes for a datagram of {n}")
    return body + bytes(n - len(body))


def encode_ground(c: GroundCommand) -> bytes:
    return json.dumps({"kind": c.kind.value, "sender": c.sender, "nonce_ns": c.nonce_ns, "id": c.cmd_id}).encode()


def decode_ground(p: bytes) -> GroundCommand:
    o = json.loads(p)
    return GroundCommand(GroundCommandKind(o["kind"]), str(o["sender"]), int(o["nonce_ns"]), str(o["id"]))


def encode_loop(h: LoopHealth) -> bytes:
    return _LOOP.pack(h.ticks, h.overruns, h.late_ticks, h.recent_overrun_fraction)


def decode_loop(p: bytes) -> LoopHealth:
    ticks, overruns, late, frac = _LOOP.unpack(p)
    return LoopHealth(int(ticks), int(overruns), int(late), float(frac))


@fast_init
@dataclass(frozen=True, slots=True)
class TickResult:
    """What one tick produced: the state (None = still settling), reason, inputs/output digests."""

    state: FlightState | None
    reason: str
    inputs_digest: bytes
    output_digest: bytes

    def state_name(self) -> str:
        return "SETTLING" if self.state is None else self.state.name

    def describe(self) -> str:
        return self.state_name() + (f" ({self.reason})" if self.reason else "")


def encode_result(r: TickResult) -> bytes:
    state = SETTLING if r.state is None else int(r.state)
    return _RESULT.pack(state, r.inputs_digest, r.output_digest) + r.reason.encode()


def decode_result(p: bytes) -> TickResult:
    state, din, dout = _RESULT.unpack_from(p, 0)
    return TickResult(
        None if state == SETTLING else FlightState(state), p[_RESULT.size :].decode(), bytes(din), bytes(dout)
    )


# --- the per-tick accumulator (shared by the writer and replay) ------------------------------------
@dataclass(slots=True)
class TickTracker:
    """Follows the core's hook calls within one tick and says what the tick produced."""

    inputs: ModeInputs | None = None
    output: ModeOutput | None = None
    open: bool = False
    digest: Callable[[object], bytes] = digest

    def start(self) -> None:
        self.inputs, self.output, self.open = None, None, True

    def result(self) -> TickResult:
        out = self.output
        return TickResult(
            None if out is None else out.state,
            "" if out is None else out.reason,
            self.digest(self.inputs) if self.inputs is not None else bytes(8),
            self.digest(out) if out is not None else bytes(8),
        )


# --- writer -----------------------------------------------------------------------------------------
@dataclass(slots=True)
class RawLogCounters:
    records: int = 0
    ticks: int = 0
    bad_items: int = 0
    unknown_kinds: int = 0


class RawLogWriter:
    """Implements ``spero_onboard.app.ports.InputRecorder``; never raises into the tick."""

    def __init__(
        self,
        run_dir: Path,
        header: dict[str, Any],
        *,
        max_file_bytes: int,
        flush_interval_ns: int,
        on_rotate: Callable[[], None] | None = None,
    ) -> None:
        self.header = dict(header)
        self.header["format"] = VERSION
        self.header["digest"] = DIGEST_MARSHAL
        self.counters = RawLogCounters()
        self.last_error = ""
        self.tick = TickTracker()
        self._tick_t_ns = 0
        self._timer = FlushTimer(flush_interval_ns)
        self.file = SegmentedFile(run_dir, STEM, SUFFIX, max_file_bytes, head=self._segment_head, on_rotate=on_rotate)

    def _segment_head(self, segment: int) -> bytes:
        head = dict(self.header)
        head["segment"] = segment
        return FILE_HEAD + encode_record(KIND_HEADER, 0, json.dumps(head, sort_keys=True).encode())

    def _write(self, kind: int, t_ns: int, payload: bytes) -> None:
        record = _REC.pack(kind, t_ns, len(payload)) + payload  # encode_record, inlined
        self.file.write(record + _CRC.pack(zlib.crc32(record)))
        self.counters.records += 1

    def record(self, kind: str, t_ns: int, item: object) -> None:
        try:
            fc = _FC_KINDS.get(kind)
            if fc is None:
                self._record(kind, t_ns, item)
                return
            # the most frequent records (~5 a tick), ``_write(fc, ...)`` inlined: the same bytes, one call
            payload = bytes(item.get_msgbuf())  # type: ignore[attr-defined]
            head = _REC.pack(fc, t_ns, len(payload)) + payload
            self.file.write(head + _CRC.pack(zlib.crc32(head)))
            self.counters.records += 1
        except Exception as exc:  # a bad item must never stop the tick: count it and say it once
            self.counters.bad_items += 1
            self.last_error = f"raw log: cannot record {kind!r} item {type(item).__name__}: {exc}"
            if self.counters.bad_items == 1:
                log.warning("%s", self.last_error)

    def _record(self, kind: str, t_ns: int, item: object) -> None:
        """Every kind but the FC frames (``record`` writes those itself)."""
        if kind == "tick":
            assert isinstance(item, LoopHealth)
            self.end_tick()
            self.tick.start()
            self._tick_t_ns = t_ns
            self.counters.ticks += 1
            self._write(KIND_TICK, t_ns, encode_loop(item))
            if self._timer.due(t_ns):
                self.flush()
        elif kind == "mocap_datagram":
            assert isinstance(item, bytes)
            self._write(KIND_MOCAP_DATAGRAM, t_ns, encode_mocap_datagram(item))
        elif kind == "inputs":
            assert isinstance(item, ModeInputs)
            self.tick.inputs = item
        elif kind == "output":
            assert isinstance(item, ModeOutput)
            self.tick.output = item
        elif kind == "mocap":
            assert isinstance(item, MocapSample)
            self._write(KIND_MOCAP, t_ns, encode_mocap(item))
        elif kind == "ground":
            assert isinstance(item, GroundCommand)
            self._write(KIND_GROUND, t_ns, encode_ground(item))
        elif kind == "event":
            assert isinstance(item, Event)
            self._write(KIND_EVENT, t_ns, json.dumps({"severity": item.severity, "text": item.text}).encode())
        elif kind == "dry_run_actuators":
            pass  # an output, not an input (the events log keeps it; replay computes it again)
        else:
            self.counters.unknown_kinds += 1

    def end_tick(self) -> None:
        """Write the open tick's RESULT (called at the next tick and at close)."""
        if self.tick.open:
            self._write(KIND_RESULT, self._tick_t_ns, encode_result(self.tick.result()))
            self.tick.open = False

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.end_tick()
        self.file.close()

    @property
    def path(self) -> Path:
        return self.file.path


# --- reader -------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RawRecord:
    kind: int
    t_ns: int
    payload: bytes
    offset: int  # byte offset in its segment file


class RawLogError(ValueError):
    """A raw log that cannot be read: names the file, byte offset and problem."""


@dataclass(slots=True)
class SegmentScan:
    header: dict[str, Any]
    records: list[RawRecord] = field(default_factory=list)
    truncated: str = ""  # non-empty: the file ends inside a record (the writer was killed mid-write)
    truncated_at: int = -1  # that record's byte offset (-1: the file ends at a record boundary)


#: how far past a record whose length runs beyond the file's end the reader looks for a whole record
#: (the largest record is the header: the config and both parameter files' text, well under this)
RESYNC_WINDOW = 2 << 20


def _whole_record_at(data: bytes, p: int) -> bool:
    """A complete record with a valid CRC starts at ``p`` (its length field checked against the file first)."""
    if p + _REC.size + _CRC.size > len(data):
        return False
    n = int.from_bytes(data[p + 9 : p + 13], "little")
    end = p + _REC.size + n + _CRC.size
    if n > MAX_PAYLOAD or end > len(data):
        return False
    return zlib.crc32(data[p : end - _CRC.size]) == int.from_bytes(data[end - _CRC.size : end], "little")


def _cut_or_corrupt(data: bytes, off: int, n: int) -> str:
    """The record at ``off`` claims ``n`` payload bytes, more than the file holds: a writer killed mid-record
    leaves only a prefix of its last record, so it is corruption (a damaged length field, the reason named)
    if the record is whole with another length, or if any whole record follows it; "" for a real cut tail."""
    rest = len(data) - off - _REC.size - _CRC.size
    if rest >= 0:  # whole up to the file's end with the length it would need?
        head = bytearray(data[off : off + _REC.size])
        head[9:13] = rest.to_bytes(4, "little")
        body = bytes(head) + data[off + _REC.size : len(data) - _CRC.size]
        if zlib.crc32(body) == int.from_bytes(data[-_CRC.size :], "little"):
            return f"its length field says {n} bytes but the record is whole with {rest}: the length is corrupt"
    for p in range(off + 1, min(len(data) - _REC.size - _CRC.size, off + RESYNC_WINDOW) + 1):
        if _whole_record_at(data, p):
            return f"its length field ({n} bytes) runs past a whole record at byte {p}: the length is corrupt"
    return ""


def scan_segment(data: bytes, name: str = "<segment>") -> SegmentScan:
    """Every record of one segment's bytes (pure). Any damaged byte raises RawLogError naming the byte offset
    of the record it is in; only a file that ends inside its last record, with nothing whole after it, is a
    cut-off tail (``truncated``): the records before it are all read."""
    if not data.startswith(MAGIC):
        raise RawLogError(f"{name}: not a spero raw input log (magic {data[:4]!r})")
    if len(data) < len(FILE_HEAD) or data[len(MAGIC)] != VERSION:
        got = data[len(MAGIC)] if len(data) > len(MAGIC) else None
        raise RawLogError(f"{name}: raw log format version {got}, this reader reads {VERSION}")
    if not data.startswith(FILE_HEAD):
        at = len(FILE_HEAD) - 1
        raise RawLogError(f"{name}: byte {at} of the file head is {data[at]:#04x}, not a newline: corrupt")
    off = len(FILE_HEAD)
    records: list[RawRecord] = []
    truncated = ""
    truncated_at = -1
    while off < len(data):
        if off + _REC.size > len(data):
            truncated = f"{name}: ends inside a record header at byte {off}"
            truncated_at = off
            if any(_whole_record_at(data, p) for p in range(off + 1, len(data))):
                raise RawLogError(f"{name}: record at byte {off}: damaged (a whole record follows it)")
            break
        kind, t_ns, n = _REC.unpack_from(data, off)
        if n > MAX_PAYLOAD:
            raise RawLogError(f"{name}: record at byte {off} claims {n} payload bytes (corrupt)")
        end = off + _REC.size + n + _CRC.size
        if end > len(data):
            why = _cut_or_corrupt(data, off, n)
            if why:
                raise RawLogError(f"{name}: record at byte {off} (kind {kind}): {why}")
            truncated = f"{name}: ends inside the record at byte {off} ({len(data) - off} of {end - off} bytes)"
            truncated_at = off
            break
        body = data[off : off + _REC.size + n]
        (crc,) = _CRC.unpack_from(data, off + _REC.size + n)
        if zlib.crc32(body) != crc:
            raise RawLogError(f"{name}: record at byte {off} (kind {kind}, t_ns {t_ns}) fails its CRC: corrupt")
        records.append(RawRecord(int(kind), int(t_ns), bytes(body[_REC.size :]), off))
        off = end
    if not records or records[0].kind != KIND_HEADER:
        raise RawLogError(f"{name}: no header record")
    try:
        header = json.loads(records[0].payload)
    except ValueError as exc:  # a CRC-valid header that is not JSON (UnicodeDecodeError is a ValueError)
        raise RawLogError(f"{name}: header record at byte {records[0].offset} is not JSON: {exc}") from exc
    if not isinstance(header, dict):
        raise RawLogError(f"{name}: header record at byte {records[0].offset} is not a JSON object")
    return SegmentScan(header, records[1:], truncated, truncated_at)


def read_segment(path: Path) -> SegmentScan:
    """Every record of one segment file (``scan_segment``). A corrupt record raises RawLogError naming the file
    and the byte offset; a cut-off last record is noted."""
    return scan_segment(path.read_bytes(), str(path))


def segments(run_dir: Path) -> list[Path]:
    return sorted(run_dir.glob(f"{STEM}-*{SUFFIX}"), key=lambda p: p.name)


def iter_records(run_dir: Path) -> Iterator[tuple[dict[str, Any], RawRecord]]:
    for seg in segments(run_dir):
        scan = read_segment(seg)
        for rec in scan.records:
            yield scan.header, rec
