"""Routh–Hurwitz and sampled stability of the yaw/altitude loops (SPEC section 5, issue 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from spero_onboard.control.gains import (
    DEFAULT_YAW_CASCADED,
    DEFAULT_YAW_SINGLE,
    PAPER_YAW_CASCADED,
    PAPER_YAW_SINGLE,
    PRESETS,
    CascadedGains,
    PidGains,
)
from spero_onboard.control.stability import (
    DEFAULT_TARGET,
    UNIT_CIRCLE,
    StabilityTarget,
    cascaded_polynomial,
    check_cascaded,
    check_single,
    discrete_loop,
    expm,
    mode_decay_and_damping,
    routh_cascaded,
    routh_first_column,
    routh_single,
    sampled_cascaded,
    sampled_single,
    single_polynomial,
)
from spero_onboard.core.params import VehicleParams
from spero_onboard.errors import StabilityError

pytestmark = pytest.mark.unit

P = VehicleParams()
I_BODY = P.i_body_z_kg_m2
MASS = P.mass_kg
LAG = P.motor_time_constant_s


def test_paper_yaw_gains_pass_routh_hurwitz_for_both_architectures() -> None:
    single = routh_single(PAPER_YAW_SINGLE, I_BODY)
    cascaded = routh_cascaded(PAPER_YAW_CASCADED, I_BODY)
    assert single.stable
    assert cascaded.stable
    assert single.max_root_magnitude < 0.0  # largest real part of s
    assert cascaded.max_root_magnitude < 0.0
    named = {c.name: c for c in single.conditions}
    assert named["kp·kd > eta·ki"].lhs == pytest.approx(0.004 * 0.561)
    assert named["kp·kd > eta·ki"].rhs == pytest.approx(I_BODY * 0.010)


def test_single_loop_breaking_kp_kd_gt_eta_ki_is_named() -> None:
    # The paper's single-loop yaw set on the altitude plant (eta = m): 0.0022 < 0.027 (SPEC section 5).
    verdict = routh_single(PAPER_YAW_SINGLE, MASS)
    assert not verdict.stable
    (failed,) = verdict.failures()
    assert failed.name == "kp·kd > eta·ki"
    assert failed.lhs == pytest.approx(0.002244)
    assert failed.rhs == pytest.approx(MASS * 0.010)
    assert verdict.max_root_magnitude > 0.0
    with pytest.raises(StabilityError, match=r"kp·kd > eta·ki: 0\.002244 > 0\.02727"):
        check_single(PAPER_YAW_SINGLE, MASS, 100.0, 1, LAG)


def test_cascaded_polynomial_is_spec_quartic() -> None:
    kp1, ki1, kp2, ki2, kd2 = 2.0, 3.0, 5.0, 7.0, 11.0
    eta = 0.5
    got = cascaded_polynomial(CascadedGains.from_flat(kp1, ki1, kp2, ki2, kd2), eta)
    assert got == pytest.approx(
        [eta + kd2, kp2 + kp1 * kd2, ki2 + kp1 * kp2 + ki1 * kd2, kp1 * ki2 + ki1 * kp2, ki1 * ki2]
    )


def test_cascaded_polynomial_matches_block_diagram() -> None:
    # Closed loop from the transfer functions: D2(s) s^2 + (kp1 s + ki1) N2(s), with inner loop N2/D2.
    g = CascadedGains.from_flat(1.3, 0.7, 2.1, 0.4, 0.05)
    eta = 0.2
    n2 = np.array([g.inner.kd, g.inner.kp, g.inner.ki])
    d2 = np.array([eta + g.inner.kd, g.inner.kp, g.inner.ki])
    expected = np.polyadd(np.polymul(d2, [1.0, 0.0, 0.0]), np.polymul([g.outer.kp, g.outer.ki], n2))
    assert cascaded_polynomial(g, eta) == pytest.approx(list(expected))


def test_cascaded_routh_names_the_papers_inequality_when_it_fails() -> None:
    # A weak inner loop under an outer PI with a fast integrator breaks c1 > 0 and nothing else.
    g = CascadedGains.from_flat(0.1, 0.1, 0.01, 0.01, 0.0)
    verdict = routh_cascaded(g, I_BODY)
    assert not verdict.stable
    (failed,) = verdict.failures()
    assert "the paper's inequality" in failed.name
    assert failed.lhs == pytest.approx(2.2e-7, rel=0.01)
    assert failed.rhs == pytest.approx(2.38e-7, rel=0.01)
    assert verdict.max_root_magnitude > 0.0
    with pytest.raises(StabilityError, match="Routh c1 > 0"):
        check_cascaded(g, I_BODY, 100.0, 1, LAG)


def test_paper_cascaded_set_unstable_sampled_at_100_hz_with_inner_pole_near_minus_2_9() -> None:
    verdict = sampled_cascaded(PAPER_YAW_CASCADED, I_BODY, 100.0, 0, 0.0)
    assert not verdict.stable
    predicted = 1.0 - 13.6 * 0.01 / I_BODY  # -2.94
    nearest = min(verdict.roots, key=lambda z: abs(z - predicted))
    assert abs(nearest.imag) < 1e-9
    assert nearest.real == pytest.approx(predicted, abs=0.2)
    # With the daemon's delay and lag it is still unstable, and the check says which roots.
    with pytest.raises(StabilityError, match=r"sampled at 100 Hz, delay 1 tick\(s\), lag 0.04 s: slowest mode"):
        check_cascaded(PAPER_YAW_CASCADED, I_BODY, 100.0, 1, LAG)


def test_paper_cascaded_inner_pole_moves_inside_at_high_rate() -> None:
    # SPEC: unstable below about 500 Hz; the fast pole 1 - kp2 T / I_body is inside the circle above ~200 Hz.
    slow = sampled_cascaded(PAPER_YAW_CASCADED, I_BODY, 150.0, 0, 0.0, target=UNIT_CIRCLE)
    fast = sampled_cascaded(PAPER_YAW_CASCADED, I_BODY, 2000.0, 0, 0.0, target=UNIT_CIRCLE)
    assert min(z.real for z in slow.roots) < -1.0
    assert min(z.real for z in fast.roots) > -1.0


def test_defaults_pass_both_checks_at_the_daemon_loop() -> None:
    cont, samp = check_cascaded(DEFAULT_YAW_CASCADED, I_BODY, 100.0, 1, LAG)
    assert cont.stable
    assert samp.stable
    assert samp.max_root_magnitude < DEFAULT_TARGET.radius(100.0)
    check_single(DEFAULT_YAW_SINGLE, I_BODY, 100.0, 1, LAG)
    assert set(PRESETS) == {"paper", "default"}


def test_margin_decides_marginal_loops() -> None:
    v = sampled_cascaded(DEFAULT_YAW_CASCADED, I_BODY, 100.0, 1, LAG, target=UNIT_CIRCLE)
    assert v.stable
    strict = sampled_cascaded(
        DEFAULT_YAW_CASCADED, I_BODY, 100.0, 1, LAG, target=StabilityTarget(v.decay_per_s + 1e-6, 0.0)
    )
    assert not strict.stable
    assert strict.offending_roots()
    damped = sampled_cascaded(
        DEFAULT_YAW_CASCADED, I_BODY, 100.0, 1, LAG, target=StabilityTarget(0.0, v.damping + 1e-6)
    )
    assert not damped.stable


# --- the margin in continuous-time terms: the same at every loop rate (issue 15) --------------------------


def test_the_decay_target_maps_to_a_circle_that_widens_with_the_rate() -> None:
    t = StabilityTarget(2.0, 0.1)
    assert t.radius(100.0) == pytest.approx(math.exp(-0.02))  # 0.9802: the old 0.02 margin at 100 Hz
    assert t.radius(200.0) == pytest.approx(math.exp(-0.01))
    assert t.settling_s() == pytest.approx(math.log(50.0) / 2.0)
    decay, damping = mode_decay_and_damping(complex(0.98, 0.0), 100.0)
    assert decay == pytest.approx(-100.0 * math.log(0.98))
    assert damping == pytest.approx(1.0)
    decay, damping = mode_decay_and_damping(complex(-0.5, 0.0), 100.0)  # rings at Nyquist
    assert damping == pytest.approx(math.log(2.0) / math.hypot(math.log(2.0), math.pi))


@pytest.mark.parametrize("rate_hz", [60.0, 100.0, 150.0, 200.0, 250.0, 400.0, 500.0, 1000.0, 2000.0])
def test_a_faster_loop_is_never_refused_for_the_same_continuous_behaviour(rate_hz: float) -> None:
    # the shipped defaults at the daemon's delay and lag: the old fixed |z| < 0.98 refused 200 Hz (|z| 0.987)
    cont, samp = check_cascaded(DEFAULT_YAW_CASCADED, I_BODY, rate_hz, 1, LAG)
    assert cont.stable
    assert samp.stable
    assert samp.decay_per_s >= DEFAULT_TARGET.min_decay_per_s


def test_the_continuous_time_margin_converges_with_the_rate() -> None:
    # the slowest mode's decay is a property of the motion: within 1 % from 200 Hz to 2 kHz
    decays = [sampled_cascaded(DEFAULT_YAW_CASCADED, I_BODY, f, 1, LAG).decay_per_s for f in (200.0, 500.0, 2000.0)]
    assert max(decays) - min(decays) < 0.01 * min(decays)
    # while |z| of the same mode moves towards 1 as the rate goes up
    radii = [sampled_cascaded(DEFAULT_YAW_CASCADED, I_BODY, f, 1, LAG).max_root_magnitude for f in (200.0, 2000.0)]
    assert radii[1] > radii[0] > 0.98


@pytest.mark.parametrize("rate_hz", [100.0, 200.0, 1000.0])
def test_a_slow_or_ringing_loop_fails_at_every_rate(rate_hz: float) -> None:
    # integral action far too slow: a mode decaying at ~0.04 /s (settling in ~100 s) fails whatever the rate
    slow = CascadedGains.from_flat(4.173, 0.04, 0.729, 1.447, 0.002397)
    with pytest.raises(StabilityError, match=r"slowest mode decays at 0\.0"):
        check_cascaded(slow, I_BODY, rate_hz, 1, LAG)
    # a PD that rings (s = -3.2 ± 40j, damping 0.08): decays fast enough, fails the damping target, |z| < 1
    ringing = sampled_single(PidGains(55.2, 0.0, 0.2208), I_BODY, rate_hz * 5.0, 0, 0.0)
    assert ringing.max_root_magnitude < 1.0
    assert ringing.decay_per_s > DEFAULT_TARGET.min_decay_per_s
    assert ringing.damping < DEFAULT_TARGET.min_damping
    assert not ringing.stable
    assert "damping" in ringing.describe()


def test_the_daemon_starts_at_200_hz_with_the_defaults() -> None:
    from spero_onboard.allocation.config import ActuatorConfig
    from spero_onboard.control.config import ControlConfig
    from spero_onboard.modes.config import ModesConfig
    from spero_onboard.modes.core import FlightModeCore

    for hz in (100.0, 200.0, 500.0):
        FlightModeCore(ModesConfig(), ControlConfig(loop_hz=hz), ActuatorConfig(), P)  # raised at 200 Hz before


def test_sampled_loop_converges_to_continuous_at_high_rate() -> None:
    # The discrete closed loop (no delay, no lag) tends to the continuous one: z = exp(sT).
    g = PidGains(2.0, 4.0, 0.3)
    rate = 20000.0
    v = sampled_single(g, I_BODY, rate, 0, 0.0, target=UNIT_CIRCLE)
    s_roots = np.roots(single_polynomial(g, I_BODY))
    z_roots = [complex(z) for z in v.roots if abs(z) > 1e-6]  # drop the derivative's state at z ~ 0
    for s in s_roots:
        assert min(abs(np.log(z) * rate - s) for z in z_roots) < 0.02 * abs(s) + 1e-3


def test_delay_and_lag_add_states_and_destabilise() -> None:
    g = PidGains(20.0, 10.0, 2.0)  # fast: fine without delay at 100 Hz, not with a tick and the lag
    ideal = sampled_single(g, I_BODY, 100.0, 0, 0.0, target=UNIT_CIRCLE)
    real = sampled_single(g, I_BODY, 100.0, 1, LAG, target=UNIT_CIRCLE)
    assert len(real.roots) == len(ideal.roots) + 2
    assert real.max_root_magnitude > ideal.max_root_magnitude


def test_zero_integral_gain_drops_the_integrator() -> None:
    g = CascadedGains.from_flat(2.0, 0.0, 0.3, 0.6, 0.0)
    assert len(cascaded_polynomial(g, I_BODY)) == 4
    v = sampled_cascaded(g, I_BODY, 100.0, 1, LAG, target=UNIT_CIRCLE)
    assert all(abs(z - 1.0) > 1e-6 for z in v.roots)
    assert "outer.I" not in discrete_loop(g, I_BODY, 100.0, 1, LAG).state_names


def test_expm_matches_series_definition() -> None:
    m = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 29.0], [0.0, 0.0, -25.0]]) * 0.01
    approx = np.eye(3)
    term = np.eye(3)
    for k in range(1, 40):
        term = term @ m / k
        approx = approx + term
    assert np.allclose(expm(m), approx, atol=1e-13)
    assert np.allclose(expm(m * 100.0), np.linalg.matrix_power(expm(m), 100), rtol=1e-9)


def test_invalid_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="gains must be finite"):
        PidGains(-1.0, 0.0)
    with pytest.raises(ValueError, match="kd must be 0"):
        CascadedGains(PidGains(1.0, 1.0, 1.0), PidGains(1.0, 1.0))
    with pytest.raises(ValueError, match="eta"):
        sampled_single(DEFAULT_YAW_SINGLE, 0.0, 100.0, 1, LAG)
    with pytest.raises(ValueError, match="rate_hz"):
        sampled_single(DEFAULT_YAW_SINGLE, I_BODY, 0.0, 1, LAG)


# --- property: Routh–Hurwitz agrees with the roots --------------------------------------------------

gain = st.floats(min_value=1e-3, max_value=100.0, allow_nan=False, allow_infinity=False)
etas = st.sampled_from([I_BODY, MASS, 1.0])

# Near the stability boundary a root's real part is ~0 and float rounding could put it either side:
# cases whose largest real part is within REL_TOL of the largest root magnitude are skipped.
REL_TOL = 1e-6


def _clear_of_boundary(coeffs: list[float]) -> bool:
    roots = np.roots(coeffs)
    return bool(abs(max(roots.real)) > REL_TOL * max(1.0, *abs(roots)))


@settings(max_examples=300, deadline=None)
@given(kp=gain, ki=gain, kd=gain, eta=etas)
def test_single_routh_agrees_with_numpy_roots(kp: float, ki: float, kd: float, eta: float) -> None:
    g = PidGains(kp, ki, kd)
    coeffs = single_polynomial(g, eta)
    assume(_clear_of_boundary(coeffs))
    by_roots = bool(max(np.roots(coeffs).real) < 0.0)
    assert routh_single(g, eta).stable == by_roots


@settings(max_examples=300, deadline=None)
@given(flat=st.tuples(gain, gain, gain, gain, gain), eta=etas)
def test_cascaded_routh_agrees_with_numpy_roots(flat: tuple[float, float, float, float, float], eta: float) -> None:
    g = CascadedGains.from_flat(*flat)
    coeffs = cascaded_polynomial(g, eta)
    assume(_clear_of_boundary(coeffs))
    by_roots = bool(max(np.roots(coeffs).real) < 0.0)
    verdict = routh_cascaded(g, eta)
    assert verdict.stable == by_roots
    # and the generic Routh array says the same
    col = routh_first_column(coeffs)
    assert all(math.isfinite(c) and c > 0 for c in col) == by_roots
