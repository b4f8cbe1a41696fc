"""The small protocols the FC links implement (the real pymavlink edge, the tests' stand-ins, the sim)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, Protocol


class FrameLog(Protocol):
    """Called for every MAVLink frame in and out (the tlog writer implements it; logs/ is built elsewhere).

    ``direction`` is "in" or "out", ``link`` "fc1" / "fc2", ``t_ns`` the daemon clock, ``raw`` the frame's bytes.
    """

    def record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None: ...


class NullFrameLog:
    """A FrameLog that keeps nothing (no logs configured)."""

    def record(self, direction: str, link: str, t_ns: int, raw: bytes) -> None:
        return None


class FcPort(Protocol):
    """One FC's MAVLink link: non-blocking reads and writes of decoded pymavlink messages.

    ``mav`` is the pymavlink ``MAVLink`` encoder of this link (source system = the FC's id, component 191):
    callers build messages with ``mav.<name>_encode(...)`` and hand them to ``send``, or hand the encode's
    fields to ``send_fields`` (the same frame; the real edge packs it without the message object).
    """

    @property
    def mav(self) -> Any: ...

    def drain(self, now_ns: int) -> list[Any]:
        """Every message available now (never blocks; bad frames are counted, not returned)."""
        ...

    def send(self, msg: Any, now_ns: int) -> None: ...

    def send_fields(self, name: str, fields: tuple[Any, ...], now_ns: int) -> None:
        """``send(mav.<name>_encode(*fields), now_ns)``; ``name`` lower case ("named_value_float")."""
        ...

    def counters(self) -> Mapping[str, int]: ...

    def tx_count(self) -> int:
        """``int(counters().get("tx", 0))`` without the copy of the counters (the lockstep loop's SPAC counts
        read it twice an arrival)."""
        ...

    def close(self) -> None: ...


class ClosedPort:
    """An FC link that is not open (before the first connect, after a failure, between reconnects): nothing
    in, sends dropped and counted. Implements ``FcPort``."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.dropped = 0
        os.environ["MAVLINK20"] = "1"
        from pymavlink.dialects.v20 import common  # imported after MAVLINK20 is set

        self._mav = common.MAVLink(None, srcSystem=0, srcComponent=191)

    @property
    def mav(self) -> object:
        return self._mav

    def drain(self, now_ns: int) -> list[object]:
        return []

    def send(self, msg: object, now_ns: int) -> None:
        self.dropped += 1

    def send_fields(self, name: str, fields: tuple[Any, ...], now_ns: int) -> None:
        self.dropped += 1

    def counters(self) -> dict[str, int]:
        return {"dropped_closed": self.dropped}

    def tx_count(self) -> int:
        return 0  # counters() has no "tx": nothing is sent

    def close(self) -> None:
        return None
