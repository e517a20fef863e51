"""Example 3.2 of the thesis against its closed form (section 3.3, Eq. 3.20-3.21).

Independent truths:

* Eq. 3.21 written out here: with a uniform noise U(-1, 1) and the target [-1/4, 1/4],
  ``H = |[m - 1, m + 1] n [-1/4, 1/4]| / 2`` for the mean ``m`` of the next state, i.e.
  1/4 for |m| <= 3/4, 5/8 - |m|/2 for 3/4 < |m| <= 5/4 and 0 beyond; maximised over the
  discrete control set and minimised over the discrete adversary set by brute force.
* The thesis's closed-form maxmin probabilities and policies, where the discrete
  action set contains the continuous optimiser (mode q1: every grid node), and, in mode
  q2 where ``-v0/2`` is 1/64 off the action grid, the closed form minus half that offset.
"""

from __future__ import annotations

import numpy as np
import pytest

from atm_reach.models.example32 import Example32Parameters, solve_example

pytestmark = pytest.mark.unit


def closed_form_h(mean: np.ndarray) -> np.ndarray:
    """Eq. 3.21: probability that mean + U(-1, 1) lands in [-1/4, 1/4]."""
    m = np.abs(mean)
    return np.where(m <= 0.75, 0.25, np.where(m <= 1.25, 0.625 - 0.5 * m, 0.0))


def thesis_value(mode: int, v0: np.ndarray) -> np.ndarray:
    """The thesis's r*(q, v0) for N = 1 (section 3.3)."""
    a = np.abs(v0)
    if mode == 0:
        return np.where(
            a <= 0.25, 1.0, np.where(a <= 0.5, 0.125, np.where(a <= 0.625, 0.625 - a, 0.0))
        )
    return np.where(a <= 0.25, 1.0, np.where(a <= 2.0, 0.125, 0.0))


@pytest.fixture(scope="module")
def solved():
    parameters = Example32Parameters()
    grid, result = solve_example(parameters)
    return parameters, grid, result


def test_values_equal_brute_force_maxmin_of_eq_3_21(solved):
    parameters, grid, result = solved
    actions = parameters.actions
    v = grid.points(1)
    for mode, gain in ((0, 2.0), (1, 0.5)):
        means = gain * v[:, None, None] + actions[None, :, None] + actions[None, None, :]
        maxmin = closed_form_h(means).min(axis=2).max(axis=1)
        expected = np.where(np.abs(v) < 0.25, 1.0, np.where(np.abs(v) < 2.0, maxmin, 0.0))
        np.testing.assert_allclose(result.values[1][mode], expected, atol=1e-12)


def test_mode_q1_matches_the_thesis_closed_form_exactly(solved):
    _, grid, result = solved
    v = grid.points(1)
    np.testing.assert_allclose(result.values[1][0], thesis_value(0, v), atol=1e-12)


def test_mode_q2_matches_the_closed_form_up_to_the_action_grid(solved):
    parameters, grid, result = solved
    v = grid.points(1)
    offset = np.min(np.abs(-v[:, None] / 2 - parameters.actions[None, :]), axis=1)
    band = (np.abs(v) > 0.25) & (np.abs(v) < 2.0)
    assert np.allclose(offset[band], 1.0 / 64.0)
    np.testing.assert_allclose(
        result.values[1][1][band], thesis_value(1, v)[band] - offset[band] / 2, atol=1e-12
    )
    np.testing.assert_allclose(result.values[1][1][~band], thesis_value(1, v)[~band], atol=1e-12)


def test_maxmin_policies_are_the_thesis_policies(solved):
    parameters, grid, result = solved
    actions = parameters.actions
    v = grid.points(1)
    control = result.control[0]
    # Mode q1: mu* = -2 v0 (clipped to [-1, 1]) wherever the value is positive and undetermined
    # elsewhere.
    live = (np.abs(v) > 0.25) & (np.abs(v) < 0.625)
    np.testing.assert_allclose(
        actions[control[0][live]], np.clip(-2.0 * v[live], -1.0, 1.0), atol=1e-12
    )
    # Mode q2: mu* = -v0 / 2, here the nearest action (unique, 1/64 away).
    live = (np.abs(v) > 0.25) & (np.abs(v) < 2.0)
    nearest = actions[np.argmin(np.abs(-v[live, None] / 2 - actions[None, :]), axis=1)]
    np.testing.assert_allclose(actions[control[1][live]], nearest, atol=1e-12)
    # No decision in the target or outside the safe set.
    assert np.all(control[:, np.abs(v) < 0.25] == -1) and np.all(control[:, np.abs(v) > 2.0] == -1)


def test_worst_case_adversary_is_the_thesis_strategy(solved):
    parameters, grid, result = solved
    actions = parameters.actions
    v = grid.points(1)
    adversary = result.adversary[0]  # (n_control, mode, v): reply to every control
    for mode, gain in ((0, 2.0), (1, 0.5)):
        live = (np.abs(v) > 0.25) & (np.abs(v) < 2.0)
        drift = gain * v[live][None, :] + actions[:, None]  # (n_control, n_live)
        thesis_reply = np.where(drift < 0, -1.0, 1.0)  # gamma*(x, a) of section 3.3
        chosen = actions[adversary[:, mode][:, live]]
        h_chosen = closed_form_h(drift + chosen)
        h_thesis = closed_form_h(drift + thesis_reply)
        h_all = closed_form_h(drift[..., None] + actions[None, None, :])
        # The DP's reply is a worst case, as bad as the thesis's ...
        np.testing.assert_allclose(h_chosen, h_all.min(axis=-1), atol=1e-12)
        np.testing.assert_allclose(h_chosen, h_thesis, atol=1e-12)
        # ... and is the thesis's reply wherever the worst case is unique.
        unique = (
            np.sum(np.isclose(h_all, h_all.min(axis=-1, keepdims=True), atol=1e-12), axis=-1) == 1
        )
        assert unique.sum() >= 20
        np.testing.assert_array_equal(chosen[unique], thesis_reply[unique])
