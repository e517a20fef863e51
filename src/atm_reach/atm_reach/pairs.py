"""Aircraft pairs in the relative coordinates of the conflict model (thesis Eq. 3.29).

For an own ship i and an intruder j, the relative state is the intruder's position in
the own ship's body frame (x1 ahead, x2 to the left) and the heading difference:

    (x1, x2) = R(-h_i) (p_j - p_i),    x3 = (h_j - h_i) mod 2 pi
"""

from __future__ import annotations

import numpy as np


def candidate_pairs(positions: np.ndarray, altitudes: np.ndarray, horizontal_range: float,
                    vertical_separation: float) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (own, intruder), own != intruder, close enough to evaluate.

    Args:
        positions: (n, 2) ENU horizontal positions [m].
        altitudes: (n,) [m].
        horizontal_range: only pairs closer than this horizontally [m].
        vertical_separation: only pairs closer than this vertically [m].

    Returns:
        (own, intruder): int arrays of the same length, every ordered pair once.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    altitudes = np.asarray(altitudes, dtype=float).reshape(-1)
    horizontal = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
    vertical = np.abs(altitudes[:, None] - altitudes[None, :])
    close = (horizontal < horizontal_range) & (vertical < vertical_separation)
    np.fill_diagonal(close, False)
    own, intruder = np.nonzero(close)
    return own, intruder


def relative_states(positions: np.ndarray, headings: np.ndarray, own: np.ndarray,
                    intruder: np.ndarray) -> np.ndarray:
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
