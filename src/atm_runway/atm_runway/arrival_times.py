"""Arrival-time sets at graph nodes as unions of intervals (thesis section 5.3).

An aircraft that leaves node v1 at time t1 and flies edge e = (v1, v2) of length l_e at a
constant speed s in [s_l, s_u] crosses v2 inside I_0 = [t1 + l_e / s_u, t1 + l_e / s_l].
If it first flies k holding patterns of duration t_hp at v1, the interval shifts to
I_k = k t_hp + I_0; with up to H patterns the crossing time lies in the union
I = I_0 u ... u I_H. Conversely a crossing time t2 in I fixes the fewest holds k with
t2 in I_k and then the speed l_e / (t2 - t1 - k t_hp); so choosing speeds and holds on an
edge is the same as choosing the crossing time of its end node.

``ArrivalTimeSet`` keeps the pieces I_k with their hold counts (pieces may overlap when
the speed range is wide: then the union is one interval, but its cost still depends on
k through the holding penalty). Speed bounds are the nominal speed on the edge times
1 -/+ ``speed_tolerance`` (the thesis uses 12%).

These sets are the time windows of the landing problems: Problem 5.7 at the merge fixes
(``schedule.solve_merge_nodes``: sets after the entry edge, 2-minute spacing) and
Problem 5.8 at the runways (``schedule.switch_problem``: sets after the final edge,
starting from the merge-fix times of Problem 5.7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArrivalControlSettings:
    """Speed and holding limits of the arrival controls (thesis section 5.4).

    Attributes:
        speed_tolerance: speeds within (1 -/+ speed_tolerance) times the edge's nominal
            speed (0.12 in the thesis).
        holding_time: duration of one holding pattern t_hp [s] (3 min).
        max_holds: most holding patterns per aircraft at one node, H (2).
    """

    speed_tolerance: float = 0.12
    holding_time: float = 180.0
    max_holds: int = 2

    def __post_init__(self) -> None:
        if not 0.0 <= self.speed_tolerance < 1.0:
            raise ValueError("speed_tolerance must be in [0, 1)")
        if self.holding_time <= 0 or self.max_holds < 0:
            raise ValueError("holding_time must be positive and max_holds non-negative")


@dataclass(frozen=True)
class ArrivalTimeSet:
    """A union of closed time intervals, each labelled with the holds it needs.

    Attributes:
        lower: start of each piece, shape (m,) [s], non-decreasing.
        upper: end of each piece, shape (m,) [s], ``upper >= lower``, non-decreasing.
        holds: holding patterns flown to reach a time in each piece, shape (m,), non-decreasing.
    """

    lower: np.ndarray
    upper: np.ndarray
    holds: np.ndarray

    def __post_init__(self) -> None:
        lower = np.atleast_1d(np.asarray(self.lower, dtype=float))
        upper = np.atleast_1d(np.asarray(self.upper, dtype=float))
        holds = np.atleast_1d(np.asarray(self.holds, dtype=int))
        if (
            lower.ndim != 1
            or lower.shape != upper.shape
            or lower.shape != holds.shape
            or lower.size == 0
        ):
            raise ValueError("an arrival-time set needs matching non-empty lower, upper and holds")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))) or np.any(
            upper < lower
        ):
            raise ValueError("arrival-time intervals must be finite with upper >= lower")
        if (
            np.any(np.diff(lower) < 0)
            or np.any(np.diff(upper) < 0)
            or np.any(np.diff(holds) < 0)
            or np.any(holds < 0)
        ):
            raise ValueError(
                "arrival-time pieces must be ordered: lower, upper and holds non-decreasing"
            )
        for name, value in (("lower", lower), ("upper", upper), ("holds", holds)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @classmethod
    def interval(cls, lower: float, upper: float, holds: int = 0) -> ArrivalTimeSet:
        """A single interval [lower, upper] [s]."""
        return cls(np.array([lower]), np.array([upper]), np.array([holds]))

    @classmethod
    def after_edge(
        cls,
        departure_time: float,
        length: float,
        nominal_speed: float,
        settings: ArrivalControlSettings,
    ) -> ArrivalTimeSet:
        """Crossing times of an edge's end node: the union of I_k, k = 0..H (section 5.3).

        Args:
            departure_time: time the aircraft is at the edge's first node, t1 [s].
            length: edge length l_e [m].
            nominal_speed: nominal speed on the edge [m/s].
            settings: speed tolerance, holding time and H.
        """
        if length <= 0 or nominal_speed <= 0:
            raise ValueError("edge length and nominal speed must be positive")
        fastest = length / (nominal_speed * (1.0 + settings.speed_tolerance))
        slowest = length / (nominal_speed * (1.0 - settings.speed_tolerance))
        holds = np.arange(settings.max_holds + 1)
        shift = holds * settings.holding_time
        return cls(departure_time + fastest + shift, departure_time + slowest + shift, holds)

    @property
    def earliest(self) -> float:
        return float(self.lower[0])

    @property
    def latest(self) -> float:
        return float(self.upper[-1])

    def __len__(self) -> int:
        return int(self.lower.size)

    def holds_at(self, time: float, tolerance: float = 1e-6) -> int | None:
        """Fewest holds that reach ``time`` [s], or None when ``time`` is outside the set."""
        inside = (self.lower - tolerance <= time) & (time <= self.upper + tolerance)
        return int(self.holds[np.argmax(inside)]) if inside.any() else None

    def contains(self, time: float, tolerance: float = 1e-6) -> bool:
        return self.holds_at(time, tolerance) is not None

    def earliest_from(self, bound: float) -> tuple[float, int] | None:
        """Earliest time of the set at or after ``bound`` [s] and the holds it needs, or None."""
        reachable = self.upper >= bound
        if not reachable.any():
            return None
        piece = int(np.argmax(reachable))
        return max(bound, float(self.lower[piece])), int(self.holds[piece])

    def shifted(self, offset: float) -> ArrivalTimeSet:
        """The same set ``offset`` [s] later."""
        return ArrivalTimeSet(self.lower + offset, self.upper + offset, self.holds)

    def merged_intervals(self) -> list[tuple[float, float]]:
        """The union as disjoint closed intervals, in time order [s]."""
        merged: list[list[float]] = []
        for low, high in zip(self.lower, self.upper):
            if merged and low <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], float(high))
            else:
                merged.append([float(low), float(high)])
        return [(low, high) for low, high in merged]


def edge_speed(
    length: float, departure_time: float, crossing_time: float, holds: int, holding_time: float
) -> float:
    """Speed flown on an edge given its end-node crossing time and the holds flown first.

    Args:
        length: edge length [m].
        departure_time: time at the edge's first node [s].
        crossing_time: time at the edge's end node [s].
        holds: holding patterns flown at the first node.
        holding_time: duration of one pattern [s].

    Returns:
        length / (crossing_time - departure_time - holds * holding_time) [m/s].
    """
    flying = crossing_time - departure_time - holds * holding_time
    if flying <= 0:
        raise ValueError("crossing time leaves no time to fly the edge")
    return length / flying
