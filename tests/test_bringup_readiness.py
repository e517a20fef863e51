"""Readiness on /diagnostics, ``wait_for_nodes``, and the graph launch's life cycle.

* Each node's /diagnostics status carries ``ready``; ``wait_for_nodes`` exits 0 once the
  named nodes are ready and 1, naming them, when they are not within its time-out.
* Where ``launch_ros`` is importable (a ROS 2 installation), ``atm.launch.py`` is run as
  ``ros2 launch`` runs it: it ends by itself when the simulator ends its scenario (exit
  code 0), and exits non-zero, naming the node, when a node fails at start.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ros_helpers import NodeProcess, executable

from atm_bringup.readiness import ReadinessWatch, status_node

pytestmark = pytest.mark.e2e

DATA = Path(__file__).parent / "data"


def array(*statuses: tuple[str, str]) -> DiagnosticArray:
    return DiagnosticArray(
        status=[
            DiagnosticStatus(name=name, values=[KeyValue(key="ready", value=value)])
            for name, value in statuses
        ]
    )


def test_readiness_watch_keeps_the_latest_value_per_node():
    watch = ReadinessWatch()
    assert status_node(DiagnosticStatus(name="atm_reach: reach_avoid")) == "reach_avoid"
    watch.on_diagnostics(
        array(("atm_reach: reach_avoid", "false"), ("atm_runway: runway_manager", "true"))
    )
    assert watch.missing(["reach_avoid", "runway_manager", "trajectory_planner"]) == [
        "reach_avoid",
        "trajectory_planner",
    ]
    watch.on_diagnostics(array(("atm_reach: reach_avoid", "true")))
    assert watch.missing(["reach_avoid", "runway_manager"]) == []
    watch.on_diagnostics(array(("atm_reach: reach_avoid", "false")))  # a node can stop serving
    assert watch.missing(["reach_avoid"]) == ["reach_avoid"]


def test_wait_for_nodes_returns_when_ready_and_names_who_is_not(tmp_path):
    """runway_manager on sim time with no /clock at all still says it is ready (diagnostics on the
    wall clock)."""
    manager = NodeProcess(
        "atm_runway", "runway_manager", {"use_sim_time": True}, tmp_path / "runway_manager.log"
    )
    wait = [str(executable("atm_bringup", "wait_for_nodes"))]
    try:
        ready = subprocess.run(
            [*wait, "runway_manager", "--timeout", "120"],
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert ready.returncode == 0, ready.stdout + ready.stderr
        missing = subprocess.run(
            [*wait, "runway_manager", "no_such_node", "--timeout", "10"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert missing.returncode == 1
        # The nodes still missing are named (runway_manager too if a busy machine had not
        # discovered it yet).
        line = next(
            (
                line
                for line in (missing.stdout + missing.stderr).splitlines()
                if "not ready after 10 s: " in line
            ),
            "",
        )
        assert "no_such_node" in line.split("not ready after 10 s: ")[-1], (
            missing.stdout + missing.stderr
        )
    finally:
        assert manager.stop() == 0, manager.output()[-2000:]


LAUNCH = """
import sys
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import AnyLaunchDescriptionSource
path = get_package_share_directory("atm_bringup") + "/launch/atm.launch.py"
arguments = [tuple(a.split(":=", 1)) for a in sys.argv[1:]]
service = LaunchService(argv=sys.argv[1:], noninteractive=True)
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(AnyLaunchDescriptionSource(path),
                                                                               launch_arguments=arguments)]))
sys.exit(service.run())
"""


def launch(*arguments: str, timeout: float) -> subprocess.CompletedProcess:
    """``ros2 launch atm_bringup atm.launch.py ARGUMENTS`` (the launch API directly without the
    ros2 command)."""
    if shutil.which("ros2"):
        command = ["ros2", "launch", "atm_bringup", "atm.launch.py", *arguments]
    else:
        command = [sys.executable, "-c", LAUNCH, *arguments]
    return subprocess.run(
        command, capture_output=True, text=True, timeout=timeout, env=dict(os.environ)
    )


@pytest.mark.skipif(
    importlib.util.find_spec("launch_ros") is None, reason="launch_ros is not installed here"
)
def test_launched_graph_ends_with_the_scenario_and_fails_when_a_node_fails():
    finished = launch(f"scenario:={DATA / 'small_scenario.yaml'}", timeout=600)
    output = finished.stdout + finished.stderr
    assert finished.returncode == 0, output[-3000:]
    assert output.index("wait_for_nodes]: ready") < output.index("[simulator-"), (
        "the simulator started first"
    )
    simulator_done = output.index("]: process has finished cleanly", output.index("[simulator-"))
    assert "sending signal 'SIGINT' to process[runway_manager" in output[simulator_done:], (
        "the graph shut down"
    )
    failed = launch("scenario:=/nonexistent.yaml", timeout=300)
    output = failed.stdout + failed.stderr
    assert failed.returncode != 0, output[-3000:]
    assert "runway_manager exited with code 2" in output
