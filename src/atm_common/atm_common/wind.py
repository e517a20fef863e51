"""Wind: a deterministic polynomial field plus a spatially correlated stochastic part.

The stochastic part follows the model behind thesis Eq. 3.30: at every horizontal
position the wind has a zero-mean Gaussian component with standard deviation
``sigma`` per axis, and the components at two positions a distance ``d`` apart are
correlated by ``h(d) = exp(-beta d)``. The simulator draws one joint sample for all
aircraft every ``sample_period`` and holds it, so that over one period ``dt`` the
relative displacement of two aircraft is ``N(0, 2 (dt sigma)^2 (1 - h(d)) I)``, the
covariance the reach-avoid model assumes.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist


def monomial_exponents(degree: int) -> np.ndarray:
    """Exponents (i, j) of u^i v^j in graded order 1, u, v, u^2, u v, v^2, ...

    Returns:
        Integer array of shape (n_monomials, 2), n_monomials = (degree+1)(degree+2)/2.
    """
    if degree < 0:
        raise ValueError(f"polynomial degree must be >= 0, got {degree}")
    return np.array(
        [(total - j, j) for total in range(degree + 1) for j in range(total + 1)], dtype=int
    )


@functools.lru_cache(maxsize=8)
def _exponents(degree: int) -> np.ndarray:
    """monomial_exponents(degree), made once per degree (read-only)."""
    exponents = monomial_exponents(degree)
    exponents.flags.writeable = False
    return exponents


def n_coefficients(degree: int) -> int:
    """Number of coefficients of a bivariate polynomial of total degree ``degree``."""
    return (degree + 1) * (degree + 2) // 2


@dataclass(frozen=True)
class PolynomialWind:
    """Wind velocity as a polynomial in normalised horizontal position.

    Attributes:
        degree: total degree of the polynomial.
        east_coefficients: shape (n_coefficients(degree),) [m/s], graded monomial order.
        north_coefficients: same shape [m/s].
    """

    degree: int
    east_coefficients: np.ndarray
    north_coefficients: np.ndarray

    def __post_init__(self) -> None:
        expected = n_coefficients(self.degree)
        for name in ("east_coefficients", "north_coefficients"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != (expected,):
                raise ValueError(
                    f"{name} of a degree-{self.degree} wind polynomial needs {expected} "
                    f"coefficients, got shape {values.shape}"
                )
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{name} must be finite")
            object.__setattr__(self, name, values)

    def velocity(self, normalised_positions: np.ndarray) -> np.ndarray:
        """Wind at normalised positions.

        Args:
            normalised_positions: shape (n, 2), (u, v) = (position - origin) / length_scale.

        Returns:
            Wind velocity, shape (n, 2) [m/s] (east, north).
        """
        uv = np.atleast_2d(np.asarray(normalised_positions, dtype=float))
        if self.degree == 0:
            # the one monomial is 1 (even at NaN or infinite positions, as u^0 v^0 is)
            wind = np.empty((len(uv), 2))
            wind[:, 0] = self.east_coefficients[0]
            wind[:, 1] = self.north_coefficients[0]
            return wind
        exponents = _exponents(self.degree)
        monomials = (
            uv[:, None, 0] ** exponents[None, :, 0] * uv[:, None, 1] ** exponents[None, :, 1]
        )
        return np.stack(
            [monomials @ self.east_coefficients, monomials @ self.north_coefficients], axis=1
        )


@dataclass(frozen=True)
class WindModel:
    """The wind of a scenario: deterministic keyframes in time plus the stochastic part.

    The deterministic part is linear in time between keyframes and constant before the
    first and after the last one.

    Attributes:
        origin: (east, north) of the polynomial's origin [m].
        length_scale: positions are divided by this before the monomials [m].
        domain: (east_min, east_max, north_min, north_max) [m].
        keyframe_times: shape (k,), increasing [s].
        keyframes: one PolynomialWind per keyframe, all of the same degree.
        forecast_std: standard deviation of the forecast error per component [m/s].
        sigma: standard deviation of the stochastic wind per component [m/s].
        beta: spatial correlation decay [1/m].
        sample_period: the stochastic wind is drawn afresh every sample_period [s].
    """

    origin: tuple[float, float]
    length_scale: float
    domain: tuple[float, float, float, float]
    keyframe_times: np.ndarray
    keyframes: tuple[PolynomialWind, ...]
    forecast_std: float
    sigma: float
    beta: float
    sample_period: float

    def __post_init__(self) -> None:
        times = np.asarray(self.keyframe_times, dtype=float)
        object.__setattr__(self, "keyframe_times", times)
        if len(self.keyframes) == 0 or len(times) != len(self.keyframes):
            raise ValueError("wind needs at least one keyframe and one time per keyframe")
        if np.any(np.diff(times) <= 0):
            raise ValueError("wind keyframe times must increase")
        if len({k.degree for k in self.keyframes}) != 1:
            raise ValueError("all wind keyframes must have the same polynomial degree")
        if self.length_scale <= 0 or self.sample_period <= 0:
            raise ValueError("wind length_scale and sample_period must be positive")
        if self.sigma < 0 or self.beta < 0 or self.forecast_std < 0:
            raise ValueError("wind sigma, beta and forecast_std must be non-negative")

    @property
    def degree(self) -> int:
        return self.keyframes[0].degree

    def polynomial_at(self, time: float) -> PolynomialWind:
        """The deterministic wind polynomial at ``time`` [s] (linear between keyframes)."""
        times = self.keyframe_times
        if time <= times[0]:
            return self.keyframes[0]
        if time >= times[-1]:
            return self.keyframes[-1]
        upper = int(np.searchsorted(times, time, side="right"))
        lower = upper - 1
        weight = (time - times[lower]) / (times[upper] - times[lower])
        a, b = self.keyframes[lower], self.keyframes[upper]
        return PolynomialWind(
            self.degree,
            (1 - weight) * a.east_coefficients + weight * b.east_coefficients,
            (1 - weight) * a.north_coefficients + weight * b.north_coefficients,
        )

    def normalise(self, positions: np.ndarray) -> np.ndarray:
        """ENU positions, shape (n, 2) [m] -> normalised (u, v), shape (n, 2)."""
        return (np.atleast_2d(positions)[:, :2] - np.asarray(self.origin)) / self.length_scale

    def deterministic(self, positions: np.ndarray, time: float) -> np.ndarray:
        """Deterministic wind at ENU positions (n, 2) [m] and ``time`` [s] -> (n, 2) [m/s]."""
        return self.polynomial_at(time).velocity(self.normalise(positions))


def spatial_correlation(positions: np.ndarray, beta: float) -> np.ndarray:
    """Correlation matrix exp(-beta * distance) between horizontal positions.

    Args:
        positions: shape (n, 2) [m].
        beta: decay rate [1/m].

    Returns:
        Shape (n, n), symmetric positive semi-definite, ones on the diagonal.
    """
    points = np.atleast_2d(np.asarray(positions, dtype=float))[:, :2]
    return np.exp(-beta * cdist(points, points))


def sample_correlated_wind(
    positions: np.ndarray, sigma: float, beta: float, rng: np.random.Generator
) -> np.ndarray:
    """One joint draw of the stochastic wind at every position.

    Each component is ``N(0, sigma^2 C)`` with ``C = spatial_correlation(positions, beta)``,
    the east and north components independent of each other.

    Args:
        positions: shape (n, 2) [m].
        sigma: standard deviation per component [m/s].
        beta: correlation decay [1/m].
        rng: random generator.

    Returns:
        Shape (n, 2) [m/s].
    """
    points = np.atleast_2d(np.asarray(positions, dtype=float))
    n = points.shape[0]
    if n == 0 or sigma == 0.0:
        return np.zeros((n, 2))
    correlation = spatial_correlation(points, beta)
    try:
        factor = np.linalg.cholesky(correlation)
    except np.linalg.LinAlgError:
        # Coincident aircraft make C singular; a symmetric square root still samples it exactly.
        eigenvalues, eigenvectors = np.linalg.eigh(correlation)
        factor = eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))
    return sigma * factor @ rng.standard_normal((n, 2))


def relative_displacement_covariance(
    distance: float, sigma: float, beta: float, dt: float
) -> np.ndarray:
    """Covariance of the wind-driven relative displacement of two aircraft over ``dt`` (Eq. 3.30).

    Args:
        distance: horizontal distance between the aircraft [m].
        sigma: wind standard deviation per component [m/s].
        beta: correlation decay [1/m].
        dt: duration the sampled wind is held [s].

    Returns:
        2 (dt sigma)^2 (1 - exp(-beta d)) I, shape (2, 2) [m^2].
    """
    return 2.0 * (dt * sigma) ** 2 * (1.0 - np.exp(-beta * distance)) * np.eye(2)
