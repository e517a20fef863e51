"""Restarting nodes mid-run: simulator, reach_avoid and runway_manager as real processes.

``data/e2e_restart.yaml`` flies three en-route conflicts, a storm cell and eight
arrivals in a quarter of an hour. While arrivals are in the air the runway manager is
stopped with SIGINT and started again; while reach_avoid has aircraft on vectors, it
is killed with SIGKILL and started again. The runway manager restarts with the simulator
at 1x, so that the next /wind (every 60 sim s) is far off and the restarted node can
only have it from the latch. reach_avoid is killed before the pairs meet, while it has
aircraft on vectors, and restarts with the simulator at 10x, as in any faster-than-real-
time run: its few wall seconds of start-up are half a minute of sim time; the
simulator drops to 1x once the node answers again, until its weather table is built,
so that the forecast (every 5 sim min) can only come from the latch.

What the test holds the graph to:

* the restarted reach_avoid serves the same conflict-probe table (its content id) and a
  weather table built from the latest forecast, taken from the latch;
* the restarted runway_manager plans from the latched wind and its schedule is latched
  again (a subscriber joining afterwards gets it at once);
* no aircraft is left without a valid instruction:
  - an arrival's instruction is valid at a state message when the latest feasible
    schedule published before it (and not older than the node's outage) lists the
    arrival on the runway the aircraft is flying to, with a landing time not already
    past; a new schedule has GRACE sim seconds to reach the aircraft. Every arrival lands
    on its last scheduled runway, near its scheduled time, with Table 5.1 separation;
  - an en-route aircraft's instruction is valid when it flies its route
    (LATERAL_NAVIGATION), or a vector (HEADING) that reach_avoid gave it and has not
    ended: off its route, the last command it got must be a HEADING, or a RESUME_NAV
    at most GRACE sim seconds old. The restarted reach_avoid takes over the vectors it
    finds and resumes every one of them (RESUME_NAV after it is back); at the end every
    en-route aircraft flies its route again.
"""

from __future__ import annotations

import math
import os
import signal
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess, call_service

from atm_common.conversions import from_time as seconds
from atm_common.ros_common import LATCHED
from atm_common.scenario import load_scenario
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    ConflictAdvisoryArray,
    RunwaySchedule,
    WeatherForecast,
    WindField,
)
from atm_msgs.srv import QueryPolicy
from atm_reach.models.probe import KNOT, ProbeParameters
from atm_reach.problems import build_table
from atm_reach.tables import save_table
from atm_runway.separation import RUNWAY_SEPARATION

pytestmark = pytest.mark.e2e

SCENARIO = Path(__file__).parent / "data" / "e2e_restart.yaml"
SEED = 2
START = 20 * 3600.0
# vectored from the start, the pairs pass each other about 20:04
REACH_KILL_AFTER = START + 150.0
REACH_OUTAGE_PACE = 10.0  # while reach_avoid restarts: its start-up is some 30 sim s
GRACE = 15.0  # [sim s] for a new instruction to reach an aircraft
LANDING_TOLERANCE = 30.0  # [s] flown vs last scheduled landing time
EN_ROUTE_MODES = {
    AircraftState.CONTROL_SPEED,
    AircraftState.CONTROL_HEADING,
    AircraftState.CONTROL_ALTITUDE,
    AircraftState.LATERAL_NAVIGATION,
}
#: En route and off the route: on a vector (turning onto its heading, then holding it).
VECTORED = {AircraftState.CONTROL_HEADING, AircraftState.CONTROL_SPEED}
#: The conflict probe at the thesis's radius for the scenario's 162 kt en-route aircraft.
PROBE = replace(ProbeParameters.thesis_radius(), speed_range=(100.0 * KNOT, 200.0 * KNOT))
AIRBORNE_ARRIVAL = {AircraftState.APPROACH, AircraftState.HOLDING}
HISTORY = QoSProfile(
    depth=500, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
RECORD = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
WEATHER_PROBE = dict(
    table="weather", relative_x=-560_000.0, relative_y=-200_000.0, relative_heading=0.0
)
CONFLICT_PROBE = dict(relative_x=8000.0, relative_y=0.0, relative_heading=math.pi)


def reach_parameters(table: Path) -> dict:
    """reach_avoid as the graph runs it (atm_params.yaml), with a test table and a coarse weather
    grid."""
    path = Path(get_package_share_directory("atm_bringup")) / "config" / "atm_params.yaml"
    section = yaml.safe_load(path.read_text())["reach_avoid"]["ros__parameters"]
    shipped = {
        key: section[key]
        for key in (
            "tick_period",
            "pair_range",
            "vertical_separation",
            "alert_threshold",
            "resume_threshold",
            "resolution_target",
            "traffic_threshold",
            "min_hold",
            "report_threshold",
        )
    }
    return {
        **shipped,
        "use_sim_time": True,
        "conflict_table": str(table),
        "auto_resolve": True,
        "weather_rebuild": True,
        "weather_shape": "[41, 21, 16]",
    }


class Graph:
    """The three nodes, a recording listener and the simulator's pace."""

    def __init__(self, logs: Path, table: Path) -> None:
        self.logs = logs
        self.table = table
        self.listener = Listener("e2e_restart_listener")
        for message_type, topic, qos in [
            (AircraftStateArray, "/aircraft_states", RECORD),
            (ConflictAdvisoryArray, "/conflict_advisories", RECORD),
            (AircraftCommand, "/aircraft_commands", RECORD),
            (RunwaySchedule, "/runway/schedule", HISTORY),
            (WindField, "/wind", HISTORY),
            (WeatherForecast, "/weather/forecast", HISTORY),
        ]:
            self.listener.subscribe(message_type, topic, qos)
        self.query = self.listener.node.create_client(QueryPolicy, "/reach/query_policy")
        self.parameters = self.listener.node.create_client(
            SetParameters, "/simulator/set_parameters"
        )
        self.processes: list[NodeProcess] = []
        self.stopped: set[int] = set()
        self.exits: dict[str, int] = {}

    def start(self, name: str) -> NodeProcess:
        if name == "reach_avoid":
            process = NodeProcess(
                "atm_reach",
                "reach_avoid",
                reach_parameters(self.table),
                self.logs / f"reach_avoid_{len(self.processes)}.log",
            )
        elif name == "runway_manager":
            process = NodeProcess(
                "atm_runway",
                "runway_manager",
                {
                    "use_sim_time": True,
                    "terminal_area": str(SCENARIO),
                    "auto_command": True,
                    "replan_period": 60.0,
                    "freeze_horizon": 120.0,
                    "planning_horizon": 3600.0,
                },
                self.logs / f"runway_manager_{len(self.processes)}.log",
            )
        else:
            process = NodeProcess(
                "atm_sim",
                "simulator",
                {
                    "scenario": str(SCENARIO),
                    "seed": SEED,
                    "physics_step": 1.0,
                    "publish_rate": 1.0,
                    "real_time_factor": 1.0,
                    "stop_at_end": False,
                    "progress_period": 300.0,
                },
                self.logs / "simulator.log",
            )
        process.name = name
        self.processes.append(process)
        return process

    def pace(self, real_time_factor: float) -> None:
        assert self.parameters.wait_for_service(timeout_sec=15.0)
        parameter = Parameter(
            name="real_time_factor",
            value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=real_time_factor
            ),
        )
        assert (
            call_service(self.parameters, SetParameters.Request(parameters=[parameter]))
            .results[0]
            .successful
        )

    def now(self) -> float:
        states = self.listener.received("/aircraft_states")
        return seconds(states[-1].header.stamp) if states else 0.0

    def served(self, **request) -> QueryPolicy.Response | None:
        """The query's answer if the service answers OK within 2 s, else None.

        A killed node's service lingers in the graph until its lease ends, so being
        "ready" proves nothing: only an answer does.
        """
        try:
            answer = call_service(self.query, QueryPolicy.Request(**request), timeout=2.0)
        except AssertionError:
            return None
        return answer if answer.status == QueryPolicy.Response.OK else None

    def schedules_after(self, stamp: float) -> list[RunwaySchedule]:
        return [
            s
            for s in self.listener.received("/runway/schedule")
            if s.status == RunwaySchedule.OK and not s.stale and seconds(s.header.stamp) >= stamp
        ]

    def stop(self, process: NodeProcess) -> int:
        """Stop one node (SIGINT, or whatever already ended it) and return its exit code."""
        self.stopped.add(id(process))
        return process.stop()

    def stop_all(self) -> None:
        """SIGINT every node not stopped on purpose, simulator last; exit codes by node and start
        order."""
        for index, process in reversed(list(enumerate(self.processes))):
            if id(process) not in self.stopped:
                self.exits[f"{process.name}_{index}"] = self.stop(process)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    logs = tmp_path_factory.mktemp("e2e_restart")
    table = logs / "probe-thesis.atmr"
    save_table(build_table("probe-thesis", PROBE.to_dict()), table)
    graph = Graph(logs, table)
    listener = graph.listener
    record: dict = {"flight_plans": load_scenario(SCENARIO, seed=SEED).arrivals.aircraft}
    try:
        graph.start("reach_avoid")
        first_manager = graph.start("runway_manager")
        listener.wait_for(
            lambda: graph.served(**CONFLICT_PROBE) is not None, 60, "the conflict table"
        )
        # The scenario's encounters are inside the look-ahead from the first state on: both command
        # publishers
        # must know the recorder before the simulator starts.
        listener.wait_for(
            lambda: listener.node.count_publishers("/aircraft_commands") >= 2,
            30,
            "the decision nodes' command publishers to be discovered",
        )
        graph.start("simulator")
        record["table_id"] = graph.served(**CONFLICT_PROBE).table_id
        listener.wait_for(
            lambda: listener.received("/conflict_advisories"), 30, "reach_avoid ticking"
        )
        listener.wait_for(lambda: graph.schedules_after(0.0), 60, "a feasible schedule")
        graph.pace(20.0)

        # runway_manager: SIGINT right after a /wind message, restart at 1x.
        listener.wait_for(lambda: graph.now() >= START + 75.0, 30, "20:01:15")
        graph.pace(1.0)
        listener.wait_for(
            lambda: seconds(listener.received("/wind")[-1].header.stamp) >= START + 60.0,
            10,
            "the 20:01 wind",
        )
        record["runway_killed"] = graph.now()
        record["runway_sigint_exit"] = graph.stop(first_manager)
        graph.start("runway_manager")
        listener.wait_for(
            lambda: graph.schedules_after(record["runway_killed"]),
            60,
            "the restarted runway manager's schedule",
        )
        record["runway_first"] = graph.schedules_after(record["runway_killed"])[0]
        record["wind_stamps"] = [seconds(w.header.stamp) for w in listener.received("/wind")]
        late = Listener("e2e_restart_late_joiner")
        try:
            late.subscribe(RunwaySchedule, "/runway/schedule", LATCHED)
            late.wait_for(lambda: late.received("/runway/schedule"), 10, "the latched schedule")
            record["late_schedule"] = late.received("/runway/schedule")[0]
            record["latest_schedule_id"] = listener.received("/runway/schedule")[-1].schedule_id
        finally:
            late.close()
        graph.pace(20.0)

        # reach_avoid: SIGKILL while it has aircraft on vectors, restart at 10x.
        def vectored() -> bool:
            states = listener.received("/aircraft_states")
            return (
                bool(states)
                and seconds(states[-1].header.stamp) >= REACH_KILL_AFTER
                and any(a.flight_mode in VECTORED for a in states[-1].aircraft)
            )

        listener.wait_for(
            vectored, 60, "an aircraft on a vector of reach_avoid before the pairs meet"
        )
        graph.pace(REACH_OUTAGE_PACE)
        record["reach_killed"] = graph.now()
        first_reach = graph.processes[0]
        os.killpg(first_reach.process.pid, signal.SIGKILL)
        record["reach_sigkill_exit"] = graph.stop(first_reach)
        record["forecast_ids"] = [f.forecast_id for f in listener.received("/weather/forecast")]
        graph.start("reach_avoid")
        listener.wait_for(
            lambda: graph.served(**CONFLICT_PROBE) is not None, 30, "the restarted node's table"
        )
        graph.pace(1.0)
        record["restarted_table_id"] = graph.served(**CONFLICT_PROBE).table_id
        listener.wait_for(
            lambda: graph.served(**WEATHER_PROBE) is not None,
            60,
            "the restarted node's weather table",
        )
        record["restarted_weather_id"] = graph.served(**WEATHER_PROBE).table_id
        record["forecast_ids_after"] = [
            f.forecast_id for f in listener.received("/weather/forecast")
        ]
        listener.wait_for(
            lambda: any(
                seconds(m.header.stamp) > record["reach_killed"]
                for m in listener.received("/conflict_advisories")
            ),
            30,
            "the restarted node ticking",
        )
        record["reach_back"] = min(
            seconds(m.header.stamp)
            for m in listener.received("/conflict_advisories")
            if seconds(m.header.stamp) > record["reach_killed"]
        )
        back = latest_before(listener.received("/aircraft_states"), record["reach_back"])
        record["vectored_at_restart"] = {
            a.callsign: a.flight_mode for a in back.aircraft if a.flight_mode in VECTORED
        }
        graph.pace(30.0)

        callsigns = {a.callsign for a in record["flight_plans"]}

        def done() -> bool:
            landed = {
                a.callsign
                for m in listener.received("/aircraft_states")
                for a in m.aircraft
                if a.flight_mode == AircraftState.LANDED
            }
            return callsigns <= landed and graph.now() >= START + 12 * 60.0

        listener.wait_for(done, 90, "every arrival landed and the encounters over")
    finally:
        graph.stop_all()
        for topic in (
            "/aircraft_states",
            "/conflict_advisories",
            "/aircraft_commands",
            "/runway/schedule",
            "/wind",
            "/weather/forecast",
        ):
            record[topic] = listener.received(topic)
        record["exits"] = dict(graph.exits)
        record["logs"] = {p.log_path.name: p.log_path.read_text() for p in graph.processes}
        listener.close()
    return record


def test_restarted_reach_avoid_reloads_its_table_and_the_latched_forecast(run):
    """Same conflict table content; weather table of the latest forecast, issued before the
    kill."""
    assert run["reach_sigkill_exit"] == -signal.SIGKILL
    assert run["restarted_table_id"] == run["table_id"] != ""
    latest = max(run["forecast_ids"])
    assert run["forecast_ids_after"] == run["forecast_ids"], (
        "a new forecast came meanwhile: nothing was latched"
    )
    assert run["restarted_weather_id"].startswith(f"forecast-{latest}:"), run[
        "restarted_weather_id"
    ]


def test_restarted_runway_manager_plans_from_the_latched_wind_and_relatches(run):
    """Its first schedule comes before any new /wind; a late subscriber gets the newest schedule at
    once."""
    assert run["runway_sigint_exit"] == 0
    first = run["runway_first"]
    planned = seconds(first.header.stamp)
    assert not [w for w in run["wind_stamps"] if run["runway_killed"] < w <= planned], (
        "a new /wind was published before the restarted node planned: the latched one was not "
        "needed"
    )
    assert first.arrivals, "the restarted node planned no arrival"
    assert (
        run["late_schedule"].schedule_id == run["latest_schedule_id"]
        and not run["late_schedule"].stale
    )


def latest_before(items: list, stamp: float):
    """The last of ``items`` (in arrival order, stamped by header) whose stamp is at most
    ``stamp``."""
    chosen = None
    for item in items:
        if seconds(item.header.stamp) <= stamp:
            chosen = item
    return chosen


def test_every_arrival_keeps_a_valid_instruction(run):
    """Outside the runway manager's outage every airborne arrival is scheduled on the runway it
    flies to."""
    schedules = [
        s for s in run["/runway/schedule"] if s.status == RunwaySchedule.OK and not s.stale
    ]
    outage = (run["runway_killed"], seconds(run["runway_first"].header.stamp) + GRACE)
    first = seconds(schedules[0].header.stamp) + GRACE
    checked = 0
    for message in run["/aircraft_states"]:
        now = seconds(message.header.stamp)
        if now < first or outage[0] <= now <= outage[1]:
            continue
        current = latest_before(schedules, now)
        settled = latest_before(schedules, now - GRACE)
        for aircraft in message.aircraft:
            if aircraft.flight_mode not in AIRBORNE_ARRIVAL:
                continue
            plans = [
                {a.callsign: a for a in s.arrivals}.get(aircraft.callsign)
                for s in (current, settled)
                if s
            ]
            assert any(
                p is not None
                and p.runway == aircraft.runway
                and seconds(p.landing_time) >= now - GRACE
                for p in plans
            ), (
                f"{now - START:.0f} s: {aircraft.callsign} flies to {aircraft.runway} "
                f"without a valid scheduled landing"
            )
            checked += 1
    assert checked > 100
    landed = {}
    for message in run["/aircraft_states"]:
        for aircraft in message.aircraft:
            if aircraft.flight_mode == AircraftState.LANDED and aircraft.callsign not in landed:
                landed[aircraft.callsign] = (
                    seconds(message.header.stamp),
                    aircraft.runway,
                    aircraft.wake_category,
                )
    assert set(landed) == {a.callsign for a in run["flight_plans"]}
    for callsign, (when, runway, _) in landed.items():
        plan = {a.callsign: a for a in latest_before(schedules, when).arrivals}.get(callsign)
        assert plan is not None and plan.runway == runway, (
            f"{callsign} landed on {runway} unscheduled"
        )
        assert abs(when - seconds(plan.landing_time)) <= LANDING_TOLERANCE, (
            f"{callsign} landed {when - seconds(plan.landing_time):+.0f} s off its last schedule"
        )
    for runway in {r for _, r, _ in landed.values()}:
        order = sorted((c for c in landed if landed[c][1] == runway), key=lambda c: landed[c][0])
        for leader, trailer in zip(order, order[1:]):
            gap = landed[trailer][0] - landed[leader][0]
            assert gap >= RUNWAY_SEPARATION[landed[leader][2], landed[trailer][2]] - 1.0 - 1e-6, (
                f"{runway}: {trailer} {gap:.0f} s behind {leader}"
            )


def test_no_en_route_aircraft_keeps_a_vector_without_advice(run):
    """Off its route an aircraft flies a vector reach_avoid gave and has not ended; the
    restarted node takes over the vectors it finds and resumes them; every en-route aircraft
    ends on its route."""
    en_route = {
        a.callsign
        for m in run["/aircraft_states"]
        for a in m.aircraft
        if a.flight_mode in EN_ROUTE_MODES
    }
    # not the runway manager's
    commands = [c for c in run["/aircraft_commands"] if c.callsign in en_route]
    kinds = {c.command_type for c in commands}
    assert AircraftCommand.HEADING in kinds and kinds <= {
        AircraftCommand.HEADING,
        AircraftCommand.RESUME_NAV,
    }, kinds
    outage = (run["reach_killed"], run["reach_back"] + GRACE)
    unbacked: dict[str, str] = {}
    for message in run["/aircraft_states"]:
        now = seconds(message.header.stamp)
        if outage[0] <= now <= outage[1]:
            continue
        for aircraft in message.aircraft:
            if aircraft.flight_mode not in VECTORED:
                continue
            given = [
                c
                for c in commands
                if c.callsign == aircraft.callsign and seconds(c.header.stamp) <= now
            ]
            last = given[-1] if given else None
            if last is None or (
                last.command_type == AircraftCommand.RESUME_NAV
                and now - seconds(last.header.stamp) > GRACE
            ):
                unbacked.setdefault(aircraft.callsign, f"{now - START:.0f} s")
    assert not unbacked, f"off their route without a vector of reach_avoid (first at): {unbacked}"
    taken_over = run["vectored_at_restart"]
    assert taken_over, (
        "no aircraft was on a vector when the restarted node came back: the restart tests nothing"
    )
    resumed = {
        c.callsign
        for c in commands
        if c.command_type == AircraftCommand.RESUME_NAV
        and seconds(c.header.stamp) >= run["reach_back"]
    }
    assert set(taken_over) <= resumed, (
        f"vectors the restarted node found {taken_over} (flight modes), resumed by it: "
        f"{sorted(resumed)}"
    )
    last = run["/aircraft_states"][-1]
    off_route = {a.callsign: a.flight_mode for a in last.aircraft if a.flight_mode in VECTORED}
    assert not off_route, (
        f"still on a vector at {seconds(last.header.stamp) - START:.0f} s: {off_route}"
    )


def test_nodes_exit_cleanly(run):
    """Every node still running at the end exits 0 on SIGINT."""
    assert run["exits"] and all(code == 0 for code in run["exits"].values()), (
        run["exits"],
        {name: log[-1500:] for name, log in run["logs"].items()},
    )
