"""The batched certificates (PlanCertificate.many) and the pair-wise screening give the answers of the plain ones."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import CertificateStack, PlanCertificate, reduced_batch

FIELDS = ("group", "equality", "component", "parent", "parent_cell", "depth")


def mixed_plans(rng: np.random.Generator, m: int, n: int, count: int) -> list[np.ndarray]:
    """Solver vertices with idle rows and columns, sparse random supports (cycles, many components), zero plans."""
    plans = []
    for k in range(count):
        if k % 3 == 0:
            a = rng.integers(0, 4, m)
            b = np.where(rng.uniform(size=n) < 0.6, rng.integers(1, 4, n), 0)
            plans.append(np.asarray(solve_transport(rng.uniform(0, 10, (m, n)), a, b).flows))
        elif k % 3 == 1:
            plans.append(rng.integers(0, 3, (m, n)) * (rng.uniform(size=(m, n)) < 0.4))
        else:
            plans.append(np.zeros((m, n), dtype=np.int64) if k % 9 == 2 else rng.integers(1, 3, (m, n)))
    return plans


def test_many_builds_the_certificates_of_one_by_one_field_for_field() -> None:
    rng = np.random.default_rng(14)
    checked = 0
    for _ in range(60):
        m, n = int(rng.integers(2, 7)), int(rng.integers(2, 10))
        plans = mixed_plans(rng, m, n, int(rng.integers(1, 10)))
        for x, got in zip(plans, PlanCertificate.many(plans), strict=True):
            want = PlanCertificate.of(x)
            assert got.shape == want.shape and got.components == want.components
            for name in FIELDS:
                assert np.array_equal(getattr(got, name), getattr(want, name)), (name, x.tolist())
            checked += 1
    assert checked > 200


def test_many_rejects_what_of_rejects() -> None:
    assert PlanCertificate.many([]) == []
    with pytest.raises(InvalidProblemError):
        PlanCertificate.many([np.array([[1, -1], [0, 1]]), np.ones((2, 2))])
    with pytest.raises(InvalidProblemError):
        PlanCertificate.many([np.ones((2, 3)), np.ones((3, 3))])
    with pytest.raises(InvalidProblemError):
        PlanCertificate.many([np.ones((1, 3)), np.ones((1, 3))])


def test_a_stack_of_arrays_answers_as_a_stack_of_one_by_one_certificates() -> None:
    rng = np.random.default_rng(15)
    m, n = 4, 8
    plans = mixed_plans(rng, m, n, 24)
    directions = reduced_batch(rng.uniform(0, 10, (300, m, n)))
    taus = [0.0, 0.05]
    from_arrays = CertificateStack(plans).optimal_levels(directions, taus)
    from_certificates = CertificateStack([PlanCertificate.of(x) for x in plans]).optimal_levels(directions, taus)
    assert np.array_equal(from_arrays, from_certificates)


@pytest.mark.parametrize("screen_rows", [0, 1, 12, 1000])
def test_pairs_screened_in_later_chunks_get_the_answer_of_every_row_computed(
    monkeypatch: pytest.MonkeyPatch, screen_rows: int
) -> None:
    rng = np.random.default_rng(16)
    m, n = 4, 7
    plans = mixed_plans(rng, m, n, 30)
    # directions near the solver plans' values: each of them is optimal for some, the others for few or none
    values = rng.uniform(0, 10, (40, m, n))
    near = np.concatenate([values, *(v + rng.normal(0, 0.4, (6, m, n)) for v in values[:20])])
    directions = reduced_batch(near)
    taus = [0.0, 0.02, 0.1]
    monkeypatch.setattr("swarm_alloc.tp.optimality.PROBE_DIRECTIONS", 10**9)  # one chunk: every row computed
    whole = CertificateStack(plans).optimal_levels(directions, taus)
    monkeypatch.setattr("swarm_alloc.tp.optimality.PROBE_DIRECTIONS", 4)
    monkeypatch.setattr("swarm_alloc.tp.optimality.CHUNK_ELEMENTS", 3000)  # many later chunks
    monkeypatch.setattr("swarm_alloc.tp.optimality.SCREEN_ROWS", screen_rows)
    screened = CertificateStack(plans).optimal_levels(directions, taus)
    assert np.array_equal(whole, screened)
    assert whole[0].any() and not whole[0].all()
    assert whole[0].sum() < whole[2].sum()
    # and the answer is the solver's: optimal iff no plan with the same sums is worth more
    for s, x in enumerate(plans[:9]):
        for k, v in enumerate(near[::7]):
            best = solve_transport(v, x.sum(axis=1), x.sum(axis=0)).objective if x.sum() else 0.0
            assert whole[0, s, 7 * k] == ((v * x).sum() >= best - 1e-7), (s, k)
