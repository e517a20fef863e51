"""atm_reach: stochastic reach-avoid games solved by dynamic programming into policy tables.

The numerical core of the reach-avoid node (thesis chapters 3-4), importable without ROS:

* :mod:`~atm_reach.grid`: grids with periodic and discrete (mode) axes;
* :mod:`~atm_reach.kernels`: transition kernels integrated over the grid (CDF differences),
  the truncation and out-of-domain conventions, sparse/dense operators;
* :mod:`~atm_reach.dp`: the maxmin (Eq. 3.7), minmax (Eq. 3.28), complementary-safety
  (Eq. 3.24), cooperative, stochastic-set (Theorem 4.1) and infinite-horizon recursions;
* :mod:`~atm_reach.models`: the thesis's problems (conflict, weather, Example 3.2, quadrotor);
* :mod:`~atm_reach.tables`: the verified table file format; :mod:`~atm_reach.query`:
  vectorised policy lookup; :mod:`~atm_reach.problems` and :mod:`~atm_reach.build`:
  the registry and the ``build_tables`` / ``python -m atm_reach.build`` CLI.

Units are SI (m, s, rad) inside; the thesis's km and minutes appear only in the
problem constructors' docstrings and defaults.
"""

__version__ = "0.1.0"

from .dp import (  # noqa: E402
    COOPERATIVE_MAX,
    COOPERATIVE_MIN,
    MAXMIN,
    MINMAX,
    MINMAX_COMPLEMENT,
    DPResult,
    Objective,
    Order,
    complementary_reach,
    cooperative_reach_avoid,
    game_step,
    infinite_horizon,
    maxmin_reach_avoid,
    minmax_reach_avoid,
    safety_direct,
    solve,
    stochastic_set_reach_avoid,
)
from .grid import Axis, Grid  # noqa: E402
from .kernels import (  # noqa: E402
    AxisWindow,
    Integration,
    MatrixOperator,
    Noise,
    TransitionOperator,
    axis_window,
    categorical_window,
    circulant,
    identity_window,
    product_csr,
)
from .problems import PROBLEMS, Problem, build_table, parameters_with  # noqa: E402
from .query import PolicyAnswer, PolicyLookup, StateAnswer  # noqa: E402
from .tables import (  # noqa: E402
    ReachTable,
    TableCorruptedError,
    TableError,
    TableMismatchError,
    content_hash,
    load_table,
    save_table,
)

__all__ = [
    "__version__",
    "Axis",
    "Grid",
    "AxisWindow",
    "Integration",
    "MatrixOperator",
    "Noise",
    "TransitionOperator",
    "axis_window",
    "categorical_window",
    "circulant",
    "identity_window",
    "product_csr",
    "COOPERATIVE_MAX",
    "COOPERATIVE_MIN",
    "MAXMIN",
    "MINMAX",
    "MINMAX_COMPLEMENT",
    "DPResult",
    "Objective",
    "Order",
    "complementary_reach",
    "cooperative_reach_avoid",
    "game_step",
    "infinite_horizon",
    "maxmin_reach_avoid",
    "minmax_reach_avoid",
    "safety_direct",
    "solve",
    "stochastic_set_reach_avoid",
    "PROBLEMS",
    "Problem",
    "build_table",
    "parameters_with",
    "PolicyAnswer",
    "PolicyLookup",
    "StateAnswer",
    "ReachTable",
    "TableCorruptedError",
    "TableError",
    "TableMismatchError",
    "content_hash",
    "load_table",
    "save_table",
]
