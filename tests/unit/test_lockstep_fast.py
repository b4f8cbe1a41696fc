"""``parse_tick``'s magic lookup (app/lockstep.py ``_KINDS``) against the compares it replaces, kept verbatim:
the same request (or None) for every datagram, over random bytes, every magic with random bodies, cut and
lengthened datagrams and near-miss magics."""

from __future__ import annotations

import asyncio
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.app.daemon import Daemon
from spero_onboard.app.lockstep import (
    ACK_MAGIC,
    ARRIVAL_MAGIC,
    COUNTED_ACK_MAGIC,
    DATAGRAM_LEN,
    DONE_MAGIC,
    EARLY_ARRIVAL_MAGIC,
    TICK_MAGIC,
    TickRequest,
    parse_tick,
)
from spero_onboard.config import parse_config

_BODY = struct.Struct("<QI")


def _reference_parse_tick(data: bytes) -> TickRequest | None:
    """``parse_tick`` before the lookup (verbatim)."""
    if len(data) != DATAGRAM_LEN:
        return None
    magic = data[: len(TICK_MAGIC)]
    if magic not in (TICK_MAGIC, ARRIVAL_MAGIC, EARLY_ARRIVAL_MAGIC):
        return None
    t_ns, seq = _BODY.unpack_from(data, len(TICK_MAGIC))
    early = magic == EARLY_ARRIVAL_MAGIC
    return TickRequest(t_ns, seq, early or magic == ARRIVAL_MAGIC, early)


_MAGICS = [TICK_MAGIC, ARRIVAL_MAGIC, EARLY_ARRIVAL_MAGIC, DONE_MAGIC, ACK_MAGIC, COUNTED_ACK_MAGIC, b"sptk", b"SPT"]
_datagrams = st.one_of(
    st.binary(max_size=24),
    st.tuples(
        st.sampled_from(_MAGICS),
        st.integers(0, 2**64 - 1),
        st.integers(0, 2**32 - 1),
        st.integers(-3, 3),  # bytes cut (< 0) or added (> 0)
    ).map(lambda m: (m[0] + _BODY.pack(m[1], m[2]) + b"\x00" * max(0, m[3]))[: len(m[0]) + 12 + min(0, m[3])]),
)


@settings(max_examples=500, deadline=None)
@given(_datagrams)
def test_parse_tick_is_the_compares(data: bytes) -> None:
    got, want = parse_tick(data), _reference_parse_tick(data)
    assert got == want
    if want is not None:
        assert (type(got.arrival), type(got.counted)) == (bool, bool)  # type: ignore[union-attr]


def test_each_magic_gives_its_kind() -> None:
    body = _BODY.pack(123, 4)
    assert parse_tick(TICK_MAGIC + body) == TickRequest(123, 4, False, False)
    assert parse_tick(ARRIVAL_MAGIC + body) == TickRequest(123, 4, True, False)
    assert parse_tick(EARLY_ARRIVAL_MAGIC + body) == TickRequest(123, 4, True, True)
    assert parse_tick(DONE_MAGIC + body) is None


# --- Daemon._lockstep_loop's repeat test (``req == last_tick`` written out) --------------------------------
class _ScriptedPort:
    """A LockstepPort that hands out scripted requests, then None (the loop then asks _should_stop: yes)."""

    def __init__(self, reqs: list[TickRequest]) -> None:
        self.reqs = list(reqs)
        self.answered: list[TickRequest] = []
        self.repeats = 0
        self.backwards = 0

    async def next_tick(self, timeout_s: float) -> tuple[TickRequest, tuple[str, int]] | None:
        return (self.reqs.pop(0), ("127.0.0.1", 1)) if self.reqs else None

    def done(self, req: TickRequest, addr: tuple[str, int], sent: tuple[int, int] = (0, 0)) -> None:
        self.answered.append(req)

    def pending(self) -> bool:
        return False


def _reference_loop(reqs: list[TickRequest]) -> tuple[list[tuple[str, int]], int, int]:
    """What the loop does with each request, with the dataclass ``==`` as the repeat test."""
    did: list[tuple[str, int]] = []
    clock, last, repeats, backwards = 0, None, 0, 0
    for req in reqs:
        if req == last:
            repeats += 1
        elif req.t_ns < clock:
            backwards += 1
        elif req.arrival:
            clock = req.t_ns
            did.append(("arrival", req.t_ns))
        else:
            clock = req.t_ns
            did.append(("tick", req.t_ns))
            last = req
    return did, repeats, backwards


_requests = st.lists(
    st.builds(TickRequest, st.integers(0, 4), st.integers(0, 2), st.booleans(), st.booleans()), max_size=25
)


class _Loop(Daemon):
    """The daemon with its tick, its mocap read and its stop test stubbed: the loop's own decisions, recorded."""

    did: list[tuple[str, int]]
    script: _ScriptedPort

    def _one_tick(self, now_ns: int) -> None:
        self.did.append(("tick", now_ns))

    def _mocap_readable(self) -> None:
        self.did.append(("arrival", self.clock.monotonic_ns()))

    def _should_stop(self) -> bool:
        return not self.script.reqs


@settings(max_examples=150, deadline=None)
@given(_requests)
def test_the_loop_answers_a_repeat_exactly_when_it_equals_the_last_tick(reqs: list[TickRequest]) -> None:
    cfg = parse_config(
        {
            "mocap": {"body": "SPERO", "listen": "127.0.0.1:51001"},
            "fc1": {"url": "udpout:127.0.0.1:14561", "system_id": 1},
            "fc2": {"url": "udpout:127.0.0.1:14562", "system_id": 2},
            "daemon": {"settle_s": 0.0},
            "sim": {"lockstep": "127.0.0.1:45999"},  # a ManualClock
        },
        "test",
    )
    d = _Loop(cfg)
    d.did, d.script = [], _ScriptedPort(reqs)
    asyncio.run(d._lockstep_loop(d.script))  # type: ignore[arg-type]  # the scripted stand-in
    assert (d.did, d.script.repeats, d.script.backwards) == _reference_loop(reqs)
    assert d.script.answered == reqs  # every request answered once, repeats too
