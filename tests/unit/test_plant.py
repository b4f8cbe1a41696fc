"""The plant against the paper's equations (SPEC sections 1 and 5) and the sim's conventions.

Expected values are computed here from the paper's formulas and VehicleParams, not read back from the
plant's own helpers, so a wrong coefficient or sign in the plant fails a test.
"""

from __future__ import annotations

import itertools
import math

import pytest

from sim.interfaces import PlantInputs, PlantTruth
from sim.plant import Plant
from sim.plant_config import PlantConfig
from spero_onboard.core.params import GRAVITY_M_S2, PAPER

pytestmark = pytest.mark.unit

DT = 0.002
W = PAPER.mass_kg * GRAVITY_M_S2
HOVER = W / 4.0 / PAPER.quad_max_thrust_n  # quad throttle carrying the weight alone
RHO, CL, CD, A, R = 1.225, 0.87, 0.05, 0.056, 0.10  # the paper's table, re-typed on purpose


def run(plant: Plant, u: PlantInputs, seconds: float) -> PlantTruth:
    for _ in range(round(seconds / DT)):
        plant.step(u, DT)
    return plant.truth()


def quads(t: float) -> tuple[float, float, float, float]:
    return (t, t, t, t)


def airborne(**kw: float) -> Plant:
    plant = Plant()
    plant.reset_pose((0.0, 0.0, -20.0), **kw)  # type: ignore[arg-type]
    return plant


def yaw_of(t: PlantTruth) -> float:
    w, x, y, z = t.q_frd_to_ned_wxyz
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def vertical_accel(plant: Plant, u: PlantInputs, settle_s: float = 0.5, span_s: float = 1.0) -> float:
    v0 = run(plant, u, settle_s).vel_ned_m_s[2]
    v1 = run(plant, u, span_s).vel_ned_m_s[2]
    return (v1 - v0) / span_s  # down-positive


def esc_holding(omega: float) -> float:
    return 0.5 * RHO * CD * A * R**3 * omega**2 / PAPER.rotor_torque_limit_n_m


# --- altitude: quads and rotor lift ---------------------------------------------------------------


def test_quad_hover_throttle_is_weight_over_four_over_max_thrust() -> None:
    assert vertical_accel(airborne(), PlantInputs(quad_throttle=quads(HOVER))) == pytest.approx(0.0, abs=0.01)
    # 5 % less throttle sinks at 5 % of the weight's acceleration
    a = vertical_accel(airborne(), PlantInputs(quad_throttle=quads(0.95 * HOVER)))
    assert a == pytest.approx(0.05 * GRAVITY_M_S2, rel=0.05)


def test_rotor_lift_at_80_rad_s_through_the_altitude_response() -> None:
    lift = 0.5 * RHO * CL * A * R**2 * 80.0**2
    assert lift == pytest.approx(1.91, abs=0.005)
    hold = esc_holding(80.0)
    # with the rotor at 80 rad/s the quads need (W - L) / 4 each
    spin = airborne(rotor_speed_rad_s=80.0)
    u = PlantInputs(rotor_esc=hold, quad_throttle=quads((W - lift) / 4.0 / PAPER.quad_max_thrust_n))
    assert vertical_accel(spin, u) == pytest.approx(0.0, abs=0.01)
    assert spin.truth().extras["rotor_abs_speed_rad_s"] == pytest.approx(80.0, abs=0.2)
    # the same quad throttle without the rotor sinks by L / m
    still = airborne()
    a = vertical_accel(still, PlantInputs(quad_throttle=quads((W - lift) / 4.0 / PAPER.quad_max_thrust_n)))
    assert a == pytest.approx(lift / PAPER.mass_kg, rel=0.02)


# --- yaw: the paper's equation as two coupled bodies ----------------------------------------------


def test_rotor_drag_decelerates_a_coasting_rotor_as_the_paper_says() -> None:
    k = 0.5 * RHO * CD * A * R**3
    assert k * 80.0**2 / PAPER.i_rotor_z_kg_m2 == pytest.approx(6.86, abs=0.01)  # SPEC's 6.9 rad/s^2
    plant = airborne(rotor_speed_rad_s=80.0)
    u = PlantInputs(quad_throttle=quads(HOVER))  # ESC neutral: no motor torque after its lag
    w1 = run(plant, u, 0.5).extras["rotor_abs_speed_rad_s"]
    t = run(plant, u, 1.0)
    assert t.extras["rotor_drag_torque_n_m"] == pytest.approx(k * t.extras["rotor_abs_speed_rad_s"] ** 2, rel=1e-9)
    # I_r dw/dt = -k w^2  =>  w(t) = w1 / (1 + k w1 t / I_r)
    expected = w1 / (1.0 + k * w1 * 1.0 / PAPER.i_rotor_z_kg_m2)
    assert t.extras["rotor_abs_speed_rad_s"] == pytest.approx(expected, rel=1e-3)
    assert expected < w1 - 5.0  # the check has teeth


def test_spin_up_without_counter_torque_turns_the_body_by_the_inertia_ratio() -> None:
    plant = airborne()
    u = PlantInputs(rotor_esc=1.0, quad_throttle=quads(HOVER))  # balanced quads: no yaw moment
    ib, ir = PAPER.i_body_z_kg_m2, PAPER.i_rotor_z_kg_m2
    rotor_turned = 0.0
    prev_angle = plant.truth().rotor_angle_rad
    drag_impulse = 0.0
    prev_drag = 0.0
    for _ in range(150):  # 0.3 s
        plant.step(u, DT)
        t = plant.truth()
        rotor_turned += math.remainder(t.rotor_angle_rad - prev_angle, 2.0 * math.pi)
        prev_angle = t.rotor_angle_rad
        drag = t.extras["rotor_drag_torque_n_m"]
        drag_impulse += 0.5 * (drag + prev_drag) * DT
        prev_drag = drag
    psi = yaw_of(plant.truth())
    assert rotor_turned > 3.0
    # I_b psi + I_r (psi + phi) = 0 (drag's double integral is < 0.3 % here)
    assert psi == pytest.approx(-ir / (ib + ir) * rotor_turned, rel=0.01)
    assert psi < 0.0
    # angular momentum about z: I_b r + I_r (r + w) = -(drag impulse), exactly
    t = plant.truth()
    h = ib * t.rates_frd_rad_s[2] + ir * (t.rates_frd_rad_s[2] + t.rotor_speed_rad_s)
    assert h == pytest.approx(-drag_impulse, rel=0.01, abs=1e-6)
    assert t.rotor_speed_rad_s > 20.0


def test_braking_beats_drag_and_rotor_fails_to_stop_removes_it() -> None:
    def decel(fault: bool) -> float:
        plant = Plant()
        plant.reset_pose(rotor_speed_rad_s=80.0)  # on the table
        plant.set_fault("rotor-fails-to-stop", fault)
        u = PlantInputs(rotor_esc=-1.0)
        w0 = run(plant, u, 0.1).extras["rotor_abs_speed_rad_s"]
        w1 = run(plant, u, 0.1).extras["rotor_abs_speed_rad_s"]
        return (w0 - w1) / 0.1

    drag_only = 0.5 * RHO * CD * A * R**3 * 80.0**2 / PAPER.i_rotor_z_kg_m2
    braked = decel(False)
    assert braked > drag_only
    assert braked == pytest.approx((PAPER.rotor_torque_limit_n_m) / PAPER.i_rotor_z_kg_m2, rel=0.1)
    coasting = decel(True)
    assert coasting <= drag_only * 1.01
    assert coasting > 0.8 * drag_only


# --- counterbalances ------------------------------------------------------------------------------


@pytest.mark.parametrize(("tilt", "sign"), [(1.0, 1.0), (-1.0, -1.0)])
def test_counterbalance_torque_sign_per_configuration(tilt: float, sign: float) -> None:
    plant = airborne()
    plant.reset_pose((0.0, 0.0, -20.0))
    # first tilt (motors stopped), then full thrust
    run(plant, PlantInputs(cb_tilt_left=tilt, cb_tilt_right=tilt, quad_throttle=quads(HOVER)), 0.4)
    t0 = plant.truth()
    u = PlantInputs(
        cb_throttle_left=1.0, cb_throttle_right=1.0, cb_tilt_left=tilt, cb_tilt_right=tilt, quad_throttle=quads(HOVER)
    )
    t = run(plant, u, 0.2)
    torque = PAPER.cb_arm_m * 2.0 * PAPER.cb_max_thrust_n * sign
    assert t.extras["cb_yaw_torque_n_m"] == pytest.approx(torque, rel=0.01)
    # the rotor is free (ESC neutral), so the body alone takes the torque: I_body dr = tau dt, with the
    # thrust's first-order lag costing one time constant
    dr = t.rates_frd_rad_s[2] - t0.rates_frd_rad_s[2]
    tc = PAPER.motor_time_constant_s
    assert dr == pytest.approx(torque / PAPER.i_body_z_kg_m2 * (0.2 - tc * (1.0 - math.exp(-0.2 / tc))), rel=0.02)
    # tangential thrust: no forward force
    assert abs(t.vel_ned_m_s[0]) < 1e-6


def test_counterbalances_forward_push_the_body_forward_without_yaw() -> None:
    plant = airborne()
    u = PlantInputs(cb_throttle_left=1.0, cb_throttle_right=1.0, quad_throttle=quads(HOVER))
    t = run(plant, u, 1.0)
    assert t.cb_thrust_left_n == pytest.approx(PAPER.cb_max_thrust_n, rel=1e-6)
    tc = PAPER.motor_time_constant_s
    ideal = 2.0 * PAPER.cb_max_thrust_n / PAPER.mass_kg * (1.0 - tc)  # lag costs one time constant
    assert t.vel_ned_m_s[0] == pytest.approx(ideal, rel=0.05)  # body drag takes a few percent
    assert t.vel_ned_m_s[0] < ideal
    assert abs(t.rates_frd_rad_s[2]) < 1e-9
    k = 1500.0 / math.sqrt(PAPER.cb_max_thrust_n)
    assert t.cb_speed_left_rad_s == pytest.approx(k * math.sqrt(t.cb_thrust_left_n))
    assert t.cb_speed_left_rad_s == pytest.approx(1500.0, rel=1e-4)


def test_cb_esc_dead_zeroes_the_right_thrust_only() -> None:
    plant = airborne()
    plant.set_fault("cb-esc-dead", True)
    t = run(plant, PlantInputs(cb_throttle_left=1.0, cb_throttle_right=1.0), 0.5)
    assert t.cb_thrust_right_n == 0.0
    assert t.cb_thrust_left_n > 0.99 * PAPER.cb_max_thrust_n


def test_yaw_load_turns_the_body_at_load_over_inertia_and_only_while_on() -> None:
    """The yaw-load fault: a steady yaw moment at the plant's input (the paper's Fig. 4d), against the rotor's
    spin (-yaw), the sense the counterbalances push against; off again, the body keeps its rate."""
    load = PlantConfig().yaw_load_n_m
    assert load < 0.0
    plant = airborne()
    u = PlantInputs(quad_throttle=quads(HOVER))  # balanced quads, rotor free (ESC neutral), no counterbalance
    plant.set_fault("yaw-load", True)
    t = run(plant, u, 0.2)
    # the free rotor keeps its speed in the air (no drag at rest), so the body alone takes the moment
    assert t.rates_frd_rad_s[2] == pytest.approx(load / PAPER.i_body_z_kg_m2 * 0.2, rel=1e-3)
    plant.set_fault("yaw-load", False)
    r_off = plant.truth().rates_frd_rad_s[2]
    assert run(plant, u, 0.2).rates_frd_rad_s[2] == pytest.approx(r_off, rel=1e-6)
    assert plant.faults() == frozenset()


# --- quads ----------------------------------------------------------------------------------------


def test_quad_moment_signs() -> None:
    h = HOVER
    # motors 0 and 1 (CCW) harder: +yaw (the rotor's spin direction)
    t = run(airborne(), PlantInputs(quad_throttle=(h + 0.05, h + 0.05, h - 0.05, h - 0.05)), 0.2)
    assert t.rates_frd_rad_s[2] > 0.01
    assert abs(t.rates_frd_rad_s[0]) < 1e-9
    assert abs(t.rates_frd_rad_s[1]) < 1e-9
    # front motors (0 front-right, 2 front-left) harder: nose up (+pitch)
    t = run(airborne(), PlantInputs(quad_throttle=(h + 0.02, h - 0.02, h + 0.02, h - 0.02)), 0.1)
    assert t.rates_frd_rad_s[1] > 0.01
    # right motors (0 front-right, 3 rear-right) harder: left side down (-roll)
    t = run(airborne(), PlantInputs(quad_throttle=(h + 0.02, h - 0.02, h - 0.02, h + 0.02)), 0.1)
    assert t.rates_frd_rad_s[0] < -0.01


def test_motor_lag_is_first_order_with_the_configured_time_constant() -> None:
    plant = airborne()
    t = run(plant, PlantInputs(quad_throttle=quads(1.0)), PAPER.motor_time_constant_s)
    assert t.quad_thrust_n[0] == pytest.approx(PAPER.quad_max_thrust_n * (1.0 - math.exp(-1.0)), rel=0.01)


# --- servos, rail, flip and latch -----------------------------------------------------------------


def time_to_reach(plant: Plant, u: PlantInputs, get: str, target: float, *, tol: float, limit_s: float = 2.0) -> float:
    t = 0.0
    while t < limit_s:
        plant.step(u, DT)
        t += DT
        if abs(getattr(plant.truth(), get) - target) <= tol:
            return t
    raise AssertionError(f"{get} never reached {target}")


def test_tilt_servo_slews_180_deg_in_0_3_s() -> None:
    plant = Plant()
    run(plant, PlantInputs(cb_tilt_left=-1.0, cb_tilt_right=-1.0), 0.5)
    assert plant.truth().cb_tilt_left_deg == pytest.approx(-90.0)
    t = time_to_reach(plant, PlantInputs(cb_tilt_left=1.0, cb_tilt_right=1.0), "cb_tilt_left_deg", 90.0, tol=1e-6)
    assert t == pytest.approx(0.3, abs=2 * DT)


def test_cop_rail_slews_its_stroke_in_0_5_s() -> None:
    plant = Plant()
    t = time_to_reach(plant, PlantInputs(cop_rail=1.0), "cop_rail_m", 0.05, tol=1e-9)
    assert t == pytest.approx(0.5, abs=2 * DT)


def test_flip_takes_0_6_s_and_latches_then_releases_on_the_way_back() -> None:
    plant = Plant()
    t = time_to_reach(plant, PlantInputs(wing_flip_target_deg=190.0), "wing_flip_deg", 190.0, tol=1e-6)
    assert t == pytest.approx(0.6, abs=2 * DT)
    assert plant.truth().wing_latched
    # a little way back (still above the release angle) keeps the latch
    assert run(plant, PlantInputs(wing_flip_target_deg=186.0), 0.1).wing_latched
    back = PlantInputs(wing_flip_target_deg=0.0)
    plant.step(back, DT)
    latched_at: list[float] = []
    while plant.truth().wing_flip_deg > 150.0:
        tr = plant.truth()
        if tr.wing_latched:
            latched_at.append(tr.wing_flip_deg)
        plant.step(back, DT)
    assert not plant.truth().wing_latched
    assert min(latched_at) >= 185.0 - 0.7  # released as soon as it crossed ~185


def test_latch_fails_settles_at_175_deg_unlatched() -> None:
    plant = Plant()
    plant.set_fault("latch-fails", True)
    t = run(plant, PlantInputs(wing_flip_target_deg=190.0), 1.0)
    assert t.wing_flip_deg == pytest.approx(175.0)
    assert not t.wing_latched


def test_flip_not_done_ignores_the_command() -> None:
    plant = Plant()
    plant.set_fault("flip-not-done", True)
    t = run(plant, PlantInputs(wing_flip_target_deg=190.0), 1.0)
    assert t.wing_flip_deg == 0.0
    assert not t.wing_latched
    plant.set_fault("flip-not-done", False)
    assert run(plant, PlantInputs(wing_flip_target_deg=190.0), 1.0).wing_latched


def test_tilt_stuck_and_rail_stall_freeze_where_they_are() -> None:
    plant = Plant()
    run(plant, PlantInputs(cb_tilt_left=1.0, cb_tilt_right=-1.0, cop_rail=1.0), 0.1)
    before = plant.truth()
    assert 0.0 < before.cb_tilt_left_deg < 90.0
    assert 0.0 < before.cop_rail_m < 0.05
    plant.set_fault("cb-tilt-stuck", True)
    plant.set_fault("cop-rail-stall", True)
    after = run(plant, PlantInputs(cb_tilt_left=1.0, cb_tilt_right=-1.0, cop_rail=1.0), 1.0)
    assert after.cb_tilt_left_deg == before.cb_tilt_left_deg
    assert after.cb_tilt_right_deg == before.cb_tilt_right_deg
    assert after.cop_rail_m == before.cop_rail_m


def test_unknown_fault_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="rotor-fails"):
        Plant().set_fault("rotor-fails", True)


# --- ground contact -------------------------------------------------------------------------------


def test_resting_on_the_table_holds_without_drifting() -> None:
    plant = Plant()
    t0 = plant.truth()
    assert t0.landed
    cfg = PlantConfig()
    t = run(plant, PlantInputs(), 5.0)
    assert t.landed
    assert t.pos_ned_m[2] == pytest.approx(-cfg.table_height_m - cfg.cg_height_m, abs=0.002)
    assert max(abs(a - b) for a, b in zip(t.pos_ned_m, t0.pos_ned_m, strict=True)) < 1e-4
    assert abs(yaw_of(t)) < 1e-9
    assert t.extras["contact_normal_n"] == pytest.approx(W, rel=1e-3)


def test_takeoff_leaves_the_table_and_off_the_table_it_falls_to_the_floor() -> None:
    plant = Plant()
    t = run(plant, PlantInputs(quad_throttle=quads(1.2 * HOVER)), 1.0)
    assert not t.landed
    assert t.pos_ned_m[2] < -1.0
    # beyond the table's footprint the support is the floor
    off = Plant()
    off.reset_pose((1.5, 0.0, -1.0))
    t = run(off, PlantInputs(), 2.0)
    assert t.landed
    assert t.pos_ned_m[2] == pytest.approx(-PlantConfig().cg_height_m, abs=0.002)


def test_friction_stops_a_sliding_vehicle() -> None:
    plant = Plant()
    z = plant.truth().pos_ned_m[2]
    plant.reset_pose((0.0, 0.0, z), vel_ned_m_s=(1.0, 0.0, 0.0))
    t = run(plant, PlantInputs(), 1.0)
    assert abs(t.vel_ned_m_s[0]) < 1e-3
    # Coulomb: stopping distance ~ v^2 / (2 mu g)
    assert t.pos_ned_m[0] == pytest.approx(1.0 / (2.0 * 0.8 * GRAVITY_M_S2), rel=0.15)


# --- forward flight -------------------------------------------------------------------------------


def ff_plant(speed: float, cfg: PlantConfig | None = None) -> Plant:
    plant = Plant(cfg=cfg)
    plant.reset_pose((0.0, 0.0, -30.0), vel_ned_m_s=(speed, 0.0, 0.0), wing_flip_deg=190.0, wing_latched=True)
    return plant


def test_forward_flight_lift_at_trim_speed_carries_the_weight_at_cl_max() -> None:
    v_trim = math.sqrt(2.0 * W / (RHO * PAPER.wing_area_ff_m2 * PAPER.cl_max))
    assert 19.0 < v_trim < 21.0
    plant = ff_plant(v_trim, PlantConfig(wing_incidence_rad=0.4))  # beyond stall: CL clipped at CL_max
    plant.step(PlantInputs(wing_flip_target_deg=190.0), DT)
    t = plant.truth()
    assert t.extras["ff_active"] == 1.0
    assert t.extras["wing_lift_n"] == pytest.approx(W, rel=0.01)
    # and it holds the vehicle up: vertical acceleration ~ 0 (drag slows it a little)
    assert t.vel_ned_m_s[2] / DT == pytest.approx(0.0, abs=0.3)


def test_default_incidence_flies_level_at_0_9_cl_max_and_lift_scales_with_v_squared() -> None:
    lifts = []
    for v in (10.0, 20.0):
        plant = ff_plant(v)
        plant.step(PlantInputs(wing_flip_target_deg=190.0), DT)
        lifts.append(plant.truth().extras["wing_lift_n"])
    q20 = 0.5 * RHO * 400.0 * PAPER.wing_area_ff_m2
    assert lifts[1] == pytest.approx(0.9 * PAPER.cl_max * q20, rel=0.01)
    assert lifts[1] / lifts[0] == pytest.approx(4.0, rel=0.01)
    # below trim the quads carry the rest: hybrid hover at 10 m/s needs W - L from the quads
    plant = ff_plant(10.0)
    u = PlantInputs(wing_flip_target_deg=190.0, quad_throttle=quads((W - lifts[0]) / 4.0 / PAPER.quad_max_thrust_n))
    a = vertical_accel(plant, u, settle_s=0.2, span_s=0.2)
    assert a == pytest.approx(0.0, abs=0.4)  # drag slows it a little, so lift falls a little
    # without the quads' share it drops at (W - L) / m
    plant = ff_plant(10.0)
    a = vertical_accel(plant, PlantInputs(wing_flip_target_deg=190.0), settle_s=0.02, span_s=0.1)
    assert a == pytest.approx((W - lifts[0]) / PAPER.mass_kg, rel=0.1)


def test_no_wing_lift_while_the_rotor_spins_or_the_wing_is_unlatched() -> None:
    plant = Plant()
    plant.reset_pose((0.0, 0.0, -30.0), vel_ned_m_s=(15.0, 0.0, 0.0), wing_flip_deg=190.0, rotor_speed_rad_s=40.0)
    plant.step(PlantInputs(wing_flip_target_deg=190.0), DT)
    assert plant.truth().extras["wing_lift_n"] == 0.0
    plant = Plant()
    plant.set_fault("latch-fails", True)
    plant.reset_pose((0.0, 0.0, -30.0), vel_ned_m_s=(15.0, 0.0, 0.0), wing_flip_deg=175.0)
    plant.step(PlantInputs(wing_flip_target_deg=190.0), DT)
    assert plant.truth().extras["wing_lift_n"] == 0.0


def test_headwind_raises_airspeed_and_gust_fault_adds_wind() -> None:
    plant = ff_plant(15.0)
    plant.set_wind((-5.0, 0.0, 0.0))
    plant.step(PlantInputs(wing_flip_target_deg=190.0), DT)
    assert plant.truth().airspeed_m_s == pytest.approx(20.0, abs=0.05)
    still = Plant()
    still.set_fault("gust", True)
    run(still, PlantInputs(), 2.0)  # half the gust period: peak of the 1-cos shape
    cfg = PlantConfig()
    wn = still.truth().extras["wind_n_m_s"]
    peak = cfg.gust_mean_ned_m_s[0] + cfg.gust_amplitude_ned_m_s[0]
    assert wn == pytest.approx(peak, abs=4 * cfg.gust_turbulence_m_s)
    still.set_fault("gust", False)
    still.step(PlantInputs(), DT)
    assert still.truth().extras["wind_n_m_s"] == 0.0


# --- determinism ----------------------------------------------------------------------------------


def record(seed: int) -> list[PlantTruth]:
    plant = Plant(seed=seed)
    plant.set_fault("gust", True)  # the random part of the plant
    u = PlantInputs(rotor_esc=0.5, quad_throttle=quads(1.1 * HOVER), cb_throttle_left=0.0, cb_tilt_left=1.0)
    out = []
    for _ in range(300):
        plant.step(u, DT)
        out.append(plant.truth())
    return out


def test_same_seed_gives_identical_truth_and_another_seed_differs() -> None:
    a, b, c = record(7), record(7), record(8)
    assert a == b
    assert a != c


def test_cop_aft_of_cg_restores_pitch_in_forward_flight_and_forward_cop_does_not() -> None:
    def pitch_accel(rail_m: float, pitch_rad: float) -> float:
        plant = Plant()
        plant.reset_pose(
            (0.0, 0.0, -30.0),
            vel_ned_m_s=(20.0, 0.0, 0.0),  # flying level, nose up by pitch_rad
            q_frd_to_ned_wxyz=(math.cos(pitch_rad / 2), 0.0, math.sin(pitch_rad / 2), 0.0),
            wing_flip_deg=190.0,
            wing_latched=True,
            cop_rail_m=rail_m,
        )
        plant.step(PlantInputs(wing_flip_target_deg=190.0, cop_rail=2.0 * rail_m / 0.05 - 1.0), DT)
        return plant.truth().rates_frd_rad_s[1] / DT

    # nose up 0.02 rad (alpha 0.22, below stall) at full aft CoP: nose-down -d * lift_slope * q S * dalpha
    d = PlantConfig().cop_cg_per_rail * 0.05
    q_s = 0.5 * RHO * 400.0 * PAPER.wing_area_ff_m2
    expected = -d * PAPER.lift_slope_per_rad * q_s * 0.02 / PAPER.i_yy_kg_m2
    assert pitch_accel(0.05, 0.02) == pytest.approx(expected, rel=0.05)
    assert pitch_accel(0.05, 0.0) == pytest.approx(0.0, abs=0.02)  # trimmed at the design angle
    assert pitch_accel(0.0, 0.02) == pytest.approx(0.0, abs=0.02)  # CoP over the CG: neutral


def test_non_finite_inputs_hold_the_last_good_value_and_are_counted() -> None:
    plant = airborne()
    good = PlantInputs(rotor_esc=0.5, quad_throttle=quads(HOVER))
    run(plant, good, 0.1)
    bad = PlantInputs(rotor_esc=math.nan, quad_throttle=(HOVER, math.inf, HOVER, HOVER))
    t = run(plant, bad, 0.1)
    assert plant.bad_inputs == 50
    assert "rotor_esc" in plant.last_bad_input
    assert "quad_throttle" in plant.last_bad_input
    assert all(math.isfinite(v) for v in (*t.pos_ned_m, *t.q_frd_to_ned_wxyz, t.rotor_speed_rad_s))
    twin = airborne()
    assert run(twin, good, 0.2) == t  # exactly as if the good input had been held


def test_bad_config_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="table_radius_m"):
        Plant(cfg=PlantConfig(table_radius_m=0.0))
    with pytest.raises(ValueError, match="dt_s"):
        Plant().step(PlantInputs(), 0.0)


def test_advance_takes_air_steps_clear_of_surfaces_and_contact_steps_near_them() -> None:
    cfg = PlantConfig()
    u = PlantInputs(quad_throttle=quads(HOVER))
    assert airborne().advance(u, 0.01) == math.ceil(0.01 / cfg.step_air_s - 1e-9)  # 20 m up: 5 ms steps
    resting = Plant()  # on the table
    assert resting.clearance_m() <= 0.0
    assert resting.advance(u, 0.01) == round(0.01 / cfg.step_contact_s)
    near = Plant()
    near.reset_pose((0.0, 0.0, -PlantConfig().table_height_m - cfg.cg_height_m - 0.1))  # gear 0.1 m above the table
    assert 0.09 < near.clearance_m() < 0.11
    assert near.advance(u, 0.01) == 5
    # falling fast from higher up: the margin grows with the descent over the interval
    falling = Plant()
    falling.reset_pose((0.0, 0.0, -PlantConfig().table_height_m - cfg.cg_height_m - 0.3), vel_ned_m_s=(0.0, 0.0, 10.0))
    assert falling.advance(u, 0.01) == 5
    over_floor = Plant()
    over_floor.reset_pose((3.0, 0.0, -cfg.cg_height_m - 1.0))  # beside the table, 1 m above the floor
    assert over_floor.clearance_m() == pytest.approx(1.0)


def _room_flight(step_s: float, seconds: float) -> Plant:
    """The room's disturbances (seed 1), 200 m up, the rotor at 80 rad/s and the quads near hover, open loop;
    stepped ``step_s`` within 10 ms intervals as the runner does."""
    from sim.profiles import profile_named

    plant = Plant(PAPER, profile_named("room").realise(1).plant, seed=1)
    plant.reset_pose((0.0, 0.0, -200.0), rotor_speed_rad_s=80.0)
    u = PlantInputs(rotor_esc=0.05, quad_throttle=(HOVER * 0.9, HOVER * 0.95, HOVER * 0.9, HOVER * 0.95))
    n = round(0.01 / step_s)
    for _ in range(round(seconds / 0.01)):
        for _ in range(n):
            plant.step(u, step_s)
    return plant


def test_the_slow_disturbances_update_every_10_ms_of_plant_time_whatever_the_step() -> None:
    """Seen from outside (no spy: sim/plant.py may be compiled, sim/native.py): the room's turbulence state draws
    new values only in the slow update, so it changes once per 10 ms of plant time, at the first step of each."""
    from sim.profiles import profile_named

    for step_s in (0.002, 0.005, 0.01 / 3.0):
        plant = Plant(PAPER, profile_named("room").realise(1).plant, seed=1)
        plant.reset_pose((0.0, 0.0, -200.0), rotor_speed_rad_s=80.0)
        u = PlantInputs(quad_throttle=quads(HOVER))
        changed_at: list[float] = []  # plant time at the start of each step (or advance) that updated
        for _ in range(100):
            if step_s == 0.005:  # 200 m up: the air step, two steps per advance
                before, t0 = list(plant._room_turb), plant.t_s
                plant.advance(u, 0.01)
                if list(plant._room_turb) != before:
                    changed_at.append(t0)
            else:
                for _ in range(round(0.01 / step_s)):
                    before, t0 = list(plant._room_turb), plant.t_s
                    plant.step(u, step_s)
                    if list(plant._room_turb) != before:
                        changed_at.append(t0)
        assert len(changed_at) == 100, step_s  # the first update at the first step, then one per 10 ms
        assert [b - a for a, b in itertools.pairwise(changed_at)] == pytest.approx([0.01] * 99), step_s


def test_air_steps_err_in_proportion_to_the_step_against_a_fine_integration() -> None:
    """The air step (5 ms) and the contact step (2 ms) against 0.5 ms steps over 1 s of a disturbed open-loop
    flight. The actuators' lags advance once per step ahead of the RK4 stages (the plant's splitting), so the
    error is first order in the step: the 5 ms step errs about 2.5 times as much as the 2 ms one did, a few
    centimetres in 1 s open loop, which the closed loop corrects (about 1.5 ms more of actuator lag)."""
    ref = _room_flight(0.0005, 1.0).truth()
    moved = math.dist(ref.pos_ned_m, (0.0, 0.0, -200.0))
    assert moved > 1.0  # a flight that went somewhere (the throttles do not balance)
    err = {h: math.dist(_room_flight(h, 1.0).truth().pos_ned_m, ref.pos_ned_m) for h in (0.002, 0.005)}
    assert err[0.005] < 0.02 * moved
    assert err[0.002] < err[0.005] < 3.5 * err[0.002]
