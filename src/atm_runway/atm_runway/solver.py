"""One entry point for a LandingProblem: the exact programme where one applies, else the MILP.

``solve_landing_problem`` picks, in this order:

1. ``exact.solve_fixed_order`` for FIXED orders with costs non-decreasing in time (and,
   with a choice of runways, a separation with the triangle inequality and no distinct
   cross-runway matrix): a label-setting programme, exact, milliseconds for the 85
   arrivals of the JFK case;
2. ``position_shifting.solve_position_shifting`` for SHIFTED orders on one landing sequence
   (every runway dependent on every other), non-decreasing costs and metric separations;
3. ``decomposition.solve_by_clusters`` for FREE orders: the problem split into clusters of
   aircraft that do not interact, each solved exactly (``subset_dp`` up to 9 aircraft on
   integer data, else ``column_generation`` on identical runways, else the MILP), merged
   where their schedules conflict;
4. ``milp.solve_milp`` for everything else (FIXED or SHIFTED orders outside the
   programmes' limits: earliness penalised, independent runways, non-metric separations).

The MILP proves optimality or returns the best schedule with its bound when the time limit
runs out (FEASIBLE); the decomposition does the same with the larger of HiGHS's bound and
its clusters'.

The schedule's message names the method. ``method_for`` says which one a problem gets and
why the exact ones do not apply.
"""

from __future__ import annotations

from .decomposition import solve_by_clusters
from .exact import outside_limits as fixed_order_limits
from .exact import solve_fixed_order
from .landing_problem import LandingOrder, LandingProblem, LandingSchedule
from .milp import MilpSettings, solve_milp
from .position_shifting import outside_limits as position_shifting_limits
from .position_shifting import solve_position_shifting

#: Method names, as ``method_for`` returns them.
FIXED_ORDER = "fixed-order programme"
POSITION_SHIFTING = "position-shifting programme"
CLUSTERS = "cluster decomposition"
MILP = "MILP"


def method_for(problem: LandingProblem) -> tuple[str, str]:
    """The method ``solve_landing_problem`` uses for ``problem`` and, for the MILP, why the
    exact programme of its order does not apply ("" otherwise)."""
    if problem.order == LandingOrder.FIXED:
        reason = fixed_order_limits(problem)
        return (FIXED_ORDER, "") if not reason else (MILP, reason)
    if problem.order == LandingOrder.SHIFTED:
        reason = position_shifting_limits(problem)
        return (POSITION_SHIFTING, "") if not reason else (MILP, reason)
    return CLUSTERS, ""


def solve_landing_problem(
    problem: LandingProblem, settings: MilpSettings = MilpSettings()
) -> LandingSchedule:
    """Solve ``problem`` by the method of ``method_for`` (module docstring).

    Args:
        settings: the MILP's settings (the decomposition's time limit and the MILP's within it).

    Returns:
        The method's schedule (OPTIMAL, FEASIBLE, INFEASIBLE or FAILED); its message starts
        with the method's name.
    """
    method, _ = method_for(problem)
    if method == FIXED_ORDER:
        schedule = solve_fixed_order(problem)
    elif method == POSITION_SHIFTING:
        schedule = solve_position_shifting(problem)
    elif method == CLUSTERS:
        schedule = solve_by_clusters(problem, settings)
    else:
        schedule = solve_milp(problem, settings)
    message = f"{method}: {schedule.message}" if schedule.message else method
    return LandingSchedule(
        schedule.status,
        message,
        schedule.landing_times,
        schedule.runway_indices,
        schedule.holds,
        schedule.cost,
        schedule.solve_time,
        bound=schedule.bound,
        gap=schedule.gap,
    )
