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
* ``replan_latency_s``: in the runway_manager node, the wall time from publishing a trigger
  to receiving the schedule it causes, p50 and max over ``--node-triggers`` triggers of
  each kind - a new arrival in ``/aircraft_states`` and a changed ``/wind`` forecast (its
  forecast_std alternated between 3 and 3.5 kt) - on the default scenario's JFK traffic
  (seeded as ``--seed``). A worker process (inside ``scripts/with_env.sh``, own
  ROS_DOMAIN_ID, loopback DDS) starts the installed node with use_sim_time and
  auto_command, and plays the simulator itself: it owns /clock, flies the simulation core
  (``atm_sim.engine``) and obeys the node's commands, so the traffic follows the plans; the
  node's periodic re-solve is switched off so that only the triggers cause solves.
  Includes DDS transport, Stage 1 and the whole Stage 2 sweep on every arrival still to
  land, and publishing. ``--node-triggers 0`` skips it (figure null).

A PNG (``--plot``, default next to ``--out``) shows J(t_s), the sensitivity histogram
and the landing schedule at t_s*.

``--static`` runs the static landing-problem part instead (results in
``benchmarks/results/bench_runway_static.json`` unless ``--out`` says otherwise): generated
instances of the classical static problem (``_landing_instances``: windows, targets, linear
earliness and lateness costs, asymmetric separation, 1-4 runways, 10-100 aircraft; the
default set is short, ``--static-full`` the whole grid), each solved by
``solve_landing_problem`` (free order: the cluster decomposition) and by the plain textbook
big-M MILP on the same HiGHS with one thread, one after the other in the same run, with the
optimum by exhaustion for <= 9 aircraft; per instance the times and their ratio; then
``jfk_runway_choice``: the 85-aircraft JFK Problem 5.8 at t_s* with the runway free within
each node, by ``solve_landing_problem`` (first come first served with monotone costs: the
exact label-setting programme), and by ``solve_milp`` alone for comparison (``milp``).
Goals: every instance optimal, our total time <= 1/5 of the baseline's, no instance over
10 s, the JFK runway-choice problem optimal in <= 10 s.

Each figure is printed next to the thesis's (best switch 20:37, 5 aircraft hold once at
v4, 9 of 83 delayed by < 2.25 min; 81% of t_s* in 20:35-20:38 and at most 6 holds;
0.99 s per CPLEX MILP). Goals on the 2-core machine: exact sweep <= 1 s, MILP sweep
<= 10 s.

Usage, from the workspace root:

    PYTHONPATH=src/atm_runway:src/atm_common:src/atm_sim .venv/bin/python
        benchmarks/bench_runway.py \\
        --out benchmarks/results/bench_runway.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import (  # noqa: E402
    REPO_ROOT,
    WITH_ENV,
    ContentionMeter,
    emit_worker_result,
    format_table,
    load_average,
    machine_info,
    run_measured,
    worker_result,
    write_json,
)

if sys.argv[1:2] == ["--latency-worker"] and (REPO_ROOT / "src" / "atm_sim").is_dir():
    # The latency worker's feeder simulation runs the workspace's source of the simulation
    # core (install/ may lag behind it); the node under test runs as installed.
    sys.path[:0] = [str(REPO_ROOT / "src" / "atm_common"), str(REPO_ROOT / "src" / "atm_sim")]
# the source tree when the workspace is not built or sourced
for _package in ("atm_common", "atm_sim", "atm_runway"):
    try:
        __import__(_package)
    except ImportError:
        sys.path.insert(0, str(REPO_ROOT / "src" / _package))

import atm_runway  # noqa: E402
from atm_common.units import MINUTE, format_clock  # noqa: E402
from atm_runway import (  # noqa: E402
    THESIS_FIGURES,
    LandingOrder,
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
        other = plan_from_wind_model(
            case.scenario.wind,
            case.scenario.arrivals.airport,
            plan.initial,
            [plan.next],
            *case.settings.horizon,
            WindLimits(feasibility_level=level),
        )
        levels[str(level)] = (
            format_clock(other.first_infeasibility) if other.first_infeasibility else None
        )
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
    sweep, report["sweep_exact_s"], report["sweep_exact_cpu_s"] = _timed(
        lambda: run_stage2(case, stage2=optimal), args.repeats
    )
    reused, report["sweep_exact_reuse_s"], _ = _timed(
        lambda: run_stage2(case, stage2=optimal, reuse_equal_partitions=True), args.repeats
    )
    assert np.array_equal(reused.costs, sweep.costs)
    fixed, report["sweep_exact_fixed_runways_s"], _ = _timed(
        lambda: run_stage2(case, stage2=rule), args.repeats
    )
    milp, report["sweep_milp_s"], report["sweep_milp_cpu_s"] = _timed(
        lambda: run_stage2(case, stage2=milp_rule), 1
    )
    report["milp_solves"] = int(milp.solve_times.size)
    report["milp_mean_s"] = float(np.mean(milp.solve_times))
    report["milp_max_s"] = float(np.max(milp.solve_times))
    report["milp_vs_exact_max_cost_difference_s"] = float(np.max(np.abs(milp.costs - fixed.costs)))

    report["jfk"] = _summary(sweep)
    report["jfk"]["cost_curve_min"] = [round(float(c) / MINUTE, 3) for c in sweep.costs]
    report["jfk_fixed_runways"] = _summary(fixed)
    report["jfk_fixed_runways"]["cost_curve_min"] = [
        round(float(c) / MINUTE, 3) for c in fixed.costs
    ]

    # The MILP on what only it can do, at the best switch time.
    routes = plan_routes(case.graph, case.arrivals, plan.initial, plan.next)
    best_time = sweep.best.switch_time
    merge = solve_merge_nodes(case.graph, routes, optimal)
    choice_problem, _ = switch_problem(
        case.graph, routes, merge, best_time, plan.initial, plan.next, optimal
    )
    started = time.perf_counter()
    attempt = solve_milp(choice_problem, MilpSettings(time_limit=args.milp_time_limit))
    report["milp_runway_choice"] = {
        "switch_time": format_clock(best_time),
        "status": attempt.status.name,
        "message": attempt.message,
        "wall_s": time.perf_counter() - started,
        "time_limit_s": args.milp_time_limit,
        "exact_cost_min": sweep.best.cost / MINUTE,
        "milp_cost_min": attempt.cost / MINUTE if attempt.ok else None,
    }
    fixed_problem, _ = switch_problem(
        case.graph, routes, merge, best_time, plan.initial, plan.next, rule
    )
    for shift in (1, 2):
        started = time.perf_counter()
        shifted = solve_milp(
            dataclasses.replace(fixed_problem, order=LandingOrder.SHIFTED, position_shift=shift),
            MilpSettings(time_limit=args.milp_time_limit),
        )
        report[f"milp_position_shift_{shift}"] = {
            "switch_time": format_clock(best_time),
            "status": shifted.status.name,
            "wall_s": time.perf_counter() - started,
            "cost_min": shifted.cost / MINUTE if shifted.ok else None,
            "fixed_order_cost_min": float(
                fixed.costs[np.argmin(np.abs(fixed.switch_times - best_time))]
            )
            / MINUTE,
            "runways": "controller rule (earliest landing), fixed",
        }

    started = time.perf_counter()
    study = sensitivity_study(case, runs=args.runs, seed=args.seed + 1)
    found = study.best_switch_times[np.isfinite(study.best_switch_times)]
    band = THESIS_FIGURES["sensitivity_band"]
    ours = (sweep.best.switch_time - 2 * MINUTE, sweep.best.switch_time + MINUTE)
    minutes, counts = np.unique(
        np.round((found - plan.switch_window[0]) / MINUTE).astype(int), return_counts=True
    )
    report["sensitivity"] = {
        "runs": args.runs,
        "infeasible_runs": study.infeasible_runs,
        "wall_s": time.perf_counter() - started,
        "best_switch_time_histogram": {
            format_clock(plan.switch_window[0] + m * MINUTE)[:5]: int(c)
            for m, c in zip(minutes, counts)
        },
        "fraction_in_thesis_band": study.fraction_within(*band),
        "thesis_band": [format_clock(t)[:5] for t in band],
        "fraction_in_band_around_ours": study.fraction_within(*ours),
        "band_around_ours": [format_clock(t)[:5] for t in ours],
        "median_best_switch_time": format_clock(float(np.median(found))) if found.size else None,
        "holds_max": int(np.max(study.holds)),
        "holds_histogram": {
            int(h): int(c) for h, c in zip(*np.unique(study.holds, return_counts=True))
        },
        "final_edge_holds_max": int(np.max(study.final_edge_holds)),
        "final_edge_holds_histogram": {
            int(h): int(c) for h, c in zip(*np.unique(study.final_edge_holds, return_counts=True))
        },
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
        summary.update(
            seed=seed,
            savings_min=float(finite.max() - finite.min()) / MINUTE if finite.size else None,
        )
        spread.append(
            {
                k: summary.get(k)
                for k in (
                    "seed",
                    "best_switch_time",
                    "cost_min",
                    "holds",
                    "final_edge_holds",
                    "holds_by_node",
                    "merge_stage_holds",
                    "delayed_count",
                    "max_delay_min",
                    "savings_min",
                )
            }
        )
    report["seed_spread"] = spread
    report["_curves"] = {
        "switch_times": [float(t) for t in plan.switch_times],
        "optimal": report["jfk"]["cost_curve_min"],
        "controller_rule": report["jfk_fixed_runways"]["cost_curve_min"],
        "sensitivity_best": [float(t) for t in found],
        "plans": [(p.runway, p.landing_time, p.delay, p.wake_category) for p in sweep.best.plans],
    }
    report["thesis"] = {
        "best_switch_time": format_clock(THESIS_FIGURES["best_switch_time"])[:5],
        "holds": f"{THESIS_FIGURES['holds_at_best']} (one each, at {THESIS_FIGURES['hold_node']})",
        "delayed": f"{THESIS_FIGURES['delayed_count']} of {THESIS_FIGURES['landed_count']}, < "
        "2.25 min",
        "sensitivity": "81% of t_s* in 20:35-20:38, fewer than 6 holds in every run, savings >= "
        "10 min",
        "cplex_mean_s": THESIS_FIGURES["cplex_mean_solve_time"],
    }
    latency = measure_replan_latency(args)
    report["replan_latency_s"] = latency.pop("replan_latency_s")
    report["replan_latency"] = latency
    report["goals"] = {"sweep_exact_s": 1.0, "sweep_milp_s": 10.0}
    report["contention"] = contention.report()
    report["load_average_at_end"] = load_average()
    return report


# --------------------------------------------------------------------------- static instances
STATIC_DEFAULT = [
    (8, 1),
    (9, 2),
    (9, 3),
    (10, 1),
    (10, 2),
    (20, 1),
    (20, 2),
    (20, 3),
    (30, 2),
    (30, 4),
    (50, 3),
    (50, 4),
]
STATIC_FULL = [(n, r) for n in (7, 8, 9) for r in (1, 2, 3, 4)] + [
    (n, r) for n in (10, 20, 30, 50, 75, 100) for r in (1, 2, 3, 4)
]


def run_static(args: argparse.Namespace) -> dict[str, Any]:
    """The static part (module docstring): per-instance figures, totals, goals and the JFK
    runway-choice MILP."""
    from _landing_instances import baseline_milp, brute_force_cost, generate_instance

    contention = ContentionMeter()
    report: dict[str, Any] = {
        "benchmark": "bench_runway --static",
        "machine": machine_info(),
        "load": args.load,
        "time_limit_s": args.static_time_limit,
        "seeds": args.static_seeds,
    }
    settings = MilpSettings(time_limit=args.static_time_limit)
    rows = []
    for n, runway_count in STATIC_FULL if args.static_full else STATIC_DEFAULT:
        for seed in range(args.static_seeds):
            instance = generate_instance(n, runway_count, seed, load=args.load)
            problem = instance.problem()
            ours = atm_runway.solve_landing_problem(problem, settings)
            base = baseline_milp(instance, args.static_time_limit)
            truth = brute_force_cost(instance) if n <= 9 else None
            problems = atm_runway.separation_violations(problem, ours) if ours.ok else []
            row = {
                "instance": instance.name,
                "aircraft": n,
                "runways": runway_count,
                "ours": {
                    "status": ours.status.name,
                    "cost": ours.cost,
                    "bound": ours.bound,
                    "wall_s": ours.solve_time,
                },
                "baseline": {
                    "status": base.status,
                    "cost": base.cost,
                    "bound": base.bound,
                    "wall_s": base.wall_s,
                },
                "brute_force_cost": truth,
                "ratio_baseline_over_ours": base.wall_s / max(ours.solve_time, 1e-9),
                "valid": not problems,
            }
            if truth is not None:
                row["ours_matches_brute_force"] = bool(
                    ours.optimal and abs(ours.cost - truth) <= 1e-4
                )
            if ours.optimal and base.status == "OPTIMAL":
                row["costs_agree"] = bool(
                    abs(ours.cost - base.cost) <= 1e-4 * max(1.0, abs(base.cost))
                )
            rows.append(row)
            print(
                f"{instance.name:>12}: ours {ours.status.name:>8} {ours.cost:10.1f} in "
                f"{ours.solve_time:6.2f} s, "
                f"baseline {base.status:>8} {base.cost:10.1f} in {base.wall_s:6.2f} s, ratio "
                f"{row['ratio_baseline_over_ours']:6.2f}"
                + ("" if truth is None else f", brute force {truth:.1f}"),
                flush=True,
            )
    ours_total = sum(r["ours"]["wall_s"] for r in rows)
    base_total = sum(r["baseline"]["wall_s"] for r in rows)
    report["instances"] = rows
    report["totals"] = {
        "instances": len(rows),
        "ours_optimal": sum(r["ours"]["status"] == "OPTIMAL" for r in rows),
        "baseline_optimal": sum(r["baseline"]["status"] == "OPTIMAL" for r in rows),
        "ours_s": ours_total,
        "baseline_s": base_total,
        "ratio_baseline_over_ours": base_total / max(ours_total, 1e-9),
        "ours_max_s": max(r["ours"]["wall_s"] for r in rows),
        "all_valid": all(r["valid"] for r in rows),
        "brute_force_agreement": [
            r["ours_matches_brute_force"] for r in rows if "ours_matches_brute_force" in r
        ],
        "note": "a time-out counts at the limit, so a ratio with a baseline time-out is a lower "
        "bound",
    }
    report["jfk_runway_choice"] = _jfk_runway_choice(args)
    report["goals"] = {
        "every_instance_optimal": True,
        "total_time_ratio_at_least": 5.0,
        "max_instance_s": 10.0,
        "jfk_runway_choice_optimal_within_s": 10.0,
    }
    report["goals_met"] = {
        "every_instance_optimal": report["totals"]["ours_optimal"] == len(rows),
        "total_time_ratio_at_least": report["totals"]["ratio_baseline_over_ours"] >= 5.0,
        "max_instance_s": report["totals"]["ours_max_s"] <= 10.0,
        "jfk_runway_choice_optimal_within_s": report["jfk_runway_choice"]["status"] == "OPTIMAL"
        and report["jfk_runway_choice"]["wall_s"] <= 10.0,
    }
    report["contention"] = contention.report()
    report["load_average_at_end"] = load_average()
    return report


def _jfk_runway_choice(args: argparse.Namespace) -> dict[str, Any]:
    """Problem 5.8 of the JFK case at the exact sweep's t_s*, runway free within each node, by
    solve_landing_problem and by solve_milp."""
    case = jfk_case(dataclasses.replace(atm_runway.JfkCaseSettings(), seed=args.seed))
    plan = case.plan
    sweep = run_stage2(case, stage2=Stage2Settings(), reuse_equal_partitions=True)
    routes = plan_routes(case.graph, case.arrivals, plan.initial, plan.next)
    merge = solve_merge_nodes(case.graph, routes, Stage2Settings())
    problem, _ = switch_problem(
        case.graph,
        routes,
        merge,
        sweep.best.switch_time,
        plan.initial,
        plan.next,
        Stage2Settings(),
    )
    solved = atm_runway.solve_landing_problem(
        problem, MilpSettings(time_limit=args.milp_time_limit)
    )
    attempt = solve_milp(problem, MilpSettings(time_limit=args.milp_time_limit))
    return {
        "aircraft": problem.size,
        "switch_time": format_clock(sweep.best.switch_time),
        "method": atm_runway.method_for(problem)[0],
        "status": solved.status.name,
        "wall_s": solved.solve_time,
        "cost_min": solved.cost / MINUTE if solved.ok else None,
        "exact_cost_min": sweep.best.cost / MINUTE,
        "milp": {
            "status": attempt.status.name,
            "wall_s": attempt.solve_time,
            "time_limit_s": args.milp_time_limit,
            "cost_min": attempt.cost / MINUTE if attempt.ok else None,
            "bound_min": attempt.bound / MINUTE,
            "gap": attempt.gap,
        },
    }


# --------------------------------------------------------------------------- node latency
def measure_replan_latency(args: argparse.Namespace) -> dict[str, Any]:
    """Run the latency worker (inside the workspace environment); {'replan_latency_s': {...} or
    None, ...}."""
    executable = REPO_ROOT / "install" / "lib" / "atm_runway" / "runway_manager"
    if args.node_triggers <= 0:
        return {"replan_latency_s": None, "note": "skipped (--node-triggers 0)"}
    if not executable.exists():
        return {
            "replan_latency_s": None,
            "note": f"runway_manager not built: {executable} does not exist",
        }
    spec = {
        "seed": args.seed,
        "triggers": args.node_triggers,
        "domain_id": args.domain_id,
        "executable": str(executable),
        "timeout": args.node_timeout,
    }
    with tempfile.TemporaryDirectory(prefix="bench_runway_") as folder:
        spec_path = pathlib.Path(folder) / "spec.json"
        spec_path.write_text(json.dumps(spec))
        run = run_measured(
            [
                "bash",
                str(WITH_ENV),
                "python",
                str(pathlib.Path(__file__).resolve()),
                "--latency-worker",
                str(spec_path),
            ],
            timeout_s=args.node_timeout + 60.0,
            log_path=pathlib.Path(folder) / "latency_worker.log",
        )
    result = worker_result(run.output)
    if result is None:
        return {
            "replan_latency_s": None,
            "note": f"latency worker failed (exit {run.returncode}): {run.tail()}",
        }
    return result


def _percentiles(values: list[float]) -> dict[str, Any]:
    return {
        "p50": float(np.median(values)) if values else None,
        "max": float(np.max(values)) if values else None,
        "count": len(values),
    }


def latency_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Measure the runway_manager's trigger-to-schedule latency, playing the simulator (see the
    module docstring)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from atm_common import conversions
    from atm_common.scenario import default_scenario
    from atm_common.units import KNOT
    from atm_msgs.msg import (
        AircraftCommand,
        AircraftStateArray,
        FlightPlanArray,
        RunwaySchedule,
        WindField,
    )
    from atm_sim.engine import CommandRejected, Simulation

    seed, triggers, domain_id = int(spec["seed"]), int(spec["triggers"]), int(spec["domain_id"])
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    history = QoSProfile(
        depth=50,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    stream = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    scenario = default_scenario(seed=seed)
    simulation = Simulation(scenario, seed=seed, physics_step=1.0)
    states = conversions.StateArrayBuilder(scenario.frame_id)
    lock = threading.Lock()
    received: list[tuple[float, Any]] = []
    rejected: list[str] = []

    context = rclpy.Context()
    rclpy.init(
        context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO
    )
    node = rclpy.create_node("bench_runway_latency", context=context)
    clock_pub = node.create_publisher(Clock, "/clock", stream)
    states_pub = node.create_publisher(AircraftStateArray, "/aircraft_states", stream)
    wind_pub = node.create_publisher(WindField, "/wind", latched)
    plans_pub = node.create_publisher(FlightPlanArray, "/flight_plans", latched)

    def on_schedule(message) -> None:
        with lock:
            received.append((time.perf_counter(), message))

    def on_command(message) -> None:
        with lock:
            try:
                simulation.apply_command(conversions.command_from_message(message))
            except (CommandRejected, ValueError) as error:
                rejected.append(f"{message.callsign}: {error}")

    node.create_subscription(RunwaySchedule, "/runway/schedule", on_schedule, history)
    node.create_subscription(
        AircraftCommand,
        "/aircraft_commands",
        on_command,
        QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE),
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinning = threading.Event()
    spinning.set()

    def spin() -> None:
        while spinning.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, name="bench_runway_latency", daemon=True)
    spinner.start()

    def publish_now(with_states: bool = True) -> None:
        with lock:
            now = simulation.time
            message = states.build(simulation.snapshot(), now) if with_states else None
            simulation.remove_landed()
        clock_pub.publish(Clock(clock=conversions.to_time(now)))
        if message is not None:
            states_pub.publish(message)

    def wait_schedule(after: int, timeout: float) -> tuple[float, Any] | None:
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            with lock:
                fresh = [(t, m) for t, m in received[after:] if m.schedule_id > 0]
            if fresh:
                return fresh[0]
            time.sleep(0.002)
        return None

    def settle(quiet: float, timeout: float = 60.0) -> None:
        """Wait until no schedule has arrived for ``quiet`` seconds (no solve left in flight)."""
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            with lock:
                count = len(received)
            time.sleep(quiet)
            with lock:
                if len(received) == count:
                    return

    parameters = {
        "use_sim_time": "true",
        "auto_command": "true",
        "replan_period": "86400.0",
        "freeze_horizon": "180.0",
    }
    command = [spec["executable"], "--ros-args"] + [
        a for k, v in parameters.items() for a in ("-p", f"{k}:={v}")
    ]
    log = open(pathlib.Path(tempfile.gettempdir()) / f"bench_runway_node_{os.getpid()}.log", "w")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    process = subprocess.Popen(
        command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, env=env
    )
    result: dict[str, Any] = {"seed": seed, "aircraft": len(scenario.arrivals.aircraft)}
    latencies: dict[str, list[float]] = {"entry": [], "wind": []}
    solve_times: list[float] = []
    planned: list[int] = []
    statuses: list[str] = []
    try:
        wind_message = conversions.wind_field(scenario.wind, simulation.time, scenario.frame_id)
        plans_pub.publish(
            conversions.flight_plan_array(
                simulation.flight_plans(), simulation.time, scenario.frame_id
            )
        )
        first_deadline = time.perf_counter() + spec["timeout"] / 2
        while time.perf_counter() < first_deadline:
            publish_now()
            wind_pub.publish(wind_message)
            with lock:
                ready = any(m.status == RunwaySchedule.OK and not m.stale for _, m in received)
            if ready:
                break
            time.sleep(0.2)
        else:
            raise RuntimeError("no feasible schedule from runway_manager")
        with lock:
            first_solve = max(m.solve_time for _, m in received)
        settle(max(1.0, 2.0 * first_solve))  # triggers that piled up during the first solve
        stds = (3.5 * KNOT, 3.0 * KNOT)
        for index in range(2 * triggers):
            kind = "entry" if index % 2 == 0 else "wind"
            with lock:
                seen = len(received)
            if kind == "entry":
                with lock:
                    inside = {a.spec.callsign for a in simulation.arrivals}
                while True:
                    with lock:
                        simulation.step()
                        entered = any(a.spec.callsign not in inside for a in simulation.arrivals)
                    if entered:
                        break
                    publish_now()
                time.sleep(0.05)  # let the clock and states before the entry arrive first
                with lock:
                    seen = len(received)
                started = time.perf_counter()
                publish_now()
            else:
                wind_message = conversions.wind_field(
                    scenario.wind, simulation.time, scenario.frame_id
                )
                wind_message.forecast_std = stds[(index // 2) % 2]
                started = time.perf_counter()
                wind_pub.publish(wind_message)
            answer = wait_schedule(seen, 60.0)
            if answer is None:
                statuses.append(f"{kind}: no schedule within 60 s")
                continue
            arrived, schedule = answer
            latencies[kind].append(arrived - started)
            solve_times.append(schedule.solve_time)
            planned.append(len(schedule.arrivals))
            statuses.append(
                "OK"
                if schedule.status == RunwaySchedule.OK and not schedule.stale
                else f"status {schedule.status}: {schedule.status_message}"
            )
            # commands applied, no solve left in flight
            settle(max(0.3, 1.5 * schedule.solve_time))
    finally:
        spinning.clear()
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        log.close()
        spinner.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    everything = latencies["entry"] + latencies["wind"]
    result.update(
        replan_latency_s=_percentiles(everything),
        by_trigger={kind: _percentiles(values) for kind, values in latencies.items()},
        solve_time_s=_percentiles(solve_times),
        arrivals_in_schedule=_percentiles([float(n) for n in planned]),
        statuses={status: statuses.count(status) for status in set(statuses)},
        commands_rejected=len(rejected),
        first_rejections=rejected[:3],
        sim_time_reached=format_clock(simulation.time),
        node_exit_code=process.returncode,
    )
    return result


def _plot(report: dict[str, Any], path: pathlib.Path) -> str | None:
    """J(t_s), the sensitivity histogram and the landing schedule at t_s* as a PNG; the reason when
    not."""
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
    axes[0].plot(
        grid, curves["controller_rule"], "s-", ms=3, label="controller rule (earliest runway)"
    )
    axes[0].set(
        xlabel=f"switch time [min after {start}]", ylabel="J(t_s) [min]", title="Problem 5.8 cost"
    )
    axes[0].legend()
    found = (np.array(curves["sensitivity_best"]) - curves["switch_times"][0]) / MINUTE
    axes[1].hist(found, bins=np.arange(-0.5, grid[-1] + 1.5, 1.0))
    axes[1].set(
        xlabel=f"best switch time [min after {start}]",
        ylabel="runs",
        title=f"t_s* with entry times +-0.5 min ({len(found)} runs)",
    )
    colours = {0: "tab:red", 1: "tab:orange", 2: "tab:blue", 3: "tab:green"}
    runways = sorted({p[0] for p in curves["plans"]})
    for runway, landing, delay, category in curves["plans"]:
        axes[2].scatter(
            (landing - curves["switch_times"][0]) / MINUTE,
            runways.index(runway),
            c=colours[category],
            s=12 + 25 * max(delay, 0.0) / MINUTE,
        )
    axes[2].set_yticks(range(len(runways)), runways)
    axes[2].set(
        xlabel=f"landing time [min after {start}]",
        title=f"schedule at t_s* = {report['jfk']['best_switch_time'][:5]} (size ~ delay)",
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return None


def _rows(report: dict[str, Any]) -> list[tuple[str, str, str]]:
    jfk, fixed, sens, thesis = (
        report["jfk"],
        report["jfk_fixed_runways"],
        report["sensitivity"],
        report["thesis"],
    )
    return [
        (
            "switch window",
            " - ".join(report["stage1"]["switch_window"]),
            f"lambda {report['stage1']['first_infeasibility']} (thesis 20:30 - 21:30)",
        ),
        (
            "sweep_exact_s",
            f"{report['sweep_exact_s']:.3f}",
            f"goal <= 1 s; CPU {report['sweep_exact_cpu_s']:.3f} s; per partition "
            f"{report['sweep_exact_reuse_s']:.3f} s",
        ),
        (
            "sweep_exact_fixed_runways_s",
            f"{report['sweep_exact_fixed_runways_s']:.3f}",
            "controller's runway rule",
        ),
        (
            "sweep_milp_s",
            f"{report['sweep_milp_s']:.3f}",
            f"goal <= 10 s; {report['milp_solves']} MILPs, max |dJ| "
            f"{report['milp_vs_exact_max_cost_difference_s']:.1e} s",
        ),
        (
            "milp_mean_s",
            f"{report['milp_mean_s']:.3f}",
            f"thesis: {thesis['cplex_mean_s']} s per CPLEX MILP",
        ),
        ("best switch time", jfk["best_switch_time"][:5], f"thesis {thesis['best_switch_time']}"),
        (
            "holds at t_s*",
            f"{jfk['final_edge_holds']} + {jfk['merge_stage_holds']}",
            f"Problem 5.8 (merge fixes) + 5.7 (entry fixes): {jfk['holds_by_node']}; thesis "
            f"{thesis['holds']}",
        ),
        (
            "delayed at t_s*",
            f"{jfk['delayed_count']} of {jfk['aircraft']}",
            f"max {jfk['max_delay_min']:.2f} min; thesis {thesis['delayed']}",
        ),
        (
            "controller rule: t_s*",
            fixed["best_switch_time"][:5] if fixed["feasible"] else "-",
            f"holds {fixed.get('holds')}, delayed {fixed.get('delayed_count')}, J "
            f"{fixed.get('cost_min', 0):.1f} min "
            f"(optimal runways: {jfk['cost_min']:.1f} min)",
        ),
        (
            "sensitivity in 20:35-20:38",
            f"{sens['fraction_in_thesis_band']:.2f}",
            f"{sens['runs']} runs; thesis 0.81",
        ),
        (
            "sensitivity near our t_s*",
            f"{sens['fraction_in_band_around_ours']:.2f}",
            f"{sens['band_around_ours'][0]}-{sens['band_around_ours'][1]}",
        ),
        (
            "sensitivity max holds",
            f"{sens['final_edge_holds_max']} / {sens['holds_max']}",
            "Problem 5.8 only / all; thesis: fewer than 6",
        ),
        (
            "replan_latency_s",
            _latency_text(report.get("replan_latency_s")),
            "p50 / max, runway_manager node, trigger -> schedule; "
            f"{report['replan_latency'].get('note', '')}"
            f"{_latency_detail(report['replan_latency'])}",
        ),
    ]


def _latency_text(figure: dict[str, Any] | None) -> str:
    if not figure or figure.get("p50") is None:
        return "-"
    return f"{figure['p50']:.3f} / {figure['max']:.3f}"


def _latency_detail(latency: dict[str, Any]) -> str:
    if "by_trigger" not in latency:
        return ""
    entry, wind = latency["by_trigger"]["entry"], latency["by_trigger"]["wind"]
    return (
        f"entry {_latency_text(entry)}, wind {_latency_text(wind)} s over {entry['count']} + "
        f"{wind['count']} "
        f"triggers; solve {_latency_text(latency['solve_time_s'])} s"
    )


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        default=None,
        help="results file (JSON); required except with --static",
    )
    parser.add_argument(
        "--static", action="store_true", help="run the static landing-problem part only"
    )
    parser.add_argument(
        "--static-full", action="store_true", help="with --static: the whole instance grid"
    )
    parser.add_argument(
        "--static-seeds", type=int, default=1, help="with --static: instances per size"
    )
    parser.add_argument(
        "--static-time-limit",
        type=float,
        default=10.0,
        help="with --static: time limit of each solve, ours and the baseline's [s]",
    )
    parser.add_argument(
        "--load",
        type=float,
        default=0.7,
        help="with --static: traffic near the targets over what the runways can take",
    )
    parser.add_argument("--seed", type=int, default=0, help="scenario seed of the arrivals")
    parser.add_argument(
        "--runs", type=int, default=100, help="sensitivity-study runs (>= 100 for the report)"
    )
    parser.add_argument(
        "--repeats", type=int, default=3, help="timed repetitions of each exact sweep (best kept)"
    )
    parser.add_argument(
        "--seed-spread",
        type=int,
        default=10,
        help="also run the case (Stage 2 only) on scenario seeds 0..N-1 for context",
    )
    parser.add_argument(
        "--plot",
        type=pathlib.Path,
        default=None,
        help="PNG of J(t_s), the sensitivity histogram and the schedule (default: next to --out)",
    )
    parser.add_argument(
        "--milp-time-limit",
        type=float,
        default=30.0,
        help="time limit of the single MILPs with runway choice / position shifting [s]",
    )
    parser.add_argument(
        "--node-triggers",
        type=int,
        default=8,
        help="replan-latency triggers of each kind (new arrival, new wind) in the node; 0 = skip",
    )
    parser.add_argument(
        "--node-timeout",
        type=float,
        default=300.0,
        help="wall-time limit of the node measurement [s]",
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=int(os.environ.get("ROS_DOMAIN_ID") or 1 + os.getpid() % 100),
        help="ROS_DOMAIN_ID of the node measurement (default: ROS_DOMAIN_ID, else one from the "
        "pid)",
    )
    args = parser.parse_args(argv)
    if args.out is None:
        if not args.static:
            parser.error("--out is required")
        args.out = REPO_ROOT / "benchmarks" / "results" / "bench_runway_static.json"
    if args.runs < 1 or args.repeats < 1 or args.milp_time_limit <= 0:
        parser.error("--runs and --repeats must be >= 1 and --milp-time-limit > 0")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--latency-worker"] and len(argv) == 2:
        emit_worker_result(latency_worker(json.loads(pathlib.Path(argv[1]).read_text())))
        return 0
    args = parse_args(argv)
    if args.static:
        report = run_static(args)
        totals = report["totals"]
        print(
            f"total: ours {totals['ours_s']:.2f} s "
            f"({totals['ours_optimal']}/{totals['instances']} optimal, "
            f"max {totals['ours_max_s']:.2f} s), baseline {totals['baseline_s']:.2f} s "
            f"({totals['baseline_optimal']} optimal), ratio "
            f"{totals['ratio_baseline_over_ours']:.2f}"
        )
        print(f"JFK runway choice: {report['jfk_runway_choice']}")
        print(f"goals met: {report['goals_met']}")
        write_json(args.out, report)
        print(f"results written to {args.out}")
        return 0
    report = run_benchmark(args)
    plot = args.plot or args.out.with_suffix(".png")
    reason = _plot(report, plot)
    report["plot"] = str(plot) if reason is None else None
    if reason:
        report["plot_note"] = reason
    del report["_curves"]
    print(format_table(_rows(report)))
    for entry in report["seed_spread"]:
        print(
            f"  seed {entry['seed']}: t_s* {entry['best_switch_time'][:5]}, holds "
            f"{entry['final_edge_holds']} "
            f"+ {entry['merge_stage_holds']} at entry fixes, delayed {entry['delayed_count']}, "
            f"max delay {entry['max_delay_min']:.2f} min, savings {entry['savings_min']:.1f} min"
        )
    write_json(args.out, report)
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
