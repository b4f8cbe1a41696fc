"""Fuzz target: the daemon's config (spero_onboard/config ``parse_config_bytes``): TOML bytes in, never an
exception (every problem is a message naming its key); a config it accepts holds no non-finite number
except where NaN has a meaning (the servos' "hold" kill values, mocap's "use the EKF2 parameter"
covariances), and no range check is skipped."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from spero_onboard.config import parse_config_bytes
from spero_onboard.errors import ConfigError
from tests.fuzz.harness import FuzzTarget

ROOT = Path(__file__).resolve().parents[2]

_NAN_MEANS_SOMETHING = {
    "actuators.cb_tilt_left.kill",
    "actuators.cb_tilt_right.kill",
    "actuators.cop_rail.kill",
    "mocap.covariance_pos_m2",
    "mocap.covariance_att_rad2",
    "mocap.covariance_vel_m2_s2",
}

_SMALL = b"""
vehicle = "spero1"
[mocap]
body = "SPERO"
listen = "127.0.0.1:51001"
[fc1]
url = "udpout:127.0.0.1:14561"
system_id = 1
reconnect_s = 1.0
[fc2]
url = "udpout:127.0.0.1:14562"
system_id = 2
[rc]
kill_above_us = 1750
loss_timeout_s = 0.5
[control]
loop_hz = 100
yaw_gains_explicit = []
[daemon]
settle_s = 0.5
[geofence]
min_ned_m = [-4.0, -4.0, -3.0]
max_ned_m = [4.0, 4.0, 0.5]
[modes.rotor_spin_up]
timeout_s = 6.0
[actuators.rotor_esc]
kill = 0.0
[physics]
mass_kg = 2.727
"""


def _seeds() -> list[bytes]:
    return [
        _SMALL,
        (ROOT / "examples" / "sim.toml").read_bytes(),
        (ROOT / "examples" / "onboard.toml").read_bytes(),
        b"",
        b"a = " + b"[" * 200 + b"]" * 200,
    ]


def _parse(data: bytes) -> object:
    cfg, problems = parse_config_bytes(data, "fuzz.toml")
    if problems:
        raise ConfigError(problems)  # what `run` and `check-config` report (exit 2)
    return cfg


def _bad_number(obj: object, prefix: str) -> str | None:
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            found = _bad_number(v, key + ".")
            if found:
                return found
            continue
        values = v if isinstance(v, tuple) else (v,)
        for x in values:
            if isinstance(x, float) and not math.isfinite(x) and not (math.isnan(x) and key in _NAN_MEANS_SOMETHING):
                return f"{key} = {x!r} accepted"
    return None


def _check(_data: bytes, result: object) -> str | None:
    if result is None:
        return "no config and no problem"
    return _bad_number(result, "")


TARGETS = [FuzzTarget("config-toml", _seeds, _parse, allowed=(ConfigError,), check=_check, max_len=1 << 14)]
