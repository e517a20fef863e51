"""Directional derivatives of the cost and constraints: Prop. 2.1 and Prop. 2.4.

Both are computed from the dense trajectory of :mod:`simulate` and its discrete-adjoint
costates, so they are derivatives of exactly the J and zeta the algorithm evaluates.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .simulate import (
    Trajectory,
    constraint_sensitivities,
    costates,
    evaluate_dynamics,
    evaluate_running_cost,
    step_jacobians,
)
from .switched import SwitchedSystem


@dataclass(frozen=True)
class SwitchTimeGradient:
    """Directional derivatives of J with respect to each switch time (Prop. 2.1).

    Attributes:
        forward: grad_{e_i} J = p(s_i)^T Delta f(s_i+) + Delta l(s_i+), shape (N,) [cost/s].
        backward: grad_{-e_i} J = -p(s_i)^T Delta f(s_i-) - Delta l(s_i-), shape (N,).
    """

    forward: np.ndarray
    backward: np.ndarray

    @property
    def gradient(self) -> np.ndarray:
        """dJ/ds when it exists (forward == -backward, Eq. 2.21), else the forward derivative."""
        return self.forward


def switch_time_gradient(
    system: SwitchedSystem, trajectory: Trajectory, costate: np.ndarray | None = None
) -> SwitchTimeGradient:
    """Prop. 2.1: derivatives of J(s, mu) with respect to the switch times, mu(t) held fixed.

    Delta f(s_i+-) = f_{sigma_{i-1}}(x(s_i), mu(s_i+-)) - f_{sigma_i}(x(s_i), mu(s_i+-)) (Eq.
    2.13).

    Args:
        system: the switched system.
        trajectory: dense trajectory of xi.
        costate: p at the nodes, shape (J+1, n); computed when not given.

    Returns:
        Forward and backward directional derivatives, one per switch time.
    """
    p_nodes = costates(system, trajectory) if costate is None else costate
    control = trajectory.control
    forward, backward = [], []
    parameters = trajectory.parameters
    for i in range(1, len(control.modes)):
        node = trajectory.segment_nodes[i, 0]
        x = trajectory.states[node]
        s = control.boundaries[i]
        before, after = control.modes[i - 1], control.modes[i]
        u_plus = control.inputs[i](s, "right")
        u_minus = control.inputs[i - 1](s, "left")
        p = p_nodes[node]
        df_plus = (
            evaluate_dynamics(system, before, x, u_plus, parameters)[0]
            - evaluate_dynamics(system, after, x, u_plus, parameters)[0]
        )
        dl_plus = (
            evaluate_running_cost(system, before, x, u_plus, parameters)[0]
            - evaluate_running_cost(system, after, x, u_plus, parameters)[0]
        )
        df_minus = (
            evaluate_dynamics(system, before, x, u_minus, parameters)[0]
            - evaluate_dynamics(system, after, x, u_minus, parameters)[0]
        )
        dl_minus = (
            evaluate_running_cost(system, before, x, u_minus, parameters)[0]
            - evaluate_running_cost(system, after, x, u_minus, parameters)[0]
        )
        forward.append(p @ df_plus + dl_plus)
        backward.append(-(p @ df_minus + dl_minus))
    return SwitchTimeGradient(np.array(forward), np.array(backward))


@dataclass(frozen=True)
class InsertionDerivatives:
    """The first-order effect of inserting eta = (q_hat, t_hat, u_hat) (Prop. 2.4).

    Attributes:
        delta_f: Delta_eta f of Eq. 2.32, shape (n,).
        delta_l: Delta_eta l of Eq. 2.33.
        cost: grad_eta J = p(t_hat)^T Delta_eta f + Delta_eta l (Eq. 2.36) [cost/s].
        constraint_terms: dh_j/dx(x(t)) grad_eta psi(t) for each requested point (j, t),
            shape (n_points,) [1/s].
        state_variation_final: grad_eta psi(t_f) = phi(t_f, t_hat) Delta_eta f, shape (n,).
    """

    delta_f: np.ndarray
    delta_l: float
    cost: float
    constraint_terms: np.ndarray
    state_variation_final: np.ndarray

    @property
    def constraint(self) -> float:
        """grad_eta zeta over the given active points (Eq. 2.37), -inf if none."""
        return float(np.max(self.constraint_terms)) if self.constraint_terms.size else -np.inf


def interpolate_nodes(times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray:
    """Linear interpolation of node values (J+1, ...) at time t (nodes may repeat at switches)."""
    j = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2))
    span = times[j + 1] - times[j]
    w = 0.0 if span <= 0 else (t - times[j]) / span
    return (1.0 - w) * values[j] + w * values[j + 1]


def insertion_derivatives(
    system: SwitchedSystem,
    trajectory: Trajectory,
    mode: int,
    time: float,
    input_value: np.ndarray,
    points: Sequence[tuple[int, int]] = (),
    costate: np.ndarray | None = None,
) -> InsertionDerivatives:
    """Prop. 2.4 for one insertion, with the state and costate interpolated at t_hat.

    Args:
        system: the switched system.
        trajectory: dense trajectory of xi.
        mode: q_hat.
        time: t_hat in [0, t_f] [s].
        input_value: u_hat, shape (m,).
        points: (constraint index, node index) pairs at which to evaluate the constraint
            derivative (the active set H of Eq. 2.37, or any points for checking).
        costate: p at the nodes; computed when not given.

    Returns:
        Delta_eta f, Delta_eta l and the directional derivatives of J, h and psi(t_f).
    """
    control = trajectory.control
    p_nodes = costates(system, trajectory) if costate is None else costate
    params = trajectory.parameters
    tf = control.final_time
    if time <= 0.0:
        side_minus, side_plus, t_eval = "right", "right", 0.0
    elif time >= tf:
        side_minus, side_plus, t_eval = "left", "left", tf
    else:
        side_minus, side_plus, t_eval = "left", "right", time
    x = interpolate_nodes(trajectory.times, trajectory.states, t_eval)
    p = interpolate_nodes(trajectory.times, p_nodes, t_eval)
    q_minus, q_plus = control.mode_at(t_eval, side_minus), control.mode_at(t_eval, side_plus)
    u_minus, u_plus = control.input_at(t_eval, side_minus), control.input_at(t_eval, side_plus)
    u_hat = np.asarray(input_value, dtype=float)
    delta_f = (
        evaluate_dynamics(system, mode, x, u_hat, params)[0]
        - 0.5 * evaluate_dynamics(system, q_minus, x, u_minus, params)[0]
        - 0.5 * evaluate_dynamics(system, q_plus, x, u_plus, params)[0]
    )
    delta_l = float(
        evaluate_running_cost(system, mode, x, u_hat, params)[0]
        - 0.5 * evaluate_running_cost(system, q_minus, x, u_minus, params)[0]
        - 0.5 * evaluate_running_cost(system, q_plus, x, u_plus, params)[0]
    )
    points = list(points)
    terms = np.zeros(len(points))
    if points:
        nu = constraint_sensitivities(system, trajectory, points)
        for column, (_, node) in enumerate(points):
            if trajectory.times[node] > t_eval:
                terms[column] = (
                    interpolate_nodes(trajectory.times, nu[:, :, column], t_eval) @ delta_f
                )
    # grad_eta psi(t_f) = phi(t_f, t_hat) Delta_eta f (Prop. 2.4a), by forward propagation
    # through the RK4 step Jacobians from the node at (or just before) t_hat.
    variation = delta_f.copy()
    last = trajectory.times.size - 1
    if last > 0:
        A, _ = step_jacobians(system, trajectory)
        start = int(
            np.clip(np.searchsorted(trajectory.times, t_eval, side="right") - 1, 0, last - 1)
        )
        span = trajectory.times[start + 1] - trajectory.times[start]
        w = 0.0 if span <= 0 else (t_eval - trajectory.times[start]) / span

        def propagate(first: int) -> np.ndarray:
            v = delta_f.copy()
            for j in range(first, last):
                v = A[j] @ v
            return v

        variation = (1.0 - w) * propagate(start) + w * propagate(start + 1)
    return InsertionDerivatives(
        delta_f=delta_f,
        delta_l=delta_l,
        cost=float(p @ delta_f + delta_l),
        constraint_terms=terms,
        state_variation_final=variation,
    )
