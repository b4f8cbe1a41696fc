"""The paper's gain optimisation (appendix "PID Parameter Optimization"), reproduced with scipy.

Cost, over a horizon T (1 s) after a unit step of the reference::

    J = IAE + lambda · ∫ u(t)^2 dt,    IAE = ∫ |r(t) - y(t)| dt

with every gain in (0, 100] and the initial guess 1 for all of them (as the paper, which used MATLAB
fmincon). The paper gives no lambda; :data:`DEFAULT_LAMBDA` is this project's choice (docs/gains.md).

Models (both on the feedforward-linearised plant 1/(eta s^2)):

- ``continuous``: the paper's setting, ideal actuators, no delay. The PID's derivative is filtered,
  ``kd·s/(1 + s/N)`` with N = 100 rad/s (Simulink's default filter coefficient): with a pure derivative
  a step reference makes ``u`` an impulse and ``∫u^2`` infinite. Simulated exactly (matrix exponential)
  at 1 ms steps, the reference and disturbance held over each step.
- ``sampled``: what the daemon flies: the discrete closed loop of :mod:`spero_onboard.control.stability`
  at ``rate_hz`` with ``delay_ticks`` of delay and the actuator lag; J sums over the samples.

Cases (paper section IV-B):

- ``I``: constant rotor speed; the feedforward cancels the offsets exactly, no disturbance.
- ``II``: constant rotor acceleration from rest, omega(t) = alpha·t. The feedforward absorbs
  ``I_rotor·alpha`` and the drag (yaw) or lift (altitude); the model's coefficients are off by
  ``model_error`` (10 %), so a residual disturbance remains at the plant input: yaw
  ``-err·(I_rotor·alpha + 1/2 rho c_d A r^3 omega^2)``, altitude (up positive) ``+err·1/2 rho c_l A r^2 omega^2``.

Optimiser: L-BFGS-B (box bounds) on log10 of the gains, bounds log10 [1e-6, 100], starting from all
gains = 1 (log 0). Unstable gains (Routh–Hurwitz for continuous; for sampled, short of the stability target in
continuous-time terms, a minimum decay rate and damping, control/stability.py) get a
penalty that grows with the distance to the stability boundary, so the search is pushed back into the
stable region and the result always passes the check. ``global_search`` first runs scipy's
differential evolution over the same box (a few generations) and hands its best to L-BFGS-B. A
Nelder–Mead polish (bounded, adaptive) ends the search: the optimum usually lies ON the stability
target, where the penalty's kink stalls gradient steps. Every stage keeps the best point evaluated.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, TextIO

import numpy as np
import numpy.typing as npt

from spero_onboard.control.gains import CascadedGains, PidGains
from spero_onboard.control.stability import (
    DEFAULT_TARGET,
    StabilityTarget,
    Verdict,
    discrete_loop,
    expm,
    routh_cascaded,
    routh_single,
    sampled_verdict,
)
from spero_onboard.core.params import VehicleParams

FloatArray = npt.NDArray[np.float64]
Architecture = Literal["single", "cascaded"]
Model = Literal["continuous", "sampled"]
Case = Literal["I", "II"]
LoopKind = Literal["yaw", "altitude"]

DEFAULT_LAMBDA = 0.1
"""lambda of the daemon's yaw defaults (u in N m, 1 rad step): docs/gains.md shows the sweep that chose
it (peak torque within a few N m per rad of step, the counterbalances' range)."""
PAPER_LAMBDA = 1e-3
"""lambda for reproducing the paper (continuous): its optimum lands on the paper's single-loop set."""
DERIVATIVE_FILTER_N_RAD_S = 100.0
CONTINUOUS_STEP_S = 1e-3
GAIN_MIN = 1e-6
GAIN_MAX = 100.0
J_CAP = 100.0
PENALTY_LINEAR = 1e4
PENALTY_QUADRATIC = 1e6
#: the optimiser aims this far inside the sampled target, so its result passes the check with room to spare
#: (0.5 /s of decay is the old 0.005 on |z| at 100 Hz)
FEASIBILITY_SLACK_DECAY_PER_S = 0.5
FEASIBILITY_SLACK_DAMPING = 0.01


@dataclass(frozen=True, slots=True)
class Problem:
    """Everything that defines one tuning run (and one simulation setting for the comparison)."""

    architecture: Architecture = "cascaded"
    loop: LoopKind = "yaw"
    model: Model = "sampled"
    case: Case = "I"
    rate_hz: float = 100.0
    delay_ticks: int = 1
    lag_s: float = 0.04
    lam: float | None = None  # None: DEFAULT_LAMBDA for yaw, scaled by (I_body/m)^2 for altitude
    horizon_s: float = 1.0
    target: StabilityTarget = DEFAULT_TARGET
    model_error: float = 0.10
    rotor_alpha_rad_s2: float = 40.0
    params: VehicleParams = field(default_factory=VehicleParams)

    @property
    def eta(self) -> float:
        return self.params.i_body_z_kg_m2 if self.loop == "yaw" else self.params.mass_kg

    @property
    def effort_weight(self) -> float:
        """lambda; the altitude default keeps the yaw trade-off (u scales with eta for the same motion)."""
        if self.lam is not None:
            return self.lam
        return default_lambda(self.loop, self.params)

    @property
    def aim(self) -> StabilityTarget:
        """The target the optimiser aims at: the check's, plus the slack."""
        t = self.target
        return StabilityTarget(
            t.min_decay_per_s + FEASIBILITY_SLACK_DECAY_PER_S, min(t.min_damping + FEASIBILITY_SLACK_DAMPING, 0.99)
        )

    @property
    def n_gains(self) -> int:
        return 5 if self.architecture == "cascaded" else 3


def default_lambda(loop: LoopKind, params: VehicleParams, yaw_lambda: float = DEFAULT_LAMBDA) -> float:
    """``yaw_lambda`` for yaw; for altitude ``yaw_lambda·(I_body/m)^2``: the same closed-loop motion
    needs ``u`` larger by m/I_body, so this keeps the balance between IAE and effort."""
    if loop == "yaw":
        return yaw_lambda
    return yaw_lambda * (params.i_body_z_kg_m2 / params.mass_kg) ** 2


def gains_from_vector(problem: Problem, x: FloatArray | list[float]) -> PidGains | CascadedGains:
    """(kp, ki, kd) or (kp1, ki1, kp2, ki2, kd2), the paper's order."""
    v = [float(g) for g in x]
    if problem.architecture == "cascaded":
        return CascadedGains.from_flat(*v)
    return PidGains(v[0], v[1], v[2])


def gains_to_vector(gains: PidGains | CascadedGains) -> list[float]:
    if isinstance(gains, CascadedGains):
        return list(gains.as_flat())
    return list(gains.as_tuple())


# --- disturbances ----------------------------------------------------------------------------------


def case_ii_disturbance(problem: Problem) -> Callable[[float], float]:
    """The residual at the plant input in Case II (see the module docstring), as a function of t."""
    p = problem.params
    err = problem.model_error
    alpha = problem.rotor_alpha_rad_s2
    if problem.loop == "yaw":
        k_drag = 0.5 * p.air_density_kg_m3 * p.wing_cd * p.a_ref_m2 * p.r_cop_m**3
        return lambda t: -err * (p.i_rotor_z_kg_m2 * alpha + k_drag * (alpha * t) ** 2)
    k_lift = 0.5 * p.air_density_kg_m3 * p.wing_cl * p.a_ref_m2 * p.r_cop_m**2
    return lambda t: err * k_lift * (alpha * t) ** 2


def no_disturbance(_t: float) -> float:
    return 0.0


# --- simulation ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Response:
    t_s: FloatArray
    reference: FloatArray
    output: FloatArray  # angle (rad) or altitude (m)
    command: FloatArray  # u: torque (N m) or force (N), the controller's output
    disturbance: FloatArray

    @property
    def error(self) -> FloatArray:
        return self.reference - self.output

    def iae(self) -> float:
        return float(np.sum(np.abs(self.error[:-1]) * np.diff(self.t_s)))

    def effort(self) -> float:
        """∫u^2 dt."""
        return float(np.sum(self.command[:-1] ** 2 * np.diff(self.t_s)))


@dataclass(frozen=True, slots=True)
class ContinuousLoop:
    """``x' = a x + b_ref r + b_dist d``; ``y = x[0]``; ``u = c_u x + d_u_ref r``."""

    a: FloatArray
    b_ref: FloatArray
    b_dist: FloatArray
    c_u: FloatArray
    d_u_ref: float


def continuous_loop(gains: PidGains | CascadedGains, eta: float, filter_n_rad_s: float) -> ContinuousLoop:
    """The paper's continuous closed loop (no lag, no delay), derivative filtered at N rad/s.

    States: theta, omega, then the integrators and the derivative filter's state ``xf`` with
    ``xf' = N (e - xf)`` and the derivative term ``kd·N·(e - xf)`` (= kd s/(1 + s/N) e)."""
    cascaded = isinstance(gains, CascadedGains)
    inner = gains.inner if isinstance(gains, CascadedGains) else gains
    names = ["theta", "omega"]
    if cascaded:
        assert isinstance(gains, CascadedGains)
        if gains.outer.ki:
            names.append("I1")
    if inner.ki:
        names.append("I")
    if inner.kd:
        names.append("xf")
    idx = {n: i for i, n in enumerate(names)}
    n = len(names)
    big_n = filter_n_rad_s

    def deriv(x: FloatArray, r: float, d: float) -> tuple[FloatArray, float]:
        dx = np.zeros(n)
        theta, omega = x[0], x[1]
        e1 = r - theta
        if isinstance(gains, CascadedGains):
            sp = gains.outer.kp * e1 + (x[idx["I1"]] if "I1" in idx else 0.0)
            if "I1" in idx:
                dx[idx["I1"]] = gains.outer.ki * e1
            e = sp - omega
        else:
            e = e1
        u = inner.kp * e
        if "I" in idx:
            u += x[idx["I"]]
            dx[idx["I"]] = inner.ki * e
        if "xf" in idx:
            u += inner.kd * big_n * (e - x[idx["xf"]])
            dx[idx["xf"]] = big_n * (e - x[idx["xf"]])
        dx[0] = omega
        dx[1] = (u + d) / eta
        return dx, float(u)

    eye = np.eye(n)
    zero = np.zeros(n)
    a = np.column_stack([deriv(eye[:, j], 0.0, 0.0)[0] for j in range(n)])
    b_ref, d_u_ref = deriv(zero, 1.0, 0.0)
    b_dist = deriv(zero, 0.0, 1.0)[0]
    c_u = np.array([deriv(eye[:, j], 0.0, 0.0)[1] for j in range(n)])
    return ContinuousLoop(a, b_ref, b_dist, c_u, d_u_ref)


def simulate(
    gains: PidGains | CascadedGains,
    problem: Problem,
    reference: Callable[[float], float] | None = None,
    disturbance: Callable[[float], float] | None = None,
    horizon_s: float | None = None,
) -> Response:
    """Closed-loop response; by default a unit step reference and the problem's case disturbance."""
    ref = reference if reference is not None else (lambda _t: 1.0)
    dist = disturbance
    if dist is None:
        dist = case_ii_disturbance(problem) if problem.case == "II" else no_disturbance
    horizon = problem.horizon_s if horizon_s is None else horizon_s
    if problem.model == "continuous":
        cl = continuous_loop(gains, problem.eta, DERIVATIVE_FILTER_N_RAD_S)
        dt = CONTINUOUS_STEP_S
        n = cl.a.shape[0]
        big = np.zeros((n + 2, n + 2))
        big[:n, :n] = cl.a
        big[:n, n] = cl.b_ref
        big[:n, n + 1] = cl.b_dist
        e = expm(big * dt)
        a_d, b_r, b_d = e[:n, :n], e[:n, n], e[:n, n + 1]
        c_u, d_u = cl.c_u, cl.d_u_ref
        c_y = np.eye(n)[0]
    else:
        dl = discrete_loop(gains, problem.eta, problem.rate_hz, problem.delay_ticks, problem.lag_s)
        dt = dl.period_s
        n = dl.a.shape[0]
        a_d, b_r, b_d = dl.a, dl.b_ref, dl.b_dist
        c_u, d_u = dl.c_u, dl.d_u_ref
        c_y = dl.c_angle
    steps = round(horizon / dt)
    t = np.arange(steps + 1, dtype=np.float64) * dt
    r = np.array([ref(float(tk)) for tk in t])
    d = np.array([dist(float(tk)) for tk in t])
    x = np.zeros(n)
    y = np.zeros(steps + 1)
    u = np.zeros(steps + 1)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(steps + 1):
            y[k] = c_y @ x
            u[k] = c_u @ x + d_u * r[k]
            x = a_d @ x + b_r * r[k] + b_d * d[k]
    return Response(t, r, y, u, d)


# --- cost and optimisation -------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Evaluation:
    j: float
    iae: float
    effort: float
    stable: bool
    stability_measure: float  # sampled: how far short of the aimed target (0 = inside); continuous: max Re(s)


def evaluate(gains: PidGains | CascadedGains, problem: Problem) -> Evaluation:
    """J for these gains, and whether they pass the problem's stability check."""
    if problem.model == "continuous":
        verdict = (
            routh_cascaded(gains, problem.eta) if isinstance(gains, CascadedGains) else routh_single(gains, problem.eta)
        )
        stable, measure = verdict.stable, verdict.max_root_magnitude
    else:
        loop = discrete_loop(gains, problem.eta, problem.rate_hz, problem.delay_ticks, problem.lag_s)
        stable = sampled_verdict(loop, problem.target).stable
        measure = _excess(sampled_verdict(loop, problem.aim), problem.rate_hz)
    resp = simulate(gains, problem)
    iae, effort = resp.iae(), resp.effort()
    j = iae + problem.effort_weight * effort
    return Evaluation(j if math.isfinite(j) else math.inf, iae, effort, stable, measure)


def _excess(verdict: Verdict, rate_hz: float) -> float:
    """The sampled shortfall in |z|-like units (a decay deficit of Δσ is about Δσ/rate on |z|), so that the
    penalty below weighs the same at every loop rate."""
    t = verdict.target
    scale = max(t.min_decay_per_s, 1.0) if t is not None else 1.0
    return verdict.shortfall() * scale / rate_hz


def penalised_cost(problem: Problem, log_gains: FloatArray) -> float:
    """The optimiser's objective: J (capped) plus an exterior penalty, continuous in the gains, on how
    far the loop is past the stability target (sampled: short of ``problem.aim``; continuous: Re(s) = 0)."""
    gains = gains_from_vector(problem, 10.0 ** np.asarray(log_gains))
    ev = evaluate(gains, problem)
    if problem.model == "sampled":
        excess = ev.stability_measure
    else:
        excess = max(0.0, ev.stability_measure)
    j = min(ev.j, J_CAP) if math.isfinite(ev.j) else J_CAP
    return j + PENALTY_LINEAR * excess + PENALTY_QUADRATIC * excess * excess


class ProgressBar:
    """Progress on a stream (stderr): a live bar (rich) when the stream is a terminal, otherwise plain lines,
    one each time another ``plain_step`` (10 %) is done, so a log or a pipe gets a few readable lines."""

    def __init__(self, total: int, stream: TextIO | None = None, *, plain_step: float = 0.1) -> None:
        self.total = max(1, total)
        self.stream = stream
        self.done = 0
        self.plain_step = plain_step
        self._next_plain = 0.0
        self._rich: Any = None
        self._task: Any = None
        isatty = getattr(stream, "isatty", None)
        if stream is not None and callable(isatty) and isatty():
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn

            self._rich = Progress(
                TextColumn("gains tune"),
                BarColumn(),
                TaskProgressColumn(),
                TimeElapsedColumn(),
                TextColumn("{task.description}"),
                console=Console(file=stream),
                transient=False,
            )
            self._task = self._rich.add_task("", total=self.total)
            self._rich.start()

    def update(self, done: int, label: str) -> None:
        self.done = min(done, self.total)
        if self.stream is None:
            return
        if self._rich is not None:
            self._rich.update(self._task, completed=self.done, description=label)
            return
        frac = self.done / self.total
        if frac + 1e-12 >= self._next_plain:
            self.stream.write(f"gains tune: {100 * frac:3.0f}% {label}\n")
            self.stream.flush()
            while self._next_plain <= frac + 1e-12:
                self._next_plain += self.plain_step

    def close(self) -> None:
        if self._rich is not None:
            self._rich.stop()
            self._rich = None
        elif self.stream is not None:
            self.stream.flush()


@dataclass(frozen=True, slots=True)
class TuneResult:
    gains: PidGains | CascadedGains
    initial: Evaluation
    final: Evaluation
    iterations: int
    evaluations: int
    wall_s: float
    history: tuple[float, ...]  # the objective after each iteration
    message: str


def tune(
    problem: Problem,
    *,
    maxiter: int = 60,
    global_search: bool = False,
    global_generations: int = 8,
    seed: int = 1,
    x0: list[float] | None = None,
    polish_iterations: int = 600,
    progress: TextIO | None = None,
) -> TuneResult:
    """Minimise J for ``problem`` (see the module docstring); ``progress``: a stream for the bar."""
    from scipy.optimize import differential_evolution, minimize  # analysis-only dependency

    start = time.monotonic()
    n = problem.n_gains
    guess = np.log10(np.asarray(x0 if x0 is not None else [1.0] * n, dtype=float))
    lo, hi = math.log10(GAIN_MIN), math.log10(GAIN_MAX)
    bounds = [(lo, hi)] * n
    calls = 0
    best_seen: list[tuple[float, FloatArray]] = []

    def objective(v: FloatArray) -> float:
        nonlocal calls
        calls += 1
        f = penalised_cost(problem, v)
        if not best_seen or f < best_seen[0][0]:
            best_seen[:] = [(f, np.array(v, dtype=float))]
        return f

    initial = evaluate(gains_from_vector(problem, 10.0**guess), problem)
    total = maxiter + (global_generations if global_search else 0) + polish_iterations
    bar = ProgressBar(total, progress)
    history: list[float] = [objective(guess)]
    step = 0

    if global_search:

        def de_callback(xk: FloatArray, convergence: float = 0.0) -> None:
            nonlocal step
            step += 1
            history.append(objective(xk))
            bar.update(step, f"global gen {step} J={history[-1]:.5g}")

        de = differential_evolution(
            objective,
            bounds,
            maxiter=global_generations,
            popsize=8,
            seed=seed,
            polish=False,
            x0=guess,
            init="sobol",
            callback=de_callback,
            tol=1e-8,
        )
        if de.fun < history[0]:
            guess = np.asarray(de.x, dtype=float)

    if problem.model == "sampled" and not evaluate(gains_from_vector(problem, 10.0**guess), problem).stable:
        # Feasibility first: from an unstable start, minimise the shortfall until the loop is on the aim.
        target = 0.0

        def radius(v: FloatArray) -> float:
            g = gains_from_vector(problem, 10.0 ** np.asarray(v))
            loop = discrete_loop(g, problem.eta, problem.rate_hz, problem.delay_ticks, problem.lag_s)
            return _excess(sampled_verdict(loop, problem.aim), problem.rate_hz)

        for _attempt in range(4):
            feas = minimize(radius, guess, method="Nelder-Mead", options={"maxiter": 600, "xatol": 1e-4, "fatol": 1e-9})
            guess = np.clip(np.asarray(feas.x, dtype=float), lo, hi)
            if radius(guess) <= target:
                break
        history.append(objective(guess))

    def callback(xk: FloatArray) -> None:
        nonlocal step
        step += 1
        history.append(objective(xk))
        bar.update(step, f"iter {step} J={history[-1]:.5g}")

    res = minimize(objective, guess, method="L-BFGS-B", bounds=bounds, callback=callback, options={"maxiter": maxiter})
    best = np.asarray(best_seen[0][1], dtype=float)  # the best point evaluated (a line search may overshoot)
    if polish_iterations > 0:
        # Derivative-free polish: the optimum usually sits on the stability target, where the penalty's
        # kink stalls L-BFGS-B's finite-difference gradients.
        polish_step = 0

        def nm_callback(xk: FloatArray) -> None:
            nonlocal polish_step
            polish_step += 1
            if polish_step % 10 == 0:
                bar.update(step + polish_step, f"polish {polish_step} J={best_seen[0][0]:.5g}")

        minimize(
            objective,
            best,
            method="Nelder-Mead",
            bounds=bounds,
            callback=nm_callback,
            options={"maxiter": polish_iterations, "xatol": 1e-4, "fatol": 1e-8, "adaptive": True},
        )
        best = np.asarray(best_seen[0][1], dtype=float)
    bar.update(total, f"done J={best_seen[0][0]:.5g}")
    bar.close()
    gains = gains_from_vector(problem, 10.0**best)
    final = evaluate(gains, problem)
    return TuneResult(
        gains=gains,
        initial=initial,
        final=final,
        iterations=int(res.nit),
        evaluations=calls,
        wall_s=time.monotonic() - start,
        history=tuple(history),
        message=str(res.message),
    )


def format_gains(gains: PidGains | CascadedGains) -> str:
    """Python source for gains.py."""
    if isinstance(gains, CascadedGains):
        o, i = gains.outer, gains.inner
        return f"CascadedGains(PidGains({o.kp:.4g}, {o.ki:.4g}), PidGains({i.kp:.4g}, {i.ki:.4g}, {i.kd:.4g}))"
    return f"PidGains({gains.kp:.4g}, {gains.ki:.4g}, {gains.kd:.4g})"
