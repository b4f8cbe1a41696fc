"""``[px4]``: which parameter files the boards are checked against, and the origin/fetch timing."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from spero_onboard.core.ranges import Range, check_ranges
from spero_onboard.px4.params import default_param_file


@dataclass(frozen=True, slots=True)
class Px4Config:
    """The ``[px4]`` table; every key has a default.

    ``fc1_params``/``fc2_params``: a QGC parameter file; empty = the file shipped in the package
    (``spero_onboard/px4/data/fcN.params``). The origin itself is ``[mocap] origin_lla``.
    """

    fc1_params: str = ""
    fc2_params: str = ""
    refuse_arm_on_essential: bool = True  # false only for bench work; a warning is still sent
    param_request_interval_s: float = 0.5  # PARAM_REQUEST_READ resend interval per missing name
    param_retries: int = 5  # requests per name before it counts as missing
    param_fetch_timeout_s: float = 15.0  # the whole fetch
    origin_track_tol_m: float = 0.2  # LOCAL_POSITION_NED within this of the relayed pose ...
    origin_track_hold_s: float = 1.0  # ... for this long = the EKF navigates on the mocap
    origin_resend_interval_s: float = 1.0  # until GPS_GLOBAL_ORIGIN echoes back
    origin_max_sends: int = 10
    heartbeat_loss_s: float = 1.5  # SPEC section 3: an FC silent this long is lost (a reboot if it returns)

    def param_file(self, fc: int) -> Path:
        chosen = self.fc1_params if fc == 1 else self.fc2_params
        return Path(chosen) if chosen else default_param_file(fc)

    def validate(self) -> list[str]:
        problems: list[str] = []
        for fc, chosen in ((1, self.fc1_params), (2, self.fc2_params)):
            if chosen and not Path(chosen).is_file():
                problems.append(f"px4.fc{fc}_params: {chosen!r} is not a file")
        positive = {
            "param_request_interval_s": self.param_request_interval_s,
            "param_fetch_timeout_s": self.param_fetch_timeout_s,
            "origin_track_tol_m": self.origin_track_tol_m,
            "origin_track_hold_s": self.origin_track_hold_s,
            "origin_resend_interval_s": self.origin_resend_interval_s,
            "heartbeat_loss_s": self.heartbeat_loss_s,
        }
        for key, value in positive.items():
            if not value > 0:
                problems.append(f"px4.{key}: must be > 0, got {value}")
        if self.param_retries < 1:
            problems.append(f"px4.param_retries: must be >= 1, got {self.param_retries}")
        if self.origin_max_sends < 1:
            problems.append(f"px4.origin_max_sends: must be >= 1, got {self.origin_max_sends}")
        return problems + check_ranges(self, "px4", _RANGES, problems)


_RANGES = {
    "param_request_interval_s": Range(0.0, 10.0, "s", lo_open=True),
    "param_retries": Range(1, 50),
    "param_fetch_timeout_s": Range(0.0, 300.0, "s", lo_open=True),
    "origin_track_tol_m": Range(0.0, 5.0, "m", lo_open=True),
    "origin_track_hold_s": Range(0.0, 60.0, "s", lo_open=True),
    "origin_resend_interval_s": Range(0.0, 60.0, "s", lo_open=True),
    "origin_max_sends": Range(1, 1000),
    "heartbeat_loss_s": Range(0.0, 10.0, "s", lo_open=True, why="SPEC: an FC silent 1.5 s is lost"),
}
