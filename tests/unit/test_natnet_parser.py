"""NatNet decoder: the real NatNet 3.0 captures (tests/data/natnet, from python_natnet, BSD-3-Clause) decode
to exactly the values of their README; a NatNet 4.1 and a 4.0 frame built here by hand with struct."""

from __future__ import annotations

import contextlib
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.natnet import (
    NAT_FRAMEOFDATA,
    NAT_MODELDEF,
    NAT_SERVERINFO,
    NatNetDecodeError,
    RigidBody,
    connect_request,
    decode_frame,
    decode_model_defs,
    decode_server_info,
    split_message,
)
from spero_onboard.mocap.natnet_source import wire_to_room

pytestmark = pytest.mark.unit

DATA = Path(__file__).resolve().parents[1] / "data" / "natnet"


def load(name: str) -> tuple[int, bytes]:
    return split_message((DATA / name).read_bytes())


def same(value: float, printed: str) -> bool:
    """``value`` printed with the README's decimals is the README's text, character for character."""
    decimals = len(printed.split(".")[1])
    return f"{value:.{decimals}f}" == printed


def same_all(values: tuple[float, ...], printed: tuple[str, ...]) -> bool:
    return len(values) == len(printed) and all(same(v, p) for v, p in zip(values, printed, strict=True))


def test_server_info_capture() -> None:
    msg_id, payload = load("serverinfo_packet_v3.bin")
    assert msg_id == NAT_SERVERINFO
    si = decode_server_info(payload)
    assert si.app_name == "Motive"
    assert si.app_version[:2] == (2, 1)
    assert si.version == (3, 0)
    assert si.data_port == 1511


def test_model_defs_capture() -> None:
    msg_id, payload = load("modeldef_packet_v3.bin")
    assert msg_id == NAT_MODELDEF
    defs = decode_model_defs(payload, (3, 0))
    assert len(defs.rigid_bodies) == 1
    rb = defs.rigid_bodies[0]
    assert (rb.name, rb.id, rb.parent_id, rb.marker_count) == ("RaceQuad", 2, -1, 5)
    assert [name for name, _ in defs.marker_sets] == ["RaceQuad", "all"]
    assert defs.names_by_id() == {2: "RaceQuad"}


def test_frame_capture_exact_values() -> None:
    msg_id, payload = load("mocapframe_packet_v3.bin")
    assert msg_id == NAT_FRAMEOFDATA
    f = decode_frame(payload, (3, 0))
    assert f.frame_number == 162734
    assert (f.marker_set_count, f.skeleton_count, f.force_plate_count, f.device_count) == (0, 0, 0, 0)
    assert len(f.rigid_bodies) == 1
    rb = f.rigid_bodies[0]
    assert rb.id == 2
    assert same_all(rb.pos_m, ("0.1744466", "1.4471314", "-0.7343040"))
    assert same_all(rb.q_xyzw, ("-0.05459423", "0.5099482", "0.04370357", "-0.8573577"))
    assert same(rb.mean_error_m, "0.0005152203")
    assert rb.tracking_valid
    assert len(f.labeled_markers) == 6
    m = f.labeled_markers[0]
    assert (m.model_id, m.marker_id) == (2, 1)
    assert same_all(m.pos_m, ("0.1272162", "1.5050275", "-0.8858284"))
    assert same(m.size_m, "0.02143982")
    assert not m.occluded
    assert same(f.timestamp_s, "1356.117")
    assert (f.stamp_camera_mid_exposure, f.stamp_data_received, f.stamp_transmit) == (
        1416497730518,
        1416497745808,
        1416497748722,
    )


def test_truncated_capture_raises_named_error() -> None:
    _, payload = load("mocapframe_packet_v3.bin")
    for cut in (3, 20, 90, 200, len(payload) - 7):
        with pytest.raises(NatNetDecodeError, match=r"truncated|runs past"):
            decode_frame(payload[:cut], (3, 0))
    data = (DATA / "mocapframe_packet_v3.bin").read_bytes()
    with pytest.raises(NatNetDecodeError, match="declares"):
        split_message(data[:100])


def frame_v4(version: tuple[int, int], sized: bool) -> bytes:
    """A NatNet 4.x frame by hand: one marker set, two rigid bodies (target second), one skeleton,
    one labeled marker, one asset section (4.1), suffix with precision timestamp."""

    def sec(count: int, data: bytes) -> bytes:
        return struct.pack("<i", count) + (struct.pack("<i", len(data)) if sized else b"") + data

    ms = b"all\0" + struct.pack("<i", 1) + struct.pack("<3f", 1, 2, 3)
    rb1 = struct.pack("<i3f4ffh", 7, 0.5, 0.6, 0.7, 0.0, 0.0, 0.0, 1.0, 0.001, 1)
    rb2 = struct.pack("<i3f4ffh", 3, 1.25, 1.5, -2.0, 0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0002, 1)
    skel = struct.pack("<ii", 9, 1) + struct.pack("<i3f4ffh", 0x90001, 0, 0, 0, 0, 0, 0, 1, 0, 1)
    lm = struct.pack("<i3ffhf", (3 << 16) | 2, 1.0, 1.1, 1.2, 0.014, 0x01, 0.0003)
    p = struct.pack("<i", 555)
    p += sec(1, ms) + sec(0, b"") + sec(2, rb1 + rb2) + sec(1, skel)
    if sized:
        p += sec(1, b"\xaa" * 17)  # an asset we do not decode: skipped by its size
    p += sec(1, lm) + sec(0, b"") + sec(0, b"")
    p += struct.pack("<IIdQQQII", 1, 2, 12.5, 10, 20, 30, 12, 5) + struct.pack("<hi", 0x02, 0)
    return p


@pytest.mark.parametrize(("version", "sized"), [((4, 1), True), ((4, 0), False)])
def test_natnet4_frame(version: tuple[int, int], sized: bool) -> None:
    f = decode_frame(frame_v4(version, sized), version)
    assert f.frame_number == 555
    assert [rb.id for rb in f.rigid_bodies] == [7, 3]
    rb = f.rigid_bodies[1]
    assert rb.pos_m == (1.25, 1.5, -2.0)
    assert rb.q_xyzw == pytest.approx((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))
    assert f.skeleton_count == 1
    lm = f.labeled_markers[0]
    assert (lm.model_id, lm.marker_id, lm.occluded) == (3, 2, True)
    assert f.timestamp_s == 12.5
    assert f.stamp_transmit == 30
    assert f.tracked_models_changed


@pytest.mark.parametrize(("version", "sized", "ids"), [((3, 0), None, {2}), ((3, 0), None, set()),
                                                        ((4, 1), True, {3}), ((4, 0), False, {7, 3})])  # fmt: skip
def test_tracked_only_decode_is_the_full_decode_filtered(
    version: tuple[int, int], sized: bool | None, ids: set[int]
) -> None:
    """The daemon decodes only the tracked rigid bodies past their ids and skips the labeled markers by size:
    the same bodies, stamps and flags as the full decode, and the same errors at every truncation."""
    payload = load("mocapframe_packet_v3.bin")[1] if sized is None else frame_v4(version, sized)
    full = decode_frame(payload, version)
    part = decode_frame(payload, version, ids, labeled_markers=False)
    assert part.rigid_bodies == tuple(rb for rb in full.rigid_bodies if rb.id in ids)
    assert part.skipped_ids == tuple(rb.id for rb in full.rigid_bodies if rb.id not in ids)
    assert part.labeled_markers == ()
    same_fields = (
        "frame_number",
        "stamp_camera_mid_exposure",
        "stamp_transmit",
        "tracked_models_changed",
        "timestamp_s",
    )
    assert [getattr(part, k) for k in same_fields] == [getattr(full, k) for k in same_fields]

    def fails(*args: object) -> bool:
        try:
            decode_frame(*args)  # type: ignore[arg-type]
        except NatNetDecodeError:
            return True
        return False

    outcomes = [
        (fails(payload[:cut], version), fails(payload[:cut], version, ids, False)) for cut in range(len(payload))
    ]
    assert all(a == b for a, b in outcomes)
    assert outcomes[0] == (True, True)


def test_natnet41_section_size_mismatch_is_an_error() -> None:
    good = frame_v4((4, 1), True)
    # corrupt the rigid body section's size field: frame number 4, marker sets 8+len(ms), legacy 8
    off = 4 + 8 + len(b"all\0") + 4 + 12 + 8 + 4
    bad = good[:off] + struct.pack("<i", 99) + good[off + 4 :]
    with pytest.raises(NatNetDecodeError, match="rigid bodies used"):
        decode_frame(bad, (4, 1))


def test_natnet41_model_defs_skip_unknown_types_by_size() -> None:
    rb = b"SPERO\0" + struct.pack("<ii3f", 4, -1, 0, 0, 0) + struct.pack("<i", 1) + struct.pack("<3fi", 0, 0, 0, 0)
    rb += b"m1\0"
    cam = b"cam\0" + struct.pack("<3f4f", 0, 0, 0, 0, 0, 0, 1)
    payload = struct.pack("<i", 2) + struct.pack("<ii", 5, len(cam)) + cam + struct.pack("<ii", 1, len(rb)) + rb
    defs = decode_model_defs(payload, (4, 1))
    assert defs.names_by_id() == {4: "SPERO"}
    assert defs.other_count == 1
    with pytest.raises(NatNetDecodeError, match="cannot be skipped"):
        decode_model_defs(struct.pack("<i", 1) + struct.pack("<i", 5) + cam, (3, 0))


def test_old_versions_are_refused() -> None:
    with pytest.raises(NatNetDecodeError, match="not supported"):
        decode_frame(b"\0" * 64, (2, 10))


def test_garbage_never_escapes_as_another_exception() -> None:
    import random

    rng = random.Random(7)
    for _ in range(300):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))
        for v in ((3, 0), (4, 1)):
            with contextlib.suppress(NatNetDecodeError):
                decode_frame(data, v)


def test_connect_request_layout() -> None:
    req = connect_request((4, 1, 0, 0))
    assert struct.unpack_from("<HH", req) == (0, 271)
    assert req[4:8] == b"Ping"
    assert req[4 + 265 : 4 + 269] == bytes((4, 1, 0, 0))


def rx90() -> np.ndarray:
    return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def mat(q: tuple[float, float, float, float]) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_y_up_to_room_is_rotation_about_x() -> None:
    q_xyzw = (0.1, 0.5, -0.3, 0.8)
    n = math.sqrt(sum(v * v for v in q_xyzw))
    q_xyzw = tuple(v / n for v in q_xyzw)  # type: ignore[assignment]
    pos, q = wire_to_room((1.0, 2.0, 3.0), q_xyzw, "y")  # type: ignore[arg-type]
    c = rx90()
    np.testing.assert_allclose(pos, c @ np.array([1.0, 2.0, 3.0]))
    r_wire = mat((q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]))
    np.testing.assert_allclose(mat(q), c @ r_wire @ c.T, atol=1e-12)
    assert wire_to_room((1.0, 2.0, 3.0), q_xyzw, "z") == ((1.0, 2.0, 3.0), (q_xyzw[3], *q_xyzw[:3]))  # type: ignore[arg-type]


def test_quality_and_occlusion_mapping() -> None:
    from spero_onboard.mocap.natnet_source import NatNetDecoder

    cfg = MocapConfig(body="RaceQuad", source="natnet", listen="127.0.0.1:9", natnet_up_axis="z")
    src = NatNetDecoder(cfg)  # the decoder is pure: no sockets
    s = src.to_sample(RigidBody(2, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), 0.001, True), "RaceQuad", 5, 9)
    assert s.quality == pytest.approx(0.8)
    assert not s.occluded
    s = src.to_sample(RigidBody(2, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0), 0.02, False), "RaceQuad", 5, 9)
    assert s.quality == 0.0
    assert s.occluded


@pytest.mark.parametrize("up", ["y", "z"])
def test_sim_room_to_wire_inverts_wire_to_room(up: str) -> None:
    from sim.natnet import room_to_wire

    q = (0.8, 0.1, -0.3, 0.5)
    n = math.sqrt(sum(v * v for v in q))
    q = tuple(v / n for v in q)  # type: ignore[assignment]
    pos, qw = room_to_wire((1.0, 2.0, 3.0), q, up)  # type: ignore[arg-type]
    back_pos, back_q = wire_to_room(pos, qw, up)
    assert back_pos == pytest.approx((1.0, 2.0, 3.0))
    assert back_q == pytest.approx(q)


def test_capture_latency_from_the_real_frame_stamps() -> None:
    from dataclasses import replace

    from spero_onboard.mocap.natnet_source import NatNetDecoder

    _, si_payload = load("serverinfo_packet_v3.bin")
    _, frame_payload = load("mocapframe_packet_v3.bin")
    cfg = MocapConfig(body="RaceQuad", source="natnet", listen="127.0.0.1:9")
    src = NatNetDecoder(cfg)  # the stamp arithmetic only, no sockets
    src.server_info = decode_server_info(si_payload)
    frame = decode_frame(frame_payload, (3, 0))
    # (1416497748722 - 1416497730518) ticks at 3312787 Hz = 5.495 ms
    assert src.server_latency_ns(frame) == round((1416497748722 - 1416497730518) * 1e9 / 3312787)
    assert 5_400_000 < src.server_latency_ns(frame) < 5_600_000
    off = NatNetDecoder(replace(cfg, natnet_use_stamps=False))
    off.server_info = src.server_info
    assert off.server_latency_ns(frame) == 0
