"""Servo-position model: the tilt servos and the CoP rail are not measured, so their positions are
estimated from the commanded values and the configured slew. "Reached" means model-reached.

Positions are in FC1's actuator space (the calibrated values sent, -1..+1). An unknown position (after
start or a restart) is NaN; the first command then starts the model at the far end of the travel from
the commanded value (the worst case), so "reached" is never claimed early.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spero_onboard.core.frozen import fast_init


def _step_one(pos: float, cmd: float, slew_per_s: float, dt_s: float) -> float:
    if math.isnan(cmd):  # hold: the servo keeps its last command
        return pos
    if math.isnan(pos):
        pos = -1.0 if cmd >= 0.0 else 1.0
    step = slew_per_s * dt_s
    if abs(cmd - pos) <= step:
        return cmd
    return pos + math.copysign(step, cmd - pos)


@fast_init
@dataclass(frozen=True, slots=True)
class GeometryEstimate:
    """Model positions of the two tilt servos and the rail; NaN = unknown."""

    tilt_left: float = math.nan
    tilt_right: float = math.nan
    rail: float = math.nan

    def step(
        self,
        cmd_tilt_left: float,
        cmd_tilt_right: float,
        cmd_rail: float,
        *,
        dt_s: float,
        tilt_slew_per_s: float,
        rail_slew_per_s: float,
    ) -> GeometryEstimate:
        left = _step_one(self.tilt_left, cmd_tilt_left, tilt_slew_per_s, dt_s)
        right = _step_one(self.tilt_right, cmd_tilt_right, tilt_slew_per_s, dt_s)
        rail = _step_one(self.rail, cmd_rail, rail_slew_per_s, dt_s)
        if left is self.tilt_left and right is self.tilt_right and rail is self.rail:
            return self  # the very same floats (held, or at the commanded values again): nothing moved
        return GeometryEstimate(left, right, rail)  # tilt_left, tilt_right, rail

    def tilt_at(self, pair: tuple[float, float], tol: float) -> bool:
        """Both tilt servos (model) within ``tol`` of the calibrated pair."""
        return abs(self.tilt_left - pair[0]) <= tol and abs(self.tilt_right - pair[1]) <= tol

    def rail_at(self, value: float, tol: float) -> bool:
        return abs(self.rail - value) <= tol


AT_REST_VTOL = GeometryEstimate(tilt_left=1.0, tilt_right=1.0, rail=-1.0)
"""Where the default calibration puts the servos in VTOL (``-z opposite``, CoP forward); tests use it."""
