"""Algorithm 2.1: alternate Stage 1 (fixed sequence) and Stage 2 (mode insertion).

Step 0 solves Stage 1 for the initial sequence. Each iteration then computes theta(xi)
(Eq. 2.30); if theta > -tolerance, or the sequence already has the maximum number of
modes, it stops. Otherwise it inserts the minimising eta with the Armijo duration of
Eq. 2.39 and solves Stage 1 for the new sequence starting from rho(lambda).

Two practical additions, both reported in the result:

* Feasibility on the dense trajectory. Stage 1 enforces the constraints on its
  transcription grid; the plan is judged on the dense RK4 re-simulation of its inputs.
  When that violates a constraint, the constraint is backed off in the NLP
  (h_j + b_j <= 0, b_j grown by the violation) and Stage 1 is re-solved warm, up to
  ``backoff_rounds`` times.
* Zero-length modes. Stage 1 may shrink a mode to nothing (the thesis's (2,3,2) becoming
  (3,2)). The NLP keeps the mode (so a re-plan warm-starts the same solver and the mode
  can grow back); the limit on the number of modes and the reported sequence count only
  modes longer than ``prune_duration``. With ``resolve_pruned`` the shorter sequence is
  solved again instead (a cold NLP: 100+ IPOPT iterations on the 3D model).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from .simulate import SimulationSettings, Trajectory, simulate
from .stage1 import Stage1Guess, Stage1Settings, Stage1Solution, transcription
from .stage2 import (
    ArmijoResult,
    ArmijoSettings,
    Insertion,
    Stage2Result,
    Stage2Settings,
    armijo_insertion,
    optimality_function,
)
from .switched import HybridControl, SwitchedSystem

CONVERGED = "converged"
MAX_MODES = "max_modes"
MAX_ITERATIONS = "max_iterations"
NO_DESCENT = "no_descent"
STAGE1_FAILED = "stage1_failed"
INFEASIBLE = "infeasible"
STOPPED = "stopped"

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AlgorithmSettings:
    """Settings of Algorithm 2.1.

    Attributes:
        max_modes: N-bar, the largest number of modes in a sequence.
        theta_tolerance: stop when theta(xi) > -theta_tolerance.
        max_iterations: largest number of insertions.
        prune_duration: modes shorter than this do not count as maneuvers [s].
        resolve_pruned: re-solve Stage 1 for the sequence without them.
        backoff_rounds: re-solves of Stage 1 that tighten violated constraints.
        backoff_margin: a violated constraint is backed off by (1 + margin) x its violation
            plus ``backoff_floor``.
        backoff_floor: absolute part of each back-off step (normalised units).
        feasibility_tolerance: zeta <= this counts as feasible (normalised units).
        final_time_bounds: bounds on t_f [s].
        duration_bounds: bounds on each mode duration [s].
        stage1, stage2, armijo, simulation: settings of the parts.
    """

    max_modes: int = 5
    theta_tolerance: float = 1e-3
    max_iterations: int = 6
    prune_duration: float = 0.5
    resolve_pruned: bool = False
    backoff_rounds: int = 6
    backoff_margin: float = 1.0
    backoff_floor: float = 1e-5
    feasibility_tolerance: float = 0.0
    final_time_bounds: tuple[float, float] = (0.0, np.inf)
    duration_bounds: tuple[float, float] = (0.0, np.inf)
    stage1: Stage1Settings = field(default_factory=Stage1Settings)
    stage2: Stage2Settings = field(default_factory=Stage2Settings)
    armijo: ArmijoSettings = field(default_factory=ArmijoSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)


@dataclass(frozen=True)
class IterationRecord:
    """One pass of Algorithm 2.1.

    Attributes:
        iteration: j (1 = after Step 0).
        modes: sigma^j.
        switch_times: s^j, shape (K-1,) [s].
        final_time: t_f [s].
        cost: J(xi^j) on the dense trajectory.
        nlp_cost: J of Stage 1's transcription.
        zeta: zeta(xi^j).
        theta: theta(xi^j) (None if Stage 2 was not run).
        insertion: the insertion chosen in Step 2.a (None if none).
        armijo_step: lambda of Step 2.b [s] (0 if none).
        stage1_time, stage2_time: wall-clock times [s] (Stage 1 includes back-off re-solves).
        stage1_status: IPOPT's status of the last Stage-1 solve.
        backoff_rounds: Stage-1 re-solves for dense feasibility.
        stage1_iterations: IPOPT iterations of the first Stage-1 solve of this sequence.
        warm_started: that solve started from a previous primal-dual solution.
    """

    iteration: int
    modes: tuple[int, ...]
    switch_times: np.ndarray
    final_time: float
    cost: float
    nlp_cost: float
    zeta: float
    theta: float | None
    insertion: Insertion | None
    armijo_step: float
    stage1_time: float
    stage2_time: float
    stage1_status: str
    backoff_rounds: int
    stage1_iterations: int = -1
    warm_started: bool = False


@dataclass(frozen=True)
class AlgorithmResult:
    """The outcome of Algorithm 2.1.

    Attributes:
        status: one of converged, max_modes, max_iterations, no_descent, stage1_failed,
            infeasible, stopped.
        message: human-readable explanation.
        control: the final xi.
        trajectory: its dense trajectory (cost, constraints).
        solution: the Stage-1 solution behind ``control`` (warm start of a re-plan).
        iterations: one record per pass.
        theta: theta of the final xi (None if not computed).
        total_time: wall-clock time [s].
    """

    status: str
    message: str
    control: HybridControl | None
    trajectory: Trajectory | None
    solution: Stage1Solution | None
    iterations: tuple[IterationRecord, ...]
    theta: float | None
    total_time: float

    @property
    def cost(self) -> float:
        return self.trajectory.cost if self.trajectory is not None else np.inf

    @property
    def feasible(self) -> bool:
        return self.trajectory is not None and self.status not in (INFEASIBLE, STAGE1_FAILED)


def interval_violations(trajectory: Trajectory, node_times: np.ndarray) -> np.ndarray:
    """Largest dense constraint value in each transcription interval, shape (N_c, K N_s).

    Dense node j (j >= 1) at time t in (t_k, t_k+1] belongs to interval k, whose end node and
    interior points carry the NLP's constraints.
    """
    intervals = node_times.size - 1
    index = np.clip(
        np.searchsorted(node_times, trajectory.times[1:], side="left") - 1, 0, intervals - 1
    )
    worst = np.full((trajectory.constraints.shape[1], intervals), -np.inf)
    np.maximum.at(worst.T, index, trajectory.constraints[1:])
    return worst


@dataclass(frozen=True)
class Stage1Outcome:
    """Stage 1 made feasible on the dense trajectory.

    Attributes:
        solution: the last Stage-1 solution.
        trajectory: its dense trajectory.
        rounds: back-off re-solves.
        time: wall-clock time [s].
        first_iterations: IPOPT iterations of the first solve.
        warm_started: the first solve started from a previous primal-dual solution.
    """

    solution: Stage1Solution
    trajectory: Trajectory
    rounds: int
    time: float
    first_iterations: int
    warm_started: bool

    def feasible(self, tolerance: float) -> bool:
        return self.solution.success and self.trajectory.zeta <= tolerance


def solve_stage1_feasible(
    system: SwitchedSystem,
    modes: tuple[int, ...],
    initial_state: np.ndarray,
    parameters: np.ndarray,
    settings: AlgorithmSettings,
    guess: Stage1Guess | None = None,
    warm_start: Stage1Solution | None = None,
) -> Stage1Outcome:
    """Stage 1 with local constraint back-off until the dense trajectory is feasible.

    Where the dense trajectory violates constraint j in interval k (or its neighbours), the
    NLP constraint there is tightened, h_j + b_jk <= 0, b_jk growing by (1 + margin) x the
    violation + floor, and Stage 1 is re-solved warm.
    """
    started = time.perf_counter()
    nlp = transcription(system, modes, settings.stage1)
    backoff = warm_start.backoff.copy() if warm_start is not None else None
    solution = nlp.solve(
        initial_state,
        parameters,
        guess=guess,
        warm_start=warm_start,
        backoff=backoff,
        final_time_bounds=settings.final_time_bounds,
        duration_bounds=settings.duration_bounds,
    )
    first_iterations = solution.iterations
    trajectory = simulate(
        system, solution.control(), initial_state, parameters, settings.simulation
    )
    backoff = solution.backoff.copy()
    rounds = 0
    while solution.success and rounds < settings.backoff_rounds:
        worst = interval_violations(trajectory, solution.node_times)
        violated = worst > settings.feasibility_tolerance
        if not np.any(violated):
            break
        excess = np.where(
            violated, (1.0 + settings.backoff_margin) * worst + settings.backoff_floor, 0.0
        )
        # Spread to the neighbouring intervals: the next solution tends to move the violation
        # there.
        spread = excess.copy()
        spread[:, 1:] = np.maximum(spread[:, 1:], excess[:, :-1])
        spread[:, :-1] = np.maximum(spread[:, :-1], excess[:, 1:])
        backoff = backoff + spread
        _log.debug(
            "back-off round %d: %s",
            rounds + 1,
            {
                system.constraint_names[i]: round(float(worst[i].max()), 6)
                for i in np.flatnonzero(violated.any(axis=1))
            },
        )
        solution = nlp.solve(
            initial_state,
            parameters,
            warm_start=solution,
            backoff=backoff,
            final_time_bounds=settings.final_time_bounds,
            duration_bounds=settings.duration_bounds,
        )
        trajectory = simulate(
            system, solution.control(), initial_state, parameters, settings.simulation
        )
        rounds += 1
    return Stage1Outcome(
        solution,
        trajectory,
        rounds,
        time.perf_counter() - started,
        first_iterations,
        warm_start is not None,
    )


def _stage1_seeds(
    system: SwitchedSystem,
    trajectory: Trajectory,
    insertion: Insertion,
    armijo: ArmijoResult,
    initial_state: np.ndarray,
    parameters: np.ndarray,
    settings: AlgorithmSettings,
) -> list[Trajectory]:
    """Starting trajectories for Stage 1 after an insertion (Step 2.c), best first.

    The Armijo duration is often a fraction of a second (t_f is fixed in Eq. 2.39, so a
    longer speed-up overshoots the goal); IPOPT started there can stop with the new mode
    still at its zero-duration bound. Stage 1 therefore starts first from rho(lambda') with
    the longest trial duration lambda' that kept the constraints (zeta <= 0), then from
    rho(lambda) itself. Either way the result is accepted only if it improves on
    J(rho(lambda)), so Algorithm 2.1's descent is kept.
    """
    seeds = []
    feasible = [
        step
        for step, _, zeta in armijo.trials
        if zeta <= settings.armijo.feasibility_tolerance and step > armijo.step
    ]
    if feasible:
        control = trajectory.control.insert(
            insertion.mode, insertion.time, max(feasible), insertion.input
        )
        seeds.append(simulate(system, control, initial_state, parameters, settings.simulation))
    assert armijo.trajectory is not None  # an accepted insertion has its trajectory
    seeds.append(armijo.trajectory)
    return seeds


def _record(
    iteration: int,
    outcome: Stage1Outcome,
    stage2: Stage2Result | None,
    insertion: Insertion | None,
    step: float,
) -> IterationRecord:
    trajectory, solution = outcome.trajectory, outcome.solution
    control = trajectory.control
    return IterationRecord(
        iteration=iteration,
        modes=control.modes,
        switch_times=control.switch_times,
        final_time=control.final_time,
        cost=trajectory.cost,
        nlp_cost=solution.nlp_cost,
        zeta=trajectory.zeta,
        theta=None if stage2 is None else stage2.theta,
        insertion=insertion,
        armijo_step=step,
        stage1_time=outcome.time,
        stage2_time=0.0 if stage2 is None else stage2.solve_time,
        stage1_status=solution.status,
        backoff_rounds=outcome.rounds,
        stage1_iterations=outcome.first_iterations,
        warm_started=outcome.warm_started,
    )


def solve(
    system: SwitchedSystem,
    initial_state: np.ndarray,
    parameters: np.ndarray,
    modes: tuple[int, ...],
    guess: Stage1Guess | None = None,
    warm_start: Stage1Solution | None = None,
    settings: AlgorithmSettings = AlgorithmSettings(),
    on_iteration: Callable[[IterationRecord], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> AlgorithmResult:
    """Run Algorithm 2.1 from the sequence ``modes``.

    Args:
        system: the switched system.
        initial_state: x(0), shape (n,).
        parameters: p, shape (n_p,).
        modes: sigma^0.
        guess: Stage-1 initial guess for sigma^0 (cold start).
        warm_start: a previous Stage-1 solution for the same sequence and settings (its
            primal and dual start IPOPT); takes precedence over ``guess``.
        settings: algorithm settings.
        on_iteration: called with each record (progress feedback).
        should_stop: polled between stages; True stops with status "stopped".

    Returns:
        The final hybrid control, its trajectory and the iteration history.
    """
    started = time.perf_counter()
    x0 = np.asarray(initial_state, dtype=float)
    records: list[IterationRecord] = []
    tolerance = settings.feasibility_tolerance

    def finish(
        status: str, message: str, outcome: Stage1Outcome | None, theta: float | None
    ) -> AlgorithmResult:
        trajectory = None if outcome is None else outcome.trajectory
        return AlgorithmResult(
            status=status,
            message=message,
            control=None if trajectory is None else trajectory.control,
            trajectory=trajectory,
            solution=None if outcome is None else outcome.solution,
            iterations=tuple(records),
            theta=theta,
            total_time=time.perf_counter() - started,
        )

    def report(record: IterationRecord) -> None:
        records.append(record)
        if on_iteration is not None:
            on_iteration(record)

    def stage1(
        sequence: tuple[int, ...],
        guess: Stage1Guess | None = None,
        warm: Stage1Solution | None = None,
    ) -> Stage1Outcome:
        outcome = solve_stage1_feasible(
            system, sequence, x0, parameters, settings, guess=guess, warm_start=warm
        )
        pruned = outcome.trajectory.control.pruned(settings.prune_duration)
        if (
            settings.resolve_pruned
            and outcome.solution.success
            and len(pruned.modes) < len(sequence)
        ):
            short = simulate(system, pruned, x0, parameters, settings.simulation)
            guess_short = transcription(
                system, pruned.modes, settings.stage1
            ).guess_from_trajectory(short)
            shorter = solve_stage1_feasible(
                system, pruned.modes, x0, parameters, settings, guess=guess_short
            )
            if shorter.feasible(tolerance):
                return replace(
                    shorter,
                    rounds=outcome.rounds + shorter.rounds,
                    time=outcome.time + shorter.time,
                )
        return outcome

    if warm_start is None and guess is None:
        raise ValueError(
            "Algorithm 2.1 needs a Stage-1 guess or a warm start for the initial sequence"
        )
    current = stage1(tuple(modes), guess=guess, warm=warm_start)
    if not current.solution.success:
        report(_record(1, current, None, None, 0.0))
        return finish(
            STAGE1_FAILED,
            f"Stage 1 failed on {tuple(modes)}: {current.solution.status}",
            None,
            None,
        )
    if current.trajectory.zeta > tolerance:
        report(_record(1, current, None, None, 0.0))
        return finish(
            INFEASIBLE,
            f"no feasible trajectory for {tuple(modes)} (zeta = {current.trajectory.zeta:.3g})",
            None,
            None,
        )
    theta = None
    for iteration in range(1, settings.max_iterations + 2):
        if should_stop is not None and should_stop():
            report(_record(iteration, current, None, None, 0.0))
            return finish(STOPPED, "stopped on request", current, theta)
        trajectory = current.trajectory
        stage2 = optimality_function(system, trajectory, settings.stage2)
        theta = stage2.theta
        done = None
        if theta > -settings.theta_tolerance:
            done = (CONVERGED, f"theta = {theta:.3g} > -{settings.theta_tolerance:g}")
        elif len(trajectory.control.pruned(settings.prune_duration).modes) >= settings.max_modes:
            done = (MAX_MODES, f"{settings.max_modes} modes reached (theta = {theta:.3g})")
        elif iteration > settings.max_iterations:
            done = (
                MAX_ITERATIONS,
                f"{settings.max_iterations} insertions done (theta = {theta:.3g})",
            )
        if done is not None:
            report(_record(iteration, current, stage2, None, 0.0))
            return finish(done[0], done[1], current, theta)
        armijo, chosen = None, None
        for candidate in stage2.candidates:
            if candidate.theta > -settings.theta_tolerance:
                break
            attempt = armijo_insertion(
                system, trajectory, candidate, x0, settings.armijo, settings.simulation
            )
            if attempt.control is not None:
                armijo, chosen = attempt, candidate
                break
        report(_record(iteration, current, stage2, chosen, 0.0 if armijo is None else armijo.step))
        if armijo is None:
            return finish(
                NO_DESCENT,
                f"no insertion passed the Armijo test (theta = {theta:.3g})",
                current,
                theta,
            )
        if should_stop is not None and should_stop():
            return finish(STOPPED, "stopped on request", current, theta)
        # An accepted insertion (control set) has its trajectory and candidate.
        assert armijo.control is not None and armijo.trajectory is not None
        assert chosen is not None
        improved, last, spent = None, None, 0.0
        for seed in _stage1_seeds(system, trajectory, chosen, armijo, x0, parameters, settings):
            nlp = transcription(system, seed.control.modes, settings.stage1)
            last = stage1(seed.control.modes, guess=nlp.guess_from_trajectory(seed))
            spent += last.time
            if last.feasible(
                tolerance
            ) and last.trajectory.cost <= armijo.trajectory.cost + 1e-9 * abs(
                armijo.trajectory.cost
            ):
                improved = replace(last, time=spent)
                break
        if improved is None:
            assert last is not None  # there is at least one seed
            return finish(
                NO_DESCENT,
                f"Stage 1 on {armijo.control.modes} did not improve on the Armijo point "
                f"({last.solution.status}); keeping {trajectory.control.modes}",
                current,
                theta,
            )
        current = improved
    return finish(MAX_ITERATIONS, "iteration limit", current, theta)
