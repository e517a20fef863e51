#!/usr/bin/env python3
"""Generate docs/FIDELITY.md: every figure the thesis reports, beside ours.

Each row gives the thesis's value, ours, the reading of the thesis it rests on, the
command that reproduces it and, where the two differ, why. Rows are computed here from the
cores (no ROS), except the ones that are benchmarks in their own right (the conflict
grid-refinement study and the JFK seed ensemble), which are read from their results files
and name the command that rewrites those.

Tiers:

* ``fast`` rows (Example 3.2, the quadrotor's N = 60, JFK seed 0 on the default scenario:
  t_s*, window, holds, delays) take a few seconds; ``--fast`` recomputes only these and
  ``tests/test_fidelity_report.py`` checks them against the committed report;
* ``full`` rows (Tables 2.1-2.2, Fig. 3.3, Figs. 4.5-4.6) solve trajectories and tables
  (about two minutes);
* ``results`` rows are read from ``benchmarks/results/bench_reach_refinement.json`` and
  ``benchmarks/results/bench_jfk_ensemble.json``.

Usage, from the workspace root:

    make fidelity                                     # the whole report
    .venv/bin/python benchmarks/fidelity.py --fast --out /tmp/fast.md   # the fast rows only

Exit status 0 on success.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import sys
from collections.abc import Callable
from typing import Any

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
for _package in ("atm_common", "atm_reach", "atm_runway", "atm_trajectory", "atm_sim"):
    _path = str(REPO_ROOT / "src" / _package)
    if _path not in sys.path:
        sys.path.insert(0, _path)

import numpy as np  # noqa: E402

KM = 1000.0
MINUTE = 60.0
RESULTS = REPO_ROOT / "benchmarks" / "results"
MAKE = "`make fidelity`"


@dataclasses.dataclass(frozen=True)
class Row:
    """One line of the report (every field is already formatted text)."""

    key: str
    figure: str
    thesis: str
    ours: str
    reading: str
    command: str
    difference: str
    tier: str

    def markdown(self) -> str:
        cells = [
            self.key,
            self.figure,
            self.thesis,
            self.ours,
            self.reading,
            self.command,
            self.difference,
        ]
        return "| " + " | ".join(c.replace("|", "/") for c in cells) + " |"


# ----------------------------------------------------------------------------- fast rows


def example32_rows() -> list[Row]:
    """Example 3.2: r*(q1, v0) on the grid against the thesis's closed form (N = 1)."""
    from atm_reach.models.example32 import Example32Parameters, solve_example

    parameters = Example32Parameters()
    grid, result = solve_example(parameters)
    v = grid.points(1)
    a = np.abs(v)
    closed = np.where(
        a <= 0.25, 1.0, np.where(a <= 0.5, 0.125, np.where(a <= 0.625, 0.625 - a, 0.0))
    )
    q1 = result.values[1][0]
    node = int(np.argmin(np.abs(v - 0.55)))
    command = "`python -m pytest tests/test_reach_example32.py`"
    return [
        Row(
            "ex32-q1",
            "Example 3.2: r*(q1, v0), N = 1",
            "1, 1/8, 5/8 - abs(v0), 0 on the four bands",
            f"max abs difference {float(np.max(np.abs(q1 - closed))):.1e} over {v.size} nodes",
            "uniform eta on [-1, 1], K = [-1/4, 1/4], K' = [-2, 2]",
            command,
            "none",
            "fast",
        ),
        Row(
            "ex32-v055",
            f"Example 3.2: r*(q1, v0) at the node v0 = {v[node]:.4f}",
            f"{float(closed[node]):.4f} (5/8 - v0)",
            f"{float(q1[node]):.4f}",
            "as above",
            command,
            "none",
            "fast",
        ),
    ]


def quadrotor_rows() -> list[Row]:
    """Section 4.3: iterations to the stationary value (sup-norm change <= 1e-8)."""
    from atm_reach.models.quadrotor import QuadrotorParameters, solve_quadrotor

    parameters = QuadrotorParameters()
    _, result = solve_quadrotor(parameters)
    return [
        Row(
            "quad-N",
            "Quadrotor game: iterations to a stationary value",
            "N = 60",
            f"N = {int(result.iterations)} ({'converged' if result.converged else 'not converged'}"
            f", tolerance {parameters.tolerance:g})",
            "sup-norm change <= 1e-8 (the thesis writes e^-8; read as 10^-8); "
            f"{parameters.shape[0]} x {parameters.shape[1]} grid, CELL kernel",
            "`python -m atm_reach.build quadrotor`",
            "the count depends on the grid and kernel integration, which the thesis does not "
            "give; the stopping rule is the same",
            "fast",
        )
    ]


def jfk_rows() -> list[Row]:
    """Section 5.4 on the default scenario, arrival seed 0 (Stage 1 and Stage 2)."""
    from atm_common.units import format_clock
    from atm_runway.jfk import THESIS_FIGURES, jfk_case, run_stage2

    case = jfk_case()
    plan = case.plan
    sweep = run_stage2(case, reuse_equal_partitions=True)
    best = sweep.best
    assert best is not None
    entry_fix = int(sum(int(h.sum()) for h in sweep.merge.holds))
    window = " - ".join(format_clock(t)[:5] for t in plan.switch_window)
    thesis_window = " - ".join(format_clock(t)[:5] for t in THESIS_FIGURES["switch_window"])
    command = "`python benchmarks/bench_runway.py --out jfk.json --seed 0`"
    one_draw = (
        "seed 0 is one draw of the arrivals (see the ensemble rows); the thesis does not "
        "give its arrival times"
    )
    return [
        Row(
            "jfk-window",
            "JFK switch window (Stage 1)",
            thesis_window,
            window,
            "synthetic veering wind of the default scenario, 21:00 keyframe 345 deg / 14 kt; "
            "limits of section 5.4",
            command,
            "the thesis gives the window but not the wind; the keyframes are ours, built to "
            "reproduce the stated window (21:00 at 14 kt): an input reconstructed from the "
            "thesis, not an output fitted",
            "fast",
        ),
        Row(
            "jfk-first-infeasible",
            "JFK: {22L, 22R} infeasible from",
            "21:00",
            format_clock(plan.first_infeasibility)[:8],
            "feasibility level 0.5 of the forecast wind",
            command,
            "as above",
            "fast",
        ),
        Row(
            "jfk-ts",
            "JFK optimal switch time t_s* (seed 0)",
            format_clock(THESIS_FIGURES["best_switch_time"])[:5],
            format_clock(best.switch_time)[:5],
            "exact Stage 2 over the 1-min grid of the window",
            command,
            one_draw,
            "fast",
        ),
        Row(
            "jfk-final-holds",
            "JFK holds before the final edge at t_s* (Problem 5.8, seed 0)",
            f"{THESIS_FIGURES['holds_at_best']} (at {THESIS_FIGURES['hold_node']})",
            f"{best.final_edge_holds} ("
            + ", ".join(
                f"{node} {count}"
                for node, count in sorted(best.holds_by_node().items())
                if node in ("v4", "v5", "v6")
            )
            + ")",
            "the thesis's holds are those of Problem 5.8, at the merge fixes before the final "
            "edge",
            command,
            one_draw,
            "fast",
        ),
        Row(
            "jfk-entry-holds",
            "JFK holds at the entry fixes (Problem 5.7, seed 0)",
            "not reported",
            str(entry_fix),
            "Problem 5.7 spaces the merge-fix crossings; its holds are flown at v1-v3",
            command,
            "the thesis reports no Problem 5.7 holds; kept apart from the row above",
            "fast",
        ),
        Row(
            "jfk-delayed",
            "JFK aircraft delayed at t_s* (seed 0)",
            f"{THESIS_FIGURES['delayed_count']} of {THESIS_FIGURES['landed_count']}",
            f"{best.delayed_count} of {len(best.plans)}",
            "delay = landing later than nominal",
            command,
            one_draw + "; the thesis says 85 aircraft twice and '9 of 83' once",
            "fast",
        ),
        Row(
            "jfk-max-delay",
            "JFK largest delay at t_s* (seed 0)",
            f"{THESIS_FIGURES['max_delay'] / MINUTE:.2f} min",
            f"{float(np.max(best.delays)) / MINUTE:.2f} min",
            "as above",
            command,
            one_draw,
            "fast",
        ),
    ]


# ----------------------------------------------------------------------------- full rows


def trajectory_rows() -> list[Row]:
    """Tables 2.1-2.2: Algorithm 2.1 on case studies 1 and 2, in the readings at issue."""
    from atm_trajectory.cases import FL360, case_study, run

    def solve(number: int, **options: Any) -> Any:
        return run(case_study(number, **options))

    def describe(plan: Any) -> str:
        iterations = " -> ".join(
            f"{tuple(r.modes)} {r.cost:.2f}" for r in plan.iterations if r.cost is not None
        )
        return (
            f"{tuple(plan.mode_sequence)} at {plan.cost:.2f} (switch times "
            f"{', '.join(f'{t:.0f}' for t in plan.switch_times)} s; iterations {iterations})"
        )

    rows = []
    euler = solve(1, scheme="euler")
    hermite = solve(1)
    command = "`python -m atm_trajectory.cases --case 1 [--scheme euler]`"
    rows.append(
        Row(
            "t21-euler",
            "Table 2.1, case 1: final sequence and cost",
            "(2, 1, 2) at 202.97 (from (2) at 214.23)",
            describe(euler),
            "Euler transcription (the thesis's scheme for case 1; an option here), 40 samples "
            "per mode",
            command,
            "a mode of 0 s is not a manoeuvre: under Euler the first mode-2 segment shrinks to "
            "nothing and the sequence reads (1, 2)",
            "full",
        )
    )
    rows.append(
        Row(
            "t21-hs",
            "Table 2.1, case 1 (Hermite-Simpson)",
            "(2, 1, 2) at 202.97",
            describe(hermite),
            "Hermite-Simpson collocation (our default): the mode sequence does not hinge on "
            "the Euler step",
            command,
            "the A320 model (OpenAP/BADA-like coefficients) and the wind field are ours",
            "full",
        )
    )
    ceiling_only = solve(2)
    floor = solve(2, min_altitude=FL360)
    command = "`python -m atm_trajectory.cases --case 2 [--min-altitude 10972.8]`"
    rows.append(
        Row(
            "t22-ceiling",
            "Table 2.2, case 2 without a floor",
            "(3, 2) at 227.09 (from (2) at 241.61)",
            describe(ceiling_only),
            "only the 11,500 m ceiling the thesis states (our default); Hermite-Simpson",
            command,
            "a zero-length first mode 2 of (2, 3, 2) is the thesis's (3, 2); model terms ours",
            "full",
        )
    )
    rows.append(
        Row(
            "t22-floor",
            "Table 2.2, case 2 with an FL360 floor",
            "(3, 2) at 227.09",
            describe(floor),
            "an FL360 floor the thesis does not state (an option of ours)",
            command,
            "the floor forbids passing under the storm and changes the sequence",
            "full",
        )
    )
    return rows


CONFLICT_STATE = (6.79 * KM, 2.55 * KM, 3 * math.pi / 4)


def conflict_rows() -> list[Row]:
    """Fig. 3.3(a): the minmax collision probability at (6.79 km, 2.55 km, 3 pi/4)."""
    from atm_reach.problems import PROBLEMS
    from atm_reach.query import PolicyLookup

    table = PROBLEMS["conflict"].build(PROBLEMS["conflict"].defaults, None)
    value = float(
        PolicyLookup(table).query(np.array([CONFLICT_STATE]), table.n_steps).probability[0]
    )
    kernel = table.metadata["kernel"]
    rows = [
        Row(
            "fig33",
            "Fig. 3.3: minmax collision probability at (6.79 km, 2.55 km, 3 pi/4)",
            "0.013",
            f"{value:.4f} (table, 90 x 67 x 65; window {kernel['position_window']}, tail "
            f"{kernel['max_tail_mass_per_step']:.1e} per step)",
            "sigma = 0.73 km/min held over a step (s_w = 73 m), sigma_a = 0.26 rad/min as a "
            "turn-rate std; out of domain = conflict-free",
            "`python -m atm_reach.build conflict`",
            "grid discretisation: the value falls with refinement (rows below), the closed-"
            "loop Monte Carlo of the table's policies is far lower; the thesis's grid "
            "resolution and noise reading are not stated exactly",
            "full",
        )
    ]
    path = RESULTS / "bench_reach_refinement.json"
    if not path.exists():
        rows.append(
            Row(
                "fig33-refine",
                "Fig. 3.3 grid refinement",
                "0.013",
                "not computed yet",
                "-",
                "`python benchmarks/bench_reach.py --refinement-by-reading "
                "benchmarks/results/bench_reach_refinement.json`",
                "-",
                "results",
            )
        )
        return rows
    study = json.loads(path.read_text())["refinement_by_reading"]
    for entry in study:
        key = f"fig33-{entry['reading'].replace('_', '-')}-x{entry['factor']:g}"
        if "skipped" in entry:
            ours = f"not computed: {entry['skipped']}"
        else:
            ours = (
                f"{entry['value']:.4f}; Monte Carlo {entry['monte_carlo']:.4f} +- "
                f"{entry['monte_carlo_stderr']:.4f} (window {entry['position_window']}, tail "
                f"{entry['max_tail_mass_per_step']:.1e})"
            )
        rows.append(
            Row(
                key,
                f"Fig. 3.3 state, {entry['reading'].replace('_', ' ')}, grid x{entry['factor']:g}",
                "0.013",
                ours,
                f"s_w = {entry['wind_displacement_std_m']:.0f} m, s_h = "
                f"{entry['heading_noise_std_rad']:.3f} rad per step; "
                f"{'x'.join(map(str, entry['shape']))}",
                "`python benchmarks/bench_reach.py --refinement-by-reading "
                "benchmarks/results/bench_reach_refinement.json`",
                "see the table row: the thesis gives one grid and an ambiguous sigma",
                "results",
            )
        )
    return rows


def weather_rows() -> list[Row]:
    """Figs. 4.5-4.6: case studies 1 and 2 at their reference states, reading by reading."""
    from atm_reach.models.weather import WEATHER_VARIANTS, variant_value

    rows = []
    for name, variant in WEATHER_VARIANTS.items():
        value = variant_value(name)
        rows.append(
            Row(
                f"wx-{name}",
                variant.figure,
                f"{variant.thesis:.4f}",
                f"{value:.4f}",
                variant.reading + (" (default)" if variant.default else ""),
                f'`python -c "from atm_reach.models.weather import variant_value; '
                f"print(variant_value('{name}'))\"`",
                variant.difference,
                "full",
            )
        )
    return rows


def ensemble_rows() -> list[Row]:
    """JFK over 100 arrival seeds: medians, 10-90 % ranges, the thesis's percentiles."""
    from atm_common.units import format_clock

    path = RESULTS / "bench_jfk_ensemble.json"
    command = (
        "`python benchmarks/bench_jfk_ensemble.py --out benchmarks/results/"
        "bench_jfk_ensemble.json`"
    )
    if not path.exists():
        return [
            Row(
                "jfk-ensemble",
                "JFK seed ensemble",
                "-",
                "not computed yet",
                "-",
                command,
                "-",
                "results",
            )
        ]
    report = json.loads(path.read_text())
    summary = report["summary"]
    seeds = f"{summary['feasible_seeds']} feasible of {summary['seeds']} seeds"

    def ordinal(value: float) -> str:
        if not np.isfinite(value):
            return "unknown"
        n = int(round(value))
        suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
        return f"{n}{suffix}"

    def spread(key: str, clock: bool = False, unit: str = "") -> str:
        entry = summary[key]
        show = (lambda v: format_clock(v)[:5]) if clock else (lambda v: f"{v:.3g}{unit}")
        text = f"median {show(entry['median'])}, 10-90 % {show(entry['p10'])}-{show(entry['p90'])}"
        if "thesis_percentile" in entry:
            text += f"; thesis at the {ordinal(entry['thesis_percentile'])} percentile"
        return text

    seed0_rank = summary.get("seed_0_percentiles", {}).get("final_edge_holds", float("nan"))
    rows = [
        Row(
            "jfk-ens-ts",
            "JFK t_s* over arrival seeds",
            "20:37",
            spread("best_switch_time_s", clock=True),
            seeds,
            command,
            "t_s* follows the draw of arrivals; the thesis's traffic is not given",
            "results",
        ),
        Row(
            "jfk-ens-final-holds",
            "JFK final-edge holds (Problem 5.8) over seeds",
            "5",
            spread("final_edge_holds"),
            seeds,
            command,
            f"seed 0 at the {ordinal(seed0_rank)} percentile",
            "results",
        ),
        Row(
            "jfk-ens-entry-holds",
            "JFK entry-fix holds (Problem 5.7) over seeds",
            "not reported",
            spread("entry_fix_holds"),
            seeds,
            command,
            "not in the thesis",
            "results",
        ),
        Row(
            "jfk-ens-delayed",
            "JFK delayed aircraft over seeds",
            "9",
            spread("delayed_count"),
            seeds,
            command,
            "as above",
            "results",
        ),
        Row(
            "jfk-ens-max-delay",
            "JFK largest delay over seeds",
            "2.25 min",
            spread("max_delay_min", unit=" min"),
            seeds,
            command,
            "as above",
            "results",
        ),
    ]
    sensitivity = summary.get("sensitivity")
    if sensitivity:
        rows.append(
            Row(
                "jfk-ens-sensitivity",
                "JFK sensitivity: t_s* in 20:35-20:38 under U[-0.5, 0.5] min entry-time noise",
                f"{sensitivity['thesis_fraction_in_band']:.0%}",
                f"{sensitivity['fraction_in_thesis_band']:.0%} in the thesis's band; "
                f"{sensitivity['fraction_within_band_width_of_own_best']:.0%} within 1.5 min of "
                f"each seed's own t_s*",
                f"{sensitivity['runs_per_seed']} perturbed run(s) on each of "
                f"{summary['feasible_seeds']} seeds ({sensitivity['runs']} runs)",
                command,
                "our t_s* lies elsewhere for most draws, so the thesis's band is rarely hit; "
                "the band around our own t_s* is the like-for-like comparison",
                "results",
            )
        )
        rows.append(
            Row(
                "jfk-ens-sensitivity-holds",
                "JFK sensitivity: most final-edge holds of any run",
                str(sensitivity["thesis_max_holds"]),
                str(sensitivity["max_final_edge_holds"]),
                "as above",
                command,
                "the maximum over many draws grows with their number",
                "results",
            )
        )
    return rows


SECTIONS: list[tuple[str, str, Callable[[], list[Row]]]] = [
    ("Chapter 2: Tables 2.1-2.2 (Algorithm 2.1)", "full", trajectory_rows),
    ("Chapter 3: Example 3.2", "fast", example32_rows),
    ("Chapter 3: Fig. 3.3 (pairwise conflict)", "full", conflict_rows),
    ("Chapter 4: Figs. 4.5-4.6 (weather case studies)", "full", weather_rows),
    ("Chapter 4: the quadrotor game", "fast", quadrotor_rows),
    ("Chapter 5: JFK, arrival seed 0", "fast", jfk_rows),
    ("Chapter 5: JFK over 100 arrival seeds", "results", ensemble_rows),
]

HEADER = """# Fidelity report: the thesis's figures beside ours

Generated by `benchmarks/fidelity.py` (`make fidelity`); do not edit by hand.
`tests/test_fidelity_report.py` regenerates the fast rows and compares them with this file.
Values are ours on this machine's build; "reading" names how an ambiguous statement of the
thesis was read, and the last column says why a figure differs where it does. No parameter
or seed was tuned to meet a thesis figure.
"""

COLUMNS = (
    "| key | figure | thesis | ours | reading | reproduce | difference |\n"
    "|---|---|---|---|---|---|---|"
)


def generate(fast: bool) -> str:
    """The report's Markdown (only the fast sections when ``fast``)."""
    parts = [HEADER]
    for title, tier, build in SECTIONS:
        if fast and tier != "fast":
            continue
        parts.append(f"## {title}\n")
        parts.append(COLUMNS)
        parts.extend(row.markdown() for row in build())
        parts.append("")
    return "\n".join(parts) + "\n"


def rows_by_key(text: str) -> dict[str, str]:
    """Table lines of a report keyed by their first cell."""
    rows = {}
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("| key "):
            rows[line.split("|")[1].strip()] = line
    return rows


def fast_keys() -> set[str]:
    return {"ex32-q1", "ex32-v055", "quad-N"} | {
        "jfk-window",
        "jfk-first-infeasible",
        "jfk-ts",
        "jfk-final-holds",
        "jfk-entry-holds",
        "jfk-delayed",
        "jfk-max-delay",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--out", type=pathlib.Path, default=REPO_ROOT / "docs" / "FIDELITY.md", help="report"
    )
    parser.add_argument("--fast", action="store_true", help="only the fast rows")
    args = parser.parse_args(argv)
    text = generate(args.fast)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out} ({len(rows_by_key(text))} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
