"""Exact decomposition of a free-order landing problem into clusters that do not interact.

Lower bound. Let W_1, ..., W_m partition the aircraft. Dropping aircraft from a feasible
schedule leaves a feasible schedule of the others (their windows, runways and the
separations among them are untouched, and a FREE order has nothing to keep), so the
part of an optimal schedule on W_k costs at least OPT(W_k), the optimum of W_k alone:

    OPT >= sum_k OPT(W_k)                                                  (any costs).

Certificate. If the optimal schedules of the W_k, put together, are separated from each
other too, their union is feasible for everyone and costs sum_k OPT(W_k): it is optimal.

``solve_by_clusters`` starts from single aircraft, solves every cluster on its own (by
``subset_dp.solve_subsets`` up to ``SUBSET_FIRST`` aircraft on integer data; else by
``column_generation.solve_by_columns`` on identical runways, and when that proves nothing by
``milp.solve_milp`` with its bound and the optima of the clusters inside it as cost cuts),
puts the schedules together (for interchangeable runways, each cluster's runway labels
permuted to clash least with the clusters before it) and merges the clusters joined by a
remaining separation conflict, until no conflict is left. The clusters only grow, so at
worst the last one is the whole problem. When ``CLUSTER_SHARE`` of the time limit has gone
into clusters first, the whole problem gets the time left the same way, with every cluster
optimum as a cost cut, and the bound reported is the larger of its own and the last
partition's sum of cluster optima.

With light traffic most aircraft land near their targets in clusters of a few; in a
saturated bank the clusters merge into one and the method is that of the whole problem plus
the cost of the smaller solves before it. FREE order only: under SHIFTED, dropping aircraft
changes the places that the shift limits, and FIXED orders have their exact programme.
"""

from __future__ import annotations

import dataclasses
import itertools
import time as _time

import numpy as np

from .column_generation import outside_limits as column_limits
from .column_generation import solve_by_columns
from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    relative_gap,
    schedule_cost,
)
from .milp import CostCut, MilpSettings, interchangeable_runways, solve_milp
from .subset_dp import outside_limits as subset_limits
from .subset_dp import solve_subsets


def subproblem(problem: LandingProblem, members: list[int]) -> LandingProblem:
    """The landing problem of ``members`` alone (aircraft indices, in the order given)."""
    index = np.asarray(members, dtype=int)
    block = np.ix_(index, index)
    return LandingProblem(
        tuple(problem.windows[i] for i in members),
        problem.target_times[index],
        problem.separation[block],
        earliness_cost=problem.earliness_cost[index],
        lateness_cost=problem.lateness_cost[index],
        hold_cost=problem.hold_cost,
        runways=problem.runways,
        allowed_runways=problem.allowed_runways[index],
        runway_dependence=problem.runway_dependence,
        cross_runway_separation=(
            problem.cross_runway_separation[block]
            if problem.cross_runway_separation is not None
            else None
        ),
        names=tuple(problem.names[i] for i in members),
    )


def conflicts(
    problem: LandingProblem,
    times: np.ndarray,
    runways: np.ndarray,
    leaders: np.ndarray | None = None,
    trailers: np.ndarray | None = None,
    tolerance: float = 1e-4,
) -> np.ndarray:
    """Pairs (a, b) of ``leaders`` x ``trailers`` (default: everyone) on dependent runways that
    land closer than their separation, shape (k, 2) of aircraft indices.

    Of each pair the earlier aircraft leads (ties by index); the separation is the same-runway
    matrix on one runway, the cross-runway matrix on two dependent ones.
    """
    a = np.arange(times.size) if leaders is None else np.asarray(leaders, dtype=int)
    b = np.arange(times.size) if trailers is None else np.asarray(trailers, dtype=int)
    ta, tb, ra, rb = times[a][:, None], times[b][None, :], runways[a][:, None], runways[b][None, :]
    block = np.ix_(a, b)
    dependent = problem.runway_dependence[ra, rb]
    needed = np.where(ra == rb, problem.separation[block], problem.cross_separation[block])
    needed_back = np.where(
        ra == rb, problem.separation[np.ix_(b, a)].T, problem.cross_separation[np.ix_(b, a)].T
    )
    a_first = (ta < tb) | ((ta == tb) & (a[:, None] < b[None, :]))
    short = np.where(a_first, tb < ta + needed - tolerance, ta < tb + needed_back - tolerance)
    found = np.argwhere(dependent & short & (a[:, None] != b[None, :]))
    return np.column_stack([a[found[:, 0]], b[found[:, 1]]]) if found.size else found


class _Clusters:
    """Union-find over aircraft indices."""

    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, i: int, j: int) -> None:
        self.parent[self.find(i)] = self.find(j)

    def groups(self) -> dict[int, list[int]]:
        found: dict[int, list[int]] = {}
        for i in range(len(self.parent)):
            found.setdefault(self.find(i), []).append(i)
        return found


def _assemble(
    problem: LandingProblem, parts: list[tuple[list[int], LandingSchedule]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The clusters' schedules as one, each cluster's interchangeable runways relabelled (in the
    order of the clusters' first landings) to clash least with the clusters placed before it."""
    n = problem.size
    times = np.full(n, np.nan)
    runways = np.full(n, -1, dtype=int)
    holds = np.zeros(n, dtype=int)
    groups = interchangeable_runways(problem)
    relabellings: list[dict[int, int]] = [{}]
    for permutations in itertools.product(*(itertools.permutations(group) for group in groups)):
        mapping: dict[int, int] = {}
        for group, permuted in zip(groups, permutations):
            mapping.update(zip(group, permuted))
        relabellings.append(mapping)
    placed: list[int] = []
    for members, schedule in sorted(parts, key=lambda part: float(np.min(part[1].landing_times))):
        index = np.asarray(members, dtype=int)
        times[index] = schedule.landing_times
        holds[index] = schedule.holds
        best: tuple[int, np.ndarray] | None = None
        for mapping in relabellings if placed else relabellings[:1]:
            labels = np.array([mapping.get(int(r), int(r)) for r in schedule.runway_indices])
            runways[index] = labels
            clashes = (
                len(conflicts(problem, times, runways, np.asarray(placed), index)) if placed else 0
            )
            if best is None or clashes < best[0]:
                best = (clashes, labels)
            if clashes == 0:
                break
        assert best is not None
        runways[index] = best[1]
        placed.extend(members)
    return times, runways, holds


def repaired(
    problem: LandingProblem, times: np.ndarray, runways: np.ndarray
) -> LandingSchedule | None:
    """A valid schedule from clashing cluster schedules: aircraft in the order of ``times`` on
    their ``runways``, each at the earliest time of its window at or after its own time and
    separated from every aircraft before it on a dependent runway; None when a window ends
    first."""
    n = problem.size
    new_times = np.full(n, np.nan)
    holds = np.zeros(n, dtype=int)
    placed: list[int] = []
    for aircraft in np.argsort(times, kind="stable"):
        bound = float(times[aircraft])
        for other in placed:
            gap = problem.separation_between(
                other, int(aircraft), int(runways[other]), int(runways[aircraft])
            )
            if gap is not None:
                bound = max(bound, float(new_times[other]) + gap)
        landing = problem.windows[aircraft].earliest_from(bound)
        if landing is None:
            return None
        new_times[aircraft], holds[aircraft] = landing
        placed.append(int(aircraft))
    return LandingSchedule(
        SolveStatus.FEASIBLE,
        "cluster schedules repaired",
        new_times,
        runways.copy(),
        holds,
        schedule_cost(problem, new_times, holds),
    )


def _solve_cluster(
    problem: LandingProblem,
    settings: MilpSettings,
    cuts: tuple[CostCut, ...],
    start: LandingSchedule | None = None,
    pool: list[tuple[int, ...]] | None = None,
) -> LandingSchedule:
    """One cluster: by the subset programme where it applies (small, integer data), else by
    column generation where it applies (its master started from ``pool``, runway sequences of
    the cluster's aircraft, which it extends), and when that proves nothing by the MILP with
    the cost cuts of the clusters inside it and the column generation's bound, starting from
    the best schedule at hand."""
    by_columns = not column_limits(problem)
    if not subset_limits(problem) and (problem.size <= SUBSET_FIRST or not by_columns):
        return solve_subsets(problem)
    started = _time.perf_counter()
    columns = None
    if by_columns:
        columns = solve_by_columns(
            problem,
            dataclasses.replace(settings, time_limit=COLUMN_SHARE * settings.time_limit),
            start,
            pool,
        )
        if columns.optimal or not columns.ok:
            return columns
        cuts = cuts + ((tuple(range(problem.size)), columns.bound),)
        if start is None or columns.cost < start.cost:
            start = columns
    remaining = max(1e-3, settings.time_limit - (_time.perf_counter() - started))
    whole = solve_milp(
        problem,
        dataclasses.replace(settings, time_limit=remaining),
        cost_cuts=cuts,
        better_start=start,
    )
    if columns is None or whole.optimal:
        return whole
    best = whole if whole.ok and whole.cost <= columns.cost else columns
    bound = max(columns.bound, whole.bound if whole.ok else -np.inf)
    return LandingSchedule(
        SolveStatus.FEASIBLE,
        f"{columns.message}; then {whole.message or whole.status.name}",
        best.landing_times,
        best.runway_indices,
        best.holds,
        best.cost,
        _time.perf_counter() - started,
        bound=min(bound, best.cost),
    )


def _cuts_within(
    solved: dict[tuple[int, ...], LandingSchedule], members: tuple[int, ...]
) -> tuple[CostCut, ...]:
    """sum_{i in W} c_i >= OPT(W) for every cluster W of two or more aircraft solved to
    optimality inside ``members``, in the positions of ``members``."""
    place = {aircraft: k for k, aircraft in enumerate(members)}
    return tuple(
        (tuple(place[i] for i in cluster), part.cost)
        for cluster, part in solved.items()
        if len(cluster) > 1 and part.optimal and all(i in place for i in cluster)
    )


#: Clusters up to this size go to the subset programme even where column generation applies
#: (beyond it the subset programme's 2^n n^2 grows past column generation's time).
SUBSET_FIRST = 9
#: Share of a cluster's time limit for column generation before the MILP gets the rest.
COLUMN_SHARE = 0.9
#: At most this share of the time limit goes to the clusters before the whole problem gets the
#: rest.
CLUSTER_SHARE = 0.85


def solve_by_clusters(
    problem: LandingProblem, settings: MilpSettings = MilpSettings()
) -> LandingSchedule:
    """Optimal schedule of a FREE-order problem by cluster decomposition (module docstring).

    Returns:
        OPTIMAL (every cluster proven optimal and no conflict between them, or the whole
        problem proven), FEASIBLE (a limit stopped the proof: the best schedule and the
        larger of HiGHS's bound and the partition's), INFEASIBLE (some cluster alone is) or
        FAILED, as ``milp.solve_milp``.

    Raises:
        ValueError: the order is not FREE.
    """
    if problem.order != LandingOrder.FREE:
        raise ValueError(f"cluster decomposition needs order=FREE (not {problem.order.name})")
    started = _time.perf_counter()
    deadline = started + settings.time_limit
    clusters_until = started + CLUSTER_SHARE * settings.time_limit
    n = problem.size
    clusters = _Clusters(n)
    solved: dict[tuple[int, ...], LandingSchedule] = {}
    partition_bound = -np.inf  # sum of the cluster optima of the last partition solved whole
    start: LandingSchedule | None = None  # that partition's schedules, repaired
    rounds = 0
    assembled: tuple[np.ndarray, np.ndarray] | None = None  # the last round's times, runways
    sequences: set[tuple[int, ...]] = set()  # runway sequences of column generation's masters
    while True:
        groups = [tuple(members) for members in clusters.groups().values()]
        if len(groups) == 1:
            break  # the whole problem: the MILP below
        rounds += 1
        parts = []
        for members in groups:
            if members not in solved:
                remaining = clusters_until - _time.perf_counter()
                if remaining <= 0:
                    break
                cluster = subproblem(problem, list(members))
                # the last round's schedules of these aircraft, repaired: where to start from
                known = (
                    repaired(cluster, assembled[0][list(members)], assembled[1][list(members)])
                    if assembled is not None
                    else None
                )
                place = {aircraft: k for k, aircraft in enumerate(members)}
                local = [
                    tuple(place[i] for i in sequence)
                    for sequence in sequences
                    if all(i in place for i in sequence)
                ]
                solved[members] = _solve_cluster(
                    cluster,
                    dataclasses.replace(settings, time_limit=remaining),
                    _cuts_within(solved, members),
                    known,
                    local,
                )
                # the runway sequences column generation found, for the clusters to come
                sequences.update(tuple(members[k] for k in sequence) for sequence in local)
            part = solved[members]
            if part.status == SolveStatus.INFEASIBLE:
                return LandingSchedule.failure(
                    SolveStatus.INFEASIBLE,
                    f"{', '.join(problem.names[i] for i in members)} alone cannot be "
                    f"scheduled ({part.message})",
                    n,
                    _time.perf_counter() - started,
                )
            if not part.optimal:
                break  # a limit: finish with the whole problem
            parts.append((list(members), part))
        if len(parts) < len(groups):
            break
        times, runways, holds = _assemble(problem, parts)
        assembled = (times, runways)
        partition_bound = sum(part.cost for _, part in parts)
        clashes = conflicts(problem, times, runways)
        if not len(clashes):
            return LandingSchedule(
                SolveStatus.OPTIMAL,
                f"{len(groups)} independent clusters (largest {max(map(len, groups))} "
                f"aircraft) after {rounds} rounds",
                times,
                runways,
                holds,
                schedule_cost(problem, times, holds),
                _time.perf_counter() - started,
            )
        start = repaired(problem, times, runways) or start
        for leader, trailer in clashes:
            clusters.join(int(leader), int(trailer))
    # the clusters' time is up, or one cluster is left: the MILP on everyone, with every
    # cluster optimum as a cost cut, the last partition's schedules repaired as a start and that
    # partition's bound
    cuts = _cuts_within(solved, tuple(range(n)))
    whole = _solve_cluster(
        problem,
        dataclasses.replace(settings, time_limit=max(1e-3, deadline - _time.perf_counter())),
        cuts,
        start,
        list(sequences),
    )
    elapsed = _time.perf_counter() - started
    bound = whole.bound
    status = whole.status
    if status == SolveStatus.FEASIBLE:
        bound = min(whole.cost, max(whole.bound, partition_bound))
        if relative_gap(whole.cost, bound) <= settings.mip_rel_gap:
            status = SolveStatus.OPTIMAL
    note = f"{len(solved)} cluster solves in {rounds} rounds, then all {n} aircraft"
    return LandingSchedule(
        status,
        f"{note}; {whole.message}" if whole.message else note,
        whole.landing_times,
        whole.runway_indices,
        whole.holds,
        whole.cost,
        elapsed,
        bound=bound if status != SolveStatus.OPTIMAL else None,
    )
