"""Mocap as it reaches the Pi over WiFi: latency with jitter, two frames in one burst, loss and outages.

``WifiMocapLink`` implements ``sim.mocap_link.MocapLink`` for the ``room`` profile (sim/profiles.py). Per
frame (the datagrams the Vicon PC sends at one capture time), seeded:

- an outage (a Poisson process, ``outage_rate_per_s``; each lasts ``outage_min_s``..``outage_max_s``,
  uniform) delivers nothing while it lasts; the last ``outage_buffer_datagrams`` sent during it wait in the
  access point and arrive together when it ends, the rest are lost;
- otherwise each datagram is lost with ``loss_probability``;
- the survivors' capture-to-arrival latency is triangular on [``latency_min_s``, ``latency_max_s``] with
  its mode at ``latency_mode_s``;
- with ``burst_probability`` a frame is held back and arrives together with the next delivered frame (the
  "two frames in one datagram burst" a WiFi station's power save or aggregation gives);
- one link, one queue: a datagram never overtakes an earlier one (arrival times never decrease).

Pure: time is passed in; the runner owns the socket.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from sim.mocap_link import pop_arrivals


@dataclass(frozen=True, slots=True)
class WifiLinkConfig:
    # Capture-to-arrival latency: Vicon Tracker's own processing plus the WiFi hop to the Pi. Assumption
    # (issue 18: 8-20 ms with jitter); Vicon states a few ms of system latency for Tracker, the rest is the
    # 802.11 hop with retries. Triangular so the spread is bounded and the mode sits near the floor.
    latency_min_s: float = 0.008
    latency_mode_s: float = 0.010
    latency_max_s: float = 0.020
    # A frame held back and delivered with the next one (assumption: 1 frame in 20).
    burst_probability: float = 0.05
    # Independent loss per datagram (issue 18: about 1 %).
    loss_probability: float = 0.01
    # Occasional outages of 50-200 ms (issue 18), on average one every 20 s (assumption).
    outage_rate_per_s: float = 0.05
    outage_min_s: float = 0.05
    outage_max_s: float = 0.20
    # Datagrams an access point keeps through an outage and delivers at its end (assumption: 5, about 50 ms
    # of 100 Hz frames; the older ones are lost).
    outage_buffer_datagrams: int = 5

    def validate(self) -> None:
        if not 0.0 <= self.latency_min_s <= self.latency_mode_s <= self.latency_max_s:
            raise ValueError(
                "WifiLinkConfig: need 0 <= latency_min_s <= latency_mode_s <= latency_max_s, got "
                f"{self.latency_min_s}, {self.latency_mode_s}, {self.latency_max_s}"
            )
        for name in ("burst_probability", "loss_probability"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"WifiLinkConfig.{name} must be in [0, 1), got {v!r}")
        if not (self.outage_rate_per_s >= 0.0 and math.isfinite(self.outage_rate_per_s)):
            raise ValueError(f"WifiLinkConfig.outage_rate_per_s must be >= 0, got {self.outage_rate_per_s!r}")
        if not 0.0 < self.outage_min_s <= self.outage_max_s:
            raise ValueError("WifiLinkConfig: need 0 < outage_min_s <= outage_max_s")
        if self.outage_buffer_datagrams < 0:
            raise ValueError("WifiLinkConfig.outage_buffer_datagrams must be >= 0")


class WifiMocapLink:
    """The ``room`` profile's mocap link; see the module docstring."""

    def __init__(self, cfg: WifiLinkConfig | None = None, seed: int = 0) -> None:
        cfg = cfg if cfg is not None else WifiLinkConfig()
        cfg.validate()
        self.cfg = cfg
        self._rng = random.Random(f"wifi-link-{seed}")
        self._queue: deque[tuple[float, bytes]] = deque()
        self._held: list[bytes] = []  # a burst: datagrams waiting for the next delivered frame
        self._outage_buffer: deque[bytes] = deque()
        self._buffer_release_s = 0.0  # the end of the outage whose datagrams the buffer holds
        self._last_arrival_s = -math.inf
        self._outage: tuple[float, float] | None = None  # [start, end) of the current or next outage
        self._next_outage_from_s = 0.0
        self._counters = {
            "sent": 0,
            "delivered": 0,
            "dropped": 0,
            "lost_random": 0,
            "lost_outage": 0,
            "bursts": 0,
            "outages": 0,
        }
        self.max_latency_s = 0.0

    def _outage_at(self, t: float) -> tuple[float, float] | None:
        """The outage covering ``t``, drawing the next ones as time passes (``t`` non-decreasing)."""
        cfg = self.cfg
        if cfg.outage_rate_per_s <= 0.0:
            return None
        while self._outage is None or self._outage[1] <= t:
            if self._outage is not None:
                self._next_outage_from_s = self._outage[1]
            start = self._next_outage_from_s + self._rng.expovariate(cfg.outage_rate_per_s)
            self._outage = (start, start + self._rng.uniform(cfg.outage_min_s, cfg.outage_max_s))
            self._counters["outages"] += 1
        return self._outage if self._outage[0] <= t else None

    def _arrive(self, t_arrival: float, datagrams: Sequence[bytes]) -> None:
        t = t_arrival if t_arrival > self._last_arrival_s else self._last_arrival_s
        self._last_arrival_s = t
        for d in datagrams:
            self._queue.append((t, d))

    def send(self, t_capture_s: float, datagrams: Sequence[bytes]) -> None:
        cfg = self.cfg
        rng = self._rng
        c = self._counters
        c["sent"] += len(datagrams)
        outage = self._outage_at(t_capture_s)
        if outage is not None:
            self._buffer_release_s = outage[1]
            buf = self._outage_buffer
            for d in datagrams:
                buf.append(d)
                if len(buf) > cfg.outage_buffer_datagrams:
                    buf.popleft()
                    c["lost_outage"] += 1
                    c["dropped"] += 1
            return
        if self._outage_buffer:  # the outage is over: what the access point kept arrives at once
            release = self._buffer_release_s + cfg.latency_min_s
            if self._held:  # a frame held back before the outage goes first: one queue, no overtaking
                self._arrive(release, self._held)
                self._held = []
            self._arrive(release, list(self._outage_buffer))
            self._outage_buffer.clear()
        kept = []
        for d in datagrams:
            if rng.random() < cfg.loss_probability:
                c["lost_random"] += 1
                c["dropped"] += 1
            else:
                kept.append(d)
        # draws in a fixed order whatever the outcome, so one change does not shift every later draw
        latency = rng.triangular(cfg.latency_min_s, cfg.latency_max_s, cfg.latency_mode_s)
        hold = rng.random() < cfg.burst_probability
        if not kept:
            return
        if hold and not self._held:
            self._held = kept
            c["bursts"] += 1
            return
        arrival = t_capture_s + latency
        if self._held:
            self._arrive(arrival, self._held)
            self._held = []
        self._arrive(arrival, kept)
        lat = self._last_arrival_s - t_capture_s
        self.max_latency_s = max(self.max_latency_s, lat)

    def arrivals_until(self, t_s: float) -> list[tuple[float, bytes]]:
        return pop_arrivals(self._queue, self._counters, t_s)

    def counters(self) -> Mapping[str, int]:
        return dict(self._counters)
