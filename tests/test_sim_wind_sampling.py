"""The stochastic wind of large fleets (atm_sim.wind_sampling) against the exact correlation.

The nearest-neighbour draw's covariance is computed exactly from its weights (dense linear
algebra on a few hundred aircraft) and compared with exp(-beta d); the draws themselves are
checked against that covariance by Monte Carlo.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from atm_common.wind import sample_correlated_wind
from atm_sim.wind_sampling import (
    CorrelatedWindSampler,
    conditional_weights,
    draw,
    implied_covariance,
)

pytestmark = pytest.mark.unit

BETA = 0.1e-3  # [1/m], the thesis's 0.1 /km
SIGMA = 0.73e3 / 60.0  # [m/s]
#: The benchmark's density: 200 aircraft in 600 km x 600 km.
DENSITY = 200 / 600e3**2  # [1/m^2]


def fleet(count: int, density: float, seed: int) -> np.ndarray:
    side = np.sqrt(count / density)
    return np.random.default_rng(seed).uniform(-side / 2, side / 2, (count, 2))


def implied(points: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(covariance of the approximate draw, exact correlation) at ``points``."""
    sampler = CorrelatedWindSampler(exact_limit=0)
    conditioning = sampler.conditioning(points, BETA, np.random.default_rng(seed))
    weights, variance = conditional_weights(points, BETA, conditioning)
    return implied_covariance(conditioning, weights, variance), np.exp(
        -BETA * cdist(points, points)
    )


def test_small_fleets_are_drawn_exactly():
    """Up to exact_limit the draw is the dense Cholesky draw, number for number."""
    points = fleet(120, DENSITY, 1)
    ours = CorrelatedWindSampler().sample(points, SIGMA, BETA, np.random.default_rng(7))
    exact = sample_correlated_wind(points, SIGMA, BETA, np.random.default_rng(7))
    assert np.array_equal(ours, exact)


@pytest.mark.parametrize("seed", [1, 2])
def test_covariance_at_the_benchmark_density(seed):
    """At the benchmark's density every correlation is within 0.011 of exp(-beta d) (pairs past
    the 46 km floor: the truncated 0.01 and what chains carry), each aircraft's variance within
    1e-3, and for pairs within 30 km 1 - h(d) -- what sets their relative wind -- within 0.3 %."""
    points = fleet(600, DENSITY, seed)
    covariance, correlation = implied(points, seed)
    distance = cdist(points, points)
    assert np.abs(covariance - correlation).max() < 0.011
    assert np.abs(np.diag(covariance) - 1.0).max() < 1e-3
    close = (distance > 0) & (distance < 30e3)
    assert close.sum() > 50
    relative = np.abs(covariance[close] - correlation[close]) / (1.0 - correlation[close])
    assert relative.max() < 3e-3


def test_covariance_of_dense_traffic():
    """Five times denser, the error grows but stays bounded (documented: a few per cent)."""
    points = fleet(600, 5 * DENSITY, 3)
    covariance, correlation = implied(points, 3)
    distance = cdist(points, points)
    close = (distance > 0) & (distance < 30e3)
    relative = np.abs(covariance[close] - correlation[close]) / (1.0 - correlation[close])
    assert np.abs(covariance - correlation).max() < 0.06
    assert np.percentile(relative, 99) < 0.02


def test_draws_have_the_implied_covariance():
    """Monte Carlo: many draws with one conditioning have the covariance implied_covariance says
    (each entry within 5 standard errors), and east and north are independent."""
    points = fleet(40, 20 * DENSITY, 4)
    sampler = CorrelatedWindSampler(exact_limit=0)
    rng = np.random.default_rng(5)
    conditioning = sampler.conditioning(points, BETA, rng)
    weights, variance = conditional_weights(points, BETA, conditioning)
    covariance = implied_covariance(conditioning, weights, variance)
    runs = 20000
    samples = np.stack(
        [draw(conditioning, weights, variance, rng.standard_normal((40, 2))) for _ in range(runs)]
    )
    east = samples[:, :, 0]
    empirical = east.T @ east / runs
    standard_error = np.sqrt((1.0 + covariance**2) / runs)
    assert np.all(np.abs(empirical - covariance) < 5 * standard_error + 1e-12)
    cross = samples[:, :, 0].T @ samples[:, :, 1] / runs
    assert np.abs(cross).max() < 5 / np.sqrt(runs)


def test_stacked_aircraft_share_their_wind_and_draws_repeat():
    """Aircraft at one horizontal position (different levels) get one wind; a seed repeats."""
    points = fleet(700, DENSITY, 6)
    points[1] = points[0]
    points[2] = points[0]
    first = CorrelatedWindSampler().sample(points, SIGMA, BETA, np.random.default_rng(8))
    again = CorrelatedWindSampler().sample(points, SIGMA, BETA, np.random.default_rng(8))
    assert np.array_equal(first, again)
    assert np.all(np.isfinite(first))
    assert np.abs(first[1] - first[0]).max() < 1e-3 * SIGMA
    assert np.abs(first[2] - first[0]).max() < 1e-3 * SIGMA
    assert np.std(first) == pytest.approx(SIGMA, rel=0.1)


def test_bad_settings_are_refused():
    for arguments in ({"exact_limit": -1}, {"neighbours": 0}, {"correlation_floor": 1.5}):
        with pytest.raises(ValueError):
            CorrelatedWindSampler(**arguments)
