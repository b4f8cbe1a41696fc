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

from sim.report import build_report
from sim.scenarios import SCENARIOS
from sim.world import run_scenario

#: two whole flights
pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(1200)]


def _report(**world: Any) -> dict[str, Any]:
    sc = SCENARIOS["latch-fails"]()
    rec, info = run_scenario(sc, seed=1, realtime=False, out_dir=None, lift_feedforward=True, progress=None, **world)
    return build_report(rec, sc, sim_time_s=info.sim_time_s, no_ff=None, versions={})


def _failed(report: dict[str, Any]) -> set[str]:
    return {e["name"] for e in report["expectations"] if not e["passed"]}


def _states(report: dict[str, Any]) -> list[str]:
    return [s["state"] for s in report["states"]]


def test_a_latch_check_that_takes_175_deg_for_latched_flies_forward_and_fails() -> None:
    good = _report()
    assert good["passed"], good["expectations"]
    assert "FORWARD_FLIGHT" not in _states(good)
    broken = _report(daemon_overrides={"modes": {"flip_tol_deg": 20.0}})
    assert "FORWARD_FLIGHT" in _states(broken)
    assert _failed(broken) == {"never enters FORWARD_FLIGHT"}, broken["expectations"]
