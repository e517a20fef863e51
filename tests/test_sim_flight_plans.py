"""Flight plans of the simulation core and their messages, against the scenario file's own numbers.

Truths: the plans are read back from the YAML document (waypoint kilometres, feet, knots,
graph nodes, entry fixes and times), the arrival route is the graph's shortest route to
the default runway computed here by brute force over simple paths, and planned altitudes
follow the descent profile min(entry altitude, remaining length x tan 3 deg).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from atm_common import scenario
from atm_common.aircraft import Command, CommandType
from atm_common.conversions import flight_plan_array, flight_plans_from_message, from_time
from atm_common.flight_plan import FlightKind, FlightPlan
from atm_sim.engine import CommandRejected, Simulation

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0
FT = 0.3048
NODES_KM = {"E1": [-60, 0], "E2": [0, 60], "M": [-20, 10], "RA": [0, 0], "RB": [2, -4]}
EDGES = [("E1", "M"), ("E2", "M"), ("M", "RA"), ("M", "RB"), ("E1", "RB")]


def document():
    """Two en-route aircraft (one with a route, one appearing later without), three arrivals."""
    return {
        "name": "plans",
        "start_time": "10:00",
        "duration_min": 60,
        "domain_km": [-300, 300, -300, 300],
        "wind": {
            "sigma_km_per_min": 0.0,
            "keyframes": [{"time": "10:00", "from_deg": 270, "speed_kt": 10}],
        },
        "waypoints": {"ALPHA": [-100, 50], "BRAVO": [100, 80], "CHARL": [280, 80]},
        "en_route": [
            {
                "callsign": "RTE1",
                "type": "A321",
                "wake": "LARGE",
                "position_km": [-250, 0],
                "altitude_ft": 33000,
                "speed_kt": 450,
                "route": ["ALPHA", "BRAVO", "CHARL"],
                "requested_altitude_ft": 37000,
                "requested_speed_kt": 470,
            },
            {
                "callsign": "LATE2",
                "type": "B763",
                "wake": "HEAVY",
                "position_km": [250, -250],
                "altitude_ft": 35000,
                "heading_deg": 270,
                "speed_kt": 480,
                "spawn": "10:20",
            },
        ],
        "arrivals": {
            "entry_altitude_ft": 11000,
            "holding_time_min": 3,
            "default_runway": "22L",
            "graph": {
                "nodes_km": NODES_KM,
                "runways": {"RA": ["22L", "22R"], "RB": ["31L"]},
                "entry_nodes": ["E1", "E2"],
                "edges": [{"from": a, "to": b, "speed_factor": 1.2} for a, b in EDGES],
            },
            "aircraft": [
                {
                    "callsign": "ARR1",
                    "wake": "LARGE",
                    "type": "A320",
                    "entry_node": "E1",
                    "entry_time": "10:00:30",
                },
                {
                    "callsign": "ARR2",
                    "wake": "HEAVY",
                    "type": "B772",
                    "entry_node": "E2",
                    "entry_time": "10:05",
                },
                {
                    "callsign": "ARR3",
                    "wake": "SMALL",
                    "type": "C56X",
                    "entry_node": "E1",
                    "entry_time": "10:40",
                },
            ],
        },
    }


def simulation(seed=0):
    return Simulation(scenario.parse_scenario(document(), seed=seed), seed=seed, physics_step=1.0)


def brute_force_route(start, goal):
    """Shortest simple path by enumeration of node orders (the graph is tiny)."""
    edges = set(EDGES)
    middle = [n for n in NODES_KM if n not in (start, goal)]
    best = None
    for size in range(len(middle) + 1):
        for inner in itertools.permutations(middle, size):
            path = [start, *inner, goal]
            if all((a, b) in edges for a, b in zip(path, path[1:])):
                length = sum(math.dist(NODES_KM[a], NODES_KM[b]) for a, b in zip(path, path[1:]))
                if best is None or length < best[0]:
                    best = (length, path)
    return best[1]


def descent_altitudes(nodes):
    """Planned altitude [m] at each node: min(11000 ft, remaining length x tan 3 deg)."""
    remaining = [
        sum(
            1000.0 * math.dist(NODES_KM[a], NODES_KM[b]) for a, b in zip(nodes[i:], nodes[i + 1 :])
        )
        for i in range(len(nodes))
    ]
    return [min(11000 * FT, r * math.tan(math.radians(3.0))) for r in remaining]


def by_callsign(plans):
    return {p.callsign: p for p in plans}


def test_plans_cover_every_aircraft_before_it_appears():
    """At the start the plans list the flying and the pending en-route aircraft and every
    arrival still to enter, with the file's route, level, speed, entry fix, entry time and
    runway."""
    sim = simulation()
    plans = by_callsign(sim.flight_plans())
    assert list(plans) == ["RTE1", "LATE2", "ARR1", "ARR2", "ARR3"]
    rte = plans["RTE1"]
    assert rte.kind == FlightKind.EN_ROUTE and rte.icao_type == "A321" and rte.wake_category == 2
    assert rte.route_names == ("ALPHA", "BRAVO", "CHARL")
    assert rte.route_positions == pytest.approx(
        np.array(
            [[-100e3, 50e3, 37000 * FT], [100e3, 80e3, 37000 * FT], [280e3, 80e3, 37000 * FT]]
        )
    )
    assert rte.requested_altitude == pytest.approx(
        37000 * FT
    ) and rte.requested_speed == pytest.approx(470 * KT)
    assert (rte.entry_fix, rte.destination_node, rte.runway, rte.expected_entry_time) == (
        "",
        "",
        "",
        0.0,
    )
    late = plans["LATE2"]
    assert late.route_names == ("LATE2X",)
    assert late.route_positions == pytest.approx(np.array([[-300e3, -250e3, 35000 * FT]]))
    assert late.requested_speed == pytest.approx(480 * KT) and late.wake_category == 0
    for callsign, entry, time, wake, speed_kt in (
        ("ARR1", "E1", 36030.0, 2, 130.0),
        ("ARR2", "E2", 36300.0, 0, 150.0),
        ("ARR3", "E1", 38400.0, 3, 90.0),
    ):
        plan = plans[callsign]
        nodes = brute_force_route(entry, "RA")
        assert plan.kind == FlightKind.ARRIVAL and plan.wake_category == wake
        assert plan.route_names == tuple(nodes)
        assert plan.route_positions[:, :2] == pytest.approx(
            1000.0 * np.array([NODES_KM[n] for n in nodes])
        )
        assert plan.route_positions[:, 2] == pytest.approx(descent_altitudes(nodes))
        assert (plan.entry_fix, plan.expected_entry_time, plan.destination_node, plan.runway) == (
            entry,
            pytest.approx(time),
            "RA",
            "22L",
        )
        assert plan.requested_altitude == pytest.approx(11000 * FT)
        assert plan.requested_speed == pytest.approx(speed_kt * KT * 1.2)


@pytest.mark.slow
def test_spawning_does_not_change_plans_but_leaving_and_landing_do():
    """The version stays while aircraft appear and enter; it changes when an arrival lands and
    when an en-route aircraft leaves the domain, whose plans are then gone."""
    sim = simulation()
    version = sim.flight_plan_version
    while sim.time < 36300.0 + 1.0:  # RTE1 flying, ARR1 and ARR2 entered
        sim.step()
        assert sim.flight_plan_version == version or sim.landings
    assert {"ARR1", "ARR2"} <= {a.spec.callsign for a in sim.arrivals}
    landings_seen, departures_seen = 0, 0
    while not sim.finished:
        before = sim.flight_plan_version
        landed, flying = len(sim.landings), set(sim.callsigns)
        sim.step()
        landings_seen += len(sim.landings) - landed
        departures_seen += len(flying - set(sim.callsigns))
        changed = len(sim.landings) > landed or bool(flying - set(sim.callsigns))
        assert (sim.flight_plan_version != before) == changed
        names = {p.callsign for p in sim.flight_plans()}
        assert not names & ({rec.callsign for rec in sim.landings} | (flying - set(sim.callsigns)))
    assert landings_seen == 3 and departures_seen == 2
    assert [p.callsign for p in sim.flight_plans()] == []


def test_runway_and_route_commands_change_an_arrival_plan():
    """RUNWAY for an arrival not yet entered reroutes its plan to the other runway node (new
    version); a HOLD
    does not change the plan; ROUTE changes it again; a rejected RUNWAY changes nothing."""
    sim = simulation()
    version = sim.flight_plan_version
    sim.apply_command(Command("ARR2", CommandType.HOLD, holds=1, node="E2"))
    assert sim.flight_plan_version == version
    sim.apply_command(Command("ARR2", CommandType.RUNWAY, runway="31L"))
    assert sim.flight_plan_version == version + 1
    plan = by_callsign(sim.flight_plans())["ARR2"]
    assert plan.route_names == tuple(brute_force_route("E2", "RB")) and plan.runway == "31L"
    assert plan.destination_node == "RB"
    with pytest.raises(CommandRejected):
        sim.apply_command(Command("ARR2", CommandType.RUNWAY, runway="09X"))
    # the same again: no change
    sim.apply_command(Command("ARR2", CommandType.RUNWAY, runway="31L"))
    assert sim.flight_plan_version == version + 1
    # same node, other runway
    sim.apply_command(Command("ARR1", CommandType.RUNWAY, runway="22R"))
    assert sim.flight_plan_version == version + 2
    assert by_callsign(sim.flight_plans())["ARR1"].runway == "22R"
    sim.step()
    sim.apply_command(Command("ARR1", CommandType.ROUTE, route=("M", "RB")))
    assert sim.flight_plan_version == version + 3
    plan = by_callsign(sim.flight_plans())["ARR1"]
    assert plan.route_names == ("E1", "M", "RB") and plan.runway == "31L"
    while not any(rec.callsign == "ARR1" for rec in sim.landings):
        sim.step()
    assert next(rec for rec in sim.landings if rec.callsign == "ARR1").runway == "31L"


@pytest.mark.slow
def test_snapshot_shows_the_waypoints_still_to_fly():
    """An en-route aircraft's snapshot route is its plan's waypoints not yet sequenced, the next
    one first."""
    sim = simulation()
    seen = []
    while sim.callsigns and sim.callsigns[0] == "RTE1":
        route = sim.snapshot()[0].route
        if not seen or seen[-1] != route:
            seen.append(route)
        sim.step()
    assert seen == [("ALPHA", "BRAVO", "CHARL"), ("BRAVO", "CHARL"), ("CHARL",), ()]


# --------------------------------------------------------------------------- messages
def assert_same_plans(decoded, original):
    assert len(decoded) == len(original)
    for back, plan in zip(decoded, original):
        for name in (
            "callsign",
            "icao_type",
            "wake_category",
            "kind",
            "route_names",
            "requested_altitude",
            "requested_speed",
            "entry_fix",
            "expected_entry_time",
            "destination_node",
            "runway",
        ):
            assert getattr(back, name) == getattr(plan, name), name
        assert np.array_equal(back.route_positions, plan.route_positions)


def test_flight_plan_message_round_trip():
    """flight_plan_array -> flight_plans_from_message gives back every field; header stamp and
    frame set."""
    sim = simulation()
    sim.apply_command(Command("ARR1", CommandType.RUNWAY, runway="31L"))
    plans = sim.flight_plans()
    message = flight_plan_array(plans, 36012.5, "map")
    assert from_time(message.header.stamp) == 36012.5 and message.header.frame_id == "map"
    assert [m.kind for m in message.plans] == [0, 0, 1, 1, 1]
    assert message.plans[2].route[-1].name == "RB" and message.plans[2].runway == "31L"
    assert_same_plans(flight_plans_from_message(message), plans)


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (lambda m: setattr(m.plans[0].route[1].position, "y", math.nan), "non-finite position"),
        (lambda m: setattr(m.plans[2], "requested_speed", math.inf), "non-finite"),
        (lambda m: setattr(m.plans[1], "callsign", "RTE1"), "duplicate"),
        (lambda m: setattr(m.plans[3], "kind", 5), "unknown kind"),
        (lambda m: setattr(m.plans[3], "wake_category", 9), "wake category"),
        (lambda m: setattr(m.plans[0], "callsign", ""), "callsign"),
        (lambda m: setattr(m.plans[0].route[0], "name", ""), "no name"),
    ],
)
def test_invalid_flight_plan_messages_are_refused(damage, fragment):
    """NaN positions, non-finite values, duplicate callsigns, unknown kinds or categories and
    empty names are ValueErrors naming the problem."""
    message = flight_plan_array(simulation().flight_plans(), 36000.0, "map")
    damage(message)
    with pytest.raises(ValueError, match=fragment):
        flight_plans_from_message(message)


def test_flight_plan_compares_by_identity():
    """Plans hold arrays, so they compare by identity; contents compare through
    route_names/route_positions."""
    plan = simulation().flight_plans()[0]
    assert isinstance(plan, FlightPlan) and plan == plan
    copy = flight_plans_from_message(flight_plan_array([plan], 0.0, "map"))[0]
    assert copy != plan and copy.route_names == plan.route_names
