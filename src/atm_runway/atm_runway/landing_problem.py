"""The static aircraft landing problem that Problems 5.7 and 5.8 are instances of.

n aircraft each cross a node (a merge fix, or a runway threshold) once. Aircraft i may do
so at any time of its ``ArrivalTimeSet`` (a union of intervals, each piece needing a
number of holds), on one of its allowed runways. Its cost is

    c_i(t) = earliness_cost_i * max(0, T_i - t) + lateness_cost_i * max(0, t - T_i)
             + hold_cost * holds_i(t),

with target time T_i (the nominal crossing time). The thesis's cost, the signed
deviation ``t - T_i`` of Problems 5.7 and 5.8 plus w per hold, is earliness_cost = -1,
lateness_cost = +1, hold_cost = w; the absolute deviation it mentions is
earliness_cost = lateness_cost = +1.
Costs must be convex in t away from holds (earliness_cost + lateness_cost >= 0).

Separation: when i and j use the same runway, or two runways marked dependent, and i
lands first, ``t_j >= t_i + separation[i, j]``. The order is either

* fixed (``position_shift is None``): on dependent runways aircraft land in
  ``reference_order`` (first come, first served by target time unless given) - the case
  of Problems 5.7 and 5.8, solved exactly by ``exact.solve_fixed_order``; or
* free within constrained position shifting (``position_shift = k``): among the
  aircraft it must be separated from (same or dependent runway), every aircraft lands at
  most k places from its place in ``reference_order`` - on one runway the classical
  CPS; when the dependence groups runways into independent lanes, k = 0 is the fixed
  order again (k >= n - 1: any order). Solved by ``milp.solve_milp``.

Units: times [s], costs in seconds of delay (a hold penalty of w = 10 thesis minutes is
``hold_cost = 600``).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass, field

import numpy as np

from .arrival_times import ArrivalTimeSet
from .separation import pairwise_triangle_inequality


class SolveStatus(enum.IntEnum):
    """Outcome of a solve."""

    OPTIMAL = 0
    INFEASIBLE = 1
    FAILED = 2


@dataclass(frozen=True)
class LandingProblem:
    """A static aircraft landing problem (see the module docstring).

    Attributes:
        windows: one ArrivalTimeSet per aircraft, n of them [s].
        target_times: T_i, shape (n,) [s].
        separation: shape (n, n) [s]; (i, j) = time j must land after i when i leads on
            the same or a dependent runway.
        earliness_cost: cost per second early, shape (n,) (thesis: -1).
        lateness_cost: cost per second late, shape (n,) (thesis: +1).
        hold_cost: cost per holding pattern [s-equivalent] (thesis: w = 10 min = 600 s).
        runways: runway names, R of them.
        allowed_runways: shape (n, R) bool; at least one True per row.
        runway_dependence: shape (R, R) bool, symmetric, True on the diagonal.
        reference_order: aircraft indices in first-come-first-served order; empty = by
            target time (ties by index).
        position_shift: None = fixed reference order on dependent runways; k >= 0 =
            constrained position shifting by at most k places among dependent aircraft.
        names: optional aircraft names for messages.
    """

    windows: tuple[ArrivalTimeSet, ...]
    target_times: np.ndarray
    separation: np.ndarray
    earliness_cost: np.ndarray | None = None
    lateness_cost: np.ndarray | None = None
    hold_cost: float = 0.0
    runways: tuple[str, ...] = ("runway",)
    allowed_runways: np.ndarray | None = None
    runway_dependence: np.ndarray | None = None
    reference_order: tuple[int, ...] = ()
    position_shift: int | None = None
    names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.windows)
        windows = tuple(self.windows)
        target = np.asarray(self.target_times, dtype=float).reshape(-1)
        separation = np.asarray(self.separation, dtype=float)
        if target.shape != (n,) or separation.shape != (n, n):
            raise ValueError(f"{n} aircraft need target_times (n,) and separation (n, n)")
        if not np.all(np.isfinite(target)) or not np.all(np.isfinite(separation)) or np.any(separation < 0):
            raise ValueError("target times and separations must be finite, separations non-negative")
        early = np.full(n, -1.0) if self.earliness_cost is None else np.asarray(self.earliness_cost, dtype=float)
        late = np.full(n, 1.0) if self.lateness_cost is None else np.asarray(self.lateness_cost, dtype=float)
        if early.shape != (n,) or late.shape != (n,) or np.any(early + late < -1e-12):
            raise ValueError("earliness and lateness costs need shape (n,) and earliness + lateness >= 0")
        runway_count = len(self.runways)
        allowed = (np.ones((n, runway_count), dtype=bool) if self.allowed_runways is None
                   else np.asarray(self.allowed_runways, dtype=bool))
        dependence = (np.eye(runway_count, dtype=bool) if self.runway_dependence is None
                      else np.asarray(self.runway_dependence, dtype=bool))
        if allowed.shape != (n, runway_count) or (n and not np.all(allowed.any(axis=1))):
            raise ValueError("allowed_runways must be (n, R) with at least one runway per aircraft")
        if dependence.shape != (runway_count, runway_count) or not np.array_equal(dependence, dependence.T) \
                or not np.all(np.diag(dependence)):
            raise ValueError("runway_dependence must be symmetric (R, R) with True on the diagonal")
        order = tuple(int(i) for i in self.reference_order) or tuple(int(i) for i in np.argsort(target, kind="stable"))
        if sorted(order) != list(range(n)):
            raise ValueError("reference_order must be a permutation of the aircraft")
        if self.position_shift is not None and self.position_shift < 0:
            raise ValueError("position_shift must be None or >= 0")
        if self.hold_cost < 0:
            raise ValueError("hold_cost must be non-negative")
        names = tuple(self.names) or tuple(f"aircraft {i}" for i in range(n))
        if len(names) != n:
            raise ValueError("names must have one entry per aircraft")
        for name, value in (("target_times", target), ("separation", separation), ("earliness_cost", early),
                            ("lateness_cost", late), ("allowed_runways", allowed), ("runway_dependence", dependence)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "windows", windows)
        object.__setattr__(self, "reference_order", order)
        object.__setattr__(self, "names", names)

    @property
    def size(self) -> int:
        return len(self.windows)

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


@dataclass(frozen=True)
class LandingSchedule:
    """A solution of a LandingProblem.

    Attributes:
        status: OPTIMAL, INFEASIBLE or FAILED.
        message: human-readable reason when not OPTIMAL.
        landing_times: shape (n,) [s] (NaN when not OPTIMAL).
        runway_indices: shape (n,), index into ``problem.runways`` (-1 when not OPTIMAL).
        holds: shape (n,), holding patterns of each aircraft.
        cost: objective value [s-equivalent] (inf when not OPTIMAL).
        solve_time: wall-clock time of the solve [s].
    """

    status: SolveStatus
    message: str
    landing_times: np.ndarray
    runway_indices: np.ndarray
    holds: np.ndarray
    cost: float
    solve_time: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == SolveStatus.OPTIMAL

    @classmethod
    def failure(cls, status: SolveStatus, message: str, size: int, solve_time: float = 0.0) -> "LandingSchedule":
        return cls(status, message, np.full(size, np.nan), np.full(size, -1, dtype=int), np.zeros(size, dtype=int),
                   float("inf"), solve_time)


def schedule_cost(problem: LandingProblem, landing_times: np.ndarray, holds: np.ndarray) -> float:
    """Total cost sum_i c_i(t_i) of given landing times [s] and hold counts."""
    gap = np.asarray(landing_times, dtype=float) - problem.target_times
    slope = np.where(gap >= 0, problem.lateness_cost, -problem.earliness_cost)
    return float(np.sum(slope * gap) + problem.hold_cost * np.sum(holds))


def separation_violations(problem: LandingProblem, schedule: LandingSchedule, tolerance: float = 1e-4) -> list[str]:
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
            problems.append(f"{problem.names[i]} has {holds[i]} holds, its landing time needs {needed}")
        if not (0 <= runways[i] < len(problem.runways)) or not problem.allowed_runways[i, runways[i]]:
            problems.append(f"{problem.names[i]} is on a runway it may not use")
    position = {aircraft: place for place, aircraft in enumerate(problem.reference_order)}
    for i in range(problem.size):
        for j in range(problem.size):
            if i == j or not problem.runway_dependence[runways[i], runways[j]]:
                continue
            if problem.position_shift is None:
                leader_first = position[i] < position[j]
            else:
                leader_first = times[i] < times[j] or (times[i] == times[j] and i < j)
            if leader_first and times[j] < times[i] + problem.separation[i, j] - tolerance:
                problems.append(f"{problem.names[j]} lands {times[j] - times[i]:.3f} s after {problem.names[i]}, "
                                f"needs {problem.separation[i, j]:.3f} s")
    if problem.position_shift is not None:
        for i in range(problem.size):
            dependent = [j for j in range(problem.size)
                         if j != i and problem.runway_dependence[runways[i], runways[j]]]
            place = sum(1 for j in dependent if times[j] < times[i])
            reference = sum(1 for j in dependent if position[j] < position[i])
            if abs(place - reference) > problem.position_shift:
                problems.append(f"{problem.names[i]} moved from place {reference} to {place}")
    return problems
