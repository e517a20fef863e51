#!/usr/bin/env python3
"""Benchmark of the trajectory planner for many aircraft: 10 aircraft re-planned after the cells
move.

The script plays the surveillance, flight-plan and weather feeds (the clock held at 20:00,
so that the figures are wall time on this machine, not a sim-time budget): 10 A320s at
FL360 on parallel routes 40 km apart, each route crossing a storm cell of the thesis's
section 2.5 size (21.1 x 7.2 km, protected radius 8 km). It starts the trajectory_planner
node with ``auto_plan`` (the node finds the aircraft whose routes meet the cells from the
topics alone) and measures, for ``--workers`` planning processes and, side by side in the
same run, for one (``--compare-workers``):

* ``first_10_planned_s``: wall time from the first forecast until every aircraft has a plan
  (cold solves);
* ``trajectory_10_replanned_s``: wall time from a second forecast, which puts every cell on
  its aircraft's planned path, until every aircraft has a new plan of that forecast that
  clears the moved cell (warm re-plans; goal: <= 30 s on a 2-core machine);
* per plan: the node's solve time, the modes, the clearance of the moved cell checked here
  against the cell's own ellipse (not the node's inflation).

Usage, from the workspace root (inside the workspace environment):

    scripts/with_env.sh python benchmarks/bench_trajectory_fleet.py --out
        benchmarks/results/bench_trajectory_fleet.json
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(_HERE))

from _common import machine_info, write_json  # noqa: E402

KM = 1000.0
START = 20 * 3600.0
ALTITUDE = 10972.8  # FL360 [m]
AIRSPEED = 231.5  # [m/s]
SEMI_AXES = (21.1 * KM, 7.2 * KM)  # thesis section 2.5 storm
PROTECTED = 8.0 * KM
SPACING = 40 * KM
EXECUTABLE = _HERE.parent / "install" / "lib" / "atm_trajectory" / "trajectory_planner"


def fleet(count: int) -> tuple[list, list, list]:
    """(snapshots, flight plans, cells of the first forecast): aircraft k flies east along north =
    k x 40 km."""
    from atm_common.aircraft import AircraftSnapshot
    from atm_common.flight_plan import en_route_flight_plan
    from atm_common.weather import StormCell, ellipse_shape_matrix
    from atm_msgs.msg import AircraftState

    snapshots, plans, cells = [], [], []
    for k in range(count):
        north = k * SPACING
        callsign = f"AFR{k:03d}"
        route = (
            (f"P{k:02d}A", np.array([-100 * KM, north, ALTITUDE])),
            (f"P{k:02d}B", np.array([200 * KM, north, ALTITUDE])),
        )
        snapshots.append(
            AircraftSnapshot(
                callsign=callsign,
                wake_category=2,
                icao_type="A320",
                position=(-400 * KM, north, ALTITUDE),
                true_airspeed=AIRSPEED,
                ground_velocity=(AIRSPEED, 0.0, 0.0),
                heading=0.0,
                turn_rate=0.0,
                flight_path_angle=0.0,
                mass=64_000.0,
                flight_mode=AircraftState.LATERAL_NAVIGATION,
                route=tuple(name for name, _ in route),
            )
        )
        plans.append(en_route_flight_plan(callsign, "A320", 2, route, ALTITUDE, AIRSPEED))
        cells.append(
            StormCell(
                cell_id=k + 1,
                center=np.array([-250 * KM, north + 3 * KM]),
                altitude=ALTITUDE,
                shape_matrix=ellipse_shape_matrix(SEMI_AXES, 0.0),
                drift=np.zeros(2),
                diffusion=np.zeros((2, 2)),
                rotation_bound=0.0,
                protected_radius=PROTECTED,
                vertical_semi_axis=0.0,
            )
        )
    return snapshots, plans, cells


def forecast_message(cells: list, forecast_id: int):
    from atm_common.conversions import weather_forecast

    times = START + 300.0 * np.arange(7)
    return weather_forecast(times, [cells] * len(times), START, forecast_id, 300.0, "map")


def distance_outside(point: np.ndarray, center: np.ndarray) -> float:
    """Distance from ``point`` (2,) to the storm ellipse (negative inside) [m], by dense boundary
    sampling."""
    angles = np.linspace(0.0, 2.0 * np.pi, 3600, endpoint=False)
    boundary = center + np.stack(
        [SEMI_AXES[0] * np.cos(angles), SEMI_AXES[1] * np.sin(angles)], axis=1
    )
    distance = float(np.min(np.hypot(*(boundary - point).T)))
    offset = (point - center) / np.array(SEMI_AXES)
    return -distance if offset @ offset < 1.0 else distance


def run(workers: int, count: int, timeout: float, scratch: pathlib.Path) -> dict:
    """One node with ``workers`` planning processes: the first plans and the re-plans after the
    cells move."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from atm_common.conversions import StateArrayBuilder, flight_plan_array, to_time
    from atm_common.weather import StormCell
    from atm_msgs.msg import (
        AircraftStateArray,
        FlightPlanArray,
        TrajectoryPlan,
        TrajectoryPlanArray,
        WeatherForecast,
    )

    snapshots, plans, cells = fleet(count)
    domain = 1 + (os.getpid() + workers) % 100
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log_path = scratch / f"trajectory_planner_{workers}.log"
    log = open(log_path, "w")
    process = subprocess.Popen(
        [
            str(EXECUTABLE),
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            "-p",
            "auto_plan:=true",
            "-p",
            f"workers:={workers}",
            "-p",
            "uncertainty_margin:=0.0",
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env=env,
    )
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node(f"bench_trajectory_fleet_{workers}", context=context)
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    states_pub = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    plans_pub = node.create_publisher(FlightPlanArray, "/flight_plans", latched)
    forecast_pub = node.create_publisher(WeatherForecast, "/weather/forecast", latched)
    arrays: list[tuple[float, TrajectoryPlanArray]] = []
    lock = threading.Lock()

    def on_plans(message: TrajectoryPlanArray) -> None:
        with lock:
            arrays.append((time.perf_counter(), message))

    node.create_subscription(TrajectoryPlanArray, "/trajectory/plans", on_plans, latched)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    builder = StateArrayBuilder("map")

    # the held clock and the traffic at 10 Hz (the node measures the sim rate)
    def feed() -> None:
        clock_pub.publish(Clock(clock=to_time(START)))
        states_pub.publish(builder.build(snapshots, START))

    node.create_timer(0.1, feed)

    def complete(
        forecast_id: int, after: float, before: dict[str, int]
    ) -> tuple[float, list] | None:
        with lock:
            recent = [(t, m) for t, m in arrays if t >= after]
        for received, message in recent:
            current = {p.callsign: p for p in message.plans}
            if len(current) >= count and all(
                p.status == TrajectoryPlan.OK
                and not p.stale
                and p.forecast_id == forecast_id
                and p.plan_id > before.get(p.callsign, 0)
                for p in current.values()
            ):
                return received, list(current.values())
        return None

    def wait(forecast_id: int, after: float, before: dict[str, int]) -> tuple[float, list]:
        while (done := complete(forecast_id, after, before)) is None:
            if time.perf_counter() - after > timeout:
                raise RuntimeError(
                    f"forecast {forecast_id}: not every aircraft was planned in {timeout:.0f} s; "
                    f"log: {log_path.read_text()[-3000:]}"
                )
            if process.poll() is not None:
                raise RuntimeError(
                    f"the node exited ({process.returncode}): {log_path.read_text()[-3000:]}"
                )
            executor.spin_once(timeout_sec=0.05)
        return done

    result: dict = {"workers": workers}
    try:
        plans_pub.publish(flight_plan_array(plans, START, "map"))
        started = time.perf_counter()
        while (
            "ready" not in log_path.read_text() or log_path.read_text().count(" ready") < workers
        ):
            if time.perf_counter() - started > timeout or process.poll() is not None:
                raise RuntimeError(
                    f"the planning processes did not warm up: {log_path.read_text()[-3000:]}"
                )
            executor.spin_once(timeout_sec=0.1)
        result["warm_up_s"] = round(time.perf_counter() - started, 2)
        first = time.perf_counter()
        forecast_pub.publish(forecast_message(cells, 1))
        done, first_plans = wait(1, first, {})
        result["first_10_planned_s"] = round(done - first, 2)
        # Forecast 2: every cell moves onto its aircraft's plan, 80 km east of the plan's start, 2
        # km north of it.
        moved, before = [], {p.callsign: p.plan_id for p in first_plans}
        by_callsign = {p.callsign: p for p in first_plans}
        for k, cell in enumerate(cells):
            plan = by_callsign[f"AFR{k:03d}"]
            east = np.array([p.x for p in plan.positions])
            index = int(np.argmin(np.abs(east - (plan.positions[0].x + 80 * KM))))
            center = np.array([plan.positions[index].x, plan.positions[index].y + 2 * KM])
            moved.append(StormCell(**{**cell.__dict__, "center": center}))
        second = time.perf_counter()
        forecast_pub.publish(forecast_message(moved, 2))
        done, replans = wait(2, second, before)
        result["trajectory_10_replanned_s"] = round(done - second, 2)
        clear = []
        for k, cell in enumerate(moved):
            plan = next(p for p in replans if p.callsign == f"AFR{k:03d}")
            clear.append(
                min(distance_outside(np.array([p.x, p.y]), cell.center) for p in plan.positions)
            )
        result.update(
            {
                "first_solve_times_s": sorted(round(p.solve_time, 2) for p in first_plans),
                "replan_solve_times_s": sorted(round(p.solve_time, 2) for p in replans),
                "replan_modes": sorted("".join(str(q) for q in p.mode_sequence) for p in replans),
                "replan_min_clearance_km": round(min(clear) / KM, 2),
                "replans_clear_protected_radius": bool(min(clear) >= 0.97 * PROTECTED),
            }
        )
    finally:
        os.killpg(process.pid, 2)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, 9)
        log.close()
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        result["node_exit"] = process.returncode
        result["node_log_tail"] = log_path.read_text()[-1200:]
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--aircraft", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2, help="the node's planning processes")
    parser.add_argument(
        "--compare-workers", type=int, default=1, help="the same run with this many (0 = skip)"
    )
    parser.add_argument(
        "--timeout", type=float, default=600.0, help="wall seconds to wait for each stage"
    )
    args = parser.parse_args(argv)

    scratch = pathlib.Path(tempfile.mkdtemp(prefix="bench_trajectory_fleet_"))
    result: dict = {
        "machine": machine_info(),
        "aircraft": args.aircraft,
        "goals": {"trajectory_10_replanned_s": "<= 30"},
    }
    main_run = run(args.workers, args.aircraft, args.timeout, scratch)
    result.update({key: value for key, value in main_run.items() if key != "workers"})
    result["workers"] = args.workers
    if args.compare_workers:
        peer = run(args.compare_workers, args.aircraft, args.timeout, scratch)
        result["compare"] = peer
        if peer.get("trajectory_10_replanned_s"):
            result["replan_speedup_vs_compare"] = round(
                peer["trajectory_10_replanned_s"] / main_run["trajectory_10_replanned_s"], 2
            )
    write_json(args.out, result)
    for key in (
        "warm_up_s",
        "first_10_planned_s",
        "trajectory_10_replanned_s",
        "replan_min_clearance_km",
        "replan_speedup_vs_compare",
    ):
        print(f"{key}: {result.get(key)}")
    if args.compare_workers:
        print(
            f"with {args.compare_workers} worker(s): trajectory_10_replanned_s "
            f"{result['compare'].get('trajectory_10_replanned_s')}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
