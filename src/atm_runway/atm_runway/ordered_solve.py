"""Landing problems of a receding-horizon cycle, solved in first-come-first-served order.

Aircraft keep the first-come-first-served order of their nominal times at every node, the
order every earlier plan used, so the previous plan stays feasible when the aircraft fly it
(recursive feasibility). When it cannot be met (aircraft off their plans) the order of
expected times is tried; when aircraft with fixed times are themselves too close to each
other (uncommanded traffic after a late start) no separation is required between two fixed
aircraft, the others are planned around them and the note names the shortfalls
(:func:`solve_ordered`). Only then is the instance infeasible.
"""

from __future__ import annotations

import numpy as np

from .exact import earliest_schedule, first_come_first_served_runways, solve_fixed_order
from .landing_problem import LandingProblem, LandingSchedule, SolveStatus
from .milp import solve_milp
from .schedule import Stage2Settings


def solve_landing(problem: LandingProblem, stage2: Stage2Settings) -> LandingSchedule:
    """One landing problem by the solver of ``stage2`` (the MILP, or the fixed-order exact one
    with runways first come first served when the assignment is "earliest")."""
    if stage2.solver == "milp":
        return solve_milp(problem, stage2.milp)
    if stage2.runway_assignment == "earliest":
        allowed_runways = problem.allowed_runways
        if allowed_runways.sum(axis=1).max(initial=1) > 1:
            allowed = np.zeros_like(allowed_runways)
            allowed[np.arange(problem.size), first_come_first_served_runways(problem)] = True
            problem = replace_problem(problem, allowed_runways=allowed)
    return solve_fixed_order(problem)


def solve_ordered(
    problem: LandingProblem, fixed: np.ndarray, stage2: Stage2Settings
) -> tuple[LandingSchedule, str]:
    """Solve a landing problem whose ``fixed`` aircraft cannot move; returns the schedule and a
    note.

    In order: first come first served by nominal time (the plans' own order); by expected
    time (aircraft deviated from their plans); and, when aircraft with fixed times are
    themselves too close (uncommanded traffic, e.g. after a late start), with no
    separation required between two fixed aircraft, runways by the controller's rule
    (the label-setting runway choice needs the triangle inequality that this breaks) -
    a degraded plan whose note names the shortfalls.

    Args:
        problem: the landing problem (order FIXED, reference order by nominal time).
        fixed: shape (n,) bool, the aircraft whose window is a fixed time.
        stage2: the solver settings.
    """
    schedule = solve_landing(problem, stage2)
    if schedule.ok or schedule.status != SolveStatus.INFEASIBLE or problem.size == 0:
        return schedule, ""
    expected = np.array(
        [
            w.earliest if fixed[i] else max(float(problem.target_times[i]), w.earliest)
            for i, w in enumerate(problem.windows)
        ]
    )
    by_expected = tuple(int(i) for i in np.argsort(expected, kind="stable"))
    retry = solve_landing(replace_problem(problem, reference_order=by_expected), stage2)
    if retry.ok:
        return retry, "first come first served by expected time (aircraft off their plans)"
    if int(np.sum(fixed)) < 2:
        return schedule, ""
    relaxed_separation = np.where(np.logical_and.outer(fixed, fixed), 0.0, problem.separation)
    for order in (problem.reference_order, by_expected):
        relaxed = replace_problem(problem, separation=relaxed_separation, reference_order=order)
        degraded = earliest_schedule(relaxed, first_come_first_served_runways(relaxed))
        if degraded.ok:
            return degraded, shortfalls(problem, degraded, fixed)
    return schedule, ""


def shortfalls(
    problem: LandingProblem, schedule: LandingSchedule, fixed: np.ndarray, listed: int = 3
) -> str:
    """Pairs of fixed aircraft landing closer than their separation on one runway, as a note."""
    pairs = []
    for lane in range(len(problem.runways)):
        members = [
            i
            for i in np.argsort(schedule.landing_times, kind="stable")
            if schedule.runway_indices[i] == lane
        ]
        for leader, follower in zip(members[:-1], members[1:]):
            gap = schedule.landing_times[follower] - schedule.landing_times[leader]
            needed = problem.separation[leader, follower]
            if fixed[leader] and fixed[follower] and gap < needed - 1e-6:
                pairs.append(
                    f"{problem.names[leader]}/{problem.names[follower]} {needed - gap:.0f} s short"
                )
    shown = ", ".join(pairs[:listed]) + (
        f" and {len(pairs) - listed} more" if len(pairs) > listed else ""
    )
    return (
        f"aircraft with fixed times are too close ({shown or 'at a merge fix'}); "
        "the others are planned around them"
    )


def replace_problem(problem: LandingProblem, **changes) -> LandingProblem:
    """A LandingProblem with some fields changed (re-validated)."""
    fields = {
        name: getattr(problem, name)
        for name in (
            "windows",
            "target_times",
            "separation",
            "earliness_cost",
            "lateness_cost",
            "hold_cost",
            "runways",
            "allowed_runways",
            "runway_dependence",
            "cross_runway_separation",
            "order",
            "reference_order",
            "position_shift",
            "names",
        )
    }
    fields.update(changes)
    return LandingProblem(**fields)
