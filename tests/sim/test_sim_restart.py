"""`kill -9` of the daemon mid-VTOL and a hang, supervised as systemd supervises the shipped unit.

The suite charges each restart a stated budget of simulated time (``outage="charged"``: RestartSec from the
unit, then sim/supervisor.py RestartBudget, then the new daemon's own settle in lockstep, over once it has read
both boards' state) instead of pacing the outage on the wall clock, so every figure here is exact and does not
depend on the machine's speed. The paced outage (the default of ``spero-onboard sim``) is checked for what it
does, not for how long it takes.

The verdict can fail: a restart taking 3 s, or a unit that systemd gives up on, fails the daemon-crash
bounds (sim/scenarios.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sim.report import build_report
from sim.scenarios import SCENARIOS, FaultSpec, Scenario
from sim.supervisor import UNIT_FILE, RestartBudget, read_unit
from sim.verdicts import metrics
from sim.world import World, judge_faults
from spero_onboard.core.states import FlightState

pytestmark = [pytest.mark.sim, pytest.mark.slow]
FAULT_AT_S = 15.0
TICK_S = 0.01


def _scenario(fault: str) -> Scenario:
    """The daemon-crash (or -hang) scenario's bounds on a shorter flight: hover, the fault at 15 s, 22 s."""
    base = SCENARIOS[fault]()
    return dataclasses.replace(
        base,
        actions=SCENARIOS["hover"]().actions,
        duration_s=22.0,
        faults=(FaultSpec(fault, FAULT_AT_S),),
        must_visit=(FlightState.VTOL,),
        final_state=None,
        expected_states=None,
    )


def _fly(tmp_path: Path, scenario: Scenario, **kw: object) -> World:
    world = World(scenario, seed=3, work_dir=tmp_path, lift_feedforward=False, outage="charged", **kw)
    judge_faults(world.run(None))  # what run_scenario does after the flight: each fault's outcome
    return world


def test_kill_9_mid_vtol_restart_costs_exactly_its_budget_and_repeats(tmp_path: Path) -> None:
    sc = _scenario("daemon-crash")
    a = _fly(tmp_path / "a", sc)
    b = _fly(tmp_path / "b", sc)
    assert a.record.rows == b.record.rows  # the restart is deterministic: same seed, same flight, bit for bit
    rec = a.record
    assert a.supervisor.restarts == 1
    assert a.supervisor.gave_up is None
    assert rec.realtime_paced_s == 0.0  # charged: nothing waited on the wall clock
    m = metrics(rec)
    # RestartSec (read from the unit) + the budget, then the new daemon's settle, which ends as soon as both
    # boards' state has been read (app/core.py _settled: heartbeats, EXTENDED_SYS_STATE, RAW_RPM; a few ticks
    # in lockstep), and its first actuator tick. A settle waiting out settle_s (0.2 s) would fail the upper bound.
    base = read_unit().restart_s + RestartBudget().total_s
    assert base <= m["uncontrolled_s"] <= base + 0.1, m
    assert base + 0.1 < base + a.config.daemon.settle_s  # the bound above can tell the two settles apart
    report = build_report(rec, sc, sim_time_s=sc.duration_s, no_ff=None, versions={})
    failed = [e for e in report["expectations"] if not e["passed"]]
    assert failed == [], failed
    # the vehicle kept hovering on FC2 and the rotor kept spinning; the EKFs are fed by the new daemon
    t = rec.column("t_s")
    after = [i for i in range(len(t)) if t[i] >= FAULT_AT_S]
    assert min(rec.column("rotor_speed_rad_s")[i] for i in after) > 70.0
    assert all(rec.column("landed")[i] < 0.5 for i in after)
    states = [FlightState(int(rec.column("state")[i])) for i in after if rec.column("state")[i] >= 0]
    assert FlightState.VTOL in states[-10:]
    assert FlightState.DISARMED not in states
    assert a.fc1.ekf.fusing
    assert a.fc2.ekf.fusing


def test_a_restart_taking_3_s_fails_the_verdict(tmp_path: Path) -> None:
    sc = _scenario("daemon-crash")
    slow = RestartBudget(imports_s=1.9)  # the whole start 3 s instead of 1.86 s
    assert slow.total_s == pytest.approx(3.0)
    world = _fly(tmp_path, sc, restart_budget=slow)
    report = build_report(world.record, sc, sim_time_s=sc.duration_s, no_ff=None, versions={})
    failed = {e["name"] for e in report["expectations"] if not e["passed"]}
    assert not report["passed"]
    assert "bound: uncontrolled_s <= 3" in failed, failed


def test_a_unit_systemd_gives_up_on_fails_the_verdict(tmp_path: Path) -> None:
    unit = tmp_path / "unit.service"
    unit.write_text(UNIT_FILE.read_text().replace("StartLimitBurst=10", "StartLimitBurst=1"))
    sc = _scenario("daemon-crash")
    world = _fly(tmp_path / "run", sc, unit_file=unit)
    assert world.supervisor.gave_up is not None
    assert "repeated too quickly" in world.supervisor.gave_up
    report = build_report(world.record, sc, sim_time_s=sc.duration_s, no_ff=None, versions={})
    failed = {e["name"] for e in report["expectations"] if not e["passed"]}
    assert "systemd keeps the unit" in failed, failed
    assert "bound: restarts >= 1" in failed, failed


def test_a_hang_is_killed_by_the_watchdog_armed_after_ready(tmp_path: Path) -> None:
    sc = _scenario("daemon-hang")
    world = _fly(tmp_path, sc)
    sup = world.supervisor
    assert sup.restarts == 1
    assert sup.watchdog_kills == 1
    kills = [t for t, text in sup.events if text.startswith("watchdog timeout")]
    # WATCHDOG=1 goes out every WatchdogSec / 2 of the daemon's (simulated) time: the kill comes between 1 and 2 s
    # after the hang
    assert FAULT_AT_S + 1.0 - TICK_S <= kills[0] <= FAULT_AT_S + 2.0 + TICK_S, sup.events
    readies = [t for t, text in sup.events if text.startswith("READY=1")]
    assert len(readies) == 2
    assert readies[1] > kills[0]
    report = build_report(world.record, sc, sim_time_s=sc.duration_s, no_ff=None, versions={})
    failed = [e for e in report["expectations"] if not e["passed"]]
    assert failed == [], failed


def test_the_paced_outage_runs_on_the_wall_clock_and_the_daemon_comes_back(tmp_path: Path) -> None:
    """The default of `spero-onboard sim`: while no daemon answers, simulated time runs at real-time pace. Only
    what happens is checked here, never how long it takes (that is the machine's)."""
    sc = _scenario("daemon-crash")
    world = World(sc, seed=3, work_dir=tmp_path, lift_feedforward=False)
    rec = world.run(None)
    judge_faults(rec)
    assert world.supervisor.restarts == 1
    assert rec.realtime_paced_s > 0.0
    assert any(src == "sim" and "back in control" in text for _t, src, text in rec.events), rec.events
