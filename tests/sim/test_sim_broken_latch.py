"""A latch check too loose flies forward on an unlatched wing, and `latch-fails` now fails it.

The wing's latch misses its pin (the plant's flip settles at 175 deg instead of 190, sim/plant_config.py
``latch_fails_stop_deg``). The daemon calls the wing "same and latched" within ``[modes] flip_tol_deg`` of 190 deg
(5 deg), so forward flight initiation times out and aborts to VTOL_INITIATION, and the vehicle never reaches
forward flight. With the tolerance at 20 deg (a config the daemon accepts) it takes 175 deg for latched and flies
forward on the unlatched wing; that flight held every control bound and, since the pilot's backward transition
visits VTOL_INITIATION too, passed every verdict (measured 2026-12-18, seed 1) until the scenario said
``never_visit=(FORWARD_FLIGHT,)`` (sim/scenarios.py ``_NO_FORWARD``)."""

from __future__ import annotations

from typing import Any

import pytest

from tests.sim.broken import failed, report

#: two whole flights
pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(1200)]


def _states(flight: dict[str, Any]) -> list[str]:
    return [s["state"] for s in flight["states"]]


def test_a_latch_check_that_takes_175_deg_for_latched_flies_forward_and_fails() -> None:
    good = report("latch-fails")
    assert good["passed"], good["expectations"]
    assert "FORWARD_FLIGHT" not in _states(good)
    broken = report("latch-fails", daemon_overrides={"modes": {"flip_tol_deg": 20.0}})
    assert "FORWARD_FLIGHT" in _states(broken)
    assert failed(broken) == {"never enters FORWARD_FLIGHT"}, broken["expectations"]
