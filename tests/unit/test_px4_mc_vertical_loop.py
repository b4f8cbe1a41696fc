"""FC2's MC vertical velocity loop as PX4's PositionControl runs it: anti-windup while the thrust is saturated,
and which state survives a spell in FW (the position loop's integral does, the rate loop's does not)."""

from __future__ import annotations

import math

import pytest

from sim.px4.mc_control import McController, McGains, McSetpoint
from sim.px4.params import ParamStore, default_params_path, load_params_file

pytestmark = pytest.mark.unit

LEVEL = (1.0, 0.0, 0.0, 0.0)
NAN3 = (math.nan, math.nan, math.nan)
VZ_ONLY = McSetpoint(NAN3, (0.0, 0.0, 0.0), level_xy=True)  # PX4's transition task: vertical velocity only


def _controller() -> McController:
    return McController(McGains.from_params(ParamStore(load_params_file(default_params_path("fc2")))))


def _run(c: McController, vz_m_s: float, steps: int = 100) -> float:
    thrust = 0.0
    for _ in range(steps):
        out = c.update(0.01, VZ_ONLY, pos=(0.0, 0.0, -3.0), vel=(0.0, 0.0, vz_m_s), q=LEVEL, rates=(0.0, 0.0, 0.0))
        thrust = out.thrust_norm
    return thrust


@pytest.mark.parametrize(("vz_m_s", "saturated_at"), [(5.0, "max"), (-5.0, "min")])
def test_no_integration_while_the_thrust_is_saturated_the_same_way(vz_m_s: float, saturated_at: str) -> None:
    c = _controller()
    thrust = _run(c, vz_m_s)
    g = c.gains
    assert thrust == pytest.approx(g.thr_max if saturated_at == "max" else g.thr_min)
    assert c.vel_integral_z_m_s2 == 0.0


def test_integrates_the_vertical_velocity_error_when_not_saturated() -> None:
    c = _controller()
    _run(c, 0.1)  # sinking slowly: 1 s of a -0.1 m/s error at MPC_Z_VEL_I_ACC
    assert c.vel_integral_z_m_s2 == pytest.approx(-0.1 * c.gains.z_vel_i * 1.0, rel=1e-6)


def test_a_spell_in_fw_keeps_the_velocity_integral_and_clears_the_rest() -> None:
    c = _controller()
    _run(c, 0.1)
    kept = c.vel_integral_z_m_s2
    assert kept != 0.0
    c.reset_rate_loop()
    assert c.vel_integral_z_m_s2 == kept
    c.reset()
    assert c.vel_integral_z_m_s2 == 0.0
