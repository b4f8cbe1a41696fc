"""The daemon's ground link over a real zenoh session on loopback (scouting off, explicit tcp/127.0.0.1
endpoints): state and health telemetry under spero/<vehicle>/..., commands answered accepted or refused
with the reason (kill always wins; forward-flight refused without a live pilot), and a command recorded
in one run refused in the next (the replay store beside the state file)."""

from __future__ import annotations

import json
import queue
import time
from pathlib import Path

import pytest

from spero_onboard.ground.link import GroundClient, Telemetry
from spero_onboard.ground.protocol import GroundCommandKind, sign_command
from tests.conftest import free_tcp_port
from tests.integration.test_daemon import Peer, _port, start, stop, write_config

pytestmark = pytest.mark.integration

KEY = b"0123456789abcdef-test-key"


def _next(q: queue.SimpleQueue[Telemetry], topic: str, peers: tuple[Peer, Peer], timeout_s: float) -> Telemetry:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for p in peers:
            p.heartbeat_if_due()
            p.pump()
        try:
            t = q.get(timeout=0.05)
        except queue.Empty:
            continue
        if t.topic == topic:
            return t
    raise AssertionError(f"no {topic} telemetry within {timeout_s} s")


def test_ground_telemetry_and_commands_through_the_daemon(tmp_path: Path) -> None:
    p1, p2 = Peer(0, 1), Peer(0, 2)
    zport = free_tcp_port()
    key_file = tmp_path / "ground.key"  # key id "ground", GroundClient.send's default
    key_file.write_bytes(KEY)
    key_file.chmod(0o600)
    extra = f"""
[ground]
connect = []
listen = ["tcp/127.0.0.1:{zport}"]
scouting = false
key_file = "{key_file}"
replay_window_s = 120.0
"""
    cfg = write_config(tmp_path, _port(p1), _port(p2), "").read_text() + extra
    path = tmp_path / "ground.toml"
    path.write_text(cfg)
    proc = start(path)
    try:
        p1.wait(lambda m: m.get_type() == "HEARTBEAT", 20.0, p2)
        with GroundClient([f"tcp/127.0.0.1:{zport}"], [], "spero1") as client:
            with client.telemetry(("state", "health")) as q:
                state = _next(q, "state", (p1, p2), 15.0)
                assert state.body["state"] == "DISARMED"
                assert state.body["state_num"] == 0
                health = _next(q, "health", (p1, p2), 5.0)
                assert len(health.body["config_hash"]) == 64
                assert health.body["software_version"]
                assert health.body["links"]["fc1"]["up"] is True
                assert "fc1 battery voltage unknown" in health.body["preflight"]["failures"]
            reply = client.send(GroundCommandKind.FORWARD_FLIGHT, KEY, 10.0)
            assert reply is not None
            assert reply.accepted is False
            assert "no RC" in reply.reason
            reply = client.send(GroundCommandKind.KILL, KEY, 10.0)
            assert reply is not None
            assert reply.accepted is True
            bad = client.send(GroundCommandKind.KILL, b"wrong key, long enough!!", 10.0)
            assert bad is not None
            assert bad.accepted is False
            recorded = sign_command(KEY, GroundCommandKind.ARM, "ground", time.time_ns(), "recorded-arm")
            reply = client.send(GroundCommandKind.ARM, KEY, 10.0, payload=recorded)
            assert reply is not None
            assert "needs the pilot" in reply.reason  # authenticated; the arbitration refused it
    finally:
        code, err = stop(proc, (p1, p2))
    assert code == 0, err
    store = json.loads((tmp_path / "ground-replay.json").read_text())  # default: beside [daemon] state_file
    assert set(store["high_water_ns"]) == {"ground"}

    # issue 14 "ground replay": the recorded ARM was accepted again after a restart (nonces in memory only)
    proc = start(path)
    try:
        p1.wait(lambda m: m.get_type() == "HEARTBEAT", 20.0, p2)
        with GroundClient([f"tcp/127.0.0.1:{zport}"], [], "spero1") as client:
            with client.telemetry(("state",)) as q:
                _next(q, "state", (p1, p2), 15.0)
            reply = client.send(GroundCommandKind.ARM, KEY, 10.0, payload=recorded)
            assert reply is not None
            assert reply.accepted is False
            assert "before it" in reply.reason or "replayed" in reply.reason, reply.reason
    finally:
        code, err = stop(proc, (p1, p2))
        p1.close()
        p2.close()
    assert code == 0, err
