"""How busy the machine is never decides a flight: a live daemon that the scheduler does not run for a while
(stood in for here by stopping its process for 1.5 s of wall time from outside the sim, as a loaded machine
would starve it) is waited for, and the flight is the same as an unstalled one's. Before, a daemon that did
not answer a tick within 1 s of wall time was taken for dead: the sim paced the flight in real time without
it, and a campaign on a busy machine aborted a rotor deceleration (yaw rate runaway) that passes alone.

The daemon's own faults (daemon-crash SIGKILL, daemon-hang SIGSTOP by the sim) are known to the runner at
once and still take the daemon down: tests/sim/test_sim_restart.py."""

from __future__ import annotations

import dataclasses
import os
import signal
import threading
from pathlib import Path

import pytest

from sim.scenarios import SCENARIOS
from sim.world import World

pytestmark = [pytest.mark.sim, pytest.mark.slow]

STALL_AT_S = 2.0
STALL_WALL_S = 1.5  # longer than the 1 s of wall time that used to count as "daemon silent"


class StallingWorld(World):
    """At STALL_AT_S (between two ticks, where the daemon faults act) the daemon's process is stopped from
    outside the sim (``DaemonProcess.stopped`` stays False: the runner is not told) and continued by a timer."""

    stalled = False

    def _apply_daemon_faults(self, t: float) -> None:
        super()._apply_daemon_faults(t)
        pid = self.daemon.pid
        if not self.stalled and t >= STALL_AT_S and pid is not None:
            self.stalled = True
            os.kill(pid, signal.SIGSTOP)
            timer = threading.Timer(STALL_WALL_S, os.kill, (pid, signal.SIGCONT))
            timer.daemon = True
            timer.start()


def test_a_daemon_the_machine_does_not_schedule_for_1_5_s_flies_the_same_flight(tmp_path: Path) -> None:
    scenario = dataclasses.replace(SCENARIOS["hover"](), duration_s=4.0, faults=())
    runs = []
    for cls in (World, StallingWorld):
        world = cls(scenario, seed=3, work_dir=tmp_path / cls.__name__, lift_feedforward=True, profile="room")
        runs.append((world, world.run(None)))
    (_, good), (stalling, stalled) = runs
    assert isinstance(stalling, StallingWorld)
    assert stalling.stalled
    assert stalled.realtime_paced_s == 0.0  # never taken for down
    assert not [e for e in stalled.events if e[1] == "sim" and "silent" in e[2]], stalled.events
    assert stalled.rows == good.rows
    assert [e for e in stalled.events if "config" not in e[2]] == [e for e in good.events if "config" not in e[2]]
