"""Relative coordinates of aircraft pairs against hand-worked geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_reach.pairs import candidate_pairs, relative_states


def test_relative_state_of_known_geometry():
    """Own ship heading north at the origin; intruder 3 km east heading west -> 3 km to the right, pi/2."""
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
