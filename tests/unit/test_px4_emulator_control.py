"""FC2's multicopter control: mixer signs, gains from the params file, and closed loop hover/translation with
the boards' quad plant and with the SPERO plant at 100 Hz (pure, no sockets: the EKF is fed directly)."""

from __future__ import annotations

import math
import statistics

import pytest

from sim.interfaces import PlantTruth
from sim.px4.ekf import quat_to_euler
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.inputs import merge_inputs
from sim.px4.mc_control import PAPER_MC_GAINS, McGains, QuadXMixer
from sim.px4.params import ParamStore, default_params_path, load_params_file
from sim.px4.quad_plant import QuadPlant

pytestmark = pytest.mark.unit


def _fc2() -> Fc2Board:
    return Fc2Board(port=None, params=ParamStore(load_params_file(default_params_path("fc2"))))


def test_mixer_signs_follow_px4_quad_x() -> None:
    m = QuadXMixer()
    hover = 20.0
    base = m.mix(hover, (0.0, 0.0, 0.0))
    assert len(set(base)) == 1
    roll = m.mix(hover, (0.5, 0.0, 0.0))  # roll right: left motors (RL, FL) push harder
    assert roll[1] > base[1] and roll[2] > base[2] and roll[0] < base[0]  # noqa: PT018
    pitch = m.mix(hover, (0.0, 0.5, 0.0))  # nose up: front motors (FR, FL)
    assert pitch[0] > base[0] and pitch[2] > base[2] and pitch[1] < base[1]  # noqa: PT018
    yaw = m.mix(hover, (0.0, 0.0, 0.05))  # +yaw: motors 1, 2
    assert yaw[0] > base[0] and yaw[1] > base[1] and yaw[2] < base[2]  # noqa: PT018


def test_mixer_gives_up_yaw_first_on_saturation() -> None:
    m = QuadXMixer()
    out = m.mix(39.0, (0.0, 0.0, 1.0))
    assert max(out) <= 1.0
    assert sum(out) == pytest.approx(3.9, abs=1e-6)  # thrust kept


def test_gains_from_params_file_with_paper_fallbacks() -> None:
    g = McGains.from_params(ParamStore(load_params_file(default_params_path("fc2"))))
    assert (g.xy_p, g.xy_vel_p, g.xy_vel_i, g.xy_vel_d) == (0.95, 1.8, 0.4, 0.2)
    assert (g.z_p, g.z_vel_p, g.z_vel_i) == (1.0, 4.0, 2.0)
    assert (g.vel_max_up_m_s, g.vel_max_dn_m_s) == (3.0, 1.5)
    custom = McGains.from_params(ParamStore([], {"MPC_XY_P": 0.5}))
    assert custom.xy_p == 0.5
    assert custom.z_vel_p == PAPER_MC_GAINS["MPC_Z_VEL_P_ACC"]
    assert "MPC_Z_VEL_P_ACC" in custom.missing
    assert "MPC_XY_P" not in custom.missing


def _vision(b: Fc2Board, t: float, tr: PlantTruth) -> None:
    b.ekf.on_vision(t, t, pos_ned_m=tr.pos_ned_m, q_wxyz=tr.q_frd_to_ned_wxyz, frame_id=1, reset_counter=0)


def _fly_quad(rc_script: dict[int, list[int]], seconds: float) -> tuple[Fc2Board, QuadPlant, list[PlantTruth]]:
    b = _fc2()
    plant = QuadPlant()
    rc = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
    b.set_rc(rc)
    truths: list[PlantTruth] = []
    for i in range(round(seconds * 100)):
        t = i * 0.01
        if i == 50:
            b.ekf.set_origin(42.0, -71.0, 10.0)
            assert b._on_arm_disarm(1.0, 0.0, t) == 0
        if i in rc_script:
            b.set_rc(rc_script[i])
        tr = plant.truth()
        if i % 2 == 0:
            _vision(b, t, tr)
        b.step(t, tr)
        plant.advance(t + 0.01, b.outputs().quad_throttle)
        truths.append(plant.truth())
    return b, plant, truths


def test_position_mode_takeoff_hover_holds_to_a_few_cm_at_100hz() -> None:
    up = [1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000]
    centre = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
    b, _plant, truths = _fly_quad({60: up, 160: centre}, 12.0)
    assert b.landed_state == 2
    hover = truths[700:]
    sp = b.setpoint.pos_ned_m
    assert sp[2] < -1.0  # climbed
    errs = [math.dist(tr.pos_ned_m, sp) for tr in hover]
    assert max(errs) < 0.05


def test_pitch_stick_flies_forward_in_body_x_and_centred_stick_holds() -> None:
    up = [1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000]
    centre = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
    fwd = [1500, 1800, 1500, 1500, 1000, 1000, 1000, 1000]
    b, _, truths = _fly_quad({60: up, 160: centre, 400: fwd, 600: centre}, 14.0)
    assert truths[599].vel_ned_m_s[0] > 1.0  # yaw 0: body x = north
    assert abs(truths[599].pos_ned_m[1]) < 0.05
    end = truths[-1]
    assert math.hypot(*end.vel_ned_m_s[:2]) < 0.1
    assert math.dist(end.pos_ned_m, b.setpoint.pos_ned_m) < 0.1


def test_yaw_stick_turns_through_the_quads_yaw_moment() -> None:
    up = [1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000]
    centre = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
    yaw_right = [1500, 1500, 1500, 1800, 1000, 1000, 1000, 1000]
    _, _, truths = _fly_quad({60: up, 160: centre, 400: yaw_right, 500: centre}, 9.0)
    yaw = quat_to_euler(truths[-1].q_frd_to_ned_wxyz)[2]
    assert yaw > 0.3  # turned right (+ yaw, FRD)


def test_hover_with_the_spero_plant_at_100hz() -> None:
    from sim.plant import Plant

    fc1 = Fc1Board(port=None, params=ParamStore(load_params_file(default_params_path("fc1"))))
    b = _fc2()
    plant = Plant()
    rc = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
    b.set_rc(rc)
    errs: list[tuple[float, float, float]] = []
    for i in range(1500):
        t = i * 0.01
        if i == 50:
            b.ekf.set_origin(42.0, -71.0, 10.0)
            assert b._on_arm_disarm(1.0, 0.0, t) == 0
            b.set_rc([1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000])
        if i == 150:
            b.set_rc(rc)
        tr = plant.truth()
        if i % 2 == 0:
            _vision(b, t, tr)
        b.step(t, tr)
        u = merge_inputs(fc1.outputs(), b.outputs(), 0.0)
        for _ in range(5):
            plant.step(u, 0.002)
        if i > 800:
            tr = plant.truth()
            errs.append(tuple(tr.pos_ned_m[k] - b.setpoint.pos_ned_m[k] for k in range(3)))  # type: ignore[arg-type]
    fc1.close()
    b.close()
    rms = [math.sqrt(statistics.fmean(e[k] ** 2 for e in errs)) for k in range(3)]
    assert max(rms) < 0.03


@pytest.mark.parametrize("rate_hz", [100, 250])
def test_runner_driven_control_step_holds_hover(rate_hz: int) -> None:
    b = Fc2Board(port=None, params=ParamStore(load_params_file(default_params_path("fc2"))), control_in_step=False)
    plant = QuadPlant()
    b.set_rc([1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000])
    dt = 1.0 / rate_hz
    sub = rate_hz // 100
    errs: list[float] = []
    for i in range(1200):  # 12 s of 10 ms daemon ticks
        t = i * 0.01
        if i == 50:
            b.ekf.set_origin(42.0, -71.0, 10.0)
            assert b._on_arm_disarm(1.0, 0.0, t) == 0
            b.set_rc([1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000])
        if i == 150:
            b.set_rc([1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000])
        if i % 2 == 0:
            _vision(b, t, plant.truth())
        b.step(t, plant.truth())  # telemetry, land detector, VTOL; no control here
        for k in range(sub):
            tk = t + k * dt
            b.control_step(tk, dt, plant.truth())
            plant.advance(tk + dt, b.outputs().quad_throttle)
        if i > 700:
            errs.append(math.dist(plant.truth().pos_ned_m, b.setpoint.pos_ned_m))
    b.close()
    assert b.setpoint.pos_ned_m[2] < -1.0
    assert max(errs) < 0.05


def test_same_inputs_give_identical_boards() -> None:
    def run() -> list[tuple[float, ...]]:
        b = Fc2Board(
            port=None, params=ParamStore(load_params_file(default_params_path("fc2"))), ekf_noise_std_m=0.001, seed=7
        )
        plant = QuadPlant()
        b.set_rc([1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000])
        rows: list[tuple[float, ...]] = []
        for i in range(400):
            t = i * 0.01
            if i == 40:  # EKF2 navigates ~0.25 s after the first vision sample (its 190 ms fusion horizon)
                b.ekf.set_origin(42.0, -71.0, 10.0)
                b._on_arm_disarm(1.0, 0.0, t)
                b.set_rc([1500, 1700, 1800, 1600, 1000, 1000, 1000, 1000])
            if i % 2 == 0:
                _vision(b, t, plant.truth())
            b.step(t, plant.truth())
            plant.advance(t + 0.01, b.outputs().quad_throttle)
            rows.append((*b.outputs().quad_throttle, *b.ekf.pos_ned_m))
        return rows

    a, b = run(), run()
    assert a == b
    assert len({r[0] for r in a}) > 10  # it actually flew
