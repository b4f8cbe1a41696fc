"""Fuzz target: a NatNet datagram as the daemon handles it (``NatNetDecoder`` with the real Motive 2.1 server
info and model definitions already read, + ``MocapRelay``, tests/fuzz/mocap_check.py): only
NatNetDecodeError, and no impossible value in the ODOMETRY it would send. Seeds: the real NatNet 3.0 captures
(tests/data/natnet) and frames built from them."""

from __future__ import annotations

import struct
from functools import partial
from pathlib import Path

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.natnet import NatNetDecodeError, split_message
from spero_onboard.mocap.natnet_source import NatNetDecoder
from tests.fuzz.harness import FuzzTarget
from tests.fuzz.mocap_check import check_forwarded, forwarded

DATA = Path(__file__).resolve().parents[1] / "data" / "natnet"
CFG = MocapConfig(body="RaceQuad", source="natnet", listen="127.0.0.1:1510", rate_hz=100.0, natnet_up_axis="y")
RB = struct.Struct("<i3f4ffh")


def _raw(name: str) -> bytes:
    return (DATA / name).read_bytes()


def _frame(frame_number: int, dy: float) -> bytes:
    """The captured frame with its frame number and the rigid body moved ``dy`` m up (Motive's y)."""
    data = bytearray(_raw("mocapframe_packet_v3.bin"))
    struct.pack_into("<i", data, 4, frame_number)
    rb_at = data.index(struct.pack("<i", 2), 4 + 4 + 8)  # rigid body id 2 after the (empty) marker sets
    vals = list(RB.unpack_from(data, rb_at))
    vals[2] += dy
    RB.pack_into(data, rb_at, *vals)
    return bytes(data)


PRIMER = [_raw("serverinfo_packet_v3.bin"), _raw("modeldef_packet_v3.bin"), _frame(162733, 0.0)]


def _seeds() -> list[bytes]:
    return [
        _frame(162734, 0.001),
        _frame(162734, 1e38),
        _raw("modeldef_packet_v3.bin"),
        _raw("serverinfo_packet_v3.bin"),
        _frame(170000, 0.5),
    ]


def _primer_ned() -> tuple[float, float, float]:
    dec = NatNetDecoder(CFG)
    (sample,) = [s for p in PRIMER for s in dec.decode(p, 0)]
    x, y, z = sample.pos_m
    return (x, -y, -z)


assert split_message(PRIMER[2])[0] == 7
TARGETS = [
    FuzzTarget(
        "natnet",
        _seeds,
        partial(forwarded, CFG, partial(NatNetDecoder, CFG), PRIMER),
        (NatNetDecodeError,),
        check_forwarded(CFG, _primer_ned()),
        max_len=4096,
    ),
]
