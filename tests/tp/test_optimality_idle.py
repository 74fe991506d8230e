"""Zero rows and columns (an empty class, an idle drone, the extended problem's dummies) constrain nothing."""

from __future__ import annotations

import numpy as np

from swarm_alloc.tp import solve_transport
from swarm_alloc.tp.optimality import CertificateStack, PlanCertificate, reduced_batch


def _vertex(rng: np.random.Generator, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return solve_transport(rng.uniform(0.0, 10.0, size=(a.size, b.size)), a, b).flows


def test_plans_with_zero_rows_and_columns_are_judged_as_their_live_part() -> None:
    rng = np.random.default_rng(9)
    for _ in range(40):
        m, n = 5, 7
        a = rng.integers(0, 4, size=m)
        b = np.zeros(n, dtype=np.int64)
        a[rng.integers(m)] = 0
        total = int(a.sum())
        if total == 0:
            continue
        live = np.sort(rng.choice(n, 4, replace=False))
        b[live] = np.bincount(rng.choice(4, total), minlength=4)
        x = _vertex(rng, a, b)
        values = rng.uniform(0.0, 10.0, size=(60, m, n))
        got = CertificateStack([x]).optimal(reduced_batch(values))[0]
        # optimal iff no plan with the same row and column sums is worth more (the solver, one value at a time)
        best = np.array([solve_transport(c, a, b).objective for c in values])
        mine = (values * x).sum(axis=(1, 2))
        assert np.array_equal(got, mine >= best - 1e-9 * np.abs(best).clip(1.0))
        # a zero row or column is a component of its own
        cert = PlanCertificate.of(x)
        rows = np.flatnonzero(x.sum(axis=1) == 0)
        cols = np.flatnonzero(x.sum(axis=0) == 0)
        nodes = [*rows, *(m + cols)]
        assert len(set(cert.component[nodes].tolist())) == len(nodes)


def test_the_extended_problem_with_zero_dummy_supply_is_not_distorted() -> None:
    # (m + 1) × (n + 1): row 0 (idle capacity) and column 0 (unserved work) worth 0, often with amount 0
    rng = np.random.default_rng(10)
    for _ in range(30):
        a = rng.integers(1, 5, size=3)
        b = np.bincount(rng.choice(4, int(a.sum())), minlength=4)  # Σb = Σa: nothing idle, nothing unserved
        a_ext = np.concatenate([[0], a])
        b_ext = np.concatenate([[0], b])
        value = np.zeros((4, 5))
        value[1:, 1:] = rng.uniform(-2.0, 10.0, size=(3, 4))
        x = solve_transport(value, a_ext, b_ext).flows
        assert CertificateStack([x]).optimal(reduced_batch(value[None]))[0, 0]
        # a plan that is not optimal on the live part is not optimal on the extended problem either
        other = _vertex(rng, a_ext, b_ext)
        worse = (value * other).sum() < (value * x).sum() - 1e-9
        if worse:
            assert not CertificateStack([other]).optimal(reduced_batch(value[None]))[0, 0]
