"""Every aircraft of a planning cycle with its fixed prefix: decisions frozen, times fixed.

Along its path entry fix = p_0, ..., p_m = runway node, an aircraft has one decision per
edge k = (p_k, p_k+1): the holds flown at p_k before the edge and the speed on it (the final
edge's decision includes the runway, which picks that edge). Decision k is **frozen** when
the aircraft is due at p_k within ``freeze_horizon`` of now, or has passed p_k already;
frozen decisions are never re-planned nor commanded. The time at the end of a frozen edge
is then fixed:

* on the edge being flown: the state's time + remaining hold + remaining distance / current
  speed (the state's own speed, not a nominal one);
* on a frozen edge not yet started: the time at its start + the last feasible plan's holds
  x holding time + length / its speed (the controls the aircraft was given; the simulator's
  defaults - no holds, nominal speed, the default runway - when it never got any, e.g. when
  the node started late);
* passed nodes keep the crossing times the tracker estimated (entry fix: the entry time).

Who is planned: the **live** arrivals (in the airspace, :class:`~tracker.ArrivalTracker`)
and the **future** ones, the known flight plans of aircraft not yet seen entering within
``planning_horizon``. A flight plan whose entry time passed more than ``missing_grace``
ago without the aircraft showing up is dropped and counted as missing.

SI units; times are absolute [s].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from atm_common.airspace import AirspaceGraph, ArrivalSpec, WakeCategory

from .commands import CommandLedger
from .horizon_settings import RecedingHorizonSettings
from .runway_plan import ScheduledFlight
from .schedule import nominal_speed, runway_nodes_of
from .status import PlanningError, ScheduleStatus
from .tracker import ArrivalTrack, ArrivalTracker


@dataclass
class PlannedFlight:
    """Planning state of one aircraft: its paths, its fixed prefix and, after solving, its times.

    ``times`` holds t_0..t_j of the fixed prefix (j = ``free_from``) [s], ``holds`` and
    ``speeds`` [m/s] the decisions of its frozen edges 0..j-1; solving appends the rest.

    Attributes:
        spec: the flight plan (or one made up from the first observation).
        shared: the nodes every candidate configuration's path has in common (all but the
            runway node).
        runway_node_of: configuration -> the runway node its path ends at.
        live: in the airspace at planning time.
        entered: has crossed its entry fix.
        runway, runway_node: the runway and its node, once the final decision is frozen.
        min_entry_holds: holds it was given at its entry fix before entering (a floor).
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


class FlightBuilder:
    """The flights of one planning cycle (see the module docstring).

    Args:
        graph: the airspace graph.
        settings: the planner's settings (freeze horizon, planning horizon, holding time).
        ledger: what every aircraft was told.
        previous: callsign -> its plan in the last feasible cycle.
        arrivals: the known flight plans, by entry time.
        paths: (entry fix, configuration) -> path, a cache kept across cycles (filled in).
    """

    def __init__(
        self,
        graph: AirspaceGraph,
        settings: RecedingHorizonSettings,
        ledger: CommandLedger,
        previous: Mapping[str, ScheduledFlight],
        arrivals: Sequence[ArrivalSpec],
        paths: dict[tuple[str, tuple[str, ...]], tuple[str, ...]],
    ) -> None:
        self.graph = graph
        self.settings = settings
        self.ledger = ledger
        self.previous = previous
        self.arrivals = arrivals
        self.flight_plans = {a.callsign: a for a in arrivals}
        self._paths = paths

    def _path(self, entry: str, configuration: tuple[str, ...]) -> tuple[str, ...]:
        key = (entry, configuration)
        if key not in self._paths:
            routes = [
                self.graph.shortest_route(entry, node)
                for node in runway_nodes_of(self.graph, configuration)
            ]
            found = [p for p in routes if p is not None]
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

    def _frozen_decision(
        self, flight: PlannedFlight, k: int, node: str, end: str
    ) -> tuple[int, float]:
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

    def _frozen_runway(self, flight: PlannedFlight, observed: str | None) -> str:
        previous = self.previous.get(flight.spec.callsign)
        if previous is not None and previous.route[:-1] == flight.shared:
            return previous.runway
        return observed or self.ledger.runway(flight.spec.callsign)

    def _extend_frozen(
        self, flight: PlannedFlight, now: float, observed_runway: str | None
    ) -> None:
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

    def flights(
        self, now: float, tracker: ArrivalTracker, configurations: Sequence[tuple[str, ...]]
    ) -> tuple[list[PlannedFlight], list[str]]:
        """Every aircraft to plan at ``now`` [s] with its fixed prefix: the live ones (tracker
        order), then the flight plans entering within the planning horizon (by entry time).

        Args:
            now: planning time [s].
            tracker: the live arrivals.
            configurations: the configurations the cycle may plan on (their paths must share
                all but the last edge).

        Returns:
            (the flights, callsigns of flight plans dropped as missing).

        Raises:
            PlanningError: INVALID_INPUT for an aircraft that cannot be planned on.
        """
        flights: list[PlannedFlight] = []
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
            flight = PlannedFlight(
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
    ) -> PlannedFlight:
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
        flight = PlannedFlight(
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
