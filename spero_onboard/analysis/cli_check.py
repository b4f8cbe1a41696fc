"""``spero-onboard gains check [--config PATH]``: both stability checks of every loop (SPEC section 5).

Loops checked:

- CONFIGURED (their failure is exit 1): the yaw cascaded PI–PID the daemon flies (``[control]
  yaw_gains`` preset or ``yaw_gains_explicit``), and the project's other default sets: yaw single-loop
  PID, altitude single-loop and cascaded (eta = m).
- REFERENCE (reported, never exit 1): the paper's appendix sets on the yaw plant (eta = I_body), and
  the paper's yaw sets on the altitude plant (eta = m; SPEC section 5 notes the single loop fails there).

Each loop gets the continuous Routh–Hurwitz conditions (every inequality with both sides) and the
sampled closed loop at the configured ``loop_hz``, ``actuator_delay_ticks``, actuator lag
(``[physics] motor_time_constant_s``) against the margin in continuous-time terms (``stability_min_decay_per_s``,
``stability_min_damping``: the same at every rate), with the slowest mode's decay, the least damping and the
largest root magnitude.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

from spero_onboard.control.gains import (
    DEFAULT_ALT_CASCADED,
    DEFAULT_ALT_SINGLE,
    DEFAULT_YAW_SINGLE,
    PAPER_YAW_CASCADED,
    PAPER_YAW_SINGLE,
    PRESETS,
    CascadedGains,
    PidGains,
)
from spero_onboard.control.stability import (
    StabilityTarget,
    Verdict,
    discrete_loop,
    routh_cascaded,
    routh_single,
    sampled_verdict,
)
from spero_onboard.core.params import VehicleParams
from spero_onboard.errors import ConfigError


@dataclass(frozen=True, slots=True)
class LoopSettings:
    """What the sampled check needs from the configuration."""

    loop_hz: float
    delay_ticks: int
    lag_s: float
    target: StabilityTarget
    actuator_hz: float
    yaw_gains: CascadedGains
    yaw_source: str
    params: VehicleParams


@dataclass(frozen=True, slots=True)
class LoopSpec:
    name: str
    gains: PidGains | CascadedGains
    eta: float
    eta_label: str
    configured: bool


@dataclass(frozen=True, slots=True)
class LoopResult:
    spec: LoopSpec
    continuous: Verdict
    sampled: Verdict
    sampled_actuator_rate: Verdict | None

    @property
    def stable(self) -> bool:
        return self.continuous.stable and self.sampled.stable


def settings_from_config(path: str | None) -> LoopSettings:
    """The control settings: from ``path`` via the shared loader, or the defaults without a file."""
    from spero_onboard.control.config import ControlConfig

    if path is None:
        control, params = ControlConfig(), VehicleParams()
    else:
        from spero_onboard.config import load_config

        cfg = load_config(path)
        control, params = cfg.control, cfg.physics
    if control.yaw_gains_explicit:
        yaw = CascadedGains.from_flat(*control.yaw_gains_explicit)
        source = f"explicit yaw_gains_explicit = {list(control.yaw_gains_explicit)}"
    else:
        yaw = PRESETS[control.yaw_gains]
        source = f'preset yaw_gains = "{control.yaw_gains}"'
    return LoopSettings(
        loop_hz=control.loop_hz,
        delay_ticks=control.actuator_delay_ticks,
        lag_s=params.motor_time_constant_s,
        target=control.stability_target(),
        actuator_hz=control.actuator_hz,
        yaw_gains=yaw,
        yaw_source=source,
        params=params,
    )


def loops(s: LoopSettings) -> list[LoopSpec]:
    i_body, mass = s.params.i_body_z_kg_m2, s.params.mass_kg
    yaw_eta = f"I_body = {i_body:g} kg m^2"
    alt_eta = f"m = {mass:g} kg"
    return [
        LoopSpec(f"yaw, cascaded PI–PID (flown; {s.yaw_source})", s.yaw_gains, i_body, yaw_eta, True),
        LoopSpec("yaw, single-loop PID (default)", DEFAULT_YAW_SINGLE, i_body, yaw_eta, True),
        LoopSpec("altitude, cascaded PI–PID (default)", DEFAULT_ALT_CASCADED, mass, alt_eta, True),
        LoopSpec("altitude, single-loop PID (default)", DEFAULT_ALT_SINGLE, mass, alt_eta, True),
        LoopSpec("yaw, cascaded PI–PID (paper preset)", PAPER_YAW_CASCADED, i_body, yaw_eta, False),
        LoopSpec("yaw, single-loop PID (paper preset)", PAPER_YAW_SINGLE, i_body, yaw_eta, False),
        LoopSpec("altitude, cascaded PI–PID (paper's yaw set on eta = m)", PAPER_YAW_CASCADED, mass, alt_eta, False),
        LoopSpec("altitude, single-loop PID (paper's yaw set on eta = m)", PAPER_YAW_SINGLE, mass, alt_eta, False),
    ]


def check(spec: LoopSpec, s: LoopSettings) -> LoopResult:
    if isinstance(spec.gains, CascadedGains):
        cont = routh_cascaded(spec.gains, spec.eta)
    else:
        cont = routh_single(spec.gains, spec.eta)
    samp = sampled_verdict(discrete_loop(spec.gains, spec.eta, s.loop_hz, s.delay_ticks, s.lag_s), s.target)
    at_actuator = None
    if 0.0 < s.actuator_hz < s.loop_hz:
        # The actuator commands are decimated to actuator_hz: the same loop held that much longer.
        loop = discrete_loop(spec.gains, spec.eta, s.actuator_hz, s.delay_ticks, s.lag_s)
        at_actuator = sampled_verdict(loop, s.target)
    return LoopResult(spec, cont, samp, at_actuator)


def _gains_text(g: PidGains | CascadedGains) -> str:
    if isinstance(g, CascadedGains):
        return (
            f"outer PI kp1 {g.outer.kp:.6g}, ki1 {g.outer.ki:.6g} | "
            f"inner PID kp2 {g.inner.kp:.6g}, ki2 {g.inner.ki:.6g}, kd2 {g.inner.kd:.6g}"
        )
    return f"PID kp {g.kp:.6g}, ki {g.ki:.6g}, kd {g.kd:.6g}"


def _indent(text: str) -> str:
    return "\n".join("    " + line for line in text.splitlines())


def report(result: LoopResult, s: LoopSettings) -> str:
    spec = result.spec
    role = "configured" if spec.configured else "reference, not an exit-1"
    lines = [
        f"== {spec.name} [{role}] ==",
        f"  eta = {spec.eta_label}",
        f"  gains: {_gains_text(spec.gains)}",
        "  continuous, Routh–Hurwitz (the paper's analysis):",
        _indent(result.continuous.describe()),
        f"  sampled at {s.loop_hz:g} Hz, delay {s.delay_ticks} tick(s), actuator lag {s.lag_s:g} s; "
        f"{s.target.describe()}:",
        _indent(result.sampled.describe()),
    ]
    if result.sampled_actuator_rate is not None:
        v = result.sampled_actuator_rate
        lines.append(
            f"  note: actuator commands go out at {s.actuator_hz:g} Hz; sampled at that rate the slowest mode "
            f"decays at {v.decay_per_s:.4g} /s, damping {v.damping:.3g} ({'passes' if v.stable else 'FAILS'}; "
            "informational)"
        )
    lines.append(f"  verdict: {'STABLE' if result.stable else 'UNSTABLE'}")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="PATH", help="the daemon's TOML config (default: built-in defaults)")


def run(args: argparse.Namespace) -> int:
    try:
        s = settings_from_config(args.config)
    except ConfigError as exc:
        print(f"gains check: {exc}", file=sys.stderr)
        return 2
    results = [check(spec, s) for spec in loops(s)]
    for r in results:
        print(report(r, s))
        print()
    print("summary:")
    for r in results:
        role = "configured" if r.spec.configured else "reference "
        print(
            f"  {'STABLE  ' if r.stable else 'UNSTABLE'}  {role}  "
            f"RH {'ok  ' if r.continuous.stable else 'FAIL'}  decay {r.sampled.decay_per_s:8.4g} /s  "
            f"damping {r.sampled.damping:6.3f}  {r.spec.name}"
        )
    failed = [r for r in results if r.spec.configured and not r.stable]
    if failed:
        print(f"{len(failed)} configured loop(s) unstable: " + "; ".join(r.spec.name for r in failed))
        return 1
    print("all configured loops stable")
    return 0
