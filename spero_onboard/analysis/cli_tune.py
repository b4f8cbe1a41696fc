"""``spero-onboard gains tune``: the paper's J = IAE + lambda·∫u^2 optimisation (analysis/tune.py).

Examples::

    spero-onboard gains tune                                   # yaw cascaded, sampled as the daemon flies
    spero-onboard gains tune --model continuous --lambda 1e-3  # the paper's setting
    spero-onboard gains tune --arch single --case II --loop altitude

The progress bar goes to stderr; the result (gains, J, IAE, ∫u^2, both stability checks and a line
to paste into spero_onboard/control/gains.py) to stdout.
"""

from __future__ import annotations

import argparse
import sys

from spero_onboard.analysis.tune import Problem, format_gains, tune
from spero_onboard.control.stability import StabilityTarget, check_loop
from spero_onboard.errors import ConfigError, StabilityError

DEFAULT_GLOBAL_GENERATIONS_SAMPLED = 30


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--arch", choices=("cascaded", "single"), default="cascaded", help="architecture")
    parser.add_argument("--loop", choices=("yaw", "altitude"), default="yaw", help="eta = I_body or m")
    parser.add_argument("--case", choices=("I", "II"), default="I", help="I: constant rotor speed; II: constant accel")
    parser.add_argument(
        "--model",
        choices=("sampled", "continuous"),
        default="sampled",
        help="sampled at the loop rate with delay and lag (what the daemon flies) or continuous (the paper)",
    )
    parser.add_argument(
        "--config", metavar="PATH", help="take loop_hz, delay, lag, the stability target and physics from it"
    )
    parser.add_argument("--rate-hz", type=float, help="loop rate (default: config or 100)")
    parser.add_argument("--delay-ticks", type=int, help="command delay in ticks (default: config or 1)")
    parser.add_argument("--lag-s", type=float, help="actuator time constant (default: config or 0.04)")
    parser.add_argument(
        "--min-decay", type=float, metavar="PER_S", help="sampled target: every mode decays >= this (1/s; default 2)"
    )
    parser.add_argument("--min-damping", type=float, help="sampled target: every mode's damping >= this (default 0.1)")
    parser.add_argument(
        "--lambda", dest="lam", type=float, help="effort weight (default 0.1 yaw, scaled by (I_body/m)^2 altitude)"
    )
    parser.add_argument("--horizon-s", type=float, default=1.0, help="cost horizon after the step (paper: 1 s)")
    parser.add_argument("--model-error", type=float, default=0.10, help="Case II: feedforward coefficient error")
    parser.add_argument("--maxiter", type=int, default=100, help="L-BFGS-B iterations")
    parser.add_argument(
        "--global-generations",
        type=int,
        help=f"differential-evolution generations before the local search (0 = local from 1 as the paper; "
        f"default {DEFAULT_GLOBAL_GENERATIONS_SAMPLED} sampled, 0 continuous)",
    )
    parser.add_argument("--polish", type=int, default=600, help="Nelder–Mead polish iterations (0 = none)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the global search")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def problem_from_args(args: argparse.Namespace) -> Problem:
    from spero_onboard.analysis.cli_check import settings_from_config

    s = settings_from_config(args.config)
    return Problem(
        architecture=args.arch,
        loop=args.loop,
        model=args.model,
        case=args.case,
        rate_hz=args.rate_hz if args.rate_hz is not None else s.loop_hz,
        delay_ticks=args.delay_ticks if args.delay_ticks is not None else s.delay_ticks,
        lag_s=args.lag_s if args.lag_s is not None else s.lag_s,
        lam=args.lam,
        horizon_s=args.horizon_s,
        target=StabilityTarget(
            args.min_decay if args.min_decay is not None else s.target.min_decay_per_s,
            args.min_damping if args.min_damping is not None else s.target.min_damping,
        ),
        model_error=args.model_error,
        params=s.params,
    )


def run(args: argparse.Namespace) -> int:
    try:
        problem = problem_from_args(args)
    except ConfigError as exc:
        print(f"gains tune: {exc}", file=sys.stderr)
        return 2
    generations = args.global_generations
    if generations is None:
        generations = DEFAULT_GLOBAL_GENERATIONS_SAMPLED if problem.model == "sampled" else 0
    result = tune(
        problem,
        maxiter=args.maxiter,
        global_search=generations > 0,
        global_generations=max(generations, 1),
        seed=args.seed,
        polish_iterations=args.polish,
        progress=None if args.no_progress else sys.stderr,
    )
    p = problem
    print(
        f"problem: {p.loop} {p.architecture}, Case {p.case}, {p.model}"
        + (f" at {p.rate_hz:g} Hz, delay {p.delay_ticks} tick(s), lag {p.lag_s:g} s" if p.model == "sampled" else "")
        + f", eta {p.eta:g}, lambda {p.effort_weight:g}, horizon {p.horizon_s:g} s"
    )
    print(
        f"search: {'differential evolution + ' if generations > 0 else ''}L-BFGS-B"
        f"{' + Nelder–Mead polish' if args.polish > 0 else ''}, from all gains = 1 (log10 space)"
    )
    if result.initial.stable:
        print(f"initial (all gains 1): J {result.initial.j:.6g}, stable")
    else:
        print(f"initial (all gains 1): UNSTABLE (stability measure {result.initial.stability_measure:.6g})")
    print(f"gains: {format_gains(result.gains)}")
    print(
        f"J {result.final.j:.6g} = IAE {result.final.iae:.6g}"
        f" + {p.effort_weight:g} x int(u^2) {result.final.effort:.6g}"
    )
    print(f"iterations {result.iterations}, cost evaluations {result.evaluations}, {result.wall_s:.1f} s")
    try:
        _cont, samp = check_loop(
            result.gains, p.eta, p.rate_hz, p.delay_ticks, p.lag_s, target=p.target, loop_name=p.loop
        )
        print(
            f"checks: Routh–Hurwitz stable; sampled at {p.rate_hz:g} Hz the slowest mode decays at "
            f"{samp.decay_per_s:.4g} /s, least damping {samp.damping:.3g} ({p.target.describe()}): stable"
        )
    except StabilityError as exc:
        print(f"checks: {exc}")
    return 0
