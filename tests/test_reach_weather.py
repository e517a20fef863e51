"""Weather avoidance (section 4.2): covering functions, the planar kernel, Theorem 4.1.

Independent truths:

* covering functions against direct sampling of ``atm_common.weather.StormTruth`` (its own
  centre noise and rotation draws, membership in the dilated ellipse computed here from
  a dense boundary polygon), within 4 standard errors plus 0.02 for the rasters;
* the planar operator (heading circulant x separable stencils) against the generic
  product-kernel sparse matrix built from the same per-axis windows;
* Theorem 4.1 with indicator covering functions reduces to Theorem 3.1 (Eq. 4.10 = 3.7);
* case study 2 end to end: the success probability never exceeds the chance that the
  start is free of the storm, equals it in the target, and a new forecast gives a new table.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from atm_common.weather import StormCell, StormTruth
from atm_reach.dp import maxmin_reach_avoid, stochastic_set_reach_avoid
from atm_reach.grid import Axis, Grid
from atm_reach.kernels import Integration, MatrixOperator, axis_window, product_csr
from atm_reach.models.weather import (
    AircraftParameters,
    CaseStudy2Parameters,
    CellForecast,
    PlanarOperator,
    covering_functions,
    solve_case_study_2,
    thesis_cell,
)
from atm_reach.problems import PROBLEMS
from atm_reach.query import PolicyLookup

pytestmark = pytest.mark.unit

KM, MINUTE = 1000.0, 60.0


def inside_dilated(points, center, shape_matrix, radius):
    """Point in ellipse (x-c)^T M (x-c) <= 1 grown by ``radius``: inside it, or within radius of
    its boundary."""
    eigenvalues, eigenvectors = np.linalg.eigh(shape_matrix)
    angles = np.linspace(0, 2 * np.pi, 3000, endpoint=False)
    boundary = (
        center
        + (np.stack([np.cos(angles), np.sin(angles)], 1) / np.sqrt(eigenvalues)) @ eigenvectors.T
    )
    offsets = points - center
    inside = np.einsum("ni,ij,nj->n", offsets, shape_matrix, offsets) <= 1
    near = cKDTree(boundary).query(points)[0] <= radius
    return inside | near


def test_covering_functions_match_storm_truth_sampling():
    cell = thesis_cell("minute")
    storm = StormCell(
        cell_id=1,
        center=cell.centers[0],
        altitude=0.0,
        shape_matrix=cell.shape_matrices[0],
        drift=(cell.centers[1] - cell.centers[0]) / (cell.lead_times[1] - cell.lead_times[0]),
        diffusion=cell.diffusion,
        rotation_bound=cell.rotation_bound,
        protected_radius=cell.protected_radius,
    )
    copies = 4000
    truth = StormTruth([storm] * copies, np.random.default_rng(42))
    # Probe points across the storm's edge at 4 min: on a line past the moved centre.
    steps = 4
    center = cell.centers[0] + steps * MINUTE * storm.drift
    offsets = np.linspace(10.0, 40.0, 13) * KM
    probes = np.stack([center[0] + offsets, np.full(13, center[1] + 5 * KM)], axis=1)
    covering = covering_functions(
        [cell], probes[:, 0], probes[:1, 1], MINUTE, steps, n_rotation_samples=256, seed=1
    )
    for _ in range(steps):
        truth.step(MINUTE)
    truth.resample_rotation()
    # Every copy's true set: truth.centers and the rotation truth.angles of the nominal shape
    # (what StormTruth.cells() returns), tested in each copy's body frame.
    relative = probes[None, :, :] - truth.centers[:, None, :]
    c, s = np.cos(truth.angles)[:, None], np.sin(truth.angles)[:, None]
    body = np.stack(
        [
            c * relative[..., 0] + s * relative[..., 1],
            -s * relative[..., 0] + c * relative[..., 1],
        ],
        -1,
    )
    hits = inside_dilated(
        body.reshape(-1, 2), np.zeros(2), storm.shape_matrix, storm.protected_radius
    )
    sampled = hits.reshape(copies, len(probes)).mean(axis=0)
    ours = covering[steps][:, 0]
    se = np.sqrt(np.maximum(sampled * (1 - sampled), 1.0 / copies) / copies)
    assert np.any((sampled > 0.2) & (sampled < 0.8))  # the probes do cross the edge
    np.testing.assert_array_less(np.abs(ours - sampled), 4 * se + 0.02)


def test_covering_function_at_time_zero_is_the_forecast_set():
    cell = thesis_cell("minute")
    x1 = np.linspace(3640, 3720, 81) * KM
    x2 = np.linspace(755, 800, 46) * KM
    covering = covering_functions([cell], x1, x2, MINUTE, 2, n_rotation_samples=16)
    grid = np.stack(np.meshgrid(x1, x2, indexing="ij"), -1).reshape(-1, 2)
    exact = inside_dilated(
        grid, cell.centers[0], cell.shape_matrices[0], cell.protected_radius
    ).reshape(81, 46)
    np.testing.assert_array_equal(covering[0], exact.astype(float))
    assert 0.0 < covering[2].max() <= 1.0 and np.all(covering >= 0.0)


@pytest.mark.parametrize("integration", list(Integration))
def test_planar_operator_equals_the_generic_product_kernel(integration):
    grid = Grid(
        (
            Axis(-20 * KM, 20 * KM, 25),
            Axis(-15 * KM, 15 * KM, 19),
            Axis(-np.pi, np.pi, 12, periodic=True),
        )
    )
    aircraft = AircraftParameters()
    drift, std = np.array([-3 * KM, 1.5 * KM]), 1.118 * KM
    planar = PlanarOperator(
        grid,
        aircraft,
        drift=drift,
        position_noise_std=std,
        exit_value=0.3,
        integration=integration.value,
        window=6,
        max_tail_mass=0.01,  # an equivalence check: the same lumping on both sides
    )
    states = grid.states().reshape(-1, 3)
    matrices = []
    for turn in aircraft.actions:
        means = [
            states[:, 0] + aircraft.time_step * aircraft.speed * np.cos(states[:, 2]) + drift[0],
            states[:, 1] + aircraft.time_step * aircraft.speed * np.sin(states[:, 2]) + drift[1],
            states[:, 2] + aircraft.time_step * turn,
        ]
        scales = [std, std, aircraft.heading_noise_std]
        widths = [6, 6, grid.shape[2]]
        windows = [
            axis_window(
                axis.coordinate(m) if not axis.periodic else (m - axis.lo) / axis.spacing,
                s / axis.spacing,
                w,
                integration,
            )
            for axis, m, s, w in zip(grid.axes, means, scales, widths)
        ]
        matrices.append([product_csr(grid, windows, dtype=np.float64)])
    generic = MatrixOperator(grid, matrices, exit_value=0.3)
    values = np.random.default_rng(0).random(grid.shape)
    np.testing.assert_allclose(
        planar.expectations(values), generic.expectations(values), atol=1e-6
    )


def test_theorem_4_1_with_indicator_sets_is_theorem_3_1():
    grid = Grid(
        (
            Axis(-30 * KM, 30 * KM, 41),
            Axis(-20 * KM, 20 * KM, 31),
            Axis(-np.pi, np.pi, 16, periodic=True),
        )
    )
    operator = PlanarOperator(grid, AircraftParameters(), window=6)
    states = grid.states()
    target = states[..., 0] > 20 * KM
    safe = np.hypot(states[..., 0], states[..., 1] - 3 * KM) > 8 * KM
    horizon = 6
    ordinary = maxmin_reach_avoid(operator, target, safe, horizon)
    cover_target = np.repeat(target[None].astype(float), horizon + 1, axis=0)
    cover_safe = np.repeat(safe[None].astype(float), horizon + 1, axis=0)
    stochastic = stochastic_set_reach_avoid(operator, cover_target, cover_safe, horizon)
    np.testing.assert_allclose(stochastic.values, ordinary.values, atol=1e-7)
    np.testing.assert_array_equal(stochastic.control, ordinary.control)


@pytest.fixture(scope="module")
def case_study_2():
    parameters = replace(CaseStudy2Parameters(), n_rotation_samples=64)
    return parameters, solve_case_study_2(parameters)


@pytest.mark.slow
def test_case_study_2_is_bounded_by_the_storm(case_study_2):
    parameters, solution = case_study_2
    values = solution.result.values
    free_now = 1.0 - solution.covering[0]
    assert np.all(values[-1] <= free_now[..., None] + 1e-6)
    x1, x2 = solution.grid.points(0)[:, None], solution.grid.points(1)[None, :]
    lo1, hi1, lo2, hi2 = parameters.target
    in_target = (x1 >= lo1) & (x1 <= hi1) & (x2 >= lo2) & (x2 <= hi2)
    np.testing.assert_allclose(
        values[-1][in_target],
        np.broadcast_to(free_now[..., None], values[-1].shape)[in_target],
        atol=1e-6,
    )
    assert values[-1].max() == pytest.approx(1.0) and values[-1].min() == 0.0
    assert solution.result.control.shape == (parameters.horizon_steps,) + solution.grid.shape


def test_a_new_forecast_gives_a_new_table():
    base = PROBLEMS["weather-cs2"].defaults
    small = replace(base, shape=(101, 51, 20), horizon_steps=10, n_rotation_samples=16)
    first = PROBLEMS["weather-cs2"].build(small, None)
    moved = thesis_cell("minute")
    moved = CellForecast(
        moved.lead_times,
        moved.centers + np.array([0.0, 40 * KM]),
        moved.shape_matrices,
        moved.diffusion,
        moved.rotation_bound,
        moved.protected_radius,
        cell_id=2,
    )
    second = PROBLEMS["weather-cs2"].build(replace(small, cells=(moved,)), None)
    assert first.content_hash != second.content_hash
    assert second.metadata["forecast_cells"] == [2]
    lookup = PolicyLookup(second)
    answer = lookup.query(np.array([[3620 * KM, 830 * KM, -0.0785]]), 10)
    assert (
        answer.in_domain[0]
        and 0.0 <= answer.probability[0] <= 1.0
        and answer.maneuver[0] in (0, 1, 2)
    )
