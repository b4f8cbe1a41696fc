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
        xs = []
        vs = []
        for i in range(3):
            xp = self._x[i] + self._v[i] * dt
            r = pos[i] - xp
            xs.append(xp + self._alpha * r)
            vs.append(self._v[i] + self._beta * r / dt)
        self._x = (xs[0], xs[1], xs[2])
        self._v = (vs[0], vs[1], vs[2])
        self._t_ns = t_ns
        self._n += 1
        return self.velocity

    @property
    def velocity(self) -> tuple[float, float, float] | None:
        return self._v if self._n >= self._settle else None
