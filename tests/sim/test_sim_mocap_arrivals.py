"""Mocap arrivals between ticks in the lockstep sim (docs/ARCHITECTURE.md "Lockstep", step 0): a link that
delivers every Vicon frame 4 ms after its capture (not on the 10 ms tick grid) makes the daemon relay each
frame at that arrival time, stamped with it, and the emulated boards handle the ODOMETRY at that time; the
same seed flies the same flight twice."""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest

from sim.scenarios import SCENARIOS
from sim.world import World

pytestmark = pytest.mark.sim

LATENCY_S = 0.004


class FixedLatencyLink:
    """A ``sim.mocap_link.MocapLink`` with a constant latency and no loss (a test stand-in for the room link)."""

    def __init__(self, latency_s: float) -> None:
        self.latency_s = latency_s
        self._queue: deque[tuple[float, bytes]] = deque()
        self._counters = {"sent": 0, "delivered": 0, "dropped": 0}

    def send(self, t_capture_s: float, datagrams: Sequence[bytes]) -> None:
        self._queue.extend((t_capture_s + self.latency_s, d) for d in datagrams)
        self._counters["sent"] += len(datagrams)

    def arrivals_until(self, t_s: float) -> list[tuple[float, bytes]]:
        out = []
        while self._queue and self._queue[0][0] <= t_s + 1e-12:
            out.append(self._queue.popleft())
        self._counters["delivered"] += len(out)
        return out

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)


def _fly(tmp_path: Path) -> tuple[World, list[tuple[float, int]]]:
    scenario = dataclasses.replace(SCENARIOS["hover"](), duration_s=3.0, faults=())
    world = World(scenario, seed=4, work_dir=tmp_path, lift_feedforward=False, mocap_link=FixedLatencyLink(LATENCY_S))
    seen: list[tuple[float, int]] = []  # (time FC1 handled an ODOMETRY, its time_usec)
    board: Any = world.fc1
    handle = board._on_odometry

    def on_odometry(msg: Any, now_s: float) -> None:
        seen.append((now_s, int(msg.time_usec)))
        handle(msg, now_s)

    board._on_odometry = on_odometry
    world.run(None)
    return world, seen


def test_each_frame_is_relayed_and_handled_at_its_own_arrival_time(tmp_path: Path) -> None:
    world, seen = _fly(tmp_path / "a")
    assert len(seen) >= 120  # 50 Hz for about 3 s
    for now_s, time_usec in seen:
        # the board handles it at capture + 4 ms (off the 10 ms grid), and the daemon stamped that arrival
        assert round(now_s * 1000) % 10 == 4, now_s
        assert time_usec == round(now_s * 1e6)
    assert world.fc1.ekf.fused_count > 100
    link = world.mocap_link.counters()
    assert link["delivered"] == link["sent"] - 1  # all but the last frame's, due after the flight's end
    _, again = _fly(tmp_path / "b")
    assert again == seen  # deterministic for a seed


def test_an_arrival_sent_with_the_tick_before_it_flies_the_same_flight_as_its_own_round_trip(tmp_path: Path) -> None:
    """The early arrival (``SPAE``/``SPAC``, sim/world.py) is a fast path of the usual ``SPAT``/``SPAK`` round trip:
    under ``room`` (WiFi latency, jitter, bursts, loss) the same seed flies bit for bit the same flight with it and
    without it, the boards handle every ODOMETRY at the same arrival time, and the daemon's counts always split
    the boards' sockets cleanly."""
    scenario = dataclasses.replace(SCENARIOS["hover"](), duration_s=4.0, faults=())
    runs = []
    for early in (True, False):
        world = World(
            scenario, seed=7, work_dir=tmp_path / str(early), lift_feedforward=True, profile="room",
            early_arrivals=early,
        )  # fmt: skip
        seen: list[tuple[float, int]] = []
        for board in (world.fc1, world.fc2):
            handle: Any = board._on_odometry

            def on_odometry(
                msg: Any, now_s: float, handle: Any = handle, sysid: int = board.system_id, seen: list[Any] = seen
            ) -> None:
                seen.append((now_s, sysid))
                handle(msg, now_s)

            setattr(board, "_on_odometry", on_odometry)  # noqa: B010 (mypy: a method assigned on the instance)
        rec = world.run(None)
        runs.append((world, rec, seen))
    (fast, fast_rec, fast_seen), (slow, slow_rec, slow_seen) = runs
    assert fast.early_sent > 100  # most arrivals went with the tick before them
    assert slow.early_sent == 0
    assert fast.early_split_errors == 0
    assert len(fast_seen) > 200
    assert fast_seen == slow_seen
    assert any(round(t * 1000) % 10 for t, _ in fast_seen)  # off the tick grid: stamped with the arrival time
    assert fast_rec.rows == slow_rec.rows
    assert [e for e in fast_rec.events if "config" not in e[2]] == [e for e in slow_rec.events if "config" not in e[2]]
    assert fast.mocap_link.counters() == slow.mocap_link.counters()
