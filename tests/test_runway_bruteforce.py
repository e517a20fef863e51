"""Brute-force enumeration of landing orders, runway assignments and interval choices against the
MILP (and the exact fixed-order algorithm), on instances of up to 8 aircraft."""

from __future__ import annotations

import dataclasses
import functools
import itertools

import numpy as np
import pytest

from atm_runway import (
    ArrivalControlSettings,
    ArrivalTimeSet,
    LandingOrder,
    LandingProblem,
    SolveStatus,
    separation_matrix,
    solve_fixed_order,
    solve_milp,
)

pytestmark = pytest.mark.unit

TABLE = (
    np.array(
        [
            [1.60, 2.31, 2.31, 4.00],
            [1.60, 1.85, 1.85, 3.33],
            [1.00, 1.15, 1.15, 2.67],
            [1.00, 1.15, 1.15, 1.67],
        ]
    )
    * 60.0
)


def order_fields(shift: int | None) -> dict:
    """The LandingProblem fields of a test case's order: None = first come first served, k = shift
    by k."""
    if shift is None:
        return dict(order=LandingOrder.FIXED, position_shift=None)
    return dict(order=LandingOrder.SHIFTED, position_shift=shift)


def orders_within_shift(items: tuple[int, ...], shift: int | None):
    """Every order of ``items`` (given in reference order) moving no item more than ``shift``
    places."""
    if shift is None:
        yield items
        return
    count = len(items)

    def extend(prefix: list[int], unused: list[int]):
        place = len(prefix)
        if place == count:
            yield tuple(prefix)
            return
        # An item must be placed by its reference place + shift.
        overdue = [r for r in unused if r + shift <= place]
        candidates = overdue if overdue else [r for r in unused if abs(place - r) <= shift]
        for r in candidates:
            yield from extend(prefix + [r], [u for u in unused if u != r])

    for ranks in extend([], list(range(count))):
        yield tuple(items[r] for r in ranks)


def _plain(problem: LandingProblem) -> dict:
    """The problem as Python lists (the enumeration's inner loop is pure Python)."""
    cached = getattr(problem, "_plain_lists", None)
    if cached is None:
        cached = dict(
            windows=[
                list(zip(w.lower.tolist(), w.upper.tolist(), w.holds.tolist()))
                for w in problem.windows
            ],
            separation=problem.separation.tolist(),
            targets=problem.target_times.tolist(),
            early=problem.earliness_cost.tolist(),
            late=problem.lateness_cost.tolist(),
        )
        object.__setattr__(problem, "_plain_lists", cached)
    return cached


def earliest_in_order(problem: LandingProblem, sequence: tuple[int, ...]) -> float:
    """Cost of landing ``sequence`` on one runway, each as early as its window and all earlier ones
    allow."""
    plain = _plain(problem)
    separation, targets = plain["separation"], plain["targets"]
    times: list[float] = []
    total = 0.0
    for position, aircraft in enumerate(sequence):
        bound = -np.inf
        for k in range(position):
            bound = max(bound, times[k] + separation[sequence[k]][aircraft])
        landing = None
        for low, high, holds in plain["windows"][aircraft]:
            if high >= bound:
                landing = (max(bound, low), holds)
                break
        if landing is None:
            return np.inf
        times.append(landing[0])
        gap = landing[0] - targets[aircraft]
        total += (
            plain["late"][aircraft] * gap if gap >= 0 else -plain["early"][aircraft] * gap
        ) + problem.hold_cost * landing[1]
    return total


def brute_force(problem: LandingProblem) -> float:
    """min over runway assignments of the sum over runways of min over allowed orders (monotone
    costs).

    Runways are independent of each other (identity dependence), so each runway's aircraft
    are ordered separately; position shifts are counted among the aircraft of one runway.
    """
    assert problem.has_monotone_costs()
    assert np.array_equal(problem.runway_dependence, np.eye(len(problem.runways), dtype=bool))
    rank = {aircraft: k for k, aircraft in enumerate(problem.reference_order)}

    @functools.cache
    def best_on_runway(members: frozenset) -> float:
        items = tuple(sorted(members, key=rank.get))
        return min(
            (
                earliest_in_order(problem, order)
                for order in orders_within_shift(items, problem.position_shift)
            ),
            default=0.0,
        )

    options = [np.flatnonzero(problem.allowed_runways[i]) for i in range(problem.size)]
    best = np.inf
    for assignment in itertools.product(*options):
        lanes = [
            frozenset(i for i in range(problem.size) if assignment[i] == r)
            for r in range(len(problem.runways))
        ]
        best = min(best, sum(best_on_runway(lane) for lane in lanes))
    return best


def full_enumeration(problem: LandingProblem) -> float:
    """Every runway assignment, every order within the shift limit and every interval of every
    window."""
    rank = {aircraft: k for k, aircraft in enumerate(problem.reference_order)}
    options = [np.flatnonzero(problem.allowed_runways[i]) for i in range(problem.size)]
    pieces = [range(len(w)) for w in problem.windows]
    best = np.inf
    for assignment in itertools.product(*options):
        for chosen in itertools.product(*pieces):
            total = 0.0
            for runway in range(len(problem.runways)):
                items = tuple(
                    sorted(
                        (i for i in range(problem.size) if assignment[i] == runway), key=rank.get
                    )
                )
                lane_best = np.inf
                for order in orders_within_shift(items, problem.position_shift):
                    times, cost = [], 0.0
                    for position, aircraft in enumerate(order):
                        window, k = problem.windows[aircraft], chosen[aircraft]
                        bound = max(
                            [window.lower[k]]
                            + [
                                times[m] + problem.separation[order[m], aircraft]
                                for m in range(position)
                            ]
                        )
                        if bound > window.upper[k]:
                            cost = np.inf
                            break
                        times.append(bound)
                        cost += problem.aircraft_cost(aircraft, bound, int(window.holds[k]))
                    lane_best = min(lane_best, cost)
                total += lane_best if items else 0.0
            best = min(best, total)
    return best


def congested_problem(
    rng: np.random.Generator, n: int, runways: int, choice: bool, shift: int | None, spread: float
) -> LandingProblem:
    settings = ArrivalControlSettings()
    categories = rng.choice(4, size=n, p=[0.39, 0.066, 0.179, 0.365])
    departures = np.sort(rng.uniform(0.0, spread, size=n))
    speeds = np.array([86.0, 75.0, 75.0, 52.0])[categories]
    lengths = rng.uniform(35e3, 50e3, size=n)
    windows = tuple(
        ArrivalTimeSet.after_edge(departure, length, speed, settings)
        for departure, length, speed in zip(departures, lengths, speeds)
    )
    allowed = (
        np.ones((n, runways), dtype=bool)
        if choice
        else np.eye(runways, dtype=bool)[rng.integers(0, runways, n)]
    )
    return LandingProblem(
        windows,
        departures + lengths / speeds,
        separation_matrix(categories, TABLE),
        earliness_cost=-1.0,
        hold_cost=600.0,
        runways=tuple(f"R{k}" for k in range(runways)),
        allowed_runways=allowed,
        **order_fields(shift),
    )


def assert_same_optimum(problem: LandingProblem, truth: float) -> None:
    milp = solve_milp(problem)
    if not np.isfinite(truth):
        assert milp.status == SolveStatus.INFEASIBLE
        return
    assert milp.optimal, milp.message
    assert milp.cost == pytest.approx(truth, abs=1e-3)
    if problem.order == LandingOrder.FIXED and problem.has_monotone_costs():
        assert solve_fixed_order(problem).cost == pytest.approx(truth, abs=1e-6)


CASES = [
    # (aircraft, runways, runway choice, position shift, seeds)
    (8, 1, False, None, range(4)),
    (8, 1, False, 0, range(2)),
    (8, 1, False, 1, range(4)),
    (8, 1, False, 2, range(3)),
    (7, 1, False, 6, range(3)),  # any order
    (8, 2, True, None, range(4)),
    (8, 2, True, 1, range(2)),
    (6, 2, True, 5, range(3)),  # any order, any runway
    (8, 2, False, 2, range(3)),
]


@pytest.mark.slow
@pytest.mark.parametrize("n, runways, choice, shift, seeds", CASES)
def test_milp_matches_enumeration(
    n: int, runways: int, choice: bool, shift: int | None, seeds: range
) -> None:
    found_infeasible = found_feasible = 0
    for seed in seeds:
        rng = np.random.default_rng(
            7919 * n + 31 * runways + 7 * (-1 if shift is None else shift) + seed
        )
        # Tight traffic: about one arrival every 50 s per runway, so orders and holds matter.
        problem = congested_problem(rng, n, runways, choice, shift, spread=50.0 * n / runways)
        truth = brute_force(problem)
        assert_same_optimum(problem, truth)
        found_feasible += np.isfinite(truth)
        found_infeasible += not np.isfinite(truth)
    assert found_feasible >= 1


def test_position_shifts_only_ever_help() -> None:
    rng = np.random.default_rng(11)
    problem = congested_problem(rng, 7, 1, False, None, spread=350.0)
    costs = []
    for shift in (None, 1, 2, 6):
        costs.append(brute_force(dataclasses.replace(problem, **order_fields(shift))))
    assert all(b <= a + 1e-9 for a, b in zip(costs, costs[1:]))
    assert costs[-1] < costs[0]  # reordering pays on this instance


@pytest.mark.parametrize("seed", range(6))
def test_full_enumeration_of_intervals_orders_and_runways(seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    runways, choice = (1, False) if seed % 2 == 0 else (2, True)
    shift = [None, 1, 3][seed % 3]
    problem = congested_problem(
        rng, 5 if runways == 1 else 4, runways, choice, shift, spread=150.0
    )
    truth = full_enumeration(problem)
    assert truth == pytest.approx(brute_force(problem), abs=1e-6)
    assert_same_optimum(problem, truth)


def grid_cost_of_order(problem: LandingProblem, order: tuple[int, ...], horizon: int) -> float:
    """Best cost of a fixed landing order on one runway with integer data (DP over integer
    times)."""
    grid = np.arange(horizon + 1, dtype=float)
    value = None
    previous = None
    for aircraft in order:
        window = problem.windows[aircraft]
        cost = np.full(grid.size, np.inf)
        for low, high, holds in zip(window.lower, window.upper, window.holds):
            gap = grid - problem.target_times[aircraft]
            piece = np.where(
                gap >= 0,
                problem.lateness_cost[aircraft] * gap,
                -problem.earliness_cost[aircraft] * gap,
            )
            cost = np.where(
                (grid >= low) & (grid <= high),
                np.minimum(cost, piece + problem.hold_cost * holds),
                cost,
            )
        if value is not None:
            shift = int(problem.separation[previous, aircraft])
            reachable = np.full(grid.size, np.inf)
            reachable[shift:] = np.minimum.accumulate(value)[: grid.size - shift]
            cost = cost + reachable
        value, previous = cost, aircraft
    return float(np.min(value)) if value is not None else 0.0


@pytest.mark.parametrize("seed", range(8))
def test_free_order_with_earliness_penalised_against_enumeration(seed: int) -> None:
    # Absolute deviation from the target (and other convex costs): earliest is no longer optimal.
    rng = np.random.default_rng(900 + seed)
    n = 6
    lows = np.sort(rng.integers(0, 25, size=n)).astype(float)
    widths = rng.integers(3, 12, size=n).astype(float)
    windows = tuple(
        ArrivalTimeSet(
            lows[i] + 15.0 * np.arange(2), lows[i] + widths[i] + 15.0 * np.arange(2), np.arange(2)
        )
        for i in range(n)
    )
    table = np.array([[4, 6, 6, 9], [4, 5, 5, 8], [3, 3, 3, 6], [3, 3, 3, 4]], dtype=float)
    shift = [None, 1, 2, 5][seed % 4]
    problem = LandingProblem(
        windows,
        lows + rng.integers(0, 8, size=n),
        separation_matrix(rng.integers(0, 4, n), table),
        earliness_cost=rng.choice([0.5, 1.0, 2.0], size=n),
        lateness_cost=np.ones(n),
        hold_cost=5.0,
        **order_fields(shift),
    )
    horizon = int(max(w.latest for w in windows)) + 1
    truth = min(
        grid_cost_of_order(problem, order, horizon)
        for order in orders_within_shift(problem.reference_order, shift)
    )
    milp = solve_milp(problem)
    if not np.isfinite(truth):
        assert milp.status == SolveStatus.INFEASIBLE
    else:
        assert milp.cost == pytest.approx(truth, abs=1e-4)
