"""Receding-horizon runway management: the core of the ``runway_manager`` node (no ROS).

The thesis solves chapter 5 once, offline, for arrivals that have not entered yet. Here it
is re-solved while the traffic flies: every solve starts from what surveillance says about
the aircraft in the airspace and from the known flight plans of those still to come.

Who is planned.

* **Live** arrivals (in the airspace): their current edge, the distance flown along it,
  their speed and, while holding, the time they will leave the holding stack
  (``ArrivalTracker``). Everything they have passed is history.
* **Future** arrivals: the known flight plans (callsign, type, entry fix, expected entry
  time; in the node, from ``/flight_plans``) of aircraft not yet seen, entering within
  ``planning_horizon``. A flight plan whose entry time passed more than ``missing_grace``
  ago without the aircraft showing up is dropped and counted as missing.
* Aircraft reported LANDED, or absent from the state stream for longer than
  ``absent_timeout`` of the stream's time, are done. One empty or partial states message
  therefore changes nothing: an arrival missing from it is planned from its last
  observation until it is listed again or the timeout passes; one that is listed again
  after the timeout enters anew.

Decisions and fixed times. Along its path entry fix = p_0, ..., p_m = runway node, an
aircraft has one decision per edge k = (p_k, p_k+1): the holds flown at p_k before the
edge and the speed on it (the final edge's decision includes the runway, which picks that
edge). Decision k is **frozen** when the aircraft is due at p_k within ``freeze_horizon``
of now, or has passed p_k already; frozen decisions are never re-planned nor commanded.
The time at the end of a frozen edge is then fixed:

* on the edge being flown: the state's time + remaining hold + remaining distance / current speed
  (the state's own speed, not a nominal one);
* on a frozen edge not yet started: the time at its start + the last feasible plan's holds
  x holding time + length / its speed (the controls the aircraft was given; the
  simulator's defaults - no holds, nominal speed, the default runway - when it never got
  any, e.g. when the node started late);
* passed nodes keep the crossing times the tracker estimated (entry fix: the entry time).

A fixed time enters the landing problems as a window [t, t + ``fixed_time_tolerance``],
so that rounding cannot make a schedule infeasible, with the holds already decided; the
first free decision of each aircraft starts from the last fixed time, and everything
after it is optimised as in ``schedule`` (Problem 5.7 at the merge fixes, Problem 5.8 at
the runways for each switch time). Aircraft keep the first-come-first-served order of
their nominal times at every node, the order every earlier plan used, so the previous
plan stays feasible when the aircraft fly it (recursive feasibility). When it cannot be
met (aircraft off their plans) the order of expected times is tried; when aircraft with
fixed times are themselves too close to each other (uncommanded traffic after a late
start) no separation is required between two fixed aircraft, the others are planned
around them and the plan's message names the shortfalls. Only then is the instance
infeasible. Two fixed crossings of a merge fix are never spaced against each other.

Configurations. The configuration in use comes from the committed switches: a switch
time t_s is committed (frozen) once it is within ``freeze_horizon`` of now, and stays
fixed. Arrivals that enter before a switch time land on the configuration before it
(section 5.3); after a committed switch the aircraft that entered before it still land on
the old runways. While no switch is committed, Stage 1 runs on the latest wind forecast
for the configuration in use, looking for lambda from the time it came into use (so that
the window does not slide along with now), and Stage 2 sweeps the switch time over the
window's 1-minute grid (t_s >= now).

Commands (``commands_for``): the non-frozen decisions of a feasible plan that differ from
what the aircraft was last told - RUNWAY, then HOLD at a node, then SPEED on the edge
leaving a node (SPEED's node is the edge's start node). A HOLD at the entry fix of an
aircraft that has not entered yet adds to the holds it was given (the simulator counts
holds commanded at the node where an aircraft is, and an announced arrival is at its
entry fix), so later plans never give it fewer entry-fix holds than it was told
(``CommandLedger.entry_holds``) and the increment is sent.
"""

from __future__ import annotations

import enum
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from atm_common.airspace import AirspaceGraph, ArrivalSpec, WakeCategory
from atm_common.text import bounded
from atm_common.wind import WindModel

from .arrival_times import ArrivalTimeSet, edge_speed
from .exact import earliest_schedule, first_come_first_served_runways, solve_fixed_order
from .landing_problem import LandingOrder, LandingProblem, LandingSchedule, SolveStatus
from .milp import solve_milp
from .schedule import Stage2Settings, nominal_speed, nominal_times, runway_nodes_of
from .separation import separation_matrix
from .wind_feasibility import WindLimits, plan_from_wind_model

#: Characters of a callsign kept in a refusal's message.
CALLSIGN_ECHO = 32
#: Speed changes smaller than this are not commanded [m/s].
SPEED_COMMAND_RESOLUTION = 1e-3


class ScheduleStatus(enum.IntEnum):
    """Outcome of a planning cycle; values equal atm_msgs/RunwaySchedule's status constants."""

    OK = 0
    NO_FEASIBLE_CONFIGURATION = 1
    INFEASIBLE_ARRIVALS = 2
    SOLVER_FAILED = 3
    INVALID_INPUT = 4
    FEASIBLE = 5  # a valid schedule, the best the solver found within its time limit


#: Outcomes with a schedule to fly.
SCHEDULED = (ScheduleStatus.OK, ScheduleStatus.FEASIBLE)


class InvalidInput(ValueError):
    """An input that cannot be planned on (non-finite value, edge off the graph, ...), with the
    reason."""


# --------------------------------------------------------------------------- surveillance
@dataclass(frozen=True)
class ArrivalObservation:
    """One arrival as the state stream reports it (SI, ENU; mirrors atm_msgs/AircraftState).

    Attributes:
        callsign, icao_type: identification.
        wake_category: WakeCategory value.
        entry_time: time it crossed its entry fix [s].
        edge_from, edge_to: current edge.
        edge_progress: distance flown along it [m].
        speed: true airspeed [m/s]; while holding, the speed it will fly the edge at.
        heading: ENU yaw [rad].
        turn_rate: [rad/s] (the holding pattern's rate while holding).
        holding: flying holding patterns at ``edge_from``.
        holds_remaining: patterns still to fly there, the current one included.
        route_ahead: remaining nodes, ``edge_to`` first, runway node last.
        runway: assigned runway designator.
        landed: reported LANDED (published once, then removed).
    """

    callsign: str
    wake_category: int
    icao_type: str
    entry_time: float
    edge_from: str
    edge_to: str
    edge_progress: float
    speed: float
    heading: float
    turn_rate: float
    holding: bool
    holds_remaining: int
    route_ahead: tuple[str, ...]
    runway: str
    landed: bool = False


@dataclass
class ArrivalTrack:
    """What is known about one live arrival.

    Attributes:
        observation: the latest observation.
        time: its time stamp [s].
        node_times: node -> time it crossed (or, for the end of the current edge, is
            predicted to cross) that node [s].
        holds_flown: node -> holding patterns flown (or being flown) there.
        edge_speeds: (start, end) -> speed last seen on that edge [m/s].
        hold_end: time it leaves ``edge_from`` when holding now, else None [s].
    """

    observation: ArrivalObservation
    time: float
    node_times: dict[str, float] = field(default_factory=dict)
    holds_flown: dict[str, int] = field(default_factory=dict)
    edge_speeds: dict[tuple[str, str], float] = field(default_factory=dict)
    hold_end: float | None = None


@dataclass(frozen=True)
class TrackerUpdate:
    """What one state message changed: callsigns that entered, landed, or left the stream.

    ``vanished`` lists the arrivals absent for longer than the tracker's ``absent_timeout``
    (not those merely missing from this one message).
    """

    entered: tuple[str, ...]
    landed: tuple[str, ...]
    vanished: tuple[str, ...]


#: Default time an arrival may be absent from the state stream before it is done [s].
ABSENT_TIMEOUT = 60.0


class ArrivalTracker:
    """Live arrivals from the state stream: positions on the graph, crossing times, hold ends.

    Crossing times of passed nodes are estimated from the last observation on the edge
    before them (time + remaining distance / speed: exact at constant speed); the entry
    fix's is the entry time. For an aircraft holding at a node, the end of its holds
    follows from that crossing time and the patterns remaining: the only whole number H of
    patterns with crossing + H t_hp inside (now + (k - 1) t_hp, now + k t_hp], k the
    patterns reported remaining. When the crossing time is unknown (the node started while
    the aircraft was already holding there) the phase of the circular pattern is read off
    the heading: a pattern starts along the outbound edge and turns at ``turn_rate``.

    An arrival missing from a message keeps its track (its last observation) until it has
    been absent for ``absent_timeout`` of the stream's time; then it is done (``gone``,
    with the time it was last seen). Listed again later, it enters anew.

    Args:
        graph: the airspace graph.
        holding_time: duration of one holding pattern t_hp [s].
        absent_timeout: how long an arrival may be absent from the stream [s], >= 0.
    """

    def __init__(
        self, graph: AirspaceGraph, holding_time: float, absent_timeout: float = ABSENT_TIMEOUT
    ) -> None:
        if not math.isfinite(absent_timeout) or absent_timeout < 0:
            raise ValueError(f"absent_timeout must be finite and >= 0, got {absent_timeout}")
        self.graph = graph
        self.holding_time = float(holding_time)
        self.absent_timeout = float(absent_timeout)
        self.tracks: dict[str, ArrivalTrack] = {}
        self.landed: dict[str, float] = {}
        self.gone: dict[str, float] = {}
        self.stamp: float | None = None
        self.messages = 0

    @property
    def absent(self) -> tuple[str, ...]:
        """Tracked arrivals the latest message did not list (kept until the timeout)."""
        return tuple(
            c for c, t in self.tracks.items() if self.stamp is not None and t.time < self.stamp
        )

    def validate(self, stamp: float, observations: Sequence[ArrivalObservation]) -> None:
        """Raise InvalidInput naming the first arrival that cannot be planned on."""
        if not math.isfinite(stamp):
            raise InvalidInput("aircraft states: the time stamp is not finite")
        seen: set[str] = set()
        for obs in observations:
            name = bounded(obs.callsign, CALLSIGN_ECHO) or "<no callsign>"
            if not obs.callsign or obs.callsign in seen:
                raise InvalidInput(f"aircraft states: {name} is missing or listed twice")
            seen.add(obs.callsign)
            for label, value in (
                ("entry_time", obs.entry_time),
                ("edge_progress", obs.edge_progress),
                ("true_airspeed", obs.speed),
                ("heading", obs.heading),
                ("turn_rate", obs.turn_rate),
            ):
                if not math.isfinite(value):
                    raise InvalidInput(
                        f"aircraft states: {name} has a non-finite {label} ({value})"
                    )
            if obs.wake_category not in {int(c) for c in WakeCategory}:
                raise InvalidInput(
                    f"aircraft states: {name} has unknown wake category {obs.wake_category}"
                )
            edge = self.graph.edges.get((obs.edge_from, obs.edge_to))
            if edge is None:
                raise InvalidInput(
                    f"aircraft states: {name} flies {obs.edge_from!r}->{obs.edge_to!r}, "
                    "which is not an edge of the airspace graph"
                )
            if obs.landed:
                continue
            if not -1e-6 <= obs.edge_progress <= edge.length + 1.0:
                raise InvalidInput(
                    f"aircraft states: {name} is {obs.edge_progress:.1f} m along an edge of "
                    f"{edge.length:.1f} m"
                )
            if obs.speed <= 0:
                raise InvalidInput(f"aircraft states: {name} has airspeed {obs.speed:.2f} m/s")
            if (
                not obs.route_ahead
                or obs.route_ahead[0] != obs.edge_to
                or not self.graph.is_route(list(obs.route_ahead))
            ):
                raise InvalidInput(
                    f"aircraft states: {name}'s route {list(obs.route_ahead)} does not continue "
                    "its "
                    f"edge to a runway node"
                )
            if obs.holding and obs.holds_remaining < 1:
                raise InvalidInput(f"aircraft states: {name} is holding with no pattern remaining")

    def update(self, stamp: float, observations: Sequence[ArrivalObservation]) -> TrackerUpdate:
        """Take one state message (all arrivals it lists); raises InvalidInput and changes nothing
        on bad data."""
        self.validate(stamp, observations)
        entered, landed = [], []
        listed = set()
        for obs in observations:
            listed.add(obs.callsign)
            if obs.landed:
                if obs.callsign not in self.landed:
                    self.landed[obs.callsign] = stamp
                    landed.append(obs.callsign)
                self.tracks.pop(obs.callsign, None)
                continue
            if obs.callsign in self.landed:
                continue
            self.gone.pop(obs.callsign, None)
            track = self.tracks.get(obs.callsign)
            if track is None:
                track = self.tracks[obs.callsign] = ArrivalTrack(obs, stamp)
                entered.append(obs.callsign)
            self._advance(track, obs, stamp)
        self.stamp = stamp if self.stamp is None else max(self.stamp, stamp)
        vanished = [
            c
            for c, t in self.tracks.items()
            if c not in listed and self.stamp - t.time > self.absent_timeout
        ]
        for callsign in vanished:
            self.gone[callsign] = self.tracks.pop(callsign).time
        self.messages += 1
        return TrackerUpdate(tuple(entered), tuple(landed), tuple(vanished))

    def _advance(self, track: ArrivalTrack, obs: ArrivalObservation, stamp: float) -> None:
        start, end = obs.edge_from, obs.edge_to
        length = self.graph.edges[(start, end)].length
        if start in self.graph.entry_nodes:
            track.node_times.setdefault(start, obs.entry_time)
        if obs.holding:
            track.hold_end = self._hold_end(track, obs, stamp)
        else:
            track.hold_end = None
            if start not in track.node_times:
                track.node_times[start] = stamp - obs.edge_progress / obs.speed
            track.node_times[end] = stamp + (length - obs.edge_progress) / obs.speed
            track.edge_speeds[(start, end)] = obs.speed
        track.observation, track.time = obs, stamp

    def _hold_end(self, track: ArrivalTrack, obs: ArrivalObservation, stamp: float) -> float:
        t_hp = self.holding_time
        remaining_patterns = int(obs.holds_remaining)
        crossing = track.node_times.get(obs.edge_from)
        if crossing is not None and crossing <= stamp + 1e-6:
            total = int(math.floor(remaining_patterns + (stamp - crossing) / t_hp + 1e-6))
            if total >= remaining_patterns:
                track.holds_flown[obs.edge_from] = total
                return crossing + total * t_hp
        start, end = self.graph.positions[obs.edge_from], self.graph.positions[obs.edge_to]
        outbound = math.atan2(end[1] - start[1], end[0] - start[0])
        rate = abs(obs.turn_rate) if abs(obs.turn_rate) > 0 else 2 * math.pi / t_hp
        elapsed = ((outbound - obs.heading) % (2 * math.pi)) / rate
        remaining = (remaining_patterns - 1) * t_hp + (t_hp - elapsed if elapsed > 1e-6 else t_hp)
        track.node_times.setdefault(obs.edge_from, stamp - elapsed)
        track.holds_flown[obs.edge_from] = max(
            track.holds_flown.get(obs.edge_from, 0), remaining_patterns
        )
        return stamp + remaining

    def copy(self) -> ArrivalTracker:
        """An independent copy (a planning cycle works on one while new states keep arriving)."""
        other = ArrivalTracker(self.graph, self.holding_time, self.absent_timeout)
        other.tracks = {
            c: ArrivalTrack(
                t.observation,
                t.time,
                dict(t.node_times),
                dict(t.holds_flown),
                dict(t.edge_speeds),
                t.hold_end,
            )
            for c, t in self.tracks.items()
        }
        other.landed, other.gone = dict(self.landed), dict(self.gone)
        other.stamp, other.messages = self.stamp, self.messages
        return other

    def seen(self, callsign: str) -> bool:
        return callsign in self.tracks or callsign in self.landed or callsign in self.gone


# --------------------------------------------------------------------------- commands
@dataclass(frozen=True)
class ArrivalCommand:
    """One instruction for the simulator (an atm_msgs/AircraftCommand of type SPEED, HOLD or
    RUNWAY).

    Attributes:
        callsign: the aircraft.
        kind: "SPEED", "HOLD" or "RUNWAY".
        node: node it applies at (SPEED: start of the edge; HOLD: the holding node).
        airspeed: [m/s] (SPEED).
        holds: patterns to add at the node (HOLD).
        runway: designator (RUNWAY).
    """

    callsign: str
    kind: str
    node: str = ""
    airspeed: float = 0.0
    holds: int = 0
    runway: str = ""


class CommandLedger:
    """What every aircraft has been told so far (the simulator's defaults until told otherwise).

    Args:
        default_runway: the runway every arrival lands on unless told otherwise.
    """

    def __init__(self, default_runway: str) -> None:
        self.default_runway = default_runway
        self.runways: dict[str, str] = {}
        self.holds: dict[tuple[str, str], int] = {}
        self.speeds: dict[tuple[str, str], float] = {}
        self.sent = 0

    def runway(self, callsign: str, observed: str | None = None) -> str:
        return self.runways.get(callsign) or observed or self.default_runway

    def holds_at(self, callsign: str, node: str) -> int:
        return self.holds.get((callsign, node), 0)

    def speed_at(self, callsign: str, node: str) -> float | None:
        return self.speeds.get((callsign, node))

    def entry_holds(self, callsign: str, entry_node: str) -> int:
        """Holds already given at the entry fix (commands there add up before entry)."""
        return self.holds_at(callsign, entry_node)

    def record(self, command: ArrivalCommand, total_holds: int | None = None) -> None:
        self.sent += 1
        if command.kind == "RUNWAY":
            self.runways[command.callsign] = command.runway
        elif command.kind == "HOLD":
            self.holds[(command.callsign, command.node)] = (
                command.holds if total_holds is None else total_holds
            )
        elif command.kind == "SPEED":
            self.speeds[(command.callsign, command.node)] = command.airspeed


# --------------------------------------------------------------------------- plans
@dataclass(frozen=True)
class RecedingHorizonSettings:
    """How the runway manager plans (SI).

    Attributes:
        freeze_horizon: decisions due within this time of now stay fixed [s].
        planning_horizon: arrivals entering within this time, and the Stage-1 horizon [s].
        wind_limits: Stage-1 thresholds, lambda_w, delta_w and the switch-time grid step.
        stage2: Stage-2 settings (control limits with the scenario's holding time, spacing,
            hold penalty, solver, runway assignment "optimal" or "earliest").
        fixed_time_tolerance: width of the window of a fixed time [s].
        missing_grace: a flight plan whose entry time is this far behind the state stream
            without the aircraft in it is dropped [s].
    """

    freeze_horizon: float = 180.0
    planning_horizon: float = 7200.0
    wind_limits: WindLimits = WindLimits()
    stage2: Stage2Settings = Stage2Settings()
    fixed_time_tolerance: float = 0.25
    missing_grace: float = 30.0

    def __post_init__(self) -> None:
        if self.freeze_horizon < 0 or self.planning_horizon <= 0 or self.fixed_time_tolerance < 0:
            raise ValueError(
                "freeze_horizon and fixed_time_tolerance must be >= 0, planning_horizon > 0"
            )
        if self.stage2.runway_lanes != "designator" or self.stage2.runway_assignment not in (
            "optimal",
            "earliest",
        ):
            raise ValueError(
                "the runway manager plans each runway as a lane, assignment 'optimal' or "
                "'earliest'"
            )
        if self.stage2.position_shift is not None:
            raise ValueError(
                "the runway manager keeps first-come-first-served order (position_shift None)"
            )


@dataclass(frozen=True)
class ScheduledFlight:
    """One aircraft's plan (the atm_msgs/ScheduledArrival content).

    Attributes:
        callsign, wake_category, entry_node, entry_time: identification [s].
        route: nodes from the entry fix to the runway node.
        runway: landing runway designator.
        node_times: time at each node of ``route`` [s] (passed nodes: estimated crossings).
        holds: holding patterns at each node of ``route`` (last entry 0).
        edge_speeds: speed on each edge of ``route`` [m/s].
        landing_time, nominal_landing_time, delay: [s]; delay = landing - nominal.
        frozen: the landing is fixed (its final-edge decision is inside the freeze horizon).
        live: in the airspace at planning time.
        free_from: index of its first re-planned decision (edge index; len(route) - 1 when frozen).
    """

    callsign: str
    wake_category: int
    entry_node: str
    entry_time: float
    route: tuple[str, ...]
    runway: str
    node_times: tuple[float, ...]
    holds: tuple[int, ...]
    edge_speeds: tuple[float, ...]
    landing_time: float
    nominal_landing_time: float
    delay: float
    frozen: bool
    live: bool
    free_from: int


@dataclass(frozen=True)
class RunwayPlan:
    """The result of one planning cycle.

    Attributes:
        status, message: OK; FEASIBLE (the best schedule the solver found in its time limit); or
            what went wrong.
        time: planning time [s].
        current_configuration: runways in use for aircraft entering now.
        next_configuration: runways after the planned switch, () when none is planned.
        switch_time: planned switch time [s], or None.
        switch_window: Stage-1 window (start, end) [s], or None.
        switch_committed: the switch time is inside the freeze horizon (fixed).
        flights: every planned aircraft, by landing time (empty unless OK).
        switch_times, switch_costs: candidate t_s and J(t_s) [s-equivalent] (inf: infeasible).
        cost: sum of delays + hold penalty x holds of all flights [s-equivalent].
        cost_bound, optimality_gap: a proven lower bound on ``cost`` and the relative gap
            (cost - bound) / |cost| of the chosen switch's Problem 5.8 (``cost`` and 0 when OK).
        total_delay: sum of delays [s] (signed, the thesis's objective).
        total_holds: holding patterns of all flights.
        solve_time: wall-clock time of the cycle [s].
        live_count, future_count, frozen_count, missing: aircraft counts.
    """

    status: ScheduleStatus
    message: str
    time: float
    current_configuration: tuple[str, ...] = ()
    next_configuration: tuple[str, ...] = ()
    switch_time: float | None = None
    switch_window: tuple[float, float] | None = None
    switch_committed: bool = False
    flights: tuple[ScheduledFlight, ...] = ()
    switch_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    switch_costs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cost: float = math.inf
    total_delay: float = 0.0
    total_holds: int = 0
    solve_time: float = 0.0
    live_count: int = 0
    future_count: int = 0
    frozen_count: int = 0
    missing: tuple[str, ...] = ()
    cost_bound: float = math.nan
    optimality_gap: float = 0.0

    @property
    def ok(self) -> bool:
        """A schedule to fly: OK (proven optimal for the switch chosen) or FEASIBLE (best within
        the time limit)."""
        return self.status in SCHEDULED


class PlanningError(Exception):
    """A planning cycle that cannot produce a schedule, with its status."""

    def __init__(self, status: ScheduleStatus, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass
class _Flight:
    """Planning state of one aircraft: its paths, its fixed prefix and, after solving, its times.

    ``times`` holds t_0..t_j of the fixed prefix (j = ``free_from``), ``holds`` and
    ``speeds`` the decisions of its frozen edges 0..j-1; solving appends the rest.
    """

    spec: ArrivalSpec
    shared: tuple[str, ...]
    runway_node_of: dict[tuple[str, ...], str]
    live: bool
    entered: bool
    times: list[float]
    holds: list[int]
    speeds: list[float]
    free_from: int
    runway: str | None = None
    runway_node: str | None = None
    min_entry_holds: int = 0

    @property
    def final_index(self) -> int:
        return len(self.shared) - 1

    @property
    def frozen(self) -> bool:
        return self.free_from > self.final_index


def configuration_at(
    switches: Sequence[tuple[float, tuple[str, ...]]], time: float
) -> tuple[str, ...]:
    """The configuration for an aircraft entering at ``time``: the last switch at or before it."""
    chosen = switches[0][1]
    for switch_time, configuration in switches:
        if switch_time <= time:
            chosen = configuration
    return chosen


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
        sent."""
        if not plan.ok:
            return []
        commands: list[ArrivalCommand] = []
        for flight in plan.flights:
            entered = flight.live or flight.entry_time <= plan.time
            final = len(flight.route) - 2
            if flight.free_from <= final and flight.runway != self.ledger.runway(flight.callsign):
                command = ArrivalCommand(flight.callsign, "RUNWAY", runway=flight.runway)
                self.ledger.record(command)
                commands.append(command)
            for k in range(flight.free_from, final + 1):
                node = flight.route[k]
                wanted, given = int(flight.holds[k]), self.ledger.holds_at(flight.callsign, node)
                if wanted != given:
                    if k == 0 and not entered:
                        # adds to the holds of an aircraft waiting at its entry fix
                        if wanted > given:
                            command = ArrivalCommand(
                                flight.callsign, "HOLD", node=node, holds=wanted - given
                            )
                            self.ledger.record(command, total_holds=wanted)
                            commands.append(command)
                    else:
                        command = ArrivalCommand(flight.callsign, "HOLD", node=node, holds=wanted)
                        self.ledger.record(command)
                        commands.append(command)
            for k in range(flight.free_from, final + 1):
                node, speed = flight.route[k], float(flight.edge_speeds[k])
                given_speed = self.ledger.speed_at(flight.callsign, node)
                if given_speed is None:
                    spec = self._spec(flight.callsign, flight)
                    given_speed = nominal_speed(self.graph, spec, node, flight.route[k + 1])
                if abs(speed - given_speed) > SPEED_COMMAND_RESOLUTION:
                    command = ArrivalCommand(flight.callsign, "SPEED", node=node, airspeed=speed)
                    self.ledger.record(command)
                    commands.append(command)
        return commands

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
        candidates = [float(t) for t in stage1.switch_times if t >= now - 1e-9]
        if candidates:
            return in_use, stage1.next, candidates, stage1.switch_window, False, ""
        return (
            in_use,
            stage1.next,
            [upcoming_grid],
            stage1.switch_window,
            False,
            f"switch overdue: the window closed at {stage1.switch_window[1]:.0f} s",
        )

    # ------------------------------------------------------------------ flights
    def _path(self, entry: str, configuration: tuple[str, ...]) -> tuple[str, ...]:
        key = (entry, configuration)
        if key not in self._paths:
            found = [
                self.graph.shortest_route(entry, node)
                for node in runway_nodes_of(self.graph, configuration)
            ]
            found = [p for p in found if p is not None]
            if not found:
                raise PlanningError(
                    ScheduleStatus.INVALID_INPUT,
                    f"no path from entry fix {entry} to the runways {list(configuration)}",
                )
            path = tuple(min(found, key=self.graph.route_length))
            if len(path) < 2:
                raise PlanningError(
                    ScheduleStatus.INVALID_INPUT, f"entry fix {entry} is a runway node"
                )
            self._paths[key] = path
        return self._paths[key]

    def _spec(self, callsign: str, flight: ScheduledFlight | None = None) -> ArrivalSpec:
        spec = self.flight_plans.get(callsign)
        if spec is not None:
            return spec
        assert flight is not None
        return ArrivalSpec(
            callsign, WakeCategory(flight.wake_category), "", flight.entry_node, flight.entry_time
        )

    def _routes(
        self, spec: ArrivalSpec, configurations: Sequence[tuple[str, ...]]
    ) -> tuple[tuple[str, ...], dict[tuple[str, ...], str]]:
        paths = {c: self._path(spec.entry_node, c) for c in configurations}
        shared = {p[:-1] for p in paths.values()}
        if len(shared) != 1:
            raise PlanningError(
                ScheduleStatus.INVALID_INPUT,
                f"{spec.callsign}: the paths to the configurations must share all but the last "
                "edge "
                f"({sorted(paths.values())})",
            )
        return shared.pop(), {c: p[-1] for c, p in paths.items()}

    def _frozen_decision(self, flight: _Flight, k: int, node: str, end: str) -> tuple[int, float]:
        """(holds, speed) of a frozen, not yet started edge: the last plan's, else what the
        aircraft was told."""
        callsign = flight.spec.callsign
        previous = self.previous.get(callsign)
        if (
            previous is not None
            and k < len(previous.route) - 1
            and previous.route[k] == node
            and previous.route[k + 1] == end
        ):
            return int(previous.holds[k]), float(previous.edge_speeds[k])
        speed = self.ledger.speed_at(callsign, node)
        return self.ledger.holds_at(callsign, node), speed if speed is not None else nominal_speed(
            self.graph, flight.spec, node, end
        )

    def _frozen_runway(self, flight: _Flight, observed: str | None) -> str:
        previous = self.previous.get(flight.spec.callsign)
        if previous is not None and previous.route[:-1] == flight.shared:
            return previous.runway
        return observed or self.ledger.runway(flight.spec.callsign)

    def _extend_frozen(self, flight: _Flight, now: float, observed_runway: str | None) -> None:
        """Fix every decision due within the freeze horizon, from ``free_from`` on."""
        horizon = now + self.settings.freeze_horizon
        t_hp = self.settings.stage2.control.holding_time
        final = flight.final_index
        while flight.free_from <= final and flight.times[flight.free_from] <= horizon:
            k = flight.free_from
            node = flight.shared[k]
            if k == final:
                runway = self._frozen_runway(flight, observed_runway)
                end = self.graph.runway_node_of(runway)
                if end is None or (node, end) not in self.graph.edges:
                    raise PlanningError(
                        ScheduleStatus.INVALID_INPUT,
                        f"{flight.spec.callsign}: frozen runway {runway} cannot be reached from "
                        f"{node}",
                    )
                flight.runway, flight.runway_node = runway, end
            else:
                end = flight.shared[k + 1]
            holds, speed = self._frozen_decision(flight, k, node, end)
            flight.holds.append(holds)
            flight.speeds.append(speed)
            flight.times.append(
                flight.times[k] + holds * t_hp + self.graph.edges[(node, end)].length / speed
            )
            flight.free_from += 1

    def _flights(
        self, now: float, tracker: ArrivalTracker, configurations: Sequence[tuple[str, ...]]
    ) -> tuple[list[_Flight], list[str]]:
        flights: list[_Flight] = []
        for track in tracker.tracks.values():
            flights.append(self._live_flight(now, track, configurations))
        stream_time = tracker.stamp if tracker.stamp is not None else now
        missing = []
        for spec in self.arrivals:
            if spec.entry_time > now + self.settings.planning_horizon:
                break
            if tracker.seen(spec.callsign):
                continue
            if spec.entry_time < stream_time - self.settings.missing_grace:
                missing.append(spec.callsign)
                continue
            shared, nodes = self._routes(spec, configurations)
            flight = _Flight(
                spec,
                shared,
                nodes,
                live=False,
                entered=False,
                times=[spec.entry_time],
                holds=[],
                speeds=[],
                free_from=0,
                min_entry_holds=self.ledger.entry_holds(spec.callsign, spec.entry_node),
            )
            self._extend_frozen(flight, now, None)
            flights.append(flight)
        return flights, missing

    def _live_flight(
        self, now: float, track: ArrivalTrack, configurations: Sequence[tuple[str, ...]]
    ) -> _Flight:
        obs = track.observation
        spec = self.flight_plans.get(obs.callsign)
        if spec is None:  # not in the scenario: plan it from the entry fix its edge comes from
            entry = next(
                (
                    e
                    for e in self.graph.entry_nodes
                    if self.graph.shortest_route(e, obs.edge_from) is not None
                ),
                obs.edge_from,
            )
            spec = ArrivalSpec(
                obs.callsign, WakeCategory(obs.wake_category), obs.icao_type, entry, obs.entry_time
            )
        shared, nodes = self._routes(spec, configurations)
        actual_runway_node = obs.route_ahead[-1]
        path = shared + (actual_runway_node,)
        if obs.edge_from not in shared or path[shared.index(obs.edge_from) + 1] != obs.edge_to:
            raise PlanningError(
                ScheduleStatus.INVALID_INPUT,
                f"{obs.callsign} flies {obs.edge_from}->{obs.edge_to}, off its arrival path "
                f"{list(path)}",
            )
        current = shared.index(obs.edge_from)
        times = [spec.entry_time]
        previous = self.previous.get(obs.callsign)
        for k in range(1, current + 1):
            estimate = track.node_times.get(shared[k])
            if estimate is None and previous is not None and shared[k] in previous.route:
                estimate = previous.node_times[previous.route.index(shared[k])]
            times.append(float(estimate if estimate is not None else times[-1]))
        holds = [
            int(track.holds_flown.get(shared[k], self.ledger.holds_at(obs.callsign, shared[k])))
            for k in range(current)
        ]
        speeds = [
            float(
                track.edge_speeds.get(
                    (path[k], path[k + 1]), nominal_speed(self.graph, spec, path[k], path[k + 1])
                )
            )
            for k in range(current)
        ]
        length = self.graph.edges[(obs.edge_from, obs.edge_to)].length
        if obs.holding and track.hold_end is not None:
            leave, held = (
                track.hold_end,
                int(track.holds_flown.get(obs.edge_from, obs.holds_remaining)),
            )
        else:
            leave, held = track.time, int(track.holds_flown.get(obs.edge_from, 0))
        holds.append(held)
        speeds.append(float(obs.speed))
        times.append(leave + (length - obs.edge_progress) / obs.speed)
        flight = _Flight(
            spec,
            shared,
            nodes,
            live=True,
            entered=True,
            times=times,
            holds=holds,
            speeds=speeds,
            free_from=current + 1,
        )
        if current == len(shared) - 1:
            flight.runway, flight.runway_node = obs.runway, obs.edge_to
            if self.graph.runway_node_of(obs.runway) != obs.edge_to:
                raise PlanningError(
                    ScheduleStatus.INVALID_INPUT,
                    f"{obs.callsign}: runway {obs.runway} is not at its runway node {obs.edge_to}",
                )
        self._extend_frozen(flight, now, obs.runway)
        return flight

    # ------------------------------------------------------------------ Stage 2
    def _window(self, flight: _Flight, k: int, end: str) -> ArrivalTimeSet:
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

    def _solve(self, problem: LandingProblem) -> LandingSchedule:
        stage2 = self.settings.stage2
        if stage2.solver == "milp":
            return solve_milp(problem, stage2.milp)
        if (
            stage2.runway_assignment == "earliest"
            and problem.allowed_runways.sum(axis=1).max(initial=1) > 1
        ):
            allowed = np.zeros_like(problem.allowed_runways)
            allowed[np.arange(problem.size), first_come_first_served_runways(problem)] = True
            problem = _replace(problem, allowed_runways=allowed)
        return solve_fixed_order(problem)

    def _solve_ordered(
        self, problem: LandingProblem, fixed: np.ndarray
    ) -> tuple[LandingSchedule, str]:
        """Solve a landing problem whose ``fixed`` aircraft cannot move; returns the schedule and a
        note.

        In order: first come first served by nominal time (the plans' own order); by expected
        time (aircraft deviated from their plans); and, when aircraft with fixed times are
        themselves too close (uncommanded traffic, e.g. after a late start), with no
        separation required between two fixed aircraft, runways by the controller's rule
        (the label-setting runway choice needs the triangle inequality that this breaks) -
        a degraded plan whose note names the shortfalls.
        """
        schedule = self._solve(problem)
        if schedule.ok or schedule.status != SolveStatus.INFEASIBLE or problem.size == 0:
            return schedule, ""
        expected = np.array(
            [
                w.earliest if fixed[i] else max(float(problem.target_times[i]), w.earliest)
                for i, w in enumerate(problem.windows)
            ]
        )
        by_expected = tuple(int(i) for i in np.argsort(expected, kind="stable"))
        retry = self._solve(_replace(problem, reference_order=by_expected))
        if retry.ok:
            return retry, "first come first served by expected time (aircraft off their plans)"
        if int(np.sum(fixed)) < 2:
            return schedule, ""
        relaxed_separation = np.where(np.logical_and.outer(fixed, fixed), 0.0, problem.separation)
        for order in (problem.reference_order, by_expected):
            relaxed = _replace(problem, separation=relaxed_separation, reference_order=order)
            degraded = earliest_schedule(relaxed, first_come_first_served_runways(relaxed))
            if degraded.ok:
                return degraded, _shortfalls(problem, degraded, fixed)
        return schedule, ""

    def _merge_levels(self, flights: list[_Flight]) -> list[str]:
        """Problem 5.7 at every shared node after the entry fix, level by level; fills the free
        times.

        Returns:
            Notes on degraded solves.
        """
        stage2 = self.settings.stage2
        notes: list[str] = []
        depth = max((len(f.shared) for f in flights), default=1)
        for level in range(1, depth):
            at_node: dict[str, list[_Flight]] = {}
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
                schedule, note = self._solve_ordered(problem, np.array(fixed))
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
        flights: list[_Flight],
        switches: Sequence[tuple[float, tuple[str, ...]]],
        lanes: tuple[str, ...],
    ) -> tuple[LandingProblem, list[str], np.ndarray]:
        """Problem 5.8 for one configuration sequence: the problem, each aircraft's runway node,
        fixed flags."""
        stage2 = self.settings.stage2
        lane_index = {lane: k for k, lane in enumerate(lanes)}
        windows, targets, nodes = [], [], []
        allowed = np.zeros((len(flights), len(lanes)), dtype=bool)
        fixed = np.zeros(len(flights), dtype=bool)
        for i, flight in enumerate(flights):
            final = flight.final_index
            if flight.frozen:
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
                schedule, note = self._solve_ordered(problem, fixed)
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
        if note:
            notes.append(f"Problem 5.8: {note}")
        if not schedule.optimal:
            notes.append(
                f"Problem 5.8: the best schedule within the time limit, not proven optimal "
                f"(gap {100.0 * schedule.gap:.1f} %)"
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
            cost_bound=cost - (schedule.cost - schedule.bound),
            optimality_gap=float(schedule.gap),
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
        flights: list[_Flight],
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


def _shortfalls(
    problem: LandingProblem, schedule: LandingSchedule, fixed: np.ndarray, listed: int = 3
) -> str:
    """Pairs of fixed aircraft landing closer than their separation on one runway, as a note."""
    pairs = []
    for lane in range(len(problem.runways)):
        members = [
            i
            for i in np.argsort(schedule.landing_times, kind="stable")
            if schedule.runway_indices[i] == lane
        ]
        for leader, follower in zip(members[:-1], members[1:]):
            gap = schedule.landing_times[follower] - schedule.landing_times[leader]
            needed = problem.separation[leader, follower]
            if fixed[leader] and fixed[follower] and gap < needed - 1e-6:
                pairs.append(
                    f"{problem.names[leader]}/{problem.names[follower]} {needed - gap:.0f} s short"
                )
    shown = ", ".join(pairs[:listed]) + (
        f" and {len(pairs) - listed} more" if len(pairs) > listed else ""
    )
    return (
        f"aircraft with fixed times are too close ({shown or 'at a merge fix'}); "
        "the others are planned around them"
    )


def _replace(problem: LandingProblem, **changes) -> LandingProblem:
    """A LandingProblem with some fields changed (re-validated)."""
    fields = {
        name: getattr(problem, name)
        for name in (
            "windows",
            "target_times",
            "separation",
            "earliness_cost",
            "lateness_cost",
            "hold_cost",
            "runways",
            "allowed_runways",
            "runway_dependence",
            "cross_runway_separation",
            "order",
            "reference_order",
            "position_shift",
            "names",
        )
    }
    fields.update(changes)
    return LandingProblem(**fields)


def parse_configurations(text: str) -> list[tuple[str, ...]]:
    """Configurations written as "31L,31R;4L,4R" -> [("31L", "31R"), ("4L", "4R")] (empty text:
    [])."""
    configurations = []
    for part in text.split(";"):
        designators = tuple(d.strip().upper() for d in part.split(",") if d.strip())
        if designators:
            configurations.append(designators)
    return configurations


def default_configurations(
    graph: AirspaceGraph, default_runway: str
) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """Initial configuration = the runways of the default runway's node; candidates = each other
    runway node's."""
    home = graph.runway_node_of(default_runway)
    if home is None:
        raise ValueError(f"default runway {default_runway} is not on the graph")
    return tuple(graph.runways[home]), [
        tuple(designators) for node, designators in graph.runways.items() if node != home
    ]
