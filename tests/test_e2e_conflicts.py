"""Closed loop of the simulator and reach_avoid: do the vectors keep the pairs separated?

``data/e2e_conflicts.yaml`` flies the thesis's three conflict geometries at its 162 kt
(right-angle crossing, near head-on, 90-degree convergence), each pair 4 minutes from
meeting, in three independent copies: nine encounters per seeded run. The aircraft fly
their flight plans (one exit waypoint straight ahead) with the simulator's lateral
navigation. Both nodes run as real processes on the simulator's clock, reach_avoid with
the thresholds of atm_bringup's ``atm_params.yaml`` and a conflict-probe table at the
thesis's 5 km radius for 100-200 kt (problem ``probe-thesis``, built once for the
module in a few seconds); the test records ``/aircraft_states`` and computes every
same-level pair's horizontal distance itself, against the table's protected radius Rc.

* With ``auto_resolve`` no pair comes closer than Rc in any of the seeded runs; every
  encounter had one of its aircraft vectored; the commands are HEADING and RESUME_NAV
  only, at most two per aircraft (its one encounter: a vector and the resume), and at
  the end every aircraft is back on its route (LATERAL_NAVIGATION, route not empty).
* With it off, in the same seeds, pairs do lose Rc (the encounters are real conflicts),
  no command is sent, and the node had given the pair a RESOLUTION_ADVISORY before the
  first moment it was closer than Rc.

Two seeds, eighteen encounters per mode: a seeded run costs about 25 s here (start-up,
discovery, 9 sim minutes at up to 30x real time). The loop is closed at the pace of the
encounters however busy the machine: the test moves the simulator's ``hold_at`` to LEAD
sim seconds past reach_avoid's latest evaluation, so the simulation waits for a node that
falls behind (the test checks that every few sim seconds were evaluated).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import Listener, NodeProcess, call_service

from atm_common.conversions import from_time as seconds
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    ConflictAdvisory,
    ConflictAdvisoryArray,
)
from atm_msgs.srv import QueryPolicy
from atm_reach.models.probe import KNOT, ProbeParameters
from atm_reach.problems import build_table
from atm_reach.tables import save_table

pytestmark = pytest.mark.e2e

SCENARIO = Path(__file__).parent / "data" / "e2e_conflicts.yaml"
SEEDS = (1, 2)
#: The probe at the thesis's radius (5 km), for the scenario's 162 kt: 100-200 kt keeps the build
#: short.
PROBE = replace(ProbeParameters.thesis_radius(), speed_range=(100.0 * KNOT, 200.0 * KNOT))
PROTECTED_RADIUS = PROBE.protected_radius  # [m] Rc
SAME_LEVEL = 300.0  # [m] pairs closer than this vertically share a flight level
# reach_avoid keeps its 1 s tick at this pace on two shared cores
REAL_TIME_FACTOR = 30.0
START = 20 * 3600.0  # 20:00, the scenario's start [s]
END = START + 9 * 60.0  # the scenario's end
RECORD = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
#: The designed pairs (callsigns sorted); every other same-level pair is checked too.
ENCOUNTERS = [
    pair
    for copy in "ABC"
    for pair in (
        (f"AAL1{copy}", f"UAL2{copy}"),
        (f"DAL3{copy}", f"JBU4{copy}"),
        (f"AAL6{copy}", f"SWA5{copy}"),
    )
]
#: A 162 kt pair closes at up to 167 m/s: 500 m in 3 s, a tenth of Rc.
LONGEST_TICK_GAP = 3.0
#: The simulator may run this far [s of sim time] past reach_avoid's latest evaluation.
LEAD = 2.0
#: Wall seconds without sim-time progress that count as a stalled run.
STALL = 60.0


@dataclass
class PairRecord:
    """One same-level pair: closest approach [m] and when [s], and the first time it was closer
    than Rc."""

    closest: float = math.inf
    closest_time: float = math.nan
    lost_at: float | None = None


@dataclass
class Run:
    """What one seeded closed-loop run left: the pairs, advisories, commands, the last states."""

    seed: int
    auto_resolve: bool
    pairs: dict[tuple[str, str], PairRecord] = field(default_factory=dict)
    advisories: list[ConflictAdvisoryArray] = field(default_factory=list)
    commands: list[AircraftCommand] = field(default_factory=list)
    last_states: AircraftStateArray | None = None
    simulator_exit: int | None = None
    reach_exit: int | None = None
    simulator_log: str = ""
    reach_log: str = ""

    def describe(self) -> str:
        return ", ".join(
            f"{a}-{b} {self.pairs[(a, b)].closest / 1000:.2f} km" for a, b in ENCOUNTERS
        )


def same_level_pairs(states: list[AircraftStateArray]) -> dict[tuple[str, str], PairRecord]:
    """Every pair that ever shared a flight level: closest horizontal distance, and when it first
    lost Rc."""
    pairs: dict[tuple[str, str], PairRecord] = {}
    for message in states:
        now = seconds(message.header.stamp)
        aircraft = sorted(message.aircraft, key=lambda a: a.callsign)
        positions = np.array(
            [[a.position.x, a.position.y, a.position.z] for a in aircraft]
        ).reshape(-1, 3)
        for i, j in itertools.combinations(range(len(aircraft)), 2):
            if abs(positions[i, 2] - positions[j, 2]) >= SAME_LEVEL:
                continue
            distance = float(np.hypot(*(positions[i, :2] - positions[j, :2])))
            record = pairs.setdefault((aircraft[i].callsign, aircraft[j].callsign), PairRecord())
            if distance < record.closest:
                record.closest, record.closest_time = distance, now
            if distance < PROTECTED_RADIUS and record.lost_at is None:
                record.lost_at = now
    return pairs


def shipped_parameters() -> dict:
    """reach_avoid's thresholds and ranges from atm_bringup's parameters file (what the graph runs
    with)."""
    path = Path(get_package_share_directory("atm_bringup")) / "config" / "atm_params.yaml"
    section = yaml.safe_load(path.read_text())["reach_avoid"]["ros__parameters"]
    return {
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


PARAMETERS = shipped_parameters()


@pytest.fixture(scope="module")
def probe_table(tmp_path_factory) -> Path:
    """The conflict probe for the scenario's speeds and the thesis's radius, built once for the
    module."""
    path = tmp_path_factory.mktemp("e2e_tables") / "probe-thesis.atmr"
    save_table(build_table("probe-thesis", PROBE.to_dict()), path)
    return path


class SimulatorParameters:
    """Set the simulator's double parameters (real_time_factor, hold_at) from the listener."""

    def __init__(self, listener: Listener) -> None:
        self.client = listener.node.create_client(SetParameters, "/simulator/set_parameters")
        assert self.client.wait_for_service(timeout_sec=15.0), (
            "the simulator's parameter service did not appear"
        )

    @staticmethod
    def _request(name: str, value: float) -> SetParameters.Request:
        parameter = Parameter(
            name=name,
            value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value),
        )
        return SetParameters.Request(parameters=[parameter])

    def set(self, name: str, value: float) -> None:
        result = call_service(self.client, self._request(name, value), timeout=STALL)
        assert result.results[0].successful, result.results[0].reason

    def send(self, name: str, value: float):
        """Set without waiting for the reply (the simulator may end meanwhile); the future of the
        reply."""
        return self.client.call_async(self._request(name, value))


def fly(seed: int, auto_resolve: bool, table: Path, logs: Path) -> Run:
    """One seeded run: both nodes, the simulator at 1x until they are connected, then at
    REAL_TIME_FACTOR to the end."""
    run = Run(seed, auto_resolve)
    mode = "on" if auto_resolve else "off"
    listener = Listener(f"e2e_conflicts_{mode}_{seed}")
    for message_type, topic in [
        (AircraftStateArray, "/aircraft_states"),
        (ConflictAdvisoryArray, "/conflict_advisories"),
        (AircraftCommand, "/aircraft_commands"),
    ]:
        listener.subscribe(message_type, topic, RECORD)
    query = listener.node.create_client(QueryPolicy, "/reach/query_policy")
    reach = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {
            **PARAMETERS,
            "use_sim_time": True,
            "conflict_table": str(table),
            "auto_resolve": auto_resolve,
            "weather_rebuild": False,
        },
        logs / f"reach_avoid_{mode}_{seed}.log",
    )
    simulator = None
    try:
        assert query.wait_for_service(timeout_sec=30.0), (
            "reach_avoid's query service did not appear"
        )
        listener.wait_for(
            lambda: (
                call_service(
                    query,
                    QueryPolicy.Request(
                        relative_x=8000.0, relative_y=0.0, relative_heading=math.pi
                    ),
                ).status
                == QueryPolicy.Response.OK
            ),
            30,
            "the conflict table to be served",
        )
        # The encounters are inside the look-ahead from the first state on: reach_avoid vectors at
        # its first
        # tick, so its command publisher must know the recorder before the simulator starts.
        listener.wait_for(
            lambda: listener.node.count_publishers("/aircraft_commands") >= 1,
            30,
            "reach_avoid's command publisher to be discovered",
        )
        # Real time while the simulator starts and is discovered.
        simulator = NodeProcess(
            "atm_sim",
            "simulator",
            {
                "scenario": str(SCENARIO),
                "seed": seed,
                "physics_step": 1.0,
                "publish_rate": 1.0,
                "real_time_factor": 1.0,
                "stop_at_end": True,
                "progress_period": 60.0,
            },
            logs / f"simulator_{mode}_{seed}.log",
        )
        # reach_avoid ticks on the simulator's clock with its states: both directions are
        # connected.
        listener.wait_for(
            lambda: (
                listener.received("/conflict_advisories") and listener.received("/aircraft_states")
            ),
            30,
            "reach_avoid ticking on the simulator's states",
        )

        def evaluated() -> float:
            return seconds(listener.received("/conflict_advisories")[-1].header.stamp)

        started = evaluated()
        listener.wait_for(lambda: evaluated() > started, 10, "a second tick")
        # From here the simulator never runs more than LEAD past reach_avoid's latest evaluation.
        simulator_parameters = SimulatorParameters(listener)
        hold_at = evaluated() + LEAD
        simulator_parameters.set("hold_at", hold_at)
        simulator_parameters.set("real_time_factor", REAL_TIME_FACTOR)
        progress = (
            seconds(listener.received("/aircraft_states")[-1].header.stamp),
            time.monotonic(),
        )
        reply = None
        while simulator.running():
            if reply is not None and reply.done():
                assert reply.result().results[0].successful, reply.result().results[0].reason
                reply = None
            if reply is None and evaluated() + LEAD > hold_at + 0.5:
                hold_at = evaluated() + LEAD
                reply = simulator_parameters.send("hold_at", hold_at)
            now = seconds(listener.received("/aircraft_states")[-1].header.stamp)
            if now > progress[0]:
                progress = (now, time.monotonic())
            assert time.monotonic() - progress[1] < STALL, (
                f"sim time stood still at {now - START:.0f} s (evaluated "
                f"{evaluated() - START:.0f} s, hold_at {hold_at - START:.0f} s)"
            )
            time.sleep(0.01)
        # The last evaluations of the run's last states.
        listener.wait_for(
            lambda: (
                evaluated()
                >= seconds(listener.received("/aircraft_states")[-1].header.stamp) - 1.0
            ),
            STALL,
            "reach_avoid's evaluation of the last states",
        )
    finally:
        run.simulator_exit = simulator.stop() if simulator is not None else -1
        run.reach_exit = reach.stop()
        run.simulator_log = simulator.log_path.read_text() if simulator is not None else ""
        run.reach_log = reach.log_path.read_text()
        states = listener.received("/aircraft_states")
        run.advisories = listener.received("/conflict_advisories")
        run.commands = listener.received("/aircraft_commands")
        listener.close()
    stamps = [seconds(m.header.stamp) for m in states]
    assert stamps and all(b - a <= 1.0 + 1e-6 for a, b in zip(stamps, stamps[1:])), (
        "aircraft states were lost"
    )
    assert stamps[0] < START + 60.0 and stamps[-1] > END - 30.0, "the run was not recorded whole"
    ticks = sorted(
        {
            seconds(m.header.stamp)
            for m in run.advisories
            if seconds(m.header.stamp) >= stamps[0] + 5.0
        }
    )
    gaps = np.diff(ticks)
    assert (
        ticks
        and len(ticks) >= (stamps[-1] - ticks[0]) / LONGEST_TICK_GAP
        and gaps.max() <= 2 * LONGEST_TICK_GAP
    ), (
        f"reach_avoid evaluated the pairs at only {len(ticks)} of {stamps[-1] - stamps[0]:.0f} "
        "sim seconds "
        f"(largest gap {gaps.max():.0f} s): the loop was not closed at the pace of the encounters"
    )
    run.pairs = same_level_pairs(states)
    run.last_states = states[-1]
    assert set(ENCOUNTERS) <= set(run.pairs), "an encounter's aircraft were not on the same level"
    return run


def test_auto_resolve_keeps_every_pair_separated(probe_table, tmp_path):
    """With auto_resolve every encounter of every seed stays at least Rc apart, by one vector
    and one resume per aircraft at most, and every aircraft ends on its route."""
    for seed in SEEDS:
        run = fly(seed, True, probe_table, tmp_path)
        assert run.simulator_exit == 0 and run.reach_exit == 0, (
            run.reach_log[-2000:] + run.simulator_log[-2000:]
        )
        lost = {pair: r.closest for pair, r in run.pairs.items() if r.closest < PROTECTED_RADIUS}
        assert not lost, f"seed {seed}: separation lost with auto_resolve ({run.describe()})"
        kinds = {c.command_type for c in run.commands}
        assert kinds <= {AircraftCommand.HEADING, AircraftCommand.RESUME_NAV}, (
            f"seed {seed}: command types {kinds}"
        )
        by_aircraft: dict[str, list[int]] = {}
        for command in run.commands:
            by_aircraft.setdefault(command.callsign, []).append(command.command_type)
        assert all(len(c) <= 2 for c in by_aircraft.values()), (
            f"seed {seed}: chatter {by_aircraft}"
        )
        # Back on the route: each vector ended by a resume, and LNAV flown at the end.
        assert all(
            c == [AircraftCommand.HEADING, AircraftCommand.RESUME_NAV]
            for c in by_aircraft.values()
        ), f"seed {seed}: {by_aircraft}"
        unvectored = [pair for pair in ENCOUNTERS if not set(pair) & set(by_aircraft)]
        assert not unvectored, f"seed {seed}: no aircraft of {unvectored} was vectored"
        off_route = {
            a.callsign: a.flight_mode
            for a in run.last_states.aircraft
            if a.flight_mode != AircraftState.LATERAL_NAVIGATION or not a.route
        }
        assert not off_route, f"seed {seed}: not on their route at the end: {off_route}"
        assert "command rejected" not in run.simulator_log, run.simulator_log[-2000:]


def test_without_resolution_pairs_lose_separation(probe_table, tmp_path):
    """With auto_resolve off, the same seeds have pairs closer than Rc; the node gave them a
    resolution advisory before they were."""
    lost = []
    for seed in SEEDS:
        run = fly(seed, False, probe_table, tmp_path)
        assert run.simulator_exit == 0 and run.reach_exit == 0, (
            run.reach_log[-2000:] + run.simulator_log[-2000:]
        )
        assert not run.commands, "reach_avoid commanded with auto_resolve off"
        for (a, b), record in run.pairs.items():
            if record.lost_at is None:
                continue
            lost.append((seed, a, b, record.closest))
            advised = [
                seconds(m.header.stamp)
                for m in run.advisories
                for x in m.advisories
                if {x.ownship, x.intruder} == {a, b}
                and x.alert_level == ConflictAdvisory.RESOLUTION_ADVISORY
            ]
            assert advised and min(advised) < record.lost_at, (
                f"seed {seed}: {a}-{b} lost separation at {record.lost_at - START:.0f} s without "
                "a resolution advisory"
            )
    assert lost, "no pair lost separation without resolution: the scenario tests nothing"
