"""A static aircraft-landing-problem solver: mixed-integer linear programme solved by HiGHS.

Solves any ``LandingProblem`` (see ``landing_problem``): time windows that are unions of
intervals, target times with earliness and lateness costs, a holding penalty, an aircraft
pair separation matrix, several runways with a dependence relation, and either a fixed
first-come-first-served order or constrained position shifting. With a fixed order and
monotone costs it must agree with ``exact.solve_fixed_order``; it also covers what that
cannot (order changes, costs that penalise earliness).

Formulation (times relative to the earliest window start, to keep HiGHS's absolute
tolerances meaningful):

* t_i in [earliest_i, latest_i]; piece binaries d_ik with sum_k d_ik = 1,
  sum_k a_ik d_ik <= t_i <= sum_k b_ik d_ik (the union-of-intervals constraint of
  section 5.3, one binary per holding count as in the thesis), cost hold_cost * k * d_ik;
* earliness/lateness E_i, L_i >= 0 with t_i - T_i = L_i - E_i (dropped when the cost is
  linear, earliness_cost = -lateness_cost, as in Problems 5.7 and 5.8);
* runway binaries y_ir over the allowed runways, sum_r y_ir = 1; for a pair that may
  share dependent runways, z_ij >= y_ir + y_jq - 1 for each dependent pair (r, q)
  (z may be continuous: it only ever relaxes constraints);
* order: in fixed-order mode the leader of a pair is the one earlier in the reference
  order; otherwise x_ij = 1 when i lands before j, fixed where the windows decide it;
* separation t_j >= t_i + S_ij - M (1 - x_ij) - M (1 - z_ij), and the mirror image, with
  M = latest_i + S_ij - earliest_j (the pair is skipped when M <= 0); in fixed order a
  pair on fixed runways is skipped when a chain through an aircraft between them
  implies it (triangle inequality);
* interchangeable runways (same allowed aircraft, same dependence): the first aircraft
  that may use them is pinned to the first of them (symmetry breaking);
* position shifting: counted among the aircraft each one must be separated from (same
  or dependent runway): d_ij = z_ij AND (j lands before i) for i ahead of j in the
  reference order, and sum_{j behind i} d_ij - sum_{j ahead of i} d_ji lies in [-k, k];
  z is then made exact (z = sum of y_ar AND y_bq products).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np
import scipy.sparse

from .landing_problem import LandingProblem, LandingSchedule, SolveStatus, schedule_cost

try:  # HiGHS prints its banner once per process on the first Highs(); that is all it prints here.
    import highspy
except ImportError as error:  # pragma: no cover - highspy is a hard requirement of the package
    raise ImportError("atm_runway.milp needs highspy (HiGHS)") from error


@dataclass(frozen=True)
class MilpSettings:
    """HiGHS options.

    Attributes:
        mip_rel_gap: relative optimality gap (0: prove optimality).
        time_limit: wall-clock limit per solve [s].
        feasibility_tolerance: primal and integrality tolerance (times are in seconds).
        threads: HiGHS threads (1 keeps a shared machine usable).
    """

    mip_rel_gap: float = 0.0
    time_limit: float = 60.0
    feasibility_tolerance: float = 1e-9
    threads: int = 1


class _Model:
    """Columns and sparse rows of a MILP under construction."""

    def __init__(self) -> None:
        self.cost: list[float] = []
        self.lower: list[float] = []
        self.upper: list[float] = []
        self.integer: list[bool] = []
        self.row_lower: list[float] = []
        self.row_upper: list[float] = []
        self.entries_row: list[int] = []
        self.entries_col: list[int] = []
        self.entries_value: list[float] = []
        self.offset = 0.0
        self.infeasible = ""  # set when the problem is infeasible before any solve

    def column(self, cost: float, lower: float, upper: float, integer: bool = False) -> int:
        self.cost.append(cost)
        self.lower.append(lower)
        self.upper.append(upper)
        self.integer.append(integer)
        return len(self.cost) - 1

    def row(self, columns: list[int], values: list[float], lower: float, upper: float) -> None:
        index = len(self.row_lower)
        self.row_lower.append(lower)
        self.row_upper.append(upper)
        self.entries_row.extend([index] * len(columns))
        self.entries_col.extend(columns)
        self.entries_value.extend(values)

    def to_highs(self) -> "highspy.HighsLp":
        lp = highspy.HighsLp()
        lp.num_col_ = len(self.cost)
        lp.num_row_ = len(self.row_lower)
        lp.col_cost_ = np.asarray(self.cost, dtype=float)
        lp.col_lower_ = np.asarray(self.lower, dtype=float)
        lp.col_upper_ = np.asarray(self.upper, dtype=float)
        lp.row_lower_ = np.asarray(self.row_lower, dtype=float)
        lp.row_upper_ = np.asarray(self.row_upper, dtype=float)
        lp.offset_ = self.offset
        matrix = scipy.sparse.csc_matrix(
            (np.asarray(self.entries_value, dtype=float), (np.asarray(self.entries_row, dtype=int),
                                                           np.asarray(self.entries_col, dtype=int))),
            shape=(lp.num_row_, lp.num_col_))
        matrix.sum_duplicates()
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = matrix.indptr.astype(np.int32)
        lp.a_matrix_.index_ = matrix.indices.astype(np.int32)
        lp.a_matrix_.value_ = matrix.data
        lp.integrality_ = [highspy.HighsVarType.kInteger if flag else highspy.HighsVarType.kContinuous
                           for flag in self.integer]
        return lp


@dataclass
class _Layout:
    """Where each aircraft's variables are."""

    time: list[int]
    pieces: list[list[int] | None]
    runway: list[dict[int, int] | None]


INF = float("inf")


def build_model(problem: LandingProblem) -> tuple[_Model, _Layout, float]:
    """The MILP of ``problem`` (see the module docstring).

    Returns:
        The model, where its variables are, and the time origin subtracted from all times [s].
    """
    n = problem.size
    origin = min(w.earliest for w in problem.windows) if n else 0.0
    earliest = np.array([w.earliest for w in problem.windows]) - origin
    latest = np.array([w.latest for w in problem.windows]) - origin
    target = problem.target_times - origin
    model = _Model()
    layout = _Layout(time=[], pieces=[], runway=[])
    for i in range(n):
        early, late = problem.earliness_cost[i], problem.lateness_cost[i]
        linear = abs(early + late) <= 1e-12
        t = model.column(late if linear else 0.0, earliest[i], latest[i])
        layout.time.append(t)
        if linear:
            model.offset -= late * target[i]
        else:
            earliness = model.column(early, 0.0, max(0.0, target[i] - earliest[i]))
            lateness = model.column(late, 0.0, max(0.0, latest[i] - target[i]))
            model.row([t, lateness, earliness], [1.0, -1.0, 1.0], target[i], target[i])
        window = problem.windows[i]
        if len(window) == 1:
            layout.pieces.append(None)
            model.offset += problem.hold_cost * float(window.holds[0])
        else:
            pieces = [model.column(problem.hold_cost * float(k), 0.0, 1.0, integer=True) for k in window.holds]
            layout.pieces.append(pieces)
            model.row(pieces, [1.0] * len(pieces), 1.0, 1.0)
            model.row([t] + pieces, [1.0] + [-(a - origin) for a in window.lower], 0.0, INF)
            model.row([t] + pieces, [1.0] + [-(b - origin) for b in window.upper], -INF, 0.0)
        allowed = np.flatnonzero(problem.allowed_runways[i])
        if allowed.size == 1:
            layout.runway.append(None)
        else:
            choice = {int(r): model.column(0.0, 0.0, 1.0, integer=True) for r in allowed}
            layout.runway.append(choice)
            model.row(list(choice.values()), [1.0] * len(choice), 1.0, 1.0)

    _break_runway_symmetry(model, problem, layout)
    shift = problem.position_shift
    positions_limited = shift is not None and shift < n - 1
    ranked = np.asarray(problem.reference_order, dtype=int)
    allowed = problem.allowed_runways[ranked].astype(int)
    dependence = problem.runway_dependence.astype(int)
    # In reference-order positions: may the pair share dependent runways; must it.
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    may = ((allowed @ dependence @ allowed.T) > 0) & upper
    fixed = allowed.sum(axis=1) == 1
    surely = may & fixed[:, None] & fixed[None, :]
    # In fixed order, a pair (a, b) that surely depends is implied by a chain a -> c -> b of such
    # pairs when the separation satisfies the triangle inequality, so only unimplied pairs are kept.
    implied = np.zeros((n, n), dtype=bool)
    if shift is None and n > 2 and problem.separation_is_metric:
        implied = (surely.astype(int) @ surely.astype(int)) > 0
    # pos_i - ref_i as a sum of "overtaken" indicators (see _overtaken).
    displacement: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    displacement_constant = np.zeros(n)
    for first_place, second_place in zip(*np.nonzero(may & ~implied)):
        a, b = int(ranked[first_place]), int(ranked[second_place])  # a precedes b in the reference order
        surely_depend = bool(surely[first_place, second_place])
        # Order of the pair: 1.0 = a lands first, 0.0 = b first, or a binary column.
        if shift is None or latest[a] < earliest[b]:
            order: float | int = 1.0
        elif latest[b] < earliest[a]:
            order = 0.0
        else:
            order = model.column(0.0, 0.0, 1.0, integer=True)
        together = None if surely_depend else _together(model, problem, layout, a, b, exact=positions_limited)
        for leader, trailer, leader_first in ((a, b, True), (b, a, False)):
            if isinstance(order, float) and order != (1.0 if leader_first else 0.0):
                continue
            big_m = latest[leader] + problem.separation[leader, trailer] - earliest[trailer]
            if big_m <= 0:
                continue
            # t_trailer - t_leader >= S - M (1 - x_lead) - M (1 - z)
            columns = [layout.time[trailer], layout.time[leader]]
            values = [1.0, -1.0]
            rhs = problem.separation[leader, trailer]
            if isinstance(order, int):
                columns.append(order)
                if leader_first:          # relax by M (1 - x)
                    values.append(-big_m)
                    rhs -= big_m
                else:                     # relax by M x
                    values.append(big_m)
            if together is not None:
                columns.append(together)
                values.append(-big_m)
                rhs -= big_m
            model.row(columns, values, rhs, INF)
        if positions_limited:
            overtaken = _overtaken(model, order, together)
            if isinstance(overtaken, float):
                displacement_constant[a] += overtaken
                displacement_constant[b] -= overtaken
            else:
                displacement[a].append((overtaken, 1.0))
                displacement[b].append((overtaken, -1.0))
    if positions_limited:
        for i in range(n):
            low, high = -shift - displacement_constant[i], shift - displacement_constant[i]
            if displacement[i]:
                model.row([c for c, _ in displacement[i]], [v for _, v in displacement[i]], low, high)
            elif not low <= 0.0 <= high:
                model.infeasible = f"{problem.names[i]} cannot keep within {shift} places of its reference position"
    return model, layout, origin


def _break_runway_symmetry(model: _Model, problem: LandingProblem, layout: _Layout) -> None:
    """Pin the first aircraft of each set of interchangeable runways to the first of them.

    Runways are interchangeable when every aircraft may use all or none of them and they
    depend on the other runways alike: relabelling them maps solutions onto solutions of
    equal cost, so one labelling may be fixed.
    """
    runway_count = len(problem.runways)
    dependence = problem.runway_dependence
    claimed = np.zeros(runway_count, dtype=bool)
    for r in range(runway_count):
        if claimed[r]:
            continue
        same = [q for q in range(r + 1, runway_count) if not claimed[q]
                and np.array_equal(problem.allowed_runways[:, q], problem.allowed_runways[:, r])
                and np.array_equal(np.delete(dependence[q], [r, q]), np.delete(dependence[r], [r, q]))]
        if not same:
            continue
        claimed[[r, *same]] = True
        users = [a for a in problem.reference_order if problem.allowed_runways[a, r]]
        if users and layout.runway[users[0]] is not None:
            for q in same:
                model.upper[layout.runway[users[0]][q]] = 0.0


def _together(model: _Model, problem: LandingProblem, layout: _Layout, a: int, b: int, exact: bool) -> int:
    """Column z_ab: a and b land on mutually dependent runways.

    Lower bounds z >= y_ar + y_bq - 1 for every dependent pair (r, q) suffice where z only
    relaxes separation; with ``exact`` z = sum_rq w_rq with w_rq = y_ar AND y_bq, so that
    z is exactly the indicator (needed to count positions).
    """
    pairs = [(int(r), int(q)) for r in np.flatnonzero(problem.allowed_runways[a])
             for q in np.flatnonzero(problem.allowed_runways[b]) if problem.runway_dependence[r, q]]
    together = model.column(0.0, 0.0, 1.0)
    products = []
    for r, q in pairs:
        # A fixed runway counts as y = 1.
        terms = [layout.runway[aircraft][runway] for aircraft, runway in ((a, r), (b, q))
                 if layout.runway[aircraft] is not None]
        fixed_ones = 2 - len(terms)
        if not exact:
            model.row([together] + terms, [1.0] + [-1.0] * len(terms), fixed_ones - 1.0, INF)
            continue
        product = model.column(0.0, 0.0, 1.0)
        products.append(product)
        model.row([product] + terms, [1.0] + [-1.0] * len(terms), fixed_ones - 1.0, INF)
        for term in terms:
            model.row([product, term], [1.0, -1.0], -INF, 0.0)
    if exact:
        model.row([together] + products, [1.0] + [-1.0] * len(products), 0.0, 0.0)
    return together


def _overtaken(model: _Model, order: float | int, together: int | None) -> float | int:
    """d_ab = 1 when b, behind a in the reference order, lands before a on a dependent runway.

    Each aircraft's place among the aircraft it must be separated from minus its
    reference place is sum_{a ahead of it} -d + sum_{b behind it} d (position shifting).
    Returns a constant or a column.
    """
    if isinstance(order, float):
        if order == 1.0:
            return 0.0
        if together is None:
            return 1.0
        return together  # b first: overtaken exactly when dependent
    if together is None:
        overtaken = model.column(0.0, 0.0, 1.0)
        model.row([overtaken, order], [1.0, 1.0], 1.0, 1.0)  # d = 1 - x
        return overtaken
    overtaken = model.column(0.0, 0.0, 1.0)
    model.row([overtaken, together, order], [1.0, -1.0, 1.0], 0.0, INF)   # d >= z - x
    model.row([overtaken, together], [1.0, -1.0], -INF, 0.0)               # d <= z
    model.row([overtaken, order], [1.0, 1.0], -INF, 1.0)                   # d <= 1 - x
    return overtaken


def solve_milp(problem: LandingProblem, settings: MilpSettings = MilpSettings()) -> LandingSchedule:
    """Solve a LandingProblem to optimality with HiGHS.

    Returns:
        The schedule (holds recomputed as the fewest needed at each landing time, cost
        recomputed from the times), or INFEASIBLE / FAILED with HiGHS's status.
    """
    started = _time.perf_counter()
    n = problem.size
    if n == 0:
        return LandingSchedule(SolveStatus.OPTIMAL, "", np.zeros(0), np.zeros(0, dtype=int), np.zeros(0, dtype=int),
                               0.0, 0.0)
    model, layout, origin = build_model(problem)
    if model.infeasible:
        return LandingSchedule.failure(SolveStatus.INFEASIBLE, model.infeasible, n, _time.perf_counter() - started)
    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    highs.setOptionValue("mip_rel_gap", settings.mip_rel_gap)
    highs.setOptionValue("time_limit", settings.time_limit)
    highs.setOptionValue("primal_feasibility_tolerance", settings.feasibility_tolerance)
    highs.setOptionValue("mip_feasibility_tolerance", settings.feasibility_tolerance)
    highs.setOptionValue("threads", settings.threads)
    highs.passModel(model.to_highs())
    highs.run()
    status = highs.getModelStatus()
    elapsed = _time.perf_counter() - started
    if status in (highspy.HighsModelStatus.kInfeasible, highspy.HighsModelStatus.kUnboundedOrInfeasible):
        return LandingSchedule.failure(SolveStatus.INFEASIBLE, "HiGHS: the landing problem is infeasible", n, elapsed)
    if status != highspy.HighsModelStatus.kOptimal:
        return LandingSchedule.failure(SolveStatus.FAILED, f"HiGHS: {highs.modelStatusToString(status)}", n, elapsed)
    values = np.asarray(highs.getSolution().col_value)
    times = values[layout.time] + origin
    runways = np.empty(n, dtype=int)
    holds = np.empty(n, dtype=int)
    for i in range(n):
        choice = layout.runway[i]
        if choice is None:
            runways[i] = int(np.flatnonzero(problem.allowed_runways[i])[0])
        else:
            runways[i] = max(choice, key=lambda r: values[choice[r]])
        window = problem.windows[i]
        fewest = window.holds_at(float(times[i]), tolerance=1e-6)
        if fewest is None:  # numerically just outside: take the piece HiGHS chose
            pieces = layout.pieces[i]
            fewest = int(window.holds[0]) if pieces is None else int(window.holds[int(np.argmax(values[pieces]))])
        holds[i] = fewest
    return LandingSchedule(SolveStatus.OPTIMAL, "", times, runways, holds, schedule_cost(problem, times, holds),
                           _time.perf_counter() - started)
