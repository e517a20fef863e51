"""Stage 1: which runway configuration the wind allows, and when to switch (thesis Eq. 5.2).

A runway designator gives the landing direction in tens of compass degrees (22L: 220
deg). For a wind vector w (ENU, where the air goes) and the landing direction u, the
tailwind is w . u (positive from behind) and the crosswind w . n with n the unit vector
90 deg to the right of u. The forecast wind is Gaussian around the forecast mean with
standard deviation ``forecast_std`` per ENU component, independent (the
``atm_common.wind.WindModel`` forecast error); because u and n are orthonormal, tailwind and
crosswind are then independent Gaussians with that same standard deviation, and

    p_tw = P(tailwind <= 8 kt)  = Phi((8 kt - mean_tw) / std),
    p_cw = P(|crosswind| <= 20 kt) = Phi((20 kt - mean_cw) / std) - Phi((-20 kt - mean_cw) / std).

A configuration (set of runways) is feasible at time t when every runway has
p_cw >= lambda_w and p_tw >= lambda_w (Eq. 5.2). lambda, the first time the initial
configuration is infeasible, is found on the forecast grid and refined by bisection to
a second; the switch window is [lambda - delta_w, lambda + delta_w] (section 5.3), with
lambda rounded to the switch-time grid (whole minutes) so that the candidate switch
times are clock minutes, and clipped to the planning horizon. The next configuration is
a candidate that stays feasible on the grid from the window's start to the horizon's
end (section 5.3: sigma_1 satisfies Eq. 5.2 on [t_s, t_f]); among several, the one with
most runways (traffic demand), then the first listed.

Choices the thesis leaves open: lambda_w is not given; the default 0.5 puts lambda where
the forecast mean reaches a limit, the reading of section 5.4 ("infeasible due to large
tailwind at approximately hour 21.00"), and leaves the uncertainty to the +-delta_w
window. Designator headings are used as true courses (magnetic variation ignored, as
the scenario's wind directions are compass degrees of the same frame).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from atm_common.units import KNOT, compass_to_yaw
from atm_common.wind import WindModel


@dataclass(frozen=True)
class WindLimits:
    """Stage-1 settings (SI).

    Attributes:
        max_crosswind: crosswind limit [m/s] (20 kt).
        max_tailwind: tailwind limit [m/s] (8 kt).
        feasibility_level: lambda_w in (0, 1] of Eq. 5.2.
        forecast_interval: delta_w, half-width of the switch window [s] (30 min in section 5.4).
        time_step: forecast evaluation step and switch-time grid spacing [s] (1 min).
    """

    max_crosswind: float = 20.0 * KNOT
    max_tailwind: float = 8.0 * KNOT
    feasibility_level: float = 0.5
    forecast_interval: float = 1800.0
    time_step: float = 60.0

    def __post_init__(self) -> None:
        if not 0.0 < self.feasibility_level <= 1.0:
            raise ValueError("feasibility_level (lambda_w) must be in (0, 1]")
        if (
            self.max_crosswind <= 0
            or self.max_tailwind < 0
            or self.forecast_interval < 0
            or self.time_step <= 0
        ):
            raise ValueError("wind limits, forecast interval and time step must be positive")


_DESIGNATOR = re.compile(r"^(\d{1,2})([LCR]?)$")


def runway_heading_deg(designator: str) -> float:
    """Compass landing direction of a runway designator [deg]: "22L" -> 220, "4R" -> 40, "36" ->
    360."""
    match = _DESIGNATOR.match(designator.strip().upper())
    if not match or not 1 <= int(match.group(1)) <= 36:
        raise ValueError(f"not a runway designator: {designator!r}")
    return 10.0 * int(match.group(1))


def runway_direction(designator: str) -> np.ndarray:
    """Unit landing direction of a runway in ENU (east, north), shape (2,)."""
    yaw = float(compass_to_yaw(runway_heading_deg(designator)))
    return np.array([np.cos(yaw), np.sin(yaw)])


def wind_components(wind: np.ndarray, designator: str) -> tuple[np.ndarray, np.ndarray]:
    """Tailwind and crosswind on a runway.

    Args:
        wind: ENU wind vectors (where the air moves to), shape (..., 2) [m/s].
        designator: runway, e.g. "31L".

    Returns:
        (tailwind, crosswind), each shape (...) [m/s]; tailwind > 0 from behind,
        crosswind > 0 blowing towards the right of the landing direction.
    """
    direction = runway_direction(designator)
    right = np.array([direction[1], -direction[0]])
    wind = np.asarray(wind, dtype=float)
    return wind @ direction, wind @ right


@dataclass(frozen=True)
class RunwayWindProbability:
    """Probabilities that a runway's wind stays within the limits.

    Attributes:
        crosswind: p_cw = P(|crosswind| <= max_crosswind).
        tailwind: p_tw = P(tailwind <= max_tailwind).
        mean_crosswind, mean_tailwind: forecast means [m/s].
    """

    crosswind: float
    tailwind: float
    mean_crosswind: float
    mean_tailwind: float


def limit_probabilities(
    mean_wind: np.ndarray, wind_std: float, designator: str, limits: WindLimits = WindLimits()
) -> RunwayWindProbability:
    """p_cw and p_tw of one runway for a Gaussian wind forecast (see the module docstring).

    Args:
        mean_wind: forecast mean ENU wind, shape (2,) [m/s].
        wind_std: forecast standard deviation per component [m/s] (0: deterministic).
        designator: runway.
        limits: thresholds.
    """
    tail_wind, cross_wind = wind_components(np.asarray(mean_wind, dtype=float), designator)
    tail, cross = float(tail_wind), float(cross_wind)
    if wind_std <= 0:
        return RunwayWindProbability(
            float(abs(cross) <= limits.max_crosswind),
            float(tail <= limits.max_tailwind),
            cross,
            tail,
        )
    p_tail = float(norm.cdf((limits.max_tailwind - tail) / wind_std))
    p_cross = float(
        norm.cdf((limits.max_crosswind - cross) / wind_std)
        - norm.cdf((-limits.max_crosswind - cross) / wind_std)
    )
    return RunwayWindProbability(p_cross, p_tail, cross, tail)


def configuration_feasible(
    mean_wind: np.ndarray,
    wind_std: float,
    configuration: Sequence[str],
    limits: WindLimits = WindLimits(),
) -> bool:
    """Eq. 5.2: every runway of ``configuration`` has p_cw >= lambda_w and p_tw >= lambda_w."""
    for designator in configuration:
        p = limit_probabilities(mean_wind, wind_std, designator, limits)
        if p.crosswind < limits.feasibility_level or p.tailwind < limits.feasibility_level:
            return False
    return True


@dataclass(frozen=True)
class ConfigurationPlan:
    """Stage-1 result: the mode sequence and the switch window.

    Attributes:
        feasible: a feasible plan exists (initial stays feasible, or a feasible next one).
        message: why not, when not feasible.
        initial: runways in use at the start.
        next: runways after the switch, or () when no switch is needed or possible.
        first_infeasibility: lambda [s], or None when the initial configuration stays feasible.
        switch_window: (lambda_1, lambda_2) [s], or None.
        switch_times: candidate switch times on the grid inside the window, shape (m,) [s].
        times: forecast evaluation grid, shape (k,) [s].
        probabilities: designator -> array (k, 2) of (p_cw, p_tw) on ``times``.
        mean_winds: forecast mean wind on ``times``, shape (k, 2) [m/s].
    """

    feasible: bool
    message: str
    initial: tuple[str, ...]
    next: tuple[str, ...]
    first_infeasibility: float | None
    switch_window: tuple[float, float] | None
    switch_times: np.ndarray
    times: np.ndarray
    probabilities: dict[str, np.ndarray] = field(default_factory=dict)
    mean_winds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def plan_configurations(
    mean_wind: Callable[[float], np.ndarray],
    wind_std: float,
    initial: Sequence[str],
    candidates: Sequence[Sequence[str]],
    start: float,
    end: float,
    limits: WindLimits = WindLimits(),
) -> ConfigurationPlan:
    """Stage 1 (section 5.3, "Mode sequence determination").

    Args:
        mean_wind: forecast mean ENU wind at the airport at a time [s] -> shape (2,) [m/s].
        wind_std: forecast standard deviation per component [m/s].
        initial: runways in use at ``start``.
        candidates: configurations that may follow.
        start, end: planning horizon [t_0, t_f] [s].
        limits: thresholds, lambda_w, delta_w and the grid step.
    """
    if end <= start:
        raise ValueError("the planning horizon must have end > start")
    initial = tuple(initial)
    step = limits.time_step
    times = start + step * np.arange(int(np.floor((end - start) / step + 1e-9)) + 1)
    winds = np.array([np.asarray(mean_wind(float(t)), dtype=float).reshape(2) for t in times])
    designators = sorted({d for c in [initial, *candidates] for d in c})
    probabilities = {}
    for designator in designators:
        values = [limit_probabilities(w, wind_std, designator, limits) for w in winds]
        probabilities[designator] = np.array([[p.crosswind, p.tailwind] for p in values])
    level = limits.feasibility_level

    def feasible_on_grid(configuration: Sequence[str]) -> np.ndarray:
        ok = np.ones(times.size, dtype=bool)
        for designator in configuration:
            ok &= np.all(probabilities[designator] >= level, axis=1)
        return ok

    def feasible_at(configuration: Sequence[str], time: float) -> bool:
        return configuration_feasible(
            np.asarray(mean_wind(time), dtype=float).reshape(2), wind_std, configuration, limits
        )

    initial_ok = feasible_on_grid(initial)
    if initial_ok.all():
        return ConfigurationPlan(
            True,
            "",
            initial,
            (),
            None,
            None,
            np.zeros(0),
            times=times,
            probabilities=probabilities,
            mean_winds=winds,
        )
    first = int(np.argmin(initial_ok))
    if first == 0:
        lam = float(start)
    else:
        low, high = float(times[first - 1]), float(times[first])
        while high - low > 1.0:
            middle = 0.5 * (low + high)
            if feasible_at(initial, middle):
                low = middle
            else:
                high = middle
        lam = high
    rounded = start + step * round((lam - start) / step)
    window = (
        max(start, rounded - limits.forecast_interval),
        min(end, rounded + limits.forecast_interval),
    )
    switch_times = window[0] + step * np.arange(
        int(np.floor((window[1] - window[0]) / step + 1e-9)) + 1
    )
    from_window = times >= window[0] - 1e-9
    viable = [tuple(c) for c in candidates if feasible_on_grid(c)[from_window].all()]
    if not viable:
        return ConfigurationPlan(
            False,
            "no candidate configuration stays feasible (Eq. 5.2) after the switch window opens",
            initial,
            (),
            lam,
            window,
            switch_times,
            times=times,
            probabilities=probabilities,
            mean_winds=winds,
        )
    best = max(viable, key=lambda c: (len(c), -viable.index(c)))
    return ConfigurationPlan(
        True,
        "",
        initial,
        best,
        lam,
        window,
        switch_times,
        times=times,
        probabilities=probabilities,
        mean_winds=winds,
    )


def plan_from_wind_model(
    wind: WindModel,
    position: np.ndarray,
    initial: Sequence[str],
    candidates: Sequence[Sequence[str]],
    start: float,
    end: float,
    limits: WindLimits = WindLimits(),
) -> ConfigurationPlan:
    """Stage 1 on an ``atm_common.wind.WindModel``'s deterministic forecast at ``position`` (ENU,
    shape (2,) [m]),
    with its ``forecast_std`` as the uncertainty."""
    where = np.asarray(position, dtype=float).reshape(1, 2)
    return plan_configurations(
        lambda t: wind.deterministic(where, t)[0],
        wind.forecast_std,
        initial,
        candidates,
        start,
        end,
        limits,
    )
