"""atm_common: the domain model that the simulator and the decision nodes share.

Core modules (numpy, scipy and PyYAML only; no ROS):

* :mod:`~atm_common.aircraft`: aircraft snapshots, commands, flight modes;
* :mod:`~atm_common.airspace`: the terminal-area graph, wake categories, arrival records;
* :mod:`~atm_common.flight_plan`: flight plans (routes of named ENU waypoints);
* :mod:`~atm_common.wind`: the polynomial wind forecast and its correlated error;
* :mod:`~atm_common.weather`: stochastic storm cells (ellipses) and their truth model;
* :mod:`~atm_common.scenario`: the scenario and terminal-area file format, embedded files;
* :mod:`~atm_common.units`: SI conversions, clock strings, angles.

ROS modules (import rclpy and the message packages): :mod:`~atm_common.conversions`
(messages to and from the core records), :mod:`~atm_common.ros_common` (QoS profiles,
parameter descriptors, throttled warnings), :mod:`~atm_common.markers` (RViz markers).
"""

from .aircraft import AircraftSnapshot, Command, CommandType, FlightMode
from .airspace import (
    JFK_TYPE_PROBABILITIES,
    LANDING_SPEED,
    AirspaceGraph,
    ArrivalSpec,
    Edge,
    WakeCategory,
    generate_arrivals,
)
from .flight_plan import FlightKind, FlightPlan, arrival_flight_plan, en_route_flight_plan
from .scenario import (
    EnRouteSpec,
    FlightEnvelope,
    Scenario,
    ScenarioError,
    TerminalArea,
    WeatherSpec,
    default_scenario,
    default_scenario_path,
    embedded_scenario_names,
    embedded_scenario_path,
    exit_waypoint,
    load_scenario,
    load_terminal_area,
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
    "AircraftSnapshot",
    "Command",
    "CommandType",
    "FlightMode",
    "JFK_TYPE_PROBABILITIES",
    "LANDING_SPEED",
    "AirspaceGraph",
    "ArrivalSpec",
    "Edge",
    "WakeCategory",
    "generate_arrivals",
    "FlightKind",
    "FlightPlan",
    "arrival_flight_plan",
    "en_route_flight_plan",
    "EnRouteSpec",
    "FlightEnvelope",
    "Scenario",
    "ScenarioError",
    "TerminalArea",
    "WeatherSpec",
    "default_scenario",
    "default_scenario_path",
    "embedded_scenario_names",
    "embedded_scenario_path",
    "exit_waypoint",
    "load_scenario",
    "load_terminal_area",
    "parse_scenario",
    "resolve_scenario",
    "StormCell",
    "StormTruth",
    "ellipse_shape_matrix",
    "rotation",
    "PolynomialWind",
    "WindModel",
    "monomial_exponents",
    "relative_displacement_covariance",
    "sample_correlated_wind",
    "spatial_correlation",
    "__version__",
]
