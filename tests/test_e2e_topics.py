"""Every node works from its topics alone: no simulator, a script plays its part.

The script publishes ``/clock`` (10x real time from 20:00), ``/aircraft_states``
(scripted en-route aircraft and the arrivals of ``data/e2e_restart.yaml`` flying their
default route at nominal speed), the arrivals' ``/flight_plans``, one ``/wind`` forecast
and one ``/weather/forecast``, all built with ``atm_common.conversions``; reach_avoid,
runway_manager and trajectory_planner run
as real processes on that clock. What comes back is checked against the script's own
truths:

* reach_avoid (on a conflict probe at the thesis's 5 km radius for 100-200 kt, advisories
  only: the script does not fly commands) advises the head-on pair with the relative
  state the script placed it in and a collision probability near 1 (8 km apart at a
  closing 10 km/min, the 5 km disc is 18 s away: the wind's relative displacement in
  that time has a standard deviation of about 130 m), nothing for the pair 60 km apart
  (the disc is 330 s away at that closing speed, beyond the 5 min look-ahead), stamps
  its advisories with the script's clock, and builds its weather table from the script's
  forecast (the answer names its id);
* runway_manager schedules every arrival in the air, none earlier than its remaining
  path flown at the fastest speed allowed, with Table 5.1 separation on each runway
  (short only between two frozen landings, and then named in the schedule's message:
  the scripted aircraft ignore the commands), and plans the switch to 31L/R that the
  script's wind (tailwind on 22L/R from about 20:05) calls for: the scenario file's own
  wind is steady and calls for none;
* trajectory_planner (standing request for WX1, an A320 the script flies east at FL360
  towards the forecast cell) publishes a plan made from the script's forecast and clock,
  to the goal, that keeps every sample outside the cell's ellipse grown by its protected
  radius at the sample's time (the cell moved with its forecast drift), checked here
  point by point.
"""

from __future__ import annotations

import math
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess, call_service
from rosgraph_msgs.msg import Clock

from atm_common.aircraft import AircraftSnapshot
from atm_common.airspace import LANDING_SPEED
from atm_common.conversions import (
    StateArrayBuilder,
    flight_plan_array,
    to_time,
    weather_forecast,
    wind_field,
)
from atm_common.conversions import from_time as seconds
from atm_common.flight_plan import arrival_flight_plan
from atm_common.ros_common import LATCHED
from atm_common.scenario import load_scenario
from atm_common.units import KNOT, compass_to_yaw
from atm_common.weather import StormCell, ellipse_shape_matrix
from atm_common.wind import PolynomialWind, WindModel
from atm_msgs.msg import (
    AircraftState,
    AircraftStateArray,
    ConflictAdvisoryArray,
    FlightPlanArray,
    RunwaySchedule,
    TrajectoryPlan,
    WeatherForecast,
    WindField,
)
from atm_msgs.srv import QueryPolicy
from atm_reach.models.probe import ProbeParameters
from atm_reach.problems import build_table
from atm_reach.tables import save_table
from atm_runway.separation import RUNWAY_SEPARATION
from atm_trajectory.planner import PlannerSettings

pytestmark = pytest.mark.e2e

SCENARIO = Path(__file__).parent / "data" / "e2e_restart.yaml"
SEED = 0
START = 20 * 3600.0
SIM_STEP = 0.5  # [s of sim time] per clock tick
TICK = 0.05  # [wall s] between clock ticks: 10x real time
FORECAST_ID = 42
SPEED = 5000.0 / 60.0  # the thesis's 5 km/min (162 kt) [m/s]
#: The conflict probe at the thesis's 5 km radius for 100-200 kt (the script's aircraft fly 162
#: kt).
PROBE = replace(ProbeParameters.thesis_radius(), speed_range=(100.0 * KNOT, 200.0 * KNOT))
SPEED_TOLERANCE = 0.12  # runway_manager's default: speeds within nominal (1 -/+ this)
HALF_WIDTH = 300.0
RECORD = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)


def en_route(callsign: str, east: float, north: float, heading: float) -> AircraftSnapshot:
    return AircraftSnapshot(
        callsign=callsign,
        wake_category=2,
        icao_type="A320",
        position=(east, north, 10_000.0),
        true_airspeed=SPEED,
        ground_velocity=(SPEED * math.cos(heading), SPEED * math.sin(heading), 0.0),
        heading=heading,
        turn_rate=0.0,
        flight_path_angle=0.0,
        mass=65_000.0,
        flight_mode=AircraftState.CONTROL_SPEED,
    )


#: WX1: flies east at FL360 from 100 km west of the forecast cell, to a goal beyond it.
WX1_START = np.array([-650_000.0, -215_000.0])
WX1_SPEED = 231.5  # Mach 0.78 at FL360 [m/s]
WX1_GOAL = (-250_000.0, -215_000.0)
CELL_CENTER = np.array([-550e3, -215e3])
CELL_DRIFT = np.array([0.0, 15 * KNOT])
CELL_AXES = (21.1e3, 7.2e3)
CELL_PROTECTED = 8e3
#: Head-on 8 km apart (HEAD2 ahead of HEAD1, heading back at it), and a pair 60 km apart.
EN_ROUTE = [
    en_route("HEAD1", -300_000.0, 0.0, 0.0),
    en_route("HEAD2", -292_000.0, 0.0, math.pi),
    en_route("FAR1", -300_000.0, 100_000.0, 0.0),
    en_route("FAR2", -240_000.0, 100_000.0, math.pi),
]


class Script:
    """The simulator's topics, from a timer on the listener's executor."""

    def __init__(self, listener: Listener) -> None:
        scenario = load_scenario(SCENARIO, seed=SEED)
        self.graph = scenario.arrivals.graph
        self.flight_plans = scenario.arrivals.aircraft
        self.default_runway = scenario.arrivals.default_runway
        self.frame = scenario.frame_id
        self.now = START
        self.lock = threading.Lock()
        self.states = StateArrayBuilder(self.frame)
        node = listener.node
        self.clock_pub = node.create_publisher(Clock, "/clock", 10)
        self.states_pub = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
        self.wind_pub = node.create_publisher(WindField, "/wind", LATCHED)
        self.forecast_pub = node.create_publisher(WeatherForecast, "/weather/forecast", LATCHED)
        self.plans_pub = node.create_publisher(FlightPlanArray, "/flight_plans", LATCHED)
        runway_node = self.graph.runway_node_of(self.default_runway)
        self.plans_pub.publish(
            flight_plan_array(
                [
                    arrival_flight_plan(
                        spec,
                        self.graph.shortest_route(spec.entry_node, runway_node),
                        self.default_runway,
                        self.graph,
                        scenario.arrivals.entry_altitude,
                        math.radians(3.0),
                    )
                    for spec in self.flight_plans
                ],
                self.now,
                self.frame,
            )
        )
        self.wind = self._wind()
        self.wind_pub.publish(wind_field(self.wind, self.now, self.frame))
        self.forecast_pub.publish(self._forecast())
        self.timer = node.create_timer(TICK, self._tick)

    @staticmethod
    def _wind() -> WindModel:
        """From 250 deg / 8 kt at 20:00 to 040 deg / 16 kt at 20:10: a tailwind on 22L/R, a
        crosswind on 31L/R."""
        frames = []
        for from_deg, knots in ((250.0, 8.0), (40.0, 16.0)):
            towards = compass_to_yaw(from_deg + 180.0)
            speed = knots * KNOT
            frames.append(
                PolynomialWind(
                    0, np.array([speed * math.cos(towards)]), np.array([speed * math.sin(towards)])
                )
            )
        return WindModel(
            origin=(0.0, 0.0),
            length_scale=100_000.0,
            domain=(-700e3, 200e3, -350e3, 250e3),
            keyframe_times=np.array([START, START + 600.0]),
            keyframes=tuple(frames),
            forecast_std=3 * KNOT,
            sigma=0.0,
            beta=1e-4,
            sample_period=6.0,
        )

    def _forecast(self) -> WeatherForecast:
        cell = StormCell(
            cell_id=1,
            center=CELL_CENTER.copy(),
            altitude=11_000.0,
            shape_matrix=ellipse_shape_matrix(CELL_AXES, 0.0),
            drift=CELL_DRIFT.copy(),
            diffusion=np.eye(2) * 1e6 / 60.0,
            rotation_bound=math.pi / 6,
            protected_radius=CELL_PROTECTED,
        )
        times = self.now + 300.0 * np.arange(7)
        snapshots = [
            [StormCell(**{**cell.__dict__, "center": cell.center + cell.drift * (t - times[0])})]
            for t in times
        ]
        return weather_forecast(times, snapshots, self.now, FORECAST_ID, 300.0, self.frame)

    def arrivals(self, now: float) -> list[AircraftSnapshot]:
        """Arrivals that have entered and not landed, flying their default route at nominal
        speed."""
        flying = []
        runway_node = self.graph.runway_node_of(self.default_runway)
        for spec in self.flight_plans:
            if spec.entry_time > now:
                continue
            route = self.graph.shortest_route(spec.entry_node, runway_node)
            elapsed = now - spec.entry_time
            for start, end in zip(route, route[1:]):
                edge = self.graph.edges[(start, end)]
                speed = LANDING_SPEED[spec.wake_category] * edge.speed_factor
                if elapsed < edge.length / speed:
                    break
                elapsed -= edge.length / speed
            else:
                continue  # landed: no longer in the state stream
            progress = speed * elapsed
            a, b = self.graph.positions[start], self.graph.positions[end]
            direction = (b - a) / np.linalg.norm(b - a)
            position = a + direction * progress
            flying.append(
                AircraftSnapshot(
                    callsign=spec.callsign,
                    wake_category=int(spec.wake_category),
                    icao_type=spec.icao_type,
                    position=(float(position[0]), float(position[1]), 2700.0),
                    true_airspeed=speed,
                    ground_velocity=(speed * direction[0], speed * direction[1], 0.0),
                    heading=math.atan2(direction[1], direction[0]),
                    turn_rate=0.0,
                    flight_path_angle=0.0,
                    mass=60_000.0,
                    flight_mode=AircraftState.APPROACH,
                    edge_from=start,
                    edge_to=end,
                    edge_progress=float(progress),
                    route=tuple(route[route.index(end) :]),
                    runway=self.default_runway,
                    entry_time=spec.entry_time,
                )
            )
        return flying

    def _tick(self) -> None:
        with self.lock:
            self.now += SIM_STEP
            now = self.now
        self.clock_pub.publish(Clock(clock=to_time(now)))
        if abs(now - round(now)) < 1e-9:  # states once per sim second
            self.states_pub.publish(
                self.states.build(EN_ROUTE + [self.weather_flight(now)] + self.arrivals(now), now)
            )

    @staticmethod
    def weather_flight(now: float) -> AircraftSnapshot:
        """WX1 flying straight east (it does not obey the planner: the script flies no
        commands)."""
        position = WX1_START + np.array([WX1_SPEED, 0.0]) * (now - START)
        return AircraftSnapshot(
            callsign="WX1",
            wake_category=2,
            icao_type="A320",
            position=(float(position[0]), float(position[1]), 10_972.8),
            true_airspeed=WX1_SPEED,
            ground_velocity=(WX1_SPEED, 0.0, 0.0),
            heading=0.0,
            turn_rate=0.0,
            flight_path_angle=0.0,
            mass=65_000.0,
            flight_mode=AircraftState.CONTROL_SPEED,
        )


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    logs = tmp_path_factory.mktemp("e2e_topics")
    table = logs / "probe-thesis.atmr"
    save_table(build_table("probe-thesis", PROBE.to_dict()), table)
    listener = Listener("e2e_topics_script")
    listener.subscribe(ConflictAdvisoryArray, "/conflict_advisories", RECORD)
    listener.subscribe(RunwaySchedule, "/runway/schedule", RECORD)
    listener.subscribe(TrajectoryPlan, "/trajectory/plan", RECORD)
    query = listener.node.create_client(QueryPolicy, "/reach/query_policy")
    reach = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {
            "use_sim_time": True,
            "conflict_table": str(table),
            "auto_resolve": False,
            "weather_rebuild": True,
            "weather_shape": "[41, 21, 16]",
        },
        logs / "reach_avoid.log",
    )
    manager = NodeProcess(
        "atm_runway",
        "runway_manager",
        {
            "use_sim_time": True,
            "terminal_area": str(SCENARIO),
            "auto_command": True,
            "planning_horizon": 3600.0,
            "switch_window_half_width": HALF_WIDTH,
        },
        logs / "runway_manager.log",
    )
    planner = NodeProcess(
        "atm_trajectory",
        "trajectory_planner",
        {
            "use_sim_time": True,
            "callsign": "WX1",
            "goal": f"[{WX1_GOAL[0]}, {WX1_GOAL[1]}]",
            "auto_command": False,
        },
        logs / "trajectory_planner.log",
    )
    planner.wait_for_output("ready", 120.0)
    script = Script(listener)
    record = {"script": script}
    try:
        assert query.wait_for_service(timeout_sec=30.0)

        def weather_table() -> str:
            answer = call_service(
                query,
                QueryPolicy.Request(
                    table="weather", relative_x=-560e3, relative_y=-200e3, relative_heading=0.0
                ),
            )
            return answer.table_id if answer.status == QueryPolicy.Response.OK else ""

        listener.wait_for(
            lambda: weather_table(), 60, "the weather table of the script's forecast"
        )
        record["weather_table_id"] = weather_table()
        listener.wait_for(
            lambda: any(
                a.ownship == "HEAD1"
                for m in listener.received("/conflict_advisories")
                for a in m.advisories
            ),
            30,
            "an advisory for the head-on pair",
        )
        third_entry = sorted(a.entry_time for a in script.flight_plans)[2]
        listener.wait_for(
            lambda: any(
                s.status == RunwaySchedule.OK
                and not s.stale
                and list(s.next_configuration)
                and seconds(s.header.stamp) > third_entry
                for s in listener.received("/runway/schedule")
            ),
            90,
            "a feasible schedule with three arrivals in the air and the switch",
        )
        listener.wait_for(
            lambda: any(
                p.status == TrajectoryPlan.OK and p.forecast_id == FORECAST_ID
                for p in listener.received("/trajectory/plan")
            ),
            120,
            "a trajectory plan for WX1 from the script's forecast",
        )
    finally:
        script.timer.cancel()
        record["planner_exit"] = planner.stop()
        record["/trajectory/plan"] = listener.received("/trajectory/plan")
        record["reach_exit"] = reach.stop()
        record["manager_exit"] = manager.stop()
        record["/conflict_advisories"] = listener.received("/conflict_advisories")
        record["/runway/schedule"] = listener.received("/runway/schedule")
        record["logs"] = (
            reach.log_path.read_text()
            + manager.log_path.read_text()
            + planner.log_path.read_text()
        )
        listener.close()
    return record


def test_reach_avoid_advises_from_the_scripted_topics(run):
    """Head-on pair: x = (8 km ahead, 0 left, pi), p near 1, stamped on the script's clock; far
    pair: nothing."""
    advised = [m for m in run["/conflict_advisories"] if m.advisories]
    assert advised
    message = advised[-1]
    pairs = {(a.ownship, a.intruder): a for a in message.advisories}
    assert set(pairs) == {("HEAD1", "HEAD2"), ("HEAD2", "HEAD1")}
    head = pairs[("HEAD1", "HEAD2")]
    assert head.relative_x == pytest.approx(8000.0) and head.relative_y == pytest.approx(
        0.0, abs=1e-6
    )
    assert head.relative_heading == pytest.approx(math.pi)
    assert (
        head.collision_probability > 0.9 and pairs[("HEAD2", "HEAD1")].collision_probability > 0.9
    )
    assert START < seconds(message.header.stamp) < START + 3600.0, (
        "advisories must carry the script's sim time"
    )
    assert run["weather_table_id"].startswith(f"forecast-{FORECAST_ID}:"), run["weather_table_id"]


def test_runway_manager_schedules_from_the_scripted_topics(run):
    """Every arrival in the air is scheduled, separated, not before it can fly there, with the
    wind's switch."""
    schedule = [
        s
        for s in run["/runway/schedule"]
        if s.status == RunwaySchedule.OK and not s.stale and list(s.next_configuration)
    ][-1]
    assert len(run["script"].arrivals(seconds(schedule.header.stamp))) >= 3
    planned_at = seconds(schedule.header.stamp)
    assert START < planned_at < START + 3600.0, (
        "the schedule must be planned on the script's clock"
    )
    script = run["script"]
    flying = {a.callsign: a for a in script.arrivals(planned_at - 1.0)}
    arrivals = {a.callsign: a for a in schedule.arrivals}
    assert flying and set(flying) <= set(arrivals), (
        f"{sorted(flying)} in the air, scheduled {sorted(arrivals)}"
    )
    graph = script.graph
    for callsign, state in flying.items():
        plan = arrivals[callsign]
        route = list(plan.route)  # from the entry fix to the runway node
        assert state.edge_from in route and route[-1] in graph.runways, (
            f"{callsign}: route {route}"
        )
        path = route[route.index(state.edge_from) :]
        remaining = graph.route_length(path) - state.edge_progress
        fastest = (1 + SPEED_TOLERANCE) * max(
            LANDING_SPEED[state.wake_category] * graph.edges[e].speed_factor
            for e in zip(path, path[1:])
        )
        assert seconds(plan.landing_time) >= planned_at - 1.0 + remaining / fastest - 1.0, (
            f"{callsign} scheduled to land before it can get there"
        )
    # Two frozen landings are not re-planned: a shortfall between them is allowed only when the
    # schedule names it.
    by_runway: dict[str, list] = {}
    for arrival in schedule.arrivals:
        by_runway.setdefault(arrival.runway, []).append(arrival)
    for runway, landing in by_runway.items():
        landing.sort(key=lambda a: seconds(a.landing_time))
        for leader, trailer in zip(landing, landing[1:]):
            gap = seconds(trailer.landing_time) - seconds(leader.landing_time)
            if gap >= RUNWAY_SEPARATION[leader.wake_category, trailer.wake_category] - 1e-3:
                continue
            assert (
                leader.frozen and trailer.frozen and trailer.callsign in schedule.status_message
            ), (
                f"{runway}: {trailer.callsign} {gap:.0f} s behind {leader.callsign} "
                f"({schedule.status_message!r})"
            )
    assert set(schedule.current_configuration) == {"22L", "22R"}
    assert set(schedule.next_configuration) == {"31L", "31R"}
    assert START < seconds(schedule.switch_time) <= START + 600.0 + HALF_WIDTH


def test_trajectory_planner_plans_around_the_scripted_forecast(run):
    """WX1's plan: the script's clock and forecast, to the goal, every sample outside the grown,
    drifting cell."""
    plan = next(
        p
        for p in run["/trajectory/plan"]
        if p.status == TrajectoryPlan.OK and p.forecast_id == FORECAST_ID
    )
    assert plan.callsign == "WX1"
    start = seconds(plan.header.stamp)
    assert START < start < START + 3600.0, "the plan must start on the script's clock"
    positions = np.array([[q.x, q.y] for q in plan.positions])
    # The goal is a soft terminal cost: a plan is one when it ends within the planner's goal
    # tolerance (its end
    # moves with the plan's start, i.e. with when the request came on the script's clock).
    assert np.hypot(*(positions[-1] - np.array(WX1_GOAL))) < PlannerSettings().goal_tolerance, (
        "the plan ends at the goal"
    )
    assert positions[0][0] > WX1_START[0], (
        "the plan starts where WX1 will be, not where it started"
    )
    inverse = np.diag([1.0 / CELL_AXES[0], 1.0 / CELL_AXES[1]])
    angles = np.linspace(0.0, 2.0 * math.pi, 3600, endpoint=False)
    boundary = np.stack([CELL_AXES[0] * np.cos(angles), CELL_AXES[1] * np.sin(angles)], axis=1)
    for t, point in zip(plan.sample_times, positions):
        offset = point - (CELL_CENTER + CELL_DRIFT * (start + t - START))
        inside = np.sum((inverse @ offset) ** 2) < 1.0
        # to the ellipse boundary [m]
        clearance = float(np.min(np.hypot(*(boundary - offset).T)))
        assert not inside and clearance >= CELL_PROTECTED - 100.0, (
            f"sample at {t:.0f} s is {clearance:.0f} m from the cell "
            f"({'inside' if inside else 'outside'})"
        )
    straight = [
        WX1_START + np.array([WX1_SPEED * (start + t - START), 0.0]) for t in plan.sample_times
    ]
    assert any(
        np.sum((inverse @ (q - (CELL_CENTER + CELL_DRIFT * (start + t - START)))) ** 2) < 1.0
        for t, q in zip(plan.sample_times, straight)
    ), "flying straight on would enter the cell"


def test_nodes_exit_cleanly(run):
    assert run["reach_exit"] == 0 and run["manager_exit"] == 0 and run["planner_exit"] == 0, run[
        "logs"
    ][-3000:]
