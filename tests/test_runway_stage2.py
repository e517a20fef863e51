"""Stage 2 on the JFK case: every returned schedule checked against the definitions, exact and MILP
sweeps compared, and the literal single-sequence reading shown infeasible."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from atm_common.scenario import default_scenario_path
from atm_runway import (
    MilpSettings,
    SolveStatus,
    Stage2Settings,
    jfk_case,
    perturbed_arrivals,
    plan_routes,
    run_stage2,
    sensitivity_study,
    solve_merge_nodes,
    solve_milp,
    solve_switch_time,
    sweep_switch_times,
    switch_problem,
)

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0
TABLE_MINUTES = np.array(
    [
        [1.60, 2.31, 2.31, 4.00],
        [1.60, 1.85, 1.85, 3.33],
        [1.00, 1.15, 1.15, 2.67],
        [1.00, 1.15, 1.15, 1.67],
    ]
)
LANDING_KT = {0: 150.0, 1: 130.0, 2: 130.0, 3: 90.0}


@pytest.fixture(scope="module")
def case():
    return jfk_case()


@pytest.fixture(scope="module")
def geometry():
    """Node positions [m] and speed factors straight from the scenario file."""
    graph = yaml.safe_load(default_scenario_path().read_text())["arrivals"]["graph"]
    nodes = {name: np.array(xy, dtype=float) * 1000.0 for name, xy in graph["nodes_km"].items()}
    factors = {(e["from"], e["to"]): float(e["speed_factor"]) for e in graph["edges"]}
    return nodes, factors


def check_switch_result(
    result, case, geometry, settings: Stage2Settings, tolerance: float = 1e-4
) -> None:
    """Every separation, speed, hold and time of a Stage-2 result, from the definitions."""
    nodes, factors = geometry
    specs = {a.callsign: a for a in case.arrivals}
    assert len(result.plans) == len(case.arrivals)
    landings = []
    crossings: dict[str, list[float]] = {}
    total = 0.0
    for plan in result.plans:
        spec = specs[plan.callsign]
        # Configuration by entry time: before t_s -> 22L/R at v7, else 31L/R at v8.
        before = spec.entry_time < result.switch_time
        assert plan.route[-1] == ("v7" if before else "v8")
        assert plan.runway in (("22L", "22R") if before else ("31L", "31R"))
        assert plan.route[0] == spec.entry_node and len(plan.route) == 3
        assert plan.node_times[0] == pytest.approx(spec.entry_time)
        nominal = spec.entry_time
        for k, (a, b) in enumerate(zip(plan.route[:-1], plan.route[1:])):
            length = float(np.linalg.norm(nodes[b] - nodes[a]))
            speed_nominal = LANDING_KT[int(spec.wake_category)] * KT * factors[(a, b)]
            nominal += length / speed_nominal
            speed = plan.edge_speeds[k]
            assert 0.88 * speed_nominal - 1e-6 <= speed <= 1.12 * speed_nominal + 1e-6
            assert 0 <= plan.holds[k] <= 2
            flown = plan.node_times[k] + 180.0 * plan.holds[k] + length / speed
            assert flown == pytest.approx(plan.node_times[k + 1], abs=1e-6)
        assert plan.holds[-1] == 0
        assert plan.nominal_landing_time == pytest.approx(nominal, abs=1e-6)
        assert plan.delay == pytest.approx(plan.landing_time - nominal, abs=1e-6)
        crossings.setdefault(plan.route[1], []).append(plan.node_times[1])
        landings.append((plan.landing_time, plan.runway, int(spec.wake_category), plan.callsign))
        # J(t_s): Problem 5.8 delays and holds at the merge fix
        total += plan.delay + 600.0 * plan.holds[1]
    assert result.cost == pytest.approx(total, abs=1e-3)
    for times in crossings.values():  # Problem 5.7: 2 minutes between crossings of each merge fix
        ordered = np.sort(times)
        assert np.all(np.diff(ordered) >= 120.0 - tolerance)
    landings.sort()
    for runway in {r for _, r, _, _ in landings}:
        sequence = [(t, c) for t, r, c, _ in landings if r == runway]
        for (t_lead, c_lead), (t_trail, c_trail) in zip(sequence[:-1], sequence[1:]):
            assert t_trail - t_lead >= TABLE_MINUTES[c_lead, c_trail] * 60.0 - tolerance
        # Every pair, not only neighbours.
        for i in range(len(sequence)):
            for j in range(i + 1, len(sequence)):
                assert (
                    sequence[j][0] - sequence[i][0]
                    >= TABLE_MINUTES[sequence[i][1], sequence[j][1]] * 60 - tolerance
                )


@pytest.mark.slow
def test_best_schedule_of_the_sweep_respects_everything(case, geometry) -> None:
    sweep = run_stage2(case)
    assert sweep.best is not None and sweep.best.ok
    assert sweep.switch_times.size == 61
    assert np.all(np.isfinite(sweep.costs))
    assert sweep.best.cost == pytest.approx(np.min(sweep.costs))
    check_switch_result(sweep.best, case, geometry, Stage2Settings())
    # J(t_s) depends on t_s only through who enters before it: solving each partition once changes
    # nothing.
    reused = run_stage2(case, reuse_equal_partitions=True)
    assert np.array_equal(reused.costs, sweep.costs)


@pytest.mark.parametrize("assignment", ["optimal", "earliest"])
def test_schedules_at_several_switch_times_respect_everything(
    case, geometry, assignment: str
) -> None:
    settings = Stage2Settings(runway_assignment=assignment)
    routes = plan_routes(case.graph, case.arrivals, case.plan.initial, case.plan.next)
    merge = solve_merge_nodes(case.graph, routes, settings)
    for switch_time in case.plan.switch_times[::12]:
        result = solve_switch_time(
            case.graph,
            routes,
            merge,
            float(switch_time),
            case.plan.initial,
            case.plan.next,
            settings,
        )
        assert result.ok, result.message
        check_switch_result(result, case, geometry, settings)


def test_exact_and_milp_sweeps_agree_with_fixed_runways(case) -> None:
    times = case.plan.switch_times[::6]
    exact = sweep_switch_times(
        case.graph,
        case.arrivals,
        case.plan.initial,
        case.plan.next,
        times,
        Stage2Settings(runway_assignment="earliest"),
    )
    milp = sweep_switch_times(
        case.graph,
        case.arrivals,
        case.plan.initial,
        case.plan.next,
        times,
        Stage2Settings(runway_assignment="earliest", solver="milp"),
    )
    assert np.allclose(exact.costs, milp.costs, atol=1e-3)
    assert exact.merge.cost == pytest.approx(milp.merge.cost, abs=1e-3)


def test_optimal_runway_choice_beats_the_controller_rule_and_matches_milp_on_a_slice(case) -> None:
    optimal = sweep_switch_times(
        case.graph,
        case.arrivals,
        case.plan.initial,
        case.plan.next,
        case.plan.switch_times[::10],
        Stage2Settings(),
    )
    rule = sweep_switch_times(
        case.graph,
        case.arrivals,
        case.plan.initial,
        case.plan.next,
        case.plan.switch_times[::10],
        Stage2Settings(runway_assignment="earliest"),
    )
    assert np.all(optimal.costs <= rule.costs + 1e-6)
    # The MILP with runway choice proves optimality quickly only on smaller instances: take 24
    # arrivals.
    subset = case.arrivals[20:44]
    settings = Stage2Settings()
    routes = plan_routes(case.graph, subset, case.plan.initial, case.plan.next)
    merge = solve_merge_nodes(case.graph, routes, settings)
    switch_time = float(np.median([a.entry_time for a in subset]))
    problem, _ = switch_problem(
        case.graph, routes, merge, switch_time, case.plan.initial, case.plan.next, settings
    )
    exact = solve_switch_time(
        case.graph, routes, merge, switch_time, case.plan.initial, case.plan.next, settings
    )
    milp = solve_milp(problem)
    assert milp.optimal and milp.cost == pytest.approx(exact.cost, abs=1e-3)


def test_a_milp_time_out_still_gives_every_aircraft_a_valid_plan(case, geometry) -> None:
    # All 85 arrivals with the runway free in each node: HiGHS proves this in no 0.5 s we know of,
    # and a
    # schedule not proven optimal must still be a complete, valid plan no better than the exact
    # optimum.
    exact_settings = Stage2Settings()
    settings = Stage2Settings(solver="milp", milp=MilpSettings(time_limit=0.5))
    routes = plan_routes(case.graph, case.arrivals, case.plan.initial, case.plan.next)
    switch_time = float(case.plan.switch_times[30])
    exact = solve_switch_time(
        case.graph,
        routes,
        solve_merge_nodes(case.graph, routes, exact_settings),
        switch_time,
        case.plan.initial,
        case.plan.next,
        exact_settings,
    )
    result = solve_switch_time(
        case.graph,
        routes,
        solve_merge_nodes(case.graph, routes, settings),
        switch_time,
        case.plan.initial,
        case.plan.next,
        settings,
    )
    assert result.status in (SolveStatus.OPTIMAL, SolveStatus.FEASIBLE) and result.ok
    check_switch_result(result, case, geometry, settings)
    assert result.cost >= exact.cost - 1e-6
    if result.status == SolveStatus.FEASIBLE:
        assert not result.schedule.optimal and result.schedule.gap > 0
        assert result.schedule.bound <= exact.cost + 1e-6


def test_one_sequence_per_runway_node_cannot_carry_the_traffic(case) -> None:
    sweep = run_stage2(case, stage2=Stage2Settings(runway_lanes="node"))
    assert sweep.best is None
    routes = plan_routes(case.graph, case.arrivals, case.plan.initial, case.plan.next)
    merge = solve_merge_nodes(case.graph, routes, Stage2Settings())
    result = solve_switch_time(
        case.graph,
        routes,
        merge,
        float(case.plan.switch_times[0]),
        case.plan.initial,
        case.plan.next,
        Stage2Settings(runway_lanes="node"),
    )
    assert result.status == SolveStatus.INFEASIBLE and "JFK" in result.message


@pytest.mark.slow
def test_perturbed_entry_times_and_a_small_sensitivity_study(case) -> None:
    rng = np.random.default_rng(5)
    moved = perturbed_arrivals(case.arrivals, rng)
    originals = {a.callsign: a.entry_time for a in case.arrivals}
    offsets = np.array([a.entry_time - originals[a.callsign] for a in moved])
    assert np.all(np.abs(offsets) <= 30.0) and np.std(offsets) > 10.0
    assert all(x.entry_time <= y.entry_time for x, y in zip(moved[:-1], moved[1:]))
    study = sensitivity_study(case, runs=2, seed=3)
    assert study.best_switch_times.shape == (2,) and study.infeasible_runs == 0
    window = case.plan.switch_window
    assert np.all((study.best_switch_times >= window[0]) & (study.best_switch_times <= window[1]))
    assert np.all(study.holds >= study.final_edge_holds) and np.all(study.final_edge_holds >= 0)
