"""Relative coordinates of aircraft pairs against hand-worked geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_reach.pairs import BLOCK_SIZE, candidate_pairs, closest_pairs, relative_states

pytestmark = pytest.mark.unit


def test_relative_state_of_known_geometry():
    """Own ship heading north at the origin; intruder 3 km east heading west -> 3 km to the right,
    pi/2."""
    positions = np.array([[0.0, 0.0], [3000.0, 0.0]])
    headings = np.array([math.pi / 2, math.pi])
    states = relative_states(positions, headings, np.array([0, 1]), np.array([1, 0]))
    assert states[0] == pytest.approx([0.0, -3000.0, math.pi / 2], abs=1e-9)
    # Seen from the intruder (heading west), the own ship is 3 km ahead, heading 3 pi / 2 relative.
    assert states[1] == pytest.approx([3000.0, 0.0, 3 * math.pi / 2], abs=1e-9)


def test_relative_state_preserves_distance_and_is_rotation_invariant():
    """Rotating and translating the whole scene leaves every relative state unchanged."""
    rng = np.random.default_rng(4)
    positions = rng.uniform(-5e4, 5e4, (6, 2))
    headings = rng.uniform(-math.pi, math.pi, 6)
    own, intruder = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    mask = own != intruder
    own, intruder = own[mask], intruder[mask]
    states = relative_states(positions, headings, own, intruder)
    distances = np.linalg.norm(positions[intruder] - positions[own], axis=1)
    assert np.hypot(states[:, 0], states[:, 1]) == pytest.approx(distances)
    angle = 0.7
    turn = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = relative_states(positions @ turn.T + [1e4, -3e3], headings + angle, own, intruder)
    assert moved[:, :2] == pytest.approx(states[:, :2], abs=1e-6)
    assert np.angle(np.exp(1j * (moved[:, 2] - states[:, 2]))) == pytest.approx(0.0, abs=1e-9)


def test_candidate_pairs_by_range_and_altitude():
    positions = np.array([[0.0, 0.0], [10e3, 0.0], [0.0, 60e3], [5e3, 0.0]])
    altitudes = np.array([10000.0, 10100.0, 10000.0, 12000.0])
    own, intruder = candidate_pairs(positions, altitudes, 40e3, 300.0)
    assert sorted(zip(own.tolist(), intruder.tolist())) == [(0, 1), (1, 0)]


def brute_force_pairs(
    positions: np.ndarray,
    altitudes: np.ndarray,
    horizontal_range: float,
    vertical_separation: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The definition, on the full n x n distance matrices: every ordered pair, own != intruder,
    closer than ``horizontal_range`` horizontally and than ``vertical_separation`` vertically,
    by (own, intruder)."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    altitudes = np.asarray(altitudes, dtype=float).reshape(-1)
    with np.errstate(invalid="ignore"):  # inf - inf: NaN, in no pair
        horizontal = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
        vertical = np.abs(altitudes[:, None] - altitudes[None, :])
        close = (horizontal < horizontal_range) & (vertical < vertical_separation)
    np.fill_diagonal(close, False)
    return np.nonzero(close)


def scenes():
    """(name, positions [m], altitudes [m]) of random traffic, co-located and repeated
    positions, a lattice (distances equal to the range), a stack, non-finite states, and n = 0,
    1."""
    rng = np.random.default_rng(13)
    yield "none", np.zeros((0, 2)), np.zeros(0)
    yield "one", np.zeros((1, 2)), np.full(1, 10_000.0)
    for trial in range(12):
        n = int(rng.integers(2, 120))
        yield (
            f"random-{trial}",
            rng.uniform(-80e3, 80e3, (n, 2)),
            rng.uniform(9_000.0, 11_000.0, n),
        )
        yield f"co-located-{trial}", np.zeros((n, 2)), 10_000.0 + 200.0 * rng.integers(0, 3, n)
        positions, altitudes = rng.uniform(-50e3, 50e3, (n, 2)), rng.uniform(9_500.0, 10_500.0, n)
        repeated = rng.integers(0, n, n // 2)
        positions[: n // 2], altitudes[: n // 2] = positions[repeated], altitudes[repeated]
        yield f"repeated-{trial}", positions, altitudes
        yield (
            f"lattice-{trial}",
            10e3 * rng.integers(-6, 7, (n, 2)).astype(float),
            300.0 * rng.integers(30, 34, n).astype(float),
        )
        yield f"stack-{trial}", rng.uniform(-2e3, 2e3, (n, 2)), 10_000.0 + 25.0 * np.arange(n)
        positions, altitudes = rng.uniform(-50e3, 50e3, (n, 2)), rng.uniform(9_500.0, 10_500.0, n)
        positions[rng.integers(0, n, 3), rng.integers(0, 2, 3)] = np.nan
        altitudes[rng.integers(0, n)] = np.inf
        yield f"non-finite-{trial}", positions, altitudes


def test_candidate_pairs_equal_the_brute_force():
    for name, positions, altitudes in scenes():
        own, intruder = candidate_pairs(positions, altitudes, 40e3, 300.0)
        expected_own, expected_intruder = brute_force_pairs(positions, altitudes, 40e3, 300.0)
        assert np.array_equal(own, expected_own) and np.array_equal(intruder, expected_intruder), (
            name
        )


@pytest.mark.slow
def test_closest_pairs_under_the_bound_are_every_pair_in_range():
    for name, positions, altitudes in scenes():
        expected = brute_force_pairs(positions, altitudes, 40e3, 300.0)
        for block_size in (2, 9, BLOCK_SIZE):
            selection = closest_pairs(
                positions, altitudes, 40e3, 300.0, 10**9, block_size=block_size
            )
            assert np.array_equal(selection.own, expected[0]) and np.array_equal(
                selection.intruder, expected[1]
            ), (name, block_size)
            assert selection.in_range == len(expected[0]) and selection.dropped == 0


@pytest.mark.slow
def test_closest_pairs_over_the_bound_keep_the_closest_with_both_orders():
    for name, positions, altitudes in scenes():
        expected = brute_force_pairs(positions, altitudes, 40e3, 300.0)
        in_range = np.zeros((len(altitudes), len(altitudes)), dtype=bool)
        in_range[expected] = True
        with np.errstate(invalid="ignore"):
            distance = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
        for max_pairs in (0, 1, 2, 9, 60):
            for block_size in (2, 9, BLOCK_SIZE):
                selection = closest_pairs(
                    positions, altitudes, 40e3, 300.0, max_pairs, block_size=block_size
                )
                chosen = np.zeros_like(in_range)
                chosen[selection.own, selection.intruder] = True
                what = (name, max_pairs, block_size)
                # each ordered pair once
                assert np.count_nonzero(chosen) == len(selection.own), what
                assert np.array_equal(
                    np.lexsort((selection.intruder, selection.own)), np.arange(len(selection.own))
                )
                # both orders
                assert not np.any(chosen & ~in_range) and np.array_equal(chosen, chosen.T), what
                assert len(selection.own) == 2 * min(max_pairs // 2, len(expected[0]) // 2), what
                assert selection.in_range == len(expected[0]), what
                assert selection.dropped == len(expected[0]) - len(selection.own), what
                left = in_range & ~chosen
                if np.any(chosen) and np.any(left):
                    assert distance[chosen].max() <= distance[left].min(), what


def test_pair_bound_of_hand_worked_geometry():
    """Aircraft at 0, 1, 3 and 10 km on a line: pair distances 1, 2, 3, 7, 9 and 10 km."""
    positions = np.array([[0.0, 0.0], [1e3, 0.0], [3e3, 0.0], [10e3, 0.0]])
    altitudes = np.full(4, 10_000.0)
    selection = closest_pairs(positions, altitudes, 40e3, 300.0, 4)
    assert list(zip(selection.own.tolist(), selection.intruder.tolist())) == [
        (0, 1),
        (1, 0),
        (1, 2),
        (2, 1),
    ]
    assert selection.in_range == 12 and selection.dropped == 8
    odd = closest_pairs(positions, altitudes, 40e3, 300.0, 5)
    assert np.array_equal(odd.own, selection.own) and np.array_equal(
        odd.intruder, selection.intruder
    )
    assert closest_pairs(positions, altitudes, 2.5e3, 300.0, 100).in_range == 4
    assert len(closest_pairs(positions, altitudes, 40e3, 300.0, 0).own) == 0


@pytest.mark.parametrize("altitude_step", [0.0, 3.0])
def test_pair_bound_holds_for_ten_thousand_co_located_aircraft(altitude_step):
    """10,000 aircraft at one point (about 10^8 pairs in range), level or stacked 3 m apart: the
    max_pairs are chosen and the rest counted without listing them."""
    n = 10_000
    selection = closest_pairs(
        np.zeros((n, 2)), 10_000.0 + altitude_step * np.arange(n), 200e3, 300.0, 6000
    )
    assert len(selection.own) == 6000
    # aircraft within 300 m above each one (3 m apart: 99)
    above = 99 if altitude_step else n
    assert selection.in_range == 2 * sum(min(above, n - 1 - k) for k in range(n))
    assert np.all(selection.own != selection.intruder)
