"""Helpers of the node integration tests: start nodes as ROS would, listen to topics."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from ament_index_python.packages import get_package_prefix
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile


def executable(package: str, name: str) -> Path:
    """Where ``ros2 run package name`` finds the executable: <prefix>/lib/<package>/<name>."""
    path = Path(get_package_prefix(package)) / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"{path} is not an executable; run `make setup`")
    return path


def ros_args(parameters: dict[str, Any]) -> list[str]:
    arguments = ["--ros-args"]
    for key, value in parameters.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        arguments += ["-p", f"{key}:={value}"]
    return arguments


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``predicate`` every 50 ms until it holds; AssertionError naming ``what`` after
    ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    if not predicate():
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


class NodeProcess:
    """A node in its own process group, its output in a log file; stopped with SIGINT."""

    def __init__(
        self,
        package: str,
        name: str,
        parameters: dict[str, Any],
        log_path: Path,
        arguments: tuple[str, ...] = (),
    ) -> None:
        """``arguments``: more ROS arguments after the parameters (e.g. ``-r __ns:=/east``)."""
        self.log_path = log_path
        self._log = open(log_path, "w")
        self.process = subprocess.Popen(
            [str(executable(package, name)), *ros_args(parameters), *arguments],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 15.0) -> int:
        """SIGINT the process group, wait, and return the exit code (kill if it hangs)."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self._log.close()
        return self.process.returncode

    def output(self) -> str:
        """Everything the node has written so far (also after :meth:`stop`)."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def wait_for_output(self, text: str, timeout: float) -> None:
        """Wait until ``text`` is in the node's output; AssertionError with the output's tail if
        the node exits first or ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while text not in self.output():
            assert self.running(), f"{self.log_path.name} exited early:\n{self.output()[-3000:]}"
            assert time.monotonic() < deadline, (
                f"timed out after {timeout:.0f} s waiting for {text!r} in "
                f"{self.log_path.name}:\n{self.output()[-3000:]}"
            )
            time.sleep(0.1)


class Listener:
    """An rclpy node on its own context and executor thread that records messages by topic."""

    def __init__(self, name: str = "test_listener") -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.messages: dict[str, list] = defaultdict(list)
        self._lock = threading.Lock()
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context was shut down while spinning
                break

    def subscribe(self, message_type, topic: str, qos: QoSProfile | int = 10) -> None:
        def record(message) -> None:
            with self._lock:
                self.messages[topic].append(message)

        self.node.create_subscription(message_type, topic, record, qos)

    def received(self, topic: str) -> list:
        with self._lock:
            return list(self.messages[topic])

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        wait_for(predicate, timeout, what)

    def close(self) -> None:
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def call_service(client, request, timeout: float = 10.0):
    """Call a service from a Listener's client and wait for the response (its executor spins
    it)."""
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise AssertionError(f"service call timed out after {timeout:.0f} s")
        time.sleep(0.005)
    return future.result()


def set_parameters(listener: Listener, node: str, **values: bool | int | float | str) -> None:
    """Set parameters of the running node ``node`` through its parameter service; AssertionError if
    refused."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = listener.node.create_client(SetParameters, f"/{node}/set_parameters")
    assert client.wait_for_service(timeout_sec=15.0), (
        f"the parameter service of {node} did not appear"
    )
    request = SetParameters.Request(
        parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()
        ]
    )
    for result in call_service(client, request).results:
        assert result.successful, result.reason


def wait_ready(listener: Listener, names: list[str], timeout: float) -> None:
    """Wait until each named node's /diagnostics status says it is ready (``listener`` subscribes
    /diagnostics)."""
    from atm_bringup.readiness import ReadinessWatch

    def ready() -> bool:
        watch = ReadinessWatch()
        for message in listener.received("/diagnostics"):
            watch.on_diagnostics(message)
        return not watch.missing(names)

    listener.wait_for(ready, timeout, f"{', '.join(names)} ready on /diagnostics")


def latest_status(listener: Listener, name: str) -> dict[str, str]:
    """The key-value pairs of the latest /diagnostics status named ``name`` ("atm_reach:
    reach_avoid"), {} if none."""
    for array in reversed(listener.received("/diagnostics")):
        for status in array.status:
            if status.name == name:
                return {pair.key: pair.value for pair in status.values}
    return {}


def advisories_at(listener: Listener, stamp: float) -> list | None:
    """The advisories of the snapshot stamped ``stamp`` [s] once published on /conflict_advisories,
    else None."""
    for message in reversed(listener.received("/conflict_advisories")):
        if abs(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec - stamp) < 1e-6:
            return message.advisories
    return None
