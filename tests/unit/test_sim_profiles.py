"""The profiles: ideal is today's world (the plant's ideal code path, no disturbance), room draws its vehicle
from the seed, and each of the rig's disturbances does what it says in the plant."""

from __future__ import annotations

import dataclasses
import math

import pytest

from sim.interfaces import PlantInputs
from sim.plant import Plant
from sim.plant_config import PlantConfig
from sim.profiles import IDEAL, PROFILES, ROOM, profile_named

pytestmark = pytest.mark.unit
HOVER = PlantInputs(quad_throttle=(0.67, 0.67, 0.67, 0.67))


def test_ideal_is_the_default_plant_and_room_is_drawn_from_the_seed() -> None:
    assert IDEAL.realise(3).plant == PlantConfig()
    assert not IDEAL.realise(3).plant.disturbed
    a, b, c = ROOM.realise(1), ROOM.realise(1), ROOM.realise(2)
    assert a == b
    assert a.plant != c.plant
    assert a.plant.disturbed
    assert a.marker_lever_arm_frd_m == tuple(-x + 0.0 for x in a.plant.cg_offset_frd_m)
    assert set(PROFILES) == {"room", "ideal"}
    with pytest.raises(ValueError, match="known: room, ideal"):
        profile_named("windy")


def _hover(cfg: PlantConfig, seconds: float, seed: int = 0) -> Plant:
    p = Plant(cfg=cfg, seed=seed)
    p.reset_pose((0.0, 0.0, -3.0), q_frd_to_ned_wxyz=(1.0, 0.0, 0.0, 0.0))
    for _ in range(round(seconds / 0.002)):
        p.step(HOVER, 0.002)
    return p


def test_turbulence_with_rotor_drag_pushes_the_vehicle() -> None:
    still = _hover(PlantConfig(), 3.0)
    calm = dataclasses.replace(PlantConfig(), rotor_drag_s_per_m=0.04)
    windy = dataclasses.replace(calm, turbulence_sigma_ned_m_s=(0.3, 0.3, 0.0))
    assert _hover(calm, 3.0).truth().vel_ned_m_s[0] == pytest.approx(still.truth().vel_ned_m_s[0], abs=1e-9)
    v = _hover(windy, 3.0, seed=5).truth().vel_ned_m_s
    assert math.hypot(v[0], v[1]) > 0.01


def test_cg_offset_pitches_and_rolls_the_body_under_thrust() -> None:
    w = _hover(dataclasses.replace(PlantConfig(), cg_offset_frd_m=(0.01, 0.0, 0.0)), 0.2).truth().rates_frd_rad_s
    assert w[1] < -0.05  # CG forward of the thrust centre: nose down (negative pitch rate)
    w = _hover(dataclasses.replace(PlantConfig(), cg_offset_frd_m=(0.0, 0.01, 0.0)), 0.2).truth().rates_frd_rad_s
    assert w[0] > 0.05  # CG right of it: roll right


def test_thrust_mismatch_and_battery_sag_change_the_thrust() -> None:
    base = _hover(PlantConfig(), 1.0).truth().quad_thrust_n
    mism = dataclasses.replace(PlantConfig(), quad_thrust_scale=(1.03, 1.0, 1.0, 0.97))
    t = _hover(mism, 1.0).truth().quad_thrust_n
    assert t[0] == pytest.approx(base[0] * 1.03, rel=1e-6)
    assert t[3] == pytest.approx(base[3] * 0.97, rel=1e-6)
    sag = dataclasses.replace(PlantConfig(), battery_sag_per_s=0.001)
    early, late = _hover(sag, 1.0), _hover(sag, 20.0)
    assert late.supply_fraction < early.supply_fraction < 1.0
    assert late.truth().quad_thrust_n[0] < early.truth().quad_thrust_n[0]


def test_rotor_imbalance_shakes_the_body_once_per_revolution() -> None:
    cfg = dataclasses.replace(PlantConfig(), rotor_imbalance_kg_m=3.4e-4)
    p = Plant(cfg=cfg)
    p.reset_pose((0.0, 0.0, -3.0), rotor_speed_rad_s=80.0)
    ay = []
    for _ in range(400):
        p.step(PlantInputs(quad_throttle=(0.62,) * 4, rotor_esc=0.06), 0.002)
        ay.append(p.truth().vel_ned_m_s[1])
    swing = max(ay) - min(ay)
    assert swing > 1e-4  # the in-plane force turning at 80 rad/s moves the CG sideways back and forth
