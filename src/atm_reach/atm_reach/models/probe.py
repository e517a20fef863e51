"""En-route conflict probe: collision probability of two aircraft that keep their velocities.

The thesis's pairwise model (section 3.4, Eq. 3.29-3.30) is a game over turn rates with a
2.5 min horizon at 5 km/min. An en-route conflict probe asks a different question, over a
longer look-ahead and at jet speeds: *if both aircraft keep flying as they do now, what is
the probability that their separation falls below Rc within T?* With both velocities held,
the relative position ``p = p2 - p1`` moves at the constant relative velocity
``v = v2 - v1`` plus the relative wind displacement of Eq. 3.30, whose covariance
``2 s_w^2 (1 - exp(-beta |p|)) I`` is isotropic. The problem is therefore invariant under
rotations of the plane, and three numbers describe a pair exactly:

    c = |v|                       relative (closing) speed [m/s]
    u = -p . v / c                distance to go to the point of closest approach [m]
    w = (v x p) / c               signed miss distance at closest approach [m]

(u > 0: approaching; the straight-line closest approach is |w| at time u / c.) In these
coordinates each step is ``u' = u - c dt + n_u``, ``w' = w + n_w``, ``c' = c``, and the
unsafe set is ``u^2 + w^2 < Rc^2``. One table over (u, w, c) serves every pair of speeds
and headings: own and intruder speeds enter only through c. It is the complementary
reach recursion of Eq. 3.24 with a single action (the policy "keep flying"), solved for
each closing-speed node as an independent two-dimensional problem.

Per-action values Q(x, a) (least-restrictive resolution): an action is a heading change
``delta`` of the own ship, flown as a turn at ``turn_rate`` and then held. Its value is the
table's probability at the relative state after the turn, i.e. ``Q(x, delta) = V(T_delta x)``
(:meth:`ProbeLookup.action_values`). ``delta = 0`` is the nominal action. A manoeuvre is
judged on the whole pass (``whole_pass``): a heading that only slows the closure so that the
closest approach moves beyond the look-ahead would otherwise look safe.

Discretisation (documented, measured in ``tests/test_reach_probe.py``):

* The time step of each closing-speed slice makes the relative motion an integer number
  ``k`` of u-cells per step, at most ``max_step_length`` (so that a pass through the
  protected disc between two steps is never unseen; the disc is 2 Rc across) and at most
  ``max_time_step``; the slice's horizon is the first multiple of its step >= ``horizon``
  (at most one step longer). Slices slower than one cell per ``max_time_step`` move by a
  fraction of a cell per step (``LINEAR`` integration keeps that mean exact).
* The wind noise of one aircraft is a velocity of std ``wind_sigma`` per axis held over
  ``wind_sample_period`` (the simulator's model); over times longer than that period its
  displacement has variance ``wind_sigma^2 * wind_sample_period * t``, which is the
  per-step variance used here (``dt`` times that rate, times ``2 (1 - exp(-beta d))`` for
  the pair). Heading noise is not modelled: en-route aircraft hold their track (lateral
  navigation or heading hold), which corrects it.
* Mass leaving the (u, w) window counts as no collision (``exit_value = 0``): behind the
  point of closest approach (``u < u_lo``) the pair is diverging, beyond ``|w| > w_max``
  or ``u > u_hi`` no straight pass can reach the disc within the horizon (the bounds are
  chosen so, with several noise standard deviations to spare).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace

import numpy as np
import scipy.sparse as sp

from ..grid import Axis, Grid
from ..kernels import MAX_TAIL_MASS, Integration, axis_window, check_tail_mass, product_csr

KNOT = 1852.0 / 3600.0
NAUTICAL_MILE = 1852.0
#: How far ahead a closest approach is judged on its whole pass by default [s] (see
#: ProbeLookup.probability).
PASS_WINDOW = 1200.0


@dataclass(frozen=True)
class ProbeParameters:
    """Every parameter of a conflict-probe table (SI units).

    Attributes:
        protected_radius: Rc [m] (5 nmi = 9260 m, the en-route radar separation).
        horizon: look-ahead T [s].
        speed_range: true airspeeds [m/s] of own ship and intruder the table is for;
            the closing-speed axis reaches ``2 * speed_range[1]``.
        closing_speed_step: node spacing of the c axis [m/s].
        cell: node spacing of the u and w axes [m].
        w_cell: node spacing of the w axis [m] (finer: the miss distance decides the pass).
        u_behind: how far past the closest approach the grid reaches [m] beyond Rc.
        w_margin: how far beyond Rc the w axis reaches [m].
        max_step_length: largest relative motion in one step [m].
        max_time_step: largest time step [s].
        wind_sigma: per-axis std of one aircraft's stochastic wind velocity [m/s]
            (thesis sigma = 0.73 km/min).
        wind_sample_period: how long one wind sample is held [s] (thesis 0.1 min).
        correlation_decay: beta [1/m] of Eq. 3.30 (thesis 0.1 /km).
        heading_changes: the actions, heading changes of the own ship [rad], 0 first.
        turn_rate: rate at which a heading change is flown [rad/s] (the standard rate).
    """

    protected_radius: float = 5.0 * NAUTICAL_MILE
    horizon: float = 300.0
    speed_range: tuple[float, float] = (250.0 * KNOT, 520.0 * KNOT)
    closing_speed_step: float = 10.0
    cell: float = 500.0
    w_cell: float = 100.0
    u_behind: float = 4000.0
    w_margin: float = 8000.0
    max_step_length: float = 1000.0
    max_time_step: float = 10.0
    wind_sigma: float = 0.73 * 1000.0 / 60.0
    wind_sample_period: float = 6.0
    correlation_decay: float = 0.1 / 1000.0
    heading_changes: tuple[float, ...] = tuple(
        math.radians(sign * d)
        for d in (0, 2, 4, 6, 8, 10, 12, 15, 20, 25, 30, 40, 50, 60, 75, 90)
        for sign in ((1,) if d == 0 else (1, -1))
    )
    turn_rate: float = math.radians(1.5)

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed_range", tuple(float(v) for v in self.speed_range))
        object.__setattr__(self, "heading_changes", tuple(float(v) for v in self.heading_changes))
        positive = (
            "protected_radius",
            "horizon",
            "closing_speed_step",
            "cell",
            "w_cell",
            "max_step_length",
            "max_time_step",
            "wind_sample_period",
            "turn_rate",
        )
        for name in positive:
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be positive and finite, got {getattr(self, name)}")
        low, high = self.speed_range
        if not 0 < low < high:
            raise ValueError(f"speed_range must be 0 < low < high, got {self.speed_range}")
        if (
            self.wind_sigma < 0
            or self.correlation_decay < 0
            or self.u_behind < 0
            or self.w_margin < 0
        ):
            raise ValueError("noise scales and margins must be non-negative")
        if not self.heading_changes or self.heading_changes[0] != 0.0:
            raise ValueError("heading_changes must start with 0 (keep the heading)")
        if self.max_step_length < self.cell:
            raise ValueError("max_step_length must be at least one cell")

    @classmethod
    def thesis_radius(cls) -> ProbeParameters:
        """The same probe for the thesis's 5 km radius and speeds from 100 kt."""
        return cls(protected_radius=5000.0, speed_range=(100.0 * KNOT, 520.0 * KNOT))

    def small(self) -> ProbeParameters:
        """A coarser variant for tests (seconds to build): speeds 400-500 kt, 1 km x 100 m cells,
        20 m/s in c."""
        return replace(
            self,
            speed_range=(400.0 * KNOT, 500.0 * KNOT),
            cell=1000.0,
            w_cell=100.0,
            closing_speed_step=20.0,
        )

    @property
    def max_closing_speed(self) -> float:
        return 2.0 * self.speed_range[1]

    @property
    def u_bounds(self) -> tuple[float, float]:
        """First and last u node [m]: behind the closest approach, and the farthest pass the
        horizon can reach."""
        reach = (
            self.max_closing_speed * (self.horizon + self.max_time_step)
            + self.protected_radius
            + 2 * self.cell
        )
        return -(self.protected_radius + self.u_behind), reach

    @property
    def w_bound(self) -> float:
        return self.protected_radius + self.w_margin

    def to_dict(self) -> dict:
        data = asdict(self)
        data["speed_range"] = list(self.speed_range)
        data["heading_changes"] = list(self.heading_changes)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> ProbeParameters:
        return cls(**data)


def probe_grid(parameters: ProbeParameters) -> Grid:
    """The (u [m], w [m], c [m/s]) grid."""
    u_lo, u_hi = parameters.u_bounds
    n_u = int(math.ceil((u_hi - u_lo) / parameters.cell)) + 1
    # odd: w = 0 is a node
    n_w = 2 * int(math.ceil(parameters.w_bound / parameters.w_cell)) + 1
    n_c = int(math.ceil(parameters.max_closing_speed / parameters.closing_speed_step)) + 1
    w_hi = (n_w - 1) / 2 * parameters.w_cell
    return Grid(
        (
            Axis(u_lo, u_lo + (n_u - 1) * parameters.cell, n_u, name="u", unit="m"),
            Axis(-w_hi, w_hi, n_w, name="w", unit="m"),
            Axis(0.0, (n_c - 1) * parameters.closing_speed_step, n_c, name="c", unit="m/s"),
        )
    )


@dataclass(frozen=True)
class SliceSchedule:
    """Time stepping of one closing-speed slice.

    Attributes:
        closing_speed: c [m/s].
        time_step: dt [s].
        steps: N, with N dt >= horizon.
        shift_cells: relative motion per step in u-cells (an integer when c dt >= one cell).
    """

    closing_speed: float
    time_step: float
    steps: int
    shift_cells: float


def slice_schedule(closing_speed: float, parameters: ProbeParameters) -> SliceSchedule:
    """The time step of one slice (module docstring: integer cells per step where possible)."""
    cell = parameters.cell
    per_max_step = closing_speed * parameters.max_time_step / cell
    if per_max_step < 1.0:
        dt = parameters.max_time_step
        shift = closing_speed * dt / cell
    else:
        shift = float(max(1, min(int(parameters.max_step_length // cell), int(per_max_step))))
        dt = shift * cell / closing_speed
    steps = int(math.ceil(parameters.horizon / dt - 1e-9))
    return SliceSchedule(float(closing_speed), float(dt), steps, shift)


def step_noise_std(
    distance: np.ndarray, time_step: float, parameters: ProbeParameters
) -> np.ndarray:
    """Per-axis std [m] of the relative wind displacement over one step at separation ``distance``
    [m]."""
    rate = parameters.wind_sigma**2 * parameters.wind_sample_period
    correlation = 2.0 * (1.0 - np.exp(-parameters.correlation_decay * np.asarray(distance)))
    return np.sqrt(rate * time_step * correlation)


def window_width(std_cells: float, integration: Integration) -> int:
    """Nodes of a kernel window that reaches 4 standard deviations either side of the mean."""
    half = int(math.ceil(4.0 * std_cells))
    return max(3, 2 * half + 1) if integration is Integration.CELL else max(4, 2 * half + 2)


def slice_matrix(
    grid: Grid, schedule: SliceSchedule, parameters: ProbeParameters
) -> tuple[sp.csr_matrix, float]:
    """Transition matrix of one slice on the half plane ``w >= 0``, exit state last; and its
    largest lumped tail.

    The problem is symmetric under ``w -> -w`` (the noise is isotropic, the disc centred),
    so the values are too: rows are the nodes with ``w >= 0`` and a transition to a node
    with ``w < 0`` is booked on its mirror image (duplicate column entries add up in a
    CSR product). Column ``n_u * n_half`` is the exit state.
    """
    axis_u, axis_w = grid.axes[0], grid.axes[1]
    n_u, n_w = axis_u.n, axis_w.n
    middle = n_w // 2
    plane = Grid((axis_u, axis_w))
    u = np.repeat(axis_u.points, n_w - middle)
    w = np.tile(axis_w.points[middle:], n_u)
    std = step_noise_std(np.hypot(u, w), schedule.time_step, parameters)
    top = float(std.max(initial=0.0))
    u_window = axis_window(
        axis_u.coordinate(u) - schedule.shift_cells,
        std / axis_u.spacing,
        window_width(top / axis_u.spacing, Integration.LINEAR),
        Integration.LINEAR,
    )
    w_window = axis_window(
        axis_w.coordinate(w),
        std / axis_w.spacing,
        window_width(top / axis_w.spacing, Integration.CELL),
        Integration.CELL,
    )
    tail = float(np.max(u_window.tail + w_window.tail))
    check_tail_mass(
        tail, MAX_TAIL_MASS, f"probe slice kernel (closing {schedule.time_step} s step)"
    )
    full = product_csr(plane, [u_window, w_window], dtype=np.float32)
    # Column of full-plane node (i, j) -> half-plane node (i, |j - middle|); exit -> exit.
    column = full.indices.astype(np.int64)
    exit_column = column == plane.size
    i, j = np.divmod(np.where(exit_column, 0, column), n_w)
    half_index = i * (n_w - middle) + np.abs(j - middle)
    half_index[exit_column] = n_u * (n_w - middle)
    matrix = sp.csr_matrix(
        (full.data, half_index.astype(full.indices.dtype), full.indptr),
        shape=(full.shape[0], n_u * (n_w - middle) + 1),
    )
    return matrix, tail


def solve_slice(args: tuple[Grid, float, ProbeParameters]) -> tuple[np.ndarray, dict]:
    """Collision probability within the horizon on one slice, shape (n_u, n_w) float32, and its
    facts.

    The recursion of Eq. 3.24 with one action: ``V_0 = 1_unsafe``,
    ``V_{k+1} = 1_unsafe + 1_safe * E[V_k(x')]``, exit value 0.
    """
    grid, closing_speed, parameters = args
    started = time.perf_counter()
    schedule = slice_schedule(closing_speed, parameters)
    matrix, tail = slice_matrix(grid, schedule, parameters)
    kernel_s = time.perf_counter() - started
    n_w = grid.shape[1]
    middle = n_w // 2
    u = grid.axes[0].points[:, None]
    w = grid.axes[1].points[None, middle:]
    unsafe = (np.hypot(u, w) < parameters.protected_radius).ravel()
    safe = (~unsafe).astype(np.float32)
    # last entry: the exit state (value 0)
    value = np.zeros(unsafe.size + 1, dtype=np.float32)
    value[:-1] = unsafe
    for _ in range(schedule.steps):
        expectation = matrix @ value
        np.multiply(expectation, safe, out=value[:-1])
        value[:-1] += unsafe
        np.minimum(value, 1.0, out=value)  # float32 sums of weights may exceed 1 by an ulp
    half = value[:-1].reshape(grid.shape[0], n_w - middle)
    plane = (
        np.concatenate([half[:, :0:-1], half], axis=1)
        if n_w % 2
        else np.concatenate([half[:, ::-1], half], axis=1)
    )
    facts = {
        "closing_speed": closing_speed,
        "time_step": schedule.time_step,
        "steps": schedule.steps,
        "shift_cells": schedule.shift_cells,
        "max_tail_mass_per_step": tail,
        "nnz": int(matrix.nnz),
        "kernel_s": kernel_s,
        "solve_s": time.perf_counter() - started,
    }
    return plane.astype(np.float32), facts


@dataclass
class ProbeSolution:
    """A solved probe table.

    Attributes:
        parameters: the problem.
        grid: (u, w, c).
        values: collision probability within the horizon, shape grid.shape, float32.
        slices: the facts of each closing-speed slice (time step, steps, tail mass, time).
        solve_seconds: wall time [s].
    """

    parameters: ProbeParameters
    grid: Grid
    values: np.ndarray
    slices: list[dict]
    solve_seconds: float


def solve_probe(
    parameters: ProbeParameters,
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> ProbeSolution:
    """Solve every closing-speed slice (in ``workers`` processes; default: the machine's cores, at
    most 4)."""
    started = time.perf_counter()
    grid = probe_grid(parameters)
    speeds = grid.axes[2].points
    workers = min(4, os.cpu_count() or 1) if workers is None else max(1, int(workers))
    values = np.empty(grid.shape, dtype=np.float32)
    slices: list[dict] = [{}] * len(speeds)
    jobs = [(grid, float(c), parameters) for c in speeds]
    # Fast slices take the most steps: start them first so that the pool ends together.
    order = sorted(range(len(speeds)), key=lambda i: -speeds[i])
    results: Iterator[tuple[np.ndarray, dict]]
    if workers == 1:
        results = (solve_slice(jobs[i]) for i in order)
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        results = pool.map(solve_slice, [jobs[i] for i in order])
    try:
        for index, (plane, facts) in zip(order, results):
            values[:, :, index] = plane
            slices[index] = facts
            if progress is not None:
                progress(1)
    finally:
        if workers != 1:
            pool.shutdown()
    return ProbeSolution(parameters, grid, values, slices, time.perf_counter() - started)


# ---------------------------------------------------------------------------------- pairs and
# actions
def probe_coordinates(relative_position: np.ndarray, relative_velocity: np.ndarray) -> np.ndarray:
    """(u, w, c) of pairs from relative positions and velocities.

    Args:
        relative_position: p2 - p1, shape (..., 2) [m].
        relative_velocity: v2 - v1, shape (..., 2) [m/s].

    Returns:
        Shape (..., 3): u [m] (distance to go to the closest approach), w [m] (signed
        miss distance), c [m/s]. For c = 0 the axes are taken along east (any direction
        serves: the pair then only diffuses).
    """
    p = np.asarray(relative_position, dtype=float)
    v = np.asarray(relative_velocity, dtype=float)
    c = np.hypot(v[..., 0], v[..., 1])
    moving = c > 1e-9
    safe_c = np.where(moving, c, 1.0)
    ex = np.where(moving, v[..., 0] / safe_c, 1.0)
    ey = np.where(moving, v[..., 1] / safe_c, 0.0)
    u = -(p[..., 0] * ex + p[..., 1] * ey)
    w = ex * p[..., 1] - ey * p[..., 0]
    return np.stack([u, w, c], axis=-1)


def closest_approach(
    relative_position: np.ndarray, relative_velocity: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Straight-line closest approach: (time to it [s], negative once passed; distance at it
    [m])."""
    state = probe_coordinates(relative_position, relative_velocity)
    u, w, c = state[..., 0], state[..., 1], state[..., 2]
    moving = c > 1e-9
    time_to = np.where(moving, u / np.where(moving, c, 1.0), 0.0)
    distance = np.where(
        moving, np.abs(w), np.hypot(relative_position[..., 0], relative_position[..., 1])
    )
    return time_to, distance


def turned(
    position: np.ndarray,
    heading: np.ndarray,
    speed: np.ndarray,
    change: np.ndarray,
    turn_rate: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a heading change flown at ``turn_rate`` ends: (position (..., 2), heading (...),
    duration (...)).

    Broadcasts ``position`` (..., 2) with ``heading``, ``speed`` and ``change`` (...): a
    coordinated turn of radius ``speed / turn_rate`` through ``change`` [rad].
    """
    change = np.asarray(change, dtype=float)
    heading = np.asarray(heading, dtype=float)
    speed = np.asarray(speed, dtype=float)
    duration = np.abs(change) / turn_rate
    radius = speed / turn_rate
    sign = np.sign(change)
    forward = radius * np.sin(np.abs(change))
    lateral = sign * radius * (1.0 - np.cos(change))
    east = forward * np.cos(heading) - lateral * np.sin(heading)
    north = forward * np.sin(heading) + lateral * np.cos(heading)
    end = np.asarray(position, dtype=float) + np.stack([east, north], axis=-1)
    return end, heading + change, duration


def velocity(heading: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """ENU velocity (..., 2) [m/s] of a heading [rad] and speed [m/s]."""
    heading = np.asarray(heading, dtype=float)
    speed = np.asarray(speed, dtype=float)
    return np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=-1)


class ProbeLookup:
    """Queries of a probe table: probabilities of pairs and the values of the own ship's actions.

    Args:
        grid: the (u, w, c) grid; values: collision probabilities on it; parameters: the problem.
    """

    def __init__(self, grid: Grid, values: np.ndarray, parameters: ProbeParameters) -> None:
        if grid.ndim != 3 or tuple(values.shape) != grid.shape:
            raise ValueError(
                f"a probe table needs values on a 3-D grid, got {values.shape} on {grid.shape}"
            )
        self.grid = grid
        self.values = np.ascontiguousarray(values, dtype=np.float32)
        self.parameters = parameters
        self.heading_changes = np.asarray(parameters.heading_changes, dtype=float)
        self._flat = self.values.reshape(-1)
        axis_u, axis_w, axis_c = grid.axes
        self._lo = np.array([axis_u.lo, axis_w.lo, axis_c.lo])
        self._hi = np.array([axis_u.hi, axis_w.hi, axis_c.hi])
        self._spacing = np.array([axis_u.spacing, axis_w.spacing, axis_c.spacing])
        self._shape = np.array(grid.shape)
        self._strides = np.array([grid.shape[1] * grid.shape[2], grid.shape[2], 1])

    def probability(
        self, states: np.ndarray, whole_pass: bool = False, pass_window: float = PASS_WINDOW
    ) -> np.ndarray:
        """Collision probability at (u, w, c) states (..., 3), trilinear; 0 outside the (u, w)
        window.

        NaN where c exceeds the table's closing speeds or the state is not finite.

        Args:
            whole_pass: judge the whole coming pass with a margin: a pair approaching its closest
                approach, at most ``pass_window`` seconds away, is read as if that closest approach
                were half a horizon ahead (``u = c T / 2``: the miss distance judged against half a
                look-ahead of noise), and the larger of that and the look-ahead value is returned.
                So a course that only postpones a conflict beyond the look-ahead is not taken for a
                safe one, and neither is a pass that keeps only the little margin the last seconds'
                noise allows. Passes farther away (slow closure, e.g. parallel traffic) and pairs
                past their closest approach keep their look-ahead value.
            pass_window: [s], see ``whole_pass``.
        """
        states = np.asarray(states, dtype=float)
        flat = states.reshape(-1, 3)
        if whole_pass:
            within = self.probability(flat)
            ahead = flat.copy()
            coming = (ahead[:, 0] > 0.0) & (ahead[:, 0] <= pass_window * ahead[:, 2])
            ahead[:, 0] = np.where(
                coming, 0.5 * self.parameters.horizon * ahead[:, 2], ahead[:, 0]
            )
            return np.fmax(within, self.probability(ahead)).reshape(states.shape[:-1])
        result = np.zeros(len(flat))
        finite = np.all(np.isfinite(flat), axis=1)
        inside = finite & np.all(
            (flat[:, :2] >= self._lo[:2]) & (flat[:, :2] <= self._hi[:2]), axis=1
        )
        speed_ok = finite & (flat[:, 2] >= 0) & (flat[:, 2] <= self._hi[2] + 1e-9)
        rows = np.flatnonzero(inside & speed_ok)
        if rows.size:
            coordinate = np.clip((flat[rows] - self._lo) / self._spacing, 0.0, self._shape - 1.0)
            lower = np.minimum(coordinate.astype(np.int64), self._shape - 2)
            fraction = coordinate - lower
            base = lower @ self._strides
            su, sw = self._strides[0], self._strides[1]
            fu, fw, fc = fraction[:, 0], fraction[:, 1], fraction[:, 2]
            values = self._flat
            # Trilinear: interpolate along c on the four (u, w) corners, then along w, then along
            # u.
            corner = [
                values[base + offset] * (1.0 - fc) + values[base + offset + 1] * fc
                for offset in (0, sw, su, su + sw)
            ]
            low_u = corner[0] * (1.0 - fw) + corner[1] * fw
            high_u = corner[2] * (1.0 - fw) + corner[3] * fw
            result[rows] = low_u * (1.0 - fu) + high_u * fu
        result[~(finite & speed_ok)] = np.nan
        return result.reshape(states.shape[:-1])

    def pair_probability(
        self,
        own_position: np.ndarray,
        own_velocity: np.ndarray,
        intruder_position: np.ndarray,
        intruder_velocity: np.ndarray,
    ) -> np.ndarray:
        """Collision probability of pairs keeping their velocities; arrays (..., 2) -> (...)."""
        relative = np.asarray(intruder_position, float) - np.asarray(own_position, float)
        closing = np.asarray(intruder_velocity, float) - np.asarray(own_velocity, float)
        return self.probability(probe_coordinates(relative, closing))

    def action_values(
        self,
        own_position: np.ndarray,
        own_heading: np.ndarray,
        own_speed: np.ndarray,
        intruder_position: np.ndarray,
        intruder_velocity: np.ndarray,
        heading_changes: np.ndarray | None = None,
        whole_pass: bool = True,
    ) -> np.ndarray:
        """Q(x, delta) of every heading change for m pairs, shape (m, k).

        The own ship (position (m, 2), heading (m,), speed (m,)) turns through each change at
        the table's turn rate and then holds its heading; the intruder (position (m, 2),
        velocity (m, 2)) keeps its velocity meanwhile. The value is the table's collision
        probability at the relative state when the turn ends.

        Args:
            heading_changes: (k,) [rad]; default the table's actions.
            whole_pass: see :meth:`probability` (a manoeuvre must clear the whole pass).
        """
        changes = (
            self.heading_changes if heading_changes is None else np.asarray(heading_changes, float)
        )
        own_position = np.asarray(own_position, float)[:, None, :]
        intruder_position = np.asarray(intruder_position, float)[:, None, :]
        intruder_velocity = np.asarray(intruder_velocity, float)[:, None, :]
        own_heading = np.asarray(own_heading, float)[:, None]
        own_speed = np.asarray(own_speed, float)[:, None]
        end, heading, duration = turned(
            own_position, own_heading, own_speed, changes[None, :], self.parameters.turn_rate
        )
        intruder_then = intruder_position + intruder_velocity * duration[..., None]
        return self.probability(
            probe_coordinates(
                intruder_then - end, intruder_velocity - velocity(heading, own_speed)
            ),
            whole_pass,
        )

    @classmethod
    def from_table(cls, table) -> ProbeLookup:
        """The lookup of a loaded probe table file (:class:`~atm_reach.tables.ReachTable`)."""
        if table.grid.ndim != 3 or table.values.shape[0] < 2:
            raise ValueError(f"table {table.problem!r} is not a conflict-probe table")
        return cls(table.grid, table.values[-1], ProbeParameters.from_dict(dict(table.parameters)))

    def speeds_covered(self, speed: np.ndarray) -> np.ndarray:
        """Which true airspeeds [m/s] the table is for (bool, same shape)."""
        low, high = self.parameters.speed_range
        speed = np.asarray(speed, dtype=float)
        return np.isfinite(speed) & (speed >= low - 1e-6) & (speed <= high + 1e-6)
