"""Live arrivals from the surveillance stream: positions on the graph, crossings, hold ends.

The runway manager plans every aircraft in the airspace from what the state stream says
about it (:class:`ArrivalTracker`): its current edge, the distance flown along it, its
speed and, while holding, the time it will leave the holding stack. Everything it has
passed is history; the crossing times of passed nodes are estimated here.

Aircraft reported LANDED, or absent from the state stream for longer than
``absent_timeout`` of the stream's time, are done. One empty or partial states message
therefore changes nothing: an arrival missing from it is planned from its last observation
until it is listed again or the timeout passes; one that is listed again after the timeout
enters anew.

SI units and ENU throughout; times are the stream's absolute times [s].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from atm_common.airspace import AirspaceGraph, WakeCategory
from atm_common.text import bounded

from .status import InvalidInput

#: Characters of a callsign kept in a refusal's message.
CALLSIGN_ECHO = 32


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
