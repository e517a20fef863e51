"""The problems that ship as configurations, and how each becomes a
:class:`~atm_reach.tables.ReachTable`.

=========================  ================================================================= name
problem ========================= =================================================================
``conflict``               section 3.4 Model 1: minmax collision probability (Eq. 3.24)
``conflict-cooperative``   section 3.4 Model 2: minmin collision probability (maxmax safety)
``conflict-deterministic`` the noise-free limit of Model 1 (Fig. 3.4(b))
``conflict-small``         Model 1 on a smaller grid and horizon (tests)
``weather-cs1``            section 4.2 case study 1: reach-avoid on the relative state
``weather-cs2``            section 4.2 case study 2: Theorem 4.1 with covering functions
``example32``              Example 3.2 (two modes, uniform noise, N = 1)
``quadrotor``              section 4.3 target coverage game, infinite horizon
=========================  =================================================================
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import __version__
from .dp import DPResult
from .models import conflict, example32, probe, quadrotor, weather
from .tables import ReachTable

Progress = Callable[[int], None]


@dataclass(frozen=True)
class Problem:
    """A named problem: its default parameters and how to solve them into a table.

    Attributes:
        name: registry key.
        description: one line.
        defaults: the parameter dataclass (thesis values).
        steps: how many DP steps a build takes (for a progress bar; None: unknown).
        build: (parameters, progress) -> table.
        from_dict: parameters from their ``to_dict`` form.
    """

    name: str
    description: str
    defaults: Any
    steps: Callable[[Any], int | None]
    build: Callable[[Any, Progress | None], ReachTable]
    from_dict: Callable[[dict], Any]


def _metadata(result: DPResult, **extra: Any) -> dict[str, Any]:
    data = {
        "objective": result.objective.to_dict(),
        "dp_steps": int(result.iterations),
        "solve_s": round(result.solve_seconds, 4),
        "sup_norm_changes": [float(c) for c in result.sup_norm_changes[-5:]],
        "library_version": __version__,
        "created_unix_s": round(time.time(), 3),
        "indexing": "values[s] and policies[s - 1] have s steps to go",
    }
    data.update(extra)
    return data


def _conflict_table(
    name: str,
) -> Callable[[conflict.ConflictParameters, Progress | None], ReachTable]:
    def build(
        parameters: conflict.ConflictParameters, progress: Progress | None = None
    ) -> ReachTable:
        started = time.perf_counter()
        solution = conflict.solve_conflict(parameters, progress)
        actions = parameters.actions[:, None]
        return ReachTable(
            problem=name,
            grid=solution.grid,
            values=solution.result.values,
            control_policy=solution.result.control,
            adversary_policy=solution.result.adversary,
            control_actions=actions,
            adversary_actions=actions,
            parameters=parameters.to_dict(),
            metadata=_metadata(
                solution.result,
                event="collision probability (reach |x| < Rc within the horizon)",
                integration=parameters.integration,
                exit_value=parameters.exit_value,
                axis_integration=[
                    parameters.integration,
                    parameters.integration,
                    parameters.heading_integration,
                ],
                time_step_s=parameters.time_step,
                stationary=False,
                actions="turn rates [rad/s]: 0 straight, 1 right, 2 left",
                state="intruder relative to the own ship: x1 ahead [m], x2 left [m], x3 heading "
                "[rad]",
                kernel=solution.operator_diagnostics,
                build_s=round(time.perf_counter() - started, 4),
            ),
        )

    return build


def _weather1(
    parameters: weather.CaseStudy1Parameters, progress: Progress | None = None
) -> ReachTable:
    started = time.perf_counter()
    solution = weather.solve_case_study_1(parameters, progress)
    return ReachTable(
        problem="weather-cs1",
        grid=solution.grid,
        values=solution.result.values,
        control_policy=solution.result.control,
        adversary_policy=np.zeros(0, dtype=np.int8),
        control_actions=parameters.aircraft.actions[:, None],
        adversary_actions=np.zeros((1, 1)),
        parameters=parameters.to_dict(),
        metadata=_metadata(
            solution.result,
            event="reach-avoid success probability",
            integration=parameters.integration,
            exit_value=0.0,
            time_step_s=parameters.aircraft.time_step,
            stationary=False,
            actions="turn rates [rad/s]: 0 straight, 1 right, 2 left",
            state="aircraft relative to the cell centre: x1 east [m], x2 north [m], x3 heading "
            "[rad]",
            kernel=solution.operator_diagnostics,
            build_s=round(time.perf_counter() - started, 4),
        ),
    )


def _weather2(
    parameters: weather.CaseStudy2Parameters, progress: Progress | None = None
) -> ReachTable:
    started = time.perf_counter()
    solution = weather.solve_case_study_2(parameters, progress)
    return ReachTable(
        problem="weather-cs2",
        grid=solution.grid,
        values=solution.result.values,
        control_policy=solution.result.control,
        adversary_policy=np.zeros(0, dtype=np.int8),
        control_actions=parameters.aircraft.actions[:, None],
        adversary_actions=np.zeros((1, 1)),
        parameters=parameters.to_dict(),
        metadata=_metadata(
            solution.result,
            event="reach-avoid success probability (Theorem 4.1)",
            integration=parameters.integration,
            exit_value=0.0,
            time_step_s=parameters.aircraft.time_step,
            stationary=False,
            actions="turn rates [rad/s]: 0 straight, 1 right, 2 left",
            state="aircraft: x1 east [m], x2 north [m], x3 heading [rad]",
            time_origin="steps to go s means s steps before the forecast time + N dt",
            forecast_cells=[int(c.cell_id) for c in parameters.cells],
            kernel=solution.operator_diagnostics,
            timings=solution.timings,
            build_s=round(time.perf_counter() - started, 4),
        ),
    )


def _example(
    parameters: example32.Example32Parameters, progress: Progress | None = None
) -> ReachTable:
    started = time.perf_counter()
    grid, result = example32.solve_example(parameters)
    actions = parameters.actions[:, None]
    return ReachTable(
        problem="example32",
        grid=grid,
        values=result.values,
        control_policy=result.control,
        adversary_policy=result.adversary,
        control_actions=actions,
        adversary_actions=actions,
        parameters=parameters.to_dict(),
        metadata=_metadata(
            result,
            event="maxmin reach-avoid probability",
            max_tail_mass_per_step=0.0,
            tail_note="uniform noise: the window covers its whole support, nothing is lumped",
            integration="cell",
            exit_value=0.0,
            stationary=False,
            build_s=round(time.perf_counter() - started, 4),
        ),
    )


def _quadrotor(
    parameters: quadrotor.QuadrotorParameters, progress: Progress | None = None
) -> ReachTable:
    started = time.perf_counter()
    operator, result = quadrotor.solve_quadrotor(parameters, progress=progress)
    return ReachTable(
        problem="quadrotor",
        grid=operator.grid,
        values=result.values,
        control_policy=result.control,
        adversary_policy=result.adversary,
        control_actions=parameters.pitch_actions[:, None],
        adversary_actions=parameters.acceleration_actions[:, None],
        parameters=parameters.to_dict(),
        metadata=_metadata(
            result,
            event="infinite-horizon maxmin reach-avoid probability",
            integration=parameters.integration,
            exit_value=0.0,
            stationary=True,
            converged=bool(result.converged),
            iterations=int(result.iterations),
            actions="pitch [rad] (player 1), ground-vehicle acceleration [m/s^2] (player 2)",
            kernel=operator.diagnostics(),
            build_s=round(time.perf_counter() - started, 4),
        ),
    )


def _probe(name: str) -> Callable[[probe.ProbeParameters, Progress | None], ReachTable]:
    def build(parameters: probe.ProbeParameters, progress: Progress | None = None) -> ReachTable:
        started = time.perf_counter()
        solution = probe.solve_probe(parameters, progress)
        unsafe = (
            np.hypot(solution.grid.points(0)[:, None], solution.grid.points(1)[None, :])
            < parameters.protected_radius
        )
        terminal = np.broadcast_to(unsafe[:, :, None], solution.grid.shape).astype(np.float32)
        slices = solution.slices
        return ReachTable(
            problem=name,
            grid=solution.grid,
            values=np.stack([terminal, solution.values]),
            control_policy=np.zeros(0, dtype=np.int8),
            adversary_policy=np.zeros(0, dtype=np.int8),
            control_actions=np.asarray(parameters.heading_changes)[:, None],
            adversary_actions=np.zeros((1, 1)),
            parameters=parameters.to_dict(),
            metadata={
                "event": "collision probability (|p| < Rc within the horizon, both keeping their "
                "velocities)",
                "state": "u: distance to go to the closest approach [m], w: signed miss distance "
                "[m], "
                "c: closing speed [m/s]",
                "actions": "heading changes of the own ship [rad], evaluated at query time (Q(x, "
                "a) = V(T_a x))",
                "indexing": "values[0]: the unsafe set; values[1]: the probability over the "
                "horizon",
                "axis_integration": ["linear", "cell", "linear"],
                "exit_value": 0.0,
                "stationary": False,
                "time_step_s": min(s["time_step"] for s in slices),
                "horizon_s": [
                    min(s["steps"] * s["time_step"] for s in slices),
                    max(s["steps"] * s["time_step"] for s in slices),
                ],
                "dp_steps": int(sum(s["steps"] for s in slices)),
                "max_tail_mass_per_step": max(s["max_tail_mass_per_step"] for s in slices),
                "kernel_s": round(sum(s["kernel_s"] for s in slices), 3),
                "solve_s": round(solution.solve_seconds, 3),
                "library_version": __version__,
                "created_unix_s": round(time.time(), 3),
                "build_s": round(time.perf_counter() - started, 4),
            },
        )

    return build


def _probe_slices(parameters: probe.ProbeParameters) -> int:
    return probe.probe_grid(parameters).shape[2]


def _conflict_from_dict(data: dict) -> conflict.ConflictParameters:
    return conflict.ConflictParameters.from_dict(data)


def _plain_from_dict(cls: type) -> Callable[[dict], Any]:
    def make(data: dict) -> Any:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    return make


_BASE = conflict.ConflictParameters.thesis()

PROBLEMS: dict[str, Problem] = {
    "conflict": Problem(
        "conflict",
        "pairwise conflict, Model 1 (non-cooperative), section 3.4",
        _BASE,
        lambda p: p.horizon_steps,
        _conflict_table("conflict"),
        _conflict_from_dict,
    ),
    "conflict-cooperative": Problem(
        "conflict-cooperative",
        "pairwise conflict, Model 2 (cooperative)",
        replace(_BASE, cooperative=True),
        lambda p: p.horizon_steps,
        _conflict_table("conflict-cooperative"),
        _conflict_from_dict,
    ),
    "conflict-deterministic": Problem(
        "conflict-deterministic",
        "pairwise conflict, noise-free limit of Model 1",
        _BASE.deterministic(),
        lambda p: p.horizon_steps,
        _conflict_table("conflict-deterministic"),
        _conflict_from_dict,
    ),
    "conflict-small": Problem(
        "conflict-small",
        "pairwise conflict, Model 1, reduced grid and horizon (tests)",
        _BASE.small(),
        lambda p: p.horizon_steps,
        _conflict_table("conflict-small"),
        _conflict_from_dict,
    ),
    "probe": Problem(
        "probe",
        "en-route conflict probe: jets 250-520 kt, 5 nmi, 5 min, both keeping their velocities",
        probe.ProbeParameters(),
        _probe_slices,
        _probe("probe"),
        _plain_from_dict(probe.ProbeParameters),
    ),
    "probe-thesis": Problem(
        "probe-thesis",
        "the conflict probe at the thesis's 5 km radius, speeds 100-520 kt",
        probe.ProbeParameters.thesis_radius(),
        _probe_slices,
        _probe("probe-thesis"),
        _plain_from_dict(probe.ProbeParameters),
    ),
    "weather-cs1": Problem(
        "weather-cs1",
        "weather avoidance, case study 1 (augmented relative state)",
        weather.CaseStudy1Parameters(),
        lambda p: p.horizon_steps,
        _weather1,
        weather.CaseStudy1Parameters.from_dict,
    ),
    "weather-cs2": Problem(
        "weather-cs2",
        "weather avoidance, case study 2 (covering functions, Theorem 4.1)",
        weather.CaseStudy2Parameters(),
        lambda p: p.horizon_steps,
        _weather2,
        weather.CaseStudy2Parameters.from_dict,
    ),
    "example32": Problem(
        "example32",
        "Example 3.2 (two modes, uniform noise, N = 1)",
        example32.Example32Parameters(),
        lambda p: p.horizon_steps,
        _example,
        _plain_from_dict(example32.Example32Parameters),
    ),
    "quadrotor": Problem(
        "quadrotor",
        "quadrotor target coverage, infinite horizon, section 4.3",
        quadrotor.QuadrotorParameters(),
        lambda p: None,
        _quadrotor,
        _plain_from_dict(quadrotor.QuadrotorParameters),
    ),
}


def parameters_with(problem: Problem, overrides: dict[str, Any], base: Any = None) -> Any:
    """``base`` (default: the problem's defaults) with ``overrides`` applied (dotted keys reach
    nested fields)."""
    data = (problem.defaults if base is None else base).to_dict()
    for key, value in overrides.items():
        target = data
        parts = key.split(".")
        for part in parts[:-1]:
            if not isinstance(target.get(part), dict):
                raise KeyError(f"{problem.name} has no parameter group {part!r}")
            target = target[part]
        if parts[-1] not in target:
            raise KeyError(
                f"{problem.name} has no parameter {key!r} (known: {', '.join(sorted(data))})"
            )
        target[parts[-1]] = value
    return problem.from_dict(data)


def build_table(
    name: str, overrides: dict[str, Any] | None = None, progress: Progress | None = None
) -> ReachTable:
    """Solve a registered problem (with parameter overrides) into a table."""
    if name not in PROBLEMS:
        raise KeyError(f"unknown problem {name!r}; known: {', '.join(PROBLEMS)}")
    problem = PROBLEMS[name]
    parameters = parameters_with(problem, overrides or {}) if overrides else problem.defaults
    return problem.build(parameters, progress)
