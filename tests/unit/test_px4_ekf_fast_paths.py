"""The estimator's per-step shortcuts (sim/px4/ekf.py): ``_fuse_vision`` finds the newest due vision sample from
the oldest end of its buffer, which is the backward search it replaced only while the buffer is in time order;
``euler_rad`` converts each output attitude once. Both checked here against the straightforward versions on random
vision streams (any arrival times, sample times going back, bursts, gaps, too-fast samples, delays)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.interfaces import PlantTruth
from sim.plant_config import PIXHAWK_6X_IMU
from sim.px4.ekf import EkfParams, EkfStandIn, quat_to_euler
from sim.px4.imu import Imu
from sim.px4.quad_plant import static_truth

pytestmark = pytest.mark.unit

DT = 0.01


def backward_due(ekf: EkfStandIn, t_d: float) -> int:
    """The search as first written: from the newest end, the first sample not after ``t_d``."""
    buf = ekf._ev_buf
    for i in range(len(buf) - 1, -1, -1):
        if buf[i].t_s <= t_d + 1e-9:
            return i
    return -1


def forward_due(ekf: EkfStandIn, t_d: float) -> int:
    buf = ekf._ev_buf
    i = 0
    while i < len(buf) and buf[i].t_s <= t_d + 1e-9:
        i += 1
    return i - 1


def truth(t: float) -> PlantTruth:
    return static_truth(t, (0.1 * math.sin(t), 0.05 * t, -1.0 - 0.02 * math.cos(3 * t)))


# per step: how many vision samples arrive (0-3) and, for each, its sample time's offset back from now (s)
steps = st.lists(st.lists(st.floats(-0.05, 0.4), max_size=3), min_size=20, max_size=120)


@settings(max_examples=80, deadline=None)
@given(plan=steps, ev_delay_ms=st.sampled_from([0.0, 20.0, 100.0, 175.0]))
def test_the_vision_buffer_stays_in_time_order_so_the_forward_search_is_the_backward_one(
    plan: list[list[float]], ev_delay_ms: float
) -> None:
    params = EkfParams(ev_delay_s=ev_delay_ms / 1000.0)
    ekf = EkfStandIn(params)
    imu = Imu(PIXHAWK_6X_IMU, seed=3)
    prev = None
    for k, arrivals in enumerate(plan):
        t = k * DT
        tr = truth(t)
        for back in arrivals:
            ekf.on_vision(t, t - back, pos_ned_m=tr.pos_ned_m, q_wxyz=tr.q_frd_to_ned_wxyz, frame_id=1, reset_counter=0)
            times = [s.t_s for s in ekf._ev_buf]
            assert times == sorted(times)
            assert len(set(times)) == len(times)
        horizon = ekf._imu_buf[0].t_s if ekf._imu_buf else t  # the core's next delayed time
        for t_d in (horizon - 0.02, horizon, horizon + 0.013):
            assert forward_due(ekf, t_d) == backward_due(ekf, t_d)
        ekf.step(t, None if prev is None else imu.sample(prev, tr, t, DT))
        prev = tr


def test_euler_rad_is_quat_to_euler_of_the_output_attitude_at_every_step() -> None:
    ekf = EkfStandIn()
    imu = Imu(PIXHAWK_6X_IMU, seed=1)
    prev = None
    seen = set()
    for k in range(200):
        t = k * DT
        tr = truth(t)
        if k % 2 == 0:
            ekf.on_vision(t, t, pos_ned_m=tr.pos_ned_m, q_wxyz=tr.q_frd_to_ned_wxyz, frame_id=1, reset_counter=0)
        ekf.step(t, None if prev is None else imu.sample(prev, tr, t, DT))
        prev = tr
        first = ekf.euler_rad()
        assert first == quat_to_euler(ekf.q_wxyz)
        assert ekf.euler_rad() == first  # read again at the same attitude
        seen.add(first)
    assert len(seen) > 100  # the attitude moved (the IMU's noise): the cache followed it
