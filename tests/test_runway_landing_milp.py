"""The landing-problem API (explicit order, costs, cross-runway separation, FEASIBLE on
time-outs) and the MILP and greedy schedule against exhaustive oracles."""

from __future__ import annotations

import dataclasses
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
    earliest_schedule,
    greedy_schedule,
    relative_gap,
    solve_fixed_order,
    solve_milp,
)

pytestmark = pytest.mark.unit

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))

from _landing_instances import brute_force_cost, generate_instance  # noqa: E402
from test_runway_exact_milp import check_schedule  # noqa: E402


def independent_check(problem: LandingProblem, schedule: LandingSchedule) -> float:
    """Asserts that the schedule is valid (windows, holds, runways, separation by runway pair,
    order rule) and returns its cost recomputed from the definitions."""
    return check_schedule(problem, schedule.landing_times, schedule.runway_indices, schedule.holds)


# ----------------------------------------------------------------------------- defaults and
# statuses
def test_defaults_are_free_order_and_no_reward_for_landing_early() -> None:
    # One aircraft that may land 50 s before its target: no reward by default, the thesis's -1 when
    # asked.
    window = (ArrivalTimeSet.interval(0.0, 100.0),)
    plain = LandingProblem(window, np.array([50.0]), np.zeros((1, 1)))
    assert (
        plain.order == LandingOrder.FREE
        and plain.earliness_cost[0] == 0.0
        and plain.lateness_cost[0] == 1.0
    )
    assert solve_milp(plain).cost == pytest.approx(0.0, abs=1e-6)
    signed = dataclasses.replace(plain, earliness_cost=-1.0)
    assert solve_milp(signed).cost == pytest.approx(-50.0, abs=1e-6)
    # Two aircraft, reference order A (target 0) then B (target 10), 60 s apart behind A but 0 s
    # behind B:
    # free order lands B first on target and A 10 s late (cost 10); FIXED order delays B by 50 s.
    windows = (ArrivalTimeSet.interval(0.0, 500.0), ArrivalTimeSet.interval(10.0, 500.0))
    separation = np.array([[0.0, 60.0], [0.0, 0.0]])
    free = LandingProblem(windows, np.array([0.0, 10.0]), separation)
    assert solve_milp(free).cost == pytest.approx(10.0, abs=1e-6)
    fixed = dataclasses.replace(free, order=LandingOrder.FIXED)
    assert solve_milp(fixed).cost == pytest.approx(50.0, abs=1e-6)
    assert solve_fixed_order(fixed).cost == pytest.approx(50.0, abs=1e-9)
    with pytest.raises(ValueError, match="FREE"):
        solve_fixed_order(free)


def test_order_and_shift_must_agree() -> None:
    windows = (ArrivalTimeSet.interval(0.0, 100.0),) * 2
    with pytest.raises(ValueError, match="SHIFTED"):
        LandingProblem(windows, np.zeros(2), np.zeros((2, 2)), position_shift=1)
    with pytest.raises(ValueError, match="SHIFTED"):
        LandingProblem(windows, np.zeros(2), np.zeros((2, 2)), order=LandingOrder.SHIFTED)
    shifted = LandingProblem(
        windows, np.zeros(2), np.zeros((2, 2)), order=LandingOrder.SHIFTED, position_shift=1
    )
    assert shifted.position_shift == 1
    with pytest.raises(ValueError, match="cross_runway_separation"):
        LandingProblem(
            windows, np.zeros(2), np.zeros((2, 2)), cross_runway_separation=np.zeros((3, 3))
        )


def test_optimal_schedules_carry_their_bound_and_feasible_ones_a_gap() -> None:
    optimal = LandingSchedule(
        SolveStatus.OPTIMAL, "", np.zeros(1), np.zeros(1, dtype=int), np.zeros(1, dtype=int), 7.0
    )
    assert optimal.ok and optimal.optimal and optimal.bound == 7.0 and optimal.gap == 0.0
    feasible = dataclasses.replace(optimal, status=SolveStatus.FEASIBLE, bound=5.0, gap=None)
    assert feasible.ok and not feasible.optimal and feasible.gap == pytest.approx(2.0 / 7.0)
    assert relative_gap(0.0, -1.0) == float("inf") and relative_gap(10.0, 10.0) == 0.0
    failed = LandingSchedule.failure(SolveStatus.FAILED, "no schedule", 1)
    assert not failed.ok and np.isnan(failed.bound) and failed.gap == float("inf")


@pytest.mark.slow
@pytest.mark.parametrize("seed, time_limit", [(0, 0.3), (1, 0.3), (0, 2.0)])
def test_a_time_out_returns_the_best_schedule_with_its_gap(seed: int, time_limit: float) -> None:
    # 40 aircraft, 2 runways, more traffic than the runways can take near the targets: HiGHS cannot
    # prove this within a few seconds on any machine we know, and whatever it returns must be a
    # valid
    # schedule (at 0.3 s typically the starting schedule, at 2 s one of HiGHS's own with its
    # bound).
    instance = generate_instance(40, 2, seed, load=1.2)
    problem = instance.problem()
    schedule = solve_milp(problem, MilpSettings(time_limit=time_limit))
    assert schedule.status in (SolveStatus.FEASIBLE, SolveStatus.OPTIMAL)
    assert schedule.ok
    cost = independent_check(problem, schedule)
    assert cost == pytest.approx(schedule.cost, abs=1e-3)
    if schedule.status == SolveStatus.FEASIBLE:
        assert not schedule.optimal and schedule.gap > 0 and schedule.bound <= schedule.cost
        # The same problem given time: never worse than the time-out's schedule, never below its
        # bound.
        longer = solve_milp(problem, MilpSettings(time_limit=3.0))
        assert (
            longer.ok
            and longer.cost <= schedule.cost + 1e-6
            and longer.cost >= schedule.bound - 1e-6
        )


# ----------------------------------------------------------------------------- truth by exhaustion
@pytest.mark.parametrize("runways", [1, 2, 3])
@pytest.mark.parametrize("seed", range(3))
def test_milp_matches_brute_force_on_static_instances(runways: int, seed: int) -> None:
    instance = generate_instance(7, runways, seed, load=1.0)
    truth = brute_force_cost(instance)
    problem = instance.problem()
    schedule = solve_milp(problem)
    assert schedule.optimal, schedule.message
    assert independent_check(problem, schedule) == pytest.approx(truth, abs=1e-4)
    greedy = greedy_schedule(problem)
    assert greedy.ok and independent_check(problem, greedy) >= truth - 1e-6


def dependent_runways_problem(
    rng: np.random.Generator, n: int, order: LandingOrder
) -> LandingProblem:
    """Two dependent runways, a same-runway matrix from 4 types and its own (smaller, asymmetric)
    cross matrix."""
    types = rng.integers(0, 4, size=n)
    same = np.array(
        [[96, 138, 138, 240], [96, 111, 111, 200], [60, 69, 69, 160], [60, 69, 69, 100]],
        dtype=float,
    )
    cross = np.array(
        [[40, 60, 60, 90], [30, 40, 40, 70], [20, 30, 30, 50], [20, 20, 30, 40]], dtype=float
    )
    targets = np.sort(rng.uniform(0.0, 40.0 * n, size=n))
    windows = tuple(ArrivalTimeSet.interval(t - 60.0, t + 900.0) for t in targets)
    return LandingProblem(
        windows,
        targets,
        same[types[:, None], types[None, :]],
        runways=("A", "B"),
        runway_dependence=np.ones((2, 2), dtype=bool),
        cross_runway_separation=cross[types[:, None], types[None, :]],
        order=order,
    )


def earliest_in_global_order(
    problem: LandingProblem, sequence: tuple[int, ...], runways: tuple[int, ...]
) -> float:
    """All runways dependent: aircraft in ``sequence`` each at the earliest time separated from all
    before it."""
    times: dict[int, float] = {}
    for aircraft in sequence:
        bound = problem.windows[aircraft].earliest
        for other, when in times.items():
            matrix = (
                problem.separation
                if runways[other] == runways[aircraft]
                else problem.cross_runway_separation
            )
            bound = max(bound, when + matrix[other, aircraft])
        if bound > problem.windows[aircraft].latest:
            return np.inf
        times[aircraft] = bound
    return sum(problem.aircraft_cost(i, t, 0) for i, t in times.items())


@pytest.mark.parametrize("seed", range(4))
def test_cross_runway_separation_against_enumeration(seed: int) -> None:
    # Lateness costs only (the default): for a given global order and runways the earliest times
    # are optimal,
    # so enumerating orders and runway assignments is exhaustive.
    rng = np.random.default_rng(40 + seed)
    n = 5
    free = dependent_runways_problem(rng, n, LandingOrder.FREE)
    assignments = list(itertools.product(range(2), repeat=n))
    truth_free = min(
        earliest_in_global_order(free, order, a)
        for order in itertools.permutations(range(n))
        for a in assignments
    )
    truth_fixed = min(earliest_in_global_order(free, free.reference_order, a) for a in assignments)
    milp_free = solve_milp(free)
    assert milp_free.optimal and independent_check(free, milp_free) == pytest.approx(
        truth_free, abs=1e-4
    )
    fixed = dataclasses.replace(free, order=LandingOrder.FIXED)
    milp_fixed = solve_milp(fixed)
    assert milp_fixed.optimal and independent_check(fixed, milp_fixed) == pytest.approx(
        truth_fixed, abs=1e-4
    )
    assert truth_free <= truth_fixed + 1e-9
    # The exact fixed-runway pass uses the cross matrix too.
    runways = np.array(
        min(assignments, key=lambda a: earliest_in_global_order(free, free.reference_order, a))
    )
    exact = earliest_schedule(fixed, runways)
    assert exact.cost == pytest.approx(truth_fixed, abs=1e-6)
    with pytest.raises(ValueError, match="cross_runway_separation"):
        # the label setting would compare runway states with the wrong matrix
        solve_fixed_order(fixed)


@pytest.mark.parametrize("order", [LandingOrder.FREE, LandingOrder.FIXED])
def test_greedy_schedule_is_valid_for_every_order_rule(order: LandingOrder) -> None:
    for seed in range(5):
        problem = dependent_runways_problem(np.random.default_rng(seed), 12, order)
        schedule = greedy_schedule(problem)
        if schedule.ok:
            assert independent_check(problem, schedule) == pytest.approx(schedule.cost, abs=1e-6)
