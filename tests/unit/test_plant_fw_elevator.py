"""The forward-flight elevator: FC2's FW pitch command acts on the plant only in forward flight, with an
authority proportional to dynamic pressure, and FC2's altitude hold (sim.px4.fc2.fw_pitch_law) closed on it
keeps a wing-borne vehicle at its altitude with the quads off."""

from __future__ import annotations

import math

import pytest

from sim.interfaces import PlantInputs, PlantTruth
from sim.plant import Plant
from sim.plant_config import PlantConfig
from sim.px4.fc2 import fw_pitch_law
from spero_onboard.core.params import PAPER

pytestmark = pytest.mark.unit

DT = 0.002
TRIM_M_S = 20.0  # FC2's VT_ARSP_TRANS (px4/fc2.params)
Z0 = -50.0


def pitch_of(t: PlantTruth) -> float:
    w, x, y, z = t.q_frd_to_ned_wxyz
    return math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))


def forward_flight(speed_m_s: float = TRIM_M_S, *, latched: bool = True) -> Plant:
    """Wing same and latched, rotor stopped at the lock angle, rail aft, quads off: the fixed-wing model."""
    plant = Plant()
    plant.reset_pose(
        (0.0, 0.0, Z0),
        vel_ned_m_s=(speed_m_s, 0.0, 0.0),
        wing_flip_deg=190.0 if latched else 0.0,
        wing_latched=latched,
        cop_rail_m=PAPER.rail_stroke_m,
    )
    return plant


def ff_inputs(cb_throttle: float, elevator: float) -> PlantInputs:
    return PlantInputs(
        cb_throttle_left=cb_throttle,
        cb_throttle_right=cb_throttle,
        cb_tilt_left=0.0,  # forward
        cb_tilt_right=0.0,
        cop_rail=1.0,  # aft
        wing_flip_target_deg=190.0,
        fw_elevator=elevator,
    )


def pitch_accel(plant: Plant, u: PlantInputs) -> float:
    """Over the first, short step from rest (pitch rate 0), so rate damping hardly enters."""
    h = 1e-4
    plant.step(u, h)
    return plant.truth().rates_frd_rad_s[1] / h


def test_elevator_moment_grows_with_dynamic_pressure_nose_up_positive() -> None:
    k = PlantConfig().elevator_moment_n_m_per_pa
    for v in (10.0, 20.0):
        base = pitch_accel(forward_flight(v), ff_inputs(-1.0, 0.0))
        up = pitch_accel(forward_flight(v), ff_inputs(-1.0, 1.0))
        expected = k * 0.5 * PAPER.air_density_kg_m3 * v * v / PAPER.i_yy_kg_m2
        assert up - base == pytest.approx(expected, rel=0.02)  # + = nose up (FRD pitch)


def test_elevator_does_nothing_outside_forward_flight() -> None:
    """Wing not latched (or rotor spinning): no fixed-wing model, so no elevator."""
    base = pitch_accel(forward_flight(latched=False), ff_inputs(-1.0, 0.0))
    up = pitch_accel(forward_flight(latched=False), ff_inputs(-1.0, 1.0))
    assert up == pytest.approx(base, abs=1e-9)


def fly_fw(seconds: float, *, elevator_on: bool) -> tuple[float, float, float]:
    """FW with the quads off at trim speed: FC2's altitude hold on the elevator, a speed hold on the
    counterbalances (the daemon's slider). Returns (max |altitude error| m, min speed, max speed)."""
    plant = forward_flight()
    integ = 0.0
    elevator = 0.0
    cb = 0.8
    worst, vmin, vmax = 0.0, math.inf, 0.0
    for k in range(round(seconds / DT)):
        t = plant.truth()
        if k % 5 == 0:  # FC2 and the daemon at 100 Hz
            _, elevator, integ = fw_pitch_law(
                0.01,
                z_ned_m=t.pos_ned_m[2],
                z_sp_ned_m=Z0,
                vz_ned_m_s=t.vel_ned_m_s[2],
                pitch_rad=pitch_of(t),
                pitch_rate_rad_s=t.rates_frd_rad_s[1],
                airspeed_m_s=t.airspeed_m_s,
                trim_airspeed_m_s=TRIM_M_S,
                integ_rad=integ,
            )
            cb = max(-1.0, min(1.0, 0.8 + 0.5 * (TRIM_M_S + 0.5 - t.airspeed_m_s)))
        assert t.extras["ff_active"] == 1.0
        plant.step(ff_inputs(cb, elevator if elevator_on else 0.0), DT)
        worst = max(worst, abs(t.pos_ned_m[2] - Z0))
        vmin, vmax = min(vmin, t.airspeed_m_s), max(vmax, t.airspeed_m_s)
    return worst, vmin, vmax


def test_fw_altitude_hold_on_the_elevator_keeps_altitude_for_10_s_at_trim_speed() -> None:
    worst, vmin, vmax = fly_fw(10.0, elevator_on=True)
    assert worst < 0.3, f"altitude error {worst:.3f} m"
    assert vmin > TRIM_M_S - 1.5  # it really flew at the wing's trim speed
    assert vmax < TRIM_M_S + 2.0


def test_without_the_elevator_the_same_flight_loses_its_altitude() -> None:
    worst, _, _ = fly_fw(10.0, elevator_on=False)
    assert worst > 0.3, f"altitude error {worst:.3f} m: the elevator would not be needed"
