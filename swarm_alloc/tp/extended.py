"""The extended problem of a field's unbalanced situation: a dummy row 0 (idle capacity) and column 0 (unserved
work), both worth 0 (:mod:`swarm_alloc.planning.whole_decision` says why the station learns on it)::

    a⁺ = (Σb, a_1 … a_m)      b⁺ = (Σa, b_1 … b_n)      C⁺ = [[0, 0ᵀ], [0, C]]     (m + 1) × (n + 1)
    x⁺_0j = b_j − Σ_i x_ij (idle)    x⁺_i0 = a_i − Σ_j x_ij (unserved)    x⁺_00 = Σ x_ij
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp.arrays import Floats, Ints, SupplyDemand
from swarm_alloc.tp.solver import plan_flows, plan_flows_many


def extend_matrix(value: ArrayLike) -> Floats:
    """C⁺ (m + 1, n + 1): C with a dummy row 0 and column 0 worth 0."""
    c = np.asarray(value, dtype=np.float64)
    out = np.zeros((c.shape[0] + 1, c.shape[1] + 1))
    out[1:, 1:] = c
    return out


def strip_matrix(value: ArrayLike) -> Floats:
    """C (m, n) from an extended representative: c_ij − c_i0 − c_0j + c_00 (equal to C⁺[1:, 1:] when the dummies
    are 0). Works on a stack (K, m + 1, n + 1) too."""
    c = np.asarray(value, dtype=np.float64)
    out: Floats = c[..., 1:, 1:] - c[..., 1:, :1] - c[..., :1, 1:] + c[..., :1, :1]
    return out


def extend_situation(supply: ArrayLike, demand: ArrayLike) -> SupplyDemand:
    """(a⁺ (m + 1,), b⁺ (n + 1,)) of the module docstring."""
    a = np.asarray(supply, dtype=np.int64).tolist()
    b = np.asarray(demand, dtype=np.int64).tolist()
    return np.array([sum(b), *a], dtype=np.int64), np.array([sum(a), *b], dtype=np.int64)


def extend_plan(plan: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> Ints:
    """X⁺ (m + 1, n + 1) of a plan X (m, n) for the field's {a, b} (rows ≤ a, columns ≤ b, else an error)."""
    x = np.asarray(plan, dtype=np.int64)
    a = np.asarray(supply, dtype=np.int64)
    b = np.asarray(demand, dtype=np.int64)
    unserved = a - x.sum(axis=1)
    idle = b - x.sum(axis=0)
    if (unserved < 0).any() or (idle < 0).any():
        raise InvalidProblemError("plan: expected row sums ≤ supply and column sums ≤ demand")
    out = np.zeros((x.shape[0] + 1, x.shape[1] + 1), dtype=np.int64)
    out[1:, 1:] = x
    out[1:, 0] = unserved
    out[0, 1:] = idle
    out[0, 0] = x.sum()
    return out


def whole_plan(value: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> Ints:
    """The best plan (m, n) for the field's {a, b} under C: the extended problem's optimum, stripped (row sums ≤ a,
    column sums ≤ b; a unit worth less than nothing is left undone). ``value`` must be finite (the learners' and
    the decision core's are): this is their inner loop, solved without the input checks."""
    a_ext, b_ext = extend_situation(supply, demand)
    flows = plan_flows(extend_matrix(value), a_ext, b_ext)
    out: Ints = np.ascontiguousarray(flows[1:, 1:])
    return out


def whole_plans(values: ArrayLike, supply: ArrayLike, demand: ArrayLike) -> Ints:
    """:func:`whole_plan` of each of ``values`` (K, m, n) on one situation: the plans (K, m, n)."""
    v = np.asarray(values, dtype=np.float64)
    a_ext, b_ext = extend_situation(supply, demand)
    extended = np.zeros((v.shape[0], v.shape[1] + 1, v.shape[2] + 1))
    extended[:, 1:, 1:] = v
    out: Ints = np.ascontiguousarray(plan_flows_many(extended, a_ext, b_ext)[:, 1:, 1:])
    return out
