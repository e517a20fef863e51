"""Flight plans as a flight data processor holds them (mirrors atm_msgs/FlightPlan).

A plan names the route an aircraft will fly as waypoints with ENU positions (SI; the
third coordinate is the planned altitude). En-route plans list the waypoints of the
scenario (or one generated exit waypoint); arrival plans list the terminal-area graph
nodes from the entry fix to the runway node. The plan is the whole planned route, not
what is left of it: sequencing a waypoint does not change the plan (AircraftSnapshot.route
says what is left), a reroute or a runway change does.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .airspace import LANDING_SPEED, REPRESENTATIVE_TYPE, AirspaceGraph, ArrivalSpec, WakeCategory

#: One route point: (name, ENU (east, north, altitude) [m], shape (3,)).
RouteWaypoint = tuple[str, np.ndarray]


class FlightKind(enum.IntEnum):
    """Kinds of flight; values equal atm_msgs/FlightPlan's constants."""

    EN_ROUTE = 0
    ARRIVAL = 1


@dataclass(frozen=True, eq=False)
class FlightPlan:
    """The flight plan of one aircraft (SI, ENU).

    Attributes:
        callsign, icao_type: identification.
        wake_category: WakeCategory value (HEAVY, B757, LARGE, SMALL).
        kind: FlightKind.
        route: waypoints in flying order as (name, ENU position (3,) [m], z = planned altitude);
            for arrivals the graph nodes, entry fix first, runway node last.
        requested_altitude: [m].
        requested_speed: true airspeed [m/s].
        entry_fix: arrivals: graph node of entry ("" en route).
        expected_entry_time: arrivals: sim time at the entry fix [s] (0 en route).
        destination_node: arrivals: runway node the route ends at ("" en route).
        runway: arrivals: runway designator at that node ("" = not assigned, or en route).

    Plans compare by identity (their positions are arrays); compare ``route_names`` and
    ``route_positions`` to compare contents.
    """

    callsign: str
    icao_type: str
    wake_category: int
    kind: FlightKind
    route: tuple[RouteWaypoint, ...]
    requested_altitude: float
    requested_speed: float
    entry_fix: str = ""
    expected_entry_time: float = 0.0
    destination_node: str = ""
    runway: str = ""

    @property
    def route_names(self) -> tuple[str, ...]:
        """Waypoint names in flying order."""
        return tuple(name for name, _ in self.route)

    @property
    def route_positions(self) -> np.ndarray:
        """Waypoint positions, shape (k, 3) [m] (ENU east, north, planned altitude)."""
        if not self.route:
            return np.zeros((0, 3))
        return np.array([position for _, position in self.route], dtype=float)


def en_route_flight_plan(
    callsign: str,
    icao_type: str,
    wake_category: WakeCategory,
    waypoints: tuple[tuple[str, np.ndarray], ...],
    requested_altitude: float,
    requested_speed: float,
) -> FlightPlan:
    """An en-route plan over named waypoints, each at the requested altitude.

    Args:
        waypoints: (name, ENU (east, north) (2,) [m]) in flying order.
        requested_altitude: [m]; the z of every waypoint.
        requested_speed: true airspeed [m/s].
    """
    route = tuple(
        (name, np.array([float(p[0]), float(p[1]), float(requested_altitude)]))
        for name, p in waypoints
    )
    return FlightPlan(
        callsign=callsign,
        icao_type=icao_type,
        wake_category=int(wake_category),
        kind=FlightKind.EN_ROUTE,
        route=route,
        requested_altitude=float(requested_altitude),
        requested_speed=float(requested_speed),
    )


def arrival_flight_plan(
    spec: ArrivalSpec,
    nodes: list[str],
    runway: str,
    graph: AirspaceGraph,
    entry_altitude: float,
    glide_slope: float,
) -> FlightPlan:
    """An arrival's plan along graph nodes ``nodes`` (entry fix first, runway node last).

    A node's planned altitude is that of the simulator's descent profile: the entry
    altitude, or lower where the remaining route length times tan(glide_slope) is lower
    (0 at the runway node).

    Args:
        spec: who enters where and when.
        nodes: the route's graph nodes.
        runway: the assigned runway designator.
        entry_altitude: [m].
        glide_slope: [rad].
    """
    remaining = [graph.route_length(nodes[index:]) for index in range(len(nodes))]
    route = tuple(
        (
            node,
            np.array(
                [
                    float(graph.positions[node][0]),
                    float(graph.positions[node][1]),
                    float(min(entry_altitude, distance * math.tan(glide_slope))),
                ]
            ),
        )
        for node, distance in zip(nodes, remaining)
    )
    first_edge = graph.edges.get((nodes[0], nodes[1])) if len(nodes) > 1 else None
    speed = LANDING_SPEED[WakeCategory(spec.wake_category)] * (
        first_edge.speed_factor if first_edge else 1.0
    )
    return FlightPlan(
        callsign=spec.callsign,
        icao_type=spec.icao_type or REPRESENTATIVE_TYPE[WakeCategory(spec.wake_category)],
        wake_category=int(spec.wake_category),
        kind=FlightKind.ARRIVAL,
        route=route,
        requested_altitude=float(entry_altitude),
        requested_speed=float(speed),
        entry_fix=spec.entry_node,
        expected_entry_time=float(spec.entry_time),
        destination_node=nodes[-1],
        runway=runway,
    )
