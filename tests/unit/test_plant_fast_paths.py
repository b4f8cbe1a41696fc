"""The plant's fast paths against the plant as first written (tests/unit/plant_reference.py, sim/plant.py
before them): the same state to the bit after every step, the same truth, the same diagnostics, for random
states, inputs (finite and not) and faults switched on and off mid-run, in the air and on the table."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.interfaces import PlantInputs, PlantTruth
from sim.plant import Plant
from tests.unit import plant_reference

pytestmark = pytest.mark.unit

DT = 0.002
FAULTS = ["gust", "rotor-fails-to-stop", "cb-esc-dead", "latch-fails", "cb-tilt-stuck", "cop-rail-stall"]
FAULTS += ["flip-not-done"]  # not "yaw-load": the reference predates it (tests/unit/test_plant.py tests it)


def bits(x: float) -> str:
    return x.hex()


def assert_same(a: Plant, b: plant_reference.Plant) -> None:
    assert [bits(x) for x in a._s] == [bits(x) for x in b._s]
    assert bits(a._rotor_accel) == bits(b._rotor_accel)
    assert bits(a.t_s) == bits(b.t_s)
    assert (a._cb_tilt_l, a._cb_tilt_r, a._rail, a._flip, a._latched, a._quad, a._turb) == (
        b._cb_tilt_l, b._cb_tilt_r, b._rail, b._flip, b._latched, b._quad, b._turb,
    )  # fmt: skip
    assert (a.bad_inputs, a.last_bad_input) == (b.bad_inputs, b.last_bad_input)
    ta, tb = a.truth(), b.truth()
    assert repr(ta) == repr(tb)  # every field and diagnostic (repr: NaN compares equal)


unit = st.floats(-1.0, 1.0, allow_nan=False)
inputs = st.builds(
    PlantInputs,
    rotor_esc=unit,
    cb_throttle_left=unit,
    cb_throttle_right=unit,
    cb_tilt_left=unit,
    cb_tilt_right=unit,
    cop_rail=unit,
    wing_flip_target_deg=st.sampled_from([0.0, 190.0]),
    quad_throttle=st.tuples(*(st.floats(0.0, 1.0),) * 4),
    fw_elevator=unit,
)


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_fast_plant_steps_to_the_reference_bits(data: st.DataObject) -> None:
    """Random inputs, states and faults; a fault toggles at step 10, the inputs change at 20 (a NaN field
    at 25-27: held and counted each step), one object reused over several steps as the runner does."""
    u = data.draw(inputs)
    u2 = data.draw(inputs)
    pos = data.draw(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-5.0, -0.2)))
    vel = data.draw(st.tuples(*(st.floats(-15, 15),) * 3))
    rotor = data.draw(st.floats(-90.0, 90.0))
    yaw = data.draw(st.floats(-3.0, 3.0))
    latched = data.draw(st.booleans())
    faults = data.draw(st.sets(st.sampled_from(FAULTS)))
    toggle = data.draw(st.sampled_from(FAULTS))
    wind = data.draw(st.tuples(*(st.floats(-5, 5),) * 3))
    fast, ref = Plant(seed=3), plant_reference.Plant(seed=3)
    for p in (fast, ref):
        p.reset_pose(
            pos, vel_ned_m_s=vel, yaw_rad=yaw, rotor_speed_rad_s=rotor, wing_flip_deg=190.0 if latched else 0.0,
            wing_latched=latched,
        )  # fmt: skip
        p.set_wind(wind)
        for f in sorted(faults):
            p.set_fault(f, True)
    bad = PlantInputs(rotor_esc=math.nan, quad_throttle=(0.5, math.nan, 0.5, 0.5))
    for i in range(30):
        if i == 10:
            for p in (fast, ref):
                p.set_fault(toggle, toggle not in p.faults())
        v = bad if 25 <= i < 28 else u if i < 20 else u2
        fast.step(v, DT)
        ref.step(v, DT)
        if i % 7 == 0:
            assert_same(fast, ref)
    assert_same(fast, ref)


def test_fast_plant_matches_the_reference_through_table_contact_and_take_off() -> None:
    """Resting on the table (contact, friction, tilt spring), then lifting off on the quads."""
    fast, ref = Plant(seed=1), plant_reference.Plant(seed=1)
    rest = PlantInputs(rotor_esc=0.3, quad_throttle=(0.1, 0.12, 0.09, 0.11), cb_tilt_left=0.5)
    lift = PlantInputs(rotor_esc=0.3, quad_throttle=(0.9, 0.9, 0.88, 0.9), cb_tilt_left=-0.5)
    for i in range(1500):
        u = rest if i < 500 else lift
        fast.step(u, DT)
        ref.step(u, DT)
        if i == 499:
            assert fast.truth().extras["contact_normal_n"] > 0.0
    assert_same(fast, ref)
    assert not fast.truth().landed


def test_the_tilt_trig_cache_is_current() -> None:
    fast = Plant(seed=1)
    fast.step(PlantInputs(cb_tilt_left=0.7, cb_tilt_right=-0.3), DT)
    tl, tr = math.radians(fast._cb_tilt_l), math.radians(fast._cb_tilt_r)
    assert fast._tilt_trig == (math.sin(tl), math.cos(tl), math.sin(tr), math.cos(tr))


@pytest.mark.parametrize("x", [0.0, 0.99, 1.01])
@pytest.mark.parametrize("depth", [-0.05, 0.01, 0.15, 0.25, 0.35])
def test_fast_plant_matches_the_reference_around_the_table_top(x: float, depth: float) -> None:
    """Gear at, just in and well below the table top's plane, inside and outside its radius: the support
    surface the contact model picks (table or floor) is the reference's."""
    fast, ref = Plant(seed=1), plant_reference.Plant(seed=1)
    z = -fast.cfg.table_height_m - fast.cfg.cg_height_m + depth
    for p in (fast, ref):
        p.reset_pose((x, 0.0, z), vel_ned_m_s=(0.2, -0.1, 0.3))
    u = PlantInputs(quad_throttle=(0.3, 0.3, 0.3, 0.3))
    for _ in range(5):
        fast.step(u, DT)
        ref.step(u, DT)
    assert_same(fast, ref)


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_the_light_truth_is_the_full_truth_without_the_other_diagnostics(data: st.DataObject) -> None:
    """``truth(diagnostics=False)`` (what the runner reads every tick) against ``truth()``: every field the same,
    its extras the full diagnostics' values for its keys, in the air, on the table and on the floor, in the room
    (disturbed) and the ideal world, read before and after a full truth at the same state."""
    from sim.plant import LIGHT_DIAG_NAMES
    from sim.profiles import ROOM

    u = data.draw(inputs)
    x = data.draw(st.sampled_from([0.0, 0.5, 2.0]))  # over the table, at its edge region, over the floor
    depth = data.draw(st.floats(-0.3, 0.05))  # gear above (<0) or into (>0) the surface below
    vz = data.draw(st.floats(-2.0, 2.0))
    room = data.draw(st.booleans())
    cfg = ROOM.realise(1).plant if room else None
    plant, twin = Plant(cfg=cfg, seed=2), Plant(cfg=cfg, seed=2)
    surface = -plant.cfg.table_height_m if x < 1.0 else 0.0
    for p in (plant, twin):
        p.reset_pose((x, 0.0, surface - p.cfg.cg_height_m + depth), vel_ned_m_s=(0.1, -0.2, vz))
    for _ in range(data.draw(st.integers(0, 12))):
        for p in (plant, twin):
            p.advance(u, 0.01)
    light, full = plant.truth(diagnostics=False), twin.truth()
    assert set(light.extras) == set(LIGHT_DIAG_NAMES)
    assert {k: bits(v) for k, v in light.extras.items()} == {k: bits(full.extras[k]) for k in LIGHT_DIAG_NAMES}
    names = [n for n in PlantTruth.__slots__ if n != "extras"]
    assert repr([getattr(light, n) for n in names]) == repr([getattr(full, n) for n in names])
    assert repr(plant.truth(diagnostics=False)) == repr(light)  # again at the same state: unchanged
    assert repr(plant.truth()) == repr(full)  # the full truth after a light one: the same as without it
    assert repr(plant.truth(diagnostics=False)) == repr(light)  # and a light one after a full one
