"""FlightModeCore: what each state drives (SPEC section 4's second table), kill, FC2 requests, the servo
model deciding "tilted" / "rail at end", events, telemetry and the restart resume."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest

from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.core.messages import ModeInputs, ModeOutput
from spero_onboard.core.params import PAPER
from spero_onboard.core.states import Command, FlightState, VtolMode
from spero_onboard.errors import ConfigError
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.core import (
    FlightModeCore,
    ResumeObservation,
    forward_drag_n,
    forward_thrust_n,
    resume_state,
)

pytestmark = pytest.mark.unit

S = FlightState
C = Command
BASE = ModeInputs(
    arm=True,
    rotor_speed_rad_s=0.0,
    cb_speed_left_rad_s=0.0,
    cb_speed_right_rad_s=0.0,
    rotor_angle_rad=0.0,
    wing_flip_deg=0.0,
    yaw_rad=0.0,
    yaw_rate_rad_s=0.0,
    height_m=1.5,
    horizontal_speed_m_s=0.0,
    landed=False,
    mocap_healthy=True,
    fc1_link_up=True,
    fc2_link_up=True,
    rc_ok=True,
    preflight_ok=True,
    preflight_reason="",
    fc1_armed=True,
    fc2_armed=True,
)


def core(initial: FlightState = S.DISARMED, **control: object) -> FlightModeCore:
    return FlightModeCore(
        ModesConfig(),
        ControlConfig(**control),
        ActuatorConfig(),
        PAPER,
        initial=initial,  # type: ignore[arg-type]
    )


def run(c: FlightModeCore, inputs: ModeInputs, seconds: float, t0: float = 0.0) -> list[ModeOutput]:
    return [c.step(inputs, t0 + (k + 1) * 0.01) for k in range(round(seconds / 0.01))]


def test_kill_values_and_force_disarm_until_both_boards_disarmed() -> None:
    c = core(S.VTOL)
    run(c, replace(BASE, command=C.VTOL, rotor_speed_rad_s=80.0), 0.5)
    out = c.step(replace(BASE, kill=True, rotor_speed_rad_s=80.0), 0.6)
    assert out.state == S.KILL
    a = out.actuators
    assert (a.rotor_esc, a.cb_throttle_left, a.cb_throttle_right) == (0.0, -1.0, -1.0)
    assert all(math.isnan(v) for v in (a.cb_tilt_left, a.cb_tilt_right, a.cop_rail))
    assert out.force_disarm
    assert not out.want_armed_fc1
    assert not out.want_armed_fc2
    assert any(e.severity == "critical" and "KILL" in e.text for e in out.events)
    out = c.step(replace(BASE, kill=True, fc1_armed=False, fc2_armed=True), 0.61)
    assert out.force_disarm
    out = c.step(replace(BASE, kill=True, fc1_armed=False, fc2_armed=False), 0.62)
    assert not out.force_disarm
    assert out.state == S.KILL


def test_disarmed_sends_kill_values_and_wants_boards_disarmed() -> None:
    out = core().step(replace(BASE, arm=False), 0.01)
    assert out.state == S.DISARMED
    assert out.actuators.rotor_esc == 0.0
    assert out.actuators.cb_throttle_left == -1.0
    assert not out.want_armed_fc1
    assert out.fc2_vtol_request is None


def test_armed_wants_both_boards_armed_in_mc_and_tilts_to_minus_z() -> None:
    c = core()
    outs = run(c, replace(BASE, landed=True), 0.6)
    assert outs[-1].state == S.ARMED
    assert outs[-1].want_armed_fc1
    assert outs[-1].want_armed_fc2
    assert outs[-1].fc2_vtol_request == VtolMode.MC
    assert (outs[-1].actuators.cb_tilt_left, outs[-1].actuators.cb_tilt_right) == (1.0, 1.0)
    assert outs[-1].actuators.cop_rail == -1.0


def test_spin_up_ramps_from_the_current_speed_at_the_profile_alpha() -> None:
    c = core(S.ARMED)
    out = c.step(replace(BASE, landed=True, command=C.VTOL, rotor_speed_rad_s=30.0), 0.01)
    assert out.state == S.ROTOR_SPIN_UP
    out2 = c.step(replace(BASE, landed=True, command=C.VTOL, rotor_speed_rad_s=30.4), 0.02)
    assert out.telemetry["rotor_speed_target_rad_s"] == pytest.approx(30.0 + 40.0 * 0.01)
    assert out2.telemetry["rotor_speed_target_rad_s"] == pytest.approx(30.0 + 2 * 40.0 * 0.01)
    assert out2.telemetry["rotor_alpha_target_rad_s2"] == pytest.approx(40.0)
    # feedforward I_rotor alpha + drag drives the rotor: positive ESC
    assert out2.actuators.rotor_esc > 0.0


def test_deceleration_preparation_waits_for_the_modelled_tilt() -> None:
    """Counterbalances measured stopped at once; the tilt servos are not measured: the servo model needs
    180 deg / (180 deg / 0.3 s) plus the margin plus the settle time before ROTOR_DECELERATION."""
    c = core(S.VTOL)
    run(c, replace(BASE, command=C.VTOL, rotor_speed_rad_s=80.0), 1.0)  # tilts reach -z opposite in the model
    ff = replace(BASE, command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0)
    outs = run(c, ff, 1.5, t0=1.0)
    assert outs[0].state == S.DECELERATION_PREPARATION
    assert (outs[0].actuators.cb_tilt_left, outs[0].actuators.cb_tilt_right) == (-1.0, -1.0)
    assert outs[0].actuators.cb_throttle_left == -1.0  # stopped
    t_change = next(k for k, o in enumerate(outs) if o.state == S.ROTOR_DECELERATION) * 0.01
    m = ModesConfig()
    assert t_change >= 0.3 + m.servo_margin_s + m.settle_s - 0.02
    assert t_change <= 0.3 + m.servo_margin_s + m.settle_s + 0.05


def test_rotor_deceleration_brakes_and_counterbalances_push_negative_torque() -> None:
    c = core(S.VTOL)
    run(c, replace(BASE, command=C.VTOL, rotor_speed_rad_s=80.0), 1.0)
    outs = run(c, replace(BASE, command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0), 0.8, t0=1.0)
    assert outs[-1].state == S.ROTOR_DECELERATION
    out = outs[-1]
    assert out.actuators.rotor_esc < 0.0  # braking through the bidirectional ESC
    # the planned stop at the lock angle brakes just under the profile's 40 rad/s^2 (at most one turn more)
    alpha = out.telemetry["rotor_alpha_target_rad_s2"]
    w = 80.0
    slowest = -(w * w) / (2.0 * (w * w / (2.0 * 40.0) + 2.0 * math.pi + ControlConfig().stop_plan_margin_rad))
    assert -40.0 <= alpha <= slowest + 1.0
    assert out.telemetry["yaw_feedforward_n_m"] < 0.0
    assert out.telemetry["yaw_torque_cmd_n_m"] <= 0.0  # +z opposite: one-sided
    assert out.actuators.cb_throttle_left > -1.0  # counterbalances push


def test_flip_announcements_and_forward_flight_geometry() -> None:
    c = core(S.ROTOR_DECELERATION)
    run(c, replace(BASE, command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0), 0.5)
    stopped = replace(BASE, command=C.FORWARD_FLIGHT, rotor_speed_rad_s=0.0, rotor_angle_rad=0.0)
    outs = run(c, stopped, 0.5, t0=0.5)
    entered = [o for o in outs if o.state == S.FORWARD_FLIGHT_INITIATION]
    assert entered
    assert any(e.text == "flip wing to SAME" for e in entered[0].events)
    out = entered[-1]
    assert (out.actuators.cb_tilt_left, out.actuators.cb_tilt_right) == (0.0, 0.0)
    assert out.actuators.cop_rail == 1.0
    # without the observed flip the state waits, however long the geometry has been there
    outs = run(c, stopped, 2.0, t0=1.0)
    assert outs[-1].state == S.FORWARD_FLIGHT_INITIATION
    outs = run(c, replace(stopped, wing_flip_deg=190.0), 0.5, t0=3.0)
    assert outs[-1].state == S.FORWARD_FLIGHT


def test_fc2_asked_for_fw_from_the_hybrid_limit_with_hysteresis_and_mc_when_slowing() -> None:
    """FW is requested at fw_request_speed_m_s (10 m/s, the paper's hybrid limit), not at the trim speed:
    PX4's TRANSITION_TO_FW then lets the counterbalances accelerate the vehicle to VT_ARSP_TRANS."""
    c = core(S.FORWARD_FLIGHT, forward_speed_limit_m_s=30.0)  # open air: the governor allows trim speed
    ff = replace(BASE, command=C.FORWARD_FLIGHT, wing_flip_deg=190.0, forward_thrust_stick=0.5)
    assert c.step(replace(ff, horizontal_speed_m_s=9.5), 0.01).fc2_vtol_request == VtolMode.MC
    assert c.step(replace(ff, horizontal_speed_m_s=10.0), 0.02).fc2_vtol_request == VtolMode.FW
    assert c.step(replace(ff, horizontal_speed_m_s=8.5), 0.03).fc2_vtol_request == VtolMode.FW  # hysteresis
    assert c.step(replace(ff, horizontal_speed_m_s=7.5), 0.04).fc2_vtol_request == VtolMode.MC
    assert c.step(replace(ff, horizontal_speed_m_s=9.5), 0.045).fc2_vtol_request == VtolMode.MC
    assert c.step(replace(ff, horizontal_speed_m_s=21.0), 0.05).fc2_vtol_request == VtolMode.FW
    assert c.step(replace(ff, horizontal_speed_m_s=math.nan), 0.055).fc2_vtol_request == VtolMode.MC  # unknown
    assert c.step(replace(ff, horizontal_speed_m_s=21.0), 0.058).fc2_vtol_request == VtolMode.FW
    # FC2 flies FW (wing alone): below trim speed - hysteresis (18 m/s) the wing no longer carries the
    # weight, so the quads are asked back at once, and not asked off again before FC2 is back in MC
    fw = replace(ff, vtol_state=VtolMode.FW)
    assert c.step(replace(fw, horizontal_speed_m_s=18.5), 0.059).fc2_vtol_request == VtolMode.FW
    assert c.step(replace(fw, horizontal_speed_m_s=17.5), 0.0595).fc2_vtol_request == VtolMode.MC
    back = replace(ff, vtol_state=VtolMode.TRANSITION_TO_MC, horizontal_speed_m_s=15.0)
    assert c.step(back, 0.0597).fc2_vtol_request == VtolMode.MC
    assert c.step(replace(back, vtol_state=VtolMode.MC), 0.0598).fc2_vtol_request == VtolMode.FW  # pushes again
    # before FC2 reaches FW (TRANSITION_TO_FW) the same speeds keep the request: the pusher accelerates it
    tr = replace(ff, vtol_state=VtolMode.TRANSITION_TO_FW, horizontal_speed_m_s=15.0)
    assert c.step(tr, 0.0599).fc2_vtol_request == VtolMode.FW
    out = c.step(replace(ff, horizontal_speed_m_s=21.0), 0.06)
    assert out.telemetry["cb_thrust_left_n"] == pytest.approx(0.5 * PAPER.cb_max_thrust_n)  # half the slider
    slowing = c.step(replace(ff, command=C.VTOL, horizontal_speed_m_s=21.0), 0.07)
    assert slowing.state == S.FORWARD_FLIGHT
    assert slowing.fc2_vtol_request == VtolMode.MC
    assert slowing.actuators.cb_throttle_left == -1.0  # thrust down to slow


def test_forward_thrust_is_the_slider_capped_by_the_room_speed_governor() -> None:
    """FORWARD_FLIGHT: the slider asks for a share of both motors' 16 N; the governor (room default 3 m/s)
    lets full thrust accelerate the vehicle only up to the limit, where the drag alone is carried."""
    cfg = ControlConfig()
    limit = cfg.forward_speed_limit_m_s
    c = core(S.FORWARD_FLIGHT)
    ff = replace(BASE, command=C.FORWARD_FLIGHT, wing_flip_deg=190.0)

    def total(stick: float, v: float | None, t: float) -> float:
        out = c.step(replace(ff, forward_thrust_stick=stick, horizontal_speed_m_s=v), t)
        assert out.state == S.FORWARD_FLIGHT
        assert out.telemetry["cb_thrust_left_n"] == out.telemetry["cb_thrust_right_n"]
        return out.telemetry["cb_thrust_left_n"] + out.telemetry["cb_thrust_right_n"]

    # a little slider at room speed: exactly what it asks for (the bidirectional scenario's 0.05)
    assert total(0.05, 1.0, 0.01) == pytest.approx(0.05 * 2 * PAPER.cb_max_thrust_n)
    # full slider from rest: capped at m * gain * limit (+ no drag at rest), well below 16 N
    assert total(1.0, 0.0, 0.02) == pytest.approx(PAPER.mass_kg * cfg.forward_speed_gain_per_s * limit)
    speeds = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, limit]
    thrusts = [total(1.0, v, 0.03 + 0.01 * k) for k, v in enumerate(speeds)]
    assert all(b < a for a, b in itertools.pairwise(thrusts))
    assert thrusts[-1] == pytest.approx(forward_drag_n(PAPER, limit))  # at the limit: the drag only
    assert total(1.0, limit + 0.5, 0.2) == 0.0
    # unknown speed: no thrust, said once
    out = c.step(replace(ff, forward_thrust_stick=1.0, horizontal_speed_m_s=None), 0.3)
    assert out.telemetry["cb_thrust_left_n"] == 0.0
    assert any("horizontal speed unknown" in e.text for e in out.events)
    # the pure function: slider clamped, NaN stick = nothing
    assert forward_thrust_n(2.0, 1.0, cfg, PAPER) == forward_thrust_n(1.0, 1.0, cfg, PAPER)
    assert forward_thrust_n(math.nan, 1.0, cfg, PAPER) == 0.0
    # open air (trimmed-forward): a raised limit lets the slider through at 15 m/s
    air = replace(cfg, forward_speed_limit_m_s=30.0)
    assert forward_thrust_n(1.0, 15.0, air, PAPER) == pytest.approx(2 * PAPER.cb_max_thrust_n)


def test_rotor_acceleration_after_an_abort_tilts_back_before_spinning_up() -> None:
    c = core(S.DECELERATION_PREPARATION)
    run(c, replace(BASE, command=C.FORWARD_FLIGHT, rotor_speed_rad_s=0.0), 0.6)  # model tilts to +z
    outs = run(c, replace(BASE, command=C.VTOL, rotor_speed_rad_s=0.0), 1.2, t0=0.6)
    assert outs[0].state == S.ROTOR_ACCELERATION
    assert outs[0].telemetry["rotor_speed_target_rad_s"] == 0.0  # not yet
    assert (outs[0].actuators.cb_tilt_left, outs[0].actuators.cb_tilt_right) == (1.0, 1.0)
    spinning = [k for k, o in enumerate(outs) if o.telemetry["rotor_speed_target_rad_s"] > 0.0]
    assert spinning
    assert spinning[0] * 0.01 >= 0.3 + ModesConfig().servo_margin_s - 0.02


def test_yaw_target_follows_the_measured_yaw_while_the_stick_turns_and_holds_after() -> None:
    c = core(S.VTOL)
    turning = replace(BASE, command=C.VTOL, rotor_speed_rad_s=80.0, yaw_rate_stick_rad_s=0.2, yaw_rad=0.3)
    outs = run(c, turning, 1.0)
    assert outs[-1].telemetry["yaw_target_rad"] == pytest.approx(0.3)  # free: the vehicle's own yaw
    assert outs[-1].telemetry["yaw_rate_sp_rad_s"] == pytest.approx(0.2, abs=0.01)  # the stick, fed forward
    held = run(c, replace(turning, yaw_rate_stick_rad_s=0.0), 2.0, t0=1.0)  # locked where it stopped
    moved = run(c, replace(turning, yaw_rate_stick_rad_s=0.0, yaw_rad=0.5), 0.1, t0=3.0)
    assert held[-1].telemetry["yaw_target_rad"] == pytest.approx(0.3)
    assert moved[-1].telemetry["yaw_target_rad"] == pytest.approx(0.3)


def test_invalid_config_is_refused_with_every_problem() -> None:
    with pytest.raises(ConfigError) as exc:
        FlightModeCore(ModesConfig(settle_s=0.0), ControlConfig(loop_hz=0.0), ActuatorConfig(), PAPER)
    text = str(exc.value)
    assert "modes.settle_s" in text
    assert "control.loop_hz" in text


# --- resume after a daemon restart ----------------------------------------------------------------
RESUME = [
    ("disarmed", ResumeObservation(False, False), S.DISARMED),
    ("armed_spinning_airborne", ResumeObservation(True, True, VtolMode.MC, False, 79.0), S.VTOL),
    ("armed_spinning_landed_at_hover", ResumeObservation(True, True, VtolMode.MC, True, 80.5), S.VTOL),
    ("armed_half_speed_airborne", ResumeObservation(True, True, VtolMode.MC, False, 40.0), S.ROTOR_ACCELERATION),
    ("armed_half_speed_landed", ResumeObservation(True, True, VtolMode.MC, True, 40.0), S.ROTOR_SPIN_UP),
    (
        "armed_spinning_down_landed",
        ResumeObservation(True, True, VtolMode.MC, True, 40.0, last_state=S.ARMED),
        S.ARMED,
    ),
    ("armed_stopped_landed", ResumeObservation(True, True, VtolMode.MC, True, 0.0), S.ARMED),
    ("fw", ResumeObservation(True, True, VtolMode.FW, False, 0.0), S.FORWARD_FLIGHT),
    (
        "stopped_airborne_in_ff",
        ResumeObservation(True, True, VtolMode.MC, False, 0.0, last_state=S.FORWARD_FLIGHT),
        S.FORWARD_FLIGHT,
    ),
    ("stopped_airborne_unknown", ResumeObservation(True, True, VtolMode.MC, False, 0.0), S.VTOL_INITIATION),
    ("killed", ResumeObservation(False, False, last_state=S.KILL), S.KILL),
]


@pytest.mark.parametrize(("obs", "expected"), [pytest.param(o, e, id=i) for i, o, e in RESUME])
def test_resume_picks_the_matching_state(obs: ResumeObservation, expected: FlightState) -> None:
    st, why = resume_state(obs, ModesConfig(), 80.0)
    assert st == expected, why


def test_a_restart_never_starts_a_forward_transition_from_the_switch_it_finds() -> None:
    """The pilot's switch is at FORWARD_FLIGHT when the new daemon resumes in VTOL (an abort before the
    crash, or a crash just as the pilot switched): nothing starts until the switch moves out and back."""
    c = core()
    hover = replace(BASE, command=C.FORWARD_FLIGHT, rotor_speed_rad_s=80.0, height_m=1.5)
    obs = ResumeObservation(True, True, VtolMode.MC, False, 80.0, command=C.FORWARD_FLIGHT)
    assert c.resume(obs, 5.0) == S.VTOL
    outs = run(c, hover, 1.0, t0=5.0)
    assert {o.state for o in outs} == {S.VTOL}
    texts = [e.text for o in outs for e in o.events]
    assert sum("the daemon restarted: move the mode switch out of FORWARD_FLIGHT" in t for t in texts) == 1
    run(c, replace(hover, command=C.VTOL), 0.05, t0=6.0)
    outs = run(c, hover, 0.05, t0=6.05)
    assert outs[-1].state == S.DECELERATION_PREPARATION  # the pilot's fresh FORWARD_FLIGHT


def test_a_restart_on_the_ground_never_spins_up_from_the_switch_it_finds() -> None:
    c = core()
    ground = replace(BASE, command=C.VTOL, landed=True, rotor_speed_rad_s=0.0)
    assert c.resume(ResumeObservation(True, True, VtolMode.MC, True, 0.0, command=C.VTOL), 5.0) == S.ARMED
    outs = run(c, ground, 1.0, t0=5.0)
    assert {o.state for o in outs} == {S.ARMED}
    run(c, replace(ground, command=C.NULL), 0.05, t0=6.0)
    assert run(c, ground, 0.05, t0=6.05)[-1].state == S.ROTOR_SPIN_UP


def test_resume_never_stops_a_spinning_rotor() -> None:
    c = core()
    assert c.resume(ResumeObservation(True, True, VtolMode.MC, False, 80.0), 5.0) == S.VTOL
    out = c.step(replace(BASE, command=C.VTOL, rotor_speed_rad_s=80.0), 5.01)
    assert out.state == S.VTOL
    assert out.telemetry["rotor_speed_target_rad_s"] == pytest.approx(80.0)
    assert out.actuators.rotor_esc > 0.0  # holding against the drag
    assert any("resumed" in e.text for e in out.events)
