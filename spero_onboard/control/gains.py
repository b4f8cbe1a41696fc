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
# PLACEHOLDER, hand-checked (stable by Routh–Hurwitz and sampled at 100 Hz, 1 tick delay, 0.04 s lag,
# margin 0.02, eta = 0.0345; found by a coarse grid). To be replaced by the output of `spero-onboard gains tune`.
DEFAULT_YAW_CASCADED = CascadedGains(PidGains(5.0, 10.0), PidGains(0.6, 1.2, 0.003))  # max |z| 0.973
DEFAULT_YAW_SINGLE = PidGains(2.0, 4.0, 0.3)  # max |z| 0.976

DEFAULT_ALT_CASCADED = CascadedGains(PidGains(20.4, 55.2), PidGains(20.96, 94.97, 1.706))
DEFAULT_ALT_SINGLE = PidGains(43.65, 49.27, 15.48)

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
