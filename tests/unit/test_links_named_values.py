"""NAMED_VALUE_FLOAT telemetry: 10-character names, version and config hash as numbers, and the
daemon sending them on both links."""

from __future__ import annotations

import pytest

from spero_onboard.app.telemetry import SHORT_NAMES, hash_number, named_values, short_name, version_number
from spero_onboard.core.messages import ActuatorSetpoint, ModeOutput
from spero_onboard.core.states import FlightState
from tests.unit.test_inputs_daemon_core import rig, settled

pytestmark = pytest.mark.unit


def test_short_names_fit_and_are_unique() -> None:
    assert all(len(v) <= 10 for v in SHORT_NAMES.values())
    assert len(set(SHORT_NAMES.values())) == len(SHORT_NAMES)
    assert short_name("yaw_error_rad") == "yaw_err"
    assert len(short_name("some_long_unknown_quantity_rad_s")) <= 10


def test_version_and_hash_numbers() -> None:
    assert version_number("0.1.0") == 100.0
    assert version_number("1.2.3+dirty") == 10203.0
    assert version_number("unknown") == 0.0
    assert hash_number("a1b2c3d4") == float(0xA1B2C3)
    assert hash_number("ffffff") < 2**24  # exact in a float32


def test_named_values_dedupe_and_extra() -> None:
    pairs = named_values({"yaw_error_rad": 0.1, "state": 3.0}, extra={"sw_ver": 100.0})
    assert pairs == [("state", 3.0), ("yaw_err", 0.1), ("sw_ver", 100.0)]


def test_daemon_sends_telemetry_with_version_and_hash_on_both_links() -> None:
    out = ModeOutput(FlightState.VTOL, "", ActuatorSetpoint(), telemetry={"yaw_error_rad": 0.25})
    r = settled(rig(lambda _: out))
    r.tick(100)
    for p in (r.p1, r.p2):
        nvf = p.take("NAMED_VALUE_FLOAT")
        names = {m.name for m in nvf}
        assert {"yaw_err", "state", "sw_ver", "cfg_hash", "overruns"} <= names
        yaw = [m.value for m in nvf if m.name == "yaw_err"]
        assert 9 <= len(yaw) <= 11  # daemon.telemetry_hz = 10
        assert yaw[-1] == pytest.approx(0.25)
        (h, *_) = [m.value for m in nvf if m.name == "cfg_hash"]
        assert h == float(int("abc", 16))  # the core was given config_hash "abc"
