"""FC1's link lost for 3 s mid-deceleration under `room`: PX4 latches the daemon's last actuator values, so the
main rotor's brake keeps driving it (it reverses to about -80 rad/s) until the link returns; the daemon then
aborts to ROTOR_ACCELERATION and must bring the rotor back to +80 rad/s with the yaw held (the scenario's
bounds, sim/scenarios.py). A daemon whose yaw target jumped there (holding FC2's yaw setpoint did: 2.36 rad) fails
the control bound; this flight is the suite's only one of that recovery."""

from __future__ import annotations

import pytest

from sim.report import build_report
from sim.scenarios import SCENARIOS
from sim.world import run_scenario

# one 118 s lockstep flight: a generous limit, the machine may be busy
pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(1200)]


def test_fc1_link_loss_mid_deceleration_recovers_with_yaw_held() -> None:
    sc = SCENARIOS["fc1-link-loss"]()
    rec, info = run_scenario(sc, seed=1, realtime=False, out_dir=None, lift_feedforward=True, progress=None)
    report = build_report(rec, sc, sim_time_s=info.sim_time_s, no_ff=None, versions={})
    failed = [e for e in report["expectations"] if not e["passed"]]
    assert failed == [], failed
    m = report["fault_metrics"]
    assert min(rec.column("rotor_speed_rad_s")) < -50.0  # the latched brake reversed the rotor: the hard case
    assert m["max_yaw_error_rad"] <= 0.5
    assert m["uncontrolled_s"] <= 4.5
    assert m["ends_safe"] == 1.0
