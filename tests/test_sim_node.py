"""Integration test of the simulator node: a real process, real topics."""

from __future__ import annotations

import math
import statistics
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from ros_helpers import Listener, NodeProcess
from rosgraph_msgs.msg import Clock

from atm_common.ros_common import LATCHED
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    WeatherForecast,
    WindField,
)

pytestmark = pytest.mark.node

SCENARIO = Path(__file__).parent / "data" / "small_scenario.yaml"
START = 10 * 3600.0  # 10:00 in the scenario
LANDING_SPEED_LARGE = 130 * 1852 / 3600  # [m/s]
HOLDING_TIME = 180.0  # [s]
PUBLISH_RATE = 2.0  # [Hz of sim time]


def stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def find(array: AircraftStateArray, callsign: str) -> AircraftState | None:
    return next((a for a in array.aircraft if a.callsign == callsign), None)


@pytest.fixture(scope="module")
def simulator(tmp_path_factory):
    listener = Listener("sim_test_listener")
    for message_type, topic, qos in [
        (Clock, "/clock", 10),
        (AircraftStateArray, "/aircraft_states", 50),
        (WindField, "/wind", LATCHED),
        (WeatherForecast, "/weather/forecast", LATCHED),
        (WeatherForecast, "/weather/truth", LATCHED),
        (DiagnosticArray, "/diagnostics", 10),
    ]:
        listener.subscribe(message_type, topic, qos)
    commands = listener.node.create_publisher(AircraftCommand, "/aircraft_commands", 50)
    process = NodeProcess(
        "atm_sim",
        "simulator",
        {
            "scenario": str(SCENARIO),
            "seed": 3,
            "physics_step": 0.5,
            "publish_rate": PUBLISH_RATE,
            "real_time_factor": 40.0,
            "stop_at_end": False,
            "progress_period": 60.0,
        },
        tmp_path_factory.mktemp("sim") / "simulator.log",
    )
    try:
        listener.wait_for(
            lambda: len(listener.received("/aircraft_states")) > 0, 30, "the first aircraft states"
        )
        listener.wait_for(
            lambda: commands.get_subscription_count() > 0,
            15,
            "the simulator's command subscription",
        )
        yield listener, commands, process
    finally:
        code = process.stop()
        listener.close()
        assert code == 0, f"simulator exited with {code} on SIGINT:\n{process.output()[-3000:]}"


def send(commands, **fields) -> None:
    commands.publish(AircraftCommand(**fields))


def test_clock_advances_and_states_arrive_at_the_set_rate(simulator):
    """/clock is monotonic and ahead of wall time; states come every 1/publish_rate of sim time."""
    listener, _, _ = simulator
    listener.wait_for(
        lambda: len(listener.received("/aircraft_states")) >= 40, 30, "40 state messages"
    )
    clocks = [c.clock.sec + c.clock.nanosec * 1e-9 for c in listener.received("/clock")]
    assert all(b > a for a, b in zip(clocks, clocks[1:])), "sim time must increase"
    assert clocks[-1] - clocks[0] > 10.0
    stamps = [stamp(m) for m in listener.received("/aircraft_states")]
    spacing = [b - a for a, b in zip(stamps, stamps[1:])]
    assert statistics.median(spacing) == pytest.approx(1.0 / PUBLISH_RATE, abs=1e-6)
    assert max(spacing) <= 1.0 / PUBLISH_RATE + 1e-6, "no state message may be skipped"
    assert stamps[0] >= START


def test_latched_wind_and_weather(simulator):
    """Wind and weather are latched and carry the scenario's values in SI units."""
    listener, _, _ = simulator
    listener.wait_for(
        lambda: (
            listener.received("/wind")
            and listener.received("/weather/forecast")
            and listener.received("/weather/truth")
        ),
        20,
        "wind and weather",
    )
    wind = listener.received("/wind")[-1]
    east, north = wind.forecast[0].east_coefficients[0], wind.forecast[0].north_coefficients[0]
    assert east == pytest.approx(10 * 1852 / 3600, rel=1e-9) and north == pytest.approx(
        0.0, abs=1e-9
    )
    forecast = listener.received("/weather/forecast")[-1]
    assert len(forecast.snapshots) == 7 and forecast.step == pytest.approx(300.0)
    first, last = forecast.snapshots[0].cells[0], forecast.snapshots[-1].cells[0]
    drift = 20 * 1852 / 3600
    assert last.center.y - first.center.y == pytest.approx(drift * 1800.0, rel=1e-9)
    assert first.id == 7 and first.protected_radius == pytest.approx(5000.0)


def test_turn_command_changes_the_heading_rate(simulator):
    """A TURN_RATE command makes the heading change at that rate (no actuator noise here)."""
    listener, commands, _ = simulator
    rate = 0.02
    send(commands, callsign="ENR1", command_type=AircraftCommand.TURN_RATE, turn_rate=rate)
    listener.wait_for(
        lambda: (
            (s := find(listener.received("/aircraft_states")[-1], "ENR1")) is not None
            and s.turn_rate == pytest.approx(rate)
        ),
        10,
        "ENR1 turning",
    )
    seen = len(listener.received("/aircraft_states"))
    listener.wait_for(
        lambda: len(listener.received("/aircraft_states")) >= seen + 6, 10, "more states"
    )
    later = listener.received("/aircraft_states")[seen : seen + 6]
    first, last = find(later[0], "ENR1"), find(later[-1], "ENR1")
    turned = math.remainder(last.heading - first.heading, 2 * math.pi)
    assert turned / (stamp(later[-1]) - stamp(later[0])) == pytest.approx(rate, rel=1e-6)


def test_hold_command_delays_the_landing_by_the_holding_time(simulator):
    """ARR2 holds once at m1 and lands HOLDING_TIME after ARR1, which lands at the nominal time."""
    listener, commands, _ = simulator
    listener.wait_for(
        lambda: find(listener.received("/aircraft_states")[-1], "ARR2") is not None, 20, "ARR2"
    )
    send(commands, callsign="ARR2", command_type=AircraftCommand.HOLD, holds=1, node="m1")

    def landing(callsign):
        for message in listener.received("/aircraft_states"):
            state = find(message, callsign)
            if state is not None and state.flight_mode == AircraftState.LANDED:
                return stamp(message)
        return None

    listener.wait_for(lambda: landing("ARR2") is not None, 60, "ARR2 to land")
    nominal = START + 30.0 + 30_000.0 / LANDING_SPEED_LARGE
    resolution = 1.0 / PUBLISH_RATE
    assert nominal <= landing("ARR1") < nominal + resolution + 1e-6
    assert landing("ARR2") - landing("ARR1") == pytest.approx(HOLDING_TIME, abs=resolution + 1e-6)
    holding = [find(m, "ARR2") for m in listener.received("/aircraft_states")]
    assert any(s is not None and s.flight_mode == AircraftState.HOLDING for s in holding)


def test_malformed_commands_are_rejected_and_counted(simulator):
    """NaN, unknown callsign, out-of-envelope and unknown-type commands are refused; the node runs
    on."""
    listener, commands, process = simulator

    def rejected() -> int:
        for array in reversed(listener.received("/diagnostics")):
            for status in array.status:
                if status.name == "atm_sim: simulator":
                    return int({kv.key: kv.value for kv in status.values}["commands_rejected"])
        return -1

    listener.wait_for(lambda: rejected() >= 0, 10, "simulator diagnostics")
    before = rejected()
    send(commands, callsign="ENR2", command_type=AircraftCommand.TURN_RATE, turn_rate=float("nan"))
    send(commands, callsign="NOSUCH", command_type=AircraftCommand.SPEED, airspeed=200.0)
    send(commands, callsign="ENR2", command_type=AircraftCommand.TURN_RATE, turn_rate=1.0)
    send(commands, callsign="ENR2", command_type=99)
    send(commands, callsign="ENR2", command_type=AircraftCommand.ALTITUDE, altitude=-5000.0)
    send(commands, callsign="X" * 200_000, command_type=AircraftCommand.SPEED, airspeed=200.0)
    listener.wait_for(lambda: rejected() >= before + 6, 15, "six rejections on /diagnostics")
    clock_before = listener.received("/clock")[-1].clock.sec
    listener.wait_for(
        lambda: listener.received("/clock")[-1].clock.sec > clock_before + 5,
        10,
        "the clock to go on",
    )
    assert process.running()
    state = find(listener.received("/aircraft_states")[-1], "ENR2")
    # ENR2 keeps flying its flight plan: at most the autopilot's small wind-correction rates, not 1
    # rad/s.
    assert state.flight_mode == AircraftState.LATERAL_NAVIGATION, (
        "a rejected command must not change the aircraft"
    )
    assert abs(state.turn_rate) < 1e-3
    log = process.output()
    assert (
        "unknown callsign 'NOSUCH'" in log
        and "not finite" in log
        and "unknown command type 99" in log
    )
    # A 200 kB callsign is echoed cut short, in the log and on /diagnostics.
    assert max(len(line) for line in log.splitlines()) < 1000
    last = [
        {kv.key: kv.value for kv in status.values}
        for array in listener.received("/diagnostics")
        for status in array.status
        if status.name == "atm_sim: simulator"
    ][-1]
    assert last["last_rejection"].startswith("XXX") and len(last["last_rejection"]) < 300
