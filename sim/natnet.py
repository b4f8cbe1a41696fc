"""A NatNet server emulator (loopback unicast only) for the sim and the relay's integration tests.

It answers NAT_CONNECT with NAT_SERVERINFO, NAT_REQUEST_MODELDEF with NAT_MODELDEF, keeps every client that
connected or sent NAT_KEEPALIVE, and sends each published frame (NAT_FRAMEOFDATA) to those clients, in
NatNet 3.0 or 4.1 layout. It never multicasts. Its encoders are written from the NatNet layout, separately
from the relay's decoder tests, which build their 4.x frame by hand.
"""

from __future__ import annotations

import socket
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_FRAMEOFDATA = 7
NAT_KEEPALIVE = 10


@dataclass(frozen=True, slots=True)
class NatNetBody:
    id: int
    name: str
    pos_m: tuple[float, float, float]  # wire frame (Motive streaming axes)
    q_xyzw: tuple[float, float, float, float]
    mean_error_m: float = 0.0005
    tracking_valid: bool = True


def room_to_wire(
    pos_m: tuple[float, float, float], q_wxyz: tuple[float, float, float, float], up_axis: str = "y"
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """A room pose (Z-up, x forward, y left; body-to-room quaternion) as Motive streams it: (pos, q_xyzw).

    With Motive's default Y-up axes the wire frame is the room rotated -90 deg about x: position
    (x, z, -y), quaternion (qx, qy, qz, qw) = (x, z, -y, w). With "z" the room values go out unchanged."""
    x, y, z = pos_m
    w, qx, qy, qz = q_wxyz
    if up_axis == "y":
        return (x, z, -y), (qx, qz, -qy, w)
    return (x, y, z), (qx, qy, qz, w)


def _msg(msg_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", msg_id, len(payload)) + payload


def _sized(version: tuple[int, int]) -> bool:
    return version >= (4, 1)


def encode_server_info(version: tuple[int, int], data_port: int = 1511) -> bytes:
    payload = b"Motive".ljust(256, b"\0") + bytes((3, 0, 0, 0)) + bytes((version[0], version[1], 0, 0))
    payload += struct.pack("<QHB", 10_000_000, data_port, 0) + bytes(4)
    return _msg(NAT_SERVERINFO, payload)


def encode_model_defs(bodies: Sequence[NatNetBody], version: tuple[int, int]) -> bytes:
    payload = struct.pack("<i", len(bodies))
    for b in bodies:
        desc = b.name.encode() + b"\0" + struct.pack("<ii3f", b.id, -1, 0.0, 0.0, 0.0)
        desc += struct.pack("<i", 1) + struct.pack("<3f", 0.01, 0.0, 0.0) + struct.pack("<i", 0)
        if version >= (4, 0):
            desc += b"m1\0"
        payload += struct.pack("<i", 1)
        if _sized(version):
            payload += struct.pack("<i", len(desc))
        payload += desc
    return _msg(NAT_MODELDEF, payload)


def encode_frame(
    frame_number: int,
    bodies: Sequence[NatNetBody],
    version: tuple[int, int],
    timestamp_s: float,
    latency_s: float = 0.0,
) -> bytes:
    sized = _sized(version)

    def section(count: int, data: bytes) -> bytes:
        return struct.pack("<i", count) + (struct.pack("<i", len(data)) if sized else b"") + data

    rbs = b"".join(
        struct.pack("<i3f4ffh", b.id, *b.pos_m, *b.q_xyzw, b.mean_error_m, 1 if b.tracking_valid else 0) for b in bodies
    )
    payload = struct.pack("<i", frame_number)
    payload += section(0, b"")  # marker sets
    payload += section(0, b"")  # legacy markers
    payload += section(len(bodies), rbs)
    payload += section(0, b"")  # skeletons
    if sized:
        payload += section(0, b"")  # assets
    payload += section(0, b"")  # labeled markers
    payload += section(0, b"")  # force plates
    payload += section(0, b"")  # devices
    stamp = round(timestamp_s * 1e7)  # the server info's clock: 10 MHz
    mid = stamp - round(latency_s * 1e7)  # camera mid-exposure, latency_s before transmission
    payload += struct.pack("<IIdQQQ", 0, 0, timestamp_s, max(0, mid), stamp, stamp)
    if version >= (4, 0):
        payload += struct.pack("<II", int(timestamp_s), 0)
    payload += struct.pack("<hi", 0, 0)
    return _msg(NAT_FRAMEOFDATA, payload)


class NatNetServer:
    """Binds a command port on 127.0.0.1 and streams frames to the clients that connected (unicast)."""

    def __init__(self, port: int = 0, version: tuple[int, int] = (3, 0), host: str = "127.0.0.1") -> None:
        if host != "127.0.0.1":
            raise ValueError("the NatNet emulator serves loopback only")
        self.version = version
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.clients: set[tuple[str, int]] = set()
        self.bodies: list[NatNetBody] = []
        self.requests: list[int] = []

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def serve(self) -> int:
        """Answer every pending request; returns how many were handled."""
        n = 0
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return n
            if len(data) < 4:
                continue
            n += 1
            msg_id = struct.unpack_from("<H", data)[0]
            self.requests.append(msg_id)
            if msg_id == NAT_CONNECT:
                self.clients.add(addr)
                self.sock.sendto(encode_server_info(self.version), addr)
            elif msg_id == NAT_REQUEST_MODELDEF:
                self.sock.sendto(encode_model_defs(self.bodies, self.version), addr)
            elif msg_id == NAT_KEEPALIVE:
                self.clients.add(addr)

    def publish(
        self, frame_number: int, bodies: Sequence[NatNetBody], timestamp_s: float, latency_s: float = 0.0
    ) -> int:
        """Send one frame to every client (``latency_s``: mid-exposure to transmit, in the frame's stamps)."""
        data = encode_frame(frame_number, bodies, self.version, timestamp_s, latency_s)
        for addr in self.clients:
            self.sock.sendto(data, addr)
        return len(self.clients)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> NatNetServer:
        return self

    def __exit__(self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
