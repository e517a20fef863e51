"""What every node of the graph shares: QoS profiles, parameter descriptors, throttled warnings, input age,
and the clock jumping back (a restarted simulator, a looping recording)."""

from __future__ import annotations

import math
import time

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: Data a late joiner must get (tables, the latest forecast, plan or schedule).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: State streams.
STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: Aircraft commands: bursts of a few hundred must not overwrite each other.
COMMANDS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


#: [s] an input stamped further behind the node's clock than this is stale: it is used, flagged and counted.
STALE_INPUT_AGE = 60.0


def stamp_age(node, stamp) -> float:
    """How far ``stamp`` (builtin_interfaces/Time) lies behind ``node``'s clock [s]; negative when ahead of it."""
    return node.get_clock().now().nanoseconds * 1e-9 - (stamp.sec + stamp.nanosec * 1e-9)


#: [s] a clock that jumps back by more than this has restarted: every node clears its traffic state.
CLOCK_RESET_JUMP = 1.0


def on_clock_reset(node, callback, threshold: float = CLOCK_RESET_JUMP) -> JumpHandle:
    """Call ``callback(jump_seconds)`` whenever ``node``'s clock jumps back by more than ``threshold`` [s].

    With sim time that is a /clock going back: a simulator restarted, or a recording played
    again from its start. ``jump_seconds`` is negative. The callback runs on the thread that
    takes /clock in (an executor's); keep the returned handle for as long as it should be called.
    """

    def after_jump(jump: TimeJump) -> None:
        callback(jump.delta.nanoseconds * 1e-9)

    limit = JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-int(threshold * 1e9)),
                          on_clock_change=False)
    return node.get_clock().create_jump_callback(limit, post_callback=after_jump)


def parameter_descriptor(description: str, read_only: bool = False, low: float | None = None,
                         high: float | None = None, integer: bool = False) -> ParameterDescriptor:
    """A ParameterDescriptor with a description and, given ``low``/``high``, a range (integer or float)."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None and integer:
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    elif low is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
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
