"""The Vicon source's fast path against the plain decoder: ``euler_xyz_to_quat`` is ``euler_to_quat(.., "XYZ")``
bit for bit (signed zeros included), and ``decode_objects_fast`` + ``_sample_xyz`` give the same samples as
``decode_datagram`` + ``object_to_sample`` for every datagram it takes, and decline the ones it does not
(other items, short sizes, truncation, bad names), which then go the old way."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.frames.rotations import euler_to_quat, euler_xyz_to_quat
from spero_onboard.mocap.vicon import (
    ViconDecodeError,
    _sample_xyz,
    decode_datagram,
    decode_objects_fast,
    object_to_sample,
)

pytestmark = pytest.mark.unit

angles = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -0.0, math.pi, -math.pi, 1e-300])
finite = st.floats(-1e6, 1e6) | st.sampled_from([0.0, -0.0])


def _outcome(f: Callable[[], tuple[float, float, float, float]]) -> bytes | str:
    """The quaternion's bits, or the error's text."""
    try:
        return struct.pack("<4d", *f())
    except ValueError as exc:
        return f"ValueError: {exc}"


@settings(max_examples=2000, deadline=None)
@given(angles, angles, angles)
def test_euler_xyz_bit_for_bit(a: float, b: float, c: float) -> None:
    assert _outcome(lambda: euler_xyz_to_quat(a, b, c)) == _outcome(lambda: euler_to_quat((a, b, c), "XYZ"))


@st.composite
def items(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["object"] * 6 + ["other", "short", "long", "badname"]))
    name = draw(st.sampled_from([b"SPERO", b"SPERO_rotor", b"SPERO_wing", b"wand", b"x" * 24, b""]))
    if kind == "badname":
        name = b"\xff\xfe"
    vals = draw(st.lists(finite | angles, min_size=6, max_size=6))
    if draw(st.booleans()):
        vals = [0.0] * 6  # occluded
    data = name.ljust(24, b"\0")[:24] + struct.pack("<6d", *vals)
    if kind == "other":
        return struct.pack("<BH", 7, 10) + bytes(10)
    if kind == "short":
        return struct.pack("<BH", 0, 40) + data[:40]
    if kind == "long":
        return struct.pack("<BH", 0, 80) + data + bytes(8)
    return struct.pack("<BH", 0, 72) + data


@st.composite
def datagrams(draw: st.DrawFn) -> bytes:
    parts = draw(st.lists(items(), max_size=5))
    count = len(parts) + draw(st.sampled_from([0, 0, 0, 1, -1])) if parts else draw(st.integers(0, 2))
    body = struct.pack("<IB", draw(st.integers(0, 2**32 - 1)), max(0, count)) + b"".join(parts)
    cut = draw(st.sampled_from([None, None, None, 3, len(body) - 1]))
    if cut is not None:
        body = body[: max(0, cut)]
    return body + bytes(draw(st.sampled_from([0, 0, 100])))


def _key(s: object) -> str:
    return repr(s)  # NaN-safe equality, floats by their shortest repr (which round-trips the bits)


@settings(max_examples=1500, deadline=None)
@given(datagrams())
def test_fast_decode_matches_the_decoder_or_declines(data: bytes) -> None:
    fast = decode_objects_fast(data)
    try:
        dg = decode_datagram(data)
    except ViconDecodeError:
        assert fast is None
        return
    if fast is None:
        return  # declined: the source decodes it with decode_datagram, as before
    frame, objects = fast
    assert dg.skipped_items == 0
    assert frame == dg.frame_number
    want = [object_to_sample(o, dg.frame_number, 123) for o in dg.objects]
    got = [_sample_xyz(o, frame, 123) for o in objects]
    assert [_key(x) for x in got] == [_key(x) for x in want]


def test_fast_path_takes_the_usual_datagram() -> None:
    item = struct.pack("<BH", 0, 72) + b"SPERO".ljust(24, b"\0") + struct.pack("<6d", 1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    data = (struct.pack("<IB", 9, 1) + item).ljust(512, b"\0")
    fast = decode_objects_fast(data)
    assert fast is not None
    assert fast[0] == 9
    assert fast[1][0][0] == "SPERO"
    assert decode_objects_fast(data[:50]) is None  # truncated: the decoder's error names it
