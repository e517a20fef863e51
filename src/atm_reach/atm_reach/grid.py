"""Rectangular state grids with periodic and discrete (mode) dimensions.

A grid is a product of axes. Every axis carries ``n`` nodes:

* a bounded continuous axis has nodes ``linspace(lo, hi, n)`` (both bounds are nodes);
* a periodic axis (a heading) has nodes ``lo + i (hi - lo) / n``, ``i = 0..n-1``, and
  ``hi`` is identified with ``lo``;
* a discrete axis (the mode ``q`` of a hybrid state) has nodes ``0..n-1``; it is never
  interpolated.

The value functions of :mod:`atm_reach.dp` live on the nodes. How a value at a node is
extended to the continuum depends on the integration scheme of the kernel
(:class:`atm_reach.kernels.Integration`): piecewise constant over the cell around each
node (``CELL``) or multilinear between nodes (``LINEAR``). The computational domain of a
bounded axis is ``[lo - h/2, hi + h/2]`` for ``CELL`` and ``[lo, hi]`` for ``LINEAR``
(``h`` the node spacing); :meth:`Grid.in_domain` takes the half-cell margin as argument.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Axis:
    """One dimension of a grid.

    Attributes:
        lo: first node [unit of the axis].
        hi: last node (bounded axis), or the period end identified with ``lo`` (periodic).
        n: number of nodes, >= 2 (>= 1 for a discrete axis).
        periodic: the axis wraps around (``hi`` == ``lo``).
        discrete: the axis enumerates modes 0..n-1 (``lo`` = 0, ``hi`` = n - 1).
        name: what the coordinate is, e.g. ``"x1"`` or ``"heading"``.
        unit: its unit, e.g. ``"m"`` or ``"rad"``.
    """

    lo: float
    hi: float
    n: int
    periodic: bool = False
    discrete: bool = False
    name: str = ""
    unit: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "lo", float(self.lo))
        object.__setattr__(self, "hi", float(self.hi))
        object.__setattr__(self, "n", int(self.n))
        if not (np.isfinite(self.lo) and np.isfinite(self.hi)):
            raise ValueError(f"axis {self.name!r}: bounds must be finite")
        if self.discrete:
            if self.periodic:
                raise ValueError(f"axis {self.name!r}: a discrete axis cannot be periodic")
            if self.n < 1 or self.lo != 0.0 or self.hi != float(self.n - 1):
                raise ValueError(
                    f"discrete axis {self.name!r} must have lo = 0, hi = n - 1, n >= 1"
                )
            return
        if self.n < 2:
            raise ValueError(f"axis {self.name!r}: needs at least 2 nodes, got {self.n}")
        if not self.hi > self.lo:
            raise ValueError(f"axis {self.name!r}: hi must exceed lo, got [{self.lo}, {self.hi}]")

    @classmethod
    def modes(cls, n: int, name: str = "mode") -> Axis:
        """A discrete axis of ``n`` modes."""
        return cls(0.0, float(n - 1), n, discrete=True, name=name, unit="")

    @property
    def spacing(self) -> float:
        """Distance between neighbouring nodes [unit]."""
        if self.discrete:
            return 1.0
        return (self.hi - self.lo) / (self.n if self.periodic else self.n - 1)

    @property
    def period(self) -> float:
        """Length of one period [unit] (periodic axes only)."""
        if not self.periodic:
            raise ValueError(f"axis {self.name!r} is not periodic")
        return self.hi - self.lo

    @property
    def points(self) -> np.ndarray:
        """Node coordinates, shape (n,) [unit]."""
        return self.lo + self.spacing * np.arange(self.n, dtype=float)

    def coordinate(self, values: np.ndarray) -> np.ndarray:
        """Continuous node coordinate ``u = (x - lo) / h``, wrapped into [0, n) on a periodic axis.

        Args:
            values: coordinates, any shape [unit].

        Returns:
            Same shape, float64: node ``i`` sits at ``u = i``.
        """
        u = (np.asarray(values, dtype=float) - self.lo) / self.spacing
        if self.periodic:
            u = np.mod(u, float(self.n))
            # mod can return n itself for tiny negative inputs.
            u = np.where(u >= self.n, 0.0, u)
        return u

    def to_dict(self) -> dict[str, Any]:
        return {
            "lo": self.lo,
            "hi": self.hi,
            "n": self.n,
            "periodic": self.periodic,
            "discrete": self.discrete,
            "name": self.name,
            "unit": self.unit,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Axis:
        return cls(
            float(data["lo"]),
            float(data["hi"]),
            int(data["n"]),
            bool(data["periodic"]),
            bool(data["discrete"]),
            str(data["name"]),
            str(data["unit"]),
        )


@dataclass(frozen=True)
class Grid:
    """A product grid; arrays on it have shape ``grid.shape`` (C order, first axis slowest).

    Attributes:
        axes: one :class:`Axis` per state dimension.
    """

    axes: tuple[Axis, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", tuple(self.axes))
        if not self.axes:
            raise ValueError("a grid needs at least one axis")

    @classmethod
    def from_bounds(
        cls,
        lo: Sequence[float],
        hi: Sequence[float],
        shape: Sequence[int],
        periodic_dims: Sequence[int] = (),
        names: Sequence[str] | None = None,
        units: Sequence[str] | None = None,
    ) -> Grid:
        """A grid of continuous axes (cf. hj_reachability's
        ``Grid.from_lattice_parameters_and_boundary_conditions``).

        Args:
            lo, hi: per-axis bounds; on a periodic axis ``hi`` is the period end.
            shape: nodes per axis.
            periodic_dims: indices of the periodic axes.
            names, units: optional labels.
        """
        ndim = len(shape)
        names = list(names) if names is not None else [f"x{i + 1}" for i in range(ndim)]
        units = list(units) if units is not None else [""] * ndim
        return cls(
            tuple(
                Axis(
                    lo[i],
                    hi[i],
                    shape[i],
                    periodic=i in periodic_dims,
                    name=names[i],
                    unit=units[i],
                )
                for i in range(ndim)
            )
        )

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(axis.n for axis in self.axes)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def spacings(self) -> np.ndarray:
        """Node spacing per axis, shape (ndim,)."""
        return np.array([axis.spacing for axis in self.axes])

    def points(self, dim: int) -> np.ndarray:
        """Node coordinates of axis ``dim``, shape (n_dim,)."""
        return self.axes[dim].points

    def states(self) -> np.ndarray:
        """Every node as a state vector, shape (*shape, ndim) [axis units]."""
        mesh = np.meshgrid(*[axis.points for axis in self.axes], indexing="ij")
        return np.stack(mesh, axis=-1)

    def in_domain(
        self, states: np.ndarray, margin_cells: float | Sequence[float] = 0.0
    ) -> np.ndarray:
        """Whether states lie inside the computational domain.

        Periodic axes always contain a finite coordinate; a bounded axis contains
        ``[lo - margin h, hi + margin h]``; a discrete axis contains the integers 0..n-1.

        Args:
            states: shape (..., ndim).
            margin_cells: per axis (or one for all): 0.5 for the ``CELL`` scheme, 0 for ``LINEAR``.

        Returns:
            Boolean array of shape (...); False wherever a coordinate is not finite.
        """
        states = np.asarray(states, dtype=float)
        inside = np.all(np.isfinite(states), axis=-1)
        margins = np.broadcast_to(np.asarray(margin_cells, dtype=float), (self.ndim,))
        for dim, axis in enumerate(self.axes):
            x = states[..., dim]
            if axis.discrete:
                inside &= (x == np.round(x)) & (x >= 0) & (x <= axis.n - 1)
            elif not axis.periodic:
                margin = margins[dim] * axis.spacing
                inside &= (x >= axis.lo - margin - 1e-9 * axis.spacing) & (
                    x <= axis.hi + margin + 1e-9 * axis.spacing
                )
        return inside

    def nearest_index(self, states: np.ndarray) -> np.ndarray:
        """Index of the nearest node of each state (clamped into the grid).

        Args:
            states: shape (..., ndim); non-finite coordinates give index 0.

        Returns:
            Integer array of shape (..., ndim).
        """
        states = np.asarray(states, dtype=float)
        index = np.empty(states.shape, dtype=np.int64)
        for dim, axis in enumerate(self.axes):
            u = axis.coordinate(
                np.nan_to_num(states[..., dim], nan=axis.lo, posinf=axis.lo, neginf=axis.lo)
            )
            i = np.floor(u + 0.5).astype(np.int64)
            index[..., dim] = np.mod(i, axis.n) if axis.periodic else np.clip(i, 0, axis.n - 1)
        return index

    def flat_index(self, index: np.ndarray) -> np.ndarray:
        """Multi-index (..., ndim) -> flat C-order index (...)."""
        return np.ravel_multi_index(tuple(np.moveaxis(np.asarray(index), -1, 0)), self.shape)

    def interpolation_stencil(
        self, states: np.ndarray, linear: Sequence[bool] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flat node indices and weights of (multi)linear interpolation at states.

        Bounded axes clamp to the edge nodes, periodic axes wrap, discrete axes use the
        state's mode (no interpolation). Non-finite coordinates act as the axis's ``lo``.

        Args:
            states: shape (m, ndim).
            linear: per axis, interpolate linearly (True, default) or take the nearest
                node (False: the ``CELL`` scheme's piecewise-constant values).

        Returns:
            (index, weight), both of shape (m, 2**n_linear): flat C-order node indices
            and weights summing to 1 per row.
        """
        states = np.atleast_2d(np.asarray(states, dtype=float))
        m = states.shape[0]
        strides = np.cumprod((self.shape[1:] + (1,))[::-1])[::-1]
        index = np.zeros((m, 1), dtype=np.int64)
        weight = np.ones((m, 1))
        for dim, axis in enumerate(self.axes):
            x = np.nan_to_num(states[:, dim], nan=axis.lo, posinf=axis.lo, neginf=axis.lo)
            if axis.discrete:
                node = np.clip(np.round(x).astype(np.int64), 0, axis.n - 1)
                index = index + (node * strides[dim])[:, None]
                continue
            u = axis.coordinate(x)
            if not axis.periodic:
                u = np.clip(u, 0.0, axis.n - 1.0)
            if linear is not None and not linear[dim]:
                node = np.floor(u + 0.5).astype(np.int64)
                node = np.mod(node, axis.n) if axis.periodic else np.minimum(node, axis.n - 1)
                index = index + (node * strides[dim])[:, None]
                continue
            lower = np.minimum(np.floor(u).astype(np.int64), axis.n - 1)
            frac = u - lower
            upper = (
                np.mod(lower + 1, axis.n) if axis.periodic else np.minimum(lower + 1, axis.n - 1)
            )
            index = np.concatenate(
                [index + (lower * strides[dim])[:, None], index + (upper * strides[dim])[:, None]],
                axis=1,
            )
            weight = np.concatenate(
                [weight * (1.0 - frac)[:, None], weight * frac[:, None]], axis=1
            )
        return index, weight

    def interpolate(self, values: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Multilinear interpolation of node values at states (see :meth:`interpolation_stencil`).

        Args:
            values: shape (*lead, *grid.shape) for any leading shape.
            states: shape (m, ndim).

        Returns:
            Shape (*lead, m), float64.
        """
        values = np.asarray(values)
        lead = values.shape[: values.ndim - self.ndim]
        flat_values = values.reshape(lead + (self.size,))
        index, weight = self.interpolation_stencil(states)
        return np.sum(flat_values[..., index].astype(np.float64) * weight, axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {"axes": [axis.to_dict() for axis in self.axes]}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Grid:
        return cls(tuple(Axis.from_dict(axis) for axis in data["axes"]))
