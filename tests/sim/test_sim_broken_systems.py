"""Every verdict of the sim can fail: deliberately broken systems fail the scenario that should catch them.

- the pilot's kill switch not reaching the kill channel (the transmitter sends it on channel 10): neither PX4's
  own kill nor the daemon's acts, the `kill` scenario's bound on motors-off fails;
- the daemon's yaw feedback removed (feedforward only, through config: gains scaled to 1e-6, since zero gains
  are refused by the daemon's own stability check, with stability_min_decay_per_s and stability_min_damping 0
  so that it accepts them): it loses the heading under the `yaw-load` scenario's load (the paper's Fig. 4d), and
- a relay without the jump gate: it passes a re-defined mocap body as motion, and the vehicle is flown the jump
  (the `mocap-jump` scenario's bound on the vehicle's true excursion fails);
- the relay forwarding one pose a second (``[mocap] rate_hz = 1``): the daemon's own checks refuse to fly on it
  (the rotor's spin-up shows no progress within its 1 s and aborts to ARMED; the preflight then finds the mocap's
  latency above 50 ms), so the vehicle never takes off and the paper flight's state order and hover figures fail
  (its good flight, which passes every verdict, is tests/sim/test_sim_flight.py's, the suite's one flight of it);
- FC2's horizontal position loop about a fifth as stiff as PX4's defaults (MPC_XY_P 0.2, MPC_XY_VEL_P_ACC 0.6): the
  `gust` scenario's gust pushes the vehicle metres off its setpoint, and its position bound fails.

A daemon deaf to a lost source: tests/sim/test_sim_broken_deaf.py; a latch check too loose:
tests/sim/test_sim_broken_latch.py; the restart taking 3 s and a unit systemd gives up on:
tests/sim/test_sim_restart.py (each file its own, so that parallel workers share the flights out).

Flown by tests/sim/broken.py."""

from __future__ import annotations

import pytest

from sim.pilot import RcMap
from sim.scenarios import GUST_POSITION_ERROR_M
from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.control.yaw import resolve_yaw_gains
from spero_onboard.core.params import PAPER
from spero_onboard.errors import StabilityError
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.core import FlightModeCore
from tests.sim.broken import failed, report

#: a test flies two whole flights (a good one and a broken one), longer than the suite's default timeout allows on a
#: loaded machine
pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(1200)]


def test_the_kill_stops_every_motor_and_a_kill_that_does_not_act_fails() -> None:
    good = report("kill")
    assert good["passed"], failed(good)
    assert good["fault_metrics"]["kill_to_motors_off_s"] <= 0.3
    broken = report("kill", transmitter=RcMap(kill=10))
    assert not broken["passed"]
    assert "bound: kill_to_motors_off_s <= 0.3" in failed(broken)


def _feedforward_only_gains() -> tuple[float, float, float, float, float]:
    kp1, ki1, kp2, ki2, kd2 = (1e-6 * x for x in resolve_yaw_gains(ControlConfig()).as_flat())
    return (kp1, ki1, kp2, ki2, kd2)


def _feedforward_only() -> dict[str, dict[str, object]]:
    return {
        "control": {
            "yaw_gains_explicit": list(_feedforward_only_gains()),
            "stability_min_decay_per_s": 0.0,
            "stability_min_damping": 0.0,
        }
    }


def test_the_feedforward_only_override_is_a_config_the_daemon_flies() -> None:
    """The broken system below must be the daemon flying without yaw feedback, not a config the daemon refuses
    (a refused config is an exception, which an xfail counts as the expected failure: a check that cannot fail)."""
    gains = _feedforward_only_gains()
    ok = ControlConfig(yaw_gains_explicit=gains, stability_min_decay_per_s=0.0, stability_min_damping=0.0)
    FlightModeCore(ModesConfig(), ok, ActuatorConfig(), PAPER)  # the daemon's own check at construction
    with pytest.raises(StabilityError):  # the two keys are what makes it fly
        FlightModeCore(ModesConfig(), ControlConfig(yaw_gains_explicit=gains), ActuatorConfig(), PAPER)


def test_the_daemons_yaw_feedback_removed_fails_the_yaw_load() -> None:
    """The paper's own test of the yaw loop (its Fig. 4d): a load at the plant's input, here a steady yaw moment
    beyond the quads' yaw authority (sim/plant_config.py ``yaw_load_n_m``). The good daemon's cascaded loop moves
    the counterbalances and holds the heading; with feedforward only they give the rotor's modelled reaction and
    nothing more, the quads saturate and the vehicle turns away (measured seed 1, room: max |yaw error| 0.12 rad
    good, 3.1 rad feedforward only).

    The paper flight alone cannot tell the two apart: its yaw load at hover is the rotor's drag reaction
    (0.011 N m), well inside the quads' authority, and FC2's yaw-rate integrator (MC_YAWRATE_I) takes it up as
    fast as the daemon's loop would (both pass every verdict; hover yaw RMSE 1.4 / 1.1 mrad, max yaw error 0.007 /
    0.015 rad, measured at 0a76533)."""
    good = report("yaw-load")
    assert good["passed"], failed(good)
    broken = report("yaw-load", daemon_overrides=_feedforward_only())
    assert "bound: max_yaw_error_rad <= 0.5" in failed(broken) - failed(good), broken["expectations"]


def test_a_relay_that_passes_a_mocap_jump_as_motion_fails_the_mocap_jump() -> None:
    """A re-defined mocap body (the pose jumps 0.5 m, the vehicle does not move). The good relay holds the jump
    until 5 samples agree, then passes it with a new reset_counter: FC2's EKF resets, PX4 moves its setpoints and
    the daemon moves its offboard hold (lift feedforward) with it, and the vehicle stays (0.116 m within 5 s at seed
    1; 0.62 m before the hold followed the jump). A relay without the jump gate (a speed gate of 1000 m/s and one
    agreeing sample) passes it as motion, without a reset: FC2's EKF comes to the new frame on its own and the
    daemon's hold, which knows of no jump, is flown to (0.39 m within 5 s)."""
    good = report("mocap-jump")
    assert good["passed"], failed(good)
    broken = report("mocap-jump", daemon_overrides={"mocap": {"reacquire_samples": 1, "max_speed_m_s": 1000.0}})
    assert "bound: fault_excursion_m <= 0.25" in failed(broken) - failed(good), broken["expectations"]


def test_the_relay_forwarding_one_pose_a_second_fails_the_paper_flight() -> None:
    broken = report("bidirectional", daemon_overrides={"mocap": {"rate_hz": 1}})
    # the good flight passes all of these (tests/sim/test_sim_flight.py asserts it passes every expectation)
    want = {"states in the expected order", *(f"VTOL hover RMSE {k} no worse than the paper's" for k in ("x_m", "y_m"))}
    assert want <= failed(broken), broken["expectations"]
    assert "VTOL" not in [s["state"] for s in broken["states"]]  # it never took off


def test_a_soft_position_loop_is_blown_off_its_setpoint_by_the_gust() -> None:
    good = report("gust")
    assert good["passed"], good["expectations"]
    broken = report("gust", board_params={2: {"MPC_XY_P": 0.2, "MPC_XY_VEL_P_ACC": 0.6}})
    assert f"bound: max_position_error_m <= {GUST_POSITION_ERROR_M}" in failed(broken) - failed(good), broken[
        "expectations"
    ]
