"""The paper's error, one definition for the sim's report and for ``spero-onboard plot`` (pure, numpy only).

The paper's error figure ("Time traces of the error between commanded and measured position and attitude")
and its RMSE figures measure the pose the motion capture saw against what the pilot commanded:

- position: the setpoint FC2 holds (in PX4's position mode the pilot's sticks move it; centred, it is the
  held position);
- roll and pitch: level (0) while FC2 flies as a multicopter (``MAV_VTOL_STATE_MC``: there the pilot
  commands velocities, never a tilt; the tilt FC2's position controller asks for to hold the position is
  the vehicle's response, not the pilot's command), FC2's own attitude setpoint in PX4's fixed-wing flight
  and its transitions; NaN while FC2's VTOL state is unknown (``UNDEFINED``: no command is known);
- yaw: FC2's yaw setpoint (the yaw-rate stick integrated).

Angles are wrapped to [-pi, pi). A NaN in the measured or the commanded pose (occluded, nothing commanded)
gives a NaN error, and ``rmse`` leaves NaN out.

Callers: ``sim.report.measured_errors`` (the trace's mocap columns against FC2's setpoint and VTOL state at
every tick) and ``spero_onboard.analysis.flight_plots.flight_errors`` (``plot``: on the daemon's logs, the
ODOMETRY the daemon relayed against FC2's POSITION_TARGET_LOCAL_NED, ATTITUDE_TARGET and EXTENDED_SYS_STATE
from the tlog; on a sim trace, the report's columns). Which samples make a
phase: ``spero_onboard.analysis.phases.flight_phases``, the same for both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from spero_onboard.core.states import VtolMode

FloatArray = npt.NDArray[np.float64]
AXES: tuple[str, ...] = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")


def wrap_rad(a: npt.ArrayLike) -> FloatArray:
    """Angles wrapped to [-pi, pi) (NaN stays NaN)."""
    out: FloatArray = (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi
    return out


def commanded_attitude(sp_att_rad: npt.ArrayLike, vtol_state: npt.ArrayLike) -> FloatArray:
    """(n, 3) roll, pitch, yaw the pilot commanded: level roll and pitch in MC, FC2's setpoint otherwise
    (NaN while the VTOL state is unknown), FC2's yaw setpoint throughout."""
    sp = np.array(sp_att_rad, dtype=float, copy=True).reshape(-1, 3)
    vtol = np.asarray(vtol_state).astype(np.int64).reshape(-1)
    if len(vtol) != len(sp):
        raise ValueError("commanded_attitude: sp_att_rad and vtol_state must have the same length")
    sp[vtol == int(VtolMode.MC), :2] = 0.0
    sp[vtol == int(VtolMode.UNDEFINED), :2] = math.nan
    return sp


def paper_errors(
    pos_ned_m: npt.ArrayLike,
    att_rad: npt.ArrayLike,
    sp_pos_ned_m: npt.ArrayLike,
    sp_att_rad: npt.ArrayLike,
    vtol_state: npt.ArrayLike,
) -> dict[str, FloatArray]:
    """Measured - commanded per axis of ``AXES`` (see the module docstring). ``pos_ned_m``, ``att_rad``:
    (n, 3) measured position (NED, m) and ZYX Euler angles of FRD in NED (rad); ``sp_*``: FC2's setpoints,
    same shapes; ``vtol_state``: (n,) FC2's MAV_VTOL_STATE at each sample."""
    pos = np.asarray(pos_ned_m, dtype=float).reshape(-1, 3)
    att = np.asarray(att_rad, dtype=float).reshape(-1, 3)
    sp_pos = np.asarray(sp_pos_ned_m, dtype=float).reshape(-1, 3)
    if not (len(pos) == len(att) == len(sp_pos)):
        raise ValueError("paper_errors: the measured and commanded poses must have the same length")
    dp = pos - sp_pos
    da = wrap_rad(att - commanded_attitude(sp_att_rad, vtol_state))
    return {
        "x_m": dp[:, 0],
        "y_m": dp[:, 1],
        "z_m": dp[:, 2],
        "roll_rad": da[:, 0],
        "pitch_rad": da[:, 1],
        "yaw_rad": da[:, 2],
    }


def rmse(values: npt.ArrayLike | Sequence[float]) -> float | None:
    """The RMSE of the finite values, rounded to 0.01 mm / 0.01 mrad; None when there is none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return round(math.sqrt(float(np.mean(v * v))), 5) if len(v) else None
