"""Transition kernels integrated over the grid, and the operators that apply them.

Every kernel here is a product of independent one-dimensional kernels, one per axis
(thesis section 3.2: the continuous kernel ``tau_v`` of a Gaussian or uniform additive
noise with diagonal covariance, times the mode kernel ``tau_q``). Along one axis, the
next coordinate is ``X' ~ mean + noise`` and the weight it gives node ``i`` is the
integral of the noise density against the basis function of node ``i`` -- never a point
density:

* ``Integration.CELL``: the basis is the indicator of the node's cell
  ``[x_i - h/2, x_i + h/2)``, so the weight is a difference of the noise CDF at two cell
  edges (thesis remark (d) after Theorem 3.1: "integration of tau over the grid volume").
  Values are piecewise constant.
* ``Integration.LINEAR``: the basis is the hat function of linear interpolation, so the
  weight is a second difference of the partial expectation ``G(t) = E[(X' - t)^+]``
  (for a Gaussian ``G = s phi(z) + (m - t) Phi(z)``, ``z = (m - t) / s``). Values are
  multilinear. This keeps the mean of a sub-cell step exact: a heading step of
  0.1 rad on a 2 pi / 65 = 0.0967 rad grid moves the mass 1.034 nodes on average, where
  ``CELL`` with a noise narrower than a cell would round it to one node.

Truncation (documented, measured): each axis uses a window of ``width`` consecutive nodes
centred on the mean, ``start = round(u - (width - 1) / 2)`` in node coordinates ``u``.
The probability beyond the window is not dropped: it is lumped onto the window's end
nodes (the first CDF is taken as 0 and the last as 1; for ``LINEAR`` the end basis
functions are ramps extended to infinity), so every row sums to one exactly. The mean
is then at least ``(width - 2) / 2`` nodes (``LINEAR``) or ``(width - 1) / 2`` cells
(``CELL``) inside the window's ends, so at most ``2 Phi(-that / std)`` is lumped; the
lumped mass per row is returned as ``AxisWindow.tail`` and its maximum is recorded in
every table. :func:`window_width` sizes a window from the noise and the cell so that the
worst case of that lumped mass (:func:`worst_case_tail`) stays below a bound, and
:func:`check_tail_mass` refuses a kernel whose measured per-step tail exceeds it
(:data:`MAX_TAIL_MASS` = 1e-4 by default; :class:`KernelTruncationError`): mass piled on a
window's edge nodes moves the value as if the noise were narrower. Periodic axes in
:func:`circulant` use a window of one full period, so nothing is truncated there (the
mass beyond half a period either side, negligible for headings with std << pi, is lumped
likewise).

Out-of-domain convention (documented, tested): probability that lands outside a
bounded axis -- on a node index < 0 or >= n -- goes to one absorbing *exit* state whose
value is fixed, ``exit_value``: in every operator the last column of a matrix (index
``grid.size``) is the exit state, and the expectation adds ``P(exit) * exit_value``. A
reach-avoid problem whose domain is its safe set uses ``exit_value = 0`` (leaving is
failure, exactly); the conflict table uses 0 too (leaving the window of relative states
counts as conflict-free from then on) and records it. Because every operator is
monotone in ``exit_value``, tables built with 0 and with 1 bracket the value of the
unbounded problem on the same grid.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.special import ndtr

from .grid import Axis, Grid

_SQRT_2PI = np.sqrt(2.0 * np.pi)

#: Default bound on the probability a kernel may lump onto its windows' end nodes per step
#: (summed over the axes of one transition).
MAX_TAIL_MASS = 1e-4


class KernelTruncationError(ValueError):
    """A kernel window lumps more probability per step than the table's bound allows."""


class Integration(str, enum.Enum):
    """How a kernel is integrated against the grid (module docstring)."""

    CELL = "cell"
    LINEAR = "linear"


class Noise(str, enum.Enum):
    """One-dimensional additive noise families.

    ``GAUSSIAN``: ``N(0, scale^2)``. ``UNIFORM``: ``U(-scale, +scale)`` (Example 3.1).
    A scale of 0 is the noise-free (deterministic) limit for either.
    """

    GAUSSIAN = "gaussian"
    UNIFORM = "uniform"


def _cdf(noise: Noise, edge: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """P(mean + noise < edge), elementwise (broadcast); a zero scale gives 1[mean < edge]."""
    scale = np.asarray(scale, dtype=float)
    positive = scale > 0
    all_positive = bool(np.all(positive))
    safe_scale = scale if all_positive else np.where(positive, scale, 1.0)
    if noise is Noise.GAUSSIAN:
        smooth = ndtr((edge - mean) / safe_scale)
    else:
        smooth = np.clip((edge - mean + safe_scale) / (2.0 * safe_scale), 0.0, 1.0)
    return smooth if all_positive else np.where(positive, smooth, (mean < edge).astype(float))


def _partial_expectation(
    noise: Noise, t: np.ndarray, mean: np.ndarray, scale: np.ndarray
) -> np.ndarray:
    """G(t) = E[(mean + noise - t)^+], elementwise (broadcast)."""
    scale = np.asarray(scale, dtype=float)
    positive = scale > 0
    all_positive = bool(np.all(positive))
    safe_scale = scale if all_positive else np.where(positive, scale, 1.0)
    gap = mean - t
    if noise is Noise.GAUSSIAN:
        z = gap / safe_scale
        smooth = safe_scale * np.exp(-0.5 * z * z) * (1.0 / _SQRT_2PI) + gap * ndtr(z)
    else:
        inside = np.clip(gap + safe_scale, 0.0, 2.0 * safe_scale)
        smooth = np.where(gap >= safe_scale, gap, inside * inside / (4.0 * safe_scale))
    return smooth if all_positive else np.where(positive, smooth, np.maximum(gap, 0.0))


@dataclass(frozen=True)
class AxisWindow:
    """Weights of a one-dimensional kernel on a window of consecutive nodes.

    Attributes:
        start: first node index of each window, integer array of shape S (may be < 0 or
            run past the last node: those nodes are outside the domain, or wrap on a
            periodic axis).
        weights: shape S + (width,), non-negative, each window sums to 1.
        tail: probability lumped onto the window's ends, shape S (0 where nothing was).
    """

    start: np.ndarray
    weights: np.ndarray
    tail: np.ndarray

    @property
    def width(self) -> int:
        return int(self.weights.shape[-1])


def window_start(u: np.ndarray, width: int) -> np.ndarray:
    """First node of the ``width``-node window centred on node coordinate ``u``."""
    return np.floor(np.asarray(u, dtype=float) - (width - 1) / 2.0 + 0.5).astype(np.int64)


def axis_window(
    u: np.ndarray,
    scale: np.ndarray | float,
    width: int,
    integration: Integration = Integration.LINEAR,
    noise: Noise = Noise.GAUSSIAN,
) -> AxisWindow:
    """Kernel weights along one axis, in node coordinates.

    Args:
        u: mean of the next coordinate in node units (``(mean - lo) / h``), shape S.
        scale: noise standard deviation (Gaussian) or half-width (uniform) in node units,
            broadcastable to S; 0 means noise-free.
        width: number of nodes in the window, >= 1.
        integration: ``CELL`` or ``LINEAR`` (module docstring).
        noise: the noise family.

    Returns:
        The window; ``weights[..., t]`` belongs to node ``start + t``.
    """
    if width < 1:
        raise ValueError(f"kernel window width must be >= 1, got {width}")
    integration = Integration(integration)
    noise = Noise(noise)
    u = np.asarray(u, dtype=float)
    scale = np.broadcast_to(np.asarray(scale, dtype=float), u.shape)
    start = window_start(u, width)
    offsets = np.arange(width, dtype=float)
    mean = u[..., None]
    s = scale[..., None]
    if width == 1:
        weights = np.ones(u.shape + (1,))
        lo_edge, hi_edge = start - 0.5, start + 0.5
        if integration is Integration.LINEAR:
            lo_edge, hi_edge = start.astype(float), start.astype(float)
        tail = _cdf(noise, lo_edge, u, scale) + 1.0 - _cdf(noise, hi_edge, u, scale)
        return AxisWindow(start, weights, np.clip(tail, 0.0, 1.0))
    if integration is Integration.CELL:
        edges = start[..., None] - 0.5 + np.arange(width + 1, dtype=float)
        cdf = _cdf(noise, edges, mean, s)
        tail = cdf[..., 0] + 1.0 - cdf[..., -1]
        cdf[..., 0] = 0.0
        cdf[..., -1] = 1.0
        weights = np.diff(cdf, axis=-1)
    else:
        nodes = start[..., None] + offsets
        g = _partial_expectation(noise, nodes, mean, s)
        weights = np.empty(u.shape + (width,))
        weights[..., 0] = 1.0 - g[..., 0] + g[..., 1]
        weights[..., -1] = g[..., -2] - g[..., -1]
        if width > 2:
            weights[..., 1:-1] = g[..., :-2] - 2.0 * g[..., 1:-1] + g[..., 2:]
        tail = _cdf(noise, nodes[..., 0], u, scale) + 1.0 - _cdf(noise, nodes[..., -1], u, scale)
    weights = np.clip(weights, 0.0, None)
    return AxisWindow(start, weights, np.clip(tail, 0.0, 1.0))


def worst_case_tail(
    width: int, std_cells: float, integration: Integration = Integration.LINEAR
) -> float:
    """Largest Gaussian probability a ``width``-node window lumps, over every mean position.

    With ``start = round(u - (width - 1) / 2)`` the mean lies between ``L`` and ``L + 1``
    nodes from the window's lower end and ``span - L`` from its upper one, where
    ``span = width`` and ``L = (width - 1) / 2`` cells for ``CELL`` (the ends are cell
    edges) and ``span = width - 1``, ``L = (width - 2) / 2`` for ``LINEAR`` (the ends are
    the end nodes). The lumped mass ``Phi(-l / s) + Phi(-(span - l) / s)`` is largest at
    ``l = L``.

    Args:
        width: nodes in the window (>= 1).
        std_cells: noise standard deviation in node units (>= 0).
        integration: the scheme.

    Returns:
        The bound, in [0, 1].
    """
    if std_cells <= 0.0:
        return 0.0
    integration = Integration(integration)
    span = float(width) if integration is Integration.CELL else float(width - 1)
    near = 0.5 * (width - 1) if integration is Integration.CELL else 0.5 * (width - 2)
    if near <= 0.0:
        return 1.0
    return float(ndtr(-near / std_cells) + ndtr(-(span - near) / std_cells))


def window_width(
    std_cells: float,
    integration: Integration = Integration.LINEAR,
    tail_bound: float = MAX_TAIL_MASS,
    minimum: int = 3,
) -> int:
    """The smallest window (>= ``minimum`` nodes) whose :func:`worst_case_tail` is <= the bound.

    For ``CELL`` and a bound near 1e-4 this is close to ``2 ceil(4 s) + 1`` nodes for a
    per-axis std ``s`` [cells] (4 standard deviations either side of the mean).

    Args:
        std_cells: the largest per-axis noise std of any row, in node units.
        integration: the scheme.
        tail_bound: per-axis bound on the lumped mass per step.
        minimum: fewest nodes (3 keeps a sub-cell mean away from the window's ends).
    """
    if not 0.0 < tail_bound < 1.0:
        raise ValueError(f"tail_bound must lie in (0, 1), got {tail_bound}")
    width = max(int(minimum), 1)
    while worst_case_tail(width, std_cells, integration) > tail_bound:
        width += 1
    return width


def check_tail_mass(tail: float, bound: float, what: str) -> None:
    """Raise :class:`KernelTruncationError` if the measured per-step tail exceeds ``bound``.

    Args:
        tail: largest probability lumped per step by any row of the kernel.
        bound: the table's ``max_tail_mass``.
        what: the kernel and its window, for the message.
    """
    if tail > bound:
        raise KernelTruncationError(
            f"{what}: the kernel window lumps {tail:.3g} of the probability per step onto its "
            f"end nodes, above the bound {bound:.3g}; widen the window (window=0 sizes it from "
            "the noise and the cell) or raise max_tail_mass"
        )


def categorical_window(probabilities: np.ndarray) -> AxisWindow:
    """A window over every node of a discrete (mode) axis.

    Args:
        probabilities: shape S + (n_modes,), rows summing to 1 (the mode kernel tau_q).
    """
    probabilities = np.asarray(probabilities, dtype=float)
    shape = probabilities.shape[:-1]
    return AxisWindow(np.zeros(shape, dtype=np.int64), probabilities, np.zeros(shape))


def identity_window(index: np.ndarray) -> AxisWindow:
    """All mass on one node per row (an axis the kernel does not move)."""
    index = np.asarray(index, dtype=np.int64)
    return AxisWindow(index, np.ones(index.shape + (1,)), np.zeros(index.shape))


def window_indices(axis: Axis, window: AxisWindow) -> tuple[np.ndarray, np.ndarray]:
    """Node indices of a window and whether each lies inside the domain.

    Returns:
        (index, inside), both of shape S + (width,); periodic axes wrap (always inside).
    """
    index = window.start[..., None] + np.arange(window.width)
    if axis.periodic:
        return np.mod(index, axis.n), np.ones(index.shape, dtype=bool)
    inside = (index >= 0) & (index < axis.n)
    return index, inside


def product_csr(
    grid: Grid, windows: Sequence[AxisWindow], dtype: npt.DTypeLike = np.float32
) -> sp.csr_matrix:
    """Sparse transition matrix of a product kernel, with the exit state as last column.

    Row ``r`` (``windows[d].start`` of shape ``(m,)``: one row per state the windows were
    computed for, usually every state in flat C order) holds the outer product of the
    per-axis window weights over the in-domain nodes,
    plus one entry in column ``grid.size`` (the exit state) holding
    ``1 - prod_d P(axis d stays in the domain)``, the probability that any coordinate
    leaves a bounded axis. Out-of-domain combinations are stored as zeros on a clamped
    column so that every row has the same number of entries; when more than a quarter of
    the entries are exact zeros (the noise-free limit) they are compressed away.

    Args:
        grid: the grid whose states are the rows and columns.
        windows: one window per axis, all with the same ``start.shape == (m,)``.
        dtype: float type of the stored probabilities.

    Returns:
        CSR matrix of shape (m, grid.size + 1).
    """
    if len(windows) != grid.ndim:
        raise ValueError(f"need one window per axis ({grid.ndim}), got {len(windows)}")
    n_rows = int(windows[0].start.shape[0])
    n_columns = grid.size
    index_type = (
        np.int32
        if max(n_rows * int(np.prod([w.width for w in windows]) + 1), n_columns + 1)
        < np.iinfo(np.int32).max
        else np.int64
    )
    strides = np.cumprod((grid.shape[1:] + (1,))[::-1])[::-1]
    weights = np.ones((n_rows, 1), dtype=dtype)
    columns = np.zeros((n_rows, 1), dtype=index_type)
    stays = np.ones(n_rows)
    for dim, (axis, window) in enumerate(zip(grid.axes, windows)):
        if window.start.shape != (n_rows,):
            raise ValueError(
                f"window of axis {dim} has shape {window.start.shape}, expected ({n_rows},)"
            )
        index, inside = window_indices(axis, window)
        axis_weights = window.weights
        if not np.all(inside):
            axis_weights = np.where(inside, axis_weights, 0.0)
            index = np.clip(index, 0, axis.n - 1)
            stays = stays * axis_weights.sum(axis=1)
        axis_weights = axis_weights.astype(dtype)
        index = (index * strides[dim]).astype(index_type)
        if window.width == 1:
            weights = weights * axis_weights
            columns = columns + index
            continue
        weights = (weights[:, :, None] * axis_weights[:, None, :]).reshape(n_rows, -1)
        columns = (columns[:, :, None] + index[:, None, :]).reshape(n_rows, -1)
    exit_weight = np.clip(1.0 - stays, 0.0, 1.0).astype(dtype)
    weights = np.concatenate([weights, exit_weight[:, None]], axis=1)
    columns = np.concatenate([columns, np.full((n_rows, 1), n_columns, dtype=index_type)], axis=1)
    per_row = weights.shape[1]
    if np.count_nonzero(weights) < 0.75 * weights.size:
        nonzero = weights != 0
        counts = nonzero.sum(axis=1)
        indptr = np.zeros(n_rows + 1, dtype=index_type)
        np.cumsum(counts, out=indptr[1:])
        return sp.csr_matrix(
            (weights[nonzero], columns[nonzero], indptr), shape=(n_rows, n_columns + 1)
        )
    indptr = np.arange(0, n_rows * per_row + 1, per_row, dtype=index_type)
    return sp.csr_matrix((weights.ravel(), columns.ravel(), indptr), shape=(n_rows, n_columns + 1))


def circulant(
    axis: Axis,
    shift: float,
    scale: float,
    integration: Integration = Integration.LINEAR,
    noise: Noise = Noise.GAUSSIAN,
) -> np.ndarray:
    """Dense kernel of a periodic axis under a constant shift plus noise.

    ``P[k, k'] = P(next node k' | current node k)`` for the next coordinate
    ``x_k + shift + noise``; the window spans one full period, so nothing is truncated.

    Args:
        axis: a periodic axis.
        shift: mean displacement [axis unit].
        scale: noise std (Gaussian) or half-width (uniform) [axis unit].

    Returns:
        Shape (n, n), float64, rows summing to 1.
    """
    if not axis.periodic:
        raise ValueError(f"circulant kernels need a periodic axis, {axis.name!r} is not")
    n = axis.n
    u = np.arange(n, dtype=float) + shift / axis.spacing
    window = axis_window(u, np.full(n, scale / axis.spacing), n, integration, noise)
    matrix = np.zeros((n, n))
    index = np.mod(window.start[:, None] + np.arange(n), n)
    np.add.at(matrix, (np.repeat(np.arange(n), n), index.ravel()), window.weights.ravel())
    return matrix


def circulant_tail(
    axis: Axis,
    shift: float,
    scale: float,
    integration: Integration = Integration.LINEAR,
    noise: Noise = Noise.GAUSSIAN,
) -> float:
    """Largest probability a :func:`circulant` kernel lumps (beyond half a period)."""
    n = axis.n
    u = np.arange(n, dtype=float) + shift / axis.spacing
    return float(
        axis_window(u, np.full(n, scale / axis.spacing), n, integration, noise).tail.max()
    )


class TransitionOperator(Protocol):
    """What :mod:`atm_reach.dp` needs from a discretised game.

    ``expectations(values, exit_value=None)`` returns ``H(x, a, d, J)`` of Eq. 3.6 for
    every node ``x``, control index ``a`` and adversary index ``d``: shape ``(n_control,
    n_disturbance, *grid.shape)``, where ``J`` is ``values`` on the nodes and the exit
    state's value (``exit_value``, by default the operator's) outside.
    """

    grid: Grid
    n_control: int
    n_disturbance: int
    exit_value: float

    def expectations(self, values: np.ndarray, exit_value: float | None = None) -> np.ndarray: ...

    def diagnostics(self) -> dict: ...


class MatrixOperator:
    """A transition operator stored as one sparse matrix per action pair.

    The matrices are stacked into one CSR of shape ``(nA * nD * S, S + 1)`` so that one
    sparse product evaluates every action pair.

    Args:
        grid: the state grid (S = grid.size nodes).
        matrices: nested list ``[a][d]`` of CSR matrices of shape (S, S + 1).
        exit_value: value of the exit state.
        dtype: float type of the value iteration (float64 for tolerances near 1e-8).
        tail_mass: largest probability lumped by window truncation (for the record).
    """

    def __init__(
        self,
        grid: Grid,
        matrices: Sequence[Sequence[sp.csr_matrix]],
        exit_value: float,
        dtype: npt.DTypeLike = np.float64,
        tail_mass: float = 0.0,
    ) -> None:
        self.grid = grid
        self.n_control = len(matrices)
        self.n_disturbance = len(matrices[0])
        self.exit_value = float(exit_value)
        self.dtype = np.dtype(dtype)
        blocks = [m.astype(self.dtype) for row in matrices for m in row]
        self.matrix = sp.vstack(blocks, format="csr")
        self._tail_mass = float(tail_mass)
        self._buffer = np.empty(grid.size + 1, dtype=self.dtype)

    def expectations(self, values: np.ndarray, exit_value: float | None = None) -> np.ndarray:
        """``H`` of Eq. 3.6 for every node and action pair, shape (nA, nD, *grid.shape)."""
        self._buffer[:-1] = np.asarray(values).ravel()
        self._buffer[-1] = self.exit_value if exit_value is None else exit_value
        result = self.matrix @ self._buffer
        return result.reshape((self.n_control, self.n_disturbance) + self.grid.shape)

    def exit_probability(self) -> np.ndarray:
        """P(leaving the domain in one step), shape (nA, nD, *grid.shape)."""
        probability = np.asarray(self.matrix[:, -1].todense()).ravel()
        return probability.reshape((self.n_control, self.n_disturbance) + self.grid.shape)

    def diagnostics(self) -> dict:
        return {
            "operator": "matrix",
            "nnz": int(self.matrix.nnz),
            "dtype": self.dtype.name,
            "max_tail_mass_per_step": self._tail_mass,
        }
