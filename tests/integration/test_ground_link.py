"""The ground link over a REAL zenoh session on loopback (scouting off, explicit tcp/127.0.0.1 endpoints).

The vehicle side (GroundLink) listens; the operator side (GroundClient, the CLIs) connects."""

from __future__ import annotations

import argparse
import io
import json
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from spero_onboard.core.states import Command, FlightState
from spero_onboard.ground import cli as watch_cli
from spero_onboard.ground import cli_send
from spero_onboard.ground.config import GroundConfig
from spero_onboard.ground.link import GroundClient, GroundLink
from spero_onboard.ground.protocol import CommandReply, GroundCommandKind, RcSwitches, arbitrate, sign_command
from tests.conftest import free_tcp_port

pytestmark = pytest.mark.integration

K = b"integration-test-key-0123456789"
KEYS = {"ground": K}  # GroundClient.send signs as key id "ground" unless told otherwise
VEHICLE = "spero1"
WAIT_S = 10.0  # upper bound on any wait; the happy path returns in milliseconds


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture
def vehicle(endpoint: str) -> Iterator[GroundLink]:
    with GroundLink(GroundConfig(connect=(), listen=(endpoint,)), VEHICLE, KEYS) as link:
        yield link


def run_in_thread(fn: Callable[[], Any]) -> tuple[threading.Thread, list[Any]]:
    out: list[Any] = []
    t = threading.Thread(target=lambda: out.append(fn()), daemon=True)
    t.start()
    return t, out


def serve_one(link: GroundLink, rc: RcSwitches) -> list[Any]:
    """Wait for one command payload, then answer what arrived the way the daemon does."""
    assert link.wait_commands(WAIT_S), "no command reached the vehicle"
    cmds = link.poll_commands()
    for c in cmds:
        d = arbitrate(rc, c)
        assert d.ground_accepted is not None
        link.reply(c, d.ground_accepted, d.reason)
    return cmds


def send(endpoint: str, kind: GroundCommandKind, key_bytes: bytes = K, **kw: Any) -> Callable[[], CommandReply | None]:
    def go() -> CommandReply | None:
        with GroundClient([endpoint], [], VEHICLE) as client:
            return client.send(kind, key_bytes, WAIT_S, **kw)

    return go


RC_ARMED_VTOL = RcSwitches(kill=False, arm=True, command=Command.VTOL)


def test_command_round_trip_accepted(vehicle: GroundLink, endpoint: str) -> None:
    t, out = run_in_thread(send(endpoint, GroundCommandKind.VTOL))
    cmds = serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    assert [c.kind for c in cmds] == [GroundCommandKind.VTOL]
    reply = out[0]
    assert reply is not None
    assert reply.accepted
    assert reply.cmd_id == cmds[0].cmd_id


def test_command_round_trip_refused_with_reason(vehicle: GroundLink, endpoint: str) -> None:
    t, out = run_in_thread(send(endpoint, GroundCommandKind.FORWARD_FLIGHT))
    serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    reply = out[0]
    assert reply is not None
    assert not reply.accepted
    assert "RC mode switch (VTOL)" in reply.reason


def test_bad_hmac_is_refused_and_counted(vehicle: GroundLink, endpoint: str) -> None:
    t, out = run_in_thread(send(endpoint, GroundCommandKind.ARM, key_bytes=b"not-the-key-not-the-key-not-the"))
    cmds = serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    assert cmds == []  # never reaches the daemon
    assert out[0] is not None
    assert not out[0].accepted
    assert "HMAC" in out[0].reason
    assert vehicle.verifier.counters["bad_mac"] == 1
    assert vehicle.counters.refused == 1


def test_replayed_command_is_refused(vehicle: GroundLink, endpoint: str) -> None:
    import time

    payload = sign_command(K, GroundCommandKind.ARM, "ground", time.time_ns(), "replay-me")
    t, out = run_in_thread(send(endpoint, GroundCommandKind.ARM, payload=payload))
    first = serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    assert out[0] is not None
    assert out[0].accepted
    t, out = run_in_thread(send(endpoint, GroundCommandKind.ARM, payload=payload))  # the same bytes again
    second = serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    assert len(first) == 1
    assert second == []
    assert out[0] is not None
    assert not out[0].accepted
    assert "replayed" in out[0].reason
    assert vehicle.verifier.counters["replayed"] == 1


def _args(argv: list[str]) -> argparse.Namespace:
    """Parse as the CLI table does for ``ground watch`` / ``ground send`` (only this module's parser)."""
    parser = argparse.ArgumentParser()
    (watch_cli if argv[1] == "watch" else cli_send).add_arguments(parser)
    return parser.parse_args(argv[2:])


HEALTH = {
    "state": "VTOL",
    "links": {"fc1": {"up": True, "armed": True, "reboots": 0, "command_failures": 0},
              "fc2": {"up": False, "armed": True, "reboots": 1, "command_failures": 3}},
    "mocap": {"healthy": True, "rate_hz": 50.0, "age_s": 0.01, "counters": {"accepted": 500, "jump": 2}},
    "preflight": {"ok": False, "failures": ["fc1 battery voltage unknown"]},
    "loop": {"ticks": 1200, "overruns": 2, "late_ticks": 1, "recent_overrun_fraction": 0.0},
}  # fmt: skip


def test_watch_plain_lines_when_not_a_terminal(
    vehicle: GroundLink, endpoint: str, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _args(["ground", "watch", "--connect", endpoint, "--count", "2", "--timeout", str(WAIT_S)])
    t, out = run_in_thread(lambda: watch_cli.run(args))  # pytest's stdout is not a terminal
    assert vehicle.wait_matched("state", WAIT_S)
    assert vehicle.wait_matched("health", WAIT_S)
    vehicle.publish_state(FlightState.VTOL, "rotor at hover speed", 12.5)
    vehicle.publish_health(HEALTH, 12.5)
    t.join(WAIT_S)
    assert out == [0]
    lines = capsys.readouterr().out.splitlines()
    # two keys, two subscribers: zenoh keeps order per key, not across keys
    assert len(lines) == 2
    assert "t=12.50 state VTOL(3) rotor at hover speed" in lines
    health = [x for x in lines if x.startswith("t=12.50 health ")]
    assert len(health) == 1
    assert "links fc1=up,armed fc2=LOST,armed" in health[0]
    assert "mocap 50.0 Hz rejected 2" in health[0]
    assert "preflight NO-GO (fc1 battery voltage unknown)" in health[0]
    assert "loop overruns=2 late=1" in health[0]
    assert "ground refused=0 kills=0" in health[0]
    assert "\x1b[" not in lines[0]  # no terminal control codes in plain mode


def test_watch_live_table_on_a_terminal(vehicle: GroundLink, endpoint: str) -> None:
    screen = io.StringIO()
    console = Console(file=screen, force_terminal=True, width=110, color_system=None)
    args = _args(["ground", "watch", "--connect", endpoint, "--count", "3", "--timeout", str(WAIT_S)])
    t, out = run_in_thread(lambda: watch_cli.run(args, console=console))
    for topic in ("state", "health", "events"):
        assert vehicle.wait_matched(topic, WAIT_S)
    vehicle.publish_state(FlightState.VTOL, "rotor at hover speed", 12.5)
    vehicle.publish_health(HEALTH, 12.5)
    vehicle.publish_event("warning", "flip wing", 12.6)
    t.join(WAIT_S)
    assert out == [0]
    text = screen.getvalue()
    assert "\x1b[" in text  # a live display: cursor movement between refreshes
    final = text.rsplit("spero/spero1", 1)[-1]  # the last frame drawn
    for expected in ("VTOL", "rotor at hover speed", "link fc1", "up", "link fc2", "LOST", "50.0 Hz",
                     "rejected: jump 2", "NO-GO", "fc1 battery voltage unknown", "overruns 2", "late 1",
                     "refused 0", "warning: flip wing"):  # fmt: skip
        assert expected in final, f"{expected!r} not in the live table:\n{final}"


def test_send_cli_exit_codes(vehicle: GroundLink, endpoint: str, tmp_path: Path) -> None:
    key_file = tmp_path / "ground.key"
    key_file.write_bytes(K + b"\n")
    key_file.chmod(0o600)
    base = ["ground", "send", "--connect", endpoint, "--key-file", str(key_file), "--timeout", str(WAIT_S)]

    t, out = run_in_thread(lambda: cli_send.run(_args([*base, "arm"])))
    serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    assert out == [0]

    t, out = run_in_thread(lambda: cli_send.run(_args([*base, "disarm"])))
    serve_one(vehicle, RC_ARMED_VTOL)
    t.join(WAIT_S)
    assert out == [1]


def test_send_cli_no_answer_is_exit_2(vehicle: GroundLink, endpoint: str, tmp_path: Path) -> None:
    key_file = tmp_path / "ground.key"
    key_file.write_bytes(K)
    key_file.chmod(0o600)
    # the vehicle's link is up but nobody polls it: no reply comes
    argv = ["ground", "send", "--connect", endpoint, "--key-file", str(key_file), "--timeout", "0.5", "kill"]
    assert cli_send.run(_args(argv)) == 2


def test_published_payloads_follow_the_schema(vehicle: GroundLink, endpoint: str) -> None:
    with GroundClient([endpoint], [], VEHICLE) as client, client.telemetry(("pose", "events")) as q:
        assert vehicle.wait_matched("pose", WAIT_S)
        assert vehicle.wait_matched("events", WAIT_S)
        vehicle.publish_pose((1.0, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0), 4.0)
        vehicle.publish_event("warning", "flip wing", 4.0)
        got = {m.topic: m.body for m in (q.get(timeout=WAIT_S), q.get(timeout=WAIT_S))}
    assert got["pose"] == {
        "schema": 1, "t_s": 4.0, "pos_ned_m": [1.0, 2.0, -3.0], "q_wxyz": [1.0, 0.0, 0.0, 0.0], "vel_ned_m_s": None,
    }  # fmt: skip
    assert got["events"] == {"schema": 1, "t_s": 4.0, "severity": "warning", "text": "flip wing"}
    assert json.dumps(got)  # plain JSON


@pytest.mark.asyncio
async def test_async_context_manager_round_trip(endpoint: str) -> None:
    import asyncio

    async with GroundLink(GroundConfig(connect=(), listen=(endpoint,)), VEHICLE, KEYS) as link:
        sender = asyncio.create_task(asyncio.to_thread(send(endpoint, GroundCommandKind.KILL)))
        arrived = await asyncio.to_thread(link.wait_commands, WAIT_S)
        assert arrived
        cmds = link.poll_commands()
        assert [c.kind for c in cmds] == [GroundCommandKind.KILL]
        d = arbitrate(RC_ARMED_VTOL, cmds[0])
        assert d.kill
        link.reply(cmds[0], True, d.reason)
        reply = await asyncio.wait_for(sender, WAIT_S)
    assert reply is not None
    assert reply.accepted
    assert link._session is None  # closed on exit
