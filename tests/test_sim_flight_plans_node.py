"""Integration test of the simulator node's /flight_plans: a real process, a real subscriber.

The plans of every aircraft arrive (latched) before any of them appears or enters, also for
a subscriber that joins late; a RUNWAY command for an arrival brings a new set with that
arrival's route to the other runway node; a RESUME_NAV after a vector is obeyed and the
aircraft is back in LATERAL_NAVIGATION with its remaining waypoints on /aircraft_states.
"""

from __future__ import annotations

import math

import pytest
import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess

from atm_common.ros_common import LATCHED
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    FlightPlan,
    FlightPlanArray,
)

pytestmark = pytest.mark.node

START = 10 * 3600.0
HISTORY = QoSProfile(
    depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
SCENARIO = {
    "name": "plans-node",
    "start_time": "10:00",
    "duration_min": 30,
    "domain_km": [-400, 400, -400, 400],
    "wind": {
        "sigma_km_per_min": 0.0,
        "keyframes": [{"time": "10:00", "from_deg": 270, "speed_kt": 10}],
    },
    "waypoints": {"ALPHA": [-100, 0], "BRAVO": [100, 20], "CHARL": [300, 20]},
    "en_route": [
        {
            "callsign": "ENR1",
            "type": "A320",
            "position_km": [-300, 0],
            "altitude_ft": 35000,
            "speed_kt": 450,
            "spawn": "10:01",
            "route": ["ALPHA", "BRAVO", "CHARL"],
        },
        {
            "callsign": "ENR2",
            "type": "B738",
            "position_km": [0, 300],
            "altitude_ft": 33000,
            "heading_deg": 180,
            "speed_kt": 440,
            "spawn": "10:01",
        },
    ],
    "arrivals": {
        "entry_altitude_ft": 8000,
        "holding_time_min": 3,
        "default_runway": "09L",
        "graph": {
            "nodes_km": {"e1": [-40, 0], "m1": [-20, 0], "r1": [0, 0], "r2": [-5, -8]},
            "runways": {"r1": ["09L", "09R"], "r2": ["36"]},
            "entry_nodes": ["e1"],
            "edges": [
                {"from": "e1", "to": "m1"},
                {"from": "m1", "to": "r1"},
                {"from": "m1", "to": "r2"},
            ],
        },
        "aircraft": [
            {
                "callsign": "ARR1",
                "wake": "LARGE",
                "type": "A320",
                "entry_node": "e1",
                "entry_time": "10:02",
            },
            {
                "callsign": "ARR2",
                "wake": "HEAVY",
                "type": "B772",
                "entry_node": "e1",
                "entry_time": "10:03",
            },
        ],
    },
}


def stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def plan(message: FlightPlanArray, callsign: str):
    return next((p for p in message.plans if p.callsign == callsign), None)


@pytest.fixture(scope="module")
def simulator(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plans")
    path = folder / "scenario.yaml"
    path.write_text(yaml.safe_dump(SCENARIO, sort_keys=False))
    listener = Listener("plans_test_listener")
    listener.subscribe(FlightPlanArray, "/flight_plans", HISTORY)
    listener.subscribe(AircraftStateArray, "/aircraft_states", 50)
    commands = listener.node.create_publisher(AircraftCommand, "/aircraft_commands", 50)
    process = NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(path),
            "seed": 1,
            "physics_step": 1.0,
            "publish_rate": 1.0,
            "real_time_factor": 5.0,
            "stop_at_end": False,
        },
        folder / "simulator.log",
    )
    try:
        listener.wait_for(lambda: listener.received("/flight_plans"), 30, "the first flight plans")
        listener.wait_for(
            lambda: commands.get_subscription_count() > 0,
            15,
            "the simulator's command subscription",
        )
        yield listener, commands, process
    finally:
        code = process.stop()
        listener.close()
        assert code == 0, f"simulator exited with {code} on SIGINT:\n{process.output()[-3000:]}"


def test_plans_arrive_before_the_aircraft(simulator):
    """The first /flight_plans, stamped at the start, holds all four plans: the en-route ones
    (appearing at 10:01) with their waypoints, the arrivals (entering at 10:02 and 10:03) with
    entry fix, time
    and runway."""
    listener, _, _ = simulator
    first = listener.received("/flight_plans")[0]
    assert stamp(first) == pytest.approx(START) and first.header.frame_id == "map"
    assert [p.callsign for p in first.plans] == ["ENR1", "ENR2", "ARR1", "ARR2"]
    enr1, enr2, arr1 = plan(first, "ENR1"), plan(first, "ENR2"), plan(first, "ARR1")
    assert enr1.kind == FlightPlan.EN_ROUTE and [w.name for w in enr1.route] == [
        "ALPHA",
        "BRAVO",
        "CHARL",
    ]
    assert (enr1.route[1].position.x, enr1.route[1].position.y) == pytest.approx(
        (100_000.0, 20_000.0)
    )
    assert enr1.route[1].position.z == pytest.approx(35000 * 0.3048)
    assert [w.name for w in enr2.route] == ["ENR2X"] and enr2.route[0].position.y == pytest.approx(
        -400_000.0
    )
    assert arr1.kind == FlightPlan.ARRIVAL and [w.name for w in arr1.route] == ["e1", "m1", "r1"]
    assert (arr1.entry_fix, arr1.destination_node, arr1.runway) == ("e1", "r1", "09L")
    assert arr1.expected_entry_time == pytest.approx(START + 120.0)
    states = listener.received("/aircraft_states")
    before = [m for m in states if stamp(m) <= stamp(first)]
    assert all(not m.aircraft for m in before), (
        "no aircraft may be flying when the first plans are issued"
    )


def test_late_subscriber_gets_the_latched_plans(simulator):
    """A subscriber that joins later still receives the current plans (transient local)."""
    listener, _, _ = simulator
    late = Listener("plans_late_listener")
    try:
        late.subscribe(FlightPlanArray, "/flight_plans", LATCHED)
        late.wait_for(lambda: late.received("/flight_plans"), 20, "the latched flight plans")
        assert {p.callsign for p in late.received("/flight_plans")[-1].plans} >= {"ARR1", "ARR2"}
    finally:
        late.close()


def test_runway_command_publishes_a_new_plan(simulator):
    """RUNWAY 36 for ARR2 (not yet entered) brings a new /flight_plans whose ARR2 route ends at
    r2."""
    listener, commands, _ = simulator
    seen = len(listener.received("/flight_plans"))
    commands.publish(
        AircraftCommand(callsign="ARR2", command_type=AircraftCommand.RUNWAY, runway="36")
    )
    listener.wait_for(
        lambda: len(listener.received("/flight_plans")) > seen, 15, "new flight plans"
    )
    latest = listener.received("/flight_plans")[-1]
    arr2 = plan(latest, "ARR2")
    assert [w.name for w in arr2.route] == ["e1", "m1", "r2"] and arr2.runway == "36"
    assert arr2.destination_node == "r2" and arr2.route[-1].position.z == 0.0


def test_resume_nav_after_a_vector(simulator):
    """ENR1 vectored 40 deg left holds that heading (CONTROL_SPEED once captured); RESUME_NAV puts
    it back in
    LATERAL_NAVIGATION with its remaining waypoints on /aircraft_states."""
    listener, commands, _ = simulator

    def enr1():
        messages = listener.received("/aircraft_states")
        return (
            next((a for a in messages[-1].aircraft if a.callsign == "ENR1"), None)
            if messages
            else None
        )

    listener.wait_for(lambda: enr1() is not None, 40, "ENR1 to appear")
    assert (
        enr1().flight_mode == AircraftState.LATERAL_NAVIGATION
        and list(enr1().route)[-1] == "CHARL"
    )
    commands.publish(
        AircraftCommand(
            callsign="ENR1", command_type=AircraftCommand.HEADING, heading=math.radians(40.0)
        )
    )
    listener.wait_for(
        lambda: enr1().flight_mode == AircraftState.CONTROL_SPEED, 30, "ENR1 holding its heading"
    )
    assert enr1().heading == pytest.approx(math.radians(40.0), abs=1e-6)
    commands.publish(AircraftCommand(callsign="ENR1", command_type=AircraftCommand.RESUME_NAV))
    listener.wait_for(
        lambda: enr1().flight_mode == AircraftState.LATERAL_NAVIGATION,
        15,
        "ENR1 back on its route",
    )
    assert list(enr1().route)[-2:] == ["BRAVO", "CHARL"]
