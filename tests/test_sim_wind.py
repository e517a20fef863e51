"""Wind model of the simulator core: deterministic polynomial field and correlated stochastic part.

Truths checked against closed forms (never against the code's own output):
* the graded monomial order 1, u, v, u^2, u v, v^2, u^3, ... and the polynomial it defines;
* linear-in-time interpolation of wind keyframes, clamped outside;
* the joint law of ``sample_correlated_wind``: per component N(0, sigma^2 exp(-beta d)),
  east and north independent (the model behind thesis Eq. 3.30).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from atm_common import wind

pytestmark = pytest.mark.unit


# --------------------------------------------------------------------------- polynomial field
def test_monomial_exponents_graded_order():
    """monomial_exponents lists (i, j) of u^i v^j as 1, u, v, u^2, uv, v^2, u^3, u^2v, uv^2,
    v^3."""
    expected = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2), (3, 0), (2, 1), (1, 2), (0, 3)]
    assert wind.monomial_exponents(3).tolist() == [list(e) for e in expected]
    assert wind.monomial_exponents(0).tolist() == [[0, 0]]
    for degree in range(6):
        assert len(wind.monomial_exponents(degree)) == (degree + 1) * (degree + 2) // 2
        assert wind.n_coefficients(degree) == (degree + 1) * (degree + 2) // 2
    with pytest.raises(ValueError):
        wind.monomial_exponents(-1)


def test_polynomial_velocity_matches_hand_evaluation():
    """PolynomialWind.velocity equals the polynomial sum c_k u^i v^j written out by hand (degree
    2)."""
    east = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    north = np.array([-0.5, 0.25, -1.0, 0.0, 2.0, -3.0])
    poly = wind.PolynomialWind(2, east, north)
    points = np.array([[0.5, -2.0], [0.0, 0.0], [1.5, 0.3], [-0.7, 2.2]])
    for (u, v), got in zip(points, poly.velocity(points)):
        want_e = 1 + 2 * u + 3 * v + 4 * u * u + 5 * u * v + 6 * v * v
        want_n = -0.5 + 0.25 * u - 1.0 * v + 0.0 * u * u + 2 * u * v - 3 * v * v
        assert got == pytest.approx([want_e, want_n], rel=1e-12, abs=1e-12)
    # (0.5, -2): 1 + 1 - 6 + 1 - 5 + 24 = 16 exactly.
    assert poly.velocity([[0.5, -2.0]])[0, 0] == pytest.approx(16.0, abs=1e-12)


def test_polynomial_rejects_wrong_coefficient_count_and_nan():
    """A degree-d polynomial needs exactly (d+1)(d+2)/2 finite coefficients per component."""
    with pytest.raises(ValueError):
        wind.PolynomialWind(1, np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError):
        wind.PolynomialWind(1, np.array([0.0, np.nan, 0.0]), np.zeros(3))


def _linear_keyframe(c0: float, cu: float, cv: float) -> wind.PolynomialWind:
    return wind.PolynomialWind(1, np.array([c0, cu, cv]), np.array([-c0, 2 * cu, cv + 1.0]))


def _model(times, keyframes, **kw) -> wind.WindModel:
    args = dict(
        origin=(1000.0, -2000.0),
        length_scale=10_000.0,
        domain=(-1e6, 1e6, -1e6, 1e6),
        keyframe_times=np.array(times, dtype=float),
        keyframes=tuple(keyframes),
        forecast_std=0.0,
        sigma=0.0,
        beta=1e-4,
        sample_period=6.0,
    )
    args.update(kw)
    return wind.WindModel(**args)


def test_polynomial_at_interpolates_linearly_and_clamps():
    """Keyframe coefficients are linear in time between keyframes and constant outside them."""
    k0, k1, k2 = (
        _linear_keyframe(1.0, 2.0, 3.0),
        _linear_keyframe(5.0, -2.0, 0.0),
        _linear_keyframe(-3.0, 4.0, 8.0),
    )
    model = _model([0.0, 100.0, 300.0], [k0, k1, k2])

    def coefficients(poly):
        return np.concatenate([poly.east_coefficients, poly.north_coefficients])

    c0, c1, c2 = coefficients(k0), coefficients(k1), coefficients(k2)
    cases = {
        -50.0: c0,
        0.0: c0,
        25.0: 0.75 * c0 + 0.25 * c1,
        50.0: 0.5 * (c0 + c1),
        100.0: c1,
        250.0: 0.25 * c1 + 0.75 * c2,
        300.0: c2,
        1e6: c2,
    }
    for time, want in cases.items():
        assert coefficients(model.polynomial_at(time)) == pytest.approx(want, abs=1e-12), time


def test_deterministic_wind_uses_normalised_position():
    """WindModel.deterministic evaluates the polynomial at (p - origin) / length_scale at that
    time."""
    model = _model(
        [0.0, 100.0], [_linear_keyframe(1.0, 2.0, 3.0), _linear_keyframe(3.0, 2.0, 3.0)]
    )
    position = np.array([[1000.0 + 5000.0, -2000.0 - 20_000.0]])  # (u, v) = (0.5, -2)
    got = model.deterministic(position, 50.0)[0]  # c0 = 2 at t = 50
    assert got == pytest.approx([2 + 2 * 0.5 + 3 * -2.0, -2 + 4 * 0.5 + (3 + 1) * -2.0], abs=1e-12)


def test_wind_model_validation():
    """Keyframe times must increase, degrees agree and scales be positive."""
    k = _linear_keyframe(0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        _model([10.0, 10.0], [k, k])
    with pytest.raises(ValueError):
        _model([0.0, 10.0], [k, wind.PolynomialWind(0, np.zeros(1), np.zeros(1))])
    with pytest.raises(ValueError):
        _model([0.0], [k], sample_period=0.0)
    with pytest.raises(ValueError):
        _model([0.0], [k], sigma=-1.0)


# --------------------------------------------------------------------------- stochastic part
SIGMA = 12.0  # [m/s]
BETA = 1e-4  # [1/m]
POSITIONS = np.array(
    [
        [0.0, 0.0],
        [300.0, 0.0],  # 0.3 km from #0
        [0.0, 800.0],  # 0.8 km from #0
        [30_000.0, 0.0],  # 30 km from #0
        [30_000.0, 500.0],  # 0.5 km from #3
        [15_000.0, 20_000.0],  # 25 km from #0
    ]
)


def _model_covariance(positions: np.ndarray) -> np.ndarray:
    """sigma^2 exp(-beta d_ij), computed without the module's helpers."""
    n = len(positions)
    cov = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            d = np.hypot(*(positions[i] - positions[j]))
            cov[i, j] = SIGMA**2 * np.exp(-BETA * d)
    return cov


def _draws(positions: np.ndarray, n_draws: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack(
        [wind.sample_correlated_wind(positions, SIGMA, BETA, rng) for _ in range(n_draws)]
    )


def test_spatial_correlation_closed_form():
    """spatial_correlation is exp(-beta * Euclidean distance) with a unit diagonal."""
    got = wind.spatial_correlation(POSITIONS, BETA)
    assert got == pytest.approx(_model_covariance(POSITIONS) / SIGMA**2, rel=1e-12)


@pytest.mark.slow
def test_sample_covariance_matches_exponential_model():
    """Joint sample covariance of 40000 draws at 6 positions equals sigma^2 exp(-beta d) per
    component, with east and north independent.

    Tolerance: the mean is known (zero), so S_hat = X^T X / N; for Gaussian data each entry has
    standard error sqrt((S_ii S_jj + S_ij^2) / N) under the model. All 78 distinct entries (21
    east-east, 21 north-north, 36 east-north) must have |z| below the two-sided Bonferroni
    threshold for a
    family-wise alpha of 1e-3 (|z| < 4.43).
    """
    n_draws = 40_000
    samples = _draws(POSITIONS, n_draws, seed=20240611)  # (N, 6, 2)
    n = len(POSITIONS)
    x = np.concatenate([samples[:, :, 0], samples[:, :, 1]], axis=1)  # (N, 12): east then north
    s_hat = x.T @ x / n_draws
    model = np.zeros((2 * n, 2 * n))
    model[:n, :n] = model[n:, n:] = _model_covariance(POSITIONS)

    rows, cols = np.triu_indices(2 * n)
    n_tests = len(rows)
    assert n_tests == 78
    threshold = stats.norm.isf(1e-3 / (2 * n_tests))
    diag = np.diag(model)
    se = np.sqrt((diag[rows] * diag[cols] + model[rows, cols] ** 2) / n_draws)
    z = (s_hat[rows, cols] - model[rows, cols]) / se
    worst = np.argmax(np.abs(z))
    assert np.all(np.abs(z) < threshold), (
        f"entry ({rows[worst]}, {cols[worst]}): sample {s_hat[rows[worst], cols[worst]]:.3f} vs "
        "model "
        f"{model[rows[worst], cols[worst]]:.3f}, z = {z[worst]:.2f} (threshold {threshold:.2f})"
    )
    # The zero-mean assumption behind the SE: every component's mean within the same family bound.
    mean_z = x.mean(axis=0) / np.sqrt(diag / n_draws)
    assert np.all(np.abs(mean_z) < stats.norm.isf(1e-3 / (2 * 2 * n)))


@pytest.mark.slow
def test_relative_wind_variance_matches_eq_3_30():
    """Per component, Var(w_i - w_j) = 2 sigma^2 (1 - exp(-beta d)) for near (0.3 km) and far (30
    km) pairs.

    Tolerance: the mean is zero, so sum((w_i - w_j)^2) / v ~ chi2(N) exactly; two-sided bounds at
    alpha 1e-3 / 4 (two pairs x two components).
    """
    n_draws = 40_000
    samples = _draws(POSITIONS[[0, 1, 3]], n_draws, seed=7)
    lo, hi = stats.chi2.ppf(1e-3 / 8, n_draws), stats.chi2.isf(1e-3 / 8, n_draws)
    for j, d in ((1, 300.0), (2, 30_000.0)):
        model = 2 * SIGMA**2 * (1 - np.exp(-BETA * d))
        assert wind.relative_displacement_covariance(d, SIGMA, BETA, 1.0) == pytest.approx(
            model * np.eye(2)
        )
        rel = samples[:, 0, :] - samples[:, j, :]
        for component in range(2):
            statistic = np.sum(rel[:, component] ** 2) / model
            assert lo < statistic < hi, (d, component, statistic / n_draws)


@pytest.mark.slow
def test_coincident_positions_sample_perfectly_correlated():
    """Coincident aircraft (singular correlation) still sample: identical wind at identical
    positions, each component with variance sigma^2 (chi-square bound, alpha 1e-3), and the
    distinct third position keeps its model correlation exp(-beta d)."""
    positions = np.array([[1000.0, 2000.0], [1000.0, 2000.0], [1000.0, 2000.0], [4000.0, 6000.0]])
    with pytest.raises(np.linalg.LinAlgError):  # the case really is the singular one
        np.linalg.cholesky(
            np.exp(-BETA * np.hypot(*(positions[:, None] - positions[None]).transpose(2, 0, 1)))
        )
    rng = np.random.default_rng(99)
    n_draws = 20_000
    samples = np.stack(
        [wind.sample_correlated_wind(positions, SIGMA, BETA, rng) for _ in range(n_draws)]
    )
    assert np.all(np.isfinite(samples))
    assert np.max(np.abs(samples[:, 1] - samples[:, 0])) < 1e-6 * SIGMA
    assert np.max(np.abs(samples[:, 2] - samples[:, 0])) < 1e-6 * SIGMA
    lo, hi = stats.chi2.ppf(1e-3 / 8, n_draws), stats.chi2.isf(1e-3 / 8, n_draws)
    for index in (0, 3):
        for component in range(2):
            assert lo < np.sum(samples[:, index, component] ** 2) / SIGMA**2 < hi
    # Cross-covariance with the 5 km-away point: sigma^2 exp(-beta * 5000), SE from the Gaussian
    # formula.
    model = SIGMA**2 * np.exp(-BETA * 5000.0)
    for component in range(2):
        s = np.mean(samples[:, 0, component] * samples[:, 3, component])
        assert abs(s - model) < 4.0 * np.sqrt((SIGMA**4 + model**2) / n_draws)


def test_zero_sigma_and_empty_fleet():
    """sigma = 0 gives no stochastic wind; an empty fleet gives an empty (0, 2) array."""
    rng = np.random.default_rng(0)
    assert np.array_equal(wind.sample_correlated_wind(POSITIONS, 0.0, BETA, rng), np.zeros((6, 2)))
    assert wind.sample_correlated_wind(np.zeros((0, 2)), SIGMA, BETA, rng).shape == (0, 2)
