"""A daemon whose state machine never hears that a source is lost (a ``sitecustomize`` in its environment patches
``health_problems``, as tests/sim/test_sim_flood_every_input.py breaks the ground link):

- deaf to mocap's or FC1's loss, under `mocap-dropout` and `fc1-link-loss` it goes on stopping the rotor blind
  until its stall detector aborts the stop (2.2 s after the occlusion instead of 0.33 s; 3.0 s after the link's
  loss instead of 1.03 s), and the scenario's bound on the time to the abort fails;
- deaf to FC2's loss (nor the RC lost that comes through FC2), it completes the stop and flies forward without FC2
  or the pilot, so the rotor rises again 32 s after the loss instead of 1.1 s, and `fc2-link-loss`'s bound on the
  rotor's spin-up fails.

And the good flight of `fc1-link-loss`, whose recovery from the latched reverse brake is the suite's only one."""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

import pytest

from sim.record import SimRecord
from sim.report import build_report
from sim.scenarios import DROPOUT_ABORT_S, FC1_LOSS_ABORT_S, FC2_LOSS_SPINUP_S, SCENARIOS
from sim.world import World, judge_faults
from tests.sim.broken import failed, fly

#: a test flies up to two whole flights (the good one, flown once for the module by ``good_flight`` where two tests read
#: it, and a broken one), longer than the suite's default timeout allows on a loaded machine
pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(1200)]


@functools.cache
def good_flight(name: str) -> tuple[SimRecord, dict[str, Any]]:
    """The scenario's flight as the daemon flies it (seed 1), flown once for this module's tests (read, never
    changed: the record only grows while it flies)."""
    return fly(name)


#: the broken daemon of the test below: the lost sources never reach the state machine
DEAF_SITE = """
from spero_onboard.modes import machine
_health_problems = machine.health_problems
def health_problems(i, *, rc=True):
    return [p for p in _health_problems(i, rc=rc) if p not in {problems!r}]
machine.health_problems = health_problems
"""
#: what the deaf daemon's own log shows: the layer behind the broken one (its stall detector) gave up the stop
STALL_ABORT = "rotor deceleration aborted: no progress"


@pytest.mark.parametrize(
    ("scenario", "problems", "want", "layer"),
    [
        (
            "mocap-dropout",
            ("mocap lost",),
            f"bound: fault_to_state_s(ROTOR_ACCELERATION) <= {DROPOUT_ABORT_S:g}",
            STALL_ABORT,
        ),
        (
            "fc1-link-loss",
            ("FC1 link lost",),
            f"bound: fault_to_state_s(ROTOR_ACCELERATION) <= {FC1_LOSS_ABORT_S:g}",
            STALL_ABORT,
        ),
        # FC2's link carries the pilot's RC too: deaf to both, the daemon completes the stop and flies forward
        # without FC2 or the pilot (its log: the stop completed), and the rotor rises again only at the pilot's
        # backward transition (32 s after the loss; the good daemon's 1.1 s)
        (
            "fc2-link-loss",
            ("FC2 link lost", "RC lost"),
            f"bound: fault_to_rotor_spinup_s <= {FC2_LOSS_SPINUP_S:g}",
            "ROTOR_DECELERATION -> FORWARD_FLIGHT_INITIATION",
        ),
    ],
    ids=["mocap-dropout", "fc1-link-loss", "fc2-link-loss"],
)
def test_a_daemon_deaf_to_a_loss_stops_the_rotor_blind_and_aborts_too_late(
    tmp_path: Path, scenario: str, problems: tuple[str, ...], want: str, layer: str
) -> None:
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(DEAF_SITE.format(problems=set(problems)))
    sc = SCENARIOS[scenario]()
    good = good_flight(scenario)[1]
    assert good["passed"], good["expectations"]
    world = World(sc, seed=1, work_dir=tmp_path / "run", lift_feedforward=True, realtime=False)
    world.daemon.env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))
    rec = world.run(None)
    judge_faults(rec)
    broken = build_report(rec, sc, sim_time_s=sc.duration_s, no_ff=None, versions={})
    assert want in failed(broken) - failed(good), broken["expectations"]
    assert layer in (tmp_path / "run" / "daemon.log").read_text()


def test_fc1_link_loss_mid_deceleration_recovers_with_yaw_held() -> None:
    """FC1's link lost for 3 s mid-deceleration under `room` (the good flight of the test above): PX4 latches the
    daemon's last actuator values, so the main rotor's brake keeps driving it (it reverses to about -80 rad/s)
    until the link returns; the daemon then aborts to ROTOR_ACCELERATION and must bring the rotor back to
    +80 rad/s with the yaw held (the scenario's bounds, sim/scenarios.py). A daemon whose yaw target jumped there
    (holding FC2's yaw setpoint did: 2.36 rad) fails the control bound; this flight is the suite's only one of
    that recovery."""
    rec, report = good_flight("fc1-link-loss")
    assert report["passed"], report["expectations"]
    m = report["fault_metrics"]
    assert min(rec.column("rotor_speed_rad_s")) < -50.0  # the latched brake reversed the rotor: the hard case
    assert m["max_yaw_error_rad"] <= 0.5
    assert m["uncontrolled_s"] <= 4.5
    assert m["ends_safe"] == 1.0
