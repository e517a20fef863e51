#!/usr/bin/env python3
"""Benchmark of the weather advice for every aircraft: 100 en-route jets, 20 target waypoints, a
new forecast.

The script plays the surveillance and weather feeds (the clock held at 20:00, so that the
figure is wall time on this machine, not a sim-time budget): 100 jets at 420-490 kt true
airspeed bound for 20 waypoints past the weather (five aircraft each), and a forecast of five
drifting, rotating, diffusing cells across
the middle of the traffic. It starts the reach_avoid node (its conflict table a reduced
probe built here, the single case-study table off, ``weather_builders`` 1, the node's
default, ``--builders``), waits for the advice of a first
forecast, then publishes a second forecast that moves every cell and measures:

* ``weather_all_advised_s``: wall time from publishing the second forecast until every
  aircraft whose route meets it has an advisory with status OK from a table of that
  forecast (goal: <= 60 s);
* ``weather_rebuild_query_p99_ms``: the 99th percentile of QueryPolicy round trips
  (conflict probe, one pair) during that time (goal: <= 5 ms), one at a time from this
  process, alternating with round trips to a do-nothing echo server (the DDS floor under
  the same load, ``weather_rebuild_echo_p99_ms``); the same before the rebuild as a baseline.

Usage, from the workspace root (inside the workspace environment):

    scripts/with_env.sh python benchmarks/bench_weather_advice.py --out
        benchmarks/results/bench_weather_advice.json
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))

from _common import machine_info, write_json  # noqa: E402

KM = 1000.0
KNOT = 1852.0 / 3600.0
START = 20 * 3600.0
EXECUTABLE = _HERE.parent / "install" / "lib" / "atm_reach" / "reach_avoid"


def traffic(seed: int, aircraft: int, targets: int) -> tuple[list, list, list]:
    """(snapshots, flight plans, cells): jets crossing a weather band, ``targets`` distinct
    waypoints past it."""
    from atm_common.aircraft import AircraftSnapshot
    from atm_common.flight_plan import en_route_flight_plan
    from atm_common.weather import StormCell, ellipse_shape_matrix
    from atm_msgs.msg import AircraftState

    rng = np.random.default_rng(seed)
    # Targets: 20 waypoints on a ring of 150 km about the origin, past the weather (cells within
    # about 100 km of it); each aircraft starts 200-280 km before its target on the far side
    # and flies to it over the weather, then 110 km on.
    angles = np.linspace(0.0, 2 * math.pi, targets, endpoint=False)
    waypoints = [
        (f"WX{k:02d}", 150 * KM * np.array([math.cos(a), math.sin(a)]))
        for k, a in enumerate(angles)
    ]
    snapshots, plans = [], []
    for index in range(aircraft):
        name, target = waypoints[index % targets]
        bearing = math.atan2(target[1], target[0]) + math.pi + rng.uniform(-0.25, 0.25)
        start = target + rng.uniform(200 * KM, 280 * KM) * np.array(
            [math.cos(bearing), math.sin(bearing)]
        )
        heading = math.atan2(target[1] - start[1], target[0] - start[0])
        beyond = target + 110 * KM * np.array([math.cos(heading), math.sin(heading)])
        route = ((name, target), (f"X{index:03d}", beyond))
        speed = rng.uniform(420.0, 490.0) * KNOT
        callsign = f"JET{index:03d}"
        snapshots.append(
            AircraftSnapshot(
                callsign=callsign,
                wake_category=2,
                icao_type="A320",
                position=(start[0], start[1], 11_000.0),
                true_airspeed=speed,
                ground_velocity=(speed * math.cos(heading), speed * math.sin(heading), 0.0),
                heading=heading,
                turn_rate=0.0,
                flight_path_angle=0.0,
                mass=65_000.0,
                flight_mode=AircraftState.LATERAL_NAVIGATION,
                route=tuple(n for n, _ in route),
            )
        )
        plans.append(en_route_flight_plan(callsign, "A320", 2, route, 11_000.0, speed))
    cells = []
    for k, (east, north) in enumerate([(0, 0), (-60, 40), (55, -45), (40, 60), (-50, -55)]):
        cells.append(
            StormCell(
                cell_id=k + 1,
                center=np.array([east * KM, north * KM]),
                altitude=11_000.0,
                shape_matrix=ellipse_shape_matrix(
                    (rng.uniform(12, 25) * KM, rng.uniform(6, 12) * KM), rng.uniform(0, math.pi)
                ),
                drift=rng.uniform(-8.0, 8.0, 2),
                diffusion=np.eye(2) * 1e6 / 60.0,
                rotation_bound=math.pi / 8,
                protected_radius=8 * KM,
            )
        )
    return snapshots, plans, cells


def forecast_message(cells: list, shift: np.ndarray, forecast_id: int):
    from atm_common.conversions import weather_forecast
    from atm_common.weather import StormCell

    times = START + 300.0 * np.arange(7)
    snapshots = [
        [
            StormCell(**{**c.__dict__, "center": c.center + shift + c.drift * (t - START)})
            for c in cells
        ]
        for t in times
    ]
    return weather_forecast(times, snapshots, START, forecast_id, 300.0, "map")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--aircraft", type=int, default=100)
    parser.add_argument("--targets", type=int, default=20)
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument(
        "--builders", type=int, default=1, help="the node's weather_builders (child processes)"
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=600.0,
        help="wall seconds to wait for each forecast's advice",
    )
    args = parser.parse_args(argv)

    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from reach_node_figures import ECHO_SERVICE
    from rosgraph_msgs.msg import Clock

    from atm_common.conversions import StateArrayBuilder, flight_plan_array, to_time
    from atm_msgs.msg import (
        AircraftStateArray,
        FlightPlanArray,
        WeatherAdvisory,
        WeatherAdvisoryArray,
        WeatherForecast,
    )
    from atm_msgs.srv import QueryPolicy
    from atm_reach.models.probe import ProbeParameters
    from atm_reach.problems import build_table
    from atm_reach.reach_node import make_executor
    from atm_reach.tables import save_table

    scratch = pathlib.Path(tempfile.mkdtemp(prefix="bench_weather_advice_"))
    table = scratch / "probe-small.atmr"
    save_table(build_table("probe", ProbeParameters().small().to_dict()), table)
    snapshots, plans, cells = traffic(args.seed, args.aircraft, args.targets)

    domain = 1 + os.getpid() % 100
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log_path = scratch / "reach_avoid.log"
    log = open(log_path, "w")
    process = subprocess.Popen(
        [
            str(EXECUTABLE),
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            "-p",
            f"conflict_table:={table}",
            "-p",
            "weather_rebuild:=false",
            "-p",
            f"weather_builders:={args.builders}",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env=env,
    )
    echo_log = open(scratch / "echo.log", "w")
    echo = subprocess.Popen(
        [sys.executable, str(_HERE / "reach_node_figures.py"), "--echo-server"],
        stdout=echo_log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env=env,
    )
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    # the default context: the node's own kind of executor runs on it
    rclpy.init(domain_id=domain)
    node = rclpy.create_node("bench_weather_advice")
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    states_pub = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    plans_pub = node.create_publisher(FlightPlanArray, "/flight_plans", latched)
    forecast_pub = node.create_publisher(WeatherForecast, "/weather/forecast", latched)
    client = node.create_client(QueryPolicy, "/reach/query_policy")
    echo_client = node.create_client(QueryPolicy, ECHO_SERVICE)
    arrays: list[tuple[float, WeatherAdvisoryArray]] = []
    node.create_subscription(
        WeatherAdvisoryArray,
        "/weather_advisories",
        lambda message: arrays.append((time.perf_counter(), message)),
        QoSProfile(
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        ),
    )
    executor = make_executor()
    executor.add_node(node)
    builder = StateArrayBuilder("map")
    request = QueryPolicy.Request(
        table="conflict",
        relative_x=20_000.0,
        relative_y=1_000.0,
        relative_heading=math.pi,
        own_speed=230.0,
        intruder_speed=230.0,
    )

    def round_trip(service) -> float | None:
        """One call through DDS, waited for on this executor (which also takes the advisories)
        [ms]."""
        started = time.perf_counter()
        future = service.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=5.0)
        return (time.perf_counter() - started) * 1e3 if future.done() else None

    def complete(forecast_id: int, after: float) -> float | None:
        for received, message in arrays:
            if (
                received >= after
                and message.forecast_id == forecast_id
                and message.advisories
                and all(
                    a.status == WeatherAdvisory.OK
                    and a.table_id.startswith(f"forecast-{forecast_id}:")
                    for a in message.advisories
                )
            ):
                return received
        return None

    def wait(forecast_id: int, after: float, queries: dict | None = None) -> float:
        """Spin (querying node and echo server alternately, when asked) until the forecast's advice
        is complete."""
        while (done := complete(forecast_id, after)) is None:
            if time.perf_counter() - after > args.timeout:
                raise RuntimeError(
                    f"forecast {forecast_id}'s advice did not complete in {args.timeout:.0f} s"
                )
            if queries is None:
                executor.spin_once(timeout_sec=0.05)
                continue
            for name, service in (("node", client), ("echo", echo_client)):
                elapsed = round_trip(service)
                if elapsed is not None:
                    queries[name].append(elapsed)
        return done

    result: dict = {
        "machine": machine_info(),
        "aircraft": args.aircraft,
        "targets": args.targets,
        "seed": args.seed,
        "builders": args.builders,
    }
    try:
        if not client.wait_for_service(timeout_sec=120.0) or not echo_client.wait_for_service(
            timeout_sec=60.0
        ):
            raise RuntimeError(
                f"reach_avoid or the echo server did not come up: {log_path.read_text()[-2000:]}"
            )
        plans_pub.publish(flight_plan_array(plans, START, "map"))
        # the held clock and the traffic; the node keeps the last
        for _ in range(10):
            clock_pub.publish(Clock(clock=to_time(START)))
            states_pub.publish(builder.build(snapshots, START))
            executor.spin_once(timeout_sec=0.1)
        first = time.perf_counter()
        forecast_pub.publish(forecast_message(cells, np.zeros(2), 1))
        result["first_forecast_all_advised_s"] = round(wait(1, first) - first, 2)
        baseline = {"node": [], "echo": []}
        for _ in range(500):
            for name, service in (("node", client), ("echo", echo_client)):
                elapsed = round_trip(service)
                if elapsed is not None:
                    baseline[name].append(elapsed)
        during = {"node": [], "echo": []}
        second = time.perf_counter()
        forecast_pub.publish(forecast_message(cells, np.array([15 * KM, -10 * KM]), 2))
        done = wait(2, second, during)
        final = next(m for t, m in arrays if t == done)
        p = lambda values, q: round(float(np.percentile(values, q)), 3) if values else None  # noqa: E731
        result.update(
            {
                "weather_all_advised_s": round(done - second, 2),
                "weather_rebuild_query_p99_ms": p(during["node"], 99),
                "weather_rebuild_query_p50_ms": p(during["node"], 50),
                "weather_rebuild_echo_p99_ms": p(during["echo"], 99),
                "weather_rebuild_queries": len(during["node"]),
                "baseline_query_p99_ms": p(baseline["node"], 99),
                "baseline_echo_p99_ms": p(baseline["echo"], 99),
                "affected_aircraft": len(final.advisories),
                "tables": len({a.table_id for a in final.advisories}),
                "targets_advised": len({a.target_waypoint for a in final.advisories}),
                "probability_median": round(
                    float(np.median([a.probability for a in final.advisories])), 4
                ),
                "goals": {
                    "weather_all_advised_s": "<= 60",
                    "weather_rebuild_query_p99_ms": "<= 5",
                },
            }
        )
    finally:
        for child in (process, echo):
            os.killpg(child.pid, 2)
            try:
                child.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(child.pid, 9)
        log.close()
        echo_log.close()
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        result["node_log_tail"] = log_path.read_text()[-1500:]
    write_json(args.out, result)
    for key in (
        "first_forecast_all_advised_s",
        "weather_all_advised_s",
        "weather_rebuild_query_p99_ms",
        "weather_rebuild_query_p50_ms",
        "weather_rebuild_queries",
        "affected_aircraft",
        "tables",
    ):
        print(f"{key}: {result.get(key)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
