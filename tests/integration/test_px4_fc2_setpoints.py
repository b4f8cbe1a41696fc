"""The emulated FC2's setpoints as PX4 makes them, against the daemon where the two must agree.

- The yaw stick (PX4's StickYaw): a real FC2 (PX4 main) takes no yaw setpoint while the yaw stick's filtered
  rate is above FLT_EPSILON (its PositionControl holds the current estimate instead) and locks to its yaw
  estimate once the rate has decayed, about a second after the stick is centred. If the daemon locked at another
  moment (its own stick integration, the tree before), the two would hold different headings after every yaw
  input and the loops would fight.
- An estimator reset: PX4's flight tasks move their setpoints with it.

The board is the emulated FC2 (sim/px4/fc2.py, written from PX4's source), on a loopback port it never uses:
its stick and reset paths are called directly."""

from __future__ import annotations

import pytest

from sim.px4.fc2 import Fc2Board
from sim.px4.params import ParamStore, default_params_path, load_params_file
from spero_onboard.app.inputs import yaw_rate_from_stick
from spero_onboard.config.schema import RcConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.control.gains import DEFAULT_YAW_CASCADED
from spero_onboard.control.yaw import YawController, cb_torque_limits
from spero_onboard.core.params import PAPER

pytestmark = pytest.mark.integration

DT = 0.01


@pytest.mark.parametrize("pulse", [1560, 1650, 1800, 2000, 1300, 1000])
def test_the_daemon_and_fc2_free_and_lock_the_heading_on_the_same_tick(pulse: int) -> None:
    fc2 = Fc2Board(port=0, params=ParamStore(load_params_file(default_params_path("fc2"))))
    try:
        ctrl = YawController(DEFAULT_YAW_CASCADED, ControlConfig())
        lo, hi = cb_torque_limits("-z opposite", PAPER)
        rc = RcConfig()
        yaw = 0.0
        daemon_free, fc2_free = [], []
        for k in range(400):  # 1.5 s of stick, then 2.5 s centred; the vehicle turns at the daemon's rate
            us = pulse if k < 150 else 1500
            fc2.rc_channels_us = [1500, 1500, 1500, us, 1000, 1000, 1000, 1000]
            rate_fc2 = fc2._stick_yaw(fc2.sticks()[3], yaw, DT)
            cmd = ctrl.step(yaw, None, yaw_rate_from_stick(us, rc), dt_s=DT, lo_n_m=lo, hi_n_m=hi, feedforward_n_m=0.0)
            assert ctrl.stick_rate_rad_s == pytest.approx(rate_fc2, abs=2e-4)  # the same filtered stick
            daemon_free.append(cmd.target_rad == yaw and cmd.error_rad == 0.0)
            fc2_free.append(fc2._yaw_sp == yaw)
            yaw += rate_fc2 * DT + (0.002 if k >= 150 else 0.0)  # after the release the vehicle creeps on
        assert daemon_free == fc2_free
        lock = daemon_free.index(False)
        assert 150 < lock < 400  # locked a while after the release (the filter's decay), not at it
        assert fc2._yaw_sp == pytest.approx(cmd.target_rad, abs=1e-12)  # the same held heading
    finally:
        fc2.close()


def test_fc2s_position_and_yaw_setpoints_move_with_an_estimator_reset() -> None:
    """PX4's flight tasks on an EKF reset (FlightTask::_checkEkfResetCounters): the smooth-velocity task puts its
    position setpoint where the estimate now is, and the heading setpoint turns by the reset's step; without that
    a vision reset (a re-defined mocap body) would fly the vehicle the reset's length."""
    fc2 = Fc2Board(port=0, params=ParamStore(load_params_file(default_params_path("fc2"))))
    try:
        fc2._pos_sp = [1.0, 2.0, -1.0]
        fc2._yaw_sp = 0.2
        fc2._on_ekf_resets()
        assert fc2._pos_sp == [1.0, 2.0, -1.0]  # no reset: nothing moves
        ekf = fc2.ekf
        ekf.xy_reset_counter += 1
        ekf.heading_reset_counter += 1
        ekf.delta_heading = 0.1
        fc2._on_ekf_resets()
        p = ekf.pos_ned_m
        assert fc2._pos_sp[:2] == [p[0], p[1]]
        assert fc2._pos_sp[2] == -1.0  # no height reset
        assert fc2._yaw_sp == pytest.approx(0.3)
        ekf.z_reset_counter += 1
        fc2._on_ekf_resets()
        assert fc2._pos_sp[2] == p[2]
    finally:
        fc2.close()
