"""Rotations and the room-to-NED/FRD transforms (SPEC section 3). Pure functions, plain floats."""

from spero_onboard.frames.rotations import (
    Quat,
    Vec3,
    euler_to_quat,
    quat_angle_rad,
    quat_conj,
    quat_mul,
    quat_norm,
    quat_normalise,
    quat_rotate,
    quat_to_euler_rpy,
    yaw_rad,
)
from spero_onboard.frames.transforms import apply_lever_arm, room_to_ned

__all__ = [
    "Quat",
    "Vec3",
    "apply_lever_arm",
    "euler_to_quat",
    "quat_angle_rad",
    "quat_conj",
    "quat_mul",
    "quat_norm",
    "quat_normalise",
    "quat_rotate",
    "quat_to_euler_rpy",
    "room_to_ned",
    "yaw_rad",
]
