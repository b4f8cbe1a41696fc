"""The flight-mode core refuses gains that fail either stability check at the configured rate: the
paper's cascaded yaw gains at 100 Hz fail the sampled check; the defaults pass both."""

from __future__ import annotations

import pytest

from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.core.params import PAPER
from spero_onboard.errors import StabilityError
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.core import FlightModeCore

pytestmark = pytest.mark.unit


def _core(ctrl: ControlConfig) -> FlightModeCore:
    return FlightModeCore(ModesConfig(), ctrl, ActuatorConfig(), PAPER)


def test_paper_gains_at_100_hz_are_refused_naming_the_sampled_root() -> None:
    with pytest.raises(StabilityError) as exc:
        _core(ControlConfig(yaw_gains="paper", loop_hz=100.0))
    text = str(exc.value)
    assert "sampled at 100 Hz" in text
    assert "|z|" in text
    assert "Routh" not in text  # the paper's set passes the continuous check


def test_defaults_are_accepted() -> None:
    assert _core(ControlConfig()).gains == _core(ControlConfig(yaw_gains="default")).gains


def test_gains_failing_routh_hurwitz_are_refused_naming_the_inequality() -> None:
    # inner loop: tiny kp2 against a large ki2, so a3·a2 < a4·a1 (Routh–Hurwitz)
    with pytest.raises(StabilityError, match="Routh"):
        _core(ControlConfig(yaw_gains_explicit=(1.0, 0.0, 0.01, 1.0, 0.0)))
