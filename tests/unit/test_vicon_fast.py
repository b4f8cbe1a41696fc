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


WANTED = {b"SPERO": "SPERO", b"SPERO_rotor": "SPERO_rotor"}


@settings(max_examples=1500, deadline=None)
@given(datagrams(), st.booleans())
def test_fast_decode_matches_the_decoder_or_declines(data: bytes, tracked_only: bool) -> None:
    """Every object, or (as the daemon decodes) only the tracked ones, compared as bytes by both paths."""
    wanted = WANTED if tracked_only else None
    fast = decode_objects_fast(data, wanted)
    try:
        dg = decode_datagram(data, wanted)
    except ViconDecodeError:
        assert fast is None
        return
    if fast is None:
        return  # declined: the source decodes it with decode_datagram, as before
    frame, objects, untracked = fast
    assert dg.skipped_items == 0
    assert frame == dg.frame_number
    assert untracked == dg.untracked
    want = [object_to_sample(o, dg.frame_number, 123) for o in dg.objects]
    got = [_sample_xyz(o, frame, 123) for o in objects]
    assert [_key(x) for x in got] == [_key(x) for x in want]
    if wanted is not None:
        everything = decode_objects_fast(data)
        if everything is not None:  # the tracked ones are exactly those of the full decode
            assert [_key(o) for o in everything[1] if o[0] in WANTED.values()] == [_key(o) for o in objects]


def test_untracked_objects_are_not_decoded_past_their_names() -> None:
    """An untracked object with a name that is not UTF-8 and impossible values costs nothing and is counted."""
    bad = struct.pack("<BH", 0, 72) + b"\xff\xfe".ljust(24, b"\0") + struct.pack("<6d", *[math.nan] * 6)
    good = struct.pack("<BH", 0, 72) + b"SPERO".ljust(24, b"\0") + struct.pack("<6d", 1.0, 2.0, 3.0, 0, 0, 0.1)
    data = (struct.pack("<IB", 5, 3) + bad + good + bad).ljust(512, b"\0")
    with pytest.raises(ViconDecodeError, match="not UTF-8"):
        decode_datagram(data)  # every name decoded: the bad one is an error
    fast = decode_objects_fast(data, WANTED)
    assert fast is not None
    assert fast[2] == 2
    assert [o[0] for o in fast[1]] == ["SPERO"]
    assert decode_datagram(data, WANTED).untracked == 2


def test_fast_path_takes_the_usual_datagram() -> None:
    item = struct.pack("<BH", 0, 72) + b"SPERO".ljust(24, b"\0") + struct.pack("<6d", 1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    data = (struct.pack("<IB", 9, 1) + item).ljust(512, b"\0")
    fast = decode_objects_fast(data)
    assert fast is not None
    assert fast[0] == 9
    assert fast[1][0][0] == "SPERO"
    assert decode_objects_fast(data[:50]) is None  # truncated: the decoder's error names it


@settings(max_examples=1500, deadline=None)
@given(datagrams())
def test_what_the_raw_log_keeps_decodes_to_the_same_samples(data: bytes) -> None:
    """``ViconDecoder.recorded``: the datagram, or its header and tracked items only; a fresh decoder (replay's)
    gets the same samples from it, or the same error."""
    from spero_onboard.mocap.config import MocapConfig
    from spero_onboard.mocap.vicon import ViconDecoder

    cfg = MocapConfig(body="SPERO", rotor_body="SPERO_rotor", wing_body="")
    flight, replay = ViconDecoder(cfg), ViconDecoder(cfg)
    try:
        got = flight.decode(data, 5)
    except ViconDecodeError:
        with pytest.raises(ViconDecodeError):
            replay.decode(data, 5)
        return
    kept = flight.recorded(data)
    assert len(kept) <= len(data)
    assert [_key(x) for x in replay.decode(kept, 5)] == [_key(x) for x in got]


def test_untracked_objects_cost_no_raw_log_bytes() -> None:
    from spero_onboard.mocap.config import MocapConfig
    from spero_onboard.mocap.vicon import ViconDecoder

    def item(name: bytes) -> bytes:
        return struct.pack("<BH", 0, 72) + name.ljust(24, b"\0") + struct.pack("<6d", 1.0, 2.0, 3.0, 0, 0, 0.1)

    data = (struct.pack("<IB", 7, 51) + item(b"SPERO") + b"".join(item(b"decoy%d" % i) for i in range(50))).ljust(
        4096, b"\0"
    )
    dec = ViconDecoder(MocapConfig(body="SPERO"))
    assert len(dec.decode(data, 0)) == 1
    assert dec.recorded(data) == struct.pack("<IB", 7, 1) + item(b"SPERO")
