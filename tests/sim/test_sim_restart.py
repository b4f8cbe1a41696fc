"""`kill -9` of the daemon mid-VTOL and a restart (as systemd's Restart=always does): while no daemon answers,
the sim paces simulated time in real time (SPEC section 6), so the restart costs what it would in the air.
The new daemon must be back in control within 1 s of simulated time, with the vehicle still hovering, the
rotor still driven (never stopped because the daemon restarted) and both EKFs fed again."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from sim.scenarios import SCENARIOS, FaultSpec
from sim.world import World
from spero_onboard.core.states import FlightState

pytestmark = [pytest.mark.sim, pytest.mark.slow]
CRASH_AT_S = 15.0


def test_kill_9_mid_vtol_back_in_control_within_1s(tmp_path: Path) -> None:
    scenario = dataclasses.replace(
        SCENARIOS["hover"](), duration_s=22.0, faults=(FaultSpec("daemon-crash", CRASH_AT_S),)
    )
    world = World(scenario, seed=3, work_dir=tmp_path, lift_feedforward=False)
    rec = world.run(None)
    assert world.daemon.starts == 2
    back = [t for t, src, text in rec.events if src == "sim" and "back in control" in text]
    assert back, rec.events
    outage_s = back[0] - CRASH_AT_S
    assert 0.0 < outage_s < 1.0, f"back in control {outage_s:.2f} s (simulated) after the kill"
    assert rec.realtime_paced_s >= outage_s - 0.05  # the outage really ran on the wall clock
    # the vehicle kept hovering on FC2 and the rotor kept spinning
    t = rec.column("t_s")
    after = [i for i in range(len(t)) if t[i] >= CRASH_AT_S]
    z_err = [abs(rec.column("z_m")[i] - rec.column("sp_z_m")[i]) for i in after]
    assert max(z_err) < 0.1
    assert min(rec.column("rotor_speed_rad_s")[i] for i in after) > 70.0
    assert all(rec.column("landed")[i] < 0.5 for i in after)
    states = [FlightState(int(rec.column("state")[i])) for i in after if rec.column("state")[i] >= 0]
    assert FlightState.VTOL in states[-10:]
    assert FlightState.DISARMED not in states  # resumed VTOL, never passed through DISARMED
    # the EKFs are fed by the new daemon
    assert world.fc1.ekf.fusing
    assert world.fc2.ekf.fusing
