"""The JFK case study of thesis section 5.4 on the default scenario.

``atm_common``'s default scenario holds the JFK graph of Figure 5.2(b) (entry fixes v1-v3,
merge fixes v4-v6, v7 = {22L, 22R}, v8 = {31L, 31R}), 85 arrivals between 20:00 and
22:00 drawn with the thesis's type mix and per-15-minute counts (seeded), and a surface
wind that veers from 250 deg / 8 kt to 010 deg / 16 kt with a 3 kt forecast error.
The case runs Stage 1 on that wind (initial configuration {22L, 22R}, candidate
{31L, 31R}) to find lambda and the switch window, then Stage 2 over the window's
1-minute grid. ``sensitivity_study`` repeats Stage 2 with every entry time perturbed by
U[-0.5, 0.5] min, as the thesis did.

Thesis figures for comparison are in ``THESIS_FIGURES`` (clock times in seconds since
midnight, durations in seconds).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from atm_common.airspace import AirspaceGraph, ArrivalSpec
from atm_common.scenario import Scenario, default_scenario
from atm_common.units import MINUTE, parse_clock

from .schedule import Stage2Settings, SwitchSweep, sweep_switch_times
from .wind_feasibility import ConfigurationPlan, WindLimits, plan_from_wind_model

#: What section 5.4 reports [s for times and durations].
THESIS_FIGURES = {
    "switch_window": (parse_clock("20:30"), parse_clock("21:30")),
    "first_infeasibility": parse_clock("21:00"),
    "best_switch_time": parse_clock("20:37"),
    "holds_at_best": 5,
    "hold_node": "v4",
    "delayed_count": 9,
    "landed_count": 83,
    "max_delay": 2.25 * MINUTE,
    "sensitivity_band": (parse_clock("20:35"), parse_clock("20:38")),
    "sensitivity_fraction_in_band": 0.81,
    "sensitivity_max_holds": 6,
    "cplex_mean_solve_time": 0.99,
}

INITIAL_CONFIGURATION = ("22L", "22R")
NEXT_CONFIGURATIONS = (("31L", "31R"),)


@dataclass(frozen=True)
class JfkCaseSettings:
    """How the JFK case is set up.

    Attributes:
        seed: seeds the scenario's random arrivals (the simulator's ``seed`` parameter).
        wind_limits: Stage-1 thresholds, lambda_w, delta_w, grid.
        stage2: Stage-2 settings.
        horizon: planning horizon [t_0, t_f] [s] (20:00-22:00).
    """

    seed: int = 0
    wind_limits: WindLimits = WindLimits()
    stage2: Stage2Settings = field(default_factory=Stage2Settings)
    horizon: tuple[float, float] = (parse_clock("20:00"), parse_clock("22:00"))


@dataclass(frozen=True)
class JfkCase:
    """The case's inputs after Stage 1.

    Attributes:
        scenario: the default scenario drawn with ``settings.seed``.
        graph: its airspace graph.
        arrivals: its arrivals in the horizon.
        plan: the Stage-1 configuration plan (lambda, window, switch times).
        settings: how it was set up.
    """

    scenario: Scenario
    graph: AirspaceGraph
    arrivals: tuple[ArrivalSpec, ...]
    plan: ConfigurationPlan
    settings: JfkCaseSettings


def jfk_case(settings: JfkCaseSettings = JfkCaseSettings()) -> JfkCase:
    """Build the JFK case from the default scenario and run Stage 1 on its wind."""
    scenario = default_scenario(seed=settings.seed)
    if scenario.arrivals is None:
        raise ValueError("the default scenario has no arrivals")
    start, end = settings.horizon
    plan = plan_from_wind_model(
        scenario.wind,
        scenario.arrivals.airport,
        INITIAL_CONFIGURATION,
        NEXT_CONFIGURATIONS,
        start,
        end,
        settings.wind_limits,
    )
    arrivals = tuple(a for a in scenario.arrivals.aircraft if start <= a.entry_time <= end)
    return JfkCase(scenario, scenario.arrivals.graph, arrivals, plan, settings)


def run_stage2(
    case: JfkCase,
    arrivals: Sequence[ArrivalSpec] | None = None,
    stage2: Stage2Settings | None = None,
    keep_results: bool = False,
    reuse_equal_partitions: bool = False,
) -> SwitchSweep:
    """Stage 2 of the case over its switch times (optionally on other arrivals or settings)."""
    if not case.plan.feasible or not case.plan.next:
        raise ValueError(
            f"Stage 1 gives no switch to optimise: {case.plan.message or 'no switch needed'}"
        )
    return sweep_switch_times(
        case.graph,
        case.arrivals if arrivals is None else arrivals,
        case.plan.initial,
        case.plan.next,
        case.plan.switch_times,
        stage2 or case.settings.stage2,
        keep_results,
        reuse_equal_partitions,
    )


def perturbed_arrivals(
    arrivals: Sequence[ArrivalSpec], rng: np.random.Generator, half_width: float = 0.5 * MINUTE
) -> tuple[ArrivalSpec, ...]:
    """The arrivals with every entry time moved by U[-half_width, half_width] [s], re-sorted."""
    offsets = rng.uniform(-half_width, half_width, size=len(arrivals))
    moved = [
        dataclasses.replace(a, entry_time=a.entry_time + float(d))
        for a, d in zip(arrivals, offsets)
    ]
    return tuple(sorted(moved, key=lambda a: a.entry_time))


@dataclass(frozen=True)
class SensitivityStudy:
    """Stage 2 repeated on perturbed entry times (section 5.4).

    Attributes:
        best_switch_times: t_s* of each run, shape (runs,) [s] (NaN where infeasible).
        holds: all holding patterns at t_s* per run (Problems 5.7 and 5.8), shape (runs,).
        final_edge_holds: the Problem 5.8 ones (at the merge fixes, before the final
            edge; the thesis's "holds at v4"), shape (runs,).
        delayed_counts: aircraft landing late at t_s* per run, shape (runs,).
        max_delays: largest delay at t_s* per run, shape (runs,) [s].
        savings: max J - min J over the grid per run, shape (runs,) [s-equivalent].
        infeasible_runs: runs with no feasible switch time.
    """

    best_switch_times: np.ndarray
    holds: np.ndarray
    final_edge_holds: np.ndarray
    delayed_counts: np.ndarray
    max_delays: np.ndarray
    savings: np.ndarray
    infeasible_runs: int

    def fraction_within(self, low: float, high: float) -> float:
        """Fraction of runs whose t_s* is in [low, high] [s]."""
        return float(
            np.mean(
                (self.best_switch_times >= low - 1e-6) & (self.best_switch_times <= high + 1e-6)
            )
        )


def sensitivity_study(
    case: JfkCase,
    runs: int = 100,
    seed: int = 1,
    half_width: float = 0.5 * MINUTE,
    stage2: Stage2Settings | None = None,
) -> SensitivityStudy:
    """Stage 2 on ``runs`` perturbations of the entry times, U[-half_width, half_width] [s] each.

    Each run solves Problem 5.8 once per distinct partition of the arrivals by the grid's
    switch times (``sweep_switch_times(reuse_equal_partitions=True)``): the same optima
    as solving every grid point.
    """
    rng = np.random.default_rng(seed)
    best, holds, final_holds, delayed, worst, savings = [], [], [], [], [], []
    infeasible = 0
    for _ in range(runs):
        sweep = run_stage2(
            case,
            perturbed_arrivals(case.arrivals, rng, half_width),
            stage2,
            reuse_equal_partitions=True,
        )
        if sweep.best is None:
            infeasible += 1
            best.append(np.nan)
            holds.append(-1)
            final_holds.append(-1)
            delayed.append(-1)
            worst.append(np.nan)
            savings.append(np.nan)
            continue
        finite = sweep.costs[np.isfinite(sweep.costs)]
        best.append(sweep.best.switch_time)
        holds.append(sweep.best.total_holds)
        final_holds.append(sweep.best.final_edge_holds)
        delayed.append(sweep.best.delayed_count)
        worst.append(float(np.max(sweep.best.delays)))
        savings.append(float(finite.max() - finite.min()))
    return SensitivityStudy(
        np.array(best),
        np.array(holds),
        np.array(final_holds),
        np.array(delayed),
        np.array(worst),
        np.array(savings),
        infeasible,
    )
