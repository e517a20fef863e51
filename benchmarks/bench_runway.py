#!/usr/bin/env python3
"""Benchmark of the runway-switch optimisation core (thesis chapter 5) on the JFK case.

The case (section 5.4) on the simulator's default scenario: 85 arrivals between 20:00 and
22:00 (seeded), Stage 1 on the scenario's veering wind (lambda, the switch window and its
1-minute grid of 61 switch times), then Stage 2 - Problem 5.7 at the merge fixes v4-v6 and
Problem 5.8 for every switch time. Figures:

* ``sweep_exact_s``: the whole Stage 2 (5.7 once, 5.8 for all 61 switch times, each solved
  from scratch) with the exact algorithm of ``atm_runway.exact`` - first come first served
  on each runway, the runway within {22L, 22R} or {31L, 31R} chosen optimally (label
  setting). Best of ``--repeats`` runs; CPU seconds too, since the machine is shared.
  ``sweep_exact_reuse_s``: the same when each distinct partition of the arrivals by the
  switch time is solved once (J depends on t_s only through it).
* ``sweep_exact_fixed_runways_s``: the same with the controller's rule for the runway
  (earliest landing, first come first served), where the greedy schedule is exact.
* ``sweep_milp_s``, ``milp_mean_s``: the whole Stage 2 with every Problem 5.7 and 5.8
  solved by HiGHS (``mip_rel_gap`` 0) on that fixed-runway problem - the largest JFK
  problem HiGHS proves optimal in well under a second - and the largest difference of
  J(t_s) from the exact algorithm's. With the runway choice left to it, HiGHS does not
  close the gap on 85 aircraft in ``--milp-time-limit``; ``milp_runway_choice`` records
  that attempt at t_s*. ``milp_position_shift_k`` solves t_s* with constrained position
  shifting (k places), which only the MILP can.
* the optimal switch time (clock and seconds), holds at t_s* (by node), delayed aircraft
  and the largest delay, J(t_s) on the grid;
* ``sensitivity``: ``--runs`` repetitions with every entry time moved by U[-0.5, 0.5]
  min: distribution of t_s*, the fraction inside 20:35-20:38 (the thesis's band) and
  inside the same band placed around our own t_s*, holds, delays, J savings.
* ``seed_spread``: the same case on other arrival seeds, for context.
* ``replan_latency_s``: null here; the runway_manager node measures it.

A PNG (``--plot``, default next to ``--out``) shows J(t_s), the sensitivity histogram
and the landing schedule at t_s*.

Each figure is printed next to the thesis's (best switch 20:37, 5 aircraft hold once at
v4, 9 of 83 delayed by < 2.25 min; 81% of t_s* in 20:35-20:38 and at most 6 holds;
0.99 s per CPLEX MILP). Goals on the 2-core machine: exact sweep <= 1 s, MILP sweep
<= 10 s.

Usage, from the workspace root:

    PYTHONPATH=src/atm_runway:src/atm_sim .venv/bin/python benchmarks/bench_runway.py \\
        --out benchmarks/results/bench_runway.json
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import REPO_ROOT, ContentionMeter, format_table, load_average, machine_info, write_json  # noqa: E402

for _package in ("atm_sim", "atm_runway"):  # the source tree when the workspace is not built or sourced
    try:
        __import__(_package)
    except ImportError:
        sys.path.insert(0, str(REPO_ROOT / "src" / _package))

import atm_runway  # noqa: E402
from atm_runway import (  # noqa: E402
    THESIS_FIGURES,
    MilpSettings,
    Stage2Settings,
    WindLimits,
    jfk_case,
    plan_from_wind_model,
    plan_routes,
    run_stage2,
    sensitivity_study,
    solve_merge_nodes,
    solve_milp,
    switch_problem,
)
from atm_sim.units import MINUTE, format_clock  # noqa: E402


def _timed(function, repeats: int) -> tuple[Any, float, float]:
    """(last result, best wall time [s], CPU time of that run [s])."""
    best_wall, best_cpu, result = np.inf, np.inf, None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        result = function()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        if wall < best_wall:
            best_wall, best_cpu = wall, cpu
    return result, best_wall, best_cpu


def _summary(sweep) -> dict[str, Any]:
    best = sweep.best
    if best is None:
        return {"feasible": False}
    delays = best.delays
    return {
        "feasible": True,
        "best_switch_time": format_clock(best.switch_time),
        "best_switch_time_s": best.switch_time,
        "cost_min": best.cost / MINUTE,
        "holds": best.total_holds,
        "final_edge_holds": best.final_edge_holds,
        "holds_by_node": best.holds_by_node(),
        "merge_stage_holds": int(sum(int(h.sum()) for h in sweep.merge.holds)),
        "delayed_count": best.delayed_count,
        "aircraft": len(best.plans),
        "max_delay_min": float(np.max(delays)) / MINUTE,
        "mean_delay_min": float(np.mean(delays)) / MINUTE,
        "runways_used": sorted({p.runway for p in best.plans}),
    }


def run_benchmark(args: argparse.Namespace) -> dict[str, Any]:
    contention = ContentionMeter()
    report: dict[str, Any] = {"benchmark": "bench_runway", "machine": machine_info()}
    case = jfk_case(dataclasses.replace(atm_runway.JfkCaseSettings(), seed=args.seed))
    plan = case.plan
    levels = {}
    for level in (0.5, 0.6, 0.9, 0.95):
        other = plan_from_wind_model(case.scenario.wind, case.scenario.arrivals.airport, plan.initial,
                                     [plan.next], *case.settings.horizon, WindLimits(feasibility_level=level))
        levels[str(level)] = format_clock(other.first_infeasibility) if other.first_infeasibility else None
    report["stage1"] = {
        "feasibility_level": case.settings.wind_limits.feasibility_level,
        "first_infeasibility": format_clock(plan.first_infeasibility),
        "first_infeasibility_s": plan.first_infeasibility,
        "switch_window": [format_clock(t) for t in plan.switch_window],
        "switch_times": int(plan.switch_times.size),
        "next_configuration": list(plan.next),
        "first_infeasibility_by_level": levels,
        "thesis_window": [format_clock(t) for t in THESIS_FIGURES["switch_window"]],
    }
    report["aircraft"] = len(case.arrivals)

    optimal = Stage2Settings()
    rule = Stage2Settings(runway_assignment="earliest")
    milp_rule = Stage2Settings(runway_assignment="earliest", solver="milp")
    sweep, report["sweep_exact_s"], report["sweep_exact_cpu_s"] = _timed(lambda: run_stage2(case, stage2=optimal),
                                                                         args.repeats)
    reused, report["sweep_exact_reuse_s"], _ = _timed(
        lambda: run_stage2(case, stage2=optimal, reuse_equal_partitions=True), args.repeats)
    assert np.array_equal(reused.costs, sweep.costs)
    fixed, report["sweep_exact_fixed_runways_s"], _ = _timed(lambda: run_stage2(case, stage2=rule), args.repeats)
    milp, report["sweep_milp_s"], report["sweep_milp_cpu_s"] = _timed(lambda: run_stage2(case, stage2=milp_rule), 1)
    report["milp_solves"] = int(milp.solve_times.size)
    report["milp_mean_s"] = float(np.mean(milp.solve_times))
    report["milp_max_s"] = float(np.max(milp.solve_times))
    report["milp_vs_exact_max_cost_difference_s"] = float(np.max(np.abs(milp.costs - fixed.costs)))
    report["replan_latency_s"] = None
    report["replan_latency_note"] = "measured by the runway_manager node (not part of the core benchmark)"

    report["jfk"] = _summary(sweep)
    report["jfk"]["cost_curve_min"] = [round(float(c) / MINUTE, 3) for c in sweep.costs]
    report["jfk_fixed_runways"] = _summary(fixed)
    report["jfk_fixed_runways"]["cost_curve_min"] = [round(float(c) / MINUTE, 3) for c in fixed.costs]

    # The MILP on what only it can do, at the best switch time.
    routes = plan_routes(case.graph, case.arrivals, plan.initial, plan.next)
    best_time = sweep.best.switch_time
    merge = solve_merge_nodes(case.graph, routes, optimal)
    choice_problem, _ = switch_problem(case.graph, routes, merge, best_time, plan.initial, plan.next, optimal)
    started = time.perf_counter()
    attempt = solve_milp(choice_problem, MilpSettings(time_limit=args.milp_time_limit))
    report["milp_runway_choice"] = {
        "switch_time": format_clock(best_time), "status": attempt.status.name, "message": attempt.message,
        "wall_s": time.perf_counter() - started, "time_limit_s": args.milp_time_limit,
        "exact_cost_min": sweep.best.cost / MINUTE,
        "milp_cost_min": attempt.cost / MINUTE if attempt.ok else None,
    }
    fixed_problem, _ = switch_problem(case.graph, routes, merge, best_time, plan.initial, plan.next, rule)
    for shift in (1, 2):
        started = time.perf_counter()
        shifted = solve_milp(dataclasses.replace(fixed_problem, position_shift=shift),
                             MilpSettings(time_limit=args.milp_time_limit))
        report[f"milp_position_shift_{shift}"] = {
            "switch_time": format_clock(best_time), "status": shifted.status.name,
            "wall_s": time.perf_counter() - started,
            "cost_min": shifted.cost / MINUTE if shifted.ok else None,
            "fixed_order_cost_min": float(fixed.costs[np.argmin(np.abs(fixed.switch_times - best_time))]) / MINUTE,
            "runways": "controller rule (earliest landing), fixed",
        }

    started = time.perf_counter()
    study = sensitivity_study(case, runs=args.runs, seed=args.seed + 1)
    found = study.best_switch_times[np.isfinite(study.best_switch_times)]
    band = THESIS_FIGURES["sensitivity_band"]
    ours = (sweep.best.switch_time - 2 * MINUTE, sweep.best.switch_time + MINUTE)
    minutes, counts = np.unique(np.round((found - plan.switch_window[0]) / MINUTE).astype(int), return_counts=True)
    report["sensitivity"] = {
        "runs": args.runs,
        "infeasible_runs": study.infeasible_runs,
        "wall_s": time.perf_counter() - started,
        "best_switch_time_histogram": {format_clock(plan.switch_window[0] + m * MINUTE)[:5]: int(c)
                                       for m, c in zip(minutes, counts)},
        "fraction_in_thesis_band": study.fraction_within(*band),
        "thesis_band": [format_clock(t)[:5] for t in band],
        "fraction_in_band_around_ours": study.fraction_within(*ours),
        "band_around_ours": [format_clock(t)[:5] for t in ours],
        "median_best_switch_time": format_clock(float(np.median(found))) if found.size else None,
        "holds_max": int(np.max(study.holds)),
        "holds_histogram": {int(h): int(c) for h, c in zip(*np.unique(study.holds, return_counts=True))},
        "final_edge_holds_max": int(np.max(study.final_edge_holds)),
        "final_edge_holds_histogram": {int(h): int(c) for h, c in
                                       zip(*np.unique(study.final_edge_holds, return_counts=True))},
        "delayed_max": int(np.max(study.delayed_counts)),
        "max_delay_min": float(np.nanmax(study.max_delays)) / MINUTE,
        "savings_min_min": float(np.nanmin(study.savings)) / MINUTE,
        "savings_median_min": float(np.nanmedian(study.savings)) / MINUTE,
    }
    spread = []
    for seed in range(args.seed_spread):
        other = jfk_case(dataclasses.replace(atm_runway.JfkCaseSettings(), seed=seed))
        other_sweep = run_stage2(other, reuse_equal_partitions=True)
        summary = _summary(other_sweep)
        finite = other_sweep.costs[np.isfinite(other_sweep.costs)]
        summary.update(seed=seed, savings_min=float(finite.max() - finite.min()) / MINUTE if finite.size else None)
        spread.append({k: summary.get(k) for k in ("seed", "best_switch_time", "cost_min", "holds",
                                                   "final_edge_holds", "holds_by_node",
                                                   "merge_stage_holds", "delayed_count", "max_delay_min",
                                                   "savings_min")})
    report["seed_spread"] = spread
    report["_curves"] = {"switch_times": [float(t) for t in plan.switch_times],
                         "optimal": report["jfk"]["cost_curve_min"],
                         "controller_rule": report["jfk_fixed_runways"]["cost_curve_min"],
                         "sensitivity_best": [float(t) for t in found],
                         "plans": [(p.runway, p.landing_time, p.delay, p.wake_category) for p in sweep.best.plans]}
    report["thesis"] = {
        "best_switch_time": format_clock(THESIS_FIGURES["best_switch_time"])[:5],
        "holds": f"{THESIS_FIGURES['holds_at_best']} (one each, at {THESIS_FIGURES['hold_node']})",
        "delayed": f"{THESIS_FIGURES['delayed_count']} of {THESIS_FIGURES['landed_count']}, < 2.25 min",
        "sensitivity": "81% of t_s* in 20:35-20:38, fewer than 6 holds in every run, savings >= 10 min",
        "cplex_mean_s": THESIS_FIGURES["cplex_mean_solve_time"],
    }
    report["goals"] = {"sweep_exact_s": 1.0, "sweep_milp_s": 10.0}
    report["contention"] = contention.report()
    report["load_average_at_end"] = load_average()
    return report


def _plot(report: dict[str, Any], path: pathlib.Path) -> str | None:
    """J(t_s), the sensitivity histogram and the landing schedule at t_s* as a PNG; the reason when not."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:
        return f"matplotlib unavailable: {error}"
    curves = report["_curves"]
    grid = (np.array(curves["switch_times"]) - curves["switch_times"][0]) / MINUTE
    start = format_clock(curves["switch_times"][0])[:5]
    figure, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    axes[0].plot(grid, curves["optimal"], "o-", ms=3, label="optimal runway within the node")
    axes[0].plot(grid, curves["controller_rule"], "s-", ms=3, label="controller rule (earliest runway)")
    axes[0].set(xlabel=f"switch time [min after {start}]", ylabel="J(t_s) [min]", title="Problem 5.8 cost")
    axes[0].legend()
    found = (np.array(curves["sensitivity_best"]) - curves["switch_times"][0]) / MINUTE
    axes[1].hist(found, bins=np.arange(-0.5, grid[-1] + 1.5, 1.0))
    axes[1].set(xlabel=f"best switch time [min after {start}]", ylabel="runs",
                title=f"t_s* with entry times +-0.5 min ({len(found)} runs)")
    colours = {0: "tab:red", 1: "tab:orange", 2: "tab:blue", 3: "tab:green"}
    runways = sorted({p[0] for p in curves["plans"]})
    for runway, landing, delay, category in curves["plans"]:
        axes[2].scatter((landing - curves["switch_times"][0]) / MINUTE, runways.index(runway), c=colours[category],
                        s=12 + 25 * max(delay, 0.0) / MINUTE)
    axes[2].set_yticks(range(len(runways)), runways)
    axes[2].set(xlabel=f"landing time [min after {start}]",
                title=f"schedule at t_s* = {report['jfk']['best_switch_time'][:5]} (size ~ delay)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return None


def _rows(report: dict[str, Any]) -> list[tuple[str, str, str]]:
    jfk, fixed, sens, thesis = report["jfk"], report["jfk_fixed_runways"], report["sensitivity"], report["thesis"]
    return [
        ("switch window", " - ".join(report["stage1"]["switch_window"]),
         f"lambda {report['stage1']['first_infeasibility']} (thesis 20:30 - 21:30)"),
        ("sweep_exact_s", f"{report['sweep_exact_s']:.3f}",
         f"goal <= 1 s; CPU {report['sweep_exact_cpu_s']:.3f} s; per partition {report['sweep_exact_reuse_s']:.3f} s"),
        ("sweep_exact_fixed_runways_s", f"{report['sweep_exact_fixed_runways_s']:.3f}", "controller's runway rule"),
        ("sweep_milp_s", f"{report['sweep_milp_s']:.3f}",
         f"goal <= 10 s; {report['milp_solves']} MILPs, max |dJ| {report['milp_vs_exact_max_cost_difference_s']:.1e} s"),
        ("milp_mean_s", f"{report['milp_mean_s']:.3f}", f"thesis: {thesis['cplex_mean_s']} s per CPLEX MILP"),
        ("best switch time", jfk["best_switch_time"][:5], f"thesis {thesis['best_switch_time']}"),
        ("holds at t_s*", f"{jfk['final_edge_holds']} + {jfk['merge_stage_holds']}",
         f"Problem 5.8 (merge fixes) + 5.7 (entry fixes): {jfk['holds_by_node']}; thesis {thesis['holds']}"),
        ("delayed at t_s*", f"{jfk['delayed_count']} of {jfk['aircraft']}",
         f"max {jfk['max_delay_min']:.2f} min; thesis {thesis['delayed']}"),
        ("controller rule: t_s*", fixed["best_switch_time"][:5] if fixed["feasible"] else "-",
         f"holds {fixed.get('holds')}, delayed {fixed.get('delayed_count')}, J {fixed.get('cost_min', 0):.1f} min "
         f"(optimal runways: {jfk['cost_min']:.1f} min)"),
        ("sensitivity in 20:35-20:38", f"{sens['fraction_in_thesis_band']:.2f}",
         f"{sens['runs']} runs; thesis 0.81"),
        ("sensitivity near our t_s*", f"{sens['fraction_in_band_around_ours']:.2f}",
         f"{sens['band_around_ours'][0]}-{sens['band_around_ours'][1]}"),
        ("sensitivity max holds", f"{sens['final_edge_holds_max']} / {sens['holds_max']}",
         "Problem 5.8 only / all; thesis: fewer than 6"),
    ]


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--out", type=pathlib.Path, required=True, help="results file (JSON)")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed of the arrivals")
    parser.add_argument("--runs", type=int, default=100, help="sensitivity-study runs (>= 100 for the report)")
    parser.add_argument("--repeats", type=int, default=3, help="timed repetitions of each exact sweep (best kept)")
    parser.add_argument("--seed-spread", type=int, default=10,
                        help="also run the case (Stage 2 only) on scenario seeds 0..N-1 for context")
    parser.add_argument("--plot", type=pathlib.Path, default=None,
                        help="PNG of J(t_s), the sensitivity histogram and the schedule (default: next to --out)")
    parser.add_argument("--milp-time-limit", type=float, default=30.0,
                        help="time limit of the single MILPs with runway choice / position shifting [s]")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.repeats < 1 or args.milp_time_limit <= 0:
        parser.error("--runs and --repeats must be >= 1 and --milp-time-limit > 0")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    report = run_benchmark(args)
    plot = args.plot or args.out.with_suffix(".png")
    reason = _plot(report, plot)
    report["plot"] = str(plot) if reason is None else None
    if reason:
        report["plot_note"] = reason
    del report["_curves"]
    print(format_table(_rows(report)))
    for entry in report["seed_spread"]:
        print(f"  seed {entry['seed']}: t_s* {entry['best_switch_time'][:5]}, holds {entry['final_edge_holds']} "
              f"+ {entry['merge_stage_holds']} at entry fixes, delayed {entry['delayed_count']}, "
              f"max delay {entry['max_delay_min']:.2f} min, savings {entry['savings_min']:.1f} min")
    write_json(args.out, report)
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
