"""reach_avoid across a clock that jumps back (a restarted simulator): the old run's vectors are
dropped.

The test plays /clock and the states itself. Two aircraft head on at 30 km get vectors
(auto_resolve); then the clock jumps back 1000 s and the same callsigns reappear far
apart on their routes, as a restarted simulator would show them. The node must count the
reset, hold no vector from the old run (which it would otherwise keep, and resume later
with a command the new run never asked for), and advise on the new clock.
"""

from __future__ import annotations

import math
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from kinematics import SPEED
from ros_helpers import Listener, NodeProcess, latest_status
from rosgraph_msgs.msg import Clock

from atm_common.conversions import from_time as seconds
from atm_common.conversions import header
from atm_common.ros_common import COMMANDS, LATCHED
from atm_msgs.msg import AircraftCommand, AircraftState, AircraftStateArray, ConflictAdvisoryArray

pytestmark = pytest.mark.node

REACH_STATUS = "atm_reach: reach_avoid"

START = 1000.0  # sim time of the first run [s]
JUMP = 1000.0  # how far the clock jumps back [s]


def aircraft(callsign: str, east: float, north: float, heading: float) -> AircraftState:
    return AircraftState(
        callsign=callsign,
        position=Point(x=east, y=north, z=10_000.0),
        heading=heading,
        true_airspeed=SPEED,
        flight_mode=AircraftState.LATERAL_NAVIGATION,
    )


class Feed:
    """/clock every 50 ms of wall time (1 sim s each) and the states of ``picture`` stamped on
    it."""

    def __init__(self, listener: Listener) -> None:
        self.clock_pub = listener.node.create_publisher(Clock, "/clock", 10)
        self.states_pub = listener.node.create_publisher(
            AircraftStateArray, "/aircraft_states", 10
        )
        self.sim_time = START
        self.picture = [
            aircraft("AAA1", 0.0, 0.0, 0.0),
            aircraft("BBB2", 30_000.0, 500.0, math.pi),
        ]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sim_time += 1.0
            self.clock_pub.publish(Clock(clock=header(self.sim_time, "").stamp))
            self.states_pub.publish(
                AircraftStateArray(header=header(self.sim_time, "map"), aircraft=self.picture)
            )
            time.sleep(0.05)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


@pytest.fixture(scope="module")
def reset_run(small_probe_table, tmp_path_factory):
    listener = Listener("reach_reset_listener")
    listener.subscribe(ConflictAdvisoryArray, "/conflict_advisories", LATCHED)
    listener.subscribe(AircraftCommand, "/aircraft_commands", COMMANDS)
    listener.subscribe(DiagnosticArray, "/diagnostics", 10)
    process = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {
            "use_sim_time": True,
            "conflict_table": str(small_probe_table),
            "tick_period": 1.0,
            "weather_rebuild": False,
            "weather_advice": False,
            "auto_resolve": True,
        },
        tmp_path_factory.mktemp("reach_reset") / "reach_avoid.log",
    )
    feed = Feed(listener)
    record = {}
    try:
        listener.wait_for(
            lambda: (
                {
                    c.callsign
                    for c in listener.received("/aircraft_commands")
                    if c.command_type == AircraftCommand.HEADING
                }
                == {"AAA1", "BBB2"}
            ),
            90,
            "vectors for both aircraft of the head-on pair",
        )
        listener.wait_for(
            lambda: latest_status(listener, REACH_STATUS).get("vectors") == "2",
            30,
            "two vectors on /diagnostics",
        )
        record["jumped_from"] = feed.sim_time
        commands_before = len(listener.received("/aircraft_commands"))
        feed.picture = [aircraft("AAA1", 0.0, 0.0, 0.0), aircraft("BBB2", 0.0, 500_000.0, 0.0)]
        feed.sim_time -= JUMP
        process.wait_for_output("clock jumped back", 30.0)

        def new_advisories():
            return [
                m
                for m in listener.received("/conflict_advisories")
                if seconds(m.header.stamp) < record["jumped_from"] - JUMP / 2
                and m.advisories == []
            ]

        # A tick of the new run: stamped on the new clock, the pair now out of range.
        listener.wait_for(lambda: new_advisories(), 60, "advisories of the new run")
        listener.wait_for(
            lambda: latest_status(listener, REACH_STATUS).get("clock_resets") == "1",
            30,
            "the reset on /diagnostics",
        )
        feed_after = feed.sim_time
        listener.wait_for(lambda: feed.sim_time > feed_after + 30.0, 60, "30 more sim seconds")
        record["diagnostics"] = latest_status(listener, REACH_STATUS)
        record["commands_after"] = listener.received("/aircraft_commands")[commands_before:]
        record["running"] = process.running()
    finally:
        feed.stop()
        record["exit"] = process.stop()
        record["log"] = process.output()
        listener.close()
    return record


def test_vectors_of_the_old_run_are_dropped(reset_run):
    values = reset_run["diagnostics"]
    assert values["clock_resets"] == "1" and values["vectors"] == "0", values
    assert reset_run["commands_after"] == [], [
        (c.callsign, c.command_type) for c in reset_run["commands_after"]
    ]
    assert reset_run["running"] and reset_run["exit"] == 0, reset_run["log"][-3000:]
