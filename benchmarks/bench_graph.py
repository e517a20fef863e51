#!/usr/bin/env python3
"""Benchmark of the whole graph on the demo scenario: speed-up, advisory latency, CPU and memory
per node.

Starts the demo's graph (reach_avoid, trajectory_planner and runway_manager with the
demo's parameters, each in its own process; the simulator last, once the others are
ready) on the embedded default scenario and measures:

* ``graph_speedup``: sim seconds per wall second with every node running, from the first
  to the last /clock message this process receives, the simulator asked to run as fast as
  it can (``--real-time-factor 0``, the default) or at a given factor;
* ``advisory_latency_p50_ms`` / ``_p99_ms``: end-to-end latency from an aircraft-states
  message to the conflict advisories computed from it, both received here: the advisory
  array's stamp is the stamp of the states it evaluated, so the latency is the wall time
  between receiving that states message and receiving its advisories (reach_avoid's tick
  waits for its timer, so this includes up to one ``tick_period`` of sim time);
* ``nodes``: per node process, CPU time [s], mean CPU share of one core, and peak RSS
  [MiB] (psutil, sampled every 0.5 s; the process and its children).

Usage (``make bench`` runs it with the defaults)::

    scripts/with_env.sh python benchmarks/bench_graph.py --out benchmarks/results/bench_graph.json
        \\ [--duration 2400] [--real-time-factor 30]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import tempfile
import threading
import time

import psutil
from _common import ContentionMeter, format_table, machine_info, write_json

# sim seconds: the first 40 minutes hold the default scenario's three conflict pairs
DEFAULT_DURATION = 2400.0
# (at KARLO 20:15, RIDGE 20:13, VIPER 20:34: reach_avoid vectors and
# resumes them)
# and the storm


class LatencyProbe:
    """Receives /clock, /aircraft_states and /conflict_advisories in this process; wall times per
    stamp."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from atm_msgs.msg import AircraftStateArray, ConflictAdvisoryArray

        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("bench_graph_probe", context=self.context)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.states_received: dict[int, float] = {}
        self.latencies: list[float] = []
        self.clock: list[tuple[float, float]] = []
        self.node.create_subscription(Clock, "/clock", self._on_clock, QoSProfile(depth=10))
        self.node.create_subscription(AircraftStateArray, "/aircraft_states", self._on_states, qos)
        self.node.create_subscription(
            ConflictAdvisoryArray, "/conflict_advisories", self._on_advisories, qos
        )
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    @staticmethod
    def _key(stamp) -> int:
        return stamp.sec * 1_000_000_000 + stamp.nanosec

    def _on_clock(self, message) -> None:
        self.clock.append((time.perf_counter(), message.clock.sec + message.clock.nanosec * 1e-9))

    def _on_states(self, message) -> None:
        self.states_received[self._key(message.header.stamp)] = time.perf_counter()

    def _on_advisories(self, message) -> None:
        received = self.states_received.get(self._key(message.header.stamp))
        if received is not None and message.advisories:
            self.latencies.append(time.perf_counter() - received)

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - shut down while spinning
                break

    def close(self) -> None:
        import rclpy

        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class ProcessMeter:
    """CPU time and peak RSS of each node process (and its children), sampled in a thread."""

    def __init__(self) -> None:
        self.processes: dict[str, psutil.Process] = {}
        self.peak_rss: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self.started: dict[str, float] = {}
        self.ended: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def add(self, name: str, pid: int) -> None:
        self.processes[name] = psutil.Process(pid)
        self.started[name] = time.perf_counter()

    def _sample(self) -> None:
        for name, process in list(self.processes.items()):
            try:
                family = [process, *process.children(recursive=True)]
                rss = sum(p.memory_info().rss for p in family) / 2**20
                cpu = sum(sum(p.cpu_times()[:2]) for p in family)
            except psutil.Error:
                self.ended.setdefault(name, time.perf_counter())
                continue
            self.peak_rss[name] = max(self.peak_rss.get(name, 0.0), rss)
            self.cpu[name] = max(self.cpu.get(name, 0.0), cpu)
            self.ended[name] = time.perf_counter()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._sample()
            time.sleep(0.5)

    def report(self) -> dict:
        self._stop.set()
        self._thread.join(timeout=2.0)
        return {
            name: {
                "cpu_s": round(self.cpu.get(name, 0.0), 2),
                "cpu_share": round(
                    self.cpu.get(name, 0.0)
                    / max(self.ended.get(name, 0.0) - self.started[name], 1e-9),
                    3,
                ),
                "peak_rss_mb": round(self.peak_rss.get(name, 0.0), 1),
            }
            for name in self.processes
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument(
        "--duration", type=float, default=DEFAULT_DURATION, help="sim seconds to run"
    )
    parser.add_argument(
        "--real-time-factor",
        type=float,
        default=None,
        help="sim seconds per wall second (default: the demo's, from atm_params.yaml; 0 = as fast "
        "as the simulator can)",
    )
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from ament_index_python.packages import get_package_share_directory

    from atm_bringup.demo import Graph, graph_nodes

    machine = machine_info()
    contention = ContentionMeter()
    output = pathlib.Path(tempfile.mkdtemp(prefix="bench_graph_"))
    params_file = (
        pathlib.Path(get_package_share_directory("atm_bringup")) / "config" / "atm_params.yaml"
    )
    demo_arguments = argparse.Namespace(
        scenario=None,
        seed=arguments.seed,
        real_time_factor=arguments.real_time_factor,
        duration=arguments.duration,
        nodes="reach_avoid,trajectory_planner,runway_manager",
        record=False,
    )
    probe = LatencyProbe()
    meter = ProcessMeter()
    graph = Graph(output, params_file)
    try:
        for spec in graph_nodes(demo_arguments, output):
            graph.start(spec)
            meter.add(spec.executable, graph.processes[spec.executable].pid)
            if spec.executable != "simulator" and not graph.wait_ready(
                spec.executable, lambda: False
            ):
                raise SystemExit(f"{spec.executable} did not get ready; logs in {output}")
        simulator = graph.processes["simulator"]
        while simulator.poll() is None:
            graph.pump(0.2)
        nodes = meter.report()
        codes = graph.finish()
    finally:
        probe.close()
    clock = probe.clock
    speedup = (
        (clock[-1][1] - clock[0][1]) / (clock[-1][0] - clock[0][0]) if len(clock) > 1 else None
    )
    latencies = sorted(1000.0 * v for v in probe.latencies)

    def quantile(q: float) -> float | None:
        return (
            round(latencies[min(int(q * len(latencies)), len(latencies) - 1)], 2)
            if latencies
            else None
        )

    result = {
        "graph_speedup": round(speedup, 1) if speedup else None,
        "real_time_factor_asked": arguments.real_time_factor,
        "sim_duration_s": arguments.duration,
        "advisory_latency_p50_ms": quantile(0.5),
        "advisory_latency_p99_ms": quantile(0.99),
        "advisory_latency_samples": len(latencies),
        "advisory_latency_mean_ms": round(statistics.fmean(latencies), 2) if latencies else None,
        "nodes": nodes,
        "exit_codes": codes,
        "logs": str(output),
        "machine": machine,
        "contention": contention.report(),
    }
    write_json(arguments.out, result)
    rows = [
        ("graph_speedup", f"{result['graph_speedup']}", "sim s per wall s, all nodes running"),
        (
            "advisory_latency_p50_ms",
            f"{result['advisory_latency_p50_ms']}",
            "states -> advisories",
        ),
        (
            "advisory_latency_p99_ms",
            f"{result['advisory_latency_p99_ms']}",
            f"{len(latencies)} samples",
        ),
    ]
    rows += [
        (
            f"{name} cpu / rss",
            f"{v['cpu_s']} s / {v['peak_rss_mb']} MiB",
            f"{100 * v['cpu_share']:.0f} % of a core",
        )
        for name, v in nodes.items()
    ]
    print(format_table(rows))
    print(f"exit codes {codes}; contention {result['contention']}; results in {arguments.out}")
    sys.exit(0 if all(code == 0 for code in codes.values()) else 1)


if __name__ == "__main__":
    main()
