"""Every figure of docs/gains.md, and the numbers quoted there.

    python -m spero_onboard.analysis.figures --out docs/figures

writes the PNGs (matplotlib, Agg backend) and prints the tables (markdown) on stdout. Deterministic:
the tuner runs with fixed seeds. About two minutes on 2 cores (the lambda sweep dominates; ``--quick``
skips the sweep).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from spero_onboard.analysis.compare import (
    SCENARIOS,
    disturbance_metrics,
    run_scenario,
    step_metrics,
)
from spero_onboard.analysis.tune import PAPER_LAMBDA, Problem, evaluate, format_gains, tune
from spero_onboard.control.gains import (
    DEFAULT_YAW_CASCADED,
    DEFAULT_YAW_SINGLE,
    PAPER_YAW_CASCADED,
    PAPER_YAW_SINGLE,
    CascadedGains,
    PidGains,
)
from spero_onboard.control.stability import DEFAULT_TARGET, UNIT_CIRCLE, discrete_loop, sampled_verdict
from spero_onboard.core.params import VehicleParams

SINGLE_COLOUR = "tab:blue"
CASCADED_COLOUR = "tab:orange"
UNSTABLE_COLOUR = "#f28e2b"


@dataclass(frozen=True, slots=True)
class GainPair:
    label: str
    title: str
    single: PidGains
    cascaded: CascadedGains
    problem: Problem


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def tuned_continuous(lam: float = PAPER_LAMBDA) -> tuple[PidGains, CascadedGains]:
    """The paper's procedure: continuous model, local search from all gains = 1."""
    single = tune(Problem(architecture="single", model="continuous", lam=lam), maxiter=100).gains
    cascaded = tune(Problem(architecture="cascaded", model="continuous", lam=lam), maxiter=100).gains
    assert isinstance(single, PidGains)
    assert isinstance(cascaded, CascadedGains)
    return single, cascaded


def gain_pairs() -> list[GainPair]:
    cont = Problem(model="continuous", lam=PAPER_LAMBDA)
    samp = Problem(model="sampled")
    t_single, t_cascaded = tuned_continuous()
    return [
        GainPair("paper", "paper's gains, continuous (as the paper)", PAPER_YAW_SINGLE, PAPER_YAW_CASCADED, cont),
        GainPair(
            "tuned_continuous",
            f"gains tuned here, continuous, lambda {PAPER_LAMBDA:g} (the paper's setting)",
            t_single,
            t_cascaded,
            cont,
        ),
        GainPair(
            "defaults_sampled",
            "daemon defaults, sampled 100 Hz, 1 tick delay, 0.04 s lag",
            DEFAULT_YAW_SINGLE,
            DEFAULT_YAW_CASCADED,
            samp,
        ),
    ]


def comparison_figure(pair: GainPair, out: Path) -> dict[str, dict[str, Any]]:
    """Panels (b)–(e) of the paper's comparison for one gain pair; returns the metrics."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    metrics: dict[str, dict[str, Any]] = {"single": {}, "cascaded": {}}
    panels = {"step": axes[0, 0], "model_error": axes[0, 1], "load": axes[1, 0]}
    for arch, gains, colour in (
        ("single", pair.single, SINGLE_COLOUR),
        ("cascaded", pair.cascaded, CASCADED_COLOUR),
    ):
        for sc in SCENARIOS:
            resp = run_scenario(gains, pair.problem, sc)
            ax = panels[sc.name]
            y = np.clip(resp.output, -1e3, 1e3)
            ax.plot(resp.t_s, y, color=colour, label=arch)
            if sc.name == "step":
                metrics[arch]["step"] = step_metrics(resp)
                axes[1, 1].plot(resp.t_s, np.clip(resp.command, -1e4, 1e4), color=colour, label=arch)
            else:
                metrics[arch][sc.name] = disturbance_metrics(resp)
    titles = {
        "step": "(b) step response: yaw (rad)",
        "model_error": "(c) modelling error: yaw error (rad)",
        "load": "(d) load disturbance 0.011 N m: yaw error (rad)",
    }
    for name, ax in panels.items():
        ax.set_title(titles[name], fontsize=10)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0, 0].plot([0, SCENARIOS[0].horizon_s], [1, 1], "k:", lw=0.8)
    ax = axes[1, 1]
    ax.set_title("(e) controller effort for the step: u (N m)", fontsize=10)
    ax.set_xlabel("t (s)")
    ax.set_xlim(0, 0.5)
    ax.set_yscale("symlog", linthresh=0.1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(
        f"{pair.title}\nsingle {format_gains(pair.single)}\ncascaded {format_gains(pair.cascaded)}", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(out / f"comparison_{pair.label}.png", dpi=110)
    plt.close(fig)
    return metrics


def _routh_unstable(vals: dict[str, np.ndarray], eta: float) -> np.ndarray:
    """Vectorised Routh–Hurwitz of the cascaded quartic (the same conditions as stability.py)."""
    kp1, ki1, kp2, ki2, kd2 = (vals[k] for k in ("kp1", "ki1", "kp2", "ki2", "kd2"))
    a4 = eta + kd2
    a3 = kp2 + kp1 * kd2
    a2 = ki2 + kp1 * kp2 + ki1 * kd2
    a1 = kp1 * ki2 + ki1 * kp2
    a0 = ki1 * ki2
    ok = (a4 > 0) & (a3 > 0) & (a2 > 0) & (a1 > 0) & (a0 > 0) & (a3 * a2 > a4 * a1)
    ok &= a3 * a2 * a1 > a4 * a1 * a1 + a0 * a3 * a3
    return np.asarray(~ok)


def _region_grid(
    xname: str, yname: str, fixed: dict[str, float], base: dict[str, float], grid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    xx, yy = np.meshgrid(grid, grid)
    vals = {k: np.full_like(xx, v) for k, v in {**base, **fixed}.items()}
    vals[xname], vals[yname] = xx, yy
    return xx, yy, vals


def instability_figure(out: Path, sampled_grid: int = 45) -> list[str]:
    """The paper's instability-region plots (orange = Routh–Hurwitz unstable), two gains at a time,
    around the paper's cascaded set (``instability_regions.png``); and the same panels with the region
    that is unstable SAMPLED at 100 Hz with the daemon's delay and lag (grey, margin 0) underneath
    (``instability_regions_sampled.png``)."""
    plt = _plt()
    eta = VehicleParams().i_body_z_kg_m2
    kp1_0, ki1_0, kp2_0, ki2_0, kd2_0 = PAPER_YAW_CASCADED.as_flat()
    grid = np.logspace(-3, 3, 400)
    sgrid = np.logspace(-3, 3, sampled_grid)
    rows = [
        # top row: outer gains on the axes, inner (kp2, ki2) scaled per panel
        [("kp1", "ki1", {"kp2": kp2_0 * f, "ki2": ki2_0 * f}, f"kp2, ki2 = paper x {f:g}") for f in (0.01, 1.0, 100.0)],
        # bottom row: inner gains on the axes, outer (kp1, ki1) scaled per panel
        [("kp2", "ki2", {"kp1": kp1_0 * f, "ki1": ki1_0 * f}, f"kp1, ki1 = paper x {f:g}") for f in (0.01, 1.0, 100.0)],
    ]
    base = {"kp1": kp1_0, "ki1": ki1_0, "kp2": kp2_0, "ki2": ki2_0, "kd2": kd2_0}
    notes: list[str] = []
    fig_rh, axes_rh = plt.subplots(2, 3, figsize=(13, 8))
    fig_s, axes_s = plt.subplots(2, 3, figsize=(13, 8))
    for r, row in enumerate(rows):
        for c, (xname, yname, fixed, label) in enumerate(row):
            xx, yy, vals = _region_grid(xname, yname, fixed, base, grid)
            unstable = _routh_unstable(vals, eta)
            frac = float(np.mean(unstable))
            sx, sy = np.meshgrid(sgrid, sgrid)
            s_unstable = np.zeros_like(sx)
            for i in range(sampled_grid):
                for j in range(sampled_grid):
                    g = {**base, **fixed, xname: float(sx[i, j]), yname: float(sy[i, j])}
                    gains = CascadedGains.from_flat(g["kp1"], g["ki1"], g["kp2"], g["ki2"], g["kd2"])
                    v = sampled_verdict(discrete_loop(gains, eta, 100.0, 1, 0.04), UNIT_CIRCLE)
                    s_unstable[i, j] = 0.0 if v.stable else 1.0
            sfrac = float(s_unstable.mean())
            for ax, sampled in ((axes_rh[r, c], False), (axes_s[r, c], True)):
                if sampled:
                    ax.contourf(sx, sy, s_unstable, levels=[0.5, 1.5], colors=["#bbbbbb"])
                ax.contourf(xx, yy, unstable.astype(float), levels=[0.5, 1.5], colors=[UNSTABLE_COLOUR])
                ax.set_xscale("log")
                ax.set_yscale("log")
                ax.set_xlabel(xname)
                ax.set_ylabel(yname)
                if label.endswith("x 1"):
                    ax.plot([base[xname]], [base[yname]], "k*", ms=11, label="paper's set")
                    ax.legend(fontsize=8, loc="center right")
                extra = f", sampled-unstable {100 * sfrac:.0f} %" if sampled else ""
                ax.set_title(f"{label}\nRouth–Hurwitz unstable {100 * frac:.0f} %{extra}", fontsize=9)
            notes.append(f"| {xname} x {yname} | {label} | {100 * frac:.1f} % | {100 * sfrac:.1f} % |")
    fig_rh.suptitle(
        "Yaw instability regions of the cascaded PI–PID (eta = I_body, kd2 = the paper's 1.37e-5): "
        "orange = unstable by Routh–Hurwitz",
        fontsize=10,
    )
    fig_s.suptitle(
        "The same panels, sampled: grey = unstable at 100 Hz with 1 tick delay and 0.04 s lag "
        "(orange = Routh–Hurwitz unstable)",
        fontsize=10,
    )
    for fig, name in ((fig_rh, "instability_regions.png"), (fig_s, "instability_regions_sampled.png")):
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
    return notes


def sampled_rate_figure(out: Path) -> list[str]:
    """The paper's cascaded set and the defaults against the loop rate: the largest |z| (left, with the decay
    target mapped to each rate) and the same loops in continuous-time terms (right: the slowest mode's decay
    rate, which the check's target bounds the same way at every rate)."""
    plt = _plt()
    eta = VehicleParams().i_body_z_kg_m2
    target = DEFAULT_TARGET
    rates = np.logspace(np.log10(20.0), np.log10(5000.0), 120)
    fig, (ax, decay_ax) = plt.subplots(1, 2, figsize=(12, 4.5))
    lines: list[str] = []
    for gains, name, colour in (
        (PAPER_YAW_CASCADED, "paper cascaded", "tab:red"),
        (DEFAULT_YAW_CASCADED, "default cascaded", CASCADED_COLOUR),
    ):
        for delay, lag, style in ((0, 0.0, "-"), (1, 0.04, "--")):
            verdicts = [sampled_verdict(discrete_loop(gains, eta, float(f), delay, lag), target) for f in rates]
            radius = [v.max_root_magnitude for v in verdicts]
            label = f"{name}, delay {delay}, lag {lag:g} s"
            ax.plot(rates, radius, style, color=colour, label=label)
            decay_ax.plot(rates, [max(v.decay_per_s, 1e-3) for v in verdicts], style, color=colour, label=label)
            stable_rates = [float(f) for f, rr in zip(rates, radius, strict=True) if rr < 1.0]
            passing = [float(f) for f, v in zip(rates, verdicts, strict=True) if v.stable]
            lines.append(
                f"| {name} | {delay} | {lag:g} | "
                + (f"{min(stable_rates):.0f} Hz |" if stable_rates else "none up to 5 kHz |")
                + (f" {min(passing):.0f}–{max(passing):.0f} Hz |" if passing else " none |")
            )
    ax.plot(rates, [target.radius(float(f)) for f in rates], color="k", lw=0.8, ls=":")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_ylim(0.9, 1.1)
    ax.set_title(
        f"largest |z|; dotted: the decay target mapped per rate, exp(-{target.min_decay_per_s:g}/f)", fontsize=9
    )
    decay_ax.axhline(target.min_decay_per_s, color="k", lw=0.8, ls=":")
    decay_ax.set_yscale("log")
    decay_ax.set_ylabel("slowest mode's decay rate (1/s)")
    decay_ax.set_title(
        f"the same loops in continuous-time terms; dotted: the target {target.min_decay_per_s:g} /s", fontsize=9
    )
    for a in (ax, decay_ax):
        a.axvline(100.0, color="grey", lw=0.8, ls=":")
        a.set_xscale("log")
        a.set_xlabel("loop rate (Hz)")
        a.grid(alpha=0.3, which="both")
    ax.set_ylabel("largest |z|")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "sampled_vs_rate.png", dpi=110)
    plt.close(fig)
    return lines


def lambda_sweep_figure(out: Path, lambdas: tuple[float, ...] = (0.0, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)) -> list[str]:
    """Tune at each lambda (both architectures, continuous and sampled); plot IAE and ∫u^2."""
    plt = _plt()
    rows: list[str] = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for model, style in (("continuous", "-o"), ("sampled", "--s")):
        for arch, colour in (("single", SINGLE_COLOUR), ("cascaded", CASCADED_COLOUR)):
            iae, effort = [], []
            for lam in lambdas:
                pr = Problem(architecture=arch, model=model, lam=lam)  # type: ignore[arg-type]
                res = tune(pr, maxiter=100, global_search=model == "sampled", global_generations=30)
                iae.append(res.final.iae)
                effort.append(res.final.effort)
                resp_peak = float(np.max(np.abs(run_scenario(res.gains, pr, SCENARIOS[0]).command)))
                rows.append(
                    f"| {model} | {arch} | {lam:g} | `{format_gains(res.gains)}` | {res.final.iae:.4g} | "
                    f"{res.final.effort:.4g} | {resp_peak:.3g} |"
                )
            x = [max(lam, 1e-5) for lam in lambdas]
            axes[0].plot(x, iae, style, color=colour, label=f"{arch}, {model}")
            axes[1].plot(x, effort, style, color=colour, label=f"{arch}, {model}")
    for ax, name in ((axes[0], "IAE over 1 s (rad s)"), (axes[1], "∫u² over 1 s (N² m² s)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("lambda (0 plotted at 1e-5)")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Effect of lambda on the tuned yaw gains (unit step, Case I)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "lambda_sweep.png", dpi=110)
    plt.close(fig)
    return rows


def _fmt(v: float) -> str:
    return f"> {SCENARIOS[0].horizon_s:g}" if v == float("inf") else f"{v:.3g}"


def metrics_table(label: str, metrics: dict[str, dict[str, Any]]) -> list[str]:
    lines = [
        f"#### {label}",
        "",
        "| | rise 10–90 % (s) | overshoot (%) | settling ±2 % (s) | IAE 1 s | peak u (N m) | ∫u² 1 s | "
        "model error: peak / at 6 s (rad) | load: at 1 s / 5 s / 10 s (rad) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for arch in ("single", "cascaded"):
        s = metrics[arch]["step"]
        me = metrics[arch]["model_error"]
        ld = metrics[arch]["load"]
        load_at = " / ".join(_fmt(e) for t, e in ld.error_at if t in (1.0, 5.0, 10.0))
        lines.append(
            f"| {arch} | {_fmt(s.rise_s)} | {_fmt(s.overshoot_pct)} | {_fmt(s.settling_s)} | {_fmt(s.iae_1s)} | "
            f"{_fmt(s.peak_u)} | {_fmt(s.effort_1s)} | {_fmt(me.peak_error)} / {_fmt(me.final_error)} | {load_at} |"
        )
    return [*lines, ""]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs/figures", help="directory for the PNGs")
    parser.add_argument("--quick", action="store_true", help="skip the lambda sweep")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print("### Gain sets\n")
    pairs = gain_pairs()
    for pair in pairs:
        js = evaluate(pair.single, replace(pair.problem, architecture="single"))
        jc = evaluate(pair.cascaded, replace(pair.problem, architecture="cascaded"))
        print(f"- {pair.title}: single `{format_gains(pair.single)}` (J {js.j:.4g}, IAE {js.iae:.4g}, "
              f"∫u² {js.effort:.4g}); cascaded `{format_gains(pair.cascaded)}` (J {jc.j:.4g}, IAE {jc.iae:.4g}, "
              f"∫u² {jc.effort:.4g}); lambda {pair.problem.effort_weight:g}")  # fmt: skip
    print("\n### Comparison metrics\n")
    for pair in pairs:
        print("\n".join(metrics_table(pair.title, comparison_figure(pair, out))))
    print("### Instability regions (share of each panel's grid)\n")
    print("| axes | fixed | Routh–Hurwitz unstable | sampled unstable |\n|---|---|---|---|")
    print("\n".join(instability_figure(out)))
    print("\n### Lowest stable loop rate (largest |z| < 1)\n")
    print(
        "| set | delay (ticks) | lag (s) | lowest stable rate | rates passing the target "
        "(decay >= 2 /s, damping >= 0.1) |\n|---|---|---|---|---|"
    )
    print("\n".join(sampled_rate_figure(out)))
    if not args.quick:
        print("\n### lambda sweep\n")
        print("| model | arch | lambda | gains | IAE | ∫u² | peak u (N m) |\n|---|---|---|---|---|---|---|")
        print("\n".join(lambda_sweep_figure(out)))
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
