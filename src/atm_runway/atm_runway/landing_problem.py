"""The static aircraft landing problem that Problems 5.7 and 5.8 are instances of.

n aircraft each cross a node (a merge fix, or a runway threshold) once. Aircraft i may do
so at any time of its ``ArrivalTimeSet`` (a union of intervals, each piece needing a
number of holds), on one of its allowed runways. Its cost is

    c_i(t) = earliness_cost_i * max(0, T_i - t) + lateness_cost_i * max(0, t - T_i)
             + hold_cost * holds_i(t),

with target time T_i (the nominal crossing time). Defaults: earliness_cost = 0 and
lateness_cost = 1 (delay beyond the target is paid, landing early is neither rewarded
nor penalised). The thesis's cost, the signed deviation ``t - T_i`` of Problems 5.7 and
5.8 plus w per hold, must be asked for: earliness_cost = -1, lateness_cost = +1,
hold_cost = w (``schedule`` and ``receding_horizon`` do); the absolute deviation of the
classical static problem is earliness_cost = lateness_cost = +1.
Costs must be convex in t away from holds (earliness_cost + lateness_cost >= 0).

Separation: when i lands first and j after it on the same runway,
``t_j >= t_i + separation[i, j]``; on two different runways marked dependent,
``t_j >= t_i + cross_runway_separation[i, j]`` (by default the same matrix). The order is
named by ``order`` (a ``LandingOrder``):

* ``FREE`` (the default): any order;
* ``FIXED``: on dependent runways aircraft land in ``reference_order`` (first come, first
  served by target time unless given) - the case of Problems 5.7 and 5.8, solved exactly
  by ``exact.solve_fixed_order`` for non-decreasing costs;
* ``SHIFTED``: constrained position shifting, ``position_shift = k``: among the aircraft it
  must be separated from (same or dependent runway), every aircraft lands at most k places
  from its place in ``reference_order`` - on one runway the classical CPS of Balakrishnan
  and Chandran (``position_shifting.solve_position_shifting`` solves it exactly by dynamic
  programming, ``milp.solve_milp`` solves every order).

Units: times [s], costs in seconds of delay (a hold penalty of w = 10 thesis minutes is
``hold_cost = 600``).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import numpy as np

from .arrival_times import ArrivalTimeSet
from .separation import pairwise_triangle_inequality


class SolveStatus(enum.IntEnum):
    """Outcome of a solve.

    OPTIMAL: a schedule proven optimal. FEASIBLE: a valid schedule, the best found before
    a limit (time, iterations) stopped the solver, not proven optimal (its ``bound`` and
    ``gap`` say how far from optimal it may be). INFEASIBLE: no schedule exists. FAILED:
    the solver stopped without any schedule.
    """

    OPTIMAL = 0
    INFEASIBLE = 1
    FAILED = 2
    FEASIBLE = 3


class LandingOrder(enum.Enum):
    """Which landing orders a LandingProblem allows among aircraft on dependent runways."""

    FREE = "free"
    FIXED = "fixed"
    SHIFTED = "shifted"


def _per_aircraft(value: object, default: float, n: int, name: str) -> np.ndarray:
    """A cost given as None (the default), a scalar or an (n,) array, as an (n,) array."""
    array = np.full(n, default) if value is None else np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite scalar or shape ({n},)")
    return array


@dataclass(frozen=True, init=False)
class LandingProblem:
    """A static aircraft landing problem (see the module docstring).

    Attributes:
        windows: one ArrivalTimeSet per aircraft, n of them [s].
        target_times: T_i, shape (n,) [s].
        separation: shape (n, n) [s]; (i, j) = time j must land after i when i leads on
            the same runway.
        earliness_cost: cost per second early, scalar or shape (n,); default 0 (no reward
            for landing early; the thesis's signed deviation is -1).
        lateness_cost: cost per second late, scalar or shape (n,); default +1.
        hold_cost: cost per holding pattern [s-equivalent] (thesis: w = 10 min = 600 s).
        runways: runway names, R of them.
        allowed_runways: shape (n, R) bool; at least one True per row.
        runway_dependence: shape (R, R) bool, symmetric, True on the diagonal.
        cross_runway_separation: shape (n, n) [s]; (i, j) = time j must land after i when
            i leads on another runway dependent on j's; None = ``separation``.
        order: FREE (default), FIXED (reference order) or SHIFTED (``position_shift``).
        reference_order: aircraft indices in first-come-first-served order; empty = by
            target time (ties by index).
        position_shift: with ``order=SHIFTED``, the most places k >= 0 an aircraft may move
            from its reference place among dependent aircraft; None with the other orders.
        names: optional aircraft names for messages.
    """

    windows: tuple[ArrivalTimeSet, ...]
    target_times: np.ndarray
    separation: np.ndarray
    earliness_cost: np.ndarray
    lateness_cost: np.ndarray
    hold_cost: float
    runways: tuple[str, ...]
    allowed_runways: np.ndarray
    runway_dependence: np.ndarray
    cross_runway_separation: np.ndarray | None
    order: LandingOrder
    reference_order: tuple[int, ...]
    position_shift: int | None
    names: tuple[str, ...]

    def __init__(
        self,
        windows: tuple[ArrivalTimeSet, ...],
        target_times: np.ndarray,
        separation: np.ndarray,
        earliness_cost: np.ndarray | float | None = None,
        lateness_cost: np.ndarray | float | None = None,
        hold_cost: float = 0.0,
        runways: tuple[str, ...] = ("runway",),
        allowed_runways: np.ndarray | None = None,
        runway_dependence: np.ndarray | None = None,
        cross_runway_separation: np.ndarray | None = None,
        order: LandingOrder = LandingOrder.FREE,
        reference_order: tuple[int, ...] = (),
        position_shift: int | None = None,
        names: tuple[str, ...] = (),
    ) -> None:
        """Checks the problem and stores its arrays as read-only float/bool arrays (costs as (n,)
        arrays, missing runway masks filled in, the reference order and names filled in)."""
        n = len(windows)
        target = np.asarray(target_times, dtype=float).reshape(-1)
        separation = np.asarray(separation, dtype=float)
        if target.shape != (n,) or separation.shape != (n, n):
            raise ValueError(f"{n} aircraft need target_times (n,) and separation (n, n)")
        if (
            not np.all(np.isfinite(target))
            or not np.all(np.isfinite(separation))
            or np.any(separation < 0)
        ):
            raise ValueError(
                "target times and separations must be finite, separations non-negative"
            )
        cross = None
        if cross_runway_separation is not None:
            cross = np.asarray(cross_runway_separation, dtype=float)
            if cross.shape != (n, n) or not np.all(np.isfinite(cross)) or np.any(cross < 0):
                raise ValueError("cross_runway_separation must be (n, n), finite and non-negative")
        early = _per_aircraft(earliness_cost, 0.0, n, "earliness_cost")
        late = _per_aircraft(lateness_cost, 1.0, n, "lateness_cost")
        if np.any(early + late < -1e-12):
            raise ValueError("costs must be convex: earliness + lateness >= 0")
        runway_count = len(runways)
        allowed = (
            np.ones((n, runway_count), dtype=bool)
            if allowed_runways is None
            else np.asarray(allowed_runways, dtype=bool)
        )
        dependence = (
            np.eye(runway_count, dtype=bool)
            if runway_dependence is None
            else np.asarray(runway_dependence, dtype=bool)
        )
        if allowed.shape != (n, runway_count) or (n and not np.all(allowed.any(axis=1))):
            raise ValueError(
                "allowed_runways must be (n, R) with at least one runway per aircraft"
            )
        if (
            dependence.shape != (runway_count, runway_count)
            or not np.array_equal(dependence, dependence.T)
            or not np.all(np.diag(dependence))
        ):
            raise ValueError(
                "runway_dependence must be symmetric (R, R) with True on the diagonal"
            )
        reference = tuple(int(i) for i in reference_order) or tuple(
            int(i) for i in np.argsort(target, kind="stable")
        )
        if sorted(reference) != list(range(n)):
            raise ValueError("reference_order must be a permutation of the aircraft")
        landing_order = LandingOrder(order)
        if landing_order == LandingOrder.SHIFTED:
            if position_shift is None or int(position_shift) < 0:
                raise ValueError("order=SHIFTED needs position_shift >= 0")
        elif position_shift is not None:
            raise ValueError(
                "position_shift is only meaningful with order=SHIFTED (order is "
                f"{landing_order.name})"
            )
        if hold_cost < 0:
            raise ValueError("hold_cost must be non-negative")
        all_names = tuple(names) or tuple(f"aircraft {i}" for i in range(n))
        if len(all_names) != n:
            raise ValueError("names must have one entry per aircraft")
        for array in (target, separation, early, late, allowed, dependence, cross):
            if array is not None:
                array.setflags(write=False)
        for name, value in (
            ("windows", tuple(windows)),
            ("target_times", target),
            ("separation", separation),
            ("earliness_cost", early),
            ("lateness_cost", late),
            ("hold_cost", hold_cost),
            ("runways", runways),
            ("allowed_runways", allowed),
            ("runway_dependence", dependence),
            ("cross_runway_separation", cross),
            ("order", landing_order),
            ("reference_order", reference),
            ("position_shift", position_shift),
            ("names", all_names),
        ):
            object.__setattr__(self, name, value)

    @property
    def size(self) -> int:
        return len(self.windows)

    @property
    def cross_separation(self) -> np.ndarray:
        """Separation between dependent different runways, shape (n, n) [s]."""
        return (
            self.separation
            if self.cross_runway_separation is None
            else self.cross_runway_separation
        )

    @functools.cached_property
    def has_distinct_cross_separation(self) -> bool:
        """Whether some pair of different dependent runways exists and the cross matrix differs
        there."""
        if self.cross_runway_separation is None or not np.any(
            self.runway_dependence & ~np.eye(len(self.runways), dtype=bool)
        ):
            return False
        return not np.array_equal(self.cross_runway_separation, self.separation)

    def separation_between(
        self, leader: int, trailer: int, leader_runway: int, trailer_runway: int
    ) -> float | None:
        """Time ``trailer`` must land after ``leader`` on the given runways [s]; None when
        independent."""
        if not self.runway_dependence[leader_runway, trailer_runway]:
            return None
        matrix = self.separation if leader_runway == trailer_runway else self.cross_separation
        return float(matrix[leader, trailer])

    def aircraft_cost(self, index: int, time: float, holds: int) -> float:
        """c_i(t) for aircraft ``index`` landing at ``time`` [s] after ``holds`` patterns."""
        gap = time - float(self.target_times[index])
        slope = self.lateness_cost[index] if gap >= 0 else -self.earliness_cost[index]
        return float(slope * gap + self.hold_cost * holds)

    @functools.cached_property
    def separation_is_metric(self) -> bool:
        """Whether the separation satisfies the triangle inequality, so that separating each
        aircraft from the last one on a runway separates it from all earlier ones."""
        return pairwise_triangle_inequality(self.separation)

    def has_monotone_costs(self) -> bool:
        """Whether every c_i is non-decreasing in time (earliness cost <= 0 <= lateness cost)."""
        return bool(np.all(self.earliness_cost <= 0) and np.all(self.lateness_cost >= 0))


def relative_gap(cost: float, bound: float) -> float:
    """(cost - bound) / |cost|, HiGHS's definition of the MIP gap: 0 when equal, inf when cost is 0
    and bound not."""
    if not np.isfinite(cost) or not np.isfinite(bound):
        return float("inf")
    difference = max(0.0, cost - bound)
    if difference <= 1e-9 * max(1.0, abs(cost)):
        return 0.0
    return difference / abs(cost) if cost != 0 else float("inf")


@dataclass(frozen=True, init=False)
class LandingSchedule:
    """A solution of a LandingProblem.

    Attributes:
        status: OPTIMAL, FEASIBLE (best found within a limit), INFEASIBLE or FAILED.
        message: human-readable reason when not OPTIMAL.
        landing_times: shape (n,) [s] (NaN when no schedule).
        runway_indices: shape (n,), index into ``problem.runways`` (-1 when no schedule).
        holds: shape (n,), holding patterns of each aircraft.
        cost: objective value [s-equivalent] (inf when no schedule).
        solve_time: wall-clock time of the solve [s].
        bound: a lower bound on the optimal cost [s-equivalent]: ``cost`` when OPTIMAL,
            the solver's bound when FEASIBLE, NaN without a schedule (None: fill in).
        gap: relative optimality gap (cost - bound) / |cost|: 0 when OPTIMAL, > 0 when
            FEASIBLE (inf when cost is 0), inf without a schedule (None: fill in).
    """

    status: SolveStatus
    message: str
    landing_times: np.ndarray
    runway_indices: np.ndarray
    holds: np.ndarray
    cost: float
    solve_time: float
    bound: float
    gap: float

    def __init__(
        self,
        status: SolveStatus,
        message: str,
        landing_times: np.ndarray,
        runway_indices: np.ndarray,
        holds: np.ndarray,
        cost: float,
        solve_time: float = 0.0,
        bound: float | None = None,
        gap: float | None = None,
    ) -> None:
        if status == SolveStatus.OPTIMAL:
            bound = cost if bound is None else float(bound)
            gap = 0.0 if gap is None else float(gap)
        elif status == SolveStatus.FEASIBLE:
            bound = -float("inf") if bound is None else float(bound)
            gap = relative_gap(cost, bound) if gap is None else float(gap)
        else:
            bound = float("nan") if bound is None else float(bound)
            gap = float("inf") if gap is None else float(gap)
        for name, value in (
            ("status", status),
            ("message", message),
            ("landing_times", landing_times),
            ("runway_indices", runway_indices),
            ("holds", holds),
            ("cost", cost),
            ("solve_time", solve_time),
            ("bound", bound),
            ("gap", gap),
        ):
            object.__setattr__(self, name, value)

    @property
    def ok(self) -> bool:
        """A valid schedule to fly: OPTIMAL or FEASIBLE (check ``optimal`` for the proof)."""
        return self.status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE)

    @property
    def optimal(self) -> bool:
        """The schedule is proven optimal."""
        return self.status == SolveStatus.OPTIMAL

    @classmethod
    def empty(cls) -> LandingSchedule:
        """The optimal schedule of a problem without aircraft."""
        return cls(
            SolveStatus.OPTIMAL,
            "",
            np.zeros(0),
            np.zeros(0, dtype=int),
            np.zeros(0, dtype=int),
            0.0,
        )

    @classmethod
    def failure(
        cls, status: SolveStatus, message: str, size: int, solve_time: float = 0.0
    ) -> LandingSchedule:
        return cls(
            status,
            message,
            np.full(size, np.nan),
            np.full(size, -1, dtype=int),
            np.zeros(size, dtype=int),
            float("inf"),
            solve_time,
        )


def schedule_cost(problem: LandingProblem, landing_times: np.ndarray, holds: np.ndarray) -> float:
    """Total cost sum_i c_i(t_i) of given landing times [s] and hold counts."""
    gap = np.asarray(landing_times, dtype=float) - problem.target_times
    slope = np.where(gap >= 0, problem.lateness_cost, -problem.earliness_cost)
    return float(np.sum(slope * gap) + problem.hold_cost * np.sum(holds))


def separation_violations(
    problem: LandingProblem, schedule: LandingSchedule, tolerance: float = 1e-4
) -> list[str]:
    """Every way ``schedule`` breaks ``problem``: windows, holds, runways, separation, order.

    The solvers' own consistency check (the tests use an independent one).

    Returns:
        One line per violation; empty when the schedule is valid.
    """
    problems: list[str] = []
    times, runways, holds = schedule.landing_times, schedule.runway_indices, schedule.holds
    for i in range(problem.size):
        needed = problem.windows[i].holds_at(float(times[i]), tolerance)
        if needed is None:
            problems.append(f"{problem.names[i]} lands at {times[i]:.3f} s, outside its window")
        elif needed != holds[i]:
            problems.append(
                f"{problem.names[i]} has {holds[i]} holds, its landing time needs {needed}"
            )
        if (
            not (0 <= runways[i] < len(problem.runways))
            or not problem.allowed_runways[i, runways[i]]
        ):
            problems.append(f"{problem.names[i]} is on a runway it may not use")
    position = {aircraft: place for place, aircraft in enumerate(problem.reference_order)}
    fixed_order = problem.order == LandingOrder.FIXED
    for i in range(problem.size):
        for j in range(problem.size):
            gap = (
                None
                if i == j
                else problem.separation_between(i, j, int(runways[i]), int(runways[j]))
            )
            if gap is None:
                continue
            if fixed_order:
                leader_first = position[i] < position[j]
            else:
                leader_first = times[i] < times[j] or (times[i] == times[j] and i < j)
            if leader_first and times[j] < times[i] + gap - tolerance:
                problems.append(
                    f"{problem.names[j]} lands {times[j] - times[i]:.3f} s after "
                    f"{problem.names[i]}, "
                    f"needs {gap:.3f} s"
                )
    if problem.order == LandingOrder.SHIFTED:
        shift = problem.position_shift
        assert shift is not None  # LandingProblem requires it with SHIFTED
        for i in range(problem.size):
            dependent = [
                j
                for j in range(problem.size)
                if j != i and problem.runway_dependence[runways[i], runways[j]]
            ]
            place = sum(1 for j in dependent if times[j] < times[i])
            reference = sum(1 for j in dependent if position[j] < position[i])
            if abs(place - reference) > shift:
                problems.append(f"{problem.names[i]} moved from place {reference} to {place}")
    return problems
