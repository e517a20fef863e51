"""ROS 2 node `simulator`: runs the simulation core on sim time and obeys commands.

Publishes ``/clock`` every physics step, ``/aircraft_states`` at ``publish_rate`` (Hz of
sim time), ``/wind``, ``/weather/forecast`` and ``/weather/truth`` (latched),
``/flight_plans`` (latched: the plans of every aircraft still to fly, at start and again
whenever one changes), ``/sim/markers`` for RViz and ``/diagnostics``; subscribes to
``/aircraft_commands``. The node paces itself on the wall clock (steady time), never on ``/clock``.
With the parameter ``hold`` true the simulation stands still at its current time and republishes
``/clock`` and ``/aircraft_states`` once per wall second (so that nodes that join late see
the traffic); setting it false at run time starts or resumes the run. With ``hold_at`` a
sim time T, the run stands still the same way once the next step would pass T, until
``hold_at`` is moved later: a client that moves it on as it finishes its own work for each
sim time keeps the simulation at most that far ahead of it, however slow it is (a closed
loop faster than real time that a busy machine cannot break).
"""

from __future__ import annotations

import math
import struct
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMessage
from threadpoolctl import threadpool_limits
from visualization_msgs.msg import MarkerArray

from atm_common import conversions
from atm_common.aircraft import CommandType
from atm_common.markers import scene_markers
from atm_common.ros_common import (
    COMMANDS,
    LATCHED,
    STREAM,
    node_diagnostics,
    parameter_descriptor,
    run_node,
)
from atm_common.scenario import (
    ScenarioError,
    embedded_scenario_names,
    load_scenario,
    resolve_scenario,
)
from atm_common.state_codec import ENCAPSULATION_LE, rclpy_disagrees
from atm_common.text import bounded
from atm_common.units import format_clock
from atm_msgs.msg import (
    AircraftCommand,
    AircraftStateArray,
    FlightPlanArray,
    WeatherForecast,
    WindField,
)

from .engine import CommandRejected, Simulation
from .state_stream import StateStream

TICK_PERIOD = 0.01  # wall seconds between pacing ticks
TICK_BUDGET = 0.05  # most wall seconds of stepping per tick
WIND_PERIOD = 60.0  # sim seconds between /wind messages
MARKER_PERIOD = 1.0  # wall seconds between RViz marker updates (for people, not for nodes)
HOLD_PERIOD = 1.0  # wall seconds between republications while held


class SimulatorNode(Node):
    """The simulator node; see the module docstring for its topics."""

    def __init__(self, **kwargs) -> None:
        super().__init__("simulator", **kwargs)
        self.declare_parameter(
            "scenario",
            "",
            parameter_descriptor(
                "Scenario YAML file, or the name of an embedded scenario "
                f"({', '.join(embedded_scenario_names())}); empty = the embedded default scenario",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "seed",
            0,
            parameter_descriptor(
                "Random seed: same seed and commands, same run",
                read_only=True,
                low=0,
                high=2**31 - 1,
                integer=True,
            ),
        )
        self.declare_parameter(
            "physics_step",
            1.0,
            parameter_descriptor(
                "Integration step [s of sim time]", read_only=True, low=0.01, high=60.0
            ),
        )
        self.declare_parameter(
            "publish_rate",
            1.0,
            parameter_descriptor(
                "Aircraft states per second of sim time [Hz]", low=0.01, high=100.0
            ),
        )
        self.declare_parameter(
            "real_time_factor",
            1.0,
            parameter_descriptor(
                "Sim seconds per wall second; 0 = as fast as possible", low=0.0, high=100000.0
            ),
        )
        self.declare_parameter(
            "duration",
            0.0,
            parameter_descriptor(
                "Sim seconds to run; 0 = the scenario's duration",
                read_only=True,
                low=0.0,
                high=1.0e7,
            ),
        )
        self.declare_parameter(
            "stop_at_end",
            True,
            parameter_descriptor(
                "Exit when the scenario ends (otherwise keep the last state published)",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "progress_period",
            600.0,
            parameter_descriptor("Sim seconds between progress log lines", low=1.0, high=1.0e6),
        )
        self.declare_parameter(
            "hold",
            False,
            parameter_descriptor(
                "Stand still at the current sim time (clock and states republished each wall "
                "second); "
                "set false to run"
            ),
        )
        self.declare_parameter(
            "hold_at",
            0.0,
            parameter_descriptor(
                "Sim time [s since midnight] not to step past: stand still there as with hold "
                "until it is moved "
                "later; 0 = none",
                low=0.0,
                high=1.0e9,
            ),
        )

        scenario_path = str(resolve_scenario(self.get_parameter("scenario").value))
        seed = int(self.get_parameter("seed").value)
        self.scenario = load_scenario(scenario_path, seed=seed)  # ScenarioError handled in main()
        self.sim = Simulation(
            self.scenario, seed=seed, physics_step=float(self.get_parameter("physics_step").value)
        )
        duration = float(self.get_parameter("duration").value)
        self.end_time = self.scenario.start_time + (
            duration if duration > 0 else self.scenario.duration
        )
        self.stop_at_end = bool(self.get_parameter("stop_at_end").value)
        self.publish_rate = float(self.get_parameter("publish_rate").value)
        self.real_time_factor = float(self.get_parameter("real_time_factor").value)
        self.progress_period = float(self.get_parameter("progress_period").value)
        self.hold = bool(self.get_parameter("hold").value)
        self.hold_at = float(self.get_parameter("hold_at").value)
        self._last_hold_publication = -math.inf
        self.add_on_set_parameters_callback(self._on_set_parameters)

        frame = self.scenario.frame_id
        self.frame_id = frame
        self.clock_pub = self.create_publisher(ClockMessage, "/clock", STREAM)
        self.states_pub = self.create_publisher(AircraftStateArray, "aircraft_states", STREAM)
        self.wind_pub = self.create_publisher(WindField, "wind", LATCHED)
        self.forecast_pub = self.create_publisher(WeatherForecast, "weather/forecast", LATCHED)
        self.truth_pub = self.create_publisher(WeatherForecast, "weather/truth", LATCHED)
        self.flight_plans_pub = self.create_publisher(FlightPlanArray, "flight_plans", LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, "sim/markers", LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self.create_subscription(AircraftCommand, "aircraft_commands", self._on_command, COMMANDS)

        self.states = conversions.StateArrayBuilder(frame)
        # States and clock go out serialized (StateStream, _clock_bytes), each checked once
        # against rclpy's reading of the same message; message objects if that check fails.
        self._stream: StateStream | None = StateStream(self.sim, frame)
        self._stream_checked = False
        self._raw_clock: bool | None = None  # None: not checked yet
        self.forecast_id = 0
        self._flight_plan_version = -1  # the version last published on /flight_plans
        self.done = False
        self._next = {
            "states": self.sim.time,
            "wind": self.sim.time,
            "forecast": self.sim.time,
            "truth": self.sim.time,
            "progress": self.sim.time,
        }
        self._last_rejection = ""
        self._last_progress = math.nan
        self._wall_start = time.monotonic()
        self._anchor()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(TICK_PERIOD, self._tick, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.create_timer(MARKER_PERIOD, self._publish_markers, clock=steady)
        pace = (
            "as fast as possible"
            if self.real_time_factor == 0
            else f"{self.real_time_factor:g}x real time"
        )
        self.get_logger().info(
            f"scenario '{self.scenario.name}' ({scenario_path}), seed {seed}: "
            f"{len(self.scenario.en_route)} en-route, "
            f"{len(self.scenario.arrivals.aircraft) if self.scenario.arrivals else 0} arrivals, "
            f"{len(self.scenario.weather.cells)} storm cells; {format_clock(self.sim.time)} to "
            f"{format_clock(self.end_time)}, step {self.sim.dt:g} s, "
            f"{pace}"
            f"{'; held' if self.hold else ''}"
        )
        self._publish_due()

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ("publish_rate", "real_time_factor", "progress_period"):
                value = float(parameter.value)
                if (
                    not math.isfinite(value)
                    or value < 0
                    or (value == 0 and parameter.name != "real_time_factor")
                ):
                    return SetParametersResult(
                        successful=False, reason=f"{parameter.name} must be positive"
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
                    f"{format_clock(self.sim.time)} {'held' if self.hold else 'running'}"
                )
        return SetParametersResult(successful=True)

    def _anchor(self) -> None:
        self._anchor_wall = time.monotonic()
        self._anchor_sim = self.sim.time
        self._behind = False

    # ------------------------------------------------------------------ stepping
    def _tick(self) -> None:
        if self.done:
            return
        started = time.monotonic()
        if self.hold or self._at_hold_time():
            if started - self._last_hold_publication >= HOLD_PERIOD:
                self._last_hold_publication = started
                self._publish_clock()
                self._publish_states()
            self._anchor()
            return
        if self.real_time_factor > 0:
            target = self._anchor_sim + (started - self._anchor_wall) * self.real_time_factor
        else:
            target = math.inf
        while (
            self.sim.time + self.sim.dt <= target + 1e-9
            and self.sim.time < self.end_time - 1e-9
            and not self._at_hold_time()
            and self.context.ok()
        ):
            self.sim.step()
            self._publish_clock()
            self._publish_due()
            if time.monotonic() - started > TICK_BUDGET:
                break
        if (
            self.real_time_factor > 0
            and target - self.sim.time > 10 * self.sim.dt
            and not self._behind
        ):
            self._behind = True
            self.get_logger().warning(
                f"falling behind the requested {self.real_time_factor:g}x real time "
                f"({target - self.sim.time:.0f} sim s late)"
            )
        if self.sim.time >= self.end_time - 1e-9:
            self._finish()

    def _at_hold_time(self) -> bool:
        """The next step would pass ``hold_at``."""
        return self.hold_at > 0 and self.sim.time + self.sim.dt > self.hold_at + 1e-9

    def _publish_due(self) -> None:
        now = self.sim.time
        for event in self.sim.pop_events():
            self.get_logger().info(f"{format_clock(now)} {event}")
        self._publish_flight_plans_if_changed()
        if now >= self._next["states"] - 1e-9:
            self._publish_states()
            self.sim.remove_landed()
            self._next["states"] = now + 1.0 / self.publish_rate
        if now >= self._next["wind"] - 1e-9:
            self.wind_pub.publish(conversions.wind_field(self.scenario.wind, now, self.frame_id))
            self._next["wind"] = now + WIND_PERIOD
        weather = self.scenario.weather
        if weather.cells and now >= self._next["forecast"] - 1e-9:
            self.forecast_id += 1
            times, cells = self.sim.forecast_cells()
            self.forecast_pub.publish(
                conversions.weather_forecast(
                    times, cells, now, self.forecast_id, weather.forecast_step, self.frame_id
                )
            )
            self._next["forecast"] = now + weather.forecast_period
        if now >= self._next["truth"] - 1e-9:
            truth = self.sim.true_cells()
            if weather.cells:
                self.truth_pub.publish(
                    conversions.weather_forecast(
                        [now], [truth], now, self.forecast_id, 0.0, self.frame_id
                    )
                )
            self._next["truth"] = now + weather.truth_period
        if now >= self._next["progress"] - 1e-9:
            self._log_progress()
            self._next["progress"] = now + self.progress_period

    def _publish_clock(self) -> None:
        """/clock at the present sim time (12 serialized bytes; a message object until checked
        or if rclpy reads them otherwise)."""
        seconds = self.sim.time
        if self._raw_clock is False:
            self.clock_pub.publish(ClockMessage(clock=conversions.to_time(seconds)))
            return
        raw = _clock_bytes(seconds)
        if self._raw_clock is None:
            from rclpy.serialization import deserialize_message

            expected = ClockMessage(clock=conversions.to_time(seconds))
            try:
                self._raw_clock = deserialize_message(raw, ClockMessage) == expected
            except Exception:  # noqa: BLE001 - rclpy raises its own types from C
                self._raw_clock = False
            if not self._raw_clock:
                self.get_logger().warning("serialized /clock not read back alike: messages used")
                self.clock_pub.publish(expected)
                return
        self.clock_pub.publish(raw)

    def _publish_states(self) -> None:
        """/aircraft_states now: serialized by the state stream (its first message with aircraft
        checked against rclpy's reading), else built as message objects."""
        if self._stream is not None:
            raw = self._stream.serialized()
            if not self._stream_checked and (self.sim.callsigns or self.sim.arrivals):
                self._stream_checked = True
                why = rclpy_disagrees(raw, self.states.build(self.sim.snapshot(), self.sim.time))
                if why is not None:
                    self.get_logger().warning(
                        f"serialized aircraft states not read back alike ({why}): message "
                        "objects used"
                    )
                    self._stream = None
            if self._stream is not None:
                self.states_pub.publish(raw)
                return
        self.states_pub.publish(self.states.build(self.sim.snapshot(), self.sim.time))

    def _publish_flight_plans_if_changed(self) -> None:
        """Publish /flight_plans when the simulation's plans changed since the last publication."""
        if self.sim.flight_plan_version == self._flight_plan_version:
            return
        self._flight_plan_version = self.sim.flight_plan_version
        self.flight_plans_pub.publish(
            conversions.flight_plan_array(self.sim.flight_plans(), self.sim.time, self.frame_id)
        )

    def _log_progress(self) -> None:
        self._last_progress = self.sim.time
        holding = sum(1 for a in self.sim.arrivals if a.hold_remaining > 0)
        wall = time.monotonic() - self._wall_start
        speed = (self.sim.time - self.scenario.start_time) / wall if wall > 0 else 0.0
        self.get_logger().info(
            f"{format_clock(self.sim.time)} | en-route {len(self.sim.callsigns)} | arrivals "
            f"{len(self.sim.arrivals)} "
            f"(holding {holding}) | landed {len(self.sim.landings)} | commands "
            f"{self.sim.commands_accepted} ok, "
            f"{self.sim.commands_rejected} rejected | {speed:.0f}x real time"
        )

    def _finish(self) -> None:
        self.done = True
        wall = time.monotonic() - self._wall_start
        simulated = self.sim.time - self.scenario.start_time
        if self._last_progress != self.sim.time:
            self._log_progress()
        self._publish_diagnostics()
        self.get_logger().info(
            f"finished: simulated {simulated:.0f} s in {wall:.2f} s wall "
            f"({simulated / max(wall, 1e-9):.0f}x real time), "
            f"{len(self.sim.landings)} landings, {self.sim.commands_accepted} commands obeyed, "
            f"{self.sim.commands_rejected} rejected"
        )

    # ------------------------------------------------------------------ commands
    def _on_command(self, message: AircraftCommand) -> None:
        try:
            if message.command_type not in {int(c) for c in CommandType}:
                raise CommandRejected(f"unknown command type {message.command_type}")
            self.sim.apply_command(conversions.command_from_message(message))
        except (CommandRejected, ValueError) as error:
            self.sim.reject()
            self._last_rejection = bounded(
                f"{bounded(message.callsign, 32) or '<no callsign>'}: {error}"
            )
            self.get_logger().warning(
                f"{format_clock(self.sim.time)} command rejected, {self._last_rejection}"
            )
            return
        self.get_logger().info(
            f"{format_clock(self.sim.time)} {message.callsign}: "
            f"{CommandType(message.command_type).name} obeyed"
        )
        self._publish_flight_plans_if_changed()

    def _publish_markers(self) -> None:
        if self.markers_pub.get_subscription_count() == 0:
            return
        self.markers_pub.publish(
            scene_markers(self.sim.snapshot(), self.sim.true_cells(), self.sim.time, self.frame_id)
        )

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        wall = time.monotonic() - self._wall_start
        achieved = (self.sim.time - self.scenario.start_time) / wall if wall > 0 else 0.0
        level = DiagnosticStatus.WARN if self._behind else DiagnosticStatus.OK
        holding = sum(1 for a in self.sim.arrivals if a.hold_remaining > 0)
        values = {
            "sim_time": f"{self.sim.time:.1f}",
            "clock": format_clock(self.sim.time),
            "real_time_factor_target": f"{self.real_time_factor:g}",
            "real_time_factor_achieved": f"{achieved:.1f}",
            "aircraft_en_route": str(len(self.sim.callsigns)),
            "arrivals_active": str(len(self.sim.arrivals)),
            "arrivals_holding": str(holding),
            "landings": str(len(self.sim.landings)),
            "commands_accepted": str(self.sim.commands_accepted),
            "commands_rejected": str(self.sim.commands_rejected),
            "last_rejection": self._last_rejection,
            "forecast_id": str(self.forecast_id),
            "finished": str(self.done).lower(),
            "held": str(self.hold or self._at_hold_time()).lower(),
        }
        if self._behind:
            message = "falling behind real time"
        elif self.done:
            message = "finished"
        elif self.hold or self._at_hold_time():
            message = "held"
        else:
            message = "running"
        stamp = conversions.to_time(self.sim.time)
        self.diagnostics_pub.publish(
            node_diagnostics(self, "atm_sim", level, message, values, stamp)
        )


_CLOCK = struct.Struct("<4siI")


def _clock_bytes(seconds: float) -> bytes:
    """rosgraph_msgs/Clock at ``seconds`` [s], serialized (little-endian CDR); the stamp as
    :func:`atm_common.conversions.to_time` makes it, without a message object."""
    whole = math.floor(seconds)
    nanoseconds = int(round((seconds - whole) * 1e9))
    if nanoseconds >= 1_000_000_000:
        whole, nanoseconds = whole + 1, nanoseconds - 1_000_000_000
    return _CLOCK.pack(ENCAPSULATION_LE, int(whole), nanoseconds)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_sim simulator``."""
    # Multi-threaded BLAS slows the small per-sample Cholesky factorisations down by orders
    # of magnitude when the cores are shared with the other nodes of the graph.
    threadpool_limits(limits=1, user_api="blas")
    run_node(
        "simulator",
        SimulatorNode,
        args,
        finished=lambda node: node.done and node.stop_at_end,
        startup_errors=(ScenarioError, ParameterException),
    )


if __name__ == "__main__":
    main()
