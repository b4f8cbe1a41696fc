"""``DaemonCore.tick`` with stand-in ports and a ManualClock: the input order, ModeInputs, the settle
window and resume, and every output the flight-mode core asks for (actuators, arm, kill, VTOL, events)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import pytest

from spero_onboard.app.core import DaemonCore, rotor_angle_rad, wing_flip_deg
from spero_onboard.app.preflight import Preflight
from spero_onboard.app.state_file import StateFile
from spero_onboard.app.telemetry import DRY_RUN_NAMES
from spero_onboard.config import parse_config
from spero_onboard.core.clock import ManualClock
from spero_onboard.core.messages import ActuatorSetpoint, Event, ModeInputs, ModeOutput
from spero_onboard.core.states import Command, FlightState, VtolMode
from spero_onboard.frames.rotations import axis_quat, quat_mul
from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind
from spero_onboard.links.session import (
    FORCE_DISARM_MAGIC,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_ACTUATOR,
    MAV_CMD_DO_VTOL_TRANSITION,
    FcSession,
)
from spero_onboard.modes.core import ResumeObservation
from spero_onboard.relay.relay import MocapRelay
from tests.unit.standins import QueueMocap, vicon_datagram
from tests.unit.test_links_support import Board, FakePort

pytestmark = pytest.mark.unit

MS = 1_000_000
CONFIG = {
    "mocap": {"body": "SPERO", "listen": "127.0.0.1:51001", "rate_hz": 50},
    "fc1": {"url": "udpout:127.0.0.1:14561", "system_id": 1},
    "fc2": {"url": "udpout:127.0.0.1:14562", "system_id": 2},
    "daemon": {"settle_s": 0.5, "state_file": ""},
}


@dataclass
class ScriptedModes:
    """Stand-in flight-mode core: records every input, answers with ``script(inputs)``."""

    script: Callable[[ModeInputs], ModeOutput]
    inputs: list[ModeInputs] = field(default_factory=list)
    resumed_with: list[ResumeObservation] = field(default_factory=list)
    resume_to: FlightState = FlightState.DISARMED
    _state: FlightState = FlightState.DISARMED

    @property
    def state(self) -> FlightState:
        return self._state

    def step(self, inputs: ModeInputs, now_s: float) -> ModeOutput:
        self.inputs.append(inputs)
        out = self.script(inputs)
        self._state = out.state
        return out

    def resume(self, observed: ResumeObservation, now_s: float) -> FlightState:
        self.resumed_with.append(observed)
        self._state = self.resume_to
        return self.resume_to


@dataclass
class FakeGround:
    """Stand-in GroundPort."""

    commands: list[GroundCommand] = field(default_factory=list)
    replies: list[tuple[str, bool, str]] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    states: list[str] = field(default_factory=list)

    def publish_state(self, state: FlightState, reason: str, now_s: float) -> None:
        self.states.append(state.name)

    def publish_pose(self, pos_ned_m: object, q_wxyz: object, now_s: float, vel_ned_m_s: object = None) -> None:
        return None

    def publish_health(self, health: object, now_s: float) -> None:
        return None

    def publish_event(self, severity: str, text: str, now_s: float) -> None:
        self.events.append(text)

    def poll_commands(self) -> list[GroundCommand]:
        out, self.commands = self.commands, []
        return out

    def drain_events(self) -> list[Event]:
        return []

    def reply(self, cmd: GroundCommand, accepted: bool, reason: str) -> None:
        self.replies.append((cmd.kind.value, accepted, reason))


def idle(state: FlightState = FlightState.DISARMED, **kw: object) -> Callable[[ModeInputs], ModeOutput]:
    def script(_: ModeInputs) -> ModeOutput:
        return ModeOutput(state, "", ActuatorSetpoint(), **kw)  # type: ignore[arg-type]

    return script


@dataclass
class Rig:
    core: DaemonCore
    clock: ManualClock
    p1: FakePort
    p2: FakePort
    b1: Board
    b2: Board
    mocap: QueueMocap
    modes: ScriptedModes
    ground: FakeGround
    fc1_armed: bool = False
    fc2_armed: bool = False
    ext_state: bool = True  # FC2 reports EXTENDED_SYS_STATE (withheld: the core cannot know the VTOL state yet)
    rc: list[int] = field(default_factory=lambda: [1500, 1500, 1000, 1500, 1000, 1000, 1000, 1500])

    def tick(self, n: int = 1, dt_ms: int = 10) -> None:
        for _ in range(n):
            self.clock.advance_s(dt_ms / 1000)
            t = self.clock.monotonic_ns()
            boot = t // MS
            self.p1.inject(self.b1.heartbeat(self.fc1_armed), self.b1.raw_rpm(0, 0.0))
            self.p2.inject(self.b2.heartbeat(self.fc2_armed), self.b2.rc_channels(boot, self.rc))
            if self.ext_state:
                self.p2.inject(self.b2.ext_state(3, 1))
            self.core.tick(t)


def rig(script: Callable[[ModeInputs], ModeOutput], dry_run: bool = False, **cfg_over: dict[str, object]) -> Rig:
    data = {k: dict(v) for k, v in CONFIG.items()}
    for k, v in cfg_over.items():
        data.setdefault(k, {}).update(v)
    cfg = parse_config(data, "test")
    clock = ManualClock(1_000 * MS)
    p1, p2 = FakePort(1), FakePort(2)
    modes = ScriptedModes(script)
    mocap = QueueMocap()
    ground = FakeGround()
    core = DaemonCore(
        cfg=cfg,
        mocap=mocap,
        relay=MocapRelay(cfg.mocap),
        fc1=FcSession("fc1", p1, 1, rpm_hz=50.0),
        fc2=FcSession("fc2", p2, 2),
        modes=modes,
        preflight=Preflight(cfg.preflight, [], []),
        start_ns=clock.monotonic_ns(),
        ground=ground,
        dry_run=dry_run,
        version="test",
        config_hash="abc",
    )
    return Rig(core, clock, p1, p2, Board(1), Board(2), mocap, modes, ground)


def settled(r: Rig) -> Rig:
    r.tick(60)
    assert r.core.resumed
    for p in (r.p1, r.p2):
        p.sent.clear()
    return r


# ------------------------------------------------------------------------------------------------
def test_nothing_commanded_while_settling_then_resume_with_the_boards_state() -> None:
    want = idle(FlightState.VTOL, want_armed_fc1=True, want_armed_fc2=True)
    r = rig(lambda i: replace(want(i), actuators=ActuatorSetpoint(rotor_esc=0.4)))
    r.modes.resume_to = FlightState.VTOL
    r.fc1_armed = r.fc2_armed = True
    r.ext_state = False  # FC2's VTOL state not read yet: the core must not take over
    r.p1.inject(r.b1.raw_rpm(0, 763.94))
    r.tick(40)
    assert not r.core.resumed
    assert r.modes.inputs == []  # the core is not stepped while settling
    sent_cmds = [m for p in (r.p1, r.p2) for m in p.sent if m.get_type() == "COMMAND_LONG"]
    assert {c.command for c in sent_cmds} <= {511, 512}  # only reads: the RAW_RPM rate, a HEARTBEAT request
    # HEARTBEAT once from each board, EXTENDED_SYS_STATE (245) from FC2
    assert [c.param1 for c in sent_cmds if c.command == 512 and c.confirmation == 0] == [0.0, 0.0, 245.0]
    assert r.p1.take("HEARTBEAT")  # heartbeats do go out
    r.p1.inject(r.b1.raw_rpm(0, 763.94))
    r.ext_state = True
    r.tick()
    assert r.core.resumed  # as soon as both boards' state is read: no fixed wait
    (obs,) = r.modes.resumed_with
    assert obs.fc1_armed
    assert obs.fc2_armed
    assert obs.vtol_state is VtolMode.MC
    assert obs.landed
    assert obs.rotor_speed_rad_s is not None
    assert r.p1.commands(MAV_CMD_DO_SET_ACTUATOR)  # commanding starts only after resume


def test_resume_reads_the_persisted_state(tmp_path: pytest.TempPathFactory) -> None:
    path = f"{tmp_path}/state.json"
    StateFile(path).write(FlightState.FORWARD_FLIGHT, 1.0, "x")
    r = rig(idle())
    r.core.state_file = StateFile(path)
    r.core._persisted = r.core.state_file.read()  # as __post_init__ does with a configured file
    r.tick(60)
    assert r.modes.resumed_with[0].last_state is FlightState.FORWARD_FLIGHT


def test_odometry_to_both_fcs_as_the_datagram_arrives() -> None:
    r = settled(rig(idle()))
    t = r.clock.monotonic_ns() + 3 * MS  # between two ticks
    r.core.on_mocap(vicon_datagram(1, (1.0, 2.0, 0.5)), t)
    o1, o2 = r.p1.take("ODOMETRY"), r.p2.take("ODOMETRY")  # sent at once, not at the next tick
    assert len(o1) == 1
    assert len(o2) == 1
    assert (o1[0].x, o1[0].y, o1[0].z) == pytest.approx((1.0, -2.0, -0.5))  # FLU room -> NED
    assert o1[0].time_usec == o2[0].time_usec == t // 1000
    assert o1[0].get_srcSystem() == 1
    assert o2[0].get_srcSystem() == 2


def test_actuators_to_fc1_only_at_actuator_hz_with_nan_kept() -> None:
    ticks = iter(range(10**6))

    def moving(_: ModeInputs) -> ModeOutput:  # values that change every tick (a control loop's output)
        return ModeOutput(
            FlightState.VTOL, "", ActuatorSetpoint(0.3 + 1e-4 * next(ticks), -1.0, -1.0, 1.0, 1.0, math.nan)
        )

    r = settled(rig(moving))
    r.tick(100)  # 1 s at 100 Hz
    cmds = r.p1.commands(MAV_CMD_DO_SET_ACTUATOR)
    assert 49 <= len([c for c in cmds if c.confirmation == 0]) <= 51  # 50 Hz, no faster
    assert r.p2.commands(MAV_CMD_DO_SET_ACTUATOR) == []
    c = cmds[-1]
    assert (c.param2, c.param3, c.param4, c.param5) == pytest.approx((-1.0, -1.0, 1.0, 1.0))
    assert math.isnan(c.param6)
    assert c.param7 == 0.0
    assert c.target_system == 1


def test_unchanged_actuator_values_go_out_once_then_as_a_keepalive() -> None:
    """PX4 latches DO_SET_ACTUATOR values: unchanged ones are not resent every period, only kept alive (and
    each command is retried until acknowledged, which this stand-in board never does)."""
    sp = ActuatorSetpoint(0.3, -1.0, -1.0, 1.0, 1.0, math.nan)
    r = rig(lambda i: ModeOutput(FlightState.VTOL, "", sp))
    r.tick()  # the boards' state is read in the first tick: resumed, VTOL entered, its values sent
    assert r.core.resumed
    assert r.core.counters.actuator_commands == 1
    r.tick(250)  # 2.5 s more
    first = [c for c in r.p1.commands(MAV_CMD_DO_SET_ACTUATOR) if c.confirmation == 0]
    assert len(first) == 3  # 1 on entering, then only every ACTUATOR_KEEPALIVE_S (1 s), not at actuator_hz
    assert r.core.counters.actuator_commands == 3


def test_dry_run_sends_no_actuator_and_never_arms() -> None:
    sp = ActuatorSetpoint(0.3, -1.0, -1.0, 1.0, 1.0, 0.0)
    r = settled(rig(lambda i: ModeOutput(FlightState.ARMED, "", sp, want_armed_fc1=True, want_armed_fc2=True), True))
    r.tick(200)
    assert r.p1.commands(MAV_CMD_DO_SET_ACTUATOR) == []
    assert r.p1.commands(MAV_CMD_COMPONENT_ARM_DISARM) == []
    assert r.p2.commands(MAV_CMD_COMPONENT_ARM_DISARM) == []
    # computed and logged as they would have gone out: unchanged values as the 1 s keepalive
    assert r.core.counters.dry_run_actuator_values >= 2


class KeepRecords:
    """An InputRecorder (for the flight logs) that keeps what it is given."""

    def __init__(self) -> None:
        self.items: list[tuple[str, int, object]] = []

    def record(self, kind: str, t_ns: int, item: object) -> None:
        self.items.append((kind, t_ns, item))


def test_dry_run_logs_every_actuator_value_it_would_have_sent_and_says_so_on_stop() -> None:
    ticks = [0]

    def script(i: ModeInputs) -> ModeOutput:  # a rotor value that changes every tick: every cycle is sent
        ticks[0] += 1
        return ModeOutput(FlightState.ARMED, "", ActuatorSetpoint(0.001 * ticks[0], -1.0, -0.5, 1.0, 0.75, math.nan))

    r = settled(rig(script, True))  # set 6 NaN: "leave unchanged", nothing to log
    rec = KeepRecords()
    r.core.recorder = rec
    r.tick(100)  # 1 s: 50 actuator cycles at actuator_hz 50, each with new values
    logged = [(t, v) for kind, t, v in rec.items if kind == "dry_run_actuators"]
    assert 49 <= len(logged) <= 51
    assert len({v[0] for _t, v in logged}) == len(logged)  # each the value of its cycle
    sp = ActuatorSetpoint(logged[-1][1][0], -1.0, -0.5, 1.0, 0.75, math.nan)
    assert logged[-1][1] == pytest.approx(sp.as_params(), nan_ok=True)
    # the same values as NAMED_VALUE_FLOAT to FC1 (so in the tlog and FC1's ulog), none to FC2, no command
    nvf = [m for m in r.p1.sent if m.get_type() == "NAMED_VALUE_FLOAT" and m.name.startswith("dry_")]
    by_name: dict[str, list[float]] = {}
    for m in nvf:
        by_name.setdefault(m.name, []).append(m.value)
    assert sorted(by_name) == sorted(DRY_RUN_NAMES[:5])
    for k, name in enumerate(DRY_RUN_NAMES[:5]):
        assert len(by_name[name]) == len(logged)
        assert by_name[name] == pytest.approx([v[k] for _t, v in logged], rel=1e-6)  # float32 on the wire
    assert not [m for m in r.p2.sent if m.get_type() == "NAMED_VALUE_FLOAT" and m.name.startswith("dry_")]
    assert r.p1.commands(MAV_CMD_DO_SET_ACTUATOR) == []
    r.core.safe_stop(r.clock.monotonic_ns())
    assert r.p1.commands(MAV_CMD_DO_SET_ACTUATOR) == []
    said = [m.text for m in r.p1.sent if m.get_type() == "STATUSTEXT"]
    assert any("DRY RUN" in t and "no actuator command was sent" in t for t in said), said
    assert not any("driven to safe values" in t for t in said)


def test_stop_says_the_safe_values_went_out_only_when_they_did() -> None:
    r = settled(rig(lambda i: ModeOutput(FlightState.ARMED, "", ActuatorSetpoint(0.0, -1.0, -1.0, 1.0, 1.0, -1.0))))
    r.tick(5)
    r.core.safe_stop(r.clock.monotonic_ns())
    (last,) = r.p1.commands(MAV_CMD_DO_SET_ACTUATOR)[-1:]
    assert (last.param1, last.param2, last.param3) == (0.0, -1.0, -1.0)
    assert any("actuators driven to safe values" in m.text for m in r.p1.sent if m.get_type() == "STATUSTEXT")


def test_arm_request_without_force_and_repeated_slowly() -> None:
    r = settled(rig(idle(FlightState.ARMED, want_armed_fc1=True, want_armed_fc2=True)))
    r.tick(150)  # 1.5 s, boards stay disarmed
    for p in (r.p1, r.p2):
        arms = p.commands(MAV_CMD_COMPONENT_ARM_DISARM)
        assert 1 <= len(arms) <= 8  # one request plus its retries, then one more after ARM_RETRY_S
        assert all(a.param1 == 1.0 for a in arms)
        assert all(a.param2 == 0.0 for a in arms)


def test_kill_force_disarms_both_until_they_report_disarmed() -> None:
    r = settled(rig(idle(FlightState.KILL, force_disarm=True)))
    r.fc1_armed = r.fc2_armed = True
    r.tick(50)
    for p in (r.p1, r.p2):
        forced = p.commands(MAV_CMD_COMPONENT_ARM_DISARM)
        assert len(forced) >= 3  # repeated
        assert all((c.param1, c.param2) == (0.0, FORCE_DISARM_MAGIC) for c in forced)
    r.fc1_armed = r.fc2_armed = False
    r.tick(5)
    for p in (r.p1, r.p2):
        p.sent.clear()
    r.tick(50)
    for p in (r.p1, r.p2):
        assert [c for c in p.commands(MAV_CMD_COMPONENT_ARM_DISARM) if c.confirmation == 0] == []


def test_vtol_transition_only_when_extended_sys_state_differs() -> None:
    r = rig(idle(FlightState.FORWARD_FLIGHT, fc2_vtol_request=VtolMode.FW))
    r.tick(65)
    (cmd,) = [c for c in r.p2.commands(MAV_CMD_DO_VTOL_TRANSITION) if c.confirmation == 0]
    assert cmd.param1 == 4.0
    assert cmd.target_system == 2
    assert r.p1.commands(MAV_CMD_DO_VTOL_TRANSITION) == []
    r2 = settled(rig(idle(FlightState.VTOL, fc2_vtol_request=VtolMode.MC)))  # the boards report MC already
    r2.tick(200)
    assert r2.p2.commands(MAV_CMD_DO_VTOL_TRANSITION) == []


def test_events_become_statustext_on_both_links_and_ground_events() -> None:
    once: list[Event] = []

    def script(_: ModeInputs) -> ModeOutput:
        ev = tuple(once)
        once.clear()
        return ModeOutput(FlightState.VTOL, "", ActuatorSetpoint(), events=ev)

    r = settled(rig(script))
    once.append(Event("warning", "flip wing to SAME"))
    r.tick()
    for p in (r.p1, r.p2):
        (st,) = [m for m in p.take("STATUSTEXT") if m.text.startswith("flip wing")]
        assert st.severity == 4
    assert "flip wing to SAME" in r.ground.events


def test_heartbeat_custom_mode_is_the_state() -> None:
    r = settled(rig(idle(FlightState.ROTOR_SPIN_UP)))
    r.tick(110)
    hbs = r.p1.take("HEARTBEAT") + r.p2.take("HEARTBEAT")
    assert len(hbs) >= 2
    assert {h.custom_mode for h in hbs} == {int(FlightState.ROTOR_SPIN_UP)}


def test_rc_mapping_reaches_mode_inputs() -> None:
    r = settled(rig(idle()))
    r.rc[5] = 2000  # arm switch (channel 6) on
    r.rc[6] = 2000  # mode switch (channel 7) high
    r.rc[7] = 1750  # forward-thrust slider (channel 8)
    r.tick()
    i = r.modes.inputs[-1]
    assert i.forward_thrust_stick == pytest.approx(0.75)
    assert i.arm
    assert i.command is Command.FORWARD_FLIGHT
    assert not i.kill
    assert i.rc_ok
    assert i.fc1_link_up
    assert i.fc2_link_up
    assert i.landed
    assert i.vtol_state is VtolMode.MC
    r.rc[4] = 2000  # kill (channel 5)
    r.tick()
    assert r.modes.inputs[-1].kill


def test_ground_kill_wins_and_contradicting_arm_is_refused() -> None:
    r = settled(rig(idle()))
    r.ground.commands.append(GroundCommand(GroundCommandKind.ARM, "op", 1, "a1"))
    r.tick()
    assert r.ground.replies[-1][:2] == ("arm", False)
    assert "contradicts" in r.ground.replies[-1][2]
    assert not r.modes.inputs[-1].arm
    # the refusal is an event too: the events log, STATUSTEXT and the ground link's events name it
    (text,) = [t for t in r.ground.events if t.startswith("ground arm from op refused")]
    assert "contradicts" in text
    assert r.core.counters.ground_refused == 1
    r.ground.commands.append(GroundCommand(GroundCommandKind.KILL, "op", 2, "k1"))
    r.tick()
    assert r.ground.replies[-1][:2] == ("kill", True)
    assert r.modes.inputs[-1].kill
    r.tick(50)
    assert r.modes.inputs[-1].kill  # held for a moment, not a single tick
    r.tick(60)
    assert not r.modes.inputs[-1].kill


def test_ground_commands_refused_while_settling() -> None:
    r = rig(idle())
    r.ext_state = False
    r.ground.commands.append(GroundCommand(GroundCommandKind.VTOL, "op", 1, "v1"))
    r.tick()
    assert r.ground.replies == [("vtol", False, "daemon starting: reading the boards' state")]
    assert [t for t in r.ground.events if t.startswith("ground vtol from op refused: daemon starting")]
    assert r.core.counters.ground_refused == 1


def test_preflight_names_each_failure() -> None:
    r = settled(rig(idle()))
    r.tick()
    i = r.modes.inputs[-1]
    assert not i.preflight_ok
    assert "mocap unhealthy" in i.preflight_reason
    assert "fc1 battery voltage unknown" in i.preflight_reason
    assert "fc2 battery voltage unknown" in i.preflight_reason


def test_geofence_far_outside_kills_only_when_armed() -> None:
    r = settled(rig(idle(), geofence={"min_ned_m": [-1.0, -1.0, -2.0], "max_ned_m": [1.0, 1.0, 0.5]}))

    def fly(x: float) -> None:
        for _ in range(3):
            t = r.clock.monotonic_ns() + 10 * MS
            r.core.on_mocap(vicon_datagram(t // MS, (x, 0.0, 1.0)), t)
            r.tick()

    fly(1.5)
    assert not r.modes.inputs[-1].inside_geofence
    assert not r.modes.inputs[-1].kill
    fly(1.6)  # further out, same status: said once, not every tick as the distance grows
    assert sum("geofence" in e for e in r.ground.events) == 1
    fly(3.0)
    assert not r.modes.inputs[-1].kill  # disarmed: far outside is not a kill
    r.fc1_armed = True
    fly(3.1)
    assert r.modes.inputs[-1].kill


@pytest.mark.parametrize("angle", [0.0, 0.7, -2.5, 3.0])
def test_rotor_angle_from_bodies(angle: float) -> None:
    q_vehicle = quat_mul(axis_quat("z", 0.4), axis_quat("x", 0.1))
    q_rotor = quat_mul(q_vehicle, axis_quat("z", angle))
    assert rotor_angle_rad(q_vehicle, q_rotor) == pytest.approx(angle, abs=1e-9)


@pytest.mark.parametrize("flip", [0.0, 5.0, 95.0, 190.0, -5.0])
def test_wing_flip_from_bodies(flip: float) -> None:
    q_rotor = quat_mul(axis_quat("z", 1.2), axis_quat("z", 0.3))
    q_wing = quat_mul(q_rotor, axis_quat("x", math.radians(flip)))
    assert wing_flip_deg(q_rotor, q_wing) == pytest.approx(flip, abs=1e-9)


def test_settle_window_starts_at_the_first_tick_not_at_construction() -> None:
    """Under lockstep the clock jumps to the sim's time at the first tick: the window must still hold."""
    r = rig(idle(FlightState.VTOL, want_armed_fc1=True))
    r.clock.advance_s(40.0)  # a restart 40 s into a simulated flight
    r.ext_state = False  # FC2's state unknown: the core waits, at most settle_s + 5 s from its FIRST tick
    r.tick(30)
    assert not r.core.resumed
    assert r.p1.commands(MAV_CMD_COMPONENT_ARM_DISARM) == []
    r.tick(530)  # 5.5 s after the first tick: resumes with what it knows
    assert r.core.resumed


def test_armed_boards_resume_waits_for_the_rotor_speed() -> None:
    r = rig(idle(FlightState.VTOL))
    r.fc1_armed = r.fc2_armed = True
    fresh = r.b1.raw_rpm(0, 763.94)
    for _ in range(80):  # 0.8 s of ticks whose RAW_RPM is withheld (the stream not started yet)
        r.clock.advance_s(0.01)
        t = r.clock.monotonic_ns()
        r.p1.inject(r.b1.heartbeat(True))
        r.p2.inject(r.b2.heartbeat(True), r.b2.ext_state(3, 2))
        r.core.tick(t)
    assert not r.core.resumed
    r.p1.inject(fresh)
    r.tick()
    assert r.core.resumed
    assert r.modes.resumed_with[0].rotor_speed_rad_s is not None


def test_heartbeat_while_settling_says_booting_with_the_persisted_state(tmp_path: pytest.TempPathFactory) -> None:
    path = f"{tmp_path}/state.json"
    StateFile(path).write(FlightState.VTOL, 1.0, "x")
    r = rig(idle(FlightState.VTOL))
    r.ext_state = False  # still settling
    r.core._persisted = StateFile(path).read()
    r.tick(10)
    (hb, *_) = r.p1.take("HEARTBEAT")
    assert hb.system_status == 1  # MAV_STATE_BOOT: not in control yet
    assert hb.custom_mode == int(FlightState.VTOL)  # never a misleading DISARMED mid-flight
    r2 = rig(idle())
    r2.ext_state = False
    r2.tick(10)
    (hb2, *_) = r2.p1.take("HEARTBEAT")
    assert (hb2.system_status, hb2.custom_mode) == (1, 0)


def test_a_ground_kill_while_settling_is_accepted_and_acts_at_once() -> None:
    """A kill acts in any phase of a restart (issue 14): while settling it is not refused (before: refused
    and, since 40eb71d, not applied); it ends the settle and is in the same tick's inputs. A command that
    is answered is always the command that acted."""
    r = rig(idle())
    r.ext_state = False
    r.ground.commands.append(GroundCommand(GroundCommandKind.KILL, "op", 1, "k1"))
    r.tick()
    assert r.ground.replies == [("kill", True, "kill")]
    assert r.core.resumed
    assert r.modes.inputs[-1].kill
