"""Telemetry the daemon sends (pure): NAMED_VALUE_FLOAT names and values, and the health record.

NAMED_VALUE_FLOAT carries 10-character names; the flight-mode core's telemetry keys map onto the short
names below (others are abbreviated). PX4 logs these (debug_key_value), so they land in each board's
ulog next to its own data. Once a second the software version and the config hash go out too:
``sw_ver`` = major·10000 + minor·100 + patch, ``cfg_hash`` = the first 6 hex digits of the config's
sha256 as an integer (exact in a float32).

Only the few values in ``LINK_KEYS`` go over the FC links (a 921600 serial link has no room for every
value at 10 Hz on both boards); the whole telemetry dict goes to the ground link's health record.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

SHORT_NAMES: dict[str, str] = {
    "state": "state",
    "state_time_s": "state_t",
    "rotor_speed_target_rad_s": "rotor_sp",
    "rotor_alpha_target_rad_s2": "rotor_acc",
    "rotor_torque_cmd_n_m": "rotor_tq",
    "rotor_homing": "rotor_home",
    "cb_thrust_left_n": "cb_thr_l",
    "cb_thrust_right_n": "cb_thr_r",
    "yaw_error_rad": "yaw_err",
    "yaw_target_rad": "yaw_sp",
    "yaw_rate_sp_rad_s": "yawrate_sp",
    "yaw_torque_cmd_n_m": "yaw_tq",
    "yaw_feedforward_n_m": "yaw_ff",
    "tilt_model_left": "tilt_l",
    "tilt_model_right": "tilt_r",
    "rail_model": "rail",
    "rotor_speed_rad_s": "rotor_w",
}
#: the telemetry keys sent as NAMED_VALUE_FLOAT on the FC links (when the core reports them)
LINK_KEYS: frozenset[str] = frozenset(
    {
        "rotor_speed_rad_s",
        "rotor_speed_target_rad_s",
        "yaw_error_rad",
        "yaw_torque_cmd_n_m",
        "cb_thrust_left_n",
        "cb_thrust_right_n",
    }
)
#: --dry-run: the NAMED_VALUE_FLOAT names of actuator sets 1..6, what would have gone to FC1 (app/core.py)
DRY_RUN_NAMES = ("dry_rotor", "dry_cb_l", "dry_cb_r", "dry_tilt_l", "dry_tilt_r", "dry_rail")
_UNITS = {"rad", "s", "m", "n", "deg", "s2", "cmd", "model", "target"}


def short_name(name: str) -> str:
    """The 10-character NAMED_VALUE_FLOAT name of a telemetry key."""
    if name in SHORT_NAMES:
        return SHORT_NAMES[name]
    if len(name) <= 10:
        return name
    parts = [p for p in re.split(r"[_\-]", name) if p and p not in _UNITS]
    return "_".join(p[:3] for p in parts)[:10] or name[:10]


def version_number(version: str) -> float:
    """``"1.2.3..."`` -> 10203.0 (0 when unparsable)."""
    m = re.match(r"(\d+)\.(\d+)(?:\.(\d+))?", version)
    if m is None:
        return 0.0
    return float(int(m.group(1)) * 10000 + int(m.group(2)) * 100 + int(m.group(3) or 0))


def hash_number(config_hash: str) -> float:
    """The first 6 hex digits of the config's sha256 as a number (exactly representable in float32)."""
    try:
        return float(int(config_hash[:6], 16))
    except ValueError:
        return 0.0


def link_values(telemetry: Mapping[str, float]) -> dict[str, float]:
    """The part of the core's telemetry that goes over the FC links (``LINK_KEYS``)."""
    return {k: v for k, v in telemetry.items() if k in LINK_KEYS}


def named_values(telemetry: Mapping[str, float], *, extra: dict[str, float] | None = None) -> list[tuple[str, float]]:
    """(short name, value) pairs to send this telemetry cycle, known keys first, names unique."""
    out: list[tuple[str, float]] = []
    seen: set[str] = set()
    items = sorted(telemetry.items(), key=lambda kv: (kv[0] not in SHORT_NAMES, kv[0]))
    for key, value in [*items, *(extra or {}).items()]:
        name = short_name(key)
        if name in seen:
            continue
        seen.add(name)
        out.append((name, float(value)))
    return out
