"""The emulated boards' estimator: a small EKF2 with external vision (SPEC section 3), pure (time is passed in).

It keeps what PX4's EKF2 does that the daemon and the vehicle can observe, on a smaller filter:

- **Two time horizons** (EKF2's design). The filter ("core") runs ``EKF2_DELAY_MAX`` behind: each IMU sample
  waits in a buffer of ``EKF2_DELAY_MAX / EKF2_PREDICT_US`` samples (200 ms / 10 ms = 20: the core lags by
  190 ms) and a vision sample is fused when the core's time passes the sample's time. An output predictor
  integrates every IMU sample at once and is pulled towards the core (PX4's ``OutputPredictor``:
  ``EKF2_TAU_VEL`` / ``EKF2_TAU_POS`` complementary filters on the output history, a delta-angle correction for
  the attitude). What the controllers and LOCAL_POSITION_NED / ATTITUDE see is the output predictor's state.
- **Vision timing.** A sample's time is the board's (arrival until TIMESYNC converges, then ``time_usec``
  through the offset: the board decides) minus ``EKF2_EV_DELAY`` minus half a filter period; one closer than
  10 ms to the newest buffered sample is dropped ("EV data too fast"); samples arriving between two board
  steps wait in the buffer. Of the samples older than the core's time, the newest (if less than 100 ms older)
  is fused and the older ones dropped (``pop_first_older_than``). Fusion starts only on a sample less than
  200 ms after the previous one (``EV_MAX_INTERVAL``; so at 1 Hz it never starts) and stops 400 ms (core time)
  after the last sample ("vision data stopped"); starting (again) resets position, height and yaw to the
  vision. A new ``reset_counter`` resets them too. Innovations beyond ``EKF2_EVP_GATE`` (position, height) or
  ``EKF2_HDG_GATE`` (yaw) standard deviations are rejected; rejected for ``EKF2_NOAID_TOUT``, it resets.
- **Dead reckoning.** Without vision the core integrates the IMU alone (gravity fusion levels it, as EKF2
  does without horizontal aiding), so the estimate drifts with the IMU's errors; the local position stays
  valid ``EKF2_NOAID_TOUT`` after the last fused sample, then ``navigating`` is false.
- Estimator type MOCAP, unnormalised quaternions (|1 - |q|| > 1e-5), non-finite positions and unknown frames are
  dropped before anything else. The origin sent before fusion starts shifts the reported z (SPEC section 3).

The filter: nominal position, velocity, attitude quaternion, gyro bias (3) and the body-z accelerometer bias,
propagated with PX4's equations (delta angle then delta velocity in the new attitude, trapezoidal position).
Its covariance is split into three small blocks that share the work: north and east (same dynamics in the
small-angle, near-level linearisation, so one 4 x 4 covariance serves both) over position, velocity, the tilt
about the other horizontal axis (coupled by the measured vertical specific force) and the gyro bias about it;
down over position, velocity and accelerometer bias; yaw and its gyro bias. Process noise from EKF2_GYR_NOISE,
EKF2_ACC_NOISE, EKF2_GYR_B_NOISE, EKF2_ACC_B_NOISE (PX4's defaults: the filter's assumptions, not the sensor's).
Kept besides vision: gravity fusion (the accelerometer as the vertical, without horizontal aiding) and the
at-rest zero-gyro update (``at_rest``, set by the board). Left out: the horizontal accelerometer biases (in
hover they are indistinguishable from tilt, so they show up as a tilt estimate error of bias / g, as they do
in EKF2 until the vehicle manoeuvres), the cross-covariance between the blocks (so under strong horizontal
acceleration tilt and yaw errors are corrected more slowly than in EKF2), magnetometer, GNSS, baro, and PX4's
fake-position / zero-velocity fusion, which here is a core that holds position and velocity still until vision
fusion first starts.
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from sim.px4.mc_control import quat_mul
from spero_onboard.core.params import GRAVITY_M_S2

if TYPE_CHECKING:
    from sim.px4.imu import ImuSample
    from sim.px4.params import ParamStore

# MAVLink constants used here (common.xml)
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_LOCAL_FRD = 20
MAV_FRAME_BODY_FRD = 12
MAV_ESTIMATOR_TYPE_VISION = 2
MAV_ESTIMATOR_TYPE_VIO = 3
MAV_ESTIMATOR_TYPE_MOCAP = 6

EV_MIN_INTERVAL_S = 0.010  # EKF2: samples closer than this are dropped ("EV data too fast")
EV_MAX_INTERVAL_S = 0.200  # EKF2's EV_MAX_INTERVAL: fusion (re)starts only on samples closer than this
EV_TIMEOUT_S = 0.400  # 2 x EV_MAX_INTERVAL: fusion stops this long (core time) after the last sample
EV_MAX_AGE_S = 0.100  # a sample older than the core's time by more than this is never fused
NOAID_TIMEOUT_S = 5.0  # EKF2_NOAID_TOUT default
QUAT_NORM_TOL = 1e-5  # |1 - |q|| above this: dropped silently
GYRO_BIAS_LIMIT_RAD_S = 0.15  # EKF2_GYR_B_LIM
ACCEL_BIAS_LIMIT_M_S2 = 0.4  # EKF2_ABL_LIM
INITIAL_VEL_STD_M_S = 0.5  # velocity uncertainty when vision fusion first starts (the core held it at 0)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class EkfParams:
    """The EKF2 parameters the estimator reads (PX4 v1.15 defaults; ``from_params`` takes the board's file)."""

    ev_ctrl: int = 11  # EKF2_EV_CTRL bits: 0 horizontal position, 1 vertical position, 3 yaw
    ev_delay_s: float = 0.0  # EKF2_EV_DELAY
    delay_max_s: float = 0.2  # EKF2_DELAY_MAX
    predict_s: float = 0.01  # EKF2_PREDICT_US
    noaid_timeout_s: float = NOAID_TIMEOUT_S  # EKF2_NOAID_TOUT
    ev_noise_md: int = 0  # EKF2_EV_NOISE_MD: 0 = the message's variance, bounded below by the parameters
    evp_noise_m: float = 0.1  # EKF2_EVP_NOISE
    eva_noise_rad: float = 0.1  # EKF2_EVA_NOISE
    evp_gate_sd: float = 5.0  # EKF2_EVP_GATE
    hdg_gate_sd: float = 2.6  # EKF2_HDG_GATE (EV yaw)
    gyr_noise_rad_s: float = 0.015  # EKF2_GYR_NOISE
    acc_noise_m_s2: float = 0.35  # EKF2_ACC_NOISE
    gyr_b_noise_rad_s2: float = 0.001  # EKF2_GYR_B_NOISE
    acc_b_noise_m_s3: float = 0.003  # EKF2_ACC_B_NOISE
    grav_noise_g: float = 1.0  # EKF2_GRAV_NOISE
    angerr_init_rad: float = 0.1  # EKF2_ANGERR_INIT
    gbias_init_rad_s: float = 0.1  # EKF2_GBIAS_INIT
    abias_init_m_s2: float = 0.2  # EKF2_ABIAS_INIT
    tau_vel_s: float = 0.25  # EKF2_TAU_VEL
    tau_pos_s: float = 0.25  # EKF2_TAU_POS

    @classmethod
    def from_params(cls, p: ParamStore) -> EkfParams:
        d = cls()
        return cls(
            ev_ctrl=int(p.get("EKF2_EV_CTRL", d.ev_ctrl)),
            ev_delay_s=p.get("EKF2_EV_DELAY", d.ev_delay_s * 1e3) / 1e3,
            delay_max_s=p.get("EKF2_DELAY_MAX", d.delay_max_s * 1e3) / 1e3,
            predict_s=p.get("EKF2_PREDICT_US", d.predict_s * 1e6) / 1e6,
            noaid_timeout_s=p.get("EKF2_NOAID_TOUT", d.noaid_timeout_s * 1e6) / 1e6,
            ev_noise_md=int(p.get("EKF2_EV_NOISE_MD", d.ev_noise_md)),
            evp_noise_m=p.get("EKF2_EVP_NOISE", d.evp_noise_m),
            eva_noise_rad=p.get("EKF2_EVA_NOISE", d.eva_noise_rad),
            evp_gate_sd=p.get("EKF2_EVP_GATE", d.evp_gate_sd),
            hdg_gate_sd=p.get("EKF2_HDG_GATE", d.hdg_gate_sd),
            gyr_noise_rad_s=p.get("EKF2_GYR_NOISE", d.gyr_noise_rad_s),
            acc_noise_m_s2=p.get("EKF2_ACC_NOISE", d.acc_noise_m_s2),
            gyr_b_noise_rad_s2=p.get("EKF2_GYR_B_NOISE", d.gyr_b_noise_rad_s2),
            acc_b_noise_m_s3=p.get("EKF2_ACC_B_NOISE", d.acc_b_noise_m_s3),
            grav_noise_g=p.get("EKF2_GRAV_NOISE", d.grav_noise_g),
            angerr_init_rad=p.get("EKF2_ANGERR_INIT", d.angerr_init_rad),
            gbias_init_rad_s=p.get("EKF2_GBIAS_INIT", d.gbias_init_rad_s),
            abias_init_m_s2=p.get("EKF2_ABIAS_INIT", d.abias_init_m_s2),
            tau_vel_s=p.get("EKF2_TAU_VEL", d.tau_vel_s),
            tau_pos_s=p.get("EKF2_TAU_POS", d.tau_pos_s),
        )


@dataclass(frozen=True, slots=True)
class EkfStatus:
    """What EKF2 says about itself (estimator_status flags; LOCAL_POSITION_NED validity)."""

    attitude_valid: bool  # tilt aligned from the accelerometer
    heading_valid: bool  # yaw aligned (to the vision's yaw)
    xy_valid: bool  # horizontal position: aiding, or dead reckoning for less than EKF2_NOAID_TOUT
    z_valid: bool
    v_xy_valid: bool
    v_z_valid: bool
    fusing_vision: bool  # vision position or height fusion active (stops 400 ms after the last sample)
    dead_reckoning: bool  # position still valid, but no vision fused: the IMU alone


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
            "too_old": 0,  # older than the core's time by more than 100 ms, or overtaken by a newer one
            "rejected": 0,  # innovation beyond the gate
        }
    )


@dataclass(frozen=True, slots=True)
class _EvSample:
    t_s: float  # on the core's time line (delay applied)
    pos: Vec3
    yaw: float  # NaN: none
    frame_id: int
    reset_counter: int
    pos_var: Vec3
    yaw_var: float


def _clamp(x: float, lim: float) -> float:
    return -lim if x < -lim else lim if x > lim else x


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _rotvec_quat(ax: float, ay: float, az: float) -> Quat:
    """The quaternion of a small rotation vector (second order, normalised by the caller)."""
    n2 = ax * ax + ay * ay + az * az
    k = 0.5 - n2 / 48.0
    return (1.0 - n2 / 8.0, k * ax, k * ay, k * az)


def _qnorm(q: Quat) -> Quat:
    w, x, y, z = q
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * n, x * n, y * n, z * n)


def _integrate(q: Quat, ax: float, ay: float, az: float) -> Quat:
    """``q`` turned by the body-frame rotation vector (ax, ay, az), normalised: q * dq (PX4's order)."""
    n2 = ax * ax + ay * ay + az * az
    k = 0.5 - n2 / 48.0
    dw, dx, dy, dz = 1.0 - n2 / 8.0, k * ax, k * ay, k * az
    aw, bx, by, bz = q
    w = aw * dw - bx * dx - by * dy - bz * dz
    x = aw * dx + bx * dw + by * dz - bz * dy
    y = aw * dy - bx * dz + by * dw + bz * dx
    z = aw * dz + bx * dy - by * dx + bz * dw
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * n, x * n, y * n, z * n)


def _yaw(q: Quat) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class _Output:
    """PX4's output predictor: the state at the newest IMU time, kept close to the core by complementary
    filters. Its history (one entry per IMU sample, as long as the IMU buffer) is corrected as a whole by
    constant position/velocity offsets, kept here as running sums so that a correction costs O(1)."""

    __slots__ = ("cp", "cv", "dang_corr", "hist", "p", "pos_int", "q", "v", "vel_int")

    def __init__(self) -> None:
        self.q: Quat = (1.0, 0.0, 0.0, 0.0)
        self.v = [0.0, 0.0, 0.0]
        self.p = [0.0, 0.0, 0.0]
        self.cv = [0.0, 0.0, 0.0]  # corrections applied to the history since each entry was stored
        self.cp = [0.0, 0.0, 0.0]
        self.dang_corr: Vec3 = (0.0, 0.0, 0.0)
        self.vel_int = [0.0, 0.0, 0.0]
        self.pos_int = [0.0, 0.0, 0.0]
        # (q, v - cv, p - cp) at each stored IMU time
        self.hist: deque[tuple[Quat, Vec3, Vec3]] = deque()

    def push(self) -> None:
        v, p, cv, cp = self.v, self.p, self.cv, self.cp
        raw_v = (v[0] - cv[0], v[1] - cv[1], v[2] - cv[2])
        self.hist.append((self.q, raw_v, (p[0] - cp[0], p[1] - cp[1], p[2] - cp[2])))

    def shift(self, dv: Vec3 | None, dp: Vec3 | None) -> None:
        """Add ``dv`` / ``dp`` to the whole history and the newest state (a correction or a core reset)."""
        if dv is not None:
            cv, v = self.cv, self.v
            a, b, c = dv
            cv[0] += a
            cv[1] += b
            cv[2] += c
            v[0] += a
            v[1] += b
            v[2] += c
        if dp is not None:
            cp, p = self.cp, self.p
            a, b, c = dp
            cp[0] += a
            cp[1] += b
            cp[2] += c
            p[0] += a
            p[1] += b
            p[2] += c

    def rotate(self, dq: Quat) -> None:
        """A core attitude reset (nav-frame ``dq`` on the left) applied to the history and the newest state."""
        self.q = _qnorm(quat_mul(dq, self.q))
        self.hist = deque((_qnorm(quat_mul(dq, q)), v, p) for q, v, p in self.hist)


class EkfStandIn:
    """See the module docstring. Driving: ``on_vision(...)`` whenever a sample arrives (between steps is fine),
    ``step(now_s, imu_sample)`` once per board step with the IMU's increments since the last one."""

    def __init__(
        self,
        params: EkfParams | None = None,
        *,
        noise_std_m: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.params = params if params is not None else EkfParams()
        self.noise_std_m = noise_std_m  # a test hook: gaussian noise added to each vision position
        self._rng = random.Random(seed)
        self.counters = EkfCounters()
        # PX4's vehicle_local_position reset counters and the last reset's step (what the flight tasks read to
        # move their setpoints with a reset, FlightTask::_checkEkfResetCounters); monotonic across reboots here
        self.xy_reset_counter = 0
        self.delta_xy = (0.0, 0.0)
        self.z_reset_counter = 0
        self.delta_z = 0.0
        self.heading_reset_counter = 0
        self.delta_heading = 0.0
        self.reset()

    # --- state -----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Fresh boot: no alignment, no fusion, no origin. Counters survive (they are the test's view)."""
        prm = self.params
        self._n_buf = max(2, math.ceil(prm.delay_max_s / prm.predict_s - 1e-9))
        self._imu_buf: deque[ImuSample] = deque()
        self._out = _Output()
        self._euler_for: Quat | None = None  # the output attitude euler_rad() last converted, and its angles
        self._euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._ev_buf: list[_EvSample] = []
        self._ev_last_push_t: float | None = None  # the newest buffered sample's time ("too fast" check)
        self._ev_last_push_arrival_s = -math.inf
        self._ev_prev_t = -math.inf  # the last popped sample's time (core time line)
        self._ev_prev_reset_counter = 0
        # core state
        self._p = [0.0, 0.0, 0.0]
        self._v = [0.0, 0.0, 0.0]
        self._q: Quat = (1.0, 0.0, 0.0, 0.0)
        self._bg = [0.0, 0.0, 0.0]
        self._baz = 0.0
        self._cz = 1.0  # R22 of the core attitude (accelerometer-bias coupling)
        self._c = GRAVITY_M_S2  # -(vertical specific force), the tilt -> horizontal acceleration coupling
        self._f_last: Vec3 = (0.0, 0.0, -GRAVITY_M_S2)  # the last core sample's specific force (NED), for gravity
        # covariance blocks (upper triangles): horizontal [p v tilt bias], vertical [p v abias], yaw [psi bias]
        a2 = prm.angerr_init_rad**2
        g2 = prm.gbias_init_rad_s**2
        self._h = [1.0, 0.0, 0.0, 0.0, INITIAL_VEL_STD_M_S**2, 0.0, 0.0, a2, 0.0, g2]
        self._vz = [1.0, 0.0, 0.0, INITIAL_VEL_STD_M_S**2, 0.0, prm.abias_init_m_s2**2]
        self._yw = [math.pi**2, 0.0, g2]
        self._t_delayed = -math.inf
        self._t_latest = -math.inf
        self._tilt_align = False
        self._yaw_align = False
        self._ev_pos = False
        self._ev_hgt = False
        self._ev_yaw = False
        self._fusion_started = False
        self._last_hpos_fuse_t = -math.inf
        self._last_hgt_fuse_t = -math.inf
        self._rates: Vec3 = (0.0, 0.0, 0.0)
        self._dt_avg = prm.predict_s
        self._zg = [0.0, 0.0, 0.0, 0.0]  # zero-gyro update: summed delta angles (3) and time
        self._phi = [0.0, 0.0, 0.0]  # this step's attitude error estimate (nav frame), applied once at its end
        self._dbias = [0.0, 0.0, 0.0]  # and its gyro-bias error estimate (nav frame)
        self.at_rest = False  # the board's say: on the ground, disarmed, still (EKF2's vehicle_at_rest)
        self.heading_ok = False  # last fused sample was in a frame with a known heading (LOCAL_NED)
        self.origin_set = False
        self.origin_lla: tuple[float, float, float] | None = None
        self.local_z_offset_m = 0.0  # added to the reported down position (origin-before-fusion effect)
        self.navigating = False
        self.fusing = False

    @property
    def fused_count(self) -> int:
        return self.counters.fused

    @property
    def drops(self) -> dict[str, int]:
        return self.counters.drops

    @property
    def fusion_started(self) -> bool:
        return self._fusion_started

    @property
    def attitude_valid(self) -> bool:
        """Tilt aligned (EKF2's tilt_align): from then on the attitude is an estimate."""
        return self._tilt_align

    @property
    def last_sample_time_s(self) -> float:
        """The time of the last vision sample the core took from its buffer, on the core's time line (its
        board time less EKF2_EV_DELAY and half a filter period); -inf before the first."""
        return self._ev_prev_t

    @property
    def delayed_time_s(self) -> float:
        """The core's time (the fusion horizon): the board time of the IMU sample it last processed."""
        return self._t_delayed

    def status(self) -> EkfStatus:
        xy = self.navigating
        z = self._fusion_started and self._t_delayed - self._last_hgt_fuse_t <= self.params.noaid_timeout_s
        return EkfStatus(
            attitude_valid=self._tilt_align,
            heading_valid=self._yaw_align,
            xy_valid=xy,
            z_valid=z,
            v_xy_valid=xy,
            v_z_valid=z,
            fusing_vision=self.fusing,
            dead_reckoning=xy and not self._ev_pos,
        )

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
        yaw_rad: float | None = None,
        pos_var_m2: Vec3 | None = None,
        yaw_var_rad2: float | None = None,
    ) -> bool:
        """One external-vision sample (ODOMETRY, or VISION_POSITION_ESTIMATE with ``q_wxyz`` None and its
        ``yaw_rad``: it carries Euler angles, always normalised), arriving at ``arrival_s``, taken at
        ``sample_time_s`` (board time). Returns True when buffered for fusion; it is fused when the core's
        time passes it (see the module docstring). ``pos_var_m2`` / ``yaw_var_rad2``: the message's variances
        (None or NaN: EKF2_EVP_NOISE / EKF2_EVA_NOISE)."""
        d = self.counters.drops
        if estimator_type == MAV_ESTIMATOR_TYPE_MOCAP:
            d["mocap_estimator"] += 1
            return False
        x, y, z = pos_ned_m
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            d["non_finite"] += 1
            return False
        yaw = math.nan if yaw_rad is None else yaw_rad
        if q_wxyz is not None:
            qw, qx, qy, qz = q_wxyz
            n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)  # the sum in order, as sum() did (Python 3.11)
            if not math.isfinite(n) or abs(1.0 - n) > QUAT_NORM_TOL:
                d["bad_quaternion"] += 1
                return False
            yaw = _yaw(q_wxyz)
        if frame_id not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD):
            d["bad_frame"] += 1
            return False
        prm = self.params
        t_ev = sample_time_s - prm.ev_delay_s - 0.5 * self._dt_avg
        last = self._ev_last_push_t
        if last is not None and t_ev < last + EV_MIN_INTERVAL_S - 1e-9:
            d["too_fast"] += 1
            return False
        if self.noise_std_m > 0.0:
            g = self._rng.gauss
            s = self.noise_std_m
            x, y, z = x + g(0.0, s), y + g(0.0, s), z + g(0.0, s)
        pmin = prm.evp_noise_m**2
        if (
            prm.ev_noise_md == 0
            and pos_var_m2 is not None
            and math.isfinite(pos_var_m2[0])
            and math.isfinite(pos_var_m2[1])
            and math.isfinite(pos_var_m2[2])
        ):
            pv: Vec3 = (max(pmin, pos_var_m2[0]), max(pmin, pos_var_m2[1]), max(pmin, pos_var_m2[2]))
        else:
            pv = (pmin, pmin, pmin)
        amin = prm.eva_noise_rad**2
        use_yaw_var = prm.ev_noise_md == 0 and yaw_var_rad2 is not None and math.isfinite(yaw_var_rad2)
        yv = max(amin, yaw_var_rad2) if use_yaw_var and yaw_var_rad2 is not None else amin
        buf = self._ev_buf
        buf.append(_EvSample(t_ev, (x, y, z), yaw, frame_id, reset_counter, pv, yv))
        if len(buf) > self._n_buf:  # EKF2's observation buffer is a ring as long as the IMU buffer
            del buf[0]
            d["too_old"] += 1
        self._ev_last_push_t = t_ev
        self._ev_last_push_arrival_s = arrival_s
        return True

    # --- stepping --------------------------------------------------------------------------------------
    def step(self, now_s: float, imu: ImuSample | None) -> None:
        """One board step: the output predictor integrates ``imu`` (the increments ending at ``now_s``); the
        core processes the sample that is now ``EKF2_DELAY_MAX`` old and fuses the vision that is due."""
        if imu is None:
            return
        self._t_latest = imu.t_s
        dt = imu.dt_s
        self._dt_avg = 0.8 * self._dt_avg + 0.2 * dt
        buf = self._imu_buf
        buf.append(imu)
        out = self._out
        bg = self._bg
        da = imu.delta_angle_frd_rad
        self._rates = ((da[0] - bg[0] * dt) / dt, (da[1] - bg[1] * dt) / dt, (da[2] - bg[2] * dt) / dt)
        if self._tilt_align:
            self._output_predict(imu)
        out.push()
        if len(buf) < self._n_buf:
            return
        s = buf.popleft()
        if not self._tilt_align:
            self._align(s)
            out.hist.popleft()
            return
        self._t_delayed = s.t_s
        self._predict(s)
        fused = self._fuse_vision(s.t_s)
        if not self._ev_pos and not fused:
            self._fuse_gravity()
        if self.at_rest:
            self._zero_gyro_update(s)
        else:
            self._zg = [0.0, 0.0, 0.0, 0.0]
        self._apply_attitude_corrections()
        # the output history at the core's time, after any reset of this step was applied to it
        q_d, v_d, p_d = out.hist.popleft()
        self._correct_output(q_d, v_d, p_d, dt)
        self._update_flags()

    # --- core ------------------------------------------------------------------------------------------
    def _align(self, s: ImuSample) -> None:
        """Tilt from the mean specific force of the buffered samples (EKF2's gravity alignment), yaw 0."""
        fx = fy = fz = 0.0
        for b in (s, *self._imu_buf):
            fx += b.delta_velocity_frd_m_s[0]
            fy += b.delta_velocity_frd_m_s[1]
            fz += b.delta_velocity_frd_m_s[2]
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.sqrt(fy * fy + fz * fz))
        self._q = euler_to_quat(roll, pitch, 0.0)
        self._t_delayed = s.t_s
        self._tilt_align = True
        out = self._out  # the output history takes the core's attitude (alignOutputFilter)
        out.q = self._q
        out.hist = deque((self._q, v, p) for _q, v, p in out.hist)

    def _predict(self, s: ImuSample) -> None:
        prm = self.params
        dt = s.dt_s
        bg = self._bg
        da = s.delta_angle_frd_rad
        dvb = s.delta_velocity_frd_m_s
        w, x, y, z = _integrate(self._q, da[0] - bg[0] * dt, da[1] - bg[1] * dt, da[2] - bg[2] * dt)
        self._q = (w, x, y, z)
        xx, yy, zz = x * x, y * y, z * z
        bx, by, bz = dvb[0], dvb[1], dvb[2] - self._baz * dt
        dvn = (1.0 - 2.0 * (yy + zz)) * bx + 2.0 * (x * y - w * z) * by + 2.0 * (x * z + w * y) * bz
        dve = 2.0 * (x * y + w * z) * bx + (1.0 - 2.0 * (xx + zz)) * by + 2.0 * (y * z - w * x) * bz
        r22 = 1.0 - 2.0 * (xx + yy)
        dvd_f = 2.0 * (x * z - w * y) * bx + 2.0 * (y * z + w * x) * by + r22 * bz
        self._cz = r22
        self._c = c = -dvd_f / dt
        self._f_last = (dvn / dt, dve / dt, dvd_f / dt)
        # horizontal block
        h = self._h
        qa = (prm.acc_noise_m_s2 * dt) ** 2
        qg = (prm.gyr_noise_rad_s * dt) ** 2
        qb = (prm.gyr_b_noise_rad_s2 * dt) ** 2
        if self._fusion_started:
            v, p = self._v, self._p
            vn, ve, vd = v[0] + dvn, v[1] + dve, v[2] + dvd_f + GRAVITY_M_S2 * dt
            p[0] += 0.5 * (v[0] + vn) * dt
            p[1] += 0.5 * (v[1] + ve) * dt
            p[2] += 0.5 * (v[2] + vd) * dt
            v[0], v[1], v[2] = vn, ve, vd
            h00, h01, h02, h03, h11, h12, h13, h22, h23, h33 = h
            cdt = c * dt
            m00, m01, m02, m03 = h00 + dt * h01, h01 + dt * h11, h02 + dt * h12, h03 + dt * h13
            m11, m12, m13 = h11 + cdt * h12, h12 + cdt * h22, h13 + cdt * h23
            m22, m23 = h22 - dt * h23, h23 - dt * h33
            h[0] = m00 + dt * m01
            h[1] = m01 + cdt * m02
            h[2] = m02 - dt * m03
            h[3] = m03
            h[4] = m11 + cdt * m12 + qa
            h[5] = m12 - dt * m13
            h[6] = m13
            h[7] = m22 - dt * m23 + qg
            h[8] = m23
            h[9] = h33 + qb
            # vertical block
            a = self._vz
            a00, a01, a02, a11, a12, a22 = a
            k00, k01, k02 = a00 + dt * a01, a01 + dt * a11, a02 + dt * a12
            k11, k12 = a11 - dt * a12, a12 - dt * a22
            a[0] = k00 + dt * k01
            a[1] = k01 - dt * k02
            a[2] = k02
            a[3] = k11 - dt * k12 + qa
            a[4] = k12
            a[5] = a22 + (prm.acc_b_noise_m_s3 * dt) ** 2
        else:  # before vision: the core holds position and velocity (EKF2's fake position / at-rest fusion)
            h22, h23, h33 = h[7], h[8], h[9]
            h[7] = h22 - 2.0 * dt * h23 + dt * dt * h33 + qg
            h[8] = h23 - dt * h33
            h[9] = h33 + qb
        y0, y1, y2 = self._yw
        self._yw[0] = y0 - 2.0 * dt * y1 + dt * dt * y2 + qg
        self._yw[1] = y1 - dt * y2
        self._yw[2] = y2 + qb

    def _fuse_vision(self, t_d: float) -> bool:
        """Pop and fuse the newest vision sample older than ``t_d`` (EKF2's controlExternalVisionFusion)."""
        buf = self._ev_buf
        # the buffer is in time order (``on_vision`` pushes only samples at least EV_MIN_INTERVAL_S after the
        # newest one): the newest due sample ends the due prefix, found from the oldest end (most steps: none due)
        lim = t_d + 1e-9
        n = len(buf)
        i = 0
        while i < n and buf[i].t_s <= lim:
            i += 1
        idx = i - 1
        if idx < 0:
            if (self._ev_pos or self._ev_hgt or self._ev_yaw) and t_d - self._ev_prev_t > EV_TIMEOUT_S:
                self._ev_pos = self._ev_hgt = self._ev_yaw = False  # "vision data stopped"
            return False
        s = buf[idx]
        self.counters.drops["too_old"] += idx
        del buf[: idx + 1]
        if not buf:
            self._ev_last_push_t = None  # PX4 clears the popped newest entry: no "too fast" against it
        if t_d - s.t_s >= EV_MAX_AGE_S:
            self.counters.drops["too_old"] += 1
            return False
        prm = self.params
        ev_reset = s.reset_counter != self._ev_prev_reset_counter
        starting = (s.t_s - self._ev_prev_t) < EV_MAX_INTERVAL_S and (
            self._t_latest - self._ev_last_push_arrival_s
        ) < EV_MAX_INTERVAL_S
        self._ev_prev_t = s.t_s
        self._ev_prev_reset_counter = s.reset_counter
        ctrl = prm.ev_ctrl
        used = False
        was_active = self._ev_pos or self._ev_hgt
        if ctrl & 8 and math.isfinite(s.yaw):
            used |= self._ev_yaw_fusion(s, starting, ev_reset)
        if ctrl & 1:
            used |= self._ev_pos_fusion(s, t_d, starting, ev_reset)
        if ctrl & 2:
            used |= self._ev_hgt_fusion(s, t_d, starting, ev_reset)
        if used:
            self.counters.fused += 1
            self.heading_ok = s.frame_id == MAV_FRAME_LOCAL_NED
            if ev_reset and was_active:
                self.counters.resets += 1
        return used

    def _start_core_motion(self) -> None:
        """The first vision fusion: from here the core integrates position and velocity."""
        if not self._fusion_started:
            self._fusion_started = True
            h = self._h
            h[4] = INITIAL_VEL_STD_M_S**2
            h[1] = h[5] = h[6] = 0.0
            a = self._vz
            a[3] = INITIAL_VEL_STD_M_S**2
            a[1] = a[4] = 0.0

    def _ev_pos_fusion(self, s: _EvSample, t_d: float, starting: bool, ev_reset: bool) -> bool:
        prm = self.params
        if not self._ev_pos:
            if not starting:
                return False
            self._start_core_motion()
            self._ev_pos = True
            self._reset_hpos(s)
            self._last_hpos_fuse_t = t_d
            return True
        if ev_reset:
            self._reset_hpos(s)
            self._last_hpos_fuse_t = t_d
            return True
        r = max(s.pos_var[0], s.pos_var[1])
        h = self._h
        sv = h[0] + r
        p = self._p
        yn, ye = s.pos[0] - p[0], s.pos[1] - p[1]
        gate2 = max(prm.evp_gate_sd, 1.0) ** 2 * sv
        if yn * yn > gate2 or ye * ye > gate2:
            self.counters.drops["rejected"] += 1
            if t_d - self._last_hpos_fuse_t > prm.noaid_timeout_s:  # "fusion failing, resetting"
                self._reset_hpos(s)
                self._last_hpos_fuse_t = t_d
                return True
            return False
        self._horizontal_update(0, yn, ye, sv)
        self._last_hpos_fuse_t = t_d
        return True

    def _reset_hpos(self, s: _EvSample) -> None:
        p = self._p
        dn, de = s.pos[0] - p[0], s.pos[1] - p[1]
        p[0], p[1] = s.pos[0], s.pos[1]
        self.xy_reset_counter += 1
        self.delta_xy = (dn, de)
        h = self._h
        h[0] = max(s.pos_var[0], s.pos_var[1])
        h[1] = h[2] = h[3] = 0.0
        self._out.shift(None, (dn, de, 0.0))

    def _ev_hgt_fusion(self, s: _EvSample, t_d: float, starting: bool, ev_reset: bool) -> bool:
        prm = self.params
        if not self._ev_hgt:
            if not starting:
                return False
            self._start_core_motion()
            self._ev_hgt = True
            self._reset_hgt(s)
            self._last_hgt_fuse_t = t_d
            return True
        if ev_reset:
            self._reset_hgt(s)
            self._last_hgt_fuse_t = t_d
            return True
        a = self._vz
        sv = a[0] + s.pos_var[2]
        yd = s.pos[2] - self._p[2]
        if yd * yd > max(prm.evp_gate_sd, 1.0) ** 2 * sv:
            self.counters.drops["rejected"] += 1
            if t_d - self._last_hgt_fuse_t > prm.noaid_timeout_s:
                self._reset_hgt(s)
                self._last_hgt_fuse_t = t_d
                return True
            return False
        a00, a01, a02, a11, a12, a22 = a
        k0, k1, k2 = a00 / sv, a01 / sv, a02 / sv
        self._p[2] += k0 * yd
        self._v[2] += k1 * yd
        if abs(self._cz) > 0.5:
            self._baz = _clamp(self._baz + k2 * yd / self._cz, ACCEL_BIAS_LIMIT_M_S2)
        a[0] = a00 - k0 * a00
        a[1] = a01 - k0 * a01
        a[2] = a02 - k0 * a02
        a[3] = a11 - k1 * a01
        a[4] = a12 - k1 * a02
        a[5] = a22 - k2 * a02
        self._last_hgt_fuse_t = t_d
        return True

    def _reset_hgt(self, s: _EvSample) -> None:
        dz = s.pos[2] - self._p[2]
        self._p[2] = s.pos[2]
        self.z_reset_counter += 1
        self.delta_z = dz
        a = self._vz
        a[0] = s.pos_var[2]
        a[1] = a[2] = 0.0
        self._out.shift(None, (0.0, 0.0, dz))

    def _ev_yaw_fusion(self, s: _EvSample, starting: bool, ev_reset: bool) -> bool:
        if not self._ev_yaw:
            if not starting:
                return False
            self._ev_yaw = True
            self._yaw_align = True
            self._reset_yaw(s)
            return True
        if ev_reset:
            self._reset_yaw(s)
            return True
        yw = self._yw
        sv = yw[0] + s.yaw_var
        e = _wrap(s.yaw - _yaw(self._q))
        if e * e > max(self.params.hdg_gate_sd, 1.0) ** 2 * sv:
            self.counters.drops["rejected"] += 1
            return False
        y0, y1, y2 = yw
        k0, k1 = y0 / sv, y1 / sv
        yw[0] = y0 - k0 * y0
        yw[1] = y1 - k0 * y1
        yw[2] = y2 - k1 * y1
        self._phi[2] += k0 * e
        self._dbias[2] += k1 * e
        return True

    def _reset_yaw(self, s: _EvSample) -> None:
        r, p, _ = quat_to_euler(self._q)
        q_new = euler_to_quat(r, p, s.yaw)
        w, x, y, z = self._q
        dq = _qnorm(quat_mul(q_new, (w, -x, -y, -z)))
        self.heading_reset_counter += 1
        self.delta_heading = _wrap(s.yaw - _yaw(self._q))
        self._q = q_new
        self._yw[0] = s.yaw_var
        self._yw[1] = 0.0
        self._out.rotate(dq)

    def _horizontal_update(self, col: int, yn: float, ye: float, sv: float) -> None:
        """One scalar update per horizontal axis on the shared block, observing state ``col`` (0 position,
        2 tilt, 3 gyro bias) with innovations ``yn`` (north) and ``ye`` (east) of variance ``sv``."""
        h = self._h
        h00, h01, h02, h03, h11, h12, h13, h22, h23, h33 = h
        if col == 0:  # P[:, col]
            ph = (h00, h01, h02, h03)
        elif col == 2:
            ph = (h02, h12, h22, h23)
        else:
            ph = (h03, h13, h23, h33)
        k0, k1, k2, k3 = ph[0] / sv, ph[1] / sv, ph[2] / sv, ph[3] / sv
        h[0] = h00 - k0 * ph[0]
        h[1] = h01 - k0 * ph[1]
        h[2] = h02 - k0 * ph[2]
        h[3] = h03 - k0 * ph[3]
        h[4] = h11 - k1 * ph[1]
        h[5] = h12 - k1 * ph[2]
        h[6] = h13 - k1 * ph[3]
        h[7] = h22 - k2 * ph[2]
        h[8] = h23 - k2 * ph[3]
        h[9] = h33 - k3 * ph[3]
        if self._fusion_started:
            p, v = self._p, self._v
            p[0] += k0 * yn
            p[1] += k0 * ye
            v[0] += k1 * yn
            v[1] += k1 * ye
        # error states: north axis (tilt -phi_E, bias -b_E), east axis (tilt phi_N, bias b_N), nav frame
        phi, bias = self._phi, self._dbias
        phi[0] += k2 * ye
        phi[1] -= k2 * yn
        bias[0] += k3 * ye
        bias[1] -= k3 * yn

    def _apply_attitude_corrections(self) -> None:
        """Rotate the core attitude by this step's nav-frame attitude error estimates (``_phi``, summed over its
        updates: the blocks are independent) and add the nav-frame gyro-bias errors (``_dbias``), rotated into
        the body, to the bias estimate."""
        phi, bias = self._phi, self._dbias
        pn, pe, pd = phi
        bn, be, bd = bias
        phi[0] = phi[1] = phi[2] = bias[0] = bias[1] = bias[2] = 0.0
        w, x, y, z = self._q
        if pn or pe or pd:
            self._q = _qnorm(quat_mul(_rotvec_quat(pn, pe, pd), (w, x, y, z)))
        if bn or be or bd:
            xx, yy, zz = x * x, y * y, z * z
            b = self._bg
            lim = GYRO_BIAS_LIMIT_RAD_S
            b[0] = _clamp(
                b[0] + (1.0 - 2.0 * (yy + zz)) * bn + 2.0 * (x * y + w * z) * be + 2.0 * (x * z - w * y) * bd, lim
            )
            b[1] = _clamp(
                b[1] + 2.0 * (x * y - w * z) * bn + (1.0 - 2.0 * (xx + zz)) * be + 2.0 * (y * z + w * x) * bd, lim
            )
            b[2] = _clamp(
                b[2] + 2.0 * (x * z + w * y) * bn + 2.0 * (y * z - w * x) * be + (1.0 - 2.0 * (xx + yy)) * bd, lim
            )

    def _zero_gyro_update(self, s: ImuSample) -> None:
        """At rest (``at_rest``, set by the board: disarmed on the ground and still), the gyroscope's mean over
        0.2 s is its bias (EKF2's ZeroGyroUpdate, observation variance EKF2_GYR_NOISE^2)."""
        acc = self._zg
        da = s.delta_angle_frd_rad
        acc[0] += da[0]
        acc[1] += da[1]
        acc[2] += da[2]
        acc[3] += s.dt_s
        if acc[3] < 0.2 - 1e-9:
            return
        bg = self._bg
        ex, ey, ez = acc[0] / acc[3] - bg[0], acc[1] / acc[3] - bg[1], acc[2] / acc[3] - bg[2]  # body, true - est
        self._zg = [0.0, 0.0, 0.0, 0.0]
        w, x, y, z = self._q
        xx, yy, zz = x * x, y * y, z * z
        bn = (1.0 - 2.0 * (yy + zz)) * ex + 2.0 * (x * y - w * z) * ey + 2.0 * (x * z + w * y) * ez  # R e
        be = 2.0 * (x * y + w * z) * ex + (1.0 - 2.0 * (xx + zz)) * ey + 2.0 * (y * z - w * x) * ez
        bd = 2.0 * (x * z - w * y) * ex + 2.0 * (y * z + w * x) * ey + (1.0 - 2.0 * (xx + yy)) * ez
        r = self.params.gyr_noise_rad_s**2
        self._horizontal_update(3, -be, bn, self._h[9] + r)  # error states: north -b_E, east b_N
        yw = self._yw
        sv = yw[2] + r
        y0, y1, y2 = yw
        k0, k1 = y1 / sv, y2 / sv
        yw[0] = y0 - k0 * y1
        yw[1] = y1 - k0 * y2
        yw[2] = y2 - k1 * y2
        self._phi[2] += k0 * bd
        self._dbias[2] += k1 * bd

    def _fuse_gravity(self) -> None:
        """Without horizontal aiding: the accelerometer as a gravity direction levels the tilt (EKF2_IMU_CTRL
        bit 2), while its magnitude is within 10 % of g."""
        fn, fe, fd = self._f_last
        n = math.sqrt(fn * fn + fe * fe + fd * fd)
        if not 0.9 * GRAVITY_M_S2 < n < 1.1 * GRAVITY_M_S2:
            return
        r = self.params.grav_noise_g**2
        sv = self._h[7] + r
        # the tilt error states: north axis -phi_E = -f_N / |f|, east axis phi_N = -f_E / |f|
        self._horizontal_update(2, -fn / n, -fe / n, sv)

    def _correct_output(self, q_d: Quat, v_raw: Vec3, p_raw: Vec3, dt: float) -> None:
        """PX4's correctOutputStates: the output history at the core's time against the core's state."""
        out = self._out
        w, x, y, z = self._q
        # q_err = conj(q_core) * q_out
        qw, qx, qy, qz = quat_mul((w, -x, -y, -z), q_d)
        sc = -2.0 if qw >= 0.0 else 2.0
        delay = max(self._t_latest - self._t_delayed, self._dt_avg)
        gain = 0.5 * self._dt_avg / delay
        out.dang_corr = (sc * qx * gain, sc * qy * gain, sc * qz * gain)
        prm = self.params
        vg = dt / min(max(prm.tau_vel_s, dt), 10.0)
        pg = dt / min(max(prm.tau_pos_s, dt), 10.0)
        vg2, pg2 = vg * vg * 0.1, pg * pg * 0.1
        cv, cp, vi, pi = out.cv, out.cp, out.vel_int, out.pos_int
        v, p = self._v, self._p
        e0 = v[0] - (v_raw[0] + cv[0])
        e1 = v[1] - (v_raw[1] + cv[1])
        e2 = v[2] - (v_raw[2] + cv[2])
        f0 = p[0] - (p_raw[0] + cp[0])
        f1 = p[1] - (p_raw[1] + cp[1])
        f2 = p[2] - (p_raw[2] + cp[2])
        vi[0] += e0
        vi[1] += e1
        vi[2] += e2
        pi[0] += f0
        pi[1] += f1
        pi[2] += f2
        out.shift(
            (e0 * vg + vi[0] * vg2, e1 * vg + vi[1] * vg2, e2 * vg + vi[2] * vg2),
            (f0 * pg + pi[0] * pg2, f1 * pg + pi[1] * pg2, f2 * pg + pi[2] * pg2),
        )

    def _output_predict(self, s: ImuSample) -> None:
        out = self._out
        dt = s.dt_s
        bg = self._bg
        da = s.delta_angle_frd_rad
        dc = out.dang_corr
        w, x, y, z = _integrate(
            out.q, da[0] - bg[0] * dt + dc[0], da[1] - bg[1] * dt + dc[1], da[2] - bg[2] * dt + dc[2]
        )
        out.q = (w, x, y, z)
        dvb = s.delta_velocity_frd_m_s
        bx, by, bz = dvb[0], dvb[1], dvb[2] - self._baz * dt
        xx, yy, zz = x * x, y * y, z * z
        dvn = (1.0 - 2.0 * (yy + zz)) * bx + 2.0 * (x * y - w * z) * by + 2.0 * (x * z + w * y) * bz
        dve = 2.0 * (x * y + w * z) * bx + (1.0 - 2.0 * (xx + zz)) * by + 2.0 * (y * z - w * x) * bz
        dvd = 2.0 * (x * z - w * y) * bx + 2.0 * (y * z + w * x) * by + (1.0 - 2.0 * (xx + yy)) * bz + GRAVITY_M_S2 * dt
        v, p = out.v, out.p
        vn, ve, vd = v[0] + dvn, v[1] + dve, v[2] + dvd
        p[0] += 0.5 * (v[0] + vn) * dt
        p[1] += 0.5 * (v[1] + ve) * dt
        p[2] += 0.5 * (v[2] + vd) * dt
        v[0], v[1], v[2] = vn, ve, vd

    def _update_flags(self) -> None:
        self.fusing = self._ev_pos or self._ev_hgt
        self.navigating = (
            self._fusion_started and self._t_delayed - self._last_hpos_fuse_t <= self.params.noaid_timeout_s
        )

    # --- outputs ---------------------------------------------------------------------------------------
    @property
    def pos_ned_m(self) -> tuple[float, float, float]:
        """The estimate in the board's local frame (what LOCAL_POSITION_NED says)."""
        p = self._out.p
        return (p[0], p[1], p[2] + self.local_z_offset_m)

    @property
    def vel_ned_m_s(self) -> tuple[float, float, float]:
        v = self._out.v
        return (v[0], v[1], v[2])

    @property
    def q_wxyz(self) -> tuple[float, float, float, float]:
        return self._out.q

    @property
    def rates_frd_rad_s(self) -> tuple[float, float, float]:
        """The gyroscope less the estimated bias (PX4's vehicle_angular_velocity, unfiltered)."""
        return self._rates

    @property
    def gyro_bias_rad_s(self) -> tuple[float, float, float]:
        b = self._bg
        return (b[0], b[1], b[2])

    @property
    def accel_bias_z_m_s2(self) -> float:
        return self._baz

    def euler_rad(self) -> tuple[float, float, float]:
        """``quat_to_euler`` of the output attitude, converted once per attitude (read several times a step)."""
        q = self._out.q
        if q is not self._euler_for:  # a new tuple at every change; the one held here stays alive, so ``is`` holds
            self._euler_for = q
            self._euler = quat_to_euler(q)
        return self._euler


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
