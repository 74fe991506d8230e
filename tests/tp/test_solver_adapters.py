"""POT's and highspy's private entry points sit behind one adapter each, with a fallback to the public API.

The fallback is forced by taking the private entry point away (or giving it another signature); it must give
the same plans, with a valid dual certificate, on seeded problems.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import highspy
import highspy._core
import numpy as np
import ot.lp.emd_wrap
import pytest
from numpy.typing import NDArray

from swarm_alloc.errors import SolverFailure
from swarm_alloc.tp import TransportSolver, highs_adapter, network_simplex, pot_adapter, solve_transport
from swarm_alloc.tp.plan import TransportPlan

Problem = tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]


def _problems(seed: int) -> Iterator[Problem]:
    """Seeded problems: balanced, either dummy, zero amounts, up to 40×30 (continuous values: one optimum)."""
    rng = np.random.default_rng(seed)
    for m, n in [(3, 4), (5, 5), (10, 10), (40, 30), (7, 2)]:
        value = rng.uniform(-5.0, 10.0, (m, n))
        supply = rng.integers(0, 6, m)
        demand = rng.integers(0, 6, n)
        supply[0] = max(supply[0], 1)
        yield value, supply, demand
        yield value, supply, np.full(n, supply.sum() // n + 1)  # excess demand: a dummy row
        yield value, np.full(m, demand.sum() // m + 1), demand  # excess supply: a dummy column


def _assert_certified(plan: TransportPlan, value: NDArray[np.float64], maximize: bool) -> None:
    u, v = plan.row_potentials, plan.col_potentials
    slack = u[:, None] + v[None, :] - value
    if not maximize:
        slack = -slack
    tol = 1e-7 * (1.0 + np.abs(value).max())
    assert (slack >= -tol).all() and (np.abs(slack[plan.flows > 0]) <= tol).all()


def _same_plan(private: TransportPlan, public: TransportPlan) -> None:
    np.testing.assert_array_equal(public.flows, private.flows)
    np.testing.assert_array_equal(public.unserved_supply, private.unserved_supply)
    np.testing.assert_array_equal(public.unmet_demand, private.unmet_demand)
    assert public.objective == pytest.approx(private.objective, rel=1e-12, abs=1e-9)


# -- POT -------------------------------------------------------------------------------------------------


def test_without_pots_private_entry_point_the_public_one_is_chosen(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delattr(ot.lp.emd_wrap, "emd_c")
    assert pot_adapter.private_emd() is None


@pytest.mark.parametrize(
    "changed",
    [
        lambda a, b, M, max_iter, num_threads: (np.eye(2), 0.0, np.zeros(2), np.zeros(2), 1),  # no warm start
        lambda *args: (np.eye(2), 0.0, np.zeros(2), np.zeros(2)),  # no result code
        lambda *args: (np.ones((2, 2)) / 2, 1.0, np.zeros(2), np.zeros(2), 1),  # not the optimum
    ],
)
def test_a_private_entry_point_with_another_contract_is_not_used(
    monkeypatch: pytest.MonkeyPatch, changed: object
) -> None:
    monkeypatch.setattr(ot.lp.emd_wrap, "emd_c", changed)
    assert pot_adapter.private_emd() is None


@pytest.mark.parametrize("maximize", [True, False])
@pytest.mark.parametrize("warm_start_kept", [True, False])  # False: a POT whose ot.emd has no potentials_init
def test_the_public_fallback_gives_the_same_plans_on_seeded_problems(
    monkeypatch: pytest.MonkeyPatch, maximize: bool, warm_start_kept: bool
) -> None:
    problems = list(_problems(seed=11))
    private = [solve_transport(v, a, b, maximize=maximize, method="network-simplex") for v, a, b in problems]
    monkeypatch.setattr(pot_adapter, "solve_emd", pot_adapter.public_emd)
    if not warm_start_kept:
        monkeypatch.setattr(pot_adapter, "_takes_potentials", lambda: False)
    for (value, supply, demand), fast in zip(problems, private, strict=True):
        slow = solve_transport(value, supply, demand, maximize=maximize, method="network-simplex")
        _same_plan(fast, slow)
        _assert_certified(slow, value, maximize)


def test_the_public_fallback_re_solves_warm_to_the_same_plans(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    value = rng.uniform(0.0, 10.0, (12, 9))
    amounts = [(rng.integers(1, 8, 12), rng.integers(1, 8, 9)) for _ in range(8)]
    warm = TransportSolver(value)
    private = [warm.solve(a, b) for a, b in amounts]
    monkeypatch.setattr(pot_adapter, "solve_emd", pot_adapter.public_emd)
    fallback = TransportSolver(value)
    for (a, b), fast in zip(amounts, private, strict=True):
        slow = fallback.solve(a, b)
        _same_plan(fast, slow)
        _assert_certified(slow, value, True)


@pytest.mark.parametrize("public", [False, True])
def test_a_solve_that_stops_short_raises_with_its_fields(monkeypatch: pytest.MonkeyPatch, public: bool) -> None:
    if public:
        monkeypatch.setattr(pot_adapter, "solve_emd", pot_adapter.public_emd)
    monkeypatch.setattr(network_simplex, "max_iterations", lambda m, n: 1)
    value = np.random.default_rng(3).uniform(0.0, 1.0, (30, 30))
    with pytest.raises(SolverFailure, match="network simplex stopped: iteration limit reached on a 30×30") as stop:
        solve_transport(value, np.ones(30), np.ones(30), method="network-simplex")
    assert (stop.value.solver, stop.value.status, stop.value.m, stop.value.n) == (
        "network simplex", "iteration limit reached", 30, 30)


# -- HiGHS -----------------------------------------------------------------------------------------------


def test_without_highspys_core_class_the_public_one_is_chosen(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delattr(highspy._core, "_Highs")
    assert highs_adapter.private_core() is None
    monkeypatch.setattr(highspy._core, "_Highs", type("Unrelated", (), {}), raising=False)
    assert highs_adapter.private_core() is None  # not the base of highspy.Highs any more: not the same methods


@pytest.mark.parametrize("maximize", [True, False])
def test_the_public_highs_gives_the_same_plans_on_seeded_problems(
    monkeypatch: pytest.MonkeyPatch, maximize: bool
) -> None:
    problems = list(_problems(seed=12))
    private = [solve_transport(v, a, b, maximize=maximize, method="highs") for v, a, b in problems]
    monkeypatch.setattr(highs_adapter, "new_highs", highs_adapter.public_highs)
    for (value, supply, demand), fast in zip(problems, private, strict=True):
        slow = solve_transport(value, supply, demand, maximize=maximize, method="highs")
        _same_plan(fast, slow)
        _assert_certified(slow, value, maximize)
        # and both agree with the network simplex
        np.testing.assert_array_equal(slow.flows, solve_transport(value, supply, demand, maximize=maximize).flows)


def test_the_public_highs_keeps_its_banner_off_stdout() -> None:
    # a fresh process: HiGHS prints its banner (from C++, on file descriptor 1) for the first Highs() only
    code = ("import highspy\nfrom swarm_alloc.tp.highs_adapter import public_highs\n"
            "h = public_highs()\nprint('made', type(h) is highspy.Highs)\nh.run()\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout == "made True\n"  # nothing else: neither the banner nor a solve's log (output is off)
