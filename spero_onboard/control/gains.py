"""Controller gains: the paper's appendix sets and the defaults the daemon flies (SPEC section 5).

The plant seen by both architectures (after the ``d_yaw`` / ``d_alt`` feedforward) is 1/(eta s^2),
eta = I_body (yaw, N m in, rad out) or m (altitude, N in, m out).

- Single loop: one PID ``C1(s) = kp + ki/s + kd s`` on the angle (or altitude) error, output torque.
- Cascaded: an outer PI ``C1(s) = kp1 + ki1/s`` on the angle error producing a RATE setpoint, and an
  inner PID ``C2(s) = kp2 + ki2/s + kd2 s`` on the rate error producing torque (or force).

How the gains are turned into a discrete controller (the integral and derivative forms) is documented
once, in :mod:`spero_onboard.control.stability`; the flight controller implements that form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class PidGains:
    """``u = kp e + ki ∫e dt + kd de/dt``. Units follow the loop: torque per rad (yaw) and so on."""

    kp: float
    ki: float
    kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"PidGains.{name} = {v!r}: gains must be finite and >= 0")

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.kp, self.ki, self.kd)


@dataclass(frozen=True, slots=True)
class CascadedGains:
    """Outer PI on the angle (``outer.kd`` must be 0: the paper drops it for noise) producing a rate
    setpoint; inner PID on the rate producing torque (yaw) or force (altitude)."""

    outer: PidGains
    inner: PidGains

    def __post_init__(self) -> None:
        if self.outer.kd != 0.0:
            raise ValueError(f"CascadedGains.outer.kd = {self.outer.kd}: the outer loop is a PI (kd must be 0)")

    @classmethod
    def from_flat(cls, kp1: float, ki1: float, kp2: float, ki2: float, kd2: float) -> CascadedGains:
        """From the paper's order (kp1, ki1, kp2, ki2, kd2), also the config's ``yaw_gains_explicit``."""
        return cls(PidGains(kp1, ki1), PidGains(kp2, ki2, kd2))

    def as_flat(self) -> tuple[float, float, float, float, float]:
        """(kp1, ki1, kp2, ki2, kd2), the paper's order."""
        return (self.outer.kp, self.outer.ki, self.inner.kp, self.inner.ki, self.inner.kd)


# --- the paper's appendix (yaw; eta = I_body) --------------------------------------------------------
PAPER_YAW_SINGLE = PidGains(0.004, 0.010, 0.561)
PAPER_YAW_CASCADED = CascadedGains(PidGains(13.1, 0.002), PidGains(13.6, 0.036, 1.37e-5))

# --- the defaults the daemon flies ------------------------------------------------------------------
# Tuned by this project's optimiser for the default loop: 100 Hz, one tick of delay, counterbalance motor
# lag 0.04 s, the stability target "every mode decays >= 2 /s, damping >= 0.1" (control/stability.py; the
# optimiser aims 0.5 /s and 0.01 inside it), Case I, unit step, J = IAE + lambda·∫u^2 over 1 s, lambda 0.1
# for yaw, 0.1·(I_body/m)^2 for altitude (docs/gains.md). Each set is exactly what the command beside it
# prints on its "gains:" line (4 significant digits; seeded: --seed 1 is the default, so the same command
# gives the same gains; tests/unit/test_gains_provenance.py runs all four and compares). J as printed:
#   spero-onboard gains tune                                -> J 0.37736 (IAE 0.286024, ∫u^2 0.913354)
DEFAULT_YAW_CASCADED = CascadedGains(PidGains(4.111, 8.487), PidGains(0.6682, 1.634, 0.005417))
#   spero-onboard gains tune --arch single                  -> J 0.741467 (IAE 0.344021, ∫u^2 3.97446)
DEFAULT_YAW_SINGLE = PidGains(0.4937, 0.5034, 0.1911)
# Altitude (eta = m): analysis only; FC2's PX4 controller holds altitude in flight (SPEC section 5).
#   spero-onboard gains tune --loop altitude                -> J 0.35721 (IAE 0.305041, ∫u^2 3259.5)
DEFAULT_ALT_CASCADED = CascadedGains(PidGains(3.898, 6.118), PidGains(40.41, 65.58, 0.0005462))
#   spero-onboard gains tune --loop altitude --arch single  -> J 0.702249 (IAE 0.331429, ∫u^2 23168.4)
DEFAULT_ALT_SINGLE = PidGains(32.47, 25.61, 14.67)

#: the command each default cites (tests/unit/test_gains_provenance.py reproduces them)
DEFAULT_COMMANDS: dict[str, tuple[str, ...]] = {
    "DEFAULT_YAW_CASCADED": (),
    "DEFAULT_YAW_SINGLE": ("--arch", "single"),
    "DEFAULT_ALT_CASCADED": ("--loop", "altitude"),
    "DEFAULT_ALT_SINGLE": ("--loop", "altitude", "--arch", "single"),
}

PRESETS: dict[str, CascadedGains] = {
    "paper": PAPER_YAW_CASCADED,
    "default": DEFAULT_YAW_CASCADED,
}
"""Yaw cascaded presets by the config's name (``[control] yaw_gains``)."""

SINGLE_PRESETS: dict[str, PidGains] = {
    "paper": PAPER_YAW_SINGLE,
    "default": DEFAULT_YAW_SINGLE,
}
"""Yaw single-loop presets (for comparison and the check; the daemon flies the cascaded loop)."""
