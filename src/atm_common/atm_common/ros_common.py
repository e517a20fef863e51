"""What every node of the graph shares: QoS profiles, parameter descriptors, throttled warnings,
input age, the clock jumping back (a restarted simulator, a looping recording), the node's
status on /diagnostics (``node_diagnostics``), and the process around a node (``run_node``)."""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Mapping
from typing import TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: Data a late joiner must get (tables, the latest forecast, plan or schedule).
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
#: State streams.
STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: Aircraft commands: bursts of a few hundred must not overwrite each other.
COMMANDS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


#: Key of a node's /diagnostics status that says whether it serves ("true") or is still starting
#: ("false").
READY_KEY = "ready"


def status_name(node) -> str:
    """The node as /diagnostics names it: its fully qualified name without the leading "/"
    ("reach_avoid" in the root namespace, "east/reach_avoid" in namespace /east)."""
    return node.get_fully_qualified_name().lstrip("/")


def node_diagnostics(
    node, package: str, level: int, message: str, values: Mapping[str, str], stamp
) -> DiagnosticArray:
    """The one status a node of the graph publishes on /diagnostics.

    Args:
        node: the node (its fully qualified name names the status: ``"<package>: <name>"``).
        package: the node's package (also the status's hardware_id).
        level: ``DiagnosticStatus.OK``, ``WARN`` or ``ERROR``.
        message: one line on the node's state.
        values: key -> text; a node that serves includes ``READY_KEY``.
        stamp: the header's stamp (builtin_interfaces/Time).
    """
    status = DiagnosticStatus(
        level=level,
        name=f"{package}: {status_name(node)}",
        hardware_id=package,
        message=message,
        values=[KeyValue(key=key, value=value) for key, value in values.items()],
    )
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array


class CoalescingWorker:
    """One worker thread that runs ``job`` on request, one run at a time, off the executor.

    Requests made while a run is pending join it; a request made while a run is under way
    queues one more run after it. ``job`` gets the reasons of every request it serves, in
    order. An exception escaping ``job`` goes to ``on_error`` and the worker goes on.
    """

    def __init__(
        self,
        name: str,
        job: Callable[[list[str]], None],
        on_error: Callable[[Exception], None],
    ) -> None:
        self._job = job
        self._on_error = on_error
        self._condition = threading.Condition()
        self._reasons: list[str] = []
        self._busy = False
        self._stopping = False
        #: requests that joined a pending or running one
        self.coalesced = 0
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    @property
    def stopping(self) -> bool:
        return self._stopping

    def request(self, reason: str) -> None:
        """Ask for a run (joins one already pending or running)."""
        with self._condition:
            if self._reasons or self._busy:
                self.coalesced += 1
            self._reasons.append(reason)
            self._condition.notify()

    def stop(self, timeout: float = 10.0) -> None:
        """No further runs; wait up to ``timeout`` s for the one under way."""
        with self._condition:
            self._stopping = True
            self._condition.notify_all()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=timeout)

    def _loop(self) -> None:
        while True:
            with self._condition:
                self._condition.wait_for(lambda: bool(self._reasons) or self._stopping)
                if self._stopping:
                    return
                reasons, self._reasons = self._reasons, []
                self._busy = True
            try:
                self._job(reasons)
            except Exception as error:  # noqa: BLE001 - reported; the worker serves on
                self._on_error(error)
            finally:
                with self._condition:
                    self._busy = False


#: [s] an input stamped further behind the node's clock than this is stale: it is used, flagged and
#: counted.
STALE_INPUT_AGE = 60.0


def stamp_age(node, stamp) -> float:
    """How far ``stamp`` (builtin_interfaces/Time) lies behind ``node``'s clock [s]; negative when
    ahead of it."""
    return node.get_clock().now().nanoseconds * 1e-9 - (stamp.sec + stamp.nanosec * 1e-9)


#: [s] a clock that jumps back by more than this has restarted: every node clears its traffic
#: state.
CLOCK_RESET_JUMP = 1.0


def on_clock_reset(node, callback, threshold: float = CLOCK_RESET_JUMP) -> JumpHandle:
    """Call ``callback(jump_seconds)`` whenever ``node``'s clock jumps back by more than
    ``threshold`` [s].

    With sim time that is a /clock going back: a simulator restarted, or a recording played
    again from its start. ``jump_seconds`` is negative. The callback runs on the thread that
    takes /clock in (an executor's); keep the returned handle for as long as it should be called.
    """

    def after_jump(jump: TimeJump) -> None:
        callback(jump.delta.nanoseconds * 1e-9)

    limit = JumpThreshold(
        min_forward=None,
        min_backward=Duration(nanoseconds=-int(threshold * 1e9)),
        on_clock_change=False,
    )
    return node.get_clock().create_jump_callback(limit, post_callback=after_jump)


def parameter_descriptor(
    description: str,
    read_only: bool = False,
    low: float | None = None,
    high: float | None = None,
    integer: bool = False,
) -> ParameterDescriptor:
    """A ParameterDescriptor with a description and, given ``low``/``high``, a range (integer or
    float)."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None and high is None:
        raise ValueError(f"parameter {description!r}: a range needs both low and high")
    if low is not None and high is not None and integer:
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    elif low is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=low, to_value=high, step=0.0)
        ]
    return descriptor


class ThrottledWarnings:
    """Warning lines keyed by what they are about: a line is repeated at most every ``period``
    wall seconds unless its text changes (rclpy's throttle would also hide a changed text)."""

    def __init__(self, logger, period: float = 10.0) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[str, tuple[str, float]] = {}

    def __call__(self, key: str, text: str) -> None:
        last_text, last_time = self._last.get(key, ("", -math.inf))
        now = time.monotonic()
        if text != last_text or now - last_time >= self._period:
            self._logger.warning(text)
            self._last[key] = (text, now)


NodeT = TypeVar("NodeT", bound=Node)


def run_node(
    name: str,
    make_node: Callable[[], NodeT],
    args: list[str] | None = None,
    *,
    make_executor: Callable[[], Executor] = SingleThreadedExecutor,
    finished: Callable[[NodeT], bool] | None = None,
    startup_errors: tuple[type[BaseException], ...] = (ValueError, ParameterException),
) -> None:
    """The process of one node: start it, spin it until shutdown, stop it cleanly.

    * ``make_node()`` raising one of ``startup_errors`` (a parameter out of range, a bad
      scenario or table file) is one FATAL line naming the problem and exit code 2.
    * Spins until SIGINT/SIGTERM, an external shutdown, or ``finished(node)`` holding.
    * A SIGINT that arrives while the node is stopping is ignored: Ctrl-C under
      ``ros2 launch`` reaches every node and launch itself, which then sends its own, and
      the second one must not cut the clean-up short (exit code 0, no traceback).

    Args:
        name: the node's name, for the FATAL line's logger.
        make_node: builds the node (after ``rclpy.init``).
        args: command-line arguments for ``rclpy.init``.
        make_executor: builds the executor that spins it.
        finished: checked between spins; True ends the process (exit code 0).
        startup_errors: exceptions of ``make_node`` that are start-up errors.
    """
    rclpy.init(args=args)
    node: NodeT | None = None
    executor = make_executor()
    try:
        try:
            node = make_node()
        except startup_errors as error:
            rclpy.logging.get_logger(name).fatal(f"cannot start: {error}")
            raise SystemExit(2) from None
        executor.add_node(node)
        while rclpy.ok() and not (finished is not None and finished(node)):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT shut the context down while a callback was publishing: a clean stop.
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
