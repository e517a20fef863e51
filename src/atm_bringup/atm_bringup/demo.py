"""The demo: runs the decision-support graph on a scenario, each node in its own process.

Works without the ROS command line: executables are found the way ``ros2 run`` finds
them (``<prefix>/lib/<package>/<executable>`` through the ament index), parameters come
from atm_bringup's ``config/atm_params.yaml``. The recorder and the decision-support
nodes start first and the simulator once they are ready, held (``hold``) until the demo
receives its first states, then released; a progress line every few wall
seconds tells the sim time, the aircraft, the active conflicts, the trajectory plans and
the runway configuration. At the end (or on Ctrl-C, which stops every process cleanly) it
prints and writes the summary, renders the pictures from the recording, and names the
output folder: node logs, ``summary.json``, ``recording/`` (rosbag2, MCAP) and the PNGs.

With ``--replay FILE`` recorded traffic stands in for the simulator: ``atm_sim
surveillance_replay`` plays the state vectors of FILE (CSV, JSON, JSON.gz or Parquet) on their
own UTC time in the map frame about ``--origin`` (default: the recording's centre), and the
decision nodes (default reach_avoid alone, advising without vectoring: nobody flies its
commands) run on it; the pictures add ``traffic.png``, the recorded tracks in the map.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO, cast

from ament_index_python.packages import get_package_prefix, get_package_share_directory

LOG_PREFIX = re.compile(r"^\[(?P<level>[A-Z]+)\] \[[0-9.]+\] \[(?P<node>[^\]]+)\]: ")


@dataclass
class NodeSpec:
    """One node of the graph: ``ros2 run package executable`` with parameters."""

    package: str
    executable: str
    parameters: dict[str, object] = field(default_factory=dict)

    def command(self, params_file: Path) -> list[str]:
        path = Path(get_package_prefix(self.package)) / "lib" / self.package / self.executable
        arguments = [str(path), "--ros-args", "--params-file", str(params_file)]
        for key, value in self.parameters.items():
            text = ("true" if value else "false") if isinstance(value, bool) else str(value)
            arguments += ["-p", f"{key}:={text}"]
        return arguments


def tidy(line: str) -> str:
    """'[INFO] [1797.1] [simulator]: text' -> '[simulator] text' (level kept unless INFO)."""
    match = LOG_PREFIX.match(line)
    if not match:
        return line
    level = "" if match["level"] == "INFO" else f"{match['level']} "
    return f"[{match['node']}] {level}{line[match.end() :]}"


NODES = ("reach_avoid", "trajectory_planner", "runway_manager")
QUIET = re.compile(
    r": (HEADING|SPEED|TURN_RATE|ALTITUDE|HOLD|RUNWAY|ROUTE|RESUME_NAV) obeyed$|commands sent$"
)
# wall seconds a node may take to get ready (a first run builds the conflict probe)
READY_TIMEOUT = 180.0


#: Default decision nodes on recorded traffic (trajectory_planner and runway_manager fly the
#: simulator's own scenario: its storm and its terminal area).
REPLAY_NODES = ("reach_avoid",)
#: Sim seconds per wall second of a replay when not given (the simulator's in atm_params.yaml).
REPLAY_REAL_TIME_FACTOR = 30.0


def replay_node(arguments: argparse.Namespace) -> NodeSpec:
    """The surveillance replay that stands in for the simulator with ``--replay``."""
    parameters: dict[str, object] = {
        "file": str(Path(arguments.replay).resolve()),
        "real_time_factor": arguments.real_time_factor
        if arguments.real_time_factor is not None
        else REPLAY_REAL_TIME_FACTOR,
    }
    if arguments.duration is not None:
        parameters["duration"] = arguments.duration
    if arguments.origin:
        values = [float(v) for v in arguments.origin.split(",")]
        if len(values) == 2:
            values.append(0.0)
        if len(values) != 3:
            raise SystemExit("--origin takes LATITUDE,LONGITUDE[,HEIGHT] (deg, deg, m)")
        parameters["origin"] = "[" + ", ".join(repr(v) for v in values) + "]"
    return NodeSpec("atm_sim", "surveillance_replay", parameters | {"hold": True})


def graph_nodes(arguments: argparse.Namespace, output: Path) -> list[NodeSpec]:
    """The nodes the demo starts, in start order (the traffic source last: the simulator, or
    the surveillance replay with ``--replay``)."""
    replay = bool(getattr(arguments, "replay", None))
    simulator: dict[str, object] = {"seed": arguments.seed}
    runway: dict[str, object] = {}
    if arguments.scenario:
        simulator["scenario"] = runway["terminal_area"] = str(Path(arguments.scenario).resolve())
    if arguments.real_time_factor is not None:
        simulator["real_time_factor"] = arguments.real_time_factor
    if arguments.duration is not None:
        simulator["duration"] = arguments.duration
    nodes = arguments.nodes or ",".join(REPLAY_NODES if replay else NODES)
    chosen = [name.strip() for name in nodes.split(",") if name.strip()]
    unknown = sorted(set(chosen) - set(NODES))
    if unknown:
        raise SystemExit(f"unknown node(s) {', '.join(unknown)}; choose from {', '.join(NODES)}")
    specs = (
        [
            NodeSpec(
                "atm_bringup",
                "recorder",
                {"use_sim_time": True, "output": str(output / "recording")},
            )
        ]
        if arguments.record
        else []
    )
    packages = {
        "reach_avoid": "atm_reach",
        "trajectory_planner": "atm_trajectory",
        "runway_manager": "atm_runway",
    }
    for name in NODES:
        if name in chosen:
            parameters = dict(runway) if name == "runway_manager" else {}
            if replay and name == "reach_avoid":
                parameters["auto_resolve"] = False  # recorded aircraft obey no commands
            specs.append(NodeSpec(packages[name], name, parameters))
    if replay:
        return specs + [replay_node(arguments)]
    return specs + [NodeSpec("atm_sim", "simulator", simulator | {"hold": True})]


def stop(processes: dict[str, subprocess.Popen], timeout: float = 15.0) -> None:
    """SIGINT every process group, then wait (SIGKILL what does not exit in time)."""
    for process in processes.values():
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
    deadline = time.monotonic() + timeout
    for process in processes.values():
        try:
            process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


class Graph:
    """The node processes, their logs, and the pump that moves their output to the terminal."""

    def __init__(self, output: Path, params_file: Path) -> None:
        self.output, self.params_file = output, params_file
        self.processes: dict[str, subprocess.Popen[str]] = {}
        self.logs: dict[str, TextIO] = {}
        self.seen: dict[str, list[str]] = {}
        self.selector = selectors.DefaultSelector()

    def start(self, spec: NodeSpec) -> None:
        process = subprocess.Popen(
            spec.command(self.params_file),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            text=True,
            bufsize=1,
        )
        self.processes[spec.executable] = process
        self.logs[spec.executable] = open(self.output / f"{spec.executable}.log", "w")
        self.seen[spec.executable] = []
        assert process.stdout is not None  # a pipe
        self.selector.register(process.stdout, selectors.EVENT_READ, spec.executable)
        print(f"[demo] started {spec.package} {spec.executable} (pid {process.pid})", flush=True)

    def pump(self, timeout: float) -> None:
        for key, _ in self.selector.select(timeout=timeout):
            # The selector holds the processes' standard outputs only.
            line = cast(TextIO, key.fileobj).readline()
            if not line:
                self.selector.unregister(key.fileobj)
                continue
            self._line(key.data, line.rstrip("\n"))

    def _line(self, name: str, line: str) -> None:
        self.logs[name].write(line + "\n")
        self.seen[name].append(line)
        if not QUIET.search(line):
            print(tidy(line), flush=True)

    def wait_ready(self, name: str, is_ready, interrupted) -> bool:
        """Pump the logs until ``is_ready(name)`` (its ready status on /diagnostics), it exits, or
        the time-out."""
        deadline = time.monotonic() + READY_TIMEOUT
        while time.monotonic() < deadline and not interrupted():
            if is_ready(name):
                return True
            if self.processes[name].poll() is not None:
                print(
                    f"[demo] {name} exited with {self.processes[name].returncode} before it was "
                    "ready",
                    flush=True,
                )
                return False
            self.pump(0.2)
        return False

    def finish(self) -> dict[str, int]:
        """Stop the decision-support nodes, then the recorder (so it records to the end); drain the
        logs."""
        recorder = {k: v for k, v in self.processes.items() if k == "recorder"}
        stop({k: v for k, v in self.processes.items() if k != "recorder"})
        stop(recorder)
        for name, process in self.processes.items():
            rest = process.stdout.read() if process.stdout else ""
            for line in rest.splitlines():
                self._line(name, line)
            self.logs[name].close()
        return {name: process.returncode for name, process in self.processes.items()}


def reach_parameter(params_file: Path, name: str, default):
    """reach_avoid's parameter ``name`` in the params file (``default`` when it is not there or
    unreadable)."""
    import yaml

    try:
        document = yaml.safe_load(params_file.read_text()) or {}
        return type(default)(document["reach_avoid"]["ros__parameters"][name])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return default


def reach_alert_threshold(params_file: Path, default: float = 0.15) -> float:
    """reach_avoid's alert_threshold in the params file (a conflict counts as detected from it
    on)."""
    return reach_parameter(params_file, "alert_threshold", default)


def reach_conflict_table(params_file: Path) -> Path:
    """The conflict-probe table file reach_avoid loads (or builds), from the params file."""
    return Path(
        reach_parameter(params_file, "conflict_table", "~/.cache/atm_reach/probe.atmr")
    ).expanduser()


def protected_radius(table: Path) -> float | None:
    """Rc [m] of a conflict-probe table file, None when it cannot be read (the summary keeps its
    default)."""
    from atm_reach.tables import TableError, load_table

    try:
        radius = float(load_table(table).parameters["protected_radius"])
    except (OSError, TableError, KeyError, TypeError, ValueError):
        return None
    return radius if radius > 0 else None


def run(arguments: argparse.Namespace) -> int:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    output = Path(
        arguments.output or Path("output") / datetime.datetime.now().strftime("demo-%Y%m%d-%H%M%S")
    )
    output.mkdir(parents=True, exist_ok=True)
    params_file = Path(
        arguments.params_file
        or Path(get_package_share_directory("atm_bringup")) / "config" / "atm_params.yaml"
    )
    from .monitor import GraphSummary, Monitor, summary_text

    graph = Graph(output, params_file)
    summary = GraphSummary(alert_threshold=reach_alert_threshold(params_file))
    conflict_table = reach_conflict_table(params_file)
    monitor = Monitor(summary)
    interrupted = False

    def on_sigint(signum, frame) -> None:  # noqa: ARG001
        nonlocal interrupted
        interrupted = True

    def was_interrupted() -> bool:
        return interrupted

    previous = signal.signal(signal.SIGINT, on_sigint)
    started = time.monotonic()
    try:
        specs = graph_nodes(arguments, output)
        source = specs[-1].executable  # the simulator, or the surveillance replay
        for spec in specs:
            graph.start(spec)
            if spec.executable == source:
                # Held until the monitor has its states: what a source publishes before the
                # graph has discovered it is lost, and the run would start late.
                graph.wait_ready(
                    source, lambda name: summary.first_time is not None, was_interrupted
                )
                if not interrupted and not monitor.release(source):
                    print(f"[demo] {source} did not take hold:=false; stopping", flush=True)
                    interrupted = True
            elif not graph.wait_ready(
                spec.executable,
                lambda name: not monitor.readiness.missing([name]),
                was_interrupted,
            ):
                print(
                    f"[demo] {spec.executable} is not ready; going on without waiting", flush=True
                )
            elif spec.executable == "reach_avoid":
                # Separation is judged against the table's protected radius (loaded or just built).
                radius = protected_radius(conflict_table)
                if radius is not None:
                    summary.separation = radius
            if interrupted:
                break
        simulator = graph.processes.get(source)
        next_progress = time.monotonic() + arguments.progress_period
        while not interrupted and simulator is not None and simulator.poll() is None:
            graph.pump(0.2)
            if time.monotonic() >= next_progress:
                print(f"[demo] {summary.progress_line()}", flush=True)
                next_progress += arguments.progress_period
        if interrupted:
            print("[demo] interrupted: stopping every node", flush=True)
        codes = graph.finish()
    finally:
        signal.signal(signal.SIGINT, previous)
        stop(graph.processes)
        monitor.close()
    figures = summary.summary()
    figures["wall_time_s"] = round(time.monotonic() - started, 1)
    (output / "summary.json").write_text(json.dumps(figures, indent=2) + "\n")
    print("[demo] summary:", flush=True)
    for line in summary_text(figures):
        print(f"[demo]   {line}", flush=True)
    bag = output / "recording"
    if bag.exists():
        try:
            from .pictures import render

            for picture in render(
                bag, output, conflict_table=conflict_table, alert_threshold=summary.alert_threshold
            ):
                print(f"[demo] picture {picture}", flush=True)
        except Exception as error:  # noqa: BLE001 - the recording stays usable without pictures
            print(f"[demo] pictures failed: {type(error).__name__}: {error}", flush=True)
        if getattr(arguments, "replay", None):
            try:
                from .pictures.traffic import render_traffic

                drawing = render_traffic(bag, output / "traffic.png")
                if drawing is not None:
                    print(f"[demo] picture {drawing.path}", flush=True)
            except Exception as error:  # noqa: BLE001 - as above
                print(f"[demo] traffic.png failed: {type(error).__name__}: {error}", flush=True)
    print(f"[demo] exit codes: {codes}", flush=True)
    print(f"[demo] output folder: {output.resolve()}", flush=True)
    return 0 if all(code == 0 for code in codes.values()) else 1


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenario", help="scenario YAML file (default: the embedded default scenario)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed of the simulator")
    parser.add_argument(
        "--real-time-factor",
        type=float,
        default=None,
        help="sim seconds per wall second (default from the params file)",
    )
    parser.add_argument(
        "--duration", type=float, default=None, help="sim seconds to run (default: the scenario's)"
    )
    parser.add_argument("--params-file", help="parameters YAML keyed by node name")
    parser.add_argument(
        "--nodes",
        default=None,
        help="decision-support nodes to start with the simulator (default: "
        f"{','.join(NODES)}; with --replay: {','.join(REPLAY_NODES)})",
    )
    parser.add_argument(
        "--replay",
        metavar="FILE",
        help="replay recorded state vectors (CSV, JSON, JSON.gz, Parquet: OpenSky/traffic "
        "columns) instead of running the simulator",
    )
    parser.add_argument(
        "--origin",
        metavar="LAT,LON[,H]",
        help="with --replay: the map frame's origin [deg, deg, m] (default: the recording's "
        "centre)",
    )
    parser.add_argument(
        "--no-record", dest="record", action="store_false", help="do not record a rosbag2 (MCAP)"
    )
    parser.add_argument(
        "--progress-period", type=float, default=5.0, help="wall seconds between progress lines"
    )
    parser.add_argument("--output", help="output folder (default: output/demo-<date>-<time>)")
    sys.exit(run(parser.parse_args(argv)))


if __name__ == "__main__":
    main()
