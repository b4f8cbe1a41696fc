"""Properties of MocapRelay over random streams: whatever comes in (jitter, bunching, garbage, jumps,
dropouts), what goes out is never closer than 10 ms, never repeated or older, always normalised and finite."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spero_onboard.mocap.config import MocapConfig
from spero_onboard.mocap.types import MocapSample
from spero_onboard.relay import MocapRelay

pytestmark = pytest.mark.unit

MS = 1_000_000

finite = st.floats(-5.0, 5.0, allow_nan=False)
anyfloat = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(0.0))
event = st.tuples(
    st.integers(0, 30),  # ms until this arrives
    st.integers(-2, 3),  # frame number step
    st.tuples(anyfloat, anyfloat, anyfloat),
    st.tuples(anyfloat, anyfloat, anyfloat, anyfloat),
    st.booleans(),  # occluded
    st.integers(1, 4),  # samples bunched into one ingest
)


@settings(max_examples=150, deadline=None)
@given(st.lists(event, min_size=1, max_size=200), st.sampled_from([30.0, 50.0, 100.0]))
def test_output_invariants(events: list[tuple[object, ...]], rate_hz: float) -> None:
    relay = MocapRelay(MocapConfig(body="SPERO", rate_hz=rate_hz, reacquire_samples=2))
    now = 0
    frame = 0
    sent = []
    for dt_ms, step, pos, q, occluded, bunch in events:
        now += dt_ms * MS  # type: ignore[operator]
        batch = []
        for _ in range(bunch):  # type: ignore[attr-defined]
            frame += step  # type: ignore[operator]
            batch.append(MocapSample("vicon", "SPERO", frame, now, pos, q, None, occluded))  # type: ignore[arg-type]
        sent += [(now, o) for o in relay.ingest(batch, now)]
        relay.health(now)
    for (t_a, a), (t_b, b) in itertools.pairwise(sent):
        assert b.time_usec - a.time_usec >= 10_000
        assert t_b - t_a >= 10 * MS
    for _, o in sent:
        assert abs(1.0 - math.sqrt(sum(v * v for v in o.q_frd_to_ned_wxyz))) < 1e-6
        assert all(math.isfinite(v) for v in (*o.pos_ned_m, *o.q_frd_to_ned_wxyz))
    counters = [o.reset_counter for _, o in sent]
    assert counters == sorted(counters)


@settings(max_examples=100, deadline=None)
@given(st.lists(event, min_size=1, max_size=120), st.lists(st.integers(0, 1500), min_size=1, max_size=4))
def test_health_without_counters_is_health_less_the_copy(events: list[tuple[object, ...]], probes: list[int]) -> None:
    # the tick's health(now, with_counters=False) (app/core.py) against health(now): two relays fed alike, the
    # same health but for the counters (left empty, read-only), and the same state after it (the next full health)
    full = MocapRelay(MocapConfig(body="SPERO", rate_hz=50.0, reacquire_samples=2))
    lean = MocapRelay(MocapConfig(body="SPERO", rate_hz=50.0, reacquire_samples=2))
    now = 0
    frame = 0
    for dt_ms, step, pos, q, occluded, bunch in events:
        now += dt_ms * MS  # type: ignore[operator]
        batch = []
        for _ in range(bunch):  # type: ignore[attr-defined]
            frame += step  # type: ignore[operator]
            batch.append(MocapSample("vicon", "SPERO", frame, now, pos, q, None, occluded))  # type: ignore[arg-type]
        assert full.ingest(batch, now) == lean.ingest(batch, now)
        for later_ms in probes:
            h, h_lean = full.health(now + later_ms * MS), lean.health(now + later_ms * MS, with_counters=False)
            assert h_lean.counters == {}
            assert (h.healthy, h.age_s, h.rate_hz, h.reset_counter) == (
                h_lean.healthy,
                h_lean.age_s,
                h_lean.rate_hz,
                h_lean.reset_counter,
            )
        assert full.health(now) == lean.health(now)  # the counters too: the lean read changed nothing
        assert full.drain_events() == lean.drain_events()
    with pytest.raises(TypeError):
        lean.health(now, with_counters=False).counters["accepted"] = 1  # type: ignore[index]
