"""Time is passed in, never read inside the core. These are the clocks the edges use."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """A monotonic clock in nanoseconds. The daemon stamps ``time_usec`` and answers TIMESYNC on it."""

    def monotonic_ns(self) -> int: ...


class SystemClock:
    """The machine's monotonic clock (real flights, real-time sim)."""

    def monotonic_ns(self) -> int:
        return time.monotonic_ns()


class ManualClock:
    """A clock that moves only when told to: tests and the sim's lockstep."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = start_ns

    def monotonic_ns(self) -> int:
        return self._now_ns

    def set_ns(self, now_ns: int) -> None:
        if now_ns < self._now_ns:
            raise ValueError(f"clock may not run backwards: {now_ns} < {self._now_ns}")
        self._now_ns = now_ns

    def advance_s(self, dt_s: float) -> None:
        self.set_ns(self._now_ns + round(dt_s * 1e9))
