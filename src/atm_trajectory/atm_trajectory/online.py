"""Online planning for many aircraft: one planning job, the re-planning policy, the route goal.

What the trajectory node decides per aircraft, without ROS, so that it runs in a worker
process (:mod:`pool`) and can be tested on its own:

* :class:`PlanningJob` - everything one plan needs, taken by the node at dispatch time:
  the ownship state at the plan's start (``lead`` seconds ahead of its last state), the
  goal, the wind polynomial, the forecast cells as :class:`~forecast.CellTrack` (each cell
  becomes an ellipse constraint frozen at the time the straight route meets it) and what
  kind of job it is: a plan, a forced re-plan (off plan, late) or a re-check after a new
  forecast;
* :class:`OnlinePlanner` - one per worker: a :class:`~planner.TrajectoryPlanner` (its
  compiled solvers) and the last plan of every callsign it planned, for warm starts and
  re-checks. :meth:`OnlinePlanner.run` returns a :class:`JobOutcome`;
* :func:`replan_reason` - why a plan must be replaced under a new forecast: a cell contains
  a point of the plan at that point's time (infeasible), the cell that shaped it moved
  clear (min quadratic form above :data:`SLACK_FORM`), or theta (Eq. 2.30) under the new
  cells is below minus the suboptimality threshold (a cheaper insertion exists);
* :func:`route_goal` - for the automatic mode: where a flight whose remaining route meets a
  cell is planned to (the first route waypoint beyond the last cell it meets).

SI units and ENU throughout; times are absolute sim times [s] unless said otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .algorithm import IterationRecord
from .forecast import CellTrack, clearance, encounter_obstacles, quadratic_forms
from .planner import AircraftState, Plan, PlannerSettings, PlanStatus, TrajectoryPlanner
from .wind import WindField

CHECK_ROUNDS = 2  # re-optimisations when the moving cells meet the plan elsewhere
# the shaping cell counts as moved away when min q exceeds this (q = 1 on it)
SLACK_FORM = 1.2
ROUTE_SAMPLES = 201  # points of the straight route that meets the cells first

PLAN, REPLAN, CHECK = "plan", "replan", "check"


@dataclass(frozen=True)
class PlanningJob:
    """One job for a worker.

    Attributes:
        callsign: the aircraft.
        goal: (east, north[, altitude]) [m].
        initial: the ownship at the plan's start.
        start_time: sim time of the plan's start [s].
        ground_speed: the ownship's ground speed (the straight route's timing) [m/s].
        wind: the wind polynomial at ``start_time`` (None = calm).
        tracks: the forecast cells.
        forecast_id: the forecast they came from.
        corridor: cells farther than this from the route are no obstacles [m].
        margin: wander standard deviations added to the protected radius when planning.
        kind: PLAN (cold, or warm when ``warm``), REPLAN (warm, forced) or CHECK (re-check
            the callsign's last plan against ``tracks``; re-plan if it must go, warm or cold
            as :func:`replan_reason` says, cold when this worker holds no plan of the
            callsign's goal).
        warm: warm-start from this worker's last plan of the callsign (same goal).
        elapsed: ``start_time`` minus the start of that plan [s].
        plan_start_time: sim time the last plan starts at [s] (CHECK).
        initial_modes: sigma^0 of a cold plan (empty = the settings').
        max_iterations: Algorithm 2.1 passes (0 = the settings').
        suboptimality_threshold: CHECK re-plans when theta is below minus this.
    """

    callsign: str
    goal: tuple[float, ...]
    initial: AircraftState
    start_time: float
    ground_speed: float
    wind: WindField | None
    tracks: tuple[CellTrack, ...]
    forecast_id: int
    corridor: float
    margin: float
    kind: str = PLAN
    warm: bool = False
    elapsed: float = 0.0
    plan_start_time: float = 0.0
    initial_modes: tuple[int, ...] = ()
    max_iterations: int = 0
    suboptimality_threshold: float = 1.0


@dataclass(frozen=True)
class JobOutcome:
    """What a job gave.

    Attributes:
        callsign: the aircraft.
        plan: the new plan (stripped of its solver state: it crosses processes), or None
            when the job ended without one (the last plan stands, or a failure).
        status: the plan's status, or OK with ``plan`` None when a CHECK found the plan good.
        message: why (failure reason, re-plan reason, or the check's figures).
        solve_time: wall time of the job [s].
        replanned: the plan replaces an earlier plan of the same target.
        warm: the job started from a previous plan.
    """

    callsign: str
    plan: Plan | None
    status: PlanStatus
    message: str
    solve_time: float = 0.0
    replanned: bool = False
    warm: bool = False

    @property
    def planned(self) -> bool:
        return self.plan is not None and self.plan.ok


def transportable(plan: Plan) -> Plan:
    """``plan`` without its dense trajectory object and Stage-1 solver state (picklable, small)."""
    return replace(plan, trajectory=None, warm_start=None)


def was_shaped_by_obstacle(plan: Plan) -> bool:
    """Whether an obstacle constraint was (nearly) active on the plan when it was made."""
    if not plan.obstacles or plan.dense_positions.size == 0:
        return False
    smallest = min(float(np.min(o.value(plan.dense_positions))) for o in plan.obstacles)
    return smallest < 1.05


def replan_reason(
    planner: TrajectoryPlanner,
    plan: Plan,
    plan_start_time: float,
    tracks: Sequence[CellTrack],
    forecast_id: int,
    corridor: float,
    margin: float,
    threshold: float,
) -> tuple[str, str, bool]:
    """(why ``plan`` must be replaced under the forecast ``tracks``, or ''; the check's figures;
    warm).

    ``warm`` says whether the replacement should start from ``plan``: only when ``plan`` is
    still feasible and a cheaper insertion exists. A cell moved onto the plan (or away from
    the detour it shaped) changes the problem's structure: a warm start from the old
    solution then took 9-33 s to a worse local optimum where the geometric guess took 2 s
    (10 A320s of ``bench_trajectory_fleet``).

    ``plan`` must carry its trajectory (a plan of ``planner``) for the theta check.
    """
    times, positions = plan_start_time + plan.dense_times, plan.dense_positions
    check = clearance(tracks, times, positions)
    if not check.clear:
        return (
            f"forecast {forecast_id} puts cell {check.closest_cell} on it at t = "
            f"{check.first_violation:.0f} s",
            "",
            False,
        )
    with_margin = clearance(tracks, times, positions, margin)
    if with_margin.smallest_form > SLACK_FORM and was_shaped_by_obstacle(plan):
        return (
            f"forecast {forecast_id} moved the cells that shaped it clear "
            f"(min form {with_margin.smallest_form:.2f})",
            "",
            False,
        )
    obstacles = encounter_obstacles(tracks, times, positions, corridor, margin)
    report = planner.check(plan, obstacles, compute_theta=True)
    if report.theta is not None and report.theta < -threshold:
        return (
            f"theta {report.theta:.2f} under forecast {forecast_id}: a cheaper insertion exists",
            "",
            True,
        )
    theta = report.theta if report.theta is not None else float("nan")
    return "", f"min form {check.smallest_form:.2f}, theta {theta:.3f}", True


def route_obstacles(job: PlanningJob) -> tuple:
    """The cells the straight route from the start to the goal meets (flown at the ground
    speed)."""
    initial, goal = job.initial, np.asarray(job.goal, dtype=float)
    speed = max(job.ground_speed, 50.0)
    distance = float(np.hypot(*(goal[:2] - initial.position[:2])))
    fraction = np.linspace(0.0, 1.0, ROUTE_SAMPLES)
    route = initial.position + fraction[:, None] * (
        np.append(goal[:2], initial.position[2]) - initial.position
    )
    times = job.start_time + fraction * distance / speed
    return encounter_obstacles(job.tracks, times, route, job.corridor, job.margin)


class OnlinePlanner:
    """One worker's planner: compiled solvers and the last plan of every callsign it planned.

    Args:
        settings: the planner settings (a job may lower ``max_iterations``).
    """

    def __init__(self, settings: PlannerSettings) -> None:
        self.settings = settings
        self.planner = TrajectoryPlanner(settings)
        # callsign -> (last OK plan, its goal)
        self.plans: dict[str, tuple[Plan, tuple[float, ...]]] = {}

    def warm_up(self, should_stop: Callable[[], bool] | None = None) -> Plan:
        """Build the solvers the first plans need by planning thesis case 1 (section 2.5) once."""
        from .cases import case_study

        case = case_study(1)
        return self.planner.plan(
            case.initial, case.goal, case.wind, case.obstacles, should_stop=should_stop
        )

    def forget(self, callsign: str) -> None:
        self.plans.pop(callsign, None)

    def run(
        self,
        job: PlanningJob,
        on_iteration: Callable[[IterationRecord], None] | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ) -> JobOutcome:
        """Do ``job``; a plan it makes becomes the callsign's last plan here."""
        started = time.perf_counter()
        held = self.plans.get(job.callsign)
        previous = held[0] if held is not None and held[1] == tuple(job.goal) else None
        reason, warm = "", job.kind != PLAN or job.warm
        if job.kind == CHECK and previous is not None:
            reason, figures, warm = replan_reason(
                self.planner,
                previous,
                job.plan_start_time,
                job.tracks,
                job.forecast_id,
                job.corridor,
                job.margin,
                job.suboptimality_threshold,
            )
            if not reason:
                return JobOutcome(
                    job.callsign, None, PlanStatus.OK, figures, time.perf_counter() - started
                )
        plan = self._plan(job, previous if warm else None, on_iteration, should_stop)
        solve_time = time.perf_counter() - started
        if plan.ok:
            self.plans[job.callsign] = (plan, tuple(job.goal))
        message = reason if plan.ok and reason else plan.message
        return JobOutcome(
            job.callsign,
            transportable(plan),
            plan.status,
            message,
            solve_time,
            replanned=previous is not None,
            warm=warm and previous is not None,
        )

    def _plan(self, job: PlanningJob, previous: Plan | None, on_iteration, should_stop) -> Plan:
        planner = self.planner
        planner.settings = (
            replace(self.settings, max_iterations=job.max_iterations)
            if job.max_iterations
            else self.settings
        )
        try:
            goal, initial = np.asarray(job.goal, dtype=float), job.initial
            initial_modes = job.initial_modes or None
            obstacles = route_obstacles(job)
            plan = planner.plan(
                initial,
                goal,
                job.wind,
                obstacles,
                previous=previous,
                initial_modes=initial_modes,
                on_iteration=on_iteration,
                should_stop=should_stop,
                elapsed=max(job.elapsed, 0.0) if previous is not None else 0.0,
            )
            if previous is not None and not plan.ok and not should_stop():
                plan = planner.plan(
                    initial,
                    goal,
                    job.wind,
                    obstacles,
                    initial_modes=initial_modes,
                    on_iteration=on_iteration,
                    should_stop=should_stop,
                )
            for _ in range(CHECK_ROUNDS):
                if not plan.ok or should_stop():
                    break
                times = job.start_time + plan.dense_times
                if clearance(job.tracks, times, plan.dense_positions, job.margin).clear:
                    break
                obstacles = encounter_obstacles(
                    job.tracks, times, plan.dense_positions, job.corridor, job.margin
                )
                plan = planner.plan(
                    initial,
                    goal,
                    job.wind,
                    obstacles,
                    previous=plan,
                    on_iteration=on_iteration,
                    should_stop=should_stop,
                )
        finally:
            planner.settings = self.settings
        if should_stop() and not plan.ok:
            return replace(plan, status=PlanStatus.PREEMPTED, message="stopped")
        if plan.ok:
            check = clearance(job.tracks, job.start_time + plan.dense_times, plan.dense_positions)
            if not check.clear:
                return replace(
                    plan,
                    status=PlanStatus.INFEASIBLE,
                    message=(
                        f"no plan found that clears cell {check.closest_cell} of forecast "
                        f"{job.forecast_id} at its time"
                    ),
                )
        return plan


def route_goal(
    position: np.ndarray,
    ground_speed: float,
    now: float,
    route: Sequence[tuple[str, np.ndarray]],
    tracks: Sequence[CellTrack],
    margin: float = 0.0,
    samples_per_leg: int = 50,
) -> tuple[str, np.ndarray] | None:
    """Where to plan a flight whose remaining route meets a forecast cell, or None if it meets
    none.

    The route is flown from ``position`` through the waypoints of ``route`` (the next one
    first) at ``ground_speed``; a point meets a cell when the cell, inflated by its protected
    radius (and ``margin`` standard deviations of wander), contains it at the time the
    flight gets there. The goal is the first waypoint after the last point that meets a cell
    (the flight rejoins its route there); when the last leg still meets one, the last waypoint.

    Args:
        position: (east, north, altitude) now [m].
        ground_speed: [m/s] (> 0).
        now: sim time of ``position`` [s].
        route: (name, (east, north, altitude) [m]) of the waypoints still to fly.
        tracks: the forecast cells.
        margin: wander standard deviations.
        samples_per_leg: points per leg.

    Returns:
        (waypoint name, its position (3,) [m]) or None.
    """
    if not route or not tracks or not ground_speed > 0.0:
        return None
    corners = [np.asarray(position, dtype=float)] + [np.asarray(p, dtype=float) for _, p in route]
    point_blocks: list[np.ndarray] = []
    time_blocks: list[np.ndarray] = []
    leg_blocks: list[np.ndarray] = []
    elapsed = 0.0
    fraction = np.linspace(0.0, 1.0, samples_per_leg)
    for leg, (start, end) in enumerate(zip(corners[:-1], corners[1:])):
        length = float(np.hypot(*(end[:2] - start[:2])))
        point_blocks.append(start + fraction[:, None] * (end - start))
        time_blocks.append(now + elapsed + fraction * length / ground_speed)
        leg_blocks.append(np.full(samples_per_leg, leg))
        elapsed += length / ground_speed
    points = np.concatenate(point_blocks)
    times = np.concatenate(time_blocks)
    legs = np.concatenate(leg_blocks)
    inside = np.zeros(times.size, dtype=bool)
    for track in tracks:
        inside |= quadratic_forms(track, times, points, margin) < 1.0
    if not inside.any():
        return None
    last_leg = int(legs[np.flatnonzero(inside)[-1]])
    name, waypoint = route[last_leg]
    return name, np.asarray(waypoint, dtype=float)
