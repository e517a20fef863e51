"""Kernel windows sized from the noise and the cell, their tail mass, and the refusal bound.

Independent truths: the Gaussian tail beyond a window computed with scipy.stats.norm from
the window's own edges; the worst case over every mean position found by a fine sweep; a
kernel built with a window too small for its noise refused before any DP step.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from atm_reach.grid import Axis, Grid
from atm_reach.kernels import (
    MAX_TAIL_MASS,
    Integration,
    KernelTruncationError,
    axis_window,
    window_width,
    worst_case_tail,
)
from atm_reach.models.conflict import ConflictOperator, ConflictParameters
from atm_reach.models.weather import AircraftParameters, PlanarOperator

pytestmark = pytest.mark.unit

KM = 1000.0


@pytest.mark.parametrize("integration", [Integration.CELL, Integration.LINEAR])
@pytest.mark.parametrize("std", [0.2, 0.34, 0.7, 1.05, 2.1])
@pytest.mark.parametrize("width", [3, 4, 5, 7, 11])
def test_tail_is_the_gaussian_mass_beyond_the_window(integration, std, width):
    u = np.random.default_rng(3).uniform(-5.0, 30.0, size=200)
    window = axis_window(u, std, width, integration)
    if integration is Integration.CELL:
        lower, upper = window.start - 0.5, window.start + width - 0.5
    else:
        lower, upper = window.start.astype(float), (window.start + width - 1).astype(float)
    expected = norm.cdf(lower, loc=u, scale=std) + norm.sf(upper, loc=u, scale=std)
    np.testing.assert_allclose(window.tail, expected, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(window.weights.sum(axis=-1), 1.0, atol=1e-12)


@pytest.mark.parametrize("integration", [Integration.CELL, Integration.LINEAR])
@pytest.mark.parametrize("std", [0.33, 0.66, 1.05])
@pytest.mark.parametrize("width", [3, 4, 5, 8])
def test_worst_case_tail_is_the_largest_over_every_mean_position(integration, std, width):
    u = np.linspace(0.0, 1.0, 4001)  # one cell of mean positions covers every offset
    window = axis_window(u, std, width, integration)
    assert worst_case_tail(width, std, integration) == pytest.approx(window.tail.max(), rel=1e-6)


@pytest.mark.parametrize("std", [0.0, 0.1, 0.33, 0.66, 1.05, 2.09])
def test_window_width_is_the_smallest_meeting_the_bound(std):
    bound = MAX_TAIL_MASS / 3.0
    width = window_width(std, Integration.CELL, bound)
    assert width >= 3
    assert worst_case_tail(width, std, Integration.CELL) <= bound
    if width > 3:
        assert worst_case_tail(width - 1, std, Integration.CELL) > bound
    # About four standard deviations either side (the sizing rule of thumb).
    assert width <= max(3, 2 * int(np.ceil(4.0 * std)) + 1)


def _conflict(**overrides) -> ConflictParameters:
    base = dict(
        horizon_steps=2,
        x1_bounds=(-7.0 * KM, 13.0 * KM),
        x2_bounds=(-6.0 * KM, 6.0 * KM),
        shape=(67, 41, 16),
    )
    base.update(overrides)
    return ConflictParameters.thesis(**base)


@pytest.mark.slow
def test_conflict_window_sized_from_the_noise_keeps_the_tail_below_the_bound():
    for reading in ("held_velocity", "brownian"):
        parameters = _conflict(sigma_reading=reading)
        operator = ConflictOperator(parameters)
        facts = operator.diagnostics()
        assert facts["max_tail_mass_per_step"] <= parameters.max_tail_mass
        assert facts["tail_mass_bound"] == parameters.max_tail_mass
        spacing = operator.grid.axes[0].spacing
        top = parameters.wind_displacement_std * np.sqrt(2.0)  # the largest std (far apart)
        # Never wider than 4 standard deviations either side, never narrower than 3 nodes.
        assert 3 <= facts["position_window"][0] <= 2 * int(np.ceil(4 * top / spacing)) + 1
    assert (
        ConflictOperator(_conflict(sigma_reading="brownian")).diagnostics()["position_window"][0]
        > ConflictOperator(_conflict()).diagnostics()["position_window"][0]
    )


@pytest.mark.slow
def test_conflict_kernel_with_a_too_small_window_is_refused():
    # Brownian reading: std up to 1.05 cells, a 3-node window lumps about a third per step.
    parameters = _conflict(sigma_reading="brownian", window=3)
    with pytest.raises(KernelTruncationError, match=r"lumps 0\.\d+ of the probability per step"):
        ConflictOperator(parameters)
    # The same window passes once the bound allows what it lumps (it is a documented choice).
    relaxed = ConflictOperator(_conflict(sigma_reading="brownian", window=3, max_tail_mass=0.9))
    lumped = relaxed.diagnostics()["max_tail_mass_per_step"]
    assert 0.2 < lumped < 0.9


@pytest.mark.slow
def test_conflict_table_metadata_records_the_tail():
    from atm_reach.problems import PROBLEMS

    table = PROBLEMS["conflict"].build(_conflict(horizon_steps=1), None)
    kernel = table.metadata["kernel"]
    assert 0.0 <= kernel["max_tail_mass_per_step"] <= MAX_TAIL_MASS
    assert kernel["tail_mass_bound"] == MAX_TAIL_MASS


def test_weather_kernel_with_a_too_small_window_is_refused():
    grid = Grid(
        (
            Axis(-20 * KM, 20 * KM, 41),
            Axis(-20 * KM, 20 * KM, 41),
            Axis(-np.pi, np.pi, 20, periodic=True),
        )
    )
    # std 1 km on 1 km cells: a 3-node LINEAR window lumps 2 Phi(-0.5) ~ 0.6.
    with pytest.raises(KernelTruncationError, match="planar aircraft kernel"):
        PlanarOperator(grid, AircraftParameters(), position_noise_std=1.0 * KM, window=3)
    operator = PlanarOperator(grid, AircraftParameters(), position_noise_std=1.0 * KM, window=10)
    assert operator.diagnostics()["max_tail_mass_per_step"] <= MAX_TAIL_MASS
