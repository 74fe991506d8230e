"""The one place that calls POT's network simplex: its compiled core ``emd_c`` if it is there, else ``ot.emd``.

``ot.emd`` spends ~60 µs of Python around a ~3 µs solve of a 3×4 problem, so :data:`solve_emd` is POT's
internal ``ot.lp.emd_wrap.emd_c`` — not a public API — when that is importable and answers a probe with the
signature this module was written against (POT 0.9.6–0.9.7)::

    emd_c(a, b, M, max_iter, num_threads, alpha_init, beta_init) -> (G, cost, alpha, beta, result_code)

Otherwise (an older POT without warm starts, a newer one that moved or changed it) :data:`solve_emd` is
:func:`public_emd`, the same contract on the public ``ot.emd`` (slower on small problems, same plans). Either
takes a *balanced* problem with positive weights (the caller filters zero ones), C-contiguous float64 ``M``.
"""

from __future__ import annotations

import functools
import inspect
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

Floats = NDArray[np.float64]

#: (a, b, M, max_iter, num_threads, alpha_init, beta_init) → (flows (m, n), cost, alpha (m,), beta (n,), result code)
EmdCall = Callable[[Floats, Floats, Floats, int, int, Floats | None, Floats | None], tuple[Any, ...]]

#: emd_c's result codes
RESULTS = {0: "infeasible", 1: "optimal", 2: "unbounded", 3: "iteration limit reached"}

__all__ = ["RESULTS", "EmdCall", "private_emd", "public_emd", "solve_emd"]


def private_emd() -> EmdCall | None:
    """POT's compiled ``emd_c`` if it is importable and keeps the signature above (probed on a 2×2 problem)."""
    try:
        from ot.lp.emd_wrap import emd_c
    except ImportError:
        return None
    ones = np.ones(2)
    try:
        flows, total, alpha, beta, code = emd_c(ones, ones, np.array([[0.0, 1.0], [1.0, 0.0]]), 100, 1, None, None)
    except (TypeError, ValueError):
        return None
    if code != 1 or np.shape(flows) != (2, 2) or np.shape(alpha) != (2,) or np.shape(beta) != (2,):
        return None
    if not np.array_equal(flows, np.eye(2)) or float(total) != 0.0:
        return None
    call: EmdCall = emd_c
    return call


@functools.cache
def _takes_potentials() -> bool:
    import ot

    try:
        return "potentials_init" in inspect.signature(ot.emd).parameters
    except (TypeError, ValueError):
        return False


def public_emd(
    a: Floats,
    b: Floats,
    M: Floats,
    max_iter: int,
    num_threads: int,
    alpha_init: Floats | None,
    beta_init: Floats | None,
) -> tuple[Floats, float, Floats, Floats, int]:
    """``emd_c``'s contract on the public ``ot.emd`` (``num_threads`` is ignored: POT's solver is serial).

    The warm start is passed when this POT's ``ot.emd`` takes one (``potentials_init``, POT ≥ 0.9.6); an older
    one solves cold, to the same optimum. The potentials are the raw ones (``center_dual=False``), as emd_c's.
    """
    import ot

    options: dict[str, Any] = {}
    if alpha_init is not None and beta_init is not None and _takes_potentials():
        options["potentials_init"] = (alpha_init, beta_init)
    with warnings.catch_warnings():
        # ot.emd warns when it stops short of optimal; the result code says so and the caller raises
        warnings.simplefilter("ignore", UserWarning)
        flows, log = ot.emd(a, b, M, numItermax=max_iter, log=True, center_dual=False, check_marginals=False,
                            **options)
    return (np.asarray(flows, dtype=np.float64), float(log["cost"]), np.asarray(log["u"], dtype=np.float64),
            np.asarray(log["v"], dtype=np.float64), int(log["result_code"]))


#: the entry point the network simplex calls (chosen once, at import)
solve_emd: EmdCall = private_emd() or public_emd
