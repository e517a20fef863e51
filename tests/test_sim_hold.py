"""The simulator's ``hold``: a held run stands still (its states republished) until released."""

from __future__ import annotations

from pathlib import Path

import pytest
from ros_helpers import Listener, NodeProcess, set_parameters
from rosgraph_msgs.msg import Clock

from atm_msgs.msg import AircraftStateArray

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "small_scenario.yaml"
START = 10 * 3600.0  # 10:00 in the scenario


def stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def test_a_held_simulation_stands_still_until_released(tmp_path):
    """hold: the states and /clock are republished at the start time, and time runs once
    released."""
    listener = Listener("sim_hold_listener")
    listener.subscribe(Clock, "/clock", 10)
    listener.subscribe(AircraftStateArray, "/aircraft_states", 50)
    process = NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(SCENARIO),
            "seed": 3,
            "real_time_factor": 40.0,
            "stop_at_end": False,
            "hold": True,
        },
        tmp_path / "simulator.log",
    )
    try:
        listener.wait_for(
            lambda: len(listener.received("/aircraft_states")) >= 3,
            60,
            "three held state messages",
        )
        held = [stamp(m) for m in listener.received("/aircraft_states")]
        assert set(held) == {START}, held
        assert all(c.clock.sec == int(START) for c in listener.received("/clock"))
        set_parameters(listener, "simulator", hold=False)
        listener.wait_for(
            lambda: stamp(listener.received("/aircraft_states")[-1]) >= START + 20.0,
            60,
            "20 s of sim time after the release",
        )
        assert "running" in process.output()
    finally:
        code = process.stop()
        listener.close()
    assert code == 0, process.output()[-3000:]


def test_hold_at_keeps_the_run_from_passing_a_sim_time(tmp_path):
    """hold_at T: sim time runs to T and stands there (states republished at T) until hold_at is
    moved on."""
    listener = Listener("sim_hold_at_listener")
    listener.subscribe(AircraftStateArray, "/aircraft_states", 200)
    first_stop = START + 30.0
    process = NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(SCENARIO),
            "seed": 3,
            "real_time_factor": 40.0,
            "stop_at_end": False,
            "hold_at": first_stop,
        },
        tmp_path / "simulator.log",
    )
    try:
        # Standing still: the same stamp republished (once per wall second) after the run reached
        # T.
        listener.wait_for(
            lambda: (
                sum(stamp(m) == first_stop for m in listener.received("/aircraft_states")) >= 3
            ),
            60,
            "the states at hold_at republished",
        )
        assert max(stamp(m) for m in listener.received("/aircraft_states")) == first_stop
        set_parameters(listener, "simulator", hold_at=first_stop + 20.0)
        listener.wait_for(
            lambda: (
                sum(stamp(m) == first_stop + 20.0 for m in listener.received("/aircraft_states"))
                >= 2
            ),
            60,
            "the run to stand at the new hold_at",
        )
        assert max(stamp(m) for m in listener.received("/aircraft_states")) == first_stop + 20.0
        set_parameters(listener, "simulator", hold_at=0.0)
        listener.wait_for(
            lambda: stamp(listener.received("/aircraft_states")[-1]) >= first_stop + 40.0,
            60,
            "the run to go on without hold_at",
        )
    finally:
        code = process.stop()
        listener.close()
    assert code == 0, process.output()[-3000:]
