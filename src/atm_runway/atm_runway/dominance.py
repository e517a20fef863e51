"""Complete orders: pairs of aircraft whose landing order can be fixed before solving.

Two aircraft i and j are *interchangeable for separation* when swapping them changes no
separation requirement: the same allowed runways, equal rows and columns of the same-runway
and cross-runway separation matrices towards every third aircraft, and S_ij <= S_ji,
C_ij <= C_ji between themselves (for aircraft of one wake category all of this holds).

Exchange argument. Let i and j be interchangeable with single-interval windows,
E_i <= E_j and L_i <= L_j, and let the cost difference c_i - c_j be non-decreasing on
[E_j, L_i] (i's cost rises at least as fast as j's wherever both can land). Take a
schedule in which j lands at a first and i at b > a (``a`` and ``b`` both lie in
[E_j, L_i]). Giving i the slot (a, runway of j) and j the slot (b, runway of i) keeps the
schedule feasible - the windows contain the new times, every third aircraft sees the same
separations, and the pair itself needs S_ij <= S_ji, which held for the old order - and
changes the cost by [c_i(a) + c_j(b)] - [c_i(b) + c_j(a)] = -(c_i - c_j)(b) + (c_i - c_j)(a)
<= 0. So i may be landed no later than j.

For the piecewise-linear costs of a ``LandingProblem`` (earliness e, lateness l, target T)
c_i - c_j has slope (slope of c_i) - (slope of c_j) between the breakpoints T_i and T_j;
non-decreasing means that difference is >= 0 on every piece of [E_j, L_i]. With equal
targets and costs it holds for any windows with E_i <= E_j and L_i <= L_j; with
T_i <= T_j it holds when e_i <= e_j and l_i >= l_j (on [T_i, T_j] the slope difference is
l_i + e_j >= 0 for convex costs).

All such pairs can be fixed together. Every relation i -> j found here has i before j in
the order by (T, E, L, index), so it has no cycle; given an optimal schedule that breaks
some of the relations, each exchange above removes an inversion with respect to that
total order and costs nothing, so after finitely many exchanges an optimal schedule keeps
every relation (the classical complete-order argument, e.g. Psaraftis 1980 and De Maere,
Atkin and Burke 2018 for runway sequencing).

Only the FREE order uses this: FIXED orders are fixed already, and exchanging two
aircraft moves them in the position count that SHIFTED limits.
"""

from __future__ import annotations

import numpy as np

from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    schedule_cost,
)


def _slope(problem: LandingProblem, aircraft: int, time: float) -> float:
    """Slope of c_aircraft at ``time`` (away from its target) [cost / s]."""
    if time < problem.target_times[aircraft]:
        return -float(problem.earliness_cost[aircraft])
    return float(problem.lateness_cost[aircraft])


def _cost_difference_rises(
    problem: LandingProblem, first: int, second: int, low: float, high: float
) -> bool:
    """Whether c_first - c_second is non-decreasing on [low, high] [s]."""
    if high <= low:
        return True
    cuts = sorted(
        {low, high}
        | {
            float(t)
            for t in (problem.target_times[first], problem.target_times[second])
            if low < t < high
        }
    )
    return all(
        _slope(problem, first, middle) - _slope(problem, second, middle) >= -1e-12
        for middle in ((a + b) / 2 for a, b in zip(cuts[:-1], cuts[1:]))
    )


def _interchangeable(problem: LandingProblem, i: int, j: int) -> bool:
    """Rows and columns equal towards every third aircraft, and S_ij <= S_ji, C_ij <= C_ji."""
    same, cross = problem.separation, problem.cross_separation
    others = np.ones(problem.size, dtype=bool)
    others[[i, j]] = False
    for matrix in (same, cross):
        if not (
            np.array_equal(matrix[i, others], matrix[j, others])
            and np.array_equal(matrix[others, i], matrix[others, j])
            and matrix[i, j] <= matrix[j, i]
        ):
            return False
    return bool(np.array_equal(problem.allowed_runways[i], problem.allowed_runways[j]))


def complete_orders(problem: LandingProblem) -> list[tuple[int, int]]:
    """Pairs (i, j) such that some optimal schedule lands i no later than j (module docstring).

    Empty unless the order is FREE. Only aircraft with single-interval windows are paired.
    Cost: O(n^2) pair checks, each O(n).

    Returns:
        (i, j) aircraft index pairs, each with i before j by (target, earliest, latest, index).
    """
    n = problem.size
    if problem.order != LandingOrder.FREE or n < 2:
        return []
    earliest = np.array([w.earliest for w in problem.windows])
    latest = np.array([w.latest for w in problem.windows])
    simple = np.array([len(w) == 1 for w in problem.windows])
    rank = [int(a) for a in np.lexsort((np.arange(n), latest, earliest, problem.target_times))]
    pairs = []
    for k, i in enumerate(rank):
        if not simple[i]:
            continue
        for j in rank[k + 1 :]:
            if not simple[j] or earliest[i] > earliest[j] or latest[i] > latest[j]:
                continue
            if _cost_difference_rises(problem, i, j, earliest[j], latest[i]) and _interchangeable(
                problem, i, j
            ):
                pairs.append((i, j))
    return pairs


def respect_orders(
    problem: LandingProblem, schedule: LandingSchedule, orders: list[tuple[int, int]]
) -> LandingSchedule:
    """The schedule with the exchanges of the module docstring applied until it keeps every
    (i, j) of ``orders`` (t_i <= t_j); feasibility kept, cost no higher.

    Each exchange swaps the landing slots (time, runway) of a pair that breaks its
    order; it removes an inversion of the (target, earliest, latest, index) order that
    ``complete_orders`` follows, so at most n (n - 1) / 2 exchanges happen.
    """
    if not schedule.ok or not orders:
        return schedule
    times = schedule.landing_times.copy()
    runways = schedule.runway_indices.copy()
    holds = schedule.holds.copy()
    for _ in range(len(orders) * (len(orders) + 1) // 2 + 1):
        broken = [(i, j) for i, j in orders if times[i] > times[j]]
        if not broken:
            break
        for i, j in broken:
            if times[i] > times[j]:
                times[[i, j]] = times[[j, i]]
                runways[[i, j]] = runways[[j, i]]
    return LandingSchedule(
        schedule.status,
        schedule.message,
        times,
        runways,
        holds,
        schedule_cost(problem, times, holds),
        schedule.solve_time,
        bound=schedule.bound if schedule.status == SolveStatus.FEASIBLE else None,
    )
