"""A lean ``MAVLink.send`` for unsigned MAVLink 2: the message type's own generated ``pack`` builds the payload
(so every field is packed as pymavlink packs it), and the framing that pymavlink's generic
``MAVLink_message._pack`` does with a Python loop, a header object's ``struct.pack``, and a CRC object is
done here with one precompiled header struct, ``bytes.rstrip`` and fastcrc: the same bytes, the same
``_msgbuf``/``_payload``/``_header``/``_crc`` on the message, the same ``seq`` and counters on the parser.
Signed links, a send callback or a non-2.0 wire protocol use pymavlink's ``send`` unchanged.
tests/unit/test_links_mav2_pack.py checks it byte for byte against pymavlink over random messages.

``FastSend.send_fields(mav, name, fields)`` is ``mav.send(mav.<name>_encode(*fields))`` without the message
object: the payload packed by a function generated from the type's own metadata (its wire order, array lengths
and payload ``struct``, as the type's ``pack`` reads them) and framed as above; the daemon's frequent sends
(ODOMETRY, NAMED_VALUE_FLOAT, COMMAND_LONG, TIMESYNC) go this way, 2-3x cheaper than building and packing the
message (docs/performance.md, round 6). The same test compares it with pymavlink for every message type of the dialect.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import struct
import sys
import types
from collections.abc import Callable
from typing import Any

from fastcrc import crc16

_mcrf4xx = crc16.mcrf4xx
_HEADER = struct.Struct("<BBBBBBBHB")


def frame_v2(mav: Any, payload: bytes, msg_id: int, crc_extra: bytes) -> bytes:
    """An unsigned MAVLink 2 frame of ``payload`` from ``mav`` (its ``seq`` and ids; ``crc_extra``: the type's CRC
    extra byte), trailing zeros cut, one byte kept, as pymavlink's ``_pack`` does: the framing of ``FastSend`` and
    of the emulated boards' ``TxFrame``."""
    body = payload.rstrip(b"\x00") or payload[:1]
    head = _HEADER.pack(253, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16)
    frame = head + body
    return frame + _mcrf4xx(crc_extra, _mcrf4xx(frame[1:], 0xFFFF)).to_bytes(2, "little")


class FastSend:
    """``send(mav, msg) -> bytes``: what ``mav.send(msg)`` does and writes, returning the frame."""

    def __init__(self, mav: Any) -> None:
        module = sys.modules[type(mav).__module__]
        self._header_cls: Any = module.MAVLink_header
        self._base_pack: Any = module.MAVLink_message._pack
        self._v2 = float(module.WIRE_PROTOCOL_VERSION) == 2.0
        self._module = module
        self._encoders: dict[str, Callable[..., tuple[bytes, int, bytes]]] = {}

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

    def send_fields(self, mav: Any, name: str, fields: tuple[Any, ...]) -> bytes:
        """``mav.send(mav.<name>_encode(*fields))`` (``name`` lower case, e.g. "named_value_float"): the same
        bytes written, the same ``seq`` and counters; returns the frame."""
        if not self.usable(mav):
            msg = getattr(mav, f"{name}_encode")(*fields)
            mav.send(msg)
            return bytes(msg.get_msgbuf())
        encode = self._encoders.get(name)
        if encode is None:
            cls = getattr(self._module, f"MAVLink_{name}_message")
            encode = self._encoders[name] = _payload_encoder(cls, getattr(self._module.MAVLink, f"{name}_encode"))
        payload, msg_id, crc_extra = encode(*fields)
        frame = frame_v2(mav, payload, msg_id, crc_extra)
        mav.file.write(frame)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)
        return frame

    def _pack(self, msg: Any, mav: Any, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
        if force_mavlink1 or not payload:
            return bytes(self._base_pack(msg, mav, crc_extra, payload, force_mavlink1))
        msg_id = msg._header.msgId
        frame = frame_v2(mav, payload, msg_id, bytes((crc_extra,)))
        body = frame[10:-2]  # what the header and the CRC frame: the payload without its trailing zeros
        msg._payload = body
        msg._header = self._header_cls(msg_id, 0, 0, len(body), mav.seq, mav.srcSystem, mav.srcComponent)
        msg._crc = int.from_bytes(frame[-2:], "little")
        msg._msgbuf = bytearray(frame)
        return frame


def _payload_encoder(cls: Any, encode_fn: Any) -> Callable[..., tuple[bytes, int, bytes]]:
    """``encode(*fields) -> (payload, msg_id, crc_extra byte)`` for one pymavlink message class: its fields in
    the encode function's order (``fieldnames``; ``encode_fn``'s defaults, ``MAVLink.<name>_encode``'s: its own
    can differ from the class's, HEARTBEAT's ``mavlink_version=3``), packed in wire
    order (``ordered_fieldnames``) with the class's ``unpacker`` struct, arrays element by element and char
    arrays as their raw bytes, as the class's generated ``pack`` does."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    kinds = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    values: list[str] = []
    for name in cls.ordered_fieldnames:
        n = lengths[name]
        if n and kinds[name] != "char":
            values.extend(f"{name}[{i}]" for i in range(n))
        else:
            values.append(name)
    env: dict[str, Any] = {"_pack": cls.unpacker.pack, "_id": cls.id, "_crc_extra": bytes((cls.crc_extra,))}
    src = f"def encode({', '.join(cls.fieldnames)}):\n    return _pack({', '.join(values)}), _id, _crc_extra\n"
    exec(src, env)  # generated from pymavlink's own field names, as pymavlink generates its pack
    encode: Callable[..., tuple[bytes, int, bytes]] = env["encode"]
    encode.__defaults__ = encode_fn.__defaults__  # what mav.<name>_encode fills in (extensions, mavlink_version)
    encode.__qualname__ = f"encode_{cls.msgname}"
    return encode
