"""The exact first-come-first-served algorithms against the HiGHS MILP, and the MILP against
an integer-grid dynamic programme where earliness is penalised (independent truths)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from atm_runway import (
    ArrivalControlSettings,
    ArrivalTimeSet,
    LandingOrder,
    LandingProblem,
    SolveStatus,
    earliest_schedule,
    edge_speed,
    separation_matrix,
    solve_fixed_order,
    solve_milp,
)

pytestmark = pytest.mark.unit

TABLE_MINUTES = np.array(
    [
        [1.60, 2.31, 2.31, 4.00],
        [1.60, 1.85, 1.85, 3.33],
        [1.00, 1.15, 1.15, 2.67],
        [1.00, 1.15, 1.15, 1.67],
    ]
)


def check_schedule(
    problem: LandingProblem,
    times: np.ndarray,
    runways: np.ndarray,
    holds: np.ndarray,
    tolerance: float = 1e-4,
) -> float:
    """Independent check of a schedule; returns its cost recomputed from the definitions."""
    n = problem.size
    place = {aircraft: k for k, aircraft in enumerate(problem.reference_order)}
    total = 0.0
    for i in range(n):
        window = problem.windows[i]
        inside = [
            int(h)
            for low, high, h in zip(window.lower, window.upper, window.holds)
            if low - tolerance <= times[i] <= high + tolerance
        ]
        assert inside, f"aircraft {i} outside its window"
        assert holds[i] == min(inside), f"aircraft {i} flies {holds[i]} holds, needs {min(inside)}"
        assert problem.allowed_runways[i, runways[i]]
        gap = times[i] - problem.target_times[i]
        total += (
            problem.lateness_cost[i] * gap if gap >= 0 else -problem.earliness_cost[i] * gap
        ) + problem.hold_cost * holds[i]
    cross = (
        problem.separation
        if problem.cross_runway_separation is None
        else problem.cross_runway_separation
    )
    for i in range(n):
        for j in range(n):
            if i == j or not problem.runway_dependence[runways[i], runways[j]]:
                continue
            needed = (problem.separation if runways[i] == runways[j] else cross)[i, j]
            if problem.order == LandingOrder.FIXED:
                i_leads = place[i] < place[j]
            else:
                i_leads = times[i] < times[j] or (times[i] == times[j] and i < j)
            if i_leads:
                assert times[j] - times[i] >= needed - tolerance, f"{i}->{j} too close"
    if problem.order == LandingOrder.SHIFTED:
        for i in range(n):
            others = [
                j for j in range(n) if j != i and problem.runway_dependence[runways[i], runways[j]]
            ]
            landed_before = sum(times[j] < times[i] for j in others)
            listed_before = sum(place[j] < place[i] for j in others)
            assert abs(landed_before - listed_before) <= problem.position_shift
    return total


def random_problem(
    rng: np.random.Generator,
    n: int,
    runways: int = 1,
    choice: bool = False,
    density: float = 70.0,
    **overrides: object,
) -> LandingProblem:
    """Arrivals like the JFK ones: Table 5.1 separation, +-12 % speed, up to 2 holds of 3 min."""
    settings = ArrivalControlSettings()
    categories = rng.choice(4, size=n, p=[0.39, 0.066, 0.179, 0.365])
    departures = np.sort(rng.uniform(0.0, density * n, size=n))
    speeds = np.array([77.0, 67.0, 67.0, 46.0])[categories] * 1.15
    lengths = rng.uniform(35e3, 50e3, size=n)
    windows = tuple(
        ArrivalTimeSet.after_edge(departure, length, speed, settings)
        for departure, length, speed in zip(departures, lengths, speeds)
    )
    targets = departures + lengths / speeds
    if choice:
        allowed = np.ones((n, runways), dtype=bool)
    else:
        allowed = np.eye(runways, dtype=bool)[rng.integers(0, runways, size=n)]
    fields = dict(
        windows=windows,
        target_times=targets,
        separation=separation_matrix(categories, TABLE_MINUTES * 60),
        hold_cost=600.0,
        runways=tuple(f"R{k}" for k in range(runways)),
        allowed_runways=allowed,
        earliness_cost=-1.0,
        order=LandingOrder.FIXED,
    )
    fields.update(overrides)
    return LandingProblem(**fields)


def test_arrival_time_set_of_an_edge() -> None:
    settings = ArrivalControlSettings()
    window = ArrivalTimeSet.after_edge(100.0, 45_000.0, 80.0, settings)
    fast, slow = 45_000.0 / (80.0 * 1.12), 45_000.0 / (80.0 * 0.88)
    assert np.allclose(window.lower, 100.0 + fast + 180.0 * np.arange(3))
    assert np.allclose(window.upper, 100.0 + slow + 180.0 * np.arange(3))
    assert list(window.holds) == [0, 1, 2]
    # Any time in the set gives back a speed inside the +-12 % band once the fewest holds are
    # flown.
    for time in np.linspace(window.earliest, window.latest, 400):
        holds = window.holds_at(time)
        if holds is None:
            assert window.upper[0] < time < window.lower[2]
            continue
        speed = edge_speed(45_000.0, 100.0, time, holds, 180.0)
        assert 0.88 * 80.0 - 1e-9 <= speed <= 1.12 * 80.0 + 1e-9
    # earliest_from: inside a gap it jumps to the next piece and its holds.
    gap_time = 0.5 * (window.upper[0] + window.lower[1])
    assert window.earliest_from(gap_time) == (pytest.approx(window.lower[1]), 1)
    assert window.earliest_from(window.latest + 1.0) is None


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("mode", ["one runway", "two fixed runways", "runway choice"])
def test_exact_agrees_with_milp_on_fixed_order(seed: int, mode: str) -> None:
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.integers(6, 15))
    runways, choice = {
        "one runway": (1, False),
        "two fixed runways": (2, False),
        "runway choice": (2, True),
    }[mode]
    density = float(rng.uniform(25.0, 60.0) if choice else rng.uniform(50.0, 110.0))
    problem = random_problem(rng, n, runways, choice, density=density)
    exact = solve_fixed_order(problem)
    milp = solve_milp(problem)
    assert exact.status == milp.status
    if exact.status != SolveStatus.OPTIMAL:
        return
    exact_cost = check_schedule(problem, exact.landing_times, exact.runway_indices, exact.holds)
    milp_cost = check_schedule(problem, milp.landing_times, milp.runway_indices, milp.holds)
    assert exact_cost == pytest.approx(exact.cost, abs=1e-6)
    assert milp_cost == pytest.approx(exact_cost, abs=1e-3)


def test_both_report_infeasibility() -> None:
    window = ArrivalTimeSet.interval(0.0, 10.0)
    problem = LandingProblem(
        (window, window), np.array([0.0, 0.0]), np.full((2, 2), 60.0), order=LandingOrder.FIXED
    )
    assert solve_fixed_order(problem).status == SolveStatus.INFEASIBLE
    assert "aircraft 1" in solve_fixed_order(problem).message
    assert solve_milp(problem).status == SolveStatus.INFEASIBLE


def test_hold_penalty_changes_the_cost_but_not_the_schedule() -> None:
    # Corollary of the earliest-is-optimal lemma: in fixed order w only adds w * holds.
    for seed in range(10):
        rng = np.random.default_rng(seed)
        problem = random_problem(rng, 14, density=60.0)
        free = dataclasses.replace(problem, hold_cost=0.0)
        with_penalty, without = solve_fixed_order(problem), solve_fixed_order(free)
        if not with_penalty.ok:
            continue
        assert np.array_equal(with_penalty.landing_times, without.landing_times)
        assert with_penalty.cost == pytest.approx(without.cost + 600.0 * with_penalty.holds.sum())
        assert solve_milp(free).cost == pytest.approx(without.cost, abs=1e-3)


def test_exact_refuses_what_it_cannot_solve() -> None:
    problem = random_problem(np.random.default_rng(0), 5)
    with pytest.raises(ValueError):
        solve_fixed_order(dataclasses.replace(problem, earliness_cost=np.ones(5)))
    with pytest.raises(ValueError):
        solve_fixed_order(
            dataclasses.replace(problem, order=LandingOrder.SHIFTED, position_shift=1)
        )
    with pytest.raises(ValueError):
        solve_fixed_order(dataclasses.replace(problem, order=LandingOrder.FREE))
    with pytest.raises(ValueError):
        earliest_schedule(problem, np.ones(5, dtype=int))


def grid_dp(problem: LandingProblem) -> float:
    """Fixed order on fixed runways (lanes = identity dependence), integer data: DP over integer
    times.

    With integer window ends, targets and separations, every vertex of every fixed-piece
    LP is integer, so the optimum is on the integer grid.
    """
    horizon = int(max(w.latest for w in problem.windows)) + 1
    grid = np.arange(horizon + 1, dtype=float)
    runways = np.argmax(problem.allowed_runways, axis=1)
    total = 0.0
    for lane in range(len(problem.runways)):
        value = None
        previous = None
        for aircraft in problem.reference_order:
            if runways[aircraft] != lane:
                continue
            window = problem.windows[aircraft]
            cost = np.full(grid.size, np.inf)
            for low, high, holds in zip(window.lower, window.upper, window.holds):
                inside = (grid >= low) & (grid <= high)
                gap = grid - problem.target_times[aircraft]
                piece = (
                    np.where(
                        gap >= 0,
                        problem.lateness_cost[aircraft] * gap,
                        -problem.earliness_cost[aircraft] * gap,
                    )
                    + problem.hold_cost * holds
                )
                cost = np.where(inside, np.minimum(cost, piece), cost)
            if value is not None:
                best_before = np.minimum.accumulate(value)  # min over t' <= t
                shift = int(problem.separation[previous, aircraft])
                reachable = np.full(grid.size, np.inf)
                reachable[shift:] = best_before[: grid.size - shift]
                cost = cost + reachable
            value, previous = cost, aircraft
        if value is not None:
            total += float(np.min(value))
    return total


def integer_problem(rng: np.random.Generator, n: int, runways: int) -> LandingProblem:
    lows = np.sort(rng.integers(0, 8 * n, size=n)).astype(float)
    widths = rng.integers(2, 9, size=n).astype(float)
    hold = 20.0
    windows = tuple(
        ArrivalTimeSet(
            lows[i] + hold * np.arange(3), lows[i] + widths[i] + hold * np.arange(3), np.arange(3)
        )
        for i in range(n)
    )
    targets = lows + rng.integers(0, 6, size=n)
    categories = rng.integers(0, 4, size=n)
    table = np.array([[4, 6, 6, 10], [4, 5, 5, 8], [3, 3, 3, 7], [3, 3, 3, 4]], dtype=float)
    return LandingProblem(
        windows,
        targets,
        separation_matrix(categories, table),
        earliness_cost=rng.choice([-1.0, 0.0, 0.5, 1.0, 2.0], size=n),
        lateness_cost=rng.choice([1.0, 2.0, 3.0], size=n),
        hold_cost=float(rng.integers(0, 15)),
        runways=tuple(f"R{k}" for k in range(runways)),
        order=LandingOrder.FIXED,
        allowed_runways=np.eye(runways, dtype=bool)[rng.integers(0, runways, size=n)],
    )


@pytest.mark.parametrize("seed", range(20))
def test_milp_with_earliness_costs_matches_an_integer_grid_dp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    problem = integer_problem(rng, int(rng.integers(4, 9)), int(rng.integers(1, 3)))
    truth = grid_dp(problem)
    milp = solve_milp(problem)
    if not np.isfinite(truth):
        assert milp.status == SolveStatus.INFEASIBLE
        return
    assert milp.optimal
    assert check_schedule(
        problem, milp.landing_times, milp.runway_indices, milp.holds
    ) == pytest.approx(truth, abs=1e-4)


def test_core_consistency_check_accepts_solutions_and_catches_tampering() -> None:
    from atm_runway import separation_violations

    rng = np.random.default_rng(42)
    problem = random_problem(rng, 12, 2, True, density=40.0)
    schedule = solve_fixed_order(problem)
    assert schedule.ok and separation_violations(problem, schedule) == []
    # Move the second aircraft on some runway onto its leader: separation must be reported.
    order = list(problem.reference_order)
    for leader, trailer in zip(order[:-1], order[1:]):
        if schedule.runway_indices[leader] == schedule.runway_indices[trailer]:
            break
    tampered = dataclasses.replace(schedule, landing_times=schedule.landing_times.copy())
    tampered.landing_times[trailer] = tampered.landing_times[leader]
    assert any(
        "needs" in line or "outside" in line for line in separation_violations(problem, tampered)
    )
