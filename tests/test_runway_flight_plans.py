"""Arrival flight plans checked against the terminal-area graph (atm_runway.flight_plans).

Truth: the scenario's own generated arrivals (atm_common.scenario), turned into flight plans
the way the simulator publishes them; every check of the module is then broken once by
editing one field of one plan.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from atm_common.conversions import flight_plan_array, flight_plan_from_message
from atm_common.flight_plan import arrival_flight_plan, en_route_flight_plan
from atm_common.scenario import ScenarioError, load_scenario, load_terminal_area
from atm_msgs.msg import FlightPlanArray
from atm_runway.flight_plans import arrivals_from_flight_plans, check_arrival_plan

pytestmark = pytest.mark.unit

SCENARIO = Path(__file__).parent / "data" / "runway_switch_scenario.yaml"
SEED = 4


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO, seed=SEED)


@pytest.fixture(scope="module")
def plans(scenario):
    arrivals = scenario.arrivals
    graph = arrivals.graph
    runway_node = graph.runway_node_of(arrivals.default_runway)
    return [
        arrival_flight_plan(
            spec,
            graph.shortest_route(spec.entry_node, runway_node),
            arrivals.default_runway,
            graph,
            arrivals.entry_altitude,
            math.radians(3.0),
        )
        for spec in arrivals.aircraft
    ]


def test_the_terminal_area_is_the_scenario_graph_without_its_traffic(scenario):
    area = load_terminal_area(SCENARIO)
    assert area.arrivals.aircraft == ()
    assert area.frame_id == scenario.frame_id
    assert area.arrivals.default_runway == scenario.arrivals.default_runway
    assert set(area.arrivals.graph.edges) == set(scenario.arrivals.graph.edges)
    assert area.arrivals.holding_time == scenario.arrivals.holding_time


def test_a_file_without_a_terminal_area_is_refused(tmp_path):
    path = tmp_path / "en_route_only.yaml"
    path.write_text("name: x\nduration_min: 10\n")
    with pytest.raises(ScenarioError, match="arrivals"):
        load_terminal_area(path)


def test_the_simulators_plans_give_the_scenarios_arrivals(scenario, plans):
    """Through the message and back: the same callsigns, categories, types, entry fixes and
    times."""
    message = flight_plan_array(plans, scenario.start_time, scenario.frame_id)
    decoded = [flight_plan_from_message(p) for p in message.plans]
    intake = arrivals_from_flight_plans(decoded, scenario.arrivals.graph)
    assert not intake.rejected and not intake.kept
    assert intake.arrivals == scenario.arrivals.aircraft


def broken(plan, **changes):
    return dataclasses.replace(plan, **changes)


def moved(plan, index: int, name: str | None = None, offset=(0.0, 0.0)):
    route = list(plan.route)
    old_name, position = route[index]
    route[index] = (name or old_name, position + np.array([offset[0], offset[1], 0.0]))
    return dataclasses.replace(plan, route=tuple(route))


@pytest.mark.parametrize(
    "edit, reason",
    [
        (lambda p: moved(p, 1, name="NOWHERE"), "not nodes of the terminal-area graph"),
        (lambda p: moved(p, 1, offset=(3000.0, 0.0)), "from the graph's node"),
        (lambda p: broken(p, route=p.route[:-1]), "not a runway node"),
        (lambda p: broken(p, route=(p.route[0], p.route[-1])), "not edges of the graph"),
        (lambda p: broken(p, entry_fix="e9"), "not at the entry fix"),
        (lambda p: broken(p, destination_node="rb"), "destination node"),
        (lambda p: broken(p, runway="36L"), "runway '36L'"),
        (lambda p: broken(p, route=p.route[:1]), "fewer than two points"),
    ],
)
def test_each_inconsistency_is_named(scenario, plans, edit, reason):
    graph = scenario.arrivals.graph
    assert check_arrival_plan(plans[0], graph) == ""
    assert reason in check_arrival_plan(edit(plans[0]), graph)


def test_refused_plans_keep_the_previous_plan_and_lose_nothing(scenario, plans):
    graph = scenario.arrivals.graph
    first = arrivals_from_flight_plans(plans, graph)
    previous = {a.callsign: a for a in first.arrivals}
    bad = moved(plans[0], 1, name="NOWHERE")
    duplicate = broken(plans[1], expected_entry_time=plans[1].expected_entry_time + 600.0)
    en_route = en_route_flight_plan(
        "ENR1", "B738", 2, (("A", np.zeros(2)), ("B", np.ones(2))), 10000.0, 230.0
    )
    nan = (plans[2].callsign, "flight plan: waypoint 'm1' has a non-finite position")
    second = arrivals_from_flight_plans(
        [bad, plans[1], duplicate, nan, en_route, *plans[3:]], graph, previous
    )
    assert {c for c, _ in second.rejected} == {
        plans[0].callsign,
        plans[1].callsign,
        plans[2].callsign,
    }
    assert set(second.kept) == {plans[0].callsign, plans[1].callsign, plans[2].callsign}
    assert second.en_route == 1
    assert second.arrivals == first.arrivals, (
        "every arrival still planned, each with its last good plan"
    )
    assert "3 rejected" in second.summary
    # Without a previous plan a refused arrival is not planned; an arrival absent from the array is
    # dropped.
    fresh = arrivals_from_flight_plans([bad, *plans[4:]], graph)
    assert [a.callsign for a in fresh.arrivals] == sorted(
        (p.callsign for p in plans[4:]),
        key=lambda c: next(p.expected_entry_time for p in plans if p.callsign == c),
    )


def test_nan_in_a_message_is_refused_by_the_decoder(scenario, plans):
    message = flight_plan_array(plans[:1], scenario.start_time, scenario.frame_id)
    message.plans[0].route[1].position.x = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        flight_plan_from_message(message.plans[0])
    assert isinstance(message, FlightPlanArray)
