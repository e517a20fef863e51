"""Terminal-area airspace graph and arrival traffic (thesis section 5.2 and 5.4).

Nodes are waypoints (entry fixes, merge fixes, runway nodes); directed edges are
routes between them. A runway node stands for a set of parallel runways (JFK's
v7 = {22L, 22R}); a runway configuration is a set of runway nodes.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from .units import KNOT


class WakeCategory(enum.IntEnum):
    """Wake-turbulence categories; values equal atm_msgs/AircraftState's constants."""

    HEAVY = 0
    B757 = 1
    LARGE = 2
    SMALL = 3


#: Landing speeds by category (thesis section 5.4) [m/s].
LANDING_SPEED = {
    WakeCategory.HEAVY: 150 * KNOT,
    WakeCategory.B757: 130 * KNOT,
    WakeCategory.LARGE: 130 * KNOT,
    WakeCategory.SMALL: 90 * KNOT,
}

#: Probability of each category among JFK arrivals (thesis section 5.4).
JFK_TYPE_PROBABILITIES = {
    WakeCategory.HEAVY: 0.390,
    WakeCategory.B757: 0.066,
    WakeCategory.LARGE: 0.179,
    WakeCategory.SMALL: 0.365,
}

#: A representative ICAO type per category, used to name generated traffic.
REPRESENTATIVE_TYPE = {
    WakeCategory.HEAVY: "B772",
    WakeCategory.B757: "B752",
    WakeCategory.LARGE: "A320",
    WakeCategory.SMALL: "C56X",
}


@dataclass(frozen=True)
class Edge:
    """A directed route between two nodes.

    Attributes:
        start, end: node names.
        length: [m].
        speed_factor: nominal speed on the edge as a multiple of the landing speed.
    """

    start: str
    end: str
    length: float
    speed_factor: float


@dataclass
class AirspaceGraph:
    """The directed airspace graph G = (V, E) of section 5.2.

    Attributes:
        positions: node name -> ENU (east, north) [m].
        edges: (start, end) -> Edge.
        runways: runway node name -> runway designators it stands for.
        entry_nodes: names of the entry fixes, in order.
    """

    positions: dict[str, np.ndarray]
    edges: dict[tuple[str, str], Edge]
    runways: dict[str, tuple[str, ...]]
    entry_nodes: tuple[str, ...]
    _successors: dict[str, list[str]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for (start, end), edge in self.edges.items():
            if start not in self.positions or end not in self.positions:
                raise ValueError(f"edge {start}->{end} names an unknown node")
            if edge.length <= 0 or edge.speed_factor <= 0:
                raise ValueError(f"edge {start}->{end} needs a positive length and speed factor")
        for node in list(self.runways) + list(self.entry_nodes):
            if node not in self.positions:
                raise ValueError(f"unknown node {node!r} among runways or entry nodes")
        self._successors = {name: [] for name in self.positions}
        for start, end in self.edges:
            self._successors[start].append(end)

    def successors(self, node: str) -> list[str]:
        return list(self._successors.get(node, []))

    def is_runway(self, node: str) -> bool:
        return node in self.runways

    def runway_node_of(self, designator: str) -> str | None:
        """The runway node that a runway designator (e.g. "31L") belongs to."""
        for node, designators in self.runways.items():
            if designator in designators:
                return node
        return None

    def is_route(self, nodes: list[str]) -> bool:
        """Whether ``nodes`` is a connected path of edges ending at a runway node."""
        return (
            len(nodes) >= 1
            and all((a, b) in self.edges for a, b in zip(nodes[:-1], nodes[1:]))
            and self.is_runway(nodes[-1])
        )

    def shortest_route(self, start: str, goal: str) -> list[str] | None:
        """Shortest path by length from ``start`` to ``goal`` (Dijkstra), or None."""
        import heapq

        frontier: list[tuple[float, str, list[str]]] = [(0.0, start, [start])]
        settled: set[str] = set()
        while frontier:
            distance, node, path = heapq.heappop(frontier)
            if node == goal:
                return path
            if node in settled:
                continue
            settled.add(node)
            for nxt in self._successors.get(node, []):
                if nxt not in settled:
                    heapq.heappush(
                        frontier, (distance + self.edges[(node, nxt)].length, nxt, path + [nxt])
                    )
        return None

    def route_length(self, nodes: list[str]) -> float:
        return float(sum(self.edges[(a, b)].length for a, b in zip(nodes[:-1], nodes[1:])))


@dataclass(frozen=True)
class ArrivalSpec:
    """One arrival: who enters where and when.

    Attributes:
        callsign, icao_type: identification.
        wake_category: WakeCategory.
        entry_node: entry fix.
        entry_time: sim time it crosses the entry fix [s].
    """

    callsign: str
    wake_category: WakeCategory
    icao_type: str
    entry_node: str
    entry_time: float


def generate_arrivals(
    counts_per_interval: list[int],
    interval: float,
    start_time: float,
    type_probabilities: dict[WakeCategory, float],
    entry_nodes: tuple[str, ...],
    rng: np.random.Generator,
    callsign_prefix: str = "ARR",
) -> list[ArrivalSpec]:
    """Random arrival traffic as in thesis section 5.4.

    In each interval the given number of aircraft enter at times uniform in the
    interval; each one's category is drawn from ``type_probabilities`` and its entry
    fix uniformly from ``entry_nodes``.

    Args:
        counts_per_interval: arrivals in each consecutive interval.
        interval: length of an interval [s] (ASPM counts: 900 s).
        start_time: start of the first interval [s].
        type_probabilities: category -> probability (sums to 1).
        entry_nodes: entry fixes, chosen uniformly.
        rng: random generator.

    Returns:
        Arrivals sorted by entry time.
    """
    categories = list(type_probabilities)
    probabilities = np.array([type_probabilities[c] for c in categories], dtype=float)
    if np.any(probabilities < 0) or not np.isclose(probabilities.sum(), 1.0, atol=1e-6):
        raise ValueError("arrival type probabilities must be non-negative and sum to 1")
    if not entry_nodes:
        raise ValueError("arrivals need at least one entry node")
    times: list[float] = []
    for index, count in enumerate(counts_per_interval):
        if count < 0:
            raise ValueError("arrival counts must be non-negative")
        times.extend(start_time + interval * (index + rng.uniform(0.0, 1.0, size=count)))
    times.sort()
    drawn = rng.choice(len(categories), size=len(times), p=probabilities / probabilities.sum())
    entries = rng.integers(0, len(entry_nodes), size=len(times))
    return [
        ArrivalSpec(
            callsign=f"{callsign_prefix}{number + 1:03d}",
            wake_category=WakeCategory(categories[drawn[number]]),
            icao_type=REPRESENTATIVE_TYPE[WakeCategory(categories[drawn[number]])],
            entry_node=entry_nodes[entries[number]],
            entry_time=float(time),
        )
        for number, time in enumerate(times)
    ]
