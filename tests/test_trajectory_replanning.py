"""The trajectory node's re-planning policy without ROS (atm_trajectory.replanning).

Expectations come from kinematics and the policy's stated rules, worked out by hand here:
lead times from the sim rate and the solve times (lead = min(max(lead_time, 1.5 r T), 900 s)),
start states straight ahead (position + lead x ground velocity) or on the plan flown
(linear between its samples), which aircraft a forecast cell on their route affects (an
aircraft flying east at 200 m/s meets a cell drifting north only if the cell is on the
route when the aircraft gets there), when an aircraft is off its plan (cross-track distance
from a straight plan), and what is forgotten or dropped as stale.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_trajectory.forecast import CellTrack
from atm_trajectory.guidance import PlanFollower
from atm_trajectory.online import CHECK, PLAN, REPLAN
from atm_trajectory.planner import AircraftState, Plan, PlanStatus
from atm_trajectory.replanning import (
    FlightRecord,
    Ownship,
    PlanStart,
    ReplanningPolicy,
    ReplanningSettings,
    Request,
)

pytestmark = pytest.mark.unit

KM = 1000.0
ALTITUDE = 11000.0  # [m]
SPEED = 200.0  # ground speed of the test aircraft, east [m/s]
CELL_RADIUS = 20 * KM  # the cells are circles of this radius
PROTECTED = 5 * KM  # inflated: circles of radius 25 km


def ownship(east: float, north: float, stamp: float, velocity=(SPEED, 0.0), route=()) -> Ownship:
    return Ownship(
        AircraftState(np.array([east, north, ALTITUDE]), 210.0, 0.3, 64000.0, 0.01),
        stamp,
        np.array(velocity, dtype=float),
        tuple(route),
    )


def feed_states(policy: ReplanningPolicy, wall, sim) -> None:
    for w, s in zip(wall, sim):
        policy.note_states(float(w), float(s))


def test_without_measurements_the_lead_is_the_shortest_lead_or_the_estimated_solve():
    policy = ReplanningPolicy()
    assert not policy.rate_known
    # rate 1: cold 1.5 x 6 s = 9 s, warm 1.5 x 1 s = 1.5 s
    assert policy.lead(warm=False, lead_time=30.0) == pytest.approx(30.0)
    assert policy.lead(warm=False, lead_time=0.0) == pytest.approx(9.0)
    assert policy.lead(warm=True, lead_time=0.0) == pytest.approx(1.5)


def test_the_lead_grows_with_the_sim_rate_and_the_median_solve_time():
    policy = ReplanningPolicy()
    wall = np.arange(0.0, 2.01, 0.1)
    feed_states(policy, wall, 72000.0 + 20.0 * wall)  # 20 sim seconds per wall second
    assert policy.rate_known
    assert policy.sim_rate() == pytest.approx(20.0)
    assert policy.lead(warm=False, lead_time=30.0) == pytest.approx(1.5 * 20.0 * 6.0)  # 180 s
    assert policy.lead(warm=True, lead_time=10.0) == pytest.approx(1.5 * 20.0 * 1.0)  # 30 s
    for solve in (2.0, 10.0, 4.0):  # median 4 s
        policy.note_solve(warm=False, solve_time=solve)
    assert policy.lead(warm=False, lead_time=30.0) == pytest.approx(1.5 * 20.0 * 4.0)  # 120 s
    assert policy.lead(warm=True, lead_time=10.0) == pytest.approx(30.0)  # warm: no measurement


def test_the_lead_never_exceeds_the_longest():
    policy = ReplanningPolicy()
    wall = np.arange(0.0, 2.01, 0.1)
    feed_states(policy, wall, 200.0 * wall)  # 1.5 x 200 x 6 s = 1800 s
    assert policy.lead(warm=False, lead_time=30.0) == pytest.approx(900.0)


def test_the_sim_rate_is_that_of_the_last_ten_wall_seconds():
    policy = ReplanningPolicy()
    fast = np.arange(0.0, 20.0, 0.5)
    slow = np.arange(20.0, 40.01, 0.5)
    feed_states(policy, fast, 50.0 * fast)
    feed_states(policy, slow, 50.0 * 20.0 + 2.0 * (slow - 20.0))
    assert policy.sim_rate() == pytest.approx(2.0)
    assert policy.lead(warm=False, lead_time=0.0) == pytest.approx(1.5 * 2.0 * 6.0)  # 18 s


def test_states_over_a_fraction_of_a_second_measure_no_rate():
    policy = ReplanningPolicy()
    feed_states(policy, [0.0, 0.1], [0.0, 100.0])
    assert not policy.rate_known
    assert policy.sim_rate() == 1.0
    assert policy.lead(warm=False, lead_time=0.0) == pytest.approx(9.0)


def test_a_replan_starts_no_earlier_than_the_plan_it_replaces():
    policy = ReplanningPolicy()
    aircraft = ownship(0.0, 0.0, stamp=1000.0)
    later = policy.start(aircraft, lead_time=30.0, replaces=1100.0, follower=None, flying=False)
    assert (later.lead, later.time, later.elapsed) == pytest.approx((100.0, 1100.0, 0.0))
    earlier = policy.start(aircraft, lead_time=30.0, replaces=900.0, follower=None, flying=False)
    assert (earlier.lead, earlier.time, earlier.elapsed) == pytest.approx((30.0, 1030.0, 130.0))
    cold = policy.start(aircraft, lead_time=30.0, replaces=None, follower=None, flying=False)
    assert isinstance(cold, PlanStart)
    assert (cold.lead, cold.time, cold.elapsed) == pytest.approx((30.0, 1030.0, 0.0))


def test_the_start_state_is_straight_ahead_at_the_ground_velocity():
    policy = ReplanningPolicy()
    aircraft = ownship(1000.0, 2000.0, stamp=500.0, velocity=(200.0, -50.0))
    start = policy.start(aircraft, lead_time=30.0, replaces=None, follower=None, flying=True)
    # 30 s at (200, -50) m/s: 6 km east, 1.5 km south; altitude, heading, speed, mass kept
    np.testing.assert_allclose(start.state.position, [7000.0, 500.0, ALTITUDE])
    assert start.state.heading == 0.3 and start.state.airspeed == 210.0
    assert start.state.mass == 64000.0 and start.state.flight_path_angle == 0.01
    np.testing.assert_allclose(aircraft.state.position, [1000.0, 2000.0, ALTITUDE])


def follower_east_then_north() -> PlanFollower:
    """A plan from t = 1000 s: 20 km east in 100 s, then 20 km north in 100 s."""
    return PlanFollower(
        1000.0,
        np.array([0.0, 100.0, 200.0]),
        np.array([[0.0, 0.0, ALTITUDE], [20 * KM, 0.0, ALTITUDE], [20 * KM, 20 * KM, ALTITUDE]]),
        np.array([0.0, math.pi / 2, math.pi / 2]),
        np.array([200.0, 200.0, 220.0]),
    )


def test_the_start_state_is_on_the_plan_flown():
    policy = ReplanningPolicy()
    aircraft = ownship(19 * KM, 3 * KM, stamp=1100.0)
    start = policy.start_state(aircraft, 50.0, follower_east_then_north(), flying=True)
    # t = 150 s of the plan: half way up the northbound leg
    np.testing.assert_allclose(start.position, [20 * KM, 10 * KM, ALTITUDE])
    assert start.heading == pytest.approx(math.pi / 2)
    assert start.airspeed == pytest.approx(210.0)
    assert start.mass == 64000.0


def test_the_start_state_is_straight_ahead_when_the_plan_is_not_flown_or_over():
    policy = ReplanningPolicy()
    follower = follower_east_then_north()
    aircraft = ownship(19 * KM, 3 * KM, stamp=1100.0)
    not_flown = policy.start_state(aircraft, 50.0, follower, flying=False)
    np.testing.assert_allclose(not_flown.position, [29 * KM, 3 * KM, ALTITUDE])
    beyond = policy.start_state(aircraft, 150.0, follower, flying=True)  # t = 1250 s > 1200 s
    np.testing.assert_allclose(beyond.position, [49 * KM, 3 * KM, ALTITUDE])


def standing(callsign: str = "AFR1") -> Request:
    return Request(callsign, (300 * KM, 0.0))


def test_a_first_plan_waits_for_the_sim_rate_and_a_forecast_or_the_forecast_wait():
    policy = ReplanningPolicy()
    flight = FlightRecord("AFR1", request=standing())
    due = policy.first_plan_due
    assert not due(flight, 100.0, busy=False, forecast_known=True, rate_known=False)
    assert flight.first_seen == 100.0
    assert due(flight, 101.0, busy=False, forecast_known=True, rate_known=True)
    assert not due(flight, 109.0, busy=False, forecast_known=False, rate_known=True)
    assert due(flight, 110.0, busy=False, forecast_known=False, rate_known=True)  # 10 s seen
    assert flight.first_seen == 100.0
    assert not due(flight, 110.0, busy=True, forecast_known=True, rate_known=True)
    failed = FlightRecord("AFR2", request=standing("AFR2"), status=(PlanStatus.INFEASIBLE, ""))
    assert not due(failed, 110.0, busy=False, forecast_known=True, rate_known=True)
    planned = FlightRecord("AFR3", request=standing("AFR3"), plan=Plan(PlanStatus.OK, ""))
    assert not due(planned, 110.0, busy=False, forecast_known=True, rate_known=True)


def test_a_new_forecast_rechecks_the_flights_with_a_plan_or_a_failure():
    flights = {
        "C": FlightRecord("C", request=standing("C")),  # waiting for its first plan
        "B": FlightRecord("B", request=standing("B"), status=(PlanStatus.SOLVER_FAILED, "")),
        "A": FlightRecord("A", request=standing("A"), plan=Plan(PlanStatus.OK, "")),
        "D": FlightRecord("D", plan=Plan(PlanStatus.OK, "")),  # no request any more
    }
    assert ReplanningPolicy.forecast_rechecks(flights) == ["A", "B"]


def test_checks_and_replans_of_a_flight_without_a_plan_of_its_target_are_plans():
    request = standing()
    flown = FlightRecord("AFR1", request=request, request_of_plan=request)
    flown.plan = Plan(PlanStatus.OK, "")
    assert ReplanningPolicy.has_plan_for(flown, request)
    assert not ReplanningPolicy.has_plan_for(flown, Request("AFR1", (0.0, 100 * KM)))
    assert not ReplanningPolicy.has_plan_for(None, request)
    flown.plan = Plan(PlanStatus.INFEASIBLE, "")
    assert not ReplanningPolicy.has_plan_for(flown, request)
    assert ReplanningPolicy.job_kind(CHECK, has_plan=False) == PLAN
    assert ReplanningPolicy.job_kind(REPLAN, has_plan=False) == PLAN
    assert ReplanningPolicy.job_kind(CHECK, has_plan=True) == CHECK
    assert ReplanningPolicy.job_kind(REPLAN, has_plan=True) == REPLAN
    assert ReplanningPolicy.job_kind(PLAN, has_plan=True) == PLAN


def test_a_plan_finished_after_its_start_is_late():
    assert ReplanningPolicy.lateness(now=1012.5, start_time=1000.0) == pytest.approx(12.5)
    assert ReplanningPolicy.lateness(now=990.0, start_time=1000.0) < 0


def test_an_aircraft_off_its_plan_is_replanned_once_until_it_is_back():
    straight_east = PlanFollower(
        1000.0,
        np.array([0.0, 500.0]),
        np.array([[0.0, 0.0, ALTITUDE], [100 * KM, 0.0, ALTITUDE]]),
        np.zeros(2),
        np.full(2, 200.0),
    )
    flight = FlightRecord("AFR1", request=standing(), follower=straight_east)
    off = ReplanningPolicy.off_plan
    assert off(flight, ownship(40 * KM, 12 * KM, 1200.0), 10 * KM, flying=True) == pytest.approx(
        12 * KM
    )
    assert flight.off_plan_since == 1200.0
    assert off(flight, ownship(45 * KM, 13 * KM, 1220.0), 10 * KM, flying=True) is None
    assert off(flight, ownship(50 * KM, -8 * KM, 1250.0), 10 * KM, flying=True) is None
    assert flight.off_plan_since is None
    assert off(flight, ownship(55 * KM, -11 * KM, 1280.0), 10 * KM, flying=True) == pytest.approx(
        11 * KM
    )
    other = FlightRecord("AFR2", request=standing("AFR2"), follower=straight_east)
    assert off(other, ownship(40 * KM, 12 * KM, 1200.0), 10 * KM, flying=False) is None
    assert off(other, ownship(0.0, 12 * KM, 900.0), 10 * KM, flying=True) is None  # before it
    assert off(other, ownship(90 * KM, 30 * KM, 1600.0), 10 * KM, flying=True) is None  # after
    assert other.off_plan_since is None


def cell(cell_id: int, east: float, north: float, north_speed: float = 0.0) -> CellTrack:
    """A circular cell at (east, north) at t = 0 drifting north, valid 0-3000 s every 300 s."""
    times = np.arange(0.0, 3000.1, 300.0)
    centers = np.stack([np.full(times.size, east), north + north_speed * times], axis=1)
    shapes = np.repeat((np.eye(2) / CELL_RADIUS**2)[None], times.size, axis=0)
    return CellTrack(cell_id, times, centers, shapes, ALTITUDE, PROTECTED, 0.0)


# Four aircraft flying east at 200 m/s from east 0 at t = 0, 100 km apart; waypoints W1, W2,
# W3 at east 100, 300, 500 km (reached at t = 500, 1500, 2500 s).
NORTHS = {"AFR1": 0.0, "AFR2": 100 * KM, "AFR3": 200 * KM, "AFR4": 300 * KM}
WAYPOINTS = {"W1": 100 * KM, "W2": 300 * KM, "W3": 500 * KM}
CELLS = (
    cell(1, 200 * KM, 10 * KM),  # 10 km off AFR1's route between W1 and W2: met
    cell(2, 200 * KM, 140 * KM),  # 40 km off AFR2's route, more than 25 km: not met
    # on AFR3's route at east 400 km at t = 0, 200 km north of it when AFR3 gets there (2000 s)
    cell(3, 400 * KM, 200 * KM, north_speed=100.0),
    # on AFR3's route now, 100 km north of it when AFR3 gets there; on AFR4's route at east
    # 200 km at t = 1000 s, when AFR4 gets there: met between W1 and W2
    cell(4, 200 * KM, 200 * KM, north_speed=100.0),
)


def fleet():
    names = tuple(WAYPOINTS)
    ownships = {c: ownship(0.0, north, 0.0, route=names) for c, north in NORTHS.items()}
    routes = {
        c: {name: np.array([east, north, ALTITUDE]) for name, east in WAYPOINTS.items()}
        for c, north in NORTHS.items()
    }
    return ownships, routes


def test_only_aircraft_meeting_a_cell_when_they_get_there_are_planned_beyond_it():
    ownships, routes = fleet()
    requests, refused = ReplanningPolicy.auto_requests(
        ownships, routes, CELLS, {}, max_flights=10, vertical=False
    )
    assert refused == []
    assert requests == [
        Request("AFR1", (300 * KM, 0.0), source="auto", waypoint="W2"),
        Request("AFR4", (300 * KM, 300 * KM), source="auto", waypoint="W2"),
    ]


def test_a_cell_on_the_last_leg_gives_the_last_waypoint_and_3d_goals_have_altitude():
    ownships, routes = fleet()
    requests, _ = ReplanningPolicy.auto_requests(
        {"AFR1": ownships["AFR1"]}, routes, (cell(5, 420 * KM, 5 * KM),), {}, 10, vertical=True
    )
    assert requests == [Request("AFR1", (500 * KM, 0.0, ALTITUDE), source="auto", waypoint="W3")]


def test_the_remaining_route_alone_counts():
    ownships, routes = fleet()
    # AFR1 past W1 and W2 (only W3 left, from east 0): the straight leg to W3 still meets cell 1
    ahead = {"AFR1": ownship(0.0, 0.0, 0.0, route=("W3",))}
    requests, _ = ReplanningPolicy.auto_requests(ahead, routes, CELLS[:1], {}, 10, False)
    assert [r.waypoint for r in requests] == ["W3"]
    # no route left, or no flight plan: nothing to plan to
    done = {"AFR1": ownship(0.0, 0.0, 0.0, route=())}
    assert ReplanningPolicy.auto_requests(done, routes, CELLS, {}, 10, False) == ([], [])
    assert ReplanningPolicy.auto_requests(ownships, {}, CELLS, {}, 10, False) == ([], [])
    assert ReplanningPolicy.auto_requests(ownships, routes, (), {}, 10, False) == ([], [])


def test_requests_of_other_sources_the_same_waypoint_and_max_flights_are_respected():
    ownships, routes = fleet()
    to_w2 = Request("AFR4", (300 * KM, 300 * KM), source="auto", waypoint="W2")
    flights = {
        "AFR1": FlightRecord("AFR1", request=standing()),  # standing request: left alone
        "AFR4": FlightRecord("AFR4", request=to_w2),  # already planned to W2
    }
    requests, refused = ReplanningPolicy.auto_requests(ownships, routes, CELLS, flights, 10, False)
    assert requests == [] and refused == []
    # an automatic request to another waypoint is replaced
    flights["AFR4"].request = Request("AFR4", (100 * KM, 300 * KM), source="auto", waypoint="W1")
    requests, refused = ReplanningPolicy.auto_requests(ownships, routes, CELLS, flights, 2, False)
    assert requests == [to_w2] and refused == []
    # a new aircraft beyond max_flights is refused
    del flights["AFR1"]
    flights["AFR9"] = FlightRecord("AFR9", request=standing("AFR9"))
    requests, refused = ReplanningPolicy.auto_requests(ownships, routes, CELLS, flights, 2, False)
    assert requests == [to_w2] and refused == ["AFR1"]
    requests, refused = ReplanningPolicy.auto_requests(ownships, routes, CELLS, flights, 3, False)
    assert [r.callsign for r in requests] == ["AFR1", "AFR4"] and refused == []


def test_route_checks_are_periodic_and_brought_forward_by_new_inputs():
    policy = ReplanningPolicy(ReplanningSettings(auto_period=30.0))
    assert not policy.auto_check_due(100.0, rate_known=False)
    assert policy.auto_check_due(100.0, rate_known=True)
    assert not policy.auto_check_due(129.0, rate_known=True)
    assert policy.auto_check_due(130.0, rate_known=True)
    policy.expedite_auto_check()
    assert policy.auto_check_due(131.0, rate_known=True)
    assert not policy.auto_check_due(132.0, rate_known=True)


def test_aircraft_absent_too_long_are_forgotten_unless_busy_or_standing():
    flights = {
        "GONE": FlightRecord("GONE", request=Request("GONE", (0.0, 0.0), source="auto")),
        "EDGE": FlightRecord("EDGE"),
        "HERE": FlightRecord("HERE"),
        "BUSY": FlightRecord("BUSY"),
        "STAND": FlightRecord("STAND", request=standing("STAND")),
        "NEVER": FlightRecord("NEVER"),  # never seen
    }
    for callsign, seen in (("GONE", 100.0), ("EDGE", 140.0), ("BUSY", 50.0), ("STAND", 50.0)):
        flights[callsign].last_seen = seen
    ReplanningPolicy.note_seen(flights, {"HERE", "UNKNOWN"}, 200.0)
    assert flights["HERE"].last_seen == 200.0 and flights["NEVER"].last_seen is None
    gone = ReplanningPolicy.absent_too_long(flights, 200.0, 60.0, {"BUSY": 1, "EDGE": 0})
    assert gone == ["GONE"]  # EDGE: absent exactly 60 s, not longer


def test_a_partial_message_keeps_the_last_state_of_flights_only():
    previous = {c: ownship(0.0, 0.0, 10.0) for c in ("A", "B", "X")}
    kept = ReplanningPolicy.kept_states(previous, flights={"A", "B"}, listed={"B"})
    assert kept == {"A": previous["A"]}


def test_outcomes_of_an_earlier_clock_are_stale():
    policy = ReplanningPolicy()
    wall = np.arange(0.0, 2.01, 0.1)
    feed_states(policy, wall, 20.0 * wall)
    assert policy.auto_check_due(40.0, rate_known=True)
    epoch = policy.epoch
    assert policy.is_current(epoch)
    policy.clock_reset()
    assert not policy.is_current(epoch) and policy.is_current(epoch + 1)
    assert not policy.rate_known and policy.sim_rate() == 1.0  # measured anew
    feed_states(policy, [10.0, 11.5], [0.0, 3.0])
    assert policy.auto_check_due(3.0, rate_known=policy.rate_known)  # checked at once


def test_which_failures_make_the_flown_plan_stale():
    applies = ReplanningPolicy.failure_applies
    flown = standing()
    other_goal = Request("AFR1", (0.0, 100 * KM), source="goal")
    assert applies(PlanStatus.INFEASIBLE, flown, flown)
    assert applies(PlanStatus.SOLVER_FAILED, standing(), None)  # no plan yet: the status shows
    assert not applies(PlanStatus.PREEMPTED, flown, flown)
    assert not applies(PlanStatus.INFEASIBLE, other_goal, None)  # a goal without a plan flown
    assert not applies(PlanStatus.INFEASIBLE, other_goal, flown)  # another target than flown
    assert applies(PlanStatus.INFEASIBLE, Request("AFR1", flown.goal, source="goal"), flown)
