"""Table 5.1, the distance rule it is derived from, and the separation helpers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from atm_common.airspace import WakeCategory
from atm_runway import (
    RUNWAY_SEPARATION,
    TABLE_5_1_MINUTES,
    distance_rule_separation,
    pairwise_triangle_inequality,
    satisfies_triangle_inequality,
    separation_matrix,
    time_separation,
)

pytestmark = pytest.mark.unit

# The thesis's Table 5.1, typed in again here (minutes, leading rows x trailing columns).
PRINTED = [
    [1.60, 2.31, 2.31, 4.00],
    [1.60, 1.85, 1.85, 3.33],
    [1.00, 1.15, 1.15, 2.67],
    [1.00, 1.15, 1.15, 1.67],
]
LANDING_KT = [150.0, 130.0, 130.0, 90.0]  # Heavy, B757, Large, Small (section 5.4)


def test_table_is_the_printed_one_in_seconds() -> None:
    assert np.array_equal(TABLE_5_1_MINUTES, np.array(PRINTED))
    assert np.allclose(RUNWAY_SEPARATION, np.array(PRINTED) * 60.0)


def test_distance_over_trailing_landing_speed_reproduces_the_table() -> None:
    # Distance implied by each entry: minutes * trailing speed [kt] / 60 -> nautical miles.
    implied_nmi = np.array(PRINTED) * np.array(LANDING_KT)[None, :] / 60.0
    # ... is a round number of half nautical miles, entry by entry.
    assert np.allclose(implied_nmi, np.round(implied_nmi * 2) / 2, atol=0.011)
    recomputed_minutes = distance_rule_separation() / 60.0
    assert np.max(np.abs(recomputed_minutes - np.array(PRINTED))) <= 0.005 + 1e-12
    # Hand check of two entries: 6 nmi at 90 kt is 4 min; 4 nmi at 150 kt is 1.6 min.
    assert recomputed_minutes[0, 3] == pytest.approx(4.0)
    assert recomputed_minutes[0, 0] == pytest.approx(1.6)


def test_minimum_approach_speed_reading_does_not_reproduce_the_table() -> None:
    distances = np.array(PRINTED) * np.array(LANDING_KT)[None, :] / 60.0 * 1852.0
    at_minimum_speed = (
        time_separation(distances, 0.88 * np.array(LANDING_KT) * 1852.0 / 3600.0) / 60.0
    )
    assert np.max(np.abs(at_minimum_speed - np.array(PRINTED))) > 0.2


def test_leading_rows_trailing_columns() -> None:
    categories = [WakeCategory.HEAVY, WakeCategory.SMALL, WakeCategory.B757]
    pairs = separation_matrix(np.array([int(c) for c in categories]))
    assert pairs[0, 1] == pytest.approx(4.00 * 60)  # Small behind Heavy
    assert pairs[1, 0] == pytest.approx(1.00 * 60)  # Heavy behind Small
    assert pairs[2, 1] == pytest.approx(3.33 * 60)  # Small behind B757


def _brute_triangle(table: np.ndarray) -> bool:
    k = table.shape[0]
    return all(
        table[a, c] <= table[a, b] + table[b, c] + 1e-9
        for a, b, c in itertools.product(range(k), repeat=3)
    )


def test_table_satisfies_the_triangle_inequality() -> None:
    assert _brute_triangle(np.array(PRINTED))
    assert satisfies_triangle_inequality(RUNWAY_SEPARATION)


def test_triangle_inequality_detects_violations_and_pair_matrices_agree() -> None:
    rng = np.random.default_rng(3)
    outcomes = set()
    for _ in range(60):
        table = rng.uniform(30.0, 300.0, size=(4, 4))
        expected = _brute_triangle(table)
        outcomes.add(expected)
        assert satisfies_triangle_inequality(table) == expected
        categories = rng.integers(0, 4, size=12)
        pairs = separation_matrix(categories, table)
        present = np.unique(categories)
        assert pairwise_triangle_inequality(pairs) == _brute_triangle(
            table[np.ix_(present, present)]
        )
    assert outcomes == {True, False}
