#!/usr/bin/env python3
"""The reach-avoid node's pair tick at 1,000-5,000 aircraft, and its memory (for bench_reach.py).

For each count N the node is started on a conflict-probe table (``conflict_table``, no weather
table, no weather advice) with every pair in range evaluated (``max_pairs`` 1,000,000, the
default ``pair_range`` 200 km and ``vertical_separation`` 300 m, advisories only), and this
process publishes the benchmark traffic of bench_sim.py (the same generator: N aircraft at
the density of 200 in 600 km x 600 km, FL290-FL390, 250-480 kt, random headings, on their
lateral navigation with no flight plans) as serialized ``/aircraft_states`` once per tick
period. The node's own diagnostics give the figures: ``tick_ms`` (from the states to the
advisories published: pair selection on the k-d trees, every pair's probability, the
advice), ``decode_ms`` (the serialized states read into columns, before the tick), the
ordered pairs evaluated and dropped. ``pair_tick_N_ms`` is the median over the ticks
sampled; ``reach_peak_rss_N_mb`` the node process's peak resident memory (VmHWM) at the end.

Run alone (inside the workspace environment):

    scripts/with_env.sh python benchmarks/reach_scale.py probe.atmr --aircraft 1000 5000
"""

from __future__ import annotations

import math
import pathlib
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:
    sys.path.insert(0, str(_HERE))

from _common import REPO_ROOT, load_average, stop_process_group  # noqa: E402

TICK_PERIOD_S = 1.0  # the node's default
TICKS_SAMPLED = 15  # diagnostics reports (one a second) with the traffic's pairs
REACH_STATUS = "atm_reach: reach_avoid"


def _memory_mb(pid: int) -> dict[str, float]:
    """VmRSS and VmHWM of a process [MiB] (Linux /proc)."""
    fields: dict[str, float] = {}
    try:
        text = pathlib.Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return fields
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            fields[key] = float(value.split()[0]) / 1024.0
    return fields


class TrafficStates:
    """bench_sim's traffic of ``count`` aircraft as serialized AircraftStateArray messages (the
    records made once; each message only takes a new stamp)."""

    def __init__(self, count: int, seed: int) -> None:
        from bench_sim import generate_traffic

        from atm_common.state_codec import N_DOUBLES, RecordTable, make_record
        from atm_msgs.msg import AircraftState

        flights = generate_traffic(count, seed)
        numbers = np.zeros((count, N_DOUBLES))
        numbers[:, 0] = [f.east for f in flights]
        numbers[:, 1] = [f.north for f in flights]
        numbers[:, 2] = [f.altitude for f in flights]
        numbers[:, 3] = [f.airspeed for f in flights]
        headings = np.array([f.heading for f in flights])
        numbers[:, 4] = numbers[:, 3] * np.cos(headings)
        numbers[:, 5] = numbers[:, 3] * np.sin(headings)
        numbers[:, 7] = headings
        numbers[:, 10] = 70_000.0
        self.mode = AircraftState.LATERAL_NAVIGATION
        self.numbers = numbers
        self.table = RecordTable()
        self.table.reset(
            [
                make_record(f.callsign, 2, f.icao_type, row, self.mode)
                for f, row in zip(flights, numbers)
            ]
        )

    def at(self, stamp: float) -> bytes:
        """The serialized message stamped ``stamp`` [s]."""
        return self.table.encode(stamp, "map", self.numbers, np.full(len(self.numbers), self.mode))


def pairs_in_range(count: int, seed: int, horizontal: float, vertical: float) -> int:
    """Ordered pairs of the traffic closer than ``horizontal`` and ``vertical`` [m] (k-d tree)."""
    from bench_sim import generate_traffic
    from scipy.spatial import cKDTree

    flights = generate_traffic(count, seed)
    xy = np.array([[f.east, f.north] for f in flights])
    z = np.array([f.altitude for f in flights])
    found = cKDTree(xy).query_pairs(horizontal, output_type="ndarray")
    close = np.abs(z[found[:, 0]] - z[found[:, 1]]) < vertical
    return 2 * int(np.count_nonzero(close))


def measure_count(
    table: pathlib.Path, count: int, seed: int, log: pathlib.Path, domain_id: int | None = None
) -> dict[str, Any]:
    """Start the node, feed it the traffic, and read its figures; 'available' False with a
    reason when something did not come."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from atm_msgs.msg import AircraftStateArray

    executable = REPO_ROOT / "install" / "lib" / "atm_reach" / "reach_avoid"
    if not executable.exists():
        return {"available": False, "reason": f"{executable} not built"}
    horizontal, vertical = 200_000.0, 300.0
    arguments = [
        "-p",
        f"conflict_table:={table}",
        "-p",
        "weather_rebuild:=false",
        "-p",
        "weather_advice:=false",
        "-p",
        f"tick_period:={TICK_PERIOD_S}",
        "-p",
        "max_pairs:=1000000",
        "-p",
        f"pair_range:={horizontal}",
        "-p",
        f"vertical_separation:={vertical}",
    ]
    expected_pairs = pairs_in_range(count, seed, horizontal, vertical)
    traffic = TrafficStates(count, seed)
    output = open(log, "w")
    process = subprocess.Popen(
        [str(executable), "--ros-args", *arguments],
        stdout=output,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = Node("bench_reach_scale", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    reports: list[dict[str, str]] = []
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda array: reports.extend(
            {kv.key: kv.value for kv in status.values}
            for status in array.status
            if status.name == REACH_STATUS
        ),
        10,
    )
    publisher = node.create_publisher(AircraftStateArray, "/aircraft_states", 10)
    started = time.monotonic()
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not any(r.get("table_conflict") for r in reports):
            executor.spin_once(timeout_sec=0.2)
        if not any(r.get("table_conflict") for r in reports):
            return {"available": False, "reason": "the node served no conflict table in 120 s"}
        stamp = 43_200.0
        published = -math.inf
        deadline = time.monotonic() + 60.0 + 30.0 * TICKS_SAMPLED
        load_before = load_average()
        while time.monotonic() < deadline:
            if time.monotonic() - published >= TICK_PERIOD_S:
                stamp += TICK_PERIOD_S
                publisher.publish(traffic.at(stamp))
                published = time.monotonic()
            executor.spin_once(timeout_sec=0.05)
            sampled = [r for r in reports if int(r.get("pairs", 0)) == expected_pairs]
            if len(sampled) >= TICKS_SAMPLED:
                break
        sampled = [r for r in reports if int(r.get("pairs", 0)) == expected_pairs]
        memory = _memory_mb(process.pid)
        if not sampled:
            last = reports[-1] if reports else {}
            return {
                "available": False,
                "reason": f"no tick evaluated the {expected_pairs} pairs in range "
                f"(last report: pairs {last.get('pairs')}, dropped {last.get('pairs_dropped')})",
            }
        ticks = [float(r["tick_ms"]) for r in sampled]
        decodes = [float(r["decode_ms"]) for r in sampled]
        evaluations = [float(r["evaluation_ms"]) for r in sampled]
        return {
            "available": True,
            "aircraft": count,
            "pairs_in_range": expected_pairs,
            "pairs_evaluated": int(sampled[-1]["pairs"]),
            "pairs_dropped": int(sampled[-1].get("pairs_dropped", 0)),
            "advised": int(sampled[-1]["advised"]),
            "tick_ms_median": round(statistics.median(ticks), 2),
            "tick_ms_max": round(max(ticks), 2),
            "evaluation_ms_median": round(statistics.median(evaluations), 2),
            "decode_ms_median": round(statistics.median(decodes), 2),
            "ticks_sampled": len(sampled),
            "skipped_ticks": int(sampled[-1].get("skipped_ticks", 0)),
            "peak_rss_mb": round(memory.get("VmHWM", math.nan), 1),
            "rss_mb": round(memory.get("VmRSS", math.nan), 1),
            "wall_s": round(time.monotonic() - started, 1),
            "load_average_before": load_before,
            "load_average_after": load_average(),
        }
    finally:
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        stop_process_group(process.pid, lambda: process.poll() is None)
        process.wait()
        output.close()


def measure(
    table: pathlib.Path, counts: list[int], seed: int, workdir: pathlib.Path
) -> dict[str, Any]:
    """measure_count for every count: {str(N): figures}."""
    return {
        str(count): measure_count(table, count, seed, workdir / f"reach_scale_{count}.log")
        for count in counts
    }


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("table", type=pathlib.Path, help="conflict-probe table file")
    parser.add_argument("--aircraft", type=int, nargs="+", default=[1000, 5000])
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="reach_scale_") as folder:
        result = measure(args.table, args.aircraft, args.seed, pathlib.Path(folder))
    print(json.dumps(result, indent=2))
    return 0 if all(r.get("available") for r in result.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
