"""Stability of the yaw / altitude loops: continuous Routh–Hurwitz and the sampled closed loop (SPEC §5).

Plant (after the feedforward): ``eta·theta'' = tau + d``, eta = I_body (yaw) or m (altitude), with an
optional first-order actuator lag ``tau' = (u - tau)/lag_s`` (the counterbalance motor, 0.04 s) and a
load disturbance ``d`` entering at the plant input after the actuator.

Continuous (the paper's analysis, ideal PID, no lag, no delay)
---------------------------------------------------------------
- Single loop, ``C(s) = kp + ki/s + kd s``: ``eta s^3 + kd s^2 + kp s + ki``; Routh–Hurwitz: every
  coefficient > 0 and ``kp·kd > eta·ki``.
- Cascaded PI–PID: ``a4 s^4 + a3 s^3 + a2 s^2 + a1 s + a0`` with a4 = eta + kd2, a3 = kp2 + kp1·kd2,
  a2 = ki2 + kp1·kp2 + ki1·kd2, a1 = kp1·ki2 + ki1·kp2, a0 = ki1·ki2. The Routh array's first column is
  a4, a3, b1 = (a3·a2 - a4·a1)/a3, c1 = (b1·a1 - a3·a0)/b1, a0, so (with every a_i > 0) stability is
  ``a3·a2 > a4·a1`` and ``a3·a2·a1 > a4·a1^2 + a0·a3^2`` — the second is the paper's inequality.
- A zero integral gain removes that integrator (its factor ``s`` is not a closed-loop pole): the
  polynomial loses its constant term and its order drops by one.

Sampled (what the daemon flies; beyond the paper)
-------------------------------------------------
Period ``T = 1/rate_hz``. At tick k the controller reads the angle ``theta[k]`` and the rate
``omega[k]`` (sampled exactly, no noise) and computes, with ``e = setpoint - measurement``:

- integral, backward Euler (the current error is included): ``I[k] = I[k-1] + ki·T·e[k]``;
- derivative on the error, backward difference, optionally filtered with time constant ``Tf``
  (``kd·s/(1 + Tf·s)`` by backward Euler): ``D[k] = (Tf·D[k-1] + kd·(e[k] - e[k-1]))/(Tf + T)``;
  ``Tf = 0`` is the plain difference ``kd·(e[k] - e[k-1])/T``. (Derivative on the measurement instead
  of the error changes the response to a setpoint step but not the characteristic polynomial.)
- ``u[k] = kp·e[k] + I[k] + D[k]``; cascaded: the outer PI gives ``omega_sp[k] = kp1·e1[k] + I1[k]``
  and the inner PID acts on ``e2[k] = omega_sp[k] - omega[k]``.
- ``delay_ticks = n``: ``u[k]`` reaches the actuator at ``(k + n)·T`` and is held (zero-order hold)
  for one period; n = 0 is the ideal ZOH without computation delay, n = 1 the daemon (compute on one
  tick, act on the next).
- The plant (double integrator, with the lag when ``lag_s > 0``) is discretised exactly under the
  zero-order hold (matrix exponential); the disturbance is held over each period too.

The closed loop is then linear, ``x[k+1] = A x[k] + b_ref·r[k] + b_dist·d[k]``, and its
characteristic polynomial is ``det(zI - A)``; the roots are the eigenvalues of ``A``.

The margin, in continuous-time terms (rate independent)
------------------------------------------------------
A root ``z`` of the sampled loop is the mode ``exp(s·t)`` with ``s = ln(z)·rate_hz`` (principal
branch; ``z = 0``, a pure delay, is a mode that is gone after one tick). The loop passes when every mode

- decays at least ``min_decay_per_s`` (σ, 1/s): ``-Re(s) >= σ``; the 2 % settling time of the slowest mode
  is then at most ``ln(50)/σ`` (default σ = 2.0 /s: under 2 s);
- is damped at least ``min_damping`` (ζ): ``-Re(s)/|s| >= ζ`` (default 0.1; a real mode has ζ = 1, a
  negative real ``z`` rings at the Nyquist rate and has ``ζ = -ln|z|/sqrt(ln²|z| + π²)``).

Both are properties of the motion, not of the sampling: mapped per rate, σ is the circle
``|z| < exp(-σ/rate_hz)`` (0.980 at 100 Hz, 0.990 at 200 Hz) and ζ the logarithmic spiral
``|z| < exp(-ζ/sqrt(1-ζ²)·|arg z|)``. So a faster loop with the same continuous-time behaviour passes at
every rate (a fixed bound on ``|z|`` would ask a 200 Hz loop to decay twice as fast as a 100 Hz one).
Config ``control.stability_min_decay_per_s`` and ``control.stability_min_damping``.

At 100 Hz without delay or lag the paper's cascaded set has the inner-loop pole near
``z = 1 - kp2·T/I_body = -2.94``: unstable, although Routh–Hurwitz passes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from spero_onboard.control.gains import CascadedGains, PidGains
from spero_onboard.control.stability_target import (  # the margin, without numpy (config, the start-up cache)
    DEFAULT_MIN_DAMPING,
    DEFAULT_MIN_DECAY_PER_S,
    DEFAULT_TARGET,
    UNIT_CIRCLE,
    StabilityTarget,
)
from spero_onboard.errors import StabilityError

__all__ = ["DEFAULT_MIN_DAMPING", "DEFAULT_MIN_DECAY_PER_S", "DEFAULT_TARGET", "UNIT_CIRCLE", "StabilityTarget"]

FloatArray = npt.NDArray[np.float64]


def continuous_mode(z: complex, rate_hz: float) -> complex | None:
    """The continuous-time mode ``s = ln(z)·rate`` of a sampled root (None for z = 0: gone after a tick)."""
    if abs(z) < 1e-300:
        return None
    return complex(np.log(complex(z))) * rate_hz


def mode_decay_and_damping(z: complex, rate_hz: float) -> tuple[float, float]:
    """(decay rate -Re(s) in 1/s, damping ratio -Re(s)/|s|) of one sampled root; (inf, 1) for z = 0."""
    s = continuous_mode(z, rate_hz)
    if s is None:
        return math.inf, 1.0
    mag = abs(s)
    return -s.real, (-s.real / mag if mag > 0.0 else 0.0)


@dataclass(frozen=True, slots=True)
class Condition:
    """One inequality ``lhs OP rhs`` with both sides evaluated."""

    name: str
    lhs: float
    rhs: float
    holds: bool
    op: str = ">"

    def __str__(self) -> str:
        mark = "holds" if self.holds else "FAILS"
        return f"{self.name}: {self.lhs:.6g} {self.op} {self.rhs:.6g}  [{mark}]"


@dataclass(frozen=True, slots=True)
class Verdict:
    """The outcome of one check. ``kind`` is "continuous" (Routh–Hurwitz) or "sampled".

    ``coefficients``: the characteristic polynomial, highest power first (in s or in z).
    ``max_root_magnitude``: largest |z| (sampled) or largest real part of s (continuous).
    Sampled only: ``rate_hz``, the ``target``, the slowest mode's ``decay_per_s`` and the least ``damping``.
    """

    kind: str
    stable: bool
    conditions: tuple[Condition, ...]
    coefficients: tuple[float, ...]
    roots: tuple[complex, ...]
    max_root_magnitude: float
    target: StabilityTarget | None = None
    rate_hz: float = 0.0
    decay_per_s: float = math.inf
    damping: float = 1.0

    def failures(self) -> tuple[Condition, ...]:
        return tuple(c for c in self.conditions if not c.holds)

    def offending_roots(self) -> tuple[complex, ...]:
        if self.kind == "sampled":
            t = self.target or UNIT_CIRCLE
            out = []
            for r in self.roots:
                decay, damping = mode_decay_and_damping(r, self.rate_hz)
                if decay < t.min_decay_per_s or damping < t.min_damping or abs(r) >= 1.0:
                    out.append(r)
            return tuple(out)
        return tuple(r for r in self.roots if r.real >= 0.0)

    def shortfall(self) -> float:
        """How far the sampled loop is from its target, >= 0 (0 = passes): the decay missing, in units of
        the target decay (or of 1 /s), plus the damping missing. The optimiser's penalty."""
        t = self.target or UNIT_CIRCLE
        scale = max(t.min_decay_per_s, 1.0)
        decay = self.decay_per_s if math.isfinite(self.decay_per_s) else t.min_decay_per_s
        return max(0.0, t.min_decay_per_s - decay) / scale + max(0.0, t.min_damping - self.damping)

    def describe(self) -> str:
        """One line per condition, then the roots' summary."""
        lines = [str(c) for c in self.conditions]
        if self.kind == "sampled":
            t = self.target or UNIT_CIRCLE
            lines.append(
                f"largest |z| = {self.max_root_magnitude:.6g} (the decay target at {self.rate_hz:g} Hz: "
                f"|z| < {t.radius(self.rate_hz):.6g})"
            )
            bad = self.offending_roots()
            if bad:
                lines.append(
                    "offending roots: " + ", ".join(f"{_fmt_complex(r)} [{_fmt_mode(r, self.rate_hz)}]" for r in bad)
                )
        else:
            lines.append(f"largest Re(s) = {self.max_root_magnitude:.6g}")
        lines.append("STABLE" if self.stable else "UNSTABLE")
        return "\n".join(lines)


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) < 1e-12:
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j (|z|={abs(z):.6g})"


def _fmt_mode(z: complex, rate_hz: float) -> str:
    decay, damping = mode_decay_and_damping(z, rate_hz)
    return f"decay {decay:.4g} /s, damping {damping:.3g}"


def _gt(name: str, lhs: float, rhs: float) -> Condition:
    return Condition(name, float(lhs), float(rhs), bool(lhs > rhs))


def _roots(coeffs: Sequence[float]) -> tuple[complex, ...]:
    if len(coeffs) < 2:
        return ()
    return tuple(complex(r) for r in np.roots(np.asarray(coeffs, dtype=float)))


def _continuous_verdict(conditions: list[Condition], coeffs: list[float]) -> Verdict:
    roots = _roots(coeffs)
    max_re = max((r.real for r in roots), default=-math.inf)
    return Verdict(
        kind="continuous",
        stable=all(c.holds for c in conditions),
        conditions=tuple(conditions),
        coefficients=tuple(float(c) for c in coeffs),
        roots=roots,
        max_root_magnitude=max_re,
    )


# --- continuous: Routh–Hurwitz ---------------------------------------------------------------------


def single_polynomial(gains: PidGains, eta: float) -> list[float]:
    """``eta s^3 + kd s^2 + kp s + ki`` (order 2 without integral action)."""
    coeffs = [eta, gains.kd, gains.kp, gains.ki]
    return coeffs if gains.ki != 0.0 else coeffs[:-1]


def cascaded_polynomial(gains: CascadedGains, eta: float) -> list[float]:
    """SPEC section 5's quartic (reduced by one order when the outer PI has ki1 = 0)."""
    kp1, ki1, kp2, ki2, kd2 = gains.as_flat()
    if ki1 == 0.0:
        # outer P only: (eta+kd2)s^3 + (kp2+kp1·kd2)s^2 + (ki2+kp1·kp2)s + kp1·ki2
        return [eta + kd2, kp2 + kp1 * kd2, ki2 + kp1 * kp2, kp1 * ki2]
    return [
        eta + kd2,
        kp2 + kp1 * kd2,
        ki2 + kp1 * kp2 + ki1 * kd2,
        kp1 * ki2 + ki1 * kp2,
        ki1 * ki2,
    ]


def routh_single(gains: PidGains, eta: float) -> Verdict:
    """Routh–Hurwitz for the single-loop PID on ``1/(eta s^2)``."""
    kp, ki, kd = gains.as_tuple()
    conditions = [
        _gt("eta > 0", eta, 0.0),
        _gt("kd > 0", kd, 0.0),
        _gt("kp > 0", kp, 0.0),
    ]
    if ki != 0.0:
        conditions.append(_gt("ki > 0", ki, 0.0))
        conditions.append(_gt("kp·kd > eta·ki", kp * kd, eta * ki))
    return _continuous_verdict(conditions, single_polynomial(gains, eta))


def routh_cascaded(gains: CascadedGains, eta: float) -> Verdict:
    """Routh–Hurwitz for the cascaded PI (angle) – PID (rate) loop on ``1/(eta s^2)``."""
    ki1 = gains.outer.ki
    coeffs = cascaded_polynomial(gains, eta)
    if ki1 == 0.0:
        a3, a2, a1, a0 = coeffs
        conditions = [
            _gt("a3 = eta+kd2 > 0", a3, 0.0),
            _gt("a2 = kp2+kp1·kd2 > 0", a2, 0.0),
            _gt("a1 = ki2+kp1·kp2 > 0", a1, 0.0),
            _gt("a0 = kp1·ki2 > 0", a0, 0.0),
            _gt("a2·a1 > a3·a0  [(kp2+kp1·kd2)(ki2+kp1·kp2) > (eta+kd2)·kp1·ki2]", a2 * a1, a3 * a0),
        ]
        return _continuous_verdict(conditions, coeffs)
    a4, a3, a2, a1, a0 = coeffs
    conditions = [
        _gt("a4 = eta+kd2 > 0", a4, 0.0),
        _gt("a3 = kp2+kp1·kd2 > 0", a3, 0.0),
        _gt("a2 = ki2+kp1·kp2+ki1·kd2 > 0", a2, 0.0),
        _gt("a1 = kp1·ki2+ki1·kp2 > 0", a1, 0.0),
        _gt("a0 = ki1·ki2 > 0", a0, 0.0),
        _gt("a3·a2 > a4·a1  [Routh b1 > 0]", a3 * a2, a4 * a1),
        _gt(
            "a3·a2·a1 > a4·a1^2 + a0·a3^2  [Routh c1 > 0; the paper's inequality: "
            "(kp2+kp1·kd2)(kp1·ki2+ki1·kp2)(ki2+kp1·kp2+ki1·kd2) > "
            "(eta+kd2)(kp1·ki2+ki1·kp2)^2 + ki1·ki2·(kp2+kp1·kd2)^2]",
            a3 * a2 * a1,
            a4 * a1 * a1 + a0 * a3 * a3,
        ),
    ]
    return _continuous_verdict(conditions, coeffs)


def routh_first_column(coeffs: Sequence[float]) -> list[float]:
    """The first column of the Routh array of a polynomial (highest power first), no special cases:
    a zero pivot yields ``nan`` downstream, which counts as "not all positive"."""
    n = len(coeffs)
    row1 = [float(c) for c in coeffs[0::2]]
    row2 = [float(c) for c in coeffs[1::2]]
    width = len(row1)
    row2 += [0.0] * (width - len(row2))
    col = [row1[0], row2[0]] if n > 1 else [row1[0]]
    prev, cur = row1, row2
    for _ in range(n - 2):
        pivot = cur[0]
        nxt = []
        for j in range(width - 1):
            nxt.append((pivot * prev[j + 1] - prev[0] * cur[j + 1]) / pivot if pivot != 0.0 else math.nan)
        nxt.append(0.0)
        col.append(nxt[0])
        prev, cur = cur, nxt
    return col


# --- sampled closed loop ---------------------------------------------------------------------------


def expm(m: FloatArray) -> FloatArray:
    """Matrix exponential by scaling and squaring with a Taylor series (numpy only; the matrices
    here are small and well scaled, ||m|| of order 1 after scaling)."""
    norm = float(np.linalg.norm(m, ord=np.inf))
    squarings = max(0, math.ceil(math.log2(norm)) + 1) if norm > 0.5 else 0
    a = m / (2.0**squarings)
    result = np.eye(m.shape[0])
    term = np.eye(m.shape[0])
    for k in range(1, 20):
        term = term @ a / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def plant_continuous(eta: float, lag_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(A, b_u, b_d) of ``[theta, omega(, tau)]``: the double integrator 1/(eta s^2) with an
    optional first-order actuator lag; the disturbance adds to the plant-input torque."""
    if eta <= 0.0:
        raise ValueError(f"eta = {eta}: must be > 0 (I_body or m)")
    if lag_s < 0.0:
        raise ValueError(f"lag_s = {lag_s}: must be >= 0")
    if lag_s > 0.0:
        a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / eta], [0.0, 0.0, -1.0 / lag_s]])
        b_u = np.array([0.0, 0.0, 1.0 / lag_s])
        b_d = np.array([0.0, 1.0 / eta, 0.0])
    else:
        a = np.array([[0.0, 1.0], [0.0, 0.0]])
        b_u = np.array([0.0, 1.0 / eta])
        b_d = np.array([0.0, 1.0 / eta])
    return a, b_u, b_d


def zoh(a: FloatArray, b: FloatArray, period_s: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of ``x' = a x + b u`` (b: one column per input)."""
    n = a.shape[0]
    b2 = b.reshape(n, -1)
    m = b2.shape[1]
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b2
    e = expm(big * period_s)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True, slots=True)
class DiscreteLoop:
    """``x[k+1] = a x + b_ref r + b_dist d``; ``angle = c_angle x``; the command computed at tick k is
    ``u = c_u x + d_u_ref r`` (before the delay), the torque acting on the plant is ``c_tau x``."""

    a: FloatArray
    b_ref: FloatArray
    b_dist: FloatArray
    c_angle: FloatArray
    c_rate: FloatArray
    c_u: FloatArray
    d_u_ref: float
    c_tau: FloatArray
    period_s: float
    state_names: tuple[str, ...]


def _pid_terms(g: PidGains, tf_s: float) -> list[str]:
    names = []
    if g.ki != 0.0:
        names.append("I")
    if g.kd != 0.0:
        names.append("e_prev")
        if tf_s > 0.0:
            names.append("D")
    return names


def _pid_step(
    g: PidGains, e: float, st: dict[str, float], prefix: str, *, period_s: float, tf_s: float
) -> tuple[float, dict[str, float]]:
    """One tick of the documented discrete PID; returns (output, next states)."""
    out = g.kp * e
    nxt: dict[str, float] = {}
    if g.ki != 0.0:
        integ = st[prefix + "I"] + g.ki * period_s * e
        nxt[prefix + "I"] = integ
        out += integ
    if g.kd != 0.0:
        de = e - st[prefix + "e_prev"]
        nxt[prefix + "e_prev"] = e
        if tf_s > 0.0:
            d = (tf_s * st[prefix + "D"] + g.kd * de) / (tf_s + period_s)
            nxt[prefix + "D"] = d
        else:
            d = g.kd * de / period_s
        out += d
    return out, nxt


def discrete_loop(
    gains: PidGains | CascadedGains,
    eta: float,
    rate_hz: float,
    delay_ticks: int,
    lag_s: float,
    *,
    derivative_filter_s: float = 0.0,
) -> DiscreteLoop:
    """The sampled closed loop of either architecture, as documented in this module's docstring."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate_hz = {rate_hz}: must be > 0")
    if delay_ticks < 0:
        raise ValueError(f"delay_ticks = {delay_ticks}: must be >= 0")
    if derivative_filter_s < 0.0:
        raise ValueError(f"derivative_filter_s = {derivative_filter_s}: must be >= 0")
    period = 1.0 / rate_hz
    ac, bu, bd = plant_continuous(eta, lag_s)
    ad, bud = zoh(ac, np.column_stack([bu, bd]), period)
    n_p = ac.shape[0]
    plant_names = ["theta", "omega", "tau"][:n_p]
    if isinstance(gains, CascadedGains):
        ctrl_names = ["outer." + n for n in _pid_terms(gains.outer, derivative_filter_s)]
        ctrl_names += ["inner." + n for n in _pid_terms(gains.inner, derivative_filter_s)]
    else:
        ctrl_names = _pid_terms(gains, derivative_filter_s)
    delay_names = [f"u_delay{i + 1}" for i in range(delay_ticks)]
    names = plant_names + ctrl_names + delay_names
    n = len(names)
    idx = {name: i for i, name in enumerate(names)}

    def command(x: FloatArray, r: float) -> tuple[float, dict[str, float]]:
        st = {name: float(x[idx[name]]) for name in ctrl_names}
        theta, omega = float(x[0]), float(x[1])
        if isinstance(gains, CascadedGains):
            rate_sp, nxt1 = _pid_step(gains.outer, r - theta, st, "outer.", period_s=period, tf_s=derivative_filter_s)
            u, nxt2 = _pid_step(gains.inner, rate_sp - omega, st, "inner.", period_s=period, tf_s=derivative_filter_s)
            return u, {**nxt1, **nxt2}
        return _pid_step(gains, r - theta, st, "", period_s=period, tf_s=derivative_filter_s)

    def step(x: FloatArray, r: float, d: float) -> FloatArray:
        u, ctrl_next = command(x, r)
        applied = float(x[idx[delay_names[-1]]]) if delay_ticks else u
        nx = np.zeros(n)
        nx[:n_p] = ad @ x[:n_p] + bud[:, 0] * applied + bud[:, 1] * d
        for name, v in ctrl_next.items():
            nx[idx[name]] = v
        if delay_ticks:
            nx[idx[delay_names[0]]] = u
            for i in range(1, delay_ticks):
                nx[idx[delay_names[i]]] = x[idx[delay_names[i - 1]]]
        return nx

    eye = np.eye(n)
    zero = np.zeros(n)
    a = np.column_stack([step(eye[:, j], 0.0, 0.0) for j in range(n)]) if n else np.zeros((0, 0))
    b_ref = step(zero, 1.0, 0.0)
    b_dist = step(zero, 0.0, 1.0)
    u0 = command(zero, 1.0)[0]
    c_u = np.array([command(eye[:, j], 0.0)[0] for j in range(n)])
    c_angle = eye[0].copy()
    c_rate = eye[1].copy()
    if lag_s > 0.0:
        c_tau = eye[2].copy()
    elif delay_ticks:
        c_tau = eye[idx[delay_names[-1]]].copy()
    else:
        c_tau = c_u.copy()  # no lag, no delay: the command acts at once (plus d_u_ref·r)
    return DiscreteLoop(a, b_ref, b_dist, c_angle, c_rate, c_u, u0, c_tau, period, tuple(names))


def sampled_verdict(loop: DiscreteLoop, target: StabilityTarget = DEFAULT_TARGET) -> Verdict:
    """Roots of ``det(zI - A)`` and the verdict: every mode decays at least ``target.min_decay_per_s`` and
    is damped at least ``target.min_damping`` (module docstring), whatever the loop rate."""
    rate = 1.0 / loop.period_s
    roots = tuple(complex(z) for z in np.linalg.eigvals(loop.a))
    coeffs = tuple(float(c) for c in np.real(np.poly(loop.a)))
    max_abs = max((abs(z) for z in roots), default=0.0)
    modes = [mode_decay_and_damping(z, rate) for z in roots]
    decay = min((d for d, _ in modes), default=math.inf)
    damping = min((z for _, z in modes), default=1.0)
    conds = (
        Condition(
            f"slowest mode decays >= {target.min_decay_per_s:g} /s (at {rate:g} Hz: |z| < {target.radius(rate):.6g})",
            decay,
            target.min_decay_per_s,
            bool(decay >= target.min_decay_per_s and max_abs < 1.0),
            op=">=",
        ),
        Condition(
            f"least damped mode's damping >= {target.min_damping:g}",
            damping,
            target.min_damping,
            bool(damping >= target.min_damping),
            op=">=",
        ),
    )
    stable = all(c.holds for c in conds)
    return Verdict("sampled", stable, conds, coeffs, roots, max_abs, target, rate, decay, damping)


def sampled(
    gains: PidGains | CascadedGains,
    eta: float,
    rate_hz: float,
    delay_ticks: int,
    lag_s: float,
    *,
    target: StabilityTarget = DEFAULT_TARGET,
    derivative_filter_s: float = 0.0,
) -> Verdict:
    """Sampled stability of either architecture at ``rate_hz`` with the delay and actuator lag."""
    loop = discrete_loop(gains, eta, rate_hz, delay_ticks, lag_s, derivative_filter_s=derivative_filter_s)
    return sampled_verdict(loop, target)


# the architecture-named spellings the CLI, docs and tests use
sampled_single = sampled
sampled_cascaded = sampled


# --- the start-up checks ---------------------------------------------------------------------------


def check_loop(
    gains: PidGains | CascadedGains,
    eta: float,
    rate_hz: float,
    delay_ticks: int,
    lag_s: float,
    *,
    target: StabilityTarget = DEFAULT_TARGET,
    derivative_filter_s: float = 0.0,
    loop_name: str = "loop",
) -> tuple[Verdict, Verdict]:
    """Both checks; returns (continuous, sampled) or raises StabilityError naming what failed."""
    routh: Callable[[], Verdict]
    if isinstance(gains, CascadedGains):
        routh = lambda: routh_cascaded(gains, eta)  # noqa: E731
        arch = "cascaded PI–PID"
    else:
        routh = lambda: routh_single(gains, eta)  # noqa: E731
        arch = "single-loop PID"
    cont = routh()
    loop = discrete_loop(gains, eta, rate_hz, delay_ticks, lag_s, derivative_filter_s=derivative_filter_s)
    samp = sampled_verdict(loop, target)
    problems: list[str] = []
    for c in cont.failures():
        problems.append(f"Routh–Hurwitz fails: {c}")
    if not samp.stable:
        bad = ", ".join(f"{_fmt_complex(z)} [{_fmt_mode(z, rate_hz)}]" for z in samp.offending_roots())
        problems.append(
            f"sampled at {rate_hz:g} Hz, delay {delay_ticks} tick(s), lag {lag_s:g} s: slowest mode decays at "
            f"{samp.decay_per_s:.4g} /s, least damping {samp.damping:.3g}; need {target.describe()} "
            f"(roots {bad})"
        )
    if problems:
        raise StabilityError(f"{loop_name} ({arch}, eta {eta:g}, gains {gains}) unstable: " + "; ".join(problems))
    return cont, samp


def check_cascaded(
    gains: CascadedGains,
    eta: float,
    rate_hz: float,
    delay_ticks: int,
    lag_s: float,
    *,
    target: StabilityTarget = DEFAULT_TARGET,
    loop_name: str = "yaw",
) -> tuple[Verdict, Verdict]:
    """Start-up check of a cascaded loop; raises StabilityError."""
    return check_loop(gains, eta, rate_hz, delay_ticks, lag_s, target=target, loop_name=loop_name)


def check_single(
    gains: PidGains,
    eta: float,
    rate_hz: float,
    delay_ticks: int,
    lag_s: float,
    *,
    target: StabilityTarget = DEFAULT_TARGET,
    loop_name: str = "yaw",
) -> tuple[Verdict, Verdict]:
    """Start-up check of a single-loop PID; raises StabilityError."""
    return check_loop(gains, eta, rate_hz, delay_ticks, lag_s, target=target, loop_name=loop_name)
