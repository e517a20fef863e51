"""reach_avoid's weather advice for every aircraft, from scripted topics (no simulator).

The script holds the clock at 20:00 and publishes six en-route jets with flight plans and a
forecast of two cells: four routes cross a cell (two bound for the same waypoint, one
slower, one to another waypoint), one passes 150 km clear, one has a NaN position. Truths
of the script's own: which routes cross a cell (the straight legs against the cells'
ellipses grown by the protected radius, sampled every 100 m), which aircraft share a
target and speed class, and that flying straight into a cell is not the best heading.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess
from rosgraph_msgs.msg import Clock

from atm_common.aircraft import AircraftSnapshot
from atm_common.conversions import StateArrayBuilder, flight_plan_array, to_time, weather_forecast
from atm_common.flight_plan import en_route_flight_plan
from atm_common.ros_common import LATCHED
from atm_common.weather import StormCell, ellipse_shape_matrix
from atm_msgs.msg import (
    AircraftState,
    AircraftStateArray,
    FlightPlanArray,
    WeatherAdvisory,
    WeatherAdvisoryArray,
    WeatherForecast,
)
from atm_reach.models.weather import dilated_ellipse_contains

pytestmark = pytest.mark.node

KM = 1000.0
START = 20 * 3600.0
RECORD = QoSProfile(
    depth=500, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
KNOT = 1852.0 / 3600.0
CELLS = [
    StormCell(
        cell_id=11,
        center=np.array([0.0, 0.0]),
        altitude=11_000.0,
        shape_matrix=ellipse_shape_matrix((12 * KM, 30 * KM), 0.0),
        drift=np.array([0.0, 5.0]),
        diffusion=np.eye(2) * 1e6 / 60.0,
        rotation_bound=math.pi / 8,
        protected_radius=8 * KM,
    ),
    StormCell(
        cell_id=12,
        center=np.array([0.0, 250 * KM]),
        altitude=11_000.0,
        shape_matrix=ellipse_shape_matrix((25 * KM, 10 * KM), 0.3),
        drift=np.zeros(2),
        diffusion=np.eye(2) * 1e6 / 60.0,
        rotation_bound=math.pi / 8,
        protected_radius=8 * KM,
    ),
]
#: callsign -> (start (east, north) [m], true airspeed [m/s], waypoints (name, (east, north)))
FLIGHTS = {
    "EAST1": (
        (-150 * KM, 0.0),
        460 * KNOT,
        [("EXIT1", (150 * KM, 0.0)), ("FAR1", (600 * KM, 0.0))],
    ),
    "EAST2": (
        (-170 * KM, 20 * KM),
        470 * KNOT,
        [("EXIT1", (150 * KM, 0.0)), ("FAR1", (600 * KM, 0.0))],
    ),
    "SLOW3": (
        (-120 * KM, -10 * KM),
        300 * KNOT,
        [("EXIT1", (150 * KM, 0.0)), ("FAR1", (600 * KM, 0.0))],
    ),
    "NORTH4": ((-150 * KM, 250 * KM), 450 * KNOT, [("EXIT4", (150 * KM, 250 * KM))]),
    "CLEAR5": ((-150 * KM, -150 * KM), 450 * KNOT, [("EXIT5", (150 * KM, -150 * KM))]),
    "BAD6": ((math.nan, 0.0), 450 * KNOT, [("EXIT1", (150 * KM, 0.0))]),
}


def snapshot(callsign: str) -> AircraftSnapshot:
    start, speed, route = FLIGHTS[callsign]
    target = np.array(route[0][1])
    heading = (
        math.atan2(target[1] - start[1], target[0] - start[0]) if math.isfinite(start[0]) else 0.0
    )
    return AircraftSnapshot(
        callsign=callsign,
        wake_category=2,
        icao_type="A320",
        position=(start[0], start[1], 11_000.0),
        true_airspeed=speed,
        ground_velocity=(speed * math.cos(heading), speed * math.sin(heading), 0.0),
        heading=heading,
        turn_rate=0.0,
        flight_path_angle=0.0,
        mass=65_000.0,
        flight_mode=AircraftState.LATERAL_NAVIGATION,
        route=tuple(n for n, _ in route),
    )


def crosses_weather(callsign: str, look_ahead: float = 1800.0) -> bool:
    """The script's truth: the route flown at the aircraft's speed meets a cell's grown ellipse in
    time."""
    start, speed, route = FLIGHTS[callsign]
    if not math.isfinite(start[0]):
        return False
    points = [np.array(start)] + [np.array(p) for _, p in route]
    t = 0.0
    for a, b in zip(points, points[1:]):
        length = float(np.hypot(*(b - a)))
        for s in np.arange(0.0, length, 100.0):
            if t + s / speed > look_ahead:
                return False
            where = a + (b - a) * s / length
            for cell in CELLS:
                center = cell.center + cell.drift * (t + s / speed)
                if dilated_ellipse_contains(
                    where[None], center, cell.shape_matrix, cell.protected_radius
                )[0]:
                    return True
        t += length / speed
    return False


@pytest.fixture(scope="module")
def run(tmp_path_factory, small_probe_table):
    logs = tmp_path_factory.mktemp("reach_weather")
    listener = Listener("reach_weather_script")
    listener.subscribe(WeatherAdvisoryArray, "/weather_advisories", RECORD)
    listener.subscribe(DiagnosticArray, "/diagnostics", 100)
    node = listener.node
    clock = node.create_publisher(Clock, "/clock", 10)
    states = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    plans = node.create_publisher(FlightPlanArray, "/flight_plans", LATCHED)
    forecasts = node.create_publisher(WeatherForecast, "/weather/forecast", LATCHED)
    reach = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {
            "use_sim_time": True,
            "conflict_table": str(small_probe_table),
            "weather_rebuild": False,
            "weather_grid_spacing": 5000.0,
            "weather_advice_period": 5.0,
        },
        logs / "reach_avoid.log",
    )
    builder = StateArrayBuilder("map")
    stop = threading.Event()

    def feed() -> None:
        while not stop.wait(0.2):
            clock.publish(Clock(clock=to_time(START)))
            states.publish(builder.build([snapshot(c) for c in FLIGHTS], START))

    feeder = threading.Thread(target=feed, daemon=True)
    try:
        reach.wait_for_output("conflict table", 60.0)
        plans.publish(
            flight_plan_array(
                [
                    en_route_flight_plan(
                        c, "A320", 2, tuple((n, np.array(p)) for n, p in route), 11_000.0, speed
                    )
                    for c, (_, speed, route) in FLIGHTS.items()
                ],
                START,
                "map",
            )
        )
        feeder.start()
        times = START + 300.0 * np.arange(7)
        snapshots = [
            [
                StormCell(**{**c.__dict__, "center": c.center + c.drift * (t - START)})
                for c in CELLS
            ]
            for t in times
        ]
        forecasts.publish(weather_forecast(times, snapshots, START, 5, 300.0, "map"))

        def complete() -> bool:
            received = listener.received("/weather_advisories")
            return (
                bool(received)
                and received[-1].forecast_id == 5
                and received[-1].advisories
                and all(a.status == WeatherAdvisory.OK for a in received[-1].advisories)
            )

        listener.wait_for(complete, 240.0, "every affected aircraft advised")
        # A states message stamped an hour before the clock: flagged and counted as stale.
        states.publish(builder.build([snapshot(c) for c in FLIGHTS], START - 3600.0))
        reach.wait_for_output("aircraft states stamped 3600 s behind the clock: stale", 60.0)
        yield {
            "messages": listener.received("/weather_advisories"),
            "output": reach.output(),
            "running": reach.running(),
        }
    finally:
        stop.set()
        reach.stop()
        listener.close()


def test_exactly_the_aircraft_whose_routes_meet_the_weather_are_advised(run):
    final = run["messages"][-1]
    expected = {c for c in FLIGHTS if crosses_weather(c)}
    assert expected == {"EAST1", "EAST2", "SLOW3", "NORTH4"}, expected
    assert {a.callsign for a in final.advisories} == expected
    assert final.header.stamp.sec == int(START) and final.header.frame_id == "map"


def test_advice_content(run):
    advisories = {a.callsign: a for a in run["messages"][-1].advisories}
    for advisory in advisories.values():
        assert (
            0.0 <= advisory.probability <= 1.0 and 0.0 <= advisory.recommended_probability <= 1.0
        )
        assert advisory.recommended_probability >= advisory.probability - 0.02
        assert advisory.time_to_weather > 0.0 and advisory.table_id.startswith("forecast-5:")
    assert advisories["EAST1"].target_waypoint == "EXIT1" and list(
        advisories["EAST1"].cell_ids
    ) == [11]
    assert (
        list(advisories["NORTH4"].cell_ids) == [12]
        and advisories["NORTH4"].target_waypoint == "EXIT4"
    )
    # One table per target and speed class: EAST1 and EAST2 share one; the slower SLOW3 and NORTH4
    # have their own.
    assert advisories["EAST1"].table_id == advisories["EAST2"].table_id
    assert len({advisories[c].table_id for c in ("EAST1", "SLOW3", "NORTH4")}) == 3
    # Straight into the cell is not the best heading.
    east = advisories["EAST1"]
    assert abs(
        math.remainder(east.recommended_heading - east.heading, 2 * math.pi)
    ) > math.radians(5)


def test_advice_comes_first_pending_then_complete_and_bad_states_are_left_out(run):
    assert any(
        a.status == WeatherAdvisory.TABLE_PENDING for m in run["messages"] for a in m.advisories
    )
    assert all(a.callsign != "BAD6" for m in run["messages"] for a in m.advisories)
    assert "all advised" in run["output"] and run["running"]
