"""Column generation for free-order landing problems: the pricing against enumeration of every
walk it may take, the bound and the schedules against enumeration, the exhaustive oracle and
the subset programme."""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

from atm_runway import (
    LandingOrder,
    LandingProblem,
    MilpSettings,
    SolveStatus,
    separation_violations,
    solve_subsets,
)
from atm_runway.column_generation import Pricing, outside_limits, solve_by_columns

pytestmark = pytest.mark.unit

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))

from _landing_instances import brute_force_cost, generate_instance  # noqa: E402
from test_runway_subset_dp import enumerated_optimum, small_problem  # noqa: E402


def walks_least_cost(
    costs: np.ndarray, separation: np.ndarray, duals: np.ndarray
) -> tuple[np.ndarray, int]:
    """Per last aircraft, the least sum of c_j(t) - pi_j over every walk (j_1, t_1), ...,
    (j_m, t_m) with t_{k+1} >= t_k + S(j_k, j_{k+1}), j_{k+1} != j_k and j_{k+2} != j_k, by
    depth-first enumeration; and the number of walks."""
    n, horizon = costs.shape
    least = np.full(n, np.inf)
    count = 0
    stack = [((j,), t, costs[j, t] - duals[j]) for j in range(n) for t in range(horizon)]
    stack = [item for item in stack if np.isfinite(item[2])]
    while stack:
        walk, time, value = stack.pop()
        count += 1
        least[walk[-1]] = min(least[walk[-1]], value)
        for j in range(n):
            if j == walk[-1] or (len(walk) > 1 and j == walk[-2]):
                continue
            for t in range(time + int(separation[walk[-1], j]), horizon):
                if np.isfinite(costs[j, t]):
                    stack.append((walk + (j,), t, value + costs[j, t] - duals[j]))
    return least, count


@pytest.mark.parametrize("seed", range(6))
def test_pricing_matches_enumeration_of_walks(seed: int) -> None:
    rng = np.random.default_rng(4200 + seed)
    n, horizon = 4, 26
    costs = np.full((n, horizon), np.inf)
    for j in range(n):
        low = int(rng.integers(0, 12))
        high = min(horizon, low + int(rng.integers(6, 15)))
        target = int(rng.integers(low, high))
        times = np.arange(low, high)
        costs[j, low:high] = np.where(times >= target, 2.0 * (times - target), target - times)
    separation = rng.integers(3, 7, size=(n, n)).astype(np.int64)
    # the duals make long walks that come back to an aircraft worth taking
    duals = rng.uniform(2.0, 12.0, size=n)
    pricing = Pricing(costs, separation)
    least = pricing.solve(duals)
    expected, walks = walks_least_cost(costs, separation, duals)
    assert walks > 100
    np.testing.assert_allclose(least, expected, atol=1e-9)
    for last in range(n):
        if not np.isfinite(least[last]):
            continue
        column = pricing.column(last)
        assert column.aircraft[-1] == last
        value = sum(costs[j, t] - duals[j] for j, t in zip(column.aircraft, column.times))
        assert value == pytest.approx(least[last])
        for k in range(1, len(column.aircraft)):
            leader, trailer = column.aircraft[k - 1], column.aircraft[k]
            assert trailer != leader
            assert k < 2 or trailer != column.aircraft[k - 2]
            assert column.times[k] >= column.times[k - 1] + separation[leader, trailer]


@pytest.mark.parametrize("runways", [1, 2, 3])
@pytest.mark.parametrize("seed", range(3))
def test_columns_against_enumeration(runways: int, seed: int) -> None:
    problem = small_problem(seed, runways)
    truth = enumerated_optimum(problem)
    schedule = solve_by_columns(problem, MilpSettings(time_limit=30.0))
    assert schedule.ok and not separation_violations(problem, schedule)
    assert schedule.bound <= truth + 1e-6 <= schedule.cost + 2e-6
    if schedule.optimal:
        assert schedule.cost == pytest.approx(truth)


def test_columns_with_a_reward_for_landing_early() -> None:
    """Negative earliness costs: partitioning rows instead of covering ones, and no cut of the
    times by the greedy schedule's cost."""
    for seed in range(3):
        problem = small_problem(seed, 2, earliness=-1.0)
        truth = enumerated_optimum(problem)
        schedule = solve_by_columns(problem, MilpSettings(time_limit=30.0))
        assert schedule.ok and not separation_violations(problem, schedule)
        assert schedule.bound <= truth + 1e-6 <= schedule.cost + 2e-6


@pytest.mark.parametrize("runways", [1, 2, 3, 4])
def test_columns_against_the_exhaustive_oracle(runways: int) -> None:
    proven = 0
    for n in (7, 8, 9):
        instance = generate_instance(n, runways, 0, load=0.7)
        problem = instance.problem()
        truth = brute_force_cost(instance)
        schedule = solve_by_columns(problem, MilpSettings(time_limit=30.0))
        assert schedule.ok and not separation_violations(problem, schedule)
        assert schedule.bound <= truth + 1e-6 <= schedule.cost + 2e-6
        if schedule.optimal:
            assert schedule.cost == pytest.approx(truth)
            proven += 1
    assert proven >= 2  # the bound is tight on most of these


@pytest.mark.slow
@pytest.mark.parametrize("runways", [1, 2, 3, 4])
def test_optimal_as_the_subset_programme(runways: int) -> None:
    """10-12 aircraft: the bound, the enumeration within the gap and the integer master prove
    the optimum that the subset programme finds by exhaustion of its states."""
    for n, seed, load in ((10, 0, 0.7), (11, 1, 1.0), (12, 1, 1.0)):
        problem = generate_instance(n, runways, seed, load=load).problem()
        optimum = solve_subsets(problem)
        schedule = solve_by_columns(problem, MilpSettings(time_limit=60.0))
        assert optimum.optimal and schedule.ok
        assert not separation_violations(problem, schedule)
        assert schedule.bound <= optimum.cost + 1e-6 <= schedule.cost + 2e-6
        assert schedule.optimal, schedule.message
        assert schedule.cost == pytest.approx(optimum.cost)


def test_a_time_limit_gives_a_schedule_and_a_bound() -> None:
    problem = generate_instance(100, 3, 0, load=0.7).problem()
    schedule = solve_by_columns(problem, MilpSettings(time_limit=1.0))
    assert schedule.status == SolveStatus.FEASIBLE, schedule.message
    assert not separation_violations(problem, schedule)
    assert "stopped by the time limit" in schedule.message
    assert schedule.bound <= schedule.cost and schedule.gap > 0


def test_limits() -> None:
    problem = small_problem(0, 2)
    assert outside_limits(problem) == ""
    fixed = LandingProblem(
        problem.windows, problem.target_times, problem.separation, order=LandingOrder.FIXED
    )
    assert "FREE" in outside_limits(fixed)
    halves = LandingProblem(
        problem.windows, problem.target_times + 0.5, problem.separation, runways=problem.runways
    )
    assert "whole seconds" in outside_limits(halves)
    broken = problem.separation.copy()
    broken[0, 2] = broken[2, 1] = 1.0
    broken[0, 1] = 30.0  # 0 -> 2 -> 1 needs less than 0 -> 1
    non_metric = LandingProblem(
        problem.windows, problem.target_times, broken, runways=problem.runways
    )
    assert "triangle" in outside_limits(non_metric)
    with pytest.raises(ValueError, match="FREE"):
        solve_by_columns(fixed)
