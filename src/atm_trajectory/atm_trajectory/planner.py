"""The planning API the trajectory node calls: plan, re-plan warm, check a plan.

``TrajectoryPlanner.plan`` takes the ownship state, the goal, the wind polynomial and
the obstacle ellipsoids (already inflated by their protected radius, see
:func:`obstacles.inflate`), runs Algorithm 2.1 on the A320 model and returns a
:class:`Plan`: mode sequence, switch times, sampled states, cost, status. Passing the
previous plan as ``previous`` warm-starts Stage 1 with its primal and dual solution
(the same mode sequence and solver), which is what makes an online re-plan fast.
``TrajectoryPlanner.check`` re-evaluates an existing plan against new obstacles (and
optionally a new wind) on its dense trajectory.

Everything is SI and ENU (REP 103); the statuses mirror atm_msgs/TrajectoryPlan.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import TypedDict

import casadi as ca
import numpy as np

from .a320 import (
    CONTROL_ALTITUDE,
    CONTROL_HEADING,
    CONTROL_SPEED,
    G0,
    A320Model,
    CostWeights,
    FlightEnvelope,
)
from .algorithm import (
    CONVERGED,
    INFEASIBLE,
    MAX_ITERATIONS,
    MAX_MODES,
    NO_DESCENT,
    STAGE1_FAILED,
    STOPPED,
    AlgorithmResult,
    AlgorithmSettings,
    IterationRecord,
    solve,
)
from .obstacles import EllipsoidObstacle
from .simulate import SimulationSettings, Trajectory, simulate
from .stage1 import Stage1Guess, Stage1Settings, Stage1Solution, transcription
from .stage2 import ArmijoSettings, Stage2Settings, optimality_function
from .wind import WindField


class PlanStatus(IntEnum):
    """Plan status codes (the constants of atm_msgs/TrajectoryPlan)."""

    OK = 0
    INFEASIBLE = 1
    SOLVER_FAILED = 2
    INVALID_INPUT = 3
    PREEMPTED = 4


@dataclass(frozen=True)
class AircraftState:
    """The ownship at the start of the plan (SI, ENU).

    Attributes:
        position: (east, north, altitude) [m].
        airspeed: true airspeed [m/s].
        heading: ENU yaw of the airspeed vector [rad] (0 = east, counter-clockwise).
        mass: [kg].
        flight_path_angle: [rad].
    """

    position: np.ndarray
    airspeed: float
    heading: float
    mass: float
    flight_path_angle: float = 0.0

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=float).reshape(-1)
        if position.size == 2:
            position = np.append(position, 11000.0)
        object.__setattr__(self, "position", position)


@dataclass(frozen=True)
class PlannerSettings:
    """Settings of the A320 planner.

    Attributes:
        vertical: use the 3D model (modes 1, 2, 3) instead of the 2D one (modes 1, 2).
        scheme: Stage-1 transcription, "euler" or "hermite_simpson".
        samples_per_mode: N_s.
        initial_modes: sigma^0 of a cold plan (the thesis starts from (2)).
        max_modes: N-bar.
        theta_tolerance: stop when theta > -tolerance.
        weights: cost weights and units.
        envelope: procedural envelope limits.
        aircraft: ICAO type for OpenAP.
        dense_step: RK4 substep of the dense evaluation [s].
        sample_period: spacing of the plan's sampled states [s].
        stage2: Stage-2 search settings.
        armijo: Armijo settings.
        max_iterations: largest number of insertions.
        solver_iterations: IPOPT's iteration limit per Stage-1 solve (an online planner
            wants a failure quickly rather than a solution late).
        goal_tolerance: a plan whose end is farther from the goal is a local minimum of
            the soft terminal cost, not a plan: it is reported SOLVER_FAILED [m].
    """

    vertical: bool = False
    scheme: str = "euler"
    samples_per_mode: int = 40
    initial_modes: tuple[int, ...] = (CONTROL_HEADING,)
    max_modes: int = 5
    theta_tolerance: float = 1e-3
    weights: CostWeights = field(default_factory=CostWeights)
    envelope: FlightEnvelope = field(default_factory=FlightEnvelope)
    aircraft: str = "A320"
    dense_step: float = 2.0
    sample_period: float = 10.0
    stage2: Stage2Settings = field(default_factory=Stage2Settings)
    armijo: ArmijoSettings = field(default_factory=ArmijoSettings)
    max_iterations: int = 6
    solver_iterations: int = 1000
    goal_tolerance: float = 5000.0

    def algorithm(self) -> AlgorithmSettings:
        return AlgorithmSettings(
            max_modes=self.max_modes,
            theta_tolerance=self.theta_tolerance,
            max_iterations=self.max_iterations,
            stage1=Stage1Settings(
                scheme=self.scheme,
                samples_per_mode=self.samples_per_mode,
                max_iter=self.solver_iterations,
            ),
            stage2=self.stage2,
            armijo=self.armijo,
            simulation=SimulationSettings(max_step=self.dense_step),
        )


@dataclass(frozen=True)
class Plan:
    """A planned trajectory (what atm_msgs/TrajectoryPlan carries, plus the solver state).

    Attributes:
        status: PlanStatus.
        message: human-readable explanation.
        mode_sequence: sigma (1 control speed, 2 control heading, 3 control altitude).
        switch_times: shape (K-1,) [s] after the plan's start.
        final_time: [s] after the start.
        sample_times: shape (k,) [s].
        positions: (east, north, altitude), shape (k, 3) [m].
        headings, airspeeds, masses, flight_path_angles: shape (k,) [rad, m/s, kg, rad].
        cost: J on the dense trajectory.
        cost_terms: {"distance", "mass", "time"}: the three terms of J.
        theta: theta(xi) of the final plan (Eq. 2.30).
        iterations: Algorithm 2.1 history.
        solve_time: wall-clock time of plan() [s].
        algorithm_status: Algorithm 2.1's stopping reason.
        trajectory: the dense trajectory (None if no plan).
        dense_times: node times of the dense trajectory, shape (J+1,) [s].
        dense_positions: (east, north, altitude) on it, shape (J+1, 3) [m].
        initial_state, goal: the request.
        obstacles: the obstacles planned against.
        wind: the wind planned with.
        warm_start: the Stage-1 solution (primal + dual) for a warm re-plan.
        model_key: (vertical, obstacle slots) of the model used.
    """

    status: PlanStatus
    message: str
    mode_sequence: tuple[int, ...] = ()
    switch_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    final_time: float = 0.0
    sample_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    headings: np.ndarray = field(default_factory=lambda: np.zeros(0))
    airspeeds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    masses: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flight_path_angles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cost: float = float("inf")
    cost_terms: dict = field(default_factory=dict)
    theta: float | None = None
    iterations: tuple[IterationRecord, ...] = ()
    solve_time: float = 0.0
    algorithm_status: str = ""
    trajectory: Trajectory | None = field(default=None, repr=False)
    dense_times: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    dense_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    initial_state: AircraftState | None = None
    goal: np.ndarray | None = None
    obstacles: tuple[EllipsoidObstacle, ...] = ()
    wind: WindField | None = None
    warm_start: Stage1Solution | None = field(default=None, repr=False)
    model_key: tuple[bool, int] = (False, 0)

    @property
    def ok(self) -> bool:
        return self.status == PlanStatus.OK


class _Request(TypedDict):
    """What a plan was asked for (the fields of ``Plan`` it fills in)."""

    initial_state: AircraftState
    goal: np.ndarray
    obstacles: tuple[EllipsoidObstacle, ...]
    wind: WindField | None
    model_key: tuple[bool, int]


@dataclass(frozen=True)
class FeasibilityReport:
    """A plan re-checked against (new) obstacles and wind.

    Attributes:
        feasible: no obstacle is entered and the envelope holds on the dense trajectory.
        worst_obstacle_margin: max over obstacles and time of 1 - (z-c)^T M (z-c) (<= 0 clear).
        violations: (obstacle index, identifier, first time inside [s], smallest quadratic form).
        envelope_violation: largest envelope constraint value (<= 0 within the envelope).
        cost: J of the plan under the new data.
        theta: theta(xi) under the new data (None unless requested): clearly negative
            means a cheaper insertion exists.
        final_miss: distance of the end point from the goal [m].
    """

    feasible: bool
    worst_obstacle_margin: float
    violations: tuple[tuple[int, int, float, float], ...]
    envelope_violation: float
    cost: float
    theta: float | None
    final_miss: float


_ALGORITHM_STATUS = {
    CONVERGED: PlanStatus.OK,
    MAX_MODES: PlanStatus.OK,
    MAX_ITERATIONS: PlanStatus.OK,
    NO_DESCENT: PlanStatus.OK,
    STAGE1_FAILED: PlanStatus.SOLVER_FAILED,
    INFEASIBLE: PlanStatus.INFEASIBLE,
    STOPPED: PlanStatus.PREEMPTED,
}


def obstacle_slots(count: int) -> int:
    """Obstacle slots of the model serving ``count`` obstacles (1, 2, 4, 8, ...): few solver
    variants."""
    slots = 1
    while slots < count:
        slots *= 2
    return slots


class TrajectoryPlanner:
    """Plans A320 trajectories with Algorithm 2.1 and keeps compiled solvers between calls."""

    def __init__(self, settings: PlannerSettings = PlannerSettings()) -> None:
        self.settings = settings
        self._models: dict[int, A320Model] = {}

    def model(self, n_obstacles: int) -> A320Model:
        """The (cached) A320 model with enough obstacle slots."""
        slots = obstacle_slots(n_obstacles)
        if slots not in self._models:
            self._models[slots] = A320Model(
                vertical=self.settings.vertical,
                max_obstacles=slots,
                envelope=self.settings.envelope,
                aircraft=self.settings.aircraft,
            )
        return self._models[slots]

    # ------------------------------------------------------------------ validation
    def _invalid(self, initial: AircraftState, goal: np.ndarray, model: A320Model) -> str | None:
        perf = model.performance
        values = np.concatenate(
            [
                initial.position,
                [initial.airspeed, initial.heading, initial.mass, initial.flight_path_angle],
                goal,
            ]
        )
        if not np.all(np.isfinite(values)):
            return "non-finite ownship state or goal"
        if not perf.oew < initial.mass <= perf.mtow:
            return f"mass {initial.mass:.0f} kg outside (OEW {perf.oew:.0f}, MTOW {perf.mtow:.0f}]"
        if initial.airspeed <= 50.0:
            return f"airspeed {initial.airspeed:.1f} m/s is not en-route flight"
        if np.hypot(*(goal[:2] - initial.position[:2])) < 1000.0:
            return "goal within 1 km of the ownship"
        if not self.settings.vertical and abs(initial.flight_path_angle) > 1e-9:
            return "the 2D model needs level flight"
        return None

    # ------------------------------------------------------------------ planning
    def plan(
        self,
        initial: AircraftState,
        goal: Sequence[float] | np.ndarray,
        wind: WindField | None = None,
        obstacles: Sequence[EllipsoidObstacle] = (),
        previous: Plan | None = None,
        initial_modes: tuple[int, ...] | None = None,
        on_iteration: Callable[[IterationRecord], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
        elapsed: float = 0.0,
    ) -> Plan:
        """Plan from ``initial`` to ``goal`` around ``obstacles``.

        Args:
            initial: ownship state.
            goal: (east, north[, altitude]) [m]; the 2D model ignores the altitude.
            wind: steady polynomial wind (None = calm).
            obstacles: ellipsoids, already inflated by their protected radius.
            previous: a plan from this planner; its final mode sequence is warm-started
                with its primal and dual Stage-1 solution (when the solver matches).
            initial_modes: sigma^0 of a cold start (default settings.initial_modes).
            on_iteration: progress callback (one call per Algorithm 2.1 pass).
            should_stop: polled between stages (preemption).
            elapsed: time since the start of ``previous`` at which ``initial`` is taken [s]
                (a receding-horizon re-plan). Then Stage 1 starts from ``previous``'s
                solution moved forward by that time (:meth:`shifted_guess`) with IPOPT's
                cold-start barrier: its warm-start options (tiny mu, tiny pushes) suit a
                problem that changed a little, but from a moved initial state they took
                34-174 iterations where the cold barrier took 18-23 (A320, 60-200 s on).

        Returns:
            The plan; ``status`` says whether it may be flown.
        """
        started = time.perf_counter()
        obstacles = tuple(obstacles)
        model = self.model(len(obstacles))
        goal_position = np.asarray(goal, dtype=float).reshape(-1)
        if goal_position.size == 2:
            goal_position = np.append(goal_position, initial.position[2])
        request = _Request(
            initial_state=initial,
            goal=goal_position,
            obstacles=obstacles,
            wind=wind,
            model_key=(model.vertical, model.max_obstacles),
        )
        reason = self._invalid(initial, goal_position, model)
        if reason is not None:
            return Plan(
                PlanStatus.INVALID_INPUT,
                reason,
                solve_time=time.perf_counter() - started,
                **request,
            )
        x0 = model.state(
            initial.position,
            initial.airspeed,
            initial.heading,
            initial.mass,
            initial.flight_path_angle,
        )
        params = model.parameters(
            goal_position,
            wind,
            obstacles,
            self.settings.weights,
            mass_reference=initial.mass,
            altitude=initial.position[2],
        )
        inside = [
            k
            for k, obstacle in enumerate(obstacles)
            if obstacle.value(initial.position[None])[0] < 1.0
        ]
        if inside:
            return Plan(
                PlanStatus.INFEASIBLE,
                f"the ownship is inside obstacle(s) {inside}",
                solve_time=time.perf_counter() - started,
                **request,
            )
        settings = self.settings.algorithm()
        warm = None
        if (
            previous is not None
            and previous.warm_start is not None
            and previous.model_key == request["model_key"]
            and previous.warm_start.settings == settings.stage1
        ):
            # the NLP's sequence (may hold modes shrunk to zero length)
            modes = previous.warm_start.modes
            warm, guess = previous.warm_start, None
            if elapsed > 0.0:
                warm, shifted = None, self.shifted_guess(previous, elapsed)
                if shifted is not None:
                    modes, guess = shifted
            # the previous plan is flown to its end: start afresh
            if warm is None and guess is None:
                modes = tuple(initial_modes or self.settings.initial_modes)
                guess = self.initial_guess(
                    model, x0, params, goal_position, wind, obstacles, modes
                )
        else:
            modes = tuple(initial_modes or self.settings.initial_modes)
            guess = self.initial_guess(model, x0, params, goal_position, wind, obstacles, modes)
        result = solve(
            model.system,
            x0,
            params,
            modes,
            guess=guess,
            warm_start=warm,
            settings=settings,
            on_iteration=on_iteration,
            should_stop=should_stop,
        )
        return self._plan_from(model, result, params, started, request)

    def shifted_guess(
        self, plan: Plan, elapsed: float
    ) -> tuple[tuple[int, ...], Stage1Guess] | None:
        """``plan``'s Stage-1 solution moved forward by ``elapsed`` seconds (receding horizon).

        The modes flown during ``elapsed`` lose that much duration, front first, and
        modes left without duration are dropped. The states and inputs are the old
        solution's, read at the new node and knot times (each mode's remaining part).

        Args:
            plan: a plan of this planner with a Stage-1 solution.
            elapsed: time flown since the plan's start [s], >= 0.

        Returns:
            (the remaining mode sequence, its guess), or None when ``elapsed`` reaches the
            plan's end.
        """
        warm = plan.warm_start
        if warm is None:
            raise ValueError("the plan has no Stage-1 solution to shift")
        model = self.model(plan.model_key[1])
        old = warm.durations
        if elapsed >= float(np.sum(old)) - 1e-6:
            return None
        # flown part of each mode
        cut = np.clip(elapsed - np.concatenate([[0.0], np.cumsum(old)[:-1]]), 0.0, old)
        new = old - cut
        n_s = warm.settings.samples_per_mode
        fractions = np.arange(0, n_s + 1) / n_s
        knot_fractions = np.arange(warm.settings.knots_per_mode) / n_s
        bounds = np.concatenate([[0.0], np.cumsum(old)])
        # Modes without remaining duration (flown, or shrunk to nothing by Stage 1) are dropped.
        kept = [i for i in range(len(old)) if new[i] > self.settings.algorithm().prune_duration]
        blocks: list[np.ndarray] = []
        inputs: list[np.ndarray] = []
        for i in kept:
            nodes = np.arange(i * n_s, (i + 1) * n_s + 1)
            read = bounds[i] + cut[i] + new[i] * fractions
            block = np.stack(
                [np.interp(read, warm.node_times[nodes], row) for row in warm.states[:, nodes]]
            )
            # modes share their boundary node
            blocks.append(block if not blocks else block[:, 1:])
            active = list(model.system.mode(warm.modes[i]).active_inputs)
            old_knots = bounds[i] + old[i] * knot_fractions
            read_knots = bounds[i] + cut[i] + new[i] * knot_fractions
            inputs.append(
                np.stack([np.interp(read_knots, old_knots, row) for row in warm.inputs[i][active]])
            )
        if not kept:
            return None
        modes = tuple(warm.modes[i] for i in kept)
        return modes, Stage1Guess(
            durations=new[kept], states=np.concatenate(blocks, axis=1), inputs=tuple(inputs)
        )

    def prepare_replan(self, plan: Plan) -> float:
        """Build the warm-start solver of ``plan``'s sequence now (so the next re-plan is fast).

        Returns:
            Time spent building [s].
        """
        if plan.warm_start is None:
            return 0.0
        model = self.model(plan.model_key[1])
        nlp = transcription(model.system, plan.warm_start.modes, self.settings.algorithm().stage1)
        before = nlp.build_time
        nlp.solver(warm=True)
        return nlp.build_time - before

    def _plan_from(
        self,
        model: A320Model,
        result: AlgorithmResult,
        params: np.ndarray,
        started: float,
        request: _Request,
    ) -> Plan:
        status = _ALGORITHM_STATUS.get(result.status, PlanStatus.SOLVER_FAILED)
        if result.trajectory is None:
            return Plan(
                status if status != PlanStatus.OK else PlanStatus.SOLVER_FAILED,
                result.message,
                iterations=result.iterations,
                solve_time=time.perf_counter() - started,
                algorithm_status=result.status,
                **request,
            )
        trajectory = result.trajectory
        # Modes Stage 1 shrank to nothing are not maneuvers (the trajectory is unchanged).
        control = trajectory.control.pruned(self.settings.algorithm().prune_duration)
        times = np.unique(
            np.concatenate(
                [
                    np.arange(0.0, control.final_time, self.settings.sample_period),
                    control.boundaries,
                ]
            )
        )
        states = trajectory.state_at(times)
        index = model.index
        weights = self.settings.weights
        positions = model.position(states, params)
        final = trajectory.final_state
        goal = request["goal"]
        miss = positions[-1] - goal
        if not model.vertical:
            miss = miss[:2]
        terms = {
            "distance": float(weights.distance * np.sum(miss**2) / weights.distance_unit**2),
            "mass": float(
                -weights.mass
                * (final[index["m"]] - request["initial_state"].mass)
                / weights.mass_unit
            ),
            "time": float(weights.time * control.final_time),
        }
        distance_to_goal = float(np.linalg.norm(miss))
        if status == PlanStatus.OK and distance_to_goal > self.settings.goal_tolerance:
            status = PlanStatus.SOLVER_FAILED
            result = replace(
                result,
                message=f"local minimum: the plan ends {distance_to_goal / 1000:.1f} km from "
                f"the goal (tolerance {self.settings.goal_tolerance / 1000:.1f} km)",
            )
        gamma = np.zeros(times.size)
        if model.vertical:  # level modes hold a frozen gamma state: their flight-path angle is 0
            climbing = np.array([control.mode_at(t) == CONTROL_ALTITUDE for t in times])
            gamma[climbing] = states[climbing, index["gamma"]]
        return Plan(
            status=status,
            message=result.message,
            mode_sequence=control.modes,
            switch_times=control.switch_times,
            final_time=control.final_time,
            sample_times=times,
            positions=positions,
            headings=states[:, index["chi"]],
            airspeeds=states[:, index["V"]],
            masses=states[:, index["m"]],
            flight_path_angles=gamma,
            cost=trajectory.cost,
            cost_terms=terms,
            theta=result.theta,
            iterations=result.iterations,
            solve_time=time.perf_counter() - started,
            algorithm_status=result.status,
            trajectory=trajectory,
            dense_times=trajectory.times.copy(),
            dense_positions=model.position(trajectory.states, params),
            warm_start=result.solution,
            **request,
        )

    # ------------------------------------------------------------------ checking
    def check(
        self,
        plan: Plan,
        obstacles: Sequence[EllipsoidObstacle],
        wind: WindField | None = None,
        compute_theta: bool = False,
    ) -> FeasibilityReport:
        """Re-check ``plan`` against new obstacles (and wind) on its dense trajectory.

        The plan's mode sequence, switch times and inputs are re-simulated (RK4, the
        planner's dense step) in the given wind - the aircraft flies the same maneuvers -
        and every obstacle and envelope constraint is evaluated on that trajectory.

        Args:
            plan: a plan of this planner with a trajectory.
            obstacles: the obstacles to check (inflated).
            wind: the new wind (None = the plan's wind).
            compute_theta: also compute theta (Stage 2) under the new data.
        """
        if plan.trajectory is None or plan.initial_state is None or plan.goal is None:
            raise ValueError("the plan has no trajectory to check")
        obstacles = tuple(obstacles)
        model = self.model(len(obstacles))
        initial = plan.initial_state
        x0 = model.state(
            initial.position,
            initial.airspeed,
            initial.heading,
            initial.mass,
            initial.flight_path_angle,
        )
        params = model.parameters(
            plan.goal,
            wind if wind is not None else plan.wind,
            obstacles,
            self.settings.weights,
            mass_reference=initial.mass,
            altitude=initial.position[2],
        )
        trajectory = simulate(
            model.system,
            plan.trajectory.control,
            x0,
            params,
            SimulationSettings(max_step=self.settings.dense_step),
        )
        positions = model.position(trajectory.states, params)
        violations, worst = [], -np.inf
        for k, obstacle in enumerate(obstacles):
            q = obstacle.value(positions)
            worst = max(worst, float(np.max(1.0 - q[1:]))) if q.size > 1 else worst
            inside = np.flatnonzero(q[1:] < 1.0) + 1
            if inside.size:
                violations.append(
                    (k, obstacle.identifier, float(trajectory.times[inside[0]]), float(np.min(q)))
                )
        names = model.system.constraint_names
        envelope_rows = [i for i, name in enumerate(names) if not name.startswith("obstacle")]
        envelope = (
            float(np.max(trajectory.constraints[1:, envelope_rows]))
            if trajectory.constraints.shape[0] > 1
            else -np.inf
        )
        theta = (
            optimality_function(model.system, trajectory, self.settings.stage2).theta
            if compute_theta
            else None
        )
        miss = positions[-1] - np.asarray(plan.goal)
        if not model.vertical:
            miss = miss[:2]
        return FeasibilityReport(
            feasible=not violations and envelope <= 1e-9,
            worst_obstacle_margin=worst,
            violations=tuple(violations),
            envelope_violation=envelope,
            cost=trajectory.cost,
            theta=theta,
            final_miss=float(np.linalg.norm(miss)),
        )

    # ------------------------------------------------------------------ initial guess
    def initial_guess(
        self,
        model: A320Model,
        x0: np.ndarray,
        params: np.ndarray,
        goal: np.ndarray,
        wind: WindField | None,
        obstacles: Sequence[EllipsoidObstacle],
        modes: tuple[int, ...],
    ) -> Stage1Guess:
        """A Stage-1 guess: the straight path to the goal bent around the obstacles.

        The thesis initialises with the straight segment; a path through an obstacle's
        centre has a zero constraint gradient there, so nodes inside an obstacle are
        pushed sideways to 1.1 x its boundary (to the side away from the centre, left on a tie).
        """
        n_s = self.settings.samples_per_mode
        K = len(modes)
        M = K * n_s
        index = model.index
        start = x0[[index["x"], index["y"]]]
        altitude = x0[index["h"]] if model.vertical else params[model.layout.altitude]
        along = goal[:2] - start
        distance = float(np.linalg.norm(along))
        e = along / distance
        normal = np.array([-e[1], e[0]])
        V0, m0 = x0[index["V"]], x0[index["m"]]
        samples = start + np.linspace(0.0, 1.0, 11)[:, None] * along
        tail = float(
            np.mean((wind.velocity(samples) if wind is not None else np.zeros((11, 2))) @ e)
        )
        tf = distance / max(V0 + tail, 50.0)
        fraction = np.linspace(0.0, 1.0, M + 1)
        points = start + fraction[:, None] * along
        offsets = np.zeros(M + 1)
        for obstacle in obstacles:
            shape, centre = obstacle.shape_matrix, obstacle.center
            side = -1.0 if (centre[:2] - start) @ normal > 1e-6 * distance else 1.0
            d = np.concatenate(
                [points - centre[:2], np.full((M + 1, 1), altitude - centre[2])], axis=1
            )
            n3 = np.array([normal[0], normal[1], 0.0])
            a = n3 @ shape @ n3
            b = d @ shape @ n3
            c = np.einsum("ni,ij,nj->n", d, shape, d) - 1.21
            disc = b**2 - a * c
            inside = (c < 0) & (disc > 0)
            root = (-b + side * np.sqrt(np.where(disc > 0, disc, 0.0))) / a
            push = np.where(inside, root, 0.0)
            offsets = np.where(np.abs(push) > np.abs(offsets), push, offsets)
        points = points + offsets[:, None] * normal
        headings = np.arctan2(np.gradient(points[:, 1]), np.gradient(points[:, 0]))
        headings[0] = (
            x0[index["chi"]]
            if abs(np.angle(np.exp(1j * (headings[0] - x0[index["chi"]])))) < 0.5
            else headings[0]
        )
        fuel = 0.7 * tf  # about the A320's cruise fuel flow [kg/s]; only a guess
        rows = {
            "x": points[:, 0],
            "y": points[:, 1],
            "h": np.full(M + 1, altitude),
            "V": np.full(M + 1, V0),
            "chi": np.unwrap(headings),
            "gamma": np.zeros(M + 1),
            "m": m0 - fuel * fraction,
        }
        states = np.stack([rows[name] for name in model.state_names])
        states[:, 0] = x0
        knots = self.settings.algorithm().stage1.knots_per_mode
        drag = self._cruise_drag(model, V0, altitude, m0)
        weight_cl = float(model.lift_coefficient(m0 * G0, V0, altitude))
        inputs = []
        for q in modes:
            mode = model.system.mode(q)
            values = {
                CONTROL_SPEED: [drag],
                CONTROL_HEADING: [0.0],
                CONTROL_ALTITUDE: [drag, weight_cl],
            }[q]
            if len(values) != mode.n_active:
                raise ValueError(f"no initial guess for the inputs of mode {q}")
            inputs.append(np.tile(np.array(values, dtype=float)[:, None], (1, knots)))
        return Stage1Guess(durations=np.full(K, tf / K), states=states, inputs=tuple(inputs))

    @staticmethod
    def _cruise_drag(model: A320Model, V: float, h: float, m: float) -> float:
        cl = model.lift_coefficient(m * G0, V, h)
        return float(ca.evalf(model.drag(cl, V, h)))
