"""The pairwise-conflict game (section 3.4): orderings the theory guarantees, Lemma 3.4, the
noise-free limit against a brute-force game tree, and the full table's footprint.

Independent truths:

* orderings: cooperative (Model 2) collision <= non-cooperative (Model 1) collision;
  minmax (the own ship sees the intruder, Eq. 3.28) <= maxmin (Eq. 3.7, 3.24); values
  non-decreasing in the horizon (Lemma 4.6);
* Lemma 3.4: the direct safety recursion (Eq. 3.25) equals 1 - the complementary reach
  recursion (Eq. 3.24);
* the noise-free limit: with CELL integration and zero noise the kernel moves each node to
  the node nearest the deterministic successor, so the table must equal a game tree over
  all 9^N action sequences of Eq. 3.29 with that rounding, evaluated here independently.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from atm_reach.dp import Objective, Order, complementary_reach, safety_direct, solve
from atm_reach.models.conflict import (
    ConflictOperator,
    ConflictParameters,
    relative_step,
    unsafe_set,
)

pytestmark = pytest.mark.unit

KM = 1000.0


@pytest.fixture(scope="module")
def small():
    parameters = ConflictParameters.thesis().small()
    operator = ConflictOperator(parameters)
    safe = ~unsafe_set(operator.grid, parameters)
    horizon = parameters.horizon_steps
    return {
        "parameters": parameters,
        "operator": operator,
        "safe": safe,
        "model1": complementary_reach(operator, safe, horizon),
        "model2": complementary_reach(operator, safe, horizon, cooperative=True),
        "direct": safety_direct(operator, safe, horizon),
        "minmax": solve(
            operator, ~safe, safe, ~safe, horizon, Objective("min", "max", Order.ADVERSARY_FIRST)
        ),
    }


def test_cooperative_safety_dominates_non_cooperative(small):
    model1, model2 = small["model1"].values, small["model2"].values
    assert np.all(model2 <= model1 + 1e-6)
    assert (model1 - model2).max() > 0.5  # cooperation matters somewhere


def test_values_are_monotone_in_the_horizon(small):
    for key in ("model1", "model2", "minmax"):
        values = small[key].values
        assert np.all(np.diff(values, axis=0) >= -1e-6), key
    assert small["model1"].values[-1].mean() > small["model1"].values[1].mean() + 0.05


def test_information_pattern_ordering(small):
    # Eq. 3.28 vs 3.7: the side that sees the other's move does at least as well.
    assert np.all(small["minmax"].values <= small["model1"].values + 1e-6)


def test_lemma_3_4_direct_safety_is_one_minus_complementary_reach(small):
    np.testing.assert_allclose(small["direct"].values, 1.0 - small["model1"].values, atol=2e-6)
    # The optimal own-ship action attains the same value under both recursions.
    operator, safe = small["operator"], small["safe"]
    steps = 5
    h = operator.expectations(small["model1"].values[steps - 1])  # (a, d, S)
    policy = small["model1"].control[steps - 1]
    picked = np.take_along_axis(h.max(axis=1), np.maximum(policy, 0)[None], axis=0)[0]
    np.testing.assert_allclose(
        np.where(safe, picked, 1.0), small["model1"].values[steps], atol=1e-6
    )


def test_policies_are_undecided_exactly_in_the_unsafe_set(small):
    unsafe = ~small["safe"]
    control = small["model1"].control
    assert np.all(control[:, unsafe] == -1) and np.all(control[:, ~unsafe] >= 0)
    assert np.all(small["model1"].adversary[:, :, unsafe] == -1)


def rounded_game_tree(
    states: np.ndarray, parameters: ConflictParameters, grid, horizon: int
) -> np.ndarray:
    """Noise-free minmax collision indicator by enumerating every action sequence.

    Each successor of Eq. 3.29 is rounded to the nearest node (the CELL kernel's noise-free
    limit); leaving the grid is conflict-free (exit value 0).
    """
    actions = parameters.actions
    n = len(actions)
    levels = [states]
    for _ in range(horizon):
        x = levels[-1]
        nxt = relative_step(
            np.repeat(x, n * n, axis=0),
            np.tile(np.repeat(actions, n), len(x)),
            np.tile(actions, n * len(x)),
            parameters,
        )
        levels.append(nxt)

    def snap(x):
        out = np.empty_like(x)
        inside = np.ones(len(x), dtype=bool)
        for dim, axis in enumerate(grid.axes):
            u = axis.coordinate(x[:, dim])
            index = np.floor(u + 0.5)
            if axis.periodic:
                index = np.mod(index, axis.n)
            else:
                inside &= (index >= 0) & (index <= axis.n - 1)
            out[:, dim] = axis.lo + index * axis.spacing
        return out, inside

    # Rebuild the levels with snapping applied step by step (the chain lives on nodes).
    snapped = [snap(states)[0]]
    alive = [np.ones(len(states), dtype=bool)]
    for _ in range(horizon):
        x = snapped[-1]
        nxt = relative_step(
            np.repeat(x, n * n, axis=0),
            np.tile(np.repeat(actions, n), len(x)),
            np.tile(actions, n * len(x)),
            parameters,
        )
        nxt, inside = snap(nxt)
        snapped.append(nxt)
        alive.append(np.repeat(alive[-1], n * n) & inside)
    collide = [np.hypot(s[:, 0], s[:, 1]) < parameters.protected_radius for s in snapped]
    value = (collide[-1] & alive[-1]).astype(float)
    for level in range(horizon - 1, -1, -1):
        # own ship min, intruder max after seeing it
        worst = value.reshape(-1, n, n).max(axis=2).min(axis=1)
        here = collide[level] & alive[level]
        value = np.where(here, 1.0, np.where(alive[level], worst, 0.0))
    return value


def test_noise_free_limit_equals_a_brute_force_game_tree():
    parameters = replace(ConflictParameters.thesis().small().deterministic(), horizon_steps=4)
    operator = ConflictOperator(parameters)
    safe = ~unsafe_set(operator.grid, parameters)
    result = complementary_reach(operator, safe, parameters.horizon_steps)
    values = result.values[-1]
    assert set(np.unique(values)) <= {0.0, 1.0}
    grid = operator.grid
    rng = np.random.default_rng(7)
    states = grid.states().reshape(-1, 3)
    # Nodes near the protected zone, where the answer is not trivial.
    distance = np.hypot(states[:, 0], states[:, 1])
    candidates = np.flatnonzero((distance > 5.2 * KM) & (distance < 9.0 * KM))
    chosen = rng.choice(candidates, 40, replace=False)
    expected = rounded_game_tree(states[chosen], parameters, grid, parameters.horizon_steps)
    assert 0 < expected.sum() < len(expected)  # both outcomes are represented
    np.testing.assert_array_equal(values.ravel()[chosen], expected)


def test_full_thesis_table_footprint():
    """The shipped Model 1 grid: 90 x 67 x 65, 25 steps; kernel facts recorded."""
    parameters = ConflictParameters.thesis()
    assert parameters.shape == (90, 67, 65) and parameters.horizon_steps == 25
    assert parameters.wind_displacement_std == pytest.approx(73.0)
    assert parameters.heading_noise_std == pytest.approx(0.026)
    other = ConflictParameters.thesis(
        sigma_reading="brownian", sigma_a_reading="per_step_heading_std"
    )
    assert other.wind_displacement_std == pytest.approx(0.73 * KM * np.sqrt(0.1))
    assert other.heading_noise_std == pytest.approx(0.26)
