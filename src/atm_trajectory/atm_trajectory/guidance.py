"""Flying a plan: the heading, speed and altitude instructions that keep an aircraft on it.

The simulator (and an air-traffic controller) steers an aircraft by heading, speed and
altitude instructions, not by a control signal. :class:`PlanFollower` turns a plan into
such instructions: it finds where along the plan the aircraft is (the nearest point of
the planned ground track), reads the plan's heading, airspeed and altitude a short
``lookahead`` ahead of that point, and corrects the heading towards the track by
``atan(cross_track / capture_distance)`` (bounded), so that the stochastic wind and the
turn noise do not carry the aircraft off the planned path. An instruction is issued only
when it differs from the last one by more than a dead band, or when ``refresh`` has
passed (so a lost message is repaired).

Angles are ENU yaw [rad] (0 = east, counter-clockwise), times absolute [s], SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HEADING, SPEED, ALTITUDE = "heading", "speed", "altitude"


@dataclass(frozen=True)
class GuidanceSettings:
    """Settings of the plan follower.

    Attributes:
        lookahead: plan time ahead of the aircraft's along-track position read for the
            instructions [s] (covers the time a heading capture takes).
        capture_distance: cross-track error that gives a 45-degree correction [m].
        max_correction: largest heading correction towards the track [rad].
        heading_deadband: smallest heading change worth an instruction [rad].
        speed_deadband: smallest airspeed change worth an instruction [m/s].
        altitude_deadband: smallest altitude change worth an instruction [m].
        refresh: an unchanged instruction is repeated after this long [s].
    """

    lookahead: float = 20.0
    capture_distance: float = 5000.0
    max_correction: float = math.radians(30.0)
    heading_deadband: float = math.radians(0.5)
    speed_deadband: float = 1.0
    altitude_deadband: float = 15.0
    refresh: float = 60.0


@dataclass(frozen=True)
class Instruction:
    """One instruction: ``kind`` is HEADING [rad], SPEED (true airspeed) [m/s] or ALTITUDE [m]."""

    kind: str
    value: float


@dataclass(frozen=True)
class TrackPosition:
    """Where an aircraft is relative to a plan.

    Attributes:
        plan_time: absolute time of the nearest point of the planned track [s].
        cross_track: signed distance from the track, positive to the left [m].
        finished: the nearest point is the plan's end.
    """

    plan_time: float
    cross_track: float
    finished: bool


def wrap(angle: float) -> float:
    """Angle in (-pi, pi] [rad]."""
    return math.atan2(math.sin(angle), math.cos(angle))


class PlanFollower:
    """Instructions that fly one plan (see the module doc).

    Args:
        start_time: absolute time of the plan's first sample [s].
        sample_times: shape (k,), [s] after ``start_time``, increasing, k >= 2.
        positions: (east, north, altitude), shape (k, 3) [m].
        headings: ENU yaw of the airspeed vector, shape (k,) [rad].
        airspeeds: true airspeed, shape (k,) [m/s].
        settings: the follower's settings.
    """

    def __init__(
        self,
        start_time: float,
        sample_times: np.ndarray,
        positions: np.ndarray,
        headings: np.ndarray,
        airspeeds: np.ndarray,
        settings: GuidanceSettings = GuidanceSettings(),
    ) -> None:
        times = np.asarray(sample_times, dtype=float).reshape(-1)
        if times.size < 2 or np.any(np.diff(times) <= 0):
            raise ValueError("a plan to follow needs at least two samples at increasing times")
        self.start_time = float(start_time)
        self.times = self.start_time + times
        self.positions = np.asarray(positions, dtype=float).reshape(times.size, 3)
        self.headings = np.unwrap(np.asarray(headings, dtype=float).reshape(-1))
        self.airspeeds = np.asarray(airspeeds, dtype=float).reshape(-1)
        self.settings = settings
        self._last: dict[str, tuple[float, float]] = {}  # kind -> (value, time issued)

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    def state_at(self, time: float) -> tuple[np.ndarray, float, float]:
        """Planned (position (3,) [m], heading [rad], airspeed [m/s]) at an absolute time
        (clamped)."""
        t = float(np.clip(time, self.times[0], self.times[-1]))
        position = np.array([np.interp(t, self.times, self.positions[:, k]) for k in range(3)])
        return (
            position,
            wrap(float(np.interp(t, self.times, self.headings))),
            float(np.interp(t, self.times, self.airspeeds)),
        )

    def locate(self, position: np.ndarray) -> TrackPosition:
        """The nearest point of the planned ground track to ``position`` (east, north[, alt])
        [m]."""
        point = np.asarray(position, dtype=float).reshape(-1)[:2]
        a, b = self.positions[:-1, :2], self.positions[1:, :2]
        segment = b - a
        length2 = np.maximum(np.einsum("ij,ij->i", segment, segment), 1e-12)
        fraction = np.clip(np.einsum("ij,ij->i", point - a, segment) / length2, 0.0, 1.0)
        nearest = a + fraction[:, None] * segment
        distance = np.hypot(*(point - nearest).T)
        index = int(np.argmin(distance))
        direction = segment[index] / math.sqrt(length2[index])
        offset = point - nearest[index]
        cross_track = float(direction[0] * offset[1] - direction[1] * offset[0])
        plan_time = float(
            self.times[index] + fraction[index] * (self.times[index + 1] - self.times[index])
        )
        return TrackPosition(
            plan_time=plan_time,
            cross_track=cross_track,
            finished=index == len(segment) - 1 and fraction[index] >= 1.0,
        )

    def instructions(self, now: float, position: np.ndarray, vertical: bool) -> list[Instruction]:
        """The instructions due now for an aircraft at ``position`` (east, north, altitude) [m].

        Args:
            now: absolute time [s]; before the plan's start nothing is due.
            position: the aircraft's position [m].
            vertical: issue altitude instructions (plans of the 3D model).

        Returns:
            Instructions that differ from the last issued beyond their dead band (or are due
            for a refresh); empty before the plan starts.
        """
        if now < self.start_time:
            return []
        settings = self.settings
        track = self.locate(position)
        target_time = track.plan_time + settings.lookahead
        target, heading, airspeed = self.state_at(target_time)
        correction = (
            0.0 if track.finished else -math.atan2(track.cross_track, settings.capture_distance)
        )
        correction = float(np.clip(correction, -settings.max_correction, settings.max_correction))
        wanted = [
            (HEADING, wrap(heading + correction), settings.heading_deadband),
            (SPEED, airspeed, settings.speed_deadband),
        ]
        if vertical:
            wanted.append((ALTITUDE, float(target[2]), settings.altitude_deadband))
        due = []
        for kind, value, deadband in wanted:
            last = self._last.get(kind)
            change = (
                abs(wrap(value - last[0]))
                if last and kind == HEADING
                else abs(value - last[0])
                if last
                else math.inf
            )
            if last is None or change > deadband or now - last[1] >= settings.refresh:
                due.append(Instruction(kind, value))
                self._last[kind] = (value, now)
        return due

    def adopt(self, previous: PlanFollower) -> None:
        """Carry over the instructions ``previous`` issued (so a new plan only sends what
        changes)."""
        self._last = dict(previous._last)
