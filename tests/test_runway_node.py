"""Integration test of the runway_manager node with the simulator: real processes, real topics.

One run of ``data/runway_switch_scenario.yaml`` (22 arrivals, a wind shift that makes
27L/R infeasible about 10:22): the runway manager plans and commands, the simulator flies.
The module fixture records every topic; the tests check the records against truths of
their own - Table 5.1 typed in here, the scenario's flight plans, the flown landings.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess
from visualization_msgs.msg import MarkerArray

from atm_common.conversions import from_time as seconds
from atm_common.ros_common import LATCHED
from atm_common.scenario import load_scenario
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    RunwaySchedule,
    WindField,
)

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "runway_switch_scenario.yaml"
SEED = 4
REAL_TIME_FACTOR = 60.0
PUBLISH_RATE = 1.0  # aircraft states per sim second
INITIAL = ["27L", "27R"]
NEXT = ["36L", "36R"]
LANDING_TOLERANCE = 30.0  # [s] flown vs scheduled landing time
# Thesis Table 5.1 [min], leading category in rows, trailing in columns: HEAVY, B757, LARGE, SMALL.
TABLE_5_1 = [
    [1.60, 2.31, 2.31, 4.00],
    [1.60, 1.85, 1.85, 3.33],
    [1.00, 1.15, 1.15, 2.67],
    [1.00, 1.15, 1.15, 1.67],
]
HISTORY = QoSProfile(
    depth=200, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
STREAM = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


def required_separation(leader: int, trailer: int) -> float:
    """Table 5.1 in seconds."""
    return 60.0 * TABLE_5_1[leader][trailer]


def landings(states: list[AircraftStateArray]) -> dict[str, tuple[float, str, int]]:
    """callsign -> (stamp of the first LANDED state, runway, wake category)."""
    landed = {}
    for message in states:
        for aircraft in message.aircraft:
            if aircraft.flight_mode == AircraftState.LANDED and aircraft.callsign not in landed:
                landed[aircraft.callsign] = (
                    seconds(message.header.stamp),
                    aircraft.runway,
                    aircraft.wake_category,
                )
    return landed


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """Start the runway manager, then the simulator; inject a NaN wind; record until every arrival
    landed."""
    flight_plans = load_scenario(SCENARIO, seed=SEED).arrivals.aircraft
    logs = tmp_path_factory.mktemp("runway")
    listener = Listener("runway_test_listener")
    for message_type, topic, qos in [
        (RunwaySchedule, "/runway/schedule", HISTORY),
        (AircraftStateArray, "/aircraft_states", STREAM),
        (WindField, "/wind", HISTORY),
        (DiagnosticArray, "/diagnostics", STREAM),
        (MarkerArray, "/runway/markers", HISTORY),
        (AircraftCommand, "/aircraft_commands", STREAM),
    ]:
        listener.subscribe(message_type, topic, qos)
    bad_wind = listener.node.create_publisher(WindField, "/wind", LATCHED)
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
            "switch_window_half_width": 300.0,
        },
        logs / "runway_manager.log",
    )
    simulator = None
    record = {"flight_plans": flight_plans}
    try:
        schedules = lambda: listener.received("/runway/schedule")  # noqa: E731
        listener.wait_for(
            lambda: len(schedules()) > 0, 60, "the runway manager's first (waiting) schedule"
        )
        simulator = NodeProcess(
            "atm_sim",
            "simulator",
            {
                "scenario": str(SCENARIO),
                "seed": SEED,
                "physics_step": 1.0,
                "publish_rate": PUBLISH_RATE,
                "real_time_factor": REAL_TIME_FACTOR,
                "stop_at_end": False,
                "progress_period": 600.0,
            },
            logs / "simulator.log",
        )
        listener.wait_for(
            lambda: any(s.status == RunwaySchedule.OK and not s.stale for s in schedules()),
            60,
            "a feasible schedule",
        )
        listener.wait_for(lambda: listener.received("/wind"), 10, "the simulator's wind")
        # the injected wind must reach runway_manager: its subscription (beside the listener's)
        listener.wait_for(
            lambda: bad_wind.get_subscription_count() >= 2, 30, "runway_manager on /wind"
        )
        corrupted = listener.received("/wind")[-1]
        corrupted.forecast_std = math.nan
        injected_after = len(schedules())
        record["feasible_before_injection"] = max(
            s.schedule_id for s in schedules() if not s.stale
        )
        bad_wind.publish(corrupted)
        listener.wait_for(
            lambda: any(
                s.stale and s.status == RunwaySchedule.INVALID_INPUT
                for s in schedules()[injected_after:]
            ),
            20,
            "a stale schedule after the bad wind",
        )
        record["injected_after"] = injected_after
        callsigns = {a.callsign for a in flight_plans}
        listener.wait_for(
            lambda: callsigns <= set(landings(listener.received("/aircraft_states"))),
            150,
            "every arrival to land",
        )
        assert manager.running(), f"runway_manager died:\n{manager.output()[-3000:]}"
    finally:
        record["simulator_exit"] = simulator.stop() if simulator is not None else None
        record["manager_exit"] = manager.stop()
        for topic in (
            "/runway/schedule",
            "/aircraft_states",
            "/diagnostics",
            "/runway/markers",
            "/aircraft_commands",
        ):
            record[topic] = listener.received(topic)
        record["manager_log"] = manager.log_path.read_text()
        record["simulator_log"] = simulator.log_path.read_text() if simulator is not None else ""
        listener.close()
    return record


def feasible(record) -> list[RunwaySchedule]:
    return [s for s in record["/runway/schedule"] if s.status == RunwaySchedule.OK and not s.stale]


def switch_schedule(record) -> RunwaySchedule:
    """The last feasible schedule that names the switch."""
    named = [s for s in feasible(record) if list(s.next_configuration)]
    assert named, "no schedule planned a configuration switch"
    return named[-1]


def test_schedule_names_a_switch_inside_its_window(run):
    """The wind shift makes Stage 1 plan 27L/R -> 36L/R, and every planned switch lies in its
    window."""
    named = [s for s in feasible(run) if list(s.next_configuration)]
    assert named, "no schedule planned a configuration switch"
    for schedule in named:
        assert (
            list(schedule.current_configuration) == INITIAL
            and list(schedule.next_configuration) == NEXT
        )
        start, end = seconds(schedule.switch_window_start), seconds(schedule.switch_window_end)
        switch = seconds(schedule.switch_time)
        assert start <= switch <= end, (
            f"schedule {schedule.schedule_id}: switch {switch} outside [{start}, {end}]"
        )
        assert end - start <= 600.0 + 1e-6 and switch % 60.0 == pytest.approx(0.0, abs=1e-6)
        # The schedule carries what it weighed: its switch is the cheapest candidate, none in its
        # past.
        candidates = np.array([seconds(t) for t in schedule.candidate_switch_times])
        costs = np.array(schedule.candidate_costs)
        assert candidates.size == costs.size >= 1 and np.isfinite(costs).any()
        assert candidates[np.argmin(costs)] == switch
        assert (
            candidates.min() >= seconds(schedule.header.stamp) - 1e-6
            and candidates.max() <= end + 1e-6
        )
        assert schedule.cost_bound == schedule.cost and schedule.optimality_gap == 0.0
    assert any(len(s.candidate_switch_times) > 1 for s in named), (
        "no re-solve weighed more than one switch time"
    )
    later = [
        s
        for s in feasible(run)
        if seconds(s.header.stamp) > seconds(switch_schedule(run).switch_time)
    ]
    assert later and all(list(s.current_configuration) == NEXT for s in later), (
        "after the switch time the configuration in use must be the new one"
    )


def test_published_schedules_respect_runway_separation(run):
    """Consecutive landings on one runway of every published schedule are Table 5.1 apart."""
    checked = 0
    for schedule in feasible(run):
        by_runway: dict[str, list] = {}
        for arrival in schedule.arrivals:
            by_runway.setdefault(arrival.runway, []).append(arrival)
        for runway, arrivals in by_runway.items():
            arrivals.sort(key=lambda a: seconds(a.landing_time))
            for leader, trailer in zip(arrivals, arrivals[1:]):
                gap = seconds(trailer.landing_time) - seconds(leader.landing_time)
                needed = required_separation(leader.wake_category, trailer.wake_category)
                assert gap >= needed - 1e-3, (
                    f"schedule {schedule.schedule_id}, {runway}: {trailer.callsign} "
                    f"{gap:.2f} s behind {leader.callsign}, needs {needed:.1f} s"
                )
                checked += 1
    assert checked > 100


def test_arrivals_after_the_switch_use_the_new_configuration(run):
    """Arrivals entering before the switch land on 27L/R, after it on 36L/R: in the schedule and as
    flown."""
    schedule = switch_schedule(run)
    switch = seconds(schedule.switch_time)
    entry = {a.callsign: a.entry_time for a in run["flight_plans"]}
    planned = {a.callsign: a.runway for a in schedule.arrivals}
    assert len(planned) >= 10
    for callsign, runway in planned.items():
        expected = NEXT if entry[callsign] >= switch else INITIAL
        assert runway in expected, (
            f"{callsign} (entry {entry[callsign]:.0f} s, switch {switch:.0f} s) on {runway}"
        )
    flown = landings(run["/aircraft_states"])
    after = [c for c in flown if entry[c] >= switch]
    assert after and all(flown[c][1] in NEXT for c in after)
    assert all(flown[c][1] in INITIAL for c in flown if entry[c] < switch)
    assert any(flown[c][0] > switch for c in flown if flown[c][1] in INITIAL), (
        "aircraft that entered before the switch still land on the old runways after it (section "
        "5.3)"
    )


def test_aircraft_land_as_scheduled(run):
    """Every arrival lands on its scheduled runway, in the scheduled order, near its scheduled
    time, separated."""
    flown = landings(run["/aircraft_states"])
    assert set(flown) == {a.callsign for a in run["flight_plans"]}
    scheduled = {}
    for schedule in feasible(run):
        for arrival in schedule.arrivals:
            if seconds(schedule.header.stamp) < flown[arrival.callsign][0]:
                scheduled[arrival.callsign] = (seconds(arrival.landing_time), arrival.runway)
    for callsign, (landing, runway, _) in flown.items():
        planned_time, planned_runway = scheduled[callsign]
        assert runway == planned_runway, (
            f"{callsign} landed on {runway}, scheduled {planned_runway}"
        )
        assert abs(landing - planned_time) <= LANDING_TOLERANCE, (
            f"{callsign} landed {landing - planned_time:+.1f} s off its schedule"
        )
    resolution = 1.0 / PUBLISH_RATE
    for runway in {r for _, r, _ in flown.values()}:
        order = sorted((c for c in flown if flown[c][1] == runway), key=lambda c: flown[c][0])
        assert order == sorted(order, key=lambda c: scheduled[c][0]), (
            f"{runway}: flown order differs from schedule"
        )
        for leader, trailer in zip(order, order[1:]):
            gap = flown[trailer][0] - flown[leader][0]
            needed = required_separation(flown[leader][2], flown[trailer][2])
            assert gap >= needed - resolution - 1e-6, (
                f"{runway}: {trailer} landed {gap:.1f} s behind {leader}"
            )
    holds = [h for s in feasible(run) for a in s.arrivals for h in a.holds]
    assert any(holds), "the traffic needs holding somewhere; no schedule had any"
    assert "command rejected" not in run["simulator_log"], run["simulator_log"][-3000:]
    kinds = {c.command_type for c in run["/aircraft_commands"]}
    assert {AircraftCommand.SPEED, AircraftCommand.RUNWAY, AircraftCommand.HOLD} <= kinds


def test_bad_wind_gives_a_stale_schedule_and_the_node_keeps_publishing(run):
    """A WindField with a NaN republishes the last feasible schedule, stale, with a reason;
    planning resumes."""
    after = run["/runway/schedule"][run["injected_after"] :]
    stale = [s for s in after if s.stale and s.status == RunwaySchedule.INVALID_INPUT]
    assert stale and "wind" in stale[0].status_message
    assert stale[0].schedule_id >= run["feasible_before_injection"] and stale[0].arrivals, (
        "the last feasible schedule must stay published"
    )
    position = after.index(stale[0])
    assert any(
        s.status == RunwaySchedule.OK and not s.stale and s.schedule_id > stale[0].schedule_id
        for s in after[position:]
    ), "no feasible schedule after the wind became valid again"
    assert "INVALID_INPUT" in run["manager_log"]


def test_diagnostics_and_markers(run):
    """/diagnostics carries solve times and arrival counts; /runway/markers shows both runway
    nodes."""
    statuses = [
        s
        for array in run["/diagnostics"]
        for s in array.status
        if s.name == "atm_runway: runway_manager"
    ]
    assert statuses
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert float(values["solve_time_max"]) > 0 and int(values["solves"]) > 10
    assert int(values["arrivals_landed"]) == len(run["flight_plans"])
    assert int(values["commands_sent"]) >= len(run["/aircraft_commands"]) > 0
    markers = run["/runway/markers"][-1].markers
    assert {m.ns for m in markers} >= {"runway_configuration", "landing_sequence"}


def test_nodes_exit_cleanly_on_sigint(run):
    assert run["manager_exit"] == 0, run["manager_log"][-3000:]
    assert run["simulator_exit"] == 0, run["simulator_log"][-3000:]
