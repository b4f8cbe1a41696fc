"""Quaternion helpers on plain tuples, (w, x, y, z), Hamilton convention, active rotations.

``quat_rotate(q, v)`` maps a vector given in the body frame into the world frame (q is body-to-world).
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

_AXES = {"x": 0, "y": 1, "z": 2}


def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product a ⊗ b (apply b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_norm(q: Quat) -> float:
    return math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


def quat_normalise(q: Quat) -> Quat:
    """Unit quaternion with w >= 0 (the same rotation). Raises ValueError on a zero/non-finite one."""
    n = quat_norm(q)
    if not (n > 1e-12 and math.isfinite(n)):
        raise ValueError(f"quaternion {q} cannot be normalised (norm {n})")
    s = 1.0 / n if q[0] >= 0.0 else -1.0 / n
    return (q[0] * s, q[1] * s, q[2] * s, q[3] * s)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """R(q)·v for a unit quaternion q."""
    w, x, y, z = q
    # v' = v + 2w(u×v) + 2u×(u×v), u = (x, y, z)
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (
        v[0] + w * tx + (y * tz - z * ty),
        v[1] + w * ty + (z * tx - x * tz),
        v[2] + w * tz + (x * ty - y * tx),
    )


def axis_quat(axis: str, angle_rad: float) -> Quat:
    """Rotation by ``angle_rad`` about the unit axis "x", "y" or "z"."""
    h = 0.5 * angle_rad
    c, s = math.cos(h), math.sin(h)
    i = _AXES[axis.lower()]
    return (c, s if i == 0 else 0.0, s if i == 1 else 0.0, s if i == 2 else 0.0)


def euler_to_quat(angles: Vec3, convention: str = "XYZ") -> Quat:
    """Three angles (rad) to a unit quaternion.

    Upper-case ``convention`` = intrinsic: "XYZ" is R = Rx(a)·Ry(b)·Rz(c) (SPEC section 3's Vicon default).
    Lower-case = extrinsic, about the fixed axes in the order given: "xyz" is R = Rz(c)·Ry(b)·Rx(a).
    """
    if len(convention) != 3 or not (convention.isupper() or convention.islower()):
        raise ValueError(f"Euler convention {convention!r}: three axis letters, all upper or all lower case")
    q1 = axis_quat(convention[0], angles[0])
    q2 = axis_quat(convention[1], angles[1])
    q3 = axis_quat(convention[2], angles[2])
    if convention.isupper():
        q = quat_mul(quat_mul(q1, q2), q3)
    else:
        q = quat_mul(quat_mul(q3, q2), q1)
    return quat_normalise(q)


def euler_xyz_to_quat(a: float, b: float, c: float) -> Quat:
    """``euler_to_quat((a, b, c), "XYZ")`` with the calls written out: the same operations in the same order
    (the zero terms of the axis quaternions included, so signed zeros come out the same), bit for bit.
    The mocap source's per-body hot path; tests/unit/test_frames_euler_fast.py checks it against the above."""
    h = 0.5 * a
    c1, s1 = math.cos(h), math.sin(h)
    h = 0.5 * b
    c2, s2 = math.cos(h), math.sin(h)
    h = 0.5 * c
    c3, s3 = math.cos(h), math.sin(h)
    z = 0.0
    # quat_mul((c1, s1, 0, 0), (c2, 0, s2, 0))
    w12 = c1 * c2 - s1 * z - z * s2 - z * z
    x12 = c1 * z + s1 * c2 + z * z - z * s2
    y12 = c1 * s2 - s1 * z + z * c2 + z * z
    z12 = c1 * z + s1 * s2 - z * z + z * c2
    # quat_mul(q12, (c3, 0, 0, s3))
    w = w12 * c3 - x12 * z - y12 * z - z12 * s3
    x = w12 * z + x12 * c3 + y12 * s3 - z12 * z
    y = w12 * z - x12 * s3 + y12 * c3 + z12 * z
    zz = w12 * s3 + x12 * z - y12 * z + z12 * c3
    # quat_normalise
    n = math.sqrt(w * w + x * x + y * y + zz * zz)
    if not (n > 1e-12 and math.isfinite(n)):
        raise ValueError(f"quaternion {(w, x, y, zz)} cannot be normalised (norm {n})")
    k = 1.0 / n if w >= 0.0 else -1.0 / n
    return (w * k, x * k, y * k, zz * k)


def quat_to_euler_rpy(q: Quat) -> Vec3:
    """Roll, pitch, yaw (rad) of a body-to-world quaternion, aerospace Z-Y-X order (as PX4 reports)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def yaw_rad(q: Quat) -> float:
    """Heading (rad, -pi..pi) of a body-FRD-to-NED quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_angle_rad(a: Quat, b: Quat) -> float:
    """Angle (rad, 0..pi) of the rotation taking unit quaternion a to unit quaternion b."""
    d = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    return 2.0 * math.acos(min(1.0, d))
