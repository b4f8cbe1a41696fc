"""``FcPort.tx_count()`` (the lockstep loop's SPAC counts, ``Daemon._fc_tx``) against what it replaces,
``int(port.counters().get("tx", 0))``, for every in-process FcPort: the closed port, the replay port and the tests'
FakePort, over random sequences of sends (the real UDP port: tests/integration/test_links_tx_count.py)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from types import SimpleNamespace
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.app.daemon import Daemon
from spero_onboard.links.port import ClosedPort
from spero_onboard.logs.replay import ReplayFcPort, _Feed
from tests.unit.test_links_support import FakePort

_OPS = st.lists(st.sampled_from(["send", "send_fields", "take"]), max_size=30)


def _old_tx(port: Any) -> int:
    """What ``Daemon._fc_tx`` read before ``tx_count`` (kept verbatim)."""
    return int(port.counters().get("tx", 0))


def _apply(port: Any, op: str, t_ns: int) -> None:
    if op == "send":
        port.send(port.mav.heartbeat_encode(18, 8, 0, 3, 4), t_ns)
    elif op == "send_fields":
        port.send_fields("named_value_float", (t_ns & 0xFFFFFFFF, b"x", 1.5), t_ns)
    elif hasattr(port, "take"):  # FakePort: taken messages leave its record (and its counters' "tx")
        port.take("HEARTBEAT")


def _ports() -> list[Any]:
    return [ClosedPort("fc1"), ReplayFcPort("fc2", 2, _Feed()), FakePort(1)]


@settings(max_examples=40, deadline=None)
@given(_OPS)
def test_tx_count_is_the_counters_tx(ops: list[str]) -> None:
    ports = _ports()
    for port in ports:
        assert port.tx_count() == _old_tx(port)
    for i, op in enumerate(ops):
        for port in ports:
            _apply(port, op, 1_000 * i)
            assert port.tx_count() == _old_tx(port)
            assert type(port.tx_count()) is int
    fake = ports[2]
    assert fake.tx_count() == len(fake.sent)  # a plausible bug (a count never decremented by take) fails here


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.sampled_from(["send", "send_fields"])), max_size=12))
def test_fc_tx_reads_both_links_like_the_counters(ops: list[tuple[bool, str]]) -> None:
    fc1, fc2 = FakePort(1), FakePort(2)
    daemon: Any = SimpleNamespace(core=SimpleNamespace(fc1=SimpleNamespace(port=fc1), fc2=SimpleNamespace(port=fc2)))
    for i, (first, op) in enumerate(ops):
        _apply(fc1 if first else fc2, op, i)
        assert Daemon._fc_tx(daemon) == (_old_tx(fc1), _old_tx(fc2))
