"""A fast feasible schedule for any LandingProblem: greedy insertion in reference order.

Aircraft are taken in ``reference_order``. Each goes to the allowed runway and the time
of its window, at or after the earliest time separated from every aircraft already placed
on a dependent runway, of least own cost c_i(t) (for a convex piece the best time is the
target clipped into what remains of the piece); ties go to the earlier time. A time chosen
late for one aircraft can leave no room for a later one, so when that happens the pass is
repeated landing everyone as early as possible (the schedule that keeps most room).

The result respects every order rule: on dependent runways aircraft land in reference
order, which is the FIXED order, a shift of 0 places, and one of the FREE orders. It is
not optimal in general; ``milp.solve_milp`` starts from it. O(n^2 R^2) in plain Python.
"""

from __future__ import annotations

import numpy as np

from .landing_problem import LandingProblem, LandingSchedule, SolveStatus, schedule_cost


def _best_time(
    low: float, high: float, target: float, early: float, late: float
) -> tuple[float, float]:
    """Least-cost time in [low, high] [s] of e max(0, T - t) + l max(0, t - T) and that cost."""
    best: tuple[float, float] | None = None
    for time in (low, min(max(target, low), high), high):
        gap = time - target
        cost = late * gap if gap >= 0 else -early * gap
        if best is None or cost < best[1] - 1e-12:
            best = (time, cost)
    assert best is not None  # the first candidate always is
    return best


def _insert(
    problem: LandingProblem, seek_target: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str | None]:
    n = problem.size
    separation, cross = problem.separation.tolist(), problem.cross_separation.tolist()
    dependence = problem.runway_dependence.tolist()
    targets = problem.target_times.tolist()
    early, late = problem.earliness_cost.tolist(), problem.lateness_cost.tolist()
    times, runways, holds = np.full(n, np.nan), np.full(n, -1, dtype=int), np.zeros(n, dtype=int)
    placed: list[tuple[int, int, float]] = []  # (aircraft, runway, time)
    for aircraft in problem.reference_order:
        window = problem.windows[aircraft]
        best: tuple[float, float, int, int] | None = None  # (cost, time, runway, holds)
        for runway in np.flatnonzero(problem.allowed_runways[aircraft]).tolist():
            bound = -np.inf
            for other, other_runway, other_time in placed:
                if dependence[other_runway][runway]:
                    matrix = separation if other_runway == runway else cross
                    bound = max(bound, other_time + matrix[other][aircraft])
            for low, high, count in zip(
                window.lower.tolist(), window.upper.tolist(), window.holds.tolist()
            ):
                if high < bound:
                    continue
                start = max(bound, low)
                if seek_target:
                    time, cost = _best_time(
                        start, high, targets[aircraft], early[aircraft], late[aircraft]
                    )
                else:
                    time, cost = start, problem.aircraft_cost(aircraft, start, 0)
                option = (cost + problem.hold_cost * count, time, runway, count)
                if best is None or option[:2] < best[:2]:
                    best = option
                if not seek_target:
                    break
        if best is None:
            return (
                times,
                runways,
                holds,
                f"{problem.names[aircraft]} fits on no runway after the aircraft ahead of it",
            )
        _, times[aircraft], runways[aircraft], holds[aircraft] = best
        placed.append((aircraft, best[2], best[1]))
    return times, runways, holds, None


def greedy_schedule(problem: LandingProblem) -> LandingSchedule:
    """Greedy insertion (see the module docstring).

    Returns:
        FEASIBLE (bound -inf, not proven anything) with the schedule, or INFEASIBLE when
        even the earliest pass leaves an aircraft without a time (the problem may still
        be feasible in another order).
    """
    reason = None
    for seek_target in (True, False):
        times, runways, holds, reason = _insert(problem, seek_target)
        if reason is None:
            return LandingSchedule(
                SolveStatus.FEASIBLE,
                "greedy insertion in reference order",
                times,
                runways,
                holds,
                schedule_cost(problem, times, holds),
            )
    return LandingSchedule.failure(
        SolveStatus.INFEASIBLE, f"greedy insertion: {reason}", problem.size
    )
