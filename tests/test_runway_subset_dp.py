"""The subset programme and the cluster decomposition for free-order landing problems, against
enumeration of every order and runway split, the exhaustive oracle and the MILP."""

from __future__ import annotations

import functools
import itertools
import pathlib
import sys

import numpy as np
import pytest

from atm_runway import (
    ArrivalTimeSet,
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    MilpSettings,
    SolveStatus,
    separation_matrix,
    separation_violations,
    solve_by_clusters,
    solve_landing_problem,
    solve_milp,
    solve_subsets,
)
from atm_runway.decomposition import conflicts, subproblem
from atm_runway.subset_dp import outside_limits

pytestmark = pytest.mark.unit

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))

from _landing_instances import brute_force_cost, generate_instance  # noqa: E402
from test_runway_bruteforce import grid_cost_of_order  # noqa: E402
from test_runway_exact_milp import check_schedule  # noqa: E402

TABLE = np.array([[4, 6, 6, 9], [4, 5, 5, 8], [3, 3, 3, 6], [3, 3, 3, 4]], dtype=float)


def small_problem(seed: int, runways: int, earliness: float | None = None) -> LandingProblem:
    """Six aircraft, windows of two pieces (one hold apart), integer data, convex costs."""
    rng = np.random.default_rng(1300 + seed)
    n = 6
    lows = np.sort(rng.integers(0, 20, size=n)).astype(float)
    widths = rng.integers(3, 12, size=n).astype(float)
    windows = tuple(
        ArrivalTimeSet(
            lows[i] + 15.0 * np.arange(2), lows[i] + widths[i] + 15.0 * np.arange(2), np.arange(2)
        )
        for i in range(n)
    )
    return LandingProblem(
        windows,
        lows + rng.integers(0, 8, size=n),
        separation_matrix(rng.integers(0, 4, n), TABLE),
        earliness_cost=rng.choice([0.5, 1.0, 2.0], size=n) if earliness is None else earliness,
        lateness_cost=rng.choice([1.0, 3.0], size=n),
        hold_cost=5.0,
        runways=tuple(f"R{k}" for k in range(runways)),
    )


def enumerated_optimum(problem: LandingProblem) -> float:
    """Every split of the aircraft among identical independent runways, every order on each
    (integer times by a DP over the grid of one fixed order)."""
    horizon = int(max(w.latest for w in problem.windows)) + 1

    @functools.cache
    def one_runway(members: tuple[int, ...]) -> float:
        if not members:
            return 0.0
        return min(
            grid_cost_of_order(problem, order, horizon)
            for order in itertools.permutations(members)
        )

    best = np.inf
    for labels in itertools.product(range(len(problem.runways)), repeat=problem.size):
        blocks = [
            tuple(i for i in range(problem.size) if labels[i] == r)
            for r in range(len(problem.runways))
        ]
        best = min(best, sum(one_runway(block) for block in blocks))
    return float(best)


@pytest.mark.parametrize("runways", [1, 2, 3])
@pytest.mark.parametrize("seed", range(3))
def test_subset_programme_matches_enumeration(runways: int, seed: int) -> None:
    problem = small_problem(seed, runways)
    truth = enumerated_optimum(problem)
    schedule = solve_subsets(problem)
    if not np.isfinite(truth):
        assert schedule.status == SolveStatus.INFEASIBLE
        return
    assert schedule.optimal
    cost = check_schedule(problem, schedule.landing_times, schedule.runway_indices, schedule.holds)
    assert cost == pytest.approx(truth, abs=1e-6) and schedule.cost == pytest.approx(truth)


@pytest.mark.parametrize("seed", range(3))
def test_subset_programme_with_a_reward_for_landing_early(seed: int) -> None:
    # Negative earliness cost: partial schedules may cost more than whole ones, so no pruning by
    # the upper bound may happen.
    problem = small_problem(seed, 1, earliness=-1.0)
    assert solve_subsets(problem).cost == pytest.approx(enumerated_optimum(problem), abs=1e-6)


def test_subset_programme_limits() -> None:
    problem = small_problem(0, 2)
    assert outside_limits(problem) == ""
    shifted = LandingProblem(
        problem.windows,
        problem.target_times + 0.5,
        problem.separation,
        runways=problem.runways,
    )
    assert "whole seconds" in outside_limits(shifted)
    dependent = LandingProblem(
        problem.windows,
        problem.target_times,
        problem.separation,
        runways=problem.runways,
        runway_dependence=np.ones((2, 2), dtype=bool),
    )
    assert "independent" in outside_limits(dependent)
    fixed = LandingProblem(
        problem.windows, problem.target_times, problem.separation, order=LandingOrder.FIXED
    )
    assert "FREE" in outside_limits(fixed)
    assert "at most" in outside_limits(generate_instance(13, 1, 0).problem())
    wide = generate_instance(12, 1, 0).problem()
    wide = LandingProblem(
        tuple(ArrivalTimeSet.interval(w.earliest, w.earliest + 20000.0) for w in wide.windows),
        wide.target_times,
        wide.separation,
    )
    assert "1 GiB" in outside_limits(wide)
    with pytest.raises(ValueError, match="whole seconds"):
        solve_subsets(shifted)


@pytest.mark.slow
@pytest.mark.parametrize("runways", [1, 2, 4])
def test_subset_programme_agrees_with_the_milp_on_ten_aircraft(runways: int) -> None:
    problem = generate_instance(10, runways, 3, load=0.9).problem()
    programme = solve_subsets(problem)
    milp = solve_milp(problem, MilpSettings(time_limit=120.0))
    assert milp.optimal and programme.optimal
    assert programme.cost == pytest.approx(milp.cost, abs=1e-4)
    assert not separation_violations(problem, programme)


@pytest.mark.parametrize(("n", "runways"), [(8, 1), (9, 2), (9, 3)])
def test_decomposition_matches_exhaustion(n: int, runways: int) -> None:
    instance = generate_instance(n, runways, 1, load=0.7)
    problem = instance.problem()
    schedule = solve_by_clusters(problem)
    assert schedule.optimal, schedule.message
    cost = check_schedule(problem, schedule.landing_times, schedule.runway_indices, schedule.holds)
    assert cost == pytest.approx(brute_force_cost(instance), abs=1e-4)


def test_far_apart_banks_are_solved_apart() -> None:
    # Two banks of the same four aircraft an hour apart: two clusters, each the bank's optimum.
    bank = small_problem(1, 2)
    n = bank.size
    windows = bank.windows + tuple(w.shifted(3600.0) for w in bank.windows)
    both = LandingProblem(
        windows,
        np.concatenate([bank.target_times, bank.target_times + 3600.0]),
        np.block([[bank.separation, bank.separation], [bank.separation, bank.separation]]),
        earliness_cost=np.tile(bank.earliness_cost, 2),
        lateness_cost=np.tile(bank.lateness_cost, 2),
        hold_cost=bank.hold_cost,
        runways=bank.runways,
    )
    schedule = solve_by_clusters(both)
    assert schedule.optimal and "independent clusters" in schedule.message
    alone = solve_subsets(bank).cost
    assert schedule.cost == pytest.approx(2 * alone)
    assert not separation_violations(both, schedule)
    assert subproblem(both, list(range(n))).size == n


def test_conflicts_agree_with_the_validity_check() -> None:
    problem = generate_instance(12, 2, 0, load=1.0).problem()
    rng = np.random.default_rng(4)
    checked = 0
    for _ in range(20):
        times = problem.target_times + rng.integers(0, 200, size=problem.size)
        runways = rng.integers(0, 2, size=problem.size)
        found = conflicts(problem, times.astype(float), runways)
        holds = np.zeros(problem.size, dtype=int)
        trial = LandingSchedule(SolveStatus.FEASIBLE, "", times.astype(float), runways, holds, 0.0)
        separation_lines = [
            line for line in separation_violations(problem, trial) if " after " in line
        ]
        pairs = {tuple(sorted(map(int, pair))) for pair in found}
        assert len(pairs) == len(separation_lines)
        checked += bool(pairs)
    assert checked >= 10  # most trials have conflicts to find


def test_a_time_limit_gives_the_best_schedule_and_the_clusters_bound() -> None:
    problem = generate_instance(100, 2, 0, load=0.7).problem()
    schedule = solve_landing_problem(problem, MilpSettings(time_limit=3.0))
    assert schedule.message.startswith("cluster decomposition")
    assert schedule.ok and not separation_violations(problem, schedule)
    # 100 aircraft on 2 runways at this load are not proven in 3 s (nor in 10 s, measured)
    assert schedule.status == SolveStatus.FEASIBLE, schedule.message
    assert np.isfinite(schedule.bound) and 0 < schedule.bound <= schedule.cost
    assert 0 < schedule.gap < 1
    with pytest.raises(ValueError, match="FREE"):
        solve_by_clusters(
            LandingProblem(
                problem.windows,
                problem.target_times,
                problem.separation,
                order=LandingOrder.FIXED,
            )
        )
