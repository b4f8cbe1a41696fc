"""The room geofence (pure): a box in the mocap NED frame, and "far outside" it by a margin.

Leaving the box refuses transitions and warns (``inside = False`` goes to ModeInputs.inside_geofence);
being more than ``kill_margin_m`` outside on any axis is "far outside", which is a kill when
``far_outside_action = "kill"`` (else a warning only). No pose (mocap lost) is not judged here: the
mocap health rules cover it, so the fence reports inside with ``known = False``.
"""

from __future__ import annotations

from dataclasses import dataclass

from spero_onboard.config.schema import GeofenceConfig
from spero_onboard.core.frozen import fast_init


@fast_init
@dataclass(frozen=True, slots=True)
class FenceStatus:
    inside: bool
    far_outside: bool
    kill: bool
    outside_by_m: float  # the largest distance outside the box over the three axes (0 inside)
    known: bool
    reason: str


_INSIDE = FenceStatus(True, False, False, 0.0, True, "")  # what the loop below finds for any pose inside the box


def check_geofence(pos_ned_m: tuple[float, float, float] | None, cfg: GeofenceConfig) -> FenceStatus:
    if not cfg.enabled:
        return FenceStatus(True, False, False, 0.0, pos_ned_m is not None, "geofence disabled")
    if pos_ned_m is None:
        return FenceStatus(True, False, False, 0.0, False, "no pose")
    # every tick, nearly always inside: three comparisons per axis instead of the loop's max() and tuples
    # (tests/unit/test_core_fast_paths.py checks it against the loop: a NaN or a pose outside takes the loop)
    mn, mx = cfg.min_ned_m, cfg.max_ned_m
    x, y, z = pos_ned_m
    if mn[0] <= x <= mx[0] and mn[1] <= y <= mx[1] and mn[2] <= z <= mx[2]:
        return _INSIDE
    worst = 0.0
    worst_axis = ""
    for axis, v, lo, hi in zip("NED", pos_ned_m, cfg.min_ned_m, cfg.max_ned_m, strict=True):
        out = max(lo - v, v - hi, 0.0)
        if out > worst:
            worst, worst_axis = out, axis
    if worst <= 0.0:
        return FenceStatus(True, False, False, 0.0, True, "")
    far = worst > cfg.kill_margin_m
    kill = far and cfg.far_outside_action == "kill"
    pos = ", ".join(f"{v:.2f}" for v in pos_ned_m)
    what = "far outside (kill)" if kill else ("far outside" if far else "outside")
    reason = f"geofence: {what} by {worst:.2f} m on {worst_axis} at NED ({pos})"
    return FenceStatus(False, far, kill, worst, True, reason)
