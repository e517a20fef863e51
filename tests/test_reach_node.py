"""Integration test of the reach-avoid node, driven from a scripted topic stream (no simulator)."""

from __future__ import annotations

import math
import time

import pytest
from atm_msgs.msg import AircraftState, AircraftStateArray, ConflictAdvisory, ConflictAdvisoryArray
from atm_msgs.srv import QueryPolicy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from atm_reach.problems import PROBLEMS
from atm_reach.tables import save_table
from ros_helpers import Listener, NodeProcess, call_service

SPEED = 5000.0 / 60.0          # the conflict table's 5 km/min [m/s]
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def aircraft(callsign: str, east: float, north: float, heading: float, altitude: float = 10_000.0,
             speed: float = SPEED) -> AircraftState:
    return AircraftState(callsign=callsign, position=Point(x=east, y=north, z=altitude), heading=heading,
                         true_airspeed=speed, flight_mode=AircraftState.CONTROL_HEADING)


def states(*members: AircraftState, frame: str = "map") -> AircraftStateArray:
    message = AircraftStateArray(aircraft=list(members))
    message.header.frame_id = frame
    return message


@pytest.fixture(scope="module")
def small_table(tmp_path_factory):
    problem = PROBLEMS["conflict-small"]
    path = tmp_path_factory.mktemp("tables") / "conflict-small.atmr"
    save_table(problem.build(problem.defaults, None), path)
    return path


@pytest.fixture(scope="module")
def reach_node(small_table, tmp_path_factory):
    listener = Listener("reach_test_listener")
    listener.subscribe(ConflictAdvisoryArray, "/conflict_advisories", LATCHED)
    listener.subscribe(DiagnosticArray, "/diagnostics", 10)
    publisher = listener.node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
    process = NodeProcess("atm_reach", "reach_avoid", {
        "conflict_table": str(small_table), "tick_period": 0.2, "weather_rebuild": False, "report_threshold": 0.0,
    }, tmp_path_factory.mktemp("reach") / "reach_avoid.log")
    try:
        assert client.wait_for_service(timeout_sec=30.0), "query service did not appear"
        listener.wait_for(lambda: publisher.get_subscription_count() > 0, 15, "the node's state subscription")
        yield listener, publisher, client, process
    finally:
        code = process.stop()
        listener.close()
        assert code == 0, f"reach_avoid exited with {code} on SIGINT:\n{process.output()[-3000:]}"


def call(client, **fields) -> QueryPolicy.Response:
    return call_service(client, QueryPolicy.Request(**fields))


def latest_advisories(listener, after: float) -> list[ConflictAdvisory] | None:
    """Advisories from a message received after wall time ``after`` (the listener records arrival order)."""
    received = listener.received("/conflict_advisories")
    return received[-1].advisories if received and time.monotonic() > after else None


def test_query_service_statuses(reach_node):
    """In-domain states get OK with a probability in [0, 1]; outside, NaN and unknown tables get their status."""
    _, _, client, _ = reach_node
    inside = call(client, relative_x=8000.0, relative_y=0.0, relative_heading=math.pi)
    assert inside.status == QueryPolicy.Response.OK and inside.in_domain
    assert 0.9 < inside.probability <= 1.0, "a head-on encounter 8 km apart cannot be escaped in 1.2 min"
    assert inside.table_id and "collision" in inside.table_kind
    clear = call(client, relative_x=0.0, relative_y=6500.0, relative_heading=0.0)
    assert clear.status == QueryPolicy.Response.OK and clear.probability < 0.01
    outside = call(client, relative_x=50_000.0, relative_y=0.0, relative_heading=0.0)
    assert outside.status == QueryPolicy.Response.OUT_OF_DOMAIN and not outside.in_domain
    broken = call(client, relative_x=math.nan, relative_y=0.0, relative_heading=0.0)
    assert broken.status == QueryPolicy.Response.INVALID_INPUT
    for heading in (math.inf, -math.inf, math.nan):
        spinning = call(client, relative_x=8000.0, relative_y=0.0, relative_heading=heading)
        assert spinning.status == QueryPolicy.Response.INVALID_INPUT and math.isnan(spinning.probability)
    wrapped = call(client, relative_x=8000.0, relative_y=0.0, relative_heading=-math.pi)
    assert wrapped.status == QueryPolicy.Response.OK and wrapped.probability == inside.probability
    late = call(client, relative_x=8000.0, relative_y=0.0, relative_heading=math.pi, steps_to_go=999)
    assert late.status == QueryPolicy.Response.INVALID_INPUT
    missing = call(client, table="nosuch", relative_x=0.0, relative_y=0.0, relative_heading=0.0)
    assert missing.status == QueryPolicy.Response.NO_TABLE


def test_collision_course_alerts_and_separated_pair_does_not(reach_node):
    """Two aircraft head-on 8 km apart get a high collision probability; a pair flying parallel
    6.5 km apart a low one; pairs far apart, at other altitudes or beyond the table's grid get none."""
    listener, publisher, _, _ = reach_node
    scene = states(
        aircraft("HEAD1", 0.0, 0.0, 0.0), aircraft("HEAD2", 8000.0, 0.0, math.pi),
        aircraft("PAR1", 0.0, 100_000.0, math.pi / 2), aircraft("PAR2", -6500.0, 100_000.0, math.pi / 2),
        aircraft("FAR1", 300_000.0, 0.0, 0.0), aircraft("HIGH1", 1000.0, 0.0, 0.0, altitude=12_000.0),
        # In range (30 km) but beyond the table's grid: no advice.
        aircraft("OUT1", 0.0, 200_000.0, 0.0), aircraft("OUT2", 30_000.0, 200_000.0, 0.0),
    )
    sent = time.monotonic()
    publisher.publish(scene)

    def by_pair():
        advisories = latest_advisories(listener, sent)
        return {(a.ownship, a.intruder): a for a in advisories} if advisories else {}

    listener.wait_for(lambda: ("HEAD1", "HEAD2") in by_pair() and ("PAR1", "PAR2") in by_pair(), 15,
                      "advisories for both pairs")
    pairs = by_pair()
    assert set(pairs) == {("HEAD1", "HEAD2"), ("HEAD2", "HEAD1"), ("PAR1", "PAR2"), ("PAR2", "PAR1")}
    head = pairs[("HEAD1", "HEAD2")]
    assert head.status == ConflictAdvisory.OK and head.collision_probability > 0.9
    assert head.relative_x == pytest.approx(8000.0) and head.relative_heading == pytest.approx(math.pi)
    parallel = pairs[("PAR1", "PAR2")]
    # PAR2 is 6.5 km to the left of PAR1 (both heading north), flying the same way.
    assert parallel.relative_y == pytest.approx(6500.0) and parallel.collision_probability < 0.01
    assert parallel.horizon == pytest.approx(12 * 6.0)


def test_bad_input_leaves_the_node_serving(reach_node):
    """NaN states, a foreign frame and an empty array are handled; queries still answer."""
    listener, publisher, client, process = reach_node
    publisher.publish(states(aircraft("NAN1", math.nan, 0.0, 0.0), aircraft("OK1", 0.0, 0.0, 0.0),
                             aircraft("OK2", 8000.0, 0.0, math.pi)))
    publisher.publish(states(aircraft("X", 0.0, 0.0, 0.0), frame="earth"))
    sent = time.monotonic()
    listener.wait_for(lambda: (a := latest_advisories(listener, sent)) is not None
                      and {x.ownship for x in a} == {"OK1", "OK2"}, 10, "advisories without the NaN aircraft")
    publisher.publish(states())
    sent = time.monotonic()
    time.sleep(0.5)
    listener.wait_for(lambda: latest_advisories(listener, sent) == [], 10, "an empty advisory array")

    def diagnostics():
        for array in reversed(listener.received("/diagnostics")):
            for status in array.status:
                if status.name == "atm_reach: reach_avoid":
                    return {kv.key: kv.value for kv in status.values}
        return {}

    listener.wait_for(lambda: int(diagnostics().get("invalid_states", 0)) >= 1
                      and int(diagnostics().get("rejected_messages", 0)) >= 1, 10, "bad input counted")
    assert call(client, relative_x=8000.0, relative_y=0.0, relative_heading=math.pi).status == QueryPolicy.Response.OK
    assert process.running()
    assert "non-finite state for NAN1" in process.output() and "frame 'earth'" in process.output()


def test_tick_period_can_be_changed_while_running(reach_node):
    """Setting tick_period changes how often the node ticks (diagnostics ``ticks`` against their stamps)."""
    listener, _, client, _ = reach_node
    setter = listener.node.create_client(SetParameters, "/reach_avoid/set_parameters")
    assert setter.wait_for_service(timeout_sec=10.0)

    def set_tick_period(seconds: float) -> None:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=seconds)
        result = call_service(setter, SetParameters.Request(parameters=[Parameter(name="tick_period", value=value)]))
        assert result.results[0].successful, result.results[0].reason

    def reports():
        for array in listener.received("/diagnostics"):
            for status in array.status:
                if status.name == "atm_reach: reach_avoid":
                    values = {kv.key: kv.value for kv in status.values}
                    yield array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec, int(values["ticks"])

    def ticks_per_second() -> float:
        """Over the diagnostics reports of the next 2.5 s."""
        start = len(list(reports()))
        listener.wait_for(lambda: len(list(reports())) >= start + 3, 10, "three diagnostics reports")
        window = list(reports())[start:]
        (t0, ticks0), (t1, ticks1) = window[0], window[-1]
        return (ticks1 - ticks0) / (t1 - t0)

    try:
        set_tick_period(0.05)
        time.sleep(0.5)
        fast = ticks_per_second()
        set_tick_period(0.5)
        time.sleep(1.0)
        slow = ticks_per_second()
    finally:
        set_tick_period(0.2)
    assert fast > 10.0 and slow < 3.0, f"{fast:.1f} ticks/s at 0.05 s, {slow:.1f} ticks/s at 0.5 s"
    assert call(client, relative_x=8000.0, relative_y=0.0, relative_heading=math.pi).status == QueryPolicy.Response.OK
