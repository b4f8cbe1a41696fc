"""Fuzz target: a Vicon Tracker datagram as the daemon handles it (``ViconDecoder`` + ``MocapRelay``,
tests/fuzz/mocap_check.py): only ViconDecodeError, and no impossible value in the ODOMETRY it would send."""

from __future__ import annotations

import struct
from dataclasses import replace
from functools import partial

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.vicon import ViconDecodeError, ViconDecoder
from tests.fuzz.harness import FuzzTarget
from tests.fuzz.mocap_check import check_forwarded, forwarded

CFG = MocapConfig(body="SPERO", rate_hz=100.0)
CFG_VELOCITY = replace(CFG, velocity=True)
POS_MM = (1500.0, -250.0, 1200.0)


def _item(name: bytes, pos_mm: tuple[float, float, float], rot: tuple[float, float, float]) -> bytes:
    return struct.pack("<BH", 0, 72) + name.ljust(24, b"\0") + struct.pack("<6d", *pos_mm, *rot)


def datagram(frame: int, items: list[bytes], block: int = 512) -> bytes:
    return (struct.pack("<IB", frame, len(items)) + b"".join(items)).ljust(block, b"\0")


PRIMER = [datagram(999, [_item(b"SPERO", POS_MM, (0.01, -0.02, 0.3))])]


def _seeds() -> list[bytes]:
    near = (POS_MM[0] + 3.0, POS_MM[1], POS_MM[2] - 1.0)
    return [
        datagram(1000, [_item(b"SPERO", near, (0.01, -0.02, 0.31))]),
        datagram(
            1000,
            [
                _item(b"SPERO", near, (0.01, -0.02, 0.31)),
                _item(b"SPERO_rotor", near, (0, 0, 1.0)),
                _item(b"SPERO_wing", near, (3.1, 0, 1.0)),
            ],
            block=1024,
        ),
        datagram(1000, [_item(b"wand", (1e42, 0, 0), (0, 0, 0)), _item(b"SPERO", near, (0.01, -0.02, 0.31))]),
        datagram(1000, [struct.pack("<BH", 7, 4) + b"abcd", _item(b"SPERO", near, (0, 0, 0.3))]),
        datagram(1000, [_item(b"SPERO", (1e42, 1e42, 1e42), (0.0, 0.0, 0.0))]),  # issue 14: the spoof
        datagram(1000, [_item(b"SPERO", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))]),  # occluded
    ]


def _primer_ned() -> tuple[float, float, float]:
    return (POS_MM[0] / 1e3, -POS_MM[1] / 1e3, -POS_MM[2] / 1e3)


TARGETS = [
    FuzzTarget(
        "vicon",
        _seeds,
        partial(forwarded, CFG, partial(ViconDecoder, CFG), PRIMER),
        (ViconDecodeError,),
        check_forwarded(CFG, _primer_ned()),
        max_len=2048,
    ),
    FuzzTarget(
        "vicon-velocity",
        _seeds,
        partial(forwarded, CFG_VELOCITY, partial(ViconDecoder, CFG_VELOCITY), PRIMER),
        (ViconDecodeError,),
        check_forwarded(CFG_VELOCITY, _primer_ned()),
        max_len=2048,
    ),
]
