"""The trajectory node's re-planning policy: when a flight is planned, from where, what is stale.

:class:`ReplanningPolicy` holds what the ``trajectory_planner`` node decides about its flights
apart from ROS (the node converts messages and parameters, the policy decides, the workers
of :mod:`pool` plan):

* **When.** A first plan once the sim rate is known (``rate_window`` wall seconds of state
  messages) and either a forecast has arrived or the aircraft has been seen for
  ``forecast_wait`` sim seconds - for a flight with a request, no plan, no job and no
  failure yet. A new forecast re-checks (CHECK) every flight with a request that has a plan
  or a failure; the worker re-plans it when the forecast makes it infeasible or clearly
  suboptimal (:func:`online.replan_reason`). An aircraft flying its plan farther than
  ``off_plan_distance`` from the planned track is re-planned (REPLAN) once, and again only
  after it was back within that distance. A plan that finished after its own start is
  re-planned at once. A CHECK or REPLAN of a flight without a plan of its request's target
  is a (cold) PLAN.
* **Which flights a forecast affects (automatic mode).** Every ``auto_period`` sim seconds,
  and at once after a new forecast or new flight plans, each en-route aircraft whose
  remaining route meets a forecast cell at the time it gets there is given a request to the
  first route waypoint beyond the last cell it meets (:func:`online.route_goal`), unless it
  has a request of another source or one to that waypoint already; at most ``max_flights``
  aircraft have requests.
* **Lead time** (sim seconds between the aircraft's last state and the plan's start, long
  enough for the solve to finish at the current sim rate):
  ``lead = min(max(lead_time, safety x rate x T_solve), max_lead)``, with ``rate`` the sim
  seconds per wall second over the last ``rate_memory`` wall seconds of state messages
  (1 until measured) and ``T_solve`` the median wall time of the last ``solve_memory``
  solves of the same kind (warm or cold; ``warm_solve_estimate`` / ``cold_solve_estimate``
  before any); a re-plan never starts before the plan it replaces (that plan is not flown
  before its start).
* **Start state.** Where the aircraft will be ``lead`` after its last state: on the plan it
  flies, when the plans are flown and the start falls within that plan; else straight on
  at its ground velocity, altitude, heading, airspeed and mass unchanged.
* **Stale.** An aircraft absent from the states for longer than ``forget_after`` is
  forgotten with its plan, unless it has a job or the standing request; one missing from a
  single message keeps its last state meanwhile (only when the node has a flight for it).
  A clock that jumps back starts a new epoch: outcomes of jobs dispatched in an earlier one
  are dropped. A failure becomes the flight's status (its last plan then published stale)
  unless the job was preempted, was an action goal for a flight without a plan, or was for
  another target than the plan flown.

The policy is not thread-safe: the node calls it under its lock. SI units and ENU; times
are absolute sim times [s] unless said to be wall seconds.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .forecast import CellTrack
from .guidance import PlanFollower
from .online import CHECK, PLAN, REPLAN, route_goal
from .planner import AircraftState, Plan, PlanStatus

COLD_SOLVE_ESTIMATE = 6.0  # wall seconds a cold plan may take (before one was measured)
WARM_SOLVE_ESTIMATE = 1.0  # wall seconds a warm re-plan may take (before one was measured)
# [s of sim time] a first plan waits for a forecast after the aircraft appears
FORECAST_WAIT = 10.0
# wall seconds of state messages that measure the sim rate before a first plan
RATE_WINDOW = 1.0
MAX_LEAD = 900.0  # [s] of sim time: a plan never starts further ahead
AUTO_PERIOD = 30.0  # [s of sim time] between route checks of the automatic mode


@dataclass(frozen=True)
class ReplanningSettings:
    """Fixed settings of the policy (the node's parameters are passed to each call).

    Attributes:
        cold_solve_estimate, warm_solve_estimate: solve time of a cold plan / a warm re-plan
            before one was measured [wall s].
        forecast_wait: a first plan waits this long for a forecast after the aircraft
            appears [sim s].
        rate_window: state messages over this long measure the sim rate before a first
            plan [wall s].
        rate_memory: the sim rate is measured over the state messages of this long [wall s].
        rate_span: a shorter span of state messages measures no rate (rate 1) [wall s].
        state_history: state messages kept for the sim rate.
        solve_memory: solve times kept per kind (warm, cold).
        safety: the lead is this many expected solve times.
        max_lead: a plan never starts further ahead [sim s].
        auto_period: time between route checks of the automatic mode [sim s].
    """

    cold_solve_estimate: float = COLD_SOLVE_ESTIMATE
    warm_solve_estimate: float = WARM_SOLVE_ESTIMATE
    forecast_wait: float = FORECAST_WAIT
    rate_window: float = RATE_WINDOW
    rate_memory: float = 10.0
    rate_span: float = 0.2
    state_history: int = 200
    solve_memory: int = 20
    safety: float = 1.5
    max_lead: float = MAX_LEAD
    auto_period: float = AUTO_PERIOD


@dataclass(frozen=True)
class Request:
    """What to plan: the aircraft, the goal (east, north[, altitude]) [m], and solver options.

    ``source`` is "standing" (parameters), "goal" (an action goal) or "auto" (a route that
    meets the weather; ``waypoint`` names the route waypoint it ends at).
    """

    callsign: str
    goal: tuple[float, ...]
    initial_modes: tuple[int, ...] = ()
    max_iterations: int = 0
    source: str = "standing"
    waypoint: str = ""

    def same_target(self, other: Request | None) -> bool:
        return other is not None and (other.callsign, other.goal) == (self.callsign, self.goal)


@dataclass
class Ownship:
    """An aircraft's last state: the planner's AircraftState at ``stamp`` [s], its ground velocity
    (east, north) [m/s] and the names of the route waypoints still to fly."""

    state: AircraftState
    stamp: float
    ground_velocity: np.ndarray
    route: tuple[str, ...] = ()


@dataclass
class FlightRecord:
    """What the policy knows of one aircraft the node plans for.

    Attributes:
        callsign: the aircraft.
        request: what is to be planned for it (None: nothing).
        request_of_plan: the request its current plan was made for.
        plan: the plan it flies (None before the first).
        plan_start_time: sim time that plan starts at [s].
        follower: the guidance that flies that plan.
        status: the status of its latest job and why.
        first_seen: sim time of its first state while it had a request [s].
        last_seen: sim time of its latest state [s].
        off_plan_since: sim time it was found off its plan, None while on it [s].
    """

    callsign: str
    request: Request | None = None
    request_of_plan: Request | None = None
    plan: Plan | None = None
    plan_start_time: float = 0.0
    follower: PlanFollower | None = None
    status: tuple[PlanStatus, str] = (PlanStatus.INVALID_INPUT, "waiting for the aircraft")
    first_seen: float | None = None
    last_seen: float | None = None
    off_plan_since: float | None = None


@dataclass(frozen=True)
class PlanStart:
    """Where and when a plan starts.

    Attributes:
        lead: time from the aircraft's last state to the plan's start [sim s].
        time: the plan's start [s].
        state: the aircraft at the start.
        elapsed: ``time`` minus the start of the plan it replaces (0 for a cold plan) [s].
    """

    lead: float
    time: float
    state: AircraftState
    elapsed: float


class ReplanningPolicy:
    """The re-planning policy of the trajectory node (see the module docstring).

    Args:
        settings: the policy's fixed settings.
    """

    def __init__(self, settings: ReplanningSettings = ReplanningSettings()) -> None:
        self.settings = settings
        #: clock resets so far; an outcome of an earlier epoch is stale
        self.epoch = 0
        self._states: deque[tuple[float, float]] = deque(maxlen=settings.state_history)
        self._solve_times: dict[bool, deque[float]] = {
            True: deque(maxlen=settings.solve_memory),
            False: deque(maxlen=settings.solve_memory),
        }
        self._next_auto_check = -math.inf

    # ------------------------------------------------------------------ measurements
    def note_states(self, wall: float, stamp: float) -> None:
        """A state message stamped ``stamp`` [sim s] arrived at ``wall`` [wall s, monotonic]."""
        self._states.append((wall, stamp))

    @property
    def rate_known(self) -> bool:
        """The state messages span ``rate_window`` wall seconds: the sim rate is measured."""
        return bool(self._states) and (
            self._states[-1][0] - self._states[0][0] >= self.settings.rate_window
        )

    def sim_rate(self) -> float:
        """Sim seconds per wall second over the last ``rate_memory`` wall seconds of state
        messages (1 when they span no more than ``rate_span``), >= 0."""
        if not self._states:
            return 1.0
        latest = self._states[-1][0]
        recent = [(w, s) for w, s in self._states if w >= latest - self.settings.rate_memory]
        if len(recent) >= 2 and recent[-1][0] - recent[0][0] > self.settings.rate_span:
            return max((recent[-1][1] - recent[0][1]) / (recent[-1][0] - recent[0][0]), 0.0)
        return 1.0

    def note_solve(self, warm: bool, solve_time: float) -> None:
        """A job that started warm (or cold) gave a plan in ``solve_time`` [wall s]."""
        self._solve_times[warm].append(solve_time)

    def expected_solve_time(self, warm: bool) -> float:
        """Median of the measured solve times of that kind, else its estimate [wall s]."""
        measured = self._solve_times[warm]
        if measured:
            return statistics.median(measured)
        return self.settings.warm_solve_estimate if warm else self.settings.cold_solve_estimate

    def clock_reset(self) -> None:
        """The clock went back: a new epoch, the sim rate measured anew, routes checked at once."""
        self.epoch += 1
        self._states.clear()
        self._next_auto_check = -math.inf

    def is_current(self, epoch: int) -> bool:
        """Whether a job dispatched in ``epoch`` is of this run (else its outcome is stale)."""
        return epoch == self.epoch

    # ------------------------------------------------------------------ when
    def first_plan_due(
        self,
        flight: FlightRecord,
        stamp: float,
        busy: bool,
        forecast_known: bool,
        rate_known: bool,
    ) -> bool:
        """Whether a flight seen at ``stamp`` [s] gets its first plan now; notes its first sight.

        Args:
            flight: a flight with a request, listed in the latest states.
            stamp: the states' time [s].
            busy: a job of the flight is queued or running.
            forecast_known: a forecast has arrived.
            rate_known: :attr:`rate_known` when the states arrived.
        """
        if flight.first_seen is None:
            flight.first_seen = stamp
        ready = rate_known and (
            forecast_known or stamp - flight.first_seen >= self.settings.forecast_wait
        )
        return (
            flight.plan is None
            and not busy
            and ready
            and flight.status[0] == PlanStatus.INVALID_INPUT
        )

    @staticmethod
    def forecast_rechecks(flights: Mapping[str, FlightRecord]) -> list[str]:
        """Callsigns (sorted) a new forecast re-checks: a request and a plan or a failure (a
        flight waiting for its first plan is started by the states)."""
        return sorted(
            f.callsign
            for f in flights.values()
            if f.request is not None
            and (f.plan is not None or f.status[0] != PlanStatus.INVALID_INPUT)
        )

    def auto_check_due(self, stamp: float, rate_known: bool) -> bool:
        """Whether the automatic mode checks the routes at ``stamp`` [s]; if so the next check is
        ``auto_period`` later."""
        if stamp >= self._next_auto_check and rate_known:
            self._next_auto_check = stamp + self.settings.auto_period
            return True
        return False

    def expedite_auto_check(self) -> None:
        """New forecast or flight plans: the routes are checked with the next states."""
        self._next_auto_check = -math.inf

    @staticmethod
    def auto_requests(
        ownships: Mapping[str, Ownship],
        routes: Mapping[str, Mapping[str, np.ndarray]],
        tracks: Sequence[CellTrack],
        flights: Mapping[str, FlightRecord],
        max_flights: int,
        vertical: bool,
    ) -> tuple[list[Request], list[str]]:
        """The automatic requests for the aircraft whose remaining route meets a forecast cell.

        Args:
            ownships: callsign -> last state (its ``route``: waypoint names still to fly).
            routes: callsign -> waypoint name -> (east, north, altitude) [m] (en-route flight
                plans).
            tracks: the forecast cells.
            flights: callsign -> the flights the node has.
            max_flights: most aircraft with a request.
            vertical: goals with altitude (plans of the 3D model).

        Returns:
            (new requests, by callsign; callsigns refused because ``max_flights`` aircraft
            already have requests).
        """
        requests: list[Request] = []
        refused: list[str] = []
        if not tracks:
            return requests, refused
        known = set(flights)
        for callsign in sorted(ownships):
            ownship, waypoints = ownships[callsign], routes.get(callsign)
            flight = flights.get(callsign)
            request = flight.request if flight is not None else None
            if (
                not waypoints
                or not ownship.route
                or (request is not None and request.source != "auto")
            ):
                continue
            remaining = [(name, waypoints[name]) for name in ownship.route if name in waypoints]
            found = route_goal(
                ownship.state.position,
                float(np.hypot(*ownship.ground_velocity)),
                ownship.stamp,
                remaining,
                tracks,
            )
            if found is None or (request is not None and request.waypoint == found[0]):
                continue
            if flight is None and len(known) >= max_flights:
                refused.append(callsign)
                continue
            name, position = found
            goal = (float(position[0]), float(position[1])) + (
                (float(position[2]),) if vertical else ()
            )
            requests.append(Request(callsign, goal, source="auto", waypoint=name))
            known.add(callsign)
        return requests, refused

    @staticmethod
    def off_plan(
        flight: FlightRecord, ownship: Ownship, off_plan_distance: float, flying: bool
    ) -> float | None:
        """The cross-track distance [m] when an aircraft flying its plan has just gone farther
        than ``off_plan_distance`` [m] from it (a re-plan is due), else None.

        Only while the plans are flown (``flying``) and the state's time is within the plan;
        notes ``off_plan_since``, cleared when the aircraft is back within the distance.
        """
        follower = flight.follower
        if (
            follower is None
            or not flying
            or not follower.start_time <= ownship.stamp <= follower.end_time
        ):
            return None
        distance = abs(follower.locate(ownship.state.position).cross_track)
        if distance > off_plan_distance:
            if flight.off_plan_since is None:
                flight.off_plan_since = ownship.stamp
                return distance
        else:
            flight.off_plan_since = None
        return None

    @staticmethod
    def lateness(now: float, start_time: float) -> float:
        """How long after its start a plan was finished [s]; a re-plan is due when > 0."""
        return now - start_time

    @staticmethod
    def has_plan_for(flight: FlightRecord | None, request: Request) -> bool:
        """Whether the flight flies a valid plan of ``request``'s target (a re-plan starts warm
        from it)."""
        return (
            flight is not None
            and flight.plan is not None
            and flight.plan.ok
            and request.same_target(flight.request_of_plan)
        )

    @staticmethod
    def job_kind(kind: str, has_plan: bool) -> str:
        """PLAN, REPLAN or CHECK as dispatched: a CHECK or REPLAN without a plan is a PLAN."""
        if kind in (CHECK, REPLAN) and not has_plan:
            return PLAN
        return kind

    # ------------------------------------------------------------------ from where
    def lead(self, warm: bool, lead_time: float) -> float:
        """Sim seconds a plan starts ahead of the last state: the expected solve time at the
        current sim rate, at least ``lead_time`` [sim s], at most ``max_lead``."""
        expected = self.expected_solve_time(warm)
        return float(
            min(
                max(lead_time, self.settings.safety * self.sim_rate() * expected),
                self.settings.max_lead,
            )
        )

    def start(
        self,
        ownship: Ownship,
        lead_time: float,
        replaces: float | None,
        follower: PlanFollower | None,
        flying: bool,
    ) -> PlanStart:
        """Where and when a plan of the aircraft starts.

        Args:
            ownship: its last state.
            lead_time: the shortest lead [sim s].
            replaces: start of the plan this one replaces (it starts warm from it) [s], or
                None (a cold plan).
            follower: the guidance of the plan it flies, if any.
            flying: the plans are flown (guidance commands the aircraft).
        """
        lead = max(
            self.lead(replaces is not None, lead_time),
            replaces - ownship.stamp if replaces is not None else 0.0,
        )
        start_time = ownship.stamp + lead
        return PlanStart(
            lead,
            start_time,
            self.start_state(ownship, lead, follower, flying),
            start_time - replaces if replaces is not None else 0.0,
        )

    @staticmethod
    def start_state(
        ownship: Ownship, lead: float, follower: PlanFollower | None, flying: bool
    ) -> AircraftState:
        """Where the aircraft will be ``lead`` [s] after its last state: on the plan it flies
        (when ``flying`` and the time is within that plan), or straight on at its ground
        velocity."""
        start = ownship.stamp + lead
        if follower is not None and follower.start_time <= start <= follower.end_time and flying:
            position, heading, airspeed = follower.state_at(start)
            return replace(ownship.state, position=position, heading=heading, airspeed=airspeed)
        position = ownship.state.position.copy()
        position[:2] += lead * ownship.ground_velocity
        return replace(ownship.state, position=position)

    # ------------------------------------------------------------------ stale
    @staticmethod
    def note_seen(
        flights: Mapping[str, FlightRecord], listed: Collection[str], stamp: float
    ) -> None:
        """The flights listed in a states message stamped ``stamp`` [s] were seen then."""
        for callsign, flight in flights.items():
            if callsign in listed:
                flight.last_seen = stamp

    @staticmethod
    def absent_too_long(
        flights: Mapping[str, FlightRecord],
        stamp: float,
        forget_after: float,
        jobs: Mapping[str, int],
    ) -> list[str]:
        """Callsigns to forget at ``stamp`` [s]: last seen more than ``forget_after`` [s] before,
        no job queued or running (``jobs``: callsign -> count), not the standing request's."""
        return [
            c
            for c, f in flights.items()
            if f.last_seen is not None
            and stamp - f.last_seen > forget_after
            and not jobs.get(c)
            and (f.request is None or f.request.source != "standing")
        ]

    @staticmethod
    def kept_states(
        previous: Mapping[str, Ownship], flights: Collection[str], listed: Collection[str]
    ) -> dict[str, Ownship]:
        """Last states kept for flights a states message does not list (one partial message must
        not stop their planning); every other aircraft's state is replaced or dropped."""
        return {c: previous[c] for c in flights if c in previous and c not in listed}

    @staticmethod
    def failure_applies(
        status: PlanStatus, request: Request | None, flown: Request | None
    ) -> bool:
        """Whether a failed job's status becomes the flight's (its last plan then published
        stale): not when preempted, nor for an action goal of a flight without a plan, nor
        for another target than the plan flown (``flown``: the request of that plan)."""
        goal_without_plan = request is not None and request.source == "goal" and flown is None
        return not (
            status == PlanStatus.PREEMPTED
            or goal_without_plan
            or (flown is not None and request is not None and not request.same_target(flown))
        )
