"""Closed loop of the simulator and runway_manager on a short JFK arrival scenario.

``data/e2e_runway.yaml``: half an hour of the default scenario's arrivals on its graph
at half scale, while the surface wind veers and 22L/R exceed the tailwind limit. Both
nodes run as real processes on the simulator's clock until every arrival has landed;
the test then checks the flown landings, taken from ``/aircraft_states`` alone, against
truths of its own:

* every pair of landings on one runway is separated by the wake rule of
  ``atm_runway.separation`` (Table 5.1, leading x trailing category);
* the switch window is lambda -/+ delta_w with lambda computed here from the scenario's
  wind keyframes (the first time the mean tailwind on 22L/R passes 8 kt), the switch
  lies inside it, and arrivals entering before it land on 22L/R, after it on 31L/R.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess, call_service

from atm_common.conversions import from_time as seconds
from atm_common.scenario import load_scenario
from atm_msgs.msg import AircraftCommand, AircraftState, AircraftStateArray, RunwaySchedule
from atm_runway.separation import RUNWAY_SEPARATION

pytestmark = pytest.mark.e2e

SCENARIO = Path(__file__).parent / "data" / "e2e_runway.yaml"
SEED = 1
REAL_TIME_FACTOR = 60.0
PUBLISH_RATE = 1.0  # aircraft states per sim second: landing times are known to 1 s
HALF_WIDTH = 300.0  # delta_w [s]
KNOT = 1852.0 / 3600.0
MAX_TAILWIND = 8 * KNOT  # [m/s]
MAX_CROSSWIND = 20 * KNOT  # [m/s]
INITIAL = {"22L", "22R"}
NEXT = {"31L", "31R"}
HISTORY = QoSProfile(
    depth=500, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
RECORD = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)


def clock(text: str) -> float:
    parts = [float(p) for p in str(text).split(":")]
    return 3600 * parts[0] + 60 * parts[1] + (parts[2] if len(parts) > 2 else 0.0)


def first_infeasible_time(path: Path, runways: set[str]) -> float:
    """lambda with lambda_w = 0.5: the first second the mean wind breaks a limit on one of
    ``runways``.

    The scenario's wind is uniform; between keyframes its east and north components are
    linear in time. A runway "22L" lands towards compass 220 deg; the tailwind is the
    wind's component along the landing direction, the crosswind the one across it.
    """
    frames = yaml.safe_load(path.read_text())["wind"]["keyframes"]
    times = np.array([clock(f["time"]) for f in frames])
    # compass, clockwise from north
    towards = np.radians([f["from_deg"] + 180.0 for f in frames])
    speeds = np.array([f["speed_kt"] * KNOT for f in frames])
    east, north = speeds * np.sin(towards), speeds * np.cos(towards)
    grid = np.arange(times[0], times[-1] + 1.0, 1.0)
    wind = np.stack([np.interp(grid, times, east), np.interp(grid, times, north)], axis=1)
    broken = np.zeros(grid.size, dtype=bool)
    for runway in runways:
        heading = math.radians(10.0 * int(runway[:-1]))
        along = np.array([math.sin(heading), math.cos(heading)])
        across = np.array([math.cos(heading), -math.sin(heading)])
        broken |= (wind @ along > MAX_TAILWIND) | (np.abs(wind @ across) > MAX_CROSSWIND)
    assert broken.any(), "the scenario's wind never breaks a limit"
    return float(grid[np.argmax(broken)])


def landings(states: list[AircraftStateArray]) -> dict[str, tuple[float, str, int, float]]:
    """callsign -> (stamp of its LANDED state, runway, wake category, entry time)."""
    landed = {}
    for message in states:
        for aircraft in message.aircraft:
            if aircraft.flight_mode == AircraftState.LANDED and aircraft.callsign not in landed:
                landed[aircraft.callsign] = (
                    seconds(message.header.stamp),
                    aircraft.runway,
                    int(aircraft.wake_category),
                    float(aircraft.entry_time),
                )
    return landed


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """runway_manager, then the simulator at 1x until a schedule is out, then 60x until every
    arrival landed."""
    flight_plans = load_scenario(SCENARIO, seed=SEED).arrivals.aircraft
    logs = tmp_path_factory.mktemp("e2e_runway")
    listener = Listener("e2e_runway_listener")
    listener.subscribe(RunwaySchedule, "/runway/schedule", HISTORY)
    listener.subscribe(AircraftStateArray, "/aircraft_states", RECORD)
    listener.subscribe(AircraftCommand, "/aircraft_commands", RECORD)
    manager = NodeProcess(
        "atm_runway",
        "runway_manager",
        {
            "use_sim_time": True,
            "terminal_area": str(SCENARIO),
            "auto_command": True,
            "replan_period": 60.0,
            "freeze_horizon": 180.0,
            "planning_horizon": 3600.0,
            "switch_window_half_width": HALF_WIDTH,
        },
        logs / "runway_manager.log",
    )
    simulator = NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(SCENARIO),
            "seed": SEED,
            "physics_step": 1.0,
            "publish_rate": PUBLISH_RATE,
            "real_time_factor": 1.0,
            "stop_at_end": False,
            "progress_period": 600.0,
        },
        logs / "simulator.log",
    )
    record = {"flight_plans": flight_plans}
    try:
        schedules = lambda: listener.received("/runway/schedule")  # noqa: E731
        listener.wait_for(
            lambda: any(s.status == RunwaySchedule.OK and not s.stale for s in schedules()),
            60,
            "a feasible schedule",
        )
        client = listener.node.create_client(SetParameters, "/simulator/set_parameters")
        assert client.wait_for_service(timeout_sec=15.0)
        answer = call_service(
            client,
            SetParameters.Request(
                parameters=[
                    Parameter(
                        name="real_time_factor",
                        value=ParameterValue(
                            type=ParameterType.PARAMETER_DOUBLE, double_value=REAL_TIME_FACTOR
                        ),
                    )
                ]
            ),
        )
        assert answer.results[0].successful
        callsigns = {a.callsign for a in flight_plans}
        listener.wait_for(
            lambda: callsigns <= set(landings(listener.received("/aircraft_states"))),
            120,
            "every arrival to land",
        )
    finally:
        record["simulator_exit"] = simulator.stop()
        record["manager_exit"] = manager.stop()
        for topic in ("/runway/schedule", "/aircraft_states", "/aircraft_commands"):
            record[topic] = listener.received(topic)
        record["manager_log"] = manager.log_path.read_text()
        record["simulator_log"] = simulator.log_path.read_text()
        listener.close()
    return record


def feasible(record) -> list[RunwaySchedule]:
    return [s for s in record["/runway/schedule"] if s.status == RunwaySchedule.OK and not s.stale]


def test_every_landing_keeps_the_wake_separation(run):
    """Every arrival lands, and any two landings on one runway are Table 5.1 apart (to the 1 s
    state period)."""
    flown = landings(run["/aircraft_states"])
    assert set(flown) == {a.callsign for a in run["flight_plans"]}
    resolution = 1.0 / PUBLISH_RATE
    pairs = 0
    for runway in {r for _, r, _, _ in flown.values()}:
        order = sorted((c for c in flown if flown[c][1] == runway), key=lambda c: flown[c][0])
        for k, leader in enumerate(order):
            for trailer in order[k + 1 :]:
                gap = flown[trailer][0] - flown[leader][0]
                needed = RUNWAY_SEPARATION[flown[leader][2], flown[trailer][2]]
                assert gap >= needed - resolution - 1e-6, (
                    f"{runway}: {trailer} landed {gap:.0f} s behind {leader}, needs {needed:.0f} s"
                )
                pairs += 1
    assert pairs >= len(flown) - 4, "expected the landings to share the runways"
    assert "command rejected" not in run["simulator_log"], run["simulator_log"][-3000:]
    assert {c.command_type for c in run["/aircraft_commands"]} & {
        AircraftCommand.SPEED,
        AircraftCommand.HOLD,
    }


def test_switch_inside_its_window_and_flown_accordingly(run):
    """The window is lambda -/+ delta_w for lambda from the wind itself; the switch is inside, and
    obeyed."""
    lam = first_infeasible_time(SCENARIO, INITIAL)
    expected = (60.0 * round(lam / 60.0) - HALF_WIDTH, 60.0 * round(lam / 60.0) + HALF_WIDTH)
    named = [s for s in feasible(run) if list(s.next_configuration)]
    assert named, "no schedule planned a configuration switch"
    for schedule in named:
        assert (
            set(schedule.current_configuration) == INITIAL
            and set(schedule.next_configuration) == NEXT
        )
        start, end = seconds(schedule.switch_window_start), seconds(schedule.switch_window_end)
        assert start == pytest.approx(expected[0], abs=60.0) and end == pytest.approx(
            expected[1], abs=60.0
        ), f"schedule {schedule.schedule_id}: window [{start}, {end}], expected {expected}"
        assert start <= seconds(schedule.switch_time) <= end
    switch = seconds(named[-1].switch_time)
    assert expected[0] <= switch <= expected[1]
    later = [s for s in feasible(run) if seconds(s.header.stamp) > switch]
    assert later and all(set(s.current_configuration) == NEXT for s in later)
    flown = landings(run["/aircraft_states"])
    before = [c for c, (_, _, _, entry) in flown.items() if entry < switch]
    after = [c for c, (_, _, _, entry) in flown.items() if entry >= switch]
    assert before and after, "the traffic must straddle the switch"
    assert all(flown[c][1] in INITIAL for c in before), {c: flown[c][1] for c in before}
    assert all(flown[c][1] in NEXT for c in after), {c: flown[c][1] for c in after}


def test_nodes_exit_cleanly_on_sigint(run):
    assert run["manager_exit"] == 0, run["manager_log"][-3000:]
    assert run["simulator_exit"] == 0, run["simulator_log"][-3000:]
