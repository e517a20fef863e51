"""Closed loop around a storm: the simulator flies AFR001 by the trajectory planner's plans.

``data/storm_avoidance.yaml`` is the default scenario's storm encounter: a 42.2 x 14.4 km
cell drifting north across the A320's route, with centre noise, rotation and stochastic
wind. In each seeded run the simulator, the trajectory planner (auto_command on, re-planning
on forecasts) and, in the first run, the reach-avoid node run as separate processes. The
flown path is checked against the TRUE cells of /weather/truth (the ellipse itself; the
protected radius is the planner's margin, not the hazard).

The promise is the reach-avoid weather table's success probability at the ownship's start
(thesis Theorem 4.1, case study 2, built by the node from the first forecast). With N runs
the number of runs that stay out must reach the binomial 1 % lower quantile of
Binomial(N, promise): the stated tolerance. Each run starts held (the simulator's ``hold``)
until the recorder has the traffic and the planner its first plan, so that how fast the
processes find each other on a busy machine does not decide what is flown. The scenario is not
trivially safe: flying
straight on from the start at its ground velocity enters the true cell (in every one of
the three seeds when this was written; the test asks for at least one).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess, call_service, set_parameters, wait_ready
from scipy.stats import binom

from atm_common.conversions import from_time as seconds
from atm_msgs.msg import AircraftStateArray, TrajectoryPlan, WeatherForecast
from atm_msgs.srv import QueryPolicy

pytestmark = pytest.mark.e2e

SCENARIO = Path(__file__).parent / "data" / "storm_avoidance.yaml"
SEEDS = (0, 1, 2)
REAL_TIME_FACTOR = 20.0
GOAL = "[-250000.0, -200000.0]"
START = (-650_000.0, -200_000.0, 0.0)  # AFR001 at 20:00, heading east
START_TIME = 72000.0  # 20:00 [s]
STREAM = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
HISTORY = QoSProfile(
    depth=500, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def true_cells(listener: Listener) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(time, centre (2,), M (2, 2)) of every true cell snapshot received."""
    cells = []
    for message in listener.received("/weather/truth"):
        for snapshot in message.snapshots:
            for cell in snapshot.cells:
                cells.append(
                    (
                        seconds(snapshot.valid_time),
                        np.array([cell.center.x, cell.center.y]),
                        np.asarray(cell.shape_matrix, dtype=float).reshape(2, 2),
                    )
                )
    return sorted(cells, key=lambda entry: entry[0])


def intrusions(track: list[tuple[float, np.ndarray]], cells) -> int:
    """Track points inside the true cell nearest in time (truth every 10 s)."""
    times = np.array([c[0] for c in cells])
    inside = 0
    for t, position in track:
        _, centre, shape = cells[int(np.argmin(np.abs(times - t)))]
        offset = position - centre
        inside += int(offset @ shape @ offset < 1.0)
    return inside


def run_once(seed: int, logs: Path, with_reach: bool, conflict_table: Path | None = None) -> dict:
    listener = Listener(f"storm_test_{seed}")
    listener.subscribe(AircraftStateArray, "/aircraft_states", STREAM)
    listener.subscribe(WeatherForecast, "/weather/truth", HISTORY)
    listener.subscribe(TrajectoryPlan, "/trajectory/plan", HISTORY)
    listener.subscribe(DiagnosticArray, "/diagnostics", STREAM)
    planner = NodeProcess(
        "atm_trajectory",
        "trajectory_planner",
        {
            "use_sim_time": True,
            "callsign": "AFR001",
            "goal": GOAL,
            "auto_command": True,
        },
        logs / f"trajectory_planner_{seed}.log",
    )
    # A conflict-probe table of the session, so that the node builds none into the user's cache
    # meanwhile.
    reach = (
        NodeProcess(
            "atm_reach",
            "reach_avoid",
            {"use_sim_time": True, "conflict_table": str(conflict_table)},
            logs / f"reach_avoid_{seed}.log",
        )
        if with_reach
        else None
    )
    simulator = None
    promise = None
    try:
        wait_ready(
            listener,
            ["trajectory_planner", "reach_avoid"] if reach is not None else ["trajectory_planner"],
            180.0,
        )
        simulator = NodeProcess(
            "atm_sim",
            "simulator",
            {
                "scenario": str(SCENARIO),
                "seed": seed,
                "real_time_factor": REAL_TIME_FACTOR,
                "stop_at_end": True,
                "hold": True,
            },
            logs / f"simulator_{seed}.log",
        )
        if reach is not None:
            reach.wait_for_output("weather table for forecast 1 built", 180.0)
            client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
            assert client.wait_for_service(timeout_sec=10.0)
            answer = call_service(
                client,
                QueryPolicy.Request(
                    table="weather",
                    relative_x=START[0],
                    relative_y=START[1],
                    relative_heading=START[2],
                ),
            )
            assert answer.status == QueryPolicy.Response.OK and answer.in_domain, (
                answer.status_message
            )
            promise = float(answer.probability)
        listener.wait_for(
            lambda: any(
                a.callsign == "AFR001"
                for m in listener.received("/aircraft_states")
                for a in m.aircraft
            ),
            120.0,
            "the held traffic",
        )
        listener.wait_for(
            lambda: any(
                p.status == TrajectoryPlan.OK for p in listener.received("/trajectory/plan")
            ),
            300.0,
            "the first plan",
        )
        set_parameters(listener, "simulator", hold=False)
        simulator.process.wait(timeout=960.0 / REAL_TIME_FACTOR + 120.0)
        assert simulator.process.returncode == 0, simulator.output()[-3000:]
        # the states of the scenario's last second are on their way to the listener
        listener.wait_for(
            lambda: (
                seconds(listener.received("/aircraft_states")[-1].header.stamp)
                >= START_TIME + 16 * 60.0 - 1.0
            ),
            60.0,
            "the states of the scenario's end",
        )
    finally:
        for process in (simulator, reach, planner):
            if process is not None:
                process.stop()
        states = listener.received("/aircraft_states")
        cells = true_cells(listener)
        plans = listener.received("/trajectory/plan")
        listener.close()
    track = [
        (seconds(m.header.stamp), np.array([a.position.x, a.position.y]))
        for m in states
        for a in m.aircraft
        if a.callsign == "AFR001"
    ]
    assert track and cells, "states and true cells were recorded"
    # Straight on from the scenario's start at the first received ground velocity (the wind's
    # drift included): the counterfactual the plans must beat.
    first = next(a for a in states[0].aircraft if a.callsign == "AFR001")
    velocity = np.array([first.ground_velocity.x, first.ground_velocity.y])
    straight = [(t, np.array(START[:2]) + (t - START_TIME) * velocity) for t, _ in track]
    return {
        "promise": promise,
        "inside": intrusions(track, cells),
        "straight_inside": intrusions(straight, cells),
        "plans": sorted(
            {p.plan_id for p in plans if p.status == TrajectoryPlan.OK and not p.stale}
        ),
        "end": track[-1][1],
        "log": planner.log_path.read_text(),
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory, small_probe_table):
    logs = tmp_path_factory.mktemp("storm")
    return [
        run_once(seed, logs, with_reach=index == 0, conflict_table=small_probe_table)
        for index, seed in enumerate(SEEDS)
    ]


def test_the_storm_is_on_the_route(runs):
    """Flying straight on enters a true cell in at least one run: the scenario is not trivially
    safe."""
    assert any(run["straight_inside"] > 0 for run in runs), [
        run["straight_inside"] for run in runs
    ]


def test_planned_flights_stay_out_of_the_true_cells_as_often_as_the_table_promises(runs):
    promise = runs[0]["promise"]
    assert promise is not None and 0.0 < promise <= 1.0
    clear = sum(run["inside"] == 0 for run in runs)
    print(
        f"\nweather table promise {promise:.4f}; track points inside the true cell per run "
        f"{[run['inside'] for run in runs]}; flying straight on "
        f"{[run['straight_inside'] for run in runs]}; "
        f"plans per run {[len(run['plans']) for run in runs]}"
    )
    # Smallest k with P(X < k) <= 1 % for X ~ Binomial(N, promise).
    needed = max(k for k in range(len(runs) + 1) if binom.cdf(k - 1, len(runs), promise) <= 0.01)
    assert clear >= needed, (
        f"{clear} of {len(runs)} runs stayed out of the true cells; the table promises "
        f"{promise:.3f}, so at least {needed} must: {[run['inside'] for run in runs]}"
    )
    for run in runs:
        assert run["plans"], "every run flew a plan"
        assert "re-plan" in run["log"] or len(run["plans"]) >= 1
        # The flight went on towards the goal (the plans did not stop it short of the storm).
        assert run["end"][0] > -560_000.0
