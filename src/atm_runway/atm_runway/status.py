"""Outcomes and errors of a receding-horizon planning cycle (no ROS).

``ScheduleStatus`` is what every cycle reports (its values are atm_msgs/RunwaySchedule's
status constants); ``InvalidInput`` is raised by the arrival tracker for data that cannot
be planned on; ``PlanningError`` ends a cycle without a schedule and carries its status.
"""

from __future__ import annotations

import enum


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


class PlanningError(Exception):
    """A planning cycle that cannot produce a schedule, with its status."""

    def __init__(self, status: ScheduleStatus, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
