"""Readiness of the graph's nodes, read from /diagnostics, and the ``wait_for_nodes`` executable.

Every decision node (and the recorder) publishes a status on ``/diagnostics`` every second
whose ``ready`` value (``atm_common.ros_common.READY_KEY``) is "true" once it serves:
reach_avoid with its conflict table loaded, trajectory_planner with its planning processes
up, runway_manager once its terminal area is read, the recorder once its bag is open. The
status is named "<package>: <node>". The demo, ``atm.launch.py`` and the tests wait on
this, never on log text.

``wait_for_nodes NODE... [--timeout S]`` exits 0 as soon as every named node has said it
is ready, 1 when the timeout passes first (naming the nodes still missing), 130 on SIGINT.
``atm.launch.py`` starts the simulator when it exits 0.
"""

from __future__ import annotations

import argparse
import sys
import time

from atm_common.ros_common import READY_KEY

DEFAULT_TIMEOUT = 300.0  # wall seconds (a first run builds the conflict probe in about 20-60 s)


def status_node(status) -> str:
    """The node a diagnostic status is about ("atm_reach: reach_avoid" -> "reach_avoid")."""
    return status.name.rsplit(": ", 1)[-1]


class ReadinessWatch:
    """The latest ready value of every node seen on /diagnostics (feed it DiagnosticArray
    messages)."""

    def __init__(self) -> None:
        self.ready: dict[str, bool] = {}

    def on_diagnostics(self, message) -> None:
        for status in message.status:
            for pair in status.values:
                if pair.key == READY_KEY:
                    self.ready[status_node(status)] = pair.value == "true"

    def missing(self, names) -> list[str]:
        """The named nodes not (yet) ready."""
        return [name for name in names if not self.ready.get(name, False)]


def wait_for_nodes(names: list[str], timeout: float) -> int:
    """Exit code of ``wait_for_nodes``: 0 when every node of ``names`` is ready within ``timeout``
    wall seconds."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node

    rclpy.init()
    node = Node("wait_for_nodes")
    logger = node.get_logger()
    watch = ReadinessWatch()
    node.create_subscription(DiagnosticArray, "/diagnostics", watch.on_diagnostics, 50)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + timeout
    code = 1
    try:
        while rclpy.ok() and watch.missing(names) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.2)
        missing = watch.missing(names)
        if not missing:
            logger.info(f"ready: {', '.join(names)}")
            code = 0
        else:
            logger.error(f"not ready after {timeout:.0f} s: {', '.join(missing)}")
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_bringup wait_for_nodes NODE... [--timeout S]``."""
    import rclpy.utilities

    parser = argparse.ArgumentParser(prog="wait_for_nodes", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "nodes",
        nargs="+",
        help="node names (reach_avoid, trajectory_planner, runway_manager, ...)",
    )
    parser.add_argument(
        "--timeout", type=float, default=DEFAULT_TIMEOUT, help="wall seconds to wait at most"
    )
    command_line = sys.argv if argv is None else ["wait_for_nodes", *argv]
    arguments = parser.parse_args(rclpy.utilities.remove_ros_args(command_line)[1:])
    raise SystemExit(wait_for_nodes(arguments.nodes, arguments.timeout))


if __name__ == "__main__":
    main()
