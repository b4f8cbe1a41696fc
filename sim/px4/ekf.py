"""A stand-in for PX4's EKF2 as seen from outside with external vision (SPEC section 3). Pure: time is
passed in; the board decides which clock a sample's time comes from (arrival until TIMESYNC converges,
``time_usec`` mapped through the offset after).

Model: position = last fused vision position, blended with the prediction (gain ``fusion_gain``), and
propagated with the true velocity (the IMU is good); a ``reset_counter`` change or the first sample jumps
the estimate to the measurement. Attitude comes from the plant truth (IMU), heading included.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

# MAVLink constants used here (common.xml)
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_LOCAL_FRD = 20
MAV_FRAME_BODY_FRD = 12
MAV_ESTIMATOR_TYPE_VISION = 2
MAV_ESTIMATOR_TYPE_VIO = 3
MAV_ESTIMATOR_TYPE_MOCAP = 6

EV_MIN_INTERVAL_S = 0.010  # EKF2: samples closer than this are dropped ("EV data too fast")
EV_TIMEOUT_S = 0.400  # fusion stops after this long without samples
# After fusion stops PX4's EKF2 dead-reckons on the IMU and keeps its local position valid for up to
# EKF2_NOAID_TOUT (default 5 s); only then is the position invalid and the failsafe acts. The stand-in
# dead-reckons on the plant's true velocity, so its estimate does not drift in that window (a limit).
NOAID_TIMEOUT_S = 5.0
QUAT_NORM_TOL = 1e-5  # |1 - |q|| above this: dropped silently


@dataclass(slots=True)
class EkfCounters:
    fused: int = 0
    resets: int = 0
    drops: dict[str, int] = field(
        default_factory=lambda: {
            "bad_quaternion": 0,
            "too_fast": 0,
            "mocap_estimator": 0,
            "att_pos_mocap": 0,
            "bad_frame": 0,
            "non_finite": 0,
            "ev_ctrl_off": 0,
            "low_quality": 0,
        }
    )


class EkfStandIn:
    def __init__(
        self,
        noise_std_m: float = 0.0,
        fusion_gain: float = 0.5,
        seed: int = 0,
        noaid_timeout_s: float = NOAID_TIMEOUT_S,
    ) -> None:
        self.noaid_timeout_s = noaid_timeout_s
        self.fusing = False  # a vision sample within EV_TIMEOUT_S (fusion active)
        self.noise_std_m = noise_std_m
        self.fusion_gain = fusion_gain
        self._rng = random.Random(seed)
        self.counters = EkfCounters()
        self.reset()

    # --- state -----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Fresh boot: no fusion, no origin. Counters survive (they are the test's view)."""
        self._pos = [0.0, 0.0, 0.0]
        self._vel = (0.0, 0.0, 0.0)
        self._est_time_s = 0.0
        self._last_sample_time_s: float | None = None
        self._last_arrival_s: float | None = None
        self._last_reset_counter: int | None = None
        self._fusion_started = False
        self.heading_ok = False  # last fused sample was in a frame with a known heading (LOCAL_NED)
        self.origin_set = False
        self.origin_lla: tuple[float, float, float] | None = None
        self.local_z_offset_m = 0.0  # added to the reported down position (origin-before-fusion effect)
        self.navigating = False
        self.fusing = False
        self._q = (1.0, 0.0, 0.0, 0.0)
        self._rates = (0.0, 0.0, 0.0)

    @property
    def fused_count(self) -> int:
        return self.counters.fused

    @property
    def drops(self) -> dict[str, int]:
        return self.counters.drops

    @property
    def fusion_started(self) -> bool:
        return self._fusion_started

    # --- inputs ----------------------------------------------------------------------------------------
    def set_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN. Before vision fusion started, the local z is shifted by the altitude: the
        vehicle believes it is ``alt_m`` metres below where it is (reported down position larger by alt)."""
        if not self._fusion_started and not self.origin_set:
            self.local_z_offset_m = alt_m
        self.origin_set = True
        self.origin_lla = (lat_deg, lon_deg, alt_m)

    def ignore_att_pos_mocap(self) -> None:
        self.counters.drops["att_pos_mocap"] += 1

    def on_vision(
        self,
        arrival_s: float,
        sample_time_s: float,
        *,
        pos_ned_m: tuple[float, float, float],
        q_wxyz: tuple[float, float, float, float] | None,
        frame_id: int,
        reset_counter: int,
        estimator_type: int = MAV_ESTIMATOR_TYPE_VISION,
    ) -> bool:
        """One external-vision sample (ODOMETRY, or VISION_POSITION_ESTIMATE with ``q_wxyz`` None: it carries
        Euler angles, always normalised). Returns True when fused."""
        d = self.counters.drops
        if estimator_type == MAV_ESTIMATOR_TYPE_MOCAP:
            d["mocap_estimator"] += 1
            return False
        if not all(math.isfinite(v) for v in pos_ned_m):
            d["non_finite"] += 1
            return False
        if q_wxyz is not None:
            n = math.sqrt(sum(c * c for c in q_wxyz))
            if not math.isfinite(n) or abs(1.0 - n) > QUAT_NORM_TOL:
                d["bad_quaternion"] += 1
                return False
        if frame_id not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD):
            d["bad_frame"] += 1
            return False
        if self._last_sample_time_s is not None and sample_time_s - self._last_sample_time_s < EV_MIN_INTERVAL_S:
            d["too_fast"] += 1
            return False
        self._last_sample_time_s = sample_time_s
        self._last_arrival_s = arrival_s
        noisy = (
            pos_ned_m
            if self.noise_std_m <= 0.0
            else tuple(v + self._rng.gauss(0.0, self.noise_std_m) for v in pos_ned_m)
        )
        jump = (not self._fusion_started) or (
            self._last_reset_counter is not None and reset_counter != self._last_reset_counter
        )
        if jump:
            if self._fusion_started:
                self.counters.resets += 1
            self._pos = [noisy[0], noisy[1], noisy[2]]
        else:
            # predicted position at the sample's time, from the estimate at _est_time_s
            dt = sample_time_s - self._est_time_s
            g = self.fusion_gain
            for i in range(3):
                pred = self._pos[i] + self._vel[i] * dt
                self._pos[i] = pred + g * (noisy[i] - pred)
        self._est_time_s = sample_time_s
        self._last_reset_counter = reset_counter
        self._fusion_started = True
        self.heading_ok = frame_id == MAV_FRAME_LOCAL_NED
        self.counters.fused += 1
        self.navigating = True
        self.fusing = True
        return True

    def step(
        self,
        now_s: float,
        vel_ned_m_s: tuple[float, float, float],
        q_wxyz: tuple[float, float, float, float],
        rates_frd_rad_s: tuple[float, float, float],
    ) -> None:
        """Propagate with the IMU (true velocity, attitude) and time out fusion after 400 ms."""
        if self._fusion_started:
            dt = now_s - self._est_time_s
            if dt > 0.0:
                p = self._pos
                p[0] += vel_ned_m_s[0] * dt
                p[1] += vel_ned_m_s[1] * dt
                p[2] += vel_ned_m_s[2] * dt
                self._est_time_s = now_s
        self._vel = vel_ned_m_s
        self._q = q_wxyz
        self._rates = rates_frd_rad_s
        since = math.inf if self._last_arrival_s is None else now_s - self._last_arrival_s
        if since > EV_TIMEOUT_S:
            self.fusing = False  # "EV data stopped": fusion stops after 400 ms
        if since > self.noaid_timeout_s:
            self.navigating = False  # dead reckoning over: local position invalid

    # --- outputs ---------------------------------------------------------------------------------------
    @property
    def pos_ned_m(self) -> tuple[float, float, float]:
        """The estimate in the board's local frame (what LOCAL_POSITION_NED says)."""
        return (self._pos[0], self._pos[1], self._pos[2] + self.local_z_offset_m)

    @property
    def vel_ned_m_s(self) -> tuple[float, float, float]:
        return self._vel

    @property
    def q_wxyz(self) -> tuple[float, float, float, float]:
        return self._q

    @property
    def rates_frd_rad_s(self) -> tuple[float, float, float]:
        return self._rates

    def euler_rad(self) -> tuple[float, float, float]:
        return quat_to_euler(self._q)

    def status(self) -> EkfStatus:
        """What PX4's estimator reports about itself (ESTIMATOR_STATUS flags, the local position's validity)."""
        return EkfStatus(
            attitude_valid=True,  # attitude from the (ideal) IMU
            xy_valid=self.navigating,
            z_valid=self.navigating,
            fusing_vision=self.fusing,
            dead_reckoning=self.navigating and not self.fusing,
        )


@dataclass(frozen=True, slots=True)
class EkfStatus:
    """The estimator's own view of its solution (EKF2: vehicle_local_position xy_valid/z_valid, the control
    status's ev_pos, inertial dead reckoning). Both the EKF stand-in and the new EKF provide ``status()``."""

    attitude_valid: bool
    xy_valid: bool  # local horizontal position valid (LOCAL_POSITION_NED is sent valid or not)
    z_valid: bool  # local vertical position valid
    fusing_vision: bool  # external vision fused recently (EKF2 ev_pos / ev_hgt)
    dead_reckoning: bool  # valid only by inertial dead reckoning (no aiding for up to EKF2_NOAID_TOUT)


def quat_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a w,x,y,z quaternion, aerospace Z-Y-X convention."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
