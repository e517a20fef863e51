"""Stage 1: runway winds, their probabilities against a Monte Carlo, Eq. 5.2 and the switch
window."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.stats import norm

from atm_common.scenario import default_scenario_path
from atm_common.units import parse_clock
from atm_runway import (
    WindLimits,
    configuration_feasible,
    jfk_case,
    limit_probabilities,
    plan_configurations,
    runway_heading_deg,
    wind_components,
)

pytestmark = pytest.mark.unit

KT = 1852.0 / 3600.0


def _wind_from(from_deg: float, speed_kt: float) -> np.ndarray:
    """ENU wind vector [m/s] for a wind blowing from a compass direction (independent of the
    package)."""
    towards = np.radians(from_deg + 180.0)
    return speed_kt * KT * np.array([np.sin(towards), np.cos(towards)])


@pytest.mark.parametrize(
    "designator, heading",
    [
        ("22L", 220),
        ("22R", 220),
        ("31L", 310),
        ("4R", 40),
        ("04L", 40),
        ("13", 130),
        ("36", 360),
        ("9C", 90),
    ],
)
def test_designator_headings(designator: str, heading: float) -> None:
    assert runway_heading_deg(designator) == heading


@pytest.mark.parametrize("bad", ["", "37", "0", "22X", "L22"])
def test_bad_designators_are_refused(bad: str) -> None:
    with pytest.raises(ValueError):
        runway_heading_deg(bad)


def test_components_by_geometry() -> None:
    # Landing on 22 (heading 220): a wind from 040 blows straight along the landing direction.
    tail, cross = wind_components(_wind_from(40.0, 10.0), "22L")
    assert tail == pytest.approx(10 * KT) and cross == pytest.approx(0.0, abs=1e-9)
    # A wind from 220 is a pure headwind.
    tail, cross = wind_components(_wind_from(220.0, 10.0), "22R")
    assert tail == pytest.approx(-10 * KT)
    # A wind from 130 (left of the 220 course) blows towards 310, the right-hand side.
    tail, cross = wind_components(_wind_from(130.0, 10.0), "22L")
    assert tail == pytest.approx(0.0, abs=1e-9) and cross == pytest.approx(10 * KT)
    # A wind from 010 blows towards 190, 120 degrees off the 310 course: 10 cos 120 = -5 kt of
    # tailwind, and
    # 10 cos 150 = -8.66 kt towards 040 (the right of 310), i.e. 8.66 kt blowing to the left.
    tail, cross = wind_components(_wind_from(10.0, 10.0), "31L")
    assert tail == pytest.approx(-5.0 * KT) and cross == pytest.approx(-10.0 * np.sqrt(3) / 2 * KT)


@pytest.mark.parametrize(
    "from_deg, speed_kt", [(40, 7.0), (40, 9.0), (345, 13.0), (130, 19.0), (250, 8.0), (60, 24.0)]
)
def test_probabilities_match_a_monte_carlo_of_the_forecast_error(
    from_deg: float, speed_kt: float
) -> None:
    rng = np.random.default_rng(int(from_deg * 10 + speed_kt))
    std = 3.0 * KT
    limits = WindLimits()
    mean = _wind_from(from_deg, speed_kt)
    samples = mean + std * rng.standard_normal((200_000, 2))
    for designator in ("22L", "31R"):
        course = np.radians(runway_heading_deg(designator))
        along = np.array([np.sin(course), np.cos(course)])
        across = np.array([np.cos(course), -np.sin(course)])
        tail_ok = samples @ along <= 8.0 * KT
        cross_ok = np.abs(samples @ across) <= 20.0 * KT
        p = limit_probabilities(mean, std, designator, limits)
        for estimate, exact in (
            (tail_ok.mean(), p.tailwind),
            (cross_ok.mean(), p.crosswind),
            ((tail_ok & cross_ok).mean(), p.tailwind * p.crosswind),
        ):
            standard_error = np.sqrt(max(exact * (1 - exact), 1e-6) / samples.shape[0])
            assert abs(estimate - exact) <= 5 * standard_error + 1e-4


def test_eq_5_2_needs_every_runway_at_the_level() -> None:
    std = 3.0 * KT
    wind = _wind_from(10.0, 14.0)  # tailwind about 9.9 kt on 22, headwind on 31
    limits = WindLimits(feasibility_level=0.5)
    assert not configuration_feasible(wind, std, ("22L", "22R"), limits)
    assert configuration_feasible(wind, std, ("31L", "31R"), limits)
    assert not configuration_feasible(wind, std, ("22L", "31L"), limits)
    p = limit_probabilities(wind, std, "22L", limits)
    assert configuration_feasible(
        wind, std, ("22L",), WindLimits(feasibility_level=p.tailwind * 0.999)
    )
    assert not configuration_feasible(
        wind, std, ("22L",), WindLimits(feasibility_level=p.tailwind * 1.001)
    )


@pytest.mark.parametrize("level", [0.5, 0.9, 0.99])
def test_first_infeasibility_of_a_linear_tailwind_ramp(level: float) -> None:
    # Wind blowing exactly along runway 22's course, growing 1 kt per 5 minutes from 0 kt.
    std = 3.0 * KT
    start, end = 0.0, 7200.0

    def wind(t: float) -> np.ndarray:
        return _wind_from(40.0, t / 300.0)

    limits = WindLimits(feasibility_level=level, forecast_interval=1800.0)
    plan = plan_configurations(
        wind, std, ("22L", "22R"), [("31L", "31R"), ("4L",)], start, end, limits
    )
    # Tailwind mean m(t) = t / 300 kt; P(tailwind <= 8) = level when m = 8 - 3 Phi^-1(level).
    expected = 300.0 * (8.0 - 3.0 * norm.ppf(level))
    assert plan.first_infeasibility == pytest.approx(expected, abs=1.0)
    centre = 60.0 * round(expected / 60.0)
    assert plan.switch_window == pytest.approx(
        (max(start, centre - 1800.0), min(end, centre + 1800.0))
    )
    assert np.allclose(np.diff(plan.switch_times), 60.0)
    # The wind blows towards 220: runway 4 (040) has a headwind, 31 (310) a pure crosswind that
    # reaches
    # 24 kt by the end, beyond 20 kt: only 4L stays feasible.
    assert plan.next == ("4L",)


def test_jfk_default_scenario_window_from_its_keyframes() -> None:
    keyframes = yaml.safe_load(default_scenario_path().read_text())["wind"]["keyframes"]
    by_time = {k["time"]: _wind_from(k["from_deg"], k["speed_kt"]) for k in keyframes}
    course = np.radians(220.0)
    along = np.array([np.sin(course), np.cos(course)])
    # The tailwind on 22L/22R (linear in time between keyframes) first exceeds 8 kt between
    # the two keyframes that bracket it (20:45 and 21:00 with the 14 kt keyframe at 21:00).
    times = sorted(by_time)
    tails = [by_time[t] @ along / KT for t in times]
    index = next(i for i in range(1, len(times)) if tails[i - 1] < 8.0 <= tails[i])
    start = parse_clock(times[index - 1])
    span = parse_clock(times[index]) - start
    crossing = start + span * (8.0 - tails[index - 1]) / (tails[index] - tails[index - 1])
    case = jfk_case()
    assert case.plan.first_infeasibility == pytest.approx(crossing, abs=1.0)
    assert case.plan.next == ("31L", "31R")
    centre = 60.0 * round(crossing / 60.0)
    assert case.plan.switch_window == pytest.approx((centre - 1800.0, centre + 1800.0))
    assert case.plan.switch_times.size == 61
