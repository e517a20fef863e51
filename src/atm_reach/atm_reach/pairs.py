"""Aircraft pairs in the relative coordinates of the conflict model (thesis Eq. 3.29).

For an own ship i and an intruder j, the relative state is the intruder's position in
the own ship's body frame (x1 ahead, x2 to the left) and the heading difference:

    (x1, x2) = R(-h_i) (p_j - p_i),    x3 = (h_j - h_i) mod 2 pi

Pairs in range are found on k-d trees of the horizontal positions
(:class:`scipy.spatial.cKDTree`): the work grows with the pairs in range, not with the
square of the number of aircraft. :func:`closest_pairs` also bounds what it returns and
what it holds: beyond ``max_pairs`` it keeps the pairs closest horizontally and counts the
others, with memory of order ``BLOCK_SIZE ** 2 + max_pairs`` however the aircraft lie.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

#: Aircraft per altitude block of :func:`closest_pairs` (the pairs of two blocks are compared at
#: once).
BLOCK_SIZE = 256
#: Relative half-width of the shell around the horizontal range in which pairs a k-d tree counts
#: are decided again on their distances (the tree's rounding may differ from NumPy's).
_SHELL = 1e-9


class PairSelection(NamedTuple):
    """Ordered pairs chosen for evaluation among those in range.

    Attributes:
        own, intruder: (m,) int indices: both orders of every chosen pair, sorted by (own,
            intruder).
        in_range: ordered pairs in range, chosen or not.
    """

    own: np.ndarray
    intruder: np.ndarray
    in_range: int

    @property
    def dropped(self) -> int:
        """Ordered pairs in range that were not chosen."""
        return self.in_range - len(self.own)


def _finite(
    positions: np.ndarray, altitudes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 2) positions [m], (n,) altitudes [m] as float arrays, and the indices of the finite
    aircraft."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    altitudes = np.asarray(altitudes, dtype=float).reshape(-1)
    finite = np.all(np.isfinite(positions), axis=1) & np.isfinite(altitudes)
    return positions, altitudes, np.flatnonzero(finite)


def _both_orders(first: np.ndarray, second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(own, intruder) of the unordered pairs (first, second), each in both orders, sorted by (own,
    intruder)."""
    own = np.concatenate([first, second]).astype(np.intp)
    intruder = np.concatenate([second, first]).astype(np.intp)
    order = np.argsort(own * (int(intruder.max(initial=0)) + 1) + intruder, kind="stable")
    return own[order], intruder[order]


def _horizontal(positions: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Horizontal distances [m] of the pairs (first, second) of (n, 2) positions [m] (as
    ``np.linalg.norm``)."""
    east = positions[first, 0] - positions[second, 0]
    north = positions[first, 1] - positions[second, 1]
    return np.sqrt(east * east + north * north)


def candidate_pairs(
    positions: np.ndarray,
    altitudes: np.ndarray,
    horizontal_range: float,
    vertical_separation: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (own, intruder), own != intruder, close enough to evaluate: all of them.

    A pair is close enough when it is closer than ``horizontal_range`` horizontally and
    than ``vertical_separation`` vertically; aircraft with a non-finite position or
    altitude are in no pair. Time and memory grow with the pairs in range (every pair of
    n co-located aircraft: n (n - 1)); :func:`closest_pairs` bounds them.

    Args:
        positions: (n, 2) ENU horizontal positions [m].
        altitudes: (n,) [m].
        horizontal_range: only pairs closer than this horizontally [m].
        vertical_separation: only pairs closer than this vertically [m].

    Returns:
        (own, intruder): int arrays of the same length, every ordered pair once, sorted by (own,
            intruder).
    """
    positions, altitudes, usable = _finite(positions, altitudes)
    if len(usable) < 2 or not (horizontal_range > 0.0 and vertical_separation > 0.0):
        return _both_orders(np.zeros(0, np.intp), np.zeros(0, np.intp))
    found = cKDTree(positions[usable]).query_pairs(
        horizontal_range * (1.0 + _SHELL), output_type="ndarray"
    )
    first, second = usable[found[:, 0]], usable[found[:, 1]]
    close = (_horizontal(positions, first, second) < horizontal_range) & (
        np.abs(altitudes[first] - altitudes[second]) < vertical_separation
    )
    return _both_orders(first[close], second[close])


def _blocks(
    altitudes: np.ndarray, block_size: int, vertical_separation: float
) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) of the blocks of aircraft sorted by ``altitudes``: at most ``block_size``
    each, and a new block wherever the altitude steps up by ``vertical_separation`` or more
    (aircraft on flight levels further apart than that then never share a block, and the
    pairs of two blocks are either all close enough vertically or none)."""
    size = max(1, int(block_size))
    steps = np.flatnonzero(np.diff(altitudes) >= vertical_separation) + 1
    groups = np.concatenate(([0], steps, [len(altitudes)]))
    starts = np.concatenate(
        [np.arange(start, end, size) for start, end in zip(groups[:-1], groups[1:])]
        + [np.zeros(0, dtype=np.int64)]
    ).astype(np.intp)
    ends = np.append(starts[1:], len(altitudes)).astype(np.intp)[: len(starts)]
    return starts, ends


def _count_in_range(tree_a: cKDTree, tree_b: cKDTree, same: bool, horizontal_range: float) -> int:
    """Pairs of an aircraft of block a and one of block b closer than ``horizontal_range``
    horizontally (``same``: a is b, each unordered pair once); exact as the distances NumPy
    computes."""
    low, high = tree_a.count_neighbors(
        tree_b, [horizontal_range * (1.0 - _SHELL), horizontal_range * (1.0 + _SHELL)]
    )
    # pairs at about the range: counted on their distances, as listed pairs are decided
    if low != high:
        positions_a, positions_b = tree_a.data, tree_b.data
        distance = np.linalg.norm(positions_a[:, None, :] - positions_b[None, :, :], axis=2)
        low = int(np.count_nonzero(distance < horizontal_range))
    return (int(low) - tree_a.n) // 2 if same else int(low)


def closest_pairs(
    positions: np.ndarray,
    altitudes: np.ndarray,
    horizontal_range: float,
    vertical_separation: float,
    max_pairs: int,
    block_size: int = BLOCK_SIZE,
    owned: np.ndarray | None = None,
) -> PairSelection:
    """The ordered pairs close enough to evaluate (as :func:`candidate_pairs`), at most
    ``max_pairs``.

    When more are in range, the pairs closest horizontally are chosen; both orders of a
    pair are chosen or dropped together (at most ``max_pairs // 2`` pairs), and among pairs
    at the same distance the first found is kept. The others are counted, not listed.

    The aircraft are sorted by altitude into blocks of ``block_size``. Two blocks whose
    aircraft are all within ``vertical_separation`` of each other have their pairs in range
    counted on k-d trees and listed only while closer than the farthest pair kept so far
    (once ``max_pairs`` are kept); two blocks only partly within it are compared pair by
    pair; blocks farther apart vertically are skipped. Memory is of order
    ``block_size ** 2 + max_pairs`` pairs; co-located aircraft cost one tree count per two blocks.

    Args:
        positions: (n, 2) ENU horizontal positions [m].
        altitudes: (n,) [m].
        horizontal_range: only pairs closer than this horizontally [m].
        vertical_separation: only pairs closer than this vertically [m].
        max_pairs: most ordered pairs returned (>= 0).
        block_size: aircraft per altitude block (>= 1).
        owned: (n,) bool, the aircraft whose pairs as own ship are wanted (None: all); see
            :func:`owned_pairs`.

    Returns:
        The chosen pairs, sorted by (own, intruder), and the count of ordered pairs in range.
    """
    if owned is not None:
        return owned_pairs(
            positions,
            altitudes,
            horizontal_range,
            vertical_separation,
            max_pairs,
            owned,
            block_size,
        )
    positions, altitudes, usable = _finite(positions, altitudes)
    capacity = max(0, int(max_pairs)) // 2  # unordered pairs kept
    if len(usable) < 2 or not (horizontal_range > 0.0 and vertical_separation > 0.0):
        return PairSelection(*_both_orders(np.zeros(0, np.intp), np.zeros(0, np.intp)), 0)
    order = usable[np.argsort(altitudes[usable], kind="stable")]
    xy, z = positions[order], altitudes[order]
    starts, ends = _blocks(z, block_size, vertical_separation)
    trees = [cKDTree(xy[start:end]) for start, end in zip(starts, ends)]
    in_range = 0
    kept_first, kept_second, kept_distance = (
        np.zeros(0, np.intp),
        np.zeros(0, np.intp),
        np.zeros(0),
    )
    bound = np.inf if capacity else 0.0  # only pairs closer than this can still be kept [m]
    for a, (start_a, end_a) in enumerate(zip(starts, ends)):
        for b in range(a, len(starts)):
            start_b, end_b = starts[b], ends[b]
            if z[start_b] - z[end_a - 1] >= vertical_separation:
                break  # this block and every later one are too high
            limit = min(horizontal_range, bound)
            if z[end_b - 1] - z[start_a] < vertical_separation:
                # Every pair of the two blocks is close enough vertically: count on the trees, list
                # the close ones.
                count = _count_in_range(trees[a], trees[b], a == b, horizontal_range)
                in_range += count
                if count == 0 or limit == 0.0:
                    continue
                if a == b:
                    found = trees[a].query_pairs(limit * (1.0 + _SHELL), output_type="ndarray")
                    first, second = found[:, 0] + start_a, found[:, 1] + start_a
                else:
                    found = trees[a].sparse_distance_matrix(
                        trees[b], limit * (1.0 + _SHELL), output_type="ndarray"
                    )
                    first, second = (
                        found["i"].astype(np.intp) + start_a,
                        found["j"].astype(np.intp) + start_b,
                    )
                distance = _horizontal(xy, first, second)
                keep = distance < limit
                first, second, distance = first[keep], second[keep], distance[keep]
            else:
                # Only some pairs are close enough vertically: those of each aircraft of block a
                # are a run
                # of block b (sorted by altitude), taken a little wide and decided on the
                # altitudes.
                first = np.arange(start_a, end_a)
                low = first + 1 if a == b else np.full(len(first), start_b)
                high = start_b + np.searchsorted(
                    z[start_b:end_b], z[first] + vertical_separation * (1.0 + _SHELL), side="right"
                )
                runs = np.maximum(high - low, 0)
                first = np.repeat(first, runs)
                second = (
                    np.arange(len(first))
                    - np.repeat(np.cumsum(runs) - runs, runs)
                    + np.repeat(low, runs)
                )
                distance = _horizontal(xy, first, second)
                close = (distance < horizontal_range) & (
                    np.abs(z[first] - z[second]) < vertical_separation
                )
                in_range += int(np.count_nonzero(close))
                keep = close & (distance < limit)
                first, second, distance = first[keep], second[keep], distance[keep]
            if len(first) == 0:
                continue
            kept_first = np.concatenate([kept_first, first])
            kept_second = np.concatenate([kept_second, second])
            kept_distance = np.concatenate([kept_distance, distance])
            if len(kept_distance) >= capacity:
                if len(kept_distance) > capacity:
                    closest = np.argpartition(kept_distance, capacity - 1)[:capacity]
                    kept_first, kept_second, kept_distance = (
                        kept_first[closest],
                        kept_second[closest],
                        kept_distance[closest],
                    )
                bound = float(kept_distance.max())
    own, intruder = _both_orders(order[kept_first], order[kept_second])
    return PairSelection(own, intruder, 2 * in_range)


def owned_pairs(
    positions: np.ndarray,
    altitudes: np.ndarray,
    horizontal_range: float,
    vertical_separation: float,
    max_pairs: int,
    owned: np.ndarray,
    block_size: int = BLOCK_SIZE,
) -> PairSelection:
    """The ordered pairs close enough to evaluate whose own ship is ``owned``, at most
    ``max_pairs`` (the closest horizontally; among pairs at one distance the first found).

    The ordered-pair version of :func:`closest_pairs` for an instance that owns some of the
    aircraft it sees (a region of the airspace, the others a margin around it): a pair of two
    owned aircraft gives both orders, a pair of an owned and another aircraft only the order
    with the owned one as own ship, a pair of two others none. Aircraft are compared block
    by block as in :func:`closest_pairs` (memory of order ``block_size ** 2 + max_pairs``
    pairs), every pair in range listed (no tree counts: ownership decides what counts).

    Args:
        owned: (n,) bool.
        (the others as :func:`closest_pairs`)

    Returns:
        The chosen pairs sorted by (own, intruder); ``in_range`` counts the ordered pairs in
        range that have an owned own ship.
    """
    positions, altitudes, usable = _finite(positions, altitudes)
    owned = np.asarray(owned, dtype=bool).reshape(-1)
    if owned.shape != altitudes.shape:
        raise ValueError(f"owned has {owned.size} entries for {altitudes.size} aircraft")
    capacity = max(0, int(max_pairs))  # ordered pairs kept
    if len(usable) < 2 or not (horizontal_range > 0.0 and vertical_separation > 0.0):
        return PairSelection(*_both_orders(np.zeros(0, np.intp), np.zeros(0, np.intp)), 0)
    order = usable[np.argsort(altitudes[usable], kind="stable")]
    xy, z, mine = positions[order], altitudes[order], owned[order]
    starts, ends = _blocks(z, block_size, vertical_separation)
    trees = [cKDTree(xy[start:end]) for start, end in zip(starts, ends)]
    in_range = 0
    kept_first, kept_second = np.zeros(0, np.intp), np.zeros(0, np.intp)
    kept_distance, kept_weight = np.zeros(0), np.zeros(0, np.intp)
    bound = np.inf if capacity else 0.0  # only pairs closer than this can still be kept [m]
    for a, (start_a, end_a) in enumerate(zip(starts, ends)):
        for b in range(a, len(starts)):
            start_b, end_b = starts[b], ends[b]
            if z[start_b] - z[end_a - 1] >= vertical_separation:
                break  # this block and every later one are too high
            if not (mine[start_a:end_a].any() or mine[start_b:end_b].any()):
                continue
            if a == b:
                found = trees[a].query_pairs(
                    horizontal_range * (1.0 + _SHELL), output_type="ndarray"
                )
                first, second = found[:, 0] + start_a, found[:, 1] + start_a
            else:
                found = trees[a].sparse_distance_matrix(
                    trees[b], horizontal_range * (1.0 + _SHELL), output_type="ndarray"
                )
                first = found["i"].astype(np.intp) + start_a
                second = found["j"].astype(np.intp) + start_b
            weight = mine[first].astype(np.intp) + mine[second]
            distance = _horizontal(xy, first, second)
            close = (
                (weight > 0)
                & (distance < horizontal_range)
                & (np.abs(z[first] - z[second]) < vertical_separation)
            )
            in_range += int(weight[close].sum())
            keep = close & (distance < bound)
            if not keep.any():
                continue
            kept_first = np.concatenate([kept_first, first[keep]])
            kept_second = np.concatenate([kept_second, second[keep]])
            kept_distance = np.concatenate([kept_distance, distance[keep]])
            kept_weight = np.concatenate([kept_weight, weight[keep]])
            if int(kept_weight.sum()) >= capacity:
                by_distance = np.argsort(kept_distance, kind="stable")
                within = np.cumsum(kept_weight[by_distance]) <= capacity
                chosen = by_distance[within]
                kept_first, kept_second = kept_first[chosen], kept_second[chosen]
                kept_distance, kept_weight = kept_distance[chosen], kept_weight[chosen]
                bound = float(kept_distance.max()) if len(chosen) else 0.0
    first, second = order[kept_first], order[kept_second]
    forward = owned[first]
    backward = owned[second]
    own = np.concatenate([first[forward], second[backward]]).astype(np.intp)
    intruder = np.concatenate([second[forward], first[backward]]).astype(np.intp)
    sort = np.lexsort((intruder, own))
    return PairSelection(own[sort], intruder[sort], in_range)


def relative_states(
    positions: np.ndarray, headings: np.ndarray, own: np.ndarray, intruder: np.ndarray
) -> np.ndarray:
    """Relative states of the given pairs (Eq. 3.29 coordinates).

    Args:
        positions: (n, 2) ENU [m]; headings: (n,) ENU yaw [rad].
        own, intruder: (m,) indices.

    Returns:
        (m, 3): x1 ahead [m], x2 left [m], x3 relative heading in [0, 2 pi) [rad].
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    headings = np.asarray(headings, dtype=float).reshape(-1)
    offset = positions[intruder] - positions[own]
    cos_h, sin_h = np.cos(headings[own]), np.sin(headings[own])
    ahead = cos_h * offset[:, 0] + sin_h * offset[:, 1]
    left = -sin_h * offset[:, 0] + cos_h * offset[:, 1]
    heading = np.mod(headings[intruder] - headings[own], 2.0 * np.pi)
    return np.stack([ahead, left, heading], axis=1)
