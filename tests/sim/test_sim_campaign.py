"""Seeded campaigns: N flights in parallel worker processes (and on a real local Dask cluster on loopback), each
seed's flight the same as when it is flown alone, summarised as p50 / p95 / worst against the paper."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sim.campaign import FlightSpec, MetricSummary, fly_seed, parse_seeds, percentile, run_campaign, summarise

pytestmark = [pytest.mark.sim, pytest.mark.slow]
SHORT_S = 1.5  # the daemon's start, its settle and a disarmed second: what the machinery needs, not a flight


def test_seed_ranges() -> None:
    assert parse_seeds("1-3") == [1, 2, 3]
    assert parse_seeds("5, 1-2,2") == [5, 1, 2]
    with pytest.raises(ValueError, match="lower seed first"):
        parse_seeds("9-3")
    with pytest.raises(ValueError, match="N-M"):
        parse_seeds("a-b")


def test_percentiles_and_worst() -> None:
    assert percentile([1.0, 2.0, 3.0, 4.0], 50) == 2.5
    assert percentile([1.0, 2.0, 3.0, 4.0, math.nan], 95) == pytest.approx(3.85)
    m = MetricSummary("t", [3.0, 4.4, 5.5], paper=4.2, worst_is_far_from_paper=True).compute()
    assert m.worst == 5.5  # the farthest from the paper's 4.2 s
    assert m.within_paper == pytest.approx(1 / 3)  # within 25 % of it: 4.4 only
    r = MetricSummary("x", [0.01, 0.09, 0.05], paper=0.074).compute()
    assert r.worst == 0.09
    assert r.within_paper == pytest.approx(2 / 3)


def _spec(tmp_path: Path) -> FlightSpec:
    return FlightSpec(scenario="hover", out_dir=str(tmp_path), duration_s=SHORT_S)


def test_a_local_campaign_flies_each_seed_as_it_flies_alone(tmp_path: Path) -> None:
    summary = run_campaign(_spec(tmp_path / "c"), [1, 2], workers=2, progress=None)
    assert summary.seeds == [1, 2]
    assert (tmp_path / "c" / "campaign.md").read_text().startswith("2 flights of `hover` under `room`")
    assert (tmp_path / "c" / "distributions.png").stat().st_size > 0
    in_campaign = json.loads((tmp_path / "c" / "seed-2" / "report.json").read_text())
    alone = fly_seed(_spec(tmp_path / "alone"), 2)
    for r in (in_campaign, alone):
        r.pop("wall_time_s")
        r.pop("provenance")  # the config hash: ports and paths differ per flight
    assert in_campaign["states"] == alone["states"]
    assert in_campaign["rmse"] == alone["rmse"]
    assert summarise("hover", "room", {2: in_campaign}).metrics[0].name == "forward transition (s)"


def test_a_campaign_on_a_dask_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        summary = run_campaign(_spec(tmp_path), [3, 4], scheduler=cluster.scheduler_address, progress=None)
    assert summary.seeds == [3, 4]
    assert summary.workers.startswith("dask tcp://127.0.0.1:")
    assert (tmp_path / "seed-3" / "report.json").exists()
    assert (tmp_path / "seed-4" / "report.json").exists()
