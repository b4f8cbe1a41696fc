"""Seeded campaigns: N flights of one scenario, in parallel, summarised as p50 / p95 / worst against the paper.

``spero-onboard sim --seeds 1-20`` (sim/cli.py) flies each seed exactly as ``spero-onboard sim --seed N``
would (same world, same scenario, same settings: a seed's flight is reproducible alone), in local worker
processes by default (``--workers``, default the CPU count; a worker with two cores of its own pins its
flight's runner and daemon to them: ``core_pairs``), or on an existing Dask cluster
(``--scheduler tcp://HOST:PORT``: ``dask.distributed``; every worker starts its own daemon on its own
loopback ports, so the workers must run on machines that have this package installed). Each flight's
``report.json`` goes to ``OUT/seed-N/``, and its ``trace.json`` (10 MB and ~0.6 s of a worker's CPU for the
paper's flight) when the flight failed or ``--traces`` asks for every seed's (a passing seed's trace is one
``spero-onboard sim --seed N --out DIR`` away); the summary to ``OUT/campaign.json``,
``OUT/campaign.md`` (the table) and ``OUT/distributions.png`` (one panel per metric).

Metrics: the transition times and, per phase (a)-(f) of the paper's error figure, the RMSE of each pose
error (sim/report.py ``rmse_by_phase``); the paper's figures stand beside the phase they were measured
over ((b) for the verdict, (a)+(b) as the paper's text names them). "worst" is the largest value (for the
transition times: the one farthest from the paper's).
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

from sim.report import PAPER_BACKWARD_S, PAPER_FORWARD_S, PAPER_RMSE, PHASES


def parse_seeds(text: str) -> list[int]:
    """ "1-50", "3", "1,4,7-9" -> the seeds, in order, each once. Raises ValueError with the fix."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"--seeds {text!r}: write seeds as N, N-M or a comma list of those (e.g. 1-20)") from None
        if b < a:
            raise ValueError(f"--seeds {text!r}: {part} counts down; write the lower seed first")
        seeds.extend(s for s in range(a, b + 1) if s not in seeds)
    if not seeds:
        raise ValueError(f"--seeds {text!r}: no seeds")
    return seeds


@dataclass(frozen=True, slots=True)
class FlightSpec:
    """Everything a worker needs to fly one seed (picklable: plain values only)."""

    scenario: str
    out_dir: str
    profile: str | None = None  # None: the scenario's own, else sim/profiles.py DEFAULT_PROFILE
    outage: str = "paced"
    command_delay_ticks: int = 1
    faults: tuple[tuple[str, float], ...] = ()
    pin_cpus: bool = True  # local workers: two cores of their own for each flight where there are (core_pairs)
    duration_s: float | None = None  # None: the scenario's own (tests fly the machinery on a short flight)
    traces: bool = False  # every seed's trace.json; False: only the failed seeds' (the flight is reproducible alone)


def fly_seed(spec: FlightSpec, seed: int) -> dict[str, Any]:
    """One seed's flight (in a worker process): its report, also written to ``out_dir/seed-N/``."""
    from dataclasses import replace

    from sim.report import build_report
    from sim.scenarios import SCENARIOS, FaultSpec
    from sim.world import run_scenario

    scenario = SCENARIOS[spec.scenario]()
    if spec.faults:
        scenario = replace(scenario, faults=scenario.faults + tuple(FaultSpec(n, t) for n, t in spec.faults))
    if spec.duration_s is not None:
        scenario = replace(scenario, duration_s=spec.duration_s)
    out = Path(spec.out_dir) / f"seed-{seed}"
    out.mkdir(parents=True, exist_ok=True)
    rec, info = run_scenario(
        scenario,
        seed=seed,
        realtime=False,
        out_dir=None,
        lift_feedforward=True,
        progress=None,
        command_delay_ticks=spec.command_delay_ticks,
        profile=spec.profile,
        outage=spec.outage,
        pin_cpus=False,  # a flight never takes cores of its own choosing: the worker's pair, if it has one
        cpus=_WORKER_CPUS,
    )
    report = build_report(rec, scenario, sim_time_s=info.sim_time_s, no_ff=None, versions=info.versions)
    (out / "report.json").write_text(json.dumps(report, indent=2))
    if keeps_trace(spec, report):
        rec.save_trace(out / "trace.json")
    return report


def keeps_trace(spec: FlightSpec, report: Mapping[str, Any]) -> bool:
    """Whether a seed's ``trace.json`` is written: every seed's with ``traces``, else a failed flight's only."""
    return spec.traces or not report["passed"]


def percentile(values: Sequence[float], q: float) -> float:
    """Linear-interpolated percentile (numpy's default method) of the finite values; NaN if none."""
    v = sorted(x for x in values if math.isfinite(x))
    if not v:
        return math.nan
    pos = (len(v) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (pos - lo)


@dataclass
class MetricSummary:
    name: str
    values: list[float]
    paper: float | None = None
    worst_is_far_from_paper: bool = False
    p50: float = math.nan
    p95: float = math.nan
    worst: float = math.nan
    within_paper: float | None = None  # fraction of flights no worse than the paper's figure

    def compute(self) -> MetricSummary:
        v = [x for x in self.values if math.isfinite(x)]
        self.p50 = percentile(v, 50)
        self.p95 = percentile(v, 95)
        if v:
            if self.worst_is_far_from_paper and self.paper is not None:
                paper = self.paper
                self.worst = max(v, key=lambda x: abs(x - paper))
            else:
                self.worst = max(v)
        if self.paper is not None and self.values:
            if self.worst_is_far_from_paper:
                ok = [math.isfinite(x) and abs(x - self.paper) <= 0.25 * self.paper for x in self.values]
            else:
                ok = [math.isfinite(x) and x <= self.paper for x in self.values]
            self.within_paper = sum(ok) / len(self.values)
        return self


@dataclass
class CampaignSummary:
    scenario: str
    profile: str
    seeds: list[int]
    passed: list[int] = field(default_factory=list)
    failed: dict[int, list[str]] = field(default_factory=dict)
    metrics: list[MetricSummary] = field(default_factory=list)
    wall_time_s: float = 0.0
    workers: str = ""

    @property
    def fraction_passed(self) -> float:
        return len(self.passed) / len(self.seeds) if self.seeds else 0.0


def summarise(
    scenario: str, profile: str, reports: dict[int, dict[str, Any]], errors: Mapping[int, str] | None = None
) -> CampaignSummary:
    """The campaign's table from each seed's report; a seed in ``errors`` (its flight raised: the text) failed,
    and counts in every metric as NaN, so that no fraction is one of the surviving flights only."""
    errors = errors or {}
    seeds = sorted(set(reports) | set(errors))
    out = CampaignSummary(scenario=scenario, profile=profile, seeds=seeds)
    for s in seeds:
        if s in errors:
            out.failed[s] = [errors[s]]
            continue
        r = reports[s]
        if r.get("passed"):
            out.passed.append(s)
        else:
            out.failed[s] = [e["name"] for e in r.get("expectations", []) if not e["passed"]]

    def col(get: Callable[[dict[str, Any]], Any]) -> list[float]:
        vals: list[float] = []
        for s in seeds:
            try:
                v = None if s in errors else get(reports[s])
            except (KeyError, TypeError):
                v = None
            vals.append(math.nan if v is None else float(v))
        return vals

    out.metrics.append(
        MetricSummary("forward transition (s)", col(lambda r: r["transitions"]["forward_s"]), PAPER_FORWARD_S, True)
    )
    out.metrics.append(
        MetricSummary("backward transition (s)", col(lambda r: r["transitions"]["backward_s"]), PAPER_BACKWARD_S, True)
    )
    for k, paper in PAPER_RMSE.items():
        out.metrics.append(
            MetricSummary(f"(a)+(b) RMSE {k}", col(lambda r, k=k: r["paper_rmse"][k]), paper)  # type: ignore[misc]
        )
    for ph in PHASES:
        for k, paper in PAPER_RMSE.items():
            pp = paper if ph == "b_vtol" else None  # the verdict's comparison (sim/report.py COMPARED_PHASES)
            out.metrics.append(
                MetricSummary(
                    f"({ph[0]}) {ph[2:].replace('_', ' ')} RMSE {k}",
                    col(lambda r, ph=ph, k=k: r["rmse_by_phase"][ph][k]),  # type: ignore[misc]
                    pp,
                )
            )
    for m in out.metrics:
        m.compute()
    return out


def _fmt(v: float | None, digits: int = 4) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def table_markdown(summary: CampaignSummary) -> str:
    n = len(summary.seeds)
    lines = [
        f"{n} flights of `{summary.scenario}` under `{summary.profile}`, seeds "
        f"{summary.seeds[0]}-{summary.seeds[-1]}: {len(summary.passed)} passed ({summary.fraction_passed:.0%})",
        "",
        "| metric | p50 | p95 | worst | paper | no worse than the paper |",
        "|---|---|---|---|---|---|",
    ]
    for m in summary.metrics:
        within = "—" if m.within_paper is None else f"{m.within_paper:.0%}"
        paper = "—" if m.paper is None else f"{m.paper:g}"
        lines.append(f"| {m.name} | {_fmt(m.p50)} | {_fmt(m.p95)} | {_fmt(m.worst)} | {paper} | {within} |")
    if summary.failed:
        lines.append("")
        lines.append("Failed flights: " + "; ".join(f"seed {s}: {', '.join(f)}" for s, f in summary.failed.items()))
    return "\n".join(lines)


def write_distributions(summary: CampaignSummary, path: Path) -> Path:
    """One panel per metric: each flight's value (a strip) over a histogram, the paper's figure as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [m for m in summary.metrics if any(math.isfinite(v) for v in m.values)]
    cols = 6
    rows = max(1, math.ceil(len(shown) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.2 * rows), squeeze=False)
    for ax, m in zip((a for row in axes for a in row), shown, strict=False):
        v = [x for x in m.values if math.isfinite(x)]
        ax.hist(v, bins=min(20, max(5, len(v))), color="#7aa6d6")
        if m.paper is not None:
            ax.axvline(m.paper, color="r", lw=1.2, label="paper")
        ax.axvline(m.p95, color="0.3", ls="--", lw=0.8)
        ax.set_title(m.name, fontsize=7)
        ax.tick_params(labelsize=6)
    for ax in [a for row in axes for a in row][len(shown) :]:
        ax.axis("off")
    fig.suptitle(f"{summary.scenario} under {summary.profile}: {len(summary.seeds)} seeds (red: paper, dashed: p95)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_WORKER_CPUS: tuple[int, int] | None = None  # a local worker's (runner, daemon) cores, when it has two of its own


def _take_cores(slots: Any) -> None:
    """A local worker's initializer: the next pair of cores from ``slots`` (see ``core_pairs``)."""
    global _WORKER_CPUS  # noqa: PLW0603 - one value per worker process, set once before its first flight
    pair = slots.get()
    _WORKER_CPUS = (int(pair[0]), int(pair[1]))


def core_pairs(cores: Sequence[int], workers: int) -> list[tuple[int, int]]:
    """Two cores of its own for each worker's flight (the runner's, the daemon's: each polls for the other as a
    lone ``spero-onboard sim`` does, so no tick waits for a scheduler wake-up), when the machine has them; else
    none, and the flights share every core."""
    if workers < 1 or len(cores) < 2 * workers:
        return []
    return [(cores[2 * i], cores[2 * i + 1]) for i in range(workers)]


def _local_results(
    spec: FlightSpec, seeds: Sequence[int], workers: int, pairs: Sequence[tuple[int, int]] = ()
) -> Iterable[tuple[int, dict[str, Any] | BaseException]]:
    import multiprocessing

    if pairs:
        slots = multiprocessing.get_context().Queue()
        for pair in pairs:
            slots.put(pair)
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_take_cores, initargs=(slots,))
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
    try:
        futures = {pool.submit(fly_seed, spec, s): s for s in seeds}
        for fut in as_completed(futures):
            exc = fut.exception()
            yield futures[fut], exc if exc is not None else fut.result()
    finally:  # stopped early (Ctrl-C, SIGTERM): the flights not started yet are not started
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_results(
    spec: FlightSpec, seeds: Sequence[int], scheduler: str
) -> Iterable[tuple[int, dict[str, Any] | BaseException]]:
    from distributed import Client
    from distributed import as_completed as dask_completed

    with Client(scheduler) as client:  # type: ignore[no-untyped-call]  # distributed is not typed
        futures = {client.submit(fly_seed, spec, s, pure=False, key=f"spero-sim-seed-{s}"): s for s in seeds}
        for fut in dask_completed(list(futures)):  # type: ignore[no-untyped-call]
            exc = fut.exception()
            yield futures[fut], exc if exc is not None else fut.result()


def run_campaign(
    spec: FlightSpec,
    seeds: Sequence[int],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: IO[str] | None = sys.stderr,
) -> CampaignSummary:
    import time

    from sim.progress import campaign_progress

    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_workers = min(workers or os.cpu_count() or 1, len(seeds))
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pairs = core_pairs(cores, n_workers) if spec.pin_cpus and not scheduler else []
    results = _dask_results(spec, seeds, scheduler) if scheduler else _local_results(spec, seeds, n_workers, pairs)
    reports: dict[int, dict[str, Any]] = {}
    errors: dict[int, str] = {}
    wall0 = time.perf_counter()
    stream = progress if progress is not None else open(os.devnull, "w")  # noqa: SIM115 - closed below
    try:
        with campaign_progress(len(seeds), stream, f"{spec.scenario} x{len(seeds)}") as bar:
            for seed, result in results:
                if isinstance(result, BaseException):
                    errors[seed] = f"{type(result).__name__}: {result}"
                    text = f"seed {seed}: error {errors[seed][:80]}"
                else:
                    reports[seed] = result
                    text = f"seed {seed}: {'PASSED' if result['passed'] else 'FAILED'}"
                bar.update(len(reports) + len(errors), sum(1 for r in reports.values() if r["passed"]), text)
    finally:
        if progress is None:
            stream.close()
    from sim.profiles import DEFAULT_PROFILE
    from sim.scenarios import SCENARIOS

    profile = spec.profile or SCENARIOS[spec.scenario]().profile or DEFAULT_PROFILE
    summary = summarise(spec.scenario, profile, reports, errors)
    summary.wall_time_s = round(time.perf_counter() - wall0, 2)
    summary.workers = f"dask {scheduler}" if scheduler else f"{n_workers} local processes"
    if pairs:
        summary.workers += ", each flight's runner and daemon on cores of their own " + ", ".join(map(str, pairs))
    data = {
        "scenario": summary.scenario,
        "profile": summary.profile,
        "seeds": summary.seeds,
        "passed": summary.passed,
        "fraction_passed": summary.fraction_passed,
        "failed": {str(k): v for k, v in summary.failed.items()},
        "wall_time_s": summary.wall_time_s,
        "workers": summary.workers,
        "spec": asdict(spec),
        "metrics": [
            {k: getattr(m, k) for k in ("name", "p50", "p95", "worst", "paper", "within_paper", "values")}
            for m in summary.metrics
        ],
    }
    (out / "campaign.json").write_text(json.dumps(data, indent=1, allow_nan=True))
    (out / "campaign.md").write_text(table_markdown(summary) + "\n")
    if reports:
        write_distributions(summary, out / "distributions.png")
    return summary
