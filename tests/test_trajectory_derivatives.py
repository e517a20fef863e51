"""Derivatives of atm_trajectory against independent finite differences.

The truth is an independent simulator: scipy's DOP853 at rtol 1e-11 integrating each mode
segment and input piece separately (so the inserted or moved mode starts exactly where it
should), on a small nonlinear switched system with three modes, a time-varying input and
running, final and constraint functions. The analytic values come from the package's RK4
discrete-adjoint costates (Prop. 2.1, Prop. 2.4).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from atm_trajectory.simulate import SimulationSettings, simulate
from atm_trajectory.switched import HybridControl, Mode, PiecewiseQuadratic, SwitchedSystem
from atm_trajectory.variations import insertion_derivatives, switch_time_gradient

pytestmark = pytest.mark.unit

FINAL_TIME = 3.0
X0 = np.array([1.0, 0.0])
PARAMETERS = np.array([0.3, -0.2])  # the final cost's target
DENSE = SimulationSettings(max_step=0.002)


def _system() -> SwitchedSystem:
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    fields = {
        1: (ca.vertcat(x[1], -ca.sin(x[0]) + u[0]), x[0] ** 2 + 0.1 * u[0] ** 2),
        2: (
            ca.vertcat(x[1] + 0.5 * x[0] * u[0], -x[0] - 0.3 * x[1] ** 3),
            0.5 * ca.sumsqr(x) + 0.2 * u[0] ** 2,
        ),
        3: (ca.vertcat(-x[0] + u[0] ** 2, x[0] * x[1]), x[1] ** 2 + 1.0),
    }
    modes = tuple(
        Mode(
            q,
            f"mode {q}",
            ca.Function(f"f{q}", [x, u, p], [f]),
            ca.Function(f"l{q}", [x, u, p], [ell]),
            (0,),
            ca.Function(f"b{q}", [x, p], [ca.DM([-2.0]), ca.DM([2.0])]),
            (np.array([-2.0]), np.array([2.0])),
            np.zeros(1),
        )
        for q, (f, ell) in fields.items()
    )
    h = ca.Function("h", [x, p], [ca.vertcat(x[0] - 5.0, x[1] ** 2 - 1.0)])
    g = ca.Function("g", [x, p], [ca.sumsqr(x - p)])
    return SwitchedSystem(
        ("a", "b"), ("u",), modes, h, ("x_max", "speed"), g, 2, np.ones(2), np.ones(1)
    )


SYSTEM = _system()
# mu(t) as one signal of absolute time, restricted to each segment (Prop. 2.1 holds mu(t) fixed).
_KNOTS = np.linspace(0.0, FINAL_TIME, 31)
SIGNAL = PiecewiseQuadratic.linear(_KNOTS, (0.5 * np.sin(1.3 * _KNOTS) + 0.2)[:, None])


def _control(switches: tuple[float, float]) -> HybridControl:
    bounds = np.array([0.0, switches[0], switches[1], FINAL_TIME])
    return HybridControl(
        (1, 2, 1), bounds, tuple(SIGNAL.restrict(bounds[i], bounds[i + 1]) for i in range(3))
    )


def _reference(control: HybridControl) -> tuple[float, np.ndarray, dict]:
    """J, x(t_f) and a dense solution from scipy, piece by piece (independent of simulate.py)."""
    f = {m.label: m.dynamics for m in SYSTEM.modes}
    ell = {m.label: m.running_cost for m in SYSTEM.modes}
    z = np.concatenate([X0, [0.0]])
    samples = {}
    for i, q in enumerate(control.modes):
        signal = control.inputs[i]
        for k in range(signal.coefficients.shape[0]):
            a, b = signal.breaks[k], signal.breaks[k + 1]
            if b <= a:
                continue

            def rhs(t, state, q=q, signal=signal):
                u = signal(t)
                return np.concatenate(
                    [
                        np.asarray(f[q](state[:2], u, PARAMETERS)).ravel(),
                        [float(ell[q](state[:2], u, PARAMETERS))],
                    ]
                )

            solution = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-11, atol=1e-12)
            z = solution.y[:, -1]
            samples[(i, k)] = solution
    return z[2] + float(np.sum((z[:2] - PARAMETERS) ** 2)), z[:2], samples


BASE = _control((1.0, 2.0))
BASE_TRAJECTORY = simulate(SYSTEM, BASE, X0, PARAMETERS, DENSE)


def test_dense_simulation_matches_scipy() -> None:
    cost, final, _ = _reference(BASE)
    assert abs(BASE_TRAJECTORY.cost - cost) <= 1e-8 * abs(cost)
    np.testing.assert_allclose(BASE_TRAJECTORY.final_state, final, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("index", [1, 2])
def test_switch_time_gradient_matches_central_differences(index: int) -> None:
    """Prop. 2.1: grad_{e_i} J = p(s_i)^T Delta f(s_i+) + Delta l(s_i+); mu is continuous, so
    the one-sided derivatives agree (Eq. 2.21) and a central difference is the truth."""
    gradient = switch_time_gradient(SYSTEM, BASE_TRAJECTORY)
    np.testing.assert_allclose(gradient.forward, -gradient.backward, rtol=1e-9, atol=1e-12)
    step = 1e-4
    s = BASE.boundaries[index]
    plus, _, _ = _reference(BASE.with_switch_time(index, s + step))
    minus, _, _ = _reference(BASE.with_switch_time(index, s - step))
    difference = (plus - minus) / (2 * step)
    assert abs(gradient.forward[index - 1] - difference) <= 1e-3 * abs(difference)


def _one_sided(control: HybridControl, mode: int, time: float, value: np.ndarray) -> float:
    """d/dlambda J(rho(lambda)) at 0+ by Richardson extrapolation of forward differences."""
    cost, _, _ = _reference(control)
    slopes = []
    for lam in (2e-3, 1e-3):
        inserted, _, _ = _reference(control.insert(mode, time, lam, value))
        slopes.append((inserted - cost) / lam)
    return 2 * slopes[1] - slopes[0]


@pytest.mark.slow
@pytest.mark.parametrize(
    "mode, time, value",
    [
        (3, 0.5, 1.2),
        (3, 1.5, -0.7),
        (2, 0.7, 0.3),
        (3, 0.0, 0.4),
        (2, FINAL_TIME, 1.0),
        (1, 2.4, -1.5),
    ],
)
def test_insertion_cost_derivative_matches_finite_differences(
    mode: int, time: float, value: float
) -> None:
    """Prop. 2.4(b): grad_eta J = p(t)^T Delta_eta f + Delta_eta l, including t = 0 and t = t_f."""
    derivative = insertion_derivatives(SYSTEM, BASE_TRAJECTORY, mode, time, np.array([value]))
    truth = _one_sided(BASE, mode, time, np.array([value]))
    assert abs(derivative.cost - truth) <= 1e-3 * abs(truth)


def test_insertion_state_and_constraint_variations_match_finite_differences() -> None:
    """Prop. 2.4(a) and the term of Eq. 2.37: phi(t, t_hat) Delta_eta f and dh/dx of it at a later
    time."""
    mode, time, value = 3, 0.8, np.array([0.9])
    later = int(np.searchsorted(BASE_TRAJECTORY.times, 2.5))  # a node well after the insertion
    derivative = insertion_derivatives(
        SYSTEM, BASE_TRAJECTORY, mode, time, value, points=[(1, later)]
    )
    inserted = BASE.insert(mode, time, 1e-3, value)
    half = BASE.insert(mode, time, 5e-4, value)
    _, final, _ = _reference(BASE)
    _, final_1, _ = _reference(inserted)
    _, final_2, _ = _reference(half)
    state_truth = 2 * (final_2 - final) / 5e-4 - (final_1 - final) / 1e-3
    np.testing.assert_allclose(derivative.state_variation_final, state_truth, rtol=1e-3)
    # h_1 = x_2^2 - 1 at t = times[later] on dense RK4 trajectories of the perturbed controls.
    t_a = BASE_TRAJECTORY.times[later]

    def speed_constraint(control: HybridControl) -> float:
        trajectory = simulate(SYSTEM, control, X0, PARAMETERS, DENSE)
        return float(trajectory.state_at(t_a)[0, 1] ** 2 - 1.0)

    base = speed_constraint(BASE)
    truth = 2 * (speed_constraint(half) - base) / 5e-4 - (speed_constraint(inserted) - base) / 1e-3
    assert abs(derivative.constraint_terms[0] - truth) <= 1e-3 * abs(truth)
    # An insertion after the point does not move it (Prop. 2.4a: grad psi(t) = 0 for t <= t_hat).
    after = insertion_derivatives(SYSTEM, BASE_TRAJECTORY, mode, 2.8, value, points=[(1, later)])
    assert after.constraint_terms[0] == 0.0


def test_inserting_the_active_mode_with_its_own_input_changes_nothing() -> None:
    """Section 2.4: inserting sigma(t) with mu(t) leaves xi unchanged, so theta_0 = 0 is
    attainable."""
    t = 1.4
    derivative = insertion_derivatives(SYSTEM, BASE_TRAJECTORY, 2, t, BASE.input_at(t))
    assert abs(derivative.cost) < 1e-12
    np.testing.assert_allclose(derivative.delta_f, 0.0, atol=1e-12)


def test_structured_stage1_derivatives_equal_casadi_automatic_ones() -> None:
    """The per-interval gradient/Jacobian/Hessian assembly equals CasADi's own derivatives."""
    from atm_trajectory.a320 import A320Model
    from atm_trajectory.obstacles import EllipsoidObstacle
    from atm_trajectory.stage1 import Stage1Settings, Stage1Transcription

    model = A320Model(vertical=True, max_obstacles=1)
    obstacle = EllipsoidObstacle.ellipse(
        (-2854e3, 5018e3), (10e3, 10e3), altitude=11000.0, vertical_semi_axis=50.0
    )
    params = model.parameters(
        (-2754e3, 5018e3, 11000.0), obstacles=[obstacle], mass_reference=62400.0
    )
    x0 = model.state((-3154e3, 5018e3, 11000.0), 218.4, 0.0, 62400.0)
    rng = np.random.default_rng(3)
    values = {}
    for scheme in ("euler", "hermite_simpson"):
        for derivatives in ("structured", "casadi"):
            settings = Stage1Settings(scheme=scheme, samples_per_mode=4, derivatives=derivatives)
            nlp = Stage1Transcription(model.system, (2, 3, 1), settings)
            solver = nlp.solver(warm=False)
            if derivatives == "structured":
                w = 0.1 * rng.standard_normal(nlp.n_variables)
                w[:3] = 0.5
                P = np.concatenate(
                    [params, x0, 0.01 * rng.random(model.system.n_constraints * 12)]
                )
                lam = rng.standard_normal(nlp.n_constraints)
            hessian = np.triu(
                np.array(ca.densify(solver.get_function("nlp_hess_l")(w, P, 0.7, lam)))
            )
            jacobian = np.array(ca.densify(solver.get_function("nlp_jac_g")(w, P)[1]))
            gradient = np.array(solver.get_function("nlp_grad_f")(w, P)[1]).ravel()
            values[derivatives] = (hessian, jacobian, gradient)
        for ours, theirs in zip(values["structured"], values["casadi"]):
            np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9 * np.abs(theirs).max())
