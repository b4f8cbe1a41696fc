"""The command line lists every SPEC section 9 command; the shared parameters give SPEC section 1's figures."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from spero_onboard.cli import COMMANDS, build_parser
from spero_onboard.core.clock import ManualClock
from spero_onboard.core.params import PAPER
from spero_onboard.core.states import FlightState

pytestmark = pytest.mark.unit

SPEC_COMMANDS = {
    ("run",),
    ("sim",),
    ("check-config",),
    ("gains", "check"),
    ("gains", "tune"),
    ("replay",),
    ("plot",),
    ("mocap", "probe"),
    ("px4", "check"),
    ("actuators", "test"),
    ("ground", "watch"),
    ("ground", "send"),
}


def test_every_spec_command_is_on_the_command_line() -> None:
    assert {c.path for c in COMMANDS} == SPEC_COMMANDS
    parser = build_parser()
    for path in SPEC_COMMANDS:
        # parse_known_args reaches the leaf parser; an unknown command would exit 2
        with pytest.raises(SystemExit) as exc:
            parser.parse_args([*path, "--help"])
        assert exc.value.code == 0, path


def test_console_script_help_runs() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "spero_onboard", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for name in ("run", "sim", "check-config", "gains", "replay", "plot", "mocap", "px4", "actuators", "ground"):
        assert name in out


def test_state_numbers_are_the_heartbeat_custom_modes() -> None:
    assert [s.name for s in FlightState] == [
        "DISARMED",
        "ARMED",
        "ROTOR_SPIN_UP",
        "VTOL",
        "DECELERATION_PREPARATION",
        "ROTOR_DECELERATION",
        "FORWARD_FLIGHT_INITIATION",
        "FORWARD_FLIGHT",
        "VTOL_INITIATION",
        "ROTOR_ACCELERATION",
        "KILL",
    ]
    assert [int(s) for s in FlightState] == list(range(11))


def test_spec_section1_derived_figures() -> None:
    # rotor lift at 80 rad/s by the paper's model: 1.9 N, 7 % of the weight
    assert PAPER.rotor_lift_n(80.0) == pytest.approx(1.90982, rel=1e-4)
    assert PAPER.rotor_lift_n(80.0) / PAPER.weight_n == pytest.approx(0.0714, abs=5e-4)
    # the drag's own deceleration at 80 rad/s: D / I_rotor = 6.9 rad/s^2
    assert PAPER.rotor_drag_torque_n_m(80.0) / PAPER.i_rotor_z_kg_m2 == pytest.approx(6.86, abs=0.01)
    # drag opposes spin in both directions
    assert PAPER.rotor_drag_torque_n_m(-80.0) == -PAPER.rotor_drag_torque_n_m(80.0)
    # the wing carries the whole weight at about 20 m/s
    assert 19.0 < PAPER.wing_trim_speed_m_s() < 21.0
    assert math.isclose(PAPER.d_alt_n(0.0), PAPER.weight_n)


def test_manual_clock_moves_only_forward() -> None:
    clock = ManualClock()
    clock.advance_s(0.01)
    assert clock.monotonic_ns() == 10_000_000
    with pytest.raises(ValueError, match="backwards"):
        clock.set_ns(5)
