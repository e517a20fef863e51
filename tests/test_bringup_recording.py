"""Recording and playback: the recorder and the player as real processes, the bag read back
independently.

The module fixture runs the simulator on the small scenario, starts the recorder once
sim time has moved on (so the first forecast was latched before the recorder joined),
records a few seconds and stops the recorder with SIGINT. The bag is then read with
rosbags and, for the MCAP schemas, with mcap-ros2-support (Foxglove's decoder), and
checked against the scenario file; finally the player plays it back into a listener.
"""

from __future__ import annotations

import shutil
import time
from collections import defaultdict
from pathlib import Path

import pytest
import yaml
from ros_helpers import Listener, NodeProcess
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock

from atm_common.conversions import from_time as seconds
from atm_common.ros_common import LATCHED
from atm_msgs.msg import AircraftStateArray, WeatherForecast

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "small_scenario.yaml"
START = 10 * 3600.0  # 10:00, the scenario's start [s]
REAL_TIME_FACTOR = 20.0
PHYSICS_STEP = 0.5  # [s]
PUBLISH_RATE = 2.0  # aircraft states per sim second
KNOT = 1852.0 / 3600.0
NANOSECONDS = 1_000_000_000


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """The bag of a few seconds of the small scenario, the recorder's exit code and log."""
    folder = tmp_path_factory.mktemp("recording")
    bag = folder / "run"
    listener = Listener("recording_test_listener")
    listener.subscribe(Clock, "/clock", 10)
    simulator = NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(SCENARIO),
            "seed": 3,
            "physics_step": PHYSICS_STEP,
            "publish_rate": PUBLISH_RATE,
            "real_time_factor": REAL_TIME_FACTOR,
            "stop_at_end": False,
            "progress_period": 600.0,
        },
        folder / "simulator.log",
    )
    recorder = None
    try:
        listener.wait_for(
            lambda: (
                listener.received("/clock")
                and seconds(listener.received("/clock")[-1].clock) > START + 20.0
            ),
            30,
            "sim time to pass 10:00:20",
        )
        recorder = NodeProcess(
            "atm_bringup",
            "recorder",
            {"use_sim_time": True, "output": str(bag)},
            folder / "recorder.log",
        )
        for topic in ("/clock", "/aircraft_states", "/weather/forecast", "/wind"):
            recorder.wait_for_output(f"recording {topic} (", 30)
        recording_from = seconds(listener.received("/clock")[-1].clock)
        listener.wait_for(
            lambda: seconds(listener.received("/clock")[-1].clock) > recording_from + 60.0,
            120,
            "60 s of sim time recorded",
        )
        code = recorder.stop()
        log = recorder.log_path.read_text()
    finally:
        if recorder is not None and recorder.running():
            recorder.stop()
        simulator_code = simulator.stop()
        listener.close()
    assert simulator_code == 0, (
        f"simulator exited with {simulator_code}:\n{simulator.log_path.read_text()[-3000:]}"
    )
    messages, connections = read_bag(bag)
    return {"bag": bag, "code": code, "log": log, "messages": messages, "connections": connections}


def read_bag(bag: Path) -> tuple[dict, dict]:
    """(topic -> [(timestamp [s], message)], topic -> connection), decoded with the bag's own
    definitions."""
    typestore = get_typestore(Stores.EMPTY)
    messages = defaultdict(list)
    with Reader(bag) as reader:
        connections = {c.topic: c for c in reader.connections}
        for connection in reader.connections:
            types = get_types_from_msg(connection.msgdef.data, connection.msgtype)
            typestore.register({k: v for k, v in types.items() if k not in typestore.fielddefs})
        for connection, stamp, data in reader.messages():
            messages[connection.topic].append(
                (stamp / NANOSECONDS, typestore.deserialize_cdr(data, connection.msgtype))
            )
    return messages, connections


def test_sigint_closes_the_bag_with_its_metadata(recording):
    """Exit code 0 on SIGINT, metadata.yaml in rosbag2 format 9 with MCAP storage, counts that
    match the file."""
    assert recording["code"] == 0, (
        f"recorder exited with {recording['code']}:\n{recording['log'][-3000:]}"
    )
    bag = recording["bag"]
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["storage_identifier"] == "mcap" and metadata["version"] == 9
    assert (
        metadata["relative_file_paths"] == [f"{bag.name}.mcap"]
        and (bag / f"{bag.name}.mcap").is_file()
    )
    listed = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in metadata["topics_with_message_count"]
    }
    messages = recording["messages"]
    for topic in ("/clock", "/aircraft_states", "/weather/forecast"):
        assert listed[topic] == len(messages[topic]) > 0, topic
    assert sum(listed.values()) == metadata["message_count"]
    assert "closed:" in recording["log"] and "  /aircraft_states: " in recording["log"]


def test_latched_forecast_published_before_the_recorder_joined(recording):
    """The 10:00 forecast was issued before the recorder existed; transient_local caught it, QoS
    recorded."""
    messages, connections = recording["messages"], recording["connections"]
    first_clock = seconds(messages["/clock"][0][1].clock)
    assert first_clock > START + 20.0
    forecast = messages["/weather/forecast"][0][1]
    assert seconds(forecast.header.stamp) == pytest.approx(START) and forecast.forecast_id == 1
    offered = connections["/weather/forecast"].ext.offered_qos_profiles
    assert offered and all(q.durability.name == "TRANSIENT_LOCAL" for q in offered)
    assert all(
        q.durability.name == "VOLATILE" for q in connections["/clock"].ext.offered_qos_profiles
    )


def test_timestamps_are_sim_time_and_monotone(recording):
    """Bag times are sim time of reception: /clock at its own value, states just after their
    stamps."""
    from mcap.reader import make_reader

    messages = recording["messages"]
    with open(recording["bag"] / f"{recording['bag'].name}.mcap", "rb") as stream:
        stamps = [
            message.log_time
            for _, _, message in make_reader(stream).iter_messages(log_time_order=False)
        ]
    assert len(stamps) == sum(len(m) for m in messages.values())
    assert all(b >= a for a, b in zip(stamps, stamps[1:])), (
        "timestamps in the order written must not go back"
    )
    clocks = [(t, seconds(m.clock)) for t, m in messages["/clock"]]
    assert all(t == pytest.approx(value, abs=1e-9) for t, value in clocks)
    assert all(
        b - a == pytest.approx(PHYSICS_STEP) for (_, a), (_, b) in zip(clocks, clocks[1:])
    ), "every physics step's /clock must be recorded"
    lags = sorted(t - seconds(m.header.stamp) for t, m in messages["/aircraft_states"])
    assert lags[len(lags) // 2] == pytest.approx(0.0, abs=1.0 / PUBLISH_RATE), (
        "states are received when published"
    )
    # A state message can overtake the /clock of its own step on the way (different writers),
    # and one repaired by the reliable protocol arrives a heartbeat (seconds of wall time) late.
    assert -5.0 <= lags[0] and lags[-1] < 10.0 * REAL_TIME_FACTOR, (
        f"lags [s]: {lags[:5]} ... {lags[-5:]}"
    )
    assert START < stamps[0] / NANOSECONDS and stamps[-1] / NANOSECONDS < START + 1200.0


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_messages_decode_to_the_scenario(recording):
    """States and forecast carry the scenario file's aircraft and cell, in SI units; Foxglove's
    decoder agrees."""
    from mcap_ros2.reader import read_ros2_messages

    messages = recording["messages"]
    scenario = yaml.safe_load(SCENARIO.read_text())
    first = messages["/aircraft_states"][0][1]
    expected = {a["callsign"] for a in scenario["en_route"]} | {
        a["callsign"] for a in scenario["arrivals"]["aircraft"]
    }
    assert {a.callsign for a in first.aircraft} == expected and first.header.frame_id == "map"
    enr1 = next(a for a in first.aircraft if a.callsign == "ENR1")
    assert enr1.heading == pytest.approx(0.0, abs=1e-9) and enr1.true_airspeed == pytest.approx(
        300 * KNOT
    )
    elapsed = seconds(first.header.stamp) - START
    assert enr1.position.x == pytest.approx(
        enr1.true_airspeed * elapsed + 10 * KNOT * elapsed, rel=1e-6
    )
    cell = messages["/weather/forecast"][0][1].snapshots[0].cells[0]
    assert cell.id == 7 and cell.protected_radius == pytest.approx(5000.0)
    mcap = recording["bag"] / f"{recording['bag'].name}.mcap"
    decoded = {}
    for record in read_ros2_messages(str(mcap), topics=["/aircraft_states", "/weather/forecast"]):
        decoded.setdefault(record.channel.topic, record.ros_msg)
    assert record.schema.encoding == "ros2msg"
    assert [a.callsign for a in decoded["/aircraft_states"].aircraft] == [
        a.callsign for a in first.aircraft
    ]
    assert decoded["/weather/forecast"].snapshots[0].cells[0].id == 7


def test_messages_before_the_first_clock_get_its_time(tmp_path):
    """Recorder first, simulator second: what came before sim time started is stamped with the
    first /clock."""
    bag = tmp_path / "early"
    recorder = NodeProcess(
        "atm_bringup",
        "recorder",
        {"use_sim_time": True, "output": str(bag)},
        tmp_path / "recorder.log",
    )
    simulator = None
    try:
        recorder.wait_for_output("recording /rosout (", 30)
        simulator = NodeProcess(
            "atm_sim",
            "simulator",
            {
                "scenario": str(SCENARIO),
                "seed": 3,
                "physics_step": PHYSICS_STEP,
                "real_time_factor": REAL_TIME_FACTOR,
                "duration": 60.0,
                "progress_period": 600.0,
            },
            tmp_path / "simulator.log",
        )
        # the simulator stops at the end of its 60 s
        assert simulator.process.wait(timeout=300.0) == 0, simulator.output()[-3000:]
    finally:
        code = recorder.stop()
        if simulator is not None:
            simulator.stop()
    assert code == 0, recorder.log_path.read_text()[-3000:]
    messages, _ = read_bag(bag)
    every = [t for topic in messages.values() for t, _ in topic]
    assert START < min(every) <= messages["/clock"][0][0] and max(every) <= START + 60.0 + 1e-9
    # The recorder's own log line of its start came long before sim time started: it gets the
    # first sim time the recorder saw, which no other stamp precedes.
    early = [
        t
        for t, m in messages["/rosout"]
        if m.name == "recorder" and "recording all topics" in m.msg
    ]
    assert early == [min(every)]
    assert all(t >= seconds(m.header.stamp) for t, m in messages["/weather/forecast"])


def test_recorder_refuses_an_existing_folder(recording, tmp_path):
    """The output folder must not exist: an error line and exit code 2, nothing overwritten."""
    process = NodeProcess(
        "atm_bringup", "recorder", {"output": str(recording["bag"])}, tmp_path / "recorder.log"
    )
    deadline = time.monotonic() + 30
    while process.running() and time.monotonic() < deadline:
        time.sleep(0.1)
    code = process.stop()
    assert code == 2 and "exists already" in process.log_path.read_text()
    assert (recording["bag"] / "metadata.yaml").is_file()


def test_player_replays_clock_states_and_latched_forecast(recording, tmp_path):
    """Playback: /clock from the bag's times, the recorded states, the forecast latched for a late
    subscriber."""
    recorded = recording["messages"]
    listener = Listener("playback_test_listener")
    listener.subscribe(Clock, "/clock", 50)
    listener.subscribe(AircraftStateArray, "/aircraft_states", 50)
    player = NodeProcess(
        "atm_sim",
        "player",
        # 3x: the minute recorded plays for 20 s, time for a late subscriber to join
        {"bag": str(recording["bag"]), "rate": 3.0, "delay": 3.0},
        tmp_path / "player.log",
    )
    try:
        listener.wait_for(
            lambda: len(listener.received("/aircraft_states")) >= 10, 30, "played states"
        )
        late = Listener("playback_late_listener")
        try:
            late.subscribe(WeatherForecast, "/weather/forecast", LATCHED)
            late.wait_for(lambda: late.received("/weather/forecast"), 15, "the latched forecast")
            forecast = late.received("/weather/forecast")[-1]
        finally:
            late.close()
        # the player exits at the end of the bag
        assert player.process.wait(timeout=300.0) == 0, player.output()[-3000:]
    finally:
        code = player.stop()
        listener.close()
    log = player.log_path.read_text()
    assert code == 0, f"player exited with {code}:\n{log[-3000:]}"
    issued = [seconds(m.header.stamp) for _, m in recorded["/weather/forecast"]]
    assert seconds(forecast.header.stamp) in issued
    played = [seconds(m.header.stamp) for m in listener.received("/aircraft_states")]
    assert set(played) <= {seconds(m.header.stamp) for _, m in recorded["/aircraft_states"]}
    assert all(b > a for a, b in zip(played, played[1:])) and len(played) >= 0.5 * len(
        recorded["/aircraft_states"]
    )
    clocks = [seconds(m.clock) for m in listener.received("/clock")]
    every = [t for topic in recorded.values() for t, _ in topic]
    assert (
        all(b >= a for a, b in zip(clocks, clocks[1:]))
        and min(every) <= clocks[0]
        and clocks[-1] <= max(every)
    )
    # Between messages the clock is interpolated: finer than the recorded physics step.
    assert len(clocks) > len(recorded["/clock"])
    assert "end of the bag" in log


@pytest.mark.parametrize("damage", ["missing", "metadata", "truncated"])
def test_player_refuses_a_bad_bag(recording, tmp_path, damage):
    """A missing bag, a garbled metadata.yaml or a truncated MCAP file: an error line and exit code
    2."""
    bag = tmp_path / "bag"
    if damage != "missing":
        shutil.copytree(recording["bag"], bag)
    if damage == "metadata":
        (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [not, a, mapping\n")
    elif damage == "truncated":
        mcap = bag / f"{recording['bag'].name}.mcap"
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
    player = NodeProcess(
        "atm_sim", "player", {"bag": str(bag), "delay": 0.0}, tmp_path / "player.log"
    )
    deadline = time.monotonic() + 30
    while player.running() and time.monotonic() < deadline:
        time.sleep(0.1)
    code = player.stop()
    log = player.log_path.read_text()
    assert code == 2, f"player exited with {code}:\n{log[-3000:]}"
    assert "cannot read bag" in log or "is damaged" in log
