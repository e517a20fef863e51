"""Commands of the runway manager: what every aircraft was told, and what a plan still needs.

:func:`commands_for` turns the non-frozen decisions of a feasible plan that differ from
what the aircraft was last told into commands - RUNWAY, then HOLD at a node, then SPEED on
the edge leaving a node (SPEED's node is the edge's start node). A HOLD at the entry fix of
an aircraft that has not entered yet adds to the holds it was given (the simulator counts
holds commanded at the node where an aircraft is, and an announced arrival is at its entry
fix), so later plans never give it fewer entry-fix holds than it was told
(:meth:`CommandLedger.entry_holds`) and the increment is sent. Every command returned is
recorded in the :class:`CommandLedger` as sent.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from atm_common.airspace import AirspaceGraph, ArrivalSpec, WakeCategory

from .runway_plan import RunwayPlan, ScheduledFlight
from .schedule import nominal_speed

#: Speed changes smaller than this are not commanded [m/s].
SPEED_COMMAND_RESOLUTION = 1e-3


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


def commands_for(
    plan: RunwayPlan,
    ledger: CommandLedger,
    graph: AirspaceGraph,
    flight_plans: Mapping[str, ArrivalSpec],
) -> list[ArrivalCommand]:
    """The commands that bring every aircraft onto ``plan``'s non-frozen decisions; recorded as
    sent in ``ledger``.

    Args:
        plan: a planning cycle's result (no commands unless it is ``ok``).
        ledger: what every aircraft was told so far; updated with the commands returned.
        graph: the airspace graph (nominal speeds of edges without a SPEED command).
        flight_plans: callsign -> flight plan (an aircraft without one keeps the plan's
            wake category and entry).

    Returns:
        The commands, aircraft by aircraft in ``plan.flights`` order.
    """
    if not plan.ok:
        return []
    commands: list[ArrivalCommand] = []
    for flight in plan.flights:
        entered = flight.live or flight.entry_time <= plan.time
        final = len(flight.route) - 2
        if flight.free_from <= final and flight.runway != ledger.runway(flight.callsign):
            command = ArrivalCommand(flight.callsign, "RUNWAY", runway=flight.runway)
            ledger.record(command)
            commands.append(command)
        for k in range(flight.free_from, final + 1):
            node = flight.route[k]
            wanted, given = int(flight.holds[k]), ledger.holds_at(flight.callsign, node)
            if wanted != given:
                if k == 0 and not entered:
                    # adds to the holds of an aircraft waiting at its entry fix
                    if wanted > given:
                        command = ArrivalCommand(
                            flight.callsign, "HOLD", node=node, holds=wanted - given
                        )
                        ledger.record(command, total_holds=wanted)
                        commands.append(command)
                else:
                    command = ArrivalCommand(flight.callsign, "HOLD", node=node, holds=wanted)
                    ledger.record(command)
                    commands.append(command)
        for k in range(flight.free_from, final + 1):
            node, speed = flight.route[k], float(flight.edge_speeds[k])
            given_speed = ledger.speed_at(flight.callsign, node)
            if given_speed is None:
                spec = flight_plans.get(flight.callsign)
                if spec is None:
                    spec = _spec_of(flight)
                given_speed = nominal_speed(graph, spec, node, flight.route[k + 1])
            if abs(speed - given_speed) > SPEED_COMMAND_RESOLUTION:
                command = ArrivalCommand(flight.callsign, "SPEED", node=node, airspeed=speed)
                ledger.record(command)
                commands.append(command)
    return commands


def _spec_of(flight: ScheduledFlight) -> ArrivalSpec:
    """A flight plan for a scheduled aircraft that has none (its nominal speeds follow from its
    wake category)."""
    return ArrivalSpec(
        flight.callsign,
        WakeCategory(flight.wake_category),
        "",
        flight.entry_node,
        flight.entry_time,
    )
