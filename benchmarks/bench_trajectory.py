#!/usr/bin/env python3
"""Benchmark of the mode-insertion trajectory optimiser (atm_trajectory core, no ROS).

Each figure is measured in a fresh worker interpreter, so that "cold" includes building
every CasADi/IPOPT solver the run needs (module imports are timed apart):

* ``case1_cold_s``: Algorithm 2.1 on case study 1 of thesis section 2.5 (2D, wind, storm
  ellipse; Euler, N_s = 40), from the sequence (2) to convergence (theta > -1e-3).
* ``case1_replan_s``: after that plan (and ``prepare_replan``, which builds the warm-start
  solver of its sequence, timed as ``case1_prepare_replan_s``), the storm centre moved
  2 km north and the plan recomputed warm-started with the previous Stage-1 primal AND
  dual solution (then Stage 2 confirms theta; further insertions would run if needed).
  ``case1_replan_s_by_direction`` has the same for moves north, south, east and west.
* ``case2_cold_s``: Algorithm 2.1 on case study 2 (3D, no wind, storm ellipsoid, altitude
  block FL360-11,500 m; Hermite-Simpson, N_s = 40).
* the costs, mode sequences, switch times and iterations found, next to the thesis's
  (Tables 2.1 and 2.2), and the CPU time of each worker (a busy machine inflates wall time).
* ``openap_top_s``: where the optional ``openap-top`` package (``openap.top``, or its
  renamed successor ``opentop``) is importable (in this
  interpreter or the one given by ``--openap-top-python``; never a project dependency),
  the wall time of its A320 cruise optimisation over the same 400 km (between two
  points on the 50th parallel 400 km apart), in the same run; null with a reason otherwise.

Goals of the issue on the project's 2-core machine: case 1 cold <= 10 s, re-plan <= 0.5 s,
case 2 <= 30 s.

Usage, from the workspace root:

    PYTHONPATH=src/atm_trajectory .venv/bin/python benchmarks/bench_trajectory.py --out
        benchmarks/results/bench_trajectory.json

Exit status: 0 when both case studies were measured, 1 when a measurement failed, 2 on bad
arguments.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import (  # noqa: E402
    REPO_ROOT,
    ContentionMeter,
    emit_worker_result,
    format_table,
    load_average,
    machine_info,
    run_measured,
    worker_result,
    write_json,
)

GOALS = {"case1_cold_s": 10.0, "case1_replan_s": 0.5, "case2_cold_s": 30.0}
THESIS = {
    1: [
        {"modes": [2], "times_s": [1622.0], "cost": 214.23},
        {"modes": [2, 1, 2], "times_s": [29.52, 379.68, 1504.2], "cost": 202.97},
    ],
    2: [
        {"modes": [2], "times_s": [1828.0], "cost": 241.61},
        {"modes": [3, 2], "times_s": [1705.0, 1728.0], "cost": 227.09},
    ],
}
REPLAN_MOVES = {
    "north": (0.0, 2000.0),
    "south": (0.0, -2000.0),
    "east": (2000.0, 0.0),
    "west": (-2000.0, 0.0),
}


# ---------------------------------------------------------------------------- workers
def _plan_summary(plan) -> dict[str, Any]:
    return {
        "status": plan.status.name,
        "algorithm_status": plan.algorithm_status,
        "message": plan.message,
        "cost": plan.cost,
        "cost_terms": plan.cost_terms,
        "modes": list(plan.mode_sequence),
        "switch_times_s": [float(v) for v in plan.switch_times],
        "final_time_s": plan.final_time,
        "theta": plan.theta,
        "iterations": [
            {
                "iteration": r.iteration,
                "modes": list(r.modes),
                "switch_times_s": [float(v) for v in r.switch_times],
                "final_time_s": r.final_time,
                "cost": r.cost,
                "nlp_cost": r.nlp_cost,
                "theta": r.theta,
                "stage1_s": round(r.stage1_time, 3),
                "stage2_s": round(r.stage2_time, 3),
                "stage1_ipopt_iterations": r.stage1_iterations,
                "backoff_rounds": r.backoff_rounds,
                "warm_started": r.warm_started,
                "inserted": None
                if r.insertion is None
                else {
                    "mode": r.insertion.mode,
                    "time_s": r.insertion.time,
                    "theta0": r.insertion.theta,
                },
                "armijo_step_s": r.armijo_step,
            }
            for r in plan.iterations
        ],
    }


def case_worker(number: int) -> dict[str, Any]:
    """One cold case study (and, for case 1, the warm re-plans) in this fresh interpreter."""
    started_cpu, started = time.process_time(), time.perf_counter()
    import numpy as np

    from atm_trajectory.cases import case_study, run
    from atm_trajectory.obstacles import EllipsoidObstacle
    from atm_trajectory.planner import TrajectoryPlanner

    case = case_study(number)
    import_s = time.perf_counter() - started
    planner = TrajectoryPlanner(case.settings)
    cpu0, t0 = time.process_time(), time.perf_counter()
    plan = run(case, planner)
    result = {
        "case": number,
        "import_s": import_s,
        "cold_s": time.perf_counter() - t0,
        "cold_cpu_s": time.process_time() - cpu0,
        "plan": _plan_summary(plan),
    }
    if number == 1 and plan.ok:
        t = time.perf_counter()
        planner.prepare_replan(plan)
        result["prepare_replan_s"] = time.perf_counter() - t
        replans = {}
        for name, (east, north) in REPLAN_MOVES.items():
            moved = EllipsoidObstacle(
                case.obstacles[0].center + np.array([east, north, 0.0]),
                case.obstacles[0].shape_matrix,
            )
            before = planner.check(plan, [moved])
            cpu, t = time.process_time(), time.perf_counter()
            replanned = planner.plan(case.initial, case.goal, case.wind, [moved], previous=plan)
            elapsed, cpu = time.perf_counter() - t, time.process_time() - cpu
            after = planner.check(replanned, [moved])
            replans[name] = {
                "replan_s": elapsed,
                "replan_cpu_s": cpu,
                "old_plan_feasible": before.feasible,
                "new_plan_feasible": after.feasible,
                "stage1_ipopt_iterations": replanned.iterations[0].stage1_iterations,
                "warm_started": replanned.iterations[0].warm_started,
                "backoff_rounds": replanned.iterations[0].backoff_rounds,
                "stage1_s": replanned.iterations[0].stage1_time,
                "stage2_s": replanned.iterations[0].stage2_time,
                "plan": _plan_summary(replanned),
            }
        result["replans"] = replans
    result["worker_cpu_s"] = time.process_time() - started_cpu
    return result


def openap_top_worker() -> dict[str, Any]:
    """openap-top's A320 cruise optimisation over 400 km, timed (this interpreter must have it)."""
    t = time.perf_counter()
    try:
        from openap import top  # openap-top 1.x installs the openap.top namespace
    except ImportError:
        import opentop as top  # its 2.x successor, renamed

    import_s = time.perf_counter() - t
    # Two points on the 50th parallel 400 km apart (the case studies' 400 km leg).
    origin, destination = (50.0, 0.0), (50.0, 400.0 / (111.32 * 0.642788))
    t = time.perf_counter()
    optimizer = top.Cruise("A320", origin, destination, m0=0.8)
    flight = optimizer.trajectory(objective="fuel")
    elapsed = time.perf_counter() - t
    return {
        "import_s": import_s,
        "openap_top_s": elapsed,
        "points": int(len(flight)),
        "fuel_kg": float(flight.mass.iloc[0] - flight.mass.iloc[-1]) if "mass" in flight else None,
        "version": getattr(top, "__version__", None),
    }


# ---------------------------------------------------------------------------- driver
def _run_worker(
    arguments: list[str],
    python: str,
    scratch: pathlib.Path,
    name: str,
    timeout: float,
    extra_path: str | None = None,
) -> tuple[dict | None, str | None, Any]:
    env = dict(os.environ)
    path = [str(REPO_ROOT / "src" / "atm_trajectory")] + ([extra_path] if extra_path else [])
    env["PYTHONPATH"] = os.pathsep.join(
        path + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    run = run_measured(
        [python, str(pathlib.Path(__file__).resolve()), *arguments],
        timeout_s=timeout,
        log_path=scratch / f"{name}.log",
        env=env,
        cwd=REPO_ROOT,
    )
    result = worker_result(run.output)
    if run.returncode != 0 or result is None:
        return (
            None,
            f"worker {name} failed (exit {run.returncode}, timed out {run.timed_out}): "
            f"{run.tail()}",
            run,
        )
    return result, None, run


def run_benchmark(args: argparse.Namespace) -> int:
    info = machine_info()
    contention = ContentionMeter()
    scratch = pathlib.Path(tempfile.mkdtemp(prefix="bench_trajectory_"))
    figures: dict[str, Any] = {}
    details: dict[str, Any] = {}
    failures = []
    for number in (1, 2):
        result, error, run = _run_worker(
            ["--case-worker", str(number)], sys.executable, scratch, f"case{number}", args.timeout
        )
        if error:
            failures.append(error)
            figures[f"case{number}_cold_s"] = None
            continue
        details[f"case{number}"] = {
            **result,
            "worker_peak_rss_mb": run.peak_rss_mb,
            "thesis": THESIS[number],
        }
        figures[f"case{number}_cold_s"] = round(result["cold_s"], 3)
        figures[f"case{number}_cold_cpu_s"] = round(result["cold_cpu_s"], 3)
        figures[f"case{number}_cost"] = round(result["plan"]["cost"], 3)
        figures[f"case{number}_initial_cost"] = round(result["plan"]["iterations"][0]["cost"], 3)
        figures[f"case{number}_modes"] = result["plan"]["modes"]
        figures[f"case{number}_modes_by_iteration"] = [
            r["modes"] for r in result["plan"]["iterations"]
        ]
        figures[f"case{number}_thesis_costs"] = [it["cost"] for it in THESIS[number]]
        if number == 1 and "replans" in result:
            north = result["replans"]["north"]
            figures["case1_replan_s"] = round(north["replan_s"], 3)
            figures["case1_replan_cpu_s"] = round(north["replan_cpu_s"], 3)
            figures["case1_replan_s_by_direction"] = {
                k: round(v["replan_s"], 3) for k, v in result["replans"].items()
            }
            figures["case1_prepare_replan_s"] = round(result["prepare_replan_s"], 3)
            figures["case1_replan_cost"] = round(north["plan"]["cost"], 3)
    top_python = args.openap_top_python
    result, error, _ = _run_worker(
        ["--openap-top-worker"], top_python, scratch, "openap_top", args.timeout
    )
    if error and ("No module named" in error or "cannot import name 'top'" in error):
        figures["openap_top_s"] = None
        details["openap_top"] = {"reason": f"openap-top is not installed for {top_python}"}
    elif error:
        figures["openap_top_s"] = None
        details["openap_top"] = {"reason": error}
    else:
        figures["openap_top_s"] = round(result["openap_top_s"], 3)
        details["openap_top"] = {**result, "python": top_python}
    info["load_average_at_end"] = load_average()
    info["other_processes"] = contention.report()
    report = {
        **figures,
        "goals": {
            name: {
                "limit_s": limit,
                "met": None if figures.get(name) is None else figures[name] <= limit,
            }
            for name, limit in GOALS.items()
        },
        "machine": info,
        "method": {
            "cold": "fresh interpreter; imports timed apart (import_s); includes every solver "
            "build",
            "replan": "same process after the cold plan and prepare_replan(); storm moved 2 km; "
            "Stage 1 "
            "warm-started with the previous primal and dual solution, then Stage 2 (and dense "
            "checks)",
            "cost_units": "K_d=10 per km^2, K_m=0.5 per 10 kg of fuel burnt, K_t=0.1 per s (see "
            "a320.CostWeights)",
        },
        "details": details,
    }
    other = info["other_processes"].get("other_share")
    warnings = []
    if other is not None and other > 0.05:
        warnings.append(
            f"other processes used {100 * other:.0f} % of the machine during the run: wall times "
            "are "
            f"inflated; compare the *_cpu_s figures"
        )
    if warnings:
        report["warnings"] = warnings
    rows = [
        (
            name,
            "null" if figures.get(name) is None else f"{figures[name]}",
            f"goal <= {GOALS[name]} s" if name in GOALS else "",
        )
        for name in (
            "case1_cold_s",
            "case1_cold_cpu_s",
            "case1_replan_s",
            "case1_replan_cpu_s",
            "case1_prepare_replan_s",
            "case2_cold_s",
            "case2_cold_cpu_s",
            "openap_top_s",
        )
    ]
    rows += [
        (
            f"case{n}_cost",
            f"{figures.get(f'case{n}_initial_cost')} -> {figures.get(f'case{n}_cost')}",
            f"thesis {THESIS[n][0]['cost']} -> {THESIS[n][-1]['cost']}; modes "
            f"{figures.get(f'case{n}_modes_by_iteration')}",
        )
        for n in (1, 2)
    ]
    print(format_table(rows))
    for warning in warnings:
        print(f"WARNING: {warning}")
    if args.out:
        write_json(args.out, report)
        print(f"\nwrote {args.out}")
    if failures:
        print(f"\nFAILED (logs in {scratch}):\n" + "\n\n".join(failures), file=sys.stderr)
        return 1
    return 0


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--out", type=pathlib.Path, help="JSON file to write (its folder is created)"
    )
    parser.add_argument(
        "--timeout", type=float, default=900.0, help="wall-time limit of one worker [s]"
    )
    parser.add_argument(
        "--openap-top-python",
        default=os.environ.get("ATM_BENCH_OPENAP_TOP_PYTHON", sys.executable),
        help="interpreter that may have openap-top (never installed into the project venv)",
    )
    parser.add_argument("--case-worker", type=int, choices=(1, 2), help=argparse.SUPPRESS)
    parser.add_argument("--openap-top-worker", action="store_true", help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.case_worker:
        emit_worker_result(case_worker(args.case_worker))
        return 0
    if args.openap_top_worker:
        emit_worker_result(openap_top_worker())
        return 0
    return run_benchmark(args)


if __name__ == "__main__":
    sys.exit(main())
