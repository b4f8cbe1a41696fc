"""Vicon Tracker object stream decoder: datagrams built by hand with struct (not with sim/vicon.py, so the
two implementations check each other)."""

from __future__ import annotations

import math
import struct

import pytest

from spero_onboard.mocap.vicon import FrameAssembler, ViconDecodeError, decode_datagram, object_to_sample

pytestmark = pytest.mark.unit


def item(name: bytes, pos_mm: tuple[float, float, float], rot: tuple[float, float, float]) -> bytes:
    data = name.ljust(24, b"\0") + struct.pack("<6d", *pos_mm, *rot)
    assert len(data) == 72
    return struct.pack("<BH", 0, 72) + data


def datagram(frame: int, items: list[bytes], block: int = 1024) -> bytes:
    body = struct.pack("<IB", frame, len(items)) + b"".join(items)
    return body.ljust(block, b"\0")


def test_several_objects_target_not_first_and_padding() -> None:
    dg = decode_datagram(
        datagram(
            4711,
            [
                item(b"wand", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)),
                item(b"SPERO", (1500.0, -250.5, 1200.0), (0.1, 0.2, 0.3)),
                item(b"SPERO_rotor", (1500.0, -250.5, 1300.0), (0.0, 0.0, 1.0)),
            ],
        )
    )
    assert dg.frame_number == 4711
    assert [o.name for o in dg.objects] == ["wand", "SPERO", "SPERO_rotor"]
    spero = dg.objects[1]
    assert spero.pos_mm == (1500.0, -250.5, 1200.0)
    assert spero.rot_rad == (0.1, 0.2, 0.3)
    s = object_to_sample(spero, dg.frame_number, 123, "XYZ")
    assert s.pos_m == pytest.approx((1.5, -0.2505, 1.2))
    assert s.q_wxyz == pytest.approx((0.981856, 0.064071, 0.091158, 0.153439), abs=1e-6)  # SPEC pin
    assert s.capture_ns == 123
    assert not s.occluded


def test_23_character_name_and_24_without_nul() -> None:
    n23 = b"ABCDEFGHIJKLMNOPQRSTUVW"
    n24 = b"ABCDEFGHIJKLMNOPQRSTUVWX"
    dg = decode_datagram(datagram(1, [item(n23, (1, 1, 1), (0, 0, 0)), item(n24, (2, 2, 2), (0, 0, 0))]))
    assert [o.name for o in dg.objects] == [n23.decode(), n24.decode()]


@pytest.mark.parametrize(
    ("rot", "expected"),
    [
        ((math.pi / 2, 0.0, 0.0), (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)),
        ((-math.pi / 2, 0.0, 0.0), (math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0)),
        ((0.0, math.pi / 2, 0.0), (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0)),
        ((0.0, -math.pi / 2, 0.0), (math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0)),
        ((0.0, 0.0, math.pi / 2), (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))),
        ((0.0, 0.0, -math.pi / 2), (math.sqrt(0.5), 0.0, 0.0, -math.sqrt(0.5))),
    ],
)
def test_plus_minus_90_deg_about_each_axis(rot: tuple[float, float, float], expected: tuple[float, ...]) -> None:
    dg = decode_datagram(datagram(9, [item(b"SPERO", (10.0, 20.0, 30.0), rot)]))
    s = object_to_sample(dg.objects[0], 9, 0)
    assert s.q_wxyz == pytest.approx(expected, abs=1e-12)


def test_occluded_object_all_zeros() -> None:
    dg = decode_datagram(datagram(3, [item(b"SPERO", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]))
    assert dg.objects[0].occluded
    assert object_to_sample(dg.objects[0], 3, 0).occluded


def test_parse_by_count_not_length_exact_and_padded() -> None:
    items = [item(b"SPERO", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))]
    exact = datagram(5, items, block=0)
    assert len(exact) == 5 + 75
    assert decode_datagram(exact).objects == decode_datagram(datagram(5, items, block=512)).objects
    # padding that looks like more items is ignored: the count says one
    junk = exact + item(b"GHOST", (9.0, 9.0, 9.0), (0.0, 0.0, 0.0))
    assert [o.name for o in decode_datagram(junk).objects] == ["SPERO"]


def test_larger_item_size_and_unknown_item_type_are_skipped_by_size() -> None:
    big = struct.pack("<BH", 0, 80) + b"SPERO".ljust(24, b"\0") + struct.pack("<6d", 1, 2, 3, 0, 0, 0) + b"\x07" * 8
    other = struct.pack("<BH", 5, 4) + b"abcd"
    tail = item(b"wand", (4.0, 5.0, 6.0), (0.0, 0.0, 0.0))
    dg = decode_datagram(struct.pack("<IB", 77, 3) + big + other + tail)
    assert [o.name for o in dg.objects] == ["SPERO", "wand"]
    assert dg.objects[1].pos_mm == (4.0, 5.0, 6.0)
    assert dg.skipped_items == 1


def test_truncated_datagrams_raise_named_errors() -> None:
    full = datagram(8, [item(b"SPERO", (1, 2, 3), (0, 0, 0)), item(b"wand", (1, 2, 3), (0, 0, 0))], block=0)
    with pytest.raises(ViconDecodeError, match="item 2 of 2 truncated"):
        decode_datagram(full[:-1])
    with pytest.raises(ViconDecodeError, match="item 2 of 2 truncated"):
        decode_datagram(full[: 5 + 75 + 2])  # half an item header
    with pytest.raises(ViconDecodeError, match="header"):
        decode_datagram(b"\x01\x00\x00")
    short = struct.pack("<IB", 1, 1) + struct.pack("<BH", 0, 40) + b"\0" * 40
    with pytest.raises(ViconDecodeError, match="object data size 40"):
        decode_datagram(short)


def test_garbage_raises_not_crashes() -> None:
    import random

    rng = random.Random(4)
    errors = 0
    for _ in range(500):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200)))
        try:
            decode_datagram(data)
        except ViconDecodeError:
            errors += 1
    assert errors > 400  # random bytes declare items they do not hold


def test_two_datagrams_of_one_frame_merge_and_duplicates_drop() -> None:
    a = decode_datagram(datagram(100, [item(b"SPERO", (1, 2, 3), (0, 0, 0))]))
    b = decode_datagram(datagram(100, [item(b"SPERO_rotor", (1, 2, 4), (0, 0, 1))]))
    asm = FrameAssembler()
    got = [(dg.frame_number, o.name) for dg in (a, b, a) for o in dg.objects if asm.accept(dg.frame_number, o.name)]
    assert got == [(100, "SPERO"), (100, "SPERO_rotor")]
    assert asm.duplicates == 1
    assert asm.accept(101, "SPERO")
