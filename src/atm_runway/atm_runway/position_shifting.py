"""Exact dynamic programme for constrained position shifting with runway choice.

After Balakrishnan and Chandran (2010): with ``order=SHIFTED`` and shift k, the aircraft at
reference place q lands at a place in [q - k, q + k] of the landing sequence. When p
aircraft have landed, every aircraft of reference place < p - k has landed and none of
place >= p + k has, so the landed set is fixed by which of the 2k places p - k .. p + k - 1
have landed: a bit mask. A label at stage p is that mask, the last aircraft and landing
time on every runway, and the cost so far. Extending it by an aircraft q (place within k
of p; the one at p - k must go now if still waiting) on an allowed runway r lands q at the
earliest time of its window separated from the last aircraft of every runway, by
``separation`` behind the last of r and ``cross_runway_separation`` behind the last of
another runway.

Exact when (checked; ``solve_position_shifting`` raises ValueError otherwise):

* every runway depends on every other (one landing sequence, as on a single runway, so
  that places are counted among all aircraft, the rule of ``LandingOrder.SHIFTED``);
* costs are non-decreasing in time (earliness cost <= 0 <= lateness cost): for a given
  sequence and runways the earliest times are optimal (the lemma of ``exact``), and a
  label with no later times per runway and no higher cost dominates;
* separating from the last aircraft of each runway separates from all earlier ones:
  S_ik <= S_ij + S_jk and C_ik <= S_ij + C_jk for all i, j, k (S the same-runway and C
  the cross-runway matrix).

Cost: n stages, at most C(2k, k) masks, labels per mask bounded by the Pareto sets of the
runway states; k <= 4 and tens of aircraft run in well under a second. Problems outside
these limits (independent runways, earliness penalised, non-metric separation): use
``milp.solve_milp``.
"""

from __future__ import annotations

import time as _time

import numpy as np

from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    schedule_cost,
)

#: The landings of a label, latest first: (aircraft, runway, time [s], holds, the earlier ones).
History = tuple[int, int, float, int, "History"] | None
#: A label: (cost, last aircraft per runway (-1 unused), its landing time per runway (-inf
#: unused), history).
Label = tuple[float, tuple[int, ...], tuple[float, ...], History]


def outside_limits(problem: LandingProblem) -> str:
    """Why ``solve_position_shifting`` cannot solve ``problem`` exactly, or "" when it can."""
    if problem.order != LandingOrder.SHIFTED:
        return f"position shifting needs order=SHIFTED (not {problem.order.name})"
    if not np.all(problem.runway_dependence):
        return (
            "the position-shifting programme needs every runway dependent on every other "
            "(one landing sequence); milp.solve_milp solves the others"
        )
    if not problem.has_monotone_costs():
        return (
            "the position-shifting programme needs costs non-decreasing in time "
            "(earliness cost <= 0 <= lateness cost)"
        )
    same, cross = problem.separation, problem.cross_separation
    through_same = same[:, :, None] + same[None, :, :]  # [i, j, k] = S_ij + S_jk
    through_cross = same[:, :, None] + cross[None, :, :]  # [i, j, k] = S_ij + C_jk
    if np.any(same[:, None, :] > through_same + 1e-9) or (
        len(problem.runways) > 1 and np.any(cross[:, None, :] > through_cross + 1e-9)
    ):
        return "the position-shifting programme needs S_ik <= S_ij + S_jk and C_ik <= S_ij + C_jk"
    return ""


def _check_applicable(problem: LandingProblem) -> None:
    reason = outside_limits(problem)
    if reason:
        raise ValueError(reason)


def solve_position_shifting(problem: LandingProblem) -> LandingSchedule:
    """Optimal schedule under constrained position shifting (see the module docstring for when it
    is exact).

    Returns:
        OPTIMAL with the schedule, or INFEASIBLE when no sequence within the shift fits the
            windows.

    Raises:
        ValueError: outside the programme's limits.
    """
    _check_applicable(problem)
    assert problem.position_shift is not None  # LandingProblem requires it with SHIFTED
    started = _time.perf_counter()
    n, runway_count, shift = problem.size, len(problem.runways), int(problem.position_shift)
    if n == 0:
        return LandingSchedule.empty()
    reference = list(problem.reference_order)
    same, cross = problem.separation.tolist(), problem.cross_separation.tolist()
    allowed = [np.flatnonzero(problem.allowed_runways[a]).tolist() for a in range(n)]
    # Mask bit j: reference place p - k + j has landed; places before 0 count as landed.
    stage: dict[int, list[Label]] = {
        (1 << shift) - 1: [(0.0, (-1,) * runway_count, (-np.inf,) * runway_count, None)]
    }
    for place in range(n):
        following: dict[int, list[Label]] = {}
        base = place - shift
        for mask, labels in stage.items():
            if base >= 0 and not mask & 1:
                waiting = [base]  # the aircraft at place - k can wait no longer
            else:
                waiting = [
                    q
                    for q in range(max(0, base), min(n, place + shift + 1))
                    if q - base == 2 * shift or not mask >> (q - base) & 1
                ]
            for q in waiting:
                aircraft = reference[q]
                window = problem.windows[aircraft]
                next_mask = (mask | 1 << (q - base)) >> 1
                for cost, lasts, times, history in labels:
                    for runway in allowed[aircraft]:
                        bound = -np.inf
                        for other in range(runway_count):
                            leader = lasts[other]
                            if leader >= 0:
                                gap = (same if other == runway else cross)[leader][aircraft]
                                bound = max(bound, times[other] + gap)
                        landing = window.earliest_from(bound)
                        if landing is None:
                            continue
                        time, holds = landing
                        new_lasts = lasts[:runway] + (aircraft,) + lasts[runway + 1 :]
                        new_times = times[:runway] + (time,) + times[runway + 1 :]
                        label: Label = (
                            cost + problem.aircraft_cost(aircraft, time, holds),
                            new_lasts,
                            new_times,
                            (aircraft, runway, time, holds, history),
                        )
                        following.setdefault(next_mask, []).append(label)
        stage = {mask: _pareto(labels) for mask, labels in following.items()}
        if not stage:
            return LandingSchedule.failure(
                SolveStatus.INFEASIBLE,
                f"no sequence within {shift} places fits the windows (stuck at place {place})",
                n,
                _time.perf_counter() - started,
            )
    best = min(
        (label for labels in stage.values() for label in labels), key=lambda label: label[0]
    )
    landing_times = np.full(n, np.nan)
    runway_indices = np.full(n, -1, dtype=int)
    hold_counts = np.zeros(n, dtype=int)
    history = best[3]
    while history is not None:
        aircraft, runway, time, held, history = history
        landing_times[aircraft], runway_indices[aircraft], hold_counts[aircraft] = (
            time,
            runway,
            held,
        )
    return LandingSchedule(
        SolveStatus.OPTIMAL,
        "",
        landing_times,
        runway_indices,
        hold_counts,
        schedule_cost(problem, landing_times, hold_counts),
        _time.perf_counter() - started,
    )


def _pareto(labels: list[Label]) -> list[Label]:
    """Labels no other one dominates: same last aircraft per runway, no later times, no higher
    cost."""
    kept: list[Label] = []
    by_lasts: dict[tuple[int, ...], list[Label]] = {}
    for label in sorted(labels, key=lambda label: label[0]):
        rivals = by_lasts.setdefault(label[1], [])
        if any(all(a <= b + 1e-9 for a, b in zip(rival[2], label[2])) for rival in rivals):
            continue
        rivals.append(label)
        kept.append(label)
    return kept
