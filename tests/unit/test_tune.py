"""The gain optimisation and the closed-loop simulation behind the paper's comparison (issue 9)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from spero_onboard.analysis.tune import (
    Problem,
    ProgressBar,
    case_ii_disturbance,
    continuous_loop,
    default_lambda,
    evaluate,
    penalised_cost,
    simulate,
    tune,
)
from spero_onboard.control.gains import DEFAULT_YAW_CASCADED, DEFAULT_YAW_SINGLE, PAPER_YAW_SINGLE, PidGains
from spero_onboard.control.stability import UNIT_CIRCLE, check_loop, single_polynomial
from spero_onboard.core.params import VehicleParams

pytestmark = pytest.mark.unit

P = VehicleParams()


def test_sampled_tune_lowers_the_cost_and_passes_the_sampled_check() -> None:
    problem = Problem(architecture="cascaded", model="sampled", horizon_s=0.5)
    result = tune(problem, maxiter=15, global_search=True, global_generations=4, polish_iterations=60)
    # all gains = 1 is unstable sampled: the optimiser must leave it and end inside the margin
    assert not result.initial.stable
    assert result.history[-1] < result.history[0]
    assert result.final.stable
    check_loop(result.gains, problem.eta, problem.rate_hz, problem.delay_ticks, problem.lag_s, target=problem.target)
    assert all(0.0 < g <= 100.0 for g in result.gains.as_flat())


def test_continuous_tune_from_unity_lowers_j() -> None:
    problem = Problem(architecture="single", model="continuous", horizon_s=0.5, lam=1e-3)
    result = tune(problem, maxiter=10, polish_iterations=40)
    assert result.initial.stable
    assert result.final.j < result.initial.j
    assert result.final.stable
    stream = io.StringIO()
    tune(problem, maxiter=2, polish_iterations=20, progress=stream)
    assert "%" in stream.getvalue()
    assert stream.getvalue().endswith("\n")


def test_penalty_pushes_unstable_gains_above_stable_ones() -> None:
    problem = Problem(architecture="single", model="sampled", target=UNIT_CIRCLE)
    stable = np.log10(np.array(DEFAULT_YAW_SINGLE.as_tuple()))
    unstable = np.log10(np.array([1.0, 1.0, 10.0]))  # kd/T far too large: |z| >> 1
    # inside the target the objective is J itself; outside it is penalised far above
    assert penalised_cost(problem, stable) == pytest.approx(evaluate(DEFAULT_YAW_SINGLE, problem).j)
    assert penalised_cost(problem, unstable) > 100.0 * penalised_cost(problem, stable)


def test_continuous_loop_poles_are_the_routh_polynomial_plus_the_filter() -> None:
    g = PidGains(2.0, 4.0, 0.3)
    big_n = 1e5
    cl = continuous_loop(g, P.i_body_z_kg_m2, big_n)
    poles = np.linalg.eigvals(cl.a)
    expected = np.roots(single_polynomial(g, P.i_body_z_kg_m2))
    slow = sorted((p for p in poles if abs(p) < 1e3), key=lambda z: z.real)
    for s in expected:
        assert min(abs(p - s) for p in slow) < 1e-2 * max(1.0, abs(s))
    assert min(p.real for p in poles) < -1e4  # the derivative filter's pole near -N


def test_step_response_settles_and_load_disturbance_is_rejected() -> None:
    problem = Problem(architecture="cascaded", model="sampled")
    step = simulate(DEFAULT_YAW_CASCADED, problem, horizon_s=5.0)
    assert step.output[-1] == pytest.approx(1.0, abs=0.02)
    load = simulate(DEFAULT_YAW_CASCADED, problem, reference=lambda _t: 0.0, disturbance=lambda _t: 0.05, horizon_s=8.0)
    peak = float(np.max(np.abs(load.output)))
    assert peak > 1e-3
    assert abs(load.output[-1]) < 0.05 * peak  # the integrators remove the steady error


def test_paper_single_loop_drifts_under_a_load_disturbance_continuous() -> None:
    # The paper's figure (d): the single loop's error keeps growing over the plotted time.
    problem = Problem(architecture="single", model="continuous")
    load = simulate(PAPER_YAW_SINGLE, problem, reference=lambda _t: 0.0, disturbance=lambda _t: 0.01, horizon_s=3.0)
    err = np.abs(load.output)
    assert err[-1] > err[len(err) // 3] > err[len(err) // 10]


def test_case_ii_disturbance_is_the_feedforward_residual() -> None:
    yaw = case_ii_disturbance(Problem(loop="yaw", case="II", model_error=0.1, rotor_alpha_rad_s2=40.0))
    assert yaw(0.0) == pytest.approx(-0.1 * P.i_rotor_z_kg_m2 * 40.0)
    assert yaw(2.0) == pytest.approx(-0.1 * P.d_yaw_n_m(80.0, 40.0))
    alt = case_ii_disturbance(Problem(loop="altitude", case="II", model_error=0.1, rotor_alpha_rad_s2=40.0))
    assert alt(2.0) == pytest.approx(0.1 * P.rotor_lift_n(80.0))
    case_i = evaluate(DEFAULT_YAW_CASCADED, Problem(case="I"))
    case_ii = evaluate(DEFAULT_YAW_CASCADED, Problem(case="II"))
    assert case_i.j != case_ii.j


def test_lambda_defaults_and_effort_weighting() -> None:
    assert Problem(loop="yaw").effort_weight == default_lambda("yaw", P)
    assert default_lambda("altitude", P) == pytest.approx(
        default_lambda("yaw", P) * (P.i_body_z_kg_m2 / P.mass_kg) ** 2
    )
    low = evaluate(DEFAULT_YAW_CASCADED, Problem(lam=0.0))
    high = evaluate(DEFAULT_YAW_CASCADED, Problem(lam=1.0))
    assert low.j == pytest.approx(low.iae)
    assert high.j == pytest.approx(high.iae + high.effort)


def test_progress_bar_is_plain_lines_when_not_a_terminal() -> None:
    stream = io.StringIO()  # a pipe or a log file: no terminal control codes, one line per 10 %
    bar = ProgressBar(20, stream)
    for k in range(1, 21):
        bar.update(k, f"iter {k}")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert lines[0] == "gains tune:   5% iter 1"
    assert lines[-1] == "gains tune: 100% iter 20"
    assert 10 <= len(lines) <= 12
    assert "\r" not in stream.getvalue()
    assert "\x1b" not in stream.getvalue()


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_is_a_live_bar_on_a_terminal() -> None:
    stream = FakeTerminal()
    bar = ProgressBar(4, stream)
    assert bar._rich is not None  # rich draws it
    bar.update(2, "half")
    bar.close()
    assert "gains tune" in stream.getvalue()
    assert "half" in stream.getvalue()


def test_step_metrics_of_a_known_first_order_response() -> None:
    from spero_onboard.analysis.compare import step_metrics
    from spero_onboard.analysis.tune import Response

    tau = 0.1
    t = np.arange(0, 3.0001, 1e-3)
    y = 1.0 - np.exp(-t / tau)
    resp = Response(t, np.ones_like(t), y, np.zeros_like(t), np.zeros_like(t))
    m = step_metrics(resp)
    assert m.rise_s == pytest.approx(tau * np.log(9.0), abs=2e-3)
    assert m.settling_s == pytest.approx(tau * np.log(50.0), abs=2e-3)
    assert m.overshoot_pct == 0.0
    assert m.iae_1s == pytest.approx(tau, rel=1e-2)


def test_comparison_figure_reproduces_the_papers_load_disturbance_finding(tmp_path: Path) -> None:
    from spero_onboard.analysis.figures import GainPair, comparison_figure
    from spero_onboard.control.gains import PAPER_YAW_CASCADED

    pair = GainPair("paper", "paper", PAPER_YAW_SINGLE, PAPER_YAW_CASCADED, Problem(model="continuous", lam=1e-3))
    metrics = comparison_figure(pair, tmp_path)
    assert (tmp_path / "comparison_paper.png").stat().st_size > 10_000
    single_load = dict(metrics["single"]["load"].error_at)
    cascaded_load = dict(metrics["cascaded"]["load"].error_at)
    assert single_load[10.0] > single_load[5.0] > single_load[1.0]  # the single loop accumulates error
    assert cascaded_load[10.0] < 0.01 * single_load[10.0]  # the cascaded loop holds it
