"""Stage 2: arrival control for a runway-configuration switch (thesis section 5.3).

Given the configuration sequence from Stage 1 (initial runways, next runways) and a
switch time t_s, every arrival flies a path of the airspace graph from its entry fix to
a runway node: the path to the initial configuration when it crosses its entry fix
before t_s, else the path to the next one (section 5.3). The two paths share every edge
but the last (JFK, Figure 5.2(b): entry v1-v3 -> merge fix v4-v6 -> v7 or v8).

1. Problem 5.7 at each fix of the shared part (the merge fixes): crossing times in
   their arrival-time sets (speed on the incoming edge within +-12% of nominal, up to H
   holds at the previous node), first come first served by nominal crossing time,
   ``merge_spacing`` (2 min) apart, minimising the summed deviation from the nominal
   crossing times plus w per hold. It does not depend on t_s and is solved once.
2. Problem 5.8 at the runways for each t_s: landing times in the sets that follow from
   the merge-fix times (speed on the final edge, holds at the merge fix), first come
   first served by nominal landing time on each runway, Table 5.1 separation on the same
   runway, minimising J(t_s) = sum_i (t_f^i - nominal_i) + w * holds.
3. The sweep solves Problem 5.8 on the 1-minute grid of the switch window and picks
   t_s* = argmin J (the earliest on ties).

Choices where the thesis is open:

* Nominal times: entry time plus each edge's length over its nominal speed (landing
  speed of the category times the edge's speed factor, the simulator's rule); the
  nominal landing time depends on the path and so on t_s.
* Landing sequences. Read literally, Problem 5.8 is one sequence for all aircraft
  (22L/R and 31L/R drawn as one runway each, and even one chain across both). That
  cannot carry the JFK traffic: with Table 5.1 and the JFK type mix the mean separation
  is about 1.95 min, so one sequence lands at most ~62 aircraft in two hours and 85
  arrivals would need holds far beyond H = 2 (on the default scenario the last one would
  land some 50 min late; the thesis reports 9 of 83 aircraft delayed by under 2.25 min,
  which needs parallel landing sequences). So by default each runway (22L, 22R, 31L,
  31R) is its own landing sequence, the runways of a node are independent of each other
  and of the other configuration's runways (pairs can be declared dependent, e.g.
  intersecting runways), and the runway within the node is chosen optimally
  (``runway_assignment="optimal"``, exact label setting or the MILP). "earliest" is the
  controller's rule (each aircraft, first come first served, to the runway where it
  lands first), "alternate" deals them out in turn; ``runway_lanes="node"`` is the
  literal single sequence per node (infeasible for the JFK traffic).
* The hold penalty w is charged per holding pattern, w * (holds), at both stages
  (the thesis's w (delta_1 + delta_2) would charge two holds as one).
* Holds at a merge fix are flown after its first crossing, which Problem 5.7 spaced;
  the exits from the holding stack are not spaced again (the thesis does not either:
  holding stacks are separated vertically). Holds that Problem 5.7 puts at an entry fix
  are flown there before the first edge; an aircraft must be told before it reaches
  the fix (the simulator starts arrivals at their entry fix).
* J(t_s) is the Problem 5.8 objective only (Problem 5.7 does not depend on t_s); the
  Problem 5.7 cost and holds are reported with the merge schedule.
* The order of Problem 5.8 is first come first served on each runway; across
  independent runways the order is free (it means nothing there).
"""

from __future__ import annotations

import dataclasses
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from atm_common.airspace import LANDING_SPEED, AirspaceGraph, ArrivalSpec

from .arrival_times import ArrivalControlSettings, ArrivalTimeSet, edge_speed
from .exact import first_come_first_served_runways, solve_fixed_order
from .landing_problem import LandingOrder, LandingProblem, LandingSchedule, SolveStatus
from .milp import MilpSettings, solve_milp
from .separation import RUNWAY_SEPARATION, separation_matrix

#: Problems 5.7 and 5.8 minimise the signed deviation t - T_i: an early crossing earns (thesis
#: section 5.3).
THESIS_EARLINESS_COST = -1.0
#: A landing later than nominal by more than this counts as delayed [s].
DELAY_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Stage2Settings:
    """Stage-2 settings (SI).

    Attributes:
        control: speed tolerance, holding time, H.
        merge_spacing: d_t of Problem 5.7 [s] (2 min).
        hold_penalty: w per holding pattern [s-equivalent] (10 thesis minutes = 600 s).
        separation_table: Table 5.1 as 4 rows of 4 [s], leading rows x trailing columns
            (a tuple, so that settings compare and hash).
        runway_lanes: "designator" (each runway a landing sequence) or "node" (the
            parallel runways of a node as one sequence, the literal reading).
        runway_assignment: with designator lanes, "optimal" (free choice within the
            node), "earliest" (first come first served, each to the runway where it
            lands first; then fixed) or "alternate" (dealt out in turn).
        dependent_runways: pairs of lanes (designators, or nodes) whose landings must be
            separated from each other too (e.g. intersecting runways).
        position_shift: None = first come first served on each runway, the thesis's
            Problems 5.7 and 5.8 (``LandingOrder.FIXED``); k = constrained position
            shifting by k places (``LandingOrder.SHIFTED``, MILP only).
        solver: "exact" (``exact.solve_fixed_order``) or "milp" (HiGHS).
        milp: HiGHS options.
    """

    control: ArrivalControlSettings = ArrivalControlSettings()
    merge_spacing: float = 120.0
    hold_penalty: float = 600.0
    separation_table: tuple[tuple[float, ...], ...] = tuple(
        tuple(row) for row in RUNWAY_SEPARATION.tolist()
    )
    runway_lanes: str = "designator"
    runway_assignment: str = "optimal"
    dependent_runways: tuple[tuple[str, str], ...] = ()
    position_shift: int | None = None
    solver: str = "exact"
    milp: MilpSettings = MilpSettings()

    def __post_init__(self) -> None:
        if self.runway_lanes not in ("designator", "node"):
            raise ValueError("runway_lanes must be 'designator' or 'node'")
        if self.runway_assignment not in ("optimal", "earliest", "alternate"):
            raise ValueError("runway_assignment must be 'optimal', 'earliest' or 'alternate'")
        if self.solver not in ("exact", "milp"):
            raise ValueError("solver must be 'exact' or 'milp'")
        if self.solver == "exact" and self.position_shift is not None:
            raise ValueError("position shifting needs solver='milp'")
        if self.merge_spacing < 0 or self.hold_penalty < 0:
            raise ValueError("merge_spacing and hold_penalty must be non-negative")
        table = np.asarray(self.separation_table, dtype=float)
        if table.shape != (4, 4) or np.any(table < 0):
            raise ValueError("separation_table must be 4 x 4 non-negative times")
        object.__setattr__(self, "separation_table", tuple(tuple(row) for row in table.tolist()))


@dataclass(frozen=True)
class ArrivalRoute:
    """One arrival's paths: the shared part and the last node under each configuration.

    Attributes:
        spec: the arrival.
        shared: nodes from the entry fix to the last node both paths share.
        runway_nodes: runway node under the initial and the next configuration.
    """

    spec: ArrivalSpec
    shared: tuple[str, ...]
    runway_nodes: tuple[str, str]

    def path(self, configuration_index: int) -> tuple[str, ...]:
        return self.shared + (self.runway_nodes[configuration_index],)


def _runway_node(graph: AirspaceGraph, designator: str) -> str:
    """The runway node of the graph that ``designator`` belongs to (ValueError: none)."""
    node = graph.runway_node_of(designator)
    if node is None:
        raise ValueError(f"runway {designator} is not on the airspace graph")
    return node


def runway_nodes_of(graph: AirspaceGraph, configuration: Sequence[str]) -> tuple[str, ...]:
    """Runway nodes of the graph that a configuration's designators belong to."""
    nodes: list[str] = []
    for designator in configuration:
        node = _runway_node(graph, designator)
        if node not in nodes:
            nodes.append(node)
    return tuple(nodes)


def plan_routes(
    graph: AirspaceGraph,
    arrivals: Sequence[ArrivalSpec],
    initial: Sequence[str],
    next_configuration: Sequence[str],
) -> list[ArrivalRoute]:
    """Stage 1 paths: shortest path from each entry fix to each configuration's nearest runway
    node.

    Raises:
        ValueError: when a path is missing or the two paths part before their last edge.
    """
    configurations = [
        runway_nodes_of(graph, initial),
        runway_nodes_of(graph, next_configuration or initial),
    ]
    routes = []
    for spec in arrivals:
        paths = []
        for nodes in configurations:
            found = [
                path
                for path in (graph.shortest_route(spec.entry_node, node) for node in nodes)
                if path is not None
            ]
            if not found:
                raise ValueError(
                    f"{spec.callsign}: no path from {spec.entry_node} to runways {nodes}"
                )
            paths.append(tuple(min(found, key=graph.route_length)))
        if paths[0][:-1] != paths[1][:-1] or len(paths[0]) < 2:
            raise ValueError(
                f"{spec.callsign}: the paths to the two configurations must share all but the "
                "last edge "
                f"({paths[0]} vs {paths[1]})"
            )
        routes.append(ArrivalRoute(spec, paths[0][:-1], (paths[0][-1], paths[1][-1])))
    return routes


def nominal_speed(graph: AirspaceGraph, spec: ArrivalSpec, start: str, end: str) -> float:
    """Nominal speed of an arrival on an edge: landing speed of its category times the edge's
    factor [m/s]."""
    return LANDING_SPEED[spec.wake_category] * graph.edges[(start, end)].speed_factor


def nominal_times(graph: AirspaceGraph, spec: ArrivalSpec, path: Sequence[str]) -> np.ndarray:
    """Nominal crossing time of every node of ``path``, shape (len(path),) [s]."""
    times = [spec.entry_time]
    for start, end in zip(path[:-1], path[1:]):
        times.append(
            times[-1] + graph.edges[(start, end)].length / nominal_speed(graph, spec, start, end)
        )
    return np.array(times)


def _solve(problem: LandingProblem, settings: Stage2Settings) -> LandingSchedule:
    if settings.solver == "milp":
        return solve_milp(problem, settings.milp)
    return solve_fixed_order(problem)


@dataclass(frozen=True)
class MergeSchedule:
    """Problem 5.7 solved at every shared fix.

    Attributes:
        status, message: OPTIMAL; FEASIBLE when some fix's schedule is not proven optimal
            (the message says where); or why there is none.
        node_times: per aircraft, crossing time of each node of ``shared`` [s].
        holds: per aircraft, holds at each node of ``shared`` (flown before leaving it),
            the last entry 0 (holds at the merge fix belong to Problem 5.8).
        cost: summed Problem 5.7 objectives [s-equivalent].
        solve_time: wall-clock time [s].
    """

    status: SolveStatus
    message: str
    node_times: tuple[np.ndarray, ...]
    holds: tuple[np.ndarray, ...]
    cost: float
    solve_time: float

    @property
    def ok(self) -> bool:
        """Every fix has a schedule (OPTIMAL, or FEASIBLE where a solver limit stopped a proof)."""
        return self.status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE)


def solve_merge_nodes(
    graph: AirspaceGraph, routes: Sequence[ArrivalRoute], settings: Stage2Settings
) -> MergeSchedule:
    """Problem 5.7 at each fix of the shared paths, in path order (section 5.3)."""
    started = _time.perf_counter()
    node_times = [np.full(len(r.shared), np.nan) for r in routes]
    holds = [np.zeros(len(r.shared), dtype=int) for r in routes]
    for index, route in enumerate(routes):
        node_times[index][0] = route.spec.entry_time
    depth = max((len(r.shared) for r in routes), default=1)
    total_cost = 0.0
    status = SolveStatus.OPTIMAL
    messages: list[str] = []
    for level in range(1, depth):
        at_node: dict[str, list[int]] = {}
        for index, route in enumerate(routes):
            if len(route.shared) > level:
                at_node.setdefault(route.shared[level], []).append(index)
        for node, members in at_node.items():
            windows, targets, names = [], [], []
            for index in members:
                route = routes[index]
                previous = route.shared[level - 1]
                length = graph.edges[(previous, node)].length
                speed = nominal_speed(graph, route.spec, previous, node)
                windows.append(
                    ArrivalTimeSet.after_edge(
                        node_times[index][level - 1], length, speed, settings.control
                    )
                )
                targets.append(nominal_times(graph, route.spec, route.shared)[level])
                names.append(route.spec.callsign)
            problem = LandingProblem(
                tuple(windows),
                np.array(targets),
                np.full((len(members), len(members)), settings.merge_spacing),
                earliness_cost=THESIS_EARLINESS_COST,
                hold_cost=settings.hold_penalty,
                order=LandingOrder.FIXED,
                names=tuple(names),
            )
            schedule = _solve(problem, settings)
            if not schedule.ok:
                return MergeSchedule(
                    schedule.status,
                    f"Problem 5.7 at {node}: {schedule.message}",
                    (),
                    (),
                    float("inf"),
                    _time.perf_counter() - started,
                )
            if not schedule.optimal:
                status, messages = (
                    SolveStatus.FEASIBLE,
                    messages + [f"Problem 5.7 at {node}: {schedule.message}"],
                )
            total_cost += schedule.cost
            for slot, index in enumerate(members):
                node_times[index][level] = schedule.landing_times[slot]
                holds[index][level - 1] = schedule.holds[slot]
    return MergeSchedule(
        status,
        "; ".join(messages),
        tuple(node_times),
        tuple(holds),
        total_cost,
        _time.perf_counter() - started,
    )


@dataclass(frozen=True)
class ArrivalPlan:
    """One aircraft's controls and times (the ``atm_msgs/ScheduledArrival`` content).

    Attributes:
        callsign, wake_category, entry_node: identification.
        configuration: 0 = initial configuration, 1 = next one.
        route: nodes from the entry fix to the runway node.
        runway: landing runway designator (with "node" lanes: the node's designators joined by
            "/").
        node_times: crossing time of each node of ``route`` [s]; the last is the landing time.
        holds: holding patterns at each node of ``route`` (last entry 0).
        edge_speeds: speed on each edge of ``route`` [m/s].
        nominal_edge_speeds: nominal speed on each edge [m/s].
        landing_time, nominal_landing_time: [s].
        delay: landing_time - nominal_landing_time [s] (negative: early).
    """

    callsign: str
    wake_category: int
    entry_node: str
    configuration: int
    route: tuple[str, ...]
    runway: str
    node_times: tuple[float, ...]
    holds: tuple[int, ...]
    edge_speeds: tuple[float, ...]
    nominal_edge_speeds: tuple[float, ...]
    landing_time: float
    nominal_landing_time: float
    delay: float


@dataclass(frozen=True)
class SwitchResult:
    """Problem 5.8 for one switch time.

    Attributes:
        switch_time: t_s [s].
        status, message: OPTIMAL, FEASIBLE (a solver limit stopped the proof; see
            ``schedule.bound`` and ``schedule.gap``), or why there is no schedule.
        cost: J(t_s) [s-equivalent] (inf when not OPTIMAL).
        plans: one ArrivalPlan per aircraft, in input order (empty when not OPTIMAL).
        problem: the landing problem solved (for inspection and checking).
        schedule: its solution.
    """

    switch_time: float
    status: SolveStatus
    message: str
    cost: float
    plans: tuple[ArrivalPlan, ...]
    problem: LandingProblem | None
    schedule: LandingSchedule | None

    @property
    def ok(self) -> bool:
        """A schedule exists: OPTIMAL or FEASIBLE (``schedule.gap`` says how far from proven)."""
        return self.status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE)

    def holds_by_node(self) -> dict[str, int]:
        """Total holding patterns flown at each node."""
        totals: dict[str, int] = {}
        for plan in self.plans:
            for node, count in zip(plan.route, plan.holds):
                if count:
                    totals[node] = totals.get(node, 0) + int(count)
        return totals

    @property
    def total_holds(self) -> int:
        """Holding patterns of all aircraft at all nodes (Problems 5.7 and 5.8)."""
        return int(sum(sum(p.holds) for p in self.plans))

    @property
    def final_edge_holds(self) -> int:
        """Holding patterns flown before the final edge (Problem 5.8, at the merge fixes)."""
        return int(sum(p.holds[-2] for p in self.plans if len(p.holds) >= 2))

    @property
    def delays(self) -> np.ndarray:
        return np.array([p.delay for p in self.plans])

    @property
    def delayed_count(self) -> int:
        return int(np.sum(self.delays > DELAY_TOLERANCE))


def _lanes(
    graph: AirspaceGraph,
    initial: Sequence[str],
    next_configuration: Sequence[str],
    settings: Stage2Settings,
) -> tuple[tuple[str, ...], dict[str, tuple[int, ...]]]:
    """Runway lanes and, per runway node, the lane indices an aircraft bound there may use."""
    designators = list(dict.fromkeys([*initial, *next_configuration]))
    if settings.runway_lanes == "node":
        nodes = list(dict.fromkeys(_runway_node(graph, d) for d in designators))
        return tuple(nodes), {node: (k,) for k, node in enumerate(nodes)}
    lanes_of: dict[str, list[int]] = {}
    for k, designator in enumerate(designators):
        lanes_of.setdefault(_runway_node(graph, designator), []).append(k)
    return tuple(designators), {node: tuple(lanes) for node, lanes in lanes_of.items()}


@dataclass(frozen=True)
class _FinalEdges:
    """Per aircraft and configuration: landing window, nominal landing time, allowed lanes."""

    lanes: tuple[str, ...]
    windows: tuple[tuple[ArrivalTimeSet, ArrivalTimeSet], ...]
    targets: np.ndarray  # (n, 2) [s]
    allowed: np.ndarray  # (n, 2, lanes) bool
    separation: np.ndarray  # (n, n) [s]
    dependence: np.ndarray  # (lanes, lanes) bool


def _final_edges(
    graph: AirspaceGraph,
    routes: Sequence[ArrivalRoute],
    merge: MergeSchedule,
    initial: Sequence[str],
    next_configuration: Sequence[str],
    settings: Stage2Settings,
) -> _FinalEdges:
    lanes, lanes_of_node = _lanes(graph, initial, next_configuration, settings)
    count = len(routes)
    windows = []
    targets = np.empty((count, 2))
    allowed = np.zeros((count, 2, len(lanes)), dtype=bool)
    for i, route in enumerate(routes):
        last = route.shared[-1]
        pair = []
        for configuration, node in enumerate(route.runway_nodes):
            pair.append(
                ArrivalTimeSet.after_edge(
                    float(merge.node_times[i][-1]),
                    graph.edges[(last, node)].length,
                    nominal_speed(graph, route.spec, last, node),
                    settings.control,
                )
            )
            targets[i, configuration] = nominal_times(
                graph, route.spec, route.path(configuration)
            )[-1]
            allowed[i, configuration, list(lanes_of_node[node])] = True
        windows.append((pair[0], pair[1]))
    dependence = np.eye(len(lanes), dtype=bool)
    for first, second in settings.dependent_runways:
        if first in lanes and second in lanes:
            a, b = lanes.index(first), lanes.index(second)
            dependence[a, b] = dependence[b, a] = True
    categories = np.array([int(r.spec.wake_category) for r in routes])
    separation = separation_matrix(categories, np.asarray(settings.separation_table, dtype=float))
    return _FinalEdges(lanes, tuple(windows), targets, allowed, separation, dependence)


def _switch_problem(
    routes: Sequence[ArrivalRoute],
    edges: _FinalEdges,
    configuration: np.ndarray,
    settings: Stage2Settings,
) -> LandingProblem:
    count = len(routes)
    rows = np.arange(count)
    targets = edges.targets[rows, configuration]
    allowed = edges.allowed[rows, configuration].copy()
    order = np.argsort(targets, kind="stable")
    if settings.runway_lanes == "designator" and settings.runway_assignment == "alternate":
        dealt: dict[tuple[int, ...], int] = {}
        for i in order:
            options = tuple(int(k) for k in np.flatnonzero(allowed[i]))
            allowed[i] = False
            allowed[i, options[dealt.get(options, 0) % len(options)]] = True
            dealt[options] = dealt.get(options, 0) + 1
    problem = LandingProblem(
        windows=tuple(edges.windows[i][configuration[i]] for i in range(count)),
        target_times=targets,
        separation=edges.separation,
        hold_cost=settings.hold_penalty,
        runways=edges.lanes,
        allowed_runways=allowed,
        runway_dependence=edges.dependence,
        earliness_cost=THESIS_EARLINESS_COST,
        order=LandingOrder.FIXED,
        reference_order=tuple(int(i) for i in order),
        names=tuple(r.spec.callsign for r in routes),
    )
    if settings.runway_lanes == "designator" and settings.runway_assignment == "earliest":
        allowed = np.zeros_like(allowed)
        allowed[rows, first_come_first_served_runways(problem)] = True
    return LandingProblem(
        windows=tuple(edges.windows[i][configuration[i]] for i in range(count)),
        target_times=targets,
        separation=edges.separation,
        hold_cost=settings.hold_penalty,
        runways=edges.lanes,
        allowed_runways=allowed,
        runway_dependence=edges.dependence,
        earliness_cost=THESIS_EARLINESS_COST,
        order=LandingOrder.FIXED if settings.position_shift is None else LandingOrder.SHIFTED,
        reference_order=tuple(int(i) for i in order),
        position_shift=settings.position_shift,
        names=tuple(r.spec.callsign for r in routes),
    )


def configurations_at(routes: Sequence[ArrivalRoute], switch_time: float) -> np.ndarray:
    """Configuration of each aircraft for switch time t_s: 0 if it enters before t_s, else 1, shape
    (n,)."""
    return np.array([0 if r.spec.entry_time < switch_time else 1 for r in routes], dtype=int)


def switch_problem(
    graph: AirspaceGraph,
    routes: Sequence[ArrivalRoute],
    merge: MergeSchedule,
    switch_time: float,
    initial: Sequence[str],
    next_configuration: Sequence[str],
    settings: Stage2Settings,
) -> tuple[LandingProblem, np.ndarray]:
    """Problem 5.8 for switch time ``switch_time`` as a LandingProblem.

    Returns:
        The problem and each aircraft's configuration index (0 initial, 1 next), shape (n,).
    """
    edges = _final_edges(graph, routes, merge, initial, next_configuration, settings)
    configuration = configurations_at(routes, switch_time)
    return _switch_problem(routes, edges, configuration, settings), configuration


def _plans(
    graph: AirspaceGraph,
    routes: Sequence[ArrivalRoute],
    merge: MergeSchedule,
    configuration: np.ndarray,
    problem: LandingProblem,
    schedule: LandingSchedule,
    settings: Stage2Settings,
) -> tuple[ArrivalPlan, ...]:
    plans = []
    holding_time = settings.control.holding_time
    for i, route in enumerate(routes):
        path = route.path(int(configuration[i]))
        times = np.append(merge.node_times[i], schedule.landing_times[i])
        holds = np.append(merge.holds[i][:-1], [schedule.holds[i], 0]).astype(int)
        speeds = tuple(
            edge_speed(
                graph.edges[(a, b)].length, times[k], times[k + 1], int(holds[k]), holding_time
            )
            for k, (a, b) in enumerate(zip(path[:-1], path[1:]))
        )
        lane = problem.runways[int(schedule.runway_indices[i])]
        runway = "/".join(graph.runways[lane]) if settings.runway_lanes == "node" else lane
        nominal = float(problem.target_times[i])
        plans.append(
            ArrivalPlan(
                callsign=route.spec.callsign,
                wake_category=int(route.spec.wake_category),
                entry_node=route.spec.entry_node,
                configuration=int(configuration[i]),
                route=path,
                runway=runway,
                node_times=tuple(float(t) for t in times),
                holds=tuple(int(h) for h in holds),
                edge_speeds=speeds,
                nominal_edge_speeds=tuple(
                    nominal_speed(graph, route.spec, a, b) for a, b in zip(path[:-1], path[1:])
                ),
                landing_time=float(times[-1]),
                nominal_landing_time=nominal,
                delay=float(times[-1] - nominal),
            )
        )
    return tuple(plans)


def solve_switch_time(
    graph: AirspaceGraph,
    routes: Sequence[ArrivalRoute],
    merge: MergeSchedule,
    switch_time: float,
    initial: Sequence[str],
    next_configuration: Sequence[str],
    settings: Stage2Settings = Stage2Settings(),
) -> SwitchResult:
    """Problem 5.8 for one switch time: J(t_s) and every aircraft's plan."""
    if not merge.ok:
        return SwitchResult(switch_time, merge.status, merge.message, float("inf"), (), None, None)
    edges = _final_edges(graph, routes, merge, initial, next_configuration, settings)
    return _solve_switch(graph, routes, merge, edges, switch_time, settings, with_plans=True)


def _solve_switch(
    graph: AirspaceGraph,
    routes: Sequence[ArrivalRoute],
    merge: MergeSchedule,
    edges: _FinalEdges,
    switch_time: float,
    settings: Stage2Settings,
    with_plans: bool,
) -> SwitchResult:
    configuration = configurations_at(routes, switch_time)
    problem = _switch_problem(routes, edges, configuration, settings)
    schedule = _solve(problem, settings)
    if not schedule.ok:
        return SwitchResult(
            switch_time,
            schedule.status,
            f"Problem 5.8: {schedule.message}",
            float("inf"),
            (),
            problem,
            schedule,
        )
    plans = (
        _plans(graph, routes, merge, configuration, problem, schedule, settings)
        if with_plans
        else ()
    )
    return SwitchResult(
        switch_time, schedule.status, schedule.message, schedule.cost, plans, problem, schedule
    )


@dataclass(frozen=True)
class SwitchSweep:
    """J(t_s) over the switch-time grid and the best switch.

    Attributes:
        switch_times: shape (m,) [s].
        costs: J(t_s), shape (m,) [s-equivalent] (inf where infeasible).
        solve_times: wall-clock time of each Problem 5.8 solve, shape (m,) [s].
        merge: the Problem 5.7 solution shared by all switch times.
        best: the result at t_s* (None when every switch time is infeasible).
        results: every switch time's result when kept, else ().
        total_time: wall-clock time of the whole Stage 2 (5.7 and every 5.8) [s].
    """

    switch_times: np.ndarray
    costs: np.ndarray
    solve_times: np.ndarray
    merge: MergeSchedule
    best: SwitchResult | None
    results: tuple[SwitchResult, ...]
    total_time: float

    @property
    def best_switch_time(self) -> float | None:
        return None if self.best is None else self.best.switch_time


def sweep_switch_times(
    graph: AirspaceGraph,
    arrivals: Sequence[ArrivalSpec],
    initial: Sequence[str],
    next_configuration: Sequence[str],
    switch_times: np.ndarray,
    settings: Stage2Settings = Stage2Settings(),
    keep_results: bool = False,
    reuse_equal_partitions: bool = False,
) -> SwitchSweep:
    """Stage 2 over a switch-time grid: Problem 5.7 once, Problem 5.8 per switch time, t_s* =
    argmin J.

    J(t_s) depends on t_s only through which aircraft enter before it, so switch times
    with the same partition have the same optimum; ``reuse_equal_partitions`` solves each
    partition once (off by default so that every grid point is a solve, as in the thesis).

    Args:
        graph: the airspace graph.
        arrivals: the arrivals of the planning horizon.
        initial, next_configuration: runway designators before and after the switch.
        switch_times: candidate t_s, shape (m,) [s].
        settings: Stage-2 settings.
        keep_results: keep every switch time's result with plans, not only the best.
        reuse_equal_partitions: solve Problem 5.8 once per distinct partition.
    """
    started = _time.perf_counter()
    routes = plan_routes(graph, arrivals, initial, next_configuration)
    merge = solve_merge_nodes(graph, routes, settings)
    switch_times = np.asarray(switch_times, dtype=float)
    costs = np.full(switch_times.size, np.inf)
    solve_times = np.zeros(switch_times.size)
    if not merge.ok:
        failed = (
            tuple(
                SwitchResult(float(t), merge.status, merge.message, float("inf"), (), None, None)
                for t in switch_times
            )
            if keep_results
            else ()
        )
        return SwitchSweep(
            switch_times, costs, solve_times, merge, None, failed, _time.perf_counter() - started
        )
    edges = _final_edges(graph, routes, merge, initial, next_configuration, settings)
    results = []
    solved: dict[bytes, SwitchResult] = {}
    best_index = -1
    best: SwitchResult | None = None
    for k, switch_time in enumerate(switch_times):
        partition = configurations_at(routes, float(switch_time)).tobytes()
        if reuse_equal_partitions and partition in solved:
            result = dataclasses.replace(solved[partition], switch_time=float(switch_time))
        else:
            result = _solve_switch(
                graph, routes, merge, edges, float(switch_time), settings, with_plans=keep_results
            )
            solved[partition] = result
            solve_times[k] = result.schedule.solve_time if result.schedule is not None else 0.0
        costs[k] = result.cost
        if keep_results:
            results.append(result)
        if result.ok and (best is None or result.cost < best.cost - 1e-9):
            best, best_index = result, k
    if best is not None and not best.plans:
        best = _solve_switch(
            graph, routes, merge, edges, float(switch_times[best_index]), settings, with_plans=True
        )
    return SwitchSweep(
        switch_times,
        costs,
        solve_times,
        merge,
        best,
        tuple(results),
        _time.perf_counter() - started,
    )
