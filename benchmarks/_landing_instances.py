"""Static aircraft-landing instances, a brute-force oracle and a textbook big-M MILP baseline.

Instances have the structure of the classical static problem (Beasley et al. 2000): per
aircraft a time window [E_i, L_i] around a target T_i, linear costs per second early and
late, a full asymmetric separation matrix from aircraft types, 1-4 identical independent
runways. All data are integer seconds, and the type table is closed under the triangle
inequality (shortest paths), so that on one runway separating each aircraft from the one
before it separates it from all earlier ones.

``brute_force_cost`` solves an instance exactly by exhaustion, independently of the
package: a dynamic programme over subsets (which aircraft landed on a runway, the last
one, its landing time on the integer grid) and then over partitions of the aircraft among
the runways. It is exact because, once the order and runways are fixed, the landing times
solve a linear programme with difference constraints and integer data, whose optimum is
integer (totally unimodular); and with the triangle inequality only the last aircraft on
a runway constrains the next. Memory and time grow as 2^n n^2 window lengths: n <= 9.

``baseline_milp`` is the plain textbook formulation: a binary order variable for every
pair, a binary same-runway variable for every pair (R > 1), t_j >= t_i + S_ij z_ij -
M_ij (1 - d_ij) with M_ij = L_i + S_ij - E_j from the windows, nothing fixed in advance,
no symmetry breaking, no start.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import highspy
import numpy as np
import scipy.sparse

from atm_runway import ArrivalTimeSet, LandingProblem


@dataclass(frozen=True)
class StaticInstance:
    """One generated instance (integer seconds).

    Attributes:
        name: e.g. "n20_r2_s3".
        earliest, target, latest: E_i, T_i, L_i, shape (n,) [s].
        early_cost, late_cost: cost per second early / late, shape (n,).
        separation: shape (n, n) [s], leading rows x trailing columns.
        runways: number of identical independent runways.
    """

    name: str
    earliest: np.ndarray
    target: np.ndarray
    latest: np.ndarray
    early_cost: np.ndarray
    late_cost: np.ndarray
    separation: np.ndarray
    runways: int

    @property
    def size(self) -> int:
        return int(self.target.size)

    def problem(self) -> LandingProblem:
        """The instance as a LandingProblem with any order (the package's own names for
        everything)."""
        windows = tuple(
            ArrivalTimeSet.interval(float(early), float(late))
            for early, late in zip(self.earliest, self.latest)
        )
        return LandingProblem(
            windows,
            self.target.astype(float),
            self.separation.astype(float),
            earliness_cost=self.early_cost,
            lateness_cost=self.late_cost,
            runways=tuple(f"R{k + 1}" for k in range(self.runways)),
        )


def generate_instance(n: int, runways: int, seed: int, load: float = 1.1) -> StaticInstance:
    """A random instance with about ``load`` times the traffic the runways can take near the
    targets.

    Four aircraft types with a random asymmetric separation table (60-180 s, closed under
    the triangle inequality), targets spread uniformly over n * mean separation / (R load),
    windows from 30-120 s before the target to 600-1800 s after it, costs of 1-3 per
    second early and 1-4 per second late by type.
    """
    rng = np.random.default_rng([n, runways, seed])
    table = rng.integers(60, 181, size=(4, 4)).astype(float)
    for k in range(4):  # Floyd-Warshall: the triangle inequality
        table = np.minimum(table, table[:, [k]] + table[[k], :])
    types = rng.integers(0, 4, size=n)
    separation = table[types[:, None], types[None, :]].astype(int)
    horizon = n * float(np.mean(table)) / (runways * load)
    target = np.sort(rng.integers(0, int(horizon) + 1, size=n)) + 600
    earliest = target - rng.integers(30, 121, size=n)
    latest = target + rng.integers(600, 1801, size=n)
    early_cost = np.array([1, 2, 2, 3])[types] * rng.integers(1, 3, size=n)
    late_cost = np.array([2, 3, 3, 4])[types] * rng.integers(1, 3, size=n)
    return StaticInstance(
        f"n{n}_r{runways}_s{seed}",
        earliest.astype(int),
        target.astype(int),
        latest.astype(int),
        early_cost.astype(float),
        late_cost.astype(float),
        separation,
        runways,
    )


def brute_force_cost(instance: StaticInstance) -> float:
    """The optimal cost by exhaustion (see the module docstring); inf when infeasible."""
    n = instance.size
    if n > 10:
        raise ValueError("brute force is for at most 10 aircraft")
    grids = [np.arange(instance.earliest[i], instance.latest[i] + 1) for i in range(n)]
    own = [
        np.where(
            g >= instance.target[i],
            instance.late_cost[i] * (g - instance.target[i]),
            instance.early_cost[i] * (instance.target[i] - g),
        )
        for i, g in enumerate(grids)
    ]
    value: dict[tuple[int, int], np.ndarray] = {
        (1 << i, i): own[i].astype(float) for i in range(n)
    }
    best = np.full(1 << n, np.inf)
    best[0] = 0.0
    # every superset is larger, so visiting masks in order is a topological order
    for mask in range(1, 1 << n):
        for last in range(n):
            cost = value.pop((mask, last), None)
            if cost is None:
                continue
            best[mask] = min(best[mask], float(cost.min()))
            # best with ``last`` at or before each grid time
            running = np.minimum.accumulate(cost)
            for following in range(n):
                if mask >> following & 1:
                    continue
                # ``following`` at time t needs ``last`` at or before t - S[last, following].
                index = (
                    grids[following]
                    - instance.separation[last, following]
                    - instance.earliest[last]
                )
                reachable = np.where(
                    index < 0, np.inf, running[np.clip(index, 0, running.size - 1)]
                )
                candidate = own[following] + reachable
                key = (mask | 1 << following, following)
                value[key] = candidate if key not in value else np.minimum(value[key], candidate)
    partition = best.copy()  # partition[mask]: best split of ``mask`` over r runways
    full = (1 << n) - 1
    for _ in range(instance.runways - 1):
        split = partition.copy()
        for mask in range(1, full + 1):
            low = mask & -mask
            rest = mask ^ low
            sub = rest
            while True:  # every sub-mask holding the lowest aircraft on the new runway
                block = sub | low
                split[mask] = min(split[mask], best[block] + partition[mask ^ block])
                if sub == 0:
                    break
                sub = (sub - 1) & rest
        partition = split
    return float(partition[full])


@dataclass(frozen=True)
class BaselineResult:
    status: str
    cost: float
    bound: float
    wall_s: float


def baseline_milp(
    instance: StaticInstance,
    time_limit: float,
    threads: int = 1,
    feasibility_tolerance: float = 1e-9,
) -> BaselineResult:
    """The textbook big-M MILP (module docstring) solved by HiGHS, proving optimality (gap 0)."""
    started = time.perf_counter()
    n, runway_count = instance.size, instance.runways
    earliest, latest, target = (
        np.asarray(a, dtype=float) for a in (instance.earliest, instance.latest, instance.target)
    )
    origin = float(earliest.min())
    earliest, latest, target = earliest - origin, latest - origin, target - origin
    cost, lower, upper, integer = [], [], [], []
    rows_lower, rows_upper, entries = [], [], []

    def column(c: float, lo: float, hi: float, is_integer: bool = False) -> int:
        cost.append(c)
        lower.append(lo)
        upper.append(hi)
        integer.append(is_integer)
        return len(cost) - 1

    def row(items: list[tuple[int, float]], lo: float, hi: float) -> None:
        entries.extend((len(rows_lower), c, v) for c, v in items)
        rows_lower.append(lo)
        rows_upper.append(hi)

    times = [column(0.0, earliest[i], latest[i]) for i in range(n)]
    for i in range(n):
        early = column(instance.early_cost[i], 0.0, np.inf)
        late = column(instance.late_cost[i], 0.0, np.inf)
        # t - T = late - early
        row([(times[i], 1.0), (late, -1.0), (early, 1.0)], target[i], target[i])
    runway = (
        [[column(0.0, 0.0, 1.0, True) for _ in range(runway_count)] for _ in range(n)]
        if runway_count > 1
        else []
    )
    for i in range(len(runway)):
        row([(c, 1.0) for c in runway[i]], 1.0, 1.0)
    for i, j in itertools.combinations(range(n), 2):
        order = column(0.0, 0.0, 1.0, True)  # 1: i lands before j
        same = None
        if runway_count > 1:
            same = column(0.0, 0.0, 1.0, True)
            for r in range(runway_count):
                row([(same, 1.0), (runway[i][r], -1.0), (runway[j][r], -1.0)], -1.0, np.inf)
        for leader, trailer, leads in ((i, j, True), (j, i, False)):
            big_m = max(
                0.0, latest[leader] + instance.separation[leader, trailer] - earliest[trailer]
            )
            items = [(times[trailer], 1.0), (times[leader], -1.0)]
            rhs = 0.0
            if same is None:
                rhs += instance.separation[leader, trailer]
            else:
                items.append((same, -float(instance.separation[leader, trailer])))
            # leads: t_trailer - t_leader - S z >= -M (1 - d); else >= -M d
            items.append((order, -big_m if leads else big_m))
            row(items, rhs - (big_m if leads else 0.0), np.inf)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = len(cost), len(rows_lower)
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = (
        np.asarray(a, dtype=float) for a in (cost, lower, upper)
    )
    lp.row_lower_, lp.row_upper_ = (
        np.asarray(rows_lower, dtype=float),
        np.asarray(rows_upper, dtype=float),
    )
    lp.offset_ = 0.0
    r, c, v = (np.array(a) for a in zip(*entries))
    matrix = scipy.sparse.csc_matrix(
        (v.astype(float), (r.astype(int), c.astype(int))), shape=(lp.num_row_, lp.num_col_)
    )
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_ = (
        matrix.indptr.astype(np.int32),
        matrix.indices.astype(np.int32),
    )
    lp.a_matrix_.value_ = matrix.data
    lp.integrality_ = [
        highspy.HighsVarType.kInteger if flag else highspy.HighsVarType.kContinuous
        for flag in integer
    ]
    highs = highspy.Highs()
    for option, value in (
        ("output_flag", False),
        ("mip_rel_gap", 0.0),
        ("time_limit", time_limit),
        ("threads", threads),
        ("primal_feasibility_tolerance", feasibility_tolerance),
        ("mip_feasibility_tolerance", feasibility_tolerance),
    ):
        highs.setOptionValue(option, value)
    highs.passModel(lp)
    highs.run()
    status = highs.getModelStatus()
    info = highs.getInfo()
    has_solution = info.primal_solution_status == 2
    name = (
        "OPTIMAL"
        if status == highspy.HighsModelStatus.kOptimal
        else ("FEASIBLE" if has_solution else highs.modelStatusToString(status))
    )
    return BaselineResult(
        name,
        float(info.objective_function_value) if has_solution else np.inf,
        float(info.mip_dual_bound),
        time.perf_counter() - started,
    )
