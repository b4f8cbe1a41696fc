"""``spero-onboard sim``: the daemon, unchanged, flies a scenario against the SIL plant (SPEC section 9)."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path

from sim.profiles import DEFAULT_PROFILE, PROFILES
from sim.progress import FlightProgress
from sim.scenarios import SCENARIOS, FaultSpec, Scenario


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        default="bidirectional",
        choices=sorted(SCENARIOS),
        help="what to fly (default: bidirectional, the paper's flight)",
    )
    parser.add_argument("--seed", type=int, default=1, help="noise and fault seed (same seed, same flight)")
    parser.add_argument(
        "--seeds",
        default=None,
        metavar="RANGE",
        help="a campaign: fly every seed of RANGE (e.g. 1-20, or 1,4,7-9) in parallel and write p50 / p95 / worst "
        "per metric against the paper (OUT/campaign.md, campaign.json, distributions.png; each seed in OUT/seed-N)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, help="campaign: local worker processes (default: the CPU count)"
    )
    parser.add_argument(
        "--traces",
        action="store_true",
        help="campaign: write every seed's trace.json (default: only the failed seeds'; a seed flies again alone)",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="campaign: run the flights on this Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of local processes",
    )
    parser.add_argument(
        "--outage",
        choices=("paced", "charged"),
        default="paced",
        help="while no daemon answers (crash, hang, restart): paced = simulated time runs at real-time pace "
        "(default, SPEC section 6); charged = each restart costs a stated budget of simulated time and the sim "
        "waits for the new daemon without pacing (deterministic; sim/supervisor.py RestartBudget)",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="pace simulated time on the wall clock (outside tools can connect); default lockstep",
    )
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME[@T]",
        help="inject a fault by name, optionally at T seconds (repeatable)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write report.json, flight.tlog and plots here (default: out/SCENARIO for a flight, "
        "out/campaign-SCENARIO for a campaign, under the working directory)",
    )
    parser.add_argument(
        "--no-compare",
        action="store_true",
        help="skip the second run without the lift feedforward (faster; its report fields are null)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    parser.add_argument(
        "--profile",
        default=None,
        choices=sorted(PROFILES),
        help=f"the world flown: room (the default, {DEFAULT_PROFILE!r} unless the scenario names its own: the rig's "
        "turbulence, CG offset, motor mismatch, rotor ripple, battery sag, mocap over WiFi) or ideal (none of "
        "them); see sim/profiles.py",
    )
    parser.add_argument(
        "--command-delay-ticks",
        type=int,
        choices=(0, 1),
        default=1,
        help="lockstep: a daemon command computed at t acts from t + 1 tick (1, default: pipelined, as on the "
        "rig) or over the same tick (0: sequential, slower)",
    )


def output_dir(args: argparse.Namespace) -> Path:
    """Where a run writes: ``--out``, else ``out/<scenario>`` for a flight and ``out/campaign-<scenario>`` for a
    campaign (so that flying another scenario or a campaign never writes over the paper flight's outputs)."""
    if args.out is not None:
        return Path(args.out)
    return Path("out") / (f"campaign-{args.scenario}" if args.seeds is not None else args.scenario)


def parse_fault(text: str) -> FaultSpec:
    from sim.faults import FAULTS

    name, _, at = text.partition("@")
    if name not in FAULTS:
        raise SystemExit(f"spero-onboard sim: unknown fault {name!r}; known: {', '.join(sorted(FAULTS))}")
    try:
        t_s = float(at) if at else 30.0
    except ValueError:
        raise SystemExit(f"spero-onboard sim: --fault {text!r}: the time after @ must be seconds") from None
    return FaultSpec(name, t_s)


@contextlib.contextmanager
def _progress(args: argparse.Namespace, scenario: Scenario, label: str) -> Iterator[FlightProgress | None]:
    if args.quiet:
        yield None
        return
    from sim.progress import flight_progress

    with flight_progress(scenario.duration_s, sys.stderr, label) as bar:
        yield bar


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    # unwind (the runner's finally stops the daemon it started) instead of dying with the child left behind
    raise SystemExit(128 + signum)


def run(args: argparse.Namespace) -> int:
    import signal

    previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        return _run(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_campaign(args: argparse.Namespace, extra: tuple[FaultSpec, ...]) -> int:
    from sim.campaign import FlightSpec, parse_seeds, run_campaign, table_markdown

    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise SystemExit(f"spero-onboard sim: {exc}") from None
    if args.realtime:
        raise SystemExit("spero-onboard sim: --seeds flies in lockstep; --realtime is for one flight")
    out = output_dir(args)
    spec = FlightSpec(
        scenario=args.scenario,
        out_dir=str(out),
        profile=args.profile,
        outage=args.outage,
        command_delay_ticks=args.command_delay_ticks,
        faults=tuple((f.name, f.t_s) for f in extra),
        traces=args.traces,
    )
    summary = run_campaign(
        spec, seeds, workers=args.workers, scheduler=args.scheduler, progress=None if args.quiet else sys.stderr
    )
    print(table_markdown(summary))
    print(f"\n{len(seeds)} flights in {summary.wall_time_s:.1f} s wall ({summary.workers}); outputs in {out}")
    return 0 if len(summary.passed) == len(summary.seeds) else 1


def _run(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from functools import partial

    from sim.plots import write_plots
    from sim.report import build_report, format_table
    from sim.world import run_scenario

    scenario: Scenario = SCENARIOS[args.scenario]()
    extra = tuple(parse_fault(f) for f in args.fault)
    if args.seeds is not None:
        return _run_campaign(args, extra)
    if extra:
        scenario = replace(scenario, faults=scenario.faults + extra)
    out = output_dir(args)
    out.mkdir(parents=True, exist_ok=True)
    fly = partial(
        run_scenario,
        scenario,
        seed=args.seed,
        realtime=args.realtime,
        command_delay_ticks=args.command_delay_ticks,
        profile=args.profile,
        outage=args.outage,
    )
    with _progress(args, scenario, "flight") as progress:
        rec, info = fly(out_dir=out, lift_feedforward=True, progress=progress)
    no_ff = None
    if not args.no_compare and scenario.name == "bidirectional" and not extra:
        with _progress(args, scenario, "same seed, lift feedforward off") as progress:
            no_ff, _ = fly(out_dir=None, lift_feedforward=False, progress=progress)
    report = build_report(rec, scenario, sim_time_s=info.sim_time_s, no_ff=no_ff, versions=info.versions)
    print()
    print(format_table(report))
    (out / "report.json").write_text(json.dumps(report, indent=2))
    rec.save_trace(out / "trace.json")
    written = [out / "report.json", out / "trace.json", *info.files]
    written += write_plots(rec, out)
    print("\noutputs:")
    for p in written:
        print(f"  {p}")
    return 0 if report["passed"] else 1
