"""Vicon Tracker UDP object stream: a pure decoder and the non-blocking UDP edge.

Datagram layout (little-endian): uint32 frame number, uint8 items in block, then per item: uint8 item id
(0 = object), uint16 item data size (72), then the item data: 24-byte NUL-padded name, 3 float64 position
(mm), 3 float64 rotation (rad, Euler angles, intrinsic X-Y-Z by default); the datagram is padded to the
block size. The decoder walks the items by count and size (never by datagram length), skips item types it
does not know by their size, and rejects a truncated item with a named error. ``ViconSource`` takes the
usual datagram (every item a 72-byte object, XYZ Euler angles) through ``decode_objects_fast``: one unpack
per item, no intermediate objects, the same samples bit for bit (tests/unit/test_vicon_fast.py).
"""

from __future__ import annotations

import logging
import math
import select
import socket
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from types import TracebackType

from spero_onboard.errors import ProtocolError
from spero_onboard.frames.rotations import euler_to_quat, euler_xyz_to_quat
from spero_onboard.mocap.config import MocapConfig, host_port
from spero_onboard.mocap.types import MocapSample

log = logging.getLogger(__name__)

_HEADER = struct.Struct("<IB")
_ITEM_HEADER = struct.Struct("<BH")
_OBJECT = struct.Struct("<24s6d")
OBJECT_ITEM_ID = 0
OBJECT_DATA_SIZE = _OBJECT.size  # 72
_ITEM = struct.Struct("<BH24s6d")  # item header + object data: the fast path's one unpack per item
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


def decode_datagram(data: bytes) -> ViconDatagram:
    """Decode one datagram. Raises ViconDecodeError naming what is wrong."""
    if len(data) < _HEADER.size:
        raise ViconDecodeError(f"datagram of {len(data)} bytes is shorter than the 5-byte header")
    frame_number, count = _HEADER.unpack_from(data, 0)
    off = _HEADER.size
    objects: list[ViconObject] = []
    skipped = 0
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
        raw_name, px, py, pz, ra, rb, rc = _OBJECT.unpack_from(data, off)
        off += size
        name_bytes = raw_name.split(b"\0", 1)[0]
        try:
            name = name_bytes.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ViconDecodeError(f"frame {frame_number}: item {i + 1} name {name_bytes!r} is not UTF-8") from exc
        objects.append(ViconObject(name, (px, py, pz), (ra, rb, rc)))
    return ViconDatagram(frame_number, tuple(objects), skipped)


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


def decode_objects_fast(data: bytes) -> tuple[int, list[_FastObject]] | None:
    """The usual datagram (every item an object of exactly 72 bytes, names UTF-8) as (frame number,
    [(name, x, y, z mm, a, b, c rad)]), one unpack per item and no per-item objects; None for anything
    else (the caller then uses ``decode_datagram``, which names the problem or skips other items)."""
    n = len(data)
    if n < 5:
        return None
    frame_number, count = _HEADER.unpack_from(data, 0)
    if 5 + count * 75 > n:
        return None
    out: list[_FastObject] = []
    off = 5
    for _ in range(count):
        item_id, size, raw_name, px, py, pz, ra, rb, rc = _ITEM.unpack_from(data, off)
        if item_id != OBJECT_ITEM_ID or size != OBJECT_DATA_SIZE:
            return None
        try:
            name = raw_name.split(b"\0", 1)[0].decode("utf-8")
        except UnicodeDecodeError:
            return None
        out.append((name, px, py, pz, ra, rb, rc))
        off += 75
    return frame_number, out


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


class ViconSource:
    """Non-blocking UDP receiver of the Tracker object stream (bind ``cfg.listen``)."""

    name = "vicon"

    def __init__(self, cfg: MocapConfig, sock: socket.socket | None = None) -> None:
        self._cfg = cfg
        if sock is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind(host_port(cfg.listen))
        sock.setblocking(False)
        self._sock = sock
        self._latency_ns = round(cfg.latency_s * 1e9)
        self._assembler = FrameAssembler()
        self._counters: dict[str, int] = {"datagrams": 0, "samples": 0, "decode_error": 0, "duplicate": 0}
        self._bufsize = max(65535, cfg.block_size)
        self._xyz = cfg.euler == "XYZ"  # the default convention has a fast path (same samples)
        # after the first datagram of a poll, poll(0) before each further recvfrom: the drain then ends
        # without raising BlockingIOError (any event, an error included, still goes to recvfrom)
        self._poller: select.poll | None = None
        if hasattr(select, "poll"):
            self._poller = select.poll()
            self._poller.register(sock.fileno(), select.POLLIN)

    @property
    def address(self) -> tuple[str, int]:
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int | None:
        return self._sock.fileno()

    def poll(self, now_ns: int) -> list[MocapSample]:
        out: list[MocapSample] = []
        capture_ns = now_ns - self._latency_ns
        first = True
        while True:
            if not first and self._poller is not None and not self._poller.poll(0):
                break  # nothing queued and no socket error: recvfrom would raise BlockingIOError
            first = False
            try:
                data, addr = self._sock.recvfrom(self._bufsize)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP errors surfacing on a UDP socket
                log.warning("vicon: receive error on %s: %s", self._cfg.listen, exc)
                break
            self._counters["datagrams"] += 1
            fast = decode_objects_fast(data) if self._xyz else None
            if fast is not None:
                frame_number, objects = fast
                for item in objects:
                    if not self._assembler.accept(frame_number, item[0]):
                        self._counters["duplicate"] += 1
                        continue
                    out.append(_sample_xyz(item, frame_number, capture_ns))
                continue
            try:
                dg = decode_datagram(data)
            except ViconDecodeError as exc:
                self._counters["decode_error"] += 1
                if self._counters["decode_error"] <= 10 or self._counters["decode_error"] % 1000 == 0:
                    log.warning(
                        "vicon: bad datagram from %s:%s (%d so far): %s", *addr[:2], self._counters["decode_error"], exc
                    )
                continue
            for obj in dg.objects:
                if not self._assembler.accept(dg.frame_number, obj.name):
                    self._counters["duplicate"] += 1
                    continue
                out.append(object_to_sample(obj, dg.frame_number, capture_ns, self._cfg.euler))
        self._counters["samples"] += len(out)
        return out

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)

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
