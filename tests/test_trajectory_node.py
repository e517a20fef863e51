"""Integration test of the trajectory_planner node, driven from its topics alone (no simulator).

The test plays the surveillance and weather feeds itself: /clock, the ownship on
/aircraft_states flying east at 231.5 m/s (Mach 0.78 at FL360), and forecasts. A first
forecast has a storm far south of the route; the node plans. Then a forecast moves the
storm onto the planned path, and the node must publish a new plan that clears the storm
ellipse by its protected radius at every sample (checked here against the cell's own
ellipse boundary, point by point in time, independently of the node's inflation).
Then the action server: a goal with feedback, preemption by a second goal, and bad input
(NaN states, a corrupted forecast, an ownship inside a cell) that leaves the last valid
plan latched.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, Vector3
from nav_msgs.msg import Path
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray

from atm_common.conversions import from_time as seconds
from atm_common.conversions import header, weather_forecast
from atm_common.ros_common import LATCHED
from atm_common.weather import StormCell, ellipse_shape_matrix
from atm_msgs.action import PlanTrajectory
from atm_msgs.msg import AircraftState, AircraftStateArray, TrajectoryPlan, WeatherForecast

pytestmark = pytest.mark.node

KM = 1000.0
START_TIME = 72000.0  # 20:00 of sim time [s]
ALTITUDE = 10972.8  # FL360 [m]
AIRSPEED = 231.5  # [m/s]
START = np.array([-650.0 * KM, -200.0 * KM])
GOAL = [-250.0 * KM, -200.0 * KM]
SEMI_AXES = (21.1 * KM, 7.2 * KM)  # thesis section 2.5 storm
PROTECTED = 8.0 * KM
SIM_RATE = 4.0  # sim seconds per wall second of the scripted feed
HISTORY = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def storm(center: np.ndarray, cell_id: int = 1, radius: float = PROTECTED) -> StormCell:
    return StormCell(
        cell_id=cell_id,
        center=np.asarray(center, dtype=float),
        altitude=ALTITUDE,
        shape_matrix=ellipse_shape_matrix(SEMI_AXES, 0.0),
        drift=np.zeros(2),
        diffusion=np.zeros((2, 2)),
        rotation_bound=0.0,
        protected_radius=radius,
        vertical_semi_axis=0.0,
    )


def forecast(issue: float, forecast_id: int, cells: list[StormCell]) -> WeatherForecast:
    times = issue + 300.0 * np.arange(7)
    return weather_forecast(times, [cells] * len(times), issue, forecast_id, 300.0, "map")


def distance_outside(point: np.ndarray, center: np.ndarray) -> float:
    """Distance from ``point`` (2,) to the storm ellipse (negative inside) [m], by dense boundary
    sampling."""
    angles = np.linspace(0.0, 2.0 * np.pi, 7200, endpoint=False)
    boundary = center + np.stack(
        [SEMI_AXES[0] * np.cos(angles), SEMI_AXES[1] * np.sin(angles)], axis=1
    )
    distance = float(np.min(np.hypot(*(boundary - point).T)))
    offset = (point - center) / np.array(SEMI_AXES)
    return -distance if offset @ offset < 1.0 else distance


class Feed:
    """The scripted surveillance feed: /clock and the ownship flying straight east, in a thread."""

    sim_rate = SIM_RATE

    def __init__(self, listener: Listener) -> None:
        node = listener.node
        self.clock_pub = node.create_publisher(Clock, "/clock", 10)
        self.states_pub = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
        self.forecast_pub = node.create_publisher(WeatherForecast, "/weather/forecast", LATCHED)
        self.sim_time = START_TIME
        self.poison = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def ownship(self) -> AircraftState:
        east = START[0] + AIRSPEED * (self.sim_time - START_TIME)
        value = math.nan if self.poison.is_set() else 0.0
        return AircraftState(
            callsign="AFR001",
            wake_category=AircraftState.LARGE,
            icao_type="A320",
            position=Point(x=east + value, y=float(START[1]), z=ALTITUDE),
            true_airspeed=AIRSPEED,
            ground_velocity=Vector3(x=AIRSPEED, y=0.0, z=0.0),
            heading=0.0,
            mass=64000.0,
            flight_mode=AircraftState.CONTROL_SPEED,
        )

    def states(self) -> AircraftStateArray:
        return AircraftStateArray(header=header(self.sim_time, "map"), aircraft=[self.ownship()])

    def _run(self) -> None:
        period = 0.1
        while not self._stop.is_set():
            self.sim_time += self.sim_rate * period
            self.clock_pub.publish(Clock(clock=header(self.sim_time, "").stamp))
            self.states_pub.publish(self.states())
            time.sleep(period)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    logs = tmp_path_factory.mktemp("trajectory_node")
    listener = Listener("trajectory_test_listener")
    listener.subscribe(TrajectoryPlan, "/trajectory/plan", HISTORY)
    listener.subscribe(Path, "/trajectory/path", HISTORY)
    listener.subscribe(MarkerArray, "/trajectory/markers", HISTORY)
    listener.subscribe(DiagnosticArray, "/diagnostics", 50)
    node = NodeProcess(
        "atm_trajectory",
        "trajectory_planner",
        {
            "use_sim_time": True,
            "callsign": "AFR001",
            "goal": "[-250000.0, -200000.0]",
            "auto_command": False,
            "lead_time": 30.0,
            "uncertainty_margin": 0.0,
        },
        logs / "trajectory_planner.log",
    )
    feed = Feed(listener)
    feed.forecast_pub.publish(
        forecast(feed.sim_time, 1, [storm(START + np.array([250.0 * KM, -150.0 * KM]))])
    )
    try:
        yield listener, feed, node
    finally:
        feed.stop()
        code = node.stop()
        listener.close()
        assert code == 0, node.output()[-3000:]


def plans(listener: Listener) -> list[TrajectoryPlan]:
    return listener.received("/trajectory/plan")


def latest_ok(listener: Listener) -> TrajectoryPlan | None:
    ok = [
        p
        for p in plans(listener)
        if p.status == TrajectoryPlan.OK and not p.stale and p.plan_id > 0
    ]
    return ok[-1] if ok else None


def test_storm_moved_onto_the_path_gives_a_plan_that_clears_it(graph):
    listener, feed, node = graph
    listener.wait_for(lambda: latest_ok(listener) is not None, 120.0, "a first plan")
    first = latest_ok(listener)
    assert first.callsign == "AFR001" and first.forecast_id == 1
    assert list(first.mode_sequence) and len(first.switch_times) == len(first.mode_sequence) - 1
    end = first.positions[-1]
    assert math.hypot(end.x - GOAL[0], end.y - GOAL[1]) < 5 * KM, "the plan ends at the goal"
    assert (first.goal.x, first.goal.y) == tuple(GOAL) and math.isnan(first.goal.z), (
        "the plan names its goal"
    )
    # Path and markers of that plan.
    listener.wait_for(lambda: listener.received("/trajectory/path"), 10.0, "the plan's path")
    path = listener.received("/trajectory/path")[-1]
    assert len(path.poses) == len(first.positions) and path.header.frame_id == "map"
    listener.wait_for(lambda: listener.received("/trajectory/markers"), 10.0, "the plan's markers")
    assert any(m.ns == "plan" for m in listener.received("/trajectory/markers")[-1].markers)

    # Put the storm on the plan: where the plan is 120 km east of its start (about 9 min in).
    start = seconds(first.header.stamp)
    index = int(np.argmin([abs(p.x - (first.positions[0].x + 120 * KM)) for p in first.positions]))
    center = np.array([first.positions[index].x, first.positions[index].y + 2.0 * KM])
    assert (
        distance_outside(np.array([first.positions[index].x, first.positions[index].y]), center)
        < 0
    )
    feed.forecast_pub.publish(forecast(feed.sim_time, 2, [storm(center)]))
    # (a re-plan prepared before forecast 2 arrived, say one for a plan that finished late, may
    # come first)
    listener.wait_for(
        lambda: (
            (latest_ok(listener) or first).plan_id > first.plan_id
            and latest_ok(listener).forecast_id == 2
        ),
        120.0,
        "a new plan of forecast 2 after the storm moved onto the path",
    )
    second = latest_ok(listener)
    assert second.forecast_id == 2
    start = seconds(second.header.stamp)
    assert start >= seconds(first.header.stamp)
    clearances = [distance_outside(np.array([p.x, p.y]), center) for p in second.positions]
    assert min(clearances) >= 0.97 * PROTECTED, (
        f"the new plan passes {min(clearances) / KM:.2f} km from the storm (protected radius "
        f"{PROTECTED / KM} km)"
    )
    end = second.positions[-1]
    assert math.hypot(end.x - GOAL[0], end.y - GOAL[1]) < 5 * KM
    log = node.output()
    assert "re-planned" in log and "forecast 2" in log


def test_action_goal_feedback_and_preemption(graph):
    listener, feed, node = graph
    client = ActionClient(listener.node, PlanTrajectory, "/trajectory/plan_trajectory")
    assert client.wait_for_server(timeout_sec=10.0)
    feedback: dict[int, list] = {1: [], 2: [], 3: []}

    def send(tag: int, goal: PlanTrajectory.Goal):
        future = client.send_goal_async(
            goal, feedback_callback=lambda message: feedback[tag].append(message.feedback)
        )
        listener.wait_for(future.done, 10.0, f"goal {tag} accepted")
        handle = future.result()
        assert handle.accepted
        return handle

    # A slow first goal (five modes from scratch), preempted by the second at once.
    slow = PlanTrajectory.Goal(
        callsign="AFR001",
        goal=Point(x=-300.0 * KM, y=-180.0 * KM, z=0.0),
        initial_mode_sequence=[2, 1, 2, 1, 2],
        max_iterations=3,
    )
    handle_1 = send(1, slow)
    handle_2 = send(
        2, PlanTrajectory.Goal(callsign="AFR001", goal=Point(x=GOAL[0], y=GOAL[1], z=0.0))
    )
    result_1, result_2 = handle_1.get_result_async(), handle_2.get_result_async()
    listener.wait_for(lambda: result_1.done() and result_2.done(), 120.0, "both goals' results")
    assert result_1.result().result.plan.status == TrajectoryPlan.PREEMPTED
    plan = result_2.result().result.plan
    assert plan.status == TrajectoryPlan.OK, plan.status_message
    assert feedback[2] and all(f.cost > 0 and list(f.mode_sequence) for f in feedback[2])
    assert [f.iteration for f in feedback[2]] == sorted(f.iteration for f in feedback[2])
    listener.wait_for(
        lambda: any(
            p.plan_id == plan.plan_id and p.status == TrajectoryPlan.OK for p in plans(listener)
        ),
        10.0,
        "the goal's plan on /trajectory/plan",
    )

    # Bad input: an unknown callsign gets INVALID_INPUT; the plan being flown stays valid.
    handle_3 = send(3, PlanTrajectory.Goal(callsign="NOBODY", goal=Point(x=0.0, y=0.0)))
    result_3 = handle_3.get_result_async()
    listener.wait_for(result_3.done, 30.0, "the unknown callsign's result")
    assert result_3.result().result.plan.status == TrajectoryPlan.INVALID_INPUT
    # A callsign of a megabyte is refused with a bounded reason, and neither the reply nor the log
    # carries it.
    handle_4 = send(1, PlanTrajectory.Goal(callsign="X" * 1_000_000, goal=Point(x=0.0, y=0.0)))
    result_4 = handle_4.get_result_async()
    listener.wait_for(result_4.done, 30.0, "the long callsign's result")
    refused = result_4.result().result.plan
    assert (
        refused.status == TrajectoryPlan.INVALID_INPUT
        and "longer than 64" in refused.status_message
    )
    assert len(refused.callsign) < 100 and len(refused.status_message) < 200
    node.wait_for_output("goal refused", 30.0)
    assert max(len(line) for line in node.output().splitlines()) < 2000


def test_bad_input_keeps_the_last_plan(graph):
    listener, feed, node = graph
    listener.wait_for(lambda: latest_ok(listener) is not None, 60.0, "a plan")
    kept = latest_ok(listener)
    # NaN ownship states and a corrupted forecast: refused with a warning, the node keeps running.
    # The node may be busy with a solve for seconds while states queue up: poison until it has
    # taken one.
    feed.poison.set()
    try:
        node.wait_for_output("non-finite state ignored", 30.0)
    finally:
        feed.poison.clear()
    corrupted = forecast(feed.sim_time, 5, [storm(START + np.array([100.0 * KM, 0.0]))])
    corrupted.snapshots[0].cells[0].shape_matrix = [math.nan, 0.0, 0.0, math.nan]
    feed.forecast_pub.publish(corrupted)
    # The refusal comes when the node takes the forecast, which may wait for a solve under way.
    node.wait_for_output("forecast 5 refused", 30.0)
    assert node.running()
    # A forecast with no snapshots is refused too (it would make every later plan ignore the
    # storm).
    empty = forecast(feed.sim_time, 7, [storm(START + np.array([100.0 * KM, 0.0]))])
    empty.snapshots = []
    feed.forecast_pub.publish(empty)
    node.wait_for_output("forecast 7 refused (no snapshots)", 30.0)
    # States in another frame are ignored, not adopted: the plans stay in 'map'.
    feed.states_pub.publish(
        AircraftStateArray(header=header(feed.sim_time, "earth"), aircraft=[feed.ownship()])
    )
    node.wait_for_output("aircraft states in frame 'earth', expected 'map': ignored", 30.0)
    assert all(p.header.frame_id == "map" for p in plans(listener))
    # A forecast that puts the ownship inside a cell: the problem is infeasible, the last plan
    # stays, stale.
    here = np.array([feed.ownship().position.x, feed.ownship().position.y])
    feed.forecast_pub.publish(
        forecast(feed.sim_time, 8, [storm(here + np.array([30.0 * KM, 0.0]))])
    )
    listener.wait_for(
        lambda: plans(listener)[-1].stale, 120.0, "the last plan re-published as stale"
    )
    stale = plans(listener)[-1]
    assert stale.status in (TrajectoryPlan.INFEASIBLE, TrajectoryPlan.SOLVER_FAILED), (
        stale.status_message
    )
    assert stale.status_message
    assert stale.plan_id >= kept.plan_id and len(stale.positions) > 0
    listener.wait_for(
        lambda: any(
            kv.key == "status" and kv.value in ("INFEASIBLE", "SOLVER_FAILED")
            for message in listener.received("/diagnostics")[-5:]
            for status in message.status
            if status.name.startswith("atm_trajectory")
            for kv in status.values
        ),
        10.0,
        "the failure on /diagnostics",
    )
    assert node.running()


def test_a_clock_jumping_back_clears_the_old_run_and_plans_again(graph):
    """The feed restarts (its clock jumps back an hour and more): the plans of the old run are
    dropped, the standing
    request is planned again from the new states and forecast, and nothing stamped on the old clock
    follows."""
    listener, feed, node = graph
    jumped_from = feed.sim_time
    count = len(plans(listener))
    feed.sim_time = START_TIME - 3600.0
    feed.forecast_pub.publish(
        forecast(feed.sim_time, 9, [storm(START + np.array([250.0 * KM, -150.0 * KM]))])
    )
    node.wait_for_output("clock jumped back", 30.0)

    def on_new_clock() -> list[TrajectoryPlan]:
        return [
            p
            for p in plans(listener)[count:]
            if p.status == TrajectoryPlan.OK
            and not p.stale
            and seconds(p.header.stamp) < jumped_from - 3000.0
        ]

    listener.wait_for(lambda: on_new_clock(), 120.0, "a plan on the new clock")
    new = on_new_clock()[0]
    assert new.forecast_id == 9 and new.callsign == "AFR001"
    later = plans(listener)[plans(listener).index(new) :]
    assert all(seconds(p.header.stamp) < jumped_from - 3000.0 for p in later), (
        "a plan of the old run after the jump"
    )
    assert node.running()
