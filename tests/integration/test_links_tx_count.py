"""``MavlinkPort.tx_count()`` against ``int(counters().get("tx", 0))`` (what ``Daemon._fc_tx`` read before) on a
real loopback link, over random sends, field sends and failing sends (an OSError: counted as a send error, not
sent)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.links.mavlink_port import MavlinkPort
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration


class _Failing:
    def send(self, mav: Any, msg: Any) -> bytes:
        raise OSError("no buffer space")

    def send_fields(self, mav: Any, name: str, fields: tuple[Any, ...]) -> bytes:
        raise OSError("no buffer space")


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["send", "send_fields"]), st.booleans()), max_size=20))
def test_tx_count_is_the_counters_tx(ops: list[tuple[str, bool]]) -> None:
    with MavlinkPort("fc1", f"udpout:127.0.0.1:{free_udp_port()}", 1) as p:
        good = p._sender
        assert p.tx_count() == int(p.counters().get("tx", 0)) == 0
        for i, (op, fail) in enumerate(ops):
            p._sender = _Failing() if fail else good
            if op == "send":
                p.send(p.mav.heartbeat_encode(18, 8, 0, 3, 4), i)
            else:
                p.send_fields("named_value_float", (i, b"x", 1.5), i)
            assert p.tx_count() == int(p.counters().get("tx", 0))
        assert p.tx_count() == sum(not fail for _, fail in ops)
        assert p.counters()["send_errors"] == sum(fail for _, fail in ops)
