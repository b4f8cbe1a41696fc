"""links/mav2_pack.py against pymavlink's ``MAVLink.send``: for random messages of every type of the dialect
(random field values, trailing zeros, char arrays) the fast send writes the same bytes and leaves the message
(_msgbuf, _payload, _header, _crc) and the parser (seq, counters) as pymavlink does; a signed link goes
through pymavlink unchanged."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common

from spero_onboard.links.mav2_pack import FastSend
from spero_onboard.relay.messages import OdometryOut
from spero_onboard.relay.odometry import odometry_fields

pytestmark = pytest.mark.unit

CLASSES = [common.mavlink_map[k] for k in sorted(common.mavlink_map)]
FREQUENT = [common.MAVLink_odometry_message, common.MAVLink_named_value_float_message,
            common.MAVLink_command_long_message, common.MAVLink_heartbeat_message,
            common.MAVLink_statustext_message, common.MAVLink_timesync_message,
            common.MAVLink_set_gps_global_origin_message]  # fmt: skip
_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-(2**15), 2**15 - 1), "uint16_t": (0, 2**16 - 1),
        "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-(2**63), 2**63 - 1),
        "uint64_t": (0, 2**64 - 1)}  # fmt: skip


def _scalar(kind: str) -> st.SearchStrategy[Any]:
    if kind in _INT:
        lo, hi = _INT[kind]
        return st.integers(lo, hi) | st.just(0)
    if kind == "float":
        return st.floats(width=32) | st.just(0.0)
    if kind == "double":
        return st.floats() | st.just(0.0)
    raise AssertionError(kind)


@st.composite
def messages(draw: st.DrawFn) -> tuple[type, list[Any]]:
    cls = draw(st.sampled_from(FREQUENT) | st.sampled_from(CLASSES))
    values: list[Any] = []
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # wire order
    for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if kind == "char":
            values.append(draw(st.binary(max_size=max(n, 1)).map(lambda b: b.replace(b"\0", b"a"))))
        elif n:
            values.append(draw(st.lists(_scalar(kind), min_size=n, max_size=n)))
        else:
            values.append(draw(_scalar(kind)))
    return cls, values


class Capture:
    def __init__(self) -> None:
        self.out: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.out.append(bytes(buf))


def _view(msg: Any) -> tuple[object, ...]:
    return (bytes(msg._msgbuf), bytes(msg._payload), vars(msg._header), msg._crc)


def _mav(seq: int, sysid: int) -> Any:
    mav = common.MAVLink(Capture(), srcSystem=sysid, srcComponent=191)
    mav.seq = seq
    return mav


@settings(max_examples=600, deadline=None)
@given(messages(), st.integers(0, 255), st.integers(1, 255), st.integers(1, 3))
def test_same_bytes_message_and_counters_as_pymavlink(
    msg: tuple[type, list[Any]], seq: int, sysid: int, n: int
) -> None:
    cls, values = msg
    ref, new = _mav(seq, sysid), _mav(seq, sysid)
    fast = FastSend(new)
    for _ in range(n):  # the sequence number advances the same way
        a, b = cls(*values), cls(*values)
        ref.send(a)
        got = fast.send(new, b)
        assert got == ref.file.out[-1]
        assert new.file.out[-1] == ref.file.out[-1]
        assert _view(b) == _view(a)
        assert "_pack" not in vars(b)  # the message is left as pymavlink leaves it
    assert (new.seq, new.total_packets_sent, new.total_bytes_sent) == (
        ref.seq,
        ref.total_packets_sent,
        ref.total_bytes_sent,
    )


def _name(cls: type) -> str:
    return str(cls.msgname).lower()  # type: ignore[attr-defined]


@settings(max_examples=600, deadline=None)
@given(messages(), st.integers(0, 255), st.integers(1, 255), st.integers(1, 3), st.booleans())
def test_send_fields_writes_what_pymavlink_writes(
    msg: tuple[type, list[Any]], seq: int, sysid: int, n: int, defaults: bool
) -> None:
    cls, values = msg
    n_defaults = len(getattr(common.MAVLink, f"{_name(cls)}_encode").__defaults__ or ())  # what encode fills in
    if defaults and n_defaults:  # the extensions left to the encode function's defaults
        values = values[: len(values) - n_defaults]
    ref, new = _mav(seq, sysid), _mav(seq, sysid)
    fast = FastSend(new)
    for _ in range(n):
        ref.send(getattr(ref, f"{_name(cls)}_encode")(*values))
        got = fast.send_fields(new, _name(cls), tuple(values))
        assert got == ref.file.out[-1]
        assert new.file.out == ref.file.out
    assert (new.seq, new.total_packets_sent, new.total_bytes_sent) == (
        ref.seq,
        ref.total_packets_sent,
        ref.total_bytes_sent,
    )


def test_send_fields_fills_in_what_the_encode_function_does() -> None:
    ref, new = _mav(7, 1), _mav(7, 1)
    ref.send(ref.heartbeat_encode(18, 8, 0, 3, 4))  # mavlink_version=3: the encode function's, not the class's
    FastSend(new).send_fields(new, "heartbeat", (18, 8, 0, 3, 4))
    assert new.file.out == ref.file.out


def test_send_fields_refuses_what_pymavlink_refuses() -> None:
    fast = FastSend(_mav(0, 1))
    for bad in ((1, b"x"), (1, b"x", 1.0, 2), (2**32, b"x", 1.0), (1, "text", 1.0)):
        with pytest.raises((TypeError, struct.error)):
            _mav(0, 1).send(_mav(0, 1).named_value_float_encode(*bad))
        new = _mav(0, 1)
        with pytest.raises((TypeError, struct.error)):
            fast.send_fields(new, "named_value_float", bad)
        assert (new.seq, new.file.out) == (0, [])  # nothing written, the sequence not stepped


def test_odometry_as_the_relay_sends_it() -> None:
    ref, new = _mav(254, 1), _mav(254, 1)
    fast = FastSend(new)
    cov = [math.nan] + [0.0] * 20
    for i in range(3):
        args = (1000 * i, 1, 12, 1.0, -2.0, -0.5, [1.0, 0.0, 0.0, 0.0], math.nan, math.nan, math.nan,
                math.nan, math.nan, math.nan, cov, cov, i, 2, 0)  # fmt: skip
        ref.send(ref.odometry_encode(*args))
        fast.send(new, new.odometry_encode(*args))
    assert new.file.out == ref.file.out
    assert new.seq == ref.seq == 1  # wrapped
    fields = _mav(254, 1)
    for i in range(3):
        odo = OdometryOut(time_usec=1000 * i, pos_ned_m=(1.0, -2.0, -0.5), q_frd_to_ned_wxyz=(1.0, 0.0, 0.0, 0.0),
                          vel_frd_m_s=(math.nan,) * 3, pose_covariance=tuple(cov), velocity_covariance=tuple(cov),
                          reset_counter=i, quality=0, estimator_type=2, frame_id=1, child_frame_id=12)  # fmt: skip
        FastSend(fields).send_fields(fields, "odometry", odometry_fields(odo))
    assert fields.file.out == ref.file.out


def test_signed_link_uses_pymavlink() -> None:
    key = bytes(range(32))
    ref, new = _mav(0, 1), _mav(0, 1)
    for m in (ref, new):
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = 0
        m.signing.timestamp = 1000
    fast = FastSend(new)
    assert not fast.usable(new)
    ref.send(ref.heartbeat_encode(18, 8, 0, 3, 4))
    raw = fast.send(new, new.heartbeat_encode(18, 8, 0, 3, 4))
    assert raw == ref.file.out[-1]
    assert len(raw) == 12 + 9 + 13  # signed: the 13-byte signature block
    ref.send(ref.heartbeat_encode(18, 8, 0, 3, 4))
    raw = fast.send_fields(new, "heartbeat", (18, 8, 0, 3, 4))  # mavlink_version: the encode function's default
    assert raw == ref.file.out[-1]
    assert len(raw) == 12 + 9 + 13
