"""The serialized AircraftStateArray without message objects (atm_common.state_codec) and the
simulator's state stream (atm_sim.state_stream), checked against rclpy's own serialization."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from atm_common.aircraft import AircraftSnapshot, Command, CommandType
from atm_common.conversions import StateArrayBuilder
from atm_common.scenario import default_scenario
from atm_common.state_codec import (
    CodecError,
    decode_states,
    encode_states,
    make_record,
    peek_count,
    rclpy_disagrees,
)
from atm_msgs.msg import AircraftStateArray
from atm_sim import Simulation
from atm_sim.state_stream import StateStream, snapshot_numbers, snapshot_record

pytestmark = pytest.mark.unit


def odd_snapshots() -> list[AircraftSnapshot]:
    """Snapshots with every kind of string: empty, non-ASCII, long routes, holds over 255."""
    return [
        AircraftSnapshot(
            "A", 0, "", (1.0, -2.0, 3.0), 200.0, (1.0, 2.0, 0.0), 0.5, 0.0, 0.0, 7e4, 7
        ),
        AircraftSnapshot(
            "ÉCLAIR1",
            3,
            "B77W",
            (-1e6, 2e6, 11000.0),
            250.5,
            (-3.0, 4.0, -1.5),
            -3.1,
            0.01,
            -0.05,
            2.5e5,
            5,
            edge_from="N1",
            edge_to="RW22L",
            edge_progress=1234.5,
            route=("RW22L",),
            holds_remaining=300,
            runway="22L",
            entry_time=36000.25,
        ),
        AircraftSnapshot(
            "LONGROUTE",
            2,
            "A320",
            (0.0, 0.0, 0.0),
            0.0,
            (0.0, 0.0, 0.0),
            math.pi,
            0.0,
            0.0,
            6e4,
            2,
            route=tuple(f"WP{i}" * (i % 4) for i in range(12)),
        ),
    ]


def expected(snapshots, seconds, frame):
    return StateArrayBuilder(frame).build(snapshots, seconds)


@pytest.mark.parametrize("frame", ["", "m", "map", "abcd", "abcde", "ENU frame é"])
def test_encoded_states_read_back_as_rclpy_builds_them(frame):
    """Every field of every aircraft, header and count as rclpy reads the message the builder
    makes, whatever the frame name's length does to the alignment."""
    snapshots = odd_snapshots()
    records = [snapshot_record(s) for s in snapshots]
    numbers = np.array([snapshot_numbers(s) for s in snapshots])
    modes = np.array([s.flight_mode for s in snapshots])
    raw = encode_states(72000.123456789, frame, records, numbers, modes)
    assert rclpy_disagrees(raw, expected(snapshots, 72000.123456789, frame)) is None
    assert peek_count(raw) == len(snapshots)
    empty = encode_states(5.0, frame, [], np.zeros((0, 11)), np.zeros(0))
    assert rclpy_disagrees(empty, expected([], 5.0, frame)) is None


def test_a_wrong_encoding_is_noticed():
    """The start-up check does see a difference (here: another heading written)."""
    snapshots = odd_snapshots()
    records = [snapshot_record(s) for s in snapshots]
    numbers = np.array([snapshot_numbers(s) for s in snapshots])
    numbers[1, 7] += 0.1
    raw = encode_states(1.0, "map", records, numbers, [s.flight_mode for s in snapshots])
    assert "aircraft 1" in rclpy_disagrees(raw, expected(snapshots, 1.0, "map"))


@pytest.mark.parametrize("frame", ["map", "abcd"])
def test_decoded_states_equal_rclpy_deserialization(frame):
    """decode_states of rclpy's serialization gives every field that deserialize_message gives."""
    snapshots = odd_snapshots()
    raw = serialize_message(expected(snapshots, 100.5, frame))
    message = deserialize_message(raw, AircraftStateArray)
    columns = decode_states(raw)
    assert columns.frame_id == frame
    assert (columns.stamp_sec, columns.stamp_nanosec) == (100, 500_000_000)
    assert columns.callsign == [a.callsign for a in message.aircraft]
    assert columns.icao_type == [a.icao_type for a in message.aircraft]
    assert columns.edge_from == [a.edge_from for a in message.aircraft]
    assert columns.edge_to == [a.edge_to for a in message.aircraft]
    assert columns.runway == [a.runway for a in message.aircraft]
    assert columns.route == [tuple(a.route) for a in message.aircraft]
    for name in ("wake_category", "flight_mode", "holds_remaining", "edge_progress", "entry_time"):
        assert getattr(columns, name).tolist() == [getattr(a, name) for a in message.aircraft]
    assert columns.position.tolist() == [
        [a.position.x, a.position.y, a.position.z] for a in message.aircraft
    ]
    assert columns.ground_velocity.tolist() == [
        [a.ground_velocity.x, a.ground_velocity.y, a.ground_velocity.z] for a in message.aircraft
    ]
    for name in ("true_airspeed", "heading", "turn_rate", "flight_path_angle", "mass"):
        assert getattr(columns, name).tolist() == [getattr(a, name) for a in message.aircraft]
    light = decode_states(raw, labels=False)
    assert light.callsign == columns.callsign and light.route == columns.route
    assert light.icao_type == [""] * len(snapshots)


def test_malformed_bytes_are_refused():
    raw = serialize_message(expected(odd_snapshots(), 1.0, "map"))
    for broken in (raw[:3], b"\x00\x07" + raw[2:], raw[:-9], raw[: len(raw) // 2]):
        with pytest.raises(CodecError):
            decode_states(broken)
    huge = bytearray(raw)
    huge[20:24] = (10**6).to_bytes(4, "little")  # an aircraft count far beyond the bytes
    assert peek_count(bytes(huge)) == 10**6
    with pytest.raises(CodecError):
        decode_states(bytes(huge))
    assert peek_count(b"\x00\x07" + raw[2:]) == -1


def test_records_at_the_other_phase():
    """A template laid out for an 8-aligned start is re-laid out when the header leaves the first
    record 4 bytes off (frame "map"), and vice versa (frame "abcd")."""
    snapshot = odd_snapshots()[1]
    for phase in (0, 4):
        record = snapshot_record(snapshot, phase)
        for frame in ("map", "abcd"):
            raw = encode_states(
                3.0, frame, [record], [snapshot_numbers(snapshot)], [snapshot.flight_mode]
            )
            assert rclpy_disagrees(raw, expected([snapshot], 3.0, frame)) is None
    with pytest.raises(ValueError):
        make_record("X", 0, "", np.zeros(10), 0)


def test_state_stream_follows_the_simulation():
    """Over a run with arrivals landing, en-route aircraft passing waypoints, appearing, leaving
    and rerouted, every message reads back as the message the builder makes from the snapshot."""
    sim = Simulation(default_scenario(seed=4), seed=4)
    stream = StateStream(sim, "map")
    checked = 0
    for step in range(2400):
        sim.step()
        if step == 300 and sim.callsigns:
            names = list(sim.scenario.waypoints)[:2]
            sim.apply_command(
                Command(sim.callsigns[0], int(CommandType.ROUTE), route=tuple(names))
            )
        if step % 23 == 0:
            raw = stream.serialized()
            why = rclpy_disagrees(raw, expected(sim.snapshot(), sim.time, "map"))
            assert why is None, f"step {step}: {why}"
            checked += 1
            sim.remove_landed()
    assert checked > 100
    assert sim.landings, "the run should have seen arrivals land"
