"""When SET_GPS_GLOBAL_ORIGIN is due (pure): only after the EKF tracks the mocap, again after a reboot."""

from __future__ import annotations

import pytest

from spero_onboard.px4.origin import OriginManager, OriginStatus, origin_message

pytestmark = pytest.mark.unit

P = (1.0, 2.0, -0.5)
LLA = (42.3601, -71.0942, 10.0)


def feed(m: OriginManager, t0: float, t1: float, local: tuple[float, float, float] = P, dt: float = 0.02) -> float:
    """Relayed pose P and the FC's local position every dt, heartbeats every 0.5 s, from t0 to t1."""
    t = t0
    n = 0
    while t < t1 - 1e-9:
        m.on_relayed_pose(P, t)
        m.on_local_position(local, t + 0.005)
        if n % 25 == 0:
            m.on_heartbeat(int(t * 1000) + 1000, t)
        n += 1
        t = t0 + n * dt
    return t


def test_message_content() -> None:
    msg = origin_message(2, LLA)
    assert (msg.target_system, msg.latitude_deg_e7, msg.longitude_deg_e7, msg.altitude_mm) == (
        2, 423601000, -710942000, 10000,
    )  # fmt: skip
    with pytest.raises(ValueError, match="origin_lla"):
        origin_message(1, (95.0, 0.0, 0.0))


def test_not_due_before_local_position_tracks_the_mocap() -> None:
    m = OriginManager(1, LLA)
    for i in range(100):  # relayed poses but no LOCAL_POSITION_NED yet
        m.on_relayed_pose(P, i * 0.02)
        assert not m.due(i * 0.02)
    assert m.status(2.0) is OriginStatus.WAITING_FOR_FUSION


def test_not_due_while_local_position_is_off_the_mocap() -> None:
    m = OriginManager(1, LLA)
    t = feed(m, 0.0, 3.0, local=(1.0, 2.0, 9.5))  # 10 m off in z (the origin-before-fusion shift)
    assert not m.due(t)
    assert m.tracking_error_m == pytest.approx(10.0)


def test_due_only_after_tracking_for_the_hold_time() -> None:
    m = OriginManager(1, LLA, track_hold_s=1.0)
    t = feed(m, 0.0, 0.9)
    assert not m.due(t)
    t = feed(m, t, 1.2)
    assert m.due(t)


def test_tracking_restarts_after_a_divergence() -> None:
    m = OriginManager(1, LLA, track_hold_s=1.0)
    t = feed(m, 0.0, 0.8)
    t = feed(m, t, 0.9, local=(1.5, 2.0, -0.5))  # 0.5 m off: hold restarts
    t = feed(m, t, 1.5)
    assert not m.due(t)
    t = feed(m, t, 2.0)
    assert m.due(t)


def test_resend_until_echo_then_stop() -> None:
    m = OriginManager(1, LLA, resend_interval_s=1.0)
    t = feed(m, 0.0, 1.1)
    assert m.due(t)
    m.mark_sent(t)
    assert not m.due(t + 0.5)
    t = feed(m, t, t + 1.0)
    assert m.due(t)
    m.mark_sent(t)
    m.on_origin_echo(t + 0.1)
    t = feed(m, t, t + 3.0)
    assert not m.due(t)
    assert m.status(t) is OriginStatus.CONFIRMED
    assert m.total_sends == 2


def test_gives_up_after_max_sends() -> None:
    m = OriginManager(1, LLA, resend_interval_s=0.5, max_sends=3)
    t = feed(m, 0.0, 1.1)
    sent = 0
    for _ in range(10):
        t = feed(m, t, t + 0.5)
        if m.due(t):
            m.mark_sent(t)
            sent += 1
    assert sent == 3
    assert m.status(t) is OriginStatus.GAVE_UP


def test_not_due_when_local_position_stops_arriving() -> None:
    m = OriginManager(1, LLA)
    t = feed(m, 0.0, 1.5)
    assert m.due(t)
    assert not m.due(t + 1.0)  # no LOCAL_POSITION_NED for 1 s: not navigating


@pytest.mark.parametrize("how", ["heartbeat_gap", "boot_time_backwards"])
def test_reboot_restarts_the_sequence(how: str) -> None:
    m = OriginManager(1, LLA)
    t = feed(m, 0.0, 1.5)
    m.mark_sent(t)
    m.on_origin_echo(t)
    assert m.confirmed
    if how == "heartbeat_gap":
        t += 3.0  # 3 s of silence, then the board is back
        m.on_heartbeat(None, t)
    else:
        m.on_heartbeat(200, t + 0.1)  # boot time went backwards without a gap
        t += 0.1
    assert m.reboots == 1
    assert not m.confirmed
    assert not m.due(t)  # the new boot's EKF must track again first
    t = feed(m, t, t + 0.5)
    assert not m.due(t)
    t = feed(m, t, t + 1.0)
    assert m.due(t)


def test_stale_boot_time_after_a_gap_is_one_reboot_not_two() -> None:
    m = OriginManager(1, LLA)
    m.on_heartbeat(50_000, 0.0)
    m.on_heartbeat(51_000, 1.0)
    m.on_heartbeat(51_000, 5.0)  # back after a gap, still carrying the old boot's time
    m.on_heartbeat(300, 6.0)  # then the new boot's own time
    m.on_heartbeat(1_300, 7.0)
    assert m.reboots == 1
