"""The position-shifting dynamic programme against enumeration of every sequence within the
shift and every runway assignment, and against the MILP."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from test_runway_bruteforce import brute_force, congested_problem, orders_within_shift
from test_runway_exact_milp import check_schedule
from test_runway_landing_milp import dependent_runways_problem, earliest_in_global_order

from atm_runway import LandingOrder, solve_milp, solve_position_shifting

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("shift", [0, 1, 2, 3])
@pytest.mark.parametrize("seed", range(3))
def test_one_runway_against_enumeration(shift: int, seed: int) -> None:
    rng = np.random.default_rng(300 + 10 * shift + seed)
    # Table 5.1, holds, signed deviation
    problem = congested_problem(rng, 8, 1, False, shift, spread=400.0)
    truth = brute_force(problem)
    schedule = solve_position_shifting(problem)
    if not np.isfinite(truth):
        assert not schedule.ok
        return
    assert schedule.optimal
    assert check_schedule(
        problem, schedule.landing_times, schedule.runway_indices, schedule.holds
    ) == pytest.approx(truth, abs=1e-6)
    assert solve_milp(problem).cost == pytest.approx(truth, abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("shift", [1, 2])
@pytest.mark.parametrize("seed", range(3))
def test_dependent_runways_with_runway_choice_against_enumeration(shift: int, seed: int) -> None:
    rng = np.random.default_rng(700 + 10 * shift + seed)
    problem = dataclasses.replace(
        dependent_runways_problem(rng, 6, LandingOrder.FIXED),
        order=LandingOrder.SHIFTED,
        position_shift=shift,
    )
    truth = min(
        earliest_in_global_order(problem, sequence, runways)
        for sequence in orders_within_shift(problem.reference_order, shift)
        for runways in itertools.product(range(2), repeat=problem.size)
    )
    schedule = solve_position_shifting(problem)
    assert schedule.optimal
    assert check_schedule(
        problem, schedule.landing_times, schedule.runway_indices, schedule.holds
    ) == pytest.approx(truth, abs=1e-6)
    milp = solve_milp(problem)
    assert milp.optimal and milp.cost == pytest.approx(truth, abs=1e-3)


def test_refuses_what_it_cannot_solve_exactly() -> None:
    rng = np.random.default_rng(5)
    problem = congested_problem(rng, 6, 1, False, 1, spread=300.0)
    with pytest.raises(ValueError, match="SHIFTED"):
        solve_position_shifting(
            dataclasses.replace(problem, order=LandingOrder.FREE, position_shift=None)
        )
    with pytest.raises(ValueError, match="non-decreasing"):
        solve_position_shifting(dataclasses.replace(problem, earliness_cost=1.0))
    independent = congested_problem(rng, 6, 2, True, 1, spread=300.0)
    with pytest.raises(ValueError, match="dependent"):
        solve_position_shifting(independent)
    broken = problem.separation.copy()
    broken[0, 2] = broken[0, 1] + broken[1, 2] + 60.0
    with pytest.raises(ValueError, match="S_ik"):
        solve_position_shifting(dataclasses.replace(problem, separation=broken))
