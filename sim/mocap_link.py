"""What happens to the mocap datagrams between the mocap PC and the Pi's socket.

The world hands each mocap frame's datagrams to a ``MocapLink`` at their capture time; the link decides
when each one reaches the daemon's socket (its arrival time, simulated seconds), or that it never does.
The lockstep runner delivers every arrival to the daemon at its own arrival time, so the daemon stamps
and relays each datagram as the rig's daemon would (docs/ARCHITECTURE.md, "Lockstep").

``IdealMocapLink`` is the ``ideal`` profile's link: no latency, no loss, every datagram arrives at its
capture time. The ``room`` profile's link (WiFi latency, jitter, bunching, loss, outages) implements the
same protocol.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from typing import Protocol


class MocapLink(Protocol):
    def send(self, t_capture_s: float, datagrams: Sequence[bytes]) -> None:
        """The datagrams of one frame leave the mocap PC at ``t_capture_s`` (non-decreasing from call to call)."""
        ...

    def arrivals_until(self, t_s: float) -> list[tuple[float, bytes]]:
        """Every datagram that reaches the daemon at or before ``t_s``, removed from the link, as
        ``(arrival time, datagram)`` in arrival order (datagrams of equal arrival time in the order sent)."""
        ...

    def counters(self) -> Mapping[str, int]:
        """``sent``, ``delivered``, ``dropped`` and whatever else the link counts."""
        ...


class IdealMocapLink:
    """No latency, no loss: each datagram arrives at its capture time."""

    def __init__(self) -> None:
        self._queue: deque[tuple[float, bytes]] = deque()
        self._counters = {"sent": 0, "delivered": 0, "dropped": 0}

    def send(self, t_capture_s: float, datagrams: Sequence[bytes]) -> None:
        for d in datagrams:
            self._queue.append((t_capture_s, d))
        self._counters["sent"] += len(datagrams)

    def arrivals_until(self, t_s: float) -> list[tuple[float, bytes]]:
        return pop_arrivals(self._queue, self._counters, t_s)

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)


def pop_arrivals(queue: deque[tuple[float, bytes]], counters: dict[str, int], t_s: float) -> list[tuple[float, bytes]]:
    """``MocapLink.arrivals_until`` over a queue of ``(arrival time, datagram)`` kept in arrival order: what
    has arrived by ``t_s`` (1e-12 s of float slack), removed, and counted as ``delivered``."""
    out: list[tuple[float, bytes]] = []
    while queue and queue[0][0] <= t_s + 1e-12:
        out.append(queue.popleft())
    counters["delivered"] += len(out)
    return out
