"""Arrival flight plans from ``/flight_plans``: checked against the terminal-area graph (no ROS).

The runway manager learns the arrivals still to come from the flight plans a flight data
processor publishes (atm_msgs/FlightPlanArray, decoded by
:func:`atm_common.conversions.flight_plan_from_message`), never from a scenario file. Each
ARRIVAL plan becomes the :class:`~atm_common.airspace.ArrivalSpec` the planner needs
(callsign, wake category, type, entry fix, expected entry time) once it agrees with the
configured graph:

* every route point is a node of the graph, at the graph's position within
  :data:`POSITION_TOLERANCE` horizontally;
* the route starts at the plan's entry fix, follows edges of the graph and ends at a
  runway node, which is the plan's destination node; an assigned runway is at that node;
* the entry time and the positions are finite, and no callsign appears twice.

A plan that fails a check is rejected with its reason; the previous accepted plan of
that callsign, if any, is kept, so that one bad message loses nothing. En-route plans are
not the runway manager's and are passed over. The array is the whole set of plans known
(issued, active or to come): an arrival absent from a new array is no longer planned.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from atm_common.airspace import AirspaceGraph, ArrivalSpec, WakeCategory
from atm_common.flight_plan import FlightKind, FlightPlan

#: Largest horizontal distance between a plan's route point and the graph node of that name [m].
POSITION_TOLERANCE = 500.0


@dataclass(frozen=True)
class FlightPlanIntake:
    """The arrivals accepted from one FlightPlanArray.

    Attributes:
        arrivals: accepted arrival specs, sorted by expected entry time (kept previous
            plans included).
        rejected: (callsign, reason) of every plan refused in this array.
        kept: callsigns whose refused plan was replaced by their previous accepted one.
        en_route: number of en-route plans passed over.
    """

    arrivals: tuple[ArrivalSpec, ...]
    rejected: tuple[tuple[str, str], ...] = ()
    kept: tuple[str, ...] = ()
    en_route: int = 0
    decoded: dict[str, FlightPlan] = field(default_factory=dict, compare=False, repr=False)

    @property
    def summary(self) -> str:
        """One line for the log: counts and the first reasons of refusal."""
        text = f"{len(self.arrivals)} arrival plan(s), {self.en_route} en-route passed over"
        if self.rejected:
            reasons = "; ".join(
                f"{callsign[:32] or '<no callsign>'}: {reason[:200]}"
                for callsign, reason in self.rejected[:3]
            )
            more = f" (+{len(self.rejected) - 3} more)" if len(self.rejected) > 3 else ""
            text += f"; {len(self.rejected)} rejected: {reasons}{more}"
        if self.kept:
            more = f" (+{len(self.kept) - 5} more)" if len(self.kept) > 5 else ""
            text += f"; previous plan kept for {', '.join(c[:32] for c in self.kept[:5])}{more}"
        return text


def check_arrival_plan(plan: FlightPlan, graph: AirspaceGraph) -> str:
    """Why an ARRIVAL plan cannot be used with ``graph`` ('' = it can)."""
    names = plan.route_names
    if len(names) < 2:
        return f"route {list(names)} has fewer than two points"
    unknown = [name for name in names if name not in graph.positions]
    if unknown:
        return f"route point(s) {unknown} are not nodes of the terminal-area graph"
    positions = plan.route_positions[:, :2]
    expected = np.array([graph.positions[name] for name in names], dtype=float)
    offsets = np.hypot(*(positions - expected).T)
    if np.any(offsets > POSITION_TOLERANCE):
        worst = int(np.argmax(offsets))
        return (
            f"route point {names[worst]} lies {offsets[worst] / 1000:.1f} km from the graph's "
            "node of that name "
            f"(another terminal area?)"
        )
    if plan.entry_fix != names[0]:
        return f"the route starts at {names[0]}, not at the entry fix {plan.entry_fix!r}"
    if not graph.is_runway(names[-1]):
        return f"the route ends at {names[-1]}, which is not a runway node"
    gaps = [f"{a}->{b}" for a, b in zip(names[:-1], names[1:]) if (a, b) not in graph.edges]
    if gaps:
        return f"the route's leg(s) {gaps} are not edges of the graph"
    if plan.destination_node and plan.destination_node != names[-1]:
        return (
            f"destination node {plan.destination_node!r} is not the route's last point {names[-1]}"
        )
    if plan.runway and graph.runway_node_of(plan.runway) != names[-1]:
        return f"runway {plan.runway!r} is not at the route's runway node {names[-1]}"
    return ""


def arrivals_from_flight_plans(
    plans: Sequence[FlightPlan | tuple[str, str]],
    graph: AirspaceGraph,
    previous: dict[str, ArrivalSpec] | None = None,
) -> FlightPlanIntake:
    """The arrivals of one FlightPlanArray (module docstring).

    Args:
        plans: decoded plans in message order; a plan that could not be decoded is given as
            (callsign, reason).
        graph: the terminal-area graph.
        previous: the arrivals accepted so far, callsign -> spec (kept for refused callsigns).

    Returns:
        The accepted arrivals, the refusals and the callsigns whose previous plan was kept.
    """
    previous = previous or {}
    counts = Counter(p.callsign if isinstance(p, FlightPlan) else p[0] for p in plans)
    accepted: dict[str, ArrivalSpec] = {}
    decoded: dict[str, FlightPlan] = {}
    rejected: list[tuple[str, str]] = []
    en_route = 0
    for plan in plans:
        if not isinstance(plan, FlightPlan):
            rejected.append(plan)
            continue
        if counts[plan.callsign] > 1:
            if plan.callsign not in {c for c, _ in rejected}:
                rejected.append(
                    (plan.callsign, f"{counts[plan.callsign]} plans with this callsign")
                )
            continue
        if plan.kind != FlightKind.ARRIVAL:
            en_route += 1
            continue
        reason = check_arrival_plan(plan, graph)
        if reason:
            rejected.append((plan.callsign, reason))
            continue
        accepted[plan.callsign] = ArrivalSpec(
            plan.callsign,
            WakeCategory(plan.wake_category),
            plan.icao_type,
            plan.entry_fix,
            float(plan.expected_entry_time),
        )
        decoded[plan.callsign] = plan
    kept = []
    for callsign, _ in rejected:
        if callsign in previous and callsign not in accepted:
            accepted[callsign] = previous[callsign]
            kept.append(callsign)
    arrivals = tuple(sorted(accepted.values(), key=lambda a: (a.entry_time, a.callsign)))
    return FlightPlanIntake(arrivals, tuple(rejected), tuple(kept), en_route, decoded)
