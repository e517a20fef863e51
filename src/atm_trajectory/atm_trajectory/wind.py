"""Polynomial wind fields for the trajectory optimiser (section 2.5: a degree-4 fit).

The convention is the simulator's (``atm_common.wind``, ``atm_msgs/WindPolynomial``): with
``u = (east - origin_east) / length_scale`` and ``v = (north - origin_north) / length_scale``
each component is ``sum_k c_k u^i_k v^j_k`` over the monomials of total degree <= degree
in graded order 1, u, v, u^2, u v, v^2, u^3, u^2 v, ... Lower-degree polynomials are a
prefix of higher-degree ones, so every field is padded to degree 4 inside the optimiser
and one compiled solver serves every degree.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

#: Highest polynomial degree the optimiser's parameter layout holds (the thesis's fit).
MAX_DEGREE = 4


def monomial_exponents(degree: int) -> np.ndarray:
    """Exponents (i, j) of u^i v^j in graded order, shape ((degree+1)(degree+2)/2, 2)."""
    if degree < 0:
        raise ValueError(f"polynomial degree must be >= 0, got {degree}")
    return np.array(
        [(total - j, j) for total in range(degree + 1) for j in range(total + 1)], dtype=int
    )


def n_coefficients(degree: int) -> int:
    """Coefficients of a bivariate polynomial of total degree ``degree``."""
    return (degree + 1) * (degree + 2) // 2


@dataclass(frozen=True)
class WindField:
    """A steady horizontal wind, polynomial in normalised position.

    Attributes:
        origin: (east, north) of the normalisation origin [m].
        length_scale: positions are divided by this before the monomials [m].
        degree: total degree, 0..MAX_DEGREE.
        east_coefficients: shape (n_coefficients(degree),) [m/s].
        north_coefficients: same shape [m/s].
    """

    origin: tuple[float, float]
    length_scale: float
    degree: int
    east_coefficients: np.ndarray
    north_coefficients: np.ndarray

    def __post_init__(self) -> None:
        if not 0 <= self.degree <= MAX_DEGREE:
            raise ValueError(f"wind degree must be in 0..{MAX_DEGREE}, got {self.degree}")
        if self.length_scale <= 0:
            raise ValueError("wind length_scale must be positive")
        expected = n_coefficients(self.degree)
        for name in ("east_coefficients", "north_coefficients"):
            values = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if values.shape != (expected,) or not np.all(np.isfinite(values)):
                raise ValueError(
                    f"{name} of a degree-{self.degree} wind needs {expected} finite coefficients"
                )
            object.__setattr__(self, name, values)
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @classmethod
    def calm(cls) -> WindField:
        """No wind."""
        return cls((0.0, 0.0), 1.0, 0, np.zeros(1), np.zeros(1))

    @classmethod
    def from_simulator(cls, wind_model: Any, time: float = 0.0) -> WindField:
        """The deterministic part of an ``atm_common.wind.WindModel`` at ``time`` [s]
        (duck-typed)."""
        polynomial = wind_model.polynomial_at(time)
        return cls(
            tuple(wind_model.origin),
            float(wind_model.length_scale),
            int(polynomial.degree),
            np.asarray(polynomial.east_coefficients),
            np.asarray(polynomial.north_coefficients),
        )

    @classmethod
    def fit(
        cls,
        wind: Callable[[np.ndarray], np.ndarray],
        domain: tuple[float, float, float, float],
        degree: int,
        origin: tuple[float, float],
        length_scale: float,
        samples: int = 25,
    ) -> WindField:
        """Least-squares polynomial fit of a wind function over a box (how the thesis fitted RUC
        data).

        Args:
            wind: positions (k, 2) [m] -> wind (k, 2) [m/s].
            domain: (east_min, east_max, north_min, north_max) [m].
            degree: polynomial degree.
            origin, length_scale: the normalisation [m].
            samples: grid points per axis.
        """
        east, north = np.meshgrid(
            np.linspace(domain[0], domain[1], samples), np.linspace(domain[2], domain[3], samples)
        )
        points = np.stack([east.ravel(), north.ravel()], axis=1)
        values = np.asarray(wind(points), dtype=float)
        basis = _monomials_numpy((points - np.asarray(origin)) / length_scale, degree)
        coefficients, *_ = np.linalg.lstsq(basis, values, rcond=None)
        return cls(origin, length_scale, degree, coefficients[:, 0], coefficients[:, 1])

    def padded(self, degree: int = MAX_DEGREE) -> WindField:
        """The same field written with ``degree`` >= self.degree (zero high-order coefficients)."""
        if degree < self.degree:
            raise ValueError("cannot pad to a lower degree")
        extra = n_coefficients(degree) - n_coefficients(self.degree)
        return WindField(
            self.origin,
            self.length_scale,
            degree,
            np.concatenate([self.east_coefficients, np.zeros(extra)]),
            np.concatenate([self.north_coefficients, np.zeros(extra)]),
        )

    def velocity(self, positions: np.ndarray) -> np.ndarray:
        """Wind at horizontal positions (k, 2) [m] -> (k, 2) [m/s] (east, north)."""
        points = np.atleast_2d(np.asarray(positions, dtype=float))[:, :2]
        basis = _monomials_numpy(
            (points - np.asarray(self.origin)) / self.length_scale, self.degree
        )
        return np.stack([basis @ self.east_coefficients, basis @ self.north_coefficients], axis=1)

    def parameter_vector(self) -> np.ndarray:
        """[origin (2), length_scale, east (15), north (15)] at MAX_DEGREE, shape (33,)."""
        full = self.padded(MAX_DEGREE)
        return np.concatenate(
            [
                np.asarray(self.origin),
                [self.length_scale],
                full.east_coefficients,
                full.north_coefficients,
            ]
        )


#: Length of WindField.parameter_vector().
N_WIND_PARAMETERS = 3 + 2 * n_coefficients(MAX_DEGREE)


def _monomials_numpy(uv: np.ndarray, degree: int) -> np.ndarray:
    exponents = monomial_exponents(degree)
    return uv[:, None, 0] ** exponents[None, :, 0] * uv[:, None, 1] ** exponents[None, :, 1]


def wind_expression(east: ca.SX, north: ca.SX, parameters: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Symbolic wind (east, north) [m/s] at a position, from the 33 wind parameters.

    Args:
        east, north: position [m] (symbolic scalars).
        parameters: the layout of WindField.parameter_vector().
    """
    u = (east - parameters[0]) / parameters[2]
    v = (north - parameters[1]) / parameters[2]
    n = n_coefficients(MAX_DEGREE)
    # Powers built once and reused: monomials of degree <= 4 in graded order.
    u_powers = [1.0, u, u * u, u * u * u, (u * u) * (u * u)]
    v_powers = [1.0, v, v * v, v * v * v, (v * v) * (v * v)]
    monomials = [u_powers[i] * v_powers[j] for i, j in monomial_exponents(MAX_DEGREE)]
    # An SX start (rather than 0) keeps the sums SX for the type checker; 0 + a term simplifies
    # to the term either way.
    east_wind = sum((parameters[3 + k] * monomials[k] for k in range(n)), ca.SX(0))
    north_wind = sum((parameters[3 + n + k] * monomials[k] for k in range(n)), ca.SX(0))
    return east_wind, north_wind
