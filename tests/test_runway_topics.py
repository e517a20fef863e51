"""runway_manager from topics alone: a script publishes the traffic, no simulator runs.

The terminal area is ``data/runway_switch_scenario.yaml``'s (a wind shift makes 27L/R
infeasible about 10:22); the traffic is ten arrivals of this file's own, not the
scenario's generated ones. The script publishes ``/clock`` and ``/aircraft_states`` (held
at 10:00, nobody in the airspace yet), the wind forecast and ``/flight_plans`` built here
message by message; the same ten arrivals, written into a scenario file, are then flown by
the simulator, held at 10:00 (parameter ``hold``). The two schedules must agree. Bad flight
plans (an unknown fix, a duplicate callsign, another frame) are then refused with a
status, and the schedule keeps every arrival.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess
from rosgraph_msgs.msg import Clock

from atm_common.conversions import from_time, header, to_time, wind_field
from atm_common.ros_common import LATCHED
from atm_common.scenario import load_scenario
from atm_msgs.msg import (
    AircraftState,
    AircraftStateArray,
    FlightPlan,
    FlightPlanArray,
    RunwaySchedule,
    Waypoint,
)

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "runway_switch_scenario.yaml"
START = 10 * 3600.0
FOOT, KNOT = 0.3048, 1852.0 / 3600.0
#: (callsign, wake category, ICAO type, entry fix, entry time [min after 10:00])
TRAFFIC = [
    ("KLM601", AircraftState.HEAVY, "B77W", "e1", 6.0),
    ("DAL22", AircraftState.LARGE, "A321", "e2", 7.5),
    ("UAL905", AircraftState.HEAVY, "B789", "e3", 9.0),
    ("JBU311", AircraftState.LARGE, "A320", "e2", 11.0),
    ("N123AB", AircraftState.SMALL, "C172", "e1", 12.0),
    ("AAL88", AircraftState.B757, "B752", "e3", 14.5),
    ("BAW117", AircraftState.HEAVY, "B744", "e2", 17.0),
    ("SWA12", AircraftState.LARGE, "B738", "e1", 21.0),
    ("N77QX", AircraftState.SMALL, "PC12", "e3", 24.0),
    ("AFR6", AircraftState.HEAVY, "A359", "e2", 28.0),
]
WAKE_NAMES = {
    AircraftState.HEAVY: "HEAVY",
    AircraftState.B757: "B757",
    AircraftState.LARGE: "LARGE",
    AircraftState.SMALL: "SMALL",
}
HISTORY = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
MANAGER = {
    "use_sim_time": True,
    "terminal_area": str(SCENARIO),
    "replan_period": 60.0,
    "planning_horizon": 3600.0,
    "switch_window_half_width": 300.0,
}


def flight_plans(frame_id: str = "map") -> FlightPlanArray:
    """The ten arrivals as a flight data processor would send them: graph nodes, entry fix to
    runway node ra."""
    graph = load_scenario(SCENARIO).arrivals.graph
    plans = []
    for callsign, wake, icao_type, entry, minutes in TRAFFIC:
        nodes = graph.shortest_route(entry, "ra")
        plans.append(
            FlightPlan(
                callsign=callsign,
                icao_type=icao_type,
                wake_category=wake,
                kind=FlightPlan.ARRIVAL,
                route=[
                    Waypoint(
                        name=n,
                        position=Point(
                            x=float(graph.positions[n][0]),
                            y=float(graph.positions[n][1]),
                            z=9000 * FOOT if n != "ra" else 0.0,
                        ),
                    )
                    for n in nodes
                ],
                requested_altitude=9000 * FOOT,
                requested_speed=250 * KNOT,
                entry_fix=entry,
                expected_entry_time=START + 60.0 * minutes,
                destination_node="ra",
                runway="27L",
            )
        )
    return FlightPlanArray(header=header(START, frame_id), plans=plans)


def complete(listener: Listener) -> list[RunwaySchedule]:
    expected = {t[0] for t in TRAFFIC}
    return [
        s
        for s in listener.received("/runway/schedule")
        if s.status == RunwaySchedule.OK and {a.callsign for a in s.arrivals} == expected
    ]


def table(schedule: RunwaySchedule) -> dict[str, tuple[float, str, tuple[int, ...]]]:
    return {
        a.callsign: (a.landing_time.sec + a.landing_time.nanosec * 1e-9, a.runway, tuple(a.holds))
        for a in schedule.arrivals
    }


def diagnostics(listener: Listener) -> list[dict[str, str]]:
    return [
        {kv.key: kv.value for kv in status.values}
        for message in listener.received("/diagnostics")
        for status in message.status
        if status.name == "atm_runway: runway_manager"
    ]


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    """runway_manager fed by this script; then bad flight plans; the records."""
    logs = tmp_path_factory.mktemp("runway_topics")
    listener = Listener("runway_topics_listener")
    listener.subscribe(RunwaySchedule, "/runway/schedule", HISTORY)
    listener.subscribe(DiagnosticArray, "/diagnostics", 100)
    node = listener.node
    clock = node.create_publisher(Clock, "/clock", 10)
    states = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    wind = node.create_publisher(
        type(wind_field(load_scenario(SCENARIO).wind, START, "map")), "/wind", LATCHED
    )
    plans = node.create_publisher(FlightPlanArray, "/flight_plans", LATCHED)
    manager = NodeProcess("atm_runway", "runway_manager", MANAGER, logs / "runway_manager.log")
    stop = threading.Event()
    now = [START]

    # a surveillance feed standing still: the clock and an empty airspace, 5 Hz wall
    def feed() -> None:
        while not stop.wait(0.2):
            clock.publish(Clock(clock=to_time(now[0])))
            states.publish(AircraftStateArray(header=header(now[0], "map")))

    feeder = threading.Thread(target=feed, daemon=True)
    try:
        manager.wait_for_output("terminal area of", 60.0)
        wind.publish(wind_field(load_scenario(SCENARIO).wind, START, "map"))
        plans.publish(flight_plans())
        feeder.start()
        listener.wait_for(
            lambda: complete(listener), 120.0, "a schedule of the ten scripted arrivals"
        )
        good = complete(listener)[0]
        # Bad flight plans: one arrival routed over an unknown fix, one callsign twice, then
        # another frame.
        bad = flight_plans()
        bad.plans[0].route[1].name = "NOWHERE"
        bad.plans.append(bad.plans[1])
        plans.publish(bad)
        listener.wait_for(
            lambda: any(d.get("flight_plans_rejected") == "2" for d in diagnostics(listener)),
            60.0,
            "the two refused plans on /diagnostics",
        )
        plans.publish(flight_plans(frame_id="earth"))
        manager.wait_for_output("not 'map': ignored", 60.0)
        count = len(listener.received("/runway/schedule"))
        now[0] = START + 90.0  # past the first periodic re-solve (replan_period 60 s)
        # The periodic re-solve on the new clock (the bad plans may have triggered one on the old
        # clock first).
        listener.wait_for(
            lambda: any(
                from_time(s.header.stamp) >= now[0] - 1e-6
                for s in listener.received("/runway/schedule")[count:]
            ),
            120.0,
            "a schedule after the bad plans (periodic re-solve)",
        )
        # A states message stamped an hour before the clock: flagged and counted as stale.
        states.publish(AircraftStateArray(header=header(now[0] - 3600.0, "map")))
        manager.wait_for_output("aircraft states stamped 3600 s behind the clock: stale", 60.0)
        yield {
            "good": good,
            "after": listener.received("/runway/schedule")[count:],
            "diagnostics": diagnostics(listener),
            "output": manager.output(),
            "running": manager.running(),
        }
    finally:
        stop.set()
        manager.stop()
        listener.close()


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """The same ten arrivals flown by the simulator (held at 10:00): the runway manager's first
    full schedule."""
    logs = tmp_path_factory.mktemp("runway_topics_sim")
    document = yaml.safe_load(SCENARIO.read_text())
    document["arrivals"].pop("traffic")
    document["arrivals"]["aircraft"] = [
        {
            "callsign": c,
            "wake": WAKE_NAMES[w],
            "type": t,
            "entry_node": e,
            "entry_time": f"10:{int(m):02d}:{int(round(60 * (m % 1))):02d}",
        }
        for c, w, t, e, m in TRAFFIC
    ]
    scenario = logs / "ten_arrivals.yaml"
    scenario.write_text(yaml.safe_dump(document))
    listener = Listener("runway_topics_sim_listener")
    listener.subscribe(RunwaySchedule, "/runway/schedule", HISTORY)
    manager = NodeProcess(
        "atm_runway",
        "runway_manager",
        {**MANAGER, "terminal_area": str(scenario)},
        logs / "runway_manager.log",
    )
    simulator = None
    try:
        manager.wait_for_output("terminal area of", 60.0)
        simulator = NodeProcess(
            "atm_sim",
            "simulator",
            {"scenario": str(scenario), "hold": True},
            logs / "simulator.log",
        )
        listener.wait_for(
            lambda: complete(listener), 120.0, "a schedule of the ten simulated arrivals"
        )
        yield complete(listener)[0]
    finally:
        for process in (simulator, manager):
            if process is not None:
                process.stop()
        listener.close()


def test_the_scripted_traffic_is_scheduled_as_the_simulated_one(scripted, simulated):
    scripted_table, simulated_table = table(scripted["good"]), table(simulated)
    assert scripted_table.keys() == simulated_table.keys()
    for callsign, (landing, runway, holds) in scripted_table.items():
        other = simulated_table[callsign]
        assert math.isclose(landing, other[0], abs_tol=1.0), (callsign, landing, other)
        assert (runway, holds) == other[1:], callsign
    assert list(scripted["good"].next_configuration) == list(simulated.next_configuration)


def test_the_scripted_schedule_switches_and_keeps_wake_separation(scripted):
    schedule = scripted["good"]
    assert set(schedule.next_configuration) == {"36L", "36R"}, (
        "the wind shift makes 27L/R infeasible"
    )
    landings = sorted(table(schedule).values())
    by_runway: dict[str, list[float]] = {}
    for landing, runway, _ in landings:
        by_runway.setdefault(runway, []).append(landing)
    for runway, times in by_runway.items():
        # Table 5.1's least: 1 min
        assert all(b - a >= 59.0 for a, b in zip(times, times[1:])), (runway, times)


def test_bad_flight_plans_are_refused_and_every_arrival_stays_planned(scripted):
    assert scripted["running"]
    assert "rejected" in scripted["output"] and "NOWHERE" in scripted["output"]
    refused = [d for d in scripted["diagnostics"] if d.get("flight_plans_rejected") == "2"]
    assert refused and "previous plan kept" in refused[0]["flight_plan_problem"]
    assert any("not 'map'" in d.get("flight_plan_problem", "") for d in scripted["diagnostics"])
    later = [s for s in scripted["after"] if s.status == RunwaySchedule.OK]
    assert later, "the node kept scheduling"
    assert {a.callsign for a in later[-1].arrivals} == {t[0] for t in TRAFFIC}
