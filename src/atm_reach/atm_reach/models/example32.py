"""Example 3.1 / 3.2 of the thesis: a two-mode hybrid game with uniform noise, solved in closed
form.

Modes ``q1, q2``; ``v' = 2 v + a + d + eta`` in q1 and ``v' = v / 2 + a + d + eta`` in q2
(Eq. 3.2), ``eta ~ U(-1, 1)``, ``a, d in [-1, 1]``; the mode dwells with probability
``p1`` (``p2``) and the continuous state is not reset on a switch. Target
``K = {q1, q2} x [-1/4, 1/4]``, safe set ``K' = {q1, q2} x [-2, 2]``, horizon N = 1.

The grid puts cell edges on +-1/4 and +-2 so that the ``CELL`` kernel (uniform CDF
differences) integrates the target exactly; the action sets are discretised to a
``1/16`` step (33 values each), which contains the maxmin control ``-2 v0`` of mode
q1 at every node; in mode q2 the maxmin control ``-v0/2`` is 1/64 off the action grid,
which lowers the value by exactly half that (section 3.3, Eq. 3.21).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..dp import DPResult, maxmin_reach_avoid
from ..grid import Axis, Grid
from ..kernels import (
    Integration,
    MatrixOperator,
    Noise,
    axis_window,
    categorical_window,
    product_csr,
)


@dataclass(frozen=True)
class Example32Parameters:
    """Attributes:
    dwell: (p1, p2), probabilities of staying in q1 and q2 (the thesis leaves them
        open; with N = 1 and the same target in both modes they do not matter).
    noise_half_width: of the uniform noise (1).
    action_step: discretisation of [-1, 1] for both players.
    cell: grid spacing in v; nodes at odd multiples of cell / 2 in [-2.5, 2.5].
    horizon_steps: N (1).
    target, safe: half-widths of K and K' (1/4, 2).
    """

    dwell: tuple[float, float] = (0.8, 0.7)
    noise_half_width: float = 1.0
    action_step: float = 1.0 / 16.0
    cell: float = 1.0 / 16.0
    horizon_steps: int = 1
    target: float = 0.25
    safe: float = 2.0

    def to_dict(self) -> dict:
        data = asdict(self)
        data["dwell"] = list(self.dwell)
        return data

    @property
    def actions(self) -> np.ndarray:
        n = int(round(2.0 / self.action_step)) + 1
        return np.linspace(-1.0, 1.0, n)


def example_grid(parameters: Example32Parameters) -> Grid:
    """(mode, v) grid: 2 modes x nodes at odd multiples of cell/2 in [-2.5, 2.5]."""
    half = parameters.cell / 2.0
    n = int(round(5.0 / parameters.cell))
    return Grid((Axis.modes(2, "q"), Axis(-2.5 + half, 2.5 - half, n, name="v")))


def example_operator(parameters: Example32Parameters) -> MatrixOperator:
    """One CELL-integrated product kernel (mode x uniform v) per action pair; exit value 0."""
    grid = example_grid(parameters)
    mode, v = np.meshgrid(np.arange(2), grid.points(1), indexing="ij")
    mode, v = mode.ravel(), v.ravel()
    p1, p2 = parameters.dwell
    transition = np.array([[p1, 1.0 - p1], [1.0 - p2, p2]])
    mode_window = categorical_window(transition[mode])
    gain = np.where(mode == 0, 2.0, 0.5)
    axis = grid.axes[1]
    width = int(np.ceil(2.0 * parameters.noise_half_width / axis.spacing)) + 2
    matrices = []
    for a in parameters.actions:
        row = []
        for d in parameters.actions:
            mean = gain * v + a + d
            window = axis_window(
                axis.coordinate(mean),
                parameters.noise_half_width / axis.spacing,
                width,
                Integration.CELL,
                Noise.UNIFORM,
            )
            row.append(product_csr(grid, [mode_window, window], dtype=np.float64))
        matrices.append(row)
    return MatrixOperator(grid, matrices, exit_value=0.0, dtype=np.float64)


def example_sets(parameters: Example32Parameters) -> tuple[np.ndarray, np.ndarray]:
    """(target, safe) indicators on the grid."""
    grid = example_grid(parameters)
    v = np.broadcast_to(grid.points(1)[None, :], grid.shape)
    return np.abs(v) < parameters.target, np.abs(v) < parameters.safe


def solve_example(parameters: Example32Parameters) -> tuple[Grid, DPResult]:
    """The maxmin reach-avoid probability and policies of Example 3.2 (Eq. 3.7, N steps)."""
    operator = example_operator(parameters)
    target, safe = example_sets(parameters)
    return operator.grid, maxmin_reach_avoid(
        operator, target, safe, parameters.horizon_steps, dtype=np.float64
    )
