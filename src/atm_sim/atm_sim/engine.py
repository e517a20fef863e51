"""The simulation engine: flies every aircraft, evolves wind and weather, obeys commands.

En-route aircraft are unicycles (thesis Eq. 3.29 and 4.16): per physics step ``dt``

    p += dt (s (cos h, sin h) + w_det(p, t) + w_sto)
    h += dt (r + nu)

where ``r`` is the turn rate, ``w_sto`` the correlated stochastic wind and ``nu`` actuator
noise on the turn rate, both drawn every wind sample period and held in between (or
supplied by an injected ``Disturbance``). The turn rate comes from one of three lateral modes:

* lateral navigation (LNAV, flight mode LATERAL_NAVIGATION): the aircraft flies its flight
  plan's route leg by leg, holding the leg's track. Leg = the great... straight line from the
  previous waypoint (first: the start position, or the position where navigation resumed) to
  the next. Commanded track = leg track - atan(xte / L), the intercept bounded to
  MAX_INTERCEPT, with xte the cross-track error (left of the leg positive) and
  L = ground speed x CROSS_TRACK_TIME_CONSTANT, so that small errors decay as
  exp(-t / CROSS_TRACK_TIME_CONSTANT); commanded heading = commanded track + the wind
  correction angle for the deterministic wind (the flight management system's wind
  estimate; the stochastic wind is a gust it does not know and corrects through xte).
  A waypoint is sequenced (fly-by) when the distance to go along the leg falls below the
  turn anticipation R tan(dchi / 2), R = ground speed / standard turn rate, dchi the course
  change there; the last one when it is passed. After the last waypoint the aircraft holds
  the last leg's track until it leaves the domain.
* heading hold (a HEADING vector, flight mode CONTROL_HEADING while turning, CONTROL_SPEED
  once the heading is captured): the same heading loop with a fixed target.
* open turn (a TURN_RATE vector, flight mode CONTROL_HEADING): ``r`` is the commanded rate;
  the turn-rate noise is not corrected (the thesis's model, Eq. 3.29).

The heading loop of the first two is deadbeat, limited to the standard turn rate:
r = clip(wrap(h_c - h) / dt, +-standard rate), so the turn-rate noise leaves a heading
error of dt nu after each step instead of a random walk. HEADING and TURN_RATE leave LNAV;
RESUME_NAV flies direct from the present position to the next waypoint (a new leg) and
engages LNAV again; ROUTE replaces the waypoints still to fly (direct to the first). While
climbing or descending the flight mode is CONTROL_ALTITUDE.

Arrivals follow the terminal-area graph at a commanded speed per edge and fly holding
patterns at nodes (section 5.2); they land when they reach their runway node.

Flight plans (``flight_plans()``) cover every aircraft not yet gone: en-route ones active and
pending, arrivals active and pending; ``flight_plan_version`` changes whenever one changes
(a reroute, a runway change, an aircraft leaving or landing), not when one spawns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol

import numpy as np

from atm_common.aircraft import AircraftSnapshot, Command, CommandType, FlightMode
from atm_common.airspace import LANDING_SPEED, REPRESENTATIVE_TYPE, ArrivalSpec, WakeCategory
from atm_common.flight_plan import FlightPlan, arrival_flight_plan, en_route_flight_plan
from atm_common.scenario import ArrivalSpecs, EnRouteSpec, Scenario, exit_waypoint
from atm_common.units import wrap_angle
from atm_common.weather import StormCell, StormTruth

from .performance import FuelModel
from .wind_sampling import CorrelatedWindSampler

GLIDE_SLOPE = math.radians(3.0)
FUEL_PERIOD = 60.0  # [s] fuel is burnt in steps of this length (mass changes slowly)
#: [s] time constant of the cross-track loop: small cross-track errors decay as exp(-t / this).
CROSS_TRACK_TIME_CONSTANT = 60.0
#: [rad] largest intercept angle towards the leg.
MAX_INTERCEPT = math.radians(45.0)
#: [rad] largest course change that turn anticipation allows for (beyond: anticipate this much).
MAX_ANTICIPATED_TURN = math.radians(120.0)
#: [m] legs shorter than this are sequenced at once.
MIN_LEG_LENGTH = 1.0
_TWO_PI = 2.0 * math.pi
# Flight modes as plain ints (np.where converts an IntEnum member through Python every call).
_LNAV = int(FlightMode.LATERAL_NAVIGATION)
_CONTROL_SPEED = int(FlightMode.CONTROL_SPEED)
_CONTROL_HEADING = int(FlightMode.CONTROL_HEADING)
_CONTROL_ALTITUDE = int(FlightMode.CONTROL_ALTITUDE)
#: Every aircraft, as an index: a view where an index array would copy.
_ALL = slice(None)


class _Legs(NamedTuple):
    """What the en-route aircraft's legs give every step, made again only when a leg changes.

    Attributes:
        vector: leg_end - leg_start (n, 2) [m]; length: its norm (n,) [m];
        safe_length: the length, at least 1e-9 m (n,); unit: vector / safe_length (n, 2);
        track: the leg's track atan2(unit) (n,) [rad];
        tan_half_turn: tan(min(|course change|, MAX_ANTICIPATED_TURN) / 2) (n,);
        has_next: a waypoint is left after the one flown to (n,) bool.
    """

    vector: np.ndarray
    length: np.ndarray
    safe_length: np.ndarray
    unit: np.ndarray
    track: np.ndarray
    tan_half_turn: np.ndarray
    has_next: np.ndarray


def _no_legs() -> _Legs:
    empty = np.zeros(0)
    return _Legs(np.zeros((0, 2)), empty, empty, np.zeros((0, 2)), empty, empty, empty > 0)


class CommandRejected(ValueError):
    """A command the simulator does not obey, with the reason."""


class Disturbance(Protocol):
    """Supplies the stochastic wind and turn-rate noise instead of the simulation's own draws.

    ``sample`` is called at every wind-sample-period boundary and whenever aircraft join the
    fleet; its values are held until the next call. A benchmark passes the same object (or
    equal ones) to every arm so that each flies through exactly the same disturbance.
    """

    def sample(
        self, time: float, callsigns: list[str], positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Disturbance now for the en-route fleet.

        Args:
            time: sim time [s].
            callsigns: the en-route aircraft, in the order of ``positions``.
            positions: ENU (east, north), shape (n, 2) [m].

        Returns:
            (stochastic wind velocity (n, 2) [m/s], turn-rate noise (n,) [rad/s]).
        """
        ...


@dataclass
class Arrival:
    """An arrival on the graph: flying edge route[leg] -> route[leg + 1]."""

    spec: ArrivalSpec
    route: list[str]
    runway: str
    mass: float
    leg: int = 0
    progress: float = 0.0  # [m] along the current edge
    speed: float = 0.0  # [m/s] on the current edge
    hold_remaining: float = 0.0  # [s] of holding left at route[leg]
    hold_elapsed: float = 0.0  # [s] into the current holds
    # node -> holding patterns to fly there
    holds_at: dict[str, int] = field(default_factory=dict)
    speed_at: dict[str, float] = field(default_factory=dict)  # node -> speed from that node on
    node_times: dict[str, float] = field(default_factory=dict)  # node -> time it was crossed [s]
    landed_time: float | None = None


@dataclass(frozen=True)
class LandingRecord:
    """One landing: who, where and when (sim time [s])."""

    callsign: str
    wake_category: int
    runway: str
    time: float
    entry_time: float


class Simulation:
    """The whole simulated world, advanced one physics step at a time.

    Args:
        scenario: what to simulate.
        seed: seeds every random draw (same seed and commands, same run).
        physics_step: integration step [s].
        disturbance: if given, supplies the stochastic wind and turn-rate noise (see
            Disturbance) in place of the internal draws; None = drawn from ``seed``.
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int = 0,
        physics_step: float = 1.0,
        disturbance: Disturbance | None = None,
    ) -> None:
        if not physics_step > 0:
            raise ValueError("physics_step must be positive")
        self.scenario = scenario
        self.dt = float(physics_step)
        self._disturbance = disturbance
        self.time = scenario.start_time
        self.steps = 0
        self._rng = np.random.default_rng([seed, 0x51A])
        self._fuel = FuelModel()
        self._wind_sampler = CorrelatedWindSampler()
        self.events: list[str] = []
        self.landings: list[LandingRecord] = []
        self.commands_accepted = 0
        self.commands_rejected = 0
        # En-route fleet, structure of arrays.
        self._pending_en_route = sorted(scenario.en_route, key=lambda a: a.spawn_time)
        self.callsigns: list[str] = []
        self.icao_types: list[str] = []
        self.wake = np.zeros(0, dtype=int)
        self.position = np.zeros((0, 3))
        self.heading = np.zeros(0)
        self.airspeed = np.zeros(0)
        self.turn_rate = np.zeros(0)
        self.vertical_speed = np.zeros(0)
        self.mass = np.zeros(0)
        self.target_heading = np.zeros(0)  # [rad] heading of a HEADING vector, NaN = none
        self.target_altitude = np.zeros(0)
        self.mode = np.zeros(0, dtype=int)
        self.stochastic_wind = np.zeros((0, 2))
        self.turn_noise = np.zeros(0)
        # Lateral navigation: per aircraft whether it is engaged, the leg it flies (ENU (n, 2)
        # [m]), the index in its plan's route of the waypoint it flies to (len(route) = all
        # passed), the course change at that waypoint [rad], and whether a HEADING vector's
        # heading has been captured.
        self.on_route = np.zeros(0, dtype=bool)
        self.leg_start = np.zeros((0, 2))
        self.leg_end = np.zeros((0, 2))
        self.next_waypoint = np.zeros(0, dtype=int)
        self.route_size = np.zeros(0, dtype=int)  # waypoints in each plan's route
        self.course_change = np.zeros(0)
        self.heading_captured = np.zeros(0, dtype=bool)
        # the next step's turn reaches the commanded heading
        self._capturing = np.zeros(0, dtype=bool)
        # What a state record says besides numbers (callsign, type, remaining route) changes
        # when labels_version does: each change takes the next value of one counter, so that a
        # (callsign, version) names one set of labels. fleet_version changes whenever aircraft
        # join or leave the en-route fleet (its order changes then).
        self.labels_version = np.zeros(0, dtype=np.int64)
        self._labels_counter = 0
        self.fleet_version = 0
        self._wind_key: tuple[int, int, int] | None = None  # see _wind_here
        self._wind_cache = np.zeros((0, 2))
        self._legs_key: tuple[int, int, int] | None = None  # see _legs
        self._legs_cache = _no_legs()
        self._directions: tuple[np.ndarray, np.ndarray] | None = None  # see _heading_directions
        # Flight plans of the en-route aircraft, active and pending, by callsign.
        self._plans: dict[str, FlightPlan] = {
            spec.callsign: self._en_route_plan(spec) for spec in scenario.en_route
        }
        self.flight_plan_version = 0
        self._wind_sample_index = -1
        self._fuel_index = -1
        # Arrivals.
        self._pending_arrivals = list(scenario.arrivals.aircraft) if scenario.arrivals else []
        # Arrivals not yet in the airspace that already received commands (known flight plans).
        self._announced: dict[str, Arrival] = {}
        # entry node -> shortest route to the default runway
        self._default_routes: dict[str, list[str]] = {}
        self.arrivals: list[Arrival] = []
        # Weather.
        self.storms = StormTruth(list(scenario.weather.cells), self._rng)
        self._rotation_index = -1
        self._spawn()
        self._steer()
        self._resample_rotation_if_due()

    # ------------------------------------------------------------------ stepping
    @property
    def finished(self) -> bool:
        return self.time >= self.scenario.end_time - 1e-9

    def step(self) -> None:
        """Advance the world by one physics step."""
        dt = self.dt
        self._resample_wind_if_due()
        self._burn_fuel_if_due()
        self._fly_en_route(dt)
        self._fly_arrivals(dt)
        self.storms.step(dt)
        self.time += dt
        self.steps += 1
        self._resample_rotation_if_due()
        self._remove_departed()
        self._spawn()
        self._steer()

    def _resample_wind_if_due(self, force: bool = False) -> None:
        """Draw the stochastic wind and turn-rate noise at each sample-period boundary.

        ``force`` redraws them now (the fleet changed).
        """
        wind = self.scenario.wind
        index = int(math.floor((self.time - self.scenario.start_time) / wind.sample_period + 1e-9))
        boundary = index != self._wind_sample_index
        if not (boundary or force):
            return
        self._wind_sample_index = index
        if self._disturbance is not None:
            self.stochastic_wind, self.turn_noise = self._injected_disturbance()
            return
        self.stochastic_wind = self._wind_sampler.sample(
            self.position[:, :2], wind.sigma, wind.beta, self._rng
        )
        self.turn_noise = self.scenario.turn_rate_noise_std * self._rng.standard_normal(
            len(self.callsigns)
        )

    def _injected_disturbance(self) -> tuple[np.ndarray, np.ndarray]:
        """The injected disturbance now, checked: ((n, 2) [m/s], (n,) [rad/s]), finite."""
        n = len(self.callsigns)
        if self._disturbance is None:
            raise RuntimeError("no disturbance was injected")
        wind, noise = self._disturbance.sample(
            self.time, list(self.callsigns), self.position[:, :2].copy()
        )
        wind = np.array(wind, dtype=float)
        noise = np.array(noise, dtype=float)
        if n == 0 and wind.size == 0:
            wind = wind.reshape(0, 2)
        if wind.shape != (n, 2) or noise.shape != (n,):
            raise ValueError(
                f"disturbance returned wind {wind.shape} and turn noise {noise.shape} for {n} "
                "aircraft"
            )
        if not (np.all(np.isfinite(wind)) and np.all(np.isfinite(noise))):
            raise ValueError("disturbance returned a non-finite value")
        return wind, noise

    def _burn_fuel_if_due(self) -> None:
        """Burn fuel for the fuel period ahead at each fuel-period boundary (OpenAP fuel flow)."""
        index = int(math.floor((self.time - self.scenario.start_time) / FUEL_PERIOD + 1e-9))
        if index != self._fuel_index:
            self._fuel_index = index
            self.mass = self._fuel.burn(
                self.icao_types,
                self.mass,
                self.airspeed,
                self.position[:, 2],
                self.vertical_speed,
                FUEL_PERIOD,
            )

    def _resample_rotation_if_due(self) -> None:
        """Redraw the cells' rotation every rotation period (Eq. 4.3).

        At a forecast issue time the truth is observed, so its rotation is zero there
        (theta_t = 0 in Eq. 4.3) and drawn uniformly from [-a, a] at the periods after it.
        """
        weather = self.scenario.weather
        elapsed = self.time - self.scenario.start_time
        index = int(math.floor(elapsed / weather.rotation_period + 1e-9))
        if index != self._rotation_index:
            self._rotation_index = index
            since_issue = math.remainder(index * weather.rotation_period, weather.forecast_period)
            if abs(since_issue) < 1e-6:
                self.storms.angles = np.zeros(len(self.storms.nominal))
            else:
                self.storms.resample_rotation()

    def deterministic_wind(self, positions: np.ndarray) -> np.ndarray:
        """Deterministic wind now at ENU positions (n, 2) [m] -> (n, 2) [m/s]."""
        return self.scenario.wind.deterministic(positions, self.time)

    def _wind_here(self) -> np.ndarray:
        """Deterministic wind now at every en-route aircraft (n, 2) [m/s], evaluated once per
        step: positions move only in ``step`` and the fleet changes with ``fleet_version``."""
        key = (self.steps, self.fleet_version, len(self.callsigns))
        if self._wind_key != key:
            self._wind_cache = self.deterministic_wind(self.position[:, :2])
            self._wind_key = key
        return self._wind_cache

    def _ground_velocity(self, deterministic: np.ndarray | None = None) -> np.ndarray:
        """Ground velocities (n, 2) [m/s]: air velocity plus deterministic wind
        (``deterministic`` (n, 2) [m/s] if already evaluated at the present positions) and
        stochastic wind."""
        air = self.airspeed[:, None] * self._heading_directions()
        if len(self.callsigns) == 0:
            return air
        if deterministic is None:
            deterministic = self._wind_here()
        air += deterministic
        air += self.stochastic_wind
        return air

    def _heading_directions(self) -> np.ndarray:
        """(cos h, sin h) of every en-route aircraft's heading (n, 2), read-only. Kept while the
        headings stay the same: the states published after a step and the next step's motion
        need them at the same headings (sine and cosine cost more than the rest of the motion
        at 1,000 aircraft). Compared by value, so headings written in place are seen too."""
        kept = self._directions
        if kept is not None and np.array_equal(kept[0], self.heading):
            return kept[1]
        directions = np.empty((len(self.heading), 2))
        np.cos(self.heading, out=directions[:, 0])
        np.sin(self.heading, out=directions[:, 1])
        directions.flags.writeable = False
        self._directions = (self.heading.copy(), directions)
        return directions

    def _fly_en_route(self, dt: float) -> None:
        """Fly one step at the turn rates set by ``_steer`` (or a TURN_RATE command), then sequence
        waypoints."""
        if not self.callsigns:
            return
        envelope = self.scenario.envelope
        climbing = ~np.isnan(self.target_altitude)
        self.vertical_speed[:] = 0.0
        wind = self._wind_here()
        self.position[:, :2] += dt * self._ground_velocity(wind)
        if climbing.any():
            gap = self.target_altitude[climbing] - self.position[climbing, 2]
            self.vertical_speed[climbing] = np.clip(
                gap / dt, -envelope.vertical_rate, envelope.vertical_rate
            )
            self.position[:, 2] += dt * self.vertical_speed
            reached = np.flatnonzero(climbing)[
                np.abs(self.target_altitude[climbing] - self.position[climbing, 2]) < 1e-6
            ]
            self.target_altitude[reached] = np.nan
        self.heading = _wrapped(self.heading + dt * (self.turn_rate + self.turn_noise))
        self.heading_captured |= self._capturing & ~np.isnan(self.target_heading)
        lnav = self._lnav_index()
        if not isinstance(lnav, slice) and not lnav.size:
            return
        # The turn radius needs the ground speed only roughly: the wind at the start of the
        # step will do.
        along = _ground_speed_along(self._legs().unit[lnav], self.airspeed[lnav], wind[lnav])
        self._sequence_waypoints(lnav, along)

    def _lnav_index(self) -> np.ndarray | slice:
        """The aircraft in LNAV: every one (``_ALL``, the common case, where indexing makes views),
        or their indices."""
        return _ALL if self.on_route.all() else np.flatnonzero(self.on_route)

    def _steer(self, index: np.ndarray | None = None) -> None:
        """Set the turn rates of the next step for the aircraft ``index`` (default: all) that steer
        a heading.

        LNAV aircraft steer the heading of ``_lnav_heading``, HEADING vectors their target heading,
        both through the deadbeat heading loop (``_heading_loop``); open turns keep their rate.
        """
        if index is None and len(self.callsigns) and self.on_route.all():
            # Every aircraft in LNAV (the common case): whole arrays, no index copies.
            commanded = self._lnav_heading(_ALL, self._wind_here())
            if not np.isnan(commanded).any():
                rate, arriving = _heading_loop(
                    commanded, self.heading, self.scenario.envelope.standard_turn_rate, self.dt
                )
                self.turn_rate[:] = rate
                self._capturing[:] = arriving
                self._refresh_modes()
                return
        index = np.arange(len(self.callsigns)) if index is None else np.asarray(index, dtype=int)
        if index.size == 0:
            self._refresh_modes()
            return
        commanded = self.target_heading[index].copy()
        lnav = self.on_route[index]
        if np.any(lnav):
            wind = self._wind_here()[index[lnav]]
            commanded[lnav] = self._lnav_heading(index[lnav], wind)
        steering = ~np.isnan(commanded)
        rate, arriving = _heading_loop(
            commanded[steering],
            self.heading[index[steering]],
            self.scenario.envelope.standard_turn_rate,
            self.dt,
        )
        self.turn_rate[index[steering]] = rate
        self._capturing[index] = False
        self._capturing[index[steering]] = arriving
        self._refresh_modes()

    def _legs(self) -> _Legs:
        """Every en-route aircraft's leg (:class:`_Legs`), made again only when a leg or the
        fleet changed: legs, their course changes and the waypoints left are set by
        ``_set_leg`` and ``_advance_leg``, which relabel the aircraft."""
        key = (self._labels_counter, self.fleet_version, len(self.callsigns))
        if self._legs_key != key:
            vector = self.leg_end - self.leg_start
            length = np.linalg.norm(vector, axis=1)
            safe_length = np.maximum(length, 1e-9)
            unit = vector / safe_length[:, None]
            turn = np.minimum(np.abs(self.course_change), MAX_ANTICIPATED_TURN)
            self._legs_cache = _Legs(
                vector=vector,
                length=length,
                safe_length=safe_length,
                unit=unit,
                track=np.arctan2(unit[:, 1], unit[:, 0]),
                tan_half_turn=np.tan(turn / 2),
                has_next=self.next_waypoint < self.route_size,
            )
            self._legs_key = key
        return self._legs_cache

    def _leg_directions(self, index: np.ndarray) -> np.ndarray:
        """Unit vectors (k, 2) along the legs of the aircraft ``index`` (k,)."""
        return self._legs().unit[index]

    def _lnav_heading(self, index: np.ndarray | slice, wind: np.ndarray) -> np.ndarray:
        """Commanded headings [rad] (k,) of the LNAV aircraft ``index`` (k,) in deterministic wind
        (k, 2) [m/s].

        Commanded track = leg track - atan(xte / L), bounded to MAX_INTERCEPT, with
        L = ground speed along the leg x CROSS_TRACK_TIME_CONSTANT; commanded heading = that
        track plus the wind correction angle that makes the air plus wind velocity point along it.
        """
        legs = self._legs()
        unit = legs.unit[index]
        offset = self.position[index, :2] - self.leg_start[index]
        # [m], left of the leg positive
        cross_track = unit[:, 0] * offset[:, 1] - unit[:, 1] * offset[:, 0]
        airspeed = self.airspeed[index]
        along_speed = np.maximum(_ground_speed_along(unit, airspeed, wind), 1.0)
        # np.minimum(np.maximum(.)) is np.clip without its Python-level dispatch
        intercept = np.minimum(
            np.maximum(
                np.arctan(cross_track / (along_speed * CROSS_TRACK_TIME_CONSTANT)), -MAX_INTERCEPT
            ),
            MAX_INTERCEPT,
        )
        track = legs.track[index] - intercept
        across_wind = -wind[:, 0] * np.sin(track) + wind[:, 1] * np.cos(track)
        return _wrapped(
            track - np.arcsin(np.minimum(np.maximum(across_wind / airspeed, -1.0), 1.0))
        )

    def _sequence_waypoints(self, index: np.ndarray | slice, ground_speed: np.ndarray) -> None:
        """Sequence the waypoints that the LNAV aircraft ``index`` (k,) have reached (fly-by, see
        module docstring).

        Args:
            index: the aircraft (k,), or ``_ALL``.
            ground_speed: their ground speeds along the leg (k,) [m/s], for the turn radius.
        """
        legs = self._legs()
        length = legs.length[index]
        along = (
            np.einsum(
                "ij,ij->i", self.position[index, :2] - self.leg_start[index], legs.vector[index]
            )
            / legs.safe_length[index]
        )
        anticipation = (
            ground_speed / self.scenario.envelope.standard_turn_rate * legs.tan_half_turn[index]
        )
        due = (length - along <= anticipation) & legs.has_next[index]
        if not due.any():
            return
        passed = np.flatnonzero(due) if isinstance(index, slice) else index[due]
        for i in passed.tolist():
            self._advance_leg(i)

    def _advance_leg(self, i: int) -> None:
        """Aircraft ``i`` passed the waypoint it flew to: fly the next leg, or hold the last one's
        track."""
        route = self._plans[self.callsigns[i]].route
        passed = int(self.next_waypoint[i])
        if passed + 1 < len(route):
            self._set_leg(i, route[passed][1][:2], passed + 1)
        else:
            self.next_waypoint[i] = len(route)
            self.course_change[i] = 0.0
            self._relabel(i)

    def _relabel(self, i: int) -> None:
        """The labels of en-route aircraft ``i`` (its remaining route) changed."""
        self._labels_counter += 1
        self.labels_version[i] = self._labels_counter

    def _set_leg(self, i: int, start: np.ndarray, to: int) -> None:
        """Aircraft ``i`` flies from ``start`` (2,) [m] to waypoint ``to`` of its route.

        A leg shorter than MIN_LEG_LENGTH is sequenced at once; a last waypoint that close
        leaves a leg through it along the present heading, whose track is then held.
        """
        route = self._plans[self.callsigns[i]].route
        start = np.array(start[:2], dtype=float)
        while to < len(route) and np.linalg.norm(route[to][1][:2] - start) < MIN_LEG_LENGTH:
            start = route[to][1][:2].copy()
            to += 1
        self._relabel(i)
        if to >= len(route):
            direction = np.array([math.cos(self.heading[i]), math.sin(self.heading[i])])
            self.leg_start[i], self.leg_end[i] = start - 1000.0 * direction, start
            self.next_waypoint[i], self.course_change[i] = len(route), 0.0
            return
        end = route[to][1][:2]
        self.leg_start[i], self.leg_end[i], self.next_waypoint[i] = start, end, to
        self.course_change[i] = 0.0
        if to + 1 < len(route):
            after = route[to + 1][1][:2] - end
            self.course_change[i] = wrap_angle(
                math.atan2(after[1], after[0]) - math.atan2(end[1] - start[1], end[0] - start[0])
            )

    def _refresh_modes(self) -> None:
        """Flight modes from the autopilot state (see the module docstring)."""
        altitude_held = np.isnan(self.target_altitude)
        if self.on_route.all() and altitude_held.all():
            self.mode = np.full(len(self.on_route), _LNAV)
            return
        lateral = np.where(
            self.on_route,
            _LNAV,
            np.where(
                ~np.isnan(self.target_heading) & self.heading_captured,
                _CONTROL_SPEED,
                _CONTROL_HEADING,
            ),
        )
        self.mode = np.where(~altitude_held, _CONTROL_ALTITUDE, lateral).astype(int)

    def _fly_arrivals(self, dt: float) -> None:
        if not self.arrivals:
            return
        specs = self._arrival_specs()
        graph, holding_time = specs.graph, specs.holding_time
        for arrival in self.arrivals:
            remaining = dt
            while remaining > 1e-12 and arrival.landed_time is None:
                if arrival.hold_remaining > 0:
                    used = min(remaining, arrival.hold_remaining)
                    arrival.hold_remaining -= used
                    arrival.hold_elapsed += used
                    remaining -= used
                    continue
                edge = graph.edges[(arrival.route[arrival.leg], arrival.route[arrival.leg + 1])]
                to_go = edge.length - arrival.progress
                if arrival.speed * remaining < to_go:
                    arrival.progress += arrival.speed * remaining
                    break
                remaining -= to_go / arrival.speed
                node = edge.end
                crossing = self.time + dt - remaining
                arrival.node_times[node] = crossing
                if graph.is_runway(node) and arrival.leg + 2 == len(arrival.route):
                    arrival.landed_time = crossing
                    self.landings.append(
                        LandingRecord(
                            arrival.spec.callsign,
                            int(arrival.spec.wake_category),
                            arrival.runway,
                            crossing,
                            arrival.spec.entry_time,
                        )
                    )
                    self.events.append(f"{arrival.spec.callsign} landed on {arrival.runway}")
                    self.flight_plan_version += 1
                    break
                self._enter_node(arrival, arrival.leg + 1, holding_time)

    def _enter_node(self, arrival: Arrival, leg: int, holding_time: float) -> None:
        """Start edge ``leg`` of the route: fly pending holds at its first node, set its speed."""
        graph = self._arrival_specs().graph
        arrival.leg = leg
        arrival.progress = 0.0
        node = arrival.route[leg]
        holds = arrival.holds_at.pop(node, 0)
        arrival.hold_remaining = holds * holding_time
        arrival.hold_elapsed = 0.0
        if holds:
            self.events.append(f"{arrival.spec.callsign} holding {holds}x at {node}")
        edge = graph.edges[(node, arrival.route[leg + 1])]
        arrival.speed = arrival.speed_at.pop(
            node, LANDING_SPEED[arrival.spec.wake_category] * edge.speed_factor
        )

    def _spawn(self) -> None:
        joined = False
        while self._pending_en_route and self._pending_en_route[0].spawn_time <= self.time + 1e-9:
            self._add_en_route(self._pending_en_route.pop(0))
            joined = True
        if joined:
            self._resample_wind_if_due(force=True)
        while self._pending_arrivals and self._pending_arrivals[0].entry_time <= self.time + 1e-9:
            spec = self._pending_arrivals.pop(0)
            arrival = self._announced.pop(spec.callsign, None) or self._new_arrival(spec)
            # It crossed the entry fix at entry_time, possibly inside the last step: holds there
            # first.
            late = self.time - spec.entry_time
            held = min(late, arrival.hold_remaining)
            arrival.hold_remaining -= held
            arrival.hold_elapsed += held
            arrival.progress = arrival.speed * (late - held)
            self.arrivals.append(arrival)
            self.events.append(
                f"{spec.callsign} ({WakeCategory(spec.wake_category).name}) entered at "
                f"{spec.entry_node}"
            )

    def _new_arrival(self, spec: ArrivalSpec) -> Arrival:
        """An arrival at its entry fix: default route and runway, nominal speed, holds not yet
        assigned."""
        specs = self._arrival_specs()
        arrival = Arrival(
            spec=spec,
            route=self._default_route(spec.entry_node),
            runway=specs.default_runway,
            mass=self._fuel.initial_mass(spec.icao_type, spec.wake_category, landing=True),
        )
        arrival.node_times[spec.entry_node] = spec.entry_time
        self._enter_node(arrival, 0, specs.holding_time)
        return arrival

    def _add_en_route(self, spec: EnRouteSpec) -> None:
        self.callsigns.append(spec.callsign)
        self.icao_types.append(spec.icao_type)
        self.wake = np.append(self.wake, int(spec.wake_category))
        self.position = np.vstack([self.position, spec.position[None, :]])
        self.heading = np.append(self.heading, spec.heading)
        self.airspeed = np.append(self.airspeed, spec.airspeed)
        self.turn_rate = np.append(self.turn_rate, 0.0)
        self.vertical_speed = np.append(self.vertical_speed, 0.0)
        mass = (
            spec.mass
            if spec.mass is not None
            else self._fuel.initial_mass(spec.icao_type, spec.wake_category)
        )
        self.mass = np.append(self.mass, mass)
        self.target_heading = np.append(self.target_heading, np.nan)
        self.target_altitude = np.append(self.target_altitude, np.nan)
        self.mode = np.append(self.mode, int(FlightMode.LATERAL_NAVIGATION))
        self.on_route = np.append(self.on_route, True)
        self.leg_start = np.vstack([self.leg_start, np.zeros((1, 2))])
        self.leg_end = np.vstack([self.leg_end, np.zeros((1, 2))])
        self.next_waypoint = np.append(self.next_waypoint, 0)
        self.route_size = np.append(self.route_size, len(self._plans[spec.callsign].route))
        self.course_change = np.append(self.course_change, 0.0)
        self.heading_captured = np.append(self.heading_captured, False)
        self._capturing = np.append(self._capturing, False)
        self.labels_version = np.append(self.labels_version, 0)
        self.fleet_version += 1
        self._set_leg(len(self.callsigns) - 1, spec.position[:2], 0)
        self.events.append(f"{spec.callsign} ({spec.icao_type}) appeared")

    def _en_route_plan(self, spec: EnRouteSpec) -> FlightPlan:
        """The flight plan of an en-route aircraft: its route, or the exit waypoint along its
        heading."""
        route = spec.route or (
            exit_waypoint(spec.callsign, spec.position, spec.heading, self.scenario.domain),
        )
        altitude = (
            spec.requested_altitude
            if spec.requested_altitude is not None
            else float(spec.position[2])
        )
        speed = spec.requested_speed if spec.requested_speed is not None else spec.airspeed
        return en_route_flight_plan(
            spec.callsign, spec.icao_type, spec.wake_category, route, altitude, speed
        )

    def _remove_departed(self) -> None:
        east_min, east_max, north_min, north_max = self.scenario.domain
        if self.callsigns:
            x, y = self.position[:, 0], self.position[:, 1]
            if (
                x.min() >= east_min
                and x.max() <= east_max
                and y.min() >= north_min
                and y.max() <= north_max
            ):
                return  # every aircraft inside (the common case; four reductions)
            outside = (x < east_min) | (x > east_max) | (y < north_min) | (y > north_max)
            if np.any(outside):
                for index in np.flatnonzero(outside):
                    self.events.append(f"{self.callsigns[index]} left the domain")
                    del self._plans[self.callsigns[index]]
                self._keep_en_route(~outside)
                self.flight_plan_version += 1

    def _keep_en_route(self, keep: np.ndarray) -> None:
        self.fleet_version += 1
        self.callsigns = [c for c, k in zip(self.callsigns, keep) if k]
        self.icao_types = [t for t, k in zip(self.icao_types, keep) if k]
        for name in (
            "wake",
            "position",
            "heading",
            "airspeed",
            "turn_rate",
            "vertical_speed",
            "mass",
            "target_heading",
            "target_altitude",
            "mode",
            "stochastic_wind",
            "turn_noise",
            "on_route",
            "leg_start",
            "leg_end",
            "next_waypoint",
            "route_size",
            "course_change",
            "heading_captured",
            "_capturing",
            "labels_version",
        ):
            setattr(self, name, getattr(self, name)[keep])

    def remove_landed(self) -> list[Arrival]:
        """Drop and return the arrivals that have landed (after they were reported once)."""
        landed = [a for a in self.arrivals if a.landed_time is not None]
        self.arrivals = [a for a in self.arrivals if a.landed_time is None]
        return landed

    # ------------------------------------------------------------------ commands
    def apply_command(self, command: Command) -> None:
        """Obey a command, or raise CommandRejected with the reason (nothing changes then)."""
        if command.callsign in self.callsigns:
            self._command_en_route(self.callsigns.index(command.callsign), command)
        else:
            arrival = next(
                (a for a in self.arrivals if a.spec.callsign == command.callsign), None
            ) or self._announced_arrival(command.callsign)
            if arrival is None:
                raise CommandRejected(f"unknown callsign {command.callsign!r}")
            self._command_arrival(arrival, command)
        self.commands_accepted += 1

    def _announced_arrival(self, callsign: str) -> Arrival | None:
        """The arrival that will enter under ``callsign``, prepared at its entry fix, or None.

        Commands for it (e.g. holds at the entry fix, a runway) take effect when it enters.
        """
        if callsign in self._announced:
            return self._announced[callsign]
        spec = next((s for s in self._pending_arrivals if s.callsign == callsign), None)
        if spec is None:
            return None
        return self._announced.setdefault(callsign, self._new_arrival(spec))

    def _command_en_route(self, index: int, command: Command) -> None:
        envelope = self.scenario.envelope
        kind = command.command_type
        if kind == CommandType.TURN_RATE:
            value = _finite(command.turn_rate, "turn_rate")
            if abs(value) > envelope.max_turn_rate + 1e-12:
                raise CommandRejected(
                    f"turn rate {value:.4f} rad/s exceeds the envelope's "
                    f"{envelope.max_turn_rate:.4f}"
                )
            self.turn_rate[index] = value
            self.target_heading[index] = np.nan
            self.on_route[index] = False
        elif kind == CommandType.HEADING:
            self.target_heading[index] = wrap_angle(_finite(command.heading, "heading"))
            self.heading_captured[index] = False
            self.on_route[index] = False
        elif kind == CommandType.SPEED:
            self.airspeed[index] = _within(
                command.airspeed, envelope.min_speed, envelope.max_speed, "airspeed", "m/s"
            )
        elif kind == CommandType.ALTITUDE:
            self.target_altitude[index] = _within(
                command.altitude, envelope.min_altitude, envelope.max_altitude, "altitude", "m"
            )
        elif kind == CommandType.RESUME_NAV:
            self._resume_navigation(index)
        elif kind == CommandType.ROUTE:
            self._reroute_en_route(index, command.route)
        else:
            raise CommandRejected(
                f"command type {kind} does not apply to en-route aircraft {self.callsigns[index]}"
            )
        self._steer(np.array([index]))

    def _resume_navigation(self, index: int) -> None:
        """RESUME_NAV: direct from the present position to the next waypoint, LNAV engaged."""
        callsign = self.callsigns[index]
        route = self._plans[callsign].route
        if self.next_waypoint[index] >= len(route):
            raise CommandRejected(
                f"{callsign} has no waypoint of its flight plan left to resume navigation to"
            )
        self._direct_to(index, int(self.next_waypoint[index]))

    def _direct_to(self, index: int, to: int) -> None:
        self.on_route[index] = True
        self.target_heading[index] = np.nan
        self.heading_captured[index] = False
        self._set_leg(index, self.position[index, :2], to)

    def _reroute_en_route(self, index: int, names: tuple[str, ...]) -> None:
        """ROUTE for an en-route aircraft: the waypoints still to fly become ``names`` (scenario
        waypoints), flown direct to the first; the plan changes."""
        callsign = self.callsigns[index]
        waypoints = self.scenario.waypoints
        names = tuple(str(n) for n in names)
        unknown = [n for n in names if n not in waypoints]
        if not names or unknown:
            raise CommandRejected(
                f"route {list(names)} for {callsign} must name scenario waypoints"
                + (f" (unknown: {', '.join(unknown)})" if unknown else "")
            )
        plan = self._plans[callsign]
        passed = int(self.next_waypoint[index])
        route = plan.route[:passed] + tuple(
            (n, np.array([*waypoints[n], plan.requested_altitude])) for n in names
        )
        if [n for n, _ in route] != list(plan.route_names):
            self._plans[callsign] = replace(plan, route=route)
            self.route_size[index] = len(route)
            self.flight_plan_version += 1
        self._direct_to(index, passed)

    def _command_arrival(self, arrival: Arrival, command: Command) -> None:
        before = (list(arrival.route), arrival.runway)
        self._obey_arrival(arrival, command)
        if (arrival.route, arrival.runway) != before:
            self.flight_plan_version += 1

    def _obey_arrival(self, arrival: Arrival, command: Command) -> None:
        specs = self._arrival_specs()
        graph = specs.graph
        envelope = self.scenario.envelope
        kind = command.command_type
        ahead = arrival.route[arrival.leg + 1 :]  # nodes not yet reached
        at_node = arrival.hold_remaining > 0 or arrival.progress == 0.0  # still at route[leg]
        if kind == CommandType.SPEED:
            value = _finite(command.airspeed, "airspeed")
            node = command.node or arrival.route[arrival.leg]
            if command.node and (
                node not in ahead[:-1] and not (at_node and node == arrival.route[arrival.leg])
            ):
                raise CommandRejected(
                    f"node {node!r} is not ahead of {arrival.spec.callsign} on its route"
                )
            position = arrival.route.index(node, arrival.leg)
            edge = graph.edges[(node, arrival.route[position + 1])]
            nominal = LANDING_SPEED[arrival.spec.wake_category] * edge.speed_factor
            low, high = envelope.arrival_speed_range
            if not low * nominal <= value <= high * nominal:
                raise CommandRejected(
                    f"speed {value:.1f} m/s outside [{low * nominal:.1f}, {high * nominal:.1f}] "
                    f"on {node}->{edge.end}"
                )
            if command.node and position > arrival.leg:
                arrival.speed_at[node] = value
            else:
                arrival.speed = value
        elif kind == CommandType.HOLD:
            holds = int(command.holds)
            if not 0 <= holds <= envelope.max_holds:
                raise CommandRejected(
                    f"{holds} holding patterns outside [0, {envelope.max_holds}]"
                )
            node = command.node
            if at_node and node == arrival.route[arrival.leg]:
                arrival.hold_remaining += holds * specs.holding_time
            elif node in ahead[:-1]:
                arrival.holds_at[node] = holds
            else:
                raise CommandRejected(
                    f"node {node!r} is not a holding node ahead of {arrival.spec.callsign}"
                )
        elif kind == CommandType.ROUTE:
            route = [str(n) for n in command.route]
            if (
                not route
                or route[0] != arrival.route[arrival.leg + 1]
                or not graph.is_route(route)
            ):
                raise CommandRejected(
                    f"route {route} must start at the next node "
                    f"{arrival.route[arrival.leg + 1]!r} "
                    "and follow graph edges to a runway node"
                )
            self._reroute(arrival, arrival.route[: arrival.leg + 1] + route)
            if arrival.runway not in graph.runways[route[-1]]:
                arrival.runway = graph.runways[route[-1]][0]
        elif kind == CommandType.RUNWAY:
            runway_node = graph.runway_node_of(command.runway)
            if runway_node is None:
                raise CommandRejected(f"unknown runway {command.runway!r}")
            if arrival.route[-1] != runway_node:
                tail = graph.shortest_route(arrival.route[arrival.leg + 1], runway_node)
                if tail is None:
                    raise CommandRejected(
                        f"no route from {arrival.route[arrival.leg + 1]} to runway "
                        f"{command.runway}"
                    )
                self._reroute(arrival, arrival.route[: arrival.leg + 1] + tail)
            arrival.runway = command.runway
        else:
            raise CommandRejected(
                f"command type {kind} does not apply to arrival {arrival.spec.callsign}"
            )

    @staticmethod
    def _reroute(arrival: Arrival, route: list[str]) -> None:
        kept = set(route[arrival.leg + 1 :])
        arrival.route = route
        arrival.holds_at = {n: h for n, h in arrival.holds_at.items() if n in kept}
        arrival.speed_at = {n: s for n, s in arrival.speed_at.items() if n in kept}

    def reject(self) -> None:
        """Count a command rejected before it reached the engine (e.g. malformed message)."""
        self.commands_rejected += 1

    # ------------------------------------------------------------------ observation
    def snapshot(self) -> list[AircraftSnapshot]:
        """Every aircraft now, en-route first, then arrivals (landed ones included once)."""
        velocity = self._ground_velocity()
        columns = zip(
            self.callsigns,
            self.wake.tolist(),
            self.icao_types,
            self.position.tolist(),
            self.airspeed.tolist(),
            velocity.tolist(),
            self.vertical_speed.tolist(),
            self.heading.tolist(),
            self.turn_rate.tolist(),
            np.arctan2(self.vertical_speed, self.airspeed).tolist(),
            self.mass.tolist(),
            self.mode.tolist(),
            self.next_waypoint.tolist(),
        )
        snapshots = [
            AircraftSnapshot(
                callsign,
                wake,
                icao_type,
                tuple(position),
                airspeed,
                (ground[0], ground[1], climb),
                heading,
                turn_rate,
                path_angle,
                mass,
                mode,
                route=self._plans[callsign].route_names[passed:],
            )
            for (
                callsign,
                wake,
                icao_type,
                position,
                airspeed,
                ground,
                climb,
                heading,
                turn_rate,
                path_angle,
                mass,
                mode,
                passed,
            ) in columns
        ]
        snapshots.extend(self.arrival_snapshots())
        return snapshots

    def arrival_snapshots(self) -> list[AircraftSnapshot]:
        """Every arrival now (landed ones included once), as in :meth:`snapshot`."""
        return [self._arrival_snapshot(a) for a in self.arrivals]

    def en_route_numbers(self) -> np.ndarray:
        """What changes every step of the en-route aircraft, as :meth:`snapshot` gives it.

        Returns:
            (n, 11), the order of atm_msgs/AircraftState's float64 fields from ``position``
            to ``mass``: position (3) [m], true airspeed [m/s], ground velocity (3) [m/s],
            heading [rad], turn rate [rad/s], flight-path angle [rad], mass [kg]. The flight
            modes are ``mode``.
        """
        numbers = np.empty((len(self.callsigns), 11))
        numbers[:, 0:3] = self.position
        numbers[:, 3] = self.airspeed
        numbers[:, 4:6] = self._ground_velocity()
        numbers[:, 6] = self.vertical_speed
        numbers[:, 7] = self.heading
        numbers[:, 8] = self.turn_rate
        if self.vertical_speed.any():
            numbers[:, 9] = np.arctan2(self.vertical_speed, self.airspeed)
        else:
            numbers[:, 9] = 0.0  # arctan2(0, airspeed > 0), level flight
        numbers[:, 10] = self.mass
        return numbers

    def en_route_labels(self, index: int) -> tuple[str, int, str, tuple[str, ...]]:
        """(callsign, wake category, ICAO type, remaining route) of en-route aircraft ``index``,
        as :meth:`snapshot` gives them (they change when ``labels_version[index]`` does)."""
        callsign = self.callsigns[index]
        passed = int(self.next_waypoint[index])
        return (
            callsign,
            int(self.wake[index]),
            self.icao_types[index],
            self._plans[callsign].route_names[passed:],
        )

    def _arrival_snapshot(self, arrival: Arrival) -> AircraftSnapshot:
        specs = self._arrival_specs()
        graph = specs.graph
        start, end = arrival.route[arrival.leg], arrival.route[arrival.leg + 1]
        a, b = graph.positions[start], graph.positions[end]
        direction = (b - a) / np.linalg.norm(b - a)
        heading = math.atan2(direction[1], direction[0])
        remaining = graph.route_length(arrival.route[arrival.leg :]) - arrival.progress
        altitude = min(specs.entry_altitude, remaining * math.tan(GLIDE_SLOPE))
        speed = arrival.speed
        if arrival.landed_time is not None:
            position, mode, altitude, remaining = b, FlightMode.LANDED, 0.0, 0.0
            velocity = np.zeros(2)
        elif arrival.hold_remaining > 0:
            # A circular holding pattern to the right of the outbound edge, through the node.
            radius = speed * specs.holding_time / (2 * math.pi)
            angle = 2 * math.pi * arrival.hold_elapsed / specs.holding_time
            right = np.array([direction[1], -direction[0]])
            position = a + radius * (right * (1 - math.cos(angle)) + direction * math.sin(angle))
            heading = float(wrap_angle(heading - angle))
            velocity = speed * np.array([math.cos(heading), math.sin(heading)])
            mode = FlightMode.HOLDING
        else:
            position = a + direction * arrival.progress
            velocity = speed * direction
            mode = FlightMode.APPROACH
        return AircraftSnapshot(
            callsign=arrival.spec.callsign,
            wake_category=int(arrival.spec.wake_category),
            icao_type=arrival.spec.icao_type or REPRESENTATIVE_TYPE[arrival.spec.wake_category],
            position=(float(position[0]), float(position[1]), float(altitude)),
            true_airspeed=float(speed),
            ground_velocity=(float(velocity[0]), float(velocity[1]), 0.0),
            heading=float(heading),
            turn_rate=(-2 * math.pi / specs.holding_time) if mode == FlightMode.HOLDING else 0.0,
            flight_path_angle=-GLIDE_SLOPE
            if altitude < specs.entry_altitude and mode == FlightMode.APPROACH
            else 0.0,
            mass=arrival.mass,
            flight_mode=int(mode),
            edge_from=start,
            edge_to=end,
            edge_progress=float(arrival.progress),
            route=tuple(arrival.route[arrival.leg + 1 :]),
            holds_remaining=int(math.ceil(arrival.hold_remaining / specs.holding_time - 1e-9))
            if arrival.hold_remaining > 0
            else arrival.holds_at.get(start, 0),
            runway=arrival.runway,
            entry_time=arrival.spec.entry_time,
        )

    def flight_plans(self) -> list[FlightPlan]:
        """The flight plans of every aircraft not yet gone: en-route aircraft flying, then those
        still to appear (by spawn time), arrivals in the airspace, then those still to enter (by
        entry time). ``flight_plan_version`` changes whenever this list's content does."""
        plans = [self._plans[c] for c in self.callsigns]
        plans.extend(self._plans[spec.callsign] for spec in self._pending_en_route)
        plans.extend(self._arrival_plan(a) for a in self.arrivals if a.landed_time is None)
        for spec in self._pending_arrivals:
            announced = self._announced.get(spec.callsign)
            if announced is not None:
                plans.append(self._arrival_plan(announced))
            else:
                plans.append(self._default_arrival_plan(spec))
        return plans

    def _arrival_plan(self, arrival: Arrival) -> FlightPlan:
        specs = self._arrival_specs()
        return arrival_flight_plan(
            arrival.spec,
            arrival.route,
            arrival.runway,
            specs.graph,
            specs.entry_altitude,
            GLIDE_SLOPE,
        )

    def _default_arrival_plan(self, spec: ArrivalSpec) -> FlightPlan:
        """The plan of an arrival that has had no command yet: shortest route to the default
        runway."""
        specs = self._arrival_specs()
        if spec.entry_node not in self._default_routes:
            self._default_routes[spec.entry_node] = self._default_route(spec.entry_node)
        return arrival_flight_plan(
            spec,
            self._default_routes[spec.entry_node],
            specs.default_runway,
            specs.graph,
            specs.entry_altitude,
            GLIDE_SLOPE,
        )

    def _arrival_specs(self) -> ArrivalSpecs:
        """The scenario's arrivals (only asked for when there are arrivals)."""
        specs = self.scenario.arrivals
        if specs is None:
            raise RuntimeError(f"scenario {self.scenario.name!r} has no arrivals")
        return specs

    def _default_route(self, entry_node: str) -> list[str]:
        """Shortest graph route from ``entry_node`` to the default runway's node."""
        specs = self._arrival_specs()
        runway_node = specs.graph.runway_node_of(specs.default_runway)
        route = (
            specs.graph.shortest_route(entry_node, runway_node)
            if runway_node is not None
            else None
        )
        if route is None:
            raise RuntimeError(f"no route from {entry_node} to runway {specs.default_runway}")
        return route

    def true_cells(self) -> list[StormCell]:
        return self.storms.cells()

    def forecast_cells(self) -> tuple[np.ndarray, list[list[StormCell]]]:
        """The forecast issued now: (valid times [s], cells at each valid time)."""
        weather = self.scenario.weather
        leads = np.arange(0.0, weather.forecast_horizon + 1e-9, weather.forecast_step)
        return self.time + leads, self.storms.forecast(leads)

    def pop_events(self) -> list[str]:
        events, self.events = self.events, []
        return events


def _heading_loop(
    commanded: np.ndarray, heading: np.ndarray, max_rate: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Deadbeat heading loop limited to ``max_rate``.

    Args:
        commanded, heading: (k,) [rad].
        max_rate: [rad/s].
        dt: step [s].

    Returns:
        (turn rate (k,) [rad/s] that reaches the commanded heading in one step where the rate
        limit allows, whether it does (k,) bool).
    """
    error = _wrapped(commanded - heading)
    error = np.where(np.abs(error) < 1e-12, 0.0, error)
    arriving = np.abs(error) <= max_rate * dt
    return np.where(arriving, error / dt, np.sign(error) * max_rate), arriving


def _wrapped(angle: np.ndarray) -> np.ndarray:
    """Angles [rad] (k,) wrapped into (-pi, pi], in place: pass a temporary.

    Only the angles outside are wrapped (as :func:`wrap_angle` does); the others, nearly all
    of them after a step, are left as they are (``np.mod`` costs more than the rest of a
    heading update).
    """
    outside = np.flatnonzero((angle > np.pi) | (angle <= -np.pi))
    if outside.size:
        angle[outside] = np.pi - np.mod(np.pi - angle[outside], _TWO_PI)
    return angle


def _ground_speed_along(unit: np.ndarray, airspeed: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """Ground speed [m/s] (k,) when tracking the directions ``unit`` (k, 2) at ``airspeed`` (k,) in
    ``wind`` (k, 2).

    Wind triangle: sqrt(s^2 - w_across^2) + w_along (0 where the crosswind exceeds the airspeed).
    """
    along = np.einsum("ij,ij->i", wind, unit)
    across = unit[:, 0] * wind[:, 1] - unit[:, 1] * wind[:, 0]
    return np.sqrt(np.maximum(airspeed**2 - across**2, 0.0)) + along


def _finite(value: float, name: str) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise CommandRejected(f"{name} is not finite ({value})")
    return number


def _within(value: float, low: float, high: float, name: str, unit: str) -> float:
    number = _finite(value, name)
    if not low <= number <= high:
        raise CommandRejected(f"{name} {number:.1f} {unit} outside [{low:.1f}, {high:.1f}]")
    return number
