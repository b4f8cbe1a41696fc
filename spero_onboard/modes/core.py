"""``FlightModeCore``: one tick = the state machine, then what the resulting state drives (SPEC
section 4's second table), then the allocation to FC1's six actuator sets. Pure: time is passed in.

The daemon builds one core from the configuration, feeds it a ``ModeInputs`` per tick and sends the
``ModeOutput`` (actuators to FC1, arm/disarm and VTOL mode to FC2, events as STATUSTEXT, telemetry).
After a daemon restart it calls ``resume`` with what the boards report before the first ``step``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from spero_onboard.allocation.allocate import (
    ActuatorDemand,
    allocate,
    cop_value,
    kill_setpoint,
    tilt_pair,
    yaw_to_thrusts,
)
from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.control.rotor import RotorCommand, RotorController, RotorMode
from spero_onboard.control.yaw import YawCommand, YawController, cb_torque_limits, resolve_yaw_gains
from spero_onboard.core.frozen import fast_init
from spero_onboard.core.messages import ActuatorSetpoint, Event, ModeInputs, ModeOutput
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
from spero_onboard.errors import ConfigError
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.geometry import GeometryEstimate
from spero_onboard.modes.machine import GeometryStatus, ModeMemory, transition

S = FlightStates  # the members as plain class attributes (core/states.py: ~0.15 us less a lookup)

ROTOR_STATES = frozenset(
    {S.ROTOR_SPIN_UP, S.VTOL, S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION}
)


@dataclass(frozen=True, slots=True)
class ResumeObservation:
    """What the boards report after a daemon restart (before anything is commanded)."""

    fc1_armed: bool
    fc2_armed: bool
    vtol_state: VtolMode = VtolMode.UNDEFINED
    landed: bool = False  # unknown (no fresh EXTENDED_SYS_STATE) is airborne: never the value that stops a rotor
    rotor_speed_rad_s: float | None = None
    cb_speed_left_rad_s: float | None = None
    cb_speed_right_rad_s: float | None = None
    last_state: FlightState | None = None  # persisted by the previous daemon
    wing_flip_deg: float | None = None
    command: Command = Command.NULL  # the pilot's command as the new daemon first sees it


def resume_state(obs: ResumeObservation, modes: ModesConfig, hover_rad_s: float) -> tuple[FlightState, str]:
    """Pick the state that matches the boards' real state. A spinning rotor is never stopped."""
    w = obs.rotor_speed_rad_s
    spinning = w is not None and math.isfinite(w) and abs(w) > modes.rotor_stopped_rad_s
    at_hover = w is not None and math.isfinite(w) and abs(w - hover_rad_s) <= modes.hover_speed_tol_rad_s
    last = obs.last_state
    if last == S.KILL:
        return S.KILL, "resumed: the previous daemon was in KILL"
    if not (obs.fc1_armed or obs.fc2_armed):
        return S.DISARMED, "resumed: both boards disarmed"
    if obs.vtol_state in (VtolMode.FW, VtolMode.TRANSITION_TO_FW) and not spinning:
        return S.FORWARD_FLIGHT, "resumed: FC2 in fixed-wing mode, rotor stopped"
    if at_hover:
        return S.VTOL, "resumed: armed, rotor at hover speed"
    if spinning:
        if obs.landed:
            if last == S.ARMED:
                return S.ARMED, "resumed: landed, rotor spinning down"
            return S.ROTOR_SPIN_UP, "resumed: landed, rotor spinning: spin-up continues from the current speed"
        return S.ROTOR_ACCELERATION, "resumed: airborne, rotor spinning below hover: back to hover speed"
    if w is None or not math.isfinite(w):
        if not obs.landed and last in ROTOR_STATES:
            return S.VTOL, "resumed: rotor speed unknown, airborne, last state had the rotor spinning: hold"
        if obs.landed:
            return S.ARMED, "resumed: armed, landed, rotor speed unknown"
    if obs.landed:
        return S.ARMED, "resumed: armed, landed, rotor stopped"
    if last in (S.FORWARD_FLIGHT_INITIATION, S.FORWARD_FLIGHT, S.VTOL_INITIATION):
        return last, f"resumed: airborne, rotor stopped, last state {last.name}"
    return S.VTOL_INITIATION, "resumed: airborne on the quads, rotor stopped: back transition"


def forward_drag_n(params: VehicleParams, speed_m_s: float) -> float:
    """Drag in forward flight (wing at zero lift plus body): 1/2 rho v^2 (CD0 S + CdA)."""
    q = 0.5 * params.air_density_kg_m3 * speed_m_s * speed_m_s
    return q * (params.cd0 * params.wing_area_ff_m2 + params.body_cda_m2)


def forward_thrust_n(stick: float, speed_m_s: float | None, control: ControlConfig, params: VehicleParams) -> float:
    """Total counterbalance forward thrust (both motors) in FORWARD_FLIGHT.

    The slider asks for ``stick`` (clamped 0..1) of both motors' maximum; the speed governor caps it at
    drag(v) + m * gain * (limit - v) (never below 0): full thrust can accelerate the vehicle up to the
    limit, where only the drag is carried. The horizontal speed is a magnitude (any direction counts
    towards the limit). Unknown speed: no thrust (the quads hold the vehicle, FC2 in MC)."""
    demand = max(0.0, min(1.0, stick)) * 2.0 * params.cb_max_thrust_n if math.isfinite(stick) else 0.0
    if speed_m_s is None or not math.isfinite(speed_m_s):
        return 0.0
    v = abs(speed_m_s)
    cap = forward_drag_n(params, v) + params.mass_kg * control.forward_speed_gain_per_s * (
        control.forward_speed_limit_m_s - v
    )
    return max(0.0, min(demand, cap))


@fast_init
@dataclass(frozen=True, slots=True)
class _Drive:
    rotor: RotorMode
    yaw: str | None  # "cb" | "modulate" | None (quads)
    cb: CbConfig | None  # the configuration the yaw torque is allocated to / tilted to
    cbs_stopped: bool
    cop: str | None
    fc2: VtolMode | None
    armed: bool


_MC, _FW = VtolMode.MC, VtolMode.FW
_NEG, _POS, _FWD = CbConfig.Z_NEG_OPPOSITE, CbConfig.Z_POS_OPPOSITE, CbConfig.FORWARD
#: what each state drives (SPEC section 4's second table), one frozen instance each: built once, not every tick
_DRIVES: dict[FlightState, _Drive] = {
    S.DISARMED: _Drive(RotorMode.NEUTRAL, None, None, True, None, None, False),
    S.KILL: _Drive(RotorMode.NEUTRAL, None, None, True, None, None, False),
    S.ARMED: _Drive(RotorMode.RAMP_DOWN, "cb", _NEG, False, "forward", _MC, True),
    S.ROTOR_SPIN_UP: _Drive(RotorMode.SPIN_UP, "cb", _NEG, False, "forward", _MC, True),
    S.VTOL: _Drive(RotorMode.HOLD, "cb", _NEG, False, "forward", _MC, True),
    S.DECELERATION_PREPARATION: _Drive(RotorMode.MODULATE, "modulate", _POS, True, "forward", _MC, True),
    S.ROTOR_DECELERATION: _Drive(RotorMode.DECEL_HOME, "cb", _POS, False, "forward", _MC, True),
    S.FORWARD_FLIGHT_INITIATION: _Drive(RotorMode.LOCK, None, _FWD, True, "aft", _MC, True),
    S.VTOL_INITIATION: _Drive(RotorMode.LOCK, None, _NEG, True, "forward", _MC, True),
}
# FORWARD_FLIGHT: FC2's mode by the speed (_fc2_forward); ROTOR_ACCELERATION: its three phases
_DRIVE_FORWARD_MC = _Drive(RotorMode.LOCK, None, _FWD, False, "aft", _MC, True)
_DRIVE_FORWARD_FW = _Drive(RotorMode.LOCK, None, _FWD, False, "aft", _FW, True)
_DRIVE_ACCEL_SPIN = _Drive(RotorMode.SPIN_UP, "cb", _NEG, False, "forward", _MC, True)
_DRIVE_ACCEL_MODULATE = _Drive(RotorMode.MODULATE, "modulate", _NEG, True, "forward", _MC, True)
_DRIVE_ACCEL_LOCKED = _Drive(RotorMode.LOCK, None, _NEG, True, "forward", _MC, True)
_OFF = frozenset({FlightState.KILL, FlightState.DISARMED})  # the kill setpoint, no control


class FlightModeCore:
    def __init__(  # noqa: PLR0917 - the agreed signature (modes, control, actuators, params, initial, now_s)
        self,
        modes: ModesConfig,
        control: ControlConfig,
        actuators: ActuatorConfig,
        params: VehicleParams,
        initial: FlightState = FlightState.DISARMED,
        now_s: float = 0.0,
        *,
        stability_check: Callable[..., object] | None = None,
    ) -> None:
        """``stability_check`` (default ``control.stability.check_cascaded``, which imports numpy) has its
        signature: the daemon passes the cached one (``control.stability_cache``)."""
        problems = modes.validate() + control.validate() + actuators.validate()
        if problems:
            raise ConfigError(problems)
        self.modes = modes
        self.control = control
        self.actuators = actuators
        # the servo positions the geometry status looks for, per configuration (fixed by the actuator config)
        self._tilt_targets = tuple((c, tilt_pair(actuators, c)) for c in CbConfig)
        self._rail_targets = tuple((where, cop_value(actuators, where)) for where in ("forward", "aft"))
        # the last geometry status: the same instance while the geometry stays (step keeps its ModeMemory then)
        self._status = GeometryStatus()
        self._kill_setpoint = kill_setpoint(actuators)  # fixed by the actuator config
        # the counterbalances' one-sided yaw torque range per configuration (fixed by the vehicle)
        self._cb_limits = {c: cb_torque_limits(c.value, params) for c in CbConfig}
        self._limits_cb: CbConfig | None = None  # the configuration _limits are for
        self._limits = (0.0, 0.0)
        self.params = params
        self.gains = resolve_yaw_gains(control)
        # refuses (StabilityError naming the inequality or root) gains that fail either check
        if stability_check is None:
            from spero_onboard.control.stability import check_cascaded

            stability_check = check_cascaded
        stability_check(
            self.gains,
            params.i_body_z_kg_m2,
            control.loop_hz,
            control.actuator_delay_ticks,
            params.motor_time_constant_s,
            target=control.stability_target(),
            loop_name="yaw",
        )
        self.rotor = RotorController(control, params)
        self.yaw = YawController(self.gains, control)
        self._mem = ModeMemory(state=initial, entered_s=now_s)
        self._geo = GeometryEstimate()
        # per entry of _tilt_targets / _rail_targets: since when the model is there (None: not there). Lists by
        # position, not dicts by CbConfig: a plain Enum's hash is a Python-level call (five a tick)
        self._tilt_since: list[float | None] = [None] * len(self._tilt_targets)
        self._rail_since: list[float | None] = [None] * len(self._rail_targets)
        self._last_now: float | None = None
        self._yaw_active = False
        self._fw = False
        self._accel_spinning = False
        self._accel_modulating = False
        self._pending: list[Event] = []

    @property
    def state(self) -> FlightState:
        return self._mem.state

    @property
    def memory(self) -> ModeMemory:
        return self._mem

    def resume(self, observed: ResumeObservation, now_s: float) -> FlightState:
        """After a daemon restart: adopt the state matching the boards; controllers start from the measurements."""
        st, why = resume_state(observed, self.modes, self.control.hover_speed_rad_s)
        # the switch position found at a restart never starts a transition (spin-up, forward): the pilot
        # moves the mode switch out and back, as after an automatic abort
        cmd = observed.command
        block = (cmd, "the daemon restarted") if cmd in (Command.VTOL, Command.FORWARD_FLIGHT) else None
        self._mem = ModeMemory(state=st, entered_s=now_s, retry_block=block)
        self._geo = GeometryEstimate()
        self._tilt_since = [None] * len(self._tilt_targets)
        self._rail_since = [None] * len(self._rail_targets)
        self.rotor.reset(observed.rotor_speed_rad_s)
        if st == S.VTOL:
            self.rotor.ref_rad_s = self.control.hover_speed_rad_s
        self._yaw_active = False
        self._fw = observed.vtol_state == VtolMode.FW
        self._accel_spinning = False
        self._accel_modulating = False
        self._pending.append(Event("warning", f"{st.name}: {why}"))
        return st

    # --- one tick ------------------------------------------------------------------------------------
    def step(self, inputs: ModeInputs, now_s: float) -> ModeOutput:
        nominal = self.control.dt_s
        if self._last_now is None:
            dt = nominal
        else:
            dt = min(max(now_s - self._last_now, 0.0), 5.0 * nominal)
            dt = dt if dt > 0.0 else nominal
        self._last_now = now_s
        tr = transition(self._mem, inputs, now_s, self.modes, self.control.hover_speed_rad_s)
        events = [*self._pending, *tr.events]
        self._pending.clear()
        if tr.changed:
            self._on_enter(tr.state, inputs)
        mem = tr.memory
        drive = self._drive(mem, inputs)
        tel: dict[str, float] = {}
        if mem.state in _OFF:
            act = self._kill_setpoint
            self.rotor.reset(inputs.rotor_speed_rad_s)
            self._yaw_active = False
            tel["rotor_speed_target_rad_s"] = 0.0
            tel["rotor_torque_cmd_n_m"] = 0.0
            tel["yaw_torque_cmd_n_m"] = 0.0
        else:
            act = self._control(drive, inputs, dt, tel)
        # the servo model follows what is sent
        geo = self._geo = self._geo.step(
            act.cb_tilt_left,
            act.cb_tilt_right,
            act.cop_rail,
            dt_s=dt,
            tilt_slew_per_s=self.modes.tilt_slew_per_s,
            rail_slew_per_s=self.modes.rail_slew_per_s,
        )
        status = self._geometry_status(now_s)
        if status is not mem.geometry:  # else mem as it is (_geometry_status: the same instance while unchanged)
            # dataclasses.replace(mem, geometry=status), at half its cost (machine.transition)
            mem = ModeMemory(
                mem.state, mem.entered_s, mem.timers, mem.progress_ref, mem.notices, mem.timed_out, status,
                mem.retry_block,
            )  # fmt: skip
        self._mem = mem
        tel["state"] = float(mem.state)
        tel["state_time_s"] = now_s - mem.entered_s
        tel["tilt_model_left"] = geo.tilt_left
        tel["tilt_model_right"] = geo.tilt_right
        tel["rail_model"] = geo.rail
        killing = mem.state == S.KILL
        return ModeOutput(  # by position, in field order (keywords: ~0.1 us each)
            mem.state,  # state
            tr.reason,  # reason
            act,  # actuators
            drive.fc2,  # fc2_vtol_request
            drive.armed,  # want_armed_fc1
            drive.armed,  # want_armed_fc2
            killing and (inputs.fc1_armed or inputs.fc2_armed),  # force_disarm
            tuple(events),  # events
            tel,  # telemetry
        )

    # --- internals -----------------------------------------------------------------------------------
    def _on_enter(self, st: FlightState, i: ModeInputs) -> None:
        if st in (S.ROTOR_SPIN_UP, S.ROTOR_DECELERATION, S.ARMED):
            self.rotor.reset(i.rotor_speed_rad_s)
        elif st == S.DECELERATION_PREPARATION:
            self.rotor.ref_rad_s = self.control.hover_speed_rad_s
            self.rotor.integ_n_m = 0.0
        elif st == S.ROTOR_ACCELERATION:
            self.rotor.reset(i.rotor_speed_rad_s)
            w = i.rotor_speed_rad_s
            self._accel_spinning = False
            self._accel_modulating = w is not None and abs(w) > self.control.homing_speed_rad_s
        if st == S.FORWARD_FLIGHT:
            self._fw = False

    def _drive(self, mem: ModeMemory, i: ModeInputs) -> _Drive:
        st = mem.state
        fixed = _DRIVES.get(st)
        if fixed is not None:
            return fixed
        if st == S.FORWARD_FLIGHT:
            return _DRIVE_FORWARD_FW if self._fc2_forward(i) == VtolModes.FW else _DRIVE_FORWARD_MC
        # ROTOR_ACCELERATION: first the counterbalances back to -z opposite, then spin up
        if not self._accel_spinning and mem.geometry.tilt == CbConfigs.Z_NEG_OPPOSITE:
            self._accel_spinning = True
            self.rotor.reset(i.rotor_speed_rad_s)
        if self._accel_spinning:
            return _DRIVE_ACCEL_SPIN
        if self._accel_modulating:
            return _DRIVE_ACCEL_MODULATE
        return _DRIVE_ACCEL_LOCKED

    def _fc2_forward(self, i: ModeInputs) -> VtolMode:
        """FW requested from ``fw_request_speed_m_s`` (the paper's hybrid limit), MC below it - hysteresis; MC on
        the VTOL command (slowing for the back transition) or with the speed unknown; MC once FC2 flies FW and
        the speed falls below ``fw_trim_speed_m_s`` - hysteresis (the wing no longer carries the weight), and no
        new FW request while FC2 is still in that TRANSITION_TO_MC.

        Stock PX4: the FW request starts TRANSITION_TO_FW (quads hold altitude, the counterbalances push); PX4
        itself completes to FW (quads off) at VT_ARSP_TRANS = the wing's trim speed, or aborts to MC after
        VT_TRANS_TIMEOUT. Requesting only at trim speed would never get there: MC position mode caps the speed
        at MPC_VEL_MANUAL."""
        v = i.horizontal_speed_m_s
        m = self.modes
        if i.command != Commands.FORWARD_FLIGHT or v is None or not math.isfinite(v):
            self._fw = False
        elif i.vtol_state == VtolModes.FW and v < m.fw_trim_speed_m_s - m.fw_trim_hysteresis_m_s:
            self._fw = False  # FC2 flies on the wing alone but it no longer carries the weight: the quads back
        elif i.vtol_state == VtolModes.TRANSITION_TO_MC and not self._fw:
            pass  # that return to the quads runs to its end before FW is asked for again
        elif v >= m.fw_request_speed_m_s:
            self._fw = True
        elif v < m.fw_request_speed_m_s - m.fw_trim_hysteresis_m_s:
            self._fw = False
        return VtolModes.FW if self._fw else VtolModes.MC

    def _control(self, d: _Drive, i: ModeInputs, dt: float, tel: dict[str, float]) -> ActuatorSetpoint:
        p = self.params
        yaw_active = d.yaw is not None and i.yaw_rad is not None
        if yaw_active and not self._yaw_active:
            self.yaw.reset(i.yaw_rad)
        self._yaw_active = yaw_active
        airborne = not i.landed
        if not airborne:
            self.yaw.reset(i.yaw_rad)  # on the ground: the target follows the measured yaw
        ycmd: YawCommand | None = None
        rcmd: RotorCommand
        if d.yaw == "modulate":
            w = i.rotor_speed_rad_s if i.rotor_speed_rad_s is not None else self.rotor.ref_rad_s
            m = self.control.yaw_modulation_max_n_m
            ycmd = self.yaw.step(
                i.yaw_rad,
                i.yaw_rate_rad_s,
                i.yaw_rate_stick_rad_s,
                dt_s=dt,
                lo_n_m=-m,
                hi_n_m=m,
                feedforward_n_m=p.rotor_drag_torque_n_m(w),
                integrate=airborne,
            )
            rcmd = self.rotor.step(d.rotor, i.rotor_speed_rad_s, i.rotor_angle_rad, dt, ycmd.torque_n_m)
            thrusts = (0.0, 0.0)
        else:
            rcmd = self.rotor.step(d.rotor, i.rotor_speed_rad_s, i.rotor_angle_rad, dt)
            thrusts = (0.0, 0.0)
            if d.yaw == "cb" and d.cb is not None:
                w = i.rotor_speed_rad_s if i.rotor_speed_rad_s is not None else rcmd.speed_ref_rad_s
                if d.cb is not self._limits_cb:  # (a plain Enum's hash is a Python-level call: looked up on change)
                    self._limits_cb, self._limits = d.cb, self._cb_limits[d.cb]
                lo, hi = self._limits
                ycmd = self.yaw.step(
                    i.yaw_rad,
                    i.yaw_rate_rad_s,
                    i.yaw_rate_stick_rad_s,
                    dt_s=dt,
                    lo_n_m=lo,
                    hi_n_m=hi,
                    feedforward_n_m=p.d_yaw_n_m(w, rcmd.alpha_ref_rad_s2),
                    integrate=airborne,
                )
                thrusts = yaw_to_thrusts(ycmd.torque_n_m, d.cb, p)
            elif d.cb == CbConfigs.FORWARD and not d.cbs_stopped:
                slowing = i.command != Commands.FORWARD_FLIGHT
                total = (
                    0.0
                    if slowing
                    else forward_thrust_n(i.forward_thrust_stick, i.horizontal_speed_m_s, self.control, p)
                )
                thrusts = (0.5 * total, 0.5 * total)
        if d.cbs_stopped:
            thrusts = (0.0, 0.0)
        demand = ActuatorDemand(  # by position, in field order (keywords: ~0.1 us each)
            rcmd.torque_n_m,  # rotor_torque_n_m
            thrusts[0],  # cb_thrust_left_n
            thrusts[1],  # cb_thrust_right_n
            d.cb,  # tilt
            d.cop,  # cop
        )
        tel["rotor_speed_target_rad_s"] = rcmd.speed_ref_rad_s
        tel["rotor_alpha_target_rad_s2"] = rcmd.alpha_ref_rad_s2
        tel["rotor_torque_cmd_n_m"] = rcmd.torque_n_m
        tel["rotor_homing"] = 1.0 if rcmd.homing else 0.0
        tel["cb_thrust_left_n"] = thrusts[0]
        tel["cb_thrust_right_n"] = thrusts[1]
        if ycmd is not None:
            tel["yaw_error_rad"] = ycmd.error_rad
            tel["yaw_target_rad"] = ycmd.target_rad
            tel["yaw_rate_sp_rad_s"] = ycmd.rate_sp_rad_s
            tel["yaw_torque_cmd_n_m"] = ycmd.torque_n_m
            tel["yaw_feedforward_n_m"] = ycmd.feedforward_n_m
        return allocate(demand, self.actuators, p)

    def _geometry_status(self, now_s: float) -> GeometryStatus:
        tol = self.modes.servo_reached_tol
        margin = self.modes.servo_margin_s
        geo = self._geo
        tilt: CbConfig | None = None
        tilt_since = self._tilt_since
        for k, (c, pair) in enumerate(self._tilt_targets):
            if geo.tilt_at(pair, tol):
                since = tilt_since[k]
                if since is None:
                    since = tilt_since[k] = now_s
                if now_s - since >= margin - 1e-9:
                    tilt = c
            else:
                tilt_since[k] = None
        rail: str | None = None
        rail_since = self._rail_since
        for k, (where, value) in enumerate(self._rail_targets):
            if geo.rail_at(value, tol):
                since = rail_since[k]
                if since is None:
                    since = rail_since[k] = now_s
                if now_s - since >= margin - 1e-9:
                    rail = where
            else:
                rail_since[k] = None
        last = self._status
        if last.tilt is tilt and last.rail == rail:
            return last
        self._status = GeometryStatus(tilt=tilt, rail=rail)
        return self._status
