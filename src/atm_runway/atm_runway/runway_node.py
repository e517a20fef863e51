"""ROS 2 node `runway_manager`: runway-configuration switching and arrival control in receding
horizon.

Thin rclpy layer around ``receding_horizon.RecedingHorizonPlanner`` (thesis chapter 5):

* subscribes ``/aircraft_states`` (atm_msgs/AircraftStateArray, the arrivals in the
  airspace), ``/wind`` (atm_msgs/WindField, latched: the forecast) and ``/flight_plans``
  (atm_msgs/FlightPlanArray, latched: the arrivals still to come, checked against the
  graph by :mod:`flight_plans`);
* reads only the terminal area from configuration (parameter ``terminal_area``: the
  graph, runways, airport and holding time of a scenario file's ``arrivals`` section; its
  traffic is not read);
* re-solves every ``replan_period`` of sim time and whenever an arrival enters, the flight
  plans or the wind forecast change or an input turns valid or invalid: Stage 1 on the
  forecast (switch window), Stage 2 over the switch-time grid (exact algorithm, or HiGHS with
  ``solver:=milp``), in a worker thread so that the executor keeps taking messages; a
  trigger that arrives while a solve is pending or running joins it (coalesced);
* publishes ``/runway/schedule`` (atm_msgs/RunwaySchedule, latched), ``/runway/markers``
  (visualization_msgs/MarkerArray, latched) and ``/diagnostics``;
* with ``auto_command`` sends the changed, non-frozen decisions to ``/aircraft_commands``
  (RUNWAY, HOLD at a node, SPEED from a node).

An arrival missing from a states message is planned from its last observation until it
has been absent for ``absent_timeout`` sim seconds. When the clock jumps back (a restarted
simulator, a recording played again) the traffic picture, the committed switches and the
command ledger are cleared and planning starts again from the next states; a cycle that
was running across the jump publishes nothing.

Bad input (no wind or states yet, non-finite fields, an edge off the graph, no feasible
configuration, an aircraft that cannot meet its window) gives a status and a reason, a
throttled warning, and the last feasible schedule published again with ``stale`` true;
nothing is commanded until a solve succeeds again.

Message fields the schedule fills this way: ``header.stamp`` = sim time the schedule was
planned at; ``switch_time`` and the window are zero when no switch is planned;
``total_delay`` is the signed sum of delays (the thesis's objective) and ``cost`` adds the
holding penalty for every hold; an arrival is ``frozen`` when its landing is fixed (its
final-edge decision is inside the freeze horizon).
"""

from __future__ import annotations

import math
import statistics
import threading
import time
from collections import deque

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Pose, Vector3
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from atm_common.airspace import AirspaceGraph
from atm_common.conversions import (
    flight_plan_from_message,
    from_time,
    header,
    to_time,
    wind_from_message,
)
from atm_common.flight_plan import FlightPlan
from atm_common.ros_common import (
    COMMANDS,
    LATCHED,
    READY_KEY,
    STALE_INPUT_AGE,
    STREAM,
    CoalescingWorker,
    ThrottledWarnings,
    node_diagnostics,
    on_clock_reset,
    parameter_descriptor,
    run_node,
    stamp_age,
)
from atm_common.scenario import ScenarioError, default_scenario_path, load_terminal_area
from atm_common.units import KNOT, format_clock
from atm_common.wind import WindModel
from atm_msgs.msg import (
    AircraftCommand,
    AircraftState,
    AircraftStateArray,
    FlightPlanArray,
    RunwaySchedule,
    ScheduledArrival,
    WindField,
)

from .arrival_times import ArrivalControlSettings
from .flight_plans import FlightPlanIntake, arrivals_from_flight_plans
from .milp import MilpSettings
from .receding_horizon import (
    ABSENT_TIMEOUT,
    SCHEDULED,
    ArrivalCommand,
    ArrivalObservation,
    ArrivalTracker,
    InvalidInput,
    RecedingHorizonPlanner,
    RecedingHorizonSettings,
    RunwayPlan,
    ScheduleStatus,
    default_configurations,
    parse_configurations,
)
from .schedule import Stage2Settings
from .wind_feasibility import WindLimits

COMMAND_BATCH = 50  # commands published back to back before a pause
# wall seconds between batches, so the receiver's queue of 200 never overflows
COMMAND_PAUSE = 0.02
WARNING_PERIOD = 10.0  # wall seconds between repetitions of the same warning
# [m/s] a forecast that moves the airport wind by less is the same forecast
FORECAST_RESOLUTION = 1e-3
ARRIVAL_MODES = (AircraftState.HOLDING, AircraftState.APPROACH, AircraftState.LANDED)
WAITING = "waiting for the wind forecast and aircraft states"
COMMAND_TYPES = {
    "SPEED": AircraftCommand.SPEED,
    "HOLD": AircraftCommand.HOLD,
    "RUNWAY": AircraftCommand.RUNWAY,
}


#: Parameters that change the plan: name -> (default, description, low, high).
PLANNING_PARAMETERS: dict[str, tuple[float | int, str, float, float]] = {
    "replan_period": (60.0, "Sim seconds between periodic re-solves [s]", 1.0, 86400.0),
    "freeze_horizon": (
        180.0,
        "Decisions due within this many sim seconds stay fixed [s]",
        0.0,
        7200.0,
    ),
    "planning_horizon": (
        7200.0,
        "Arrivals entering within this horizon are planned; Stage-1 horizon [s]",
        60.0,
        86400.0,
    ),
    "feasibility_level": (
        0.5,
        "lambda_w of Eq. 5.2: probability each runway's wind stays within its limits",
        0.01,
        1.0,
    ),
    "switch_window_half_width": (
        1800.0,
        "delta_w: the switch window is lambda -/+ this [s]",
        0.0,
        7200.0,
    ),
    "max_crosswind": (20.0 * KNOT, "Crosswind limit [m/s] (20 kt)", 0.0, 100.0),
    "max_tailwind": (8.0 * KNOT, "Tailwind limit [m/s] (8 kt)", 0.0, 100.0),
    "speed_tolerance": (0.12, "Arrival speeds within nominal times (1 -/+ this)", 0.0, 0.3),
    "max_holds": (2, "H: most holding patterns per aircraft at one node", 0, 10),
    "merge_spacing": (120.0, "Spacing at the merge fixes, Problem 5.7 [s]", 0.0, 1800.0),
    "hold_penalty": (600.0, "w: cost of one holding pattern [s of delay]", 0.0, 36000.0),
    "absent_timeout": (
        ABSENT_TIMEOUT,
        "An arrival absent from /aircraft_states this many sim seconds is done [s]",
        0.0,
        3600.0,
    ),
    "milp_time_limit": (
        10.0,
        "HiGHS time limit per landing problem when solver is milp [s]",
        0.01,
        3600.0,
    ),
}
CHOICES = {
    "solver": ("exact", ("exact", "milp")),
    "runway_assignment": ("optimal", ("optimal", "earliest")),
}


class RunwayManagerNode(Node):
    """The runway manager node; see the module docstring for its topics and behaviour."""

    def __init__(self, **kwargs) -> None:
        super().__init__("runway_manager", **kwargs)
        self.declare_parameter(
            "terminal_area",
            "",
            parameter_descriptor(
                "YAML file (or embedded scenario name) whose 'arrivals' section gives the "
                "terminal-area graph, runways, "
                "airport and holding time; its traffic is not read (arrivals come from "
                "/flight_plans); "
                "empty = the embedded default scenario's",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "initial_configuration",
            "",
            parameter_descriptor(
                "Runways in use at the start, e.g. '22L,22R'; empty = the runway node of the "
                "scenario's default runway",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "candidate_configurations",
            "",
            parameter_descriptor(
                "Configurations that may follow, e.g. '31L,31R;4L,4R'; empty = every other runway "
                "node's runways",
                read_only=True,
            ),
        )
        for name, (default, description, low, high) in PLANNING_PARAMETERS.items():
            self.declare_parameter(
                name,
                default,
                parameter_descriptor(
                    description, low=low, high=high, integer=isinstance(default, int)
                ),
            )
        for name, (choice, options) in CHOICES.items():
            self.declare_parameter(
                name, choice, parameter_descriptor(f"One of {', '.join(options)}")
            )
        self.declare_parameter(
            "auto_command",
            False,
            parameter_descriptor(
                "Send the planned speeds, holds and runways to /aircraft_commands"
            ),
        )

        area_path = self.get_parameter("terminal_area").value or str(default_scenario_path())
        self.terminal_area = load_terminal_area(area_path)  # ScenarioError handled in main()
        arrivals = self.terminal_area.arrivals
        self.frame_id = self.terminal_area.frame_id
        self.graph = arrivals.graph
        initial, candidates = default_configurations(self.graph, arrivals.default_runway)
        initial = (
            parse_configurations(self.get_parameter("initial_configuration").value) or [initial]
        )[0]
        candidates = (
            parse_configurations(self.get_parameter("candidate_configurations").value)
            or candidates
        )
        self._configurations = (initial, candidates)
        self.planner = self._new_planner((), self._settings())
        self.tracker = self._new_tracker()
        self.auto_command = bool(self.get_parameter("auto_command").value)

        self.schedule_pub = self.create_publisher(RunwaySchedule, "runway/schedule", LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, "runway/markers", LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self.commands_pub = self.create_publisher(AircraftCommand, "aircraft_commands", COMMANDS)
        self.create_subscription(AircraftStateArray, "aircraft_states", self._on_states, STREAM)
        self.create_subscription(WindField, "wind", self._on_wind, LATCHED)
        self.create_subscription(FlightPlanArray, "flight_plans", self._on_flight_plans, LATCHED)

        # Inputs, shared between the executor's callbacks and the worker (under _lock).
        self._lock = threading.Lock()
        self._wind: WindModel | None = None
        self._wind_used: WindModel | None = None
        self._wind_error = ""
        # an invalid forecast received since the last cycle (even if valid again since)
        self._bad_wind = ""
        self._states_error = ""
        self._wind_messages = 0
        self._stopping = False
        self._pending_settings: RecedingHorizonSettings | None = None
        self._pending_arrivals: tuple | None = None
        self._intake = FlightPlanIntake(())
        self._flight_plan_messages = 0
        self._stale_states = 0
        self._flight_plan_error = ""
        # clock resets so far; a cycle started in an earlier epoch publishes nothing
        self._epoch = 0
        self._reset_pending = False
        self._clock_resets = 0
        # Outputs (worker only).
        self._schedule_id = 0
        self._last_feasible: RunwaySchedule | None = None
        self._last_status = (ScheduleStatus.INVALID_INPUT, "")
        self._solve_times: deque[float] = deque(maxlen=200)
        self._solves = 0
        self._commands_sent = 0
        self._last_trigger = ""
        self._last_plan: RunwayPlan | None = None
        self._warn = ThrottledWarnings(self.get_logger(), WARNING_PERIOD)

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._replan_timer = self.create_timer(
            float(self.get_parameter("replan_period").value),
            lambda: self._request("periodic re-solve"),
        )
        self._solver = CoalescingWorker("runway_manager_solver", self._solve, self._solve_failed)
        self._clock_jump = on_clock_reset(self, self._on_clock_reset)
        # Diagnostics every wall second too (readiness must show before any /clock arrives).
        self.create_timer(
            1.0,
            lambda: self._publish_diagnostics(self.get_clock().now().nanoseconds * 1e-9),
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self.get_logger().info(
            f"terminal area of '{self.terminal_area.name}' ({area_path}): "
            f"{len(self.graph.positions)} nodes, "
            f"{len(self.graph.entry_nodes)} entry fixes; arrivals from /flight_plans; "
            f"configuration {'/'.join(initial)}, candidates "
            f"{', '.join('/'.join(c) for c in candidates) or 'none'}; "
            f"solver {self.get_parameter('solver').value}, re-solve every "
            f"{self.get_parameter('replan_period').value:g} s, freeze horizon "
            f"{self.get_parameter('freeze_horizon').value:g} s, auto_command "
            f"{'on' if self.auto_command else 'off'}"
        )
        self._publish_failure(ScheduleStatus.INVALID_INPUT, WAITING, 0.0)

    def _new_planner(self, arrivals, settings: RecedingHorizonSettings) -> RecedingHorizonPlanner:
        initial, candidates = self._configurations
        area = self.terminal_area.arrivals
        return RecedingHorizonPlanner(
            self.graph, arrivals, initial, candidates, area.default_runway, area.airport, settings
        )

    def _new_tracker(self) -> ArrivalTracker:
        return ArrivalTracker(
            self.graph,
            self.terminal_area.arrivals.holding_time,
            float(self.get_parameter("absent_timeout").value),
        )

    def _on_clock_reset(self, jump: float) -> None:
        """The clock went back: forget the traffic, the switches and the commands; plan again from
        the next states."""
        with self._lock:
            self.tracker = self._new_tracker()
            self._states_error = ""
            self._epoch += 1
            self._reset_pending = True
            self._clock_resets += 1
        self.get_logger().warning(
            f"clock jumped back {-jump:.0f} s (a restarted simulator or a replayed recording): "
            "traffic, committed switches and commands cleared"
        )
        self._request("clock jumped back")

    # ------------------------------------------------------------------ parameters
    def _settings(self, overrides: dict | None = None) -> RecedingHorizonSettings:
        """Planner settings from the parameters (``overrides``: values about to be set)."""
        values = {
            name: self.get_parameter(name).value for name in (*PLANNING_PARAMETERS, *CHOICES)
        }
        values.update(overrides or {})
        holding_time = self.terminal_area.arrivals.holding_time
        stage2 = Stage2Settings(
            control=ArrivalControlSettings(
                speed_tolerance=float(values["speed_tolerance"]),
                holding_time=holding_time,
                max_holds=int(values["max_holds"]),
            ),
            merge_spacing=float(values["merge_spacing"]),
            hold_penalty=float(values["hold_penalty"]),
            runway_assignment=str(values["runway_assignment"]),
            solver=str(values["solver"]),
            milp=MilpSettings(time_limit=float(values["milp_time_limit"])),
        )
        limits = WindLimits(
            max_crosswind=float(values["max_crosswind"]),
            max_tailwind=float(values["max_tailwind"]),
            feasibility_level=float(values["feasibility_level"]),
            forecast_interval=float(values["switch_window_half_width"]),
        )
        return RecedingHorizonSettings(
            freeze_horizon=float(values["freeze_horizon"]),
            planning_horizon=float(values["planning_horizon"]),
            wind_limits=limits,
            stage2=stage2,
        )

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        overrides = {}
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            if name in PLANNING_PARAMETERS:
                default, _, low, high = PLANNING_PARAMETERS[name]
                if (
                    isinstance(value, bool)
                    or not isinstance(value, (int, float))
                    or not math.isfinite(value)
                    or not low <= value <= high
                    or (isinstance(default, int) and not isinstance(value, int))
                ):
                    return SetParametersResult(
                        successful=False, reason=f"{name} must be a number in [{low}, {high}]"
                    )
                if name in ("replan_period", "planning_horizon", "max_crosswind") and value <= 0:
                    return SetParametersResult(successful=False, reason=f"{name} must be positive")
                overrides[name] = value
            elif name in CHOICES:
                if value not in CHOICES[name][1]:
                    return SetParametersResult(
                        successful=False,
                        reason=f"{name} must be one of {', '.join(CHOICES[name][1])}",
                    )
                overrides[name] = value
        if not overrides and not any(p.name == "auto_command" for p in parameters):
            return SetParametersResult(successful=True)
        try:
            settings = self._settings(overrides) if overrides else None
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        for parameter in parameters:
            if parameter.name == "auto_command":
                self.auto_command = bool(parameter.value)
            elif parameter.name == "absent_timeout":
                with self._lock:
                    self.tracker.absent_timeout = float(parameter.value)
            elif parameter.name == "replan_period":
                self._replan_timer.cancel()
                self.destroy_timer(self._replan_timer)
                self._replan_timer = self.create_timer(
                    float(parameter.value), lambda: self._request("periodic re-solve")
                )
        if settings is not None:
            with self._lock:
                self._pending_settings = settings
            self._request("parameters changed")
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _on_states(self, message: AircraftStateArray) -> None:
        stamp = from_time(message.header.stamp)
        age = stamp_age(self, message.header.stamp)
        if age > STALE_INPUT_AGE:
            self._stale_states += 1
            self._warn(
                "stale states",
                f"aircraft states stamped {age:.0f} s behind the clock: stale (used)",
            )
        observations = [
            _observation(a)
            for a in message.aircraft
            if a.edge_from or a.edge_to or a.flight_mode in ARRIVAL_MODES
        ]
        reason = ""
        landed: tuple[str, ...] = ()
        with self._lock:
            try:
                update = self.tracker.update(stamp, observations)
            except InvalidInput as error:
                new_error = str(error) != self._states_error
                self._states_error = str(error)
                reason = f"invalid aircraft states ({error})" if new_error else ""
            else:
                landed = update.landed
                if self._states_error:
                    reason = "aircraft states valid again"
                elif update.entered:
                    reason = f"{', '.join(update.entered)} entered"
                elif self.tracker.messages == 1:
                    reason = "first aircraft states"
                self._states_error = ""
        if reason:
            self._request(reason)
        # nothing to re-plan (a landing was planned), but the counts on /diagnostics change
        elif landed:
            self._publish_diagnostics(stamp)

    def _on_flight_plans(self, message: FlightPlanArray) -> None:
        """Accept the arrival plans that agree with the graph; keep the previous plan of a refused
        callsign."""
        if message.header.frame_id != self.frame_id:
            with self._lock:
                self._flight_plan_messages += 1
                self._flight_plan_error = (
                    f"flight plans in frame {message.header.frame_id!r}, not "
                    f"{self.frame_id!r}: ignored"
                )
            self._warn("flight_plans", self._flight_plan_error)
            self._publish_diagnostics(self.get_clock().now().nanoseconds * 1e-9)
            return
        decoded: list[FlightPlan | tuple[str, str]] = []
        for plan in message.plans:
            try:
                decoded.append(flight_plan_from_message(plan))
            except ValueError as error:
                decoded.append((plan.callsign, str(error)))
        with self._lock:
            self._flight_plan_messages += 1
            current = (
                self._pending_arrivals
                if self._pending_arrivals is not None
                else self._intake.arrivals
            )
            intake = arrivals_from_flight_plans(
                decoded, self.graph, {a.callsign: a for a in current}
            )
            # A plan dropped because its aircraft entered, landed or left changes nothing to plan;
            # a new or changed plan, or one withdrawn before its aircraft was seen, does.
            new = set(intake.arrivals) - set(current)
            withdrawn = {a.callsign for a in current} - {a.callsign for a in intake.arrivals}
            changed = (
                bool(new)
                or any(not self.tracker.seen(c) for c in withdrawn)
                or self._flight_plan_messages == 1
            )
            self._intake = intake
            self._flight_plan_error = intake.summary if intake.rejected else ""
            if intake.arrivals != current:
                self._pending_arrivals = intake.arrivals
        if intake.rejected:
            self._warn("flight_plans", f"/flight_plans: {intake.summary}")
            self._publish_diagnostics(self.get_clock().now().nanoseconds * 1e-9)
        if changed:
            self.get_logger().info(f"/flight_plans: {intake.summary}")
            self._request("flight plans changed")
        # taken up by the next solve, whatever triggers it
        elif self._pending_arrivals is not None:
            self.get_logger().debug(f"/flight_plans: {intake.summary}")

    def _on_wind(self, message: WindField) -> None:
        reason = ""
        try:
            wind = wind_from_message(message)
        except ValueError as error:
            with self._lock:
                self._wind_messages += 1
                new_error = f"wind: {error}" != self._wind_error
                self._wind_error = self._bad_wind = f"wind: {error}"
            if new_error:
                self._request(f"invalid wind forecast ({error})")
            return
        stamp = from_time(message.header.stamp)
        with self._lock:
            self._wind_messages += 1
            if self._wind_error:
                reason = "wind forecast valid again"
            elif self._wind_used is None or self._forecast_changed(self._wind_used, wind, stamp):
                reason = "new wind forecast"
            self._wind, self._wind_error = wind, ""
        if reason:
            self._request(reason)

    def _forecast_changed(self, old: WindModel, new: WindModel, stamp: float) -> bool:
        """Whether the forecast at the airport differs on the planning horizon (Stage 1's
        inputs)."""
        if abs(old.forecast_std - new.forecast_std) > 1e-9:
            return True
        horizon = self.planner.settings.planning_horizon
        step = self.planner.settings.wind_limits.time_step
        where = self.planner.airport.reshape(1, 2)
        for t in stamp + step * np.arange(int(horizon // step) + 1):
            if (
                np.max(
                    np.abs(old.deterministic(where, float(t)) - new.deterministic(where, float(t)))
                )
                > FORECAST_RESOLUTION
            ):
                return True
        return False

    # ------------------------------------------------------------------ solving
    def _request(self, reason: str) -> None:
        """Ask the worker for a solve; joins one already pending or running."""
        self._solver.request(reason)

    def _solve(self, reasons: list[str]) -> None:
        """One planning cycle on the worker thread, for ``reasons``."""
        with self._lock:
            if self._reset_pending:
                self.planner = self._new_planner(self.planner.arrivals, self.planner.settings)
                self._last_plan, self._last_feasible, self._reset_pending = None, None, False
            if self._pending_settings is not None:
                self.planner.settings, self._pending_settings = self._pending_settings, None
            if self._pending_arrivals is not None:
                self.planner.set_arrivals(self._pending_arrivals)
                self._pending_arrivals = None
            wind, wind_error, states_error = self._wind, self._wind_error, self._states_error
            bad_wind, self._bad_wind = self._bad_wind, ""
            tracker = self.tracker.copy()
            epoch = self._epoch
        if bad_wind and not wind_error:
            # Valid again before this cycle: the refusal is still reported, then planning goes on.
            self._publish_failure(
                ScheduleStatus.INVALID_INPUT, f"invalid {bad_wind} (valid again since)", 0.0
            )
        self._cycle(reasons, wind, wind_error, states_error, tracker, epoch)

    def _solve_failed(self, error: Exception) -> None:
        """A planning cycle raised: say so and keep the last good schedule (the node goes on)."""
        if self._stopping or not rclpy.ok(context=self.context):
            return
        self.get_logger().error(f"planning cycle failed: {type(error).__name__}: {error}")
        self._publish_failure(
            ScheduleStatus.SOLVER_FAILED, f"{type(error).__name__}: {error}", 0.0
        )

    def _now(self, tracker: ArrivalTracker) -> float:
        clock = self.get_clock().now().nanoseconds * 1e-9
        return max(clock, tracker.stamp or 0.0)

    def _cycle(
        self,
        reasons: list[str],
        wind: WindModel | None,
        wind_error: str,
        states_error: str,
        tracker: ArrivalTracker,
        epoch: int,
    ) -> None:
        self._last_trigger = reasons[-1]
        now = self._now(tracker)
        problem = wind_error or states_error
        if not problem and wind is None:
            problem = "no wind forecast received yet"
        if not problem and tracker.stamp is None:
            problem = "no aircraft states received yet"
        if problem:
            self._publish_failure(ScheduleStatus.INVALID_INPUT, problem, 0.0)
            return
        assert wind is not None  # a missing forecast is a problem above
        committed_before = len(self.planner.switches)
        plan = self.planner.plan(now, wind, tracker)
        if epoch != self._epoch:
            # the clock jumped back while this cycle planned: its plan is of the old run
            return
        self._solves += 1
        self._solve_times.append(plan.solve_time)
        self._last_plan = plan
        with self._lock:
            self._wind_used = wind
        if not plan.ok:
            self._publish_failure(plan.status, plan.message, plan.solve_time)
            return
        message = self._schedule_message(plan)
        self.schedule_pub.publish(message)
        self._last_feasible = message
        changed = self._last_status[0] not in SCHEDULED
        self._last_status = (plan.status, plan.message)
        if plan.message:
            self._warn(
                "degraded", f"{format_clock(now)} schedule {message.schedule_id}: {plan.message}"
            )
        if changed:
            self.get_logger().info(
                f"{format_clock(now)} schedule {message.schedule_id} feasible again: "
                f"{len(plan.flights)} arrivals ({'; '.join(reasons)})"
            )
        if len(self.planner.switches) > committed_before:
            switch_time, configuration = self.planner.switches[-1]
            self.get_logger().info(
                f"{format_clock(now)} switch to {'/'.join(configuration)} at "
                f"{format_clock(switch_time)} committed (inside the freeze horizon)"
            )
        sent = self._send_commands(plan) if self.auto_command else 0
        if sent:
            self.get_logger().info(
                f"{format_clock(now)} schedule {message.schedule_id}: {sent} commands sent"
            )
        self._publish_markers(plan)
        self._publish_diagnostics(now)

    def _send_commands(self, plan: RunwayPlan) -> int:
        commands = self.planner.commands_for(plan)
        stamp = header(plan.time, self.frame_id)
        for index, command in enumerate(commands):
            if self._stopping:
                break
            if index and index % COMMAND_BATCH == 0:
                time.sleep(COMMAND_PAUSE)
            self.commands_pub.publish(_command_message(command, stamp))
        self._commands_sent += len(commands)
        return len(commands)

    # ------------------------------------------------------------------ outputs
    def _schedule_message(self, plan: RunwayPlan) -> RunwaySchedule:
        self._schedule_id += 1
        switch = (
            plan.switch_time if plan.switch_time is not None and plan.next_configuration else 0.0
        )
        window = (
            plan.switch_window if plan.next_configuration and plan.switch_window else (0.0, 0.0)
        )
        swept = [
            (float(t), float(c))
            for t, c in zip(plan.switch_times, plan.switch_costs)
            if plan.next_configuration and math.isfinite(t)
        ]
        return RunwaySchedule(
            header=header(plan.time, self.frame_id),
            schedule_id=self._schedule_id,
            status=int(plan.status),
            status_message=plan.message,
            stale=False,
            current_configuration=list(plan.current_configuration),
            next_configuration=list(plan.next_configuration),
            switch_time=to_time(switch),
            switch_window_start=to_time(window[0]),
            switch_window_end=to_time(window[1]),
            arrivals=[
                ScheduledArrival(
                    callsign=f.callsign,
                    wake_category=f.wake_category,
                    runway=f.runway,
                    route=list(f.route),
                    holds=[min(max(int(h), 0), 255) for h in f.holds],
                    edge_speeds=[float(v) for v in f.edge_speeds],
                    landing_time=to_time(f.landing_time),
                    nominal_landing_time=to_time(f.nominal_landing_time),
                    delay=float(f.delay),
                    frozen=bool(f.frozen),
                )
                for f in plan.flights
            ],
            total_delay=float(plan.total_delay),
            total_holds=int(plan.total_holds),
            cost=float(plan.cost),
            cost_bound=float(plan.cost_bound),
            optimality_gap=float(plan.optimality_gap),
            candidate_switch_times=[to_time(t) for t, _ in swept],
            candidate_costs=[c for _, c in swept],
            solve_time=float(plan.solve_time),
        )

    def _publish_failure(self, status: ScheduleStatus, reason: str, solve_time: float) -> None:
        """Publish the last feasible schedule again, stale, with the status and reason (an empty
        one before any)."""
        if self._last_feasible is not None:
            message = RunwaySchedule(
                header=self._last_feasible.header,
                schedule_id=self._last_feasible.schedule_id,
                current_configuration=list(self._last_feasible.current_configuration),
                next_configuration=list(self._last_feasible.next_configuration),
                switch_time=self._last_feasible.switch_time,
                switch_window_start=self._last_feasible.switch_window_start,
                switch_window_end=self._last_feasible.switch_window_end,
                arrivals=list(self._last_feasible.arrivals),
                total_delay=self._last_feasible.total_delay,
                total_holds=self._last_feasible.total_holds,
                cost=self._last_feasible.cost,
            )
        else:
            now = self.get_clock().now().nanoseconds * 1e-9
            message = RunwaySchedule(
                header=header(now, self.frame_id),
                schedule_id=0,
                current_configuration=list(self.planner.configuration_in_use(now)),
            )
        message.status, message.status_message, message.stale = int(status), reason, True
        message.solve_time = float(solve_time)
        self.schedule_pub.publish(message)
        self._last_status = (status, reason)
        if reason != WAITING:
            kept = (
                f"keeping schedule {message.schedule_id}"
                if message.schedule_id
                else "no schedule yet"
            )
            self._warn("failure", f"{ScheduleStatus(status).name}: {reason}; {kept} (stale)")
        self._publish_diagnostics(self.get_clock().now().nanoseconds * 1e-9)

    def _publish_markers(self, plan: RunwayPlan) -> None:
        self.markers_pub.publish(runway_markers(self.graph, plan, self.frame_id))

    def _publish_diagnostics(self, now: float) -> None:
        status, reason = self._last_status
        plan = self._last_plan
        times = list(self._solve_times)
        values = {
            # the terminal area is read: it plans as soon as states and wind come
            READY_KEY: "true",
            "status": ScheduleStatus(status).name,
            "status_message": reason,
            "schedule_id": str(self._schedule_id),
            "stale": str(status not in SCHEDULED).lower(),
            "solves": str(self._solves),
            "coalesced_triggers": str(self._solver.coalesced),
            "last_trigger": self._last_trigger,
            "solve_time_last": f"{times[-1]:.4f}" if times else "",
            "solve_time_mean": f"{statistics.fmean(times):.4f}" if times else "",
            "solve_time_max": f"{max(times):.4f}" if times else "",
            "arrivals_planned": str(len(plan.flights)) if plan and plan.ok else "0",
            "arrivals_live": str(plan.live_count) if plan and plan.ok else "0",
            "arrivals_future": str(plan.future_count) if plan and plan.ok else "0",
            "arrivals_frozen": str(plan.frozen_count) if plan and plan.ok else "0",
            "arrivals_missing": str(len(plan.missing)) if plan and plan.ok else "0",
            "arrivals_landed": str(len(self.tracker.landed)),
            "arrivals_absent": str(len(self.tracker.absent)),
            "clock_resets": str(self._clock_resets),
            "configuration": "/".join(self.planner.configuration_in_use(now)),
            "next_configuration": "/".join(plan.next_configuration) if plan and plan.ok else "",
            "switch_time": format_clock(plan.switch_time)
            if plan and plan.ok and plan.next_configuration and plan.switch_time is not None
            else "",
            "switch_committed": str(bool(plan and plan.ok and plan.switch_committed)).lower(),
            "commands_sent": str(self._commands_sent),
            "auto_command": str(self.auto_command).lower(),
            "state_messages": str(self.tracker.messages),
            "stale_state_messages": str(self._stale_states),
            "wind_messages": str(self._wind_messages),
            "flight_plan_messages": str(self._flight_plan_messages),
            "flight_plans_accepted": str(len(self._intake.arrivals)),
            "flight_plans_rejected": str(len(self._intake.rejected)),
            "flight_plan_problem": self._flight_plan_error,
        }
        level = (
            DiagnosticStatus.OK
            if status == ScheduleStatus.OK and not reason
            else DiagnosticStatus.WARN
        )
        if self._last_feasible is None and status not in SCHEDULED:
            level = DiagnosticStatus.ERROR if reason != WAITING else DiagnosticStatus.WARN
        message = reason or ScheduleStatus(status).name
        self.diagnostics_pub.publish(
            node_diagnostics(self, "atm_runway", level, message, values, to_time(now))
        )

    def destroy_node(self) -> None:
        self._stopping = True
        self._solver.stop()
        super().destroy_node()


def _observation(state: AircraftState) -> ArrivalObservation:
    return ArrivalObservation(
        callsign=state.callsign,
        wake_category=int(state.wake_category),
        icao_type=state.icao_type,
        entry_time=float(state.entry_time),
        edge_from=state.edge_from,
        edge_to=state.edge_to,
        edge_progress=float(state.edge_progress),
        speed=float(state.true_airspeed),
        heading=float(state.heading),
        turn_rate=float(state.turn_rate),
        holding=state.flight_mode == AircraftState.HOLDING,
        holds_remaining=int(state.holds_remaining),
        route_ahead=tuple(state.route),
        runway=state.runway,
        landed=state.flight_mode == AircraftState.LANDED,
    )


def _command_message(command: ArrivalCommand, stamp: Header) -> AircraftCommand:
    return AircraftCommand(
        header=stamp,
        callsign=command.callsign,
        command_type=COMMAND_TYPES[command.kind],
        airspeed=float(command.airspeed),
        holds=int(command.holds),
        node=command.node,
        runway=command.runway,
    )


_IN_USE = ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.8)
_NEXT = ColorRGBA(r=1.0, g=0.7, b=0.0, a=0.8)
_IDLE = ColorRGBA(r=0.5, g=0.5, b=0.5, a=0.5)
_WHITE = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
SEQUENCE_LENGTH = 6  # landings listed per runway


def runway_markers(graph: AirspaceGraph, plan: RunwayPlan, frame_id: str) -> MarkerArray:
    """Runway nodes coloured by configuration (in use, next, idle) and each runway's next
    landings."""
    stamp = header(plan.time, frame_id)
    markers = [Marker(header=stamp, action=Marker.DELETEALL)]
    for index, (node, designators) in enumerate(sorted(graph.runways.items())):
        x, y = (float(v) for v in graph.positions[node])
        in_use = any(d in plan.current_configuration for d in designators)
        upcoming = any(d in plan.next_configuration for d in designators)
        colour = _IN_USE if in_use else (_NEXT if upcoming else _IDLE)
        markers.append(
            Marker(
                header=stamp,
                ns="runway_configuration",
                id=index,
                type=Marker.CYLINDER,
                action=Marker.ADD,
                pose=Pose(position=Point(x=x, y=y, z=0.0)),
                scale=Vector3(x=3000.0, y=3000.0, z=200.0),
                color=colour,
            )
        )
        if in_use and upcoming:
            label = "in use"
        elif in_use:
            label = "in use" + (
                f" until {format_clock(plan.switch_time)[:5]}"
                if plan.next_configuration and plan.switch_time is not None
                else ""
            )
        elif upcoming and plan.switch_time is not None:
            label = f"from {format_clock(plan.switch_time)[:5]}"
        else:
            label = "closed"
        lines = [f"{'/'.join(designators)}: {label}"]
        for designator in designators:
            landings = [f for f in plan.flights if f.runway == designator][:SEQUENCE_LENGTH]
            if landings:
                lines.append(
                    f"{designator}: "
                    + ", ".join(
                        f"{f.callsign} {format_clock(f.landing_time)[:5]}{'*' if f.frozen else ''}"
                        for f in landings
                    )
                )
        markers.append(
            Marker(
                header=stamp,
                ns="landing_sequence",
                id=index,
                type=Marker.TEXT_VIEW_FACING,
                action=Marker.ADD,
                pose=Pose(position=Point(x=x, y=y + 4000.0, z=500.0)),
                scale=Vector3(x=0.0, y=0.0, z=1500.0),
                color=_WHITE,
                text="\n".join(lines),
            )
        )
    return MarkerArray(markers=markers)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_runway runway_manager``."""
    run_node(
        "runway_manager",
        RunwayManagerNode,
        args,
        startup_errors=(ScenarioError, ValueError, ParameterException),
    )


if __name__ == "__main__":
    main()
