"""Flights for the broken-system tests (tests/sim/test_sim_broken_*.py): a scenario flown whole at seed 1 as
``spero-onboard sim`` flies it, with whatever ``World`` options break it, and its report."""

from __future__ import annotations

from typing import Any

from sim.record import SimRecord
from sim.report import build_report
from sim.scenarios import SCENARIOS
from sim.world import run_scenario


def fly(name: str, **world: Any) -> tuple[SimRecord, dict[str, Any]]:
    sc = SCENARIOS[name]()
    rec, info = run_scenario(sc, seed=1, realtime=False, out_dir=None, lift_feedforward=True, progress=None, **world)
    return rec, build_report(rec, sc, sim_time_s=info.sim_time_s, no_ff=None, versions={})


def report(name: str, **world: Any) -> dict[str, Any]:
    return fly(name, **world)[1]


def failed(report: dict[str, Any]) -> set[str]:
    """The names of the expectations the flight failed."""
    return {e["name"] for e in report["expectations"] if not e["passed"]}
