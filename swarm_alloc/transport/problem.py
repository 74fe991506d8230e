"""Checking a transportation problem's arguments and closing it into a balanced minimization."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError

#: totals above this cannot be carried exactly by float64 flows
MAX_TOTAL = 2**52

Floats = NDArray[np.float64]


def check_value(value: ArrayLike, name: str = "value") -> Floats:
    """``value`` as a finite float64 (m, n) array, or :class:`InvalidProblemError`."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidProblemError(f"{name}: expected a 2-D array of real numbers ({error})") from None
    if array.ndim != 2:
        raise InvalidProblemError(f"{name}: expected a 2-D array, got shape {array.shape}")
    if not np.isfinite(array).all():
        i, j = np.argwhere(~np.isfinite(array))[0]
        raise InvalidProblemError(f"{name}[{i}, {j}]: expected a finite number, got {array[i, j]}")
    return array


def check_amounts(amounts: ArrayLike, name: str, length: int | None) -> Floats:
    """``amounts`` (supply or demand) as a float64 vector of non-negative integers, or InvalidProblemError."""
    try:
        array = np.asarray(amounts, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidProblemError(f"{name}: expected a 1-D array of non-negative integers ({error})") from None
    if array.ndim != 1:
        raise InvalidProblemError(f"{name}: expected a 1-D array, got shape {array.shape}")
    if length is not None and array.shape[0] != length:
        raise InvalidProblemError(f"{name}: expected length {length} to match value's shape, got {array.shape[0]}")
    bad = ~(np.isfinite(array) & (array >= 0))
    if bad.any():
        k = int(np.argmax(bad))
        raise InvalidProblemError(f"{name}[{k}]: expected a non-negative integer, got {array[k]}")
    fractional = array != np.floor(array)
    if fractional.any():
        k = int(np.argmax(fractional))
        raise InvalidProblemError(f"{name}[{k}]: expected an integer, got {array[k]}")
    if array.sum() > MAX_TOTAL:
        raise InvalidProblemError(f"{name}: expected a total of at most 2**52 units, got {array.sum():.6g}")
    return array


def check_dummy_value(dummy: ArrayLike, name: str, length: int) -> Floats:
    """A scalar or (length,) dummy value as a finite float64 (length,) vector."""
    if isinstance(dummy, float | int) and math.isfinite(dummy):
        return np.full(length, float(dummy))
    try:
        array = np.asarray(dummy, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidProblemError(f"{name}: expected a number or a 1-D array of numbers ({error})") from None
    if array.ndim == 0:
        array = np.full(length, float(array))
    elif array.shape != (length,):
        raise InvalidProblemError(f"{name}: expected a number or shape ({length},), got shape {array.shape}")
    if not np.isfinite(array).all():
        k = int(np.argmax(~np.isfinite(array)))
        raise InvalidProblemError(f"{name}[{k}]: expected a finite number, got {array[k]}")
    return array


@dataclass(frozen=True, eq=False)
class BalancedProblem:
    """A balanced minimization ``min Σ (cost + shift)·x, x 1 = supply, xᵀ 1 = demand, x ≥ 0`` holding the real problem.

    ``cost`` is C-contiguous (m + dummy_row, n + dummy_col) and non-negative: the negated values for a
    maximization (the values for a minimization) minus their minimum ``shift``, with the dummy's in its last
    row (unmet demand) or column (unserved supply).  The shift changes no plan (every unit crosses one cell);
    it is there because POT's network simplex reports some problems with negative costs infeasible.
    """

    cost: Floats
    supply: Floats
    demand: Floats
    m: int
    n: int
    dummy_row: bool
    dummy_col: bool
    maximize: bool
    shift: float


def balance(
    value: Floats, supply: Floats, demand: Floats, maximize: bool, unserved_value: ArrayLike, unmet_value: ArrayLike
) -> BalancedProblem:
    """Close an unbalanced problem with a dummy column (excess supply) or row (excess demand)."""
    m, n = value.shape
    excess = float(supply.sum() - demand.sum())
    if excess > 0:
        dummy = check_dummy_value(unserved_value, "unserved_value", m)
        check_dummy_value(unmet_value, "unmet_value", n)
        cost = np.empty((m, n + 1))
        cost[:, :n] = value
        cost[:, n] = dummy
        supply_out, demand_out = supply, np.append(demand, excess)
    elif excess < 0:
        check_dummy_value(unserved_value, "unserved_value", m)
        dummy = check_dummy_value(unmet_value, "unmet_value", n)
        cost = np.empty((m + 1, n))
        cost[:m] = value
        cost[m] = dummy
        supply_out, demand_out = np.append(supply, -excess), demand
    else:
        check_dummy_value(unserved_value, "unserved_value", m)
        check_dummy_value(unmet_value, "unmet_value", n)
        cost = np.array(value, dtype=np.float64, order="C")
        supply_out, demand_out = supply, demand
    cost, shift = to_nonnegative_cost(cost, maximize)
    return BalancedProblem(cost, supply_out, demand_out, m, n, excess < 0, excess > 0, maximize, shift)


def to_nonnegative_cost(value: Floats, maximize: bool) -> tuple[Floats, float]:
    """In place: ``value`` → (cost ≥ 0, shift) with the minimization cost −value (or value) = cost + shift."""
    if value.size == 0:
        return value, 0.0
    if maximize:
        top = float(value.max())
        np.subtract(top, value, out=value)
        return value, -top
    low = float(value.min())
    value -= low
    return value, low
