"""What every mocap source hands the relay."""

from __future__ import annotations

from dataclasses import dataclass

from spero_onboard.core.frozen import fast_init


@fast_init
@dataclass(frozen=True, slots=True)
class MocapSample:
    """One rigid body in one mocap frame, in the room frame (Z-up, FLU axes: x forward, y left, z up).

    ``capture_ns`` is the daemon's monotonic clock at receipt minus the configured source latency.
    ``q_wxyz`` is the body-to-room rotation as the source reported it (the relay normalises and checks it).
    ``quality`` is the source's tracking quality in 0..1 (None = the source does not say);
    ``occluded`` is set when the source marks the body as not tracked (Vicon: all six values zero).
    """

    source: str  # "vicon" | "natnet" | "zenoh"
    body: str
    frame_number: int
    capture_ns: int
    pos_m: tuple[float, float, float]
    q_wxyz: tuple[float, float, float, float]
    quality: float | None = None
    occluded: bool = False
