"""Infinite-horizon reach-avoid on the quadrotor target-coverage game (section 4.3, 61 x 41 grid).

Independent truths:

* convergence: the iteration stops with ``||V_{N} - V_{N-1}||_inf <= 1e-8`` (the thesis's
  criterion, met after about 60 iterations there) and the result is a fixed point of T;
* Lemma 4.6: the finite-horizon values T^N[1_K] increase with N and approach the limit;
* the symmetry of the game under (x, theta, d) -> (-x, -theta, -d);
* a closed-loop Monte Carlo of the continuous dynamics with the stationary policy and the
  stationary worst-case reply (nearest node), run for 400 steps (40 s; the remaining
  non-absorbed mass is negligible), with the sets the CELL table represents (unions of
  their nodes' cells), within 3 standard errors plus a discretisation tolerance of 0.05.
"""

from __future__ import annotations

import numpy as np
import pytest

from atm_reach.dp import MAXMIN, game_step, maxmin_reach_avoid
from atm_reach.models.quadrotor import (
    QuadrotorParameters,
    quadrotor_sets,
    quadrotor_step,
    solve_quadrotor,
)

pytestmark = pytest.mark.unit


@pytest.fixture(scope="module")
def solved():
    parameters = QuadrotorParameters()
    operator, result = solve_quadrotor(parameters)
    return parameters, operator, result


@pytest.mark.slow
def test_iteration_converges_to_the_tolerance(solved):
    parameters, _, result = solved
    assert parameters.shape == (61, 41)
    assert result.converged
    assert result.sup_norm_changes[-1] <= 1e-8
    assert np.all(result.sup_norm_changes[:-1] > 1e-8)
    assert 20 <= result.iterations <= 400


@pytest.mark.slow
def test_limit_is_a_fixed_point_of_the_operator(solved):
    _, operator, result = solved
    value = result.info["stationary_value_float64"]
    target, safe = quadrotor_sets(QuadrotorParameters())
    best, control, _ = game_step(operator.expectations(value), MAXMIN)
    again = np.where(target, 1.0, np.where(safe, best, 0.0))
    assert np.abs(again - value).max() <= 1e-8
    decided = result.control[0] >= 0
    # The stationary policy attains the maximum (ties between equally good pitches allowed).
    h = operator.expectations(value).min(axis=1)
    picked = np.take_along_axis(h, np.maximum(result.control[0], 0)[None], axis=0)[0]
    np.testing.assert_allclose(picked[decided], h.max(axis=0)[decided], atol=1e-12)


@pytest.mark.slow
def test_finite_horizon_values_increase_to_the_limit(solved):
    _, operator, result = solved
    target, safe = quadrotor_sets(QuadrotorParameters())
    finite = maxmin_reach_avoid(operator, target, safe, 30, dtype=np.float64)
    assert np.all(np.diff(finite.values, axis=0) >= -1e-7)
    limit = result.values[1]
    assert np.all(finite.values[-1] <= limit + 1e-6)
    assert (limit - finite.values[-1]).max() < (limit - finite.values[5]).max()


@pytest.mark.slow
def test_value_is_symmetric(solved):
    _, _, result = solved
    value = result.values[1]
    np.testing.assert_allclose(value, value[::-1, ::-1], atol=1e-6)
    assert value.max() == 1.0 and 0.0 < value.min() < 0.5


@pytest.mark.slow
def test_closed_loop_monte_carlo_matches_the_stationary_value(solved):
    parameters, operator, result = solved
    grid = operator.grid
    rng = np.random.default_rng(11)
    value = result.values[1]
    flat_value = value.ravel()
    states = grid.states().reshape(-1, 2)
    target, _ = quadrotor_sets(parameters)
    outside_target = ~target.ravel()
    band = outside_target & (flat_value > 0.1) & (flat_value < 0.9)
    chosen = states[rng.choice(np.flatnonzero(band), 8, replace=False)]
    runs = 1500
    x = np.repeat(chosen, runs, axis=0)
    success = np.zeros(len(x))
    live = np.ones(len(x), dtype=bool)
    control, adversary = (
        result.control[0].ravel(),
        result.adversary[0].reshape(len(parameters.pitch_actions), -1),
    )
    pitch, acceleration = parameters.pitch_actions, parameters.acceleration_actions
    std = parameters.noise * parameters.time_step
    h_p, h_v = grid.spacings
    (p_half, v_half) = parameters.safe[0] + h_p / 2, parameters.safe[1] + h_v / 2
    (t_p, t_v) = parameters.target[0] + h_p / 2, parameters.target[1] + h_v / 2
    for _ in range(400):
        index = grid.flat_index(grid.nearest_index(x[live]))
        a = np.maximum(control[index], 0)
        d = np.maximum(adversary[a, index], 0)
        noise = std * rng.standard_normal((live.sum(), 2))
        nxt = quadrotor_step(x[live], pitch[a], acceleration[d], parameters) + noise
        x[live] = nxt
        in_target = (np.abs(nxt[:, 0]) <= t_p) & (np.abs(nxt[:, 1]) <= t_v)
        left = (np.abs(nxt[:, 0]) > p_half) | (np.abs(nxt[:, 1]) > v_half)
        ids = np.flatnonzero(live)
        success[ids[in_target]] = 1.0
        live[ids[in_target | left]] = False
        if not live.any():
            break
    estimate = success.reshape(len(chosen), runs).mean(axis=1)
    se = np.sqrt(np.maximum(estimate * (1 - estimate), 1.0 / runs) / runs)
    table = flat_value[grid.flat_index(grid.nearest_index(chosen))]
    assert live.mean() < 1e-3
    assert np.all(np.abs(estimate - table) <= 3 * se + 0.05), np.c_[chosen, table, estimate]
