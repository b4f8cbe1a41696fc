"""links/mav2_fast.py against pymavlink's own parser: over random datagrams (whole frames of every message
type of the dialect, truncated payloads, broken CRCs, garbage, v1 frames, signed flags, frames split
across datagrams) the fast path gives the same messages (class, fields, raw bytes, header), the same
BAD_DATA and exceptions, and leaves the parser in the same state."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import math
import random
from typing import Any

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common

from spero_onboard.links.mav2_fast import FastMav2, parse_datagram

pytestmark = pytest.mark.unit

IDS = sorted(common.mavlink_map)
FREQUENT = [0, 30, 32, 111, 339, 1, 147, 65, 245, 253, 77, 24, 148]  # the boards' usual stream


def _frame(msg_id: int, payload: bytes, header: tuple[int, int, int, int]) -> bytes:
    """A v2 frame as a sender would build it (trailing zeros cut), with the right CRC."""
    seq, sysid, compid, compat = header
    cls = common.mavlink_map[msg_id]
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:
        plen -= 1
    body = bytes([plen, 0, compat, seq, sysid, compid, msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16])
    body += payload[:plen]
    crc = common.x25crc(body + bytes([cls.crc_extra])).crc
    return b"\xfd" + body + crc.to_bytes(2, "little")


@st.composite
def frames(draw: st.DrawFn) -> bytes:
    msg_id = draw(st.sampled_from(FREQUENT) | st.sampled_from(IDS))
    size = common.mavlink_map[msg_id].unpacker.size
    payload = draw(st.binary(min_size=size, max_size=size))
    frame = _frame(
        msg_id,
        payload,
        (
            draw(st.integers(0, 255)),
            draw(st.integers(1, 255)),
            draw(st.integers(0, 255)),
            draw(st.sampled_from([0, 0, 0, 1, 0x80])),
        ),
    )
    mangle = draw(st.sampled_from(["none"] * 6 + ["crc", "byte", "cut", "signed_flag", "bad_flag", "v1", "junk"]))
    b = bytearray(frame)
    if mangle == "crc":
        b[-1] ^= 0x5A
    elif mangle == "byte":
        b[draw(st.integers(0, len(b) - 1))] ^= draw(st.integers(1, 255))
    elif mangle == "cut":
        b = b[: draw(st.integers(0, len(b) - 1))]
    elif mangle == "signed_flag":
        b[2] = 1
    elif mangle == "bad_flag":
        b[2] = draw(st.integers(2, 255))
    elif mangle == "v1":
        b[0] = 0xFE
    elif mangle == "junk":
        b = bytearray(draw(st.binary(min_size=1, max_size=20))) + b
    return bytes(b)


def _state(mav: Any) -> tuple[object, ...]:
    return (
        bytes(mav.buf[mav.buf_index :]),
        mav.expected_length,
        mav.have_prefix_error,
        mav.total_bytes_received,
        mav.total_packets_received,
        mav.total_receive_errors,
        mav.signing.badsig_count,
    )


def _describe(item: tuple[Any, int]) -> tuple[object, ...]:
    msg, badsig = item
    if msg is None:
        return ("exception", badsig)
    fields = {k: v for k, v in vars(msg).items() if k != "_header"}
    # NaN != NaN: compare floats by their text (the bits are checked through _msgbuf and the fields' repr)
    norm = {k: (repr(v) if isinstance(v, float) and math.isnan(v) else v) for k, v in fields.items()}
    return (type(msg).__name__, repr(sorted(norm.items())), vars(msg.get_header()), badsig)


def _both(datagrams: list[bytes]) -> tuple[list[object], list[object], Any, Any]:
    ref = common.MAVLink(None, srcSystem=0, srcComponent=191)
    new = common.MAVLink(None, srcSystem=0, srcComponent=191)
    ref.robust_parsing = new.robust_parsing = True
    fast = FastMav2(new)
    got_ref: list[object] = []
    got_new: list[object] = []
    for d in datagrams:
        got_ref.append([_describe(x) for x in parse_datagram(ref, d, None)])
        got_new.append([_describe(x) for x in parse_datagram(new, d, fast)])
        assert _state(new) == _state(ref)
    return got_ref, got_new, ref, new


@settings(max_examples=400, deadline=None)
@given(st.lists(st.lists(frames(), min_size=1, max_size=5).map(b"".join), min_size=1, max_size=4))
def test_same_messages_and_parser_state_as_pymavlink(datagrams: list[bytes]) -> None:
    got_ref, got_new, _, _ = _both(datagrams)
    assert got_new == got_ref


@settings(max_examples=100, deadline=None)
@given(st.lists(frames(), min_size=2, max_size=6).map(b"".join), st.data())
def test_frames_split_across_datagrams(stream: bytes, data: st.DataObject) -> None:
    assume(len(stream) >= 2)
    cuts = sorted(data.draw(st.lists(st.integers(1, len(stream) - 1), max_size=3, unique=True)))
    parts = [stream[a:b] for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True)]
    got_ref, got_new, _, _ = _both(parts)
    assert got_new == got_ref


def test_encoded_messages_decode_to_equal_fields_and_bytes() -> None:
    """Real encoder output (the boards' types, NaN and truncated payloads included) through the fast path."""
    tx = common.MAVLink(None, srcSystem=1, srcComponent=1)
    rng = random.Random(3)
    msgs = [
        tx.attitude_encode(1234, 0.1, -0.2, math.nan, 0.0, 0.0, 1.5),
        tx.local_position_ned_encode(99, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0),
        tx.heartbeat_encode(2, 12, 0x81, 0x60000, 4),
        tx.timesync_encode(0, rng.getrandbits(63)),
        tx.statustext_encode(4, b"hello world", 7, 0),
        tx.rc_channels_encode(5, 18, *[1500 + i for i in range(18)], 200),
        tx.extended_sys_state_encode(3, 1),
        tx.raw_rpm_encode(1, 812.5),
        tx.battery_status_encode(0, 1, 1, 2500, [16000] * 10, -1, -1, -1, 80),
        tx.named_value_float_encode(7, b"x", 0.0),
        tx.param_value_encode(b"MPC_XY_P", 0.95, 9, 1000, 3),
    ]
    wire = b"".join(m.pack(tx) for m in msgs)
    got_ref, got_new, _, new = _both([wire])
    assert got_new == got_ref
    assert [d[0] for d in got_new[0]] == [type(m).__name__ for m in msgs]  # type: ignore[index]
    assert new.total_receive_errors == 0
    probe = common.MAVLink(None)
    taken, off = FastMav2(probe).decode_prefix(probe, wire)
    assert off == len(wire)  # the fast path itself took every frame
    assert len(taken) == len(msgs)


def test_fast_path_off_with_a_signing_key_or_bytes_in_the_buffer() -> None:
    mav = common.MAVLink(None, srcSystem=0, srcComponent=191)
    fast = FastMav2(mav)
    assert fast.usable(mav)
    mav.parse_char(b"\xfd\x09")  # half a frame buffered
    assert not fast.usable(mav)
    other = common.MAVLink(None)
    other.signing.secret_key = bytes(32)
    assert not FastMav2(other).usable(other)


def _ordered(msg: Any) -> list[tuple[str, object]]:
    """A message's instance dict in its order (the header's too), NaN by its text: what ``vars`` and ``repr``
    of pymavlink's own message would show, key order included."""
    out: list[tuple[str, object]] = []
    for k, v in vars(msg).items():
        if k == "_header":
            v = list(vars(v).items())
        elif isinstance(v, float) and math.isnan(v):
            v = repr(v)
        elif isinstance(v, list):
            v = [repr(x) if isinstance(x, float) and math.isnan(x) else x for x in v]
        out.append((k, v))
    return out


# one FastMav2 for every example, so the types' templates (``_Plan.learn``) are learnt by the first frame of
# each type and every later frame of it is built from the template
_SHARED = FastMav2(common.MAVLink(None))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(frames(), min_size=1, max_size=6).map(b"".join), min_size=1, max_size=4))
def test_templated_messages_are_the_constructors_dicts_in_order(datagrams: list[bytes]) -> None:
    """Messages built from a learnt template against pymavlink's own, each datagram twice (so the first frame
    of a type learns and the next is templated), compared after all are decoded (a template shared
    between messages would show in the earlier ones)."""
    ref = common.MAVLink(None, srcSystem=0, srcComponent=191)
    new = common.MAVLink(None, srcSystem=0, srcComponent=191)
    ref.robust_parsing = new.robust_parsing = True
    got_ref: list[tuple[Any, int]] = []
    got_new: list[tuple[Any, int]] = []
    for d in [*datagrams, *datagrams]:
        got_ref += parse_datagram(ref, d, None)
        got_new += parse_datagram(new, d, _SHARED)
        assert _state(new) == _state(ref)
    assert [(type(m), _ordered(m) if m is not None else None, b) for m, b in got_new] == [
        (type(m), _ordered(m) if m is not None else None, b) for m, b in got_ref
    ]


def test_every_type_templated_like_its_constructor() -> None:
    """Each message type of the dialect, two frames of random payload: the second (templated, when the type's
    layout is pymavlink's usual one) has the instance dict the constructor gives, in order; the boards' usual
    stream's types are all templated."""
    rng = random.Random(7)
    fast = FastMav2(common.MAVLink(None))
    templated = 0
    for msg_id in IDS:
        size = common.mavlink_map[msg_id].unpacker.size
        wire = [_frame(msg_id, rng.randbytes(size), (i, 1, 1, 0)) for i in range(2)]
        ref = common.MAVLink(None)
        ref.robust_parsing = True
        want = [m for w in wire for m, _ in parse_datagram(ref, w, None)]
        probe = common.MAVLink(None)
        got, off = fast.decode_prefix(probe, b"".join(wire))
        if off != sum(map(len, wire)):
            continue  # a payload pymavlink's constructor refuses: the fast path stops there, as checked above
        assert [_ordered(m) for m in got] == [_ordered(m) for m in want], common.mavlink_map[msg_id].msgname
        assert type(got[1]) is type(want[1])
        templated += fast._plans[msg_id].template is not None  # type: ignore[union-attr]
    assert templated > len(IDS) * 0.8  # most of the dialect's types take the template
    plans = fast._plans
    assert all(
        plans[i] is not None and plans[i].template is not None for i in (0, 1, 30, 32, 65, 77, 111, 147, 245, 339)
    )
    # a char[] field: the constructor keeps the raw bytes and stores the text itself (``_param_id_raw``), so it
    # is no template of the usual layout and those types keep the constructor
    p22 = plans[22]
    assert p22 is not None
    assert p22.template is None


def test_a_constructor_of_another_layout_is_never_templated() -> None:
    """A message class whose constructor stores something more (or under another order) keeps the constructor."""
    from spero_onboard.links.mav2_fast import _Plan

    class Odd(common.MAVLink_attitude_message):
        def __init__(self, *args: Any) -> None:
            super().__init__(*args)
            self.extra = 1

    plan = _Plan(Odd)
    fields = (1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    m = Odd(*fields)
    m._signed = False
    plan.learn(m, fields)
    assert plan.learnt
    assert plan.template is None
    good = _Plan(common.MAVLink_attitude_message)
    m2 = common.MAVLink_attitude_message(*fields)
    m2._signed = False
    good.learn(m2, fields)
    assert good.template is not None
