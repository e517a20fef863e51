"""Complete orders (``dominance``) and the solver entry point (``solver``), against exhaustion."""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import numpy as np
import pytest

from atm_runway import (
    ArrivalTimeSet,
    LandingOrder,
    LandingProblem,
    MilpSettings,
    SolveStatus,
    complete_orders,
    greedy_schedule,
    method_for,
    respect_orders,
    solve_fixed_order,
    solve_landing_problem,
    solve_milp,
    solve_position_shifting,
)

pytestmark = pytest.mark.unit

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))

from _landing_instances import StaticInstance, brute_force_cost  # noqa: E402
from test_runway_exact_milp import check_schedule  # noqa: E402


def two_type_instance(n: int, runways: int, seed: int) -> StaticInstance:
    """Two wake types, costs by type with a few aircraft doubled, windows 60 s before to 900 s
    after the target: many same-type pairs have a complete order, some do not."""
    rng = np.random.default_rng([n, runways, seed, 7])
    table = np.array([[96, 160], [60, 80]])
    types = rng.integers(0, 2, size=n)
    target = np.sort(rng.integers(0, 70 * n // runways + 1, size=n))
    doubled = rng.random(n) < 0.3
    early = np.array([1.0, 2.0])[types] * np.where(doubled, 2.0, 1.0)
    late = np.array([2.0, 3.0])[types] * np.where(rng.random(n) < 0.3, 2.0, 1.0)
    return StaticInstance(
        f"two_types_n{n}_r{runways}_s{seed}",
        target - rng.integers(20, 61, size=n),
        target,
        target + 900,
        early,
        late,
        table[types[:, None], types[None, :]],
        runways,
    )


@pytest.mark.slow
@pytest.mark.parametrize("runways", [1, 2])
@pytest.mark.parametrize("seed", range(3))
def test_fixing_complete_orders_keeps_the_optimum(runways: int, seed: int) -> None:
    instance = two_type_instance(7, runways, seed)
    problem = instance.problem()
    orders = complete_orders(problem)
    assert len(orders) >= 3  # the test means something only with orders to fix
    truth = brute_force_cost(instance)
    fixed = solve_milp(problem)
    assert fixed.optimal, fixed.message
    assert check_schedule(
        problem, fixed.landing_times, fixed.runway_indices, fixed.holds
    ) == pytest.approx(truth, abs=1e-4)
    assert all(fixed.landing_times[i] <= fixed.landing_times[j] + 1e-6 for i, j in orders)
    free = solve_milp(problem, MilpSettings(complete_orders=False))
    assert free.optimal and free.cost == pytest.approx(truth, abs=1e-4)


def test_no_order_where_the_exchange_costs_more() -> None:
    # Same type, separation 100 s. A's target is first but B's lateness is ten times dearer: B
    # first (10 s, A at 110 s: cost 110) beats A first (A at 0, B at 100: cost 900). A's
    # lateness is cheaper, so the exchange is not free and no order may be fixed.
    windows = (ArrivalTimeSet.interval(0.0, 1000.0), ArrivalTimeSet.interval(10.0, 1000.0))
    problem = LandingProblem(
        windows,
        np.array([0.0, 10.0]),
        np.full((2, 2), 100.0),
        earliness_cost=np.array([1.0, 1.0]),
        lateness_cost=np.array([1.0, 10.0]),
    )
    assert complete_orders(problem) == []
    schedule = solve_milp(problem)
    assert schedule.optimal and schedule.cost == pytest.approx(110.0, abs=1e-6)
    # With A's lateness the dearer one, A first is an exchange that never costs: fixed.
    dearer_first = dataclasses.replace(problem, lateness_cost=np.array([10.0, 1.0]))
    assert complete_orders(dearer_first) == [(0, 1)]
    assert solve_milp(dearer_first).cost == pytest.approx(90.0, abs=1e-6)


def test_orders_need_interchangeable_aircraft() -> None:
    windows = (ArrivalTimeSet.interval(0.0, 1000.0), ArrivalTimeSet.interval(10.0, 1000.0))
    base = LandingProblem(windows, np.array([0.0, 10.0]), np.full((2, 2), 100.0))
    assert complete_orders(base) == [(0, 1)]
    # different separation towards a third aircraft, a different runway set, an order that is
    # not free, a window of two pieces: no order
    third = (*windows, ArrivalTimeSet.interval(0.0, 1000.0))
    uneven = np.array([[0, 100, 60], [100, 0, 90], [60, 60, 0]], dtype=float)
    assert (0, 1) not in complete_orders(LandingProblem(third, np.array([0.0, 10.0, 5.0]), uneven))
    two_runways = LandingProblem(
        windows,
        np.array([0.0, 10.0]),
        np.full((2, 2), 100.0),
        runways=("A", "B"),
        allowed_runways=np.array([[True, True], [True, False]]),
    )
    assert complete_orders(two_runways) == []
    assert complete_orders(dataclasses.replace(base, order=LandingOrder.FIXED)) == []
    pieces = ArrivalTimeSet(np.array([10.0, 300.0]), np.array([100.0, 1000.0]), np.array([0, 1]))
    assert complete_orders(dataclasses.replace(base, windows=(windows[0], pieces))) == []


@pytest.mark.parametrize("seed", range(3))
def test_respecting_orders_keeps_a_schedule_valid_and_no_dearer(seed: int) -> None:
    instance = two_type_instance(12, 2, seed)
    problem = instance.problem()
    orders = complete_orders(problem)
    start = greedy_schedule(problem)
    # break orders on purpose: swap the slots of ordered pairs where both windows allow it
    times, runways = start.landing_times.copy(), start.runway_indices.copy()
    for i, j in orders:
        if times[i] < times[j] and problem.windows[i].contains(times[j]):
            if problem.windows[j].contains(times[i]):
                times[[i, j]], runways[[i, j]] = times[[j, i]], runways[[j, i]]
    broken = dataclasses.replace(
        start,
        landing_times=times,
        runway_indices=runways,
        cost=float(
            sum(problem.aircraft_cost(a, times[a], int(start.holds[a])) for a in range(12))
        ),
    )
    check_schedule(problem, broken.landing_times, broken.runway_indices, broken.holds)
    assert any(times[i] > times[j] for i, j in orders)
    kept = respect_orders(problem, broken, orders)
    cost = check_schedule(problem, kept.landing_times, kept.runway_indices, kept.holds)
    assert all(kept.landing_times[i] <= kept.landing_times[j] for i, j in orders)
    assert cost == pytest.approx(kept.cost) and cost <= broken.cost + 1e-9


def test_solver_picks_the_exact_programme_where_it_applies() -> None:
    rng = np.random.default_rng(3)
    n = 9
    targets = np.sort(rng.uniform(0.0, 60.0 * n, size=n))
    types = rng.integers(0, 2, size=n)
    separation = np.array([[96.0, 160.0], [60.0, 80.0]])[types[:, None], types[None, :]]
    fixed = LandingProblem(
        tuple(ArrivalTimeSet.interval(t, t + 1200.0) for t in targets),
        targets,
        separation,
        runways=("L", "R"),
        order=LandingOrder.FIXED,
    )
    assert method_for(fixed) == ("fixed-order programme", "")
    exact = solve_landing_problem(fixed)
    assert exact.optimal and exact.message.startswith("fixed-order programme")
    assert exact.cost == pytest.approx(solve_fixed_order(fixed).cost)
    assert exact.cost == pytest.approx(solve_milp(fixed).cost, abs=1e-4)
    shifted = dataclasses.replace(
        fixed,
        order=LandingOrder.SHIFTED,
        position_shift=2,
        runway_dependence=np.ones((2, 2), dtype=bool),
    )
    assert method_for(shifted)[0] == "position-shifting programme"
    assert solve_landing_problem(shifted).cost == pytest.approx(
        solve_position_shifting(shifted).cost
    )
    # earliness penalised: neither programme is exact, the MILP is used and says why
    penalised = dataclasses.replace(fixed, earliness_cost=np.ones(n))
    method, reason = method_for(penalised)
    assert method == "MILP" and "non-decreasing" in reason
    milp = solve_landing_problem(penalised)
    assert milp.status == SolveStatus.OPTIMAL and milp.message.startswith("MILP")
    assert milp.cost == pytest.approx(solve_milp(penalised).cost, abs=1e-4)
    assert method_for(dataclasses.replace(fixed, order=LandingOrder.FREE))[0] == (
        "cluster decomposition"
    )
