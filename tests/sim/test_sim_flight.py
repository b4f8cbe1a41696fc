"""The main job in closed loop: the daemon, unchanged, as its own process, flies the SIL plant in lockstep.

Each test runs `spero-onboard run` against the emulated boards and the Vicon emulator over loopback, exactly
as `spero-onboard sim` does (sim/world.py). No wall-clock waits: simulated time moves only by the lockstep.
"""

from __future__ import annotations

import dataclasses

import pytest

from sim.report import build_report, hover_rmse, transitions
from sim.scenarios import PAPER_ORDER, SCENARIOS
from sim.world import run_scenario
from spero_onboard.core.states import FlightState

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@pytest.mark.usefixtures("all_cores")  # as `spero-onboard sim` flies it: the daemon on a core of its own, polling
def test_bidirectional_flight_meets_the_papers_figures() -> None:
    scenario = SCENARIOS["bidirectional"]()
    rec, info = run_scenario(scenario, seed=1, realtime=False, out_dir=None, lift_feedforward=True, progress=None)
    report = build_report(rec, scenario, sim_time_s=info.sim_time_s, no_ff=None, versions=info.versions)
    states = [FlightState[s["state"]] for s in report["states"]]
    assert tuple(states) == PAPER_ORDER
    failed = [e for e in report["expectations"] if not e["passed"]]
    assert failed == [], failed
    # the transition times are measured, not copied: both are present and within 25 % of the paper's
    assert report["transitions"]["forward_s"] == pytest.approx(4.2, rel=0.25)
    assert report["transitions"]["backward_s"] == pytest.approx(3.8, rel=0.25)


@pytest.mark.timeout(1200)  # three 25 s flights, each with its daemon's start-up: more than one whole hover
def test_same_seed_same_flight_and_another_seed_differs() -> None:
    # the first 25 s of the hover scenario: arm, spin-up, takeoff, hover with yaw inputs
    scenario = dataclasses.replace(SCENARIOS["hover"](), duration_s=25.0)
    runs = [
        run_scenario(scenario, seed=seed, realtime=False, out_dir=None, lift_feedforward=True, progress=None)[0]
        for seed in (7, 7, 8)
    ]
    a, b, c = runs
    assert [s for s, _t0, _t1 in a.state_sequence()] == [
        FlightState.DISARMED, FlightState.ARMED, FlightState.ROTOR_SPIN_UP, FlightState.VTOL,
    ]  # fmt: skip
    assert a.state_sequence() == b.state_sequence()
    assert a.rows == b.rows  # every pose, setpoint and actuator state, bit for bit
    assert a.rows != c.rows  # the seed really drives the noise
    assert transitions(a)["aborts"] == []
    assert hover_rmse(a)["duration_s"] > 5.0
    # same seed, same report: everything but the wall-clock time it took
    reports = [build_report(r, scenario, sim_time_s=25.0, no_ff=None, versions={}) for r in (a, b, c)]
    for r in reports:
        r.pop("wall_time_s")
        r.pop("provenance")  # the config hash is of the daemon's config as written: this run's ports and folders
    assert reports[0] == reports[1]
    assert reports[0]["rmse"] != reports[2]["rmse"]


def test_trimmed_forward_flies_fw_with_the_quads_off_and_holds_its_bounds() -> None:
    scenario = SCENARIOS["trimmed-forward"]()
    rec, info = run_scenario(scenario, seed=1, realtime=False, out_dir=None, lift_feedforward=True, progress=None)
    report = build_report(rec, scenario, sim_time_s=info.sim_time_s, no_ff=None, versions=info.versions)
    failed = [e for e in report["expectations"] if not e["passed"]]
    assert failed == [], failed
    kinds = [tr["kind"] for tr in report["fc2_vtol_transitions"]]
    assert kinds == ["TRANSITION_TO_FW", "TRANSITION_TO_MC"]  # PX4's own, once each way
    assert max(rec.column("airspeed_m_s")) > 19.0  # at the wing's trim speed
