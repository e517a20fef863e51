"""ROS 2 node `reach_avoid`: conflict advisories and resolutions for every aircraft pair, and table
queries.

* Loads the conflict-probe table (``conflict_table``, :mod:`atm_reach.models.probe`) at
  start; a missing file is built in a background process and written for the next start;
  a corrupted file, or a valid table of another kind, is refused with an error line and
  the pairs get NO_TABLE. Optionally it also serves a thesis game table (``game_table``,
  Model 1 of section 3.4) to queries.
* Every ``tick_period`` of (sim) time it evaluates every en-route pair within range
  (:class:`atm_reach.resolution.Resolver`): the probability that the pair loses
  separation within the look-ahead if both keep their navigation, the time to and the
  distance at the closest approach, an alert level, and the value of every heading change
  of the own ship. It publishes ``conflict_advisories`` (latched) and ``reach/markers``;
  with ``auto_resolve`` it vectors the aircraft that must turn (HEADING, the smallest safe
  heading change, held with hysteresis) and sends RESUME_NAV once the direct course to the
  next waypoint is clear. Routes come from ``/flight_plans`` (latched) and each aircraft's
  remaining route in its state.
* Serves ``reach/query_policy`` (atm_msgs/srv/QueryPolicy): ``conflict`` (the probe:
  relative state and both speeds -> probability, every action's value and the smallest
  safe heading change), ``game`` and ``weather`` (relative state and steps to go ->
  maneuver, probability, in-domain flag).
* On every ``/weather/forecast`` it rebuilds the weather table (Theorem 4.1, case study 2
  around the forecast cells) in a child process and swaps it in when done; queries with
  ``table: weather`` take the aircraft's own ENU position and heading, and the answer's
  ``table_id`` names the forecast.
* Weather advice for every aircraft (``weather_advice``, :mod:`atm_reach.weather_service`):
  each en-route aircraft whose route meets a forecast cell within ``weather_look_ahead``
  gets a WeatherAdvisory on ``/weather_advisories`` (latched): the probability of reaching
  the first waypoint past the weather clear of the cells, the policy's turn and the best
  heading, from a table per target waypoint and speed class built in child processes.

Bounds on the work an input can ask for: a ``/aircraft_states`` message of more than
``MAX_AIRCRAFT`` (10,000) aircraft is refused whole before it is decoded, and the previous
states stay (counted as ``rejected_messages``, logged); a tick evaluates at most
``max_pairs`` ordered pairs (default 4,000): when more are in range the closest
horizontally are evaluated, both orders of a pair together, and the others are counted as
``pairs_dropped`` on ``/diagnostics`` and logged (throttled).

Several instances can split the airspace (``region``, each in its own namespace reading
the one ``/aircraft_states``): an instance owns the aircraft in its half-open ENU box and
evaluates the ordered pairs whose own ship it owns, against intruders anywhere within
``pair_range`` of the box (it keeps those and no others), so boxes that tile the plane
evaluate every ordered pair in range exactly once; it vectors and weather-advises only its
own aircraft, and shares a resolution only with a partner it owns.

States are read from their serialized form into NumPy columns
(:func:`atm_common.state_codec.decode_states`), without a message object per aircraft; a
message object is made only when the weather advice asks for one.

Threads: the executor thread answers queries (one state, the scalar lookup path) and hands
everything else on. Decoding ``/aircraft_states``, the pair tick and the diagnostics run in
order on the ``reach_ticks`` worker. Table builds run in a child process
(``atm_reach.builder``: ``python -m atm_reach.build``), started and awaited by the
``reach_tables`` worker, which then loads the file it wrote: a build never holds this
interpreter's GIL. The rclpy EventsExecutor (rclpy >= 7.1.4) runs the node where it
exists, a SingleThreadedExecutor elsewhere; ``main`` shortens the interpreter's GIL switch
interval so that a query waiting for the GIL is not held up to 5 ms by a tick.

Bad input: states in another frame are ignored, non-finite states are left out of the pair
check, a callsign given twice in one message keeps its first state, and an aircraft whose
speed no table covers gets OUT_OF_TABLE_SPEEDS (no advice); each is counted on
``/diagnostics`` and logged (throttled). An invalid flight-plan message is refused whole
and the previous plans stay. When the clock jumps back (a restarted simulator, a recording
played again) the states, vectors and advisories of the old run are dropped; tables,
flight plans and the forecast stay.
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
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Vector3
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import ColorRGBA, Header
from threadpoolctl import threadpool_limits
from visualization_msgs.msg import Marker, MarkerArray

from atm_common.ros_common import (
    COMMANDS,
    LATCHED,
    READY_KEY,
    STALE_INPUT_AGE,
    STREAM,
    node_diagnostics,
    on_clock_reset,
    parameter_descriptor,
    run_node,
)
from atm_common.state_codec import CodecError, StateColumns, decode_states, peek_count
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    ConflictAdvisory,
    ConflictAdvisoryArray,
    FlightPlanArray,
    WeatherForecast,
)
from atm_msgs.srv import QueryPolicy

from .builder import BuildCancelled, BuildError, TableBuilder
from .models import weather as weather_model
from .models.probe import ProbeLookup, velocity
from .pairs import closest_pairs
from .problems import PROBLEMS
from .query import PolicyLookup
from .resolution import (
    PairAdvice,
    PairStatus,
    ResolutionSettings,
    Resolver,
    Traffic,
    smallest_safe_change,
)
from .tables import TableError, load_table
from .weather_advice import AdviceSettings
from .weather_service import WeatherAdviser

EN_ROUTE_MODES = {
    AircraftState.CONTROL_SPEED,
    AircraftState.CONTROL_HEADING,
    AircraftState.CONTROL_ALTITUDE,
    AircraftState.LATERAL_NAVIGATION,
}
#: Problems whose tables the node serves as its conflict probe.
PROBE_PROBLEMS = ("probe", "probe-thesis")
#: Problems whose tables the node serves as table 'game' (relative state x1, x2, x3 of Eq. 3.29).
GAME_PROBLEMS = ("conflict", "conflict-cooperative", "conflict-deterministic", "conflict-small")
#: Flight modes of an en-route aircraft off its route on a vector (turning onto it, or holding it).
VECTOR_MODES = (AircraftState.CONTROL_HEADING, AircraftState.CONTROL_SPEED)
KM = 1000.0
#: Aircraft per /aircraft_states message above which the message is refused whole.
MAX_AIRCRAFT = 10_000
#: GIL switch interval of the node's process [s] (CPython's default is 0.005).
GIL_SWITCH_INTERVAL_S = 0.0005
EN_ROUTE_MODES_ARRAY = np.array(sorted(EN_ROUTE_MODES))
#: The ``region`` that owns the whole airspace.
UNBOUNDED = (-math.inf, math.inf, -math.inf, math.inf)


def region_bounds(value) -> tuple[float, float, float, float]:
    """The ``region`` parameter -> (east_min, east_max, north_min, north_max) [m].

    Raises:
        ValueError: not four numbers, a NaN, or a side whose min is not below its max.
    """
    bounds = tuple(float(v) for v in value)
    if len(bounds) != 4 or any(math.isnan(v) for v in bounds):
        raise ValueError(
            "region must be four numbers [east_min, east_max, north_min, north_max], got "
            f"{list(value)}"
        )
    east_min, east_max, north_min, north_max = bounds
    if not (east_min < east_max and north_min < north_max):
        raise ValueError(f"region {list(bounds)}: each min must be below its max")
    return east_min, east_max, north_min, north_max


def format_region(region: tuple[float, float, float, float]) -> str:
    """The region in km, e.g. "east [0, inf) x north [-inf, inf) km"."""

    def km(value: float) -> str:
        return f"{value / KM:g}" if math.isfinite(value) else ("inf" if value > 0 else "-inf")

    east_min, east_max, north_min, north_max = region
    return f"east [{km(east_min)}, {km(east_max)}) x north [{km(north_min)}, {km(north_max)}) km"


def region_mask(
    region: tuple[float, float, float, float], east: np.ndarray, north: np.ndarray
) -> np.ndarray:
    """Which positions (ENU [m]) lie in the region (each side half-open: min <= x < max)."""
    east_min, east_max, north_min, north_max = region
    return (east >= east_min) & (east < east_max) & (north >= north_min) & (north < north_max)


def in_region(region: tuple[float, float, float, float], east: float, north: float) -> bool:
    return bool(region_mask(region, np.array([east]), np.array([north]))[0])


def within_range(
    region: tuple[float, float, float, float],
    east: np.ndarray,
    north: np.ndarray,
    distance: float,
) -> np.ndarray:
    """Which positions lie closer than ``distance`` [m] to the region horizontally: the only
    possible intruders of its aircraft."""
    east_min, east_max, north_min, north_max = region
    with np.errstate(invalid="ignore"):
        outside_east = np.maximum(np.maximum(east_min - east, east - east_max), 0.0)
        outside_north = np.maximum(np.maximum(north_min - north, north - north_max), 0.0)
    return np.hypot(outside_east, outside_north) < distance


def columns_from_message(message: AircraftStateArray) -> StateColumns:
    """A decoded states message as the columns :func:`decode_states` gives (for encodings
    other than plain CDR)."""
    aircraft = message.aircraft
    doubles = np.array(
        [
            [
                a.position.x,
                a.position.y,
                a.position.z,
                a.true_airspeed,
                a.ground_velocity.x,
                a.ground_velocity.y,
                a.ground_velocity.z,
                a.heading,
                a.turn_rate,
                a.flight_path_angle,
                a.mass,
            ]
            for a in aircraft
        ],
        dtype=float,
    ).reshape(-1, 11)
    return StateColumns(
        stamp_sec=int(message.header.stamp.sec),
        stamp_nanosec=int(message.header.stamp.nanosec),
        frame_id=message.header.frame_id,
        callsign=[a.callsign for a in aircraft],
        wake_category=np.array([a.wake_category for a in aircraft], dtype=int),
        icao_type=[a.icao_type for a in aircraft],
        doubles=doubles,
        flight_mode=np.array([a.flight_mode for a in aircraft], dtype=int),
        edge_from=[a.edge_from for a in aircraft],
        edge_to=[a.edge_to for a in aircraft],
        edge_progress=np.array([a.edge_progress for a in aircraft], dtype=float),
        route=[tuple(a.route) for a in aircraft],
        holds_remaining=np.array([a.holds_remaining for a in aircraft], dtype=int),
        runway=[a.runway for a in aircraft],
        entry_time=np.array([a.entry_time for a in aircraft], dtype=float),
    )


class ServedTable:
    """A loaded table with what the node says about it (a policy table, or the conflict probe)."""

    def __init__(self, name: str, table, table_id: str) -> None:
        self.name = name
        self.table = table
        self.table_id = table_id
        self.probe = ProbeLookup.from_table(table) if table.problem in PROBE_PROBLEMS else None
        self.lookup = PolicyLookup(table) if self.probe is None else None
        self.kind = str(table.metadata.get("event", table.problem))
        self.time_step = float(
            table.metadata.get("time_step_s", table.parameters.get("time_step", 0.0))
        )


class ReachAvoidNode(Node):
    """The reach-avoid node; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("reach_avoid", **kwargs)
        default_table = str(Path.home() / ".cache" / "atm_reach" / "probe.atmr")
        self.declare_parameter(
            "conflict_table",
            default_table,
            parameter_descriptor(
                "Conflict-probe table file (built there if missing)", read_only=True
            ),
        )
        self.declare_parameter(
            "conflict_problem",
            "probe",
            parameter_descriptor(
                "Probe problem to build when the conflict table file is missing (probe, "
                "probe-thesis)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "game_table",
            "",
            parameter_descriptor(
                "Thesis game table served to queries as table 'game' (empty = none)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "tick_period",
            1.0,
            parameter_descriptor("Seconds between pair evaluations", low=0.05, high=60.0),
        )
        self.declare_parameter(
            "pair_range",
            200_000.0,
            parameter_descriptor(
                "Evaluate pairs closer than this horizontally [m]", low=1000.0, high=1_000_000.0
            ),
        )
        self.declare_parameter(
            "vertical_separation",
            300.0,
            parameter_descriptor(
                "Evaluate pairs closer than this vertically [m]", low=0.0, high=10_000.0
            ),
        )
        self.declare_parameter(
            "max_pairs",
            ResolutionSettings.max_pairs,
            parameter_descriptor(
                "Most ordered pairs evaluated per tick, the closest horizontally",
                low=2,
                high=1_000_000,
                integer=True,
            ),
        )
        defaults = ResolutionSettings()
        self.declare_parameter(
            "alert_threshold",
            defaults.alert_on,
            parameter_descriptor(
                "Probability of the own navigation above which an aircraft is vectored",
                low=0.0,
                high=1.0,
            ),
        )
        self.declare_parameter(
            "resume_threshold",
            defaults.alert_off,
            parameter_descriptor(
                "Probability of the direct course to the next waypoint at or below which a vector "
                "ends "
                "(below alert_threshold)",
                low=0.0,
                high=1.0,
            ),
        )
        self.declare_parameter(
            "resolution_target",
            defaults.target,
            parameter_descriptor(
                "Largest probability a chosen heading change may have against any intruder",
                low=0.0,
                high=1.0,
            ),
        )
        self.declare_parameter(
            "traffic_threshold",
            defaults.traffic,
            parameter_descriptor(
                "Probability from which a pair is a traffic advisory", low=0.0, high=1.0
            ),
        )
        self.declare_parameter(
            "min_hold",
            defaults.min_hold,
            parameter_descriptor(
                "Shortest time a vector is held before resuming [s]", low=0.0, high=3600.0
            ),
        )
        self.declare_parameter(
            "report_threshold",
            defaults.report,
            parameter_descriptor(
                "Advise only pairs whose collision probability reaches this (0 = every evaluated "
                "pair)",
                low=0.0,
                high=1.0,
            ),
        )
        self.declare_parameter(
            "auto_resolve",
            False,
            parameter_descriptor(
                "Send the vectors and resumes to the aircraft (else advisories only)"
            ),
        )
        self.declare_parameter(
            "frame_id",
            "map",
            parameter_descriptor("ENU frame the aircraft states must be in", read_only=True),
        )
        self.declare_parameter(
            "region",
            [-math.inf, math.inf, -math.inf, math.inf],
            parameter_descriptor(
                "Airspace this instance owns, [east_min, east_max, north_min, north_max] [m] in "
                "the ENU frame, each side half-open (min <= x < max); +-inf for no bound. It "
                "evaluates the pairs whose own ship it owns, against intruders anywhere within "
                "pair_range, and vectors and weather-advises only its own aircraft",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "weather_rebuild",
            True,
            parameter_descriptor(
                "Rebuild the weather table on every new forecast", read_only=True
            ),
        )
        self.declare_parameter(
            "weather_box",
            [-660_000.0, -460_000.0, -250_000.0, -150_000.0],
            parameter_descriptor(
                "Weather table domain and safe box [east_min, east_max, north_min, north_max] [m]",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "weather_target",
            [-493_000.0, -467_000.0, -213_000.0, -187_000.0],
            parameter_descriptor(
                "Weather table target box [east_min, east_max, north_min, north_max] [m]",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "weather_speed",
            7.1 * KM / 60.0,
            parameter_descriptor(
                "Aircraft speed of the weather table [m/s]", read_only=True, low=10.0, high=400.0
            ),
        )
        self.declare_parameter(
            "weather_shape",
            [201, 101, 40],
            parameter_descriptor(
                "Weather table grid nodes (east, north, heading), each >= 3, at most "
                f"{weather_model.MAX_GRID_NODES:,} in all",
                read_only=True,
            ),
        )
        advice_defaults = AdviceSettings()
        self.declare_parameter(
            "weather_advice",
            True,
            parameter_descriptor(
                "Advise every en-route aircraft whose route meets a forecast cell "
                "(/weather_advisories)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "weather_look_ahead",
            advice_defaults.look_ahead,
            parameter_descriptor(
                "Routes are checked against the forecast this far ahead [s]",
                read_only=True,
                low=60.0,
                high=7200.0,
            ),
        )
        self.declare_parameter(
            "weather_advice_period",
            30.0,
            parameter_descriptor(
                "Seconds of sim time between weather advice rounds (and on every forecast)",
                read_only=True,
                low=1.0,
                high=3600.0,
            ),
        )
        self.declare_parameter(
            "weather_grid_spacing",
            advice_defaults.grid_spacing,
            parameter_descriptor(
                "East and north node spacing of the advice tables [m]",
                read_only=True,
                low=500.0,
                high=20_000.0,
            ),
        )
        self.declare_parameter(
            "weather_builders",
            1,
            parameter_descriptor(
                "Advice tables built at the same time (child processes)",
                read_only=True,
                low=1,
                high=8,
                integer=True,
            ),
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._settings()  # inconsistent thresholds: ValueError before anything starts
        # a box, target or grid that no forecast could use: the same
        self._weather_grid().check_grid()

        self.frame_id = str(self.get_parameter("frame_id").value)
        self.region = region_bounds(self.get_parameter("region").value)  # ValueError if bad
        # replaced whole, never mutated: atomic swaps
        self.tables: dict[str, ServedTable] = {}
        self._lock = threading.Lock()
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="reach_tables")
        self._builder = TableBuilder()
        self._ticks = ThreadPoolExecutor(max_workers=1, thread_name_prefix="reach_ticks")
        self._weather_job: Future | None = None
        self._tick_job: Future | None = None
        self._tick_due = False  # a timer tick fell due while a tick was running
        # the states the last tick evaluated
        self._evaluated: StateColumns | None = None
        self._pending_forecast: WeatherForecast | None = None
        # Serialized /aircraft_states not decoded yet, oldest first (as bounded as the topic's
        # queue).
        self._raw_states: deque[bytes] = deque(maxlen=STREAM.depth)
        self._decoding = False
        # the newest states in the node's frame, as columns, and their serialized form (a
        # message object is made from it only when the weather advice asks)
        self._latest_states: StateColumns | None = None
        self._latest_raw: bytes | None = None
        self._latest_message: tuple[bytes, AircraftStateArray] | None = None
        # callsign -> waypoint -> ENU [m]
        self._waypoints: dict[str, dict[str, tuple[float, float]]] = {}
        self._resolver: Resolver | None = None
        self._resolver_table = ""
        self._vectors_taken_over = False
        self._advisory_pool: dict[tuple[str, str], ConflictAdvisory] = {}
        self._stats: dict[str, Any] = {
            "ticks": 0,
            "pairs": 0,
            "advised": 0,
            "tick_ms": 0.0,
            "evaluation_ms": 0.0,
            "decision_us_per_pair": 0.0,
            "invalid_states": 0,
            "duplicate_callsigns": 0,
            "out_of_table_speeds": 0,
            "rejected_messages": 0,
            "stale_messages": 0,
            "rejected_flight_plans": 0,
            "flight_plans": 0,
            "vectors": 0,
            "vectors_sent": 0,
            "resumes_sent": 0,
            "skipped_ticks": 0,
            "max_probability": 0.0,
            "weather_rebuild_s": math.nan,
            "weather_forecast_id": -1,
            "last_error": "",
        }

        self._stats["clock_resets"] = 0
        self._stats.update(
            region=format_region(self.region),
            owned_aircraft=0,
            halo_aircraft=0,
            decode_ms=0.0,
        )
        self.create_service(QueryPolicy, "reach/query_policy", self._on_query)
        self.create_subscription(
            AircraftStateArray, "aircraft_states", self._on_states, STREAM, raw=True
        )
        self.create_subscription(FlightPlanArray, "flight_plans", self._on_flight_plans, LATCHED)
        self.create_subscription(WeatherForecast, "weather/forecast", self._on_forecast, LATCHED)
        self.advisories_pub = self.create_publisher(
            ConflictAdvisoryArray, "conflict_advisories", LATCHED
        )
        self.markers_pub = self.create_publisher(MarkerArray, "reach/markers", LATCHED)
        self.commands_pub = self.create_publisher(AircraftCommand, "aircraft_commands", COMMANDS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self._tick_timer = self.create_timer(
            float(self.get_parameter("tick_period").value), self._on_tick_timer
        )
        # Diagnostics on the wall clock: readiness must show before any /clock arrives.
        self.create_timer(
            1.0, self._on_diagnostics_timer, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self._weather_adviser: WeatherAdviser | None = None
        if bool(self.get_parameter("weather_advice").value):
            settings = AdviceSettings(
                look_ahead=float(self.get_parameter("weather_look_ahead").value),
                grid_spacing=float(self.get_parameter("weather_grid_spacing").value),
            )
            self._weather_adviser = WeatherAdviser(
                self,
                settings,
                int(self.get_parameter("weather_builders").value),
                self.frame_id,
                self._weather_states,
                lambda: self._waypoints,
                EN_ROUTE_MODES,
                LATCHED,
            )
            self.create_timer(
                float(self.get_parameter("weather_advice_period").value),
                self._weather_adviser.request,
            )
        self._clock_jump = on_clock_reset(self, self._on_clock_reset)
        if self.region != UNBOUNDED:
            self.get_logger().info(
                f"owning region {format_region(self.region)}: pairs whose own ship lies in it "
                f"are evaluated, against intruders within pair_range of it"
            )
        self._load_conflict_table()
        self._load_game_table()

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        names = (
            "tick_period",
            "pair_range",
            "alert_threshold",
            "vertical_separation",
            "report_threshold",
            "resume_threshold",
            "resolution_target",
            "traffic_threshold",
            "min_hold",
        )
        for parameter in parameters:
            if parameter.name in names:
                value = float(parameter.value)
                if not math.isfinite(value) or value < 0:
                    return SetParametersResult(
                        successful=False, reason=f"{parameter.name} must be finite, >= 0"
                    )
        proposed = {p.name: p.value for p in parameters}
        try:
            self._settings(proposed)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        for parameter in parameters:
            if parameter.name == "tick_period":
                self._tick_timer.timer_period_ns = int(float(parameter.value) * 1e9)
                self._tick_timer.reset()
        return SetParametersResult(successful=True)

    def _settings(self, overrides: dict | None = None) -> ResolutionSettings:
        """The resolution settings from the parameters (``overrides`` taking precedence); raises
        ValueError."""
        overrides = overrides or {}

        def value(name: str) -> float:
            return (
                float(overrides[name])
                if name in overrides
                else float(self.get_parameter(name).value)
            )

        return ResolutionSettings(
            alert_on=value("alert_threshold"),
            alert_off=value("resume_threshold"),
            target=value("resolution_target"),
            traffic=value("traffic_threshold"),
            report=value("report_threshold"),
            min_hold=value("min_hold"),
            pair_range=value("pair_range"),
            vertical_separation=value("vertical_separation"),
            max_pairs=int(value("max_pairs")),
        )

    # ------------------------------------------------------------------ work off the executor
    # thread
    def _on_clock_reset(self, jump: float) -> None:
        self._stats["clock_resets"] += 1
        self.get_logger().warning(
            f"clock jumped back {-jump:.0f} s (a restarted simulator or a replayed recording): "
            "states, vectors and advisories cleared"
        )
        self._submit_tick_work(self._reset_traffic)

    def _reset_traffic(self) -> None:
        """Forget the old run's traffic (on the ticks worker, so that no tick sees half of it)."""
        with self._lock:
            self._raw_states.clear()
        self._latest_states = None
        self._latest_raw = None
        self._latest_message = None
        self._resolver = None
        self._vectors_taken_over = False
        self._advisory_pool = {}
        self.advisories_pub.publish(
            ConflictAdvisoryArray(
                header=Header(stamp=self.get_clock().now().to_msg(), frame_id=self.frame_id)
            )
        )

    def _submit_tick_work(self, job, *args) -> Future:
        """Run ``job`` on the ``reach_ticks`` worker (in submission order); its exceptions are
        logged."""
        future = self._ticks.submit(job, *args)
        future.add_done_callback(self._report_failure)
        return future

    def _report_failure(self, future: Future) -> None:
        error = None if future.cancelled() else future.exception()
        if error is not None and self.context.ok():  # not a tick cut short by the shutdown
            self._stats["last_error"] = f"{type(error).__name__}: {error}"
            self.get_logger().error(
                f"pair tick worker: {self._stats['last_error']}", throttle_duration_sec=10.0
            )

    def _on_tick_timer(self) -> None:
        with self._lock:
            self._tick_due = True
            if self._tick_job is not None and not self._tick_job.done():
                # never queue a tick behind a late one: coalesce it
                self._stats["skipped_ticks"] += 1
                return
            self._tick_job = self._submit_tick_work(self._run_ticks)

    def _run_ticks(self) -> None:
        """The timer's pair tick on the latest states, then :meth:`_catch_up`."""
        with self._lock:
            self._tick_due = False
        self._tick()
        self._catch_up()

    def _catch_up(self) -> None:
        """Evaluate the newest states once more if a timer tick fell due since the last tick and
        newer states have come (on the ticks worker, after a tick and after decoding).

        Late ticks are coalesced into one on the newest states, never lost: a simulation that
        stands still (``hold``, ``hold_at``) fires no further timer ticks, yet the states it
        stopped at get
        evaluated. A tick due while nothing newer has come waits for the next decoded states.
        """
        while True:
            with self._lock:
                if not self._tick_due or self._latest_states is self._evaluated:
                    return
                self._tick_due = False
            self._tick()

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
                if table.problem not in PROBE_PROBLEMS:
                    raise TableError(
                        f"{path}: a '{table.problem}' table, not a conflict probe "
                        f"({', '.join(PROBE_PROBLEMS)})"
                    )
                served = ServedTable("conflict", table, table.content_hash[:16])
            except (TableError, ValueError) as error:
                self._stats["last_error"] = str(error)
                self.get_logger().error(f"conflict table refused, serving NO_TABLE: {error}")
                return
            self._install(served)
            assert served.probe is not None  # a probe problem's table, checked above
            parameters = served.probe.parameters
            self.get_logger().info(
                f"conflict table {path} loaded ({table.problem}, "
                f"{'x'.join(map(str, table.grid.shape))}, "
                f"Rc {parameters.protected_radius:.0f} m, look-ahead {parameters.horizon:.0f} s, "
                "speeds "
                f"{parameters.speed_range[0]:.0f}-{parameters.speed_range[1]:.0f} m/s, id "
                f"{served.table_id})"
            )
            return
        if problem not in PROBE_PROBLEMS:
            self.get_logger().error(
                f"no table at {path} and {problem!r} is not a probe problem to build "
                f"({', '.join(PROBE_PROBLEMS)})"
            )
            return
        self.get_logger().info(
            f"no conflict table at {path}: building '{problem}' in the background"
        )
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
        self._install(ServedTable("conflict", table, table.content_hash[:16]))
        self.get_logger().info(
            f"conflict table built in {time.perf_counter() - started:.1f} s and written to {path}"
        )

    def _load_game_table(self) -> None:
        name = str(self.get_parameter("game_table").value)
        if not name:
            return
        try:
            table = load_table(Path(name).expanduser())
            if table.problem not in GAME_PROBLEMS:
                raise TableError(
                    f"{name}: a '{table.problem}' table, not a pairwise conflict game "
                    f"({', '.join(GAME_PROBLEMS)})"
                )
            served = ServedTable("game", table, table.content_hash[:16])
        except (TableError, ValueError) as error:
            self._stats["last_error"] = str(error)
            self.get_logger().error(f"game table refused: {error}")
            return
        self._install(served)
        self.get_logger().info(f"game table {name} loaded ({table.problem}, id {served.table_id})")

    def _on_forecast(self, message: WeatherForecast) -> None:
        if self._weather_adviser is not None:
            self._weather_adviser.on_forecast(message)
        if not bool(self.get_parameter("weather_rebuild").value):
            return
        if not message.snapshots or not message.snapshots[0].cells:
            self.get_logger().warning(
                f"forecast {message.forecast_id} has no cells: weather table kept",
                throttle_duration_sec=30.0,
            )
            return
        with self._lock:
            self._pending_forecast = message
            busy = self._weather_job is not None and not self._weather_job.done()
        if not busy:
            self._weather_job = self._worker.submit(self._rebuild_weather)

    def _weather_parameters(self, message: WeatherForecast) -> weather_model.CaseStudy2Parameters:
        from atm_common.conversions import forecast_from_message

        times, snapshots = forecast_from_message(message)
        lead = times - times[0]
        cells = [
            weather_model.CellForecast.from_storm_cells(snapshots, lead, index)
            for index in range(len(snapshots[0]))
        ]
        return replace(self._weather_grid(), cells=tuple(cells))

    def _weather_grid(self) -> weather_model.CaseStudy2Parameters:
        """Case study 2 with the parameters' speed, box, target and grid (the default cells)."""
        defaults = weather_model.CaseStudy2Parameters()
        return replace(
            defaults,
            aircraft=replace(
                defaults.aircraft, speed=float(self.get_parameter("weather_speed").value)
            ),
            box=_four(self.get_parameter("weather_box").value),
            target=_four(self.get_parameter("weather_target").value),
            shape=_three(self.get_parameter("weather_shape").value),
        )

    def _rebuild_weather(self) -> None:
        """Build weather tables until no newer forecast is waiting (a burst of forecasts builds
        once)."""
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
                self._stats["last_error"] = (
                    f"weather table for forecast {message.forecast_id} failed: {error}"
                )
                self.get_logger().error(
                    self._stats["last_error"] + "; the previous weather table stays"
                )
                continue
            seconds = time.perf_counter() - started
            table_id = f"forecast-{message.forecast_id}:{table.content_hash[:16]}"
            self._install(ServedTable("weather", table, table_id))
            self._stats["weather_rebuild_s"] = seconds
            self._stats["weather_forecast_id"] = int(message.forecast_id)
            self.get_logger().info(
                f"weather table for forecast {message.forecast_id} built in {seconds:.1f} s "
                f"(id {table_id})"
            )

    # ------------------------------------------------------------------ queries
    def _on_query(
        self, request: QueryPolicy.Request, response: QueryPolicy.Response
    ) -> QueryPolicy.Response:
        name = request.table or "conflict"
        served = self.tables.get(name)
        if served is None:
            response.status = QueryPolicy.Response.NO_TABLE
            response.status_message = f"no '{name[:64]}' table loaded" + (
                ""
                if name in ("conflict", "game", "weather")
                else " (tables: conflict, game, weather)"
            )
            response.probability = math.nan
            return response
        response.table_id = served.table_id
        response.table_kind = served.kind
        if served.probe is not None:
            return self._query_probe(served.probe, request, response)
        lookup = served.lookup
        assert lookup is not None  # every table but the probe has one
        steps = int(request.steps_to_go) or lookup.n_steps
        heading = request.relative_heading
        if math.isfinite(heading):
            # The weather table's heading axis starts at -pi, the conflict table's at 0.
            heading = (
                math.remainder(heading, 2 * math.pi)
                if name == "weather"
                else math.fmod(heading, 2 * math.pi) % (2 * math.pi)
            )
        answer = lookup.query_state((request.relative_x, request.relative_y, heading), steps)
        response.in_domain = answer.in_domain
        response.probability = answer.probability
        finite = all(
            math.isfinite(v)
            for v in (request.relative_x, request.relative_y, request.relative_heading)
        )
        if not answer.valid:
            response.status = QueryPolicy.Response.INVALID_INPUT
            response.status_message = (
                "non-finite relative state"
                if not finite
                else f"steps_to_go {request.steps_to_go} outside 1..{lookup.n_steps} (0 = all)"
            )
        elif not answer.in_domain:
            response.status = QueryPolicy.Response.OUT_OF_DOMAIN
            response.status_message = "state outside the table's grid"
        else:
            response.status = QueryPolicy.Response.OK
            response.maneuver, response.turn_rate = self._maneuver(answer.action[0])
        return response

    def _query_probe(
        self, probe: ProbeLookup, request: QueryPolicy.Request, response: QueryPolicy.Response
    ) -> QueryPolicy.Response:
        """One pair for the probe: own ship at the origin heading along x, the intruder at the
        relative state."""
        low, high = probe.parameters.speed_range
        nominal = 0.5 * (low + high)
        own_speed = request.own_speed or nominal
        intruder_speed = request.intruder_speed or nominal
        state = (
            request.relative_x,
            request.relative_y,
            request.relative_heading,
            own_speed,
            intruder_speed,
        )
        response.probability = math.nan
        if not all(math.isfinite(v) for v in state):
            response.status = QueryPolicy.Response.INVALID_INPUT
            response.status_message = "non-finite relative state or speed"
            return response
        if not bool(np.all(probe.speeds_covered(np.array([own_speed, intruder_speed])))):
            response.status = QueryPolicy.Response.OUT_OF_DOMAIN
            response.status_message = (
                f"speeds {own_speed:.1f}/{intruder_speed:.1f} m/s outside the table's "
                f"{low:.1f}-{high:.1f} m/s"
            )
            return response
        own_position = np.zeros((1, 2))
        intruder_position = np.array([[request.relative_x, request.relative_y]])
        intruder_velocity = velocity(
            np.array([request.relative_heading]), np.array([intruder_speed])
        )
        response.probability = float(
            probe.pair_probability(
                own_position[0],
                velocity(np.zeros(()), np.asarray(own_speed)),
                intruder_position[0],
                intruder_velocity[0],
            )
        )
        values = probe.action_values(
            own_position, np.zeros(1), np.array([own_speed]), intruder_position, intruder_velocity
        )[0]
        response.in_domain = True
        response.action_heading_changes = probe.heading_changes.tolist()
        response.action_values = values.tolist()
        settings = self._settings()
        change = 0.0
        if response.probability > settings.alert_on:
            change = float(
                probe.heading_changes[
                    smallest_safe_change(probe.heading_changes, values, settings.target)
                ]
            )
        response.heading_change = change
        response.maneuver = (
            ConflictAdvisory.LEFT
            if change > 0
            else ConflictAdvisory.RIGHT
            if change < 0
            else ConflictAdvisory.STRAIGHT
        )
        response.status = QueryPolicy.Response.OK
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

    # ------------------------------------------------------------------ flight plans
    def _on_flight_plans(self, message: FlightPlanArray) -> None:
        """Keep every plan's waypoint positions; an invalid message is refused whole."""
        from atm_common.conversions import flight_plans_from_message

        if message.header.frame_id != self.frame_id:
            self._stats["rejected_flight_plans"] += 1
            self.get_logger().warning(
                f"flight plans in frame '{message.header.frame_id[:64]}', expected "
                f"'{self.frame_id}': ignored",
                throttle_duration_sec=10.0,
            )
            return
        try:
            plans = flight_plans_from_message(message)
        except ValueError as error:
            self._stats["rejected_flight_plans"] += 1
            self.get_logger().warning(
                f"flight plans refused, the previous ones stay: {str(error)[:200]}",
                throttle_duration_sec=10.0,
            )
            return
        self._waypoints = {
            plan.callsign: {name: (float(p[0]), float(p[1])) for name, p in plan.route}
            for plan in plans
        }
        self._stats["flight_plans"] = len(plans)
        if self._weather_adviser is not None:
            # the routes changed: which aircraft meet the weather may too
            self._weather_adviser.request()

    # ------------------------------------------------------------------ pairs
    def _on_states(self, raw: bytes) -> None:
        """Queue a serialized states message for the ticks worker (decoding it costs
        milliseconds)."""
        with self._lock:
            self._raw_states.append(raw)
            if self._decoding:
                return
            self._decoding = True
        self._submit_tick_work(self._decode_states)

    def _decode_states(self) -> None:
        """Decode the queued states messages in arrival order; the last one in the node's frame is
        kept.

        A message of more than MAX_AIRCRAFT aircraft is refused whole, before it is decoded.
        Plain CDR is read into columns without a message object per aircraft
        (:func:`atm_common.state_codec.decode_states`); any other encoding goes through rclpy.
        """
        while True:
            with self._lock:
                if not self._raw_states:
                    self._decoding = False
                    break
                raw = self._raw_states.popleft()
            started = time.perf_counter()
            count = peek_count(raw)
            message: AircraftStateArray | None = None
            if count < 0:
                message = deserialize_message(raw, AircraftStateArray)
                count = len(message.aircraft)
            if count > MAX_AIRCRAFT:
                self._stats["rejected_messages"] += 1
                self.get_logger().warning(
                    f"aircraft states of {count} aircraft, more than MAX_AIRCRAFT "
                    f"({MAX_AIRCRAFT}) in one message: refused, the previous states stay",
                    throttle_duration_sec=10.0,
                )
                continue
            try:
                states = (
                    decode_states(raw, labels=False)
                    if message is None
                    else columns_from_message(message)
                )
            except CodecError as error:
                self._stats["rejected_messages"] += 1
                self.get_logger().warning(
                    f"aircraft states not readable ({error}): refused, the previous states stay",
                    throttle_duration_sec=10.0,
                )
                continue
            if states.frame_id != self.frame_id:
                self._stats["rejected_messages"] += 1
                self.get_logger().warning(
                    f"aircraft states in frame '{states.frame_id[:64]}', expected "
                    f"'{self.frame_id}': ignored",
                    throttle_duration_sec=10.0,
                )
                continue
            age = self.get_clock().now().nanoseconds * 1e-9 - states.stamp
            if age > STALE_INPUT_AGE:
                self._stats["stale_messages"] += 1
                self.get_logger().warning(
                    f"aircraft states stamped {age:.0f} s behind the clock: stale (used)",
                    throttle_duration_sec=10.0,
                )
            self._stats["decode_ms"] = (time.perf_counter() - started) * 1e3
            self._latest_states = states
            self._latest_raw = raw
            if self._weather_adviser is not None:
                self._weather_adviser.on_states()
        self._catch_up()

    def _weather_states(self) -> AircraftStateArray | None:
        """The newest states as a message, for the weather advice (made from the serialized
        states when first asked for; only the aircraft this instance owns)."""
        raw, cached = self._latest_raw, self._latest_message
        if raw is None:
            return None
        if cached is not None and cached[0] is raw:
            return cached[1]
        message = deserialize_message(raw, AircraftStateArray)
        if self.region != UNBOUNDED:
            message.aircraft = [
                state
                for state in message.aircraft
                if in_region(self.region, state.position.x, state.position.y)
            ]
        self._latest_message = (raw, message)
        return message

    def _traffic(self, states: StateColumns) -> tuple[np.ndarray, Traffic, np.ndarray]:
        """The usable en-route aircraft of a states message that this instance's pairs can involve
        (bad ones counted and logged).

        Returns:
            (their indices in ``states``, their arrays, which of them this instance owns).
        """
        modes = states.flight_mode
        en_route = np.flatnonzero(np.isin(modes, EN_ROUTE_MODES_ARRAY))
        values = np.column_stack(
            [states.position[en_route], states.heading[en_route], states.true_airspeed[en_route]]
        )
        # A callsign given twice keeps its first en-route state, finite or not.
        seen: set[str] = set()
        first = np.zeros(len(en_route), dtype=bool)
        duplicates = []
        for row, index in enumerate(en_route.tolist()):
            callsign = states.callsign[index]
            if callsign in seen:
                duplicates.append(callsign)
            else:
                seen.add(callsign)
                first[row] = True
        if duplicates:
            self._stats["duplicate_callsigns"] += len(duplicates)
            self.get_logger().warning(
                f"callsigns given twice in one states message, first state kept: "
                f"{', '.join(c[:16] for c in duplicates[:5])}",
                throttle_duration_sec=10.0,
            )
        finite = np.all(np.isfinite(values), axis=1)
        if not np.all(finite[first]):
            bad = [states.callsign[i][:16] for i in en_route[first & ~finite]]
            self._stats["invalid_states"] += len(bad)
            self.get_logger().warning(
                f"non-finite state for {', '.join(bad[:5])}: left out of the pair check",
                throttle_duration_sec=10.0,
            )
        keep = finite & first
        pair_range = float(self.get_parameter("pair_range").value)
        owned = region_mask(self.region, values[:, 0], values[:, 1])
        nearby = keep & (owned | within_range(self.region, values[:, 0], values[:, 1], pair_range))
        index, values, owned = en_route[nearby], values[nearby], owned[nearby]
        waypoints = np.full((len(index), 2), np.nan)
        for row, i in enumerate(index.tolist()):
            route = states.route[i]
            if route:
                position = self._waypoints.get(states.callsign[i], {}).get(route[0])
                if position is not None:
                    waypoints[row] = position
        traffic = Traffic(
            tuple(states.callsign[i] for i in index.tolist()),
            values[:, :2],
            values[:, 2],
            values[:, 3],
            values[:, 4],
            waypoints,
        )
        self._stats["owned_aircraft"] = int(np.count_nonzero(owned))
        self._stats["halo_aircraft"] = int(len(owned) - np.count_nonzero(owned))
        return index, traffic, owned

    def _current_resolver(self, served: ServedTable, probe: ProbeLookup) -> Resolver:
        """The resolver of the served probe with the present settings (its vectors kept across
        setting changes)."""
        settings = self._settings()
        if self._resolver is None or self._resolver_table != served.table_id:
            self._resolver = Resolver(probe, settings)
            self._resolver_table = served.table_id
        elif self._resolver.settings != settings:
            self._resolver.settings = settings
        self._resolver.vectors_flown = bool(self.get_parameter("auto_resolve").value)
        return self._resolver

    def _tick(self) -> None:
        states = self._latest_states
        served = self.tables.get("conflict")
        self._evaluated = states
        if states is None:
            return
        started = time.perf_counter()
        header = Header(frame_id=self.frame_id)
        header.stamp.sec, header.stamp.nanosec = states.stamp_sec, states.stamp_nanosec
        index, traffic, owned = self._traffic(states)
        advisories = ConflictAdvisoryArray(header=header)
        auto_resolve = bool(self.get_parameter("auto_resolve").value)
        max_pairs = int(self.get_parameter("max_pairs").value)
        max_probability = 0.0
        dropped = 0
        if served is None or served.probe is None:
            if len(index) >= 2:
                selection = closest_pairs(
                    traffic.position,
                    traffic.altitude,
                    float(self.get_parameter("pair_range").value),
                    float(self.get_parameter("vertical_separation").value),
                    max_pairs,
                    owned=None if self.region == UNBOUNDED else owned,
                )
                dropped = selection.dropped
                advisories.advisories = [
                    ConflictAdvisory(
                        ownship=traffic.callsigns[i],
                        intruder=traffic.callsigns[j],
                        status=ConflictAdvisory.NO_TABLE,
                        status_message="no conflict table loaded yet",
                        collision_probability=math.nan,
                    )
                    for i, j in zip(selection.own.tolist(), selection.intruder.tolist())
                ]
            self._stats["pairs"] = len(advisories.advisories)
        else:
            probe = served.probe
            resolver = self._current_resolver(served, probe)
            now = states.stamp
            if auto_resolve and not self._vectors_taken_over:
                self._take_over_vectors(resolver, states, index[owned], now)
            result = resolver.tick(now, traffic, None if self.region == UNBOUNDED else owned)
            evaluation = time.perf_counter() - started
            self._stats["evaluation_ms"] = evaluation * 1e3
            self._stats["decision_us_per_pair"] = evaluation * 1e6 / max(1, result.pairs)
            self._stats["pairs"] = result.pairs
            dropped = result.pairs_dropped
            self._stats["vectors"] = len(resolver.vectors)
            self._stats["out_of_table_speeds"] = int(
                np.count_nonzero(~probe.speeds_covered(traffic.speed[owned]))
            )
            advisories.advisories = self._advisories(result.advice, served, probe)
            probabilities = [a.probability for a in result.advice if math.isfinite(a.probability)]
            max_probability = max(probabilities, default=0.0)
            if auto_resolve:
                self._send(result.commands)
        self._stats["pairs_dropped"] = dropped
        if dropped:
            self.get_logger().warning(
                f"{self._stats['pairs'] + dropped} ordered pairs in range, more than max_pairs "
                f"({max_pairs}): the "
                f"{self._stats['pairs']} closest evaluated, {dropped} dropped",
                throttle_duration_sec=10.0,
            )
        self._stats["advised"] = len(advisories.advisories)
        self.advisories_pub.publish(advisories)
        if self.markers_pub.get_subscription_count():
            row = {callsign: i for i, callsign in zip(index.tolist(), traffic.callsigns)}
            positions: dict[str, tuple[float, float, float]] = {}
            for advisory in advisories.advisories:
                for callsign in (advisory.ownship, advisory.intruder):
                    x, y, z = (float(v) for v in states.position[row[callsign]])
                    positions[callsign] = (x, y, z)
            self.markers_pub.publish(self._markers(header, positions, advisories.advisories))
        self._stats["ticks"] += 1
        self._stats["tick_ms"] = (time.perf_counter() - started) * 1e3
        self._stats["max_probability"] = float(max_probability)

    def _take_over_vectors(
        self, resolver: Resolver, states: StateColumns, owned: np.ndarray, now: float
    ) -> None:
        """At the first tick after a (re)start, adopt the vectors an earlier instance of this node
        gave.

        An aircraft off its route on a heading (CONTROL_HEADING while it turns onto it,
        CONTROL_SPEED once it holds it) that still has route waypoints keeps that heading
        until told otherwise: it is ours to resume once its route is clear. Only the aircraft
        this instance owns (``owned``: their indices in ``states``) are taken over.
        """
        self._vectors_taken_over = True
        for i in owned.tolist():
            callsign = states.callsign[i]
            if (
                int(states.flight_mode[i]) in VECTOR_MODES
                and states.route[i]
                and callsign not in resolver.vectors
            ):
                heading = float(states.heading[i])
                resolver.adopt(callsign, heading, now)
                self.get_logger().info(
                    f"{callsign}: on a vector (heading {math.degrees(heading):.0f} "
                    "deg ENU) when this node started: taken over"
                )

    def _send(self, commands) -> None:
        stamp = self.get_clock().now().to_msg()
        for command in commands:
            if command.resume:
                message = AircraftCommand(
                    header=Header(stamp=stamp, frame_id=self.frame_id),
                    callsign=command.callsign,
                    command_type=AircraftCommand.RESUME_NAV,
                )
                self._stats["resumes_sent"] += 1
                self.get_logger().info(
                    f"{command.callsign}: resume navigation (p = {command.probability:.4f})"
                )
            else:
                message = AircraftCommand(
                    header=Header(stamp=stamp, frame_id=self.frame_id),
                    callsign=command.callsign,
                    command_type=AircraftCommand.HEADING,
                    heading=command.heading,
                )
                self._stats["vectors_sent"] += 1
                self.get_logger().info(
                    f"{command.callsign}: heading {math.degrees(command.heading):.0f} deg ENU "
                    f"(p = {command.probability:.3f} against {command.intruder})"
                )
            self.commands_pub.publish(message)

    def _advisories(
        self, advice: list[PairAdvice], served: ServedTable, probe: ProbeLookup
    ) -> list[ConflictAdvisory]:
        """ConflictAdvisory messages of the resolver's pairs.

        One message object per pair is kept and updated from tick to tick: creating
        hundreds of message objects costs more than the whole table lookup.
        """
        horizon = probe.parameters.horizon
        changes = probe.heading_changes.tolist()
        pool, self._advisory_pool = self._advisory_pool, {}
        advisories = []
        for pair in advice:
            key = (pair.own, pair.intruder)
            advisory = pool.get(key) or ConflictAdvisory(ownship=pair.own, intruder=pair.intruder)
            advisory.relative_x, advisory.relative_y, advisory.relative_heading = (
                float(v) for v in pair.relative_state
            )
            advisory.collision_probability = pair.probability
            advisory.heading_change = pair.heading_change
            advisory.maneuver = (
                ConflictAdvisory.LEFT
                if pair.heading_change > 0
                else ConflictAdvisory.RIGHT
                if pair.heading_change < 0
                else ConflictAdvisory.STRAIGHT
            )
            advisory.turn_rate = 0.0
            advisory.alert_level = int(pair.alert_level)
            advisory.time_to_closest_approach = pair.time_to_closest_approach
            advisory.distance_at_closest_approach = pair.distance_at_closest_approach
            advisory.horizon, advisory.table_id = horizon, served.table_id
            if pair.status == PairStatus.OK:
                advisory.status, advisory.status_message = ConflictAdvisory.OK, ""
                advisory.action_heading_changes = changes
                advisory.action_values = pair.action_values.tolist()
            else:
                advisory.status = ConflictAdvisory.OUT_OF_TABLE_SPEEDS
                low, high = probe.parameters.speed_range
                advisory.status_message = (
                    f"a speed outside the table's {low:.0f}-{high:.0f} m/s: no advice"
                )
                advisory.action_heading_changes, advisory.action_values = [], []
            self._advisory_pool[key] = advisory
            advisories.append(advisory)
        return advisories

    def _markers(
        self,
        header: Header,
        positions: dict[str, tuple[float, float, float]],
        advisories: list[ConflictAdvisory],
    ) -> MarkerArray:
        """A line per advised pair, green (safe) to red (collision probability 1)."""
        line = Marker(
            header=header,
            ns="conflict_pairs",
            id=0,
            type=Marker.LINE_LIST,
            action=Marker.ADD,
            scale=Vector3(x=500.0, y=0.0, z=0.0),
        )
        line.pose.orientation.w = 1.0
        for advisory in advisories:
            if advisory.ownship > advisory.intruder or advisory.status != ConflictAdvisory.OK:
                continue  # one line per unordered pair
            p = float(advisory.collision_probability)
            colour = ColorRGBA(r=min(1.0, 2 * p), g=max(0.0, 1.0 - 2 * p), b=0.0, a=1.0)
            line.points += [
                Point(
                    x=positions[advisory.ownship][0],
                    y=positions[advisory.ownship][1],
                    z=positions[advisory.ownship][2],
                ),
                Point(
                    x=positions[advisory.intruder][0],
                    y=positions[advisory.intruder][1],
                    z=positions[advisory.intruder][2],
                ),
            ]
            line.colors += [colour, colour]
        markers = [Marker(header=header, action=Marker.DELETEALL)]
        if line.points:
            markers.append(line)
        return MarkerArray(markers=markers)

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        tables = self.tables
        values = {name: str(value) for name, value in self._stats.items()}
        if self._weather_adviser is not None:
            values.update(
                {name: str(value) for name, value in self._weather_adviser.stats.items()}
            )
        for name, served in tables.items():
            values[f"table_{name}"] = served.table_id
        conflict_loaded = "conflict" in tables
        values[READY_KEY] = str(conflict_loaded).lower()
        level = DiagnosticStatus.OK if conflict_loaded else DiagnosticStatus.WARN
        message = "serving" if conflict_loaded else "no conflict table yet"
        stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(
            node_diagnostics(self, "atm_reach", level, message, values, stamp)
        )

    def destroy_node(self) -> None:
        if self._weather_adviser is not None:
            self._weather_adviser.stop()
        self._builder.stop()
        self._ticks.shutdown(wait=True, cancel_futures=True)
        self._worker.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()


def _four(values) -> tuple[float, float, float, float]:
    """A four-number parameter (a box [east_min, east_max, north_min, north_max] [m])."""
    a, b, c, d = (float(v) for v in values)
    return a, b, c, d


def _three(values) -> tuple[int, int, int]:
    """A three-integer parameter (a grid shape)."""
    a, b, c = (int(v) for v in values)
    return a, b, c


def make_executor() -> Executor:
    """The rclpy EventsExecutor where this rclpy has it (7.1.4 and later), else a
    SingleThreadedExecutor.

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
    # run_node spins with spin_once and a timeout, not spin(): the EventsExecutor of rclpy
    # 7.1.6 spins a core at 100 % inside spin() and never returns from it on SIGINT.
    run_node("reach_avoid", ReachAvoidNode, args, make_executor=make_executor)


if __name__ == "__main__":
    main()
