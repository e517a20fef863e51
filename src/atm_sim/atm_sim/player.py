"""ROS 2 node `player`: plays a recorded bag back onto its topics on sim time.

What ``ros2 bag play --clock`` does, without rosbag2, for the rosbag2 folders (or bare
``.mcap`` files) that ``atm_bringup``'s recorder writes:

* ``/clock`` (rosgraph_msgs/Clock) follows the bag's timestamps: before every message
  whose timestamp is later than the last clock, and every ``CLOCK_PERIOD`` wall seconds
  in between (interpolated), so nodes run with ``use_sim_time:=true`` see sim time move
  as it did when recorded. The recorded ``/clock`` topic is not replayed: the player's
  own clock stands in for it.
* ``rate`` sim seconds pass per wall second (0 = as fast as possible); ``start_offset``
  skips that many sim seconds from the bag's start (the last message before it of each
  latched topic is published at the start, so latched state is what it was then);
  ``loop`` starts again at the end (sim time jumps back).
* Each topic gets a publisher with its recorded QoS: topics whose recorded publishers all
  offered transient_local durability are latched again (reliable, transient_local,
  depth 1: a late subscriber gets the latest message), the others reliable (best effort
  when every recorded publisher was) with a queue of ``STREAM_DEPTH``. Messages go out as
  recorded, serialized bytes (no deserialisation).
* ``delay`` wall seconds pass between creating the publishers and the first message, so
  that DDS discovery can match the subscribers first (volatile data published before a
  subscriber is matched is lost).

The node exits 0 at the end of the bag (without ``loop``) or on SIGINT; a missing,
damaged or unreadable bag, or a ``start_offset`` past its end, is an error line and exit
code 2.

Run it with ``install/lib/atm_sim/player --ros-args -p bag:=run.bag -p rate:=60.0``
(``ros2 run atm_sim player ...`` on a ROS 2 install).
"""

from __future__ import annotations

import fnmatch
import importlib
import signal
import struct
import time
from dataclasses import dataclass

import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import Connection, QosDurability, QosReliability
from rosbags.rosbag2 import Reader, ReaderError
from rosgraph_msgs.msg import Clock as ClockMessage

from atm_common.ros_common import LATCHED, STREAM, parameter_descriptor
from atm_common.units import format_clock

CLOCK_TOPIC = "/clock"
# wall seconds between /clock messages while waiting for the next message
CLOCK_PERIOD = 0.02
STREAM_DEPTH = 200  # publisher queue of non-latched topics: a burst of commands fits
NANOSECONDS = 1_000_000_000


class BagError(Exception):
    """The bag cannot be played (missing, damaged, not a rosbag2/MCAP recording, bad offset)."""


def _patterns(value) -> list[str]:
    """A parameter given as a comma-separated string or as a string array -> patterns."""
    items = value.split(",") if isinstance(value, str) else list(value or [])
    return [item.strip() for item in items if item and item.strip()]


def playback_qos(connection: Connection) -> QoSProfile:
    """The publisher QoS of a recorded topic (see the module docstring)."""
    offered = list(getattr(connection.ext, "offered_qos_profiles", []) or [])
    if offered and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered):
        return LATCHED
    best_effort = bool(offered) and all(
        q.reliability == QosReliability.BEST_EFFORT for q in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=STREAM_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else STREAM.reliability,
        durability=DurabilityPolicy.VOLATILE,
    )


def message_class(msgtype: str):
    """The Python class of ``"package/msg/Type"``."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def clock_message(nanoseconds: int) -> ClockMessage:
    return ClockMessage(
        clock=Time(sec=nanoseconds // NANOSECONDS, nanosec=nanoseconds % NANOSECONDS)
    )


@dataclass
class PlayedTopic:
    """A recorded connection and the publisher that plays it."""

    connection: Connection
    publisher: Publisher
    latched: bool
    count: int = 0


class PlayerNode(Node):
    """The player; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("player", **kwargs)
        self.declare_parameter(
            "bag",
            "",
            parameter_descriptor("rosbag2 folder (or .mcap file) to play", read_only=True),
        )
        self.declare_parameter(
            "rate",
            1.0,
            parameter_descriptor(
                "Sim seconds per wall second; 0 = as fast as possible",
                read_only=True,
                low=0.0,
                high=1.0e6,
            ),
        )
        topics = parameter_descriptor(
            "Topics to play: names or shell-style patterns, comma-separated or a string array; "
            "empty = all",
            read_only=True,
        )
        topics.dynamic_typing = True
        self.declare_parameter("topics", "", topics)
        self.declare_parameter(
            "start_offset",
            0.0,
            parameter_descriptor(
                "Sim seconds after the bag's start to begin at [s]",
                read_only=True,
                low=0.0,
                high=1.0e9,
            ),
        )
        self.declare_parameter(
            "loop", False, parameter_descriptor("Start again at the end", read_only=True)
        )
        self.declare_parameter(
            "delay",
            1.0,
            parameter_descriptor(
                "Wall seconds between creating the publishers and the first message (discovery) "
                "[s]",
                read_only=True,
                low=0.0,
                high=600.0,
            ),
        )
        self.rate = float(self.get_parameter("rate").value)
        self.loop = bool(self.get_parameter("loop").value)
        self.delay = float(self.get_parameter("delay").value)
        topics = _patterns(self.get_parameter("topics").value)
        path = str(self.get_parameter("bag").value)
        if not path:
            raise BagError("no bag given (parameter 'bag')")
        try:
            self.reader = Reader(path)
            self.reader.open()
        except (ReaderError, OSError, ValueError, KeyError, struct.error) as error:
            raise BagError(f"cannot read bag {path}: {type(error).__name__}: {error}") from None
        self.path = path
        self.start = self.reader.start_time + int(
            round(float(self.get_parameter("start_offset").value) * NANOSECONDS)
        )
        if self.reader.message_count == 0:
            raise BagError(f"bag {path} holds no messages")
        if self.start >= self.reader.end_time:
            raise BagError(
                f"start_offset {self.get_parameter('start_offset').value:g} s is past the bag's "
                "end "
                f"({self.reader.duration / NANOSECONDS:.1f} s)"
            )

        self.clock_pub = self.create_publisher(ClockMessage, CLOCK_TOPIC, STREAM)
        self.played: dict[int, PlayedTopic] = {}
        for connection in self.reader.connections:
            if connection.topic == CLOCK_TOPIC:
                continue
            if topics and not any(
                fnmatch.fnmatchcase(connection.topic, pattern) for pattern in topics
            ):
                continue
            try:
                cls = message_class(connection.msgtype)
            except (ImportError, AttributeError, ValueError) as error:
                self.get_logger().warning(
                    f"{connection.topic} ({connection.msgtype}) not played: {error}"
                )
                continue
            qos = playback_qos(connection)
            self.played[connection.id] = PlayedTopic(
                connection,
                self.create_publisher(cls, connection.topic, qos),
                qos.durability == DurabilityPolicy.TRANSIENT_LOCAL,
            )
        self._last_clock = -1
        latched = sorted({p.connection.topic for p in self.played.values() if p.latched})
        self.get_logger().info(
            f"playing {path}: {sum(p.connection.msgcount for p in self.played.values())} messages "
            "on "
            f"{len({p.connection.topic for p in self.played.values()})} topics, sim "
            f"{format_clock(self.start / NANOSECONDS)} to "
            f"{format_clock(self.reader.end_time / NANOSECONDS)}, "
            f"{'as fast as possible' if self.rate == 0 else f'{self.rate:g}x real time'}"
            f"{', looping' if self.loop else ''}; latched: {', '.join(latched) or 'none'}"
        )

    def _publish_clock(self, nanoseconds: int) -> None:
        if nanoseconds != self._last_clock:
            self.clock_pub.publish(clock_message(nanoseconds))
            self._last_clock = nanoseconds

    def play(self, stopping: list) -> None:
        """Play the bag (again and again with ``loop``) until its end or until ``stopping`` is not
        empty."""
        waited_until = time.monotonic() + self.delay
        while not stopping and time.monotonic() < waited_until:
            time.sleep(CLOCK_PERIOD)
        passes = 0
        while not stopping:
            wall = time.monotonic()
            sent = self._play_once(stopping)
            passes += 1
            self.get_logger().info(
                f"{'stopped' if stopping else 'end of the bag'}: {sent} messages in "
                f"{time.monotonic() - wall:.1f} s wall"
                + (f" (pass {passes})" if self.loop else "")
            )
            if not self.loop:
                break

    def _play_once(self, stopping: list) -> int:
        connections = [p.connection for p in self.played.values()]
        latched = [p.connection for p in self.played.values() if p.latched]
        # Latched topics start from the state they had at the start point.
        initial: dict[int, bytes] = {}
        if self.start > self.reader.start_time and latched:
            for connection, _, data in self._messages(latched, stop=self.start):
                initial[connection.id] = data
        self._last_clock = -1
        self._publish_clock(self.start)
        sent = 0
        for connection_id, data in initial.items():
            self.played[connection_id].publisher.publish(data)
            sent += 1
        anchor_wall, anchor_sim = time.monotonic(), self.start
        for connection, stamp, data in self._messages(connections, start=self.start):
            if self.rate > 0:
                due = anchor_wall + (stamp - anchor_sim) / (self.rate * NANOSECONDS)
                while not stopping:
                    remaining = due - time.monotonic()
                    if remaining <= 0:
                        break
                    time.sleep(min(remaining, CLOCK_PERIOD))
                    elapsed = int((time.monotonic() - anchor_wall) * self.rate * NANOSECONDS)
                    self._publish_clock(min(stamp, anchor_sim + elapsed))
            if stopping:
                break
            self._publish_clock(max(stamp, self._last_clock))
            self.played[connection.id].publisher.publish(data)
            sent += 1
        return sent

    def _messages(
        self, connections: list[Connection], start: int | None = None, stop: int | None = None
    ):
        """The bag's messages in time order as bytes; a damaged file is a BagError."""
        try:
            for connection, stamp, data in self.reader.messages(
                connections=connections, start=start, stop=stop
            ):
                yield connection, stamp, bytes(data)
        except (ReaderError, OSError, ValueError, KeyError, struct.error) as error:
            raise BagError(
                f"bag {self.path} is damaged: {type(error).__name__}: {error}"
            ) from None

    def destroy_node(self) -> None:
        reader = getattr(self, "reader", None)
        if reader is not None and reader.is_open:
            reader.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_sim player``."""
    # SIGINT and SIGTERM raise a flag checked between messages: playback stops cleanly.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopping: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, frame: stopping.append(number))
    node = None
    try:
        node = PlayerNode()
        node.play(stopping)
    except BagError as error:
        rclpy.logging.get_logger("player").fatal(str(error))
        raise SystemExit(2) from None
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
