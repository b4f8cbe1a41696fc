"""Issue 16 "Done when": flooded with 20 kHz mocap junk and a MAVLink garbage flood on FC1's link (both
bounded in count, loopback), armed and hovering in the lockstep sim, the daemon still acts on the pilot's RC
kill in the very tick that first carries it: the kill values to FC1 and the force-disarm of both boards go out
with that tick's commands. Shown from counted ticks and the commands the boards received, never from a
wall-clock bound (the flood's own pace is the only thing on the wall clock)."""

from __future__ import annotations

import dataclasses
import math
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import pytest

from sim.pilot import Action
from sim.px4.common import mavlink
from sim.scenarios import SCENARIOS
from sim.world import World
from tests.flood import Flood, flood

pytestmark = [pytest.mark.sim, pytest.mark.slow]

FLOOD_AT_S = 10.0  # hovering (VTOL since 6.3 s, climbing from 9 s)
KILL_AT_S = 10.5
RATE_HZ = 20_000
COUNT = 200_000  # per target: bounded (10 s at 20 kHz, far longer than the flight needs)
MAVLINK_MSG_ID_RC_CHANNELS = 65
MAV_CMD_DO_SET_ACTUATOR = 187
MAV_CMD_COMPONENT_ARM_DISARM = 400
FORCE = 21196.0


class FloodWorld(World):
    """The lockstep world with a flood started between two ticks and the boards' commands recorded."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.flood_cm: AbstractContextManager[Flood] | None = None
        self.flood: Flood | None = None
        self.flood_state_at: dict[float, tuple[int, bool]] = {}  # t -> (datagrams sent, still running)
        self.commands: dict[int, list[tuple[float, int, tuple[float, ...]]]] = {1: [], 2: []}
        self.kill_rc_at: float | None = None  # when FC2 first sent RC_CHANNELS with the kill switch on
        for board in (self.fc1, self.fc2):
            self._record_commands(board)
        rc_build = self.fc2._msg_rc_channels  # type: ignore[attr-defined]
        kill_ch = self.config.rc.kill_channel

        def rc_channels(now_s: float) -> Any:
            msg = rc_build(now_s)
            # the builder frames it (TxFrame) on the usual unsigned link: read the frame back
            seen = mavlink.MAVLink(None).parse_buffer(msg)[0] if isinstance(msg, bytes) else msg
            if msg is not None and self.kill_rc_at is None and getattr(seen, f"chan{kill_ch}_raw") > 1750:
                self.kill_rc_at = now_s
            return msg

        self.fc2._streams[MAVLINK_MSG_ID_RC_CHANNELS].build = rc_channels

    def _record_commands(self, board: Any) -> None:
        on_command = board._on_command
        log = self.commands[board.system_id]

        def recording(msg: Any, now_s: float) -> None:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6)
            log.append((now_s, int(msg.command), params))
            on_command(msg, now_s)

        board._on_command = recording

    def _apply_daemon_faults(self, t: float) -> None:
        super()._apply_daemon_faults(t)
        if self.flood is None and t >= FLOOD_AT_S - 1e-9:
            daemon_fc1 = self.fc1._remote  # the daemon's FC1 socket, as the board learned it
            assert daemon_fc1 is not None
            targets = [(self.vicon_addr, "vicon-junk"), ((str(daemon_fc1[0]), int(daemon_fc1[1])), "mavlink-garbage")]
            self.flood_cm = flood(targets, RATE_HZ, COUNT, seed=16)
            self.flood = self.flood_cm.__enter__()
            self.flood.wait_sent(2_000)  # on the wire before the next tick
        if self.flood is not None:
            self.flood_state_at[round(t, 3)] = (self.flood.sent(), self.flood.running())


def test_the_rc_kill_acts_in_its_first_tick_while_mocap_and_fc1_are_flooded(tmp_path: Path) -> None:
    base = SCENARIOS["hover"]()
    actions = (*(a for a in base.actions if a.t_s < KILL_AT_S), Action.at(KILL_AT_S, kill=True))
    scenario = dataclasses.replace(base, duration_s=KILL_AT_S + 1.0, actions=actions, faults=(), final_state=None)
    world = FloodWorld(scenario, seed=1, work_dir=tmp_path, lift_feedforward=False)
    try:
        rec = world.run(None)
    finally:
        if world.flood_cm is not None:
            world.flood_cm.__exit__(None, None, None)
    dt = world.dt_s
    assert rec.realtime_paced_s == 0.0, "every tick answered in lockstep: the daemon was never lost"
    assert world.daemon.starts == 1
    t_rc = world.kill_rc_at
    assert t_rc is not None
    assert t_rc >= KILL_AT_S
    # the tick at t_rc read that RC_CHANNELS; its commands reach the boards one tick later (pipelined)
    t_cmd = round(t_rc + dt, 6)
    sent, running = world.flood_state_at[round(t_rc + dt, 3)]
    assert running, "the flood was still on when the kill tick ran"
    assert sent >= 2_000
    fc1 = [(round(t, 6), c, p) for t, c, p in world.commands[1]]
    fc2 = [(round(t, 6), c, p) for t, c, p in world.commands[2]]
    actuators = [(t, p) for t, c, p in fc1 if c == MAV_CMD_DO_SET_ACTUATOR]
    before = [p for t, p in actuators if t < t_cmd]
    assert before, "FC1 was being driven before the kill"
    assert before[-1][0] > 0.0  # the rotor driven in VTOL
    at_kill = [p for t, p in actuators if t == t_cmd]
    assert at_kill, f"no DO_SET_ACTUATOR with the kill tick's commands ({t_cmd} s)"
    p = at_kill[0]
    assert (p[0], p[1], p[2]) == (0.0, -1.0, -1.0)  # rotor ESC neutral, counterbalance ESCs stopped
    assert all(math.isnan(v) for v in p[3:])  # tilts and rail held
    for board in (fc1, fc2):
        disarms = [t for t, c, q in board if c == MAV_CMD_COMPONENT_ARM_DISARM and q[0] == 0.0 and q[1] == FORCE]
        assert disarms, "force-disarm sent"
        assert disarms[0] == t_cmd, (disarms[:3], t_cmd)
    assert not world.fc1.armed
    assert not world.fc2.armed
