"""The ``[mocap]`` table of the daemon's config (SPEC section 9) as one frozen dataclass.

The shared config loader maps TOML keys onto these fields by name (arrays become tuples) and then calls
:meth:`MocapConfig.validate`, which returns every problem, each naming its key and the fix. ``body`` has no
default: the loader treats it as required.
"""

from __future__ import annotations

import ipaddress
import math
import re
from dataclasses import dataclass, field

from spero_onboard.ground.config import ZenohTls

NAN = math.nan

SOURCES = ("vicon", "natnet", "zenoh")
WORLDS = ("flu", "enu")
MAX_RATE_HZ = 100.0  # PX4 drops EV samples closer than 10 ms
ROOM_LIMIT_M = 10_000.0  # no room bound beyond this (a mocap volume is tens of metres; float32 has room to spare)
_EULER_RE = re.compile(r"^(?:[XYZ]{3}|[xyz]{3})$")
_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|unixsock-stream|ws)/.+$")


@dataclass(frozen=True, slots=True)
class MocapConfig:
    # --- SPEC section 9, fixed keys ---------------------------------------------------------------
    body: str  # the vehicle's rigid-body name (required)
    source: str = "vicon"  # "vicon" | "natnet" | "zenoh"
    # vicon: UDP bind "host:port"; natnet: server "host:1510" (command port). Loopback by default (tests, sim);
    # the rig binds its WiFi interface (examples/onboard.toml)
    listen: str = "127.0.0.1:51001"
    rate_hz: float = 50.0  # ODOMETRY rate to both EKFs, <= 100
    world: str = "flu"  # "flu" (room x axis taken as north) | "enu" (room aligned to east-north-up)
    # Vicon angle convention: three axis letters; UPPER case = intrinsic (R = R1(a)·R2(b)·R3(c), the
    # default "XYZ" is Rx(a)·Ry(b)·Rz(c)), lower case = extrinsic (rotations about the fixed room axes, in
    # the order given: "xyz" is R = Rz(c)·Ry(b)·Rx(a)). Same reading as scipy's Rotation.from_euler.
    euler: str = "XYZ"
    origin_lla: tuple[float, float, float] = (42.3601, -71.0942, 10.0)  # lat deg, lon deg, alt m
    # accept mocap datagrams only from this host (an IPv4 address; "" = any sender). A rig sets it to the
    # Vicon/Motive PC: anyone else on the WiFi could otherwise inject poses (docs/mocap.md, "Source filtering")
    source_host: str = ""
    # --- more bodies the state machine watches ("" = not tracked) --------------------------------------
    rotor_body: str = "SPERO_rotor"
    wing_body: str = "SPERO_wing"
    # --- transform ----------------------------------------------------------------------------------
    lever_arm_frd_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # marker origin -> CG, in body FRD
    latency_s: float = 0.0  # known source latency, subtracted from the receipt time (capture_ns)
    source_rate_hz: float = 100.0  # the source's frame rate: frame-number gaps give the gates' time base
    # --- validation and health ------------------------------------------------------------------------
    # the capture volume in the room frame as the mocap reports it (m; x forward, y left, z up): a pose
    # outside it is physically impossible (a spoofed or corrupt datagram) and rejected as "out_of_room"
    room_min_m: tuple[float, float, float] = (-100.0, -100.0, -10.0)
    room_max_m: tuple[float, float, float] = (100.0, 100.0, 100.0)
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
    natnet_local: str = "127.0.0.1"  # local interface address for the command and data sockets (rig: its WiFi address)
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
    # zenoh's own TLS for the mocap session (the same table as [ground.tls], docs/ground.md); empty: plain TCP
    zenoh_tls: ZenohTls = field(default_factory=ZenohTls)

    def validate(self) -> list[str]:
        """Every problem of this table, each naming its key and what to do (every value finite and physically
        meaningful: a corrupt or mistyped number must fail here, not at the first pose)."""
        p: list[str] = []
        names = [n for n in (self.body, self.rotor_body, self.wing_body) if n]
        if not self.body.strip():
            p.append('mocap.body: required, the vehicle\'s rigid-body name as the mocap system calls it (e.g. "SPERO")')
        for key, name in (("body", self.body), ("rotor_body", self.rotor_body), ("wing_body", self.wing_body)):
            if "\0" in name:
                p.append(f"mocap.{key}: {name!r} contains a NUL character; use the body's name as the mocap shows it")
            elif len(name.encode()) > 23 and self.source == "vicon":
                p.append(f"mocap.{key}: {name!r} is longer than the 23 bytes a Vicon object name can hold")
        if self.source not in SOURCES:
            p.append(f"mocap.source: {self.source!r} is not one of {', '.join(SOURCES)}")
        if _host_port(self.listen) is None:
            p.append(
                f'mocap.listen: {self.listen!r} is not "host:port" (e.g. "127.0.0.1:51001", or the rig\'s WiFi address)'
            )
        if self.source_host and not _unicast_ip(self.source_host):
            p.append(
                f"mocap.source_host: {self.source_host!r} is not one host's IP address; give the Vicon/Motive PC's "
                'address (e.g. "192.168.10.2"), or "" to accept any sender'
            )
        if not (self.rate_hz > 0.0):
            p.append(f"mocap.rate_hz: {self.rate_hz} must be above 0 (default 50 Hz)")
        elif not (self.rate_hz <= MAX_RATE_HZ):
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
        if not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 180.0) or not (-500.0 <= alt <= 10_000.0):
            p.append(
                f"mocap.origin_lla: {list(self.origin_lla)} is not [lat deg -90..90, lon deg -180..180, "
                "alt m -500..10000] (the flight room's position)"
            )
        if len(set(names)) != len(names):
            p.append('mocap.rotor_body / mocap.wing_body: each tracked body needs its own name (or "" for none)')
        if not all(abs(v) <= 2.0 for v in self.lever_arm_frd_m):  # NaN fails too
            p.append(
                f"mocap.lever_arm_frd_m: {list(self.lever_arm_frd_m)} must be three numbers within +-2 m "
                "(marker origin to CG, body FRD; the vehicle is 0.6 m across)"
            )
        if not (0.0 < self.source_rate_hz <= 10_000.0):
            p.append(f"mocap.source_rate_hz: {self.source_rate_hz} must be in (0, 10000] Hz (Vicon: 100)")
        if not (0.0 <= self.latency_s < 1.0):
            p.append(f"mocap.latency_s: {self.latency_s} must be in [0, 1) s (the source's known latency)")
        if not (0.0 < self.timeout_s <= 0.4):
            p.append(f"mocap.timeout_s: {self.timeout_s} must be in (0, 0.4] s: PX4 stops fusing after 400 ms")
        for key, vec in (("room_min_m", self.room_min_m), ("room_max_m", self.room_max_m)):
            if not all(abs(v) <= ROOM_LIMIT_M for v in vec):
                p.append(f"mocap.{key}: {list(vec)} must be three numbers within +-{ROOM_LIMIT_M:g} m (room frame)")
        if not all(lo < hi for lo, hi in zip(self.room_min_m, self.room_max_m, strict=True)):
            p.append(
                f"mocap.room_min_m {list(self.room_min_m)} must be below mocap.room_max_m {list(self.room_max_m)} "
                "on every axis (the capture volume, room frame: x forward, y left, z up)"
            )
        for key, val, top in (
            ("max_speed_m_s", self.max_speed_m_s, 1000.0),
            ("max_rate_rad_s", self.max_rate_rad_s, 1000.0),
            ("rotor_max_rate_rad_s", self.rotor_max_rate_rad_s, 10_000.0),
            ("agree_radius_m", self.agree_radius_m, 10.0),
            ("agree_angle_rad", self.agree_angle_rad, math.pi),
        ):
            if not (0.0 < val <= top):
                p.append(f"mocap.{key}: {val} must be in (0, {top:g}]")
        if not (1 <= self.reacquire_samples <= 1000):
            p.append(f"mocap.reacquire_samples: {self.reacquire_samples} must be in 1..1000")
        if not (2 <= self.frozen_frames <= 100_000):
            p.append(f"mocap.frozen_frames: {self.frozen_frames} must be in 2..100000")
        for key, val in (
            ("covariance_pos_m2", self.covariance_pos_m2),
            ("covariance_att_rad2", self.covariance_att_rad2),
            ("covariance_vel_m2_s2", self.covariance_vel_m2_s2),
        ):
            if not math.isnan(val) and not (0.0 <= val <= 1e6):
                p.append(f"mocap.{key}: {val} must be a variance in [0, 1e6], or nan for the EKF2 parameter")
        if not (0.0 < self.velocity_alpha <= 1.0):
            p.append(f"mocap.velocity_alpha: {self.velocity_alpha} must be in (0, 1]")
        if not (0.0 < self.velocity_beta < 2.0):
            p.append(f"mocap.velocity_beta: {self.velocity_beta} must be in (0, 2)")
        if not (4 + 1 + 75 <= self.block_size <= 65507):
            p.append(f"mocap.block_size: {self.block_size} must be in 80..65507 bytes")
        if not _ipv4(self.natnet_local):
            p.append(
                f"mocap.natnet_local: {self.natnet_local!r} must be this computer's IPv4 address on the Motive network"
            )
        if self.natnet_multicast and not (
            _ipv4(self.natnet_multicast) and ipaddress.ip_address(self.natnet_multicast).is_multicast
        ):
            p.append(
                f"mocap.natnet_multicast: {self.natnet_multicast!r} must be a multicast group such as "
                '"239.255.42.99", or ""'
            )
        if not (0 < self.natnet_data_port < 65536):
            p.append(f"mocap.natnet_data_port: {self.natnet_data_port} is not a port (1..65535)")
        if self.natnet_up_axis not in ("y", "z"):
            p.append(f'mocap.natnet_up_axis: {self.natnet_up_axis!r} must be "y" (Motive default) or "z"')
        if self.natnet_version and not re.match(r"^[34](\.\d+){0,3}$", self.natnet_version):
            p.append(f'mocap.natnet_version: {self.natnet_version!r}: use "" (ask the server), "3.x" or "4.x"')
        if not (0.0 < self.natnet_max_error_m <= 1.0):
            p.append(f"mocap.natnet_max_error_m: {self.natnet_max_error_m} must be in (0, 1] m")
        if not self.zenoh_key_expr:
            p.append("mocap.zenoh_key_expr: must not be empty")
        for key, eps in (("zenoh_connect", self.zenoh_connect), ("zenoh_listen", self.zenoh_listen)):
            for ep in eps:
                if not _ENDPOINT_RE.match(ep):
                    p.append(f'mocap.{key}: {ep!r} is not a zenoh endpoint such as "tcp/127.0.0.1:7447"')
        return p


def _ipv4(text: str) -> bool:
    try:
        return isinstance(ipaddress.ip_address(text), ipaddress.IPv4Address)
    except ValueError:
        return False


def _unicast_ip(text: str) -> bool:
    """One host's address: not unspecified (0.0.0.0), multicast or broadcast."""
    try:
        ip = ipaddress.ip_address(text)
    except ValueError:
        return False
    return not (ip.is_unspecified or ip.is_multicast or text == "255.255.255.255")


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
