"""The reduced LPP (eqs. 6–13): reduced matrix, constant, rebuilding, and the same optimum as the full TP."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_alloc import InvalidProblemError, solve_transport
from swarm_alloc.tp.reduced_lpp import (
    rebuild_plan,
    reduce_problem,
    reduced_matrix,
    solve_reduced_lpp,
    solve_via_reduced_lpp,
)


def balanced(rng: np.random.Generator, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    supply = rng.integers(1, 10, m).astype(float)
    demand = np.bincount(rng.integers(0, n, int(supply.sum())), minlength=n).astype(float)
    return supply, demand


def test_reduced_matrix_entries() -> None:
    c = np.arange(12.0).reshape(3, 4) ** 1.5
    ct = reduced_matrix(c)
    assert ct.shape == (2, 3)
    for i in range(1, 3):
        for j in range(1, 4):
            assert ct[i - 1, j - 1] == pytest.approx(c[0, 0] - c[i, 0] - c[0, j] + c[i, j])


def test_reduced_matrix_ignores_row_and_column_offsets() -> None:
    rng = np.random.default_rng(1)
    c = rng.normal(size=(4, 5))
    shifted = 3.0 * c + rng.normal(size=(4, 1)) + rng.normal(size=(1, 5))
    np.testing.assert_allclose(reduced_matrix(shifted), 3.0 * reduced_matrix(c), atol=1e-12)


def test_objective_is_constant_plus_reduced_part_for_any_feasible_plan() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        m, n = int(rng.integers(2, 7)), int(rng.integers(2, 7))
        c = rng.uniform(0, 10, (m, n))
        a, b = balanced(rng, m, n)
        x = solve_transport(rng.normal(size=(m, n)), a, b).flows  # some feasible vertex
        reduced = reduce_problem(c, a, b)
        assert (c * x).sum() == pytest.approx(reduced.constant + (reduced.c_tilde * x[1:, 1:]).sum())
        # the block satisfies (10)–(12) and rebuilds to the plan by (6)–(8)
        assert (reduced.a_ub @ x[1:, 1:].ravel() <= reduced.b_ub + 1e-9).all()
        np.testing.assert_array_equal(rebuild_plan(x[1:, 1:], a, b), x)


@pytest.mark.parametrize("seed", range(4))
def test_same_objective_as_the_full_tp_on_seeded_random_problems(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    for _ in range(25):
        m, n = int(rng.integers(1, 12)), int(rng.integers(1, 12))
        c = rng.uniform(-5, 10, (m, n))
        a = rng.integers(0, 10, m).astype(float)
        b = rng.integers(0, 10, n).astype(float) if rng.random() < 0.5 else balanced(rng, m, n)[1]
        if a.sum() == 0 and b.sum() == 0:
            a[0] = 1
        maximize = bool(rng.random() < 0.5)
        full = solve_transport(c, a, b, maximize=maximize)
        reduced = solve_via_reduced_lpp(c, a, b, maximize=maximize)
        assert reduced.objective == pytest.approx(full.objective, abs=1e-7)
        x = reduced.flows
        assert x.dtype == np.int64 and (x >= 0).all()
        np.testing.assert_array_equal(x.sum(axis=1) + reduced.unserved_supply, a)
        np.testing.assert_array_equal(x.sum(axis=0) + reduced.unmet_demand, b)
        assert (c * x).sum() == pytest.approx(full.objective, abs=1e-7)


def test_reduced_lpp_vertex_is_integral() -> None:
    rng = np.random.default_rng(5)
    c = rng.uniform(0, 10, (6, 7))
    a, b = balanced(rng, 6, 7)
    x_tilde = solve_reduced_lpp(reduce_problem(c, a, b))
    np.testing.assert_array_equal(x_tilde, np.rint(x_tilde))


def test_unbalanced_problem_is_rejected_by_reduce_problem() -> None:
    with pytest.raises(InvalidProblemError, match="balanced"):
        reduce_problem(np.ones((2, 2)), [1, 2], [1, 1])


def test_rebuild_rejects_a_wrong_block_shape() -> None:
    with pytest.raises(InvalidProblemError, match=r"x_tilde: expected shape \(1, 2\)"):
        rebuild_plan(np.zeros((2, 2)), [1, 1], [1, 0, 1])


def test_empty_problem_is_rejected() -> None:
    with pytest.raises(InvalidProblemError, match="at least one row and column"):
        solve_via_reduced_lpp(np.zeros((0, 0)), [], [])


def test_docstring_examples_of_the_solver_modules_hold() -> None:
    import doctest

    import swarm_alloc.tp.reduced_lpp
    import swarm_alloc.tp.solver

    for module in (swarm_alloc.tp.solver, swarm_alloc.tp.reduced_lpp):
        result = doctest.testmod(module, raise_on_error=False, verbose=False)
        assert result.attempted > 0 and result.failed == 0, module.__name__
