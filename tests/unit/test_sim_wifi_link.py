"""The room profile's mocap link: latency within its stated range, one queue (no overtaking), about 1 % loss,
frames held back and delivered two at once, outages with gaps, and the same seed gives the same link."""

from __future__ import annotations

import itertools

import pytest

from sim.mocap_link import IdealMocapLink
from sim.wifi_link import WifiLinkConfig, WifiMocapLink

pytestmark = pytest.mark.unit


def _fly(link: WifiMocapLink | IdealMocapLink, seconds: float = 200.0) -> list[tuple[float, float, bytes]]:
    """(capture time, arrival time, datagram) of every delivered datagram, one frame every 10 ms."""
    sent: dict[bytes, float] = {}
    out = []
    for k in range(round(seconds * 100)):
        t = k * 0.01
        d = k.to_bytes(4, "little")
        sent[d] = t
        link.send(t, [d])
        out += [(sent[dd], ta, dd) for ta, dd in link.arrivals_until(t)]
    return out


def test_latency_order_loss_bursts_and_outages() -> None:
    cfg = WifiLinkConfig()
    link = WifiMocapLink(cfg, seed=4)
    got = _fly(link)
    c = link.counters()
    lat = [ta - tc for tc, ta, _ in got]
    assert min(lat) >= cfg.latency_min_s - 1e-9
    # a held frame waits for the next one (10 ms later); outages' buffers arrive when they end
    assert sorted(lat)[len(lat) // 2] < cfg.latency_max_s
    arrivals = [ta for _, ta, _ in got]
    assert arrivals == sorted(arrivals)  # one queue: nothing overtakes
    assert [tc for tc, _, _ in got] == sorted(tc for tc, _, _ in got)  # sent order kept
    assert 0.005 < c["lost_random"] / c["sent"] < 0.02  # about 1 %
    assert c["bursts"] > 0
    assert any(a == b for a, b in itertools.pairwise(arrivals))
    assert c["outages"] >= 3
    gaps = [b - a for a, b in itertools.pairwise(arrivals)]
    assert max(gaps) >= cfg.outage_min_s  # an outage shows as a gap
    assert max(gaps) <= cfg.outage_max_s + cfg.latency_max_s + 0.01
    in_flight = c["sent"] - c["delivered"] - c["dropped"]  # still queued, held or buffered at the end
    assert 0 <= in_flight <= cfg.outage_buffer_datagrams + 3


def test_same_seed_same_link_another_seed_differs() -> None:
    a, b, c = (_fly(WifiMocapLink(seed=s), 30.0) for s in (1, 1, 2))
    assert a == b
    assert a != c


def test_the_ideal_link_delivers_everything_at_capture() -> None:
    got = _fly(IdealMocapLink(), 5.0)
    assert all(tc == ta for tc, ta, _ in got)
    assert len(got) == 500


def test_bad_config_is_refused_with_its_field() -> None:
    with pytest.raises(ValueError, match="loss_probability"):
        WifiMocapLink(WifiLinkConfig(loss_probability=1.5))
