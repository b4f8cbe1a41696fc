"""Vicon Tracker UDP object stream: a pure decoder and the non-blocking UDP edge.

Datagram layout (little-endian): uint32 frame number, uint8 items in block, then per item: uint8 item id
(0 = object), uint16 item data size (72), then the item data: 24-byte NUL-padded name, 3 float64 position
(mm), 3 float64 rotation (rad, Euler angles, intrinsic X-Y-Z by default); the datagram is padded to the
block size. The decoder walks the items by count and size (never by datagram length), skips item types it
does not know by their size, and rejects a truncated item with a named error. Only the tracked bodies are
decoded past their names: a name is compared as bytes with the configured ones, so an untracked object costs
a ``find`` and a dict lookup (bench "cost per extra body"). ``ViconDecoder`` takes the usual datagram (every
item a 72-byte object, XYZ Euler angles) through ``decode_objects_fast``: one unpack per tracked object, no
intermediate objects, the same samples bit for bit (tests/unit/test_vicon_fast.py). ``ViconSource`` is the
UDP edge (mocap/udp.py: bounded reads, the configured sender only, the kernel's drops counted).
"""

from __future__ import annotations

import math
import socket
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from types import TracebackType

from spero_onboard.errors import ProtocolError
from spero_onboard.frames.rotations import euler_to_quat, euler_xyz_to_quat
from spero_onboard.mocap.config import MocapConfig, host_port
from spero_onboard.mocap.source import poll_decoded, tracked_bodies
from spero_onboard.mocap.types import MocapSample
from spero_onboard.mocap.udp import UdpIn, bound_socket

_HEADER = struct.Struct("<IB")
_ITEM_HEADER = struct.Struct("<BH")
_OBJECT = struct.Struct("<24s6d")
_SIX = struct.Struct("<6d")
OBJECT_ITEM_ID = 0
OBJECT_DATA_SIZE = _OBJECT.size  # 72
_NAN4 = (math.nan, math.nan, math.nan, math.nan)
_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_FastObject = tuple[str, float, float, float, float, float, float]  # name, x y z (mm), a b c (rad)


class ViconDecodeError(ProtocolError):
    """A Vicon datagram that does not follow the object-stream layout."""


@dataclass(frozen=True, slots=True)
class ViconObject:
    name: str
    pos_mm: tuple[float, float, float]
    rot_rad: tuple[float, float, float]

    @property
    def occluded(self) -> bool:
        """Tracker sends all six values as zero for an object it cannot see."""
        return self.pos_mm == (0.0, 0.0, 0.0) and self.rot_rad == (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ViconDatagram:
    frame_number: int
    objects: tuple[ViconObject, ...]
    skipped_items: int = 0  # items of a type other than 0, skipped by their size
    untracked: int = 0  # objects not in ``wanted``, skipped by their names


def decode_datagram(data: bytes, wanted: Mapping[bytes, str] | None = None) -> ViconDatagram:
    """Decode one datagram. Raises ViconDecodeError naming what is wrong.

    ``wanted`` (name bytes -> name): only those objects are decoded past their names, the others are
    counted in ``untracked`` (their names are compared as bytes and never decoded)."""
    if len(data) < _HEADER.size:
        raise ViconDecodeError(f"datagram of {len(data)} bytes is shorter than the 5-byte header")
    frame_number, count = _HEADER.unpack_from(data, 0)
    off = _HEADER.size
    objects: list[ViconObject] = []
    skipped = untracked = 0
    for i in range(count):
        if off + _ITEM_HEADER.size > len(data):
            raise ViconDecodeError(
                f"frame {frame_number}: item {i + 1} of {count} truncated: its header needs bytes "
                f"{off}..{off + _ITEM_HEADER.size}, the datagram has {len(data)}"
            )
        item_id, size = _ITEM_HEADER.unpack_from(data, off)
        off += _ITEM_HEADER.size
        if off + size > len(data):
            raise ViconDecodeError(
                f"frame {frame_number}: item {i + 1} of {count} truncated: {size} data bytes declared at "
                f"offset {off}, the datagram has {len(data)}"
            )
        if item_id != OBJECT_ITEM_ID:
            skipped += 1
            off += size
            continue
        if size < OBJECT_DATA_SIZE:
            raise ViconDecodeError(
                f"frame {frame_number}: item {i + 1} of {count} truncated: object data size {size} < {OBJECT_DATA_SIZE}"
            )
        nul = data.find(b"\0", off, off + 24)
        name_bytes = data[off : nul if nul >= 0 else off + 24]
        if wanted is not None:
            known = wanted.get(name_bytes)
            if known is None:
                untracked += 1
                off += size
                continue
            name = known
        else:
            try:
                name = name_bytes.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise ViconDecodeError(f"frame {frame_number}: item {i + 1} name {name_bytes!r} is not UTF-8") from exc
        px, py, pz, ra, rb, rc = _SIX.unpack_from(data, off + 24)
        off += size
        objects.append(ViconObject(name, (px, py, pz), (ra, rb, rc)))
    return ViconDatagram(frame_number, tuple(objects), skipped, untracked)


def object_to_sample(
    obj: ViconObject, frame_number: int, capture_ns: int, euler: str = "XYZ", source: str = "vicon"
) -> MocapSample:
    """A decoded object as a MocapSample in the room frame (metres, body-to-room quaternion)."""
    pos_m = (obj.pos_mm[0] * 1e-3, obj.pos_mm[1] * 1e-3, obj.pos_mm[2] * 1e-3)
    occluded = obj.occluded
    if occluded or not all(math.isfinite(a) for a in obj.rot_rad):
        q = (math.nan, math.nan, math.nan, math.nan) if not occluded else (1.0, 0.0, 0.0, 0.0)
    else:
        q = euler_to_quat(obj.rot_rad, euler)
    return MocapSample(source, obj.name, frame_number, capture_ns, pos_m, q, None, occluded)


def decode_objects_fast(
    data: bytes, wanted: Mapping[bytes, str] | None = None, spans: list[int] | None = None
) -> tuple[int, list[_FastObject], int] | None:
    """The usual datagram (every item an object of exactly 72 bytes) as (frame number, [(name, x, y, z mm,
    a, b, c rad)], untracked), one unpack per decoded object and no per-item objects; None for anything else
    (the caller then uses ``decode_datagram``, which names the problem or skips other items). With ``wanted``
    only those names are unpacked (compared as bytes); without it every name must be UTF-8. ``spans`` gets
    the offset of each decoded item."""
    n = len(data)
    if n < 5:
        return None
    frame_number, count = _HEADER.unpack_from(data, 0)
    if 5 + count * 75 > n:
        return None
    out: list[_FastObject] = []
    untracked = 0
    off = 5
    find, unpack_six = data.find, _SIX.unpack_from
    for _ in range(count):
        if data[off] != OBJECT_ITEM_ID or data[off + 1] != OBJECT_DATA_SIZE or data[off + 2] != 0:
            return None
        start = off + 3
        nul = find(b"\0", start, start + 24)
        raw = data[start : nul if nul >= 0 else start + 24]
        if wanted is not None:
            name = wanted.get(raw)
            if name is None:
                untracked += 1
                off += 75
                continue
        else:
            try:
                name = raw.decode("utf-8")
            except UnicodeDecodeError:
                return None
        out.append((name, *unpack_six(data, start + 24)))
        if spans is not None:
            spans.append(off)
        off += 75
    return frame_number, out, untracked


def _sample_xyz(obj: _FastObject, frame_number: int, capture_ns: int) -> MocapSample:
    """``object_to_sample`` for the intrinsic XYZ convention without the intermediate objects (same values)."""
    name, px, py, pz, ra, rb, rc = obj
    occluded = px == 0.0 and py == 0.0 and pz == 0.0 and ra == 0.0 and rb == 0.0 and rc == 0.0
    if occluded:
        q = _IDENTITY
    elif not (math.isfinite(ra) and math.isfinite(rb) and math.isfinite(rc)):
        q = _NAN4
    else:
        q = euler_xyz_to_quat(ra, rb, rc)
    return MocapSample("vicon", name, frame_number, capture_ns, (px * 1e-3, py * 1e-3, pz * 1e-3), q, None, occluded)


class FrameAssembler:
    """Merges the datagrams of one frame number: each (frame, body) is emitted once, duplicates are counted."""

    def __init__(self) -> None:
        self._frame: int | None = None
        self._seen: set[str] = set()
        self.duplicates = 0

    def accept(self, frame_number: int, name: str) -> bool:
        if frame_number != self._frame:
            self._frame = frame_number
            self._seen = set()
        if name in self._seen:
            self.duplicates += 1
            return False
        self._seen.add(name)
        return True


class ViconDecoder:
    """Datagrams -> samples of the tracked bodies (``tracked_bodies``; ``bodies`` overrides, None = every
    object), stamped ``arrival_ns - mocap.latency_s``. Raises only ViconDecodeError. Pure; the daemon core
    owns it (``DaemonCore.on_mocap``), so replay decodes the recorded datagrams exactly as the flight did."""

    name = "vicon"

    def __init__(self, cfg: MocapConfig, bodies: Iterable[str] | None = ()) -> None:
        self._cfg = cfg
        names = tracked_bodies(cfg) if bodies == () else bodies
        self._wanted: dict[bytes, str] | None = None if names is None else {n.encode(): n for n in names}
        self._latency_ns = round(cfg.latency_s * 1e9)
        self._assembler = FrameAssembler()
        self._xyz = cfg.euler == "XYZ"  # the default convention has a fast path (same samples)
        self._counters: dict[str, int] = dict.fromkeys(
            ("decoded", "samples", "decode_error", "duplicate", "untracked", "other_items"), 0
        )
        self._compact: bytes | None = None

    def decode(self, data: bytes, arrival_ns: int) -> list[MocapSample]:
        counters = self._counters
        counters["decoded"] += 1
        capture_ns = arrival_ns - self._latency_ns
        out: list[MocapSample] = []
        accept = self._assembler.accept
        spans: list[int] = []
        self._compact = None
        fast = decode_objects_fast(data, self._wanted, spans) if self._xyz else None
        if fast is not None:
            frame_number, objects, untracked = fast
            counters["untracked"] += untracked
            if untracked:  # what the raw log keeps: the header and the tracked items (they decode the same)
                self._compact = _HEADER.pack(frame_number, len(spans)) + b"".join(data[o : o + 75] for o in spans)
            for item in objects:
                if accept(frame_number, item[0]):
                    out.append(_sample_xyz(item, frame_number, capture_ns))
                else:
                    counters["duplicate"] += 1
        else:
            try:
                dg = decode_datagram(data, self._wanted)
            except ViconDecodeError:
                counters["decode_error"] += 1
                raise
            counters["untracked"] += dg.untracked
            counters["other_items"] += dg.skipped_items
            for obj in dg.objects:
                if accept(dg.frame_number, obj.name):
                    out.append(object_to_sample(obj, dg.frame_number, capture_ns, self._cfg.euler))
                else:
                    counters["duplicate"] += 1
        counters["samples"] += len(out)
        return out

    def recorded(self, data: bytes) -> bytes:
        """The bytes the raw log keeps for ``data``, just decoded: the datagram itself, or, when untracked objects
        were skipped on the fast path, its header and tracked items only (the same samples when decoded again:
        replay is exact, an untracked body costs no log bytes)."""
        compact = self._compact
        return data if compact is None else compact

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)


class ViconSource:
    """The UDP edge of the Tracker object stream (bind ``mocap.listen``; only ``mocap.source_host`` when set)."""

    name = "vicon"

    def __init__(
        self, cfg: MocapConfig, sock: socket.socket | None = None, decoder: ViconDecoder | None = None
    ) -> None:
        self._cfg = cfg
        if sock is None:
            sock = bound_socket(*host_port(cfg.listen))
        self._counters: dict[str, int] = {}
        self._udp = UdpIn(sock, cfg.source_host, self._counters, "vicon")
        self._sock = sock
        self.decoder = decoder if decoder is not None else ViconDecoder(cfg)
        self._poll_errors: dict[str, int] = {}

    @property
    def address(self) -> tuple[str, int]:
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int | None:
        return self._sock.fileno()

    def filenos(self) -> list[int]:
        return [self._sock.fileno()]

    def set_waker(self, waker: Callable[[], None] | None) -> None:
        return None  # a socket: the daemon's loop watches ``filenos``

    def read(self, max_n: int) -> list[tuple[bytes, str]]:
        return [(data, f"{addr[0]}:{addr[1]}") for data, addr in self._udp.read(max_n)]

    def service(self, now_ns: int) -> None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        """Read everything waiting and decode it at ``now_ns`` (``mocap probe``, tests)."""
        return poll_decoded(self, self.decoder, now_ns, self._poll_errors)

    def counters(self) -> Mapping[str, int]:
        return {**self._counters, **self.decoder.counters()}

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> ViconSource:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    async def __aenter__(self) -> ViconSource:
        return self

    async def __aexit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
