"""The final homing (RotorController in DECEL_HOME below the homing speed) from any state a daemon restart or a
late hand-over can give it: it must end at the lock, held there as the state machine needs it before the wing
is flipped and latched, within a time derived from the config, and never drive the rotor harder than the
brake and the ESC allow it today.

Found in the sim (docs/sim-results.md, daemon-crash): the rotor crossed the lock at 2.1 rad/s, above the old
capture window (0.2 rad, 1 rad/s), and the homing, which never re-accelerated, crept a whole turn at 1.1 rad/s
(the lagged braking had slowed it after the crossing) and ROTOR_DECELERATION timed out.

The rotor: I_rotor * dw/dt = tau - drag(w) (the paper's drag model), the ESC's torque limit, and, in the "loop"
variant, what stands between the controller and the rotor on the rig and in the sim: the daemon's 50 Hz
actuator decimation, the configured delay ticks and the motor's first-order lag (``motor_time_constant_s``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from spero_onboard.control.config import ControlConfig
from spero_onboard.control.rotor import RotorController, RotorMode
from spero_onboard.core.params import PAPER
from spero_onboard.modes.config import ModesConfig

pytestmark = pytest.mark.unit

CFG = ControlConfig()
MODES = ModesConfig()
DT = CFG.dt_s
TWO_PI = 2.0 * math.pi
W_H = CFG.homing_speed_rad_s
A_H = CFG.homing_decel_rad_s2
I_R = PAPER.i_rotor_z_kg_m2

# The time the final homing may take from any state it is handed, from the config (not from the result):
# stopping a rotor that turns the wrong way at up to the homing speed (w_h / a_h), one turn at the homing speed
# along the homing curve in and out (2 pi / w_h + w_h / a_h), the hold settling onto the lock (a critically
# damped pair settles to 2 % in 5.8 / omega_n, omega_n = sqrt(kp / I_rotor); the default gains are critically
# damped, checked below), the loop's delay, and the state machine's settle time on the "homed" guard.
OMEGA_N = math.sqrt(CFG.homing_kp_n_m_per_rad / I_R)
LOOP_DELAY_S = CFG.actuator_delay_ticks * DT + 1.0 / CFG.actuator_hz + PAPER.motor_time_constant_s
BOUND_S = W_H / A_H + TWO_PI / W_H + W_H / A_H + 5.8 / OMEGA_N + LOOP_DELAY_S + MODES.settle_s


@dataclass(frozen=True, slots=True)
class Run:
    t_homed_s: float | None  # when the state machine's "rotor stopped and homed" guard had held settle_s
    homed_at_end: bool
    max_speed_rad_s: float
    travel_rad: float  # forward travel (unwrapped angle at the end minus at the start)
    wound_back_rad: float  # the most the rotor turned backwards from the furthest it had got
    envelope: list[str]  # ticks where the torque left today's envelope


def _envelope_problem(w: float, tau: float) -> str | None:
    """Today's envelope for the torque the homing may command at the measured speed ``w``:
    - the ESC's limit, both signs;
    - turning forward at or above the homing speed: brake only (tau <= drag), as LOCK does;
    - below it, drive at most homing_max_n_m beyond the drag (the hold's clamp, the property tests' allowance);
    - stopped or turning backwards: pushed backwards at most homing_max_n_m (the hold's clamp: the brake
      reverses the rotor only as the lock-angle hold does), braking a backward spin up to the ESC's limit."""
    limit = PAPER.rotor_torque_limit_n_m
    drag = PAPER.rotor_drag_torque_n_m(w)
    m = CFG.homing_max_n_m
    eps = 1e-12
    if abs(tau) > limit + eps:
        return f"w={w:+.3f}: tau {tau:+.4f} beyond the ESC's limit"
    if w >= W_H and tau > drag + eps:
        return f"w={w:+.3f}: tau {tau:+.4f} drives a rotor at or above the homing speed"
    if 0.0 < w < W_H and tau > drag + m + eps:
        return f"w={w:+.3f}: tau {tau:+.4f} drives more than the hold's clamp"
    if w <= 0.0 and tau < drag - m - eps:
        return f"w={w:+.3f}: tau {tau:+.4f} pushes the rotor backwards harder than the hold's clamp"
    return None


def _fly(w0: float, angle0: float, *, loop: bool, seconds: float = BOUND_S + 1.5) -> Run:
    """Hand the homing (w0, angle0) as a restart does (a new controller reset to the measured speed), then run it."""
    rc = RotorController(CFG, PAPER)
    rc.reset(w0)
    w, a = w0, angle0
    decim = max(1, round(CFG.loop_hz / CFG.actuator_hz)) if loop else 1
    delay = CFG.actuator_delay_ticks if loop else 0
    lag_s = PAPER.motor_time_constant_s if loop else 0.0
    pipeline = [0.0] * delay  # commands computed, not yet acting
    sent = 0.0
    tau_motor = 0.0
    sub = 10
    h = DT / sub
    lag_a = math.exp(-h / lag_s) if lag_s > 0 else 0.0
    held_since: float | None = None
    t_homed: float | None = None
    furthest = a
    wound = 0.0
    max_w = abs(w0)
    bad: list[str] = []
    for k in range(round(seconds / DT)):
        t = k * DT
        # the state machine's guard on what it measures this tick
        homed = abs(w) < MODES.rotor_stopped_rad_s and abs(math.remainder(a, TWO_PI)) <= MODES.home_angle_tol_rad
        if homed:
            held_since = t if held_since is None else held_since
            if t_homed is None and t - held_since >= MODES.settle_s - 1e-9:
                t_homed = t
        else:
            held_since = None
        cmd = rc.step(RotorMode.DECEL_HOME, w, math.remainder(a, TWO_PI), DT)
        problem = _envelope_problem(w, cmd.torque_n_m)
        if problem:
            bad.append(f"t={t:.2f} {problem}")
        if k % decim == 0:
            sent = cmd.torque_n_m
        pipeline.append(sent)
        acting = pipeline.pop(0)
        for _ in range(sub):
            tau_motor = lag_a * tau_motor + (1.0 - lag_a) * acting if loop else acting
            w += (tau_motor - PAPER.rotor_drag_torque_n_m(w)) / I_R * h
            a += w * h
        furthest = max(furthest, a)
        wound = max(wound, furthest - a)
        max_w = max(max_w, abs(w))
    homed_end = abs(w) < MODES.rotor_stopped_rad_s and abs(math.remainder(a, TWO_PI)) <= MODES.home_angle_tol_rad
    return Run(t_homed, homed_end, max_w, a - angle0, wound, bad)


# the states a restart or a late hand-over can give the final homing
CROSSINGS = [(w, e) for w in (1.5, 2.1, 2.5, 3.0) for e in (-0.05, 0.0, 0.03)]  # at the lock, faster than capture
JUST_SHORT = [(0.3, -0.3), (0.3, -0.25), (0.0, -0.3), (0.3, -1.0)]  # crawling up to it, or stopped short
ANYWHERE = [(w, -math.pi + k * TWO_PI / 16) for w in (-1.0, 0.0, 1.0, 2.5, 4.0, W_H) for k in range(16)]


def test_the_default_hold_is_critically_damped_so_the_bound_applies() -> None:
    zeta = CFG.homing_kd_n_m_per_rad_s / (2.0 * math.sqrt(CFG.homing_kp_n_m_per_rad * I_R))
    assert zeta == pytest.approx(1.0, abs=0.05)
    # and it fits in what ROTOR_DECELERATION leaves after the profile's braking from hover
    budget_s = MODES.rotor_deceleration.timeout_s - CFG.hover_speed_rad_s / CFG.rotor_decel_rad_s2
    assert budget_s > BOUND_S


@pytest.mark.parametrize("loop", [False, True], ids=["ideal", "loop"])
@pytest.mark.parametrize(("w0", "angle0"), CROSSINGS + JUST_SHORT + ANYWHERE)
def test_the_final_homing_ends_held_at_the_lock_from_any_state(w0: float, angle0: float, loop: bool) -> None:
    run = _fly(w0, angle0, loop=loop)
    assert run.t_homed_s is not None, f"never homed from w={w0} angle={angle0:+.3f}"
    assert run.t_homed_s <= BOUND_S, f"homed after {run.t_homed_s:.2f} s > {BOUND_S:.2f} s"
    assert run.homed_at_end, "left the lock after homing"
    assert not run.envelope, run.envelope[:5]
    # never faster than it was handed or the homing speed (the progress check of ROTOR_DECELERATION)
    assert run.max_speed_rad_s <= max(abs(w0), W_H) + 1e-9
    # at most one turn beyond the lock ahead, and never wound back further than the hold's linear range
    assert run.travel_rad <= (-angle0) % TWO_PI + TWO_PI
    assert run.wound_back_rad <= CFG.homing_max_n_m / CFG.homing_kp_n_m_per_rad + 1e-9


@pytest.mark.parametrize("loop", [False, True], ids=["ideal", "loop"])
@pytest.mark.parametrize(("w0", "angle0"), CROSSINGS)
def test_a_crossing_too_fast_for_the_old_window_is_caught_without_a_turn(w0: float, angle0: float, loop: bool) -> None:
    """A rotor at the lock at up to 3 rad/s is stopped there, not sent round a whole turn."""
    run = _fly(w0, angle0, loop=loop)
    assert abs(run.travel_rad) < math.pi, run
    assert run.t_homed_s is not None
    assert run.t_homed_s <= 5.8 / OMEGA_N + LOOP_DELAY_S + MODES.settle_s + w0 / A_H, run
