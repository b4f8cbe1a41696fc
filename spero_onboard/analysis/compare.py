"""The paper's controller comparison (section IV-D, figure "controller comparison" b–e), reproduced.

Four scenarios on the feedforward-linearised yaw plant, each for a single-loop and a cascaded gain set:

- ``step``: unit step of the yaw reference (rad), no disturbance — panel (b), and its effort (e);
- ``model_error``: reference held at 0 while the rotor spins up at 40 rad/s^2 from rest to the hover
  speed (2 s) and then holds it, with the feedforward's coefficients 10 % off: the Case II residual
  (``tune.case_ii_disturbance``) while accelerating, the drag part alone after — panel (c);
- ``load``: reference 0, a step load torque at the plant input equal to the rotor's drag at hover
  (0.011 N m: the feedforward missing entirely) — panel (d).

:func:`metrics` turns each response into the numbers docs/gains.md quotes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from spero_onboard.analysis.tune import Architecture, Problem, Response, simulate
from spero_onboard.control.gains import CascadedGains, PidGains

STEP_HORIZON_S = 3.0
MODEL_ERROR_HORIZON_S = 6.0
LOAD_HORIZON_S = 10.0


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    title: str
    horizon_s: float
    reference: Callable[[float], float]
    disturbance: Callable[[Problem], Callable[[float], float]]


def _zero(_t: float) -> float:
    return 0.0


def _one(_t: float) -> float:
    return 1.0


def spin_up_residual(problem: Problem) -> Callable[[float], float]:
    """Case II residual while spinning up to hover speed, then the constant-speed drag residual."""
    p = problem.params
    err, alpha = problem.model_error, problem.rotor_alpha_rad_s2
    t_up = p.hover_rotor_speed_rad_s / alpha
    k_drag = 0.5 * p.air_density_kg_m3 * p.wing_cd * p.a_ref_m2 * p.r_cop_m**3

    def d(t: float) -> float:
        if t < t_up:
            return -err * (p.i_rotor_z_kg_m2 * alpha + k_drag * (alpha * t) ** 2)
        return -err * k_drag * p.hover_rotor_speed_rad_s**2

    return d


def hover_drag_load(problem: Problem) -> Callable[[float], float]:
    torque = problem.params.rotor_drag_torque_n_m(problem.params.hover_rotor_speed_rad_s)
    return lambda t: torque if t >= 0.0 else 0.0


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("step", "step response", STEP_HORIZON_S, _one, lambda _p: _zero),
    Scenario("model_error", "modelling error (spin-up, 10 % feedforward error)", MODEL_ERROR_HORIZON_S, _zero,
             spin_up_residual),
    Scenario("load", "load disturbance at the plant input (hover drag torque)", LOAD_HORIZON_S, _zero,
             hover_drag_load),
)  # fmt: skip


def run_scenario(gains: PidGains | CascadedGains, problem: Problem, scenario: Scenario) -> Response:
    arch: Architecture = "cascaded" if isinstance(gains, CascadedGains) else "single"
    pr = replace(problem, architecture=arch)
    return simulate(
        gains, pr, reference=scenario.reference, disturbance=scenario.disturbance(pr), horizon_s=scenario.horizon_s
    )


@dataclass(frozen=True, slots=True)
class StepMetrics:
    rise_s: float  # 10 % to 90 %
    overshoot_pct: float
    settling_s: float  # last time outside ±2 %
    iae_1s: float
    peak_u: float
    effort_1s: float  # ∫u^2 over the first second


@dataclass(frozen=True, slots=True)
class DisturbanceMetrics:
    peak_error: float
    error_at: tuple[tuple[float, float], ...]  # (t, |error|)
    final_error: float


def _value_at(resp: Response, t: float) -> float:
    k = int(np.searchsorted(resp.t_s, t - 1e-9))
    return float(abs(resp.error[min(k, len(resp.t_s) - 1)]))


def step_metrics(resp: Response) -> StepMetrics:
    y = resp.output
    t = resp.t_s
    finite = bool(np.all(np.isfinite(y)))
    if not finite:
        nan = float("nan")
        return StepMetrics(nan, nan, nan, nan, nan, nan)
    above10 = np.nonzero(y >= 0.1)[0]
    above90 = np.nonzero(y >= 0.9)[0]
    rise = float(t[above90[0]] - t[above10[0]]) if len(above10) and len(above90) else float("inf")
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    settling = float(t[outside[-1] + 1]) if len(outside) and outside[-1] + 1 < len(t) else float("inf")
    if not len(outside):
        settling = 0.0
    one = t <= 1.0 + 1e-9
    dt = np.diff(t)
    iae = float(np.sum(np.abs(resp.error[:-1])[one[:-1]] * dt[one[:-1]]))
    effort = float(np.sum((resp.command[:-1] ** 2)[one[:-1]] * dt[one[:-1]]))
    return StepMetrics(
        rise_s=rise,
        overshoot_pct=float(max(0.0, (np.max(y) - 1.0) * 100.0)),
        settling_s=settling,
        iae_1s=iae,
        peak_u=float(np.max(np.abs(resp.command))),
        effort_1s=effort,
    )


def disturbance_metrics(resp: Response, times: tuple[float, ...] = (1.0, 2.0, 5.0, 10.0)) -> DisturbanceMetrics:
    horizon = float(resp.t_s[-1])
    return DisturbanceMetrics(
        peak_error=float(np.max(np.abs(resp.error))),
        error_at=tuple((t, _value_at(resp, t)) for t in times if t <= horizon + 1e-9),
        final_error=float(abs(resp.error[-1])),
    )
