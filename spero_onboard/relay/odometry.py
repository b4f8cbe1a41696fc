"""The pymavlink edge of the relay: an OdometryOut as a MAVLink ODOMETRY (#331) message."""

from __future__ import annotations

import math
from typing import Any

from spero_onboard.relay.messages import OdometryOut


def odometry_fields(odo: OdometryOut) -> tuple[Any, ...]:
    """The fields of ``mav.odometry_encode`` for ``odo`` (MAVLink 2), in its order: for ``FcPort.send_fields``
    ("odometry"). Angular rates are not estimated and go out as NaN."""
    return (
        odo.time_usec,
        odo.frame_id,
        odo.child_frame_id,
        odo.pos_ned_m[0],
        odo.pos_ned_m[1],
        odo.pos_ned_m[2],
        odo.q_frd_to_ned_wxyz,
        odo.vel_frd_m_s[0],
        odo.vel_frd_m_s[1],
        odo.vel_frd_m_s[2],
        math.nan,
        math.nan,
        math.nan,
        odo.pose_covariance,
        odo.velocity_covariance,
        odo.reset_counter,
        odo.estimator_type,
        odo.quality,
    )


def odometry_message(mav: Any, odo: OdometryOut) -> Any:
    """``mav``: a pymavlink ``MAVLink`` instance (MAVLink 2); returns a ``MAVLink_odometry_message`` for
    ``mav.send``: the message of ``odometry_fields``."""
    return mav.odometry_encode(*odometry_fields(odo))
