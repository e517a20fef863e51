"""ROS 2 node `trajectory_planner`: mode-insertion plans for many aircraft, re-planned as storms
move.

Thin rclpy layer over :class:`pool.PlannerPool` (Algorithm 2.1 on the A320, in worker
processes), the per-aircraft jobs of :mod:`online` and the re-planning policy of
:mod:`replanning` (when a flight is planned, the lead time, the start state, which flights a
forecast affects, what is stale):

* inputs: ``/aircraft_states`` (the aircraft, by callsign), ``/wind`` (latched; its
  polynomial at a plan's start time is that plan's wind), ``/weather/forecast`` (latched;
  every cell becomes an ellipse constraint inflated by its protected radius, frozen at the
  time the flight path meets it, see :mod:`forecast`) and, with ``auto_plan``,
  ``/flight_plans`` (latched; the routes);
* requests, one per callsign: the action ``/trajectory/plan_trajectory``
  (atm_msgs/action/PlanTrajectory) plans for a callsign and a goal with feedback per
  Algorithm 2.1 pass (iteration, cost, theta, sequence); a new goal preempts only the same
  callsign's running or queued one, which ends aborted with status PREEMPTED; a cancel
  request stops it between stages. The parameters ``callsign`` and ``goal`` give a standing
  request, planned as soon as the aircraft is seen. With ``auto_plan`` every en-route
  aircraft whose remaining route meets a forecast cell is planned to the first route
  waypoint beyond the last cell it meets (:func:`online.route_goal`), and told to resume
  its route there (RESUME_NAV) when ``auto_command`` flies the plan;
* jobs of different callsigns run in parallel in ``workers`` processes; a callsign stays
  with the worker holding its plan, whose solver state warm-starts its re-plans;
* each request flown is re-checked on every new forecast and re-planned warm when the
  forecast makes it infeasible (a forecast cell contains a point of the plan at that
  point's time) or clearly suboptimal (theta below ``-suboptimality_threshold``, or the cell
  that shaped it moved clear of the plan), and when the aircraft is farther than
  ``off_plan_distance`` from it;
* every plan starts ``lead`` seconds ahead of the aircraft's last state, from where it will
  be by then (on the plan it is flying, or straight ahead): long enough for the solve to
  finish at the current sim rate, taken when a worker starts the job;
* outputs: ``/trajectory/plan`` (atm_msgs/TrajectoryPlan, latched: each new plan or
  failure, of any callsign), ``/trajectory/plans`` (atm_msgs/TrajectoryPlanArray, latched:
  the current plan of every callsign), ``/trajectory/path`` (nav_msgs/Path, latched: the
  latest plan's path), ``/trajectory/markers`` (visualization_msgs/MarkerArray, latched:
  every current plan) and ``/diagnostics``; with ``auto_command`` the plans are flown by
  heading, speed (and altitude) instructions on ``/aircraft_commands`` (:mod:`guidance`).

An unusable input (NaN state, unknown callsign, an invalid wind or forecast), an
infeasible problem or a solver failure gives the plan message a status and a reason and a
warning line; the callsign's last valid plan stays published, marked ``stale``, and keeps
being flown.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np
from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Pose, PoseStamped, Vector3
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from threadpoolctl import threadpool_limits
from visualization_msgs.msg import Marker, MarkerArray

from atm_common.conversions import (
    flight_plans_from_message,
    forecast_from_message,
    from_time,
    header,
    to_time,
    wind_from_message,
)
from atm_common.flight_plan import FlightKind
from atm_common.markers import yaw_quaternion
from atm_common.ros_common import (
    COMMANDS,
    LATCHED,
    READY_KEY,
    STALE_INPUT_AGE,
    STREAM,
    ThrottledWarnings,
    node_diagnostics,
    on_clock_reset,
    parameter_descriptor,
    run_node,
    stamp_age,
)
from atm_common.text import bounded
from atm_common.units import format_clock
from atm_common.wind import WindModel
from atm_msgs.action import PlanTrajectory
from atm_msgs.msg import (
    AircraftCommand,
    AircraftStateArray,
    FlightPlanArray,
    TrajectoryPlan,
    TrajectoryPlanArray,
    WeatherForecast,
    WindField,
)

from .a320 import CONTROL_ALTITUDE, CONTROL_HEADING, CONTROL_SPEED
from .algorithm import IterationRecord
from .forecast import CellTrack, cell_tracks
from .guidance import ALTITUDE, HEADING, SPEED, GuidanceSettings, PlanFollower
from .online import CHECK, PLAN, REPLAN, JobOutcome, PlanningJob
from .planner import AircraftState, Plan, PlannerSettings, PlanStatus
from .pool import PlannerPool, Ticket
from .replanning import MAX_LEAD, FlightRecord, Ownship, ReplanningPolicy, Request
from .wind import MAX_DEGREE
from .wind import WindField as PlannerWind

MODE_NAMES = {CONTROL_SPEED: "speed", CONTROL_HEADING: "heading", CONTROL_ALTITUDE: "altitude"}
WARNING_PERIOD = 10.0  # wall seconds between repetitions of the same warning
MARKER_IDS = 1000  # marker ids per callsign
# [m] largest |east|, |north| of a state or goal (half the Earth's circumference)
MAX_HORIZONTAL = 2.0e7
MAX_ALTITUDE = 25000.0  # [m] highest altitude of a state or goal
MAX_SPEED = 1000.0  # [m/s] largest airspeed or ground speed of a state
MAX_MASS = 1.0e6  # [kg] largest mass of a state
MAX_CALLSIGN = 64  # characters of the longest callsign an action goal may name


def implausible(
    east: float,
    north: float,
    altitude: float,
    airspeed: float,
    mass: float,
    ground_east: float,
    ground_north: float,
) -> str:
    """Why finite state values cannot be an aircraft's ('' when they can): bounds the planner's
    inputs."""
    if abs(east) > MAX_HORIZONTAL or abs(north) > MAX_HORIZONTAL:
        return f"position beyond +-{MAX_HORIZONTAL / 1e3:.0f} km"
    if not -1000.0 <= altitude <= MAX_ALTITUDE:
        return f"altitude {altitude:.6g} m outside -1000..{MAX_ALTITUDE:.0f} m"
    if not 0.0 <= airspeed <= MAX_SPEED or math.hypot(ground_east, ground_north) > MAX_SPEED:
        return f"speed beyond {MAX_SPEED:.0f} m/s"
    if not 0.0 < mass <= MAX_MASS:
        return f"mass {mass:.6g} kg outside 0..{MAX_MASS:.0f} kg"
    return ""


def goal_point(goal: tuple[float, ...]) -> Point:
    """A goal (east, north[, altitude]) [m] as a Point; NaN where it has no value (altitude free,
    no goal)."""
    values = [float(v) for v in goal] + [math.nan] * (3 - len(goal))
    return Point(x=values[0], y=values[1], z=values[2])


@dataclass
class Flight(FlightRecord):
    """One aircraft the node plans for: what the policy knows of it (its request, the plan it
    flies and what that plan was made for) and the messages and guidance of that plan."""

    plan_message: TrajectoryPlan | None = None
    next_follower: PlanFollower | None = None
    # the message last published for it (a plan, or a stale copy)
    published: TrajectoryPlan | None = None
    resumed: bool = False  # RESUME_NAV sent at the end of an automatic plan


@dataclass
class JobContext:
    """What the node took for one ticket at dispatch, for its outcome."""

    request: Request | None = None
    start_time: float = 0.0
    lead: float = 0.0
    warm: bool = False
    result: TrajectoryPlan | None = None
    goal_handle: object | None = None
    trigger: str = ""
    checked: bool = False
    forecast_id: int = 0
    epoch: int = 0


class TrajectoryPlannerNode(Node):
    """The trajectory planner node; see the module docstring for its interface."""

    def __init__(self, **kwargs) -> None:
        super().__init__("trajectory_planner", **kwargs)
        self.declare_parameter(
            "callsign",
            "",
            parameter_descriptor(
                "Aircraft planned for without an action goal; empty = no standing request"
            ),
        )
        self.declare_parameter(
            "goal",
            [0.0],
            parameter_descriptor(
                "Goal of the standing request: [east, north] or [east, north, altitude] ENU [m]"
            ),
        )
        self.declare_parameter(
            "auto_plan",
            False,
            parameter_descriptor(
                "Plan every en-route aircraft whose remaining route (from /flight_plans) meets a "
                "forecast cell, to the "
                "first route waypoint beyond the weather"
            ),
        )
        self.declare_parameter(
            "max_flights",
            200,
            parameter_descriptor(
                "Most aircraft with a request at once; further automatic requests are refused "
                "with a warning",
                low=1,
                high=100000,
                integer=True,
            ),
        )
        self.declare_parameter(
            "forget_after",
            120.0,
            parameter_descriptor(
                "An aircraft absent from the states this long is forgotten with its plan (not the "
                "standing request's) "
                "[s of sim time]",
                low=1.0,
                high=86400.0,
            ),
        )
        self.declare_parameter(
            "workers",
            2,
            parameter_descriptor(
                "Planning processes (jobs of different aircraft run in parallel)",
                read_only=True,
                low=1,
                high=64,
                integer=True,
            ),
        )
        self.declare_parameter(
            "vertical",
            False,
            parameter_descriptor(
                "Plan with the 3D model (modes speed, heading, altitude) instead of the 2D one",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "scheme",
            "euler",
            parameter_descriptor(
                "Stage-1 transcription: euler or hermite_simpson", read_only=True
            ),
        )
        self.declare_parameter(
            "samples_per_mode",
            40,
            parameter_descriptor(
                "N_s, transcription samples per mode",
                read_only=True,
                low=4,
                high=400,
                integer=True,
            ),
        )
        self.declare_parameter(
            "max_modes",
            5,
            parameter_descriptor(
                "Largest number of modes in a plan (N-bar)",
                read_only=True,
                low=1,
                high=12,
                integer=True,
            ),
        )
        self.declare_parameter(
            "max_iterations",
            6,
            parameter_descriptor(
                "Mode insertions per plan (Algorithm 2.1 passes) unless a goal says otherwise",
                read_only=True,
                low=0,
                high=20,
                integer=True,
            ),
        )
        self.declare_parameter(
            "auto_command",
            False,
            parameter_descriptor(
                "Fly the plans: heading, speed and altitude instructions on /aircraft_commands"
            ),
        )
        self.declare_parameter(
            "replan_on_forecast",
            True,
            parameter_descriptor(
                "Re-check the plans on every new forecast and re-plan those that are infeasible "
                "or clearly suboptimal"
            ),
        )
        self.declare_parameter(
            "suboptimality_threshold",
            1.0,
            parameter_descriptor(
                "Re-plan when theta of a plan under a new forecast is below minus this [cost "
                "units]",
                low=0.0,
                high=1e6,
            ),
        )
        self.declare_parameter(
            "lead_time",
            30.0,
            parameter_descriptor(
                "Shortest time between an aircraft's last state and the start of its plan [s of "
                "sim time]",
                low=0.0,
                high=MAX_LEAD,
            ),
        )
        self.declare_parameter(
            "uncertainty_margin",
            1.0,
            parameter_descriptor(
                "Standard deviations of a cell centre's forecast wander added to its protected "
                "radius when planning "
                "(re-plans are triggered by the protected radius alone)",
                low=0.0,
                high=5.0,
            ),
        )
        self.declare_parameter(
            "solver_iterations",
            300,
            parameter_descriptor(
                "IPOPT iteration limit per Stage-1 solve",
                read_only=True,
                low=10,
                high=10000,
                integer=True,
            ),
        )
        self.declare_parameter(
            "warm_up",
            True,
            parameter_descriptor(
                "Each planning process solves thesis case 1 once at start so that its solvers are "
                "built before the "
                "first request",
                read_only=True,
            ),
        )
        self.declare_parameter(
            "route_corridor",
            100000.0,
            parameter_descriptor(
                "Forecast cells farther than this from the route are not obstacles [m]",
                low=0.0,
                high=1e7,
            ),
        )
        self.declare_parameter(
            "off_plan_distance",
            10000.0,
            parameter_descriptor(
                "Re-plan when an aircraft is farther than this from its plan [m]",
                low=100.0,
                high=1e6,
            ),
        )
        self.declare_parameter(
            "command_period",
            5.0,
            parameter_descriptor(
                "Sim seconds between guidance updates when auto_command is on [s]",
                low=0.1,
                high=600.0,
            ),
        )
        self.declare_parameter(
            "frame_id",
            "map",
            parameter_descriptor(
                "ENU frame the states, wind, forecasts and flight plans must be in (the plans are "
                "published in it)",
                read_only=True,
            ),
        )

        scheme = str(self.get_parameter("scheme").value)
        if scheme not in ("euler", "hermite_simpson"):
            raise ValueError(f"scheme must be euler or hermite_simpson, not {scheme!r}")
        self.settings = PlannerSettings(
            vertical=bool(self.get_parameter("vertical").value),
            scheme=scheme,
            samples_per_mode=int(self.get_parameter("samples_per_mode").value),
            max_modes=int(self.get_parameter("max_modes").value),
            max_iterations=int(self.get_parameter("max_iterations").value),
            solver_iterations=int(self.get_parameter("solver_iterations").value),
        )
        self.frame_id = str(self.get_parameter("frame_id").value)

        self.plan_pub = self.create_publisher(TrajectoryPlan, "trajectory/plan", LATCHED)
        self.plans_pub = self.create_publisher(TrajectoryPlanArray, "trajectory/plans", LATCHED)
        self.path_pub = self.create_publisher(Path, "trajectory/path", LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, "trajectory/markers", LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self.commands_pub = self.create_publisher(AircraftCommand, "aircraft_commands", COMMANDS)

        # Inputs (callbacks), flights and counters, under _lock; the pool's threads call back in.
        self._lock = threading.RLock()
        self._flights: dict[str, Flight] = {}
        self._jobs: dict[str, int] = {}
        self._ownships: dict[str, Ownship] = {}
        # callsign -> waypoint name -> ENU position [m]
        self._routes: dict[str, dict[str, np.ndarray]] = {}
        self._wind: WindModel | None = None
        self._tracks: tuple[CellTrack, ...] = ()
        self._forecast_id = 0
        # when to plan, from where, what is stale (called under _lock)
        self._policy = ReplanningPolicy()
        self._plan_id = 0
        # callsign of the latest plan or failure
        self._latest = ""
        self._solve_times: deque[float] = deque(maxlen=100)
        self._counts = {
            "plans": 0,
            "replans": 0,
            "failures": 0,
            "checks": 0,
            "commands": 0,
            "preempted": 0,
            "bad_inputs": 0,
            "stale_inputs": 0,
            "auto_requests": 0,
            "clock_resets": 0,
            "dropped_after_reset": 0,
        }
        self._last_trigger = ""
        self._warn = ThrottledWarnings(self.get_logger(), WARNING_PERIOD)

        standing = self._standing_request()
        if standing is not None:
            self._flight(standing.callsign).request = standing
        workers = int(self.get_parameter("workers").value)
        self.pool = PlannerPool(
            self.settings, workers, bool(self.get_parameter("warm_up").value), log=self._log
        )

        inputs = self._inputs = MutuallyExclusiveCallbackGroup()
        self.create_subscription(
            AircraftStateArray, "aircraft_states", self._on_states, STREAM, callback_group=inputs
        )
        self.create_subscription(WindField, "wind", self._on_wind, LATCHED, callback_group=inputs)
        self.create_subscription(
            WeatherForecast, "weather/forecast", self._on_forecast, LATCHED, callback_group=inputs
        )
        self.create_subscription(
            FlightPlanArray, "flight_plans", self._on_flight_plans, LATCHED, callback_group=inputs
        )
        self._action = ActionServer(
            self,
            PlanTrajectory,
            "trajectory/plan_trajectory",
            execute_callback=self._execute,
            goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup(),
        )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._command_timer = self.create_timer(
            float(self.get_parameter("command_period").value), self._guide, callback_group=inputs
        )
        # Diagnostics on the wall clock: readiness must show before any /clock arrives.
        self.create_timer(
            1.0,
            self._publish_diagnostics,
            callback_group=inputs,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        self._clock_jump = on_clock_reset(self, self._on_clock_reset)
        self.get_logger().info(
            f"{'3D' if self.settings.vertical else '2D'} A320 model, {scheme}, N_s "
            f"{self.settings.samples_per_mode}, "
            f"{workers} planning process(es); "
            + (
                f"standing request {standing.callsign} -> "
                f"({', '.join(f'{v / 1000:.0f}' for v in standing.goal)}) km"
                if standing
                else "no standing request"
            )
            + f"; auto_plan {'on' if self.get_parameter('auto_plan').value else 'off'}"
            + f"; auto_command {'on' if self.get_parameter('auto_command').value else 'off'}"
        )

    def _on_clock_reset(self, jump: float) -> None:
        """The clock went back: every plan, state, goal and automatic request is of the old run;
        the standing request (parameters) is planned again from the new states."""
        with self._lock:
            self._policy.clock_reset()
            self._counts["clock_resets"] += 1
            forgotten = list(self._flights)
            standing = self._standing_request()
            self._flights = (
                {standing.callsign: Flight(standing.callsign, request=standing)}
                if standing
                else {}
            )
            self._ownships = {}
        for callsign in forgotten:
            self.pool.forget(callsign)
        self.get_logger().warning(
            f"clock jumped back {-jump:.0f} s (a restarted simulator or a replayed recording): "
            f"{len(forgotten)} flights' plans and states cleared"
        )
        self._publish_collection()

    def _log(self, level: str, text: str) -> None:
        getattr(self.get_logger(), {"info": "info", "warning": "warning"}.get(level, "error"))(
            text
        )

    def _flight(self, callsign: str) -> Flight:
        with self._lock:
            if callsign not in self._flights:
                self._flights[callsign] = Flight(callsign)
            return self._flights[callsign]

    # ------------------------------------------------------------------ parameters
    def _standing_request(
        self, callsign: str | None = None, goal: list[float] | None = None
    ) -> Request | None:
        callsign = str(self.get_parameter("callsign").value) if callsign is None else callsign
        goal = list(self.get_parameter("goal").value) if goal is None else goal
        if not callsign:
            return None
        if len(goal) not in (2, 3) or not all(math.isfinite(float(v)) for v in goal):
            self.get_logger().error(
                f"standing request for {callsign} ignored: goal {goal} is not [east, north] or "
                "[east, north, altitude] in metres"
            )
            return None
        return Request(callsign=callsign, goal=tuple(float(v) for v in goal))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        if "goal" in values:
            goal = list(values["goal"])
            if len(goal) not in (2, 3) or not all(
                isinstance(v, float) and math.isfinite(v) for v in goal
            ):
                return SetParametersResult(
                    successful=False, reason="goal must be 2 or 3 finite numbers [m]"
                )
        if "callsign" in values and not isinstance(values["callsign"], str):
            return SetParametersResult(successful=False, reason="callsign must be a string")
        if "command_period" in values:
            self._command_timer.cancel()
            self.destroy_timer(self._command_timer)
            self._command_timer = self.create_timer(
                float(values["command_period"]), self._guide, callback_group=self._inputs
            )
        if "callsign" in values or "goal" in values:
            callsign = values.get("callsign", self.get_parameter("callsign").value)
            goal = values.get("goal", self.get_parameter("goal").value)
            if callsign and len(list(goal)) in (2, 3):
                request = self._standing_request(callsign, list(goal))
                if request is not None:
                    self._submit(callsign, PLAN, "standing request changed", request)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _in_frame(self, what: str, frame_id: str) -> bool:
        """Whether an input is in the node's frame; another frame is counted and warned about
        (throttled)."""
        if frame_id == self.frame_id:
            return True
        self._counts["bad_inputs"] += 1
        self._warn(
            f"frame {what}",
            f"{what} in frame '{frame_id[:64]}', expected '{self.frame_id}': ignored",
        )
        return False

    def _on_states(self, message: AircraftStateArray) -> None:
        if not self._in_frame("aircraft states", message.header.frame_id):
            return
        stamp = from_time(message.header.stamp)
        age = stamp_age(self, message.header.stamp)
        if age > STALE_INPUT_AGE:
            self._counts["stale_inputs"] += 1
            self._warn(
                "stale states",
                f"aircraft states stamped {age:.0f} s behind the clock: stale (used)",
            )
        ownships = {}
        for aircraft in message.aircraft:
            p, v = aircraft.position, aircraft.ground_velocity
            values = [
                p.x,
                p.y,
                p.z,
                aircraft.true_airspeed,
                aircraft.heading,
                aircraft.mass,
                aircraft.flight_path_angle,
                v.x,
                v.y,
            ]
            if not all(math.isfinite(x) for x in values):
                self._counts["bad_inputs"] += 1
                self._warn("state", f"{aircraft.callsign[:32]}: non-finite state ignored")
                continue
            problem = implausible(p.x, p.y, p.z, aircraft.true_airspeed, aircraft.mass, v.x, v.y)
            if problem:
                self._counts["bad_inputs"] += 1
                self._warn(
                    "implausible state",
                    f"{aircraft.callsign[:32]}: implausible state ignored ({problem})",
                )
                continue
            ownships[aircraft.callsign] = Ownship(
                AircraftState(
                    np.array([p.x, p.y, p.z]),
                    aircraft.true_airspeed,
                    aircraft.heading,
                    aircraft.mass,
                    aircraft.flight_path_angle if self.settings.vertical else 0.0,
                ),
                stamp,
                np.array([v.x, v.y]),
                tuple(aircraft.route),
            )
        forget_after = float(self.get_parameter("forget_after").value)
        policy = self._policy
        with self._lock:
            # The aircraft of this message; a flight this message lacks keeps its last state
            # (one partial message must not stop its planning) until it has been absent
            # forget_after, every other aircraft is forgotten at once.
            policy.note_seen(self._flights, ownships, stamp)
            gone = policy.absent_too_long(self._flights, stamp, forget_after, self._jobs)
            for callsign in gone:
                del self._flights[callsign]
            kept = policy.kept_states(self._ownships, self._flights, ownships)
            self._ownships = {**kept, **ownships}
            policy.note_states(time.monotonic(), stamp)
            rate_known = policy.rate_known
            flights = [
                f
                for f in self._flights.values()
                if f.request is not None and f.callsign in ownships
            ]
        if gone:
            for callsign in gone:
                self.pool.forget(callsign)
            self.get_logger().info(
                f"{', '.join(c[:32] for c in gone[:10])} absent for more than {forget_after:.0f} "
                "s: "
                "forgotten with the plan"
            )
            self._publish_collection()
        for flight in flights:
            with self._lock:
                due = policy.first_plan_due(
                    flight,
                    stamp,
                    busy=bool(self._jobs.get(flight.callsign)),
                    forecast_known=self._forecast_id > 0,
                    rate_known=rate_known,
                )
            if due:
                self._submit(flight.callsign, PLAN, f"{flight.callsign} seen", flight.request)
            self._check_off_plan(flight, ownships[flight.callsign])
        if bool(self.get_parameter("auto_plan").value):
            with self._lock:
                check_routes = policy.auto_check_due(stamp, rate_known)
            if check_routes:
                self._auto_plan()

    def _on_wind(self, message: WindField) -> None:
        if not self._in_frame("wind", message.header.frame_id):
            return
        try:
            wind = wind_from_message(message)
            if wind.keyframes[0].degree > MAX_DEGREE:
                raise ValueError(
                    f"polynomial degree {wind.keyframes[0].degree} above the planner's "
                    f"{MAX_DEGREE}"
                )
        except ValueError as error:
            self._counts["bad_inputs"] += 1
            self._warn("wind", f"wind field refused ({error}); keeping the last valid one")
            return
        with self._lock:
            self._wind = wind

    def _on_forecast(self, message: WeatherForecast) -> None:
        if not self._in_frame("forecast", message.header.frame_id):
            return
        try:
            if not message.snapshots:
                raise ValueError("no snapshots")
            times, snapshots = forecast_from_message(message)
            tracks = cell_tracks(
                times.tolist(), snapshots, issue_time=from_time(message.header.stamp)
            )
        except ValueError as error:
            self._counts["bad_inputs"] += 1
            self._warn(
                "forecast",
                f"forecast {message.forecast_id} refused ({error}); keeping forecast "
                f"{self._forecast_id}",
            )
            return
        with self._lock:
            self._tracks, self._forecast_id = tracks, int(message.forecast_id)
            flown = self._policy.forecast_rechecks(self._flights)
            self._policy.expedite_auto_check()
        # Flights with a plan are re-checked, failed ones planned again; a flight waiting for its
        # first plan is started by the states callback (once the sim rate is known).
        if bool(self.get_parameter("replan_on_forecast").value):
            for callsign in flown:
                self._submit(callsign, CHECK, f"forecast {message.forecast_id}")

    def _on_flight_plans(self, message: FlightPlanArray) -> None:
        if not self._in_frame("flight plans", message.header.frame_id):
            return
        try:
            plans = flight_plans_from_message(message)
        except ValueError as error:
            self._counts["bad_inputs"] += 1
            self._warn(
                "flight plans",
                f"flight plans refused ({str(error)[:200]}); keeping the last valid ones",
            )
            return
        routes = {
            plan.callsign: {
                name: np.asarray(position, dtype=float) for name, position in plan.route
            }
            for plan in plans
            if plan.kind == FlightKind.EN_ROUTE
        }
        with self._lock:
            self._routes = routes
            self._policy.expedite_auto_check()

    def _auto_plan(self) -> None:
        """Request a plan for every en-route aircraft whose remaining route meets a forecast
        cell."""
        with self._lock:
            tracks, routes, forecast_id = self._tracks, self._routes, self._forecast_id
            ownships = dict(self._ownships)
            flights = dict(self._flights)
        limit = int(self.get_parameter("max_flights").value)
        requests, refused = self._policy.auto_requests(
            ownships, routes, tracks, flights, limit, self.settings.vertical
        )
        for callsign in refused:
            self._warn(
                "max flights",
                f"{callsign}: route meets forecast {forecast_id} but {limit} aircraft "
                "already have requests (max_flights): not planned",
            )
        for request in requests:
            callsign = request.callsign
            self._flight(callsign)
            self._counts["auto_requests"] += 1
            self._submit(
                callsign,
                PLAN,
                f"route of {callsign} meets forecast {forecast_id} before {request.waypoint}",
                request,
            )

    def _check_off_plan(self, flight: Flight, ownship: Ownship) -> None:
        """Re-plan an aircraft that flies its plan and has just gone off it."""
        with self._lock:
            distance = self._policy.off_plan(
                flight,
                ownship,
                float(self.get_parameter("off_plan_distance").value),
                flying=bool(self.get_parameter("auto_command").value),
            )
        if distance is not None:
            self._submit(flight.callsign, REPLAN, f"{distance / 1000:.1f} km off plan")

    # ------------------------------------------------------------------ action server
    def _execute(self, goal_handle) -> PlanTrajectory.Result:
        goal = goal_handle.request
        if len(goal.callsign) > MAX_CALLSIGN:
            reason = (
                f"callsign {bounded(goal.callsign, 32)!r} is longer than {MAX_CALLSIGN} characters"
            )
            self._counts["bad_inputs"] += 1
            self._warn("goal callsign", f"goal refused: {reason}")
            goal_handle.abort()
            return PlanTrajectory.Result(
                plan=TrajectoryPlan(
                    callsign=bounded(goal.callsign, 32),
                    goal=goal_point(()),
                    status=TrajectoryPlan.INVALID_INPUT,
                    status_message=reason,
                )
            )
        request = Request(
            goal.callsign,
            (goal.goal.x, goal.goal.y, goal.goal.z)
            if self.settings.vertical
            else (goal.goal.x, goal.goal.y),
            tuple(int(q) for q in goal.initial_mode_sequence),
            int(goal.max_iterations),
            source="goal",
        )
        context = JobContext(goal_handle=goal_handle)
        ticket = self._submit(
            goal.callsign, PLAN, f"action goal for {goal.callsign}", request, context, is_goal=True
        )
        while not ticket.done.wait(0.05):
            if goal_handle.is_cancel_requested:
                ticket.stop.set()
        result = (
            context.result
            if context.result is not None
            else TrajectoryPlan(
                callsign=goal.callsign,
                goal=goal_point(request.goal),
                status=int(ticket.outcome.status) if ticket.outcome else TrajectoryPlan.PREEMPTED,
                status_message=ticket.outcome.message if ticket.outcome else "",
            )
        )
        if goal_handle.is_cancel_requested and result.status == TrajectoryPlan.PREEMPTED:
            goal_handle.canceled()
        elif result.status == TrajectoryPlan.OK and not result.stale:
            goal_handle.succeed()
        elif goal_handle.status in (GoalStatus.STATUS_EXECUTING, GoalStatus.STATUS_CANCELING):
            goal_handle.abort()
        return PlanTrajectory.Result(plan=result)

    # ------------------------------------------------------------------ jobs
    def _submit(
        self,
        callsign: str,
        kind: str,
        reason: str,
        request: Request | None = None,
        context: JobContext | None = None,
        is_goal: bool = False,
    ) -> Ticket:
        context = context if context is not None else JobContext()
        context.trigger = reason
        on_iteration = _feedback(context.goal_handle) if context.goal_handle is not None else None
        with self._lock:
            self._jobs[callsign] = self._jobs.get(callsign, 0) + 1
        ticket = Ticket(
            callsign,
            prepare=lambda: self._prepare(callsign, kind, request, context),
            on_done=lambda outcome: self._done(callsign, context, outcome),
            on_iteration=on_iteration,
            is_goal=is_goal,
        )
        self.pool.submit(ticket)
        return ticket

    def _prepare(
        self, callsign: str, kind: str, request: Request | None, context: JobContext
    ) -> PlanningJob | JobOutcome | None:
        """The job for a ticket, from the latest inputs (called when a worker is free)."""
        self._last_trigger = context.trigger
        with self._lock:
            if request is not None and request.source != "goal":
                # a standing or automatic request is flown
                self._flight(callsign).request = request
            flight = self._flights.get(callsign)
            if request is None:
                if flight is None or flight.request is None:
                    return None
                request = flight.request
            ownship = self._ownships.get(callsign)
            wind_model, tracks, forecast_id = self._wind, self._tracks, self._forecast_id
            has_plan = self._policy.has_plan_for(flight, request)
            follower = flight.follower if flight is not None else None
            plan_start = flight.plan_start_time if flight is not None else 0.0
            context.epoch = self._policy.epoch
        context.request, context.warm, context.forecast_id = request, has_plan, forecast_id
        kind = self._policy.job_kind(kind, has_plan)
        goal = np.asarray(request.goal, dtype=float)
        if ownship is None:
            return JobOutcome(
                callsign, None, PlanStatus.INVALID_INPUT, f"no state of {callsign} received"
            )
        if goal.size not in (2, 3) or not np.all(np.isfinite(goal)):
            return JobOutcome(
                callsign,
                None,
                PlanStatus.INVALID_INPUT,
                f"goal {tuple(request.goal)} is not 2 or 3 finite numbers",
            )
        if np.any(np.abs(goal[:2]) > MAX_HORIZONTAL) or (
            goal.size == 3 and not 0.0 <= goal[2] <= MAX_ALTITUDE
        ):
            return JobOutcome(
                callsign,
                None,
                PlanStatus.INVALID_INPUT,
                f"goal {tuple(float(v) for v in goal)} lies outside +-{MAX_HORIZONTAL / 1e3:.0f} "
                "km "
                f"(altitude 0-{MAX_ALTITUDE:.0f} m)",
            )
        if any(
            q not in MODE_NAMES or (q == CONTROL_ALTITUDE and not self.settings.vertical)
            for q in request.initial_modes
        ):
            return JobOutcome(
                callsign,
                None,
                PlanStatus.INVALID_INPUT,
                f"initial mode sequence {request.initial_modes} has modes this model lacks",
            )
        with self._lock:
            start = self._policy.start(
                ownship,
                float(self.get_parameter("lead_time").value),
                replaces=plan_start if has_plan else None,
                follower=follower,
                flying=bool(self.get_parameter("auto_command").value),
            )
        start_time = start.time
        context.start_time, context.lead, context.checked = start_time, start.lead, kind == CHECK
        if kind == CHECK:
            self._counts["checks"] += 1
        return PlanningJob(
            callsign,
            tuple(float(v) for v in goal),
            start.state,
            start_time,
            ground_speed=float(np.hypot(*ownship.ground_velocity)),
            wind=PlannerWind.from_simulator(wind_model, start_time)
            if wind_model is not None
            else None,
            tracks=tracks,
            forecast_id=forecast_id,
            corridor=float(self.get_parameter("route_corridor").value),
            margin=float(self.get_parameter("uncertainty_margin").value),
            kind=kind,
            warm=has_plan,
            elapsed=start.elapsed,
            plan_start_time=plan_start,
            initial_modes=request.initial_modes,
            max_iterations=request.max_iterations,
            suboptimality_threshold=float(self.get_parameter("suboptimality_threshold").value),
        )

    def _done(self, callsign: str, context: JobContext, outcome: JobOutcome | None) -> None:
        with self._lock:
            self._jobs[callsign] = max(self._jobs.get(callsign, 0) - 1, 0)
            if not self._jobs[callsign]:
                del self._jobs[callsign]
            current = self._policy.is_current(context.epoch)
        if outcome is None:
            return
        if not current:
            self._counts["dropped_after_reset"] += 1
            # planned from states of the run before the clock jumped back
            return
        if outcome.plan is not None:
            self._solve_times.append(outcome.solve_time)
            with self._lock:
                self._policy.note_solve(context.warm, outcome.solve_time)
        if outcome.planned:
            context.result = self._publish_plan(callsign, outcome, context)
        elif outcome.status == PlanStatus.OK:
            self._plan_stands(callsign, outcome, context)
        else:
            context.result = self._failure(
                callsign, outcome.status, outcome.message, context, outcome.solve_time
            )

    # ------------------------------------------------------------------ outputs
    def _publish_plan(
        self, callsign: str, outcome: JobOutcome, context: JobContext
    ) -> TrajectoryPlan:
        plan, request, start_time = outcome.plan, context.request, context.start_time
        # an outcome that planned has its plan; its job was prepared, so it has its request
        assert plan is not None and request is not None
        forecast_id = context.forecast_id
        replan = outcome.replanned
        with self._lock:
            self._plan_id += 1
            plan_id = self._plan_id
            self._counts["replans" if replan else "plans"] += 1
            flight = self._flight(callsign)
            if context.checked:
                self.get_logger().info(
                    f"plan {flight.plan_message.plan_id if flight.plan_message else '-'} of "
                    f"{callsign}: {outcome.message}: re-planned "
                    f"{'warm' if outcome.warm else 'cold'}"
                )
            message = self._plan_message_of(
                plan, request, start_time, outcome.solve_time, forecast_id, plan_id
            )
            follower = PlanFollower(
                start_time,
                plan.sample_times,
                plan.positions,
                plan.headings,
                plan.airspeeds,
                GuidanceSettings(),
            )
            previous_follower = flight.follower
            flight.plan, flight.request_of_plan, flight.plan_message = plan, request, message
            flight.request, flight.plan_start_time = request, start_time
            flight.status, flight.resumed, flight.off_plan_since = (PlanStatus.OK, ""), False, None
            flight.published = message
            if previous_follower is not None and previous_follower.end_time > start_time:
                follower.adopt(previous_follower)
                flight.next_follower = follower
            else:
                flight.follower, flight.next_follower = follower, None
            self._latest = callsign
        self._publish(message, plan)
        modes = "".join(str(q) for q in plan.mode_sequence)
        switches = ", ".join(format_clock(start_time + s) for s in plan.switch_times) or "none"
        self.get_logger().info(
            f"plan {plan_id} for {callsign} ({'re-plan' if replan else 'plan'}, "
            f"{context.trigger}): "
            f"modes ({modes}), switches {switches}, cost {plan.cost:.2f}, arrives "
            f"{format_clock(start_time + plan.final_time)}, "
            f"{len(plan.obstacles)} cell(s) of forecast {forecast_id}; solved in "
            f"{outcome.solve_time:.2f} s "
            f"(starts {context.lead:.0f} s ahead)"
        )
        late = self._policy.lateness(self._now(), start_time)
        if late > 0:
            self._warn(
                f"late {callsign}",
                f"plan {plan_id} for {callsign} finished {late:.0f} s of sim time after "
                "its start: re-planning from the aircraft's state now",
            )
            self._submit(callsign, REPLAN, f"plan {plan_id} finished late")
        return message

    def _plan_stands(self, callsign: str, outcome: JobOutcome, context: JobContext) -> None:
        """A re-check found the plan good under the new forecast: say so and mark the plan with
        it."""
        forecast_id = context.forecast_id
        with self._lock:
            flight = self._flights.get(callsign)
            message = flight.plan_message if flight is not None else None
            if message is not None:
                message.forecast_id = forecast_id
        if flight is None or message is None:
            return
        self.get_logger().info(
            f"plan {message.plan_id} of {callsign} still clear of forecast {forecast_id} "
            f"({outcome.message})"
        )
        if flight.published is message:
            self.plan_pub.publish(message)
            self._publish_collection()

    def _plan_message_of(
        self,
        plan: Plan,
        request: Request,
        start_time: float,
        solve_time: float,
        forecast_id: int,
        plan_id: int,
    ) -> TrajectoryPlan:
        return TrajectoryPlan(
            header=header(start_time, self.frame_id),
            callsign=request.callsign,
            plan_id=plan_id,
            forecast_id=forecast_id,
            goal=goal_point(request.goal),
            status=TrajectoryPlan.OK,
            status_message=plan.message,
            stale=False,
            mode_sequence=[int(q) for q in plan.mode_sequence],
            switch_times=[float(s) for s in plan.switch_times],
            final_time=float(plan.final_time),
            sample_times=[float(t) for t in plan.sample_times],
            positions=[Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in plan.positions],
            headings=[float(v) for v in plan.headings],
            airspeeds=[float(v) for v in plan.airspeeds],
            masses=[float(v) for v in plan.masses],
            cost=float(plan.cost),
            solve_time=float(solve_time),
        )

    def _failure(
        self,
        callsign: str,
        status: PlanStatus,
        reason: str,
        context: JobContext,
        solve_time: float = 0.0,
    ) -> TrajectoryPlan:
        """Publish the callsign's last valid plan again, stale, with the failure's status (an empty
        plan before any)."""
        self._counts["failures"] += status != PlanStatus.PREEMPTED
        self._counts["preempted"] += status == PlanStatus.PREEMPTED
        request = context.request
        with self._lock:
            flight = self._flights.get(callsign)
            last = flight.plan_message if flight is not None else None
            flown = flight.request_of_plan if flight is not None else None
        if last is not None:
            message = TrajectoryPlan()
            for name in message.get_fields_and_field_types():
                setattr(message, name, getattr(last, name))
        else:
            message = TrajectoryPlan(
                header=header(self._now(), self.frame_id),
                callsign=callsign,
                forecast_id=self._forecast_id,
                goal=goal_point(request.goal if request is not None else ()),
            )
        message.status, message.status_message, message.stale = (
            int(status),
            reason,
            last is not None,
        )
        message.solve_time = float(solve_time)
        if not self._policy.failure_applies(status, request, flown):
            # A goal that was replaced, or that failed for another target: the plan being flown is
            # unaffected.
            self.get_logger().info(f"goal for {callsign}: {status.name}: {reason}")
            return message
        with self._lock:
            flight = self._flight(callsign)
            flight.status, flight.published = (status, reason), message
            self._latest = callsign
        self.plan_pub.publish(message)
        self._publish_collection()
        kept = f"plan {last.plan_id} kept (stale)" if last is not None else "no plan yet"
        self._warn(f"failure {callsign}", f"{callsign}: {status.name}: {reason}; {kept}")
        return message

    def _publish(self, message: TrajectoryPlan, plan: Plan) -> None:
        self.plan_pub.publish(message)
        start = from_time(message.header.stamp)
        path = Path(header=message.header)
        for t, position, heading in zip(plan.sample_times, plan.positions, plan.headings):
            pose = Pose(
                position=Point(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                orientation=yaw_quaternion(float(heading)),
            )
            path.poses.append(
                PoseStamped(header=header(start + float(t), self.frame_id), pose=pose)
            )
        self.path_pub.publish(path)
        self._publish_collection()

    def _publish_collection(self) -> None:
        """Every callsign's current plan message on /trajectory/plans and its markers on
        /trajectory/markers."""
        with self._lock:
            entries = [
                (c, f.published, f.plan)
                for c, f in sorted(self._flights.items())
                if f.published is not None
            ]
        stamp = header(self._now(), self.frame_id)
        self.plans_pub.publish(TrajectoryPlanArray(header=stamp, plans=[m for _, m, _ in entries]))
        markers = [Marker(header=stamp, action=Marker.DELETEALL)]
        for k, (_, message, plan) in enumerate(entries):
            if plan is not None and message.positions:
                markers += plan_markers(message, plan, k * MARKER_IDS)
        self.markers_pub.publish(MarkerArray(markers=markers))

    def _now(self) -> float:
        """The node's clock (sim time under use_sim_time) [s]."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ guidance
    def _guide(self) -> None:
        if not bool(self.get_parameter("auto_command").value):
            return
        now = self._now()
        stamp = header(now, self.frame_id)
        kinds = {
            HEADING: AircraftCommand.HEADING,
            SPEED: AircraftCommand.SPEED,
            ALTITUDE: AircraftCommand.ALTITUDE,
        }
        with self._lock:
            flights = list(self._flights.values())
        for flight in flights:
            with self._lock:
                if flight.next_follower is not None and now >= flight.next_follower.start_time:
                    flight.follower, flight.next_follower = flight.next_follower, None
                follower, request = flight.follower, flight.request_of_plan
                ownship = self._ownships.get(flight.callsign)
            if follower is None or ownship is None or request is None:
                continue
            if (
                request.source == "auto"
                and not flight.resumed
                and now >= follower.end_time - GuidanceSettings().refresh
            ):
                # Near the route waypoint the plan ends at: back to the flight plan's route.
                self.commands_pub.publish(
                    AircraftCommand(
                        header=stamp,
                        callsign=flight.callsign,
                        command_type=AircraftCommand.RESUME_NAV,
                    )
                )
                flight.resumed = True
                self._counts["commands"] += 1
                continue
            if flight.resumed or now > follower.end_time + follower.settings.refresh:
                continue
            for instruction in follower.instructions(
                now, ownship.state.position, self.settings.vertical
            ):
                command = AircraftCommand(
                    header=stamp, callsign=flight.callsign, command_type=kinds[instruction.kind]
                )
                if instruction.kind == HEADING:
                    command.heading = instruction.value
                elif instruction.kind == SPEED:
                    command.airspeed = instruction.value
                else:
                    command.altitude = instruction.value
                self.commands_pub.publish(command)
                self._counts["commands"] += 1

    def _publish_diagnostics(self) -> None:
        with self._lock:
            flights = list(self._flights.values())
            latest = self._flights.get(self._latest) or (flights[0] if flights else None)
        status, reason = (
            latest.status if latest is not None else (PlanStatus.INVALID_INPUT, "no request yet")
        )
        message = latest.plan_message if latest is not None else None
        times = list(self._solve_times)
        queued, running = self.pool.counts()
        values = {
            "status": status.name,
            "status_message": reason,
            "plan_id": str(self._plan_id),
            "callsign": latest.callsign if latest is not None else "",
            "forecast_id": str(self._forecast_id),
            "stale": str(status != PlanStatus.OK).lower(),
            "mode_sequence": "".join(str(q) for q in message.mode_sequence) if message else "",
            "cost": f"{message.cost:.3f}" if message else "",
            "last_trigger": self._last_trigger,
            "solve_time_last": f"{times[-1]:.3f}" if times else "",
            "solve_time_max": f"{max(times):.3f}" if times else "",
            "aircraft_known": str(len(self._ownships)),
            "flights": str(len(flights)),
            "flights_planned": str(sum(f.plan is not None for f in flights)),
            "flights_failing": str(sum(f.status[0] != PlanStatus.OK for f in flights)),
            "jobs_queued": str(queued),
            "jobs_running": str(running),
            "workers": str(self.pool.size),
            "workers_ready": str(self.pool.ready).lower(),
            READY_KEY: str(self.pool.ready).lower(),
            **{k: str(v) for k, v in self._counts.items()},
            "auto_command": str(bool(self.get_parameter("auto_command").value)).lower(),
        }
        level = DiagnosticStatus.OK if status == PlanStatus.OK else DiagnosticStatus.WARN
        message = reason or status.name
        stamp = to_time(self._now())
        self.diagnostics_pub.publish(
            node_diagnostics(self, "atm_trajectory", level, message, values, stamp)
        )

    def destroy_node(self) -> None:
        self.pool.close()
        self._action.destroy()
        super().destroy_node()


def _feedback(goal_handle):
    """Publishes each Algorithm 2.1 pass as the goal's feedback."""

    def on_iteration(record: IterationRecord) -> None:
        goal_handle.publish_feedback(
            PlanTrajectory.Feedback(
                iteration=int(record.iteration),
                cost=float(record.cost),
                theta=float(record.theta) if record.theta is not None else math.nan,
                mode_sequence=[int(q) for q in record.modes],
            )
        )

    return on_iteration


_PLAN = ColorRGBA(r=0.2, g=0.8, b=1.0, a=0.9)
_STALE = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.7)
_OBSTACLE = ColorRGBA(r=1.0, g=0.5, b=0.0, a=0.8)
_SWITCH = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)


def plan_markers(message: TrajectoryPlan, plan: Plan, id_base: int = 0) -> list[Marker]:
    """One plan's path, its switch points with the mode entered, and the (inflated) cells it was
    planned around.

    Marker ids start at ``id_base`` in each namespace, so that several plans share one array.
    """
    stamp = message.header
    colour = _STALE if message.stale else _PLAN
    markers = [
        Marker(
            header=stamp,
            ns="plan",
            id=id_base,
            type=Marker.LINE_STRIP,
            action=Marker.ADD,
            pose=Pose(orientation=yaw_quaternion(0.0)),
            scale=Vector3(x=800.0),
            color=colour,
            points=list(message.positions),
        )
    ]
    for k, switch in enumerate([0.0, *plan.switch_times]):
        index = int(np.argmin(np.abs(plan.sample_times - switch)))
        p = plan.positions[index]
        point = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        mode = MODE_NAMES.get(plan.mode_sequence[k], str(plan.mode_sequence[k]))
        markers.append(
            Marker(
                header=stamp,
                ns="plan_switches",
                id=id_base + k,
                type=Marker.SPHERE,
                action=Marker.ADD,
                pose=Pose(position=point, orientation=yaw_quaternion(0.0)),
                scale=Vector3(x=3000.0, y=3000.0, z=3000.0),
                color=_SWITCH,
            )
        )
        markers.append(
            Marker(
                header=stamp,
                ns="plan_modes",
                id=id_base + k,
                type=Marker.TEXT_VIEW_FACING,
                action=Marker.ADD,
                pose=Pose(position=Point(x=point.x, y=point.y + 5000.0, z=point.z)),
                scale=Vector3(z=3000.0),
                color=_SWITCH,
                text=f"{message.callsign} {mode} from +{switch:.0f} s",
            )
        )
    angles = np.linspace(0.0, 2.0 * np.pi, 73)
    for k, obstacle in enumerate(plan.obstacles):
        shape = obstacle.shape_matrix[:2, :2]
        values, vectors = np.linalg.eigh(shape)
        axes = vectors * (1.0 / np.sqrt(values))
        ring = obstacle.center[:2, None] + axes @ np.stack([np.cos(angles), np.sin(angles)])
        markers.append(
            Marker(
                header=stamp,
                ns="plan_obstacles",
                id=id_base + k,
                type=Marker.LINE_STRIP,
                action=Marker.ADD,
                pose=Pose(orientation=yaw_quaternion(0.0)),
                scale=Vector3(x=500.0),
                color=_OBSTACLE,
                points=[
                    Point(x=float(x), y=float(y), z=float(obstacle.center[2])) for x, y in ring.T
                ],
            )
        )
    return markers


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_trajectory trajectory_planner``."""
    threadpool_limits(limits=1, user_api="blas")
    run_node(
        "trajectory_planner",
        TrajectoryPlannerNode,
        args,
        make_executor=lambda: MultiThreadedExecutor(num_threads=4),
    )


if __name__ == "__main__":
    main()
