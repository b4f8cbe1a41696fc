"""Vicon Tracker UDP object-stream emulator: the datagrams the real Tracker sends, from the plant's truth.

Wire format (little-endian), one datagram:
    uint32 frame number, uint8 items in this block, then per item:
    uint8 item id (0), uint16 item data size (72), char[24] name (NUL-padded),
    3 x float64 translation (mm), 3 x float64 rotation (rad);
    the datagram is zero-padded to the block size (256, 512 or 1024 bytes). Objects that do not fit go
    into further datagrams carrying the same frame number.

Frames: the room is Z-up (x forward, y left, z up) and each object is x-forward, y-left, z-up. The
plant is NED/FRD with north = room x, east = -room y, down = -room z. Rotations are sent as intrinsic
X-Y-Z Euler angles, R = Rx(a) * Ry(b) * Rz(c) (SPEC section 3's default).

Pure: ``frame(t_s, truth)`` returns bytes; the runner owns the socket.
"""

from __future__ import annotations

import math
import random
import struct
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from sim.interfaces import PlantTruth

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

HEADER = struct.Struct("<IB")
ITEM = struct.Struct("<BH24s6d")
ITEM_DATA_SIZE = 72  # name (24) + 6 float64 (48)
ITEM_SIZE = ITEM.size  # 75: id, size and data
BLOCK_SIZES = (256, 512, 1024)
MAX_NAME_BYTES = 23  # 24-byte field, always NUL-terminated


@dataclass(frozen=True, slots=True)
class ViconObject:
    name: str
    pos_mm: Vec3  # room frame (x forward, y left, z up)
    euler_xyz_rad: Vec3  # intrinsic X-Y-Z, R = Rx(a) Ry(b) Rz(c)


def encode_frame(frame_number: int, objects: Sequence[ViconObject], block_size: int = 512) -> list[bytes]:
    """The datagrams of one Tracker frame. Raises ValueError naming the bad field."""
    if block_size not in BLOCK_SIZES:
        raise ValueError(f"vicon block_size must be one of {BLOCK_SIZES}, got {block_size}")
    return _datagrams(frame_number, [_encode_item(obj) for obj in objects], block_size)


def _encode_item(obj: ViconObject) -> bytes:
    """One object's 75 bytes (id, size, name, position, rotation). Raises ValueError for a bad name."""
    return ITEM.pack(0, ITEM_DATA_SIZE, _name_bytes(obj.name), *obj.pos_mm, *obj.euler_xyz_rad)


_NAMES: dict[str, bytes] = {}  # valid object names, encoded


def _name_bytes(name: str) -> bytes:
    try:
        return _NAMES[name]
    except KeyError:
        raw = name.encode("utf-8")
        if not raw or len(raw) > MAX_NAME_BYTES or b"\0" in raw:
            raise ValueError(f"vicon object name {name!r}: need 1..{MAX_NAME_BYTES} bytes without NUL") from None
        _NAMES[name] = raw
        return raw


def _datagrams(frame_number: int, items: Sequence[bytes | ViconObject], block_size: int) -> list[bytes]:
    """The datagrams of one frame from its encoded items (a ViconObject still to encode: its name is
    checked there, so a bad one raises as ``encode_frame`` does)."""
    if not 0 <= frame_number <= 0xFFFFFFFF:
        raise ValueError(f"vicon frame_number {frame_number} does not fit uint32")
    encoded = [it if type(it) is bytes else _encode_item(it) for it in items]  # type: ignore[arg-type]
    per_block = (block_size - HEADER.size) // ITEM_SIZE
    out: list[bytes] = []
    for start in range(0, max(len(encoded), 1), per_block):
        chunk = encoded[start : start + per_block]
        body = HEADER.pack(frame_number, len(chunk)) + b"".join(chunk)
        out.append(body + bytes(block_size - len(body)))
    return out


# --- rotations (independent of spero_onboard.frames on purpose: the two must agree through tests) ----


def quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def frd_ned_to_flu_room(q: Quat) -> Quat:
    """Quaternion of an FRD body in NED -> the same body as FLU in the room's FLU frame: (w, x, -y, -z)."""
    return (q[0], q[1], -q[2], -q[3])


def ned_to_room(v: Vec3) -> Vec3:
    return (v[0] + 0.0, -v[1] + 0.0, -v[2] + 0.0)  # + 0.0: never send a negative zero


def euler_xyz_from_quat(q: Quat) -> Vec3:
    """Intrinsic X-Y-Z angles (a, b, c) with R = Rx(a) Ry(b) Rz(c) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r01 = 2.0 * (x * y - w * z)
    r02 = 2.0 * (x * z + w * y)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    r12 = 2.0 * (y * z - w * x)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    s = max(-1.0, min(1.0, r02))
    b = math.asin(s)
    if abs(s) > 1.0 - 1e-12:  # gimbal lock: only a + c (or a - c) is defined; put it all in a
        return (math.atan2(r21, r11), b, 0.0)
    return (math.atan2(-r12, r22), b, math.atan2(-r01, r00))


def _axis_quat(axis: int, angle: float) -> Quat:
    h = 0.5 * angle
    c, s = math.cos(h), math.sin(h)
    if axis == 0:
        return (c, s, 0.0, 0.0)
    if axis == 1:
        return (c, 0.0, s, 0.0)
    return (c, 0.0, 0.0, s)


def _rotate(q: Quat, v: Vec3) -> Vec3:
    w, x, y, z = q
    r = quat_mul(quat_mul(q, (0.0, v[0], v[1], v[2])), (w, -x, -y, -z))
    return (r[1], r[2], r[3])


# --- the emulator ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ViconEmulatorConfig:
    block_size: int = 512
    first_frame_number: int = 1
    body_name: str = "SPERO"
    rotor_name: str | None = None  # e.g. "SPERO_rotor": vehicle attitude composed with the rotor angle
    wing_name: str | None = None  # e.g. "SPERO_wing": rotor body composed with the flip angle
    wing_flip_axis: str = "x"  # rotor-body axis the flip turns about ("x" or "y"), see sim/README.md
    lever_arm_frd_m: Vec3 = (0.0, 0.0, 0.0)  # marker origin relative to the CG, body FRD
    decoys: tuple[ViconObject, ...] = ()
    decoys_first: bool = False  # put decoys before the vehicle in the frame
    pos_noise_mm: float = 0.3  # gaussian std-dev per axis
    angle_noise_rad: float = 1e-3  # gaussian std-dev per Euler angle
    latency_frames: int = 0  # delay queue length, in 10 ms frames
    dropout_probability: float = 0.0  # per frame, per vehicle object
    dropout_windows_s: tuple[tuple[float, float], ...] = ()  # [t0, t1) with the vehicle occluded
    freeze_windows_s: tuple[tuple[float, float], ...] = ()  # [t0, t1) the previous frame repeated
    freeze_repeats_bytes: bool = True  # True: identical datagrams; False: same values, frame number counts on
    jump_at_s: float | None = None  # from this time a position offset is added (a jump)
    jump_offset_ned_m: Vec3 = (0.0, 0.0, 0.0)

    def validate(self) -> None:
        if self.block_size not in BLOCK_SIZES:
            raise ValueError(f"ViconEmulatorConfig.block_size must be one of {BLOCK_SIZES}, got {self.block_size}")
        if self.latency_frames < 0:
            raise ValueError(f"ViconEmulatorConfig.latency_frames must be >= 0, got {self.latency_frames}")
        if not 0.0 <= self.dropout_probability <= 1.0:
            raise ValueError(
                f"ViconEmulatorConfig.dropout_probability must be in [0, 1], got {self.dropout_probability}"
            )
        if self.wing_flip_axis not in ("x", "y"):
            raise ValueError(f"ViconEmulatorConfig.wing_flip_axis must be 'x' or 'y', got {self.wing_flip_axis!r}")
        if self.pos_noise_mm < 0.0 or self.angle_noise_rad < 0.0:
            raise ValueError("ViconEmulatorConfig noise std-devs must be >= 0")


def gauss6(rng: random.Random) -> tuple[float, float, float, float, float, float]:
    """Six ``rng.gauss(0.0, 1.0)`` in a row, the same values and the same generator state afterwards (CPython's
    ``Random.gauss``: Box-Muller pairs, the second kept in ``gauss_next``), three pairs without six method calls.
    tests/unit/test_vicon_fast_path.py checks it against ``gauss``."""
    if getattr(rng, "gauss_next", 0.0) is not None:  # a pair half drawn (or not CPython's Random): the plain calls
        g = rng.gauss
        return (g(0.0, 1.0), g(0.0, 1.0), g(0.0, 1.0), g(0.0, 1.0), g(0.0, 1.0), g(0.0, 1.0))
    rnd = rng.random
    log, sqrt, cos, sin, tau = math.log, math.sqrt, math.cos, math.sin, math.tau
    x2pi = rnd() * tau
    g2rad = sqrt(-2.0 * log(1.0 - rnd()))
    n0, n1 = cos(x2pi) * g2rad, sin(x2pi) * g2rad
    x2pi = rnd() * tau
    g2rad = sqrt(-2.0 * log(1.0 - rnd()))
    n2, n3 = cos(x2pi) * g2rad, sin(x2pi) * g2rad
    x2pi = rnd() * tau
    g2rad = sqrt(-2.0 * log(1.0 - rnd()))
    n4, n5 = cos(x2pi) * g2rad, sin(x2pi) * g2rad
    # gauss returns mu + z * sigma: 0.0 + z (a -0.0 comes out as 0.0)
    return (0.0 + n0, 0.0 + n1, 0.0 + n2, 0.0 + n3, 0.0 + n4, 0.0 + n5)


def _in_windows(t: float, windows: Sequence[tuple[float, float]]) -> bool:
    return any(t0 <= t < t1 for t0, t1 in windows)


class ViconEmulator:
    """One Tracker frame per ``frame()`` call (the runner calls it every 10 ms of simulated time)."""

    def __init__(self, cfg: ViconEmulatorConfig | None = None, seed: int = 0) -> None:
        cfg = cfg if cfg is not None else ViconEmulatorConfig()
        cfg.validate()
        self.cfg = cfg
        self._rng = random.Random(seed)
        self._frame_number = cfg.first_frame_number
        # each measured frame as its objects' encoded items (an object whose name is invalid stays a
        # ViconObject, so encoding it raises when that frame goes out, as encode_frame would)
        self._queue: deque[list[bytes | ViconObject]] = deque()
        self._last: list[bytes] = []
        self._last_items: list[bytes | ViconObject] = []
        self._forced_dropout = False
        self._jump: Vec3 | None = None
        self.frames_sent = 0
        self._decoys = [_item_or_object(d) for d in cfg.decoys]
        # the body object as last captured (room frame, mm and XYZ Euler rad, noise included), None when occluded:
        # what the rig's Vicon records, for the report's error against the pilot's command
        self.last_body: tuple[float, float, float, float, float, float] | None = None

    def set_dropout(self, active: bool) -> None:
        """Occlude the vehicle's objects (sent as all zeros) until cleared."""
        self._forced_dropout = active

    def set_jump(self, offset_ned_m: Vec3 | None) -> None:
        """Add a position offset (NED, m) to the vehicle's objects from now on; None removes it."""
        self._jump = None if offset_ned_m is None else (offset_ned_m[0], offset_ned_m[1], offset_ned_m[2])

    def frame(self, t_s: float, truth: PlantTruth) -> list[bytes]:
        cfg = self.cfg
        if cfg.freeze_windows_s and _in_windows(t_s, cfg.freeze_windows_s) and self._last:
            self.frames_sent += 1
            if cfg.freeze_repeats_bytes:
                return list(self._last)
            self._last = _datagrams(self._frame_number, self._last_items, cfg.block_size)
            self._frame_number = (self._frame_number + 1) & 0xFFFFFFFF
            return list(self._last)
        queue = self._queue
        queue.append(self._measure(t_s, truth))
        if len(queue) <= cfg.latency_frames:
            return []
        items = queue.popleft()
        datagrams = _datagrams(self._frame_number, items, cfg.block_size)
        self._last_items = items
        self._frame_number = (self._frame_number + 1) & 0xFFFFFFFF
        self._last = datagrams
        self.frames_sent += 1
        return datagrams

    def _measure(self, t_s: float, truth: PlantTruth) -> list[bytes | ViconObject]:
        cfg = self.cfg
        rng = self._rng
        q_body = truth.q_frd_to_ned_wxyz
        pos = truth.pos_ned_m
        lever = _rotate(q_body, cfg.lever_arm_frd_m)
        jx = jy = jz = 0.0
        if cfg.jump_at_s is not None and t_s >= cfg.jump_at_s:
            jx, jy, jz = cfg.jump_offset_ned_m
        if self._jump is not None:
            jx, jy, jz = jx + self._jump[0], jy + self._jump[1], jz + self._jump[2]
        occluded_all = self._forced_dropout or (bool(cfg.dropout_windows_s) and _in_windows(t_s, cfg.dropout_windows_s))
        p_drop = cfg.dropout_probability
        sp, sa = cfg.pos_noise_mm, cfg.angle_noise_rad
        names, pack = _NAMES, ITEM.pack
        body_name = cfg.body_name

        def make(name: str, p_ned: Vec3, q_ned: Quat) -> bytes | ViconObject:
            # random draws happen in the same order whatever the outcome, so runs stay comparable
            drop = rng.random() < p_drop
            n0, n1, n2, n3, n4, n5 = gauss6(rng)
            if occluded_all or drop:
                pos_mm: Vec3 = (0.0, 0.0, 0.0)
                euler: Vec3 = (0.0, 0.0, 0.0)
            else:
                # room frame: north = x, east = -y, down = -z (+ 0.0: never a negative zero), in mm
                px = (p_ned[0] + jx) + 0.0
                py = -(p_ned[1] + jy) + 0.0
                pz = -(p_ned[2] + jz) + 0.0
                e = euler_xyz_from_quat((q_ned[0], q_ned[1], -q_ned[2], -q_ned[3]))
                pos_mm = (px * 1000.0 + sp * n0, py * 1000.0 + sp * n1, pz * 1000.0 + sp * n2)
                euler = (e[0] + sa * n3, e[1] + sa * n4, e[2] + sa * n5)
            if name == body_name:
                self.last_body = None if (occluded_all or drop) else (*pos_mm, *euler)
            name_b = names.get(name)
            if name_b is not None:  # a name already checked: pack the item straight away
                return pack(0, ITEM_DATA_SIZE, name_b, *pos_mm, *euler)
            return _item_or_object(ViconObject(name, pos_mm, euler))

        vehicle = [make(cfg.body_name, (pos[0] + lever[0], pos[1] + lever[1], pos[2] + lever[2]), q_body)]
        if cfg.rotor_name is not None or cfg.wing_name is not None:
            # rotor axis: on the carriage, cop_rail_m aft of the CG; rotor frame = body turned by the
            # rotor angle about body z (FRD, the spin direction)
            off = _rotate(q_body, (-truth.cop_rail_m, 0.0, 0.0))
            p_rotor = (pos[0] + off[0], pos[1] + off[1], pos[2] + off[2])
            q_rotor = quat_mul(q_body, _axis_quat(2, truth.rotor_angle_rad))
            if cfg.rotor_name is not None:
                vehicle.append(make(cfg.rotor_name, p_rotor, q_rotor))
            if cfg.wing_name is not None:
                axis = 0 if cfg.wing_flip_axis == "x" else 1
                q_wing = quat_mul(q_rotor, _axis_quat(axis, math.radians(truth.wing_flip_deg)))
                vehicle.append(make(cfg.wing_name, p_rotor, q_wing))
        decoys = self._decoys
        return decoys + vehicle if cfg.decoys_first else vehicle + decoys


_NAN6 = (math.nan,) * 6


def measured_pose_ned(body: tuple[float, float, float, float, float, float] | None) -> tuple[float, ...]:
    """A captured body pose (``ViconEmulator.last_body``) as (x, y, z) NED in m and (roll, pitch, yaw) ZYX Euler
    of the FRD body in NED, rad; six NaN when the body was occluded."""
    if body is None:
        return _NAN6
    x_mm, y_mm, z_mm, a, b, c = body
    # R = Rx(a) Ry(b) Rz(c) of the FLU body in the room, as a quaternion, then (w, x, -y, -z) for FRD in NED
    w, x, y, z = quat_mul(quat_mul(_axis_quat(0, a), _axis_quat(1, b)), _axis_quat(2, c))
    y, z = -y, -z
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (x_mm * 1e-3, -y_mm * 1e-3, -z_mm * 1e-3, roll, pitch, yaw)


def _item_or_object(obj: ViconObject) -> bytes | ViconObject:
    """The object's encoded item, or the object itself when it cannot be encoded (it raises later)."""
    try:
        return _encode_item(obj)
    except (ValueError, TypeError, struct.error):
        return obj
