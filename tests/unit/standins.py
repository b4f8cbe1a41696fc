"""Stand-ins shared by the unit tests (each says what real part it replaces)."""

from __future__ import annotations

from spero_onboard.mocap.types import MocapSample


class QueueMocap:
    """Stand-in MocapSource (for a UDP/NatNet/zenoh source): what the test queues comes out on the next poll."""

    def __init__(self) -> None:
        self.queue: list[MocapSample] = []

    def fileno(self) -> int | None:
        return None

    def poll(self, now_ns: int) -> list[MocapSample]:
        out, self.queue = self.queue, []
        return out

    def close(self) -> None:
        return None

    def counters(self) -> dict[str, int]:
        return {}
