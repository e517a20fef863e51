"""The one-state query path (PolicyLookup.query_state) against the vectorised path
(PolicyLookup.query).

The vectorised path is checked against independent evaluations in test_reach_tables.py;
here the scalar path must give exactly its answers (same bits, same flags) on many
random states inside and outside the domain, on the edges of the domain, with
non-finite coordinates, and with steps-to-go outside the table's range, for every kind
of axis: bounded ``CELL`` and ``LINEAR``, periodic ``CELL`` and ``LINEAR``, discrete.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from atm_reach.grid import Axis, Grid
from atm_reach.models.conflict import ConflictParameters
from atm_reach.problems import PROBLEMS
from atm_reach.query import PolicyLookup
from atm_reach.tables import ReachTable

pytestmark = pytest.mark.unit


def synthetic_table(
    grid: Grid, axis_integration: list[str], n_steps: int, stationary: bool, seed: int
) -> ReachTable:
    """Random values and policies on ``grid`` (-1 = no decision at some nodes), 3 actions of 1
    dimension."""
    rng = np.random.default_rng(seed)
    values = rng.random((n_steps + 1,) + grid.shape).astype(np.float32)
    control = rng.integers(-1, 3, (n_steps,) + grid.shape).astype(np.int8)
    actions = np.array([[0.0], [-0.01], [0.01]])
    return ReachTable(
        problem="synthetic",
        grid=grid,
        values=values,
        control_policy=control,
        adversary_policy=np.zeros(0, dtype=np.int8),
        control_actions=actions,
        adversary_actions=np.zeros((1, 1)),
        parameters={},
        metadata={
            "integration": "linear",
            "axis_integration": axis_integration,
            "stationary": stationary,
        },
    )


def random_states(grid: Grid, m: int, rng: np.random.Generator) -> np.ndarray:
    """States spread over the domain and two cells beyond it, with node, edge and non-finite
    coordinates."""
    columns = []
    for axis in grid.axes:
        if axis.discrete:
            column = rng.integers(-1, axis.n + 1, m).astype(float)
            column[rng.random(m) < 0.1] += 0.5
        elif axis.periodic:
            column = rng.uniform(axis.lo - 3 * axis.period, axis.hi + 3 * axis.period, m)
            nodes = rng.random(m) < 0.1
            column[nodes] = axis.lo + axis.spacing * rng.integers(-axis.n, 2 * axis.n, nodes.sum())
        else:
            h = axis.spacing
            column = rng.uniform(axis.lo - 2 * h, axis.hi + 2 * h, m)
            special = np.array(
                [
                    axis.lo,
                    axis.hi,
                    axis.lo - h / 2,
                    axis.hi + h / 2,
                    axis.lo + h / 2,
                    np.nextafter(axis.lo, -np.inf),
                    np.nextafter(axis.hi, np.inf),
                ]
            )
            edges = rng.random(m) < 0.15
            column[edges] = rng.choice(special, edges.sum())
            nodes = rng.random(m) < 0.1
            column[nodes] = axis.points[rng.integers(0, axis.n, nodes.sum())]
        columns.append(column)
    states = np.stack(columns, axis=1)
    broken = rng.random(m) < 0.03
    states[broken, rng.integers(0, grid.ndim, broken.sum())] = rng.choice(
        [np.nan, np.inf, -np.inf], broken.sum()
    )
    return states


def assert_paths_agree(lookup: PolicyLookup, states: np.ndarray, steps: list) -> None:
    for state, steps_to_go in zip(states, steps):
        vector = lookup.query(state[None, :], steps_to_go)
        scalar = lookup.query_state(state.tolist(), steps_to_go)
        context = f"state {state.tolist()}, steps to go {steps_to_go}"
        assert scalar.in_domain == bool(vector.in_domain[0]), context
        assert scalar.valid == bool(vector.valid[0]), context
        assert scalar.maneuver == int(vector.maneuver[0]), context
        probability = float(vector.probability[0])
        assert (
            math.isnan(scalar.probability) and math.isnan(probability)
        ) or scalar.probability == probability, (
            f"{context}: {scalar.probability!r} != {probability!r}"
        )
        np.testing.assert_array_equal(np.array(scalar.action), vector.action[0], err_msg=context)


def random_steps(lookup: PolicyLookup, m: int, rng: np.random.Generator) -> list:
    steps: list = rng.integers(-1, lookup.n_steps + 2, m).tolist()
    for k in np.flatnonzero(rng.random(m) < 0.1):
        steps[k] = float(rng.choice([1.0, 2.0, 1.5, -1.0, np.nan, np.inf]))
    return steps


@pytest.fixture(scope="module")
def conflict_table():
    parameters = replace(ConflictParameters.thesis(), shape=(24, 18, 16), horizon_steps=3)
    return PROBLEMS["conflict"].build(parameters, None)


@pytest.mark.slow
def test_scalar_path_matches_vectorised_on_a_conflict_table(conflict_table):
    """Bounded CELL axes and a periodic LINEAR heading (the layout the node serves)."""
    lookup = PolicyLookup(conflict_table)
    rng = np.random.default_rng(11)
    states = random_states(conflict_table.grid, 4000, rng)
    answer = lookup.query(states, conflict_table.n_steps)
    assert 0.3 < answer.in_domain.mean() < 0.95, (
        "the sample must cover both sides of the domain's edge"
    )
    assert_paths_agree(lookup, states, random_steps(lookup, len(states), rng))


@pytest.mark.slow
@pytest.mark.parametrize(
    "schemes",
    [["linear", "linear", "linear"], ["cell", "linear", "cell"], ["linear", "cell", "linear"]],
)
def test_scalar_path_matches_vectorised_on_every_axis_kind(schemes):
    """Up to 8 interpolation corners, a periodic axis in the middle, CELL and LINEAR margins."""
    grid = Grid(
        (
            Axis(-5.0, 7.0, 13, name="x1"),
            Axis(-math.pi, math.pi, 12, periodic=True, name="x2"),
            Axis(0.0, 1.0, 5, name="x3"),
        )
    )
    table = synthetic_table(grid, schemes, n_steps=4, stationary=False, seed=3)
    lookup = PolicyLookup(table)
    rng = np.random.default_rng(12)
    states = random_states(grid, 3000, rng)
    assert_paths_agree(lookup, states, random_steps(lookup, len(states), rng))


def test_scalar_path_matches_vectorised_on_a_stationary_table_with_modes():
    """A discrete (mode) axis and an infinite-horizon table (every steps-to-go >= 1 is the fixed
    point)."""
    grid = Grid(
        (
            Axis.modes(3),
            Axis(0.0, 2 * math.pi, 9, periodic=True, name="heading"),
            Axis(-1.0, 1.0, 6, name="x"),
        )
    )
    table = synthetic_table(grid, ["cell", "linear", "linear"], n_steps=1, stationary=True, seed=4)
    lookup = PolicyLookup(table)
    rng = np.random.default_rng(13)
    states = random_states(grid, 2000, rng)
    steps = random_steps(lookup, len(states), rng)
    steps[:10] = [0, 1, 5, 100, 1.0, 7.0, -1, 0.5, math.nan, 3]
    assert_paths_agree(lookup, states, steps)


def test_scalar_path_flags_bad_input(conflict_table):
    lookup = PolicyLookup(conflict_table)
    inside = lookup.query_state([8000.0, 3000.0, 1.0], 2)
    assert (
        inside.valid
        and inside.in_domain
        and 0.0 <= inside.probability <= 1.0
        and inside.maneuver in (0, 1, 2)
    )
    assert inside.action == (float(conflict_table.control_actions[inside.maneuver, 0]),)
    for state, steps in (
        ([math.nan, 0.0, 0.0], 2),
        ([5000.0, 1000.0, math.inf], 2),
        ([8000.0, 3000.0, 1.0], 4),
        ([8000.0, 3000.0, 1.0], 1.5),
    ):
        answer = lookup.query_state(state, steps)
        assert not answer.valid and math.isnan(answer.probability) and answer.maneuver == -1
    outside = lookup.query_state([50_000.0, 0.0, 0.0], 2)
    assert outside.valid and not outside.in_domain and math.isnan(outside.probability)
    assert all(math.isnan(v) for v in outside.action)
    terminal = lookup.query_state([8000.0, 3000.0, 1.0], 0)
    assert terminal.valid and math.isfinite(terminal.probability) and terminal.maneuver == -1
    with pytest.raises(ValueError):
        lookup.query_state([1.0, 2.0], 1)
