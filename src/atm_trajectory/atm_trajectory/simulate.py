"""Dense evaluation of a hybrid control: RK4 simulation, cost, constraints and costates.

Every hybrid control ``xi`` is judged on the trajectory this module computes, not on the
coarse transcription Stage 1 solved: the cost J(xi) of Eq. 2.4, the constraint function
zeta(xi) of Eq. 2.24 and the Armijo test of Eq. 2.39 all use it, and so do the costates
behind Prop. 2.1 and Prop. 2.4.

Each input piece is integrated with classical RK4 in ``ceil(length / max_step)``
substeps, with the piece's quadratic input evaluated at the RK4 stage times, so the
integration is exact up to RK4's O(h^4) error. The costates are the discrete adjoint of
that integrator (the gradient of the computed cost with respect to the state at each
node), which converge to the costate ODE of Prop. 2.1 / Eq. 2.14 at O(h^4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .switched import HybridControl, SwitchedSystem


@dataclass(frozen=True)
class SimulationSettings:
    """Resolution of the dense evaluation.

    Attributes:
        max_step: longest RK4 substep [s]; None = final_time / 1000.
        min_substeps: fewest substeps per input piece.
    """

    max_step: float | None = None
    min_substeps: int = 1


@dataclass(frozen=True)
class Trajectory:
    """A hybrid control simulated on a dense grid.

    Attributes:
        control: the simulated xi.
        parameters: the parameter vector p, shape (n_p,).
        times: node times, shape (J+1,) [s].
        states: shape (J+1, n).
        steps: substep lengths, shape (J,) [s].
        stage_inputs: inputs at the RK4 stage times (t, t+h/2, t+h), shape (J, 3, m).
        substep_mode: mode label of each substep, shape (J,).
        segment_nodes: shape (K, 2): first and last node index of each segment.
        running_cost: integral of l over each substep, shape (J,).
        final_cost: g(x(t_f)).
        constraints: h(x) at every node, shape (J+1, N_c).
    """

    control: HybridControl
    parameters: np.ndarray
    times: np.ndarray
    states: np.ndarray
    steps: np.ndarray
    stage_inputs: np.ndarray
    substep_mode: np.ndarray
    segment_nodes: np.ndarray
    running_cost: np.ndarray
    final_cost: float
    constraints: np.ndarray

    @property
    def cost(self) -> float:
        """J(xi) of Eq. 2.4."""
        return float(np.sum(self.running_cost) + self.final_cost)

    @property
    def zeta(self) -> float:
        """zeta(xi) of Eq. 2.24: the largest constraint value over all constraints and times.

        The initial node is excluded (the initial state is given, not controlled).
        """
        values = self.constraints[1:] if self.constraints.shape[0] > 1 else self.constraints
        return float(np.max(values)) if values.size else -np.inf

    def worst_constraints(self) -> np.ndarray:
        """max over time of each h_j, shape (N_c,) (initial node excluded)."""
        values = self.constraints[1:] if self.constraints.shape[0] > 1 else self.constraints
        return np.max(values, axis=0)

    @property
    def final_state(self) -> np.ndarray:
        return self.states[-1].copy()

    def state_at(self, times: np.ndarray | float) -> np.ndarray:
        """States linearly interpolated at ``times`` (k,) -> (k, n)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return np.stack(
            [np.interp(t, self.times, self.states[:, i]) for i in range(self.states.shape[1])],
            axis=1,
        )


def _rk4_step(system: SwitchedSystem, label: int) -> ca.Function:
    """RK4 step of mode ``label``: (x, u0, uh, u1, h, p) -> (x_next, integral of l)."""
    key = ("rk4", label)
    if key not in system.cache:
        mode = system.mode(label)
        n, m, npar = system.n_states, system.n_inputs, system.n_parameters
        x, p = ca.SX.sym("x", n), ca.SX.sym("p", npar)
        u0, uh, u1 = ca.SX.sym("u0", m), ca.SX.sym("uh", m), ca.SX.sym("u1", m)
        h = ca.SX.sym("h")
        f, ell = mode.dynamics, mode.running_cost
        k1, l1 = f(x, u0, p), ell(x, u0, p)
        k2, l2 = f(x + 0.5 * h * k1, uh, p), ell(x + 0.5 * h * k1, uh, p)
        k3, l3 = f(x + 0.5 * h * k2, uh, p), ell(x + 0.5 * h * k2, uh, p)
        k4, l4 = f(x + h * k3, u1, p), ell(x + h * k3, u1, p)
        x_next = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        quad = h / 6.0 * (l1 + 2.0 * l2 + 2.0 * l3 + l4)
        step = ca.Function(f"rk4_mode{label}", [x, u0, uh, u1, h, p], [x_next, quad])
        jac = ca.Function(
            f"rk4jac_mode{label}",
            [x, u0, uh, u1, h, p],
            [ca.reshape(ca.jacobian(x_next, x), n * n, 1), ca.gradient(quad, x)],
        )
        system.cache[key] = (step, jac)
    return system.cache[key][0]


def _rk4_jacobian(system: SwitchedSystem, label: int) -> ca.Function:
    _rk4_step(system, label)
    return system.cache[("rk4", label)][1]


def _accumulated(system: SwitchedSystem, label: int, count: int) -> ca.Function:
    key = ("rk4acc", label, count)
    if key not in system.cache:
        system.cache[key] = _rk4_step(system, label).mapaccum(f"rk4acc_mode{label}_{count}", count)
    return system.cache[key]


def _mapped(system: SwitchedSystem, name: str, function: ca.Function, count: int) -> ca.Function:
    key = ("map", name, count)
    if key not in system.cache:
        system.cache[key] = function.map(count)
    return system.cache[key]


def constraint_jacobian(system: SwitchedSystem) -> ca.Function:
    """(x, p) -> dh/dx, shape (N_c, n)."""
    key = ("hjac",)
    if key not in system.cache:
        x, p = ca.SX.sym("x", system.n_states), ca.SX.sym("p", system.n_parameters)
        system.cache[key] = ca.Function(
            "hjac", [x, p], [ca.jacobian(system.state_constraints(x, p), x)]
        )
    return system.cache[key]


def final_cost_gradient(system: SwitchedSystem) -> ca.Function:
    """(x, p) -> dg/dx^T, shape (n,)."""
    key = ("gjac",)
    if key not in system.cache:
        x, p = ca.SX.sym("x", system.n_states), ca.SX.sym("p", system.n_parameters)
        system.cache[key] = ca.Function("ggrad", [x, p], [ca.gradient(system.final_cost(x, p), x)])
    return system.cache[key]


def _substeps(control: HybridControl, max_step: float, min_substeps: int):
    """Substep grid of every segment: (times, steps, stage inputs) per segment."""
    per_segment = []
    for i in range(len(control.modes)):
        signal = control.inputs[i]
        lo, hi = control.boundaries[i], control.boundaries[i + 1]
        starts, lengths, inputs = [], [], []
        if hi > lo:
            signal = signal.restrict(lo, hi)
            for k in range(signal.coefficients.shape[0]):
                a, b = signal.breaks[k], signal.breaks[k + 1]
                if b <= a:
                    continue
                count = max(min_substeps, int(math.ceil((b - a) / max_step - 1e-9)))
                grid = np.arange(count + 1) / count
                # (count, 3)
                s = np.stack([grid[:-1], 0.5 * (grid[:-1] + grid[1:]), grid[1:]], axis=1)
                c0, c1, c2 = signal.coefficients[k]
                values = (
                    c0[None, None]
                    + c1[None, None] * s[..., None]
                    + c2[None, None] * (s**2)[..., None]
                )
                starts.append(a + (b - a) * grid[:-1])
                lengths.append(np.full(count, (b - a) / count))
                inputs.append(values)
        if starts:
            per_segment.append(
                (np.concatenate(starts), np.concatenate(lengths), np.concatenate(inputs))
            )
        else:
            per_segment.append(
                (np.zeros(0), np.zeros(0), np.zeros((0, 3, system_inputs(control))))
            )
    return per_segment


def system_inputs(control: HybridControl) -> int:
    return control.inputs[0].n_inputs


def simulate(
    system: SwitchedSystem,
    control: HybridControl,
    initial_state: np.ndarray,
    parameters: np.ndarray,
    settings: SimulationSettings = SimulationSettings(),
) -> Trajectory:
    """Simulate xi = (sigma, s, mu) from ``initial_state`` (Eq. 2.1) and evaluate J and h.

    Args:
        system: the switched system.
        control: the hybrid control.
        initial_state: x(0), shape (n,).
        parameters: p, shape (n_p,).
        settings: substep resolution.

    Returns:
        The dense trajectory with its cost (Eq. 2.4) and constraint values (Eq. 2.3).
    """
    x0 = np.asarray(initial_state, dtype=float).reshape(-1)
    p = np.asarray(parameters, dtype=float).reshape(-1)
    if x0.shape != (system.n_states,) or p.shape != (system.n_parameters,):
        raise ValueError(
            f"initial state needs shape ({system.n_states},) and parameters "
            f"({system.n_parameters},)"
        )
    tf = control.final_time
    max_step = settings.max_step if settings.max_step is not None else max(tf, 1e-9) / 1000.0
    pieces = _substeps(control, max_step, settings.min_substeps)
    times, states, steps, stage_inputs, modes, quads = [0.0], [x0], [], [], [], []
    segment_nodes = np.zeros((len(control.modes), 2), dtype=int)
    x = x0
    for i, (starts, lengths, inputs) in enumerate(pieces):
        segment_nodes[i, 0] = len(times) - 1
        count = starts.size
        if count:
            accumulate = _accumulated(system, control.modes[i], count)
            xs, ls = accumulate(
                x,
                inputs[:, 0].T,
                inputs[:, 1].T,
                inputs[:, 2].T,
                lengths[None, :],
                np.repeat(p[:, None], count, axis=1),
            )
            xs = np.asarray(xs).T
            states.extend(xs)
            times.extend(starts + lengths)
            steps.append(lengths)
            stage_inputs.append(inputs)
            modes.append(np.full(count, control.modes[i]))
            quads.append(np.asarray(ls).reshape(-1))
            x = xs[-1]
        segment_nodes[i, 1] = len(times) - 1
    states_array = np.array(states)
    times_array = np.array(times)
    # Segment ends must sit exactly on the switch times despite floating-point sums.
    for i in range(len(control.modes)):
        times_array[segment_nodes[i, 1]] = control.boundaries[i + 1]
    n_nodes = states_array.shape[0]
    hmap = _mapped(system, "h", system.state_constraints, n_nodes)
    constraints = np.asarray(hmap(states_array.T, np.repeat(p[:, None], n_nodes, axis=1))).T
    m = system.n_inputs
    return Trajectory(
        control=control,
        parameters=p,
        times=times_array,
        states=states_array,
        steps=np.concatenate(steps) if steps else np.zeros(0),
        stage_inputs=np.concatenate(stage_inputs) if stage_inputs else np.zeros((0, 3, m)),
        substep_mode=np.concatenate(modes) if modes else np.zeros(0, dtype=int),
        segment_nodes=segment_nodes,
        running_cost=np.concatenate(quads) if quads else np.zeros(0),
        final_cost=float(system.final_cost(states_array[-1], p)),
        constraints=constraints.reshape(n_nodes, system.n_constraints),
    )


def step_jacobians(
    system: SwitchedSystem, trajectory: Trajectory
) -> tuple[np.ndarray, np.ndarray]:
    """A_j = d x_{j+1} / d x_j, shape (J, n, n), and a_j = d(integral of l)/d x_j, shape (J, n)."""
    n = system.n_states
    J = trajectory.steps.size
    A = np.zeros((J, n, n))
    a = np.zeros((J, n))
    p = trajectory.parameters
    for label in np.unique(trajectory.substep_mode):
        index = np.flatnonzero(trajectory.substep_mode == label)
        jac = _mapped(system, f"rk4jac{label}", _rk4_jacobian(system, int(label)), index.size)
        u = trajectory.stage_inputs[index]
        flat, grad = jac(
            trajectory.states[index].T,
            u[:, 0].T,
            u[:, 1].T,
            u[:, 2].T,
            trajectory.steps[index][None, :],
            np.repeat(p[:, None], index.size, axis=1),
        )
        # casadi reshapes column-major: entry (r, c) of the n x n Jacobian is flat[r + n c].
        A[index] = np.asarray(flat).T.reshape(index.size, n, n).transpose(0, 2, 1)
        a[index] = np.asarray(grad).T
    return A, a


def costates(
    system: SwitchedSystem,
    trajectory: Trajectory,
    jacobians: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Costate p at every node (Prop. 2.1 / Eq. 2.14), as the discrete adjoint of the RK4 grid.

    p_J = dg/dx(x(t_f))^T and p_j = A_j^T p_{j+1} + a_j, so p_j is the gradient of the
    cost-to-go with respect to x_j.

    Args:
        jacobians: the result of :func:`step_jacobians` when already computed.

    Returns:
        Shape (J+1, n).
    """
    A, a = step_jacobians(system, trajectory) if jacobians is None else jacobians
    n = system.n_states
    J = trajectory.steps.size
    p = np.zeros((J + 1, n))
    p[J] = np.asarray(
        final_cost_gradient(system)(trajectory.states[-1], trajectory.parameters)
    ).reshape(-1)
    for j in range(J - 1, -1, -1):
        p[j] = A[j].T @ p[j + 1] + a[j]
    return p


def constraint_sensitivities(
    system: SwitchedSystem,
    trajectory: Trajectory,
    points: list[tuple[int, int]],
    jacobians: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """nu_a(t_j) = (dh_c/dx(x(t_a)) phi(t_a, t_j))^T for active points a = (constraint c, node
    j_a).

    The term of Eq. 2.37 for point a is nu_a(t_hat)^T Delta_eta f; nu_a is zero for
    nodes after j_a (an insertion after t_a does not move x(t_a)) and equals the
    constraint gradient at j_a (the limit from the left).

    Args:
        points: list of (constraint index, node index).
        jacobians: the result of :func:`step_jacobians` when already computed.

    Returns:
        Shape (J+1, n, n_points).
    """
    n = system.n_states
    J = trajectory.steps.size
    nu = np.zeros((J + 1, n, len(points)))
    if not points:
        return nu
    A, _ = step_jacobians(system, trajectory) if jacobians is None else jacobians
    hjac = constraint_jacobian(system)
    start: dict[int, list[tuple[int, np.ndarray]]] = {}
    for column, (constraint, node) in enumerate(points):
        gradient = np.asarray(hjac(trajectory.states[node], trajectory.parameters))[constraint]
        start.setdefault(node, []).append((column, gradient))
    current = np.zeros((n, len(points)))
    for j in range(J, -1, -1):
        if j < J:
            current = A[j].T @ current
        for column, gradient in start.get(j, ()):
            current[:, column] = gradient
        nu[j] = current
    return nu


def evaluate_dynamics(
    system: SwitchedSystem,
    label: int,
    states: np.ndarray,
    inputs: np.ndarray,
    parameters: np.ndarray,
) -> np.ndarray:
    """f_q at many points: states (k, n), inputs (k, m) -> (k, n)."""
    states = np.atleast_2d(states)
    count = states.shape[0]
    f = _mapped(system, f"f{label}", system.mode(label).dynamics, count)
    return np.asarray(
        f(states.T, np.atleast_2d(inputs).T, np.repeat(parameters[:, None], count, axis=1))
    ).T


def evaluate_running_cost(
    system: SwitchedSystem,
    label: int,
    states: np.ndarray,
    inputs: np.ndarray,
    parameters: np.ndarray,
) -> np.ndarray:
    """l_q at many points: states (k, n), inputs (k, m) -> (k,)."""
    states = np.atleast_2d(states)
    count = states.shape[0]
    ell = _mapped(system, f"l{label}", system.mode(label).running_cost, count)
    return np.asarray(
        ell(states.T, np.atleast_2d(inputs).T, np.repeat(parameters[:, None], count, axis=1))
    ).reshape(-1)
