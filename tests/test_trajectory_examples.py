"""Examples 2.1 (two-gear car) and 2.2 (switched LQR) of the thesis, solved by Stage 1.

Independent truths: for the LQR, the switch time minimising J*(s) = x0^T K_s(0) x0 computed
from the Riccati equation with scipy (brute force over s), and the first-order condition
of Corollary 2.1; for the car, the speed where the gear factors are equal (root finding).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from atm_trajectory.simulate import SimulationSettings, simulate
from atm_trajectory.stage1 import Stage1Guess, Stage1Settings, transcription
from atm_trajectory.switched import Mode, SwitchedSystem
from atm_trajectory.variations import switch_time_gradient

pytestmark = pytest.mark.unit

# ---------------------------------------------------------------- Example 2.2
A1 = np.array([[-0.5, 2.0], [-2.0, -0.5]])
A2 = np.array([[0.5, 0.0], [1.0, -1.0]])
B = np.array([[0.0], [1.0]])
Q1, Q2, QF = np.diag([2.0, 0.2]), np.diag([0.2, 1.0]), np.eye(2)
R = np.array([[0.5]])
LQR_TF, LQR_X0 = 2.0, np.array([1.0, 1.0])


def _riccati(
    t_from: float, t_to: float, K_end: np.ndarray, A: np.ndarray, Q: np.ndarray
) -> np.ndarray:
    """-dK/dt = K A + A^T K - K B R^-1 B^T K + Q, integrated from t_from back to t_to."""

    def rhs(t, k):
        K = k.reshape(2, 2)
        return -(K @ A + A.T @ K - K @ B @ np.linalg.solve(R, B.T) @ K + Q).ravel()

    return (
        solve_ivp(rhs, (t_from, t_to), K_end.ravel(), rtol=1e-11, atol=1e-13)
        .y[:, -1]
        .reshape(2, 2)
    )


def _lqr_system() -> SwitchedSystem:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 0)
    modes = tuple(
        Mode(
            q,
            f"A{q}",
            ca.Function(f"f{q}", [x, u, p], [ca.mtimes(A, x) + ca.mtimes(B, u)]),
            ca.Function(f"l{q}", [x, u, p], [ca.bilin(Q, x, x) + ca.bilin(R, u, u)]),
            (0,),
            ca.Function(f"b{q}", [x, p], [ca.DM([-50.0]), ca.DM([50.0])]),
            (np.array([-50.0]), np.array([50.0])),
            np.zeros(1),
        )
        for q, A, Q in ((1, A1, Q1), (2, A2, Q2))
    )
    return SwitchedSystem(
        ("x1", "x2"),
        ("u",),
        modes,
        ca.Function("h", [x, p], [-1.0 + 0 * x[0]]),
        ("none",),
        ca.Function("g", [x, p], [ca.bilin(QF, x, x)]),
        0,
        np.ones(2),
        np.ones(1),
    )


def test_switched_lqr_switch_time_meets_first_order_condition() -> None:
    system = _lqr_system()
    settings = Stage1Settings(
        scheme="hermite_simpson", samples_per_mode=40, constraint_subsamples=0
    )
    nlp = transcription(system, (1, 2), settings)
    guess = Stage1Guess(
        np.array([1.0, 1.0]), np.tile(LQR_X0[:, None], (1, 81)), (np.zeros((1, 41)),) * 2
    )
    solution = nlp.solve(LQR_X0, np.zeros(0), guess, final_time_bounds=(LQR_TF, LQR_TF))
    assert solution.success
    s = solution.durations[0]
    assert abs(solution.boundaries[-1] - LQR_TF) < 1e-9

    def optimal_cost(switch: float) -> float:
        K_switch = _riccati(LQR_TF, switch, QF, A2, Q2)
        K0 = _riccati(switch, 0.0, K_switch, A1, Q1)
        return float(LQR_X0 @ K0 @ LQR_X0)

    brute = minimize_scalar(
        optimal_cost, bounds=(0.3, 1.9), method="bounded", options={"xatol": 1e-9}
    )
    assert abs(s - brute.x) < 1e-4
    assert abs(solution.nlp_cost - brute.fun) < 1e-5 * brute.fun
    # Corollary 2.1 / Example 2.2 at the switch. With the cost written without 1/2 factors the
    # Riccati solution K_r gives V = x^T K_r x, so the costate is p = 2 K_r x; the thesis's
    # condition x^T (K (A1 - A2) + Q1 - Q2) x = 0 holds with K defined by p = K x, K = 2 K_r.
    trajectory = simulate(
        system, solution.control(), LQR_X0, np.zeros(0), SimulationSettings(max_step=1e-3)
    )
    x_s = trajectory.states[trajectory.segment_nodes[1, 0]]
    K = 2.0 * _riccati(LQR_TF, s, QF, A2, Q2)
    condition = x_s @ (K @ (A1 - A2) + Q1 - Q2) @ x_s
    scale = abs(x_s @ K @ (A1 - A2) @ x_s) + abs(x_s @ (Q1 - Q2) @ x_s)
    assert abs(condition) < 1e-4 * scale
    # and the same through Prop. 2.1 on the dense trajectory (the input is continuous, B1 = B2)
    assert abs(switch_time_gradient(system, trajectory).forward[0]) < 1e-4 * scale


# ---------------------------------------------------------------- Example 2.1
def gear1(v):
    return 2.0 / (1.0 + 0.3 * v)  # decreasing


def gear2(v):
    return 0.5 + 0.02 * v  # increasing


def _car_system() -> SwitchedSystem:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 1)

    def mode(q: int, h) -> Mode:
        return Mode(
            q,
            f"gear {q}",
            ca.Function(f"f{q}", [x, u, p], [ca.vertcat(x[1], h(x[1]) * u[0])]),
            # l penalises the speed (Example 2.1); free t_f, so it also contains the time
            ca.Function(f"l{q}", [x, u, p], [1.0 + 0.001 * x[1] ** 2 + 0 * u[0]]),
            (0,),
            ca.Function(f"b{q}", [x, p], [ca.DM([-1.0]) + 0 * x[0], ca.DM([1.0]) + 0 * x[0]]),
            (np.array([-1.0]), np.array([1.0])),
            np.zeros(1),
        )

    return SwitchedSystem(
        ("position", "speed"),
        ("throttle",),
        (mode(1, gear1), mode(2, gear2)),
        ca.Function("h", [x, p], [-1.0 + 0 * x[0]]),
        ("none",),
        ca.Function("g", [x, p], [0 * x[0]]),
        1,
        np.array([50.0, 5.0]),
        np.ones(1),
        time_scale=10.0,
        terminal_constraints=ca.Function("c", [x, p], [ca.vertcat(x[0] - p[0], x[1])]),
    )


def test_two_gear_car_switches_where_the_gears_are_equally_efficient() -> None:
    """From (0, 0) to (200 m, 0): gear 1, gear 2 accelerating, gear 2 braking, gear 1.

    Gear 2 appears twice so that the throttle reversal (bang-bang, Example 2.1) falls on a
    switch time rather than inside a sampled mode.
    """
    system = _car_system()
    n_s = 30
    nlp = transcription(
        system,
        (1, 2, 2, 1),
        Stage1Settings(scheme="hermite_simpson", samples_per_mode=n_s, constraint_subsamples=0),
    )
    M = 4 * n_s
    states = np.stack(
        [np.linspace(0.0, 200.0, M + 1), 8.0 * np.sin(np.linspace(0.0, np.pi, M + 1))]
    )
    ones = np.ones((1, n_s + 1))
    guess = Stage1Guess(np.full(4, 6.0), states, (ones, ones, -ones, -ones))
    solution = nlp.solve(np.zeros(2), np.array([200.0]), guess)
    assert solution.success
    equal_speed = brentq(lambda v: gear1(v) - gear2(v), 0.0, 50.0)
    for boundary in (1, 3):  # gear changes (boundary 2 is gear 2 -> gear 2)
        speed = solution.states[1, boundary * n_s]
        assert abs(speed - equal_speed) < 1e-3 * equal_speed
    np.testing.assert_allclose(solution.states[:, -1], [200.0, 0.0], atol=1e-6)
    assert np.all(solution.inputs[0] > 0.99) and np.all(solution.inputs[3] < -0.99)  # bang-bang


def test_defect_multipliers_approximate_the_costate() -> None:
    """The NLP multipliers of the Hermite-Simpson defects give the discrete costates (no active
    state constraints here): within 5 % of the RK4 discrete adjoint of the re-simulated plan."""
    from atm_trajectory.simulate import costates

    system = _lqr_system()
    settings = Stage1Settings(
        scheme="hermite_simpson", samples_per_mode=40, constraint_subsamples=0
    )
    nlp = transcription(system, (1, 2), settings)
    guess = Stage1Guess(
        np.array([1.0, 1.0]), np.tile(LQR_X0[:, None], (1, 81)), (np.zeros((1, 41)),) * 2
    )
    solution = nlp.solve(LQR_X0, np.zeros(0), guess, final_time_bounds=(LQR_TF, LQR_TF))
    trajectory = simulate(
        system, solution.control(), LQR_X0, np.zeros(0), SimulationSettings(max_step=1e-3)
    )
    dense = costates(system, trajectory)
    from_multipliers = solution.nlp_costates(system)  # defect k -> p(t_{k+1})
    scale = np.abs(dense).max()
    for k in range(0, 80, 7):
        t = solution.node_times[k + 1]
        reference = np.array([np.interp(t, trajectory.times, dense[:, i]) for i in range(2)])
        assert np.abs(from_multipliers[:, k] - reference).max() < 0.05 * scale
