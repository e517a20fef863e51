"""A320 as a switched system: 3-DOF point mass over a flat earth (Eq. 2.41, section 2.5).

States (ENU, SI): east x, north y [m], altitude h [m] (vertical model only), true
airspeed V [m/s], heading chi [rad, ENU yaw: 0 = east, counter-clockwise], flight-path
angle gamma [rad] (vertical model only), mass m [kg]. Inputs u = (T [N], mu [rad], C_L).

The point-mass equations used are the standard symmetric-flight ones,

    m dV/dt            = T - D - m g sin(gamma)
    m V dgamma/dt      = L cos(mu) - m g cos(gamma)
    m V cos(gamma) dchi/dt = L sin(mu)
    dx/dt = V cos(gamma) cos(chi) + w_east(x, y),  dy/dt = V cos(gamma) sin(chi) + w_north(x, y)
    dh/dt = V sin(gamma),  dm/dt = -FF(T)

with L = C_L S q, D = (C_D0 + K C_L^2) S q, q = rho(h) V^2 / 2 (Eq. 2.41 as printed has its
lateral/vertical balances garbled; these are the equations it describes). The vertical
wind is neglected as in section 2.5.

Modes (section 2.5):
    1 control speed: level flight, mu = 0, chi fixed, L = m g, input T.
    2 control heading: level flight, V fixed by T = D, L cos(mu) = m g (so
      dchi/dt = g tan(mu) / V), input mu.
    3 control altitude (vertical model): mu = 0, chi fixed, inputs T and C_L.
Modes 1 and 2 are the thesis's horizontal flight ("dh/dt and gamma are set to zero"):
altitude hold, with h and gamma frozen and level-flight forces. A mode 3 segment that ends
with gamma != 0 is followed by an instantaneous level-off; the frozen gamma then has no
effect (its costate is zero in modes 1 and 2), so the system has no state jumps.

Performance comes from OpenAP (``openap.prop``, ``openap.casadi``): wing area, clean drag
polar, MTOW/OEW/MMO/VMO/ceiling, maximum (cruise) and idle thrust against altitude and
Mach, fuel flow against thrust, and the ISA atmosphere; climb and descent rate limits
from OpenAP's WRAP kinematic model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np

from .obstacles import (
    N_OBSTACLE_PARAMETERS,
    EllipsoidObstacle,
    disabled_parameters,
    obstacle_constraint,
)
from .switched import Mode, SwitchedSystem
from .wind import N_WIND_PARAMETERS, WindField, wind_expression

#: A scalar of the physics below: symbolic while the model is built, a float when it is
#: evaluated (the initial guess); the result is of the arguments' kind.
Scalar = TypeVar("Scalar", ca.SX, float)

G0 = 9.80665  # [m/s^2], OpenAP's g0
KNOT = 0.514444  # [m/s], OpenAP's kts
FOOT = 0.3048  # [m]

CONTROL_SPEED, CONTROL_HEADING, CONTROL_ALTITUDE = 1, 2, 3


@dataclass(frozen=True)
class AircraftPerformance:
    """Aircraft data read from OpenAP.

    Attributes:
        aircraft: ICAO type.
        engine: engine type OpenAP uses.
        wing_area: S [m^2].
        cd0, k: clean drag polar C_D = C_D0 + K C_L^2.
        mtow, oew: [kg].
        mmo: maximum operating Mach number.
        vmo: maximum operating calibrated airspeed [m/s].
        ceiling: [m].
        cruise_mach: OpenAP's nominal cruise Mach.
        max_climb_rate, max_descent_rate: WRAP's extreme constant-Mach climb / descent rates [m/s]
            (> 0).
    """

    aircraft: str
    engine: str
    wing_area: float
    cd0: float
    k: float
    mtow: float
    oew: float
    mmo: float
    vmo: float
    ceiling: float
    cruise_mach: float
    max_climb_rate: float
    max_descent_rate: float

    @classmethod
    def from_openap(cls, aircraft: str = "A320") -> AircraftPerformance:
        """Read the numbers from the installed OpenAP."""
        import openap

        props = openap.prop.aircraft(aircraft)
        polar = openap.Drag(aircraft).polar["clean"]
        wrap = openap.WRAP(aircraft)
        return cls(
            aircraft=aircraft,
            engine=str(props["engine"]["default"]),
            wing_area=float(props["wing"]["area"]),
            cd0=float(polar["cd0"]),
            k=float(polar["k"]),
            mtow=float(props["mtow"]),
            oew=float(props["oew"]),
            mmo=float(props["mmo"]),
            vmo=float(props["vmo"]) * KNOT,
            ceiling=float(props["ceiling"]),
            cruise_mach=float(props["cruise"]["mach"]),
            max_climb_rate=float(wrap.climb_vs_conmach()["maximum"]),
            max_descent_rate=-float(wrap.descent_vs_conmach()["minimum"]),
        )


@dataclass(frozen=True)
class FlightEnvelope:
    """Envelope bounds beyond OpenAP's MMO/VMO (procedural limits, SI).

    Attributes:
        max_altitude: [m]; None = OpenAP ceiling.
        min_altitude: [m] (only the vertical model has altitude as a state).
        min_mach: lowest Mach number (OpenAP has no C_Lmax; this is a procedural floor).
        max_bank: [rad] (25 deg, the usual airline limit).
        load_factor: (min, max) of L / (m g) in mode 3.
    """

    max_altitude: float | None = None
    min_altitude: float = 9144.0
    min_mach: float = 0.6
    max_bank: float = math.radians(25.0)
    load_factor: tuple[float, float] = (0.85, 1.15)


@dataclass(frozen=True)
class CostWeights:
    """J = K_d |pos(t_f) - x_d|^2 - K_m m(t_f) + K_t t_f (section 2.5) and its units.

    The thesis gives the weights but not the units. Here the distance is in
    ``distance_unit`` (km), the mass in ``mass_unit`` (10 kg) measured from the initial
    mass (a constant offset that does not change the optimum), and time in s. With these
    units the thesis's tables decompose consistently: cost - 0.1 t_f = 52.0, 52.5, 58.8
    and 54.3 for its four solutions, i.e. 0.032-0.035 per second = 0.5 x fuel flow of
    0.64-0.70 kg/s in units of 10 kg, the A320's cruise fuel flow.

    Attributes:
        distance: K_d [1/distance_unit^2].
        mass: K_m [1/mass_unit].
        time: K_t [1/s].
        distance_unit: [m].
        mass_unit: [kg].
    """

    distance: float = 10.0
    mass: float = 0.5
    time: float = 0.1
    distance_unit: float = 1000.0
    mass_unit: float = 10.0

    def vector(self) -> np.ndarray:
        return np.array(
            [self.distance, self.mass, self.time, self.distance_unit, self.mass_unit], dtype=float
        )


class ParameterLayout:
    """Slices of the A320 parameter vector p.

    [goal (3) | K_d, K_m, K_t, distance_unit, mass_unit | mass_reference | altitude (2D model)
    | wind (33, WindField.parameter_vector) | obstacles (10 each,
    EllipsoidObstacle.parameter_vector)]
    """

    goal = slice(0, 3)
    weights = slice(3, 8)
    mass_reference = 8
    altitude = 9
    wind = slice(10, 10 + N_WIND_PARAMETERS)
    obstacles_start = 10 + N_WIND_PARAMETERS

    def obstacle(self, index: int) -> slice:
        start = self.obstacles_start + index * N_OBSTACLE_PARAMETERS
        return slice(start, start + N_OBSTACLE_PARAMETERS)

    def size(self, max_obstacles: int) -> int:
        return self.obstacles_start + max_obstacles * N_OBSTACLE_PARAMETERS


class A320Model:
    """The A320 switched system of section 2.5 with CasADi functions of (x, u, p).

    Args:
        vertical: False = 2D model at a fixed altitude (case study 1; modes 1, 2; states
            x, y, V, chi, m); True = 3D model (case study 2; modes 1, 2, 3; states
            x, y, h, V, chi, gamma, m).
        max_obstacles: obstacle slots in the parameter vector (unused slots are disabled).
        performance: OpenAP data; read for ``aircraft`` when None.
        envelope: procedural limits.
        aircraft: ICAO type for OpenAP.
    """

    def __init__(
        self,
        vertical: bool = False,
        max_obstacles: int = 4,
        performance: AircraftPerformance | None = None,
        envelope: FlightEnvelope = FlightEnvelope(),
        aircraft: str = "A320",
    ) -> None:
        import openap.casadi as openap_casadi

        self.vertical = bool(vertical)
        self.max_obstacles = int(max_obstacles)
        self.performance = performance or AircraftPerformance.from_openap(aircraft)
        self.envelope = envelope
        self.layout = ParameterLayout()
        self._thrust = openap_casadi.Thrust(self.performance.aircraft)
        self._fuel = openap_casadi.FuelFlow(self.performance.aircraft)
        self._aero = openap_casadi.aero
        self.state_names = (
            ("x", "y", "h", "V", "chi", "gamma", "m")
            if self.vertical
            else ("x", "y", "V", "chi", "m")
        )
        self.input_names = ("T", "mu", "CL")[: 3 if self.vertical else 2]
        self.index = {name: i for i, name in enumerate(self.state_names)}
        self.system = self._build()

    # ------------------------------------------------------------------ physics
    @property
    def max_altitude(self) -> float:
        return (
            self.envelope.max_altitude
            if self.envelope.max_altitude is not None
            else self.performance.ceiling
        )

    def _unpack(self, x: ca.SX, p: ca.SX) -> dict:
        i = self.index
        values: dict[str, ca.SX | float] = {name: x[i[name]] for name in self.state_names}
        if not self.vertical:
            values["h"] = p[self.layout.altitude]
            values["gamma"] = 0.0
        return values

    def atmosphere(self, h: Scalar) -> tuple[Scalar, Scalar]:
        """ISA density [kg/m^3] and speed of sound [m/s] (OpenAP)."""
        return self._aero.density(h), self._aero.vsound(h)

    def max_thrust(self, V: ca.SX, h: ca.SX) -> ca.SX:
        """Maximum (cruise/climb) thrust of all engines [N] (OpenAP Thrust.cruise)."""
        return self._thrust.cruise(V / KNOT, h / FOOT)

    def idle_thrust(self, V: ca.SX, h: ca.SX) -> ca.SX:
        """Idle thrust [N] (OpenAP Thrust.descent_idle)."""
        return self._thrust.descent_idle(V / KNOT, h / FOOT)

    def fuel_flow(self, T: ca.SX) -> ca.SX:
        """Fuel flow [kg/s] at total thrust T [N] (OpenAP FuelFlow.at_thrust)."""
        return self._fuel.at_thrust(T)

    def drag(self, CL: Scalar, V: Scalar, h: Scalar) -> Scalar:
        """D = (C_D0 + K C_L^2) S q [N]."""
        rho, _ = self.atmosphere(h)
        q_s = 0.5 * rho * V**2 * self.performance.wing_area
        return (self.performance.cd0 + self.performance.k * CL**2) * q_s

    def lift_coefficient(self, lift: Scalar, V: Scalar, h: Scalar) -> Scalar:
        rho, _ = self.atmosphere(h)
        return lift / (0.5 * rho * V**2 * self.performance.wing_area)

    def _kinematics(self, s: dict, p: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        w_east, w_north = wind_expression(s["x"], s["y"], p[self.layout.wind])
        V, chi, gamma = s["V"], s["chi"], s["gamma"]
        return (
            V * ca.cos(gamma) * ca.cos(chi) + w_east,
            V * ca.cos(gamma) * ca.sin(chi) + w_north,
            V * ca.sin(gamma),
        )

    def _assemble(self, rates: dict) -> ca.SX:
        return ca.vertcat(*[rates[name] for name in self.state_names])

    def mode_dynamics(self, label: int, x: ca.SX, u: ca.SX, p: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(dx/dt, thrust T [N]) of mode ``label``."""
        s = self._unpack(x, p)
        V, h, gamma, m = s["V"], s["h"], s["gamma"], s["m"]
        if label in (CONTROL_SPEED, CONTROL_HEADING):
            s = dict(s, gamma=0.0)  # level flight: the frozen gamma state has no effect
        dx, dy, dh = self._kinematics(s, p)
        rates = {"x": dx, "y": dy, "h": dh, "chi": 0.0, "gamma": 0.0}
        if label == CONTROL_SPEED:
            thrust = u[0]
            drag = self.drag(self.lift_coefficient(m * G0, V, h), V, h)
            rates["V"] = (thrust - drag) / m
        elif label == CONTROL_HEADING:
            bank = u[1]
            drag = self.drag(self.lift_coefficient(m * G0 / ca.cos(bank), V, h), V, h)
            thrust = drag
            rates["V"] = 0.0
            rates["chi"] = G0 * ca.tan(bank) / V
        elif label == CONTROL_ALTITUDE and self.vertical:
            thrust, CL = u[0], u[2]
            rho, _ = self.atmosphere(h)
            lift = CL * 0.5 * rho * V**2 * self.performance.wing_area
            drag = self.drag(CL, V, h)
            rates["V"] = (thrust - drag) / m - G0 * ca.sin(gamma)
            rates["gamma"] = (lift - m * G0 * ca.cos(gamma)) / (m * V)
        else:
            raise ValueError(
                f"the {'3D' if self.vertical else '2D'} A320 model has no mode {label}"
            )
        rates["m"] = -self.fuel_flow(thrust)
        return self._assemble(rates), thrust

    # ------------------------------------------------------------------ system
    def _build(self) -> SwitchedSystem:
        n, m_in = len(self.state_names), len(self.input_names)
        npar = self.layout.size(self.max_obstacles)
        x, u, p = ca.SX.sym("x", n), ca.SX.sym("u", m_in), ca.SX.sym("p", npar)
        s = self._unpack(x, p)
        V, h = s["V"], s["h"]
        perf, env = self.performance, self.envelope
        thrust_scale = 1e4
        t_max, t_idle = self.max_thrust(V, h), self.idle_thrust(V, h)
        running = ca.Function("time_cost", [x, u, p], [p[self.layout.weights][2] + 0 * x[0]])
        modes = []
        labels = (
            (CONTROL_SPEED, CONTROL_HEADING, CONTROL_ALTITUDE)
            if self.vertical
            else (CONTROL_SPEED, CONTROL_HEADING)
        )
        names = {
            CONTROL_SPEED: "control speed",
            CONTROL_HEADING: "control heading",
            CONTROL_ALTITUDE: "control altitude",
        }
        nominal = np.zeros(m_in)
        for label in labels:
            f, thrust = self.mode_dynamics(label, x, u, p)
            dynamics = ca.Function(f"a320_mode{label}", [x, u, p], [f])
            constraints = None
            active: tuple[int, ...]
            if label == CONTROL_SPEED:
                active = (0,)
                bounds = ca.Function(f"a320_bounds{label}", [x, p], [t_idle, t_max])
                box = (np.array([0.0]), np.array([3e5]))
            elif label == CONTROL_HEADING:
                active = (1,)
                bounds = ca.Function(
                    f"a320_bounds{label}",
                    [x, p],
                    [ca.DM([-env.max_bank]) + 0 * x[0], ca.DM([env.max_bank]) + 0 * x[0]],
                )
                box = (np.array([-env.max_bank]), np.array([env.max_bank]))
                constraints = ca.Function(
                    f"a320_thrust{label}",
                    [x, u, p],
                    [ca.vertcat(thrust - t_max, t_idle - thrust) / thrust_scale],
                )
            else:
                active = (0, 2)
                weight_cl = self.lift_coefficient(s["m"] * G0, V, h)
                bounds = ca.Function(
                    f"a320_bounds{label}",
                    [x, p],
                    [
                        ca.vertcat(t_idle, env.load_factor[0] * weight_cl),
                        ca.vertcat(t_max, env.load_factor[1] * weight_cl),
                    ],
                )
                box = (np.array([0.0, 0.0]), np.array([3e5, 1.6]))
            modes.append(
                Mode(
                    label=label,
                    name=names[label],
                    dynamics=dynamics,
                    running_cost=running,
                    active_inputs=active,
                    input_bounds=bounds,
                    input_box=box,
                    nominal_input=nominal,
                    input_constraints=constraints,
                )
            )
        _, sound = self.atmosphere(h)
        vmo_tas = self._aero.cas2tas(perf.vmo, h)
        h_list = [
            V / (perf.mmo * sound) - 1.0,
            V / vmo_tas - 1.0,
            1.0 - V / (env.min_mach * sound),
        ]
        h_names = ["mach_max", "cas_max", "mach_min"]
        if self.vertical:
            climb = V * ca.sin(s["gamma"])
            h_list += [
                (h - self.max_altitude) / 1000.0,
                (env.min_altitude - h) / 1000.0,
                climb / perf.max_climb_rate - 1.0,
                -climb / perf.max_descent_rate - 1.0,
            ]
            h_names += ["altitude_max", "altitude_min", "climb_rate", "descent_rate"]
        h_list.append((perf.oew - s["m"]) / perf.oew)
        h_names.append("mass_min")
        position = ca.vertcat(s["x"], s["y"], h)
        for k in range(self.max_obstacles):
            h_list.append(obstacle_constraint(position, p[self.layout.obstacle(k)]))
            h_names.append(f"obstacle_{k}")
        state_constraints = ca.Function("a320_h", [x, p], [ca.vertcat(*h_list)])
        weights = p[self.layout.weights]
        goal = p[self.layout.goal]
        miss = (
            ca.vertcat(s["x"] - goal[0], s["y"] - goal[1])
            if not self.vertical
            else position - goal
        )
        final = (
            weights[0] * ca.sumsqr(miss) / weights[3] ** 2
            - weights[1] * (s["m"] - p[self.layout.mass_reference]) / weights[4]
        )
        final_cost = ca.Function("a320_g", [x, p], [final])
        scales = {"x": 1e5, "y": 1e5, "h": 1e3, "V": 10.0, "chi": 0.5, "gamma": 0.02, "m": 1e3}
        input_scales = {"T": thrust_scale, "mu": 0.2, "CL": 0.5}
        return SwitchedSystem(
            state_names=self.state_names,
            input_names=self.input_names,
            modes=tuple(modes),
            state_constraints=state_constraints,
            constraint_names=tuple(h_names),
            final_cost=final_cost,
            n_parameters=npar,
            state_scale=np.array([scales[name] for name in self.state_names]),
            input_scale=np.array([input_scales[name] for name in self.input_names]),
            time_scale=1000.0,
            interior_constraints=tuple(
                i for i, name in enumerate(h_names) if name.startswith("obstacle")
            ),
        )

    # ------------------------------------------------------------------ data
    def parameters(
        self,
        goal: Sequence[float] | np.ndarray,
        wind: WindField | None = None,
        obstacles: Sequence[EllipsoidObstacle] = (),
        weights: CostWeights = CostWeights(),
        mass_reference: float = 0.0,
        altitude: float = 11000.0,
    ) -> np.ndarray:
        """The parameter vector p.

        Args:
            goal: x_d = (east, north[, altitude]) [m].
            wind: steady polynomial wind (None = calm).
            obstacles: at most ``max_obstacles`` ellipsoids.
            weights: cost weights and units.
            mass_reference: mass the mass term is measured from [kg] (the initial mass).
            altitude: flight altitude of the 2D model [m].
        """
        if len(obstacles) > self.max_obstacles:
            raise ValueError(
                f"this model holds {self.max_obstacles} obstacles, got {len(obstacles)}"
            )
        goal_vector = np.asarray(goal, dtype=float).reshape(-1)
        if goal_vector.size == 2:
            goal_vector = np.append(goal_vector, altitude)
        vector = np.zeros(self.layout.size(self.max_obstacles))
        vector[self.layout.goal] = goal_vector
        vector[self.layout.weights] = weights.vector()
        vector[self.layout.mass_reference] = mass_reference
        vector[self.layout.altitude] = altitude
        vector[self.layout.wind] = (wind or WindField.calm()).parameter_vector()
        for k in range(self.max_obstacles):
            vector[self.layout.obstacle(k)] = (
                obstacles[k].parameter_vector() if k < len(obstacles) else disabled_parameters()
            )
        return vector

    def state(
        self,
        position: Sequence[float] | np.ndarray,
        airspeed: float,
        heading: float,
        mass: float,
        flight_path_angle: float = 0.0,
    ) -> np.ndarray:
        """State vector from (east, north[, altitude]) [m], V [m/s], chi [rad], m [kg], gamma
        [rad]."""
        xyz = np.asarray(position, dtype=float).reshape(-1)
        values = {
            "x": xyz[0],
            "y": xyz[1],
            "V": airspeed,
            "chi": heading,
            "m": mass,
            "h": xyz[2] if xyz.size > 2 else 11000.0,
            "gamma": flight_path_angle,
        }
        return np.array([values[name] for name in self.state_names])

    def position(self, states: np.ndarray, parameters: np.ndarray) -> np.ndarray:
        """(east, north, altitude) of states (k, n) -> (k, 3) [m]."""
        states = np.atleast_2d(states)
        altitude = (
            states[:, self.index["h"]]
            if self.vertical
            else np.full(states.shape[0], parameters[self.layout.altitude])
        )
        return np.stack([states[:, self.index["x"]], states[:, self.index["y"]], altitude], axis=1)
