"""Reading a flight back from the daemon's logs: the tlog's frames without pymavlink's per-byte parser, and a
board's boot clock against the daemon's from its TIMESYNC requests (spero_onboard/logs/flight_data.py)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from spero_onboard.logs.flight_data import BoardClock, FlightLogError
from spero_onboard.logs.tlog import read_frames

pytestmark = pytest.mark.unit


def _frame(msg: mavlink.MAVLink_message, sysid: int, comp: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=comp)
    return bytes(msg.pack(mav))


def test_read_frames_finds_each_frame_its_id_and_sender_and_stops_at_garbage(tmp_path: Path) -> None:
    a = _frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3), 1, 1)
    b = _frame(mavlink.MAVLink_timesync_message(0, 123_000), 2, 1)
    c = _frame(mavlink.MAVLink_named_value_float_message(5, b"rotor_w", 80.0), 1, 191)
    rec = b"".join(struct.pack(">Q", t) + f for t, f in ((10, a), (20, b), (30, c)))
    p = tmp_path / "flight-000.tlog"
    p.write_bytes(rec + struct.pack(">Q", 40) + a[:5])  # the writer killed inside the last record
    frames, problem = read_frames(p)
    assert problem == ""
    assert [(f.t_us, f.msg_id, f.src_system, f.src_component) for f in frames] == [
        (10, 0, 1, 1), (20, 111, 2, 1), (30, 251, 1, 191),
    ]  # fmt: skip
    assert mavlink.MAVLink(None).decode(bytearray(frames[1].raw)).ts1 == 123_000
    only, _ = read_frames(p, frozenset({111}))
    assert [f.msg_id for f in only] == [111]
    p.write_bytes(rec[:30] + b"\x00" * 40 + rec[30:])  # a stray run of bytes: named, the read stops there
    frames, problem = read_frames(p)
    assert len(frames) == 1
    assert "is not the start of a MAVLink frame" in problem


def test_board_clock_keeps_each_boot_and_follows_drift() -> None:
    # boot 1: board = daemon - 2 s; reboot at daemon 10 s; boot 2: board starts at 0 at daemon 13 s, drifting
    pairs = [(b, b + 2_000_000_000) for b in range(0, 8_000_000_000, 100_000_000)]
    pairs += [(b, b + 13_000_000_000 + b // 10_000) for b in range(0, 20_000_000_000, 100_000_000)]  # 100 ppm
    clock = BoardClock.from_requests(pairs)
    assert len(clock.boots) == 2
    assert clock.offset_ns(0) == 2_000_000_000
    assert clock.boot_for(1_000_000_000, 5_000_000_000) == 1  # covered by both: the later, longer overlap
    assert clock.boot_for(1_000_000_000, 5_000_000_000, offset_hint_ns=1_990_000_000) == 0  # the board's own
    got = clock.to_daemon_ns([0, 10_000_000_000], 1)
    assert got.tolist() == [13_000_000_000, 10_000_000_000 + 13_000_000_000 + 1_000_000]
    assert np.array_equal(clock.to_daemon_ns([5_000_000_000], 0), [7_000_000_000])
    with pytest.raises(FlightLogError, match="no TIMESYNC"):
        BoardClock.from_requests([]).boot_for(0, 1)


def test_read_run_puts_the_logs_on_one_timeline_and_takes_a_dry_runs_values(tmp_path: Path) -> None:
    """A run directory written with the daemon's own writers: the events log (states, the dry run's values) and
    a tlog holding the ODOMETRY the daemon sent and FC2's setpoint and landed state."""
    from spero_onboard.analysis.flight_plots import flight_errors
    from spero_onboard.logs.events import EventLogWriter
    from spero_onboard.logs.flight_data import read_run
    from spero_onboard.logs.tlog import TlogWriter

    epoch = 1_797_000_000_000_000_000
    t0 = 50_000_000_000  # the daemon clock at start (monotonic, not zero on the Pi)
    ev = EventLogWriter(tmp_path, {"run": "r"}, epoch_offset_ns=epoch, max_file_bytes=1 << 20, flush_interval_ns=1)
    tl = TlogWriter(tmp_path, epoch_offset_ns=epoch, max_file_bytes=1 << 20, flush_interval_ns=1)
    ev.event(t0, "notice", "spero-onboard test starting", "SETTLING")
    ev.state_change(t0 + 500_000_000, "SETTLING", "DISARMED", "")
    ev.state_change(t0 + 2_000_000_000, "DISARMED", "ARMED", "arm")
    daemon1 = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    fc2 = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
    for k in range(150):  # 3 s at 50 Hz
        t = t0 + k * 20_000_000
        odo = mavlink.MAVLink_odometry_message(
            t // 1000, 1, 12, 0.01 * k, 0.0, -1.0, [1.0, 0.0, 0.0, 0.0], *([math.nan] * 6), [math.nan] * 21,
            [math.nan] * 21, 0, 1, 100,
        )  # fmt: skip
        tl.record("out", "fc1", t + 1_000_000, bytes(odo.pack(daemon1)))
        if k % 5 == 0:
            sp = mavlink.MAVLink_position_target_local_ned_message(k, 1, 0x9C0, 0.01 * k, 0.0, -1.2, *([0.0] * 8))
            tl.record("in", "fc2", t, bytes(sp.pack(fc2)))
            tl.record("in", "fc2", t, bytes(mavlink.MAVLink_extended_sys_state_message(3, 2).pack(fc2)))
        if k % 25 == 0:
            ev.dry_run_actuators(t, (0.1 * k / 25, -1.0, -1.0, 1.0, 1.0, math.nan))
    ev.close()
    tl.close()
    f = read_run(tmp_path)
    assert f.t0_ns == t0
    assert f.t_s[0] == pytest.approx(0.0)  # the capture stamp (ODOMETRY.time_usec), not the send
    assert f.t_s[-1] == pytest.approx(149 * 0.02)
    assert [(round(t, 3), s.name) for t, s, _ in f.state_changes] == [(0.5, "DISARMED"), (2.0, "ARMED")]
    assert f.state[np.searchsorted(f.t_s, 1.0)] == 0
    assert f.state[np.searchsorted(f.t_s, 2.5)] == 1
    assert not f.landed[10]  # landed_state 2: in air
    assert f.vtol_state[10] == 3  # EXTENDED_SYS_STATE.vtol_state: MC
    err = flight_errors(f)
    # the setpoint follows x exactly (interpolated between its 10 Hz samples); z is 0.2 m below the command
    assert np.nanmax(np.abs(err["x_m"][:140])) < 1e-6
    assert np.nanmean(err["z_m"][:140]) == pytest.approx(0.2, abs=1e-6)
    # in MC the pilot commands level roll and pitch, with or without FC2's ATTITUDE_TARGET; its yaw, none here
    assert np.all(err["roll_rad"] == 0.0)
    assert np.isnan(err["yaw_rad"]).all()
    (label, track), *_ = f.panels["counterbalances (command)"]
    assert label == "tilt left (dry run, not sent)"
    assert track.values.tolist() == [1.0] * 6
    rail = f.panels["CoP rail (command, -1 fwd .. +1 aft)"][0][1]
    assert np.isnan(rail.values).all()  # NaN: "leave unchanged", nothing was meant for the rail
