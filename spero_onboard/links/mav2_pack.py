"""A lean ``MAVLink.send`` for unsigned MAVLink 2: the message type's own generated ``pack`` builds the payload
(so every field is packed as pymavlink packs it), and the framing that pymavlink's generic
``MAVLink_message._pack`` does with a Python loop, a header object's ``struct.pack``, and a CRC object is
done here with one precompiled header struct, ``bytes.rstrip`` and fastcrc: the same bytes, the same
``_msgbuf``/``_payload``/``_header``/``_crc`` on the message, the same ``seq`` and counters on the parser.
Signed links, a send callback or a non-2.0 wire protocol use pymavlink's ``send`` unchanged.
tests/unit/test_links_mav2_pack.py checks it byte for byte against pymavlink over random messages.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import struct
import sys
import types
from typing import Any

from fastcrc import crc16

_mcrf4xx = crc16.mcrf4xx
_HEADER = struct.Struct("<BBBBBBBHB")


class FastSend:
    """``send(mav, msg) -> bytes``: what ``mav.send(msg)`` does and writes, returning the frame."""

    def __init__(self, mav: Any) -> None:
        module = sys.modules[type(mav).__module__]
        self._header_cls: Any = module.MAVLink_header
        self._base_pack: Any = module.MAVLink_message._pack
        self._v2 = float(module.WIRE_PROTOCOL_VERSION) == 2.0

    def usable(self, mav: Any) -> bool:
        return self._v2 and not mav.signing.sign_outgoing and mav.send_callback is None

    def pack(self, mav: Any, msg: Any) -> bytes:
        """``msg.pack(mav)`` on an unsigned MAVLink 2 link: the same bytes and message attributes, ``mav``
        unchanged (no write, no ``seq`` step). The emulated boards frame their telemetry with it too."""
        msg._pack = types.MethodType(self._pack, msg)  # the type's pack() calls self._pack(mav, crc_extra, payload)
        try:
            return bytes(msg.pack(mav))
        finally:
            del msg._pack

    def send(self, mav: Any, msg: Any) -> bytes:
        if not self.usable(mav):
            mav.send(msg)
            return bytes(msg.get_msgbuf())
        buf = self.pack(mav, msg)
        mav.file.write(buf)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        return buf

    def _pack(self, msg: Any, mav: Any, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
        if force_mavlink1 or not payload:
            return bytes(self._base_pack(msg, mav, crc_extra, payload, force_mavlink1))
        body = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 cuts trailing zeros, keeping one byte
        plen = len(body)
        msg_id = msg._header.msgId
        seq, sysid, compid = mav.seq, mav.srcSystem, mav.srcComponent
        msg._payload = body
        msg._header = self._header_cls(msg_id, 0, 0, plen, seq, sysid, compid)
        frame = _HEADER.pack(253, plen, 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16) + body
        crc = _mcrf4xx(bytes((crc_extra,)), _mcrf4xx(frame[1:], 0xFFFF))
        msg._crc = crc
        frame += crc.to_bytes(2, "little")
        msg._msgbuf = bytearray(frame)
        return frame
