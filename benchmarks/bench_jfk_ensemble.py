#!/usr/bin/env python3
"""The JFK case of thesis section 5.4 over a seed ensemble of arrival draws.

One arrival seed is one draw of the traffic (the thesis's type mix and per-15-minute
counts, random entry times and types), so a single seed's t_s*, holds and delays say little
about how the thesis's figures compare with ours. For each seed of ``--seeds`` (default
0..99) this runs Stage 1 (the switch window from the wind, identical for every seed) and
Stage 2 over the window's 1-minute grid (``atm_runway.jfk.run_stage2`` with equal
partitions solved once), and records at t_s*:

* ``final_edge_holds``: Problem 5.8 holds, before the final edge to the runways (what the
  thesis's "5 holding patterns" count); ``entry_fix_holds``: Problem 5.7 holds at the entry
  fixes (the merge stage), reported apart; ``holds`` their sum;
* ``delayed_count``, ``max_delay_min``, ``aircraft``;
* the sensitivity study on the same seed: ``--sensitivity-runs`` repetitions of Stage 2
  with every entry time moved by U[-0.5, 0.5] min (``atm_runway.jfk.sensitivity_study``),
  pooled over the ensemble: the fraction of t_s* inside the thesis's band 20:35-20:38,
  inside a band of the same width around each seed's own t_s*, and the most final-edge
  holds of any run.

The summary gives, per figure, the median, the 10-90 % range over feasible seeds, and the
percentile of the thesis's figure in our distribution (mid-rank: the share of seeds below
it plus half the share equal to it). Nothing here is tuned to a thesis figure: the seeds
are consecutive integers and the wind is the scenario's.

Usage, from the workspace root (100 seeds, one perturbed run each: 10-30 min on the shared
2-core machine; ``--quick``: 10 seeds, 2 sensitivity runs each, 1-2 min):

    .venv/bin/python benchmarks/bench_jfk_ensemble.py --out \
        benchmarks/results/bench_jfk_ensemble.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import REPO_ROOT, machine_info, write_json  # noqa: E402

for _source in ("atm_common", "atm_runway"):
    _path = str(REPO_ROOT / "src" / _source)
    if _path not in sys.path:
        sys.path.insert(0, _path)

from atm_common.units import MINUTE, format_clock, parse_clock  # noqa: E402
from atm_runway.jfk import (  # noqa: E402
    THESIS_FIGURES,
    JfkCaseSettings,
    jfk_case,
    run_stage2,
    sensitivity_study,
)

#: The thesis's figure for each per-seed quantity (clock times in seconds since midnight).
THESIS = {
    "best_switch_time_s": THESIS_FIGURES["best_switch_time"],
    "final_edge_holds": THESIS_FIGURES["holds_at_best"],
    "delayed_count": THESIS_FIGURES["delayed_count"],
    "max_delay_min": THESIS_FIGURES["max_delay"] / MINUTE,
    "aircraft": 85,
}


def percentile_of(values: np.ndarray, figure: float) -> float:
    """Mid-rank percentile [%] of ``figure`` among ``values``."""
    values = np.asarray(values, dtype=float)
    below = np.mean(values < figure - 1e-9)
    equal = np.mean(np.abs(values - figure) <= 1e-9)
    return float(100.0 * (below + 0.5 * equal))


def seed_row(seed: int, sensitivity_runs: int) -> dict[str, Any]:
    """Stage 1 and 2 of the JFK case for one arrival seed, and its sensitivity study."""
    case = jfk_case(dataclasses.replace(JfkCaseSettings(), seed=seed))
    plan = case.plan
    row: dict[str, Any] = {
        "seed": seed,
        "aircraft": len(case.arrivals),
        "switch_window": [format_clock(t) for t in plan.switch_window],
        "first_infeasibility": format_clock(plan.first_infeasibility),
    }
    sweep = run_stage2(case, reuse_equal_partitions=True)
    best = sweep.best
    if best is None:
        row["feasible"] = False
        return row
    entry_fix = int(sum(int(h.sum()) for h in sweep.merge.holds))
    row.update(
        feasible=True,
        best_switch_time=format_clock(best.switch_time),
        best_switch_time_s=float(best.switch_time),
        holds=int(best.total_holds),
        final_edge_holds=int(best.final_edge_holds),
        entry_fix_holds=entry_fix,
        delayed_count=int(best.delayed_count),
        max_delay_min=float(np.max(best.delays)) / MINUTE,
    )
    if sensitivity_runs > 0:
        study = sensitivity_study(case, runs=sensitivity_runs, seed=1000 + seed)
        row["sensitivity"] = {
            "best_switch_time_s": [float(t) for t in study.best_switch_times],
            "final_edge_holds": [int(h) for h in study.final_edge_holds],
            "infeasible_runs": int(study.infeasible_runs),
        }
    return row


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians, 10-90 % ranges and the thesis figures' percentiles over the feasible seeds."""
    feasible = [r for r in rows if r.get("feasible")]
    summary: dict[str, Any] = {
        "seeds": len(rows),
        "feasible_seeds": len(feasible),
        "switch_windows": sorted({" - ".join(r["switch_window"]) for r in rows}),
        "first_infeasibility": sorted({r["first_infeasibility"] for r in rows}),
    }
    for key in (
        "best_switch_time_s",
        "final_edge_holds",
        "entry_fix_holds",
        "holds",
        "delayed_count",
        "max_delay_min",
        "aircraft",
    ):
        values = np.array([r[key] for r in feasible], dtype=float)
        entry: dict[str, Any] = {
            "median": float(np.median(values)),
            "p10": float(np.percentile(values, 10)),
            "p90": float(np.percentile(values, 90)),
            "min": float(values.min()),
            "max": float(values.max()),
        }
        if key in THESIS:
            entry["thesis"] = THESIS[key]
            entry["thesis_percentile"] = percentile_of(values, THESIS[key])
        if key == "best_switch_time_s":
            entry["as_clock"] = {
                k: format_clock(entry[k]) for k in ("median", "p10", "p90", "min", "max")
            }
        summary[key] = entry
    seed0 = next((r for r in rows if r["seed"] == 0 and r.get("feasible")), None)
    if seed0 is not None:
        ranks = {
            key: percentile_of(np.array([r[key] for r in feasible], dtype=float), seed0[key])
            for key in ("final_edge_holds", "delayed_count", "max_delay_min")
        }
        summary["seed_0_percentiles"] = ranks
    runs = [r["sensitivity"] for r in feasible if "sensitivity" in r]
    if runs:
        low, high = THESIS_FIGURES["sensitivity_band"]
        width = high - low
        times, own, holds = [], [], []
        for row, study in zip([r for r in feasible if "sensitivity" in r], runs):
            for t, h in zip(study["best_switch_time_s"], study["final_edge_holds"]):
                if np.isfinite(t):
                    times.append(t)
                    own.append(abs(t - row["best_switch_time_s"]) <= width / 2 + 1e-6)
                    holds.append(h)
        times_array = np.array(times)
        summary["sensitivity"] = {
            "runs_per_seed": len(runs[0]["best_switch_time_s"]),
            "runs": len(times),
            "infeasible_runs": int(sum(s["infeasible_runs"] for s in runs)),
            "thesis_band": [format_clock(low), format_clock(high)],
            "fraction_in_thesis_band": float(
                np.mean((times_array >= low - 1e-6) & (times_array <= high + 1e-6))
            ),
            "fraction_within_band_width_of_own_best": float(np.mean(own)),
            "thesis_fraction_in_band": THESIS_FIGURES["sensitivity_fraction_in_band"],
            "max_final_edge_holds": int(max(holds)) if holds else None,
            "thesis_max_holds": THESIS_FIGURES["sensitivity_max_holds"],
        }
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, required=True, help="JSON results file")
    parser.add_argument("--seeds", type=int, default=100, help="seeds 0..N-1 (default 100)")
    parser.add_argument(
        "--sensitivity-runs",
        type=int,
        default=1,
        help="perturbed runs per seed (default 1: 100 runs over the ensemble, the thesis's count)",
    )
    parser.add_argument(
        "--quick", action="store_true", help="the fast subset: 10 seeds, 2 runs each"
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="go on from the seeds an interrupted run left in OUT's .partial.json",
    )
    args = parser.parse_args(argv)
    seeds, runs = (10, 2) if args.quick else (args.seeds, args.sensitivity_runs)
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    partial = args.out.with_suffix(".partial.json")
    if args.resume and partial.exists():
        rows = json.loads(partial.read_text())["seeds"][:seeds]
        print(f"resuming after {len(rows)} seeds of {partial}", flush=True)
    for seed in range(len(rows), seeds):
        rows.append(seed_row(seed, runs))
        print(
            {k: rows[-1].get(k) for k in ("seed", "best_switch_time", "final_edge_holds")},
            flush=True,
        )
        write_json(args.out.with_suffix(".partial.json"), {"seeds": rows})
    args.out.with_suffix(".partial.json").unlink(missing_ok=True)
    report = {
        "benchmark": "bench_jfk_ensemble",
        "machine": machine_info(),
        "quick": bool(args.quick),
        "wall_s": round(time.perf_counter() - started, 1),
        "thesis_switch_window": [format_clock(t) for t in THESIS_FIGURES["switch_window"]],
        "thesis_first_infeasibility": format_clock(parse_clock("21:00")),
        "summary": summarise(rows),
        "seeds": rows,
    }
    write_json(args.out, report)
    summary = report["summary"]
    for key in ("best_switch_time_s", "final_edge_holds", "entry_fix_holds", "delayed_count"):
        entry = summary[key]
        print(
            f"{key}: median {entry['median']:g} (10-90 %: {entry['p10']:g}-{entry['p90']:g})"
            + (
                f", thesis {entry['thesis']:g} at {entry['thesis_percentile']:.0f} %"
                if "thesis" in entry
                else ""
            )
        )
    print(summary.get("sensitivity"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
