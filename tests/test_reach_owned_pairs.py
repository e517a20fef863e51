"""Pairs of an instance that owns part of the airspace (atm_reach.pairs.owned_pairs) and the
region helpers of reach_avoid, against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_reach.pairs import _blocks, candidate_pairs, closest_pairs
from atm_reach.reach_node import UNBOUNDED, region_bounds, region_mask, within_range

pytestmark = pytest.mark.unit

RANGE, VERTICAL = 200e3, 300.0


def brute_force(xy, z, owned) -> set[tuple[int, int]]:
    """Ordered pairs in range whose own ship is owned, over all n (n - 1) pairs."""
    n = len(z)
    found = set()
    for i in range(n):
        if not owned[i] or not (np.all(np.isfinite(xy[i])) and np.isfinite(z[i])):
            continue
        for j in range(n):
            if j != i and np.hypot(*(xy[j] - xy[i])) < RANGE and abs(z[j] - z[i]) < VERTICAL:
                found.add((i, j))
    return found


@pytest.mark.parametrize("seed", range(6))
def test_owned_pairs_are_the_pairs_in_range_with_an_owned_own_ship(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 300))
    xy = rng.uniform(0.0, rng.uniform(100e3, 1500e3), (n, 2))
    # flight levels, and with odd seeds aircraft between them (climbing, descending)
    z = 304.8 * rng.integers(0, 6, n) + (rng.normal(0.0, 150.0, n) if seed % 2 else 0.0)
    xy[0] = np.nan if seed == 3 else xy[0]
    owned = rng.random(n) < 0.5
    truth = brute_force(xy, z, owned)
    for block in (1, 7, 64, 256):
        selection = closest_pairs(xy, z, RANGE, VERTICAL, 10**9, block, owned=owned)
        got = list(zip(selection.own.tolist(), selection.intruder.tolist()))
        assert got == sorted(got)
        assert set(got) == truth and len(got) == len(truth)
        assert selection.in_range == len(truth) and selection.dropped == 0
    # all owned: both orders of every pair, as candidate_pairs lists them
    everyone = closest_pairs(xy, z, RANGE, VERTICAL, 10**9, owned=np.ones(n, dtype=bool))
    own, intruder = candidate_pairs(xy, z, RANGE, VERTICAL)
    assert np.array_equal(everyone.own, own) and np.array_equal(everyone.intruder, intruder)


def test_owned_pairs_keep_the_closest_within_max_pairs():
    rng = np.random.default_rng(9)
    xy = rng.uniform(0.0, 400e3, (250, 2))
    z = np.zeros(250)
    owned = rng.random(250) < 0.4
    truth = brute_force(xy, z, owned)
    distance = {pair: float(np.hypot(*(xy[pair[0]] - xy[pair[1]]))) for pair in truth}
    for cap in (0, 1, 2, 17, 500, len(truth) - 1):
        selection = closest_pairs(xy, z, RANGE, VERTICAL, cap, 32, owned=owned)
        kept = set(zip(selection.own.tolist(), selection.intruder.tolist()))
        assert len(kept) <= cap and kept <= truth
        assert selection.in_range == len(truth)
        dropped = truth - kept
        if kept and dropped:
            assert min(distance[p] for p in dropped) >= max(distance[p] for p in kept)


def test_blocks_split_at_flight_level_steps():
    z = np.array([0.0, 10.0, 20.0, 400.0, 401.0, 402.0, 403.0, 1000.0])
    starts, ends = _blocks(z, 2, 300.0)
    assert starts.tolist() == [0, 2, 3, 5, 7] and ends.tolist() == [2, 3, 5, 7, 8]
    starts, ends = _blocks(np.zeros(0), 4, 300.0)
    assert starts.size == 0 and ends.size == 0


def test_region_helpers():
    region = region_bounds([0.0, math.inf, -5.0, 5.0])
    east = np.array([0.0, -1e-9, 10.0, 10.0, -3.0])
    north = np.array([0.0, 0.0, 5.0, -5.0, 0.0])
    # half-open: min <= x < max
    assert region_mask(region, east, north).tolist() == [True, False, False, True, False]
    assert within_range(region, east, north, 4.0).tolist() == [True, True, True, True, True]
    assert within_range(region, np.array([-4.0, -3.0]), np.array([9.0, 8.0]), 5.0).tolist() == [
        False,
        True,
    ]
    assert region_mask(UNBOUNDED, east, north).all()
    for bad in ([0.0, 1.0, 2.0], [1.0, 0.0, 0.0, 1.0], [0.0, 1.0, math.nan, 1.0]):
        with pytest.raises(ValueError):
            region_bounds(bad)
