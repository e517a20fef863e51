"""Closed loop of the simulator and reach_avoid: do the advisories keep the pairs separated?

``data/e2e_conflicts.yaml`` flies the default scenario's three conflict geometries
(right-angle crossing, near head-on, 90-degree convergence), each pair 4 minutes from
meeting, in three independent copies: nine encounters per seeded run. Both nodes run as
real processes on the simulator's clock, reach_avoid with the thresholds of
atm_bringup's ``atm_params.yaml``; the test records ``/aircraft_states`` and computes
every same-level pair's horizontal distance itself, against the conflict table's
protected radius Rc = 5 km.

* With ``auto_resolve`` no pair comes closer than Rc in any of the seeded runs.
* With it off, in the same seeds, at least one pair does (the encounters are real
  conflicts), and the node had advised that pair above ``alert_threshold`` before.

Two seeds, eighteen encounters per mode: a seeded run costs about 25 s here (start-up,
discovery, 8 sim minutes at 30x real time), so each mode stays under a minute. The
simulator runs at 30x, not 60x, so that reach_avoid's 1 s evaluations keep pace on two
shared cores (the test checks they did); at 60x they fell behind by up to half a minute
of sim time under load.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from atm_msgs.msg import AircraftCommand, AircraftStateArray, ConflictAdvisoryArray
from atm_msgs.srv import QueryPolicy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy

from atm_reach.problems import PROBLEMS
from atm_reach.tables import save_table
from ros_helpers import Listener, NodeProcess, call_service

SCENARIO = Path(__file__).parent / "data" / "e2e_conflicts.yaml"
SEEDS = (1, 2)
PROTECTED_RADIUS = 5000.0          # [m] Rc of the conflict table (thesis section 3.4)
SAME_LEVEL = 300.0                 # [m] pairs closer than this vertically share a flight level
REAL_TIME_FACTOR = 30.0            # reach_avoid keeps its 1 s tick at this pace on two shared cores
START = 20 * 3600.0                # 20:00, the scenario's start [s]
RECORD = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
#: The designed pairs (callsigns sorted); every other same-level pair is checked too.
ENCOUNTERS = [pair for copy in "ABC" for pair in
              ((f"AAL1{copy}", f"UAL2{copy}"), (f"DAL3{copy}", f"JBU4{copy}"), (f"AAL6{copy}", f"SWA5{copy}"))]


@dataclass
class Run:
    """What one seeded closed-loop run left: closest approach per pair, advisories, commands."""

    seed: int
    auto_resolve: bool
    closest: dict[tuple[str, str], tuple[float, float]] = field(default_factory=dict)   # pair -> (m, stamp)
    advisories: list[ConflictAdvisoryArray] = field(default_factory=list)
    commands: list[AircraftCommand] = field(default_factory=list)
    simulator_exit: int | None = None
    reach_exit: int | None = None
    simulator_log: str = ""
    reach_log: str = ""


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def closest_approaches(states: list[AircraftStateArray]) -> dict[tuple[str, str], tuple[float, float]]:
    """Smallest horizontal distance [m] and when [s] of every pair that ever shared a flight level."""
    closest: dict[tuple[str, str], tuple[float, float]] = {}
    for message in states:
        aircraft = sorted(message.aircraft, key=lambda a: a.callsign)
        positions = np.array([[a.position.x, a.position.y, a.position.z] for a in aircraft]).reshape(-1, 3)
        for i, j in itertools.combinations(range(len(aircraft)), 2):
            if abs(positions[i, 2] - positions[j, 2]) >= SAME_LEVEL:
                continue
            distance = float(np.hypot(*(positions[i, :2] - positions[j, :2])))
            key = (aircraft[i].callsign, aircraft[j].callsign)
            if distance < closest.get(key, (math.inf, 0.0))[0]:
                closest[key] = (distance, seconds(message.header.stamp))
    return closest


def shipped_parameters() -> dict:
    """reach_avoid's thresholds and ranges from atm_bringup's parameters file (what the graph runs with)."""
    path = Path(get_package_share_directory("atm_bringup")) / "config" / "atm_params.yaml"
    section = yaml.safe_load(path.read_text())["reach_avoid"]["ros__parameters"]
    return {key: section[key] for key in ("tick_period", "pair_range", "vertical_separation", "alert_threshold",
                                          "report_threshold")}


PARAMETERS = shipped_parameters()
ALERT_THRESHOLD = float(PARAMETERS["alert_threshold"])


@pytest.fixture(scope="module")
def conflict_table(tmp_path_factory) -> Path:
    """The node's default table (thesis Model 1, 90 x 67 x 65, 2.5 min), built once for the module."""
    problem = PROBLEMS["conflict"]
    path = tmp_path_factory.mktemp("e2e_tables") / "conflict.atmr"
    save_table(problem.build(problem.defaults, None), path)
    return path


def set_real_time_factor(listener: Listener, value: float) -> None:
    client = listener.node.create_client(SetParameters, "/simulator/set_parameters")
    assert client.wait_for_service(timeout_sec=15.0), "the simulator's parameter service did not appear"
    parameter = Parameter(name="real_time_factor",
                          value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    result = call_service(client, SetParameters.Request(parameters=[parameter]))
    assert result.results[0].successful, result.results[0].reason


def fly(seed: int, auto_resolve: bool, table: Path, logs: Path) -> Run:
    """One seeded run: both nodes, the simulator at 1x until they are connected, then at REAL_TIME_FACTOR to the end."""
    run = Run(seed, auto_resolve)
    mode = "on" if auto_resolve else "off"
    listener = Listener(f"e2e_conflicts_{mode}_{seed}")
    for message_type, topic in [(AircraftStateArray, "/aircraft_states"), (ConflictAdvisoryArray, "/conflict_advisories"),
                                (AircraftCommand, "/aircraft_commands")]:
        listener.subscribe(message_type, topic, RECORD)
    query = listener.node.create_client(QueryPolicy, "/reach/query_policy")
    reach = NodeProcess("atm_reach", "reach_avoid", {
        **PARAMETERS, "use_sim_time": True, "conflict_table": str(table), "auto_resolve": auto_resolve,
        "weather_rebuild": False,
    }, logs / f"reach_avoid_{mode}_{seed}.log")
    # Real time while the processes start and discover each other: the encounters are 4 sim minutes away.
    simulator = NodeProcess("atm_sim", "simulator", {
        "scenario": str(SCENARIO), "seed": seed, "physics_step": 1.0, "publish_rate": 1.0,
        "real_time_factor": 1.0, "stop_at_end": True, "progress_period": 60.0,
    }, logs / f"simulator_{mode}_{seed}.log")
    try:
        assert query.wait_for_service(timeout_sec=30.0), "reach_avoid's query service did not appear"
        listener.wait_for(lambda: call_service(query, QueryPolicy.Request(
            relative_x=8000.0, relative_y=0.0, relative_heading=math.pi)).status == QueryPolicy.Response.OK,
            30, "the conflict table to be served")
        # reach_avoid ticks on the simulator's clock with its states: both directions are connected.
        listener.wait_for(lambda: listener.received("/conflict_advisories")
                          and listener.received("/aircraft_states"), 30, "reach_avoid ticking on the simulator's states")
        started = seconds(listener.received("/conflict_advisories")[-1].header.stamp)
        listener.wait_for(lambda: seconds(listener.received("/conflict_advisories")[-1].header.stamp) > started, 10,
                          "a second tick")
        set_real_time_factor(listener, REAL_TIME_FACTOR)
        deadline = time.monotonic() + 60.0
        while simulator.running() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not simulator.running(), "the simulator did not reach the scenario's end in time"
        time.sleep(0.5)
    finally:
        run.simulator_exit = simulator.stop()
        run.reach_exit = reach.stop()
        run.simulator_log = simulator.log_path.read_text()
        run.reach_log = reach.log_path.read_text()
        states = listener.received("/aircraft_states")
        run.advisories = listener.received("/conflict_advisories")
        run.commands = listener.received("/aircraft_commands")
        listener.close()
    stamps = [seconds(m.header.stamp) for m in states]
    assert stamps and all(b - a <= 1.0 + 1e-6 for a, b in zip(stamps, stamps[1:])), "aircraft states were lost"
    assert stamps[0] < START + 60.0 and stamps[-1] > START + 7.5 * 60.0, "the run was not recorded whole"
    ticks = {seconds(m.header.stamp) for m in run.advisories}
    assert len(ticks) >= (stamps[-1] - stamps[0]) / 3.0, (
        f"reach_avoid evaluated the pairs at only {len(ticks)} of {stamps[-1] - stamps[0]:.0f} sim seconds: "
        "slower than one evaluation per half table step (3 s), the loop was not closed at the table's pace")
    run.closest = closest_approaches(states)
    assert set(ENCOUNTERS) <= set(run.closest), "an encounter's aircraft were not on the same level"
    return run


def describe(run: Run) -> str:
    return ", ".join(f"{a}-{b} {run.closest[(a, b)][0] / 1000:.2f} km" for a, b in ENCOUNTERS)


def test_auto_resolve_keeps_every_pair_separated(conflict_table, tmp_path):
    """With auto_resolve every encounter of every seed stays at least Rc apart, and the turns were obeyed."""
    for seed in SEEDS:
        run = fly(seed, True, conflict_table, tmp_path)
        assert run.simulator_exit == 0 and run.reach_exit == 0, run.reach_log[-2000:] + run.simulator_log[-2000:]
        lost = {pair: d for pair, (d, _) in run.closest.items() if d < PROTECTED_RADIUS}
        assert not lost, f"seed {seed}: separation lost with auto_resolve ({describe(run)})"
        turned = {c.callsign for c in run.commands
                  if c.command_type == AircraftCommand.TURN_RATE and c.turn_rate != 0.0}
        assert len(turned) >= 9, f"seed {seed}: only {sorted(turned)} were told to turn"
        assert "command rejected" not in run.simulator_log, run.simulator_log[-2000:]


def test_without_resolution_pairs_lose_separation(conflict_table, tmp_path):
    """With auto_resolve off, the same seeds have pairs closer than Rc; the node advised them beforehand."""
    lost = []
    for seed in SEEDS:
        run = fly(seed, False, conflict_table, tmp_path)
        assert run.simulator_exit == 0 and run.reach_exit == 0, run.reach_log[-2000:] + run.simulator_log[-2000:]
        assert not run.commands, "reach_avoid commanded with auto_resolve off"
        for (a, b), (distance, when) in run.closest.items():
            if distance >= PROTECTED_RADIUS:
                continue
            lost.append((seed, a, b, distance))
            warned = [seconds(m.header.stamp) for m in run.advisories for x in m.advisories
                      if {x.ownship, x.intruder} == {a, b} and x.collision_probability > ALERT_THRESHOLD]
            assert warned and min(warned) < when, f"seed {seed}: {a}-{b} lost separation without an alert"
    assert lost, "no pair lost separation without resolution: the scenario tests nothing"
