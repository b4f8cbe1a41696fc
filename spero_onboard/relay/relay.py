"""The mocap relay core: validate -> transform -> gate -> decimate, per SPEC sections 2 and 3. Pure: time is
passed in (``now_ns``, the daemon's monotonic clock), no sockets.

Per sample, in this order (the first failing check names the reason it is counted under):
``unknown_body`` (a body nobody tracks; also counted per source), ``stale_frame`` / ``out_of_order`` (a frame
number not above the last one of that body), ``occluded`` (the source says so, or an all-zero position),
``non_finite``, ``out_of_room`` (outside ``room_min_m``..``room_max_m``: physically impossible, e.g. a spoofed
1e42 mm), ``zero_quaternion``, ``unnormalisable`` (norm more than 1 % off: not a rotation),
``frozen`` (bit-identical to the previous sample for ``frozen_frames`` frames), then, after the transform,
``speed_gate`` / ``rate_gate`` against the last accepted pose. A gated jump is accepted once
``reacquire_samples`` consecutive samples agree with each other at the new place; then ``reset_counter`` is
raised and an event says so. A body without an accepted pose for ``timeout_s`` is lost; its next valid
sample is accepted without gates and (for the vehicle) raises ``reset_counter``; so does a source switch.

``ingest`` is called for each datagram as it arrives (``now_ns`` = its arrival time) and once per tick with
no samples (loss detection, held sends). Spacing to the EKF: a pose is due only when its capture stamp is
10 ms or more after the last one sent (PX4 drops closer samples on their time stamps), and it is sent no
sooner than 10 ms after the last send (before TIMESYNC converges PX4 stamps on arrival); a frame that arrives
bunched with an older one therefore never breaks the spacing. The last check before anything is sent:
every ODOMETRY value within float32 (``out_of_range``) and an estimated velocity no faster than the gate
(else sent as NaN, ``implausible_velocity``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from spero_onboard.core.frozen import fast_init
from spero_onboard.core.messages import Event
from spero_onboard.frames.rotations import Quat, Vec3, quat_angle_rad, quat_norm, quat_normalise
from spero_onboard.frames.transforms import apply_lever_arm, room_to_ned, vector_ned_to_frd
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample
from spero_onboard.relay.messages import (
    MAV_ESTIMATOR_TYPE_VISION,
    MAV_FRAME_BODY_FRD,
    MAV_FRAME_LOCAL_NED,
    NAN,
    NAN3,
    BodyPose,
    MocapHealth,
    OdometryOut,
)
from spero_onboard.relay.velocity import AlphaBetaVelocity

MIN_GAP_NS = 10_000_000  # PX4 drops EV samples closer than 10 ms ("EV data too fast")
REASONS = (
    "unknown_body",
    "stale_frame",
    "out_of_order",
    "occluded",
    "non_finite",
    "zero_quaternion",
    "unnormalisable",
    "frozen",
    "speed_gate",
    "rate_gate",
    "decode_error",
    "out_of_room",
    "out_of_range",
    "implausible_velocity",
)
FLOAT32_MAX = 3.4028234663852886e38
NO_COUNTERS: Mapping[str, int] = MappingProxyType({})  # health(with_counters=False)'s counters: empty, read-only
_NO_VEL_COV = (NAN,) + (0.0,) * 20  # the velocity covariance without a velocity (EKF2's own noise parameter)


@fast_init
@dataclass(frozen=True, slots=True)
class _Pose:
    source: str
    frame_number: int
    capture_ns: int
    pos_ned_m: Vec3
    q: Quat
    quality: float | None


@dataclass(slots=True)
class _Track:
    name: str
    is_vehicle: bool
    max_rate_rad_s: float
    last: _Pose | None = None
    last_frame: int | None = None
    lost: bool = False
    raw_prev: tuple[tuple[float, float, float], tuple[float, float, float, float]] | None = None
    same_count: int = 0
    candidates: list[_Pose] = field(default_factory=list)
    jump_reason: str = "speed_gate"
    vel: AlphaBetaVelocity | None = None
    vel_ned: Vec3 | None = None
    view: BodyPose | None = None  # body()'s answer for (last, vel_ned), built once per accepted pose


class MocapRelay:
    def __init__(self, cfg: MocapConfig, *, source_rate_hz: float | None = None) -> None:
        """``source_rate_hz`` (default ``cfg.source_rate_hz``): the source's frame rate, used with frame numbers
        so that datagrams bunched by WiFi (tiny receipt gaps) do not trip the speed and rate gates."""
        self._cfg = cfg
        self._frame_period_s = 1.0 / (cfg.source_rate_hz if source_rate_hz is None else source_rate_hz)
        self._timeout_ns = round(cfg.timeout_s * 1e9)
        self._period_ns = round(1e9 / cfg.rate_hz)
        self._tol_ns = self._period_ns // 4
        self._tracks: dict[str, _Track] = {}
        for name, vehicle, rate in (
            (cfg.body, True, cfg.max_rate_rad_s),
            (cfg.wing_body, False, cfg.max_rate_rad_s),
            (cfg.rotor_body, False, cfg.rotor_max_rate_rad_s),
        ):
            if name and name not in self._tracks:
                tr = _Track(name, vehicle, rate)
                if cfg.velocity:
                    tr.vel = AlphaBetaVelocity(cfg.velocity_alpha, cfg.velocity_beta)
                self._tracks[name] = tr
        self._counters: dict[str, int] = dict.fromkeys(REASONS, 0)
        self._counters.update(accepted=0, sent=0, jumps_accepted=0, reacquired=0)
        self._events: list[Event] = []
        self._reset_counter = 0
        # the vehicle's accepted pose jumps (a re-definition of the body): how many, and the last one's step (NED, m)
        self.vehicle_jumps = 0
        self.vehicle_jump_ned_m = (0.0, 0.0, 0.0)
        self._ever_sent = False
        self._last_sent_cap: int | None = None
        self._last_send_now: int | None = None
        self._next_due: int = 0
        self._pending: _Pose | None = None
        self._accepted_times: deque[int] = deque()
        self._room = (cfg.room_min_m, cfg.room_max_m)
        self._flu = cfg.world == "flu"  # the usual room: flu_to_ned, the transform written out
        self._pose_cov = _pose_covariance(cfg.covariance_pos_m2, cfg.covariance_att_rad2)
        self._vel_cov = _vel_covariance(cfg.covariance_vel_m2_s2)

    # --- public ----------------------------------------------------------------------------------------
    def ingest(self, samples: Sequence[MocapSample], now_ns: int) -> list[OdometryOut]:
        """Validate, transform and gate ``samples`` (in arrival order); return the ODOMETRY to send NOW to
        both FCs (at most one). Call it every tick, also with no samples (loss detection, held sends)."""
        self._check_loss(now_ns)
        for s in samples:
            self._ingest_one(s)
        return self._emit(now_ns)

    def count_decode_errors(self, n: int) -> None:
        """Sources count their undecodable bytes; the daemon may fold them into the relay's counters."""
        self._counters["decode_error"] += n

    def health(self, now_ns: int, with_counters: bool = True) -> MocapHealth:
        """The vehicle's mocap health now; ``with_counters=False`` leaves out the copy of the counters (an empty
        mapping instead): the tick reads only the rest (app/core.py), and the copy was its cost every tick."""
        self._check_loss(now_ns)
        tr = self._tracks[self._cfg.body]
        while self._accepted_times and self._accepted_times[0] <= now_ns - 1_000_000_000:
            self._accepted_times.popleft()
        if tr.last is None:
            age = math.inf
        else:
            age = max(0.0, (now_ns - tr.last.capture_ns) * 1e-9)
        healthy = tr.last is not None and not tr.lost and age <= self._cfg.timeout_s
        counters = dict(self._counters) if with_counters else NO_COUNTERS
        return MocapHealth(healthy, age, float(len(self._accepted_times)), self._reset_counter, counters)

    def body(self, name: str) -> BodyPose | None:
        tr = self._tracks.get(name)
        if tr is None or tr.last is None:
            return None
        p = tr.last
        view = tr.view
        if view is None:  # _accept clears it
            view = tr.view = BodyPose(name, p.source, p.frame_number, p.capture_ns, p.pos_ned_m, p.q, tr.vel_ned)
        return view

    def vehicle(self) -> BodyPose | None:
        return self.body(self._cfg.body)

    @property
    def reset_counter(self) -> int:
        return self._reset_counter

    def drain_events(self) -> list[Event]:
        ev, self._events = self._events, []
        return ev

    # --- internals ---------------------------------------------------------------------------------------
    def _reject(self, reason: str) -> None:
        self._counters[reason] += 1

    def _check_loss(self, now_ns: int) -> None:
        for tr in self._tracks.values():
            if tr.last is not None and not tr.lost and now_ns - tr.last.capture_ns > self._timeout_ns:
                tr.lost = True
                tr.candidates.clear()
                if tr.is_vehicle:
                    self._pending = None
                self._events.append(
                    Event("warning", f"mocap: {tr.name} lost: no valid pose for {self._cfg.timeout_s:.2f} s")
                )

    def _ingest_one(self, s: MocapSample) -> None:
        tr = self._tracks.get(s.body)
        if tr is None:
            self._reject("unknown_body")
            key = f"unknown_body.{s.source}"
            self._counters[key] = self._counters.get(key, 0) + 1
            return
        last = tr.last
        gap_lost = last is not None and s.capture_ns - last.capture_ns > self._timeout_ns
        switched = last is not None and last.source != s.source
        reacquire = tr.lost or gap_lost or switched
        if not reacquire and tr.last_frame is not None and s.frame_number <= tr.last_frame:
            self._reject("stale_frame" if s.frame_number == tr.last_frame else "out_of_order")
            return
        tr.last_frame = s.frame_number
        pos, q = s.pos_m, s.q_wxyz
        if s.occluded or pos == (0.0, 0.0, 0.0):
            self._reject("occluded")
            return
        isfinite = math.isfinite
        if not (
            isfinite(pos[0])
            and isfinite(pos[1])
            and isfinite(pos[2])
            and isfinite(q[0])
            and isfinite(q[1])
            and isfinite(q[2])
            and isfinite(q[3])
        ):
            self._reject("non_finite")
            return
        lo, hi = self._room
        if not (lo[0] <= pos[0] <= hi[0] and lo[1] <= pos[1] <= hi[1] and lo[2] <= pos[2] <= hi[2]):
            self._reject("out_of_room")
            return
        n = quat_norm(q)
        if n < 1e-6:
            self._reject("zero_quaternion")
            return
        if abs(n - 1.0) > 0.01:
            self._reject("unnormalisable")
            return
        raw = (pos, q)
        if raw == tr.raw_prev:
            tr.same_count += 1
        else:
            tr.raw_prev, tr.same_count = raw, 1
        if tr.same_count >= self._cfg.frozen_frames:
            self._reject("frozen")
            return
        if self._flu:
            pos_ned, q_ned = flu_to_ned(pos, q, n)
        else:
            pos_ned, q_ned = room_to_ned(pos, quat_normalise(q), self._cfg.world)
            q_ned = quat_normalise(q_ned)
        if tr.is_vehicle:
            pos_ned = apply_lever_arm(pos_ned, q_ned, self._cfg.lever_arm_frd_m)
        pose = _Pose(s.source, s.frame_number, s.capture_ns, pos_ned, q_ned, s.quality)

        if last is not None and not reacquire:
            reason = self._gate(last, pose, tr.max_rate_rad_s)
            follows_jump = bool(tr.candidates) and self._agree(tr.candidates[-1], pose)
            # A sample at the jumped-to place stays a candidate even when the gate, relaxed by the time since
            # the last accepted pose, would now let it through: the EKF must see the jump as a reset.
            if reason is not None or follows_jump:
                if follows_jump:
                    reason = tr.jump_reason
                    tr.candidates.append(pose)
                else:
                    assert reason is not None
                    tr.jump_reason = reason
                    tr.candidates = [pose]
                self._reject(reason)
                if len(tr.candidates) < self._cfg.reacquire_samples:
                    return
                jump_m = _dist(last.pos_ned_m, pose.pos_ned_m)
                jump_rad = quat_angle_rad(last.q, pose.q)
                self._counters["jumps_accepted"] += 1
                if tr.is_vehicle:
                    lp, pp = last.pos_ned_m, pose.pos_ned_m
                    self.vehicle_jumps += 1
                    self.vehicle_jump_ned_m = (pp[0] - lp[0], pp[1] - lp[1], pp[2] - lp[2])
                self._accept(tr, pose, reset=True)
                self._events.append(
                    Event(
                        "warning",
                        f"mocap: {tr.name} pose jump of {jump_m:.2f} m / {math.degrees(jump_rad):.0f} deg accepted "
                        f"after {len(tr.candidates)} agreeing samples; reset_counter {self._reset_counter}",
                    )
                )
                tr.candidates.clear()
                return
        tr.candidates.clear()
        if reacquire and last is not None:
            self._counters["reacquired"] += 1
            gap_s = (s.capture_ns - last.capture_ns) * 1e-9
            self._accept(tr, pose, reset=True)
            why = f"switched from {last.source} to {s.source}" if switched else f"after {gap_s:.2f} s without a pose"
            self._events.append(
                Event("notice", f"mocap: {tr.name} re-acquired ({why}); reset_counter {self._reset_counter}")
            )
            return
        self._accept(tr, pose, reset=False)

    def _gate(self, last: _Pose, pose: _Pose, max_rate: float) -> str | None:
        dt_cap = (pose.capture_ns - last.capture_ns) * 1e-9
        dt_frames = (pose.frame_number - last.frame_number) * self._frame_period_s
        # frame numbers come from the datagram: they may stretch the time base over bunched arrivals, but never
        # past what the capture times allow plus the loss timeout (a spoofed frame number cannot open the gate)
        dt = max(dt_cap, min(dt_frames, dt_cap + self._timeout_ns * 1e-9), 1e-4)
        # _dist and quat_angle_rad written out (every accepted sample; the same operations in the same order)
        a, b = last.pos_ned_m, pose.pos_ned_m
        if math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2) > self._cfg.max_speed_m_s * dt:
            return "speed_gate"
        qa, qb = last.q, pose.q
        d = abs(qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2] + qa[3] * qb[3])
        if 2.0 * math.acos(min(1.0, d)) > max_rate * dt:
            return "rate_gate"
        return None

    def _agree(self, a: _Pose, b: _Pose) -> bool:
        return (
            _dist(a.pos_ned_m, b.pos_ned_m) <= self._cfg.agree_radius_m
            and quat_angle_rad(a.q, b.q) <= self._cfg.agree_angle_rad
        )

    def _accept(self, tr: _Track, pose: _Pose, *, reset: bool) -> None:
        tr.last = pose
        tr.view = None
        tr.lost = False
        if tr.vel is not None:
            if reset:
                tr.vel.reset()
            tr.vel_ned = tr.vel.update(pose.pos_ned_m, pose.capture_ns)
        self._counters["accepted"] += 1
        if not tr.is_vehicle:
            return
        self._accepted_times.append(pose.capture_ns)
        if reset and self._ever_sent:
            self._reset_counter += 1
        # decimation onto an even grid of rate_hz, newest kept
        if self._pending is not None:
            self._pending = pose
        elif self._due(pose):
            self._pending = pose
            self._next_due = max(self._next_due + self._period_ns, pose.capture_ns + self._period_ns - self._tol_ns)

    def _due(self, pose: _Pose) -> bool:
        if self._last_sent_cap is None:
            self._next_due = pose.capture_ns
            return True
        return pose.capture_ns >= self._next_due - self._tol_ns and pose.capture_ns - self._last_sent_cap >= MIN_GAP_NS

    def _emit(self, now_ns: int) -> list[OdometryOut]:
        p = self._pending
        if p is None:
            return []
        if now_ns - p.capture_ns > self._timeout_ns:
            self._pending = None
            return []
        if self._last_send_now is not None and now_ns - self._last_send_now < MIN_GAP_NS:
            return []  # held: sent at the next call, unless a newer pose replaces it
        self._pending = None
        tr = self._tracks[self._cfg.body]
        vel = NAN3
        if tr.vel_ned is not None and tr.last is p:
            vel = vector_ned_to_frd(tr.vel_ned, p.q)
            if not math.sqrt(vel[0] ** 2 + vel[1] ** 2 + vel[2] ** 2) <= self._cfg.max_speed_m_s:
                self._counters["implausible_velocity"] += 1
                vel = NAN3
        x, y, z = p.pos_ned_m
        if not (abs(x) <= FLOAT32_MAX and abs(y) <= FLOAT32_MAX and abs(z) <= FLOAT32_MAX):  # NaN fails too; never
            # reached past the room check
            self._counters["out_of_range"] += 1
            return []
        self._last_sent_cap = p.capture_ns
        self._last_send_now = now_ns
        self._ever_sent = True
        self._counters["sent"] += 1
        quality = 0 if p.quality is None else max(1, min(100, round(p.quality * 100.0)))
        return [
            OdometryOut(  # by position, in field order (keywords: ~0.1 us each)
                max(0, p.capture_ns // 1000),  # time_usec
                p.pos_ned_m,  # pos_ned_m
                p.q,  # q_frd_to_ned_wxyz
                vel,  # vel_frd_m_s
                self._pose_cov,  # pose_covariance
                self._vel_cov if vel is not NAN3 else _NO_VEL_COV,  # velocity_covariance
                self._reset_counter % 256,  # reset_counter
                quality,  # quality
                MAV_ESTIMATOR_TYPE_VISION,  # estimator_type
                MAV_FRAME_LOCAL_NED,  # frame_id
                MAV_FRAME_BODY_FRD,  # child_frame_id
                p.frame_number,  # frame_number
            )
        ]


def flu_to_ned(pos: Vec3, q: Quat, n: float) -> tuple[Vec3, Quat]:
    """``room_to_ned(pos, quat_normalise(q), "flu")`` then ``quat_normalise`` of its quaternion, for a ``q`` of
    norm ``n`` (``quat_norm(q)``, already taken by the checks; between 0.99 and 1.01, so neither raises): the same
    operations in the same order, without the five calls (three bodies per datagram). Checked against that
    composition by tests/unit/test_core_fast_paths.py, bit for bit."""
    w, x, y, z = q
    s = 1.0 / n if w >= 0.0 else -1.0 / n
    w, x, y, z = w * s, x * s, -(y * s), -(z * s)  # normalised, then into NED: (w, x, -y, -z)
    n2 = math.sqrt(w * w + x * x + y * y + z * z)
    s = 1.0 / n2 if w >= 0.0 else -1.0 / n2
    return (pos[0], -pos[1], -pos[2]), (w * s, x * s, y * s, z * s)


def _dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


_DIAG = (0, 6, 11, 15, 18, 20)  # diagonal of the 6x6 upper triangle, row-major


def _pose_covariance(pos_m2: float, att_rad2: float) -> tuple[float, ...]:
    """21 floats: NaN at 0 = EKF2 position noise params; NaN at 15 = EKF2 attitude noise param."""
    c = [0.0] * 21
    for i in _DIAG[:3]:
        c[i] = pos_m2
    for i in _DIAG[3:]:
        c[i] = att_rad2
    if math.isnan(pos_m2):
        c[0] = NAN
    if math.isnan(att_rad2):
        c[15] = NAN
    return tuple(c)


def _vel_covariance(vel_m2_s2: float) -> tuple[float, ...]:
    c = [0.0] * 21
    for i in _DIAG[:3]:
        c[i] = vel_m2_s2
    return tuple(c)
