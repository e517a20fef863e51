"""Settings of the receding-horizon runway manager (SI, no ROS)."""

from __future__ import annotations

from dataclasses import dataclass

from .schedule import Stage2Settings
from .wind_feasibility import WindLimits


@dataclass(frozen=True)
class RecedingHorizonSettings:
    """How the runway manager plans (SI).

    Attributes:
        freeze_horizon: decisions due within this time of now stay fixed [s].
        planning_horizon: arrivals entering within this time, and the Stage-1 horizon [s].
        wind_limits: Stage-1 thresholds, lambda_w, delta_w and the switch-time grid step.
        stage2: Stage-2 settings (control limits with the scenario's holding time, spacing,
            hold penalty, solver, runway assignment "optimal" or "earliest").
        fixed_time_tolerance: width of the window of a fixed time [s].
        missing_grace: a flight plan whose entry time is this far behind the state stream
            without the aircraft in it is dropped [s].
    """

    freeze_horizon: float = 180.0
    planning_horizon: float = 7200.0
    wind_limits: WindLimits = WindLimits()
    stage2: Stage2Settings = Stage2Settings()
    fixed_time_tolerance: float = 0.25
    missing_grace: float = 30.0

    def __post_init__(self) -> None:
        if self.freeze_horizon < 0 or self.planning_horizon <= 0 or self.fixed_time_tolerance < 0:
            raise ValueError(
                "freeze_horizon and fixed_time_tolerance must be >= 0, planning_horizon > 0"
            )
        if self.stage2.runway_lanes != "designator" or self.stage2.runway_assignment not in (
            "optimal",
            "earliest",
        ):
            raise ValueError(
                "the runway manager plans each runway as a lane, assignment 'optimal' or "
                "'earliest'"
            )
        if self.stage2.position_shift is not None:
            raise ValueError(
                "the runway manager keeps first-come-first-served order (position_shift None)"
            )
