"""Policy lookup in a loaded table (what the reach-avoid node serves).

Given many states at once (e.g. every aircraft pair of a tick, each expressed as the
intruder's relative state in the own ship's frame) and the steps to go, return the
recommended manoeuvre of the control, the probability of the table's event, and whether
each state is inside the table's domain -- without a Python loop over the states
(:meth:`PolicyLookup.query`). One state at a time (a service request) goes through
:meth:`PolicyLookup.query_state`, scalar arithmetic on precomputed strides and bounds that
gives bit for bit the answer of the vectorised path, without its per-call array set-up.

Conventions:

* The probability is interpolated the way the kernel represents values, axis by axis
  (table metadata ``axis_integration``): linearly along ``LINEAR`` axes, the nearest
  node along ``CELL`` axes (piecewise constant over the node's cell).
* The manoeuvre is the policy at the nearest node (policies are not interpolated).
* A state outside the domain (or with a non-finite coordinate, or a steps-to-go outside
  ``1..n_steps``; 0 steps to go is allowed and answers the terminal value with no
  manoeuvre) gets ``in_domain``/``valid`` False, probability NaN and manoeuvre -1: the
  caller decides (the table's ``exit_value`` says what the DP assumed out there).
* A stationary (infinite-horizon) table answers every steps-to-go >= 1 with its fixed point.
* The interpolated probability sums the stencil's weighted node values in stencil order
  (lower before upper node, first axis slowest), the same order in both paths.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .kernels import Integration
from .tables import ReachTable


@dataclass(frozen=True)
class PolicyAnswer:
    """Answers for m queried states.

    Attributes:
        maneuver: int8 (m,): control action index, -1 where there is no recommendation.
        action: float64 (m, control_dim): the action's value [SI, e.g. rad/s], NaN where none.
        probability: float64 (m,): the table's value (e.g. collision probability), NaN
            where the state is invalid or outside the domain.
        in_domain: bool (m,): the state lies inside the table's computational domain.
        valid: bool (m,): finite state and a steps-to-go the table covers.
    """

    maneuver: np.ndarray
    action: np.ndarray
    probability: np.ndarray
    in_domain: np.ndarray
    valid: np.ndarray


@dataclass(frozen=True)
class StateAnswer:
    """The answer for one queried state: the fields of :class:`PolicyAnswer` as scalars.

    Attributes:
        maneuver: control action index, -1 where there is no recommendation.
        action: (control_dim,) the action's value [SI, e.g. rad/s], NaN where none.
        probability: the table's value, NaN where the state is invalid or outside the domain.
        in_domain: the state lies inside the table's computational domain.
        valid: finite state and a steps-to-go the table covers.
    """

    maneuver: int
    action: tuple[float, ...]
    probability: float
    in_domain: bool
    valid: bool


# How query_state treats an axis (see Grid.interpolation_stencil).
_DISCRETE, _NEAREST, _LINEAR = 0, 1, 2


@dataclass(frozen=True)
class _AxisPlan:
    """One axis as query_state reads it: node coordinate u = (x - lo) / spacing.

    ``low``/``high`` bound the domain on a bounded axis (the same expressions as
    :meth:`Grid.in_domain`, half-cell margin and tolerance included); a periodic axis
    accepts every finite coordinate (``low``/``high`` infinite).
    """

    kind: int
    lo: float
    spacing: float
    n: int
    stride: int
    periodic: bool
    low: float
    high: float


class PolicyLookup:
    """Fast queries of one table.

    Args:
        table: a loaded :class:`~atm_reach.tables.ReachTable` whose control policy does
            not depend on the adversary's action (control-first or cooperative games).
    """

    def __init__(self, table: ReachTable) -> None:
        self.table = table
        self.grid = table.grid
        shape = self.grid.shape
        if table.control_policy.shape[1:] != shape:
            raise ValueError(
                "this table's control policy depends on the adversary's action (minmax game); "
                "PolicyLookup serves control-first and cooperative tables only"
            )
        default = table.metadata.get("integration", Integration.LINEAR.value)
        schemes = table.metadata.get("axis_integration", [default] * self.grid.ndim)
        self.axis_integration = tuple(Integration(s) for s in schemes)
        self._linear = [s is Integration.LINEAR for s in self.axis_integration]
        self._margin = [0.0 if linear else 0.5 for linear in self._linear]
        self._values = table.values.reshape(table.values.shape[0], -1)
        self._control = table.control_policy.reshape(table.control_policy.shape[0], -1)
        self._adversary = table.adversary_policy
        self._actions = np.asarray(table.control_actions, dtype=float)
        self._plan = self._axis_plan()
        self._action_rows = tuple(tuple(float(v) for v in row) for row in self._actions)
        self._no_action = (math.nan,) * self._actions.shape[1]

    @property
    def actions(self) -> np.ndarray:
        """The control actions' values, shape (n_actions, control_dim) [SI, e.g. rad/s]."""
        return self._actions

    def _axis_plan(self) -> tuple[_AxisPlan, ...]:
        strides = np.cumprod((self.grid.shape[1:] + (1,))[::-1])[::-1]
        plan = []
        for dim, axis in enumerate(self.grid.axes):
            if axis.discrete:
                kind, low, high = _DISCRETE, 0.0, float(axis.n - 1)
            else:
                kind = _LINEAR if self._linear[dim] else _NEAREST
                if axis.periodic:
                    low, high = -math.inf, math.inf
                else:
                    margin = float(np.float64(self._margin[dim]) * axis.spacing)
                    low = axis.lo - margin - 1e-9 * axis.spacing
                    high = axis.hi + margin + 1e-9 * axis.spacing
            plan.append(
                _AxisPlan(
                    kind,
                    axis.lo,
                    axis.spacing,
                    axis.n,
                    int(strides[dim]),
                    axis.periodic,
                    low,
                    high,
                )
            )
        return tuple(plan)

    @property
    def n_steps(self) -> int:
        return self.table.n_steps

    def _slices(
        self, steps_to_go: np.ndarray | int, m: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value slice, policy slice, covered) per query."""
        steps = np.broadcast_to(np.asarray(steps_to_go), (m,))
        integral = np.isfinite(steps) & (np.mod(np.nan_to_num(steps, nan=-1.0), 1.0) == 0)
        steps = np.where(integral, np.nan_to_num(steps, nan=-1.0), -1).astype(np.int64)
        if self.table.stationary:
            covered = steps >= 0
            value_slice = np.minimum(steps, 1)
        else:
            covered = (steps >= 0) & (steps <= self.n_steps)
            value_slice = np.clip(steps, 0, self.n_steps)
        policy_slice = np.clip(value_slice - 1, 0, None)
        return value_slice, policy_slice, covered

    def query(self, states: np.ndarray, steps_to_go: np.ndarray | int) -> PolicyAnswer:
        """Recommended manoeuvre and probability at each state.

        Args:
            states: shape (m, ndim) in the grid's axis order and units (SI).
            steps_to_go: int or (m,) integers.

        Returns:
            A :class:`PolicyAnswer`.
        """
        states = np.asarray(states, dtype=float)
        if states.ndim != 2 or states.shape[1] != self.grid.ndim:
            raise ValueError(f"states must have shape (m, {self.grid.ndim}), got {states.shape}")
        m = states.shape[0]
        value_slice, policy_slice, covered = self._slices(steps_to_go, m)
        finite = np.all(np.isfinite(states), axis=1)
        in_domain = self.grid.in_domain(states, self._margin)
        valid = finite & covered
        usable = valid & in_domain
        probability = np.full(m, np.nan)
        maneuver = np.full(m, -1, dtype=np.int8)
        action = np.full((m, self._actions.shape[1]), np.nan)
        if np.any(usable):
            chosen = states[usable]
            nearest = self.grid.flat_index(self.grid.nearest_index(chosen))
            slices = value_slice[usable]
            index, weight = self.grid.interpolation_stencil(chosen, self._linear)
            interpolated = self._values[slices, index[:, 0]] * weight[:, 0]
            for corner in range(1, index.shape[1]):
                interpolated += self._values[slices, index[:, corner]] * weight[:, corner]
            probability[usable] = interpolated
            decided = slices > 0
            picks = np.full(len(chosen), -1, dtype=np.int8)
            picks[decided] = self._control[policy_slice[usable][decided], nearest[decided]]
            maneuver[usable] = picks
            has_action = usable.copy()
            has_action[usable] = picks >= 0
            action[has_action] = self._actions[maneuver[has_action]]
        return PolicyAnswer(maneuver, action, probability, in_domain, valid)

    def query_state(self, state: Sequence[float], steps_to_go: int | float) -> StateAnswer:
        """Recommended manoeuvre and probability at one state (the answer of :meth:`query` for m =
        1).

        Args:
            state: (ndim,) coordinates in the grid's axis order and units (SI).
            steps_to_go: steps to go, an integer (a float must be integral).

        Returns:
            A :class:`StateAnswer`, equal to row 0 of ``query([state], steps_to_go)``.
        """
        if len(state) != len(self._plan):
            raise ValueError(f"state must have {len(self._plan)} coordinates, got {len(state)}")
        coordinates = [float(x) for x in state]
        if isinstance(steps_to_go, (int, np.integer)):
            steps = int(steps_to_go)
        else:
            steps_float = float(steps_to_go)
            steps = (
                int(steps_float) if math.isfinite(steps_float) and steps_float % 1.0 == 0 else -1
            )
        if self.table.stationary:
            covered, value_slice = steps >= 0, min(steps, 1)
        else:
            covered, value_slice = 0 <= steps <= self.n_steps, min(max(steps, 0), self.n_steps)
        finite = all(math.isfinite(x) for x in coordinates)
        in_domain = finite
        for axis, x in zip(self._plan, coordinates):
            if not in_domain:
                break
            in_domain = axis.low <= x <= axis.high and (axis.kind != _DISCRETE or x == round(x))
        valid = finite and covered
        if not (valid and in_domain):
            return StateAnswer(-1, self._no_action, math.nan, in_domain, valid)
        nearest = 0
        corners = [0]
        weights = [1.0]
        for axis, x in zip(self._plan, coordinates):
            if axis.kind == _DISCRETE:
                node = int(x)
                nearest += node * axis.stride
                corners = [corner + node * axis.stride for corner in corners]
                continue
            u = (x - axis.lo) / axis.spacing
            if axis.periodic:
                u %= axis.n
                if u >= axis.n:
                    u = 0.0
                node = math.floor(u + 0.5) % axis.n
                nearest += node * axis.stride
            else:
                nearest += min(max(math.floor(u + 0.5), 0), axis.n - 1) * axis.stride
                u = min(max(u, 0.0), axis.n - 1.0)
            if axis.kind == _NEAREST:
                node = math.floor(u + 0.5)
                node = node % axis.n if axis.periodic else min(node, axis.n - 1)
                corners = [corner + node * axis.stride for corner in corners]
                continue
            lower = min(math.floor(u), axis.n - 1)
            fraction = u - lower
            upper = (lower + 1) % axis.n if axis.periodic else min(lower + 1, axis.n - 1)
            corners = [corner + lower * axis.stride for corner in corners] + [
                corner + upper * axis.stride for corner in corners
            ]
            weights = [weight * (1.0 - fraction) for weight in weights] + [
                weight * fraction for weight in weights
            ]
        values = self._values
        probability = values.item(value_slice, corners[0]) * weights[0]
        for corner, weight in zip(corners[1:], weights[1:]):
            probability += values.item(value_slice, corner) * weight
        maneuver = -1
        if value_slice > 0:
            maneuver = int(self._control.item(max(value_slice - 1, 0), nearest))
        action = self._action_rows[maneuver] if maneuver >= 0 else self._no_action
        return StateAnswer(maneuver, action, probability, in_domain, valid)

    def adversary_reply(
        self, states: np.ndarray, control_index: np.ndarray, steps_to_go: np.ndarray | int
    ) -> np.ndarray:
        """The table's adversary action (worst case, or the cooperative partner's) at the nearest
        node.

        Args:
            states: (m, ndim); control_index: (m,) the control's action indices.

        Returns:
            int8 (m,), -1 where the table takes no decision or the query is unusable.
        """
        states = np.asarray(states, dtype=float)
        m = states.shape[0]
        value_slice, policy_slice, covered = self._slices(steps_to_go, m)
        usable = (
            covered
            & (value_slice > 0)
            & np.all(np.isfinite(states), axis=1)
            & self.grid.in_domain(states, self._margin)
        )
        control_index = np.broadcast_to(np.asarray(control_index, dtype=np.int64), (m,))
        usable &= (control_index >= 0) & (control_index < len(self._actions))
        reply = np.full(m, -1, dtype=np.int8)
        if np.any(usable):
            nearest = self.grid.nearest_index(states[usable])
            flat = self.grid.flat_index(nearest)
            adversary = (
                self._adversary.reshape(self._adversary.shape[:2] + (-1,))
                if self._adversary.ndim == self.grid.ndim + 2
                else None
            )
            if adversary is None:
                raise ValueError("this table stores an adversary policy, not a reply strategy")
            reply[usable] = adversary[policy_slice[usable], control_index[usable], flat]
        return reply
