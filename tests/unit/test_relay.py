"""MocapRelay: every validation reason, jumps, decimation, dropout and re-acquisition, with time passed in."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest

from spero_onboard.frames.rotations import euler_to_quat
from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample
from spero_onboard.relay import MocapRelay, OdometryOut, timesync_reply

pytestmark = pytest.mark.unit

MS = 1_000_000
CFG = MocapConfig(body="SPERO")


def sample(
    k: int,
    pos: tuple[float, float, float] = (1.0, 2.0, 1.5),
    q: tuple[float, float, float, float] | None = None,
    *,
    body: str = "SPERO",
    t_ns: int | None = None,
    source: str = "vicon",
    noise: bool = True,
    quality: float | None = None,
) -> MocapSample:
    """Frame k of a 100 Hz stream; tiny deterministic noise so frames are never bit-identical."""
    if q is None:
        q = euler_to_quat((0.0, 0.0, 0.2), "XYZ")
    eps = 1e-5 * ((k * 7919) % 13) if noise else 0.0
    return MocapSample(
        source, body, k, k * 10 * MS if t_ns is None else t_ns, (pos[0] + eps, pos[1], pos[2]), q, quality, False
    )


def run(relay: MocapRelay, ks: range, **kw: object) -> list[OdometryOut]:
    out: list[OdometryOut] = []
    for k in ks:
        s = sample(k, **kw)  # type: ignore[arg-type]
        out += relay.ingest([s], s.capture_ns)
    return out


def test_flu_transform_and_message_fields() -> None:
    relay = MocapRelay(replace(CFG, covariance_pos_m2=0.01, covariance_att_rad2=0.02))
    out = relay.ingest([sample(0, (1.0, 2.0, 1.5), noise=False, quality=0.9)], 5 * MS)
    assert len(out) == 1
    o = out[0]
    assert o.time_usec == 0
    assert o.pos_ned_m == pytest.approx((1.0, -2.0, -1.5))
    q_room = euler_to_quat((0.0, 0.0, 0.2), "XYZ")
    assert o.q_frd_to_ned_wxyz == pytest.approx((q_room[0], q_room[1], -q_room[2], -q_room[3]))
    assert abs(1.0 - math.sqrt(sum(v * v for v in o.q_frd_to_ned_wxyz))) < 1e-6
    assert all(math.isnan(v) for v in o.vel_frd_m_s)
    assert o.pose_covariance[0] == 0.01
    assert o.pose_covariance[6] == 0.01
    assert o.pose_covariance[11] == 0.01
    assert o.pose_covariance[15] == 0.02
    assert o.pose_covariance[20] == 0.02
    assert o.quality == 90
    assert (o.estimator_type, o.frame_id, o.child_frame_id) == (2, 1, 12)


def test_default_covariance_is_nan_in_element_0_and_quality_unknown() -> None:
    o = MocapRelay(CFG).ingest([sample(0)], 0)[0]
    assert math.isnan(o.pose_covariance[0])
    assert math.isnan(o.pose_covariance[15])
    assert o.quality == 0


def test_unnormalised_input_quaternion_is_normalised() -> None:
    q = euler_to_quat((0.3, -0.2, 1.0), "XYZ")
    o = MocapRelay(CFG).ingest([sample(0, q=tuple(v * 1.005 for v in q))], 0)[0]  # type: ignore[arg-type]
    assert abs(1.0 - math.sqrt(sum(v * v for v in o.q_frd_to_ned_wxyz))) < 1e-6


def test_enu_and_lever_arm() -> None:
    relay = MocapRelay(replace(CFG, world="enu", lever_arm_frd_m=(0.1, 0.0, 0.0)))
    o = relay.ingest([sample(0, (1.0, 2.0, 1.5), q=(1.0, 0.0, 0.0, 0.0), noise=False)], 0)[0]
    # room x = east, body facing east: FRD forward = east; CG 0.1 m further east
    assert o.pos_ned_m == pytest.approx((2.0, 1.1, -1.5))


@pytest.mark.parametrize(
    ("bad", "reason"),
    [
        ({"pos": (math.nan, 0.0, 1.0)}, "non_finite"),
        ({"q": (1.0, math.inf, 0.0, 0.0)}, "non_finite"),
        ({"q": (0.0, 0.0, 0.0, 0.0)}, "zero_quaternion"),
        ({"q": (0.5, 0.5, 0.0, 0.0)}, "unnormalisable"),
        ({"pos": (0.0, 0.0, 0.0), "noise": False}, "occluded"),
        ({"body": "somebody"}, "unknown_body"),
    ],
)
def test_each_invalid_sample_is_counted_and_never_sent(bad: dict[str, object], reason: str) -> None:
    relay = MocapRelay(CFG)
    run(relay, range(3))
    s = sample(3, **bad)  # type: ignore[arg-type]
    assert relay.ingest([s], s.capture_ns) == []
    assert relay.health(s.capture_ns).counters[reason] == 1
    assert relay.vehicle() is not None
    assert relay.vehicle().frame_number == 2


def test_occluded_flag_and_unknown_body_per_source() -> None:
    relay = MocapRelay(CFG)
    s = replace(sample(0), occluded=True)
    assert relay.ingest([s, sample(1, body="wand", source="natnet")], 0) == []
    c = relay.health(0).counters
    assert c["occluded"] == 1
    assert c["unknown_body"] == 1
    assert c["unknown_body.natnet"] == 1


def test_stale_and_out_of_order_frames() -> None:
    relay = MocapRelay(CFG)
    run(relay, range(5))
    assert relay.ingest([sample(4, t_ns=45 * MS)], 45 * MS) == []
    assert relay.ingest([sample(2, t_ns=46 * MS)], 46 * MS) == []
    c = relay.health(46 * MS).counters
    assert (c["stale_frame"], c["out_of_order"]) == (1, 1)


def test_frozen_frames_rejected_after_n_identical() -> None:
    relay = MocapRelay(replace(CFG, frozen_frames=4))
    sent = run(relay, range(10), noise=False)
    # frames 0..2 pass (1..3 identical), from the 4th identical on: frozen
    assert relay.health(100 * MS).counters["frozen"] == 7
    assert {o.frame_number for o in sent} <= {0, 1, 2}


def test_speed_gate_rejects_a_single_jump() -> None:
    relay = MocapRelay(CFG)
    run(relay, range(10))
    s = sample(10, (1.0 + 0.5, 2.0, 1.5))  # 0.5 m in 10 ms = 50 m/s > 30
    assert relay.ingest([s], s.capture_ns) == []
    assert relay.health(s.capture_ns).counters["speed_gate"] == 1
    out = run(relay, range(11, 14))  # back at the old place: accepted
    assert out
    assert relay.reset_counter == 0


def test_rate_gate_rejects_a_flip() -> None:
    relay = MocapRelay(CFG)
    run(relay, range(10))
    s = sample(10, q=euler_to_quat((0.0, 0.0, 1.2), "XYZ"))  # 1 rad in 10 ms = 100 rad/s > 20
    relay.ingest([s], s.capture_ns)
    assert relay.health(s.capture_ns).counters["rate_gate"] == 1


def test_jump_accepted_after_n_agreeing_samples_raises_reset_counter() -> None:
    relay = MocapRelay(replace(CFG, reacquire_samples=5))
    run(relay, range(10))
    assert relay.reset_counter == 0
    new = (2.23, 2.0, 1.5)
    outs = [run(relay, range(k, k + 1), pos=new) for k in range(10, 15)]
    assert outs[:4] == [[], [], [], []]
    assert relay.reset_counter == 1
    assert relay.vehicle().pos_ned_m[0] == pytest.approx(2.23, abs=1e-3)  # type: ignore[union-attr]
    events = relay.drain_events()
    assert any("pose jump of 1.23 m" in e.text and "5 agreeing samples" in e.text for e in events)
    assert relay.health(150 * MS).counters["jumps_accepted"] == 1
    # the jump's step, for whoever holds a position in the mocap frame (the daemon's offboard hold)
    assert relay.vehicle_jumps == 1
    step = relay.vehicle_jump_ned_m
    assert math.dist(step, (0.0, 0.0, 0.0)) == pytest.approx(1.23, abs=2e-3)
    later = run(relay, range(15, 20), pos=new)
    assert later
    assert all(o.reset_counter == 1 for o in later)


def test_jump_candidates_must_agree_with_each_other() -> None:
    relay = MocapRelay(replace(CFG, reacquire_samples=3))
    run(relay, range(10))
    for k, x in zip(range(10, 16), (3.0, 5.0, 3.0, 5.0, 3.0, 5.0), strict=True):  # alternating glitches
        run(relay, range(k, k + 1), pos=(x, 2.0, 1.5))
    assert relay.reset_counter == 0


def test_decimation_100_to_50_even_and_newest_kept() -> None:
    relay = MocapRelay(CFG)  # 50 Hz
    jitter = [0, 2, -1, 1, -2, 0, 1, -1, 2, 0] * 10
    out: list[OdometryOut] = []
    for k in range(100):
        t = k * 10 * MS + jitter[k] * 100_000  # +-0.2 ms
        out += relay.ingest([sample(k, t_ns=t)], t)
    assert len(out) == 50
    gaps = [(b.time_usec - a.time_usec) / 1000 for a, b in itertools.pairwise(out)]
    assert min(gaps) >= 19.0
    assert max(gaps) <= 21.0


def test_bunched_arrival_sends_only_the_newest() -> None:
    relay = MocapRelay(CFG)
    relay.ingest([sample(0)], 0)
    # frames 1..4 arrive together at 45 ms (WiFi bunching): one send, the newest
    batch = [sample(k, t_ns=45 * MS) for k in range(1, 5)]
    out = relay.ingest(batch, 45 * MS)
    assert [o.frame_number for o in out] == [4]


def test_never_closer_than_10_ms_at_100_hz() -> None:
    relay = MocapRelay(replace(CFG, rate_hz=100.0))
    out: list[OdometryOut] = []
    for k in range(50):
        t = k * 10 * MS + (300_000 if k % 2 else -300_000)
        out += relay.ingest([sample(k, t_ns=t)], t)
    gaps = [b.time_usec - a.time_usec for a, b in itertools.pairwise(out)]
    assert min(gaps) >= 10_000
    assert len(out) >= 25


def test_send_time_gap_holds_and_then_sends_newest() -> None:
    relay = MocapRelay(replace(CFG, rate_hz=100.0))
    assert relay.ingest([sample(0)], 10 * MS)
    assert relay.ingest([sample(1)], 15 * MS) == []  # only 5 ms after the last send: held
    out = relay.ingest([], 21 * MS)
    assert [o.frame_number for o in out] == [1]
    assert relay.ingest([], 40 * MS) == []  # never re-sent


def test_dropout_stops_sends_and_return_raises_reset_counter() -> None:
    relay = MocapRelay(CFG)
    assert run(relay, range(20))
    assert relay.health(195 * MS).healthy
    sent_during = [o for t in range(200, 700, 10) for o in relay.ingest([], t * MS)]
    assert sent_during == []
    h = relay.health(700 * MS)
    assert not h.healthy
    assert h.age_s == pytest.approx(0.51)
    assert any("lost" in e.text for e in relay.drain_events())
    back = run(relay, range(70, 80), pos=(3.0, 2.0, 1.5))  # came back somewhere else: no gate after a loss
    assert back
    assert back[0].frame_number == 70
    assert all(o.reset_counter == 1 for o in back)
    assert relay.health(800 * MS).healthy
    assert any("re-acquired" in e.text for e in relay.drain_events())


def test_restarted_source_with_lower_frame_numbers_recovers_after_timeout() -> None:
    relay = MocapRelay(CFG)
    run(relay, range(1000, 1010))
    out = []
    for k in range(40):  # frame numbers restart at 0, receipt time keeps going
        t = (10_100 + k * 10) * MS
        out += relay.ingest([sample(k, t_ns=t)], t)
    assert out
    assert relay.reset_counter == 1


def test_source_switch_raises_reset_counter() -> None:
    relay = MocapRelay(CFG)
    run(relay, range(10))
    run(relay, range(10, 15), source="zenoh")
    assert relay.reset_counter == 1


def test_health_rate_and_other_bodies() -> None:
    relay = MocapRelay(CFG)
    for k in range(150):
        relay.ingest([sample(k), sample(k, (1.0, 2.0, 1.6), body="SPERO_rotor")], k * 10 * MS)
    h = relay.health(1490 * MS)
    assert h.rate_hz == pytest.approx(100.0, abs=1.0)
    rotor = relay.body("SPERO_rotor")
    assert rotor is not None
    assert rotor.pos_ned_m[2] == pytest.approx(-1.6)
    assert relay.body("nobody") is None


def test_rotor_body_spinning_at_80_rad_s_passes_its_own_rate_gate() -> None:
    relay = MocapRelay(CFG)
    for k in range(50):
        q = euler_to_quat((0.0, 0.0, 0.8 * k), "XYZ")  # 80 rad/s at 100 Hz
        relay.ingest([sample(k, body="SPERO_rotor", q=q)], k * 10 * MS)
    assert relay.health(500 * MS).counters["rate_gate"] == 0
    assert relay.body("SPERO_rotor").frame_number == 49  # type: ignore[union-attr]


def test_velocity_estimate_in_body_frd() -> None:
    relay = MocapRelay(replace(CFG, velocity=True))
    q_room = euler_to_quat((0.0, 0.0, math.pi / 2), "XYZ")  # facing room +y (left): NED -y (west)
    out: list[OdometryOut] = []
    for k in range(200):
        pos = (1.0, 2.0 + 1.0 * k * 0.01, 1.5)  # 1 m/s along room +y
        s = MocapSample("vicon", "SPERO", k, k * 10 * MS, pos, q_room)
        out += relay.ingest([s], k * 10 * MS)
    v = out[-1].vel_frd_m_s
    assert v == pytest.approx((1.0, 0.0, 0.0), abs=0.02)  # straight ahead
    assert math.isnan(out[-1].velocity_covariance[0])  # default: EKF2_EVV_NOISE
    assert math.isnan(out[0].vel_frd_m_s[0])  # not settled yet: not estimated


def test_velocity_covariance_from_config() -> None:
    relay = MocapRelay(replace(CFG, velocity=True, covariance_vel_m2_s2=0.04))
    out: list[OdometryOut] = []
    for k in range(20):
        out += relay.ingest([sample(k)], k * 10 * MS)
    assert out[-1].velocity_covariance[0] == 0.04
    assert out[-1].velocity_covariance[6] == 0.04
    assert out[-1].velocity_covariance[11] == 0.04


def test_timesync_reply() -> None:
    assert timesync_reply(0, 12345, 99_000) == (99_000, 12345)
    assert timesync_reply(5, 12345, 99_000) is None
