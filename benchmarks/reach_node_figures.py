#!/usr/bin/env python3
"""Figures of the reach-avoid node: query round trip through ROS and the pair tick inside the node.

Used by bench_reach.py; runs inside the workspace environment (rclpy, atm_msgs). Run alone,
it measures the node on a conflict-probe table file (and optionally a game table) and
prints the figures as JSON:

    scripts/with_env.sh python benchmarks/reach_node_figures.py /path/to/probe.atmr
    scripts/with_env.sh python benchmarks/reach_node_figures.py probe.atmr --game-table
        conflict.atmr --query-table game
    scripts/with_env.sh python benchmarks/reach_node_figures.py probe.atmr --queries 100 --aircraft
        20 --no-rebuild  # smoke

The queries go to table ``conflict`` (the probe: a pair's probability and the value of
every heading change, at random relative states and speeds inside the table's) or to
table ``game`` (the thesis's Model 1: one policy lookup at random relative states).

Every round trip is a service call from this process to another one (the node, or the
echo server below) through DDS: ``call_async`` to the completed future, which this process
waits for in ``spin_until_future_complete`` of the node's own kind of executor, timed with
``perf_counter``. Node and echo queries alternate one by one, so that both see the same
load from the rest of the machine; each phase's ``cpu`` says how much of the two CPUs the
node (with its table-build child), the echo server, this process and all other processes
(``other_share``) took meanwhile.
"""

from __future__ import annotations

import math
import os
import pathlib
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import REPO_ROOT, busy_cpu_seconds, load_average, own_cpu_seconds, stop_process_group  # noqa: E402

ECHO_SERVICE = "/bench/echo_policy"
TICK_PERIOD_S = 0.2  # the node's tick period during the measurement (5x its default rate)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def _make_executor():
    """The executor the node itself runs on (EventsExecutor where rclpy has it)."""
    from atm_reach.reach_node import make_executor

    return make_executor()


def echo_server() -> None:
    """A QueryPolicy service answering every request with a fixed OK: the floor of a round trip.

    Same executor, spin loop and GIL switch interval as the reach-avoid node, no work.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node

    from atm_msgs.srv import QueryPolicy
    from atm_reach.reach_node import GIL_SWITCH_INTERVAL_S

    def answer(
        request: QueryPolicy.Request, response: QueryPolicy.Response
    ) -> QueryPolicy.Response:
        response.status = QueryPolicy.Response.OK
        response.in_domain = True
        response.probability = 0.0
        return response

    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    rclpy.init()
    node = Node("bench_echo_policy")
    node.create_service(QueryPolicy, ECHO_SERVICE, answer)
    executor = _make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


def _stat_fields(pid: int) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (field 3 onwards), or None."""
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _process_cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its children, all their threads [s]
    (/proc/<pid>/stat).

    The children are those still running (the node's table build) plus those ended and
    reaped (counted in the parent's cutime and cstime), so a build that starts or ends
    within a phase is counted once, as the node's.
    """
    fields = _stat_fields(pid)
    if fields is None:
        return math.nan
    ticks = sum(int(value) for value in fields[11:15])
    for entry in pathlib.Path("/proc").iterdir():
        if entry.name.isdigit() and entry.name != str(pid):
            child = _stat_fields(int(entry.name))
            if child is not None and child[1] == str(pid):
                ticks += sum(int(value) for value in child[11:15])
    return ticks / os.sysconf("SC_CLK_TCK")


class _LoadMeter:
    """CPU taken by the node, the echo server, this process and everything else during a phase."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self._start = self._sample()

    def _sample(self) -> dict[str, float]:
        sample = {name: _process_cpu_seconds(pid) for name, pid in self.pids.items()}
        sample.update(
            wall=time.perf_counter(), busy=busy_cpu_seconds() or math.nan, client=own_cpu_seconds()
        )
        return sample

    def report(self) -> dict[str, Any]:
        end = self._sample()
        used = {name: end[name] - self._start[name] for name in end}
        wall = used.pop("wall")
        busy = used.pop("busy")
        ours = sum(used.values())
        report = {f"{name}_cpu_s": round(value, 3) for name, value in used.items()}
        report.update(
            wall_s=round(wall, 3),
            other_cpu_s=round(max(busy - ours, 0.0), 3),
            other_share=round(max(busy - ours, 0.0) / (wall * (os.cpu_count() or 1)), 3),
            load_average=load_average(),
        )
        return report


def _summary(round_trips: list[float]) -> dict[str, float]:
    return {
        "p50_ms": round(_percentile(round_trips, 50), 3),
        "p90_ms": round(_percentile(round_trips, 90), 3),
        "p99_ms": round(_percentile(round_trips, 99), 3),
        "max_ms": round(max(round_trips), 3),
    }


def _forecast(forecast_id: int):
    """A one-cell forecast inside the node's default weather box (7 snapshots, 5 min apart)."""
    from atm_common.conversions import weather_forecast
    from atm_common.weather import StormCell, ellipse_shape_matrix

    cell = StormCell(
        cell_id=1,
        center=np.array([-560e3, -200e3]),
        altitude=11000.0,
        shape_matrix=ellipse_shape_matrix((20e3, 7e3), 0.0),
        drift=np.array([0.0, 5.0]),
        diffusion=np.eye(2) * 1e6 / 60.0,
        rotation_bound=math.pi / 6,
        protected_radius=8e3,
    )
    times = 72000.0 + 300.0 * np.arange(7)
    snapshots = [
        [StormCell(**{**cell.__dict__, "center": cell.center + cell.drift * (t - times[0])})]
        for t in times
    ]
    return weather_forecast(times, snapshots, times[0], forecast_id, 300.0, "map")


def measure(
    table: pathlib.Path,
    queries: int = 2000,
    aircraft: int = 100,
    seed: int = 1,
    log: pathlib.Path | None = None,
    rebuild: bool = True,
    game_table: pathlib.Path | None = None,
    query_table: str = "conflict",
) -> dict[str, Any]:
    """Start the node on ``table`` and an echo server; time ``queries`` round trips to each, idle
    and under load.

    Args:
        table: the conflict-probe table file (the node's ``conflict_table``).
        game_table: a thesis game table served as table ``game`` (the node's ``game_table``).
        query_table: ``conflict`` (the probe) or ``game`` (needs ``game_table``).

    Phases, in this order: ``idle`` (no aircraft: the node only answers), then ``loaded``:
    ``aircraft`` aircraft at the middle of the probe's speeds (on their lateral navigation,
    no flight plans: each keeps its heading) at random positions in a 60 km x 60 km box at
    one altitude, re-published every tick period between two queries, with
    ``pair_range`` large enough that each tick (every 0.2 s) evaluates every one of the
    n (n - 1) ordered pairs -- the node decodes the states, ticks and publishes while it
    answers. With ``rebuild``, a third phase ``rebuilding``: the same load from the moment a
    forecast is published until the node reports the weather table (201 x 101 x 40) built
    from it served, so that every query of the phase meets the build. The
    headline ``query_p50_ms``/``query_p99_ms`` are the loaded phase's; the tick time is the
    node's own measurement (diagnostics ``tick_ms``).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Point
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from atm_msgs.msg import AircraftState, AircraftStateArray, WeatherForecast
    from atm_msgs.srv import QueryPolicy
    from atm_reach.models.probe import ProbeParameters
    from atm_reach.tables import TableError, load_table

    executable = REPO_ROOT / "install" / "lib" / "atm_reach" / "reach_avoid"
    if not executable.exists():
        return {"available": False, "reason": f"{executable} not built"}
    if query_table not in ("conflict", "game") or (query_table == "game" and game_table is None):
        return {
            "available": False,
            "reason": f"query table {query_table!r} needs a game table file",
        }
    try:
        probe = ProbeParameters.from_dict(dict(load_table(table).parameters))
    except (TableError, TypeError, ValueError) as error:
        return {
            "available": False,
            "reason": f"{table} is not a usable conflict-probe table: {error}",
        }
    low_speed, high_speed = probe.speed_range
    arguments = [
        "-p",
        f"conflict_table:={table}",
        "-p",
        f"weather_rebuild:={str(rebuild).lower()}",
        "-p",
        f"tick_period:={TICK_PERIOD_S}",
        "-p",
        "pair_range:=500000.0",
        "-p",
        "max_pairs:=1000000",  # every ordered pair, above the default bound of 4,000
    ]
    if game_table is not None:
        arguments += ["-p", f"game_table:={game_table}"]
    output = open(log or "/dev/null", "w")
    process = subprocess.Popen(
        [str(executable), "--ros-args", *arguments],
        stdout=output,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    echo = subprocess.Popen(
        [sys.executable, str(pathlib.Path(__file__).resolve()), "--echo-server"],
        stdout=output,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    rclpy.init()
    node = Node("bench_reach_node")
    executor = _make_executor()
    executor.add_node(node)
    # the node's reports, with their stamps [s] as "stamp_s"
    diagnostics: list[dict[str, Any]] = []
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda array: diagnostics.extend(
            dict(
                {kv.key: kv.value for kv in status.values},
                stamp_s=array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec,
            )
            for status in array.status
            if status.name == "atm_reach: reach_avoid"
        ),
        10,
    )
    client = node.create_client(QueryPolicy, "/reach/query_policy")
    echo_client = node.create_client(QueryPolicy, ECHO_SERVICE)
    publisher = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    forecasts = node.create_publisher(
        WeatherForecast,
        "/weather/forecast",
        QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        ),
    )
    rng = np.random.default_rng(seed)

    def round_trip(service, request) -> float | None:
        started = time.perf_counter()
        future = service.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=5.0)
        elapsed = (time.perf_counter() - started) * 1e3
        if not future.done() or future.result().status not in (
            QueryPolicy.Response.OK,
            QueryPolicy.Response.OUT_OF_DOMAIN,
        ):
            return None
        return elapsed

    def phase(
        count: int,
        between: Callable[[], None] | None = None,
        until: Callable[[], bool] | None = None,
    ) -> tuple[list[float], list[float]] | None:
        """``count`` node queries at random relative states, each followed by one echo query.

        With ``until``, the queries go on beyond ``count`` until it holds (at most 120 s).
        """
        node_trips, echo_trips = [], []
        deadline = time.monotonic() + 120.0
        while len(node_trips) < count or (
            until is not None and not until() and time.monotonic() < deadline
        ):
            if between is not None:
                between()
            # the thesis grid: 7 km behind to 20 km ahead, 10 km either side
            if query_table == "game":
                request = QueryPolicy.Request(
                    table="game",
                    relative_x=float(rng.uniform(-7e3, 20e3)),
                    relative_y=float(rng.uniform(-10e3, 10e3)),
                    relative_heading=float(rng.uniform(0, 2 * math.pi)),
                )
            # pairs up to 100 km ahead, 30 km either side, speeds in the table's
            else:
                request = QueryPolicy.Request(
                    table="conflict",
                    relative_x=float(rng.uniform(-20e3, 100e3)),
                    relative_y=float(rng.uniform(-30e3, 30e3)),
                    relative_heading=float(rng.uniform(0, 2 * math.pi)),
                    own_speed=float(rng.uniform(low_speed, high_speed)),
                    intruder_speed=float(rng.uniform(low_speed, high_speed)),
                )
            node_trip, echo_trip = round_trip(client, request), round_trip(echo_client, request)
            if node_trip is None or echo_trip is None:
                return None
            node_trips.append(node_trip)
            echo_trips.append(echo_trip)
        return node_trips, echo_trips

    try:
        if not client.wait_for_service(timeout_sec=60.0) or not echo_client.wait_for_service(
            timeout_sec=60.0
        ):
            return {"available": False, "reason": "query or echo service did not appear"}
        if phase(50) is None:  # first requests after discovery: not measured
            return {"available": False, "reason": "a warm-up query failed"}
        pids = {"node": process.pid, "echo": echo.pid}
        meter = _LoadMeter(pids)
        idle = phase(queries)
        idle_load = meter.report()
        if idle is None:
            return {"available": False, "reason": "a query failed"}

        scene = AircraftStateArray()
        scene.header.frame_id = "map"
        for index in range(aircraft):
            east, north = rng.uniform(-30e3, 30e3, 2)
            scene.aircraft.append(
                AircraftState(
                    callsign=f"B{index:03d}",
                    position=Point(x=float(east), y=float(north), z=10_000.0),
                    heading=float(rng.uniform(-math.pi, math.pi)),
                    true_airspeed=0.5 * (low_speed + high_speed),
                    flight_mode=AircraftState.LATERAL_NAVIGATION,
                )
            )
        pairs = aircraft * (aircraft - 1)

        def every_pair_ticked() -> bool:
            return any(int(d.get("pairs", 0)) == pairs for d in diagnostics)

        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not every_pair_ticked():
            publisher.publish(scene)
            executor.spin_once(timeout_sec=TICK_PERIOD_S)
        if not every_pair_ticked():
            return {"available": False, "reason": "no tick with every pair was reported"}
        published = [time.perf_counter()]

        def republish() -> None:
            if time.perf_counter() - published[0] >= TICK_PERIOD_S:
                publisher.publish(scene)
                published[0] = time.perf_counter()

        diagnostics_before = len(diagnostics)
        meter = _LoadMeter(pids)
        loaded = phase(queries, republish)
        loaded_load = meter.report()
        diagnostics_after = len(diagnostics)
        if loaded is None:
            return {"available": False, "reason": "a query failed under load"}
        # Diagnostics come once a second: keep ticking until 15 reports with every pair.
        deadline = time.monotonic() + 30.0
        while (
            time.monotonic() < deadline
            and sum(int(d.get("pairs", 0)) == pairs for d in diagnostics[diagnostics_before:]) < 15
        ):
            republish()
            executor.spin_once(timeout_sec=0.05)
        samples = [d for d in diagnostics[diagnostics_before:] if int(d.get("pairs", 0)) == pairs]
        if not samples:
            return {
                "available": False,
                "reason": "no tick with every pair was reported under load",
            }
        # Ticks per second around the loaded phase: the last report before it to the first after
        # it.
        first, last = (
            diagnostics[diagnostics_before - 1],
            diagnostics[min(diagnostics_after, len(diagnostics) - 1)],
        )
        tick_rate = (int(last["ticks"]) - int(first["ticks"])) / max(
            last["stamp_s"] - first["stamp_s"], 1e-9
        )
        tick = [float(d["tick_ms"]) for d in samples]
        evaluation = [float(d["evaluation_ms"]) for d in samples]
        node_loaded, echo_loaded = _summary(loaded[0]), _summary(loaded[1])
        node_idle, echo_idle = _summary(idle[0]), _summary(idle[1])
        rebuilding: dict[str, Any] | None = None
        if rebuild:
            forecasts.publish(_forecast(forecast_id=1))

            def weather_table_served() -> bool:
                return (
                    bool(diagnostics) and int(diagnostics[-1].get("weather_forecast_id", -1)) == 1
                )

            meter = _LoadMeter(pids)
            trips = phase(queries, republish, until=weather_table_served)
            rebuild_load = meter.report()
            if trips is None:
                return {
                    "available": False,
                    "reason": "a query failed during a weather table build",
                }
            if not weather_table_served():
                return {
                    "available": False,
                    "reason": "the weather table was not built within 120 s",
                }
            built_s = float(diagnostics[-1].get("weather_rebuild_s", "nan"))
            # The phase runs from the forecast until a report says the table is served: the
            # whole build, child start-up and loading included, plus up to a report period.
            rebuilding = {
                "node": _summary(trips[0]),
                "echo": _summary(trips[1]),
                "cpu": rebuild_load,
                "queries": len(trips[0]),
                "weather_rebuild_s": round(built_s, 3),
            }
        return {
            "available": True,
            "query_table": query_table,
            "query_p50_ms": node_loaded["p50_ms"],
            "query_p99_ms": node_loaded["p99_ms"],
            "queries": queries,
            "loaded": {
                "node": node_loaded,
                "echo": echo_loaded,
                "cpu": loaded_load,
                "node_ticks_per_s": round(tick_rate, 2),
            },
            "idle": {"node": node_idle, "echo": echo_idle, "cpu": idle_load},
            "rebuilding": rebuilding,
            "echo_p50_ms": echo_loaded["p50_ms"],
            "echo_p99_ms": echo_loaded["p99_ms"],
            "executor": type(executor).__name__,
            "pair_tick_ms_median": round(_percentile(tick, 50), 3),
            "pair_tick_ms_max": round(max(tick), 3),
            "pair_evaluation_ms_median": round(_percentile(evaluation, 50), 3),
            "pairs_per_tick": pairs,
            "advised_per_tick": int(samples[-1].get("advised", 0)),
            "ticks_sampled": len(samples),
            "skipped_ticks": int(samples[-1].get("skipped_ticks", 0)),
        }
    finally:
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        for child in (process, echo):
            stop_process_group(child.pid, lambda child=child: child.poll() is None)
            child.wait()
        output.close()


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("table", nargs="?", type=pathlib.Path, help="conflict-probe table file")
    parser.add_argument(
        "--game-table", type=pathlib.Path, help="thesis game table, served as table 'game'"
    )
    parser.add_argument(
        "--query-table",
        choices=("conflict", "game"),
        default="conflict",
        help="table the queries ask (default conflict: the probe)",
    )
    parser.add_argument("--queries", type=int, default=2000)
    parser.add_argument("--aircraft", type=int, default=100, help="aircraft of the loaded phases")
    parser.add_argument(
        "--no-rebuild",
        dest="rebuild",
        action="store_false",
        help="leave out the phase during a weather-table build",
    )
    parser.add_argument(
        "--log",
        type=pathlib.Path,
        default=None,
        help="file for the node's and echo server's output",
    )
    parser.add_argument("--echo-server", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo_server:
        echo_server()
        return 0
    if args.table is None:
        parser.error("a table file is required")
    result = measure(
        args.table,
        queries=args.queries,
        aircraft=args.aircraft,
        log=args.log,
        rebuild=args.rebuild,
        game_table=args.game_table,
        query_table=args.query_table,
    )
    print(json.dumps(result, indent=2))
    return 0 if result.get("available") else 1


if __name__ == "__main__":
    sys.exit(main())
