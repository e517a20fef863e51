"""Receding-horizon runway management: the core of the ``runway_manager`` node (no ROS).

The thesis solves chapter 5 once, offline, for arrivals that have not entered yet. Here it
is re-solved while the traffic flies: every solve starts from what surveillance says about
the aircraft in the airspace and from the known flight plans of those still to come.
:class:`RecedingHorizonPlanner` runs one planning cycle; its parts have modules of their own:

* :mod:`tracker` - the live arrivals from the state stream (``ArrivalTracker``): current
  edge, distance flown, speed, hold end, crossing times of passed nodes; an arrival is done
  when reported LANDED or absent for longer than ``absent_timeout`` of the stream's time;
* :mod:`planned_flights` - who is planned (the live arrivals and the flight plans entering
  within ``planning_horizon``; a flight plan ``missing_grace`` overdue is dropped as
  missing), which decisions are frozen (due within ``freeze_horizon``, or passed) and the
  times they fix;
* :mod:`ordered_solve` - the landing problems solved in first-come-first-served order, with
  the fallbacks for aircraft off their plans and for fixed aircraft too close to each other;
* :mod:`commands` - what every aircraft was told (``CommandLedger``) and the commands that
  bring it onto a plan (``commands_for``);
* :mod:`horizon_settings`, :mod:`runway_plan`, :mod:`status`, :mod:`configurations` - the
  settings, a cycle's result, its status and errors, runway configurations.

A cycle. A fixed time enters the landing problems as a window [t, t +
``fixed_time_tolerance``], so that rounding cannot make a schedule infeasible, with the
holds already decided; the first free decision of each aircraft starts from the last fixed
time, and everything after it is optimised as in ``schedule`` (Problem 5.7 at the merge
fixes, level by level; Problem 5.8 at the runways for each switch time). Two fixed
crossings of a merge fix are never spaced against each other.

Configurations. The configuration in use comes from the committed switches: a switch
time t_s is committed (frozen) once it is within ``freeze_horizon`` of now, and stays
fixed. Arrivals that enter before a switch time land on the configuration before it
(section 5.3); after a committed switch the aircraft that entered before it still land on
the old runways. While no switch is committed, Stage 1 runs on the latest wind forecast
for the configuration in use, looking for lambda from the time it came into use (so that
the window does not slide along with now), and Stage 2 sweeps the switch time over the
window's 1-minute grid (t_s >= now).

The public names of the modules above stay importable from here.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence

import numpy as np

from atm_common.airspace import AirspaceGraph, ArrivalSpec
from atm_common.wind import WindModel

from .arrival_times import ArrivalTimeSet, edge_speed
from .commands import SPEED_COMMAND_RESOLUTION, ArrivalCommand, CommandLedger
from .commands import commands_for as _commands_for
from .configurations import configuration_at, default_configurations, parse_configurations
from .horizon_settings import RecedingHorizonSettings
from .landing_problem import LandingOrder, LandingProblem, LandingSchedule, SolveStatus
from .ordered_solve import solve_ordered
from .planned_flights import FlightBuilder, PlannedFlight
from .runway_plan import RunwayPlan, ScheduledFlight
from .schedule import nominal_speed, nominal_times, runway_nodes_of
from .separation import separation_matrix
from .status import SCHEDULED, InvalidInput, PlanningError, ScheduleStatus
from .tracker import (
    ABSENT_TIMEOUT,
    CALLSIGN_ECHO,
    ArrivalObservation,
    ArrivalTrack,
    ArrivalTracker,
    TrackerUpdate,
)
from .wind_feasibility import plan_from_wind_model

__all__ = [
    "ABSENT_TIMEOUT",
    "CALLSIGN_ECHO",
    "SCHEDULED",
    "SPEED_COMMAND_RESOLUTION",
    "ArrivalCommand",
    "ArrivalObservation",
    "ArrivalTrack",
    "ArrivalTracker",
    "CommandLedger",
    "InvalidInput",
    "PlanningError",
    "RecedingHorizonPlanner",
    "RecedingHorizonSettings",
    "RunwayPlan",
    "ScheduleStatus",
    "ScheduledFlight",
    "TrackerUpdate",
    "configuration_at",
    "default_configurations",
    "parse_configurations",
]


class RecedingHorizonPlanner:
    """Stage 1 and Stage 2 of chapter 5, re-solved from the live traffic picture (see the module
    docstring).

    Args:
        graph: the airspace graph.
        arrivals: the flight plans known at the start (``set_arrivals`` replaces them).
        initial_configuration: runways in use at the start.
        candidate_configurations: configurations that may follow.
        default_runway: the runway arrivals land on unless told otherwise.
        airport: ENU (east, north) where Stage 1 reads the wind [m], shape (2,).
        settings: planning settings.
    """

    def __init__(
        self,
        graph: AirspaceGraph,
        arrivals: Sequence[ArrivalSpec],
        initial_configuration: Sequence[str],
        candidate_configurations: Sequence[Sequence[str]],
        default_runway: str,
        airport: np.ndarray,
        settings: RecedingHorizonSettings = RecedingHorizonSettings(),
    ) -> None:
        self.graph = graph
        self.arrivals = tuple(sorted(arrivals, key=lambda a: a.entry_time))
        self.flight_plans = {a.callsign: a for a in self.arrivals}
        self.initial_configuration = tuple(initial_configuration)
        self.candidate_configurations = tuple(tuple(c) for c in candidate_configurations)
        for configuration in (self.initial_configuration, *self.candidate_configurations):
            runway_nodes_of(graph, configuration)  # raises ValueError for a runway off the graph
        self.airport = np.asarray(airport, dtype=float).reshape(2)
        self.settings = settings
        self.ledger = CommandLedger(default_runway)
        self.switches: list[tuple[float, tuple[str, ...]]] = [
            (-math.inf, self.initial_configuration)
        ]
        self.committed_windows: dict[float, tuple[float, float]] = {}
        self.previous: dict[str, ScheduledFlight] = {}
        self.last_feasible: RunwayPlan | None = None
        self._paths: dict[tuple[str, tuple[str, ...]], tuple[str, ...]] = {}
        #: Time of the first planning cycle: where Stage 1 starts looking for lambda.
        self.origin: float | None = None

    # ------------------------------------------------------------------ public
    def set_arrivals(self, arrivals: Sequence[ArrivalSpec]) -> bool:
        """Replace the known flight plans (the whole set); whether anything the planner uses
        changed."""
        arrivals = tuple(sorted(arrivals, key=lambda a: a.entry_time))
        changed = arrivals != self.arrivals
        self.arrivals = arrivals
        self.flight_plans = {a.callsign: a for a in arrivals}
        return changed

    def plan(self, now: float, wind: WindModel, tracker: ArrivalTracker) -> RunwayPlan:
        """One planning cycle at time ``now`` [s]; a feasible plan becomes the one later cycles
        freeze from.

        Never raises for bad instances: the status says what went wrong.
        """
        started = _time.perf_counter()
        try:
            plan = self._plan(now, wind, tracker, started)
        except PlanningError as error:
            return RunwayPlan(
                error.status,
                error.message,
                now,
                self.configuration_in_use(now),
                solve_time=_time.perf_counter() - started,
            )
        if plan.ok:
            self.previous = {f.callsign: f for f in plan.flights}
            self.last_feasible = plan
            if (
                plan.next_configuration
                and plan.switch_time is not None
                and not plan.switch_committed
                and plan.switch_time <= now + self.settings.freeze_horizon
            ):
                self.switches.append((plan.switch_time, plan.next_configuration))
                self.committed_windows[plan.switch_time] = plan.switch_window or (
                    plan.switch_time,
                    plan.switch_time,
                )
        return plan

    def configuration_in_use(self, now: float) -> tuple[str, ...]:
        return configuration_at(self.switches, now)

    def commands_for(self, plan: RunwayPlan) -> list[ArrivalCommand]:
        """The commands that bring every aircraft onto ``plan``'s non-frozen decisions; recorded as
        sent (:func:`commands.commands_for`)."""
        return _commands_for(plan, self.ledger, self.graph, self.flight_plans)

    # ------------------------------------------------------------------ Stage 1
    def _stage1(
        self, now: float, wind: WindModel
    ) -> tuple[
        tuple[str, ...], tuple[str, ...], list[float | None], tuple[float, float] | None, bool, str
    ]:
        """(in use, next, candidate switch times, window, committed, note).

        Stage 1 looks for lambda from the time the configuration in use came into use (the
        last committed switch, or the first planning cycle), not from now: a window that
        started from now would slide along once now passed lambda, and the sweep could put
        the switch off for ever. Candidates are the window's grid times not in the past;
        when the window has closed without a committed switch (every instance in it was
        infeasible) the switch is due at once.
        """
        limits = self.settings.wind_limits
        step = limits.time_step
        in_use = self.configuration_in_use(now)
        pending = [(t, c) for t, c in self.switches if t > now]
        if pending:
            switch_time, upcoming = pending[0]
            return (
                in_use,
                upcoming,
                [switch_time],
                self.committed_windows.get(switch_time),
                True,
                "",
            )
        if self.origin is None:
            self.origin = now
        since = max(
            [t for t, _ in self.switches if t <= now and math.isfinite(t)], default=self.origin
        )
        start = step * math.ceil(since / step - 1e-9)
        upcoming_grid = step * math.ceil(now / step - 1e-9)
        others = [c for c in self.candidate_configurations if c != in_use]
        stage1 = plan_from_wind_model(
            wind,
            self.airport,
            in_use,
            others,
            start,
            upcoming_grid + self.settings.planning_horizon,
            limits,
        )
        if not stage1.feasible:
            raise PlanningError(
                ScheduleStatus.NO_FEASIBLE_CONFIGURATION, f"Stage 1: {stage1.message}"
            )
        if not stage1.next:
            return in_use, (), [None], None, False, ""
        candidates: list[float | None] = [float(t) for t in stage1.switch_times if t >= now - 1e-9]
        if candidates:
            return in_use, stage1.next, candidates, stage1.switch_window, False, ""
        window = stage1.switch_window
        assert window is not None  # Stage 1 names a window whenever it names a next configuration
        return (
            in_use,
            stage1.next,
            [upcoming_grid],
            window,
            False,
            f"switch overdue: the window closed at {window[1]:.0f} s",
        )

    # ------------------------------------------------------------------ flights
    def _flights(
        self, now: float, tracker: ArrivalTracker, configurations: Sequence[tuple[str, ...]]
    ) -> tuple[list[PlannedFlight], list[str]]:
        builder = FlightBuilder(
            self.graph, self.settings, self.ledger, self.previous, self.arrivals, self._paths
        )
        return builder.flights(now, tracker, configurations)

    # ------------------------------------------------------------------ Stage 2
    def _window(self, flight: PlannedFlight, k: int, end: str) -> ArrivalTimeSet:
        """Crossing times of the end of edge k (free decision), from the time at its start."""
        control = self.settings.stage2.control
        start = flight.shared[k]
        window = ArrivalTimeSet.after_edge(
            flight.times[k],
            self.graph.edges[(start, end)].length,
            nominal_speed(self.graph, flight.spec, start, end),
            control,
        )
        floor = flight.min_entry_holds if (k == 0 and not flight.entered) else 0
        if floor > 0:
            keep = window.holds >= floor
            if not keep.any():
                raise PlanningError(
                    ScheduleStatus.INFEASIBLE_ARRIVALS,
                    f"{flight.spec.callsign} was given {floor} holds at {start}, more than H",
                )
            window = ArrivalTimeSet(window.lower[keep], window.upper[keep], window.holds[keep])
        return window

    def _fixed_window(self, time: float, holds: int) -> ArrivalTimeSet:
        return ArrivalTimeSet.interval(time, time + self.settings.fixed_time_tolerance, holds)

    def _merge_levels(self, flights: list[PlannedFlight]) -> list[str]:
        """Problem 5.7 at every shared node after the entry fix, level by level; fills the free
        times.

        Returns:
            Notes on degraded solves.
        """
        stage2 = self.settings.stage2
        notes: list[str] = []
        depth = max((len(f.shared) for f in flights), default=1)
        for level in range(1, depth):
            at_node: dict[str, list[PlannedFlight]] = {}
            for flight in flights:
                if len(flight.shared) > level:
                    at_node.setdefault(flight.shared[level], []).append(flight)
            for node, members in at_node.items():
                windows, targets, fixed = [], [], []
                for flight in members:
                    if level <= flight.free_from:
                        windows.append(
                            self._fixed_window(flight.times[level], flight.holds[level - 1])
                        )
                        fixed.append(True)
                    else:
                        windows.append(self._window(flight, level - 1, node))
                        fixed.append(False)
                    targets.append(nominal_times(self.graph, flight.spec, flight.shared)[level])
                count = len(members)
                fixed_pair = np.logical_and.outer(fixed, fixed)
                # Two aircraft whose crossings are both fixed cannot be spaced any more: a
                # shortfall
                # between them is reported by the tracker's picture, not planned around.
                spacing = np.where(fixed_pair, 0.0, np.full((count, count), stage2.merge_spacing))
                problem = LandingProblem(
                    tuple(windows),
                    np.array(targets),
                    spacing,
                    hold_cost=stage2.hold_penalty,
                    earliness_cost=-1.0,
                    order=LandingOrder.FIXED,
                    names=tuple(f.spec.callsign for f in members),
                )
                schedule, note = solve_ordered(problem, np.array(fixed), stage2)
                if note:
                    notes.append(f"Problem 5.7 at {node}: {note}")
                if not schedule.ok:
                    status = (
                        ScheduleStatus.INFEASIBLE_ARRIVALS
                        if schedule.status == SolveStatus.INFEASIBLE
                        else ScheduleStatus.SOLVER_FAILED
                    )
                    raise PlanningError(status, f"Problem 5.7 at {node}: {schedule.message}")
                for slot, flight in enumerate(members):
                    if not fixed[slot]:
                        flight.times.append(float(schedule.landing_times[slot]))
                        flight.holds.append(int(schedule.holds[slot]))
        return notes

    def _runway_problem(
        self,
        flights: list[PlannedFlight],
        switches: Sequence[tuple[float, tuple[str, ...]]],
        lanes: tuple[str, ...],
    ) -> tuple[LandingProblem, list[str], np.ndarray]:
        """Problem 5.8 for one configuration sequence: the problem, each aircraft's runway node,
        fixed flags."""
        stage2 = self.settings.stage2
        lane_index = {lane: k for k, lane in enumerate(lanes)}
        windows, targets = [], []
        nodes: list[str] = []
        allowed = np.zeros((len(flights), len(lanes)), dtype=bool)
        fixed = np.zeros(len(flights), dtype=bool)
        for i, flight in enumerate(flights):
            final = flight.final_index
            if flight.frozen:
                # a frozen final decision always names its runway (FlightBuilder sets both)
                assert flight.runway is not None and flight.runway_node is not None
                node = flight.runway_node
                windows.append(self._fixed_window(flight.times[-1], flight.holds[final]))
                allowed[i, lane_index[flight.runway]] = True
                fixed[i] = True
            else:
                configuration = configuration_at(switches, flight.spec.entry_time)
                node = flight.runway_node_of[configuration]
                windows.append(self._window(flight, final, node))
                for designator in configuration:
                    if self.graph.runway_node_of(designator) == node:
                        allowed[i, lane_index[designator]] = True
            nodes.append(node)
            targets.append(nominal_times(self.graph, flight.spec, flight.shared + (node,))[-1])
        dependence = np.eye(len(lanes), dtype=bool)
        for first, second in stage2.dependent_runways:
            if first in lane_index and second in lane_index:
                dependence[lane_index[first], lane_index[second]] = dependence[
                    lane_index[second], lane_index[first]
                ] = True
        categories = np.array([int(f.spec.wake_category) for f in flights], dtype=int)
        problem = LandingProblem(
            windows=tuple(windows),
            target_times=np.array(targets, dtype=float),
            separation=separation_matrix(
                categories, np.asarray(stage2.separation_table, dtype=float)
            ),
            hold_cost=stage2.hold_penalty,
            runways=lanes,
            allowed_runways=allowed,
            runway_dependence=dependence,
            earliness_cost=-1.0,
            order=LandingOrder.FIXED,
            names=tuple(f.spec.callsign for f in flights),
        )
        return problem, nodes, fixed

    def _plan(
        self, now: float, wind: WindModel, tracker: ArrivalTracker, started: float
    ) -> RunwayPlan:
        if not math.isfinite(now):
            raise PlanningError(ScheduleStatus.INVALID_INPUT, "the planning time is not finite")
        in_use, upcoming, candidates, window, committed, stage1_note = self._stage1(now, wind)
        configurations = list(
            dict.fromkeys([c for _, c in self.switches] + ([upcoming] if upcoming else []))
        )
        flights, missing = self._flights(now, tracker, configurations)
        notes = ([stage1_note] if stage1_note else []) + self._merge_levels(flights)
        lanes = tuple(
            dict.fromkeys(
                [d for c in configurations for d in c]
                + [f.runway for f in flights if f.frozen and f.runway]
            )
        )
        costs = np.full(len(candidates), np.inf)
        solved: dict[bytes, tuple[LandingProblem, LandingSchedule, list[str], str]] = {}
        best_index, best = -1, None
        reasons = []
        for index, switch_time in enumerate(candidates):
            switches = list(self.switches)
            if switch_time is not None and not committed:
                switches.append((switch_time, upcoming))
            partition = np.array(
                [
                    configurations.index(configuration_at(switches, f.spec.entry_time))
                    for f in flights
                ],
                dtype=np.int16,
            ).tobytes()
            if partition not in solved:
                problem, nodes, fixed = self._runway_problem(flights, switches, lanes)
                schedule, note = solve_ordered(problem, fixed, self.settings.stage2)
                solved[partition] = (problem, schedule, nodes, note)
            problem, schedule, nodes, note = solved[partition]
            if schedule.ok:
                costs[index] = schedule.cost
                if best is None or schedule.cost < costs[best_index] - 1e-9:
                    best_index, best = index, (problem, schedule, nodes, note)
            elif schedule.message not in reasons:
                reasons.append(schedule.message)
        if best is None:
            failed = next(iter(solved.values()))[1].status if solved else SolveStatus.INFEASIBLE
            status = (
                ScheduleStatus.SOLVER_FAILED
                if failed == SolveStatus.FAILED
                else ScheduleStatus.INFEASIBLE_ARRIVALS
            )
            raise PlanningError(
                status, f"Problem 5.8: {reasons[0] if reasons else 'no switch time is feasible'}"
            )
        problem, schedule, nodes, note = best
        bound, gap = schedule.bound, schedule.gap
        if note:
            notes.append(f"Problem 5.8: {note}")
        if not schedule.optimal:
            notes.append(
                f"Problem 5.8: the best schedule within the time limit, not proven optimal "
                f"(gap {100.0 * gap:.1f} %)"
            )
        scheduled = self._scheduled(flights, problem, schedule, nodes, now)
        switch_time = candidates[best_index]
        total_holds = int(sum(sum(f.holds) for f in scheduled))
        total_delay = float(sum(f.delay for f in scheduled))
        cost = total_delay + self.settings.stage2.hold_penalty * total_holds
        return RunwayPlan(
            status=ScheduleStatus.OK if schedule.optimal else ScheduleStatus.FEASIBLE,
            message="; ".join(notes),
            time=now,
            current_configuration=in_use,
            next_configuration=upcoming if switch_time is not None else (),
            switch_time=switch_time,
            switch_window=window,
            switch_committed=committed,
            flights=tuple(sorted(scheduled, key=lambda f: (f.landing_time, f.callsign))),
            switch_times=np.array([np.nan if t is None else t for t in candidates], dtype=float),
            switch_costs=costs,
            cost=cost,
            cost_bound=cost - (schedule.cost - bound),
            optimality_gap=float(gap),
            total_delay=total_delay,
            total_holds=total_holds,
            solve_time=_time.perf_counter() - started,
            live_count=sum(f.live for f in flights),
            future_count=sum(not f.live for f in flights),
            frozen_count=sum(f.frozen for f in flights),
            missing=tuple(missing),
        )

    def _scheduled(
        self,
        flights: list[PlannedFlight],
        problem: LandingProblem,
        schedule: LandingSchedule,
        nodes: list[str],
        now: float,
    ) -> list[ScheduledFlight]:
        t_hp = self.settings.stage2.control.holding_time
        result = []
        for i, flight in enumerate(flights):
            final = flight.final_index
            route = flight.shared + (nodes[i],)
            times = list(flight.times[: final + 1]) + [float(schedule.landing_times[i])]
            holds = list(flight.holds[:final]) + [
                flight.holds[final] if flight.frozen else int(schedule.holds[i]),
                0,
            ]
            speeds = list(flight.speeds[: min(flight.free_from, final + 1)])
            for k in range(len(speeds), final + 1):
                speeds.append(
                    edge_speed(
                        self.graph.edges[(route[k], route[k + 1])].length,
                        times[k],
                        times[k + 1],
                        holds[k],
                        t_hp,
                    )
                )
            runway = (
                flight.runway
                if flight.frozen
                else problem.runways[int(schedule.runway_indices[i])]
            )
            nominal = float(problem.target_times[i])
            result.append(
                ScheduledFlight(
                    callsign=flight.spec.callsign,
                    wake_category=int(flight.spec.wake_category),
                    entry_node=flight.spec.entry_node,
                    entry_time=float(flight.spec.entry_time),
                    route=route,
                    runway=str(runway),
                    node_times=tuple(float(t) for t in times),
                    holds=tuple(int(h) for h in holds),
                    edge_speeds=tuple(float(s) for s in speeds),
                    landing_time=times[-1],
                    nominal_landing_time=nominal,
                    delay=times[-1] - nominal,
                    frozen=flight.frozen,
                    live=flight.live,
                    free_from=min(flight.free_from, final + 1),
                )
            )
        return result
