"""ROS 2 node `recorder`: records the graph's topics into a rosbag2 folder in MCAP storage.

What ``ros2 bag record -s mcap`` does, without rosbag2: the folder holds
``<name>.mcap`` and ``metadata.yaml`` (rosbag2 format version 9), readable by
``rosbags.rosbag2.Reader``, Foxglove and ``ros2 bag info``/``play`` on a ROS 2 install.

* Topics are discovered every ``DISCOVERY_PERIOD`` wall seconds: every topic with a
  publisher (``topics`` empty) or the ones matching ``topics``, less those matching
  ``exclude`` (exact names or shell-style patterns such as ``/reach/*``). Hidden topics
  (a name token starting with ``_``, such as action internals) are recorded only when
  ``topics`` names them, as rosbag2 does.
* Each topic is subscribed raw (serialized CDR, written as received). When every
  publisher of a topic offers transient_local durability, the subscription is
  transient_local too, so latched data published before the recorder joined (the
  forecast, the schedule, the plan) is still recorded. The publishers' offered QoS
  profiles go into the metadata and the MCAP channels (``offered_qos_profiles``), so a
  player can latch those topics again.
* Message definitions (the MCAP schemas) come from the installed interface packages
  through the ament index (``share/<package>/msg/<Type>.msg``, so ``atm_msgs`` is found
  wherever it is installed), and from rosbags' Jazzy type store for a type whose package
  ships no ``.msg`` file.
* Timestamps are receive times on the node clock. With ``use_sim_time:=true`` (as every
  node of the graph runs) that is sim time: a message received at wall time w is stamped
  with the sim time of the last ``/clock`` message received no later than w (the recorder
  follows ``/clock`` from its start, before any topic is discovered; a recorded ``/clock``
  message is stamped with the time it carries). Both reception times come from the
  middleware (``received_timestamp``), so the stamps do not depend on how far behind the
  executor's queues are; messages wait until a later
  ``/clock`` settles their sim time (at most ``HOLD_LIMIT`` wall seconds: a clock that
  stops means sim time stands still) and are written in the order received, so the
  stamps are monotone as long as ``/clock`` is. A message received before the first
  ``/clock`` is stamped with that first sim time: it was received no later than then, and
  stamping it 0 (the ROS clock before any ``/clock``) would put it hours of sim time before
  the rest of the recording. If no ``/clock`` arrives at all, the held messages are
  written with their system-clock receive times when the recorder stops, with a warning.
  Without ``use_sim_time`` the stamps are the system-clock receive times.
* SIGINT (or SIGTERM) closes the bag: every message received is written, then the MCAP
  summary and ``metadata.yaml``; the exit code is 0. Written chunks are flushed to disk
  every ``FLUSH_PERIOD`` wall seconds, so a killed recorder leaves a file that
  ``mcap recover`` can repair.

Run it with ``install/lib/atm_bringup/recorder --ros-args -p use_sim_time:=true -p
output:=run.bag`` (``ros2 run atm_bringup recorder ...`` on a ROS 2 install).
"""

from __future__ import annotations

import bisect
import datetime
import fnmatch
import heapq
import importlib
import math
import signal
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosbags.interfaces import (
    Connection,
    Nodetype,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from atm_common.ros_common import READY_KEY, node_diagnostics, parameter_descriptor

DISCOVERY_PERIOD = 0.5  # wall seconds between topic discoveries
FLUSH_PERIOD = 2.0  # wall seconds between flushes of the pending MCAP chunk to disk
QUEUE_DEPTH = 1000  # subscription queue: room for a burst while the writer is busy
CLOCK_TOPIC = "/clock"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
# wall seconds a message waits for a later /clock before the clock counts as stopped
HOLD_LIMIT = 0.5
CLOCK_WAIT_WARNING = 5.0  # wall seconds without /clock before saying that messages are held back


def _patterns(value) -> list[str]:
    """A parameter given as a comma-separated string or as a string array -> patterns."""
    items = value.split(",") if isinstance(value, str) else list(value or [])
    return [item.strip() for item in items if item and item.strip()]


def _matches(name: str, patterns: list[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns)


def _qos_time(duration) -> QosTime:
    nanoseconds = int(duration.nanoseconds)
    return QosTime(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def offered_qos(profile: QoSProfile) -> Qos:
    """A publisher's QoS profile as rosbags records it (rmw enumeration values, durations [s,
    ns])."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offered: list[QoSProfile]) -> QoSProfile:
    """The QoS that receives from every given publisher (the rule of rosbag2's recorder).

    Reliable only when every publisher is reliable (a reliable subscription does not
    match a best-effort publisher); transient_local only when every publisher is
    (a transient_local subscription does not match a volatile one).
    """
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QUEUE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _referenced_types(fields) -> list[str]:
    """Message types named by a parsed definition's fields (nested sequences and arrays
    included)."""
    names = []

    def visit(node) -> None:
        kind, detail = node
        if kind == Nodetype.NAME:
            names.append(detail)
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            visit(detail[0])

    for _, node in fields:
        visit(node)
    return names


class MessageTypes:
    """Message definitions for MCAP schemas: the installed ``.msg`` files first, rosbags' Jazzy
    store second."""

    def __init__(self) -> None:
        self.typestore = get_typestore(Stores.EMPTY)
        self._fallback = get_typestore(Stores.ROS2_JAZZY)
        self.sources: dict[str, str] = {}

    def definition(self, msgtype: str) -> tuple[str, str]:
        """(concatenated ros2msg definition, RIHS01 type hash) of ``msgtype``, e.g.
        ``"atm_msgs/msg/RunwaySchedule"``.

        Raises:
            LookupError: no definition of the type or of a type it contains.
        """
        self._ensure(msgtype)
        msgdef, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
        return msgdef, self.typestore.hash_rihs01(msgtype)

    def _ensure(self, msgtype: str) -> None:
        if msgtype in self.typestore.fielddefs:
            return
        types = self._from_ament(msgtype)
        if types is not None:
            self.sources[msgtype] = "ament index"
        elif msgtype in self._fallback.fielddefs:
            types = {msgtype: self._fallback.fielddefs[msgtype]}
            self.sources[msgtype] = "rosbags Jazzy store"
        else:
            raise LookupError(
                f"no message definition of {msgtype} (no .msg file in the ament index)"
            )
        for dependency in _referenced_types(types[msgtype][1]):
            self._ensure(dependency)
        self.typestore.register(types)

    @staticmethod
    def _from_ament(msgtype: str):
        parts = msgtype.split("/")
        if len(parts) != 3:
            return None
        package, kind, name = parts
        try:
            path = Path(get_package_share_directory(package)) / kind / f"{name}.msg"
        except (PackageNotFoundError, ValueError):
            return None
        if not path.is_file():
            return None
        return get_types_from_msg(path.read_text(encoding="utf-8"), msgtype)


def message_class(msgtype: str):
    """The Python class of ``"package/msg/Type"`` (its type support is what a raw subscription
    needs)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def clock_nanoseconds(data: bytes) -> int:
    """Time carried by a serialized rosgraph_msgs/Clock [ns] (CDR: 4-byte header, int32 sec, uint32
    nanosec)."""
    order = "<" if data[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(order + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


@dataclass
class RecordedTopic:
    """One topic being recorded."""

    name: str
    msgtype: str
    connection: Connection
    qos: QoSProfile
    count: int = 0
    warned_incompatible: bool = False
    subscription: object = field(default=None, repr=False)

    @property
    def latched(self) -> bool:
        return self.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL


class RecorderNode(Node):
    """The recorder; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        self.declare_parameter(
            "output",
            "",
            parameter_descriptor(
                "Bag folder to create (must not exist); empty = rosbag2_<date>-<time> in the "
                "working directory",
                read_only=True,
            ),
        )
        topics = parameter_descriptor(
            "Topics to record: names or shell-style patterns, comma-separated or a string array; "
            "empty = all",
            read_only=True,
        )
        topics.dynamic_typing = True
        self.declare_parameter("topics", "", topics)
        exclude = parameter_descriptor(
            "Topics not to record: names or shell-style patterns, comma-separated or a string "
            "array",
            read_only=True,
        )
        exclude.dynamic_typing = True
        self.declare_parameter("exclude", "", exclude)

        self.topics = _patterns(self.get_parameter("topics").value)
        self.exclude = _patterns(self.get_parameter("exclude").value)
        output = str(self.get_parameter("output").value) or datetime.datetime.now().strftime(
            "rosbag2_%Y_%m_%d-%H_%M_%S"
        )
        self.path = Path(output).expanduser().resolve()
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.types = MessageTypes()
        self.writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()  # WriterError if the folder exists: handled in main()
        self.recorded: dict[str, RecordedTopic] = {}
        self._skipped: set[tuple[str, str]] = set()
        # Messages waiting for the sim time of their reception: (received [ns system time],
        # arrival number, topic, data, the sim time a /clock message carries); and the /clock
        # messages received, (received, sim time) [ns].
        self._pending: list[tuple[int, int, RecordedTopic, bytes, int | None]] = []
        self._sequence = 0
        self._clock_history: list[tuple[int, int]] = []
        # [ns] the latest stamp written (stamps never go back but with /clock)
        self._last_stamp = -1
        self._timing_clock = -1  # [ns] the latest sim time of the timing subscription
        self._closed = False
        self._started = time.monotonic()
        self._warned_clock = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD, self._discover, clock=steady)
        self.create_timer(FLUSH_PERIOD, self._flush, clock=steady)
        self.create_timer(HOLD_LIMIT / 4, self._release_stale, clock=steady)
        self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        if self.sim_time:
            # Sim time from the first /clock on, whether or not /clock is recorded or discovered
            # yet.
            self.create_subscription(
                message_class(CLOCK_TYPE),
                CLOCK_TOPIC,
                self._on_clock,  # type: ignore[arg-type]  # rclpy: a callback may take the info
                QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT),
                raw=True,
            )
        self.get_logger().info(
            f"recording {'all topics' if not self.topics else ', '.join(self.topics)}"
            f"{' except ' + ', '.join(self.exclude) if self.exclude else ''} into {self.path} "
            "(mcap), stamped on "
            f"{'sim time (/clock)' if self.sim_time else 'the system clock'}"
        )
        self._discover()

    def _publish_diagnostics(self) -> None:
        """The recorder's status: ready (the bag is open), topics and messages recorded so far."""
        values = {
            READY_KEY: str(not self._closed).lower(),
            "topics": str(len(self.recorded)),
            "messages": str(sum(t.count for t in self.recorded.values())),
            "path": str(self.path),
        }
        stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(
            node_diagnostics(self, "atm_bringup", DiagnosticStatus.OK, "recording", values, stamp)
        )

    # ------------------------------------------------------------------ discovery
    def _wanted(self, name: str) -> bool:
        # Hidden topics (a name token starting with "_", e.g. action internals) only when named,
        # as rosbag2 records them only with --include-hidden-topics.
        hidden = any(token.startswith("_") for token in name.split("/"))
        if self.topics:
            wanted = _matches(name, self.topics) and (not hidden or name in self.topics)
        else:
            wanted = not hidden
        return wanted and not _matches(name, self.exclude)

    def _discover(self) -> None:
        if self._closed:
            return
        # /clock first: the other subscriptions' first messages then find their sim time.
        for name, types in sorted(
            self.get_topic_names_and_types(), key=lambda item: item[0] != CLOCK_TOPIC
        ):
            if not self._wanted(name):
                continue
            if name in self.recorded:
                self._check_publishers(self.recorded[name])
                continue
            if len(types) != 1:
                self._skip(
                    name, "", f"{name} carries several types ({', '.join(types)}): not recorded"
                )
                continue
            publishers = [
                p for p in self.get_publishers_info_by_topic(name) if p.topic_type == types[0]
            ]
            if publishers:  # a topic with subscribers only has no offered QoS yet: next time
                self._record(name, types[0], publishers)

    def _skip(self, name: str, msgtype: str, reason: str) -> None:
        if (name, msgtype) not in self._skipped:
            self._skipped.add((name, msgtype))
            self.get_logger().warning(reason)

    def _record(self, name: str, msgtype: str, publishers) -> None:
        try:
            msgdef, rihs01 = self.types.definition(msgtype)
            cls = message_class(msgtype)
        except (LookupError, ImportError, AttributeError, ValueError) as error:
            self._skip(name, msgtype, f"{name} ({msgtype}) not recorded: {error}")
            return
        offered_hashes = {str(p.topic_type_hash) for p in publishers}
        if offered_hashes - {rihs01}:
            self.get_logger().warning(
                f"{name}: the publishers' type hash {', '.join(sorted(offered_hashes))} differs "
                f"from the definition found ({rihs01}); the schema may not decode the data"
            )
        offered = [p.qos_profile for p in publishers]
        qos = subscription_qos(offered)
        connection = self.writer.add_connection(
            name,
            msgtype,
            msgdef=msgdef,
            rihs01=rihs01,
            offered_qos_profiles=[offered_qos(p) for p in offered],
        )
        topic = RecordedTopic(name, msgtype, connection, qos)
        latched = topic.latched

        def on_message(data: bytes, info: dict) -> None:
            self._on_message(topic, data, info)

        topic.subscription = self.create_subscription(
            cls,
            name,
            on_message,  # type: ignore[arg-type]  # rclpy: a callback may take the info
            qos,
            raw=True,
        )
        self.recorded[name] = topic
        durabilities = {p.durability for p in offered}
        if DurabilityPolicy.TRANSIENT_LOCAL in durabilities and not latched:
            self.get_logger().warning(
                f"{name}: publishers offer both transient_local and volatile durability; "
                f"recorded volatile, latched data published before now may be missed"
            )
        self.get_logger().info(
            f"recording {name} ({msgtype}, "
            f"{'reliable' if qos.reliability == ReliabilityPolicy.RELIABLE else 'best effort'}"
            f"{', latched' if latched else ''}, {len(publishers)} "
            f"publisher{'s' if len(publishers) != 1 else ''})"
        )

    def _check_publishers(self, topic: RecordedTopic) -> None:
        """A publisher that joined later with QoS the subscription cannot match is said once."""
        if topic.warned_incompatible:
            return
        for publisher in self.get_publishers_info_by_topic(topic.name):
            qos = publisher.qos_profile
            volatile = topic.latched and qos.durability != DurabilityPolicy.TRANSIENT_LOCAL
            best_effort = (
                qos.reliability == ReliabilityPolicy.BEST_EFFORT
                and topic.qos.reliability == ReliabilityPolicy.RELIABLE
            )
            if volatile or best_effort:
                topic.warned_incompatible = True
                self.get_logger().warning(
                    f"{topic.name}: publisher "
                    f"{publisher.node_namespace.rstrip('/')}/{publisher.node_name} offers "
                    f"{'volatile durability' if volatile else 'best-effort reliability'}, "
                    "incompatible with the "
                    f"recording subscription: its messages are not recorded"
                )
                return

    # ------------------------------------------------------------------ messages
    def _on_clock(self, data: bytes, info: dict) -> None:
        """The sim clock as this process receives it, from the timing subscription (there from the
        start)."""
        if not self._closed and len(data) >= 12:
            value = clock_nanoseconds(data)
            # Best effort delivers in order or not at all: a step back here is sim time
            # jumping back (a player looping), and the stamps may follow it.
            if value < self._timing_clock:
                self._last_stamp = -1
            self._timing_clock = value
            self._clock_tick(int(info.get("received_timestamp") or 0) or time.time_ns(), value)
            self._release()

    def _clock_tick(self, received: int, value: int) -> None:
        """One /clock reception [ns system time, ns sim time] into the history, kept in reception
        order.

        Both the best-effort timing subscription and the recording subscription of /clock
        (reliable when its publisher is) report here, so a sample one of them drops the
        other still brings.
        """
        bisect.insort(self._clock_history, (received, value))

    def _on_message(self, topic: RecordedTopic, data: bytes, info: dict) -> None:
        if self._closed:
            return
        received = int(info.get("received_timestamp") or 0) or time.time_ns()
        if not self.sim_time:
            self._write(topic, received, data)
            return
        # A /clock message is received at the sim time it carries, by definition.
        own_time = (
            clock_nanoseconds(data)
            if topic.name == CLOCK_TOPIC and topic.msgtype == CLOCK_TYPE and len(data) >= 12
            else None
        )
        if own_time is not None:
            self._clock_tick(received, own_time)
        self._sequence += 1
        heapq.heappush(self._pending, (received, self._sequence, topic, data, own_time))
        self._release()

    def _release(self, wall_limit: int | None = None, force: bool = False) -> None:
        """Write the pending messages whose sim time of reception is known, in the order received.

        A message received at wall time w was received at the sim time of the last /clock
        received no later than w; it is known once a /clock received after w has arrived.
        ``wall_limit`` [ns, system time] also releases older messages at the latest sim time
        (the clock has stopped, e.g. a paused or finished simulation); ``force`` releases all.
        """
        history = self._clock_history
        while self._pending:
            received, _, topic, data, own_time = self._pending[0]
            if not history:
                if not force:
                    return
                # never any /clock: system time (module docstring)
                self._write(topic, received, data)
                heapq.heappop(self._pending)
                continue
            if (
                received > history[-1][0]
                and not force
                and (wall_limit is None or received > wall_limit)
            ):
                return
            heapq.heappop(self._pending)
            drop = bisect.bisect_right(history, (received, math.inf)) - 1
            if drop > 0:
                del history[:drop]
            # Received before the first /clock: stamped with the first sim time (module docstring).
            stamp = own_time if own_time is not None else history[0][1]
            # Two subscriptions to /clock can see one message a few microseconds apart: keep
            # the stamps in reception order from going back by that step.
            stamp = max(stamp, self._last_stamp)
            self._last_stamp = stamp
            self._write(topic, stamp, data)

    def _release_stale(self) -> None:
        if self._closed:
            return
        self._release(wall_limit=time.time_ns() - int(HOLD_LIMIT * 1e9))
        if (
            self._pending
            and not self._clock_history
            and not self._warned_clock
            and time.monotonic() - self._started > CLOCK_WAIT_WARNING
        ):
            self._warned_clock = True
            self.get_logger().info(
                f"no {CLOCK_TOPIC} yet: {len(self._pending)} messages held back until the "
                f"first sim time arrives"
            )

    def _write(self, topic: RecordedTopic, stamp: int, data: bytes) -> None:
        self.writer.write(topic.connection, stamp, data)
        topic.count += 1

    def _flush(self) -> None:
        """Put the pending chunk on disk (rosbags' MCAP writer otherwise holds up to 1 MiB in
        memory)."""
        storage = self.writer.storage
        if not isinstance(storage, McapWriter) or self._closed:
            return
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Write what is held back, then the MCAP summary and metadata.yaml; log the summary
        (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._pending and not self._clock_history:
            self.get_logger().warning(
                f"no {CLOCK_TOPIC} received: {len(self._pending)} messages written with their "
                f"system-clock receive times"
            )
        self._release(force=True)
        self.writer.close()
        total = sum(t.count for t in self.recorded.values())
        lines = [
            f"  {t.name}: {t.count}" for t in sorted(self.recorded.values(), key=lambda t: t.name)
        ]
        duration = (self.writer.max_timestamp - self.writer.min_timestamp) * 1e-9 if total else 0.0
        self.get_logger().info(
            f"bag {self.path} closed: {total} messages on {len(self.recorded)} topics over "
            f"{duration:.1f} s\n" + "\n".join(lines)
        )

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run atm_bringup recorder``."""
    # SIGINT and SIGTERM only raise a flag, checked between callbacks: an exception raised
    # inside a write could leave a half-written record, and rclpy's own handler would shut
    # the context down before the bag's summary line reaches /rosout.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stopping = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, frame: stopping.append(number))
    node = None
    try:
        node = RecorderNode()
        while rclpy.ok() and not stopping:
            rclpy.spin_once(node, timeout_sec=0.1)
    except WriterError as error:
        rclpy.logging.get_logger("recorder").fatal(f"cannot record: {error}")
        raise SystemExit(2) from None
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
