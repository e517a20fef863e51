"""Stage 2: the optimality function theta(xi) of Eq. 2.30 and the Armijo insertion of Eq. 2.39.

For a candidate insertion eta = (q_hat, t_hat, u_hat),

    theta_0(xi, eta) = max{ grad_eta J(xi),  max_a [h_a + gamma nu_a(t_hat)^T Delta_eta f] }

with grad_eta J = p(t_hat)^T Delta_eta f + Delta_eta l (Prop. 2.4b) and the constraint
term the first-order model of each (near-)active constraint point a = (j, t_a) of Eq. 2.37
(nu_a(t_hat)^T Delta_eta f = dh_j/dx(x(t_a)) phi(t_a, t_hat) Delta_eta f). With exactly
active points h_a = zeta(xi) and this is Eq. 2.31; points within ``active_tolerance``
of zeta are included with their own value (an epsilon-active set), which is slightly
more conservative.

theta(xi) = min over eta is found per candidate mode (Eq. 2.40) in two steps:

1. a vectorised evaluation of theta_0 on a grid of insertion times (cells of the dense
   trajectory) x a grid of normalised inputs inside U_q(x(t)), which gives several starts;
2. an epigraph NLP per candidate mode, min z s.t. grad_eta J <= z, h_a + gamma nu_a^T Delta f <= z,
   u in U_q(x(t_hat)), over (t_hat within the start's cell, u_hat, z), one block per start,
   solved by IPOPT.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .simulate import (
    SimulationSettings,
    Trajectory,
    constraint_sensitivities,
    costates,
    simulate,
    step_jacobians,
)
from .switched import HybridControl, SwitchedSystem

#: Offset given to padded (unused) active-point slots so that they never bind.
_UNUSED = -1e9


@dataclass(frozen=True)
class Stage2Settings:
    """Settings of the Stage-2 search.

    Attributes:
        gamma: gamma of Eq. 2.30 (> 0, "small") [s].
        active_tolerance: points with h >= zeta - tolerance form the active set (normalised units).
        max_active_points: points of the active set used in Eq. 2.37 (spread over each
            constraint's active interval).
        time_points: insertion-time grid of the start search.
        input_points: grid points per active input of the start search.
        starts: starts per candidate mode refined by the epigraph NLP.
        refine: run the epigraph NLP (else the grid's best is returned).
        exclude_active_mode: never propose the mode already active at t_hat (that
            "insertion" only changes the modal input, which Stage 1 optimises).
    """

    gamma: float = 1.0
    active_tolerance: float = 1e-3
    max_active_points: int = 8
    time_points: int = 160
    input_points: int = 9
    starts: int = 4
    refine: bool = True
    exclude_active_mode: bool = True


@dataclass(frozen=True)
class Insertion:
    """A candidate insertion eta and its first-order effects.

    Attributes:
        mode: q_hat.
        time: t_hat [s].
        input: u_hat, shape (m,).
        cost_derivative: grad_eta J (Eq. 2.36) [cost/s].
        constraint_derivative: max over the active points of nu_a^T Delta f (Eq. 2.37) [1/s].
        theta: theta_0(xi, eta) (Eq. 2.31).
    """

    mode: int
    time: float
    input: np.ndarray
    cost_derivative: float
    constraint_derivative: float
    theta: float


@dataclass(frozen=True)
class Stage2Result:
    """theta(xi) and the insertions found.

    Attributes:
        theta: min of theta_0 over the insertions examined (<= 0 up to the search's accuracy).
        best: the minimising insertion (None if no candidate mode exists).
        candidates: the refined insertions of every candidate mode, best first.
        zeta: zeta(xi) (Eq. 2.24).
        active_points: (constraint index, node index) of the active set used.
        solve_time: wall-clock time [s].
    """

    theta: float
    best: Insertion | None
    candidates: tuple[Insertion, ...]
    zeta: float
    active_points: tuple[tuple[int, int], ...]
    solve_time: float


def active_set(trajectory: Trajectory, tolerance: float, max_points: int) -> list[tuple[int, int]]:
    """The (constraint, node) pairs with h >= zeta - tolerance, at most ``max_points`` of them.

    Each active constraint gets a share of the points, spread evenly over its active
    nodes (always including its maximiser).
    """
    values = trajectory.constraints
    zeta = trajectory.zeta
    if not np.isfinite(zeta):
        return []
    nodes = np.arange(1, values.shape[0])
    active = {c: nodes[values[1:, c] >= zeta - tolerance] for c in range(values.shape[1])}
    active = {c: v for c, v in active.items() if v.size}
    if not active:
        return []
    share = max(1, max_points // len(active))
    points: list[tuple[int, int]] = []
    for c, candidates in sorted(
        active.items(), key=lambda item: -np.max(values[item[1], item[0]])
    ):
        best = int(candidates[np.argmax(values[candidates, c])])
        chosen = {best}
        if candidates.size > 1 and share > 1:
            chosen.update(
                int(candidates[i])
                for i in np.linspace(0, candidates.size - 1, share - 1).round().astype(int)
            )
        points.extend((c, j) for j in sorted(chosen))
    points.sort(key=lambda point: -values[point[1], point[0]])
    return points[:max_points]


class _Kernels:
    """Compiled functions of theta_0 for one system, candidate mode and active-set size."""

    def __init__(self, system: SwitchedSystem, mode: int, n_points: int) -> None:
        sy = system
        n, m, npar = sy.n_states, sy.n_inputs, sy.n_parameters
        candidate = sy.mode(mode)
        k = candidate.n_active
        labels = sy.labels
        self.n_points, self.k = n_points, k
        x, costate = ca.SX.sym("x", n), ca.SX.sym("costate", n)
        nu_flat = ca.SX.sym("nu", n * n_points)  # column-major n x n_points
        nu = ca.reshape(nu_flat, n, n_points)
        offsets = ca.SX.sym("offsets", n_points)
        mu_minus, mu_plus = ca.SX.sym("mu_minus", m), ca.SX.sym("mu_plus", m)
        weight_minus, weight_plus = (
            ca.SX.sym("w_minus", len(labels)),
            ca.SX.sym("w_plus", len(labels)),
        )
        r, p, gamma = ca.SX.sym("r", k), ca.SX.sym("p", npar), ca.SX.sym("gamma")
        lower, upper = candidate.input_bounds(x, p)
        active = lower + r * (upper - lower) if k else ca.SX(0, 1)
        u_hat = candidate.full_input(active)
        f_old = sum(
            0.5 * weight_minus[i] * sy.mode(q).dynamics(x, mu_minus, p)
            + 0.5 * weight_plus[i] * sy.mode(q).dynamics(x, mu_plus, p)
            for i, q in enumerate(labels)
        )
        l_old = sum(
            0.5 * weight_minus[i] * sy.mode(q).running_cost(x, mu_minus, p)
            + 0.5 * weight_plus[i] * sy.mode(q).running_cost(x, mu_plus, p)
            for i, q in enumerate(labels)
        )
        delta_f = candidate.dynamics(x, u_hat, p) - f_old  # Eq. 2.32
        delta_l = candidate.running_cost(x, u_hat, p) - l_old  # Eq. 2.33
        cost_derivative = ca.dot(costate, delta_f) + delta_l  # Eq. 2.36
        terms = ca.mtimes(nu.T, delta_f)  # Eq. 2.37 per point
        constraint_terms = offsets + gamma * terms
        mixed = (
            candidate.input_constraints(x, u_hat, p)
            if candidate.input_constraints is not None
            else ca.SX(0, 1)
        )
        worst_mixed = ca.mmax(mixed) if mixed.numel() else ca.SX(-1.0)
        theta = (
            ca.fmax(cost_derivative, ca.mmax(constraint_terms)) if n_points else cost_derivative
        )
        inputs = [
            x,
            costate,
            nu_flat,
            offsets,
            mu_minus,
            mu_plus,
            weight_minus,
            weight_plus,
            r,
            p,
            gamma,
        ]
        self.evaluate = ca.Function(
            f"theta0_mode{mode}", inputs, [theta, cost_derivative, terms, worst_mixed, u_hat]
        )
        self._symbols = (
            x,
            costate,
            nu_flat,
            offsets,
            mu_minus,
            mu_plus,
            weight_minus,
            weight_plus,
            r,
            p,
            gamma,
        )
        self._expressions = (cost_derivative, constraint_terms, mixed, u_hat)
        self._solvers: dict[int, ca.Function] = {}
        self.system, self.mode = system, mode

    def epigraph_solver(self, blocks: int) -> ca.Function:
        """The epigraph NLP of Eq. 2.40 for ``blocks`` independent starts."""
        if blocks in self._solvers:
            return self._solvers[blocks]
        sy = self.system
        n, m = sy.n_states, sy.n_inputs
        A, k = self.n_points, self.k
        point_fn = ca.Function("theta_parts", list(self._symbols), list(self._expressions))
        variables: list[ca.SX] = []
        parameters: list[ca.SX] = []
        constraints: list[ca.SX] = []
        objective: ca.SX | int = 0
        p = ca.SX.sym("p", sy.n_parameters)
        gamma = ca.SX.sym("gamma")
        n_modes = len(sy.labels)
        for _ in range(blocks):
            w, r, z = ca.SX.sym("w"), ca.SX.sym("r", k), ca.SX.sym("z")
            x0, x1 = ca.SX.sym("x0", n), ca.SX.sym("x1", n)
            c0, c1 = ca.SX.sym("c0", n), ca.SX.sym("c1", n)
            nu0, nu1 = ca.SX.sym("nu0", n * A), ca.SX.sym("nu1", n * A)
            mu0, mu1 = ca.SX.sym("mu0", m), ca.SX.sym("mu1", m)
            weights, offsets = ca.SX.sym("weights", n_modes), ca.SX.sym("offsets", A)
            mu = (1 - w) * mu0 + w * mu1
            cost_derivative, constraint_terms, mixed, _ = point_fn(
                (1 - w) * x0 + w * x1,
                (1 - w) * c0 + w * c1,
                (1 - w) * nu0 + w * nu1,
                offsets,
                mu,
                mu,
                weights,
                weights,
                r,
                p,
                gamma,
            )
            variables += [w, r, z]
            parameters += [x0, x1, c0, c1, nu0, nu1, mu0, mu1, weights, offsets]
            constraints += [cost_derivative - z, constraint_terms - z, mixed]
            objective = objective + z
        nlp = {
            "x": ca.vertcat(*variables),
            "f": objective,
            "g": ca.vertcat(*constraints),
            "p": ca.vertcat(*parameters, p, gamma),
        }
        solver = ca.nlpsol(
            f"stage2_mode{self.mode}_{blocks}",
            "ipopt",
            nlp,
            {
                "expand": True,
                "print_time": False,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": 1e-8,
                    "max_iter": 200,
                    "mu_strategy": "adaptive",
                },
            },
        )
        self._solvers[blocks] = solver
        return solver


def _kernels(system: SwitchedSystem, mode: int, n_points: int) -> _Kernels:
    key = ("stage2", mode, n_points)
    if key not in system.cache:
        system.cache[key] = _Kernels(system, mode, n_points)
    return system.cache[key]


_GRID_CHUNK = 512


def _grid_kernel(system: SwitchedSystem, q_hat: int, sigma: int, n_points: int) -> ca.Function:
    """theta_0 for inserting q_hat into a segment of mode sigma, mapped over _GRID_CHUNK points.

    (x, costate, nu (n n_points, column-major), offsets, mu, r (normalised input), p, gamma)
    -> (theta_0, worst mixed input constraint).
    """
    key = ("stage2grid", q_hat, sigma, n_points)
    if key not in system.cache:
        sy = system
        n, m = sy.n_states, sy.n_inputs
        candidate, current = sy.mode(q_hat), sy.mode(sigma)
        x, costate = ca.SX.sym("x", n), ca.SX.sym("costate", n)
        nu = ca.reshape(ca.SX.sym("nu", n * n_points), n, n_points)
        offsets, mu = ca.SX.sym("offsets", n_points), ca.SX.sym("mu", m)
        r, p, gamma = (
            ca.SX.sym("r", candidate.n_active),
            ca.SX.sym("p", sy.n_parameters),
            ca.SX.sym("gamma"),
        )
        lower, upper = candidate.input_bounds(x, p)
        u_hat = (
            candidate.full_input(lower + r * (upper - lower))
            if candidate.n_active
            else candidate.nominal_input
        )
        # Eq. 2.32 inside a segment
        delta_f = candidate.dynamics(x, u_hat, p) - current.dynamics(x, mu, p)
        delta_l = candidate.running_cost(x, u_hat, p) - current.running_cost(x, mu, p)  # Eq. 2.33
        theta = ca.fmax(
            ca.dot(costate, delta_f) + delta_l, ca.mmax(offsets + gamma * ca.mtimes(nu.T, delta_f))
        )
        mixed = (
            candidate.input_constraints(x, u_hat, p)
            if candidate.input_constraints is not None
            else ca.SX(0, 1)
        )
        worst = ca.mmax(mixed) if mixed.numel() else ca.SX(-1.0)
        function = ca.Function(
            f"theta0_grid_{q_hat}_in_{sigma}",
            [x, costate, ca.vec(nu), offsets, mu, r, p, gamma],
            [theta, worst],
        )
        system.cache[key] = function.map(_GRID_CHUNK)
    return system.cache[key]


def _evaluate_grid(system, q_hat, sigma, n_points, X, P, NU, offsets, MU, r_grid, params, gamma):
    """theta_0 and the worst mixed constraint at every (row, input grid point), shape (rows, n_r)
    each."""
    kernel = _grid_kernel(system, q_hat, sigma, n_points)
    n_rows, n_r = X.shape[0], r_grid.shape[0]
    count = n_rows * n_r
    row_index = np.repeat(np.arange(n_rows), n_r)
    r_index = np.tile(np.arange(n_r), n_rows)
    theta, mixed = np.empty(count), np.empty(count)
    for start in range(0, count, _GRID_CHUNK):
        chunk = np.arange(start, min(start + _GRID_CHUNK, count))
        pad = np.concatenate([chunk, np.full(_GRID_CHUNK - chunk.size, chunk[-1])])
        rows, rs = row_index[pad], r_index[pad]
        result = kernel(
            X[rows].T,
            P[rows].T,
            NU[rows].T,
            np.tile(offsets[:, None], (1, _GRID_CHUNK)),
            MU[rows].T,
            r_grid[rs].T,
            np.tile(params[:, None], (1, _GRID_CHUNK)),
            gamma,
        )
        theta[chunk] = np.asarray(result[0]).reshape(-1)[: chunk.size]
        mixed[chunk] = np.asarray(result[1]).reshape(-1)[: chunk.size]
    return theta.reshape(n_rows, n_r), mixed.reshape(n_rows, n_r)


def _grid_cells(trajectory: Trajectory, points: int) -> list[tuple[int, int, int]]:
    """(segment, first node, last node) cells of the insertion-time search grid."""
    cells: list[tuple[int, int, int]] = []
    tf = trajectory.control.final_time
    for segment, (first, last) in enumerate(trajectory.segment_nodes):
        if last <= first:
            continue
        duration = trajectory.times[last] - trajectory.times[first]
        count = max(1, int(round(points * duration / max(tf, 1e-12))))
        nodes = np.unique(np.round(np.linspace(first, last, count + 1)).astype(int))
        cells.extend((segment, int(a), int(b)) for a, b in zip(nodes[:-1], nodes[1:]) if b > a)
    return cells


def optimality_function(
    system: SwitchedSystem,
    trajectory: Trajectory,
    settings: Stage2Settings = Stage2Settings(),
    candidate_modes: tuple[int, ...] | None = None,
) -> Stage2Result:
    """theta(xi) of Eq. 2.30 and the best insertion eta (Step 2.a of Algorithm 2.1).

    Args:
        system: the switched system (no terminal constraints).
        trajectory: dense trajectory of xi.
        settings: search settings.
        candidate_modes: the modes q_hat to try (default: all).

    Returns:
        theta, the minimising insertion and the refined candidates.
    """
    if system.terminal_constraints is not None:
        raise ValueError("Stage 2 (section 2.4) does not handle terminal equality constraints")
    started = time.perf_counter()
    control = trajectory.control
    params = trajectory.parameters
    labels = system.labels
    jacobians = step_jacobians(system, trajectory)
    costate = costates(system, trajectory, jacobians)
    points = active_set(trajectory, settings.active_tolerance, settings.max_active_points)
    A = max(settings.max_active_points, 1)
    nu = constraint_sensitivities(system, trajectory, points, jacobians)
    offsets = np.full(A, _UNUSED)
    offsets[: len(points)] = [trajectory.constraints[j, c] for c, j in points]
    point_nodes = np.array([j for _, j in points], dtype=int)
    nu_full = np.zeros(nu.shape[:2] + (A,))
    nu_full[:, :, : len(points)] = nu

    def nu_right(node: int) -> np.ndarray:
        """nu at t_node+: points at or before this node are no longer affected."""
        value = nu_full[node].copy()
        if len(points):
            value[:, : len(points)][:, point_nodes <= node] = 0.0
        return value

    cells = _grid_cells(trajectory, settings.time_points)
    candidates = []
    modes = labels if candidate_modes is None else tuple(candidate_modes)
    for q_hat in modes:
        kernels = _kernels(system, q_hat, A)
        usable = [
            cell
            for cell in cells
            if not (settings.exclude_active_mode and control.modes[cell[0]] == q_hat)
        ]
        if not usable:
            continue
        k = kernels.k
        grid_1d = np.linspace(0.0, 1.0, settings.input_points) if k else np.zeros(0)
        r_grid = (
            np.stack(np.meshgrid(*[grid_1d] * k, indexing="ij"), axis=-1).reshape(-1, k)
            if k
            else np.zeros((1, 0))
        )
        # Rows of the start search: the first node of every cell, and the last node of a
        # segment's last cell (each evaluated with its own segment's mode and input).
        rows = []
        for index, (segment, a, b) in enumerate(usable):
            rows.append((index, 0.0, a))
            if index + 1 == len(usable) or usable[index + 1][0] != segment:
                rows.append((index, 1.0, b))
        best_theta = np.full(len(rows), np.inf)
        best_r = np.zeros(len(rows), dtype=int)
        by_mode: dict[int, list[int]] = {}
        for row, (index, _, _) in enumerate(rows):
            by_mode.setdefault(control.modes[usable[index][0]], []).append(row)
        for sigma, members in by_mode.items():
            X = np.empty((len(members), system.n_states))
            P = np.empty_like(X)
            NU = np.empty((len(members), system.n_states * A))
            MU = np.empty((len(members), system.n_inputs))
            for position, row in enumerate(members):
                index, w, node = rows[row]
                segment = usable[index][0]
                X[position], P[position] = trajectory.states[node], costate[node]
                NU[position] = (nu_right(node) if w == 0.0 else nu_full[node]).reshape(
                    -1, order="F"
                )
                MU[position] = control.inputs[segment](
                    trajectory.times[node], "right" if w == 0.0 else "left"
                )
            theta, mixed = _evaluate_grid(
                system, q_hat, sigma, A, X, P, NU, offsets, MU, r_grid, params, settings.gamma
            )
            theta[mixed > 0] = np.inf
            best_r[members] = np.argmin(theta, axis=1)
            best_theta[members] = theta[np.arange(len(members)), best_r[members]]
        order = np.argsort(best_theta)
        starts: list[tuple[int, float, np.ndarray]] = []
        used_cells: set[int] = set()
        for row in order:
            if not np.isfinite(best_theta[row]) or len(starts) >= settings.starts:
                break
            index = rows[row][0]
            if any(abs(index - other) <= 1 for other in used_cells):
                continue
            used_cells.add(index)
            starts.append((index, rows[row][1], r_grid[best_r[row]]))
        if not starts:
            continue
        refined = (
            _refine(
                system,
                kernels,
                trajectory,
                costate,
                nu_full,
                nu_right,
                offsets,
                usable,
                starts,
                settings,
            )
            if settings.refine
            else [(usable[i][1], usable[i][2], w, r) for i, w, r in starts]
        )
        for a, b, w, r in refined:
            t_hat = float(trajectory.times[a] + w * (trajectory.times[b] - trajectory.times[a]))
            candidates.append(
                _exact(
                    system,
                    kernels,
                    trajectory,
                    costate,
                    points,
                    nu_full,
                    offsets,
                    q_hat,
                    t_hat,
                    r,
                    settings,
                )
            )
    candidates.sort(key=lambda insertion: insertion.theta)
    best = candidates[0] if candidates else None
    return Stage2Result(
        theta=best.theta if best else 0.0,
        best=best,
        candidates=tuple(candidates),
        zeta=trajectory.zeta,
        active_points=tuple(points),
        solve_time=time.perf_counter() - started,
    )


def _refine(
    system, kernels, trajectory, costate, nu_full, nu_right, offsets, usable, starts, settings
):
    """Epigraph NLP (Eq. 2.40) over (w in the start's cell, normalised input, z), one block per
    start."""
    control = trajectory.control
    labels = system.labels
    blocks = settings.starts
    solver = kernels.epigraph_solver(blocks)
    k = kernels.k
    x0, lbx, ubx, pv, lbg, ubg = [], [], [], [], [], []
    padded = list(starts) + [starts[-1]] * (blocks - len(starts))
    n_mixed = kernels._expressions[2].numel()
    for index, w, r in padded:
        segment, a, b = usable[index]
        x0 += [w, *r, 0.0]
        lbx += [0.0] + [0.0] * k + [-np.inf]
        ubx += [1.0] + [1.0] * k + [np.inf]
        mu0 = control.inputs[segment](trajectory.times[a], "right")
        mu1 = control.inputs[segment](trajectory.times[b], "left")
        one_hot = np.eye(len(labels))[labels.index(control.modes[segment])]
        pv += [
            trajectory.states[a],
            trajectory.states[b],
            costate[a],
            costate[b],
            nu_right(a).reshape(-1, order="F"),
            nu_full[b].reshape(-1, order="F"),
            mu0,
            mu1,
            one_hot,
            offsets,
        ]
        lbg += [-np.inf] * (1 + kernels.n_points + n_mixed)
        ubg += [0.0] * (1 + kernels.n_points + n_mixed)
    # Start z at the grid value so that the start is feasible.
    parameters = np.concatenate(
        [np.concatenate([np.ravel(v) for v in pv]), trajectory.parameters, [settings.gamma]]
    )
    x_start = np.array(x0, dtype=float)
    stride = 2 + k
    for block in range(blocks):
        x_start[block * stride + 1 + k] = 1e3
    result = solver(
        x0=x_start,
        lbx=np.array(lbx),
        ubx=np.array(ubx),
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        p=parameters,
    )
    solution = np.asarray(result["x"]).reshape(-1)
    refined = []
    for block, (index, w_start, r_start) in enumerate(starts):
        segment, a, b = usable[index]
        w = float(np.clip(solution[block * stride], 0.0, 1.0))
        r = np.clip(solution[block * stride + 1 : block * stride + 1 + k], 0.0, 1.0)
        refined.append((a, b, w, r))
        refined.append((a, b, w_start, np.asarray(r_start)))  # keep the grid start as a fallback
    return refined


def _exact(
    system, kernels, trajectory, costate, points, nu_full, offsets, q_hat, t_hat, r, settings
) -> Insertion:
    """theta_0 at (q_hat, t_hat, u(r)) with the exact input limits mu(t_hat-), mu(t_hat+)."""
    control = trajectory.control
    labels = system.labels
    weights = np.eye(len(labels))
    t = np.clip(t_hat, 0.0, control.final_time)
    side_minus, side_plus = (
        ("right", "right")
        if t <= 0.0
        else (("left", "left") if t >= control.final_time else ("left", "right"))
    )
    x = np.stack(
        [np.interp(t, trajectory.times, trajectory.states[:, i]) for i in range(system.n_states)]
    )
    p = np.stack([np.interp(t, trajectory.times, costate[:, i]) for i in range(system.n_states)])
    j = int(
        np.clip(
            np.searchsorted(trajectory.times, t, side="right") - 1, 0, trajectory.times.size - 2
        )
    )
    span = trajectory.times[j + 1] - trajectory.times[j]
    w = 0.0 if span <= 0 else (t - trajectory.times[j]) / span
    nu = (1 - w) * nu_full[j] + w * nu_full[j + 1]
    for column, (_, node) in enumerate(points):
        if trajectory.times[node] <= t:
            nu[:, column] = 0.0
    seg_minus, seg_plus = control.segment_at(t, side_minus), control.segment_at(t, side_plus)
    mu_minus, mu_plus = control.input_at(t, side_minus), control.input_at(t, side_plus)
    theta, cost_derivative, terms, mixed, u_hat = kernels.evaluate(
        x,
        p,
        nu.reshape(-1, order="F"),
        offsets,
        mu_minus,
        mu_plus,
        weights[labels.index(control.modes[seg_minus])],
        weights[labels.index(control.modes[seg_plus])],
        r,
        trajectory.parameters,
        settings.gamma,
    )
    theta = float(theta) if float(mixed) <= 1e-9 else np.inf
    terms = np.asarray(terms).reshape(-1)[: len(points)]
    constraint_derivative = float(np.max(terms)) if terms.size else -np.inf
    return Insertion(
        mode=int(q_hat),
        time=float(t),
        input=np.asarray(u_hat).reshape(-1),
        cost_derivative=float(cost_derivative),
        constraint_derivative=float(constraint_derivative),
        theta=theta,
    )


@dataclass(frozen=True)
class ArmijoSettings:
    """Eq. 2.39: lambda = max{lambda_0 beta^k : zeta(rho) <= 0, J(rho) - J(xi) <= alpha lambda
    theta_0}.

    Attributes:
        alpha, beta: in (0, 1).
        initial_fraction: lambda_0 as a fraction of t_f.
        max_halvings: largest k tried.
        feasibility_tolerance: zeta(rho(lambda)) <= this counts as feasible.
    """

    alpha: float = 0.2
    beta: float = 0.5
    initial_fraction: float = 0.25
    max_halvings: int = 14
    feasibility_tolerance: float = 0.0


@dataclass(frozen=True)
class ArmijoResult:
    """The accepted insertion duration and the modified control rho(lambda).

    Attributes:
        step: lambda [s] (0 if none was accepted).
        control: rho(lambda) (None if none was accepted).
        trajectory: its dense trajectory.
        trials: (lambda, J, zeta) of every trial.
    """

    step: float
    control: HybridControl | None
    trajectory: Trajectory | None
    trials: tuple[tuple[float, float, float], ...]


def armijo_insertion(
    system: SwitchedSystem,
    trajectory: Trajectory,
    insertion: Insertion,
    initial_state: np.ndarray,
    settings: ArmijoSettings = ArmijoSettings(),
    simulation: SimulationSettings = SimulationSettings(),
) -> ArmijoResult:
    """Step 2.b of Algorithm 2.1: the Armijo duration of Eq. 2.39 for ``insertion``."""
    control = trajectory.control
    cost = trajectory.cost
    trials = []
    step = settings.initial_fraction * control.final_time
    for _ in range(settings.max_halvings + 1):
        candidate = control.insert(insertion.mode, insertion.time, step, insertion.input)
        result = simulate(system, candidate, initial_state, trajectory.parameters, simulation)
        trials.append((step, result.cost, result.zeta))
        if (
            result.zeta <= settings.feasibility_tolerance
            and result.cost - cost <= settings.alpha * step * insertion.theta
        ):
            return ArmijoResult(step, candidate, result, tuple(trials))
        step *= settings.beta
    return ArmijoResult(0.0, None, None, tuple(trials))


__all__ = [
    "ArmijoResult",
    "ArmijoSettings",
    "Insertion",
    "Stage2Result",
    "Stage2Settings",
    "active_set",
    "armijo_insertion",
    "optimality_function",
]
