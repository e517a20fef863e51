"""The A320 model, wind and obstacles of atm_trajectory against OpenAP, atm_sim and geometry."""

from __future__ import annotations

import casadi as ca
import numpy as np
import openap
import pytest

from atm_trajectory.a320 import CONTROL_ALTITUDE, CONTROL_HEADING, CONTROL_SPEED, A320Model
from atm_trajectory.obstacles import EllipsoidObstacle, inflate
from atm_trajectory.switched import HybridControl, PiecewiseQuadratic
from atm_trajectory.wind import WindField, wind_expression

pytestmark = pytest.mark.unit

KT, FT = 0.514444, 0.3048


@pytest.fixture(scope="module")
def model3d() -> A320Model:
    return A320Model(vertical=True, max_obstacles=1)


def test_performance_numbers_are_openap_s(model3d: A320Model) -> None:
    props = openap.prop.aircraft("A320")
    perf = model3d.performance
    assert (
        perf.wing_area == props["wing"]["area"]
        and perf.mtow == props["mtow"]
        and perf.oew == props["oew"]
    )
    assert perf.mmo == props["mmo"] and abs(perf.vmo - props["vmo"] * KT) < 1e-9
    assert (perf.cd0, perf.k) == (
        openap.Drag("A320").polar["clean"]["cd0"],
        openap.Drag("A320").polar["clean"]["k"],
    )


@pytest.mark.parametrize(
    "altitude, speed, mass",
    [(11000.0, 218.4, 62400.0), (11500.0, 240.0, 60000.0), (10000.0, 230.0, 70000.0)],
)
def test_level_flight_matches_openap(
    model3d: A320Model, altitude: float, speed: float, mass: float
) -> None:
    """Mode 1 at zero acceleration needs OpenAP's clean drag; fuel flow, thrust limits and ISA are
    OpenAP's.

    OpenAP's CasADi backend smooths the kinks of its models (the tropopause at 11,000 m within
    10 m, which also moves the thrust model's reference pressure there, thrust segments within
    100 ft), so its numbers and the NumPy backend's agree to a few 1e-4.
    """
    drag = openap.Drag("A320").clean(mass=mass, tas=speed / KT, alt=altitude / FT)
    fuel = openap.FuelFlow("A320")
    thrust = openap.Thrust("A320")
    p = model3d.parameters((0.0, 0.0, altitude), mass_reference=mass)
    x = model3d.state((0.0, 0.0, altitude), speed, 0.3, mass)
    rates = np.array(model3d.system.mode(CONTROL_SPEED).dynamics(x, [drag, 0.0, 0.0], p)).ravel()
    i = model3d.index
    assert abs(rates[i["V"]]) * mass < 1e-3 * drag  # thrust = OpenAP drag holds the speed
    assert abs(rates[i["m"]] + fuel.at_thrust(drag)) < 1e-3 * fuel.at_thrust(drag)
    np.testing.assert_allclose(
        rates[[i["x"], i["y"]]], speed * np.array([np.cos(0.3), np.sin(0.3)]), rtol=1e-12
    )
    lower, upper = model3d.system.mode(CONTROL_SPEED).input_bounds(x, p)
    assert abs(float(upper) / thrust.cruise(tas=speed / KT, alt=altitude / FT) - 1.0) < 1e-3
    assert abs(float(lower) / thrust.descent_idle(tas=speed / KT, alt=altitude / FT) - 1.0) < 1e-3
    assert abs(float(model3d.atmosphere(altitude)[0]) / openap.aero.density(altitude) - 1.0) < 1e-3


def test_turn_and_climb_modes_follow_the_point_mass_equations(model3d: A320Model) -> None:
    p = model3d.parameters((0.0, 0.0, 11000.0), mass_reference=62000.0)
    x = model3d.state((0.0, 0.0, 11000.0), 230.0, 0.0, 62000.0)
    i = model3d.index
    bank = np.radians(20.0)
    turn = np.array(model3d.system.mode(CONTROL_HEADING).dynamics(x, [0.0, bank, 0.0], p)).ravel()
    assert abs(turn[i["chi"]] - 9.80665 * np.tan(bank) / 230.0) < 1e-12  # L cos(mu) = m g
    assert turn[i["V"]] == 0.0 and turn[i["h"]] == 0.0
    # the banked turn burns the fuel of the larger drag (L = m g / cos mu)
    drag_turn = float(
        model3d.drag(
            model3d.lift_coefficient(62000.0 * 9.80665 / np.cos(bank), 230.0, 11000.0),
            230.0,
            11000.0,
        )
    )
    assert abs(turn[i["m"]] + openap.FuelFlow("A320").at_thrust(drag_turn)) < 1e-9
    cl = float(model3d.lift_coefficient(1.1 * 62000.0 * 9.80665, 230.0, 11000.0))
    climb = np.array(
        model3d.system.mode(CONTROL_ALTITUDE).dynamics(x, [40000.0, 0.0, cl], p)
    ).ravel()
    assert abs(climb[i["gamma"]] - 0.1 * 9.80665 / 230.0) < 1e-9  # (L - m g) / (m V)


def test_wind_polynomial_follows_the_simulator_convention() -> None:
    from atm_common.wind import PolynomialWind, WindModel

    rng = np.random.default_rng(5)
    for degree in range(5):
        n = (degree + 1) * (degree + 2) // 2
        east, north = rng.standard_normal(n), rng.standard_normal(n)
        sim = WindModel(
            origin=(1000.0, -2000.0),
            length_scale=50e3,
            domain=(-1e6, 1e6, -1e6, 1e6),
            keyframe_times=np.array([0.0]),
            keyframes=(PolynomialWind(degree, east, north),),
            forecast_std=0.0,
            sigma=0.0,
            beta=0.0,
            sample_period=1.0,
        )
        ours = WindField.from_simulator(sim)
        points = rng.uniform(-2e5, 2e5, (20, 2))
        np.testing.assert_allclose(
            ours.velocity(points), sim.deterministic(points, 0.0), rtol=1e-12, atol=1e-12
        )
        # the symbolic field (padded to degree 4) gives the same numbers
        e, nn, pv = ca.SX.sym("e"), ca.SX.sym("n"), ca.SX.sym("w", 33)
        wind = ca.Function("w", [e, nn, pv], list(wind_expression(e, nn, pv)))
        for point, value in zip(points[:3], ours.velocity(points[:3])):
            np.testing.assert_allclose(
                [float(v) for v in wind(point[0], point[1], ours.parameter_vector())],
                value,
                rtol=1e-10,
                atol=1e-10,
            )


def test_inflated_ellipse_contains_the_protected_zone() -> None:
    """The Minkowski sum ellipse + disc (support h_E(d) + r) lies inside the inflated ellipse."""
    for semi_axes, orientation, radius in (
        ((21.1e3, 7.2e3), 0.3, 9260.0),
        ((10.0, 1.0), 0.0, 1.0),
        ((5e3, 5e3), 0.0, 2e3),
    ):
        cell = EllipsoidObstacle.ellipse((1e3, -2e3), semi_axes, orientation)
        inflated = inflate(cell, radius)
        P = np.linalg.inv(cell.shape_matrix[:2, :2])
        for angle in np.linspace(0.0, 2 * np.pi, 721):
            d = np.array([np.cos(angle), np.sin(angle)])
            boundary = cell.center[:2] + P @ d / np.sqrt(d @ P @ d) + radius * d
            assert inflated.value(boundary[None])[0] <= 1.0 + 1e-9
    circle = inflate(EllipsoidObstacle.ellipse((0.0, 0.0), (3e3, 3e3)), 2e3)
    np.testing.assert_allclose(
        np.linalg.eigvalsh(circle.shape_matrix[:2, :2]), 1.0 / 5e3**2, rtol=1e-12
    )
    # adding the radius to the semi-axes is NOT enough for an elongated ellipse
    thin = EllipsoidObstacle.ellipse((0.0, 0.0), (10.0, 1.0))
    naive = EllipsoidObstacle.ellipse((0.0, 0.0), (11.0, 2.0))
    d = np.array([1.0, 1.0]) / np.sqrt(2.0)
    P = np.linalg.inv(thin.shape_matrix[:2, :2])
    corner = P @ d / np.sqrt(d @ P @ d) + 1.0 * d
    assert naive.value(corner[None])[0] > 1.0 and inflate(thin, 1.0).value(corner[None])[0] <= 1.0


def test_storm_cell_of_the_simulator_becomes_an_inflated_obstacle() -> None:
    from atm_common.weather import StormCell, ellipse_shape_matrix

    cell = StormCell(
        7,
        np.array([5e3, 6e3]),
        11000.0,
        ellipse_shape_matrix((20e3, 8e3), 0.4),
        np.zeros(2),
        np.zeros((2, 2)),
        0.0,
        9260.0,
    )
    obstacle = EllipsoidObstacle.from_storm_cell(cell)
    assert obstacle.identifier == 7 and obstacle.spans_all_altitudes
    inside = cell.center + 0.99 * (20e3 + 9260.0) * np.array([np.cos(0.4), np.sin(0.4)])
    assert obstacle.contains(np.append(inside, 3000.0)[None])[0]


def test_insertion_and_switch_moves_keep_the_input_signal() -> None:
    signal = PiecewiseQuadratic.hermite_simpson(
        np.array([0.0, 1.0, 2.0, 3.0]),
        np.array([[0.0], [1.0], [0.5], [2.0]]),
        np.array([[0.7], [0.6], [1.0]]),
    )
    control = HybridControl(
        (2, 1), np.array([0.0, 1.5, 3.0]), (signal.restrict(0.0, 1.5), signal.restrict(1.5, 3.0))
    )
    times = np.linspace(0.0, 3.0, 61)
    original = np.array([control.input_at(t) for t in times])
    np.testing.assert_allclose(original[:, 0], signal.evaluate(times)[:, 0], atol=1e-12)
    moved = control.with_switch_time(1, 2.2)
    np.testing.assert_allclose([moved.input_at(t)[0] for t in times], original[:, 0], atol=1e-12)
    inserted = control.insert(3, 1.0, 0.4, np.array([9.0]))
    assert inserted.modes == (2, 3, 2, 1)
    np.testing.assert_allclose(inserted.boundaries, [0.0, 0.8, 1.2, 1.5, 3.0])
    for t in times:
        expected = 9.0 if 0.8 < t < 1.2 else control.input_at(t)[0]
        if not np.isclose(t, 0.8) and not np.isclose(t, 1.2):
            assert abs(inserted.input_at(t)[0] - expected) < 1e-12
    # [0, lambda]
    assert control.insert(3, 0.0, 0.4, np.array([9.0])).boundaries[1] == pytest.approx(0.4)
    # [t_f - lambda, t_f]
    assert control.insert(3, 3.0, 0.4, np.array([9.0])).boundaries[-2] == pytest.approx(2.6)
