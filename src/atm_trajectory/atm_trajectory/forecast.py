"""Forecast weather cells as obstacles of the planner (moving ellipses -> ellipsoid constraints).

A weather forecast gives each cell's nominal ellipse at regular lead times (thesis
Example 4.1: the centre drifts, the shape stays). The planner's obstacles are static, so a
moving cell enters the optimisation as its ellipse at the *encounter time*: the time at
which the flight path, flown on its own schedule, comes closest to the moving cell (the
minimum over the path of the cell's quadratic form). Inflated by the protected radius
(:func:`obstacles.inflate`), that one ellipse is what the aircraft must clear.

The true centre wanders around the forecast one (Eq. 4.2: a diffusion of rate Q), so a
planner may add ``margin_sigmas`` standard deviations of that wander at the encounter
lead time, ``sqrt(lambda_max(Q) (t - t_issue))``, to the protected radius: a plan that
rides on the plain protected boundary would be invalidated by the next forecast half of
the time.

The time-consistent test :func:`clearance` then evaluates the moving cells against a
path point by point (cell at time t against the aircraft at time t), which is what a plan
is checked with after it has been optimised, and what decides whether a new forecast
invalidates a plan.

Everything SI and ENU; times are absolute (the sim clock's seconds) [s].
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .obstacles import EllipsoidObstacle


@dataclass(frozen=True)
class CellTrack:
    """One forecast cell along the forecast's lead times.

    Attributes:
        cell_id: the cell's identifier (stable across forecasts).
        times: valid times, shape (k,), increasing [s].
        centers: (east, north) at those times, shape (k, 2) [m].
        shape_matrices: M at those times, shape (k, 2, 2) [1/m^2].
        altitude: altitude of the cell's centre [m].
        protected_radius: [m].
        vertical_semi_axis: [m]; 0 = the cell spans every altitude.
        diffusion: Q, covariance rate of the true centre about the forecast, shape (2, 2) [m^2/s].
        issue_time: time the forecast was issued (the wander is zero there) [s].
    """

    cell_id: int
    times: np.ndarray
    centers: np.ndarray
    shape_matrices: np.ndarray
    altitude: float
    protected_radius: float
    vertical_semi_axis: float
    diffusion: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    issue_time: float = -math.inf

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float).reshape(-1)
        centers = np.asarray(self.centers, dtype=float).reshape(-1, 2)
        shapes = np.asarray(self.shape_matrices, dtype=float).reshape(-1, 2, 2)
        if times.size == 0 or centers.shape[0] != times.size or shapes.shape[0] != times.size:
            raise ValueError(
                f"cell {self.cell_id}: times, centres and shapes must have one entry per valid "
                "time"
            )
        if np.any(np.diff(times) <= 0):
            raise ValueError(f"cell {self.cell_id}: valid times must increase")
        diffusion = np.asarray(self.diffusion, dtype=float).reshape(2, 2)
        values: list[np.ndarray | list[float]] = [
            times,
            centers,
            shapes,
            diffusion,
            [self.altitude, self.protected_radius, self.vertical_semi_axis],
        ]
        if not all(np.all(np.isfinite(v)) for v in values):
            raise ValueError(f"cell {self.cell_id}: non-finite forecast value")
        if self.protected_radius < 0 or self.vertical_semi_axis < 0:
            raise ValueError(
                f"cell {self.cell_id}: protected radius and vertical semi-axis must be >= 0"
            )
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "shape_matrices", shapes)
        object.__setattr__(self, "diffusion", 0.5 * (diffusion + diffusion.T))
        if math.isinf(self.issue_time):
            object.__setattr__(self, "issue_time", float(times[0]))

    def center_at(self, times: np.ndarray) -> np.ndarray:
        """Nominal centre at ``times`` (k,) -> (k, 2) [m]: linear between valid times, extrapolated
        with the last drift beyond the horizon (and the first before the issue time)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if self.times.size == 1:
            return np.repeat(self.centers, t.size, axis=0)
        east = _interpolate(t, self.times, self.centers[:, 0])
        north = _interpolate(t, self.times, self.centers[:, 1])
        return np.stack([east, north], axis=1)

    def shape_at(self, time: float) -> np.ndarray:
        """Shape matrix of the valid time nearest ``time`` [s], shape (2, 2)."""
        return self.shape_matrices[int(np.argmin(np.abs(self.times - time)))]

    def wander(self, time: float) -> float:
        """Standard deviation of the true centre about the forecast one along its widest axis at
        ``time`` [m]."""
        spread = float(np.max(np.linalg.eigvalsh(self.diffusion)))
        return math.sqrt(max(spread, 0.0) * max(time - self.issue_time, 0.0))

    def obstacle_at(self, time: float, margin_sigmas: float = 0.0) -> EllipsoidObstacle:
        """The cell at ``time`` as a planner obstacle, inflated by its protected radius plus
        ``margin_sigmas`` standard deviations of the centre's wander."""
        radius = self.protected_radius + margin_sigmas * self.wander(time)
        cell = _CellAt(
            self.cell_id,
            self.center_at(np.array([time]))[0],
            self.altitude,
            self.shape_at(time),
            radius,
            self.vertical_semi_axis,
        )
        return EllipsoidObstacle.from_storm_cell(cell)


@dataclass(frozen=True)
class _CellAt:
    """What :meth:`EllipsoidObstacle.from_storm_cell` reads from a cell."""

    cell_id: int
    center: np.ndarray
    altitude: float
    shape_matrix: np.ndarray
    protected_radius: float
    vertical_semi_axis: float


def _interpolate(t: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    inside = np.interp(t, times, values)
    before = values[0] + (t - times[0]) * (values[1] - values[0]) / (times[1] - times[0])
    after = values[-1] + (t - times[-1]) * (values[-1] - values[-2]) / (times[-1] - times[-2])
    return np.where(t < times[0], before, np.where(t > times[-1], after, inside))


def cell_tracks(
    times: Sequence[float], snapshots: Sequence[Iterable[Any]], issue_time: float | None = None
) -> tuple[CellTrack, ...]:
    """Group a forecast's snapshots into one track per cell id.

    Args:
        times: valid time of each snapshot [s].
        snapshots: cells at each time; each cell has ``cell_id``, ``center`` (2,),
            ``altitude``, ``shape_matrix`` (2, 2), ``protected_radius``,
            ``vertical_semi_axis`` and ``diffusion`` (2, 2) (an ``atm_common.weather.StormCell``).
        issue_time: the forecast's issue time [s] (default: its first valid time).

    Returns:
        Tracks ordered by cell id; a cell missing from some snapshots is tracked over the
        snapshots that have it.

    Raises:
        ValueError: inconsistent or non-finite cells.
    """
    grouped: dict[int, list[tuple[float, Any]]] = {}
    for time, cells in zip(times, snapshots):
        for cell in cells:
            grouped.setdefault(int(cell.cell_id), []).append((float(time), cell))
    tracks = []
    for cell_id in sorted(grouped):
        entries = grouped[cell_id]
        first = entries[0][1]
        tracks.append(
            CellTrack(
                cell_id=cell_id,
                times=np.array([t for t, _ in entries]),
                centers=np.array([np.asarray(c.center, dtype=float)[:2] for _, c in entries]),
                shape_matrices=np.array(
                    [np.asarray(c.shape_matrix, dtype=float).reshape(2, 2) for _, c in entries]
                ),
                altitude=float(first.altitude),
                protected_radius=float(first.protected_radius),
                vertical_semi_axis=float(first.vertical_semi_axis),
                diffusion=np.asarray(
                    getattr(first, "diffusion", np.zeros((2, 2))), dtype=float
                ).reshape(2, 2),
                issue_time=float(times[0]) if issue_time is None else float(issue_time),
            )
        )
    return tuple(tracks)


def quadratic_forms(
    track: CellTrack, times: np.ndarray, positions: np.ndarray, margin_sigmas: float = 0.0
) -> np.ndarray:
    """(z(t) - c(t))^T M (z(t) - c(t)) of the inflated moving cell along a path, shape (k,); < 1
    inside.

    Args:
        track: the cell.
        times: absolute times of the path points, shape (k,) [s].
        positions: (east, north, altitude) at those times, shape (k, 3) [m].
        margin_sigmas: wander margin added to the protected radius (see the module doc).
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    positions = np.asarray(positions, dtype=float).reshape(times.size, 3)
    centers = track.center_at(times)
    values = np.empty(times.size)
    # The shape changes only at valid times: evaluate one inflated obstacle per nearest valid time.
    nearest = np.argmin(np.abs(times[:, None] - track.times[None, :]), axis=1)
    for index in np.unique(nearest):
        rows = nearest == index
        obstacle = track.obstacle_at(float(track.times[index]), margin_sigmas)
        offsets = positions[rows].copy()
        offsets[:, :2] -= centers[rows]
        offsets[:, 2] -= track.altitude
        values[rows] = np.einsum("ni,ij,nj->n", offsets, obstacle.shape_matrix, offsets)
    return values


def encounter_obstacles(
    tracks: Sequence[CellTrack],
    times: np.ndarray,
    positions: np.ndarray,
    corridor: float,
    margin_sigmas: float = 0.0,
) -> tuple[EllipsoidObstacle, ...]:
    """Each relevant cell frozen at its encounter time with the path (see the module doc).

    Args:
        tracks: the forecast cells.
        times: absolute times of the path, shape (k,) [s].
        positions: (east, north, altitude) on the path, shape (k, 3) [m].
        corridor: cells whose inflated boundary stays farther than this from the path are
            left out [m] (they cannot shape the plan, and fewer obstacles mean a smaller NLP).
        margin_sigmas: wander margin added to the protected radius.

    Returns:
        One inflated obstacle per cell kept, ordered by encounter time.
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    positions = np.asarray(positions, dtype=float).reshape(times.size, 3)
    kept = []
    for track in tracks:
        q = quadratic_forms(track, times, positions, margin_sigmas)
        index = int(np.argmin(q))
        obstacle = track.obstacle_at(float(times[index]), margin_sigmas)
        # Distance from the boundary: q scales with distance^2, the semi-minor axis sets the scale.
        semi_minor = 1.0 / np.sqrt(np.max(np.linalg.eigvalsh(obstacle.shape_matrix[:2, :2])))
        if (np.sqrt(q[index]) - 1.0) * semi_minor <= corridor:
            kept.append((float(times[index]), obstacle))
    kept.sort(key=lambda entry: entry[0])
    return tuple(obstacle for _, obstacle in kept)


@dataclass(frozen=True)
class Clearance:
    """A path against moving cells.

    Attributes:
        clear: no inflated cell contains a path point at its time.
        smallest_form: min over cells and time of the quadratic form (< 1 inside; inf if no cells).
        closest_cell: id of the cell reaching it (-1 if no cells).
        first_violation: absolute time of the first point inside a cell [s] (None if clear).
    """

    clear: bool
    smallest_form: float
    closest_cell: int
    first_violation: float | None


def clearance(
    tracks: Sequence[CellTrack],
    times: np.ndarray,
    positions: np.ndarray,
    margin_sigmas: float = 0.0,
) -> Clearance:
    """The time-consistent check of a path (absolute times (k,) [s], positions (k, 3) [m]) against
    the cells inflated by their protected radius (plus ``margin_sigmas`` of wander)."""
    smallest, closest, first = np.inf, -1, None
    for track in tracks:
        q = quadratic_forms(track, times, positions, margin_sigmas)
        if q.size and float(np.min(q)) < smallest:
            smallest, closest = float(np.min(q)), track.cell_id
        inside = np.flatnonzero(q < 1.0)
        if inside.size and (first is None or times[inside[0]] < first):
            first = float(times[inside[0]])
    return Clearance(
        clear=first is None, smallest_form=smallest, closest_cell=closest, first_violation=first
    )
