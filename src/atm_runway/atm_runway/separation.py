"""Runway (wake-turbulence) separation between landing aircraft (thesis section 5.4, Table 5.1).

Table 5.1 gives the time a trailing aircraft must stay behind a leading one at the
runway threshold, in minutes, leading category in rows and trailing category in
columns, for the categories HEAVY, B757, LARGE, SMALL (the order of
``atm_common.airspace.WakeCategory``). The thesis derives it from separation distances in nautical
miles and the aircraft landing speeds (section 5.3: ``D_t(a^i, a^j) = D(a^i, a^j) / s^j``).

Which speed reproduces the table. Dividing each entry by the *trailing* aircraft's
landing speed (150, 130, 130, 90 kt) gives exactly the round distances of
``WAKE_SEPARATION_NMI`` below (4/5/5/6 nmi behind a Heavy, 4/4/4/5 behind a B757,
2.5/2.5/2.5/4 behind a Large, 2.5 behind a Small), and those distances divided back by
the trailing landing speed give Table 5.1 to within its rounding (0.005 min). Dividing
by the trailing aircraft's *minimum* approach speed (0.88 times the landing speed, the
reading suggested by the wording of section 5.3) does not: it gives 1.82 min for
Heavy behind Heavy instead of 1.60. So Table 5.1 is distance / nominal landing speed of
the trailing aircraft, and that is the rule ``time_separation`` implements.

Everything here is SI: ``RUNWAY_SEPARATION`` is Table 5.1 converted to seconds; the
minute and nautical-mile tables are kept only as the published figures.
"""

from __future__ import annotations

import numpy as np

from atm_common.airspace import LANDING_SPEED, WakeCategory
from atm_common.units import MINUTE, NAUTICAL_MILE

#: Wake categories in table order (rows = leading, columns = trailing).
CATEGORIES: tuple[WakeCategory, ...] = (
    WakeCategory.HEAVY,
    WakeCategory.B757,
    WakeCategory.LARGE,
    WakeCategory.SMALL,
)

#: Table 5.1 as printed: runway separation [min], leading rows x trailing columns.
TABLE_5_1_MINUTES = np.array(
    [
        [1.60, 2.31, 2.31, 4.00],
        [1.60, 1.85, 1.85, 3.33],
        [1.00, 1.15, 1.15, 2.67],
        [1.00, 1.15, 1.15, 1.67],
    ]
)
TABLE_5_1_MINUTES.setflags(write=False)

#: Table 5.1 in seconds, shape (4, 4), leading rows x trailing columns [s].
RUNWAY_SEPARATION = TABLE_5_1_MINUTES * MINUTE
RUNWAY_SEPARATION.setflags(write=False)

#: Separation distances [nmi] that Table 5.1 is derived from, leading rows x trailing columns.
WAKE_SEPARATION_NMI = np.array(
    [
        [4.0, 5.0, 5.0, 6.0],
        [4.0, 4.0, 4.0, 5.0],
        [2.5, 2.5, 2.5, 4.0],
        [2.5, 2.5, 2.5, 2.5],
    ]
)
WAKE_SEPARATION_NMI.setflags(write=False)

#: Landing speed of each category in table order [m/s] (thesis section 5.4).
LANDING_SPEEDS = np.array([LANDING_SPEED[c] for c in CATEGORIES])
LANDING_SPEEDS.setflags(write=False)


def time_separation(distance: np.ndarray, trailing_speed: np.ndarray) -> np.ndarray:
    """Distance-based separation converted to time behind the leader (section 5.3).

    Args:
        distance: separation distances, shape (k, k) [m], leading rows x trailing columns.
        trailing_speed: speed at which each category covers that distance, shape (k,) [m/s]
            (the nominal landing speed reproduces Table 5.1).

    Returns:
        Separation times, shape (k, k) [s]: ``distance[i, j] / trailing_speed[j]``.
    """
    distance = np.asarray(distance, dtype=float)
    trailing_speed = np.asarray(trailing_speed, dtype=float)
    if (
        distance.ndim != 2
        or distance.shape[0] != distance.shape[1]
        or trailing_speed.shape != (distance.shape[1],)
    ):
        raise ValueError("distance must be (k, k) and trailing_speed (k,)")
    if np.any(trailing_speed <= 0):
        raise ValueError("speeds must be positive")
    return distance / trailing_speed[None, :]


def distance_rule_separation() -> np.ndarray:
    """Table 5.1 recomputed from ``WAKE_SEPARATION_NMI`` and the landing speeds, shape (4, 4)
    [s]."""
    return time_separation(WAKE_SEPARATION_NMI * NAUTICAL_MILE, LANDING_SPEEDS)


def separation_matrix(
    categories: np.ndarray | list[int], table: np.ndarray = RUNWAY_SEPARATION
) -> np.ndarray:
    """Pairwise separation between individual aircraft from a category table.

    Args:
        categories: wake category of each aircraft (``WakeCategory`` values), shape (n,).
        table: category table, shape (4, 4) [s], leading rows x trailing columns.

    Returns:
        Shape (n, n) [s]: entry (i, j) is the time aircraft j must land after aircraft i
        when i leads on the same runway.
    """
    index = np.asarray(categories, dtype=int)
    return np.asarray(table, dtype=float)[index[:, None], index[None, :]]


def satisfies_triangle_inequality(table: np.ndarray, tolerance: float = 1e-9) -> bool:
    """Whether ``table[a, c] <= table[a, b] + table[b, c]`` for all categories a, b, c.

    When it holds, separating each aircraft from its immediate predecessor on a runway
    separates it from every earlier one too (the consecutive constraints of Problem 5.8
    imply all pairwise ones).
    """
    table = np.asarray(table, dtype=float)
    through = table[:, :, None] + table[None, :, :]  # [a, b, c] = table[a, b] + table[b, c]
    return bool(np.all(table[:, None, :] <= through + tolerance))


def row_classes(rows: np.ndarray) -> np.ndarray:
    """Class index of each row, equal rows sharing one, shape (n,)."""
    seen: dict[bytes, int] = {}
    return np.array([seen.setdefault(row.tobytes(), len(seen)) for row in rows], dtype=int)


_TRIANGLE_CACHE: dict[bytes, bool] = {}


def pairwise_triangle_inequality(separation: np.ndarray, tolerance: float = 1e-9) -> bool:
    """``satisfies_triangle_inequality`` for an aircraft-pair matrix, shape (n, n) [s].

    Aircraft with equal rows and equal columns are interchangeable in the inequality
    S[i, k] <= S[i, j] + S[j, k], so it is checked on one representative of each
    (row, column) class: at most 4 for matrices built from Table 5.1. Results are cached
    by matrix content (a switch-time sweep asks about the same matrix many times).
    """
    separation = np.ascontiguousarray(separation, dtype=float)
    if separation.shape[0] < 3:
        return True
    key = separation.tobytes() + str(separation.shape).encode()
    if key not in _TRIANGLE_CACHE:
        if len(_TRIANGLE_CACHE) > 64:
            _TRIANGLE_CACHE.clear()
        pair_class = row_classes(
            np.stack(
                [row_classes(separation), row_classes(np.ascontiguousarray(separation.T))], axis=1
            )
        )
        _, representatives = np.unique(pair_class, return_index=True)
        _TRIANGLE_CACHE[key] = satisfies_triangle_inequality(
            separation[np.ix_(representatives, representatives)], tolerance
        )
    return _TRIANGLE_CACHE[key]
