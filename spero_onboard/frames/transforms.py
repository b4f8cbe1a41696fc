"""Room frame (Z-up, x forward, y left: Vicon's FLU) into the vehicle's NED world and FRD body (SPEC section 3).

Both mappings are sent as MAV_FRAME_LOCAL_NED with child MAV_FRAME_BODY_FRD:
- ``world="flu"``: the room's x axis is taken as north. Position (x, -y, -z); quaternion (w, x, -y, -z).
- ``world="enu"``: a room aligned to east-north-up. Position (y, x, -z); quaternion
  sqrt(1/2)·(w+z, x+y, x-y, w-z).
The body of the rigid object is defined x-forward, y-left, z-up in the room system (FLU) and comes out FRD.
"""

from __future__ import annotations

import math

from spero_onboard.frames.rotations import Quat, Vec3, quat_rotate

_H = math.sqrt(0.5)


def room_to_ned(pos_m: Vec3, q_wxyz: Quat, world: str = "flu") -> tuple[Vec3, Quat]:
    """(position, body-FLU-to-room quaternion) -> (pos_ned_m, q_frd_to_ned_wxyz), exactly per SPEC section 3."""
    x, y, z = pos_m
    w, qx, qy, qz = q_wxyz
    if world == "flu":
        return (x, -y, -z), (w, qx, -qy, -qz)
    if world == "enu":
        return (y, x, -z), (_H * (w + qz), _H * (qx + qy), _H * (qx - qy), _H * (w - qz))
    raise ValueError(f'world {world!r} is not "flu" or "enu"')


def apply_lever_arm(pos_ned_m: Vec3, q_frd_to_ned: Quat, lever_arm_frd_m: Vec3) -> Vec3:
    """The CG's position: marker origin + R(q)·lever arm (lever arm from marker origin to CG, in body FRD)."""
    if lever_arm_frd_m == (0.0, 0.0, 0.0):
        return pos_ned_m
    d = quat_rotate(q_frd_to_ned, lever_arm_frd_m)
    return (pos_ned_m[0] + d[0], pos_ned_m[1] + d[1], pos_ned_m[2] + d[2])


def vector_ned_to_frd(v_ned: Vec3, q_frd_to_ned: Quat) -> Vec3:
    """A world (NED) vector expressed in the body FRD frame: R(q)^T·v."""
    w, x, y, z = q_frd_to_ned
    return quat_rotate((w, -x, -y, -z), v_ned)
