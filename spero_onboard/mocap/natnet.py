"""OptiTrack NatNet 3.x / 4.x: a pure decoder of the messages the relay needs (server info, model
definitions, frames of data) and encoders of the client's requests.

Every message is ``uint16 message id, uint16 payload size, payload``. Frames carry rigid bodies by id;
the model definitions map ids to names. NatNet 4.1 and later put an int32 byte size after the count of
every frame section and after the type of every model definition; the decoder checks it. Positions are
the wire values (metres, in Motive's streaming frame, Y-up by default), quaternions in NatNet order
(qx, qy, qz, qw): the frame transform is the source's job, not the parser's.
"""

from __future__ import annotations

import struct
from collections.abc import Container
from dataclasses import dataclass
from typing import Any

from spero_onboard.errors import ProtocolError

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

Version = tuple[int, int]


class NatNetDecodeError(ProtocolError):
    """Bytes that do not follow the NatNet layout (the message says where)."""


class _Reader:
    __slots__ = ("data", "off", "what")

    def __init__(self, data: bytes, what: str, off: int = 0) -> None:
        self.data = data
        self.off = off
        self.what = what

    def _take(self, fmt: struct.Struct, label: str) -> tuple[Any, ...]:
        end = self.off + fmt.size
        if end > len(self.data):
            raise NatNetDecodeError(
                f"{self.what}: truncated at {label}: needs bytes {self.off}..{end}, has {len(self.data)}"
            )
        vals = fmt.unpack_from(self.data, self.off)
        self.off = end
        return vals

    def i32(self, label: str) -> int:
        return int(self._take(_I32, label)[0])

    def count(self, label: str, limit: int = 100_000) -> int:
        n = self.i32(label)
        if not (0 <= n <= limit):
            raise NatNetDecodeError(f"{self.what}: {label} {n} is not a count in 0..{limit}")
        return n

    def u32(self, label: str) -> int:
        return int(self._take(_U32, label)[0])

    def u64(self, label: str) -> int:
        return int(self._take(_U64, label)[0])

    def i16(self, label: str) -> int:
        return int(self._take(_I16, label)[0])

    def f32(self, label: str) -> float:
        return float(self._take(_F32, label)[0])

    def f64(self, label: str) -> float:
        return float(self._take(_F64, label)[0])

    def vec3(self, label: str) -> tuple[float, float, float]:
        x, y, z = self._take(_V3, label)
        return (float(x), float(y), float(z))

    def quat(self, label: str) -> tuple[float, float, float, float]:
        x, y, z, w = self._take(_Q, label)
        return (float(x), float(y), float(z), float(w))

    def cstr(self, label: str) -> str:
        end = self.data.find(b"\0", self.off)
        if end < 0:
            raise NatNetDecodeError(f"{self.what}: {label} has no terminating NUL")
        raw = self.data[self.off : end]
        self.off = end + 1
        return raw.decode("utf-8", errors="replace")

    def skip(self, n: int, label: str) -> None:
        if n < 0 or self.off + n > len(self.data):
            raise NatNetDecodeError(f"{self.what}: {label} of {n} bytes runs past the end ({len(self.data)})")
        self.off += n


_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_I16 = struct.Struct("<h")
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_V3 = struct.Struct("<3f")
_Q = struct.Struct("<4f")
_HDR = struct.Struct("<HH")


def sized(version: Version) -> bool:
    """NatNet 4.1+ carries a byte size after each section count / model-definition type."""
    return version >= (4, 1)


# --- messages -----------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ServerInfo:
    app_name: str
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency_hz: int = 0
    data_port: int = 0
    multicast: bool = False
    multicast_address: str = ""

    @property
    def version(self) -> Version:
        return (self.natnet_version[0], self.natnet_version[1])


@dataclass(frozen=True, slots=True)
class RigidBodyDesc:
    name: str
    id: int
    parent_id: int
    offset_m: tuple[float, float, float]
    marker_count: int


@dataclass(frozen=True, slots=True)
class ModelDefs:
    rigid_bodies: tuple[RigidBodyDesc, ...]
    marker_sets: tuple[tuple[str, tuple[str, ...]], ...]
    other_count: int = 0  # skeletons, force plates, devices, cameras, assets (skipped)

    def names_by_id(self) -> dict[int, str]:
        return {rb.id: rb.name for rb in self.rigid_bodies}


@dataclass(frozen=True, slots=True)
class RigidBody:
    id: int
    pos_m: tuple[float, float, float]
    q_xyzw: tuple[float, float, float, float]  # NatNet order
    mean_error_m: float
    tracking_valid: bool


@dataclass(frozen=True, slots=True)
class LabeledMarker:
    model_id: int
    marker_id: int
    pos_m: tuple[float, float, float]
    size_m: float
    occluded: bool
    residual_m: float


@dataclass(frozen=True, slots=True)
class FrameOfData:
    frame_number: int
    marker_set_count: int
    legacy_marker_count: int
    rigid_bodies: tuple[RigidBody, ...]
    skeleton_count: int
    labeled_markers: tuple[LabeledMarker, ...]
    force_plate_count: int
    device_count: int
    timecode: int
    timecode_sub: int
    timestamp_s: float
    stamp_camera_mid_exposure: int
    stamp_data_received: int
    stamp_transmit: int
    tracked_models_changed: bool
    skipped_ids: tuple[int, ...] = ()  # rigid bodies not decoded (``decode_frame``'s ``rigid_body_ids``)


def split_message(data: bytes) -> tuple[int, bytes]:
    """(message id, payload) of one datagram; raises on a payload shorter than its declared size."""
    if len(data) < _HDR.size:
        raise NatNetDecodeError(f"datagram of {len(data)} bytes is shorter than the 4-byte header")
    msg_id, size = _HDR.unpack_from(data, 0)
    if _HDR.size + size > len(data):
        raise NatNetDecodeError(f"message {msg_id}: declares {size} payload bytes, datagram has {len(data) - 4}")
    return msg_id, data[_HDR.size : _HDR.size + size]


def decode_server_info(payload: bytes) -> ServerInfo:
    r = _Reader(payload, "server info")
    if len(payload) < 264:
        raise NatNetDecodeError(f"server info: {len(payload)} bytes, needs at least 264")
    name = payload[:256].split(b"\0", 1)[0].decode("utf-8", errors="replace")
    r.off = 256
    a, nv = payload[256:260], payload[260:264]
    app = (a[0], a[1], a[2], a[3])
    nn = (nv[0], nv[1], nv[2], nv[3])
    r.off = 264
    freq, port, mc, mc_addr = 0, 0, False, ""
    if len(payload) >= 264 + 15:
        freq = r.u64("clock frequency")
        port = int(r._take(struct.Struct("<H"), "data port")[0])
        mc = payload[r.off] != 0
        r.off += 1
        mc_addr = ".".join(str(b) for b in payload[r.off : r.off + 4])
    return ServerInfo(name, app, nn, freq, port, mc, mc_addr)


def decode_model_defs(payload: bytes, version: Version) -> ModelDefs:
    r = _Reader(payload, "model definitions")
    n = r.count("dataset count")
    rbs: list[RigidBodyDesc] = []
    msets: list[tuple[str, tuple[str, ...]]] = []
    other = 0
    for i in range(n):
        kind = r.i32(f"dataset {i} type")
        size = r.count(f"dataset {i} size", 1 << 24) if sized(version) else -1
        start = r.off
        if kind == 0:
            name = r.cstr("marker set name")
            k = r.count("marker set marker count")
            msets.append((name, tuple(r.cstr("marker name") for _ in range(k))))
        elif kind == 1:
            rbs.append(_rigid_body_desc(r, version))
        elif size >= 0:
            other += 1
            r.skip(size, f"dataset {i} (type {kind})")
        else:
            raise NatNetDecodeError(
                f"model definitions: dataset {i} type {kind} cannot be skipped in NatNet {version[0]}.{version[1]} "
                "(no size field before 4.1); only marker sets and rigid bodies are decoded"
            )
        if size >= 0 and r.off - start != size:
            raise NatNetDecodeError(f"model definitions: dataset {i} used {r.off - start} bytes, declared {size}")
    return ModelDefs(tuple(rbs), tuple(msets), other)


def _rigid_body_desc(r: _Reader, version: Version) -> RigidBodyDesc:
    name = r.cstr("rigid body name")
    rb_id = r.i32("rigid body id")
    parent = r.i32("rigid body parent id")
    offset = r.vec3("rigid body offset")
    markers = 0
    if version >= (3, 0):
        markers = r.count("rigid body marker count", 10_000)
        r.skip(12 * markers, "rigid body marker positions")
        r.skip(4 * markers, "rigid body marker labels")
        if version >= (4, 0):
            for _ in range(markers):
                r.cstr("rigid body marker name")
    return RigidBodyDesc(name, rb_id, parent, offset, markers)


def decode_frame(
    payload: bytes, version: Version, rigid_body_ids: Container[int] | None = None, labeled_markers: bool = True
) -> FrameOfData:
    """One frame of data. ``rigid_body_ids``: only those rigid bodies are decoded past their ids (the others are
    skipped by their fixed size and listed in ``skipped_ids``; skeletons' bodies are then skipped too);
    ``labeled_markers=False`` skips the labeled markers by size. The walk and its checks are the same."""
    if version < (3, 0):
        raise NatNetDecodeError(f"frame: NatNet {version[0]}.{version[1]} is not supported (3.x and 4.x are)")
    r = _Reader(payload, "frame")
    frame_number = r.i32("frame number")
    has_size = sized(version)

    def section(label: str) -> tuple[int, int]:
        n = r.count(f"{label} count")
        size = r.count(f"{label} size", 1 << 24) if has_size else -1
        return n, size

    def check(label: str, start: int, size: int) -> None:
        if size >= 0 and r.off - start != size:
            raise NatNetDecodeError(f"frame {frame_number}: {label} used {r.off - start} bytes, declared {size}")

    n_sets, size = section("marker set")
    start = r.off
    for _ in range(n_sets):
        r.cstr("marker set name")
        r.skip(12 * r.count("marker set marker count"), "marker set markers")
    check("marker sets", start, size)

    n_legacy, size = section("legacy marker")
    start = r.off
    r.skip(12 * n_legacy, "legacy markers")
    check("legacy markers", start, size)

    n_rb, size = section("rigid body")
    start = r.off
    skipped: list[int] = []
    if rigid_body_ids is None:
        rbs = tuple(_rigid_body(r) for _ in range(n_rb))
    else:
        wanted = []
        for _ in range(n_rb):
            rb_id = r.i32("rigid body id")
            if rb_id in rigid_body_ids:
                wanted.append(_rigid_body(r, rb_id))
            else:
                r.skip(_RIGID_BODY_REST, "rigid body")
                skipped.append(rb_id)
        rbs = tuple(wanted)
    check("rigid bodies", start, size)

    n_sk, size = section("skeleton")
    start = r.off
    for _ in range(n_sk):
        r.i32("skeleton id")
        for _ in range(r.count("skeleton rigid body count")):
            if rigid_body_ids is None:
                _rigid_body(r)
            else:
                r.skip(4 + _RIGID_BODY_REST, "skeleton rigid body")
    check("skeletons", start, size)

    if has_size:
        _, size = section("asset")
        r.skip(size, "assets")

    n_lm, size = section("labeled marker")
    start = r.off
    lms = []
    if not labeled_markers:
        r.skip(_LABELED_MARKER_SIZE * n_lm, "labeled markers")
    for _ in range(n_lm if labeled_markers else 0):
        raw_id = r.i32("labeled marker id")
        pos = r.vec3("labeled marker position")
        msize = r.f32("labeled marker size")
        param = r.i16("labeled marker params")
        residual = r.f32("labeled marker residual")
        lms.append(LabeledMarker((raw_id >> 16) & 0xFFFF, raw_id & 0xFFFF, pos, msize, bool(param & 0x01), residual))
    check("labeled markers", start, size)

    counts = []
    for label in ("force plate", "device"):
        n, size = section(label)
        start = r.off
        for _ in range(n):
            r.i32(f"{label} id")
            for _ in range(r.count(f"{label} channel count", 10_000)):
                r.skip(4 * r.count(f"{label} channel frame count"), f"{label} channel data")
        check(f"{label}s", start, size)
        counts.append(n)

    timecode = r.u32("timecode")
    timecode_sub = r.u32("timecode sub")
    timestamp = r.f64("timestamp")
    mid = r.u64("camera mid-exposure stamp")
    received = r.u64("data received stamp")
    transmit = r.u64("transmit stamp")
    if version >= (4, 0):
        r.u32("precision timestamp seconds")
        r.u32("precision timestamp fraction")
    params = r.i16("frame params")
    return FrameOfData(
        frame_number,
        n_sets,
        n_legacy,
        rbs,
        n_sk,
        tuple(lms),
        counts[0],
        counts[1],
        timecode,
        timecode_sub,
        timestamp,
        mid,
        received,
        transmit,
        bool(params & 0x02),
        tuple(skipped),
    )


_RIGID_BODY_REST = 12 + 16 + 4 + 2  # a rigid body after its id: position, orientation, mean error, params
_LABELED_MARKER_SIZE = 4 + 12 + 4 + 2 + 4  # id, position, size, params, residual


def _rigid_body(r: _Reader, rb_id: int | None = None) -> RigidBody:
    if rb_id is None:
        rb_id = r.i32("rigid body id")
    pos = r.vec3("rigid body position")
    q = r.quat("rigid body orientation")
    err = r.f32("rigid body mean marker error")
    params = r.i16("rigid body params")
    return RigidBody(rb_id, pos, q, err, bool(params & 0x01))


# --- requests (client -> server) -----------------------------------------------------------------------


def encode_message(msg_id: int, payload: bytes = b"") -> bytes:
    return _HDR.pack(msg_id, len(payload)) + payload


def connect_request(version: tuple[int, int, int, int] = (4, 1, 0, 0)) -> bytes:
    """NAT_CONNECT: "Ping", NUL padding to byte 265, the requested NatNet version, a NUL (271 bytes)."""
    body = bytearray(270)
    body[0:4] = b"Ping"
    body[265:269] = bytes(version)
    return encode_message(NAT_CONNECT, bytes(body) + b"\0")


def model_def_request() -> bytes:
    return encode_message(NAT_REQUEST_MODELDEF)


def keep_alive() -> bytes:
    return encode_message(NAT_KEEPALIVE)
