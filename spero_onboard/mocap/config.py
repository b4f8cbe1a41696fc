"""The ``[mocap]`` table of the daemon's config (SPEC section 9) as one frozen dataclass.

The shared config loader maps TOML keys onto these fields by name (arrays become tuples) and then calls
:meth:`MocapConfig.validate`, which returns every problem, each naming its key and the fix. ``body`` has no
default: the loader treats it as required.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

NAN = math.nan

SOURCES = ("vicon", "natnet", "zenoh")
WORLDS = ("flu", "enu")
MAX_RATE_HZ = 100.0  # PX4 drops EV samples closer than 10 ms
_EULER_RE = re.compile(r"^(?:[XYZ]{3}|[xyz]{3})$")
_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|unixsock-stream|ws)/.+$")


@dataclass(frozen=True, slots=True)
class MocapConfig:
    # --- SPEC section 9, fixed keys ---------------------------------------------------------------
    body: str  # the vehicle's rigid-body name (required)
    source: str = "vicon"  # "vicon" | "natnet" | "zenoh"
    listen: str = "0.0.0.0:51001"  # vicon: UDP bind "host:port"; natnet: server "host:1510" (command port)
    rate_hz: float = 50.0  # ODOMETRY rate to both EKFs, <= 100
    world: str = "flu"  # "flu" (room x axis taken as north) | "enu" (room aligned to east-north-up)
    # Vicon angle convention: three axis letters; UPPER case = intrinsic (R = R1(a)·R2(b)·R3(c), the
    # default "XYZ" is Rx(a)·Ry(b)·Rz(c)), lower case = extrinsic (rotations about the fixed room axes, in
    # the order given: "xyz" is R = Rz(c)·Ry(b)·Rx(a)). Same reading as scipy's Rotation.from_euler.
    euler: str = "XYZ"
    origin_lla: tuple[float, float, float] = (42.3601, -71.0942, 10.0)  # lat deg, lon deg, alt m
    # --- more bodies the state machine watches ("" = not tracked) --------------------------------------
    rotor_body: str = "SPERO_rotor"
    wing_body: str = "SPERO_wing"
    # --- transform ----------------------------------------------------------------------------------
    lever_arm_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # marker origin -> CG, in body FRD
    latency_s: float = 0.0  # known source latency, subtracted from the receipt time (capture_ns)
    source_rate_hz: float = 100.0  # the source's frame rate: frame-number gaps give the gates' time base
    # --- validation and health ------------------------------------------------------------------------
    timeout_s: float = 0.2  # no valid vehicle pose for this long = mocap lost
    max_speed_m_s: float = 30.0  # speed gate between consecutive accepted samples
    max_rate_rad_s: float = 20.0  # angular-rate gate of the vehicle (and wing) body
    rotor_max_rate_rad_s: float = 200.0  # angular-rate gate of the rotor body (spins at 80 rad/s)
    reacquire_samples: int = 5  # samples that must agree at a jumped-to place before it is accepted
    agree_radius_m: float = 0.05  # how close those samples must be to each other (position, per step)
    agree_angle_rad: float = 0.1  # and in attitude (per step)
    frozen_frames: int = 10  # identical poses for this many frames = frozen source, rejected
    # --- ODOMETRY contents ------------------------------------------------------------------------------
    covariance_pos_m2: float = NAN  # NaN = "use EKF2 params" (EKF2_EVP_NOISE)
    covariance_att_rad2: float = NAN  # NaN = EKF2_EVA_NOISE
    velocity: bool = False  # estimate body-FRD velocity by filtered differentiation and send it
    velocity_alpha: float = 0.5  # alpha-beta filter position gain (0..1)
    velocity_beta: float = 0.1  # alpha-beta filter velocity gain (0..2)
    covariance_vel_m2_s2: float = NAN  # NaN = EKF2_EVV_NOISE
    # --- Vicon ----------------------------------------------------------------------------------------
    block_size: int = 1024  # Tracker's UDP buffer size (datagrams are padded to it)
    # --- NatNet ---------------------------------------------------------------------------------------
    natnet_local: str = "0.0.0.0"  # local interface address for the command and data sockets
    natnet_multicast: str = ""  # data multicast group ("" = unicast); the rig's Motive default 239.255.42.99
    natnet_data_port: int = 1511
    natnet_up_axis: str = "y"  # Motive's streaming up axis: "y" (Motive default) or "z"
    natnet_version: str = ""  # "" = from the server info; else "3.0", "4.1", ...
    natnet_max_error_m: float = 0.005  # mean marker error mapped to quality 0 (0 m = quality 1)
    natnet_use_stamps: bool = True  # subtract Motive's mid-exposure-to-transmit latency from capture_ns
    # --- zenoh ----------------------------------------------------------------------------------------
    zenoh_key_expr: str = "spero/mocap/**"
    zenoh_connect: tuple[str, ...] = ()
    zenoh_listen: tuple[str, ...] = ()
    zenoh_scouting: bool = False  # multicast scouting; off unless asked for

    def validate(self) -> list[str]:
        """Every problem of this table, each naming its key and what to do."""
        p: list[str] = []
        if not self.body.strip():
            p.append('mocap.body: required, the vehicle\'s rigid-body name as the mocap system calls it (e.g. "SPERO")')
        if len(self.body.encode()) > 23 and self.source == "vicon":
            p.append(f"mocap.body: {self.body!r} is longer than the 23 bytes a Vicon object name can hold")
        if self.source not in SOURCES:
            p.append(f"mocap.source: {self.source!r} is not one of {', '.join(SOURCES)}")
        if _host_port(self.listen) is None:
            p.append(f'mocap.listen: {self.listen!r} is not "host:port" (e.g. "0.0.0.0:51001")')
        if not (self.rate_hz > 0.0):
            p.append(f"mocap.rate_hz: {self.rate_hz} must be above 0")
        elif self.rate_hz > MAX_RATE_HZ:
            p.append(
                f"mocap.rate_hz: {self.rate_hz:g} is above 100; PX4 drops EV samples closer than 10 ms: use 100 or less"
            )
        if self.world not in WORLDS:
            p.append(f"mocap.world: {self.world!r} is not one of {', '.join(WORLDS)}")
        if not _EULER_RE.match(self.euler) or self.euler[0] == self.euler[1] or self.euler[1] == self.euler[2]:
            p.append(
                f"mocap.euler: {self.euler!r} is not an Euler convention: three axis letters, no two neighbours "
                'equal, upper case intrinsic ("XYZ") or lower case extrinsic ("xyz")'
            )
        lat, lon, alt = self.origin_lla
        if not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 180.0) or not math.isfinite(alt):
            p.append(f"mocap.origin_lla: {list(self.origin_lla)} is not [lat deg -90..90, lon deg -180..180, alt m]")
        names = [n for n in (self.body, self.rotor_body, self.wing_body) if n]
        if len(set(names)) != len(names):
            p.append('mocap.rotor_body / mocap.wing_body: each tracked body needs its own name (or "" for none)')
        if not all(math.isfinite(v) for v in self.lever_arm_frd_m):
            p.append("mocap.lever_arm_frd_m: must be three finite numbers (m, body FRD)")
        if not (0.0 < self.source_rate_hz <= 10_000.0):
            p.append(f"mocap.source_rate_hz: {self.source_rate_hz} must be in (0, 10000] Hz (Vicon: 100)")
        if not (0.0 <= self.latency_s < 1.0):
            p.append(f"mocap.latency_s: {self.latency_s} must be in [0, 1) s")
        if not (0.0 < self.timeout_s <= 0.4):
            p.append(f"mocap.timeout_s: {self.timeout_s} must be in (0, 0.4] s: PX4 stops fusing after 400 ms")
        for key, val in (
            ("max_speed_m_s", self.max_speed_m_s),
            ("max_rate_rad_s", self.max_rate_rad_s),
            ("rotor_max_rate_rad_s", self.rotor_max_rate_rad_s),
            ("agree_radius_m", self.agree_radius_m),
            ("agree_angle_rad", self.agree_angle_rad),
        ):
            if not (val > 0.0 and math.isfinite(val)):
                p.append(f"mocap.{key}: {val} must be a positive number")
        if self.reacquire_samples < 1:
            p.append(f"mocap.reacquire_samples: {self.reacquire_samples} must be 1 or more")
        if self.frozen_frames < 2:
            p.append(f"mocap.frozen_frames: {self.frozen_frames} must be 2 or more")
        for key, val in (
            ("covariance_pos_m2", self.covariance_pos_m2),
            ("covariance_att_rad2", self.covariance_att_rad2),
            ("covariance_vel_m2_s2", self.covariance_vel_m2_s2),
        ):
            if not math.isnan(val) and not (0.0 <= val < math.inf):
                p.append(f"mocap.{key}: {val} must be a variance >= 0, or nan for the EKF2 parameter")
        if not (0.0 < self.velocity_alpha <= 1.0):
            p.append(f"mocap.velocity_alpha: {self.velocity_alpha} must be in (0, 1]")
        if not (0.0 < self.velocity_beta < 2.0):
            p.append(f"mocap.velocity_beta: {self.velocity_beta} must be in (0, 2)")
        if not (4 + 1 + 75 <= self.block_size <= 65507):
            p.append(f"mocap.block_size: {self.block_size} must be in 80..65507 bytes")
        if not (0 < self.natnet_data_port < 65536):
            p.append(f"mocap.natnet_data_port: {self.natnet_data_port} is not a port")
        if self.natnet_up_axis not in ("y", "z"):
            p.append(f'mocap.natnet_up_axis: {self.natnet_up_axis!r} must be "y" (Motive default) or "z"')
        if self.natnet_version and not re.match(r"^[34](\.\d+){0,3}$", self.natnet_version):
            p.append(f'mocap.natnet_version: {self.natnet_version!r}: use "" (ask the server), "3.x" or "4.x"')
        if not (self.natnet_max_error_m > 0.0):
            p.append(f"mocap.natnet_max_error_m: {self.natnet_max_error_m} must be above 0")
        if not self.zenoh_key_expr:
            p.append("mocap.zenoh_key_expr: must not be empty")
        for key, eps in (("zenoh_connect", self.zenoh_connect), ("zenoh_listen", self.zenoh_listen)):
            for ep in eps:
                if not _ENDPOINT_RE.match(ep):
                    p.append(f'mocap.{key}: {ep!r} is not a zenoh endpoint such as "tcp/127.0.0.1:7447"')
        return p


def _host_port(text: str) -> tuple[str, int] | None:
    """``"host:port"`` -> (host, port), or None when it is not that."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    num = int(port)
    if not (0 <= num < 65536):
        return None
    return host.strip("[]"), num


def host_port(text: str) -> tuple[str, int]:
    """``"host:port"`` -> (host, port); raises ValueError naming the text."""
    hp = _host_port(text)
    if hp is None:
        raise ValueError(f'{text!r} is not "host:port"')
    return hp
