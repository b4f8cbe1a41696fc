"""The plant's fast RK4 step against the textbook form it replaced: bit-for-bit the same state.

The reference below is the step as first written (each stage state built as a tuple, the result combined
component by component, then the quaternion renormalised and the rotor angle wrapped), driven by the
plant's own derivative at plain states; the fast step forms the stage states inside ``_deriv`` and
combines them in ``_rk4_combine``. Any change in operation order shows up as a bit difference."""

from __future__ import annotations

import copy
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.interfaces import PlantInputs
from sim.plant import Plant

pytestmark = pytest.mark.unit

DT = 0.002


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _slew(current: float, target: float, max_step: float) -> float:
    d = target - current
    if d > max_step:
        return current + max_step
    if d < -max_step:
        return current - max_step
    return target


def reference_actuators(self: Plant, u: PlantInputs, dt: float) -> None:
    """Plant._advance_actuators as it was before the per-inputs target cache."""
    p, cfg, faults = self.params, self.cfg, self._faults
    a = math.exp(-dt / p.motor_time_constant_s)
    b = 1.0 - a
    tau_cmd = _clip(u.rotor_esc, -1.0, 1.0) * p.rotor_torque_limit_n_m
    self._tau_motor = a * self._tau_motor + b * tau_cmd
    cbmax = p.cb_max_thrust_n
    tl = (_clip(u.cb_throttle_left, -1.0, 1.0) + 1.0) * 0.5 * cbmax
    tr = 0.0 if "cb-esc-dead" in faults else (_clip(u.cb_throttle_right, -1.0, 1.0) + 1.0) * 0.5 * cbmax
    self._cb_thrust_l = a * self._cb_thrust_l + b * tl
    self._cb_thrust_r = a * self._cb_thrust_r + b * tr
    qmax = p.quad_max_thrust_n
    qt = u.quad_throttle
    q = self._quad
    for i in range(4):
        q[i] = a * q[i] + b * _clip(qt[i], 0.0, 1.0) * qmax
    if "cb-tilt-stuck" not in faults:
        step_deg = p.cb_tilt_slew_deg_s * dt
        self._cb_tilt_l = _slew(self._cb_tilt_l, _clip(u.cb_tilt_left, -1.0, 1.0) * 90.0, step_deg)
        self._cb_tilt_r = _slew(self._cb_tilt_r, _clip(u.cb_tilt_right, -1.0, 1.0) * 90.0, step_deg)
    if "cop-rail-stall" not in faults:
        target = (_clip(u.cop_rail, -1.0, 1.0) + 1.0) * 0.5 * p.rail_stroke_m
        self._rail = _slew(self._rail, target, p.cop_rail_slew_m_s * dt)
    if "flip-not-done" not in faults:
        hi = cfg.latch_fails_stop_deg if "latch-fails" in faults else cfg.flip_max_deg
        target = _clip(u.wing_flip_target_deg, cfg.flip_min_deg, hi)
        self._flip = _slew(self._flip, target, p.wing_flip_slew_deg_s * dt)
    if self._latched:
        if self._flip < cfg.latch_release_deg:
            self._latched = False
    elif "latch-fails" not in faults and abs(self._flip - cfg.latch_engage_deg) <= cfg.latch_engage_tol_deg:
        self._latched = True
    if "gust" in faults and cfg.gust_turbulence_m_s > 0.0:
        ta = math.exp(-dt / cfg.gust_turbulence_time_constant_s)
        sig = cfg.gust_turbulence_m_s * math.sqrt(1.0 - ta * ta)
        g = self._rng.gauss
        tb = self._turb
        for i in range(3):
            tb[i] = ta * tb[i] + sig * g(0.0, 1.0)


def reference_step(plant: Plant, u: PlantInputs, dt_s: float) -> None:
    """Plant.step as it was before the fast path (inputs assumed finite)."""
    plant._last_good = u
    reference_actuators(plant, u, dt_s)
    plant._update_step_constants(u)
    s0 = plant._s
    h = dt_s
    hh = 0.5 * h
    d = plant._deriv
    k1 = d(s0)
    k2 = d(tuple([a + hh * b for a, b in zip(s0, k1, strict=True)]))  # type: ignore[arg-type]
    k3 = d(tuple([a + hh * b for a, b in zip(s0, k2, strict=True)]))  # type: ignore[arg-type]
    k4 = d(tuple([a + h * b for a, b in zip(s0, k3, strict=True)]))  # type: ignore[arg-type]
    h6 = h / 6.0
    s = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s0, k1, k2, k3, k4, strict=True)]
    n = 1.0 / math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
    s[6] *= n
    s[7] *= n
    s[8] *= n
    s[9] *= n
    s[13] = (s[13] + math.pi) % (2.0 * math.pi) - math.pi
    plant._rotor_accel = (s[14] - s0[14]) / h
    plant._s = tuple(s)  # type: ignore[assignment]
    plant._t += h
    plant._dirty = True


def bits(x: float) -> str:
    return x.hex()


def assert_same(a: Plant, b: Plant) -> None:
    tl, tr = math.radians(a._cb_tilt_l), math.radians(a._cb_tilt_r)
    assert a._tilt_trig == (math.sin(tl), math.cos(tl), math.sin(tr), math.cos(tr))  # the cache is current
    assert [bits(x) for x in a._s] == [bits(x) for x in b._s]
    assert bits(a._rotor_accel) == bits(b._rotor_accel)
    assert bits(a.t_s) == bits(b.t_s)
    assert (a._cb_tilt_l, a._cb_tilt_r, a._rail, a._flip, a._latched, a._quad, a._turb) == (
        b._cb_tilt_l, b._cb_tilt_r, b._rail, b._flip, b._latched, b._quad, b._turb,
    )  # fmt: skip
    assert a.truth() == b.truth()


FAULTS = [
    "gust",
    "rotor-fails-to-stop",
    "cb-esc-dead",
    "latch-fails",
    "cb-tilt-stuck",
    "cop-rail-stall",
    "flip-not-done",
]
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
def test_fast_step_is_bit_identical_to_the_reference(data: st.DataObject) -> None:
    """Random inputs, states and faults; after 10 steps a fault toggles, after 20 the inputs change."""
    u = data.draw(inputs)
    u2 = data.draw(inputs)
    pos = data.draw(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-5.0, -0.7)))
    vel = data.draw(st.tuples(*(st.floats(-15, 15),) * 3))
    rotor = data.draw(st.floats(-90.0, 90.0))
    yaw = data.draw(st.floats(-3.0, 3.0))
    latched = data.draw(st.booleans())
    faults = data.draw(st.sets(st.sampled_from(FAULTS)))
    toggle = data.draw(st.sampled_from(FAULTS))
    fast = Plant(seed=3)
    fast.reset_pose(
        pos, vel_ned_m_s=vel, yaw_rad=yaw, rotor_speed_rad_s=rotor, wing_flip_deg=190.0 if latched else 0.0,
        wing_latched=latched,
    )  # fmt: skip
    for f in sorted(faults):
        fast.set_fault(f, True)
    ref = copy.deepcopy(fast)
    for i in range(30):
        if i == 10:
            for p in (fast, ref):
                p.set_fault(toggle, toggle not in p.faults())
        v = u if i < 20 else u2
        fast.step(v, DT)
        reference_step(ref, v, DT)
    assert_same(fast, ref)


def test_fast_step_matches_the_reference_through_landing_contact() -> None:
    """Resting on the table, with the contact, friction and tilt-spring terms active."""
    fast = Plant(seed=1)
    ref = copy.deepcopy(fast)
    u = PlantInputs(rotor_esc=0.3, quad_throttle=(0.1, 0.12, 0.09, 0.11), cb_tilt_left=0.5)
    for _ in range(500):
        fast.step(u, DT)
        reference_step(ref, u, DT)
    assert fast.truth().extras["contact_normal_n"] > 0.0
    assert_same(fast, ref)
