"""The zenoh source with real zenoh sessions on loopback (multicast scouting off, explicit tcp endpoints)."""

from __future__ import annotations

import json
import queue
import time

import pytest
import zenoh

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.zenoh_source import ZenohSource
from spero_onboard.relay import MocapRelay
from tests.conftest import free_tcp_port

pytestmark = pytest.mark.integration


def peer(listen: list[str] | None = None, connect: list[str] | None = None) -> zenoh.Session:
    conf = zenoh.Config.from_json5(json.dumps({"mode": "peer", "scouting": {"multicast": {"enabled": False}}}))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    return zenoh.open(conf)


def pose(k: int, body: str = "SPERO") -> bytes:
    return json.dumps({"body": body, "frame": k, "pos_m": [1.0, 2.0, 1.5], "q_wxyz": [1.0, 0.0, 0.0, 0.0]}).encode()


def drain(source: ZenohSource, want: int, now_ns: int, deadline_s: float = 5.0) -> list[object]:
    """Poll until ``want`` samples came (zenoh delivers on its own thread); bounded by a wall deadline."""
    got: list[object] = []
    end = time.monotonic() + deadline_s
    while len(got) < want and time.monotonic() < end:
        try:
            item = source._queue.get(timeout=0.1)  # block on the hand-over queue, not a sleep
        except queue.Empty:
            continue
        source._queue.put(item)
        got += source.poll(now_ns)
    return got


def test_zenoh_source_receives_poses_and_counts_bad_payloads() -> None:
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    cfg = MocapConfig(body="SPERO", source="zenoh", zenoh_key_expr="spero/test/mocap/**", zenoh_listen=(ep,))
    with ZenohSource(cfg) as source:
        pub_session = peer(connect=[ep])
        try:
            pub = pub_session.declare_publisher("spero/test/mocap/SPERO")
            # the subscription must have propagated: publish until the first sample lands
            end = time.monotonic() + 10.0
            first = []
            k = 0
            while not first and time.monotonic() < end:
                pub.put(pose(k))
                k += 1
                try:
                    item = source._queue.get(timeout=0.2)
                except queue.Empty:
                    continue
                source._queue.put(item)
                first = source.poll(0)
            assert first, "zenoh sample did not arrive"
            pub.put(b"not json")
            pub.put(json.dumps({"body": "SPERO", "frame": 1, "pos_m": [1, 2]}).encode())
            pub.put(json.dumps([json.loads(pose(k + 10)), json.loads(pose(k + 10, "SPERO_rotor"))]).encode())
            got = drain(source, 2, 50_000_000)
            assert [s.body for s in got] == ["SPERO", "SPERO_rotor"]  # type: ignore[attr-defined]
            assert source.counters()["decode_error"] == 2
            relay = MocapRelay(cfg)
            out = relay.ingest(got, 50_000_000)  # type: ignore[arg-type]
            assert len(out) == 1
            assert out[0].pos_ned_m == pytest.approx((1.0, -2.0, -1.5))
        finally:
            pub_session.close()
