"""Exact fast algorithms for first-come-first-served landing (Problems 5.7 and 5.8).

Setting: a ``LandingProblem`` with ``order=LandingOrder.FIXED`` (on dependent runways the
aircraft land in the reference order) whose costs are non-decreasing in time - which
the thesis's cost is: the signed deviation t - T_i plus w per hold, because the fewest
holds needed to reach a time t, min{k : t in I_k}, can only grow with t. (If t1 < t2
and the first piece holding t2 came before the first holding t1, its lower end would be
<= t1, so it would hold t1 too; the pieces of an ``ArrivalTimeSet`` are ordered, as
I_k = k t_hp + [tau_l, tau_u] are.)

Lemma (earliest is optimal). Fix each aircraft's runway. Let g be the schedule that
takes aircraft in reference order and gives each the earliest time of its window that
is separated from every earlier aircraft on a dependent runway:
``g_i = min { t in I_i : t >= max_j (g_j + S_ji) }``. Every feasible schedule x has
x >= g componentwise. Induction over the order: x_i lies in I_i and above
max_j (x_j + S_ji) >= max_j (g_j + S_ji), so above the minimum of that set, g_i.
Hence, for costs non-decreasing in each t_i, sum_i c_i(x_i) >= sum_i c_i(g_i): the
greedy schedule is optimal, with or without the holding penalty w, and w changes the
optimal cost but never the optimal schedule. (With earliness penalised, e.g. |t - T|,
costs are not monotone and the lemma fails; use ``milp.solve_milp``.)

Runway choice (22L or 22R within a configuration). With the runways free among each
aircraft's allowed set, ``solve_fixed_order`` runs a label-setting dynamic programme
over the reference order: a label is a partial schedule summarised by, for each runway,
the last aircraft on it and its landing time, plus the cost so far. Extending a label
by aircraft i on runway r gives i its earliest time separated from the last aircraft of
every runway dependent on r (which, when the separation satisfies the triangle
inequality, separates it from all earlier ones). A label is dropped when another is no
costlier and, on every runway, lets every possible follower land no later (last time
plus separation behind the last aircraft, for each follower category; interchangeable
runways may be relabelled for the comparison): by the lemma's monotonicity every
completion of the dropped label is matched at no greater cost. The surviving labels
after the last aircraft contain an optimum.
When every aircraft has a single allowed runway there is one label and the programme is
the greedy schedule above.

Runways that no later aircraft can be affected by are forgotten (their state no
longer distinguishes labels), and groups of runways that share neither dependence nor
aircraft are solved separately.
"""

from __future__ import annotations

import itertools
import time as _time

import numpy as np

from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    schedule_cost,
)
from .separation import row_classes


def outside_limits(problem: LandingProblem, runway_choice: bool | None = None) -> str:
    """Why ``solve_fixed_order`` cannot solve ``problem`` exactly, or "" when it can.

    Args:
        runway_choice: whether some aircraft has several allowed runways (None: look).
    """
    if problem.order != LandingOrder.FIXED:
        return (
            f"the exact algorithm solves the fixed-order case only (order=FIXED, not "
            f"{problem.order.name}); milp.solve_milp solves the others"
        )
    if not problem.has_monotone_costs():
        return (
            "the exact algorithm needs costs non-decreasing in time (earliness cost <= 0 <= "
            "lateness)"
        )
    if runway_choice is None:
        runway_choice = bool(problem.size) and bool(
            np.any(problem.allowed_runways.sum(axis=1) > 1)
        )
    if runway_choice and not problem.separation_is_metric:
        return (
            "runway choice in the exact algorithm needs a separation satisfying the triangle "
            "inequality"
        )
    if runway_choice and problem.has_distinct_cross_separation:
        return (
            "runway choice in the exact algorithm needs cross_runway_separation None (or equal to "
            "separation); milp.solve_milp takes any"
        )
    return ""


def _check_applicable(problem: LandingProblem) -> None:
    reason = outside_limits(problem, runway_choice=False)
    if reason:
        raise ValueError(reason)


def _greedy_pass(
    problem: LandingProblem, choose_runway: bool, runway_indices: np.ndarray | None = None
) -> tuple[list[float], list[int], list[int], str | None]:
    """Earliest-feasible times in reference order (plain Python: this is the hot loop of a sweep).

    Each aircraft is separated from every earlier aircraft on a dependent runway. With
    the triangle inequality (and no distinct cross-runway matrix) only the last aircraft
    of each runway needs checking, which makes the pass O(n R^2) instead of O(n^2).

    Args:
        problem: fixed-order problem.
        choose_runway: pick, per aircraft, the allowed runway with the earliest time
            (ties: lower cost, then lower index); else use ``runway_indices``.
        runway_indices: runway per aircraft when not choosing.

    Returns:
        times, runways, holds per aircraft (lists), and the reason when infeasible.
    """
    n = problem.size
    separation = problem.separation.tolist()
    cross = problem.cross_separation.tolist()
    dependence = problem.runway_dependence.tolist()
    runway_count = len(problem.runways)
    dependents = [
        [q for q in range(runway_count) if dependence[r][q]] for r in range(runway_count)
    ]
    allowed = (
        [list(np.flatnonzero(row)) for row in problem.allowed_runways]
        if choose_runway
        else [[int(r)] for r in np.asarray(runway_indices, dtype=int)]
    )
    targets = problem.target_times.tolist()
    early = problem.earliness_cost.tolist()
    late = problem.lateness_cost.tolist()
    hold_cost = problem.hold_cost
    by_last = problem.separation_is_metric and not problem.has_distinct_cross_separation
    times = [float("nan")] * n
    runways = [-1] * n
    holds = [0] * n
    # last aircraft on each runway (triangle case)
    last_on: list[int] = [-1] * runway_count
    placed_on: list[list[int]] = [[] for _ in range(runway_count)]  # every aircraft on each runway
    for aircraft in problem.reference_order:
        window = problem.windows[aircraft]
        lower, upper, counts = window.lower.tolist(), window.upper.tolist(), window.holds.tolist()
        best: tuple[float, float, int, int] | None = None
        bound_needed = -np.inf
        for runway in allowed[aircraft]:
            bound = -np.inf
            for other in dependents[runway]:
                matrix = separation if other == runway else cross
                if by_last:
                    leader = last_on[other]
                    if leader >= 0:
                        bound = max(bound, times[leader] + matrix[leader][aircraft])
                else:
                    for leader in placed_on[other]:
                        bound = max(bound, times[leader] + matrix[leader][aircraft])
            landing = None
            for low, high, count in zip(lower, upper, counts):
                if high >= bound:
                    landing = (max(bound, low), count)
                    break
            if landing is None:
                bound_needed = bound
                continue
            gap = landing[0] - targets[aircraft]
            cost = (
                late[aircraft] * gap if gap >= 0 else -early[aircraft] * gap
            ) + hold_cost * landing[1]
            option = (landing[0], cost, int(runway), landing[1])
            if best is None or option[:2] < best[:2]:
                best = option
        if best is None:
            return (
                times,
                runways,
                holds,
                (
                    f"{problem.names[aircraft]} cannot land within its window after the aircraft "
                    "ahead of it "
                    f"(needs {bound_needed:.1f} s, latest {window.latest:.1f} s)"
                ),
            )
        times[aircraft], runways[aircraft], holds[aircraft] = best[0], best[2], best[3]
        last_on[best[2]] = aircraft
        placed_on[best[2]].append(aircraft)
    return times, runways, holds, None


def earliest_schedule(problem: LandingProblem, runway_indices: np.ndarray) -> LandingSchedule:
    """Greedy earliest-feasible schedule for fixed runways (optimal by the module's lemma).

    Args:
        problem: fixed-order problem with non-decreasing costs.
        runway_indices: runway of each aircraft, shape (n,), allowed by the problem.

    Returns:
        The optimal schedule, or INFEASIBLE naming the first aircraft that cannot be placed.
    """
    _check_applicable(problem)
    started = _time.perf_counter()
    runways = np.asarray(runway_indices, dtype=int)
    n = problem.size
    if (
        runways.shape != (n,)
        or np.any((runways < 0) | (runways >= len(problem.runways)))
        or np.any(~problem.allowed_runways[np.arange(n), runways])
    ):
        raise ValueError("runway_indices must give each aircraft one of its allowed runways")
    times, _, holds, reason = _greedy_pass(problem, choose_runway=False, runway_indices=runways)
    if reason is not None:
        return LandingSchedule.failure(
            SolveStatus.INFEASIBLE, reason, n, _time.perf_counter() - started
        )
    times_array, holds_array = np.array(times), np.array(holds, dtype=int)
    return LandingSchedule(
        SolveStatus.OPTIMAL,
        "",
        times_array,
        runways.copy(),
        holds_array,
        schedule_cost(problem, times_array, holds_array),
        _time.perf_counter() - started,
    )


def first_come_first_served_runways(problem: LandingProblem) -> np.ndarray:
    """The controller's rule for runway choice: each aircraft, in reference order, takes the
    allowed runway on which it can land earliest (ties: the cheaper, then the first listed).

    Not optimal in general (``solve_fixed_order`` chooses runways optimally); it fixes a
    runway per aircraft for which ``earliest_schedule`` is then exact.

    Returns:
        Runway index per aircraft, shape (n,). From an aircraft that fits on no runway on,
        each keeps its first allowed runway (``earliest_schedule`` then reports it).
    """
    _, runways, _, reason = _greedy_pass(problem, choose_runway=True)
    first_allowed = np.argmax(problem.allowed_runways, axis=1)
    chosen = np.array(runways, dtype=int)
    if reason is not None:
        chosen[chosen < 0] = first_allowed[chosen < 0]
    return chosen


def _runway_groups(problem: LandingProblem) -> list[np.ndarray]:
    """Runway index groups that interact through dependence or through a shared aircraft."""
    allowed = problem.allowed_runways.astype(int)
    linked = ((allowed.T @ allowed) > 0) | problem.runway_dependence
    reach = linked.copy()
    for _ in range(max(1, int(np.ceil(np.log2(max(2, linked.shape[0])))))):
        reach = (reach.astype(int) @ reach.astype(int)) > 0
    groups: list[np.ndarray] = []
    assigned = np.zeros(linked.shape[0], dtype=bool)
    for runway in range(linked.shape[0]):
        if not assigned[runway]:
            members = np.flatnonzero(reach[runway])
            assigned[members] = True
            groups.append(members)
    return groups


_STRICT_UPPER: dict[int, np.ndarray] = {}
#: Release time behind an unused runway (finite, so that differences stay defined) [s].
_UNUSED = -1e18


def _pareto_keep(
    times: np.ndarray,
    kinds: np.ndarray,
    costs: np.ndarray,
    slack: np.ndarray,
    permutations: np.ndarray,
    tolerance: float = 1e-9,
) -> np.ndarray:
    """Indices of labels that no other label dominates.

    Args:
        times: shape (m, R), last landing time on each runway of each label [s].
        kinds: shape (m, R), separation kind of the last aircraft on each runway (the
            unused kind for an empty runway).
        costs: shape (m,).
        slack: shape (K, K): runway state (t_a, kind i) releases every later aircraft no
            later than (t_b, kind j) iff t_a - t_b <= slack[i, j] [s].
        permutations: shape (P, R), runway permutations under which labels may be
            compared (interchangeable runways), the identity among them.

    Label a dominates b when cost_a <= cost_b and, under one of the permutations, every
    runway state of a releases no later than b's. Labels are visited cheapest first and a
    label is dropped when an earlier-visited one dominates it (of identical labels one stays).
    """
    count = costs.size
    if count <= 1:
        return np.arange(count)
    by_cost = np.argsort(costs, kind="stable")
    times, kinds = times[by_cost], kinds[by_cost]
    permuted_times = times[:, permutations]  # (m, P, R)
    permuted_kinds = kinds[:, permutations]
    # (m, P, m, R)
    ahead = permuted_times[:, :, None, :] - times[None, None, :, :]
    allowance = slack[permuted_kinds[:, :, None, :], kinds[None, None, :, :]]
    no_later = np.all(ahead <= allowance + tolerance, axis=3).any(axis=1)  # (m, m)
    upper = _STRICT_UPPER.get(count)
    if upper is None:
        upper = _STRICT_UPPER.setdefault(count, np.triu(np.ones((count, count), dtype=bool), k=1))
    dominated = np.any(no_later & upper, axis=0)
    return by_cost[~dominated]


def _interchangeable_permutations(
    problem: LandingProblem, group: np.ndarray, members: list[int], limit: int = 24
) -> np.ndarray:
    """Permutations of the group's runways that map every member's allowed set and the dependence
    onto themselves."""
    width = group.size
    allowed = problem.allowed_runways[np.ix_(np.asarray(members, dtype=int), group)]
    dependence = problem.runway_dependence[np.ix_(group, group)]
    identity = np.arange(width)
    if width > 4:
        return identity[None, :]
    found = []
    for order in itertools.permutations(range(width)):
        permutation = np.asarray(order)
        if np.array_equal(allowed[:, permutation], allowed) and np.array_equal(
            dependence[np.ix_(permutation, permutation)], dependence
        ):
            found.append(permutation)
        if len(found) >= limit:
            break
    found.sort(key=lambda p: not np.array_equal(p, identity))
    return np.array(found, dtype=int)


def _solve_group(
    problem: LandingProblem,
    group: np.ndarray,
    aircraft_order: list[int],
    column_class: np.ndarray,
    class_rows: np.ndarray,
    times_out: np.ndarray,
    runways_out: np.ndarray,
    holds_out: np.ndarray,
) -> str | None:
    """Label-setting over the aircraft of one runway group; fills the outputs, or returns why
    infeasible.

    A label's state is, per runway of the group, the last landing time and the
    separation kind of the aircraft that made it (aircraft of one kind impose the same
    separation on every follower). With the triangle inequality that is all the future
    depends on, so comparing the earliest release times it implies for every follower
    kind is an exact dominance test.
    """
    width = group.size
    local_dependence = problem.runway_dependence[np.ix_(group, group)]
    if not aircraft_order:
        return None
    members = np.asarray(aircraft_order, dtype=int)
    allowed_local = problem.allowed_runways[np.ix_(members, group)]
    permutations = _interchangeable_permutations(problem, group, aircraft_order)
    # Separation kinds: rows of class_rows (separation behind an aircraft for each follower class).
    kind_of = row_classes(np.ascontiguousarray(class_rows))
    kind_count = int(kind_of.max()) + 1
    _, first_of_kind = np.unique(kind_of, return_index=True)
    # Kind ``kind_count`` is an unused runway: it releases everyone at any time.
    kind_rows = np.vstack([class_rows[first_of_kind], np.full((1, class_rows.shape[1]), _UNUSED)])
    slack = np.full((kind_count + 1, kind_count + 1), -np.inf)
    slack[:kind_count, :kind_count] = np.min(
        kind_rows[None, :kind_count, :] - kind_rows[:kind_count, None, :], axis=2
    )
    slack[kind_count, :] = np.inf
    # future_use[step, r]: some aircraft from ``step`` on may use a runway dependent on r.
    future_use = np.zeros((len(aircraft_order) + 1, width), dtype=bool)
    for step in range(len(aircraft_order) - 1, -1, -1):
        future_use[step] = future_use[step + 1] | np.any(
            local_dependence[allowed_local[step]], axis=0
        )
    forget = [
        np.flatnonzero(~future_use[step + 1] & future_use[step])
        for step in range(len(aircraft_order))
    ]
    label_times = np.zeros((1, width))
    label_kinds = np.full((1, width), kind_count, dtype=int)
    label_costs = np.zeros(1)
    history: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    # dependence_mask[r, q]: runway q's landings constrain runway r's.
    dependence_mask = np.where(local_dependence, 0.0, _UNUSED)
    independent = bool(np.array_equal(local_dependence, np.eye(width, dtype=bool)))
    option_sets: dict[bytes, np.ndarray] = {}
    indices = np.arange(1024)
    for step, aircraft in enumerate(aircraft_order):
        window = problem.windows[aircraft]
        row = allowed_local[step]
        options = option_sets.get(row.tobytes())
        if options is None:
            options = option_sets.setdefault(row.tobytes(), np.flatnonzero(row))
        count, width_options = label_costs.size, options.size
        if count * width_options > indices.size:
            indices = np.arange(2 * count * width_options)
        # Earliest time behind each runway's last aircraft, then behind every runway an option
        # depends on.
        own_release = label_times + kind_rows[label_kinds, column_class[aircraft]]
        if independent:
            bound = own_release[:, options].reshape(-1)
        else:
            bound = np.max(
                own_release[:, None, :] + dependence_mask[options][None, :, :], axis=2
            ).reshape(-1)
        flat_index = indices[: count * width_options]
        parents = flat_index // width_options
        choices = options[flat_index % width_options]
        # First piece of the window that ends at or after the bound (pieces are ordered).
        piece = np.searchsorted(window.upper, bound, side="left")
        feasible = piece < len(window)
        if not feasible.all():
            if not feasible.any():
                return (
                    f"{problem.names[aircraft]} cannot land within its window after the aircraft "
                    "ahead of it "
                    f"(latest {window.latest:.1f} s)"
                )
            bound, parents, choices, piece = (
                bound[feasible],
                parents[feasible],
                choices[feasible],
                piece[feasible],
            )
        landing = np.maximum(bound, window.lower[piece])
        holds = window.holds[piece]
        gap = landing - problem.target_times[aircraft]
        late, early = problem.lateness_cost[aircraft], problem.earliness_cost[aircraft]
        step_cost = late * gap if late == -early else np.where(gap >= 0, late, -early) * gap
        all_costs = label_costs[parents] + step_cost + problem.hold_cost * holds
        all_times = label_times[parents]
        all_kinds = label_kinds[parents]
        rows = indices[: parents.size]
        all_times[rows, choices] = landing
        all_kinds[rows, choices] = kind_of[aircraft]
        if forget[step].size:
            all_times[:, forget[step]] = 0.0
            all_kinds[:, forget[step]] = kind_count
        survivors = _pareto_keep(all_times, all_kinds, all_costs, slack, permutations)
        label_times, label_kinds, label_costs = (
            all_times[survivors],
            all_kinds[survivors],
            all_costs[survivors],
        )
        history.append(
            (parents[survivors], choices[survivors], landing[survivors], holds[survivors])
        )
    label = int(np.argmin(label_costs))
    for step in range(len(aircraft_order) - 1, -1, -1):
        parents, choices, landed, held = history[step]
        aircraft = aircraft_order[step]
        times_out[aircraft] = landed[label]
        runways_out[aircraft] = group[choices[label]]
        holds_out[aircraft] = held[label]
        label = int(parents[label])
    return None


def solve_fixed_order(problem: LandingProblem) -> LandingSchedule:
    """Optimal fixed-order schedule with free runway choice among the allowed runways.

    Exact for ``order=FIXED`` and non-decreasing costs (see the module
    docstring); with one allowed runway per aircraft it is ``earliest_schedule``.
    With a choice of runways the separation must satisfy the triangle inequality.

    Returns:
        The optimal schedule, or INFEASIBLE naming an aircraft that cannot be placed.
    """
    _check_applicable(problem)
    started = _time.perf_counter()
    n = problem.size
    if n and np.all(problem.allowed_runways.sum(axis=1) == 1):
        return earliest_schedule(problem, np.argmax(problem.allowed_runways, axis=1))
    # Trailing separation classes: aircraft whose separation columns coincide.
    column_class = row_classes(np.ascontiguousarray(problem.separation.T))
    _, first_of_class = np.unique(column_class, return_index=True)
    # [i, c]: separation behind i for trailing class c
    class_rows = problem.separation[:, first_of_class]
    limits = outside_limits(problem, runway_choice=True)
    if limits:
        raise ValueError(limits)
    times = np.full(n, np.nan)
    runways = np.full(n, -1, dtype=int)
    holds = np.zeros(n, dtype=int)
    order = np.asarray(problem.reference_order, dtype=int)
    for group in _runway_groups(problem):
        members = [
            int(a) for a in order[problem.allowed_runways[np.ix_(order, group)].any(axis=1)]
        ]
        reason = _solve_group(
            problem, group, members, column_class, class_rows, times, runways, holds
        )
        if reason is not None:
            return LandingSchedule.failure(
                SolveStatus.INFEASIBLE, reason, n, _time.perf_counter() - started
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
