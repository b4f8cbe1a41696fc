"""Issue 14, "Done when" 2: every input flooded at once while the sim's vehicle flies (lockstep, loopback only,
zenoh with scouting off on an explicit tcp/127.0.0.1 endpoint), and a correctly signed ground KILL still acts
in the first tick after it arrived.

The floods, all bounded in count and on at the same time: the ground link (junk command payloads at 20 kHz
from a zenoh session of their own, 10,000 before the kill and 10,000 after it: random bytes, oversized, wrong
MAC, deep nesting, huge integers), the
Vicon port (datagrams shaped like Tracker frames, 20 kHz) and FC1's MAVLink link (20 kHz of garbage and of
well-formed frames claiming to be FC1 and FC2, from the flooder's socket: the wrong peer), plus frames of
another system and of another component that FC1's board itself passes on (as PX4's MAVLink forwarding would).

Counted, not timed: in the middle of the ground flood the runner holds the lockstep between two ticks, sends the
KILL and waits until the vehicle's ground link has authenticated it (its replay mark for the key is on disk, the
daemon's own store, written after the kill is handed over), then lets the next tick go. That tick must be the
one in KILL (the daemon's raw input log), with the kill values to FC1 and the force-disarm of both boards in
its commands; the daemon must count the refused inputs per source, name them in its events, answer every tick
and stop cleanly. ``test_a_broken_ground_link_fails_this_verdict`` runs the same verdict against daemons whose
ground link loses the kill or parses the flood on the tick before the kill: it must fail."""

from __future__ import annotations

import dataclasses
import json
import math
import queue
import random
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, ExitStack
from pathlib import Path
from typing import Any

import pytest

from sim.record import SimRecord
from sim.scenarios import SCENARIOS
from sim.world import World
from spero_onboard.core.states import FlightState
from spero_onboard.ground.link import GroundClient, Telemetry
from spero_onboard.ground.protocol import CommandReply, GroundCommandKind
from spero_onboard.logs.files import run_dirs
from spero_onboard.logs.replay import load_run
from tests.conftest import free_tcp_port
from tests.flood import Flood, flood, forged_frame, ground_flood

pytestmark = [pytest.mark.sim, pytest.mark.slow]

KEY = b"flood-test-key-0123456789abcdef!"
GROUND_BEFORE = GROUND_AFTER = 10_000  # ground payloads before the kill goes out and after it (20 kHz)
GROUND_MAX = 200_000  # the ground flood's bound
UDP_N = 200_000  # datagrams per UDP target (10 s at 20 kHz: longer than the flight needs)
RATE_HZ = 20_000.0
FORWARDED_PER_TICK = 2  # per tick of the flood: frames of another system, and as many of another component, via FC1
MAV_CMD_DO_SET_ACTUATOR = 187
MAV_CMD_COMPONENT_ARM_DISARM = 400
FORCE = 21196.0
FLOOD_AT_S = 6.8  # hovering: VTOL since 6.3 s
KILL_AT_S = 7.0
WAIT_S = 60.0  # bounds on the runner's waits for the other processes (never asserted on)


class EveryFloodWorld(World):
    """The lockstep world with every flood started between two ticks, the KILL sent between two others, and the
    boards' commands recorded."""

    def __init__(self, *args: Any, flood_at_s: float, kill_at_s: float, wait_s: float, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.flood_at_s, self.kill_at_s, self.wait_s = flood_at_s, kill_at_s, wait_s
        port = free_tcp_port()
        key_file = self.work_dir / "ground.key"
        key_file.write_bytes(KEY)
        key_file.chmod(0o600)
        with self.config_path.open("a") as f:  # the sim's daemon config, plus a ground link on loopback
            f.write(f'\n[ground]\nconnect = []\nlisten = ["tcp/127.0.0.1:{port}"]\nscouting = false\n'
                    f'key_file = "{key_file}"\nreplay_window_s = 60.0\n')  # fmt: skip
        self.endpoint = [f"tcp/127.0.0.1:{port}"]
        self.stack = ExitStack()
        self.udp: Flood | None = None
        self.ground_sent = [0]
        self.ground_thread: threading.Thread | None = None
        self.telemetry: queue.SimpleQueue[Telemetry] | None = None
        self.client: GroundClient | None = None
        self.kill_reply: list[CommandReply | None] = []
        self.kill_sent_t: float | None = None  # the time of the tick before which the kill was sent
        self.kill_handed_over = False  # the ground link had authenticated it before the next tick
        self.kill_sent_after_junk = 0
        self.udp_at_kill: tuple[int, bool] = (0, False)
        self.armed_at_kill: dict[int, bool] = {}  # board system id -> armed when the kill went out
        self.forwarded = 0
        self.commands: dict[int, list[tuple[float, int, tuple[float, ...]]]] = {1: [], 2: []}
        for board in (self.fc1, self.fc2):
            on_command, log = board._on_command, self.commands[board.system_id]

            def recording(msg: Any, now_s: float, on_command: Any = on_command, log: Any = log) -> None:
                log.append((now_s, int(msg.command), (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                      msg.param6)))  # fmt: skip
                on_command(msg, now_s)

            board._on_command = recording  # type: ignore[method-assign]

    def _apply_daemon_faults(self, t: float) -> None:
        """Between two ticks; ``t`` is the next tick's time."""
        super()._apply_daemon_faults(t)
        if self.udp is None and t >= self.flood_at_s - 1e-9:
            self._start_floods()
        if self.udp is not None and self.kill_sent_t is None:
            rng = random.Random(round(t * 1000))
            for _ in range(FORWARDED_PER_TICK):  # through FC1's own socket: past the peer filter
                self.fc1._sendto(forged_frame(rng, 7, 1))  # another system (a GCS behind PX4's forwarding)
                self.fc1._sendto(forged_frame(rng, 1, 154))  # FC1's system id, another component
                self.forwarded += 1
        if self.kill_sent_t is None and t >= self.kill_at_s - 1e-9:
            self._send_kill(t)

    def _start_floods(self) -> None:
        self.client = self.stack.enter_context(GroundClient(self.endpoint, [], "spero1"))
        self.telemetry = self.stack.enter_context(self.client.telemetry(("health",)))
        fc1 = self.fc1._remote  # the daemon's FC1 socket, as the board learned it
        assert fc1 is not None
        daemon_fc1 = (str(fc1[0]), int(fc1[1]))
        targets = [(self.vicon_addr, "vicon-junk"), (daemon_fc1, "mavlink-garbage"), (daemon_fc1, "mavlink-forged")]
        cm: AbstractContextManager[Flood] = flood(targets, RATE_HZ, UDP_N, seed=14)
        self.udp = self.stack.enter_context(cm)

        def enough() -> bool:  # count-based: GROUND_AFTER payloads after the kill, however long the ticks take
            return self.kill_sent_t is not None and self.ground_sent[0] >= self.kill_sent_after_junk + GROUND_AFTER

        args = (self.endpoint, "spero1", GROUND_MAX, RATE_HZ)
        kwargs = {"sent": self.ground_sent, "stop": enough}
        self.ground_thread = threading.Thread(target=ground_flood, args=args, kwargs=kwargs, daemon=True)
        self.ground_thread.start()
        self.udp.wait_sent(2_000, WAIT_S)  # on the wire before the next tick

    def _send_kill(self, t: float) -> None:
        assert self.udp is not None
        assert self.client is not None
        assert self.ground_thread is not None
        deadline = time.monotonic() + WAIT_S
        while self.ground_sent[0] < GROUND_BEFORE and self.ground_thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.001)  # the kill goes out in the middle of the ground flood
        self.kill_sent_after_junk = self.ground_sent[0]
        self.udp_at_kill = (self.udp.sent(), self.udp.running())
        self.armed_at_kill = {b.system_id: b.armed for b in (self.fc1, self.fc2)}
        nonce = time.time_ns()
        client = self.client

        def send() -> None:
            self.kill_reply.append(client.send(GroundCommandKind.KILL, KEY, self.wait_s, nonce_ns=nonce))

        sender = threading.Thread(target=send, daemon=True)
        sender.start()
        self.stack.callback(sender.join, self.wait_s)
        self.kill_sent_t = t
        store = self.work_dir / "ground-replay.json"  # the daemon's replay marks (ground/replay_store.py)
        deadline = time.monotonic() + self.wait_s
        while time.monotonic() < deadline:
            try:
                marks = json.loads(store.read_bytes())["high_water_ns"]
            except (OSError, ValueError, KeyError):
                marks = {}
            if marks.get("ground", 0) >= nonce:
                self.kill_handed_over = True
                return
            time.sleep(0.001)

    def finish(self) -> None:
        if self.ground_thread is not None:
            self.ground_thread.join(WAIT_S)
        self.stack.close()


def _scenario(kill_at_s: float, after_s: float) -> Any:
    base = SCENARIOS["hover"]()
    actions = tuple(a for a in base.actions if a.t_s < kill_at_s)
    return dataclasses.replace(base, duration_s=kill_at_s + after_s, actions=actions, faults=(), final_state=None)


def _fly(tmp_path: Path, *, flood_at_s: float, kill_at_s: float, wait_s: float = WAIT_S,
         env: dict[str, str] | None = None) -> tuple[EveryFloodWorld, SimRecord, dict[str, Any] | None]:  # fmt: skip
    world = EveryFloodWorld(_scenario(kill_at_s, 1.2), seed=5, work_dir=tmp_path, lift_feedforward=False,
                            flood_at_s=flood_at_s, kill_at_s=kill_at_s, wait_s=wait_s)  # fmt: skip
    world.daemon.env.update(env or {})
    try:
        rec = world.run(None)
        health = None
        deadline = time.monotonic() + 10.0
        while world.telemetry is not None and time.monotonic() < deadline:  # the last health the daemon sent
            try:
                msg = world.telemetry.get(timeout=0.5)
            except queue.Empty:
                break
            if msg.body.get("ground", {}).get("kills", 0) >= 1:
                health = msg.body
    finally:
        world.finish()
    return world, rec, health


def _verdict(world: EveryFloodWorld, rec: SimRecord, health: dict[str, Any] | None) -> None:
    dt = world.dt_s
    # the floods were on when the kill went out, in the middle of the ground flood
    assert world.kill_sent_t is not None, "the kill was never sent"
    assert world.kill_sent_after_junk >= GROUND_BEFORE
    assert world.ground_sent[0] >= world.kill_sent_after_junk + GROUND_AFTER  # and went on after it
    sent, running = world.udp_at_kill
    assert running, "the UDP floods were over before the kill"
    assert sent >= 2_000, world.udp_at_kill
    assert world.forwarded > 0
    # the daemon answered every tick in lockstep, never restarted, stopped cleanly
    assert rec.realtime_paced_s == 0.0, "a tick went unanswered: the daemon was lost"
    assert world.daemon.starts == 1
    assert world.daemon.exit_status() == 0
    run = load_run(run_dirs(world.work_dir / "logs")[-1])
    assert len(run.ticks) == round(world.scenario.duration_s / dt) + 1  # ticks 0..N: none missed
    assert all(tk.result is not None for tk in run.ticks)
    # the kill: authenticated by the link before the next tick, and that tick is in KILL
    assert world.kill_handed_over, "the ground link had not authenticated the kill (the flood ahead of it?)"
    t_tick = round(world.kill_sent_t, 6)  # the first tick after the kill was handed over
    tick = next(tk for tk in run.ticks if tk.t_ns == round(t_tick * 1e9))
    assert [c.kind for c in tick.ground] == [GroundCommandKind.KILL], f"the kill is not in tick {t_tick}: {tick.ground}"
    assert tick.result is not None
    assert tick.result.state is FlightState.KILL, tick.result
    before = run.ticks[tick.index - 1].result
    assert before is not None
    assert before.state is FlightState.VTOL, before  # flying up to the tick the kill arrived
    # its commands (with the boards one tick later, pipelined): the kill values to FC1, both boards force-disarmed
    t_cmd = round(t_tick + dt, 6)
    fc1 = [(round(t, 6), c, p) for t, c, p in world.commands[1]]
    actuators = [p for t, c, p in fc1 if c == MAV_CMD_DO_SET_ACTUATOR and t == t_cmd]
    assert actuators, f"no DO_SET_ACTUATOR with the kill tick's commands ({t_cmd} s)"
    assert actuators[0][:3] == (0.0, -1.0, -1.0)  # rotor ESC neutral, counterbalance ESCs stopped
    assert all(math.isnan(v) for v in actuators[0][3:])  # tilts and rail held
    for sysid, armed in world.armed_at_kill.items():  # both boards were armed: both force-disarmed by that tick
        assert armed, f"FC{sysid} was not armed when the kill went out"
        board = [(round(t, 6), c, p) for t, c, p in world.commands[sysid]]
        disarms = [t for t, c, q in board if c == MAV_CMD_COMPONENT_ARM_DISARM and q[0] == 0.0 and q[1] == FORCE]
        assert disarms, f"no force-disarm to FC{sysid}"
        assert disarms[0] == t_cmd, (sysid, disarms[:3], t_cmd)
    assert not world.fc1.armed
    assert not world.fc2.armed
    assert world.kill_reply, "the kill's sender did not finish"
    reply = world.kill_reply[0]
    assert reply is not None, "no answer to the kill"
    assert reply.accepted, reply.reason
    # every refused input counted by source, none of them broke an input's handling
    assert health is not None, "no health counting the kill"
    ground = health["ground"]
    assert ground["received"] > GROUND_BEFORE // 2
    assert ground["refused"] == ground["received"] - 1  # every junk payload refused, the kill accepted
    assert ground["verifier"]["bad_mac"] > 0  # junk that costs a parse and an HMAC, not only cheap garbage
    assert ground["replies_suppressed"] > 0  # refusals answered at most 20 a second: the flood is not echoed back
    assert ground["kills"] == 1
    assert ground["kill_wait_polls_max"] == 1  # handed to the first tick after it arrived
    rejected = health["rejected"]
    assert rejected["fc1"]["foreign_sender"] > 0  # the garbage and the forged boards, from the wrong peer
    assert rejected["fc1"]["other_system"] > 0  # passed on by FC1's board
    assert rejected["fc1"]["other_component"] > 0
    assert rejected["mocap"]["decode_error"] > 0
    assert health["input_errors"] == {}
    assert health["loop"]["ticks"] >= tick.index
    # ... and named in the daemon's events
    lines = [line for p in sorted(run.run_dir.glob("events-*.jsonl")) for line in p.read_text().splitlines()]
    texts = [e["text"] for e in map(json.loads, lines) if e.get("kind") == "event"]
    for want in ("fc1: rejected ", "mocap: rejected ", "ground link: refused "):
        assert any(t.startswith(want) for t in texts), (want, texts)
    assert any("foreign_sender" in t and "other_system" in t and "other_component" in t for t in texts), texts


def test_a_signed_kill_acts_in_the_next_tick_with_every_input_flooded(tmp_path: Path) -> None:
    world, rec, health = _fly(tmp_path, flood_at_s=FLOOD_AT_S, kill_at_s=KILL_AT_S)
    _verdict(world, rec, health)


BROKEN_SITE = {
    # the link authenticates the kill (its replay mark is written) and loses it: it never reaches the tick
    "kill-lost": """
from spero_onboard.ground import link
link.GroundLink._hand_over_kill = lambda self, cmd: None
""",
    # the pre-issue-14 design: payloads queued raw, parsed on the tick (64 a poll), so the flood goes first
    "flood-parsed-first": """
import collections
from spero_onboard.ground import link
raw = collections.deque()  # one ground link per daemon process
def _on_sample(self, sample):
    raw.append(sample.payload.to_bytes())
poll = link.GroundLink.poll_commands
def poll_commands(self):
    for _ in range(min(64, len(raw))):
        self.handle_payload(raw.popleft())
    return poll(self)
link.GroundLink._on_sample = _on_sample
link.GroundLink.poll_commands = poll_commands
""",
}


@pytest.mark.parametrize("broken", sorted(BROKEN_SITE))
def test_a_broken_ground_link_fails_this_verdict(tmp_path: Path, broken: str) -> None:
    """The same flight, floods and verdict against a daemon whose ground link is broken (a ``sitecustomize`` in
    the daemon's environment patches it): the verdict must fail, on the kill. A short wait for the hand-over
    (the broken link never writes it in time) keeps it cheap."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(BROKEN_SITE[broken])
    work = tmp_path / "run"
    work.mkdir()
    world, rec, health = _fly(work, flood_at_s=FLOOD_AT_S, kill_at_s=KILL_AT_S, wait_s=2.0,
                              env={"PYTHONPATH": str(site)})  # fmt: skip
    check: Callable[[], None] = lambda: _verdict(world, rec, health)  # noqa: E731
    with pytest.raises(AssertionError, match=r"the kill is not in tick|had not authenticated the kill"):
        check()
