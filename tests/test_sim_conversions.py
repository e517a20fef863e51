"""Round trips between the simulator core's types and atm_msgs messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_common.conversions import (
    StateArrayBuilder,
    cell_from_message,
    forecast_from_message,
    from_time,
    to_time,
    weather_cell,
    weather_forecast,
    wind_field,
    wind_from_message,
)
from atm_common.scenario import default_scenario
from atm_sim import Simulation

pytestmark = pytest.mark.unit


def test_time_round_trip_and_carry():
    """Seconds survive the Time conversion to the nanosecond, including values that round up."""
    for seconds in (0.0, 72000.25, 86399.999999999, 12.5e-9):
        stamp = to_time(seconds)
        assert 0 <= stamp.nanosec < 1_000_000_000
        assert from_time(stamp) == pytest.approx(seconds, abs=1e-9)


def test_wind_message_reproduces_the_wind_now_and_ahead():
    """The deterministic wind evaluated from a WindField equals the scenario's, now and at later
    keyframes."""
    scenario = default_scenario(seed=0)
    model = scenario.wind
    now = scenario.start_time + 1234.0
    decoded = wind_from_message(wind_field(model, now, "map"))
    points = np.array([[-300e3, 20e3], [0.0, 0.0], [50e3, -80e3]])
    for time in (now, now + 600.0, scenario.end_time):
        assert decoded.deterministic(points, time) == pytest.approx(
            model.deterministic(points, time), abs=1e-12
        )
    assert (decoded.sigma, decoded.beta, decoded.sample_period) == (
        model.sigma,
        model.beta,
        model.sample_period,
    )


def test_wind_message_with_nan_is_refused():
    message = wind_field(default_scenario().wind, 72000.0, "map")
    message.sigma = math.nan
    with pytest.raises(ValueError):
        wind_from_message(message)


def test_weather_round_trip_and_invalid_cell():
    """Cells survive the message round trip; a non-positive-definite shape is refused."""
    sim = Simulation(default_scenario(seed=1), seed=1)
    times, cells = sim.forecast_cells()
    decoded_times, decoded = forecast_from_message(
        weather_forecast(times, cells, sim.time, 3, 300.0, "map")
    )
    assert decoded_times == pytest.approx(times)
    for original, back in zip(cells[-1], decoded[-1]):
        assert back.center == pytest.approx(original.center)
        assert back.shape_matrix == pytest.approx(original.shape_matrix)
        assert back.diffusion == pytest.approx(original.diffusion)
        assert back.protected_radius == original.protected_radius
    broken = weather_cell(cells[0][0])
    broken.shape_matrix = [1.0, 0.0, 0.0, -1.0]
    with pytest.raises(ValueError):
        cell_from_message(broken)


def test_state_builder_reuses_objects_and_tracks_values():
    """A reused AircraftState message carries the latest snapshot, and departed aircraft are
    dropped."""
    sim = Simulation(default_scenario(seed=2), seed=2)
    builder = StateArrayBuilder("map")
    first = builder.build(sim.snapshot(), sim.time)
    for _ in range(30):
        sim.step()
    snapshots = sim.snapshot()
    second = builder.build(snapshots, sim.time)
    assert from_time(second.header.stamp) == pytest.approx(sim.time)
    assert [a.callsign for a in second.aircraft] == [s.callsign for s in snapshots]
    for message, snapshot in zip(second.aircraft, snapshots):
        assert (message.position.x, message.position.y, message.position.z) == pytest.approx(
            snapshot.position
        )
        assert message.heading == pytest.approx(snapshot.heading)
    assert first.aircraft[0] is second.aircraft[0]
