"""A static aircraft-landing-problem solver: mixed-integer linear programme solved by HiGHS.

Solves any ``LandingProblem`` (see ``landing_problem``): time windows that are unions of
intervals, target times with earliness and lateness costs, a holding penalty, same-runway
and cross-runway separation matrices, several runways with a dependence relation, and a
free, fixed (first come first served) or position-shifted order. With a fixed order and
monotone costs it must agree with ``exact.solve_fixed_order``; it also covers what that
cannot (order changes, costs that penalise earliness).

Formulation (times relative to the earliest window start, to keep HiGHS's absolute
tolerances meaningful; E_i, L_i the earliest and latest times of aircraft i):

* t_i in [E_i, L_i]; piece binaries p_ik with sum_k p_ik = 1,
  sum_k a_ik p_ik <= t_i <= sum_k b_ik p_ik (the union-of-intervals constraint of
  section 5.3, one binary per holding count as in the thesis), cost hold_cost * k * p_ik;
* earliness/lateness e_i, l_i >= 0 with t_i - T_i = l_i - e_i (dropped when the cost is
  linear, earliness_cost = -lateness_cost, as in Problems 5.7 and 5.8);
* runway binaries y_ir over the allowed runways, sum_r y_ir = 1;
* per pair (a, b) that may be dependent: relation indicators z_ab (same runway,
  z_ab >= y_ar + y_br - 1) and, when the cross-runway matrix differs, w_ab (different
  dependent runways, w_ab >= y_ar + y_bq - 1); constants where the runways are fixed.
  They only tighten constraints, so lower bounds suffice (exact products where position
  shifting counts them);
* separation with a binary order d_ab (1: a lands first), big-Ms per pair from the windows:

      t_b >= t_a + S_ab z_ab + C_ab w_ab - M_ab (1 - d_ab),   M_ab = L_a - E_b + max(S_ab, C_ab),
      t_a >= t_b + S_ba z_ab + C_ba w_ab - M_ba d_ab;

* preprocessing fixes the order where the windows and separations force it: when b
  cannot land before a (L_a < E_b), or cannot do so while dependent (E_b + S_ba > L_a, and
  likewise for C), or the order is FIXED, no order variable is made and

      t_b >= t_a + (S_ab + M) z_ab + (C_ab + M) w_ab - M,   M = max(0, L_a - E_b),

  binds only when the pair is dependent; a pair that can never come within separation
  of each other is dropped; in FIXED order a pair on fixed runways is dropped when a chain
  through an aircraft between them implies it (triangle inequality); with every pair
  dependent, position shifting by k fixes the order of pairs more than 2k places apart;
* symmetry breaking for interchangeable runways (every aircraft may use all or none of
  them, and they depend on each other and the rest alike): the runways are numbered in
  the order of their first aircraft, y_{u_k, r_j} <= sum_{l < k} y_{u_l, r_{j-1}} over
  their users u in reference order;
* position shifting: o_ab = (a, b dependent) AND (b lands first) for a ahead of b in the
  reference order, and sum_{b behind i} o_ib - sum_{a ahead of i} o_ai lies in [-k, k];
* pair and cluster cost cuts where costs are non-negative: c_a + c_b >= P_ab z_ab with P_ab
  the least cost of the pair alone, and sum_{i in W} c_i >= OPT(W) for runs W of aircraft
  consecutive by target (each a small MILP);
* a MIP start: the order, runways and pieces of ``starting_schedule`` (the exact
  first-come-first-served optimum where it applies, else ``greedy.greedy_schedule``);
  HiGHS solves the LP of the remaining variables.

A limit that stops HiGHS with a schedule in hand returns it as FEASIBLE with HiGHS's bound
(``mip_dual_bound``) and the relative gap; without one, FAILED.
"""

from __future__ import annotations

import itertools
import time as _time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from .dominance import complete_orders, respect_orders
from .exact import solve_fixed_order
from .greedy import greedy_schedule
from .landing_problem import (
    LandingOrder,
    LandingProblem,
    LandingSchedule,
    SolveStatus,
    relative_gap,
    schedule_cost,
)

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
        warm_start: give HiGHS the greedy schedule as a MIP start.
        cluster_cuts: add the cluster cost cuts (``_cluster_cuts``) where they apply.
        complete_orders: fix the orders of ``dominance.complete_orders`` (FREE order only).
    """

    mip_rel_gap: float = 0.0
    time_limit: float = 60.0
    feasibility_tolerance: float = 1e-9
    threads: int = 1
    warm_start: bool = True
    cluster_cuts: bool = True
    complete_orders: bool = True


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

    def to_highs(self) -> highspy.HighsLp:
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
            (
                np.asarray(self.entries_value, dtype=float),
                (np.asarray(self.entries_row, dtype=int), np.asarray(self.entries_col, dtype=int)),
            ),
            shape=(lp.num_row_, lp.num_col_),
        )
        matrix.sum_duplicates()
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = matrix.indptr.astype(np.int32)
        lp.a_matrix_.index_ = matrix.indices.astype(np.int32)
        lp.a_matrix_.value_ = matrix.data
        lp.integrality_ = [
            highspy.HighsVarType.kInteger if flag else highspy.HighsVarType.kContinuous
            for flag in self.integer
        ]
        return lp


@dataclass
class _Layout:
    """Where each aircraft's variables are."""

    time: list[int]
    pieces: list[list[int] | None]
    runway: list[dict[int, int] | None]
    order: list[tuple[int, int, int]] = field(default_factory=list)  # (a, b, column of d_ab)
    #: Per aircraft, its cost as a non-negative sum of (column, coefficient), or None where a cost
    #: may be negative.
    cost_terms: list[list[tuple[int, float]] | None] = field(default_factory=list)
    #: The complete orders fixed in the model: (i, j) with t_i <= t_j.
    complete: list[tuple[int, int]] = field(default_factory=list)


INF = float("inf")
#: A relation indicator: a constant 0/1 or a column, with the separations it brings (a leads, b
#: leads) [s].
_Term = tuple[float | int, float, float]


#: A cost cut: aircraft indices W and a bound B with sum_{i in W} c_i >= B in every optimal
#: schedule (e.g. B = OPT(W), the optimum of W alone, see ``decomposition``).
CostCut = tuple[tuple[int, ...], float]


def build_model(
    problem: LandingProblem,
    settings: MilpSettings = MilpSettings(),
    cost_cuts: tuple[CostCut, ...] = (),
) -> tuple[_Model, _Layout, float]:
    """The MILP of ``problem`` (see the module docstring), with the given ``cost_cuts`` (made where
    the costs of their aircraft are non-negative sums of earliness and lateness columns).

    Returns:
        The model, where its variables are, and the time origin subtracted from all times [s].
    """
    n = problem.size
    origin = min(w.earliest for w in problem.windows) if n else 0.0
    earliest = np.array([w.earliest for w in problem.windows]) - origin
    latest = np.array([w.latest for w in problem.windows]) - origin
    model = _Model()
    layout = _Layout(time=[], pieces=[], runway=[])
    _aircraft_columns(model, problem, layout, origin, earliest, latest)
    _break_runway_symmetry(model, problem, layout)
    shifted = problem.order == LandingOrder.SHIFTED
    shift = int(problem.position_shift or 0)  # None unless SHIFTED
    positions_limited = shifted and shift < n - 1
    fixed_order = problem.order == LandingOrder.FIXED
    ranked = np.asarray(problem.reference_order, dtype=int)
    place = np.empty(n, dtype=int)
    place[ranked] = np.arange(n)
    allowed = problem.allowed_runways[ranked].astype(int)
    dependence = problem.runway_dependence.astype(int)
    all_dependent = bool(np.all(problem.runway_dependence))
    # In reference-order positions: may the pair share dependent runways; must it.
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    may = ((allowed @ dependence @ allowed.T) > 0) & upper
    fixed = allowed.sum(axis=1) == 1
    surely = may & fixed[:, None] & fixed[None, :]
    implied = np.zeros((n, n), dtype=bool)
    if (
        fixed_order
        and n > 2
        and problem.separation_is_metric
        and not problem.has_distinct_cross_separation
    ):
        implied = (surely.astype(int) @ surely.astype(int)) > 0
    displacement: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    displacement_constant = np.zeros(n)
    layout.complete = complete_orders(problem) if settings.complete_orders else []
    complete = set(layout.complete)
    for first, second in complete:  # t_first <= t_second on any runways
        model.row([layout.time[second], layout.time[first]], [1.0, -1.0], 0.0, INF)
    for first_place, second_place in zip(*np.nonzero(may & ~implied)):
        # a precedes b in the reference order
        a, b = int(ranked[first_place]), int(ranked[second_place])
        terms = _relation_terms(model, problem, layout, a, b, exact=positions_limited)
        if not terms:
            continue
        a_only = (a, b) in complete or _cannot_lead(problem, terms, b, a, earliest, latest, lead=2)
        b_only = (b, a) in complete or _cannot_lead(problem, terms, a, b, earliest, latest, lead=1)
        if positions_limited and all_dependent and second_place - first_place > 2 * shift:
            a_only = True
        order: float | int
        if fixed_order or (a_only and not b_only):
            order = 1.0
            _conditional_separation(model, layout, terms, a, b, earliest, latest, leader_is_a=True)
        elif b_only and not a_only:
            order = 0.0
            _conditional_separation(
                model, layout, terms, a, b, earliest, latest, leader_is_a=False
            )
        elif a_only and b_only:  # they can never be dependent
            order = 1.0
            _conditional_separation(model, layout, terms, a, b, earliest, latest, leader_is_a=True)
            _conditional_separation(
                model, layout, terms, a, b, earliest, latest, leader_is_a=False
            )
        else:
            order = model.column(0.0, 0.0, 1.0, integer=True)
            layout.order.append((a, b, order))
            _ordered_separation(model, layout, terms, a, b, order, earliest, latest)
        _pair_cost_cut(
            model,
            problem,
            layout,
            terms,
            a,
            b,
            earliest,
            latest,
            a_may_lead=not (b_only and not a_only) or fixed_order,
            b_may_lead=not fixed_order and not a_only,
        )
        if positions_limited:
            overtaken = _overtaken(model, order, terms)
            if isinstance(overtaken, float):
                displacement_constant[a] += overtaken
                displacement_constant[b] -= overtaken
            else:
                displacement[a].append((overtaken, 1.0))
                displacement[b].append((overtaken, -1.0))
    if problem.order == LandingOrder.FREE and settings.cluster_cuts:
        _cluster_cuts(model, problem, layout, budget=CLUSTER_CUT_SHARE * settings.time_limit)
    for members, bound in cost_cuts:
        member_costs = [layout.cost_terms[i] for i in members]
        if bound > 0 and all(t is not None for t in member_costs):
            cost_pairs = [pair for t in member_costs if t is not None for pair in t]
            model.row([c for c, _ in cost_pairs], [v for _, v in cost_pairs], bound, INF)
    if positions_limited:
        for i in range(n):
            low, high = -shift - displacement_constant[i], shift - displacement_constant[i]
            if displacement[i]:
                model.row(
                    [c for c, _ in displacement[i]], [v for _, v in displacement[i]], low, high
                )
            elif not low <= 0.0 <= high:
                model.infeasible = (
                    f"{problem.names[i]} cannot keep within {shift} places "
                    "of its reference position"
                )
    return model, layout, origin


def _aircraft_columns(
    model: _Model,
    problem: LandingProblem,
    layout: _Layout,
    origin: float,
    earliest: np.ndarray,
    latest: np.ndarray,
) -> None:
    """Time, earliness/lateness, window-piece and runway columns of every aircraft."""
    target = problem.target_times - origin
    for i in range(problem.size):
        early, late = problem.earliness_cost[i], problem.lateness_cost[i]
        linear = abs(early + late) <= 1e-12
        t = model.column(late if linear else 0.0, earliest[i], latest[i])
        layout.time.append(t)
        if linear:
            model.offset -= late * target[i]
            layout.cost_terms.append(None)
        else:
            earliness = model.column(early, 0.0, max(0.0, target[i] - earliest[i]))
            lateness = model.column(late, 0.0, max(0.0, latest[i] - target[i]))
            model.row([t, lateness, earliness], [1.0, -1.0, 1.0], target[i], target[i])
            layout.cost_terms.append(
                [(earliness, early), (lateness, late)] if early >= 0 else None
            )
        window = problem.windows[i]
        if len(window) == 1:
            layout.pieces.append(None)
            model.offset += problem.hold_cost * float(window.holds[0])
        else:
            pieces = [
                model.column(problem.hold_cost * float(k), 0.0, 1.0, integer=True)
                for k in window.holds
            ]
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


def _relation_terms(
    model: _Model, problem: LandingProblem, layout: _Layout, a: int, b: int, exact: bool
) -> list[_Term]:
    """Indicators of how a and b may be dependent, with the separations each brings.

    One indicator per relation with its own separation: same runway (``separation``) and,
    when the cross-runway matrix differs, different dependent runways (its matrix); else
    one indicator for "dependent" (``separation``). Lower bounds z >= y_ar + y_bq - 1 over
    the runway pairs of the relation suffice where z only tightens separation; with
    ``exact`` z is the sum of the products y_ar AND y_bq (needed to count positions).
    """
    relations: dict[str, list[tuple[int, int]]] = {}
    distinct = problem.has_distinct_cross_separation
    for r in np.flatnonzero(problem.allowed_runways[a]):
        for q in np.flatnonzero(problem.allowed_runways[b]):
            if problem.runway_dependence[r, q]:
                kind = "cross" if (distinct and r != q) else "same"
                relations.setdefault(kind, []).append((int(r), int(q)))
    terms: list[_Term] = []
    for kind, pairs in relations.items():
        matrix = problem.cross_separation if kind == "cross" else problem.separation
        indicator = _indicator(model, layout, a, b, pairs, exact)
        terms.append((indicator, float(matrix[a, b]), float(matrix[b, a])))
    return terms


def _indicator(
    model: _Model, layout: _Layout, a: int, b: int, pairs: list[tuple[int, int]], exact: bool
) -> float | int:
    """1.0 when both runways are fixed and related, else a column z over the runway pairs (see
    _relation_terms)."""
    if layout.runway[a] is None and layout.runway[b] is None:
        # a fixed runway counts as y = 1, and a related pair of fixed runways is listed once
        return 1.0
    indicator = model.column(0.0, 0.0, 1.0)
    products = []
    for r, q in pairs:
        terms = [
            choice[runway]
            for choice, runway in ((layout.runway[a], r), (layout.runway[b], q))
            if choice is not None
        ]
        fixed_ones = 2 - len(terms)
        if not exact:
            model.row([indicator] + terms, [1.0] + [-1.0] * len(terms), fixed_ones - 1.0, INF)
            continue
        product = model.column(0.0, 0.0, 1.0)
        products.append(product)
        model.row([product] + terms, [1.0] + [-1.0] * len(terms), fixed_ones - 1.0, INF)
        for term in terms:
            model.row([product, term], [1.0, -1.0], -INF, 0.0)
    if exact:
        model.row([indicator] + products, [1.0] + [-1.0] * len(products), 0.0, 0.0)
    return indicator


def _cannot_lead(
    problem: LandingProblem,
    terms: list[_Term],
    leader: int,
    trailer: int,
    earliest: np.ndarray,
    latest: np.ndarray,
    lead: int,
) -> bool:
    """Whether ``leader`` can never land first while dependent on ``trailer``: E_leader + sep >
    L_trailer for every relation, or it can never land first at all (L_trailer < E_leader).

    ``lead`` picks the separation of each term with ``leader`` in front (1: the first of (a, b), 2:
    the second).
    """
    if latest[trailer] < earliest[leader]:
        return True
    return all(earliest[leader] + term[lead] > latest[trailer] + 1e-9 for term in terms)


def _move_indicators(
    terms: list[_Term], coefficients: list[float], columns: list[int], values: list[float]
) -> float:
    """For a row ``... >= sum_k coefficient_k z_k``: appends -coefficient z of the column
    indicators to the row's columns and values, and returns the right-hand side of the constant
    ones."""
    constant = 0.0
    for (indicator, *_), coefficient in zip(terms, coefficients):
        if isinstance(indicator, float):
            constant += coefficient * indicator
        else:
            columns.append(indicator)
            values.append(-coefficient)
    return constant


def _conditional_separation(
    model: _Model,
    layout: _Layout,
    terms: list[_Term],
    a: int,
    b: int,
    earliest: np.ndarray,
    latest: np.ndarray,
    leader_is_a: bool,
) -> None:
    """t_trail >= t_lead + sum (sep + M) z - M with M = max(0, L_lead - E_trail): binds only when
    dependent."""
    leader, trailer, lead = (a, b, 1) if leader_is_a else (b, a, 2)
    slack = max(0.0, latest[leader] - earliest[trailer])
    if earliest[trailer] - latest[leader] >= max(term[lead] for term in terms):
        return  # always separated
    columns, values = [layout.time[trailer], layout.time[leader]], [1.0, -1.0]
    rhs = -slack + _move_indicators(terms, [term[lead] + slack for term in terms], columns, values)
    model.row(columns, values, rhs, INF)


def _ordered_separation(
    model: _Model,
    layout: _Layout,
    terms: list[_Term],
    a: int,
    b: int,
    order: int,
    earliest: np.ndarray,
    latest: np.ndarray,
) -> None:
    """The pair of big-M rows of a free order d (1: a first), each M tightened from the windows."""
    for leader, trailer, lead in ((a, b, 1), (b, a, 2)):
        big_m = latest[leader] - earliest[trailer] + max(term[lead] for term in terms)
        if big_m <= 0:
            continue
        # t_trail - t_lead - sum sep z >= -M (1 - d)  [a leads]   or   >= -M d  [b leads]
        columns, values = [layout.time[trailer], layout.time[leader]], [1.0, -1.0]
        rhs = _move_indicators(terms, [term[lead] for term in terms], columns, values)
        columns.append(order)
        if lead == 1:
            values.append(-big_m)
            rhs -= big_m
        else:
            values.append(big_m)
        model.row(columns, values, rhs, INF)


def _spreading_cost(rates: list[tuple[float, float]], deficit: float) -> float:
    """min sum r_k x_k subject to sum x_k >= deficit, 0 <= x_k <= capacity_k, for rates r_k >= 0
    (inf if short)."""
    total = 0.0
    for rate, capacity in sorted(rates):
        step = min(deficit, capacity)
        total += rate * step
        deficit -= step
        if deficit <= 1e-9:
            return total
    return INF


def _pair_cost_cut(
    model: _Model,
    problem: LandingProblem,
    layout: _Layout,
    terms: list[_Term],
    a: int,
    b: int,
    earliest: np.ndarray,
    latest: np.ndarray,
    a_may_lead: bool,
    b_may_lead: bool,
) -> None:
    """c_a + c_b >= P_ab * (a and b dependent), P_ab the least cost of the two aircraft alone.

    Valid because dropping the other aircraft from a schedule leaves a schedule of the
    pair; it lifts the LP bound where targets are closer than the separation (the LP
    otherwise lands both on target with a fractional order). Only for costs that are
    non-negative (earliness and lateness costs >= 0) and single-interval windows.
    """
    costs_a, costs_b = layout.cost_terms[a], layout.cost_terms[b]
    if (
        costs_a is None
        or costs_b is None
        or layout.pieces[a] is not None
        or layout.pieces[b] is not None
    ):
        return
    target_a, target_b = float(problem.target_times[a]), float(problem.target_times[b])
    window_a, window_b = problem.windows[a], problem.windows[b]
    best = INF
    for leader, trailer, lead, allowed in ((a, b, 1, a_may_lead), (b, a, 2, b_may_lead)):
        if not allowed:
            continue
        target_l, target_t = (target_a, target_b) if leader == a else (target_b, target_a)
        window_l, window_t = (window_a, window_b) if leader == a else (window_b, window_a)
        deficit = min(term[lead] for term in terms) - (target_t - target_l)
        if deficit <= 0:
            return
        best = min(
            best,
            _spreading_cost(
                [
                    (float(problem.earliness_cost[leader]), target_l - window_l.earliest),
                    (float(problem.lateness_cost[trailer]), window_t.latest - target_t),
                ],
                deficit,
            ),
        )
    if not np.isfinite(best) or best <= 0:
        return
    columns = [c for c, _ in costs_a + costs_b]
    values = [v for _, v in costs_a + costs_b]
    rhs = _move_indicators(terms, [best] * len(terms), columns, values)
    model.row(columns, values, rhs, INF)


#: At most this share of a solve's time limit goes to cluster cuts.
CLUSTER_CUT_SHARE = 0.1


def _cluster_cuts(
    model: _Model, problem: LandingProblem, layout: _Layout, budget: float, largest: int = 2
) -> None:
    """sum_{i in W} c_i >= OPT(W) for runs W of R + 1 .. R + ``largest`` aircraft consecutive by
    target.

    OPT(W), the least cost of W alone on all the runways, bounds what W costs in any
    schedule of everyone (dropping aircraft keeps a schedule valid). Made where every
    aircraft may use every runway, the runways are independent, costs are non-negative
    and windows single intervals; each OPT(W) is a small MILP of its own, made while
    ``budget`` [s] of wall time lasts (a bound instead of OPT(W) when one is cut short).
    """
    deadline = _time.perf_counter() + budget
    runway_count = len(problem.runways)
    n = problem.size
    cost_terms = [terms for terms in layout.cost_terms if terms is not None]
    if (
        not problem.allowed_runways.all()
        or not np.array_equal(problem.runway_dependence, np.eye(runway_count))
        or len(cost_terms) < len(layout.cost_terms)
        or any(p is not None for p in layout.pieces)
    ):
        return
    by_target = np.argsort(problem.target_times, kind="stable")
    apart = np.abs(problem.target_times[:, None] - problem.target_times[None, :]) >= np.maximum(
        problem.separation, problem.separation.T
    )
    for size in range(max(3, runway_count + 1), runway_count + 1 + largest):
        for start in range(0, n - size + 1):
            members = [int(i) for i in by_target[start : start + size]]
            if apart[np.ix_(members, members)].sum() == size * (size - 1):
                continue  # all on target on one runway is a schedule: OPT(W) = 0
            sub = LandingProblem(
                tuple(problem.windows[i] for i in members),
                problem.target_times[members],
                problem.separation[np.ix_(members, members)],
                earliness_cost=problem.earliness_cost[members],
                lateness_cost=problem.lateness_cost[members],
                runways=problem.runways,
            )
            remaining = deadline - _time.perf_counter()
            if remaining <= 0:
                return
            alone = solve_milp(
                sub, MilpSettings(time_limit=min(1.0, remaining), cluster_cuts=False)
            )
            bound = alone.cost if alone.optimal else alone.bound
            if not np.isfinite(bound) or bound <= 1e-9:
                continue
            terms = [term for i in members for term in cost_terms[i]]
            model.row([c for c, _ in terms], [v for _, v in terms], bound, INF)


def interchangeable_runways(problem: LandingProblem) -> list[list[int]]:
    """Sets of two or more runways that relabelling in any way maps onto themselves.

    Runways are interchangeable when every aircraft may use all or none of them and
    every transposition of two of them leaves the dependence relation unchanged.
    """
    runway_count = len(problem.runways)
    dependence = problem.runway_dependence
    by_column: dict[bytes, list[int]] = {}
    for r in range(runway_count):
        by_column.setdefault(
            np.ascontiguousarray(problem.allowed_runways[:, r]).tobytes(), []
        ).append(r)
    groups = []
    for members in by_column.values():
        if len(members) < 2:
            continue
        symmetric = True
        for r, q in itertools.combinations(members, 2):
            swap = np.arange(runway_count)
            swap[[r, q]] = [q, r]
            if not np.array_equal(dependence[np.ix_(swap, swap)], dependence):
                symmetric = False
                break
        if symmetric:
            groups.append(members)
    return groups


def _break_runway_symmetry(model: _Model, problem: LandingProblem, layout: _Layout) -> None:
    """Number each set of interchangeable runways in the order of their first aircraft (see the
    module docstring)."""
    for group in interchangeable_runways(problem):
        users = [a for a in problem.reference_order if problem.allowed_runways[a, group[0]]]
        # Each user may take every runway of the group (two or more): each has runway columns.
        choices = [choice for choice in (layout.runway[a] for a in users) if choice is not None]
        if not users or len(choices) < len(users):
            continue
        for k, choice in enumerate(choices):
            for j in range(1, len(group)):
                column = choice[group[j]]
                if k < j:  # fewer than j aircraft before: runway j cannot be open yet
                    model.upper[column] = 0.0
                    continue
                earlier = [c[group[j - 1]] for c in choices[:k]]
                model.row([column] + earlier, [1.0] + [-1.0] * len(earlier), -INF, 0.0)


def symmetric_runway_labels(problem: LandingProblem, runway_indices: np.ndarray) -> np.ndarray:
    """The same schedule with each interchangeable runway set numbered by first aircraft (as the
    MILP requires)."""
    relabelled = np.asarray(runway_indices, dtype=int).copy()
    for group in interchangeable_runways(problem):
        users = [a for a in problem.reference_order if problem.allowed_runways[a, group[0]]]
        first_seen: list[int] = []
        for user in users:
            if relabelled[user] in group and relabelled[user] not in first_seen:
                first_seen.append(int(relabelled[user]))
        mapping = {old: group[k] for k, old in enumerate(first_seen)}
        for user in users:
            relabelled[user] = mapping.get(int(relabelled[user]), relabelled[user])
    return relabelled


def _overtaken(model: _Model, order: float | int, terms: list[_Term]) -> float | int:
    """o_ab = 1 when b, behind a in the reference order, lands before a on a dependent runway.

    Each aircraft's place among the aircraft it must be separated from minus its
    reference place is sum_{a ahead of it} -o + sum_{b behind it} o (position shifting).
    ``terms`` hold exact relation indicators, whose sum is the dependence indicator.
    Returns a constant or a column.
    """
    constant = sum(indicator for indicator, *_ in terms if isinstance(indicator, float))
    columns = [indicator for indicator, *_ in terms if not isinstance(indicator, float)]
    if isinstance(order, float):
        if order == 1.0:
            return 0.0
        if not columns:
            return float(constant)
        if constant == 0 and len(columns) == 1:
            return columns[0]
    overtaken = model.column(0.0, 0.0, 1.0)
    if isinstance(order, float):  # b first: overtaken exactly when dependent
        model.row([overtaken] + columns, [1.0] + [-1.0] * len(columns), constant, constant)
        return overtaken
    # o >= dep - d, o <= dep, o <= 1 - d
    model.row(
        [overtaken] + columns + [order], [1.0] + [-1.0] * len(columns) + [1.0], constant, INF
    )
    model.row([overtaken] + columns, [1.0] + [-1.0] * len(columns), -INF, constant)
    model.row([overtaken, order], [1.0, 1.0], -INF, 1.0)
    return overtaken


def mip_start(
    problem: LandingProblem, layout: _Layout, start: LandingSchedule
) -> tuple[np.ndarray, np.ndarray]:
    """The integer columns of a schedule: window pieces, runways (numbered as the symmetry breaking
    requires) and pair orders; HiGHS completes the continuous ones with an LP.

    Returns:
        Column indices (int32) and values.
    """
    indices: list[int] = []
    values: list[float] = []
    runways = symmetric_runway_labels(problem, start.runway_indices)
    times = start.landing_times
    for i in range(problem.size):
        pieces = layout.pieces[i]
        if pieces is not None:
            window = problem.windows[i]
            inside = (window.lower - 1e-6 <= times[i]) & (times[i] <= window.upper + 1e-6)
            chosen = int(np.argmax(inside))
            indices.extend(pieces)
            values.extend(1.0 if k == chosen else 0.0 for k in range(len(pieces)))
        choice = layout.runway[i]
        if choice is not None:
            indices.extend(choice.values())
            values.extend(1.0 if r == runways[i] else 0.0 for r in choice)
    for a, b, column in layout.order:
        indices.append(column)
        values.append(1.0 if times[a] <= times[b] else 0.0)
    return np.asarray(indices, dtype=np.int32), np.asarray(values, dtype=float)


def starting_schedule(problem: LandingProblem) -> LandingSchedule:
    """The MIP start: the exact first-come-first-served optimum where ``exact.solve_fixed_order``
    applies (FIXED order, non-decreasing costs, metric separation), else greedy insertion."""
    if (
        problem.order == LandingOrder.FIXED
        and problem.has_monotone_costs()
        and problem.separation_is_metric
        and not problem.has_distinct_cross_separation
    ):
        start = solve_fixed_order(problem)
        if start.ok:
            return start
    return greedy_schedule(problem)


def solve_milp(
    problem: LandingProblem,
    settings: MilpSettings = MilpSettings(),
    cost_cuts: tuple[CostCut, ...] = (),
    better_start: LandingSchedule | None = None,
) -> LandingSchedule:
    """Solve a LandingProblem with HiGHS, to optimality unless a limit stops it.

    Args:
        cost_cuts: valid cost cuts to add (``build_model``).
        better_start: a valid schedule to start from instead of ``starting_schedule``'s when
            it costs less (with ``settings.warm_start``).

    Args:
        cost_cuts: valid cost cuts to add (``build_model``).

    Returns:
        OPTIMAL, or FEASIBLE (the best schedule when ``settings.time_limit`` ran out, with
        HiGHS's bound and the relative gap), INFEASIBLE, or FAILED (a limit and no
        schedule). Holds are recomputed as the fewest needed at each landing time, the
        cost from the times.
    """
    started = _time.perf_counter()
    n = problem.size
    if n == 0:
        return LandingSchedule.empty()
    model, layout, origin = build_model(problem, settings, cost_cuts)
    if model.infeasible:
        return LandingSchedule.failure(
            SolveStatus.INFEASIBLE, model.infeasible, n, _time.perf_counter() - started
        )
    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    highs.setOptionValue("mip_rel_gap", settings.mip_rel_gap)
    highs.setOptionValue(
        "time_limit", max(1e-3, settings.time_limit - (_time.perf_counter() - started))
    )
    highs.setOptionValue("primal_feasibility_tolerance", settings.feasibility_tolerance)
    highs.setOptionValue("mip_feasibility_tolerance", settings.feasibility_tolerance)
    highs.setOptionValue("threads", settings.threads)
    highs.passModel(model.to_highs())
    start = starting_schedule(problem) if settings.warm_start else None
    if start is not None and better_start is not None and better_start.ok:
        if not start.ok or better_start.cost < start.cost:
            start = better_start
    if start is not None and start.ok and layout.complete:
        start = respect_orders(problem, start, layout.complete)
    if start is not None and start.ok:
        indices, values = mip_start(problem, layout, start)
        if indices.size:
            highs.setSolution(int(indices.size), indices, values)
    highs.run()
    status = highs.getModelStatus()
    info = highs.getInfo()
    elapsed = _time.perf_counter() - started
    if status in (
        highspy.HighsModelStatus.kInfeasible,
        highspy.HighsModelStatus.kUnboundedOrInfeasible,
    ):
        return LandingSchedule.failure(
            SolveStatus.INFEASIBLE, "HiGHS: the landing problem is infeasible", n, elapsed
        )
    has_solution = info.primal_solution_status == 2  # kSolutionStatusFeasible
    if status != highspy.HighsModelStatus.kOptimal and not has_solution:
        # stopped before it took the start in: the start is the best known
        if start is not None and start.ok:
            bound = float(info.mip_dual_bound) if np.isfinite(info.mip_dual_bound) else -INF
            return LandingSchedule(
                SolveStatus.FEASIBLE,
                f"HiGHS: {highs.modelStatusToString(status)} before a schedule of its own; the "
                "starting schedule",
                start.landing_times,
                start.runway_indices,
                start.holds,
                start.cost,
                elapsed,
                bound=min(bound, start.cost),
            )
        return LandingSchedule.failure(
            SolveStatus.FAILED,
            f"HiGHS: {highs.modelStatusToString(status)}, no schedule",
            n,
            elapsed,
        )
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
            fewest = (
                int(window.holds[0])
                if pieces is None
                else int(window.holds[int(np.argmax(values[pieces]))])
            )
        holds[i] = fewest
    cost = schedule_cost(problem, times, holds)
    elapsed = _time.perf_counter() - started
    if status == highspy.HighsModelStatus.kOptimal:
        return LandingSchedule(SolveStatus.OPTIMAL, "", times, runways, holds, cost, elapsed)
    bound = min(float(info.mip_dual_bound), cost)
    return LandingSchedule(
        SolveStatus.FEASIBLE,
        f"HiGHS: {highs.modelStatusToString(status)}; best schedule found, "
        f"gap {100 * relative_gap(cost, bound):.2f} %",
        times,
        runways,
        holds,
        cost,
        elapsed,
        bound=bound,
    )
