"""The pymavlink edge of one FC link: serial (pyserial, 921600), UDP (udpin/udpout) or TCP.

``mavutil.mavlink_connection(url, source_system=<that FC's id>, source_component=191)``, dialect common,
MAVLink 2 only. ``drain()`` reads the waiting UDP datagrams and parses their bytes with the link's
parser (serial and TCP: loops ``recv_match(blocking=False)`` until None); BAD_DATA (bad CRC, bad or
missing signature) is counted by reason and dropped. A drain is bounded, so a flood on one link never stops
the tick: at most ``MAX_DATAGRAMS_PER_DRAIN`` datagrams (serial/TCP: ``MAX_MESSAGES_PER_DRAIN`` messages;
the rest wait for the next tick), and at most ``SLOW_BYTES_PER_DRAIN`` bytes through pymavlink's byte
parser (garbage, signed frames): a datagram over what is left of that is dropped unparsed and counted
(``flood_dropped``), while whole unsigned frames (the fast path) still get through. With a signing key,
outgoing frames are signed and unsigned or badly signed incoming frames are rejected and counted. Every
frame in and out goes to the ``FrameLog`` hook with its raw bytes.

Trust (docs/security.md): on UDP a datagram is read only from the configured peer: with ``udpout:HOST:PORT``
the board the daemon sends to (its source address must be HOST:PORT), with ``udpin:`` the ``peer`` given
(``"HOST:PORT"``, or ``"HOST"`` for any port of that host), else the first sender heard; anything else is
counted as ``foreign_sender`` and dropped unread, and our frames go to that peer only. With signing, the
signature of a frame is checked before pymavlink's stream-timestamp state changes (``_verify_first``).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import contextlib
import errno
import select
import socket
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from spero_onboard.errors import ConfigError, LinkError
from spero_onboard.links.lean_mavutil import mavutil
from spero_onboard.links.mav2_fast import FastMav2, SlowBudget, parse_datagram, parse_rest
from spero_onboard.links.mav2_pack import FastSend
from spero_onboard.links.port import FrameLog, NullFrameLog

MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAX_DATAGRAMS_PER_DRAIN = 64  # the peer's datagrams read per drain: a board sends a few per 10 ms tick
# Foreign senders' datagrams are dropped unread (one recvfrom, ~1-2 us each) on a budget of their own, so a
# forger's flood cannot use up the board's: before, 64 foreign datagrams ended the drain and the board's
# frames waited behind them (a kill's force-disarm went out a second late under a 20 kHz forged flood).
MAX_FOREIGN_DATAGRAMS_PER_DRAIN = 2048
MAX_MESSAGES_PER_DRAIN = 256  # serial/TCP (921600 baud carries ~20 messages per tick)
SLOW_BYTES_PER_DRAIN = 4096  # ~1.5-5 ms of pymavlink's parser on garbage; a signed link's frames all go there
UDP_MAX_DATAGRAM = 65535


def _verify_first(mav: Any, key: bytes) -> Callable[[bytearray, int, int], bool]:
    """``mav.check_signature`` that compares the signature BEFORE any timestamp state changes.

    pymavlink's ``MAVLink.check_signature`` stores a frame's timestamp as its stream's newest before it
    compares the signature: one forged frame with a future timestamp then makes every genuine frame of
    that stream "old" and rejected. This runs pymavlink's own check first on a scratch parser of the same
    dialect (no streams, timestamp 0: only the signature decides), then, only for a correctly signed frame,
    the link's own check (replay protection by timestamp, the outgoing timestamp bump)."""
    original = mav.check_signature
    scratch = type(mav)(None)
    scratch.signing.secret_key = key

    def check(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        scratch.signing.stream_timestamps.clear()
        scratch.signing.timestamp = 0
        if not scratch.check_signature(msgbuf, src_system, src_component):
            return False  # forged or damaged: the link's stream timestamps are untouched
        return bool(original(msgbuf, src_system, src_component))

    return check


def _peer_address(text: str) -> tuple[str, int | None]:
    """``"HOST:PORT"`` or ``"HOST"`` -> (IPv4 address, port or None for any port)."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = text, ""
    return socket.gethostbyname(host), (int(port) if port else None)


def load_signing_key(path: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from a file: 32 raw bytes or 64 hex characters."""
    raw = Path(path).read_bytes()
    text = raw.strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(raw) == 32:
        return raw
    raise ConfigError([f"{path}: a MAVLink signing key is 32 raw bytes or 64 hex characters, got {len(raw)} bytes"])


class MavlinkPort:
    """One FC link over pymavlink. Implements ``FcPort``. A context manager: ``with MavlinkPort(...) as p``."""

    def __init__(
        self,
        name: str,
        url: str,
        system_id: int,
        *,
        baud: int = 921600,
        signing_key: bytes | None = None,
        frame_log: FrameLog | None = None,
        peer: str | None = None,
    ) -> None:
        self.name = name
        self.url = url
        self._log: FrameLog = frame_log if frame_log is not None else NullFrameLog()
        self._counters: dict[str, int] = {
            "rx": 0,
            "tx": 0,
            "bad_crc": 0,
            "bad_signature": 0,
            "unsigned": 0,
            "bad_data": 0,
            "flood_dropped": 0,
            "send_errors": 0,
            "foreign_sender": 0,  # UDP datagrams from anyone but the configured peer (dropped unread)
        }
        try:
            self._conn: Any = mavutil.mavlink_connection(
                url,
                baud=baud,
                source_system=system_id,
                source_component=MAV_COMP_ID_ONBOARD_COMPUTER,
                dialect="common",
                autoreconnect=False,
                retries=0,  # tcp: one connect attempt; the daemon's reconnect loop retries, never blocking long
            )
        except Exception as exc:  # serial.SerialException, OSError, ...: the link failed to open
            raise LinkError(f"{name}: cannot open {url!r}: {exc}") from exc
        self._conn.mav.robust_parsing = True
        self._udp = isinstance(self._conn, mavutil.mavudp)
        self._fast = FastMav2(self._conn.mav) if self._udp else None
        self._sender = FastSend(self._conn.mav)
        # UDP: after the first datagram of a drain, ask poll(0) before each further recv, so the drain ends
        # without the EAGAIN exception (any event, an error included, still goes to recv as before)
        self._poller: Any = None
        if self._udp and hasattr(select, "poll"):
            self._poller = select.poll()
            self._poller.register(self._conn.port.fileno(), select.POLLIN)
        if hasattr(self._conn, "handle_eof"):  # tcp: a closed or reset connection is a lost link, not a print
            self._conn.handle_eof = self._closed_by_peer
            self._conn.handle_disconnect = self._closed_by_peer
        self._peer: tuple[str, int | None] | None = None  # UDP: whom datagrams are read from
        try:
            if self._udp and not self._conn.udp_server:
                host, port = self._conn.destination_addr
                self._peer = (socket.gethostbyname(host), int(port))
            elif self._udp and peer:
                self._peer = _peer_address(peer)
        except (OSError, ValueError) as exc:
            self._conn.close()
            raise LinkError(f"{name}: cannot resolve the peer of {url!r}: {exc}") from exc
        self._signed = signing_key is not None
        if signing_key is not None:
            self._conn.setup_signing(signing_key, sign_outgoing=True, allow_unsigned_callback=None)
            self._conn.mav.check_signature = _verify_first(self._conn.mav, signing_key)

    def _closed_by_peer(self) -> None:
        raise LinkError(f"{self.name}: {self.url!r} closed by the peer")

    @property
    def mav(self) -> Any:
        return self._conn.mav

    def drain(self, now_ns: int) -> list[Any]:
        if self._udp:
            return self._drain_udp(now_ns)
        out: list[Any] = []
        signing = self._conn.mav.signing
        for _ in range(MAX_MESSAGES_PER_DRAIN):
            badsig_before = signing.badsig_count
            try:
                msg = self._conn.recv_match(blocking=False)
            except LinkError:
                raise
            except OSError as exc:
                raise LinkError(f"{self.name}: read from {self.url!r} failed: {exc}") from exc
            except Exception:  # pymavlink MAVError on a malformed frame: count it, never crash the loop
                self._counters["bad_data"] += 1
                continue
            if msg is None:
                break
            self._accept(msg, badsig_before, now_ns, out)
        return out

    def _drain_udp(self, now_ns: int) -> list[Any]:
        """UDP: one ``recvfrom`` per datagram, only the configured peer's read (``_from_peer``), then its
        frames (links/mav2_fast.py: whole unsigned v2 frames decoded directly, the rest by pymavlink's
        parser); the same frames, in the same order, as the ``recv_match`` loop, without its per-message
        bookkeeping that nothing here reads. A datagram is whole frames (PX4, mavlink-router and the sim send
        no frame across two): what the parser still holds at its end is dropped and counted, so garbage
        cannot swallow the next datagram's frames or keep them off the fast path."""
        out: list[Any] = []
        conn = self._conn
        sock = conn.port
        mav = conn.mav
        fast = self._fast
        budget = SlowBudget(SLOW_BYTES_PER_DRAIN)
        counters, record, name = self._counters, self._log.record, self.name
        read = foreign = 0
        while read < MAX_DATAGRAMS_PER_DRAIN and foreign < MAX_FOREIGN_DATAGRAMS_PER_DRAIN:
            if (read or foreign) and self._poller is not None and not self._poller.poll(0):
                break  # nothing queued and no socket error: recv would end the drain with EAGAIN
            try:
                data, addr = sock.recvfrom(UDP_MAX_DATAGRAM)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return out  # as mavutil's recv: nothing waiting (or the peer's port is closed for now)
                raise LinkError(f"{self.name}: read from {self.url!r} failed: {exc}") from exc
            if not data:
                foreign += 1  # an empty datagram, dropped unread (only recvfrom's EAGAIN ends the drain)
                continue
            if not self._from_peer(addr):
                self._counters["foreign_sender"] += 1
                foreign += 1
                continue
            read += 1
            if conn.first_byte:
                conn.auto_mavlink_version(data)
            if fast is not None and fast.usable(mav):
                # parse_datagram's fast path, inline: the usual datagram is whole unsigned frames that it takes
                # entirely (decoded messages, never BAD_DATA; the parser's buffer stays empty)
                msgs, off = fast.decode_prefix(mav, data)
                if off == len(data):
                    counters["rx"] += len(msgs)
                    for msg in msgs:
                        record("in", name, now_ns, bytes(msg.get_msgbuf()))
                    out += msgs
                    continue
                badsig = mav.signing.badsig_count
                parsed = parse_rest(mav, data[off:], budget, [(m, badsig) for m in msgs])
            else:
                parsed = parse_datagram(mav, data, fast, budget)
            for msg, badsig_before in parsed:
                if msg is None:  # pymavlink MAVError on a malformed frame: count it, never crash the loop
                    self._counters["bad_data"] += 1
                else:
                    self._accept(msg, badsig_before, now_ns, out)
            if mav.buf_len() > 0:  # a frame cut off at a datagram's end never continues in the next one (UDP)
                self._counters["bad_data"] += 1
                mav.buf = bytearray()
                mav.buf_index = 0
                mav.expected_length = 8  # HEADER_LEN_V1 + 2, the parser's initial state
        self._counters["flood_dropped"] += budget.refused
        return out

    def _from_peer(self, addr: tuple[str, int]) -> bool:
        """The configured peer's datagram? ``udpin`` without a configured peer takes the first sender as its
        peer (and mavutil then writes to it alone)."""
        conn = self._conn
        if self._peer is None:
            self._peer = (addr[0], addr[1])
        host, port = self._peer
        if addr[0] != host or (port is not None and addr[1] != port):
            return False
        if conn.udp_server and addr not in conn.clients:  # mavutil's udpin writes to its clients: this one
            conn.clients.add(addr)
            conn.clients_last_alive[addr] = 0.0
        return True

    def _accept(self, msg: Any, badsig_before: int, now_ns: int, out: list[Any]) -> None:
        if msg.get_type() == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "signature" in reason:
                key = "bad_signature" if self._conn.mav.signing.badsig_count > badsig_before else "unsigned"
            elif "CRC" in reason:
                key = "bad_crc"
            else:
                key = "bad_data"
            self._counters[key] += 1
            return
        self._counters["rx"] += 1
        self._log.record("in", self.name, now_ns, bytes(msg.get_msgbuf()))
        out.append(msg)

    def send(self, msg: Any, now_ns: int) -> None:
        try:
            raw = self._sender.send(self._conn.mav, msg)  # links/mav2_pack.py: what mav.send(msg) writes
        except OSError:
            self._counters["send_errors"] += 1
            return
        self._counters["tx"] += 1
        self._log.record("out", self.name, now_ns, raw)

    def send_fields(self, name: str, fields: tuple[Any, ...], now_ns: int) -> None:
        """``send(mav.<name>_encode(*fields))`` without the message object (links/mav2_pack.py: the same frame)."""
        try:
            raw = self._sender.send_fields(self._conn.mav, name, fields)
        except OSError:
            self._counters["send_errors"] += 1
            return
        self._counters["tx"] += 1
        self._log.record("out", self.name, now_ns, raw)

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)

    def tx_count(self) -> int:
        return self._counters["tx"]

    def fileno(self) -> int | None:
        try:
            return int(self._conn.fd) if getattr(self._conn, "fd", None) is not None else None
        except (TypeError, ValueError):
            return None

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._conn.close()

    def __enter__(self) -> MavlinkPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    async def __aenter__(self) -> MavlinkPort:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()
