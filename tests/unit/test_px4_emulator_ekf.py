"""The emulated boards' estimator (sim/px4/ekf.py) and IMU (sim/px4/imu.py), pure: EKF2's external-vision
rules (SPEC section 3) on its delayed fusion horizon, the IMU's physics, and what an estimate does that truth
never did (lag, drift, bias)."""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Callable

import pytest

from sim.interfaces import PlantTruth
from sim.plant_config import IDEAL_IMU, PIXHAWK_6X_IMU, ImuConfig
from sim.px4.ekf import MAV_ESTIMATOR_TYPE_MOCAP, EkfParams, EkfStandIn, euler_to_quat, quat_to_euler
from sim.px4.imu import Imu, true_increments
from sim.px4.params import ParamFileError, ParamStore, decode_bytewise, encode_bytewise, parse_params_text
from sim.px4.quad_plant import static_truth
from spero_onboard.core.params import GRAVITY_M_S2

pytestmark = pytest.mark.unit

Q = (1.0, 0.0, 0.0, 0.0)
DT = 0.01
Vec3 = tuple[float, float, float]


def feed(e: EkfStandIn, t: float, pos: Vec3, **kw: object) -> bool:
    args: dict[str, object] = {"q_wxyz": Q, "frame_id": 1, "reset_counter": 0, **kw}
    return e.on_vision(t, t, pos_ned_m=pos, **args)  # type: ignore[arg-type]


def truth_at(t: float, pos: Vec3, vel: Vec3 = (0.0, 0.0, 0.0), q: tuple[float, ...] = Q) -> PlantTruth:
    return dataclasses.replace(static_truth(t, pos, vel_ned_m_s=vel), q_frd_to_ned_wxyz=q)  # type: ignore[arg-type]


class Drive:
    """An estimator fed by an IMU on a scripted truth at 100 Hz and by that truth's pose at 50 Hz."""

    def __init__(
        self,
        truth_fn: Callable[[float], PlantTruth],
        *,
        imu: ImuConfig = IDEAL_IMU,
        params: EkfParams | None = None,
        vision_when: Callable[[float], bool] = lambda t: True,
        seed: int = 0,
    ) -> None:
        self.truth_fn = truth_fn
        self.imu = Imu(imu, seed=seed)
        self.ekf = EkfStandIn(params)
        self.vision_when = vision_when
        self.t = 0.0
        self.k = 0
        self.prev: PlantTruth | None = None
        self.reset_counter = 0
        self.log: list[tuple[float, PlantTruth, Vec3, Vec3]] = []  # (t, truth, est pos, est vel)

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            t = self.k * DT
            tr = self.truth_fn(t)
            if self.k % 2 == 0 and self.vision_when(t):
                self.ekf.on_vision(
                    t,
                    t,
                    pos_ned_m=tr.pos_ned_m,
                    q_wxyz=tr.q_frd_to_ned_wxyz,
                    frame_id=1,
                    reset_counter=self.reset_counter,
                )
            sample = None if self.prev is None else self.imu.sample(self.prev, tr, t, DT)
            self.prev = tr
            self.ekf.step(t, sample)
            self.log.append((t, tr, self.ekf.pos_ned_m, self.ekf.vel_ned_m_s))
            self.k += 1
            self.t = t


def accelerating(t: float) -> PlantTruth:
    """North at 0.5 m/s^2 from rest, from t = 1 s on."""
    a = 0.5
    tt = max(0.0, t - 1.0)
    return truth_at(t, (0.5 * a * tt * tt, 0.0, -1.0), (a * tt, 0.0, 0.0))


# --- the IMU -------------------------------------------------------------------------------------------------
def test_imu_at_rest_reads_one_g_up_and_nothing_else() -> None:
    a, b = truth_at(0.0, (0, 0, -1)), truth_at(0.01, (0, 0, -1))
    dang, dvel = true_increments(a, b, 0.01)
    assert dang == pytest.approx((0.0, 0.0, 0.0))
    assert dvel == pytest.approx((0.0, 0.0, -GRAVITY_M_S2 * 0.01))  # specific force: up, in FRD
    # pitched nose-up 90 deg, body x points up: the accelerometer reads 1 g on +x
    q = euler_to_quat(0.0, math.pi / 2, 0.0)
    _, dvel = true_increments(truth_at(0.0, (0, 0, -1), q=q), truth_at(0.01, (0, 0, -1), q=q), 0.01)
    assert dvel == pytest.approx((GRAVITY_M_S2 * 0.01, 0.0, 0.0), abs=1e-9)


def test_imu_increments_are_the_bodys_rotation_and_acceleration() -> None:
    # yawing at 1 rad/s and accelerating north at 2 m/s^2 (yaw 0 at the start: body x = north)
    q0, q1 = euler_to_quat(0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, 0.01)
    a, b = truth_at(0.0, (0, 0, 0), (0, 0, 0), q0), truth_at(0.01, (0, 0, 0), (0.02, 0, 0), q1)
    dang, dvel = true_increments(a, b, 0.01)
    assert dang == pytest.approx((0.0, 0.0, 0.01), rel=1e-6)
    assert dvel[0] == pytest.approx(0.02 * math.cos(0.005), rel=1e-4)  # rotated at the interval's middle
    assert dvel[1] == pytest.approx(-0.02 * math.sin(0.005), rel=1e-3)
    assert dvel[2] == pytest.approx(-GRAVITY_M_S2 * 0.01)


def test_imu_noise_and_bias_follow_the_configured_densities() -> None:
    imu = Imu(PIXHAWK_6X_IMU, seed=5)
    a, b = truth_at(0.0, (0, 0, 0)), truth_at(0.01, (0, 0, 0))
    gyro = [imu.sample(a, b, 0.01 * i, 0.01).delta_angle_frd_rad[0] / 0.01 for i in range(4000)]
    # white rate noise: density / sqrt(dt); the mean is the turn-on bias (plus a tiny walk)
    expect = PIXHAWK_6X_IMU.gyro_noise_density_rad_s_rt_hz / math.sqrt(0.01)
    assert statistics.pstdev(gyro) == pytest.approx(expect, rel=0.05)
    assert statistics.fmean(gyro) == pytest.approx(imu.gyro_bias_rad_s[0], abs=3 * expect / math.sqrt(4000) + 1e-5)
    assert abs(imu.gyro_bias_rad_s[0]) > 0.0  # a residual bias is there
    ideal = Imu(IDEAL_IMU, seed=5)
    assert ideal.sample(a, b, 0.01, 0.01).delta_angle_frd_rad == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="gyro_noise_density"):
        Imu(dataclasses.replace(IDEAL_IMU, gyro_noise_density_rad_s_rt_hz=-1.0))


# --- EKF2's vision rules -------------------------------------------------------------------------------------
def test_unnormalised_quaternion_dropped() -> None:
    e = EkfStandIn()
    assert not feed(e, 0.0, (0, 0, 0), q_wxyz=(1.0, 0.0, 0.0, 1e-2))
    assert feed(e, 0.02, (0, 0, 0), q_wxyz=(1.0 + 5e-6, 0.0, 0.0, 0.0))
    assert e.drops["bad_quaternion"] == 1


def test_samples_closer_than_10ms_dropped() -> None:
    e = EkfStandIn()
    assert feed(e, 0.000, (0, 0, 0))
    assert not feed(e, 0.009, (0, 0, 0))
    assert feed(e, 0.010, (0, 0, 0))
    assert e.drops["too_fast"] == 1


def test_mocap_estimator_type_ignored() -> None:
    e = EkfStandIn()
    assert not feed(e, 0.0, (0, 0, 0), estimator_type=MAV_ESTIMATOR_TYPE_MOCAP)
    assert not e.navigating


def test_fusion_starts_on_the_delayed_horizon_with_the_second_sample() -> None:
    d = Drive(lambda t: truth_at(t, (1.0, 2.0, -1.0)))
    d.run(0.22)  # the core runs 190 ms behind; the first sample only seeds "previous" (EV_MAX_INTERVAL)
    assert not d.ekf.navigating
    assert d.ekf.fused_count == 0
    d.run(0.02)
    assert d.ekf.navigating
    assert d.ekf.fusing
    assert d.ekf.pos_ned_m == pytest.approx((1.0, 2.0, -1.0))  # reset to the vision when fusion starts
    st = d.ekf.status()
    assert st.xy_valid and st.z_valid and st.attitude_valid and st.heading_valid and st.fusing_vision  # noqa: PT018
    assert not st.dead_reckoning


def test_ev_delay_places_a_sample_earlier_on_the_fusion_horizon() -> None:
    def fusion_lag(params: EkfParams) -> float:
        """How long after its arrival the sample that arrives at 1.00 s is fused."""
        d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)), params=params)
        d.run(1.0)
        while d.ekf.last_sample_time_s < 1.0 - params.ev_delay_s - 0.005 - 1e-9:
            d.run(DT)
        return d.t - 1.0

    # the core runs 190 ms behind (EKF2_DELAY_MAX 200 ms, 20 samples of 10 ms); a sample stamped t sits at
    # t - EKF2_EV_DELAY - 5 ms on its time line, so it is fused that much sooner after it arrives
    assert fusion_lag(EkfParams()) == pytest.approx(0.19)
    assert fusion_lag(EkfParams(ev_delay_s=0.05)) == pytest.approx(0.14)
    assert fusion_lag(EkfParams(delay_max_s=0.1)) == pytest.approx(0.09)


def test_a_sample_arriving_between_two_steps_is_fused_at_its_own_time() -> None:
    e = EkfStandIn()
    imu = Imu(IDEAL_IMU)
    prev = truth_at(0.0, (0, 0, -1))
    e.step(0.0, None)
    for k in range(1, 40):
        t = k * DT
        if k % 2 == 0:
            feed(e, t - 0.005, (0.0, 0.0, -1.0))  # arrives half a tick before the step
        tr = truth_at(t, (0, 0, -1))
        e.step(t, imu.sample(prev, tr, t, DT))
        prev = tr
    assert e.navigating
    assert e.drops["too_old"] == 0


def test_one_hertz_vision_never_starts_fusion() -> None:
    d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)), vision_when=lambda t: round(t * 100) % 100 == 0)
    d.run(10.0)
    assert not d.ekf.navigating  # EKF2 starts only on samples < 200 ms apart: a 1 Hz relay never navigates
    assert d.ekf.fused_count == 0


def test_fusion_stops_400ms_after_the_last_sample_then_dead_reckons_until_noaid_timeout() -> None:
    d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)), vision_when=lambda t: t < 1.0 - 1e-9)
    d.run(1.0)  # last sample at 0.98 s, on the core's time line 0.975 s; the core lags 0.19 s
    assert d.ekf.fusing
    d.run(1.57 - 1.0)  # core time 1.37: 395 ms after it
    assert d.ekf.fusing
    d.run(0.02)
    assert not d.ekf.fusing  # "vision data stopped"
    st = d.ekf.status()
    assert st.xy_valid and st.dead_reckoning  # noqa: PT018  # EKF2 keeps dead-reckoning (EKF2_NOAID_TOUT)
    assert d.ekf.navigating
    d.run(6.15 - d.t - DT)  # now 6.14 s, core time 5.95 s: 4.97 s after the last fusion (core time 0.98 s)
    assert d.ekf.navigating
    d.run(0.05)  # core time 5.99 s: more than EKF2_NOAID_TOUT
    assert not d.ekf.navigating


def test_restart_after_a_gap_resets_to_the_vision() -> None:
    d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)), vision_when=lambda t: not 1.0 <= t < 2.0)
    d.run(1.6)  # core time 1.41 s: more than 400 ms after the last sample
    assert not d.ekf.fusing
    d.truth_fn = lambda t: truth_at(t, (0.7, 0.0, -1.0))  # moved while nobody looked (no IMU evidence)
    d.run(0.9)
    assert d.ekf.fusing
    assert d.ekf.pos_ned_m[0] == pytest.approx(0.7, abs=1e-3)


def test_a_jump_without_reset_counter_is_gated_and_with_one_resets() -> None:
    d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)))
    d.run(10.0)  # converged: position sigma ~2 cm
    d.truth_fn = lambda t: truth_at(t, (1.0, 0.0, -1.0))  # the pose jumps 1 m: 10 sigma of EKF2_EVP_NOISE
    d.run(1.0)
    assert d.ekf.pos_ned_m[0] == pytest.approx(0.0, abs=0.01)
    assert d.ekf.drops["rejected"] > 40
    d.reset_counter = 1  # the relay says the pose may jump
    d.run(0.5)
    assert d.ekf.pos_ned_m[0] == pytest.approx(1.0, abs=1e-3)
    assert d.ekf.counters.resets == 1


def test_small_offsets_are_filtered_not_jumped() -> None:
    d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)))
    d.run(2.0)
    d.truth_fn = lambda t: truth_at(t, (0.1, 0.0, -1.0))
    d.run(0.3)  # 0.1 s of the new pose fused: the estimate moves, smoothly
    x = d.ekf.pos_ned_m[0]
    assert 0.0 < x < 0.09


def test_local_frd_fuses_but_heading_not_ok() -> None:
    e = EkfStandIn()
    imu = Imu(IDEAL_IMU)
    prev = truth_at(0.0, (0, 0, 0))
    for k in range(60):
        t = k * DT
        if k % 2 == 0:
            feed(e, t, (0, 0, 0), frame_id=20 if t < 0.4 else 1)
        tr = truth_at(t, (0, 0, 0))
        e.step(t, imu.sample(prev, tr, t, DT) if k else None)
        prev = tr
        if k == 40:
            assert e.navigating
            assert not e.heading_ok
    assert e.heading_ok


def test_origin_before_fusion_shifts_z_after_does_not_and_reset_loses_it() -> None:
    before = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)))
    before.ekf.set_origin(42.0, -71.0, 25.0)
    before.run(0.5)
    assert before.ekf.pos_ned_m[2] == pytest.approx(24.0)
    after = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0)))
    after.run(0.5)
    after.ekf.set_origin(42.0, -71.0, 25.0)
    assert after.ekf.pos_ned_m[2] == pytest.approx(-1.0)
    assert after.ekf.origin_set
    after.ekf.reset()
    assert not after.ekf.origin_set
    assert after.ekf.origin_lla is None


# --- what the estimate does that truth never did -------------------------------------------------------------
def test_output_predictor_tracks_now_not_the_delayed_horizon() -> None:
    d = Drive(accelerating)
    d.run(4.0)
    _t, tr, pos, vel = d.log[-1]
    # at 1.5 m/s, the core's 190 ms lag would be 0.28 m: the output is on the truth of now
    assert vel[0] == pytest.approx(tr.vel_ned_m_s[0], abs=0.01)
    assert pos[0] == pytest.approx(tr.pos_ned_m[0], abs=0.01)


def cruising(t: float) -> PlantTruth:
    return truth_at(t, (1.0 * t, 0.0, -1.0), (1.0, 0.0, 0.0))


def test_dead_reckoning_follows_a_perfect_imu_and_drifts_when_the_imu_errs() -> None:
    def final_error(bias_step_m_s2: float) -> tuple[float, bool]:
        d = Drive(cruising, vision_when=lambda t: t < 10.0, seed=2)
        d.run(10.0)
        d.imu.accel_bias_m_s2[0] += bias_step_m_s2  # the accelerometer's offset moves (a temperature step)
        d.run(4.0)  # 4 s on the IMU alone
        _t, tr, pos, _vel = d.log[-1]
        return math.dist(pos, tr.pos_ned_m), d.ekf.navigating

    perfect, valid = final_error(0.0)
    assert valid  # still within EKF2_NOAID_TOUT
    assert perfect < 0.05  # the velocity the filter had when vision stopped (it learnt 1 m/s from positions)
    drifted, _ = final_error(0.1)  # 10 mg: 1/2 a t^2 = 0.8 m in 4 s, less what gravity fusion takes back
    assert drifted > 0.3


def test_tilt_aligns_from_gravity_and_a_gyro_bias_is_learned() -> None:
    q = euler_to_quat(0.05, -0.03, 0.4)
    imu = dataclasses.replace(IDEAL_IMU)
    d = Drive(lambda t: truth_at(t, (0.0, 0.0, -1.0), q=q), imu=imu)
    d.imu.gyro_bias_rad_s[:] = [0.01, -0.02, 0.015]
    d.run(30.0)
    r, p, y = d.ekf.euler_rad()
    assert (r, p, y) == pytest.approx((0.05, -0.03, 0.4), abs=3e-3)
    assert d.ekf.gyro_bias_rad_s == pytest.approx((0.01, -0.02, 0.015), abs=2e-3)
    assert d.ekf.rates_frd_rad_s == pytest.approx((0.0, 0.0, 0.0), abs=2e-3)


def test_estimator_params_from_the_board_file() -> None:
    p = EkfParams.from_params(ParamStore([], {"EKF2_EV_DELAY": 30.0, "EKF2_NOAID_TOUT": 2e6, "EKF2_EV_CTRL": 3}))
    assert (p.ev_delay_s, p.noaid_timeout_s, p.ev_ctrl) == (0.03, 2.0, 3)
    assert p.evp_noise_m == 0.1  # PX4's default when the file leaves it out
    assert quat_to_euler(euler_to_quat(0.1, 0.2, 0.3)) == pytest.approx((0.1, 0.2, 0.3))


# --- parameter files -----------------------------------------------------------------------------------------
def test_params_text_parse_errors_name_the_line() -> None:
    good = parse_params_text("# c\n1\t1\tEKF2_HGT_REF\t3\t6\n1\t1\tEKF2_EV_DELAY\t10.5\t9\n", "x.params")
    assert [(p.name, p.value, p.type_id) for p in good] == [("EKF2_HGT_REF", 3.0, 6), ("EKF2_EV_DELAY", 10.5, 9)]
    with pytest.raises(ParamFileError, match=r"x.params:2"):
        parse_params_text("1\t1\tA\t1\t6\n1\t1\tB\tfoo\t6\n", "x.params")
    with pytest.raises(ParamFileError, match="duplicate"):
        parse_params_text("1\t1\tA\t1\t6\n1\t1\tA\t2\t6\n", "x.params")


def test_param_store_set_rounds_ints_and_refuses_unknown() -> None:
    s = ParamStore(parse_params_text("1\t1\tRC_MAP_KILL_SW\t5\t6\n"))
    e = s.set("RC_MAP_KILL_SW", 6.4)
    assert e is not None
    assert e.value == 6.0
    assert s.set("NOPE", 1.0) is None
    assert decode_bytewise(encode_bytewise(e), 6) == 6.0
