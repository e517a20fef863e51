"""Hazardous-weather cells as stochastic ellipses (thesis Example 4.1, Eq. 4.2-4.3).

A cell is the ellipse ``{x : (x - c)^T M (x - c) <= 1}``. Its true centre drifts with
the forecast velocity ``b`` plus Gaussian noise, ``c(t + dt) = c(t) + b dt + eta``,
``eta ~ N(0, Q dt)`` (Eq. 4.2 written with a covariance rate ``Q`` so that any step
``dt`` gives the same statistics; the thesis's ``Sigma_eta`` per planning step ``Delta t``
is ``Q Delta t``). Its true shape is the nominal ``M`` turned by an angle drawn uniformly
from ``[-a, a]`` every rotation period (Eq. 4.3 with a constant nominal shape).

A forecast issued at time ``t`` starts from the true centre at ``t`` (the thesis's
``c_t = m_t``) and moves it with ``b``: ``m(t + j step) = c(t) + b j step``, shape ``M``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


def rotation(angle: float) -> np.ndarray:
    """2x2 rotation matrix by ``angle`` [rad], counter-clockwise."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def ellipse_shape_matrix(semi_axes: tuple[float, float], orientation: float) -> np.ndarray:
    """Shape matrix M of an ellipse with the given semi-axes [m], the first along ``orientation``.

    Args:
        semi_axes: (a, b) [m], both positive.
        orientation: ENU angle of the first semi-axis [rad].

    Returns:
        M = R diag(1/a^2, 1/b^2) R^T, shape (2, 2) [1/m^2].
    """
    a, b = semi_axes
    if a <= 0 or b <= 0:
        raise ValueError(f"ellipse semi-axes must be positive, got {semi_axes}")
    r = rotation(orientation)
    return r @ np.diag([1.0 / a**2, 1.0 / b**2]) @ r.T


@dataclass(frozen=True)
class StormCell:
    """One weather cell (SI, ENU).

    Attributes:
        cell_id: identifier, stable across forecasts.
        center: (east, north) [m].
        altitude: altitude of the cell's centre [m].
        shape_matrix: M, shape (2, 2), symmetric positive definite [1/m^2].
        drift: b, centre velocity (east, north) [m/s].
        diffusion: Q, covariance rate of the centre, shape (2, 2) [m^2/s].
        rotation_bound: a [rad].
        protected_radius: radius added around the ellipse [m].
        vertical_semi_axis: [m]; 0 means the cell spans every altitude.
    """

    cell_id: int
    center: np.ndarray
    altitude: float
    shape_matrix: np.ndarray
    drift: np.ndarray
    diffusion: np.ndarray
    rotation_bound: float
    protected_radius: float
    vertical_semi_axis: float = 0.0

    def __post_init__(self) -> None:
        for name, shape in (
            ("center", (2,)),
            ("shape_matrix", (2, 2)),
            ("drift", (2,)),
            ("diffusion", (2, 2)),
        ):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"storm cell {self.cell_id}: {name} must be finite with shape {shape}"
                )
            object.__setattr__(self, name, value)
        if not np.allclose(self.shape_matrix, self.shape_matrix.T) or np.any(
            np.linalg.eigvalsh(self.shape_matrix) <= 0
        ):
            raise ValueError(
                f"storm cell {self.cell_id}: shape matrix must be symmetric positive definite"
            )
        if not np.allclose(self.diffusion, self.diffusion.T) or np.any(
            np.linalg.eigvalsh(self.diffusion) < 0
        ):
            raise ValueError(
                f"storm cell {self.cell_id}: diffusion must be symmetric positive semi-definite"
            )
        if (
            not 0 <= self.rotation_bound <= np.pi
            or self.protected_radius < 0
            or self.vertical_semi_axis < 0
        ):
            raise ValueError(
                f"storm cell {self.cell_id}: rotation bound, protected radius or height out of "
                "range"
            )

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether horizontal points (n, 2) [m] lie inside the ellipse (protected radius not
        added)."""
        offsets = np.atleast_2d(points)[:, :2] - self.center
        return np.einsum("ni,ij,nj->n", offsets, self.shape_matrix, offsets) <= 1.0


def _noise_factor(covariance: np.ndarray) -> np.ndarray:
    """A matrix L with L L^T = covariance: Cholesky if it has one, else a symmetric square root."""
    try:
        return np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError:
        eigenvalues, eigenvectors = np.linalg.eigh(covariance)
        return eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None))


class StormTruth:
    """The true evolution of a set of cells (Eq. 4.2-4.3)."""

    def __init__(self, cells: list[StormCell], rng: np.random.Generator) -> None:
        self.nominal = list(cells)
        self.centers = np.array([c.center for c in cells], dtype=float).reshape(len(cells), 2)
        self.angles = np.zeros(len(cells))
        self._rng = rng
        # Factors of Q (a singular, positive semi-definite Q is valid too); Q dt = (L
        # sqrt(dt))(...)^T.
        self._noise_factors = [_noise_factor(c.diffusion) for c in cells]

    def step(self, dt: float) -> None:
        """Advance every true centre by ``dt`` [s]: c += b dt + N(0, Q dt)."""
        for index, cell in enumerate(self.nominal):
            noise = math.sqrt(dt) * self._noise_factors[index] @ self._rng.standard_normal(2)
            self.centers[index] += cell.drift * dt + noise

    def resample_rotation(self) -> None:
        """Draw each cell's rotation angle uniformly from [-a, a] (Eq. 4.3)."""
        bounds = np.array([c.rotation_bound for c in self.nominal])
        self.angles = self._rng.uniform(-bounds, bounds)

    def cells(self) -> list[StormCell]:
        """The true cells now: true centres and rotated shapes."""
        truth = []
        for index, cell in enumerate(self.nominal):
            r = rotation(self.angles[index])
            truth.append(
                replace(
                    cell,
                    center=self.centers[index].copy(),
                    shape_matrix=r @ cell.shape_matrix @ r.T,
                )
            )
        return truth

    def forecast(self, lead_times: np.ndarray) -> list[list[StormCell]]:
        """Nominal cells at each lead time [s], starting from the true centres now.

        Returns:
            One list of cells per lead time: centre c + b * lead, nominal shape.
        """
        return [
            [
                replace(cell, center=self.centers[index] + cell.drift * lead)
                for index, cell in enumerate(self.nominal)
            ]
            for lead in np.asarray(lead_times, dtype=float)
        ]
