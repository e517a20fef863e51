"""Weather cells as stochastic ellipses (thesis Example 4.1, Eq. 4.2-4.3) against closed forms.

* Eq. 4.2 with a covariance rate: after steps summing to T, c(T) ~ N(c0 + b T, Q T), whatever
  the individual step sizes.
* Eq. 4.3 with a constant nominal shape: theta ~ U[-a, a] and C = R(theta) M R(theta)^T.
* Forecasts: c(now) + b lead, nominal M.

Statistical tolerances (per test function, family-wise alpha 1e-3, Bonferroni over the
statistics used): with the known covariance S = Q T, the mean uses N (m - mu)^T S^-1 (m - mu)
~ chi2(2) exactly; the covariance uses the whitened deviations y = L^-1 (c - mu) (L L^T = S),
sum y_1^2 ~ chi2(N), sum y_2^2 ~ chi2(N) exactly and sum y_1 y_2 / sqrt(N) ~ N(0, 1) by the CLT.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from atm_common import scenario
from atm_common.weather import StormCell, StormTruth, ellipse_shape_matrix, rotation
from atm_sim.engine import Simulation

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0


def own_rotation(theta):
    """Counter-clockwise rotation by theta, written out independently of weather.rotation."""
    return np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])


def own_shape(a, b, phi):
    """M with semi-axis a along direction phi and b perpendicular: sum of u u^T / semi-axis^2."""
    u = np.array([math.cos(phi), math.sin(phi)])
    w = np.array([-math.sin(phi), math.cos(phi)])
    return np.outer(u, u) / a**2 + np.outer(w, w) / b**2


C0 = np.array([10_000.0, -5_000.0])  # [m]
DRIFT = np.array([12.0, -4.0])  # [m/s]
Q = np.array([[2.0, 0.6], [0.6, 1.0]]) * 1e6 / 60.0  # km^2/min -> m^2/s, correlated axes
M_NOMINAL = own_shape(21_100.0, 7_200.0, 0.4)


def make_cell(
    cell_id=1, diffusion=Q, rotation_bound=math.pi / 6, center=C0, drift=DRIFT, shape=M_NOMINAL
):
    return StormCell(
        cell_id=cell_id,
        center=np.array(center, dtype=float),
        altitude=11_000.0,
        shape_matrix=np.array(shape, dtype=float),
        drift=np.array(drift, dtype=float),
        diffusion=np.array(diffusion, dtype=float),
        rotation_bound=rotation_bound,
        protected_radius=8000.0,
    )


def moment_checks(centers, mu, cov, n_tests_extra=0):
    """The four statistics described in the module docstring, Bonferroni over 4 (+extra) tests."""
    n = len(centers)
    n_tests = 4 + n_tests_extra
    alpha = 1e-3 / n_tests
    mean_dev = centers.mean(axis=0) - mu
    hotelling = n * mean_dev @ np.linalg.solve(cov, mean_dev)
    assert hotelling < stats.chi2.isf(alpha, 2), (
        f"mean {centers.mean(axis=0)} vs {mu}: T^2 = {hotelling:.2f}"
    )
    y = np.linalg.solve(np.linalg.cholesky(cov), (centers - mu).T).T
    lo, hi = stats.chi2.ppf(alpha / 2, n), stats.chi2.isf(alpha / 2, n)
    for axis in range(2):
        assert lo < np.sum(y[:, axis] ** 2) < hi, (
            f"whitened variance {axis}: {np.mean(y[:, axis] ** 2):.4f}"
        )
    assert abs(np.sum(y[:, 0] * y[:, 1]) / math.sqrt(n)) < stats.norm.isf(alpha / 2)


@pytest.mark.slow
def test_centre_drift_and_spread_eq_4_2():
    """3000 independent cells after steps of 30, 90, 60, 120, 300 s (T = 600 s): centre ~ N(c0 + b
    T, Q T).

    Uneven steps check that Q is a covariance *rate* (a per-step N(0, Q) or a dt^2 scaling would
    fail).
    """
    n = 3000
    truth = StormTruth([make_cell(i) for i in range(n)], np.random.default_rng(4242))
    steps = [30.0, 90.0, 60.0, 120.0, 300.0]
    for dt in steps:
        truth.step(dt)
    total = sum(steps)
    moment_checks(truth.centers, C0 + DRIFT * total, Q * total)


@pytest.mark.slow
def test_centre_statistics_after_many_equal_steps():
    """k = 20 steps of dt = 15 s: mean c0 + b k dt and covariance Q k dt (same four statistics)."""
    n, k, dt = 2000, 20, 15.0
    truth = StormTruth([make_cell(i) for i in range(n)], np.random.default_rng(77))
    for _ in range(k):
        truth.step(dt)
    moment_checks(truth.centers, C0 + DRIFT * k * dt, Q * k * dt)


def test_singular_diffusion_steps():
    """A valid positive semi-definite but singular Q (noise along east only) steps without error:
    north follows the drift exactly, east has variance q T (chi2, alpha 1e-3)."""
    q = 1e6 / 60.0
    n, dt, k = 1000, 60.0, 5
    truth = StormTruth(
        [make_cell(i, diffusion=np.diag([q, 0.0])) for i in range(n)], np.random.default_rng(3)
    )
    for _ in range(k):
        truth.step(dt)
    assert truth.centers[:, 1] == pytest.approx(C0[1] + DRIFT[1] * k * dt, abs=1e-6)
    east = truth.centers[:, 0] - (C0[0] + DRIFT[0] * k * dt)
    assert stats.chi2.ppf(5e-4, n) < np.sum(east**2) / (q * k * dt) < stats.chi2.isf(5e-4, n)


def test_zero_diffusion_is_deterministic():
    """With Q = 0 the centre moves exactly by b dt per step."""
    truth = StormTruth([make_cell(diffusion=np.zeros((2, 2)))], np.random.default_rng(0))
    for _ in range(7):
        truth.step(45.0)
    assert truth.centers[0] == pytest.approx(C0 + DRIFT * 315.0, abs=1e-9)


def test_rotation_angle_uniform_and_shape_rotated():
    """resample_rotation draws theta ~ U[-a, a] (KS test, p > 1e-3, pooled over 5 redraws of 1000
    cells) and the true shape is R(theta) M R(theta)^T: same eigenvalues as M, rotated
    major-axis tip on the boundary."""
    a = math.pi / 6
    n = 1000
    truth = StormTruth(
        [make_cell(i, rotation_bound=a) for i in range(n)], np.random.default_rng(11)
    )
    angles = []
    for _ in range(5):
        truth.resample_rotation()
        angles.append(truth.angles.copy())
    angles = np.concatenate(angles)
    assert np.all(np.abs(angles) <= a)
    assert stats.kstest(angles, stats.uniform(loc=-a, scale=2 * a).cdf).pvalue > 1e-3
    eigen_nominal = np.linalg.eigvalsh(M_NOMINAL)
    for cell, theta in zip(truth.cells()[:50], truth.angles[:50]):
        r = own_rotation(theta)
        assert cell.shape_matrix == pytest.approx(r @ M_NOMINAL @ r.T, rel=1e-12, abs=1e-20)
        assert np.linalg.eigvalsh(cell.shape_matrix) == pytest.approx(eigen_nominal, rel=1e-10)
        tip = 21_100.0 * np.array([math.cos(0.4 + theta), math.sin(0.4 + theta)])
        assert tip @ cell.shape_matrix @ tip == pytest.approx(1.0, rel=1e-10)
        assert np.array_equal(cell.center, truth.centers[cell.cell_id])


def test_rotation_bounds_per_cell():
    """Each cell draws within its own bound: theta / a_i ~ U[-1, 1] (KS, p > 1e-3); a = 0 gives
    theta = 0."""
    bounds = np.linspace(0.05, 1.0, 2000)
    truth = StormTruth(
        [make_cell(i, rotation_bound=b) for i, b in enumerate(bounds)]
        + [make_cell(2000, rotation_bound=0.0)],
        np.random.default_rng(5),
    )
    truth.resample_rotation()
    assert truth.angles[-1] == 0.0
    assert (
        stats.kstest(truth.angles[:-1] / bounds, stats.uniform(loc=-1, scale=2).cdf).pvalue > 1e-3
    )


def test_forecast_moves_true_centre_with_drift():
    """forecast(leads) gives c(now) + b lead with the nominal (unrotated) shape and leaves the
    truth alone."""
    truth = StormTruth(
        [make_cell(1), make_cell(2, center=[0.0, 0.0], drift=[-3.0, 7.0])],
        np.random.default_rng(8),
    )
    truth.step(120.0)
    truth.resample_rotation()
    now = truth.centers.copy()
    leads = np.array([0.0, 300.0, 900.0, 1800.0])
    forecast = truth.forecast(leads)
    assert len(forecast) == len(leads)
    for lead, cells in zip(leads, forecast):
        assert [c.cell_id for c in cells] == [1, 2]
        assert cells[0].center == pytest.approx(now[0] + DRIFT * lead, abs=1e-9)
        assert cells[1].center == pytest.approx(now[1] + np.array([-3.0, 7.0]) * lead, abs=1e-9)
        for cell in cells:
            assert np.array_equal(cell.shape_matrix, M_NOMINAL)
    assert np.array_equal(truth.centers, now)


@pytest.mark.parametrize(
    "shape",
    [
        [[1.0, 0.0], [0.0, -1.0]],  # indefinite
        [[1.0, 2.0], [2.0, 1.0]],  # indefinite, positive diagonal
        [[1.0, 0.0], [0.0, 0.0]],  # singular
        [[1.0, 0.5], [0.0, 1.0]],  # not symmetric
        [[np.nan, 0.0], [0.0, 1.0]],
        [1.0, 1.0],  # wrong shape
    ],
)
def test_cell_rejects_bad_shape_matrix(shape):
    """A cell's shape matrix must be 2x2, finite, symmetric and positive definite."""
    with pytest.raises(ValueError):
        make_cell(shape=shape)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"diffusion": [[1.0, 0.0], [0.0, -1.0]]},
        {"diffusion": [[1.0, 2.0], [2.0, 1.0]]},
        {"rotation_bound": -0.1},
        {"rotation_bound": 4.0},
    ],
)
def test_cell_rejects_bad_diffusion_and_bounds(kwargs):
    """Q must be symmetric positive semi-definite and the rotation bound within [0, pi]."""
    with pytest.raises(ValueError):
        make_cell(**kwargs)


def test_ellipse_shape_matrix_semi_axes_from_eigenvalues():
    """ellipse_shape_matrix((a, b), phi): eigenvalues 1/a^2 and 1/b^2, major axis along phi,
    axis tips on the boundary, contains() agrees with the quadratic form."""
    a, b, phi = 21_100.0, 7_200.0, 0.3
    m = ellipse_shape_matrix((a, b), phi)
    assert np.allclose(m, m.T)
    values, vectors = np.linalg.eigh(m)  # ascending: 1/a^2 first
    assert 1 / np.sqrt(values) == pytest.approx([a, b], rel=1e-12)
    major = vectors[:, 0]
    assert abs(major @ np.array([math.cos(phi), math.sin(phi)])) == pytest.approx(1.0, rel=1e-12)
    assert m == pytest.approx(own_shape(a, b, phi), rel=1e-12)
    cell = make_cell(shape=m, center=[0.0, 0.0])
    u, w = np.array([math.cos(phi), math.sin(phi)]), np.array([-math.sin(phi), math.cos(phi)])
    for tip in (a * u, -a * u, b * w, -b * w):
        assert tip @ m @ tip == pytest.approx(1.0, rel=1e-12)
    inside = np.array([0.99 * a * u, 0.99 * b * w, 0.5 * a * u + 0.5 * b * w])
    outside = np.array([1.01 * a * u, 1.01 * b * w, 0.8 * a * u + 0.8 * b * w])
    assert cell.contains(inside).all() and not cell.contains(outside).any()
    with pytest.raises(ValueError):
        ellipse_shape_matrix((0.0, 1.0), 0.0)
    assert np.allclose(rotation(0.7), own_rotation(0.7))


def test_scenario_cell_units():
    """A YAML cell converts: km -> m, compass orientation -> ENU, kt -> m/s, km^2/min -> m^2/s, deg
    -> rad."""
    doc = {
        "duration_min": 10,
        "weather": {
            "cells": [
                {
                    "id": 3,
                    "center_km": [-550, -215],
                    "altitude_ft": 36000,
                    "semi_axes_km": [21.1, 7.2],
                    "orientation_deg": 30,
                    "drift_kt": [0, 15],
                    "center_noise_km2_per_min": 1.0,
                    "rotation_bound_deg": 30,
                    "protected_radius_km": 8,
                }
            ]
        },
    }
    cell = scenario.parse_scenario(doc).weather.cells[0]
    assert cell.cell_id == 3
    assert cell.center == pytest.approx([-550_000.0, -215_000.0])
    assert cell.altitude == pytest.approx(36000 * 0.3048)
    # Compass 30 deg (north-north-east) is ENU angle 60 deg.
    assert cell.shape_matrix == pytest.approx(
        own_shape(21_100.0, 7_200.0, math.radians(60.0)), rel=1e-12
    )
    assert cell.drift == pytest.approx([0.0, 15 * KT])
    assert cell.diffusion == pytest.approx(np.eye(2) * 1e6 / 60.0)
    assert cell.rotation_bound == pytest.approx(math.pi / 6)
    assert cell.protected_radius == 8000.0


def test_engine_redraws_rotation_every_rotation_period():
    """In a Simulation (10 s steps, 1 min rotation period) the true cell's angle changes only
    when the clock crosses a whole minute, and forecasts are issued for now + 0, 5, ..., 30 min."""
    doc = {
        "duration_min": 10,
        "start_time": "20:00",
        "weather": {
            "rotation_period_min": 1,
            "forecast_step_min": 5,
            "forecast_horizon_min": 30,
            "cells": [{"center_km": [0, 0], "semi_axes_km": [10, 5], "rotation_bound_deg": 30}],
        },
    }
    sim = Simulation(scenario.parse_scenario(doc), seed=1, physics_step=10.0)
    angles = [sim.storms.angles[0]]
    times = [sim.time]
    for _ in range(30):
        sim.step()
        angles.append(sim.storms.angles[0])
        times.append(sim.time)
    changed = [
        t for t, before, after in zip(times[1:], angles[:-1], angles[1:]) if after != before
    ]
    assert changed == [72000.0 + 60.0 * k for k in range(1, 6)]
    valid, cells = sim.forecast_cells()
    assert valid == pytest.approx(sim.time + 300.0 * np.arange(7))
    assert len(cells) == 7


def test_true_shape_is_the_forecast_shape_at_issue_times():
    """Eq. 4.3: theta = 0 when a forecast is issued (the truth is observed), uniform in [-a, a]
    after."""
    doc = {
        "duration_min": 30,
        "start_time": "20:00",
        "weather": {
            "rotation_period_min": 1,
            "forecast_period_min": 5,
            "cells": [{"center_km": [0, 0], "semi_axes_km": [10, 5], "rotation_bound_deg": 30}],
        },
    }
    sim = Simulation(scenario.parse_scenario(doc), seed=2, physics_step=60.0)
    nominal = ellipse_shape_matrix((10_000.0, 5_000.0), 0.0)
    for minute in range(0, 21):
        if minute:
            sim.step()
        angle, shape = sim.storms.angles[0], sim.true_cells()[0].shape_matrix
        if minute % 5 == 0:
            assert angle == 0.0 and np.allclose(shape, nominal, rtol=1e-12, atol=0.0), minute
        else:
            assert 0.0 < abs(angle) <= math.pi / 6, minute
            assert not np.allclose(shape, nominal, rtol=1e-6, atol=0.0), minute
