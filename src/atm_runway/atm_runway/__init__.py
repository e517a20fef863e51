"""atm_runway: runway-configuration switching and arrival scheduling (thesis chapter 5).

The core (everything here) imports numpy, scipy, highspy and atm_common's core only; the
ROS node that runs it in receding horizon is a thin layer on top.

* ``separation``: Table 5.1 and the distance rule it comes from.
* ``wind_feasibility``: Stage 1 - crosswind/tailwind probabilities, Eq. 5.2, the switch window.
* ``arrival_times``: arrival-time sets as unions of intervals (speed range, holds).
* ``landing_problem``: the static aircraft landing problem behind Problems 5.7 and 5.8.
* ``exact``: exact first-come-first-served algorithms (greedy; label setting with runway choice).
* ``greedy``: a fast feasible schedule for any landing problem (the MILP's start).
* ``milp``: the HiGHS MILP for the general problem (runway choice, any order, any convex costs).
* ``dominance``: complete orders, pairs whose landing order can be fixed before solving.
* ``subset_dp``: exact dynamic programme over subsets for small free-order problems.
* ``column_generation``: set-covering bound, best schedule and proof by column enumeration for
  free-order problems on identical runways.
* ``decomposition``: free-order problems split exactly into clusters that do not interact.
* ``solver``: ``solve_landing_problem``, the exact programme where one applies, else the MILP.
* ``position_shifting``: exact dynamic programme for constrained position shifting (one landing
  sequence).
* ``schedule``: Stage 2 - Problem 5.7 at the merge fixes, Problem 5.8 per switch time, the sweep.
* ``jfk``: the JFK case study of section 5.4 and its sensitivity study.
* ``receding_horizon``: Stage 1 and 2 re-solved from live traffic (committed switches, one
  planning cycle) - the core of the ``runway_manager`` node (``runway_node``, the only
  module that imports rclpy), on top of:

  * ``tracker``: the live arrivals from the state stream (crossing times, hold ends);
  * ``planned_flights``: who is planned, the freeze horizon and the times it fixes;
  * ``ordered_solve``: landing problems in first-come-first-served order, with fallbacks;
  * ``commands``: what every aircraft was told and the commands a plan needs;
  * ``horizon_settings``, ``runway_plan``, ``status``, ``configurations``: the settings, a
    cycle's result, its status and errors, runway configurations.
"""

from .arrival_times import ArrivalControlSettings, ArrivalTimeSet, edge_speed
from .column_generation import solve_by_columns
from .commands import ArrivalCommand, CommandLedger
from .configurations import default_configurations, parse_configurations
from .decomposition import solve_by_clusters
from .dominance import complete_orders, respect_orders
from .exact import earliest_schedule, first_come_first_served_runways, solve_fixed_order
from .greedy import greedy_schedule
from .horizon_settings import RecedingHorizonSettings
from .jfk import (
    THESIS_FIGURES,
    JfkCase,
    JfkCaseSettings,
    SensitivityStudy,
    jfk_case,
    perturbed_arrivals,
    run_stage2,
    sensitivity_study,
)
from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    relative_gap,
    schedule_cost,
    separation_violations,
)
from .milp import MilpSettings, build_model, solve_milp
from .position_shifting import solve_position_shifting
from .receding_horizon import RecedingHorizonPlanner
from .runway_plan import RunwayPlan, ScheduledFlight
from .schedule import (
    ArrivalPlan,
    ArrivalRoute,
    MergeSchedule,
    Stage2Settings,
    SwitchResult,
    SwitchSweep,
    configurations_at,
    nominal_times,
    plan_routes,
    solve_merge_nodes,
    solve_switch_time,
    sweep_switch_times,
    switch_problem,
)
from .separation import (
    CATEGORIES,
    LANDING_SPEEDS,
    RUNWAY_SEPARATION,
    TABLE_5_1_MINUTES,
    WAKE_SEPARATION_NMI,
    distance_rule_separation,
    pairwise_triangle_inequality,
    satisfies_triangle_inequality,
    separation_matrix,
    time_separation,
)
from .solver import method_for, solve_landing_problem
from .status import InvalidInput, ScheduleStatus
from .subset_dp import solve_subsets
from .tracker import ArrivalObservation, ArrivalTracker
from .wind_feasibility import (
    ConfigurationPlan,
    RunwayWindProbability,
    WindLimits,
    configuration_feasible,
    limit_probabilities,
    plan_configurations,
    plan_from_wind_model,
    runway_direction,
    runway_heading_deg,
    wind_components,
)

__version__ = "0.1.0"

__all__ = [
    "ArrivalControlSettings",
    "ArrivalTimeSet",
    "edge_speed",
    "earliest_schedule",
    "first_come_first_served_runways",
    "solve_fixed_order",
    "complete_orders",
    "respect_orders",
    "method_for",
    "THESIS_FIGURES",
    "JfkCase",
    "JfkCaseSettings",
    "SensitivityStudy",
    "jfk_case",
    "perturbed_arrivals",
    "run_stage2",
    "sensitivity_study",
    "greedy_schedule",
    "LandingOrder",
    "LandingProblem",
    "LandingSchedule",
    "SolveStatus",
    "relative_gap",
    "schedule_cost",
    "separation_violations",
    "MilpSettings",
    "build_model",
    "solve_landing_problem",
    "solve_milp",
    "solve_by_clusters",
    "solve_by_columns",
    "solve_subsets",
    "solve_position_shifting",
    "ArrivalPlan",
    "ArrivalRoute",
    "MergeSchedule",
    "Stage2Settings",
    "SwitchResult",
    "SwitchSweep",
    "configurations_at",
    "nominal_times",
    "plan_routes",
    "solve_merge_nodes",
    "solve_switch_time",
    "sweep_switch_times",
    "switch_problem",
    "ArrivalCommand",
    "ArrivalObservation",
    "ArrivalTracker",
    "CommandLedger",
    "InvalidInput",
    "RecedingHorizonPlanner",
    "RecedingHorizonSettings",
    "RunwayPlan",
    "ScheduledFlight",
    "ScheduleStatus",
    "default_configurations",
    "parse_configurations",
    "CATEGORIES",
    "LANDING_SPEEDS",
    "RUNWAY_SEPARATION",
    "TABLE_5_1_MINUTES",
    "WAKE_SEPARATION_NMI",
    "distance_rule_separation",
    "pairwise_triangle_inequality",
    "satisfies_triangle_inequality",
    "separation_matrix",
    "time_separation",
    "ConfigurationPlan",
    "RunwayWindProbability",
    "WindLimits",
    "configuration_feasible",
    "limit_probabilities",
    "plan_configurations",
    "plan_from_wind_model",
    "runway_direction",
    "runway_heading_deg",
    "wind_components",
    "__version__",
]
