"""Conversions between the core records of atm_common and atm_msgs messages."""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import Header

from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    FlightPlanArray,
    WeatherCell,
    WeatherForecast,
    WeatherSnapshot,
    WindField,
    WindPolynomial,
)
from atm_msgs.msg import FlightPlan as FlightPlanMessage
from atm_msgs.msg import Waypoint as WaypointMessage

from .aircraft import AircraftSnapshot, Command
from .airspace import WakeCategory
from .flight_plan import FlightKind, FlightPlan
from .weather import StormCell
from .wind import PolynomialWind, WindModel


def to_time(seconds: float) -> Time:
    """Sim time [s] -> builtin_interfaces/Time."""
    whole = math.floor(seconds)
    nanoseconds = int(round((seconds - whole) * 1e9))
    if nanoseconds >= 1_000_000_000:
        whole, nanoseconds = whole + 1, nanoseconds - 1_000_000_000
    return Time(sec=int(whole), nanosec=nanoseconds)


def from_time(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def header(seconds: float, frame_id: str) -> Header:
    return Header(stamp=to_time(seconds), frame_id=frame_id)


class StateArrayBuilder:
    """Builds AircraftStateArray messages, reusing one AircraftState object per callsign.

    Creating a message object costs far more than setting its fields, and a state
    stream of hundreds of aircraft is published many times per wall second when the
    simulation runs faster than real time.
    """

    def __init__(self, frame_id: str) -> None:
        self.frame_id = frame_id
        self._states: dict[str, AircraftState] = {}

    def build(self, snapshots: list[AircraftSnapshot], seconds: float) -> AircraftStateArray:
        """Aircraft snapshots at sim time ``seconds`` -> AircraftStateArray."""
        states = []
        for s in snapshots:
            state = self._states.get(s.callsign)
            if state is None:
                state = self._states[s.callsign] = AircraftState(
                    callsign=s.callsign,
                    wake_category=s.wake_category,
                    icao_type=s.icao_type,
                    entry_time=s.entry_time,
                )
            position, velocity = state.position, state.ground_velocity
            position.x, position.y, position.z = s.position
            velocity.x, velocity.y, velocity.z = s.ground_velocity
            state.true_airspeed = s.true_airspeed
            state.heading = s.heading
            state.turn_rate = s.turn_rate
            state.flight_path_angle = s.flight_path_angle
            state.mass = s.mass
            state.flight_mode = s.flight_mode
            state.edge_from = s.edge_from
            state.edge_to = s.edge_to
            state.edge_progress = s.edge_progress
            state.route = list(s.route)
            state.holds_remaining = min(s.holds_remaining, 255)
            state.runway = s.runway
            states.append(state)
        if len(self._states) > 2 * len(snapshots) + 64:
            live = {s.callsign for s in snapshots}
            self._states = {c: m for c, m in self._states.items() if c in live}
        return AircraftStateArray(header=header(seconds, self.frame_id), aircraft=states)


def command_from_message(message: AircraftCommand) -> Command:
    """AircraftCommand -> core Command (values are checked by the engine)."""
    return Command(
        callsign=message.callsign,
        command_type=int(message.command_type),
        turn_rate=message.turn_rate,
        heading=message.heading,
        airspeed=message.airspeed,
        altitude=message.altitude,
        holds=int(message.holds),
        node=message.node,
        route=tuple(message.route),
        runway=message.runway,
    )


def weather_cell(cell: StormCell) -> WeatherCell:
    return WeatherCell(
        id=int(cell.cell_id),
        center=Point(x=float(cell.center[0]), y=float(cell.center[1]), z=float(cell.altitude)),
        shape_matrix=[float(v) for v in cell.shape_matrix.ravel()],
        center_drift=Vector3(x=float(cell.drift[0]), y=float(cell.drift[1]), z=0.0),
        center_diffusion=[float(v) for v in cell.diffusion.ravel()],
        rotation_bound=float(cell.rotation_bound),
        protected_radius=float(cell.protected_radius),
        vertical_semi_axis=float(cell.vertical_semi_axis),
    )


def cell_from_message(message: WeatherCell) -> StormCell:
    """WeatherCell -> core StormCell (raises ValueError on an invalid cell)."""
    return StormCell(
        cell_id=int(message.id),
        center=np.array([message.center.x, message.center.y]),
        altitude=message.center.z,
        shape_matrix=np.asarray(message.shape_matrix, dtype=float).reshape(2, 2),
        drift=np.array([message.center_drift.x, message.center_drift.y]),
        diffusion=np.asarray(message.center_diffusion, dtype=float).reshape(2, 2),
        rotation_bound=message.rotation_bound,
        protected_radius=message.protected_radius,
        vertical_semi_axis=message.vertical_semi_axis,
    )


def weather_forecast(
    times: list[float] | np.ndarray,
    snapshots: list[list[StormCell]],
    issue_time: float,
    forecast_id: int,
    step: float,
    frame_id: str,
) -> WeatherForecast:
    """Cells at valid times -> WeatherForecast."""
    return WeatherForecast(
        header=header(issue_time, frame_id),
        forecast_id=forecast_id,
        step=float(step),
        snapshots=[
            WeatherSnapshot(valid_time=to_time(t), cells=[weather_cell(c) for c in cells])
            for t, cells in zip(times, snapshots)
        ],
    )


def wind_field(model: WindModel, seconds: float, frame_id: str) -> WindField:
    """The wind now (and its forecast keyframes ahead) -> WindField."""
    future = [(t, k) for t, k in zip(model.keyframe_times, model.keyframes) if t > seconds]
    entries = [(seconds, model.polynomial_at(seconds))] + future
    east_min, east_max, north_min, north_max = model.domain
    return WindField(
        header=header(seconds, frame_id),
        origin_east=float(model.origin[0]),
        origin_north=float(model.origin[1]),
        length_scale=float(model.length_scale),
        east_min=float(east_min),
        east_max=float(east_max),
        north_min=float(north_min),
        north_max=float(north_max),
        forecast=[
            WindPolynomial(
                valid_time=to_time(t),
                degree=p.degree,
                east_coefficients=[float(c) for c in p.east_coefficients],
                north_coefficients=[float(c) for c in p.north_coefficients],
            )
            for t, p in entries
        ],
        forecast_std=float(model.forecast_std),
        sigma=float(model.sigma),
        beta=float(model.beta),
        sample_period=float(model.sample_period),
    )


def wind_from_message(message: WindField) -> WindModel:
    """WindField -> core WindModel whose keyframes are the message's forecast entries.

    Raises:
        ValueError: a field is non-finite, the forecast is empty or its times do not increase.
    """
    keyframes = tuple(
        PolynomialWind(
            int(entry.degree),
            np.asarray(entry.east_coefficients, dtype=float),
            np.asarray(entry.north_coefficients, dtype=float),
        )
        for entry in message.forecast
    )
    scalars = [
        message.origin_east,
        message.origin_north,
        message.length_scale,
        message.east_min,
        message.east_max,
        message.north_min,
        message.north_max,
        message.forecast_std,
        message.sigma,
        message.beta,
        message.sample_period,
    ]
    if not all(math.isfinite(v) for v in scalars):
        raise ValueError("wind field has a non-finite parameter")
    return WindModel(
        origin=(message.origin_east, message.origin_north),
        length_scale=message.length_scale,
        domain=(message.east_min, message.east_max, message.north_min, message.north_max),
        keyframe_times=np.array([from_time(entry.valid_time) for entry in message.forecast]),
        keyframes=keyframes,
        forecast_std=message.forecast_std,
        sigma=message.sigma,
        beta=message.beta,
        sample_period=message.sample_period,
    )


#: Most snapshots in a forecast, and cells in a snapshot, that a node takes: the work a forecast
#: makes (tables, obstacle checks) grows with both, and a real forecast has tens of cells.
MAX_FORECAST_SNAPSHOTS = 100
MAX_FORECAST_CELLS = 200


def forecast_from_message(message: WeatherForecast) -> tuple[np.ndarray, list[list[StormCell]]]:
    """WeatherForecast -> (valid times [s], cells at each time).

    Raises:
        ValueError: an invalid cell, snapshots out of order, or more than MAX_FORECAST_SNAPSHOTS
            snapshots or MAX_FORECAST_CELLS cells in one.
    """
    if len(message.snapshots) > MAX_FORECAST_SNAPSHOTS:
        raise ValueError(f"{len(message.snapshots)} snapshots, more than {MAX_FORECAST_SNAPSHOTS}")
    largest = max((len(snapshot.cells) for snapshot in message.snapshots), default=0)
    if largest > MAX_FORECAST_CELLS:
        raise ValueError(f"{largest} cells in a snapshot, more than {MAX_FORECAST_CELLS}")
    times = np.array([from_time(snapshot.valid_time) for snapshot in message.snapshots])
    if np.any(np.diff(times) < 0):
        raise ValueError("weather snapshots must be ordered by valid time")
    return times, [
        [cell_from_message(cell) for cell in snapshot.cells] for snapshot in message.snapshots
    ]


def flight_plan_message(plan: FlightPlan) -> FlightPlanMessage:
    """Core FlightPlan -> atm_msgs/FlightPlan."""
    return FlightPlanMessage(
        callsign=plan.callsign,
        icao_type=plan.icao_type,
        wake_category=int(plan.wake_category),
        kind=int(plan.kind),
        route=[
            WaypointMessage(name=name, position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])))
            for name, p in plan.route
        ],
        requested_altitude=float(plan.requested_altitude),
        requested_speed=float(plan.requested_speed),
        entry_fix=plan.entry_fix,
        expected_entry_time=float(plan.expected_entry_time),
        destination_node=plan.destination_node,
        runway=plan.runway,
    )


def flight_plan_array(plans: list[FlightPlan], seconds: float, frame_id: str) -> FlightPlanArray:
    """Flight plans issued at sim time ``seconds`` [s] -> FlightPlanArray (positions in ENU frame
    ``frame_id``)."""
    return FlightPlanArray(
        header=header(seconds, frame_id), plans=[flight_plan_message(p) for p in plans]
    )


def flight_plan_from_message(message: FlightPlanMessage) -> FlightPlan:
    """atm_msgs/FlightPlan -> core FlightPlan.

    Raises:
        ValueError: empty callsign or waypoint name, unknown kind or wake category, a
            non-finite position, level, speed or entry time.
    """
    where = f"flight plan {message.callsign!r}"
    if not message.callsign:
        raise ValueError("flight plan without a callsign")
    if message.kind not in {int(k) for k in FlightKind}:
        raise ValueError(f"{where}: unknown kind {message.kind}")
    if message.wake_category not in {int(c) for c in WakeCategory}:
        raise ValueError(f"{where}: unknown wake category {message.wake_category}")
    route = []
    for index, waypoint in enumerate(message.route):
        position = np.array(
            [waypoint.position.x, waypoint.position.y, waypoint.position.z], dtype=float
        )
        if not waypoint.name:
            raise ValueError(f"{where}: waypoint {index} has no name")
        if not np.all(np.isfinite(position)):
            raise ValueError(f"{where}: waypoint {waypoint.name!r} has a non-finite position")
        route.append((waypoint.name, position))
    scalars = (message.requested_altitude, message.requested_speed, message.expected_entry_time)
    if not all(math.isfinite(v) for v in scalars):
        raise ValueError(f"{where}: non-finite requested altitude, speed or entry time")
    return FlightPlan(
        callsign=message.callsign,
        icao_type=message.icao_type,
        wake_category=int(message.wake_category),
        kind=FlightKind(message.kind),
        route=tuple(route),
        requested_altitude=float(message.requested_altitude),
        requested_speed=float(message.requested_speed),
        entry_fix=message.entry_fix,
        expected_entry_time=float(message.expected_entry_time),
        destination_node=message.destination_node,
        runway=message.runway,
    )


def flight_plans_from_message(message: FlightPlanArray) -> list[FlightPlan]:
    """FlightPlanArray -> core FlightPlans, in message order.

    Raises:
        ValueError: a plan is invalid (see flight_plan_from_message) or a callsign repeats.
    """
    plans = [flight_plan_from_message(plan) for plan in message.plans]
    seen: set[str] = set()
    for plan in plans:
        if plan.callsign in seen:
            raise ValueError(f"duplicate flight plan for {plan.callsign!r}")
        seen.add(plan.callsign)
    return plans
