"""The reduced vector, eq. (14)'s normals, and the batched optimality certificate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from swarm_alloc.errors import InvalidProblemError
from swarm_alloc.learning.protocol import situation
from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import (
    CertificateStack,
    PlanCertificate,
    angle_between,
    is_optimal,
    matrix_from_reduced,
    plan_normals,
    reduced_batch,
    reduced_vector,
)

R2 = 1 / np.sqrt(2)


@pytest.mark.parametrize(
    ("plan", "normals"),
    [
        # zero cells (0,1) → column 0 (+1), (0,2) → column 1 (+1), (1,0) → row 0 (+1/√2)
        ([[2, 0, 0], [0, 1, 1]], [[1, 0], [0, 1], [R2, R2]]),
        # (0,0) → all −1/√2, (1,1) → −1 at (0,0), (1,2) → −1 at (0,1)
        ([[0, 1, 1], [2, 0, 0]], [[-R2, -R2], [-1, 0], [0, -1]]),
        # (0,2) → column 1, (1,1) → −1 at (0,0)
        ([[1, 1, 0], [1, 0, 1]], [[0, 1], [-1, 0]]),
    ],
)
def test_plan_normals_of_hand_worked_2x3_plans(plan: list[list[int]], normals: list[list[float]]) -> None:
    assert np.allclose(plan_normals(np.array(plan)), normals)


def test_reduced_vector_is_eq_9() -> None:
    c = np.array([[1.0, 2.0, 4.0], [3.0, 7.0, 5.0]])
    # c̃_ij = c_11 − c_i1 − c_1j + c_ij
    assert np.allclose(reduced_vector(c), [1 - 3 - 2 + 7, 1 - 3 - 4 + 5])
    assert np.allclose(reduced_batch(c[None])[0], reduced_vector(c))


def test_matrix_from_reduced_keeps_the_base_row_column_and_scale() -> None:
    rng = np.random.default_rng(3)
    base = rng.uniform(0, 10, (3, 4))
    direction = rng.normal(size=6)
    c = matrix_from_reduced(direction, 3, 4, base)
    assert np.allclose(c[0], base[0]) and np.allclose(c[:, 0], base[:, 0])
    assert angle_between(reduced_vector(c), direction) < 1e-6
    assert np.isclose(np.linalg.norm(reduced_vector(c)), np.linalg.norm(reduced_vector(base)))


def test_optimal_reduced_vector_lies_in_the_cone_of_the_plans_normals() -> None:
    rng = np.random.default_rng(11)
    for m, n in [(2, 3), (3, 4), (4, 5)]:
        for _ in range(20):
            c = rng.uniform(0, 10, (m, n))
            a, b = situation(rng, m, n)
            x = solve_transport(c, a, b).flows
            _, residual = nnls(plan_normals(x).T, reduced_vector(c))
            assert residual < 1e-8 * np.linalg.norm(reduced_vector(c))


def test_certificate_agrees_with_solving_on_seeded_problems() -> None:
    rng = np.random.default_rng(5)
    for m, n in [(2, 3), (3, 4), (5, 10)]:
        for _ in range(12):
            a, b = situation(rng, m, n)
            plan = solve_transport(rng.uniform(0, 10, (m, n)), a, b).flows
            values = rng.uniform(0, 10, (30, m, n))
            near = rng.uniform(0, 10, (m, n))
            plan_near = solve_transport(near, a, b).flows
            values[15:] = near + rng.normal(0, 0.3, (15, m, n))
            stack = CertificateStack([plan, plan_near])
            got = stack.optimal(reduced_batch(values))
            for k, v in enumerate(values):
                best = solve_transport(v, a, b).objective
                for s, x in enumerate((plan, plan_near)):
                    assert got[s, k] == ((v * x).sum() >= best - 1e-7), (m, n, k, s)


def test_degenerate_plan_needs_the_shift_graph() -> None:
    # a = b = (1, 1, 1): identity is a degenerate vertex (3 positive cells of 5); optimal iff no better permutation
    x = np.eye(3, dtype=int)
    cert = PlanCertificate.of(x)
    assert cert.components == 3
    assert is_optimal(x, np.eye(3) * 5 + 1)
    # a 3-cycle beats the identity: only a cycle through all three components shows it
    cyc = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 2.0], [2.0, 0.0, 1.0]])
    assert not is_optimal(x, cyc)
    assert solve_transport(cyc, [1, 1, 1], [1, 1, 1]).objective > np.trace(cyc)


def test_invariant_under_potentials_and_scaling() -> None:
    rng = np.random.default_rng(2)
    c = rng.uniform(0, 10, (3, 4))
    a, b = situation(rng, 3, 4)
    x = solve_transport(c, a, b).flows
    shifted = 3.0 * c + rng.normal(size=(3, 1)) + rng.normal(size=(1, 4))
    assert is_optimal(x, c) and is_optimal(x, shifted)


def test_rejects_malformed_plans() -> None:
    with pytest.raises(InvalidProblemError):
        PlanCertificate.of(np.array([[1, -1], [0, 1]]))
    with pytest.raises(InvalidProblemError):
        CertificateStack([np.ones((2, 3)), np.ones((3, 3))])


def zero_heavy_plans(rng: np.random.Generator, m: int, n: int, count: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Optimal plans of seeded problems with idle rows and columns (a swarm's idle drones), and the values."""
    plans, values = [], []
    for _ in range(count):
        a = rng.integers(0, 4, m)
        b = np.where(rng.uniform(size=n) < 0.5, rng.integers(1, 4, n), 0)
        c = rng.uniform(0, 10, (m, n))
        plans.append(solve_transport(c, a, b).flows)
        values.append(c)
    return plans, np.array(values)


def test_idle_rows_and_columns_are_left_out_and_the_answer_is_the_solvers() -> None:
    rng = np.random.default_rng(21)
    m, n = 3, 9
    plans, values = zero_heavy_plans(rng, m, n, 8)
    # directions near each plan's own values, so that every plan is optimal for some of them
    near = np.concatenate([v + rng.normal(0, 0.4, (10, m, n)) for v in values])
    got = CertificateStack(plans).optimal(reduced_batch(near))
    for s, x in enumerate(plans):
        for k, v in enumerate(near):
            best = solve_transport(v, x.sum(axis=1), x.sum(axis=0)).objective
            assert got[s, k] == ((v * x).sum() >= best - 1e-7), (s, k)
    assert got.any() and not got.all()
    assert CertificateStack(plans).rows < sum(int((x.sum(axis=1) > 0).sum()) * n for x in plans)


def test_screening_later_chunks_changes_no_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(4)
    plans, values = zero_heavy_plans(rng, 4, 7, 12)
    near = reduced_batch(np.concatenate([v + rng.normal(0, 0.5, (20, 4, 7)) for v in values]))
    taus = [0.0, 0.02, 0.1]
    whole = CertificateStack(plans).optimal_levels(near, taus)
    monkeypatch.setattr("swarm_alloc.tp.optimality.CHUNK_ELEMENTS", 1)  # one direction per chunk
    chunked = CertificateStack(plans).optimal_levels(near, taus)
    assert np.array_equal(whole, chunked)
    for level, tau in enumerate(taus):
        assert np.array_equal(whole[level], CertificateStack(plans).optimal(near, tau))
    assert whole[0].sum() < whole[2].sum()  # a wider band accepts more


def test_reduced_costs_map_directions_to_the_certificates_reduced_costs() -> None:
    rng = np.random.default_rng(8)
    cert = None
    while cert is None or cert.components != 1:  # a vertex with a spanning-tree support: no shifts to find
        c = rng.uniform(0, 10, (3, 4))
        x = solve_transport(c, *situation(rng, 3, 4)).flows
        cert = PlanCertificate.of(x)
    r = cert.reduced_costs @ reduced_vector(c)
    assert r.shape == (12,) and np.all(r <= 1e-9)
    assert np.allclose(r[(x > 0).ravel()], 0.0)
