"""What the daemon would forward for one untrusted mocap datagram (shared by the Vicon, NatNet and zenoh fuzz
targets): the datagram decoded by the source's own decoder and ingested by a ``MocapRelay`` that has one valid
pose already (``primer``), exactly as ``DaemonCore.on_mocap`` does; the answer is the ODOMETRY it would send.

``check_forwarded`` names any impossible value in it: outside float32, non-finite, outside the configured room,
an unnormalised quaternion, a jump from the primer faster than the speed gate allows, a velocity faster than
the gate. "Forwarded" is this boundary: what parse + relay would hand the links (SPEC section 3, "Trust")."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.source import MocapDecoder
from spero_onboard.relay.messages import OdometryOut
from spero_onboard.relay.relay import MocapRelay

FLOAT32_MAX = 3.4028234663852886e38
T_PRIMER_NS = 5_000_000_000
T_INPUT_NS = T_PRIMER_NS + 10_000_000


def forwarded(
    cfg: MocapConfig, decoder: Callable[[], MocapDecoder], primer: list[bytes], data: bytes
) -> list[OdometryOut]:
    """The ODOMETRY a fresh decoder + relay send for ``data`` after the ``primer`` datagrams (10 ms before it)."""
    dec = decoder()
    relay = MocapRelay(cfg)
    for p in primer:
        relay.ingest(dec.decode(p, T_PRIMER_NS), T_PRIMER_NS)
    relay.ingest([], T_PRIMER_NS)
    return relay.ingest(dec.decode(data, T_INPUT_NS), T_INPUT_NS)


def check_forwarded(
    cfg: MocapConfig, primer_pos_ned_m: tuple[float, float, float]
) -> Callable[[bytes, object], str | None]:
    lo, hi = cfg.room_min_m, cfg.room_max_m
    # room frame (x fwd, y left, z up) -> NED: (x, -y, -z), plus at most the lever arm
    arm = math.sqrt(sum(v * v for v in cfg.lever_arm_frd_m)) + 1e-9
    box = ((lo[0], hi[0]), (-hi[1], -lo[1]), (-hi[2], -lo[2]))
    dt_s = (T_INPUT_NS - T_PRIMER_NS) * 1e-9 + cfg.timeout_s  # the widest time base the gate allows

    def check(_data: bytes, result: object) -> str | None:
        assert isinstance(result, list)
        for odo in result:
            assert isinstance(odo, OdometryOut)
            values: list[Any] = [*odo.pos_ned_m, *odo.q_frd_to_ned_wxyz, *odo.vel_frd_m_s]
            values += [*odo.pose_covariance, *odo.velocity_covariance]
            if any(not (math.isnan(v) or abs(v) <= FLOAT32_MAX) for v in values):
                return f"a value outside float32 forwarded: {values}"
            if not all(math.isfinite(v) for v in (*odo.pos_ned_m, *odo.q_frd_to_ned_wxyz)):
                return f"non-finite pose forwarded: {odo.pos_ned_m} {odo.q_frd_to_ned_wxyz}"
            for v, (a, b) in zip(odo.pos_ned_m, box, strict=True):
                if not (a - arm <= v <= b + arm):
                    return f"position {odo.pos_ned_m} outside the room forwarded"
            n = math.sqrt(sum(c * c for c in odo.q_frd_to_ned_wxyz))
            if abs(n - 1.0) > 1e-5:
                return f"quaternion of norm {n!r} forwarded (PX4 drops |1-|q|| > 1e-5)"
            jump = math.dist(odo.pos_ned_m, primer_pos_ned_m)
            if odo.reset_counter == 0 and jump > cfg.max_speed_m_s * dt_s + 1e-6:
                return f"a jump of {jump:.3g} m in 10 ms forwarded without a reset (speed gate {cfg.max_speed_m_s} m/s)"
            vel = [v for v in odo.vel_frd_m_s if not math.isnan(v)]
            if vel and math.sqrt(sum(v * v for v in vel)) > cfg.max_speed_m_s:
                return f"velocity {odo.vel_frd_m_s} faster than the gate forwarded"
            if not (0 <= odo.time_usec < 2**64 and 0 <= odo.reset_counter < 256 and -1 <= odo.quality <= 100):
                return f"time_usec {odo.time_usec}, reset_counter {odo.reset_counter} or quality {odo.quality}: range"
        return None

    return check
