"""The two case studies of thesis section 2.5, runnable: ``python -m atm_trajectory.cases --case
1``.

Case 1 (horizontal flight at 11,000 m, with wind): from (-3154, 5018) km to (-2754, 5018) km
around a storm ellipse centred at (-3054, 5018) km with axes 42.2 x 14.4 km, starting from
the turn-only sequence (2); the thesis inserts mode 1 and goes (2) -> (2,1,2), cost
214.23 -> 202.97 (Table 2.1).

Case 2 (variable altitude, no wind): the same start and goal, an ellipsoid centred at
(-2854, 5018, 11) km with a 20 km horizontal and a 100 m vertical axis, altitude at most
11,500 m; the thesis goes (2) -> (3,2) by climbing over the storm, cost 241.61 -> 227.09
(Table 2.2).

What the thesis leaves open, and what is assumed here:

* Axis lengths are full lengths (semi-axes 21.1 x 7.2 km and 10 km / 50 m); the case-1
  ellipse's 42.2 km axis lies along the route (east), in the order the axes are given.
* The initial speed is Mach 0.74 (218 m/s at 11 km): the thesis's case 2 covers the
  400 km in 1828 s without wind, i.e. 219 m/s. The initial mass is 80 % of MTOW (62.4 t,
  the simulator's en-route convention). Heading 0 (east), level flight.
* The thesis fitted a degree-4 polynomial to NOAA RUC winds of 6 July 2010, which are not
  available. Case 1 uses a degree-4 least-squares fit of a synthetic westerly jet whose
  28 m/s along the route reproduces the thesis's 1622 s for the turn-only plan
  (400 km / 1622 s - 400 km / 1828 s = 28 m/s of tailwind).
* Case 2's altitude block has only the ceiling the thesis states (11,500 m) and the flight
  envelope's own floor (9,144 m). ``case_study(2, min_altitude=FL360)`` (``--min-altitude
  10972.8``) adds an FL360 floor that the thesis does not state, which forces the climb over
  the storm.
* Scheme: Hermite-Simpson collocation for both cases by default. Under Euler (the
  thesis's scheme for case 1) the first mode-2 segment of case 1 shrinks to 0 s and the
  sequence reads (1, 2), an artefact of the discretisation; Hermite-Simpson gives the
  thesis's (2, 1, 2). ``scheme="euler"`` keeps the thesis's choice.
* Cost units: see a320.CostWeights (km, 10 kg of fuel burnt, s).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import numpy as np

from .a320 import FlightEnvelope
from .obstacles import EllipsoidObstacle
from .planner import AircraftState, Plan, PlannerSettings, TrajectoryPlanner
from .wind import WindField

KM = 1000.0
START = (-3154.0 * KM, 5018.0 * KM)
GOAL = (-2754.0 * KM, 5018.0 * KM)
CRUISE_ALTITUDE = 11000.0
#: FL360 [m]: floor of case 2's altitude block, below the cruise altitude (a floor AT the
#: initial altitude is active at every node before any insertion, so Eq. 2.37 gives
#: grad zeta = 0 for every insertion and theta cannot see a descent direction) and above
#: the storm's bottom (10,950 m), so that the storm cannot be passed underneath.
FL360 = 36000 * 0.3048
INITIAL_MACH = 0.74
INITIAL_MASS_FRACTION = 0.8


@dataclass(frozen=True)
class ThesisIteration:
    """One column of Table 2.1 / 2.2: sequence, switch times (the last is t_f) [s], cost, and
    the insertion Stage 2 made after it (mode, time [s]) as the text of section 2.5 gives it."""

    modes: tuple[int, ...]
    switch_times: tuple[float, ...]
    cost: float
    inserted: tuple[int, float] | None = None


@dataclass(frozen=True)
class CaseStudy:
    """A case study: the request, the planner settings and the thesis's results."""

    number: int
    title: str
    initial: AircraftState
    goal: np.ndarray
    obstacles: tuple[EllipsoidObstacle, ...]
    wind: WindField | None
    settings: PlannerSettings
    thesis: tuple[ThesisIteration, ...]


def jet_stream(positions: np.ndarray) -> np.ndarray:
    """A synthetic westerly jet [m/s] at positions (k, 2) [m]: 40 m/s core 150 km north of the
    route, 300 km wide, with a weak meridional wave (stand-in for the thesis's RUC data)."""
    x = (positions[:, 0] - START[0]) / KM
    y = (positions[:, 1] - START[1]) / KM
    east = 40.0 * np.exp(-(((y - 150.0) / 300.0) ** 2)) + 2.0 * np.cos(2 * np.pi * x / 800.0)
    north = 3.0 * np.sin(2 * np.pi * x / 600.0) * np.exp(-(((y - 150.0) / 400.0) ** 2))
    return np.stack([east, north], axis=1)


def case1_wind() -> WindField:
    """The degree-4 fit of :func:`jet_stream` over the case-1 airspace."""
    domain = (START[0] - 100 * KM, GOAL[0] + 100 * KM, START[1] - 200 * KM, START[1] + 200 * KM)
    return WindField.fit(
        jet_stream,
        domain,
        degree=4,
        origin=(0.5 * (START[0] + GOAL[0]), START[1]),
        length_scale=200 * KM,
    )


def initial_state(altitude: float = CRUISE_ALTITUDE) -> AircraftState:
    """The ownship at the start of both case studies."""
    import openap.casadi as openap_casadi

    from .a320 import AircraftPerformance

    performance = AircraftPerformance.from_openap("A320")

    speed = INITIAL_MACH * float(openap_casadi.aero.vsound(altitude))
    return AircraftState(
        np.array([START[0], START[1], altitude]),
        speed,
        0.0,
        INITIAL_MASS_FRACTION * performance.mtow,
    )


def case_study(
    number: int,
    scheme: str | None = None,
    samples_per_mode: int = 40,
    min_altitude: float | None = None,
) -> CaseStudy:
    """Case study 1 or 2 of section 2.5 (scheme default: Hermite-Simpson for both, module
    docstring).

    Args:
        number: 1 or 2.
        scheme: Stage-1 transcription (default ``"hermite_simpson"``; ``"euler"`` is the
            thesis's for case 1).
        samples_per_mode: N_s.
        min_altitude: floor of case 2's altitude block [m]; None (default) keeps the flight
            envelope's floor, since the thesis gives only the ceiling (11,500 m). With
            ``FL360`` the A320 must climb over the storm; floors below 10,950 m let it pass
            underneath, which this model may find cheaper (below the tropopause MMO allows a
            higher TAS).
    """
    if number == 1:
        obstacle = EllipsoidObstacle.ellipse(
            (-3054.0 * KM, 5018.0 * KM), (21.1 * KM, 7.2 * KM), 0.0
        )
        settings = PlannerSettings(
            vertical=False, scheme=scheme or "hermite_simpson", samples_per_mode=samples_per_mode
        )
        return CaseStudy(
            1,
            "obstacle avoidance in horizontal 2D flight",
            initial_state(),
            np.array([GOAL[0], GOAL[1], CRUISE_ALTITUDE]),
            (obstacle,),
            case1_wind(),
            settings,
            (
                ThesisIteration((2,), (1622.0,), 214.23, (1, 121.0)),
                ThesisIteration((2, 1, 2), (29.52, 379.68, 1504.2), 202.97),
            ),
        )
    if number == 2:
        obstacle = EllipsoidObstacle.ellipse(
            (-2854.0 * KM, 5018.0 * KM),
            (10.0 * KM, 10.0 * KM),
            0.0,
            altitude=11.0 * KM,
            vertical_semi_axis=50.0,
        )
        settings = PlannerSettings(
            vertical=True,
            scheme=scheme or "hermite_simpson",
            samples_per_mode=samples_per_mode,
            envelope=FlightEnvelope(max_altitude=11500.0)
            if min_altitude is None
            else FlightEnvelope(max_altitude=11500.0, min_altitude=min_altitude),
        )
        return CaseStudy(
            2,
            "obstacle avoidance in variable altitude flight",
            initial_state(),
            np.array([GOAL[0], GOAL[1], CRUISE_ALTITUDE]),
            (obstacle,),
            None,
            settings,
            (
                ThesisIteration((2,), (1828.0,), 241.61, (3, 36.0)),
                ThesisIteration((3, 2), (1705.0, 1728.0), 227.09),
            ),
        )
    raise ValueError(f"there are case studies 1 and 2, not {number}")


def run(case: CaseStudy, planner: TrajectoryPlanner | None = None, verbose: bool = False) -> Plan:
    """Plan the case study (Algorithm 2.1 from the sequence (2))."""
    planner = planner or TrajectoryPlanner(case.settings)

    def progress(record) -> None:
        if verbose:
            print(
                f"  iteration {record.iteration}: modes {record.modes}, cost {record.cost:.2f}, "
                f"theta {record.theta if record.theta is None else f'{record.theta:.4g}'}",
                flush=True,
            )

    return planner.plan(case.initial, case.goal, case.wind, case.obstacles, on_iteration=progress)


def _times(values) -> str:
    return "(" + ", ".join(f"{v:.1f}" for v in values) + ")"


def report(case: CaseStudy, plan: Plan) -> str:
    """Our iterations next to the thesis's table, plus feasibility facts."""
    lines = [
        f"Case study {case.number}: {case.title}",
        f"  scheme {case.settings.scheme}, N_s = {case.settings.samples_per_mode}, status "
        f"{plan.status.name} "
        f"({plan.algorithm_status}: {plan.message}), {plan.solve_time:.2f} s",
        "",
        f"  {'':<12}{'ours: modes':<16}{'switch times, t_f [s]':<34}{'cost':>9}{'NLP cost':>10}   "
        f"{'thesis: modes':<15}{'switch times, t_f [s]':<26}{'cost':>8}",
    ]
    for index, record in enumerate(plan.iterations):
        ours_modes = str(record.modes)
        ours_times = _times(list(record.switch_times) + [record.final_time])
        thesis = case.thesis[index] if index < len(case.thesis) else None
        thesis_text = (
            f"{str(thesis.modes):<15}{_times(thesis.switch_times):<26}{thesis.cost:>8.2f}"
            if thesis
            else ""
        )
        lines.append(
            f"  iteration {record.iteration:<2}{ours_modes:<16}{ours_times:<34}{record.cost:>9.2f}"
            f"{record.nlp_cost:>10.2f}   {thesis_text}"
        )
    for index, record in enumerate(plan.iterations):
        if record.insertion is None:
            continue
        inserted = case.thesis[index].inserted if index < len(case.thesis) else None
        lines.append(
            f"  Stage 2 after iteration {record.iteration}: theta = {record.theta:.4g}, insert "
            "mode "
            f"{record.insertion.mode} at {record.insertion.time:.1f} s for lambda = "
            f"{record.armijo_step:.3g} s"
            + (f"   (thesis: mode {inserted[0]} at {inserted[1]:.0f} s)" if inserted else "")
        )
    if plan.trajectory is not None:
        first, last = plan.iterations[0].cost, plan.cost
        thesis_first, thesis_last = case.thesis[0].cost, case.thesis[-1].cost
        lines += [
            "",
            f"  cost change: ours {first:.2f} -> {last:.2f} ({100 * (last - first) / first:+.1f} "
            "%), "
            f"thesis {thesis_first:.2f} -> {thesis_last:.2f} "
            f"({100 * (thesis_last - thesis_first) / thesis_first:+.1f} %)",
            "  final cost terms: " + ", ".join(f"{k} {v:.2f}" for k, v in plan.cost_terms.items()),
            f"  final plan: modes {plan.mode_sequence} (zero-length modes dropped), theta = "
            f"{plan.theta if plan.theta is None else f'{plan.theta:.3g}'}",
        ]
        clear = min(
            float(np.min(obstacle.value(plan.dense_positions[1:]))) for obstacle in case.obstacles
        )
        lines.append(
            f"  closest approach on the dense trajectory: (z-c)^T M (z-c) = {clear:.4f} (>= 1 is "
            "outside)"
        )
        if case.settings.vertical:
            lines.append(
                f"  altitude range {plan.positions[:, 2].min():.0f} .. "
                f"{plan.positions[:, 2].max():.0f} m"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Run the case studies of thesis section 2.5 (Algorithm 2.1, A320)."
    )
    parser.add_argument(
        "--case",
        type=int,
        choices=(1, 2),
        action="append",
        help="case study to run (repeatable; default both)",
    )
    parser.add_argument(
        "--scheme",
        choices=("euler", "hermite_simpson"),
        default=None,
        help="Stage-1 transcription (default Hermite-Simpson for both; the thesis used Euler "
        "for case 1)",
    )
    parser.add_argument(
        "--samples", type=int, default=40, help="N_s, samples per mode (default 40)"
    )
    parser.add_argument(
        "--min-altitude",
        type=float,
        default=None,
        help="floor of case 2's altitude block [m] (default: none but the envelope's; "
        "10972.8 = FL360 forces the climb over the storm, a floor the thesis does not state)",
    )
    parser.add_argument(
        "--verbose", action="store_true", help="print each iteration as it finishes"
    )
    args = parser.parse_args(argv)
    status = 0
    for number in args.case or (1, 2):
        case = case_study(number, args.scheme, args.samples, args.min_altitude)
        started = time.perf_counter()
        plan = run(case, verbose=args.verbose)
        print(report(case, plan))
        print(
            f"  wall time including solver construction: {time.perf_counter() - started:.2f} s\n",
            flush=True,
        )
        status |= 0 if plan.ok else 1
    return status


if __name__ == "__main__":
    sys.exit(main())
