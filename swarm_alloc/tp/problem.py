"""Checking a transportation problem's arguments and closing it into a balanced minimization.

The checks are on the hot path of small re-solves (a 3×4 solve takes ~3 µs in the C++ core), so the common
case of good input costs a few array reductions; the slow diagnostic path only runs to name a bad entry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError

#: totals above this cannot be carried exactly by float64 flows
MAX_TOTAL = 2**52
#: values (and dummy values) must lie in [−MAX_VALUE, MAX_VALUE]: beyond, HiGHS takes a cost spread of ~1e18 for
#: infinite, float64 no longer tells values 1 apart (2⁵³ ≈ 9e15), and near 1.7e308 the shift to costs ≥ 0 overflows
MAX_VALUE = 1e15

Floats = NDArray[np.float64]


def check_value(value: ArrayLike, name: str = "value") -> Floats:
    """``value`` as a finite float64 (m, n) array, or :class:`InvalidProblemError`."""
    return checked_value(value, name)[0]


def checked_value(value: ArrayLike, name: str = "value") -> tuple[Floats, float, float]:
    """``value`` as a finite float64 (m, n) array, with its minimum and maximum (0 when empty)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidProblemError(f"{name}: expected a 2-D array of real numbers ({error})") from None
    except OverflowError:
        raise _beyond_float64(value, name, f"a number in [-{MAX_VALUE:g}, {MAX_VALUE:g}]") from None
    if array.ndim == 1 and array.size == 0:
        array = array.reshape(0, 0)  # ``[]``: the empty problem
    if array.ndim != 2:
        raise InvalidProblemError(f"{name}: expected a 2-D array, got shape {array.shape}")
    if not array.size:
        return array, 0.0, 0.0
    low, high = float(array.min()), float(array.max())
    # max is NaN or +inf, min is −inf, exactly when some entry is not finite
    if not (math.isfinite(high) and math.isfinite(low)):
        i, j = np.argwhere(~np.isfinite(array))[0]
        raise InvalidProblemError(f"{name}[{i}, {j}]: expected a finite number, got {array[i, j]}")
    if high > MAX_VALUE or low < -MAX_VALUE:
        _out_of_range(array, name)
    return array, low, high


def _out_of_range(array: Floats, name: str) -> None:
    """Raise for the first entry of ``array`` outside [−MAX_VALUE, MAX_VALUE] (the slow path of a failed check)."""
    index = tuple(int(k) for k in np.argwhere(np.abs(array) > MAX_VALUE)[0]) if array.ndim else ()
    where = f"[{', '.join(map(str, index))}]" if index else ""
    raise InvalidProblemError(
        f"{name}{where}: expected a number in [-{MAX_VALUE:g}, {MAX_VALUE:g}], got {float(array[index]):g}"
    )


def checked_amounts(amounts: ArrayLike, name: str, length: int | None) -> tuple[Floats, float, bool]:
    """``amounts`` as a float64 vector of non-negative integers, with its total and whether all are positive."""
    return _amounts(amounts, name, length)[:3]


def _amounts(amounts: ArrayLike, name: str, length: int | None) -> tuple[Floats, float, bool, bool]:
    """:func:`checked_amounts` and whether every amount is 0 or 1; all ones (an assignment) is checked first."""
    try:
        array = np.asarray(amounts, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidProblemError(f"{name}: expected a 1-D array of non-negative integers ({error})") from None
    except OverflowError:
        raise _beyond_float64(amounts, name, "a non-negative integer (a total of at most 2**52 units)") from None
    if array.ndim != 1:
        raise InvalidProblemError(f"{name}: expected a 1-D array, got shape {array.shape}")
    if length is not None and array.shape[0] != length:
        raise InvalidProblemError(f"{name}: expected length {length} to match value's shape, got {array.shape[0]}")
    size = array.shape[0]
    items = array.tolist() if size <= 256 else []
    if size <= 256 and items.count(1.0) == size:  # all ones (an assignment): a list's count is the cheapest test
        return array, float(size), True, True
    if size <= 64:
        if not all(x >= 0.0 and x.is_integer() for x in items):  # NaN and inf fail both
            _name_bad_amount(array, name)
        total = float(sum(items))
        positive = 0.0 not in items
        unit = total <= size and max(items, default=0.0) <= 1.0
    else:
        low, high = np.minimum.reduce(array), np.maximum.reduce(array)
        if low == high == 1.0:  # all ones
            return array, float(size), True, True
        if not (low >= 0.0 and (np.floor(array) == array).all()):
            _name_bad_amount(array, name)
        total = float(array.sum())
        positive = bool(low > 0.0)
        unit = bool(high <= 1.0)
    if total > MAX_TOTAL:
        raise InvalidProblemError(f"{name}: expected a total of at most 2**52 units, got {total:.6g}")
    return array, total, positive, unit


def _beyond_float64(given: object, name: str, expected: str) -> InvalidProblemError:
    """The error for an entry too large for float64 (``np.asarray`` raised OverflowError: a Python int ≥ 2¹⁰²⁴),
    naming its index."""
    index = _overflowing_index(given)
    if index is None:
        return InvalidProblemError(f"{name}: expected {expected}, got a number beyond float64")
    entry: object = given
    for k in index:
        entry = entry.tolist() if isinstance(entry, np.ndarray) else entry
        entry = entry[k]  # type: ignore[index]
    if isinstance(entry, int):
        sign = "-" if entry < 0 else ""
        got = f"an integer of about {sign}10**{round(math.log10(abs(entry)))}"
    else:
        got = f"{type(entry).__name__} {str(entry)[:40]}"
    where = f"[{', '.join(map(str, index))}]" if index else ""
    return InvalidProblemError(f"{name}{where}: expected {expected}, got {got} (beyond float64)")


def _overflowing_index(given: object) -> tuple[int, ...] | None:
    """The index of the first entry of a (nested) sequence whose float() overflows; () for a scalar; None if none."""
    if isinstance(given, np.ndarray):
        given = given.tolist()
    if isinstance(given, list | tuple):
        for k, item in enumerate(given):
            inner = _overflowing_index(item)
            if inner is not None:
                return (k, *inner)
        return None
    try:
        float(given)  # type: ignore[arg-type]
    except OverflowError:
        return ()
    except (TypeError, ValueError):
        return None
    return None


def _name_bad_amount(array: Floats, name: str) -> None:
    bad = ~(np.isfinite(array) & (array >= 0))
    if bad.any():
        k = int(np.argmax(bad))
        raise InvalidProblemError(f"{name}[{k}]: expected a non-negative integer, got {array[k]}")
    k = int(np.argmax(array != np.floor(array)))
    raise InvalidProblemError(f"{name}[{k}]: expected an integer, got {array[k]}")


def check_dummy_value(dummy: ArrayLike, name: str, length: int) -> Floats | float:
    """A dummy value: a finite number (returned as a float) or a finite (length,) float64 vector."""
    if isinstance(dummy, float | int) and -MAX_VALUE <= dummy <= MAX_VALUE:
        return float(dummy)
    try:
        array = np.asarray(dummy, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidProblemError(f"{name}: expected a number or a 1-D array of numbers ({error})") from None
    except OverflowError:
        raise _beyond_float64(dummy, name, f"a number in [-{MAX_VALUE:g}, {MAX_VALUE:g}]") from None
    if array.ndim == 0:
        if not math.isfinite(float(array)):
            raise InvalidProblemError(f"{name}: expected a finite number, got {float(array)}")
        if abs(float(array)) > MAX_VALUE:
            _out_of_range(array, name)
        return float(array)
    if array.shape != (length,):
        raise InvalidProblemError(f"{name}: expected a number or shape ({length},), got shape {array.shape}")
    if not np.isfinite(array).all():
        k = int(np.argmax(~np.isfinite(array)))
        raise InvalidProblemError(f"{name}[{k}]: expected a finite number, got {array[k]}")
    if (np.abs(array) > MAX_VALUE).any():
        _out_of_range(array, name)
    return array


@dataclass(eq=False, slots=True)
class BalancedProblem:
    """A balanced minimization ``min Σ (cost + shift)·x, x 1 = supply, xᵀ 1 = demand, x ≥ 0`` holding the real problem.

    ``cost`` is C-contiguous (m + dummy_row, n + dummy_col) and non-negative: the negated values for a
    maximization (the values for a minimization) minus their minimum ``shift``, with the dummy's in its last
    row (unmet demand) or column (unserved supply).  The shift changes no plan (every unit crosses one cell);
    it is there because POT's network simplex reports some problems with negative costs infeasible.
    ``live`` is whether every supply and demand is positive (the network simplex needs no filtering);
    ``unit`` whether every real supply and demand is 0 or 1 (an assignment); ``total`` the balanced total.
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
    live: bool
    unit: bool = False
    total: float = 0.0

    def caller_potentials(self, alpha: Floats, beta: Floats) -> tuple[Floats, Floats]:
        """The caller's (u (m,), v (n,)) from this minimization's (alpha (m',), beta (n',)): the dummy's dropped,
        the shift added back, and negated for a maximization."""
        m, n = self.m, self.n
        if self.maximize:
            return np.subtract(-self.shift, alpha[:m]), np.negative(beta[:n])
        return np.add(alpha[:m], self.shift), beta[:n].copy()


def balance(
    value: ArrayLike,
    supply: ArrayLike,
    demand: ArrayLike,
    maximize: bool = True,
    unserved_value: ArrayLike = 0.0,
    unmet_value: ArrayLike = 0.0,
) -> BalancedProblem:
    """Check a problem and close it with a dummy column (excess supply) or row (excess demand)."""
    c, low, high = checked_value(value)
    m, n = c.shape
    a, total_supply, a_positive, a_unit = _amounts(supply, "supply", m)
    b, total_demand, b_positive, b_unit = _amounts(demand, "demand", n)
    unserved = check_dummy_value(unserved_value, "unserved_value", m)
    unmet = check_dummy_value(unmet_value, "unmet_value", n)
    excess = total_supply - total_demand
    small = a_unit and b_unit
    if excess == 0:
        if maximize:
            cost, shift = np.subtract(high, c), -high
        else:
            cost, shift = np.subtract(c, low), low
        return BalancedProblem(
            cost, a, b, m, n, False, False, maximize, shift, a_positive and b_positive, small, total_supply
        )
    closed, a_out, b_out = close_with_dummy(c, a, b, excess, unserved, unmet)
    cost, shift = to_nonnegative_cost(closed, maximize)
    total = total_supply if excess > 0 else total_demand
    return BalancedProblem(
        cost, a_out, b_out, m, n, excess < 0, excess > 0, maximize, shift, a_positive and b_positive, small, total
    )


def close_with_dummy(
    c: Floats, a: Floats, b: Floats, excess: float, unserved: Floats | float, unmet: Floats | float
) -> tuple[Floats, Floats, Floats]:
    """(value, supply, demand) of an unbalanced problem closed — a new array — by a dummy column worth
    ``unserved`` that takes ``excess`` > 0 units of supply, or a dummy row worth ``unmet`` that gives −``excess``
    units of demand."""
    m, n = c.shape
    if excess > 0:
        closed = np.empty((m, n + 1))
        closed[:, :n] = c
        closed[:, n] = unserved
        return closed, a, np.append(b, excess)
    closed = np.empty((m + 1, n))
    closed[:m] = c
    closed[m] = unmet
    return closed, np.append(a, -excess), b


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
