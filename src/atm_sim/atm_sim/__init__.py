"""atm_sim: the traffic, wind and weather simulator of the ATM decision-support stack.

The simulation core (:mod:`~atm_sim.engine`, :mod:`~atm_sim.performance`) builds on the
domain model of ``atm_common`` and imports numpy, scipy and OpenAP; the nodes
(``simulator``, ``player``) add rclpy. Nothing here is needed to run a decision node.
"""

from .engine import (
    CommandRejected,
    Disturbance,
    LandingRecord,
    Simulation,
)

__version__ = "0.1.0"

__all__ = ["CommandRejected", "Disturbance", "LandingRecord", "Simulation", "__version__"]
