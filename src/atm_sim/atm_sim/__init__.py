"""atm_sim: the traffic, wind and weather simulator of the ATM decision-support stack.

The core (this package minus ``simulator``) imports numpy, scipy, PyYAML and OpenAP only.
"""

from .airspace import (
    JFK_TYPE_PROBABILITIES,
    LANDING_SPEED,
    AirspaceGraph,
    ArrivalSpec,
    Edge,
    WakeCategory,
    generate_arrivals,
)
from .engine import (
    AircraftSnapshot,
    Command,
    CommandRejected,
    CommandType,
    Disturbance,
    FlightMode,
    LandingRecord,
    Simulation,
)
from .flight_plan import FlightKind, FlightPlan, arrival_flight_plan, en_route_flight_plan
from .scenario import (
    EnRouteSpec,
    FlightEnvelope,
    Scenario,
    ScenarioError,
    WeatherSpec,
    default_scenario,
    default_scenario_path,
    embedded_scenario_names,
    embedded_scenario_path,
    exit_waypoint,
    load_scenario,
    parse_scenario,
    resolve_scenario,
)
from .weather import StormCell, StormTruth, ellipse_shape_matrix, rotation
from .wind import (
    PolynomialWind,
    WindModel,
    monomial_exponents,
    relative_displacement_covariance,
    sample_correlated_wind,
    spatial_correlation,
)

__version__ = "0.1.0"

__all__ = [
    "JFK_TYPE_PROBABILITIES", "LANDING_SPEED", "AirspaceGraph", "ArrivalSpec", "Edge", "WakeCategory",
    "generate_arrivals", "AircraftSnapshot", "Command", "CommandRejected", "CommandType", "Disturbance",
    "FlightMode", "LandingRecord", "Simulation", "FlightKind", "FlightPlan", "arrival_flight_plan",
    "en_route_flight_plan", "EnRouteSpec", "FlightEnvelope", "Scenario", "ScenarioError", "WeatherSpec",
    "default_scenario", "default_scenario_path", "embedded_scenario_names", "embedded_scenario_path",
    "exit_waypoint", "load_scenario", "parse_scenario", "resolve_scenario", "StormCell", "StormTruth",
    "ellipse_shape_matrix", "rotation", "PolynomialWind", "WindModel", "monomial_exponents",
    "relative_displacement_covariance", "sample_correlated_wind", "spatial_correlation", "__version__",
]
