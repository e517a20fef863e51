"""Transition kernels against closed forms and quadrature.

Independent truths:

* a one-step box target with a Gaussian product kernel: the probability of landing in a
  box of cells is a product of normal-CDF differences (scipy.stats.norm here);
* the out-of-domain convention: with exit value e the one-step value is
  ``P(box) + e (1 - P(stay in the domain))``, the domain being the union of the cells;
* LINEAR weights: the expectation of each node's hat function under the noise, by
  numerical quadrature (scipy.integrate.quad);
* uniform noise: overlap lengths of intervals;
* the noise-free limit: one cell (CELL) or the two interpolation weights (LINEAR).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from atm_reach.dp import maxmin_reach_avoid
from atm_reach.grid import Axis, Grid
from atm_reach.kernels import (
    Integration,
    MatrixOperator,
    Noise,
    axis_window,
    circulant,
    product_csr,
)

pytestmark = pytest.mark.unit

DRIFT = np.array([0.37, -0.21])


def std_at(states: np.ndarray) -> np.ndarray:
    """A state-dependent noise std per axis, shape (m, 2)."""
    return np.stack(
        [0.11 + 0.04 * np.abs(states[:, 0]), 0.19 + 0.03 * np.abs(states[:, 1])], axis=1
    )


def box_problem(exit_value: float, grid: Grid, integration: Integration = Integration.CELL):
    """One action, no adversary: x' = x + DRIFT + N(0, diag(std_at(x)^2))."""
    states = grid.states().reshape(-1, 2)
    std = std_at(states)
    windows = []
    for dim, axis in enumerate(grid.axes):
        # the window always covers the whole domain: no truncation inside it
        width = 2 * axis.n + 1
        windows.append(
            axis_window(
                axis.coordinate(states[:, dim] + DRIFT[dim]),
                std[:, dim] / axis.spacing,
                width,
                integration,
            )
        )
    return MatrixOperator(
        grid, [[product_csr(grid, windows, dtype=np.float64)]], exit_value, dtype=np.float64
    )


@pytest.fixture(scope="module")
def small_grid() -> Grid:
    return Grid((Axis(-1.0, 1.0, 21, name="x1"), Axis(-0.7, 0.7, 15, name="x2")))


def cdf_box(lo, hi, mean, std):
    return stats.norm.cdf((hi - mean) / std) - stats.norm.cdf((lo - mean) / std)


@pytest.mark.parametrize("exit_value", [0.0, 0.3, 1.0])
def test_one_step_box_target_is_a_product_of_cdf_differences(small_grid, exit_value):
    grid = small_grid
    h = grid.spacings
    states = grid.states()
    # Target: the cells of nodes with x1 in [-0.2, 0.3] and x2 in [-0.3, 0.1]; its edges are cell
    # edges.
    x1, x2 = states[..., 0], states[..., 1]
    target = (x1 > -0.2 - 1e-9) & (x1 < 0.3 + 1e-9) & (x2 > -0.3 - 1e-9) & (x2 < 0.1 + 1e-9)
    box = ((-0.2 - h[0] / 2, 0.3 + h[0] / 2), (-0.3 - h[1] / 2, 0.1 + h[1] / 2))
    operator = box_problem(exit_value, grid)
    result = maxmin_reach_avoid(operator, target, np.ones(grid.shape, bool), 1, dtype=np.float64)
    flat = states.reshape(-1, 2)
    mean = flat + DRIFT
    std = std_at(flat)
    p_box = cdf_box(box[0][0], box[0][1], mean[:, 0], std[:, 0]) * cdf_box(
        box[1][0], box[1][1], mean[:, 1], std[:, 1]
    )
    domain = [(axis.lo - axis.spacing / 2, axis.hi + axis.spacing / 2) for axis in grid.axes]
    p_stay = cdf_box(*domain[0], mean[:, 0], std[:, 0]) * cdf_box(
        *domain[1], mean[:, 1], std[:, 1]
    )
    expected = np.where(target.ravel(), 1.0, p_box + exit_value * (1.0 - p_stay)).reshape(
        grid.shape
    )
    np.testing.assert_allclose(result.values[1], expected, atol=1e-6)  # float32 storage
    assert np.abs(result.values[1] - expected).max() < 1e-6


def test_rows_sum_to_one_with_the_exit_state(small_grid):
    operator = box_problem(0.0, small_grid)
    np.testing.assert_allclose(np.asarray(operator.matrix.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    exits = operator.exit_probability().ravel()
    assert exits.max() > 0.1 and exits.min() < 1e-3  # edge nodes leak, the centre hardly


def test_exit_value_brackets_the_value(small_grid):
    grid = small_grid
    states = grid.states()
    target = np.hypot(states[..., 0], states[..., 1]) < 0.25
    values = []
    for exit_value in (0.0, 0.5, 1.0):
        operator = box_problem(exit_value, grid, Integration.LINEAR)
        values.append(
            maxmin_reach_avoid(
                operator, target, np.ones(grid.shape, bool), 6, dtype=np.float64
            ).values[-1]
        )
    assert np.all(values[0] <= values[1] + 1e-7) and np.all(values[1] <= values[2] + 1e-7)
    assert (values[2] - values[0]).max() > 0.3  # the convention matters near the boundary ...
    centre = tuple(np.array(grid.shape) // 2)
    # ... less in the middle
    assert values[2][centre] - values[0][centre] < (values[2] - values[0]).max()


def hat_expectation(node: float, spacing: float, mean: float, std: float) -> float:
    """E[hat((X - node) / spacing)], X ~ N(mean, std^2), by quadrature."""
    density = stats.norm(mean, std).pdf
    left, _ = integrate.quad(
        lambda x: (x - node + spacing) / spacing * density(x),
        node - spacing,
        node,
        epsabs=1e-13,
        epsrel=1e-12,
    )
    right, _ = integrate.quad(
        lambda x: (node + spacing - x) / spacing * density(x),
        node,
        node + spacing,
        epsabs=1e-13,
        epsrel=1e-12,
    )
    return left + right


@pytest.mark.parametrize("u, scale", [(3.3, 0.34), (7.5, 1.2), (5.0, 0.05), (4.71, 2.5)])
def test_linear_weights_are_hat_function_expectations(u, scale):
    width = 2 * int(np.ceil(9 * scale)) + 4
    window = axis_window(np.array([u]), np.array([scale]), width, Integration.LINEAR)
    nodes = window.start[0] + np.arange(width)
    expected = np.array([hat_expectation(n, 1.0, u, scale) for n in nodes])
    # Interior nodes: the hat expectation; the two end nodes also hold the lumped tails (tiny
    # here).
    np.testing.assert_allclose(window.weights[0][1:-1], expected[1:-1], atol=1e-10)
    assert abs(window.weights[0].sum() - 1.0) < 1e-12
    assert window.tail[0] < 1e-12


def test_linear_weights_keep_the_mean():
    u = np.linspace(2.0, 3.0, 11)
    window = axis_window(u, np.full(u.shape, 0.2), 6, Integration.LINEAR)
    nodes = window.start[:, None] + np.arange(6)
    np.testing.assert_allclose((window.weights * nodes).sum(axis=1), u, atol=1e-9)


def test_cell_weights_are_cdf_differences_and_tails_are_lumped():
    u, scale, width = 4.3, 0.8, 3
    window = axis_window(np.array([u]), np.array([scale]), width, Integration.CELL)
    start = window.start[0]
    assert start == 3  # cells 3, 4, 5 around the mean
    edges = start - 0.5 + np.arange(width + 1)
    cdf = stats.norm.cdf((edges - u) / scale)
    np.testing.assert_allclose(window.weights[0][1:-1], np.diff(cdf)[1:-1], atol=1e-14)
    # everything below edge 1
    np.testing.assert_allclose(window.weights[0][0], cdf[1], atol=1e-14)
    # everything above
    np.testing.assert_allclose(window.weights[0][-1], 1.0 - cdf[-2], atol=1e-14)
    np.testing.assert_allclose(window.tail[0], cdf[0] + 1.0 - cdf[-1], atol=1e-14)
    # Documented bound: the mean is at least (width - 1) / 2 cells from the window's edges.
    assert window.tail[0] <= 2 * stats.norm.sf((width - 1) / 2 / scale) + 1e-15


def test_uniform_noise_weights_are_overlap_lengths():
    u, half, width = 10.25, 3.0, 9
    window = axis_window(np.array([u]), np.array([half]), width, Integration.CELL, Noise.UNIFORM)
    edges = window.start[0] - 0.5 + np.arange(width + 1)
    overlap = np.clip(
        np.minimum(edges[1:], u + half) - np.maximum(edges[:-1], u - half), 0.0, None
    ) / (2 * half)
    np.testing.assert_allclose(window.weights[0], overlap, atol=1e-14)


def test_noise_free_limit():
    u = np.array([2.3, 5.5, 7.0])
    cell = axis_window(u, np.zeros(3), 3, Integration.CELL)
    np.testing.assert_array_equal(cell.weights, np.array([[0, 1, 0]] * 3, dtype=float))
    # the cell containing the point (half up)
    np.testing.assert_array_equal(cell.start + 1, [2, 6, 7])
    linear = axis_window(u, np.zeros(3), 4, Integration.LINEAR)
    nodes = linear.start[:, None] + np.arange(4)
    np.testing.assert_allclose((linear.weights * nodes).sum(axis=1), u, atol=1e-12)
    assert np.all((linear.weights > 0).sum(axis=1) <= 2)


@pytest.mark.parametrize("integration", list(Integration))
def test_circulant_heading_kernel(integration):
    axis = Axis(0.0, 2 * np.pi, 65, periodic=True)
    shift, std = 0.1, 0.026
    kernel = circulant(axis, shift, std, integration)
    np.testing.assert_allclose(kernel.sum(axis=1), 1.0, atol=1e-12)
    # The kernel is the same for every row up to the rotation.
    np.testing.assert_allclose(np.roll(kernel[0], 7), kernel[7], atol=1e-14)
    offsets = (np.arange(65) + 32) % 65 - 32  # node offsets in (-33, 32]
    mean = (kernel[0] * offsets).sum()
    if integration is Integration.LINEAR:
        assert mean == pytest.approx(shift / axis.spacing, abs=1e-9)
    else:  # the cells' CDF differences from the node: the mean of the rounded position
        edges = np.arange(-32, 33) - 0.5
        cdf = stats.norm.cdf(
            (np.append(edges, 32.5) - shift / axis.spacing) / (std / axis.spacing)
        )
        np.testing.assert_allclose(kernel[0][offsets.argsort()], np.diff(cdf), atol=1e-12)
