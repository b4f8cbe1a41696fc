"""``parse_tick``'s magic lookup (app/lockstep.py ``_KINDS``) against the compares it replaces, kept verbatim:
the same request (or None) for every datagram, over random bytes, every magic with random bodies, cut and
lengthened datagrams and near-miss magics."""

from __future__ import annotations

import struct

from hypothesis import given, settings
from hypothesis import strategies as st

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
