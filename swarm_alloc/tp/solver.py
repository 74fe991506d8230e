"""``solve_transport`` and the warm-started :class:`TransportSolver`."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.plan import TransportPlan
from swarm_alloc.tp.problem import (
    BalancedProblem,
    balance,
    check_dummy_value,
    check_value,
    checked_amounts,
    to_nonnegative_cost,
)

Floats = NDArray[np.float64]

#: every method ``solve_transport`` accepts
METHODS = ("auto", "network-simplex", "highs", "assignment", "fictitious-play")


def solve_transport(
    value: ArrayLike,
    supply: ArrayLike,
    demand: ArrayLike,
    *,
    maximize: bool = True,
    method: str = "auto",
    unserved_value: ArrayLike = 0.0,
    unmet_value: ArrayLike = 0.0,
    warm_start: TransportPlan | None = None,
) -> TransportPlan:
    r"""Solve the transportation problem; rows are task classes (supply), columns drones (demand).

    .. math::
        \max_X \sum_{ij} c_{ij} x_{ij} \quad \text{s.t.} \quad \sum_j x_{ij} \le a_i,\ \sum_i x_{ij} \le b_j,\
        x_{ij} \in \mathbb{Z}_{\ge 0},

    with every unit of the smaller side shipped: an unbalanced problem is closed by a dummy column (excess
    supply, valued ``unserved_value`` per unit of row i) or a dummy row (excess demand, ``unmet_value`` per unit
    of column j), which ``flows`` never contains.  ``maximize=False`` minimizes instead.

    Args:
        value: (m, n) finite values c_ij of one unit of class i done by drone j.
        supply: (m,) non-negative integers a_i (integral floats accepted).
        demand: (n,) non-negative integers b_j.
        method: ``"auto"`` (the fastest exact method for the shape: ``"assignment"`` when every supply and
            demand is 0 or 1, else ``"network-simplex"``), ``"network-simplex"`` (POT), ``"highs"`` (HiGHS
            simplex), ``"assignment"`` (scipy), or ``"fictitious-play"`` (the seed's matrix-game route, approximate:
            see ``duality_gap``).
        unserved_value: scalar or (m,), the value of one unserved unit of supply of row i.
        unmet_value: scalar or (n,), the value of one unmet unit of demand of column j.
        warm_start: a previous plan of a problem of the same shape; its potentials start the network simplex.

    Returns:
        A :class:`TransportPlan` with integral vertex ``flows`` and the potentials proving it optimal.

    Raises:
        InvalidProblemError: a malformed argument (shape, NaN/inf, negative or fractional amount, unknown
            method, an assignment method on non-0/1 amounts), naming the argument and the offending index.

    >>> plan = solve_transport([[4.0, 1.0], [2.0, 3.0]], [2, 1], [1, 2])
    >>> plan.flows.tolist(), plan.objective
    ([[1, 1], [0, 1]], 8.0)
    """
    if warm_start is None and (method == "auto" or method == "assignment"):
        # the hot path of small re-solves: all ones, plain arrays (None: anything else, for the full path)
        plan = (_solve_ones_cache[0] if _solve_ones_cache else _solve_ones())(
            value, supply, demand, maximize, unserved_value, unmet_value
        )
        if plan is not None:
            return plan
    if method not in METHODS:
        raise InvalidProblemError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if method == "fictitious-play":
        from swarm_alloc.tp.fictitious_play import solve_fictitious_play

        return solve_fictitious_play(
            value, supply, demand, maximize=maximize, unserved_value=unserved_value, unmet_value=unmet_value
        )
    problem = balance(value, supply, demand, maximize, unserved_value, unmet_value)
    if warm_start is not None and method in ("auto", "network-simplex"):
        alpha_init, beta_init = _warm_potentials(problem, warm_start)
        return _solve_network_simplex(problem, alpha_init, beta_init)
    return solve_balanced(problem, method)


def plan_flows(value: Floats, supply: NDArray[np.int64], demand: NDArray[np.int64]) -> NDArray[np.int64]:
    """``solve_transport(value, supply, demand).flows`` without the input checks, for the learners' inner loops that
    re-solve thousands of small problems from arrays checked once: ``value`` a finite float64 (m, n), ``supply``
    (m,) and ``demand`` (n,) non-negative integers. The same balanced problem goes to the same solver, so the plan
    is the same, ties included; at 5 × 11 with idle drones it takes less than half the time (the checks and the
    plan object cost more than the solve)."""
    return _Situation(supply, demand).flows(value)


def plan_flows_many(values: Floats, supply: NDArray[np.int64], demand: NDArray[np.int64]) -> NDArray[np.int64]:
    """:func:`plan_flows` of each of ``values`` (K, m, n) on one situation: the plans (K, m, n), each the one
    :func:`plan_flows` gives, with the work that depends on the situation alone done once."""
    situation = _Situation(supply, demand)
    out = np.empty(values.shape, dtype=np.int64)
    for k, value in enumerate(values):
        out[k] = situation.flows(value)
    return out


class _Situation:
    """One checked situation {a, b} prepared for solving many values: its live rows and columns (the network
    simplex takes positive weights only) and the dummy that balances it (worth 0, as ``balance`` closes it)."""

    def __init__(self, supply: NDArray[np.int64], demand: NDArray[np.int64]) -> None:
        listed_a, listed_b = supply.tolist(), demand.tolist()  # small: Python's sum and max beat numpy's reductions
        total_a, total_b = sum(listed_a), sum(listed_b)
        #: nothing to ship, or an assignment (scipy's): the full path
        self.full = not (total_a and total_b) or (max(listed_a) <= 1 and max(listed_b) <= 1)
        self.supply, self.demand = supply, demand
        self.excess = total_a - total_b
        self.dense = 0 not in listed_a and 0 not in listed_b
        if self.dense:
            a, b = listed_a, listed_b
        else:
            self.rows, self.cols = supply.nonzero()[0], demand.nonzero()[0]
            a, b = [x for x in listed_a if x], [x for x in listed_b if x]
        if self.excess > 0:
            b = [*b, self.excess]
        elif self.excess < 0:
            a = [*a, -self.excess]
        self.a, self.b = np.array(a, dtype=np.float64), np.array(b, dtype=np.float64)
        from swarm_alloc.tp.network_simplex import positive_flows  # POT loads on first use (a slow import)

        self._solve = positive_flows

    def flows(self, value: Floats) -> NDArray[np.int64]:
        """The plan (m, n) for a finite ``value`` (m, n)."""
        if self.full:
            return solve_transport(value, self.supply, self.demand).flows
        top = float(value.max())
        excess = self.excess
        if excess:  # the dummy's 0 is among the values
            top = max(top, 0.0)
        live = value if self.dense else value.take(self.rows, 0).take(self.cols, 1)
        p, q = live.shape
        if excess == 0:
            cost = np.subtract(top, live)
        elif excess > 0:
            cost = np.empty((p, q + 1))
            np.subtract(top, live, out=cost[:, :q])
            cost[:, q] = top
        else:
            cost = np.empty((p + 1, q))
            np.subtract(top, live, out=cost[:p])
            cost[p] = top
        flows = self._solve(cost, self.a, self.b)
        if self.dense:
            return np.ascontiguousarray(flows[:p, :q], dtype=np.int64)
        out = np.zeros(value.shape, dtype=np.int64)
        out[self.rows[:, None], self.cols] = flows[:p, :q]
        return out


_SolveOnes = Callable[[object, object, object, bool, object, object], "TransportPlan | None"]
_solve_ones_cache: list[_SolveOnes] = []


def _solve_ones() -> _SolveOnes:
    """:func:`swarm_alloc.tp.assignment.solve_ones`, imported on first use (scipy.optimize is a slow import)."""
    if not _solve_ones_cache:
        from swarm_alloc.tp.assignment import solve_ones

        _solve_ones_cache.append(solve_ones)
    return _solve_ones_cache[0]


def solve_balanced(problem: BalancedProblem, method: str = "auto") -> TransportPlan:
    """Solve a checked, balanced problem by an exact ``method`` (not fictitious play)."""
    m, n = problem.m, problem.n
    unit = problem.unit
    if method == "network-simplex" or (method == "auto" and not unit):
        return _solve_network_simplex(problem, None, None)
    if m == 0 or n == 0 or (problem.total == 0 and not problem.supply.any()):
        return _empty_plan(problem)
    if method == "auto":
        method = "assignment"  # "auto" gets here only for a unit problem: any other went to the network simplex
    if method == "highs":
        from swarm_alloc.tp.highs import solve_lp

        flows, total, alpha, beta = solve_lp(problem.cost, problem.supply, problem.demand)
        return _plan(problem, np.rint(flows), total, alpha, beta, "highs")
    if method == "assignment":
        if not unit:
            real_supply, real_demand = problem.supply[:m], problem.demand[:n]
            name, amounts = ("supply", real_supply) if (real_supply > 1).any() else ("demand", real_demand)
            k = int(np.argmax(amounts > 1))
            raise InvalidProblemError(
                f"{name}[{k}]: method 'assignment' expects every supply and demand to be 0 or 1, got {amounts[k]}"
            )
        from swarm_alloc.tp.assignment import solve_assignment

        matching, total, source = solve_assignment(problem)
        return _plan(problem, matching, total, None, None, "assignment", source)
    raise InvalidProblemError(f"method: expected an exact method, got {method!r}")


def _solve_network_simplex(
    problem: BalancedProblem, alpha_init: Floats | None, beta_init: Floats | None
) -> TransportPlan:
    from swarm_alloc.tp.network_simplex import emd

    # a live problem (the common case: no zero amounts to filter) has a positive balanced total
    if problem.m == 0 or problem.n == 0 or not (problem.live or problem.supply.any()):
        return _empty_plan(problem)
    flows, total, potentials = emd(problem.cost, problem.supply, problem.demand, alpha_init, beta_init, problem.live)
    return _plan(problem, flows, total, None, None, source=potentials)


def _plan(
    problem: BalancedProblem,
    flows: Floats | NDArray[np.int64],
    total: float,
    alpha: Floats | None,
    beta: Floats | None,
    method: str = "network-simplex",
    source: Callable[[], tuple[Floats, Floats]] | None = None,
) -> TransportPlan:
    """Strip the dummy, cast the integral vertex flows, and turn minimization potentials into the plan's.

    The potentials are (alpha, beta) of the balanced minimization, or come from ``source`` on first access;
    either way they are converted to the caller's sense only when asked for.
    """
    m, n = problem.m, problem.n
    shift, maximize = problem.shift, problem.maximize
    total += shift * problem.total
    x = flows.astype(np.int64, copy=False)
    unserved = x[:m, n].copy() if problem.dummy_col else np.zeros(m, dtype=np.int64)
    unmet = x[m, :n].copy() if problem.dummy_row else np.zeros(n, dtype=np.int64)
    if problem.dummy_col or problem.dummy_row:
        x = np.ascontiguousarray(x[:m, :n])

    def potentials() -> tuple[Floats, Floats]:
        a, b = (alpha, beta) if source is None else source()
        assert a is not None and b is not None  # one of the two is always given
        return problem.caller_potentials(a, b)

    return TransportPlan(
        x, (-total if maximize else total) + 0.0, None, None, method, unserved, unmet, maximize, potentials=potentials
    )


def _empty_plan(problem: BalancedProblem) -> TransportPlan:
    """The plan of a problem with nothing to ship: every unit of the non-empty side goes to the dummy."""
    from swarm_alloc.tp.potentials import potentials_from_plan

    m, n = problem.m, problem.n
    flows = np.zeros(problem.cost.shape)
    if problem.dummy_col:
        flows[:m, n] = problem.supply[:m]
    if problem.dummy_row:
        flows[m, :n] = problem.demand[:n]
    total = float((problem.cost * flows).sum())
    alpha, beta = potentials_from_plan(problem.cost, flows)
    return _plan(problem, flows, total, alpha, beta, "empty")


def _warm_potentials(problem: BalancedProblem, plan: TransportPlan) -> tuple[Floats, Floats]:
    """Minimization potentials of ``problem``'s shape (dummy included) from a previous plan's."""
    m, n = problem.m, problem.n
    if plan.flows.shape != (m, n):
        raise InvalidProblemError(f"warm_start: expected a plan of shape {(m, n)}, got {plan.flows.shape}")
    sign = -1.0 if problem.maximize else 1.0
    alpha = sign * plan.row_potentials - problem.shift
    beta = sign * plan.col_potentials
    if problem.dummy_col:
        # the dummy column's feasible potential: min_i (cost_i,dummy − alpha_i)
        beta = np.append(beta, (problem.cost[:, n] - alpha).min(initial=0.0))
    if problem.dummy_row:
        alpha = np.append(alpha, (problem.cost[m, :] - beta).min(initial=0.0))
    return alpha, beta


class TransportSolver:
    """Re-solves one value matrix for changing supply and demand, warm-started from the previous solve.

    The adaptive loop re-plans after small changes of a and b: the network simplex then starts from the last
    potentials (≈0.5–0.7 × a cold solve at 300×300 and above).  The cost matrix is checked, shifted and laid
    out once per shape it needs (balanced, with a dummy column, with a dummy row); the potentials of the real
    rows and columns carry over between them.

    >>> solver = TransportSolver([[4.0, 1.0], [2.0, 3.0]])
    >>> solver.solve([2, 1], [1, 2]).objective
    8.0
    >>> solver.solve([2, 2], [1, 2]).unserved_supply.tolist()
    [1, 0]
    """

    def __init__(
        self,
        value: ArrayLike,
        *,
        maximize: bool = True,
        unserved_value: ArrayLike = 0.0,
        unmet_value: ArrayLike = 0.0,
    ) -> None:
        self._maximize = maximize
        self._unserved_value = unserved_value
        self._unmet_value = unmet_value
        self._alpha: Floats | None = None
        self._beta: Floats | None = None
        self._shift = 0.0
        self._m, self._n = -1, -1
        self.set_value(value)

    def set_value(self, value: ArrayLike) -> None:
        """Change the value matrix (same shape), keeping the potentials as the next solve's start.

        The adaptive loop re-estimates C between situations; the last potentials remain a good start.
        """
        c = check_value(value)
        m, n = c.shape
        if self._m >= 0 and (m, n) != (self._m, self._n):
            raise InvalidProblemError(f"value: expected shape {(self._m, self._n)}, got {(m, n)}")
        maximize = self._maximize
        # both dummies in one padded matrix so that one shift serves every layout; its corner is never used
        padded = np.zeros((m + 1, n + 1))
        padded[:m, :n] = c
        padded[:m, n] = check_dummy_value(self._unserved_value, "unserved_value", m)  # broadcasts a scalar
        padded[m, :n] = check_dummy_value(self._unmet_value, "unmet_value", n)
        padded[m, n] = padded[:m, :n].max(initial=0.0) if maximize else padded[:m, :n].min(initial=0.0)
        old_shift = self._shift
        self._padded, self._shift = to_nonnegative_cost(padded, maximize)
        if self._alpha is not None:
            # potentials live in shifted cost space: alpha + shift is invariant
            self._alpha = self._alpha + old_shift - self._shift
        self._layouts: dict[tuple[bool, bool], Floats] = {}
        self._m, self._n = m, n

    @property
    def shape(self) -> tuple[int, int]:
        """(m, n)."""
        return self._m, self._n

    def reset(self) -> None:
        """Forget the previous potentials: the next solve is cold."""
        self._alpha = None
        self._beta = None

    def _cost(self, dummy_row: bool, dummy_col: bool) -> Floats:
        """The C-contiguous cost matrix of one layout (cached)."""
        key = (dummy_row, dummy_col)
        cost = self._layouts.get(key)
        if cost is None:
            cost = np.ascontiguousarray(self._padded[: self._m + dummy_row, : self._n + dummy_col])
            self._layouts[key] = cost
        return cost

    def solve(self, supply: ArrayLike, demand: ArrayLike) -> TransportPlan:
        """Solve for ``supply`` (m,) and ``demand`` (n,), starting from the previous solve's potentials."""
        from swarm_alloc.tp.network_simplex import emd

        m, n = self._m, self._n
        a, total_a, a_positive = checked_amounts(supply, "supply", m)
        b, total_b, b_positive = checked_amounts(demand, "demand", n)
        excess = total_a - total_b
        dummy_row, dummy_col = excess < 0, excess > 0
        cost = self._cost(dummy_row, dummy_col)
        full_a = np.append(a, -excess) if dummy_row else a
        full_b = np.append(b, excess) if dummy_col else b
        live = a_positive and b_positive
        problem = BalancedProblem(
            cost,
            full_a,
            full_b,
            m,
            n,
            dummy_row,
            dummy_col,
            self._maximize,
            self._shift,
            live,
            False,
            max(total_a, total_b),
        )
        if m == 0 or n == 0 or total_a == 0 or total_b == 0:
            return _empty_plan(problem)
        alpha_init, beta_init = self._alpha, self._beta
        if alpha_init is not None and beta_init is not None:
            if dummy_col:
                beta_init = np.append(beta_init, (cost[:, n] - alpha_init).min())
            if dummy_row:
                alpha_init = np.append(alpha_init, (cost[m] - beta_init).min())
        flows, total, potentials = emd(cost, full_a, full_b, alpha_init, beta_init, live)
        alpha, beta = potentials()  # the next solve's warm start
        self._alpha, self._beta = alpha[:m], beta[:n]
        return _plan(problem, flows, total, alpha, beta, "network-simplex")
