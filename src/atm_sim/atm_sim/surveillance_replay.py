"""ROS 2 node `surveillance_replay`: recorded ADS-B state vectors onto the graph, on their time.

Reads a recording (OpenSky / ``traffic``-style CSV, JSON, JSON.gz or Parquet state vectors,
:mod:`atm_sim.state_vectors`) once at start, cleans each aircraft's track
(:mod:`atm_sim.replay`: interpolation, stale positions held then dropped, jumps rejected) and
plays it back:

* ``/clock`` (rosgraph_msgs/Clock) starts at the recording's own UTC time (its first report,
  or ``start``) and moves on by ``min(1 s, 1/publish_rate)`` steps of sim time at
  ``real_time_factor`` sim seconds per wall second (0 = as fast as possible). The node paces
  itself on the wall clock (steady time), never on ``/clock``.
* ``aircraft_states`` (atm_msgs/AircraftStateArray, reliable, depth 10) every
  ``1/publish_rate`` sim seconds: each live aircraft in the map frame ``frame_id`` about the
  frame origin (:class:`atm_common.geodesy.LocalTangentPlane`: x, y the tangent-plane east and
  north, z the barometric altitude above the origin's height), flight mode LATERAL_NAVIGATION
  with an empty route, true airspeed and heading from ground velocity less the known wind
  (else the ground speed and the track; ``airspeed_source`` on /diagnostics says which),
  wake category, type and mass from the ICAO type (``ZZZZ`` and defaults when unknown).
* ``frame_origin`` (sensor_msgs/NavSatFix, latched: reliable, transient local, depth 1): the
  frame's origin, WGS-84 latitude and longitude [deg] and ellipsoidal height [m], stamped at
  the recording's start, so that recordings and displays can be georeferenced and any node can
  convert back (:meth:`~atm_common.geodesy.LocalTangentPlane.map_to_geodetic`).
* ``/diagnostics`` every wall second (status ``atm_sim: <node name>``): ``ready``, rows read,
  bad rows (and by reason), rows on the ground, repeated reports and positions, outliers,
  stale drops, aircraft live and coasting, aircraft of unknown type, the airspeed source,
  the achieved real-time factor. WARN while rows or reports were skipped, OK otherwise.
* Subscribes to ``wind`` (atm_msgs/WindField, latched) for the known wind, unless the
  ``wind`` parameter gives a uniform one.

With ``hold`` true the replay stands still at its current time and republishes ``/clock``
and the states once per wall second (the start's traffic when held before the first step);
``hold_at`` T stands still the same way before passing sim time T until it is moved later
(the simulator's parameters, for closed loops that a busy machine cannot break).

Failure modes: a recording that cannot be read (missing, corrupted, truncated, wrong
columns: :class:`~atm_sim.state_vectors.RecordingError`), a bad origin, column map or time
window is one FATAL line and exit code 2 (``run_node``). Bad rows are skipped and counted. At
the end of the recording (or ``end``, or ``duration``) the node logs a summary and exits 0
(``stop_at_end``); SIGINT exits 0.
"""

from __future__ import annotations

import datetime
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import NavSatFix, NavSatStatus

from atm_common import conversions
from atm_common.geodesy import LocalTangentPlane
from atm_common.ros_common import (
    LATCHED,
    READY_KEY,
    STREAM,
    node_diagnostics,
    parameter_descriptor,
    run_node,
)
from atm_common.wind import WindModel
from atm_msgs.msg import AircraftStateArray, WindField

from .aircraft_types import read_type_database
from .replay import Replay, ReplaySettings, Snapshot
from .state_vectors import FORMATS, ReadReport, RecordingError, TableSchema, read_state_vectors

TICK_PERIOD = 0.01  # wall seconds between pacing ticks
TICK_BUDGET = 0.05  # most wall seconds of stepping per tick
HOLD_PERIOD = 1.0  # wall seconds between republications while held
MAX_CLOCK_STEP = 1.0  # [s of sim time] longest step between /clock messages


def parse_utc(text: str) -> float:
    """An ISO 8601 time ("2018-08-01T08:00:00Z"; UTC when no offset) -> seconds since the epoch.

    Raises:
        ValueError: not such a time.
    """
    try:
        moment = datetime.datetime.fromisoformat(text.strip())
    except ValueError:
        raise ValueError(
            f"{text!r} is not an ISO 8601 time such as 2018-08-01T08:00:00Z"
        ) from None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=datetime.UTC)
    return moment.timestamp()


def format_utc(seconds: float) -> str:
    """Seconds since the epoch -> "2018-08-01 08:00:00Z"."""
    moment = datetime.datetime.fromtimestamp(round(seconds), tz=datetime.UTC)
    return moment.strftime("%Y-%m-%d %H:%M:%SZ")


def parse_pairs(text: str, what: str) -> dict[str, str]:
    """ "a=x, b=y" -> {"a": "x", "b": "y"}.

    Raises:
        ValueError: an item without "=".
    """
    pairs = {}
    for item in text.split(","):
        if not item.strip():
            continue
        key, separator, value = item.partition("=")
        if not separator or not key.strip():
            raise ValueError(f"{what}: {item.strip()!r} is not field=value")
        pairs[key.strip()] = value.strip()
    return pairs


class SurveillanceReplayNode(Node):
    """The replay node; see the module docstring for its topics."""

    def __init__(self, **kwargs) -> None:
        super().__init__("surveillance_replay", **kwargs)
        self._declare_parameters()
        parameter = self.get_parameter
        self.file = str(parameter("file").value)
        if not self.file:
            raise ValueError("parameter 'file' must name a recording")
        schema = TableSchema.preset(str(parameter("columns").value)).with_overrides(
            parse_pairs(str(parameter("column_map").value), "column_map"),
            {
                key: float(value)
                for key, value in parse_pairs(
                    str(parameter("unit_factors").value), "unit_factors"
                ).items()
            },
        )
        started = time.monotonic()
        vectors, self.report = read_state_vectors(
            self.file, str(parameter("format").value), schema
        )
        read_seconds = time.monotonic() - started
        self.read_rate = self.report.rows_read / max(read_seconds, 1e-9)

        origin = self._optional_array("origin")
        if origin is None:
            latitude = 0.5 * (
                float(vectors.latitude_deg.min()) + float(vectors.latitude_deg.max())
            )
            longitude = 0.5 * (
                float(vectors.longitude_deg.min()) + float(vectors.longitude_deg.max())
            )
            origin = [latitude, longitude, 0.0]
        if len(origin) != 3:
            raise ValueError(
                f"origin must be [latitude deg, longitude deg, height m], got {origin}"
            )
        self.frame = LocalTangentPlane(*(float(v) for v in origin))
        wind = self._optional_array("wind")
        if wind is not None and (len(wind) != 2 or not all(math.isfinite(v) for v in wind)):
            raise ValueError(f"wind must be [east m/s, north m/s], got {wind}")
        self.uniform_wind = (float(wind[0]), float(wind[1])) if wind is not None else None
        self.wind_model: WindModel | None = None

        types_file = str(parameter("aircraft_types").value)
        type_database = read_type_database(types_file) if types_file else None
        settings = ReplaySettings(
            stale_timeout=float(parameter("stale_timeout").value),
            max_gap=float(parameter("max_gap").value),
            max_speed=float(parameter("max_speed").value),
        )
        self.replay = Replay(vectors, self.frame, settings, type_database)

        start_text, end_text = str(parameter("start").value), str(parameter("end").value)
        self.start_time = parse_utc(start_text) if start_text else self.replay.start
        self.end_time = (
            parse_utc(end_text) if end_text else self.replay.end + settings.stale_timeout
        )
        duration = float(parameter("duration").value)
        if duration > 0:
            self.end_time = min(self.end_time, self.start_time + duration)
        if not self.replay.start - 1e-9 <= self.start_time < self.replay.end:
            raise ValueError(
                f"start {format_utc(self.start_time)} is outside the recording "
                f"({format_utc(self.replay.start)} to {format_utc(self.replay.end)})"
            )
        if self.end_time <= self.start_time:
            raise ValueError(
                f"end {format_utc(self.end_time)} is not after start {format_utc(self.start_time)}"
            )

        self.frame_id = str(parameter("frame_id").value)
        self.publish_rate = float(parameter("publish_rate").value)
        self.real_time_factor = float(parameter("real_time_factor").value)
        self.stop_at_end = bool(parameter("stop_at_end").value)
        self.progress_period = float(parameter("progress_period").value)
        self.hold = bool(parameter("hold").value)
        self.hold_at = float(parameter("hold_at").value)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.clock_pub = self.create_publisher(ClockMessage, "/clock", STREAM)
        self.states_pub = self.create_publisher(AircraftStateArray, "aircraft_states", STREAM)
        self.origin_pub = self.create_publisher(NavSatFix, "frame_origin", LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self.create_subscription(WindField, "wind", self._on_wind, LATCHED)

        self.states = conversions.StateArrayBuilder(self.frame_id)
        self.time = self.start_time
        self.done = False
        self._live = 0
        self._coasting = 0
        self._last_snapshot: Snapshot | None = None
        self._next_states = self.start_time
        self._next_progress = self.start_time
        self._last_hold_publication = -math.inf
        self._wall_start = time.monotonic()
        self._behind = False
        self._anchor()
        self._publish_origin()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(TICK_PERIOD, self._tick, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        pace = (
            "as fast as possible"
            if self.real_time_factor == 0
            else f"{self.real_time_factor:g}x real time"
        )
        self.get_logger().info(
            f"{self.file}: {self.report.summary()}; read at {self.read_rate:,.0f} rows/s; "
            f"{self.replay.aircraft} aircraft, {self.replay.outliers} outliers, "
            f"{self.replay.repeated_positions} repeated positions, "
            f"{self.replay.types_unknown} of unknown type (ZZZZ)"
        )
        self.get_logger().info(
            f"frame '{self.frame_id}' origin {self.frame.latitude_deg:.6f} deg, "
            f"{self.frame.longitude_deg:.6f} deg, {self.frame.height:.1f} m; "
            f"{format_utc(self.start_time)} to {format_utc(self.end_time)}, {pace}; "
            f"airspeed from {self.airspeed_source}{'; held' if self.hold else ''}"
        )
        self._publish_due()

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self) -> None:
        declare = self.declare_parameter
        declare(
            "file",
            "",
            parameter_descriptor("Recording of state vectors (CSV, JSON, JSON.gz, Parquet)", True),
        )
        declare(
            "format",
            "auto",
            parameter_descriptor(
                f"Recording format: auto (from the file name) or one of {', '.join(FORMATS)}",
                read_only=True,
            ),
        )
        declare(
            "columns",
            "traffic",
            parameter_descriptor(
                "Column preset: traffic (timestamp, icao24, callsign, latitude, longitude, "
                "altitude [ft], groundspeed [kt], track [deg], vertical_rate [ft/min]) or opensky "
                "(time, lat, lon, baroaltitude [m], velocity [m/s], heading, vertrate [m/s])",
                read_only=True,
            ),
        )
        declare(
            "column_map",
            "",
            parameter_descriptor(
                "Column names replacing the preset's, 'field=column,...' (e.g. "
                "'altitude=geoaltitude,typecode=type')",
                read_only=True,
            ),
        )
        declare(
            "unit_factors",
            "",
            parameter_descriptor(
                "SI value of a column's unit replacing the preset's, 'field=factor,...' (e.g. "
                "'altitude=1.0' for metres; timestamp=0.001 for milliseconds, 0 = inferred)",
                read_only=True,
            ),
        )
        declare(
            "origin",
            Parameter.Type.DOUBLE_ARRAY,
            parameter_descriptor(
                "Frame origin [latitude deg, longitude deg, ellipsoidal height m]; unset = the "
                "centre of the recording's latitude/longitude box at 0 m",
                read_only=True,
            ),
        )
        declare(
            "wind",
            Parameter.Type.DOUBLE_ARRAY,
            parameter_descriptor(
                "Known uniform wind [east m/s, north m/s]; unset = the latest message on the "
                "wind topic, or none (true airspeed = ground speed)",
                read_only=True,
            ),
        )
        declare(
            "aircraft_types",
            "",
            parameter_descriptor(
                "CSV with icao24 and typecode columns (OpenSky's aircraft database) for tables "
                "without a typecode column; empty = none",
                read_only=True,
            ),
        )
        declare(
            "frame_id",
            "map",
            parameter_descriptor("ENU frame of the published states", read_only=True),
        )
        declare(
            "start",
            "",
            parameter_descriptor(
                "UTC time to start at (ISO 8601, e.g. 2018-08-01T08:00:00Z); empty = the "
                "recording's first report",
                read_only=True,
            ),
        )
        declare(
            "end",
            "",
            parameter_descriptor(
                "UTC time to end at (ISO 8601); empty = the last report plus stale_timeout",
                read_only=True,
            ),
        )
        declare(
            "duration",
            0.0,
            parameter_descriptor(
                "Sim seconds to replay from the start at most; 0 = up to the end",
                read_only=True,
                low=0.0,
                high=1.0e7,
            ),
        )
        declare(
            "publish_rate",
            1.0,
            parameter_descriptor(
                "Aircraft states per second of sim time [Hz]", low=0.01, high=100.0
            ),
        )
        declare(
            "real_time_factor",
            1.0,
            parameter_descriptor(
                "Sim seconds per wall second; 0 = as fast as possible", low=0.0, high=100000.0
            ),
        )
        declare(
            "stale_timeout",
            30.0,
            parameter_descriptor(
                "An aircraft with no next report in reach coasts this long on its last velocity, "
                "then is dropped [s]",
                read_only=True,
                low=0.0,
                high=3600.0,
            ),
        )
        declare(
            "max_gap",
            60.0,
            parameter_descriptor(
                "Reports further apart are not interpolated across [s]",
                read_only=True,
                low=0.0,
                high=3600.0,
            ),
        )
        declare(
            "max_speed",
            400.0,
            parameter_descriptor(
                "Horizontal speed implied between reports above which a report is a jump "
                "(outlier) [m/s]",
                read_only=True,
                low=50.0,
                high=2000.0,
            ),
        )
        declare(
            "stop_at_end",
            True,
            parameter_descriptor(
                "Exit when the recording ends (otherwise keep the last state published)",
                read_only=True,
            ),
        )
        declare(
            "progress_period",
            600.0,
            parameter_descriptor("Sim seconds between progress log lines", low=1.0, high=1.0e6),
        )
        declare(
            "hold",
            False,
            parameter_descriptor(
                "Stand still at the current sim time (clock and states republished each wall "
                "second); set false to run"
            ),
        )
        declare(
            "hold_at",
            0.0,
            parameter_descriptor(
                "Sim time [s since the epoch] not to step past: stand still there as with hold "
                "until it is moved later; 0 = none",
                low=0.0,
                high=1.0e10,
            ),
        )

    def _optional_array(self, name: str) -> list[float] | None:
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:
            return None
        return None if value is None else [float(v) for v in value]

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ("publish_rate", "progress_period"):
                if not (math.isfinite(float(parameter.value)) and float(parameter.value) > 0):
                    return SetParametersResult(
                        successful=False, reason=f"{parameter.name} must be positive"
                    )
            if parameter.name == "real_time_factor" and not (
                math.isfinite(float(parameter.value)) and float(parameter.value) >= 0
            ):
                return SetParametersResult(
                    successful=False, reason="real_time_factor must be >= 0"
                )
        for parameter in parameters:
            if parameter.name == "publish_rate":
                self.publish_rate = float(parameter.value)
            elif parameter.name == "real_time_factor":
                self.real_time_factor = float(parameter.value)
                self._anchor()
            elif parameter.name == "progress_period":
                self.progress_period = float(parameter.value)
            elif parameter.name == "hold_at":
                self.hold_at = float(parameter.value)
            elif parameter.name == "hold" and bool(parameter.value) != self.hold:
                self.hold = bool(parameter.value)
                self._anchor()
                self.get_logger().info(
                    f"{format_utc(self.time)} {'held' if self.hold else 'running'}"
                )
        return SetParametersResult(successful=True)

    @property
    def airspeed_source(self) -> str:
        if self.uniform_wind is not None:
            return "the wind parameter"
        if self.wind_model is not None:
            return "the wind topic"
        return "no wind: true airspeed is the ground speed"

    def _on_wind(self, message: WindField) -> None:
        if self.uniform_wind is not None:
            return
        try:
            model = conversions.wind_from_message(message)
        except ValueError as error:
            self.get_logger().warning(f"wind message refused: {error}")
            return
        known = self.wind_model is not None
        self.wind_model = model
        if not known:
            self.get_logger().info(f"{format_utc(self.time)} airspeed from {self.airspeed_source}")

    # ------------------------------------------------------------------ stepping
    def _anchor(self) -> None:
        self._anchor_wall = time.monotonic()
        self._anchor_sim = self.time
        self._behind = False

    @property
    def clock_step(self) -> float:
        """[s of sim time] between /clock messages."""
        return min(MAX_CLOCK_STEP, 1.0 / self.publish_rate)

    def _at_hold_time(self) -> bool:
        return self.hold_at > 0 and self.time + self.clock_step > self.hold_at + 1e-9

    def _tick(self) -> None:
        if self.done:
            return
        started = time.monotonic()
        if self.hold or self._at_hold_time():
            if started - self._last_hold_publication >= HOLD_PERIOD:
                self._last_hold_publication = started
                self.clock_pub.publish(ClockMessage(clock=conversions.to_time(self.time)))
                snapshot = self._last_snapshot  # None when held before the first step
                if snapshot is None:
                    snapshot = self._take_snapshot()  # the start's traffic
                self.states_pub.publish(
                    self.states.build(snapshot.aircraft_snapshots(), self.time)
                )
            self._anchor()
            return
        if self.real_time_factor > 0:
            target = self._anchor_sim + (started - self._anchor_wall) * self.real_time_factor
        else:
            target = math.inf
        step = self.clock_step
        while (
            self.time + step <= target + 1e-9
            and self.time < self.end_time - 1e-9
            and not self._at_hold_time()
            and self.context.ok()
        ):
            self.time = min(self.time + step, self.end_time)
            self._publish_due()
            if time.monotonic() - started > TICK_BUDGET:
                break
        if self.real_time_factor > 0 and target - self.time > 10 * step and not self._behind:
            self._behind = True
            self.get_logger().warning(
                f"falling behind the requested {self.real_time_factor:g}x real time "
                f"({target - self.time:.0f} sim s late)"
            )
        if self.time >= self.end_time - 1e-9:
            self._finish()

    def _publish_due(self) -> None:
        now = self.time
        self.clock_pub.publish(ClockMessage(clock=conversions.to_time(now)))
        if now >= self._next_states - 1e-9:
            snapshot = self._take_snapshot()
            self.states_pub.publish(self.states.build(snapshot.aircraft_snapshots(), now))
            self._next_states = now + 1.0 / self.publish_rate
        if now >= self._next_progress - 1e-9:
            self._log_progress()
            self._next_progress = now + self.progress_period

    def _take_snapshot(self) -> Snapshot:
        """The live aircraft at the current sim time (kept for the hold and the diagnostics)."""
        snapshot = self.replay.snapshot(self.time, self.wind_model, self.uniform_wind)
        self._last_snapshot = snapshot
        self._live, self._coasting = len(snapshot), int(snapshot.coasting.sum())
        return snapshot

    def _publish_origin(self) -> None:
        message = NavSatFix(
            header=conversions.header(self.start_time, self.frame_id),
            status=NavSatStatus(status=NavSatStatus.STATUS_FIX, service=0),
            latitude=self.frame.latitude_deg,
            longitude=self.frame.longitude_deg,
            altitude=self.frame.height,
            position_covariance_type=NavSatFix.COVARIANCE_TYPE_UNKNOWN,
        )
        self.origin_pub.publish(message)

    def _achieved(self) -> float:
        wall = time.monotonic() - self._wall_start
        return (self.time - self.start_time) / wall if wall > 0 else 0.0

    def _log_progress(self) -> None:
        self.get_logger().info(
            f"{format_utc(self.time)} | live {self._live} (coasting {self._coasting}) | "
            f"stale drops {self.replay.stale_drops} | {self._achieved():.0f}x real time"
        )

    def _finish(self) -> None:
        self.done = True
        wall = time.monotonic() - self._wall_start
        replayed = self.time - self.start_time
        if self._next_progress - self.progress_period < self.time - 1e-9:
            self._log_progress()
        self._publish_diagnostics()
        self.get_logger().info(
            f"finished: replayed {replayed:.0f} s in {wall:.2f} s wall "
            f"({replayed / max(wall, 1e-9):.0f}x real time), {self.replay.aircraft} aircraft, "
            f"{self.replay.stale_drops} stale drops"
        )

    # ------------------------------------------------------------------ diagnostics
    def diagnostic_values(self) -> dict[str, str]:
        report: ReadReport = self.report
        values = {
            READY_KEY: "true",
            "sim_time": f"{self.time:.1f}",
            "clock": format_utc(self.time),
            "file": self.file,
            "format": report.format,
            "rows_read": str(report.rows_read),
            "rows_usable": str(report.usable),
            "bad_rows": str(report.bad_rows_total),
        }
        for reason, count in report.bad_rows.items():
            values[f"bad_rows_{reason.replace(' ', '_')}"] = str(count)
        values.update(
            {
                "rows_on_ground": str(report.on_ground),
                "repeated_reports": str(report.duplicates),
                "repeated_positions": str(self.replay.repeated_positions),
                "outliers": str(self.replay.outliers),
                "stale_drops": str(self.replay.stale_drops),
                "aircraft_recorded": str(self.replay.aircraft),
                "aircraft_live": str(self._live),
                "aircraft_coasting": str(self._coasting),
                "aircraft_type_unknown": str(self.replay.types_unknown),
                "airspeed_source": self.airspeed_source,
                "frame_origin": f"{self.frame.latitude_deg:.7f}, {self.frame.longitude_deg:.7f}, "
                f"{self.frame.height:.2f}",
                "rows_per_second_read": f"{self.read_rate:.0f}",
                "real_time_factor_target": f"{self.real_time_factor:g}",
                "real_time_factor_achieved": f"{self._achieved():.1f}",
                "finished": str(self.done).lower(),
                "held": str(self.hold or self._at_hold_time()).lower(),
            }
        )
        return values

    def _publish_diagnostics(self) -> None:
        skipped = self.report.bad_rows_total + self.replay.outliers
        if self._behind:
            level, message = DiagnosticStatus.WARN, "falling behind real time"
        elif skipped:
            level = DiagnosticStatus.WARN
            message = (
                f"{'finished' if self.done else 'replaying'}; {self.report.bad_rows_total} bad "
                f"rows and {self.replay.outliers} outliers skipped"
            )
        else:
            level = DiagnosticStatus.OK
            message = "finished" if self.done else "held" if self.hold else "replaying"
        self.diagnostics_pub.publish(
            node_diagnostics(
                self,
                "atm_sim",
                level,
                message,
                self.diagnostic_values(),
                conversions.to_time(self.time),
            )
        )


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_sim surveillance_replay``."""
    run_node(
        "surveillance_replay",
        SurveillanceReplayNode,
        args,
        finished=lambda node: node.done and node.stop_at_end,
        startup_errors=(RecordingError, ValueError, ParameterException),
    )


if __name__ == "__main__":
    main()
