"""The sim's lockstep protocol (docs/ARCHITECTURE.md, "Lockstep"): pure datagram codec + the socket edge.

The sim sends ``b"SPTK" + struct.pack("<QI", t_ns, seq)``; the daemon sets its clock to ``t_ns``, runs
exactly one tick, and replies ``b"SPDN" + struct.pack("<QI", t_ns, seq)`` to the sender.
"""

from __future__ import annotations

import asyncio
import socket
import struct
from dataclasses import dataclass

TICK_MAGIC = b"SPTK"
DONE_MAGIC = b"SPDN"
_BODY = struct.Struct("<QI")
DATAGRAM_LEN = len(TICK_MAGIC) + _BODY.size


@dataclass(frozen=True, slots=True)
class TickRequest:
    t_ns: int
    seq: int


def parse_tick(data: bytes) -> TickRequest | None:
    """A tick request, or None for anything else (counted by the caller)."""
    if len(data) != DATAGRAM_LEN or not data.startswith(TICK_MAGIC):
        return None
    t_ns, seq = _BODY.unpack_from(data, len(TICK_MAGIC))
    return TickRequest(t_ns, seq)


def encode_tick(t_ns: int, seq: int) -> bytes:
    return TICK_MAGIC + _BODY.pack(t_ns, seq)


def encode_done(t_ns: int, seq: int) -> bytes:
    return DONE_MAGIC + _BODY.pack(t_ns, seq)


class LockstepPort:
    """The daemon's end: binds ``host:port``, waits for SPTK, replies SPDN to whoever sent it."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.bind((host, port))
        self.bad_datagrams = 0
        self.backwards = 0

    async def next_tick(self, timeout_s: float) -> tuple[TickRequest, tuple[str, int]] | None:
        """The next valid tick request and its sender, or None after ``timeout_s`` without one."""
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(timeout_s):
                while True:
                    data, addr = await loop.sock_recvfrom(self.sock, 64)
                    req = parse_tick(data)
                    if req is None:
                        self.bad_datagrams += 1
                        continue
                    return req, (str(addr[0]), int(addr[1]))
        except TimeoutError:
            return None

    def done(self, req: TickRequest, addr: tuple[str, int]) -> None:
        try:
            self.sock.sendto(encode_done(req.t_ns, req.seq), addr)
        except OSError:
            self.bad_datagrams += 1

    def close(self) -> None:
        self.sock.close()
