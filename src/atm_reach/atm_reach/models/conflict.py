"""Pairwise aircraft conflict detection and resolution (thesis section 3.4, Eq. 3.29-3.30).

The state ``x = (x1, x2, x3)`` is the position [m] and heading [rad] of aircraft 2 (the
intruder, player 2) in the frame of aircraft 1 (the own ship, player 1): x1 along the own
heading, x2 to its left, x3 the intruder's heading relative to the own heading. With
turn rates ``a`` (own) and ``d`` (intruder) from ``{0, -a_bar, +a_bar}`` [rad/s]
(straight, right, left), Eq. 3.29:

    x1' = x1 + dt (-s1 + s2 cos x3 + a x2) + w1
    x2' = x2 + dt ( s2 sin x3 - a x1) + w2
    x3' = x3 + dt (d - a) + w3

Eq. 3.30: ``(w1, w2) ~ N(0, 2 s_w^2 (1 - h(|x|)) I)`` with ``h(r) = exp(-beta r)``, and
``w3 ~ N(0, s_h^2)``. The unsafe set is ``|(x1, x2)| < Rc``.

Noise readings (the thesis is ambiguous about both; the defaults match ``atm_sim``):

* ``sigma = 0.73`` is read as a per-axis wind-*velocity* standard deviation [km/min]
  held over one step, so ``s_w = dt sigma`` = 73 m
      (``atm_common.wind.relative_displacement_covariance``:
  ``2 (dt sigma)^2 (1 - h) I``). The other reading, ``sigma dB`` as a Brownian motion with
  ``sigma`` in km/sqrt(min), gives ``s_w = sigma sqrt(dt)`` = 231 m per step, 3.2x wider.
* ``sigma_a = 0.26`` is read as a turn-rate standard deviation [rad/min], so
  ``s_h = dt sigma_a`` = 0.026 rad per step. The other reading, ``w3 ~ N(0, sigma_a)``
  with 0.26 the per-step heading std, gives ``s_h`` = 0.26 rad, 10x wider. (The
  simulator draws that turn-rate noise for each aircraft independently, so its
  *relative* heading noise is sqrt(2) x 0.026; the table keeps the thesis's single w3.)

Model 1 (non-cooperative, Eq. 3.24): the own ship minimises the collision probability,
the intruder maximises it and sees the own ship's manoeuvre first. Model 2
(cooperative): both minimise it. The tables store the collision probability
``1 - p*(S)`` (Eq. 3.23).

Out of the domain: relative states that leave the grid count as conflict-free from then
on (``exit_value = 0``, see :mod:`atm_reach.kernels`). Behind the own ship (x1 < -7 km)
that is the physics -- an intruder of equal speed cannot close from behind while the own
ship does not turn towards it; abeam (|x2| > 10 km) and far ahead it is optimistic. The
other convention, ``exit_value = 1``, is a bound, but an uninformative one here: nearly
every relative trajectory leaves the window behind the own ship within 2.5 min.

Resolution: the wind displacement per step (<= 0.1 km) is a third of a 0.3 km cell, so on
the thesis's grid the values carry a discretisation error far larger than the noise's
effect near the conflict boundary (see the benchmark's grid-refinement study).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..dp import DPResult, complementary_reach
from ..grid import Axis, Grid
from ..kernels import (
    MAX_TAIL_MASS,
    Integration,
    axis_window,
    check_tail_mass,
    circulant,
    circulant_tail,
    identity_window,
    product_csr,
    window_width,
)

KM = 1000.0
MINUTE = 60.0

#: Readings of the thesis's sigma (wind) and sigma_a (turn noise); see the module docstring.
SIGMA_READINGS = ("held_velocity", "brownian")
SIGMA_A_READINGS = ("turn_rate_std", "per_step_heading_std")


@dataclass(frozen=True)
class ConflictParameters:
    """Every parameter of a pairwise conflict table (SI units).

    Attributes:
        time_step: dt [s] (thesis 0.1 min).
        horizon_steps: N (thesis 2.5 min / 0.1 min = 25).
        protected_radius: Rc [m] (thesis 5 km).
        own_speed, intruder_speed: s1, s2 [m/s] (thesis 5 km/min).
        turn_rate: a_bar [rad/s] (thesis 1 rad/min).
        wind_displacement_std: s_w [m], per-axis std of one aircraft's wind displacement
            over one step, the factor in Eq. 3.30 (73 m = 0.1 min x 0.73 km/min).
        correlation_decay: beta [1/m] (thesis 0.1 /km).
        heading_noise_std: s_h [rad], std of the relative-heading noise per step.
        x1_bounds, x2_bounds: first and last node [m] (thesis [-7, 20] km, [-10, 10] km).
        shape: nodes (n1, n2, n3); the heading axis is periodic on [0, 2 pi).
        cooperative: Model 2 (both minimise) instead of Model 1.
        exit_value: collision probability assigned to relative states leaving the grid.
        integration: kernel scheme of the position axes (``"cell"`` or ``"linear"``).
            ``"cell"`` by default: with the thesis's noise (std <= 0.34 of a cell) linear
            interpolation adds more numerical diffusion than the noise itself (measured:
            closed-loop Monte Carlo vs table, mean error 0.085 against 0.14).
        heading_integration: kernel scheme of the heading axis; ``"linear"`` so that the
            0.1 rad turn step (1.034 heading cells) keeps its exact mean.
        window: nodes per position axis in the kernel window; 0 (the default) sizes it
            from the noise and the cell when the kernel is built: the smallest width whose
            worst-case lumped Gaussian mass per axis is <= ``max_tail_mass / 3``
            (:func:`atm_reach.kernels.window_width`, at least 3 nodes for ``"cell"``, 4 for
            ``"linear"``), with the largest relative std of any row, ``s_w sqrt(2 (1 -
            exp(-beta r_max)))``. On the thesis's grid that is 5 nodes (std <= 0.34 cell);
            at 2x refinement 7; for the Brownian reading of sigma 11 at 1x. A fixed window
            would pile the tail onto the edge nodes as the cells shrink.
        max_tail_mass: the largest probability the kernel may lump onto its windows' end
            nodes per step (position plus heading axes); a kernel above it is refused with
            :class:`atm_reach.kernels.KernelTruncationError` (default 1e-4).
        sigma_reading, sigma_a_reading: how the thesis's sigma and sigma_a were read
            (labels for the record; the model uses ``wind_displacement_std`` and
            ``heading_noise_std``).
    """

    time_step: float = 0.1 * MINUTE
    horizon_steps: int = 25
    protected_radius: float = 5.0 * KM
    own_speed: float = 5.0 * KM / MINUTE
    intruder_speed: float = 5.0 * KM / MINUTE
    turn_rate: float = 1.0 / MINUTE
    wind_displacement_std: float = 0.1 * 0.73 * KM
    correlation_decay: float = 0.1 / KM
    heading_noise_std: float = 0.1 * 0.26
    x1_bounds: tuple[float, float] = (-7.0 * KM, 20.0 * KM)
    x2_bounds: tuple[float, float] = (-10.0 * KM, 10.0 * KM)
    shape: tuple[int, int, int] = (90, 67, 65)
    cooperative: bool = False
    exit_value: float = 0.0
    integration: str = "cell"
    heading_integration: str = "linear"
    window: int = 0
    max_tail_mass: float = MAX_TAIL_MASS
    sigma_reading: str = "held_velocity"
    sigma_a_reading: str = "turn_rate_std"

    def __post_init__(self) -> None:
        object.__setattr__(self, "x1_bounds", tuple(float(v) for v in self.x1_bounds))
        object.__setattr__(self, "x2_bounds", tuple(float(v) for v in self.x2_bounds))
        object.__setattr__(self, "shape", tuple(int(v) for v in self.shape))
        Integration(self.integration)
        Integration(self.heading_integration)
        if self.time_step <= 0 or self.horizon_steps < 0 or self.protected_radius <= 0:
            raise ValueError("time_step and protected_radius must be positive, horizon_steps >= 0")
        if (
            self.wind_displacement_std < 0
            or self.heading_noise_std < 0
            or self.correlation_decay < 0
        ):
            raise ValueError("noise scales and the correlation decay must be non-negative")
        if not 0.0 <= self.exit_value <= 1.0:
            raise ValueError(f"exit_value must lie in [0, 1], got {self.exit_value}")
        if len(self.shape) != 3 or min(self.shape) < 2:
            raise ValueError(f"shape must be three axis sizes >= 2, got {self.shape}")
        if self.window != 0 and self.window < 2:
            raise ValueError("the position kernel window needs 0 (automatic) or >= 2 nodes")
        if not 0.0 < self.max_tail_mass < 1.0:
            raise ValueError(f"max_tail_mass must lie in (0, 1), got {self.max_tail_mass}")

    @classmethod
    def thesis(
        cls,
        sigma: float = 0.73,
        sigma_a: float = 0.26,
        sigma_reading: str = "held_velocity",
        sigma_a_reading: str = "turn_rate_std",
        **overrides,
    ) -> ConflictParameters:
        """Section 3.4's parameters, with sigma [km/min or km/sqrt(min)] and sigma_a read as
        stated.

        Args:
            sigma: the thesis's wind sigma (0.73).
            sigma_a: the thesis's actuator sigma_a (0.26).
            sigma_reading: ``"held_velocity"`` (s_w = dt sigma, sigma in km/min) or
                ``"brownian"`` (s_w = sigma sqrt(dt), sigma in km/sqrt(min)).
            sigma_a_reading: ``"turn_rate_std"`` (s_h = dt sigma_a, sigma_a in rad/min) or
                ``"per_step_heading_std"`` (s_h = sigma_a rad).
            overrides: any other field.
        """
        if sigma_reading not in SIGMA_READINGS or sigma_a_reading not in SIGMA_A_READINGS:
            raise ValueError(f"unknown reading {sigma_reading!r} / {sigma_a_reading!r}")
        dt_min = overrides.get("time_step", cls.time_step) / MINUTE
        wind = sigma * KM * (dt_min if sigma_reading == "held_velocity" else np.sqrt(dt_min))
        heading = sigma_a * dt_min if sigma_a_reading == "turn_rate_std" else sigma_a
        fields: dict[str, Any] = dict(
            wind_displacement_std=float(wind),
            heading_noise_std=float(heading),
            sigma_reading=sigma_reading,
            sigma_a_reading=sigma_a_reading,
        )
        fields.update(overrides)
        return cls(**fields)

    def small(self) -> ConflictParameters:
        """A reduced variant for tests: 1.2 min horizon on [-7, 13] x [-7, 7] km at the thesis's
        resolution."""
        return replace(
            self,
            horizon_steps=12,
            x1_bounds=(-7.0 * KM, 13.0 * KM),
            x2_bounds=(-7.0 * KM, 7.0 * KM),
            shape=(67, 47, 65),
        )

    def deterministic(self) -> ConflictParameters:
        """The noise-free limit (Fig. 3.4(b)), CELL-integrated on every axis.

        Without noise the CELL kernel moves each node to the node nearest its successor,
        a deterministic game on the nodes whose values are 0 or 1 (the deterministic
        reachable set); a LINEAR heading would split the mass between two headings.
        """
        return replace(
            self,
            wind_displacement_std=0.0,
            heading_noise_std=0.0,
            integration="cell",
            heading_integration="cell",
            window=3,
        )

    def to_dict(self) -> dict:
        data = asdict(self)
        data["x1_bounds"] = list(self.x1_bounds)
        data["x2_bounds"] = list(self.x2_bounds)
        data["shape"] = list(self.shape)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> ConflictParameters:
        return cls(**data)

    @property
    def actions(self) -> np.ndarray:
        """Turn rates of either aircraft [rad/s]: straight, right, left. Shape (3,)."""
        return np.array([0.0, -self.turn_rate, self.turn_rate])


def conflict_grid(parameters: ConflictParameters) -> Grid:
    """The (x1 [m], x2 [m], x3 [rad]) grid; x3 periodic on [0, 2 pi)."""
    n1, n2, n3 = parameters.shape
    return Grid(
        (
            Axis(*parameters.x1_bounds, n1, name="x1", unit="m"),
            Axis(*parameters.x2_bounds, n2, name="x2", unit="m"),
            Axis(0.0, 2.0 * np.pi, n3, periodic=True, name="x3", unit="rad"),
        )
    )


def relative_step(
    states: np.ndarray,
    own_turn: np.ndarray | float,
    intruder_turn: np.ndarray | float,
    parameters: ConflictParameters,
) -> np.ndarray:
    """The deterministic part ``f(x, a, d)`` of Eq. 3.29.

    Args:
        states: shape (..., 3) [m, m, rad].
        own_turn: a [rad/s], broadcastable to states[..., 0].
        intruder_turn: d [rad/s], same.

    Returns:
        Next states, shape (..., 3), heading not wrapped.
    """
    dt = parameters.time_step
    x1, x2, x3 = states[..., 0], states[..., 1], states[..., 2]
    return np.stack(
        [
            x1
            + dt
            * (-parameters.own_speed + parameters.intruder_speed * np.cos(x3) + own_turn * x2),
            x2 + dt * (parameters.intruder_speed * np.sin(x3) - own_turn * x1),
            x3 + dt * (intruder_turn - own_turn),
        ],
        axis=-1,
    )


def position_noise_std(states: np.ndarray, parameters: ConflictParameters) -> np.ndarray:
    """Per-axis std of the relative wind displacement, Eq. 3.30: ``s_w sqrt(2 (1 - exp(-beta
    |x|)))`` [m]."""
    distance = np.hypot(states[..., 0], states[..., 1])
    return parameters.wind_displacement_std * np.sqrt(
        2.0 * (1.0 - np.exp(-parameters.correlation_decay * distance))
    )


def unsafe_set(grid: Grid, parameters: ConflictParameters) -> np.ndarray:
    """Nodes with ``|(x1, x2)| < Rc``, shape grid.shape (bool), exactly symmetric in x2."""
    x1, x2 = grid.points(0)[:, None], grid.points(1)[None, :]
    disk = np.hypot(x1, x2) < parameters.protected_radius
    disk = disk | disk[:, ::-1]  # linspace nodes are symmetric only up to rounding
    return np.broadcast_to(disk[:, :, None], grid.shape).copy()


class ConflictOperator:
    """``H(x, a, d, J)`` of the conflict game, applied in two factors, on half the rows.

    The heading noise and step ``dt (d - a)`` do not depend on the position, and the
    position step depends on ``a`` but not on ``d``. So, with ``delta = d - a``:
    first ``J_delta = J`` convolved along the heading with the circulant kernel of shift
    ``dt delta`` (one dense ``n3 x n3`` product per distinct delta, 5 for 3x3 actions),
    then ``H[a, d] = P_a J_delta`` with one sparse matrix per own action ``a`` whose rows
    hold the ``window x window`` position weights (the heading index is kept). The
    expectation is exactly the product kernel's; the split only saves work.

    Mirror symmetry: Eq. 3.29-3.30 are invariant under ``M: (x1, x2, x3) -> (x1, -x2, -x3)``
    with right and left turns swapped, and on a grid symmetric in x2 (the thesis's
    [-10, 10] km) with headings ``2 pi k / n3`` the mirror maps nodes to nodes. The
    matrices hold only the rows of the canonical half (x2 < 0, and x2 = 0 with
    ``k <= n3 / 2``); the kernel of a mirrored row is *defined* as the mirror image, so
    ``H(M x, a, d, J) = H(x, M a, M d, J o M)`` exactly. When ``J`` is mirror-symmetric
    (every value of the conflict DP is, by induction from the symmetric unsafe set) the
    mirrored rows are copies: half the sparse work; otherwise ``J o M`` is convolved too.

    Args:
        parameters: the problem.
    """

    def __init__(self, parameters: ConflictParameters) -> None:
        started = time.perf_counter()
        self.parameters = parameters
        self.grid = conflict_grid(parameters)
        self.exit_value = float(parameters.exit_value)
        actions = parameters.actions
        self.n_control = self.n_disturbance = len(actions)
        integration = Integration(parameters.integration)
        heading_integration = Integration(parameters.heading_integration)
        axis1, axis2, axis3 = self.grid.axes
        n1, n2, n3 = self.grid.shape
        # Heading factor, one circulant per distinct d - a.
        steps = np.round(
            (actions[None, :] - actions[:, None]) / max(parameters.turn_rate, 1e-300)
        ).astype(int)
        self._delta_index = np.empty((self.n_control, self.n_disturbance), dtype=int)
        distinct = sorted(set(steps.ravel().tolist()))
        self._heading_kernels = []
        heading_tail = 0.0
        for delta in distinct:
            shift = parameters.time_step * delta * parameters.turn_rate
            kernel = circulant(axis3, shift, parameters.heading_noise_std, heading_integration)
            heading_tail = max(
                heading_tail,
                circulant_tail(axis3, shift, parameters.heading_noise_std, heading_integration),
            )
            self._heading_kernels.append(np.ascontiguousarray(kernel.T.astype(np.float32)))
        for a in range(self.n_control):
            for d in range(self.n_disturbance):
                self._delta_index[a, d] = distinct.index(steps[a, d])
        # Mirror: node (i, j, k) <-> (i, n2 - 1 - j, -k mod n3); actions 0, right, left -> 0, left,
        # right.
        self._mirror_heading = np.mod(-np.arange(n3), n3)
        self._mirror_action = np.array([0, 2, 1])
        self.symmetric = bool(np.isclose(axis2.lo, -axis2.hi) and axis3.lo == 0.0)
        i, j, k = np.meshgrid(np.arange(n1), np.arange(n2), np.arange(n3), indexing="ij")
        if self.symmetric:
            canonical = (2 * j < n2 - 1) | ((2 * j == n2 - 1) & (k <= self._mirror_heading[k]))
        else:
            canonical = np.ones(self.grid.shape, dtype=bool)
        self._rows = np.flatnonzero(canonical)
        mirror_flat = ((i * n2 + (n2 - 1 - j)) * n3 + self._mirror_heading[k]).ravel()
        images = mirror_flat[self._rows]
        moved = images != self._rows
        self._image_source = np.flatnonzero(moved)  # positions in the canonical rows ...
        self._image_target = images[moved]  # ... and the flat nodes they mirror to
        # Position factor, one sparse matrix per own action, canonical rows only.
        states = self.grid.states().reshape(-1, 3)[self._rows]
        std = position_noise_std(states, parameters)
        widths = [
            parameters.window
            or window_width(
                float(std.max(initial=0.0)) / axis.spacing,
                integration,
                parameters.max_tail_mass / 3.0,
                minimum=3 if integration is Integration.CELL else 4,
            )
            for axis in (axis1, axis2)
        ]
        heading_index = self._rows % n3
        self._position = []
        position_tail = 0.0
        exit_probability = []
        for a in actions:
            mean = relative_step(states, a, 0.0, parameters)
            w1 = axis_window(
                axis1.coordinate(mean[:, 0]), std / axis1.spacing, widths[0], integration
            )
            w2 = axis_window(
                axis2.coordinate(mean[:, 1]), std / axis2.spacing, widths[1], integration
            )
            position_tail = max(position_tail, float(np.max(w1.tail + w2.tail)))
            matrix = product_csr(
                self.grid, [w1, w2, identity_window(heading_index)], dtype=np.float32
            )
            exit_probability.append(float(np.asarray(matrix[:, -1].sum()) / len(self._rows)))
            self._position.append(matrix)
        check_tail_mass(
            position_tail + heading_tail,
            parameters.max_tail_mass,
            f"conflict kernel ({widths[0]} x {widths[1]} position nodes, std up to "
            f"{float(std.max(initial=0.0)):.4g} m on {axis1.spacing:.4g} x {axis2.spacing:.4g} m "
            "cells)",
        )
        self._buffers = [np.empty(self.grid.size + 1, dtype=np.float32) for _ in distinct]
        self._mirror_buffers = [np.empty(self.grid.size + 1, dtype=np.float32) for _ in distinct]
        self._diagnostics = {
            "operator": "conflict (heading circulant x position CSR, mirror-symmetric half)"
            if self.symmetric
            else "conflict (heading circulant x position CSR)",
            "nnz": int(sum(m.nnz for m in self._position)),
            "rows": int(len(self._rows)),
            "max_tail_mass_per_step": float(position_tail + heading_tail),
            "max_position_tail_mass_per_step": position_tail,
            "max_heading_tail_mass_per_step": heading_tail,
            "tail_mass_bound": float(parameters.max_tail_mass),
            "position_window": [int(w) for w in widths],
            "mean_exit_probability_per_step": float(np.mean(exit_probability)),
            "kernel_build_s": time.perf_counter() - started,
            "dtype": "float32",
        }

    def mirror(self, values: np.ndarray) -> np.ndarray:
        """``values o M`` for an array on the grid (the mirror image), shape grid.shape."""
        return values[:, ::-1, :][:, :, self._mirror_heading]

    def _convolve(self, values: np.ndarray, buffers: list[np.ndarray], exit_value: float) -> None:
        n3 = self.grid.shape[2]
        size = self.grid.size
        flat = np.ascontiguousarray(values, dtype=np.float32).reshape(-1, n3)
        for kernel, buffer in zip(self._heading_kernels, buffers):
            np.matmul(flat, kernel, out=buffer[:size].reshape(-1, n3))
            buffer[size] = exit_value

    def expectations(self, values: np.ndarray, exit_value: float | None = None) -> np.ndarray:
        """``H(x, a, d, values)`` for all nodes and action pairs, shape (3, 3, n1, n2, n3) float32.

        Args:
            values: on the nodes, shape grid.shape.
            exit_value: value of the exit state (default: ``self.exit_value``).
        """
        exit_value = self.exit_value if exit_value is None else float(exit_value)
        values = np.asarray(values, dtype=np.float32)
        size = self.grid.size
        self._convolve(values, self._buffers, exit_value)
        canonical = np.empty(
            (self.n_control, self.n_disturbance, len(self._rows)), dtype=np.float32
        )
        for a, matrix in enumerate(self._position):
            for d in range(self.n_disturbance):
                canonical[a, d] = matrix @ self._buffers[self._delta_index[a, d]]
        shape = (self.n_control, self.n_disturbance) + self.grid.shape
        if not self.symmetric:
            return canonical.reshape(shape)
        if np.array_equal(values, self.mirror(values)):
            return self._unfold(canonical)
        # J is not mirror-symmetric: the mirrored rows need the mirrored values' own products.
        result = np.empty((self.n_control, self.n_disturbance, size), dtype=np.float32)
        result[:, :, self._rows] = canonical
        self._convolve(self.mirror(values), self._mirror_buffers, exit_value)
        for a in range(self.n_control):
            for d in range(self.n_disturbance):
                ma, md = self._mirror_action[a], self._mirror_action[d]
                result[a, d, self._image_target] = (
                    self._position[ma][self._image_source]
                    @ self._mirror_buffers[self._delta_index[ma, md]]
                )
        return result.reshape(shape)

    def _unfold(self, canonical: np.ndarray) -> np.ndarray:
        """Full ``H`` from the canonical rows when J is symmetric: ``H(M x, a, d) = H(x, M a, M
        d)``."""
        n1, n2, n3 = self.grid.shape
        half, middle = n2 // 2, n2 % 2 == 1
        per_i = canonical.reshape(self.n_control, self.n_disturbance, n1, -1)
        lower = per_i[..., : half * n3].reshape(self.n_control, self.n_disturbance, n1, half, n3)
        result = np.empty((self.n_control, self.n_disturbance) + self.grid.shape, dtype=np.float32)
        result[:, :, :, :half, :] = lower
        # The mirror of heading k is -k mod n3: node 0 stays, 1..n3-1 reverse. Slices, no gathers.
        for a in range(self.n_control):
            for d in range(self.n_disturbance):
                source = lower[self._mirror_action[a], self._mirror_action[d], :, ::-1, :]
                target = result[a, d, :, n2 - half :, :]
                target[..., 0] = source[..., 0]
                target[..., 1:] = source[..., :0:-1]
        if middle:
            # k of the middle row's canonical rows
            kept = np.flatnonzero(np.arange(n3) <= self._mirror_heading)
            # (nA, nD, n1, len(kept))
            row = per_i[..., half * n3 :]
            result[:, :, :, half, kept] = row
            result[:, :, :, half, self._mirror_heading[kept]] = row[self._mirror_action][
                :, self._mirror_action
            ]
            # self-mirror nodes (k = mirror(k)) keep their own value: written last above only if
            # unchanged
            fixed = kept[self._mirror_heading[kept] == kept]
            result[:, :, :, half, fixed] = row[..., np.searchsorted(kept, fixed)]
        return result

    def diagnostics(self) -> dict:
        return dict(self._diagnostics)


@dataclass
class ConflictSolution:
    """A solved conflict game.

    Attributes:
        parameters: the problem.
        grid: its grid.
        result: the DP result; ``result.values`` are collision probabilities by steps to go,
            ``result.control`` the own ship's policy (N, *S), ``result.adversary`` the
            intruder's reply to each own action (N, 3, *S).
        operator_diagnostics: kernel facts (truncation, exit mass, build time).
    """

    parameters: ConflictParameters
    grid: Grid
    result: DPResult
    operator_diagnostics: dict


def solve_conflict(
    parameters: ConflictParameters, progress: Callable[[int], None] | None = None
) -> ConflictSolution:
    """Build the kernel and run the DP of Model 1 (or Model 2 if ``parameters.cooperative``)."""
    operator = ConflictOperator(parameters)
    safe = ~unsafe_set(operator.grid, parameters)
    result = complementary_reach(
        operator,
        safe,
        parameters.horizon_steps,
        cooperative=parameters.cooperative,
        progress=progress,
    )
    return ConflictSolution(parameters, operator.grid, result, operator.diagnostics())


def simulate_closed_loop(
    parameters: ConflictParameters,
    initial_states: np.ndarray,
    own_policy: Callable[[np.ndarray, int], np.ndarray],
    intruder_policy: Callable[[np.ndarray, np.ndarray, int, np.ndarray], np.ndarray],
    rng: np.random.Generator,
    grid: Grid | None = None,
) -> np.ndarray:
    """Monte Carlo of the continuous game Eq. 3.29-3.30 under given policies.

    Each step, for the trajectories still running (indices ``live`` into
    ``initial_states``): ``a = own_policy(x, steps_to_go)``,
    ``d = intruder_policy(x, a, steps_to_go, live)`` (action indices), then
    ``x' = f(x, a, d) + w``. A trajectory collides if it is in the
    unsafe set at any of steps 0..N. If ``grid`` is given, a trajectory that leaves its
    domain in x1 or x2 is absorbed and scored ``parameters.exit_value`` (the table's
    convention), unless it collided before.

    Args:
        initial_states: shape (m, 3).
        own_policy: (states (m', 3), steps_to_go) -> indices (m',).
        intruder_policy: (states, own indices, steps_to_go, trajectory indices) -> indices (m',).

    Returns:
        Collision outcome per trajectory in [0, 1], shape (m,) (exit_value for absorbed ones).
    """
    actions = parameters.actions
    state = np.array(initial_states, dtype=float)
    outcome = np.zeros(len(state))
    active = np.ones(len(state), dtype=bool)
    inside = lambda s: np.hypot(s[:, 0], s[:, 1]) < parameters.protected_radius  # noqa: E731
    hit = inside(state)
    outcome[hit] = 1.0
    active &= ~hit
    for steps_to_go in range(parameters.horizon_steps, 0, -1):
        if not np.any(active):
            break
        live = np.flatnonzero(active)
        x = state[live]
        a = np.asarray(own_policy(x, steps_to_go), dtype=int)
        d = np.asarray(intruder_policy(x, a, steps_to_go, live), dtype=int)
        std = position_noise_std(x, parameters)
        nxt = relative_step(x, actions[a], actions[d], parameters)
        nxt[:, 0] += std * rng.standard_normal(len(live))
        nxt[:, 1] += std * rng.standard_normal(len(live))
        nxt[:, 2] = np.mod(
            nxt[:, 2] + parameters.heading_noise_std * rng.standard_normal(len(live)), 2.0 * np.pi
        )
        state[live] = nxt
        hit = inside(nxt)
        outcome[live[hit]] = 1.0
        active[live[hit]] = False
        if grid is not None:
            margin = 0.0 if parameters.integration == Integration.LINEAR.value else 0.5
            left = ~hit & ~grid.in_domain(nxt, margin_cells=[margin, margin, 0.0])
            outcome[live[left]] = parameters.exit_value
            active[live[left]] = False
    return outcome
