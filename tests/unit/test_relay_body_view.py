"""MocapRelay.body() builds its BodyPose once per accepted pose: each accepted sample (and its velocity)
shows at once, a rejected one does not, and without news the same answer comes back."""

from __future__ import annotations

from dataclasses import replace

import pytest

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample
from spero_onboard.relay import MocapRelay

pytestmark = pytest.mark.unit

MS = 1_000_000


def _s(k: int, x: float, body: str = "SPERO") -> MocapSample:
    return MocapSample("vicon", body, k, k * 10 * MS, (x, 2.0, 1.5), (1.0, 0.0, 0.0, 0.0), None, False)


def test_body_follows_every_accepted_pose_and_velocity() -> None:
    relay = MocapRelay(replace(MocapConfig(body="SPERO"), velocity=True))
    assert relay.vehicle() is None
    for k in range(12):
        relay.ingest([_s(k, 1.0 + 0.01 * k)], k * 10 * MS)
        v = relay.vehicle()
        assert v is not None
        assert v.frame_number == k
        assert v.pos_ned_m[0] == pytest.approx(1.0 + 0.01 * k)
        assert relay.vehicle() is v  # nothing new: the same answer
        if k >= 6:  # the velocity filter has settled (5 samples)
            assert v.vel_ned_m_s is not None
            assert 0.3 < v.vel_ned_m_s[0] < 1.5  # converging on 1 m/s
    before = relay.vehicle()
    relay.ingest([_s(11, 9.0)], 12 * 10 * MS)  # a stale frame number: rejected
    assert relay.vehicle() == before
    relay.ingest([_s(12, 1.12, body="SPERO_rotor")], 12 * 10 * MS)  # another body: the vehicle's view stays
    assert relay.vehicle() is before
    rotor = relay.body("SPERO_rotor")
    assert rotor is not None
    assert rotor.body == "SPERO_rotor"
