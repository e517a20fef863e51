"""atm_trajectory: optimal control of constrained switched systems (thesis chapter 2) on an A320.

The core (every module but ``trajectory_node``) imports numpy, CasADi and OpenAP only;
``trajectory_node`` is the ROS layer. Layers, bottom up:

* :mod:`switched` - modes, switched systems, hybrid controls xi = (sigma, s, mu) (Eq. 2.1-2.4);
* :mod:`simulate` - dense RK4 evaluation of J and zeta, discrete-adjoint costates;
* :mod:`variations` - switch-time (Prop. 2.1) and insertion (Prop. 2.4) derivatives;
* :mod:`stage1` - Problem 2.2 by time scaling (Eq. 2.12), Euler / Hermite-Simpson, IPOPT;
* :mod:`stage2` - theta(xi) (Eq. 2.30) and the Armijo insertion (Eq. 2.39);
* :mod:`algorithm` - Algorithm 2.1;
* :mod:`a320`, :mod:`wind`, :mod:`obstacles` - the A320 model of section 2.5 (OpenAP data);
* :mod:`planner` - the planning API (plan, warm re-plan, check);
* :mod:`forecast`, :mod:`guidance` - moving cells as obstacles, flying a plan;
* :mod:`online`, :mod:`pool` - one planning job per aircraft, the route goal of the
  automatic mode; planning processes for many aircraft;
* :mod:`replanning` - the node's re-planning policy (when, the lead time, the start state,
  what is stale), free of ROS;
* :mod:`cases` - the case studies of section 2.5 (``python -m atm_trajectory.cases``).
"""

from .a320 import (
    CONTROL_ALTITUDE,
    CONTROL_HEADING,
    CONTROL_SPEED,
    A320Model,
    AircraftPerformance,
    CostWeights,
    FlightEnvelope,
)
from .algorithm import (
    AlgorithmResult,
    AlgorithmSettings,
    IterationRecord,
    Stage1Outcome,
    solve,
    solve_stage1_feasible,
)
from .obstacles import EllipsoidObstacle, inflate
from .planner import (
    AircraftState,
    FeasibilityReport,
    Plan,
    PlannerSettings,
    PlanStatus,
    TrajectoryPlanner,
)
from .simulate import SimulationSettings, Trajectory, constraint_sensitivities, costates, simulate
from .stage1 import Stage1Guess, Stage1Settings, Stage1Solution, Stage1Transcription, transcription
from .stage2 import (
    ArmijoResult,
    ArmijoSettings,
    Insertion,
    Stage2Result,
    Stage2Settings,
    armijo_insertion,
    optimality_function,
)
from .switched import HybridControl, Mode, PiecewiseQuadratic, SwitchedSystem
from .variations import (
    InsertionDerivatives,
    SwitchTimeGradient,
    insertion_derivatives,
    switch_time_gradient,
)
from .wind import MAX_DEGREE, WindField

__version__ = "0.1.0"

__all__ = [
    "CONTROL_ALTITUDE",
    "CONTROL_HEADING",
    "CONTROL_SPEED",
    "A320Model",
    "AircraftPerformance",
    "CostWeights",
    "FlightEnvelope",
    "AlgorithmResult",
    "AlgorithmSettings",
    "IterationRecord",
    "Stage1Outcome",
    "solve",
    "solve_stage1_feasible",
    "EllipsoidObstacle",
    "inflate",
    "AircraftState",
    "FeasibilityReport",
    "Plan",
    "PlannerSettings",
    "PlanStatus",
    "TrajectoryPlanner",
    "SimulationSettings",
    "Trajectory",
    "constraint_sensitivities",
    "costates",
    "simulate",
    "Stage1Guess",
    "Stage1Settings",
    "Stage1Solution",
    "Stage1Transcription",
    "transcription",
    "ArmijoResult",
    "ArmijoSettings",
    "Insertion",
    "Stage2Result",
    "Stage2Settings",
    "armijo_insertion",
    "optimality_function",
    "HybridControl",
    "Mode",
    "PiecewiseQuadratic",
    "SwitchedSystem",
    "InsertionDerivatives",
    "SwitchTimeGradient",
    "insertion_derivatives",
    "switch_time_gradient",
    "MAX_DEGREE",
    "WindField",
    "__version__",
]
