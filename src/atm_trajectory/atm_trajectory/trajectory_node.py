"""ROS 2 node `trajectory_planner`: mode-insertion plans for one aircraft, re-planned as storms move.

Thin rclpy layer around :class:`planner.TrajectoryPlanner` (Algorithm 2.1 on the A320):

* inputs: ``/aircraft_states`` (the ownship, by callsign), ``/wind`` (latched; its
  polynomial at the plan's start time is the planner's wind) and ``/weather/forecast``
  (latched; every cell becomes an ellipse constraint inflated by its protected radius,
  frozen at the time the flight path meets it, see :mod:`forecast`);
* the action ``/trajectory/plan_trajectory`` (atm_msgs/action/PlanTrajectory) plans for a
  callsign and a goal with feedback per Algorithm 2.1 pass (iteration, cost, theta,
  sequence); a new goal preempts the running one, which ends aborted with status
  PREEMPTED; a cancel request stops it between stages. The parameters ``callsign`` and
  ``goal`` give a standing request that is planned as soon as the ownship is seen;
* the request being flown is re-planned warm (the previous plan's primal and dual
  solution) when a new forecast makes it infeasible (a forecast cell contains a point of
  the plan at that point's time) or clearly suboptimal (theta below
  ``-suboptimality_threshold``, or the cell that shaped it moved clear of the plan), and
  when the ownship is farther than ``off_plan_distance`` from it;
* every plan starts ``lead`` seconds ahead of the ownship's last state, from where the
  ownship will be by then (on the plan it is flying, or straight ahead): long enough for
  the solve to finish at the current sim rate;
* outputs: ``/trajectory/plan`` (atm_msgs/TrajectoryPlan, latched), ``/trajectory/path``
  (nav_msgs/Path, latched), ``/trajectory/markers`` (visualization_msgs/MarkerArray,
  latched) and ``/diagnostics``; with ``auto_command`` the plan is flown by heading, speed
  (and altitude) instructions on ``/aircraft_commands`` (:mod:`guidance`).

An unusable input (NaN state, unknown callsign, an invalid wind or forecast), an
infeasible problem or a solver failure gives the plan message a status and a reason and a
warning line; the last valid plan stays published, marked ``stale``, and keeps being flown.
"""

from __future__ import annotations

import math
import statistics
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import rclpy
from action_msgs.msg import GoalStatus
from atm_msgs.action import PlanTrajectory
from atm_msgs.msg import AircraftCommand, AircraftStateArray, TrajectoryPlan, WeatherForecast, WindField
from atm_common.conversions import forecast_from_message, from_time, header, to_time, wind_from_message
from atm_common.markers import yaw_quaternion
from atm_common.ros_common import COMMANDS, LATCHED, STREAM, ThrottledWarnings, parameter_descriptor
from atm_common.units import format_clock
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped, Vector3
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from threadpoolctl import threadpool_limits
from visualization_msgs.msg import Marker, MarkerArray

from .a320 import CONTROL_ALTITUDE, CONTROL_HEADING, CONTROL_SPEED
from .algorithm import IterationRecord
from .forecast import CellTrack, cell_tracks, clearance, encounter_obstacles
from .guidance import ALTITUDE, HEADING, SPEED, GuidanceSettings, PlanFollower
from .planner import AircraftState, Plan, PlannerSettings, PlanStatus, TrajectoryPlanner
from .wind import MAX_DEGREE, WindField as PlannerWind

MODE_NAMES = {CONTROL_SPEED: "speed", CONTROL_HEADING: "heading", CONTROL_ALTITUDE: "altitude"}
WARNING_PERIOD = 10.0           # wall seconds between repetitions of the same warning
COLD_SOLVE_ESTIMATE = 6.0       # wall seconds a cold plan may take (before one was measured)
WARM_SOLVE_ESTIMATE = 1.0       # wall seconds a warm re-plan may take (before one was measured)
FORECAST_WAIT = 10.0            # [s of sim time] a first plan waits for a forecast after the ownship appears
RATE_WINDOW = 1.0               # wall seconds of state messages that measure the sim rate before a first plan
MAX_LEAD = 900.0                # [s] of sim time: a plan never starts further ahead
CHECK_ROUNDS = 2                # re-optimisations when the moving cells meet the plan elsewhere
SLACK_FORM = 1.2                # the shaping cell counts as moved away when min q exceeds this (q = 1 on it)


@dataclass(frozen=True)
class Request:
    """What to plan: the ownship, the goal (east, north[, altitude]) [m], and solver options."""

    callsign: str
    goal: tuple[float, ...]
    initial_modes: tuple[int, ...] = ()
    max_iterations: int = 0


@dataclass
class Ownship:
    """The ownship's last state: the planner's AircraftState at ``stamp`` [s] and its ground velocity [m/s]."""

    state: AircraftState
    stamp: float
    ground_velocity: np.ndarray


@dataclass
class Job:
    """One planning job for the worker: an action goal (``goal_handle``) or a re-plan (``reason``)."""

    request: Request | None
    reason: str
    goal_handle: object | None = None
    stop: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    result: TrajectoryPlan | None = None
    preempted: bool = False


class TrajectoryPlannerNode(Node):
    """The trajectory planner node; see the module docstring for its interface."""

    def __init__(self, **kwargs) -> None:
        super().__init__("trajectory_planner", **kwargs)
        self.declare_parameter("callsign", "", parameter_descriptor(
            "Ownship planned for without an action goal; empty = plan only on action goals"))
        self.declare_parameter("goal", [0.0], parameter_descriptor(
            "Goal of the standing request: [east, north] or [east, north, altitude] ENU [m]"))
        self.declare_parameter("vertical", False, parameter_descriptor(
            "Plan with the 3D model (modes speed, heading, altitude) instead of the 2D one", read_only=True))
        self.declare_parameter("scheme", "euler", parameter_descriptor(
            "Stage-1 transcription: euler or hermite_simpson", read_only=True))
        self.declare_parameter("samples_per_mode", 40, parameter_descriptor(
            "N_s, transcription samples per mode", read_only=True, low=4, high=400, integer=True))
        self.declare_parameter("max_modes", 5, parameter_descriptor(
            "Largest number of modes in a plan (N-bar)", read_only=True, low=1, high=12, integer=True))
        self.declare_parameter("max_iterations", 6, parameter_descriptor(
            "Mode insertions per plan (Algorithm 2.1 passes) unless a goal says otherwise", read_only=True,
            low=0, high=20, integer=True))
        self.declare_parameter("auto_command", False, parameter_descriptor(
            "Fly the plan: heading, speed and altitude instructions on /aircraft_commands"))
        self.declare_parameter("replan_on_forecast", True, parameter_descriptor(
            "Re-check the plan on every new forecast and re-plan when it is infeasible or clearly suboptimal"))
        self.declare_parameter("suboptimality_threshold", 1.0, parameter_descriptor(
            "Re-plan when theta of the current plan under a new forecast is below minus this [cost units]",
            low=0.0, high=1e6))
        self.declare_parameter("lead_time", 30.0, parameter_descriptor(
            "Shortest time between the ownship's last state and the start of a plan [s of sim time]",
            low=0.0, high=MAX_LEAD))
        self.declare_parameter("uncertainty_margin", 1.0, parameter_descriptor(
            "Standard deviations of a cell centre's forecast wander added to its protected radius when planning "
            "(re-plans are triggered by the protected radius alone)", low=0.0, high=5.0))
        self.declare_parameter("solver_iterations", 300, parameter_descriptor(
            "IPOPT iteration limit per Stage-1 solve", read_only=True, low=10, high=10000, integer=True))
        self.declare_parameter("warm_up", True, parameter_descriptor(
            "Solve thesis case 1 once at start so that the solvers are built before the first request",
            read_only=True))
        self.declare_parameter("route_corridor", 100000.0, parameter_descriptor(
            "Forecast cells farther than this from the route are not obstacles [m]", low=0.0, high=1e7))
        self.declare_parameter("off_plan_distance", 10000.0, parameter_descriptor(
            "Re-plan when the ownship is farther than this from its plan [m]", low=100.0, high=1e6))
        self.declare_parameter("command_period", 5.0, parameter_descriptor(
            "Sim seconds between guidance updates when auto_command is on [s]", low=0.1, high=600.0))
        self.declare_parameter("frame_id", "map", parameter_descriptor(
            "ENU frame the states, wind and forecasts must be in (the plans are published in it)", read_only=True))

        scheme = str(self.get_parameter("scheme").value)
        if scheme not in ("euler", "hermite_simpson"):
            raise ValueError(f"scheme must be euler or hermite_simpson, not {scheme!r}")
        self.settings = PlannerSettings(
            vertical=bool(self.get_parameter("vertical").value), scheme=scheme,
            samples_per_mode=int(self.get_parameter("samples_per_mode").value),
            max_modes=int(self.get_parameter("max_modes").value),
            max_iterations=int(self.get_parameter("max_iterations").value),
            solver_iterations=int(self.get_parameter("solver_iterations").value))
        self.planner = TrajectoryPlanner(self.settings)
        self.frame_id = str(self.get_parameter("frame_id").value)

        self.plan_pub = self.create_publisher(TrajectoryPlan, "/trajectory/plan", LATCHED)
        self.path_pub = self.create_publisher(Path, "/trajectory/path", LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, "/trajectory/markers", LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM)
        self.commands_pub = self.create_publisher(AircraftCommand, "/aircraft_commands", COMMANDS)
        inputs = self._inputs = MutuallyExclusiveCallbackGroup()
        self.create_subscription(AircraftStateArray, "/aircraft_states", self._on_states, STREAM,
                                 callback_group=inputs)
        self.create_subscription(WindField, "/wind", self._on_wind, LATCHED, callback_group=inputs)
        self.create_subscription(WeatherForecast, "/weather/forecast", self._on_forecast, LATCHED,
                                 callback_group=inputs)
        self._action = ActionServer(self, PlanTrajectory, "/trajectory/plan_trajectory",
                                    execute_callback=self._execute, goal_callback=lambda goal: GoalResponse.ACCEPT,
                                    handle_accepted_callback=self._on_accepted,
                                    cancel_callback=lambda handle: CancelResponse.ACCEPT,
                                    callback_group=ReentrantCallbackGroup())

        # Inputs (callbacks) and the worker's queue, under _lock.
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._ownships: dict[str, Ownship] = {}
        self._wind = None                       # atm_common.wind.WindModel
        self._tracks: tuple[CellTrack, ...] = ()
        self._forecast_id = 0
        self._forecast_stamp = 0.0
        self._queue: deque[Job] = deque()
        self._running: Job | None = None
        self._stopping = False
        self._sim_rate: deque[tuple[float, float]] = deque(maxlen=200)     # (wall, sim) [s] of state messages
        # The plan being flown and what it was made for (worker writes, timer reads).
        self._request: Request | None = None
        self._request_of_plan: Request | None = None
        self._plan: Plan | None = None
        self._plan_start_time = 0.0
        self._plan_message: TrajectoryPlan | None = None
        self._follower: PlanFollower | None = None
        self._next_follower: PlanFollower | None = None
        self._plan_id = 0
        self._status = (PlanStatus.INVALID_INPUT, "waiting for the ownship")
        self._solve_times: deque[float] = deque(maxlen=100)
        self._solve_times_by_start = {True: deque(maxlen=20), False: deque(maxlen=20)}     # warm?: wall [s]
        self._first_seen: float | None = None
        self._counts = {"plans": 0, "replans": 0, "failures": 0, "checks": 0, "commands": 0, "preempted": 0,
                        "bad_inputs": 0}
        self._last_trigger = ""
        self._off_plan_since: float | None = None
        self._warn = ThrottledWarnings(self.get_logger(), WARNING_PERIOD)

        standing = self._standing_request()
        if standing is not None:
            self._request = standing
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._command_timer = self.create_timer(float(self.get_parameter("command_period").value), self._guide,
                                                callback_group=inputs)
        self.create_timer(1.0, self._publish_diagnostics, callback_group=inputs)
        self._worker = threading.Thread(target=self._work, name="trajectory_planner_worker", daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"{'3D' if self.settings.vertical else '2D'} A320 model, {scheme}, N_s {self.settings.samples_per_mode}; "
            + (f"standing request {standing.callsign} -> ({', '.join(f'{v / 1000:.0f}' for v in standing.goal)}) km"
               if standing else "no standing request (action goals only)")
            + f"; auto_command {'on' if self.get_parameter('auto_command').value else 'off'}")

    # ------------------------------------------------------------------ parameters
    def _standing_request(self, callsign: str | None = None, goal: list[float] | None = None) -> Request | None:
        callsign = str(self.get_parameter("callsign").value) if callsign is None else callsign
        goal = list(self.get_parameter("goal").value) if goal is None else goal
        if not callsign:
            return None
        if len(goal) not in (2, 3) or not all(math.isfinite(float(v)) for v in goal):
            self.get_logger().error(f"standing request for {callsign} ignored: goal {goal} is not [east, north] or "
                                    "[east, north, altitude] in metres")
            return None
        return Request(callsign=callsign, goal=tuple(float(v) for v in goal))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = {p.name: p.value for p in parameters}
        if "goal" in values:
            goal = list(values["goal"])
            if len(goal) not in (2, 3) or not all(isinstance(v, float) and math.isfinite(v) for v in goal):
                return SetParametersResult(successful=False, reason="goal must be 2 or 3 finite numbers [m]")
        if "callsign" in values and not isinstance(values["callsign"], str):
            return SetParametersResult(successful=False, reason="callsign must be a string")
        if "command_period" in values:
            self._command_timer.cancel()
            self.destroy_timer(self._command_timer)
            self._command_timer = self.create_timer(float(values["command_period"]), self._guide,
                                                    callback_group=self._inputs)
        if "callsign" in values or "goal" in values:
            callsign = values.get("callsign", self.get_parameter("callsign").value)
            goal = values.get("goal", self.get_parameter("goal").value)
            if callsign and len(list(goal)) in (2, 3):
                self._submit(Job(self._standing_request(callsign, list(goal)), "standing request changed"))
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ inputs
    def _in_frame(self, what: str, frame_id: str) -> bool:
        """Whether an input is in the node's frame; another frame is counted and warned about (throttled)."""
        if frame_id == self.frame_id:
            return True
        self._counts["bad_inputs"] += 1
        self._warn(f"frame {what}", f"{what} in frame '{frame_id[:64]}', expected '{self.frame_id}': ignored")
        return False

    def _on_states(self, message: AircraftStateArray) -> None:
        if not self._in_frame("aircraft states", message.header.frame_id):
            return
        stamp = from_time(message.header.stamp)
        ownships = {}
        for aircraft in message.aircraft:
            p, v = aircraft.position, aircraft.ground_velocity
            values = [p.x, p.y, p.z, aircraft.true_airspeed, aircraft.heading, aircraft.mass,
                      aircraft.flight_path_angle, v.x, v.y]
            if not all(math.isfinite(x) for x in values):
                self._counts["bad_inputs"] += 1
                self._warn("state", f"{aircraft.callsign}: non-finite state ignored")
                continue
            ownships[aircraft.callsign] = Ownship(
                AircraftState(np.array([p.x, p.y, p.z]), aircraft.true_airspeed, aircraft.heading, aircraft.mass,
                              aircraft.flight_path_angle if self.settings.vertical else 0.0),
                stamp, np.array([v.x, v.y]))
        with self._lock:
            self._ownships.update(ownships)
            self._sim_rate.append((time.monotonic(), stamp))
            request, plan_waiting = self._request, self._plan is None and self._running is None and not self._queue
        if request is not None and request.callsign in ownships:
            if self._first_seen is None:
                self._first_seen = stamp
            ready = self._sim_rate[-1][0] - self._sim_rate[0][0] >= RATE_WINDOW and \
                (self._forecast_id > 0 or stamp - self._first_seen >= FORECAST_WAIT)
            if plan_waiting and ready and self._status[0] == PlanStatus.INVALID_INPUT:
                self._submit(Job(request, f"{request.callsign} seen"))
            self._check_off_plan(ownships[request.callsign])

    def _on_wind(self, message: WindField) -> None:
        if not self._in_frame("wind", message.header.frame_id):
            return
        try:
            wind = wind_from_message(message)
            if wind.keyframes[0].degree > MAX_DEGREE:
                raise ValueError(f"polynomial degree {wind.keyframes[0].degree} above the planner's {MAX_DEGREE}")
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
            tracks = cell_tracks(times, snapshots, issue_time=from_time(message.header.stamp))
        except ValueError as error:
            self._counts["bad_inputs"] += 1
            self._warn("forecast", f"forecast {message.forecast_id} refused ({error}); keeping forecast "
                                   f"{self._forecast_id}")
            return
        with self._lock:
            self._tracks, self._forecast_id = tracks, int(message.forecast_id)
            self._forecast_stamp = from_time(message.header.stamp)
            request = self._request
        # Before the first plan the states callback starts planning (once the sim rate is known).
        if request is not None and self._plan is not None and bool(self.get_parameter("replan_on_forecast").value):
            self._submit(Job(None, f"forecast {message.forecast_id}"))

    def _check_off_plan(self, ownship: Ownship) -> None:
        follower = self._follower
        if follower is None or not bool(self.get_parameter("auto_command").value) \
                or not follower.start_time <= ownship.stamp <= follower.end_time:
            return
        track = follower.locate(ownship.state.position)
        if abs(track.cross_track) > float(self.get_parameter("off_plan_distance").value):
            if self._off_plan_since is None:
                self._off_plan_since = ownship.stamp
                self._submit(Job(None, f"{abs(track.cross_track) / 1000:.1f} km off plan"))
        else:
            self._off_plan_since = None

    # ------------------------------------------------------------------ action server
    def _on_accepted(self, goal_handle) -> None:
        with self._lock:
            for job in [self._running, *self._queue]:
                if job is not None and job.goal_handle is not None:
                    job.preempted = True
                    job.stop.set()
        goal_handle.execute()

    def _execute(self, goal_handle) -> PlanTrajectory.Result:
        goal = goal_handle.request
        request = Request(goal.callsign, (goal.goal.x, goal.goal.y, goal.goal.z) if self.settings.vertical
                          else (goal.goal.x, goal.goal.y), tuple(int(q) for q in goal.initial_mode_sequence),
                          int(goal.max_iterations))
        job = Job(request, f"action goal for {goal.callsign}", goal_handle=goal_handle)
        self._submit(job)
        while not job.done.wait(0.05):
            if goal_handle.is_cancel_requested:
                job.stop.set()
        result = PlanTrajectory.Result(plan=job.result if job.result is not None else TrajectoryPlan())
        if goal_handle.is_cancel_requested and job.result is not None and job.result.status == TrajectoryPlan.PREEMPTED:
            goal_handle.canceled()
        elif job.result is not None and job.result.status == TrajectoryPlan.OK and not job.result.stale:
            goal_handle.succeed()
        elif goal_handle.status in (GoalStatus.STATUS_EXECUTING, GoalStatus.STATUS_CANCELING):
            goal_handle.abort()
        return result

    # ------------------------------------------------------------------ worker
    def _submit(self, job: Job) -> None:
        with self._wake:
            if job.goal_handle is None and any(j.goal_handle is None for j in self._queue):
                self._queue = deque(j for j in self._queue if j.goal_handle is not None)   # coalesce re-plans
            self._queue.append(job)
            self._wake.notify()

    def _warm_up(self) -> None:
        """Build the solvers the first plans need by planning thesis case 1 (section 2.5) once."""
        from .cases import case_study

        case = case_study(1)
        started = time.perf_counter()
        plan = self.planner.plan(case.initial, case.goal, case.wind, case.obstacles,
                                 should_stop=lambda: self._stopping or bool(self._queue))
        self._solve_times_by_start[False].append(time.perf_counter() - started)
        self.get_logger().info(f"ready: solvers built on thesis case 1 in {time.perf_counter() - started:.1f} s "
                               f"(modes {''.join(str(q) for q in plan.mode_sequence) or '-'}, cost {plan.cost:.2f})")

    def _work(self) -> None:
        if bool(self.get_parameter("warm_up").value):
            try:
                self._warm_up()
            except Exception as error:  # noqa: BLE001 - a failed warm-up only costs time later
                self.get_logger().warning(f"warm-up failed: {type(error).__name__}: {error}")
        else:
            self.get_logger().info("ready")
        while True:
            with self._wake:
                self._wake.wait_for(lambda: self._queue or self._stopping)
                if self._stopping:
                    for job in self._queue:
                        job.done.set()
                    return
                # An action goal behind others preempts them.
                if any(j.goal_handle is not None for j in self._queue):
                    while self._queue[0].goal_handle is None:
                        self._queue.popleft()
                job = self._queue.popleft()
                self._running = job
            try:
                if job.preempted:
                    job.result = self._failure(PlanStatus.PREEMPTED, "preempted by a newer goal", job.request)
                else:
                    self._run(job)
            except Exception as error:  # noqa: BLE001 - the node must survive any one job
                if self._stopping or not rclpy.ok(context=self.context):
                    job.done.set()
                    return
                self.get_logger().error(f"planning failed: {type(error).__name__}: {error}")
                job.result = self._failure(PlanStatus.SOLVER_FAILED, f"{type(error).__name__}: {error}", job.request)
            finally:
                with self._wake:
                    self._running = None
                job.done.set()

    def _run(self, job: Job) -> None:
        self._last_trigger = job.reason
        if job.request is not None:             # a new request (action goal or parameters)
            if job.goal_handle is None:         # the standing request is what is flown; a goal once planned
                with self._lock:
                    self._request = job.request
            previous = self._plan if self._plan is not None and self._plan.ok \
                and self._same_target(job.request) else None
            job.result = self._plan_and_publish(job, job.request, previous, replan=previous is not None)
            return
        request = self._request
        if request is None:
            return
        if self._plan is None or not self._plan.ok or not self._same_target(request):
            job.result = self._plan_and_publish(job, request, None, replan=False)
            return
        reason = self._replan_reason(job.reason)
        if reason:
            self.get_logger().info(f"plan {self._plan_id}: {reason}: re-planning warm")
            job.result = self._plan_and_publish(job, request, self._plan, replan=True)

    def _same_target(self, request: Request) -> bool:
        made_for = self._request_of_plan
        return made_for is not None and made_for.callsign == request.callsign and made_for.goal == request.goal

    def _replan_reason(self, trigger: str) -> str:
        """Why the current plan should be replaced after ``trigger`` ('' = it stands)."""
        plan = self._plan
        if trigger.endswith("off plan") or trigger.endswith("finished late"):
            return trigger
        with self._lock:
            tracks, forecast_id = self._tracks, self._forecast_id
        self._counts["checks"] += 1
        times, positions = self._absolute_path(plan)
        check = clearance(tracks, times, positions)
        if not check.clear:
            return (f"forecast {forecast_id} puts cell {check.closest_cell} on it at "
                    f"{format_clock(check.first_violation)}")
        margin = float(self.get_parameter("uncertainty_margin").value)
        with_margin = clearance(tracks, times, positions, margin)
        if with_margin.smallest_form > SLACK_FORM and self._was_shaped_by_obstacle(plan):
            return (f"forecast {forecast_id} moved the cells that shaped it clear "
                    f"(min form {with_margin.smallest_form:.2f})")
        obstacles = encounter_obstacles(tracks, times, positions, float(self.get_parameter("route_corridor").value),
                                        margin)
        report = self.planner.check(plan, obstacles, compute_theta=True)
        threshold = float(self.get_parameter("suboptimality_threshold").value)
        if report.theta is not None and report.theta < -threshold:
            return f"theta {report.theta:.2f} under forecast {forecast_id}: a cheaper insertion exists"
        self.get_logger().info(f"plan {self._plan_id} still clear of forecast {forecast_id} "
                               f"(min form {check.smallest_form:.2f}, theta "
                               f"{report.theta if report.theta is not None else float('nan'):.3f})")
        with self._lock:
            message = self._plan_message
            if message is not None:
                message.forecast_id = forecast_id
        if message is not None and not message.stale:
            self.plan_pub.publish(message)
        return ""

    @staticmethod
    def _was_shaped_by_obstacle(plan: Plan) -> bool:
        """Whether an obstacle constraint was (nearly) active on the plan when it was made."""
        if not plan.obstacles or plan.dense_positions.size == 0:
            return False
        smallest = min(float(np.min(o.value(plan.dense_positions))) for o in plan.obstacles)
        return smallest < 1.05

    def _absolute_path(self, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
        """The current plan's dense trajectory on the sim clock: times (J+1,) [s], positions (J+1, 3) [m]."""
        return self._plan_start_time + plan.dense_times, plan.dense_positions

    # ------------------------------------------------------------------ planning
    def _lead(self, warm: bool) -> float:
        """Sim seconds a plan starts ahead of the last state: the expected solve time at the current sim rate."""
        with self._lock:
            recent = [(wall, sim) for wall, sim in self._sim_rate if wall >= self._sim_rate[-1][0] - 10.0] \
                if self._sim_rate else []
        rate = 1.0
        if len(recent) >= 2 and recent[-1][0] - recent[0][0] > 0.2:
            rate = max((recent[-1][1] - recent[0][1]) / (recent[-1][0] - recent[0][0]), 0.0)
        measured = self._solve_times_by_start[warm]
        expected = statistics.median(measured) if measured else (WARM_SOLVE_ESTIMATE if warm else COLD_SOLVE_ESTIMATE)
        return float(min(max(float(self.get_parameter("lead_time").value), 1.5 * rate * expected), MAX_LEAD))

    def _start_state(self, ownship: Ownship, lead: float) -> AircraftState:
        """Where the ownship will be ``lead`` seconds after its last state: on the plan it flies, or straight on."""
        start = ownship.stamp + lead
        follower = self._follower
        if follower is not None and follower.start_time <= start <= follower.end_time \
                and bool(self.get_parameter("auto_command").value):
            position, heading, airspeed = follower.state_at(start)
            return replace(ownship.state, position=position, heading=heading, airspeed=airspeed)
        position = ownship.state.position.copy()
        position[:2] += lead * ownship.ground_velocity
        return replace(ownship.state, position=position)

    def _plan_and_publish(self, job: Job, request: Request, previous: Plan | None, replan: bool) -> TrajectoryPlan:
        with self._lock:
            ownship = self._ownships.get(request.callsign)
            wind_model, tracks, forecast_id = self._wind, self._tracks, self._forecast_id
        goal = np.asarray(request.goal, dtype=float)
        if ownship is None:
            return self._failure(PlanStatus.INVALID_INPUT, f"no state of {request.callsign} received", request)
        if goal.size not in (2, 3) or not np.all(np.isfinite(goal)):
            return self._failure(PlanStatus.INVALID_INPUT, f"goal {tuple(request.goal)} is not 2 or 3 finite numbers",
                                 request)
        if any(q not in MODE_NAMES or (q == CONTROL_ALTITUDE and not self.settings.vertical)
               for q in request.initial_modes):
            return self._failure(PlanStatus.INVALID_INPUT, f"initial mode sequence {request.initial_modes} has "
                                                           f"modes this model lacks", request)
        lead = self._lead(warm=previous is not None)
        start_time = ownship.stamp + lead
        initial = self._start_state(ownship, lead)
        wind = PlannerWind.from_simulator(wind_model, start_time) if wind_model is not None else None
        corridor = float(self.get_parameter("route_corridor").value)
        margin = float(self.get_parameter("uncertainty_margin").value)
        # The straight route flown at the current ground speed meets the cells first.
        speed = max(float(np.hypot(*ownship.ground_velocity)), 50.0)
        distance = float(np.hypot(*(goal[:2] - initial.position[:2])))
        fraction = np.linspace(0.0, 1.0, 201)
        route = initial.position + fraction[:, None] * (np.append(goal[:2], initial.position[2]) - initial.position)
        route_times = start_time + fraction * distance / speed
        obstacles = encounter_obstacles(tracks, route_times, route, corridor, margin)
        settings = self.settings
        if request.max_iterations:
            settings = replace(settings, max_iterations=request.max_iterations)
        self.planner.settings = settings

        def on_iteration(record: IterationRecord) -> None:
            if job.goal_handle is not None:
                job.goal_handle.publish_feedback(PlanTrajectory.Feedback(
                    iteration=int(record.iteration), cost=float(record.cost),
                    theta=float(record.theta) if record.theta is not None else math.nan,
                    mode_sequence=[int(q) for q in record.modes]))

        elapsed = start_time - self._plan_start_time if previous is not None else 0.0
        started = time.perf_counter()
        plan = self.planner.plan(initial, goal, wind, obstacles, previous=previous,
                                 initial_modes=request.initial_modes or None, on_iteration=on_iteration,
                                 should_stop=job.stop.is_set, elapsed=max(elapsed, 0.0))
        if previous is not None and not plan.ok and not job.stop.is_set():
            self.get_logger().info(f"re-plan from plan {self._plan_id} failed ({plan.message}); planning cold")
            plan = self.planner.plan(initial, goal, wind, obstacles, initial_modes=request.initial_modes or None,
                                     on_iteration=on_iteration, should_stop=job.stop.is_set)
        for _ in range(CHECK_ROUNDS):
            if not plan.ok or job.stop.is_set():
                break
            times = start_time + plan.dense_times
            if clearance(tracks, times, plan.dense_positions, margin).clear:
                break
            obstacles = encounter_obstacles(tracks, times, plan.dense_positions, corridor, margin)
            plan = self.planner.plan(initial, goal, wind, obstacles, previous=plan, on_iteration=on_iteration,
                                     should_stop=job.stop.is_set)
        solve_time = time.perf_counter() - started
        self._solve_times_by_start[previous is not None].append(solve_time)
        self.planner.settings = self.settings
        if job.stop.is_set() and not plan.ok:
            plan = replace(plan, status=PlanStatus.PREEMPTED,
                           message="preempted by a newer goal" if job.preempted else "canceled")
        if plan.ok:
            times = start_time + plan.dense_times
            check = clearance(tracks, times, plan.dense_positions)
            if not check.clear:
                plan = replace(plan, status=PlanStatus.INFEASIBLE, message=(
                    f"no plan found that clears cell {check.closest_cell} of forecast {forecast_id} at its time"))
        if not plan.ok:
            self._solve_times.append(solve_time)
            return self._failure(plan.status, plan.message, request, solve_time)
        return self._publish_plan(plan, request, start_time, solve_time, forecast_id, replan, lead)

    # ------------------------------------------------------------------ outputs
    def _publish_plan(self, plan: Plan, request: Request, start_time: float, solve_time: float, forecast_id: int,
                      replan: bool, lead: float) -> TrajectoryPlan:
        self._plan_id += 1
        self._solve_times.append(solve_time)
        self._counts["replans" if replan else "plans"] += 1
        message = self._plan_message_of(plan, request, start_time, solve_time, forecast_id)
        follower = PlanFollower(start_time, plan.sample_times, plan.positions, plan.headings, plan.airspeeds,
                                GuidanceSettings())
        with self._lock:
            previous_follower = self._follower
            self._plan, self._request_of_plan, self._plan_message = plan, request, message
            self._request = request
            self._plan_start_time = start_time
            if previous_follower is not None and previous_follower.end_time > start_time:
                follower.adopt(previous_follower)
                self._next_follower = follower
            else:
                self._follower, self._next_follower = follower, None
        self._status = (PlanStatus.OK, "")
        self._publish(message, plan, stale=False)
        modes = "".join(str(q) for q in plan.mode_sequence)
        switches = ", ".join(format_clock(start_time + s) for s in plan.switch_times) or "none"
        self.get_logger().info(
            f"plan {self._plan_id} for {request.callsign} ({'re-plan' if replan else 'plan'}, {self._last_trigger}): "
            f"modes ({modes}), switches {switches}, cost {plan.cost:.2f}, arrives {format_clock(start_time + plan.final_time)}, "
            f"{len(plan.obstacles)} cell(s) of forecast {forecast_id}; solved in {solve_time:.2f} s "
            f"(starts {lead:.0f} s ahead)")
        late = self._now() - start_time
        if late > 0:
            self._warn("late", f"plan {self._plan_id} finished {late:.0f} s of sim time after its start: "
                               "re-planning from the ownship's state now")
            self._submit(Job(None, f"plan {self._plan_id} finished late"))
        return message

    def _plan_message_of(self, plan: Plan, request: Request, start_time: float, solve_time: float,
                         forecast_id: int) -> TrajectoryPlan:
        return TrajectoryPlan(
            header=header(start_time, self.frame_id), callsign=request.callsign, plan_id=self._plan_id,
            forecast_id=forecast_id, status=TrajectoryPlan.OK, status_message=plan.message, stale=False,
            mode_sequence=[int(q) for q in plan.mode_sequence], switch_times=[float(s) for s in plan.switch_times],
            final_time=float(plan.final_time), sample_times=[float(t) for t in plan.sample_times],
            positions=[Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in plan.positions],
            headings=[float(v) for v in plan.headings], airspeeds=[float(v) for v in plan.airspeeds],
            masses=[float(v) for v in plan.masses], cost=float(plan.cost), solve_time=float(solve_time))

    def _failure(self, status: PlanStatus, reason: str, request: Request | None,
                 solve_time: float = 0.0) -> TrajectoryPlan:
        """Publish the last valid plan again, stale, with the failure's status (an empty plan before any)."""
        self._counts["failures"] += status != PlanStatus.PREEMPTED
        self._counts["preempted"] += status == PlanStatus.PREEMPTED
        with self._lock:
            last = self._plan_message
        if last is not None:
            message = TrajectoryPlan()
            for name in message.get_fields_and_field_types():
                setattr(message, name, getattr(last, name))
        else:
            now = self._now()
            message = TrajectoryPlan(header=header(now, self.frame_id),
                                     callsign=request.callsign if request else "", forecast_id=self._forecast_id)
        message.status, message.status_message, message.stale = int(status), reason, last is not None
        message.solve_time = float(solve_time)
        flown = self._request_of_plan
        if status == PlanStatus.PREEMPTED or (flown is not None and request is not None
                                              and (flown.callsign, flown.goal) != (request.callsign, request.goal)):
            # A goal that was replaced, or that failed for another target: the plan being flown is unaffected.
            self.get_logger().info(f"goal for {request.callsign if request else '?'}: {status.name}: {reason}")
            return message
        self._status = (status, reason)
        self.plan_pub.publish(message)
        if last is not None and self._plan is not None:
            self.markers_pub.publish(plan_markers(message, self._plan, self.frame_id))
        kept = f"plan {last.plan_id} kept (stale)" if last is not None else "no plan yet"
        self._warn("failure", f"{status.name}: {reason}; {kept}")
        return message

    def _publish(self, message: TrajectoryPlan, plan: Plan, stale: bool) -> None:
        self.plan_pub.publish(message)
        start = from_time(message.header.stamp)
        path = Path(header=message.header)
        for t, position, heading in zip(plan.sample_times, plan.positions, plan.headings):
            pose = Pose(position=Point(x=float(position[0]), y=float(position[1]), z=float(position[2])),
                        orientation=yaw_quaternion(float(heading)))
            path.poses.append(PoseStamped(header=header(start + float(t), self.frame_id), pose=pose))
        self.path_pub.publish(path)
        self.markers_pub.publish(plan_markers(message, plan, self.frame_id))

    def _now(self) -> float:
        """The node's clock (sim time under use_sim_time) [s]."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ guidance
    def _guide(self) -> None:
        if not bool(self.get_parameter("auto_command").value):
            return
        now = self._now()
        with self._lock:
            if self._next_follower is not None and now >= self._next_follower.start_time:
                self._follower, self._next_follower = self._next_follower, None
            follower, request = self._follower, self._request_of_plan
            ownship = self._ownships.get(request.callsign) if request is not None else None
        if follower is None or ownship is None or now > follower.end_time + follower.settings.refresh:
            return
        kinds = {HEADING: AircraftCommand.HEADING, SPEED: AircraftCommand.SPEED, ALTITUDE: AircraftCommand.ALTITUDE}
        stamp = header(now, self.frame_id)
        for instruction in follower.instructions(now, ownship.state.position, self.settings.vertical):
            command = AircraftCommand(header=stamp, callsign=request.callsign, command_type=kinds[instruction.kind])
            if instruction.kind == HEADING:
                command.heading = instruction.value
            elif instruction.kind == SPEED:
                command.airspeed = instruction.value
            else:
                command.altitude = instruction.value
            self.commands_pub.publish(command)
            self._counts["commands"] += 1

    def _publish_diagnostics(self) -> None:
        status, reason = self._status
        times = list(self._solve_times)
        message = self._plan_message
        values = {"status": status.name, "status_message": reason, "plan_id": str(self._plan_id),
                  "callsign": self._request.callsign if self._request else "",
                  "forecast_id": str(self._forecast_id), "stale": str(status != PlanStatus.OK).lower(),
                  "mode_sequence": "".join(str(q) for q in message.mode_sequence) if message else "",
                  "cost": f"{message.cost:.3f}" if message else "", "last_trigger": self._last_trigger,
                  "solve_time_last": f"{times[-1]:.3f}" if times else "",
                  "solve_time_max": f"{max(times):.3f}" if times else "",
                  **{k: str(v) for k, v in self._counts.items()},
                  "auto_command": str(bool(self.get_parameter("auto_command").value)).lower()}
        level = DiagnosticStatus.OK if status == PlanStatus.OK else DiagnosticStatus.WARN
        now = self._now()
        self.diagnostics_pub.publish(DiagnosticArray(header=header(now, ""), status=[DiagnosticStatus(
            level=level, name="atm_trajectory: trajectory_planner", hardware_id="atm_trajectory",
            message=reason or status.name, values=[KeyValue(key=k, value=v) for k, v in values.items()])]))

    def destroy_node(self) -> None:
        with self._wake:
            self._stopping = True
            for job in [self._running, *self._queue]:
                if job is not None:
                    job.stop.set()
            self._wake.notify_all()
        if self._worker.is_alive():
            self._worker.join(timeout=30.0)
        self._action.destroy()
        super().destroy_node()


_PLAN = ColorRGBA(r=0.2, g=0.8, b=1.0, a=0.9)
_STALE = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.7)
_OBSTACLE = ColorRGBA(r=1.0, g=0.5, b=0.0, a=0.8)
_SWITCH = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)


def plan_markers(message: TrajectoryPlan, plan: Plan, frame_id: str) -> MarkerArray:
    """The plan's path, its switch points with the mode entered, and the (inflated) cells it was planned around."""
    stamp = message.header
    colour = _STALE if message.stale else _PLAN
    markers = [Marker(header=stamp, action=Marker.DELETEALL),
               Marker(header=stamp, ns="plan", id=0, type=Marker.LINE_STRIP, action=Marker.ADD,
                      pose=Pose(orientation=yaw_quaternion(0.0)), scale=Vector3(x=800.0), color=colour,
                      points=list(message.positions))]
    for k, switch in enumerate([0.0, *plan.switch_times]):
        index = int(np.argmin(np.abs(plan.sample_times - switch)))
        p = plan.positions[index]
        point = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        mode = MODE_NAMES.get(plan.mode_sequence[k], str(plan.mode_sequence[k]))
        markers.append(Marker(header=stamp, ns="plan_switches", id=k, type=Marker.SPHERE, action=Marker.ADD,
                              pose=Pose(position=point, orientation=yaw_quaternion(0.0)),
                              scale=Vector3(x=3000.0, y=3000.0, z=3000.0), color=_SWITCH))
        markers.append(Marker(header=stamp, ns="plan_modes", id=k, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
                              pose=Pose(position=Point(x=point.x, y=point.y + 5000.0, z=point.z)),
                              scale=Vector3(z=3000.0), color=_SWITCH,
                              text=f"{message.callsign} {mode} from +{switch:.0f} s"))
    angles = np.linspace(0.0, 2.0 * np.pi, 73)
    for k, obstacle in enumerate(plan.obstacles):
        shape = obstacle.shape_matrix[:2, :2]
        values, vectors = np.linalg.eigh(shape)
        axes = vectors * (1.0 / np.sqrt(values))
        ring = obstacle.center[:2, None] + axes @ np.stack([np.cos(angles), np.sin(angles)])
        markers.append(Marker(header=stamp, ns="plan_obstacles", id=k, type=Marker.LINE_STRIP, action=Marker.ADD,
                              pose=Pose(orientation=yaw_quaternion(0.0)), scale=Vector3(x=500.0), color=_OBSTACLE,
                              points=[Point(x=float(x), y=float(y), z=float(obstacle.center[2]))
                                      for x, y in ring.T]))
    return MarkerArray(markers=markers)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_trajectory trajectory_planner``."""
    threadpool_limits(limits=1, user_api="blas")
    rclpy.init(args=args)
    node = None
    executor = MultiThreadedExecutor(num_threads=4)
    try:
        node = TrajectoryPlannerNode()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        if node is not None:
            raise
        rclpy.logging.get_logger("trajectory_planner").fatal(f"cannot start: {error}")
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
