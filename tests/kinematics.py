"""A small kinematic world for closed-loop tests of the resolution logic: direct to waypoints, or
vectors."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from atm_reach.models.probe import KNOT
from atm_reach.resolution import bearing, wrap

SPEED = 450 * KNOT
TURN_RATE = math.radians(1.5)


@dataclass
class Flight:
    """One aircraft of the test world: direct to each waypoint in turn, or a vector."""

    callsign: str
    position: np.ndarray
    route: list[np.ndarray]
    speed: float = SPEED
    heading: float = 0.0
    vector: float | None = None
    commands: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, float)
        self.heading = float(bearing(self.position, self.route[0]))

    def step(self, dt: float) -> None:
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - self.position) < 2000.0:
            self.route.pop(0)
        target = (
            self.vector
            if self.vector is not None
            else float(bearing(self.position, self.route[0]))
        )
        error = float(wrap(target - self.heading))
        self.heading += max(-TURN_RATE * dt, min(TURN_RATE * dt, error))
        self.position = self.position + dt * self.speed * np.array(
            [math.cos(self.heading), math.sin(self.heading)]
        )


def straight(callsign: str, start, end, speed: float = SPEED) -> Flight:
    start, end = np.asarray(start, float), np.asarray(end, float)
    return Flight(
        callsign, start, [end, end + 500e3 * (end - start) / np.linalg.norm(end - start)], speed
    )
