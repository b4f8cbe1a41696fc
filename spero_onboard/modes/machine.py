"""The 11-state machine of SPEC section 4 as a pure transition function.

``transition(mem, inputs, now_s, cfg)`` never reads a clock and never mutates: it returns the next
state, the reason, the new memory and the events (state changes, refusals, aborts, warnings, the wing
flip announcements). Refusals and warnings are "notices": each distinct text is emitted once while it
holds, and again only after it has cleared.

Geometry that is not measured (tilt servos, CoP rail) arrives in ``ModeMemory.geometry`` from the
core's servo model; the wing flip and every speed come from ``ModeInputs``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from spero_onboard.core.frozen import fast_init
from spero_onboard.core.messages import Event, ModeInputs
from spero_onboard.core.states import CbConfig, CbConfigs, Command, Commands, FlightState, FlightStates
from spero_onboard.modes.config import ModesConfig, StateTiming

S = FlightStates  # the members as plain class attributes (core/states.py: ~0.15 us less a lookup)

ALLOWED_SUCCESSORS: dict[FlightState, frozenset[FlightState]] = {
    S.DISARMED: frozenset({S.ARMED, S.KILL}),
    S.ARMED: frozenset({S.DISARMED, S.ROTOR_SPIN_UP, S.KILL}),
    S.ROTOR_SPIN_UP: frozenset({S.VTOL, S.ARMED, S.KILL}),
    S.VTOL: frozenset({S.DECELERATION_PREPARATION, S.ARMED, S.KILL}),
    S.DECELERATION_PREPARATION: frozenset({S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION, S.KILL}),
    S.ROTOR_DECELERATION: frozenset({S.FORWARD_FLIGHT_INITIATION, S.ROTOR_ACCELERATION, S.KILL}),
    S.FORWARD_FLIGHT_INITIATION: frozenset({S.FORWARD_FLIGHT, S.VTOL_INITIATION, S.KILL}),
    S.FORWARD_FLIGHT: frozenset({S.VTOL_INITIATION, S.KILL}),
    S.VTOL_INITIATION: frozenset({S.ROTOR_ACCELERATION, S.FORWARD_FLIGHT_INITIATION, S.ARMED, S.KILL}),
    S.ROTOR_ACCELERATION: frozenset({S.VTOL, S.ARMED, S.KILL}),
    S.KILL: frozenset({S.DISARMED}),
}
"""The paper's order: every state's possible successors (including the aborts and KILL)."""

TRANSITIONAL: frozenset[FlightState] = frozenset(
    {
        S.ROTOR_SPIN_UP,
        S.DECELERATION_PREPARATION,
        S.ROTOR_DECELERATION,
        S.FORWARD_FLIGHT_INITIATION,
        S.VTOL_INITIATION,
        S.ROTOR_ACCELERATION,
    }
)

#: the states that fly: disarm only through kill there
FLYING: frozenset[FlightState] = frozenset(
    {
        S.ROTOR_SPIN_UP,
        S.VTOL,
        S.DECELERATION_PREPARATION,
        S.ROTOR_DECELERATION,
        S.FORWARD_FLIGHT_INITIATION,
        S.FORWARD_FLIGHT,
        S.VTOL_INITIATION,
        S.ROTOR_ACCELERATION,
    }
)
#: each transitional state's name (``ModesConfig.timing``'s key), read once: ``.name`` is a Python-level property
_TIMING_NAMES: dict[FlightState, str] = {st: st.name for st in TRANSITIONAL}

_NO_NOTICES: frozenset[str] = frozenset()

FLIP_TO_SAME = "flip wing to SAME"
FLIP_TO_OPPOSITE = "flip wing to OPPOSITE"
DISARM_IN_AIR = "disarm refused: airborne, disarm in the air only through kill"


@fast_init
@dataclass(frozen=True, slots=True)
class GeometryStatus:
    """Model-reached geometry (from the core's servo model, after its margin): None = between / unknown."""

    tilt: CbConfig | None = None
    rail: str | None = None  # "forward" | "aft"


@fast_init
@dataclass(frozen=True, slots=True)
class ModeMemory:
    state: FlightState = S.DISARMED
    entered_s: float = 0.0
    # guard name -> time it became (and stayed) true
    timers: tuple[tuple[str, float], ...] = ()
    # progress check: (window start time, error then)
    progress_ref: tuple[float, float] | None = None
    # notices (refusals, warnings) currently active: each is emitted once when it appears
    notices: frozenset[str] = frozenset()
    timed_out: bool = False
    geometry: GeometryStatus = field(default_factory=GeometryStatus)
    # after an automatic abort (loss, timeout, no progress) with the pilot's command still asking for the
    # aborted direction, or after a daemon restart: (that command, why it is blocked). The direction is
    # refused until the command is seen to differ (the pilot moved the mode switch out and back), so an
    # abort is never retried silently and a restarted daemon never starts a transition by itself.
    retry_block: tuple[Command, str] | None = None


@fast_init
@dataclass(frozen=True, slots=True)
class Transition:
    state: FlightState
    reason: str  # why the state changed ("" when it did not)
    memory: ModeMemory
    events: tuple[Event, ...] = ()

    @property
    def changed(self) -> bool:
        return bool(self.reason)


# --- guards -------------------------------------------------------------------------------------


class _Ctx:
    """Per-tick working set: the timers seen this tick and the notices raised."""

    def __init__(self, mem: ModeMemory, now_s: float, cfg: ModesConfig, command: Command) -> None:
        self.old = dict(mem.timers)
        self.new: dict[str, float] = {}
        self.now_s = now_s
        self.cfg = cfg
        self.notices: list[tuple[str, str]] = []  # (severity, text)
        blk = mem.retry_block
        self.block = blk if blk is not None and blk[0] == command else None

    def abort(self, command: Command, why: str) -> None:
        """An automatic abort: refuse ``command``'s direction until the switch has left it."""
        self.block = (command, f"aborted earlier ({why})")

    def blocked(self, command: Command) -> str:
        """The refusal text while ``command`` is blocked by an earlier abort, else ""."""
        if self.block is None or self.block[0] != command:
            return ""
        return f"{self.block[1]}: move the mode switch out of {command.name} and back to retry"

    def held(self, name: str, cond: bool, settle_s: float | None = None) -> bool:
        """``cond`` has been true continuously for the settle time (never a single sample)."""
        if not cond:
            return False
        since = self.old.get(name, self.now_s)
        self.new[name] = since
        return self.now_s - since >= (self.cfg.settle_s if settle_s is None else settle_s) - 1e-9

    def notice(self, text: str, severity: str = "warning") -> None:
        if all(text != t for _, t in self.notices):
            self.notices.append((severity, text))


def _near(value: float | None, target: float, tol: float) -> bool:
    return value is not None and math.isfinite(value) and abs(value - target) <= tol


def _rotor_stopped(i: ModeInputs, cfg: ModesConfig) -> bool:
    return _near(i.rotor_speed_rad_s, 0.0, cfg.rotor_stopped_rad_s)


def _cbs_stopped(i: ModeInputs, cfg: ModesConfig) -> bool:
    return _near(i.cb_speed_left_rad_s, 0.0, cfg.cb_stopped_rad_s) and _near(
        i.cb_speed_right_rad_s, 0.0, cfg.cb_stopped_rad_s
    )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _homed(i: ModeInputs, cfg: ModesConfig) -> bool:
    a = i.rotor_angle_rad
    return a is not None and math.isfinite(a) and abs(_wrap(a)) <= cfg.home_angle_tol_rad


def health_problems(i: ModeInputs, *, rc: bool = True) -> list[str]:
    """Names of the lost links / sources (the "mocap lost / link lost" column)."""
    out = []
    if not i.mocap_healthy:
        out.append("mocap lost")
    if not i.fc1_link_up:
        out.append("FC1 link lost")
    if not i.fc2_link_up:
        out.append("FC2 link lost")
    if rc and not i.rc_ok:
        out.append("RC lost")
    return out


def hover_error(i: ModeInputs, hover_rad_s: float) -> float | None:
    if i.rotor_speed_rad_s is None or not math.isfinite(i.rotor_speed_rad_s):
        return None
    return abs(hover_rad_s - i.rotor_speed_rad_s)


# --- the transition function -------------------------------------------------------------------


def transition(
    mem: ModeMemory,
    inputs: ModeInputs,
    now_s: float,
    cfg: ModesConfig,
    hover_rad_s: float = 80.0,
) -> Transition:
    """One tick of the state machine. ``hover_rad_s`` is the controller's hover speed."""
    ctx = _Ctx(mem, now_s, cfg, inputs.command)
    timing = _timing(mem.state, cfg)  # once a tick, for _decide, _progress and the timeout
    nxt, reason, severity = _decide(mem, inputs, ctx, hover_rad_s, timing)
    events: list[Event] = []
    if nxt is not None and nxt != mem.state:
        events.append(Event(severity, f"{mem.state.name} -> {nxt.name}: {reason}"))
        if nxt == S.FORWARD_FLIGHT_INITIATION:
            events.append(Event("notice", FLIP_TO_SAME))
        elif nxt == S.VTOL_INITIATION:
            events.append(Event("notice", FLIP_TO_OPPOSITE))
        new_mem = ModeMemory(
            state=nxt,
            entered_s=now_s,
            progress_ref=None,
            notices=frozenset(),
            geometry=mem.geometry,
            retry_block=ctx.block,
        )
        return Transition(state=nxt, reason=reason, memory=new_mem, events=tuple(events))
    # stayed: emit notices that are new, keep timers that were refreshed
    notices, timers = ctx.notices, ctx.new
    active = frozenset(t for _, t in notices) if notices else _NO_NOTICES
    for sev, text in notices:
        if text not in mem.notices:
            events.append(Event(sev, f"{mem.state.name}: {text}"))
    progress_ref = _progress(mem, inputs, now_s, timing, hover_rad_s)
    # every field written out (``dataclasses.replace`` costs twice as much, every tick): a new ModeMemory field
    # must be added here and in FlightModeCore.step (tests/unit/test_perf_paths.py names them)
    new_mem = ModeMemory(  # by position, in field order (keywords: ~0.1 us each)
        mem.state,  # state
        mem.entered_s,  # entered_s
        tuple(sorted(timers.items())) if timers else (),  # timers
        progress_ref,  # progress_ref
        active,  # notices
        mem.timed_out or (timing is not None and now_s - mem.entered_s > timing.timeout_s),  # timed_out
        mem.geometry,  # geometry
        ctx.block,  # retry_block
    )
    return Transition(mem.state, "", new_mem, tuple(events) if events else ())  # state, reason, memory, events


def _timing(state: FlightState, cfg: ModesConfig) -> StateTiming | None:
    name = _TIMING_NAMES.get(state)
    return cfg.timing(name) if name is not None else None


def _progress_error(mem: ModeMemory, i: ModeInputs, hover_rad_s: float) -> float | None:
    """The driven quantity's distance to its target, for the progress check (rotor states only)."""
    if mem.state in (S.ROTOR_SPIN_UP, S.ROTOR_ACCELERATION):
        if mem.state == S.ROTOR_ACCELERATION and mem.geometry.tilt != CbConfigs.Z_NEG_OPPOSITE:
            return None  # still tilting the counterbalances back first
        return hover_error(i, hover_rad_s)
    if mem.state == S.ROTOR_DECELERATION:
        s = i.rotor_speed_rad_s
        return abs(s) if s is not None and math.isfinite(s) else None
    return None


def _progress(
    mem: ModeMemory, i: ModeInputs, now_s: float, t: StateTiming | None, hover_rad_s: float
) -> tuple[float, float] | None:
    if t is None or t.progress_window_s <= 0.0:
        return None
    err = _progress_error(mem, i, hover_rad_s)
    if err is None:
        return mem.progress_ref
    if mem.progress_ref is None or now_s - mem.progress_ref[0] >= t.progress_window_s:
        return (now_s, err)
    return mem.progress_ref


def _stalled(mem: ModeMemory, i: ModeInputs, now_s: float, t: StateTiming | None, hover_rad_s: float) -> bool:
    """Progress check: over a full window the error shrank by less than progress_min (and is not small)."""
    if t is None or t.progress_window_s <= 0.0 or mem.progress_ref is None:
        return False
    t0, e0 = mem.progress_ref
    if now_s - t0 < t.progress_window_s:
        return False
    err = _progress_error(mem, i, hover_rad_s)
    if err is None:
        return False
    return (e0 - err) < t.progress_min and err > t.progress_min


def _decide(
    mem: ModeMemory, i: ModeInputs, ctx: _Ctx, hover_rad_s: float, timing: StateTiming | None
) -> tuple[FlightState | None, str, str]:
    """(next state or None to stay, reason, severity of the state-change event); ``timing``: the state's."""
    cfg = ctx.cfg
    st = mem.state
    now_s = ctx.now_s
    cmd = i.command
    t_in = now_s - mem.entered_s
    min_done = timing is None or t_in >= timing.min_s - 1e-9
    timed_out = timing is not None and t_in > timing.timeout_s
    stalled = _stalled(mem, i, now_s, timing, hover_rad_s)
    lost = health_problems(i)

    # any | kill | KILL, the same tick
    if i.kill:
        if st == S.KILL:
            return None, "", ""
        return S.KILL, "kill", "critical"

    # disarm in the air only through kill
    if st in FLYING and not i.arm:
        if i.landed and st in (S.ROTOR_SPIN_UP, S.VTOL, S.VTOL_INITIATION, S.ROTOR_ACCELERATION):
            return S.ARMED, "arm switch off, landed: ramping the rotor down before disarming", "notice"
        ctx.notice(DISARM_IN_AIR, "critical")

    if st == S.DISARMED:
        if not i.arm:
            return None, "", ""
        if cmd != Commands.NULL:
            ctx.notice("arming refused: mode switch to NULL first")
            return None, "", ""
        if not i.preflight_ok:
            ctx.notice(f"arming refused: preflight: {i.preflight_reason}")
            return None, "", ""
        return S.ARMED, "arm, command NULL, preflight passed", "info"

    if st == S.ARMED:
        if not i.arm:
            if not i.landed:
                ctx.notice(DISARM_IN_AIR, "critical")
                return None, "", ""
            if ctx.held("rotor_stopped", _rotor_stopped(i, cfg)):
                return S.DISARMED, "arm off, rotor stopped", "info"
            ctx.notice("disarm waits for the rotor to stop", "info")
            return None, "", ""
        if cmd == Commands.FORWARD_FLIGHT:
            ctx.notice("refused: VTOL first")
            return None, "", ""
        if cmd == Commands.VTOL:
            if not i.landed:
                ctx.notice("spin-up refused: not landed")
                return None, "", ""
            if not i.preflight_ok:
                ctx.notice(f"spin-up refused: preflight: {i.preflight_reason}")
                return None, "", ""
            # ROTOR_SPIN_UP aborts on any loss: entering it lost would abort on the next tick, forever
            why = ctx.blocked(Commands.VTOL) or ", ".join(lost)
            if why:
                ctx.notice("spin-up refused: " + why)
                return None, "", ""
            return S.ROTOR_SPIN_UP, "arm, command VTOL, landed, preflight passed", "info"
        return None, "", ""

    if st == S.ROTOR_SPIN_UP:
        if cmd == Commands.NULL:
            return S.ARMED, "command NULL during spin-up: ramping down", "notice"
        why = _abort_reason(lost, timed_out, stalled, timing)
        if why:
            ctx.abort(cmd, "spin-up " + why)
            return S.ARMED, "spin-up aborted: " + why, "warning"
        if cmd == Commands.FORWARD_FLIGHT:
            ctx.notice("refused: finish spin-up")
        err = hover_error(i, hover_rad_s)
        at_hover = err is not None and err <= cfg.hover_speed_tol_rad_s
        if ctx.held("at_hover", at_hover) and min_done:
            return S.VTOL, "rotor at hover speed", "info"
        return None, "", ""

    if st == S.VTOL:
        if lost:
            ctx.notice("WARNING " + ", ".join(lost) + ": no transitions until healthy")
        if cmd == Commands.NULL:
            if i.landed:
                return S.ARMED, "command NULL, landed: rotor ramps down", "info"
            ctx.notice("refused: land first")
            return None, "", ""
        if cmd == Commands.FORWARD_FLIGHT:
            why = ctx.blocked(Commands.FORWARD_FLIGHT) or _forward_preconditions(i, ctx, hover_rad_s)
            if why:
                ctx.notice("forward transition refused: " + why)
                return None, "", ""
            return S.DECELERATION_PREPARATION, "command FORWARD_FLIGHT, preconditions met", "info"
        return None, "", ""

    if st in (S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION):
        label = "deceleration preparation" if st == S.DECELERATION_PREPARATION else "rotor deceleration"
        if cmd != Commands.FORWARD_FLIGHT:
            return S.ROTOR_ACCELERATION, f"{label} aborted: command {cmd.name}", "warning"
        why = _abort_reason(lost, timed_out, stalled, timing)
        if not why and ctx.held("yaw_runaway", _yaw_runaway(i, cfg), cfg.yaw_runaway_settle_s):
            assert i.yaw_rate_rad_s is not None
            why = f"yaw rate runaway ({i.yaw_rate_rad_s:+.2f} rad/s, stick {i.yaw_rate_stick_rad_s:+.2f})"
        if why:
            ctx.abort(cmd, f"{label} {why}")
            return S.ROTOR_ACCELERATION, f"{label} aborted: {why}", "warning"
        if st == S.DECELERATION_PREPARATION:
            ok = _cbs_stopped(i, cfg) and mem.geometry.tilt == CbConfigs.Z_POS_OPPOSITE
            if ctx.held("cb_ready", ok) and min_done:
                return S.ROTOR_DECELERATION, "counterbalances stopped and tilted to +z opposite", "info"
        else:
            ok = _rotor_stopped(i, cfg) and _homed(i, cfg)
            if ctx.held("rotor_homed", ok) and min_done:
                return S.FORWARD_FLIGHT_INITIATION, "rotor stopped and homed to its lock angle", "info"
        return None, "", ""

    if st == S.FORWARD_FLIGHT_INITIATION:
        if cmd != Commands.FORWARD_FLIGHT:
            return S.VTOL_INITIATION, f"forward flight initiation aborted: command {cmd.name}", "warning"
        why = _abort_reason(lost, timed_out, False, timing)
        if why:
            ctx.abort(cmd, "forward flight initiation " + why)
            return S.VTOL_INITIATION, "forward flight initiation aborted: " + why, "warning"
        wing = ctx.held("wing_same", _near(i.wing_flip_deg, cfg.flip_same_deg, cfg.flip_tol_deg))
        geo = mem.geometry.tilt == CbConfigs.FORWARD and mem.geometry.rail == "aft"
        if wing and geo and min_done:
            return S.FORWARD_FLIGHT, "wing same and latched, counterbalances forward, CoP aft", "info"
        return None, "", ""

    if st == S.FORWARD_FLIGHT:
        problems = health_problems(i)
        wants_vtol = cmd != Commands.FORWARD_FLIGHT
        if problems:
            ctx.notice("WARNING " + ", ".join(problems) + ": back transition as for a VTOL command")
            wants_vtol = True
        v = i.horizontal_speed_m_s
        if not wants_vtol:
            if i.forward_thrust_stick > 0.0 and (v is None or not math.isfinite(v)):
                ctx.notice("counterbalance thrust off: horizontal speed unknown")
            return None, "", ""
        slow = v is not None and math.isfinite(v) and v < cfg.back_transition_speed_m_s
        if ctx.held("slow", slow):
            why = "command " + cmd.name if not problems else ", ".join(problems)
            if problems and cmd == Commands.FORWARD_FLIGHT:
                ctx.abort(cmd, "forward flight " + why)
            return (
                S.VTOL_INITIATION,
                f"{why}, horizontal speed below {cfg.back_transition_speed_m_s:g} m/s",
                ("info" if not problems else "warning"),
            )
        if v is None or not math.isfinite(v):
            ctx.notice("back transition waits: horizontal speed unknown")
        else:
            ctx.notice(f"slowing down below {cfg.back_transition_speed_m_s:g} m/s for the back transition", "notice")
        return None, "", ""

    if st in (S.VTOL_INITIATION, S.ROTOR_ACCELERATION):
        if cmd == Commands.NULL and i.landed:
            return S.ARMED, "command NULL, landed", "info"
        if cmd == Commands.FORWARD_FLIGHT:
            if st == S.VTOL_INITIATION:
                # towards forward flight again: the forward preconditions (FORWARD_FLIGHT_INITIATION aborts
                # on any loss, so entering it without them would flip back and forth every tick)
                why = ctx.blocked(Commands.FORWARD_FLIGHT) or _forward_preconditions(i, ctx, None)
                if not why:
                    return (
                        S.FORWARD_FLIGHT_INITIATION,
                        "command FORWARD_FLIGHT, preconditions met: back to forward flight initiation",
                        ("notice"),
                    )
                ctx.notice("back to forward flight refused: " + why)
            else:
                ctx.notice("refused: finish the back transition")
        if lost:
            ctx.notice("WARNING " + ", ".join(lost) + ": staying on the quads, land")
            return None, "", ""
        if timed_out or mem.timed_out:
            ctx.notice("WARNING timeout: staying on the quads, land")
        if stalled:
            ctx.notice("WARNING no progress: staying on the quads, land")
        if st == S.VTOL_INITIATION:
            wing = ctx.held("wing_opposite", _near(i.wing_flip_deg, cfg.flip_opposite_deg, cfg.flip_tol_deg))
            geo = mem.geometry.tilt == CbConfigs.Z_NEG_OPPOSITE and mem.geometry.rail == "forward"
            if wing and geo and _cbs_stopped(i, cfg) and min_done:
                return (
                    S.ROTOR_ACCELERATION,
                    "CoP forward, counterbalances -z opposite and stopped, wing opposite",
                    "info",
                )
        else:
            err = hover_error(i, hover_rad_s)
            at_hover = err is not None and err <= cfg.hover_speed_tol_rad_s
            geo = mem.geometry.tilt == CbConfigs.Z_NEG_OPPOSITE
            if ctx.held("at_hover", at_hover and geo) and min_done:
                return S.VTOL, "rotor at hover speed", "info"
        return None, "", ""

    # KILL
    if not i.kill and not i.arm and cmd == Commands.NULL:
        return S.DISARMED, "kill released, arm off, command NULL", "notice"
    ctx.notice("to leave KILL: release kill, arm switch off, command NULL", "notice")
    return None, "", ""


def _yaw_runaway(i: ModeInputs, cfg: ModesConfig) -> bool:
    """The body's yaw rate is far from what the pilot commands (yaw control lost, e.g. a stuck tilt servo)."""
    r = i.yaw_rate_rad_s
    return r is not None and math.isfinite(r) and abs(r - i.yaw_rate_stick_rad_s) > cfg.yaw_runaway_rad_s


def _abort_reason(lost: list[str], timed_out: bool, stalled: bool, timing: StateTiming | None) -> str:
    """Why a transitional state aborts on its own (loss, timeout, no progress), "" when it does not."""
    if lost:
        return ", ".join(lost)
    if timed_out and timing is not None:
        return f"timeout after {timing.timeout_s:g} s"
    if stalled:
        return "no progress"
    return ""


def _forward_preconditions(i: ModeInputs, ctx: _Ctx, hover_rad_s: float | None) -> str:
    """Every failed precondition of a transition towards forward flight ("" when all hold).
    ``hover_rad_s`` None: the rotor check does not apply (VTOL_INITIATION, the rotor is locked)."""
    cfg = ctx.cfg
    problems: list[str] = []
    if i.landed:
        problems.append("landed")
    h = i.height_m
    if h is None or not math.isfinite(h) or h < cfg.min_forward_height_m:
        problems.append(f"height below {cfg.min_forward_height_m:g} m")
    problems += health_problems(i)
    if cfg.refuse_outside_geofence and not i.inside_geofence:
        problems.append("outside the geofence")
    if hover_rad_s is not None:
        err = hover_error(i, hover_rad_s)
        if err is None or err > cfg.hover_speed_tol_rad_s:
            problems.append("rotor not at hover speed")
    return ", ".join(problems)
