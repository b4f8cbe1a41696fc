"""NatNet over loopback unicast: sim/natnet.py serves, NatNetSource connects, learns names from the model
definitions, and its samples go through MocapRelay to ODOMETRY."""

from __future__ import annotations

import math
import select

import pytest

from sim.natnet import NAT_CONNECT, NAT_KEEPALIVE, NAT_REQUEST_MODELDEF, NatNetBody, NatNetServer
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.natnet_source import NatNetSource
from spero_onboard.mocap.source import open_source
from spero_onboard.relay import MocapRelay

pytestmark = pytest.mark.integration

S = 1_000_000_000
H = math.sqrt(0.5)


def wait_readable(fds: list[int]) -> None:
    r, _, _ = select.select(fds, [], [], 2.0)
    assert r, "nothing arrived on loopback"


def serve_until(server: NatNetServer, n: int) -> None:
    got = 0
    while got < n:
        wait_readable([server.sock.fileno()])
        got += server.serve()


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_natnet_unicast_handshake_names_and_relay(version: tuple[int, int]) -> None:
    with NatNetServer(version=version) as server:
        server.bodies = [
            NatNetBody(1, "wand", (0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
            NatNetBody(7, "SPERO", (1.0, 1.5, -2.0), (0.0, H, 0.0, H)),  # Y-up wire: 90 deg about Motive's y (up)
        ]
        cfg = MocapConfig(body="SPERO", source="natnet", listen=f"127.0.0.1:{server.port}", natnet_local="127.0.0.1")
        source = open_source(cfg)
        assert isinstance(source, NatNetSource)
        with source:
            relay = MocapRelay(cfg)
            serve_until(server, 1)  # NAT_CONNECT
            assert server.requests == [NAT_CONNECT]
            wait_readable(source.filenos())
            assert source.poll(0) == []  # server info arrives; the model definitions are asked for
            assert source.server_info is not None
            assert source.server_info.version == version
            serve_until(server, 1)
            assert server.requests[-1] == NAT_REQUEST_MODELDEF
            wait_readable(source.filenos())
            source.poll(10_000_000)
            assert source.names == {1: "wand", 7: "SPERO"}
            out = []
            for k in range(10):
                now = (k + 2) * 10_000_000
                assert server.publish(100 + k, server.bodies, 1.0 + k * 0.01, latency_s=0.004) == 1
                wait_readable(source.filenos())
                samples = source.poll(now)
                assert [s.body for s in samples] == ["SPERO"]  # only the tracked body is decoded past its id
                assert all(s.capture_ns == now - 4_000_000 for s in samples)  # Motive's 4 ms taken off
                out += relay.ingest(samples, now)
            assert len(out) == 5
            assert source.counters()["untracked"] == 10  # the wand, once per frame
            o = out[-1]
            # wire (x, y, z) Y-up -> room (x, -z, y) = (1, 2, 1.5) -> NED (1, -2, -1.5)
            assert o.pos_ned_m == pytest.approx((1.0, -2.0, -1.5), abs=1e-6)
            # 90 deg about Motive's up axis = a yaw of +90 deg in the room (left) = -90 deg in NED
            assert o.q_frd_to_ned_wxyz == pytest.approx((H, 0.0, 0.0, -H), abs=1e-6)
            assert o.quality == 90  # 0.5 mm mean error of 5 mm
            source.poll(2 * S)  # a second later: keep-alive
            serve_until(server, 1)
            assert server.requests[-1] == NAT_KEEPALIVE


def test_natnet_unknown_id_triggers_new_model_definitions() -> None:
    with NatNetServer(version=(4, 1)) as server:
        cfg = MocapConfig(body="SPERO", source="natnet", listen=f"127.0.0.1:{server.port}", natnet_local="127.0.0.1")
        with NatNetSource(cfg) as source:
            serve_until(server, 1)
            wait_readable(source.filenos())
            source.poll(0)
            serve_until(server, 1)  # model definitions, with no bodies yet
            wait_readable(source.filenos())
            source.poll(1)
            server.bodies = [NatNetBody(3, "SPERO", (0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0))]
            server.publish(1, server.bodies, 0.0)
            wait_readable(source.filenos())
            assert source.poll(2 * S) == []
            assert source.counters()["unknown_id"] == 1
            serve_until(server, 1)
            assert server.requests[-1] == NAT_REQUEST_MODELDEF
            wait_readable(source.filenos())
            source.poll(2 * S + 1)
            server.publish(2, server.bodies, 0.01)
            wait_readable(source.filenos())
            assert [s.body for s in source.poll(2 * S + 2)] == ["SPERO"]


def test_natnet_garbage_is_counted() -> None:
    with NatNetServer() as server:
        cfg = MocapConfig(body="SPERO", source="natnet", listen=f"127.0.0.1:{server.port}", natnet_local="127.0.0.1")
        with NatNetSource(cfg) as source:
            serve_until(server, 1)
            (client,) = server.clients
            server.sock.sendto(b"\x07\x00\xff\x00abc", client)
            wait_readable(source.filenos())
            assert source.poll(0) == []
            assert source.counters()["decode_error"] == 1
