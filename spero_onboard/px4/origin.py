"""When to send SET_GPS_GLOBAL_ORIGIN to one FC (pure; SPEC section 3).

A vision-only EKF2 has no global origin and PX4 refuses to arm without one. Sent BEFORE vision fusion
starts, PX4 shifts its local z by the origin's altitude; sent after, local z stays on the mocap. So
the origin goes to an FC only once its EKF already navigates on the relayed poses: its
LOCAL_POSITION_NED arrives and stays within ``track_tol_m`` of the relayed pose for ``track_hold_s``.
It is resent every ``resend_interval_s`` until GPS_GLOBAL_ORIGIN echoes back (at most ``max_sends``
times), and the whole sequence starts again after the FC reboots: heartbeat silence longer than
``heartbeat_loss_s`` followed by its return, or a boot time that went backwards.

One ``OriginManager`` per FC; the daemon's link feeds it and sends ``message()`` when ``due(now_s)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class OriginMessage:
    """SET_GPS_GLOBAL_ORIGIN's content (#48): latitude/longitude in degE7, altitude in mm (MSL)."""

    target_system: int
    latitude_deg_e7: int
    longitude_deg_e7: int
    altitude_mm: int


class OriginStatus(Enum):
    WAITING_FOR_FUSION = "waiting for EKF to navigate on mocap"
    SENDING = "sending origin"
    CONFIRMED = "origin confirmed"
    GAVE_UP = "origin not echoed after max sends"


def origin_message(target_system: int, origin_lla: Vec3) -> OriginMessage:
    lat, lon, alt = origin_lla
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise ValueError(f"origin_lla {origin_lla!r}: want [lat deg -90..90, lon deg -180..180, alt m]")
    return OriginMessage(target_system, round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0))


def _dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


class OriginManager:
    """Decides, for one FC, when SET_GPS_GLOBAL_ORIGIN is due. Every method takes ``now_s``."""

    def __init__(
        self,
        target_system: int,
        origin_lla: Vec3,
        *,
        track_tol_m: float = 0.2,
        track_hold_s: float = 1.0,
        resend_interval_s: float = 1.0,
        max_sends: int = 10,
        heartbeat_loss_s: float = 1.5,
        max_sample_age_s: float = 0.25,
    ) -> None:
        self._message = origin_message(target_system, origin_lla)
        self.track_tol_m = track_tol_m
        self.track_hold_s = track_hold_s
        self.resend_interval_s = resend_interval_s
        self.max_sends = max_sends
        self.heartbeat_loss_s = heartbeat_loss_s
        self.max_sample_age_s = max_sample_age_s
        self.reboots = 0
        self.total_sends = 0
        self._relayed: tuple[Vec3, float] | None = None
        self._last_local_s: float | None = None
        self._tracking_since_s: float | None = None
        self._last_error_m = math.nan
        self._last_hb_s: float | None = None
        self._last_boot_ms: int | None = None
        self._reset_sequence()

    def _reset_sequence(self) -> None:
        self._confirmed = False
        self._sends = 0
        self._last_sent_s: float | None = None
        self._tracking_since_s = None
        self._last_local_s = None

    # ---- inputs -------------------------------------------------------------------------------
    def on_relayed_pose(self, pos_ned_m: Vec3, now_s: float) -> None:
        """A pose the relay sent to this FC (same NED frame as its LOCAL_POSITION_NED)."""
        isfinite = math.isfinite  # every tick, for each FC: written out, not all() over a generator
        if isfinite(pos_ned_m[0]) and isfinite(pos_ned_m[1]) and isfinite(pos_ned_m[2]):
            self._relayed = (pos_ned_m, now_s)

    def on_local_position(self, pos_ned_m: Vec3, now_s: float) -> None:
        """The FC's LOCAL_POSITION_NED (x, y, z)."""
        self._last_local_s = now_s
        rel = self._relayed
        isfinite = math.isfinite  # each LOCAL_POSITION_NED: written out, not all() over a generator
        finite = isfinite(pos_ned_m[0]) and isfinite(pos_ned_m[1]) and isfinite(pos_ned_m[2])
        if rel is None or now_s - rel[1] > self.max_sample_age_s or not finite:
            self._tracking_since_s = None
            return
        self._last_error_m = _dist(pos_ned_m, rel[0])
        if self._last_error_m <= self.track_tol_m:
            if self._tracking_since_s is None:
                self._tracking_since_s = now_s
        else:
            self._tracking_since_s = None

    def on_heartbeat(self, time_boot_ms: int | None, now_s: float) -> None:
        """A HEARTBEAT from this FC; ``time_boot_ms`` from its latest SYSTEM_TIME/ATTITUDE etc. if known."""
        gap = self._last_hb_s is not None and now_s - self._last_hb_s > self.heartbeat_loss_s
        backwards = time_boot_ms is not None and self._last_boot_ms is not None and time_boot_ms < self._last_boot_ms
        # After a gap the boot time passed in may still be the old boot's (the first datagram of the new
        # boot can carry the HEARTBEAT before anything with time_boot_ms): forget it, or the new boot's
        # first real value would look like a second reboot.
        self._last_boot_ms = None if gap else time_boot_ms if time_boot_ms is not None else self._last_boot_ms
        self._last_hb_s = now_s
        if gap or backwards:
            self.reboots += 1
            self._reset_sequence()

    def on_origin_echo(self, now_s: float) -> None:
        """GPS_GLOBAL_ORIGIN arrived from this FC: it holds an origin (ours, or one kept from before a
        daemon restart), so nothing more is sent until the FC reboots."""
        self._confirmed = True

    # ---- decisions ----------------------------------------------------------------------------
    def navigating(self, now_s: float) -> bool:
        """The EKF tracks the relayed poses, recently and for long enough."""
        if self._tracking_since_s is None or self._last_local_s is None:
            return False
        if now_s - self._last_local_s > self.max_sample_age_s:
            return False
        return now_s - self._tracking_since_s >= self.track_hold_s

    def due(self, now_s: float) -> bool:
        if self._confirmed or self._sends >= self.max_sends or not self.navigating(now_s):
            return False
        return self._last_sent_s is None or now_s - self._last_sent_s >= self.resend_interval_s

    def mark_sent(self, now_s: float) -> None:
        self._sends += 1
        self.total_sends += 1
        self._last_sent_s = now_s

    def message(self) -> OriginMessage:
        return self._message

    def status(self, now_s: float) -> OriginStatus:
        if self._confirmed:
            return OriginStatus.CONFIRMED
        if self._sends >= self.max_sends:
            return OriginStatus.GAVE_UP
        if self._sends > 0 or self.navigating(now_s):
            return OriginStatus.SENDING
        return OriginStatus.WAITING_FOR_FUSION

    @property
    def confirmed(self) -> bool:
        return self._confirmed

    def figures(self, now_s: float) -> str:
        """The figures that decide "navigating", for the events: the tracking error and how long it held."""
        since = self._tracking_since_s
        held = 0.0 if since is None else now_s - since
        return (
            f"LOCAL_POSITION_NED within {self._last_error_m:.3f} m of the relayed pose (tolerance "
            f"{self.track_tol_m:g} m) for {held:.2f} s (hold {self.track_hold_s:g} s)"
        )

    @property
    def tracking_error_m(self) -> float:
        """The last LOCAL_POSITION_NED-to-relayed-pose distance (NaN before the first)."""
        return self._last_error_m
