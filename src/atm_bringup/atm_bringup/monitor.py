"""What the demo watches: a live picture of the graph and the summary of a run.

:class:`GraphSummary` is pure Python: it takes the graph's messages (aircraft states,
conflict advisories, trajectory plans, runway schedules) and keeps what a person asks of a
run - how close en-route aircraft came, which conflicts were detected and whether they were
resolved, the re-plans and their solve times, arrival delays and holds. :class:`Monitor` is
the thin rclpy node that feeds it.

Separation: two en-route aircraft within ``vertical_separation`` of each other in altitude
are separated when their horizontal distance is at least ``separation`` (the conflict
table's protected radius Rc: 5 nmi for the en-route probe, 5 km at the thesis's radius). A
conflict is *detected* when reach_avoid gives the pair a resolution advisory (alert level
RESOLUTION_ADVISORY: the own navigation's collision probability rose above the node's
``alert_threshold`` and it was vectored) or an advisory's probability exceeds
``alert_threshold``; it is *resolved* when the pair keeps its separation from then on.
Pairs that only reached a traffic advisory are counted apart.
Arrival delay is the flown landing time minus the nominal one (the unconstrained time the
runway schedule reports for that aircraft).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np

from atm_common.units import format_clock

# AircraftState CONTROL_SPEED, CONTROL_HEADING, CONTROL_ALTITUDE, LATERAL_NAVIGATION
EN_ROUTE_MODES = (1, 2, 3, 7)
HOLDING, LANDED = 4, 6
TRAFFIC_ADVISORY, RESOLUTION_ADVISORY = 1, 2  # ConflictAdvisory alert levels


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def clock(value: float | None) -> str:
    """Sim time [s since midnight] -> "HH:MM:SS" ("--:--:--" when unknown)."""
    if value is None or not math.isfinite(value):
        return "--:--:--"
    return format_clock(round(value) % 86400)


@dataclass
class PairRecord:
    """One en-route pair: closest approach [m] and when [s]; detection time and peak
    probability."""

    closest: float = math.inf
    closest_time: float = math.nan
    detected_at: float | None = None
    traffic_at: float | None = None
    peak_probability: float = 0.0
    lost_after_detection: bool = False


@dataclass
class GraphSummary:
    """The summary of a run, built from the graph's messages (see the module doc).

    Attributes:
        separation: Rc [m].
        vertical_separation: pairs closer than this in altitude are checked [m].
        alert_threshold: reach_avoid's alert_threshold: a probability above it counts as a detected
            conflict.
    """

    separation: float = 5.0 * 1852.0
    vertical_separation: float = 300.0
    alert_threshold: float = 0.15
    sim_time: float | None = None
    first_time: float | None = None
    aircraft_now: int = 0
    arrivals_now: int = 0
    pairs: dict[tuple[str, str], PairRecord] = field(default_factory=dict)
    active_conflicts: dict[tuple[str, str], float] = field(default_factory=dict)
    # id -> (solve s, modes, cost)
    plans: dict[int, tuple[float, str, float]] = field(default_factory=dict)
    plan_failures: int = 0
    last_plan_status: str = ""
    configuration: str = ""
    next_configuration: str = ""
    switch_time: float | None = None
    switch_window: tuple[float, float] | None = None
    # (sim time, configuration now in use)
    switches: list[tuple[float, str]] = field(default_factory=list)
    nominal_landing: dict[str, float] = field(default_factory=dict)
    # callsign -> (time, runway)
    landed: dict[str, tuple[float, str]] = field(default_factory=dict)
    holds: dict[str, int] = field(default_factory=dict)
    _holding: set[str] = field(default_factory=set)
    _last_failure: tuple[int, str] = (0, "")
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    # ------------------------------------------------------------------ inputs
    def on_states(self, message) -> None:
        stamp = seconds(message.header.stamp)
        with self.lock:
            self.sim_time = stamp
            self.first_time = stamp if self.first_time is None else self.first_time
            en_route = [
                a for a in message.aircraft if a.flight_mode in EN_ROUTE_MODES and not a.edge_to
            ]
            self.aircraft_now = len(message.aircraft)
            self.arrivals_now = sum(
                1 for a in message.aircraft if a.edge_to or a.flight_mode in (HOLDING, 5)
            )
            for aircraft in message.aircraft:
                if aircraft.flight_mode == LANDED and aircraft.callsign not in self.landed:
                    self.landed[aircraft.callsign] = (stamp, aircraft.runway)
                if aircraft.flight_mode == HOLDING and aircraft.callsign not in self._holding:
                    self._holding.add(aircraft.callsign)
                    self.holds[aircraft.callsign] = self.holds.get(aircraft.callsign, 0) + 1
                elif aircraft.flight_mode != HOLDING:
                    self._holding.discard(aircraft.callsign)
            if len(en_route) < 2:
                return
            names = [a.callsign for a in en_route]
            xyz = np.array([[a.position.x, a.position.y, a.position.z] for a in en_route])
            if not np.all(np.isfinite(xyz)):
                return
            horizontal = np.hypot(
                xyz[:, None, 0] - xyz[None, :, 0], xyz[:, None, 1] - xyz[None, :, 1]
            )
            level = np.abs(xyz[:, None, 2] - xyz[None, :, 2]) < self.vertical_separation
            for i, j in zip(*np.nonzero(np.triu(level, 1))):
                key = tuple(sorted((names[i], names[j])))
                record = self.pairs.setdefault(key, PairRecord())
                if horizontal[i, j] < record.closest:
                    record.closest, record.closest_time = float(horizontal[i, j]), stamp
                if record.detected_at is not None and horizontal[i, j] < self.separation:
                    record.lost_after_detection = True

    def on_advisories(self, message) -> None:
        stamp = seconds(message.header.stamp)
        with self.lock:
            active: dict[tuple[str, str], float] = {}
            for advisory in message.advisories:
                if advisory.status != 0:
                    continue
                first, second = sorted((advisory.ownship, advisory.intruder))
                key = (first, second)
                probability = float(advisory.collision_probability)
                if (
                    advisory.alert_level == RESOLUTION_ADVISORY
                    or probability > self.alert_threshold
                ):
                    active[key] = max(active.get(key, 0.0), probability)
                    record = self.pairs.setdefault(key, PairRecord())
                    if record.detected_at is None:
                        record.detected_at = stamp
                    record.peak_probability = max(record.peak_probability, probability)
                elif advisory.alert_level == TRAFFIC_ADVISORY:
                    record = self.pairs.setdefault(key, PairRecord())
                    if record.traffic_at is None:
                        record.traffic_at = stamp
            self.active_conflicts = active

    def on_plan(self, message) -> None:
        with self.lock:
            if message.status == 0 and not message.stale and message.plan_id > 0:
                self.plans[int(message.plan_id)] = (
                    float(message.solve_time),
                    "".join(str(q) for q in message.mode_sequence),
                    float(message.cost),
                )
            elif (message.stale or message.status != 0) and (
                message.status,
                message.status_message,
            ) != self._last_failure:
                self.plan_failures += 1
                self._last_failure = (message.status, message.status_message)
            self.last_plan_status = message.status_message if message.status else ""

    def on_schedule(self, message) -> None:
        with self.lock:
            configuration = "/".join(message.current_configuration)
            if self.configuration and configuration and configuration != self.configuration:
                self.switches.append((seconds(message.header.stamp), configuration))
            self.configuration = configuration
            self.next_configuration = "/".join(message.next_configuration)
            self.switch_time = seconds(message.switch_time) if message.next_configuration else None
            self.switch_window = (
                (seconds(message.switch_window_start), seconds(message.switch_window_end))
                if message.next_configuration
                else None
            )
            for arrival in message.arrivals:
                self.nominal_landing[arrival.callsign] = seconds(arrival.nominal_landing_time)

    # ------------------------------------------------------------------ outputs
    def progress_line(self) -> str:
        with self.lock:
            conflicts = (
                ", ".join(
                    f"{a}/{b} {p:.2f}"
                    for (a, b), p in sorted(
                        self.active_conflicts.items(), key=lambda item: -item[1]
                    )[:3]
                )
                or "none"
            )
            last = self.plans[max(self.plans)] if self.plans else None
            plans = f"{len(self.plans)}" + (
                f" (last {last[0]:.1f} s, modes {last[1]})" if last else ""
            )
            runway = self.configuration or "-"
            if self.next_configuration:
                runway += f" -> {self.next_configuration} at {clock(self.switch_time)[:5]}"
            return (
                f"{clock(self.sim_time)} | {self.aircraft_now} aircraft ({self.arrivals_now} "
                "arrivals) | "
                f"conflicts: {conflicts} | plans {plans} | runway {runway} | landed "
                f"{len(self.landed)}"
            )

    def summary(self) -> dict:
        """The run's figures as a JSON-ready dict."""
        with self.lock:
            detected = {k: r for k, r in self.pairs.items() if r.detected_at is not None}
            closest_key = (
                min(self.pairs, key=lambda k: self.pairs[k].closest) if self.pairs else None
            )
            delays = {
                c: t - self.nominal_landing[c]
                for c, (t, _) in self.landed.items()
                if c in self.nominal_landing
            }
            solve_times = [v[0] for v in self.plans.values()]
            return {
                "sim_start": clock(self.first_time),
                "sim_end": clock(self.sim_time),
                "separation_km": round(self.separation / 1000.0, 3),
                "conflicts_detected": len(detected),
                "conflicts_resolved": sum(
                    1 for r in detected.values() if not r.lost_after_detection
                ),
                "traffic_advisories_only": sum(
                    1
                    for r in self.pairs.values()
                    if r.traffic_at is not None and r.detected_at is None
                ),
                "conflicts": {
                    f"{a}/{b}": {
                        "detected": clock(r.detected_at),
                        "peak_probability": round(r.peak_probability, 4),
                        "closest_km": round(r.closest / 1000.0, 3),
                        "lost_separation_after_detection": r.lost_after_detection,
                    }
                    for (a, b), r in sorted(detected.items())
                },
                "min_separation_km": round(self.pairs[closest_key].closest / 1000.0, 3)
                if closest_key
                else None,
                "min_separation_pair": "/".join(closest_key) if closest_key else None,
                "min_separation_time": clock(self.pairs[closest_key].closest_time)
                if closest_key
                else None,
                "pairs_below_separation": sorted(
                    "/".join(k) for k, r in self.pairs.items() if r.closest < self.separation
                ),
                "plans": len(self.plans),
                "plan_failures_or_stale": self.plan_failures,
                "plan_solve_times_s": [round(t, 3) for t in solve_times],
                "plan_modes": [self.plans[k][1] for k in sorted(self.plans)],
                "runway_configuration": self.configuration,
                "runway_next": self.next_configuration,
                "runway_switch": clock(self.switch_time) if self.switch_time else None,
                "runway_switches": [f"{clock(t)} {c}" for t, c in self.switches],
                "landed": len(self.landed),
                "total_arrival_delay_s": round(sum(delays.values()), 1),
                "mean_arrival_delay_s": round(sum(delays.values()) / len(delays), 1)
                if delays
                else None,
                "arrival_delay_s": {c: round(d, 1) for c, d in sorted(delays.items())},
                "holds": sum(self.holds.values()),
                "aircraft_holding": len(self.holds),
            }


def summary_text(figures: dict) -> list[str]:
    """The summary as lines for the terminal."""
    lines = [
        f"sim time {figures['sim_start']} - {figures['sim_end']}",
        f"conflicts detected {figures['conflicts_detected']}, resolved "
        f"{figures['conflicts_resolved']} "
        f"(kept {figures['separation_km']:.2f} km from detection on); pairs with only a traffic "
        "advisory "
        f"{figures['traffic_advisories_only']}",
    ]
    for pair, record in figures["conflicts"].items():
        lines.append(
            f"  {pair}: detected {record['detected']}, peak probability "
            f"{record['peak_probability']:.3f}, "
            f"closest {record['closest_km']:.2f} km"
        )
    if figures["min_separation_km"] is not None:
        lines.append(
            f"minimum separation {figures['min_separation_km']:.2f} km "
            f"({figures['min_separation_pair']} "
            f"at {figures['min_separation_time']}); pairs below {figures['separation_km']:.2f} "
            "km: "
            f"{', '.join(figures['pairs_below_separation']) or 'none'}"
        )
    times = figures["plan_solve_times_s"]
    lines.append(
        f"trajectory plans {figures['plans']} (modes {', '.join(figures['plan_modes']) or '-'}), "
        "solve times "
        + (f"{min(times):.2f}-{max(times):.2f} s" if times else "-")
        + f"; failed or stale {figures['plan_failures_or_stale']}"
    )
    lines.append(
        f"runway {figures['runway_configuration'] or '-'}"
        + (
            f" -> {figures['runway_next']} at {figures['runway_switch']}"
            if figures["runway_next"]
            else ""
        )
        + (
            f"; switched: {', '.join(figures['runway_switches'])}"
            if figures["runway_switches"]
            else ""
        )
    )
    mean = figures["mean_arrival_delay_s"]
    lines.append(
        f"landed {figures['landed']}, total arrival delay {figures['total_arrival_delay_s']:.0f} s"
        + (f" (mean {mean:.0f} s per aircraft)" if mean is not None else "")
        + f", holds {figures['holds']} by {figures['aircraft_holding']} aircraft"
    )
    return lines


class Monitor:
    """An rclpy node on its own context and thread feeding a :class:`GraphSummary`."""

    def __init__(self, summary: GraphSummary) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from atm_msgs.msg import (
            AircraftStateArray,
            ConflictAdvisoryArray,
            RunwaySchedule,
            TrajectoryPlan,
        )

        from .readiness import ReadinessWatch

        latched = QoSProfile(
            depth=10,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        stream = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.summary = summary
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("demo_monitor", context=self.context)
        self.node.create_subscription(
            AircraftStateArray, "aircraft_states", summary.on_states, stream
        )
        self.node.create_subscription(
            ConflictAdvisoryArray, "conflict_advisories", summary.on_advisories, latched
        )
        self.node.create_subscription(TrajectoryPlan, "trajectory/plan", summary.on_plan, latched)
        self.node.create_subscription(
            RunwaySchedule, "runway/schedule", summary.on_schedule, latched
        )
        self.readiness = ReadinessWatch()
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self.readiness.on_diagnostics, stream
        )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="demo_monitor", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - the context was shut down while spinning
                break

    def release(self, node_name: str, timeout: float = 30.0) -> bool:
        """Set the parameter ``hold`` of node ``node_name`` false (the traffic source starts or
        resumes); True when the node accepted it within ``timeout`` [s of wall time]."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters, f"{node_name}/set_parameters")
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return False
            request = SetParameters.Request(
                parameters=[Parameter("hold", Parameter.Type.BOOL, False).to_parameter_msg()]
            )
            done = threading.Event()
            future = client.call_async(request)
            future.add_done_callback(lambda _: done.set())
            if not done.wait(timeout):
                return False
            response = future.result()
            return bool(response is not None and all(r.successful for r in response.results))
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        import rclpy

        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)
