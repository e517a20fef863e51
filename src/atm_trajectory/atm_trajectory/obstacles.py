"""Weather obstacles as ellipsoid state constraints (section 2.5, Eq. 2.3).

An obstacle is the set ``{z : (z - c)^T M (z - c) <= 1}`` with z = (east, north, altitude)
and M symmetric positive semi-definite [1/m^2]. A cell that spans every altitude (the
simulator's 2D ellipses, ``vertical_semi_axis = 0``) has zero third row and column of M.
The optimiser's constraint is ``h(x) = 1 - (z - c)^T M (z - c) <= 0``.

The simulator and the weather messages describe a cell as an ellipse plus a protected
radius around it (a Minkowski sum with a disc). Adding the radius to each semi-axis does
NOT contain that set for an elongated ellipse (at 45 degrees to the axes of a 10 x 1
ellipse with r = 1 it falls short by 0.2), so :func:`inflate` uses the outer ellipsoid of
the Minkowski sum of two ellipsoids (Kurzhanski and Valyi):

    P(s) = (1 + 1/s) P_1 + (1 + s) P_2,   s > 0,   P = M^-1 (shape matrices),

which contains E(P_1) + E(P_2) for every s; s = sqrt(tr P_1 / tr P_2) minimises the
trace, and for a circle it gives the exact radius a + r.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

#: Parameters per obstacle in the optimiser's parameter vector: centre (3), the 6 entries
#: of the symmetric M (xx, xy, xh, yy, yh, hh) and an "enabled" flag.
N_OBSTACLE_PARAMETERS = 10


@dataclass(frozen=True)
class EllipsoidObstacle:
    """One no-fly ellipsoid (or vertical elliptic cylinder).

    Attributes:
        center: (east, north, altitude) [m].
        shape_matrix: M, shape (3, 3), symmetric PSD [1/m^2]; zero third row/column = all
            altitudes.
        identifier: the weather cell id, for reports.
    """

    center: np.ndarray
    shape_matrix: np.ndarray
    identifier: int = 0

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=float).reshape(-1)
        if center.shape == (2,):
            center = np.append(center, 0.0)
        shape = np.asarray(self.shape_matrix, dtype=float)
        if shape.shape == (2, 2):
            shape = np.pad(shape, ((0, 1), (0, 1)))
        if center.shape != (3,) or shape.shape != (3, 3) or not np.all(np.isfinite(shape)):
            raise ValueError(
                "an obstacle needs a centre (3,) and a finite 3x3 (or 2x2) shape matrix"
            )
        if not np.allclose(shape, shape.T) or np.min(np.linalg.eigvalsh(shape)) < -1e-18:
            raise ValueError("obstacle shape matrix must be symmetric positive semi-definite")
        if np.linalg.eigvalsh(shape[:2, :2]).min() <= 0:
            raise ValueError("obstacle must be bounded horizontally")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "shape_matrix", 0.5 * (shape + shape.T))

    @property
    def spans_all_altitudes(self) -> bool:
        return bool(np.all(self.shape_matrix[2] == 0.0))

    @classmethod
    def ellipse(
        cls,
        center: tuple[float, float],
        semi_axes: tuple[float, float],
        orientation: float = 0.0,
        altitude: float = 0.0,
        vertical_semi_axis: float = 0.0,
        identifier: int = 0,
    ) -> EllipsoidObstacle:
        """An ellipse with semi-axes (a, b) [m], the first along ENU angle ``orientation`` [rad].

        ``vertical_semi_axis`` > 0 makes it an ellipsoid centred at ``altitude`` [m].
        """
        a, b = semi_axes
        if a <= 0 or b <= 0:
            raise ValueError(f"semi-axes must be positive, got {semi_axes}")
        c, s = np.cos(orientation), np.sin(orientation)
        rotation = np.array([[c, -s], [s, c]])
        shape = np.zeros((3, 3))
        shape[:2, :2] = rotation @ np.diag([1.0 / a**2, 1.0 / b**2]) @ rotation.T
        if vertical_semi_axis > 0:
            shape[2, 2] = 1.0 / vertical_semi_axis**2
        return cls(np.array([center[0], center[1], altitude]), shape, identifier)

    @classmethod
    def from_storm_cell(cls, cell: Any, margin: float = 0.0) -> EllipsoidObstacle:
        """A weather cell inflated by its protected radius (plus ``margin``) [m].

        Accepts an ``atm_common.weather.StormCell`` (``center`` (2,), ``altitude``,
        ``shape_matrix`` (2, 2), ``cell_id``) or an ``atm_msgs/WeatherCell`` (``center`` a
        Point whose z is the altitude, ``shape_matrix`` float64[4] row-major, ``id``); both
        have ``protected_radius`` and ``vertical_semi_axis`` [m] (0 = all altitudes).
        """
        center = cell.center
        if hasattr(center, "x"):
            east, north, altitude = (
                float(center.x),
                float(center.y),
                float(getattr(center, "z", 0.0)),
            )
        else:
            east, north = (float(v) for v in np.asarray(center, dtype=float).reshape(-1)[:2])
            altitude = float(getattr(cell, "altitude", 0.0))
        shape = np.zeros((3, 3))
        shape[:2, :2] = np.asarray(cell.shape_matrix, dtype=float).reshape(2, 2)
        vertical = float(getattr(cell, "vertical_semi_axis", 0.0))
        if vertical > 0:
            shape[2, 2] = 1.0 / vertical**2
        identifier = int(getattr(cell, "cell_id", getattr(cell, "id", 0)))
        obstacle = cls(np.array([east, north, altitude]), shape, identifier)
        return inflate(obstacle, float(getattr(cell, "protected_radius", 0.0)) + margin)

    def value(self, points: np.ndarray) -> np.ndarray:
        """(z - c)^T M (z - c) at points (k, 3) or (k, 2) (altitude then ignored) -> (k,); < 1
        inside."""
        z = np.atleast_2d(np.asarray(points, dtype=float))
        if z.shape[1] == 2:
            z = np.concatenate([z, np.full((z.shape[0], 1), self.center[2])], axis=1)
        offset = z - self.center
        return np.einsum("ni,ij,nj->n", offset, self.shape_matrix, offset)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether points (k, 3) lie strictly inside, shape (k,)."""
        return self.value(points) < 1.0

    def parameter_vector(self, enabled: bool = True) -> np.ndarray:
        """[centre (3), M_xx, M_xy, M_xh, M_yy, M_yh, M_hh, enabled], shape (10,)."""
        m = self.shape_matrix
        return np.array(
            [*self.center, m[0, 0], m[0, 1], m[0, 2], m[1, 1], m[1, 2], m[2, 2], float(enabled)]
        )


def inflate(
    obstacle: EllipsoidObstacle, horizontal_radius: float, vertical_radius: float = 0.0
) -> EllipsoidObstacle:
    """A conservative ellipsoid containing the obstacle plus a protected zone (see module doc).

    Args:
        obstacle: the cell.
        horizontal_radius: protected radius around it [m].
        vertical_radius: protected half-height [m] (ignored for cells spanning all altitudes).

    Returns:
        An ellipsoid containing {z + w : z in obstacle, |w_horizontal| <= r, |w_vertical| <= r_v}
        when the protected zone is the ellipsoid with semi-axes (r, r, r_v).
    """
    if horizontal_radius < 0 or vertical_radius < 0:
        raise ValueError("protected radii must be non-negative")
    if horizontal_radius == 0 and vertical_radius == 0:
        return obstacle
    spans = obstacle.spans_all_altitudes
    size = 2 if spans else 3
    shape1 = np.linalg.inv(obstacle.shape_matrix[:size, :size])
    shape2 = np.diag([horizontal_radius**2] * 2 + ([] if spans else [vertical_radius**2]))
    trace1, trace2 = np.trace(shape1), np.trace(shape2)
    s = np.sqrt(trace1 / trace2)
    outer = (1.0 + 1.0 / s) * shape1 + (1.0 + s) * shape2
    shape = np.zeros((3, 3))
    shape[:size, :size] = np.linalg.inv(outer)
    return EllipsoidObstacle(obstacle.center, 0.5 * (shape + shape.T), obstacle.identifier)


def obstacle_constraint(position: ca.SX, parameters: ca.SX) -> ca.SX:
    """h = 1 - (z - c)^T M (z - c) (<= 0 outside), or -1 when the obstacle slot is disabled.

    Args:
        position: (east, north, altitude) [m], symbolic (3,).
        parameters: one obstacle's 10 parameters (EllipsoidObstacle.parameter_vector).
    """
    d = position - parameters[0:3]
    mxx, mxy, mxh, myy, myh, mhh = (parameters[k] for k in range(3, 9))
    quadratic = (
        mxx * d[0] ** 2
        + 2 * mxy * d[0] * d[1]
        + 2 * mxh * d[0] * d[2]
        + myy * d[1] ** 2
        + 2 * myh * d[1] * d[2]
        + mhh * d[2] ** 2
    )
    enabled = parameters[9]
    return enabled * (1.0 - quadratic) - (1.0 - enabled)


def disabled_parameters() -> np.ndarray:
    """Parameters of an unused obstacle slot (h = -1 everywhere)."""
    vector = np.zeros(N_OBSTACLE_PARAMETERS)
    vector[3] = vector[6] = vector[8] = 1e-12
    return vector
