"""The runway manager across a simulator restart: real processes, real topics.

A simulator flies ``data/runway_switch_scenario.yaml`` until arrivals have landed and
the manager has commanded them; it is stopped and a new simulator starts the same
scenario from its beginning, so /clock jumps back. The manager must start again cleanly:
its schedules are stamped on the new clock, they plan every arrival of the flight plans
again (those that had landed or entered in the first run included), and what it commands
after the restart it commands on the new clock.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess

from atm_common.conversions import from_time as seconds
from atm_common.scenario import load_scenario
from atm_msgs.msg import AircraftCommand, AircraftState, AircraftStateArray, RunwaySchedule

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "runway_switch_scenario.yaml"
SEED = 4
HISTORY = QoSProfile(
    depth=200, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
STREAM = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
LANDED_BEFORE_RESTART = 2


def simulator(logs: Path, name: str) -> NodeProcess:
    return NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(SCENARIO),
            "seed": SEED,
            "physics_step": 1.0,
            "publish_rate": 1.0,
            "real_time_factor": 60.0,
            "stop_at_end": False,
            "progress_period": 600.0,
        },
        logs / f"{name}.log",
    )


def landed(messages: list[AircraftStateArray]) -> set[str]:
    return {
        a.callsign for m in messages for a in m.aircraft if a.flight_mode == AircraftState.LANDED
    }


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    logs = tmp_path_factory.mktemp("runway_restart")
    scenario = load_scenario(SCENARIO, seed=SEED)
    flight_plans = scenario.arrivals.aircraft
    listener = Listener("runway_restart_listener")
    for message_type, topic, qos in [
        (RunwaySchedule, "/runway/schedule", HISTORY),
        (AircraftStateArray, "/aircraft_states", STREAM),
        (AircraftCommand, "/aircraft_commands", STREAM),
        (DiagnosticArray, "/diagnostics", STREAM),
    ]:
        listener.subscribe(message_type, topic, qos)
    manager = NodeProcess(
        "atm_runway",
        "runway_manager",
        {
            "use_sim_time": True,
            "terminal_area": str(SCENARIO),
            "auto_command": True,
            "replan_period": 60.0,
            "planning_horizon": 3600.0,
            "switch_window_half_width": 300.0,
        },
        logs / "runway_manager.log",
    )
    first = second = None
    record = {
        "flight_plans": {a.callsign for a in flight_plans},
        "restart_time": scenario.start_time,
    }
    try:
        schedules = lambda: listener.received("/runway/schedule")  # noqa: E731
        listener.wait_for(lambda: schedules(), 60, "the runway manager's first (waiting) schedule")
        first = simulator(logs, "simulator_first")
        listener.wait_for(
            lambda: len(landed(listener.received("/aircraft_states"))) >= LANDED_BEFORE_RESTART,
            300,
            f"{LANDED_BEFORE_RESTART} arrivals to land in the first run",
        )
        record["first_exit"] = first.stop()
        record["landed_first"] = landed(listener.received("/aircraft_states"))
        record["last_first_stamp"] = max(
            seconds(m.header.stamp) for m in listener.received("/aircraft_states")
        )
        record["schedules_before"] = len(schedules())
        record["commands_before"] = len(listener.received("/aircraft_commands"))
        second = simulator(logs, "simulator_second")

        def replanned() -> list[RunwaySchedule]:
            return [
                s
                for s in schedules()[record["schedules_before"] :]
                if s.status == RunwaySchedule.OK
                and not s.stale
                and seconds(s.header.stamp) < record["last_first_stamp"]
            ]

        # The new simulator's flight plans may arrive after its first states: wait for a schedule
        # that has them.
        listener.wait_for(
            lambda: any(
                {a.callsign for a in s.arrivals} >= record["flight_plans"] for s in replanned()
            ),
            120,
            "a feasible schedule on the restarted clock that plans every arrival",
        )
        listener.wait_for(
            lambda: any(
                seconds(c.header.stamp) < record["last_first_stamp"]
                for c in listener.received("/aircraft_commands")[record["commands_before"] :]
            ),
            120,
            "commands on the restarted clock",
        )
        record["replanned"] = replanned()

        def statuses() -> list:
            return [
                s
                for array in listener.received("/diagnostics")
                for s in array.status
                if s.name == "atm_runway: runway_manager"
            ]

        # The cycle publishes its diagnostics after its commands: wait for the ones that follow
        # them.
        count = len(statuses())
        listener.wait_for(
            lambda: len(statuses()) > count + 1, 30, "diagnostics after the commands"
        )
        record["diagnostics"] = statuses()
        record["commands_after"] = listener.received("/aircraft_commands")[
            record["commands_before"] :
        ]
        assert manager.running(), f"runway_manager died:\n{manager.output()[-3000:]}"
    finally:
        record["second_exit"] = second.stop() if second is not None else None
        if first is not None and "first_exit" not in record:
            first.stop()
        record["manager_exit"] = manager.stop()
        record["manager_log"] = manager.log_path.read_text()
        listener.close()
    return record


def test_after_the_restart_every_arrival_is_planned_again(run):
    """The arrivals that landed (or flew) in the first run are planned again: nothing stays
    'landed' or 'gone'."""
    assert len(run["landed_first"]) >= LANDED_BEFORE_RESTART
    schedule = run["replanned"][-1]
    planned = {a.callsign for a in schedule.arrivals}
    assert planned == run["flight_plans"], sorted(run["flight_plans"] - planned)
    assert run["landed_first"] <= planned
    assert all(seconds(a.landing_time) > seconds(schedule.header.stamp) for a in schedule.arrivals)


def test_the_manager_counts_the_reset_and_commands_on_the_new_clock(run):
    values = {kv.key: kv.value for kv in run["diagnostics"][-1].values}
    assert values["clock_resets"] == "1"
    restart, end_of_first = run["restart_time"], run["last_first_stamp"]
    stamps = [seconds(c.header.stamp) for c in run["commands_after"]]
    first_new = next(i for i, t in enumerate(stamps) if t < end_of_first)
    assert all(restart <= t < end_of_first for t in stamps[first_new:]), (
        "a command stamped on the first run's clock after the manager had started on the new one"
    )
    assert "clock jumped back" in run["manager_log"]


def test_nodes_exit_cleanly(run):
    assert run["manager_exit"] == 0, run["manager_log"][-3000:]
    assert run["first_exit"] == 0 and run["second_exit"] == 0
