"""The demo: runs the decision-support graph on a scenario, each node in its own process.

Works without the ROS command line: executables are found the way ``ros2 run`` finds
them (``<prefix>/lib/<package>/<executable>`` through the ament index), parameters come
from atm_bringup's ``config/atm_params.yaml``. Every node's log goes to the output
folder and, tidied, to the terminal; Ctrl-C stops every process cleanly.
"""

from __future__ import annotations

import argparse
import datetime
import os
import re
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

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
    return f"[{match['node']}] {level}{line[match.end():]}"


def graph_nodes(arguments: argparse.Namespace) -> list[NodeSpec]:
    """The nodes the demo starts."""
    simulator: dict[str, object] = {"seed": arguments.seed}
    if arguments.scenario:
        simulator["scenario"] = str(Path(arguments.scenario).resolve())
    if arguments.real_time_factor is not None:
        simulator["real_time_factor"] = arguments.real_time_factor
    if arguments.duration is not None:
        simulator["duration"] = arguments.duration
    return [NodeSpec("atm_sim", "simulator", simulator)]


def stop(processes: dict[str, subprocess.Popen], timeout: float = 10.0) -> None:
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


def run(arguments: argparse.Namespace) -> int:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    output = Path(arguments.output or Path("output") / datetime.datetime.now().strftime("demo-%Y%m%d-%H%M%S"))
    output.mkdir(parents=True, exist_ok=True)
    params_file = Path(arguments.params_file or Path(get_package_share_directory("atm_bringup")) / "config"
                       / "atm_params.yaml")
    processes: dict[str, subprocess.Popen] = {}
    logs = {}
    selector = selectors.DefaultSelector()
    interrupted = False

    def on_sigint(signum, frame) -> None:  # noqa: ARG001
        nonlocal interrupted
        interrupted = True

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        for spec in graph_nodes(arguments):
            process = subprocess.Popen(spec.command(params_file), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                       start_new_session=True, text=True, bufsize=1)
            processes[spec.executable] = process
            logs[spec.executable] = open(output / f"{spec.executable}.log", "w")
            selector.register(process.stdout, selectors.EVENT_READ, spec.executable)
            print(f"[demo] started {spec.package} {spec.executable} (pid {process.pid})", flush=True)
        simulator = processes["simulator"]
        while not interrupted and simulator.poll() is None:
            for key, _ in selector.select(timeout=0.2):
                line = key.fileobj.readline()
                if not line:
                    selector.unregister(key.fileobj)
                    continue
                logs[key.data].write(line)
                print(tidy(line.rstrip("\n")), flush=True)
        if interrupted:
            print("[demo] interrupted: stopping every node", flush=True)
        stop(processes)
        for process_name, process in processes.items():
            rest = process.stdout.read() if process.stdout else ""
            for line in rest.splitlines():
                logs[process_name].write(line + "\n")
                print(tidy(line), flush=True)
    finally:
        signal.signal(signal.SIGINT, previous)
        stop(processes)
        for log in logs.values():
            log.close()
    codes = {name: process.returncode for name, process in processes.items()}
    print(f"[demo] exit codes: {codes}", flush=True)
    print(f"[demo] output folder: {output.resolve()}", flush=True)
    return 0 if all(code == 0 for code in codes.values()) else 1


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario YAML file (default: the embedded default scenario)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the simulator")
    parser.add_argument("--real-time-factor", type=float, default=None,
                        help="sim seconds per wall second (default from the params file: 60)")
    parser.add_argument("--duration", type=float, default=None, help="sim seconds to run (default: the scenario's)")
    parser.add_argument("--params-file", help="parameters YAML keyed by node name")
    parser.add_argument("--output", help="output folder (default: output/demo-<date>-<time>)")
    sys.exit(run(parser.parse_args(argv)))


if __name__ == "__main__":
    main()
