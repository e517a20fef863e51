"""Dynamic programming for stochastic reach-avoid games (thesis chapters 3 and 4).

Every recursion here is one instance of the sum-multiplicative backward recursion

    V_N = terminal,     V_k(x) = r_k(x) + c_k(x) * ext_{a, d} H(x, a, d, V_{k+1})

with ``H`` the expectation of Eq. 3.6 (supplied by a
:class:`~atm_reach.kernels.TransitionOperator`):

* reach-avoid, Eq. 3.7 / Theorem 3.1: ``r = 1_K``, ``c = 1_{K' \\ K}``, ``terminal = 1_K``,
  ``ext = sup_a inf_d`` with the adversary seeing the control (:data:`MAXMIN`);
* minmax, Eq. 3.28 / Theorem 3.2: ``ext = inf_d sup_a`` (:data:`MINMAX`);
* probabilistic safety through the complementary reach problem, Eq. 3.24 / 3.23:
  reach ``X \\ S`` with ``K' = X`` and ``ext = inf_a sup_d`` (:data:`MINMAX_COMPLEMENT`), safety
  ``= 1 -`` that; or directly by Eq. 3.25 / 3.26 (``r = 0``, ``c = 1_S``, ``terminal = 1_S``);
  Lemma 3.4 says the two agree;
* cooperative (Model 2 of section 3.4): both players optimise the same objective
  (:data:`COOPERATIVE_MIN` for a collision probability, :data:`COOPERATIVE_MAX`);
* time-varying stochastic target and safe sets, Theorem 4.1 / Eq. 4.10: ``r_k = p_{K_k}``,
  ``c_k = p_{K'_k \\ K_k}`` (covering functions), ``terminal = p_{K_N}``;
* the infinite horizon of section 4.3: iterate until ``||V_{k+1} - V_k||_inf <= tol``.

The noise-free (deterministic) limit is the same recursion on a kernel with zero noise
(each model takes its noise scales as parameters).

Tables are indexed by *steps to go* ``s = N - k``: ``values[s] = V_{N-s}`` (``values[0]``
is the terminal function), ``control[s - 1]`` is the policy with ``s`` steps to go.
Policy entries are action indices (int8), -1 where no decision is taken (``c_k = 0``:
target reached, safe set left).
"""

from __future__ import annotations

import contextlib
import enum
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .kernels import TransitionOperator


class Order(str, enum.Enum):
    """Who moves first in a step, i.e. the information pattern (section 3.3).

    ``CONTROL_FIRST``: Scenario I, the adversary sees the control's action (Eq. 3.7).
    ``ADVERSARY_FIRST``: Scenario II, the control sees the adversary's action (Eq. 3.28).
    ``JOINT``: both optimise the same objective (cooperative, Model 2).
    """

    CONTROL_FIRST = "control_first"
    ADVERSARY_FIRST = "adversary_first"
    JOINT = "joint"


@dataclass(frozen=True)
class Objective:
    """Directions of the two players and the order of play.

    Attributes:
        control: ``"max"`` or ``"min"``: what player 1 does to the value.
        adversary: ``"max"`` or ``"min"``: what player 2 does to it.
        order: information pattern.
    """

    control: str
    adversary: str
    order: Order = Order.CONTROL_FIRST

    def __post_init__(self) -> None:
        if self.control not in ("max", "min") or self.adversary not in ("max", "min"):
            raise ValueError(
                f"player directions must be 'max' or 'min', got {self.control!r}, "
                f"{self.adversary!r}"
            )
        object.__setattr__(self, "order", Order(self.order))
        if self.order is Order.JOINT and self.control != self.adversary:
            raise ValueError(
                "a cooperative (JOINT) objective needs both players in the same direction"
            )
        if self.order is not Order.JOINT and self.control == self.adversary:
            raise ValueError("players with the same direction cooperate: use Order.JOINT")

    def to_dict(self) -> dict:
        return {"control": self.control, "adversary": self.adversary, "order": self.order.value}

    @classmethod
    def from_dict(cls, data: dict) -> Objective:
        return cls(data["control"], data["adversary"], Order(data["order"]))


#: Eq. 3.7: sup_a inf_d, the adversary sees the control (maxmin reach-avoid).
MAXMIN = Objective("max", "min", Order.CONTROL_FIRST)
#: Eq. 3.28: inf_d sup_a, the control sees the adversary (minmax reach-avoid).
MINMAX = Objective("max", "min", Order.ADVERSARY_FIRST)
#: Eq. 3.24: inf_a sup_d of reaching the unsafe set, the adversary sees the control.
MINMAX_COMPLEMENT = Objective("min", "max", Order.CONTROL_FIRST)
#: Model 2: both players minimise the probability of reaching the unsafe set.
COOPERATIVE_MIN = Objective("min", "min", Order.JOINT)
#: Both players maximise a reach-avoid probability.
COOPERATIVE_MAX = Objective("max", "max", Order.JOINT)


def _extremum(direction: str, values: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """(extreme value, first index attaining it) along ``axis`` (a short action axis).

    Branch-free elementwise passes (``maximum`` and integer arithmetic for the index):
    measured 10x faster than ``argmax`` along a strided axis or masked ``copyto``.
    """
    values = np.moveaxis(values, axis, 0)
    better = np.greater if direction == "max" else np.less
    extreme = np.maximum if direction == "max" else np.minimum
    best = values[0].copy()
    index = np.zeros(best.shape, dtype=np.int8)
    improved = np.empty(best.shape, dtype=bool)
    for i in range(1, values.shape[0]):
        better(values[i], best, out=improved)
        extreme(best, values[i], out=best)
        index += improved.view(np.int8) * (np.int8(i) - index)
    return best, index


def game_step(
    expectations: np.ndarray, objective: Objective
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of the game on ``H`` of shape (nA, nD, *S).

    Returns:
        (value, control, adversary):

        * ``CONTROL_FIRST`` / ``JOINT``: value (*S), control policy (*S), adversary
          strategy (nA, *S) = the adversary's (worst-case or cooperative) reply to each control;
        * ``ADVERSARY_FIRST``: value (*S), control strategy (nD, *S) = the control's reply
          to each adversary action, adversary policy (*S).
    """
    if objective.order is Order.ADVERSARY_FIRST:
        reply_value, control = _extremum(objective.control, expectations, axis=0)
        value, adversary = _extremum(objective.adversary, reply_value, axis=0)
        return value, control, adversary
    reply_value, adversary = _extremum(objective.adversary, expectations, axis=1)
    value, control = _extremum(objective.control, reply_value, axis=0)
    return value, control, adversary


@dataclass
class DPResult:
    """Value functions and policies of a finite-horizon recursion, by steps to go.

    Attributes:
        values: shape (N + 1, *S), float32: ``values[s]`` = value with ``s`` steps to go.
        control: int8 policy, shape (N, *S) (``CONTROL_FIRST``, ``JOINT``) or strategy
            (N, nD, *S) (``ADVERSARY_FIRST``); ``control[s - 1]`` acts with ``s`` to go.
        adversary: int8 strategy (N, nA, *S) or policy (N, *S), same convention.
        objective: the objective solved.
        iterations: number of DP steps taken.
        sup_norm_changes: ``||V_{s} - V_{s-1}||_inf`` for s = 1..N (float64).
        solve_seconds: wall time of the recursion [s].
    """

    values: np.ndarray
    control: np.ndarray
    adversary: np.ndarray
    objective: Objective
    iterations: int
    sup_norm_changes: np.ndarray
    solve_seconds: float
    converged: bool | None = None
    info: dict = field(default_factory=dict)


def _as_schedule(
    array: np.ndarray | float,
    horizon: int,
    shape: tuple[int, ...],
    name: str,
    dtype: npt.DTypeLike,
) -> Callable[[int], np.ndarray]:
    """A function k -> array of ``shape``, from a constant, an array or a (N + 1, ...) stack."""
    array = np.asarray(array)
    if array.ndim == len(shape) + 1:
        if array.shape[0] != horizon + 1:
            raise ValueError(
                f"{name} has {array.shape[0]} time slices, expected N + 1 = {horizon + 1}"
            )
        np.broadcast_shapes(array.shape[1:], shape)
        return lambda k: np.broadcast_to(array[k].astype(dtype, copy=False), shape)
    constant = np.broadcast_to(array.astype(dtype), shape)
    return lambda k: constant


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Limit BLAS to one thread while the DP runs (if threadpoolctl is installed).

    The recursion mixes small dense products with single-threaded sparse products;
    measured here, idle OpenBLAS threads spinning after each product slowed the sparse
    products by 1.7x on 2 cores. Without threadpoolctl this does nothing.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: results are the same, only slower
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def solve(
    operator: TransitionOperator,
    reward: np.ndarray | float,
    continuation: np.ndarray | float,
    terminal: np.ndarray,
    horizon: int,
    objective: Objective,
    dtype: npt.DTypeLike = np.float32,
    progress: Callable[[int], None] | None = None,
    exit_value: float | None = None,
) -> DPResult:
    """The finite-horizon sum-multiplicative recursion (module docstring).

    Args:
        operator: the discretised game.
        reward: ``r_k``: a constant, an array broadcastable to the grid, or a stack of
            shape (N + 1, ...) indexed by time ``k`` (for time-varying covering functions).
        continuation: ``c_k``, same forms; must lie in [0, 1].
        terminal: ``V_N``, broadcastable to the grid.
        horizon: N >= 0 steps.
        objective: players' directions and order.
        dtype: float type of the iteration (the stored values are float32 regardless).
        progress: called with 1 after every step (for a progress bar).
        exit_value: value of leaving the domain (default: the operator's).

    Returns:
        A :class:`DPResult`.
    """
    if horizon < 0:
        raise ValueError(f"horizon must be >= 0, got {horizon}")
    shape = operator.grid.shape
    reward_at = _as_schedule(reward, horizon, shape, "reward", dtype)
    continuation_at = _as_schedule(continuation, horizon, shape, "continuation", dtype)
    started = time.perf_counter()
    value = np.broadcast_to(np.asarray(terminal, dtype=dtype), shape).copy()
    values = np.empty((horizon + 1,) + shape, dtype=np.float32)
    values[0] = value
    control_shape = (
        (horizon,)
        + ((operator.n_disturbance,) if objective.order is Order.ADVERSARY_FIRST else ())
        + shape
    )
    replies = (operator.n_control,) if objective.order is not Order.ADVERSARY_FIRST else ()
    adversary_shape = (horizon,) + replies + shape
    control = np.empty(control_shape, dtype=np.int8)
    adversary = np.empty(adversary_shape, dtype=np.int8)
    changes = np.empty(horizon)
    undecided_at = _as_schedule(
        np.asarray(continuation) <= 0, horizon, shape, "continuation", np.int8
    )
    with single_threaded_blas():
        for steps_to_go in range(1, horizon + 1):
            k = horizon - steps_to_go
            best, chosen_control, chosen_adversary = game_step(
                operator.expectations(value, exit_value), objective
            )
            new_value = best.astype(dtype, copy=False)
            new_value *= continuation_at(k)
            new_value += reward_at(k)
            np.clip(new_value, 0.0, 1.0, out=new_value)
            undecided = undecided_at(k)  # int8 0/1: policies read -1 there
            np.multiply(chosen_control, 1 - undecided, out=control[steps_to_go - 1])
            control[steps_to_go - 1] -= undecided
            np.multiply(chosen_adversary, 1 - undecided, out=adversary[steps_to_go - 1])
            adversary[steps_to_go - 1] -= undecided
            new_value_change = np.subtract(
                new_value, value, dtype=np.float64 if dtype == np.float64 else np.float32
            )
            changes[steps_to_go - 1] = float(max(new_value_change.max(), -new_value_change.min()))
            value = new_value
            values[steps_to_go] = value
            if progress is not None:
                progress(1)
    return DPResult(
        values, control, adversary, objective, horizon, changes, time.perf_counter() - started
    )


def maxmin_reach_avoid(
    operator: TransitionOperator, target: np.ndarray, safe: np.ndarray, horizon: int, **kwargs
) -> DPResult:
    """Maxmin reach-avoid probability and policies, Eq. 3.7 / Theorem 3.1.

    Args:
        target: indicator of K on the grid (bool or {0, 1}).
        safe: indicator of K' (K must be inside K').
    """
    target, safe = _indicators(target, safe)
    return solve(operator, target, safe & ~target, target, horizon, MAXMIN, **kwargs)


def minmax_reach_avoid(
    operator: TransitionOperator, target: np.ndarray, safe: np.ndarray, horizon: int, **kwargs
) -> DPResult:
    """Minmax reach-avoid probability, Eq. 3.28 / Theorem 3.2 (the control sees the adversary)."""
    target, safe = _indicators(target, safe)
    return solve(operator, target, safe & ~target, target, horizon, MINMAX, **kwargs)


def cooperative_reach_avoid(
    operator: TransitionOperator, target: np.ndarray, safe: np.ndarray, horizon: int, **kwargs
) -> DPResult:
    """Maxmax reach-avoid probability (both players maximise, section 3.4 Model 2)."""
    target, safe = _indicators(target, safe)
    return solve(operator, target, safe & ~target, target, horizon, COOPERATIVE_MAX, **kwargs)


def complementary_reach(
    operator: TransitionOperator,
    safe: np.ndarray,
    horizon: int,
    cooperative: bool = False,
    **kwargs,
) -> DPResult:
    """Probability of reaching ``X \\ S`` (e.g. a collision), Eq. 3.24 with K' = X.

    Non-cooperative: ``inf_a sup_d`` with the adversary seeing the control (Model 1); the
    maxmin safety probability is ``1 - values`` (Eq. 3.23). Cooperative: ``inf_a inf_d``
    (Model 2, the maxmax safety is ``1 - values``).
    """
    safe = np.asarray(safe).astype(bool)
    unsafe = ~safe
    objective = COOPERATIVE_MIN if cooperative else MINMAX_COMPLEMENT
    return solve(operator, unsafe, safe, unsafe, horizon, objective, **kwargs)


def safety_direct(
    operator: TransitionOperator, safe: np.ndarray, horizon: int, **kwargs
) -> DPResult:
    """Maxmin safety probability by the direct recursion Eq. 3.25 / 3.26 (``sup_a inf_d 1_S H``).

    An operator's ``exit_value`` is the convention of the complementary reach problem
    (e.g. 0: no collision after leaving the grid); here the exit state is worth
    ``1 - exit_value`` by default, so that Lemma 3.4 holds with the same operator.
    """
    safe = np.asarray(safe).astype(bool)
    kwargs.setdefault("exit_value", 1.0 - operator.exit_value)
    return solve(operator, 0.0, safe, safe, horizon, MAXMIN, **kwargs)


def stochastic_set_reach_avoid(
    operator: TransitionOperator,
    target_cover: np.ndarray,
    safe_cover: np.ndarray,
    horizon: int,
    objective: Objective | None = None,
    **kwargs,
) -> DPResult:
    """Reach-avoid with time-varying stochastic target and safe sets, Theorem 4.1 / Eq. 4.10.

    Args:
        target_cover: ``p_{K_k}(x)``, shape (N + 1, ...) broadcastable to the grid per slice.
        safe_cover: ``p_{K'_k}(x)``, same shape; ``p_{K'_k} >= p_{K_k}`` (K_k inside K'_k).
        objective: defaults to the single-player maximum (a one-action adversary and
            :data:`MAXMIN` reduce to Eq. 4.10).
    """
    target_cover = np.asarray(target_cover, dtype=float)
    safe_cover = np.asarray(safe_cover, dtype=float)
    if np.any(safe_cover < target_cover - 1e-12):
        raise ValueError(
            "the safe set's covering function must dominate the target's (K_k inside K'_k)"
        )
    if target_cover.ndim == 0 or target_cover.shape[0] != horizon + 1:
        raise ValueError(f"covering functions need N + 1 = {horizon + 1} time slices")
    return solve(
        operator,
        target_cover,
        safe_cover - target_cover,
        target_cover[-1],
        horizon,
        objective or MAXMIN,
        **kwargs,
    )


def infinite_horizon(
    operator: TransitionOperator,
    target: np.ndarray,
    safe: np.ndarray,
    objective: Objective = MAXMIN,
    tolerance: float = 1e-8,
    max_iterations: int = 10_000,
    dtype: npt.DTypeLike = np.float64,
    progress: Callable[[int], None] | None = None,
) -> DPResult:
    """Infinite-horizon reach-avoid value by iterating T from ``1_K`` (section 4.3, Eq. 4.20-4.21).

    Stops at the first ``N`` with ``||T^{N}[1_K] - T^{N-1}[1_K]||_inf <= tolerance`` (the
    thesis's criterion); the iterates increase monotonically (Lemma 4.6).

    Returns:
        A :class:`DPResult` with ``values`` of shape (2, *S): the terminal ``1_K`` and the
        converged (stationary) value; ``control``/``adversary`` of the last iteration,
        shape (1, ...); ``iterations``; ``sup_norm_changes`` for every iteration;
        ``converged`` False if ``max_iterations`` ran out first.
    """
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
    target, safe = _indicators(target, safe)
    continuation = (safe & ~target).astype(dtype)
    reward = target.astype(dtype)
    shape = operator.grid.shape
    started = time.perf_counter()
    value = np.broadcast_to(reward, shape).copy()
    changes: list[float] = []
    converged = False
    control = adversary = None
    with single_threaded_blas():
        for _ in range(max_iterations):
            best, chosen_control, chosen_adversary = game_step(
                operator.expectations(value), objective
            )
            new_value = reward + continuation * best
            change = float(np.max(np.abs(new_value - value)))
            changes.append(change)
            value = new_value
            control, adversary = chosen_control, chosen_adversary
            if progress is not None:
                progress(1)
            if change <= tolerance:
                converged = True
                break
    assert control is not None and adversary is not None  # max_iterations >= 1 steps ran
    undecided = np.broadcast_to(continuation <= 0, shape)
    control[..., undecided] = -1
    adversary[..., undecided] = -1
    values = np.stack([np.broadcast_to(reward, shape), value]).astype(np.float32)
    return DPResult(
        values,
        control[None],
        adversary[None],
        objective,
        len(changes),
        np.array(changes),
        time.perf_counter() - started,
        converged=converged,
        info={"stationary_value_float64": value},
    )


def _indicators(target: np.ndarray, safe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    target = np.asarray(target).astype(bool)
    safe = np.asarray(safe).astype(bool)
    if np.any(target & ~safe):
        raise ValueError("the target set K must lie inside the safe set K'")
    return target, safe
