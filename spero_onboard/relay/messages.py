"""What the relay hands the links, the state machine and telemetry."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from spero_onboard.core.frozen import fast_init

NAN = math.nan
NAN3 = (NAN, NAN, NAN)
MAV_ESTIMATOR_TYPE_VISION = 2  # MAVLink MAV_ESTIMATOR_TYPE_VISION (3 is VIO)
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12


@fast_init
@dataclass(frozen=True, slots=True)
class OdometryOut:
    """One ODOMETRY (#331) for both FCs, per SPEC section 3."""

    time_usec: int  # capture time on the daemon's monotonic clock (us)
    pos_ned_m: tuple[float, float, float]
    q_frd_to_ned_wxyz: tuple[float, float, float, float]  # normalised, |1-|q|| < 1e-6
    vel_frd_m_s: tuple[float, float, float] = NAN3  # NaN when not estimated
    pose_covariance: tuple[float, ...] = (NAN,) + (0.0,) * 20  # 21, upper triangle of x y z roll pitch yaw
    velocity_covariance: tuple[float, ...] = (NAN,) + (0.0,) * 20
    reset_counter: int = 0
    quality: int = 0  # 0 unknown, 1..100, -1 failed
    estimator_type: int = MAV_ESTIMATOR_TYPE_VISION
    frame_id: int = MAV_FRAME_LOCAL_NED
    child_frame_id: int = MAV_FRAME_BODY_FRD
    frame_number: int = 0  # the source's frame number (for logs; not sent)


@fast_init
@dataclass(frozen=True, slots=True)
class BodyPose:
    """Latest validated pose of a tracked body, in NED (world) / FRD (body)."""

    body: str
    source: str
    frame_number: int
    capture_ns: int
    pos_ned_m: tuple[float, float, float]
    q_frd_to_ned_wxyz: tuple[float, float, float, float]
    vel_ned_m_s: tuple[float, float, float] | None = None  # when velocity estimation is on and settled


@fast_init
@dataclass(frozen=True, slots=True)
class MocapHealth:
    healthy: bool
    age_s: float  # since the newest accepted vehicle pose was captured (inf when none yet)
    rate_hz: float  # accepted vehicle poses over the last second
    reset_counter: int
    counters: Mapping[str, int] = field(default_factory=dict)  # rejections by reason, plus totals
