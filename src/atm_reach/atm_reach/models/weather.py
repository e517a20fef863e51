"""Aircraft trajectory planning through stochastic hazardous weather (thesis section 4.2).

The aircraft (Eq. 4.16, SI units): ``x1' = x1 + dt s cos x3 + w1``, ``x2' = x2 + dt s sin x3
+ w2``, ``x3' = x3 + dt a + w3``, ``a in {0, -a_bar, +a_bar}`` (straight, right, left),
``w ~ N(0, diag(s_p^2, s_p^2, s_h^2))``; thesis: dt = 1 min, s = 7.1 km/min, a_bar = 0.3
rad/min, Sigma_w = diag(0.25 km^2, 0.25 km^2, 0.05 rad^2).

A storm cell is a stochastic ellipse (Example 4.1, Eq. 4.2-4.3) with the semantics of
:class:`atm_common.weather.StormTruth`: the centre moves with the forecast drift ``b`` plus
Gaussian noise of covariance rate ``Q`` (so ``c_k ~ N(m_k, Q t_k)`` at lead time ``t_k``,
``m_k`` the forecast centre, linear between forecasts), the shape is the forecast ``M``
(linear between forecasts, Eq. 4.3) turned by ``theta ~ U[-a, a]`` drawn afresh for every
step after the first (``theta = 0`` at ``k = 0``, the centre known then), and the no-fly
set is the ellipse dilated by the protected radius (Minkowski sum with a disk, Eq. 4.17).

Case study 1 (state extension, deterministic sets in relative coordinates): the state is
the aircraft relative to the cell's centre, ``xbar = x - c``; it moves with
``dt s (cos, sin) - b dt`` and noise ``w - eta`` (``eta ~ N(0, Q dt)``, the thesis's
``Sigma_eta = I`` km^2 per step), heading unchanged. ``K = K1 \\ K2``, ``K' = K1 \\ E`` with
``E = E(0, M) + C(0, 8 km)``, ``theta = 0``; grid 161 x 67 x 20 on K1.

Case study 2 (independent stochastic set process, Theorem 4.1): absolute position; target
``K`` a box around a waypoint, ``K'_k = Box \\ Xi_k``; covering functions ``p_Xi_k`` of the
no-fly set of every forecast cell (cells independent: ``p = 1 - prod(1 - p_i)``), then
``r_k = 1_K (1 - p_k)`` (a target covered by the storm is no success) and
``c_k = 1_{Box \\ K} (1 - p_k)``. Grid 201 x 101 x 40 on the box.

Covering functions are Monte Carlo estimates over the rotation angle with the Gaussian
centre noise integrated exactly (a Rao-Blackwellised estimator of
``P(x in Xi_k) = E_theta E_c 1[x in c + R(theta) (E + D)]``): the dilated ellipse is
rasterised once (a distance transform on a fine raster), averaged over
``n_rotation_samples`` stratified angles, blurred by the centre's Gaussian with an FFT,
and read off at the grid nodes. The test suite checks it against direct sampling of
``atm_common.weather.StormTruth``.

Leaving the grid is leaving the safe box in both case studies: ``exit_value = 0`` is
then exact, not a convention.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ..dp import DPResult, maxmin_reach_avoid, stochastic_set_reach_avoid
from ..grid import Axis, Grid
from ..kernels import (
    MAX_TAIL_MASS,
    Integration,
    axis_window,
    check_tail_mass,
    circulant,
    circulant_tail,
)

KM = 1000.0
MINUTE = 60.0


@dataclass(frozen=True)
class CellForecast:
    """One storm cell as forecast at several lead times (SI; cf. ``atm_common.weather.StormCell``).

    Attributes:
        lead_times: shape (L,), increasing, first 0 [s].
        centers: forecast centres m(t), shape (L, 2) [m].
        shape_matrices: forecast M(t), shape (L, 2, 2) [1/m^2].
        diffusion: Q, covariance rate of the true centre, shape (2, 2) [m^2/s].
        rotation_bound: a [rad].
        protected_radius: [m].
        cell_id: identifier.
    """

    lead_times: np.ndarray
    centers: np.ndarray
    shape_matrices: np.ndarray
    diffusion: np.ndarray
    rotation_bound: float
    protected_radius: float
    cell_id: int = 0

    def __post_init__(self) -> None:
        lead = np.asarray(self.lead_times, dtype=float)
        centers = np.asarray(self.centers, dtype=float).reshape(-1, 2)
        shapes = np.asarray(self.shape_matrices, dtype=float).reshape(-1, 2, 2)
        if lead.ndim != 1 or len(lead) < 1 or lead[0] != 0.0 or np.any(np.diff(lead) <= 0):
            raise ValueError("forecast lead times must start at 0 and increase")
        if centers.shape[0] != len(lead) or shapes.shape[0] != len(lead):
            raise ValueError("one centre and one shape matrix per lead time")
        object.__setattr__(self, "lead_times", lead)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "shape_matrices", shapes)
        object.__setattr__(
            self, "diffusion", np.asarray(self.diffusion, dtype=float).reshape(2, 2)
        )

    @classmethod
    def from_storm_cells(
        cls, forecast: Sequence[Sequence], lead_times: Sequence[float], index: int
    ) -> CellForecast:
        """From ``atm_common.weather.StormTruth.forecast(lead_times)`` (a list per lead time of
        StormCell)."""
        cells = [step[index] for step in forecast]
        first = cells[0]
        return cls(
            np.asarray(lead_times, dtype=float),
            np.array([c.center for c in cells]),
            np.array([c.shape_matrix for c in cells]),
            first.diffusion,
            first.rotation_bound,
            first.protected_radius,
            first.cell_id,
        )

    def at(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Nominal centre [m] and shape matrix [1/m^2] at lead time ``time_s`` (linear; held after
        the last)."""
        if len(self.lead_times) == 1:
            return self.centers[0] + 0.0, self.shape_matrices[0] + 0.0
        center = np.array(
            [
                np.interp(time_s, self.lead_times, self.centers[:, i], right=np.nan)
                for i in range(2)
            ]
        )
        if np.any(np.isnan(center)):  # beyond the last forecast: keep the last drift
            drift = (self.centers[-1] - self.centers[-2]) / (
                self.lead_times[-1] - self.lead_times[-2]
            )
            center = self.centers[-1] + drift * (time_s - self.lead_times[-1])
        t = np.clip(time_s, self.lead_times[0], self.lead_times[-1])
        shape = np.array(
            [
                [np.interp(t, self.lead_times, self.shape_matrices[:, i, j]) for j in range(2)]
                for i in range(2)
            ]
        )
        return center, shape

    def to_dict(self) -> dict:
        return {
            "lead_times": self.lead_times.tolist(),
            "centers": self.centers.tolist(),
            "shape_matrices": self.shape_matrices.tolist(),
            "diffusion": self.diffusion.tolist(),
            "rotation_bound": float(self.rotation_bound),
            "protected_radius": float(self.protected_radius),
            "cell_id": int(self.cell_id),
        }

    @classmethod
    def from_dict(cls, data: dict) -> CellForecast:
        return cls(**data)


def thesis_cell(drift_per: str = "minute") -> CellForecast:
    """The forecast cell of Example 4.1 / Fig. 4.3: m = (3675, 775) km, M = diag(0.0028, 0.0278)
    km^-2, b = (7.1, 6.4) km, Sigma_eta = I km^2 per minute, a = pi / 6, protected radius 8 km.

    Args:
        drift_per: ``"minute"`` reads b as km per minute (the thesis's definition of b_t,
            "the incremental motion of the center per minute"); ``"forecast_interval"``
            reads it as km per 5-minute forecast interval (the other plausible reading).
    """
    per = MINUTE if drift_per == "minute" else 5.0 * MINUTE
    if drift_per not in ("minute", "forecast_interval"):
        raise ValueError(f"drift_per must be 'minute' or 'forecast_interval', got {drift_per!r}")
    drift = np.array([7.1, 6.4]) * KM / per
    lead = np.arange(0.0, 31.0, 5.0) * MINUTE
    center = np.array([3675.0, 775.0]) * KM
    shape = np.diag([0.0028, 0.0278]) / KM**2
    return CellForecast(
        lead,
        center + lead[:, None] * drift,
        np.repeat(shape[None], len(lead), axis=0),
        np.eye(2) * KM**2 / MINUTE,
        np.pi / 6.0,
        8.0 * KM,
    )


@dataclass(frozen=True)
class AircraftParameters:
    """Aircraft model of Eq. 4.16 (SI).

    Attributes:
        time_step: dt [s] (thesis 1 min).
        speed: s [m/s] (thesis 7.1 km/min).
        turn_rate: a_bar [rad/s] (thesis 0.3 rad/min).
        position_noise_std: per-axis std of w1, w2 per step [m] (thesis sqrt(0.25) km).
        heading_noise_std: std of w3 per step [rad] (thesis sqrt(0.05)).
    """

    time_step: float = MINUTE
    speed: float = 7.1 * KM / MINUTE
    turn_rate: float = 0.3 / MINUTE
    position_noise_std: float = 0.5 * KM
    heading_noise_std: float = float(np.sqrt(0.05))

    @property
    def actions(self) -> np.ndarray:
        """Turn rates [rad/s]: straight, right, left. Shape (3,)."""
        return np.array([0.0, -self.turn_rate, self.turn_rate])


class PlanarOperator:
    """``H(x, a, J)`` for the translation-invariant aircraft kernel of Eq. 4.16.

    The position step depends only on the current heading, the heading step only on
    the action; so ``H`` is a heading circulant per action (a dense ``n3 x n3`` product),
    then, per current heading node, one 1-D stencil along x1 and one along x2 with
    ``exit_value`` padding outside the domain. No matrix of the state-space size is
    ever built.

    Args:
        grid: (x1, x2, x3) grid, x3 periodic.
        aircraft: the model.
        drift: extra constant displacement per step [m] (case study 1: ``-b dt``).
        position_noise_std: total per-axis std per step [m] (defaults to the aircraft's).
        exit_value: value of leaving the domain.
        integration, window: kernel scheme and position window width.
        max_tail_mass: bound on the probability lumped per step onto the windows' end nodes;
            above it the operator raises :class:`atm_reach.kernels.KernelTruncationError`.
    """

    def __init__(
        self,
        grid: Grid,
        aircraft: AircraftParameters,
        drift: tuple[float, float] | np.ndarray = (0.0, 0.0),
        position_noise_std: float | None = None,
        exit_value: float = 0.0,
        integration: str = "linear",
        window: int = 8,
        max_tail_mass: float = MAX_TAIL_MASS,
    ) -> None:
        started = time.perf_counter()
        self.grid = grid
        self.exit_value = float(exit_value)
        self.n_control = len(aircraft.actions)
        self.n_disturbance = 1
        integration = Integration(integration)
        axis1, axis2, axis3 = grid.axes
        std = aircraft.position_noise_std if position_noise_std is None else position_noise_std
        headings = axis3.points
        self._kernels = [
            np.ascontiguousarray(
                circulant(
                    axis3, aircraft.time_step * a, aircraft.heading_noise_std, integration
                ).astype(np.float32)
            )
            for a in aircraft.actions
        ]
        heading_tail = max(
            circulant_tail(axis3, aircraft.time_step * a, aircraft.heading_noise_std, integration)
            for a in aircraft.actions
        )
        step1 = aircraft.time_step * aircraft.speed * np.cos(headings) + drift[0]
        step2 = aircraft.time_step * aircraft.speed * np.sin(headings) + drift[1]
        self._w1 = axis_window(
            step1 / axis1.spacing, np.full(axis3.n, std / axis1.spacing), window, integration
        )
        self._w2 = axis_window(
            step2 / axis2.spacing, np.full(axis3.n, std / axis2.spacing), window, integration
        )
        self._pad = (
            int(
                max(
                    np.abs(self._w1.start).max(),
                    np.abs(self._w1.start + window).max(),
                    np.abs(self._w2.start).max(),
                    np.abs(self._w2.start + window).max(),
                )
            )
            + 1
        )
        tail = float(self._w1.tail.max() + self._w2.tail.max() + heading_tail)
        check_tail_mass(
            tail,
            max_tail_mass,
            f"planar aircraft kernel ({window} position nodes, std {std:.4g} m on "
            f"{axis1.spacing:.4g} x {axis2.spacing:.4g} m cells)",
        )
        self._diagnostics = {
            "operator": "planar (heading circulant x separable position stencils)",
            "max_tail_mass_per_step": tail,
            "tail_mass_bound": float(max_tail_mass),
            "kernel_build_s": time.perf_counter() - started,
            "dtype": "float32",
        }

    def expectations(self, values: np.ndarray, exit_value: float | None = None) -> np.ndarray:
        """``H(x, a, values)``, shape (3, 1, n1, n2, n3) float32 (exit_value defaults to the
        operator's)."""
        exit_value = self.exit_value if exit_value is None else float(exit_value)
        n1, n2, n3 = self.grid.shape
        pad = self._pad
        heading_major = np.ascontiguousarray(
            np.moveaxis(np.asarray(values, dtype=np.float32), 2, 0)
        ).reshape(n3, -1)
        result = np.empty((self.n_control, 1, n1, n2, n3), dtype=np.float32)
        padded = np.full((n3, n1 + 2 * pad, n2 + 2 * pad), exit_value, dtype=np.float32)
        along1 = np.empty((n3, n1, n2 + 2 * pad), dtype=np.float32)
        out = np.empty((n3, n1, n2), dtype=np.float32)
        for a, kernel in enumerate(self._kernels):
            padded[:, pad : pad + n1, pad : pad + n2] = (kernel @ heading_major).reshape(
                n3, n1, n2
            )
            for k in range(n3):
                slab, target = padded[k], along1[k]
                start = pad + int(self._w1.start[k])
                target[...] = 0.0
                for t, w in enumerate(self._w1.weights[k]):
                    if w:
                        target += np.float32(w) * slab[start + t : start + t + n1]
                start = pad + int(self._w2.start[k])
                row, final = along1[k], out[k]
                final[...] = 0.0
                for t, w in enumerate(self._w2.weights[k]):
                    if w:
                        final += np.float32(w) * row[:, start + t : start + t + n2]
            result[a, 0] = np.moveaxis(out, 0, 2)
        return result

    def diagnostics(self) -> dict:
        return dict(self._diagnostics)


def _ellipse_boundary(shape_matrix: np.ndarray, n: int = 4096) -> np.ndarray:
    """Points on the ellipse x^T M x = 1 (centred at 0), shape (n, 2)."""
    eigenvalues, eigenvectors = np.linalg.eigh(shape_matrix)
    angle = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    unit = np.stack([np.cos(angle), np.sin(angle)], axis=1) / np.sqrt(eigenvalues)
    return unit @ eigenvectors.T


def dilated_ellipse_contains(
    points: np.ndarray, center: np.ndarray, shape_matrix: np.ndarray, radius: float
) -> np.ndarray:
    """Whether points lie in ``E(center, M) + disk(radius)`` (distance to the ellipse <= radius).

    Args:
        points: shape (..., 2) [m].

    Returns:
        Boolean, shape (...). The boundary is sampled at 4096 points (error < 1 m for
        the thesis's cells).
    """
    points = np.asarray(points, dtype=float)
    offsets = points.reshape(-1, 2) - center
    inside = np.einsum("ni,ij,nj->n", offsets, shape_matrix, offsets) <= 1.0
    if radius > 0:
        distance, _ = cKDTree(_ellipse_boundary(shape_matrix)).query(offsets[~inside])
        near = np.zeros(len(offsets), dtype=bool)
        near[~inside] = distance <= radius
        inside |= near
    return inside.reshape(points.shape[:-1])


@dataclass
class _ShapeAverage:
    """Rotation-averaged indicator of a dilated ellipse on a square raster centred at 0."""

    spacing: float
    half_extent: float
    average: np.ndarray


def _rotation_average(
    shape_matrix: np.ndarray,
    radius: float,
    rotation_bound: float,
    n_samples: int,
    rng: np.random.Generator,
    spacing: float,
    margin: float,
) -> _ShapeAverage:
    """Monte Carlo average over theta ~ U[-a, a] (stratified) of 1[z in R(theta) (E + D)].

    The dilated ellipse is rasterised once at ``spacing / 4`` by a Euclidean distance
    transform; each rotated copy is read from it at the raster nodes by nearest lookup.
    """
    eigenvalues = np.linalg.eigvalsh(shape_matrix)
    reach = 1.0 / np.sqrt(eigenvalues.min()) + radius
    fine = spacing / 4.0
    n_fine = int(np.ceil(reach / fine)) + 2
    axis_fine = np.arange(-n_fine, n_fine + 1) * fine
    fx, fy = np.meshgrid(axis_fine, axis_fine, indexing="ij")
    quad = (
        shape_matrix[0, 0] * fx**2 + 2 * shape_matrix[0, 1] * fx * fy + shape_matrix[1, 1] * fy**2
    )
    distance = ndimage.distance_transform_edt(quad > 1.0, sampling=fine)
    body = distance <= radius
    half_extent = reach + margin
    n_half = int(np.ceil(half_extent / spacing))
    axis_coarse = np.arange(-n_half, n_half + 1) * spacing
    zx, zy = np.meshgrid(axis_coarse, axis_coarse, indexing="ij")
    if rotation_bound > 0 and n_samples > 0:
        strata = (np.arange(n_samples) + rng.random(n_samples)) / n_samples
        angles = -rotation_bound + 2.0 * rotation_bound * strata
    else:
        angles = np.zeros(1)
    average = np.zeros(zx.shape)
    for theta in angles:
        c, s = np.cos(theta), np.sin(theta)
        bx, by = c * zx + s * zy, -s * zx + c * zy  # R(-theta) z: the body frame
        ix = np.rint(bx / fine).astype(np.int64) + n_fine
        iy = np.rint(by / fine).astype(np.int64) + n_fine
        valid = (ix >= 0) & (ix < body.shape[0]) & (iy >= 0) & (iy < body.shape[1])
        hit = np.zeros(zx.shape, dtype=bool)
        hit[valid] = body[ix[valid], iy[valid]]
        average += hit
    return _ShapeAverage(spacing, n_half * spacing, average / len(angles))


def _gaussian_blur(image: np.ndarray, covariance: np.ndarray, spacing: float) -> np.ndarray:
    """Convolution with N(0, covariance) on a raster (FFT; the raster must hold the blur's
    support)."""
    if not np.any(covariance):
        return image
    n0, n1 = image.shape
    f0 = np.fft.fftfreq(n0, d=spacing) * 2.0 * np.pi
    f1 = np.fft.rfftfreq(n1, d=spacing) * 2.0 * np.pi
    w0, w1 = np.meshgrid(f0, f1, indexing="ij")
    transfer = np.exp(
        -0.5
        * (covariance[0, 0] * w0**2 + 2 * covariance[0, 1] * w0 * w1 + covariance[1, 1] * w1**2)
    )
    return np.fft.irfft2(np.fft.rfft2(image) * transfer, s=image.shape)


def covering_functions(
    cells: Sequence[CellForecast],
    x1: np.ndarray,
    x2: np.ndarray,
    time_step: float,
    n_steps: int,
    n_rotation_samples: int = 256,
    seed: int = 0,
    raster_spacing: float = 250.0,
) -> np.ndarray:
    """Covering functions ``p_Xi_k(x) = P(x in no-fly set at step k)`` on a planar grid.

    Args:
        cells: forecast cells (independent of each other).
        x1, x2: node coordinates [m], shapes (n1,), (n2,).
        time_step: planning step [s]; step k is lead time ``k time_step``.
        n_steps: N; steps 0..N are returned.
        n_rotation_samples: Monte Carlo samples of the rotation angle per shape.
        seed: of the rotation samples.
        raster_spacing: raster of the rotation average and the blur [m].

    Returns:
        Shape (N + 1, n1, n2), float64 in [0, 1]. Step 0 is the exact (deterministic) set.
    """
    rng = np.random.default_rng(seed)
    grid_x, grid_y = np.meshgrid(x1, x2, indexing="ij")
    points = np.stack([grid_x, grid_y], axis=-1)
    free = np.ones((n_steps + 1,) + grid_x.shape)
    for cell in cells:
        center0, shape0 = cell.at(0.0)
        free[0] *= ~dilated_ellipse_contains(points, center0, shape0, cell.protected_radius)
        cache: dict[bytes, _ShapeAverage] = {}
        max_std = np.sqrt(np.linalg.eigvalsh(cell.diffusion * n_steps * time_step).max())
        for k in range(1, n_steps + 1):
            center, shape = cell.at(k * time_step)
            key = np.round(shape, 18).tobytes()
            if key not in cache:
                cache[key] = _rotation_average(
                    shape,
                    cell.protected_radius,
                    cell.rotation_bound,
                    n_rotation_samples,
                    rng,
                    raster_spacing,
                    5.0 * max_std + 2 * raster_spacing,
                )
            average = cache[key]
            blurred = _gaussian_blur(
                average.average, cell.diffusion * k * time_step, average.spacing
            )
            coordinates = (points - center + average.half_extent) / average.spacing
            p = ndimage.map_coordinates(
                blurred,
                [coordinates[..., 0], coordinates[..., 1]],
                order=1,
                mode="constant",
                cval=0.0,
            )
            free[k] *= 1.0 - np.clip(p, 0.0, 1.0)
    return 1.0 - free


@dataclass(frozen=True)
class CaseStudy1Parameters:
    """Section 4.2 case study 1 (SI).

    Attributes:
        aircraft: Eq. 4.16 model.
        horizon_steps: N (thesis 30 min).
        shape_matrix: M of the cell [1/m^2] (Example 4.1's forecast M).
        protected_radius: [m] (8 km).
        drift: b, the cell centre's velocity [m/s] (Example 4.1's b read per minute).
        center_noise_std: per-axis std of eta per step [m] (Sigma_eta = I km^2).
        k1, k2: the boxes (x1 lo, x1 hi, x2 lo, x2 hi) [m]; K = K1 \\ K2.
        shape: grid nodes (thesis 161 x 67 x 20); heading periodic on [-pi, pi).
        integration, window: kernel scheme and position window width.
        max_tail_mass: bound on the kernel's lumped tail per step (refused above it).
    """

    aircraft: AircraftParameters = field(default_factory=AircraftParameters)
    horizon_steps: int = 30
    shape_matrix: tuple = ((0.0028 / KM**2, 0.0), (0.0, 0.0278 / KM**2))
    protected_radius: float = 8.0 * KM
    drift: tuple[float, float] = (7.1 * KM / MINUTE, 6.4 * KM / MINUTE)
    center_noise_std: float = 1.0 * KM
    k1: tuple[float, float, float, float] = (-90.0 * KM, 90.0 * KM, -40.0 * KM, 60.0 * KM)
    k2: tuple[float, float, float, float] = (-69.0 * KM, 89.0 * KM, -24.0 * KM, 40.0 * KM)
    shape: tuple[int, int, int] = (161, 67, 20)
    integration: str = "linear"
    window: int = 10
    max_tail_mass: float = MAX_TAIL_MASS

    def to_dict(self) -> dict:
        data = asdict(self)
        return _listify(data)

    @classmethod
    def from_dict(cls, data: dict) -> CaseStudy1Parameters:
        data = dict(data)
        data["aircraft"] = AircraftParameters(**data["aircraft"])
        return cls(**{k: _tuplify(v) if k != "aircraft" else v for k, v in data.items()})


#: Largest weather grid (nodes in all): 5 million, six times the thesis's 201 x 101 x 40.
MAX_GRID_NODES = 5_000_000


@dataclass(frozen=True)
class CaseStudy2Parameters:
    """Section 4.2 case study 2 (SI).

    Attributes:
        aircraft: Eq. 4.16 model.
        horizon_steps: N (30).
        cells: forecast cells (default: Example 4.1's cell, drift read per minute).
        target: K = (x1 lo, x1 hi, x2 lo, x2 hi) [m] (thesis [3742, 3768] x [752, 778] km).
        box: the safe box and grid domain [m] (thesis [3600, 3800] x [750, 850] km).
        shape: grid nodes (thesis 201 x 101 x 40); heading periodic on [-pi, pi).
        n_rotation_samples, seed: Monte Carlo of the covering functions.
        integration, window: kernel scheme and position window width.
        max_tail_mass: bound on the kernel's lumped tail per step (refused above it).
        raster_spacing: raster of the covering functions' rotation average and blur [m]
            (a fraction of the grid spacing is enough).
    """

    aircraft: AircraftParameters = field(default_factory=AircraftParameters)
    horizon_steps: int = 30
    cells: tuple[CellForecast, ...] = field(default_factory=lambda: (thesis_cell("minute"),))
    target: tuple[float, float, float, float] = (3742.0 * KM, 3768.0 * KM, 752.0 * KM, 778.0 * KM)
    box: tuple[float, float, float, float] = (3600.0 * KM, 3800.0 * KM, 750.0 * KM, 850.0 * KM)
    shape: tuple[int, int, int] = (201, 101, 40)
    n_rotation_samples: int = 256
    seed: int = 0
    integration: str = "linear"
    window: int = 6
    max_tail_mass: float = MAX_TAIL_MASS
    raster_spacing: float = 250.0

    def check_grid(self) -> None:
        """Raise ValueError naming what is wrong with ``box``, ``target`` or ``shape``.

        The box must be ordered with positive extent, the target ordered and inside it, and
        the grid at least 3 nodes per axis and at most ``MAX_GRID_NODES`` nodes in all (the
        value function, its next step and the kernels hold several float64 arrays of that size).
        """

        def ordered(name: str, values: tuple) -> tuple[float, ...]:
            values = tuple(float(v) for v in values)
            if len(values) != 4 or not all(math.isfinite(v) for v in values):
                raise ValueError(
                    f"{name} must be 4 finite numbers [east_min, east_max, north_min, north_max] "
                    "[m], "
                    f"got {list(values)}"
                )
            if not (values[0] < values[1] and values[2] < values[3]):
                raise ValueError(
                    f"{name} {list(values)} is not ordered (east_min < east_max, north_min < "
                    "north_max)"
                )
            return values

        box, target = ordered("weather_box", self.box), ordered("weather_target", self.target)
        if not (
            box[0] <= target[0]
            and target[1] <= box[1]
            and box[2] <= target[2]
            and target[3] <= box[3]
        ):
            raise ValueError(
                f"weather_target {list(target)} is not inside weather_box {list(box)}"
            )
        if len(self.shape) != 3 or any(int(n) != n or n < 3 for n in self.shape):
            raise ValueError(
                "weather_shape must be 3 integers >= 3 (east, north, heading), got "
                f"{list(self.shape)}"
            )
        nodes = math.prod(int(n) for n in self.shape)
        if nodes > MAX_GRID_NODES:
            raise ValueError(
                f"weather_shape {list(self.shape)} has {nodes:,} nodes, more than "
                f"{MAX_GRID_NODES:,}"
            )

    def to_dict(self) -> dict:
        data = {k: v for k, v in asdict(self).items() if k != "cells"}
        data["cells"] = [cell.to_dict() for cell in self.cells]
        return _listify(data)

    @classmethod
    def from_dict(cls, data: dict) -> CaseStudy2Parameters:
        data = dict(data)
        data["aircraft"] = AircraftParameters(**data["aircraft"])
        data["cells"] = tuple(CellForecast.from_dict(cell) for cell in data["cells"])
        return cls(
            **{k: _tuplify(v) if k not in ("aircraft", "cells") else v for k, v in data.items()}
        )


def _listify(value):
    if isinstance(value, dict):
        return {k: _listify(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_listify(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _tuplify(value):
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    return value


def _planar_grid(
    x1: tuple[float, float], x2: tuple[float, float], shape: tuple[int, int, int]
) -> Grid:
    return Grid(
        (
            Axis(x1[0], x1[1], shape[0], name="x1", unit="m"),
            Axis(x2[0], x2[1], shape[1], name="x2", unit="m"),
            Axis(-np.pi, np.pi, shape[2], periodic=True, name="x3", unit="rad"),
        )
    )


@dataclass
class WeatherSolution:
    """A solved weather problem: grid, DP result (success probabilities), diagnostics."""

    grid: Grid
    result: DPResult
    operator_diagnostics: dict
    covering: np.ndarray | None = None
    timings: dict = field(default_factory=dict)


def case_study_1_sets(
    grid: Grid, parameters: CaseStudy1Parameters
) -> tuple[np.ndarray, np.ndarray]:
    """(target K = K1 \\ K2, safe K' = K1 \\ E) on the grid's nodes, shape grid.shape (bool)."""
    states = grid.states()
    x1, x2 = states[..., 0], states[..., 1]
    lo1, hi1, lo2, hi2 = parameters.k2
    in_k2 = (x1 >= lo1) & (x1 <= hi1) & (x2 >= lo2) & (x2 <= hi2)
    planar = np.stack(
        [
            grid.points(0)[:, None].repeat(grid.shape[1], 1),
            grid.points(1)[None, :].repeat(grid.shape[0], 0),
        ],
        axis=-1,
    )
    storm = dilated_ellipse_contains(
        planar, np.zeros(2), np.asarray(parameters.shape_matrix), parameters.protected_radius
    )
    storm = np.broadcast_to(storm[..., None], grid.shape)
    target = ~in_k2
    safe = ~storm
    return target & safe, safe


def solve_case_study_1(
    parameters: CaseStudy1Parameters, progress: Callable[[int], None] | None = None
) -> WeatherSolution:
    """Reach-avoid on the relative state (Theorem 3.1 with a single player)."""
    k1 = parameters.k1
    grid = _planar_grid((k1[0], k1[1]), (k1[2], k1[3]), parameters.shape)
    aircraft = parameters.aircraft
    total_std = float(np.hypot(aircraft.position_noise_std, parameters.center_noise_std))
    operator = PlanarOperator(
        grid,
        aircraft,
        drift=-np.asarray(parameters.drift) * aircraft.time_step,
        position_noise_std=total_std,
        exit_value=0.0,
        integration=parameters.integration,
        window=parameters.window,
        max_tail_mass=parameters.max_tail_mass,
    )
    target, safe = case_study_1_sets(grid, parameters)
    result = maxmin_reach_avoid(
        operator, target, safe, parameters.horizon_steps, progress=progress
    )
    return WeatherSolution(grid, result, operator.diagnostics())


def solve_case_study_2(
    parameters: CaseStudy2Parameters, progress: Callable[[int], None] | None = None
) -> WeatherSolution:
    """Covering functions by Monte Carlo, then Theorem 4.1's recursion (Eq. 4.10)."""
    started = time.perf_counter()
    box = parameters.box
    grid = _planar_grid((box[0], box[1]), (box[2], box[3]), parameters.shape)
    aircraft = parameters.aircraft
    covering = covering_functions(
        parameters.cells,
        grid.points(0),
        grid.points(1),
        aircraft.time_step,
        parameters.horizon_steps,
        parameters.n_rotation_samples,
        parameters.seed,
        parameters.raster_spacing,
    )
    covering_s = time.perf_counter() - started
    operator = PlanarOperator(
        grid,
        aircraft,
        exit_value=0.0,
        integration=parameters.integration,
        window=parameters.window,
        max_tail_mass=parameters.max_tail_mass,
    )
    x1, x2 = grid.points(0)[:, None], grid.points(1)[None, :]
    lo1, hi1, lo2, hi2 = parameters.target
    in_target = ((x1 >= lo1) & (x1 <= hi1) & (x2 >= lo2) & (x2 <= hi2)).astype(float)
    free = 1.0 - covering
    target_cover = (in_target * free)[..., None]
    safe_cover = free[..., None]
    result = stochastic_set_reach_avoid(
        operator, target_cover, safe_cover, parameters.horizon_steps, progress=progress
    )
    return WeatherSolution(
        grid,
        result,
        operator.diagnostics(),
        covering,
        {"covering_s": covering_s, "total_s": time.perf_counter() - started},
    )


def with_cells(
    parameters: CaseStudy2Parameters, cells: Sequence[CellForecast]
) -> CaseStudy2Parameters:
    """Case study 2 with a new forecast (what the node does on every forecast)."""
    return replace(parameters, cells=tuple(cells))


@dataclass(frozen=True)
class WeatherVariant:
    """One reading of a section 4.2 case study, with the thesis's figure it is compared to.

    Attributes:
        name: registry key.
        case_study: 1 (Fig. 4.5, relative state) or 2 (Fig. 4.6, Theorem 4.1).
        figure: what the thesis reports.
        thesis: the thesis's success probability at the reference state.
        reference_state: (x1 [m], x2 [m], x3 [rad]) of that figure.
        reading: how the unstated or ambiguous part was read.
        default: whether the registered problem (``weather-cs1`` / ``weather-cs2``) uses it.
        difference: why the value differs from the thesis's, as far as known.
        overrides: fields replaced in the case study's default parameters.
    """

    name: str
    case_study: int
    figure: str
    thesis: float
    reference_state: tuple[float, float, float]
    reading: str
    default: bool
    difference: str
    overrides: dict[str, Any] = field(default_factory=dict)

    def parameters(self) -> CaseStudy1Parameters | CaseStudy2Parameters:
        """The case study's parameters in this reading."""
        base: CaseStudy1Parameters | CaseStudy2Parameters = (
            CaseStudy1Parameters() if self.case_study == 1 else CaseStudy2Parameters()
        )
        return replace(base, **self.overrides)


_CS1_STATE = (-60.0 * KM, -10.0 * KM, -0.1571)
_CS2_STATE = (3620.0 * KM, 830.0 * KM, -0.0785)
_CS1 = "Fig. 4.5: case study 1 success at (-60 km, -10 km, -0.1571)"
_CS2 = "Fig. 4.6: case study 2 success at (3620 km, 830 km, -0.0785)"
#: K centred on the stated waypoint (3700, 800) km with the stated box's 26 km sides.
WAYPOINT_TARGET = (3687.0 * KM, 3713.0 * KM, 787.0 * KM, 813.0 * KM)

#: The readings of the case studies. Defaults follow the thesis's words where they are
#: unambiguous: b_t is "the incremental motion of the center per minute" (Example 4.1), and
#: case study 2's K is the stated box [3742, 3768] x [752, 778] km. Case study 1 states no
#: motion of its cell at all: its default borrows Example 4.1's b, and that is a choice.
WEATHER_VARIANTS: dict[str, WeatherVariant] = {
    v.name: v
    for v in (
        WeatherVariant(
            "cs1-drift-per-minute",
            1,
            _CS1,
            0.8308,
            _CS1_STATE,
            "cell moving with Example 4.1's b = (7.1, 6.4) km per minute (case study 1 states "
            "no motion)",
            True,
            "under this drift the reference state succeeds almost surely; an 83 % needs a cell "
            "closing on the aircraft at 3.5-4.5 km/min, which nothing stated gives",
            {"drift": (7.1 * KM / MINUTE, 6.4 * KM / MINUTE)},
        ),
        WeatherVariant(
            "cs1-drift-per-5-min",
            1,
            _CS1,
            0.8308,
            _CS1_STATE,
            "b read per 5-minute forecast interval",
            False,
            "as above: a slower receding cell changes little",
            {"drift": (7.1 * KM / (5 * MINUTE), 6.4 * KM / (5 * MINUTE))},
        ),
        WeatherVariant(
            "cs1-stationary-cell",
            1,
            _CS1,
            0.8308,
            _CS1_STATE,
            "b = 0 (only the centre's random walk)",
            False,
            "as above",
            {"drift": (0.0, 0.0)},
        ),
        WeatherVariant(
            "cs2-drift-per-minute",
            2,
            _CS2,
            0.933,
            _CS2_STATE,
            "Example 4.1's cell, b per minute as the thesis defines it; K the stated box",
            True,
            "not explained; the thesis does not give its covering-function sampling or kernel "
            "integration, and states the target twice (next rows)",
            {"cells": (thesis_cell("minute"),)},
        ),
        WeatherVariant(
            "cs2-drift-per-5-min",
            2,
            _CS2,
            0.933,
            _CS2_STATE,
            "b read per 5-minute forecast interval; K the stated box",
            False,
            "the other reading of b; closer to the thesis's figure, not chosen for that",
            {"cells": (thesis_cell("forecast_interval"),)},
        ),
        WeatherVariant(
            "cs2-waypoint-target",
            2,
            _CS2,
            0.933,
            _CS2_STATE,
            "b per minute; K centred on the stated waypoint (3700, 800) km, 26 km sides",
            False,
            "the thesis states both the waypoint and a box centred 55 km away at (3755, 765)",
            {"cells": (thesis_cell("minute"),), "target": WAYPOINT_TARGET},
        ),
        WeatherVariant(
            "cs2-drift-per-5-min-waypoint-target",
            2,
            _CS2,
            0.933,
            _CS2_STATE,
            "b per 5-minute interval and K centred on the waypoint (3700, 800) km",
            False,
            "both ambiguities read the other way",
            {"cells": (thesis_cell("forecast_interval"),), "target": WAYPOINT_TARGET},
        ),
    )
}


def variant_value(name: str) -> float:
    """Success probability of a :data:`WEATHER_VARIANTS` reading at its reference state.

    Solves the case study in that reading (seconds) and reads the table's value with the
    full horizon to go, the way the node's lookup does.
    """
    from ..problems import PROBLEMS
    from ..query import PolicyLookup

    variant = WEATHER_VARIANTS[name]
    table = PROBLEMS[f"weather-cs{variant.case_study}"].build(variant.parameters(), None)
    answer = PolicyLookup(table).query(np.array([variant.reference_state]), table.n_steps)
    return float(answer.probability[0])
