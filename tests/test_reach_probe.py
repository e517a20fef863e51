"""The en-route conflict probe table against brute force, the noise-free limit and Monte Carlo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_reach import load_table, save_table
from atm_reach.models.probe import (
    KNOT,
    ProbeLookup,
    ProbeParameters,
    closest_approach,
    probe_coordinates,
    slice_schedule,
    solve_probe,
    turned,
    velocity,
)
from atm_reach.problems import build_table
from atm_reach.tables import TableCorruptedError

pytestmark = pytest.mark.unit

PARAMETERS = ProbeParameters().small()


@pytest.fixture()
def lookup(small_probe) -> ProbeLookup:
    return small_probe


def monte_carlo(
    parameters: ProbeParameters,
    relative: np.ndarray,
    closing: np.ndarray,
    runs: int,
    rng: np.random.Generator,
    substep: float = 1.0,
) -> float:
    """P(|p| < Rc within the horizon) for straight flight in held, correlated wind (the simulator's
    model).

    Each aircraft's stochastic wind is a velocity held for one sample period, correlated as
    exp(-beta d) between the two; separation is checked every ``substep`` seconds.
    """
    position = np.tile(np.asarray(relative, float), (runs, 1))
    hit = np.zeros(runs, dtype=bool)
    elapsed = 0.0
    per_period = int(round(parameters.wind_sample_period / substep))
    while elapsed < parameters.horizon - 1e-9:
        distance = np.hypot(position[:, 0], position[:, 1])
        correlation = np.exp(-parameters.correlation_decay * distance)
        wind = (
            parameters.wind_sigma
            * np.sqrt(2.0 * (1.0 - correlation))[:, None]
            * rng.standard_normal((runs, 2))
        )
        for _ in range(per_period):
            position += substep * (closing + wind)
            hit |= np.hypot(position[:, 0], position[:, 1]) < parameters.protected_radius
            elapsed += substep
            if elapsed >= parameters.horizon - 1e-9:
                break
    return float(hit.mean())


def test_coordinates_match_brute_force_closest_approach():
    rng = np.random.default_rng(3)
    relative = rng.uniform(-100e3, 100e3, (50, 2))
    closing = rng.uniform(-500, 500, (50, 2))
    time_to, distance = closest_approach(relative, closing)
    times = np.linspace(-1000, 1000, 200_001)
    for p, v, t, d in zip(relative, closing, time_to, distance):
        track = p[None, :] + times[:, None] * v[None, :]
        gaps = np.hypot(track[:, 0], track[:, 1])
        assert t == pytest.approx(times[np.argmin(gaps)], abs=0.02)
        assert d == pytest.approx(gaps.min(), abs=1.0)
    state = probe_coordinates(relative, closing)
    # u^2 + w^2 is the present distance squared, c the closing speed.
    np.testing.assert_allclose(
        state[:, 0] ** 2 + state[:, 1] ** 2, (relative**2).sum(axis=1), rtol=1e-9
    )
    np.testing.assert_allclose(state[:, 2], np.hypot(closing[:, 0], closing[:, 1]), rtol=1e-12)


def test_signed_miss_distance_is_the_same_from_either_aircraft():
    rng = np.random.default_rng(4)
    relative = rng.uniform(-50e3, 50e3, (20, 2))
    closing = rng.uniform(-400, 400, (20, 2))
    np.testing.assert_allclose(
        probe_coordinates(relative, closing)[:, 1:],
        probe_coordinates(-relative, -closing)[:, 1:],
        rtol=1e-12,
    )


def test_slice_steps_move_whole_cells_and_cover_the_horizon():
    for closing_speed in (0.0, 10.0, 60.0, 150.0, 463.0, PARAMETERS.max_closing_speed):
        schedule = slice_schedule(closing_speed, PARAMETERS)
        assert schedule.steps * schedule.time_step >= PARAMETERS.horizon - 1e-9
        assert (schedule.steps - 1) * schedule.time_step < PARAMETERS.horizon
        assert closing_speed * schedule.time_step <= PARAMETERS.max_step_length + 1e-9
        if closing_speed * PARAMETERS.max_time_step >= PARAMETERS.cell:
            assert schedule.shift_cells == int(schedule.shift_cells) >= 1
            assert closing_speed * schedule.time_step == pytest.approx(
                schedule.shift_cells * PARAMETERS.cell
            )


def test_turn_geometry_matches_integration():
    position, heading, speed = np.array([1000.0, -2000.0]), 0.7, 230.0
    for change in (math.radians(30), -math.radians(45), 0.0):
        end, new_heading, duration = turned(position, heading, speed, change, PARAMETERS.turn_rate)
        steps = 20_000
        dt = float(duration) / steps if duration > 0 else 0.0
        p, h = position.copy(), heading
        rate = math.copysign(PARAMETERS.turn_rate, change)
        for _ in range(steps):
            p = p + dt * speed * np.array(
                [math.cos(h + 0.5 * rate * dt), math.sin(h + 0.5 * rate * dt)]
            )
            h += rate * dt
        np.testing.assert_allclose(end, p, atol=0.05)
        assert float(new_heading) == pytest.approx(heading + change)


@pytest.mark.slow
def test_noise_free_table_is_the_straight_line_reach(lookup):
    """Without wind the value is 1 exactly where the straight line enters the disc within the
    horizon."""
    parameters = ProbeParameters(**{**PARAMETERS.to_dict(), "wind_sigma": 0.0})
    solution = solve_probe(parameters, workers=2)
    quiet = ProbeLookup(solution.grid, solution.values, parameters)
    rng = np.random.default_rng(5)
    radius, horizon = parameters.protected_radius, parameters.horizon
    checked = 0
    for _ in range(400):
        c = rng.uniform(150.0, parameters.max_closing_speed)
        u, w = rng.uniform(-radius, c * horizon * 1.2), rng.uniform(-1.8 * radius, 1.8 * radius)
        # Only states clear of the boundary by more than a cell of either axis (the
        # discretisation).
        if abs(abs(w) - radius) < 2 * parameters.w_cell:
            continue
        enters_at = u - math.sqrt(max(radius**2 - w**2, 0.0))
        # Between two closing-speed nodes the value is interpolated: the horizon's edge is
        # then only known to lie between the neighbouring nodes' reaches.
        c_low = math.floor(c / parameters.closing_speed_step) * parameters.closing_speed_step
        c_high = c_low + parameters.closing_speed_step
        if (
            abs(w) < radius
            and c_low * horizon - parameters.max_step_length
            <= enters_at
            <= c_high * horizon + 2 * parameters.max_step_length
        ):
            continue
        expected = (
            1.0
            if (abs(w) < radius and (enters_at <= c * horizon or u * u + w * w < radius**2))
            else 0.0
        )
        if abs(w) < radius and u < -math.sqrt(radius**2 - w**2) + parameters.cell:
            # leaving the disc behind: on the boundary
            continue
        value = float(quiet.probability(np.array([u, w, c])))
        assert value == pytest.approx(expected, abs=1e-3), (u, w, c)
        checked += 1
    assert checked > 250


@pytest.mark.slow
def test_table_agrees_with_monte_carlo_from_20_states(lookup):
    """Independent truth: straight flight in held, correlated wind, checked every second."""
    rng = np.random.default_rng(11)
    low, high = PARAMETERS.speed_range
    errors = []
    for _ in range(20):
        own_speed, intruder_speed = rng.uniform(low, high, 2)
        intruder_heading = rng.uniform(0.0, 2 * np.pi)
        closing = velocity(intruder_heading, intruder_speed) - velocity(0.0, own_speed)
        speed = float(np.hypot(*closing))
        along = closing / speed
        normal = np.array([-along[1], along[0]])
        time_to = rng.uniform(60.0, 280.0)
        miss = rng.uniform(-1500.0, 1500.0) + PARAMETERS.protected_radius * rng.choice([-1.0, 1.0])
        relative = -along * speed * time_to + normal * miss
        table = float(
            lookup.pair_probability(
                np.zeros(2),
                velocity(0.0, own_speed),
                relative,
                velocity(intruder_heading, intruder_speed),
            )
        )
        estimate = monte_carlo(PARAMETERS, relative, closing, 2000, rng)
        errors.append(table - estimate)
        assert abs(table - estimate) <= 0.06, (table, estimate, time_to, miss)
    assert np.mean(np.abs(errors)) <= 0.03


@pytest.mark.slow
def test_values_are_mirror_symmetric_and_monotone_in_miss_distance(lookup):
    values = lookup.values
    np.testing.assert_allclose(values, values[:, ::-1, :], atol=1e-6)
    middle = values.shape[1] // 2
    # Farther from a collision course, never more dangerous, up to the jagged edge of the disc
    # on 1 km u-cells (measured: at most 1.3e-4, at c = 0 beside the disc).
    assert np.all(np.diff(values[:, middle:, :], axis=1) <= 1e-3)
    assert np.mean(np.diff(values[:, middle:, :], axis=1) > 1e-5) < 1e-3


@pytest.mark.slow
def test_action_values_start_with_the_nominal_and_a_turn_away_helps(lookup):
    speed = 450 * KNOT
    own, intruder = np.array([[0.0, 0.0]]), np.array([[90e3, 2000.0]])
    intruder_velocity = velocity(np.array([math.pi]), np.array([speed]))
    values = lookup.action_values(
        own, np.array([0.0]), np.array([speed]), intruder, intruder_velocity
    )[0]
    state = probe_coordinates(intruder[0] - own[0], intruder_velocity[0] - velocity(0.0, speed))
    # the actions are judged on the whole pass
    nominal = float(lookup.probability(state, whole_pass=True))
    assert values[0] == pytest.approx(nominal, abs=1e-12)
    assert nominal >= float(lookup.probability(state))
    assert nominal > 0.9
    changes = lookup.heading_changes

    def value(degrees: float) -> float:
        return float(values[np.isclose(changes, math.radians(degrees))][0])

    # The intruder passes 2 km on the left: a small turn right (away) helps, the same turn left
    # (across its path) does not; larger turns away never hurt.
    assert value(-10) < 0.5 < value(10)
    assert value(-4) >= value(-10) >= value(-15) >= value(-20) and value(-20) < 0.01


@pytest.mark.slow
def test_speed_coverage_and_out_of_table_closing_speed(lookup):
    low, high = PARAMETERS.speed_range
    assert list(lookup.speeds_covered(np.array([low, high, low - 1.0, high + 1.0, np.nan]))) == [
        True,
        True,
        False,
        False,
        False,
    ]
    assert math.isnan(float(lookup.probability(np.array([1e4, 0.0, 2 * high + 50.0]))))
    # beyond any pass in the horizon
    assert float(lookup.probability(np.array([1e6, 0.0, 300.0]))) == 0.0


@pytest.mark.slow
def test_table_file_round_trip_and_role_check(tmp_path):
    table = build_table("probe", PARAMETERS.to_dict())
    path = tmp_path / "probe.atmr"
    save_table(table, path)
    loaded = load_table(path, expected_problem="probe")
    lookup = ProbeLookup.from_table(loaded)
    assert lookup.parameters == PARAMETERS
    assert loaded.metadata["horizon_s"][0] >= PARAMETERS.horizon
    assert loaded.metadata["max_tail_mass_per_step"] < 1e-4
    with pytest.raises(ValueError):
        ProbeLookup.from_table(build_table("example32"))
    raw = bytearray(path.read_bytes())
    raw[-100] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(TableCorruptedError):
        load_table(path)


@pytest.mark.slow
def test_whole_pass_sees_a_conflict_beyond_the_look_ahead(lookup):
    """A collision course 10 min out: nothing within the 5 min look-ahead, certain over the whole
    pass."""
    speed = 450 * KNOT
    closing = 2 * speed
    state = np.array([closing * 600.0, 0.0, closing])
    assert float(lookup.probability(state)) < 1e-6
    assert float(lookup.probability(state, whole_pass=True)) > 0.99
    # Within the look-ahead both readings agree.
    near = np.array([closing * 100.0, 3000.0, closing])
    assert float(lookup.probability(near, whole_pass=True)) == pytest.approx(
        float(lookup.probability(near))
    )
