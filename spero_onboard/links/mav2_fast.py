"""A lean path through pymavlink's parser for whole, unsigned MAVLink 2 frames in one UDP datagram.

pymavlink's ``MAVLink.parse_char`` handles every case (v1, signing, frames split over reads, bad prefixes,
CRC errors) byte-buffer by byte-buffer, at ~20 us a frame here. In the daemon's UDP drain almost every
frame is a complete, unsigned v2 frame at the start of an empty parser buffer. ``parse_datagram`` decodes
those itself, exactly as ``MAVLink.decode`` would (same message class, field values, ``_msgbuf``,
``_payload``, ``_crc``, ``_header``, and the same parser counters), and hands everything else (the rest
of the datagram from the first frame it does not take: v1, signed or flagged frames, a bad prefix, a bad
CRC, an unknown id, a partial frame) to pymavlink's own ``parse_char``, so BAD_DATA and its counting are
pymavlink's. The fast path is off while the parser holds bytes, with a signing key, a message callback or
``MAV_IGNORE_CRC``. tests/unit/test_links_mav2_fast.py checks it against pymavlink over random frames.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import struct
import sys
from typing import Any

from fastcrc import crc16

_mcrf4xx = crc16.mcrf4xx
_MARKER_V2 = 0xFD
_HEADER_LEN = 10
_PAYLOAD_OFFSET_QUIRK = 6  # pymavlink's decode takes _payload from offset 6 (the v1 header length), v2 too
_CRC = struct.Struct("<H")

# per message id: (class, crc_extra byte, unpacker, payload size, plan) with plan None (no arrays: the
# field order) or a list of (tip, length) of pymavlink's array decoding
_Plan = tuple[Any, bytes, struct.Struct, int, tuple[int, ...] | None, tuple[tuple[int, int], ...] | None]


class FastMav2:
    """The decode plans of one pymavlink dialect module, built on first use per message id."""

    def __init__(self, mav: Any) -> None:
        module = sys.modules[type(mav).__module__]
        self._map: dict[int, Any] = module.mavlink_map
        self._header_cls: Any = module.MAVLink_header
        self._ignore_crc = bool(getattr(module, "MAVLINK_IGNORE_CRC", 0))
        self._plans: dict[int, _Plan | None] = {}

    def usable(self, mav: Any) -> bool:
        """The fast path gives pymavlink's result only with an empty parser buffer and no signing/callback."""
        return (
            not self._ignore_crc
            and len(mav.buf) == mav.buf_index
            and mav.signing.secret_key is None
            and mav.callback is None
        )

    def _plan(self, msg_id: int) -> _Plan | None:
        if msg_id in self._plans:
            return self._plans[msg_id]
        cls = self._map.get(msg_id)
        plan: _Plan | None = None
        if cls is not None:
            orders = tuple(cls.orders)
            lengths = list(cls.lengths)
            if sum(lengths) == len(lengths):
                plan = (cls, bytes([cls.crc_extra]), cls.unpacker, cls.unpacker.size, orders, None)
            else:
                arrays = tuple((sum(lengths[:o]), lengths[o]) for o in orders)
                plan = (cls, bytes([cls.crc_extra]), cls.unpacker, cls.unpacker.size, None, arrays)
        self._plans[msg_id] = plan
        return plan

    def decode_prefix(self, mav: Any, data: bytes) -> tuple[list[Any], int]:
        """Decode the leading whole unsigned v2 frames of ``data``; return them and the offset it stopped at.
        Updates the parser's counters as ``parse_char`` would for those frames."""
        out: list[Any] = []
        n = len(data)
        off = 0
        header_cls = self._header_cls
        while off + 3 <= n and data[off] == _MARKER_V2 and data[off + 2] == 0:
            mlen = data[off + 1]
            end = off + mlen + 12
            if end > n:
                break
            msg_id = data[off + 7] | (data[off + 8] << 8) | (data[off + 9] << 16)
            plan = self._plan(msg_id)
            if plan is None:
                break
            cls, extra, unpacker, csize, orders, arrays = plan
            body_end = off + _HEADER_LEN + mlen
            crc = data[body_end] | (data[body_end + 1] << 8)
            if _mcrf4xx(extra, _mcrf4xx(data[off + 1 : body_end], 0xFFFF)) != crc:
                break
            payload = data[off + _HEADER_LEN : body_end]
            if mlen < csize:
                payload += bytes(csize - mlen)
            elif mlen > csize:
                payload = payload[:csize]
            try:
                t = unpacker.unpack(payload)
                if orders is not None:
                    fields: list[Any] = [t[i] for i in orders]
                else:
                    assert arrays is not None
                    fields = []
                    for tip, length in arrays:
                        f = t[tip]
                        fields.append(f if length == 1 or isinstance(f, bytes) else list(t[tip : tip + length]))
                for i, f in enumerate(fields):
                    if isinstance(f, bytes):
                        fields[i] = f.rstrip(b"\x00")
                m = cls(*fields)
            except Exception:  # whatever pymavlink makes of it (BAD_DATA), it makes itself
                break
            msgbuf = bytearray(data[off:end])
            m._signed = False
            m._msgbuf = msgbuf
            m._payload = msgbuf[_PAYLOAD_OFFSET_QUIRK:-2]
            m._crc = crc
            m._header = header_cls(msg_id, 0, data[off + 3], mlen, data[off + 4], data[off + 5], data[off + 6])
            out.append(m)
            mav.total_bytes_received += end - off
            mav.total_packets_received += 1
            mav.expected_length = _HEADER_LEN + 2
            mav.have_prefix_error = False
            off = end
        return out, off


def parse_datagram(mav: Any, data: bytes, fast: FastMav2 | None) -> list[tuple[Any, int]]:
    """Every frame of one datagram, in order, as (message or None for a parser exception, the parser's
    ``signing.badsig_count`` before it): the fast path for the leading frames it takes, pymavlink's
    ``parse_char`` for the rest (and for what the parser still buffers)."""
    out: list[tuple[Any, int]] = []
    signing = mav.signing
    chunk: bytes = data
    if fast is not None and fast.usable(mav):
        msgs, off = fast.decode_prefix(mav, data)
        if msgs:
            badsig = signing.badsig_count
            out.extend((m, badsig) for m in msgs)
        if off == len(data):
            return out
        chunk = data[off:]
    while True:
        badsig_before = signing.badsig_count
        try:
            msg = mav.parse_char(chunk)
        except Exception:  # pymavlink MAVError on a malformed frame
            out.append((None, badsig_before))
            return out  # what the parser still holds is read with the next datagram
        if msg is None:
            return out
        chunk = b""
        out.append((msg, badsig_before))
