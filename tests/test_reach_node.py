"""Integration tests of the reach-avoid node, driven from scripted topics (no simulator).

The test plays the surveillance picture: it publishes states stamped on its own sim time
and flight plans, waits for the node's advisories of each snapshot, flies the vectors and
resumes the node sent (a small kinematic world), and steps on.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from kinematics import SPEED, Flight, straight
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_helpers import Listener, NodeProcess, advisories_at, call_service, latest_status

from atm_common.ros_common import COMMANDS, LATCHED
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    ConflictAdvisory,
    ConflictAdvisoryArray,
    FlightPlan,
    FlightPlanArray,
    Waypoint,
)
from atm_msgs.srv import QueryPolicy
from atm_reach.models.probe import KNOT, ProbeParameters

pytestmark = pytest.mark.node

REACH_STATUS = "atm_reach: reach_avoid"

RADIUS = ProbeParameters().small().protected_radius
STEP = 5.0  # sim seconds between snapshots


def aircraft(
    callsign: str,
    east: float,
    north: float,
    heading: float,
    altitude: float = 10_000.0,
    speed: float = SPEED,
    route: tuple[str, ...] = (),
    mode: int = AircraftState.LATERAL_NAVIGATION,
) -> AircraftState:
    return AircraftState(
        callsign=callsign,
        position=Point(x=east, y=north, z=altitude),
        heading=heading,
        true_airspeed=speed,
        flight_mode=mode,
        route=list(route),
    )


def states(*members: AircraftState, frame: str = "map", stamp: float = 0.0) -> AircraftStateArray:
    message = AircraftStateArray(aircraft=list(members))
    message.header.frame_id = frame
    message.header.stamp.sec = int(stamp)
    message.header.stamp.nanosec = int(round((stamp - int(stamp)) * 1e9))
    return message


@pytest.fixture(scope="module")
def reach_node(small_probe_table, tmp_path_factory):
    listener = Listener("reach_test_listener")
    listener.subscribe(ConflictAdvisoryArray, "/conflict_advisories", LATCHED)
    listener.subscribe(AircraftCommand, "/aircraft_commands", COMMANDS)
    listener.subscribe(DiagnosticArray, "/diagnostics", 10)
    publisher = listener.node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    plans = listener.node.create_publisher(FlightPlanArray, "/flight_plans", LATCHED)
    client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
    process = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {
            "conflict_table": str(small_probe_table),
            "tick_period": 0.05,
            "weather_rebuild": False,
            "auto_resolve": True,
        },
        tmp_path_factory.mktemp("reach") / "reach_avoid.log",
    )
    try:
        assert client.wait_for_service(timeout_sec=30.0), "query service did not appear"
        listener.wait_for(
            lambda: publisher.get_subscription_count() > 0, 15, "the node's state subscription"
        )
        yield listener, publisher, plans, client, process
    finally:
        code = process.stop()
        listener.close()
        assert code == 0, f"reach_avoid exited with {code} on SIGINT:\n{process.output()[-3000:]}"


def call(client, **fields) -> QueryPolicy.Response:
    return call_service(client, QueryPolicy.Request(**fields))


class World:
    """Flights with named waypoints, flown closed loop against the node."""

    def __init__(self, listener, publisher, plans, flights: list[Flight], start: float) -> None:
        self.listener, self.publisher = listener, publisher
        self.flights = flights
        self.time = start
        self.names = {
            f.callsign: [f"{f.callsign}W{k}" for k in range(len(f.route))] for f in flights
        }
        plans.publish(
            FlightPlanArray(
                header=states(frame="map").header,
                plans=[
                    FlightPlan(
                        callsign=f.callsign,
                        icao_type="A320",
                        kind=FlightPlan.EN_ROUTE,
                        requested_speed=f.speed,
                        requested_altitude=10_000.0,
                        route=[
                            Waypoint(
                                name=n, position=Point(x=float(p[0]), y=float(p[1]), z=10_000.0)
                            )
                            for n, p in zip(self.names[f.callsign], f.route)
                        ],
                    )
                    for f in flights
                ],
            )
        )
        self.commands: dict[str, list[AircraftCommand]] = {f.callsign: [] for f in flights}
        self._seen = len(listener.received("/aircraft_commands"))
        self.separation: dict[tuple[str, str], float] = {}
        self.advisories: list[list[ConflictAdvisory]] = []

    def snapshot(self) -> AircraftStateArray:
        members = []
        for flight in self.flights:
            remaining = self.names[flight.callsign][-len(flight.route) :]
            mode = (
                AircraftState.CONTROL_HEADING
                if flight.vector is not None
                else AircraftState.LATERAL_NAVIGATION
            )
            members.append(
                aircraft(
                    flight.callsign,
                    *flight.position,
                    flight.heading,
                    speed=flight.speed,
                    route=tuple(remaining),
                    mode=mode,
                )
            )
        return states(*members, stamp=self.time)

    def fly(self, duration: float) -> None:
        for _ in range(int(duration / STEP)):
            self.publisher.publish(self.snapshot())
            self.listener.wait_for(
                lambda: advisories_at(self.listener, self.time) is not None,
                30,
                f"advisories of the snapshot at {self.time:.0f} s",
            )
            self.advisories.append(advisories_at(self.listener, self.time))
            # commands of the same tick, published just before the advisories
            time.sleep(0.05)
            for command in self.listener.received("/aircraft_commands")[self._seen :]:
                flight = next((f for f in self.flights if f.callsign == command.callsign), None)
                assert flight is not None, f"a command for {command.callsign}, not in this world"
                self.commands[flight.callsign].append(command)
                if command.command_type == AircraftCommand.HEADING:
                    flight.vector = command.heading
                elif command.command_type == AircraftCommand.RESUME_NAV:
                    flight.vector = None
                else:
                    raise AssertionError(f"unexpected command type {command.command_type}")
            self._seen = len(self.listener.received("/aircraft_commands"))
            for flight in self.flights:
                flight.step(STEP)
            self.time += STEP
            for a in range(len(self.flights)):
                for b in range(a + 1, len(self.flights)):
                    key = (self.flights[a].callsign, self.flights[b].callsign)
                    gap = float(
                        np.linalg.norm(self.flights[a].position - self.flights[b].position)
                    )
                    self.separation[key] = min(self.separation.get(key, math.inf), gap)


def test_query_service_statuses(reach_node):
    """The probe answers a pair from its relative state and speeds: probability, every action, the
    advice."""
    _, _, _, client, _ = reach_node
    head_on = call(
        client,
        relative_x=80_000.0,
        relative_y=1000.0,
        relative_heading=math.pi,
        own_speed=SPEED,
        intruder_speed=SPEED,
    )
    assert head_on.status == QueryPolicy.Response.OK and head_on.in_domain
    assert head_on.probability > 0.9 and "collision" in head_on.table_kind and head_on.table_id
    assert len(head_on.action_values) == len(head_on.action_heading_changes) > 10
    # away from the intruder
    assert head_on.heading_change < 0 and head_on.maneuver == ConflictAdvisory.RIGHT
    chosen = head_on.action_heading_changes.index(head_on.heading_change)
    assert head_on.action_values[chosen] <= 0.002
    clear = call(client, relative_x=80_000.0, relative_y=20_000.0, relative_heading=math.pi)
    assert (
        clear.status == QueryPolicy.Response.OK
        and clear.probability < 1e-6
        and clear.heading_change == 0.0
    )
    slow = call(
        client, relative_x=80_000.0, relative_y=0.0, relative_heading=math.pi, own_speed=150 * KNOT
    )
    assert slow.status == QueryPolicy.Response.OUT_OF_DOMAIN and "speeds" in slow.status_message
    for bad in (
        dict(relative_x=math.nan),
        dict(relative_heading=math.inf),
        dict(intruder_speed=-math.inf),
    ):
        fields = dict(relative_x=8000.0, relative_y=0.0, relative_heading=math.pi, **{})
        fields.update(bad)
        answer = call(client, **fields)
        assert answer.status == QueryPolicy.Response.INVALID_INPUT and math.isnan(
            answer.probability
        )
    missing = call(client, table="nosuch", relative_x=0.0, relative_y=0.0, relative_heading=0.0)
    assert missing.status == QueryPolicy.Response.NO_TABLE


def test_head_on_pair_one_turn_then_one_resume(reach_node):
    """Both aircraft are the node's: they share the resolution, one vector and one resume each."""
    listener, publisher, plans, _, _ = reach_node
    a = straight("AAA1", (0.0, 0.0), (300e3, 0.0))
    b = straight("BBB2", (160e3, 1000.0), (-140e3, 1000.0))
    world = World(listener, publisher, plans, [a, b], start=1000.0)
    world.fly(800.0)
    assert world.separation[("AAA1", "BBB2")] >= RADIUS
    for flight in (a, b):
        kinds = [c.command_type for c in world.commands[flight.callsign]]
        assert kinds == [AircraftCommand.HEADING, AircraftCommand.RESUME_NAV], (
            "one turn, one resume, no chatter"
        )
        to_waypoint = math.atan2(*(flight.route[0] - flight.position)[::-1])
        assert flight.vector is None and abs(
            math.remainder(flight.heading - to_waypoint, 2 * math.pi)
        ) < math.radians(1), "direct to the next waypoint again"
        turn = math.remainder(
            world.commands[flight.callsign][0].heading - (0.0 if flight is a else math.pi),
            2 * math.pi,
        )
        assert -math.radians(10) <= turn < 0, "a small turn to the right, away from the other"
    # The advisories said so: a resolution advisory, its change, the closest approach and every
    # action.
    resolution = [
        x
        for snapshot in world.advisories
        for x in snapshot
        if x.alert_level == ConflictAdvisory.RESOLUTION_ADVISORY
    ]
    assert {x.ownship for x in resolution} == {"AAA1", "BBB2"}
    first = resolution[0]
    assert first.heading_change < 0.0 and abs(first.heading_change) <= math.radians(10)
    assert first.distance_at_closest_approach < RADIUS and first.time_to_closest_approach >= 240.0
    assert len(first.action_values) == len(first.action_heading_changes) > 10


def test_three_aircraft_encounter(reach_node):
    listener, publisher, plans, _, _ = reach_node
    own = straight("OWN1", (0.0, 300e3), (300e3, 300e3))
    ahead = straight("HEAD", (150e3, 301.5e3), (-150e3, 301.5e3))
    crossing = straight("CROS", (75e3, 220e3), (75e3, 520e3))
    world = World(listener, publisher, plans, [own, ahead, crossing], start=3000.0)
    world.fly(900.0)
    assert min(world.separation.values()) >= RADIUS, world.separation
    assert max(len(c) for c in world.commands.values()) <= 2
    assert any(world.commands.values())


def test_speed_outside_the_table_gets_a_clear_status_and_no_advice(reach_node):
    listener, publisher, plans, _, _ = reach_node
    jet = straight("JET1", (0.0, -300e3), (300e3, -300e3))
    slow = straight("SLOW", (60e3, -299.5e3), (-240e3, -299.5e3), speed=150 * KNOT)
    world = World(listener, publisher, plans, [jet, slow], start=5000.0)
    world.fly(60.0)
    assert not any(world.commands.values())
    pair = next(x for x in world.advisories[-1] if (x.ownship, x.intruder) == ("JET1", "SLOW"))
    assert pair.status == ConflictAdvisory.OUT_OF_TABLE_SPEEDS
    assert pair.alert_level == ConflictAdvisory.CLEAR and math.isnan(pair.collision_probability)
    assert not pair.action_values and "speed" in pair.status_message


def test_bad_input_leaves_the_node_serving(reach_node):
    """NaN states, a duplicated callsign, a foreign frame and an empty array are handled; queries
    still answer."""
    listener, publisher, _, client, process = reach_node
    publisher.publish(
        states(
            aircraft("NAN1", math.nan, 0.0, 0.0),
            aircraft("OK1", 0.0, 0.0, 0.0),
            aircraft("OK2", 60_000.0, 0.0, math.pi),
            aircraft("OK2", 0.0, 0.0, 0.0),
            stamp=7000.0,
        )
    )
    listener.wait_for(
        lambda: advisories_at(listener, 7000.0) is not None, 10, "advisories of the bad snapshot"
    )
    advised = advisories_at(listener, 7000.0)
    # OK1 is vectored first; OK2 then sees it turning away and needs no advisory of its own.
    assert "OK1" in {x.ownship for x in advised} and {x.ownship for x in advised} <= {"OK1", "OK2"}
    pair = next(x for x in advised if x.ownship == "OK1")
    assert pair.relative_x == pytest.approx(60_000.0), (
        "the first state of a repeated callsign is kept"
    )
    publisher.publish(states(aircraft("X", 0.0, 0.0, 0.0), frame="earth", stamp=7001.0))
    publisher.publish(states(stamp=7002.0))
    listener.wait_for(lambda: advisories_at(listener, 7002.0) == [], 10, "an empty advisory array")
    assert advisories_at(listener, 7001.0) is None
    listener.wait_for(
        lambda: (
            int(latest_status(listener, REACH_STATUS).get("invalid_states", 0)) >= 1
            and int(latest_status(listener, REACH_STATUS).get("rejected_messages", 0)) >= 1
            and int(latest_status(listener, REACH_STATUS).get("duplicate_callsigns", 0)) >= 1
        ),
        10,
        "bad input counted",
    )
    assert (
        call(client, relative_x=8000.0, relative_y=0.0, relative_heading=math.pi).status
        == QueryPolicy.Response.OK
    )
    assert process.running()
    output = process.output()
    assert (
        "non-finite state for NAN1" in output
        and "frame 'earth'" in output
        and "given twice" in output
    )


def test_thresholds_are_checked_when_set(reach_node):
    listener, _, _, _, _ = reach_node
    setter = listener.node.create_client(SetParameters, "/reach_avoid/set_parameters")
    assert setter.wait_for_service(timeout_sec=10.0)

    def set_double(name: str, value: float):
        parameter = Parameter(
            name=name,
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value),
        )
        return call_service(setter, SetParameters.Request(parameters=[parameter])).results[0]

    # above the alert threshold: no hysteresis
    refused = set_double("resume_threshold", 0.5)
    assert not refused.successful and "alert_off" in refused.reason
    assert set_double("min_hold", 30.0).successful
    assert set_double("min_hold", 60.0).successful
