"""The result of a receding-horizon planning cycle: every aircraft's plan and the cycle's figures.

:class:`ScheduledFlight` is one aircraft's plan (the atm_msgs/ScheduledArrival content),
:class:`RunwayPlan` the whole cycle's (the atm_msgs/RunwaySchedule content). SI units;
times are absolute [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .status import SCHEDULED, ScheduleStatus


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
