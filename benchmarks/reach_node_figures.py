"""Figures of the reach-avoid node: query round trip through ROS and the pair tick inside the node.

Used by bench_reach.py; runs inside the workspace environment (rclpy, atm_msgs).
"""

from __future__ import annotations

import math
import pathlib
import subprocess
import time
from typing import Any

import numpy as np

from _common import REPO_ROOT, stop_process_group


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def measure(table: pathlib.Path, queries: int = 2000, aircraft: int = 100, seed: int = 1,
            log: pathlib.Path | None = None) -> dict[str, Any]:
    """Start the node on ``table``, time ``queries`` service round trips and the tick with ``aircraft`` aircraft.

    The aircraft fly at the table's 5 km/min at random positions in a 60 km x 60 km box at one
    altitude, with ``pair_range`` large enough that every one of the n (n - 1) ordered pairs is
    evaluated each tick; the tick time is the node's own measurement (diagnostics ``tick_ms``).
    """
    import rclpy
    from atm_msgs.msg import AircraftState, AircraftStateArray
    from atm_msgs.srv import QueryPolicy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Point
    from rclpy.node import Node

    executable = REPO_ROOT / "install" / "lib" / "atm_reach" / "reach_avoid"
    if not executable.exists():
        return {"available": False, "reason": f"{executable} not built"}
    output = open(log or "/dev/null", "w")
    process = subprocess.Popen(
        [str(executable), "--ros-args", "-p", f"conflict_table:={table}", "-p", "weather_rebuild:=false",
         "-p", "tick_period:=0.2", "-p", "pair_range:=500000.0"],
        stdout=output, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = Node("bench_reach_node")
    ticks: list[dict[str, str]] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: ticks.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status if s.name == "atm_reach: reach_avoid"), 10)
    client = node.create_client(QueryPolicy, "/reach/query_policy")
    publisher = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    try:
        if not client.wait_for_service(timeout_sec=60.0):
            return {"available": False, "reason": "query service did not appear"}
        rng = np.random.default_rng(seed)
        round_trips = []
        for _ in range(queries):
            request = QueryPolicy.Request(relative_x=float(rng.uniform(-7e3, 20e3)),
                                          relative_y=float(rng.uniform(-10e3, 10e3)),
                                          relative_heading=float(rng.uniform(0, 2 * math.pi)))
            started = time.perf_counter()
            future = client.call_async(request)
            while not future.done() and time.perf_counter() - started < 5.0:
                rclpy.spin_once(node, timeout_sec=0.0005)
            round_trips.append((time.perf_counter() - started) * 1e3)
            if not future.done() or future.result().status not in (0, 1):
                return {"available": False, "reason": "a query failed"}
        scene = AircraftStateArray()
        scene.header.frame_id = "map"
        for index in range(aircraft):
            east, north = rng.uniform(-30e3, 30e3, 2)
            scene.aircraft.append(AircraftState(
                callsign=f"B{index:03d}", position=Point(x=float(east), y=float(north), z=10_000.0),
                heading=float(rng.uniform(-math.pi, math.pi)), true_airspeed=5000.0 / 60.0,
                flight_mode=AircraftState.CONTROL_HEADING))
        deadline = time.monotonic() + 30.0
        samples: list[dict[str, str]] = []
        while time.monotonic() < deadline and len(samples) < 15:
            publisher.publish(scene)
            rclpy.spin_once(node, timeout_sec=0.2)
            samples = [t for t in ticks if int(t.get("pairs", 0)) == aircraft * (aircraft - 1)]
        if not samples:
            return {"available": False, "reason": "no tick with every pair was reported"}
        tick = [float(t["tick_ms"]) for t in samples]
        evaluation = [float(t["evaluation_ms"]) for t in samples]
        return {
            "available": True,
            "query_p50_ms": round(_percentile(round_trips, 50), 3),
            "query_p99_ms": round(_percentile(round_trips, 99), 3),
            "queries": queries,
            "pair_tick_ms_median": round(_percentile(tick, 50), 3),
            "pair_tick_ms_max": round(max(tick), 3),
            "pair_evaluation_ms_median": round(_percentile(evaluation, 50), 3),
            "pairs_per_tick": aircraft * (aircraft - 1),
            "advised_per_tick": int(samples[-1].get("advised", 0)),
            "ticks_sampled": len(samples),
        }
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        stop_process_group(process.pid, lambda: process.poll() is None)
        process.wait()
        output.close()
