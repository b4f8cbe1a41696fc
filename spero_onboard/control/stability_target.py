"""The sampled stability check's margin in continuous-time terms (control/stability.py, its module docstring):
every mode of the closed loop decays at least ``min_decay_per_s`` and is damped at least ``min_damping``, the
same at every loop rate. Pure and without numpy: the config (``ControlConfig.stability_target``) and the
start-up cache (control/stability_cache.py) use it on the daemon's run path."""

from __future__ import annotations

import math
from dataclasses import dataclass

DEFAULT_MIN_DECAY_PER_S = 2.0
DEFAULT_MIN_DAMPING = 0.1


@dataclass(frozen=True, slots=True)
class StabilityTarget:
    """The sampled check's margin in continuous-time terms (module docstring): every mode of the closed loop
    decays at least ``min_decay_per_s`` (1/s) and is damped at least ``min_damping``."""

    min_decay_per_s: float = DEFAULT_MIN_DECAY_PER_S
    min_damping: float = DEFAULT_MIN_DAMPING

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_decay_per_s) and self.min_decay_per_s >= 0.0):
            raise ValueError(f"min_decay_per_s = {self.min_decay_per_s}: must be finite and >= 0")
        if not 0.0 <= self.min_damping < 1.0:
            raise ValueError(f"min_damping = {self.min_damping}: must be in [0, 1)")

    def radius(self, rate_hz: float) -> float:
        """The decay target mapped to the z-plane at ``rate_hz``: ``|z| < exp(-σ/rate)``."""
        return math.exp(-self.min_decay_per_s / rate_hz)

    def settling_s(self) -> float:
        """The 2 % settling time of the slowest mode allowed (``ln 50 / σ``); inf for σ = 0."""
        return math.log(50.0) / self.min_decay_per_s if self.min_decay_per_s > 0.0 else math.inf

    def describe(self) -> str:
        return (
            f"every mode decays >= {self.min_decay_per_s:g} /s (settles within {self.settling_s():.3g} s), "
            f"damping >= {self.min_damping:g}"
        )


DEFAULT_TARGET = StabilityTarget()
UNIT_CIRCLE = StabilityTarget(0.0, 0.0)  # plain stability, |z| < 1 (figures, tests)
