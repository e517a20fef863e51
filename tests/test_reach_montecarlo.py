"""Closed-loop Monte Carlo of the conflict game against the synthesized tables (Theorem 3.1).

From 24 states sampled uniformly in the domain (those whose table value is in
[0.05, 0.95], that start at least two cells outside the protected zone and 1 km inside
the domain's edges, where the table's exit convention acts within one cell), the
continuous dynamics Eq. 3.29-3.30 are simulated with the own ship flying the table's
policy (nearest node) and the intruder flying

* the table's worst-case reply (nearest node): the estimate must agree with the table;
* random manoeuvres (a fresh one every step, or one held for the whole run): the
  estimate must not exceed the table (the policy's guarantee, Eq. 3.8 right);

and, the other side of Eq. 3.8, the own ship flying straight (deviating from its policy)
against the worst-case reply must not do better than the table.

Each comparison allows 3 standard errors of the estimate plus a discretisation
tolerance of 0.06. Why 0.06: on this variant, the 95th percentile over such states of
the change of the table value when every grid spacing is divided by 1.5 is 0.056
(measured once: mean 0.020); the tables are a discretisation of the continuous game and
cannot be closer to it than their own grid-refinement change.

The variant: the thesis's parameters with the other readings of sigma and sigma_a
(Brownian wind, per-step heading noise: see atm_reach.models.conflict), on a smaller
domain and a 1.2 min horizon. With these readings the noise spans about one grid cell,
so the grid resolves it; with the default readings (noise 0.1-0.3 of a cell) the thesis's
grid is too coarse for any such tolerance (table values there are discretisation-bound,
see the benchmark's reference-state study). Trajectories that leave the domain score the
table's exit value (0), the convention the table was built with.
"""

from __future__ import annotations

import numpy as np
import pytest

from atm_reach.models.conflict import ConflictParameters, simulate_closed_loop
from atm_reach.problems import PROBLEMS
from atm_reach.query import PolicyLookup

pytestmark = pytest.mark.unit

TOLERANCE = 0.06
N_STATES = 24
N_RUNS = 1500


@pytest.fixture(scope="module")
def game():
    parameters = ConflictParameters.thesis(
        sigma_reading="brownian",
        sigma_a_reading="per_step_heading_std",
        integration="linear",
        heading_integration="linear",
    ).small()
    table = PROBLEMS["conflict"].build(parameters, None)
    lookup = PolicyLookup(table)
    grid = table.grid
    rng = np.random.default_rng(2024)
    lo = np.array([grid.axes[0].lo, grid.axes[1].lo, 0.0])
    hi = np.array([grid.axes[0].hi, grid.axes[1].hi, 2 * np.pi])
    candidates = lo + (hi - lo) * rng.random((20000, 3))
    value = lookup.query(candidates, table.n_steps).probability
    clear = (
        np.hypot(candidates[:, 0], candidates[:, 1])
        > parameters.protected_radius + 2 * grid.axes[0].spacing
    )
    # start away from the domain's edges, where the exit convention acts within a cell
    margin = 1000.0
    clear &= (candidates[:, 0] > lo[0] + margin) & (candidates[:, 0] < hi[0] - margin)
    clear &= (candidates[:, 1] > lo[1] + margin) & (candidates[:, 1] < hi[1] - margin)
    states = candidates[(value >= 0.05) & (value <= 0.95) & clear][:N_STATES]
    assert len(states) == N_STATES
    return parameters, table, lookup, states, lookup.query(states, table.n_steps).probability


def run(game, own, intruder, seed):
    parameters, table, lookup, states, _ = game
    rng = np.random.default_rng(seed)
    starts = np.repeat(states, N_RUNS, axis=0)
    outcome = simulate_closed_loop(
        parameters, starts, own(lookup, rng), intruder(lookup, rng, len(starts)), rng, table.grid
    )
    estimate = outcome.reshape(len(states), N_RUNS).mean(axis=1)
    standard_error = np.sqrt(np.maximum(estimate * (1 - estimate), 1.0 / N_RUNS) / N_RUNS)
    return estimate, standard_error


def table_policy(lookup, rng):
    return lambda x, steps: np.maximum(lookup.query(x, steps).maneuver, 0)


def straight(lookup, rng):
    return lambda x, steps: np.zeros(len(x), dtype=int)


def worst_case(lookup, rng, n):
    return lambda x, a, steps, live: np.maximum(lookup.adversary_reply(x, a, steps), 0)


def random_each_step(lookup, rng, n):
    return lambda x, a, steps, live: rng.integers(0, 3, len(x))


def random_held(lookup, rng, n):
    held = rng.integers(0, 3, n)
    return lambda x, a, steps, live: held[live]


def test_worst_case_adversary_achieves_the_table_value(game):
    _, _, _, _, value = game
    estimate, se = run(game, table_policy, worst_case, 1)
    bad = np.abs(estimate - value) > 3 * se + TOLERANCE
    assert not np.any(bad), np.c_[game[3], value, estimate, se][bad]


@pytest.mark.parametrize("intruder", [random_each_step, random_held])
def test_no_adversary_beats_the_guarantee(game, intruder):
    _, _, _, _, value = game
    estimate, se = run(game, table_policy, intruder, 2)
    assert np.all(estimate <= value + 3 * se + TOLERANCE), np.c_[value, estimate, se]
    assert estimate.mean() < value.mean()  # random intruders are weaker than the worst case


def test_deviating_own_ship_does_no_better_than_the_value(game):
    _, _, _, _, value = game
    estimate, se = run(game, straight, worst_case, 3)
    assert np.all(estimate >= value - 3 * se - TOLERANCE), np.c_[value, estimate, se]
