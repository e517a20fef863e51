"""Case studies 1 and 2 of thesis section 2.5, and warm re-planning, checked independently.

Every plan is re-simulated from its returned mode sequence, switch times and inputs with
scipy's DOP853 (rtol 1e-9, output every second), piece by piece of the input signal, and
the storm and the flight envelope are checked on that trajectory with formulas written
here from the case definitions (not the package's constraint functions).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import openap
import pytest
from scipy.integrate import solve_ivp

from atm_trajectory.cases import FL360, case_study, run
from atm_trajectory.obstacles import EllipsoidObstacle
from atm_trajectory.planner import AircraftState, PlanStatus, TrajectoryPlanner
from atm_trajectory.stage1 import transcription

pytestmark = pytest.mark.unit

KM = 1000.0
MMO = openap.prop.aircraft("A320")["mmo"]
OEW = openap.prop.aircraft("A320")["oew"]


def resimulate(
    planner: TrajectoryPlanner, plan, obstacles=None, wind=None
) -> tuple[np.ndarray, np.ndarray]:
    """(times (k,), states (k, n)) of the plan's inputs integrated by scipy."""
    obstacles = plan.obstacles if obstacles is None else obstacles
    model = planner.model(len(obstacles))
    initial = plan.initial_state
    x = model.state(
        initial.position,
        initial.airspeed,
        initial.heading,
        initial.mass,
        initial.flight_path_angle,
    )
    params = model.parameters(
        plan.goal,
        wind if wind is not None else plan.wind,
        obstacles,
        planner.settings.weights,
        mass_reference=initial.mass,
        altitude=initial.position[2],
    )
    control = plan.trajectory.control
    times, states = [np.zeros(1)], [x[None, :]]
    state, inputs = ca.SX.sym("x", model.system.n_states), ca.SX.sym("u", model.system.n_inputs)
    for i, q in enumerate(control.modes):
        # the mode's vector field with this plan's parameters bound (halves the call overhead)
        f = ca.Function(
            "f", [state, inputs], [model.system.mode(q).dynamics(state, inputs, params)]
        )
        signal = control.inputs[i]
        for k in range(signal.coefficients.shape[0]):
            a, b = signal.breaks[k], signal.breaks[k + 1]
            if b <= a:
                continue
            grid = np.linspace(a, b, max(2, int(np.ceil(b - a)) + 1))
            solution = solve_ivp(
                lambda t, s, f=f, signal=signal: np.asarray(f(s, signal(t))).ravel(),
                (a, b),
                x,
                method="DOP853",
                t_eval=grid,
                rtol=1e-9,
                atol=1e-9 * np.abs(x) + 1e-9,
            )
            assert solution.success
            x = solution.y[:, -1]
            times.append(solution.t[1:])
            states.append(solution.y[:, 1:].T)
    return np.concatenate(times), np.concatenate(states)


def speed_of_sound(altitude: np.ndarray) -> np.ndarray:
    return np.array([openap.aero.vsound(h) for h in np.atleast_1d(altitude)])


@pytest.fixture(scope="module")
def case1():
    case = case_study(1)
    planner = TrajectoryPlanner(case.settings)
    return case, planner, run(case, planner)


@pytest.fixture(scope="module")
def case2():
    case = case_study(2, min_altitude=FL360)  # the floor option: the climb over the storm
    planner = TrajectoryPlanner(case.settings)
    return case, planner, run(case, planner)


@pytest.mark.slow
def test_case1_inserts_a_speed_maneuver_that_lowers_the_cost(case1) -> None:
    case, planner, plan = case1
    assert plan.status == PlanStatus.OK
    first, last = plan.iterations[0], plan.iterations[-1]
    assert first.modes == (2,)
    assert 1 in plan.mode_sequence and 2 in plan.mode_sequence  # a speed maneuver was inserted
    assert last.cost < 0.97 * first.cost  # the thesis: 214.23 -> 202.97 (-5.3 %)
    assert plan.final_time < first.final_time
    # stopped because no insertion helps any more
    assert plan.theta > -case.settings.theta_tolerance


@pytest.mark.slow
def test_case1_plan_keeps_storm_and_envelope_on_an_independent_simulation(case1) -> None:
    case, planner, plan = case1
    times, states = resimulate(planner, plan)
    i = planner.model(1).index
    x, y, V, m = states[:, i["x"]], states[:, i["y"]], states[:, i["V"]], states[:, i["m"]]
    storm = ((x + 3054 * KM) / (21.1 * KM)) ** 2 + ((y - 5018 * KM) / (7.2 * KM)) ** 2
    assert storm.min() >= 1.0 - 1e-6
    mach = V / speed_of_sound(11000.0)
    # Hermite-Simpson (the default) enforces MMO at the nodes and midpoints; between them the
    # independent simulation may pass it by a collocation error (measured 1.1e-4 relative).
    assert mach.max() <= MMO * (1 + 5e-4) and mach.min() >= 0.6 and m.min() > OEW
    # the returned trajectory is the one the inputs fly, and its cost is the reported one
    assert np.max(np.hypot(x[-1] - plan.positions[-1, 0], y[-1] - plan.positions[-1, 1])) < 1.0
    weights = case.settings.weights
    cost = (
        weights.distance
        * ((x[-1] - case.goal[0]) ** 2 + (y[-1] - case.goal[1]) ** 2)
        / weights.distance_unit**2
        - weights.mass * (m[-1] - case.initial.mass) / weights.mass_unit
        + weights.time * times[-1]
    )
    assert abs(cost - plan.cost) < 1e-4 * plan.cost


@pytest.mark.slow
def test_case2_climbs_over_the_storm_and_lowers_the_cost(case2) -> None:
    case, planner, plan = case2
    assert plan.status == PlanStatus.OK
    first = plan.iterations[0]
    assert first.modes == (2,)
    assert 3 in plan.mode_sequence  # an altitude maneuver was inserted (thesis: (2) -> (3, 2))
    assert plan.cost < 0.95 * first.cost  # the thesis: 241.61 -> 227.09 (-6.0 %)
    times, states = resimulate(planner, plan)
    i = planner.model(1).index
    x, y, h, V, gamma = (states[:, i[name]] for name in ("x", "y", "h", "V", "gamma"))
    horizontal = np.hypot(x + 2854 * KM, y - 5018 * KM)
    storm = (horizontal / (10 * KM)) ** 2 + ((h - 11000.0) / 50.0) ** 2
    assert storm.min() >= 1.0 - 1e-6
    over = horizontal < 10 * KM
    assert over.any() and h[over].min() > 11050.0  # it flies over the storm, not around it
    assert h.max() <= 11500.0 + 1e-3 and h.min() >= FL360 - 1e-3
    assert (V / speed_of_sound(h)).max() <= MMO * (1 + 1e-6)
    climb_rate = V * np.sin(gamma)
    in_mode3 = np.isin(
        np.searchsorted(plan.trajectory.control.boundaries, times, side="right") - 1,
        [k for k, q in enumerate(plan.trajectory.control.modes) if q == 3],
    )
    wrap = openap.WRAP("A320")
    assert climb_rate[in_mode3].max() <= wrap.climb_vs_conmach()["maximum"] * (1 + 1e-6)
    assert climb_rate[in_mode3].min() >= wrap.descent_vs_conmach()["minimum"] * (1 + 1e-6)


@pytest.mark.slow
def test_moved_storm_is_detected_and_replanned_warm(case1) -> None:
    case, planner, plan = case1
    moved = EllipsoidObstacle(
        case.obstacles[0].center + np.array([0.0, 2 * KM, 0.0]), case.obstacles[0].shape_matrix
    )
    report = planner.check(plan, [moved])
    assert not report.feasible and report.violations  # the old plan now cuts the storm
    planner.prepare_replan(plan)
    replanned = planner.plan(case.initial, case.goal, case.wind, [moved], previous=plan)
    assert replanned.status == PlanStatus.OK
    assert replanned.iterations[0].warm_started
    assert planner.check(replanned, [moved]).feasible
    times, states = resimulate(planner, replanned, [moved])
    i = planner.model(1).index
    storm = ((states[:, i["x"]] - moved.center[0]) / (21.1 * KM)) ** 2 + (
        (states[:, i["y"]] - moved.center[1]) / (7.2 * KM)
    ) ** 2
    assert storm.min() >= 1.0 - 1e-6
    # The primal-dual warm start needs fewer IPOPT iterations than a cold start of the same NLP
    # from the same primal point (the previous plan), and reaches the same optimum.
    model = planner.model(1)
    initial = case.initial
    x0 = model.state(initial.position, initial.airspeed, initial.heading, initial.mass)
    params = model.parameters(
        case.goal,
        case.wind,
        [moved],
        case.settings.weights,
        mass_reference=initial.mass,
        altitude=initial.position[2],
    )
    nlp = transcription(model.system, plan.warm_start.modes, case.settings.algorithm().stage1)
    cold = nlp.solve(
        x0,
        params,
        guess=nlp.guess_from_trajectory(plan.trajectory),
        backoff=plan.warm_start.backoff,
    )
    warm = nlp.solve(x0, params, warm_start=plan.warm_start, backoff=plan.warm_start.backoff)
    assert cold.success and warm.success
    assert warm.iterations < cold.iterations
    assert abs(warm.nlp_cost - cold.nlp_cost) < 1e-3 * cold.nlp_cost


@pytest.mark.slow
def test_invalid_requests_are_reported_with_a_status(case1) -> None:
    case, planner, _ = case1
    heavy = AircraftState(case.initial.position, case.initial.airspeed, 0.0, 1e6)
    assert planner.plan(heavy, case.goal, None, case.obstacles).status == PlanStatus.INVALID_INPUT
    inside = AircraftState(np.array([-3054 * KM, 5018 * KM, 11000.0]), 218.0, 0.0, 62000.0)
    assert planner.plan(inside, case.goal, None, case.obstacles).status == PlanStatus.INFEASIBLE
