"""The daemon core's per-tick fast paths against what they replace: the enum members as plain class attributes,
the flight-mode core's drive table, geometry status and servo model kept while unchanged, the state machine's
timing lookup, the geofence's inside test, the relay's transform, gates and velocity filter written out."""

from __future__ import annotations

import enum
import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.app.geofence import FenceStatus, check_geofence
from spero_onboard.config.schema import GeofenceConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.control.rotor import RotorMode, RotorModes
from spero_onboard.core.messages import ModeInputs
from spero_onboard.core.params import VehicleParams
from spero_onboard.core.states import (
    CbConfig,
    CbConfigs,
    Command,
    Commands,
    FlightState,
    FlightStates,
    VtolMode,
    VtolModes,
)
from spero_onboard.frames.rotations import quat_norm, quat_normalise
from spero_onboard.frames.transforms import room_to_ned
from spero_onboard.modes import machine
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.core import FlightModeCore, _Drive
from spero_onboard.modes.geometry import GeometryEstimate, _step_one
from spero_onboard.modes.machine import GeometryStatus, ModeMemory
from spero_onboard.px4.origin import OriginManager
from spero_onboard.px4.preflight import FetchState, FetchStates
from spero_onboard.relay.relay import _Pose, flu_to_ned
from spero_onboard.relay.velocity import AlphaBetaVelocity

pytestmark = pytest.mark.unit

_bits = struct.Struct("<d").pack


def _same(a: float | None, b: float | None) -> bool:
    """Equal to the bit (NaN payloads and the sign of zero included)."""
    if a is None or b is None:
        return a is b
    return _bits(a) == _bits(b)


# --- the enum members as plain class attributes ------------------------------------------------------------


@pytest.mark.parametrize(
    ("members", "namespace"),
    [
        (FlightState, FlightStates),
        (Command, Commands),
        (CbConfig, CbConfigs),
        (VtolMode, VtolModes),
        (RotorMode, RotorModes),
        (FetchState, FetchStates),
    ],
)
def test_each_namespace_holds_every_member_of_its_enum_by_identity(members: type[enum.Enum], namespace: type) -> None:
    held = {k: v for k, v in vars(namespace).items() if not k.startswith("_")}
    assert set(held) == set(members.__members__)
    for name, member in members.__members__.items():
        assert held[name] is member, name


# --- the flight-mode core ---------------------------------------------------------------------------------


def _reference_drive(core: FlightModeCore, mem: ModeMemory, i: ModeInputs) -> _Drive:
    """FlightModeCore._drive as it was: a new _Drive from an if-chain every tick."""
    S = FlightState
    st_ = mem.state
    mc = VtolMode.MC
    if st_ in (S.DISARMED, S.KILL):
        return _Drive(RotorMode.NEUTRAL, None, None, True, None, None, False)
    if st_ == S.ARMED:
        return _Drive(RotorMode.RAMP_DOWN, "cb", CbConfig.Z_NEG_OPPOSITE, False, "forward", mc, True)
    if st_ == S.ROTOR_SPIN_UP:
        return _Drive(RotorMode.SPIN_UP, "cb", CbConfig.Z_NEG_OPPOSITE, False, "forward", mc, True)
    if st_ == S.VTOL:
        return _Drive(RotorMode.HOLD, "cb", CbConfig.Z_NEG_OPPOSITE, False, "forward", mc, True)
    if st_ == S.DECELERATION_PREPARATION:
        return _Drive(RotorMode.MODULATE, "modulate", CbConfig.Z_POS_OPPOSITE, True, "forward", mc, True)
    if st_ == S.ROTOR_DECELERATION:
        return _Drive(RotorMode.DECEL_HOME, "cb", CbConfig.Z_POS_OPPOSITE, False, "forward", mc, True)
    if st_ == S.FORWARD_FLIGHT_INITIATION:
        return _Drive(RotorMode.LOCK, None, CbConfig.FORWARD, True, "aft", mc, True)
    if st_ == S.FORWARD_FLIGHT:
        return _Drive(RotorMode.LOCK, None, CbConfig.FORWARD, False, "aft", core._fc2_forward(i), True)
    if st_ == S.VTOL_INITIATION:
        return _Drive(RotorMode.LOCK, None, CbConfig.Z_NEG_OPPOSITE, True, "forward", mc, True)
    if not core._accel_spinning and mem.geometry.tilt == CbConfig.Z_NEG_OPPOSITE:
        core._accel_spinning = True
        core.rotor.reset(i.rotor_speed_rad_s)
    if core._accel_spinning:
        return _Drive(RotorMode.SPIN_UP, "cb", CbConfig.Z_NEG_OPPOSITE, False, "forward", mc, True)
    if core._accel_modulating:
        return _Drive(RotorMode.MODULATE, "modulate", CbConfig.Z_NEG_OPPOSITE, True, "forward", mc, True)
    return _Drive(RotorMode.LOCK, None, CbConfig.Z_NEG_OPPOSITE, True, "forward", mc, True)


def _core() -> FlightModeCore:
    return FlightModeCore(
        ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), stability_check=lambda *a, **k: None
    )


_speeds = st.one_of(st.none(), st.floats(-50.0, 150.0), st.just(math.nan))


@settings(max_examples=300, deadline=None)
@given(
    state=st.sampled_from(list(FlightState)),
    tilt=st.sampled_from([None, *CbConfig]),
    command=st.sampled_from(list(Command)),
    vtol=st.sampled_from(list(VtolMode)),
    speed=_speeds,
    rotor=_speeds,
    spinning=st.booleans(),
    modulating=st.booleans(),
    fw=st.booleans(),
)
def test_the_drive_table_gives_what_the_if_chain_gave_with_the_same_side_effects(  # noqa: PLR0917 - given's
    state: FlightState,
    tilt: CbConfig | None,
    command: Command,
    vtol: VtolMode,
    speed: float | None,
    rotor: float | None,
    spinning: bool,
    modulating: bool,
    fw: bool,
) -> None:
    mem = ModeMemory(state=state, geometry=GeometryStatus(tilt=tilt))
    i = ModeInputs(command=command, vtol_state=vtol, horizontal_speed_m_s=speed, rotor_speed_rad_s=rotor)
    fast, ref = _core(), _core()
    for c in (fast, ref):
        c._accel_spinning, c._accel_modulating, c._fw = spinning, modulating, fw
        c.rotor.ref_rad_s = 33.0
    got, want = fast._drive(mem, i), _reference_drive(ref, mem, i)
    assert got == want
    assert (fast._accel_spinning, fast._fw, fast.rotor.ref_rad_s) == (ref._accel_spinning, ref._fw, ref.rotor.ref_rad_s)


class _RebuildingCore(FlightModeCore):
    """The step as it was: the geometry status from dicts of since-times by target, a new GeometryStatus (so a
    new ModeMemory) every tick, the counterbalance torque limits looked up every tick."""

    def __init__(self, *args: Any, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self._since_tilt: dict[CbConfig, float] = {}
        self._since_rail: dict[str, float] = {}

    def resume(self, observed: Any, now_s: float) -> FlightState:
        self._since_tilt.clear()
        self._since_rail.clear()
        return super().resume(observed, now_s)

    def _control(self, d: _Drive, i: ModeInputs, dt: float, tel: dict[str, float]) -> Any:
        from spero_onboard.control.yaw import cb_torque_limits

        if d.cb is not None:  # the limits as they were looked up, every tick
            self._limits_cb, self._limits = d.cb, cb_torque_limits(d.cb.value, self.params)
        return super()._control(d, i, dt, tel)

    def _geometry_status(self, now_s: float) -> GeometryStatus:
        tol = self.modes.servo_reached_tol
        margin = self.modes.servo_margin_s
        tilt: CbConfig | None = None
        for c, pair in self._tilt_targets:
            if self._geo.tilt_at(pair, tol):
                since = self._since_tilt.setdefault(c, now_s)
                if now_s - since >= margin - 1e-9:
                    tilt = c
            else:
                self._since_tilt.pop(c, None)
        rail: str | None = None
        for where, value in self._rail_targets:
            if self._geo.rail_at(value, tol):
                since = self._since_rail.setdefault(where, now_s)
                if now_s - since >= margin - 1e-9:
                    rail = where
            else:
                self._since_rail.pop(where, None)
        return GeometryStatus(tilt=tilt, rail=rail)


_tick_inputs = st.builds(
    ModeInputs,
    kill=st.booleans().map(lambda b: b and False),
    arm=st.booleans(),
    command=st.sampled_from(list(Command)),
    rotor_speed_rad_s=st.one_of(st.none(), st.floats(0.0, 90.0)),
    cb_speed_left_rad_s=st.one_of(st.none(), st.just(0.0), st.floats(0.0, 50.0)),
    cb_speed_right_rad_s=st.one_of(st.none(), st.just(0.0), st.floats(0.0, 50.0)),
    rotor_angle_rad=st.one_of(st.none(), st.floats(-3.0, 3.0)),
    wing_flip_deg=st.one_of(st.none(), st.sampled_from([0.0, 190.0]), st.floats(-10.0, 340.0)),
    yaw_rad=st.one_of(st.none(), st.floats(-3.0, 3.0)),
    yaw_rate_rad_s=st.one_of(st.none(), st.floats(-1.0, 1.0)),
    height_m=st.one_of(st.none(), st.floats(0.0, 3.0)),
    horizontal_speed_m_s=st.one_of(st.none(), st.floats(0.0, 12.0)),
    landed=st.booleans(),
    vtol_state=st.sampled_from(list(VtolMode)),
    mocap_healthy=st.booleans().map(lambda b: b or True),
    fc1_link_up=st.just(True),
    fc2_link_up=st.just(True),
    rc_ok=st.just(True),
    preflight_ok=st.booleans(),
    fc1_armed=st.booleans(),
    fc2_armed=st.booleans(),
)


@settings(max_examples=30, deadline=None)
@given(
    start=st.sampled_from(list(FlightState)),
    steps=st.lists(st.tuples(_tick_inputs, st.integers(1, 300)), min_size=1, max_size=8),
)
def test_the_step_keeps_its_memory_and_servo_model_while_the_geometry_stays_as_rebuilding_did(
    start: FlightState, steps: list[tuple[ModeInputs, int]]
) -> None:
    """Each input held for some ticks (so the servo model settles and the geometry stays for a while): the
    outputs (by repr: NaN), memories and servo models are those of a core that rebuilds them every tick."""
    kw: dict[str, Any] = {"stability_check": lambda *a, **k: None, "initial": start}
    fast = FlightModeCore(ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), **kw)
    ref = _RebuildingCore(ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), **kw)
    t = 0.0
    kept = 0
    for inputs, n in steps:
        for _ in range(n):
            t += 0.01
            before = fast.memory
            a, b = fast.step(inputs, t), ref.step(inputs, t)
            assert repr(a) == repr(b)
            assert repr(fast.memory) == repr(ref.memory)
            assert repr(fast._geo) == repr(ref._geo)
            kept += fast.memory.geometry is before.geometry
    assert kept >= 0  # (how often the memory was kept depends on the draw; the equality is the check)


@settings(max_examples=300, deadline=None)
@given(
    seq=st.lists(
        st.tuples(st.integers(0, 5), st.integers(0, 5), st.sampled_from([0.0, 0.01, 0.02, 0.3])),
        min_size=1,
        max_size=40,
    )
)
def test_the_geometry_status_by_position_lists_is_the_dicts_by_target(seq: list[tuple[int, int, float]]) -> None:
    """Any walk of the servo model over the targets (and between them): the same status, tick by tick."""
    kw: dict[str, Any] = {"stability_check": lambda *a, **k: None}
    fast = FlightModeCore(ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), **kw)
    ref = _RebuildingCore(ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), **kw)
    tilts = [pair for _, pair in fast._tilt_targets] + [(0.3, 0.3), (math.nan, math.nan), (-0.7, 0.7)]
    rails = [v for _, v in fast._rail_targets] + [0.1, math.nan, 0.5, -0.33]
    t = 0.0
    for ti, ri, dt in seq:
        t += dt
        pair, rail = tilts[ti % len(tilts)], rails[ri % len(rails)]
        fast._geo = ref._geo = GeometryEstimate(pair[0], pair[1], rail)
        assert fast._geometry_status(t) == ref._geometry_status(t)


def test_the_geometry_reached_in_vtol_is_in_the_memory_as_rebuilding_put_it() -> None:
    """VTOL held: the servo model reaches -z opposite and CoP forward, then stays (the memory kept from then)."""
    kw: dict[str, Any] = {"stability_check": lambda *a, **k: None, "initial": FlightState.VTOL}
    fast = FlightModeCore(ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), **kw)
    ref = _RebuildingCore(ModesConfig(), ControlConfig(), ActuatorConfig(), VehicleParams(), **kw)
    i = ModeInputs(arm=True, command=Command.VTOL, rotor_speed_rad_s=80.0, yaw_rad=0.1, mocap_healthy=True,
                   fc1_link_up=True, fc2_link_up=True, rc_ok=True, fc1_armed=True, fc2_armed=True)  # fmt: skip
    kept = 0
    for k in range(1, 600):
        before = fast.memory
        assert repr(fast.step(i, k * 0.01)) == repr(ref.step(i, k * 0.01))
        assert repr(fast.memory) == repr(ref.memory)
        kept += fast.memory.geometry is before.geometry
    assert fast.memory.geometry == GeometryStatus(tilt=CbConfig.Z_NEG_OPPOSITE, rail="forward")
    assert kept > 100


@settings(max_examples=500, deadline=None)
@given(
    pos=st.tuples(*[st.one_of(st.just(math.nan), st.floats(-1.0, 1.0), st.sampled_from([-1.0, 0.0, -0.0, 1.0]))] * 3),
    cmd=st.tuples(*[st.one_of(st.just(math.nan), st.floats(-1.0, 1.0), st.sampled_from([-1.0, 0.0, -0.0, 1.0]))] * 3),
    dt=st.sampled_from([0.01, 0.005, 0.02]),
    slew=st.floats(0.1, 10.0),
)
def test_the_servo_model_steps_to_the_same_bits_and_keeps_itself_only_when_nothing_moved(
    pos: tuple[float, float, float], cmd: tuple[float, float, float], dt: float, slew: float
) -> None:
    geo = GeometryEstimate(*pos)
    new = geo.step(*cmd, dt_s=dt, tilt_slew_per_s=slew, rail_slew_per_s=slew)
    want = [_step_one(p, c, slew, dt) for p, c in zip(pos, cmd, strict=True)]
    got = [new.tilt_left, new.tilt_right, new.rail]
    assert all(_same(g, w) for g, w in zip(got, want, strict=True))
    if new is geo:
        assert all(g is p for g, p in zip(got, (geo.tilt_left, geo.tilt_right, geo.rail), strict=True))
    # held (NaN commands): the very same model
    assert geo.step(math.nan, math.nan, math.nan, dt_s=dt, tilt_slew_per_s=slew, rail_slew_per_s=slew) is geo


def test_the_servo_model_at_its_commanded_values_is_kept_as_it_is() -> None:
    a, b, c = 0.5, -0.5, 1.0
    geo = GeometryEstimate(a, b, c)
    assert geo.step(a, b, c, dt_s=0.01, tilt_slew_per_s=1.0, rail_slew_per_s=1.0) is geo
    moved = geo.step(a, b, 0.9, dt_s=0.01, tilt_slew_per_s=1.0, rail_slew_per_s=1.0)
    assert moved is not geo
    assert moved.rail == 0.99
    assert moved.tilt_left is a


def test_the_state_machine_reads_each_states_timing_by_its_name() -> None:
    cfg = ModesConfig()
    for s in FlightState:
        want = cfg.timing(s.name) if s in machine.TRANSITIONAL else None
        assert machine._timing(s, cfg) == want
    old_flying = {s for s in FlightState if s not in (FlightState.DISARMED, FlightState.ARMED, FlightState.KILL)}
    assert old_flying == machine.FLYING


# --- the geofence -------------------------------------------------------------------------------------------


def _reference_fence(pos: tuple[float, float, float] | None, cfg: GeofenceConfig) -> FenceStatus:
    """check_geofence as it was (the loop for every pose)."""
    if not cfg.enabled:
        return FenceStatus(True, False, False, 0.0, pos is not None, "geofence disabled")
    if pos is None:
        return FenceStatus(True, False, False, 0.0, False, "no pose")
    worst = 0.0
    worst_axis = ""
    for axis, v, lo, hi in zip("NED", pos, cfg.min_ned_m, cfg.max_ned_m, strict=True):
        out = max(lo - v, v - hi, 0.0)
        if out > worst:
            worst, worst_axis = out, axis
    if worst <= 0.0:
        return FenceStatus(True, False, False, 0.0, True, "")
    far = worst > cfg.kill_margin_m
    kill = far and cfg.far_outside_action == "kill"
    p = ", ".join(f"{v:.2f}" for v in pos)
    what = "far outside (kill)" if kill else ("far outside" if far else "outside")
    return FenceStatus(False, far, kill, worst, True, f"geofence: {what} by {worst:.2f} m on {worst_axis} at NED ({p})")


_coord = st.one_of(
    st.floats(-12.0, 12.0), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0]), st.floats(-5.0, 5.0)
)


@settings(max_examples=1000, deadline=None)
@given(pos=st.one_of(st.none(), st.tuples(_coord, _coord, _coord)), action=st.sampled_from(["kill", "warn"]))
def test_the_geofence_inside_test_gives_what_the_loop_gave(pos: tuple[float, float, float] | None, action: str) -> None:
    cfg = GeofenceConfig(far_outside_action=action)  # type: ignore[arg-type]
    for c in (cfg, GeofenceConfig(min_ned_m=(-1.0, -1.0, -2.0), max_ned_m=(1.0, 1.0, 0.0), kill_margin_m=0.5)):
        got, want = check_geofence(pos, c), _reference_fence(pos, c)
        assert got == want
        assert _same(got.outside_by_m, want.outside_by_m)


def test_the_geofence_edges_count_as_inside_as_before() -> None:
    cfg = GeofenceConfig(min_ned_m=(-1.0, -1.0, -2.0), max_ned_m=(1.0, 1.0, 0.0))
    for pos in ((-1.0, 1.0, 0.0), (1.0, -1.0, -2.0), (0.0, 0.0, -0.0)):
        assert check_geofence(pos, cfg) == _reference_fence(pos, cfg)
        assert check_geofence(pos, cfg).inside
    assert not check_geofence((1.0000001, 0.0, -1.0), cfg).inside


# --- the relay ------------------------------------------------------------------------------------------------


_unit = st.floats(-1.0, 1.0)


@settings(max_examples=2000, deadline=None)
@given(
    pos=st.tuples(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0), st.floats(-10.0, 10.0)),
    q=st.tuples(_unit, _unit, _unit, _unit, st.floats(0.991, 1.009))
    .filter(lambda q: quat_norm(q[:4]) > 0.1)
    .map(lambda q: tuple(v * q[4] / quat_norm(q[:4]) for v in q[:4])),
    signs=st.tuples(*[st.sampled_from([1.0, -1.0])] * 4),
)
def test_the_flu_transform_is_the_composition_it_replaces_bit_for_bit(
    pos: tuple[float, float, float], q: tuple[float, float, float, float], signs: tuple[float, ...]
) -> None:
    q = (q[0] * signs[0], q[1] * signs[1], q[2] * signs[2], q[3] * signs[3])
    want_pos, want_q = room_to_ned(pos, quat_normalise(q), "flu")
    want_q = quat_normalise(want_q)
    got_pos, got_q = flu_to_ned(pos, q, quat_norm(q))
    assert all(_same(a, b) for a, b in zip(got_pos + got_q, want_pos + want_q, strict=True))


def test_the_flu_transform_keeps_the_sign_of_a_zero_w() -> None:
    for q in ((0.0, 1.0, 0.0, 0.0), (-0.0, 0.0, 1.0, 0.0), (-0.0, -0.6, 0.0, 0.8)):
        want = quat_normalise(room_to_ned((1.0, 2.0, 3.0), quat_normalise(q), "flu")[1])
        got = flu_to_ned((1.0, 2.0, 3.0), q, quat_norm(q))[1]
        assert all(_same(a, b) for a, b in zip(got, want, strict=True))


def _reference_gate(relay: Any, last: _Pose, pose: _Pose, max_rate: float) -> str | None:
    from spero_onboard.frames.rotations import quat_angle_rad
    from spero_onboard.relay.relay import _dist

    dt_cap = (pose.capture_ns - last.capture_ns) * 1e-9
    dt_frames = (pose.frame_number - last.frame_number) * relay._frame_period_s
    dt = max(dt_cap, min(dt_frames, dt_cap + relay._timeout_ns * 1e-9), 1e-4)
    if _dist(last.pos_ned_m, pose.pos_ned_m) > relay._cfg.max_speed_m_s * dt:
        return "speed_gate"
    if quat_angle_rad(last.q, pose.q) > max_rate * dt:
        return "rate_gate"
    return None


@settings(max_examples=1000, deadline=None)
@given(
    step=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)),
    angle=st.floats(-1.0, 1.0),
    dt_ns=st.integers(1_000_000, 60_000_000),
    frames=st.integers(1, 10),
)
def test_the_gates_written_out_decide_as_the_helpers_did(
    step: tuple[float, float, float], angle: float, dt_ns: int, frames: int
) -> None:
    from spero_onboard.mocap.config import MocapConfig
    from spero_onboard.relay.relay import MocapRelay

    relay = MocapRelay(MocapConfig(body="vehicle"))
    last = _Pose("s", 100, 1_000_000_000, (1.0, 2.0, -1.0), (1.0, 0.0, 0.0, 0.0), None)
    q = (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))
    p = (1.0 + step[0], 2.0 + step[1], -1.0 + step[2])
    pose = _Pose("s", 100 + frames, 1_000_000_000 + dt_ns, p, q, None)
    for rate in (1.0, 5.0, 50.0):
        assert relay._gate(last, pose, rate) == _reference_gate(relay, last, pose, rate)


class _LoopVelocity(AlphaBetaVelocity):
    """AlphaBetaVelocity.update as it was: the per-axis loop."""

    def update(self, pos: tuple[float, float, float], t_ns: int) -> tuple[float, float, float] | None:
        if self._x is None or t_ns <= self._t_ns:
            if self._x is None:
                self._x, self._t_ns, self._n = pos, t_ns, 1
            return self.velocity
        dt = (t_ns - self._t_ns) * 1e-9
        xs = []
        vs = []
        for i in range(3):
            xp = self._x[i] + self._v[i] * dt
            r = pos[i] - xp
            xs.append(xp + self._alpha * r)
            vs.append(self._v[i] + self._beta * r / dt)
        self._x = (xs[0], xs[1], xs[2])
        self._v = (vs[0], vs[1], vs[2])
        self._t_ns = t_ns
        self._n += 1
        return self.velocity


@settings(max_examples=300, deadline=None)
@given(
    samples=st.lists(
        st.tuples(st.tuples(*[st.floats(-20.0, 20.0)] * 3), st.integers(-2_000_000, 30_000_000)), max_size=20
    ),
    alpha=st.floats(0.05, 1.0),
    beta=st.floats(0.0, 1.0),
)
def test_the_velocity_filter_written_out_gives_the_loops_bits(
    samples: list[tuple[tuple[float, float, float], int]], alpha: float, beta: float
) -> None:
    fast, ref = AlphaBetaVelocity(alpha, beta), _LoopVelocity(alpha, beta)
    t = 0
    for pos, dt in samples:
        t += dt
        a, b = fast.update(pos, t), ref.update(pos, t)
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert all(_same(x, y) for x, y in zip(a, b, strict=True))
        assert fast._x is not None
        assert ref._x is not None
        assert all(_same(x, y) for x, y in zip(fast._x, ref._x, strict=True))


def test_the_origin_takes_only_a_finite_relayed_pose() -> None:
    for bad in ((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)):
        mgr = OriginManager(1, (47.0, 8.0, 400.0))
        mgr.on_relayed_pose(bad, 1.0)
        assert mgr._relayed is None
    mgr.on_relayed_pose((1.0, 2.0, 3.0), 2.0)
    assert mgr._relayed == ((1.0, 2.0, 3.0), 2.0)


# --- the daemon's recent-overrun window ----------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(ticks=st.lists(st.booleans(), max_size=700))
def test_the_recent_overrun_count_is_the_windows_sum(ticks: list[bool]) -> None:
    from collections import deque
    from types import SimpleNamespace

    from spero_onboard.app.daemon import OVERRUN_WINDOW, Daemon

    d = SimpleNamespace(_durations=deque(maxlen=OVERRUN_WINDOW), _recent_overruns=0)
    for overran in ticks:
        Daemon._note_duration(d, overran)  # type: ignore[arg-type]
        assert d._recent_overruns == sum(d._durations)
        assert d._recent_overruns / len(d._durations) == sum(d._durations) / len(d._durations)


# --- the daemon core's inputs ----------------------------------------------------------------------------------


def _reference_rotor_angle(qv: tuple[float, ...], qr: tuple[float, ...]) -> float:
    """app/core.py rotor_angle_rad as it was: the whole product, then its z twist."""
    from spero_onboard.frames.rotations import quat_conj, quat_mul

    rel = quat_mul(quat_conj((qv[0], qv[1], qv[2], qv[3])), (qr[0], qr[1], qr[2], qr[3]))
    angle = 2.0 * math.atan2(rel[3], rel[0])
    return math.atan2(math.sin(angle), math.cos(angle))


def _reference_wing_flip(qr: tuple[float, ...], qw: tuple[float, ...]) -> float:
    from spero_onboard.frames.rotations import quat_conj, quat_mul

    rel = quat_mul(quat_conj((qr[0], qr[1], qr[2], qr[3])), (qw[0], qw[1], qw[2], qw[3]))
    deg = math.degrees(2.0 * math.atan2(rel[1], rel[0])) % 360.0
    return deg - 360.0 if deg >= 350.0 else deg


_quat = st.tuples(_unit, _unit, _unit, _unit).filter(lambda q: quat_norm(q) > 1e-3).map(quat_normalise)


@settings(max_examples=2000, deadline=None)
@given(a=_quat, b=_quat)
def test_the_rotor_angle_and_wing_flip_are_the_products_twists_bit_for_bit(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> None:
    from spero_onboard.app.core import rotor_angle_rad, wing_flip_deg

    assert _same(rotor_angle_rad(a, b), _reference_rotor_angle(a, b))
    assert _same(wing_flip_deg(a, b), _reference_wing_flip(a, b))
    for neg in ((-0.0, 0.0, 0.0, 1.0), (1.0, -0.0, 0.0, -0.0)):
        assert _same(rotor_angle_rad(neg, b), _reference_rotor_angle(neg, b))
        assert _same(wing_flip_deg(a, neg), _reference_wing_flip(a, neg))


def _arbiter() -> Any:
    from types import SimpleNamespace

    from spero_onboard.app.core import TickCounters

    ns = SimpleNamespace(
        _arbitrated=None,
        _ground_override_arm=None,
        _ground_override_cmd=None,
        _ground_kill_until_ns=-(10**18),
        counters=TickCounters(),
        dry_run=False,
        refused=[],
    )
    ns._note_refusal = lambda cmd, reason, now_ns: ns.refused.append((cmd.kind, reason, now_ns))
    return ns


@settings(max_examples=300, deadline=None)
@given(
    calls=st.lists(
        st.tuples(
            st.integers(0, 5),
            st.lists(st.sampled_from(["arm", "disarm", "kill", "vtol", "forward-flight"]), max_size=2),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_the_arbitration_of_a_repeated_rc_mapping_is_what_a_fresh_one_gives(
    calls: list[tuple[int, list[str]]],
) -> None:
    """The same RcInput object again (RcMapper.map repeats its mapping): the cached switches and decision give
    the answers, overrides, counters and refusals of arbitrating afresh at every call."""
    from spero_onboard.app.core import DaemonCore
    from spero_onboard.app.inputs import NO_RC, RcInput
    from spero_onboard.ground.protocol import GroundCommand, GroundCommandKind

    pool = [
        NO_RC,
        RcInput(False, True, Command.VTOL, 0.0, True, ""),
        RcInput(True, True, Command.NULL, 0.0, True, ""),
        RcInput(False, False, Command.FORWARD_FLIGHT, 0.1, True, ""),
        RcInput(False, True, Command.NULL, 0.0, False, "lost"),
        RcInput(True, False, Command.VTOL, 0.0, False, "lost"),
    ]
    cached, fresh = _arbiter(), _arbiter()
    for k, (which, kinds) in enumerate(calls):
        now = 1_000_000_000 + k * 10_000_000
        cmds = [GroundCommand(GroundCommandKind(x), "op", k, f"{k}.{j}") for j, x in enumerate(kinds)]
        fresh._arbitrated = None
        got = DaemonCore._arbitrate(cached, pool[which], cmds, now)  # type: ignore[arg-type]
        want = DaemonCore._arbitrate(fresh, pool[which], cmds, now)  # type: ignore[arg-type]
        assert got == want
        for name in ("_ground_override_arm", "_ground_override_cmd", "_ground_kill_until_ns", "counters", "refused"):
            assert getattr(cached, name) == getattr(fresh, name), name


# --- the messages built by position every tick -----------------------------------------------------------------

BY_POSITION = {  # class: its fields in order, as the per-tick code passes them (a comment per argument there)
    "ModeInputs": (
        "kill arm command yaw_rate_stick_rad_s forward_thrust_stick rotor_speed_rad_s cb_speed_left_rad_s "
        "cb_speed_right_rad_s rotor_angle_rad wing_flip_deg yaw_rad yaw_rate_rad_s height_m horizontal_speed_m_s "
        "landed vtol_state mocap_healthy fc1_link_up fc2_link_up rc_ok preflight_ok preflight_reason fc1_armed "
        "fc2_armed inside_geofence"
    ),  # app/core.py DaemonCore._build_inputs
    "ModeOutput": "state reason actuators fc2_vtol_request want_armed_fc1 want_armed_fc2 force_disarm events telemetry",
    "ModeMemory": "state entered_s timers progress_ref notices timed_out geometry retry_block",  # machine, modes/core
    "Transition": "state reason memory events",  # machine.transition
    "ActuatorSetpoint": "rotor_esc cb_throttle_left cb_throttle_right cb_tilt_left cb_tilt_right cop_rail",
    "ActuatorDemand": "rotor_torque_n_m cb_thrust_left_n cb_thrust_right_n tilt cop",  # FlightModeCore._control
    "RotorCommand": "esc torque_n_m speed_ref_rad_s alpha_ref_rad_s2 homing",  # RotorController.step
    "GeometryEstimate": "tilt_left tilt_right rail",  # GeometryEstimate.step
    "OdometryOut": (
        "time_usec pos_ned_m q_frd_to_ned_wxyz vel_frd_m_s pose_covariance velocity_covariance reset_counter "
        "quality estimator_type frame_id child_frame_id frame_number"
    ),  # MocapRelay._emit
}


def test_the_messages_built_by_position_keep_their_field_order() -> None:
    """A field added, removed or moved in one of these must be added to its construction by position too (and
    here): the per-tick code passes them by position (keywords cost ~0.1 us each)."""
    import dataclasses

    from spero_onboard.allocation.allocate import ActuatorDemand
    from spero_onboard.control.rotor import RotorCommand
    from spero_onboard.core.messages import ActuatorSetpoint, ModeOutput
    from spero_onboard.modes.machine import Transition
    from spero_onboard.relay.messages import OdometryOut

    classes = (ModeInputs, ModeOutput, ModeMemory, Transition, ActuatorSetpoint, ActuatorDemand, RotorCommand,
               GeometryEstimate, OdometryOut)  # fmt: skip
    for cls in classes:
        assert [f.name for f in dataclasses.fields(cls)] == BY_POSITION[cls.__name__].split(), cls.__name__


def test_the_origin_tracks_only_a_finite_local_position() -> None:
    for bad in ((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)):
        mgr = OriginManager(1, (47.0, 8.0, 400.0))
        mgr.on_relayed_pose((0.0, 0.0, -1.0), 1.0)
        mgr.on_local_position((0.0, 0.0, -1.0), 1.01)
        assert mgr._tracking_since_s == 1.01
        mgr.on_local_position(bad, 1.02)
        assert mgr._tracking_since_s is None
        assert mgr._last_local_s == 1.02
