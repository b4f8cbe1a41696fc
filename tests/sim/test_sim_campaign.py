"""Seeded campaigns: N flights in parallel worker processes (and on a real local Dask cluster on loopback), each
seed's flight the same as when it is flown alone, summarised as p50 / p95 / worst against the paper."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from sim.campaign import (
    FlightSpec,
    MetricSummary,
    core_pairs,
    fly_seed,
    keeps_trace,
    parse_seeds,
    percentile,
    run_campaign,
    summarise,
    table_markdown,
)
from sim.record import SimRecord
from sim.report import PAPER_BACKWARD_S, PAPER_FORWARD_S, PAPER_RMSE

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


def test_core_pairs() -> None:
    assert core_pairs([0, 1], 1) == [(0, 1)]
    assert core_pairs([0, 1], 2) == []  # two flights on two cores share them
    assert core_pairs([2, 3, 5, 7, 8], 2) == [(2, 3), (5, 7)]
    assert core_pairs([0], 1) == []


@pytest.mark.parametrize("workers", [1, 2])
def test_a_local_campaign_flies_each_seed_as_it_flies_alone(tmp_path: Path, workers: int, all_cores: set[int]) -> None:
    """With one worker on this >= 2-core machine its flights get two cores of their own (both processes poll);
    with two they share the cores: the same flights either way (``all_cores``: the machine's cores, not an xdist
    worker's share)."""
    summary = run_campaign(_spec(tmp_path / "c"), [1, 2], workers=workers, progress=None)
    pairs = core_pairs(sorted(all_cores), workers)
    assert (", each flight's runner and daemon on cores of their own" in summary.workers) == bool(pairs)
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
    # the machinery's short flight never reaches VTOL, so every seed failed: each kept its trace
    assert not in_campaign["passed"]
    assert SimRecord.load_trace(tmp_path / "c" / "seed-2" / "trace.json").rows
    assert summarise("hover", "room", {2: in_campaign}).metrics[0].name == "forward transition (s)"


def test_only_the_failed_seeds_keep_their_traces_unless_asked() -> None:
    spec = FlightSpec(scenario="hover", out_dir="unused")
    assert not keeps_trace(spec, {"passed": True})  # one `spero-onboard sim --seed N` away
    assert keeps_trace(spec, {"passed": False})
    every = FlightSpec(scenario="hover", out_dir="unused", traces=True)
    assert keeps_trace(every, {"passed": True})
    assert keeps_trace(every, {"passed": False})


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


def _good_report() -> dict[str, object]:
    """A seed's report as summarise reads it: a flight that passed with every figure within the paper's."""
    half = {k: v / 2 for k, v in PAPER_RMSE.items()}
    return {
        "passed": True,
        "expectations": [],
        "transitions": {"forward_s": PAPER_FORWARD_S, "backward_s": PAPER_BACKWARD_S},
        "paper_rmse": half,
        "rmse_by_phase": {"b_vtol": half},
    }


def test_a_seed_whose_flight_raised_counts_as_nan_in_every_metric() -> None:
    """An errored seed is a failed flight and no flight within the paper: the fractions are of every seed
    flown, not of the flights that survived."""
    s = summarise("hover", "room", {1: _good_report()}, errors={2: "RuntimeError: the daemon never answered"})
    assert s.seeds == [1, 2]
    assert s.passed == [1]
    assert s.failed == {2: ["RuntimeError: the daemon never answered"]}
    assert s.fraction_passed == 0.5
    for m in s.metrics:
        assert len(m.values) == 2, m.name
        assert math.isnan(m.values[1]), m.name
        if m.paper is not None:
            assert m.within_paper == 0.5, m.name  # seed 1 within, seed 2 not
    assert "1 passed (50%)" in table_markdown(s)


def test_a_campaign_whose_flights_all_raise_has_every_seed_nan_and_none_within_the_paper(tmp_path: Path) -> None:
    """The campaign itself (worker processes, the errors they send back): a scenario no worker knows."""
    spec = FlightSpec(scenario="no-such-scenario", out_dir=str(tmp_path), profile="room")
    summary = run_campaign(spec, [1, 2], workers=1, progress=None)
    assert summary.seeds == [1, 2]
    assert summary.passed == []
    assert set(summary.failed) == {1, 2}
    assert all("KeyError" in summary.failed[s][0] for s in (1, 2))
    for m in summary.metrics:
        assert len(m.values) == 2, m.name
        assert all(math.isnan(v) for v in m.values), m.name
        assert m.within_paper in (None, 0.0), m.name
    assert any(m.within_paper == 0.0 for m in summary.metrics)
    saved = json.loads((tmp_path / "campaign.json").read_text())
    assert saved["fraction_passed"] == 0.0
    assert all(len(m["values"]) == 2 for m in saved["metrics"])
