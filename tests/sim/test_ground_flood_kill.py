"""Issue 14, "Done when", the ground half: a flood of 20 kHz junk on the ground link (20,000 payloads, loopback)
while the sim's vehicle is armed; a correctly signed KILL sent in the middle of it acts within one tick of
arriving. Counted, not timed: the link reports how many ticks (polls) the kill waited between arriving and
being handed over (1 = the next tick), and the daemon's raw input log shows the tick that received it already
in KILL. The flood is ``tests.flood.ground_flood``, which runs beside the mocap and FC-link floods too."""

from __future__ import annotations

import dataclasses
import queue
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from sim.scenarios import SCENARIOS
from sim.world import World
from spero_onboard.core.states import FlightState
from spero_onboard.ground.link import GroundClient
from spero_onboard.ground.protocol import GroundCommandKind
from spero_onboard.logs.files import run_dirs
from spero_onboard.logs.replay import load_run
from tests.conftest import free_tcp_port
from tests.flood import ground_flood

pytestmark = [pytest.mark.sim, pytest.mark.slow]

KEY = b"flood-test-key-0123456789abcdef!"
FLOOD_N = 20_000
FLOOD_HZ = 20_000.0
ARMED = {FlightState.ARMED, FlightState.ROTOR_SPIN_UP, FlightState.VTOL}
WAIT_S = 120.0  # bounds on the operator's waits (the sim's speed depends on the machine); never asserted on


def test_a_signed_kill_acts_within_one_tick_through_a_20khz_ground_flood(tmp_path: Path) -> None:
    scenario = dataclasses.replace(SCENARIOS["hover"](), duration_s=30.0)
    world = World(scenario, seed=4, work_dir=tmp_path, lift_feedforward=False)
    port = free_tcp_port()
    key_file = tmp_path / "ground.key"
    key_file.write_bytes(KEY)
    key_file.chmod(0o600)
    with world.config_path.open("a") as f:  # the sim's daemon config, plus a ground link on loopback
        f.write(f'\n[ground]\nconnect = []\nlisten = ["tcp/127.0.0.1:{port}"]\nscouting = false\n'
                f'key_file = "{key_file}"\nreplay_window_s = 60.0\n')  # fmt: skip
    endpoint = [f"tcp/127.0.0.1:{port}"]
    seen: dict[str, Any] = {"kill_reply": None, "health": None, "flood_sent": [0], "armed_at": None}
    errors: list[BaseException] = []
    sim_done = threading.Event()

    def operator() -> None:
        try:
            with GroundClient(endpoint, [], "spero1") as client, client.telemetry(("state", "health")) as q:
                deadline = time.monotonic() + WAIT_S
                while seen["armed_at"] is None and time.monotonic() < deadline:
                    try:
                        msg = q.get(timeout=1.0)
                    except queue.Empty:
                        continue
                    if msg.topic == "state" and msg.body.get("state") in {s.name for s in ARMED}:
                        seen["armed_at"] = msg.body["t_s"]
                if seen["armed_at"] is None:
                    return
                sent: list[int] = seen["flood_sent"]
                flood = threading.Thread(target=ground_flood, args=(endpoint, "spero1", FLOOD_N, FLOOD_HZ),
                                         kwargs={"sent": sent}, daemon=True)  # fmt: skip
                flood.start()
                while sent[0] < FLOOD_N // 2 and flood.is_alive():
                    time.sleep(0.001)
                seen["kill_sent_after_junk"] = sent[0]
                seen["kill_reply"] = client.send(GroundCommandKind.KILL, KEY, 30.0)
                flood.join(WAIT_S)
                while time.monotonic() < deadline and not sim_done.is_set():  # the health that counts the kill
                    try:
                        msg = q.get(timeout=0.5)
                    except queue.Empty:
                        continue
                    ground = msg.body.get("ground", {}) if msg.topic == "health" else {}
                    if ground:
                        seen["last_ground"] = ground
                    if ground.get("kills", 0) >= 1:  # the first health after the kill (the flood may go on)
                        seen["health"] = msg.body
                        return
        except BaseException as exc:  # reported by the test below
            errors.append(exc)

    t = threading.Thread(target=operator, daemon=True)
    t.start()
    try:
        world.run(None)
    finally:
        sim_done.set()
    t.join(30.0)
    assert not errors, errors
    assert seen["armed_at"] is not None, "the vehicle never armed"
    assert FLOOD_N // 2 <= seen["kill_sent_after_junk"] < FLOOD_N  # the kill went out in the middle of the flood
    reply = seen["kill_reply"]
    assert reply is not None, f"no answer to the kill; {seen}"
    assert reply.accepted, reply.reason
    health = seen["health"]
    assert health is not None, f"no health counting the kill; last: {seen.get('last_ground')}"
    ground = health["ground"]
    # the link was deep in the flood when the kill arrived (zenoh may carry the kill, REAL_TIME on its own
    # session, ahead of junk still queued in the flooder's session: so not all the junk sent before it)
    assert ground["received"] > FLOOD_N // 10
    assert ground["refused"] == ground["received"] - 1  # every junk payload refused where it arrived, none queued
    assert ground["verifier"]["bad_mac"] > 0  # junk that costs a parse and an HMAC, not only cheap garbage
    assert ground["kills"] == 1
    assert ground["kill_wait_polls_max"] == 1  # handed to the first tick after it arrived
    # the daemon's raw input log: the tick that received the kill is the tick that is in KILL
    run = load_run(run_dirs(tmp_path / "logs")[-1])
    ticks = [tk for tk in run.ticks if any(c.kind is GroundCommandKind.KILL for c in tk.ground)]
    assert len(ticks) == 1
    tick = ticks[0]
    assert tick.result is not None
    assert tick.result.state is FlightState.KILL, tick.result.describe()
    before = run.ticks[tick.index - 1].result if tick.index > 0 else None
    assert before is not None
    assert before.state in ARMED, before.describe()  # armed (flying) up to the tick the kill arrived
