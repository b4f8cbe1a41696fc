"""The sim's lockstep protocol (docs/ARCHITECTURE.md, "Lockstep"): pure datagram codec + the socket edge.

The sim sends ``b"SPTK" + struct.pack("<QI", t_ns, seq)``; the daemon sets its clock to ``t_ns``, runs
exactly one tick, and replies ``b"SPDN" + struct.pack("<QI", t_ns, seq)`` to the sender.

Between two ticks the sim delivers each mocap arrival at its own time: it sends the datagrams to the
daemon's mocap socket, then ``b"SPAT" + struct.pack("<QI", t_arrival_ns, seq)``; the daemon sets its clock
to ``t_arrival_ns``, handles the waiting mocap datagrams exactly as its real-time reader does (one bounded
read, ``Daemon._mocap_readable``), and replies ``b"SPAK" + struct.pack("<QI", t_arrival_ns, seq)``: the
ODOMETRY it sent meanwhile is then in the boards' sockets, and the sim hands it to them at that time.

An arrival the sim already knows when it sends a tick (the next one before the next tick) it may send at once
after that ``SPTK``, marked ``b"SPAE" + struct.pack("<QI", t_arrival_ns, seq)``: the daemon handles it as an
``SPAT`` once the tick is answered, and replies ``b"SPAC" + struct.pack("<QIII", t_arrival_ns, seq, n_fc1,
n_fc2)``, with the datagrams each FC link sent while handling it. The sim then collects the tick's frames and the
arrival's together and tells them apart by those counts (the arrival's come last), so the arrival costs no round
trip of its own: the daemon handles it while the sim steps (docs/performance.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import struct
import time
from dataclasses import dataclass

from spero_onboard.core.frozen import fast_init

TICK_MAGIC = b"SPTK"
DONE_MAGIC = b"SPDN"
ARRIVAL_MAGIC = b"SPAT"  # mocap arrival mark
ACK_MAGIC = b"SPAK"  # its answer
EARLY_ARRIVAL_MAGIC = b"SPAE"  # an arrival mark sent right after the tick it follows
COUNTED_ACK_MAGIC = b"SPAC"  # its answer, with the datagrams each FC link sent for it
_BODY = struct.Struct("<QI")
_COUNTS = struct.Struct("<II")
DATAGRAM_LEN = len(TICK_MAGIC) + _BODY.size
YIELD_EVERY = 8  # ticks between two explicit yields to the event loop
SPIN_S = 0.002  # on a core of its own, poll this long for the next tick before waiting on the event loop


@fast_init  # two a tick (SPTK, SPAE)
@dataclass(frozen=True, slots=True)
class TickRequest:
    """A tick (``SPTK``), or with ``arrival`` a mocap arrival mark (``SPAT``; with ``counted`` too: ``SPAE``)."""

    t_ns: int
    seq: int
    arrival: bool = False
    counted: bool = False


# the request's (arrival, counted) by its magic: one dict lookup a datagram instead of up to five compares
# (tests/unit/test_lockstep_fast.py checks parse_tick against the compares, kept verbatim)
_KINDS: dict[bytes, tuple[bool, bool]] = {
    TICK_MAGIC: (False, False),
    ARRIVAL_MAGIC: (True, False),
    EARLY_ARRIVAL_MAGIC: (True, True),
}


def parse_tick(data: bytes) -> TickRequest | None:
    """A tick request or an arrival mark, or None for anything else (counted by the caller)."""
    if len(data) != DATAGRAM_LEN:
        return None
    kind = _KINDS.get(data[:4])
    if kind is None:
        return None
    t_ns, seq = _BODY.unpack_from(data, 4)
    return TickRequest(t_ns, seq, kind[0], kind[1])


def encode_tick(t_ns: int, seq: int) -> bytes:
    return TICK_MAGIC + _BODY.pack(t_ns, seq)


def encode_done(t_ns: int, seq: int) -> bytes:
    return DONE_MAGIC + _BODY.pack(t_ns, seq)


def encode_arrival(t_ns: int, seq: int) -> bytes:
    return ARRIVAL_MAGIC + _BODY.pack(t_ns, seq)


def encode_ack(t_ns: int, seq: int) -> bytes:
    return ACK_MAGIC + _BODY.pack(t_ns, seq)


def encode_early_arrival(t_ns: int, seq: int) -> bytes:
    return EARLY_ARRIVAL_MAGIC + _BODY.pack(t_ns, seq)


def encode_counted_ack(t_ns: int, seq: int, sent: tuple[int, int]) -> bytes:
    """``SPAC``: ``sent`` = the datagrams FC1's and FC2's links sent while the arrival was handled."""
    return COUNTED_ACK_MAGIC + _BODY.pack(t_ns, seq) + _COUNTS.pack(sent[0] & 0xFFFFFFFF, sent[1] & 0xFFFFFFFF)


def parse_counted_ack(data: bytes) -> tuple[int, int, tuple[int, int]] | None:
    """``(t_ns, seq, (n_fc1, n_fc2))`` of an ``SPAC``, None for anything else."""
    if len(data) != DATAGRAM_LEN + _COUNTS.size or data[: len(COUNTED_ACK_MAGIC)] != COUNTED_ACK_MAGIC:
        return None
    t_ns, seq = _BODY.unpack_from(data, len(COUNTED_ACK_MAGIC))
    n1, n2 = _COUNTS.unpack_from(data, DATAGRAM_LEN)
    return t_ns, seq, (n1, n2)


class LockstepPort:
    """The daemon's end: binds ``host:port``, waits for SPTK (or SPAT), replies SPDN (SPAK) to whoever sent it.

    Per tick the cost is one ``recvfrom`` when the tick is already waiting; otherwise the task waits on a
    future that a reader callback (registered once, on the first wait) completes when a datagram comes."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.bind((host, port))
        self.bad_datagrams = 0
        self.backwards = 0
        self.repeats = 0  # a tick received again (the sim's start-up retries): answered, not run again
        self._loop: asyncio.AbstractEventLoop | None = None
        self._waiter: asyncio.Future[None] | None = None
        self._spin: bool | None = None  # decided at the first wait (see _may_spin)
        self._last_gap_s = 0.0  # wall time from the last SPDN to the next SPTK
        self._done_at = 0.0
        self.spun_ticks = 0
        self._calls = 0

    async def next_tick(self, timeout_s: float) -> tuple[TickRequest, tuple[str, int]] | None:
        """The next valid tick request and its sender, or None after ``timeout_s`` without one."""
        self._calls += 1
        if self._calls % YIELD_EVERY == 0:
            # a tick found at once never yields to the event loop: let it run now and then (signal handlers)
            await asyncio.sleep(0)
        deadline: float | None = None
        spin = self._may_spin() and self._last_gap_s < SPIN_S
        while True:
            try:
                data, addr = self.sock.recvfrom(64) if not spin else self._spin_recv()
            except (BlockingIOError, InterruptedError):
                spin = False
                loop = asyncio.get_running_loop()
                now = loop.time()
                if deadline is None:
                    deadline = now + timeout_s
                if now >= deadline or not await self._readable(loop, deadline - now):
                    return None
                continue
            req = parse_tick(data)
            if req is None:
                self.bad_datagrams += 1
                continue
            if self._done_at:
                self._last_gap_s = time.monotonic() - self._done_at
            return req, (str(addr[0]), int(addr[1]))

    def _may_spin(self) -> bool:
        """Poll instead of sleeping only on a core of our own (the sim pins the daemon to one CPU of several):
        the tick then arrives without a scheduler wake-up. Never on a shared core, where it would starve the
        sim; and only while ticks come quickly (``_last_gap_s``), so a real-time-paced sim costs no CPU."""
        if self._spin is None:
            try:
                own_core = len(os.sched_getaffinity(0)) == 1 and (os.cpu_count() or 1) >= 2
            except (AttributeError, OSError):
                own_core = False
            self._spin = own_core
        return self._spin

    def _spin_recv(self) -> tuple[bytes, tuple[str, int]]:
        """``recvfrom`` polled for up to ``SPIN_S``; BlockingIOError when nothing came."""
        until = time.monotonic() + SPIN_S
        while True:
            try:
                data, addr = self.sock.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                if time.monotonic() >= until:
                    raise
                os.sched_yield()  # a busy machine: whoever else is runnable on this core goes first
                continue
            self.spun_ticks += 1
            return data, addr

    def _on_readable(self) -> None:
        w = self._waiter
        if w is None or w.done():
            # nobody waits (the tick task reads the socket itself): stop watching until the next wait
            if self._loop is not None:
                self._loop.remove_reader(self.sock.fileno())
                self._loop = None
            return
        w.set_result(None)

    async def _readable(self, loop: asyncio.AbstractEventLoop, timeout_s: float) -> bool:
        """True when the socket becomes readable within ``timeout_s``, False on the timeout."""
        if self._loop is not loop:
            if self._loop is not None:
                self._loop.remove_reader(self.sock.fileno())
            loop.add_reader(self.sock.fileno(), self._on_readable)
            self._loop = loop
        waiter: asyncio.Future[None] = loop.create_future()
        self._waiter = waiter
        timer = loop.call_later(timeout_s, _expire, waiter)
        try:
            await waiter
        except TimeoutError:
            return False
        finally:
            timer.cancel()
            self._waiter = None
        return True

    def pending(self) -> bool:
        """Whether a datagram already waits (the sim's next request: the daemon's logs can wait for it)."""
        try:
            self.sock.recv(1, socket.MSG_PEEK)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            return True  # an error to read: next_tick sees it
        return True

    def done(self, req: TickRequest, addr: tuple[str, int], sent: tuple[int, int] = (0, 0)) -> None:
        """Answer ``req``: SPDN, SPAK, or for an ``SPAE`` an SPAC with ``sent`` (datagrams per FC link)."""
        if req.counted:
            answer = encode_counted_ack(req.t_ns, req.seq, sent)
        else:
            answer = (encode_ack if req.arrival else encode_done)(req.t_ns, req.seq)
        try:
            self.sock.sendto(answer, addr)
        except OSError:
            self.bad_datagrams += 1
        self._done_at = time.monotonic()

    def close(self) -> None:
        if self._loop is not None:
            with contextlib.suppress(Exception):  # the loop may be closed already
                self._loop.remove_reader(self.sock.fileno())
            self._loop = None
        self.sock.close()


def _expire(waiter: asyncio.Future[None]) -> None:
    if not waiter.done():
        waiter.set_exception(TimeoutError())
