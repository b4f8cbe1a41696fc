"""Closed loop: the flight-mode core's rotor and yaw controllers fly the SIL plant directly (PlantInputs at
100 Hz, no MAVLink). The vehicle hovers on its quads under a simple altitude hold of the test's own (FC2's
job in flight; equal quad throttles put no yaw moment on the body, so the quads give no yaw assist here:
the counterbalances and the rotor are the only yaw actuators). The airborne spin-up 0 -> 80 rad/s is
ROTOR_ACCELERATION, the deceleration 80 -> 0 is DECELERATION_PREPARATION + ROTOR_DECELERATION; each is
flown with the d_yaw feedforward on and off and the peak yaw error is compared (printed with -s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import pytest

from sim.interfaces import PlantInputs, PlantTruth
from sim.plant import Plant
from spero_onboard.allocation.config import ActuatorConfig
from spero_onboard.control.config import ControlConfig
from spero_onboard.core.messages import ModeInputs
from spero_onboard.core.params import GRAVITY_M_S2, PAPER
from spero_onboard.core.states import Command, FlightState
from spero_onboard.modes.config import ModesConfig
from spero_onboard.modes.core import FlightModeCore

pytestmark = pytest.mark.sim

S = FlightState
DT = 0.01
HEIGHT_M = 1.5


def _yaw(q: tuple[float, float, float, float]) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _inputs(tr: PlantTruth, command: Command) -> ModeInputs:
    vx, vy, _ = tr.vel_ned_m_s
    return ModeInputs(
        arm=True,
        command=command,
        rotor_speed_rad_s=tr.rotor_speed_rad_s,
        cb_speed_left_rad_s=tr.cb_speed_left_rad_s,
        cb_speed_right_rad_s=tr.cb_speed_right_rad_s,
        rotor_angle_rad=tr.rotor_angle_rad,
        wing_flip_deg=tr.wing_flip_deg,
        yaw_rad=_yaw(tr.q_frd_to_ned_wxyz),
        yaw_rate_rad_s=tr.rates_frd_rad_s[2],
        height_m=-tr.pos_ned_m[2],
        horizontal_speed_m_s=math.hypot(vx, vy),
        landed=tr.landed,
        mocap_healthy=True,
        fc1_link_up=True,
        fc2_link_up=True,
        rc_ok=True,
        preflight_ok=True,
        preflight_reason="",
        fc1_armed=True,
        fc2_armed=True,
    )


@dataclass
class Flight:
    states: list[tuple[float, FlightState]] = field(default_factory=list)
    # peak |yaw error| (from the yaw held at the start) per state
    peak_rad: dict[FlightState, float] = field(default_factory=dict)
    max_alt_err_m: float = 0.0
    final_rotor_speed: float = math.nan


def fly(feedforward: bool, duration_s: float = 9.0, abort_after_decel_s: float | None = None) -> Flight:
    """``abort_after_decel_s``: the pilot switches back to VTOL that long into ROTOR_DECELERATION."""
    params = PAPER
    plant = Plant(params, seed=1)
    plant.reset_pose(pos_ned_m=(0.0, 0.0, -HEIGHT_M), yaw_rad=0.3)
    core = FlightModeCore(
        ModesConfig(),
        ControlConfig(yaw_feedforward=feedforward),
        ActuatorConfig(),
        params,
        initial=S.ROTOR_ACCELERATION,
        now_s=0.0,
    )
    out = Flight()
    yaw0 = 0.3
    alt_i = 0.0
    command = Command.VTOL
    t_vtol: float | None = None
    aborted = False
    flip_target = 0.0
    for k in range(round(duration_s / DT)):
        t = k * DT
        tr = plant.truth()
        if t_vtol is not None and t >= t_vtol + 1.5 and not aborted:
            command = Command.FORWARD_FLIGHT
        t_decel = next((ts for ts, st in out.states if st == S.ROTOR_DECELERATION), None)
        if abort_after_decel_s is not None and t_decel is not None and t >= t_decel + abort_after_decel_s:
            command, aborted = Command.VTOL, True
        mo = core.step(_inputs(tr, command), t)
        if not out.states or out.states[-1][1] != mo.state:
            out.states.append((t, mo.state))
            if mo.state == S.VTOL and t_vtol is None:
                t_vtol = t
        if any(e.text == "flip wing to SAME" for e in mo.events):
            flip_target = 190.0
        err = abs(_wrap(_yaw(tr.q_frd_to_ned_wxyz) - yaw0))
        out.peak_rad[mo.state] = max(out.peak_rad.get(mo.state, 0.0), err)
        # the test's altitude hold on the quads (stands in for FC2's)
        h, vh = -tr.pos_ned_m[2], -tr.vel_ned_m_s[2]
        e = HEIGHT_M - h
        alt_i += 2.0 * e * DT
        force = params.mass_kg * (GRAVITY_M_S2 + 6.0 * e - 5.0 * vh) + params.mass_kg * alt_i
        out.max_alt_err_m = max(out.max_alt_err_m, abs(e))
        q = max(0.0, min(1.0, force / (4.0 * params.quad_max_thrust_n)))
        a = mo.actuators
        plant.step(
            PlantInputs(
                rotor_esc=a.rotor_esc,
                cb_throttle_left=a.cb_throttle_left,
                cb_throttle_right=a.cb_throttle_right,
                cb_tilt_left=a.cb_tilt_left,
                cb_tilt_right=a.cb_tilt_right,
                cop_rail=a.cop_rail,
                wing_flip_target_deg=flip_target,
                quad_throttle=(q, q, q, q),
            ),
            DT,
        )
    out.final_rotor_speed = plant.truth().rotor_speed_rad_s
    return out


SPIN_UP = (S.ROTOR_ACCELERATION, S.VTOL)
DECEL = (S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION)


def _peak(f: Flight, states: tuple[FlightState, ...]) -> float:
    return max(f.peak_rad.get(s, 0.0) for s in states)


@pytest.fixture(scope="module")
def flights() -> dict[bool, Flight]:
    return {ff: fly(ff) for ff in (True, False)}


def test_transition_sequence_is_flown(flights: dict[bool, Flight]) -> None:
    for f in flights.values():
        names = [s for _, s in f.states]
        assert names[:5] == [
            S.ROTOR_ACCELERATION,
            S.VTOL,
            S.DECELERATION_PREPARATION,
            S.ROTOR_DECELERATION,
            S.FORWARD_FLIGHT_INITIATION,
        ]
        assert abs(f.final_rotor_speed) < 0.5
        assert f.max_alt_err_m < 0.2


def test_yaw_error_small_and_bounded_and_smaller_with_the_feedforward(flights: dict[bool, Flight]) -> None:
    on, off = flights[True], flights[False]
    up_on, up_off = _peak(on, SPIN_UP), _peak(off, SPIN_UP)
    down_on, down_off = _peak(on, DECEL), _peak(off, DECEL)
    print(
        f"\npeak |yaw error| rad: spin-up 0->80 with feedforward {up_on:.4f}, without {up_off:.4f}; "
        f"deceleration 80->0 with {down_on:.4f}, without {down_off:.4f}"
    )
    assert up_on < 0.02
    assert down_on < 0.03
    assert up_on < up_off
    assert down_on < down_off


def test_abort_mid_deceleration_returns_to_vtol_with_yaw_held() -> None:
    """Back to VTOL 1 s into the braking (rotor near 40 rad/s, counterbalances at +z opposite): the
    rotor is held at its speed by modulation while they tilt back, then spins up again."""
    f = fly(True, duration_s=12.0, abort_after_decel_s=1.0)
    names = [s for _, s in f.states]
    assert names[:6] == [
        S.ROTOR_ACCELERATION,
        S.VTOL,
        S.DECELERATION_PREPARATION,
        S.ROTOR_DECELERATION,
        S.ROTOR_ACCELERATION,
        S.VTOL,
    ]
    assert abs(f.final_rotor_speed - 80.0) < 2.0
    peak = max(f.peak_rad.values())
    print(f"\nabort mid-deceleration: peak |yaw error| {peak:.4f} rad")
    assert peak < 0.05


def fly_cycle() -> tuple[list[tuple[float, FlightState]], float]:
    """Table -> arm -> spin-up on the table -> take off -> forward transition (the pilot flips the wing on
    the announcement) -> back transition -> land -> disarm. Returns the states entered and the peak
    |yaw error| (the loop's, against its target) while airborne in states 3, 4, 5 and 9."""
    params = PAPER
    plant = Plant(params, seed=2)
    core = FlightModeCore(ModesConfig(), ControlConfig(), ActuatorConfig(), params, now_s=0.0)
    states: list[tuple[float, FlightState]] = [(0.0, S.DISARMED)]
    flip = 0.0
    alt_i = 0.0
    table_h = -plant.truth().pos_ned_m[2]
    h_ref = table_h
    peak = 0.0
    t_event = 0.0
    arm, command = True, Command.NULL
    phase = "arm"
    for k in range(round(40.0 / DT)):
        t = k * DT
        tr = plant.truth()
        st = states[-1][1] if states else S.DISARMED
        # the scripted pilot
        if phase == "arm" and st == S.ARMED and t > 1.0:
            command, phase = Command.VTOL, "spin"
        elif phase == "spin" and st == S.VTOL:
            phase, t_event = "climb", t
        elif phase == "climb":
            h_ref = min(HEIGHT_M, table_h + 0.5 * (t - t_event))
            if h_ref >= HEIGHT_M and t - t_event > 4.0:
                command, phase = Command.FORWARD_FLIGHT, "forward"
        elif phase == "forward" and st == S.FORWARD_FLIGHT:
            phase, t_event = "cruise", t
        elif phase == "cruise" and t - t_event > 1.0:
            command, phase = Command.VTOL, "back"
        elif phase == "back" and st == S.VTOL:
            phase, t_event = "hover", t
        elif phase == "hover" and t - t_event > 1.0:
            h_ref = max(table_h - 0.2, h_ref - 0.5 * DT)
            if tr.landed:
                command, phase = Command.NULL, "landed"
        elif phase == "landed" and st == S.ARMED:
            arm = False
        inputs = replace(_inputs(tr, command), arm=arm, fc1_armed=arm or st != S.DISARMED)
        mo = core.step(inputs, t)
        if not states or states[-1][1] != mo.state:
            states.append((t, mo.state))
        for e in mo.events:
            if e.text == "flip wing to SAME":
                flip = 190.0
            elif e.text == "flip wing to OPPOSITE":
                flip = 0.0
        if (
            mo.state in (S.VTOL, S.DECELERATION_PREPARATION, S.ROTOR_DECELERATION, S.ROTOR_ACCELERATION)
            and not tr.landed
        ):
            peak = max(peak, abs(mo.telemetry.get("yaw_error_rad", 0.0)))
        h, vh = -tr.pos_ned_m[2], -tr.vel_ned_m_s[2]
        e = h_ref - h
        if not tr.landed or h_ref > table_h + 0.05:
            alt_i += 2.0 * e * DT
        force = params.mass_kg * (GRAVITY_M_S2 + 6.0 * e - 5.0 * vh + alt_i) if phase not in ("arm", "spin") else 0.0
        q = max(0.0, min(1.0, force / (4.0 * params.quad_max_thrust_n)))
        a = mo.actuators
        plant.step(
            PlantInputs(
                rotor_esc=0.0 if math.isnan(a.rotor_esc) else a.rotor_esc,
                cb_throttle_left=a.cb_throttle_left,
                cb_throttle_right=a.cb_throttle_right,
                cb_tilt_left=0.0 if math.isnan(a.cb_tilt_left) else a.cb_tilt_left,
                cb_tilt_right=0.0 if math.isnan(a.cb_tilt_right) else a.cb_tilt_right,
                cop_rail=-1.0 if math.isnan(a.cop_rail) else a.cop_rail,
                wing_flip_target_deg=flip,
                quad_throttle=(q, q, q, q),
            ),
            DT,
        )
        if phase == "landed" and mo.state == S.DISARMED:
            break
    return states, peak


def test_full_cycle_with_the_pilot_flipping_the_wing() -> None:
    states, peak = fly_cycle()
    names = [s.name for _, s in states]
    assert names == [
        "DISARMED",
        "ARMED",
        "ROTOR_SPIN_UP",
        "VTOL",
        "DECELERATION_PREPARATION",
        "ROTOR_DECELERATION",
        "FORWARD_FLIGHT_INITIATION",
        "FORWARD_FLIGHT",
        "VTOL_INITIATION",
        "ROTOR_ACCELERATION",
        "VTOL",
        "ARMED",
        "DISARMED",
    ]
    t = {s.name + str(i): ts for i, (ts, s) in enumerate(states)}
    forward_s = t["FORWARD_FLIGHT7"] - t["DECELERATION_PREPARATION4"]
    backward_s = t["VTOL10"] - t["VTOL_INITIATION8"]
    print(f"\nforward transition {forward_s:.2f} s, backward {backward_s:.2f} s, peak |yaw error| {peak:.4f} rad")
    assert 3.0 < forward_s < 8.0
    assert 2.0 < backward_s < 6.0
    assert peak < 0.05


if __name__ == "__main__":
    for ff in (True, False):
        f = fly(ff)
        print(ff, [(round(t, 2), s.name) for t, s in f.states])
        print({s.name: round(v, 4) for s, v in f.peak_rad.items()}, f.max_alt_err_m, f.final_rotor_speed)
