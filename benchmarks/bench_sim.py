#!/usr/bin/env python3
"""Benchmark of the traffic simulator: simulated seconds per wall second, and peak memory.

For N en-route aircraft (default 200, 1,000 and 5,000) placed at random in a square sector
(600 km x 600 km up to 200 aircraft, larger fleets at the same density: 1,342 km at 1,000,
3,000 km at 5,000; speeds 250-480 kt, FL290-FL390, random headings), with the stochastic
wind on (sigma 0.73 km/min, beta 0.1 /km, redrawn every 0.1 min), a uniform deterministic
wind, actuator noise on the turn rate and one drifting storm cell, at a 1 s physics step,
it measures:

* ``sim_speedup_N``: the ROS 2 simulator node (``install/lib/atm_sim/simulator``) run
  as fast as possible (``real_time_factor`` 0) and publishing the aircraft states at
  1 Hz of sim time. Simulated seconds per wall second, timed from this process by
  subscribing to /clock: from the first to the last message received, so the node's
  start-up and shut-down are left out. The node's own closing line
  ``finished: simulated S s in W s wall`` is parsed too, as a cross-check and as the
  fallback when /clock cannot be watched.
* ``sim_peak_rss_N_mb``: peak resident set size of the node process [MiB], from the rusage
  that ``os.wait4`` returns for it (``peak_rss_mb``: the largest of the N runs).
* ``bluesky_speedup_N`` and ``bluesky_ratio_N`` = ``sim_speedup_N / bluesky_speedup_N``:
  BlueSky 1.1.1 (``bluesky-simulator``, never a project dependency: it lives in a virtual
  environment of its own that ``benchmarks/_bluesky.py`` creates on first use, or the
  interpreter given by ``--bluesky-python``) flying the same aircraft, created with CRE
  commands at the same positions (converted to latitude and longitude around an arbitrary
  reference), headings, altitudes and true airspeeds, with the same uniform wind,
  BlueSky's defaults otherwise (OpenAP performance, conflict detection off), stepped
  headless and detached with ``bluesky.sim.step()`` at a 1 s step. Up to 1,000 aircraft the
  node and BlueSky are run alternately ``--rounds`` times (3) and each arm's figure is its
  fastest run (other work on a shared machine only slows a run down; every run's figure is
  kept, and ``bluesky_ratio_N_median`` compares the medians); 5,000 aircraft get one run
  each, BlueSky right after the node. The ratio is the comparable figure on a shared
  machine. Null with a reason where BlueSky cannot be run.
* ``core_speedup_N``: the core alone (``engine.Simulation.step`` in a loop, no ROS, no
  message conversion), in a worker process; median of a few runs (one above 200
  aircraft). With the node figure it shows where the time goes.
* ``core_speedup_200_blas1`` and ``sim_speedup_200_blas1`` (diagnostics): the same with
  ``OPENBLAS_NUM_THREADS=1``. The stochastic wind's Cholesky factorisation (an N x N matrix
  every wind sample, up to 500 aircraft; above, the nearest-neighbour draw of
  ``atm_sim.wind_sampling``) is the main BLAS work of the core, and threaded OpenBLAS can
  be far slower than one thread on a small, busy 2-core machine.

Goals (``goals`` in the JSON, on the project's 2-core machine): ``bluesky_ratio_200`` and
``bluesky_ratio_1000`` at least 1.5; ``sim_speedup_1000`` at least 50 and
``sim_speedup_5000`` at least 10; ``sim_speedup_200`` at least 100.

Usage, from the workspace root (``make bench`` runs the first line):

    bash scripts/with_env.sh python benchmarks/bench_sim.py --out benchmarks/results/bench_sim.json
    bash scripts/with_env.sh python benchmarks/bench_sim.py --out /tmp/bench.json \\
        --aircraft 200 1000 --duration-min 10 --profile

Exit status: 0 when the simulator was measured (also when the node is not built yet:
its figures are then null with a reason, and so are BlueSky's when it is absent),
1 when a simulator measurement failed, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import random
import re
import shutil
import statistics
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

_HERE = pathlib.Path(__file__).resolve().parent
if str(_HERE) not in sys.path:  # imported rather than run as a script
    sys.path.insert(0, str(_HERE))

from _common import (  # noqa: E402
    REPO_ROOT,
    WITH_ENV,
    ContentionMeter,
    ProcessRun,
    emit_worker_result,
    format_table,
    load_average,
    machine_info,
    run_measured,
    worker_result,
    write_json,
)

# Units (SI inside, these at the edges: scenario file, BlueSky commands, printed figures).
KNOT = 1852.0 / 3600.0  # [m/s]
FOOT = 0.3048  # [m]
KILOMETRE = 1000.0  # [m]
MINUTE = 60.0  # [s]
MIB = 1024.0 * 1024.0  # [bytes]
EARTH_RADIUS = 6_371_000.0  # [m], spherical Earth for the BlueSky positions

# The benchmark traffic and environment.
#: Side of the square the aircraft start in [m] for up to SECTOR_AIRCRAFT aircraft; larger
#: fleets fly at the same density (the side grows as the square root of the count): 1,342 km
#: at 1,000 aircraft, 3,000 km at 5,000 (about the density of a national airspace's busy hour).
SECTOR_SIZE = 600.0 * KILOMETRE
SECTOR_AIRCRAFT = 200
SPEED_RANGE = (250.0 * KNOT, 480.0 * KNOT)  # true airspeed [m/s]
FLIGHT_LEVELS = range(290, 391, 10)  # FL290 ... FL390
TYPE_MIX = (
    ("A320", "LARGE"),
    ("A321", "LARGE"),
    ("B738", "LARGE"),
    ("B752", "B757"),
    ("B763", "HEAVY"),
    ("B77W", "HEAVY"),
)
# stochastic wind per component [m/s] (thesis section 3.4)
WIND_SIGMA = 0.73 * KILOMETRE / MINUTE
WIND_BETA = 0.1 / KILOMETRE  # spatial correlation decay [1/m]
WIND_SAMPLE_PERIOD = 0.1 * MINUTE  # stochastic wind redrawn every [s]
WIND_FROM = math.radians(270.0)  # uniform deterministic wind, compass "from" [rad]
WIND_SPEED = 15.0 * KNOT  # [m/s]
TURN_RATE_NOISE = 0.26 / MINUTE  # actuator noise std on the turn rate [rad/s]
START_CLOCK = "12:00"
#: Arbitrary latitude and longitude of the ENU origin for BlueSky [deg] (JFK).
REFERENCE_LAT_LON = (40.6413, -73.7781)

FINISHED_LINE = re.compile(r"finished: simulated\s+([-+0-9.eE]+)\s*s in\s+([-+0-9.eE]+)\s*s wall")
GOAL_AIRCRAFT = 200
GOAL_SPEEDUP = 100.0


# --------------------------------------------------------------------------- traffic
@dataclass(frozen=True)
class Flight:
    """One en-route aircraft of the benchmark traffic (SI, ENU).

    Attributes:
        callsign, icao_type, wake: identification (wake: a WakeCategory name).
        east, north: initial position [m].
        altitude: [m].
        heading: ENU yaw [rad], 0 = east, counter-clockwise.
        airspeed: true airspeed [m/s].
    """

    callsign: str
    icao_type: str
    wake: str
    east: float
    north: float
    altitude: float
    heading: float
    airspeed: float

    @property
    def compass_deg(self) -> float:
        """Heading as a compass bearing [deg, 0 = north, clockwise]."""
        return (90.0 - math.degrees(self.heading)) % 360.0


def sector_size(count: int) -> float:
    """Side of the square sector of ``count`` aircraft [m] (SECTOR_SIZE's density above
    SECTOR_AIRCRAFT)."""
    return SECTOR_SIZE * math.sqrt(max(count, SECTOR_AIRCRAFT) / SECTOR_AIRCRAFT)


def generate_traffic(count: int, seed: int) -> list[Flight]:
    """``count`` aircraft at random in the sector, the same for a given (count, seed)."""
    rng = random.Random(seed * 1_000_003 + count)
    half = sector_size(count) / 2.0
    flights = []
    for index in range(count):
        icao_type, wake = rng.choice(TYPE_MIX)
        flights.append(
            Flight(
                callsign=f"BM{index:04d}",
                icao_type=icao_type,
                wake=wake,
                east=rng.uniform(-half, half),
                north=rng.uniform(-half, half),
                altitude=rng.choice(FLIGHT_LEVELS) * 100.0 * FOOT,
                heading=rng.uniform(-math.pi, math.pi),
                airspeed=rng.uniform(*SPEED_RANGE),
            )
        )
    return flights


def domain_half_width(duration: float, count: int = SECTOR_AIRCRAFT) -> float:
    """Half-width of a square domain no aircraft of a ``count``-aircraft sector leaves within
    ``duration`` [s] -> [m]."""
    fastest = SPEED_RANGE[1] + WIND_SPEED + 3.0 * WIND_SIGMA
    return sector_size(count) / 2.0 + fastest * duration + 100.0 * KILOMETRE


def scenario_document(flights: Sequence[Flight], duration: float) -> dict[str, Any]:
    """The scenario-file mapping (parse_scenario's keys and units) for the traffic."""
    reach_km = domain_half_width(duration, len(flights)) / KILOMETRE
    return {
        "name": f"bench_sim_{len(flights)}",
        "start_time": START_CLOCK,
        "duration_min": duration / MINUTE,
        "frame_id": "map",
        "domain_km": [-reach_km, reach_km, -reach_km, reach_km],
        "wind": {
            "origin_km": [0.0, 0.0],
            "length_scale_km": 100.0,
            "sigma_km_per_min": WIND_SIGMA / (KILOMETRE / MINUTE),
            "beta_per_km": WIND_BETA * KILOMETRE,
            "sample_period_min": WIND_SAMPLE_PERIOD / MINUTE,
            "forecast_std_kt": 3.0,
            "keyframes": [
                {
                    "time": START_CLOCK,
                    "from_deg": math.degrees(WIND_FROM),
                    "speed_kt": WIND_SPEED / KNOT,
                }
            ],
        },
        "actuator_noise": {"turn_rate_std_rad_per_min": TURN_RATE_NOISE * MINUTE},
        "weather": {
            "cells": [
                {
                    "id": 1,
                    "center_km": [0.0, 0.0],
                    "altitude_ft": 35000.0,
                    "semi_axes_km": [21.1, 7.2],
                    "orientation_deg": 90.0,
                    "drift_kt": [0.0, 15.0],
                    "center_noise_km2_per_min": 1.0,
                    "rotation_bound_deg": 30.0,
                    "protected_radius_km": 8.0,
                }
            ],
        },
        "en_route": [
            {
                "callsign": f.callsign,
                "type": f.icao_type,
                "wake": f.wake,
                "position_km": [round(f.east / KILOMETRE, 4), round(f.north / KILOMETRE, 4)],
                "altitude_ft": round(f.altitude / FOOT, 1),
                "heading_deg": round(f.compass_deg, 4),
                "speed_kt": round(f.airspeed / KNOT, 4),
            }
            for f in flights
        ],
    }


def write_scenario(document: dict, path: pathlib.Path) -> pathlib.Path:
    """Write a scenario mapping as YAML (PyYAML, a project dependency)."""
    import yaml

    path.write_text(yaml.safe_dump(document, sort_keys=False, default_flow_style=None))
    return path


# --------------------------------------------------------------------------- core worker
def _import_atm_sim():
    """The atm_sim package: installed (overlay or venv), else the source tree under src/."""
    try:
        import atm_common  # noqa: F401
        import atm_sim
    except ImportError:
        sys.path[:0] = [str(REPO_ROOT / "src" / "atm_common"), str(REPO_ROOT / "src" / "atm_sim")]
        import atm_sim
    return atm_sim


def _time_core_run(atm_sim, scenario, seed: int, physics_step: float) -> dict[str, Any]:
    """One timed run of the step loop to the end of the scenario (construction not timed)."""
    built = time.perf_counter()
    sim = atm_sim.Simulation(scenario, seed=seed, physics_step=physics_step)
    start_time, aircraft_start = sim.time, len(sim.callsigns)
    cpu_started, started = time.process_time(), time.perf_counter()
    while not sim.finished:
        sim.step()
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu_started
    simulated = sim.time - start_time
    return {
        "simulated_s": simulated,
        "wall_s": wall,
        "speedup": simulated / wall,
        "cpu_s": cpu,
        "speedup_per_cpu_s": simulated / cpu if cpu > 0 else None,
        "steps": sim.steps,
        "setup_s": started - built,
        "aircraft_start": aircraft_start,
        "aircraft_end": len(sim.callsigns),
        "mean_step_ms": 1e3 * wall / max(sim.steps, 1),
    }


def _profile_core_run(
    atm_sim, scenario, seed: int, physics_step: float, top: int
) -> list[dict[str, Any]]:
    """cProfile of one run of the step loop: the ``top`` functions by own time."""
    import cProfile
    import pstats

    sim = atm_sim.Simulation(scenario, seed=seed, physics_step=physics_step)
    profiler = cProfile.Profile()
    profiler.enable()
    while not sim.finished:
        sim.step()
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = stats.total_tt  # type: ignore[attr-defined]
    # ignore[attr-defined]
    rows = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:top]  # type:

    def where(path: str, line: int, name: str) -> str:
        for marker in ("site-packages/", "src/atm_sim/", "src/atm_common/"):
            if marker in path:
                path = path.split(marker, 1)[1]
        return f"{path}:{line}({name})"

    return [
        {
            "function": where(*key),
            "ncalls": calls,
            "tottime_s": round(own, 4),
            "cumtime_s": round(cumulative, 4),
            "share_of_total": round(own / total, 4) if total else None,
        }
        for key, (_, calls, own, cumulative, _) in rows
    ]


def core_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Time the core's step loop on a scenario file (runs in its own process)."""
    atm_sim = _import_atm_sim()
    import numpy

    from atm_common.scenario import load_scenario

    loaded = time.perf_counter()
    scenario = load_scenario(spec["scenario"], seed=spec["seed"])
    load_s = time.perf_counter() - loaded
    runs = [
        _time_core_run(atm_sim, scenario, spec["seed"], spec["physics_step"])
        for _ in range(spec["repeats"])
    ]
    result: dict[str, Any] = {
        "speedup": statistics.median_low(run["speedup"] for run in runs) if runs else None,
        "runs": runs,
        "scenario_load_s": load_s,
        "atm_sim_path": str(pathlib.Path(atm_sim.__file__).parent),
        "numpy": numpy.__version__,
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
    if spec.get("profile_top"):
        result["profile"] = _profile_core_run(
            atm_sim, scenario, spec["seed"], spec["physics_step"], spec["profile_top"]
        )
    return result


def measure_core(
    scenario_path: pathlib.Path,
    *,
    seed: int,
    physics_step: float,
    repeats: int,
    timeout_s: float,
    workdir: pathlib.Path,
    env: dict[str, str],
    tag: str,
    profile_top: int = 0,
) -> dict[str, Any]:
    """Run ``core_worker`` in a fresh interpreter; returns its result plus the process's peak
    RSS."""
    spec_path = workdir / f"core_{tag}.json"
    spec_path.write_text(
        json.dumps(
            {
                "scenario": str(scenario_path),
                "seed": seed,
                "physics_step": physics_step,
                "repeats": repeats,
                "profile_top": profile_top,
            }
        )
    )
    run = run_measured(
        [sys.executable, str(pathlib.Path(__file__).resolve()), "--core-worker", str(spec_path)],
        timeout_s=timeout_s,
        log_path=workdir / f"core_{tag}.log",
        env=env,
    )
    result = worker_result(run.output)
    if run.returncode != 0 or result is None:
        why = "timed out" if run.timed_out else f"exit code {run.returncode}"
        return {"speedup": None, "error": f"core worker failed ({why}):\n{run.tail()}"}
    result["peak_rss_mb"] = run.peak_rss_mb
    return result


# --------------------------------------------------------------------------- node
class TopicObserver:
    """Watches the node under test from this process: /clock and /aircraft_states (rclpy).

    /clock gives the sim time against this process's wall clock; /aircraft_states is
    counted, and the aircraft count of every message is read from its serialized form.
    Both subscriptions are best effort and raw (no message objects are made), so that the
    observer neither slows the node down by acknowledging or resending nor takes much of
    the CPU the node runs on. Runs in its own rclpy context and thread.
    """

    def __init__(self, domain_id: int, states: bool = True) -> None:
        self.domain_id = domain_id
        self.watch_states = states
        self.first_clock: tuple[float, float] | None = None  # (wall [s], sim [s])
        self.last_clock: tuple[float, float] | None = None
        self.clock_messages = 0
        self.states_messages = 0
        self.aircraft_max = 0
        self.states_note: str | None = None
        self._running = False
        self._thread: threading.Thread | None = None
        self._context: Any = None
        self._node: Any = None
        self._states_type: Any = None

    def start(self) -> str | None:
        """Subscribe and start spinning; returns why not (None when watching)."""
        try:
            import rclpy
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
            from rclpy.signals import SignalHandlerOptions
            from rosgraph_msgs.msg import Clock
        except ImportError as error:
            return (
                f"rclpy or rosgraph_msgs not importable here ({error}); "
                "run inside scripts/with_env.sh"
            )
        try:
            self._context = rclpy.Context()
            rclpy.init(
                context=self._context,
                domain_id=self.domain_id,
                signal_handler_options=SignalHandlerOptions.NO,
            )
            self._node = rclpy.create_node("bench_sim_observer", context=self._context)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=10,
                reliability=ReliabilityPolicy.BEST_EFFORT,
            )
            self._node.create_subscription(Clock, "/clock", self._on_clock, qos, raw=True)
        except Exception as error:  # rclpy raises its own exception types from C
            return f"cannot watch /clock: {error}"
        try:
            from atm_msgs.msg import AircraftStateArray

            self._states_type = AircraftStateArray
            if self.watch_states:
                self._node.create_subscription(
                    AircraftStateArray, "/aircraft_states", self._on_states, qos, raw=True
                )
            else:
                self.states_note = "/aircraft_states not subscribed"
        except ImportError as error:
            self.states_note = f"atm_msgs not importable ({error}); aircraft count not checked"
        executor = SingleThreadedExecutor(context=self._context)
        executor.add_node(self._node)
        self._running = True

        def spin() -> None:
            while self._running and self._context.ok():
                executor.spin_once(timeout_sec=0.05)
            executor.shutdown()

        self._thread = threading.Thread(target=spin, name="bench_sim_observer", daemon=True)
        self._thread.start()
        return None

    def _on_clock(self, serialized: bytes) -> None:
        now = time.perf_counter()
        if len(serialized) < 12 or serialized[1] not in (0, 1):
            return
        order = "<" if serialized[1] == 1 else ">"
        seconds, nanoseconds = struct.unpack_from(f"{order}iI", serialized, 4)
        sim = seconds + 1e-9 * nanoseconds
        if self.first_clock is None:
            self.first_clock = (now, sim)
        self.last_clock = (now, sim)
        self.clock_messages += 1

    def _on_states(self, serialized: bytes) -> None:
        from atm_common.state_codec import peek_count

        self.states_messages += 1
        self.aircraft_max = max(self.aircraft_max, peek_count(serialized))

    def stop(self) -> None:
        """Stop spinning and release the rclpy context."""
        self._running = False
        if self._thread is not None:
            self._thread.join(5.0)
        if self._node is not None:
            self._node.destroy_node()
        if self._context is not None and self._context.ok():
            self._context.shutdown()


@dataclass(frozen=True)
class NodeSettings:
    """How the simulator node is run.

    Attributes:
        executable: the node's console script.
        seed, physics_step [s], publish_rate [Hz of sim time]: node parameters.
        progress_period: sim time between the node's progress lines [s].
        timeout: wall-time limit of one run [s].
        domain_id: ROS_DOMAIN_ID of the node and the observer.
        observe: watch /clock from this process (else only the node's own line).
    """

    executable: pathlib.Path
    seed: int
    physics_step: float
    publish_rate: float
    progress_period: float
    timeout: float
    domain_id: int
    observe: bool = True
    observe_states: bool = True


def node_command(settings: NodeSettings, scenario_path: pathlib.Path) -> list[str]:
    """The command line of one node run (doubles written with a decimal point, as ROS typing
    needs)."""
    parameters = {
        "scenario": str(scenario_path),
        "seed": str(int(settings.seed)),
        "physics_step": repr(float(settings.physics_step)),
        "publish_rate": repr(float(settings.publish_rate)),
        "real_time_factor": "0.0",
        "duration": "0.0",
        "stop_at_end": "true",
        "progress_period": repr(float(settings.progress_period)),
    }
    command = ["bash", str(WITH_ENV), str(settings.executable), "--ros-args"]
    for name, value in parameters.items():
        command += ["-p", f"{name}:={value}"]
    return command


def _finished_line(output: str) -> tuple[float, float] | None:
    """(simulated [s], wall [s]) from the node's last ``finished:`` line, or None."""
    matches = FINISHED_LINE.findall(output)
    if not matches:
        return None
    simulated, wall = (float(value) for value in matches[-1])
    return simulated, wall


def measure_node(
    settings: NodeSettings,
    scenario_path: pathlib.Path,
    *,
    count: int,
    expected_sim_s: float,
    workdir: pathlib.Path,
    env: dict[str, str],
    tag: str,
) -> dict[str, Any]:
    """Run the node once on a scenario and time it; 'status' is ok, unavailable or failed."""
    if not settings.executable.exists():
        return {
            "status": "unavailable",
            "speedup": None,
            "reason": f"simulator node not built: {settings.executable} does not exist (run `make "
            "setup`)",
        }
    command = node_command(settings, scenario_path)
    node_env = dict(
        env,
        ROS_DOMAIN_ID=str(settings.domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        PYTHONUNBUFFERED="1",
    )
    node_env.pop("ROS_LOCALHOST_ONLY", None)
    observer: TopicObserver | None = None
    observer_note: str | None = "not observed (--no-observe)"
    if settings.observe:
        observer = TopicObserver(settings.domain_id, states=settings.observe_states)
        observer_note = observer.start()
        if observer_note is not None:
            observer.stop()
            observer = None
    launched = time.perf_counter()
    try:
        run = run_measured(
            command, timeout_s=settings.timeout, log_path=workdir / f"node_{tag}.log", env=node_env
        )
    finally:
        if observer:
            observer.stop()
    result: dict[str, Any] = {
        "command": command,
        "returncode": run.returncode,
        "timed_out": run.timed_out,
        "wall_total_s": run.wall_s,
        "cpu_s": run.cpu_s,
        "peak_rss_mb": run.peak_rss_mb,
    }
    _add_clock_figures(result, observer, launched)
    if observer_note:
        result["clock_note"] = observer_note
    elif observer is not None and observer.states_note:
        result["aircraft_note"] = observer.states_note
    finished = _finished_line(run.output)
    if finished:
        result.update(
            log_simulated_s=finished[0],
            log_wall_s=finished[1],
            speedup_log=finished[0] / finished[1] if finished[1] > 0 else None,
        )
    return _judge_node_run(result, run, count=count, expected_sim_s=expected_sim_s)


def _add_clock_figures(
    result: dict[str, Any], observer: TopicObserver | None, launched: float
) -> None:
    """Speed from the /clock messages seen (first to last received), and the start-up time."""
    if observer is None:
        return
    if observer.first_clock is None or observer.last_clock is None or observer.clock_messages < 2:
        result["clock_note"] = f"{observer.clock_messages} /clock messages received"
        return
    (wall_0, sim_0), (wall_1, sim_1) = observer.first_clock, observer.last_clock
    result.update(
        clock_messages=observer.clock_messages,
        clock_span_sim_s=sim_1 - sim_0,
        clock_span_wall_s=wall_1 - wall_0,
        startup_s=wall_0 - launched,
        speedup_clock=(sim_1 - sim_0) / (wall_1 - wall_0) if wall_1 > wall_0 else None,
        states_messages=observer.states_messages,
        aircraft_seen=observer.aircraft_max or None,
    )


def _judge_node_run(
    result: dict[str, Any], run: ProcessRun, *, count: int, expected_sim_s: float
) -> dict[str, Any]:
    """Pick the figure (/clock first, the node's own line second) and decide ok or failed."""
    clock_ok = result.get("speedup_clock") is not None and (
        result["clock_span_sim_s"] >= 0.5 * expected_sim_s or run.timed_out
    )
    if clock_ok:
        result.update(
            speedup=result["speedup_clock"],
            speedup_source="/clock observed from the benchmark process",
        )
    elif result.get("speedup_log") is not None:
        result.update(speedup=result["speedup_log"], speedup_source="the node's 'finished:' line")
    else:
        result["speedup"] = None
    notes = []
    if result.get("speedup_clock") and result.get("speedup_log"):
        gap = abs(result["speedup_clock"] / result["speedup_log"] - 1.0)
        if gap > 0.2:
            notes.append(f"/clock and the node's own line disagree by {100 * gap:.0f} %")
    if result.get("aircraft_seen") not in (None, count):
        notes.append(f"the node published {result['aircraft_seen']} aircraft, expected {count}")
    if run.timed_out:
        notes.append(
            f"overran its time limit and was stopped after {run.wall_s:.0f} s; the figure covers "
            "the part "
            "it ran"
        )
    if notes:
        result["notes"] = notes
    if result["speedup"] is None:
        why = (
            "timed out"
            if run.timed_out
            else f"exit code {run.returncode}, no 'finished:' line and no /clock"
        )
        result.update(
            status="failed", reason=f"simulator node gave no figure ({why}):\n{run.tail()}"
        )
    elif run.returncode != 0 and not run.timed_out:
        result.update(
            status="failed", reason=f"simulator node exited with {run.returncode}:\n{run.tail()}"
        )
    else:
        result["status"] = "ok"
    return result


# --------------------------------------------------------------------------- BlueSky
BLUESKY_PROBE = (
    "import importlib.metadata as m, importlib.util as u\n"
    "assert u.find_spec('bluesky') is not None, 'no module named bluesky'\n"
    "print(m.version('bluesky-simulator'))\n"
)


def _clean_env() -> dict[str, str]:
    """This environment minus what would let another interpreter import the workspace's
    packages."""
    env = dict(os.environ)
    for name in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP"):
        env.pop(name, None)
    env["PYTHONNOUSERSITE"] = "1"
    return env


def probe_bluesky(python: str) -> tuple[str | None, str | None]:
    """(version of bluesky-simulator, None) when ``python`` can import it, else (None, reason)."""
    import subprocess

    try:
        done = subprocess.run(
            [python, "-c", BLUESKY_PROBE],
            capture_output=True,
            text=True,
            timeout=60,
            env=_clean_env(),
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as error:
        return None, f"cannot run {python}: {error}"
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["?"])[-1]
        return None, (
            f"bluesky-simulator is not installed for {python} ({last}); it is an optional extra: "
            "pip install bluesky-simulator into a separate venv and pass --bluesky-python"
        )
    return done.stdout.strip(), None


def to_lat_lon(east: float, north: float) -> tuple[float, float]:
    """ENU offsets [m] from REFERENCE_LAT_LON -> (latitude, longitude) [deg] (equirectangular)."""
    lat0, lon0 = REFERENCE_LAT_LON
    lat = lat0 + math.degrees(north / EARTH_RADIUS)
    lon = lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
    return lat, lon


def bluesky_spec(
    flights: Sequence[Flight], *, duration: float, physics_step: float, workdir: pathlib.Path
) -> dict[str, Any]:
    """What the BlueSky worker flies, in BlueSky's units (deg, ft, kt)."""
    aircraft = []
    for f in flights:
        lat, lon = to_lat_lon(f.east, f.north)
        aircraft.append(
            {
                "callsign": f.callsign,
                "type": f.icao_type,
                "lat": lat,
                "lon": lon,
                "heading_deg": f.compass_deg,
                "altitude_ft": f.altitude / FOOT,
                "tas_kt": f.airspeed / KNOT,
            }
        )
    return {
        "aircraft": aircraft,
        "duration_s": duration,
        "dt_s": physics_step,
        "workdir": str(workdir),
        "reference": list(REFERENCE_LAT_LON),
        "wind": {"from_deg": math.degrees(WIND_FROM), "speed_kt": WIND_SPEED / KNOT},
    }


def _bluesky_config(workdir: pathlib.Path, dt: float) -> pathlib.Path:
    """BlueSky's default settings with no plugins and the benchmark's time step."""
    import importlib.util

    spec = importlib.util.find_spec("bluesky")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the bluesky package is not importable")
    package = pathlib.Path(next(iter(spec.submodule_search_locations)))
    text = (package / "resources" / "default.cfg").read_text()
    for name, value in (("enabled_plugins", "[]"), ("simdt", repr(float(dt)))):
        text, found = re.subn(rf"(?m)^{name}\s*=.*$", f"{name} = {value}", text)
        if not found:
            text += f"\n{name} = {value}\n"
    path = workdir / "settings.cfg"
    path.write_text(text)
    return path


def bluesky_worker(spec: dict[str, Any]) -> dict[str, Any]:
    """Fly the traffic in BlueSky, headless and detached, and time bluesky.sim.step() (own
    process)."""
    import importlib.metadata
    import resource

    workdir = pathlib.Path(spec["workdir"])
    workdir.mkdir(parents=True, exist_ok=True)
    config = _bluesky_config(workdir, spec["dt_s"])
    started = time.perf_counter()
    import bluesky as bs

    bs.init(mode="sim", detached=True, workdir=str(workdir), configfile=str(config))
    from bluesky import stack
    from bluesky.tools import aero

    init_s = time.perf_counter() - started
    lat0, lon0 = spec["reference"]
    stack.stack(f"DT {spec['dt_s']}")
    stack.stack(
        f"WIND {lat0} {lon0} {spec['wind']['from_deg']:.3f} {spec['wind']['speed_kt']:.3f}"
    )
    for a in spec["aircraft"]:
        # CRE takes calibrated airspeed [kt]; convert the true airspeed at the aircraft's altitude.
        cas_kt = (
            float(aero.vtas2cas(a["tas_kt"] * aero.kts, a["altitude_ft"] * aero.ft)) / aero.kts
        )
        stack.stack(
            f"CRE {a['callsign']} {a['type']} {a['lat']:.6f} {a['lon']:.6f} "
            f"{a['heading_deg']:.4f} "
            f"{a['altitude_ft']:.0f} {cas_kt:.4f}"
        )
    count = len(spec["aircraft"])
    for _ in range(10):  # the first steps process the commands and switch the sim to OP
        bs.sim.step()
        if bs.sim.state == bs.OP and bs.traf.ntraf == count:
            break
    if bs.sim.state != bs.OP or bs.traf.ntraf != count:
        raise RuntimeError(
            f"BlueSky did not start: state {bs.sim.state}, {bs.traf.ntraf} of {count} aircraft"
        )
    requested = {a["callsign"]: a["tas_kt"] for a in spec["aircraft"]}
    tas_error = max(
        abs(float(tas) / aero.kts - requested[callsign])
        for callsign, tas in zip(bs.traf.id, bs.traf.tas, strict=True)
    )
    sim_start, wall_start = bs.sim.simt, time.perf_counter()
    while bs.sim.simt - sim_start < spec["duration_s"] - 1e-9:
        bs.sim.step()
    wall = time.perf_counter() - wall_start
    simulated = bs.sim.simt - sim_start
    try:
        detection = bs.traf.cd._selected().__name__
    except AttributeError:
        detection = type(bs.traf.cd).__name__
    if detection == "ConflictDetection":
        detection = "off (the ConflictDetection base class, BlueSky's default)"
    return {
        "version": importlib.metadata.version("bluesky-simulator"),
        "speedup": simulated / wall,
        "simulated_s": simulated,
        "wall_s": wall,
        "init_s": init_s,
        "simdt_s": float(bs.sim.simdt),
        "aircraft": count,
        "aircraft_end": int(bs.traf.ntraf),
        "max_tas_error_kt": tas_error,
        "performance_model": str(bs.settings.performance_model),
        "conflict_detection": detection,
        "peak_rss_self_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0 / MIB,
    }


def measure_bluesky(
    flights: Sequence[Flight],
    *,
    python: str,
    duration: float,
    physics_step: float,
    timeout_s: float,
    workdir: pathlib.Path,
    bluesky_workdir: pathlib.Path,
    tag: str = "",
) -> dict[str, Any]:
    """Run ``bluesky_worker`` with ``python``; speedup None and a reason where BlueSky is
    unavailable."""
    version, reason = probe_bluesky(python)
    if version is None:
        return {"speedup": None, "reason": reason, "python": python}
    spec_path = workdir / f"bluesky{tag}.json"
    spec_path.write_text(
        json.dumps(
            bluesky_spec(
                flights, duration=duration, physics_step=physics_step, workdir=bluesky_workdir
            )
        )
    )
    bluesky_workdir.mkdir(parents=True, exist_ok=True)
    run = run_measured(
        [python, str(pathlib.Path(__file__).resolve()), "--bluesky-worker", str(spec_path)],
        timeout_s=timeout_s,
        log_path=workdir / f"bluesky{tag}.log",
        env=_clean_env(),
        cwd=bluesky_workdir,
    )
    result = worker_result(run.output)
    if run.returncode != 0 or result is None:
        why = "timed out" if run.timed_out else f"exit code {run.returncode}"
        return {
            "speedup": None,
            "version": version,
            "python": python,
            "reason": f"BlueSky run failed ({why}):\n{run.tail()}",
        }
    result.update(
        python=python,
        peak_rss_mb=run.peak_rss_mb,
        how=(
            "bluesky.init(mode='sim', detached=True), no plugins, CRE with CAS converted from the "
            "TAS at altitude, "
            "one WIND vector (uniform wind), bluesky.sim.step() in a loop at simdt; init and the "
            "first steps not timed"
        ),
    )
    return result


# --------------------------------------------------------------------------- orchestration
def _ratio(numerator: float | None, denominator: float | None) -> float | None:
    return numerator / denominator if numerator is not None and denominator else None


def _round(value: float | None, digits: int = 1) -> float | None:
    return None if value is None else round(value, digits)


def _child_env(blas_threads: int | None) -> dict[str, str]:
    env = dict(os.environ)
    if blas_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = str(blas_threads)
    return env


@dataclass
class Outcome:
    """What the parts of a benchmark run found: headline figures, details, failures."""

    figures: dict[str, Any]
    details: dict[str, Any]
    failures: list[str]


def _measure_cores(
    args: argparse.Namespace,
    scenarios: dict[int, pathlib.Path],
    env: dict[str, str],
    workdir: pathlib.Path,
    outcome: Outcome,
) -> None:
    """core_speedup_N for every count, the one-BLAS-thread diagnostic and the optional profile."""
    largest = max(scenarios)
    diagnosed = _diagnostic_count(scenarios)
    common = {
        "seed": args.seed,
        "physics_step": args.physics_step,
        "timeout_s": args.core_timeout,
        "workdir": workdir,
    }
    outcome.details["core"] = {}
    for n, path in scenarios.items():
        repeats = args.core_repeats if n <= SECTOR_AIRCRAFT else 1
        print(f"[bench_sim] core, {n} aircraft ...", flush=True)
        core = measure_core(path, repeats=repeats, env=env, tag=str(n), **common)
        outcome.details["core"][str(n)] = core
        outcome.figures[f"core_speedup_{n}"] = _round(core["speedup"])
        if core["speedup"] is None:
            outcome.failures.append(core["error"])
    if env.get("OPENBLAS_NUM_THREADS") != "1" and not args.no_diagnostics:
        print(f"[bench_sim] core, {diagnosed} aircraft, OPENBLAS_NUM_THREADS=1 ...", flush=True)
        core = measure_core(
            scenarios[diagnosed],
            repeats=args.core_repeats,
            env=_child_env(1),
            tag=f"{diagnosed}_blas1",
            **common,
        )
        outcome.details["core"][f"{diagnosed}_blas1"] = core
        outcome.figures[f"core_speedup_{diagnosed}_blas1"] = _round(core["speedup"])
    if args.profile:
        print(f"[bench_sim] core profile, {largest} aircraft ...", flush=True)
        profiled = measure_core(
            scenarios[largest],
            repeats=0,
            env=env,
            tag=f"{largest}_profile",
            profile_top=args.profile,
            **common,
        )
        outcome.details["core_profile"] = profiled.get("profile") or profiled.get("error")


def _diagnostic_count(scenarios: dict[int, pathlib.Path]) -> int:
    """The count of the one-BLAS-thread diagnostics: SECTOR_AIRCRAFT if measured, else the
    smallest."""
    return SECTOR_AIRCRAFT if SECTOR_AIRCRAFT in scenarios else min(scenarios)


def _bluesky_interpreter(args: argparse.Namespace) -> tuple[str | None, str | None]:
    """(interpreter with bluesky-simulator, None) or (None, why not): --bluesky-python, else
    BlueSky 1.1.1's own venv (benchmarks/_bluesky.py; created unless --no-bluesky-venv)."""
    if args.bluesky_python:
        version, reason = probe_bluesky(args.bluesky_python)
        return (args.bluesky_python, None) if version else (None, reason)
    import _bluesky

    python = _bluesky.bluesky_python(create=not args.no_bluesky_venv)
    return (python, None) if python else (None, _bluesky.last_reason or "no BlueSky venv")


def _measure_nodes(
    args: argparse.Namespace,
    scenarios: dict[int, pathlib.Path],
    flights: dict[int, list[Flight]],
    env: dict[str, str],
    workdir: pathlib.Path,
    outcome: Outcome,
) -> None:
    """sim_speedup_N, sim_peak_rss_N_mb and, right after each node run (so that both see
    about the same load), bluesky_speedup_N and bluesky_ratio_N; then the one-BLAS-thread
    diagnostic of the node."""
    duration = args.duration_min * MINUTE
    settings = NodeSettings(
        executable=args.node_executable,
        seed=args.seed,
        physics_step=args.physics_step,
        publish_rate=args.publish_rate,
        progress_period=max(duration / 4.0, 60.0),
        timeout=args.node_timeout,
        domain_id=args.domain_id,
        observe=not args.no_observe,
        observe_states=not args.no_observe_states,
    )
    nodes: dict[str, Any] = {}
    blueskies: dict[str, Any] = {}
    outcome.details["node"] = nodes
    outcome.details["bluesky"] = blueskies
    python, bluesky_reason = (None, "skipped (--skip-bluesky)")
    if not args.skip_bluesky:
        python, bluesky_reason = _bluesky_interpreter(args)
    reason = "skipped (--skip-node)" if args.skip_node else None
    for n, path in scenarios.items():
        rounds = args.rounds if n <= SECTOR_AIRCRAFT * 5 else 1
        node_runs: list[dict[str, Any]] = []
        bluesky_runs: list[dict[str, Any]] = []
        for round_number in range(rounds):
            # node, then BlueSky, alternately: both arms see about the same load over the rounds
            which = f" (round {round_number + 1} of {rounds})" if rounds > 1 else ""
            if not args.skip_node:
                print(f"[bench_sim] simulator node, {n} aircraft{which} ...", flush=True)
                node = measure_node(
                    settings,
                    path,
                    count=n,
                    expected_sim_s=duration,
                    workdir=workdir,
                    env=env,
                    tag=f"{n}_{round_number}",
                )
                node["load_average_after"] = load_average()
                node_runs.append(node)
                if node["status"] == "failed":
                    outcome.failures.append(node["reason"])
                if node["status"] != "ok":
                    reason = reason or node["reason"]
            if python is not None and n <= args.bluesky_max:
                print(f"[bench_sim] BlueSky, {n} aircraft{which} ({python}) ...", flush=True)
                bluesky = measure_bluesky(
                    flights[n],
                    python=python,
                    duration=duration,
                    physics_step=args.physics_step,
                    timeout_s=args.bluesky_timeout,
                    workdir=workdir,
                    bluesky_workdir=args.bluesky_workdir,
                    tag=f"{n}_{round_number}",
                )
                bluesky["load_average_after"] = load_average()
                bluesky_runs.append(bluesky)
        if node_runs:
            nodes[str(n)] = _best(node_runs)
        if bluesky_runs:
            blueskies[str(n)] = _best(bluesky_runs)
        else:
            why = bluesky_reason or f"more than --bluesky-max {args.bluesky_max} aircraft"
            blueskies[str(n)] = {"speedup": None, "reason": why}
    for n in scenarios:
        node = nodes.get(str(n), {})
        bluesky = blueskies[str(n)]
        outcome.figures[f"sim_speedup_{n}"] = _round(node.get("speedup"))
        outcome.figures[f"bluesky_speedup_{n}"] = _round(bluesky["speedup"])
        outcome.figures[f"bluesky_ratio_{n}"] = _round(
            _ratio(node.get("speedup"), bluesky["speedup"]), 3
        )
        outcome.figures[f"bluesky_core_ratio_{n}"] = _round(
            _ratio(outcome.details["core"].get(str(n), {}).get("speedup"), bluesky["speedup"]), 3
        )
        if len(node.get("round_speedups", [])) > 1:
            outcome.figures[f"bluesky_ratio_{n}_median"] = _round(
                _ratio(
                    statistics.median(node["round_speedups"]),
                    statistics.median(bluesky.get("round_speedups") or [math.nan]),
                ),
                3,
            )
        rss = node.get("peak_rss_mb") if node.get("status") == "ok" else None
        outcome.figures[f"sim_peak_rss_{n}_mb"] = _round(rss)
        outcome.figures[f"bluesky_peak_rss_{n}_mb"] = _round(bluesky.get("peak_rss_mb"))
    rss = [
        node["peak_rss_mb"]
        for node in nodes.values()
        if node["status"] == "ok" and node.get("peak_rss_mb")
    ]
    outcome.figures["peak_rss_mb"] = _round(max(rss)) if rss else None
    if reason:
        outcome.figures["sim_speedup_reason"] = reason
    if python is None:
        outcome.figures["bluesky_reason"] = bluesky_reason
    diagnosed = _diagnostic_count(scenarios)
    if (
        nodes.get(str(diagnosed), {}).get("status") == "ok"
        and env.get("OPENBLAS_NUM_THREADS") != "1"
        and not args.no_diagnostics
    ):
        print(
            f"[bench_sim] simulator node, {diagnosed} aircraft, OPENBLAS_NUM_THREADS=1 ...",
            flush=True,
        )
        node = measure_node(
            settings,
            scenarios[diagnosed],
            count=diagnosed,
            expected_sim_s=duration,
            workdir=workdir,
            env=_child_env(1),
            tag=f"{diagnosed}_blas1",
        )
        outcome.details[f"node_{diagnosed}_blas1"] = node
        outcome.figures[f"sim_speedup_{diagnosed}_blas1"] = _round(node["speedup"])


def _best(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The fastest of an arm's runs (other work on the machine only ever slows a run down), with
    every run's speed and load kept beside it."""
    measured = [run for run in runs if run.get("speedup")]
    best = dict(max(measured, key=lambda run: run["speedup"]) if measured else runs[-1])
    best["round_speedups"] = [run["speedup"] for run in measured]
    best["round_load_averages"] = [run.get("load_average_after") for run in runs]
    return best


#: The issue's goals: (figure, at least, what it says).
GOALS = (
    ("bluesky_ratio_200", 1.5, "simulator node at least 1.5x BlueSky's speed, 200 aircraft"),
    ("bluesky_ratio_1000", 1.5, "simulator node at least 1.5x BlueSky's speed, 1,000 aircraft"),
    ("sim_speedup_1000", 50.0, "simulator node at least 50x real time, 1,000 aircraft"),
    ("sim_speedup_5000", 10.0, "simulator node at least 10x real time, 5,000 aircraft"),
    (f"sim_speedup_{GOAL_AIRCRAFT}", GOAL_SPEEDUP, "simulator node at least 100x, 200 aircraft"),
)


def _goals(figures: dict[str, Any], physics_step: float) -> list[dict[str, Any]]:
    """Each goal with its figure and whether it is met (None: not measured, or another step)."""
    goals = []
    for key, least, what in GOALS:
        value = figures.get(key)
        met = None if value is None or physics_step != 1.0 else value >= least
        goals.append({"figure": key, "at_least": least, "value": value, "met": met, "goal": what})
    return goals


def _ordered_figures(figures: dict[str, Any], counts: Sequence[int]) -> dict[str, Any]:
    """The headline keys first (the issue's), then the core figures, diagnostics and reasons."""
    order = [key for key, _, _ in GOALS]
    for n in counts:
        order += [f"sim_speedup_{n}", f"bluesky_speedup_{n}", f"bluesky_ratio_{n}"]
    order += [f"sim_peak_rss_{n}_mb" for n in counts] + ["peak_rss_mb"]
    order += [f"core_speedup_{n}" for n in counts]
    order += [f"bluesky_core_ratio_{n}" for n in counts]
    ordered = {key: figures[key] for key in order if key in figures}
    ordered.update((key, value) for key, value in figures.items() if key not in ordered)
    return ordered


def run_benchmark(args: argparse.Namespace) -> int:
    """Measure everything, print the table, write the JSON; returns the exit status."""
    info = machine_info()
    contention = ContentionMeter()
    counts = sorted(set(args.aircraft))
    duration = args.duration_min * MINUTE
    env = _child_env(args.blas_threads)
    scratch = pathlib.Path(tempfile.mkdtemp(prefix="bench_sim_"))
    flights = {n: generate_traffic(n, args.seed) for n in counts}
    scenarios = {
        n: write_scenario(scenario_document(flights[n], duration), scratch / f"bench_{n}.yaml")
        for n in counts
    }
    outcome = Outcome(figures={}, details={}, failures=[])
    _measure_cores(args, scenarios, env, scratch, outcome)
    _measure_nodes(args, scenarios, flights, env, scratch, outcome)

    info["load_average_at_end"] = load_average()
    info["other_processes"] = contention.report()
    report = {
        **_ordered_figures(outcome.figures, counts),
        "goals": _goals(outcome.figures, args.physics_step),
        "machine": info,
        "method": _method(args, duration),
        "scenario": _scenario_summary(scenarios[counts[-1]], duration, counts),
        "details": outcome.details,
    }
    warnings = _load_warnings(info)
    if warnings:
        report["warnings"] = warnings
    print()
    print(format_table(_table_rows(report, counts)))
    for warning in warnings:
        print(f"WARNING: {warning}")
    node_runs = dict(outcome.details["node"])
    node_runs.update(
        (key.removeprefix("node_"), value)
        for key, value in outcome.details.items()
        if key.startswith("node_")
    )
    for name, node in node_runs.items():
        for note in node.get("notes", []):
            print(f"NOTE: node run {name}: {note}")
    write_json(args.out, report)
    print(f"\nwrote {args.out}")
    if outcome.failures:
        print(
            f"\nFAILED (logs kept in {scratch}):\n" + "\n\n".join(outcome.failures),
            file=sys.stderr,
        )
        return 1
    shutil.rmtree(scratch, ignore_errors=True)
    return 0


def _load_warnings(info: dict[str, Any]) -> list[str]:
    """Warn when other work shared the CPUs: every figure here is wall-time based."""
    cpus = info.get("cpus_usable") or 1
    warnings = []
    load = info.get("load_average_at_start")
    if load and load[0] > 0.5:
        warnings.append(
            f"the load average was {load[0]:.2f} on {cpus} CPUs when the benchmark started"
        )
    other = info.get("other_processes") or {}
    if other.get("other_share") is not None and other["other_share"] > 0.05:
        warnings.append(
            f"other processes used {other['other_cpu_s']:.0f} CPU-s "
            f"({100 * other['other_share']:.0f} % "
            f"of the machine) during the run"
        )
    if warnings:
        warnings.append(
            "other work shared the CPUs, so the figures are lower and noisier than on an idle "
            "machine"
        )
    return warnings


def _method(args: argparse.Namespace, duration: float) -> dict[str, str]:
    return {
        "speedup": "simulated seconds per wall second",
        "sim_speedup": (
            f"the simulator node ({args.node_executable}) run by scripts/with_env.sh with "
            f"real_time_factor 0, physics_step {args.physics_step} s, publish_rate "
            f"{args.publish_rate} Hz, stop_at_end true; timed from the benchmark process over "
            "the /clock messages it received (first to last, so start-up and shut-down are "
            "excluded; best-effort raw subscriptions to /clock and /aircraft_states, read "
            "without message objects), the node's 'finished: simulated S s in W s wall' line "
            "as cross-check and fallback ('speedup_source' tells which); up to 1,000 aircraft "
            f"the fastest of {args.rounds} runs alternating with BlueSky's (every run's figure in "
            "round_speedups; bluesky_ratio_N_median compares the medians), one run above"
        ),
        "sim_peak_rss_mb": (
            "peak resident set size of the node process [MiB = 2^20 bytes], ru_maxrss of the "
            "rusage os.wait4 returns for it (it includes the environment set-up helpers the "
            "wrapper script waited for, which are far smaller); peak_rss_mb is the largest "
            "over the aircraft counts"
        ),
        "core_speedup": (
            f"engine.Simulation.step() in a loop to the scenario's end ({duration:.0f} s), in a "
            f"worker process, construction not timed, median (low) of {args.core_repeats} runs "
            f"up to {SECTOR_AIRCRAFT} aircraft, one run above; no ROS, no message conversion"
        ),
        "bluesky": (
            "the same aircraft in BlueSky (bluesky-simulator 1.1.1 in its own virtual "
            "environment, benchmarks/_bluesky.py) run headless and detached, stepped with "
            "bluesky.sim.step(), each run right after a node run so that both arms see about "
            "the same load; the fastest of the runs as for the node; ratio = sim_speedup / "
            "bluesky_speedup (bluesky_core_ratio uses core_speedup)"
        ),
        "blas": "OPENBLAS_NUM_THREADS of the core workers and the node: "
        + (
            os.environ.get("OPENBLAS_NUM_THREADS", "unset")
            if args.blas_threads is None
            else str(args.blas_threads)
        ),
    }


def _scenario_summary(
    example: pathlib.Path, duration: float, counts: Sequence[int]
) -> dict[str, Any]:
    return {
        "aircraft_counts": list(counts),
        "simulated_s": duration,
        "sector_km": {str(n): round(sector_size(n) / KILOMETRE, 1) for n in counts},
        "domain_half_width_km": {
            str(n): round(domain_half_width(duration, n) / KILOMETRE, 1) for n in counts
        },
        "speed_kt": [SPEED_RANGE[0] / KNOT, SPEED_RANGE[1] / KNOT],
        "flight_levels": [FLIGHT_LEVELS[0], FLIGHT_LEVELS[-1]],
        "types": [t for t, _ in TYPE_MIX],
        "wind": {
            "sigma_km_per_min": WIND_SIGMA / (KILOMETRE / MINUTE),
            "beta_per_km": WIND_BETA * KILOMETRE,
            "sample_period_min": WIND_SAMPLE_PERIOD / MINUTE,
            "uniform_from_deg": math.degrees(WIND_FROM),
            "uniform_speed_kt": WIND_SPEED / KNOT,
        },
        "turn_rate_noise_rad_per_min": TURN_RATE_NOISE * MINUTE,
        "storm_cells": 1,
        "example_file": example.name,
    }


def _table_rows(report: dict[str, Any], counts: Sequence[int]) -> list[tuple[str, str, str]]:
    def show(value: Any, unit: str = "x") -> str:
        return "null" if value is None else f"{value:,.1f} {unit}".rstrip()

    details = report["details"]
    rows = []
    for n in counts:
        core = details["core"][str(n)]
        if core.get("runs"):
            median = next(run for run in core["runs"] if run["speedup"] == core["speedup"])
            spread = ", ".join(f"{run['speedup']:.0f}" for run in core["runs"])
            note = (
                f"core only, median of {len(core['runs'])} runs ({spread}), {median['steps']} "
                f"steps, {median['mean_step_ms']:.3f} ms/step"
            )
        else:
            note = core.get("error", "").splitlines()[0]
        rows.append((f"core_speedup_{n}", show(report[f"core_speedup_{n}"]), note))
    for key in report:
        if key.startswith("core_speedup_") and key.endswith("_blas1"):
            rows.append((key, show(report[key]), "core only, OPENBLAS_NUM_THREADS=1"))
    for n in counts:
        node = details["node"].get(str(n), {"status": "skipped", "reason": "--skip-node"})
        if node["status"] == "ok":
            note = f"node, from {node['speedup_source']}"
            if node.get("speedup_log"):
                note += f" (node's own line: {node['speedup_log']:.1f}x)"
            if node.get("startup_s") is not None:
                note += f", start-up {node['startup_s']:.1f} s excluded"
        else:
            note = f"node {node['status']}: {node['reason'].splitlines()[0]}"
        rows.append((f"sim_speedup_{n}", show(report[f"sim_speedup_{n}"]), note))
        bluesky = details["bluesky"][str(n)]
        note = (
            f"BlueSky {bluesky['version']}, {bluesky['aircraft']} aircraft, "
            f"{bluesky['simdt_s']} s step, right after the node"
            if bluesky.get("speedup")
            else bluesky["reason"].splitlines()[0]
        )
        rows.append((f"bluesky_speedup_{n}", show(report[f"bluesky_speedup_{n}"]), note))
        rows.append(
            (f"bluesky_ratio_{n}", show(report[f"bluesky_ratio_{n}"], ""), "node / BlueSky")
        )
        rows.append(
            (
                f"sim_peak_rss_{n}_mb",
                show(report[f"sim_peak_rss_{n}_mb"], "MiB"),
                "node process peak RSS (wait4 rusage); BlueSky's "
                + show(report.get(f"bluesky_peak_rss_{n}_mb"), "MiB"),
            )
        )
    for key in report:
        if key.startswith("sim_speedup_") and key.endswith("_blas1"):
            rows.append((key, show(report[key]), "node, OPENBLAS_NUM_THREADS=1"))
    for goal in report["goals"]:
        verdict = {True: "met", False: "NOT met", None: "not measured"}[goal["met"]]
        rows.append(("goal", verdict, f"{goal['figure']} >= {goal['at_least']:g}"))
    return rows


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--out", type=pathlib.Path, help="JSON file to write (its folder is created)"
    )
    parser.add_argument(
        "--aircraft", type=int, nargs="+", default=[200, 1000, 5000], help="aircraft counts"
    )
    parser.add_argument(
        "--duration-min", type=float, default=30.0, help="simulated time of every run [min]"
    )
    parser.add_argument("--physics-step", type=float, default=1.0, help="physics step [s]")
    parser.add_argument(
        "--publish-rate",
        type=float,
        default=1.0,
        help="node's aircraft-state rate [Hz of sim time]",
    )
    parser.add_argument("--seed", type=int, default=1, help="seeds the traffic and the simulator")
    parser.add_argument(
        "--core-repeats", type=int, default=3, help="runs of the core loop per count (median)"
    )
    parser.add_argument(
        "--core-timeout", type=float, default=600.0, help="wall-time limit of one core worker [s]"
    )
    parser.add_argument(
        "--node-executable",
        type=pathlib.Path,
        default=REPO_ROOT / "install" / "lib" / "atm_sim" / "simulator",
        help="the simulator node",
    )
    parser.add_argument(
        "--node-timeout", type=float, default=1200.0, help="wall-time limit of one node run [s]"
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=int(os.environ.get("ROS_DOMAIN_ID") or 1 + os.getpid() % 100),
        help="ROS_DOMAIN_ID of the node runs (default: ROS_DOMAIN_ID, else one from the pid)",
    )
    parser.add_argument(
        "--skip-node", action="store_true", help="measure the core (and BlueSky) only"
    )
    parser.add_argument(
        "--no-observe",
        action="store_true",
        help="do not subscribe to /clock; time the node by its own 'finished:' line only",
    )
    parser.add_argument(
        "--no-observe-states",
        action="store_true",
        help="watch /clock only (the aircraft count is then not checked): shows what delivering "
        "the states to a subscriber costs the node",
    )
    parser.add_argument(
        "--blas-threads",
        type=int,
        default=None,
        help="OPENBLAS_NUM_THREADS for the core workers and the node (default: inherited)",
    )
    parser.add_argument(
        "--no-diagnostics",
        action="store_true",
        help="skip the OPENBLAS_NUM_THREADS=1 runs of the core and the node (200 aircraft)",
    )
    parser.add_argument(
        "--profile",
        type=int,
        nargs="?",
        const=15,
        default=0,
        metavar="TOP",
        help="also cProfile the core loop for the largest count and report the TOP functions",
    )
    parser.add_argument(
        "--bluesky-python",
        default=os.environ.get("ATM_BENCH_BLUESKY_PYTHON"),
        help="interpreter that has bluesky-simulator ($ATM_BENCH_BLUESKY_PYTHON; default: "
        "BlueSky 1.1.1's own venv, see benchmarks/_bluesky.py)",
    )
    parser.add_argument(
        "--no-bluesky-venv",
        action="store_true",
        help="do not create BlueSky's venv when it is missing (its figures are then null)",
    )
    parser.add_argument(
        "--bluesky-max",
        type=int,
        default=1_000_000,
        help="largest aircraft count flown in BlueSky too",
    )
    parser.add_argument(
        "--bluesky-workdir",
        type=pathlib.Path,
        default=pathlib.Path(tempfile.gettempdir()) / "atm_bench_bluesky",
        help="BlueSky's working folder (settings, navdata cache; kept to make later runs start "
        "faster)",
    )
    parser.add_argument(
        "--bluesky-timeout",
        type=float,
        default=600.0,
        help="wall-time limit of the BlueSky run [s]",
    )
    parser.add_argument("--skip-bluesky", action="store_true", help="do not look for BlueSky")
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="runs of the node and of BlueSky, alternately, per count up to 1,000 aircraft (the "
        "fastest of each arm is its figure); one above",
    )
    parser.add_argument("--core-worker", type=pathlib.Path, help=argparse.SUPPRESS)
    parser.add_argument("--bluesky-worker", type=pathlib.Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if not (args.core_worker or args.bluesky_worker):
        if args.out is None:
            parser.error("--out FILE.json is required")
        if (
            min(args.aircraft) < 1
            or args.duration_min <= 0
            or args.physics_step <= 0
            or args.core_repeats < 1
        ):
            parser.error(
                "aircraft counts, --duration-min, --physics-step and --core-repeats must be "
                "positive"
            )
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.core_worker:
        emit_worker_result(core_worker(json.loads(args.core_worker.read_text())))
        return 0
    if args.bluesky_worker:
        emit_worker_result(bluesky_worker(json.loads(args.bluesky_worker.read_text())))
        return 0
    return run_benchmark(args)


if __name__ == "__main__":
    sys.exit(main())
