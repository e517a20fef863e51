"""Switched systems with controlled switches (thesis section 2.2, Eq. 2.1-2.4).

A system has modes q in Q, each with a vector field ``f_q(x, u, p)`` and a running cost
``l_q(x, u, p)``; state constraints ``h_j(x, p) <= 0`` hold in every mode (Eq. 2.3) and a
final cost ``g(x(t_f), p)`` closes the cost of Eq. 2.4. ``p`` is a parameter vector that
carries the problem data (goal, wind, obstacles, ...) so that compiled solvers can be
reused when the data change.

The control input ``xi = (sigma, s, mu)`` of section 2.4 is a :class:`HybridControl`:
the mode sequence, the switch times and, per mode segment, the modal input as a
piecewise-quadratic function of absolute time (:class:`PiecewiseQuadratic`). That is
the form the variations of Prop. 2.1 and Prop. 2.4 act on: moving a switch time or
inserting a mode keeps ``mu(t)`` everywhere else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypeVar

import casadi as ca
import numpy as np

#: An input vector, symbolic (SX, MX) or numeric: ``Mode.full_input`` returns the same kind.
Symbolic = TypeVar("Symbolic", ca.SX, ca.MX, np.ndarray)


@dataclass(frozen=True)
class Mode:
    """One subsystem ``q`` of Eq. 2.1.

    All functions take the full input vector ``u`` (shape (m,)); a mode uses only the
    components in ``active_inputs`` and ignores the others (their value is
    ``nominal_input``).

    Attributes:
        label: the mode's number in Q (e.g. 1 = control speed).
        name: human-readable name.
        dynamics: ``f_q(x[n], u[m], p) -> xdot[n]``.
        running_cost: ``l_q(x[n], u[m], p) -> l`` (scalar) [cost/s].
        active_inputs: indices of the inputs the mode uses (may be empty).
        input_bounds: ``(x[n], p) -> (lower[k], upper[k])`` for the k active inputs; the
            admissible set is U_q(x) = {u : lower(x) <= u_active <= upper(x), c_q(x, u) <= 0}.
        input_box: (lower[k], upper[k]) constant outer bounds of the active inputs (NLP
            variable bounds; ``input_bounds`` must lie inside).
        input_constraints: optional ``c_q(x, u, p) -> c[r]``, admissible when c <= 0
            (normalised to O(1)).
        nominal_input: shape (m,), the value of inactive inputs and a default guess.
    """

    label: int
    name: str
    dynamics: ca.Function
    running_cost: ca.Function
    active_inputs: tuple[int, ...]
    input_bounds: ca.Function
    input_box: tuple[np.ndarray, np.ndarray]
    nominal_input: np.ndarray
    input_constraints: ca.Function | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "nominal_input", np.asarray(self.nominal_input, dtype=float))
        lower, upper = (np.asarray(b, dtype=float).reshape(-1) for b in self.input_box)
        if (
            lower.shape != (len(self.active_inputs),)
            or upper.shape != lower.shape
            or np.any(lower > upper)
        ):
            raise ValueError(
                f"mode {self.label}: input_box must give lower <= upper for each active input"
            )
        object.__setattr__(self, "input_box", (lower, upper))

    @property
    def n_active(self) -> int:
        return len(self.active_inputs)

    def full_input(self, active_values: Symbolic) -> Symbolic:
        """Embed the active inputs (k,) into the full input vector (m,)."""
        if isinstance(active_values, np.ndarray):
            u = self.nominal_input.copy()
            u[list(self.active_inputs)] = active_values
            return u
        parts = [
            active_values[self.active_inputs.index(i)] if i in self.active_inputs else float(v)
            for i, v in enumerate(self.nominal_input)
        ]
        return ca.vertcat(*parts)


@dataclass(frozen=True)
class SwitchedSystem:
    """A constrained switched system (Problem 2.1) whose data enter through a parameter vector.

    Attributes:
        state_names: names of the n states.
        input_names: names of the m inputs.
        modes: the subsystems, labels unique.
        state_constraints: ``h(x[n], p) -> h[N_c]``, feasible when every h_j <= 0 (Eq. 2.3);
            each component normalised to O(1) so that zeta of Eq. 2.24 compares them.
        constraint_names: N_c names.
        final_cost: ``g(x[n], p) -> g`` (scalar).
        n_parameters: length of p.
        state_scale: shape (n,), typical magnitude of state deviations (NLP scaling).
        input_scale: shape (m,), typical input magnitude (NLP scaling).
        time_scale: typical mode duration [s] (NLP scaling of the durations).
        terminal_constraints: optional ``c_T(x[n], p) -> c[r]`` with c = 0 at t_f (Stage 1
            only; Stage 2 of section 2.4 assumes there is none).
        interior_constraints: indices of the state constraints Stage 1 also imposes between
            nodes (thin obstacles); None = all of them.
    """

    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    modes: tuple[Mode, ...]
    state_constraints: ca.Function
    constraint_names: tuple[str, ...]
    final_cost: ca.Function
    n_parameters: int
    state_scale: np.ndarray
    input_scale: np.ndarray
    time_scale: float = 1.0
    terminal_constraints: ca.Function | None = None
    interior_constraints: tuple[int, ...] | None = None
    _by_label: dict[int, Mode] = field(init=False, repr=False, compare=False)
    #: Compiled kernels (integrator steps, Jacobians, NLP solvers) built for this system.
    cache: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        labels = [mode.label for mode in self.modes]
        if len(set(labels)) != len(labels):
            raise ValueError(f"mode labels must be unique, got {labels}")
        object.__setattr__(self, "_by_label", {mode.label: mode for mode in self.modes})
        object.__setattr__(self, "cache", {})
        object.__setattr__(self, "state_scale", np.asarray(self.state_scale, dtype=float))
        object.__setattr__(self, "input_scale", np.asarray(self.input_scale, dtype=float))
        if self.state_scale.shape != (self.n_states,) or self.input_scale.shape != (
            self.n_inputs,
        ):
            raise ValueError("state_scale and input_scale must have one entry per state / input")
        if len(self.constraint_names) != self.state_constraints.size1_out(0):
            raise ValueError("one constraint name per state constraint is needed")

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_constraints(self) -> int:
        return len(self.constraint_names)

    @property
    def labels(self) -> tuple[int, ...]:
        return tuple(mode.label for mode in self.modes)

    def mode(self, label: int) -> Mode:
        """The mode with this label."""
        try:
            return self._by_label[int(label)]
        except KeyError:
            raise KeyError(f"the system has no mode {label}; modes are {self.labels}") from None

    def __hash__(self) -> int:  # identity: systems hold compiled functions
        return id(self)

    def __eq__(self, other: object) -> bool:
        return self is other


@dataclass(frozen=True)
class PiecewiseQuadratic:
    """A vector signal, quadratic on each piece: ``u(t) = c0 + c1 s + c2 s^2``.

    ``s = (t - b_k) / (b_{k+1} - b_k)`` on piece k. Zero-order hold (Euler transcription)
    has c1 = c2 = 0; Hermite-Simpson inputs are the quadratic through the node, midpoint
    and node values.

    Attributes:
        breaks: shape (P+1,), non-decreasing absolute times [s].
        coefficients: shape (P, 3, m): (c0, c1, c2) of each piece.
    """

    breaks: np.ndarray
    coefficients: np.ndarray

    def __post_init__(self) -> None:
        breaks = np.asarray(self.breaks, dtype=float).reshape(-1)
        coefficients = np.asarray(self.coefficients, dtype=float)
        if (
            coefficients.ndim != 3
            or coefficients.shape[1] != 3
            or coefficients.shape[0] != breaks.size - 1
        ):
            raise ValueError(
                f"coefficients must have shape (P, 3, m) for P = len(breaks) - 1, "
                f"got {coefficients.shape} for {breaks.size} breaks"
            )
        if breaks.size < 2 or np.any(np.diff(breaks) < 0):
            raise ValueError("breaks must be non-decreasing with at least two entries")
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "coefficients", coefficients)

    @property
    def start(self) -> float:
        return float(self.breaks[0])

    @property
    def end(self) -> float:
        return float(self.breaks[-1])

    @property
    def n_inputs(self) -> int:
        return self.coefficients.shape[2]

    @classmethod
    def constant(cls, value: np.ndarray, start: float, end: float) -> PiecewiseQuadratic:
        """The constant signal ``value`` (m,) on [start, end]."""
        coefficients = np.zeros((1, 3, np.size(value)))
        coefficients[0, 0] = np.asarray(value, dtype=float).reshape(-1)
        return cls(np.array([start, end], dtype=float), coefficients)

    @classmethod
    def zero_order_hold(cls, breaks: np.ndarray, values: np.ndarray) -> PiecewiseQuadratic:
        """Piecewise-constant signal: ``values[k]`` (shape (P, m)) on [breaks[k], breaks[k+1])."""
        values = np.atleast_2d(np.asarray(values, dtype=float))
        coefficients = np.zeros((values.shape[0], 3, values.shape[1]))
        coefficients[:, 0] = values
        return cls(breaks, coefficients)

    @classmethod
    def linear(cls, breaks: np.ndarray, node_values: np.ndarray) -> PiecewiseQuadratic:
        """Piecewise-linear signal through ``node_values`` (shape (P+1, m)) at the breaks."""
        node_values = np.atleast_2d(np.asarray(node_values, dtype=float))
        coefficients = np.zeros((node_values.shape[0] - 1, 3, node_values.shape[1]))
        coefficients[:, 0] = node_values[:-1]
        coefficients[:, 1] = node_values[1:] - node_values[:-1]
        return cls(breaks, coefficients)

    @classmethod
    def hermite_simpson(
        cls, breaks: np.ndarray, node_values: np.ndarray, mid_values: np.ndarray
    ) -> PiecewiseQuadratic:
        """The quadratic through the node (P+1, m), midpoint (P, m) and node values of each
        piece."""
        u0 = np.atleast_2d(np.asarray(node_values, dtype=float))[:-1]
        u1 = np.atleast_2d(np.asarray(node_values, dtype=float))[1:]
        um = np.atleast_2d(np.asarray(mid_values, dtype=float))
        coefficients = np.stack(
            [u0, -3.0 * u0 + 4.0 * um - u1, 2.0 * u0 - 4.0 * um + 2.0 * u1], axis=1
        )
        return cls(breaks, coefficients)

    def _piece(self, t: np.ndarray, side: str) -> np.ndarray:
        inner = self.breaks[1:-1]
        index = np.searchsorted(inner, t, side="right" if side == "right" else "left")
        return np.clip(index, 0, self.coefficients.shape[0] - 1)

    def evaluate(self, times: np.ndarray | float, side: str = "right") -> np.ndarray:
        """Values at ``times`` (k,) -> shape (k, m); ``side`` picks the piece at a break.

        ``side="right"`` gives u(t+) and ``side="left"`` gives u(t-). Times outside
        [start, end] use the first / last piece's polynomial (extrapolation).
        """
        t = np.atleast_1d(np.asarray(times, dtype=float))
        piece = self._piece(t, side)
        lengths = self.breaks[piece + 1] - self.breaks[piece]
        s = np.where(
            lengths > 0, (t - self.breaks[piece]) / np.where(lengths > 0, lengths, 1.0), 0.0
        )
        c = self.coefficients[piece]
        return c[:, 0] + c[:, 1] * s[:, None] + c[:, 2] * (s**2)[:, None]

    def __call__(self, time: float, side: str = "right") -> np.ndarray:
        """Value at one time, shape (m,)."""
        return self.evaluate(time, side)[0]

    def restrict(self, start: float, end: float) -> PiecewiseQuadratic:
        """The same signal on [start, end] (inside [self.start, self.end] up to rounding)."""
        if end < start:
            raise ValueError(f"restrict needs start <= end, got [{start}, {end}]")
        breaks = [start]
        coefficients: list[np.ndarray] = []
        for k in range(self.coefficients.shape[0]):
            lo, hi = self.breaks[k], self.breaks[k + 1]
            # Extend the first and last piece so that rounding at the ends never loses a piece.
            if k == 0:
                lo = min(lo, start)
            if k == self.coefficients.shape[0] - 1:
                hi = max(hi, end)
            a, b = max(lo, start), min(hi, end)
            if b < a or (b == a and (coefficients or end > start)):
                continue
            length = self.breaks[k + 1] - self.breaks[k]
            if length > 0:
                s0 = (a - self.breaks[k]) / length
                s1 = (b - self.breaks[k]) / length
            else:
                s0 = s1 = 0.0
            c0, c1, c2 = self.coefficients[k]
            ds = s1 - s0
            coefficients.append(
                np.stack([c0 + c1 * s0 + c2 * s0**2, (c1 + 2.0 * c2 * s0) * ds, c2 * ds**2])
            )
            breaks.append(b)
            if b >= end:
                break
        if not coefficients:
            return PiecewiseQuadratic.constant(self(start), start, end)
        breaks[-1] = end
        return PiecewiseQuadratic(np.array(breaks), np.array(coefficients))

    def concatenate(self, other: PiecewiseQuadratic) -> PiecewiseQuadratic:
        """This signal followed by ``other`` (which must start where this one ends)."""
        return PiecewiseQuadratic(
            np.concatenate([self.breaks, other.breaks[1:]]),
            np.concatenate([self.coefficients, other.coefficients]),
        )


@dataclass(frozen=True)
class HybridControl:
    """The control input xi = (sigma, s, mu) of section 2.4.

    Attributes:
        modes: the mode sequence sigma, length K.
        boundaries: shape (K+1,): 0 = s_0 <= s_1 <= ... <= s_{K-1} <= s_K = t_f [s]
            (s_1..s_{K-1} are the switch times of Eq. 2.2).
        inputs: one PiecewiseQuadratic per segment, on [s_i, s_{i+1}], full input vectors.
    """

    modes: tuple[int, ...]
    boundaries: np.ndarray
    inputs: tuple[PiecewiseQuadratic, ...]

    def __post_init__(self) -> None:
        modes = tuple(int(q) for q in self.modes)
        boundaries = np.asarray(self.boundaries, dtype=float).reshape(-1)
        if not modes or boundaries.size != len(modes) + 1 or len(self.inputs) != len(modes):
            raise ValueError("a hybrid control needs K modes, K+1 boundaries and K input signals")
        if np.any(np.diff(boundaries) < 0):
            raise ValueError(f"switch times must be non-decreasing (Eq. 2.2), got {boundaries}")
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "boundaries", boundaries)
        object.__setattr__(self, "inputs", tuple(self.inputs))

    @property
    def switch_times(self) -> np.ndarray:
        """s_1..s_N, shape (K-1,) [s]."""
        return self.boundaries[1:-1].copy()

    @property
    def final_time(self) -> float:
        return float(self.boundaries[-1])

    @property
    def durations(self) -> np.ndarray:
        """Mode durations s_{i+1} - s_i, shape (K,) [s]."""
        return np.diff(self.boundaries)

    def segment_at(self, time: float, side: str = "right") -> int:
        """Index of the segment active at ``time`` (+ or - limit at a switch)."""
        inner = self.boundaries[1:-1]
        index = int(np.searchsorted(inner, time, side="right" if side == "right" else "left"))
        return min(max(index, 0), len(self.modes) - 1)

    def mode_at(self, time: float, side: str = "right") -> int:
        return self.modes[self.segment_at(time, side)]

    def input_at(self, time: float, side: str = "right") -> np.ndarray:
        """mu(t+) or mu(t-), shape (m,)."""
        return self.inputs[self.segment_at(time, side)](time, side)

    def with_switch_time(self, index: int, time: float) -> HybridControl:
        """Move boundary ``index`` (1..K-1, i.e. switch s_index) to ``time`` keeping mu(t) (Prop.
        2.1).

        The segment that grows takes over the input of its neighbour on the interval it
        gains, so the input as a function of time is unchanged.
        """
        if not 1 <= index <= len(self.modes) - 1:
            raise ValueError(f"switch index must be in 1..{len(self.modes) - 1}")
        if not self.boundaries[index - 1] <= time <= self.boundaries[index + 1]:
            raise ValueError("a switch cannot move past its neighbours")
        old = self.boundaries[index]
        before, after = self.inputs[index - 1], self.inputs[index]
        if time >= old:
            before = before.concatenate(after.restrict(old, time)) if time > old else before
            after = after.restrict(time, after.end)
        else:
            after = before.restrict(time, old).concatenate(after)
            before = before.restrict(before.start, time)
        boundaries = self.boundaries.copy()
        boundaries[index] = time
        inputs = list(self.inputs)
        inputs[index - 1], inputs[index] = before, after
        return HybridControl(self.modes, boundaries, tuple(inputs))

    def insertion_window(self, time: float, duration: float) -> tuple[float, float]:
        """The interval a mode inserted at ``time`` for ``duration`` occupies (section 2.4).

        (t - lambda/2, t + lambda/2), moved inside [0, t_f] at the ends ([0, lambda] for t = 0,
        [t_f - lambda, t_f] for t = t_f).
        """
        tf = self.final_time
        duration = min(max(duration, 0.0), tf)
        start = min(max(time - 0.5 * duration, 0.0), tf - duration)
        return start, start + duration

    def insert(
        self, mode: int, time: float, duration: float, input_value: np.ndarray
    ) -> HybridControl:
        """rho(lambda): insert ``mode`` with constant input ``input_value`` (m,) (section 2.4).

        Everything outside the insertion window keeps its mode and mu(t); t_f is unchanged.
        """
        start, end = self.insertion_window(time, duration)
        modes, boundaries, inputs = [], [0.0], []
        pieces = [
            (q, self.boundaries[i], min(self.boundaries[i + 1], start), self.inputs[i])
            for i, q in enumerate(self.modes)
        ]
        pieces.append(
            (
                int(mode),
                start,
                end,
                PiecewiseQuadratic.constant(np.asarray(input_value, dtype=float), start, end),
            )
        )
        pieces += [
            (q, max(self.boundaries[i], end), self.boundaries[i + 1], self.inputs[i])
            for i, q in enumerate(self.modes)
        ]
        for q, lo, hi, signal in pieces:
            if hi > lo:  # segments of zero length carry no time
                modes.append(q)
                inputs.append(
                    signal if (lo, hi) == (signal.start, signal.end) else signal.restrict(lo, hi)
                )
                boundaries.append(hi)
        if not modes:  # a control of zero length
            return self
        return HybridControl(tuple(modes), np.array(boundaries), tuple(inputs)).merged()

    def merged(self) -> HybridControl:
        """Neighbouring segments of the same mode joined into one."""
        modes, boundaries, inputs = (
            [self.modes[0]],
            [self.boundaries[0], self.boundaries[1]],
            [self.inputs[0]],
        )
        for i in range(1, len(self.modes)):
            if self.modes[i] == modes[-1]:
                inputs[-1] = inputs[-1].concatenate(self.inputs[i])
                boundaries[-1] = self.boundaries[i + 1]
            else:
                modes.append(self.modes[i])
                inputs.append(self.inputs[i])
                boundaries.append(self.boundaries[i + 1])
        return HybridControl(tuple(modes), np.array(boundaries), tuple(inputs))

    def pruned(self, min_duration: float) -> HybridControl:
        """Segments shorter than ``min_duration`` [s] removed (their time given to a neighbour),
        merged.

        The trajectory changes by O(min_duration); used to drop modes Stage 1 shrank to
        (almost) nothing, as the thesis's (2,3,2) -> (3,2) in case study 2.
        """
        keep = [i for i, d in enumerate(self.durations) if d >= min_duration]
        if not keep:
            keep = [int(np.argmax(self.durations))]
        if len(keep) == len(self.modes):
            return self.merged()
        modes, boundaries, inputs = [], [0.0], []
        for n, i in enumerate(keep):
            lo = 0.0 if n == 0 else self.boundaries[i]
            hi = self.final_time if n == len(keep) - 1 else self.boundaries[keep[n + 1]]
            signal = self.inputs[i]
            # The kept segment absorbs the removed ones after it by extending its own input.
            modes.append(self.modes[i])
            inputs.append(
                signal.restrict(lo, hi) if (lo, hi) != (signal.start, signal.end) else signal
            )
            boundaries.append(hi)
        return HybridControl(tuple(modes), np.array(boundaries), tuple(inputs)).merged()
