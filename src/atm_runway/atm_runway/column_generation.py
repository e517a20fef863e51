"""Column generation for free-order landing problems on identical runways: a set-partitioning
bound and the best schedule made of its columns.

Setting: that of the subset programme (``subset_dp``) without its size limit: order FREE,
identical independent runways, a separation with the triangle inequality and integer data,
so that on one runway only the aircraft just before matters and integer times suffice.

Master. A column s is one runway's sequence with its landing times, a_is the number of times
aircraft i lands in it (1, or more in the relaxed columns below), c_s its cost. With R
runways

    min sum_s c_s x_s   s.t.  sum_s a_is x_s = 1 (each aircraft i),  sum_s x_s <= R,
    x_s in {0, 1},                                                               (1)

is the landing problem; its linear relaxation over any set of columns that contains every
elementary one bounds it from below. For duals pi of the aircraft rows the Lagrangian bound

    OPT >= sum_i pi_i + R min(0, d*),   d* = min_s (c_s - sum_i a_is pi_i),         (2)

holds at every iteration (an x feasible for (1) has sum_s x_s <= R), and equals the linear
optimum once no column has negative reduced cost d_s - mu (mu <= 0 the runway row's dual).

Pricing. d* is a shortest path over (aircraft, integer time) labels in time order,

    D(j, t) = c_j(t) - pi_j + min(0, min_{i != j} min_{s <= t - S_ij} D(i, s)),         (3)

evaluated in blocks of the least separation S_min (every label of a block depends only on
earlier blocks). (3) lets an aircraft land twice on a runway, which only weakens the bound;
2-cycles i -> j -> i are excluded (each label keeps its best value and the best with another
predecessor, and the running minima over s keep the best with another predecessor of their
own), as are self-loops and the arcs that a complete order (``dominance``) rules out. With
non-negative costs an aircraft's times are cut where it alone would cost more than the
greedy schedule, which keeps every schedule as good as that one.

Schedules. The integer programme (1) over the elementary columns found (and the greedy
schedule's) gives the best schedule they make (HiGHS, time-limited). It is optimal when its
cost reaches the bound (2), rounded up: the data are integers, so is the optimum.

Limits: ``outside_limits``. Cost per pricing about n^2 H (H the horizon in seconds, in
blocks of S_min seconds); memory about 7 n H numbers (``MAX_LABELS`` caps n H).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import highspy
import numpy as np

from .dominance import complete_orders
from .greedy import greedy_schedule
from .landing_problem import (
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    relative_gap,
    schedule_cost,
)
from .milp import MilpSettings
from .subset_dp import _own_costs, grid_limits

#: Largest number of (aircraft, second) labels the pricing may hold (n H; 7 arrays of them).
MAX_LABELS = 4_000_000
#: A column enters the master when its reduced cost is below -REDUCED_COST_TOLERANCE.
REDUCED_COST_TOLERANCE = 1e-6
#: Most suffixes ``enumerate_columns`` may visit before it gives up.
MAX_ENUMERATED = 200_000
#: Share of the time limit the column generation may take before the integer programme.
PRICING_SHARE = 0.6
#: Weight of the best bound's duals in the duals priced (Wentges smoothing).
SMOOTHING = 0.7
#: No predecessor (the label starts its runway's sequence); no label.
START, NONE = -1, -2


def outside_limits(problem: LandingProblem) -> str:
    """Why ``solve_by_columns`` cannot work on ``problem``, or "" when it can."""
    reason = grid_limits(problem, "column generation")
    if reason:
        return reason
    if problem.size:
        earliest = min(w.earliest for w in problem.windows)
        latest = max(w.latest for w in problem.windows)
        if problem.size * (latest - earliest + 1.0) > MAX_LABELS:
            return f"column generation holds at most {MAX_LABELS:,} (aircraft, second) labels"
    return ""


@dataclass(frozen=True)
class Column:
    """One runway's sequence: aircraft in landing order and their landing times [s since the
    pricing's origin], with its cost."""

    aircraft: tuple[int, ...]
    times: tuple[int, ...]
    cost: float

    @property
    def elementary(self) -> bool:
        return len(set(self.aircraft)) == len(self.aircraft)


class Pricing:
    """The labels of (3) on a dense (aircraft, second) grid.

    Args:
        costs: c_j(t), shape (n, H), inf where aircraft j cannot land at t [s since origin].
        separation: S_ij [s], shape (n, n), integers >= 1 off the diagonal; arcs i -> j that
            may not be used are given a separation of H or more.
    """

    def __init__(self, costs: np.ndarray, separation: np.ndarray) -> None:
        self.costs = costs
        n, horizon = costs.shape
        self.separation = separation.astype(np.int64)
        finite = np.isfinite(costs)
        self.first = np.where(finite.any(axis=1), finite.argmax(axis=1), horizon)
        self.last = np.where(finite.any(axis=1), horizon - 1 - finite[:, ::-1].argmax(axis=1), -1)
        off = ~np.eye(n, dtype=bool)
        self.step = int(max(1, separation[off].min())) if n > 1 else horizon
        self.allowed = off & (self.separation < horizon)  # arcs i -> j that may be used
        # after last_i + (its longest allowed separation) nothing new reaches from i
        self.reach_end = self.last + np.where(self.allowed, self.separation, 0).max(axis=1)

    def solve(self, duals: np.ndarray, deadline: float = np.inf) -> np.ndarray | None:
        """Fill the labels for the aircraft duals ``duals`` (shape (n,)); returns, per aircraft,
        the least reduced cost of a column ending with it (inf when none), or None when the
        ``deadline`` [perf_counter s] passed first."""
        n, horizon = self.costs.shape
        reduced = self.costs - duals[:, None]
        self.value1 = np.full((n, horizon), np.inf)  # best label
        self.value2 = np.full((n, horizon), np.inf)  # best with another predecessor
        self.pred1 = np.full((n, horizon), NONE, dtype=np.int64)
        self.pred2 = np.full((n, horizon), NONE, dtype=np.int64)
        # up to each aircraft's last time: the running minimum of value1 (run1), the predecessor
        # of that minimum (lead), the running minimum of the labels not led by lead (run2)
        self.run1 = np.full((n, horizon), np.inf)
        self.lead = np.full((n, horizon), NONE, dtype=np.int64)
        self.run2 = np.full((n, horizon), np.inf)
        start = int(self.first.min()) if n else horizon
        for low in range(start, horizon, self.step):
            high = min(horizon, low + self.step)
            active = np.nonzero((self.first < high) & (self.last >= low))[0]
            if active.size:
                self._block(low, high, active, reduced)
                self._running(low, high, active)
            if _time.perf_counter() > deadline:
                return None
        return self.value1.min(axis=1) if horizon else np.full(n, np.inf)

    def _gain(self, low: int, high: int, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The labels that the ``active`` aircraft can follow at t in [low, high) without a
        2-cycle or a self-loop: gain[r, m, t - low] (inf when none) and the aircraft it comes
        from, leader[r, m], shape (r, k, w) and (r, k). The rows are the aircraft whose labels
        still change the running minima, then the best two of those whose minima are final."""
        k, width = active.size, high - low
        started = self.first <= high - 1 - self.step
        # the running minima stop changing after an aircraft's last time
        done = started & (self.reach_end <= low)
        finished = np.nonzero(done)[0]
        recent = np.nonzero(started & ~done)[0]
        gains, leaders = [], []
        if recent.size:
            times = np.arange(low, high)
            back = times[None, None, :] - self.separation[recent][:, active][:, :, None]
            reach = back >= 0
            back = np.minimum(np.maximum(back, 0), self.last[recent][:, None, None])
            rows = recent[:, None, None]
            led = self.lead[rows, back] != active[None, :, None]
            values = np.where(led, self.run1[rows, back], self.run2[rows, back])
            values = np.where(reach, values, np.inf)
            values[recent[:, None] == active[None, :]] = np.inf  # no self-loop
            gains.append(values)
            leaders.append(np.broadcast_to(recent[:, None], (recent.size, k)))
        if finished.size:
            end = self.last[finished]
            led = self.lead[finished, end][:, None] != active[None, :]
            value = np.where(
                led, self.run1[finished, end][:, None], self.run2[finished, end][:, None]
            )
            value = np.where(self.allowed[finished][:, active], value, np.inf)  # (f, k)
            columns = np.arange(k)
            order = np.argsort(value, axis=0)[:2]  # the best two per active aircraft
            for place in order:
                gains.append(np.repeat(value[place, columns][None, :, None], width, axis=2))
                leaders.append(finished[place][None, :])
        if not gains:
            return np.full((1, k, width), np.inf), np.full((1, k), NONE, dtype=np.int64)
        return np.concatenate(gains), np.concatenate(leaders)

    def _block(self, low: int, high: int, active: np.ndarray, reduced: np.ndarray) -> None:
        """Labels of the ``active`` aircraft at times [low, high), (3)."""
        gain, leaders = self._gain(low, high, active)
        columns = np.arange(active.size)[:, None]
        best = gain.argmin(axis=0)  # (k, w)
        best_value = np.take_along_axis(gain, best[None], axis=0)[0]
        np.put_along_axis(gain, best[None], np.inf, axis=0)
        second = gain.argmin(axis=0)
        second_value = np.take_along_axis(gain, second[None], axis=0)[0]
        best_leader, second_leader = leaders[best, columns], leaders[second, columns]
        # the empty start (value 0, predecessor START) competes with both
        starts = best_value >= 0.0
        value1 = np.where(starts, 0.0, best_value)
        pred1 = np.where(starts, START, best_leader)
        value2 = np.where(starts, best_value, np.minimum(second_value, 0.0))
        pred2 = np.where(starts, best_leader, np.where(second_value < 0.0, second_leader, START))
        own = reduced[active, low:high]
        label1, label2 = own + value1, own + value2
        self.value1[active, low:high] = label1
        self.value2[active, low:high] = label2
        self.pred1[active, low:high] = np.where(np.isfinite(label1), pred1, NONE)
        self.pred2[active, low:high] = np.where(np.isfinite(label2), pred2, NONE)

    def _running(self, low: int, high: int, active: np.ndarray) -> None:
        """run1, lead and run2 of the ``active`` aircraft over [low, high) (the predecessor of
        the minimum changes only where the minimum does; every label before such a change is
        worth at least the minimum then, so a plain running minimum suffices after it)."""
        if low > 0:
            carry1 = self.run1[active, low - 1]
            carry_lead = self.lead[active, low - 1]
            carry2 = self.run2[active, low - 1]
        else:
            carry1 = np.full(active.size, np.inf)
            carry_lead = np.full(active.size, NONE, dtype=np.int64)
            carry2 = np.full(active.size, np.inf)
        values1 = np.column_stack([carry1, self.value1[active, low:high]])
        preds1 = np.column_stack([carry_lead, self.pred1[active, low:high]])
        values2 = np.column_stack([carry2, self.value2[active, low:high]])
        columns = np.arange(values1.shape[1])
        minimum = np.minimum.accumulate(values1, axis=1)
        new = np.ones_like(values1, dtype=bool)
        new[:, 1:] = values1[:, 1:] < minimum[:, :-1]
        where_new = np.maximum.accumulate(np.where(new, columns, 0), axis=1)
        leader = np.take_along_axis(preds1, where_new, axis=1)
        candidate = np.where(preds1 != leader, values1, values2)
        changed = np.ones_like(values1, dtype=bool)
        changed[:, 1:] = leader[:, 1:] != leader[:, :-1]
        before = np.full_like(values1, np.inf)
        before[:, 1:] = minimum[:, :-1]
        where_changed = np.maximum.accumulate(np.where(changed, columns, 0), axis=1)
        base = np.take_along_axis(before, where_changed, axis=1)
        second = np.minimum(base, np.minimum.accumulate(candidate, axis=1))
        self.run1[active, low:high] = minimum[:, 1:]
        self.lead[active, low:high] = leader[:, 1:]
        self.run2[active, low:high] = second[:, 1:]

    def column(self, last: int) -> Column:
        """The best column ending with aircraft ``last`` (after ``solve``)."""
        time = int(np.argmin(self.value1[last]))
        aircraft, times = [last], [time]
        predecessor = int(self.pred1[last, time])
        successor = last
        while predecessor >= 0:
            stop = time - int(self.separation[predecessor, successor])
            labels = np.where(
                self.pred1[predecessor, : stop + 1] != successor,
                self.value1[predecessor, : stop + 1],
                self.value2[predecessor, : stop + 1],
            )
            time = int(np.argmin(labels))
            first = self.pred1[predecessor, time] != successor
            aircraft.append(predecessor)
            times.append(time)
            successor = predecessor
            predecessor = int(
                self.pred1[successor, time] if first else self.pred2[successor, time]
            )
        aircraft.reverse()
        times.reverse()
        cost = float(sum(self.costs[j, t] for j, t in zip(aircraft, times)))
        return Column(tuple(aircraft), tuple(times), cost)


def _columns_of(
    schedule: LandingSchedule, costs: np.ndarray, separation: np.ndarray
) -> list[Column]:
    """The runway sequences of ``schedule`` as columns, each timed at least cost (empty when one
    does not fit the grid)."""
    columns = []
    for runway in np.unique(schedule.runway_indices):
        members = [int(i) for i in np.nonzero(schedule.runway_indices == runway)[0]]
        members.sort(key=lambda i: schedule.landing_times[i])
        column = _timed(members, costs, separation)
        if column is None:
            return []
        columns.append(column)
    return columns


def _partition(
    columns: list[Column], costs: np.ndarray, separation: np.ndarray
) -> list[Column] | None:
    """``columns`` with every aircraft kept in the first column that has it only, re-timed
    (None when a shortened sequence does not fit, which the triangle inequality rules out)."""
    seen: set[int] = set()
    result = []
    for column in columns:
        order = [i for i in column.aircraft if i not in seen]
        seen.update(order)
        if not order:
            continue
        if len(order) == len(column.aircraft):
            result.append(column)
            continue
        shortened = _timed(order, costs, separation)
        if shortened is None:
            return None
        result.append(shortened)
    return result


def _elementary(column: Column, costs: np.ndarray, separation: np.ndarray) -> Column | None:
    """The sequence of ``column`` with each aircraft at its first landing only, timed at least
    cost on the grid (None when no times fit)."""
    order: list[int] = []
    for aircraft in column.aircraft:
        if aircraft not in order:
            order.append(aircraft)
    return _timed(order, costs, separation)


def _timed(order: list[int], costs: np.ndarray, separation: np.ndarray) -> Column | None:
    """``order`` on one runway at its least-cost integer landing times (forward recursion over
    the grid, then back), None when the windows do not allow it."""
    horizon = costs.shape[1]
    values = [costs[order[0]].copy()]
    for previous, aircraft in zip(order, order[1:]):
        running = np.minimum.accumulate(values[-1])
        shift = int(separation[previous, aircraft])
        reach = np.full(horizon, np.inf)
        if shift < horizon:
            reach[shift:] = running[: horizon - shift]
        values.append(costs[aircraft] + reach)
    if not np.isfinite(values[-1]).any():
        return None
    times = [int(np.argmin(values[-1]))]
    for k in range(len(order) - 1, 0, -1):
        stop = times[-1] - int(separation[order[k - 1], order[k]])
        times.append(int(np.argmin(values[k - 1][: stop + 1])))
    times.reverse()
    cost = float(sum(costs[j, t] for j, t in zip(order, times)))
    return Column(tuple(order), tuple(times), cost)


def enumerate_columns(
    pricing: Pricing,
    duals: np.ndarray,
    threshold: float,
    max_states: int,
    deadline: float,
) -> list[Column] | None:
    """Every elementary column whose cost less the duals of its aircraft is at most
    ``threshold``, the cheapest sequence per set of aircraft (None when ``max_states``
    sequences or the ``deadline`` [perf_counter s] are reached first).

    Sequences grow from their last aircraft backwards. A suffix sigma starting with f keeps
    g(t), the least reduced cost of sigma with f at t; a predecessor i gives
    g'(t') = c_i(t') - pi_i + min_{t >= t' + S_if} g(t). Any column ending with sigma costs at
    least min_t (L_f(t) + g(t)), L_f(t) the best 2-cycle-free walk before f at t (the pricing's
    labels at these duals, a relaxation), so suffixes above the threshold are dropped, as are
    suffixes with the same aircraft and first aircraft as another and a g no lower anywhere.
    ``pricing`` must hold the labels of ``duals`` (``Pricing.solve``).
    """
    costs, separation = pricing.costs, pricing.separation
    n, horizon = costs.shape
    reduced = costs - duals[:, None]
    with np.errstate(invalid="ignore"):  # inf - inf where an aircraft cannot land
        before = pricing.value1 - reduced  # L_f(t): the best walk's gain before f at t (<= 0)
    before = np.where(np.isfinite(before), before, np.inf)
    first, last = pricing.first, pricing.last
    lands = last >= first
    # (aircraft in order, mask, g over first's times [first[f], last[f]])
    frontier: list[tuple[tuple[int, ...], int, np.ndarray]] = []
    for j in np.nonzero(lands)[0]:
        g = reduced[j, first[j] : last[j] + 1]
        if np.min(before[j, first[j] : last[j] + 1] + g) <= threshold:
            frontier.append(((int(j),), 1 << int(j), g))
    best: dict[int, Column] = {}
    states = 0
    while frontier:
        # per (set, first aircraft): the pointwise least g of the suffixes kept; a suffix no
        # lower anywhere has no completion cheaper than one of theirs with the same aircraft
        envelope: dict[tuple[int, int], np.ndarray] = {}
        following: list[tuple[tuple[int, ...], int, np.ndarray]] = []
        for order, mask, g in frontier:
            states += 1
            if states > max_states or _time.perf_counter() > deadline:
                return None
            if float(g.min()) <= threshold:
                column = _timed(list(order), costs, separation)
                if column is not None and (mask not in best or column.cost < best[mask].cost):
                    best[mask] = column
            head = order[0]
            free = lands.copy()
            free[list(order)] = False
            free &= first + separation[:, head] <= last[head]
            candidates = np.nonzero(free)[0]
            if not candidates.size:
                continue
            low = int(first[candidates].min())
            high = int(last[candidates].max()) + 1
            after = np.minimum.accumulate(g[::-1])[::-1]  # min_{t' >= t} g(t')
            index = (
                np.arange(low, high)[None, :] + separation[candidates, head][:, None] - first[head]
            )
            reach = np.where(
                index < g.size, after[np.clip(index, 0, g.size - 1)], np.inf
            )  # (candidates, times)
            extended = reduced[candidates, low:high] + reach
            bounds = np.min(before[candidates, low:high] + extended, axis=1)
            for m in np.nonzero(bounds <= threshold)[0]:
                i = int(candidates[m])
                own = extended[m, first[i] - low : last[i] + 1 - low]
                key = (mask | 1 << i, i)
                kept = envelope.get(key)
                if kept is not None:
                    if np.all(kept <= own):
                        continue
                    np.minimum(kept, own, out=kept)
                else:
                    envelope[key] = own.copy()
                following.append(((i, *order), mask | 1 << i, own))
        frontier = following
    return list(best.values())


class _Master:
    """The linear relaxation of (1) in HiGHS, columns added as they are priced."""

    #: Cost of the artificial column that covers one aircraft alone outside the runway row.
    ARTIFICIAL = 1e9

    def __init__(self, n: int, runway_count: int, covering: bool) -> None:
        self.n = n
        self.highs = highspy.Highs()
        self.highs.setOptionValue("output_flag", False)
        self.highs.setOptionValue("threads", 1)
        inf = highspy.kHighsInf
        for _ in range(n):
            self.highs.addRow(
                1.0, inf if covering else 1.0, 0, np.array([], dtype=np.int32), np.array([])
            )
        self.highs.addRow(-inf, float(runway_count), 0, np.array([], dtype=np.int32), np.array([]))
        for i in range(n):
            self.highs.addCol(
                self.ARTIFICIAL, 0.0, inf, 1, np.array([i], dtype=np.int32), np.array([1.0])
            )
        self.columns: list[Column] = []
        self.known: dict[tuple[tuple[int, ...], tuple[int, ...]], int] = {}

    def index(self, column: Column) -> int:
        return self.known[(column.aircraft, column.times)]

    def add(self, column: Column) -> bool:
        """Add ``column`` unless it is there already; whether it was added."""
        key = (column.aircraft, column.times)
        if key in self.known:
            return False
        self.known[key] = len(self.columns)
        members, counts = np.unique(
            np.asarray(column.aircraft, dtype=np.int32), return_counts=True
        )
        index = np.append(members, np.int32(self.n)).astype(np.int32)
        values = np.append(counts.astype(float), 1.0)
        self.highs.addCol(column.cost, 0.0, highspy.kHighsInf, index.size, index, values)
        self.columns.append(column)
        return True

    def reduced_cost(self, column: Column, duals: np.ndarray, runway_dual: float) -> float:
        return column.cost - float(duals[list(column.aircraft)].sum()) - runway_dual

    def solve(self) -> tuple[float, np.ndarray, float]:
        """The relaxation's value, the aircraft rows' duals and the runway row's dual."""
        self.highs.run()
        duals = np.asarray(self.highs.getSolution().row_dual, dtype=float)
        return float(self.highs.getInfo().objective_function_value), duals[: self.n], duals[-1]


def _integer_master(
    columns: list[Column],
    n: int,
    runway_count: int,
    covering: bool,
    time_limit: float,
) -> tuple[list[int], bool] | None:
    """The best choice of ``columns`` (indices) partitioning (or ``covering``) the aircraft on
    at most ``runway_count`` runways, and whether HiGHS proved it the best of them; None when
    HiGHS found none. (No MIP start: with one, HiGHS 1.16's presolve has returned a wrong
    optimum on these models.)"""
    highs = highspy.Highs()
    for option, value in (
        ("output_flag", False),
        ("threads", 1),
        ("mip_rel_gap", 0.0),
        ("time_limit", max(1e-3, time_limit)),
    ):
        highs.setOptionValue(option, value)
    inf = highspy.kHighsInf
    for _ in range(n):
        highs.addRow(1.0, inf if covering else 1.0, 0, np.array([], dtype=np.int32), np.array([]))
    highs.addRow(-inf, float(runway_count), 0, np.array([], dtype=np.int32), np.array([]))
    for column in columns:
        index = np.append(np.asarray(column.aircraft, dtype=np.int32), np.int32(n))
        highs.addCol(column.cost, 0.0, 1.0, index.size, index, np.ones(index.size))
    highs.changeColsIntegrality(
        len(columns),
        np.arange(len(columns), dtype=np.int32),
        np.full(len(columns), highspy.HighsVarType.kInteger),
    )
    highs.run()
    if highs.getInfo().primal_solution_status != 2:
        return None
    values = np.asarray(highs.getSolution().col_value)
    chosen = [int(k) for k in np.nonzero(values > 0.5)[0]]
    return chosen, highs.getModelStatus() == highspy.HighsModelStatus.kOptimal


def solve_by_columns(
    problem: LandingProblem,
    settings: MilpSettings = MilpSettings(),
    start: LandingSchedule | None = None,
    pool: list[tuple[int, ...]] | None = None,
) -> LandingSchedule:
    """Bound and schedule by column generation (module docstring).

    Args:
        start: a valid schedule whose runway sequences join the greedy schedule's as the
            first columns.
        pool: runway sequences (aircraft indices in landing order) to start the master with,
            each timed at least cost (those that do not fit are left out); on return it holds
            every elementary sequence of the master too, for a larger problem that contains
            this one.

    Returns:
        OPTIMAL when the best schedule of the columns reaches the bound; else FEASIBLE with
        that schedule (or the best one given when better) and the bound (2); FAILED when
        neither the greedy pass nor ``start`` gives a schedule to start from.

    Raises:
        ValueError: outside the method's limits (``outside_limits``).
    """
    reason = outside_limits(problem)
    if reason:
        raise ValueError(reason)
    started = _time.perf_counter()
    deadline = started + settings.time_limit
    n, runway_count = problem.size, len(problem.runways)
    if n == 0:
        return LandingSchedule.empty()
    greedy = greedy_schedule(problem)
    schedules = [s for s in (greedy, start) if s is not None and s.ok]
    if not schedules:
        return LandingSchedule.failure(
            SolveStatus.FAILED,
            f"no schedule to start the column generation from ({greedy.message})",
            n,
            _time.perf_counter() - started,
        )
    non_negative = bool(
        np.all(problem.earliness_cost >= 0)
        and np.all(problem.lateness_cost >= 0)
        and problem.hold_cost >= 0
    )
    best_known = min(schedules, key=lambda schedule: schedule.cost)
    upper_bound = best_known.cost + 1e-6 if non_negative else np.inf
    grids = _own_costs(problem, upper_bound)
    origin = min(low for low, _ in grids)
    horizon = max(low + cost.size for low, cost in grids) - origin
    costs = np.full((n, horizon), np.inf)
    for i, (low, cost) in enumerate(grids):
        costs[i, low - origin : low - origin + cost.size] = cost
    separation = np.rint(problem.separation).astype(np.int64)
    for leader, trailer in complete_orders(problem):
        separation[trailer, leader] = horizon  # trailer never lands just before leader
    pricing = Pricing(costs, separation)

    # With non-negative costs and the triangle inequality, dropping an aircraft from a column
    # leaves a valid column costing no more: covering every aircraft is as good as partitioning,
    # and its duals are non-negative (a steadier column generation).
    covering = non_negative
    master = _Master(n, runway_count, covering)
    incumbent: list[int] = []  # the best known schedule's columns
    for known in sorted(schedules, key=lambda schedule: schedule.cost):
        columns = _columns_of(known, costs, separation)
        for column in columns:
            master.add(column)
        if not incumbent and columns:
            incumbent = [master.index(column) for column in columns]
    if pool:
        for sequence in pool:
            seeded = _timed(list(sequence), costs, separation)
            if seeded is not None:
                master.add(seeded)
    bound = -np.inf
    converged = False
    pricing_until = started + PRICING_SHARE * settings.time_limit
    iterations = 0
    center: np.ndarray | None = None  # the duals of the best bound so far
    while _time.perf_counter() < pricing_until:
        iterations += 1
        value, duals, runway_dual = master.solve()
        if value - bound <= REDUCED_COST_TOLERANCE * max(1.0, abs(value)):
            converged = True  # the bound reached the relaxation: it is the linear optimum
            break
        smoothing = SMOOTHING if center is not None else 0.0
        while True:
            prices = duals if center is None else smoothing * center + (1 - smoothing) * duals
            priced = pricing.solve(prices, pricing_until)
            if priced is None:
                break  # out of time
            least = priced
            estimate = float(prices.sum()) + runway_count * min(0.0, float(least.min()))
            if estimate > bound:
                bound, center = estimate, prices
            added = 0
            for last in np.argsort(least):
                if not np.isfinite(least[last]):
                    break
                column = pricing.column(int(last))
                candidates = [column]
                if not column.elementary:
                    simple = _elementary(column, costs, separation)
                    if simple is not None:
                        candidates.append(simple)
                for candidate in candidates:
                    if (
                        master.reduced_cost(candidate, duals, runway_dual)
                        < -REDUCED_COST_TOLERANCE
                    ):
                        added += master.add(candidate)
            if added or smoothing == 0.0:
                break
            smoothing = 0.0  # nothing priced out at the smoothed duals: price at the master's
        if priced is None:
            break
        if not added:
            converged = True  # no column prices out at the master's duals
            bound = max(bound, value)
            break
    if non_negative:
        bound = min(bound, best_known.cost)  # nothing beats the best known schedule otherwise
    rounded = np.ceil(bound - 1e-6)  # integer data: the optimum is an integer

    elementary = [master.columns[k] for k, c in enumerate(master.columns) if c.elementary]
    incumbent_columns = [master.columns[k] for k in incumbent]
    best_columns = _best_schedule(
        elementary, incumbent_columns, n, runway_count, covering, costs, separation, deadline
    )[0]
    total = sum(c.cost for c in best_columns) if best_columns else best_known.cost
    proven = total <= rounded + 1e-6 or relative_gap(total, bound) <= settings.mip_rel_gap
    note = (
        f"column generation: {len(master.columns)} columns in {iterations} pricings"
        f"{'' if converged else ' (stopped by the time limit)'}, bound {bound:.1f}"
    )
    if not proven and center is not None and _time.perf_counter() < deadline:
        priced = pricing.solve(center, deadline)
        if priced is not None:
            proof = _prove_by_enumeration(
                pricing,
                center,
                float(center.sum()) + runway_count * min(0.0, float(priced.min())),
                min(0.0, float(priced.min())),
                best_columns or _columns_of(best_known, costs, separation),
                total,
                n,
                runway_count,
                covering,
                deadline,
            )
            if proof is not None:
                columns_found, best_columns, total, proven, floor = proof
                rounded = max(rounded, floor)
                note += f"; {columns_found} columns enumerated within the gap"
    times = best_known.landing_times.copy()
    runways = best_known.runway_indices.copy()
    if best_columns is not None and total < best_known.cost - 1e-9:
        for runway, column in enumerate(best_columns):
            for aircraft, time in zip(column.aircraft, column.times):
                times[aircraft] = origin + time
                runways[aircraft] = runway
    holds = np.array(
        [problem.windows[i].holds_at(float(times[i])) or 0 for i in range(n)], dtype=int
    )
    total = schedule_cost(problem, times, holds)
    elapsed = _time.perf_counter() - started
    if pool is not None:
        given = set(pool)
        pool.extend(c.aircraft for c in elementary if c.aircraft not in given)
    if proven:
        return LandingSchedule(SolveStatus.OPTIMAL, note, times, runways, holds, total, elapsed)
    return LandingSchedule(
        SolveStatus.FEASIBLE,
        f"{note}; not proven optimal",
        times,
        runways,
        holds,
        total,
        elapsed,
        bound=float(min(rounded, total)),
    )


def _prove_by_enumeration(
    pricing: Pricing,
    duals: np.ndarray,
    bound: float,
    slack: float,
    incumbent: list[Column],
    cost: float,
    n: int,
    runway_count: int,
    covering: bool,
    deadline: float,
) -> tuple[int, list[Column], float, bool, float] | None:
    """Look for a schedule cheaper than ``cost`` among those costing at most U, for
    U = ceil(bound) + 0, 3, 15, 63, ... up to cost - 1 (integer data).
    A schedule costing U or less has only columns of reduced cost at most
    U - bound + slack at ``duals`` (the others' reduced costs are at least ``slack``, the
    least one, min(0, d*)), so the integer master over those columns finds the best such
    schedule, or shows there is none and the optimum is above U.

    Returns:
        (the most columns enumerated, the best schedule's columns, its cost, whether it is
        proven optimal, a lower bound on the optimum), or None when the first enumeration
        outgrew its limits.
    """
    costs, separation = pricing.costs, pricing.separation
    best, best_cost = incumbent, cost
    # U at the bound first (cheap, and enough when the bound is tight), then at distances
    # 3, 15, 63, ... from it: each enumeration stays small even when ``cost`` is far off
    distance = 0.0
    enumerated = 0
    floor = float(np.ceil(bound - 1e-6))
    while True:
        target = min(best_cost - 1.0, floor + distance)
        if target < floor:
            return enumerated, best, best_cost, True, best_cost  # nothing is below the bound
        found = enumerate_columns(
            pricing, duals, target - bound + slack + 1e-6, MAX_ENUMERATED, deadline
        )
        if found is None:
            return None if not enumerated else (enumerated, best, best_cost, False, floor)
        enumerated = max(enumerated, len(found))
        better, exact = _best_schedule(
            found, best, n, runway_count, covering, costs, separation, deadline
        )
        if better and sum(c.cost for c in better) < best_cost - 1e-9:
            best, best_cost = better, float(sum(c.cost for c in better))
        if not exact:
            return enumerated, best, best_cost, False, floor
        if best_cost <= target + 1e-6 or target >= best_cost - 1.0 - 1e-6:
            return enumerated, best, best_cost, True, best_cost
        floor = target + 1.0  # nothing costs U or less
        distance = 4.0 * distance + 3.0


def _best_schedule(
    columns: list[Column],
    incumbent: list[Column],
    n: int,
    runway_count: int,
    covering: bool,
    costs: np.ndarray,
    separation: np.ndarray,
    deadline: float,
) -> tuple[list[Column] | None, bool]:
    """The best schedule made of ``columns`` and ``incumbent`` (a schedule's columns, the
    start), as one column per runway used, and whether it is proven the best of them; (None,
    False) when none was found or a shortened column does not fit."""
    pool = list(incumbent)
    known = {c.aircraft for c in pool}
    pool += [c for c in columns if c.aircraft not in known]
    chosen = _integer_master(pool, n, runway_count, covering, deadline - _time.perf_counter())
    if chosen is None or (
        incumbent and sum(pool[k].cost for k in chosen[0]) > sum(c.cost for c in incumbent)
    ):
        return (incumbent or None), False
    picked = _partition([pool[k] for k in chosen[0]], costs, separation)
    return picked, chosen[1] and picked is not None
