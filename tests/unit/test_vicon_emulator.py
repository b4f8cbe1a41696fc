"""The Vicon Tracker emulator's bytes and angles.

The expected datagrams are assembled here by hand (int.to_bytes and single struct doubles), and the
rotations come from this file's own rotation matrices, so neither shares code with sim/vicon.py.
"""

from __future__ import annotations

import math
import struct

import pytest

from sim.interfaces import PlantTruth
from sim.vicon import ViconEmulator, ViconEmulatorConfig, ViconObject, encode_frame

pytestmark = pytest.mark.unit

Mat = list[list[float]]


def rx(a: float) -> Mat:
    c, s = math.cos(a), math.sin(a)
    return [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]


def ry(a: float) -> Mat:
    c, s = math.cos(a), math.sin(a)
    return [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]


def rz(a: float) -> Mat:
    c, s = math.cos(a), math.sin(a)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


def mm(a: Mat, b: Mat) -> Mat:
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def quat_from_matrix(m: Mat) -> tuple[float, float, float, float]:
    """Shepperd's method, w >= 0."""
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = (0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2.0
        q = ((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s)
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2.0
        q = ((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s)
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2.0
        q = ((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def flu_room_to_frd_ned(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    # R_ned_frd = F R_room_flu F with F = diag(1, -1, -1): conjugating by a 180 deg turn about x
    return (q[0], q[1], -q[2], -q[3])


def truth(
    pos_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    rotor_angle_rad: float = 0.0,
    wing_flip_deg: float = 0.0,
) -> PlantTruth:
    return PlantTruth(
        t_s=0.0,
        pos_ned_m=pos_ned_m,
        vel_ned_m_s=(0.0, 0.0, 0.0),
        q_frd_to_ned_wxyz=q,
        rates_frd_rad_s=(0.0, 0.0, 0.0),
        rotor_angle_rad=rotor_angle_rad,
        rotor_speed_rad_s=0.0,
        rotor_accel_rad_s2=0.0,
        cb_speed_left_rad_s=0.0,
        cb_speed_right_rad_s=0.0,
        cb_thrust_left_n=0.0,
        cb_thrust_right_n=0.0,
        cb_tilt_left_deg=0.0,
        cb_tilt_right_deg=0.0,
        cop_rail_m=0.0,
        wing_flip_deg=wing_flip_deg,
        wing_latched=False,
        quad_thrust_n=(0.0, 0.0, 0.0, 0.0),
        landed=True,
        airspeed_m_s=0.0,
    )


def item_bytes(name: str, pos: tuple[float, float, float], rot: tuple[float, float, float]) -> bytes:
    out = bytes([0]) + (72).to_bytes(2, "little") + name.encode().ljust(24, b"\0")
    for v in (*pos, *rot):
        out += struct.pack("<d", v)
    return out


def decode(datagram: bytes) -> tuple[int, list[tuple[str, tuple[float, ...]]]]:
    frame = int.from_bytes(datagram[0:4], "little")
    n = datagram[4]
    items = []
    off = 5
    for _ in range(n):
        assert datagram[off] == 0
        assert int.from_bytes(datagram[off + 1 : off + 3], "little") == 72
        name = datagram[off + 3 : off + 27].split(b"\0")[0].decode()
        values = tuple(struct.unpack("<d", datagram[off + 27 + 8 * i : off + 35 + 8 * i])[0] for i in range(6))
        items.append((name, values))
        off += 75
    return frame, items


def quiet(**kw: object) -> ViconEmulatorConfig:
    return ViconEmulatorConfig(pos_noise_mm=0.0, angle_noise_rad=0.0, **kw)  # type: ignore[arg-type]


# --- byte layout ------------------------------------------------------------------------------------


def test_one_object_layout_field_by_field() -> None:
    obj = ViconObject("SPERO", (1.5, -2.25, 750.0), (0.1, 0.2, 0.3))
    [dgram] = encode_frame(0x01020304, [obj], 512)
    expected = (0x01020304).to_bytes(4, "little") + bytes([1]) + item_bytes("SPERO", obj.pos_mm, obj.euler_xyz_rad)
    assert len(dgram) == 512
    assert dgram[: len(expected)] == expected
    assert dgram[len(expected) :] == bytes(512 - len(expected))
    assert len(expected) == 5 + 75
    # field offsets
    assert dgram[5] == 0
    assert dgram[6:8] == b"\x48\x00"
    assert dgram[8:13] == b"SPERO"
    assert dgram[13:32] == bytes(19)
    assert struct.unpack("<d", dgram[32:40])[0] == 1.5
    assert struct.unpack("<d", dgram[72:80])[0] == 0.3


@pytest.mark.parametrize(("block", "per"), [(256, 3), (512, 6), (1024, 13)])
def test_padding_and_splitting_keep_one_frame_number(block: int, per: int) -> None:
    objs = [ViconObject(f"obj{i}", (float(i), 0.0, 0.0), (0.0, 0.0, 0.0)) for i in range(per + 1)]
    dgrams = encode_frame(77, objs, block)
    assert [len(d) for d in dgrams] == [block, block]
    assert [d[4] for d in dgrams] == [per, 1]
    assert [int.from_bytes(d[:4], "little") for d in dgrams] == [77, 77]
    names = [name for d in dgrams for name, _ in decode(d)[1]]
    assert names == [o.name for o in objs]
    # exactly `per` fit in one block
    assert len(encode_frame(1, objs[:per], block)) == 1


def test_23_character_name_fits_and_24_is_refused() -> None:
    name = "A" * 23
    [dgram] = encode_frame(1, [ViconObject(name, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))])
    assert dgram[8:31] == name.encode()
    assert dgram[31] == 0
    with pytest.raises(ValueError, match="name"):
        encode_frame(1, [ViconObject("A" * 24, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))])


def test_bad_block_size_is_refused() -> None:
    with pytest.raises(ValueError, match="block_size"):
        encode_frame(1, [], 300)


def test_empty_frame_is_a_header_with_zero_items() -> None:
    [dgram] = encode_frame(5, [], 256)
    assert dgram == (5).to_bytes(4, "little") + bytes([0]) + bytes(251)


# --- angles and frames --------------------------------------------------------------------------------


def test_spec_euler_example_byte_for_byte() -> None:
    m = mm(mm(rx(0.1), ry(0.2)), rz(0.3))
    q_flu = quat_from_matrix(m)
    assert q_flu == pytest.approx((0.981856, 0.064071, 0.091158, 0.153439), abs=1e-6)
    emu = ViconEmulator(quiet())
    [dgram] = emu.frame(0.0, truth(q=flu_room_to_frd_ned(q_flu)))
    _, [(name, values)] = decode(dgram)
    assert name == "SPERO"
    assert values[3:] == pytest.approx((0.1, 0.2, 0.3), abs=1e-12)
    # the datagram: header, item header, name and position byte for byte; the angles to 1e-12 rad
    expected = (1).to_bytes(4, "little") + bytes([1]) + item_bytes("SPERO", (0.0, 0.0, 0.0), (0.1, 0.2, 0.3))
    assert dgram[:56] == expected[:56]
    assert dgram[80:] == bytes(512 - 80)
    # encode_frame with the exact angles is byte-identical to the hand-built datagram
    [exact] = encode_frame(1, [ViconObject("SPERO", (0.0, 0.0, 0.0), (0.1, 0.2, 0.3))], 256)
    assert exact == expected + bytes(256 - 80)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("angle", [math.pi / 2, -math.pi / 2])
def test_quarter_turns_about_each_room_axis(axis: int, angle: float) -> None:
    m = (rx, ry, rz)[axis](angle)
    emu = ViconEmulator(quiet())
    [dgram] = emu.frame(0.0, truth(q=flu_room_to_frd_ned(quat_from_matrix(m))))
    _, [(_, values)] = decode(dgram)
    expected = [0.0, 0.0, 0.0]
    expected[axis] = angle
    assert values[3:] == pytest.approx(tuple(expected), abs=1e-9)


def test_position_goes_to_room_millimetres() -> None:
    emu = ViconEmulator(quiet())
    [dgram] = emu.frame(0.0, truth(pos_ned_m=(1.0, 2.0, -0.85)))
    _, [(_, values)] = decode(dgram)
    assert values[:3] == pytest.approx((1000.0, -2000.0, 850.0))


def test_yaw_in_ned_is_negative_room_z_rotation_and_rotor_object_adds_the_rotor_angle() -> None:
    psi, phi = 0.4, 0.7  # NED yaw (clockwise from above) and rotor angle (same sense)
    q = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    emu = ViconEmulator(quiet(rotor_name="SPERO_rotor", wing_name="SPERO_wing"))
    [dgram] = emu.frame(0.0, truth(q=q, rotor_angle_rad=phi, wing_flip_deg=90.0))
    _, items = decode(dgram)
    assert [n for n, _ in items] == ["SPERO", "SPERO_rotor", "SPERO_wing"]
    assert items[0][1][3:] == pytest.approx((0.0, 0.0, -psi), abs=1e-12)
    assert items[1][1][3:] == pytest.approx((0.0, 0.0, -(psi + phi)), abs=1e-12)
    # wing: rotor frame then the flip about the rotor's x axis (FRD +x = FLU +x)
    m = mm(rz(-(psi + phi)), rx(math.pi / 2))
    q_wing = quat_from_matrix(m)
    [d2] = ViconEmulator(quiet()).frame(0.0, truth(q=flu_room_to_frd_ned(q_wing)))
    assert items[2][1][3:] == pytest.approx(decode(d2)[1][0][1][3:], abs=1e-9)


def test_lever_arm_moves_the_marker_origin_with_the_attitude() -> None:
    psi = math.pi / 2  # nose east
    q = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    emu = ViconEmulator(quiet(lever_arm_frd_m=(0.1, 0.0, 0.0)))
    [dgram] = emu.frame(0.0, truth(q=q))
    # 0.1 m forward of the CG = 0.1 m east = -100 mm room y
    assert decode(dgram)[1][0][1][:3] == pytest.approx((0.0, -100.0, 0.0), abs=1e-9)


# --- sensor behaviour -------------------------------------------------------------------------------------


def test_frame_numbers_count_up_and_decoys_come_along_untouched() -> None:
    decoy = ViconObject("Wand", (10.0, 20.0, 30.0), (0.0, 0.0, 1.0))
    emu = ViconEmulator(quiet(decoys=(decoy,), decoys_first=True, first_frame_number=41))
    frames = [decode(emu.frame(i * 0.01, truth())[0]) for i in range(3)]
    assert [f for f, _ in frames] == [41, 42, 43]
    assert [n for n, _ in frames[0][1]] == ["Wand", "SPERO"]
    assert frames[0][1][0][1] == (10.0, 20.0, 30.0, 0.0, 0.0, 1.0)


def test_dropout_sends_the_vehicle_as_all_zeros() -> None:
    decoy = ViconObject("Wand", (10.0, 20.0, 30.0), (0.0, 0.0, 1.0))
    cfg = quiet(decoys=(decoy,), rotor_name="SPERO_rotor", dropout_windows_s=((0.05, 0.08),))
    emu = ViconEmulator(cfg)
    t = truth(pos_ned_m=(1.0, 1.0, -1.0), q=(math.cos(0.2), 0.0, 0.0, math.sin(0.2)))
    out = {round(i * 0.01, 2): decode(emu.frame(i * 0.01, t)[0])[1] for i in range(10)}
    for k, items in out.items():
        occluded = 0.05 <= k < 0.08
        for name, values in items:
            if name == "Wand":
                assert values[0] == 10.0
            elif occluded:
                assert values == (0.0,) * 6, (k, name)
            else:
                assert values[0] == pytest.approx(1000.0)
    emu.set_dropout(True)
    assert decode(emu.frame(1.0, t)[0])[1][0][1] == (0.0,) * 6
    emu.set_dropout(False)
    assert decode(emu.frame(1.01, t)[0])[1][0][1][0] == pytest.approx(1000.0)


def test_random_dropout_rate_follows_the_probability() -> None:
    emu = ViconEmulator(quiet(dropout_probability=0.2), seed=3)
    zeros = sum(
        decode(emu.frame(i * 0.01, truth(pos_ned_m=(1.0, 0.0, 0.0)))[0])[1][0][1][0] == 0.0 for i in range(2000)
    )
    assert 320 < zeros < 480


def test_frozen_frames_repeat_the_same_bytes() -> None:
    emu = ViconEmulator(ViconEmulatorConfig(freeze_windows_s=((0.03, 0.06),)), seed=1)
    out = [emu.frame(i * 0.01, truth(pos_ned_m=(0.01 * i, 0.0, 0.0)))[0] for i in range(8)]
    assert out[3] == out[2]
    assert out[4] == out[2]
    assert out[5] == out[2]
    assert out[6] != out[2]
    assert out[1] != out[2]
    assert decode(out[6])[0] == decode(out[2])[0] + 1  # the stream resumes with the next frame number


def test_frozen_values_with_counting_frame_numbers() -> None:
    emu = ViconEmulator(ViconEmulatorConfig(freeze_windows_s=((0.03, 0.06),), freeze_repeats_bytes=False), seed=1)
    out = [decode(emu.frame(i * 0.01, truth(pos_ned_m=(0.01 * i, 0.0, 0.0)))[0]) for i in range(8)]
    assert [f for f, _ in out] == list(range(1, 9))
    assert out[3][1] == out[2][1]
    assert out[5][1] == out[2][1]
    assert out[6][1] != out[2][1]


def test_latency_delays_by_whole_frames() -> None:
    emu = ViconEmulator(quiet(latency_frames=2))
    got = [emu.frame(i * 0.01, truth(pos_ned_m=(float(i), 0.0, 0.0))) for i in range(5)]
    assert got[0] == []
    assert got[1] == []
    assert [decode(g[0])[1][0][1][0] for g in got[2:]] == [0.0, 1000.0, 2000.0]


def test_jump_adds_an_offset_from_when_it_is_set() -> None:
    emu = ViconEmulator(quiet())
    t = truth(pos_ned_m=(1.0, 0.0, 0.0))
    assert decode(emu.frame(0.0, t)[0])[1][0][1][:3] == pytest.approx((1000.0, 0.0, 0.0))
    emu.set_jump((0.5, 0.25, 0.0))
    assert decode(emu.frame(0.01, t)[0])[1][0][1][:3] == pytest.approx((1500.0, -250.0, 0.0))
    emu.set_jump(None)
    assert decode(emu.frame(0.02, t)[0])[1][0][1][:3] == pytest.approx((1000.0, 0.0, 0.0))
    scheduled = ViconEmulator(quiet(jump_at_s=0.05, jump_offset_ned_m=(0.0, 0.0, -1.0)))
    zs = [decode(scheduled.frame(i * 0.01, t)[0])[1][0][1][2] for i in range(8)]
    assert zs == [0.0] * 5 + [1000.0] * 3


def test_noise_is_gaussian_sub_millimetre_and_seeded() -> None:
    cfg = ViconEmulatorConfig(pos_noise_mm=0.3, angle_noise_rad=1e-3)
    t = truth(pos_ned_m=(1.0, 0.0, 0.0))
    xs = [decode(ViconEmulator(cfg, seed=5).frame(0.0, t)[0])[1][0][1] for _ in range(2)]
    assert xs[0] == xs[1]  # same seed, same bytes
    emu = ViconEmulator(cfg, seed=5)
    samples = [decode(emu.frame(i * 0.01, t)[0])[1][0][1] for i in range(2000)]
    dx = [s[0] - 1000.0 for s in samples]
    da = [s[5] for s in samples]
    sd = math.sqrt(sum(d * d for d in dx) / len(dx))
    sa = math.sqrt(sum(a * a for a in da) / len(da))
    assert sd == pytest.approx(0.3, rel=0.1)
    assert sa == pytest.approx(1e-3, rel=0.1)
    assert abs(sum(dx) / len(dx)) < 0.03
    other = ViconEmulator(cfg, seed=6).frame(0.0, t)[0]
    assert other != ViconEmulator(cfg, seed=5).frame(0.0, t)[0]


def test_bad_config_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="latency_frames"):
        ViconEmulator(ViconEmulatorConfig(latency_frames=-1))
    with pytest.raises(ValueError, match="block_size"):
        ViconEmulator(ViconEmulatorConfig(block_size=100))


def test_ideal_mocap_link_delivers_at_capture_time_in_order() -> None:
    from sim.mocap_link import IdealMocapLink

    link = IdealMocapLink()
    link.send(0.01, [b"a", b"b"])
    link.send(0.02, [b"c"])
    assert link.arrivals_until(0.005) == []
    assert link.arrivals_until(0.01) == [(0.01, b"a"), (0.01, b"b")]
    assert link.arrivals_until(1.0) == [(0.02, b"c")]
    assert link.counters() == {"sent": 3, "delivered": 3, "dropped": 0}
