"""The quadrotor target-coverage game of section 4.3 (infinite-horizon maxmin reach-avoid).

Per axis (x and y decouple), the state is the quadrotor's position ``x1`` [m] and velocity
``x2`` [m/s] relative to the ground vehicle:

    x1' = x1 + dt x2 + dt^2 / 2 (g sin(theta) + d) + eta1
    x2' = x2 + dt (g sin(theta) + d) + eta2,        eta_i ~ N(0, sigma^2 dt^2)

with the pitch command ``theta`` in [-10, 10] deg at a 2.5 deg step (9 values, player 1)
and the ground vehicle's acceleration ``d`` in [-0.4, 0.4] m/s^2 at 0.1 (9 values,
player 2), sigma = 0.4. ``K = [-0.2, 0.2] m x [-0.2, 0.2] m/s``, ``K' = [-1.2, 1.2] m x
[-1, 1] m/s``, grid 61 x 41 with nodes on K' (edges included); leaving the grid is
leaving K' (exit value 0). The thesis does not give ``dt``; 0.1 s is used (a 10 Hz outer
loop; state noise std 0.04 per step, one position node), with which the iteration
converges after 55 steps (thesis: about 60).

With the default ``CELL`` integration the sets the table represents are the unions of
the cells of their nodes: ``K`` becomes [-0.22, 0.22] m x [-0.225, 0.225] m/s and the
domain [-1.22, 1.22] x [-1.025, 1.025] (half a cell more than the thesis's sets).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from ..dp import MAXMIN, DPResult, infinite_horizon
from ..grid import Axis, Grid
from ..kernels import (
    MAX_TAIL_MASS,
    Integration,
    MatrixOperator,
    axis_window,
    check_tail_mass,
    product_csr,
)

GRAVITY = 9.81


@dataclass(frozen=True)
class QuadrotorParameters:
    """Attributes:
    time_step: dt [s].
    noise: sigma (eta_i std = sigma dt).
    pitch_bound, pitch_step: [rad].
    acceleration_bound, acceleration_step: of the ground vehicle [m/s^2].
    target: half-widths of K (position [m], velocity [m/s]).
    safe: half-widths of K'.
    shape: grid nodes (61, 41).
    tolerance: sup-norm stopping criterion (1e-8).
    integration, window: kernel scheme and window width per axis.
    max_tail_mass: bound on the kernel's lumped tail per step (refused above it).
    """

    time_step: float = 0.1
    noise: float = 0.4
    pitch_bound: float = float(np.radians(10.0))
    pitch_step: float = float(np.radians(2.5))
    acceleration_bound: float = 0.4
    acceleration_step: float = 0.1
    target: tuple[float, float] = (0.2, 0.2)
    safe: tuple[float, float] = (1.2, 1.0)
    shape: tuple[int, int] = (61, 41)
    tolerance: float = 1e-8
    integration: str = "cell"
    window: int = 9
    max_tail_mass: float = MAX_TAIL_MASS

    def to_dict(self) -> dict:
        data = asdict(self)
        data["target"], data["safe"], data["shape"] = (
            list(self.target),
            list(self.safe),
            list(self.shape),
        )
        return data

    @property
    def pitch_actions(self) -> np.ndarray:
        n = int(round(2 * self.pitch_bound / self.pitch_step)) + 1
        return np.linspace(-self.pitch_bound, self.pitch_bound, n)

    @property
    def acceleration_actions(self) -> np.ndarray:
        n = int(round(2 * self.acceleration_bound / self.acceleration_step)) + 1
        return np.linspace(-self.acceleration_bound, self.acceleration_bound, n)


def quadrotor_grid(parameters: QuadrotorParameters) -> Grid:
    (p, v), (n1, n2) = parameters.safe, parameters.shape
    return Grid(
        (Axis(-p, p, n1, name="position", unit="m"), Axis(-v, v, n2, name="velocity", unit="m/s"))
    )


def quadrotor_step(
    states: np.ndarray,
    pitch: np.ndarray | float,
    acceleration: np.ndarray | float,
    parameters: QuadrotorParameters,
) -> np.ndarray:
    """Deterministic part of the dynamics; states (..., 2) -> (..., 2)."""
    dt = parameters.time_step
    u = GRAVITY * np.sin(pitch) + acceleration
    return np.stack(
        [states[..., 0] + dt * states[..., 1] + 0.5 * dt**2 * u, states[..., 1] + dt * u], axis=-1
    )


def quadrotor_operator(parameters: QuadrotorParameters) -> MatrixOperator:
    """One product kernel per (pitch, acceleration) pair, float64 (for the 1e-8 tolerance)."""
    grid = quadrotor_grid(parameters)
    states = grid.states().reshape(-1, 2)
    std = parameters.noise * parameters.time_step
    integration = Integration(parameters.integration)
    axis1, axis2 = grid.axes
    matrices, tail = [], 0.0
    for pitch in parameters.pitch_actions:
        row = []
        for acceleration in parameters.acceleration_actions:
            mean = quadrotor_step(states, pitch, acceleration, parameters)
            w1 = axis_window(
                axis1.coordinate(mean[:, 0]), std / axis1.spacing, parameters.window, integration
            )
            w2 = axis_window(
                axis2.coordinate(mean[:, 1]), std / axis2.spacing, parameters.window, integration
            )
            tail = max(tail, float(np.max(w1.tail + w2.tail)))
            row.append(product_csr(grid, [w1, w2], dtype=np.float64))
        matrices.append(row)
    check_tail_mass(
        tail, parameters.max_tail_mass, f"quadrotor kernel ({parameters.window} nodes per axis)"
    )
    return MatrixOperator(grid, matrices, exit_value=0.0, dtype=np.float64, tail_mass=tail)


def quadrotor_sets(parameters: QuadrotorParameters) -> tuple[np.ndarray, np.ndarray]:
    """(target K, safe K') on the nodes; K' is the whole grid."""
    states = quadrotor_grid(parameters).states()
    tol = 1e-9
    target = (np.abs(states[..., 0]) <= parameters.target[0] + tol) & (
        np.abs(states[..., 1]) <= parameters.target[1] + tol
    )
    return target, np.ones(target.shape, dtype=bool)


def solve_quadrotor(
    parameters: QuadrotorParameters,
    max_iterations: int = 5000,
    progress: Callable[[int], None] | None = None,
) -> tuple[MatrixOperator, DPResult]:
    """Iterate Eq. 3.7 to the stationary maxmin reach-avoid value (section 4.3)."""
    operator = quadrotor_operator(parameters)
    target, safe = quadrotor_sets(parameters)
    result = infinite_horizon(
        operator,
        target,
        safe,
        MAXMIN,
        tolerance=parameters.tolerance,
        max_iterations=max_iterations,
        progress=progress,
    )
    return operator, result
