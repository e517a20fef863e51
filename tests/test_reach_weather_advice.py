"""Weather advice for every aircraft (atm_reach.weather_advice) against independent truths.

* cell tracks against CellForecast.at; the route test (distance to an ellipse) against a
  dense sampling of the ellipse's boundary;
* the encounter of a straight route with a standing cell against the analytic entry and
  exit points, and of a drifting cell against a dense brute-force check with the exact set;
* grouping: one table per target and speed class, each box holding its aircraft;
* the advised probability against Monte Carlo of Eq. 4.16 flown with the table's policy,
  and a recommended heading that does better than flying into the storm.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_reach.models.weather import CellForecast, dilated_ellipse_contains
from atm_reach.problems import build_table
from atm_reach.query import PolicyLookup
from atm_reach.weather_advice import (
    KNOT,
    AdviceSettings,
    Forecast,
    RouteFlight,
    advise,
    cell_tracks,
    distance_to_ellipses,
    inside_dilated,
    route_encounter,
    table_requests,
)

pytestmark = pytest.mark.unit

KM = 1000.0
SPEED = 230.0  # [m/s], 447 kt


def standing_cell(
    center, axes=(10 * KM, 30 * KM), radius=8 * KM, cell_id=1, drift=(0.0, 0.0)
) -> CellForecast:
    lead = np.arange(0.0, 31.0, 5.0) * 60.0
    centers = np.asarray(center, float) + lead[:, None] * np.asarray(drift, float)
    shape = np.diag([1.0 / axes[0] ** 2, 1.0 / axes[1] ** 2])
    return CellForecast(
        lead,
        centers,
        np.repeat(shape[None], len(lead), axis=0),
        np.zeros((2, 2)),
        0.0,
        radius,
        cell_id,
    )


def east_flight(
    callsign="AAA1",
    start=(-100 * KM, 0.0),
    waypoints=(("A", 50 * KM), ("B", 200 * KM), ("C", 300 * KM)),
    speed=SPEED,
) -> RouteFlight:
    return RouteFlight(
        callsign,
        np.array(start, float),
        0.0,
        speed,
        tuple((name, np.array([x, 0.0])) for name, x in waypoints),
    )


def test_cell_tracks_agree_with_the_forecast_interpolation():
    cell = CellForecast(
        np.array([0.0, 300.0, 600.0]),
        np.array([[0.0, 0.0], [3e3, 1e3], [9e3, 4e3]]),
        np.array([np.diag([1e-8, 4e-8]), np.diag([2e-8, 5e-8]), np.diag([3e-8, 3e-8])]),
        np.eye(2),
        0.3,
        8e3,
        4,
    )
    lead = np.array([0.0, 100.0, 300.0, 450.0, 600.0, 900.0])
    centers, shapes = cell_tracks(cell, lead)
    for k, t in enumerate(lead):
        center, shape = cell.at(float(t))
        np.testing.assert_allclose(centers[k], center, atol=1e-6)
        np.testing.assert_allclose(shapes[k], shape, rtol=1e-12)


def test_the_route_test_is_the_minkowski_sum_of_ellipse_and_disc():
    """Against a dense boundary sampling (atm_reach.models.weather.dilated_ellipse_contains, error
    < 1 m)."""
    rng = np.random.default_rng(3)
    shape = np.array(
        [
            [1 / (20 * KM) ** 2 * 0.8, 0.2 / (20 * KM) ** 2],
            [0.2 / (20 * KM) ** 2, 1 / (8 * KM) ** 2],
        ]
    )
    radius = 8 * KM
    points = rng.uniform(-50 * KM, 50 * KM, (20000, 2))
    centers, shapes = np.zeros((len(points), 2)), np.repeat(shape[None], len(points), 0)
    exact = dilated_ellipse_contains(points, np.zeros(2), shape, radius)
    ours = inside_dilated(points, centers, shapes, radius)
    distance = distance_to_ellipses(points, centers, shapes)
    assert np.array_equal(ours, distance <= radius), (
        "the near-circle prefilter drops no point inside"
    )
    differ = exact != ours
    assert np.all(np.abs(distance[differ] - radius) < 2.0), (
        "they differ only within 2 m of the boundary"
    )
    assert exact.sum() > 2000 and (~exact).sum() > 2000
    # The distance itself against brute force over 20,000 boundary points.
    angles = np.linspace(0.0, 2 * math.pi, 20000, endpoint=False)
    values, vectors = np.linalg.eigh(shape)
    boundary = (np.stack([np.cos(angles), np.sin(angles)], 1) / np.sqrt(values)) @ vectors.T
    for point in points[:50]:
        brute = np.min(np.hypot(*(boundary - point).T))
        inside = point @ shape @ point <= 1.0
        assert distance_to_ellipses(point[None], np.zeros((1, 2)), shape[None])[
            0
        ] == pytest.approx(0.0 if inside else brute, abs=5.0)


def test_a_straight_route_meets_a_standing_cell_where_geometry_says():
    """East along y = 0 from x = -100 km; cell at the origin, semi-axis 10 km east-west, R = 8
    km."""
    forecast = Forecast(1, 0.0, (standing_cell((0.0, 0.0)),))
    encounter = route_encounter(
        east_flight(), forecast, now=0.0, settings=AdviceSettings(route_step=100.0)
    )
    assert encounter is not None and encounter.cell_ids == (1,)
    # Entry at x = -18 km (semi-axis 10 km + R 8 km), 82 km from the start.
    assert encounter.time_to_weather == pytest.approx(82 * KM / SPEED, abs=100.0 / SPEED + 1e-9)
    assert encounter.target[0] == "A", (
        "A (x = 50 km) is the first waypoint past the exit at x = +18 km"
    )
    assert encounter.speed_class == 2  # 447 kt: the 420-520 kt class
    assert (
        AdviceSettings().speed_class(300 * KNOT) == 0
        and AdviceSettings().speed_class(600 * KNOT) == -1
    )


def test_a_drifting_cell_is_met_no_later_than_a_brute_force_check_finds_it():
    """A cell drifting south onto the route: first contact by dense simulation with the exact
    set."""
    cell = standing_cell(
        (60 * KM, 90 * KM), axes=(15 * KM, 6 * KM), drift=(0.0, -120.0), cell_id=7
    )
    flight = east_flight()
    forecast = Forecast(3, -120.0, (cell,))  # issued 2 min before now
    encounter = route_encounter(
        flight, forecast, now=0.0, settings=AdviceSettings(route_step=200.0)
    )
    assert encounter is not None and encounter.cell_ids == (7,)
    times = np.arange(0.0, 1800.0, 1.0)
    first = None
    for t in times:
        x = -100 * KM + SPEED * t
        center, shape = cell.at(t + 120.0)
        if dilated_ellipse_contains(np.array([[x, 0.0]]), center, shape, cell.protected_radius)[0]:
            first = t
            break
    assert first is not None
    assert encounter.time_to_weather <= first + 1.0
    assert encounter.time_to_weather >= first - 200.0 / SPEED - 1.0


def test_routes_clear_of_the_weather_or_beyond_the_look_ahead_have_no_encounter():
    settings = AdviceSettings(look_ahead=300.0)
    assert (
        route_encounter(
            east_flight(),
            Forecast(1, 0.0, (standing_cell((0.0, 200 * KM)),)),
            0.0,
            AdviceSettings(),
        )
        is None
    )
    assert (
        route_encounter(
            east_flight(), Forecast(1, 0.0, (standing_cell((0.0, 0.0)),)), 0.0, settings
        )
        is None
    )
    no_route = RouteFlight("X", np.zeros(2), 0.0, SPEED, ())
    assert (
        route_encounter(
            no_route, Forecast(1, 0.0, (standing_cell((0.0, 0.0)),)), 0.0, AdviceSettings()
        )
        is None
    )


def test_one_table_per_target_and_speed_class_each_box_holding_its_aircraft():
    forecast = Forecast(
        1, 0.0, (standing_cell((0.0, 0.0)), standing_cell((0.0, 900 * KM), cell_id=2))
    )
    flights = {
        f.callsign: f
        for f in (
            east_flight("AAA1"),
            east_flight("BBB2", start=(-150 * KM, 5 * KM)),
            east_flight("SLOW", speed=300 * KNOT),
            east_flight("CCC3", start=(-100 * KM, 1.0)),
        )
    }
    settings = AdviceSettings()
    encounters = [route_encounter(f, forecast, 0.0, settings) for f in flights.values()]
    requests = table_requests(
        [e for e in encounters if e is not None], flights, forecast, settings
    )
    assert sorted(r.callsigns for r in requests) == [["AAA1", "BBB2", "CCC3"], ["SLOW"]]
    for request in requests:
        box = request.parameters.box
        for callsign in request.callsigns:
            x, y = flights[callsign].position
            assert box[0] < x < box[1] and box[2] < y < box[3]
        assert [c.cell_id for c in request.parameters.cells] == [1], "the far cell is left out"
        assert all(v % settings.box_quantum == 0 for v in box)
        assert request.parameters.aircraft.speed in (
            settings.class_speed(0),
            settings.class_speed(2),
        )
    again = table_requests([e for e in encounters if e is not None], flights, forecast, settings)
    assert [r.key for r in again] == [r.key for r in requests], (
        "the same content gives the same key"
    )


@pytest.fixture(scope="module")
def storm_table():
    """A standing storm between the aircraft and its target, the table of its request (a coarse
    grid)."""
    forecast = Forecast(1, 0.0, (standing_cell((0.0, 0.0)),))
    flight = east_flight(waypoints=(("A", 100 * KM), ("B", 300 * KM)))
    settings = AdviceSettings(grid_spacing=2500.0, headings=24, margin=40 * KM)
    encounter = route_encounter(flight, forecast, 0.0, settings)
    (request,) = table_requests([encounter], {flight.callsign: flight}, forecast, settings)
    table = build_table("weather-cs2", request.parameters.to_dict())
    return flight, request.parameters, PolicyLookup(table), settings


def test_the_recommended_heading_avoids_flying_into_the_storm(storm_table):
    flight, parameters, lookup, settings = storm_table
    advice = advise(flight, lookup, 0.0, 0.0, settings.time_step)
    assert advice.status == "ok"
    assert advice.recommended_probability >= advice.probability - 1e-6
    assert abs(math.remainder(advice.recommended_heading, 2 * math.pi)) > math.radians(5), (
        "straight at the storm is not the best heading"
    )
    later = advise(flight, lookup, 0.0, 1e6, settings.time_step)
    assert later.status == "expired"
    outside = RouteFlight("FAR", np.array([5e6, 0.0]), 0.0, SPEED, flight.route)
    assert advise(outside, lookup, 0.0, 0.0, settings.time_step).status == "out_of_domain"


def test_the_advised_probability_matches_monte_carlo_of_the_policy(storm_table):
    """Eq. 4.16 flown from the aircraft's state with the table's policy; success = target reached
    clear."""
    flight, parameters, lookup, settings = storm_table
    advice = advise(flight, lookup, 0.0, 0.0, settings.time_step)
    rng = np.random.default_rng(11)
    runs = 2000
    aircraft = parameters.aircraft
    dt, speed = aircraft.time_step, aircraft.speed
    box, target = parameters.box, parameters.target
    cell = parameters.cells[0]
    state = np.tile([flight.position[0], flight.position[1], flight.heading], (runs, 1))
    alive = np.ones(runs, dtype=bool)
    success = np.zeros(runs, dtype=bool)
    n = parameters.horizon_steps
    for k in range(n + 1):
        center, shape = cell.at(k * dt)
        in_box = (
            (state[:, 0] >= box[0])
            & (state[:, 0] <= box[1])
            & (state[:, 1] >= box[2])
            & (state[:, 1] <= box[3])
        )
        storm = dilated_ellipse_contains(state[:, :2], center, shape, cell.protected_radius)
        safe = in_box & ~storm
        in_target = (
            (state[:, 0] >= target[0])
            & (state[:, 0] <= target[1])
            & (state[:, 1] >= target[2])
            & (state[:, 1] <= target[3])
        )
        success |= alive & safe & in_target
        alive &= safe & ~in_target
        if k == n or not alive.any():
            break
        heading = np.remainder(state[:, 2] + math.pi, 2 * math.pi) - math.pi
        answer = lookup.query(np.column_stack([state[:, 0], state[:, 1], heading]), n - k)
        turn = np.nan_to_num(answer.action[:, 0])
        state[:, 0] += dt * speed * np.cos(
            state[:, 2]
        ) + aircraft.position_noise_std * rng.standard_normal(runs)
        state[:, 1] += dt * speed * np.sin(
            state[:, 2]
        ) + aircraft.position_noise_std * rng.standard_normal(runs)
        state[:, 2] += dt * turn + aircraft.heading_noise_std * rng.standard_normal(runs)
    estimate = success.mean()
    standard_error = math.sqrt(max(estimate * (1 - estimate), 1e-4) / runs)
    assert 0.2 < advice.probability < 0.999, advice.probability
    # Grid interpolation costs a few percent on this coarse grid; the MC itself 3 sigma.
    assert abs(estimate - advice.probability) <= 3 * standard_error + 0.05, (
        estimate,
        advice.probability,
    )
