"""The simulation engine: flies every aircraft, evolves wind and weather, obeys commands.

En-route aircraft are unicycles (thesis Eq. 3.29 and 4.16): per physics step ``dt``

    p += dt (s (cos h, sin h) + w_det(p, t) + w_sto)
    h += dt (r + nu)

where ``r`` is the commanded turn rate (e.g. one of {0, +a, -a}), ``w_sto`` the
correlated stochastic wind and ``nu`` actuator noise on the turn rate, both drawn every
wind sample period and held in between. Arrivals follow the terminal-area graph at a
commanded speed per edge and fly holding patterns at nodes (section 5.2); they land when
they reach their runway node.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from .airspace import LANDING_SPEED, REPRESENTATIVE_TYPE, ArrivalSpec, WakeCategory
from .performance import FuelModel
from .scenario import EnRouteSpec, Scenario
from .units import wrap_angle
from .weather import StormCell, StormTruth
from .wind import sample_correlated_wind

GLIDE_SLOPE = math.radians(3.0)
FUEL_PERIOD = 60.0      # [s] fuel is burnt in steps of this length (mass changes slowly)


class FlightMode(enum.IntEnum):
    """Flight modes; values equal atm_msgs/AircraftState's constants."""

    CONTROL_SPEED = 1
    CONTROL_HEADING = 2
    CONTROL_ALTITUDE = 3
    HOLDING = 4
    APPROACH = 5
    LANDED = 6


class CommandType(enum.IntEnum):
    """Command types; values equal atm_msgs/AircraftCommand's constants."""

    TURN_RATE = 1
    HEADING = 2
    SPEED = 3
    ALTITUDE = 4
    HOLD = 5
    ROUTE = 6
    RUNWAY = 7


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


class CommandRejected(ValueError):
    """A command the simulator does not obey, with the reason."""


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


@dataclass
class Arrival:
    """An arrival on the graph: flying edge route[leg] -> route[leg + 1]."""

    spec: ArrivalSpec
    route: list[str]
    runway: str
    mass: float
    leg: int = 0
    progress: float = 0.0                       # [m] along the current edge
    speed: float = 0.0                          # [m/s] on the current edge
    hold_remaining: float = 0.0                 # [s] of holding left at route[leg]
    hold_elapsed: float = 0.0                   # [s] into the current holds
    holds_at: dict[str, int] = field(default_factory=dict)      # node -> holding patterns to fly there
    speed_at: dict[str, float] = field(default_factory=dict)    # node -> speed from that node on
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
    """

    def __init__(self, scenario: Scenario, seed: int = 0, physics_step: float = 1.0) -> None:
        if not physics_step > 0:
            raise ValueError("physics_step must be positive")
        self.scenario = scenario
        self.dt = float(physics_step)
        self.time = scenario.start_time
        self.steps = 0
        self._rng = np.random.default_rng([seed, 0x51A])
        self._fuel = FuelModel()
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
        self.target_heading = np.zeros(0)
        self.target_altitude = np.zeros(0)
        self.mode = np.zeros(0, dtype=int)
        self.stochastic_wind = np.zeros((0, 2))
        self.turn_noise = np.zeros(0)
        self._wind_sample_index = -1
        self._fuel_index = -1
        # Arrivals.
        self._pending_arrivals = list(scenario.arrivals.aircraft) if scenario.arrivals else []
        # Arrivals not yet in the airspace that already received commands (known flight plans).
        self._announced: dict[str, Arrival] = {}
        self.arrivals: list[Arrival] = []
        # Weather.
        self.storms = StormTruth(list(scenario.weather.cells), self._rng)
        self._rotation_index = -1
        self._spawn()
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
        self.stochastic_wind = sample_correlated_wind(self.position[:, :2], wind.sigma, wind.beta, self._rng)
        self.turn_noise = self.scenario.turn_rate_noise_std * self._rng.standard_normal(len(self.callsigns))

    def _burn_fuel_if_due(self) -> None:
        """Burn fuel for the fuel period ahead at each fuel-period boundary (OpenAP fuel flow)."""
        index = int(math.floor((self.time - self.scenario.start_time) / FUEL_PERIOD + 1e-9))
        if index != self._fuel_index:
            self._fuel_index = index
            self.mass = self._fuel.burn(self.icao_types, self.mass, self.airspeed, self.position[:, 2],
                                        self.vertical_speed, FUEL_PERIOD)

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

    def _ground_velocity(self) -> np.ndarray:
        air = self.airspeed[:, None] * np.stack([np.cos(self.heading), np.sin(self.heading)], axis=1)
        if len(self.callsigns) == 0:
            return air
        return air + self.deterministic_wind(self.position[:, :2]) + self.stochastic_wind

    def _fly_en_route(self, dt: float) -> None:
        if not self.callsigns:
            return
        envelope = self.scenario.envelope
        steering = ~np.isnan(self.target_heading)
        if np.any(steering):
            error = wrap_angle(self.target_heading[steering] - self.heading[steering])
            rate = envelope.standard_turn_rate
            arriving = np.abs(error) <= rate * dt
            self.turn_rate[steering] = np.where(arriving, error / dt, np.sign(error) * rate)
            done = np.flatnonzero(steering)[arriving]
            self.target_heading[done] = np.nan
            self.mode[done] = FlightMode.CONTROL_SPEED
        climbing = ~np.isnan(self.target_altitude)
        self.vertical_speed[:] = 0.0
        if np.any(climbing):
            gap = self.target_altitude[climbing] - self.position[climbing, 2]
            self.vertical_speed[climbing] = np.clip(gap / dt, -envelope.vertical_rate, envelope.vertical_rate)
        self.position[:, :2] += dt * self._ground_velocity()
        self.position[:, 2] += dt * self.vertical_speed
        reached = np.flatnonzero(climbing)[np.abs(self.target_altitude[climbing] - self.position[climbing, 2]) < 1e-6]
        self.target_altitude[reached] = np.nan
        self.mode[reached] = np.where(np.isnan(self.target_heading[reached]), FlightMode.CONTROL_SPEED,
                                      FlightMode.CONTROL_HEADING)
        self.heading = wrap_angle(self.heading + dt * (self.turn_rate + self.turn_noise))
        # A turn ordered for one step (a HEADING capture) ends with it.
        self.turn_rate[np.flatnonzero(steering)[np.isnan(self.target_heading[steering])]] = 0.0

    def _fly_arrivals(self, dt: float) -> None:
        graph = self.scenario.arrivals.graph if self.scenario.arrivals else None
        holding_time = self.scenario.arrivals.holding_time if self.scenario.arrivals else 0.0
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
                    self.landings.append(LandingRecord(arrival.spec.callsign, int(arrival.spec.wake_category),
                                                       arrival.runway, crossing, arrival.spec.entry_time))
                    self.events.append(f"{arrival.spec.callsign} landed on {arrival.runway}")
                    break
                self._enter_node(arrival, arrival.leg + 1, holding_time)

    def _enter_node(self, arrival: Arrival, leg: int, holding_time: float) -> None:
        """Start edge ``leg`` of the route: fly pending holds at its first node, set its speed."""
        graph = self.scenario.arrivals.graph
        arrival.leg = leg
        arrival.progress = 0.0
        node = arrival.route[leg]
        holds = arrival.holds_at.pop(node, 0)
        arrival.hold_remaining = holds * holding_time
        arrival.hold_elapsed = 0.0
        if holds:
            self.events.append(f"{arrival.spec.callsign} holding {holds}x at {node}")
        edge = graph.edges[(node, arrival.route[leg + 1])]
        arrival.speed = arrival.speed_at.pop(node, LANDING_SPEED[arrival.spec.wake_category] * edge.speed_factor)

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
            # It crossed the entry fix at entry_time, possibly inside the last step: holds there first.
            late = self.time - spec.entry_time
            held = min(late, arrival.hold_remaining)
            arrival.hold_remaining -= held
            arrival.hold_elapsed += held
            arrival.progress = arrival.speed * (late - held)
            self.arrivals.append(arrival)
            self.events.append(f"{spec.callsign} ({WakeCategory(spec.wake_category).name}) entered at {spec.entry_node}")

    def _new_arrival(self, spec: ArrivalSpec) -> Arrival:
        """An arrival at its entry fix: default route and runway, nominal speed, holds not yet assigned."""
        specs = self.scenario.arrivals
        runway_node = specs.graph.runway_node_of(specs.default_runway)
        arrival = Arrival(spec=spec, route=specs.graph.shortest_route(spec.entry_node, runway_node),
                          runway=specs.default_runway,
                          mass=self._fuel.initial_mass(spec.icao_type, spec.wake_category, landing=True))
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
        mass = spec.mass if spec.mass is not None else self._fuel.initial_mass(spec.icao_type, spec.wake_category)
        self.mass = np.append(self.mass, mass)
        self.target_heading = np.append(self.target_heading, np.nan)
        self.target_altitude = np.append(self.target_altitude, np.nan)
        self.mode = np.append(self.mode, int(FlightMode.CONTROL_SPEED))
        self.events.append(f"{spec.callsign} ({spec.icao_type}) appeared")

    def _remove_departed(self) -> None:
        east_min, east_max, north_min, north_max = self.scenario.domain
        if self.callsigns:
            x, y = self.position[:, 0], self.position[:, 1]
            outside = (x < east_min) | (x > east_max) | (y < north_min) | (y > north_max)
            if np.any(outside):
                for index in np.flatnonzero(outside):
                    self.events.append(f"{self.callsigns[index]} left the domain")
                self._keep_en_route(~outside)

    def _keep_en_route(self, keep: np.ndarray) -> None:
        self.callsigns = [c for c, k in zip(self.callsigns, keep) if k]
        self.icao_types = [t for t, k in zip(self.icao_types, keep) if k]
        for name in ("wake", "position", "heading", "airspeed", "turn_rate", "vertical_speed", "mass",
                     "target_heading", "target_altitude", "mode", "stochastic_wind", "turn_noise"):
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
            arrival = next((a for a in self.arrivals if a.spec.callsign == command.callsign), None) \
                or self._announced_arrival(command.callsign)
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
                raise CommandRejected(f"turn rate {value:.4f} rad/s exceeds the envelope's {envelope.max_turn_rate:.4f}")
            self.turn_rate[index] = value
            self.target_heading[index] = np.nan
            self.mode[index] = FlightMode.CONTROL_HEADING
        elif kind == CommandType.HEADING:
            self.target_heading[index] = wrap_angle(_finite(command.heading, "heading"))
            self.mode[index] = FlightMode.CONTROL_HEADING
        elif kind == CommandType.SPEED:
            self.airspeed[index] = _within(command.airspeed, envelope.min_speed, envelope.max_speed, "airspeed", "m/s")
            self.mode[index] = FlightMode.CONTROL_SPEED
        elif kind == CommandType.ALTITUDE:
            self.target_altitude[index] = _within(command.altitude, envelope.min_altitude, envelope.max_altitude,
                                                  "altitude", "m")
            self.mode[index] = FlightMode.CONTROL_ALTITUDE
        else:
            raise CommandRejected(f"command type {kind} does not apply to en-route aircraft {self.callsigns[index]}")

    def _command_arrival(self, arrival: Arrival, command: Command) -> None:
        specs = self.scenario.arrivals
        graph = specs.graph
        envelope = self.scenario.envelope
        kind = command.command_type
        ahead = arrival.route[arrival.leg + 1:]         # nodes not yet reached
        at_node = arrival.hold_remaining > 0 or arrival.progress == 0.0   # still at route[leg]
        if kind == CommandType.SPEED:
            value = _finite(command.airspeed, "airspeed")
            node = command.node or arrival.route[arrival.leg]
            if command.node and (node not in ahead[:-1] and not (at_node and node == arrival.route[arrival.leg])):
                raise CommandRejected(f"node {node!r} is not ahead of {arrival.spec.callsign} on its route")
            position = arrival.route.index(node, arrival.leg)
            edge = graph.edges[(node, arrival.route[position + 1])]
            nominal = LANDING_SPEED[arrival.spec.wake_category] * edge.speed_factor
            low, high = envelope.arrival_speed_range
            if not low * nominal <= value <= high * nominal:
                raise CommandRejected(f"speed {value:.1f} m/s outside [{low * nominal:.1f}, {high * nominal:.1f}] on {node}->{edge.end}")
            if command.node and position > arrival.leg:
                arrival.speed_at[node] = value
            else:
                arrival.speed = value
        elif kind == CommandType.HOLD:
            holds = int(command.holds)
            if not 0 <= holds <= envelope.max_holds:
                raise CommandRejected(f"{holds} holding patterns outside [0, {envelope.max_holds}]")
            node = command.node
            if at_node and node == arrival.route[arrival.leg]:
                arrival.hold_remaining += holds * specs.holding_time
            elif node in ahead[:-1]:
                arrival.holds_at[node] = holds
            else:
                raise CommandRejected(f"node {node!r} is not a holding node ahead of {arrival.spec.callsign}")
        elif kind == CommandType.ROUTE:
            route = [str(n) for n in command.route]
            if not route or route[0] != arrival.route[arrival.leg + 1] or not graph.is_route(route):
                raise CommandRejected(f"route {route} must start at the next node {arrival.route[arrival.leg + 1]!r} "
                                      "and follow graph edges to a runway node")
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
                    raise CommandRejected(f"no route from {arrival.route[arrival.leg + 1]} to runway {command.runway}")
                self._reroute(arrival, arrival.route[: arrival.leg + 1] + tail)
            arrival.runway = command.runway
        else:
            raise CommandRejected(f"command type {kind} does not apply to arrival {arrival.spec.callsign}")

    @staticmethod
    def _reroute(arrival: Arrival, route: list[str]) -> None:
        kept = set(route[arrival.leg + 1:])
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
            self.callsigns, self.wake.tolist(), self.icao_types, self.position.tolist(), self.airspeed.tolist(),
            velocity.tolist(), self.vertical_speed.tolist(), self.heading.tolist(), self.turn_rate.tolist(),
            np.arctan2(self.vertical_speed, self.airspeed).tolist(), self.mass.tolist(), self.mode.tolist(),
        )
        snapshots = [
            AircraftSnapshot(callsign, wake, icao_type, tuple(position), airspeed,
                             (ground[0], ground[1], climb), heading, turn_rate, path_angle, mass, mode)
            for (callsign, wake, icao_type, position, airspeed, ground, climb, heading, turn_rate, path_angle,
                 mass, mode) in columns
        ]
        snapshots.extend(self._arrival_snapshot(a) for a in self.arrivals)
        return snapshots

    def _arrival_snapshot(self, arrival: Arrival) -> AircraftSnapshot:
        specs = self.scenario.arrivals
        graph = specs.graph
        start, end = arrival.route[arrival.leg], arrival.route[arrival.leg + 1]
        a, b = graph.positions[start], graph.positions[end]
        direction = (b - a) / np.linalg.norm(b - a)
        heading = math.atan2(direction[1], direction[0])
        remaining = graph.route_length(arrival.route[arrival.leg:]) - arrival.progress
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
            heading = wrap_angle(heading - angle)
            velocity = speed * np.array([math.cos(heading), math.sin(heading)])
            mode = FlightMode.HOLDING
        else:
            position = a + direction * arrival.progress
            velocity = speed * direction
            mode = FlightMode.APPROACH
        return AircraftSnapshot(
            callsign=arrival.spec.callsign, wake_category=int(arrival.spec.wake_category),
            icao_type=arrival.spec.icao_type or REPRESENTATIVE_TYPE[arrival.spec.wake_category],
            position=(float(position[0]), float(position[1]), float(altitude)),
            true_airspeed=float(speed), ground_velocity=(float(velocity[0]), float(velocity[1]), 0.0),
            heading=float(heading), turn_rate=(-2 * math.pi / specs.holding_time) if mode == FlightMode.HOLDING else 0.0,
            flight_path_angle=-GLIDE_SLOPE if altitude < specs.entry_altitude and mode == FlightMode.APPROACH else 0.0,
            mass=arrival.mass, flight_mode=int(mode), edge_from=start, edge_to=end,
            edge_progress=float(arrival.progress), route=tuple(arrival.route[arrival.leg + 1:]),
            holds_remaining=int(math.ceil(arrival.hold_remaining / specs.holding_time - 1e-9)) if arrival.hold_remaining > 0
            else arrival.holds_at.get(start, 0),
            runway=arrival.runway, entry_time=arrival.spec.entry_time,
        )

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
