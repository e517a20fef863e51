"""Two reach_avoid instances split 5,000 aircraft between an east and a west region.

Each instance runs in its own namespace (``/east``, ``/west``) and reads the one global
``/aircraft_states``; ``region`` gives the east one east >= 0 and the west one east < 0.
The rule: an ordered pair (own ship, intruder) is evaluated by the instance that owns the
own ship, against intruders anywhere within ``pair_range``. So a pair that straddles the
boundary gives each instance one order, and every ordered pair in range is advised once.
The test publishes one synthetic snapshot of 5,000 aircraft (a few of them exactly on the
boundary, which the half-open region gives to the east), collects both instances'
advisories of it (``report_threshold`` 0: every evaluated pair is advised) and compares
them with the ordered pairs in range computed here by brute force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from ros_helpers import Listener, NodeProcess, latest_status

from atm_common.ros_common import LATCHED
from atm_msgs.msg import AircraftState, AircraftStateArray, ConflictAdvisory, ConflictAdvisoryArray
from atm_reach.models.probe import ProbeParameters

pytestmark = pytest.mark.node

AIRCRAFT = 5000
SIDE = 1_500_000.0  # [m] square the aircraft are spread over, centred on the boundary
LEVELS = 11  # FL290-FL390
PAIR_RANGE = 60_000.0  # [m]
VERTICAL = 300.0  # [m]
STAMP = 43_200
REGIONS = {
    "east": [0.0, math.inf, -math.inf, math.inf],
    "west": [-math.inf, 0.0, -math.inf, math.inf],
}


def yaml_number(value: float) -> str:
    """A double as a ROS parameter on the command line (YAML: .inf for infinity)."""
    return (".inf" if value > 0 else "-.inf") if math.isinf(value) else repr(value)


def traffic(seed: int = 14) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """(callsigns, positions (n, 3) [m], headings [rad], speeds [m/s]) of the snapshot."""
    rng = np.random.default_rng(seed)
    positions = np.column_stack(
        [
            rng.uniform(-SIDE / 2, SIDE / 2, AIRCRAFT),
            rng.uniform(-SIDE / 2, SIDE / 2, AIRCRAFT),
            (290 + 10 * rng.integers(0, LEVELS, AIRCRAFT)) * 100 * 0.3048,
        ]
    )
    positions[:12, 0] = 0.0  # on the boundary: owned by the east (east_min <= x)
    positions[12:24, 0] = -1e-6  # just west of it
    low, high = ProbeParameters().small().speed_range
    speeds = rng.uniform(low + 1.0, high - 1.0, AIRCRAFT)
    headings = rng.uniform(-math.pi, math.pi, AIRCRAFT)
    return [f"S{k:04d}" for k in range(AIRCRAFT)], positions, headings, speeds


def pairs_in_range(positions: np.ndarray) -> set[tuple[int, int]]:
    """Every ordered pair closer than PAIR_RANGE horizontally and VERTICAL vertically, by brute
    force over all n (n - 1) pairs."""
    found = set()
    for i in range(len(positions)):
        horizontal = np.hypot(positions[:, 0] - positions[i, 0], positions[:, 1] - positions[i, 1])
        vertical = np.abs(positions[:, 2] - positions[i, 2])
        close = np.flatnonzero((horizontal < PAIR_RANGE) & (vertical < VERTICAL))
        found.update((i, int(j)) for j in close if j != i)
    return found


@pytest.fixture(scope="module")
def split_graph(small_probe_table, tmp_path_factory):
    folder = tmp_path_factory.mktemp("region_split")
    listener = Listener("region_split_listener")
    for namespace in REGIONS:
        listener.subscribe(ConflictAdvisoryArray, f"/{namespace}/conflict_advisories", LATCHED)
    listener.subscribe(DiagnosticArray, "/diagnostics", 50)
    publisher = listener.node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    processes = []
    try:
        for namespace, region in REGIONS.items():
            processes.append(
                NodeProcess(
                    "atm_reach",
                    "reach_avoid",
                    {
                        "conflict_table": str(small_probe_table),
                        "weather_rebuild": False,
                        "weather_advice": False,
                        "tick_period": 0.5,
                        "pair_range": PAIR_RANGE,
                        "vertical_separation": VERTICAL,
                        "max_pairs": 1_000_000,
                        "report_threshold": 0.0,
                        "region": "[" + ", ".join(yaml_number(v) for v in region) + "]",
                    },
                    folder / f"reach_avoid_{namespace}.log",
                    (
                        "-r",
                        f"__ns:=/{namespace}",
                        "-r",
                        "aircraft_states:=/aircraft_states",
                    ),
                )
            )
        for process in processes:
            process.wait_for_output("conflict table", 60)
            process.wait_for_output("owning region", 10)
        listener.wait_for(
            lambda: publisher.get_subscription_count() >= 2, 30, "both instances' subscriptions"
        )
        yield listener, publisher, processes
    finally:
        codes = [process.stop() for process in processes]
        listener.close()
        for process, code in zip(processes, codes):
            assert code == 0, f"reach_avoid exited with {code}:\n{process.output()[-3000:]}"


def snapshot_message(callsigns, positions, headings, speeds) -> AircraftStateArray:
    message = AircraftStateArray()
    message.header.frame_id = "map"
    message.header.stamp.sec = STAMP
    message.aircraft = [
        AircraftState(
            callsign=callsign,
            position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            heading=float(heading),
            true_airspeed=float(speed),
            flight_mode=AircraftState.LATERAL_NAVIGATION,
        )
        for callsign, p, heading, speed in zip(callsigns, positions, headings, speeds)
    ]
    return message


def advised(listener: Listener, namespace: str) -> list[ConflictAdvisory] | None:
    for message in reversed(listener.received(f"/{namespace}/conflict_advisories")):
        if message.header.stamp.sec == STAMP:
            return message.advisories
    return None


def test_two_instances_advise_every_pair_in_range_exactly_once(split_graph):
    listener, publisher, processes = split_graph
    callsigns, positions, headings, speeds = traffic()
    publisher.publish(snapshot_message(callsigns, positions, headings, speeds))
    listener.wait_for(
        lambda: all(advised(listener, namespace) is not None for namespace in REGIONS),
        120,
        "both instances' advisories of the 5,000-aircraft snapshot",
    )
    index = {callsign: k for k, callsign in enumerate(callsigns)}
    truth = pairs_in_range(positions)
    assert len(truth) > 5000
    evaluations: list[tuple[int, int]] = []
    for namespace in REGIONS:
        advisories = advised(listener, namespace)
        assert advisories is not None
        owns = (positions[:, 0] >= 0.0) if namespace == "east" else (positions[:, 0] < 0.0)
        for advisory in advisories:
            own, intruder = index[advisory.ownship], index[advisory.intruder]
            assert owns[own], f"{namespace} advised {advisory.ownship}, not its own aircraft"
            assert advisory.status == ConflictAdvisory.OK, advisory.status_message
            assert math.isfinite(advisory.collision_probability)
            evaluations.append((own, intruder))
    assert len(evaluations) == len(set(evaluations)), "an ordered pair advised twice"
    assert set(evaluations) == truth, (
        f"{len(truth - set(evaluations))} pairs in range not advised, "
        f"{len(set(evaluations) - truth)} advised out of range"
    )
    straddling = {(i, j) for i, j in truth if (positions[i, 0] >= 0.0) != (positions[j, 0] >= 0.0)}
    boundary = {(i, j) for i, j in truth if positions[i, 0] == 0.0}
    assert straddling and boundary, "the snapshot should have pairs across and on the boundary"
    for process in processes:
        assert process.running()
    for namespace in REGIONS:
        owns = (positions[:, 0] >= 0.0) if namespace == "east" else (positions[:, 0] < 0.0)
        listener.wait_for(
            lambda namespace=namespace, owns=owns: (
                latest_status(listener, f"atm_reach: {namespace}/reach_avoid").get(
                    "owned_aircraft"
                )
                == str(int(np.count_nonzero(owns)))
            ),
            30,
            f"{namespace}'s diagnostics counting its own aircraft",
        )
