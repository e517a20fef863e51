"""ROS 2 node `reach_avoid`: serves reach-avoid policy tables and watches every aircraft pair.

* Loads the conflict table (Model 1, thesis section 3.4) at start; a missing file is built
  in a background process (a few seconds) and written for the next start; a corrupted or
  mismatched file is refused with an error line and queries answer NO_TABLE.
* Serves ``/reach/query_policy`` (atm_msgs/srv/QueryPolicy): relative state and steps to
  go -> maneuver, probability, in-domain flag.
* Every ``tick_period`` of (sim) time it evaluates every en-route pair within range in one
  vectorised lookup, each aircraft as own ship in its own frame (Eq. 3.29), and publishes
  ``/conflict_advisories`` (latched) and ``/reach/markers``; with ``auto_resolve`` it sends
  each own ship the recommended turn of its most dangerous pair.
* On every ``/weather/forecast`` it rebuilds the weather table (Theorem 4.1, case study 2
  around the forecast cells) in the worker and swaps it in when done; queries with
  ``table: weather`` take the aircraft's own ENU position and heading.

Threads: the executor thread answers queries (one state, the scalar lookup path) and hands
everything else on. Decoding ``/aircraft_states`` (milliseconds of Python message objects
for 100 aircraft), the pair tick and the diagnostics run in order on the ``reach_ticks``
worker. Table builds run in a child process (``atm_reach.builder``: ``python -m
atm_reach.build``), started and awaited by the ``reach_tables`` worker, which then loads
the file it wrote: a build never holds this interpreter's GIL. The rclpy EventsExecutor
(rclpy >= 7.1.4) runs the node where it exists, a SingleThreadedExecutor elsewhere; ``main``
shortens the interpreter's GIL switch interval so that a query waiting for the GIL is not
held up to 5 ms by a tick.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import rclpy
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    ConflictAdvisory,
    ConflictAdvisoryArray,
    WeatherForecast,
)
from atm_msgs.srv import QueryPolicy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Vector3
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import ColorRGBA, Header
from threadpoolctl import threadpool_limits
from visualization_msgs.msg import Marker, MarkerArray

from .builder import BuildCancelled, BuildError, TableBuilder
from .models import weather as weather_model
from .pairs import candidate_pairs, relative_states
from .problems import PROBLEMS
from .query import PolicyLookup
from .tables import TableError, load_table
from atm_sim.ros_common import COMMANDS, LATCHED, STREAM, parameter_descriptor

EN_ROUTE_MODES = {AircraftState.CONTROL_SPEED, AircraftState.CONTROL_HEADING, AircraftState.CONTROL_ALTITUDE}
KM = 1000.0
#: GIL switch interval of the node's process [s] (CPython's default is 0.005).
GIL_SWITCH_INTERVAL_S = 0.0005


class ServedTable:
    """A loaded table with what the node says about it."""

    def __init__(self, name: str, lookup: PolicyLookup, table_id: str) -> None:
        self.name = name
        self.lookup = lookup
        self.table_id = table_id
        self.kind = str(lookup.table.metadata.get("event", lookup.table.problem))
        self.time_step = float(lookup.table.metadata.get("time_step_s", lookup.table.parameters.get("time_step", 0.0)))


class ReachAvoidNode(Node):
    """The reach-avoid node; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("reach_avoid", **kwargs)
        default_table = str(Path.home() / ".cache" / "atm_reach" / "conflict.atmr")
        self.declare_parameter("conflict_table", default_table, parameter_descriptor(
            "Conflict table file (built there if missing)", read_only=True))
        self.declare_parameter("conflict_problem", "conflict", parameter_descriptor(
            "Problem to build when the conflict table file is missing", read_only=True))
        self.declare_parameter("tick_period", 1.0, parameter_descriptor("Seconds between pair evaluations", low=0.05, high=60.0))
        self.declare_parameter("pair_range", 40_000.0, parameter_descriptor(
            "Evaluate pairs closer than this horizontally [m]", low=1000.0, high=500_000.0))
        self.declare_parameter("vertical_separation", 300.0, parameter_descriptor(
            "Evaluate pairs closer than this vertically [m]", low=0.0, high=10_000.0))
        self.declare_parameter("alert_threshold", 0.01, parameter_descriptor(
            "Collision probability above which an own ship is told to turn", low=0.0, high=1.0))
        self.declare_parameter("report_threshold", 1e-3, parameter_descriptor(
            "Advise only pairs whose collision probability reaches this (0 = every evaluated pair)", low=0.0, high=1.0))
        self.declare_parameter("auto_resolve", False, parameter_descriptor("Send the recommended turns to the simulator"))
        self.declare_parameter("frame_id", "map", parameter_descriptor("ENU frame the aircraft states must be in",
                                                              read_only=True))
        self.declare_parameter("weather_rebuild", True, parameter_descriptor(
            "Rebuild the weather table on every new forecast", read_only=True))
        self.declare_parameter("weather_box", [-660_000.0, -460_000.0, -250_000.0, -150_000.0], parameter_descriptor(
            "Weather table domain and safe box [east_min, east_max, north_min, north_max] [m]", read_only=True))
        self.declare_parameter("weather_target", [-493_000.0, -467_000.0, -213_000.0, -187_000.0], parameter_descriptor(
            "Weather table target box [east_min, east_max, north_min, north_max] [m]", read_only=True))
        self.declare_parameter("weather_speed", 7.1 * KM / 60.0, parameter_descriptor(
            "Aircraft speed of the weather table [m/s]", read_only=True, low=10.0, high=400.0))
        self.declare_parameter("weather_shape", [201, 101, 40], parameter_descriptor(
            "Weather table grid nodes (east, north, heading)", read_only=True))
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.frame_id = str(self.get_parameter("frame_id").value)
        self.tables: dict[str, ServedTable] = {}          # replaced whole, never mutated: atomic swaps
        self._lock = threading.Lock()
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="reach_tables")
        self._builder = TableBuilder()
        self._ticks = ThreadPoolExecutor(max_workers=1, thread_name_prefix="reach_ticks")
        self._weather_job: Future | None = None
        self._tick_job: Future | None = None
        self._pending_forecast: WeatherForecast | None = None
        # Serialized /aircraft_states not decoded yet, oldest first (as bounded as the topic's queue).
        self._raw_states: deque[bytes] = deque(maxlen=STREAM.depth)
        self._decoding = False
        self._latest_states: AircraftStateArray | None = None
        self._commanded: dict[str, float] = {}
        self._turns_taken_over = False
        self._advisory_pool: dict[tuple[str, str], ConflictAdvisory] = {}
        self._stats = {"ticks": 0, "pairs": 0, "advised": 0, "tick_ms": 0.0, "evaluation_ms": 0.0, "invalid_states": 0, "rejected_messages": 0,
                       "skipped_ticks": 0, "max_probability": 0.0, "weather_rebuild_s": math.nan,
                       "weather_forecast_id": -1, "last_error": ""}

        self.create_service(QueryPolicy, "/reach/query_policy", self._on_query)
        self.create_subscription(AircraftStateArray, "/aircraft_states", self._on_states, STREAM, raw=True)
        self.create_subscription(WeatherForecast, "/weather/forecast", self._on_forecast, LATCHED)
        self.advisories_pub = self.create_publisher(ConflictAdvisoryArray, "/conflict_advisories", LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, "/reach/markers", LATCHED)
        self.commands_pub = self.create_publisher(AircraftCommand, "/aircraft_commands", COMMANDS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self._tick_timer = self.create_timer(float(self.get_parameter("tick_period").value), self._on_tick_timer)
        self.create_timer(1.0, self._on_diagnostics_timer)
        self._load_conflict_table()

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ("tick_period", "pair_range", "alert_threshold", "vertical_separation",
                                  "report_threshold"):
                value = float(parameter.value)
                if not math.isfinite(value) or value < 0:
                    return SetParametersResult(successful=False, reason=f"{parameter.name} must be finite, >= 0")
        for parameter in parameters:
            if parameter.name == "tick_period":
                self._tick_timer.timer_period_ns = int(float(parameter.value) * 1e9)
                self._tick_timer.reset()
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ work off the executor thread
    def _submit_tick_work(self, job, *args) -> Future:
        """Run ``job`` on the ``reach_ticks`` worker (in submission order); its exceptions are logged."""
        future = self._ticks.submit(job, *args)
        future.add_done_callback(self._report_failure)
        return future

    def _report_failure(self, future: Future) -> None:
        error = None if future.cancelled() else future.exception()
        if error is not None and self.context.ok():       # not a tick cut short by the shutdown
            self._stats["last_error"] = f"{type(error).__name__}: {error}"
            self.get_logger().error(f"pair tick worker: {self._stats['last_error']}", throttle_duration_sec=10.0)

    def _on_tick_timer(self) -> None:
        if self._tick_job is not None and not self._tick_job.done():
            self._stats["skipped_ticks"] += 1           # never queue a tick behind a late one
            return
        self._tick_job = self._submit_tick_work(self._tick)

    def _on_diagnostics_timer(self) -> None:
        self._submit_tick_work(self._publish_diagnostics)

    # ------------------------------------------------------------------ tables
    def _install(self, table: ServedTable) -> None:
        with self._lock:
            tables = dict(self.tables)
            tables[table.name] = table
            self.tables = tables

    def _load_conflict_table(self) -> None:
        path = Path(str(self.get_parameter("conflict_table").value)).expanduser()
        problem = str(self.get_parameter("conflict_problem").value)
        if path.exists():
            try:
                table = load_table(path)
            except TableError as error:
                self._stats["last_error"] = str(error)
                self.get_logger().error(f"conflict table refused, serving NO_TABLE: {error}")
                return
            self._install(ServedTable("conflict", PolicyLookup(table), table.content_hash[:16]))
            self.get_logger().info(f"conflict table {path} loaded ({table.problem}, "
                                   f"{'x'.join(map(str, table.grid.shape))}, {table.n_steps} steps, "
                                   f"id {table.content_hash[:16]})")
            return
        if problem not in PROBLEMS:
            self.get_logger().error(f"no table at {path} and unknown problem {problem!r} to build")
            return
        self.get_logger().info(f"no conflict table at {path}: building '{problem}' in the background")
        self._worker.submit(self._build_conflict_table, problem, path)

    def _build_conflict_table(self, problem: str, path: Path) -> None:
        started = time.perf_counter()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            table = self._builder.build(problem, PROBLEMS[problem].defaults, path)
        except BuildCancelled:
            return
        except (OSError, BuildError, TableError) as error:
            self._stats["last_error"] = f"conflict table build failed: {error}"
            self.get_logger().error(self._stats["last_error"])
            return
        self._install(ServedTable("conflict", PolicyLookup(table), table.content_hash[:16]))
        self.get_logger().info(f"conflict table built in {time.perf_counter() - started:.1f} s and written to {path}")

    def _on_forecast(self, message: WeatherForecast) -> None:
        if not bool(self.get_parameter("weather_rebuild").value):
            return
        if not message.snapshots or not message.snapshots[0].cells:
            self.get_logger().warning(f"forecast {message.forecast_id} has no cells: weather table kept",
                                      throttle_duration_sec=30.0)
            return
        with self._lock:
            self._pending_forecast = message
            busy = self._weather_job is not None and not self._weather_job.done()
        if not busy:
            self._weather_job = self._worker.submit(self._rebuild_weather)

    def _weather_parameters(self, message: WeatherForecast) -> weather_model.CaseStudy2Parameters:
        from atm_sim.conversions import forecast_from_message

        times, snapshots = forecast_from_message(message)
        lead = times - times[0]
        cells = [weather_model.CellForecast.from_storm_cells(snapshots, lead, index)
                 for index in range(len(snapshots[0]))]
        defaults = weather_model.CaseStudy2Parameters()
        return replace(
            defaults, cells=tuple(cells),
            aircraft=replace(defaults.aircraft, speed=float(self.get_parameter("weather_speed").value)),
            box=tuple(float(v) for v in self.get_parameter("weather_box").value),
            target=tuple(float(v) for v in self.get_parameter("weather_target").value),
            shape=tuple(int(v) for v in self.get_parameter("weather_shape").value),
        )

    def _rebuild_weather(self) -> None:
        """Build weather tables until no newer forecast is waiting (a burst of forecasts builds once)."""
        while True:
            with self._lock:
                message, self._pending_forecast = self._pending_forecast, None
            if message is None:
                return
            started = time.perf_counter()
            try:
                parameters = self._weather_parameters(message)
                table = self._builder.build("weather-cs2", parameters)
            except BuildCancelled:
                return
            except (ValueError, OSError, BuildError, TableError) as error:
                self._stats["last_error"] = f"weather table for forecast {message.forecast_id} failed: {error}"
                self.get_logger().error(self._stats["last_error"] + "; the previous weather table stays")
                continue
            seconds = time.perf_counter() - started
            table_id = f"forecast-{message.forecast_id}:{table.content_hash[:16]}"
            self._install(ServedTable("weather", PolicyLookup(table), table_id))
            self._stats["weather_rebuild_s"] = seconds
            self._stats["weather_forecast_id"] = int(message.forecast_id)
            self.get_logger().info(f"weather table for forecast {message.forecast_id} built in {seconds:.1f} s "
                                   f"(id {table_id})")

    # ------------------------------------------------------------------ queries
    def _on_query(self, request: QueryPolicy.Request, response: QueryPolicy.Response) -> QueryPolicy.Response:
        name = request.table or "conflict"
        served = self.tables.get(name)
        if served is None:
            response.status = QueryPolicy.Response.NO_TABLE
            response.status_message = f"no '{name}' table loaded" + (
                "" if name in ("conflict", "weather") else " (tables: conflict, weather)")
            response.probability = math.nan
            return response
        lookup = served.lookup
        steps = int(request.steps_to_go) or lookup.n_steps
        heading = request.relative_heading
        if math.isfinite(heading):
            # The weather table's heading axis starts at -pi, the conflict table's at 0.
            heading = math.remainder(heading, 2 * math.pi) if name == "weather" else \
                math.fmod(heading, 2 * math.pi) % (2 * math.pi)
        answer = lookup.query_state((request.relative_x, request.relative_y, heading), steps)
        response.table_id = served.table_id
        response.table_kind = served.kind
        response.in_domain = answer.in_domain
        response.probability = answer.probability
        if not answer.valid:
            response.status = QueryPolicy.Response.INVALID_INPUT
            response.status_message = (f"non-finite state or steps_to_go {request.steps_to_go} outside "
                                       f"1..{lookup.n_steps}")
        elif not answer.in_domain:
            response.status = QueryPolicy.Response.OUT_OF_DOMAIN
            response.status_message = "state outside the table's grid"
        else:
            response.status = QueryPolicy.Response.OK
            response.maneuver, response.turn_rate = self._maneuver(answer.action[0])
        return response

    @staticmethod
    def _maneuver(turn_rate: float) -> tuple[int, float]:
        """Turn rate [rad/s] -> (ConflictAdvisory maneuver constant, turn rate)."""
        if not math.isfinite(turn_rate):
            return ConflictAdvisory.STRAIGHT, 0.0
        if turn_rate > 0:
            return ConflictAdvisory.LEFT, turn_rate
        if turn_rate < 0:
            return ConflictAdvisory.RIGHT, turn_rate
        return ConflictAdvisory.STRAIGHT, 0.0

    # ------------------------------------------------------------------ pairs
    def _on_states(self, raw: bytes) -> None:
        """Queue a serialized states message for the ticks worker (decoding it costs milliseconds)."""
        with self._lock:
            self._raw_states.append(raw)
            if self._decoding:
                return
            self._decoding = True
        self._submit_tick_work(self._decode_states)

    def _decode_states(self) -> None:
        """Decode the queued states messages in arrival order; the last one in the node's frame is kept."""
        while True:
            with self._lock:
                if not self._raw_states:
                    self._decoding = False
                    return
                raw = self._raw_states.popleft()
            message = deserialize_message(raw, AircraftStateArray)
            if message.header.frame_id != self.frame_id:
                self._stats["rejected_messages"] += 1
                self.get_logger().warning(f"aircraft states in frame '{message.header.frame_id}', expected "
                                          f"'{self.frame_id}': ignored", throttle_duration_sec=10.0)
                continue
            self._latest_states = message

    def _tick(self) -> None:
        message = self._latest_states
        served = self.tables.get("conflict")
        if message is None:
            return
        started = time.perf_counter()
        header = Header(stamp=message.header.stamp, frame_id=self.frame_id)
        en_route = [a for a in message.aircraft if a.flight_mode in EN_ROUTE_MODES]
        values = np.array([[a.position.x, a.position.y, a.position.z, a.heading, a.true_airspeed]
                           for a in en_route]).reshape(-1, 5)
        finite = np.all(np.isfinite(values), axis=1)
        if not np.all(finite):
            bad = [en_route[i].callsign for i in np.flatnonzero(~finite)]
            self._stats["invalid_states"] += len(bad)
            self.get_logger().warning(f"non-finite state for {', '.join(bad)}: left out of the pair check",
                                      throttle_duration_sec=10.0)
        aircraft = [a for a, ok in zip(en_route, finite) if ok]
        values = values[finite]
        advisories = ConflictAdvisoryArray(header=header)
        own = intruder = np.zeros(0, dtype=int)
        probability = np.zeros(0)
        if len(aircraft) >= 2:
            own, intruder = candidate_pairs(values[:, :2], values[:, 2],
                                            float(self.get_parameter("pair_range").value),
                                            float(self.get_parameter("vertical_separation").value))
        if len(own) and served is None:
            advisories.advisories = [
                ConflictAdvisory(ownship=aircraft[i].callsign, intruder=aircraft[j].callsign,
                                 status=ConflictAdvisory.NO_TABLE, status_message="no conflict table loaded yet",
                                 collision_probability=math.nan)
                for i, j in zip(own, intruder)]
        elif len(own):
            states = relative_states(values[:, :2], values[:, 3], own, intruder)
            answer = served.lookup.query(states, served.lookup.n_steps)
            probability = answer.probability
            self._stats["evaluation_ms"] = (time.perf_counter() - started) * 1e3
            # Pairs outside the table's grid or below the threshold need no advice (the table
            # assumes no collision once the relative state leaves its grid).
            threshold = float(self.get_parameter("report_threshold").value)
            advised = np.flatnonzero(answer.in_domain & (np.nan_to_num(probability, nan=-1.0) >= threshold))
            advisories.advisories = self._advisories(aircraft, values, own[advised], intruder[advised],
                                                     states[advised], answer, advised, served)
        self._stats["advised"] = len(advisories.advisories)
        self.advisories_pub.publish(advisories)
        if self.markers_pub.get_subscription_count():
            self.markers_pub.publish(self._markers(header, aircraft, values, advisories.advisories))
        if bool(self.get_parameter("auto_resolve").value):
            self._resolve(aircraft, advisories.advisories)
        self._stats["ticks"] += 1
        self._stats["pairs"] = len(own)
        self._stats["tick_ms"] = (time.perf_counter() - started) * 1e3
        finite_probability = probability[np.isfinite(probability)]
        self._stats["max_probability"] = float(finite_probability.max()) if finite_probability.size else 0.0

    def _advisories(self, aircraft, values, own, intruder, states, answer, rows, served) -> list[ConflictAdvisory]:
        """Advisories (status OK) of the given in-domain pairs; ``rows`` index their answers in ``answer``.

        One message object per pair is kept and updated from tick to tick: creating
        hundreds of message objects costs more than the whole table lookup.
        """
        parameters = served.lookup.table.parameters
        speeds = np.array([parameters.get("own_speed", np.nan), parameters.get("intruder_speed", np.nan)], float)
        horizon = served.lookup.n_steps * served.time_step
        turn = answer.action[rows, 0]
        turn = np.where(np.isfinite(turn), turn, 0.0)
        maneuver = np.where(turn > 0, ConflictAdvisory.LEFT, np.where(turn < 0, ConflictAdvisory.RIGHT,
                                                                      ConflictAdvisory.STRAIGHT))
        off_speed = (np.abs(values[own, 4] - speeds[0]) > 0.1 * speeds[0]) | \
            (np.abs(values[intruder, 4] - speeds[1]) > 0.1 * speeds[1])
        pool, self._advisory_pool = self._advisory_pool, {}
        advisories = []
        for i, j, x, y, h, p, m, r, slow in zip(own.tolist(), intruder.tolist(), states[:, 0].tolist(),
                                                 states[:, 1].tolist(), states[:, 2].tolist(),
                                                 answer.probability[rows].tolist(), maneuver.tolist(), turn.tolist(),
                                                 off_speed.tolist()):
            key = (aircraft[i].callsign, aircraft[j].callsign)
            advisory = pool.get(key) or ConflictAdvisory(ownship=key[0], intruder=key[1], status=ConflictAdvisory.OK)
            advisory.relative_x, advisory.relative_y, advisory.relative_heading = x, y, h
            advisory.collision_probability, advisory.maneuver, advisory.turn_rate = p, m, r
            advisory.horizon, advisory.table_id = horizon, served.table_id
            advisory.status_message = (f"speeds {values[i, 4]:.0f}/{values[j, 4]:.0f} m/s differ from the table's "
                                       f"{speeds[0]:.0f}/{speeds[1]:.0f} m/s") if slow else ""
            self._advisory_pool[key] = advisory
            advisories.append(advisory)
        return advisories

    def _resolve(self, aircraft, advisories: list[ConflictAdvisory]) -> None:
        """Command each own ship with the turn of its most dangerous alerting pair (or straight again)."""
        threshold = float(self.get_parameter("alert_threshold").value)
        worst: dict[str, ConflictAdvisory] = {}
        for advisory in advisories:
            if advisory.status == ConflictAdvisory.OK and advisory.collision_probability > threshold:
                best = worst.get(advisory.ownship)
                if best is None or advisory.collision_probability > best.collision_probability:
                    worst[advisory.ownship] = advisory
        wanted = {callsign: advisory.turn_rate for callsign, advisory in worst.items()}
        served = self.tables.get("conflict")
        if not self._turns_taken_over and served is not None:
            # At the first resolution after a (re)start, an aircraft in an open-ended turn at one of
            # the table's rates was turned by an earlier instance of this node: it is ours to
            # straighten once clear (the simulator keeps a turn until it is countermanded).
            self._turns_taken_over = True
            rates = [float(v) for v in served.lookup.actions.reshape(-1) if v != 0.0]
            for state in aircraft:
                if state.callsign not in self._commanded and any(abs(state.turn_rate - r) < 1e-9 for r in rates):
                    self._commanded[state.callsign] = float(state.turn_rate)
                    self.get_logger().info(f"{state.callsign}: turning at {state.turn_rate:+.4f} rad/s, the table's "
                                           "rate, when this node started: taken over")
        for callsign in list(self._commanded):
            if callsign not in wanted:
                wanted[callsign] = 0.0            # the conflict is over: fly straight again
        for callsign, turn_rate in wanted.items():
            if self._commanded.get(callsign) == turn_rate:
                continue
            self.commands_pub.publish(AircraftCommand(
                header=Header(stamp=self.get_clock().now().to_msg(), frame_id=self.frame_id),
                callsign=callsign, command_type=AircraftCommand.TURN_RATE, turn_rate=turn_rate))
            if turn_rate == 0.0 and callsign not in worst:
                del self._commanded[callsign]
            else:
                self._commanded[callsign] = turn_rate
            reason = worst.get(callsign)
            self.get_logger().info(
                f"{callsign}: turn rate {turn_rate:+.4f} rad/s"
                + (f" (p = {reason.collision_probability:.3f} against {reason.intruder})" if reason else " (clear)"))

    def _markers(self, header: Header, aircraft, values: np.ndarray,
                 advisories: list[ConflictAdvisory]) -> MarkerArray:
        """A line per advised pair, green (safe) to red (collision probability 1)."""
        line = Marker(header=header, ns="conflict_pairs", id=0, type=Marker.LINE_LIST, action=Marker.ADD,
                      scale=Vector3(x=500.0, y=0.0, z=0.0))
        line.pose.orientation.w = 1.0
        index = {a.callsign: k for k, a in enumerate(aircraft)}
        for advisory in advisories:
            if advisory.ownship > advisory.intruder or advisory.status != ConflictAdvisory.OK:
                continue            # one line per unordered pair
            i, j = index[advisory.ownship], index[advisory.intruder]
            p = float(advisory.collision_probability)
            colour = ColorRGBA(r=min(1.0, 2 * p), g=max(0.0, 1.0 - 2 * p), b=0.0, a=1.0)
            line.points += [Point(x=values[i, 0], y=values[i, 1], z=values[i, 2]),
                            Point(x=values[j, 0], y=values[j, 1], z=values[j, 2])]
            line.colors += [colour, colour]
        markers = [Marker(header=header, action=Marker.DELETEALL)]
        if line.points:
            markers.append(line)
        return MarkerArray(markers=markers)

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        tables = self.tables
        values = {name: str(value) for name, value in self._stats.items()}
        for name, served in tables.items():
            values[f"table_{name}"] = served.table_id
        conflict_loaded = "conflict" in tables
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if conflict_loaded else DiagnosticStatus.WARN,
            name="atm_reach: reach_avoid", hardware_id="atm_reach",
            message="serving" if conflict_loaded else "no conflict table yet",
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        self.diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=self.get_clock().now().to_msg()), status=[status]))

    def destroy_node(self) -> None:
        self._builder.stop()
        self._ticks.shutdown(wait=True, cancel_futures=True)
        self._worker.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()


def make_executor() -> Executor:
    """The rclpy EventsExecutor where this rclpy has it (7.1.4 and later), else a SingleThreadedExecutor.

    The EventsExecutor dispatches from its own event queue instead of rebuilding a wait set
    of every entity per callback: a fraction of the per-request overhead.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor()
    return EventsExecutor()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_reach reach_avoid``."""
    threadpool_limits(limits=1, user_api="blas")
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    rclpy.init(args=args)
    node = None
    executor = make_executor()
    try:
        node = ReachAvoidNode()
        executor.add_node(node)
        # spin_once with a timeout rather than spin(): the EventsExecutor of rclpy 7.1.6 spins
        # a core at 100 % inside spin() and never returns from it on SIGINT.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
