"""Planning many aircraft: the route goal, one planning job, and the pool of planning processes.

Truths: geometry for the route goal (a cell placed on a known leg, a moving cell that is on
the route only before the flight gets there); for the pool, the same job solved in this
process by :class:`OnlinePlanner` (IPOPT is deterministic: the pool must return the same
plan), and the per-callsign rules stated in :mod:`atm_trajectory.pool`.
"""

from __future__ import annotations

import os
import signal
import threading

import numpy as np
import pytest

from atm_trajectory.forecast import CellTrack, clearance
from atm_trajectory.online import CHECK, PLAN, REPLAN, OnlinePlanner, PlanningJob, route_goal
from atm_trajectory.planner import AircraftState, PlannerSettings, PlanStatus
from atm_trajectory.pool import PlannerPool, Ticket

pytestmark = pytest.mark.unit

KM = 1000.0
SPEED = 218.0
SETTINGS = PlannerSettings(samples_per_mode=20, max_iterations=2, solver_iterations=300)


def static_cell(
    cell_id: int, east: float, north: float, radius: float, protected: float = 5 * KM
) -> CellTrack:
    shape = np.eye(2) / radius**2
    return CellTrack(
        cell_id,
        times=np.array([0.0, 1e5]),
        centers=np.array([[east, north], [east, north]]),
        shape_matrices=np.array([shape, shape]),
        altitude=11000.0,
        protected_radius=protected,
        vertical_semi_axis=0.0,
    )


ROUTE = [
    ("A", np.array([100 * KM, 0.0, 11000.0])),
    ("B", np.array([200 * KM, 0.0, 11000.0])),
    ("C", np.array([300 * KM, 0.0, 11000.0])),
]
START = np.array([0.0, 0.0, 11000.0])


def test_route_goal_is_the_first_waypoint_beyond_the_last_cell_met():
    assert route_goal(START, SPEED, 0.0, ROUTE, [static_cell(1, 150 * KM, 0.0, 20 * KM)])[0] == "B"
    assert (
        route_goal(
            START,
            SPEED,
            0.0,
            ROUTE,
            [static_cell(1, 150 * KM, 0.0, 20 * KM), static_cell(2, 250 * KM, 3 * KM, 10 * KM)],
        )[0]
        == "C"
    )
    assert route_goal(START, SPEED, 0.0, ROUTE, [static_cell(1, 50 * KM, 0.0, 10 * KM)])[0] == "A"
    # A cell 40 km off the route, 10 km radius + 5 km protected: not met.
    assert (
        route_goal(START, SPEED, 0.0, ROUTE, [static_cell(1, 150 * KM, 40 * KM, 10 * KM)]) is None
    )
    # Only the protected radius reaches the route: met.
    assert (
        route_goal(START, SPEED, 0.0, ROUTE, [static_cell(1, 150 * KM, 13 * KM, 10 * KM)])[0]
        == "B"
    )
    assert route_goal(START, SPEED, 0.0, ROUTE, []) is None
    assert route_goal(START, SPEED, 0.0, [], [static_cell(1, 150 * KM, 0.0, 20 * KM)]) is None


def test_route_goal_is_time_consistent():
    """A cell crossing the second leg northwards at 50 m/s is there at t = 0 but gone when the
    flight arrives."""
    shape = np.eye(2) / (10 * KM) ** 2
    crossing = CellTrack(
        7,
        times=np.array([0.0, 1000.0]),
        centers=np.array([[150 * KM, 0.0], [150 * KM, 50 * KM]]),
        shape_matrices=np.array([shape, shape]),
        altitude=11000.0,
        protected_radius=0.0,
        vertical_semi_axis=0.0,
    )
    # the flight is at 150 km after 688 s
    assert route_goal(START, SPEED, 0.0, ROUTE, [crossing]) is None
    late = CellTrack(
        7,
        times=crossing.times + 600.0,
        centers=crossing.centers,
        shape_matrices=crossing.shape_matrices,
        altitude=11000.0,
        protected_radius=0.0,
        vertical_semi_axis=0.0,
    )
    assert route_goal(START, SPEED, 0.0, ROUTE, [late])[0] == "B"  # there at 600-800 s


def job(callsign: str, north: float = 0.0, kind: str = PLAN, tracks=None, **fields) -> PlanningJob:
    initial = AircraftState(np.array([0.0, north, 11000.0]), SPEED, 0.0, 62400.0)
    tracks = (static_cell(1, 200 * KM, north + 5 * KM, 30 * KM),) if tracks is None else tracks
    return PlanningJob(
        callsign,
        (400 * KM, north),
        initial,
        start_time=0.0,
        ground_speed=SPEED,
        wind=None,
        tracks=tracks,
        forecast_id=1,
        corridor=100 * KM,
        margin=0.0,
        kind=kind,
        **fields,
    )


@pytest.fixture(scope="module")
def pool():
    log = []
    planners = PlannerPool(
        SETTINGS, workers=2, warm_up=False, log=lambda level, text: log.append((level, text))
    )
    planners.log = log
    yield planners
    planners.close()


def run(
    pool: PlannerPool, callsign: str, prepared, is_goal: bool = False, on_iteration=None
) -> Ticket:
    ticket = Ticket(
        callsign,
        prepare=lambda: prepared,
        on_done=lambda outcome: None,
        is_goal=is_goal,
        on_iteration=on_iteration,
    )
    pool.submit(ticket)
    return ticket


@pytest.mark.slow
def test_pool_plans_as_the_core_does_and_keeps_each_callsign_on_its_worker(pool):
    reference = OnlinePlanner(SETTINGS).run(job("REF"))
    assert reference.planned and reference.plan.obstacles
    iterations = []
    tickets = [
        run(pool, f"AC{k}", job(f"AC{k}"), on_iteration=iterations.append if k == 0 else None)
        for k in range(3)
    ]
    for ticket in tickets:
        assert ticket.done.wait(600.0)
        outcome = ticket.outcome
        assert outcome.planned, outcome.message
        assert outcome.plan.mode_sequence == reference.plan.mode_sequence
        assert outcome.plan.cost == pytest.approx(reference.plan.cost, rel=1e-6)
        np.testing.assert_allclose(outcome.plan.positions, reference.plan.positions, atol=1e-3)
        # crossed processes light
        assert outcome.plan.trajectory is None and outcome.plan.warm_start is None
        times = outcome.plan.dense_times
        assert clearance(
            (static_cell(1, 200 * KM, 5 * KM, 30 * KM),), times, outcome.plan.dense_positions
        ).clear
    assert iterations and iterations[0].iteration == 1
    # The same forecast again: the check runs on the worker holding the plan, which stands.
    check = run(pool, "AC1", job("AC1", kind=CHECK))
    assert check.done.wait(600.0)
    assert check.outcome.status == PlanStatus.OK and check.outcome.plan is None, (
        check.outcome.message
    )
    assert "theta" in check.outcome.message
    # The cell moved onto the plan's path: the check re-plans around it, from the geometric guess.
    moved = (static_cell(1, 200 * KM, -25 * KM, 30 * KM),)
    replan = run(pool, "AC1", job("AC1", kind=CHECK, tracks=moved))
    assert replan.done.wait(600.0)
    outcome = replan.outcome
    assert outcome.planned and outcome.replanned and not outcome.warm, outcome.message
    assert "puts cell 1 on it" in outcome.message
    assert clearance(moved, outcome.plan.dense_times, outcome.plan.dense_positions).clear


@pytest.mark.slow
def test_a_new_goal_preempts_only_its_own_callsign(pool):
    blocker = threading.Event()
    first = Ticket(
        "SAME",
        prepare=lambda: (blocker.wait(60.0), job("SAME"))[1],
        on_done=lambda o: None,
        is_goal=True,
    )
    other = run(pool, "OTHER", job("OTHER", north=50 * KM), is_goal=True)
    pool.submit(first)
    queued = run(pool, "SAME", job("SAME"), is_goal=True)  # waits behind the running first
    replacing = run(pool, "SAME", job("SAME", north=10 * KM), is_goal=True)
    blocker.set()
    for ticket in (first, queued, replacing, other):
        assert ticket.done.wait(600.0)
    assert queued.outcome.status == PlanStatus.PREEMPTED and queued.preempted
    assert first.preempted and first.outcome.status in (PlanStatus.PREEMPTED, PlanStatus.OK)
    assert replacing.outcome.planned, replacing.outcome.message
    assert replacing.outcome.plan.initial_state.position[1] == pytest.approx(10 * KM)
    assert other.outcome.planned and not other.preempted


@pytest.mark.slow
def test_replans_coalesce_and_yield_to_a_queued_goal(pool):
    blocker = threading.Event()
    busy = [
        Ticket(f"BUSY{k}", prepare=lambda: (blocker.wait(60.0), None)[1], on_done=lambda o: None)
        for k in range(pool.size)
    ]
    for ticket in busy:
        pool.submit(ticket)
    replan_1 = run(pool, "COAL", job("COAL", kind=REPLAN))
    replan_2 = run(pool, "COAL", job("COAL", kind=REPLAN))
    assert replan_1.done.is_set() and replan_1.outcome.status == PlanStatus.PREEMPTED
    goal = run(pool, "COAL", job("COAL"), is_goal=True)
    assert replan_2.done.is_set() and replan_2.outcome.status == PlanStatus.PREEMPTED
    late_replan = run(pool, "COAL", job("COAL", kind=REPLAN))
    assert late_replan.done.is_set() and late_replan.outcome.status == PlanStatus.PREEMPTED
    blocker.set()
    assert goal.done.wait(600.0) and goal.outcome.planned, goal.outcome.message
    assert all(ticket.done.wait(60.0) and ticket.outcome is None for ticket in busy)


@pytest.mark.slow
def test_a_dead_worker_fails_its_job_and_is_replaced(pool):
    victim = threading.Event()

    def prepare():
        victim.set()
        return job("DOOMED")

    doomed = Ticket("DOOMED", prepare=prepare, on_done=lambda o: None)
    pool.submit(doomed)
    assert victim.wait(60.0)
    worker = pool._workers[pool._pins["DOOMED"]]
    os.kill(worker.process.pid, signal.SIGKILL)
    assert doomed.done.wait(600.0)
    assert doomed.outcome.status == PlanStatus.SOLVER_FAILED and "died" in doomed.outcome.message
    assert any(level == "error" and "died" in text for level, text in pool.log)
    after = run(pool, "DOOMED", job("DOOMED"))
    assert after.done.wait(600.0) and after.outcome.planned, after.outcome.message
