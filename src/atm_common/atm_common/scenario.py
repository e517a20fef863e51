"""Scenario files: YAML in the units people use, converted to SI and ENU at load.

The format is documented in the README ("Scenario files"). ``load_scenario(source)``
reads a file, or an embedded scenario by name (``embedded_scenario_names()``: ``default``,
``thesis_conflicts``); ``default_scenario()`` reads the default one shipped with the package.

En-route aircraft fly flight plans: a route over the scenario's named ``waypoints``, or,
for an aircraft without a route, one generated exit waypoint ``<CALLSIGN>X`` where its
initial heading meets the domain boundary.
"""

from __future__ import annotations

import importlib.resources
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from .airspace import (
    JFK_TYPE_PROBABILITIES,
    AirspaceGraph,
    ArrivalSpec,
    Edge,
    WakeCategory,
    generate_arrivals,
)
from .units import FOOT, KILOMETRE, KNOT, MINUTE, compass_to_yaw, parse_clock, wrap_angle
from .weather import StormCell, ellipse_shape_matrix
from .wind import PolynomialWind, WindModel, n_coefficients


class ScenarioError(ValueError):
    """A scenario file that cannot be used, with the reason."""


@dataclass(frozen=True)
class FlightEnvelope:
    """Limits a command must respect (SI).

    Attributes:
        min_speed, max_speed: true airspeed of en-route aircraft [m/s].
        max_turn_rate: |turn rate| [rad/s].
        standard_turn_rate: turn rate used to fly a HEADING command [rad/s].
        min_altitude, max_altitude: [m].
        vertical_rate: climb and descent rate of an ALTITUDE command [m/s].
        arrival_speed_range: (low, high) fractions of an edge's nominal speed.
        max_holds: most holding patterns one HOLD command may ask for.
    """

    min_speed: float = 100 * KNOT
    max_speed: float = 520 * KNOT
    max_turn_rate: float = np.radians(3.0)
    standard_turn_rate: float = np.radians(1.5)
    min_altitude: float = 0.0
    max_altitude: float = 45000 * FOOT
    vertical_rate: float = 2000 * FOOT / MINUTE
    arrival_speed_range: tuple[float, float] = (0.7, 1.3)
    max_holds: int = 10


@dataclass(frozen=True)
class EnRouteSpec:
    """An en-route aircraft flown by unicycle kinematics (Eq. 3.29, 4.16) along its flight plan.

    Attributes:
        callsign, icao_type, wake_category: identification.
        position: ENU (east, north, altitude) [m].
        heading: ENU yaw [rad].
        airspeed: true airspeed [m/s].
        spawn_time: sim time it appears [s].
        mass: [kg], or None for the type's default.
        route: flight-plan waypoints in flying order, (name, ENU (east, north) (2,) [m]);
            empty = one exit waypoint generated where the heading meets the domain boundary.
        requested_altitude: flight-plan level [m], None = the initial altitude.
        requested_speed: flight-plan true airspeed [m/s], None = the initial airspeed.
    """

    callsign: str
    icao_type: str
    wake_category: WakeCategory
    position: np.ndarray
    heading: float
    airspeed: float
    spawn_time: float
    mass: float | None = None
    route: tuple[tuple[str, np.ndarray], ...] = ()
    requested_altitude: float | None = None
    requested_speed: float | None = None


@dataclass(frozen=True)
class WeatherSpec:
    """Weather cells and how they are observed.

    Attributes:
        cells: nominal cells at the scenario start.
        forecast_period: a new forecast is issued every forecast_period [s].
        forecast_step: spacing of the forecast's snapshots [s].
        forecast_horizon: last lead time of a forecast [s].
        truth_period: the truth is published every truth_period [s].
        rotation_period: the true cells' rotation is redrawn every rotation_period [s].
    """

    cells: tuple[StormCell, ...] = ()
    forecast_period: float = 300.0
    forecast_step: float = 300.0
    forecast_horizon: float = 1800.0
    truth_period: float = 10.0
    rotation_period: float = 60.0


@dataclass(frozen=True)
class ArrivalSpecs:
    """Arrival traffic on the terminal-area graph.

    Attributes:
        graph: the airspace graph.
        aircraft: arrivals sorted by entry time.
        default_runway: designator every arrival lands on unless commanded otherwise.
        entry_altitude: altitude at the entry fixes [m].
        holding_time: duration of one holding pattern [s].
        airport: ENU (east, north) of the airport reference point [m].
    """

    graph: AirspaceGraph
    aircraft: tuple[ArrivalSpec, ...]
    default_runway: str
    entry_altitude: float
    holding_time: float
    airport: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """A whole scenario in SI units and ENU coordinates.

    Attributes:
        name: scenario name.
        start_time: sim time of the start, seconds since midnight [s].
        duration: [s].
        frame_id: ENU frame name used in message headers.
        domain: (east_min, east_max, north_min, north_max) [m]; en-route aircraft leaving it are
            removed.
        envelope: command limits.
        wind: wind model.
        turn_rate_noise_std: actuator noise on the turn rate, drawn every wind sample period
            [rad/s].
        en_route: en-route aircraft.
        weather: weather cells.
        arrivals: arrival traffic, or None.
        waypoints: named en-route waypoints, name -> ENU (east, north) (2,) [m] (the names a
            ROUTE command for an en-route aircraft may use).
    """

    name: str
    start_time: float
    duration: float
    frame_id: str
    domain: tuple[float, float, float, float]
    envelope: FlightEnvelope
    wind: WindModel
    turn_rate_noise_std: float
    en_route: tuple[EnRouteSpec, ...]
    weather: WeatherSpec
    arrivals: ArrivalSpecs | None
    waypoints: dict[str, np.ndarray] = field(default_factory=dict, compare=False)
    source: str = field(default="", compare=False)

    @property
    def end_time(self) -> float:
        return self.start_time + self.duration


def _number(section: dict, key: str, default: Any = None, *, where: str) -> float:
    value = section.get(key, default)
    if value is None:
        raise ScenarioError(f"{where}: '{key}' is required")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: '{key}' must be a number, got {value!r}") from None
    if not np.isfinite(number):
        raise ScenarioError(f"{where}: '{key}' must be finite, got {value!r}")
    return number


def _vector(
    section: dict, key: str, length: int, *, where: str, default: Any = None
) -> np.ndarray:
    value = section.get(key, default)
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: '{key}' must be a list of {length} numbers") from None
    if array.shape != (length,) or not np.all(np.isfinite(array)):
        raise ScenarioError(
            f"{where}: '{key}' must be a list of {length} finite numbers, got {value!r}"
        )
    return array


def _wake(value: Any, *, where: str) -> WakeCategory:
    try:
        return WakeCategory[str(value).upper()]
    except KeyError:
        raise ScenarioError(
            f"{where}: wake category must be one of {[c.name for c in WakeCategory]}, got "
            f"{value!r}"
        ) from None


def _clock(value: Any, *, where: str) -> float:
    try:
        return parse_clock(value)
    except ValueError as error:
        raise ScenarioError(f"{where}: {error}") from None


def _parse_envelope(section: dict) -> FlightEnvelope:
    where = "envelope"
    default = FlightEnvelope()
    speeds = _vector(
        section,
        "speed_kt",
        2,
        where=where,
        default=[default.min_speed / KNOT, default.max_speed / KNOT],
    )
    altitudes = _vector(
        section, "altitude_ft", 2, where=where, default=[0.0, default.max_altitude / FOOT]
    )
    arrival_range = _vector(
        section,
        "arrival_speed_fraction",
        2,
        where=where,
        default=list(default.arrival_speed_range),
    )
    envelope = FlightEnvelope(
        min_speed=speeds[0] * KNOT,
        max_speed=speeds[1] * KNOT,
        max_turn_rate=np.radians(_number(section, "max_turn_rate_deg_s", 3.0, where=where)),
        standard_turn_rate=np.radians(
            _number(section, "standard_turn_rate_deg_s", 1.5, where=where)
        ),
        min_altitude=altitudes[0] * FOOT,
        max_altitude=altitudes[1] * FOOT,
        vertical_rate=_number(section, "vertical_rate_ft_min", 2000.0, where=where)
        * FOOT
        / MINUTE,
        arrival_speed_range=(float(arrival_range[0]), float(arrival_range[1])),
        max_holds=int(_number(section, "max_holds", 10, where=where)),
    )
    if not (
        0 < envelope.min_speed < envelope.max_speed
        and envelope.min_altitude < envelope.max_altitude
        and 0 < envelope.standard_turn_rate <= envelope.max_turn_rate
        and envelope.vertical_rate > 0
        and 0 < envelope.arrival_speed_range[0] < 1 < envelope.arrival_speed_range[1]
        and envelope.max_holds >= 0
    ):
        raise ScenarioError(f"envelope: inconsistent limits {envelope}")
    return envelope


def _parse_wind(
    section: dict, start_time: float, domain: tuple[float, float, float, float]
) -> WindModel:
    where = "wind"
    keyframes_raw = section.get("keyframes") or [
        {"time": start_time, "speed_kt": 0.0, "from_deg": 0.0}
    ]
    degree = max(int(k.get("degree", 0)) for k in keyframes_raw)
    size = n_coefficients(degree)
    times, keyframes = [], []
    for index, raw in enumerate(keyframes_raw):
        here = f"wind.keyframes[{index}]"
        times.append(_clock(raw.get("time", start_time), where=here))
        east = np.zeros(size)
        north = np.zeros(size)
        if "east_kt" in raw or "north_kt" in raw:
            for target, key in ((east, "east_kt"), (north, "north_kt")):
                try:
                    values = np.asarray(raw.get(key, [0.0]), dtype=float) * KNOT
                except (TypeError, ValueError):
                    raise ScenarioError(f"{here}: '{key}' must be a list of numbers") from None
                if values.size > size or not np.all(np.isfinite(values)):
                    raise ScenarioError(
                        f"{here}: '{key}' has more than {size} coefficients or a non-finite one"
                    )
                target[: values.size] = values
        else:
            speed = _number(raw, "speed_kt", where=here) * KNOT
            # Wind "from" a compass direction blows towards the opposite one.
            towards = compass_to_yaw(_number(raw, "from_deg", where=here) + 180.0)
            east[0], north[0] = speed * np.cos(towards), speed * np.sin(towards)
        keyframes.append(PolynomialWind(degree, east, north))
    origin = _vector(section, "origin_km", 2, where=where, default=[0.0, 0.0]) * KILOMETRE
    try:
        return WindModel(
            origin=(float(origin[0]), float(origin[1])),
            length_scale=_number(section, "length_scale_km", 100.0, where=where) * KILOMETRE,
            domain=domain,
            keyframe_times=np.array(times),
            keyframes=tuple(keyframes),
            forecast_std=_number(section, "forecast_std_kt", 0.0, where=where) * KNOT,
            sigma=_number(section, "sigma_km_per_min", 0.0, where=where) * KILOMETRE / MINUTE,
            beta=_number(section, "beta_per_km", 0.1, where=where) / KILOMETRE,
            sample_period=_number(section, "sample_period_min", 0.1, where=where) * MINUTE,
        )
    except ValueError as error:
        raise ScenarioError(f"{where}: {error}") from None


def _parse_cell(raw: dict, index: int) -> StormCell:
    where = f"weather.cells[{index}]"
    noise = raw.get("center_noise_km2_per_min", 0.0)
    try:
        noise_matrix = np.asarray(noise, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(
            f"{where}: 'center_noise_km2_per_min' must be a number or a 2x2 matrix"
        ) from None
    if noise_matrix.ndim == 0:
        noise_matrix = float(noise_matrix) * np.eye(2)
    try:
        return StormCell(
            cell_id=int(raw.get("id", index + 1)),
            center=_vector(raw, "center_km", 2, where=where) * KILOMETRE,
            altitude=_number(raw, "altitude_ft", 0.0, where=where) * FOOT,
            shape_matrix=ellipse_shape_matrix(
                tuple(_vector(raw, "semi_axes_km", 2, where=where) * KILOMETRE),
                float(compass_to_yaw(_number(raw, "orientation_deg", 90.0, where=where))),
            ),
            drift=_vector(raw, "drift_kt", 2, where=where, default=[0.0, 0.0]) * KNOT,
            diffusion=noise_matrix.reshape(2, 2) * KILOMETRE**2 / MINUTE,
            rotation_bound=np.radians(_number(raw, "rotation_bound_deg", 0.0, where=where)),
            protected_radius=_number(raw, "protected_radius_km", 0.0, where=where) * KILOMETRE,
            vertical_semi_axis=_number(raw, "vertical_semi_axis_ft", 0.0, where=where) * FOOT,
        )
    except ValueError as error:
        raise ScenarioError(f"{where}: {error}") from None


def _parse_weather(section: dict) -> WeatherSpec:
    where = "weather"
    spec = WeatherSpec(
        cells=tuple(_parse_cell(raw, i) for i, raw in enumerate(section.get("cells") or [])),
        forecast_period=_number(section, "forecast_period_min", 5.0, where=where) * MINUTE,
        forecast_step=_number(section, "forecast_step_min", 5.0, where=where) * MINUTE,
        forecast_horizon=_number(section, "forecast_horizon_min", 30.0, where=where) * MINUTE,
        truth_period=_number(section, "truth_period_s", 10.0, where=where),
        rotation_period=_number(section, "rotation_period_min", 1.0, where=where) * MINUTE,
    )
    if (
        min(spec.forecast_period, spec.forecast_step, spec.truth_period, spec.rotation_period) <= 0
        or spec.forecast_horizon < 0
    ):
        raise ScenarioError("weather: periods must be positive and the horizon non-negative")
    if len({c.cell_id for c in spec.cells}) != len(spec.cells):
        raise ScenarioError("weather: cell ids must be unique")
    return spec


def _parse_graph(section: dict) -> AirspaceGraph:
    where = "arrivals.graph"
    nodes = section.get("nodes_km") or {}
    if not nodes:
        raise ScenarioError(f"{where}: 'nodes_km' is required")
    positions = {
        str(name): _vector(nodes, name, 2, where=f"{where}.nodes_km") * KILOMETRE for name in nodes
    }
    edges = {}
    for index, raw in enumerate(section.get("edges") or []):
        here = f"{where}.edges[{index}]"
        start, end = str(raw.get("from")), str(raw.get("to"))
        if start not in positions or end not in positions:
            raise ScenarioError(f"{here}: unknown node in {start}->{end}")
        straight = float(np.linalg.norm(positions[end] - positions[start]))
        length = _number(raw, "length_km", straight / KILOMETRE, where=here) * KILOMETRE
        edges[(start, end)] = Edge(
            start, end, length, _number(raw, "speed_factor", 1.0, where=here)
        )
    runways = {
        str(node): tuple(str(d) for d in designators)
        for node, designators in (section.get("runways") or {}).items()
    }
    try:
        return AirspaceGraph(
            positions, edges, runways, tuple(str(n) for n in section.get("entry_nodes") or [])
        )
    except ValueError as error:
        raise ScenarioError(f"{where}: {error}") from None


def _parse_arrivals(section: dict, rng: np.random.Generator) -> ArrivalSpecs:
    where = "arrivals"
    graph = _parse_graph(section.get("graph") or {})
    aircraft: list[ArrivalSpec] = []
    traffic = section.get("traffic")
    if traffic:
        probabilities_raw = traffic.get("type_probabilities")
        probabilities = (
            {_wake(k, where=f"{where}.traffic"): float(v) for k, v in probabilities_raw.items()}
            if probabilities_raw
            else dict(JFK_TYPE_PROBABILITIES)
        )
        try:
            aircraft.extend(
                generate_arrivals(
                    counts_per_interval=[int(c) for c in traffic.get("counts", [])],
                    interval=_number(traffic, "interval_min", 15.0, where=f"{where}.traffic")
                    * MINUTE,
                    start_time=_clock(traffic.get("start", "00:00"), where=f"{where}.traffic"),
                    type_probabilities=probabilities,
                    entry_nodes=graph.entry_nodes,
                    rng=rng,
                    callsign_prefix=str(traffic.get("callsign_prefix", "ARR")),
                )
            )
        except ValueError as error:
            raise ScenarioError(f"{where}.traffic: {error}") from None
    for index, raw in enumerate(section.get("aircraft") or []):
        here = f"{where}.aircraft[{index}]"
        if "callsign" not in raw:
            raise ScenarioError(f"{here}: 'callsign' is required")
        wake = _wake(raw.get("wake", "LARGE"), where=here)
        entry = str(raw.get("entry_node"))
        if entry not in graph.positions:
            raise ScenarioError(f"{here}: unknown entry node {entry!r}")
        aircraft.append(
            ArrivalSpec(
                str(raw["callsign"]),
                wake,
                str(raw.get("type", "A320")),
                entry,
                _clock(raw.get("entry_time"), where=here),
            )
        )
    default_runway = str(section.get("default_runway", ""))
    runway_node = graph.runway_node_of(default_runway)
    if runway_node is None:
        raise ScenarioError(
            f"{where}: default_runway {default_runway!r} is not a runway of the graph"
        )
    for spec in aircraft:
        if graph.shortest_route(spec.entry_node, runway_node) is None:
            raise ScenarioError(
                f"{where}: no route from {spec.entry_node} to runway {default_runway}"
            )
    if len({a.callsign for a in aircraft}) != len(aircraft):
        raise ScenarioError(f"{where}: callsigns must be unique")
    holding_time = _number(section, "holding_time_min", 3.0, where=where) * MINUTE
    if holding_time <= 0:
        raise ScenarioError(f"{where}: 'holding_time_min' must be positive")
    return ArrivalSpecs(
        graph=graph,
        aircraft=tuple(sorted(aircraft, key=lambda a: a.entry_time)),
        default_runway=default_runway,
        entry_altitude=_number(section, "entry_altitude_ft", 11000.0, where=where) * FOOT,
        holding_time=holding_time,
        airport=_vector(section, "airport_km", 2, where=where, default=[0.0, 0.0]) * KILOMETRE,
    )


def _parse_waypoints(section: Any) -> dict[str, np.ndarray]:
    """The top-level ``waypoints`` mapping {NAME: [east_km, north_km]} -> name -> ENU (2,) [m]."""
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise ScenarioError("waypoints: must be a mapping NAME: [east_km, north_km]")
    waypoints = {}
    for raw_name in section:
        name = "" if raw_name is None else str(raw_name).strip()
        if not name:
            raise ScenarioError(f"waypoints: empty waypoint name (key {raw_name!r})")
        waypoints[name] = _vector(section, raw_name, 2, where=f"waypoints.{name}") * KILOMETRE
    return waypoints


def _parse_route(
    raw: dict, waypoints: dict[str, np.ndarray], *, where: str
) -> tuple[tuple[str, np.ndarray], ...]:
    """An aircraft's ``route: [NAME, ...]`` -> ((name, ENU (2,) [m]), ...), names checked against
    ``waypoints``."""
    names = raw.get("route")
    if names is None:
        return ()
    if isinstance(names, str) or not isinstance(names, list) or not names:
        raise ScenarioError(
            f"{where}: 'route' must be a non-empty list of waypoint names, got {names!r}"
        )
    route: list[tuple[str, np.ndarray]] = []
    for index, value in enumerate(names):
        name = "" if value is None else str(value).strip()
        if not name:
            raise ScenarioError(f"{where}.route[{index}]: empty waypoint name")
        if name not in waypoints:
            raise ScenarioError(
                f"{where}.route[{index}]: unknown waypoint {name!r} (not in 'waypoints')"
            )
        if route and route[-1][0] == name:
            raise ScenarioError(
                f"{where}.route[{index}]: waypoint {name!r} repeats the one before it"
            )
        route.append((name, waypoints[name].copy()))
    return tuple(route)


def exit_waypoint(
    callsign: str, position: np.ndarray, heading: float, domain: tuple[float, float, float, float]
) -> tuple[str, np.ndarray]:
    """The generated exit waypoint of an aircraft without a route.

    Args:
        callsign: names the waypoint ``<callsign>X``.
        position: ENU start (east, north[, altitude]) [m].
        heading: ENU yaw [rad] of the ray from the start.
        domain: (east_min, east_max, north_min, north_max) [m].

    Returns:
        (name, ENU (east, north) (2,) [m]) where the ray meets the domain boundary (the
        start itself when it lies on or beyond the boundary in that direction).
    """
    start = np.asarray(position[:2], dtype=float)
    direction = np.array([np.cos(heading), np.sin(heading)])
    bounds = ((domain[0], domain[1]), (domain[2], domain[3]))
    reach = np.inf
    for axis, (low, high) in enumerate(bounds):
        if abs(direction[axis]) > 1e-12:
            far = high if direction[axis] > 0 else low
            reach = min(reach, (far - start[axis]) / direction[axis])
    return f"{callsign}X", start + max(float(reach), 0.0) * direction


def _parse_en_route(
    entries: list,
    start_time: float,
    waypoints: dict[str, np.ndarray],
    domain: tuple[float, float, float, float],
) -> tuple[EnRouteSpec, ...]:
    aircraft = []
    for index, raw in enumerate(entries or []):
        where = f"en_route[{index}]"
        if "callsign" not in raw:
            raise ScenarioError(f"{where}: 'callsign' is required")
        callsign = str(raw["callsign"]).strip()
        if not callsign:
            raise ScenarioError(f"{where}: empty callsign")
        position = _vector(raw, "position_km", 2, where=where) * KILOMETRE
        route = _parse_route(raw, waypoints, where=where)
        if raw.get("heading_deg") is None and route:
            # Without a heading, it starts on course to its first waypoint.
            offset = route[0][1] - position
            heading = float(np.arctan2(offset[1], offset[0])) if np.hypot(*offset) > 0 else 0.0
        else:
            heading = float(compass_to_yaw(_number(raw, "heading_deg", where=where)))
        altitude = _number(raw, "altitude_ft", where=where) * FOOT
        airspeed = _number(raw, "speed_kt", where=where) * KNOT
        if not route:
            route = (exit_waypoint(callsign, position, heading, domain),)
        aircraft.append(
            EnRouteSpec(
                callsign=callsign,
                icao_type=str(raw.get("type", "A320")),
                wake_category=_wake(raw.get("wake", "LARGE"), where=where),
                position=np.array([position[0], position[1], altitude]),
                heading=float(wrap_angle(heading)),
                airspeed=airspeed,
                spawn_time=_clock(raw.get("spawn", start_time), where=where),
                mass=_number(raw, "mass_kg", where=where)
                if raw.get("mass_kg") is not None
                else None,
                route=route,
                requested_altitude=_number(
                    raw, "requested_altitude_ft", altitude / FOOT, where=where
                )
                * FOOT,
                requested_speed=_number(raw, "requested_speed_kt", airspeed / KNOT, where=where)
                * KNOT,
            )
        )
    if len({a.callsign for a in aircraft}) != len(aircraft):
        raise ScenarioError("en_route: callsigns must be unique")
    return tuple(aircraft)


def parse_scenario(document: dict, seed: int = 0, source: str = "") -> Scenario:
    """Build a Scenario from a parsed YAML document.

    Args:
        document: the YAML mapping.
        seed: seeds the random parts of the file (generated arrival traffic).
        source: where the document came from, for messages.

    Raises:
        ScenarioError: with the place and the reason of the first problem found.
    """
    if not isinstance(document, dict):
        raise ScenarioError("a scenario file must hold a YAML mapping")
    start_time = _clock(document.get("start_time", "00:00"), where="start_time")
    domain_values = (
        _vector(document, "domain_km", 4, where="scenario", default=[-1000, 1000, -1000, 1000])
        * KILOMETRE
    )
    east_min, east_max, north_min, north_max = (float(v) for v in domain_values)
    domain = (east_min, east_max, north_min, north_max)
    if not (domain[0] < domain[1] and domain[2] < domain[3]):
        raise ScenarioError(
            "domain_km must be [east_min, east_max, north_min, north_max] with min < max"
        )
    rng = np.random.default_rng([seed, 0x5CE7A])
    arrivals_section = document.get("arrivals")
    waypoints = _parse_waypoints(document.get("waypoints"))
    scenario = Scenario(
        name=str(document.get("name", pathlib.Path(source).stem or "scenario")),
        start_time=start_time,
        duration=_number(document, "duration_min", where="scenario") * MINUTE,
        frame_id=str(document.get("frame_id", "map")),
        domain=domain,
        envelope=_parse_envelope(document.get("envelope") or {}),
        wind=_parse_wind(document.get("wind") or {}, start_time, domain),
        turn_rate_noise_std=_number(
            document.get("actuator_noise") or {},
            "turn_rate_std_rad_per_min",
            0.0,
            where="actuator_noise",
        )
        / MINUTE,
        en_route=_parse_en_route(document.get("en_route") or [], start_time, waypoints, domain),
        weather=_parse_weather(document.get("weather") or {}),
        arrivals=_parse_arrivals(arrivals_section, rng) if arrivals_section else None,
        waypoints=waypoints,
        source=source,
    )
    if scenario.duration <= 0:
        raise ScenarioError("duration_min must be positive")
    return scenario


def embedded_scenario_names() -> list[str]:
    """Names of the scenarios shipped with the package (``default``, ``thesis_conflicts``, ...)."""
    folder = importlib.resources.files("atm_common") / "scenarios"
    return sorted(
        entry.name[: -len(".yaml")] for entry in folder.iterdir() if entry.name.endswith(".yaml")
    )


def embedded_scenario_path(name: str) -> pathlib.Path:
    """Path of the embedded scenario ``name``; raises ScenarioError for an unknown name."""
    if name not in embedded_scenario_names():
        raise ScenarioError(
            f"no embedded scenario {name!r}; embedded: {', '.join(embedded_scenario_names())}"
        )
    return pathlib.Path(
        str(importlib.resources.files("atm_common") / "scenarios" / f"{name}.yaml")
    )


def resolve_scenario(source: str | pathlib.Path) -> pathlib.Path:
    """A scenario file path, or the path of an embedded scenario given by name.

    An existing file wins; otherwise a bare name (no directory, no ``.yaml``) is looked up among
    the embedded scenarios; an empty string is the default scenario.
    """
    text = str(source)
    if text == "":
        return default_scenario_path()
    path = pathlib.Path(text)
    if (
        not path.exists()
        and path.name == text
        and not text.endswith((".yaml", ".yml"))
        and text in embedded_scenario_names()
    ):
        return embedded_scenario_path(text)
    return path


def load_scenario(source: str | pathlib.Path, seed: int = 0) -> Scenario:
    """Read and convert a scenario file, or an embedded scenario by name; raises ScenarioError with
    the reason.

    Args:
        source: a YAML file path, or the name of an embedded scenario
            (``embedded_scenario_names()``).
        seed: seeds the random parts of the file (generated arrival traffic).
    """
    path = resolve_scenario(source)
    return parse_scenario(_read_yaml(path, "scenario"), seed=seed, source=str(path))


def _read_yaml(path: pathlib.Path, what: str) -> Any:
    """The YAML document of ``path``; ScenarioError naming ``what`` and the file if unreadable or
    invalid."""
    try:
        return yaml.safe_load(path.read_text())
    except OSError as error:
        raise ScenarioError(f"cannot read {what} {path}: {error.strerror}") from None
    except yaml.YAMLError as error:
        raise ScenarioError(f"{what} {path} is not valid YAML: {error}") from None


@dataclass(frozen=True)
class TerminalArea:
    """The configuration a runway manager needs: a scenario file's ``arrivals`` section without its
    traffic.

    Attributes:
        name: the file's scenario name.
        frame_id: ENU frame name of the positions.
        arrivals: graph, default runway, entry altitude, holding time and airport; ``aircraft``
            empty.
    """

    name: str
    frame_id: str
    arrivals: ArrivalSpecs


def load_terminal_area(source: str | pathlib.Path) -> TerminalArea:
    """The terminal area of a scenario file (or embedded scenario); its arrival traffic is not
    read.

    Raises:
        ScenarioError: unreadable file, no ``arrivals`` section, or an invalid graph.
    """
    path = resolve_scenario(source)
    document = _read_yaml(path, "terminal area")
    if not isinstance(document, dict) or not isinstance(document.get("arrivals"), dict):
        raise ScenarioError(
            f"{path} has no 'arrivals' section (the terminal-area graph and runways)"
        )
    section = {
        key: value
        for key, value in document["arrivals"].items()
        if key not in ("traffic", "aircraft")
    }
    arrivals = _parse_arrivals(section, np.random.default_rng(0))
    return TerminalArea(
        str(document.get("name", path.stem)), str(document.get("frame_id", "map")), arrivals
    )


def default_scenario_path() -> pathlib.Path:
    """Path of the embedded default scenario."""
    return embedded_scenario_path("default")


def default_scenario(seed: int = 0) -> Scenario:
    """The embedded default scenario: en-route jets on routes with conflicts, a drifting storm, JFK
    arrivals."""
    return load_scenario(default_scenario_path(), seed=seed)
