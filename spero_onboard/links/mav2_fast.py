"""A lean path through pymavlink's parser for whole, unsigned MAVLink 2 frames in one UDP datagram.

pymavlink's ``MAVLink.parse_char`` handles every case (v1, signing, frames split over reads, bad prefixes,
CRC errors) byte-buffer by byte-buffer, ~6 us a frame here (~3 us this way). In the daemon's UDP drain almost every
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

import operator
import struct
import sys
from typing import Any

from fastcrc import crc16

_mcrf4xx = crc16.mcrf4xx
_MARKER_V2 = 0xFD
_HEADER_LEN = 10
_PAYLOAD_OFFSET_QUIRK = 6  # pymavlink's decode takes _payload from offset 6 (the v1 header length), v2 too
_HEADER = struct.Struct("<BBBBBBBHB")  # marker, len, incompat, compat, seq, sysid, compid, id low 16, id high 8
# a decoded message's attributes before its fields, in the order pymavlink's generated constructor makes them
# (``_Plan.learn``); ``decode_prefix`` sets the first four itself (and ``_signed``, False)
_MESSAGE_KEYS = (
    "_header",
    "_payload",
    "_msgbuf",
    "_crc",
    "_fieldnames",
    "_type",
    "_signed",
    "_link_id",
    "_instances",
    "_instance_field",
    "_instance_offset",
)


class _Plan:
    """How pymavlink's ``decode`` turns one message type's payload into constructor arguments."""

    __slots__ = (
        "arrays",
        "bytes_idx",
        "cls",
        "csize",
        "extra",
        "learnt",
        "names",
        "orders",
        "pick",
        "template",
        "unpack",
    )

    def __init__(self, cls: Any) -> None:
        self.cls = cls
        self.extra = bytes([cls.crc_extra])
        self.unpack = cls.unpacker.unpack
        self.csize: int = cls.unpacker.size
        lengths = list(cls.lengths)
        self.orders: tuple[int, ...] | None = None
        self.arrays: tuple[tuple[int, int], ...] | None = None
        # no arrays: the fields in constructor order, picked from the unpacked tuple by one itemgetter
        self.pick: Any = None
        if sum(lengths) == len(lengths):
            self.orders = tuple(cls.orders)
            if len(self.orders) > 1:
                self.pick = operator.itemgetter(*self.orders)
        else:
            self.arrays = tuple((sum(lengths[: int(o)]), lengths[o]) for o in cls.orders)
        # which constructor arguments are bytes (NUL-stripped): fixed by the struct format, so found on
        # the first decode of the type (None until then)
        self.bytes_idx: tuple[int, ...] | None = None
        # the instance dict pymavlink's constructor plus decode leave, learnt from the first message of the type
        # (``learn``): each later one is a copy with this frame's values, without the constructor's two calls,
        # its discarded MAVLink_header and its ~20 attribute stores (None: not learnt, or the constructor does
        # something else and every message goes through it)
        self.names: tuple[str, ...] = tuple(cls.fieldnames)
        self.template: dict[str, Any] | None = None
        self.learnt = False

    def learn(self, m: Any, fields: list[Any] | tuple[Any, ...]) -> None:
        """Keep ``vars(m)`` (the first message of the type, made by the constructor from ``fields`` and completed
        as ``decode_prefix`` does) as the template, if it has exactly pymavlink's layout: the base class's
        attributes (``_MESSAGE_KEYS``, the constants as the generated constructor sets them), then the
        arguments stored as they came under the field names. Then a copy updated with a frame's values is the
        dict the constructor would make, keys in the same order; anything else keeps the constructor."""
        self.learnt = True
        cls, d = self.cls, vars(m)
        if (
            list(d) == [*_MESSAGE_KEYS, *self.names]
            and all(d[k] is f for k, f in zip(self.names, fields, strict=True))
            and d["_fieldnames"] is cls.fieldnames
            and d["_type"] == cls.msgname
            and d["_signed"] is False
            and d["_link_id"] is None
            and d["_instances"] is None
            and d["_instance_field"] == cls.instance_field
            and d["_instance_offset"] == cls.instance_offset
        ):
            self.template = dict(d)

    def fields(self, payload: bytes) -> list[Any] | tuple[Any, ...]:
        t = self.unpack(payload)
        if self.pick is not None and self.bytes_idx == ():  # the usual case: numbers only, no arrays
            return self.pick(t)  # type: ignore[no-any-return]
        if self.orders is not None:
            fields: list[Any] = [t[i] for i in self.orders]
        else:
            assert self.arrays is not None
            fields = []
            for tip, length in self.arrays:
                f = t[tip]
                fields.append(f if length == 1 or isinstance(f, bytes) else list(t[tip : tip + length]))
        idx = self.bytes_idx
        if idx is None:
            idx = self.bytes_idx = tuple(i for i, f in enumerate(fields) if isinstance(f, bytes))
        for i in idx:
            fields[i] = fields[i].rstrip(b"\x00")
        return fields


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
        if msg_id not in self._plans:
            cls = self._map.get(msg_id)
            self._plans[msg_id] = _Plan(cls) if cls is not None else None
        return self._plans[msg_id]

    def decode_prefix(self, mav: Any, data: bytes) -> tuple[list[Any], int]:
        """Decode the leading whole unsigned v2 frames of ``data``; return them and the offset it stopped at.
        Updates the parser's counters as ``parse_char`` would for those frames."""
        out: list[Any] = []
        n = len(data)
        off = 0
        header_cls = self._header_cls
        plans = self._plans
        new_object = object.__new__
        while off + 12 <= n and data[off] == _MARKER_V2:
            _, mlen, incompat, compat, seq, sysid, compid, id_low, id_high = _HEADER.unpack_from(data, off)
            end = off + mlen + 12
            if incompat != 0 or end > n:
                break
            msg_id = id_low | (id_high << 16)
            plan = plans[msg_id] if msg_id in plans else self._plan(msg_id)
            if plan is None:
                break
            body_end = end - 2
            crc = data[body_end] | (data[body_end + 1] << 8)
            if _mcrf4xx(plan.extra, _mcrf4xx(data[off + 1 : body_end], 0xFFFF)) != crc:
                break
            payload = data[off + _HEADER_LEN : body_end]
            csize = plan.csize
            if mlen < csize:
                payload += bytes(csize - mlen)
            elif mlen > csize:
                payload = payload[:csize]
            try:
                fields = plan.fields(payload)
            except Exception:  # whatever pymavlink makes of it (BAD_DATA), it makes itself
                break
            msgbuf = bytearray(data[off:end])
            template = plan.template
            if template is not None:
                # what the constructor and the stores below make (``_Plan.learn``; tests/unit/test_links_mav2_fast.py
                # compares the instance dicts, key order included)
                header = new_object(header_cls)
                header.__dict__ = {
                    "mlen": mlen,
                    "seq": seq,
                    "srcSystem": sysid,
                    "srcComponent": compid,
                    "msgId": msg_id,
                    "incompat_flags": 0,
                    "compat_flags": compat,
                }
                d = template.copy()
                d["_header"] = header
                d["_payload"] = msgbuf[_PAYLOAD_OFFSET_QUIRK:-2]
                d["_msgbuf"] = msgbuf
                d["_crc"] = crc
                d.update(zip(plan.names, fields, strict=False))  # the same length (``learn``)
                m = new_object(plan.cls)
                m.__dict__ = d
            else:
                try:
                    m = plan.cls(*fields)
                except Exception:  # whatever pymavlink makes of it (BAD_DATA), it makes itself
                    break
                m._signed = False
                m._msgbuf = msgbuf
                m._payload = msgbuf[_PAYLOAD_OFFSET_QUIRK:-2]
                m._crc = crc
                m._header = header_cls(msg_id, 0, compat, mlen, seq, sysid, compid)
                if not plan.learnt:
                    plan.learn(m, fields)
            out.append(m)
            off = end
        if out:
            mav.total_bytes_received += off
            mav.total_packets_received += len(out)
            mav.expected_length = _HEADER_LEN + 2
            mav.have_prefix_error = False
        return out, off


class SlowBudget:
    """How many bytes pymavlink's byte-by-byte parser may still take in one drain (it costs ~1 us a byte of
    garbage, the fast path ~3 us a whole frame): a flood of garbage on a link cannot stop the tick."""

    __slots__ = ("bytes_left", "refused")

    def __init__(self, bytes_left: int) -> None:
        self.bytes_left = bytes_left
        self.refused = 0  # datagrams (or their remainders) not parsed for want of budget


def parse_datagram(
    mav: Any, data: bytes, fast: FastMav2 | None, budget: SlowBudget | None = None
) -> list[tuple[Any, int]]:
    """Every frame of one datagram, in order, as (message or None for a parser exception, the parser's
    ``signing.badsig_count`` before it): the fast path for the leading frames it takes, pymavlink's
    ``parse_char`` for the rest (and for what the parser still buffers). With ``budget``, a rest longer than
    ``budget.bytes_left`` is not parsed at all (counted in ``budget.refused``)."""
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
    return parse_rest(mav, chunk, budget, out)


def parse_rest(mav: Any, chunk: bytes, budget: SlowBudget | None, out: list[tuple[Any, int]]) -> list[tuple[Any, int]]:
    """The part of ``parse_datagram`` after the fast path: ``chunk`` (what the fast path did not take) through
    pymavlink's ``parse_char``, appended to ``out``."""
    signing = mav.signing
    if budget is not None:
        if len(chunk) > budget.bytes_left:
            budget.refused += 1
            return out
        budget.bytes_left -= len(chunk)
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
