"""``FcSession.link_up`` (written out: ~8 calls a tick) against the call it replaces,
``session.telemetry.link_up(now_ns, session.heartbeat_timeout_s)``: the same answer for heartbeats heard through
the session at random times, random timeouts (the boundary included: "within" is <=) and no heartbeat at all."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.links.session import FcSession
from tests.unit.test_links_support import Board, FakePort

_NS = st.integers(min_value=0, max_value=10**12)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(_NS, max_size=3),  # when heartbeats arrive
    st.floats(min_value=0.0, max_value=5.0, allow_nan=False),
    st.lists(st.integers(min_value=-(10**10), max_value=10**10), min_size=1, max_size=8),  # now, relative
)
def test_link_up_is_the_telemetry_link_up(heard: list[int], timeout_s: float, offsets: list[int]) -> None:
    port, board = FakePort(1), Board(1)
    s = FcSession("fc1", port, 1, heartbeat_timeout_s=timeout_s)
    last = 0
    for t_ns in sorted(heard):
        port.inject(board.heartbeat())
        s.poll(t_ns)
        last = t_ns
    nows = [last + d for d in offsets] + [last + round(timeout_s * 1e9), last + round(timeout_s * 1e9) + 1]
    for now in nows:
        assert s.link_up(now) is s.telemetry.link_up(now, timeout_s)
    assert s.link_up(last) is bool(heard)  # up right after a heartbeat, never without one
