"""The estimator protocol of the inverse TP, and helpers every estimator shares."""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_alloc.errors import InvalidProblemError

Floats = NDArray[np.float64]
Ints = NDArray[np.int64]
Situation = tuple[ArrayLike, ArrayLike]


@runtime_checkable
class Estimator(Protocol):
    """An inverse-TP learner of the operator's game matrix C (m task classes × n drones).

    C is identifiable only as the direction of its reduced vector c̃ (DESIGN §2): :meth:`matrix` returns one
    representative, :meth:`direction` the unit reduced vector.
    """

    name: str
    m: int
    n: int

    def observe(self, supply: ArrayLike, demand: ArrayLike, plan: ArrayLike, good: bool) -> None:
        """Take one rating of one shown plan: ``supply`` (m,), ``demand`` (n,), ``plan`` (m, n) integer flows."""
        ...

    def observe_comparison(self, supply: ArrayLike, demand: ArrayLike, preferred: ArrayLike, other: ArrayLike) -> None:
        """For one situation the operator prefers plan ``preferred`` to ``other`` (both (m, n), feasible for it)."""
        ...

    def observe_correction(self, supply: ArrayLike, demand: ArrayLike, shown: ArrayLike, corrected: ArrayLike) -> None:
        """The operator rejected ``shown`` and gave ``corrected``, their own plan (both (m, n), feasible)."""
        ...

    def choose_comparison(self, candidates: Sequence[Situation]) -> tuple[int, Ints, Ints]:
        """Which candidate situation to ask about, and the two feasible (m, n) plans to compare for it."""
        ...

    def matrix(self) -> Floats:
        """The current estimate of C, (m, n) (any representative)."""
        ...

    def direction(self) -> Floats:
        """The current estimate as a unit reduced vector, ((m − 1)(n − 1),)."""
        ...

    def sample_matrices(self, count: int) -> Floats:
        """(count, m, n) draws of C from the posterior (an estimator without one repeats its estimate);
        deterministic from the estimator's own rng, which is part of its state."""
        ...

    def choose(self, candidates: Sequence[Situation]) -> tuple[int, Ints]:
        """Experiment mode: which candidate situation to show, and an (m, n) plan feasible for it to show."""
        ...

    def state(self) -> dict[str, Any]:
        """Everything the estimator knows, JSON-serializable; :func:`~swarm_alloc.learning.estimators.restore`
        inverts it."""
        ...


def check_situation(m: int, n: int, supply: ArrayLike, demand: ArrayLike) -> tuple[Ints, Ints]:
    """Supply (m,) and demand (n,) as int64, checked."""
    a = np.asarray(supply)
    b = np.asarray(demand)
    if a.shape != (m,):
        raise InvalidProblemError(f"supply: expected shape ({m},), got {a.shape}")
    if b.shape != (n,):
        raise InvalidProblemError(f"demand: expected shape ({n},), got {b.shape}")
    for name, v in (("supply", a), ("demand", b)):
        if not np.all(np.isfinite(v)) or (v < 0).any() or not np.array_equal(v, np.rint(v)):
            k = int(np.argmax(~np.isfinite(v) | (v < 0) | (v != np.rint(v))))
            raise InvalidProblemError(f"{name}[{k}]: expected a non-negative integer, got {v[k]!r}")
    return a.astype(np.int64), b.astype(np.int64)


def check_plan(m: int, n: int, plan: ArrayLike) -> Ints:
    """An (m, n) plan as int64, checked for shape and non-negative integral flows."""
    x = np.asarray(plan)
    if x.shape != (m, n):
        raise InvalidProblemError(f"plan: expected shape ({m}, {n}), got {x.shape}")
    if not np.all(np.isfinite(x)) or (x < 0).any() or not np.array_equal(x, np.rint(x)):
        raise InvalidProblemError("plan: expected non-negative integer flows")
    return x.astype(np.int64)


def check_candidates(m: int, n: int, candidates: Sequence[Situation]) -> list[tuple[Ints, Ints]]:
    """Candidate situations, checked; at least one."""
    if len(candidates) == 0:
        raise InvalidProblemError("candidates: expected at least one (supply, demand) pair")
    return [check_situation(m, n, a, b) for a, b in candidates]


def dtp_plan(value: Floats, supply: Ints, demand: Ints) -> Ints:
    """The DTP plan (m, n) of a finite ``value`` for one checked situation (the shared solver, without its input
    checks: the learners' inner loop)."""
    from swarm_alloc.tp.solver import plan_flows

    return plan_flows(value, supply, demand)


def dtp_plans(values: Floats, supply: Ints, demand: Ints) -> Ints:
    """:func:`dtp_plan` of each of ``values`` (K, m, n) on one checked situation: the plans (K, m, n)."""
    from swarm_alloc.tp.solver import plan_flows_many

    return plan_flows_many(np.asarray(values, dtype=np.float64), supply, demand)


def distinct_plans(values: Floats | Sequence[Floats], situations: Sequence[tuple[Ints, Ints]]) -> list[list[Ints]]:
    """Per checked situation, the distinct DTP plans of ``values`` ((K, m, n), or K matrices (m, n)), in the order
    first made."""
    out: list[list[Ints]] = []
    stack = np.asarray(values, dtype=np.float64)
    for a, b in situations:
        distinct: dict[bytes, Ints] = {}
        for x in dtp_plans(stack, a, b):
            distinct.setdefault(x.tobytes(), x)
        out.append(list(distinct.values()))
    return out


def cusum_step(level: float, p_fresh: float, p_post: float) -> float:
    """A change detector's CUSUM after one answer: ``level`` + log(p_fresh / p_post), floored at 0 (both
    probabilities of the answer, a fresh start's and the posterior's, taken as at least 1e-300)."""
    return max(0.0, level + math.log(max(p_fresh, 1e-300)) - math.log(max(p_post, 1e-300)))


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """A JSON-serializable copy of a Generator's bit-generator state."""
    return dict(rng.bit_generator.state)


def rng_from_state(state: dict[str, Any]) -> np.random.Generator:
    """The Generator :func:`rng_state` described, in exactly that state."""
    bit = getattr(np.random, state["bit_generator"])()
    bit.state = state
    return np.random.Generator(bit)


def pack_array(array: ArrayLike) -> dict[str, Any]:
    """A float64 array as JSON: ``{"float64": shape, "base64": its little-endian bytes}`` (exact, and far smaller
    and faster to write than a list of floats)."""
    a = np.ascontiguousarray(array, dtype="<f8")
    return {"float64": list(a.shape), "base64": base64.b64encode(a.tobytes()).decode("ascii")}


def unpack_array(value: Any) -> Floats:
    """The float64 array :func:`pack_array` packed (a plain nested list is read as well)."""
    if isinstance(value, dict):
        raw = np.frombuffer(base64.b64decode(value["base64"]), dtype="<f8")
        out: Floats = raw.reshape([int(k) for k in value["float64"]]).astype(np.float64)
        return out
    return np.array(value, dtype=np.float64)
