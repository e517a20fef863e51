"""Stage 1: optimal switch times and modal inputs for a fixed mode sequence (Problem 2.2).

The time-scaling transformation of Eq. 2.12 maps mode i to a unit interval whose
duration ``d_i = s_{i+1} - s_i`` is a decision variable, so the switch times become
ordinary parameters of a conventional optimal control problem. Each mode is then
transcribed on ``N_s`` samples (section 2.5: ``delta_i = (s_{i+1} - s_i) / N_s``) with
either explicit Euler,

    x_{k+1} - x_k - delta_i f_q(x_k, u_k) = 0,

or compressed Hermite-Simpson collocation,

    x_m = (x_k + x_{k+1}) / 2 + delta_i (f_k - f_{k+1}) / 8,
    x_{k+1} - x_k - delta_i (f_k + 4 f_m + f_{k+1}) / 6 = 0,

with piecewise-linear inputs (u_m = (u_k + u_{k+1}) / 2). Free midpoint inputs let the
NLP chatter (the A320's thrust alternated 18 kN at nodes / 42 kN at midpoints to exploit
the Simpson weights on the fuel flow), which the re-simulated trajectory does not bear out.

The NLP is solved by IPOPT through CasADi's ``nlpsol``. Each interval is one SX function
(expanded), mapped over the samples; the NLP's gradient, constraint Jacobian and Lagrangian Hessian
are those functions' SX derivatives summed into the global sparse matrices
(``Stage1Settings.derivatives = "structured"``): the same numbers as ``nlpsol`` with
``expand=True`` deriving the whole NLP ("casadi", also available), built in 0.1-1 s instead
of 2-17 s here. All problem data (system parameters, initial state, constraint back-offs)
are NLP parameters, so one compiled solver serves every re-plan with the same mode
sequence; a second solver of the same NLP with IPOPT's warm-start options takes the
previous primal and dual solution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TypeVar

import casadi as ca
import numpy as np

from .simulate import Trajectory
from .switched import HybridControl, PiecewiseQuadratic, SwitchedSystem

#: The symbols the NLP is built over.
_Symbolic = TypeVar("_Symbolic", ca.SX, ca.MX)
#: One block of identical NLP terms (see ``Stage1Transcription._blocks``).
_Block = tuple[ca.Function, np.ndarray, np.ndarray | None, bool, np.ndarray]

SCHEMES = ("euler", "hermite_simpson")


@dataclass(frozen=True)
class Stage1Settings:
    """Transcription and IPOPT settings of Stage 1.

    Attributes:
        scheme: "euler" or "hermite_simpson".
        samples_per_mode: N_s, intervals per mode.
        constraint_subsamples: points inside each interval where the state constraints in
            ``SwitchedSystem.interior_constraints`` are also imposed (on the chord between
            the nodes), so that a trajectory cannot cut through a thin obstacle between nodes.
        tol, acceptable_tol, max_iter: IPOPT termination.
        cost_scale: the NLP objective is J / cost_scale.
        warm_mu_init: IPOPT mu_init of the warm-start solver.
        warm_push: IPOPT warm_start_{bound,slack_bound,mult_bound}_{push,frac} of the warm solver.
        mu_strategy: IPOPT barrier update of cold solves; "adaptive" took 24 iterations where
            "monotone" took 244 on the A320 (2,1,2) problem from the same guess.
        warm_mu_strategy: barrier update of warm solves; with mu_init 1e-6 and pushes 1e-4,
            "monotone" re-solved case 1 after a 2 km storm move in 11-14 iterations
            (north, east, west), "adaptive" in 13-55.
        print_level: IPOPT print level.
        derivatives: "structured" (default): the NLP maps one SX function per interval, and
            its gradient, Jacobian and Lagrangian Hessian are the expanded (SX) per-interval
            derivatives, derived once per mode and summed into the global sparse matrices
            by a constant scatter matrix (passed to nlpsol as grad_f / jac_g / hess_lag).
            "casadi": the whole NLP as one SX graph, nlpsol with ``expand=True`` deriving it
            (the same solver; its build time grows to 11-17 s for a 3-mode 3D
            Hermite-Simpson NLP here, against about 1 s for "structured").
    """

    scheme: str = "euler"
    samples_per_mode: int = 40
    constraint_subsamples: int = 3
    tol: float = 1e-7
    acceptable_tol: float = 1e-5
    max_iter: int = 1000
    cost_scale: float = 1.0
    warm_mu_init: float = 1e-6
    warm_push: float = 1e-4
    mu_strategy: str = "adaptive"
    warm_mu_strategy: str = "monotone"
    print_level: int = 0
    derivatives: str = "structured"

    def __post_init__(self) -> None:
        if self.derivatives not in ("structured", "casadi"):
            raise ValueError("derivatives must be 'structured' or 'casadi'")
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if self.samples_per_mode < 1 or self.constraint_subsamples < 0:
            raise ValueError("samples_per_mode must be >= 1 and constraint_subsamples >= 0")

    @property
    def knots_per_mode(self) -> int:
        """Input samples per mode: N_s (Euler, left nodes, held) or N_s + 1 (Hermite-Simpson,
        nodes)."""
        return self.samples_per_mode if self.scheme == "euler" else self.samples_per_mode + 1


@dataclass(frozen=True)
class Stage1Guess:
    """An initial guess for the NLP of one mode sequence.

    Attributes:
        durations: shape (K,) [s].
        states: states at the nodes, shape (n, K N_s + 1).
        inputs: per mode, the active inputs at the knots, shape (k_i, knots_per_mode).
    """

    durations: np.ndarray
    states: np.ndarray
    inputs: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class Stage1Solution:
    """The solution of Problem 2.2 for one mode sequence.

    Attributes:
        modes: the mode sequence.
        durations: mode durations, shape (K,) [s].
        node_times: shape (K N_s + 1,) [s].
        states: shape (n, K N_s + 1).
        inputs: per mode, the FULL input vectors at the knots, shape (m, knots_per_mode).
        nlp_cost: J of the transcribed problem.
        success: IPOPT reported success (or an acceptable level).
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        solve_time: wall-clock time of the solver call [s].
        backoff: constraint back-offs used, shape (N_c, K N_s): one per constraint and interval.
        primal, lam_x, lam_g: the NLP solution and multipliers (for warm starts).
        parameters: system parameter vector p used.
        initial_state: x(0), shape (n,).
        settings: the transcription settings.
        defect_multipliers: NLP multipliers of the dynamics defects, shape (n, K N_s) (scaled
            rows).
    """

    modes: tuple[int, ...]
    durations: np.ndarray
    node_times: np.ndarray
    states: np.ndarray
    inputs: tuple[np.ndarray, ...]
    nlp_cost: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    backoff: np.ndarray
    primal: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    parameters: np.ndarray
    initial_state: np.ndarray
    settings: Stage1Settings
    defect_multipliers: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))

    @property
    def boundaries(self) -> np.ndarray:
        """s_0 = 0, s_1, ..., s_K = t_f, shape (K+1,) [s]."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    def control(self) -> HybridControl:
        """The hybrid control xi this solution defines (ZOH or Hermite-Simpson quadratic
        inputs)."""
        n_s = self.settings.samples_per_mode
        signals = []
        bounds = self.boundaries
        for i in range(len(self.modes)):
            breaks = bounds[i] + self.durations[i] * np.arange(n_s + 1) / n_s
            values = self.inputs[i]
            if self.settings.scheme == "euler":
                signals.append(PiecewiseQuadratic.zero_order_hold(breaks, values.T))
            else:
                signals.append(PiecewiseQuadratic.linear(breaks, values.T))
        return HybridControl(self.modes, bounds, tuple(signals))

    def nlp_costates(self, system: SwitchedSystem) -> np.ndarray:
        """Discrete costates read from the defect multipliers, shape (n, K N_s).

        With the defects scaled by the state scale and the objective by cost_scale, the
        multiplier of defect k approximates -p(t_{k+1}) / (state_scale cost_scale). They
        include the effect of active state-constraint multipliers, so they equal the cost
        costate of Prop. 2.4(b) only where no state constraint is active.
        """
        return -self.defect_multipliers * self.settings.cost_scale / system.state_scale[:, None]


class Stage1Transcription:
    """The compiled NLP of Problem 2.2 for one system, mode sequence and settings."""

    def __init__(
        self, system: SwitchedSystem, modes: tuple[int, ...], settings: Stage1Settings
    ) -> None:
        self.system = system
        self.modes = tuple(int(q) for q in modes)
        self.settings = settings
        for q in self.modes:
            system.mode(q)
        self._build()
        self._cold: ca.Function | None = None
        self._warm: ca.Function | None = None
        self.build_time = 0.0

    # ------------------------------------------------------------------ construction
    def _interval_function(self, label: int) -> ca.Function:
        """One transcription interval of mode ``label`` as an SX function.

        (xa, xb [scaled states], knot inputs [scaled, active], d [scaled duration], p, x_offset,
        backoff) -> (defect [n], inequality constraints [r] (<= 0), integral of l).
        """
        sy, st = self.system, self.settings
        n, npar, nc = sy.n_states, sy.n_parameters, sy.n_constraints
        mode = sy.mode(label)
        k_in = mode.n_active
        euler = st.scheme == "euler"
        scale = ca.DM(sy.state_scale)
        iscale = ca.DM(sy.input_scale[list(mode.active_inputs)]) if k_in else ca.DM(0, 1)
        xa_s, xb_s = ca.SX.sym("xa", n), ca.SX.sym("xb", n)
        knots = [ca.SX.sym(f"u{j}", k_in) for j in range(1 if euler else 2)]
        d_s, p = ca.SX.sym("d"), ca.SX.sym("p", npar)
        offset, backoff = ca.SX.sym("x_offset", n), ca.SX.sym("backoff", nc)
        xa, xb = offset + scale * xa_s, offset + scale * xb_s
        delta = sy.time_scale * d_s / st.samples_per_mode
        inputs = [mode.full_input(knot * iscale) for knot in knots]
        f, ell = mode.dynamics, mode.running_cost
        interior_rows = (
            list(range(nc)) if sy.interior_constraints is None else list(sy.interior_constraints)
        )
        sub = [
            (j + 1.0) / (st.constraint_subsamples + 1.0) for j in range(st.constraint_subsamples)
        ]
        inequalities = []
        if euler:
            (ua,) = inputs
            fa = f(xa, ua, p)
            defect = (xb - xa - delta * fa) / scale
            quad = delta * ell(xa, ua, p)
            interior = [xa + theta * (xb - xa) for theta in sub]
            inequalities.append(self._input_constraints(mode, xa, ua, p))
        else:
            ua, ub = inputs
            um = 0.5 * (ua + ub)
            fa, fb = f(xa, ua, p), f(xb, ub, p)
            xm = 0.5 * (xa + xb) + delta / 8.0 * (fa - fb)
            fm = f(xm, um, p)
            defect = (xb - xa - delta / 6.0 * (fa + 4.0 * fm + fb)) / scale
            quad = delta / 6.0 * (ell(xa, ua, p) + 4.0 * ell(xm, um, p) + ell(xb, ub, p))
            # Between nodes the interior constraints are imposed on the chord (xa, xb);
            # every state constraint is also imposed at the collocation midpoint x_m. Without
            # the latter the NLP found odd-even zig-zags (gamma = +-0.002 rad from node to
            # node, the thrust at its maximum) that keep V and h on their bounds only at the
            # nodes.
            interior = [xa + theta * (xb - xa) for theta in sub]
            inequalities.append(sy.state_constraints(xm, p) + backoff)
            # U_q(x) is imposed at the nodes; between them the input is the chord of two
            # admissible values and the bounds change slowly with the state.
            inequalities.append(self._input_constraints(mode, xa, ua, p))
        if interior_rows:
            for x_inner in interior:
                values = sy.state_constraints(x_inner, p) + backoff
                inequalities.append(ca.vertcat(*[values[r] for r in interior_rows]))
        inequalities.append(sy.state_constraints(xb, p) + backoff)
        return ca.Function(
            f"stage1_interval_mode{label}",
            [xa_s, xb_s, *knots, d_s, p, offset, backoff],
            [defect, ca.vertcat(*inequalities), quad],
        )

    def _input_constraints(self, mode, x: ca.SX, u: ca.SX, p: ca.SX) -> ca.SX:
        """U_q(x) as inequalities <= 0: bounds lower(x) <= u <= upper(x) and c_q(x, u) <= 0."""
        sy = self.system
        parts = []
        if mode.n_active:
            lower, upper = mode.input_bounds(x, p)
            u_active = ca.vertcat(*[u[j] for j in mode.active_inputs])
            iscale = ca.DM(sy.input_scale[list(mode.active_inputs)])
            parts += [(u_active - upper) / iscale, (lower - u_active) / iscale]
        if mode.input_constraints is not None:
            parts.append(mode.input_constraints(x, u, p))
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    def _node_input_function(self, label: int) -> ca.Function:
        """(x [scaled], u [scaled, active], p, x_offset) -> input constraints at a node."""
        sy = self.system
        mode = sy.mode(label)
        x_s, u_s = ca.SX.sym("x", sy.n_states), ca.SX.sym("u", mode.n_active)
        p, offset = ca.SX.sym("p", sy.n_parameters), ca.SX.sym("x_offset", sy.n_states)
        iscale = ca.DM(sy.input_scale[list(mode.active_inputs)]) if mode.n_active else ca.DM(0, 1)
        x = offset + ca.DM(sy.state_scale) * x_s
        return ca.Function(
            f"stage1_node_inputs_mode{label}",
            [x_s, u_s, p, offset],
            [self._input_constraints(mode, x, mode.full_input(u_s * iscale), p)],
        )

    def _build(self) -> None:
        if self.settings.derivatives == "casadi":
            self._build_nlp(ca.SX)
        else:
            self._build_nlp(ca.MX)

    def _build_nlp(self, Sym: type[_Symbolic]) -> None:
        """The NLP over ``Sym`` symbols (SX for nlpsol's own derivatives, MX for the structured
        ones)."""
        sy, st = self.system, self.settings
        n, npar, nc = sy.n_states, sy.n_parameters, sy.n_constraints
        K, n_s, knots = len(self.modes), st.samples_per_mode, st.knots_per_mode
        M = K * n_s
        euler = st.scheme == "euler"
        p = Sym.sym("p", npar)
        offset = Sym.sym("x_offset", n)
        backoff = Sym.sym("backoff", nc, M)  # per constraint and interval
        d_scaled = Sym.sym("d", K)
        X_scaled = Sym.sym("X", n, M + 1)
        U_scaled = [Sym.sym(f"U{i}", sy.mode(q).n_active, knots) for i, q in enumerate(self.modes)]
        g: list[_Symbolic] = []
        lbg: list[float] = []
        ubg: list[float] = []
        defect_rows: list[int] = []
        running: _Symbolic | int = 0
        functions = {q: self._interval_function(q) for q in set(self.modes)}
        self._functions = functions
        # per mode: (first defect row, inequalities per interval, first last-node row)
        self._mode_rows = []
        for i, q in enumerate(self.modes):
            mapped = functions[q].map(n_s)
            xa = X_scaled[:, i * n_s : (i + 1) * n_s]
            xb = X_scaled[:, i * n_s + 1 : (i + 1) * n_s + 1]
            U = U_scaled[i]
            knot_args = [U] if euler else [U[:, 0:n_s], U[:, 1 : n_s + 1]]
            defects, inequalities, quads = mapped(
                xa,
                xb,
                *knot_args,
                ca.repmat(d_scaled[i], 1, n_s),
                ca.repmat(p, 1, n_s),
                ca.repmat(offset, 1, n_s),
                backoff[:, i * n_s : (i + 1) * n_s],
            )
            first = sum(part.numel() for part in g)
            defect_rows.extend(first + n * k for k in range(n_s))
            last_row = first + defects.numel() + inequalities.numel()
            self._mode_rows.append((first, inequalities.shape[0], last_row))
            for part, lower in ((ca.vec(defects), 0.0), (ca.vec(inequalities), -ca.inf)):
                g.append(part)
                lbg.extend([lower] * part.numel())
                ubg.extend([0.0] * part.numel())
            running = running + ca.sum2(quads)
            if not euler:  # the input at the last node of the mode
                last = self._node_input_function(q)(
                    X_scaled[:, (i + 1) * n_s], U[:, n_s], p, offset
                )
                g.append(last)
                lbg.extend([-ca.inf] * last.numel())
                ubg.extend([0.0] * last.numel())
        self._final_time_row = sum(part.numel() for part in g)
        g.append(ca.sum1(d_scaled))
        lbg.append(0.0)
        ubg.append(ca.inf)
        X_final = offset + ca.DM(sy.state_scale) * X_scaled[:, M]
        if sy.terminal_constraints is not None:
            terminal = sy.terminal_constraints(X_final, p)
            g.append(terminal)
            lbg.extend([0.0] * terminal.numel())
            ubg.extend([0.0] * terminal.numel())
        objective = (running + sy.final_cost(X_final, p)) / st.cost_scale
        w = ca.veccat(d_scaled, X_scaled, *U_scaled)
        nlp: dict[str, _Symbolic] = {
            "x": w,
            "f": objective,
            "g": ca.vertcat(*g),
            "p": ca.vertcat(p, offset, ca.vec(backoff)),
        }
        self._nlp: dict[str, ca.SX] | dict[str, ca.MX] = nlp
        self._terminal_rows = (self._final_time_row + 1, sum(part.numel() for part in g))
        self._lbg, self._ubg = np.array(lbg, dtype=float), np.array(ubg, dtype=float)
        self._defect_rows = np.array(defect_rows)
        self._n_w = w.numel()
        self._layout = (K, n, M, [U.shape for U in U_scaled])
        self._cost_function = ca.Function(
            "stage1_cost", [w, nlp["p"]], [objective * st.cost_scale]
        )

    @property
    def n_variables(self) -> int:
        return self._n_w

    @property
    def n_constraints(self) -> int:
        return self._lbg.size

    def _options(self, warm: bool) -> dict:
        st = self.settings
        ipopt = {
            "tol": st.tol,
            "acceptable_tol": st.acceptable_tol,
            "max_iter": st.max_iter,
            "print_level": st.print_level,
            "sb": "yes",
            "mu_strategy": st.mu_strategy,
        }
        if warm:
            ipopt.update(
                {
                    "warm_start_init_point": "yes",
                    "mu_init": st.warm_mu_init,
                    "mu_strategy": st.warm_mu_strategy,
                    "warm_start_bound_push": st.warm_push,
                    "warm_start_bound_frac": st.warm_push,
                    "warm_start_slack_bound_push": st.warm_push,
                    "warm_start_slack_bound_frac": st.warm_push,
                    "warm_start_mult_bound_push": st.warm_push,
                }
            )
        options = {"expand": True, "print_time": False, "ipopt": ipopt}
        if self.settings.derivatives == "structured":
            options.update(self._structured_derivatives())
            options["expand"] = False  # the oracle is mapped SX interval functions already
        return options

    def solver(self, warm: bool) -> ca.Function:
        """The IPOPT solver (built on first use; the warm one has IPOPT's warm-start options)."""
        attribute = "_warm" if warm else "_cold"
        if getattr(self, attribute) is None:
            started = time.perf_counter()
            setattr(
                self,
                attribute,
                ca.nlpsol(
                    f"stage1_{'warm' if warm else 'cold'}", "ipopt", self._nlp, self._options(warm)
                ),
            )
            self.build_time += time.perf_counter() - started
        return getattr(self, attribute)

    # ------------------------------------------------------------------ structured derivatives
    def _blocks(self) -> list[_Block]:
        """The NLP as a sum of local terms.

        Returns, per block of N identical terms: (function (z, P_local) -> (constraints,
        objective), variable indices (N, nz), constraint rows (N, r) or None, has_objective,
        indices (N, n_pl) of the block's own entries of the NLP parameter vector). P_local is
        [p, x_offset, own entries].
        """
        sy, st = self.system, self.settings
        n, K, n_s = sy.n_states, len(self.modes), st.samples_per_mode
        M = K * n_s
        euler = st.scheme == "euler"
        npar, nc = sy.n_parameters, sy.n_constraints
        shared = npar + n
        none = np.zeros((1, 0), dtype=int)
        blocks: list[_Block] = []
        u_start = K + n * (M + 1)
        for i, q in enumerate(self.modes):
            mode = sy.mode(q)
            k_in = mode.n_active
            n_knots = 1 if euler else 2
            nz = 2 * n + n_knots * k_in + 1
            z, P = ca.SX.sym("z", nz), ca.SX.sym("P", shared + nc)
            knots = [z[2 * n + j * k_in : 2 * n + (j + 1) * k_in] for j in range(n_knots)]
            defect, inequalities, quad = self._functions[q](
                z[:n], z[n : 2 * n], *knots, z[nz - 1], P[:npar], P[npar:shared], P[shared:]
            )
            function = ca.Function(
                f"block_mode{q}", [z, P], [ca.vertcat(defect, inequalities), quad / st.cost_scale]
            )
            first, r_in, last_row = self._mode_rows[i]
            variables, rows, own = [], [], []
            for k in range(n_s):
                node = i * n_s + k
                knot_ids = [k] if euler else [k, k + 1]
                u_ids = [u_start + k_in * j + c for j in knot_ids for c in range(k_in)]
                variables.append(list(range(K + n * node, K + n * (node + 2))) + u_ids + [i])
                rows.append(
                    list(range(first + n * k, first + n * (k + 1)))
                    + list(range(first + n * n_s + r_in * k, first + n * n_s + r_in * (k + 1)))
                )
                own.append(list(range(shared + nc * node, shared + nc * (node + 1))))
            blocks.append((function, np.array(variables), np.array(rows), True, np.array(own)))
            if not euler:
                nz_last = n + k_in
                z, P = ca.SX.sym("z", nz_last), ca.SX.sym("P", shared)
                last = self._node_input_function(q)(z[:n], z[n:], P[:npar], P[npar:shared])
                function = ca.Function(f"block_last{q}", [z, P], [last, ca.SX(0.0)])
                node = (i + 1) * n_s
                variables = [
                    list(range(K + n * node, K + n * (node + 1)))
                    + [u_start + k_in * n_s + c for c in range(k_in)]
                ]
                blocks.append(
                    (
                        function,
                        np.array(variables),
                        np.arange(last_row, last_row + last.numel())[None, :],
                        False,
                        none,
                    )
                )
            u_start += k_in * st.knots_per_mode
        z, P = ca.SX.sym("z", n), ca.SX.sym("P", shared)
        x_final = P[npar:shared] + ca.DM(sy.state_scale) * z
        terminal = (
            sy.terminal_constraints(x_final, P[:npar])
            if sy.terminal_constraints is not None
            else ca.SX(0, 1)
        )
        function = ca.Function(
            "block_final", [z, P], [terminal, sy.final_cost(x_final, P[:npar]) / st.cost_scale]
        )
        first_row, end_row = self._terminal_rows
        blocks.append(
            (
                function,
                np.arange(K + n * M, K + n * (M + 1))[None, :],
                np.arange(first_row, end_row)[None, :] if end_row > first_row else None,
                True,
                none,
            )
        )
        z, P = ca.SX.sym("z", K), ca.SX.sym("P", shared)
        blocks.append(
            (
                ca.Function("block_final_time", [z, P], [ca.sum1(z), ca.SX(0.0)]),
                np.arange(K)[None, :],
                np.array([[self._final_time_row]]),
                False,
                none,
            )
        )
        return blocks

    def _structured_derivatives(self) -> dict[str, ca.Function]:
        """grad_f, jac_g and hess_lag assembled from per-block SX derivatives (see
        Stage1Settings)."""
        w, P, f, g = self._nlp["x"], self._nlp["p"], self._nlp["f"], self._nlp["g"]
        # built over MX symbols (_build)
        assert isinstance(w, ca.MX) and isinstance(P, ca.MX)
        assert isinstance(f, ca.MX) and isinstance(g, ca.MX)
        n_w, n_g = self._n_w, self._lbg.size
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        grad_parts, grad_index = [], []
        jac_parts, jac_rows, jac_cols = [], [], []
        hess_parts, hess_rows, hess_cols = [], [], []
        shared = self.system.n_parameters + self.system.n_states
        for function, variables, rows, has_objective, own in self._blocks():
            N, nz = variables.shape
            z, Pl = ca.SX.sym("z", nz), ca.SX.sym("P", shared + own.shape[1])
            # Common subexpressions removed before and after differentiating: a quarter
            # fewer instructions in the 3D model's interval Hessian.
            constraints, objective = (ca.cse(e) for e in function(z, Pl))
            P_blocks = ca.repmat(P[:shared], 1, N)
            if own.shape[1]:
                P_blocks = ca.vertcat(
                    P_blocks, ca.reshape(P[own.ravel().tolist()], own.shape[1], N)
                )
            r = constraints.numel()
            lam = ca.SX.sym("lam", r)
            sigma = ca.SX.sym("sigma")
            Z = ca.reshape(w[variables.ravel().tolist()], nz, N)
            if has_objective:
                gradient = ca.Function("g", [z, Pl], [ca.gradient(objective, z)])
                grad_parts.append(ca.vec(gradient.map(N)(Z, P_blocks)))
                grad_index.append(variables.ravel())
            if r:
                assert rows is not None  # a block with constraints has their rows
                jacobian = ca.jacobian(constraints, z)
                sp = jacobian.sparsity()
                local_rows, local_cols = np.array(sp.get_triplet())
                # casadi's stubs leave out that vertcat takes the SXElem of nonzeros()
                nonzeros = ca.vertcat(*jacobian.nonzeros())  # type: ignore[call-overload]
                jac = ca.Function("j", [z, Pl], [ca.cse(nonzeros)])
                jac_parts.append(ca.vec(jac.map(N)(Z, P_blocks)))
                jac_rows.append(rows[:, local_rows].ravel())
                jac_cols.append(variables[:, local_cols].ravel())
            lagrangian = (ca.dot(lam, constraints) if r else 0) + (
                sigma * objective if has_objective else 0
            )
            hessian = ca.hessian(lagrangian, z)[0] if (r or has_objective) else ca.SX(nz, nz)
            h_rows, h_cols = np.array(hessian.sparsity().get_triplet())
            if h_rows.size:
                keep = h_rows <= h_cols
                entries = [hessian.nonzeros()[k] for k in np.flatnonzero(keep)]
                upper = ca.vertcat(*entries)  # type: ignore[call-overload]  # SXElem, as above
                hess = ca.Function("h", [z, Pl, lam, sigma], [ca.cse(upper)])
                if r:
                    assert rows is not None  # as above
                    Lam = ca.reshape(lam_g[rows.ravel().tolist()], r, N)
                else:
                    Lam = ca.MX(0, N)
                hess_parts.append(ca.vec(hess.map(N)(Z, P_blocks, Lam, ca.repmat(lam_f, 1, N))))
                global_a = variables[:, h_rows[keep]].ravel()
                global_b = variables[:, h_cols[keep]].ravel()
                hess_rows.append(np.minimum(global_a, global_b))
                hess_cols.append(np.maximum(global_a, global_b))

        def assemble(parts, rows, cols, shape):
            rows, cols = np.concatenate(rows), np.concatenate(cols)
            keys = cols.astype(np.int64) * shape[0] + rows
            unique, position = np.unique(keys, return_inverse=True)
            sparsity = ca.Sparsity.triplet(
                shape[0], shape[1], (unique % shape[0]).tolist(), (unique // shape[0]).tolist()
            )
            scatter = ca.DM(
                ca.Sparsity.triplet(
                    unique.size, rows.size, position.tolist(), list(range(rows.size))
                ),
                1.0,
            )
            return ca.MX(sparsity, ca.mtimes(scatter, ca.vertcat(*parts)))

        grad = assemble(
            grad_parts, grad_index, [np.zeros(i.size, dtype=int) for i in grad_index], (n_w, 1)
        )
        jac = assemble(jac_parts, jac_rows, jac_cols, (n_g, n_w))
        hess = assemble(hess_parts, hess_rows, hess_cols, (n_w, n_w))
        return {
            "grad_f": ca.Function(
                "nlp_grad_f",
                [w, P],
                [f, ca.densify(grad)],
                ["x", "p"],
                ["f", "grad_f_x"],
            ),
            "jac_g": ca.Function("nlp_jac_g", [w, P], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function(
                "nlp_hess_l",
                [w, P, lam_f, lam_g],
                [hess],
                ["x", "p", "lam_f", "lam_g"],
                ["triu_hess_gamma_x_x"],
            ),
        }

    # ------------------------------------------------------------------ packing
    def pack(self, guess: Stage1Guess, initial_state: np.ndarray) -> np.ndarray:
        """Scaled NLP vector of a guess."""
        sy = self.system
        K, n, M, shapes = self._layout
        if guess.states.shape != (n, M + 1) or guess.durations.shape != (K,):
            raise ValueError(f"guess needs durations ({K},) and states ({n}, {M + 1})")
        parts = [
            np.asarray(guess.durations, dtype=float) / sy.time_scale,
            ((guess.states - initial_state[:, None]) / sy.state_scale[:, None]).reshape(
                -1, order="F"
            ),
        ]
        for i, q in enumerate(self.modes):
            mode = sy.mode(q)
            values = np.asarray(guess.inputs[i], dtype=float).reshape(shapes[i])
            parts.append(
                (values / sy.input_scale[list(mode.active_inputs)][:, None]).reshape(-1, order="F")
            )
        return np.concatenate(parts)

    def unpack(
        self, w: np.ndarray, initial_state: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
        """(durations (K,), states (n, M+1), full inputs per mode (m, knots))."""
        sy = self.system
        K, n, M, shapes = self._layout
        # IPOPT may return a duration a hair below its bound of 0 (bound relaxation).
        durations = np.maximum(w[:K] * sy.time_scale, 0.0)
        offset = K + n * (M + 1)
        states = initial_state[:, None] + sy.state_scale[:, None] * w[K:offset].reshape(
            (n, M + 1), order="F"
        )
        inputs = []
        for i, q in enumerate(self.modes):
            mode = sy.mode(q)
            size = shapes[i][0] * shapes[i][1]
            active = (
                w[offset : offset + size].reshape(shapes[i], order="F")
                * sy.input_scale[list(mode.active_inputs)][:, None]
            )
            offset += size
            full = np.repeat(mode.nominal_input[:, None], shapes[i][1], axis=1)
            full[list(mode.active_inputs)] = active
            inputs.append(full)
        return durations, states, tuple(inputs)

    def nlp_cost(
        self, guess: Stage1Guess, initial_state: np.ndarray, parameters: np.ndarray
    ) -> float:
        """J of the transcribed problem at a guess (no solve)."""
        w = self.pack(guess, initial_state)
        pv = np.concatenate(
            [parameters, initial_state, np.zeros(self.system.n_constraints * self._layout[2])]
        )
        return float(self._cost_function(w, pv))

    # ------------------------------------------------------------------ solve
    def solve(
        self,
        initial_state: np.ndarray,
        parameters: np.ndarray,
        guess: Stage1Guess | None = None,
        warm_start: Stage1Solution | None = None,
        backoff: np.ndarray | None = None,
        final_time_bounds: tuple[float, float] = (0.0, np.inf),
        duration_bounds: tuple[float, float] = (0.0, np.inf),
    ) -> Stage1Solution:
        """Solve Problem 2.2 from a guess or warm-started from a previous solution.

        Args:
            initial_state: x(0), shape (n,).
            parameters: system parameters p, shape (n_p,).
            guess: primal initial guess (cold start); ignored when ``warm_start`` is given.
            warm_start: a solution of this same transcription; its primal AND dual values
                start IPOPT, with the warm-start options.
            backoff: b added to the state constraints of each interval (h_j + b_jk <= 0 at the
                end node and the interior points of interval k), shape (N_c, K N_s) or (N_c,).
            final_time_bounds: bounds on t_f = sum of durations [s].
            duration_bounds: bounds on each mode duration [s].

        Returns:
            The solution (check ``success``).
        """
        sy = self.system
        K, n, M, _ = self._layout
        x0 = np.asarray(initial_state, dtype=float).reshape(-1)
        params = np.asarray(parameters, dtype=float).reshape(-1)
        b = (
            np.zeros((sy.n_constraints, M))
            if backoff is None
            else np.broadcast_to(
                np.asarray(backoff, dtype=float).reshape(sy.n_constraints, -1),
                (sy.n_constraints, M),
            )
        )
        lbx = np.full(self._n_w, -np.inf)
        ubx = np.full(self._n_w, np.inf)
        lbx[:K] = duration_bounds[0] / sy.time_scale
        ubx[:K] = duration_bounds[1] / sy.time_scale
        lbx[K : K + n] = 0.0  # X(0) = x0 (the offset)
        ubx[K : K + n] = 0.0
        offset = K + n * (M + 1)
        for q in self.modes:
            mode = sy.mode(q)
            knots = self.settings.knots_per_mode
            iscale = sy.input_scale[list(mode.active_inputs)]
            lower, upper = mode.input_box
            size = mode.n_active * knots
            lbx[offset : offset + size] = np.tile(lower / iscale, knots)
            ubx[offset : offset + size] = np.tile(upper / iscale, knots)
            offset += size
        lbg, ubg = self._lbg.copy(), self._ubg.copy()
        lbg[self._final_time_row] = final_time_bounds[0] / sy.time_scale
        ubg[self._final_time_row] = final_time_bounds[1] / sy.time_scale
        arguments = {
            "lbx": lbx,
            "ubx": ubx,
            "lbg": lbg,
            "ubg": ubg,
            "p": np.concatenate([params, x0, b.reshape(-1, order="F")]),
        }
        warm = warm_start is not None
        if warm_start is not None:
            if warm_start.primal.size != self._n_w or warm_start.lam_g.size != self._lbg.size:
                raise ValueError("the warm start comes from a different transcription")
            w0 = warm_start.primal.copy()
            # The offset is the initial state: re-express the previous states relative to the new
            # x0.
            w0[K : offset_states(K, n, M)] += np.tile(
                (warm_start.initial_state - x0) / sy.state_scale, M + 1
            )
            arguments.update(
                x0=np.clip(w0, lbx, ubx), lam_x0=warm_start.lam_x, lam_g0=warm_start.lam_g
            )
        else:
            if guess is None:
                raise ValueError("a cold start needs a guess")
            arguments["x0"] = np.clip(self.pack(guess, x0), lbx, ubx)
        solver = self.solver(warm)
        started = time.perf_counter()
        result = solver(**arguments)
        elapsed = time.perf_counter() - started
        stats = solver.stats()
        w = np.asarray(result["x"]).reshape(-1)
        durations, states, inputs = self.unpack(w, x0)
        lam_g = np.asarray(result["lam_g"]).reshape(-1)
        bounds = np.concatenate([[0.0], np.cumsum(durations)])
        fractions = (
            np.arange(1, self.settings.samples_per_mode + 1) / self.settings.samples_per_mode
        )
        node_times = np.concatenate(
            [[0.0]] + [bounds[i] + durations[i] * fractions for i in range(K)]
        )
        defects = np.stack([lam_g[row : row + n] for row in self._defect_rows], axis=1)
        status = str(stats.get("return_status", "unknown"))
        return Stage1Solution(
            modes=self.modes,
            durations=durations,
            node_times=node_times,
            states=states,
            inputs=inputs,
            nlp_cost=float(result["f"]) * self.settings.cost_scale,
            success=bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level",
            status=status,
            iterations=int(stats.get("iter_count", -1)),
            solve_time=elapsed,
            backoff=b.copy(),
            primal=w,
            lam_x=np.asarray(result["lam_x"]).reshape(-1),
            lam_g=lam_g,
            parameters=params,
            initial_state=x0,
            settings=self.settings,
            defect_multipliers=defects,
        )

    # ------------------------------------------------------------------ guesses
    def guess_from_trajectory(self, trajectory: Trajectory) -> Stage1Guess:
        """Sample a dense trajectory (whose mode sequence must be this one) onto the NLP grid."""
        control = trajectory.control
        if tuple(control.modes) != self.modes:
            raise ValueError(f"trajectory has modes {control.modes}, transcription {self.modes}")
        sy = self.system
        n_s, knots = self.settings.samples_per_mode, self.settings.knots_per_mode
        durations = control.durations
        node_times = [0.0]
        inputs = []
        for i, q in enumerate(self.modes):
            mode = sy.mode(q)
            lo = control.boundaries[i]
            node_times.extend(lo + durations[i] * np.arange(1, n_s + 1) / n_s)
            if self.settings.scheme == "euler":
                knot_times = lo + durations[i] * np.arange(n_s) / n_s
            else:
                knot_times = lo + durations[i] * np.arange(knots) / n_s
            values = control.inputs[i].evaluate(
                np.clip(knot_times, lo, control.boundaries[i + 1]), "right"
            )
            inputs.append(values[:, list(mode.active_inputs)].T)
        # Interpolate within each segment so that nodes at a switch take the segment's own value.
        states = np.zeros((sy.n_states, len(node_times)))
        for i in range(len(self.modes)):
            first, last = trajectory.segment_nodes[i]
            times = trajectory.times[first : last + 1]
            values = trajectory.states[first : last + 1]
            nodes = np.arange(i * n_s, (i + 1) * n_s + 1)
            for c in range(sy.n_states):
                states[c, nodes] = (
                    np.interp(np.array(node_times)[nodes], times, values[:, c])
                    if times.size > 1
                    else values[0, c]
                )
        return Stage1Guess(durations=durations.copy(), states=states, inputs=tuple(inputs))


def offset_states(K: int, n: int, M: int) -> int:
    """End index of the state block in the NLP vector."""
    return K + n * (M + 1)


def transcription(
    system: SwitchedSystem, modes: tuple[int, ...], settings: Stage1Settings
) -> Stage1Transcription:
    """The cached transcription of ``modes`` for ``system`` (built once, solvers built lazily)."""
    key = ("stage1", tuple(int(q) for q in modes), settings)
    if key not in system.cache:
        system.cache[key] = Stage1Transcription(system, modes, settings)
    return system.cache[key]
