"""The sim can fail: FC2 flies on its own estimate (sim/px4/ekf.py), so a relay that forwards one pose a second
ruins the position hold (issue 18). Pure: the SPERO plant, both boards without sockets, the vision fed to FC2's
EKF as the relay would send it. Before the estimator, the EKF stand-in dead-reckoned on the plant's true
velocity between fixes and this flight held its position to a fraction of a millimetre."""

from __future__ import annotations

import math
import statistics

import pytest

from sim.plant import Plant
from sim.px4.fc1 import Fc1Board
from sim.px4.fc2 import Fc2Board
from sim.px4.inputs import merge_inputs
from sim.px4.params import ParamStore, default_params_path, load_params_file
from sim.report import PAPER_RMSE

pytestmark = pytest.mark.unit

CENTRE = [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000]
CLIMB = [1500, 1500, 1800, 1500, 1000, 1000, 1000, 1000]


def _hover_then_relay_at(rate_hz: float, *, seed: int = 3) -> dict[str, float]:
    """Take off at 50 Hz vision, hover, then from 15 s on the relay forwards ``rate_hz`` poses a second for 10 s:
    the true position's RMSE from the point held when it slowed down (the sticks stay centred: the pilot asks
    for that hold throughout), and whether FC2 still navigates at the end."""
    fc1 = Fc1Board(port=None, params=ParamStore(load_params_file(default_params_path("fc1"))), seed=seed)
    fc2 = Fc2Board(port=None, params=ParamStore(load_params_file(default_params_path("fc2"))), seed=seed + 1)
    plant = Plant(seed=seed)
    fc2.set_rc(CENTRE)
    errs: list[tuple[float, float, float]] = []
    hold = (math.nan, math.nan, math.nan)
    slow_from = 1500  # ticks: 15 s
    period = round(100 / rate_hz)
    for i in range(2500):
        t = i * 0.01
        if i == 50:
            fc2.ekf.set_origin(42.0, -71.0, 10.0)
            assert fc2._on_arm_disarm(1.0, 0.0, t) == 0
            fc2.set_rc(CLIMB)
        if i == 150:
            fc2.set_rc(CENTRE)
        tr = plant.truth()
        send = i % 2 == 0 if i < slow_from else (i - slow_from) % period == 0
        if send:
            fc2.ekf.on_vision(t, t, pos_ned_m=tr.pos_ned_m, q_wxyz=tr.q_frd_to_ned_wxyz, frame_id=1, reset_counter=0)
        fc2.step(t, tr)
        u = merge_inputs(fc1.outputs(), fc2.outputs(), 0.0)
        for _ in range(5):
            plant.step(u, 0.002)
        if i == slow_from:
            hold = fc2.setpoint.pos_ned_m  # the pilot's sticks stay centred: hold this (FC2's frame = the room's)
        if i >= slow_from:
            p = plant.truth().pos_ned_m
            errs.append((p[0] - hold[0], p[1] - hold[1], p[2] - hold[2]))
    out = {k: math.sqrt(statistics.fmean(e[j] ** 2 for e in errs)) for j, k in enumerate(("x_m", "y_m", "z_m"))}
    out["navigating"] = 1.0 if fc2.ekf.navigating else 0.0
    out["failsafe"] = 1.0 if fc2.failsafe else 0.0
    return out


def test_hover_at_the_relays_50hz_holds_within_the_papers_figures() -> None:
    r = _hover_then_relay_at(50.0)
    assert r["navigating"] == 1.0
    for k in ("x_m", "y_m", "z_m"):
        assert r[k] < PAPER_RMSE[k], (k, r)


def test_a_relay_forwarding_one_pose_a_second_ruins_the_hold() -> None:
    """At 1 Hz EKF2 stops fusing 400 ms after a sample and never starts again (it needs two samples less than
    200 ms apart): FC2 dead-reckons on its IMU, its local position expires after EKF2_NOAID_TOUT and it fails safe:
    level, at a constant thrust, without position or velocity. The hold is gone, far beyond the paper's hover
    figures. (On the old stand-in: x 0, y 0, z 6 um.)"""
    r = _hover_then_relay_at(1.0)
    assert r["navigating"] == 0.0
    assert r["failsafe"] == 1.0
    assert r["z_m"] > 20 * PAPER_RMSE["z_m"], r  # it comes down (PX4's Descend: level, constant thrust)
    assert math.hypot(r["x_m"], r["y_m"]) > 2 * math.hypot(PAPER_RMSE["x_m"], PAPER_RMSE["y_m"]), r  # and drifts
