"""Runway configurations: parsed from text, the defaults of a graph, the one in use at a time."""

from __future__ import annotations

from collections.abc import Sequence

from atm_common.airspace import AirspaceGraph


def configuration_at(
    switches: Sequence[tuple[float, tuple[str, ...]]], time: float
) -> tuple[str, ...]:
    """The configuration for an aircraft entering at ``time``: the last switch at or before it."""
    chosen = switches[0][1]
    for switch_time, configuration in switches:
        if switch_time <= time:
            chosen = configuration
    return chosen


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
