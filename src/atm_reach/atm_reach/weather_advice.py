"""Weather advice for every en-route aircraft (thesis section 4.2, Theorem 4.1), without ROS.

For each aircraft with a route, :func:`route_encounter` flies the remaining route (present
position, then the waypoints) at the present true airspeed and checks it against every
forecast cell at the cell's forecast position at that time, grown by its protected radius
(a cell moves with its forecast; beyond the last forecast with its last drift). A route
that meets a cell within ``look_ahead`` is an *encounter*: its target is the first
waypoint of the route past the last point inside the weather (the route's last waypoint if
the weather reaches past it).

The aircraft of one target and one speed class share one table (:func:`table_requests`):
case study 2 of section 4.2 (:func:`atm_reach.models.weather.solve_case_study_2`) on a
box that holds the target and every one of those aircraft with a margin, its edges
snapped to ``box_quantum`` (so that a table is reused, by content, while the aircraft
move within their box), the target set a square of ``target_half_width`` about the
waypoint, the Eq. 4.16 aircraft at the class's middle speed, and the forecast cells that
come near the box. The horizon covers the way to the target, 1.3 times the farthest
straight distance, plus ``validity`` (how long the table serves after its
forecast was issued).

:func:`advise` reads a table at the aircraft's state: the success probability following
the table's policy, the policy's turn, and the recommended heading, the heading node with
the highest success probability at the aircraft's position. Steps to go count from the
forecast's issue time: a table built for a forecast issued at ``t0`` answers for time
``t`` with ``N - floor((t - t0) / dt)`` steps to go.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .models.weather import AircraftParameters, CaseStudy2Parameters, CellForecast
from .query import PolicyLookup

KNOT = 1852.0 / 3600.0


@dataclass(frozen=True)
class AdviceSettings:
    """How encounters are found and how the tables are sized (SI).

    Attributes:
        look_ahead: the route is checked this far ahead [s].
        route_step: arc-length spacing of the route check [m].
        speed_classes: true-airspeed class edges [m/s]; a class's table flies its middle speed
            (250-340, 340-420 and 420-520 kt: jets in cruise share the last).
        grid_spacing: east and north node spacing of a table [m].
        headings: heading nodes of a table.
        time_step: dt of Eq. 4.16 [s] (thesis 1 min).
        target_half_width: the target set is the square of this half-width about the waypoint [m].
        margin: the box reaches this far past the target and the aircraft [m].
        box_quantum: box edges are multiples of this [m].
        max_box_extent: a box is at most this wide and high; aircraft beyond it get
            OUT_OF_DOMAIN [m].
        validity: a table answers for this long after its forecast was issued [s].
        max_horizon_steps: longest table horizon [steps].
        rotation_samples: Monte Carlo samples of a cell's rotation (covering functions).
    """

    look_ahead: float = 1800.0
    route_step: float = 1000.0
    speed_classes: tuple[float, ...] = tuple(v * KNOT for v in (250.0, 340.0, 420.0, 520.0))
    grid_spacing: float = 3000.0
    headings: int = 24
    time_step: float = 60.0
    target_half_width: float = 10_000.0
    margin: float = 40_000.0
    box_quantum: float = 50_000.0
    max_box_extent: float = 700_000.0
    validity: float = 600.0
    max_horizon_steps: int = 60
    rotation_samples: int = 64

    def __post_init__(self) -> None:
        edges = np.asarray(self.speed_classes, dtype=float)
        if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0) or edges[0] <= 0:
            raise ValueError("speed_classes must be at least two increasing positive edges")
        for name in (
            "look_ahead",
            "route_step",
            "grid_spacing",
            "time_step",
            "target_half_width",
            "box_quantum",
            "max_box_extent",
            "validity",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")
        if self.headings < 4 or self.max_horizon_steps < 1 or self.rotation_samples < 1:
            raise ValueError(
                "headings >= 4, max_horizon_steps >= 1 and rotation_samples >= 1 are required"
            )

    def speed_class(self, speed: float) -> int:
        """Index of the class holding ``speed`` [m/s], -1 outside every class."""
        edges = self.speed_classes
        if not (math.isfinite(speed) and edges[0] <= speed <= edges[-1]):
            return -1
        return min(int(np.searchsorted(edges, speed, side="right")) - 1, len(edges) - 2)

    def class_speed(self, index: int) -> float:
        return 0.5 * (self.speed_classes[index] + self.speed_classes[index + 1])


@dataclass(frozen=True)
class RouteFlight:
    """An en-route aircraft and what is left of its route (SI, ENU).

    Attributes:
        callsign: identity.
        position: (east, north) [m], shape (2,).
        heading: ENU yaw [rad].
        speed: true airspeed [m/s].
        route: remaining waypoints in flying order, (name, (east, north) (2,) [m]).
    """

    callsign: str
    position: np.ndarray
    heading: float
    speed: float
    route: tuple[tuple[str, np.ndarray], ...]


@dataclass(frozen=True)
class Forecast:
    """A weather forecast: its cells' tracks and the sim time it was issued [s]."""

    forecast_id: int
    issue_time: float
    cells: tuple[CellForecast, ...]


@dataclass(frozen=True)
class Encounter:
    """A route that meets the weather.

    Attributes:
        callsign: the aircraft.
        time_to_weather: flying time along the route to the first point inside a grown cell [s].
        cell_ids: the cells met within the look-ahead.
        target: the first waypoint past the weather, (name, (east, north) (2,)).
        speed_class: index into the settings' classes (-1: outside every class).
    """

    callsign: str
    time_to_weather: float
    cell_ids: tuple[int, ...]
    target: tuple[str, np.ndarray]
    speed_class: int


def cell_tracks(cell: CellForecast, lead_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forecast centres (m, 2) [m] and shape matrices (m, 2, 2) [1/m^2] at ``lead_times`` (m,) [s].

    Linear between forecasts, the centre carried on with the last drift past the last one
    and the shape held (as :meth:`CellForecast.at`), vectorised.
    """
    lead = cell.lead_times
    t = np.asarray(lead_times, dtype=float)
    centers = np.stack([np.interp(t, lead, cell.centers[:, i]) for i in range(2)], axis=-1)
    if len(lead) > 1:
        drift = (cell.centers[-1] - cell.centers[-2]) / (lead[-1] - lead[-2])
        beyond = t > lead[-1]
        centers[beyond] = cell.centers[-1] + np.outer(t[beyond] - lead[-1], drift)
    shapes = np.stack(
        [
            np.stack([np.interp(t, lead, cell.shape_matrices[:, i, j]) for j in range(2)], axis=-1)
            for i in range(2)
        ],
        axis=-2,
    )
    return centers, shapes


def distance_to_ellipses(
    points: np.ndarray, centers: np.ndarray, shapes: np.ndarray
) -> np.ndarray:
    """Euclidean distance from points (m, 2) to their ellipses x^T M x <= 1 (0 inside), shape (m,)
    [m].

    In each ellipse's principal frame (semi-axes a, b) the nearest boundary point of an
    outside point (x, y) is (a^2 x / (a^2 + t), b^2 y / (b^2 + t)) where t > 0 solves
    a^2 x^2 / (a^2 + t)^2 + b^2 y^2 / (b^2 + t)^2 = 1 (decreasing in t; the root lies
    below max(a, b) |(x, y)|); found by bisection to double precision.
    """
    eigenvalues, eigenvectors = np.linalg.eigh(shapes)
    axes = 1.0 / np.sqrt(np.maximum(eigenvalues, 1e-30))  # (m, 2) semi-axes
    local = np.einsum("mji,mj->mi", eigenvectors, points - centers)  # principal-frame offsets
    outside = np.sum((local / axes) ** 2, axis=-1) > 1.0
    distance = np.zeros(len(local))
    if not outside.any():
        return distance
    q, ax = np.abs(local[outside]), axes[outside]
    low = np.zeros(len(q))
    high = ax.max(axis=-1) * np.hypot(q[:, 0], q[:, 1])
    squared = ax**2
    for _ in range(64):
        t = 0.5 * (low + high)
        f = np.sum((squared * q / (squared + t[:, None])) ** 2 / squared, axis=-1) - 1.0
        low = np.where(f > 0, t, low)
        high = np.where(f > 0, high, t)
    t = 0.5 * (low + high)
    nearest = squared * q / (squared + t[:, None])
    distance[outside] = np.hypot(*(q - nearest).T)
    return distance


def inside_dilated(
    points: np.ndarray, centers: np.ndarray, shapes: np.ndarray, radius: float
) -> np.ndarray:
    """Whether points (m, 2) lie in their ellipses grown by ``radius`` (the Minkowski sum with a
    disc), (m,) bool.

    Only points within the circle of the largest semi-axis plus ``radius`` about the centre
    can be inside; the exact distance is computed for those alone (most route points of a
    traffic picture are far from every cell).
    """
    trace = shapes[:, 0, 0] + shapes[:, 1, 1]
    determinant = shapes[:, 0, 0] * shapes[:, 1, 1] - shapes[:, 0, 1] * shapes[:, 1, 0]
    # eigenvalue of the major axis
    smallest = 0.5 * (trace - np.sqrt(np.maximum(trace**2 - 4.0 * determinant, 0.0)))
    reach = 1.0 / np.sqrt(np.maximum(smallest, 1e-30)) + radius
    near = np.hypot(*(points - centers).T) <= reach * (1.0 + 1e-9)
    inside = np.zeros(len(points), dtype=bool)
    if near.any():
        inside[near] = distance_to_ellipses(points[near], centers[near], shapes[near]) <= radius
    return inside


def route_encounter(
    flight: RouteFlight, forecast: Forecast, now: float, settings: AdviceSettings
) -> Encounter | None:
    """The flight's encounter with the forecast within the look-ahead, or None (module
    docstring)."""
    if not flight.route or not (flight.speed > 0 and math.isfinite(flight.speed)):
        return None
    points = np.vstack([flight.position] + [p for _, p in flight.route]).astype(float)
    legs = np.hypot(*np.diff(points, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(legs)])  # arc length at each route point [m]
    reach = min(along[-1], flight.speed * settings.look_ahead)
    s = np.arange(0.0, reach + settings.route_step, settings.route_step)
    s = np.minimum(s, reach)
    samples = np.stack([np.interp(s, along, points[:, i]) for i in range(2)], axis=-1)
    lead = now - forecast.issue_time + s / flight.speed
    hit = np.zeros(len(s), dtype=bool)
    met: list[int] = []
    for cell in forecast.cells:
        centers, shapes = cell_tracks(cell, lead)
        inside = inside_dilated(samples, centers, shapes, cell.protected_radius)
        if inside.any():
            met.append(int(cell.cell_id))
            hit |= inside
    if not hit.any():
        return None
    first, last = int(np.argmax(hit)), int(len(hit) - 1 - np.argmax(hit[::-1]))
    beyond = np.flatnonzero(along[1:] > s[last])  # route waypoints past the last hit
    index = int(beyond[0]) if beyond.size else len(flight.route) - 1
    return Encounter(
        flight.callsign,
        float(s[first] / flight.speed),
        tuple(sorted(met)),
        flight.route[index],
        settings.speed_class(flight.speed),
    )


@dataclass
class TableRequest:
    """One table to build: its case-study-2 parameters, content key and the aircraft it serves."""

    key: str
    parameters: CaseStudy2Parameters
    callsigns: list[str] = field(default_factory=list)
    target_name: str = ""
    speed_class: int = -1

    @property
    def group(self) -> tuple[str, int]:
        """(target waypoint, speed class): what successive forecasts' tables of these aircraft
        share."""
        return self.target_name, self.speed_class


def _snap(low: float, high: float, quantum: float) -> tuple[float, float]:
    return math.floor(low / quantum) * quantum, math.ceil(high / quantum) * quantum


def table_requests(
    encounters: Sequence[Encounter],
    flights: dict[str, RouteFlight],
    forecast: Forecast,
    settings: AdviceSettings,
) -> list[TableRequest]:
    """One request per (target waypoint, speed class) among ``encounters`` (module docstring)."""
    groups: dict[tuple, list[Encounter]] = {}
    for encounter in encounters:
        if encounter.speed_class < 0:
            continue
        name, position = encounter.target
        key = (
            name,
            round(float(position[0]), 1),
            round(float(position[1]), 1),
            encounter.speed_class,
        )
        groups.setdefault(key, []).append(encounter)
    requests = []
    for (name, tx, ty, speed_class), members in sorted(groups.items()):
        target = np.array([tx, ty])
        half = settings.max_box_extent / 2.0
        positions = np.array(
            [np.clip(flights[e.callsign].position, target - half, target + half) for e in members]
        )
        reach = settings.target_half_width + settings.margin
        low = np.minimum(positions.min(axis=0) - settings.margin, target - reach)
        high = np.maximum(positions.max(axis=0) + settings.margin, target + reach)
        east = _snap(low[0], high[0], settings.box_quantum)
        north = _snap(low[1], high[1], settings.box_quantum)
        box = (east[0], east[1], north[0], north[1])
        speed = settings.class_speed(speed_class)
        farthest = float(np.max(np.hypot(*(positions - target).T)))
        steps = int(
            math.ceil(
                1.3 * farthest / (speed * settings.time_step)
                + settings.validity / settings.time_step
            )
        )
        steps = int(min(max(steps, 2), settings.max_horizon_steps))
        shape = (
            int(round((box[1] - box[0]) / settings.grid_spacing)) + 1,
            int(round((box[3] - box[2]) / settings.grid_spacing)) + 1,
            settings.headings,
        )
        cells = tuple(c for c in forecast.cells if _near_box(c, box, steps * settings.time_step))
        aircraft = replace(AircraftParameters(), speed=speed, time_step=settings.time_step)
        half_target = settings.target_half_width
        parameters = CaseStudy2Parameters(
            aircraft=aircraft,
            horizon_steps=steps,
            cells=cells,
            target=(tx - half_target, tx + half_target, ty - half_target, ty + half_target),
            box=box,
            shape=shape,
            n_rotation_samples=settings.rotation_samples,
            raster_spacing=max(250.0, settings.grid_spacing / 5.0),
        )
        content = hashlib.sha256(
            json.dumps(parameters.to_dict(), sort_keys=True).encode()
        ).hexdigest()[:16]
        requests.append(
            TableRequest(
                content, parameters, sorted(e.callsign for e in members), name, speed_class
            )
        )
    return requests


def _near_box(cell: CellForecast, box: tuple[float, float, float, float], horizon: float) -> bool:
    """Whether the cell can come within its own extent (plus protected radius and 5 sigma) of the
    box."""
    lead = np.linspace(0.0, horizon, 31)
    centers, shapes = cell_tracks(cell, lead)
    extent = 1.0 / np.sqrt(np.linalg.eigvalsh(shapes).min(axis=-1)) + cell.protected_radius
    spread = 5.0 * np.sqrt(np.linalg.eigvalsh(cell.diffusion * lead[:, None, None]).max(axis=-1))
    reach = extent + spread
    return bool(
        np.any(
            (centers[:, 0] + reach >= box[0])
            & (centers[:, 0] - reach <= box[1])
            & (centers[:, 1] + reach >= box[2])
            & (centers[:, 1] - reach <= box[3])
        )
    )


@dataclass(frozen=True)
class Advice:
    """What one table says to one aircraft (probabilities NaN unless ``status`` is 'ok').

    Attributes:
        status: 'ok', 'out_of_domain' or 'expired'.
        probability: success probability following the policy from the aircraft's state.
        turn_rate: the policy's action now [rad/s] (0 straight, < 0 right, > 0 left).
        recommended_heading: heading node of the highest success probability [rad].
        recommended_probability: that probability.
        steps_to_go: the table's steps used.
    """

    status: str
    probability: float = math.nan
    turn_rate: float = 0.0
    recommended_heading: float = math.nan
    recommended_probability: float = math.nan
    steps_to_go: int = 0


def advise(
    flight: RouteFlight, lookup: PolicyLookup, issue_time: float, now: float, time_step: float
) -> Advice:
    """The table's advice at the flight's state at time ``now`` (module docstring)."""
    steps = lookup.n_steps - int(math.floor(max(now - issue_time, 0.0) / time_step + 1e-9))
    if steps < 1:
        return Advice("expired", steps_to_go=steps)
    headings = lookup.grid.points(2)
    heading = math.remainder(flight.heading, 2.0 * math.pi)
    states = np.column_stack(
        [
            np.full(len(headings) + 1, flight.position[0]),
            np.full(len(headings) + 1, flight.position[1]),
            np.concatenate([[heading], headings]),
        ]
    )
    answer = lookup.query(states, steps)
    if not bool(answer.in_domain[0]):
        return Advice("out_of_domain", steps_to_go=steps)
    best = int(np.nanargmax(answer.probability[1:]))
    return Advice(
        "ok",
        float(answer.probability[0]),
        float(answer.action[0][0]),
        float(headings[best]),
        float(answer.probability[1 + best]),
        steps,
    )
