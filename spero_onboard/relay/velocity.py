"""Velocity by filtered differentiation: an alpha-beta filter on position (pure, time passed in)."""

from __future__ import annotations


class AlphaBetaVelocity:
    """x_pred = x + v·dt; r = z - x_pred; x = x_pred + alpha·r; v = v + beta·r/dt (per axis)."""

    def __init__(self, alpha: float, beta: float, settle_samples: int = 5) -> None:
        self._alpha = alpha
        self._beta = beta
        self._settle = settle_samples
        self.reset()

    def reset(self) -> None:
        self._x: tuple[float, float, float] | None = None
        self._v = (0.0, 0.0, 0.0)
        self._t_ns = 0
        self._n = 0

    def update(self, pos: tuple[float, float, float], t_ns: int) -> tuple[float, float, float] | None:
        """Feed one position; returns the velocity once settled, else None."""
        if self._x is None or t_ns <= self._t_ns:
            if self._x is None:
                self._x, self._t_ns, self._n = pos, t_ns, 1
            return self.velocity
        dt = (t_ns - self._t_ns) * 1e-9
        # per axis: xp = x + v·dt; r = z - xp; x = xp + alpha·r; v = v + beta·r/dt (written out: three bodies
        # per mocap datagram; tests/unit/test_core_fast_paths.py checks it against the loop, bit for bit)
        x0, x1, x2 = self._x
        v0, v1, v2 = self._v
        alpha, beta = self._alpha, self._beta
        xp0 = x0 + v0 * dt
        xp1 = x1 + v1 * dt
        xp2 = x2 + v2 * dt
        r0 = pos[0] - xp0
        r1 = pos[1] - xp1
        r2 = pos[2] - xp2
        self._x = (xp0 + alpha * r0, xp1 + alpha * r1, xp2 + alpha * r2)
        self._v = (v0 + beta * r0 / dt, v1 + beta * r1 / dt, v2 + beta * r2 / dt)
        self._t_ns = t_ns
        self._n += 1
        return self.velocity

    @property
    def velocity(self) -> tuple[float, float, float] | None:
        return self._v if self._n >= self._settle else None
