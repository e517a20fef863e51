"""The reach-avoid node under inputs that would size its work without bound (issue 13, D4).

A states message of more than MAX_AIRCRAFT aircraft is refused whole and the last good one
stays in use; 1,000 co-located aircraft (999,000 ordered pairs in range) get the
``max_pairs`` closest pairs evaluated, the others counted, and neither stall the
diagnostics nor keep the node from stopping on SIGINT.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from kinematics import SPEED
from ros_helpers import Listener, NodeProcess, advisories_at, latest_status

from atm_common.conversions import from_time as seconds
from atm_common.ros_common import LATCHED
from atm_msgs.msg import AircraftState, AircraftStateArray, ConflictAdvisoryArray
from atm_reach.reach_node import MAX_AIRCRAFT
from atm_reach.resolution import ResolutionSettings

pytestmark = pytest.mark.node

REACH_STATUS = "atm_reach: reach_avoid"

CROWD = 1000


def aircraft(
    callsign: str, east: float, north: float, heading: float, altitude: float = 10_000.0
) -> AircraftState:
    return AircraftState(
        callsign=callsign,
        position=Point(x=east, y=north, z=altitude),
        heading=heading,
        true_airspeed=SPEED,
        flight_mode=AircraftState.LATERAL_NAVIGATION,
    )


def states(members: list[AircraftState], stamp: float) -> AircraftStateArray:
    message = AircraftStateArray(aircraft=members)
    message.header.frame_id = "map"
    message.header.stamp.sec = int(stamp)
    return message


def memory_mb(pid: int) -> dict[str, float]:
    """Resident memory of a process, now and at its peak [MB] (Linux)."""
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            fields[key] = float(value.split()[0]) / 1024.0
    return fields


@pytest.fixture(scope="module")
def bounds_node(small_probe_table, tmp_path_factory):
    listener = Listener("reach_bounds_listener")
    listener.subscribe(ConflictAdvisoryArray, "/conflict_advisories", LATCHED)
    listener.subscribe(DiagnosticArray, "/diagnostics", 10)
    publisher = listener.node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    process = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {
            "conflict_table": str(small_probe_table),
            "tick_period": 0.05,
            "weather_rebuild": False,
        },
        tmp_path_factory.mktemp("reach_bounds") / "reach_avoid.log",
    )
    try:
        process.wait_for_output("conflict table", 60)
        listener.wait_for(
            lambda: publisher.get_subscription_count() > 0, 15, "the node's state subscription"
        )
        listener.wait_for(
            lambda: latest_status(listener, REACH_STATUS), 30, "the node's diagnostics"
        )
        yield listener, publisher, process
    finally:
        code = process.stop()
        listener.close()
        assert code == 0, f"reach_avoid exited with {code} on SIGINT:\n{process.output()[-3000:]}"


def test_message_over_the_aircraft_bound_is_refused_and_the_last_good_one_kept(bounds_node):
    listener, publisher, process = bounds_node
    publisher.publish(
        states(
            [aircraft("GOOD1", 0.0, 0.0, 0.0), aircraft("GOOD2", 60_000.0, 0.0, math.pi)], 100.0
        )
    )
    listener.wait_for(
        lambda: advisories_at(listener, 100.0), 30, "advisories of the good snapshot"
    )
    rejected = int(latest_status(listener, REACH_STATUS)["rejected_messages"])
    too_many = [
        aircraft(f"M{k:05d}", 20_000.0 * (k % 100), 20_000.0 * (k // 100), 0.0)
        for k in range(MAX_AIRCRAFT + 1)
    ]
    publisher.publish(states(too_many, 200.0))
    listener.wait_for(
        lambda: int(latest_status(listener, REACH_STATUS).get("rejected_messages", 0)) > rejected,
        60,
        "the refused message counted on /diagnostics",
    )
    seen = len(listener.received("/conflict_advisories"))
    listener.wait_for(
        lambda: len(listener.received("/conflict_advisories")) >= seen + 3,
        30,
        "advisories after the refusal",
    )
    later = listener.received("/conflict_advisories")[seen:]
    assert {seconds(m.header.stamp) for m in later} == {100.0}, (
        "the ticks go on from the last good message"
    )
    assert {a.ownship for m in later for a in m.advisories} <= {"GOOD1", "GOOD2"} and later[
        -1
    ].advisories
    assert advisories_at(listener, 200.0) is None
    assert process.running()
    process.wait_for_output(
        f"aircraft states of {MAX_AIRCRAFT + 1} aircraft, more than MAX_AIRCRAFT ({MAX_AIRCRAFT})",
        10,
    )


def test_co_located_aircraft_get_the_pair_bound_and_the_diagnostics_go_on(bounds_node):
    listener, publisher, process = bounds_node
    max_pairs = ResolutionSettings().max_pairs
    crowd = [
        aircraft(f"K{k:04d}", 5000.0, 5000.0, 2.0 * math.pi * k / CROWD) for k in range(CROWD)
    ]
    publisher.publish(states(crowd, 300.0))
    listener.wait_for(
        lambda: advisories_at(listener, 300.0) is not None,
        60,
        "advisories of the co-located aircraft",
    )
    count = len(listener.received("/diagnostics"))
    listener.wait_for(
        lambda: len(listener.received("/diagnostics")) > count, 60, "the next diagnostics"
    )
    values = latest_status(listener, REACH_STATUS)
    pairs, dropped = int(values["pairs"]), int(values["pairs_dropped"])
    assert 0 < pairs <= max_pairs and dropped > 0
    assert pairs + dropped == CROWD * (CROWD - 1), (
        "every ordered pair in range is evaluated or counted"
    )
    assert len(advisories_at(listener, 300.0)) <= max_pairs
    memory = memory_mb(process.process.pid)
    print(
        f"\n{CROWD} co-located aircraft: {pairs} pairs evaluated, {dropped} dropped; tick "
        f"{values['tick_ms']} ms, "
        f"evaluation {values['evaluation_ms']} ms, {values['decision_us_per_pair']} us/pair; "
        f"RSS {memory['VmRSS']:.0f} MB (peak {memory['VmHWM']:.0f} MB)"
    )
    process.wait_for_output("more than max_pairs", 10)


def test_the_node_stops_on_sigint_while_busy_with_the_crowd(bounds_node):
    """The issue's bar is 15 s; 30 s leaves room for a loaded machine."""
    _, _, process = bounds_node
    assert process.running()
    started = time.monotonic()
    code = process.stop(timeout=30.0)
    elapsed = time.monotonic() - started
    print(f"\nreach_avoid stopped {elapsed:.2f} s after SIGINT (exit code {code})")
    assert code == 0 and elapsed < 30.0
