"""Frames: Euler conventions and the room-to-NED transform against independent numpy rotation matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spero_onboard.frames.rotations import (
    euler_to_quat,
    quat_angle_rad,
    quat_mul,
    quat_normalise,
    quat_rotate,
    quat_to_euler_rpy,
    yaw_rad,
)
from spero_onboard.frames.transforms import apply_lever_arm, room_to_ned, vector_ned_to_frd

pytestmark = pytest.mark.unit


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def mat_of(q: tuple[float, float, float, float]) -> np.ndarray:
    """Rotation matrix of a unit quaternion, by applying it to the basis vectors."""
    cols = [quat_rotate(q, e) for e in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))]
    return np.array(cols).T


ANGLES = [(0.1, 0.2, 0.3), (-1.2, 0.7, 2.9), (0.0, math.pi / 2, 0.0), (2.0, -1.4, -0.3)]


def test_spec_pinned_example() -> None:
    q = euler_to_quat((0.1, 0.2, 0.3), "XYZ")
    assert q == pytest.approx((0.981856, 0.064071, 0.091158, 0.153439), abs=1e-6)


@pytest.mark.parametrize("angles", ANGLES)
def test_intrinsic_xyz_is_rx_ry_rz(angles: tuple[float, float, float]) -> None:
    a, b, c = angles
    np.testing.assert_allclose(mat_of(euler_to_quat(angles, "XYZ")), rx(a) @ ry(b) @ rz(c), atol=1e-12)


@pytest.mark.parametrize("angles", ANGLES)
def test_extrinsic_xyz_is_rz_ry_rx(angles: tuple[float, float, float]) -> None:
    a, b, c = angles
    np.testing.assert_allclose(mat_of(euler_to_quat(angles, "xyz")), rz(c) @ ry(b) @ rx(a), atol=1e-12)


@pytest.mark.parametrize("angles", ANGLES)
def test_intrinsic_zyx(angles: tuple[float, float, float]) -> None:
    a, b, c = angles
    np.testing.assert_allclose(mat_of(euler_to_quat(angles, "ZYX")), rz(a) @ ry(b) @ rx(c), atol=1e-12)


def test_bad_convention_raises() -> None:
    with pytest.raises(ValueError, match="convention"):
        euler_to_quat((0.0, 0.0, 0.0), "XyZ")


T_FLU = np.diag([1.0, -1.0, -1.0])  # room FLU -> NED (x north), and body FRD -> FLU
T_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU -> NED


@pytest.mark.parametrize("world", ["flu", "enu"])
@pytest.mark.parametrize("angles", ANGLES)
def test_room_to_ned_matches_matrices(world: str, angles: tuple[float, float, float]) -> None:
    a, b, c = angles
    r_room_body = rx(a) @ ry(b) @ rz(c)  # body FLU -> room
    pos_room = np.array([1.5, -0.4, 2.25])
    t_world = T_FLU if world == "flu" else T_ENU
    r_ned_frd = t_world @ r_room_body @ T_FLU  # body FRD -> body FLU -> room -> NED
    pos_ned, q = room_to_ned(tuple(pos_room), euler_to_quat(angles, "XYZ"), world)  # type: ignore[arg-type]
    np.testing.assert_allclose(pos_ned, t_world @ pos_room, atol=1e-12)
    assert abs(math.sqrt(sum(v * v for v in q)) - 1.0) < 1e-12
    np.testing.assert_allclose(mat_of(q), r_ned_frd, atol=1e-12)


def test_room_to_ned_spec_formulas() -> None:
    q = (0.5, 0.1, 0.2, 0.3)
    assert room_to_ned((1.0, 2.0, 3.0), q, "flu") == ((1.0, -2.0, -3.0), (0.5, 0.1, -0.2, -0.3))
    h = math.sqrt(0.5)
    pos, qe = room_to_ned((1.0, 2.0, 3.0), q, "enu")
    assert pos == (2.0, 1.0, -3.0)
    assert qe == pytest.approx((h * 0.8, h * 0.3, h * -0.1, h * 0.2))
    with pytest.raises(ValueError, match="world"):
        room_to_ned((0.0, 0.0, 0.0), q, "ned")


def test_yaw_of_room_yaw_flips_sign_in_flu() -> None:
    # a body yawed +30 deg about the room's z (up, to the left) faces 30 deg west of "north": NED yaw -30 deg
    _, q = room_to_ned((0.0, 0.0, 0.0), euler_to_quat((0.0, 0.0, math.radians(30)), "XYZ"), "flu")
    assert math.degrees(yaw_rad(q)) == pytest.approx(-30.0)
    roll, pitch, yaw = quat_to_euler_rpy(q)
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert yaw == pytest.approx(math.radians(-30.0))


def test_lever_arm_rotates_with_body() -> None:
    # body yawed 90 deg right in NED: its forward axis points east
    q = euler_to_quat((0.0, 0.0, math.pi / 2), "XYZ")
    assert apply_lever_arm((1.0, 2.0, 3.0), q, (0.1, 0.0, 0.0)) == pytest.approx((1.0, 2.1, 3.0))
    assert vector_ned_to_frd((0.0, 1.0, 0.0), q) == pytest.approx((1.0, 0.0, 0.0))


def test_quaternion_helpers() -> None:
    q1 = euler_to_quat((0.3, 0.0, 0.0), "XYZ")
    q2 = euler_to_quat((0.5, 0.0, 0.0), "XYZ")
    assert quat_angle_rad(q1, q2) == pytest.approx(0.2)
    assert quat_mul(q1, q1) == pytest.approx(euler_to_quat((0.6, 0.0, 0.0), "XYZ"))
    assert quat_normalise((-2.0, 0.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="normalised"):
        quat_normalise((0.0, 0.0, 0.0, 0.0))
