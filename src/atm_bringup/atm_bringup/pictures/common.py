"""What every picture of a recorded run shares: reading the bag, the aircraft tracks, figures and
clock axes."""

from __future__ import annotations

import logging
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

LOG = logging.getLogger("atm_bringup.pictures")

KM = 1000.0
MINUTE = 60.0
KNOT = 1852.0 / 3600.0
# AircraftState CONTROL_SPEED, CONTROL_HEADING, CONTROL_ALTITUDE, LATERAL_NAVIGATION
EN_ROUTE_MODES = (1, 2, 3, 7)
DPI = 110


def seconds(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def clock(time: float) -> str:
    """Seconds since midnight [s] -> "HH:MM" (to the nearest minute)."""
    total = int(round(time / MINUTE))
    return f"{total // 60 % 24:02d}:{total % 60:02d}"


def figure(
    width: float,
    height: float,
    layout: Literal["constrained", "compressed", "tight"] | None = "constrained",
):
    """A matplotlib figure on the Agg canvas (width, height [in]): no pyplot state, no display
    needed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    made = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(made)
    return made


def clock_axis(axis, low: float, high: float) -> None:
    """Ticks on whole minutes of sim time, labelled HH:MM, at most about ten of them."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    span = max(high - low, MINUTE)
    step = (
        next((m for m in (1, 2, 5, 10, 15, 30, 60, 120, 240) if span / (m * MINUTE) <= 10), 480)
        * MINUTE
    )
    axis.set_major_locator(MultipleLocator(step))
    axis.set_major_formatter(FuncFormatter(lambda value, _: clock(value)))


# --------------------------------------------------------------------------- reading
class Recording:
    """A bag's messages, deserialized with the message definitions stored in the bag.

    Args:
        path: rosbag2 folder or ``.mcap`` file.

    Raises:
        ValueError: the bag cannot be opened (the reason in the message).
    """

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        try:
            self.reader = Reader(path)
            self.reader.open()
        except Exception as error:  # noqa: BLE001 -- rosbags raises several kinds for a bad bag
            raise ValueError(f"cannot read bag {path}: {type(error).__name__}: {error}") from None
        self.typestore = get_typestore(Stores.EMPTY)
        fallback = get_typestore(Stores.ROS2_JAZZY)
        for connection in self.reader.connections:
            if connection.msgtype in self.typestore.fielddefs:
                continue
            try:
                types = (
                    get_types_from_msg(connection.msgdef.data, connection.msgtype)
                    if connection.msgdef.data
                    else {connection.msgtype: fallback.fielddefs[connection.msgtype]}
                )
                self.typestore.register(
                    {k: v for k, v in types.items() if k not in self.typestore.fielddefs}
                )
            # an undecodable topic is left out, not fatal
            except Exception as error:  # noqa: BLE001
                LOG.info(
                    "%s (%s): no usable message definition (%s); topic ignored",
                    connection.topic,
                    connection.msgtype,
                    error,
                )
        self._cache: dict[str, list[tuple[float, Any]]] = {}

    def topics(self) -> set[str]:
        """Topics with at least one message."""
        return {c.topic for c in self.reader.connections if c.msgcount > 0}

    def messages(self, topic: str) -> list[tuple[float, Any]]:
        """(bag timestamp [s], message) of ``topic`` in time order; [] when absent or
        undecodable."""
        if topic not in self._cache:
            connections = [
                c
                for c in self.reader.connections
                if c.topic == topic and c.msgtype in self.typestore.fielddefs
            ]
            decoded = []
            if connections:
                for connection, stamp, data in self.reader.messages(connections=connections):
                    try:
                        decoded.append(
                            (
                                stamp * 1e-9,
                                self.typestore.deserialize_cdr(data, connection.msgtype),
                            )
                        )
                    # one damaged message does not spoil a picture
                    except Exception as error:  # noqa: BLE001
                        LOG.info(
                            "%s: a message at %.1f s does not decode (%s); skipped",
                            topic,
                            stamp * 1e-9,
                            error,
                        )
            self._cache[topic] = decoded
        return self._cache[topic]

    def close(self) -> None:
        self.reader.close()


@dataclass(frozen=True)
class Tracks:
    """Every aircraft's recorded states.

    Attributes:
        times: callsign -> (T,) sim times of its states [s] (header stamps).
        states: callsign -> (T, 6): east [m], north [m], altitude [m], heading [rad], flight mode,
            true airspeed [m/s].
    """

    times: dict[str, np.ndarray]
    states: dict[str, np.ndarray]

    @classmethod
    def from_recording(cls, recording: Recording) -> Tracks:
        rows: dict[str, list[tuple]] = defaultdict(list)
        for _, message in recording.messages("/aircraft_states"):
            stamp = seconds(message.header.stamp)
            for aircraft in message.aircraft:
                p = aircraft.position
                rows[aircraft.callsign].append(
                    (
                        stamp,
                        p.x,
                        p.y,
                        p.z,
                        aircraft.heading,
                        aircraft.flight_mode,
                        aircraft.true_airspeed,
                    )
                )
        times, states = {}, {}
        for callsign, values in rows.items():
            array = np.array(values, dtype=float)
            order = np.argsort(array[:, 0], kind="stable")
            times[callsign], states[callsign] = array[order, 0], array[order, 1:]
        return cls(times, states)

    def en_route(self, callsign: str) -> tuple[np.ndarray, np.ndarray]:
        """(times (T,), states (T, 6)) of an aircraft while en route."""
        mask = np.isin(self.states[callsign][:, 4], EN_ROUTE_MODES)
        return self.times[callsign][mask], self.states[callsign][mask]
