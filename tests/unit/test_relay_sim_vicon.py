"""Cross-check with the other implementation: sim/vicon.py's encoder (written separately from the same
layout) -> this decoder -> MocapRelay gives back the NED pose the sim started from."""

from __future__ import annotations

import math

import pytest

from sim.vicon import ViconObject, encode_frame, euler_xyz_from_quat, frd_ned_to_flu_room, ned_to_room
from spero_onboard.frames.rotations import euler_to_quat, quat_angle_rad
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.vicon import FrameAssembler, decode_datagram, object_to_sample
from spero_onboard.relay import MocapRelay

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("angles", [(0.1, 0.2, 0.3), (-0.4, 0.3, 2.5), (0.0, 0.0, -math.pi / 2)])
def test_sim_encoder_round_trips_through_decoder_and_relay(angles: tuple[float, float, float]) -> None:
    q_ned = euler_to_quat(angles, "ZYX")  # some attitude of the FRD body in NED
    pos_ned = (1.25, -0.5, -1.75)
    room_q = frd_ned_to_flu_room(q_ned)
    room_pos_mm = tuple(1000.0 * v for v in ned_to_room(pos_ned))
    objects = [
        ViconObject("wand", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)),
        ViconObject("SPERO_rotor", (5.0, 6.0, 7.0), (0.0, 0.0, 1.0)),
        ViconObject("other", (8.0, 9.0, 10.0), (0.0, 0.0, 0.0)),
        ViconObject("SPERO", room_pos_mm, euler_xyz_from_quat(room_q)),  # type: ignore[arg-type]
    ]
    datagrams = encode_frame(77, objects, block_size=256)
    assert len(datagrams) == 2  # 3 objects fit a 256-byte block: one frame, two datagrams
    asm = FrameAssembler()
    samples = [
        object_to_sample(o, dg.frame_number, 0)
        for dg in map(decode_datagram, datagrams)
        for o in dg.objects
        if asm.accept(dg.frame_number, o.name)
    ]
    assert [s.body for s in samples] == ["wand", "SPERO_rotor", "other", "SPERO"]
    out = MocapRelay(MocapConfig(body="SPERO")).ingest(samples, 0)
    assert len(out) == 1
    assert out[0].pos_ned_m == pytest.approx(pos_ned, abs=1e-12)
    assert quat_angle_rad(out[0].q_frd_to_ned_wxyz, q_ned) < 1e-9
