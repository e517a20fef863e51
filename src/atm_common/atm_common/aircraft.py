"""What surveillance sees of an aircraft and what a controller can tell it (SI, ENU).

These records mirror ``atm_msgs/AircraftState`` and ``atm_msgs/AircraftCommand`` (their
enumerations carry the messages' constant values); the simulator produces and obeys them,
the decision nodes read and write them through :mod:`atm_common.conversions`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class FlightMode(enum.IntEnum):
    """Flight modes; values equal atm_msgs/AircraftState's constants."""

    CONTROL_SPEED = 1
    CONTROL_HEADING = 2
    CONTROL_ALTITUDE = 3
    HOLDING = 4
    APPROACH = 5
    LANDED = 6
    LATERAL_NAVIGATION = 7


class CommandType(enum.IntEnum):
    """Command types; values equal atm_msgs/AircraftCommand's constants."""

    TURN_RATE = 1
    HEADING = 2
    SPEED = 3
    ALTITUDE = 4
    HOLD = 5
    ROUTE = 6
    RUNWAY = 7
    RESUME_NAV = 8


@dataclass(frozen=True)
class Command:
    """An instruction to one aircraft (SI, ENU); fields the type does not use are ignored."""

    callsign: str
    command_type: int
    turn_rate: float = 0.0
    heading: float = 0.0
    airspeed: float = 0.0
    altitude: float = 0.0
    holds: int = 0
    node: str = ""
    route: tuple[str, ...] = ()
    runway: str = ""


@dataclass
class AircraftSnapshot:
    """What surveillance sees of one aircraft (SI, ENU); mirrors atm_msgs/AircraftState."""

    callsign: str
    wake_category: int
    icao_type: str
    position: tuple[float, float, float]
    true_airspeed: float
    ground_velocity: tuple[float, float, float]
    heading: float
    turn_rate: float
    flight_path_angle: float
    mass: float
    flight_mode: int
    edge_from: str = ""
    edge_to: str = ""
    edge_progress: float = 0.0
    route: tuple[str, ...] = ()
    holds_remaining: int = 0
    runway: str = ""
    entry_time: float = 0.0
