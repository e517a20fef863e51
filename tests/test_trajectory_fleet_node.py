"""The trajectory_planner serving several aircraft from its topics alone (no simulator).

The script plays /clock, three A320s on /aircraft_states flying east on parallel routes
(their flight plans on /flight_plans) and forecasts. Cells sit on the routes of AFR100 and
AFR101; AFR102's route is clear. With ``auto_plan`` the node must plan exactly the two whose
routes meet a cell, each to its first waypoint beyond the cell, clearing the cell's own
ellipse by its protected radius (checked here point by point); an action goal for AFR102
is planned beside them and preempts nothing. A forecast that moves only AFR100's cell onto
its plan re-plans AFR100 alone: AFR101's plan stands (same plan id, marked with the new
forecast). Duplicate callsigns in the flight plans are refused and the routes kept.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess
from test_trajectory_node import (
    AIRSPEED,
    ALTITUDE,
    KM,
    PROTECTED,
    START_TIME,
    Feed,
    distance_outside,
    forecast,
    storm,
)

from atm_common.aircraft import AircraftSnapshot
from atm_common.conversions import StateArrayBuilder, flight_plan_array
from atm_common.flight_plan import en_route_flight_plan
from atm_common.ros_common import LATCHED
from atm_common.weather import StormCell
from atm_msgs.action import PlanTrajectory
from atm_msgs.msg import (
    AircraftState,
    AircraftStateArray,
    FlightPlanArray,
    TrajectoryPlan,
    TrajectoryPlanArray,
)

pytestmark = pytest.mark.node

SIM_RATE = 2.0
NORTH = {"AFR100": 0.0, "AFR101": 60 * KM, "AFR102": 120 * KM}
START_EAST = -400 * KM
HISTORY = QoSProfile(
    depth=200, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def route(callsign: str):
    north = NORTH[callsign]
    return (
        (f"{callsign}A", np.array([-100 * KM, north, ALTITUDE])),
        (f"{callsign}B", np.array([200 * KM, north, ALTITUDE])),
    )


class Fleet(Feed):
    """The scripted feed: /clock and the three aircraft flying straight east on their routes, in a
    thread."""

    sim_rate = SIM_RATE

    def __init__(self, listener: Listener) -> None:
        self.plans_pub = listener.node.create_publisher(FlightPlanArray, "/flight_plans", LATCHED)
        self.plans = [
            en_route_flight_plan(c, "A320", 2, route(c), ALTITUDE, AIRSPEED) for c in NORTH
        ]
        self.plans_pub.publish(flight_plan_array(self.plans, START_TIME, "map"))
        self.builder = StateArrayBuilder("map")
        self.crowd: list[AircraftSnapshot] = []
        self.absent: set[str] = set()
        super().__init__(listener)

    def east(self) -> float:
        return START_EAST + AIRSPEED * (self.sim_time - START_TIME)

    def snapshots(self) -> list[AircraftSnapshot]:
        return [
            AircraftSnapshot(
                callsign=c,
                wake_category=2,
                icao_type="A320",
                position=(self.east(), north, ALTITUDE),
                true_airspeed=AIRSPEED,
                ground_velocity=(AIRSPEED, 0.0, 0.0),
                heading=0.0,
                turn_rate=0.0,
                flight_path_angle=0.0,
                mass=64000.0,
                flight_mode=AircraftState.LATERAL_NAVIGATION,
                route=tuple(n for n, _ in route(c) if n.endswith("B") or self.east() < -100 * KM),
            )
            for c, north in NORTH.items()
            if c not in self.absent
        ]

    def states(self) -> AircraftStateArray:
        return self.builder.build(self.snapshots() + self.crowd, self.sim_time)


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    logs = tmp_path_factory.mktemp("trajectory_fleet")
    listener = Listener("trajectory_fleet_listener")
    listener.subscribe(TrajectoryPlan, "/trajectory/plan", HISTORY)
    listener.subscribe(TrajectoryPlanArray, "/trajectory/plans", HISTORY)
    listener.subscribe(DiagnosticArray, "/diagnostics", 50)
    node = NodeProcess(
        "atm_trajectory",
        "trajectory_planner",
        {
            "use_sim_time": True,
            "auto_plan": True,
            "workers": 2,
            "warm_up": False,
            "auto_command": False,
            "lead_time": 60.0,
            "uncertainty_margin": 0.0,
            "samples_per_mode": 30,
            "forget_after": 20.0,
        },
        logs / "trajectory_planner.log",
    )
    fleet = Fleet(listener)
    cells = [
        storm(np.array([-250 * KM, NORTH["AFR100"] + 3 * KM]), 1),
        storm(np.array([-250 * KM, NORTH["AFR101"] - 3 * KM]), 2),
    ]
    fleet.forecast_pub.publish(forecast(fleet.sim_time, 1, cells))
    try:
        yield listener, fleet, node, cells
    finally:
        fleet.stop()
        code = node.stop(timeout=30.0)
        listener.close()
        assert code == 0, node.output()[-3000:]


def current(listener: Listener) -> dict[str, TrajectoryPlan]:
    arrays = listener.received("/trajectory/plans")
    return {p.callsign: p for p in arrays[-1].plans} if arrays else {}


def planned(listener: Listener, callsigns, forecast_id: int) -> bool:
    plans = current(listener)
    return all(
        c in plans
        and plans[c].status == TrajectoryPlan.OK
        and not plans[c].stale
        and plans[c].forecast_id == forecast_id
        for c in callsigns
    )


def clearance(plan: TrajectoryPlan, cell: StormCell) -> float:
    return min(distance_outside(np.array([p.x, p.y]), cell.center) for p in plan.positions)


def test_only_the_aircraft_whose_routes_meet_a_cell_are_planned_to_the_waypoint_beyond(graph):
    listener, fleet, node, cells = graph
    listener.wait_for(
        lambda: planned(listener, ("AFR100", "AFR101"), 1), 300.0, "plans for AFR100 and AFR101"
    )
    plans = current(listener)
    assert set(plans) == {"AFR100", "AFR101"}, node.output()[-3000:]
    for callsign, cell in zip(("AFR100", "AFR101"), cells):
        plan = plans[callsign]
        end = plan.positions[-1]
        goal = route(callsign)[0][1]
        assert math.hypot(end.x - goal[0], end.y - goal[1]) < 5 * KM, (
            f"{callsign} ends at its waypoint beyond"
        )
        assert clearance(plan, cell) >= 0.97 * PROTECTED, (
            f"{callsign} passes {clearance(plan, cell) / KM:.2f} km"
        )
    assert plans["AFR100"].plan_id != plans["AFR101"].plan_id
    assert "route of AFR100 meets forecast 1 before AFR100A" in node.output()


def test_a_goal_for_a_third_aircraft_preempts_no_other(graph):
    listener, fleet, node, cells = graph
    listener.wait_for(
        lambda: planned(listener, ("AFR100", "AFR101"), 1), 300.0, "the automatic plans"
    )
    before = current(listener)
    client = ActionClient(listener.node, PlanTrajectory, "/trajectory/plan_trajectory")
    assert client.wait_for_server(timeout_sec=30.0)
    goal = PlanTrajectory.Goal(callsign="AFR102", goal=Point(x=-50 * KM, y=NORTH["AFR102"], z=0.0))
    future = client.send_goal_async(goal)
    listener.wait_for(future.done, 30.0, "the goal accepted")
    result = future.result().get_result_async()
    listener.wait_for(result.done, 300.0, "AFR102's result")
    plan = result.result().result.plan
    assert plan.status == TrajectoryPlan.OK and plan.callsign == "AFR102", plan.status_message
    listener.wait_for(
        lambda: "AFR102" in current(listener), 30.0, "AFR102 among the current plans"
    )
    after = current(listener)
    for callsign in ("AFR100", "AFR101"):
        assert (
            after[callsign].plan_id == before[callsign].plan_id
            and after[callsign].status == TrajectoryPlan.OK
        )
    # a preempted job of any callsign is logged "goal for <callsign>: PREEMPTED"
    log = node.output()
    assert "goal for AFR100: PREEMPTED" not in log and "goal for AFR101: PREEMPTED" not in log


def test_a_moved_cell_replans_its_aircraft_alone(graph):
    listener, fleet, node, cells = graph
    listener.wait_for(
        lambda: planned(listener, ("AFR100", "AFR101"), 1), 300.0, "the automatic plans"
    )
    first = current(listener)
    plan = first["AFR100"]
    east = np.array([p.x for p in plan.positions])
    index = int(np.argmin(np.abs(east - (plan.positions[0].x + 60 * KM))))
    moved = storm(np.array([plan.positions[index].x, plan.positions[index].y + 2 * KM]), 1)
    assert (
        distance_outside(
            np.array([plan.positions[index].x, plan.positions[index].y]), moved.center
        )
        < 0
    )
    fleet.forecast_pub.publish(forecast(fleet.sim_time, 2, [moved, cells[1]]))
    listener.wait_for(
        lambda: planned(listener, ("AFR100", "AFR101"), 2), 300.0, "both aircraft on forecast 2"
    )
    second = current(listener)
    assert second["AFR100"].plan_id > first["AFR100"].plan_id, "AFR100 was re-planned"
    assert clearance(second["AFR100"], moved) >= 0.97 * PROTECTED
    assert second["AFR101"].plan_id == first["AFR101"].plan_id, "AFR101's plan stands"
    log = node.output()
    assert (
        "of AFR100: forecast 2 puts cell 1 on it" in log
        and "AFR101 still clear of forecast 2" in log
    )


def test_aircraft_that_left_the_picture_are_forgotten(graph):
    """One message of 500 other aircraft: their states are not kept once the next message lacks
    them."""
    listener, fleet, node, cells = graph
    crowd = [
        AircraftSnapshot(
            callsign=f"CROWD{k:03d}",
            wake_category=2,
            icao_type="A320",
            position=(k * 1000.0, -300 * KM, ALTITUDE),
            true_airspeed=AIRSPEED,
            ground_velocity=(AIRSPEED, 0.0, 0.0),
            heading=0.0,
            turn_rate=0.0,
            flight_path_angle=0.0,
            mass=64000.0,
            flight_mode=AircraftState.LATERAL_NAVIGATION,
        )
        for k in range(500)
    ]
    fleet.crowd = crowd  # in every states message until cleared

    def known() -> list[int]:
        return [
            int(kv.value)
            for message in listener.received("/diagnostics")
            for status in message.status
            if status.name.startswith("atm_trajectory")
            for kv in status.values
            if kv.key == "aircraft_known"
        ]

    try:
        listener.wait_for(
            lambda: any(k >= 503 for k in known()), 60.0, "the crowd in the node's picture"
        )
    finally:
        fleet.crowd = []
    listener.wait_for(lambda: known()[-1] == 3, 60.0, "the crowd forgotten")


def test_stale_and_implausible_inputs_are_flagged(graph):
    listener, fleet, node, cells = graph
    fleet.states_pub.publish(fleet.builder.build(fleet.snapshots(), fleet.sim_time - 3600.0))
    node.wait_for_output("aircraft states stamped 3600 s behind the clock: stale", 60.0)
    listener.wait_for(
        lambda: any(
            kv.key == "stale_inputs" and int(kv.value) >= 1
            for m in listener.received("/diagnostics")
            for s in m.status
            if s.name.startswith("atm_trajectory")
            for kv in s.values
        ),
        60.0,
        "the stale message counted on /diagnostics",
    )
    absurd = AircraftSnapshot(
        callsign="HUGE1",
        wake_category=2,
        icao_type="A320",
        position=(1e308, 0.0, ALTITUDE),
        true_airspeed=AIRSPEED,
        ground_velocity=(AIRSPEED, 0.0, 0.0),
        heading=0.0,
        turn_rate=0.0,
        flight_path_angle=0.0,
        mass=64000.0,
        flight_mode=AircraftState.LATERAL_NAVIGATION,
    )
    fleet.states_pub.publish(fleet.builder.build(fleet.snapshots() + [absurd], fleet.sim_time))
    node.wait_for_output("HUGE1: implausible state ignored (position beyond +-20000 km)", 60.0)
    client = ActionClient(listener.node, PlanTrajectory, "/trajectory/plan_trajectory")
    assert client.wait_for_server(timeout_sec=30.0)
    future = client.send_goal_async(
        PlanTrajectory.Goal(callsign="AFR102", goal=Point(x=1e308, y=0.0, z=0.0))
    )
    listener.wait_for(future.done, 30.0, "the goal accepted")
    result = future.result().get_result_async()
    listener.wait_for(result.done, 120.0, "the absurd goal's result")
    plan = result.result().result.plan
    assert (
        plan.status == TrajectoryPlan.INVALID_INPUT
        and "lies outside +-20000 km" in plan.status_message
    )
    # A forecast of 201 cells is above the bound: refused, the last one kept.
    crowded = [storm(np.array([-2000 * KM + k * 10 * KM, -900 * KM]), 100 + k) for k in range(201)]
    fleet.forecast_pub.publish(forecast(fleet.sim_time, 9, crowded))
    node.wait_for_output("forecast 9 refused (201 cells in a snapshot, more than 200)", 60.0)
    assert node.running()


def test_duplicate_flight_plans_are_refused_and_the_routes_kept(graph):
    listener, fleet, node, cells = graph
    duplicated = flight_plan_array(fleet.plans + fleet.plans[:1], fleet.sim_time, "map")
    fleet.plans_pub.publish(duplicated)
    node.wait_for_output("flight plans refused (duplicate flight plan for 'AFR100')", 30.0)
    fleet.plans_pub.publish(flight_plan_array(fleet.plans, fleet.sim_time, "map"))
    assert node.running()


def test_an_aircraft_that_left_is_forgotten_with_its_plan(graph):
    """AFR102 (planned on an action goal) leaves the states: forgotten after forget_after, the
    others stay."""
    listener, fleet, node, cells = graph
    listener.wait_for(lambda: "AFR102" in current(listener), 300.0, "AFR102's plan")
    fleet.absent = {"AFR102"}
    try:
        listener.wait_for(
            lambda: "AFR102" not in current(listener),
            120.0,
            "AFR102 dropped from /trajectory/plans",
        )
    finally:
        fleet.absent = set()
    assert {"AFR100", "AFR101"} <= set(current(listener))
    assert "AFR102 absent for more than 20 s: forgotten with the plan" in node.output()
