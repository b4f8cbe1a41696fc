"""Fuzz target: the lockstep tick datagram and mocap arrival mark (spero_onboard/app/lockstep.py), which answers
None for anything that is neither and never raises."""

from __future__ import annotations

from spero_onboard.app.lockstep import (
    TickRequest,
    encode_ack,
    encode_arrival,
    encode_counted_ack,
    encode_done,
    encode_early_arrival,
    encode_tick,
    parse_tick,
)
from tests.fuzz.harness import FuzzTarget


def _seeds() -> list[bytes]:
    return [encode_tick(0, 0), encode_tick(10_000_000, 1), encode_tick(2**63, 2**32 - 1), encode_done(5, 5),
            encode_arrival(3_000_000, 7), encode_ack(3_000_000, 7), encode_early_arrival(3_000_000, 8),
            encode_counted_ack(3_000_000, 8, (1, 1))]  # fmt: skip


def _check(_data: bytes, result: object) -> str | None:
    if result is not None and not isinstance(result, TickRequest):
        return f"parse_tick answered {type(result).__name__}"
    return None


TARGETS = [FuzzTarget("lockstep-tick", _seeds, parse_tick, allowed=(), check=_check, max_len=64)]
