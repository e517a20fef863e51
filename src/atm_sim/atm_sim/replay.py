"""Replay of recorded surveillance: each aircraft's track in the map frame at any publish time.

Input: the usable reports of a recording (:class:`~atm_sim.state_vectors.StateVectors`) and the
graph's frame (:class:`~atm_common.geodesy.LocalTangentPlane`). Every report goes to the map
frame at once (x, y the tangent-plane east and north, z the barometric altitude above the
origin's height; ground velocity as the rate of change of that position, meridian convergence
included). Then, per aircraft:

* **Repeated positions.** A report of a moving aircraft (reported ground speed above
  ``MOVING_SPEED``) at exactly the position of its previous report is that earlier position
  stamped again (OpenSky state vectors carry the last position received until a new one
  arrives): it is left out and counted, so that the track is interpolated between fresh
  positions only.
* **Outliers.** Reports are taken in time order against the last accepted one: a report
  farther away than ``max_speed`` x dt + ``position_tolerance`` horizontally, or
  ``max_vertical_speed`` x dt + ``altitude_tolerance`` vertically, is a jump beyond the
  aircraft's envelope and is rejected. When ``reacquire`` rejected reports in a row agree with
  one another, they are the aircraft's track from then on (the earlier reports, if fewer than
  ``reacquire`` since the last such switch, are rejected instead: they were the jump); the
  track is not interpolated across the switch. Every rejected report is counted.
* **Interpolation.** At a time between two accepted reports at most ``max_gap`` apart, the
  position and velocity are interpolated linearly (the turn rate is the change of track
  between them).
* **Stale positions.** Past its last report, or inside a longer gap, an aircraft coasts on its
  last velocity for up to ``stale_timeout``; after that it is dropped (counted once per drop)
  until its next report, when it enters again.
* **Airspeed.** With a known wind (a :class:`~atm_common.wind.WindModel`, or a uniform wind),
  the air velocity is the ground velocity less the wind at the aircraft: true airspeed is its
  horizontal magnitude and the heading its direction. Without one, true airspeed is the
  ground speed and the heading the track, and the snapshot says so (``wind_known`` False).
* **Type.** Wake category, ICAO type and mass from the type designator
  (:mod:`atm_sim.aircraft_types`; ``ZZZZ`` and a default when unknown).

Numpy, pyproj (through atm_common.geodesy) and OpenAP's data only; no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from atm_common.aircraft import AircraftSnapshot, FlightMode
from atm_common.geodesy import LocalTangentPlane
from atm_common.units import wrap_angle
from atm_common.wind import WindModel

from .aircraft_types import AircraftType, aircraft_type
from .state_vectors import StateVectors

#: [m/s] an aircraft reported faster than this over the ground cannot be at the same position
#: twice.
MOVING_SPEED = 10.0


@dataclass(frozen=True)
class ReplaySettings:
    """How tracks are cleaned and held.

    Attributes:
        stale_timeout: [s] an aircraft coasts this long past a report with no next one in reach,
            then is dropped.
        max_gap: [s] reports further apart are not interpolated across.
        max_speed: [m/s] horizontal speed implied between two reports above which the later is
            a jump (400 m/s, 778 kt: beyond any airliner's ground speed).
        max_vertical_speed: [m/s] the same for the altitude (100 m/s, about 20,000 ft/min).
        position_tolerance: [m] allowance for position noise in the jump test (OpenSky state
            vectors stamp positions up to a few seconds late: 4 s at 250 m/s is 1 km).
        altitude_tolerance: [m] allowance for altitude noise (one 100 ft step and more).
        reacquire: rejected reports in a row, consistent with one another, that become the
            track.
    """

    stale_timeout: float = 30.0
    max_gap: float = 60.0
    max_speed: float = 400.0
    max_vertical_speed: float = 100.0
    position_tolerance: float = 1000.0
    altitude_tolerance: float = 150.0
    reacquire: int = 3

    def __post_init__(self) -> None:
        for name in (
            "stale_timeout",
            "max_gap",
            "max_speed",
            "max_vertical_speed",
            "position_tolerance",
            "altitude_tolerance",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {value}")
        if self.reacquire < 1:
            raise ValueError(f"reacquire must be at least 1, got {self.reacquire}")


@dataclass(frozen=True)
class Track:
    """One aircraft's accepted reports in the map frame.

    Attributes:
        icao24: its address.
        times: (k,) increasing [s since the epoch].
        position: (k, 3) map frame [m].
        velocity: (k, 3) rate of change of the map position [m/s].
        callsigns: (k,) as reported ("" none).
        joined: (k,) True where the report may be interpolated with the next one (the last is
            False).
        aircraft_type: its type data.
    """

    icao24: str
    times: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    callsigns: np.ndarray
    joined: np.ndarray
    aircraft_type: AircraftType


@dataclass
class Snapshot:
    """The live aircraft at one time (all arrays of shape (m,) or (m, 3)).

    Attributes:
        time: [s since the epoch].
        icao24, callsign: identification (callsign: reported, else the upper-case address;
            unique within the snapshot).
        position: (m, 3) map frame [m].
        ground_velocity: (m, 3) [m/s].
        true_airspeed: (m,) [m/s].
        heading: (m,) ENU yaw of the air velocity [rad].
        turn_rate: (m,) [rad/s].
        coasting: (m,) past its last report (no interpolation partner).
        entry_time: (m,) when it last became live [s since the epoch].
        types: one AircraftType per aircraft.
        wind_known: the airspeeds are from ground velocity less a known wind.
        dropped: aircraft dropped as stale since the previous snapshot.
    """

    time: float
    icao24: list[str]
    callsign: list[str]
    position: np.ndarray
    ground_velocity: np.ndarray
    true_airspeed: np.ndarray
    heading: np.ndarray
    turn_rate: np.ndarray
    coasting: np.ndarray
    entry_time: np.ndarray
    types: list[AircraftType]
    wind_known: bool
    dropped: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.icao24)

    def aircraft_snapshots(self) -> list[AircraftSnapshot]:
        """The core records the graph's AircraftStateArray is built from (en-route aircraft
        following no route of ours: LATERAL_NAVIGATION with an empty route)."""
        # As the simulator: flight-path angle from the climb rate over the horizontal airspeed.
        path_angle = np.arctan2(self.ground_velocity[:, 2], np.maximum(self.true_airspeed, 1e-9))
        return [
            AircraftSnapshot(
                callsign=self.callsign[i],
                wake_category=self.types[i].wake_category,
                icao_type=self.types[i].icao_type,
                position=(
                    float(self.position[i, 0]),
                    float(self.position[i, 1]),
                    float(self.position[i, 2]),
                ),
                true_airspeed=float(self.true_airspeed[i]),
                ground_velocity=(
                    float(self.ground_velocity[i, 0]),
                    float(self.ground_velocity[i, 1]),
                    float(self.ground_velocity[i, 2]),
                ),
                heading=float(self.heading[i]),
                turn_rate=float(self.turn_rate[i]),
                flight_path_angle=float(path_angle[i]),
                mass=float(self.types[i].mass),
                flight_mode=int(FlightMode.LATERAL_NAVIGATION),
                entry_time=float(self.entry_time[i]),
            )
            for i in range(len(self))
        ]


def reject_outliers(
    times: np.ndarray, position: np.ndarray, settings: ReplaySettings
) -> tuple[np.ndarray, np.ndarray]:
    """Which reports of one aircraft are accepted (module docstring), and where its track breaks.

    Args:
        times: (k,) increasing [s].
        position: (k, 3) map frame [m].

    Returns:
        (accepted (k,) bool, breaks (k,) bool: an accepted report that starts a reacquired
        track, not to be interpolated with the accepted report before it).
    """
    count = times.shape[0]
    accepted = np.zeros(count, bool)
    breaks = np.zeros(count, bool)
    if count == 0:
        return accepted, breaks

    def consistent(a: int, b: int) -> bool:
        dt = times[b] - times[a]
        horizontal = math.hypot(position[b, 0] - position[a, 0], position[b, 1] - position[a, 1])
        vertical = abs(position[b, 2] - position[a, 2])
        return (
            horizontal <= settings.max_speed * dt + settings.position_tolerance
            and vertical <= settings.max_vertical_speed * dt + settings.altitude_tolerance
        )

    dt = np.diff(times)
    steps = np.hypot(*np.diff(position[:, :2], axis=0).T)
    climbs = np.abs(np.diff(position[:, 2]))
    if np.all(steps <= settings.max_speed * dt + settings.position_tolerance) and np.all(
        climbs <= settings.max_vertical_speed * dt + settings.altitude_tolerance
    ):
        accepted[:] = True
        return accepted, breaks

    segment = [0]  # accepted reports since the last break
    accepted[0] = True
    pending: list[int] = []
    for index in range(1, count):
        if consistent(segment[-1], index):
            segment.append(index)
            accepted[index] = True
            pending = []
            continue
        if pending and not consistent(pending[-1], index):
            pending = []
        pending.append(index)
        if len(pending) >= settings.reacquire:
            if len(segment) < settings.reacquire:
                accepted[segment] = False  # the short segment was the jump
                breaks[segment] = False
            accepted[pending] = True
            breaks[pending[0]] = bool(np.any(accepted[: pending[0]]))
            segment, pending = list(pending), []
    return accepted, breaks


class Replay:
    """Every aircraft's cleaned track, and the live picture at any time.

    Args:
        vectors: the recording's usable reports.
        frame: the graph's frame.
        settings: cleaning and holding (default ReplaySettings()).
        type_database: icao24 -> ICAO designator, for tables without a typecode.

    Attributes:
        tracks: one Track per aircraft with an accepted report.
        outliers: reports rejected as jumps.
        repeated_positions: reports left out as an earlier position stamped again.
        stale_drops: aircraft dropped as stale so far (grows as :meth:`snapshot` moves on).
    """

    def __init__(
        self,
        vectors: StateVectors,
        frame: LocalTangentPlane,
        settings: ReplaySettings | None = None,
        type_database: dict[str, str] | None = None,
    ) -> None:
        self.frame = frame
        self.settings = settings or ReplaySettings()
        self.start = vectors.start
        self.end = vectors.end
        x, y, z = frame.geodetic_to_map(
            vectors.latitude_deg, vectors.longitude_deg, vectors.altitude
        )
        vx, vy, vz = frame.local_to_map_velocity(
            vectors.latitude_deg,
            vectors.longitude_deg,
            vectors.altitude,
            vectors.east_velocity,
            vectors.north_velocity,
            vectors.vertical_rate,
        )
        position = np.stack([x, y, z], axis=1)
        velocity = np.stack([vx, vy, vz], axis=1)
        self.tracks: list[Track] = []
        self.outliers = 0
        self.repeated_positions = 0
        types = type_database or {}
        moving = np.hypot(vectors.east_velocity, vectors.north_velocity) > MOVING_SPEED
        for icao24, span in vectors.aircraft():
            repeated = np.zeros(span.stop - span.start, bool)
            repeated[1:] = (
                (np.diff(vectors.latitude_deg[span]) == 0.0)
                & (np.diff(vectors.longitude_deg[span]) == 0.0)
                & moving[span][1:]
            )
            self.repeated_positions += int(np.count_nonzero(repeated))
            rows = np.arange(span.start, span.stop)[~repeated]
            times = vectors.time[rows]
            accepted, breaks = reject_outliers(times, position[rows], self.settings)
            self.outliers += int(np.count_nonzero(~accepted))
            if not accepted.any():
                continue
            kept_times = times[accepted]
            joined = np.zeros(kept_times.shape[0], bool)
            joined[:-1] = (np.diff(kept_times) <= self.settings.max_gap) & ~breaks[accepted][1:]
            designators = [c for c in vectors.typecode[rows][accepted] if c]
            designator = designators[-1] if designators else types.get(icao24, "")
            self.tracks.append(
                Track(
                    icao24=icao24,
                    times=kept_times,
                    position=position[rows][accepted],
                    velocity=velocity[rows][accepted],
                    callsigns=vectors.callsign[rows][accepted],
                    joined=joined,
                    aircraft_type=aircraft_type(designator),
                )
            )
        self._first = np.array([t.times[0] for t in self.tracks])
        self._last = np.array([t.times[-1] for t in self.tracks])
        # Every track's reports end to end, and a key that sorts them by track, then time, so that
        # one searchsorted finds each live track's report at or before a time.
        self._offsets = np.concatenate([[0], np.cumsum([len(t.times) for t in self.tracks])])
        flat = [
            np.concatenate(arrays) if arrays else np.zeros(0)
            for arrays in (
                [t.times for t in self.tracks],
                [t.position for t in self.tracks],
                [t.velocity for t in self.tracks],
                [t.joined for t in self.tracks],
                [t.callsigns for t in self.tracks],
            )
        ]
        self._times, self._position, self._velocity, joined, self._callsigns = flat
        self._joined: np.ndarray = np.asarray(joined, dtype=bool)
        self._position = self._position.reshape(-1, 3)
        self._velocity = self._velocity.reshape(-1, 3)
        self._track_index = np.repeat(np.arange(len(self.tracks)), np.diff(self._offsets))
        self._key_scale = (self.end - self.start) + self.settings.stale_timeout + 1.0
        self._keys = self._track_index * self._key_scale + (self._times - self.start)
        self._live: dict[int, float] = {}  # track index -> entry time
        self.stale_drops = 0
        self._previous_time = -math.inf

    @property
    def aircraft(self) -> int:
        """Aircraft with at least one accepted report."""
        return len(self.tracks)

    @property
    def types_unknown(self) -> int:
        """Aircraft whose type is the default (no designator OpenAP knows)."""
        return sum(1 for track in self.tracks if not track.aircraft_type.known)

    def reset(self) -> None:
        """Forget who is live (for a replay that starts again)."""
        self._live.clear()
        self._previous_time = -math.inf

    def snapshot(
        self,
        time: float,
        wind: WindModel | None = None,
        uniform_wind: tuple[float, float] | None = None,
    ) -> Snapshot:
        """The live aircraft at ``time`` [s since the epoch] (times should not go back; a time
        before the previous one resets who is live).

        Args:
            wind: the known wind field in the map frame, if any.
            uniform_wind: (east, north) [m/s] of a known uniform wind, used without ``wind``.
        """
        if time < self._previous_time:
            self.reset()
        self._previous_time = time
        stale = self.settings.stale_timeout
        candidates = np.flatnonzero((self._first <= time) & (self._last + stale >= time))
        k = (
            np.searchsorted(
                self._keys, candidates * self._key_scale + (time - self.start), side="right"
            )
            - 1
        )
        age = time - self._times[k]
        interpolated = self._joined[k] & (age > 0.0)
        live = interpolated | (age <= stale)
        candidates, k, age, interpolated = candidates[live], k[live], age[live], interpolated[live]
        after = np.where(interpolated, k + 1, k)
        span = np.where(interpolated, self._times[after] - self._times[k], 1.0)
        weight = np.where(interpolated, age / span, 0.0)[:, None]
        position_array = (1 - weight) * self._position[k] + weight * self._position[after]
        velocity_now = (1 - weight) * self._velocity[k] + weight * self._velocity[after]
        coasting_position = self._position[k] + self._velocity[k] * age[:, None]
        position_array = np.where(interpolated[:, None], position_array, coasting_position)
        ground = np.where(interpolated[:, None], velocity_now, self._velocity[k])
        turn = np.asarray(
            wrap_angle(
                np.arctan2(self._velocity[after, 1], self._velocity[after, 0])
                - np.arctan2(self._velocity[k, 1], self._velocity[k, 0])
            )
        )
        turn_rates = np.where(interpolated, turn / span, 0.0)
        coasting = ~interpolated & (age > 0.0)
        indices = [int(i) for i in candidates]
        callsigns = [
            str(self._callsigns[j]) or self.tracks[i].icao24.upper() for i, j in zip(indices, k)
        ]
        live_set = set(indices)
        dropped = [self.tracks[i].icao24 for i in self._live if i not in live_set]
        self.stale_drops += len(dropped)
        self._live = {i: self._live.get(i, time) for i in indices}
        position_array = position_array.reshape(-1, 3)
        ground = ground.reshape(-1, 3)
        air = ground[:, :2].copy()
        wind_known = wind is not None or uniform_wind is not None
        if wind is not None and len(indices):
            air -= wind.deterministic(position_array[:, :2], time)
        elif uniform_wind is not None:
            air -= np.asarray(uniform_wind, dtype=float)
        seen: set[str] = set()
        unique = []
        for i, callsign in zip(indices, callsigns):
            name = callsign if callsign not in seen else self.tracks[i].icao24.upper()
            seen.add(name)
            unique.append(name)
        return Snapshot(
            time=float(time),
            icao24=[self.tracks[i].icao24 for i in indices],
            callsign=unique,
            position=position_array,
            ground_velocity=ground,
            true_airspeed=np.hypot(air[:, 0], air[:, 1]),
            heading=np.arctan2(air[:, 1], air[:, 0]),
            turn_rate=np.asarray(turn_rates, dtype=float).reshape(-1),
            coasting=np.asarray(coasting, dtype=bool).reshape(-1),
            entry_time=np.array([self._live[i] for i in indices], dtype=float),
            types=[self.tracks[i].aircraft_type for i in indices],
            wind_known=wind_known,
            dropped=dropped,
        )
