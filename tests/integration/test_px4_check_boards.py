"""Preflight and origin logic against the emulated PX4 boards (sim/px4), over real UDP on 127.0.0.1.

The test plays the daemon's part in lockstep: each 20 ms tick it sends ODOMETRY (the relayed pose),
drives ``BoardProbe``/``OriginManager`` with the tick's time, then lets the board receive and step.
Loopback UDP delivers within the send call, so the next tick sees the board's answers; no sleeps."""

from __future__ import annotations

import argparse
import math
import os
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from sim.interfaces import PlantTruth
from sim.px4 import Fc1Board, Fc2Board, ParamStore, default_params_path, load_params_file
from spero_onboard.px4 import cli_check
from spero_onboard.px4.cli_check import BoardProbe
from spero_onboard.px4.config import Px4Config
from spero_onboard.px4.origin import OriginManager, OriginStatus
from spero_onboard.px4.params import default_param_file, load_params
from tests.conftest import free_udp_port

pytestmark = pytest.mark.integration

DT = 0.02
P = (1.0, 2.0, -0.5)  # the vehicle's true and relayed position (NED, m)
LLA = (42.3601, -71.0942, 10.0)
NAN21 = [math.nan] + [0.0] * 20
#: the boards' EKF fuses a simulated IMU (noise, bias): its local z wanders by about a millimetre about the mocap's
Z_TOL_M = 0.005


def truth(t: float) -> PlantTruth:
    return PlantTruth(
        t_s=t, pos_ned_m=P, vel_ned_m_s=(0.0, 0.0, 0.0), q_frd_to_ned_wxyz=(1.0, 0.0, 0.0, 0.0),
        rates_frd_rad_s=(0.0, 0.0, 0.0), rotor_angle_rad=0.0, rotor_speed_rad_s=0.0, rotor_accel_rad_s2=0.0,
        cb_speed_left_rad_s=0.0, cb_speed_right_rad_s=0.0, cb_thrust_left_n=0.0, cb_thrust_right_n=0.0,
        cb_tilt_left_deg=0.0, cb_tilt_right_deg=0.0, cop_rail_m=0.0, wing_flip_deg=0.0, wing_latched=False,
        quad_thrust_n=(0.0, 0.0, 0.0, 0.0), landed=True, airspeed_m_s=0.0,
    )  # fmt: skip


def make_board(fc: int, overrides: dict[str, float] | None = None) -> Fc1Board | Fc2Board:
    params = ParamStore(load_params_file(default_params_path(f"fc{fc}")), overrides)
    cls = Fc1Board if fc == 1 else Fc2Board
    return cls(port=free_udp_port(), params=params, reboot_duration_s=3.0)


@dataclass
class Daemonish:
    """The daemon's side of one FC link, reduced to what the origin logic needs."""

    board: Fc1Board | Fc2Board
    conn: Any
    origin: OriginManager
    relaying: bool = True
    t: float = 0.0
    sent_origin_at: list[float] = field(default_factory=list)
    fusion_started_at: float | None = None
    boot_ms: int | None = None
    local_z: list[float] = field(default_factory=list)

    def tick(self) -> None:
        t = self.t
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            kind = msg.get_type()
            if kind in ("ATTITUDE", "LOCAL_POSITION_NED"):
                self.boot_ms = int(msg.time_boot_ms)
            if kind == "LOCAL_POSITION_NED":
                self.local_z.append(float(msg.z))
                self.origin.on_local_position((msg.x, msg.y, msg.z), t)
            elif kind == "HEARTBEAT":
                self.origin.on_heartbeat(self.boot_ms, t)
            elif kind == "GPS_GLOBAL_ORIGIN":
                self.origin.on_origin_echo(t)
        if self.relaying:
            self.conn.mav.odometry_send(
                int(t * 1e6), 1, 12, *P, [1.0, 0.0, 0.0, 0.0], math.nan, math.nan, math.nan,
                math.nan, math.nan, math.nan, NAN21, NAN21, 0, 2, 100,
            )  # fmt: skip
            self.origin.on_relayed_pose(P, t)
        if self.origin.due(t):
            m = self.origin.message()
            self.conn.mav.set_gps_global_origin_send(
                m.target_system, m.latitude_deg_e7, m.longitude_deg_e7, m.altitude_mm
            )
            self.origin.mark_sent(t)
            self.sent_origin_at.append(t)
        self.board.receive(t)
        self.board.step(t, truth(t))
        if self.fusion_started_at is None and self.board.ekf.fusion_started:
            self.fusion_started_at = t
        self.t = round(t + DT, 9)

    def run_until(self, t_end: float) -> None:
        while self.t < t_end:
            self.tick()


@pytest.fixture(params=[1, 2], ids=["fc1", "fc2"])
def fc_link(request: pytest.FixtureRequest) -> Iterator[Daemonish]:
    """The daemon's link to one emulated board (both boards run the same EKF stand-in rules)."""
    fc = int(request.param)
    board = make_board(fc)
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{board.port}", source_system=fc, source_component=191, dialect="common"
    )
    try:
        yield Daemonish(board, conn, OriginManager(fc, LLA))
    finally:
        conn.close()
        board.close()


def test_origin_is_sent_after_fusion_starts_and_never_before(fc_link: Daemonish) -> None:
    d = fc_link
    d.relaying = False
    d.run_until(3.0)  # the board runs, no mocap yet: its EKF has nothing to navigate on
    assert d.sent_origin_at == []
    assert not d.board.ekf.origin_set
    d.relaying = True
    d.run_until(6.0)
    assert d.fusion_started_at is not None
    assert len(d.sent_origin_at) == 1  # echoed back, so not resent
    assert d.sent_origin_at[0] >= d.fusion_started_at + 1.0 - 1e-9  # tracked for the hold time first
    assert d.board.ekf.origin_set
    assert d.board.ekf.origin_lla == pytest.approx(LLA)
    assert d.board.ekf.local_z_offset_m == 0.0
    # local z stays on the mocap, within the IMU's noise (the estimate wanders by about a millimetre)
    assert d.local_z[-1] == pytest.approx(P[2], abs=Z_TOL_M)
    assert d.origin.status(d.t) is OriginStatus.CONFIRMED
    assert d.board._arming_checks() is None  # the emulated PX4 would now arm


def test_reboot_gets_the_origin_again(fc_link: Daemonish) -> None:
    d = fc_link
    d.run_until(3.0)
    assert len(d.sent_origin_at) == 1
    d.board.reboot(d.t)  # 3 s of silence, then a fresh boot: origin lost, EKF reset
    t_reboot = d.t
    d.run_until(t_reboot + 2.0)
    assert len(d.sent_origin_at) == 1  # nothing sent to a silent board
    d.run_until(t_reboot + 7.0)
    assert d.origin.reboots == 1
    assert len(d.sent_origin_at) == 2
    assert d.sent_origin_at[1] >= t_reboot + 3.0 + 1.0 - 1e-9  # after the return and a new hold time
    assert d.board.ekf.origin_set
    assert d.board.ekf.local_z_offset_m == 0.0


def test_origin_before_fusion_offsets_local_z_and_the_manager_never_accepts_it(fc_link: Daemonish) -> None:
    d = fc_link
    d.relaying = False
    d.run_until(0.5)
    # what a careless daemon would do: the origin first
    d.conn.mav.set_gps_global_origin_send(
        d.board.system_id, round(LLA[0] * 1e7), round(LLA[1] * 1e7), round(LLA[2] * 1000)
    )
    d.origin.mark_sent(d.t)  # (bookkeeping only; the manager did not ask for it)
    d.run_until(1.0)
    d.relaying = True
    d.run_until(4.0)
    assert d.board.ekf.local_z_offset_m == pytest.approx(LLA[2])
    assert d.local_z[-1] == pytest.approx(P[2] + LLA[2], abs=Z_TOL_M)  # believes it is 10 m lower
    assert d.origin.tracking_error_m == pytest.approx(LLA[2], abs=Z_TOL_M)
    assert not d.origin.navigating(d.t)  # so the manager never calls this EKF "navigating"


def probe_board(board: Fc1Board | Fc2Board, fc: int) -> BoardProbe:
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{board.port}", source_system=255, source_component=190, dialect="common"
    )
    conn.mav.heartbeat_send(6, 8, 0, 0, 0)
    probe = BoardProbe(conn, fc, fc, load_params(default_param_file(fc)), Px4Config())
    t = 0.0
    try:
        while not probe.done and t < 20.0:
            probe.pump(t)
            board.receive(t)
            board.step(t, truth(t))
            t = round(t + DT, 9)
        probe.pump(t)
    finally:
        conn.close()
    return probe


@pytest.mark.parametrize("fc", [1, 2])
def test_board_set_up_from_its_file_passes(fc: int) -> None:
    board = make_board(fc)
    try:
        report = probe_board(board, fc).report()
    finally:
        board.close()
    assert report.ok, report.statustext_lines()
    assert not report.arming_refused


def test_wrong_ekf2_parameter_is_named_and_arming_refused() -> None:
    board = make_board(2, {"EKF2_GPS_CTRL": 7, "MPC_XY_P": 0.5})
    try:
        report = probe_board(board, 2).report()
    finally:
        board.close()
    assert {m.name for m in report.mismatches} == {"EKF2_GPS_CTRL", "MPC_XY_P"}
    assert [m.name for m in report.essential_wrong] == ["EKF2_GPS_CTRL"]
    assert report.arming_refused
    assert "FC2! EKF2_GPS_CTRL=7 want 0" in report.statustext_lines()


def test_unmapped_actuator_set_refuses_arming() -> None:
    board = make_board(1, {"PWM_MAIN_FUNC4": 0})
    try:
        report = probe_board(board, 1).report()
    finally:
        board.close()
    assert [m.name for m in report.essential_wrong] == ["PWM_MAIN_FUNC4"]
    assert report.arming_refused


class RealTimeBoard:
    """The emulated board stepping in real time on its own thread (for the command-line tool)."""

    def __init__(self, board: Fc1Board | Fc2Board) -> None:
        self.board = board
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        t0 = time.monotonic()
        while not self._stop.is_set():
            t = time.monotonic() - t0
            self.board.receive(t)
            self.board.step(t, truth(t))
            self._stop.wait(0.005)  # the emulator's own pace, not a test wait

    def __enter__(self) -> RealTimeBoard:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.board.close()


def _check_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cli_check.add_arguments(parser)
    return parser.parse_args(argv)


def test_px4_check_command_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    with RealTimeBoard(make_board(1)) as good, RealTimeBoard(make_board(2, {"EKF2_EV_CTRL": 0})) as bad:
        argv = ["--fc1", f"udpout:127.0.0.1:{good.board.port}", "--timeout", "10"]
        assert cli_check.run(_check_args(argv)) == 0
        out = capsys.readouterr().out
        assert "FC1: all 40 parameters match" in out
        assert "EKF2_EV_CTRL" in out  # essential rows are listed
        argv = ["--fc2", f"udpout:127.0.0.1:{bad.board.port}", "--timeout", "10"]
        assert cli_check.run(_check_args(argv)) == 1
        out = capsys.readouterr().out
        assert "ARMING REFUSED" in out
        row = next(line for line in out.splitlines() if "EKF2_EV_CTRL" in line)
        assert row.split()[2:] == ["0", "11", "yes", "DIFFERS"]
