"""Every verdict of the sim can fail: deliberately broken systems fail the scenario that should catch them.

- the pilot's kill switch not reaching the kill channel (the transmitter sends it on channel 10): neither PX4's
  own kill nor the daemon's acts, the `kill` scenario's bound on motors-off fails;
- the daemon's yaw feedback removed (feedforward only, through config: gains scaled to 1e-6, since zero gains
  are refused by the daemon's own stability check, with stability_margin 0 so it accepts them): it does not
  fail yet (xfail, strict: the reason says why), and
- the relay forwarding one pose a second (``[mocap] rate_hz = 1``): FC2 controls on its own EKF, which fuses a
  simulated IMU and dead-reckons between vision fixes with drift, so the hover figures fail.

The restart taking 3 s and a unit systemd gives up on: tests/sim/test_sim_restart.py."""

from __future__ import annotations

from typing import Any

import pytest

from sim.pilot import RcMap
from sim.report import build_report
from sim.scenarios import SCENARIOS
from sim.world import run_scenario
from spero_onboard.control.config import ControlConfig
from spero_onboard.control.yaw import resolve_yaw_gains

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def _report(name: str, **world: Any) -> dict[str, Any]:
    sc = SCENARIOS[name]()
    rec, info = run_scenario(sc, seed=1, realtime=False, out_dir=None, lift_feedforward=True, progress=None, **world)
    return build_report(rec, sc, sim_time_s=info.sim_time_s, no_ff=None, versions={})


def _failed(report: dict[str, Any]) -> set[str]:
    return {e["name"] for e in report["expectations"] if not e["passed"]}


def test_the_kill_stops_every_motor_and_a_kill_that_does_not_act_fails() -> None:
    good = _report("kill")
    assert good["passed"], _failed(good)
    assert good["fault_metrics"]["kill_to_motors_off_s"] <= 0.3
    broken = _report("kill", transmitter=RcMap(kill=10))
    assert not broken["passed"]
    assert "bound: kill_to_motors_off_s <= 0.3" in _failed(broken)


def _feedforward_only() -> dict[str, dict[str, object]]:
    g = resolve_yaw_gains(ControlConfig())
    gains = [g.outer.kp, g.outer.ki, g.inner.kp, g.inner.ki, g.inner.kd]
    return {"control": {"yaw_gains_explicit": [1e-6 * x for x in gains], "stability_margin": 0.0}}


@pytest.mark.xfail(
    strict=True,
    reason="FC2's quads hold yaw on their own: its MC yaw loop through the quads' yaw moment (0.016 m per N: "
    "0.7 N of differential thrust carries the rotor's 0.011 N m drag reaction in hover) and the daemon's drag "
    "and d_yaw feedforward, exact in the sim, leave nothing for the daemon's feedback to do; measured on "
    "2026-12-17 under room: every expectation passes, yaw RMSE (b) 0.015 vs 0.012 rad, max yaw error 0.070 vs "
    "0.061 rad. Failing it needs a requirement on who carries yaw in VTOL (the paper: the counterbalances); "
    "note that today the two yaw loops share it oddly (hover, mean |yaw torque|: quads 0.013 / counterbalances "
    "0.0045 N m with the feedback, 0.0057 / 0.0105 without)",
)
def test_the_daemons_yaw_feedback_removed_fails_the_paper_flight() -> None:
    broken = _report("bidirectional", daemon_overrides=_feedforward_only())
    assert not broken["passed"], broken["expectations"]


def test_the_relay_forwarding_one_pose_a_second_fails_the_paper_flight() -> None:
    broken = _report("bidirectional", daemon_overrides={"mocap": {"rate_hz": 1}})
    assert not broken["passed"], broken["expectations"]
