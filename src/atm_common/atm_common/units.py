"""Unit conversions used at the edges (scenario files, printed reports).

Everything inside the simulator is SI and ENU (REP 103): metres, seconds, radians,
heading as ENU yaw (0 = east, counter-clockwise positive). Scenario files use the
units people in air traffic use: km, nautical miles, knots, feet, minutes, clock
times and compass headings (0 = north, clockwise).
"""

from __future__ import annotations

import math

import numpy as np

KNOT = 1852.0 / 3600.0  # [m/s] per knot
NAUTICAL_MILE = 1852.0  # [m]
FOOT = 0.3048  # [m]
KILOMETRE = 1000.0  # [m]
MINUTE = 60.0  # [s]
HOUR = 3600.0  # [s]


def compass_to_yaw(compass_deg: float | np.ndarray) -> float | np.ndarray:
    """Compass heading [deg, 0 = north, clockwise] -> ENU yaw [rad] in (-pi, pi]."""
    return wrap_angle(np.radians(90.0 - np.asarray(compass_deg, dtype=float)))


def yaw_to_compass(yaw: float | np.ndarray) -> float | np.ndarray:
    """ENU yaw [rad] -> compass heading [deg] in [0, 360)."""
    return np.mod(90.0 - np.degrees(yaw), 360.0)


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles [rad] into (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def parse_clock(value: str | int | float) -> float:
    """A clock time "HH:MM" or "HH:MM:SS" (or seconds) -> seconds since midnight."""
    if isinstance(value, (int, float)):
        return float(value)
    parts = [float(p) for p in str(value).split(":")]
    if not 2 <= len(parts) <= 3 or any(math.isnan(p) for p in parts):
        raise ValueError(f"clock time must look like HH:MM or HH:MM:SS, got {value!r}")
    hours, minutes = parts[0], parts[1]
    seconds = parts[2] if len(parts) == 3 else 0.0
    if hours < 0 or not 0 <= minutes < 60 or not 0 <= seconds < 60:
        raise ValueError(f"clock time {value!r} has minutes or seconds outside [0, 60)")
    return hours * HOUR + minutes * MINUTE + seconds


def format_clock(seconds: float) -> str:
    """Seconds since midnight -> "HH:MM:SS"."""
    total = int(round(seconds))
    return f"{total // 3600:02d}:{(total % 3600) // 60:02d}:{total % 60:02d}"
