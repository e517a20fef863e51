"""Least-restrictive, stable conflict resolution on a conflict-probe table (no ROS).

Every tick, for every aircraft pair in range, the probe table gives the probability that
the pair loses separation within the look-ahead if both keep flying as they intend
(:mod:`atm_reach.models.probe`), and the value ``Q(x, delta)`` of every heading change of
the own ship. An aircraft's intent is its vector if it has one, else the course to the
next waypoint of its flight plan, else its present heading. A candidate manoeuvre is
predicted as a turn at the table's rate from the present heading; intents are predicted
from the present positions, the same from either aircraft of a pair. An aircraft is left to its own
navigation while that probability stays
below ``alert_on``; when it does not, it is vectored onto the *smallest* heading change
whose worst value over all its intruders is at most ``target`` (a resolution advisory),
and it keeps that vector until resuming its route is safe again: at least ``min_hold``
after the vector began, the direct course to its next waypoint must have a probability of
at most ``alert_off`` (< ``alert_on``: hysteresis), and then it is told to resume its
navigation. The alert looks ``horizon`` ahead; a manoeuvre and a resume are judged on the
whole pass (:meth:`~atm_reach.models.probe.ProbeLookup.probability`), so that neither
merely pushes the conflict beyond the look-ahead. A vector is strengthened only if its own
probability rises above ``alert_on``.

Coordination, so that two aircraft never turn into each other:

* Aircraft are decided one at a time, the most endangered first, and every later decision
  of the tick sees the vectors already given: an intruder under a vector is predicted on
  its vector heading, one resuming on its direct course. When both aircraft of a pair are
  under this logic the first takes the smallest change that is safe if the other also
  turns by at most as much, and the second then finds its own change: the resolution is
  shared, and each heading change is about half of what one aircraft alone would need.
* The signed miss distance ``w`` of a pair (:func:`~atm_reach.models.probe.probe_coordinates`)
  is the same number seen from either aircraft. When a pair is first resolved its *sense*
  (the sign of ``w`` after the manoeuvre) is recorded, and every later manoeuvre of either
  aircraft against that intruder must keep it: no manoeuvre may carry the pair through a
  zero miss distance. A pair on a collision course (``w = 0``) is given the sense that a
  turn to the right of the first aircraft vectored produces.

Units: SI and ENU (positions [m], headings [rad] ENU yaw, speeds [m/s], times [s]).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .models.probe import ProbeLookup, closest_approach, probe_coordinates, turned, velocity
from .pairs import closest_pairs


class AlertLevel(enum.IntEnum):
    """Alert levels of a pair; values equal atm_msgs/ConflictAdvisory's constants."""

    CLEAR = 0
    TRAFFIC_ADVISORY = 1
    RESOLUTION_ADVISORY = 2


class PairStatus(enum.IntEnum):
    """Status of a pair's advice; values equal atm_msgs/ConflictAdvisory's status constants."""

    OK = 0
    OUT_OF_TABLE_SPEEDS = 4


@dataclass(frozen=True)
class ResolutionSettings:
    """Thresholds and timing of the resolution logic.

    Attributes:
        alert_on: probability of the own navigation above which a resolution starts [-].
        alert_off: probability of the direct course to the next waypoint at or below which
            the aircraft resumes its navigation (< alert_on) [-].
        target: largest probability a chosen manoeuvre may have against any intruder [-].
        traffic: probability from which a pair is a traffic advisory [-].
        report: probability from which a pair's advice is reported (0 = every pair in range) [-].
        min_hold: shortest time a vector is held before resuming [s].
        share: split a resolution between the two aircraft of a pair when both are under this
            logic (see :meth:`Resolver._shared_choice`).
        pass_window: closest approaches up to this far ahead are judged on their whole pass
            when a manoeuvre or a resume is chosen [s] (:meth:`ProbeLookup.probability`).
        pair_range: pairs farther apart horizontally are not evaluated [m].
        vertical_separation: pairs farther apart vertically are not evaluated [m].
        max_pairs: most ordered pairs evaluated in a tick; beyond it the closest horizontally
            are, both orders of a pair together (:func:`~atm_reach.pairs.closest_pairs`) [-].
    """

    alert_on: float = 0.15
    alert_off: float = 0.002
    target: float = 0.0005
    traffic: float = 0.001
    report: float = 0.001
    min_hold: float = 60.0
    share: bool = True
    pass_window: float = 1200.0
    pair_range: float = 200_000.0
    vertical_separation: float = 300.0
    max_pairs: int = 4000

    def __post_init__(self) -> None:
        for name in ("alert_on", "alert_off", "target", "traffic", "report"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"{name} must lie in [0, 1], got {value}")
        if not self.alert_off < self.alert_on:
            raise ValueError(
                f"alert_off ({self.alert_off}) must be below alert_on ({self.alert_on})"
            )
        if not self.target <= self.alert_on:
            raise ValueError("target must not exceed alert_on")
        for name in ("min_hold", "pair_range", "vertical_separation", "pass_window"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not (
            math.isfinite(self.max_pairs)
            and self.max_pairs == int(self.max_pairs)
            and self.max_pairs >= 0
        ):
            raise ValueError(f"max_pairs must be an integer >= 0, got {self.max_pairs}")


@dataclass(frozen=True)
class Traffic:
    """The en-route aircraft of one surveillance snapshot, as arrays.

    Attributes:
        callsigns: n names.
        position: (n, 2) ENU [m]; altitude: (n,) [m].
        heading: (n,) ENU yaw [rad]; speed: (n,) true airspeed [m/s].
        next_waypoint: (n, 2) ENU [m] of each aircraft's next route waypoint, NaN where unknown.
    """

    callsigns: tuple[str, ...]
    position: np.ndarray
    altitude: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    next_waypoint: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.callsigns)
        for name, shape in (
            ("position", (n, 2)),
            ("altitude", (n,)),
            ("heading", (n,)),
            ("speed", (n,)),
            ("next_waypoint", (n, 2)),
        ):
            array = np.asarray(getattr(self, name), dtype=float).reshape(shape)
            object.__setattr__(self, name, array)
        if len(set(self.callsigns)) != n:
            raise ValueError("callsigns must be unique within one snapshot")


@dataclass(frozen=True)
class ResolutionCommand:
    """An instruction for one aircraft: fly ``heading`` (a vector) or resume the route.

    Attributes:
        callsign: who.
        resume: True: resume navigation (direct to the next waypoint); False: fly ``heading``.
        heading: [rad] ENU yaw of the vector (the resume course for a resume).
        probability: the own navigation's probability that prompted it [-].
        intruder: the intruder with the largest probability.
    """

    callsign: str
    resume: bool
    heading: float
    probability: float
    intruder: str


@dataclass(frozen=True)
class PairAdvice:
    """What the logic says about one ordered pair (own ship, intruder).

    Attributes:
        own, intruder: callsigns.
        status: :class:`PairStatus`.
        probability: own keeping its intent, intruder its intent [-] (NaN unless OK).
        alert_level: :class:`AlertLevel`.
        heading_change: advised change of the own heading [rad] (0 unless a resolution advisory).
        time_to_closest_approach: [s] at the present velocities (negative once passed).
        distance_at_closest_approach: [m] at the present velocities.
        action_values: (k,) Q of every heading change against this intruder (empty unless OK).
        relative_state: (3,) intruder in the own frame: x ahead, y left [m], heading difference
            [rad].
    """

    own: str
    intruder: str
    status: PairStatus
    probability: float
    alert_level: AlertLevel
    heading_change: float
    time_to_closest_approach: float
    distance_at_closest_approach: float
    action_values: np.ndarray
    relative_state: np.ndarray


@dataclass
class Vector:
    """A vector the logic has given: the heading, when, and against whom."""

    heading: float
    since: float
    intruders: set[str] = field(default_factory=set)
    resume_heading: float = math.nan


@dataclass(frozen=True)
class TickResult:
    """One tick: the advice of every evaluated pair, the commands to send, the pairs evaluated
    and the pairs in range left out (beyond ``max_pairs``), ordered pairs both."""

    advice: list[PairAdvice]
    commands: list[ResolutionCommand]
    pairs: int
    pairs_dropped: int = 0


def bearing(origin: np.ndarray, target: np.ndarray) -> np.ndarray:
    """ENU yaw [rad] from origin (..., 2) to target (..., 2)."""
    delta = np.asarray(target, float) - np.asarray(origin, float)
    return np.arctan2(delta[..., 1], delta[..., 0])


def smallest_safe_change(
    changes: np.ndarray, worst_value: np.ndarray, target: float, allowed: np.ndarray | None = None
) -> int:
    """Index of the smallest heading change (right before left at equal size) whose value is <=
    ``target``.

    Among ``allowed`` changes first (all when None); with none safe enough, the least dangerous
    allowed one (the smaller on a tie); with none allowed, the least dangerous of all.

    Args:
        changes: (k,) heading changes [rad], 0 first; worst_value: (k,) their values [-].
    """
    changes = np.asarray(changes, dtype=float)
    allowed = (
        np.ones(len(changes), dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
    )
    if not np.any(allowed):
        return int(np.argmin(worst_value))
    for index in np.lexsort((changes > 0, np.abs(changes))):
        if allowed[index] and index != 0 and worst_value[index] <= target:
            return int(index)
    candidates = np.flatnonzero(allowed)
    return int(candidates[np.argmin(worst_value[candidates] + 1e-9 * np.abs(changes[candidates]))])


def wrap(angle: np.ndarray | float) -> np.ndarray:
    """Angles into (-pi, pi]."""
    return -np.remainder(-np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) + np.pi


class Resolver:
    """The resolution logic (module docstring), holding its vectors between ticks.

    Args:
        lookup: the probe table.
        settings: thresholds and timing.
        vectors_flown: the aircraft fly the vectors given (commands are sent); if False
            (advisories only) other aircraft are predicted on their own intents, not on the
            vectors advised to them.
    """

    def __init__(
        self,
        lookup: ProbeLookup,
        settings: ResolutionSettings | None = None,
        vectors_flown: bool = True,
    ) -> None:
        self.lookup = lookup
        self.settings = settings or ResolutionSettings()
        self.vectors_flown = vectors_flown
        self._sharing: set[str] = set()  # partners asked, this tick, to share a resolution
        self._owned: np.ndarray | None = None  # this tick's owned aircraft (None: all)
        self.vectors: dict[str, Vector] = {}
        self.senses: dict[frozenset[str], float] = {}
        self.changes = lookup.heading_changes
        # Candidates by size, right before left at equal size (the rules of the air's turn to the
        # right).
        self._by_size = np.lexsort((self.changes > 0, np.abs(self.changes)))

    # ------------------------------------------------------------------ intents
    def _resume_course(self, traffic: Traffic, index: int) -> float:
        waypoint = traffic.next_waypoint[index]
        if np.all(np.isfinite(waypoint)):
            return float(bearing(traffic.position[index], waypoint))
        vector = self.vectors.get(traffic.callsigns[index])
        return (
            vector.resume_heading
            if vector is not None and math.isfinite(vector.resume_heading)
            else float(traffic.heading[index])
        )

    def _intent(self, traffic: Traffic) -> np.ndarray:
        """The heading each aircraft is predicted to fly: its vector if it has one, else the
        course to its next waypoint (its navigation), else its present heading."""
        known = np.all(np.isfinite(traffic.next_waypoint), axis=1)
        intent = np.where(
            known,
            bearing(traffic.position, np.where(known[:, None], traffic.next_waypoint, 0.0)),
            traffic.heading,
        )
        for index, callsign in enumerate(traffic.callsigns):
            vector = self.vectors.get(callsign)
            if vector is not None and self.vectors_flown:
                intent[index] = vector.heading
        return intent

    def adopt(self, callsign: str, heading: float, time: float) -> None:
        """Take over a vector given before (e.g. by an earlier instance of the node): held, then
        resumed."""
        self.vectors[callsign] = Vector(float(heading), float(time))

    # ------------------------------------------------------------------ the tick
    def tick(self, time: float, traffic: Traffic, owned: np.ndarray | None = None) -> TickResult:
        """Evaluate the pairs in range (the ``max_pairs`` closest), decide vectors and resumes, and
        say what to send.

        Aircraft no longer in ``traffic`` lose their vectors (and senses) silently. ``owned``
        (n,) bool: the aircraft this resolver owns when several split the airspace (None: all
        of them): only pairs with an owned own ship are evaluated, only owned aircraft are
        vectored (the vector of one no longer owned is let go), and a resolution is shared
        only with an owned partner.
        """
        settings = self.settings
        present = set(traffic.callsigns)
        kept = present
        if owned is not None:
            owned = np.asarray(owned, dtype=bool).reshape(len(traffic.callsigns))
            kept = {c for c, mine in zip(traffic.callsigns, owned) if mine}
        self._owned = owned
        self.vectors = {c: v for c, v in self.vectors.items() if c in kept}
        self.senses = {k: s for k, s in self.senses.items() if k <= present}
        n = len(traffic.callsigns)
        covered = self.lookup.speeds_covered(traffic.speed)
        finite = (
            np.all(np.isfinite(traffic.position), axis=1)
            & np.isfinite(traffic.heading)
            & np.isfinite(traffic.altitude)
            & np.isfinite(traffic.speed)
        )
        if n < 2:
            return TickResult([], self._drop_vectors_of(traffic, ~covered), 0)
        usable = np.flatnonzero(finite)
        selection = closest_pairs(
            traffic.position[usable],
            traffic.altitude[usable],
            settings.pair_range,
            settings.vertical_separation,
            settings.max_pairs,
            owned=None if owned is None else owned[usable],
        )
        own, intruder = usable[selection.own], usable[selection.intruder]
        intent = self._intent(traffic)
        commands: list[ResolutionCommand] = []
        self._sharing = set()
        # Decide one own ship at a time, the most endangered first (module docstring).
        ok = covered[own] & covered[intruder]
        nominal = np.full(len(own), np.nan)
        nominal[ok] = self._probability(
            traffic,
            own[ok],
            intruder[ok],
            self._nominal_headings(traffic, intent)[own[ok]],
            intent,
        )
        # Only own ships with a vector or a pair above the target can have something to decide (an
        # own
        # ship is vectored above alert_on, a sharing partner above the target; a pair's value is
        # symmetric).
        worst = np.full(n, -1.0)
        np.fmax.at(worst, own[ok], np.nan_to_num(nominal[ok], nan=-1.0))
        vectored = np.array([c in self.vectors for c in traffic.callsigns])
        deciding = np.flatnonzero(
            (worst > min(settings.target, settings.alert_on)) | (vectored & covered & finite)
        )
        by_own: dict[int, list[int]] = {i: [] for i in deciding.tolist()}
        rows = np.flatnonzero(ok & np.isin(own, deciding))
        for row in rows.tolist():
            by_own[int(own[row])].append(row)
        # What each deciding own ship's course (its vector, else its intent) has against its
        # intruders, for all of them in one lookup; a decision recomputes it only when one of
        # its intruders' intents changed earlier in this tick.
        bases = intent[own[rows]].copy()
        for k, i in enumerate(own[rows].tolist()):
            vector = self.vectors.get(traffic.callsigns[i])
            if vector is not None:
                bases[k] = vector.heading
        course = self._probability(traffic, own[rows], intruder[rows], bases, intent)
        held = dict(zip(rows.tolist(), course))
        course_worst = np.full(n, -np.inf)  # each own ship's largest, NaN ignored (as nanmax)
        np.fmax.at(course_worst, own[rows], course)
        redirected: set[int] = set()  # aircraft whose intent a decision of this tick changed
        for i in sorted(by_own, key=lambda k: (-worst[k], traffic.callsigns[k])):
            intruders = intruder[np.array(by_own[i], dtype=int)]
            unchanged = redirected.isdisjoint(intruders.tolist())
            callsign = traffic.callsigns[i]
            vector = self.vectors.get(callsign)
            if unchanged and (
                (
                    vector is None
                    and worst[i] <= settings.alert_on
                    and callsign not in self._sharing
                )
                or (
                    vector is not None
                    and not course_worst[i] > settings.alert_on
                    and time - vector.since < settings.min_hold
                )
            ):
                # What _decide would do with these probabilities: leave a navigation at most
                # alert_on alone, and hold a vector at most alert_on for its min_hold.
                continue
            command = self._decide(
                time,
                traffic,
                intent,
                i,
                intruders,
                np.array([held[row] for row in by_own[i]]) if unchanged else None,
            )
            if command is not None:
                commands.append(command)
                if self.vectors_flown:
                    intent[i] = command.heading
                    redirected.add(i)
        commands.extend(self._drop_vectors_of(traffic, ~covered))
        # the intents changed: the pairs' probabilities after this tick's decisions, again for
        # the pairs of a commanded own ship (its nominal heading changed) or, when vectors are
        # flown, of a commanded intruder (its intent changed); the others keep theirs
        if commands:
            commanded = {command.callsign for command in commands}
            changed = np.array([c in commanded for c in traffic.callsigns], dtype=bool)
            again = ok & (changed[own] | (changed[intruder] if self.vectors_flown else False))
            nominal[again] = self._probability(
                traffic,
                own[again],
                intruder[again],
                self._nominal_headings(traffic, intent)[own[again]],
                intent,
            )
        advice = self._advice(traffic, intent, own, intruder, ok, nominal)
        self._forget_senses(traffic, advice)
        return TickResult(advice, commands, int(len(own)), selection.dropped)

    def _nominal_headings(self, traffic: Traffic, intent: np.ndarray) -> np.ndarray:
        """What each own ship would fly if left alone: its route (the resume course) once
        vectored."""
        nominal = intent.copy()
        if self.vectors:
            vectored = [i for i, c in enumerate(traffic.callsigns) if c in self.vectors]
            waypoint = traffic.next_waypoint[vectored]
            known = np.all(np.isfinite(waypoint), axis=1)
            # as _resume_course: the course to the next waypoint where it is known
            nominal[vectored] = np.where(
                known,
                bearing(traffic.position[vectored], np.where(known[:, None], waypoint, 0.0)),
                [
                    self._resume_course(traffic, i) if not k else 0.0
                    for i, k in zip(vectored, known)
                ],
            )
        return nominal

    def _states(
        self,
        traffic: Traffic,
        own: np.ndarray,
        intruder: np.ndarray,
        own_heading: np.ndarray,
        intruder_heading: np.ndarray,
    ) -> np.ndarray:
        """Relative (u, w, c) of pairs once both have turned onto the given headings.

        Each aircraft turns from its present heading at the table's rate and then holds the
        new heading; the pair is evaluated when both turns have ended. The same prediction
        from either aircraft of a pair, so that what one resumes on, the other does not alert on.

        Args:
            own, intruder: (m,) indices; own_heading: (m, ...) [rad]; intruder_heading: (m,) [rad].

        Returns:
            (m, ..., 3).
        """
        rate = self.lookup.parameters.turn_rate
        extra = np.asarray(own_heading).ndim - 1
        shape = (slice(None),) + (None,) * extra
        change = wrap(own_heading - traffic.heading[own][shape])
        end, heading, duration = turned(
            traffic.position[own][shape],
            traffic.heading[own][shape],
            traffic.speed[own][shape],
            change,
            rate,
        )
        other_end, other_heading, other_duration = turned(
            traffic.position[intruder],
            traffic.heading[intruder],
            traffic.speed[intruder],
            wrap(intruder_heading - traffic.heading[intruder]),
            rate,
        )
        both = np.maximum(duration, other_duration[shape])
        own_velocity = velocity(heading, traffic.speed[own][shape])
        other_velocity = velocity(other_heading, traffic.speed[intruder])[shape]
        own_then = end + own_velocity * (both - duration)[..., None]
        other_then = other_end[shape] + other_velocity * (both - other_duration[shape])[..., None]
        return probe_coordinates(other_then - own_then, other_velocity - own_velocity)

    def _probability(
        self,
        traffic: Traffic,
        own: np.ndarray,
        intruder: np.ndarray,
        own_heading: np.ndarray,
        intent: np.ndarray,
        whole_pass: bool = False,
    ) -> np.ndarray:
        """Probability of pairs with the own ships flying ``own_heading`` and the intruders their
        intents.

        ``whole_pass``: judged on the whole pass (:meth:`ProbeLookup.probability`), as for
        resuming.
        """
        if len(own) == 0:
            return np.zeros(0)
        state = self._states(
            traffic, own, intruder, np.asarray(own_heading, float), intent[intruder]
        )
        return self.lookup.probability(state, whole_pass, self.settings.pass_window)

    def _action_values(
        self,
        traffic: Traffic,
        intent: np.ndarray,
        i: int,
        intruders: np.ndarray,
        base_heading: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Q (whole pass) and post-manoeuvre signed miss distance, shape (m intruders, k actions),
        for changes from ``base_heading`` (intruders on their intents, turns modelled as in
        :meth:`_states`)."""
        m = len(intruders)
        headings = np.broadcast_to(base_heading + self.changes, (m, len(self.changes)))
        state = self._states(traffic, np.full(m, i), intruders, headings, intent[intruders])
        return self.lookup.probability(state, True, self.settings.pass_window), state[..., 1]

    def _decide(
        self,
        time: float,
        traffic: Traffic,
        intent: np.ndarray,
        i: int,
        intruders: np.ndarray,
        held: np.ndarray | None = None,
    ) -> ResolutionCommand | None:
        """What own ship ``i`` does about ``intruders``; ``held``: the probabilities of its course
        (its vector, else its intent) against them, if already known."""
        settings = self.settings
        callsign = traffic.callsigns[i]
        vector = self.vectors.get(callsign)
        base = vector.heading if vector is not None else float(intent[i])
        if held is None:
            held = self._probability(
                traffic,
                np.full(len(intruders), i),
                intruders,
                np.full(len(intruders), base),
                intent,
            )
        navigation = held

        def worst() -> int:  # the most dangerous intruder of the navigation (when vectoring)
            return int(intruders[int(np.nanargmax(navigation))]) if len(navigation) else 0

        if vector is None:
            if callsign in self._sharing:
                # The first aircraft of the pair counted on this one to share the resolution: it
                # turns unless its course already clears the whole pass to the target.
                held = self._probability(
                    traffic,
                    np.full(len(intruders), i),
                    intruders,
                    np.full(len(intruders), base),
                    intent,
                    whole_pass=True,
                )
                trigger = settings.target
            else:
                trigger = settings.alert_on
            if not held.size or not np.nanmax(held) > trigger:
                return None
            return self._vector(
                time, traffic, intent, i, intruders, base, float(np.nanmax(held)), worst()
            )
        if held.size and np.nanmax(held) > settings.alert_on:
            return self._vector(
                time, traffic, intent, i, intruders, base, float(np.nanmax(held)), worst()
            )
        if time - vector.since < settings.min_hold:
            return None
        course = self._resume_course(traffic, i)
        resumed = self._probability(
            traffic,
            np.full(len(intruders), i),
            intruders,
            np.full(len(intruders), course),
            intent,
            whole_pass=True,
        )
        if resumed.size and np.nanmax(resumed) > settings.alert_off:
            return None
        del self.vectors[callsign]
        return ResolutionCommand(
            callsign,
            True,
            course,
            float(np.nanmax(resumed)) if resumed.size else 0.0,
            traffic.callsigns[intruders[int(np.nanargmax(resumed))]] if resumed.size else "",
        )

    def _vector(
        self,
        time: float,
        traffic: Traffic,
        intent: np.ndarray,
        i: int,
        intruders: np.ndarray,
        base: float,
        probability: float,
        worst: int,
    ) -> ResolutionCommand:
        """Vector own ship ``i`` onto the smallest coherent heading change from ``base`` that is
        safe enough."""
        values, miss = self._action_values(traffic, intent, i, intruders, base)
        callsign = traffic.callsigns[i]
        coherent = np.ones(len(self.changes), dtype=bool)
        radius = self.lookup.parameters.protected_radius
        for row, j in enumerate(intruders):
            sense = self.senses.get(frozenset((callsign, traffic.callsigns[j])))
            if sense is not None:
                # Keep the pair's sense wherever the manoeuvre still matters for this pair.
                coherent &= (
                    (np.sign(miss[row]) == sense)
                    | (np.abs(miss[row]) > 2.0 * radius)
                    | (values[row] <= 0.0)
                )
        worst_value = np.nan_to_num(values, nan=1.0).max(axis=0)
        shared = self._shared_choice(traffic, intent, i, intruders, base, values, coherent)
        choice = shared if shared is not None else self._smallest_safe(worst_value, coherent)
        if shared is not None:
            self._sharing.add(
                traffic.callsigns[
                    int(intruders[int(np.nanargmax(np.nan_to_num(values[:, 0], nan=-1.0)))])
                ]
            )
        heading = float(wrap(base + self.changes[choice]))
        vector = self.vectors.get(callsign)
        if vector is None:
            vector = self.vectors[callsign] = Vector(
                heading, time, resume_heading=self._resume_course(traffic, i)
            )
        vector.heading, vector.since = heading, time
        for row, j in enumerate(intruders):
            if (
                values[row, 0] > self.settings.traffic
                or values[row, choice] > self.settings.traffic
                or traffic.callsigns[j] == traffic.callsigns[worst]
            ):
                key = frozenset((callsign, traffic.callsigns[j]))
                vector.intruders.add(traffic.callsigns[j])
                if key not in self.senses:
                    after = miss[row, choice]
                    self.senses[key] = float(np.sign(after)) if after != 0.0 else 1.0
        return ResolutionCommand(callsign, False, heading, probability, traffic.callsigns[worst])

    def _shared_choice(
        self,
        traffic: Traffic,
        intent: np.ndarray,
        i: int,
        intruders: np.ndarray,
        base: float,
        values: np.ndarray,
        coherent: np.ndarray,
    ) -> int | None:
        """The smallest own change that is safe if the partner also turns, by at most as much.

        The partner is the most dangerous intruder when it too is under this logic and has no
        vector yet (``settings.share`` and ``vectors_flown``): it is decided after the own ship
        in the same tick and then finds a change of its own, seeing the own ship's vector. Two
        turns of half the size cost about half the extra path of one (it grows as the square of
        the heading change). The joint manoeuvre must keep the pair's sense; every other
        intruder must be cleared by the own ship's change alone. None: no partner, or no such
        change.
        """
        if (
            not (self.settings.share and self.vectors_flown)
            or not len(intruders)
            or traffic.callsigns[i] in self.vectors
        ):
            # shared only when a resolution starts, not when a vector is strengthened
            return None
        row = int(np.nanargmax(np.nan_to_num(values[:, 0], nan=-1.0)))
        j = int(intruders[row])
        if traffic.callsigns[j] in self.vectors or (
            self._owned is not None and not self._owned[j]
        ):
            return None
        speed_i, speed_j = traffic.speed[i], traffic.speed[j]
        rate = self.lookup.parameters.turn_rate
        end_i, heading_i, duration_i = turned(
            traffic.position[i],
            traffic.heading[i],
            speed_i,
            wrap(base + self.changes - traffic.heading[i]),
            rate,
        )
        end_j, heading_j, duration_j = turned(
            traffic.position[j],
            traffic.heading[j],
            speed_j,
            wrap(intent[j] + self.changes - traffic.heading[j]),
            rate,
        )
        # (own action, partner action)
        both = np.maximum(duration_i[:, None], duration_j[None, :])
        velocity_i, velocity_j = velocity(heading_i, speed_i), velocity(heading_j, speed_j)
        position_i = (
            end_i[:, None, :] + velocity_i[:, None, :] * (both - duration_i[:, None])[..., None]
        )
        position_j = (
            end_j[None, :, :] + velocity_j[None, :, :] * (both - duration_j[None, :])[..., None]
        )
        state = probe_coordinates(
            position_j - position_i, velocity_j[None, :, :] - velocity_i[:, None, :]
        )
        joint = np.nan_to_num(
            self.lookup.probability(state, True, self.settings.pass_window), nan=1.0
        )
        sense = self.senses.get(frozenset((traffic.callsigns[i], traffic.callsigns[j])))
        if sense is not None:
            joint = np.where(np.sign(state[..., 1]) == sense, joint, 1.0)
        others = np.delete(np.nan_to_num(values, nan=1.0), row, axis=0).max(axis=0, initial=0.0)
        sizes = np.abs(self.changes)
        for a in self._by_size:
            if a == 0 or not coherent[a] or others[a] > self.settings.target:
                continue
            partner = sizes <= sizes[a] + 1e-9
            if np.any(joint[a, partner] <= self.settings.target):
                return int(a)
        return None

    def _smallest_safe(self, worst_value: np.ndarray, coherent: np.ndarray) -> int:
        """Index of the smallest change with a value <= target (coherent first), else the least
        dangerous."""
        return smallest_safe_change(self.changes, worst_value, self.settings.target, coherent)

    def _drop_vectors_of(self, traffic: Traffic, uncovered: np.ndarray) -> list[ResolutionCommand]:
        """Resume aircraft of ours whose speed left the table: no advice for them any more."""
        commands = []
        for index in np.flatnonzero(uncovered).tolist():
            callsign = traffic.callsigns[index]
            if self.vectors.pop(callsign, None) is not None:
                commands.append(
                    ResolutionCommand(
                        callsign, True, self._resume_course(traffic, index), math.nan, ""
                    )
                )
        return commands

    # ------------------------------------------------------------------ advice
    def _advice(
        self,
        traffic: Traffic,
        intent: np.ndarray,
        own: np.ndarray,
        intruder: np.ndarray,
        ok: np.ndarray,
        nominal: np.ndarray,
    ) -> list[PairAdvice]:
        """The advice of the pairs worth reporting, after this tick's decisions.

        Reported: pairs whose probability (both on their intents) reaches ``report``, and
        pairs with an aircraft outside the table's speeds whose straight-line closest
        approach comes within 2 Rc inside the look-ahead (status OUT_OF_TABLE_SPEEDS, no advice).
        """
        settings = self.settings
        relative = traffic.position[intruder] - traffic.position[own]
        closing = velocity(traffic.heading[intruder], traffic.speed[intruder]) - velocity(
            traffic.heading[own], traffic.speed[own]
        )
        time_to, distance = closest_approach(relative, closing)
        parameters = self.lookup.parameters
        relevant = (
            (distance < 2.0 * parameters.protected_radius)
            & (time_to >= 0.0)
            & (time_to <= parameters.horizon)
        )
        reported = np.flatnonzero(
            (ok & (np.nan_to_num(nominal, nan=-1.0) >= settings.report)) | (~ok & relevant)
        )
        own, intruder, relative = own[reported], intruder[reported], relative[reported]
        values = np.zeros((len(reported), len(self.changes)))
        good = ok[reported]
        if np.any(good):
            values[good] = self.lookup.action_values(
                traffic.position[own[good]],
                traffic.heading[own[good]],
                traffic.speed[own[good]],
                traffic.position[intruder[good]],
                velocity(intent[intruder[good]], traffic.speed[intruder[good]]),
            )
        cos_h, sin_h = np.cos(traffic.heading[own]), np.sin(traffic.heading[own])
        states = np.stack(
            [
                cos_h * relative[:, 0] + sin_h * relative[:, 1],
                -sin_h * relative[:, 0] + cos_h * relative[:, 1],
                np.mod(traffic.heading[intruder] - traffic.heading[own], 2.0 * np.pi),
            ],
            axis=1,
        )
        advice: list[PairAdvice] = []
        for row, (i, j) in enumerate(zip(own.tolist(), intruder.tolist())):
            pair = reported[row]
            own_call, intruder_call = traffic.callsigns[i], traffic.callsigns[j]
            if not good[row]:
                advice.append(
                    PairAdvice(
                        own_call,
                        intruder_call,
                        PairStatus.OUT_OF_TABLE_SPEEDS,
                        math.nan,
                        AlertLevel.CLEAR,
                        0.0,
                        float(time_to[pair]),
                        float(distance[pair]),
                        np.zeros(0),
                        states[row],
                    )
                )
                continue
            vector = self.vectors.get(own_call)
            if vector is not None and intruder_call in vector.intruders:
                level, change = (
                    AlertLevel.RESOLUTION_ADVISORY,
                    float(wrap(vector.heading - traffic.heading[i])),
                )
            elif nominal[pair] >= settings.traffic:
                level, change = AlertLevel.TRAFFIC_ADVISORY, 0.0
            else:
                level, change = AlertLevel.CLEAR, 0.0
            advice.append(
                PairAdvice(
                    own_call,
                    intruder_call,
                    PairStatus.OK,
                    float(nominal[pair]),
                    level,
                    change,
                    float(time_to[pair]),
                    float(distance[pair]),
                    values[row],
                    states[row],
                )
            )
        return advice

    def _forget_senses(self, traffic: Traffic, advice: list[PairAdvice]) -> None:
        """A pair's sense ends once neither aircraft holds a vector against the other and the pair
        is clear."""
        active = {
            frozenset((a.own, a.intruder)) for a in advice if a.alert_level != AlertLevel.CLEAR
        }
        for key in list(self.senses):
            held = any(c in self.vectors and key - {c} <= self.vectors[c].intruders for c in key)
            if key not in active and not held:
                del self.senses[key]
        present = set(traffic.callsigns)
        for vector in self.vectors.values():
            vector.intruders &= present
