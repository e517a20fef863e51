"""Exact dynamic programme over subsets for small free-order problems on integer data.

Setting: order FREE, at most ``MAX_AIRCRAFT`` aircraft, one runway or identical independent
runways (every aircraft may use every runway, no runway depends on another), a separation
with the triangle inequality (separating an aircraft from the one before it on its runway
separates it from all earlier ones), and integer data: window pieces, targets and
separations in whole seconds. Costs are any of a ``LandingProblem`` (convex in t away from
holds, holds paid per piece).

Integer times suffice. Once the runways and the sequence on each are fixed, the landing
times solve a linear programme whose constraints are differences t_j - t_i >= S_ij and
bounds, with the cost split t - T = l - e at integer targets: a totally unimodular system
with integer right-hand sides, so an optimal vertex has integer times.

One runway (Held and Karp's recursion with time): F(M, j, t) is the least cost of landing
exactly the aircraft of M on one runway, j last at time t,

    F({j}, j, t) = c_j(t),
    F(M, j, t) = c_j(t) + min_{i in M - j} min_{s <= t - S_ij} F(M - j, i, s),

kept as one vector over j's integer times per (M, j) (the inner minimum is a running
minimum). Complete orders (``dominance``) prune sequences that break them (an optimal
schedule keeps them all, so each of its runways does); with non-negative costs an upper
bound U (the greedy schedule's cost) drops states costing more and the times at which an
aircraft alone would cost more. Several runways: the best split of the aircraft
into one set per runway, P_r(M) = min over blocks B of M holding M's lowest aircraft of
F*(B) + P_{r-1}(M - B), with F*(B) = min_{j, t} F(B, j, t).

Cost: about 2^n n^2 vector operations of a window's length, and 3^n R steps for the split;
at n = 12 about a second. ``outside_limits`` says why a problem is out of reach.
"""

from __future__ import annotations

import time as _time

import numpy as np

from .dominance import complete_orders
from .greedy import greedy_schedule
from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    schedule_cost,
)

#: Largest problem the programme takes: time and memory grow as 2^n n^2 and 2^n n W (W the
#: mean window in seconds; 0.15 GB measured at n = 12 and W ~ 1,300 s, where states pruned by
#: the upper bound are never stored).
MAX_AIRCRAFT = 12
#: Largest memory the programme may need without pruning, 2^n n (W + 1) 8 bytes [bytes].
MAX_STATE_BYTES = 1 << 30


def _integer(values: np.ndarray) -> bool:
    return bool(np.all(np.isfinite(values)) and np.all(values == np.round(values)))


def grid_limits(problem: LandingProblem, method: str) -> str:
    """Why ``problem`` is not a free-order problem on identical independent runways with a
    separation with the triangle inequality and integer data (the setting of the programmes
    on the integer time grid, this one and ``column_generation``), or "" when it is;
    ``method`` names the programme in the reason."""
    if problem.order != LandingOrder.FREE:
        return f"{method} needs order=FREE (not {problem.order.name})"
    runway_count = len(problem.runways)
    if runway_count > 1 and not (
        problem.allowed_runways.all()
        and np.array_equal(problem.runway_dependence, np.eye(runway_count, dtype=bool))
    ):
        return f"{method} needs identical independent runways"
    if problem.size > 1 and not problem.separation_is_metric:
        return f"{method} needs a separation with the triangle inequality"
    pieces = [np.concatenate([w.lower, w.upper]) for w in problem.windows]
    data = [problem.target_times, problem.separation.ravel(), *pieces]
    if not all(_integer(np.asarray(values, dtype=float)) for values in data):
        return f"{method} needs windows, targets and separations in whole seconds"
    return ""


def outside_limits(problem: LandingProblem) -> str:
    """Why ``solve_subsets`` cannot solve ``problem`` exactly, or "" when it can."""
    if problem.size > MAX_AIRCRAFT:
        return f"the subset programme takes at most {MAX_AIRCRAFT} aircraft ({problem.size})"
    reason = grid_limits(problem, "the subset programme")
    if reason:
        return reason
    lengths = [w.latest - w.earliest + 1.0 for w in problem.windows]
    if (1 << problem.size) * problem.size * float(np.mean(lengths or [0.0])) * 8 > MAX_STATE_BYTES:
        return "the subset programme would need more than 1 GiB for these windows"
    return ""


def _own_costs(problem: LandingProblem, upper_bound: float) -> list[tuple[int, np.ndarray]]:
    """Per aircraft, the first integer time of its grid and c_i on the grid (inf outside its
    pieces), the grid cut where c_i alone exceeds ``upper_bound`` (inf unless every cost is
    non-negative)."""
    grids = []
    for i, window in enumerate(problem.windows):
        low, high = int(round(window.earliest)), int(round(window.latest))
        target = float(problem.target_times[i])
        early, late = float(problem.earliness_cost[i]), float(problem.lateness_cost[i])
        if np.isfinite(upper_bound):
            if early > 0:
                low = max(low, int(np.floor(target - upper_bound / early)))
            if late > 0:
                high = min(high, int(np.ceil(target + upper_bound / late)))
        times = np.arange(low, max(low, high) + 1, dtype=float)
        gap = times - target
        cost = np.where(gap >= 0, late * gap, -early * gap)
        holds = np.full(times.size, np.inf)
        for lower, upper, count in zip(window.lower, window.upper, window.holds):
            inside = (times >= lower) & (times <= upper)
            holds = np.where(inside, np.minimum(holds, count), holds)
        grids.append((low, cost + problem.hold_cost * holds))
    return grids


def solve_subsets(problem: LandingProblem) -> LandingSchedule:
    """Optimal schedule by the subset programme (module docstring).

    Returns:
        OPTIMAL with the schedule, or INFEASIBLE when no schedule exists.

    Raises:
        ValueError: outside the programme's limits (``outside_limits``).
    """
    reason = outside_limits(problem)
    if reason:
        raise ValueError(reason)
    started = _time.perf_counter()
    n, runway_count = problem.size, len(problem.runways)
    if n == 0:
        return LandingSchedule.empty()
    start = greedy_schedule(problem)
    non_negative = bool(
        np.all(problem.earliness_cost >= 0)
        and np.all(problem.lateness_cost >= 0)
        and problem.hold_cost >= 0
    )
    # a partial schedule can cost more than a whole one only when some cost can be negative
    upper_bound = start.cost + 1e-6 if start.ok and non_negative else np.inf
    grids = _own_costs(problem, upper_bound)
    separation = np.rint(problem.separation).astype(int)
    # bit j of followers[i]: i lands no later than j (complete orders), so on one runway i
    # never follows j
    followers = [0] * n
    for i, j in complete_orders(problem):
        followers[i] |= 1 << j
    values: dict[tuple[int, int], np.ndarray] = {}
    for j in range(n):
        if np.isfinite(grids[j][1]).any():
            values[(1 << j, j)] = grids[j][1]
    best_single = np.full(1 << n, np.inf)
    best_single[0] = 0.0
    by_mask: dict[int, list[int]] = {}
    for mask, last in values:
        by_mask.setdefault(mask, []).append(last)
    for mask in range(1, 1 << n):
        for last in by_mask.pop(mask, []):
            vector = values[(mask, last)]
            best_single[mask] = min(best_single[mask], float(vector.min()))
            running = np.minimum.accumulate(vector)
            first = grids[last][0]
            for following in range(n):
                bit = 1 << following
                if mask & bit or mask & followers[following]:
                    continue
                low, own = grids[following]
                index = np.arange(low, low + own.size) - separation[last, following] - first
                reach = np.where(index < 0, np.inf, running[np.clip(index, 0, running.size - 1)])
                candidate = own + reach
                if not candidate.min() <= upper_bound:
                    continue
                key = (mask | bit, following)
                if key in values:
                    np.minimum(values[key], candidate, out=values[key])
                else:
                    values[key] = candidate
                    by_mask.setdefault(mask | bit, []).append(following)
    full = (1 << n) - 1
    # split among the runways: split[r][mask] with r + 1 runways, and the block chosen
    split = [best_single]
    choice: list[np.ndarray] = []
    for _ in range(runway_count - 1):
        previous = split[-1]
        current = previous.copy()
        chosen = np.zeros(1 << n, dtype=np.int64)  # 0: everything on the runways before
        for mask in range(1, full + 1):
            low_bit = mask & -mask
            rest = mask ^ low_bit
            sub = rest
            while True:
                block = sub | low_bit
                total = best_single[block] + previous[mask ^ block]
                if total < current[mask]:
                    current[mask], chosen[mask] = total, block
                if sub == 0:
                    break
                sub = (sub - 1) & rest
        split.append(current)
        choice.append(chosen)
    if not np.isfinite(split[-1][full]):
        return LandingSchedule.failure(
            SolveStatus.INFEASIBLE,
            "no schedule of these aircraft exists",
            n,
            _time.perf_counter() - started,
        )
    blocks = []
    mask = full
    for level in range(runway_count - 1, 0, -1):
        block = int(choice[level - 1][mask])
        if block:
            blocks.append(block)
            mask ^= block
    if mask:
        blocks.append(mask)
    times = np.full(n, np.nan)
    runways = np.full(n, -1, dtype=int)
    for runway, block in enumerate(blocks):
        _trace_back(block, values, grids, separation, times)
        for j in range(n):
            if block >> j & 1:
                runways[j] = runway
    holds = np.array(
        [problem.windows[i].holds_at(float(times[i])) or 0 for i in range(n)], dtype=int
    )
    return LandingSchedule(
        SolveStatus.OPTIMAL,
        "",
        times,
        runways,
        holds,
        schedule_cost(problem, times, holds),
        _time.perf_counter() - started,
    )


def _trace_back(
    block: int,
    values: dict[tuple[int, int], np.ndarray],
    grids: list[tuple[int, np.ndarray]],
    separation: np.ndarray,
    times: np.ndarray,
) -> None:
    """Landing times of the best one-runway sequence of ``block``, written into ``times``."""
    members = [j for j in range(separation.shape[0]) if block >> j & 1]
    last, index = min(
        ((j, int(np.argmin(values[(block, j)]))) for j in members if (block, j) in values),
        key=lambda pair: float(values[(block, pair[0])][pair[1]]),
    )
    mask = block
    while True:
        low, own = grids[last]
        times[last] = low + index
        target = float(values[(mask, last)][index]) - float(own[index])
        mask ^= 1 << last
        if not mask:
            return
        latest = low + index
        found = None
        for leader in range(separation.shape[0]):
            vector = values.get((mask, leader))
            if vector is None:
                continue
            stop = latest - separation[leader, last] - grids[leader][0]
            if stop < 0:
                continue
            head = vector[: stop + 1]
            position = int(np.argmin(head))
            if head[position] <= target + 1e-6 * max(1.0, abs(target)):
                found = (leader, position)
                break
        assert found is not None, "the programme's values do not trace back"
        last, index = found
