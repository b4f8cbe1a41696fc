"""The UDP half of the Vicon and NatNet edges: bounded non-blocking reads, the configured sender only, and the
datagrams the kernel dropped for a full receive buffer counted (``SO_RXQ_OVFL``).

A flood costs at most ``max_n`` reads per call and is dropped at the edge: a datagram from any host but
``mocap.source_host`` (when set) is counted under ``foreign`` and never decoded; what the kernel could not
queue is counted under ``kernel_dropped`` (the receive buffer stays bounded: ``RCVBUF`` bytes).
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import struct

log = logging.getLogger(__name__)

SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux asm-generic/socket.h; Python does not export it
RCVBUF = 1 << 20
_ANC = socket.CMSG_SPACE(4) if hasattr(socket, "CMSG_SPACE") else 0
_U32 = struct.Struct("=I")


class UdpIn:
    """One bound, non-blocking UDP socket of a mocap edge. ``counters`` is the edge's dict (shared)."""

    def __init__(self, sock: socket.socket, source_host: str, counters: dict[str, int], name: str) -> None:
        self.sock = sock
        sock.setblocking(False)
        self._name = name
        self._host = source_host
        self._counters = counters
        for key in ("datagrams", "foreign", "kernel_dropped", "receive_errors"):
            counters.setdefault(key, 0)
        self._ovfl = False
        if _ANC:
            with contextlib.suppress(OSError):  # not Linux: the kernel's drops are not counted
                sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self._ovfl = True
        # after the first datagram of a read, poll(0) before each further receive: the read then ends without
        # raising BlockingIOError (any event, an error included, still goes to the receive call)
        self._poller: select.poll | None = None
        if hasattr(select, "poll"):
            self._poller = select.poll()
            self._poller.register(sock.fileno(), select.POLLIN)

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self, max_n: int) -> list[tuple[bytes, tuple[str, int]]]:
        """At most ``max_n`` datagrams that wait now, with their senders (foreign ones counted, not returned)."""
        out: list[tuple[bytes, tuple[str, int]]] = []
        sock, poller, counters, host = self.sock, self._poller, self._counters, self._host
        for i in range(max_n):
            if i and poller is not None and not poller.poll(0):
                break
            try:
                if self._ovfl:
                    data, anc, _flags, addr = sock.recvmsg(65535, _ANC)
                    for level, kind, value in anc:
                        if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= 4:
                            counters["kernel_dropped"] = max(counters["kernel_dropped"], _U32.unpack_from(value)[0])
                else:
                    data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP errors surfacing on a UDP socket
                counters["receive_errors"] += 1
                if counters["receive_errors"] <= 10:
                    log.warning("%s: receive error: %s", self._name, exc)
                break
            if host and addr[0] != host:
                counters["foreign"] += 1
                n = counters["foreign"]
                if n <= 10 or n % 10_000 == 0:
                    log.warning("%s: datagram from %s:%s refused: not mocap.source_host %s (%d so far)",
                                self._name, addr[0], addr[1], host, n)  # fmt: skip
                continue
            counters["datagrams"] += 1
            out.append((data, (str(addr[0]), int(addr[1]))))
        return out

    def close(self) -> None:
        self.sock.close()


def bound_socket(host: str, port: int, *, reuse: bool = False) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if reuse:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
    sock.bind((host, port))
    return sock
