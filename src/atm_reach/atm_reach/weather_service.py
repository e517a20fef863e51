"""The reach_avoid node's weather advice for every aircraft: ``/weather_advisories`` (latched).

Thin ROS layer over :mod:`atm_reach.weather_advice`. On every forecast, and every
``weather_advice_period`` of sim time, the ``reach_weather`` thread takes the latest
aircraft states and routes (the states' remaining waypoint names, placed by
``/flight_plans``), finds every en-route aircraft whose route meets a cell within the
look-ahead, and groups them by target waypoint and speed class. Tables not yet held are
built in child processes (``atm_reach.builder``, ``weather_builders`` at a time, so that
a build never holds the node's interpreter); the advisories are published at once, those
waiting for a table with status TABLE_PENDING, and again as each table arrives. Tables
are kept by content (a table of the same target, box, speed class and forecast cells is
never built twice) and dropped once no aircraft uses them; while the table of a new forecast
is built, the aircraft keep the advice of the previous table of their target and speed
class (its ``table_id`` names the older forecast).
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import Header

from atm_msgs.msg import (
    AircraftStateArray,
    ConflictAdvisory,
    WeatherAdvisory,
    WeatherAdvisoryArray,
    WeatherForecast,
)

from .builder import BuildCancelled, BuildError, TableBuilder
from .models.weather import CellForecast
from .query import PolicyLookup
from .tables import TableError
from .weather_advice import (
    AdviceSettings,
    Encounter,
    Forecast,
    RouteFlight,
    TableRequest,
    advise,
    route_encounter,
    table_requests,
)

#: Most tables kept at once (each a few MB); the least recently used beyond it are dropped.
MAX_TABLES = 64


@dataclass
class AdviceTable:
    """A built table: its lookup, id and the forecast it was made from."""

    lookup: PolicyLookup
    table_id: str
    forecast_id: int
    issue_time: float
    target_name: str
    used: float = 0.0


def forecast_from(message: WeatherForecast) -> Forecast:
    """WeatherForecast -> Forecast (lead times from the first snapshot's valid time); ValueError if
    invalid."""
    from atm_common.conversions import forecast_from_message

    times, snapshots = forecast_from_message(message)
    if not snapshots or not snapshots[0]:
        raise ValueError("a forecast without cells")
    if any(len(step) != len(snapshots[0]) for step in snapshots):
        raise ValueError("every snapshot of a forecast must hold the same cells")
    lead = times - times[0]
    cells = tuple(
        CellForecast.from_storm_cells(snapshots, lead, index) for index in range(len(snapshots[0]))
    )
    return Forecast(int(message.forecast_id), float(times[0]), cells)


class WeatherAdviser:
    """Weather advice of the node (module docstring).

    Args:
        node: the rclpy node (logger, publisher).
        settings: the advice's settings.
        builders: child processes building at the same time.
        frame_id: the frame of the advisories.
        latest_states: returns the last states message in the node's frame (or None).
        routes: returns callsign -> waypoint name -> ENU (east, north) [m] of the flight plans.
        en_route_modes: flight modes of en-route aircraft.
        latched_qos: QoS of ``/weather_advisories``.
    """

    def __init__(
        self,
        node,
        settings: AdviceSettings,
        builders: int,
        frame_id: str,
        latest_states: Callable[[], AircraftStateArray | None],
        routes: Callable[[], dict[str, dict[str, tuple[float, float]]]],
        en_route_modes: set[int],
        latched_qos,
    ) -> None:
        self.node = node
        self.settings = settings
        self.frame_id = frame_id
        self._latest_states = latest_states
        self._routes = routes
        self._modes = en_route_modes
        self.publisher = node.create_publisher(
            WeatherAdvisoryArray, "weather_advisories", latched_qos
        )
        self._lock = threading.Lock()
        self._forecast: Forecast | None = None
        self._forecast_received = math.nan
        self._tables: dict[str, AdviceTable] = {}
        # (target, speed class) -> key of its newest table
        self._latest: dict[tuple[str, int], str] = {}
        self._job: Future | None = None
        self._again = False
        self._stopping = False
        self._waiting_for_states = False
        self._runner = ThreadPoolExecutor(max_workers=1, thread_name_prefix="reach_weather")
        self._build_pool = ThreadPoolExecutor(
            max_workers=builders, thread_name_prefix="reach_weather_build"
        )
        self._builders: list[TableBuilder] = [TableBuilder() for _ in range(builders)]
        self._free: queue.Queue[TableBuilder] = queue.Queue()
        for builder in self._builders:
            self._free.put(builder)
        self.stats = {
            "weather_advised": 0,
            "weather_affected": 0,
            "weather_tables": 0,
            "weather_tables_built": 0,
            "weather_tables_pending": 0,
            "weather_build_failures": 0,
            "weather_all_advised_s": math.nan,
            "weather_advice_forecast_id": -1,
        }

    # ------------------------------------------------------------------ inputs
    def on_forecast(self, message: WeatherForecast) -> None:
        try:
            forecast = forecast_from(message)
        except ValueError as error:
            self.node.get_logger().warning(
                f"forecast {message.forecast_id} refused for weather advice: "
                f"{str(error)[:200]}; the previous advice stays",
                throttle_duration_sec=10.0,
            )
            return
        with self._lock:
            self._forecast = forecast
            self._forecast_received = time.perf_counter()
        self.request()

    def on_states(self) -> None:
        """States arrived: advise if a forecast came before any states did."""
        if self._waiting_for_states:
            self.request()

    def request(self) -> None:
        """Advise now (a request while advising runs the advice once more after it)."""
        with self._lock:
            if self._stopping or self._forecast is None:
                return
            if self._job is not None and not self._job.done():
                self._again = True
                return
            self._job = self._runner.submit(self._run)

    def stop(self) -> None:
        with self._lock:
            self._stopping = True
        for builder in self._builders:
            builder.stop()
        self._build_pool.shutdown(wait=True, cancel_futures=True)
        self._runner.shutdown(wait=True, cancel_futures=True)

    # ------------------------------------------------------------------ advising
    def _run(self) -> None:
        while True:
            with self._lock:
                self._again = False
            try:
                self._advise()
            # the node keeps serving whatever one round does
            except Exception as error:  # noqa: BLE001
                if self._stopping:
                    return
                self.node.get_logger().error(
                    f"weather advice failed: {type(error).__name__}: {error}"
                )
            with self._lock:
                if not self._again or self._stopping:
                    return

    def _flights(self, message: AircraftStateArray) -> list[RouteFlight]:
        routes = self._routes()
        flights, seen = [], set()
        for state in message.aircraft:
            if state.flight_mode not in self._modes or state.callsign in seen:
                continue
            seen.add(state.callsign)
            values = (state.position.x, state.position.y, state.heading, state.true_airspeed)
            if not all(math.isfinite(v) for v in values):
                continue
            placed = routes.get(state.callsign, {})
            route = []
            for name in state.route:
                if name not in placed:
                    break
                route.append((name, np.asarray(placed[name], dtype=float)))
            flights.append(
                RouteFlight(
                    state.callsign,
                    np.array(values[:2]),
                    float(state.heading),
                    float(state.true_airspeed),
                    tuple(route),
                )
            )
        return flights

    def _advise(self) -> None:
        with self._lock:
            forecast, received = self._forecast, self._forecast_received
        message = self._latest_states()
        self._waiting_for_states = message is None
        if forecast is None or message is None:
            return
        now = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        flights = {f.callsign: f for f in self._flights(message)}
        encounters = [
            e
            for e in (route_encounter(f, forecast, now, self.settings) for f in flights.values())
            if e is not None
        ]
        requests = table_requests(encounters, flights, forecast, self.settings)
        by_callsign = {c: r for r in requests for c in r.callsigns}
        missing = [r for r in requests if r.key not in self._tables]
        self.stats["weather_affected"] = len(encounters)
        self.stats["weather_tables_pending"] = len(missing)
        self._publish(message.header, forecast, flights, encounters, by_callsign)
        if missing:
            self.node.get_logger().info(
                f"weather advice for forecast {forecast.forecast_id}: {len(encounters)} aircraft "
                "meet the weather, "
                f"building {len(missing)} of {len(requests)} table(s)"
            )
        futures = [self._build_pool.submit(self._build, request, forecast) for request in missing]
        for future in as_completed(futures):
            if self._stopping:
                return
            built = future.result()
            if built is not None:
                key, table, group = built
                self._tables[key] = table
                self._latest[group] = key
            self.stats["weather_tables_pending"] -= 1
            self._publish(message.header, forecast, flights, encounters, by_callsign)
        if (
            all(r.key in self._tables for r in requests)
            and self.stats["weather_advice_forecast_id"] != forecast.forecast_id
        ):
            self.stats["weather_advice_forecast_id"] = forecast.forecast_id
            self.stats["weather_all_advised_s"] = round(time.perf_counter() - received, 3)
            self.node.get_logger().info(
                f"weather advice for forecast {forecast.forecast_id}: {len(encounters)} aircraft "
                "on "
                f"{len(requests)} table(s), all advised {self.stats['weather_all_advised_s']:.1f} "
                "s after the forecast"
            )
        self._evict({r.key for r in requests})

    def _build(
        self, request: TableRequest, forecast: Forecast
    ) -> tuple[str, AdviceTable, tuple] | None:
        builder = self._free.get()
        try:
            table = builder.build("weather-cs2", request.parameters)
        except BuildCancelled:
            return None
        except (ValueError, OSError, BuildError, TableError, MemoryError) as error:
            self.stats["weather_build_failures"] += 1
            self.node.get_logger().error(
                f"weather table for {request.target_name} failed: {str(error)[:300]}"
            )
            return None
        finally:
            self._free.put(builder)
        self.stats["weather_tables_built"] += 1
        return (
            request.key,
            AdviceTable(
                PolicyLookup(table),
                f"forecast-{forecast.forecast_id}:{request.key}",
                forecast.forecast_id,
                forecast.issue_time,
                request.target_name,
                time.perf_counter(),
            ),
            request.group,
        )

    def _evict(self, in_use: set[str]) -> None:
        in_use = in_use | set(self._latest.values())
        for key in [k for k in self._tables if k not in in_use]:
            if len(self._tables) <= MAX_TABLES:
                break
            del self._tables[key]
        if len(self._tables) > MAX_TABLES:
            for key, _ in sorted(self._tables.items(), key=lambda item: item[1].used)[
                : len(self._tables) - MAX_TABLES
            ]:
                del self._tables[key]
        self._latest = {group: key for group, key in self._latest.items() if key in self._tables}
        self.stats["weather_tables"] = len(self._tables)

    def _publish(
        self,
        header,
        forecast: Forecast,
        flights: dict[str, RouteFlight],
        encounters: list[Encounter],
        by_callsign: dict[str, TableRequest],
    ) -> None:
        now = header.stamp.sec + header.stamp.nanosec * 1e-9
        advisories, advised = [], 0
        for encounter in encounters:
            flight = flights[encounter.callsign]
            name, position = encounter.target
            advisory = WeatherAdvisory(
                callsign=encounter.callsign,
                target_waypoint=name,
                target_position=Point(x=float(position[0]), y=float(position[1]), z=0.0),
                time_to_weather=float(encounter.time_to_weather),
                cell_ids=[int(c) for c in encounter.cell_ids],
                heading=float(flight.heading),
                probability=math.nan,
                recommended_heading=math.nan,
                recommended_probability=math.nan,
                maneuver=ConflictAdvisory.STRAIGHT,
                forecast_id=forecast.forecast_id,
            )
            request = by_callsign.get(encounter.callsign)
            table = None
            if request is not None:
                table = self._tables.get(request.key) or self._tables.get(
                    self._latest.get(request.group, "")
                )
            if request is None:
                low, high = self.settings.speed_classes[0], self.settings.speed_classes[-1]
                advisory.status = WeatherAdvisory.OUT_OF_TABLE_SPEEDS
                advisory.status_message = (
                    f"true airspeed {flight.speed:.0f} m/s outside the tables' "
                    f"{low:.0f}-{high:.0f} m/s"
                )
            elif table is None:
                advisory.status = WeatherAdvisory.TABLE_PENDING
                advisory.status_message = f"the table for {name} is being built"
            else:
                table.used = time.perf_counter()
                advice = advise(
                    flight, table.lookup, table.issue_time, now, self.settings.time_step
                )
                advisory.table_id = table.table_id
                if table.forecast_id != forecast.forecast_id:
                    advisory.status_message = (
                        f"from the table of forecast {table.forecast_id} while the table of "
                        f"forecast {forecast.forecast_id} is built"
                    )
                if advice.status == "ok":
                    advisory.status = WeatherAdvisory.OK
                    advisory.probability = advice.probability
                    advisory.recommended_heading = advice.recommended_heading
                    advisory.recommended_probability = advice.recommended_probability
                    advisory.maneuver = (
                        ConflictAdvisory.LEFT
                        if advice.turn_rate > 0
                        else ConflictAdvisory.RIGHT
                        if advice.turn_rate < 0
                        else ConflictAdvisory.STRAIGHT
                    )
                    advised += 1
                elif advice.status == "out_of_domain":
                    advisory.status = WeatherAdvisory.OUT_OF_DOMAIN
                    advisory.status_message = "the aircraft lies outside its table's box"
                else:
                    advisory.status = WeatherAdvisory.TABLE_EXPIRED
                    advisory.status_message = (
                        f"the table of forecast {table.forecast_id} has run out of horizon"
                    )
            advisories.append(advisory)
        self.stats["weather_advised"] = advised
        self.publisher.publish(
            WeatherAdvisoryArray(
                header=Header(stamp=header.stamp, frame_id=self.frame_id),
                forecast_id=forecast.forecast_id,
                advisories=advisories,
            )
        )
